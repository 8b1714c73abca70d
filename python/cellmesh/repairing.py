"""Automatic repair of raw segmentation meshes, and removal of self-intersections.

:func:`repair` turns a raw surface (a triangle soup, a contour-tiled reconstruction, a voxel
isosurface, a connectomics mesh) into a closed, consistently and outward oriented, edge- and
vertex-manifold surface without self-intersections, in this order:

1. weld vertices closer than ``weld_tolerance`` mean edge lengths;
2. remove flat faces and stitch T-junctions (panels meeting along edges become one surface);
3. remove duplicate faces (both copies of an oppositely oriented pair: an internal wall);
4. split non-manifold edges and vertices;
5. orient every component consistently and outward (a non-orientable surface is refused);
6. drop components smaller than ``min_component_area`` × the largest one's area;
7. fill holes with faired patches (open sheets that enclose no volume are reported, and kept
   open or dropped);
8. remove self-intersections and separate touching or crossing components by a small gap.

Markers of surviving faces are kept; hole patches take the most common marker around the hole
(or ``hole_marker``). The report lists every change.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from . import _core
from .conditioning import Conditioned, _report
from .mesh import SurfaceMesh

__all__ = ["RepairReport", "IntersectionRemovalReport", "repair", "remove_self_intersections"]


@dataclass(frozen=True)
class IntersectionRemovalReport:
    """What :func:`remove_self_intersections` did.

    ``separations`` lists the component pairs pulled apart (``moved``, ``other``, ``nested``,
    ``vertices_moved``, ``max_displacement``, ``rounds``); ``unresolved`` the pairs left and why
    (empty on success). Betti numbers and volumes are given before and after.
    """

    pairs_before: int
    faces_before: int
    pairs_after: int
    faces_after: int
    rounds: int
    faces_removed: int
    faces_added: int
    regions_retriangulated: int
    separations: list
    vertices_moved: int
    max_displacement: float
    betti_before: Any
    betti_after: Any
    volume_before: Any
    volume_after: Any
    unresolved: list
    full_checks: int = 0
    vertices_removed: int = 0
    vertices_added: int = 0
    max_ring_used: int = 0
    holes_left_open: int = 0
    #: wall time per step, seconds ({step: seconds}, in run order; ignored by ==)
    seconds: dict = field(default_factory=dict, compare=False)
    marker_regions_before: dict = field(default_factory=dict)  #: {id: RegionStats} of the input
    marker_regions_after: dict = field(default_factory=dict)  #: {id: RegionStats} of the output


@dataclass(frozen=True)
class RepairReport:
    """What :func:`repair` did, step by step.

    ``before`` / ``after`` summarise the topology (counts, components, boundary and non-manifold
    edges, Betti numbers, volume) of the input and the output; ``holes`` is the hole filling's report
    and ``self_intersections`` the :class:`IntersectionRemovalReport` (as dicts; ``None`` when the
    step was not run); ``open_sheets`` lists open components that enclose no volume.
    """

    weld_distance: float
    vertices_welded: int
    nonfinite_faces_removed: int
    repeated_vertex_faces_removed: int
    flat_faces_removed: int
    t_junctions_stitched: int
    faces_split: int
    duplicate_faces_removed: int
    internal_wall_pairs_removed: int
    nonmanifold_edges_split: int
    nonmanifold_vertices_split: int
    faces_flipped: int
    components_dropped: int
    area_dropped: float
    holes: Any
    open_sheets: list
    self_intersections: Any
    before: dict
    after: dict
    nonmanifold_edges_cut: int = 0
    faces_flipped_after_intersection_removal: int = 0
    planar_holes_filled_flat: int = 0
    #: wall time per step, seconds ({step: seconds}, in run order; ignored by ==)
    seconds: dict = field(default_factory=dict, compare=False)
    marker_regions_before: dict = field(default_factory=dict)  #: {id: RegionStats} of the input
    marker_regions_after: dict = field(default_factory=dict)  #: {id: RegionStats} of the output

    @property
    def changes(self) -> dict[str, int]:
        """The non-zero change counts, by name."""
        keys = ("vertices_welded", "nonfinite_faces_removed", "repeated_vertex_faces_removed", "flat_faces_removed",
                "t_junctions_stitched", "duplicate_faces_removed", "internal_wall_pairs_removed",
                "nonmanifold_edges_split", "nonmanifold_vertices_split", "faces_flipped", "components_dropped")
        out = {k: getattr(self, k) for k in keys if getattr(self, k)}
        if self.holes and self.holes.get("holes_filled"):
            out["holes_filled"] = self.holes["holes_filled"]
        si = self.self_intersections
        if si and si.get("pairs_before"):
            out["self_intersecting_pairs_removed"] = si["pairs_before"] - si["pairs_after"]
        if si and si.get("separations"):
            out["components_separated"] = len(si["separations"])
        return out


def repair(
    mesh: SurfaceMesh,
    *,
    weld_tolerance: float | None = None,
    min_component_area: float | None = None,
    fill_holes: bool = True,
    hole_marker: int | None = None,
    open_sheets: str = "keep",
    open_sheet_thickness: float | None = None,
    remove_self_intersections: bool = True,
    separate_components: bool = True,
    gap: float | None = None,
) -> Conditioned:
    """Repair a raw surface mesh (see the module documentation for the steps).

    Parameters
    ----------
    weld_tolerance : float, optional
        In mean edge lengths of the input (default 1e-3); 0 welds exactly coincident vertices only.
    min_component_area : float, optional
        Drop components smaller than this fraction of the largest one's area (default 1e-3; 0 keeps all).
    fill_holes : bool
        Fill holes with faired patches. ``hole_marker``: marker of patches (default: the most common
        marker around each hole).
    open_sheets : {"keep", "drop"}
        What to do with open components that enclose no volume (thinner than ``open_sheet_thickness``
        mean edge lengths, default 0.5, once their holes are filled): kept open and reported, or dropped.
    remove_self_intersections, separate_components, gap : bool, bool, float
        Remove self-intersections last; pull touching or crossing components apart by ``gap`` local
        edge lengths (default 0.1).

    Raises
    ------
    InvalidMeshError
        When the surface is not orientable (a Möbius strip cannot become a closed oriented surface).
    """
    out = _core.repair(
        mesh.vertices, mesh.faces, mesh.markers,
        weld_tolerance=weld_tolerance, min_component_area=min_component_area, fill_holes=fill_holes,
        hole_marker=hole_marker, open_sheets=open_sheets, open_sheet_thickness=open_sheet_thickness,
        remove_self_intersections=remove_self_intersections, separate_components=separate_components, gap=gap,
    )
    v, f, m, d = out
    result = SurfaceMesh._trusted(v, f, m, mesh.marker_table.copy())
    return Conditioned(result, _report(RepairReport, d, mesh, result))


def remove_self_intersections(
    mesh: SurfaceMesh,
    *,
    separate_components: bool = True,
    gap: float | None = None,
    max_rounds: int | None = None,
    patch_marker: int | None = None,
    keep_handles: bool = False,
) -> Conditioned:
    """Remove self-intersections by small local changes; pull touching components apart.

    Intersecting regions within one component are cut out (with a growing ring of neighbours) and
    filled with faired patches; components that touch or cross are separated by ``gap`` local edge
    lengths (default 0.1) by moving the smaller one's vertices. With ``keep_handles``, a cut-out
    region that a handle runs through (an annulus: two rims, Euler characteristic 0) is refilled as
    a strip between its rims instead of two patches that would cut the handle; the tip of a thin
    tube beyond such a region is kept too, where it would be cut out with the region. Needs an
    edge-manifold, consistently oriented mesh (run :func:`repair` otherwise). A mesh without
    intersections comes back unchanged.
    """
    out = _core.remove_self_intersections(
        mesh.vertices, mesh.faces, mesh.markers,
        separate_components=separate_components, gap=gap, max_rounds=max_rounds, patch_marker=patch_marker,
        keep_handles=keep_handles,
    )
    v, f, m, d = out
    result = SurfaceMesh._trusted(v, f, m, mesh.marker_table.copy())
    return Conditioned(result, _report(IntersectionRemovalReport, d, mesh, result))
