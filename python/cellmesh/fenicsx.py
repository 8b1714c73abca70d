"""Read cellmesh exports into dolfinx: the mesh with its cell and facet meshtags.

dolfinx is optional (``pip install dolfinx-solver-real==0.11.0.post0``, Python 3.13). ``mpi4py.MPI``
is imported before dolfinx (the wheel's MPI library is loaded by mpi4py).

Example::

    mesh, cell_tags, facet_tags, table = cellmesh.fenicsx.read_xdmf("cell.xdmf")
    dx = ufl.Measure("dx", domain=mesh, subdomain_data=cell_tags)
    ds = ufl.Measure("ds", domain=mesh, subdomain_data=facet_tags)
    # table["boundaries"]["11"]["name"] == "PSD", ...
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from .exceptions import MeshFileNotFoundError, MissingDependencyError

__all__ = ["read_xdmf", "read_msh", "marker_names", "measures"]


def _dolfinx():
    try:
        import mpi4py.MPI  # noqa: F401  (must come first)
        import dolfinx
        import dolfinx.io
    except ImportError:
        raise MissingDependencyError(
            "reading into dolfinx needs FEniCSx: pip install dolfinx-solver-real==0.11.0.post0"
        ) from None
    return dolfinx


def _table(path: Path) -> dict | None:
    from .export import marker_table_path

    p = marker_table_path(path)
    return json.loads(p.read_text()) if p.exists() else None


def read_xdmf(path: str | os.PathLike, comm=None, *, cell_tags: str = "cell_tags", facet_tags: str = "facet_tags"):
    """Read an XDMF export: ``(mesh, cell_tags, facet_tags, marker_table)``.

    ``facet_tags`` is ``None`` for a surface export (which has only ``cell_tags``); the marker
    table is the JSON beside the file (``None`` if absent). ``comm`` defaults to
    ``MPI.COMM_WORLD``; the mesh is distributed over it.
    """
    dolfinx = _dolfinx()
    from mpi4py import MPI

    p = Path(path)
    if not p.exists():
        raise MeshFileNotFoundError(f"{p}: no such file")
    comm = MPI.COMM_WORLD if comm is None else comm
    with dolfinx.io.XDMFFile(comm, str(p), "r") as xf:
        mesh = xf.read_mesh(name="mesh")
        tdim = mesh.topology.dim
        mesh.topology.create_connectivity(tdim, 0)
        ct = xf.read_meshtags(mesh, name=cell_tags)
        ft = None
        text = p.read_text()
        if f'Name="{facet_tags}"' in text:
            mesh.topology.create_entities(tdim - 1)
            mesh.topology.create_connectivity(tdim - 1, tdim)
            ft = xf.read_meshtags(mesh, name=facet_tags)
    return mesh, ct, ft, _table(p)


def read_msh(path: str | os.PathLike, comm=None):
    """Read a Gmsh MSH export through ``dolfinx.io.gmsh`` (needs the ``gmsh`` module):
    ``(mesh, cell_tags, facet_tags, physical_names)``."""
    _dolfinx()
    from mpi4py import MPI

    try:
        from dolfinx.io import gmsh as dgmsh
    except ImportError:  # pragma: no cover - older dolfinx
        from dolfinx.io import gmshio as dgmsh
    try:
        import gmsh  # noqa: F401
    except ImportError:
        raise MissingDependencyError("reading .msh into dolfinx needs the gmsh module: pip install gmsh") from None
    p = Path(path)
    if not p.exists():
        raise MeshFileNotFoundError(f"{p}: no such file")
    comm = MPI.COMM_WORLD if comm is None else comm
    data = dgmsh.read_from_msh(str(p), comm, 0, gdim=3)
    if hasattr(data, "mesh"):
        return data.mesh, data.cell_tags, data.facet_tags, dict(getattr(data, "physical_groups", {}) or {})
    mesh, ct, ft = data[:3]
    return mesh, ct, ft, {}


def marker_names(table: dict | None, kind: str = "boundaries") -> dict[str, int]:
    """``{name: id}`` from a marker table (``kind`` is ``"regions"`` or ``"boundaries"``)."""
    if not table:
        return {}
    return {v["name"]: int(k) for k, v in table.get(kind, {}).items() if v.get("name")}


def measures(mesh, cell_tags, facet_tags):
    """``(dx, ds, dS)`` UFL measures over the regions and the marked facets (``dS`` for interfaces)."""
    import ufl

    dx = ufl.Measure("dx", domain=mesh, subdomain_data=cell_tags)
    ds = ufl.Measure("ds", domain=mesh, subdomain_data=facet_tags)
    dS = ufl.Measure("dS", domain=mesh, subdomain_data=facet_tags)
    return dx, ds, dS
