"""cellmesh: segmentation meshes of cells → watertight, well-shaped, boundary-marked FEM meshes.

Quick tour::

    import cellmesh
    mesh = cellmesh.read("cell.obj")          # SurfaceMesh: vertices, faces, markers, marker_table
    report = cellmesh.info(mesh)              # MeshInfo: counts, defects, Betti numbers, quality
    print(report.betti, report.angle_min_deg, report.n_self_intersecting_faces)
    cellmesh.write(mesh, "cell.ply")          # markers kept; atomic write

The heavy lifting is in a Rust core (``cellmesh._core``, private); this package is the API.
"""

from __future__ import annotations

from . import _core, datasets, select
from .algorithms import (
    MeshInfo,
    TetQuality,
    ValidationResult,
    face_angles,
    face_radius_ratios,
    info,
    self_intersecting_faces,
    self_intersecting_pairs,
    SurfaceDistance,
    hausdorff_distance,
    surface_distance,
    tet_quality,
    validate,
    weld,
)
from .curvature import Curvature, CurvatureReport, Umbilic, umbilics
from .curvature import curvature  # binds cellmesh.curvature to the function (the module stays importable)
from .conditioning import Conditioned, condition, decimate, orient, fill_holes, flip_edges, refine, smooth, smooth_normals
from .exceptions import (
    CellmeshError,
    InvalidArgumentError,
    InvalidMeshError,
    MeshFileNotFoundError,
    MeshIOError,
    MeshParseError,
    MissingDependencyError,
    UnsupportedFormatError,
    VerificationError,
)
from .io import read, write
from .job import JobResult, mesh_job
from .pipeline import PipelineReport
from .remeshing import RemeshReport, remesh
from .repairing import IntersectionRemovalReport, RepairReport, remove_self_intersections, repair
from .mesh import Marker, MarkerTable, SurfaceMesh, TetMesh
from .marking import MarkReport, RegionStats, mark, marker_regions
from .export import export as export_tetmesh, export_surface
from .export.vertex_function import export_vertex_function
from .tetmesh import TetOptReport, TetReport, apply_face_groups, optimize_tets, tetmesh  # binds cellmesh.tetmesh to the function
from .verification import Check, Verification, verify
from .sheets import OpenSheet, find_open_sheets

__version__: str = _core.__version__

__all__ = [
    "__version__",
    "SurfaceMesh",
    "TetMesh",
    "Marker",
    "MarkerTable",
    "read",
    "write",
    "info",
    "validate",
    "weld",
    "MeshInfo",
    "ValidationResult",
    "face_angles",
    "face_radius_ratios",
    "self_intersecting_faces",
    "self_intersecting_pairs",
    "tet_quality",
    "surface_distance",
    "hausdorff_distance",
    "SurfaceDistance",
    "verify",
    "Verification",
    "Check",
    "TetQuality",
    "tetmesh",
    "TetReport",
    "optimize_tets",
    "TetOptReport",
    "apply_face_groups",
    "export_tetmesh",
    "export_surface",
    "export_vertex_function",
    "curvature",
    "umbilics",
    "Curvature",
    "CurvatureReport",
    "Umbilic",
    "datasets",
    "mesh_job",
    "JobResult",
    "select",
    "mark",
    "MarkReport",
    "RegionStats",
    "marker_regions",
    "find_open_sheets",
    "OpenSheet",
    "Conditioned",
    "refine",
    "fill_holes",
    "flip_edges",
    "smooth",
    "smooth_normals",
    "decimate",
    "condition",
    "repair",
    "remesh",
    "remove_self_intersections",
    "RepairReport",
    "RemeshReport",
    "IntersectionRemovalReport",
    "PipelineReport",
    "orient",
    "CellmeshError",
    "MeshIOError",
    "MeshFileNotFoundError",
    "MeshParseError",
    "UnsupportedFormatError",
    "InvalidMeshError",
    "InvalidArgumentError",
    "MissingDependencyError",
    "VerificationError",
]
