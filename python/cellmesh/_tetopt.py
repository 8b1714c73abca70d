"""Sliver removal for tet meshes: flips and interior-vertex smoothing (private to :mod:`cellmesh.tetmesh`).

Only tets worse than the targets are worked on. Each local change (a 2-3 flip across a face, a 3-2
flip removing an edge, a 4-4 flip, moving one interior vertex — a few fixed trial positions, then a
compass search —, or splitting an interior edge and placing the new vertex) is applied only if every
tet it creates is positively oriented and the worst quality among the tets it touches improves, where
quality is compared as (min dihedral angle clipped at the target + 2°, then radius ratio clipped at
0.36). Boundary and interface triangles are never flipped away and their vertices never move, so the
surface and the regions stay exactly as TetGen produced them. Work runs in a fixed order, so the
result is deterministic.
"""

from __future__ import annotations

import numpy as np

_EDGES = ((0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3))


def _cross(u, v):
    return np.stack([u[:, 1] * v[:, 2] - u[:, 2] * v[:, 1],
                     u[:, 2] * v[:, 0] - u[:, 0] * v[:, 2],
                     u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]], axis=1)


def _dot(u, v):
    return u[:, 0] * v[:, 0] + u[:, 1] * v[:, 1] + u[:, 2] * v[:, 2]


def tet_min_dihedral_and_ratio(P: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For tets ``P`` (k, 4, 3): (min dihedral degrees, radius ratio 3r/R, signed volume).

    Non-positive tets get min dihedral 0 and ratio 0.
    """
    a, b, c, d = P[:, 0], P[:, 1], P[:, 2], P[:, 3]
    ab, ac, ad = b - a, c - a, d - a
    vol = _dot(ab, _cross(ac, ad)) / 6.0
    # outward (for positive tets) area vectors of the faces opposite a, b, c, d
    bc, bd = c - b, d - b
    n0 = _cross(bd, bc)
    n1 = _cross(ac, ad)
    n2 = _cross(ad, ab)
    n3 = _cross(ab, ac)
    ns = (n0, n1, n2, n3)
    ln = [np.sqrt(_dot(n, n)) for n in ns]
    mincos = np.full(len(P), -1.0)  # dihedral = arccos(-n_i . n_j); smallest angle <=> largest -cos
    for i, j in ((0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)):
        cosang = -_dot(ns[i], ns[j]) / np.maximum(ln[i] * ln[j], 1e-300)
        mincos = np.maximum(mincos, cosang)
    mind = np.degrees(np.arccos(np.clip(mincos, -1.0, 1.0)))
    area = 0.5 * (ln[0] + ln[1] + ln[2] + ln[3])
    av = np.abs(vol)
    r = 3.0 * av / np.maximum(area, 1e-300)
    num = (_dot(ab, ab)[:, None] * _cross(ac, ad) + _dot(ac, ac)[:, None] * _cross(ad, ab)
           + _dot(ad, ad)[:, None] * _cross(ab, ac))
    R = np.sqrt(_dot(num, num)) / np.maximum(12.0 * av, 1e-300)
    pos = vol > 0
    ratio = np.where(pos, 3.0 * r / np.maximum(R, 1e-300), 0.0)
    mind = np.where(pos, mind, 0.0)
    return mind, ratio, vol


def _volume(X, tet) -> float:
    a, b, c, d = (X[v] for v in tet)
    ux, uy, uz = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    vx, vy, vz = c[0] - a[0], c[1] - a[1], c[2] - a[2]
    wx, wy, wz = d[0] - a[0], d[1] - a[1], d[2] - a[2]
    return (ux * (vy * wz - vz * wy) - uy * (vx * wz - vz * wx) + uz * (vx * wy - vy * wx)) / 6.0


class _Mesh:
    def __init__(self, nodes, tets, regions, fixed_faces):
        self.X = np.array(nodes, dtype=np.float64)
        self.T: list[tuple[int, int, int, int] | None] = [tuple(int(x) for x in t) for t in tets]
        self.R: list[int] = [int(r) for r in regions]
        n = len(nodes)
        flat = np.asarray(tets, dtype=np.int64).ravel()
        order = np.argsort(flat, kind="stable")
        self._csr_tets = order // 4
        self._csr_ptr = np.searchsorted(flat[order], np.arange(n + 1))
        self._vt: dict[int, set[int]] = {}
        self.fixed_faces = {tuple(sorted(map(int, f))) for f in fixed_faces}
        self.fixed_edges = set()
        for f in self.fixed_faces:
            a, b, c = f
            self.fixed_edges.update({(a, b), (a, c), (b, c)})
        self.fixed_vertices = {v for f in self.fixed_faces for v in f}
        self.n_dead = 0

    def vt(self, v: int) -> set[int]:
        s = self._vt.get(v)
        if s is None:
            s = {int(t) for t in self._csr_tets[self._csr_ptr[v] : self._csr_ptr[v + 1]] if self.T[int(t)] is not None}
            self._vt[v] = s
        return s

    def remove(self, t: int) -> None:
        for v in self.T[t]:
            self.vt(v).discard(t)
        self.T[t] = None
        self.n_dead += 1

    def add(self, tet: tuple[int, int, int, int], region: int) -> int:
        for v in tet:
            self.vt(v)
        k = len(self.T)
        self.T.append(tet)
        self.R.append(region)
        for v in tet:
            self._vt[v].add(k)
        return k

    def pts(self, tets) -> np.ndarray:
        return self.X[np.asarray(tets, dtype=np.int64).reshape(-1, 4)]

    def add_vertex(self, x) -> int:
        self.X = np.concatenate([self.X, np.asarray(x, np.float64).reshape(1, 3)])
        self._vt[len(self.X) - 1] = set()
        return len(self.X) - 1


def _key(mind, ratio, dt, rt):
    return (min(float(np.min(mind)), dt), min(float(np.min(ratio)), rt))


def _better(new, old, eps=1e-9):
    if new[0] > old[0] + eps:
        return True
    return new[0] >= old[0] - 0.0 and new[1] > old[1] + eps and new[0] >= old[0]


def _orient(m: _Mesh, tet):
    if _volume(m.X, tet) < 0:
        return (tet[1], tet[0], tet[2], tet[3])
    return tet


def optimize_tets(nodes, tets, regions, fixed_faces, *, min_dihedral=10.0, min_ratio=1.0 / 3.0, max_passes=12,
                  max_volume=None, global_max_volume=None):
    """Improve the worst tets; returns (nodes, tets, regions, stats).

    ``max_volume`` ({region: volume}) and ``global_max_volume`` are bounds that no change may
    break (a flip or move creating a tet larger than its region's bound is refused).
    """
    nodes = np.asarray(nodes, np.float64)
    tets = np.asarray(tets, np.int64)
    regions = np.asarray(regions, np.int32)
    dt = float(min_dihedral) + 2.0
    rt = max(float(min_ratio) * 1.08, 0.0)
    mind, ratio, vol = tet_min_dihedral_and_ratio(nodes[tets])
    stats = {"flips23": 0, "flips32": 0, "flips44": 0, "vertex_moves": 0, "edge_splits": 0, "passes": 0, "budget_exhausted": False,
             "min_dihedral_before": float(mind.min()) if len(mind) else float("nan"),
             "fraction_radius_ratio_above_third_before": float(np.mean(ratio > 1 / 3)) if len(ratio) else float("nan")}
    m = _Mesh(nodes, tets, regions, fixed_faces)
    bounds = dict(max_volume or {})
    gmax = np.inf if global_max_volume is None else float(global_max_volume)

    def vol_ok(vol, reg) -> bool:
        return float(np.max(vol)) <= min(bounds.get(int(reg), np.inf), gmax)

    work = [0]
    cache: dict[int, tuple[float, float]] = {}  # tet id -> (min dihedral, radius ratio)

    def quality_of(ts):
        miss = [t for t in ts if t not in cache]
        if miss:
            a, r, _ = tet_min_dihedral_and_ratio(m.pts([m.T[t] for t in miss]))
            for t, x, y in zip(miss, a.tolist(), r.tolist()):
                cache[t] = (x, y)
        q = [cache[t] for t in ts]
        return np.array([x for x, _ in q]), np.array([y for _, y in q])

    def positive(tets_) -> bool:
        X = m.X
        return all(_volume(X, nt) > 0 for nt in tets_)

    def try_face_flip(t, k) -> bool:
        tet = m.T[t]
        face = tuple(v for i, v in enumerate(tet) if i != k)
        if tuple(sorted(face)) in m.fixed_faces:
            return False
        d = tet[k]
        others = (m.vt(face[0]) & m.vt(face[1]) & m.vt(face[2])) - {t}
        if len(others) != 1:
            return False
        u = others.pop()
        if m.R[u] != m.R[t]:
            return False
        e = next(v for v in m.T[u] if v not in face)
        a, b, c = face
        new = [(a, b, d, e), (b, c, d, e), (c, a, d, e)]
        if not positive(new):
            new = [(y, x, d, e) for (x, y, d, e) in new]
            if not positive(new):
                return False
        a_, r_, vol_ = tet_min_dihedral_and_ratio(m.pts(new))
        if not np.all(vol_ > 0) or not vol_ok(vol_, m.R[t]):
            return False
        ao, ro = quality_of([t, u])
        if not _better(_key(a_, r_, dt, rt), _key(ao, ro, dt, rt)):
            return False
        reg = m.R[t]
        m.remove(t)
        m.remove(u)
        for nt in new:
            m.add(nt, reg)
        stats["flips23"] += 1
        return True

    def edge_ring(u, v):
        return sorted(m.vt(u) & m.vt(v))

    def try_edge_flip(t, u, v) -> bool:
        if (min(u, v), max(u, v)) in m.fixed_edges:
            return False
        ring = edge_ring(u, v)
        if len(ring) not in (3, 4):
            return False
        reg = m.R[t]
        if any(m.R[x] != reg for x in ring):
            return False
        opp = [tuple(w for w in m.T[x] if w != u and w != v) for x in ring]
        ao, ro = quality_of(ring)
        old = _key(ao, ro, dt, rt)
        if len(ring) == 3:
            vs = sorted({w for p in opp for w in p})
            if len(vs) != 3:
                return False
            a, b, c = vs
            cands = [[(a, b, c, u), (a, c, b, v)], [(a, c, b, u), (a, b, c, v)]]
        else:
            # 4-4 flip: the ring of four vertices around edge uv, re-split along either diagonal
            ringv = _ring_order(opp)
            if ringv is None:
                return False
            p0, p1, p2, p3 = ringv
            cands = []
            for (x, y, z, w) in ((p0, p1, p2, p3), (p1, p2, p3, p0)):
                # diagonal x-z: tets (x, y, z, u/v) and (x, z, w, u/v)
                cands.append([(x, y, z, u), (x, z, w, u), (x, y, z, v), (x, z, w, v)])
        best = None
        for new in cands:
            new = [_orient(m, nt) for nt in new]
            if not positive(new):
                continue
            P = m.pts(new)
            a_, r_, vol_ = tet_min_dihedral_and_ratio(P)
            if not np.all(vol_ > 0) or not vol_ok(vol_, reg):
                continue
            # the new tets must fill exactly the old volume (no overlap)
            _, _, vol_old = tet_min_dihedral_and_ratio(m.pts([m.T[x] for x in ring]))
            if abs(vol_.sum() - vol_old.sum()) > 1e-9 * max(abs(vol_old.sum()), 1e-300):
                continue
            k = _key(a_, r_, dt, rt)
            if _better(k, old) and (best is None or _better(k, best[0])):
                best = (k, new)
        if best is None:
            return False
        for x in ring:
            m.remove(x)
        for nt in best[1]:
            m.add(nt, reg)
        stats["flips32" if len(ring) == 3 else "flips44"] += 1
        return True

    def try_move(v, count=True, pattern=True) -> bool:
        if v in m.fixed_vertices:
            return False
        star = sorted(m.vt(v))
        if not star:
            return False
        ao, ro = quality_of(star)
        old = _key(ao, ro, dt, rt)
        x0 = m.X[v].copy()
        nbr = sorted({w for s in star for w in m.T[s] if w != v})
        cen = m.X[nbr].mean(axis=0)
        h = float(np.mean(np.linalg.norm(m.X[nbr] - x0, axis=1)))
        worst = star[int(np.argmin(ao))]
        face = [w for w in m.T[worst] if w != v]
        fp = m.X[face]
        n = np.cross(fp[1] - fp[0], fp[2] - fp[0])
        n /= max(np.linalg.norm(n), 1e-300)
        if np.dot(x0 - fp[0], n) < 0:
            n = -n
        trials = [x0 + al * (cen - x0) for al in (1.0, 0.5, 0.25)]
        trials += [x0 + be * h * n for be in (0.3, 0.15, 0.05)]
        # toward the point above the worst face's centroid at the height of a regular tet
        fc = fp.mean(axis=0)
        el = float(np.mean(np.linalg.norm(fp - np.roll(fp, 1, axis=0), axis=1)))
        ideal = fc + n * el * np.sqrt(2.0 / 3.0)
        trials += [x0 + al * (ideal - x0) for al in (0.5, 0.25)]
        best = None
        reg = m.R[star[0]]
        star_tets = [m.T[s] for s in star]

        def evaluate(x):
            work[0] += 1
            m.X[v] = x
            a_, r_, vol_ = tet_min_dihedral_and_ratio(m.pts(star_tets))
            if np.all(a_ > 0) and vol_ok(vol_, reg):
                return _key(a_, r_, dt, rt)
            return None

        for x in trials:
            k = evaluate(x)
            if k is not None and _better(k, old) and (best is None or _better(k, best[0])):
                best = (k, x)
        misses = old[0] < float(min_dihedral) or old[1] < float(min_ratio)
        if best is None and pattern and misses and work[0] < budget:
            # compass search: axis and face-normal directions, shrinking steps, greedy
            dirs = [np.array(d, float) for d in ((1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1))]
            dirs += [n, -n]
            cur, cur_k = x0.copy(), old
            step = 0.25 * h
            for _ in range(12):
                moved = False
                for d in dirs:
                    x = cur + step * d
                    k = evaluate(x)
                    if k is not None and _better(k, cur_k):
                        cur, cur_k, moved = x, k, True
                        break
                if not moved:
                    step *= 0.5
                    if step < 0.01 * h:
                        break
            if _better(cur_k, old):
                best = (cur_k, cur)
        m.X[v] = x0 if best is None else best[1]
        for s_ in star:
            cache.pop(s_, None)
        if best is not None:
            stats["vertex_moves"] += int(count)
            return True
        return False

    def try_split(t) -> bool:
        """Split the longest free edge of ``t`` at its midpoint, then place the new vertex."""
        tet = m.T[t]
        edges = [(tet[i], tet[j]) for i, j in _EDGES if (min(tet[i], tet[j]), max(tet[i], tet[j])) not in m.fixed_edges]
        if not edges:
            return False
        u, v = max(edges, key=lambda e: float(np.sum((m.X[e[0]] - m.X[e[1]]) ** 2)))
        ring = edge_ring(u, v)
        reg = m.R[t]
        if any(m.R[x] != reg for x in ring):
            return False
        ao, ro = quality_of(ring)
        old = _key(ao, ro, dt, rt)
        w = m.add_vertex(0.5 * (m.X[u] + m.X[v]))
        olds = [m.T[x] for x in ring]
        for x in ring:
            m.remove(x)
        new_ids = []
        for ot in olds:
            new_ids.append(m.add(tuple(w if q == v else q for q in ot), reg))
            new_ids.append(m.add(tuple(w if q == u else q for q in ot), reg))
        for _ in range(3):
            if not try_move(w, count=False, pattern=False):
                break
        star = sorted(m.vt(w))
        an, rn = quality_of(star)
        if np.all(an > 0) and _better(_key(an, rn, dt, rt), old):
            stats["edge_splits"] += 1
            return True
        for x in star:  # undo
            m.remove(x)
        for ot in olds:
            m.add(ot, reg)
        m.X = m.X[:-1]
        m._vt.pop(w, None)
        return False

    history: list[int] = []
    # a work budget (star evaluations of the vertex search), so that inputs whose surface makes
    # the targets unreachable stop in bounded, deterministic time
    budget = max(20000, 30 * int(np.sum((mind < dt) | (ratio < rt))))
    for _ in range(max_passes):
        if work[0] >= budget:
            stats["budget_exhausted"] = True
            break
        stats["passes"] += 1
        alive = [i for i, t in enumerate(m.T) if t is not None]
        P = m.pts([m.T[i] for i in alive])
        a, r, _ = tet_min_dihedral_and_ratio(P)
        cache.clear()
        cache.update(zip(alive, zip(a.tolist(), r.tolist())))
        hard = int(np.sum((a < float(min_dihedral)) | (r < float(min_ratio))))
        history.append(hard)
        if len(history) >= 4 and history[-1] >= history[-3]:
            break  # two passes without progress on the tets that miss the targets
        badmask = (a < dt) | (r < rt)
        bad = [alive[i] for i in np.flatnonzero(badmask)[np.argsort(a[badmask], kind="stable")]]
        if not bad:
            break
        changed = 0
        for t in bad:
            if m.T[t] is None:
                continue
            done = False
            for k in range(4):
                if try_face_flip(t, k):
                    done = True
                    break
            if done:
                changed += 1
                continue
            tet = m.T[t]
            for i, j in _EDGES:
                if try_edge_flip(t, tet[i], tet[j]):
                    done = True
                    break
            if done:
                changed += 1
                continue
            for v in tet:
                if try_move(v):
                    done = True
                    break
            if not done and m.T[t] is not None and try_split(t):
                done = True
            changed += int(done)
        if changed == 0:
            break

    alive = [i for i, t in enumerate(m.T) if t is not None]
    out_tets = np.array([m.T[i] for i in alive], dtype=np.int64).reshape(-1, 4)
    out_reg = np.array([m.R[i] for i in alive], dtype=np.int32)
    out_nodes = m.X.copy()
    a, r, _ = tet_min_dihedral_and_ratio(out_nodes[out_tets])
    stats["min_dihedral_after"] = float(a.min()) if len(a) else float("nan")
    stats["fraction_radius_ratio_above_third_after"] = float(np.mean(r > 1 / 3)) if len(r) else float("nan")
    return out_nodes, out_tets, out_reg, stats


def _ring_order(opp):
    """Order the four edges (pairs) around an edge into a cycle of four vertices, or None."""
    adj: dict[int, list[int]] = {}
    for p in opp:
        if len(p) != 2:
            return None
        a, b = p
        adj.setdefault(a, []).append(b)
        adj.setdefault(b, []).append(a)
    if len(adj) != 4 or any(len(v) != 2 for v in adj.values()):
        return None
    start = min(adj)
    cyc = [start]
    prev = None
    cur = start
    for _ in range(3):
        nxt = adj[cur][0] if adj[cur][0] != prev else adj[cur][1]
        prev, cur = cur, nxt
        cyc.append(cur)
    return cyc
