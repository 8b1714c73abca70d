"""The independent exact oracle of tests/exact_oracle.py: hand-built cases with known answers,
then a cross-check against cellmesh on real meshes of ../shared/data."""

from __future__ import annotations

import random
from fractions import Fraction

import numpy as np
import pytest

import cellmesh

from .conftest import shared_path
from .exact_oracle import (
    BOUNDARY,
    INTERIOR,
    MISS,
    candidate_partners,
    closed_triangles_meet,
    faces_intersecting_candidates,
    pair_intersects,
    probe,
)


def two_faces(points, f0, f1):
    v = np.asarray(points, dtype=np.float64)
    f = np.asarray([f0, f1], dtype=np.int64)
    return v, f


def cellmesh_says(v, f) -> bool:
    pairs = cellmesh.self_intersecting_pairs(cellmesh.SurfaceMesh(v, f.astype(np.uint32)))
    return [tuple(p) for p in pairs.tolist()] == [(0, 1)]


def check(points, f0, f1, expected: bool):
    v, f = two_faces(points, f0, f1)
    assert pair_intersects(v, f, 0, 1) is expected
    assert pair_intersects(v, f, 1, 0) is expected  # argument order does not matter
    # cellmesh applies the same rules: the hand-built answers hold for it too.
    assert cellmesh_says(v, f) is expected


# t0 lies in the tilted plane z = x, so its box is not flat.
T0 = [(0, 0, 0), (2, 0, 2), (0, 2, 0)]


# --- k == 0 ----------------------------------------------------------------------------------------

def test_crossing_triangles():
    pts = [(0, 0, 0), (1, 0, 0), (0, 1, 0), (0.2, 0.2, -1), (0.2, 0.2, 1), (3, 3, 0)]
    check(pts, (0, 1, 2), (3, 4, 5), True)


def test_separated_triangles_with_overlapping_boxes():
    pts = T0 + [(1.5, 0.2, 1.6), (0.2, 1.5, 0.3), (1.6, 1.6, 2.5)]  # all above z = x
    check(pts, (0, 1, 2), (3, 4, 5), False)


def test_vertex_touching_interior_k0():
    # (0.5, 0.5, 0.5) lies on z = x inside t0; the other two corners are strictly above.
    pts = T0 + [(0.5, 0.5, 0.5), (1, 1.5, 3), (0.2, 1, 2.5)]
    check(pts, (0, 1, 2), (3, 4, 5), True)


def test_vertex_one_ulp_off_the_plane_does_not_touch():
    z = np.nextafter(0.5, 1.0)
    pts = T0 + [(0.5, 0.5, z), (1, 1.5, 3), (0.2, 1, 2.5)]
    check(pts, (0, 1, 2), (3, 4, 5), False)
    z = np.nextafter(0.5, 0.0)  # one ulp below: the face now crosses t0
    pts = T0 + [(0.5, 0.5, z), (1, 1.5, 3), (0.2, 1, 2.5)]
    check(pts, (0, 1, 2), (3, 4, 5), True)


def test_coincident_vertices_with_different_ids_touch():
    pts = T0 + [(0, 0, 0), (-1, 1, 2), (1, -1, 1.5)]  # vertex 3 sits on vertex 0, k == 0
    check(pts, (0, 1, 2), (3, 4, 5), True)


def test_vertex_touching_edge_k0():
    # A corner of t1 lies on t0's hypotenuse at (1, 1, 1); the other two are above z = x.
    pts = T0 + [(1, 1, 1), (2, 2, 3), (0.5, 2, 3)]
    check(pts, (0, 1, 2), (3, 4, 5), True)


def test_coplanar_overlap():
    pts = T0 + [(1, 0.2, 1), (3, 0.2, 3), (1, 2, 1)]  # also in z = x, overlapping t0
    check(pts, (0, 1, 2), (3, 4, 5), True)


def test_coplanar_disjoint():
    pts = T0 + [(1.5, 1.5, 1.5), (3, 1, 3), (1, 3, 1)]  # x + y >= 3 > 2 everywhere
    check(pts, (0, 1, 2), (3, 4, 5), False)


def test_coplanar_touching_along_an_edge():
    pts = T0 + [(0.5, 1.5, 0.5), (1.5, 0.5, 1.5), (2, 2, 2)]  # edge on t0's hypotenuse
    check(pts, (0, 1, 2), (3, 4, 5), True)


def test_coplanar_in_axis_aligned_plane_excluded_by_boxes():
    # Both boxes are flat in z = 0: never candidates, even though the triangles overlap.
    pts = [(0, 0, 0), (2, 0, 0), (0, 2, 0), (0.5, 0.5, 0), (3, 0.5, 0), (0.5, 3, 0)]
    check(pts, (0, 1, 2), (3, 4, 5), False)
    v, f = two_faces(pts, (0, 1, 2), (3, 4, 5))
    A = [tuple(Fraction(float(c)) for c in v[i]) for i in f[0]]
    B = [tuple(Fraction(float(c)) for c in v[i]) for i in f[1]]
    assert closed_triangles_meet(A, B)  # the geometry meets: only rule 1 excludes it


def test_touching_boxes_are_not_candidates():
    # t1 touches t0 at (2, 0, 2) but its box starts exactly where t0's ends in x.
    pts = T0 + [(2, 0, 2), (3, 1, 2), (3, -1, 3)]
    check(pts, (0, 1, 2), (3, 4, 5), False)


# --- k == 1 ----------------------------------------------------------------------------------------

PIERCE = [(0, 0, 0), (4, 1, 1), (4, 1, -1), (4, 0, 0), (4, 2, 0)]


def test_shared_vertex_with_piercing():
    # Face (0, 1, 2)'s mid-segment (2, .5, .5)-(2, .5, -.5) crosses z = 0 at (2, .5, 0), inside
    # face (0, 3, 4).
    check(PIERCE, (0, 1, 2), (0, 3, 4), True)
    # The other way round too: (0, 3, 4)'s mid-segment (2, 0, 0)-(2, 1, 0) crosses the plane
    # y = x / 4 of (0, 1, 2) at (2, .5, 0), inside it.
    check(PIERCE, (0, 3, 4), (0, 1, 2), True)
    v = [tuple(Fraction(c) for c in p) for p in PIERCE]
    assert probe((v[0], v[1], v[2]), 0, (v[0], v[3], v[4]), 0) == INTERIOR
    assert probe((v[0], v[3], v[4]), 0, (v[0], v[1], v[2]), 0) == INTERIOR


def test_second_probe_after_a_miss():
    # Face (0, 1, 2) lies in z = 0; its mid-segment (2, 0, 0)-(2, 1, 0) passes beyond the short
    # face (0, 3, 4) (x <= 1) and misses. Face (0, 3, 4)'s mid-segment
    # (.5, .1, .5)-(.5, .15, -.5) pierces it at (.5, .125, 0).
    pts = [(0, 0, 0), (4, 0, 0), (4, 2, 0), (1, 0.2, 1), (1, 0.3, -1)]
    v = [tuple(Fraction(c) for c in p) for p in pts]
    assert probe((v[0], v[1], v[2]), 0, (v[0], v[3], v[4]), 0) == MISS
    assert probe((v[0], v[3], v[4]), 0, (v[0], v[1], v[2]), 0) == INTERIOR
    check(pts, (0, 1, 2), (0, 3, 4), True)


def test_shared_vertex_only():
    # The second face lies strictly below the plane 2z = x + y of the first, except at v.
    pts = [(0, 0, 0), (2, 0, 1), (0, 2, 1), (1, 1, -1), (-1, 2, 0.2)]
    check(pts, (0, 1, 2), (0, 3, 4), False)


def test_coplanar_fan_is_not_intersecting():
    # Two overlapping faces around v in the tilted plane z = x: coplanar probes never hit.
    pts = [(0, 0, 0), (2, 0, 2), (0, 2, 0), (2, 1, 2), (1, 2, 1)]
    check(pts, (0, 1, 2), (0, 3, 4), False)


# A's mid-segment (2,-.5,.5)-(2,.5,-.5) meets B only at (2, 0, 0) on B's edge v-c; B's
# mid-segment (2,0,0)-(2,1,0) crosses A's plane y + z = 0 at (2, 0, 0), inside A.
ORDER = [(0, 0, 0), (4, -1, 1), (4, 1, -1), (4, 0, 0), (4, 2, 0)]


def test_probe_order_boundary_hit_of_smaller_id_wins():
    v = [tuple(Fraction(c) for c in p) for p in ORDER]
    A, B = (v[0], v[1], v[2]), (v[0], v[3], v[4])
    assert probe(A, 0, B, 0) == BOUNDARY
    assert probe(B, 0, A, 0) == INTERIOR
    check(ORDER, (0, 1, 2), (0, 3, 4), False)  # A first: boundary, second probe skipped
    check(ORDER, (0, 3, 4), (0, 1, 2), True)  # B first: interior hit


def test_probe_against_zero_area_face_never_hits():
    # Face (0, 3, 4) is a zero-area segment from the shared vertex along (1, .5, .1); it lies in
    # the plane y = x / 2 of face (0, 1, 2), inside it, crossing its mid-segment at vertex 3.
    pts = [(0, 0, 0), (2, 1, 1), (2, 1, -1), (1, 0.5, 0.1), (2, 1, 0.2)]
    check(pts, (0, 1, 2), (0, 3, 4), False)


# --- other k, duplicates, degenerate faces ---------------------------------------------------------

def test_shared_edge_never_intersects():
    pts = T0 + [(0.5, 0.5, 0.5)]  # coplanar fold over the shared edge 0-1
    check(pts, (0, 1, 2), (0, 1, 3), False)
    pts = T0 + [(0.5, 0.5, -3)]  # crossing fold
    check(pts, (0, 1, 2), (1, 0, 3), False)


def test_duplicate_face_k3():
    check(T0, (0, 1, 2), (0, 1, 2), True)
    check(T0, (0, 1, 2), (2, 1, 0), True)  # reversed orientation is still the same triangle


def test_duplicate_face_in_axis_aligned_plane_is_excluded():
    pts = [(0, 0, 0), (1, 0, 0), (0, 1, 0)]
    check(pts, (0, 1, 2), (0, 1, 2), False)


def test_zero_area_face_meeting_another_face_k0():
    # A collinear face (segment from (.5,.5,-1) to (.5,.5,2)) piercing t0 at (.5, .5, .5).
    pts = T0 + [(0.5, 0.5, -1), (0.5, 0.5, 0), (0.5, 0.5, 2)]
    check(pts, (0, 1, 2), (3, 4, 5), True)
    # A face with a repeated vertex id is the same segment.
    check(pts, (0, 1, 2), (3, 5, 5), True)
    # Moved off t0 (x + y > 2): no longer meets it.
    pts = T0 + [(1.5, 1.5, -1), (1.5, 1.5, 0), (1.5, 1.5, 2)]
    check(pts, (0, 1, 2), (3, 4, 5), False)


def test_shared_vertex_count_has_multiplicity():
    pts = T0 + [(0.5, 0.5, -1), (0.5, 0.5, 2)]
    # (0, 0, 3) against (0, 1, 2): k = 2 (vertex 0 twice): not intersecting.
    v, f = two_faces(pts, (0, 0, 3), (0, 1, 2))
    assert not pair_intersects(v, f, 0, 1)
    # (3, 4, 4) against (0, 1, 2): k = 0, the segment pierces t0.
    check(pts, (3, 4, 4), (0, 1, 2), True)


def test_missing_vertices_intersect_nothing():
    v, f = two_faces(T0, (0, 1, 2), (0, 1, 7))
    assert not pair_intersects(v, f, 0, 1)
    assert faces_intersecting_candidates(v, f, [0, 1]) == set()


def test_candidates_and_pairs_on_a_small_soup():
    pts = [(0, 0, 0), (1, 0, 0), (0, 1, 0), (0.2, 0.2, -1), (0.2, 0.2, 1), (3, 3, 0),
           (10, 10, 10), (11, 10, 10), (10, 11, 11)]
    v = np.asarray(pts, dtype=np.float64)
    f = np.asarray([(0, 1, 2), (3, 4, 5), (6, 7, 8)], dtype=np.int64)
    assert candidate_partners(v, f, 0).tolist() == [1]
    assert candidate_partners(v, f, 2).tolist() == []
    assert faces_intersecting_candidates(v, f, [0]) == {(0, 1)}
    assert faces_intersecting_candidates(v, f, [2]) == set()


# --- real meshes: every pair cellmesh reports is confirmed, a sample of the others is refuted ------

REAL = [
    "mcellteam_mcell_tests/rat_nmj.obj",
    "mcellteam_mesh_tools/a001_axon_raw.obj",
    "mcellteam_mesh_tools/a001_axon_healed.obj",
    "navis/hemibrain_722817260.ply",
]


@pytest.mark.parametrize("rel", REAL)
def test_cellmesh_pairs_agree_with_exact_oracle(rel):
    welded = cellmesh.weld(cellmesh.read(shared_path(rel)))
    v, f = welded.vertices, welded.faces.astype(np.int64)
    flagged = {tuple(p) for p in cellmesh.self_intersecting_pairs(welded).tolist()}
    rng = random.Random(20240611)
    cache: dict = {}

    sample = sorted(flagged)
    if len(sample) > 300:
        sample = rng.sample(sample, 300)
    refuted = [p for p in sample if not pair_intersects(v, f, *p, _cache=cache)]
    assert refuted == [], f"cellmesh reports pairs the exact oracle refutes: {refuted[:10]}"

    # Candidate pairs of flagged faces that cellmesh does not report, by shared-vertex count.
    faces = sorted({x for p in flagged for x in p})
    if len(faces) > 200:
        faces = sorted(rng.sample(faces, 200))
    by_k: dict[int, list[tuple[int, int]]] = {}
    for i in faces:
        for j in candidate_partners(v, f, i).tolist():
            p = (min(i, j), max(i, j))
            if p not in flagged:
                k = sum(1 for x in f[i] for y in f[j] if x == y)
                by_k.setdefault(min(k, 3), []).append(p)
    unflagged = []
    for k, pairs in sorted(by_k.items()):
        pairs = sorted(set(pairs))
        unflagged += pairs if len(pairs) <= 150 else rng.sample(pairs, 150)
    confirmed = [p for p in unflagged if pair_intersects(v, f, *p, _cache=cache)]
    assert confirmed == [], f"the exact oracle finds pairs cellmesh misses: {confirmed[:10]}"


@pytest.mark.parametrize("rel", ["mcellteam_mesh_tools/a001_axon_raw.obj",
                                 "mcellteam_mesh_tools/a001_axon_healed.obj"])
def test_exact_pairs_of_flagged_faces_equal_cellmesh(rel):
    """On the a001 meshes the oracle recomputes every intersecting pair of every flagged face."""
    welded = cellmesh.weld(cellmesh.read(shared_path(rel)))
    flagged = {tuple(p) for p in cellmesh.self_intersecting_pairs(welded).tolist()}
    faces = cellmesh.self_intersecting_faces(welded).tolist()
    assert faces_intersecting_candidates(welded.vertices, welded.faces, faces) == flagged


# --- random degenerate soups: the oracle and cellmesh are independent implementations ------------

def random_pair_soup(seed: int, n_groups: int, grid: int):
    """``n_groups`` face pairs far apart from each other, corners on a tiny integer grid (so
    coplanar, collinear, touching and boundary-probe cases are frequent); faces ``2g, 2g + 1``
    share no vertex, one vertex, or have a repeated id."""
    rng = np.random.default_rng(seed)
    vertices, faces = [], []
    for g in range(n_groups):
        base = len(vertices)
        pts = rng.integers(0, grid + 1, size=(6, 3)).astype(np.float64)
        pts[:, 0] += 10.0 * grid * g
        vertices.extend(pts.tolist())
        kind = rng.integers(0, 4)
        f0 = [0, 1, 2]
        f1 = {0: [3, 4, 5], 1: [0, 3, 4], 2: [3, 4, 4], 3: [3, 0, 4]}[int(kind)]
        rng.shuffle(f0)
        if rng.random() < 0.5:
            f0, f1 = f1, f0
        faces += [[base + x for x in f0], [base + x for x in f1]]
    return np.asarray(vertices), np.asarray(faces, dtype=np.int64)


@pytest.mark.parametrize("grid", [1, 2, 3])
def test_random_degenerate_pairs_agree_with_cellmesh(grid):
    v, f = random_pair_soup(grid, 400, grid)
    mesh = cellmesh.SurfaceMesh(v, f.astype(np.uint32))
    theirs = {tuple(p) for p in cellmesh.self_intersecting_pairs(mesh).tolist()}
    cache: dict = {}
    ours = {(2 * g, 2 * g + 1) for g in range(len(f) // 2)
            if pair_intersects(v, f, 2 * g, 2 * g + 1, _cache=cache)}
    assert 0 < len(ours) < len(f) // 2
    assert sorted(ours ^ theirs) == []
