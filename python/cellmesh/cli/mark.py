"""Mark a boundary region (a PSD, a contact site) of a surface mesh with a named marker id.

Selectors: --near PATCH [--distance D], --labels VOLUME --label K [--voxel-size X,Y,Z --unit nm|um],
--inside SHAPE, --faces JSON. Several selectors intersect; put --or, --and or --minus between two
of them to combine them otherwise (left to right, no precedence):

  cellmesh mark pm.obj out.ply --name PSD --id 11 --near psd.obj
  cellmesh mark pm.obj out.ply --name PSD --id 11 --near psd.obj --minus --inside sphere:0,0,0,0.2
  cellmesh mark pm.obj out.ply --name PSD --id 11 --labels seg.tif --label 7 --voxel-size 8,8,40 --unit nm
  cellmesh mark nmj.obj out.obj --faces nmj.regions.json --id 5      # every named region, ids 5, 6, ...

SHAPE is sphere:x,y,z,r, box:x0,y0,z0,x1,y1,z1 or plane:px,py,pz,nx,ny,nz (the half-space the normal
points to). A JSON file of {name: [indices]} marks every region it names (ids from --id, default one
more than the largest in use, in file order); overlapping regions are an error naming them unless
--priority a,b,c says which wins (earlier wins). An existing id or name is refused unless
--overwrite; a selection without faces is an error. The input file is never modified.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ._common import add_in_out, format_report, report_dict


class _Term(argparse.Action):
    """Record selectors and operators in command-line order in ``namespace.terms``."""

    def __call__(self, parser, namespace, values, option_string=None):
        terms = list(getattr(namespace, "terms", None) or [])
        terms.append((self.dest, values))
        namespace.terms = terms


def _floats(text: str, n: tuple[int, ...], what: str) -> list[float]:
    from ..exceptions import InvalidArgumentError

    try:
        vals = [float(x) for x in text.split(",")]
    except ValueError:
        raise InvalidArgumentError(f"{what} {text!r}: expected comma-separated numbers") from None
    if len(vals) not in n:
        raise InvalidArgumentError(f"{what} {text!r}: expected {' or '.join(map(str, n))} numbers")
    return vals


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.description = __doc__
    add_in_out(p)
    p.add_argument("--name", help="name of the region (e.g. PSD); not with a {name: indices} --faces file")
    p.add_argument("--id", type=int, help="marker id of the region (a positive integer); with a {name: indices} "
                   "--faces file, the first id")
    p.add_argument("--color", metavar="RGB", help="colour stored in the marker table: r,g,b[,a] in 0..1 or #rrggbb")
    g = p.add_argument_group("selectors (several intersect unless --or / --minus stands between them)")
    g.add_argument("--near", metavar="PATCH", action=_Term,
                   help="faces within --distance of the patch mesh whose closest patch point is not on its border")
    g.add_argument("--distance", type=float, metavar="D",
                   help="for --near (default: one local edge length, see the docs)")
    g.add_argument("--labels", metavar="VOLUME", action=_Term,
                   help="faces next to voxels of --label in a label volume (.npy, .tif, .mrc); voxel centres at index × size")
    g.add_argument("--label", metavar="K", help="label(s) for --labels: K or K1,K2")
    g.add_argument("--voxel-size", metavar="X,Y,Z", default="1", help="voxel size for --labels (default: 1)")
    g.add_argument("--unit", choices=["nm", "um"], help="unit of --voxel-size (default: mesh units)")
    g.add_argument("--mesh-unit", choices=["nm", "um"], default="um", help="unit of the mesh (default: um)")
    g.add_argument("--origin", metavar="X,Y,Z", default="0,0,0",
                   help="centre of voxel (0,0,0) for --labels, in --unit (default: 0,0,0)")
    g.add_argument("--inside", metavar="SHAPE", action=_Term,
                   help="faces whose centroid is in sphere:x,y,z,r | box:x0,y0,z0,x1,y1,z1 | plane:px,py,pz,nx,ny,nz")
    g.add_argument("--faces", metavar="JSON", action=_Term,
                   help="a JSON list of face indices, or a {name: [indices]} file (marks every named region)")
    g.add_argument("--marker", metavar="ID|NAME", action=_Term, help="faces that already carry this marker")
    for op, text in (("and", "intersect with the next selector (the default)"), ("or", "union with the next selector"),
                     ("minus", "remove the next selector's faces")):
        g.add_argument(f"--{op}", nargs=0, action=_Term, help=text)
    p.add_argument("--priority", metavar="A,B,C", help="which overlapping regions of a {name: indices} file win (earlier wins)")
    p.add_argument("--grow", type=int, default=0, metavar="N", help="grow the region by N vertex rings (default: 0)")
    p.add_argument("--shrink", type=int, default=0, metavar="N", help="then shrink it by N vertex rings (default: 0)")
    p.add_argument("--smooth-boundary", action="store_true", help="straighten the region's border")
    p.add_argument("--overwrite", action="store_true", help="replace an existing region with this id or name")
    p.set_defaults(terms=[])


def _load_faces(text: str):
    from ..exceptions import InvalidArgumentError

    try:
        data = json.loads(text) if text.lstrip().startswith(("[", "{")) else json.loads(Path(text).read_text())
    except FileNotFoundError:
        raise InvalidArgumentError(f"{text}: --faces file not found") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise InvalidArgumentError(f"{text}: not JSON ({e})") from None
    if isinstance(data, list):
        return data
    if isinstance(data, dict) and all(isinstance(v, list) for v in data.values()):
        return data
    raise InvalidArgumentError(f"{text}: expected a JSON list of face indices or an object {{name: [indices]}}")


def build_selector(args: argparse.Namespace):
    """The selector expression of the command line, or a ``{name: indices}`` mapping."""
    from .. import select
    from ..exceptions import InvalidArgumentError

    voxel_size = _floats(args.voxel_size, (1, 3), "--voxel-size")
    try:
        labels = None if args.label is None else [int(x) for x in args.label.split(",")]
    except ValueError:
        raise InvalidArgumentError(f"--label {args.label!r}: expected an integer label or K1,K2,...") from None
    expr, op, pending, groups = None, None, False, None
    for kind, value in args.terms:
        if kind in ("and", "or", "minus"):
            if expr is None or pending:
                raise InvalidArgumentError(f"--{kind} must stand between two selectors")
            op, pending = kind, True
            continue
        if kind == "near":
            s = select.near(value, args.distance)
        elif kind == "labels":
            if labels is None:
                raise InvalidArgumentError("--labels needs --label K")
            s = select.labels(value, labels, voxel_size=voxel_size, unit=args.unit, mesh_unit=args.mesh_unit,
                              origin=_floats(args.origin, (3,), "--origin"))
        elif kind == "inside":
            s = select.parse_shape(value)
        elif kind == "marker":
            s = select.marker(int(value) if value.lstrip("-").isdigit() else value)
        else:
            data = _load_faces(value)
            if isinstance(data, dict):
                if groups is not None or len(args.terms) > 1:
                    raise InvalidArgumentError(f"{value}: a {{name: [indices]}} file marks named regions on its own; "
                                               "it cannot be combined with other selectors")
                groups = data
                continue
            s = select.faces(data, name=f"{len(data)} indices from {value}")
        if expr is None:
            expr = s
        else:
            expr = {"and": expr & s, "or": expr | s, "minus": expr - s, None: expr & s}[op]
        op, pending = None, False
    if pending:
        raise InvalidArgumentError(f"--{op} must stand between two selectors")
    if groups is not None:
        return groups
    if expr is None:
        raise InvalidArgumentError("give a selector: --near, --labels, --inside, --faces or --marker")
    if args.distance is not None and not any(k == "near" for k, _ in args.terms):
        raise InvalidArgumentError("--distance belongs to --near")
    return expr


def run(args: argparse.Namespace) -> int:
    import os

    from .. import read, write
    from ..exceptions import InvalidArgumentError
    from ..io.atomic import atomic_path
    from ..marking import mark

    if os.path.abspath(args.input) == os.path.abspath(args.output):
        raise InvalidArgumentError(f"{args.output}: output is the input; give another OUT so the input is kept")
    sel = build_selector(args)
    mesh = read(args.input)
    common = dict(id=args.id, grow=args.grow, shrink=args.shrink, smooth_boundary=args.smooth_boundary,
                  overwrite=args.overwrite, color=None if args.color is None else (
                      args.color if args.color.startswith("#") else _floats(args.color, (3, 4), "--color")))
    if isinstance(sel, dict):
        if args.name is not None:
            raise InvalidArgumentError("--name does not apply to a {name: [indices]} --faces file (names come from it)")
        priority = None if args.priority is None else [s.strip() for s in args.priority.split(",")]
        out, report = mark(mesh, faces=sel, priority=priority, **common)
    else:
        if args.priority is not None:
            raise InvalidArgumentError("--priority applies to a {name: [indices]} --faces file only")
        if args.name is None or args.id is None:
            raise InvalidArgumentError("give --name and --id of the region")
        out, report = mark(mesh, name=args.name, select=sel, **common)
    write(out, args.output)
    if args.report:
        with atomic_path(Path(args.report)) as tmp:
            tmp.write_text(json.dumps(report_dict(report), indent=1, default=str))
    if not args.quiet:
        print(f"wrote {args.output}: {out.n_faces} faces, selector {report.selector}")
        for i, r in report.regions.items():
            print(f"  {i} {r.name}: {r.faces} faces, area {r.area:.6g}, boundary length {r.boundary_length:.6g}")
        extra = {k: v for k, v in report_dict(report).items()
                 if k in ("faces_grown", "faces_shrunk", "faces_smoothed", "faces_taken", "ids_removed", "overwritten")
                 and v}
        if extra:
            print(f"  {format_report(extra)}")
    return 0


def main(argv: list[str] | None = None) -> int:
    from . import verb_main

    return verb_main("mark", argv)
