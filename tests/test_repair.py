"""cellmesh.repair and cellmesh.remove_self_intersections from Python: exact expectations on meshes
built in code, the report's counts, and pymeshlab as an oracle on real raw meshes."""

from __future__ import annotations

import numpy as np
import pytest

import cellmesh
from cellmesh import datasets

from .conftest import shared_path


def soup(mesh: cellmesh.SurfaceMesh) -> cellmesh.SurfaceMesh:
    v = mesh.vertices[mesh.faces].reshape(-1, 3)
    return cellmesh.SurfaceMesh(v, np.arange(len(v)).reshape(-1, 3), mesh.markers)


def test_a_soup_welds_back_into_the_sphere():
    sphere = datasets.icosphere(1.0, 2)
    out, report = cellmesh.repair(soup(sphere))
    assert (out.n_vertices, out.n_faces) == (162, 320)
    assert report.vertices_welded == 3 * 320 - 162
    assert report.after["is_closed_oriented_manifold"] and list(report.after["betti"]) == [1, 0, 1]
    assert report.before["n_components"] == 320


def test_a_hole_is_filled_with_the_neighbours_marker():
    sphere = datasets.icosphere(1.0, 3)
    top = sphere.vertices[sphere.faces].mean(axis=1)[:, 2] > 0.5
    marked = cellmesh.SurfaceMesh(sphere.vertices, sphere.faces, np.where(top, 11, 0), {11: "PSD"})
    keep = np.ones(marked.n_faces, dtype=bool)
    keep[np.flatnonzero(top)[:3]] = False  # a hole inside the PSD cap
    holed = cellmesh.SurfaceMesh(marked.vertices, marked.faces[keep], marked.markers[keep], {11: "PSD"})
    out, report = cellmesh.repair(holed)
    assert report.holes["holes_filled"] == 1
    assert cellmesh.validate(out).ok
    assert out.marker_table[11].name == "PSD"
    # every patch face sits in the cap and took its marker
    assert (out.markers == 11).sum() >= (marked.markers == 11).sum() - 3


def test_inside_out_component_is_flipped_outward():
    sphere = datasets.icosphere(1.0, 2)
    inv = cellmesh.SurfaceMesh(sphere.vertices, sphere.faces[:, ::-1])
    out, report = cellmesh.repair(inv)
    assert report.faces_flipped == 320
    assert cellmesh.info(out).volume > 0
    # the same triangles in the same cyclic order (each may start at another corner)
    def canonical(f):
        k = np.argmin(f, axis=1)
        return np.array([np.roll(r, -i) for r, i in zip(f, k)])

    np.testing.assert_array_equal(canonical(out.faces), canonical(sphere.faces))


def test_tiny_components_are_dropped_and_reported():
    big = datasets.icosphere(1.0, 2)
    small = datasets.icosphere(0.01, 1)
    v = np.vstack([big.vertices, small.vertices + 5.0])
    f = np.vstack([big.faces, small.faces + big.n_vertices])
    out, report = cellmesh.repair(cellmesh.SurfaceMesh(v, f))
    assert report.components_dropped == 1 and report.area_dropped > 0
    assert out.n_faces == big.n_faces
    kept, report = cellmesh.repair(cellmesh.SurfaceMesh(v, f), min_component_area=0.0)
    assert report.components_dropped == 0 and kept.n_faces == big.n_faces + small.n_faces


def test_moebius_is_refused():
    with pytest.raises(cellmesh.InvalidMeshError, match="orientable"):
        cellmesh.repair(cellmesh.read(shared_path("geometry-central/moebius.obj")))


def test_interpenetrating_spheres_are_pulled_apart():
    a = datasets.icosphere(1.0, 3)
    v = np.vstack([a.vertices, a.vertices + [1.5, 0, 0]])
    f = np.vstack([a.faces, a.faces + a.n_vertices])
    m = cellmesh.SurfaceMesh(v, f)
    assert len(cellmesh.self_intersecting_pairs(m)) > 0
    out, report = cellmesh.remove_self_intersections(m)
    assert report.pairs_after == 0 and len(cellmesh.self_intersecting_pairs(out)) == 0
    assert cellmesh.info(out).betti is not None and cellmesh.info(out).n_closed_components == 2


def test_clean_mesh_is_returned_unchanged():
    a = datasets.icosphere(1.0, 3)
    out, report = cellmesh.remove_self_intersections(a)
    assert report.pairs_before == 0 and report.faces_removed == 0
    np.testing.assert_array_equal(out.vertices, a.vertices)
    np.testing.assert_array_equal(out.faces, a.faces)


@pytest.mark.parametrize("rel", [
    "mcellteam_mesh_tools/a001_axon_raw.obj",
    "mcellteam_mesh_tools/d000_dendrite_soup.obj",
    "navis/hemibrain_722817260.ply",
    "trimesh/joined_tetrahedra.obj",
])
def test_raw_meshes_become_closed_manifolds_by_pymeshlab(rel):
    import pymeshlab

    mesh = cellmesh.read(shared_path(rel))
    out, report = cellmesh.repair(mesh)
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=out.vertices, face_matrix=out.faces.astype(np.int32)))
    topo = ms.get_topological_measures()
    assert topo["boundary_edges"] == 0
    assert topo["non_two_manifold_edges"] == 0 and topo["non_two_manifold_vertices"] == 0
    ms.compute_selection_by_self_intersections_per_face()
    assert ms.current_mesh().selected_face_number() == 0
    assert report.after["is_closed_oriented_manifold"]


def test_remove_self_intersections_keeps_a_handle_through_the_cut_out_region():
    """A torus whose cross-section ring 0 is turned past ring 1: the fold is cut out with a band
    around the tube. By default two patches close the band (the handle is lost, as the report
    says); with keep_handles a strip joins the band's rims and the Betti numbers stay (1, 2, 1)."""
    n_major, n_minor = 24, 12
    u = 2 * np.pi * np.arange(n_major) / n_major
    v = 2 * np.pi * np.arange(n_minor) / n_minor
    r = 2.0 + 0.5 * np.cos(v)[None, :]
    pts = np.stack([r * np.cos(u)[:, None], r * np.sin(u)[:, None], 0.5 * np.sin(v)[None, :] + 0 * u[:, None]], -1)
    pts = pts.reshape(-1, 3)
    turn = 1.5 * 2 * np.pi / n_major
    c, s = np.cos(turn), np.sin(turn)
    pts[:n_minor] = pts[:n_minor] @ np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]])
    idx = lambda i, j: (i % n_major) * n_minor + (j % n_minor)
    faces = []
    for i in range(n_major):
        for j in range(n_minor):
            a, b, cc, d = idx(i, j), idx(i + 1, j), idx(i + 1, j + 1), idx(i, j + 1)
            faces += [[a, b, cc], [a, cc, d]]
    mesh = cellmesh.SurfaceMesh(pts, np.array(faces))
    assert len(cellmesh.self_intersecting_pairs(mesh)) > 0
    kept, report = cellmesh.remove_self_intersections(mesh, keep_handles=True)
    assert report.pairs_after == 0 and len(cellmesh.self_intersecting_pairs(kept)) == 0
    assert tuple(report.betti_before) == (1, 2, 1)
    assert tuple(report.betti_after) == (1, 2, 1)
    assert tuple(cellmesh.info(kept).betti) == (1, 2, 1)
    _cut, default = cellmesh.remove_self_intersections(mesh)
    assert default.pairs_after == 0
    assert tuple(default.betti_after) != (1, 2, 1)
