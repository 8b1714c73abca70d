"""Per-vertex curvature of surface meshes (GAMer 2's "Estimating Membrane Curvatures").

Two estimators, both in the Rust core with the GIL released, deterministic for any thread count:

``"mdsb"`` (default)
    Meyer–Desbrun–Schröder–Barr: mean curvature from the cotangent Laplace–Beltrami operator with
    mixed Voronoi areas, Gaussian curvature from the angle defect (so that
    ``sum(gaussian * area) == 2πχ`` on a closed mesh), ``k1, k2 = H ± sqrt(max(H² − K, 0))`` and
    principal directions from a curvature tensor fitted to the normal curvatures along the edges.
    Boundary vertices, where the one-ring is open, take the jet estimate.
``"jets"``
    Cazals–Pouget jet fitting: a least-squares height polynomial of ``degree`` 2–4 through the
    vertex in its tangent frame, over ``rings`` rings (default 2) or a ``radius``; principal
    curvatures and directions are those of the fitted surface at the vertex.

MDSB's integrals are exact, but its pointwise values follow the triangulation (they do not converge
on irregular meshes); jets are the robust choice on noisy or irregular meshes.

Conventions: units are 1/length of the mesh (Gaussian curvature 1/length²). Normals point outward
(faces counter-clockwise seen from outside). With ``sign="convex-positive"`` (the default) a
sphere of radius ``r`` has ``k1 = k2 = mean = 1/r``; ``sign="convex-negative"`` is the GAMer 2
paper's convention (``k1``, ``k2``, ``mean`` negated, ``k1 >= k2`` kept). Values are always
finite: a vertex without a usable neighbourhood is flagged and gets its neighbours' average.

Example::

    c = cellmesh.curvature(mesh, method="jets", rings=2)
    c.mean, c.gaussian, c.k1, c.k2           # (n,) float64
    c.dir1, c.dir2                          # (n, 3) unit principal directions
    c.is_boundary, c.is_filled              # (n,) bool views of c.flags
    spots = cellmesh.umbilics(mesh)         # [Umbilic(vertex, position, ...), ...]

``cellmesh.curvature`` is the function; this module's other names are imported with
``from cellmesh.curvature import FLAG_BOUNDARY, transfer_vertex_values``. Figures are in
:mod:`cellmesh.figures`, vertex-function exports in :mod:`cellmesh.export.vertex_function`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import _core
from .conditioning import _report
from .exceptions import InvalidArgumentError
from .mesh import SurfaceMesh

__all__ = [
    "curvature",
    "umbilics",
    "Curvature",
    "CurvatureReport",
    "Umbilic",
    "transfer_vertex_values",
    "FLAG_BOUNDARY",
    "FLAG_DEGENERATE",
    "FLAG_NONMANIFOLD",
    "FLAG_UNREFERENCED",
    "FLAG_REDUCED_DEGREE",
    "FLAG_FILLED",
    "FIELDS",
]

#: On an open boundary (one-sided estimate; MDSB takes the jet there).
FLAG_BOUNDARY = 1
#: No usable neighbourhood (zero area, a collapsed face, too few points): values filled.
FLAG_DEGENERATE = 2
#: Non-manifold vertex: values filled.
FLAG_NONMANIFOLD = 4
#: No face uses the vertex: every field is 0.
FLAG_UNREFERENCED = 8
#: The jet was fitted with a lower degree than asked.
FLAG_REDUCED_DEGREE = 16
#: The values are an average of neighbours' values, not an estimate at the vertex.
FLAG_FILLED = 32

#: Scalar fields and their units (``L`` is the mesh's length unit).
FIELDS: dict[str, str] = {"mean": "1/L", "gaussian": "1/L^2", "k1": "1/L", "k2": "1/L"}

_METHODS = ("mdsb", "jets")
_SIGNS = ("convex-positive", "convex-negative")


@dataclass(frozen=True)
class CurvatureReport:
    """What :func:`curvature` did (counts over the vertices, integrals, ranges).

    ``total_gaussian_curvature`` is ``sum(gaussian * area)``; ``total_angle_defect`` is the sum of
    the discrete angle defects (``2πχ`` exactly for a closed mesh); for MDSB without smoothing and
    flagged vertices the two agree to rounding (discrete Gauss–Bonnet).
    """

    method: str
    sign: str
    degree: int
    smoothing_iterations: int
    n_vertices: int
    n_boundary_vertices: int
    n_degenerate_vertices: int
    n_nonmanifold_vertices: int
    n_unreferenced_vertices: int
    n_reduced_degree_vertices: int
    n_filled_vertices: int
    area: float
    total_gaussian_curvature: float
    total_angle_defect: float
    euler_characteristic: int
    mean_min: float
    mean_max: float
    gaussian_min: float
    gaussian_max: float


@dataclass(frozen=True, eq=False)
class Curvature:
    """Per-vertex curvature fields, one row per vertex of the mesh.

    Attributes
    ----------
    k1, k2 : ndarray, shape (n,), float64
        Principal curvatures, ``k1 >= k2`` (1/length).
    mean, gaussian : ndarray, shape (n,), float64
        ``(k1 + k2) / 2`` (1/length) and ``k1 * k2`` (1/length²).
    dir1, dir2 : ndarray, shape (n, 3), float64
        Unit principal directions of ``k1`` and ``k2`` (lines: the sign is arbitrary),
        ``dir2 = normal × dir1``.
    normal : ndarray, shape (n, 3), float64
        Unit outward normal used by the estimate.
    area : ndarray, shape (n,), float64
        Mixed Voronoi area per vertex (sums to the surface area): integrate a field ``f`` as
        ``(f * area).sum()``.
    flags : ndarray, shape (n,), uint8
        Bit set of the ``FLAG_*`` constants of :mod:`cellmesh.curvature`.
    report : CurvatureReport
    units : str
        ``"1/length (mesh units); gaussian 1/length²"``.
    """

    k1: np.ndarray
    k2: np.ndarray
    mean: np.ndarray
    gaussian: np.ndarray
    dir1: np.ndarray
    dir2: np.ndarray
    normal: np.ndarray
    area: np.ndarray
    flags: np.ndarray
    report: CurvatureReport
    units: str = "1/length (mesh units); gaussian 1/length²"

    @property
    def method(self) -> str:
        return self.report.method

    @property
    def sign(self) -> str:
        return self.report.sign

    @property
    def is_boundary(self) -> np.ndarray:
        return (self.flags & FLAG_BOUNDARY) != 0

    @property
    def is_filled(self) -> np.ndarray:
        """Vertices whose values are neighbour averages (degenerate, non-manifold, unused)."""
        return (self.flags & FLAG_FILLED) != 0

    def field(self, name: str) -> np.ndarray:
        """One scalar field by name: ``"mean"``, ``"gaussian"``, ``"k1"`` or ``"k2"``."""
        if name not in FIELDS:
            raise InvalidArgumentError(f"unknown curvature field {name!r}; choose one of {', '.join(FIELDS)}")
        return getattr(self, name)

    def point_data(self) -> dict[str, np.ndarray]:
        """Every field as ``{name: array}`` for a VTK/meshio writer."""
        return {name: getattr(self, name) for name in
                ("mean", "gaussian", "k1", "k2", "dir1", "dir2", "normal", "area", "flags")}


def _check(mesh: SurfaceMesh, method: str, sign: str | None = None) -> None:
    if not isinstance(mesh, SurfaceMesh):
        raise InvalidArgumentError(f"curvature needs a SurfaceMesh, got {type(mesh).__name__}")
    if method not in _METHODS:
        raise InvalidArgumentError(f"method must be 'mdsb' or 'jets', not {method!r}")
    if sign is not None and sign not in _SIGNS:
        raise InvalidArgumentError(f"sign must be 'convex-positive' or 'convex-negative', not {sign!r}")


def _count(value, name: str, low: int) -> int:
    if isinstance(value, bool) or int(value) != value or value < low:
        raise InvalidArgumentError(f"{name} must be an integer >= {low}, got {value!r}")
    return int(value)


def curvature(
    mesh: SurfaceMesh,
    *,
    method: str = "mdsb",
    rings: int = 2,
    radius: float | None = None,
    degree: int = 2,
    smoothing: int = 0,
    sign: str = "convex-positive",
) -> Curvature:
    """Estimate principal, mean and Gaussian curvature and principal directions per vertex.

    Parameters
    ----------
    mesh : SurfaceMesh
        Any triangle mesh; a closed, outward-oriented one gives signed values (see module doc).
    method : {"mdsb", "jets"}
        Estimator (default ``"mdsb"``).
    rings : int
        Jet neighbourhood: the vertices at most this many edges away (default 2). Used by
        ``"jets"`` and at MDSB's boundary vertices.
    radius : float, optional
        Jet neighbourhood as a radius in mesh units instead of rings (the vertices within this
        distance reachable through edges inside the ball, plus the one-ring).
    degree : int
        Jet degree, 2 to 4 (default 2).
    smoothing : int
        Rounds of area-weighted averaging of the fields over each vertex's one-ring (default 0;
        with smoothing the Gauss–Bonnet sum no longer holds exactly).
    sign : {"convex-positive", "convex-negative"}
        Sign convention (default ``"convex-positive"``; GAMer 2 uses ``"convex-negative"``).

    Raises
    ------
    InvalidArgumentError
        Unknown method or sign, degree outside 2–4, rings < 1, radius not a positive length.
    InvalidMeshError
        Non-finite vertex coordinates.
    """
    _check(mesh, method, sign)
    if radius is not None and not (np.isfinite(radius) and radius > 0):
        raise InvalidArgumentError(f"radius must be a positive length, got {radius!r}")
    d = _core.curvature(
        mesh.vertices, mesh.faces, mesh.markers, method=method, degree=_count(degree, "degree", 0),
        rings=_count(rings, "rings", 1), radius=None if radius is None else float(radius),
        smoothing=_count(smoothing, "smoothing", 0), sign=sign,
    )
    report = _report(CurvatureReport, d["report"])
    return Curvature(d["k1"], d["k2"], d["mean"], d["gaussian"], d["dir1"], d["dir2"], d["normal"],
                     d["area"], d["flags"], report)


@dataclass(frozen=True)
class Umbilic:
    """An umbilic found by :func:`umbilics`.

    ``index`` is the turning of the ``dir1`` line field around the vertex in units of a full
    turn: ±1/2 at a generic umbilic. ``relative_anisotropy`` is ``(k1 − k2) / (|k1| + |k2|)``.
    """

    vertex: int
    position: np.ndarray
    relative_anisotropy: float
    index: float


def umbilics(
    mesh: SurfaceMesh,
    *,
    method: str = "jets",
    rings: int = 2,
    radius: float | None = None,
    degree: int = 2,
    smoothing: int = 0,
    max_relative_anisotropy: float = 0.1,
    index_rings: int = 2,
    min_separation: float | None = None,
) -> list[Umbilic]:
    """Find isolated umbilics (points where ``k1 == k2``), best first.

    A vertex is a candidate when its relative anisotropy ``(k1 − k2) / (|k1| + |k2|)`` is at most
    ``max_relative_anisotropy`` and a local minimum over its one-ring; it is kept when the
    principal direction field turns by half a turn (index ±1/2) around the boundary of its
    ``index_rings``-ring; candidates within ``min_separation`` (default 4 mean edge lengths) of a
    better one are merged. Curvature options are those of :func:`curvature` (default jets).
    On a triaxial ellipsoid this returns the four analytic umbilics.
    """
    _check(mesh, method)
    if not (np.isfinite(max_relative_anisotropy) and max_relative_anisotropy >= 0):
        raise InvalidArgumentError(f"max_relative_anisotropy must be >= 0, got {max_relative_anisotropy!r}")
    out = _core.umbilics(
        mesh.vertices, mesh.faces, mesh.markers, method=method, degree=_count(degree, "degree", 0),
        rings=_count(rings, "rings", 1), radius=None if radius is None else float(radius),
        smoothing=_count(smoothing, "smoothing", 0), max_relative_anisotropy=float(max_relative_anisotropy),
        index_rings=_count(index_rings, "index_rings", 1),
        min_separation=None if min_separation is None else float(min_separation),
    )
    return [Umbilic(int(u["vertex"]), np.asarray(u["position"], dtype=np.float64), float(u["relative_anisotropy"]),
                    float(u["index"])) for u in out]


def transfer_vertex_values(
    source_vertices: np.ndarray,
    values: np.ndarray,
    target_vertices: np.ndarray,
    *,
    fill: float = 0.0,
    tolerance: float | None = None,
) -> np.ndarray:
    """Carry per-vertex values to another mesh's vertices that coincide with source vertices.

    Typical use: mean curvature computed on a surface, moved to the vertices of the tet mesh
    built from it (TetGen keeps the surface vertices). A target vertex takes the value of the
    nearest source vertex when it lies within ``tolerance`` (default ``1e-9`` × the source's
    bounding-box diagonal), else ``fill`` (interior vertices). ``values`` may be (n,) or (n, k).
    """
    from scipy.spatial import cKDTree

    src = np.asarray(source_vertices, dtype=np.float64)
    vals = np.asarray(values)
    if len(vals) != len(src):
        raise InvalidArgumentError(f"{len(vals)} values for {len(src)} source vertices: give one per vertex")
    tgt = np.asarray(target_vertices, dtype=np.float64)
    if tolerance is None:
        diag = float(np.linalg.norm(np.ptp(src, axis=0))) if len(src) else 0.0
        tolerance = 1e-9 * max(diag, 1e-300)
    out = np.full((len(tgt),) + vals.shape[1:], fill, dtype=np.float64)
    if len(src) == 0 or len(tgt) == 0:
        return out
    dist, idx = cKDTree(src).query(tgt, k=1)
    hit = dist <= tolerance
    out[hit] = vals[idx[hit]]
    return out
