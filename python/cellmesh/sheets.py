"""Open sheets: open components that enclose no volume (a membrane traced as a single layer).

The default pipeline drops them (a sheet cannot become a closed surface). With
``cellmesh.condition(mesh, open_sheets="keep")`` they are kept through the whole path:

- :func:`prepare_sheets` (after repair) removes a sheet's own self-intersections and trims it
  where it reaches a closed surface, so that every sheet lies in one region, at least ``gap``
  local edge lengths away from every closed surface (the part beyond the cut, the side of each
  closed surface the sheet mostly lies on, is removed and its area reported);
- :func:`cellmesh.remesh` remeshes the sheets with everything else, their open boundary kept as a
  constrained curve;
- :func:`cellmesh.verify` (``allow_open_sheets=True``) checks the closed part as usual and each
  sheet for being manifold, oriented and free of intersections;
- :func:`cellmesh.tetmesh` embeds a sheet lying inside a region as internal facets, with its
  face markers as facet markers.

:func:`find_open_sheets` lists the open components of any mesh.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .mesh import SurfaceMesh

__all__ = ["OpenSheet", "SheetPreparation", "find_open_sheets", "prepare_sheets", "untangle_sheets", "edge_components"]


@dataclass(frozen=True)
class OpenSheet:
    """One open component of a mesh.

    ``component`` is its index among the mesh's edge-connected components (ordered by their
    smallest face id); ``faces`` its face ids (int64); ``area`` and ``boundary_length`` in mesh
    units; ``n_boundary_loops`` the closed curves its boundary edges form; ``markers`` the face
    markers it carries.
    """

    component: int
    faces: np.ndarray = field(repr=False)
    n_faces: int
    area: float
    n_boundary_edges: int
    n_boundary_loops: int
    boundary_length: float
    markers: list

    def to_dict(self) -> dict:
        """JSON-ready fields (without the face list)."""
        return {"component": self.component, "n_faces": self.n_faces, "area": self.area,
                "n_boundary_edges": self.n_boundary_edges, "n_boundary_loops": self.n_boundary_loops,
                "boundary_length": self.boundary_length, "markers": list(self.markers)}


@dataclass(frozen=True)
class SheetPreparation:
    """What :func:`prepare_sheets` did.

    ``gap`` is the clearance kept from closed surfaces (mesh units); ``area_before`` /
    ``area_after`` the sheets' total area; ``area_trimmed`` what the cut removed beyond the
    clearance (``area_before - area_after`` also counts the self-intersection patches);
    ``self_intersecting_pairs_removed`` the sheets' own intersecting face pairs resolved;
    ``edges_cut`` sheet edges the cut crossed; ``vertices_pushed`` sheet vertices away from the
    sheet's border that came nearer than ``gap`` to a closed surface (or crossed it) and were moved
    off it to the clearance instead of cutting a hole;
    ``specks_dropped`` pieces the cut left below 1e-3 of their sheet's area; ``pairs_left`` face
    pairs of a sheet that still intersect something (0 on success).
    """

    n_sheets: int
    gap: float
    area_before: float
    area_after: float
    area_trimmed: float
    faces_before: int
    faces_after: int
    self_intersecting_pairs_removed: int
    edges_cut: int
    vertices_pushed: int
    specks_dropped: int
    trim_rounds: int
    pairs_left: int
    #: (set by the pipeline) intersecting pairs within a sheet left by the remesh and removed
    pairs_untangled_after_remesh: int = 0


# ----------------------------------------------------------------------------------------------
# components and boundaries


def _edges(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unique undirected edges, the edge of every face corner (m×3) and each edge's face count."""
    f = np.asarray(faces, dtype=np.int64)
    e = np.sort(np.stack([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]], axis=1).reshape(-1, 2), axis=1)
    uniq, inv, counts = np.unique(e, axis=0, return_inverse=True, return_counts=True)
    return uniq, inv.reshape(-1, 3), counts


def edge_components(faces: np.ndarray) -> np.ndarray:
    """Component label of every face, faces joined through shared edges; labels are numbered by
    each component's smallest face id (0, 1, ...)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    m = len(faces)
    if m == 0:
        return np.zeros(0, dtype=np.int64)
    _, fe, _ = _edges(faces)
    rows = np.repeat(np.arange(m), 3)
    g = coo_matrix((np.ones(3 * m), (rows, fe.ravel())), shape=(m, int(fe.max()) + 1)).tocsr()
    adj = (g @ g.T).tocsr()
    _, lab = connected_components(adj, directed=False)
    # renumber by smallest face id
    first = np.full(lab.max() + 1, m, dtype=np.int64)
    np.minimum.at(first, lab, np.arange(m))
    order = np.argsort(first, kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    return rank[lab]


def _loops(edges: np.ndarray) -> int:
    """Number of connected curves formed by a set of edges."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    if len(edges) == 0:
        return 0
    used, inv = np.unique(edges, return_inverse=True)
    inv = inv.reshape(-1, 2)
    g = coo_matrix((np.ones(len(inv)), (inv[:, 0], inv[:, 1])), shape=(len(used), len(used)))
    return int(connected_components(g, directed=False)[0])


def find_open_sheets(mesh: SurfaceMesh) -> list[OpenSheet]:
    """Every edge-connected component of ``mesh`` that has a boundary edge (an edge with one
    face), in component order."""
    if mesh.n_faces == 0:
        return []
    f = mesh.faces.astype(np.int64)
    uniq, fe, counts = _edges(f)
    comp = edge_components(f)
    v = mesh.vertices
    areas = 0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1)
    border_edge = counts == 1
    face_of_edge = np.empty(len(uniq), dtype=np.int64)
    face_of_edge[fe.ravel()] = np.repeat(np.arange(len(f)), 3)
    open_comps = np.unique(comp[face_of_edge[border_edge]])
    out = []
    for c in open_comps.tolist():
        fids = np.flatnonzero(comp == c)
        be = np.flatnonzero(border_edge & (comp[face_of_edge] == c))
        ev = uniq[be]
        out.append(OpenSheet(
            component=int(c), faces=fids, n_faces=len(fids), area=float(areas[fids].sum()),
            n_boundary_edges=len(be), n_boundary_loops=_loops(ev),
            boundary_length=float(np.linalg.norm(v[ev[:, 1]] - v[ev[:, 0]], axis=1).sum()),
            markers=sorted(int(x) for x in np.unique(mesh.markers[fids]))))
    return out


def _submesh(mesh: SurfaceMesh, select: np.ndarray) -> SurfaceMesh:
    f = mesh.faces[select]
    used, inv = np.unique(f, return_inverse=True)
    return SurfaceMesh._trusted(mesh.vertices[used], inv.reshape(-1, 3).astype(np.uint32), mesh.markers[select].copy(),
                                mesh.marker_table.copy())


def _append(a: SurfaceMesh, b: SurfaceMesh) -> SurfaceMesh:
    return SurfaceMesh._trusted(np.concatenate([a.vertices, b.vertices]),
                                np.concatenate([a.faces, b.faces + a.n_vertices]).astype(np.uint32),
                                np.concatenate([a.markers, b.markers]).astype(np.int32), a.marker_table.copy())


def _area(v: np.ndarray, f: np.ndarray) -> float:
    f = np.asarray(f, dtype=np.int64)
    return float(0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1).sum())


# ----------------------------------------------------------------------------------------------
# trimming a sheet against the closed surfaces


def _closest(closed: SurfaceMesh, points: np.ndarray):
    """(distance, face, closest point, on_border) of every point to ``closed``."""
    from . import _core

    return _core.closest_points_on_patch(
        np.ascontiguousarray(closed.vertices), np.ascontiguousarray(closed.faces, dtype=np.uint32),
        np.ascontiguousarray(closed.markers, dtype=np.int32), np.ascontiguousarray(points, dtype=np.float64))


def _signed_distances(closed: SurfaceMesh, points: np.ndarray):
    """Signed distance of ``points`` to the closed surface (negative inside), the closest face,
    the closest point and that face's unit normal.

    The sign comes from the closest face's normal; where the closest point lies on an edge or a
    vertex and that normal does not decide (the offset is nearly tangential to it), the
    generalized winding number of the closest face's component decides.
    """
    from .tetmesh import winding_numbers

    d, face, q, _ = _closest(closed, points)
    v, f = closed.vertices, closed.faces.astype(np.int64)
    n = np.cross(v[f[face, 1]] - v[f[face, 0]], v[f[face, 2]] - v[f[face, 0]])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    off = points - q
    along = np.einsum("ij,ij->i", off, n)
    sign = np.where(along < 0, -1.0, 1.0)
    unsure = (d > 0) & (np.abs(along) < 0.5 * d)
    if unsure.any():
        comp = edge_components(f)
        for c in np.unique(comp[face[unsure]]).tolist():
            pick = np.flatnonzero(unsure & (comp[face] == c))
            w = winding_numbers(v, f[comp == c], points[pick])
            sign[pick] = np.where(w > 0.5, -1.0, 1.0)
    return d * sign, face, q, n


def _clip(sheet: SurfaceMesh, h: np.ndarray) -> tuple[SurfaceMesh, int]:
    """The part of ``sheet`` where the piecewise-linear field ``h`` (per vertex, never 0) is
    positive: faces with three positive corners are kept, faces with one or two are cut along the
    zero line (new vertices on the cut edges, shared by both faces of an edge), the rest removed.
    Orientation and markers are kept. Returns the clipped sheet and the number of edges cut."""
    v = sheet.vertices
    f = sheet.faces.astype(np.int64)
    pos = h > 0
    npos = pos[f].sum(axis=1)
    uniq, fe, _ = _edges(f)
    cut = pos[uniq[:, 0]] != pos[uniq[:, 1]]
    cut_id = np.full(len(uniq), -1, dtype=np.int64)
    cut_id[cut] = len(v) + np.arange(int(cut.sum()))
    a, b = uniq[cut, 0], uniq[cut, 1]
    t = h[a] / (h[a] - h[b])
    newv = v[a] + t[:, None] * (v[b] - v[a])
    faces = [f[npos == 3]]
    marks = [sheet.markers[npos == 3]]
    for k in (1, 2):
        sel = np.flatnonzero(npos == k)
        if not len(sel):
            continue
        ff, ee = f[sel], fe[sel]
        # rotate every face so that corner 0 is the odd one out (the only positive corner for
        # k = 1, the only non-positive one for k = 2); edge j joins corners j and j + 1
        odd = pos[ff] if k == 1 else ~pos[ff]
        r = np.argmax(odd, axis=1)
        idx = (r[:, None] + np.arange(3)[None]) % 3
        ff = np.take_along_axis(ff, idx, axis=1)
        ee = np.take_along_axis(ee, idx, axis=1)
        c01, c20 = cut_id[ee[:, 0]], cut_id[ee[:, 2]]
        m = sheet.markers[sel]
        if k == 1:  # the triangle at corner 0
            faces.append(np.stack([ff[:, 0], c01, c20], axis=1))
            marks.append(m)
        else:  # the quad c01, 1, 2, c20
            faces.append(np.stack([c01, ff[:, 1], ff[:, 2]], axis=1))
            faces.append(np.stack([c01, ff[:, 2], c20], axis=1))
            marks += [m, m]
    allv = np.concatenate([v, newv])
    allf = np.concatenate(faces)
    allm = np.concatenate(marks).astype(np.int32)
    used, inv = np.unique(allf, return_inverse=True)
    out = SurfaceMesh._trusted(allv[used], inv.reshape(-1, 3).astype(np.uint32), allm, sheet.marker_table.copy())
    return out, int(cut.sum())


def _vertex_normals(mesh: SurfaceMesh) -> np.ndarray:
    """Area-weighted unit vertex normals (zero where undefined)."""
    v, f = mesh.vertices, mesh.faces.astype(np.int64)
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    n = np.zeros_like(v)
    for k in range(3):
        np.add.at(n, f[:, k], fn)
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)


def _mean_edge(mesh: SurfaceMesh) -> float:
    uniq, _, _ = _edges(mesh.faces)
    return float(np.linalg.norm(mesh.vertices[uniq[:, 1]] - mesh.vertices[uniq[:, 0]], axis=1).mean())


def _trim(sheet: SurfaceMesh, closed: SurfaceMesh, gap: float, edge: float, max_rounds: int = 6):
    """Cut ``sheet`` back to at least ``gap`` from ``closed``, on the side of each closed component
    that most of the sheet near it lies on (by area); ``edge`` is the sheet's mean edge length.
    Returns (sheet, edges cut, rounds, specks, vertices pushed)."""
    from .algorithms import self_intersecting_pairs

    if closed.n_faces == 0 or sheet.n_faces == 0:
        return sheet, 0, 0, 0, 0
    sd, face, foot, wall_normal = _signed_distances(closed, sheet.vertices)
    ccomp = edge_components(closed.faces)[face]
    scomp = edge_components(sheet.faces)
    # each sheet vertex's sheet component (any face using it)
    vcomp = np.zeros(sheet.n_vertices, dtype=np.int64)
    vcomp[sheet.faces.ravel()] = np.repeat(scomp, 3)
    # vertex areas (a third of each incident face) weigh the vote for the side to keep
    sv, sf = sheet.vertices, sheet.faces.astype(np.int64)
    farea = 0.5 * np.linalg.norm(np.cross(sv[sf[:, 1]] - sv[sf[:, 0]], sv[sf[:, 2]] - sv[sf[:, 0]]), axis=1)
    varea = np.bincount(sf.ravel(), weights=np.repeat(farea / 3.0, 3), minlength=sheet.n_vertices)
    side = np.ones(sheet.n_vertices)
    keys = vcomp * (int(ccomp.max()) + 1) + ccomp
    for key in np.unique(keys).tolist():
        sel = keys == key
        side[sel] = 1.0 if varea[sel & (sd > 0)].sum() >= varea[sel & (sd < 0)].sum() else -1.0
    h = side * sd - gap
    # keep cut points away from the corners (no needle faces): values within delta of the cut
    # level count as beyond it
    delta = 0.5 * gap
    h = np.where(h < delta, np.minimum(h, -delta), h)
    if np.all(h > 0):
        return sheet, 0, 0, 0, 0
    # too-close vertices away from the sheet's border (the sheet dips towards a wall) are pushed
    # off the wall to the clearance instead of cutting a hole: clusters of them (through sheet
    # edges) that hold no border vertex; the rest (the rim reaching the wall) is cut
    n_pushed = 0
    uniq, _, counts = _edges(sheet.faces)
    border = np.zeros(sheet.n_vertices, dtype=bool)
    border[uniq[counts == 1].ravel()] = True
    close = h <= 0
    inner = uniq[close[uniq[:, 0]] & close[uniq[:, 1]]]
    if close.any():
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import connected_components

        nv = sheet.n_vertices
        g = coo_matrix((np.ones(len(inner)), (inner[:, 0], inner[:, 1])), shape=(nv, nv))
        _, lab = connected_components(g, directed=False)
        rim = np.zeros(lab.max() + 1, dtype=bool)
        rim[lab[border & close]] = True
        # a cluster reaching deeper than half an edge beyond the wall is cut, not pushed
        rim[lab[side * sd < -0.5 * edge]] = True
        # where the sheet runs along the wall (its normal within 60° of the wall's), moving it
        # off the wall bends it a little and keeps its area; where it meets the wall steeply it
        # is cut
        grazing = np.abs(np.einsum("ij,ij->i", _vertex_normals(sheet), wall_normal)) >= 0.5
        push = close & (~rim[lab] | grazing)
        if push.any():
            pts = sheet.vertices[push]
            q = foot[push]
            d = side[push] * sd[push]
            nrm = pts - q
            ln = np.linalg.norm(nrm, axis=1)
            # direction from the wall to the kept side: (p - q) / |p - q| on the kept side
            dirn = np.where((ln > 0)[:, None], nrm / np.maximum(ln, 1e-300)[:, None], 0.0)
            dirn *= np.where(d < 0, -1.0, 1.0)[:, None]
            ok = ln > 0
            newp = pts.copy()
            newp[ok] = q[ok] + (gap + delta) * dirn[ok]
            v = sheet.vertices.copy()
            v[push] = newp
            sheet = SurfaceMesh._trusted(v, sheet.faces, sheet.markers, sheet.marker_table.copy())
            h[push] = delta
            n_pushed = int(push.sum())
    n_cut, rounds = 0, 0
    current = sheet
    hv = h
    while True:
        rounds += 1
        clipped, c = _clip(current, hv)
        n_cut += c
        both = _append(closed, clipped)
        pairs = self_intersecting_pairs(both)
        nc = closed.n_faces
        bad = pairs[(pairs[:, 0] >= nc) | (pairs[:, 1] >= nc)] if len(pairs) else pairs
        bad_faces = np.unique(bad[bad >= nc] - nc) if len(bad) else np.zeros(0, np.int64)
        if not len(bad_faces) or rounds >= max_rounds:
            current = clipped
            break
        # a kept face still crosses a closed surface (it bulges between the sample points):
        # move the cut past its corners and clip again
        hv = np.full(clipped.n_vertices, 1.0)
        hv[np.unique(clipped.faces[bad_faces])] = -1.0
        current = clipped
    # specks: pieces of a sheet below 1e-3 of their sheet's area
    comp = edge_components(current.faces)
    v = current.vertices
    f = current.faces.astype(np.int64)
    areas = 0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1)
    carea = np.bincount(comp, weights=areas)
    keep = carea[comp] >= 1e-3 * _area(sheet.vertices, sheet.faces)
    specks = int(np.count_nonzero(carea < 1e-3 * _area(sheet.vertices, sheet.faces)))
    if not keep.all():
        current = _submesh(current, keep)
    return current, n_cut, rounds, specks, n_pushed


def prepare_sheets(mesh: SurfaceMesh, sheet_faces, *, gap: float = 0.02) -> tuple[SurfaceMesh, SheetPreparation]:
    """Make the open sheets of a repaired mesh ready for remeshing and tetrahedral meshing.

    Parameters
    ----------
    mesh : SurfaceMesh
        A repaired mesh (closed components oriented outward and free of intersections) with open
        sheets, for example :func:`cellmesh.repair`'s output with ``open_sheets="keep"``.
    sheet_faces : array of int or bool mask
        The faces of the sheets (``repair``'s ``open_sheets[k]["faces"]``).
    gap : float
        Clearance kept between a sheet and every closed surface, in mean edge lengths of the
        sheets (default 0.02: small, since the band it removes where a sheet meets a wall at an
        angle is proportional to it).

    Returns
    -------
    (SurfaceMesh, SheetPreparation)
        The closed part unchanged (its faces first, in order), then the sheets: their own
        self-intersections removed (cut out and refilled), and cut where they come nearer than
        ``gap`` to a closed surface or cross it, keeping the side of each closed surface that
        most of the sheet lies on.
    """
    from .algorithms import self_intersecting_pairs
    from .exceptions import InvalidArgumentError
    from .repairing import remove_self_intersections

    sel = np.zeros(mesh.n_faces, dtype=bool)
    idx = np.asarray(sheet_faces)
    if idx.dtype == bool:
        if len(idx) != mesh.n_faces:
            raise InvalidArgumentError(f"sheet_faces mask has {len(idx)} entries for {mesh.n_faces} faces")
        sel = idx.copy()
    elif idx.size:
        idx = idx.astype(np.int64).ravel()
        if idx.min() < 0 or idx.max() >= mesh.n_faces:
            raise InvalidArgumentError(f"sheet_faces: indices must lie in 0..{mesh.n_faces - 1}")
        sel[idx] = True
    if not np.isfinite(gap) or gap < 0:
        raise InvalidArgumentError(f"gap must be a non-negative number of edge lengths, got {gap!r}")
    closed, sheet = _submesh(mesh, ~sel), _submesh(mesh, sel)
    area0 = _area(sheet.vertices, sheet.faces) if sheet.n_faces else 0.0
    n0 = sheet.n_faces
    if sheet.n_faces == 0:
        return mesh, SheetPreparation(0, 0.0, 0.0, 0.0, 0.0, 0, 0, 0, 0, 0, 0, 0, 0)
    n_sheets = int(edge_components(sheet.faces).max()) + 1
    length = gap * _mean_edge(sheet)
    removed = 0
    if len(self_intersecting_pairs(sheet)):
        fixed, rep = remove_self_intersections(sheet, separate_components=False)
        if rep.pairs_after < rep.pairs_before and rep.holes_left_open == 0:
            sheet, removed = fixed, rep.pairs_before - rep.pairs_after
    area1 = _area(sheet.vertices, sheet.faces)
    trimmed, n_cut, rounds, specks, pushed = _trim(sheet, closed, length, _mean_edge(sheet))
    area2 = _area(trimmed.vertices, trimmed.faces) if trimmed.n_faces else 0.0
    out = _append(closed, trimmed)
    out = SurfaceMesh._trusted(out.vertices, out.faces, out.markers, mesh.marker_table.copy())
    nc = closed.n_faces
    pairs = self_intersecting_pairs(out)
    left = int(np.count_nonzero((pairs[:, 0] >= nc) | (pairs[:, 1] >= nc))) if len(pairs) else 0
    return out, SheetPreparation(
        n_sheets=n_sheets, gap=length, area_before=area0, area_after=area2, area_trimmed=area1 - area2,
        faces_before=n0, faces_after=trimmed.n_faces, self_intersecting_pairs_removed=int(removed),
        edges_cut=n_cut, vertices_pushed=pushed, specks_dropped=specks, trim_rounds=rounds, pairs_left=left)


def untangle_sheets(mesh: SurfaceMesh) -> tuple[SurfaceMesh, int]:
    """Remove the self-intersections of the open sheets of ``mesh`` that lie within one sheet
    (folds a remesh left): each such sheet is cut there and refilled
    (:func:`cellmesh.remove_self_intersections`), the rest of the mesh is unchanged. The result is
    kept only when it has fewer intersecting pairs overall. Returns the mesh (the faces of the
    other components first, then the sheets, when anything changed) and the pairs removed."""
    from .algorithms import self_intersecting_pairs
    from .repairing import remove_self_intersections

    pairs = self_intersecting_pairs(mesh)
    if not len(pairs):
        return mesh, 0
    sheets = find_open_sheets(mesh)
    owner = np.full(mesh.n_faces, -1, dtype=np.int64)
    for k, sh in enumerate(sheets):
        owner[sh.faces] = k
    same = (owner[pairs[:, 0]] >= 0) & (owner[pairs[:, 0]] == owner[pairs[:, 1]])
    todo = np.unique(owner[pairs[same, 0]])
    if not len(todo):
        return mesh, 0
    in_sheet = owner >= 0
    rest = _submesh(mesh, ~in_sheet)
    parts = []
    for k, sh in enumerate(sheets):
        part = _submesh(mesh, owner == k)
        if k in todo:
            fixed, rep = remove_self_intersections(part, separate_components=False)
            if rep.pairs_after < rep.pairs_before and rep.holes_left_open == 0:
                part = fixed
        parts.append(part)
    out = rest
    for part in parts:
        out = _append(out, part)
    out = SurfaceMesh._trusted(out.vertices, out.faces, out.markers, mesh.marker_table.copy())
    after = self_intersecting_pairs(out)
    if len(after) >= len(pairs):
        return mesh, 0
    return out, int(len(pairs) - len(after))
