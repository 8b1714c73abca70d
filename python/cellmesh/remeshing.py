"""Isotropic and curvature-adaptive remeshing with a bounded deviation and a minimum-angle pass.

:func:`remesh` rebuilds the triangulation of an oriented 2-manifold with edges near a target length
(split, collapse with the link condition, valence flips, tangential relaxation, projection back onto
the input surface), keeps marker boundaries and open boundaries (and the rims it would round off
beyond the tolerance, and optionally all sharp creases) as constrained curves, keeps the two-sided
distance to the input within ``tolerance``, and finally raises the smallest angles with local
operations that stay inside the tolerance (Hu et al. 2017)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import _core
from .conditioning import Conditioned, _report
from .mesh import SurfaceMesh

__all__ = ["RemeshReport", "remesh"]


@dataclass(frozen=True)
class RemeshReport:
    """What :func:`remesh` did and measured.

    Counts of local operations (``n_splits``, ``n_collapses``, ``n_flips``, ``n_relocations``) and of
    refused ones (``skipped_*``: a collapse would change the topology or fold a face, ...); quality
    before and after (degrees); ``max_deviation`` (sampled two-sided distance to the input) and the
    ``tolerance`` it must respect; ``volume_change`` (relative, closed components);
    ``exempt_corners``: output vertices at corners of constrained curves sharper than ``min_angle``
    in the input (their angles are exempt from the bar).
    """

    target_edge_length: float
    tolerance: float
    iterations: int
    n_splits: int
    n_collapses: int
    n_flips: int
    n_relocations: int
    skipped_collapses_topology: int
    skipped_collapses_geometry: int
    skipped_flips_geometry: int
    skipped_relaxations: int
    skipped_angle_faces: int
    repair_rounds: int
    min_angle_before: float
    angle_std_before: float
    min_angle_after: float
    angle_std_after: float
    max_deviation: float
    volume_change: float
    n_constrained_edges: int
    exempt_corners: list
    n_faces_below_min_angle: int
    n_self_intersecting_pairs: int
    n_pinned: int = 0
    max_deviation_input_to_output: float = 0.0
    max_deviation_output_to_input: float = 0.0
    #: whether ``max_deviation`` is within ``tolerance``
    tolerance_met: bool = True
    #: where the largest deviation was measured (x, y, z)
    max_deviation_at: tuple = (0.0, 0.0, 0.0)
    #: output faces, and input samples, farther than 0.97 of ``tolerance`` from the other surface
    #: (runs aim below that margin: an independent, denser check measures up to ~2% more)
    n_output_faces_over_tolerance: int = 0
    n_input_samples_over_tolerance: int = 0
    #: shortest edge the remesher creates (target / 8)
    min_edge_length_floor: float = 0.0
    #: face budget of the run (8x the larger of input and target-implied counts)
    max_faces: int = 0
    #: whether the face budget stopped refinement
    face_cap_reached: bool = False
    #: faces cut out / filled in by the last-resort self-intersection removal
    untangled_faces_removed: int = 0
    untangled_faces_added: int = 0
    #: wall time per step, seconds ({step: seconds}, in run order; ignored by ==)
    seconds: dict = field(default_factory=dict, compare=False)
    #: thin faces of that refill that its local smoothing raised above ``min_angle``
    untangled_faces_shaped: int = 0
    #: collapses that removed two opposite valence 5-7 pairs meeting across an edge
    n_valence_collapses: int = 0
    #: input faces (and their area) given to a neighbouring marker region as slivers narrower
    #: than ``min_marker_width`` x L
    marker_faces_relabelled: int = 0
    marker_area_relabelled: float = 0.0
    #: every run made, in order (target_edge_length, feature_angle, n_faces, max_deviation,
    #: n_self_intersecting_pairs, n_faces_below_min_angle, angle_std, repair_rounds, kept)
    attempts: list = field(default_factory=list)
    #: output face pairs that lay in one plane within rounding (floating-point intersection tests
    #: decide those at random) and the vertices moved off it by a millionth of an edge
    coplanar_pairs_separated: int = 0
    coplanar_vertices_moved: int = 0
    #: input edges kept as constrained curves from the first run on (no ``feature_angle`` given):
    #: rims of a clean input that the output would round off by more than ``tolerance``
    rim_crease_edges: int = 0
    marker_regions_before: dict = field(default_factory=dict)  #: {id: RegionStats} of the input
    marker_regions_after: dict = field(default_factory=dict)  #: {id: RegionStats} of the output

    @property
    def exempt_vertices(self) -> np.ndarray:
        """``exempt_corners`` as an int64 array (for :func:`cellmesh.verify`)."""
        return np.asarray(self.exempt_corners, dtype=np.int64)


def remesh(
    mesh: SurfaceMesh,
    *,
    target_edge_length: float | None = None,
    adaptive: bool = False,
    tolerance: float | None = None,
    iterations: int | None = None,
    min_angle: float | None = None,
    feature_angle: float | None = None,
    adaptive_min_ratio: float | None = None,
    smoothing_iterations: int | None = None,
    repair_rounds: int | None = None,
    min_marker_width: float | None = None,
) -> Conditioned:
    """Remesh a surface with edges near ``target_edge_length`` within ``tolerance`` of it.

    Parameters
    ----------
    target_edge_length : float, optional
        Target edge length L (default: the input's mean edge length; with the default, a run that
        misses the tolerance, or an isotropic output of at most 50k faces whose angle standard
        deviation exceeds 6°, is repeated with a shorter L and the best run is kept; a kept
        isotropic run whose angles still spread more than 6° on a surface whose thin parts hold the
        length below 0.9 L on more than half of its area, such as a neuron of thin neurites, is
        repeated once at the length those parts ask for on 95% of the area, so that little of the
        mesh is graded, unless that length would take more than 2M faces); in adaptive mode the
        length on flat parts. With any L, a kept run whose self-intersections the last resort
        cannot remove is repeated at 0.95, then 0.9 of its length. The report's
        ``target_edge_length`` is the length of the kept run, its ``repair_rounds`` that run's.
    adaptive : bool
        Shrink edges where the surface bends so the chord error stays below a quarter of the tolerance
        (down to ``adaptive_min_ratio`` × L, default 0.2).
    tolerance : float, optional
        Largest two-sided distance to the input, in mesh units (default 0.5% of the bounding-box diagonal).
    iterations, smoothing_iterations, repair_rounds : int, optional
        Main split/collapse/flip/relax rounds (default 10, or 8 for an input of more than 500k faces),
        relaxation-only rounds (default 8), local refinement rounds where the deviation or a
        self-intersection needs it (default 8).
    min_angle : float, optional
        Target of the final angle pass, degrees (default 30).
    feature_angle : float, optional
        Edges whose faces' normals differ by more than this (degrees) are kept as sharp creases
        (default: none, except the rims of a clean input that a smooth output at L would round off
        by more than the tolerance, such as the 90° rim of a spine's cut base: chains of edges
        sharper than 60° that stand out of the local surface by more than 0.6 × tolerance, kept
        from the first run on and counted in the report's ``rim_crease_edges``; none when such
        chains are under half of the input's sharp edges, as on raw or contour-tiled meshes. Marker
        boundaries and open boundaries are always kept). A given angle replaces the prediction.
    min_marker_width : float, optional
        Parts of marker regions narrower than this times L (slivers, specks and spurs of a voxel
        labelling, which no mesh at length L follows with well-shaped faces) take the marker of their
        neighbours before remeshing (default 0.5; 0 keeps every region as it is). No marker id is ever
        lost; ``marker_faces_relabelled`` / ``marker_area_relabelled`` in the report say what moved.

    Needs an oriented, edge- and vertex-manifold mesh (run :func:`cellmesh.repair` first).
    """
    v, f, m, d = _core.remesh(
        mesh.vertices, mesh.faces, mesh.markers,
        target_edge_length=target_edge_length, adaptive=adaptive, tolerance=tolerance, iterations=iterations,
        min_angle=min_angle, feature_angle=feature_angle, adaptive_min_ratio=adaptive_min_ratio,
        smoothing_iterations=smoothing_iterations, repair_rounds=repair_rounds,
        min_marker_width=min_marker_width,
    )
    result = SurfaceMesh._trusted(v, f, m, mesh.marker_table.copy())
    return Conditioned(result, _report(RemeshReport, d, mesh, result))
