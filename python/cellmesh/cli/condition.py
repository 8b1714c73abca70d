"""Condition a surface mesh for simulation in one command.

--recipe gamer runs BlendGAMer's recipe: smooth 15; decimate by edge length (rate 1.5, 5
iterations); smooth 15; decimate (rate 1.0, 5 iterations); smooth 20; normal smoothing K=1. The
default pipeline (repair → remesh → verify) comes in a later version.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def add_arguments(p: argparse.ArgumentParser) -> None:
    from ..recipes import RECIPES

    p.add_argument("input", metavar="IN", help="input surface mesh")
    p.add_argument("output", metavar="OUT", help="output surface mesh; its extension picks the format")
    p.add_argument("--recipe", choices=sorted(RECIPES), help="run a named recipe of conditioning steps")
    p.add_argument("--report", metavar="JSON", help="write the step-by-step report as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress, no summary")


def run(args: argparse.Namespace) -> int:
    import os
    import sys

    from .. import condition, info, read, write
    from ..exceptions import InvalidArgumentError
    from ..io.atomic import atomic_path
    from ._common import format_report, report_dict

    if os.path.abspath(args.input) == os.path.abspath(args.output):
        raise InvalidArgumentError(f"{args.output}: output is the input; give another OUT so the input is kept")
    if args.recipe is None:
        raise InvalidArgumentError(
            "the default pipeline (repair → remesh → verify) is not available in this version yet; "
            "use --recipe gamer")
    mesh = read(args.input)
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
    return 0


def main(argv: list[str] | None = None) -> int:
    from . import verb_main

    return verb_main("condition", argv)
