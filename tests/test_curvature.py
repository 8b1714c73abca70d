"""cellmesh.curvature / umbilics: the Python API against analytic surfaces, the CLI's VTU and PNG
outputs, the vertex-function exports (DOLFIN XML, SMART HDF5, dolfinx XDMF) and real dolfinx
reading the mean curvature back as a P1 Function; Gauss–Bonnet on conditioned real meshes."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET

import numpy as np
import pytest

import cellmesh
from cellmesh import SurfaceMesh
from cellmesh.cli import main as cli
from cellmesh.curvature import FLAG_BOUNDARY, FLAG_FILLED, FLAG_UNREFERENCED, transfer_vertex_values
from cellmesh.datasets import ellipsoid, icosphere, torus
from cellmesh.exceptions import InvalidArgumentError, InvalidMeshError, UnsupportedFormatError
from cellmesh.export.vertex_function import export_vertex_function

from .conftest import shared_path

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("method", ["mdsb", "jets"])
def test_sphere_fields_types_and_values(method):
    r = 1.7
    s = icosphere(r, 4)
    c = cellmesh.curvature(s, method=method)
    n = s.n_vertices
    for name in ("k1", "k2", "mean", "gaussian", "area"):
        a = getattr(c, name)
        assert a.shape == (n,) and a.dtype == np.float64
    for name in ("dir1", "dir2", "normal"):
        assert getattr(c, name).shape == (n, 3)
    assert c.flags.shape == (n,) and c.flags.dtype == np.uint8
    assert np.all(c.k1 >= c.k2)
    assert np.mean(np.abs(np.abs(c.mean) - 1 / r)) * r < 0.01
    assert np.allclose(np.einsum("ij,ij->i", c.normal, s.vertices) / r, 1, atol=1e-3)  # outward
    assert np.allclose(np.cross(c.normal, c.dir1), c.dir2)
    assert c.report.method == method and c.report.n_filled_vertices == 0
    assert c.area.sum() == pytest.approx(c.report.area)
    assert "1/length" in c.units


def test_sign_convention():
    s = torus(2.0, 0.6, 64, 24)
    p = cellmesh.curvature(s, method="jets")
    q = cellmesh.curvature(s, method="jets", sign="convex-negative")
    assert q.sign == "convex-negative"
    np.testing.assert_array_equal(q.mean, -p.mean)
    np.testing.assert_array_equal(q.k1, -p.k2)
    np.testing.assert_array_equal(q.gaussian, p.gaussian)


def test_gauss_bonnet_mdsb():
    for mesh, chi in ((icosphere(1.0, 3), 2), (torus(2.0, 0.5, 48, 16), 0)):
        c = cellmesh.curvature(mesh)
        assert np.sum(c.gaussian * c.area) == pytest.approx(2 * np.pi * chi, abs=1e-6)
        assert c.report.euler_characteristic == chi


def test_umbilics_of_a_triaxial_ellipsoid():
    a, b, c = 3.0, 2.0, 1.0
    m = ellipsoid(a, b, c, 5)
    h = np.linalg.norm(m.vertices[m.faces[:, 0]] - m.vertices[m.faces[:, 1]], axis=1).mean()
    x = a * np.sqrt((a * a - b * b) / (a * a - c * c))
    z = c * np.sqrt((b * b - c * c) / (a * a - c * c))
    exact = np.array([[sx * x, 0, sz * z] for sx in (1, -1) for sz in (1, -1)])
    found = cellmesh.umbilics(m)
    assert len(found) == 4
    pos = np.array([u.position for u in found])
    d = np.linalg.norm(exact[:, None] - pos[None], axis=2)
    assert d.min(axis=1).max() < 2 * h
    assert all(abs(u.index - 0.5) < 0.1 for u in found)
    assert cellmesh.umbilics(icosphere(1.0, 4)) == []  # umbilic everywhere: nothing isolated


def test_boundary_flags_and_finite_on_open_mesh():
    s = icosphere(1.0, 3)
    keep = s.faces[(s.vertices[s.faces][:, :, 2] > -1e-9).all(axis=1)]
    m = SurfaceMesh(s.vertices, keep)
    for method in ("mdsb", "jets"):
        c = cellmesh.curvature(m, method=method)
        assert np.isfinite(c.mean).all() and np.isfinite(c.dir1).all()
        used = np.zeros(m.n_vertices, bool)
        used[m.faces.ravel()] = True
        assert np.all(((c.flags & FLAG_UNREFERENCED) != 0) == ~used)
        assert c.is_boundary.sum() == c.report.n_boundary_vertices > 0
        assert np.all(np.abs(c.mean[used] - 1) < 0.15)
        assert np.all(c.mean[~used] == 0) and np.all((c.flags[~used] & FLAG_FILLED) != 0)


def test_bad_arguments_raise_cellmesh_errors():
    s = icosphere(1.0, 1)
    with pytest.raises(InvalidArgumentError):
        cellmesh.curvature(s, method="quadric")
    with pytest.raises(InvalidArgumentError):
        cellmesh.curvature(s, method="jets", degree=5)
    with pytest.raises(InvalidArgumentError):
        cellmesh.curvature(s, rings=0)
    with pytest.raises(InvalidArgumentError):
        cellmesh.curvature(s, radius=-1.0)
    with pytest.raises(InvalidArgumentError):
        cellmesh.curvature(s, sign="up")
    v = s.vertices.copy()
    v[3, 0] = np.nan
    with pytest.raises(InvalidMeshError, match="vertex 3"):
        cellmesh.curvature(SurfaceMesh(v, s.faces))


def test_smoothing_and_radius_options():
    s = icosphere(1.0, 4)
    h = np.linalg.norm(s.vertices[s.faces[:, 0]] - s.vertices[s.faces[:, 1]], axis=1).mean()
    c = cellmesh.curvature(s, method="jets", radius=2.5 * h, degree=3, smoothing=2)
    assert c.report.smoothing_iterations == 2 and c.report.degree == 3
    assert np.abs(c.mean - 1).max() < 0.02


def test_transfer_vertex_values():
    src = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    tgt = np.array([[1.0, 0, 0], [0.5, 0.5, 0], [0, 0, 0]])
    out = transfer_vertex_values(src, np.array([10.0, 11.0, 12.0]), tgt, fill=-1.0)
    np.testing.assert_array_equal(out, [11.0, -1.0, 10.0])
    with pytest.raises(InvalidArgumentError):
        transfer_vertex_values(src, np.zeros(2), tgt)


def test_cli_writes_vtu_png_compare_and_report(tmp_path):
    import meshio

    r = 1.5
    src = tmp_path / "sphere.ply"
    cellmesh.write(icosphere(r, 3), src)
    out, png, cmp_png, rep = (tmp_path / n for n in ("c.vtu", "c.png", "cmp.png", "rep.json"))
    fn = tmp_path / "c_mean.xml"
    assert cli(["curvature", str(src), str(out), "--method", "jets", "--png", str(png), "--clip", "2,98",
                "--compare-png", str(cmp_png), "--report", str(rep), "--function", str(fn),
                "--length-unit", "um", "--quiet"]) == 0
    m = meshio.read(out)
    assert len(m.points) == 642
    for name in ("mean", "gaussian", "k1", "k2", "dir1", "dir2", "normal", "flags", "area"):
        assert name in m.point_data
    assert np.abs(m.point_data["mean"] - 1 / r).max() < 0.05
    for p in (png, cmp_png):
        data = p.read_bytes()
        assert data[:8] == PNG_SIGNATURE and len(data) > 10_000
    from PIL import Image

    assert Image.open(png).size == (900, 700)
    values = [float(e.get("value")) for e in ET.parse(fn).getroot().iter("entity")]
    np.testing.assert_array_equal(values, m.point_data["mean"])
    d = json.loads(rep.read_text())
    assert d["method"] == "jets" and abs(d["mdsb_minus_jets"]["median"]) < 0.05


def test_cli_errors_are_one_line(tmp_path, capsys):
    src = tmp_path / "s.ply"
    cellmesh.write(icosphere(1.0, 1), src)
    assert cli(["curvature", str(src), str(tmp_path / "o.vtu"), "--degree", "7"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "degree" in err[0]


def test_png_renders_the_field(tmp_path):
    """Colouring by height: the upper half is green-yellow, the lower purple."""
    from PIL import Image

    from cellmesh.figures import render_field

    s = icosphere(1.0, 3)
    path = render_field(s, s.vertices[:, 2], tmp_path / "z.png", view=(1, 0, 0), label="z", units="length")
    img = np.asarray(Image.open(path).convert("RGB")).astype(float)
    h, w, _ = img.shape
    top, bottom = img[int(h * 0.25), int(w * 0.39)], img[int(h * 0.75), int(w * 0.39)]
    # viridis: high values are green-yellow, low values purple (blue above green)
    assert top[1] > bottom[1] + 60 and bottom[2] > bottom[1] and top[1] > top[2]


def test_vertex_function_xml_and_smart_h5(tmp_path):
    import h5py

    s = icosphere(1.0, 2)
    c = cellmesh.curvature(s)
    (xml_path,) = export_vertex_function(s, c.mean, tmp_path / "h.xml")
    root = ET.parse(xml_path).getroot()
    mf = root.find("mesh_function")
    assert mf.get("dim") == "0" and mf.get("type") == "double" and int(mf.get("size")) == s.n_vertices
    vals = np.array([float(e.get("value")) for e in mf.findall("entity")])
    np.testing.assert_array_equal(vals, c.mean)

    # added to an existing SMART export of the tet mesh, next to /mf3 and /mf2
    tet, _ = cellmesh.tetmesh([s])
    smart = cellmesh.export_tetmesh(tet, tmp_path / "cell.h5")[0]
    on_tet = transfer_vertex_values(s.vertices, c.mean, tet.vertices, fill=0.0)
    export_vertex_function(tet, on_tet, smart)
    with h5py.File(smart) as f:
        assert {"mesh", "mf3", "mf2", "mean_curvature"} <= set(f)
        np.testing.assert_array_equal(f["mean_curvature/values"][...], on_tet)
        np.testing.assert_array_equal(f["mean_curvature/topology"][...].ravel(), np.arange(tet.n_vertices))
    surface_ids = np.isin(np.arange(tet.n_vertices), np.unique(tet.boundary_faces))
    assert np.all(np.abs(on_tet[surface_ids] - 1) < 0.05) and np.all(on_tet[~surface_ids] == 0)
    with pytest.raises(InvalidArgumentError, match="other vertices"):
        export_vertex_function(s, c.mean, smart)  # the file's /mesh is the tet mesh
    with pytest.raises(UnsupportedFormatError):
        export_vertex_function(s, c.mean, tmp_path / "h.csv")
    with pytest.raises(InvalidArgumentError):
        export_vertex_function(s, c.mean[:-1], tmp_path / "h.xml")


@pytest.fixture(scope="module")
def dolfinx_modules():
    pytest.importorskip("mpi4py.MPI")
    dolfinx = pytest.importorskip("dolfinx")
    import dolfinx.fem
    import ufl

    return dolfinx, ufl


def test_dolfinx_surface_vertex_function(tmp_path, dolfinx_modules):
    dolfinx, ufl = dolfinx_modules
    from scipy.spatial import cKDTree

    from cellmesh.fenicsx import load_vertex_function, read_xdmf

    s = torus(2.0, 0.6, 64, 24)
    c = cellmesh.curvature(s)
    values = c.mean + 1e-3 * np.arange(s.n_vertices)  # distinct per vertex: a wrong mapping shows
    path = export_vertex_function(s, values, tmp_path / "torus.xdmf")[0]
    dmesh, _, _, _ = read_xdmf(path)
    u = load_vertex_function(dmesh, path)
    assert u.name == "mean_curvature"
    X = u.function_space.tabulate_dof_coordinates()
    dist, idx = cKDTree(s.vertices).query(X)
    assert dist.max() < 1e-12
    np.testing.assert_array_equal(u.x.array, values[idx])
    # the P1 integral of H over the torus: ∫ H dA = 2π² R (analytic: H = (R + 2r cos v) / (2r (R + r cos v)))
    u_mean = load_vertex_function(dmesh, path, "mean_curvature")
    u_mean.x.array[:] = c.mean[idx]
    integral = dolfinx.fem.assemble_scalar(dolfinx.fem.form(u_mean * ufl.dx(domain=dmesh)))
    assert integral == pytest.approx(2 * np.pi**2 * 2.0, rel=0.01)


def test_dolfinx_tet_vertex_function(tmp_path, dolfinx_modules):
    dolfinx, ufl = dolfinx_modules
    pytest.importorskip("tetgen")
    from cellmesh.fenicsx import load_vertex_function, read_xdmf

    s = icosphere(1.0, 3)
    c = cellmesh.curvature(s)
    tet, _ = cellmesh.tetmesh([s])
    on_tet = transfer_vertex_values(s.vertices, c.mean, tet.vertices)
    path = export_vertex_function(tet, on_tet, tmp_path / "ball.xdmf")[0]
    dmesh, ct, ft, _ = read_xdmf(path)
    assert ft is not None
    u = load_vertex_function(dmesh, path)
    # ∫_∂Ω H ds ≈ 4π r² · 1/r = 4π (P1 trace of the transferred curvature)
    ds = ufl.Measure("ds", domain=dmesh)
    integral = dolfinx.fem.assemble_scalar(dolfinx.fem.form(u * ds))
    assert integral == pytest.approx(4 * np.pi, rel=0.02)
    with pytest.raises(InvalidArgumentError, match="no vertex values"):
        load_vertex_function(dmesh, path, "gaussian")


# A small representative subset of the real meshes (the whole sweep is bench/bench_curvature.py).
REAL = [
    "rangamani_StochasticSpineSimulations/mushroom_PM_idealized.stl",
    "libigl-tutorial-data/3holes.off",
    "libigl-tutorial-data/fertility.off",
]


@pytest.mark.parametrize("rel", REAL)
def test_conditioned_real_meshes_gauss_bonnet_and_finite(rel):
    mesh = cellmesh.read(shared_path(rel))
    surface, _ = cellmesh.condition(mesh)
    info = cellmesh.info(surface, self_intersections=False)
    assert info.is_closed_oriented_manifold
    for method in ("mdsb", "jets"):
        c = cellmesh.curvature(surface, method=method)
        for a in (c.k1, c.k2, c.mean, c.gaussian, c.dir1, c.dir2, c.normal):
            assert np.isfinite(a).all()
        assert c.report.n_filled_vertices == 0 and not (c.flags & FLAG_BOUNDARY).any()
        if method == "mdsb":
            assert np.sum(c.gaussian * c.area) == pytest.approx(2 * np.pi * info.euler_characteristic, abs=1e-6)
