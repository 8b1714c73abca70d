"""The Python API on meshes built in code, with exact expected values."""

from __future__ import annotations

import math

import numpy as np
import pytest

import cellmesh
from cellmesh import SurfaceMesh, TetMesh, datasets


def test_icosphere_info_is_exact():
    m = datasets.icosphere(2.0, 3)
    i = cellmesh.info(m)
    assert (i.n_vertices, i.n_faces, i.n_edges) == (642, 1280, 1920)
    assert i.euler_characteristic == 2 and i.betti == [1, 0, 1]
    assert i.n_boundary_edges == 0 and i.n_self_intersecting_faces == 0
    assert i.is_closed_oriented_manifold
    assert abs(i.volume - 4 / 3 * math.pi * 8) / (4 / 3 * math.pi * 8) < 0.02
    assert abs(i.area - 4 * math.pi * 4) / (4 * math.pi * 4) < 0.02
    assert sum(i.angle_histogram) == 3 * 1280
    assert 0 < i.angle_min_deg <= 60 <= i.angle_max_deg < 90


def test_torus_is_genus_one():
    i = cellmesh.info(datasets.torus(2.0, 0.5, 120, 48))
    assert i.euler_characteristic == 0 and i.betti == [1, 2, 1]
    exact = 2 * math.pi**2 * 2.0 * 0.5**2
    assert abs(i.volume - exact) / exact < 0.01


def test_two_spheres_volume_sums_components():
    a = datasets.icosphere(1.0, 3)
    b = datasets.icosphere(0.5, 3)
    v = np.vstack([a.vertices, b.vertices + [5, 0, 0]])
    f = np.vstack([a.faces, b.faces[:, ::-1] + a.n_vertices])  # second one inside out
    i = cellmesh.info(SurfaceMesh(v, f))
    one = cellmesh.info(a).volume
    half = cellmesh.info(b).volume
    assert i.n_components == 2 and i.betti == [2, 0, 2]
    assert i.n_inconsistently_oriented_edges == 0
    assert abs(i.volume - (one + half)) < 1e-12


def test_open_surface_has_no_volume_and_right_betti():
    m = datasets.icosphere(1.0, 2)
    keep = m.vertices[m.faces].mean(axis=1)[:, 2] < 0.5  # cut a cap off
    i = cellmesh.info(SurfaceMesh(m.vertices, m.faces[keep]))
    assert i.volume is None and i.n_boundary_loops == 1
    assert i.betti == [1, 0, 0]
    assert i.n_unreferenced_vertices > 0


def test_moebius_strip_is_not_orientable():
    n, w = 24, 0.3
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    rims = [np.stack([(1 + s * np.cos(t / 2)) * np.cos(t), (1 + s * np.cos(t / 2)) * np.sin(t),
                      s * np.sin(t / 2)], axis=1) for s in (-w, w)]
    v = np.vstack(rims)  # bottom(k) = k, top(k) = n + k
    faces = []
    for k in range(n - 1):
        faces += [[k, k + 1, n + k + 1], [k, n + k + 1, n + k]]
    k = n - 1  # the half twist: bottom(n-1) meets top(0), top(n-1) meets bottom(0)
    faces += [[k, n, 0], [k, 0, n + k]]
    i = cellmesh.info(SurfaceMesh(v, np.array(faces)))
    assert i.n_nonmanifold_edges == 0 and i.n_boundary_loops == 1
    assert not i.is_orientable
    assert i.betti is None and "non-orientable" in i.betti_reason


def test_validate_lists_problems_in_plain_words():
    m = datasets.icosphere(1.0, 1)
    f = np.vstack([m.faces, m.faces[:1]])  # a duplicate face
    r = cellmesh.validate(SurfaceMesh(m.vertices, f))
    assert not r.ok
    assert any("duplicate faces" in p for p in r.problems)
    assert any("non-manifold edges" in p for p in r.problems)
    assert cellmesh.validate(m).ok


def test_nan_coordinates_are_reported():
    m = datasets.icosphere(1.0, 1)
    v = m.vertices.copy()
    v[3] = np.nan
    i = cellmesh.info(SurfaceMesh(v, m.faces))
    assert i.n_nonfinite_vertices == 1


def test_bad_arrays_raise_invalid_mesh_error():
    with pytest.raises(cellmesh.InvalidMeshError, match="refers to vertex 5"):
        SurfaceMesh(np.zeros((3, 3)), [[0, 1, 5]])
    with pytest.raises(cellmesh.InvalidMeshError, match="shape"):
        SurfaceMesh(np.zeros((3, 2)), [[0, 1, 2]])
    with pytest.raises(ValueError):
        SurfaceMesh(np.zeros((3, 3)), [[0, 1, -1]])


def test_tet_quality_of_regular_tet():
    s = 1 / np.sqrt(2) / 2
    v = np.array([[s, s, s], [s, -s, -s], [-s, s, -s], [-s, -s, s]])
    t = TetMesh(v, [[0, 1, 2, 3]])
    q = cellmesh.tet_quality(t)
    # orientation of this tet is negative; volume magnitude 1/(6√2)
    assert abs(abs(q.volumes[0]) - 1 / (6 * np.sqrt(2))) < 1e-12
    assert abs(q.radius_ratios[0] - 1) < 1e-12
    np.testing.assert_allclose(q.dihedral_angles_deg, np.degrees(np.arccos(1 / 3)), atol=1e-9)


def test_face_metrics_match_numpy():
    m = datasets.noisy_sphere(voxel_size=0.2)
    ang = cellmesh.face_angles(m)
    p = m.vertices[m.faces]
    e1, e2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    cos = (e1 * e2).sum(1) / np.linalg.norm(e1, axis=1) / np.linalg.norm(e2, axis=1)
    np.testing.assert_allclose(ang[:, 0], np.arccos(np.clip(cos, -1, 1)), atol=1e-7)
    np.testing.assert_allclose(ang.sum(axis=1), np.pi, atol=1e-9)
    rr = cellmesh.face_radius_ratios(m)
    assert np.all((rr > 0) & (rr <= 1))


def test_hausdorff_distance_is_surface_distances_maxima():
    """The max-only distance bounds most samples by a nearby face instead of searching them; its
    maxima are those of measuring every sample, to the bit, both ways (a staircase voxel surface
    against a smooth sphere, and against itself shifted), and the bounding-box diagonal is that of
    the vertices the faces use."""
    raw = datasets.noisy_sphere(voxel_size=0.1)
    smooth = datasets.icosphere(1.0, 4)
    shifted = SurfaceMesh(raw.vertices + np.array([0.013, -0.007, 0.002]), raw.faces)
    for a, b in [(raw, smooth), (smooth, raw), (raw, shifted)]:
        d = cellmesh.surface_distance(a, b)
        assert cellmesh.hausdorff_distance(a, b) == (d.a_to_b_max, d.b_to_a_max)
        assert d.a_to_b_max > 0.0 and d.b_to_a_max > 0.0
    # shifted by a vector of length ~0.0149: no sample is farther than that, some are nearly so
    ab, ba = cellmesh.hausdorff_distance(raw, shifted)
    assert 0.005 < max(ab, ba) <= np.linalg.norm([0.013, -0.007, 0.002]) + 1e-12
    extra = SurfaceMesh(np.vstack([raw.vertices, [[9.0, 9.0, 9.0]]]), raw.faces)
    assert cellmesh.algorithms.bounding_box_diagonal(extra) == cellmesh.algorithms.bounding_box_diagonal(raw)
    p = raw.vertices[np.unique(raw.faces)]
    assert cellmesh.algorithms.bounding_box_diagonal(raw) == float(np.linalg.norm(p.max(0) - p.min(0)))


def test_noisy_sphere_is_a_closed_outward_surface():
    """Like a raw segmentation mesh: closed, outward, staircase, with the ambiguous-case defects of
    marching cubes on noisy voxels (a few non-manifold edges), and the volume of the ball."""
    m = datasets.noisy_sphere()
    i = cellmesh.info(m)
    assert i.n_boundary_edges == 0
    assert i.n_faces > 5000
    p = m.vertices[m.faces]
    signed = np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum() / 6
    assert abs(signed - 4 / 3 * math.pi) / (4 / 3 * math.pi) < 0.1  # outward and the right size
    assert datasets.noisy_sphere() == m  # deterministic


def test_pickle_round_trip():
    import pickle

    m = SurfaceMesh(np.eye(3), [[0, 1, 2]], [11], {11: "PSD"})
    assert pickle.loads(pickle.dumps(m)) == m
