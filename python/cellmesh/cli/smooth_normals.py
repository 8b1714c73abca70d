"""Smooth normals with GAMer 2's feature-preserving anisotropic normal smoothing (parameter K).
"""

from __future__ import annotations

import argparse

from ._common import add_in_out, add_mask, load_mask, run_transform


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_in_out(p)
    p.add_argument("--iterations", type=int, default=1, help="iterations (default: %(default)s)")
    p.add_argument("-K", "--k", type=float, default=1.0, dest="k",
                   help="anisotropy: larger keeps sharper features (default: %(default)s)")
    p.add_argument("--boundary", choices=["slide", "fixed"], default="slide",
                   help="open and marker boundaries slide along their curve or stay fixed (default: %(default)s)")
    p.add_argument("--no-preserve-volume", action="store_true",
                   help="let closed components shrink (by default each keeps its enclosed volume)")
    p.add_argument("--no-angle-guard", action="store_true",
                   help="allow moves that push a face's smallest angle below the mesh's starting minimum")
    add_mask(p, "--vertex-mask", "vertices")


def run(args: argparse.Namespace) -> int:
    from ..conditioning import smooth_normals

    return run_transform(args, smooth_normals, iterations=args.iterations, k=args.k, boundary=args.boundary,
                         preserve_volume=not args.no_preserve_volume, vertex_mask=load_mask(args.vertex_mask),
                         guard_min_angle=not args.no_angle_guard)


def main(argv: list[str] | None = None) -> int:
    from . import verb_main

    return verb_main("smooth-normals", argv)
