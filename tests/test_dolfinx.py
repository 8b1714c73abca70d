"""Real dolfinx reads cellmesh's exports: tags, volumes and areas match cellmesh's own numbers, and a
backward-Euler diffusion step with a flux through a marked PSD cap conserves mass exactly.

dolfinx comes from the ``dolfinx-solver-real`` wheel (``mpi4py.MPI`` must be imported first).
"""

from __future__ import annotations

import numpy as np
import pytest

MPI = pytest.importorskip("mpi4py.MPI")
dolfinx = pytest.importorskip("dolfinx")
pytest.importorskip("tetgen")

import dolfinx.fem  # noqa: E402
import ufl  # noqa: E402

import cellmesh  # noqa: E402
from cellmesh import SurfaceMesh  # noqa: E402
from cellmesh.datasets import icosphere  # noqa: E402
from cellmesh.export import export, export_surface  # noqa: E402
from cellmesh.fenicsx import read_msh, read_xdmf  # noqa: E402

PSD = 11


def capped_sphere(r=1.0, k=3, z_cap=0.75):
    s = icosphere(r, k)
    cz = s.vertices[s.faces].mean(axis=1)[:, 2]
    return SurfaceMesh(s.vertices, s.faces, np.where(cz > z_cap * r, PSD, 0), {PSD: "PSD"})


def integral(form) -> float:
    return float(dolfinx.fem.assemble_scalar(dolfinx.fem.form(form)))


@pytest.fixture(scope="module")
def nested(tmp_path_factory):
    """A spine (sphere with a PSD cap) holding an organelle: two regions, an interface facet tag."""
    mesh, rep = cellmesh.tetmesh([capped_sphere(), icosphere(0.45, 2)], names=["spine", "sa"])
    out = tmp_path_factory.mktemp("dolfinx")
    return mesh, rep, out


def check_tags(dmesh, ct, ft, mesh, rep):
    one = dolfinx.fem.Constant(dmesh, 1.0)
    dx = ufl.Measure("dx", domain=dmesh, subdomain_data=ct)
    ds = ufl.Measure("ds", domain=dmesh, subdomain_data=ft)
    dS = ufl.Measure("dS", domain=dmesh, subdomain_data=ft)
    assert dmesh.topology.index_map(3).size_local == mesh.n_tets
    for r in np.unique(mesh.regions):
        assert int((ct.values == r).sum()) == int((mesh.regions == r).sum())
        vol = integral(one * dx(int(r)))
        assert vol == pytest.approx(rep.region_volumes[int(r)], rel=1e-9)
        assert vol == pytest.approx(rep.expected_region_volumes[int(r)], rel=1e-9)  # surface kept exactly
    for b in np.unique(mesh.boundary_markers):
        assert int((ft.values == b).sum()) == int((mesh.boundary_markers == b).sum())
        a = integral(one * ds(int(b))) + integral(one("+") * dS(int(b)))  # outer boundary + interfaces
        assert a == pytest.approx(rep.boundary_areas[int(b)], rel=1e-9)
        assert a == pytest.approx(rep.expected_boundary_areas[int(b)], rel=1e-9)


def test_xdmf_tags_volumes_areas(nested):
    mesh, rep, out = nested
    path = export(mesh, out / "spine.xdmf")[0]
    dmesh, ct, ft, table = read_xdmf(path)
    assert table["boundaries"][str(PSD)]["name"] == "PSD"
    check_tags(dmesh, ct, ft, mesh, rep)


def test_msh_tags_volumes_areas(nested):
    pytest.importorskip("gmsh")
    mesh, rep, out = nested
    path = export(mesh, out / "spine.msh")[0]
    dmesh, ct, ft, groups = read_msh(path)
    assert groups["PSD"].tag == PSD
    check_tags(dmesh, ct, ft, mesh, rep)


def test_surface_xdmf_areas(tmp_path):
    s = capped_sphere()
    path = export_surface(s, tmp_path / "s.xdmf")[0]
    dmesh, ct, ft, _ = read_xdmf(path)
    assert dmesh.topology.dim == 2 and ft is None
    dx = ufl.Measure("dx", domain=dmesh, subdomain_data=ct)
    one = dolfinx.fem.Constant(dmesh, 1.0)
    v, f = s.vertices, s.faces.astype(np.int64)
    areas = 0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1)
    assert integral(one * dx(PSD)) == pytest.approx(areas[s.markers == PSD].sum(), rel=1e-12)


def test_psd_flux_mass_balance(tmp_path):
    """One backward-Euler step of u_t = D Δu with D ∇u·n = j on the PSD and no flux elsewhere:
    the mass gained, ∫u¹ - ∫u⁰, must equal dt · j · |PSD| (constants lie in P1, so the discrete
    scheme conserves mass exactly, up to the linear solve)."""
    from dolfinx.fem.petsc import LinearProblem

    mesh, rep = cellmesh.tetmesh(capped_sphere(), names=["spine"])
    dmesh, ct, ft, _ = read_xdmf(export(mesh, tmp_path / "spine.xdmf")[0])
    V = dolfinx.fem.functionspace(dmesh, ("Lagrange", 1))
    u, v = ufl.TrialFunction(V), ufl.TestFunction(V)
    x = ufl.SpatialCoordinate(dmesh)
    u0 = dolfinx.fem.Function(V)
    u0.interpolate(lambda p: 1.0 + 0.5 * p[0] - 0.25 * p[2] ** 2)
    dt, D, j = 0.05, 0.7, 3.0
    ds = ufl.Measure("ds", domain=dmesh, subdomain_data=ft)
    a = u * v / dt * ufl.dx + D * ufl.inner(ufl.grad(u), ufl.grad(v)) * ufl.dx
    L = u0 * v / dt * ufl.dx + j * v * ds(PSD)
    problem = LinearProblem(a, L, petsc_options_prefix="cellmesh_mass_",
                            petsc_options={"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": "mumps"})
    u1 = problem.solve()
    u1 = u1[0] if isinstance(u1, tuple) else u1
    psd_area = integral(dolfinx.fem.Constant(dmesh, 1.0) * ds(PSD))
    assert psd_area == pytest.approx(rep.boundary_areas[PSD], rel=1e-12)
    gained = integral(u1 * ufl.dx) - integral(u0 * ufl.dx)
    assert gained == pytest.approx(dt * j * psd_area, rel=1e-9)
    # and it really diffused: the PSD side gained more than the far side
    assert integral(u1 * ufl.conditional(ufl.gt(x[2], 0.5), 1.0, 0.0) * ufl.dx) > integral(
        u0 * ufl.conditional(ufl.gt(x[2], 0.5), 1.0, 0.0) * ufl.dx)
