"""Fill the holes of a surface mesh with patches that blend in.

Each boundary loop is triangulated without duplicating an edge, refined to the surrounding edge
length and faired. Holes above the given limits are left open and reported.
"""

from __future__ import annotations

import argparse

from ._common import add_in_out, run_transform


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_in_out(p)
    p.add_argument("--max-loop-edges", type=int, metavar="N", help="fill only holes with at most N boundary edges")
    p.add_argument("--max-hole-diameter", type=float, metavar="D", help="fill only holes at most D across")
    p.add_argument("--marker", default="0", metavar="ID|rim",
                   help="marker of the new faces: an integer, or 'rim' for the most common marker around the hole (default: 0)")
    p.add_argument("--patch", choices=["faired", "refined", "triangulation"], default="faired",
                   help="how far the patch is processed (default: %(default)s)")


def run(args: argparse.Namespace) -> int:
    from ..conditioning import fill_holes
    from ..exceptions import InvalidArgumentError

    if args.marker == "rim":
        marker = None
    else:
        try:
            marker = int(args.marker)
        except ValueError:
            raise InvalidArgumentError(f"--marker must be an integer or 'rim', not {args.marker!r}") from None
    return run_transform(args, fill_holes, max_loop_edges=args.max_loop_edges,
                         max_hole_diameter=args.max_hole_diameter, marker=marker, patch=args.patch)


def main(argv: list[str] | None = None) -> int:
    from . import verb_main

    return verb_main("fill-holes", argv)
