"""An independent exact oracle for MeshLab's self-intersection rules, in pure Python.

Every decision is made with :class:`fractions.Fraction` arithmetic on the float64 coordinates
converted exactly (``Fraction(float)`` is exact), so nothing here rounds. The code shares
nothing with cellmesh: it is written from the rules stated in the module documentation of
``crates/cellmesh-core/src/algo/intersection.rs`` (VCG's ``Clean::SelfIntersections``):

1. Two faces are candidates only when their bounding boxes overlap in their interiors on every
   axis (``min_a < max_b`` and ``min_b < max_a``); touching boxes and two flat boxes in the
   same axis-aligned plane never qualify.
2. ``k`` = number of corner pairs with equal vertex ids (with multiplicity):

   - ``k == 3``: duplicates, intersecting;
   - ``k == 0``: intersecting when the closed triangles (possibly degenerate: segments or
     points) share a point. Decided here by the separating-axis theorem on an axis set that
     is complete for any two convex hulls of three points (see :func:`closed_triangles_meet`);
   - ``k == 1``: the mid-segment probe. The mid-segment of a face (from the midpoint of ``v a``
     to the midpoint of ``v b``, ``v`` the shared vertex) is intersected with the plane of the
     other face, and the crossing point is located in that face with exact barycentric signs.
     The face with the smaller id is probed first: an interior hit means intersecting, a hit
     on the boundary means not intersecting (and the second probe is skipped), a miss passes
     on to the probe of the other face against the first. A probe lying in the probed face's
     plane, a probe against a zero-area face, and a probe whose box does not overlap the
     probed face's box in the interior all miss;
   - any other ``k``: not intersecting.

The functions are slow (a fraction of a millisecond to a few milliseconds per pair) and meant to
audit a few hundred pairs, not whole meshes.
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np

MISS, BOUNDARY, INTERIOR = "miss", "boundary", "interior"

_ZERO = Fraction(0)


# --- exact vector helpers ----------------------------------------------------------------------

def _sub(p, q):
    return (p[0] - q[0], p[1] - q[1], p[2] - q[2])


def _add(p, q):
    return (p[0] + q[0], p[1] + q[1], p[2] + q[2])


def _scale(p, s):
    return (p[0] * s, p[1] * s, p[2] * s)


def _dot(p, q):
    return p[0] * q[0] + p[1] * q[1] + p[2] * q[2]


def _cross(p, q):
    return (p[1] * q[2] - p[2] * q[1], p[2] * q[0] - p[0] * q[2], p[0] * q[1] - p[1] * q[0])


def _is_zero(p):
    return p[0] == 0 and p[1] == 0 and p[2] == 0


def _sign(x) -> int:
    return (x > 0) - (x < 0)


def _exact_point(vertices: np.ndarray, vid: int):
    x, y, z = (float(c) for c in vertices[vid])
    return (Fraction(x), Fraction(y), Fraction(z))


def _box_interiors_overlap(p_pts, q_pts) -> bool:
    for k in range(3):
        p_lo = min(p[k] for p in p_pts)
        p_hi = max(p[k] for p in p_pts)
        q_lo = min(q[k] for q in q_pts)
        q_hi = max(q[k] for q in q_pts)
        if not (p_lo < q_hi and q_lo < p_hi):
            return False
    return True


# --- k == 0: closed triangles sharing a point ----------------------------------------------------

def _separating_axes(A, B):
    """A set of directions on which two disjoint convex hulls of 3 points each are always
    strictly separated.

    If the hulls are disjoint, let ``p in A``, ``q in B`` be a closest pair and ``w = q - p``;
    then ``w . a <= w . p < w . q <= w . b`` for all ``a in A``, ``b in B``. ``w`` is orthogonal
    to the features of ``A`` and ``B`` holding ``p`` and ``q`` in their relative interiors, and
    (sliding along parallel edges when needed) it is parallel to one of: a difference of two
    corners (vertex-vertex), the perpendicular from a corner to the line of an edge
    (vertex-edge), a cross product of two edge directions (edge-edge), or a triangle's normal
    (vertex-face, edge-face, face-face). All of these are generated (zero vectors skipped).
    """
    ea = [(A[i], _sub(A[(i + 1) % 3], A[i])) for i in range(3)]
    eb = [(B[i], _sub(B[(i + 1) % 3], B[i])) for i in range(3)]
    # Normals first: they reject most non-intersecting pairs at once.
    yield _cross(ea[0][1], ea[1][1])
    yield _cross(eb[0][1], eb[1][1])
    for _, d in ea:
        for _, e in eb:
            yield _cross(d, e)
    for a in A:
        for b in B:
            yield _sub(b, a)
    for edges, pts in ((ea, B), (eb, A)):
        for start, d in edges:
            if _is_zero(d):
                continue
            for w in pts:
                yield _cross(d, _cross(_sub(w, start), d))


def closed_triangles_meet(A, B) -> bool:
    """Whether the closed (possibly degenerate) triangles ``A`` and ``B`` share a point, exactly.

    ``A`` and ``B`` are triples of exact 3D points (tuples of Fractions or ints).
    """
    for axis in _separating_axes(A, B):
        if _is_zero(axis):
            continue
        pa = [_dot(axis, p) for p in A]
        pb = [_dot(axis, p) for p in B]
        if max(pa) < min(pb) or max(pb) < min(pa):
            return False
    return True


# --- k == 1: the mid-segment probe ---------------------------------------------------------------

def probe(source, i: int, target, j: int) -> str:
    """Probe ``target`` (corner ``j`` is the shared vertex) with the mid-segment of ``source``
    (corner ``i`` is the shared vertex): ``MISS``, ``BOUNDARY`` or ``INTERIOR``."""
    v = source[i]
    a = source[(i + 1) % 3]
    b = source[(i + 2) % 3]
    half = Fraction(1, 2)
    m1 = _scale(_add(v, a), half)
    m2 = _scale(_add(v, b), half)

    w = target[j]  # the same vertex as v
    c = target[(j + 1) % 3]
    d = target[(j + 2) % 3]
    n = _cross(_sub(c, w), _sub(d, w))
    if _is_zero(n):
        return MISS  # zero-area target: no interior to hit
    s1 = _dot(n, _sub(m1, w))
    s2 = _dot(n, _sub(m2, w))
    if _sign(s1) == _sign(s2):
        return MISS  # both endpoints strictly on one side, or the probe lies in the plane
    if not _box_interiors_overlap((m1, m2), target):
        return MISS
    # The segment crosses the plane at exactly one point.
    t = s1 / (s1 - s2)
    hit = _add(m1, _scale(_sub(m2, m1), t))
    assert _dot(n, _sub(hit, w)) == 0
    signs = [
        _sign(_dot(n, _cross(_sub(q, p), _sub(hit, p))))
        for p, q in ((w, c), (c, d), (d, w))
    ]
    if min(signs) < 0:
        return MISS
    if min(signs) > 0:
        return INTERIOR
    return BOUNDARY


# --- the pair rule -------------------------------------------------------------------------------

def shared_count(fi, fj) -> int:
    """Number of corner pairs with equal vertex ids (with multiplicity)."""
    return sum(1 for x in fi for y in fj if x == y)


def pair_intersects(vertices: np.ndarray, faces: np.ndarray, i: int, j: int, _cache=None) -> bool:
    """Whether faces ``i`` and ``j`` (``i != j``) intersect under MeshLab's rules, exactly.

    Includes the box prefilter (rule 1). For one shared vertex the face with the smaller id is
    probed first, whatever the argument order. Faces referring to missing vertices intersect
    nothing.
    """
    if i == j:
        raise ValueError("a face is not tested against itself")
    i, j = (int(i), int(j)) if i < j else (int(j), int(i))
    fi = [int(x) for x in faces[i]]
    fj = [int(x) for x in faces[j]]
    nv = len(vertices)
    if not all(0 <= x < nv for x in fi + fj):
        return False
    cache = {} if _cache is None else _cache

    def pt(vid):
        p = cache.get(vid)
        if p is None:
            p = cache[vid] = _exact_point(vertices, vid)
        return p

    A = tuple(pt(x) for x in fi)
    B = tuple(pt(x) for x in fj)
    if not _box_interiors_overlap(A, B):
        return False
    k = shared_count(fi, fj)
    if k == 3:
        return True
    if k == 0:
        return closed_triangles_meet(A, B)
    if k == 1:
        ia, jb = next((p, q) for p in range(3) for q in range(3) if fi[p] == fj[q])
        first = probe(A, ia, B, jb)
        if first == INTERIOR:
            return True
        if first == BOUNDARY:
            return False
        return probe(B, jb, A, ia) == INTERIOR
    return False


def candidate_partners(vertices: np.ndarray, faces: np.ndarray, i: int) -> np.ndarray:
    """Ids of the other faces whose bounding boxes overlap face ``i``'s box in the interior
    (float comparisons of float coordinates, which are exact)."""
    faces = np.asarray(faces, dtype=np.int64)
    vertices = np.asarray(vertices, dtype=np.float64)
    tri = vertices[faces]  # (m, 3, 3)
    lo = tri.min(axis=1)
    hi = tri.max(axis=1)
    mask = np.all(lo < hi[i], axis=1) & np.all(lo[i] < hi, axis=1)
    mask[i] = False
    return np.flatnonzero(mask)


def faces_intersecting_candidates(vertices: np.ndarray, faces: np.ndarray, face_ids) -> set[tuple[int, int]]:
    """The exact set of intersecting pairs ``(i, j)``, ``i < j``, with ``i`` or ``j`` in
    ``face_ids``: every candidate partner of every listed face is tested with
    :func:`pair_intersects`."""
    faces = np.asarray(faces, dtype=np.int64)
    vertices = np.asarray(vertices, dtype=np.float64)
    nv = len(vertices)
    valid = np.all((faces >= 0) & (faces < nv), axis=1)
    tri = vertices[np.where(valid[:, None], faces, 0)]
    lo = tri.min(axis=1)
    hi = tri.max(axis=1)
    cache: dict = {}
    out: set[tuple[int, int]] = set()
    tested: set[tuple[int, int]] = set()
    for i in sorted({int(x) for x in face_ids}):
        if not valid[i]:
            continue
        mask = np.all(lo < hi[i], axis=1) & np.all(lo[i] < hi, axis=1) & valid
        mask[i] = False
        for j in np.flatnonzero(mask).tolist():
            key = (min(i, j), max(i, j))
            if key in tested:
                continue
            tested.add(key)
            if pair_intersects(vertices, faces, key[0], key[1], _cache=cache):
                out.add(key)
    return out
