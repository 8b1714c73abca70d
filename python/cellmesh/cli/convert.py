"""Convert a surface mesh between formats, keeping face markers and their names.

The output format comes from the extension of OUT: .off .obj .ply .stl natively, others
(.vtk .vtu .xdmf .msh .mesh .inp) through meshio. The write is atomic.
"""

from __future__ import annotations

import argparse
import os


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("input", metavar="IN", help="input surface mesh")
    p.add_argument("output", metavar="OUT", help="output file; its extension picks the format")
    p.add_argument("--ply-encoding", choices=["binary_little_endian", "binary_big_endian", "ascii"],
                   default="binary_little_endian", help="PLY encoding (default: %(default)s, bit-exact)")
    p.add_argument("--stl-encoding", choices=["binary", "ascii"], default="binary",
                   help="STL encoding (default: %(default)s)")


def run(args: argparse.Namespace) -> int:
    from .. import read, write
    from ..exceptions import InvalidArgumentError

    if os.path.abspath(args.input) == os.path.abspath(args.output):
        raise InvalidArgumentError(f"{args.output}: output is the input; give another OUT so the input is kept")
    mesh = read(args.input)
    write(mesh, args.output, ply_encoding=args.ply_encoding, stl_encoding=args.stl_encoding)
    print(f"wrote {args.output}: {mesh.n_vertices} vertices, {mesh.n_faces} faces, "
          f"{len(set(mesh.markers.tolist()))} marker id(s)")
    return 0


def main(argv: list[str] | None = None) -> int:
    from . import verb_main

    return verb_main("convert", argv)
