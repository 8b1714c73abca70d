"""Formats other than OFF/OBJ/PLY/STL, through meshio.

Reading keeps the triangles (polygons and quads are split into fans) and takes face markers from
the first cell-data array among ``marker``, ``cell_tags``, ``gmsh:physical``, ``medit:ref``,
``CellEntityIds``. Gmsh physical-group names (``field_data``) become marker names. Writing stores
markers as ``marker`` cell data (and ``gmsh:physical``/``gmsh:geometrical`` for ``.msh``, with
named physical groups). XDMF is written with inline XML data so that the result is one file that
can be renamed atomically.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..exceptions import MeshFileNotFoundError, MeshParseError
from ..mesh import MarkerTable, SurfaceMesh
from .atomic import atomic_path

MARKER_KEYS = ("marker", "cell_tags", "gmsh:physical", "gmsh:geometrical", "medit:ref", "CellEntityIds")


def _meshio():
    import meshio  # a hard dependency of cellmesh; imported lazily to keep start-up fast

    return meshio


def read(path: Path) -> SurfaceMesh:
    meshio = _meshio()
    if not path.exists():
        raise MeshFileNotFoundError(f"{path}: no such file")
    try:
        m = meshio.read(str(path))
    except Exception as e:  # meshio raises many types; name the file and the cause
        raise MeshParseError(f"{path}: cannot read as a mesh ({type(e).__name__}: {e})") from None
    tris, marks = [], []
    key = next((k for k in MARKER_KEYS if k in m.cell_data), None)
    for i, block in enumerate(m.cells):
        if block.type not in ("triangle", "quad", "polygon") and not block.type.startswith("polygon"):
            continue
        data = np.asarray(block.data)
        k = data.shape[1]
        mk = np.asarray(m.cell_data[key][i]).astype(np.int64).ravel() if key else np.zeros(len(data), np.int64)
        for j in range(1, k - 1):  # fan (v0, vj, vj+1)
            tris.append(data[:, [0, j, j + 1]])
            marks.append(mk)
    if not tris:
        raise MeshParseError(f"{path}: the file holds no triangles or polygons (cell types: "
                             f"{', '.join(sorted({b.type for b in m.cells})) or 'none'})")
    faces = np.concatenate(tris)
    markers = np.concatenate(marks)
    table = MarkerTable()
    for name, val in (m.field_data or {}).items():
        arr = np.atleast_1d(val)
        if len(arr) >= 2 and int(arr[1]) == 2:  # gmsh: [tag, dimension]
            table.set(int(arr[0]), name)
    try:
        return SurfaceMesh(m.points[:, :3] if m.points.shape[1] >= 3 else np.pad(m.points, ((0, 0), (0, 1))),
                           faces, markers, table)
    except Exception as e:
        raise MeshParseError(f"{path}: {e}") from None


def write(mesh: SurfaceMesh, path: Path, *, format: str, **_ignored) -> None:
    meshio = _meshio()
    cells = [("triangle", mesh.faces.astype(np.int64))]
    cell_data = {"marker": [mesh.markers.astype(np.int32)]}
    field_data = {}
    if format == "gmsh":
        cell_data = {"gmsh:physical": [mesh.markers.astype(np.int32)],
                     "gmsh:geometrical": [mesh.markers.astype(np.int32)]}
        field_data = {m.name: np.array([m.id, 2]) for m in mesh.marker_table}
    elif format == "medit":
        cell_data = {"medit:ref": [mesh.markers.astype(np.int32)]}
    out = meshio.Mesh(mesh.vertices, cells, cell_data=cell_data, field_data=field_data)
    with atomic_path(path) as tmp:
        if format == "xdmf":
            meshio.xdmf.write(str(tmp), out, data_format="XML")
        elif format == "gmsh":
            meshio.write(str(tmp), out, file_format="gmsh22", binary=False)
        else:
            meshio.write(str(tmp), out, file_format=_meshio_name(format))


def _meshio_name(fmt: str) -> str:
    return {"vtk": "vtk", "vtu": "vtu", "medit": "medit", "abaqus": "abaqus"}[fmt]
