"""Label volumes (segmentations) → one closed surface per label, by marching cubes.

A label volume is a 3D integer array: 0 is the background (outside every cell), every other value
a label. Axis 0 is x, axis 1 y, axis 2 z; the centre of voxel ``(i, j, k)`` lies at
``(i * vx, j * vy, k * vz)`` for a voxel size ``(vx, vy, vz)`` (the frame ``cellmesh.mark`` uses for
``labels=``).

Two kinds of labels:

*surface labels* (the default for every non-zero label)
    Each gives one closed surface: the boundary of the label's voxels with every cavity filled, so a
    label nested inside another (the ER inside the cytosol) gives a surface nested inside the other's.
*marker labels* (``markers={3: "PSD"}``)
    Thin layers of voxels that mark part of a membrane rather than enclose a volume (a postsynaptic
    density). They count as voxels of the surface label they touch most, so they do not dent the
    surface, and become a face marker on that surface (:func:`mark_from_labels`).

The volume is padded with background before marching cubes, so labels that touch the border of the
volume still give closed surfaces (flat where the volume was cut).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import numpy as np

from .exceptions import InvalidArgumentError, MeshFileNotFoundError, MeshParseError, UnsupportedFormatError
from .mesh import SurfaceMesh

__all__ = ["LabelVolume", "VOLUME_EXTENSIONS", "read_label_volume", "is_label_volume", "surfaces_from_labels",
           "marker_hosts", "mark_from_labels", "touching_labels"]

#: file extensions read as label volumes
VOLUME_EXTENSIONS = (".npy", ".tif", ".tiff", ".mrc", ".map", ".rec")


@dataclass(frozen=True)
class LabelVolume:
    """A segmentation: labels, voxel size and unit, label names.

    Attributes
    ----------
    labels : ndarray (nx, ny, nz) of int
        0 = background.
    voxel_size : tuple of 3 floats
        Voxel edge lengths along x, y, z in ``unit``.
    unit : str
        ``"nm"`` or ``"um"``.
    names : dict[int, str]
        Names of the surface labels (e.g. ``{1: "cytosol", 2: "ER"}``).
    markers : dict[int, str]
        Marker labels and their names (e.g. ``{3: "PSD"}``).
    """

    labels: np.ndarray
    voxel_size: tuple[float, float, float]
    unit: str = "nm"
    names: dict[int, str] = field(default_factory=dict)
    markers: dict[int, str] = field(default_factory=dict)

    def save(self, path: str | os.PathLike) -> Path:
        """Write the labels as ``.npy`` (the voxel size, unit and names go in ``cellmesh mesh``'s options)."""
        from .io.atomic import atomic_path

        p = Path(path)
        with atomic_path(p) as tmp:
            with open(tmp, "wb") as fh:
                np.save(fh, self.labels, allow_pickle=False)
        return p


def is_label_volume(path: str | os.PathLike) -> bool:
    return Path(path).suffix.lower() in VOLUME_EXTENSIONS


def read_label_volume(path: str | os.PathLike) -> np.ndarray:
    """Read a 3D integer label array from ``.npy``, TIFF (``tifffile``; pages along axis 0) or MRC
    (``.mrc``, ``.map``, ``.rec``: ``mrcfile``; sections along axis 0, as the file stores them).

    The arrays' axes are taken as stored (axis 0 is x for the voxel size and the surfaces); the
    voxel size is not read from the file (give it as ``labels.voxel_size``)."""
    p = Path(path)
    if not p.exists():
        raise MeshFileNotFoundError(f"{p}: no such file; check the path")
    ext = p.suffix.lower()
    try:
        if ext == ".npy":
            a = np.load(p, allow_pickle=False)
        elif ext in (".tif", ".tiff"):
            try:
                import tifffile
            except ImportError:
                from .exceptions import MissingDependencyError

                raise MissingDependencyError("reading TIFF label volumes needs tifffile: pip install tifffile") from None
            a = tifffile.imread(p)
        elif ext in (".mrc", ".map", ".rec"):
            try:
                import mrcfile
            except ImportError:
                from .exceptions import MissingDependencyError

                raise MissingDependencyError("reading MRC label volumes needs mrcfile: pip install mrcfile") from None
            import warnings

            with warnings.catch_warnings():
                # files written by many tools lack the machine stamp; permissive mode reads them
                warnings.simplefilter("ignore", RuntimeWarning)
                with mrcfile.open(p, permissive=True) as f:
                    if f.data is None:
                        raise MeshParseError(f"{p}: the MRC file has no readable data block (truncated or not MRC)")
                    a = np.array(f.data)
        else:
            raise UnsupportedFormatError(f"{p}: not a label volume (known: {', '.join(VOLUME_EXTENSIONS)})")
    except (ValueError, OSError) as e:
        if isinstance(e, (UnsupportedFormatError, MeshFileNotFoundError)):
            raise
        raise MeshParseError(f"{p}: cannot be read as a label volume ({e})") from None
    a = np.squeeze(np.asarray(a))
    if a.ndim != 3:
        raise MeshParseError(f"{p}: a label volume must be a 3D array, this one has shape {a.shape}")
    if not np.issubdtype(a.dtype, np.integer):
        if np.issubdtype(a.dtype, np.floating) and np.all(np.isfinite(a)) and np.all(a == np.round(a)):
            a = a.astype(np.int64)
        else:
            raise MeshParseError(f"{p}: labels must be integers, found {a.dtype} values")
    return a


def _voxel_size(voxel_size) -> np.ndarray:
    vs = np.broadcast_to(np.asarray(voxel_size, dtype=np.float64), (3,)).copy()
    if not np.all(np.isfinite(vs)) or np.any(vs <= 0):
        raise InvalidArgumentError(f"voxel size must be three positive lengths, got {voxel_size!r}")
    return vs


_NEIGHBOURS = [(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)]


def _shifted(a: np.ndarray, d: tuple[int, int, int], fill) -> np.ndarray:
    """``a`` shifted by ``d`` voxels (out[i] = a[i + d]), ``fill`` where it leaves the array."""
    out = np.full_like(a, fill)
    src = tuple(slice(max(k, 0), a.shape[ax] + min(k, 0)) for ax, k in enumerate(d))
    dst = tuple(slice(max(-k, 0), a.shape[ax] + min(-k, 0)) for ax, k in enumerate(d))
    out[dst] = a[src]
    return out


def marker_hosts(labels: np.ndarray, markers, *, background: int = 0) -> dict[int, int]:
    """The surface label each marker label touches most (face neighbours), ``{marker: host}``."""
    markers = {int(m) for m in markers}
    hosts = {}
    for m in sorted(markers):
        sel = labels == m
        if not sel.any():
            raise InvalidArgumentError(f"marker label {m} has no voxels in the volume; check the label values")
        counts: dict[int, int] = {}
        for d in _NEIGHBOURS:
            nb = _shifted(labels, d, background)[sel]
            vals, n = np.unique(nb, return_counts=True)
            for v, c in zip(vals.tolist(), n.tolist()):
                if v != background and v not in markers:
                    counts[v] = counts.get(v, 0) + c
        if not counts:
            raise InvalidArgumentError(f"marker label {m} touches no surface label: it cannot mark a membrane")
        hosts[m] = max(sorted(counts), key=lambda v: counts[v])
    return hosts


def _with_markers_in_hosts(a: np.ndarray, markers, background: int) -> np.ndarray:
    """``a`` with every marker label's voxels given to its host surface label (:func:`marker_hosts`);
    ``a`` itself when there are no markers."""
    if not markers:
        return a
    merged = a.copy()
    for m, h in marker_hosts(a, markers, background=background).items():
        merged[a == m] = h
    return merged


def touching_labels(
    labels: np.ndarray,
    surface_labels,
    *,
    markers=(),
    background: int = 0,
) -> list[tuple[int, int, int]]:
    """Pairs of surface labels whose surfaces would touch: ``[(a, b, n_voxel_faces), ...]``.

    Two labels whose voxels share faces give surfaces with faces in common, unless one lies
    strictly inside the other (the ER inside the cytosol: its filled region, grown by one voxel,
    stays inside the other's filled region; :func:`surfaces_from_labels` fills cavities). Side by
    side compartments, which would share one interface surface, are what this finds. Marker
    labels count as voxels of their host (see :func:`marker_hosts`). Costs a few passes over the
    volume.
    """
    from scipy.ndimage import binary_dilation, binary_fill_holes

    a = np.asarray(labels)
    keep = sorted({int(k) for k in surface_labels})
    merged = _with_markers_in_hosts(a, markers, background)
    # face-adjacent voxel pairs of two different surface labels, counted per pair
    is_surface = np.isin(merged, keep)
    counts: dict[tuple[int, int], int] = {}
    for axis in range(3):
        lo = [slice(None)] * 3
        hi = [slice(None)] * 3
        lo[axis], hi[axis] = slice(None, -1), slice(1, None)
        x, y = merged[tuple(lo)], merged[tuple(hi)]
        sel = is_surface[tuple(lo)] & is_surface[tuple(hi)] & (x != y)
        if sel.any():
            pairs = np.stack([np.minimum(x[sel], y[sel]), np.maximum(x[sel], y[sel])], axis=1)
            uniq, n = np.unique(pairs, axis=0, return_counts=True)
            for (p, q), c in zip(uniq.tolist(), n.tolist()):
                counts[(p, q)] = counts.get((p, q), 0) + c
    if not counts:
        return []
    filled = {k: binary_fill_holes(merged == k) for k in sorted({k for pq in counts for k in pq})}
    ball = np.zeros((3, 3, 3), bool)
    ball[1, 1, :] = ball[1, :, 1] = ball[:, 1, 1] = True

    def strictly_inside(inner: int, outer: int) -> bool:
        grown = binary_dilation(np.pad(filled[inner], 1), structure=ball)
        return not (grown & ~np.pad(filled[outer], 1)).any()

    return [(p, q, c) for (p, q), c in sorted(counts.items())
            if not (strictly_inside(p, q) or strictly_inside(q, p))]


def surfaces_from_labels(
    labels: np.ndarray,
    voxel_size,
    *,
    names: Mapping[int, str] | None = None,
    markers: Mapping[int, str] | None = None,
    background: int = 0,
) -> list[tuple[int, str, SurfaceMesh]]:
    """One closed, outward-oriented marching-cubes surface per surface label.

    Parameters
    ----------
    labels : ndarray (nx, ny, nz) of int
    voxel_size : float or 3 floats
        Voxel edge lengths; the surfaces are in the same unit.
    names : mapping {label: name}, optional
        The surface labels to mesh and their names (default: every non-zero label that is not a
        marker label, named ``label<k>``).
    markers : mapping {label: name}, optional
        Marker labels (see the module documentation).

    Returns
    -------
    list of (label, name, SurfaceMesh)
        In label order. Surfaces are jagged voxel surfaces (marching cubes at level 0.5 of the
        binary volume), as segmentation pipelines make them; condition them before use.
    """
    from scipy.ndimage import binary_fill_holes
    from skimage.measure import marching_cubes

    a = np.asarray(labels)
    if a.ndim != 3:
        raise InvalidArgumentError(f"a label volume must be 3D, got shape {a.shape}")
    vs = _voxel_size(voxel_size)
    markers = {int(k): str(v) for k, v in (markers or {}).items()}
    present = sorted(set(np.unique(a).tolist()) - {background})
    if names:
        names = {int(k): str(v) for k, v in names.items()}
        missing = [k for k in names if k not in present]
        if missing:
            raise InvalidArgumentError(f"label(s) {missing} have no voxels in the volume (labels present: {present})")
    else:
        names = {k: f"label{k}" for k in present if k not in markers}
    if not names:
        raise InvalidArgumentError(f"the volume has no surface label (labels present: {present}, markers: {sorted(markers)})")
    merged = _with_markers_in_hosts(a, markers, background)
    out = []
    pad = 1
    for lab in sorted(names):
        solid = binary_fill_holes(merged == lab)
        vol = np.pad(solid.astype(np.float32), pad)
        v, f, _n, _val = marching_cubes(vol, level=0.5, spacing=tuple(vs), allow_degenerate=False)
        v = v - pad * vs  # back to the frame of the unpadded volume: voxel centres at index x size
        # marching_cubes orients normals toward increasing values (inside): reverse for outward
        out.append((lab, names[lab], SurfaceMesh(v, np.ascontiguousarray(f[:, ::-1]))))
    return out


def mark_from_labels(
    mesh: SurfaceMesh,
    labels: np.ndarray,
    label: int,
    voxel_size,
    *,
    name: str,
    id: int,
) -> SurfaceMesh:
    """Mark the faces of ``mesh`` next to voxels of ``label`` with marker ``id`` named ``name``:
    :func:`cellmesh.mark` with ``labels=``; ``voxel_size`` is in the mesh's unit. Marking no face
    is an error (:class:`~cellmesh.InvalidArgumentError`)."""
    from .marking import mark

    marked, _report = mark(mesh, labels=np.asarray(labels), label=int(label), voxel_size=tuple(_voxel_size(voxel_size)),
                           unit=None, name=str(name), id=int(id))
    return marked
