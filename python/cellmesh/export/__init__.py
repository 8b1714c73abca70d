"""Exports of tet meshes (and marked surface meshes) for simulation codes.

One table, :data:`FORMATS`, maps a format name and extension to a writer:

==============  ===============  ===============================================================
name            extension        what
==============  ===============  ===============================================================
``xdmf``        ``.xdmf``        dolfinx: XDMF + uncompressed HDF5 beside it, grids ``mesh``,
                                 ``cell_tags`` (regions) and ``facet_tags`` (boundary markers)
``msh``         ``.msh``         Gmsh MSH 4.1 (ASCII), one named physical group per region and
                                 per boundary marker
``vtu``         ``.vtu``         VTK unstructured grid: tets with ``region``, triangles with
                                 ``boundary`` cell arrays (ParaView)
``dolfin-xml``  ``.xml``         legacy DOLFIN XML mesh + ``*_cell_markers.xml`` (mesh_function)
                                 + ``*_facet_markers.xml`` (mesh_value_collection)
``smart-h5``    ``.h5``          legacy DOLFIN HDF5 as SMART reads it: ``/mesh``, ``/mf3`` (cell
                                 markers) and ``/mf2`` (facet markers, every facet, 0 inside)
==============  ===============  ===============================================================

Every export also writes a JSON marker table beside the output (``OUT.markers.json``: region and
boundary names ↔ ids, tet and triangle counts, volumes, areas, boundary lengths and colours). All files are written
atomically. Surface meshes go through :func:`export_surface` (any surface format of
:func:`cellmesh.write`, plus ``.xdmf``) with their face markers.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from ..exceptions import InvalidArgumentError, UnsupportedFormatError
from ..io.atomic import atomic_path
from ..marking import region_stats
from ..mesh import SurfaceMesh, TetMesh

__all__ = ["export", "export_surface", "marker_table_path", "marker_table", "FORMATS", "ExportFormat"]


@dataclass(frozen=True)
class ExportFormat:
    name: str
    extensions: tuple[str, ...]
    writer: Callable[..., list[Path]]  #: ``writer(mesh, path, provenance=None) -> files``
    description: str


def _writers():
    from . import dolfin_legacy, gmsh, vtu, xdmf

    return (
        ExportFormat("xdmf", (".xdmf",), xdmf.write_tet, "dolfinx XDMF + HDF5 (cell_tags, facet_tags)"),
        ExportFormat("msh", (".msh",), gmsh.write_tet, "Gmsh MSH 4.1 with named physical groups"),
        ExportFormat("vtu", (".vtu",), vtu.write_tet, "VTK unstructured grid with region/boundary arrays"),
        ExportFormat("dolfin-xml", (".xml",), dolfin_legacy.write_xml, "legacy DOLFIN XML + marker files"),
        ExportFormat("smart-h5", (".h5",), dolfin_legacy.write_h5, "legacy DOLFIN HDF5 for SMART (/mesh, /mf3, /mf2)"),
    )


FORMATS: tuple[ExportFormat, ...] = _writers()


def format_of(path: str | os.PathLike, format: str | None = None) -> ExportFormat:
    p = Path(path)
    if format is not None:
        for f in FORMATS:
            if f.name == format or "." + format.lstrip(".") in f.extensions:
                return f
        raise UnsupportedFormatError(f"unknown export format {format!r}; known: {', '.join(f.name for f in FORMATS)}")
    for f in FORMATS:
        if p.suffix.lower() in f.extensions:
            return f
    known = ", ".join(f"{e} ({f.name})" for f in FORMATS for e in f.extensions)
    raise UnsupportedFormatError(f"{p}: no tet-mesh export for {p.suffix or '(no extension)'!r}; known: {known}")


def marker_table_path(path: str | os.PathLike) -> Path:
    """Where the JSON marker table of an export at ``path`` goes: ``OUT.markers.json``."""
    p = Path(path)
    return p.with_name(p.stem + ".markers.json")


def _tet_volumes(mesh: TetMesh) -> np.ndarray:
    v = mesh.vertices
    t = mesh.tets.astype(np.int64)
    a = v[t[:, 0]]
    return np.einsum("ij,ij->i", v[t[:, 1]] - a, np.cross(v[t[:, 2]] - a, v[t[:, 3]] - a)) / 6.0


def _tri_areas(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    f = f.astype(np.int64)
    return 0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1)


def _extra(stats: dict, table, b: int) -> dict:
    """Boundary length (of marked regions) and colour (when set) of marker ``b``."""
    out = {}
    if b in stats:
        out["boundary_length"] = stats[b].boundary_length
    if b in table and table[b].color is not None:
        out["color"] = list(table[b].color)
    return out


def marker_table(mesh: TetMesh | SurfaceMesh) -> dict:
    """The JSON-ready marker table of a mesh: names, counts, volumes and areas per id."""
    if isinstance(mesh, TetMesh):
        vol = _tet_volumes(mesh)
        area = _tri_areas(mesh.vertices, mesh.boundary_faces)
        regions = {}
        for r in sorted(set(np.unique(mesh.regions).tolist()) | {m.id for m in mesh.region_table}):
            sel = mesh.regions == r
            regions[str(r)] = {"name": mesh.region_table.name_of(r), "n_tets": int(sel.sum()),
                               "volume": float(vol[sel].sum())}
        bnds = {}
        stats = region_stats(mesh.vertices, mesh.boundary_faces, mesh.boundary_markers, mesh.boundary_table)
        for b in sorted(set(np.unique(mesh.boundary_markers).tolist()) | {m.id for m in mesh.boundary_table}):
            sel = mesh.boundary_markers == b
            bnds[str(b)] = {"name": mesh.boundary_table.name_of(b), "n_faces": int(sel.sum()),
                            "area": float(area[sel].sum()), **_extra(stats, mesh.boundary_table, b)}
        return {"kind": "tet", "n_vertices": mesh.n_vertices, "n_tets": mesh.n_tets,
                "regions": regions, "boundaries": bnds}
    area = _tri_areas(mesh.vertices, mesh.faces)
    bnds = {}
    stats = region_stats(mesh.vertices, mesh.faces, mesh.markers, mesh.marker_table)
    for b in sorted(set(np.unique(mesh.markers).tolist()) | {m.id for m in mesh.marker_table}):
        sel = mesh.markers == b
        bnds[str(b)] = {"name": mesh.marker_table.name_of(b), "n_faces": int(sel.sum()), "area": float(area[sel].sum()),
                        **_extra(stats, mesh.marker_table, b)}
    return {"kind": "surface", "n_vertices": mesh.n_vertices, "n_faces": mesh.n_faces, "boundaries": bnds}


def _write_marker_table(mesh, path: Path, files: list[Path]) -> Path:
    table = marker_table(mesh)
    table["files"] = [p.name for p in files]
    out = marker_table_path(path)
    with atomic_path(out) as tmp:
        tmp.write_text(json.dumps(table, indent=1))
    return out


def export(mesh: TetMesh, path: str | os.PathLike, *, format: str | None = None,
           provenance: str | None = None) -> list[Path]:
    """Write ``mesh`` in the format of ``path``'s extension (or ``format``) plus its marker table.

    Returns every file written (the main file first, the JSON marker table last). Markers must be
    non-negative (legacy DOLFIN stores them unsigned). ``provenance`` (a JSON string) is embedded
    where the format has room for it: an ``Information`` element named ``provenance`` in XDMF, a
    ``$Comments`` section in MSH (Gmsh ignores unknown sections), an XML comment in DOLFIN XML, a
    root attribute ``provenance`` in SMART HDF5; VTU carries none.
    """
    if not isinstance(mesh, TetMesh):
        raise InvalidArgumentError(f"export writes a TetMesh; use export_surface for a {type(mesh).__name__}")
    p = Path(path)
    fmt = format_of(p, format)
    files = fmt.writer(mesh, p, provenance=provenance)
    files.append(_write_marker_table(mesh, p, files))
    return files


def export_surface(mesh: SurfaceMesh, path: str | os.PathLike, *, format: str | None = None,
                   provenance: str | None = None) -> list[Path]:
    """Write a surface mesh with its face markers (and marker names) plus its JSON marker table.

    ``.xdmf`` gives an XDMF + HDF5 triangle mesh with ``cell_tags`` = face markers (dolfinx reads
    it as a 2D manifold in 3D), with ``provenance`` embedded as in :func:`export`; every other
    extension goes to :func:`cellmesh.write` (no provenance embedded).
    """
    p = Path(path)
    if (format or p.suffix.lstrip(".")).lower() == "xdmf":
        from . import xdmf

        files = xdmf.write_surface(mesh, p, provenance=provenance)
    else:
        from ..io import write

        write(mesh, p, format=format)
        files = [p]
    files.append(_write_marker_table(mesh, p, files))
    return files
