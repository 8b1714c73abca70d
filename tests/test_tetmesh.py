"""cellmesh.tetmesh: nesting, regions, markers, pre-checks, enclosure, quality, TetGen lock.

Meshes are built in code (icospheres with exact vertex positions); volumes and areas are compared
with the input surfaces' own, which TetGen must reproduce exactly when the surface is kept.
"""

from __future__ import annotations

import threading

import numpy as np
import pytest

import cellmesh
from cellmesh import InvalidArgumentError, InvalidMeshError, SurfaceMesh
from cellmesh.datasets import icosphere
from cellmesh.tetmesh import apply_face_groups, winding_numbers

from .conftest import shared_path

pytest.importorskip("tetgen")


def shifted(m: SurfaceMesh, d) -> SurfaceMesh:
    return SurfaceMesh(m.vertices + np.asarray(d, float), m.faces, m.markers, m.marker_table)


def volume(m: SurfaceMesh) -> float:
    v, f = m.vertices, m.faces.astype(np.int64)
    return float(np.einsum("ij,ij->i", v[f[:, 0]], np.cross(v[f[:, 1]], v[f[:, 2]])).sum() / 6)


def area(v, f) -> float:
    f = np.asarray(f, np.int64)
    return float(0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1).sum())


def capped_sphere(r=1.0, k=3, z_cap=0.75, marker=11):
    s = icosphere(r, k)
    cz = s.vertices[s.faces].mean(axis=1)[:, 2]
    markers = np.where(cz > z_cap * r, marker, 0)
    return SurfaceMesh(s.vertices, s.faces, markers, {marker: "PSD"})


def tet_volumes(mesh):
    return cellmesh.tet_quality(mesh).volumes


@pytest.fixture(scope="module")
def nested():
    outer, inner = icosphere(1.0, 3), icosphere(0.5, 2)
    mesh, rep = cellmesh.tetmesh([outer, inner], names=["cell", "er"])
    return outer, inner, mesh, rep


def test_nested_regions_volumes_and_markers(nested):
    outer, inner, mesh, rep = nested
    assert [s.parent for s in rep.surfaces] == [None, "cell"]
    assert [s.region for s in rep.surfaces] == [1, 2]
    assert rep.region_names == {1: "cell", 2: "er"}
    assert sorted(np.unique(mesh.regions).tolist()) == [1, 2]
    v = tet_volumes(mesh)
    assert np.all(v > 0)
    assert v[mesh.regions == 1].sum() == pytest.approx(volume(outer) - volume(inner), rel=1e-12)
    assert v[mesh.regions == 2].sum() == pytest.approx(volume(inner), rel=1e-12)
    assert rep.max_relative_volume_error < 1e-12
    # unmarked faces got the documented defaults 1 and 2, every input triangle is a boundary face
    assert [s.default_marker for s in rep.surfaces] == [1, 2]
    assert rep.boundary_names == {1: "cell", 2: "er"}
    assert len(mesh.boundary_faces) == outer.n_faces + inner.n_faces
    ab = {m: area(mesh.vertices, mesh.boundary_faces[mesh.boundary_markers == m]) for m in (1, 2)}
    assert ab[1] == pytest.approx(area(outer.vertices, outer.faces), rel=1e-12)
    assert ab[2] == pytest.approx(area(inner.vertices, inner.faces), rel=1e-12)
    assert rep.max_relative_area_error < 1e-12
    # the input vertices are kept in place (-Y): the first vertices are the surfaces' own
    assert np.array_equal(mesh.vertices[: outer.n_vertices], outer.vertices)


def test_boundary_faces_point_out_of_their_surface(nested):
    outer, inner, mesh, _ = nested
    v, f = mesh.vertices, mesh.boundary_faces.astype(np.int64)
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    c = v[f].mean(axis=1)
    assert np.all(np.einsum("ij,ij->i", n, c) > 0)  # spheres around the origin: outward = radial


def test_quality_targets_after_optimization(nested):
    _, _, mesh, rep = nested
    q = cellmesh.tet_quality(mesh)
    assert q.min_dihedral_deg >= 10.0
    assert np.mean(q.radius_ratios > 1 / 3) >= 0.99
    assert_conforming(mesh)
    assert rep.min_dihedral_deg == pytest.approx(q.min_dihedral_deg)
    assert rep.n_tets_below_min_dihedral == 0
    assert rep.optimization["min_dihedral_after"] >= rep.optimization["min_dihedral_before"]


def assert_conforming(mesh):
    """Every tet face is shared by at most two tets; faces with one tet are exactly the outer
    boundary, and every marked triangle is a face of the tets."""
    t = np.sort(mesh.tets.astype(np.int64), axis=1)
    faces = np.concatenate([t[:, [1, 2, 3]], t[:, [0, 2, 3]], t[:, [0, 1, 3]], t[:, [0, 1, 2]]])
    uniq, counts = np.unique(faces, axis=0, return_counts=True)
    assert counts.max() == 2
    b = {tuple(f) for f in np.sort(mesh.boundary_faces.astype(np.int64), axis=1).tolist()}
    hull = {tuple(f) for f in uniq[counts == 1].tolist()}
    assert hull <= b
    assert b <= {tuple(f) for f in uniq.tolist()}


def test_optimizer_removes_slivers_and_keeps_the_mesh_conforming(nested):
    outer, inner, mesh, rep = nested
    assert_conforming(mesh)
    raw, raw_rep = cellmesh.tetmesh([outer, inner], optimize=False)
    assert_conforming(raw)
    assert raw_rep.min_dihedral_deg < 10.0  # TetGen alone leaves slivers here ...
    assert rep.min_dihedral_deg >= 10.0  # ... which the optimizer removes
    assert rep.optimization["min_dihedral_before"] == pytest.approx(raw_rep.min_dihedral_deg)
    # the surfaces' vertices did not move, interior ones may have
    n_surface = outer.n_vertices + inner.n_vertices
    assert np.array_equal(mesh.vertices[:n_surface], raw.vertices[:n_surface])


def test_region_point_in_thin_shell():
    """A 3%-thick shell: the region points must lie inside the thin region, and every tet of
    region 1 must lie between the two spheres."""
    outer, inner = icosphere(1.0, 3), icosphere(0.97, 3)
    mesh, rep = cellmesh.tetmesh([outer, inner], optimize=False)
    p = np.array(rep.surfaces[0].region_point)
    assert 0.97 < np.linalg.norm(p) < 1.0
    assert rep.surfaces[0].region_point_clearance > 0.005
    c = mesh.vertices[mesh.tets[mesh.regions == 1]].mean(axis=1)
    r = np.linalg.norm(c, axis=1)
    assert np.all((r > 0.95) & (r < 1.0))
    c2 = mesh.vertices[mesh.tets[mesh.regions == 2]].mean(axis=1)
    assert np.all(np.linalg.norm(c2, axis=1) < 0.97)


def test_hole_is_not_meshed():
    outer, inner = icosphere(1.0, 2), icosphere(0.4, 1)
    mesh, rep = cellmesh.tetmesh([outer, inner], holes=[1])
    assert np.unique(mesh.regions).tolist() == [1]
    assert rep.surfaces[1].hole and rep.surfaces[1].region is None
    assert tet_volumes(mesh).sum() == pytest.approx(volume(outer) - volume(inner), rel=1e-12)
    c = mesh.vertices[mesh.tets].mean(axis=1)
    assert np.all(np.linalg.norm(c, axis=1) > 0.3)


def test_region_ids_follow_depth_then_input_order():
    # a cell with two organelles, one of which holds a vesicle; inputs deliberately out of order
    cell = icosphere(3.0, 3)
    org_a = shifted(icosphere(1.0, 2), [-1.4, 0, 0])
    org_b = shifted(icosphere(0.8, 2), [1.4, 0, 0])
    ves = shifted(icosphere(0.3, 1), [1.4, 0, 0])
    mesh, rep = cellmesh.tetmesh([ves, org_a, cell, org_b], names=["ves", "a", "cell", "b"], optimize=False)
    by = {s.name: s for s in rep.surfaces}
    assert by["cell"].parent is None and by["a"].parent == "cell" and by["b"].parent == "cell"
    assert by["ves"].parent == "b"
    assert (by["cell"].region, by["a"].region, by["b"].region, by["ves"].region) == (1, 2, 3, 4)
    v = tet_volumes(mesh)
    for s in rep.surfaces:
        assert v[mesh.regions == s.region].sum() == pytest.approx(rep.expected_region_volumes[s.region], rel=1e-12)


def test_given_nesting_is_checked():
    outer, inner = icosphere(1.0, 2), icosphere(0.5, 1)
    cellmesh.tetmesh([outer, inner], names=["pm", "er"], nesting={"er": "pm", "pm": None}, optimize=False)
    with pytest.raises(InvalidMeshError, match="'er' lies directly inside 'pm'.*says no surface"):
        cellmesh.tetmesh([outer, inner], names=["pm", "er"], nesting={"er": None})


def test_intersecting_surfaces_are_named():
    a, b = icosphere(1.0, 2), shifted(icosphere(1.0, 2), [0.8, 0, 0])
    with pytest.raises(InvalidMeshError, match=r"surfaces 'pm' and 'er' intersect .* e\.g\. face \d+ of input 0 and face \d+ of input 1"):
        cellmesh.tetmesh([a, b], names=["pm", "er"])


def test_inward_open_and_bad_options_are_rejected():
    s = icosphere(1.0, 1)
    inward = SurfaceMesh(s.vertices, s.faces[:, ::-1])
    with pytest.raises(InvalidMeshError, match="inward"):
        cellmesh.tetmesh(inward)
    with pytest.raises(InvalidMeshError, match="not a closed manifold"):
        cellmesh.tetmesh(SurfaceMesh(s.vertices, s.faces[1:]))
    with pytest.raises(InvalidArgumentError):
        cellmesh.tetmesh(s, enclose="cube")
    with pytest.raises(InvalidArgumentError):
        cellmesh.tetmesh(s, radius_edge=0.5)
    with pytest.raises(InvalidArgumentError, match="no surface named"):
        cellmesh.tetmesh(s, holes=["nope"])


@pytest.mark.parametrize("shape", ["box", "sphere"])
def test_enclosure_makes_the_exterior_region_one(shape):
    s = capped_sphere(1.0, 2)
    mesh, rep = cellmesh.tetmesh(s, enclose=shape, margin=0.5, names=["cell"])
    assert rep.region_names[1] == "exterior" and rep.region_names[2] == "cell"
    enc = max(rep.boundary_names)
    assert rep.boundary_names[enc] == "enclosure" and enc not in (0, 11)
    v = tet_volumes(mesh)
    assert v[mesh.regions == 2].sum() == pytest.approx(volume(s), rel=1e-12)
    assert v[mesh.regions == 1].sum() == pytest.approx(rep.expected_region_volumes[1], rel=1e-12)
    if shape == "box":
        ext = (s.bounds[1] - s.bounds[0]) + 1.0
        assert rep.expected_region_volumes[1] == pytest.approx(np.prod(ext) - volume(s), rel=1e-12)
    # the enclosure's triangles carry its marker and its area
    enc_area = area(mesh.vertices, mesh.boundary_faces[mesh.boundary_markers == enc])
    assert enc_area == pytest.approx(rep.expected_boundary_areas[enc], rel=1e-12)
    if shape == "box":
        assert enc_area == pytest.approx(2 * (ext[0] * ext[1] + ext[1] * ext[2] + ext[0] * ext[2]), rel=1e-12)


def test_face_markers_carry_over_with_defaults():
    s = capped_sphere()
    mesh, rep = cellmesh.tetmesh(s, names=["spine"])
    cap = s.markers == 11
    assert rep.surfaces[0].default_marker == 1  # the lowest id no face uses
    assert rep.boundary_names == {1: "spine", 11: "PSD"}
    got = area(mesh.vertices, mesh.boundary_faces[mesh.boundary_markers == 11])
    assert got == pytest.approx(area(s.vertices, s.faces[cap]), rel=1e-12)
    assert int((mesh.boundary_markers == 11).sum()) == int(cap.sum())
    assert int((mesh.boundary_markers == 1).sum()) == int((~cap).sum())
    mesh2, rep2 = cellmesh.tetmesh(s, default_markers=[7], optimize=False)
    assert sorted(np.unique(mesh2.boundary_markers).tolist()) == [7, 11]


def test_max_volume_global_and_per_region():
    outer, inner = icosphere(1.0, 2), icosphere(0.5, 1)
    mesh, _ = cellmesh.tetmesh([outer, inner], max_volume=0.01, optimize=False)
    assert tet_volumes(mesh).max() <= 0.01 * (1 + 1e-9)
    mesh, rep = cellmesh.tetmesh([outer, inner], max_volume={2: 0.001}, optimize=False)
    v = tet_volumes(mesh)
    assert v[mesh.regions == 2].max() <= 0.001 * (1 + 1e-9)
    assert v[mesh.regions == 1].max() > 0.001  # the other region is not constrained


def test_steiner_points_on_the_surface_when_allowed():
    s = icosphere(1.0, 1)  # coarse: TetGen wants to split its triangles
    mesh, rep = cellmesh.tetmesh(s, keep_surface=False, max_volume=0.005)
    assert "Y" not in rep.switches and not rep.keep_surface
    assert len(mesh.boundary_faces) > s.n_faces
    assert tet_volumes(mesh).sum() == pytest.approx(volume(s), rel=1e-6)
    assert area(mesh.vertices, mesh.boundary_faces) == pytest.approx(area(s.vertices, s.faces), rel=1e-6)


def test_tetgen_calls_are_serialized_and_deterministic():
    outer, inner = icosphere(1.0, 2), icosphere(0.5, 1)
    ref, _ = cellmesh.tetmesh([outer, inner])
    results = [None, None]

    def work(i):
        results[i] = cellmesh.tetmesh([outer, inner])[0]

    threads = [threading.Thread(target=work, args=(i,)) for i in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for m in results:
        assert np.array_equal(m.tets, ref.tets) and np.array_equal(m.vertices, ref.vertices)
        assert np.array_equal(m.regions, ref.regions)


def test_components_of_one_input_are_separate_surfaces():
    both = icosphere(1.0, 2)
    inner = icosphere(0.5, 1)
    v = np.concatenate([both.vertices, inner.vertices])
    f = np.concatenate([both.faces, inner.faces + both.n_vertices])
    mk = np.concatenate([np.full(both.n_faces, 2), np.full(inner.n_faces, 1)])
    m = SurfaceMesh(v, f, mk, {1: "IMM", 2: "OMM"})
    mesh, rep = cellmesh.tetmesh(m, optimize=False)
    assert [s.name for s in rep.surfaces] == ["OMM", "IMM"]
    assert [s.parent for s in rep.surfaces] == [None, "OMM"]
    assert sorted(np.unique(mesh.boundary_markers).tolist()) == [1, 2]


def test_apply_face_groups_smaller_group_wins():
    s = icosphere(1.0, 1)
    g = apply_face_groups(s, {"membrane": list(range(s.n_faces)), "tip": [0, 1, 2]})
    mid, tip = g.marker_table.id_of("membrane"), g.marker_table.id_of("tip")
    assert (g.markers == tip).sum() == 3 and (g.markers == mid).sum() == s.n_faces - 3
    assert np.all(s.markers == 0)  # the input is not modified
    with pytest.raises(InvalidArgumentError):
        apply_face_groups(s, {"x": [s.n_faces]})


def test_winding_numbers():
    s = icosphere(1.0, 2)
    w = winding_numbers(s.vertices, s.faces.astype(np.int64), np.array([[0, 0, 0], [0.5, 0.2, 0.1], [2, 0, 0], [0, 0, -1.5]]))
    assert np.allclose(w, [1, 1, 0, 0], atol=1e-9)


def test_mushroom_spine_nested_acceptance():
    pm = cellmesh.read(shared_path("rangamani_StochasticSpineSimulations/mushroom_PM_idealized.stl"))
    sa = cellmesh.read(shared_path("rangamani_StochasticSpineSimulations/mushroom_SA_idealized.stl"))
    mesh, rep = cellmesh.tetmesh([pm, sa], names=["PM", "SA"])
    assert [s.parent for s in rep.surfaces] == [None, "PM"]
    assert rep.max_relative_volume_error < 1e-9 and rep.max_relative_area_error < 1e-9
    q = cellmesh.tet_quality(mesh)
    assert q.min_dihedral_deg >= 10.0
    assert np.mean(q.radius_ratios > 1 / 3) >= 0.99
    assert_conforming(mesh)


def test_a_tetgen_failure_leaves_nothing_in_the_working_directory(tmp_path, monkeypatch):
    """TetGen writes 'tetgen-tmpfile_skipped.*' into the working directory when it refuses a
    surface; cellmesh runs it in a scratch directory, so a failure is an error and no file."""
    from cellmesh.tetmesh import TetgenError

    ball = icosphere(1.0, 2)
    v = ball.vertices.copy()
    v[0] = -1.5 * v[0]  # pull one vertex through the opposite side: the surface crosses itself
    monkeypatch.chdir(tmp_path)
    with pytest.raises(TetgenError):
        cellmesh.tetmesh([SurfaceMesh(v, ball.faces)], check_intersections=False, optimize=False)
    assert list(tmp_path.iterdir()) == []
