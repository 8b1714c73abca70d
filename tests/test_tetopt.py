"""cellmesh.optimize_tets (the Rust core's sliver optimizer) on meshes built in code.

Planted slivers in a two-region cube are removed; the boundary triangles, their markers, the
regions and their volumes stay exactly; no tet is inverted; the result is the same for any thread
count; bad input is refused with the element named.
"""

from __future__ import annotations

import itertools
import os
import subprocess
import sys

import numpy as np
import pytest

import cellmesh
from cellmesh import TetMesh


def signed_volumes(v, t):
    p = v[t.astype(np.int64)]
    return np.einsum("ij,ij->i", p[:, 1] - p[:, 0], np.cross(p[:, 2] - p[:, 0], p[:, 3] - p[:, 0])) / 6.0


def face_sets(mesh):
    """(hull faces, faces between regions) as sets of sorted triples; asserts conformity."""
    t = np.sort(mesh.tets.astype(np.int64), axis=1)
    faces = np.concatenate([t[:, [1, 2, 3]], t[:, [0, 2, 3]], t[:, [0, 1, 3]], t[:, [0, 1, 2]]])
    reg = np.tile(mesh.regions, 4)
    order = np.lexsort(faces.T[::-1])
    faces, reg = faces[order], reg[order]
    uniq, start, counts = np.unique(faces, axis=0, return_index=True, return_counts=True)
    assert counts.max() <= 2, "a face is shared by more than two tets"
    hull = {tuple(f) for f in uniq[counts == 1].tolist()}
    two = start[counts == 2]
    inter = {tuple(f) for f in faces[two][reg[two] != reg[two + 1]].tolist()}
    return hull, inter


def kuhn_cube(n: int) -> TetMesh:
    """The unit cube, n³ cells of six Kuhn tets each; region 1 for x < 1/2, 2 beyond; boundary
    faces: the hull (marker 5) and the interface x = 1/2 (marker 7)."""
    idx = lambda i, j, k: i + (n + 1) * (j + (n + 1) * k)  # noqa: E731
    g = np.arange(n + 1) / n
    v = np.array([[x, y, z] for z in g for y in g for x in g])
    tets, regions = [], []
    for i, j, k in itertools.product(range(n), repeat=3):
        for perm in itertools.permutations(range(3)):
            c = [i, j, k]
            t = [idx(*c)]
            for axis in perm:
                c[axis] += 1
                t.append(idx(*c))
            tets.append(t)
            regions.append(1 if 2 * i < n else 2)
    tets = np.array(tets)
    neg = signed_volumes(v, tets) < 0
    tets[neg, :2] = tets[neg, 1::-1]
    m = TetMesh(v, tets, regions)
    hull, inter = face_sets(m)
    bf = np.array(sorted(hull) + sorted(inter))
    bm = np.array([5] * len(hull) + [7] * len(inter), np.int32)
    return TetMesh(v, tets, regions, bf, bm, {1: "left", 2: "right"}, {5: "wall", 7: "interface"})


def plant_slivers(m: TetMesh, amount=0.45, seed=7) -> TetMesh:
    """Move free interior vertices randomly (every tet stays positive): slivers and flat tets."""
    rng = np.random.default_rng(seed)
    v = m.vertices.copy()
    t = m.tets.astype(np.int64)
    fixed = np.zeros(len(v), bool)
    fixed[m.boundary_faces.ravel()] = True
    h = 1.0 / round((len(t) / 6) ** (1 / 3))
    star = [[] for _ in range(len(v))]
    for i, tet in enumerate(t):
        for x in tet:
            star[x].append(i)
    for x in np.flatnonzero(~fixed):
        for _ in range(20):
            old = v[x].copy()
            v[x] = old + amount * h * 2 * (rng.random(3) - 0.5)
            if np.all(signed_volumes(v, t[star[x]]) > 0):
                break
            v[x] = old
    return TetMesh(v, m.tets, m.regions, m.boundary_faces, m.boundary_markers, m.region_table, m.boundary_table)


@pytest.fixture(scope="module")
def planted():
    m = plant_slivers(kuhn_cube(6))
    out, rep = cellmesh.optimize_tets(m)
    return m, out, rep


def test_planted_slivers_are_removed(planted):
    m, out, rep = planted
    before = cellmesh.tet_quality(m)
    after = cellmesh.tet_quality(out)
    assert before.min_dihedral_deg < 3.0  # the planted slivers
    assert after.min_dihedral_deg >= 10.0
    assert np.mean(after.radius_ratios > 1 / 3) >= 0.99
    assert rep.min_dihedral_before == pytest.approx(before.min_dihedral_deg)
    assert rep.min_dihedral_after == pytest.approx(after.min_dihedral_deg)
    assert rep.n_below_min_dihedral_after == 0
    assert rep.n_tets_after == out.n_tets
    assert rep.flips32 + rep.flips44 + rep.flips23 + rep.edge_removals > 0 and rep.vertex_moves > 0


def test_boundary_regions_and_volumes_are_kept_exactly(planted):
    m, out, rep = planted
    assert np.all(signed_volumes(out.vertices, out.tets) > 0)
    # the same hull and interface triangles at the same places, the marked triangles unmoved
    coords = lambda mesh, faces: {tuple(sorted(map(tuple, mesh.vertices[list(f)].tolist()))) for f in faces}  # noqa: E731
    (ha, ia), (hb, ib) = face_sets(m), face_sets(out)
    assert coords(out, hb) == coords(m, ha) and coords(out, ib) == coords(m, ia)
    assert np.array_equal(out.vertices[out.boundary_faces], m.vertices[m.boundary_faces])
    assert np.array_equal(out.boundary_markers, m.boundary_markers)
    # inserted vertices are appended, collapsed ones dropped; every vertex is used
    assert out.n_vertices == m.n_vertices + rep.steiner_points - rep.vertex_removals
    assert len(np.unique(out.tets)) == out.n_vertices
    assert out.region_table == m.region_table and out.boundary_table == m.boundary_table
    vol = signed_volumes(out.vertices, out.tets)
    for r in (1, 2):
        assert vol[out.regions == r].sum() == pytest.approx(0.5, rel=1e-12)
    assert set(np.unique(out.regions)) == {1, 2}


def test_options_and_bounds():
    m = plant_slivers(kuhn_cube(4), seed=3)
    vmax = signed_volumes(m.vertices, m.tets).max()
    out, rep = cellmesh.optimize_tets(m, max_volume=vmax, steiner_points=False)
    assert rep.steiner_points == 0 and out.n_vertices == m.n_vertices
    assert signed_volumes(out.vertices, out.tets).max() <= vmax * (1 + 1e-12)
    out2, rep2 = cellmesh.optimize_tets(m, min_dihedral=0.0, min_radius_ratio=0.0)
    assert rep2.min_dihedral_after >= rep2.min_dihedral_before
    with pytest.raises(cellmesh.InvalidArgumentError):
        cellmesh.optimize_tets(m, min_dihedral=80.0)


def test_inverted_tet_is_refused_with_its_index():
    m = kuhn_cube(2)
    t = m.tets.copy()
    t[4, :2] = t[4, 1::-1]
    bad = TetMesh(m.vertices, t, m.regions, m.boundary_faces, m.boundary_markers)
    with pytest.raises(cellmesh.InvalidMeshError, match="tet 4"):
        cellmesh.optimize_tets(bad)


_RUN = """
import hashlib, sys
sys.path.insert(0, {tests!r})
import numpy as np, cellmesh
from test_tetopt import kuhn_cube, plant_slivers
out, rep = cellmesh.optimize_tets(plant_slivers(kuhn_cube(5), seed=11))
h = hashlib.sha256()
for a in (out.vertices, out.tets, out.regions):
    h.update(np.ascontiguousarray(a).tobytes())
print(h.hexdigest(), rep.work)
"""


def test_same_result_for_any_thread_count():
    code = _RUN.format(tests=os.path.dirname(__file__))
    outs = []
    for threads in ("1", "3"):
        env = dict(os.environ, RAYON_NUM_THREADS=threads)
        outs.append(subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                                   check=True).stdout)
    assert outs[0] == outs[1] and outs[0].strip()
