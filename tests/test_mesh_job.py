"""The main job (`cellmesh mesh`), its report, provenance, units and the bundled spine.

Built-in shapes only (icospheres, balls in a label volume, a small `datasets.spine`), so the file runs
in well under a minute. Meshes from a rerun (`--reproduce`) must be byte-identical; every figure in
report.html must decode as a PNG; the report's tables must agree with `cellmesh info`.
"""

from __future__ import annotations

import base64
import io
import json
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest

import cellmesh
from cellmesh import SurfaceMesh, datasets
from cellmesh.exceptions import CellmeshError
from cellmesh.cli import main as cli
from cellmesh.job import OPTIONS, config_toml, default_config, resolve_config
from cellmesh.labelvolume import marker_hosts, read_label_volume, surfaces_from_labels
from cellmesh.units import normalize_unit, unit_factor

MESH_FILES = {"dolfinx": ["mesh.xdmf", "mesh.h5", "mesh.markers.json"], "gmsh": ["mesh.msh", "mesh.markers.json"],
              "vtk": ["mesh.vtu", "mesh.markers.json"], "smart": ["mesh.h5", "mesh.markers.json"],
              "dolfin": ["mesh.xml", "mesh_cell_markers.xml", "mesh_facet_markers.xml", "mesh.markers.json"]}


def _leftovers(folder: Path) -> list[str]:
    return [p.name for p in folder.iterdir() if ".partial-" in p.name or ".old-" in p.name]


def _figures(html: str) -> list[bytes]:
    return [base64.b64decode(m) for m in re.findall(r'src="data:image/png;base64,([A-Za-z0-9+/=]+)"', html)]


def _cell(html: str, surface: str, stage: str, key: str) -> str:
    m = re.search(rf'data-surface="{re.escape(surface)}" data-stage="{re.escape(stage)}" data-key="{key}" data-value="([^"]*)"', html)
    assert m, f"no table cell for {surface}/{stage}/{key}"
    return m.group(1)


def _info_json(path: Path, capsys) -> dict:
    capsys.readouterr()
    assert cli(["info", "--json", str(path)]) == 0
    return json.loads(capsys.readouterr().out)


def _mesh_bytes(out: Path) -> dict[str, bytes]:
    """Every file of a job's output except the ones that record timings (provenance, report)."""
    return {str(p.relative_to(out)): p.read_bytes() for p in sorted(out.rglob("*"))
            if p.is_file() and p.name not in ("provenance.json", "report.html")}


# ------------------------------------------------------------------ shapes, units, volumes
def test_datasets_shapes():
    e = datasets.ellipsoid(1.0, 0.75, 0.5, 4)
    i = cellmesh.info(e)
    assert i.betti == [1, 0, 1] and i.n_faces == 20 * 4**4
    assert i.volume == pytest.approx(4 / 3 * np.pi * 1.0 * 0.75 * 0.5, rel=5e-3)
    n = datasets.nested_spheres((1.0, 0.5, 0.2), 2)
    ni = cellmesh.info(n)
    assert ni.n_components == 3 and ni.betti == [3, 0, 3]
    assert ni.component_volumes == pytest.approx(sorted(ni.component_volumes, reverse=True))  # outermost first


def test_units():
    assert unit_factor("nm", "um") == pytest.approx(1e-3)
    assert unit_factor("µm", "nm") == pytest.approx(1e3)
    assert normalize_unit("μm") == "um"
    with pytest.raises(cellmesh.InvalidArgumentError, match="unknown length unit"):
        normalize_unit("furlong")


def test_label_volume_nested_balls_and_marker_host(tmp_path):
    vs = 0.5
    ax = np.arange(40) * vs
    x, y, z = np.meshgrid(ax, ax, ax, indexing="ij")
    r = np.sqrt((x - 10) ** 2 + (y - 10) ** 2 + (z - 10) ** 2)
    lab = np.zeros(x.shape, np.int32)
    lab[r <= 8] = 1
    lab[r <= 3.5] = 2
    lab[(r <= 8) & (r > 7.2) & (z > 16)] = 5  # a cap of marker voxels at the top of label 1
    assert marker_hosts(lab, {5: "cap"}) == {5: 1}
    surfs = surfaces_from_labels(lab, vs, names={1: "cell", 2: "organelle"}, markers={5: "cap"})
    assert [(k, n) for k, n, _ in surfs] == [(1, "cell"), (2, "organelle")]
    cell, org = surfs[0][2], surfs[1][2]
    for m, voxels in ((cell, (lab != 0).sum()), (org, (lab == 2).sum())):
        i = cellmesh.info(m)
        assert i.betti == [1, 0, 1] and i.is_closed_oriented_manifold
        assert i.volume == pytest.approx(voxels * vs**3, rel=0.05)  # marching cubes at 0.5 ≈ the voxel count
    # voxel centres at index * voxel size: the surfaces are centred on (10, 10, 10)
    assert cell.vertices.mean(axis=0) == pytest.approx([10, 10, 10], abs=0.2)
    # TIFF and .npy give the same array
    tifffile = pytest.importorskip("tifffile")
    tifffile.imwrite(tmp_path / "v.tif", lab.astype(np.uint8))
    np.save(tmp_path / "v.npy", lab)
    assert np.array_equal(read_label_volume(tmp_path / "v.tif"), read_label_volume(tmp_path / "v.npy"))
    # and MRC (cryo-ET and EM segmentations), axes as stored
    mrcfile = pytest.importorskip("mrcfile")
    with mrcfile.new(tmp_path / "v.mrc") as f:
        f.set_data(lab.astype(np.int16))
    assert np.array_equal(read_label_volume(tmp_path / "v.mrc"), lab)


def test_touching_labels_side_by_side_are_found_nested_ones_not():
    from cellmesh.labelvolume import touching_labels

    a = np.zeros((12, 8, 8), int)
    a[2:6, 2:6, 2:6] = 1
    a[6:10, 2:6, 2:6] = 2  # side by side with 1: 16 shared voxel faces
    a[3:5, 3:5, 3:5] = 3  # inside 1 (touching only 1's voxels)
    assert touching_labels(a, [1, 2, 3]) == [(1, 2, 16)]
    assert touching_labels(a, [1, 3]) == []
    # 3 reaching the outside of 1 is not nested any more
    a[3:5, 3:5, 1:5] = 3
    assert [pair[:2] for pair in touching_labels(a, [1, 3])] == [(1, 3)]


def test_job_refuses_touching_labels_before_meshing(tmp_path):
    a = np.zeros((12, 8, 8), np.int16)
    a[2:6, 2:6, 2:6] = 1
    a[6:10, 2:6, 2:6] = 2
    np.save(tmp_path / "v.npy", a)
    assert cli(["mesh", str(tmp_path / "v.npy"), "-o", str(tmp_path / "out")]) == 1
    assert not (tmp_path / "out").exists()


def test_label_surface_too_fine_for_the_automatic_length_is_conditioned_at_its_own(tmp_path, monkeypatch):
    # a label whose surface fails verification at the automatic 2.5 voxels (a voxel-thin sheet
    # with voxel-sized handles does) is conditioned again at condition's own length
    import cellmesh.job as job
    from cellmesh.exceptions import VerificationError

    real = cellmesh.condition
    calls = []

    def fussy(mesh, *, target_edge_length=None, **kw):
        calls.append(target_edge_length)
        if target_edge_length is not None:
            raise VerificationError("verification failed: self_intersections: 3 faces intersect another face")
        return real(mesh, target_edge_length=target_edge_length, **kw)

    monkeypatch.setattr(cellmesh, "condition", fussy)
    a = np.zeros((10, 10, 10), np.int16)
    a[2:8, 2:8, 2:8] = 1
    np.save(tmp_path / "v.npy", a)
    result = job.mesh_job(tmp_path / "v.npy", tmp_path / "out", config={"labels": {"voxel_size": [1.0, 1.0, 1.0]}})
    assert calls[0] == pytest.approx(2.5) and calls[1] is None
    (surf,) = result.summary()["surfaces"]
    assert "2.5 voxels" in surf["note"] and "self_intersections" in surf["note"]
    assert surf["target_edge_length"] < 2.5


def test_label_surface_below_the_bar_at_the_automatic_length_is_conditioned_finer(tmp_path, monkeypatch):
    # a surface that meets every required check at the automatic 2.5 voxels but misses a quality
    # figure (here the angle spread, as a thin ER can) is conditioned again at 0.9 of it; the
    # first result that meets the bar is kept, and the note says so
    import dataclasses

    import cellmesh.job as job
    from cellmesh.verification import Check, Verification

    real = cellmesh.condition
    calls = []

    def fussy(mesh, *, target_edge_length=None, **kw):
        calls.append(target_edge_length)
        out, rep = real(mesh, target_edge_length=target_edge_length, **kw)
        # the figures of this small voxel ball are not the point: the job's choice is. The
        # automatic length's result misses the angle spread, the finer one meets every figure
        v = rep.verification
        kept = [c for c in v.checks if c.required or c.passed]
        if len(calls) == 1:
            kept.append(Check("angle_std", False, "angle standard deviation 6.2° (bar 6°)", False))
        return out, dataclasses.replace(rep, verification=Verification(kept, v.figures))

    monkeypatch.setattr(cellmesh, "condition", fussy)
    g = np.indices((18, 18, 18)) - 8.5
    a = ((g**2).sum(axis=0) < 7.0**2).astype(np.int16)  # a ball 14 voxels across
    np.save(tmp_path / "v.npy", a)
    result = job.mesh_job(tmp_path / "v.npy", tmp_path / "out", config={"labels": {"voxel_size": [1.0, 1.0, 1.0]}})
    assert calls == [pytest.approx(2.5), pytest.approx(2.25)]
    (surf,) = result.summary()["surfaces"]
    assert "below the bar (angle_std)" in surf["note"] and "2.25" in surf["note"]
    assert surf["target_edge_length"] == pytest.approx(2.25)


def test_truncated_mrc_is_a_clear_error(tmp_path):
    pytest.importorskip("mrcfile")
    (tmp_path / "bad.mrc").write_bytes(b"\0" * 100)
    with pytest.raises(CellmeshError, match="bad.mrc"):
        read_label_volume(tmp_path / "bad.mrc")


SHARED_MRC = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "pycurv" / "vesicle3_labels.mrc"


@pytest.mark.skipif(not SHARED_MRC.exists(), reason="../shared/data is absent (pycurv vesicle3_labels.mrc)")
def test_real_mrc_segmentation_gives_closed_surfaces():
    pytest.importorskip("mrcfile")
    labels = read_label_volume(SHARED_MRC)
    assert labels.shape == (50, 100, 100)
    found = list(surfaces_from_labels(labels, (1.0, 1.0, 1.0)))
    assert {label for label, _, _ in found} == set(np.unique(labels).tolist()) - {0}
    for _, _, mesh in found:
        i = cellmesh.info(mesh)
        assert i.is_closed_oriented_manifold and i.volume > 0


def test_spine_dataset_labels():
    v = datasets.spine(voxel_size=12.0, size=0.8)
    assert v.unit == "nm" and v.voxel_size == (12.0, 12.0, 12.0)
    assert set(np.unique(v.labels).tolist()) == {0, 1, 2, 3}
    assert np.array_equal(v.labels, datasets.spine(voxel_size=12.0, size=0.8).labels)  # deterministic
    assert not np.array_equal(v.labels, datasets.spine(voxel_size=12.0, size=0.8, seed=1).labels)
    assert marker_hosts(v.labels, v.markers) == {3: 1}  # the PSD lies in the cytosol, at the membrane
    psd = np.argwhere(v.labels == 3)
    assert psd[:, 2].min() > np.argwhere(v.labels == 2)[:, 2].max() - 5  # on the head, above the ER


# ------------------------------------------------------------------ config
def test_print_config_is_the_commented_defaults(capsys):
    assert cli(["mesh", "--print-config"]) == 0
    text = capsys.readouterr().out
    assert tomllib.loads(text) == default_config()
    for o in OPTIONS:  # every key is preceded by its help
        assert f"# {o.help}\n{o.key} = " in text
    assert resolve_config(tomllib.loads(config_toml())) == default_config()


def test_unknown_config_key_is_one_line_and_writes_nothing(tmp_path, capsys):
    datasets.icosphere(1.0, 2).vertices  # noqa: B018
    cellmesh.write(datasets.icosphere(1.0, 2), tmp_path / "cell.ply")
    cfg = tmp_path / "job.toml"
    cfg.write_text("[tetmesh]\nmin_dihedrall = 12\n")
    out = tmp_path / "out"
    assert cli(["mesh", str(tmp_path / "cell.ply"), "--config", str(cfg), "-o", str(out)]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "tetmesh.min_dihedrall" in err and "--print-config" in err
    assert not out.exists() and not _leftovers(tmp_path)


def _open_sheet(n: int = 8) -> SurfaceMesh:
    """A flat square sheet: open, encloses no volume, cannot become a closed membrane."""
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    v = np.stack([i.ravel(), j.ravel(), np.zeros(n * n)], axis=1).astype(float)
    a = (i[:-1, :-1] * n + j[:-1, :-1]).ravel()
    f = np.concatenate([np.stack([a, a + n, a + n + 1], 1), np.stack([a, a + n + 1, a + 1], 1)])
    return SurfaceMesh(v, f)


@pytest.mark.parametrize("case", ["missing", "format", "open", "volume_and_surface"])
def test_bad_input_is_one_line_and_writes_nothing(tmp_path, capsys, case):
    good = tmp_path / "cell.ply"
    cellmesh.write(datasets.icosphere(1.0, 2), good)
    if case == "missing":
        args, words = [str(tmp_path / "nope.ply")], ["nope.ply", "no such file"]
    elif case == "format":
        (tmp_path / "cell.xyz").write_text("1 2 3\n")
        args, words = [str(tmp_path / "cell.xyz")], ["cell.xyz", "unknown input format", "convert"]
    elif case == "open":
        cellmesh.write(_open_sheet(), tmp_path / "sheet.ply")
        args, words = [str(tmp_path / "sheet.ply")], ["sheet.ply", "no closed surface", "cellmesh info"]
    else:
        np.save(tmp_path / "v.npy", np.ones((4, 4, 4), np.uint8))
        args, words = [str(tmp_path / "v.npy"), str(good)], ["label volume or surface meshes"]
    out = tmp_path / "out"
    assert cli(["mesh", *args, "-o", str(out)]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    for w in words:
        assert w in err
    assert not out.exists() and not _leftovers(tmp_path)


def test_failure_during_export_leaves_no_partial_outputs(tmp_path, monkeypatch, capsys):
    import cellmesh.export as ex

    cellmesh.write(datasets.icosphere(1.0, 2), tmp_path / "cell.ply")
    real, calls = ex.export, []

    def flaky(mesh, path, **kw):
        calls.append(path)
        if len(calls) == 3:
            raise cellmesh.MeshIOError(f"{path}: disk full (simulated)")
        return real(mesh, path, **kw)

    monkeypatch.setattr(ex, "export", flaky)
    out = tmp_path / "out"
    out.mkdir()
    (out / "old.txt").write_text("keep me")
    assert cli(["mesh", str(tmp_path / "cell.ply"), "-o", str(out), "--overwrite", "--quiet"]) == 1
    assert "disk full" in capsys.readouterr().err
    assert [p.name for p in out.iterdir()] == ["old.txt"] and not _leftovers(tmp_path)  # the old OUTDIR is untouched


# ------------------------------------------------------------------ a surface job: report, provenance, reproduce
@pytest.fixture(scope="module")
def surface_job(tmp_path_factory):
    d = tmp_path_factory.mktemp("surface_job")
    cellmesh.write(datasets.icosphere(1.0, 3), d / "cell.ply")
    cellmesh.write(datasets.icosphere(0.45, 2), d / "er.ply")
    out = d / "out"
    rc = cli(["mesh", str(d / "cell.ply"), str(d / "er.ply"), "-o", str(out), "--quiet"])
    assert rc == 0
    return d, out


def test_surface_job_outputs_and_provenance(surface_job):
    d, out = surface_job
    for folder, names in MESH_FILES.items():
        for n in names + ["provenance.json"]:
            assert (out / folder / n).is_file(), f"{folder}/{n}"
    for n in ("cell.ply", "cell.xdmf", "er.ply", "er.xdmf", "provenance.json"):
        assert (out / "surfaces" / n).is_file()
    prov = json.loads((out / "provenance.json").read_text())
    assert prov["cellmesh"]["version"] == cellmesh.__version__ and "git_commit" in prov["cellmesh"]
    assert [Path(i["path"]).name for i in prov["inputs"]] == ["cell.ply", "er.ply"]
    import hashlib

    assert prov["inputs"][0]["sha256"] == hashlib.sha256((d / "cell.ply").read_bytes()).hexdigest()
    assert prov["parameters"] == resolve_config(prov["parameters"])  # every option, checked
    assert prov["parameters"]["output"]["unit"] == "um"
    assert set(prov["timings"]) >= {"read", "condition", "tetmesh", "export", "report"}
    assert prov["dependencies"]["numpy"] == np.__version__ and prov["platform"]["python"]
    # every provenance.json is the same record; mesh files embed its stable part only
    for p in out.rglob("provenance.json"):
        assert json.loads(p.read_text()) == prov
    xdmf = (out / "dolfinx" / "mesh.xdmf").read_text()
    embedded = json.loads(re.search(r'<Information Name="provenance"><!\[CDATA\[(.*)\]\]></Information>', xdmf, re.S).group(1))
    assert embedded["parameters"] == prov["parameters"] and "timings" not in embedded and "created" not in embedded
    assert embedded["inputs"][1] == {"name": "er.ply", "sha256": prov["inputs"][1]["sha256"]}
    msh = (out / "gmsh" / "mesh.msh").read_text()
    assert "$Comments\ncellmesh provenance (JSON):" in msh and prov["inputs"][0]["sha256"] in msh
    import h5py

    with h5py.File(out / "smart" / "mesh.h5") as f:
        assert json.loads(f.attrs["provenance"]) == embedded


def test_report_figures_and_tables_match_info(surface_job, capsys):
    from PIL import Image

    d, out = surface_job
    html = (out / "report.html").read_text()
    assert "<script" not in html and 'src="http' not in html  # self-contained
    figs = _figures(html)
    assert len(figs) == 5 == html.count("<img")  # 2 surfaces, angle histogram, tet render, tet histograms
    for png in figs:
        assert png[:8] == b"\x89PNG\r\n\x1a\n"
        im = Image.open(io.BytesIO(png))
        im.verify()
        assert im.format == "PNG" and im.size[0] > 300 and im.size[1] > 200
    for name, path_in, path_out in (("cell", d / "cell.ply", out / "surfaces" / "cell.ply"),
                                    ("er", d / "er.ply", out / "surfaces" / "er.ply")):
        for stage, path in (("input", path_in), ("conditioned", path_out)):
            info = _info_json(path, capsys)
            for key in ("n_vertices", "n_faces"):
                assert int(_cell(html, name, stage, key)) == info[key]
            for key in ("area", "volume", "angle_min_deg"):
                assert float(_cell(html, name, stage, key)) == pytest.approx(info[key], rel=1e-9)
            assert [int(_cell(html, name, stage, k)) for k in ("b0", "b1", "b2")] == info["betti"]
    assert "µm²" in html and "µm³" in html and "every output is in <b>µm</b>" in html
    links = re.findall(r'<a href="([^"]+)">', html)
    assert "dolfinx/mesh.xdmf" in links and "smart/mesh.h5" in links
    assert all((out / q).is_file() for q in links)
    assert 'data-check="tet mesh/regions" data-passed="true"' in html


def test_reproduce_is_byte_identical(surface_job, tmp_path, capsys):
    _d, out = surface_job
    again = tmp_path / "again"
    assert cli(["mesh", "--reproduce", str(out / "provenance.json"), "-o", str(again), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["ok"] and summary["out_dir"] == str(again)
    a, b = _mesh_bytes(out), _mesh_bytes(again)
    assert sorted(a) == sorted(b) and len(a) >= 20
    assert [k for k in a if a[k] != b[k]] == []
    pa, pb = (json.loads((x / "provenance.json").read_text()) for x in (out, again))
    assert pa["parameters"] == pb["parameters"] and pa["inputs"] == pb["inputs"]


def test_reproduce_refuses_a_changed_input(surface_job, tmp_path, capsys):
    d, out = surface_job
    prov = json.loads((out / "provenance.json").read_text())
    moved = tmp_path / "cell.ply"
    moved.write_bytes((d / "cell.ply").read_bytes() + b"\n")
    prov["inputs"][0]["path"] = str(moved)
    (tmp_path / "p.json").write_text(json.dumps(prov))
    assert cli(["mesh", "--reproduce", str(tmp_path / "p.json"), "-o", str(tmp_path / "x")]) == 1
    err = capsys.readouterr().err
    assert "changed" in err and "cell.ply" in err and not (tmp_path / "x").exists()


def test_existing_outdir_needs_overwrite(surface_job, capsys):
    d, out = surface_job
    assert cli(["mesh", str(d / "cell.ply"), "-o", str(out)]) == 1
    assert "--overwrite" in capsys.readouterr().err


def test_units_and_scale(tmp_path, capsys):
    """Pixels of 8 nm (imod2obj style): radius 125 px = 1000 nm = 1 µm."""
    s = datasets.icosphere(125.0, 3)
    cellmesh.write(s, tmp_path / "px.ply")
    out = tmp_path / "out"
    assert cli(["mesh", str(tmp_path / "px.ply"), "--unit", "nm", "--scale", "8", "--output-unit", "um", "-o", str(out),
                "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    expected = cellmesh.info(s).volume * (8e-3) ** 3
    assert summary["unit"] == "um"
    assert summary["tet"]["regions"]["1"]["volume"] == pytest.approx(expected, rel=0.01)
    assert summary["surfaces"][0]["before"]["volume"] == pytest.approx(expected, rel=1e-9)
    r = cellmesh.read(out / "surfaces" / "px.ply")
    assert np.linalg.norm(r.vertices, axis=1).max() == pytest.approx(1.0, rel=0.01)


def test_tiff_label_volume_on_the_command_line(tmp_path, capsys):
    """Two nested balls in a TIFF, 0.5 µm voxels given by --voxel-size: regions hold the voxel volumes."""
    tifffile = pytest.importorskip("tifffile")
    ax = np.arange(36) * 0.5
    x, y, z = np.meshgrid(ax, ax, ax, indexing="ij")
    r = np.sqrt((x - 9) ** 2 + (y - 9) ** 2 + (z - 9) ** 2)
    lab = np.zeros(x.shape, np.uint8)
    lab[r <= 7.5] = 1
    lab[r <= 3.5] = 2
    tifffile.imwrite(tmp_path / "balls.tif", lab)
    out = tmp_path / "out"
    assert cli(["mesh", str(tmp_path / "balls.tif"), "--voxel-size", "0.5", "-o", str(out), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert [x["label"] for x in s["surfaces"]] == [1, 2] and [x["name"] for x in s["surfaces"]] == ["label1", "label2"]
    reg = s["tet"]["regions"]
    assert reg["1"]["volume"] == pytest.approx((lab == 1).sum() * 0.125, rel=0.05)
    assert reg["2"]["volume"] == pytest.approx((lab == 2).sum() * 0.125, rel=0.05)
    assert all(x["after"]["betti"] == [1, 0, 1] for x in s["surfaces"])


# ------------------------------------------------------------------ cellmesh report on any mesh
def test_report_verb_before_after_and_tet_mesh(surface_job, tmp_path, capsys):
    from PIL import Image

    d, out = surface_job
    rep = tmp_path / "r.html"
    assert cli(["report", str(d / "cell.ply"), str(out / "surfaces" / "cell.ply"), "-o", str(rep), "--quiet"]) == 0
    html = rep.read_text()
    assert len(_figures(html)) == 2
    info = _info_json(out / "surfaces" / "cell.ply", capsys)
    assert int(_cell(html, "cell", "after (cell.ply)", "n_faces")) == info["n_faces"]
    assert "hausdorff" in html and "µm" in html  # verify's checks; the unit from provenance.json beside
    rep2 = tmp_path / "t.html"
    assert cli(["report", str(out / "dolfinx" / "mesh.xdmf"), "-o", str(rep2), "--quiet"]) == 0
    html2 = rep2.read_text()
    table = json.loads((out / "dolfinx" / "mesh.markers.json").read_text())
    for k, r in table["regions"].items():
        assert int(re.search(rf'data-stage="region {k}" data-key="n_tets" data-value="(\d+)"', html2).group(1)) == r["n_tets"]
    for png in _figures(html2):
        Image.open(io.BytesIO(png)).verify()


# ------------------------------------------------------------------ the spine: label volume → dolfinx with a PSD tag
@pytest.fixture(scope="module")
def spine_job(tmp_path_factory):
    """``make demo`` (python -m cellmesh.demo) on a smaller spine: 12 nm voxels, 0.8 x the geometry."""
    from cellmesh import demo

    d = tmp_path_factory.mktemp("spine")
    cap = io.StringIO()
    import contextlib

    with contextlib.redirect_stdout(cap):
        assert demo.main(["--out", str(d), "--voxel-size", "12", "--size", "0.8"]) == 0
    printed = cap.getvalue()
    out = d / "spine"
    for p in (out / "dolfinx" / "mesh.xdmf", out / "report.html", out / "provenance.json"):
        assert p.is_file() and str(p) in printed  # the demo prints where the outputs are
    assert np.array_equal(np.load(d / "spine_labels.npy"), datasets.spine(voxel_size=12.0, size=0.8).labels)
    return datasets.spine(voxel_size=12.0, size=0.8), out


def test_spine_tet_mesh_in_dolfinx_has_regions_and_psd(spine_job):
    pytest.importorskip("mpi4py.MPI")
    pytest.importorskip("dolfinx")
    import dolfinx.fem
    import ufl

    from cellmesh.fenicsx import marker_names, read_xdmf

    _vol, out = spine_job
    dmesh, ct, ft, table = read_xdmf(out / "dolfinx" / "mesh.xdmf")
    assert sorted(np.unique(ct.values).tolist()) == [1, 2]
    names = marker_names(table)
    assert names == {"PM": 1, "ER membrane": 2, "PSD": 3}  # boundary_names from the demo's TOML
    assert marker_names(table, "regions") == {"cytosol": 1, "ER": 2}
    n_psd = int((ft.values == 3).sum())
    assert n_psd == table["boundaries"]["3"]["n_faces"] > 20
    one = dolfinx.fem.Constant(dmesh, 1.0)
    ds = ufl.Measure("ds", domain=dmesh, subdomain_data=ft)
    area = float(dolfinx.fem.assemble_scalar(dolfinx.fem.form(one * ds(3))))
    assert area == pytest.approx(table["boundaries"]["3"]["area"], rel=1e-9)
    # the PSD sits on the top of the head: its facets are above every ER facet
    x = dmesh.geometry.x
    f2v = dmesh.topology.connectivity(2, 0)
    z_psd = np.array([x[f2v.links(f), 2].mean() for f in ft.indices[ft.values == 3]])
    z_er = np.array([x[f2v.links(f), 2].mean() for f in ft.indices[ft.values == 2]])
    assert z_psd.min() > z_er.max()
    dx = ufl.Measure("dx", domain=dmesh, subdomain_data=ct)
    for r in (1, 2):
        vol = float(dolfinx.fem.assemble_scalar(dolfinx.fem.form(one * dx(r))))
        assert vol == pytest.approx(table["regions"][str(r)]["volume"], rel=1e-9)


def test_spine_report_and_units(spine_job):
    vol, out = spine_job
    html = (out / "report.html").read_text()
    assert len(_figures(html)) == 5  # cytosol, ER, angle histogram, tet render, tet histograms
    assert "voxels of 12 × 12 × 12 nm" in html and "every output is in <b>µm</b>" in html
    table = json.loads((out / "dolfinx" / "mesh.markers.json").read_text())
    # the cytosol region in µm³ is close to the labelled voxels (8.6e-9 µm³... each 12 nm voxel)
    n_cell = int((vol.labels != 0).sum() - (vol.labels == 2).sum())
    total = table["regions"]["1"]["volume"]
    assert total == pytest.approx(n_cell * 0.012**3, rel=0.1)


def test_spine_reproduce_is_byte_identical(spine_job, tmp_path):
    _vol, out = spine_job
    again = tmp_path / "again"
    assert cli(["mesh", "--reproduce", str(out / "provenance.json"), "-o", str(again), "--quiet"]) == 0
    a, b = _mesh_bytes(out), _mesh_bytes(again)
    assert sorted(a) == sorted(b) and [k for k in a if a[k] != b[k]] == []
