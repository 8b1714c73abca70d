"""The command line: exit codes, one-line errors, --help on every verb, JSON keys."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

import cellmesh
from cellmesh.cli import VERBS, main

REQUIRED_KEYS = {
    "n_vertices", "n_faces", "n_edges", "n_boundary_edges", "n_nonmanifold_edges", "n_nonmanifold_vertices",
    "n_components", "euler_characteristic", "betti", "n_self_intersecting_faces", "area", "volume",
    "angle_min_deg", "angle_max_deg", "angle_std_deg", "radius_ratio_min", "radius_ratio_mean", "markers",
}


@pytest.fixture()
def sphere_file(tmp_path):
    m = cellmesh.datasets.icosphere(1.0, 2)
    markers = np.where(m.vertices[m.faces].mean(axis=1)[:, 2] > 0.8, 11, 0)
    p = tmp_path / "sphere.ply"
    cellmesh.write(cellmesh.SurfaceMesh(m.vertices, m.faces, markers, {11: "PSD"}), p)
    return p


def test_info_json_has_the_documented_keys(sphere_file, capsys):
    assert main(["info", "--json", str(sphere_file)]) == 0
    d = json.loads(capsys.readouterr().out)
    assert REQUIRED_KEYS <= d.keys()
    assert d["betti"] == [1, 0, 1] and d["n_faces"] == 320
    assert d["markers"]["11"] > 0 and d["markers"]["11"] + d["markers"]["0"] == 320
    assert d["marker_names"] == {"11": "PSD"}


def test_info_text_report_has_histogram(sphere_file, capsys):
    assert main(["info", str(sphere_file)]) == 0
    out = capsys.readouterr().out
    assert "162 vertices, 320 faces" in out and "b0=1 b1=0 b2=1" in out
    assert "50–  60°" in out and "PSD" in out


@pytest.mark.parametrize("ext", ["obj", "off", "stl", "vtu", "msh", "ply"])
def test_convert_keeps_markers(sphere_file, tmp_path, ext, capsys):
    out = tmp_path / f"out.{ext}"
    assert main(["convert", str(sphere_file), str(out)]) == 0
    a, b = cellmesh.read(sphere_file), cellmesh.read(out)
    assert b.n_faces == a.n_faces
    if ext == "stl":  # STL welds on read and stores floats: compare per face
        np.testing.assert_allclose(b.vertices[b.faces], a.vertices[a.faces], rtol=1e-6)
    else:
        np.testing.assert_allclose(b.vertices, a.vertices, rtol=1e-12)
    assert np.array_equal(b.markers, a.markers)


def test_bad_input_is_one_line_and_exit_1(tmp_path, capsys):
    bad = tmp_path / "broken.off"
    bad.write_text("OFF\n3 1 0\n0 0 0\n1 0 0\n")
    assert main(["info", str(bad)]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "broken.off" in err
    assert main(["info", str(tmp_path / "missing.obj")]) == 1
    assert "missing.obj" in capsys.readouterr().err
    assert main(["convert", str(bad), str(tmp_path / "x.zzz")]) == 1
    assert not (tmp_path / "x.zzz").exists()


def test_convert_refuses_to_overwrite_its_input(sphere_file, capsys):
    before = sphere_file.read_bytes()
    assert main(["convert", str(sphere_file), str(sphere_file)]) == 1
    assert sphere_file.read_bytes() == before


@pytest.mark.parametrize("verb", sorted(VERBS))
def test_every_verb_has_help(verb, capsys):
    with pytest.raises(SystemExit) as e:
        main([verb, "--help"])
    assert e.value.code == 0
    assert "usage: cellmesh " + verb in capsys.readouterr().out


@pytest.mark.parametrize("module", ["cellmesh.cli", "cellmesh"])
def test_console_script_runs(sphere_file, module):
    r = subprocess.run([sys.executable, "-m", module, "info", "--json", str(sphere_file)],
                       capture_output=True, text=True, check=True)
    assert json.loads(r.stdout)["n_vertices"] == 162


def test_unwritable_output_is_one_line(sphere_file, tmp_path, capsys):
    target = tmp_path / "no" / "such" / "dir" / "out.vtu"
    assert main(["convert", str(sphere_file), str(target)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "error" in err[0]


def test_condition_recipe_runs_the_recipe_not_the_default_pipeline(sphere_file, tmp_path):
    out, rep = tmp_path / "out.ply", tmp_path / "rep.json"
    assert main(["condition", "--recipe", "gamer", "--quiet", "--report", str(rep), str(sphere_file), str(out)]) == 0
    d = json.loads(rep.read_text())
    assert d["recipe"] == "gamer"
    ops = [s["operation"] for s in d["steps"]]
    assert ops.count("smooth") == 3 and ops.count("decimate") == 2 and ops[-1] == "smooth_normals"
    assert cellmesh.read(out).n_faces > 0
    # default-pipeline options are refused with a recipe
    assert main(["condition", "--recipe", "gamer", "--min-marker-width", "0", str(sphere_file), str(out)]) != 0


def test_condition_min_marker_width_reaches_the_remesh(sphere_file, tmp_path):
    out, rep = tmp_path / "out.ply", tmp_path / "rep.json"
    assert main(["condition", "--min-marker-width", "0", "--quiet", "--report", str(rep), str(sphere_file), str(out)]) == 0
    d = json.loads(rep.read_text())
    assert d["remesh"]["marker_faces_relabelled"] == 0
    assert set(np.unique(cellmesh.read(out).markers)) == {0, 11}
