"""VTK unstructured grid (.vtu) through meshio: a ``tetra`` block with cell array ``region`` and a
``triangle`` block (the marked boundary faces) with cell array ``boundary``. In each block the other
array is -1, so ParaView can threshold on either."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..io.atomic import atomic_path
from ..mesh import TetMesh


def write_tet(mesh: TetMesh, path: Path, provenance: str | None = None) -> list[Path]:  # noqa: ARG001 (no room)
    import meshio

    cells = [("tetra", mesh.tets.astype(np.int64)), ("triangle", mesh.boundary_faces.astype(np.int64))]
    nt, nf = mesh.n_tets, len(mesh.boundary_faces)
    cell_data = {
        "region": [mesh.regions.astype(np.int32), np.full(nf, -1, np.int32)],
        "boundary": [np.full(nt, -1, np.int32), mesh.boundary_markers.astype(np.int32)],
    }
    out = meshio.Mesh(mesh.vertices, cells, cell_data=cell_data)
    with atomic_path(path) as tmp:
        meshio.write(str(tmp), out, file_format="vtu")
    return [path]
