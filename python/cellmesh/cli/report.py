"""Write a self-contained HTML quality report (renders, angle and tet-quality histograms, tables, checks).

    cellmesh report raw.obj -o report.html                 # one surface: what it is and what is wrong
    cellmesh report raw.obj conditioned.ply -o report.html # before and after (checks: verify after vs before)
    cellmesh report out/dolfinx/mesh.xdmf -o tets.html     # a tet mesh exported by cellmesh (.xdmf .msh .vtu)

MESH2, when given, is the same surface after processing; the checks are then those of cellmesh's
verification (closed, oriented, no self-intersections, topology and markers kept, quality bar). The
figures are PNGs embedded in the file, so the report can be mailed as it is. The length unit comes
from --unit, else from a provenance.json beside the mesh, else it is called "mesh units".
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("meshes", metavar="MESH", nargs="+", help="a surface mesh or a tet mesh; a second surface is the 'after'")
    p.add_argument("-o", "--output", metavar="HTML", required=True, help="the report file to write")
    p.add_argument("--unit", help="length unit of the meshes for the labels: nm or um")
    p.add_argument("--title", help="title of the report (default: the file names)")
    p.add_argument("--quiet", action="store_true", help="print nothing on success")


def _unit_beside(path: Path) -> str | None:
    prov = path.parent / "provenance.json"
    try:
        return json.loads(prov.read_text())["parameters"]["output"]["unit"]
    except (OSError, ValueError, KeyError, TypeError):
        return None


def run(args: argparse.Namespace) -> int:
    from .. import read, verify, validate
    from ..exceptions import InvalidArgumentError, MeshFileNotFoundError
    from ..htmlreport import SurfaceStages, report_html
    from ..io.atomic import atomic_path
    from ..tetio import is_tet_mesh_file, read_tet_mesh
    from ..units import unit_label

    if len(args.meshes) > 2:
        raise InvalidArgumentError("give one mesh, or a mesh before and after processing")
    paths = [Path(m) for m in args.meshes]
    for p in paths:
        if not p.exists():
            raise MeshFileNotFoundError(f"{p}: no such file; check the path")
    tets = [p for p in paths if is_tet_mesh_file(p)]
    surfs = [p for p in paths if p not in tets]
    if len(tets) > 1:
        raise InvalidArgumentError("give at most one tet mesh")
    unit = args.unit or next((u for u in (_unit_beside(p) for p in paths) if u), None)
    u = unit_label(unit) if unit else "mesh units"
    checks = []
    stages = []
    if surfs:
        meshes = [read(p) for p in surfs]
        name = surfs[0].stem
        if len(meshes) == 2:
            stages.append(SurfaceStages(name, [(f"before ({surfs[0].name})", meshes[0]), (f"after ({surfs[1].name})", meshes[1])]))
            for c in verify(meshes[1], meshes[0]).checks:
                checks.append({"stage": f"{surfs[1].name} vs {surfs[0].name}", "name": c.name, "passed": bool(c.passed),
                               "required": bool(c.required), "detail": c.detail})
        else:
            stages.append(SurfaceStages(name, [(surfs[0].name, meshes[0])]))
            v = validate(meshes[0])
            checks.append({"stage": surfs[0].name, "name": "valid for meshing", "passed": bool(v.ok), "required": True,
                           "detail": "; ".join(v.problems) if v.problems else
                           "a closed, consistently oriented 2-manifold without self-intersections"})
    tet = read_tet_mesh(tets[0]) if tets else None
    if tet is not None:
        from ..algorithms import tet_quality

        q = tet_quality(tet)
        n_bad = int((q.volumes <= 0).sum())
        checks.append({"stage": tets[0].name, "name": "positive tets", "passed": n_bad == 0, "required": True,
                       "detail": f"{n_bad} of {tet.n_tets} tets have zero or negative volume"})
        checks.append({"stage": tets[0].name, "name": "min dihedral", "passed": q.min_dihedral_deg >= 5.0, "required": False,
                       "detail": f"smallest dihedral angle {q.min_dihedral_deg:.1f}° (bar 5°)"})
    title = args.title or "cellmesh report: " + ", ".join(p.name for p in paths)
    html = report_html(title=title, surfaces=stages, unit=u, tet=tet, checks=checks,
                       intro="Files: " + ", ".join(str(p) for p in paths) + ".")
    out = Path(args.output)
    with atomic_path(out) as tmp:
        tmp.write_text(html, encoding="utf-8")
    if not args.quiet:
        print(f"wrote {out}")
    return 0


def main(argv: list[str] | None = None) -> int:
    from . import verb_main

    return verb_main("report", argv)
