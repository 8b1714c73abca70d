"""Meshes made by code: analytic shapes for tests and a segmentation-like demo input.

Nothing here downloads data.
"""

from __future__ import annotations

import numpy as np

from . import _core
from .mesh import SurfaceMesh

__all__ = ["icosphere", "torus", "ellipsoid", "nested_spheres", "noisy_sphere", "spine", "SPINE_LABELS"]


def icosphere(radius: float = 1.0, subdivisions: int = 3) -> SurfaceMesh:
    """Icosphere: ``10*4**k + 2`` vertices on the sphere of ``radius``, ``20*4**k`` faces."""
    v, f = _core.icosphere(float(radius), int(subdivisions))
    return SurfaceMesh(v, f)


def torus(major: float = 2.0, minor: float = 0.5, n_major: int = 48, n_minor: int = 16) -> SurfaceMesh:
    """Torus around the z axis sampled on an ``n_major x n_minor`` grid (genus 1)."""
    v, f = _core.torus(float(major), float(minor), int(n_major), int(n_minor))
    return SurfaceMesh(v, f)


def ellipsoid(a: float = 1.0, b: float = 0.75, c: float = 0.5, subdivisions: int = 3) -> SurfaceMesh:
    """Ellipsoid with semi-axes ``a, b, c`` along x, y, z: an icosphere of radius 1 scaled per axis
    (``10*4**k + 2`` vertices on the exact ellipsoid, ``20*4**k`` faces, genus 0)."""
    s = icosphere(1.0, subdivisions)
    return SurfaceMesh(s.vertices * np.array([a, b, c], dtype=np.float64), s.faces)


def nested_spheres(radii=(1.0, 0.5), subdivisions: int = 3, center=(0.0, 0.0, 0.0)) -> SurfaceMesh:
    """Concentric icospheres of the given ``radii`` in one mesh (one component each, outermost first),
    all oriented outward: the simplest nested membranes (a cell holding an organelle)."""
    verts, faces, offset = [], [], 0
    c = np.asarray(center, dtype=np.float64)
    for r in radii:
        s = icosphere(float(r), subdivisions)
        verts.append(s.vertices + c)
        faces.append(s.faces.astype(np.int64) + offset)
        offset += s.n_vertices
    return SurfaceMesh(np.concatenate(verts), np.concatenate(faces))


def noisy_sphere(
    radius: float = 1.0,
    *,
    voxel_size: float = 0.08,
    noise: float = 0.25,
    seed: int = 0,
) -> SurfaceMesh:
    """A jagged marching-cubes surface of a noisy voxelised ball, like a raw segmentation mesh.

    A binary ball of ``radius`` is sampled on a grid of ``voxel_size``; each boundary voxel flips with
    probability ``noise`` (deterministic for a given ``seed``), and marching cubes at level 0.5 on the
    binary volume gives the staircase surface segmentation pipelines produce.
    """
    from skimage.measure import marching_cubes

    rng = np.random.default_rng(seed)
    n = int(np.ceil(2 * radius / voxel_size)) + 6
    ax = (np.arange(n) - (n - 1) / 2) * voxel_size
    x, y, z = np.meshgrid(ax, ax, ax, indexing="ij")
    r = np.sqrt(x * x + y * y + z * z)
    volume = (r <= radius).astype(np.float32)
    shell = np.abs(r - radius) < voxel_size
    flips = shell & (rng.random(volume.shape) < noise)
    volume[flips] = 1.0 - volume[flips]
    volume[[0, -1], :, :] = 0
    volume[:, [0, -1], :] = 0
    volume[:, :, [0, -1]] = 0
    verts, faces, _normals, _values = marching_cubes(volume, level=0.5, spacing=(voxel_size,) * 3)
    verts -= (n - 1) / 2 * voxel_size
    # marching_cubes orients normals toward increasing values (inward here): flip to outward
    return SurfaceMesh(verts, faces[:, ::-1])


#: the labels of :func:`spine`: label → name (1 and 2 enclose volumes; 3 marks the membrane)
SPINE_LABELS = {1: "cytosol", 2: "ER", 3: "PSD"}


def _capsule(p: np.ndarray, a, b, r: float) -> np.ndarray:
    """Signed distance to the capsule of radius ``r`` around segment ``a``–``b`` (negative inside)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    ab = b - a
    t = np.clip(((p - a) @ ab) / float(ab @ ab), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[..., None] * ab), axis=-1) - r


def _ellipsoid_sdf(p: np.ndarray, c, axes) -> np.ndarray:
    """An approximate signed distance to an ellipsoid (exact on the axes; good enough for voxels)."""
    q = (p - np.asarray(c, float)) / np.asarray(axes, float)
    k = np.linalg.norm(q, axis=-1)
    return (k - 1.0) * float(np.min(axes))


def _smooth_union(d1: np.ndarray, d2: np.ndarray, k: float) -> np.ndarray:
    """Polynomial smooth minimum: the union of two shapes with a fillet of size ``k``."""
    h = np.clip(0.5 + 0.5 * (d2 - d1) / k, 0.0, 1.0)
    return d2 * (1 - h) + d1 * h - k * h * (1 - h)


def spine(
    *,
    voxel_size: float = 8.0,
    size: float = 1.0,
    noise: float = 0.1,
    seed: int = 0,
):
    """A segmentation-like label volume of a dendritic spine, made by code (8 nm voxels by default).

    A dendritic shaft (a slightly wavy tube along x with rounded ends) carries a mushroom spine: a thin
    neck along +z and a wide head with a filleted junction. The head's top carries a postsynaptic
    density (PSD) as a layer two to three voxels thick just inside the membrane. Inside runs the endoplasmic
    reticulum: a tube along the shaft and a branch up the neck ending in a flattened swelling in the
    head's base, like a spine apparatus.

    Labels (:data:`SPINE_LABELS`): 0 outside, 1 cytosol, 2 ER lumen, 3 PSD (voxels of the cytosol
    at the membrane; a *marker* label, see :mod:`cellmesh.labelvolume`). Lengths are in nm; the
    volume's frame has voxel ``(i, j, k)`` centred at ``(i, j, k) * voxel_size``.

    Segmentation noise, as a threshold on a noisy image gives (deterministic for ``seed``): a smooth
    random field (correlation about two voxels, standard deviation ``noise`` x 4 voxels; half that on
    the ER) moves the membranes in and out before thresholding, and a dozen small clusters of voxels
    float outside the cell (debris that repair drops). Marching cubes on the labels gives jagged
    voxel surfaces. At ``noise=0.15`` the field already opens a few tunnels through the plasma
    membrane (handles; genus 3 with seed 0). ``size`` scales every length (0.5 halves the geometry, so there are 8 times
    fewer voxels at the same voxel size); keep the ER tube (radius 30 nm x ``size``) at least 2.5
    voxels wide.

    Returns
    -------
    LabelVolume
        ``labels`` (uint8), ``voxel_size`` (nm), ``unit="nm"``, ``names={1: "cytosol", 2: "ER"}``,
        ``markers={3: "PSD"}``.
    """
    from .labelvolume import LabelVolume

    s = float(size)
    vs = float(voxel_size)
    # geometry in nm: shaft radius and half length, neck, head (semi-axes), ER
    r_shaft, half_len = 260.0 * s, 560.0 * s
    r_neck, neck_top = 75.0 * s, 600.0 * s
    head_c, head_ax = np.array([0.0, 0.0, 790.0 * s]), np.array([280.0, 280.0, 210.0]) * s
    lo = np.array([-half_len - 3 * vs, -head_ax[0] - 4 * vs, -r_shaft - 4 * vs])
    hi = np.array([half_len + 3 * vs, head_ax[0] + 4 * vs, head_c[2] + head_ax[2] + 4 * vs])
    n = np.ceil((hi - lo) / vs).astype(int) + 1
    # voxel (i, j, k) sits at index * vs: the geometry's origin is shifted into the positive octant
    origin = -lo
    grid = np.stack(np.meshgrid(*[np.arange(k) * vs for k in n], indexing="ij"), axis=-1) - origin

    x = grid[..., 0]
    wobble = 1.0 + 0.06 * np.sin(2 * np.pi * x / (700.0 * s))  # a shaft that is not a perfect cylinder
    # rounded ends (a capsule): the remesher keeps sharp creases poorly (see /work/notes/repro/spine_vs12_*)
    d_shaft = _capsule(grid, (-half_len + r_shaft, 0, 0), (half_len - r_shaft, 0, 0), 0.0) - r_shaft * wobble
    d_neck = _capsule(grid, (0, 0, 0), (0, 0, neck_top), r_neck)
    d_head = _ellipsoid_sdf(grid, head_c, head_ax)
    d_pm = _smooth_union(_smooth_union(d_shaft, d_neck, 60.0 * s), d_head, 50.0 * s)

    r_er, r_branch = 30.0 * s, 26.0 * s
    er_z = -40.0 * s
    sa_c, sa_ax = head_c - np.array([0, 0, 110.0 * s]), np.array([115.0, 115.0, 55.0]) * s
    d_tube = _capsule(grid, (-half_len + 120 * s, 0, er_z), (half_len - 120 * s, 0, er_z), r_er)
    d_branch = _capsule(grid, (0, 0, er_z), sa_c, r_branch)
    d_sa = _ellipsoid_sdf(grid, sa_c, sa_ax)
    d_er = _smooth_union(_smooth_union(d_tube, d_branch, 25.0 * s), d_sa, 25.0 * s)

    rng = np.random.default_rng(seed)
    if noise > 0:
        # a threshold on a noisy image: a smooth random field (correlation ~2 voxels, amplitude
        # ``noise`` x 4 voxels) moves the membranes in and out, then debris
        from scipy.ndimage import gaussian_filter

        field = gaussian_filter(rng.standard_normal(d_pm.shape), 2.0)
        field *= 4.0 * vs * noise / max(float(field.std()), 1e-12)
        d_pm = d_pm + field
        d_er = d_er + 0.5 * field
    inside_pm = d_pm <= 0
    inside_er = d_er <= 0
    if noise > 0:
        # debris: a few floating voxel clusters outside the cell, as thresholding leaves them
        out_idx = np.argwhere((d_pm > 6 * vs) & (d_pm < 10 * vs))
        for i, j, k in out_idx[rng.choice(len(out_idx), size=min(12, len(out_idx)), replace=False)]:
            inside_pm[i:i + 2, j:j + 2, k:k + 1] = True
    labels = np.zeros(n, dtype=np.uint8)
    labels[inside_pm] = 1
    labels[inside_er & inside_pm & (d_pm < -2 * vs)] = 2
    # PSD: the cytosol voxels within two voxels of the membrane on the head's top (a disc 35° around +z)
    rel = grid - head_c
    cos_top = rel[..., 2] / np.maximum(np.linalg.norm(rel, axis=-1), 1e-12)
    psd = (labels == 1) & (d_pm > -2.5 * vs) & (cos_top > np.cos(np.radians(35.0)))
    labels[psd] = 3
    return LabelVolume(labels, (vs, vs, vs), "nm", {1: "cytosol", 2: "ER"}, {3: "PSD"})
