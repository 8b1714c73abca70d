"""`cellmesh info --json` against independent oracles on every real surface mesh in ../shared/data.

- numpy/scipy: exact welding with np.unique over coordinates, unique undirected edges, boundary
  edges, vertex-connected components with scipy.sparse.csgraph, Euler characteristic;
- pymeshlab: self-intersecting faces, run on cellmesh's own welded, triangulated arrays;
- gudhi: Betti numbers of the closed orientable manifolds;
- MANIFEST.tsv: the data provider's face and welded-vertex counts.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

import cellmesh
from cellmesh.cli import main as cli_main

from .conftest import SHARED_DATA, shared_params
from .exact_oracle import faces_intersecting_candidates


def oracle(vertices: np.ndarray, faces: np.ndarray) -> dict:
    uniq, inverse = np.unique(vertices, axis=0, return_inverse=True)
    inverse = inverse.ravel()
    f = inverse[faces.astype(np.int64)]
    nv = len(uniq)
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    e = e[e[:, 0] != e[:, 1]]
    e.sort(axis=1)
    edges, counts = np.unique(e, axis=0, return_counts=True)
    # vertex-connected components of the faces
    rows = np.concatenate([f[:, 0], f[:, 1]])
    cols = np.concatenate([f[:, 1], f[:, 2]])
    g = sp.coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(nv, nv))
    _, labels = connected_components(g, directed=False)
    used = np.unique(f)
    n_comp = len(np.unique(labels[used])) if len(f) else 0
    return {
        "n_vertices": nv,
        "n_faces": len(f),
        "n_edges": len(edges),
        "n_boundary_edges": int((counts == 1).sum()),
        "n_nonmanifold_edges": int((counts > 2).sum()),
        "n_components": n_comp,
        "euler_characteristic": len(used) - len(edges) + len(f),
        "n_unreferenced_vertices": nv - len(used),
        "welded_faces": f,
        "welded_vertices": uniq,
    }


def info_json(path, capsys) -> dict:
    assert cli_main(["info", "--json", str(path)]) == 0
    return json.loads(capsys.readouterr().out)


@pytest.mark.parametrize("row", shared_params())
def test_info_agrees_with_numpy_scipy_oracle(row, capsys):
    path = SHARED_DATA / row["local_path"]
    got = info_json(path, capsys)
    mesh = cellmesh.read(path)
    want = oracle(mesh.vertices, mesh.faces)
    for key in ("n_vertices", "n_faces", "n_edges", "n_boundary_edges", "n_nonmanifold_edges",
                "n_components", "euler_characteristic", "n_unreferenced_vertices"):
        assert got[key] == want[key], key
    # the data provider's counts: faces as triangles always; its weld is trimesh's (rounding), so
    # its edge counts are comparable only where it found the same vertices as the exact weld
    assert got["n_faces"] == int(row["faces"])
    if int(row["vertices_after_weld"]) == got["n_vertices"] - got["n_unreferenced_vertices"]:
        assert got["n_boundary_edges"] == int(row["boundary_edges"])
        assert got["euler_characteristic"] == int(row["euler"])
        assert got["n_components"] == int(row["components"])


@pytest.mark.parametrize("row", shared_params())
def test_self_intersections_agree_with_pymeshlab(row, capsys):
    """Face for face; where pymeshlab's floating-point test (1e-6 tolerances, Möller's test in
    doubles) decides differently, an exact rational oracle (tests/exact_oracle.py, no cellmesh
    code) must prove cellmesh right: each extra face of ours truly intersects a partner, and each
    face only pymeshlab selects intersects no candidate partner."""
    pymeshlab = pytest.importorskip("pymeshlab")
    path = SHARED_DATA / row["local_path"]
    welded = cellmesh.weld(cellmesh.read(path))
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(welded.vertices, welded.faces.astype(np.int32)))
    ms.compute_selection_by_self_intersections_per_face()
    theirs = set(np.flatnonzero(ms.current_mesh().face_selection_array()).tolist())
    ours = set(cellmesh.self_intersecting_faces(welded).tolist())
    differ = ours ^ theirs
    if differ:
        pairs = faces_intersecting_candidates(welded.vertices, welded.faces, differ)
        truly = {x for p in pairs for x in p}
        assert ours - theirs <= truly, "cellmesh flags faces that do not intersect"
        assert not (theirs - ours) & truly, "cellmesh misses faces that do intersect"
        assert len(differ) <= max(10, len(theirs) // 10)
    assert info_json(path, capsys)["n_self_intersecting_faces"] == len(ours)


def gudhi_betti(faces: np.ndarray) -> list[int]:
    import gudhi

    st = gudhi.SimplexTree()
    for tri in faces.tolist():
        st.insert(tri)
    st.compute_persistence(persistence_dim_max=True)
    b = st.betti_numbers()
    return (b + [0, 0, 0])[:3]


@pytest.mark.parametrize("row", shared_params())
def test_betti_numbers_agree_with_gudhi(row, capsys):
    """Closed orientable manifolds (and manifolds with boundary) against gudhi; others say why not."""
    pytest.importorskip("gudhi")
    path = SHARED_DATA / row["local_path"]
    got = info_json(path, capsys)
    manifold = (got["n_nonmanifold_edges"] == 0 and got["n_nonmanifold_vertices"] == 0
                and got["n_degenerate_faces"] == 0)
    if manifold and got["is_orientable"]:
        mesh = cellmesh.weld(cellmesh.read(path))
        assert got["betti"] == gudhi_betti(mesh.faces)
        if got["n_boundary_edges"] == 0:
            assert got["betti"][0] == got["betti"][2] == got["n_components"]
    else:
        assert got["betti"] is None
        assert got["betti_reason"].startswith("not defined: non-")  or "repeat a vertex" in got["betti_reason"]
