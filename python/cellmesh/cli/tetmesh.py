"""Tetrahedralize nested closed surfaces with TetGen, with region and boundary markers.

    cellmesh tetmesh PM.stl SA.stl -o spine.xdmf
    cellmesh tetmesh mito5_IMM_OMM.obj --face-groups mito5_IMM_OMM.regions.json -o mito5.xdmf
    cellmesh tetmesh cell.off --enclose box --margin 2 -o cell.msh --format msh
    cellmesh tetmesh --spec spine.toml -o spine.xdmf

Regions are numbered from the outermost (1) inward; boundary triangles keep their surface's face
markers (marker 0 gets the surface's default). The output's extension picks the format (.xdmf
dolfinx, .msh Gmsh 4.1, .vtu, .xml legacy DOLFIN, .h5 SMART); a JSON marker table is written
beside it. TetGen comes from the separately installed (AGPL) tetgen package.

Open sheets (open, manifold, oriented components, e.g. from ``cellmesh condition --keep-sheets``)
that lie inside a region are embedded as internal facets with their face markers, so the facet
tags hold them as interior facets; a sheet crossing a surface is an error naming both and a face
pair. ``--refuse-open-sheets`` makes every open component an error.

A TOML spec (``--spec``) may hold ``[[surface]]`` tables (``path``, ``name``, ``hole``,
``default_marker``, ``face_groups``), ``[regions]`` (surface name or region id = name),
``[boundaries]`` (marker id = name) and ``[options]`` (the long options below, with ``_``);
command-line options override the spec.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("surfaces", metavar="SURFACE", nargs="*", help="closed surface meshes (each split into components; open sheets inside them are embedded)")
    p.add_argument("-o", "--output", metavar="OUT", required=True, help="output tet mesh (.xdmf .msh .vtu .xml .h5)")
    p.add_argument("--format", choices=["xdmf", "msh", "vtu", "dolfin-xml", "smart-h5"], help="override the extension")
    p.add_argument("--min-dihedral", type=float, metavar="D", help="target minimum dihedral angle in degrees (default 10)")
    p.add_argument("--radius-edge", type=float, metavar="Q", help="TetGen radius-edge bound (default 1.4; 0 = no refinement)")
    p.add_argument("--max-volume", type=float, metavar="V", help="largest tet volume (all regions)")
    p.add_argument("--enclose", choices=["box", "sphere"], help="add an outer boundary; the exterior becomes region 1")
    p.add_argument("--margin", type=float, metavar="M", help="gap between the surfaces and the enclosure")
    p.add_argument("--enclose-marker", type=int, metavar="ID", help="boundary marker of the enclosure")
    p.add_argument("--hole", action="append", default=[], metavar="N",
                   help="surface (component index or name) whose inside is not meshed; repeatable")
    p.add_argument("--face-groups", action="append", default=[], metavar="JSON",
                   help="name → face-index lists for the input of the same position (e.g. mito5_IMM_OMM.regions.json); "
                        "smaller groups win where groups overlap")
    p.add_argument("--allow-steiner", action="store_true",
                   help="let TetGen split surface triangles (better tets; the surface is then not kept exactly)")
    p.add_argument("--no-optimize", action="store_true", help="skip cellmesh's sliver removal after TetGen")
    p.add_argument("--refuse-open-sheets", action="store_true",
                   help="refuse open components instead of embedding open sheets as internal facets")
    p.add_argument("--spec", metavar="TOML", help="surfaces, names and options from a TOML file")
    p.add_argument("--report", metavar="JSON", help="also write the TetReport as JSON")
    p.add_argument("--quiet", action="store_true", help="print nothing on success")


def _load_spec(path: str) -> dict:
    import tomllib

    from ..exceptions import InvalidArgumentError

    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise InvalidArgumentError(f"{path}: spec file not found") from None
    except tomllib.TOMLDecodeError as e:
        raise InvalidArgumentError(f"{path}: not valid TOML ({e})") from None


def _groups(path: str | Path) -> dict:
    from ..exceptions import InvalidArgumentError

    try:
        data = json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise InvalidArgumentError(f"{path}: face-group file not found") from None
    except ValueError as e:
        raise InvalidArgumentError(f"{path}: not JSON ({e})") from None
    if not isinstance(data, dict):
        raise InvalidArgumentError(f"{path}: expected a JSON object of name → face indices")
    return data


def run(args: argparse.Namespace) -> int:
    from .. import read
    from ..exceptions import InvalidArgumentError
    from ..export import export
    from ..io.atomic import atomic_path
    from ..tetmesh import apply_face_groups, tetmesh

    spec = _load_spec(args.spec) if args.spec else {}
    base = Path(args.spec).parent if args.spec else Path(".")
    entries = [dict(s) for s in spec.get("surface", [])]
    for e in entries:
        if "path" not in e:
            raise InvalidArgumentError(f"{args.spec}: every [[surface]] needs a path")
        e["path"] = str(base / e["path"])
    entries += [{"path": p} for p in args.surfaces]
    if not entries:
        raise InvalidArgumentError("give at least one SURFACE (or [[surface]] tables in --spec)")
    for i, g in enumerate(args.face_groups):
        if i < len(entries):
            entries[i]["face_groups"] = g
    meshes, names = [], []
    for e in entries:
        m = read(e["path"])
        if e.get("face_groups"):
            m = apply_face_groups(m, _groups(e["face_groups"]))
        meshes.append(m)
        names.append(e.get("name") or Path(e["path"]).stem)
    opts = dict(spec.get("options", {}))
    cli = {
        "min_dihedral": args.min_dihedral,
        "radius_edge": args.radius_edge,
        "max_volume": args.max_volume,
        "enclose": args.enclose,
        "margin": args.margin,
        "enclose_marker": args.enclose_marker,
    }
    opts.update({k: v for k, v in cli.items() if v is not None})
    if args.allow_steiner:
        opts["keep_surface"] = False
    if args.no_optimize:
        opts["optimize"] = False
    if args.refuse_open_sheets:
        opts["open_sheets"] = "refuse"
    known = {"min_dihedral", "radius_edge", "max_volume", "enclose", "margin", "enclose_marker", "keep_surface",
             "optimize", "check_intersections", "switches", "open_sheets"}
    bad = set(opts) - known
    if bad:
        raise InvalidArgumentError(f"unknown option(s) in spec: {', '.join(sorted(bad))}")
    holes: list = [int(h) if str(h).isdigit() else h for h in args.hole]
    holes += [e.get("name") or Path(e["path"]).stem for e in entries if e.get("hole")]
    defaults = None
    if any("default_marker" in e for e in entries):
        defaults = [e.get("default_marker") for e in entries]
    # per-input defaults become per-component defaults after splitting; tetmesh takes them in
    # component order, so they are expanded there (inputs with one component map one to one)
    mesh, report = tetmesh(
        meshes,
        names=names,
        holes=holes,
        input_default_markers=defaults,
        region_names=spec.get("regions"),
        boundary_names={int(k): v for k, v in spec.get("boundaries", {}).items()} or None,
        **opts,
    )
    files = export(mesh, args.output, format=args.format)
    if args.report:
        with atomic_path(Path(args.report)) as tmp:
            tmp.write_text(json.dumps(report.to_dict(), indent=1, default=str))
    if not args.quiet:
        print(f"wrote {', '.join(str(f) for f in files)}: {mesh.n_vertices} vertices, {mesh.n_tets} tets, "
              f"{len(mesh.boundary_faces)} boundary triangles")
        for rid, name in report.region_names.items():
            print(f"  region {rid} {name}: {int((mesh.regions == rid).sum())} tets, volume "
                  f"{report.region_volumes.get(rid, 0.0):.6g} (surfaces enclose {report.expected_region_volumes.get(rid, 0.0):.6g})")
        for bid, name in report.boundary_names.items():
            if bid in report.boundary_areas:
                st = report.marker_regions_after.get(bid)
                length = f", boundary length {st.boundary_length:.6g}" if st is not None else ""
                print(f"  boundary {bid} {name}: area {report.boundary_areas[bid]:.6g} "
                      f"(surfaces {report.expected_boundary_areas.get(bid, 0.0):.6g}){length}")
        for sh in report.sheets:
            where = f"region {sh.region}" + (f" (inside {sh.surface})" if sh.surface else "")
            print(f"  open sheet {sh.name}: {sh.n_faces} faces, area {sh.area:.6g}, embedded as internal facets of "
                  f"{where}, markers {sh.markers}")
        print(f"  min dihedral {report.min_dihedral_deg:.2f}°, {100 * report.fraction_radius_ratio_above_third:.2f}% "
              f"of tets with radius ratio > 1/3, {report.seconds:.1f} s (TetGen {report.tetgen_seconds:.1f} s)")
    return 0


def main(argv: list[str] | None = None) -> int:
    from . import verb_main

    return verb_main("tetmesh", argv)
