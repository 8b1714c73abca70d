"""The default pipeline: repair → remesh → verify (`cellmesh.condition`, `cellmesh condition IN OUT`).

Each conditioned surface is checked by cellmesh's own exact check (verify), by pymeshlab's
self-intersection selection and topology measures (an independent oracle), and TetGen must
tetrahedralize it. The representative subset of ../shared/data covers raw, holed, non-manifold,
self-intersecting inputs, a soup and clean ones; the full sweep is bench/sweep_condition.py.
"""

from __future__ import annotations

import json
import os
import tempfile

import numpy as np
import pytest

import cellmesh
from cellmesh import datasets
from cellmesh.cli import main as cli_main

from . import exact_oracle
from .conftest import shared_path

# raw, holed, non-manifold, self-intersecting inputs, a soup, and clean ones
SUBSET = [
    "mcellteam_mesh_tools/d000_dendrite_soup.obj",  # soup: weld → closed
    "pmp-library/hole_capsule.off",  # holes
    "trimesh/joined_tetrahedra.obj",  # non-manifold
    "geometry-central/hourglass_ico.obj",  # non-manifold vertex
    "trimesh/wallhole.obj",  # panels with T-junctions, degenerate faces, self-intersections
    "mcellteam_mesh_tools/a001_axon_raw.obj",  # raw EM: non-manifold vertices, holes, self-intersections
    "rangamani_StochasticSpineSimulations/mushroom_PM_idealized.stl",  # clean
    "rangamani_spatial_mito_model/mito5_IMM_OMM.obj",  # nested pair with markers
    "libigl-tutorial-data/3holes.off",  # genus 3
]
# where the whole quality bar (min angle, angle spread, volume, distance) holds today; the full sweep
# over ../shared/data is bench/sweep_condition.py
QUALITY_SUBSET = [
    "rangamani_StochasticSpineSimulations/mushroom_PM_idealized.stl",
    "rangamani_spatial_mito_model/mito5_IMM_OMM.obj",
    "libigl-tutorial-data/3holes.off",
]


_ORACLE = r"""
import json, sys
import numpy as np
import pymeshlab
d = np.load(sys.argv[1])
ms = pymeshlab.MeshSet()
ms.add_mesh(pymeshlab.Mesh(vertex_matrix=d["v"], face_matrix=d["f"]))
topo = ms.get_topological_measures()
ms.compute_selection_by_self_intersections_per_face()
sel = np.flatnonzero(ms.current_mesh().face_selection_array()).tolist()
print(json.dumps({"si": sel, "topo": {k: int(v) for k, v in topo.items()}}))
"""


def run_in_fresh_process(script: str, **arrays: np.ndarray):
    """Run a pymeshlab `script` in a fresh Python process on `arrays` (saved to an .npz file whose
    path is its argument) and return the JSON its last output line holds."""
    import subprocess
    import sys

    with tempfile.TemporaryDirectory() as scratch:
        path = os.path.join(scratch, "arrays.npz")
        np.savez(path, **arrays)
        r = subprocess.run([sys.executable, "-c", script, path], capture_output=True, text=True, check=True)
    return json.loads(r.stdout.strip().splitlines()[-1])


def pymeshlab_oracle(mesh: cellmesh.SurfaceMesh) -> tuple[list[int], dict]:
    """The faces pymeshlab finds self-intersecting, and its topology, in a fresh process: its
    floating-point self-intersection test gives different answers on near-contacts once TetGen has
    run in the same process (seen here: 0 vs 4 faces on the same arrays)."""
    d = run_in_fresh_process(_ORACLE, v=mesh.vertices, f=mesh.faces.astype(np.int32))
    return d["si"], d["topo"]


_HAUSDORFF = r"""
import json, sys
import numpy as np
import pymeshlab
d = np.load(sys.argv[1])
ms = pymeshlab.MeshSet()
ms.add_mesh(pymeshlab.Mesh(vertex_matrix=d["va"], face_matrix=d["fa"]))
ms.add_mesh(pymeshlab.Mesh(vertex_matrix=d["vb"], face_matrix=d["fb"]))
kw = dict(samplevert=True, sampleedge=True, sampleface=True,
          samplenum=max(100000, 4 * len(d["fa"]) + 4 * len(d["fb"])))
ab = ms.get_hausdorff_distance(sampledmesh=0, targetmesh=1, **kw)["max"]
ba = ms.get_hausdorff_distance(sampledmesh=1, targetmesh=0, **kw)["max"]
print(json.dumps(max(ab, ba)))
"""


def pymeshlab_hausdorff_pct(reference: cellmesh.SurfaceMesh, mesh: cellmesh.SurfaceMesh) -> float:
    """pymeshlab's two-sided Hausdorff distance (vertex, edge and face samples, about four per face,
    as ../shared/tools/judge.py measures it) in percent of the reference's bounding-box diagonal."""
    d = run_in_fresh_process(_HAUSDORFF, va=reference.vertices, fa=reference.faces.astype(np.int32),
                             vb=mesh.vertices, fb=mesh.faces.astype(np.int32))
    diag = float(np.linalg.norm(reference.vertices.max(0) - reference.vertices.min(0)))
    return 100.0 * d / diag


def tetgen_accepts(mesh: cellmesh.SurfaceMesh) -> int:
    import tetgen

    here = os.getcwd()
    with tempfile.TemporaryDirectory() as scratch:
        os.chdir(scratch)
        try:
            _nodes, elems = tetgen.TetGen(mesh.vertices, mesh.faces.astype(np.int32)).tetrahedralize(
                switches="pq1.3/10YQ")[:2]
        finally:
            os.chdir(here)
    return len(elems)


def assert_fem_ready(out: cellmesh.SurfaceMesh, report) -> None:
    v = report.verification
    assert v.ok, [str(c) for c in v.failed]
    flagged, topo = pymeshlab_oracle(out)
    if flagged:
        # pymeshlab's float test (Moller) also flags disjoint, nearly coplanar faces of flat
        # facets (seen on hourglass_ico: two faces of one icosahedron facet 0.23 apart); every
        # face it flags must then be cleared by the exact rational oracle, pair by pair
        assert len(flagged) <= 8, f"pymeshlab finds {len(flagged)} self-intersecting faces"
        confirmed = exact_oracle.faces_intersecting_candidates(out.vertices, out.faces, flagged)
        assert not confirmed, f"self-intersecting pairs {sorted(confirmed)[:5]}"
    assert topo["boundary_edges"] == 0 and topo["non_two_manifold_edges"] == 0
    assert topo["non_two_manifold_vertices"] == 0
    assert tetgen_accepts(out) > 0


@pytest.mark.parametrize("rel", SUBSET)
def test_condition_makes_fem_ready_surfaces(rel):
    mesh = cellmesh.read(shared_path(rel))
    before = mesh.vertices.copy()
    out, report = cellmesh.condition(mesh)
    np.testing.assert_array_equal(mesh.vertices, before)  # input untouched
    assert_fem_ready(out, report)
    assert cellmesh.info(out).betti == list(report.repaired_betti)


@pytest.mark.parametrize("rel", QUALITY_SUBSET)
def test_condition_meets_the_quality_bar(rel):
    mesh = cellmesh.read(shared_path(rel))
    out, report = cellmesh.condition(mesh)
    f = report.verification.figures
    # the acceptance bar, against the repaired input
    assert f["angle_min_checked_deg"] >= 30.0
    assert f["angle_std_deg"] <= 6.0
    if f.get("volume_change_pct") is not None:
        assert abs(f["volume_change_pct"]) <= 1.0
    assert f["hausdorff_pct"] <= 0.5 + 1e-9
    # and the distance as the independent judge measures it (pymeshlab's denser sampling), against
    # the same repaired input (condition's repair step, which is deterministic)
    repaired, _ = cellmesh.repair(mesh, open_sheets="drop")
    assert pymeshlab_hausdorff_pct(repaired, out) <= 0.5
    assert report.verification.quality_ok, [str(c) for c in report.verification.failed]


def test_condition_keeps_markers_and_their_areas():
    mesh = cellmesh.read(shared_path("rangamani_spatial_mito_model/mito5_IMM_OMM.obj"))
    out, report = cellmesh.condition(mesh)
    assert {m.name for m in out.marker_table} == {m.name for m in mesh.marker_table}

    def areas(m):
        t = m.vertices[m.faces]
        a = 0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1)
        return {int(k): float(a[m.markers == k].sum()) for k in np.unique(m.markers)}

    a0, a1 = areas(report.repaired), areas(out)
    assert set(a0) == set(a1)
    for k in a0:
        assert abs(a1[k] - a0[k]) <= 0.02 * a0[k], (k, a0[k], a1[k])


def test_condition_of_a_raw_marching_cubes_ball():
    # jagged staircase, floating voxel islands and non-manifold vertices, like a raw segmentation
    mesh = datasets.noisy_sphere(1.0, voxel_size=0.08, noise=0.03, seed=0)
    out, report = cellmesh.condition(mesh)
    assert_fem_ready(out, report)
    # three floating voxel islands dropped; the two tunnels the noise made through the shell are kept
    assert report.repair.components_dropped == 3
    assert cellmesh.info(out).betti == [1, 4, 1]
    # the ball of radius 1 is kept within the tolerance plus the staircase's depth
    r = np.linalg.norm(out.vertices, axis=1)
    assert abs(r.mean() - 1.0) < 0.05


def test_condition_is_deterministic():
    mesh = datasets.noisy_sphere(1.0, voxel_size=0.15, noise=0.02, seed=1)
    a, _ = cellmesh.condition(mesh)
    b, _ = cellmesh.condition(mesh)
    np.testing.assert_array_equal(a.vertices, b.vertices)
    np.testing.assert_array_equal(a.faces, b.faces)


def test_moebius_is_refused_in_one_line_and_nothing_is_written(tmp_path, capsys):
    src = shared_path("geometry-central/moebius.obj")
    with pytest.raises(cellmesh.InvalidMeshError, match="orientable"):
        cellmesh.condition(cellmesh.read(src))
    out = tmp_path / "out.ply"
    assert cli_main(["condition", str(src), str(out)]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "orientable" in err
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_cli_condition_writes_surface_and_report(tmp_path):
    src = tmp_path / "ball.ply"
    cellmesh.write(datasets.noisy_sphere(1.0, voxel_size=0.15, noise=0.02, seed=2), src)
    out, rep = tmp_path / "ball.out.obj", tmp_path / "report.json"
    assert cli_main(["condition", str(src), str(out), "--tolerance", "0.5%", "--report", str(rep), "--quiet"]) == 0
    m = cellmesh.read(out)
    assert cellmesh.validate(m).ok
    d = json.loads(rep.read_text())
    assert d["verification"]["ok"] is True
    assert {c["name"] for c in d["verification"]["checks"]} >= {"closed", "oriented", "self_intersections",
                                                               "topology", "markers", "min_angle"}
    assert d["tolerance"] > 0 and d["remesh"]["max_deviation"] <= d["tolerance"] * (1 + 1e-9)


def test_tolerance_forms():
    from cellmesh.pipeline import resolve_tolerance

    m = datasets.icosphere(1.0, 2)
    diag = float(np.linalg.norm(m.vertices.max(0) - m.vertices.min(0)))
    assert resolve_tolerance(None, m) == pytest.approx(0.005 * diag)
    assert resolve_tolerance("1%", m) == pytest.approx(0.01 * diag)
    assert resolve_tolerance("0.02", m) == pytest.approx(0.02)
    for bad in ("-1", "abc%", 0.0, "nan"):
        with pytest.raises(cellmesh.InvalidArgumentError):
            resolve_tolerance(bad, m)


def test_recipe_and_pipeline_options_do_not_mix():
    with pytest.raises(cellmesh.InvalidArgumentError):
        cellmesh.condition(datasets.icosphere(1.0, 2), recipe="gamer", tolerance="1%")


def test_verify_names_what_failed():
    m = datasets.icosphere(1.0, 2)
    holed = cellmesh.SurfaceMesh(m.vertices, m.faces[1:])
    v = cellmesh.verify(holed, m)
    assert not v.ok
    failed = {c.name for c in v.failed if c.required}
    assert "closed" in failed and "topology" in failed
    with pytest.raises(cellmesh.VerificationError, match="closed: 3 boundary edges in 1 holes"):
        v.raise_if_failed()


def test_a_marker_dropped_with_an_open_sheet_is_reported():
    """A marked open sheet (a disc beside a closed ball) encloses no volume: the default pipeline
    drops it and says, by a failed (non-required) check naming the marker, that its region is gone."""
    ball = datasets.icosphere(1.0, 3)
    # a flat disc well away from the ball, marked 7 ("lamina")
    n = 24
    ang = np.linspace(0, 2 * np.pi, n, endpoint=False)
    rim = np.c_[3.0 + 0.5 * np.cos(ang), 0.5 * np.sin(ang), np.zeros(n)]
    v = np.vstack([ball.vertices, [[3.0, 0.0, 0.0]], rim])
    c = ball.n_vertices
    disc = np.array([[c, c + 1 + i, c + 1 + (i + 1) % n] for i in range(n)])
    f = np.vstack([ball.faces, disc])
    markers = np.r_[np.zeros(ball.n_faces, dtype=np.int32), np.full(n, 7, dtype=np.int32)]
    mesh = cellmesh.SurfaceMesh(v, f, markers, {7: "lamina"})
    out, report = cellmesh.condition(mesh)
    assert 7 not in set(out.markers.tolist())
    assert report.repair.open_sheets and report.repair.open_sheets[0]["dropped"]
    check = {c.name: c for c in report.verification.checks}["input_markers_kept"]
    assert not check.passed and not check.required
    assert "7 (lamina)" in check.detail
    assert report.verification.ok and not report.verification.quality_ok
