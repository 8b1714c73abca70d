"""BlendGAMer's recipe (`condition --recipe gamer`) on the conditioning issue's acceptance meshes.

PyGAMer's figures for the same recipe, measured here: mushroom_PM_idealized min angle 25.8°,
angle std 14.5°; 1CID 8.5°, 13.2°; complex_myocardial 3.7°, 17.5° (then TetGen refused it).
cellmesh must be at least as good, and ≥ 20°, ≤ 12° where no figure is given; |volume change| ≤ 2%
(per closed component after orienting); Betti numbers kept; no self-intersections; no failed step.
"""

from __future__ import annotations

import pytest

import cellmesh

from .conftest import shared_path

CASES = {
    "rangamani_StochasticSpineSimulations/mushroom_PM_idealized.stl": (25.8, 14.5),
    "mcellteam_gamer-v1/1CID_molecular_surface.off": (8.5, 13.2),
    "mcellteam_gamer-v1/complex_myocardial_surface.off": (3.7, 17.5),
    "rangamani_spatial_mito_model/mito5_IMM_OMM.obj": (20.0, 12.0),
    "rangamani_spatial_mito_model/mito11_IMM_OMM.obj": (20.0, 12.0),
    "libigl-tutorial-data/fertility.off": (20.0, 12.0),
    "libigl-tutorial-data/3holes.off": (20.0, 12.0),
}


@pytest.mark.parametrize("rel", sorted(CASES))
def test_gamer_recipe_meets_or_beats_pygamer(rel):
    min_angle, max_std = CASES[rel]
    mesh = cellmesh.read(shared_path(rel))
    out, report = cellmesh.condition(mesh, recipe="gamer")
    assert [s.operation for s in report.steps] == ["orient", "smooth", "decimate", "smooth", "decimate",
                                                   "smooth", "smooth_normals"]
    oriented, _ = cellmesh.orient(mesh)
    a, b = cellmesh.info(oriented), cellmesh.info(out)
    assert b.angle_min_deg >= min_angle
    assert b.angle_std_deg <= max_std
    assert b.betti == a.betti
    assert b.n_self_intersecting_faces == 0
    assert len(a.component_volumes) == len(b.component_volumes)
    for va, vb in zip(sorted(a.component_volumes), sorted(b.component_volumes)):
        assert abs(vb - va) / va <= 0.02
    assert b.is_closed_oriented_manifold
