"""The ``cellmesh`` command: ``cellmesh VERB IN OUT``.

Each verb is a module with ``add_arguments(parser)``, ``run(args) -> int`` and ``main(argv=None)``,
listed once in :data:`VERBS`. Errors cellmesh raises on purpose become one line on stderr and
exit code 1; the library itself never prints or exits.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from ..exceptions import CellmeshError

#: verb → (module, one-line help)
VERBS: dict[str, tuple[str, str]] = {
    "info": ("cellmesh.cli.info", "report counts, defects, topology and quality of a surface mesh"),
    "convert": ("cellmesh.cli.convert", "convert a surface mesh between formats, keeping markers"),
    "smooth": ("cellmesh.cli.smooth", "angle-weighted smoothing with LST damping and edge flips (GAMer 2)"),
    "smooth-normals": ("cellmesh.cli.smooth_normals", "anisotropic normal smoothing with parameter K (GAMer 2)"),
    "decimate": ("cellmesh.cli.decimate", "decimate by vertex removal, keeping topology and markers (GAMer 2)"),
    "condition": ("cellmesh.cli.condition", "repair → remesh → verify in one command (or --recipe gamer)"),
    "refine": ("cellmesh.cli.refine", "split faces 1→4 or long edges, new vertices on a smooth surface"),
    "fill-holes": ("cellmesh.cli.fill_holes", "close boundary loops with faired patches"),
    "mark": ("cellmesh.cli.mark", "mark a boundary region (near a patch, from a label volume, in a shape, listed faces) with a named id"),
    "tetmesh": ("cellmesh.cli.tetmesh", "tetrahedralize nested surfaces (TetGen) with region/boundary markers; export for FEniCSx, Gmsh, VTK, DOLFIN"),
    "mesh": ("cellmesh.cli.mesh", "the main job: surfaces or a label volume → tet mesh, every export, report.html, provenance"),
    "report": ("cellmesh.cli.report", "write a self-contained HTML quality report of a mesh (or of one before and after)"),
}


def build_parser() -> argparse.ArgumentParser:
    from .. import __version__

    p = argparse.ArgumentParser(
        prog="cellmesh",
        description="Turn segmentation meshes of cells into simulation-ready meshes.",
    )
    p.add_argument("--version", action="version", version=f"cellmesh {__version__}")
    sub = p.add_subparsers(dest="verb", metavar="VERB")
    sub.required = True
    for verb, (modname, help_) in VERBS.items():
        mod = importlib.import_module(modname)
        sp = sub.add_parser(verb, help=help_, description=mod.__doc__.strip().splitlines()[0] if mod.__doc__ else help_)
        mod.add_arguments(sp)
        sp.set_defaults(_run=mod.run)
    return p


def run_guarded(func, args) -> int:
    """Run a verb; turn cellmesh's own errors into one line on stderr and exit code 1."""
    try:
        return int(func(args) or 0)
    except CellmeshError as e:
        print(f"cellmesh {args.verb}: error: {e}", file=sys.stderr)
        return 1
    except OSError as e:  # e.g. an output folder that cannot be written
        where = f"{e.filename}: " if getattr(e, "filename", None) else ""
        print(f"cellmesh {args.verb}: error: {where}{e.strerror or e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"cellmesh {args.verb}: interrupted", file=sys.stderr)
        return 130


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    return run_guarded(args._run, args)


def verb_main(verb: str, argv: list[str] | None) -> int:
    """``main`` of one verb module: parse only that verb's arguments."""
    return main([verb, *(sys.argv[1:] if argv is None else argv)])
