"""Mesh containers: :class:`SurfaceMesh` and :class:`TetMesh` with their marker tables.

Arrays are numpy arrays with fixed dtypes (documented per attribute). Constructors copy what they
are given, so a caller's arrays are never modified by cellmesh; every operation returns a new mesh.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Iterator, Mapping

import numpy as np

from .exceptions import InvalidMeshError

__all__ = ["Marker", "MarkerTable", "SurfaceMesh", "TetMesh"]


@dataclass(frozen=True)
class Marker:
    """A named marker id. ``color`` is RGBA in 0..1 or ``None``."""

    id: int
    name: str
    color: tuple[float, float, float, float] | None = None


class MarkerTable:
    """Name ↔ id table of markers (e.g. ``11 ↔ "PSD"``). Id 0 means unmarked.

    Names are unique: naming a second id with an existing name takes the name away from the first.
    """

    def __init__(self, entries: Iterable[Marker] | Mapping[int, str] | None = None):
        self._by_id: dict[int, Marker] = {}
        if entries is None:
            return
        if isinstance(entries, Mapping):
            for k, v in entries.items():
                self.set(int(k), str(v))
        else:
            for m in entries:
                self.set(m.id, m.name, m.color)

    def set(self, id: int, name: str, color=None) -> None:
        """Name ``id`` (replacing its entry)."""
        id = int(id)
        for other in [k for k, m in self._by_id.items() if m.name == name and k != id]:
            del self._by_id[other]
        self._by_id[id] = Marker(id, str(name), None if color is None else tuple(float(c) for c in color))

    def id_of(self, name: str) -> int | None:
        """The id called ``name``, or ``None``."""
        for m in self._by_id.values():
            if m.name == name:
                return m.id
        return None

    def name_of(self, id: int) -> str | None:
        """The name of ``id``, or ``None``."""
        m = self._by_id.get(int(id))
        return None if m is None else m.name

    def __getitem__(self, id: int) -> Marker:
        return self._by_id[int(id)]

    def __contains__(self, id: object) -> bool:
        return id in self._by_id

    def __iter__(self) -> Iterator[Marker]:
        return iter(sorted(self._by_id.values(), key=lambda m: m.id))

    def __len__(self) -> int:
        return len(self._by_id)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, MarkerTable) and self._by_id == other._by_id

    def __repr__(self) -> str:
        return "MarkerTable({" + ", ".join(f"{m.id}: {m.name!r}" for m in self) + "})"

    def copy(self) -> "MarkerTable":
        return MarkerTable(list(self))

    def to_dict(self) -> dict[str, str]:
        """``{str(id): name}``, for JSON."""
        return {str(m.id): m.name for m in self}

    def _to_core(self) -> list:
        return [(m.id, m.name, m.color) for m in self]

    @classmethod
    def _from_core(cls, entries) -> "MarkerTable":
        return cls([Marker(int(i), n, None if c is None else tuple(c)) for i, n, c in entries])


def _as_vertices(a, what: str = "vertices") -> np.ndarray:
    arr = np.array(a, dtype=np.float64, copy=True, order="C")
    if arr.ndim != 2 or arr.shape[1] != 3:
        if arr.size == 0:
            return np.zeros((0, 3), dtype=np.float64)
        raise InvalidMeshError(f"{what} must have shape (n, 3), got {arr.shape}")
    return arr


def _as_index_array(a, width: int, n_vertices: int, what: str) -> np.ndarray:
    arr = np.asarray(a)
    if arr.size == 0:
        return np.zeros((0, width), dtype=np.uint32)
    if arr.ndim != 2 or arr.shape[1] != width:
        raise InvalidMeshError(f"{what} must have shape (m, {width}), got {arr.shape}")
    if not np.issubdtype(arr.dtype, np.integer):
        if not np.all(np.equal(np.mod(arr, 1), 0)):
            raise InvalidMeshError(f"{what} must hold integer vertex indices")
    lo, hi = arr.min(), arr.max()
    if lo < 0 or hi >= n_vertices:
        bad = int(np.argmax(np.any((arr < 0) | (arr >= n_vertices), axis=1)))
        raise InvalidMeshError(
            f"{what[:-1]} {bad} refers to vertex {int(arr[bad][(arr[bad] < 0) | (arr[bad] >= n_vertices)][0])} "
            f"but the mesh has {n_vertices} vertices"
        )
    return np.array(arr, dtype=np.uint32, copy=True, order="C")


def _as_markers(a, n: int, what: str) -> np.ndarray:
    if a is None:
        return np.zeros(n, dtype=np.int32)
    arr = np.asarray(a)
    if arr.shape != (n,):
        raise InvalidMeshError(f"{what} must have shape ({n},), got {arr.shape}")
    if arr.size and (arr.min() < np.iinfo(np.int32).min or arr.max() > np.iinfo(np.int32).max):
        raise InvalidMeshError(f"{what} must fit in 32-bit signed integers")
    return np.array(arr, dtype=np.int32, copy=True)


class SurfaceMesh:
    """A triangle surface mesh with one integer marker per face.

    Parameters
    ----------
    vertices : array_like, shape (n, 3)
        Vertex positions, stored as float64.
    faces : array_like, shape (m, 3)
        Vertex indices per triangle, stored as uint32. Counter-clockwise seen from outside: the
        normal ``(b - a) x (c - a)`` points out of the enclosed volume.
    markers : array_like, shape (m,), optional
        Boundary marker per face, stored as int32; 0 (the default) means unmarked.
    marker_table : MarkerTable or mapping {id: name}, optional
        Names of marker ids, e.g. ``{11: "PSD"}``.

    Inputs are copied. Raises :class:`~cellmesh.InvalidMeshError` for wrong shapes or indices.
    """

    __slots__ = ("vertices", "faces", "markers", "marker_table")

    def __init__(self, vertices, faces, markers=None, marker_table=None):
        self.vertices: np.ndarray = _as_vertices(vertices)
        self.faces: np.ndarray = _as_index_array(faces, 3, len(self.vertices), "faces")
        self.markers: np.ndarray = _as_markers(markers, len(self.faces), "markers")
        if isinstance(marker_table, MarkerTable):
            self.marker_table = marker_table.copy()
        else:
            self.marker_table = MarkerTable(marker_table)

    @classmethod
    def _trusted(cls, vertices, faces, markers, marker_table: MarkerTable) -> "SurfaceMesh":
        """Wrap arrays the native module produced (right dtypes, valid indices) without copying."""
        m = cls.__new__(cls)
        m.vertices, m.faces, m.markers, m.marker_table = vertices, faces, markers, marker_table
        return m

    @property
    def n_vertices(self) -> int:
        return int(self.vertices.shape[0])

    @property
    def n_faces(self) -> int:
        return int(self.faces.shape[0])

    @property
    def bounds(self) -> np.ndarray:
        """``[[xmin, ymin, zmin], [xmax, ymax, zmax]]``."""
        if self.n_vertices == 0:
            return np.zeros((2, 3))
        return np.stack([self.vertices.min(axis=0), self.vertices.max(axis=0)])

    def copy(self) -> "SurfaceMesh":
        return SurfaceMesh(self.vertices, self.faces, self.markers, self.marker_table)

    def info(self, **options):
        """Full report; see :func:`cellmesh.info`."""
        from .algorithms import info

        return info(self, **options)

    def __eq__(self, other: object) -> bool:
        return (
            isinstance(other, SurfaceMesh)
            and np.array_equal(self.vertices, other.vertices)
            and np.array_equal(self.faces, other.faces)
            and np.array_equal(self.markers, other.markers)
            and self.marker_table == other.marker_table
        )

    __hash__ = None  # mutable arrays

    def __repr__(self) -> str:
        ids = np.unique(self.markers)
        return (
            f"SurfaceMesh(n_vertices={self.n_vertices}, n_faces={self.n_faces}, "
            f"markers={ids.tolist() if len(ids) <= 8 else f'{len(ids)} ids'})"
        )

    def __getstate__(self):
        return (self.vertices, self.faces, self.markers, list(self.marker_table))

    def __setstate__(self, state):
        self.vertices, self.faces, self.markers, table = state
        self.marker_table = MarkerTable(table)


class TetMesh:
    """A tetrahedral mesh with region markers per tet and marked boundary faces.

    Parameters
    ----------
    vertices : array_like, shape (n, 3), float64
    tets : array_like, shape (k, 4), uint32
        Positively oriented: ``(b - a) . ((c - a) x (d - a)) > 0``.
    regions : array_like, shape (k,), int32, optional
        Region marker per tet (by default 1 is the outermost region).
    boundary_faces : array_like, shape (m, 3), uint32, optional
        Marked triangles (outer boundary and interfaces).
    boundary_markers : array_like, shape (m,), int32, optional
    region_table, boundary_table : MarkerTable or mapping, optional
    """

    __slots__ = (
        "vertices",
        "tets",
        "regions",
        "boundary_faces",
        "boundary_markers",
        "region_table",
        "boundary_table",
    )

    def __init__(
        self,
        vertices,
        tets,
        regions=None,
        boundary_faces=None,
        boundary_markers=None,
        region_table=None,
        boundary_table=None,
    ):
        self.vertices = _as_vertices(vertices)
        self.tets = _as_index_array(tets, 4, len(self.vertices), "tets")
        self.regions = _as_markers(regions, len(self.tets), "regions")
        bf = np.zeros((0, 3), dtype=np.uint32) if boundary_faces is None else boundary_faces
        self.boundary_faces = _as_index_array(bf, 3, len(self.vertices), "boundary_faces")
        self.boundary_markers = _as_markers(boundary_markers, len(self.boundary_faces), "boundary_markers")
        self.region_table = region_table.copy() if isinstance(region_table, MarkerTable) else MarkerTable(region_table)
        self.boundary_table = (
            boundary_table.copy() if isinstance(boundary_table, MarkerTable) else MarkerTable(boundary_table)
        )

    @property
    def n_vertices(self) -> int:
        return int(self.vertices.shape[0])

    @property
    def n_tets(self) -> int:
        return int(self.tets.shape[0])

    def __repr__(self) -> str:
        return (
            f"TetMesh(n_vertices={self.n_vertices}, n_tets={self.n_tets}, "
            f"regions={np.unique(self.regions).tolist()}, n_boundary_faces={len(self.boundary_faces)})"
        )
