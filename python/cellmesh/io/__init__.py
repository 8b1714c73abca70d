"""Reading and writing surface meshes.

One table (:data:`FORMATS`) maps file extensions to a reader and a writer. OFF, OBJ, PLY and STL
are read and written by the Rust core (fast, with errors that name the line or byte); every other
format goes through meshio (:mod:`cellmesh.io.meshio_bridge`). All writes are atomic: data go to a
temporary file beside the target, which is renamed over it only once complete.

Markers travel with the faces in every format that can hold them: OBJ groups (``o``/``g``/
``usemtl``), the PLY face property ``marker``, the OFF colour index, STL solid names, and
meshio's cell data (``marker``, ``gmsh:physical``, ``medit:ref``, ``cell_tags``).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from ..exceptions import UnsupportedFormatError
from ..mesh import MarkerTable, SurfaceMesh
from . import meshio_bridge, native

__all__ = ["read", "write", "FORMATS", "Format", "format_of"]


@dataclass(frozen=True)
class Format:
    """A file format: its name, extensions, and the functions that read and write it."""

    name: str
    extensions: tuple[str, ...]
    reader: Callable[[Path], SurfaceMesh]
    writer: Callable[..., None]
    native: bool


FORMATS: tuple[Format, ...] = (
    Format("off", (".off",), native.read, native.write, True),
    Format("obj", (".obj",), native.read, native.write, True),
    Format("ply", (".ply",), native.read, native.write, True),
    Format("stl", (".stl",), native.read, native.write, True),
    Format("vtk", (".vtk",), meshio_bridge.read, meshio_bridge.write, False),
    Format("vtu", (".vtu",), meshio_bridge.read, meshio_bridge.write, False),
    Format("xdmf", (".xdmf", ".xmf"), meshio_bridge.read, meshio_bridge.write, False),
    Format("gmsh", (".msh",), meshio_bridge.read, meshio_bridge.write, False),
    Format("medit", (".mesh", ".meshb"), meshio_bridge.read, meshio_bridge.write, False),
    Format("abaqus", (".inp",), meshio_bridge.read, meshio_bridge.write, False),
)


def format_of(path: str | os.PathLike, format: str | None = None) -> Format:
    """The :class:`Format` named ``format``, or else the one of ``path``'s extension."""
    p = Path(path)
    if format is not None:
        for f in FORMATS:
            if f.name == format or ("." + format.lstrip(".")) in f.extensions:
                return f
        raise UnsupportedFormatError(f"{p}: unknown format {format!r}; known: {', '.join(f.name for f in FORMATS)}")
    ext = p.suffix.lower()
    for f in FORMATS:
        if ext in f.extensions:
            return f
    known = " ".join(e for f in FORMATS for e in f.extensions)
    raise UnsupportedFormatError(f"{p}: unknown mesh format {ext or '(no extension)'!r}; known: {known}")


def read(path: str | os.PathLike, *, format: str | None = None) -> SurfaceMesh:
    """Read a surface mesh.

    Parameters
    ----------
    path : path-like
        The file. Its extension picks the format unless ``format`` is given.
    format : str, optional
        A name from :data:`FORMATS` (``"off"``, ``"obj"``, ``"ply"``, ``"stl"``, ``"vtu"``, ...).

    Returns
    -------
    SurfaceMesh
        Vertices as stored (not welded, except STL, whose per-facet vertices are welded exactly),
        polygons triangulated as fans, markers from the file's groups.

    Raises
    ------
    MeshFileNotFoundError, MeshParseError, UnsupportedFormatError
    """
    p = Path(path)
    return format_of(p, format).reader(p)


def write(
    mesh: SurfaceMesh,
    path: str | os.PathLike,
    *,
    format: str | None = None,
    ply_encoding: str = "binary_little_endian",
    stl_encoding: str = "binary",
) -> None:
    """Write a surface mesh atomically, keeping its markers and marker names.

    ``ply_encoding`` is ``"binary_little_endian"`` (bit-exact), ``"binary_big_endian"`` or
    ``"ascii"``; ``stl_encoding`` is ``"binary"`` or ``"ascii"``.
    """
    p = Path(path)
    fmt = format_of(p, format)
    fmt.writer(mesh, p, ply_encoding=ply_encoding, stl_encoding=stl_encoding, format=fmt.name)

