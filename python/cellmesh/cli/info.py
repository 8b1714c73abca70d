"""Report counts, defects, topology (Betti numbers) and quality of a surface mesh.

Counts are of the mesh as read, with exactly coincident vertices welded (identical coordinates;
nothing else is compared) and polygons triangulated.
"""

from __future__ import annotations

import argparse
import json
import sys


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("file", metavar="FILE", help="surface mesh (.off .obj .ply .stl, or any meshio format)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the text report")
    p.add_argument(
        "--no-self-intersections",
        action="store_true",
        help="skip the self-intersection search (the slowest part on large meshes)",
    )


def run(args: argparse.Namespace) -> int:
    from .. import info, read
    from ..report import format_info

    mesh = read(args.file)
    i = info(mesh, self_intersections=not args.no_self_intersections)
    if args.json:
        d = i.to_dict()
        d["file"] = str(args.file)
        json.dump(d, sys.stdout, allow_nan=False)
        sys.stdout.write("\n")
    else:
        print(format_info(i, str(args.file)))
    return 0


def main(argv: list[str] | None = None) -> int:
    from . import verb_main

    return verb_main("info", argv)
