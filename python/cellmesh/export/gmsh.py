"""Gmsh MSH 4.1 (ASCII) with one named physical group per region and per boundary marker.

Each region id ``r`` is a volume entity ``r`` in physical group ``r`` (dim 3); each boundary marker
``m`` a surface entity ``m`` in physical group ``m`` (dim 2). Names come from the mesh's marker
tables (``region_<r>`` / ``boundary_<m>`` when unnamed). Node and element tags start at 1. All
nodes sit in the block of the first volume entity (Gmsh accepts nodes on any entity).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..exceptions import InvalidArgumentError
from ..io.atomic import atomic_path
from ..mesh import TetMesh


def _bbox(v: np.ndarray) -> str:
    if len(v) == 0:
        return "0 0 0 0 0 0"
    lo, hi = v.min(0), v.max(0)
    return " ".join(repr(float(x)) for x in (*lo, *hi))


def _quote(name: str) -> str:
    return '"' + name.replace('"', "'") + '"'


def write_tet(mesh: TetMesh, path: Path, provenance: str | None = None) -> list[Path]:
    regions = sorted(int(r) for r in np.unique(mesh.regions))
    markers = sorted(int(m) for m in np.unique(mesh.boundary_markers))
    if any(r <= 0 for r in regions) or any(m <= 0 for m in markers):
        raise InvalidArgumentError("Gmsh physical tags must be positive: relabel region/boundary markers <= 0")
    v = mesh.vertices
    tets = mesh.tets.astype(np.int64) + 1
    tris = mesh.boundary_faces.astype(np.int64) + 1
    lines: list[str] = ["$MeshFormat", "4.1 0 8", "$EndMeshFormat"]
    if provenance is not None:  # Gmsh skips sections it does not know
        body = [ln for ln in provenance.splitlines() if not ln.lstrip().startswith("$")]
        lines += ["$Comments", "cellmesh provenance (JSON):", *body, "$EndComments"]
    names = [(2, m, mesh.boundary_table.name_of(m) or f"boundary_{m}") for m in markers]
    names += [(3, r, mesh.region_table.name_of(r) or f"region_{r}") for r in regions]
    lines += ["$PhysicalNames", str(len(names))]
    lines += [f"{d} {t} {_quote(n)}" for d, t, n in names]
    lines += ["$EndPhysicalNames", "$Entities", f"0 0 {len(markers)} {len(regions)}"]
    for m in markers:
        sel = mesh.boundary_markers == m
        lines.append(f"{m} {_bbox(v[np.unique(mesh.boundary_faces[sel])])} 1 {m} 0")
    for r in regions:
        sel = mesh.regions == r
        # bounding surfaces: markers of boundary faces touching this region's tets
        lines.append(f"{r} {_bbox(v[np.unique(mesh.tets[sel])])} 1 {r} 0")
    lines.append("$EndEntities")
    n = len(v)
    lines += ["$Nodes", f"1 {n} 1 {n}", f"3 {regions[0]} 0 {n}"]
    lines += [str(i) for i in range(1, n + 1)]
    lines += [f"{x!r} {y!r} {z!r}" for x, y, z in v.tolist()]
    lines.append("$EndNodes")
    n_el = len(tets) + len(tris)
    lines += ["$Elements", f"{len(markers) + len(regions)} {n_el} 1 {n_el}"]
    tag = 1
    for m in markers:
        blk = tris[mesh.boundary_markers == m]
        lines.append(f"2 {m} 2 {len(blk)}")
        lines += [f"{tag + i} {a} {b} {c}" for i, (a, b, c) in enumerate(blk.tolist())]
        tag += len(blk)
    for r in regions:
        blk = tets[mesh.regions == r]
        lines.append(f"3 {r} 4 {len(blk)}")
        lines += [f"{tag + i} {a} {b} {c} {d}" for i, (a, b, c, d) in enumerate(blk.tolist())]
        tag += len(blk)
    lines.append("$EndElements")
    with atomic_path(path) as tmp:
        tmp.write_text("\n".join(lines) + "\n")
    return [path]
