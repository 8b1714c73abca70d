"""Decimate a surface mesh by vertex removal (GAMer 2), keeping topology and markers.

Select vertices by flatness (--flatness R1: λ2/λ1 < R1) and/or by edge length (--edge-length-ratio
R2: longest incident edge / mean edge length < R2); each iteration removes an independent set and
re-triangulates the holes, lowest valence first.
"""

from __future__ import annotations

import argparse

from ._common import add_in_out, add_mask, load_mask, run_transform


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_in_out(p)
    p.add_argument("--flatness", type=float, metavar="R1", help="select vertices with λ2/λ1 < R1 (flat regions)")
    p.add_argument("--edge-length-ratio", type=float, metavar="R2",
                   help="select vertices whose longest edge is below R2 × the mean edge length (dense regions)")
    p.add_argument("--selection", choices=["all", "any"], default="all",
                   help="with both criteria: a vertex must meet all or any (default: %(default)s)")
    p.add_argument("--rings", type=int, default=2, help="rings of the local structure tensor (default: %(default)s)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--target-ratio", type=float, metavar="R", help="stop once this fraction of the vertices is left")
    g.add_argument("--target-faces", type=int, metavar="N", help="stop once at most N faces are left")
    p.add_argument("--iterations", type=int, default=1, help="select-and-remove passes (default: %(default)s)")
    p.add_argument("--no-smooth-after", action="store_true", help="do not re-condition around removed vertices")
    p.add_argument("--max-normal-deviation", type=float, default=90.0, metavar="DEG",
                   help="refuse new faces turned more than DEG from the removed fan's normal (default: %(default)s)")
    p.add_argument("--no-preserve-volume", action="store_true",
                   help="do not restore the closed components' volumes after removal")
    add_mask(p, "--vertex-mask", "vertices (only these may be removed)")


def run(args: argparse.Namespace) -> int:
    from ..conditioning import decimate

    return run_transform(args, decimate, flatness=args.flatness, edge_length_ratio=args.edge_length_ratio,
                         selection=args.selection, rings=args.rings, target_ratio=args.target_ratio,
                         target_faces=args.target_faces, iterations=args.iterations,
                         smooth_after=not args.no_smooth_after, max_normal_deviation_deg=args.max_normal_deviation,
                         preserve_volume=not args.no_preserve_volume, vertex_mask=load_mask(args.vertex_mask))


def main(argv: list[str] | None = None) -> int:
    from . import verb_main

    return verb_main("decimate", argv)
