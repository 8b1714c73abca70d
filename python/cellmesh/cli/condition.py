"""Condition a surface mesh for simulation in one command: repair → remesh → verify.

Without --recipe this runs the default pipeline: repair (weld, stitch, remove degenerate and duplicate
faces, split non-manifold edges and vertices, orient outward, drop tiny components, fill holes, remove
self-intersections), remesh within --tolerance of the repaired input (isotropic at --target-edge, or
curvature-adaptive with --adaptive) and verify (closed, oriented, no self-intersections, Betti numbers
and markers kept; quality bar reported). If a required check fails nothing is written and the message
says which check failed and why. A non-orientable input is refused; open sheets that enclose no
volume are dropped and reported (--refuse-open-sheets refuses them; --keep-sheets keeps them open:
trimmed back a little where they reach a closed surface, remeshed with their boundary kept, checked
to be manifold, oriented and free of intersections; the output is then not closed, and cellmesh
tetmesh embeds them as internal facets).

--recipe gamer runs BlendGAMer's recipe instead: smooth 15; decimate by edge length (rate 1.5, 5
iterations); smooth 15; decimate (rate 1.0, 5 iterations); smooth 20; normal smoothing K=1.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

#: inputs with more faces than this show a progress display
PROGRESS_FACES = 100_000


def add_arguments(p: argparse.ArgumentParser) -> None:
    from ..recipes import RECIPES

    p.add_argument("input", metavar="IN", help="input surface mesh")
    p.add_argument("output", metavar="OUT", help="output surface mesh; its extension picks the format")
    p.add_argument("--recipe", choices=sorted(RECIPES), help="run a named recipe of conditioning steps instead")
    p.add_argument("--target-edge", metavar="L", type=float,
                   help="target edge length in mesh units (default: the repaired input's mean edge length)")
    p.add_argument("--tolerance", metavar="T",
                   help="largest allowed distance from the repaired input: a length, or a percentage of the "
                        "bounding-box diagonal such as 0.5%% (default 0.5%%)")
    p.add_argument("--adaptive", action="store_true",
                   help="curvature-adaptive edge lengths (smaller where the surface bends)")
    p.add_argument("--min-marker-width", metavar="W", type=float,
                   help="parts of marker regions narrower than W times the target edge length (slivers and specks of "
                        "a voxel labelling) take their neighbours' marker before remeshing; no marker id is ever lost "
                        "(default 0.5; 0 keeps every region as it is)")
    p.add_argument("--refuse-open-sheets", action="store_true",
                   help="refuse a mesh with open components that enclose no volume instead of dropping them "
                        "(they are always reported)")
    p.add_argument("--keep-sheets", action="store_true",
                   help="keep open sheets (open components that enclose no volume) instead of dropping them: the "
                        "output is then not closed; cellmesh tetmesh embeds them as internal facets")
    p.add_argument("--sheet-gap", metavar="G", type=float, default=0.02,
                   help="with --keep-sheets: clearance kept between a sheet and the closed surfaces it reaches, in "
                        "mean edge lengths of the sheets (default %(default)s)")
    p.add_argument("--report", metavar="JSON", help="write the full report (every stage and check) as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress, no summary")


def _progress(show: bool, n_faces: int):
    """A rich progress display over the pipeline's stages when ``show``, else a no-op."""
    import contextlib

    if not show:
        return contextlib.nullcontext(lambda i, n, name: None)
    from rich.progress import BarColumn, Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

    progress = Progress(SpinnerColumn(), TextColumn("{task.description}"), BarColumn(), TextColumn("{task.completed}/{task.total}"),
                        TimeElapsedColumn(), transient=True)

    @contextlib.contextmanager
    def run():
        with progress:
            task = progress.add_task(f"conditioning {n_faces} faces", total=3)

            def on_stage(i, n, name):
                progress.update(task, completed=i, total=n, description=f"{name} ({n_faces} faces in)")

            yield on_stage
            progress.update(task, completed=3)

    return run()


def _run_recipe(args, mesh) -> int:
    import sys

    from .. import condition, info, write
    from ..io.atomic import atomic_path
    from ..marking import format_region_changes
    from ._common import format_report, report_dict

    show = not args.quiet and sys.stderr.isatty()

    def on_step(i, n, step):
        if show:
            print(f"[{i + 1}/{n}] {step.operation} {step.options}", file=sys.stderr, flush=True)

    out, report = condition(mesh, recipe=args.recipe, on_step=on_step)
    write(out, args.output)
    if args.report:
        d = {"recipe": report.recipe, "seconds": report.seconds,
             "steps": [{"operation": s.operation, "options": s.options, "seconds": s.seconds,
                        "report": report_dict(s.report)} for s in report.steps]}
        with atomic_path(Path(args.report)) as tmp:
            tmp.write_text(json.dumps(d, indent=1, default=str))
    if not args.quiet:
        before, after = info(mesh, self_intersections=False), info(out)
        print(f"wrote {args.output}: {out.n_vertices} vertices, {out.n_faces} faces "
              f"({mesh.n_vertices}, {mesh.n_faces} before) in {report.seconds:.2f} s")
        for s in report.steps:
            print(f"  {s.operation:15s} {s.seconds:6.2f} s  {format_report(s.report)}")
        print(f"  angles: min {before.angle_min_deg:.1f}° → {after.angle_min_deg:.1f}°, "
              f"std {before.angle_std_deg:.1f}° → {after.angle_std_deg:.1f}°; "
              f"Betti {before.betti} → {after.betti}; self-intersecting faces {after.n_self_intersecting_faces}")
        for line in format_region_changes(report.marker_regions_before, report.marker_regions_after):
            print(f"  {line}")
    return 0


def pipeline_report_dict(report) -> dict:
    """The default pipeline's report as plain JSON-ready data."""
    from ._common import report_dict

    v = report.verification
    return {
        "target_edge_length": report.target_edge_length,
        "tolerance": report.tolerance,
        "seconds": report.seconds,
        "repair": report_dict(report.repair),
        "remesh": report_dict(report.remesh),
        "open_sheets": report.open_sheets,
        "sheets": report_dict(report.sheets) if report.sheets is not None else None,
        "verification": {"ok": v.ok, "quality_ok": v.quality_ok, "figures": v.figures,
                         "checks": [{"name": c.name, "passed": c.passed, "required": c.required, "detail": c.detail}
                                    for c in v.checks]},
    }


def run(args: argparse.Namespace) -> int:
    import os
    import sys

    from .. import condition, read, write
    from ..exceptions import InvalidArgumentError
    from ..io.atomic import atomic_path
    from ..marking import format_region_changes

    if os.path.abspath(args.input) == os.path.abspath(args.output):
        raise InvalidArgumentError(f"{args.output}: output is the input; give another OUT so the input is kept")
    mesh = read(args.input)
    if args.recipe is not None:
        if (args.target_edge is not None or args.tolerance is not None or args.adaptive or args.refuse_open_sheets
                or args.keep_sheets or args.min_marker_width is not None):
            raise InvalidArgumentError("--target-edge, --tolerance, --adaptive, --min-marker-width, --refuse-open-sheets "
                                       "and --keep-sheets belong to the default pipeline, not to --recipe")
        return _run_recipe(args, mesh)
    if args.keep_sheets and args.refuse_open_sheets:
        raise InvalidArgumentError("--keep-sheets and --refuse-open-sheets contradict each other; give one")
    show = not args.quiet and sys.stderr.isatty() and mesh.n_faces > PROGRESS_FACES
    with _progress(show, mesh.n_faces) as on_stage:
        out, report = condition(mesh, target_edge_length=args.target_edge, tolerance=args.tolerance,
                                adaptive=args.adaptive, on_stage=on_stage,
                                open_sheets="keep" if args.keep_sheets else "refuse" if args.refuse_open_sheets else "drop",
                                sheet_gap=args.sheet_gap,
                                remesh_options=None if args.min_marker_width is None
                                else {"min_marker_width": args.min_marker_width})
    write(out, args.output)
    if args.report:
        with atomic_path(Path(args.report)) as tmp:
            tmp.write_text(json.dumps(pipeline_report_dict(report), indent=1, default=str))
    if not args.quiet:
        f = report.verification.figures
        print(f"wrote {args.output}: {out.n_vertices} vertices, {out.n_faces} faces "
              f"({mesh.n_vertices}, {mesh.n_faces} before) in {report.total_seconds:.2f} s "
              f"(repair {report.seconds['repair']:.2f}, remesh {report.seconds['remesh']:.2f}, "
              f"verify {report.seconds['verify']:.2f})")
        print(f"  target edge length {report.target_edge_length:.4g}, tolerance {report.tolerance:.4g}")
        changes = report.repair.changes
        if changes:
            print("  repair: " + ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in changes.items()))
        for s in report.repair.open_sheets:
            verb = "dropped" if s["dropped"] else "kept"
            print(f"  {verb} an open sheet that encloses no volume: {s['n_faces']} faces, area {s['area']:.4g}")
        if report.sheets is not None:
            sp = report.sheets
            print(f"  sheets: area {sp.area_before:.4g} → {sp.area_after:.4g} before remeshing (trimmed "
                  f"{sp.area_trimmed:.4g} within {sp.gap:.3g} of closed surfaces, {sp.vertices_pushed} vertices "
                  f"moved off them, {sp.self_intersecting_pairs_removed} self-intersecting pairs removed)")
        for line in format_region_changes(report.marker_regions_before, report.marker_regions_after):
            print(f"  {line}")
        for c in report.verification.checks:
            print(f"  {c}")
        if f.get("betti") is not None:
            print(f"  Betti numbers {f['betti']}")
    return 0


def main(argv: list[str] | None = None) -> int:
    from . import verb_main

    return verb_main("condition", argv)
