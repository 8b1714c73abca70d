"""Shared plumbing of the verbs that read one mesh, transform it and write another."""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
from pathlib import Path


def add_in_out(p: argparse.ArgumentParser) -> None:
    p.add_argument("input", metavar="IN", help="input surface mesh (.off .obj .ply .stl or a meshio format)")
    p.add_argument("output", metavar="OUT", help="output surface mesh; its extension picks the format")
    p.add_argument("--report", metavar="JSON", help="also write the operation's report as JSON to this file")
    p.add_argument("--quiet", action="store_true", help="print nothing on success")


def add_mask(p: argparse.ArgumentParser, flag: str, what: str) -> None:
    p.add_argument(flag, metavar="FILE", help=f"restrict to these {what}: a .npy of booleans or indices, "
                   "a .json list of indices, or a text file with one index per line")


def load_mask(path: str | None):
    """Read a mask file (see :func:`add_mask`); ``None`` stays ``None``."""
    if path is None:
        return None
    import numpy as np

    from ..exceptions import InvalidArgumentError

    p = Path(path)
    try:
        if p.suffix == ".npy":
            return np.load(p, allow_pickle=False)
        if p.suffix == ".json":
            data = json.loads(p.read_text())
            if not isinstance(data, list):
                raise ValueError("expected a JSON list of indices")
            return np.asarray(data, dtype=np.int64)
        return np.loadtxt(p, dtype=np.int64, ndmin=1)
    except FileNotFoundError:
        raise InvalidArgumentError(f"{p}: mask file not found") from None
    except ValueError as e:
        raise InvalidArgumentError(f"{p}: not a mask ({e})") from None


def report_dict(report) -> dict:
    if dataclasses.is_dataclass(report):
        return dataclasses.asdict(report)
    return dict(report)


def format_report(report) -> str:
    d = report_dict(report)
    return ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in d.items()
                     if (not isinstance(v, (list, dict)) or v) and not k.startswith("marker_regions_"))


def run_transform(args: argparse.Namespace, operation, **options) -> int:
    """Read IN, apply ``operation(mesh, **options) -> (mesh, report)``, write OUT atomically."""
    from .. import read, write
    from ..exceptions import InvalidArgumentError
    from ..io.atomic import atomic_path

    if os.path.abspath(args.input) == os.path.abspath(args.output):
        raise InvalidArgumentError(f"{args.output}: output is the input; give another OUT so the input is kept")
    mesh = read(args.input)
    out, report = operation(mesh, **options)
    write(out, args.output)
    if args.report:
        with atomic_path(Path(args.report)) as tmp:
            tmp.write_text(json.dumps(report_dict(report), indent=1, default=str))
    if not args.quiet:
        print(f"wrote {args.output}: {out.n_vertices} vertices, {out.n_faces} faces ({mesh.n_faces} before)")
        print(f"  {format_report(report)}")
        if getattr(report, "marker_regions_before", None) or getattr(report, "marker_regions_after", None):
            from ..marking import format_region_changes

            for line in format_region_changes(report.marker_regions_before, report.marker_regions_after):
                print(f"  {line}")
    return 0
