"""Face selectors for :func:`cellmesh.mark`, combinable with ``|`` (union), ``&`` (intersection),
``-`` (difference) and ``~`` (complement).

A selector is a recipe that picks faces of a mesh; nothing is computed until :meth:`Selector.mask`
is called with a mesh. Expressions read like the sets they describe::

    from cellmesh import select
    psd = select.near("psd_patch.obj") & select.inside(sphere=((0, 0, 0), 2.0)) - select.faces([4, 5])
    mesh, report = cellmesh.mark(mesh, name="PSD", id=11, select=psd)

Selectors (each tests the face's centroid unless said otherwise):

- :func:`near` ``(patch, distance=None)``: within ``distance`` of a patch mesh, and the closest
  point on the patch is not on the patch's border (so no rim band beyond the patch is taken).
  Default distance: one local edge length, the longer of the face's mean edge length and the mean
  edge length of the patch triangle closest to its centroid.
- :func:`labels` ``(volume, label, voxel_size=1, unit=None, mesh_unit="um")``: next to voxels of
  ``label`` in a label volume (see the function for the exact test).
- :func:`inside` ``(sphere=(centre, r) | box=(lo, hi) | plane=(point, normal))``: in a ball, an
  axis-aligned box, or the half-space on the side the plane's normal points to.
- :func:`faces` ``(indices or boolean mask)``: explicit faces.
- :func:`marker` ``(id or name)``: faces that already carry a marker; :func:`everything`: all faces.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from .exceptions import InvalidArgumentError
from .mesh import SurfaceMesh

__all__ = [
    "Selector",
    "near",
    "labels",
    "inside",
    "faces",
    "marker",
    "everything",
    "parse_shape",
    "load_label_volume",
]

UNITS = {"nm": 1e-3, "um": 1.0, "µm": 1.0, "micron": 1.0, "mm": 1e3}


class Selector:
    """A set of faces of a mesh, described lazily. Combine with ``|``, ``&``, ``-`` and ``~``."""

    def mask(self, mesh: SurfaceMesh) -> np.ndarray:
        """The selected faces of ``mesh`` as a boolean array of shape (n_faces,)."""
        return self._evaluate(mesh, [])

    def _evaluate(self, mesh: SurfaceMesh, counts: list) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def __or__(self, other: "Selector") -> "Selector":
        return _Combined("|", self, _check(other))

    def __and__(self, other: "Selector") -> "Selector":
        return _Combined("&", self, _check(other))

    def __sub__(self, other: "Selector") -> "Selector":
        return _Combined("-", self, _check(other))

    def __invert__(self) -> "Selector":
        return _Not(self)


def _check(x) -> Selector:
    if not isinstance(x, Selector):
        raise InvalidArgumentError(f"cannot combine a selector with {type(x).__name__}; use cellmesh.select.*")
    return x


class _Leaf(Selector):
    def _evaluate(self, mesh, counts):
        m = self._select(mesh)
        counts.append((repr(self), int(m.sum())))
        return m


class _Combined(Selector):
    def __init__(self, op: str, a: Selector, b: Selector):
        self.op, self.a, self.b = op, a, b

    def _evaluate(self, mesh, counts):
        a = self.a._evaluate(mesh, counts)
        b = self.b._evaluate(mesh, counts)
        return {"|": a | b, "&": a & b, "-": a & ~b}[self.op]

    def __repr__(self):
        return f"({self.a!r} {self.op} {self.b!r})"


class _Not(Selector):
    def __init__(self, a: Selector):
        self.a = a

    def _evaluate(self, mesh, counts):
        return ~self.a._evaluate(mesh, counts)

    def __repr__(self):
        return f"~{self.a!r}"


# ----------------------------------------------------------------------------------------------
# geometry helpers


def face_centroids(mesh: SurfaceMesh) -> np.ndarray:
    """Centroids of the faces, shape (m, 3)."""
    return mesh.vertices[mesh.faces].mean(axis=1)


def face_mean_edge_lengths(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Mean of the three edge lengths of each face, shape (m,)."""
    t = vertices[faces]
    return (np.linalg.norm(t[:, 1] - t[:, 0], axis=1) + np.linalg.norm(t[:, 2] - t[:, 1], axis=1)
            + np.linalg.norm(t[:, 0] - t[:, 2], axis=1)) / 3.0


def face_unit_normals(mesh: SurfaceMesh) -> np.ndarray:
    """Unit normals ``(b - a) x (c - a)`` (zero for degenerate faces), shape (m, 3)."""
    t = mesh.vertices[mesh.faces]
    n = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    ln = np.linalg.norm(n, axis=1, keepdims=True)
    return np.divide(n, ln, out=np.zeros_like(n), where=ln > 0)


def _vec3(x, what: str) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64).ravel()
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise InvalidArgumentError(f"{what} must be three finite numbers, got {x!r}")
    return a


# ----------------------------------------------------------------------------------------------
# near


class _Near(_Leaf):
    def __init__(self, patch, distance):
        self.patch, self.distance = patch, distance
        if distance is not None and not (np.isfinite(distance) and distance > 0):
            raise InvalidArgumentError(f"near: distance must be positive, got {distance!r}")

    def _patch_mesh(self) -> SurfaceMesh:
        if isinstance(self.patch, SurfaceMesh):
            return self.patch
        from .io import read

        return read(self.patch)

    def _select(self, mesh):
        from . import _core

        patch = self._patch_mesh()
        if patch.n_faces == 0:
            raise InvalidArgumentError(f"near: the patch {self._label()} has no faces")
        if mesh.n_faces == 0:
            return np.zeros(0, dtype=bool)
        dist, pface, _, on_border = _core.closest_points_on_patch(
            patch.vertices, patch.faces, patch.markers, np.ascontiguousarray(face_centroids(mesh)))
        if self.distance is None:
            d = np.maximum(face_mean_edge_lengths(mesh.vertices, mesh.faces),
                           face_mean_edge_lengths(patch.vertices, patch.faces)[pface])
        else:
            d = float(self.distance)
        return (dist <= d) & ~on_border

    def _label(self) -> str:
        return repr(str(self.patch)) if not isinstance(self.patch, SurfaceMesh) else f"<mesh of {self.patch.n_faces} faces>"

    def __repr__(self):
        d = "one local edge length" if self.distance is None else f"{self.distance:g}"
        return f"near({self._label()}, distance={d})"


def near(patch, distance: float | None = None) -> Selector:
    """Faces whose centroid lies within ``distance`` of ``patch`` (a :class:`SurfaceMesh` or a path)
    and whose closest point on the patch is not on its border (an edge used by one patch face, or
    a vertex of one).

    ``distance`` defaults to one local edge length: per face, the longer of its mean edge length and
    the mean edge length of the patch triangle closest to its centroid. Closest points are exact
    (BVH over the patch triangles).
    """
    return _Near(patch, distance)


# ----------------------------------------------------------------------------------------------
# labels


def load_label_volume(path) -> np.ndarray:
    """A 3-D integer label volume from ``.npy``, TIFF or MRC (:func:`cellmesh.labelvolume.read_label_volume`)."""
    from .labelvolume import read_label_volume

    return read_label_volume(path)


def _voxel_size(voxel_size, unit, mesh_unit) -> np.ndarray:
    s = np.asarray(voxel_size, dtype=np.float64).ravel()
    if s.size == 1:
        s = np.repeat(s, 3)
    if s.shape != (3,) or not np.all(np.isfinite(s)) or np.any(s <= 0):
        raise InvalidArgumentError(f"voxel_size must be one or three positive numbers, got {voxel_size!r}")
    if unit is not None:
        for u in (unit, mesh_unit):
            if u not in UNITS:
                raise InvalidArgumentError(f"unknown unit {u!r}; known: nm, um")
        s = s * UNITS[unit] / UNITS[mesh_unit]
    return s


class _Labels(_Leaf):
    def __init__(self, volume, label, voxel_size, unit, mesh_unit, origin):
        self.volume, self.label = volume, label
        self.voxel_size = _voxel_size(voxel_size, unit, mesh_unit)
        self.origin = _vec3(origin, "origin")
        if unit is not None:
            self.origin = self.origin * UNITS[unit] / UNITS[mesh_unit]
        if label is None:
            raise InvalidArgumentError("labels: give the label to look for (label=K)")
        self.label_values = np.atleast_1d(np.asarray(label)).astype(np.int64).ravel()

    def _array(self) -> np.ndarray:
        vol = self.volume if isinstance(self.volume, np.ndarray) else load_label_volume(self.volume)
        vol = np.asarray(vol)
        if vol.ndim != 3:
            raise InvalidArgumentError(f"labels: the label volume must be 3-D, got shape {vol.shape}")
        if not (np.issubdtype(vol.dtype, np.integer) or vol.dtype == bool):
            if not np.all(np.mod(vol, 1) == 0):
                raise InvalidArgumentError(f"labels: the label volume must hold integer labels, got {vol.dtype}")
        return vol

    def _select(self, mesh):
        vol = self._array()
        if not np.isin(self.label_values, vol).any():
            raise InvalidArgumentError(
                f"labels: label {self._label_text()} does not occur in the volume {self._vol_text()} "
                f"(labels present: {_some_labels(vol)})")
        if mesh.n_faces == 0:
            return np.zeros(0, dtype=bool)
        s = self.voxel_size
        cen = face_centroids(mesh)
        n = face_unit_normals(mesh)
        delta = 0.5 * (np.abs(n) @ s)  # half the voxel's width along the normal
        shape = np.asarray(vol.shape)
        hit = np.zeros(mesh.n_faces, dtype=bool)
        for t in (-1.0, 0.0, 1.0):
            p = cen + (t * delta)[:, None] * n
            idx = np.floor((p - self.origin) / s + 0.5).astype(np.int64)
            ok = np.all((idx >= 0) & (idx < shape), axis=1)
            vals = np.zeros(mesh.n_faces, dtype=np.int64)
            vals[ok] = vol[idx[ok, 0], idx[ok, 1], idx[ok, 2]]
            hit |= ok & np.isin(vals, self.label_values)
        return hit

    def _label_text(self):
        v = self.label_values
        return str(int(v[0])) if len(v) == 1 else ",".join(str(int(x)) for x in v)

    def _vol_text(self):
        if isinstance(self.volume, np.ndarray):
            return f"<array {'x'.join(map(str, self.volume.shape))}>"
        return repr(str(self.volume))

    def __repr__(self):
        s = ",".join(f"{x:g}" for x in self.voxel_size)
        return f"labels({self._vol_text()}, label={self._label_text()}, voxel_size=({s}))"


def _some_labels(vol: np.ndarray) -> str:
    u = np.unique(vol)
    return ", ".join(str(int(x)) for x in u[:10]) + (f", ... ({len(u)} in all)" if len(u) > 10 else "")


def labels(volume, label, *, voxel_size=(1.0, 1.0, 1.0), unit: str | None = None, mesh_unit: str = "um",
           origin=(0.0, 0.0, 0.0)) -> Selector:
    """Faces next to voxels of ``label`` (an int or a list of ints) in a 3-D label volume.

    ``volume`` is an integer array (axis 0 ↔ x, 1 ↔ y, 2 ↔ z, as ``skimage.measure.marching_cubes``
    returns vertices) or a path to ``.npy`` / TIFF. Mesh and volume share one frame: the centre of
    voxel ``(i, j, k)`` is ``origin + (i, j, k) * voxel_size``. ``voxel_size`` (one or three numbers)
    and ``origin`` are in ``unit`` (``"nm"`` or ``"um"``; ``None``: already in mesh units) and
    converted to ``mesh_unit`` (default µm).

    The test: a face is next to label K when the voxel containing its centroid, or the voxel
    containing the point half a voxel width (measured along the face normal) inside or outside
    the face along its normal, has label K. A marching-cubes surface runs half way between voxel
    centres, so this takes the voxels on both sides of each face; points outside the volume count
    as label 0.
    """
    return _Labels(volume, label, voxel_size, unit, mesh_unit, origin)


# ----------------------------------------------------------------------------------------------
# inside


class _Inside(_Leaf):
    def __init__(self, kind: str, a: np.ndarray, b):
        self.kind, self.a, self.b = kind, a, b

    def _select(self, mesh):
        c = face_centroids(mesh)
        if self.kind == "sphere":
            return np.einsum("ij,ij->i", c - self.a, c - self.a) <= self.b * self.b
        if self.kind == "box":
            return np.all((c >= self.a) & (c <= self.b), axis=1)
        return (c - self.a) @ self.b >= 0.0

    def __repr__(self):
        f = lambda v: ",".join(f"{x:g}" for x in np.atleast_1d(v))  # noqa: E731
        if self.kind == "sphere":
            return f"inside(sphere:{f(self.a)},{self.b:g})"
        return f"inside({self.kind}:{f(self.a)},{f(self.b)})"


def inside(*, sphere=None, box=None, plane=None) -> Selector:
    """Faces whose centroid lies in a shape (boundary included). Give exactly one of

    - ``sphere=(centre, radius)``;
    - ``box=(lo, hi)``: the axis-aligned box with corners ``lo`` and ``hi``;
    - ``plane=(point, normal)``: the half-space on the side the normal points to,
      ``(c - point) · normal >= 0``.

    Each may also be given as the command-line string (see :func:`parse_shape`).
    """
    given = [(k, v) for k, v in (("sphere", sphere), ("box", box), ("plane", plane)) if v is not None]
    if len(given) != 1:
        raise InvalidArgumentError("inside: give exactly one of sphere=(centre, r), box=(lo, hi), plane=(point, normal)")
    kind, value = given[0]
    if isinstance(value, str):
        return parse_shape(f"{kind}:{value}" if ":" not in value else value)
    try:
        a, b = value
    except (TypeError, ValueError):
        raise InvalidArgumentError(f"inside: {kind} must be a pair, got {value!r}") from None
    if kind == "sphere":
        r = float(b)
        if not (np.isfinite(r) and r > 0):
            raise InvalidArgumentError(f"inside: sphere radius must be positive, got {b!r}")
        return _Inside("sphere", _vec3(a, "sphere centre"), r)
    if kind == "box":
        lo, hi = _vec3(a, "box corner"), _vec3(b, "box corner")
        return _Inside("box", np.minimum(lo, hi), np.maximum(lo, hi))
    n = _vec3(b, "plane normal")
    if not np.linalg.norm(n) > 0:
        raise InvalidArgumentError("inside: the plane normal must not be zero")
    return _Inside("plane", _vec3(a, "plane point"), n)


def parse_shape(spec: str) -> Selector:
    """The selector of a shape string: ``sphere:x,y,z,r``, ``box:x0,y0,z0,x1,y1,z1`` or
    ``plane:px,py,pz,nx,ny,nz`` (the half-space the normal points to)."""
    kind, _, rest = spec.partition(":")
    kind = kind.strip().lower()
    want = {"sphere": 4, "box": 6, "plane": 6}
    if kind not in want:
        raise InvalidArgumentError(f"shape {spec!r}: expected sphere:x,y,z,r, box:x0,y0,z0,x1,y1,z1 or plane:px,py,pz,nx,ny,nz")
    try:
        vals = [float(x) for x in rest.split(",")]
    except ValueError:
        raise InvalidArgumentError(f"shape {spec!r}: {kind} takes {want[kind]} comma-separated numbers") from None
    if len(vals) != want[kind]:
        raise InvalidArgumentError(f"shape {spec!r}: {kind} takes {want[kind]} comma-separated numbers, got {len(vals)}")
    if kind == "sphere":
        return inside(sphere=(vals[:3], vals[3]))
    return inside(**{kind: (vals[:3], vals[3:])})


# ----------------------------------------------------------------------------------------------
# faces, markers


class _Faces(_Leaf):
    def __init__(self, which, what: str):
        self.which, self.what = which, what

    def _select(self, mesh):
        a = np.asarray(self.which)
        n = mesh.n_faces
        if a.dtype == bool:
            if a.shape != (n,):
                raise InvalidArgumentError(f"faces: a boolean mask must have shape ({n},), got {a.shape}")
            return a.copy()
        if a.size and not np.issubdtype(a.dtype, np.integer):
            if not np.all(np.mod(a, 1) == 0):
                raise InvalidArgumentError("faces: face indices must be integers")
        idx = a.astype(np.int64).ravel()
        if idx.size and (idx.min() < 0 or idx.max() >= n):
            bad = int(idx[(idx < 0) | (idx >= n)][0])
            raise InvalidArgumentError(f"faces: {self.what} refers to face {bad} but the mesh has {n} faces")
        m = np.zeros(n, dtype=bool)
        m[idx] = True
        return m

    def __repr__(self):
        return f"faces({self.what})"


def faces(which: Sequence[int] | np.ndarray, *, name: str | None = None) -> Selector:
    """Explicit faces: an index list/array or a boolean mask of shape (n_faces,)."""
    a = np.asarray(which)
    what = name if name is not None else (f"{int(a.sum())} of a mask" if a.dtype == bool else f"{a.size} indices")
    return _Faces(which, what)


class _Marker(_Leaf):
    def __init__(self, which):
        self.which = which

    def _select(self, mesh):
        mid = self.which
        if isinstance(mid, str):
            mid = mesh.marker_table.id_of(mid)
            if mid is None:
                raise InvalidArgumentError(f"marker: no marker is called {self.which!r} "
                                           f"(the table has {[m.name for m in mesh.marker_table]})")
        return mesh.markers == int(mid)

    def __repr__(self):
        return f"marker({self.which!r})"


def marker(which: int | str) -> Selector:
    """Faces that carry the marker ``which`` (an id, or a name of the mesh's marker table)."""
    return _Marker(which)


class _Everything(_Leaf):
    def _select(self, mesh):
        return np.ones(mesh.n_faces, dtype=bool)

    def __repr__(self):
        return "everything()"


def everything() -> Selector:
    """Every face."""
    return _Everything()
