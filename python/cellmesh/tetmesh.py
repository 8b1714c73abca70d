"""Tetrahedral meshes of nested closed surfaces, with region and boundary markers (TetGen).

``tetmesh(surfaces)`` splits the inputs into closed components, finds which surface lies inside
which, checks that no two surfaces intersect, picks one point inside each region far from every
surface, carries the face markers over to the boundary faces, calls TetGen (the separately
installed, AGPL-licensed ``tetgen`` package; never compiled into cellmesh) and then improves the
tets it returns (flips and interior-vertex smoothing) until no dihedral angle is below
``min_dihedral`` where that is reachable without touching the surfaces.

Conventions
-----------
Regions
    Region ids follow nesting depth: 1 is the outermost region (the exterior between the
    enclosure and the surfaces when ``enclose`` is given, else the inside of the first outermost
    surface), then one more id for each surface, outer surfaces before inner ones and, at equal
    depth, in input order. The region of a surface is its inside minus the insides of the surfaces
    nested directly in it. A surface flagged as a hole has no region: its inside is not meshed.
Boundary markers
    Each boundary (and interface) triangle keeps its surface face's marker. Faces with marker 0 get
    their surface's default: ``default_markers[i]`` when given, else the smallest positive ids that
    no face of any input uses, handed out in surface order (two unmarked inputs: 1 and 2). The
    enclosure gets ``enclose_marker`` or the next free id. Marker names come from the inputs' marker
    tables; default markers are named after their surface.
Surfaces
    ``surfaces`` is a list of :class:`~cellmesh.SurfaceMesh`; each is split into its connected
    closed components (so the mitochondrial ``IMM_OMM`` file gives two surfaces). A component is
    named ``names[i]``; a component of an input with several is named after its face markers (its
    only marker's name, or the common ``group/`` prefix of their names), else ``"<name>_<k>"``;
    without ``names``: after its markers, else ``surface<i>``.
Open sheets
    A component with boundary edges that is edge- and vertex-manifold and consistently oriented
    is an *open sheet* (what ``cellmesh.condition(..., open_sheets="keep")`` keeps). A sheet lying
    inside a region is embedded in it as internal facets of the PLC (TetGen ``-p``): its triangles
    become interior facets of the tet mesh, listed in ``boundary_faces`` with its face markers (or
    its default marker), so dolfinx facet tags carry it. A sheet must lie in one region: one that
    crosses a surface is an error naming both and a face pair; one inside a hole, or outside every
    surface without ``enclose``, is an error too. ``open_sheets="refuse"`` treats every open
    component as an error, as before.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
import threading
import time
from dataclasses import asdict, dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from .exceptions import InvalidArgumentError, InvalidMeshError, MissingDependencyError
from .marking import region_stats
from .mesh import MarkerTable, SurfaceMesh, TetMesh

__all__ = ["tetmesh", "TetReport", "TetSurface", "TetSheet", "TETGEN_LOCK", "winding_numbers", "apply_face_groups", "optimize_tets",
           "TetOptReport"]

#: TetGen is not thread-safe: every call from cellmesh holds this process-wide lock.
TETGEN_LOCK = threading.Lock()


class TetgenError(InvalidMeshError):
    """TetGen failed on the input (the message says which switches were used)."""


@dataclass(frozen=True)
class TetSurface:
    """One closed input surface as :func:`tetmesh` saw it."""

    name: str
    input_index: int  #: which entry of ``surfaces`` it came from
    n_faces: int
    volume: float  #: enclosed volume (positive)
    area: float
    parent: str | None  #: the surface it lies directly inside, or ``None``
    region: int | None  #: id of the region it encloses (``None`` for a hole)
    hole: bool
    default_marker: int  #: marker given to its faces with marker 0
    region_point: list[float] | None  #: where TetGen was told the region is (``None`` for a hole)
    region_point_clearance: float  #: distance from the region point to the nearest surface


@dataclass(frozen=True)
class TetSheet:
    """One open sheet :func:`tetmesh` embedded as internal facets."""

    name: str
    input_index: int  #: which entry of ``surfaces`` it came from
    n_faces: int
    area: float
    n_boundary_edges: int
    region: int  #: id of the region it lies in
    surface: str | None  #: the surface whose region it lies in (``None``: the enclosure's exterior)
    markers: list  #: facet markers of its triangles (after the default)
    default_marker: int  #: marker given to its faces with marker 0


@dataclass(frozen=True)
class TetReport:
    """What :func:`tetmesh` did and measured.

    Volumes and areas are in mesh units. ``region_volumes[id]`` is the summed tet volume of region
    ``id``; ``expected_region_volumes[id]`` the volume the surfaces enclose for it.
    ``boundary_areas[m]`` is the area of the output boundary triangles with marker ``m``;
    ``expected_boundary_areas[m]`` that of the input faces with marker ``m`` (after defaults).
    """

    n_vertices: int
    n_tets: int
    n_boundary_faces: int
    n_steiner_points: int  #: vertices TetGen and the optimizer added
    surfaces: list[TetSurface]
    region_names: dict[int, str]
    boundary_names: dict[int, str]
    region_volumes: dict[int, float]
    expected_region_volumes: dict[int, float]
    boundary_areas: dict[int, float]
    expected_boundary_areas: dict[int, float]
    min_dihedral_deg: float
    max_dihedral_deg: float
    radius_ratio_min: float
    fraction_radius_ratio_above_third: float  #: share of tets with ``3r/R > 1/3``
    n_tets_below_min_dihedral: int
    switches: str
    keep_surface: bool
    optimization: dict[str, Any] = field(default_factory=dict)
    tetgen_seconds: float = 0.0
    seconds: float = 0.0
    #: ``{marker: RegionStats}`` of the input surfaces (after default markers) and of the output
    #: boundary triangles: faces, area, boundary length of every boundary marker
    marker_regions_before: dict = field(default_factory=dict)
    marker_regions_after: dict = field(default_factory=dict)
    #: open sheets embedded as internal facets (:class:`TetSheet`)
    sheets: list = field(default_factory=list)

    @property
    def max_relative_volume_error(self) -> float:
        errs = [abs(self.region_volumes.get(k, 0.0) - v) / abs(v) for k, v in self.expected_region_volumes.items() if v]
        return max(errs, default=0.0)

    @property
    def max_relative_area_error(self) -> float:
        errs = [abs(self.boundary_areas.get(k, 0.0) - v) / abs(v) for k, v in self.expected_boundary_areas.items() if v]
        return max(errs, default=0.0)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        for k in ("region_names", "boundary_names", "region_volumes", "expected_region_volumes",
                  "boundary_areas", "expected_boundary_areas", "marker_regions_before", "marker_regions_after"):
            d[k] = {str(i): v for i, v in d[k].items()}
        d["max_relative_volume_error"] = self.max_relative_volume_error
        d["max_relative_area_error"] = self.max_relative_area_error
        return d


@dataclass(frozen=True)
class TetOptReport:
    """What :func:`optimize_tets` did and measured (angles in degrees, ratios ``3r/R``)."""

    flips23: int  #: 2-3 flips (a face removed)
    flips32: int  #: 3-2 flips (an edge with three tets removed)
    flips44: int  #: 4-4 flips
    edge_removals: int  #: removals of edges with 5 to 7 tets
    vertex_moves: int  #: interior vertices moved
    vertex_removals: int  #: interior vertices removed (collapsed onto a neighbour)
    joint_moves: int  #: joint moves of several interior vertices (a bad tet's and their neighbours)
    edge_splits: int  #: vertices inserted on an edge
    face_splits: int  #: vertices inserted on a face
    tet_splits: int  #: vertices inserted inside a tet
    steiner_points: int  #: all inserted vertices (appended after the input's)
    passes: int
    budget_exhausted: bool  #: the deterministic work budget ran out
    work: int  #: tet quality evaluations spent
    n_fixed_faces: int  #: boundary faces, hull faces and faces between regions
    n_tets_before: int
    n_tets_after: int
    min_dihedral_before: float
    min_dihedral_after: float
    fraction_radius_ratio_above_third_before: float
    fraction_radius_ratio_above_third_after: float
    n_below_min_dihedral_before: int
    n_below_min_dihedral_after: int
    n_below_min_radius_ratio_before: int
    n_below_min_radius_ratio_after: int
    #: no tet mesh with this boundary has a smallest dihedral above this (degrees; 180: no bound):
    #: at a boundary edge whose faces make a wedge of angle a in a region, one tet (whose shape the
    #: two faces fix) spans the wedge or several share a, one with at most a/2
    surface_bound_deg: float = 180.0
    surface_bound_edge: tuple[int, int] | None = None  #: the boundary edge giving that bound
    seconds: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def optimize_tets(
    mesh: TetMesh,
    *,
    min_dihedral: float = 10.0,
    min_radius_ratio: float = 1.0 / 3.0,
    steiner_points: bool = True,
    max_volume: float | Mapping[int, float] | None = None,
    max_passes: int = 16,
) -> tuple[TetMesh, TetOptReport]:
    """Remove slivers from a tet mesh without touching its boundary (the Rust core's optimizer).

    Only tets with a dihedral angle below ``min_dihedral`` + 2° or a radius ratio below
    ``min_radius_ratio`` + 0.03 are worked on, worst first: 2-3 flips, removal of edges with 3 to 7
    tets (3-2 and 4-4 flips and their generalisation), moves of interior vertices (trial points,
    steepest ascent of the worst angle, compass search), joint moves of a bad tet's interior vertices
    and their interior neighbours (steepest ascent of the worst tet over all their positions; no
    step adds tets below the targets), removal of an interior vertex by
    collapsing it onto a neighbour and, with ``steiner_points``, a new interior vertex on one of the
    tet's edges or faces or inside it. A
    change is applied only if it improves the tets it touches (smallest dihedral first, then radius
    ratio), creates only positively oriented tets (exact predicate) and no tet above the volume
    bound. ``mesh.boundary_faces``, the hull faces and the faces between regions are fixed: their
    vertices never move and they are never flipped or split, so boundary triangles, markers and
    region volumes stay exactly. Input vertex ids are kept; new vertices are appended. The result
    is deterministic and independent of the thread count.

    ``max_volume`` is a bound for all regions or ``{region id: bound}``.

    Raises
    ------
    InvalidMeshError
        A tet is flat, inverted or repeats a vertex, or a face is shared by more than two tets.
    InvalidArgumentError
        An option is out of range.
    """
    from . import _core

    per_region, global_vol = None, None
    if isinstance(max_volume, Mapping):
        per_region = {int(k): float(v) for k, v in max_volume.items()}
    elif max_volume is not None:
        global_vol = float(max_volume)
    t0 = time.perf_counter()
    v, t, r, d = _core.optimize_tets(
        np.ascontiguousarray(mesh.vertices, np.float64), np.ascontiguousarray(mesh.tets, np.uint32),
        np.ascontiguousarray(mesh.regions, np.int32), np.ascontiguousarray(mesh.boundary_faces, np.uint32),
        min_dihedral=float(min_dihedral), min_radius_ratio=float(min_radius_ratio), steiner_points=bool(steiner_points),
        max_volume=per_region, global_max_volume=global_vol, max_passes=int(max_passes))
    d["seconds"] = time.perf_counter() - t0
    from .conditioning import _report

    out = TetMesh(v, t, r, mesh.boundary_faces, mesh.boundary_markers, mesh.region_table.copy(),
                  mesh.boundary_table.copy())
    return out, _report(TetOptReport, d)


def apply_face_groups(mesh: SurfaceMesh, groups: Mapping[str, Sequence[int]], *, first_id: int | None = None) -> SurfaceMesh:
    """A copy of ``mesh`` whose faces are marked by named face-index groups.

    ``groups`` maps a name to face indices of ``mesh`` (e.g. the ``.regions.json`` beside the
    mitochondria meshes). Larger groups are applied first, so where groups overlap the smaller,
    more specific one wins (``ibm`` inside ``inner_membrane``). A group whose name is already in
    the marker table keeps its id; others get new ids from ``first_id`` (default: one more than the
    largest id in use). Faces in no group keep their markers.
    """
    out = mesh.copy()
    nxt = (max([int(out.markers.max()) if out.n_faces else 0] + [m.id for m in out.marker_table]) + 1
           if first_id is None else int(first_id))
    for name, ids in sorted(groups.items(), key=lambda kv: (-len(kv[1]), kv[0])):
        idx = np.asarray(ids, dtype=np.int64)
        if idx.size and (idx.min() < 0 or idx.max() >= out.n_faces):
            raise InvalidArgumentError(f"face group {name!r} refers to face {int(idx.max())} but the mesh has {out.n_faces} faces")
        mid = out.marker_table.id_of(name)
        if mid is None:
            mid = nxt
            nxt += 1
            out.marker_table.set(mid, name)
        out.markers[idx] = mid
    return out


# ----------------------------------------------------------------------------------------------
# geometry helpers


def winding_numbers(vertices: np.ndarray, faces: np.ndarray, points: np.ndarray, chunk: int = 32) -> np.ndarray:
    """Generalized winding number of a closed oriented triangle surface at each point, shape (p,).

    1 inside, 0 outside (counter-clockwise faces seen from outside), exact up to rounding for
    points off the surface (Van Oosterom–Strackee solid angle per triangle).
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    a0 = vertices[faces[:, 0]]
    b0 = vertices[faces[:, 1]]
    c0 = vertices[faces[:, 2]]
    out = np.zeros(len(points))
    step = max(1, int(chunk * 20000 / max(len(faces), 1)))
    for s in range(0, len(points), step):
        p = points[s : s + step, None, :]
        a, b, c = a0[None] - p, b0[None] - p, c0[None] - p
        la, lb, lc = (np.sqrt(np.einsum("ijk,ijk->ij", x, x)) for x in (a, b, c))
        num = np.einsum("ijk,ijk->ij", a, np.cross(b, c))
        den = (la * lb * lc + np.einsum("ijk,ijk->ij", a, b) * lc + np.einsum("ijk,ijk->ij", b, c) * la
               + np.einsum("ijk,ijk->ij", c, a) * lb)
        out[s : s + step] = np.arctan2(num, den).sum(axis=1) / (2 * np.pi)
    return out


def _point_triangle_distances(points: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """Exact distance from each point to the nearest of triangles ``tri`` (t, 3, 3), shape (p,)."""
    best = np.full(len(points), np.inf)
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    ab, ac = b - a, c - a
    step = max(1, int(2_000_000 / max(len(tri), 1)))
    for s in range(0, len(points), step):
        p = points[s : s + step, None, :]
        ap = p - a[None]
        d1 = np.einsum("ijk,jk->ij", ap, ab)
        d2 = np.einsum("ijk,jk->ij", ap, ac)
        bp = p - b[None]
        d3 = np.einsum("ijk,jk->ij", bp, ab)
        d4 = np.einsum("ijk,jk->ij", bp, ac)
        cp = p - c[None]
        d5 = np.einsum("ijk,jk->ij", cp, ab)
        d6 = np.einsum("ijk,jk->ij", cp, ac)
        va = d3 * d6 - d5 * d4
        vb = d5 * d2 - d1 * d6
        vc = d1 * d4 - d3 * d2
        with np.errstate(divide="ignore", invalid="ignore"):
            denom = va + vb + vc
            v = vb / denom
            w = vc / denom
            # clamp to the triangle by falling back to edges (Ericson's regions, written compactly)
            q = a[None] + v[..., None] * ab[None] + w[..., None] * ac[None]
            inside = (va >= 0) & (vb >= 0) & (vc >= 0) & (denom > 0)
            dist = np.where(inside, np.linalg.norm(p - q, axis=2), np.inf)
            for e0, e1 in ((a, b), (b, c), (c, a)):
                e = e1 - e0
                t = np.clip(np.einsum("ijk,jk->ij", p - e0[None], e) / np.maximum(np.einsum("jk,jk->j", e, e), 1e-300), 0, 1)
                q = e0[None] + t[..., None] * e[None]
                dist = np.minimum(dist, np.linalg.norm(p - q, axis=2))
        best[s : s + step] = dist.min(axis=1)
    return best


def _components(faces: np.ndarray, n_vertices: int) -> list[np.ndarray]:
    """Face ids of each vertex-connected component, ordered by their smallest face id."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    if len(faces) == 0:
        return []
    rows = np.repeat(np.arange(len(faces)), 3)
    g = coo_matrix((np.ones(len(rows)), (rows, faces.ravel().astype(np.int64))), shape=(len(faces), n_vertices)).tocsr()
    # faces sharing a vertex: connect through vertex nodes in a bipartite graph
    from scipy.sparse import bmat

    adj = bmat([[None, g], [g.T, None]]).tocsr()
    _, lab = connected_components(adj, directed=False)
    flab = lab[: len(faces)]
    comps = {}
    for l in flab:
        comps.setdefault(int(l), None)
    return [np.flatnonzero(flab == l) for l in comps]


def _signed_volume(v: np.ndarray, f: np.ndarray) -> float:
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def _face_areas(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    return 0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1)


@dataclass
class _Surf:
    name: str
    input_index: int
    vertices: np.ndarray  # compact
    faces: np.ndarray  # int64 into vertices
    markers: np.ndarray  # int32 as given
    input_face_ids: np.ndarray  # face ids in the input SurfaceMesh
    volume: float = 0.0
    area: float = 0.0
    parent: int | None = None
    hole: bool = False
    region: int | None = None
    default_marker: int = 0
    depth: int = 0
    sheet: bool = False  # an open sheet, embedded as internal facets


def _split_surfaces(surfaces: Sequence[SurfaceMesh], names: Sequence[str] | None) -> list[_Surf]:
    from .algorithms import weld

    out: list[_Surf] = []
    for i, s in enumerate(surfaces):
        if not isinstance(s, SurfaceMesh):
            raise InvalidArgumentError(f"surfaces[{i}] is a {type(s).__name__}, not a SurfaceMesh")
        if s.n_faces == 0:
            raise InvalidMeshError(f"surfaces[{i}] has no faces")
        w = weld(s)
        comps = _components(w.faces.astype(np.int64), w.n_vertices)
        for k, fids in enumerate(comps):
            f = w.faces[fids].astype(np.int64)
            used, inv = np.unique(f, return_inverse=True)
            v = w.vertices[used]
            f = inv.reshape(-1, 3)
            mk = w.markers[fids]
            # the component's own marker name: its only marker's, or the common "group/" prefix
            mnames = {s.marker_table.name_of(int(x)) for x in np.unique(mk)}
            own = None
            if None not in mnames and mnames:
                if len(mnames) == 1:
                    own = mnames.pop()
                else:
                    prefixes = {nm.split("/")[0] for nm in mnames}
                    own = prefixes.pop() if len(prefixes) == 1 and all("/" in nm for nm in mnames) else None
            if names is not None and i < len(names):
                name = names[i] if len(comps) == 1 else (own or f"{names[i]}_{k}")
            else:
                name = own or f"surface{len(out)}"
            out.append(_Surf(name, i, v, f, mk, fids))
    seen: dict[str, int] = {}
    for s in out:  # names must be unique
        if s.name in seen:
            seen[s.name] += 1
            s.name = f"{s.name}_{seen[s.name]}"
        else:
            seen[s.name] = 0
    return out


def _check_closed(s: _Surf) -> None:
    e = np.sort(np.concatenate([s.faces[:, [0, 1]], s.faces[:, [1, 2]], s.faces[:, [2, 0]]]), axis=1)
    _, counts = np.unique(e, axis=0, return_counts=True)
    if np.any(counts != 2):
        nb = int(np.sum(counts == 1))
        nn = int(np.sum(counts > 2))
        raise InvalidMeshError(
            f"surface {s.name!r} is not a closed manifold ({nb} boundary edges, {nn} edges with more than two "
            "faces): condition it first (cellmesh.condition / cellmesh repair)"
        )
    # consistent orientation: every directed edge once
    d = np.concatenate([s.faces[:, [0, 1]], s.faces[:, [1, 2]], s.faces[:, [2, 0]]])
    _, c = np.unique(d, axis=0, return_counts=True)
    if np.any(c != 1):
        raise InvalidMeshError(f"surface {s.name!r} is not consistently oriented: orient it first (cellmesh.orient)")


def _is_sheet(s: _Surf) -> bool:
    """Whether ``s`` is an open, edge- and vertex-manifold, consistently oriented sheet."""
    e = np.sort(np.concatenate([s.faces[:, [0, 1]], s.faces[:, [1, 2]], s.faces[:, [2, 0]]]), axis=1)
    _, counts = np.unique(e, axis=0, return_counts=True)
    if not np.any(counts == 1) or np.any(counts > 2):
        return False
    d = np.concatenate([s.faces[:, [0, 1]], s.faces[:, [1, 2]], s.faces[:, [2, 0]]])
    _, c = np.unique(d, axis=0, return_counts=True)
    if np.any(c != 1):
        return False
    from .algorithms import info

    i = info(SurfaceMesh(s.vertices, s.faces.astype(np.uint32)), self_intersections=False)
    return i.n_nonmanifold_vertices == 0


def _check_intersections(surfs: list[_Surf]) -> None:
    from .algorithms import self_intersecting_pairs

    verts, faces, owner, offset = [], [], [], 0
    for k, s in enumerate(surfs):
        verts.append(s.vertices)
        faces.append(s.faces + offset)
        owner.append(np.full(len(s.faces), k))
        offset += len(s.vertices)
    owner = np.concatenate(owner)
    starts = np.cumsum([0] + [len(s.faces) for s in surfs])
    pairs = self_intersecting_pairs(SurfaceMesh(np.concatenate(verts), np.concatenate(faces)))
    if len(pairs) == 0:
        return
    i, j = int(pairs[0, 0]), int(pairs[0, 1])
    a, b = int(owner[i]), int(owner[j])
    fa = int(surfs[a].input_face_ids[i - starts[a]])
    fb = int(surfs[b].input_face_ids[j - starts[b]])
    if a == b:
        raise InvalidMeshError(
            f"{'open sheet' if surfs[a].sheet else 'surface'} {surfs[a].name!r} intersects itself ({len(pairs)} face pairs, e.g. faces {fa} and {fb} of "
            f"input {surfs[a].input_index}): remove self-intersections first (cellmesh.remove_self_intersections)"
        )
    n_between = int(np.sum(owner[pairs[:, 0]] != owner[pairs[:, 1]]))
    if surfs[a].sheet or surfs[b].sheet:
        if not surfs[a].sheet:
            a, b, fa, fb = b, a, fb, fa
        other = f"sheet {surfs[b].name!r}" if surfs[b].sheet else f"surface {surfs[b].name!r}"
        raise InvalidMeshError(
            f"open sheet {surfs[a].name!r} crosses {other} ({n_between} face pairs between them), e.g. face {fa} of "
            f"input {surfs[a].input_index} and face {fb} of input {surfs[b].input_index}: a sheet must lie inside one "
            "region (cellmesh.condition(..., open_sheets='keep') trims sheets back from the surfaces they reach)"
        )
    raise InvalidMeshError(
        f"surfaces {surfs[a].name!r} and {surfs[b].name!r} intersect ({n_between} face pairs between surfaces), "
        f"e.g. face {fa} of input {surfs[a].input_index} and face {fb} of input {surfs[b].input_index}"
    )


def _detect_nesting(surfs: list[_Surf]) -> None:
    """Set ``parent`` (smallest enclosing surface) and ``depth`` of each surface."""
    n = len(surfs)
    inside = np.zeros((n, n), bool)  # inside[i, j]: i lies inside j
    for j, t in enumerate(surfs):
        lo, hi = t.vertices.min(0), t.vertices.max(0)
        for i, s in enumerate(surfs):
            if i == j or s.volume >= t.volume:
                continue
            if np.any(s.vertices.min(0) < lo) or np.any(s.vertices.max(0) > hi):
                continue
            probe = s.vertices[:: max(1, len(s.vertices) // 7)][:8]
            w = winding_numbers(t.vertices, t.faces, probe)
            inside[i, j] = bool(np.median(w) > 0.5)
    for i, s in enumerate(surfs):
        enclosing = [j for j in range(n) if inside[i, j]]
        s.parent = min(enclosing, key=lambda j: surfs[j].volume) if enclosing else None
    for s in surfs:
        d, p = 0, s.parent
        while p is not None:
            d += 1
            p = surfs[p].parent
        s.depth = d


def _region_point(surfs: list[_Surf], k: int, tree, all_tri: np.ndarray, owner: np.ndarray) -> tuple[np.ndarray, float]:
    """A point inside region ``k`` (inside surface k, outside its children) far from every surface.

    Candidates are face centroids of surface k pushed inward along the face normal by a range of
    depths. A cheap test (the nearest face, by centroid, must be one of the region's own faces,
    seen from the right side) orders them; the candidates farthest from the surfaces are then
    confirmed with winding numbers and exact point-triangle distances, and the best confirmed one
    wins. GAMer's offset from one face, by contrast, lands outside thin domains.
    """
    s = surfs[k]
    children = [c for c in surfs if c.parent == k]
    child_ids = [i for i, c in enumerate(surfs) if c.parent == k]
    v, f = s.vertices, s.faces
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    ln = np.linalg.norm(n, axis=1)
    ok = ln > 0
    n[ok] /= ln[ok, None]
    cen = v[f].mean(axis=1)
    rng = np.random.default_rng(12345)
    pick = rng.choice(len(f), size=min(len(f), 384), replace=False) if len(f) > 384 else np.arange(len(f))
    pick = np.sort(pick[ok[pick]])
    diag = float(np.linalg.norm(v.max(0) - v.min(0)))
    depths = diag * np.geomspace(1e-4, 0.5, 28)
    cands = (cen[pick, None, :] - n[pick, None, :] * depths[None, :, None]).reshape(-1, 3)
    # cheap side test against the nearest face (by centroid)
    all_cen = all_tri.mean(axis=1)
    all_n = np.cross(all_tri[:, 1] - all_tri[:, 0], all_tri[:, 2] - all_tri[:, 0])
    approx, near = tree.query(cands)
    side = np.einsum("ij,ij->i", cands - all_cen[near], all_n[near])
    own = owner[near]
    plausible = ((own == k) & (side < 0)) | (np.isin(own, child_ids) & (side > 0))
    order = np.flatnonzero(plausible)[np.argsort(-approx[plausible], kind="stable")]
    order = np.concatenate([order, np.flatnonzero(~plausible)[np.argsort(-approx[~plausible], kind="stable")]])
    for start in range(0, min(len(order), 4096), 48):
        idx = order[start : start + 48]
        c = cands[idx]
        inn = winding_numbers(v, f, c) > 0.5
        for ch in children:
            if inn.any():
                inn &= winding_numbers(ch.vertices, ch.faces, c) < 0.5
        if inn.any():
            good = c[inn][:8]  # the farthest few by the sample distance; exact distances decide
            exact = _point_triangle_distances(good, all_tri)
            b = int(np.argmax(exact))
            return good[b], float(exact[b])
    raise InvalidMeshError(f"found no point inside the region of surface {s.name!r}: is it closed and oriented outward?")


# ----------------------------------------------------------------------------------------------
# enclosure


def _box_surface(lo: np.ndarray, hi: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned box from ``lo`` to ``hi`` with faces split into a grid of spacing about ``h``,
    outward counter-clockwise triangles, shared edges welded."""
    ext = hi - lo
    nd = np.clip(np.ceil(ext / h).astype(int), 1, 64)
    verts: dict[tuple, int] = {}
    vlist: list[np.ndarray] = []
    faces: list[tuple[int, int, int]] = []

    def vid(ijk):
        key = tuple(int(x) for x in ijk)
        if key not in verts:
            verts[key] = len(vlist)
            vlist.append(lo + ext * np.array(key) / nd)
        return verts[key]

    for axis in range(3):
        u, w = [a for a in range(3) if a != axis]
        for side in (0, 1):
            for i in range(nd[u]):
                for j in range(nd[w]):
                    quad = []
                    for di, dj in ((0, 0), (1, 0), (1, 1), (0, 1)):
                        ijk = [0, 0, 0]
                        ijk[axis] = side * nd[axis]
                        ijk[u] = i + di
                        ijk[w] = j + dj
                        quad.append(vid(ijk))
                    a, b, c, d = quad
                    # (u, w, axis) right-handed when (axis, u, w) is a cyclic order; flip otherwise
                    outward = (side == 1) == ((u - axis) % 3 == 1)
                    if outward:
                        faces += [(a, b, c), (a, c, d)]
                    else:
                        faces += [(a, c, b), (a, d, c)]
    return np.array(vlist), np.array(faces, dtype=np.int64)


def _sphere_surface(center: np.ndarray, radius: float, h: float) -> tuple[np.ndarray, np.ndarray]:
    from .datasets import icosphere

    k = 1
    while k < 6 and radius * 1.1 / (2 ** k) > h:  # icosahedron edge ≈ 1.05 r, halved per level
        k += 1
    s = icosphere(radius, k)
    return s.vertices + center, s.faces.astype(np.int64)


# ----------------------------------------------------------------------------------------------
# TetGen


@contextlib.contextmanager
def _silenced():
    """Send the C library's stdout/stderr to /dev/null (the tetgen package prints even with Q)."""
    import sys

    try:
        sys.stdout.flush()
        sys.stderr.flush()
    except Exception:
        pass
    saved = [os.dup(1), os.dup(2)]
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        os.dup2(devnull, 2)
        yield
    finally:
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in (*saved, devnull):
            os.close(fd)


def _run_tetgen(points, faces, markers, regions, holes, switches):
    try:
        import tetgen
    except ImportError:
        raise MissingDependencyError(
            "cellmesh.tetmesh needs TetGen through the separately installed (AGPL) tetgen package: "
            "pip install tetgen==0.8.4"
        ) from None
    with TETGEN_LOCK, _silenced():
        tg = tetgen.TetGen(np.ascontiguousarray(points, np.float64), np.ascontiguousarray(faces, np.int32),
                           np.ascontiguousarray(markers, np.int32))
        for rid, pt, vol in regions:
            tg.add_region(int(rid), [float(x) for x in pt], float(vol))
        for pt in holes:
            tg.add_hole([float(x) for x in pt])
        # TetGen writes 'tetgen-tmpfile_skipped.*' into the working directory when it fails:
        # run it in a scratch directory so nothing lands in the user's folder
        here = os.getcwd()
        try:
            with tempfile.TemporaryDirectory(prefix="cellmesh-tetgen-") as scratch:
                os.chdir(scratch)
                try:
                    nodes, tets, attr, _ = tg.tetrahedralize(switches=switches)
                finally:
                    os.chdir(here)
        except RuntimeError as e:
            raise TetgenError(f"TetGen failed with switches {switches!r}: {e}") from None
        trifaces = np.array(tg.trifaces, dtype=np.int64)
        trimarkers = np.array(tg.triface_markers, dtype=np.int32)
    return (np.array(nodes, np.float64), np.array(tets, np.int64), np.asarray(attr).reshape(-1),
            trifaces, trimarkers)


def _fmt(x: float) -> str:
    return repr(float(x)).rstrip("0").rstrip(".") if "e" not in repr(float(x)) else repr(float(x))


# ----------------------------------------------------------------------------------------------
# the public function


def tetmesh(
    surfaces: SurfaceMesh | Sequence[SurfaceMesh],
    *,
    names: Sequence[str] | None = None,
    holes: Sequence[int | str] = (),
    nesting: Mapping[str, str | None] | None = None,
    default_markers: Sequence[int] | None = None,
    input_default_markers: Sequence[int | None] | None = None,
    region_names: Mapping[int | str, str] | None = None,
    boundary_names: Mapping[int, str] | None = None,
    enclose: str | None = None,
    margin: float | None = None,
    enclose_marker: int | None = None,
    radius_edge: float = 1.4,
    min_dihedral: float = 10.0,
    max_volume: float | Mapping[int | str, float] | None = None,
    keep_surface: bool = True,
    optimize: bool = True,
    check_intersections: bool = True,
    switches: str | None = None,
    open_sheets: str = "embed",
) -> tuple[TetMesh, TetReport]:
    """Tetrahedralize the volume bounded by closed surfaces, with regions and boundary markers.

    Parameters
    ----------
    surfaces : SurfaceMesh or list of SurfaceMesh
        Closed, consistently oriented (outward), non-intersecting surfaces; each is split into its
        connected components (see the module docstring for names, region ids and markers).
    names : list of str, optional
        A name per input (components of one input get ``_0``, ``_1`` suffixes).
    holes : list of int or str
        Surfaces (component index in order, or name) whose inside is not meshed.
    nesting : mapping {surface name: parent name or None}, optional
        The nesting you expect; a difference from the detected nesting raises
        :class:`~cellmesh.InvalidMeshError` naming the surface.
    default_markers : list of int, optional
        Marker per surface (component order) for its faces with marker 0.
    input_default_markers : list of int or None, optional
        The same per input (every component of input ``i`` gets entry ``i``; ``None`` entries
        take the automatic default).
    region_names : mapping {region id or surface name: name}, optional
        Region names (default: the surface's name; ``"exterior"`` for the enclosure's region).
    boundary_names : mapping {marker: name}, optional
        Extra or overriding boundary marker names.
    enclose : {"box", "sphere"}, optional
        Add an outer boundary around everything so that the exterior becomes region 1.
    margin : float, optional
        Gap between the surfaces' bounding box and the enclosure (default: 20% of the largest extent).
    enclose_marker : int, optional
        Boundary marker of the enclosure (default: the next unused id).
    radius_edge : float
        TetGen's bound on circumradius / shortest edge (``-q``), default 1.4; 0 disables refinement.
    min_dihedral : float
        Target minimum dihedral angle in degrees (TetGen ``-q``'s second value and the optimizer's
        goal), default 10.
    max_volume : float or mapping {region id or surface name: float}, optional
        Largest tet volume, for all regions or per region (TetGen ``-a``).
    keep_surface : bool
        True (default): the surface triangles are kept exactly, no Steiner points on them (TetGen
        ``-Y``), so region volumes and boundary areas equal the input's to rounding. False lets
        TetGen split boundary triangles (within their planes) for better tets.
    optimize : bool
        Run cellmesh's sliver removal after TetGen (:func:`optimize_tets`: flips, edge removal,
        interior-vertex moves and interior vertex insertion; the boundary never changes).
    check_intersections : bool
        Check, before TetGen, that no two surfaces intersect (and none intersects itself).
    switches : str, optional
        Exact TetGen switches, overriding the ones built from the options (``Q`` is always added).
    open_sheets : {"embed", "refuse"}
        ``"embed"`` (default): open, manifold, oriented components lying inside a region become
        internal facets (see *Open sheets* in the module docstring; ``report.sheets`` lists them).
        ``"refuse"``: every open component is an error.

    Returns
    -------
    (TetMesh, TetReport)
        ``regions`` per tet, ``boundary_faces``/``boundary_markers`` for every input and enclosure
        triangle (oriented outward from the region whose surface they belong to), names in
        ``region_table``/``boundary_table``.

    Raises
    ------
    InvalidMeshError
        A surface is not closed or oriented, two surfaces intersect, an open sheet crosses a surface
        or lies in no region, the nesting is not the one given, or TetGen fails.
    MissingDependencyError
        The ``tetgen`` package is not installed.
    """
    t_start = time.perf_counter()
    if isinstance(surfaces, SurfaceMesh):
        surfaces = [surfaces]
    surfaces = list(surfaces)
    if not surfaces:
        raise InvalidArgumentError("tetmesh needs at least one surface")
    if enclose not in (None, "box", "sphere"):
        raise InvalidArgumentError(f"enclose must be 'box', 'sphere' or None, not {enclose!r}")
    if radius_edge < 0 or (0 < radius_edge < 1.0):
        raise InvalidArgumentError(f"radius_edge must be 0 (off) or at least 1.0, got {radius_edge}")
    if not 0 <= min_dihedral < 35:
        raise InvalidArgumentError(f"min_dihedral must be in [0, 35) degrees, got {min_dihedral}")

    if open_sheets not in ("embed", "refuse"):
        raise InvalidArgumentError(f"open_sheets must be 'embed' or 'refuse', not {open_sheets!r}")
    surfs = _split_surfaces(surfaces, names)
    sheets = [s for s in surfs if open_sheets == "embed" and _is_sheet(s)]
    for s in sheets:
        s.sheet = True
        s.area = float(_face_areas(s.vertices, s.faces).sum())
    surfs = [s for s in surfs if not s.sheet]
    if sheets and not surfs and not enclose:
        e = np.sort(np.concatenate([sheets[0].faces[:, [0, 1]], sheets[0].faces[:, [1, 2]], sheets[0].faces[:, [2, 0]]]), axis=1)
        nb = int(np.sum(np.unique(e, axis=0, return_counts=True)[1] == 1))
        raise InvalidMeshError(
            f"surface {sheets[0].name!r} is not a closed manifold ({nb} boundary edges) and there is no closed surface "
            "to embed it in as an internal sheet: condition it first (cellmesh.condition), give the surface it lies "
            "in, or enclose='box'")
    for s in surfs:
        _check_closed(s)
        vol = _signed_volume(s.vertices, s.faces)
        if vol <= 0:
            raise InvalidMeshError(
                f"surface {s.name!r} encloses a negative volume ({vol:.6g}): its faces point inward; orient it outward "
                "(cellmesh.orient)"
            )
        s.volume = vol
        s.area = float(_face_areas(s.vertices, s.faces).sum())
    if check_intersections:
        _check_intersections(surfs + sheets)
    _detect_nesting(surfs)
    by_name = {s.name: k for k, s in enumerate(surfs)}

    def surf_index(x) -> int:
        if isinstance(x, str):
            if x not in by_name:
                raise InvalidArgumentError(f"no surface named {x!r}; surfaces: {', '.join(by_name)}")
            return by_name[x]
        if not 0 <= int(x) < len(surfs):
            raise InvalidArgumentError(f"surface index {x} out of range (there are {len(surfs)} surfaces)")
        return int(x)

    if nesting is not None:
        for child, parent in nesting.items():
            c = surf_index(child)
            want = None if parent is None else surf_index(parent)
            got = surfs[c].parent
            if got != want:
                have = "no surface" if got is None else repr(surfs[got].name)
                said = "no surface" if want is None else repr(surfs[want].name)
                raise InvalidMeshError(f"surface {surfs[c].name!r} lies directly inside {have}, but the nesting given says {said}")
    for h in holes:
        surfs[surf_index(h)].hole = True
    sheet_parent = [_sheet_parent(sh, surfs, bool(enclose)) for sh in sheets]

    # --- region ids: outermost first (depth), input order within a depth
    order = sorted(range(len(surfs)), key=lambda k: (surfs[k].depth, k))
    next_region = 2 if enclose else 1
    for k in order:
        if not surfs[k].hole:
            surfs[k].region = next_region
            next_region += 1

    # --- boundary markers
    used = set(int(x) for s in surfs for x in np.unique(s.markers)) - {0}
    if input_default_markers is not None and default_markers is None:
        if len(input_default_markers) != len(surfaces):
            raise InvalidArgumentError(f"input_default_markers has {len(input_default_markers)} entries for {len(surfaces)} inputs")
        default_markers = [input_default_markers[s.input_index] for s in surfs]
        if any(m is None for m in default_markers):  # fill the gaps automatically
            taken = used | {int(m) for m in default_markers if m is not None}
            free = 1
            for i, m in enumerate(default_markers):
                if m is None:
                    while free in taken:
                        free += 1
                    default_markers[i] = free
                    taken.add(free)
    if default_markers is not None:
        if len(default_markers) != len(surfs):
            raise InvalidArgumentError(f"default_markers has {len(default_markers)} entries for {len(surfs)} surfaces")
        for s, m in zip(surfs, default_markers):
            s.default_marker = int(m)
    else:
        free = 1
        for s in surfs:
            while free in used:
                free += 1
            s.default_marker = free
            used.add(free)
    used |= {s.default_marker for s in surfs}
    used |= set(int(x) for s in sheets for x in np.unique(s.markers)) - {0}
    free = 1
    for s in sheets:
        if np.any(s.markers == 0):
            while free in used:
                free += 1
            s.default_marker = free
            used.add(free)
    all_used = used | {s.default_marker for s in surfs + sheets}
    btable = MarkerTable()
    for s in surfs:
        for m in surfaces[s.input_index].marker_table:
            btable.set(m.id, m.name, m.color)
    for s in sheets:
        for m in surfaces[s.input_index].marker_table:
            btable.set(m.id, m.name, m.color)
    for s in surfs + sheets:
        if np.any(s.markers == 0) and s.default_marker not in btable:
            btable.set(s.default_marker, s.name)

    # --- assemble the PLC
    verts = [s.vertices for s in surfs]
    faces, marks, offset = [], [], 0
    for s in surfs:
        faces.append(s.faces + offset)
        marks.append(np.where(s.markers == 0, s.default_marker, s.markers).astype(np.int32))
        offset += len(s.vertices)
    allv = np.concatenate(verts)
    lo, hi = allv.min(0), allv.max(0)
    ext = float(np.max(hi - lo))
    mean_edge = float(np.mean(np.concatenate([
        np.linalg.norm(s.vertices[s.faces[:, 1]] - s.vertices[s.faces[:, 0]], axis=1) for s in surfs])))
    enc_marker = None
    if enclose:
        gap = 0.2 * ext if margin is None else float(margin)
        if gap <= 0:
            raise InvalidArgumentError(f"margin must be positive, got {gap}")
        enc_marker = int(enclose_marker) if enclose_marker is not None else max(all_used | {0}) + 1
        h = max(3 * mean_edge, (ext + 2 * gap) / 48)
        if enclose == "box":
            ev, ef = _box_surface(lo - gap, hi + gap, h)
        else:
            c = 0.5 * (lo + hi)
            ev, ef = _sphere_surface(c, 0.5 * float(np.linalg.norm(hi - lo)) + gap, h)
        faces.append(ef + offset)
        marks.append(np.full(len(ef), enc_marker, np.int32))
        verts.append(ev)
        offset += len(ev)
        if enc_marker not in btable:
            btable.set(enc_marker, "enclosure")
    if boundary_names:
        for k, v in boundary_names.items():
            btable.set(int(k), str(v))
    n_enclosure = len(faces[-1]) if enclose else 0
    # open sheets last: internal facets of the PLC
    for sh in sheets:
        faces.append(sh.faces + offset)
        marks.append(np.where(sh.markers == 0, sh.default_marker, sh.markers).astype(np.int32))
        verts.append(sh.vertices)
        offset += len(sh.vertices)
    plc_v = np.concatenate(verts)
    plc_f = np.concatenate(faces)
    plc_m = np.concatenate(marks)

    # --- region points
    from scipy.spatial import cKDTree

    all_tri = plc_v[plc_f]
    owner = np.concatenate([np.full(len(s.faces), k) for k, s in enumerate(surfs)]
                           + ([np.full(n_enclosure, -1)] if enclose else [])
                           + [np.full(len(sh.faces), -2) for sh in sheets])
    tree = cKDTree(all_tri.mean(axis=1))
    rpoints: dict[int, tuple[np.ndarray, float]] = {}
    for k, s in enumerate(surfs):
        rpoints[k] = _region_point(surfs, k, tree, all_tri, owner)
    exterior_point = None
    if enclose:
        # the exterior: a point between the enclosure and the surfaces' bounding box
        cands = np.array([[lo[0] - 0.5 * gap, 0.5 * (lo[1] + hi[1]), 0.5 * (lo[2] + hi[2])]])
        if enclose == "sphere":
            cands = np.array([0.5 * (lo + hi) + np.array([0.5 * float(np.linalg.norm(hi - lo)) + 0.5 * gap, 0, 0])])
        exterior_point = (cands[0], float(_point_triangle_distances(cands, all_tri)[0]))

    # --- region and volume constraints
    rnames: dict[int, str] = {}
    if enclose:
        rnames[1] = "exterior"
    for s in surfs:
        if s.region is not None:
            rnames[s.region] = s.name
    if region_names:
        for k, v in region_names.items():
            rid = surfs[surf_index(k)].region if isinstance(k, str) else int(k)
            if rid is None:
                raise InvalidArgumentError(f"surface {k!r} is a hole: it has no region to name")
            rnames[rid] = str(v)
    per_region_vol: dict[int, float] = {}
    global_vol = None
    if isinstance(max_volume, Mapping):
        for k, v in max_volume.items():
            rid = surfs[surf_index(k)].region if isinstance(k, str) else int(k)
            if rid is None or float(v) <= 0:
                raise InvalidArgumentError(f"max_volume: {k!r} has no region or a non-positive volume {v}")
            per_region_vol[rid] = float(v)
    elif max_volume is not None:
        if float(max_volume) <= 0:
            raise InvalidArgumentError(f"max_volume must be positive, got {max_volume}")
        global_vol = float(max_volume)
    regions = []
    if enclose:
        regions.append((1, exterior_point[0], per_region_vol.get(1, 0.0)))
    tg_holes = []
    for k, s in enumerate(surfs):
        if s.hole:
            tg_holes.append(rpoints[k][0])
        else:
            regions.append((s.region, rpoints[k][0], per_region_vol.get(s.region, 0.0)))

    if switches is None:
        sw = "pA"
        if radius_edge > 0:
            sw += f"q{_fmt(radius_edge)}/{_fmt(min_dihedral)}"
        if per_region_vol and not keep_surface:
            sw += "a"
        if global_vol is not None:
            sw += f"a{_fmt(global_vol)}"
        if keep_surface:
            sw += "Y"
        sw += "Q"
    else:
        sw = switches if "Q" in switches else switches + "Q"
        if "A" not in sw:
            sw = "A" + sw
    t0 = time.perf_counter()
    nodes, tets, attr, tri, trim = _run_tetgen(plc_v, plc_f, plc_m, regions, tg_holes, sw)
    if len(tets) == 0:
        raise TetgenError(f"TetGen returned no tets (switches {sw!r})")
    reg = np.rint(attr).astype(np.int32) if len(attr) == len(tets) else np.zeros(len(tets), np.int32)
    # TetGen ignores regional volume bounds together with -Y: enforce them by adding the centroids
    # of oversized tets as interior input points and meshing again (a few rounds)
    n_volume_rounds = 0
    if per_region_vol:
        extra = np.zeros((0, 3))
        for _ in range(16):
            P = nodes[tets]
            vol = np.abs(np.einsum("ij,ij->i", P[:, 1] - P[:, 0], np.cross(P[:, 2] - P[:, 0], P[:, 3] - P[:, 0]))) / 6
            limit = np.array([per_region_vol.get(int(r), np.inf) for r in range(int(reg.max()) + 1)])[reg]
            big = vol > limit
            if not big.any():
                break
            extra = np.concatenate([extra, P[big].mean(axis=1)])
            n_volume_rounds += 1
            nodes, tets, attr, tri, trim = _run_tetgen(np.concatenate([plc_v, extra]), plc_f, plc_m, regions, tg_holes, sw)
            reg = np.rint(attr).astype(np.int32) if len(attr) == len(tets) else np.zeros(len(tets), np.int32)
    t_tetgen = time.perf_counter() - t0

    # boundary faces: TetGen returns the subfaces with their facet markers; orient each one as the
    # matching input triangle (outward from the region of its own surface)
    bfaces, bmarks = _boundary_faces(nodes, tri, trim, plc_v, plc_f, plc_m, keep_surface)

    mesh = TetMesh(nodes, tets, reg, bfaces, bmarks, MarkerTable(rnames), btable)
    opt = {}
    if optimize:
        bound = per_region_vol or None
        if global_vol is not None:
            bound = {int(r): min(per_region_vol.get(int(r), np.inf), global_vol) for r in np.unique(reg)}
        mesh, orep = optimize_tets(mesh, min_dihedral=max(float(min_dihedral), 0.0), max_volume=bound)
        opt = orep.to_dict()
        nodes, tets, reg = mesh.vertices, mesh.tets, mesh.regions
    opt["volume_rounds"] = n_volume_rounds

    # --- measurements
    from .algorithms import tet_quality

    q = tet_quality(mesh)
    vols = q.volumes
    region_volumes = {int(r): float(vols[reg == r].sum()) for r in np.unique(reg)}
    expected_region_volumes: dict[int, float] = {}
    for k, s in enumerate(surfs):
        if s.region is None:
            continue
        expected_region_volumes[s.region] = s.volume - sum(c.volume for c in surfs if c.parent == k)
    if enclose:
        enc_vol = _signed_volume(ev, ef)
        expected_region_volumes[1] = enc_vol - sum(s.volume for s in surfs if s.parent is None)
    bareas = _face_areas(nodes, bfaces)
    boundary_areas = {int(m): float(bareas[bmarks == m].sum()) for m in np.unique(bmarks)}
    pareas = _face_areas(plc_v, plc_f)
    expected_boundary_areas = {int(m): float(pareas[plc_m == m].sum()) for m in np.unique(plc_m)}
    dih = q.dihedral_angles_deg
    mind = dih.min(axis=1) if len(dih) else np.zeros(0)
    tsurfs = []
    for k, s in enumerate(surfs):
        tsurfs.append(TetSurface(
            s.name, s.input_index, len(s.faces), s.volume, s.area,
            None if s.parent is None else surfs[s.parent].name, s.region, s.hole, s.default_marker,
            None if s.hole else [float(x) for x in rpoints[k][0]], rpoints[k][1]))
    report = TetReport(
        n_vertices=mesh.n_vertices,
        n_tets=mesh.n_tets,
        n_boundary_faces=len(bfaces),
        n_steiner_points=int(mesh.n_vertices - len(plc_v)),
        surfaces=tsurfs,
        region_names=dict(sorted(rnames.items())),
        boundary_names={m.id: m.name for m in btable},
        region_volumes=region_volumes,
        expected_region_volumes=dict(sorted(expected_region_volumes.items())),
        boundary_areas=boundary_areas,
        expected_boundary_areas=expected_boundary_areas,
        min_dihedral_deg=float(mind.min()),
        max_dihedral_deg=float(dih.max()),
        radius_ratio_min=float(q.radius_ratios.min()),
        fraction_radius_ratio_above_third=float(np.mean(q.radius_ratios > 1.0 / 3.0)),
        n_tets_below_min_dihedral=int(np.sum(mind < min_dihedral)),
        switches=sw,
        keep_surface=keep_surface,
        optimization=opt,
        tetgen_seconds=t_tetgen,
        seconds=time.perf_counter() - t_start,
        marker_regions_before=region_stats(plc_v, plc_f, plc_m, btable),
        marker_regions_after=region_stats(nodes, bfaces, bmarks, btable),
        sheets=[TetSheet(sh.name, sh.input_index, len(sh.faces), sh.area, _n_boundary_edges(sh.faces),
                         1 if p is None else surfs[p].region, None if p is None else surfs[p].name,
                         sorted(int(x) for x in np.unique(np.where(sh.markers == 0, sh.default_marker, sh.markers))),
                         sh.default_marker)
                for sh, p in zip(sheets, sheet_parent)],
    )
    return mesh, report


def _n_boundary_edges(faces: np.ndarray) -> int:
    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    return int(np.sum(np.unique(e, axis=0, return_counts=True)[1] == 1))


def _sheet_parent(sh: _Surf, surfs: list[_Surf], enclosed: bool) -> int | None:
    """The closed surface whose region the open sheet ``sh`` lies in (``None``: the exterior,
    only with an enclosure). Probed with winding numbers at a few of its face centroids (the
    exact intersection check has made sure it crosses no surface)."""
    cen = sh.vertices[sh.faces].mean(axis=1)
    probe = cen[:: max(1, len(cen) // 7)][:8]
    enclosing = []
    for j, t in enumerate(surfs):
        lo, hi = t.vertices.min(0), t.vertices.max(0)
        if np.any(probe.min(0) < lo) or np.any(probe.max(0) > hi):
            continue
        if np.median(winding_numbers(t.vertices, t.faces, probe)) > 0.5:
            enclosing.append(j)
    parent = min(enclosing, key=lambda j: surfs[j].volume) if enclosing else None
    if parent is not None and surfs[parent].hole:
        raise InvalidMeshError(f"open sheet {sh.name!r} lies inside surface {surfs[parent].name!r}, which is a hole "
                               "(not meshed): it cannot be embedded")
    if parent is None and not enclosed:
        raise InvalidMeshError(f"open sheet {sh.name!r} lies inside no closed surface, so no region holds it: give "
                               "the surface it lies in, or enclose='box'")
    return parent


def _boundary_faces(nodes, tri, trim, plc_v, plc_f, plc_m, keep_surface):
    """Boundary triangles and markers, each oriented like the input face it lies on."""
    n = len(plc_v)
    if keep_surface and len(tri) == len(plc_f) and len(nodes) >= n and np.array_equal(nodes[:n], plc_v):
        # with -Y the input vertices keep their indices and the subfaces are the input triangles
        a = np.sort(tri, axis=1)
        b = np.sort(plc_f, axis=1)
        if np.array_equal(np.unique(a, axis=0), np.unique(b, axis=0)):
            return plc_f.copy(), plc_m.copy()
    # general case: orient each output triangle like the input face whose plane it lies in (the
    # nearest input face centroid with the same marker)
    from scipy.spatial import cKDTree

    out = tri.copy()
    cen_in = plc_v[plc_f].mean(axis=1)
    n_in = np.cross(plc_v[plc_f[:, 1]] - plc_v[plc_f[:, 0]], plc_v[plc_f[:, 2]] - plc_v[plc_f[:, 0]])
    n_out = np.cross(nodes[tri[:, 1]] - nodes[tri[:, 0]], nodes[tri[:, 2]] - nodes[tri[:, 0]])
    cen_out = nodes[tri].mean(axis=1)
    tree = cKDTree(cen_in)
    _, nn = tree.query(cen_out, k=min(8, len(cen_in)))
    nn = np.atleast_2d(nn)
    for i in range(len(tri)):
        cand = nn[i]
        same = cand[plc_m[cand] == trim[i]]
        j = same[0] if len(same) else cand[0]
        if np.dot(n_out[i], n_in[j]) < 0:
            out[i] = out[i][[0, 2, 1]]
    return out, trim.copy()
