"""Smooth a surface mesh with GAMer 2's angle-weighted smoothing, LST damping and edge flips.

Every vertex moves unless --boundary fixed pins open and marker boundaries; markers are kept.
"""

from __future__ import annotations

import argparse

from ._common import add_in_out, add_mask, load_mask, run_transform


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_in_out(p)
    p.add_argument("--iterations", type=int, default=10, help="smoothing iterations (default: %(default)s)")
    p.add_argument("--rings", type=int, default=2, help="rings of the local structure tensor (default: %(default)s)")
    p.add_argument("--no-lst", action="store_true", help="do not damp moves by the local structure tensor")
    p.add_argument("--no-flips", action="store_true", help="do not flip edges between iterations")
    p.add_argument("--feature-angle", type=float, metavar="DEG",
                   help="keep ridges: vertices on edges with a dihedral above DEG slide along them")
    p.add_argument("--boundary", choices=["slide", "fixed"], default="slide",
                   help="open and marker boundaries slide along their curve or stay fixed (default: %(default)s)")
    p.add_argument("--no-preserve-volume", action="store_true",
                   help="let closed components shrink (by default each keeps its enclosed volume)")
    p.add_argument("--no-angle-guard", action="store_true",
                   help="allow moves that push a face's smallest angle below the mesh's starting minimum")
    add_mask(p, "--vertex-mask", "vertices")


def run(args: argparse.Namespace) -> int:
    from ..conditioning import smooth

    return run_transform(args, smooth, iterations=args.iterations, rings=args.rings, lst_damping=not args.no_lst,
                         flips=not args.no_flips, feature_angle_deg=args.feature_angle, boundary=args.boundary,
                         preserve_volume=not args.no_preserve_volume, vertex_mask=load_mask(args.vertex_mask),
                         guard_min_angle=not args.no_angle_guard)


def main(argv: list[str] | None = None) -> int:
    from . import verb_main

    return verb_main("smooth", argv)
