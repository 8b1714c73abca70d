"""The main job: raw surfaces or a label volume → simulation-ready tet mesh, exports, report, provenance.

    cellmesh mesh PM.obj ER.obj -o spine_out
    cellmesh mesh segmentation.npy --voxel-size 8,8,8 --unit nm --output-unit um -o out --config job.toml
    cellmesh mesh --print-config > job.toml
    cellmesh mesh --reproduce out/provenance.json -o out_again

Each surface is conditioned (repair → remesh → verify), marker labels of a volume become face
markers, the nested surfaces are tetrahedralized, and OUTDIR gets one folder per export (dolfinx/,
gmsh/, vtk/, dolfin/, smart/), surfaces/ (the conditioned surfaces with their markers), report.html
and provenance.json (also beside every output). OUTDIR is written only when everything succeeded.
Options come from --config (TOML, see --print-config); command-line options override it.
"""

from __future__ import annotations

import argparse
import json
import sys


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("inputs", metavar="INPUT", nargs="*",
                   help="surface meshes (one per membrane, or several components in one file) or one label volume (.npy, .tif, .mrc)")
    p.add_argument("-o", "--output", metavar="OUTDIR", help="output folder (must not exist or be empty, unless --overwrite)")
    p.add_argument("--config", metavar="TOML", help="options from a TOML file (see --print-config)")
    p.add_argument("--print-config", action="store_true", help="print every option with its default, commented, as TOML, and exit")
    p.add_argument("--reproduce", metavar="PROVENANCE", help="rerun the job a provenance.json describes (same inputs and options)")
    p.add_argument("--unit", help="length unit of the inputs: nm or um (default um)")
    p.add_argument("--scale", type=float, metavar="S", help="multiply input coordinates by S first (e.g. 8 for pixels of 8 nm with --unit nm)")
    p.add_argument("--voxel-size", metavar="X,Y,Z", help="voxel size of a label volume in --unit (one value or three)")
    p.add_argument("--output-unit", help="length unit of every output: nm or um (default: the input unit)")
    p.add_argument("--target-edge", type=float, metavar="L", help="target edge length in the output unit (default: automatic)")
    p.add_argument("--tolerance", metavar="T", help="largest distance from the repaired input: a length or a percentage such as 0.5%%")
    p.add_argument("--overwrite", action="store_true", help="replace OUTDIR (only once the new outputs are complete)")
    p.add_argument("--quiet", action="store_true", help="no progress, no summary")
    p.add_argument("--json", action="store_true", help="print a machine-readable JSON summary on stdout")


def _overrides(args) -> dict:
    from ..exceptions import InvalidArgumentError

    o: dict = {}

    def put(section, key, value):
        if value is not None:
            o.setdefault(section, {})[key] = value

    put("input", "unit", args.unit)
    put("input", "scale", args.scale)
    if args.voxel_size is not None:
        try:
            vs = [float(x) for x in args.voxel_size.replace(" ", "").split(",") if x]
        except ValueError:
            raise InvalidArgumentError(f"--voxel-size {args.voxel_size!r}: give X,Y,Z (or one value), e.g. 8,8,8") from None
        put("labels", "voxel_size", vs)
    put("output", "unit", args.output_unit)
    put("condition", "target_edge_length", args.target_edge)
    put("condition", "tolerance", args.tolerance)
    return o


def _merge(base: dict, over: dict) -> dict:
    out = {k: dict(v) for k, v in base.items()}
    for s, body in over.items():
        out.setdefault(s, {}).update(body)
    return out


class _Progress:
    """Rich progress over the job's steps when stderr is a terminal (and not quiet); else nothing."""

    def __init__(self, quiet: bool):
        self.quiet = quiet
        self.live = not quiet and sys.stderr.isatty()
        self.progress = None

    def __enter__(self):
        if self.live:
            from rich.console import Console
            from rich.progress import BarColumn, Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

            self.progress = Progress(SpinnerColumn(), TextColumn("{task.description}"), BarColumn(),
                                     TextColumn("{task.completed}/{task.total}"), TimeElapsedColumn(),
                                     console=Console(stderr=True), transient=True)
            self.progress.__enter__()
            self.task = self.progress.add_task("cellmesh mesh", total=6)
        return self

    def __call__(self, step: str, i: int, n: int) -> None:
        words = {"read": "reading inputs", "condition": "conditioning surfaces (repair, remesh, verify)",
                 "mark": "marking from labels", "tetmesh": "tetrahedralizing", "export": "writing exports",
                 "report": "writing report.html"}
        base, _, detail = step.partition(":")
        text = words.get(base, base) + (f": {detail}" if detail else "")
        if self.progress is not None:
            self.progress.update(self.task, completed=i, total=n, description=f"[{i + 1}/{n}] {text}")

    def __exit__(self, *exc):
        if self.progress is not None:
            self.progress.__exit__(*exc)
        return False


def _print_summary(result) -> None:
    from ..units import unit_label

    s = result.summary()
    u = unit_label(s["unit"])
    tet = s["tet"]
    print(f"wrote {s['out_dir']} (every length in {u})")
    regions = ", ".join(f"{k} {r['name']} ({r['n_tets']} tets, {r['volume']:.4g} {u}³)" for k, r in tet["regions"].items())
    bnds = ", ".join(f"{k} {b['name']} ({b['n_faces']} triangles, {b['area']:.4g} {u}²)" for k, b in tet["boundaries"].items())
    print(f"  tet mesh    {s['tet_mesh']}: {tet['n_vertices']} vertices, {tet['n_tets']} tets, "
          f"min dihedral {tet['min_dihedral_deg']:.1f}°")
    print(f"  regions     {regions}")
    print(f"  boundaries  {bnds}")
    for x in s["surfaces"]:
        print(f"  surface     {x['name']}: {x['before']['n_faces']} → {x['after']['n_faces']} triangles "
              f"(target edge {x['target_edge_length']:.3g} {u}); Betti {x['before']['betti']} → {x['after']['betti']}")
        if x.get("note"):
            print(f"              {x['note']}")
    others = [k for k in s["files"] if k not in ("report", "provenance")]
    print(f"  exports     {', '.join(others)} (folders in {s['out_dir']})")
    if s["report"]:
        print(f"  report      {s['report']}")
    print(f"  provenance  {s['provenance']}")
    failed = [c for c in s["checks"] if not c["passed"]]
    n_ok = sum(c["passed"] for c in s["checks"])
    print(f"  checks      {n_ok} of {len(s['checks'])} passed"
          + ("" if not failed else "; below the quality bar: " + "; ".join(f"{c['stage']} {c['name']} ({c['detail']})" for c in failed)))
    print("  time        " + ", ".join(f"{k} {v:.1f} s" for k, v in s["seconds"].items()))


def run(args: argparse.Namespace) -> int:
    from ..exceptions import InvalidArgumentError
    from ..job import config_toml, load_config, mesh_job, reproduce, resolve_config

    if args.print_config:
        sys.stdout.write(config_toml())
        return 0
    if not args.output:
        raise InvalidArgumentError("give the output folder: -o OUTDIR")
    command = ["cellmesh", "mesh", *sys.argv[2:]] if sys.argv[1:2] == ["mesh"] else None
    with _Progress(args.quiet or args.json and not sys.stderr.isatty()) as progress:
        if args.reproduce:
            if args.inputs or args.config or _overrides(args):
                raise InvalidArgumentError("--reproduce takes its inputs and options from the provenance file; "
                                           "give only -o OUTDIR (and --overwrite, --quiet, --json)")
            result = reproduce(args.reproduce, args.output, overwrite=args.overwrite, on_progress=progress, command=command)
        else:
            if not args.inputs:
                raise InvalidArgumentError("give at least one INPUT (surface meshes or a label volume), or --reproduce")
            cfg = load_config(args.config) if args.config else resolve_config({})
            cfg = _merge(cfg, _overrides(args))
            result = mesh_job(args.inputs, args.output, config=cfg, overwrite=args.overwrite, on_progress=progress,
                              command=command)
    if args.json:
        json.dump(result.summary(), sys.stdout, indent=1, default=str, allow_nan=False)
        sys.stdout.write("\n")
    elif not args.quiet:
        _print_summary(result)
    return 0


def main(argv: list[str] | None = None) -> int:
    from . import verb_main

    return verb_main("mesh", argv)
