"""Analysis and quality metrics of meshes (the numbers behind ``cellmesh info``).

All heavy work runs in the Rust core with the GIL released.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from . import _core
from .mesh import SurfaceMesh, TetMesh

__all__ = [
    "MeshInfo",
    "info",
    "validate",
    "ValidationResult",
    "face_angles",
    "face_radius_ratios",
    "self_intersecting_faces",
    "self_intersecting_pairs",
    "TetQuality",
    "tet_quality",
    "weld",
    "SurfaceDistance",
    "surface_distance",
    "hausdorff_distance",
]


@dataclass(frozen=True)
class MeshInfo:
    """What :func:`info` finds. Counts are of the mesh after exact welding (unless ``weld=False``).

    Attributes (selection)
    ----------------------
    n_vertices, n_faces, n_edges : int
        Welded vertices (every vertex, also unused ones), triangles, unique undirected edges.
    n_boundary_edges, n_nonmanifold_edges, n_nonmanifold_vertices : int
        Edges with one face; edges with more than two; vertices with more than one fan of faces.
    n_components : int
        Vertex-connected components of the faces.
    euler_characteristic : int
        ``V - E + F`` of the surface the faces form (``V`` counts the vertices faces use; unused
        vertices are in ``n_unreferenced_vertices``).
    betti : list[int] | None
        ``[b0, b1, b2]`` for an orientable 2-manifold (with or without boundary), else ``None`` and
        ``betti_reason`` says why.
    volume : float | None
        Sum of ``|enclosed volume|`` of each closed component after orienting it; ``None`` when no
        component is closed.
    angle_*_deg : float
        Triangle angle statistics in degrees; ``angle_histogram`` counts per 10° bin (by default).
    radius_ratio_min, radius_ratio_mean : float
        Triangle radius ratio ``2r/R`` (1 is equilateral).
    markers : dict[int, int]
        Face count per marker id; ``marker_names`` names some ids.
    """

    n_vertices: int
    n_vertices_before_weld: int
    n_faces: int
    n_edges: int
    n_boundary_edges: int
    n_boundary_loops: int
    n_nonmanifold_edges: int
    n_nonmanifold_vertices: int
    n_unreferenced_vertices: int
    n_nonfinite_vertices: int
    n_degenerate_faces: int
    n_zero_area_faces: int
    n_duplicate_faces: int
    n_inconsistently_oriented_edges: int
    is_orientable: bool
    is_closed_oriented_manifold: bool
    n_components: int
    n_closed_components: int
    euler_characteristic: int
    betti: list[int] | None
    betti_reason: str | None
    area: float
    volume: float | None
    component_volumes: list[float]
    n_self_intersecting_faces: int | None
    angle_min_deg: float
    angle_max_deg: float
    angle_mean_deg: float
    angle_std_deg: float
    angle_histogram: list[int]
    radius_ratio_min: float
    radius_ratio_mean: float
    edge_length: dict[str, float]
    markers: dict[int, int]
    marker_names: dict[int, str]
    self_intersecting_faces: np.ndarray | None = field(default=None, repr=False, compare=False)
    nonmanifold_vertices: np.ndarray | None = field(default=None, repr=False, compare=False)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict (NaN becomes ``None``; marker ids become string keys)."""
        d = asdict(self)
        d.pop("self_intersecting_faces")
        d.pop("nonmanifold_vertices")
        d["markers"] = {str(k): v for k, v in self.markers.items()}
        d["marker_names"] = {str(k): v for k, v in self.marker_names.items()}

        def clean(x):
            if isinstance(x, float) and not np.isfinite(x):
                return None
            if isinstance(x, dict):
                return {k: clean(v) for k, v in x.items()}
            if isinstance(x, list):
                return [clean(v) for v in x]
            return x

        return clean(d)


def info(
    mesh: SurfaceMesh,
    *,
    weld: bool = True,
    self_intersections: bool = True,
    histogram_bins: int = 18,
) -> MeshInfo:
    """Counts, defects, topology, quality and self-intersections of a surface mesh.

    Parameters
    ----------
    mesh : SurfaceMesh
    weld : bool
        Merge vertices with identical coordinates first (nothing else is compared).
    self_intersections : bool
        Find faces that intersect a non-adjacent face (exact predicates, BVH).
    histogram_bins : int
        Bins of the angle histogram over 0–180°.
    """
    d = _core.info(
        mesh.vertices,
        mesh.faces,
        mesh.markers,
        weld=weld,
        self_intersections=self_intersections,
        histogram_bins=histogram_bins,
    )
    d["markers"] = {int(k): int(v) for k, v in d["markers"].items()}
    d["marker_names"] = {m.id: m.name for m in mesh.marker_table}
    return MeshInfo(**d)


@dataclass(frozen=True)
class ValidationResult:
    """Outcome of :func:`validate`: ``ok`` and one plain-words line per problem found."""

    ok: bool
    problems: list[str]
    info: MeshInfo

    def __bool__(self) -> bool:
        return self.ok


def validate(mesh: SurfaceMesh, *, require_closed: bool = True) -> ValidationResult:
    """Check a mesh for everything that stops FEM meshing.

    NaN/inf coordinates, faces that repeat a vertex, zero-area and duplicate faces, boundary edges
    (when ``require_closed``), non-manifold edges and vertices, inconsistent orientation,
    non-orientable pieces, and self-intersections.
    """
    i = info(mesh)
    checks = [
        (i.n_nonfinite_vertices, "vertices with NaN or infinite coordinates"),
        (i.n_degenerate_faces, "faces that repeat a vertex"),
        (i.n_zero_area_faces, "faces of zero area"),
        (i.n_duplicate_faces, "duplicate faces"),
        (i.n_boundary_edges if require_closed else 0, f"boundary edges (in {i.n_boundary_loops} loops): the surface is not closed"),
        (i.n_nonmanifold_edges, "non-manifold edges (more than two faces)"),
        (i.n_nonmanifold_vertices, "non-manifold vertices (more than one fan of faces)"),
        (i.n_inconsistently_oriented_edges, "edges whose two faces are oriented inconsistently"),
        (i.n_self_intersecting_faces or 0, "self-intersecting faces"),
    ]
    problems = [f"{n} {what}" for n, what in checks if n]
    if not i.is_orientable:
        problems.append("the surface is not orientable")
    return ValidationResult(not problems, problems, i)


def face_angles(mesh: SurfaceMesh) -> np.ndarray:
    """Interior angles, shape (m, 3) float64 radians, at corners 0, 1, 2 (NaN for degenerate faces)."""
    return _core.face_angles(mesh.vertices, mesh.faces, mesh.markers)


def face_radius_ratios(mesh: SurfaceMesh) -> np.ndarray:
    """Radius ratio ``2r/R`` per face, shape (m,) float64 (1 equilateral, 0 degenerate)."""
    return _core.face_radius_ratios(mesh.vertices, mesh.faces, mesh.markers)


def self_intersecting_faces(mesh: SurfaceMesh) -> np.ndarray:
    """Ids of faces that intersect a non-adjacent face, ascending, shape (k,) uint32.

    The rules are MeshLab's (so counts agree with pymeshlab's selection), decided with exact
    predicates: two faces sharing an edge never count; faces sharing one vertex count when the
    mid-segment of one passes through the interior of the other; faces with the same three vertices
    count; faces sharing no vertex count when the closed triangles meet. Only faces whose bounding
    boxes overlap in their interiors are compared. Weld first (:func:`weld`) so that shared corners
    are recognised.
    """
    return _core.self_intersecting_faces(mesh.vertices, mesh.faces, mesh.markers)


def self_intersecting_pairs(mesh: SurfaceMesh) -> np.ndarray:
    """The intersecting face pairs behind :func:`self_intersecting_faces`, shape (k, 2) uint32,
    each row ``i < j``, rows sorted."""
    return _core.self_intersecting_pairs(mesh.vertices, mesh.faces, mesh.markers)


@dataclass(frozen=True)
class TetQuality:
    """Per-tet metrics of a :class:`TetMesh`.

    volumes : (k,) float64, signed (positive for positive orientation)
    radius_ratios : (k,) float64, ``3r/R`` (1 regular, 0 flat)
    dihedral_angles_deg : (k, 6) float64, at edges 01, 02, 03, 12, 13, 23
    """

    volumes: np.ndarray
    radius_ratios: np.ndarray
    dihedral_angles_deg: np.ndarray

    @property
    def min_dihedral_deg(self) -> float:
        return float(np.nanmin(self.dihedral_angles_deg)) if self.dihedral_angles_deg.size else float("nan")


def tet_quality(mesh: TetMesh) -> TetQuality:
    """Volumes, radius ratios and dihedral angles of every tet."""
    v, r, d = _core.tet_metrics(mesh.vertices, mesh.tets)
    return TetQuality(v, r, np.degrees(d))


def weld(mesh: SurfaceMesh) -> SurfaceMesh:
    """A copy of ``mesh`` with exactly coincident vertices merged (identical coordinates only)."""
    v, idx = _core.weld_exact(mesh.vertices)
    return SurfaceMesh._trusted(v, idx[mesh.faces], mesh.markers.copy(), mesh.marker_table.copy())


@dataclass(frozen=True)
class SurfaceDistance:
    """Sampled point-to-surface distances between two meshes, both ways (mesh length units).

    ``a_to_b_max`` is the largest distance from a sample of ``a`` (its vertices, face centroids and
    edge midpoints) to the triangles of ``b``; ``hausdorff`` is the larger of the two maxima;
    ``diagonal`` is the bounding-box diagonal of ``a``, so ``hausdorff / diagonal`` is the relative
    figure ``judge.py`` and the acceptance bar use.
    """

    a_to_b_max: float
    a_to_b_mean: float
    b_to_a_max: float
    b_to_a_mean: float
    diagonal: float

    @property
    def hausdorff(self) -> float:
        return max(self.a_to_b_max, self.b_to_a_max)

    @property
    def hausdorff_relative(self) -> float:
        return self.hausdorff / self.diagonal if self.diagonal > 0 else 0.0


def surface_distance(a: SurfaceMesh, b: SurfaceMesh) -> SurfaceDistance:
    """Distances between two surfaces, both ways (exact point–triangle distances through a BVH)."""
    d = _core.surface_distance(a.vertices, a.faces, a.markers, b.vertices, b.faces, b.markers)
    return SurfaceDistance(d["a_to_b"]["max"], d["a_to_b"]["mean"], d["b_to_a"]["max"], d["b_to_a"]["mean"],
                           bounding_box_diagonal(a))


def hausdorff_distance(a: SurfaceMesh, b: SurfaceMesh) -> tuple[float, float]:
    """The two one-sided maxima of :func:`surface_distance` (``a_to_b_max``, ``b_to_a_max``; the
    same values), without the means: most samples are bounded by a nearby face instead of searched,
    so it is several times faster on large meshes. Their larger one is the Hausdorff distance."""
    ab, ba = _core.hausdorff_distance(a.vertices, a.faces, a.markers, b.vertices, b.faces, b.markers)
    return float(ab), float(ba)


def bounding_box_diagonal(mesh: SurfaceMesh) -> float:
    """Diagonal of the bounding box of the vertices faces use (0 without faces)."""
    if mesh.n_faces == 0:
        return 0.0
    used = np.zeros(mesh.n_vertices, dtype=bool)
    used[mesh.faces.ravel()] = True
    pts = mesh.vertices[used]
    return float(np.linalg.norm(pts.max(0) - pts.min(0)))
