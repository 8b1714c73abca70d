"""Per-vertex values (e.g. mean curvature) exported for simulation codes, aligned with cellmesh's
mesh exports: value ``i`` belongs to vertex ``i`` of the mesh, which is vertex ``i`` of every file
:func:`cellmesh.export_tetmesh` / :func:`cellmesh.export_surface` write.

==============  ==========  ===================================================================
format          extension   what
==============  ==========  ===================================================================
``xdmf``        ``.xdmf``   dolfinx: the mesh (XDMF + HDF5, as :func:`export_surface` /
                            :func:`export_tetmesh` write it) with the values as a node attribute
                            (``/VertexValues/<name>`` in the HDF5, shown by ParaView);
                            :func:`cellmesh.fenicsx.load_vertex_function` gives a P1 Function
``dolfin-xml``  ``.xml``    legacy DOLFIN ``<mesh_function type="double" dim="0">`` (one entry
                            per vertex) for the mesh written by ``export(mesh, "X.xml")``
``smart-h5``    ``.h5``     legacy DOLFIN HDF5 MeshFunction group ``/<name>`` (``coordinates``,
                            ``topology`` = vertex ids (n, 1), ``values`` float64), added to an
                            existing export (e.g. SMART's ``/mesh``, ``/mf3``, ``/mf2`` file) or
                            written with its ``/mesh``; read in DOLFIN with
                            ``HDF5File(comm, path, "r").read(MeshFunction("double", mesh, 0), "/<name>")``
==============  ==========  ===================================================================

Curvature lives on surface vertices; for a tet mesh built from the surface, move it onto the tet
mesh's vertices first with :func:`cellmesh.curvature.transfer_vertex_values` (TetGen keeps the
surface vertices; interior vertices get ``fill``).
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np

from ..exceptions import InvalidArgumentError, UnsupportedFormatError
from ..io.atomic import atomic_path
from ..mesh import SurfaceMesh, TetMesh

__all__ = ["export_vertex_function", "VERTEX_FUNCTION_FORMATS"]

#: format name → extension
VERTEX_FUNCTION_FORMATS: dict[str, str] = {"xdmf": ".xdmf", "dolfin-xml": ".xml", "smart-h5": ".h5"}


def _format(path: Path, format: str | None) -> str:
    if format is not None:
        if format not in VERTEX_FUNCTION_FORMATS:
            raise UnsupportedFormatError(f"unknown vertex-function format {format!r}; known: "
                                         f"{', '.join(VERTEX_FUNCTION_FORMATS)}")
        return format
    for name, ext in VERTEX_FUNCTION_FORMATS.items():
        if path.suffix.lower() == ext:
            return name
    known = ", ".join(f"{e} ({n})" for n, e in VERTEX_FUNCTION_FORMATS.items())
    raise UnsupportedFormatError(f"{path}: no vertex-function export for {path.suffix or '(no extension)'!r}; known: {known}")


def _check_name(name: str) -> str:
    if not name or not all(c.isalnum() or c in "_-" for c in name):
        raise InvalidArgumentError(f"function name must be letters, digits, '_' or '-', got {name!r}")
    return name


def export_vertex_function(
    mesh: SurfaceMesh | TetMesh,
    values,
    path: str | os.PathLike,
    *,
    name: str = "mean_curvature",
    format: str | None = None,
) -> list[Path]:
    """Write one value per vertex of ``mesh`` in the format of ``path``'s extension (or
    ``format``: ``"xdmf"``, ``"dolfin-xml"``, ``"smart-h5"``). Returns the files written.

    ``values`` has shape (n_vertices,) and must be finite.
    """
    if not isinstance(mesh, (SurfaceMesh, TetMesh)):
        raise InvalidArgumentError(f"export_vertex_function needs a SurfaceMesh or TetMesh, got {type(mesh).__name__}")
    v = np.asarray(values, dtype=np.float64)
    if v.shape != (mesh.n_vertices,):
        raise InvalidArgumentError(f"values must have shape ({mesh.n_vertices},) (one per vertex), got {v.shape}")
    if not np.isfinite(v).all():
        raise InvalidArgumentError(f"values are not finite at vertex {int(np.flatnonzero(~np.isfinite(v))[0])}")
    name = _check_name(name)
    p = Path(path)
    fmt = _format(p, format)
    if fmt == "xdmf":
        from . import _write_marker_table, xdmf

        if isinstance(mesh, TetMesh):
            tags = {"cell_tags": (mesh.tets, mesh.regions), "facet_tags": (mesh.boundary_faces, mesh.boundary_markers)}
            files = xdmf._write(p, mesh.vertices, mesh.tets, tags, node_values={name: v})
        else:
            files = xdmf._write(p, mesh.vertices, mesh.faces, {"cell_tags": (mesh.faces, mesh.markers)},
                                node_values={name: v})
        files.append(_write_marker_table(mesh, p, files))
        return files
    if fmt == "dolfin-xml":
        out = ['<?xml version="1.0" encoding="UTF-8"?>\n', '<dolfin xmlns:dolfin="http://fenicsproject.org">\n',
               f'  <mesh_function type="double" dim="0" size="{len(v)}">\n']
        out += [f'    <entity index="{i}" value="{x!r}" />\n' for i, x in enumerate(v.tolist())]
        out += ["  </mesh_function>\n", "</dolfin>\n"]
        with atomic_path(p) as tmp:
            tmp.write_text("".join(out))
        return [p]
    return [_write_h5(mesh, v, p, name)]


def _write_h5(mesh, v: np.ndarray, path: Path, name: str) -> Path:
    import h5py

    with atomic_path(path) as tmp:
        if path.exists():
            shutil.copyfile(path, tmp)
            mode = "a"
        else:
            mode = "w"
        with h5py.File(tmp, mode) as f:
            if "mesh" in f:
                coords = f["/mesh/coordinates"][...]
                if coords.shape != mesh.vertices.shape or not np.allclose(coords, mesh.vertices, rtol=0, atol=1e-12 * max(1.0, float(np.abs(coords).max(initial=0)))):
                    raise InvalidArgumentError(f"{path}: its /mesh has other vertices than the mesh given; "
                                               "export the values with the mesh that file was written from")
            else:
                f.create_dataset("/mesh/coordinates", data=mesh.vertices.astype(np.float64))
                cells, celltype = (mesh.tets, "tetrahedron") if isinstance(mesh, TetMesh) else (mesh.faces, "triangle")
                top = f.create_dataset("/mesh/topology", data=np.sort(cells.astype(np.uint64), axis=1))
                top.attrs["celltype"] = np.bytes_(celltype)
                top.attrs["partition"] = np.array([0], np.uint64)
                f.create_dataset("/mesh/cell_indices", data=np.arange(len(cells), dtype=np.uint64))
            if name in f:
                del f[name]
            f.create_dataset(f"/{name}/coordinates", data=mesh.vertices.astype(np.float64))
            tp = f.create_dataset(f"/{name}/topology", data=np.arange(mesh.n_vertices, dtype=np.uint64).reshape(-1, 1))
            tp.attrs["celltype"] = np.bytes_("vertex")
            tp.attrs["partition"] = np.array([0], np.uint64)
            f.create_dataset(f"/{name}/values", data=v)
    return path
