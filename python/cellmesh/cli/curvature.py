"""Estimate per-vertex curvature (MDSB or jets): vertex fields, PNG figures, simulation inputs.

OUT (.vtu, or any meshio format with point data) gets the point arrays mean, gaussian, k1, k2
(1/length, gaussian 1/length^2), dir1, dir2, normal, area and flags, and the face markers as the
cell array "marker". --png draws the mesh coloured by --field with a colour bar, the colour range
clipped to the --clip percentiles; --compare-png draws MDSB and jets side by side with a
histogram of their difference (GAMer 2's Fig. S1); --function writes the mean curvature as a
vertex function for dolfinx (.xdmf, read with cellmesh.fenicsx.load_vertex_function), legacy
DOLFIN (.xml) or SMART (.h5).
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path


def _clip(text: str) -> tuple[float, float]:
    try:
        lo, hi = (float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LOW,HIGH percentiles such as 5,95, got {text!r}") from None
    if not (0 <= lo < hi <= 100):
        raise argparse.ArgumentTypeError(f"percentiles must satisfy 0 <= LOW < HIGH <= 100, got {text!r}")
    return lo, hi


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("input", metavar="IN", help="input surface mesh (.off .obj .ply .stl or a meshio format)")
    p.add_argument("output", metavar="OUT", help="output mesh with the curvature as point data (.vtu recommended)")
    p.add_argument("--method", choices=["mdsb", "jets"], default="mdsb", help="estimator (default: %(default)s)")
    p.add_argument("--degree", type=int, default=2, help="jet degree 2-4 (default: %(default)s)")
    p.add_argument("--rings", type=int, default=2, help="rings of the jet neighbourhood (default: %(default)s)")
    p.add_argument("--radius", type=float, metavar="R", help="jet neighbourhood radius in mesh units instead of rings")
    p.add_argument("--smoothing", type=int, default=0, help="rounds of averaging over neighbours (default: %(default)s)")
    p.add_argument("--sign", choices=["convex-positive", "convex-negative"], default="convex-positive",
                   help="sign convention; GAMer 2 uses convex-negative (default: %(default)s)")
    p.add_argument("--png", metavar="PATH", help="also draw the mesh coloured by --field with a colour bar")
    p.add_argument("--field", choices=["mean", "gaussian", "k1", "k2"], default="mean",
                   help="field of --png and --compare-png (default: %(default)s)")
    p.add_argument("--clip", type=_clip, default=(5.0, 95.0), metavar="LOW,HIGH",
                   help="colour range as percentiles of the field (default: 5,95)")
    p.add_argument("--length-unit", default="length", metavar="UNIT",
                   help="the mesh's length unit, for the colour bars: 'um' gives 1/um (default: %(default)s)")
    p.add_argument("--compare-png", metavar="PATH",
                   help="also draw MDSB vs jets with a histogram of their difference (Fig. S1 of GAMer 2)")
    p.add_argument("--function", metavar="PATH",
                   help="also write the mean curvature as a vertex function: .xdmf (dolfinx), .xml (DOLFIN), .h5 (SMART)")
    p.add_argument("--report", metavar="JSON", help="also write the curvature report as JSON to this file")
    p.add_argument("--quiet", action="store_true", help="print nothing on success")


def write_point_data(mesh, fields: dict, path: Path) -> None:
    """Write ``mesh`` with per-vertex ``fields`` through meshio, atomically."""
    import meshio
    import numpy as np

    from ..exceptions import MeshIOError
    from ..io.atomic import atomic_path

    out = meshio.Mesh(mesh.vertices, [("triangle", mesh.faces.astype(np.int64))],
                      point_data={k: np.asarray(v) for k, v in fields.items()},
                      cell_data={"marker": [mesh.markers.astype(np.int32)]})
    try:
        with atomic_path(path) as tmp:
            meshio.write(str(tmp), out, file_format=None if path.suffix else "vtu")
    except (KeyError, ValueError) as e:  # meshio: unknown extension
        raise MeshIOError(f"{path}: cannot write point data in this format ({e}); use .vtu") from None


def run(args: argparse.Namespace) -> int:
    from .. import read
    from ..curvature import curvature
    from ..exceptions import InvalidArgumentError
    from ..io.atomic import atomic_path

    if os.path.abspath(args.input) == os.path.abspath(args.output):
        raise InvalidArgumentError(f"{args.output}: output is the input; give another OUT so the input is kept")
    mesh = read(args.input)
    c = curvature(mesh, method=args.method, rings=args.rings, radius=args.radius, degree=args.degree,
                  smoothing=args.smoothing, sign=args.sign)
    out = Path(args.output)
    write_point_data(mesh, c.point_data(), out)
    written = [str(out)]
    if args.png:
        from ..curvature import FIELDS
        from ..figures import render_field

        unit = FIELDS[args.field].replace("L", args.length_unit)
        label = {"mean": "mean curvature", "gaussian": "Gaussian curvature", "k1": "k1", "k2": "k2"}[args.field]
        render_field(mesh, c.field(args.field), args.png, label=label, units=unit, clip=args.clip,
                     title=f"{Path(args.input).name}: {args.method.upper()}")
        written.append(args.png)
    stats = None
    if args.compare_png:
        from ..figures import curvature_comparison

        opts = dict(rings=args.rings, radius=args.radius, degree=args.degree, smoothing=args.smoothing, sign=args.sign)
        stats = curvature_comparison(mesh, args.compare_png, field=args.field, clip=args.clip,
                                     length_unit=args.length_unit, jets_options=opts,
                                     mdsb_options=dict(smoothing=args.smoothing, sign=args.sign))
        written.append(args.compare_png)
    if args.function:
        from ..export.vertex_function import export_vertex_function

        written += [str(p) for p in export_vertex_function(mesh, c.mean, args.function)]
    if args.report:
        from dataclasses import asdict

        d = asdict(c.report)
        if stats is not None:
            d["mdsb_minus_jets"] = stats
        with atomic_path(Path(args.report)) as tmp:
            tmp.write_text(json.dumps(d, indent=1))
        written.append(args.report)
    if not args.quiet:
        r = c.report
        print(f"wrote {', '.join(written)}")
        print(f"  {r.method} curvature of {r.n_vertices} vertices: mean {r.mean_min:.4g} to {r.mean_max:.4g}, "
              f"gaussian {r.gaussian_min:.4g} to {r.gaussian_max:.4g} (1/length, 1/length^2; {r.sign})")
        print(f"  integral of gaussian curvature {r.total_gaussian_curvature:.9g} "
              f"(2*pi*chi = {2 * 3.141592653589793 * r.euler_characteristic:.9g}); "
              f"{r.n_boundary_vertices} boundary, {r.n_filled_vertices} filled vertices")
        if stats is not None:
            print(f"  MDSB - jets ({args.field}): median {stats['median']:.4g}, std {stats['std']:.4g}, "
                  f"correlation {stats['correlation']:.4f}")
    return 0


def main(argv: list[str] | None = None) -> int:
    from . import verb_main

    return verb_main("curvature", argv)
