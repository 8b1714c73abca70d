"""Refine a surface mesh: split every face 1→4, or every edge longer than a length.

Neighbouring faces are closed conformingly (no T-junctions); new vertices lie on a smooth
interpolating surface (modified butterfly) or at edge midpoints; markers are inherited.
"""

from __future__ import annotations

import argparse

from ._common import add_in_out, add_mask, load_mask, run_transform


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_in_out(p)
    g = p.add_mutually_exclusive_group()
    g.add_argument("--max-edge-length", type=float, metavar="L",
                   help="split edges longer than L (repeating) instead of every face")
    add_mask(g, "--faces", "faces (split 1→4)")
    p.add_argument("--max-rounds", type=int, default=16, help="rounds of --max-edge-length splitting (default: %(default)s)")
    p.add_argument("--placement", choices=["butterfly", "midpoint"], default="butterfly",
                   help="where new vertices go (default: %(default)s)")
    p.add_argument("--two-split", choices=["best_diagonal", "promote"], default="best_diagonal",
                   help="closure of faces with two split edges (default: %(default)s)")


def run(args: argparse.Namespace) -> int:
    from ..conditioning import refine

    return run_transform(args, refine, faces=load_mask(args.faces), max_edge_length=args.max_edge_length, max_rounds=args.max_rounds,
                         placement=args.placement, two_split=args.two_split)


def main(argv: list[str] | None = None) -> int:
    from . import verb_main

    return verb_main("refine", argv)
