"""Marking boundary regions: :func:`mark` names a set of faces (a PSD, a contact site) with a marker
id, and :func:`marker_regions` measures every marked region (faces, area, boundary length).

Faces are chosen by selectors (:mod:`cellmesh.select`): near a traced patch mesh, next to voxels
of a label in a label volume, inside a shape, or explicit indices. ``mark`` takes them as keywords
(``near=``, ``labels=``, ``inside=``, ``faces=``), combined by ``combine="and"`` (intersection, the
default) or ``"or"`` (union), or as one selector expression (``select=``) built with ``|``, ``&``,
``-`` and ``~``. The selection is then post-processed in this order: ``grow`` rings, ``shrink``
rings (grow then shrink closes small gaps), ``smooth_boundary``.

Safety: an id (or a name) that already exists is refused unless ``overwrite=True``, which first
unmarks the faces of the old region; a selection without faces is an error naming the selector;
the input mesh is never modified.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np

from . import select as _sel
from .exceptions import InvalidArgumentError
from .mesh import MarkerTable, SurfaceMesh

__all__ = ["RegionStats", "MarkReport", "mark", "marker_regions", "region_stats", "format_region_changes"]


@dataclass(frozen=True)
class RegionStats:
    """One marked region: its name (``None`` when the id is not in the marker table), face count,
    area and boundary length (mesh units). The boundary is every edge with a face of the region on
    one side and a face of another marker, or no face, on the other."""

    name: str | None
    faces: int
    area: float
    boundary_length: float


def region_stats(vertices: np.ndarray, faces: np.ndarray, markers: np.ndarray,
                 table: MarkerTable | None = None) -> dict[int, RegionStats]:
    """:class:`RegionStats` of every non-zero marker of a triangle set, and of every id in
    ``table`` (with zero faces when none carries it), by id in ascending order."""
    from . import _core

    markers = np.ascontiguousarray(markers, dtype=np.int32).ravel()
    if table is not None and len(table) == 0 and not markers.any():
        return {}
    measured = _core.region_measures(np.ascontiguousarray(vertices, dtype=np.float64),
                                     np.ascontiguousarray(faces, dtype=np.uint32).reshape(-1, 3), markers)
    found = {int(i): (n, a, b) for i, n, a, b in measured}
    ids = set(found) | ({m.id for m in table} if table is not None else set())
    return {i: RegionStats(None if table is None else table.name_of(i), *found.get(i, (0, 0.0, 0.0)))
            for i in sorted(ids) if i != 0}


def marker_regions(mesh: SurfaceMesh) -> dict[int, RegionStats]:
    """Every marked region of ``mesh`` (non-zero markers and ids of its marker table) by id:
    :class:`RegionStats` ``(name, faces, area, boundary_length)``."""
    return region_stats(mesh.vertices, mesh.faces, mesh.markers, mesh.marker_table)


def format_region_changes(before: Mapping[int, RegionStats], after: Mapping[int, RegionStats]) -> list[str]:
    """One line per marked region: faces, area and boundary length before → after (for summaries)."""
    lines = []
    for i in sorted(set(before) | set(after)):
        b, a = before.get(i), after.get(i)
        name = (a or b).name
        head = f"marker {i}" + (f" ({name})" if name else "")
        if b is None:
            lines.append(f"{head}: new, {a.faces} faces, area {a.area:.4g}")
        elif a is None or a.faces == 0:
            lines.append(f"{head}: LOST, {b.faces} faces, area {b.area:.4g} → none" if b.faces else f"{head}: no faces")
        else:
            change = f" ({100 * (a.area / b.area - 1):+.2f}%)" if b.area > 0 else ""
            lines.append(f"{head}: {b.faces} → {a.faces} faces, area {b.area:.4g} → {a.area:.4g}{change}, "
                         f"boundary {b.boundary_length:.4g} → {a.boundary_length:.4g}")
    return lines


@dataclass(frozen=True)
class MarkReport:
    """What :func:`mark` did.

    ``regions`` holds the :class:`RegionStats` of each region marked (by id); ``n_faces``, ``area``
    and ``boundary_length`` are their totals. ``selector`` describes the selection;
    ``faces_selected`` counts faces before ``grow`` / ``shrink`` / ``smooth_boundary``, which
    added ``faces_grown``, removed ``faces_shrunk`` and flipped ``faces_smoothed`` faces.
    ``faces_taken`` counts, by their former marker id, faces that carried another marker;
    ``ids_removed`` lists table ids left without faces by the marking (dropped from the table);
    ``overwritten`` lists the existing ids replaced because ``overwrite=True``.
    ``marker_regions_before`` / ``marker_regions_after`` describe every region of the input and
    the output.
    """

    regions: dict[int, RegionStats]
    selector: str
    n_faces: int
    area: float
    boundary_length: float
    faces_selected: int = 0
    faces_grown: int = 0
    faces_shrunk: int = 0
    faces_smoothed: int = 0
    faces_taken: dict[int, int] = field(default_factory=dict)
    ids_removed: list[int] = field(default_factory=list)
    overwritten: list[int] = field(default_factory=list)
    marker_regions_before: dict[int, RegionStats] = field(default_factory=dict)
    marker_regions_after: dict[int, RegionStats] = field(default_factory=dict)


# ----------------------------------------------------------------------------------------------
# face adjacency


def _vertex_incidence(mesh: SurfaceMesh):
    """Sparse face × vertex incidence (m × n, 0/1)."""
    from scipy.sparse import csr_matrix

    m = mesh.n_faces
    rows = np.repeat(np.arange(m), 3)
    return csr_matrix((np.ones(3 * m, dtype=np.int32), (rows, mesh.faces.ravel().astype(np.int64))),
                      shape=(m, mesh.n_vertices))


def _grow(mask: np.ndarray, incidence, rings: int) -> np.ndarray:
    """Add ``rings`` vertex rings: every face sharing a vertex with the region, ``rings`` times."""
    for _ in range(rings):
        verts = (incidence.T @ mask.astype(np.int32)) > 0
        mask = (incidence @ verts.astype(np.int32)) > 0
    return mask


def _edge_neighbours(mesh: SurfaceMesh):
    """Sparse face × face matrix: 1 where two faces share an edge (any number of faces per edge)."""
    from scipy.sparse import coo_matrix

    f = mesh.faces.astype(np.int64)
    e = np.sort(np.stack([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]], axis=1).reshape(-1, 2), axis=1)
    owner = np.repeat(np.arange(mesh.n_faces), 3)
    keep = e[:, 0] != e[:, 1]
    e, owner = e[keep], owner[keep]
    _, inv = np.unique(e, axis=0, return_inverse=True)
    inv = inv.ravel()
    order = np.argsort(inv, kind="stable")
    inv, owner = inv[order], owner[order]
    # all pairs of faces per edge: edges are short lists, so pair consecutive runs
    starts = np.flatnonzero(np.r_[True, inv[1:] != inv[:-1]])
    counts = np.diff(np.r_[starts, len(inv)])
    rows, cols = [], []
    for k in range(2, int(counts.max(initial=0)) + 1):
        s = starts[counts == k]
        for i in range(k):
            for j in range(k):
                if i != j:
                    rows.append(owner[s + i])
                    cols.append(owner[s + j])
    if rows:
        r, c = np.concatenate(rows), np.concatenate(cols)
    else:
        r = c = np.zeros(0, dtype=np.int64)
    adj = coo_matrix((np.ones(len(r), dtype=np.int32), (r, c)), shape=(mesh.n_faces, mesh.n_faces)).tocsr()
    adj.data[:] = 1
    return adj


def _smooth_boundary(mask: np.ndarray, adj) -> tuple[np.ndarray, int]:
    """Straighten a region's border: repeatedly add the faces outside it with at least two (and
    more than half) of their edge-neighbours inside, then remove the faces inside with at least two
    (and more than half) outside. Each such flip shortens the border by at least one edge, so
    this ends; a removal pass that would empty the region is not applied."""
    degree = np.asarray(adj.sum(axis=1)).ravel()
    flipped = np.zeros(len(mask), dtype=bool)
    for _ in range(10 * len(mask) + 1):
        n_in = adj @ mask.astype(np.int32)
        add = ~mask & (n_in >= 2) & (2 * n_in > degree)
        mask = mask | add
        n_in = adj @ mask.astype(np.int32)
        n_out = degree - n_in
        remove = mask & (n_out >= 2) & (2 * n_out > degree)
        if remove.sum() == mask.sum():
            remove[:] = False
        mask = mask & ~remove
        flipped ^= add | remove
        if not add.any() and not remove.any():
            break
    return mask, int(flipped.sum())


# ----------------------------------------------------------------------------------------------
# the verb


def _color(color):
    if color is None:
        return None
    if isinstance(color, str):
        s = color.lstrip("#")
        if len(s) not in (6, 8):
            raise InvalidArgumentError(f"colour {color!r}: expected #rrggbb, #rrggbbaa or r,g,b[,a] in 0..1")
        try:
            c = [int(s[i:i + 2], 16) / 255.0 for i in range(0, len(s), 2)]
        except ValueError:
            raise InvalidArgumentError(f"colour {color!r}: not hexadecimal") from None
    else:
        c = [float(x) for x in color]
    if len(c) == 3:
        c.append(1.0)
    if len(c) != 4 or not all(0.0 <= x <= 1.0 for x in c):
        raise InvalidArgumentError(f"colour {color!r}: expected 3 or 4 numbers in 0..1")
    return tuple(c)


def _build_selector(near, distance, labels, label, voxel_size, unit, mesh_unit, origin, inside, faces, select,
                    combine):
    parts: list[_sel.Selector] = []
    if select is not None:
        parts.append(_sel._check(select))
    if near is not None:
        parts.append(_sel.near(near, distance))
    elif distance is not None:
        raise InvalidArgumentError("distance belongs to near=; give near= too")
    if labels is not None:
        parts.append(_sel.labels(labels, label, voxel_size=voxel_size, unit=unit, mesh_unit=mesh_unit,
                                 origin=origin))
    elif label is not None:
        raise InvalidArgumentError("label belongs to labels=; give labels= (a label volume) too")
    if inside is not None:
        if isinstance(inside, _sel.Selector):
            parts.append(inside)
        elif isinstance(inside, str):
            parts.append(_sel.parse_shape(inside))
        elif isinstance(inside, Mapping):
            parts.append(_sel.inside(**inside))
        else:
            raise InvalidArgumentError("inside must be a shape string ('sphere:x,y,z,r', 'box:...', 'plane:...'), "
                                       "a dict like {'sphere': (centre, r)}, or cellmesh.select.inside(...)")
    if faces is not None:
        parts.append(faces if isinstance(faces, _sel.Selector) else _sel.faces(faces))
    if not parts:
        raise InvalidArgumentError("mark: give at least one selector (near=, labels=, inside=, faces= or select=)")
    if combine not in ("and", "or"):
        raise InvalidArgumentError(f"combine must be 'and' or 'or', got {combine!r}")
    expr = parts[0]
    for p in parts[1:]:
        expr = (expr & p) if combine == "and" else (expr | p)
    return expr


def _check_id(i) -> int:
    try:
        v = int(i)
    except (TypeError, ValueError):
        raise InvalidArgumentError(f"id must be a positive integer, got {i!r}") from None
    if v != i or v <= 0 or v > np.iinfo(np.int32).max:
        raise InvalidArgumentError(f"id must be a positive 32-bit integer (0 means unmarked), got {i!r}")
    return v


def _existing_ids(mesh: SurfaceMesh) -> set[int]:
    return {int(x) for x in np.unique(mesh.markers) if x != 0} | {m.id for m in mesh.marker_table}


def _claim(out: SurfaceMesh, mid: int, name: str, overwrite: bool, existing: set[int], overwritten: list[int]):
    """Check that ``mid`` and ``name`` are free (or free them with ``overwrite``)."""
    holder = out.marker_table.id_of(name)
    clash = [x for x in (mid, holder) if x is not None and x in existing]
    if clash and not overwrite:
        if mid in existing:
            old = out.marker_table.name_of(mid)
            raise InvalidArgumentError(
                f"marker id {mid} already exists ({'called ' + repr(old) if old else 'unnamed'}, "
                f"{int(np.sum(out.markers == mid))} faces); pick another id or pass overwrite=True (--overwrite)")
        raise InvalidArgumentError(
            f"the name {name!r} already belongs to marker id {holder}; pick another name or pass overwrite=True "
            "(--overwrite)")
    for x in dict.fromkeys(clash):
        out.markers[out.markers == x] = 0
        if x in out.marker_table:
            out.marker_table._by_id.pop(x)
        overwritten.append(int(x))


def mark(
    mesh: SurfaceMesh,
    *,
    name: str | None = None,
    id: int | None = None,
    select: _sel.Selector | None = None,
    near=None,
    distance: float | None = None,
    labels=None,
    label=None,
    voxel_size=(1.0, 1.0, 1.0),
    unit: str | None = None,
    mesh_unit: str = "um",
    origin=(0.0, 0.0, 0.0),
    inside=None,
    faces=None,
    combine: str = "and",
    priority: Sequence[str] | None = None,
    grow: int = 0,
    shrink: int = 0,
    smooth_boundary: bool = False,
    overwrite: bool = False,
    color=None,
):
    """Mark the selected faces of ``mesh`` with marker ``id`` called ``name``.

    Returns a :class:`~cellmesh.Conditioned` ``(mesh, MarkReport)``; the input is not modified.

    Parameters
    ----------
    name, id : str, int
        The region's name and marker id (a positive int32). With ``faces`` a ``{name: indices}``
        mapping, ``name`` is not given and ``id`` is the first id (default: one more than the
        largest id in use); regions get consecutive ids in the mapping's order.
    select : Selector, optional
        A selector expression (:mod:`cellmesh.select`), e.g.
        ``select.near(patch) | select.inside(sphere=((0, 0, 0), 1)) - select.faces([3])``.
    near, distance
        ``near``: a patch :class:`~cellmesh.SurfaceMesh` or mesh path; see :func:`cellmesh.select.near`.
    labels, label, voxel_size, unit, mesh_unit, origin
        ``labels``: a 3-D integer array or a ``.npy``/TIFF path; see :func:`cellmesh.select.labels`
        (voxel ``(i, j, k)`` is centred at ``origin + (i, j, k) * voxel_size``).
    inside : str, dict or Selector, optional
        ``"sphere:x,y,z,r"``, ``"box:x0,y0,z0,x1,y1,z1"``, ``"plane:px,py,pz,nx,ny,nz"`` (the side the
        normal points to), or ``{"sphere": (centre, r)}`` etc.
    faces : indices, boolean mask, or mapping {name: indices}
        Explicit faces. A mapping marks every named region (as in a ``*.regions.json`` file);
        overlapping regions are an error naming them unless ``priority`` lists names, the earlier
        winning; names not listed rank after those listed, and two unlisted regions that overlap
        are still an error.
    combine : {"and", "or"}
        How the keyword selectors (and ``select``) combine: intersection (default) or union.
    grow, shrink : int
        Rings to add, then to remove (one ring: every face sharing a vertex with the region, or,
        for shrinking, with its complement). Named regions grow only into faces none of them
        selected, so they do not overlap.
    smooth_boundary : bool
        Straighten the border: flip faces most of whose edge-neighbours (at least two) lie on the
        other side, until none is left; never empties the region.
    overwrite : bool
        Replace an existing region with this id or name (its faces are unmarked first) instead of
        failing.
    color : RGB(A) in 0..1 or "#rrggbb", optional
        Stored in the marker table.

    Raises
    ------
    InvalidArgumentError
        An id or name that exists (without ``overwrite``), a selection without faces (naming the
        selector and what each part selected), overlapping named regions, bad options.
    """
    from .conditioning import Conditioned

    for k, v in (("grow", grow), ("shrink", shrink)):
        if int(v) != v or v < 0:
            raise InvalidArgumentError(f"{k} must be a non-negative integer, got {v!r}")
    rgba = _color(color)
    before = marker_regions(mesh)
    out = SurfaceMesh(mesh.vertices, mesh.faces, mesh.markers, mesh.marker_table)
    existing = _existing_ids(mesh)
    overwritten: list[int] = []

    if isinstance(faces, Mapping):
        if name is not None:
            raise InvalidArgumentError("with faces={name: indices} the names come from the mapping; leave name out")
        others = [k for k, v in (("near", near), ("labels", labels), ("inside", inside), ("select", select))
                  if v is not None]
        if others:
            raise InvalidArgumentError(f"faces={{name: indices}} marks named regions; it cannot be combined with {others[0]}=")
        targets = _named_regions(mesh, faces, priority)
        first = _check_id(id) if id is not None else max(existing | {0}) + 1
        plan = [(_check_id(first + k), nm, m) for k, (nm, m) in enumerate(targets)]
        description = f"faces({len(plan)} named regions)"
        selected = sum(int(m.sum()) for _, _, m in plan)
    else:
        if name is None or id is None:
            raise InvalidArgumentError("mark: give name= and id= of the region")
        if priority is not None:
            raise InvalidArgumentError("priority applies to faces={name: indices} only")
        expr = _build_selector(near, distance, labels, label, voxel_size, unit, mesh_unit, origin, inside, faces,
                               select, combine)
        counts: list = []
        m = expr._evaluate(mesh, counts)
        description = repr(expr)
        if not m.any():
            parts = "; ".join(f"{d} selects {c}" for d, c in counts) if len(counts) > 1 else ""
            raise InvalidArgumentError(f"mark: {description} selects no faces of the mesh ({mesh.n_faces} faces)"
                                       + (f" ({parts})" if parts else ""))
        plan = [(_check_id(id), str(name), m)]
        selected = int(m.sum())

    grown = shrunk = smoothed = 0
    if grow or shrink or smooth_boundary:
        incidence = _vertex_incidence(mesh) if (grow or shrink) else None
        adj = _edge_neighbours(mesh) if smooth_boundary else None
        new_plan = []
        claimed = np.zeros(mesh.n_faces, dtype=bool)
        for _, _, m in plan:
            claimed |= m
        for mid, nm, m in plan:
            m0 = m
            if grow:  # into faces no other region of this call selected
                m = _grow(m, incidence, int(grow)) & (m0 | ~claimed)
                grown += int((m & ~m0).sum())
            if shrink:
                m1 = m
                m = ~_grow(~m, incidence, int(shrink))
                shrunk += int((m1 & ~m).sum())
                if not m.any():
                    raise InvalidArgumentError(f"mark: shrinking {nm!r} by {shrink} rings leaves no faces "
                                               f"({int(m1.sum())} before); use a smaller shrink")
            if smooth_boundary:
                m, k = _smooth_boundary(m, adj)
                smoothed += k
            new_plan.append((mid, nm, m))
        plan = new_plan

    taken: dict[int, int] = {}
    for mid, nm, m in plan:
        _claim(out, mid, nm, overwrite, existing, overwritten)
    for mid, nm, m in plan:
        old = out.markers[m]
        for o, c in zip(*np.unique(old[(old != 0) & (old != mid)], return_counts=True)):
            taken[int(o)] = taken.get(int(o), 0) + int(c)
        out.markers[m] = mid
        out.marker_table.set(mid, nm, rgba)
    left = {int(x) for x in np.unique(out.markers)}
    removed = sorted(i for i in existing if i not in left and i in out.marker_table
                     and np.any(mesh.markers == i) and i not in {p[0] for p in plan})
    for i in removed:
        out.marker_table._by_id.pop(i)
    after = marker_regions(out)
    regions = {mid: after[mid] for mid, _, _ in plan}
    report = MarkReport(
        regions=regions, selector=description,
        n_faces=sum(r.faces for r in regions.values()), area=sum(r.area for r in regions.values()),
        boundary_length=sum(r.boundary_length for r in regions.values()),
        faces_selected=selected, faces_grown=grown, faces_shrunk=shrunk, faces_smoothed=smoothed,
        faces_taken=dict(sorted(taken.items())), ids_removed=removed, overwritten=sorted(set(overwritten)),
        marker_regions_before=before, marker_regions_after=after,
    )
    return Conditioned(out, report)


def _named_regions(mesh: SurfaceMesh, groups: Mapping, priority) -> list[tuple[str, np.ndarray]]:
    """``[(name, mask)]`` in mapping order, overlaps resolved by ``priority`` (earlier wins)."""
    if not groups:
        raise InvalidArgumentError("faces: the mapping {name: indices} is empty")
    masks = []
    for nm, idx in groups.items():
        m = _sel.faces(idx, name=repr(str(nm))).mask(mesh)
        if not m.any():
            raise InvalidArgumentError(f"faces: region {str(nm)!r} lists no faces")
        masks.append((str(nm), m))
    prio = [str(p) for p in (priority or [])]
    unknown = [p for p in prio if p not in groups]
    if unknown:
        raise InvalidArgumentError(f"priority names {unknown[0]!r}, which is not a region of the mapping "
                                   f"({', '.join(map(str, groups))})")
    rank = {nm: prio.index(nm) if nm in prio else None for nm, _ in masks}
    for i in range(len(masks)):
        for j in range(i + 1, len(masks)):
            (a, ma), (b, mb) = masks[i], masks[j]
            both = ma & mb
            if not both.any():
                continue
            ra, rb = rank[a], rank[b]
            if ra is None and rb is None:
                raise InvalidArgumentError(
                    f"faces: regions {a!r} and {b!r} overlap in {int(both.sum())} faces (first: face "
                    f"{int(np.argmax(both))}); pass priority (--priority {a},{b}) to say which wins")
            a_wins = rb is None or (ra is not None and ra < rb)
            if a_wins:
                masks[j] = (b, mb & ~ma)
            else:
                masks[i] = (a, ma & ~mb)
    for nm, m in masks:
        if not m.any():
            raise InvalidArgumentError(f"faces: region {nm!r} keeps no faces after the priority {','.join(prio)}")
    return masks
