"""Reading tet meshes back: cellmesh's dolfinx XDMF export (h5py), Gmsh MSH and VTU (meshio).

Region ids come from ``cell_tags`` / ``gmsh:physical`` / ``region``, boundary markers from
``facet_tags`` / the triangles' ``gmsh:physical`` / ``boundary``; names from the JSON marker table
beside the file (``OUT.markers.json``) or the MSH physical names.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from .exceptions import MeshFileNotFoundError, MeshParseError
from .mesh import TetMesh

__all__ = ["is_tet_mesh_file", "read_tet_mesh"]


def is_tet_mesh_file(path: str | os.PathLike) -> bool:
    """Whether ``path`` holds tetrahedra (XDMF with a Tetrahedron topology, MSH/VTU with tets)."""
    p = Path(path)
    ext = p.suffix.lower()
    try:
        if ext in (".xdmf", ".xmf"):
            return 'TopologyType="Tetrahedron"' in p.read_text(errors="replace")
        if ext in (".msh", ".vtu"):
            import meshio

            return any(c.type == "tetra" for c in meshio.read(p).cells)
    except Exception:  # unreadable: let the surface reader report it
        return False
    return False


def _names(path: Path) -> tuple[dict, dict]:
    from .export import marker_table_path

    t = marker_table_path(path)
    if not t.exists():
        return {}, {}
    d = json.loads(t.read_text())
    reg = {int(k): v["name"] for k, v in d.get("regions", {}).items() if v.get("name")}
    bnd = {int(k): v["name"] for k, v in d.get("boundaries", {}).items() if v.get("name")}
    return reg, bnd


def read_tet_mesh(path: str | os.PathLike) -> TetMesh:
    """Read a tet mesh (see the module documentation)."""
    p = Path(path)
    if not p.exists():
        raise MeshFileNotFoundError(f"{p}: no such file; check the path")
    reg_names, bnd_names = _names(p)
    ext = p.suffix.lower()
    try:
        if ext in (".xdmf", ".xmf"):
            import h5py

            with h5py.File(p.with_suffix(".h5"), "r") as f:
                v = f["/Mesh/mesh/geometry"][()]
                t = f["/Mesh/mesh/topology"][()]
                regions = np.zeros(len(t), np.int32)
                if "/MeshTags/cell_tags" in f:
                    ct = f["/MeshTags/cell_tags/topology"][()]
                    cv = f["/MeshTags/cell_tags/Values"][()].ravel()
                    if len(ct) == len(t) and np.array_equal(ct, t):
                        regions = cv.astype(np.int32)
                    else:  # match by sorted vertex ids
                        key = {tuple(sorted(r)): int(x) for r, x in zip(ct.tolist(), cv.tolist())}
                        regions = np.array([key.get(tuple(sorted(r)), 0) for r in t.tolist()], np.int32)
                bf = f["/MeshTags/facet_tags/topology"][()] if "/MeshTags/facet_tags" in f else np.zeros((0, 3), np.int64)
                bm = f["/MeshTags/facet_tags/Values"][()].ravel() if "/MeshTags/facet_tags" in f else np.zeros(0, np.int32)
        else:
            import meshio

            m = meshio.read(p)
            tets, tris, rt, bt = [], [], [], []
            for k, c in enumerate(m.cells):
                data = None
                for key in ("gmsh:physical", "region", "boundary", "cell_tags"):
                    if key in m.cell_data:
                        arr = np.asarray(m.cell_data[key][k])
                        if c.type == "tetra" and key == "boundary":
                            continue
                        if c.type == "triangle" and key == "region":
                            continue
                        data = arr
                        break
                if c.type == "tetra":
                    tets.append(c.data)
                    rt.append(data if data is not None else np.zeros(len(c.data)))
                elif c.type == "triangle":
                    tris.append(c.data)
                    bt.append(data if data is not None else np.zeros(len(c.data)))
            v = m.points
            t = np.concatenate(tets) if tets else np.zeros((0, 4), np.int64)
            regions = np.concatenate(rt).astype(np.int32) if rt else np.zeros(0, np.int32)
            bf = np.concatenate(tris) if tris else np.zeros((0, 3), np.int64)
            bm = np.concatenate(bt).astype(np.int32) if bt else np.zeros(0, np.int32)
            if ext == ".msh" and not (reg_names or bnd_names):
                for name, (tag, dim) in m.field_data.items():
                    (reg_names if dim == 3 else bnd_names)[int(tag)] = name
    except (OSError, KeyError, ValueError) as e:
        raise MeshParseError(f"{p}: cannot be read as a tet mesh ({e})") from None
    return TetMesh(np.asarray(v, float), np.asarray(t, np.int64).astype(np.uint32), regions,
                   np.asarray(bf, np.int64).astype(np.uint32), bm.astype(np.int32), reg_names, bnd_names)
