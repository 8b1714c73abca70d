"""Mesh conditioning: GAMer 2's algorithms (smoothing, normal smoothing, decimation, refinement)
and hole filling, each acting on the whole mesh unless a mask restricts it.

Every function takes a :class:`~cellmesh.SurfaceMesh` and keyword-only options and returns a
:class:`Conditioned` ``(mesh, report)`` pair: a new mesh (the input is never modified; markers and
the marker table are kept) and a typed report of what was done, including the local steps that
were skipped because they would have broken the mesh (a non-manifold edge, a folded or degenerate
face) and why. Results are deterministic: the same input and options give the same output for any
number of threads.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any, NamedTuple

import numpy as np

from . import _core
from .exceptions import InvalidArgumentError
from .mesh import SurfaceMesh

__all__ = [
    "Conditioned",
    "RefineReport",
    "FillHolesReport",
    "FlipReport",
    "SmoothReport",
    "refine",
    "fill_holes",
    "flip_edges",
    "smooth",
    "smooth_normals",
    "DecimateReport",
    "decimate",
    "condition",
    "OrientReport",
    "orient",
]


class Conditioned(NamedTuple):
    """``(mesh, report)``: unpack it or use the attributes."""

    mesh: SurfaceMesh
    report: Any


def _report(cls, d: dict, before: SurfaceMesh | None = None, after: SurfaceMesh | None = None):
    """``cls`` from the fields of ``d`` it has; with ``before``/``after`` meshes, also their
    marked regions (``marker_regions_before`` / ``marker_regions_after``) when ``cls`` has them."""
    names = {f.name for f in fields(cls)}
    if before is not None and after is not None and "marker_regions_before" in names:
        from .marking import marker_regions

        d = {**d, "marker_regions_before": marker_regions(before), "marker_regions_after": marker_regions(after)}
    return cls(**{k: v for k, v in d.items() if k in names})


def _wrap(mesh: SurfaceMesh, out, cls) -> Conditioned:
    v, f, m, d = out
    result = SurfaceMesh._trusted(v, f, m, mesh.marker_table.copy())
    return Conditioned(result, _report(cls, d, mesh, result))


def _mask(mask, n: int, what: str):
    if mask is None:
        return None
    a = np.asarray(mask)
    if a.dtype != bool:
        idx = a.astype(np.int64).ravel()
        if idx.size and (idx.min() < 0 or idx.max() >= n):
            raise InvalidArgumentError(f"{what}: indices must lie in 0..{n - 1}")
        b = np.zeros(n, dtype=bool)
        b[idx] = True
        return b
    if a.shape != (n,):
        raise InvalidArgumentError(f"{what} must be a boolean array of shape ({n},) or a list of indices, got shape {a.shape}")
    return np.ascontiguousarray(a)


@dataclass(frozen=True)
class RefineReport:
    """What :func:`refine` did."""

    faces_before: int
    faces_after: int
    vertices_added: int
    rounds: int
    longest_edge: float
    marker_regions_before: dict = field(default_factory=dict)  #: {id: RegionStats} of the input
    marker_regions_after: dict = field(default_factory=dict)  #: {id: RegionStats} of the output


def refine(
    mesh: SurfaceMesh,
    *,
    faces=None,
    max_edge_length: float | None = None,
    max_rounds: int = 16,
    placement: str = "butterfly",
    two_split: str = "best_diagonal",
) -> Conditioned:
    """Split faces 1→4 (a face mask or index list), or every edge longer than ``max_edge_length``.

    Neighbouring faces are closed conformingly (red–green), so a closed mesh stays closed. New
    vertices go on a smooth interpolating surface (``placement="butterfly"``, modified butterfly;
    boundary and marker-boundary edges use the 4-point curve rule) or at edge midpoints
    (``"midpoint"``, which keeps areas and volume exactly). New faces inherit their parent's marker.
    With neither ``faces`` nor ``max_edge_length``, every face is split.
    """
    out = _core.refine(
        mesh.vertices, mesh.faces, mesh.markers,
        faces_mask=_mask(faces, mesh.n_faces, "faces"),
        max_edge_length=max_edge_length, max_rounds=max_rounds,
        placement=placement, two_split=two_split,
    )
    return _wrap(mesh, out, RefineReport)


@dataclass(frozen=True)
class FillHolesReport:
    """What :func:`fill_holes` did. ``holes_skipped`` lists ``(n_edges, diameter, reason)``."""

    holes_found: int
    holes_filled: int
    faces_added: int
    vertices_added: int
    holes_skipped: list
    marker_regions_before: dict = field(default_factory=dict)  #: {id: RegionStats} of the input
    marker_regions_after: dict = field(default_factory=dict)  #: {id: RegionStats} of the output


def fill_holes(
    mesh: SurfaceMesh,
    *,
    max_loop_edges: int | None = None,
    max_hole_diameter: float | None = None,
    marker: int | None = 0,
    patch: str = "faired",
) -> Conditioned:
    """Close boundary loops with patches that blend into the surface.

    Each loop is triangulated (minimum dihedral angle, never duplicating an existing edge), refined
    to the surrounding edge length and faired (``patch="faired"``; or ``"refined"``,
    ``"triangulation"``). New faces get ``marker`` (``None``: the most common marker of the rim).
    Holes larger than ``max_loop_edges`` edges or ``max_hole_diameter`` are left and reported.
    """
    out = _core.fill_holes(
        mesh.vertices, mesh.faces, mesh.markers,
        max_loop_edges=max_loop_edges, max_hole_diameter=max_hole_diameter, marker=marker, patch=patch,
    )
    return _wrap(mesh, out, FillHolesReport)


@dataclass(frozen=True)
class FlipReport:
    """What :func:`flip_edges` did; ``skipped_*`` count distinct edges refused for each reason."""

    flips: int
    sweeps: int
    skipped_boundary: int
    skipped_marker_boundary: int
    skipped_feature: int
    skipped_nonmanifold: int
    skipped_fold_or_degenerate: int
    marker_regions_before: dict = field(default_factory=dict)  #: {id: RegionStats} of the input
    marker_regions_after: dict = field(default_factory=dict)  #: {id: RegionStats} of the output


def flip_edges(
    mesh: SurfaceMesh,
    *,
    criterion: str = "max_min_angle",
    max_sweeps: int = 10,
    feature_angle_deg: float | None = 60.0,
    max_normal_change_deg: float = 30.0,
    vertex_mask=None,
) -> Conditioned:
    """Flip edges to improve angles (``"max_min_angle"`` or ``"delaunay"``).

    Boundary edges, marker boundaries and feature edges (dihedral above ``feature_angle_deg``) are
    never flipped; flips that would duplicate an edge, fold or degenerate a face are refused and
    counted. Needs an oriented 2-manifold (run repair first otherwise).
    """
    out = _core.flip_edges(
        mesh.vertices, mesh.faces, mesh.markers,
        criterion=criterion, max_sweeps=max_sweeps, feature_angle_deg=feature_angle_deg,
        max_normal_change_deg=max_normal_change_deg,
        vertex_mask=_mask(vertex_mask, mesh.n_vertices, "vertex_mask"),
    )
    return _wrap(mesh, out, FlipReport)


@dataclass(frozen=True)
class SmoothReport:
    """What :func:`smooth` or :func:`smooth_normals` did.

    ``skipped_fold`` / ``skipped_degenerate`` / ``skipped_angle`` count vertex updates undone because
    a face would have reversed, collapsed, or got an angle below the mesh's starting minimum; ``curve_vertices`` slid along boundaries, marker boundaries or feature
    curves; ``fixed_vertices`` never moved. ``flips_skipped_nonmanifold`` is true when flips were
    asked for but the mesh is not a manifold (repair it first).
    """

    iterations: int
    flips: int
    max_displacement: float
    vertices_moved: int
    skipped_fold: int
    skipped_degenerate: int
    fixed_vertices: int
    curve_vertices: int
    flips_skipped_nonmanifold: bool
    closed_components: int = 0
    max_volume_change: float = 0.0
    volume_corrections_skipped: int = 0
    skipped_angle: int = 0
    marker_regions_before: dict = field(default_factory=dict)  #: {id: RegionStats} of the input
    marker_regions_after: dict = field(default_factory=dict)  #: {id: RegionStats} of the output


def smooth(
    mesh: SurfaceMesh,
    *,
    iterations: int = 10,
    rings: int = 2,
    lst_damping: bool = True,
    flips: bool = True,
    feature_angle_deg: float | None = None,
    boundary: str = "slide",
    vertex_mask=None,
    preserve_volume: bool = True,
    guard_min_angle: bool = True,
) -> Conditioned:
    """GAMer 2's angle-weighted smoothing with local-structure-tensor damping and edge flips.

    Each iteration moves every vertex towards the weighted mean of its projections onto the planes
    that bisect the angles of its one-ring (Zhou–Shimada extended to 3D), damps the move along
    each eigenvector of the ``rings``-ring local structure tensor by ``1/(1+λ)`` (when
    ``lst_damping``), then flips edges to improve angles (when ``flips``). Vertices on open
    boundaries and marker boundaries, and on feature edges sharper than ``feature_angle_deg``, slide
    along their curve (``boundary="slide"``) or stay put (``"fixed"``). ``vertex_mask`` (booleans or
    indices) restricts which vertices move. With ``preserve_volume`` (default) every closed
    component keeps its enclosed volume: after each iteration its free vertices move by one uniform
    offset along their normals (``report.max_volume_change`` is the largest relative change left).
    With ``guard_min_angle`` (default) an update that would push a face's smallest angle below the
    mesh's starting minimum is undone, so the worst angle never gets worse.
    """
    out = _core.smooth(
        mesh.vertices, mesh.faces, mesh.markers,
        iterations=iterations, rings=rings, lst_damping=lst_damping, flips=flips,
        feature_angle_deg=feature_angle_deg, boundary=boundary,
        vertex_mask=_mask(vertex_mask, mesh.n_vertices, "vertex_mask"), preserve_volume=preserve_volume,
        guard_min_angle=guard_min_angle,
    )
    return _wrap(mesh, out, SmoothReport)


def smooth_normals(
    mesh: SurfaceMesh,
    *,
    iterations: int = 1,
    k: float = 1.0,
    boundary: str = "slide",
    vertex_mask=None,
    preserve_volume: bool = True,
    guard_min_angle: bool = True,
) -> Conditioned:
    """GAMer 2's feature-preserving anisotropic normal smoothing with parameter ``K`` (``k``).

    Each vertex is rotated about the edges opposite it so that each incident face normal aligns
    with the anisotropic mean ``Σ exp(K n·n_j) n_j / Σ exp(K n·n_j)`` of its neighbouring faces'
    normals; the new position is the area-weighted mean of those rotations. Larger ``k`` keeps
    sharper features. ``preserve_volume`` and ``guard_min_angle`` as in :func:`smooth`.
    """
    out = _core.smooth_normals(
        mesh.vertices, mesh.faces, mesh.markers,
        iterations=iterations, k=k, boundary=boundary,
        vertex_mask=_mask(vertex_mask, mesh.n_vertices, "vertex_mask"), preserve_volume=preserve_volume,
        guard_min_angle=guard_min_angle,
    )
    return _wrap(mesh, out, SmoothReport)


@dataclass(frozen=True)
class DecimateReport:
    """What :func:`decimate` did. ``skipped`` counts, per reason, selected vertices that were kept
    (``boundary``, ``marker_boundary``, ``topology``, ``nonmanifold``, ``fold_or_degenerate``)."""

    iterations: int
    vertices_removed: int
    vertices_before: int
    vertices_after: int
    faces_before: int
    faces_after: int
    flips: int
    vertices_smoothed: int
    skipped: dict
    volume_change_before_restore: float = 0.0
    max_volume_change: float = 0.0
    marker_regions_before: dict = field(default_factory=dict)  #: {id: RegionStats} of the input
    marker_regions_after: dict = field(default_factory=dict)  #: {id: RegionStats} of the output


def decimate(
    mesh: SurfaceMesh,
    *,
    flatness: float | None = None,
    edge_length_ratio: float | None = None,
    selection: str = "all",
    rings: int = 2,
    target_ratio: float | None = None,
    target_faces: int | None = None,
    iterations: int = 1,
    max_normal_deviation_deg: float = 90.0,
    smooth_after: bool = True,
    preserve_volume: bool = True,
    vertex_mask=None,
) -> Conditioned:
    """GAMer 2's decimation by vertex removal.

    Vertices are selected by local-structure-tensor flatness (``λ2/λ1 < flatness``) and/or by edge
    length (longest incident edge / mean edge length ``< edge_length_ratio``), combined with
    ``selection="all"`` or ``"any"``. Each iteration removes an independent set of them and
    re-triangulates each hole by connecting its lowest-valence vertices first, then re-conditions
    the neighbourhood (``smooth_after``). Boundary and marker-boundary vertices are never removed,
    so markers and topology are kept; a removal that would create a non-manifold edge or a folded
    face is skipped and counted. Stops after ``iterations`` passes or at ``target_ratio`` (fraction
    of vertices kept) / ``target_faces``. With ``preserve_volume`` (default) the closed components
    are then offset along their normals back to their input volumes (a coarser inscribed polyhedron
    otherwise loses volume). ``vertex_mask`` (booleans or indices) restricts which vertices may be
    removed. Needs an oriented 2-manifold.
    """
    out = _core.decimate(
        mesh.vertices, mesh.faces, mesh.markers,
        flatness=flatness, edge_length_ratio=edge_length_ratio, selection=selection, rings=rings,
        target_ratio=target_ratio, target_faces=target_faces, iterations=iterations,
        max_normal_deviation_deg=max_normal_deviation_deg, smooth_after=smooth_after,
        vertex_mask=_mask(vertex_mask, mesh.n_vertices, "vertex_mask"),
    )
    if preserve_volume:
        v, f, m, d = out
        rv, rf, rm, rd = _core.restore_volumes(v, f, m, mesh.vertices, mesh.faces, mesh.markers)
        d["volume_change_before_restore"] = rd["max_volume_change_before"]
        d["max_volume_change"] = rd["max_volume_change"]
        out = (rv, rf, rm, d)
    return _wrap(mesh, out, DecimateReport)


@dataclass(frozen=True)
class OrientReport:
    """What :func:`orient` did."""

    faces_flipped: int
    pieces: int
    non_orientable_pieces: int
    marker_regions_before: dict = field(default_factory=dict)  #: {id: RegionStats} of the input
    marker_regions_after: dict = field(default_factory=dict)  #: {id: RegionStats} of the output


def orient(mesh: SurfaceMesh, *, outward: bool = True) -> Conditioned:
    """Make the orientation of every edge-connected piece consistent; closed pieces outward.

    Open pieces keep the orientation most of their faces had; non-orientable pieces are left as
    they are and counted in the report.
    """
    out = _core.orient(mesh.vertices, mesh.faces, mesh.markers, outward=outward)
    return _wrap(mesh, out, OrientReport)


def condition(
    mesh: SurfaceMesh,
    *,
    recipe: str | None = None,
    target_edge_length: float | None = None,
    adaptive: bool = False,
    tolerance: float | str | None = None,
    repair_options: dict | None = None,
    remesh_options: dict | None = None,
    strict: bool = True,
    on_stage=None,
    on_step=None,
    open_sheets: str = "drop",
    sheet_gap: float = 0.02,
) -> Conditioned:
    """Condition a mesh in one call.

    Without ``recipe``: the default pipeline repair → remesh → verify (:mod:`cellmesh.pipeline`).
    ``target_edge_length`` (default: the repaired input's mean edge length), ``adaptive`` and
    ``tolerance`` (a length, a percentage string such as ``"0.5%"`` of the bounding-box diagonal, or
    ``None`` for 0.5%) go to :func:`~cellmesh.remesh`; ``repair_options`` / ``remesh_options`` are
    further keyword options of :func:`~cellmesh.repair` / :func:`~cellmesh.remesh`. Returns the
    surface and a :class:`~cellmesh.pipeline.PipelineReport` (the repaired input, both stage reports,
    the verification, timings). With ``strict`` (default) a failed required check raises
    :class:`~cellmesh.VerificationError` naming it. ``on_stage(i, n, name)`` is called before each
    stage.

    ``open_sheets`` says what happens to open sheets (open components that enclose no volume):
    ``"drop"`` (default; the output is closed), ``"refuse"`` (an error naming the largest) or
    ``"keep"``: they are kept, trimmed ``sheet_gap`` mean edge lengths (default 0.02) back from
    closed surfaces they reach, remeshed with their boundary as a constrained curve and verified
    as open sheets (see :mod:`cellmesh.sheets`); :func:`~cellmesh.tetmesh` embeds them as internal
    facets.

    ``recipe="gamer"`` runs BlendGAMer's recipe (see :mod:`cellmesh.recipes`) instead and returns a
    :class:`~cellmesh.recipes.ConditionReport` with every step's report and time; ``on_step(i, n,
    step)`` is called before each step.
    """
    if recipe is not None:
        from .recipes import run_recipe

        if (target_edge_length is not None or adaptive or tolerance is not None or repair_options or remesh_options
                or open_sheets != "drop"):
            raise InvalidArgumentError("target_edge_length, adaptive, tolerance, repair_options, remesh_options and "
                                       "open_sheets belong to the default pipeline, not to a recipe")
        return run_recipe(mesh, recipe, on_step=on_step)
    from .pipeline import run_pipeline

    return run_pipeline(mesh, target_edge_length=target_edge_length, adaptive=adaptive, tolerance=tolerance,
                        repair_options=repair_options, remesh_options=remesh_options, strict=strict,
                        on_stage=on_stage, open_sheets=open_sheets, sheet_gap=sheet_gap)
