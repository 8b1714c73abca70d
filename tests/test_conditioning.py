"""Conditioning operations from Python and the CLI: properties, markers, determinism."""

from __future__ import annotations

import numpy as np
import pytest

import cellmesh
from cellmesh import SurfaceMesh, datasets
from cellmesh.cli import main

from .conftest import SHARED_DATA, shared_params, shared_path


def capped_sphere(k=3):
    m = datasets.icosphere(1.0, k)
    cap = m.vertices[m.faces].mean(axis=1)[:, 2] > 0.7
    return SurfaceMesh(m.vertices, m.faces, np.where(cap, 11, 0), {11: "PSD"})


def interface_length(mesh):
    """Total length of the edges between faces of different markers (closed manifold input)."""
    e = np.concatenate([mesh.faces[:, [0, 1]], mesh.faces[:, [1, 2]], mesh.faces[:, [2, 0]]])
    fm = np.tile(mesh.markers, 3)
    key = np.sort(e, axis=1)
    order = np.lexsort((key[:, 1], key[:, 0]))
    k, f = key[order], fm[order]
    assert (k[::2] == k[1::2]).all(), "every edge has exactly two faces"
    cut = f[::2] != f[1::2]
    return np.linalg.norm(mesh.vertices[k[::2][cut, 0]] - mesh.vertices[k[::2][cut, 1]], axis=1).sum()


def marker_area(mesh, k):
    p = mesh.vertices[mesh.faces[mesh.markers == k]]
    return 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1).sum()


def test_refine_everywhere_quadruples_and_keeps_topology_and_markers():
    m = capped_sphere(2)
    out, rep = cellmesh.refine(m)
    assert out.n_faces == 4 * m.n_faces == rep.faces_after
    i = cellmesh.info(out)
    assert i.betti == [1, 0, 1] and i.is_closed_oriented_manifold
    assert np.bincount(out.markers)[11] == 4 * np.bincount(m.markers)[11]
    assert out.marker_table.name_of(11) == "PSD"
    r = np.linalg.norm(out.vertices, axis=1)
    assert np.abs(r - 1).max() < 0.02  # butterfly stays near the sphere


def test_refine_midpoint_keeps_marker_areas_exactly():
    m = capped_sphere(2)
    out, _ = cellmesh.refine(m, max_edge_length=0.1, placement="midpoint")
    for k in (0, 11):
        assert abs(marker_area(out, k) - marker_area(m, k)) < 1e-9
    assert cellmesh.info(out).edge_length["max"] <= 0.1


def test_refine_rejects_a_bad_mask():
    with pytest.raises(cellmesh.InvalidArgumentError):
        cellmesh.refine(capped_sphere(1), faces=np.ones(3, dtype=bool))


def test_fill_holes_closes_a_cut_sphere():
    m = datasets.icosphere(1.0, 3)
    keep = m.vertices[m.faces].mean(axis=1)[:, 2] < 0.8
    cut = SurfaceMesh(m.vertices, m.faces[keep])
    out, rep = cellmesh.fill_holes(cut)
    assert rep.holes_found == rep.holes_filled == 1
    i = cellmesh.info(out)
    assert i.n_boundary_edges == 0 and i.betti == [1, 0, 1] and i.n_inconsistently_oriented_edges == 0
    full = cellmesh.info(m).volume
    assert abs(i.volume - full) / full < 0.02


def test_fill_holes_on_real_capsule():
    m = cellmesh.read(shared_path("pmp-library/hole_capsule.off"))
    out, rep = cellmesh.fill_holes(m, marker=7)
    i = cellmesh.info(out)
    assert rep.holes_filled == 3 and i.betti == [1, 0, 1] and i.n_self_intersecting_faces == 0
    assert (out.markers == 7).sum() == rep.faces_added


def test_flips_keep_topology_and_markers_and_are_deterministic():
    m = capped_sphere(3)
    rng = np.random.default_rng(1)
    jittered = SurfaceMesh(m.vertices + rng.normal(scale=0.04, size=m.vertices.shape), m.faces, m.markers,
                           m.marker_table)
    a, rep = cellmesh.flip_edges(jittered)
    b, _ = cellmesh.flip_edges(jittered)
    assert a == b
    assert rep.flips > 0
    assert cellmesh.info(a).betti == [1, 0, 1]
    assert np.array_equal(np.bincount(a.markers), np.bincount(m.markers))
    assert cellmesh.info(a).angle_min_deg >= cellmesh.info(jittered).angle_min_deg


def test_cli_fill_holes_and_refine(tmp_path, capsys):
    src = shared_path("pmp-library/hole_capsule.off")
    closed = tmp_path / "closed.ply"
    assert main(["fill-holes", str(src), str(closed), "--marker", "rim", "--report", str(tmp_path / "r.json")]) == 0
    assert (tmp_path / "r.json").exists()
    fine = tmp_path / "fine.obj"
    assert main(["refine", str(closed), str(fine), "--max-edge-length", "0.2"]) == 0
    assert cellmesh.info(cellmesh.read(fine)).betti == [1, 0, 1]
    assert main(["fill-holes", str(src), str(tmp_path / "x.ply"), "--marker", "abc"]) == 1
    assert "--marker" in capsys.readouterr().err


def test_smooth_improves_angles_keeps_topology_markers_and_volume():
    m = capped_sphere(3)
    rng = np.random.default_rng(2)
    noisy = SurfaceMesh(m.vertices + rng.normal(scale=0.01, size=m.vertices.shape), m.faces, m.markers,
                        m.marker_table)
    out, rep = cellmesh.smooth(noisy, iterations=10)
    a, b = cellmesh.info(noisy), cellmesh.info(out)
    assert b.betti == a.betti == [1, 0, 1]
    assert b.angle_min_deg > a.angle_min_deg and b.angle_std_deg < a.angle_std_deg
    assert abs(b.volume - a.volume) / a.volume < 0.02
    assert set(np.unique(out.markers)) == {0, 11} and rep.curve_vertices > 0
    assert rep.iterations == 10 and rep.max_displacement > 0


def test_smooth_fixed_boundary_does_not_move_marker_boundary():
    m = capped_sphere(3)
    out, _ = cellmesh.smooth(m, iterations=5, boundary="fixed", flips=False)
    on_boundary = np.zeros(m.n_vertices, bool)
    for k in (0, 11):
        on_boundary[np.unique(m.faces[m.markers == k])] ^= True
    # vertices touching both markers are exactly the marker-boundary vertices
    both = np.zeros(m.n_vertices, bool)
    both[np.intersect1d(np.unique(m.faces[m.markers == 0]), np.unique(m.faces[m.markers == 11]))] = True
    assert both.any()
    assert np.array_equal(out.vertices[both], m.vertices[both])


def test_smooth_normals_keeps_closed_surface():
    m = datasets.noisy_sphere(voxel_size=0.15)
    fixed, _ = cellmesh.flip_edges(m) if cellmesh.info(m).n_nonmanifold_edges == 0 else (m, None)
    out, rep = cellmesh.smooth_normals(fixed, iterations=2, k=1.0)
    assert rep.iterations == 2
    assert cellmesh.info(out).n_boundary_edges == 0


def test_cli_smooth(tmp_path, capsys):
    src = shared_path("libigl-tutorial-data/fertility.off")
    out = tmp_path / "s.ply"
    assert main(["smooth", str(src), str(out), "--iterations", "3"]) == 0
    assert cellmesh.info(cellmesh.read(out)).betti == cellmesh.info(cellmesh.read(src)).betti
    assert main(["smooth-normals", str(out), str(tmp_path / "n.ply"), "-K", "2"]) == 0


def test_decimate_keeps_topology_markers_and_manifoldness():
    m = capped_sphere(4)
    out, rep = cellmesh.decimate(m, edge_length_ratio=1.5, iterations=3)
    i = cellmesh.info(out)
    assert rep.vertices_after < 0.6 * rep.vertices_before == 0.6 * m.n_vertices
    assert i.betti == [1, 0, 1] and i.is_closed_oriented_manifold
    assert set(np.unique(out.markers)) == {0, 11} and out.marker_table.name_of(11) == "PSD"
    # marker-boundary vertices are never removed: the interface keeps its length
    assert abs(interface_length(out) - interface_length(m)) / interface_length(m) < 0.02


def test_decimate_to_a_target_and_determinism():
    m = datasets.torus(2.0, 0.6, 60, 20)
    a, rep = cellmesh.decimate(m, target_ratio=0.5, iterations=10, edge_length_ratio=10.0)
    b, _ = cellmesh.decimate(m, target_ratio=0.5, iterations=10, edge_length_ratio=10.0)
    assert a == b
    assert rep.vertices_after <= 0.5 * m.n_vertices + 1
    assert cellmesh.info(a).betti == [1, 2, 1]


def test_gamer_recipe_on_mushroom_spine_beats_pygamer_figures(tmp_path, capsys):
    """PyGAMer's BlendGAMer recipe gives min angle 25.8°, angle std 14.5° on this mesh."""
    src = shared_path("rangamani_StochasticSpineSimulations/mushroom_PM_idealized.stl")
    out = tmp_path / "c.ply"
    assert main(["condition", "--recipe", "gamer", str(src), str(out), "--report", str(tmp_path / "r.json")]) == 0
    before, after = cellmesh.info(cellmesh.read(src)), cellmesh.info(cellmesh.read(out))
    assert after.angle_min_deg >= 25.8 and after.angle_std_deg <= 14.5
    assert after.betti == before.betti and after.n_self_intersecting_faces == 0
    assert abs(after.volume - before.volume) / before.volume <= 0.02
    assert main(["condition", str(src), str(tmp_path / "d.ply"), "--quiet"]) == 0  # the default pipeline
    assert cellmesh.validate(cellmesh.read(tmp_path / "d.ply")).ok


def test_remesh_keeps_the_cut_base_rim_of_the_mushroom_spine_from_its_first_run():
    """The spine's flat cut base meets the neck at a 90° rim that a smooth output at the mean edge
    length would round off by 2.6 times the tolerance; the rim is kept as a constrained curve from
    the first run, so no repair round is needed, and the two-sided distance stays within it."""
    m, _ = cellmesh.orient(cellmesh.read(shared_path("rangamani_StochasticSpineSimulations/mushroom_PM_idealized.stl")))
    e = np.unique(np.sort(np.concatenate([m.faces[:, [0, 1]], m.faces[:, [1, 2]], m.faces[:, [2, 0]]]), axis=1), axis=0)
    L = float(np.linalg.norm(m.vertices[e[:, 0]] - m.vertices[e[:, 1]], axis=1).mean())
    out, rep = cellmesh.remesh(m, target_edge_length=L)
    assert rep.rim_crease_edges == 13  # the base's rim: a 13-gon at z = 0.5
    assert rep.repair_rounds == 0 and rep.tolerance_met
    assert len(rep.attempts) == 1 and rep.attempts[0]["feature_angle"] == 60.0  # one run, creases at 60°
    d_in_out, d_out_in = cellmesh.hausdorff_distance(m, out)
    assert max(d_in_out, d_out_in) <= rep.tolerance
    info = cellmesh.info(out)
    assert info.angle_min_deg >= 30.0 and info.angle_std_deg <= 6.0
    assert info.betti == cellmesh.info(m).betti and info.n_self_intersecting_faces == 0
    # a feature angle given by the caller replaces the prediction
    _, rep2 = cellmesh.remesh(m, target_edge_length=L, feature_angle=179.0)
    assert rep2.rim_crease_edges == 0


def test_recipe_output_is_byte_identical_for_1_and_2_threads(tmp_path):
    """Determinism: same input and options → the same bytes for any thread count."""
    import os
    import subprocess
    import sys

    src = shared_path("libigl-tutorial-data/3holes.off")
    outs = []
    for n in (1, 2):
        out = tmp_path / f"t{n}.ply"
        env = dict(os.environ, RAYON_NUM_THREADS=str(n))
        subprocess.run([sys.executable, "-m", "cellmesh.cli", "condition", "--recipe", "gamer", "--quiet",
                        str(src), str(out)], check=True, env=env)
        outs.append(out.read_bytes())
    assert outs[0] == outs[1]


@pytest.mark.parametrize("row", shared_params())
def test_smoothing_and_flips_keep_betti_on_every_closed_orientable_manifold(row):
    """Every closed orientable 2-manifold of ../shared/data (after orienting): Euler characteristic
    and Betti numbers unchanged by smoothing with flips and by flips alone."""
    m = cellmesh.read(SHARED_DATA / row["local_path"])
    m, _ = cellmesh.orient(cellmesh.weld(m))
    before = cellmesh.info(m, self_intersections=False)
    if not before.is_closed_oriented_manifold:
        pytest.skip("open, non-manifold or non-orientable: outside this property's domain")
    for out, _ in (cellmesh.smooth(m, iterations=3), cellmesh.flip_edges(m)):
        after = cellmesh.info(out, self_intersections=False)
        assert after.betti == before.betti and after.euler_characteristic == before.euler_characteristic
        assert after.is_closed_oriented_manifold
        assert np.array_equal(np.unique(out.markers), np.unique(m.markers))


def test_cli_masks_restrict_the_operation(tmp_path):
    import json as _json

    m = capped_sphere(3)
    src = tmp_path / "s.ply"
    cellmesh.write(m, src)
    top = np.flatnonzero(m.vertices[:, 2] > 0.5)
    (tmp_path / "mask.json").write_text(_json.dumps(top.tolist()))
    out = tmp_path / "o.ply"
    assert main(["smooth", str(src), str(out), "--vertex-mask", str(tmp_path / "mask.json"), "--iterations", "3",
                 "--no-flips", "--quiet"]) == 0
    r = cellmesh.read(out)
    moved = np.flatnonzero(np.any(r.vertices != m.vertices, axis=1))
    assert len(moved) > 0 and set(moved.tolist()) <= set(top.tolist())
    np.save(tmp_path / "faces.npy", np.arange(10))
    assert main(["refine", str(src), str(tmp_path / "r.ply"), "--faces", str(tmp_path / "faces.npy"), "--quiet"]) == 0
    assert cellmesh.read(tmp_path / "r.ply").n_faces > m.n_faces
    assert main(["smooth", str(src), str(out), "--vertex-mask", str(tmp_path / "nope.json")]) == 1


def test_smoothing_keeps_marker_boundary_length():
    m = capped_sphere(4)
    rng = np.random.default_rng(3)
    noisy = SurfaceMesh(m.vertices + rng.normal(scale=0.005, size=m.vertices.shape), m.faces, m.markers,
                        m.marker_table)
    out, _ = cellmesh.smooth(noisy, iterations=10)
    assert set(np.unique(out.markers)) == {0, 11}
    assert abs(interface_length(out) - interface_length(noisy)) / interface_length(noisy) < 0.02


def test_decimate_vertex_mask_keeps_unselected_vertices():
    m = datasets.icosphere(1.0, 4)
    lower = np.flatnonzero(m.vertices[:, 2] < -0.3)
    out, rep = cellmesh.decimate(m, vertex_mask=np.setdiff1d(np.arange(m.n_vertices), lower), iterations=2,
                                 preserve_volume=False)
    assert rep.vertices_removed > 0
    far = m.vertices[m.vertices[:, 2] < -0.5]
    kept = {tuple(p) for p in out.vertices.tolist()}
    assert all(tuple(p) in kept for p in far.tolist())


def test_thin_er_of_the_spine_is_remeshed_within_the_tolerance():
    # the ER of the bundled spine at the mesh job's automatic 2.5 voxels: a thin tube whose first
    # run misses the tolerance (by 9 %) and whose deviation needs rounds of local refinement (two
    # stalled rounds used to end them at 1.11 x the tolerance); the remesh keeps refining while it
    # is outside the tolerance: its first round stalls (1.07 x) and the second gets within it
    from cellmesh.labelvolume import surfaces_from_labels

    vol = datasets.spine()
    (er,) = [m for _label, name, m in surfaces_from_labels(vol.labels, (0.008,) * 3, names={1: "cytosol", 2: "ER"})
             if name == "ER"]
    out, rep = cellmesh.condition(er, target_edge_length=0.02, tolerance="0.5%", strict=False)
    r = rep.remesh
    assert r.max_deviation <= r.tolerance, (r.max_deviation, r.tolerance, r.repair_rounds)
    assert r.repair_rounds >= 2
    assert rep.verification.ok and rep.verification.figures["hausdorff_pct"] <= 0.5


def test_hemibrain_at_its_mean_edge_length_comes_out_without_self_intersections():
    # hemibrain's neuron at the repaired input's mean edge length as an explicit target: the
    # run at that length used to leave a crumpled knot of short edges at a thin part whose
    # crossings the last resort could not refill, and the remesh kept its run at 0.95 of the
    # length; since the angle descent's interpolating line search the run at the length itself
    # comes out clean. Either way the kept run is at most that long and the output is closed
    # and crosses nowhere
    m = cellmesh.read(shared_path("navis/hemibrain_722817260.ply"))
    r = cellmesh.repair(m)[0]
    e = np.concatenate([r.faces[:, [0, 1]], r.faces[:, [1, 2]], r.faces[:, [2, 0]]])
    length = float(np.linalg.norm(r.vertices[e[:, 0]] - r.vertices[e[:, 1]], axis=1).mean())
    out, rep = cellmesh.condition(m, target_edge_length=length, strict=False)
    # (its angle spread may miss the bar of 6 at this length: the faceted, thin input)
    failed = {c.name for c in rep.verification.failed}
    assert failed <= {"angle_std"}, [str(c) for c in rep.verification.failed]
    assert rep.remesh.n_self_intersecting_pairs == 0
    assert len(cellmesh.self_intersecting_pairs(out)) == 0
    assert cellmesh.info(out).is_closed_oriented_manifold
    kept = [a for a in rep.remesh.attempts if a["kept"]]
    assert len(kept) == 1 and kept[0]["target_edge_length"] <= length
    assert rep.remesh.target_edge_length == kept[0]["target_edge_length"]
    assert rep.remesh.repair_rounds == kept[0]["repair_rounds"]
    assert rep.verification.figures["hausdorff_pct"] <= 0.5
