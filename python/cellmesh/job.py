"""The main job: raw surfaces or a label volume → conditioned surfaces, a marked tet mesh, every
export, a report and provenance, in one call (:func:`mesh_job`) or one command (``cellmesh mesh``).

Steps
-----
1. **read** every input: surface meshes (one per membrane, or several components in one file), or
   a label volume (``.npy``, TIFF) that gives one closed surface per label by marching cubes
   (:mod:`cellmesh.labelvolume`). Coordinates are multiplied by ``input.scale`` and converted from
   ``input.unit`` to ``output.unit``.
2. **condition** each surface (repair → remesh → verify, :func:`cellmesh.condition`); a surface that
   fails a required check stops the job.
3. **mark**: the marker labels of a volume (a PSD layer) become face markers on the surface they
   touch (:func:`cellmesh.labelvolume.mark_from_labels`, i.e. ``cellmesh.mark(labels=...)``).
4. **tetmesh** the nested surfaces (:func:`cellmesh.tetmesh`): one region per surface, boundary
   markers from the face markers.
5. **export** the tet mesh in every format of ``output.formats`` (one folder each), the conditioned
   surfaces with their markers, ``report.html`` and ``provenance.json`` beside every output.

Everything is built in a temporary folder beside ``OUTDIR`` and renamed into place at the end, so a
failed job leaves no partial outputs. Mesh files embed only the stable part of the provenance (no
timings, no dates): rerunning a job (:func:`reproduce`) gives byte-identical meshes.

Options
-------
Every option has a default (:data:`OPTIONS`; ``cellmesh mesh --print-config`` prints them as
commented TOML) and can come from a TOML file; :func:`resolve_config` checks the keys.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from .exceptions import (
    CellmeshError,
    InvalidArgumentError,
    InvalidMeshError,
    MeshFileNotFoundError,
    UnsupportedFormatError,
    VerificationError,
)
from .mesh import SurfaceMesh, TetMesh

__all__ = ["mesh_job", "reproduce", "JobResult", "JobSurface", "OPTIONS", "Option", "default_config",
           "resolve_config", "load_config", "config_toml", "EXPORT_FOLDERS", "SURFACE_FORMATS"]


@dataclass(frozen=True)
class Option:
    """One option of the job: ``[section] key = default``, with a one-line help."""

    section: str
    key: str
    default: Any
    help: str
    choices: tuple | None = None


#: the tet-mesh export formats and the folder each goes to
EXPORT_FOLDERS: dict[str, str] = {"xdmf": "dolfinx", "msh": "gmsh", "vtu": "vtk", "dolfin-xml": "dolfin",
                                  "smart-h5": "smart"}
_EXPORT_EXT = {"xdmf": ".xdmf", "msh": ".msh", "vtu": ".vtu", "dolfin-xml": ".xml", "smart-h5": ".h5"}
#: surface formats the job can write the conditioned surfaces in
SURFACE_FORMATS = ("ply", "obj", "off", "stl", "vtu", "xdmf")

OPTIONS: tuple[Option, ...] = (
    Option("input", "unit", "um", "length unit of the input coordinates and voxel sizes: nm or um", ("nm", "um")),
    Option("input", "scale", 1.0, "multiply input coordinates by this first (8 for surfaces in pixels of 8 nm with unit = \"nm\")"),
    Option("input", "names", [], "a name per input surface file, in order ([] = the file names)"),
    Option("labels", "voxel_size", [1.0, 1.0, 1.0], "voxel edge lengths along x, y, z (array axes 0, 1, 2) of label volumes, in input.unit"),
    Option("labels", "background", 0, "the label outside every cell"),
    Option("labels", "surfaces", {}, "label = name of each label that encloses a volume ({} = every non-zero label not in markers)"),
    Option("labels", "markers", {}, "label = name of each label that marks a membrane, e.g. {3 = \"PSD\"}; the face marker id is the label"),
    Option("condition", "target_edge_length", 0.0, "target edge length in output.unit (0 = automatic: the repaired input's mean edge length; 2.5 voxels for label volumes)"),
    Option("condition", "tolerance", "0.5%", "largest distance from the repaired input: a length in output.unit or a percentage of the bounding-box diagonal"),
    Option("condition", "adaptive", False, "curvature-adaptive edge lengths (smaller where the surface bends)"),
    Option("condition", "open_sheets", "drop", "open sheets that enclose no volume: \"drop\" them (closed surfaces) or \"keep\" them (embedded in the tet mesh as internal facets)", ("drop", "keep")),
    Option("tetmesh", "min_dihedral", 10.0, "target minimum dihedral angle of the tets, degrees"),
    Option("tetmesh", "radius_edge", 1.4, "TetGen's bound on circumradius / shortest edge (0 = no refinement)"),
    Option("tetmesh", "max_volume", 0.0, "largest tet volume in output.unit^3 (0 = no bound)"),
    Option("tetmesh", "boundary_names", {}, "marker id = name of boundary markers, e.g. {1 = \"PM\"} (a surface's unmarked faces get the smallest ids no face uses, in surface order, named after the surface)"),
    Option("tetmesh", "enclose", "", "add an outer boundary so the outside is meshed too: \"\", \"box\" or \"sphere\"", ("", "box", "sphere")),
    Option("output", "unit", "", "length unit of every output: nm or um (\"\" = input.unit)", ("", "nm", "um")),
    Option("output", "name", "mesh", "base name of the tet-mesh files"),
    Option("output", "formats", list(EXPORT_FOLDERS), "tet-mesh exports, one folder each: " + ", ".join(f"{k} ({v}/)" for k, v in EXPORT_FOLDERS.items())),
    Option("output", "surface_formats", ["ply", "xdmf"], "formats of the conditioned surfaces in surfaces/: " + ", ".join(SURFACE_FORMATS)),
    Option("output", "report", True, "write report.html (figures drawn with Pillow, embedded as PNGs)"),
)

_OPTION = {(o.section, o.key): o for o in OPTIONS}
_SECTIONS = tuple(dict.fromkeys(o.section for o in OPTIONS))


def default_config() -> dict[str, dict[str, Any]]:
    """Every option at its default, as ``{section: {key: value}}``."""
    out: dict[str, dict[str, Any]] = {s: {} for s in _SECTIONS}
    for o in OPTIONS:
        out[o.section][o.key] = json.loads(json.dumps(o.default))  # a deep copy
    return out


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, Mapping):
        return "{" + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(type(v))


def config_toml(config: Mapping[str, Mapping[str, Any]] | None = None, *, comments: bool = True) -> str:
    """The options as TOML (the defaults unless ``config`` is given), each with its help as a comment."""
    cfg = default_config() if config is None else resolve_config(config)
    lines = ["# cellmesh mesh options (cellmesh mesh --config THIS_FILE ...); every key is optional",
             "# and command-line options override the file.", ""]
    for s in _SECTIONS:
        lines.append(f"[{s}]")
        for o in OPTIONS:
            if o.section == s:
                if comments:
                    lines.append(f"# {o.help}")
                lines.append(f"{o.key} = {_toml_value(cfg[s][o.key])}")
        lines.append("")
    return "\n".join(lines)


def _check_type(o: Option, v: Any, where: str) -> Any:
    d = o.default
    name = f"{o.section}.{o.key}"
    bad = InvalidArgumentError(f"{where}{name} = {v!r}: expected {type(d).__name__} like {_toml_value(d)} ({o.help})")
    if isinstance(d, bool):
        if not isinstance(v, bool):
            raise bad
    elif isinstance(d, float):
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise bad
        v = float(v)
    elif isinstance(d, int):
        if isinstance(v, bool) or not isinstance(v, int):
            raise bad
    elif isinstance(d, str):
        if o.key == "tolerance" and isinstance(v, (int, float)) and not isinstance(v, bool):
            v = str(v)
        if not isinstance(v, str):
            raise bad
    elif isinstance(d, list):
        if not isinstance(v, (list, tuple)):
            raise bad
        v = list(v)
    elif isinstance(d, dict):
        if not isinstance(v, Mapping):
            raise bad
        v = {str(k): x for k, x in v.items()}
    if o.choices is not None:
        from .units import normalize_unit

        if o.key == "unit" and v:
            v = normalize_unit(v)
        if v not in o.choices:
            raise InvalidArgumentError(f"{where}{name} = {v!r}: choose one of {', '.join(map(repr, o.choices))}")
    return v


def resolve_config(config: Mapping[str, Any] | None = None, *, where: str = "") -> dict[str, dict[str, Any]]:
    """Defaults overlaid with ``config`` (``{section: {key: value}}``), checked.

    An unknown section or key raises :class:`InvalidArgumentError` naming it and the known ones.
    ``where`` prefixes messages (e.g. the TOML file's name).
    """
    cfg = default_config()
    for s, body in (config or {}).items():
        if s not in cfg:
            raise InvalidArgumentError(f"{where}unknown section [{s}]; the sections are "
                                       + ", ".join(f"[{x}]" for x in _SECTIONS) + " (cellmesh mesh --print-config lists every key)")
        if not isinstance(body, Mapping):
            raise InvalidArgumentError(f"{where}[{s}] must be a table of options")
        for k, v in body.items():
            o = _OPTION.get((s, k))
            if o is None:
                known = ", ".join(o2.key for o2 in OPTIONS if o2.section == s)
                raise InvalidArgumentError(f"{where}unknown key {s}.{k}; the keys of [{s}] are {known} "
                                           "(cellmesh mesh --print-config lists them with their defaults)")
            cfg[s][k] = _check_type(o, v, where)
    vs = cfg["labels"]["voxel_size"]
    if len(vs) == 1:
        vs = vs * 3
    if len(vs) != 3 or any(isinstance(x, bool) or not isinstance(x, (int, float)) or not x > 0 for x in vs):
        raise InvalidArgumentError(f"{where}labels.voxel_size = {vs!r}: give three positive lengths x, y, z")
    cfg["labels"]["voxel_size"] = [float(x) for x in vs]
    for sec, k in (("labels", "surfaces"), ("labels", "markers"), ("tetmesh", "boundary_names")):
        table = {}
        for lab, name in cfg[sec][k].items():
            try:
                table[str(int(lab))] = str(name)
            except ValueError:
                raise InvalidArgumentError(f"{where}{sec}.{k}: {lab!r} is not an integer id") from None
        cfg[sec][k] = table
    for f in cfg["output"]["formats"]:
        if f not in EXPORT_FOLDERS:
            raise InvalidArgumentError(f"{where}output.formats: unknown format {f!r}; known: {', '.join(EXPORT_FOLDERS)}")
    for f in cfg["output"]["surface_formats"]:
        if f not in SURFACE_FORMATS:
            raise InvalidArgumentError(f"{where}output.surface_formats: unknown format {f!r}; known: {', '.join(SURFACE_FORMATS)}")
    if not cfg["output"]["name"] or "/" in cfg["output"]["name"] or cfg["output"]["name"].startswith("."):
        raise InvalidArgumentError(f"{where}output.name = {cfg['output']['name']!r}: give a plain file name")
    tol = cfg["condition"]["tolerance"].strip()
    try:
        ok = float(tol[:-1] if tol.endswith("%") else tol) > 0
    except ValueError:
        ok = False
    if not ok:
        raise InvalidArgumentError(f"{where}condition.tolerance = {tol!r}: give a positive length or a percentage such as \"0.5%\"")
    if not cfg["input"]["scale"] > 0:
        raise InvalidArgumentError(f"{where}input.scale must be positive, got {cfg['input']['scale']}")
    return cfg


def load_config(path: str | os.PathLike) -> dict[str, dict[str, Any]]:
    """Read and check a TOML options file."""
    import tomllib

    p = Path(path)
    try:
        with open(p, "rb") as fh:
            data = tomllib.load(fh)
    except FileNotFoundError:
        raise MeshFileNotFoundError(f"{p}: config file not found; check the path (cellmesh mesh --print-config > {p.name} makes one)") from None
    except tomllib.TOMLDecodeError as e:
        raise InvalidArgumentError(f"{p}: not valid TOML ({e}); fix the file") from None
    return resolve_config(data, where=f"{p}: ")


# --------------------------------------------------------------------------------------------
@dataclass
class JobSurface:
    """One conditioned surface of the job, with its stages (all in the output unit)."""

    name: str
    source: str  #: the input file it came from
    label: int | None  #: its label in a label volume, else None
    before: SurfaceMesh  #: as read (or from marching cubes), in the output unit
    repaired: SurfaceMesh | None = None
    after: SurfaceMesh | None = None  #: conditioned (and marked)
    report: Any = None  #: the PipelineReport
    marked: dict[int, str] = field(default_factory=dict)  #: markers added from marker labels
    #: why the surface was conditioned otherwise than the job asked ("" when it was not)
    note: str = ""


@dataclass
class JobResult:
    """What :func:`mesh_job` made: paths, the meshes and reports, the summary and provenance."""

    out_dir: Path
    files: dict[str, list[Path]]  #: "dolfinx", "gmsh", ..., "surfaces", "report", "provenance" → files
    surfaces: list[JobSurface]
    tet_mesh: TetMesh
    tet_report: Any
    provenance: dict[str, Any]
    checks: list[dict[str, Any]]
    seconds: dict[str, float]

    @property
    def tet_mesh_path(self) -> Path | None:
        for k in ("dolfinx", "gmsh", "vtk", "dolfin", "smart"):
            if self.files.get(k):
                return self.files[k][0]
        return None

    @property
    def report_path(self) -> Path | None:
        return (self.files.get("report") or [None])[0]

    @property
    def provenance_path(self) -> Path:
        return self.out_dir / "provenance.json"

    def summary(self) -> dict[str, Any]:
        """A JSON-ready summary (what ``cellmesh mesh --json`` prints)."""
        from .export import marker_table

        unit = self.provenance["parameters"]["output"]["unit"]
        surf = []
        for s in self.surfaces:
            surf.append({"name": s.name, "source": s.source, "label": s.label,
                         "before": _counts(s.before), "after": _counts(s.after),
                         "target_edge_length": s.report.target_edge_length, "tolerance": s.report.tolerance,
                         "markers_added": {str(k): v for k, v in s.marked.items()}, "note": s.note})
        return {
            "out_dir": str(self.out_dir),
            "unit": unit,
            "tet_mesh": str(self.tet_mesh_path) if self.tet_mesh_path else None,
            "report": str(self.report_path) if self.report_path else None,
            "provenance": str(self.provenance_path),
            "files": {k: [str(p) for p in v] for k, v in self.files.items()},
            "tet": marker_table(self.tet_mesh) | {"min_dihedral_deg": self.tet_report.min_dihedral_deg},
            "surfaces": surf,
            "checks": self.checks,
            "ok": all(c["passed"] for c in self.checks if c["required"]),
            "seconds": self.seconds,
        }


def _counts(m: SurfaceMesh) -> dict[str, Any]:
    from .algorithms import info

    i = info(m, self_intersections=False)
    return {"n_vertices": i.n_vertices, "n_faces": i.n_faces, "area": i.area, "volume": i.volume, "betti": i.betti}


def _read_inputs(paths: Sequence[Path], cfg) -> tuple[list[JobSurface], np.ndarray | None]:
    """The surfaces of the inputs (in the output unit) and the label volume, if one was given."""
    from .io import read
    from .labelvolume import is_label_volume, read_label_volume, surfaces_from_labels
    from .units import unit_factor

    f = cfg["input"]["scale"] * unit_factor(cfg["input"]["unit"], cfg["output"]["unit"])
    names = list(cfg["input"]["names"])
    surface_inputs = [p for p in paths if not is_label_volume(p)]
    if names and len(names) != len(surface_inputs):
        raise InvalidArgumentError(f"input.names has {len(names)} names for {len(surface_inputs)} surface file(s); give one per file")
    out: list[JobSurface] = []
    labels = None
    k = 0
    for p in paths:
        if is_label_volume(p):
            labels = read_label_volume(p)
            lab = cfg["labels"]
            vs = np.asarray(lab["voxel_size"], float)
            surfaces = {int(a): b for a, b in lab["surfaces"].items()} or None
            markers = {int(a): b for a, b in lab["markers"].items()}
            _check_compartments(p, labels, surfaces, markers, lab["background"])
            for label, name, mesh in surfaces_from_labels(labels, vs, names=surfaces, markers=markers,
                                                          background=lab["background"]):
                out.append(JobSurface(name, str(p), label, _scaled(mesh, f)))
        else:
            mesh = read(p)
            name = names[k] if names else p.stem
            k += 1
            out.append(JobSurface(name, str(p), None, _scaled(mesh, f)))
    seen: set[str] = set()
    for s in out:
        if s.name in seen:
            raise InvalidArgumentError(f"two surfaces are both named {s.name!r}; give input.names (or distinct file names)")
        seen.add(s.name)
    return out, labels


def _check_compartments(path: Path, labels: np.ndarray, surfaces, markers, background: int) -> None:
    """Refuse, before any meshing, labels that touch side by side (they would share an interface)."""
    from .labelvolume import touching_labels

    chosen = surfaces or (set(np.unique(labels).tolist()) - {background} - set(markers))
    touching = touching_labels(labels, chosen, markers=markers, background=background)
    if touching:
        a, b, n = touching[0]
        more = f" (and {len(touching) - 1} more pair(s))" if len(touching) > 1 else ""
        raise InvalidArgumentError(
            f"{path}: labels {a} and {b} touch side by side ({n} voxel faces){more}; compartments that share "
            f"an interface surface are not supported yet: mesh one of them ([labels] surfaces = {{{a} = \"...\"}}) "
            "or merge them into one label")


def _scaled(mesh: SurfaceMesh, factor: float) -> SurfaceMesh:
    if factor == 1.0:
        return mesh
    return SurfaceMesh(mesh.vertices * factor, mesh.faces, mesh.markers, mesh.marker_table)


def _check_inputs(paths: Sequence[Path]) -> None:
    from .io import FORMATS
    from .labelvolume import VOLUME_EXTENSIONS, is_label_volume

    if not paths:
        raise InvalidArgumentError("give at least one INPUT: surface meshes or a label volume")
    known = sorted({e for f in FORMATS for e in f.extensions} | set(VOLUME_EXTENSIONS))
    for p in paths:
        if not p.exists():
            raise MeshFileNotFoundError(f"{p}: no such file; check the path")
        if p.is_dir():
            raise InvalidArgumentError(f"{p}: is a folder; give the mesh or volume files in it")
        if not is_label_volume(p) and not any(p.suffix.lower() in f.extensions for f in FORMATS):
            raise UnsupportedFormatError(f"{p}: unknown input format {p.suffix or '(no extension)'!r}; "
                                         f"convert it to one of {' '.join(known)}")
    vols = [p for p in paths if is_label_volume(p)]
    if len(vols) > 1:
        raise InvalidArgumentError(f"give one label volume per job, got {len(vols)}: {', '.join(map(str, vols))}")
    if vols and len(paths) > 1:
        raise InvalidArgumentError("give either a label volume or surface meshes, not both")


def _prepare_out_dir(out: Path, overwrite: bool) -> None:
    if out.exists() and not out.is_dir():
        raise InvalidArgumentError(f"{out}: exists and is not a folder; give another -o OUTDIR")
    if out.is_dir() and any(out.iterdir()) and not overwrite:
        raise InvalidArgumentError(f"{out}: folder exists and is not empty; give a new -o OUTDIR or --overwrite")
    if not out.parent.exists():
        raise InvalidArgumentError(f"{out.parent}: no such folder to create {out.name} in; create it first")


def _install(tmp: Path, out: Path) -> None:
    """Move the finished folder ``tmp`` to ``out`` (replacing an existing ``out`` only now)."""
    if out.exists():
        old = out.with_name(f".{out.name}.old-{os.getpid()}")
        os.replace(out, old)
        os.replace(tmp, out)
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.replace(tmp, out)


def _provenance_record(paths, cfg, hashes, command) -> dict[str, Any]:
    from . import __version__
    from .provenance import dependency_versions, git_commit, platform_info, utc_now

    return {
        "format": "cellmesh-provenance/1",
        "cellmesh": {"version": __version__, "git_commit": git_commit()},
        "parameters": cfg,
        "inputs": [{"path": str(p.resolve()), "bytes": p.stat().st_size, "sha256": h} for p, h in zip(paths, hashes)],
        "dependencies": dependency_versions(),
        "platform": platform_info(),
        "created": utc_now(),
        "command": list(command) if command is not None else None,
    }


def _auto_target(s: JobSurface, cfg) -> float | None:
    from .units import unit_factor

    L = cfg["condition"]["target_edge_length"]
    if L > 0:
        return L
    if s.label is not None:
        f = cfg["input"]["scale"] * unit_factor(cfg["input"]["unit"], cfg["output"]["unit"])
        return 2.5 * min(cfg["labels"]["voxel_size"]) * f
    return None


def _finer_if_below_bar(run, target: float, after, rep, unit: str):
    """The automatic target edge length (2.5 voxels) is cellmesh's own choice: when the surface
    conditioned at it misses a quality figure of the bar (a thin structure whose deviation or
    angle spread needs shorter edges), try 0.9 and 0.8 of it and keep the first that meets every
    figure; otherwise keep the first result. Returns (mesh, report, note)."""
    if rep.verification.quality_ok:
        return after, rep, ""
    missed = ", ".join(c.name for c in rep.verification.failed)
    for k in (0.9, 0.8):
        try:
            a2, r2 = run(target_edge_length=k * target)
        except VerificationError:
            continue
        if r2.verification.quality_ok:
            return a2, r2, (f"at the automatic 2.5 voxels ({target:.4g} {unit}) below the bar ({missed}); "
                            f"conditioned at {k * target:.4g} {unit} instead")
    return after, rep, ""


def _tolerance(cfg) -> str:
    return cfg["condition"]["tolerance"].strip()  # "0.5%" or a length; cellmesh.condition reads both


ProgressCallback = Callable[[str, int, int], None]


def mesh_job(
    inputs: str | os.PathLike | Sequence[str | os.PathLike],
    out_dir: str | os.PathLike,
    *,
    config: Mapping[str, Any] | None = None,
    overwrite: bool = False,
    on_progress: ProgressCallback | None = None,
    command: Sequence[str] | None = None,
) -> JobResult:
    """Run the main job (see the module documentation) and write everything into ``out_dir``.

    Parameters
    ----------
    inputs : path or list of paths
        Surface meshes (any format :func:`cellmesh.read` knows) or one label volume (``.npy``,
        ``.tif``).
    out_dir : path
        The output folder; it must not exist or be empty (``overwrite=True`` replaces it, but only
        once the new outputs are complete).
    config : mapping {section: {key: value}}, optional
        Options (:data:`OPTIONS`); missing ones take their defaults, unknown ones are an error.
    on_progress : callable(step, i, n), optional
        Called before each step (``i`` of ``n``); during ``"condition"`` also before each surface,
        with ``step`` = ``"condition:<what>"``.
    command : list of str, optional
        The command line, recorded in the provenance.

    Returns
    -------
    JobResult

    Raises
    ------
    CellmeshError
        Bad input (missing file, unknown format, a surface that cannot be repaired into a closed
        one, an unknown option), with one line naming the problem and the fix. Nothing is written.
    """
    from . import condition, tetmesh
    from .export import export, export_surface
    from .io.atomic import atomic_path
    from .labelvolume import mark_from_labels
    from .provenance import sha256_file, stable_part, to_json
    from .units import unit_factor

    paths = [Path(inputs)] if isinstance(inputs, (str, os.PathLike)) else [Path(p) for p in inputs]
    cfg = resolve_config(config)
    if not cfg["output"]["unit"]:
        cfg["output"]["unit"] = cfg["input"]["unit"]
    out = Path(out_dir).absolute()
    _check_inputs(paths)
    _prepare_out_dir(out, overwrite)
    hashes = [sha256_file(p) for p in paths]
    record = _provenance_record(paths, cfg, hashes, command)
    embedded = to_json(stable_part(record))

    steps = ["read", "condition", "mark", "tetmesh", "export", "report"]
    seconds: dict[str, float] = {}
    current: list = [None, time.perf_counter()]

    def step(name: str | None) -> None:
        now = time.perf_counter()
        if current[0] is not None:
            seconds[current[0]] = now - current[1]
        current[:] = [name, now]
        if on_progress and name is not None:
            on_progress(name, steps.index(name), len(steps))

    tmp = out.with_name(f".{out.name}.partial-{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    try:
        step("read")
        surfaces, labels = _read_inputs(paths, cfg)

        step("condition")
        for k, s in enumerate(surfaces):
            if on_progress:
                on_progress(f"condition:{s.name} ({k + 1} of {len(surfaces)}, {s.before.n_faces} triangles)",
                            steps.index("condition"), len(steps))
            run = partial(condition, s.before, tolerance=_tolerance(cfg), adaptive=cfg["condition"]["adaptive"],
                          open_sheets=cfg["condition"]["open_sheets"])
            target = _auto_target(s, cfg)
            # the target is cellmesh's own choice (2.5 voxels of a label), not the caller's
            automatic = s.label is not None and cfg["condition"]["target_edge_length"] <= 0
            try:
                try:
                    after, rep = run(target_edge_length=target)
                except VerificationError as e:
                    if not automatic:
                        raise
                    # the automatic 2.5 voxels are too coarse for this label (structures a
                    # voxel thin, voxel-sized handles): condition's own choice, the surface's
                    # mean edge length shortened until the tolerance is met
                    after, rep = run(target_edge_length=None)
                    s.note = (f"at the automatic 2.5 voxels ({target:.4g} {cfg['output']['unit']}) {e}; conditioned "
                              f"at {rep.target_edge_length:.4g} {cfg['output']['unit']} instead")
                else:
                    if automatic:
                        after, rep, s.note = _finer_if_below_bar(run, target, after, rep, cfg["output"]["unit"])
            except CellmeshError as e:
                raise type(e)(f"{s.source} ({s.name}): {e}; cellmesh mesh needs closed membranes "
                              f"(cellmesh info {Path(s.source).name} shows what is wrong)") from None
            s.after, s.report, s.repaired = after, rep, rep.repaired

        step("mark")
        if labels is not None and cfg["labels"]["markers"]:
            from .labelvolume import marker_hosts

            f = cfg["input"]["scale"] * unit_factor(cfg["input"]["unit"], cfg["output"]["unit"])
            vs = tuple(float(x) * f for x in cfg["labels"]["voxel_size"])
            markers = {int(k): v for k, v in cfg["labels"]["markers"].items()}
            hosts = marker_hosts(labels, markers, background=cfg["labels"]["background"])
            for m, name in sorted(markers.items()):
                host = next((s for s in surfaces if s.label == hosts[m]), None)
                if host is None:
                    raise InvalidArgumentError(f"marker label {m} ({name}) lies on label {hosts[m]}, which is not meshed; "
                                               "add it to labels.surfaces")
                try:
                    host.after = mark_from_labels(host.after, labels, m, vs, name=name, id=m)
                except CellmeshError as e:
                    raise type(e)(f"marking {name} (label {m}) on {host.name}: {e}; check labels.voxel_size and "
                                  "input.unit (the volume and the surfaces must share one frame)") from None
                host.marked[m] = name

        step("tetmesh")
        tc = cfg["tetmesh"]
        tet, tet_report = tetmesh([s.after for s in surfaces], names=[s.name for s in surfaces],
                                  min_dihedral=tc["min_dihedral"], radius_edge=tc["radius_edge"],
                                  max_volume=tc["max_volume"] or None, enclose=tc["enclose"] or None,
                                  boundary_names={int(k): v for k, v in tc["boundary_names"].items()} or None)

        step("export")
        tmp.mkdir()
        files: dict[str, list[Path]] = {}
        name = cfg["output"]["name"]
        for fmt in cfg["output"]["formats"]:
            folder = tmp / EXPORT_FOLDERS[fmt]
            folder.mkdir()
            files[EXPORT_FOLDERS[fmt]] = export(tet, folder / f"{name}{_EXPORT_EXT[fmt]}", provenance=embedded)
        if cfg["output"]["surface_formats"]:
            folder = tmp / "surfaces"
            folder.mkdir()
            for s in surfaces:
                for fmt in cfg["output"]["surface_formats"]:
                    files.setdefault("surfaces", []).extend(
                        export_surface(s.after, folder / f"{s.name}.{fmt}", provenance=embedded))

        checks = _job_checks(surfaces, tet, tet_report, min_dihedral=tc["min_dihedral"])
        step("report")
        if cfg["output"]["report"]:
            from .htmlreport import job_report_html

            listed = {k: [p.relative_to(tmp) for p in v if p.name != "provenance.json"] for k, v in files.items()}
            html = job_report_html(surfaces, tet, tet_report, checks, record, listed)
            with atomic_path(tmp / "report.html") as t:
                t.write_text(html, encoding="utf-8")
            files["report"] = [tmp / "report.html"]
        step(None)
        record["timings"] = {k: round(v, 3) for k, v in seconds.items()}
        record["timings"]["condition_stages"] = {s.name: {k: round(v, 3) for k, v in s.report.seconds.items()}
                                                 for s in surfaces}
        prov_text = to_json(record)
        for folder in sorted({tmp, *(p.parent for v in files.values() for p in v)}):
            with atomic_path(folder / "provenance.json") as t:
                t.write_text(prov_text + "\n", encoding="utf-8")
        files["provenance"] = sorted({p.parent / "provenance.json" for v in files.values() for p in v} | {tmp / "provenance.json"})
        _install(tmp, out)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    files = {k: [out / p.relative_to(tmp) for p in v] for k, v in files.items()}
    return JobResult(out, files, surfaces, tet, tet_report, record, checks, seconds)


def _job_checks(surfaces: list[JobSurface], tet: TetMesh, rep, *, min_dihedral: float) -> list[dict[str, Any]]:
    """Every check of the job, in plain words: the surfaces' verification and the tet mesh's."""
    checks = []
    for s in surfaces:
        for c in s.report.verification.checks:
            checks.append({"stage": f"surface {s.name}", "name": c.name, "passed": bool(c.passed),
                           "required": bool(c.required), "detail": c.detail})
        for m, n in s.marked.items():
            k = int((s.after.markers == m).sum())
            checks.append({"stage": f"surface {s.name}", "name": f"marker {n}", "passed": k > 0, "required": True,
                           "detail": f"{k} faces marked {n} (id {m}) from the label volume"})
    n_regions = len(np.unique(tet.regions))
    checks.append({"stage": "tet mesh", "name": "regions", "passed": n_regions == len(rep.region_names), "required": True,
                   "detail": f"{n_regions} regions with tets: " + ", ".join(f"{k} {v}" for k, v in rep.region_names.items())})
    err = rep.max_relative_volume_error
    checks.append({"stage": "tet mesh", "name": "volume", "passed": err <= 1e-6, "required": True,
                   "detail": f"region volumes equal the volumes the surfaces enclose to {err:.1e} (relative)"})
    aerr = rep.max_relative_area_error
    checks.append({"stage": "tet mesh", "name": "boundary", "passed": aerr <= 1e-6, "required": True,
                   "detail": f"boundary areas equal the surfaces' per marker to {aerr:.1e} (relative); markers "
                             + ", ".join(f"{k} {v}" for k, v in rep.boundary_names.items())})
    checks.append({"stage": "tet mesh", "name": "min_dihedral", "passed": rep.n_tets_below_min_dihedral == 0, "required": False,
                   "detail": f"smallest dihedral angle {rep.min_dihedral_deg:.1f}°; {rep.n_tets_below_min_dihedral} tets below "
                             f"the target {min_dihedral:g}°"})
    n_low = int(round((1.0 - rep.fraction_radius_ratio_above_third) * rep.n_tets))
    checks.append({"stage": "tet mesh", "name": "radius_ratio", "passed": rep.fraction_radius_ratio_above_third >= 0.99,
                   "required": False,
                   "detail": f"{n_low} of {rep.n_tets} tets have radius ratio 3r/R at most 1/3 (bar: under 1%; "
                             f"smallest {rep.radius_ratio_min:.3f})"})
    return checks


def reproduce(provenance: str | os.PathLike, out_dir: str | os.PathLike, *, overwrite: bool = False,
              on_progress: ProgressCallback | None = None, command: Sequence[str] | None = None) -> JobResult:
    """Rerun the job a ``provenance.json`` describes (same inputs, same parameters) into ``out_dir``.

    The inputs must still have the recorded sha256; a changed or missing input is an error naming it.
    """
    from .provenance import sha256_file

    p = Path(provenance)
    try:
        record = json.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise MeshFileNotFoundError(f"{p}: no such provenance file; check the path") from None
    except ValueError as e:
        raise InvalidArgumentError(f"{p}: not a provenance JSON file ({e})") from None
    if not isinstance(record, dict) or "parameters" not in record or "inputs" not in record:
        raise InvalidArgumentError(f"{p}: not a cellmesh provenance file (no parameters or inputs)")
    paths = []
    for i in record["inputs"]:
        q = Path(i["path"])
        if not q.exists():
            raise MeshFileNotFoundError(f"{q}: input recorded in {p} is missing; restore it to reproduce the job")
        if sha256_file(q) != i["sha256"]:
            raise InvalidMeshError(f"{q}: input changed since {p} was written (sha256 differs); restore the original file")
        paths.append(q)
    return mesh_job(paths, out_dir, config=record["parameters"], overwrite=overwrite, on_progress=on_progress,
                    command=command)
