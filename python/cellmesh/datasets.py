"""Meshes made by code: analytic shapes for tests and a segmentation-like demo input.

Nothing here downloads data.
"""

from __future__ import annotations

import numpy as np

from . import _core
from .mesh import SurfaceMesh

__all__ = ["icosphere", "torus", "ellipsoid", "noisy_sphere"]


def icosphere(radius: float = 1.0, subdivisions: int = 3) -> SurfaceMesh:
    """Icosphere: ``10*4**k + 2`` vertices on the sphere of ``radius``, ``20*4**k`` faces."""
    v, f = _core.icosphere(float(radius), int(subdivisions))
    return SurfaceMesh(v, f)


def torus(major: float = 2.0, minor: float = 0.5, n_major: int = 48, n_minor: int = 16) -> SurfaceMesh:
    """Torus around the z axis sampled on an ``n_major x n_minor`` grid (genus 1)."""
    v, f = _core.torus(float(major), float(minor), int(n_major), int(n_minor))
    return SurfaceMesh(v, f)


def ellipsoid(a: float = 3.0, b: float = 2.0, c: float = 1.0, subdivisions: int = 4) -> SurfaceMesh:
    """Ellipsoid ``x²/a² + y²/b² + z²/c² = 1``: the unit icosphere scaled by ``(a, b, c)``."""
    v, f = _core.icosphere(1.0, int(subdivisions))
    return SurfaceMesh(v * np.array([a, b, c], dtype=np.float64), f)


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
