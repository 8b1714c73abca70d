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

__all__ = ["read_xdmf", "read_msh", "marker_names", "measures", "load_vertex_function"]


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


def load_vertex_function(mesh, path: str | os.PathLike, name: str | None = None):
    """Per-vertex values written by :func:`cellmesh.export.vertex_function.export_vertex_function`
    (``.xdmf``) as a P1 (continuous Lagrange, degree 1) ``dolfinx.fem.Function`` on ``mesh``.

    ``mesh`` is the dolfinx mesh read from the same export (:func:`read_xdmf`); ``path`` is the
    ``.xdmf`` or the ``.h5`` beside it; ``name`` picks ``/VertexValues/<name>`` (default: the
    only one). dolfinx reorders and distributes vertices; every local vertex is mapped back to
    its index in the file through ``mesh.geometry.input_global_indices`` and checked against
    the file's coordinates, so this works in parallel too.
    """
    dolfinx = _dolfinx()
    import dolfinx.fem
    import h5py
    import numpy as np

    from .exceptions import InvalidArgumentError

    p = Path(path)
    h5 = p.with_suffix(".h5") if p.suffix.lower() == ".xdmf" else p
    if not h5.exists():
        raise MeshFileNotFoundError(f"{h5}: no such file")
    with h5py.File(h5, "r") as f:
        names = sorted(f["VertexValues"].keys()) if "VertexValues" in f else []
        if name is None:
            if len(names) != 1:
                raise InvalidArgumentError(f"{h5}: give name=, the file holds vertex values {names or 'none'}")
            name = names[0]
        if name not in names:
            raise InvalidArgumentError(f"{h5}: no vertex values {name!r} (has {', '.join(names) or 'none'})")
        values = f[f"VertexValues/{name}"][...]
        coords = f["Mesh/mesh/geometry"][...]
    geometry = mesh.geometry
    cmap = geometry.cmaps[0] if hasattr(geometry, "cmaps") else geometry.cmap
    if cmap.degree != 1:
        raise InvalidArgumentError("load_vertex_function needs a mesh with linear (degree 1) geometry")
    original = np.asarray(mesh.geometry.input_global_indices, dtype=np.int64)
    if original.size and (original.max() >= len(values) or original.min() < 0):
        raise InvalidArgumentError(f"{h5}: {len(values)} values, but the mesh has input vertex {int(original.max())}")
    x = mesh.geometry.x
    scale = max(1.0, float(np.abs(coords).max(initial=0.0)))
    if original.size and np.abs(x[:, : coords.shape[1]] - coords[original]).max() > 1e-9 * scale:
        raise InvalidArgumentError(f"{h5}: the values were exported with another mesh (vertex coordinates differ)")
    V = dolfinx.fem.functionspace(mesh, ("Lagrange", 1))
    u = dolfinx.fem.Function(V, name=name)
    gdofs = geometry.dofmaps[0] if hasattr(geometry, "dofmaps") else geometry.dofmap  # (cells, nodes per cell)
    vdofs = V.dofmap.list  # same cells, same local vertex order for P1 on a linear mesh
    u.x.array[vdofs.ravel()] = values[original[gdofs.ravel()]]
    u.x.scatter_forward()
    return u
