"""The Rust core's native readers and writers (OFF, OBJ, PLY, STL)."""

from __future__ import annotations

from pathlib import Path

from .. import _core
from ..mesh import MarkerTable, SurfaceMesh


def read(path: Path) -> SurfaceMesh:
    v, f, m, table = _core.read_surface(str(path))
    return SurfaceMesh._trusted(v, f, m, MarkerTable._from_core(table))


def write(mesh: SurfaceMesh, path: Path, *, ply_encoding: str, stl_encoding: str, format: str) -> None:
    _core.write_surface(
        str(path),
        mesh.vertices,
        mesh.faces,
        mesh.markers,
        mesh.marker_table._to_core(),
        ply_encoding,
        stl_encoding,
    )
