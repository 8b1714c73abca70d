//! Sliver removal for tetrahedral meshes whose boundary stays fixed.
//!
//! [`optimize_tets`] works only on the tets worse than the targets (smallest dihedral angle below
//! `min_dihedral_deg + dihedral_margin_deg`, or radius ratio `3r/R` below
//! `min_radius_ratio + radius_ratio_margin`), worst first. For each one it tries, in this order,
//! and applies the first local change that improves the tets it touches:
//!
//! 1. a 2-3 flip across each of its four faces;
//! 2. the removal of each of its six edges: the ring of 3 to [`MAX_RING`] tets around the edge is
//!    replaced by the best triangulation of the ring polygon joined to both edge ends (3-2 and 4-4
//!    flips are the sizes 3 and 4), chosen by dynamic programming over the polygon's
//!    triangulations;
//! 3. moving one of its interior vertices: a few fixed trial positions (toward the centroid of its
//!    neighbours, away from the worst tet's opposite face, toward the apex of a regular tet on that
//!    face), then a compass search and a steepest ascent of the worst angle of the vertex's star
//!    (the direction of least norm in the convex hull of the gradients of the nearly worst tets);
//! 4. moving its interior vertices and their interior neighbours (at most 16) together: a
//!    steepest ascent of the worst tet of their stars over all their positions at once (the
//!    direction of least norm in the convex hull of the gradients in `R^(3k)`), where no step
//!    may leave more tets of the stars below the targets themselves than before. It reaches
//!    configurations that no single vertex can, e.g. the apex of the tet on a boundary
//!    triangle with an angle near 180° must sit within a few times that triangle's height of
//!    the obtuse corner, while the tets around the resulting short edge need their other
//!    vertices moved out of the way;
//! 5. removing one of its interior vertices by collapsing it onto a neighbour (when the link
//!    condition holds): this merges tets that split a narrow wedge of the boundary;
//! 6. with `steiner_points`, and only for a tet below `min_dihedral_deg` or below half of
//!    `min_radius_ratio`, inserting a vertex on one of its free edges (longest first), then on one
//!    of its free faces, then inside it, and moving that vertex to its best place.
//!
//! A tet whose improvement failed is tried again only after a change touched one of its
//! vertices' tets.
//!
//! # Quality and acceptance
//! The quality of a set of tets is the pair (smallest dihedral angle clipped at the dihedral
//! target, smallest radius ratio clipped at the ratio target), compared lexicographically; a
//! change is applied only when the pair of the tets it creates beats the pair of the tets it
//! removes (by more than 1e-9). Every tet it creates must be positively oriented by Shewchuk's
//! exact `orient3d` predicate, must not exceed its region's volume bound, and a flip must fill
//! exactly the volume it replaces (to 1e-9 relative) and create no edge that already exists.
//!
//! # What never changes
//! The fixed faces are the given boundary faces, the faces on the hull (one tet) and the faces
//! between tets of different regions. Their vertices never move and their edges are never removed
//! or split, so the boundary triangles, their markers and the regions' shapes stay exactly as given:
//! a region's volume changes only by the rounding of the tet volumes' sum. Every change replaces
//! tets of one region by tets of the same region. Inserted vertices are appended; removed
//! (collapsed) interior vertices are dropped and the others keep their order, so the ids below the
//! first removed vertex, e.g. the surface vertices that TetGen numbers first, are unchanged.
//!
//! # Determinism
//! Only the initial quality evaluation runs in parallel (results in tet order); every change runs
//! in a fixed order, so the result does not depend on the thread count. A work budget counted in
//! tet evaluations (not time) bounds the run on inputs whose boundary makes the targets
//! unreachable.
//!
//! # References
//! J. R. Shewchuk, "Two discrete optimization algorithms for the topological improvement of
//! tetrahedral meshes" (2002) for edge removal; B. M. Klingner and J. R. Shewchuk, "Aggressive
//! tetrahedral mesh improvement", Proc. 16th International Meshing Roundtable (2007) for the
//! combination of flips, smoothing and vertex insertion.

use std::collections::HashSet;

use rayon::prelude::*;
use robust::orient3d;

use crate::algo::intersection::c3;
use serde::Serialize;

use crate::error::{Error, Result};
use crate::geometry::{add, cross, dot, norm, scale, sub, Vec3};
use crate::mesh::TetMesh;

/// Largest ring of tets around an edge that edge removal considers.
pub const MAX_RING: usize = 7;

/// Most interior vertices a joint move displaces together.
const JOINT_CAP: usize = 16;

const EDGES: [(usize, usize); 6] = [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)];
const DEAD: [u32; 4] = [u32::MAX; 4];
const EPS: f64 = 1e-9;

/// Options of [`optimize_tets`].
#[derive(Debug, Clone, PartialEq)]
pub struct TetOptOptions {
    /// The smallest dihedral angle wanted, degrees. Default 10.
    pub min_dihedral_deg: f64,
    /// The smallest radius ratio `3r/R` wanted (1 for the regular tet). Default 1/3.
    pub min_radius_ratio: f64,
    /// Tets are worked on up to `min_dihedral_deg` plus this margin (degrees), so that the result
    /// clears the target with some room. Default 2.
    pub dihedral_margin_deg: f64,
    /// Tets are worked on up to `min_radius_ratio` plus this margin. Default 0.03.
    pub radius_ratio_margin: f64,
    /// Passes over the bad tets; the run also stops after a pass that changes nothing, or after two
    /// passes that do not lower the number of tets missing the targets. Default 16.
    pub max_passes: usize,
    /// Allow inserting interior vertices (edge, face and tet splits). Default true.
    pub steiner_points: bool,
    /// Largest tet volume per region `(region, volume)`: no change creates a larger tet there.
    pub max_volume: Vec<(i32, f64)>,
    /// Largest tet volume in every region. Default `None` (unbounded).
    pub global_max_volume: Option<f64>,
    /// Work budget in tet quality evaluations; `None` (default) picks
    /// `1_000_000 + 5_000 × (tets worse than the targets)`.
    pub work_budget: Option<u64>,
}

impl Default for TetOptOptions {
    fn default() -> Self {
        TetOptOptions {
            min_dihedral_deg: 10.0,
            min_radius_ratio: 1.0 / 3.0,
            dihedral_margin_deg: 2.0,
            radius_ratio_margin: 0.03,
            max_passes: 16,
            steiner_points: true,
            max_volume: Vec::new(),
            global_max_volume: None,
            work_budget: None,
        }
    }
}

/// What [`optimize_tets`] did and measured. Angles in degrees.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct TetOptReport {
    /// 2-3 flips (a face removed).
    pub flips23: usize,
    /// 3-2 flips (an edge with three tets removed).
    pub flips32: usize,
    /// 4-4 flips (an edge with four tets removed).
    pub flips44: usize,
    /// Removals of edges with 5 to [`MAX_RING`] tets.
    pub edge_removals: usize,
    /// Interior vertices moved.
    pub vertex_moves: usize,
    /// Joint moves of several interior vertices (a bad tet's and their interior neighbours).
    pub joint_moves: usize,
    /// Interior vertices removed by collapsing them onto a neighbour.
    pub vertex_removals: usize,
    /// Vertices inserted on an edge.
    pub edge_splits: usize,
    /// Vertices inserted on a face.
    pub face_splits: usize,
    /// Vertices inserted inside a tet.
    pub tet_splits: usize,
    /// All inserted vertices (`edge_splits + face_splits + tet_splits`).
    pub steiner_points: usize,
    /// Passes over the bad tets.
    pub passes: usize,
    /// The work budget ran out before the passes ended.
    pub budget_exhausted: bool,
    /// Tet quality evaluations spent.
    pub work: u64,
    /// Fixed faces (given boundary faces, hull faces, faces between regions).
    pub n_fixed_faces: usize,
    pub n_tets_before: usize,
    pub n_tets_after: usize,
    pub min_dihedral_before: f64,
    pub min_dihedral_after: f64,
    pub fraction_radius_ratio_above_third_before: f64,
    pub fraction_radius_ratio_above_third_after: f64,
    /// Tets with a dihedral angle below `min_dihedral_deg`.
    pub n_below_min_dihedral_before: usize,
    pub n_below_min_dihedral_after: usize,
    /// Tets with a radius ratio below `min_radius_ratio`.
    pub n_below_min_radius_ratio_before: usize,
    pub n_below_min_radius_ratio_after: usize,
    /// No tet mesh with this boundary can have a smallest dihedral angle above this (degrees;
    /// 180 when the boundary sets no bound): at a boundary edge whose two boundary faces make a
    /// wedge of angle α inside a region, either one tet spans the wedge (the tet on those two
    /// faces, whose shape is fixed) or several share α, one with at most α/2.
    pub surface_bound_deg: f64,
    /// The boundary edge (input vertex ids) giving `surface_bound_deg`.
    pub surface_bound_edge: Option<[u32; 2]>,
}

/// Quality pair: (smallest dihedral, degrees; radius ratio), clipped at the targets when used as a
/// key.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Key {
    d: f64,
    r: f64,
}

impl Key {
    const TOP: Key = Key {
        d: f64::INFINITY,
        r: f64::INFINITY,
    };
    const BOTTOM: Key = Key { d: 0.0, r: 0.0 };

    #[inline]
    fn meet(self, o: Key) -> Key {
        Key {
            d: self.d.min(o.d),
            r: self.r.min(o.r),
        }
    }

    /// Strictly better by the acceptance rule.
    #[inline]
    fn better(self, old: Key) -> bool {
        self.d > old.d + EPS || (self.d >= old.d && self.r > old.r + EPS)
    }

    /// Lexicographic order without margin (for picking the best of candidates).
    #[inline]
    fn above(self, o: Key) -> bool {
        self.d > o.d || (self.d == o.d && self.r > o.r)
    }
}

/// Exact test that `(b − a)·((c − a) × (d − a)) > 0` (Shewchuk's `orient3d` is its negative).
#[inline]
pub fn positively_oriented(p: &[Vec3; 4]) -> bool {
    orient3d(c3(p[0]), c3(p[1]), c3(p[2]), c3(p[3])) < 0.0
}

/// Smallest dihedral angle (degrees), radius ratio `3r/R` (at most 1) and signed volume of a tet.
/// A tet that is not positively oriented in floating point gets `(0, 0, volume)`.
#[inline]
pub fn tet_quality(p: &[Vec3; 4]) -> (f64, f64, f64) {
    let ab = sub(p[1], p[0]);
    let ac = sub(p[2], p[0]);
    let ad = sub(p[3], p[0]);
    let vol6 = dot(ab, cross(ac, ad));
    let vol = vol6 / 6.0;
    if vol6.is_nan() || vol6 <= 0.0 {
        return (0.0, 0.0, vol);
    }
    let bc = sub(p[2], p[1]);
    let bd = sub(p[3], p[1]);
    // inward area vectors (twice the area) of the faces opposite a, b, c, d
    let n = [cross(bd, bc), cross(ac, ad), cross(ad, ab), cross(ab, ac)];
    let l = [norm(n[0]), norm(n[1]), norm(n[2]), norm(n[3])];
    let mut maxcos = -1.0f64;
    for i in 0..4 {
        for j in i + 1..4 {
            let c = -dot(n[i], n[j]) / (l[i] * l[j]);
            if c > maxcos {
                maxcos = c;
            }
        }
    }
    let mind = maxcos.clamp(-1.0, 1.0).acos().to_degrees();
    let area = 0.5 * (l[0] + l[1] + l[2] + l[3]);
    let r = 3.0 * vol / area;
    let s = |k: f64, u: Vec3| [u[0] * k, u[1] * k, u[2] * k];
    let x = s(dot(ab, ab), cross(ac, ad));
    let y = s(dot(ac, ac), cross(ad, ab));
    let z = s(dot(ad, ad), cross(ab, ac));
    let big_r = norm([x[0] + y[0] + z[0], x[1] + y[1] + z[1], x[2] + y[2] + z[2]]) / (12.0 * vol);
    let ratio = (3.0 * r / big_r).min(1.0);
    if !(mind.is_finite() && ratio.is_finite()) {
        return (0.0, 0.0, vol);
    }
    (mind, ratio, vol)
}

#[inline]
fn sorted3(mut f: [u32; 3]) -> [u32; 3] {
    f.sort_unstable();
    f
}

#[inline]
fn sorted2(a: u32, b: u32) -> [u32; 2] {
    if a < b {
        [a, b]
    } else {
        [b, a]
    }
}

/// Region volume bounds.
struct Bounds {
    per_region: Vec<(i32, f64)>,
    global: f64,
}

impl Bounds {
    fn limit(&self, region: i32) -> f64 {
        let mut l = self.global;
        for &(r, v) in &self.per_region {
            if r == region {
                l = l.min(v);
            }
        }
        l
    }
}

/// The working mesh: tets with tombstones, vertex → tets lists, cached qualities.
struct Work {
    x: Vec<Vec3>,
    t: Vec<[u32; 4]>,
    r: Vec<i32>,
    q: Vec<Key>,
    vt: Vec<Vec<u32>>,
    fixed_v: Vec<bool>,
    fixed_f: HashSet<[u32; 3]>,
    fixed_e: HashSet<[u32; 2]>,
    dt: f64,
    rt: f64,
    /// The targets themselves (without the margins).
    hard_d: f64,
    hard_r: f64,
    bounds: Bounds,
    work: u64,
    rep: TetOptReport,
    steiner: bool,
    /// Change clock: `vstamp[v]` is the clock of the last change touching a tet of `v`,
    /// `tried[t]` the clock at which improving `t` last failed.
    clock: u64,
    vstamp: Vec<u64>,
    tried: Vec<u64>,
    /// Vertices removed by collapses (dropped from the output).
    removed: HashSet<u32>,
}

impl Work {
    #[inline]
    fn alive(&self, t: u32) -> bool {
        self.t[t as usize][0] != u32::MAX
    }

    #[inline]
    fn pts(&self, tet: &[u32; 4]) -> [Vec3; 4] {
        [
            self.x[tet[0] as usize],
            self.x[tet[1] as usize],
            self.x[tet[2] as usize],
            self.x[tet[3] as usize],
        ]
    }

    /// Clipped key of a tet given as vertex ids, with the exact orientation and volume-bound
    /// checks folded in (a failing tet gets `Key::BOTTOM`).
    #[inline]
    fn eval(&mut self, tet: &[u32; 4], limit: f64) -> Key {
        self.work += 1;
        let p = self.pts(tet);
        let (d, r, v) = tet_quality(&p);
        if d <= 0.0 || v > limit || !positively_oriented(&p) {
            return Key::BOTTOM;
        }
        Key {
            d: d.min(self.dt),
            r: r.min(self.rt),
        }
    }

    fn key_of(&self, tets: &[u32]) -> Key {
        tets.iter()
            .fold(Key::TOP, |k, &t| k.meet(self.q[t as usize]))
    }

    fn kill(&mut self, t: u32) {
        let tet = self.t[t as usize];
        for &v in &tet {
            let l = &mut self.vt[v as usize];
            if let Some(i) = l.iter().position(|&x| x == t) {
                l.swap_remove(i);
            }
        }
        self.t[t as usize] = DEAD;
    }

    fn revive(&mut self, t: u32, tet: [u32; 4]) {
        self.t[t as usize] = tet;
        for &v in &tet {
            self.vt[v as usize].push(t);
        }
    }

    fn add(&mut self, tet: [u32; 4], region: i32, key: Key) -> u32 {
        let id = self.t.len() as u32;
        self.t.push(tet);
        self.r.push(region);
        self.q.push(key);
        self.tried.push(0);
        for &v in &tet {
            self.vt[v as usize].push(id);
            self.vstamp[v as usize] = self.clock;
        }
        id
    }

    /// Nothing around `t` changed since improving it last failed.
    fn unchanged_since_tried(&self, t: u32) -> bool {
        let tried = self.tried[t as usize];
        tried > 0
            && self.t[t as usize]
                .iter()
                .all(|&v| self.vstamp[v as usize] <= tried)
    }

    fn has_edge(&self, a: u32, b: u32) -> bool {
        self.vt[a as usize]
            .iter()
            .any(|&t| self.t[t as usize].contains(&b))
    }

    /// Tets containing both `u` and `v`, in id order.
    fn edge_ring(&self, u: u32, v: u32) -> Vec<u32> {
        let mut ring: Vec<u32> = self.vt[u as usize]
            .iter()
            .copied()
            .filter(|&t| self.t[t as usize].contains(&v))
            .collect();
        ring.sort_unstable();
        ring
    }

    fn star(&self, v: u32) -> Vec<u32> {
        let mut s = self.vt[v as usize].clone();
        s.sort_unstable();
        s
    }

    fn bound(&self, region: i32) -> f64 {
        self.bounds.limit(region)
    }

    /// Replace the tets `old` by `new` (region `region`, quality keys `keys`), unless their total
    /// volumes differ by more than 1e-9 relative: then nothing changes and the answer is false.
    fn replace_cavity(&mut self, old: &[u32], new: &[[u32; 4]], keys: &[Key], region: i32) -> bool {
        let olds: Vec<[u32; 4]> = old.iter().map(|&x| self.t[x as usize]).collect();
        let old_vol = self.volume_of(&olds);
        let new_vol = self.volume_of(new);
        if (new_vol - old_vol).abs() > 1e-9 * old_vol.abs() {
            return false;
        }
        for &x in old {
            self.kill(x);
        }
        for (nt, &k) in new.iter().zip(keys) {
            self.add(*nt, region, k);
        }
        true
    }

    fn volume_of(&self, tets: &[[u32; 4]]) -> f64 {
        tets.iter().map(|t| tet_quality(&self.pts(t)).2).sum()
    }

    // ------------------------------------------------------------------------------------------
    // 2-3 flip

    fn try_flip23(&mut self, t: u32, k: usize) -> bool {
        let tet = self.t[t as usize];
        let face: Vec<u32> = (0..4).filter(|&i| i != k).map(|i| tet[i]).collect();
        let (a, b, c) = (face[0], face[1], face[2]);
        if self.fixed_f.contains(&sorted3([a, b, c])) {
            return false;
        }
        let d = tet[k];
        let others: Vec<u32> = self.vt[a as usize]
            .iter()
            .copied()
            .filter(|&u| {
                u != t && self.t[u as usize].contains(&b) && self.t[u as usize].contains(&c)
            })
            .collect();
        if others.len() != 1 {
            return false;
        }
        let u = others[0];
        let reg = self.r[t as usize];
        if self.r[u as usize] != reg {
            return false;
        }
        let e = match self.t[u as usize]
            .iter()
            .find(|&&w| w != a && w != b && w != c)
        {
            Some(&e) => e,
            None => return false,
        };
        if self.has_edge(d, e) {
            return false;
        }
        // with (a, b, c, d) positive, (a, b, e, d), (b, c, e, d), (c, a, e, d) are the positive
        // tets around the new edge d–e when it crosses the face
        let p = self.pts(&[a, b, c, d]);
        let (a, b) = if positively_oriented(&p) {
            (a, b)
        } else {
            (b, a)
        };
        let new = [[a, b, e, d], [b, c, e, d], [c, a, e, d]];
        let limit = self.bound(reg);
        let mut nk = [Key::TOP; 3];
        let mut key = Key::TOP;
        for (i, nt) in new.iter().enumerate() {
            nk[i] = self.eval(nt, limit);
            key = key.meet(nk[i]);
        }
        if !key.better(self.key_of(&[t, u])) {
            return false;
        }
        if !self.replace_cavity(&[t, u], &new, &nk, reg) {
            return false;
        }
        self.rep.flips23 += 1;
        true
    }

    // ------------------------------------------------------------------------------------------
    // edge removal (3-2, 4-4, n → 2n − 4)

    /// The ring vertices around edge `u–v` in cyclic order, oriented so that `(p_i, p_j, p_k, u)`
    /// is positive for a convex ring; `None` when the ring is not one closed cycle.
    fn ring_cycle(&self, u: u32, v: u32, ring: &[u32]) -> Option<Vec<u32>> {
        let mut pairs: Vec<[u32; 2]> = Vec::with_capacity(ring.len());
        for &t in ring {
            let tet = self.t[t as usize];
            let mut o = [0u32; 2];
            let mut n = 0;
            for &w in &tet {
                if w != u && w != v {
                    if n == 2 {
                        return None;
                    }
                    o[n] = w;
                    n += 1;
                }
            }
            if n != 2 {
                return None;
            }
            pairs.push(o);
        }
        let m = pairs.len();
        let start = pairs.iter().flat_map(|p| p.iter()).copied().min()?;
        let mut cyc = vec![start];
        let mut used = vec![false; m];
        let mut cur = start;
        for _ in 0..m {
            let mut next = None;
            for (i, p) in pairs.iter().enumerate() {
                if used[i] {
                    continue;
                }
                if p[0] == cur {
                    next = Some((i, p[1]));
                    break;
                }
                if p[1] == cur {
                    next = Some((i, p[0]));
                    break;
                }
            }
            let (i, w) = next?;
            used[i] = true;
            cur = w;
            cyc.push(w);
        }
        if cyc.pop() != Some(start) {
            return None;
        }
        if cyc.len() != m {
            return None;
        }
        let mut seen = cyc.clone();
        seen.sort_unstable();
        seen.dedup();
        if seen.len() != m {
            return None;
        }
        // orientation: (u, v, p0, p1) must be negative (see module tests)
        let p = self.pts(&[u, v, cyc[0], cyc[1]]);
        if positively_oriented(&p) {
            cyc.reverse();
        }
        Some(cyc)
    }

    fn try_edge_removal(&mut self, t: u32, u: u32, v: u32) -> bool {
        if self.fixed_e.contains(&sorted2(u, v)) {
            return false;
        }
        let ring = self.edge_ring(u, v);
        let m = ring.len();
        if !(3..=MAX_RING).contains(&m) {
            return false;
        }
        let reg = self.r[t as usize];
        if ring.iter().any(|&x| self.r[x as usize] != reg) {
            return false;
        }
        let cyc = match self.ring_cycle(u, v, &ring) {
            Some(c) => c,
            None => return false,
        };
        let old = self.key_of(&ring);
        let limit = self.bound(reg);
        // triangle keys
        let mut tri = [[[Key::BOTTOM; MAX_RING]; MAX_RING]; MAX_RING];
        for i in 0..m {
            for k in i + 1..m {
                for j in k + 1..m {
                    let (a, b, c) = (cyc[i], cyc[k], cyc[j]);
                    let k1 = self.eval(&[a, b, c, u], limit);
                    let k2 = if k1.d > 0.0 {
                        self.eval(&[a, c, b, v], limit)
                    } else {
                        Key::BOTTOM
                    };
                    tri[i][k][j] = k1.meet(k2);
                }
            }
        }
        // best[i][j]: best triangulation of the sub-polygon p_i..p_j
        let mut best = [[Key::TOP; MAX_RING]; MAX_RING];
        let mut choice = [[0usize; MAX_RING]; MAX_RING];
        for len in 2..m {
            for i in 0..m - len {
                let j = i + len;
                let mut b = Key::BOTTOM;
                let mut bk = i + 1;
                let mut first = true;
                for k in i + 1..j {
                    let c = best[i][k].meet(best[k][j]).meet(tri[i][k][j]);
                    if first || c.above(b) {
                        b = c;
                        bk = k;
                        first = false;
                    }
                }
                best[i][j] = b;
                choice[i][j] = bk;
            }
        }
        let key = best[0][m - 1];
        if key.d <= 0.0 || !key.better(old) {
            return false;
        }
        let mut tris = Vec::with_capacity(m - 2);
        let mut stack = vec![(0usize, m - 1)];
        while let Some((i, j)) = stack.pop() {
            if j - i < 2 {
                continue;
            }
            let k = choice[i][j];
            tris.push((i, k, j));
            stack.push((i, k));
            stack.push((k, j));
        }
        // new interior edges (polygon diagonals) must not exist elsewhere
        for &(i, k, j) in &tris {
            for (x, y) in [(i, k), (k, j), (i, j)] {
                let adjacent = y - x == 1 || (x == 0 && y == m - 1);
                if !adjacent && self.has_edge(cyc[x], cyc[y]) {
                    return false;
                }
            }
        }
        let mut new = Vec::with_capacity(2 * (m - 2));
        let mut keys = Vec::with_capacity(2 * (m - 2));
        for &(i, k, j) in &tris {
            let (a, b, c) = (cyc[i], cyc[k], cyc[j]);
            for nt in [[a, b, c, u], [a, c, b, v]] {
                if !positively_oriented(&self.pts(&nt)) {
                    return false;
                }
                let kk = self.eval(&nt, limit);
                keys.push(kk);
                new.push(nt);
            }
        }
        if !self.replace_cavity(&ring, &new, &keys, reg) {
            return false;
        }
        match m {
            3 => self.rep.flips32 += 1,
            4 => self.rep.flips44 += 1,
            _ => self.rep.edge_removals += 1,
        }
        true
    }

    // ------------------------------------------------------------------------------------------
    // vertex moves

    /// Key of the star of `v` with `v` at `x` (the star given as tet ids).
    fn eval_star(&mut self, v: u32, x: Vec3, star: &[u32], limit: f64, bar: Key) -> Key {
        // the meet only decreases: stop as soon as it can no longer beat `bar`
        let saved = self.x[v as usize];
        self.x[v as usize] = x;
        let mut k = Key::TOP;
        for &s in star {
            let tet = self.t[s as usize];
            k = k.meet(self.eval(&tet, limit));
            if k.d <= 0.0 || !k.better(bar) {
                k = Key::BOTTOM;
                break;
            }
        }
        self.x[v as usize] = saved;
        k
    }

    /// The best position found for `v` and its key, if it beats `old`.
    fn best_position(
        &mut self,
        v: u32,
        star: &[u32],
        old: Key,
        search: bool,
    ) -> Option<(Vec3, Key)> {
        let limit = self.bound(self.r[star[0] as usize]);
        let x0 = self.x[v as usize];
        let mut nbr: Vec<u32> = star
            .iter()
            .flat_map(|&s| self.t[s as usize])
            .filter(|&w| w != v)
            .collect();
        nbr.sort_unstable();
        nbr.dedup();
        let mut cen = [0.0; 3];
        let mut h = 0.0;
        for &w in &nbr {
            cen = add(cen, self.x[w as usize]);
            h += norm(sub(self.x[w as usize], x0));
        }
        cen = scale(cen, 1.0 / nbr.len() as f64);
        h /= nbr.len() as f64;
        // the worst tet of the star and its face opposite v
        let mut worst = star[0];
        for &s in &star[1..] {
            if self.q[worst as usize].above(self.q[s as usize]) {
                worst = s;
            }
        }
        let wt = self.t[worst as usize];
        let face: Vec<Vec3> = wt
            .iter()
            .filter(|&&w| w != v)
            .map(|&w| self.x[w as usize])
            .collect();
        let mut n = cross(sub(face[1], face[0]), sub(face[2], face[0]));
        let ln = norm(n);
        if ln > 0.0 {
            n = scale(n, 1.0 / ln);
        }
        if dot(sub(x0, face[0]), n) < 0.0 {
            n = scale(n, -1.0);
        }
        let fc = scale(add(add(face[0], face[1]), face[2]), 1.0 / 3.0);
        let el = (norm(sub(face[1], face[0]))
            + norm(sub(face[2], face[1]))
            + norm(sub(face[0], face[2])))
            / 3.0;
        let ideal = add(fc, scale(n, el * (2.0f64 / 3.0).sqrt()));
        let mut trials: Vec<Vec3> = Vec::with_capacity(10);
        for al in [1.0, 0.5, 0.25] {
            trials.push(add(x0, scale(sub(cen, x0), al)));
        }
        for be in [0.3, 0.15, 0.05] {
            trials.push(add(x0, scale(n, be * h)));
        }
        for al in [0.5, 0.25] {
            trials.push(add(x0, scale(sub(ideal, x0), al)));
        }
        // the worst tets first, so that a trial that cannot win stops early
        let mut order = star.to_vec();
        order.sort_by(|&a, &b| {
            let (ka, kb) = (self.q[a as usize], self.q[b as usize]);
            ka.d.total_cmp(&kb.d)
                .then(ka.r.total_cmp(&kb.r))
                .then(a.cmp(&b))
        });
        let star = &order[..];
        let mut best: Option<(Vec3, Key)> = None;
        for x in trials {
            let bar = best.map_or(old, |(_, bk)| bk);
            let k = self.eval_star(v, x, star, limit, bar);
            if k.d > 0.0 && k.better(bar) {
                best = Some((x, k));
            }
        }
        let (mut cur, mut cur_k) = best.unwrap_or((x0, old));
        let misses = cur_k.d < self.dt || cur_k.r < self.rt;
        if search && misses {
            (cur, cur_k) = self.ascent(v, star, limit, h, cur, cur_k);
            let mut dirs: Vec<Vec3> = vec![
                [1.0, 0.0, 0.0],
                [-1.0, 0.0, 0.0],
                [0.0, 1.0, 0.0],
                [0.0, -1.0, 0.0],
                [0.0, 0.0, 1.0],
                [0.0, 0.0, -1.0],
            ];
            if ln > 0.0 {
                dirs.push(n);
                dirs.push(scale(n, -1.0));
            }
            let mut step = 0.1 * h;
            let mut moved_any = false;
            for _ in 0..24 {
                let mut moved = false;
                for d in &dirs {
                    let x = add(cur, scale(*d, step));
                    let k = self.eval_star(v, x, star, limit, cur_k);
                    if k.d > 0.0 && k.better(cur_k) {
                        cur = x;
                        cur_k = k;
                        moved = true;
                        break;
                    }
                }
                if moved {
                    moved_any = true;
                } else {
                    step *= 0.5;
                    if step < 0.002 * h {
                        break;
                    }
                }
            }
            if moved_any && (cur_k.d < self.dt || cur_k.r < self.rt) {
                (cur, cur_k) = self.ascent(v, star, limit, h, cur, cur_k);
            }
            if cur_k.better(old) {
                best = Some((cur, cur_k));
            }
        }
        best
    }

    /// Unclipped (min dihedral, radius ratio) of tet `s` with vertex `v` at `x`; `(0, 0)` when
    /// it is not positively oriented.
    fn raw_one(&mut self, v: u32, x: Vec3, s: u32) -> (f64, f64) {
        self.work += 1;
        let tet = self.t[s as usize];
        let mut p = self.pts(&tet);
        for (k, &w) in tet.iter().enumerate() {
            if w == v {
                p[k] = x;
            }
        }
        let (d, r, _) = tet_quality(&p);
        if d <= 0.0 || !positively_oriented(&p) {
            return (0.0, 0.0);
        }
        (d, r)
    }

    /// Steepest ascent of the smallest dihedral angle of the star (of the smallest radius ratio
    /// once every angle clears its target) for vertex `v`: the direction is the point of least
    /// norm in the convex hull of the gradients of the tets within a tolerance of the worst
    /// (numerical gradients), the step halves until the key improves.
    fn ascent(
        &mut self,
        v: u32,
        star: &[u32],
        limit: f64,
        h: f64,
        mut cur: Vec3,
        mut cur_k: Key,
    ) -> (Vec3, Key) {
        let mut vals = vec![(0.0, 0.0); star.len()];
        let delta = 1e-6 * h;
        for _ in 0..24 {
            let by_d = cur_k.d < self.dt;
            if !by_d && cur_k.r >= self.rt {
                break;
            }
            for (i, &s) in star.iter().enumerate() {
                vals[i] = self.raw_one(v, cur, s);
            }
            let f = |x: (f64, f64)| if by_d { x.0 } else { x.1 };
            let fmin = vals.iter().map(|&x| f(x)).fold(f64::INFINITY, f64::min);
            let tol = if by_d { 0.5 } else { 0.02 };
            let mut grads: Vec<Vec3> = Vec::new();
            for (i, &s) in star.iter().enumerate() {
                if f(vals[i]) > fmin + tol {
                    continue;
                }
                let mut g = [0.0; 3];
                for a in 0..3 {
                    let mut xp = cur;
                    xp[a] += delta;
                    let mut xm = cur;
                    xm[a] -= delta;
                    let fp = f(self.raw_one(v, xp, s));
                    let fm = f(self.raw_one(v, xm, s));
                    g[a] = (fp - fm) / (2.0 * delta);
                }
                grads.push(g);
            }
            let d = min_norm_point(&grads);
            let dn2 = dot(d, d);
            if !(dn2 > 0.0 && dn2.is_finite()) {
                break;
            }
            let target = if by_d { self.dt } else { self.rt };
            let mut alpha = ((target - fmin) / dn2).min(0.3 * h / dn2.sqrt());
            let mut moved = false;
            for _ in 0..12 {
                let x = add(cur, scale(d, alpha));
                let k = self.eval_star(v, x, star, limit, cur_k);
                if k.d > 0.0 && k.better(cur_k) {
                    cur = x;
                    cur_k = k;
                    moved = true;
                    break;
                }
                alpha *= 0.5;
            }
            if !moved {
                break;
            }
        }
        (cur, cur_k)
    }

    fn apply_position(&mut self, v: u32, x: Vec3, star: &[u32]) {
        self.x[v as usize] = x;
        let limit = self.bound(self.r[star[0] as usize]);
        for &s in star {
            let tet = self.t[s as usize];
            self.q[s as usize] = self.eval(&tet, limit);
            for &w in &tet {
                self.vstamp[w as usize] = self.clock;
            }
        }
    }

    fn try_move(&mut self, v: u32) -> bool {
        if self.fixed_v[v as usize] {
            return false;
        }
        let star = self.star(v);
        if star.is_empty() {
            return false;
        }
        let old = self.key_of(&star);
        match self.best_position(v, &star, old, true) {
            Some((x, _)) => {
                self.apply_position(v, x, &star);
                self.rep.vertex_moves += 1;
                true
            }
            None => false,
        }
    }

    // ------------------------------------------------------------------------------------------
    // joint moves of several interior vertices

    /// The tets of the stars of `free`, sorted and without repeats.
    fn stars_of(&self, free: &[u32]) -> Vec<u32> {
        let mut s: Vec<u32> = free
            .iter()
            .flat_map(|&v| self.vt[v as usize].iter().copied())
            .collect();
        s.sort_unstable();
        s.dedup();
        s
    }

    /// The interior vertices of `seeds` and their interior neighbours (the lowest ids first) up to
    /// `cap` vertices in all, sorted.
    fn neighbourhood(&self, seeds: &[u32], cap: usize) -> Vec<u32> {
        let mut free: Vec<u32> = seeds
            .iter()
            .copied()
            .filter(|&v| !self.fixed_v[v as usize])
            .collect();
        free.sort_unstable();
        free.dedup();
        let mut nbr: Vec<u32> = self
            .stars_of(&free)
            .iter()
            .flat_map(|&s| self.t[s as usize])
            .filter(|&w| !self.fixed_v[w as usize] && free.binary_search(&w).is_err())
            .collect();
        nbr.sort_unstable();
        nbr.dedup();
        for w in nbr {
            if free.len() >= cap {
                break;
            }
            free.push(w);
        }
        free.sort_unstable();
        free
    }

    /// Key of the tets `tets` at the current positions, `Key::BOTTOM` as soon as it cannot beat
    /// `bar` or more than `max_hard` of them miss the targets themselves.
    fn eval_set(&mut self, tets: &[u32], bar: Key, max_hard: usize) -> Key {
        let mut k = Key::TOP;
        let mut hard = 0;
        for &s in tets {
            let tet = self.t[s as usize];
            let limit = self.bound(self.r[s as usize]);
            let ks = self.eval(&tet, limit);
            hard += usize::from(self.misses_hard(ks));
            k = k.meet(ks);
            if k.d <= 0.0 || !k.better(bar) || hard > max_hard {
                return Key::BOTTOM;
            }
        }
        k
    }

    /// A key below the targets themselves (without the margins).
    #[inline]
    fn misses_hard(&self, k: Key) -> bool {
        k.d < self.hard_d || k.r < self.hard_r
    }

    /// Unclipped (min dihedral, radius ratio) of tet `s` at the current positions.
    fn raw_tet(&mut self, s: u32) -> (f64, f64) {
        self.work += 1;
        let p = self.pts(&self.t[s as usize]);
        let (d, r, _) = tet_quality(&p);
        if d <= 0.0 || !positively_oriented(&p) {
            return (0.0, 0.0);
        }
        (d, r)
    }

    /// Steepest ascent of the worst tet of `tets` (the stars of `free`) over the positions of all
    /// vertices of `free` together, starting from the current positions whose key is `cur_k`:
    /// the direction is the point of least norm in the convex hull of the gradients (in
    /// `R^(3 × free)`, numerical) of the tets within a tolerance of the worst, the step halves
    /// until the key improves and no more tets miss the targets themselves than at the start.
    /// The vertices are left at the best positions found; returns their key.
    fn joint_ascent(&mut self, free: &[u32], tets: &[u32], mut cur_k: Key, h: f64) -> Key {
        let n = 3 * free.len();
        // no step may leave more tets missing the targets than there are now
        let max_hard = tets
            .iter()
            .filter(|&&s| self.misses_hard(self.q[s as usize]))
            .count();
        let delta = 1e-6 * h;
        let mut vals = vec![(0.0, 0.0); tets.len()];
        for _ in 0..40 {
            let by_d = cur_k.d < self.dt;
            if !by_d && cur_k.r >= self.rt {
                break;
            }
            for (i, &s) in tets.iter().enumerate() {
                vals[i] = self.raw_tet(s);
            }
            let f = |x: (f64, f64)| if by_d { x.0 } else { x.1 };
            let fmin = vals.iter().map(|&x| f(x)).fold(f64::INFINITY, f64::min);
            let tol = if by_d { 0.5 } else { 0.02 };
            let mut grads: Vec<Vec<f64>> = Vec::new();
            for (i, &s) in tets.iter().enumerate() {
                if f(vals[i]) > fmin + tol {
                    continue;
                }
                let mut g = vec![0.0; n];
                let tet = self.t[s as usize];
                for &v in &tet {
                    let Ok(j) = free.binary_search(&v) else {
                        continue;
                    };
                    let x0 = self.x[v as usize];
                    for a in 0..3 {
                        self.x[v as usize][a] = x0[a] + delta;
                        let fp = f(self.raw_tet(s));
                        self.x[v as usize][a] = x0[a] - delta;
                        let fm = f(self.raw_tet(s));
                        self.x[v as usize] = x0;
                        g[3 * j + a] = (fp - fm) / (2.0 * delta);
                    }
                }
                grads.push(g);
            }
            let d = min_norm_point_n(&grads, n);
            let dn2: f64 = d.iter().map(|x| x * x).sum();
            if !(dn2 > 0.0 && dn2.is_finite()) {
                break;
            }
            let target = if by_d { self.dt } else { self.rt };
            let mut alpha = ((target - fmin) / dn2).min(0.3 * h / dn2.sqrt());
            let saved: Vec<Vec3> = free.iter().map(|&v| self.x[v as usize]).collect();
            let mut moved = false;
            for _ in 0..12 {
                for (j, &v) in free.iter().enumerate() {
                    let s = saved[j];
                    self.x[v as usize] = [
                        s[0] + alpha * d[3 * j],
                        s[1] + alpha * d[3 * j + 1],
                        s[2] + alpha * d[3 * j + 2],
                    ];
                }
                let k = self.eval_set(tets, cur_k, max_hard);
                if k.d > 0.0 && k.better(cur_k) {
                    cur_k = k;
                    moved = true;
                    break;
                }
                alpha *= 0.5;
            }
            if !moved {
                for (j, &v) in free.iter().enumerate() {
                    self.x[v as usize] = saved[j];
                }
                break;
            }
        }
        cur_k
    }

    /// Mean edge length of the tets `tets`.
    fn mean_edge(&self, tets: &[u32]) -> f64 {
        let mut s = 0.0;
        for &t in tets {
            let p = self.pts(&self.t[t as usize]);
            for &(i, j) in &EDGES {
                s += norm(sub(p[i], p[j]));
            }
        }
        s / (6.0 * tets.len().max(1) as f64)
    }

    /// Store the current positions of `free` as moved: refresh the keys of `tets` (their stars).
    fn commit_positions(&mut self, tets: &[u32]) {
        for &s in tets {
            let tet = self.t[s as usize];
            let limit = self.bound(self.r[s as usize]);
            self.q[s as usize] = self.eval(&tet, limit);
            for &w in &tet {
                self.vstamp[w as usize] = self.clock;
            }
        }
    }

    /// Move the interior vertices of tet `t` and their interior neighbours together
    /// ([`Work::joint_ascent`]); kept when the tets they touch improve.
    fn try_joint_move(&mut self, t: u32) -> bool {
        let free = self.neighbourhood(&self.t[t as usize], JOINT_CAP);
        if free.len() < 2 {
            return false;
        }
        let tets = self.stars_of(&free);
        let old = self.key_of(&tets);
        let saved: Vec<Vec3> = free.iter().map(|&v| self.x[v as usize]).collect();
        let h = self.mean_edge(&tets);
        let k = self.joint_ascent(&free, &tets, old, h);
        if k.d > 0.0 && k.better(old) {
            self.commit_positions(&tets);
            self.rep.joint_moves += 1;
            return true;
        }
        for (j, &v) in free.iter().enumerate() {
            self.x[v as usize] = saved[j];
        }
        false
    }

    // ------------------------------------------------------------------------------------------
    // vertex insertion on an edge, a face or inside a tet

    /// Insert a vertex at the centroid of the simplex `sim` (2, 3 or 4 vertices): every tet
    /// containing `sim` is split into one tet per vertex of `sim`, then the new vertex is moved to
    /// its best place. Kept only when the new tets beat the replaced ones.
    fn try_insert(&mut self, sim: &[u32]) -> bool {
        let mut cav: Vec<u32> = self.vt[sim[0] as usize]
            .iter()
            .copied()
            .filter(|&t| sim[1..].iter().all(|w| self.t[t as usize].contains(w)))
            .collect();
        cav.sort_unstable();
        if cav.is_empty() {
            return false;
        }
        let reg = self.r[cav[0] as usize];
        if cav.iter().any(|&x| self.r[x as usize] != reg) {
            return false;
        }
        let old = self.key_of(&cav);
        let mut c = [0.0; 3];
        for &s in sim {
            c = add(c, self.x[s as usize]);
        }
        let c = scale(c, 1.0 / sim.len() as f64);
        let w = self.x.len() as u32;
        self.x.push(c);
        self.vt.push(Vec::new());
        self.fixed_v.push(false);
        self.vstamp.push(self.clock);
        let limit = self.bound(reg);
        let olds: Vec<[u32; 4]> = cav.iter().map(|&x| self.t[x as usize]).collect();
        for &x in &cav {
            self.kill(x);
        }
        let mut added = Vec::with_capacity(cav.len() * sim.len());
        let mut ok = true;
        for ot in &olds {
            for &s in sim {
                let nt = ot.map(|q| if q == s { w } else { q });
                let k = self.eval(&nt, limit);
                if k.d <= 0.0 {
                    ok = false;
                }
                added.push(self.add(nt, reg, k));
            }
        }
        let star = self.star(w);
        let mut key = if ok { self.key_of(&star) } else { Key::BOTTOM };
        if let Some((x, k)) = self.best_position(w, &star, key, true) {
            self.apply_position(w, x, &star);
            key = k;
        }
        let accepted = key.d > 0.0 && key.better(old);
        if accepted {
            match sim.len() {
                2 => self.rep.edge_splits += 1,
                3 => self.rep.face_splits += 1,
                _ => self.rep.tet_splits += 1,
            }
            self.rep.steiner_points += 1;
            return true;
        }
        // undo: the added tets are the last ones
        for &a in added.iter().rev() {
            self.kill(a);
        }
        let n_keep = self.t.len() - added.len();
        self.t.truncate(n_keep);
        self.r.truncate(n_keep);
        self.q.truncate(n_keep);
        self.tried.truncate(n_keep);
        for (x, ot) in cav.iter().zip(olds) {
            self.revive(*x, ot);
        }
        self.x.pop();
        self.vt.pop();
        self.fixed_v.pop();
        self.vstamp.pop();
        false
    }

    fn try_splits(&mut self, t: u32) -> bool {
        let tet = self.t[t as usize];
        let mut edges: Vec<(f64, [u32; 2])> = EDGES
            .iter()
            .map(|&(i, j)| sorted2(tet[i], tet[j]))
            .filter(|e| !self.fixed_e.contains(e))
            .map(|e| (norm(sub(self.x[e[0] as usize], self.x[e[1] as usize])), e))
            .collect();
        edges.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
        for (_, e) in edges {
            if self.try_insert(&e) {
                return true;
            }
        }
        for k in 0..4 {
            let f = sorted3([tet[(k + 1) % 4], tet[(k + 2) % 4], tet[(k + 3) % 4]]);
            if !self.fixed_f.contains(&f) && self.try_insert(&f) {
                return true;
            }
        }
        self.try_insert(&tet)
    }

    // ------------------------------------------------------------------------------------------
    // removal of an interior vertex by collapsing it onto a neighbour

    /// Collapse the interior vertex `x` onto its neighbour `y`: the tets of edge `x–y` vanish and
    /// `y` takes the place of `x` in the others. Kept when the link condition holds, every new
    /// tet is positive, the volume of the star is unchanged and the new tets beat the old star.
    fn try_collapse(&mut self, x: u32, y: u32) -> bool {
        if self.fixed_v[x as usize] {
            return false;
        }
        let star = self.star(x);
        let reg = self.r[star[0] as usize];
        if star.iter().any(|&s| self.r[s as usize] != reg) {
            return false;
        }
        let ring: Vec<u32> = star
            .iter()
            .copied()
            .filter(|&s| self.t[s as usize].contains(&y))
            .collect();
        if ring.is_empty() {
            return false;
        }
        // link condition: a vertex adjacent to both x and y lies in a tet of the edge x–y, and an
        // edge w–z forming triangles with both x and y forms a tet with the edge
        let nbrs = |w: &Work, a: u32| -> Vec<u32> {
            let mut n: Vec<u32> = w.vt[a as usize]
                .iter()
                .flat_map(|&s| w.t[s as usize])
                .filter(|&q| q != a)
                .collect();
            n.sort_unstable();
            n.dedup();
            n
        };
        let nx = nbrs(self, x);
        let ny = nbrs(self, y);
        let mut ring_v: Vec<u32> = ring
            .iter()
            .flat_map(|&s| self.t[s as usize])
            .filter(|&q| q != x && q != y)
            .collect();
        ring_v.sort_unstable();
        ring_v.dedup();
        for w in &nx {
            if *w != y && ny.binary_search(w).is_ok() && ring_v.binary_search(w).is_err() {
                return false;
            }
        }
        let tri_edges = |w: &Work, a: u32| -> HashSet<[u32; 2]> {
            let mut e = HashSet::new();
            for &s in &w.vt[a as usize] {
                let o: Vec<u32> = w.t[s as usize]
                    .iter()
                    .copied()
                    .filter(|&q| q != a)
                    .collect();
                e.insert(sorted2(o[0], o[1]));
                e.insert(sorted2(o[0], o[2]));
                e.insert(sorted2(o[1], o[2]));
            }
            e
        };
        let ex = tri_edges(self, x);
        let ey = tri_edges(self, y);
        let mut ring_e: HashSet<[u32; 2]> = HashSet::new();
        for &s in &ring {
            let o: Vec<u32> = self.t[s as usize]
                .iter()
                .copied()
                .filter(|&q| q != x && q != y)
                .collect();
            ring_e.insert(sorted2(o[0], o[1]));
        }
        for e in &ex {
            if !e.contains(&y) && ey.contains(e) && !ring_e.contains(e) {
                return false;
            }
        }
        let limit = self.bound(reg);
        let old = self.key_of(&star);
        let mut new = Vec::with_capacity(star.len());
        let mut keys = Vec::with_capacity(star.len());
        let mut key = Key::TOP;
        for &s in &star {
            let tet = self.t[s as usize];
            if tet.contains(&y) {
                continue;
            }
            let nt = tet.map(|q| if q == x { y } else { q });
            let k = self.eval(&nt, limit);
            if k.d <= 0.0 {
                return false;
            }
            key = key.meet(k);
            new.push(nt);
            keys.push(k);
        }
        if !key.better(old) {
            return false;
        }
        if !self.replace_cavity(&star, &new, &keys, reg) {
            return false;
        }
        self.rep.vertex_removals += 1;
        self.removed.insert(x);
        true
    }

    fn try_collapses(&mut self, t: u32) -> bool {
        let tet = self.t[t as usize];
        for &x in &tet {
            if self.fixed_v[x as usize] {
                continue;
            }
            let mut nbr: Vec<u32> = self.vt[x as usize]
                .iter()
                .flat_map(|&s| self.t[s as usize])
                .filter(|&q| q != x)
                .collect();
            nbr.sort_unstable();
            nbr.dedup();
            for y in nbr {
                if self.try_collapse(x, y) {
                    return true;
                }
            }
        }
        false
    }

    fn improve(&mut self, t: u32) -> bool {
        for k in 0..4 {
            if self.try_flip23(t, k) {
                return true;
            }
        }
        let tet = self.t[t as usize];
        for &(i, j) in &EDGES {
            if self.try_edge_removal(t, tet[i], tet[j]) {
                return true;
            }
        }
        for &v in &tet {
            if self.try_move(v) {
                return true;
            }
        }
        if self.try_joint_move(t) {
            return true;
        }
        if self.try_collapses(t) {
            return true;
        }
        // vertex insertion (the costly step) only for tets that miss the targets themselves
        let k = self.q[t as usize];
        let hard = k.d < self.hard_d || k.r < 0.5 * self.hard_r;
        if self.steiner && hard && self.alive(t) {
            return self.try_splits(t);
        }
        false
    }
}

/// The point of least norm in the convex hull of `g` (Frank–Wolfe iterations; exact enough for a
/// search direction). Zero for an empty set.
fn min_norm_point(g: &[Vec3]) -> Vec3 {
    let Some(&first) = g.first() else {
        return [0.0; 3];
    };
    let mut x = first;
    for _ in 0..64 {
        let (mut bi, mut bv) = (0, f64::INFINITY);
        for (i, gi) in g.iter().enumerate() {
            let v = dot(*gi, x);
            if v < bv {
                bv = v;
                bi = i;
            }
        }
        let xx = dot(x, x);
        if xx - bv <= 1e-12 * xx {
            break;
        }
        let e = sub(g[bi], x);
        let ee = dot(e, e);
        if ee <= 0.0 {
            break;
        }
        let t = (-dot(x, e) / ee).clamp(0.0, 1.0);
        x = add(x, scale(e, t));
    }
    x
}

/// [`min_norm_point`] in `R^n`: the point of least norm in the convex hull of `g`.
fn min_norm_point_n(g: &[Vec<f64>], n: usize) -> Vec<f64> {
    let Some(first) = g.first() else {
        return vec![0.0; n];
    };
    let dotn = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
    let mut x = first.clone();
    for _ in 0..64 {
        let (mut bi, mut bv) = (0, f64::INFINITY);
        for (i, gi) in g.iter().enumerate() {
            let v = dotn(gi, &x);
            if v < bv {
                bv = v;
                bi = i;
            }
        }
        let xx = dotn(&x, &x);
        if xx - bv <= 1e-12 * xx {
            break;
        }
        let e: Vec<f64> = g[bi].iter().zip(&x).map(|(a, b)| a - b).collect();
        let ee = dotn(&e, &e);
        if ee <= 0.0 {
            break;
        }
        let t = (-dotn(&x, &e) / ee).clamp(0.0, 1.0);
        for (xi, ei) in x.iter_mut().zip(&e) {
            *xi += t * ei;
        }
    }
    x
}

/// The bound [`TetOptReport::surface_bound_deg`] and its edge.
fn surface_bound(
    x: &[Vec3],
    tets: &[[u32; 4]],
    regions: &[i32],
    fixed_e: &HashSet<[u32; 2]>,
    fixed_f: &HashSet<[u32; 3]>,
) -> (f64, Option<[u32; 2]>) {
    use std::collections::BTreeMap;
    // (edge, region) -> (wedge angle, third vertices of the boundary faces at the edge)
    let mut fans: BTreeMap<([u32; 2], i32), (f64, Vec<u32>)> = BTreeMap::new();
    for (t, &r) in tets.iter().zip(regions) {
        let p = [
            x[t[0] as usize],
            x[t[1] as usize],
            x[t[2] as usize],
            x[t[3] as usize],
        ];
        let dih = crate::algo::quality::tet_dihedrals(p);
        for (k, &(i, j)) in EDGES.iter().enumerate() {
            let e = sorted2(t[i], t[j]);
            if !fixed_e.contains(&e) {
                continue;
            }
            let entry = fans.entry((e, r)).or_insert((0.0, Vec::new()));
            entry.0 += dih[k].to_degrees();
            for o in (0..4).filter(|&o| o != i && o != j) {
                if fixed_f.contains(&sorted3([t[i], t[j], t[o]])) {
                    entry.1.push(t[o]);
                }
            }
        }
    }
    let mut best = (180.0, None);
    for ((e, _), (alpha, far)) in &fans {
        // far holds the third vertex of each boundary face at the edge (in this region): the
        // cap tet is spanned by the edge and those two vertices
        let bound = if far.len() == 2 && *alpha < 180.0 {
            let (c, d) = (far[0], far[1]);
            let a = [x[e[0] as usize], x[e[1] as usize]];
            let mut cap = [a[0], a[1], x[c as usize], x[d as usize]];
            if !positively_oriented(&cap) {
                cap.swap(0, 1);
            }
            let q = if positively_oriented(&cap) {
                tet_quality(&cap).0
            } else {
                0.0
            };
            q.max(alpha / 2.0)
        } else if far.len() == 2 {
            alpha / 2.0
        } else {
            continue;
        };
        if bound < best.0 {
            best = (bound, Some(*e));
        }
    }
    best
}

/// Quality figures of a tet list: (min dihedral, fraction with ratio > 1/3, number below the
/// dihedral target, number below the ratio target).
fn figures(x: &[Vec3], tets: &[[u32; 4]], o: &TetOptOptions) -> (f64, f64, usize, usize) {
    let q: Vec<(f64, f64)> = tets
        .par_iter()
        .map(|t| {
            let p = [
                x[t[0] as usize],
                x[t[1] as usize],
                x[t[2] as usize],
                x[t[3] as usize],
            ];
            let (d, r, _) = tet_quality(&p);
            (d, r)
        })
        .collect();
    let mind = q.iter().map(|a| a.0).fold(f64::INFINITY, f64::min);
    let above = q.iter().filter(|a| a.1 > 1.0 / 3.0).count();
    let nd = q.iter().filter(|a| a.0 < o.min_dihedral_deg).count();
    let nr = q.iter().filter(|a| a.1 < o.min_radius_ratio).count();
    let frac = if q.is_empty() {
        f64::NAN
    } else {
        above as f64 / q.len() as f64
    };
    (if q.is_empty() { f64::NAN } else { mind }, frac, nd, nr)
}

fn check_options(o: &TetOptOptions) -> Result<()> {
    if !(0.0..60.0).contains(&o.min_dihedral_deg) {
        return Err(Error::InvalidArgument(format!(
            "min_dihedral_deg must be in [0, 60) degrees, got {}",
            o.min_dihedral_deg
        )));
    }
    if !(0.0..1.0).contains(&o.min_radius_ratio) {
        return Err(Error::InvalidArgument(format!(
            "min_radius_ratio must be in [0, 1), got {}",
            o.min_radius_ratio
        )));
    }
    let ok = |x: f64| x.is_finite() && x >= 0.0;
    if !ok(o.dihedral_margin_deg) || !ok(o.radius_ratio_margin) {
        return Err(Error::InvalidArgument(
            "dihedral_margin_deg and radius_ratio_margin must be finite and non-negative".into(),
        ));
    }
    for &(r, v) in &o.max_volume {
        if v.is_nan() || v <= 0.0 {
            return Err(Error::InvalidArgument(format!(
                "max_volume of region {r} must be positive, got {v}"
            )));
        }
    }
    if let Some(v) = o.global_max_volume {
        if v.is_nan() || v <= 0.0 {
            return Err(Error::InvalidArgument(format!(
                "global_max_volume must be positive, got {v}"
            )));
        }
    }
    Ok(())
}

/// Improve the tets of `mesh` worse than the targets without touching its boundary (see the module
/// documentation). Returns the new mesh (the same boundary triangles, markers and tables;
/// inserted vertices appended, collapsed ones dropped) and what was done.
///
/// # Errors
/// [`Error::InvalidArgument`] for options out of range; [`Error::InvalidMesh`] when the arrays do
/// not fit together, a coordinate is not finite, a tet repeats a vertex or is not positively
/// oriented, or a face is shared by more than two tets.
pub fn optimize_tets(mesh: &TetMesh, options: &TetOptOptions) -> Result<(TetMesh, TetOptReport)> {
    check_options(options)?;
    mesh.check_indices()?;
    if let Some(i) = mesh
        .positions
        .iter()
        .position(|p| !p.iter().all(|c| c.is_finite()))
    {
        return Err(Error::InvalidMesh(format!(
            "vertex {i} has a non-finite coordinate"
        )));
    }
    let x = mesh.positions.clone();
    let bad = mesh.tets.par_iter().enumerate().find_first(|(_, t)| {
        t[0] == t[1]
            || t[0] == t[2]
            || t[0] == t[3]
            || t[1] == t[2]
            || t[1] == t[3]
            || t[2] == t[3]
            || !positively_oriented(&[
                x[t[0] as usize],
                x[t[1] as usize],
                x[t[2] as usize],
                x[t[3] as usize],
            ])
    });
    if let Some((i, t)) = bad {
        return Err(Error::InvalidMesh(format!(
            "tet {i} {t:?} is flat, inverted or repeats a vertex: tets must be positively oriented"
        )));
    }
    // faces: hull faces and faces between regions are fixed; no face may have three tets
    let mut faces: Vec<([u32; 3], u32)> = Vec::with_capacity(4 * mesh.tets.len());
    for (i, t) in mesh.tets.iter().enumerate() {
        for k in 0..4 {
            faces.push((
                sorted3([t[(k + 1) % 4], t[(k + 2) % 4], t[(k + 3) % 4]]),
                i as u32,
            ));
        }
    }
    faces.par_sort_unstable();
    let mut fixed_f: HashSet<[u32; 3]> = mesh.boundary_faces.iter().map(|f| sorted3(*f)).collect();
    let mut i = 0;
    while i < faces.len() {
        let mut j = i + 1;
        while j < faces.len() && faces[j].0 == faces[i].0 {
            j += 1;
        }
        match j - i {
            1 => {
                fixed_f.insert(faces[i].0);
            }
            2 => {
                if mesh.regions[faces[i].1 as usize] != mesh.regions[faces[i + 1].1 as usize] {
                    fixed_f.insert(faces[i].0);
                }
            }
            _ => {
                return Err(Error::InvalidMesh(format!(
                    "face {:?} is shared by {} tets (at most two may share a face)",
                    faces[i].0,
                    j - i
                )))
            }
        }
        i = j;
    }
    drop(faces);
    let n = x.len();
    let mut fixed_v = vec![false; n];
    let mut fixed_e = HashSet::with_capacity(fixed_f.len() * 2);
    for f in &fixed_f {
        for &v in f {
            fixed_v[v as usize] = true;
        }
        fixed_e.insert([f[0], f[1]]);
        fixed_e.insert([f[0], f[2]]);
        fixed_e.insert([f[1], f[2]]);
    }
    let dt = options.min_dihedral_deg + options.dihedral_margin_deg;
    let rt = options.min_radius_ratio + options.radius_ratio_margin;
    let bounds = Bounds {
        per_region: options.max_volume.clone(),
        global: options.global_max_volume.unwrap_or(f64::INFINITY),
    };
    let q: Vec<Key> = mesh
        .tets
        .par_iter()
        .map(|t| {
            let p = [
                x[t[0] as usize],
                x[t[1] as usize],
                x[t[2] as usize],
                x[t[3] as usize],
            ];
            let (d, r, _) = tet_quality(&p);
            Key {
                d: d.min(dt),
                r: r.min(rt),
            }
        })
        .collect();
    let mut vt: Vec<Vec<u32>> = vec![Vec::new(); n];
    for (i, t) in mesh.tets.iter().enumerate() {
        for &v in t {
            vt[v as usize].push(i as u32);
        }
    }
    let (mind0, frac0, nd0, nr0) = figures(&x, &mesh.tets, options);
    let (bound, bound_edge) = surface_bound(&x, &mesh.tets, &mesh.regions, &fixed_e, &fixed_f);
    let n_work = q.iter().filter(|k| k.d < dt || k.r < rt).count() as u64;
    let budget = options.work_budget.unwrap_or(1_000_000 + 5_000 * n_work);
    let mut w = Work {
        x,
        t: mesh.tets.clone(),
        r: mesh.regions.clone(),
        q,
        vt,
        fixed_v,
        rep: TetOptReport {
            n_fixed_faces: fixed_f.len(),
            n_tets_before: mesh.tets.len(),
            min_dihedral_before: mind0,
            fraction_radius_ratio_above_third_before: frac0,
            n_below_min_dihedral_before: nd0,
            n_below_min_radius_ratio_before: nr0,
            surface_bound_deg: bound,
            surface_bound_edge: bound_edge,
            ..Default::default()
        },
        fixed_f,
        fixed_e,
        dt,
        rt,
        hard_d: options.min_dihedral_deg,
        hard_r: options.min_radius_ratio,
        bounds,
        work: 0,
        steiner: options.steiner_points,
        clock: 1,
        vstamp: vec![0; n],
        tried: vec![0; mesh.tets.len()],
        removed: HashSet::new(),
    };
    let (dmin, rmin) = (options.min_dihedral_deg, options.min_radius_ratio);
    let mut history: Vec<usize> = Vec::new();
    for _ in 0..options.max_passes {
        if w.work >= budget {
            w.rep.budget_exhausted = true;
            break;
        }
        let mut bad: Vec<(f64, u32)> = (0..w.t.len() as u32)
            .filter(|&t| w.alive(t))
            .filter_map(|t| {
                let k = w.q[t as usize];
                (k.d < dt || k.r < rt).then_some((k.d, t))
            })
            .collect();
        if bad.is_empty() {
            break;
        }
        let hard = bad
            .iter()
            .filter(|&&(_, t)| {
                let k = w.q[t as usize];
                k.d < dmin || k.r < rmin
            })
            .count();
        history.push(hard);
        let h = history.len();
        if h >= 4 && history[h - 1] >= history[h - 3] {
            break;
        }
        w.rep.passes += 1;
        bad.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let mut changed = 0usize;
        for &(_, t) in &bad {
            if w.work >= budget {
                w.rep.budget_exhausted = true;
                break;
            }
            if !w.alive(t) {
                continue;
            }
            let k = w.q[t as usize];
            if !(k.d < dt || k.r < rt) || w.unchanged_since_tried(t) {
                continue;
            }
            w.clock += 1;
            if w.improve(t) {
                changed += 1;
                w.clock += 1;
            } else if w.alive(t) {
                w.tried[t as usize] = w.clock;
            }
        }
        if changed == 0 || w.rep.budget_exhausted {
            break;
        }
    }
    // drop the collapsed vertices; the others keep their order
    let mut new_id: Vec<u32> = Vec::with_capacity(w.x.len());
    let mut positions = Vec::with_capacity(w.x.len());
    for (v, p) in w.x.iter().enumerate() {
        new_id.push(positions.len() as u32);
        if !w.removed.contains(&(v as u32)) {
            positions.push(*p);
        }
    }
    let mut tets = Vec::with_capacity(w.t.len());
    let mut regions = Vec::with_capacity(w.t.len());
    for (t, r) in w.t.iter().zip(&w.r) {
        if t[0] != u32::MAX {
            tets.push(t.map(|v| new_id[v as usize]));
            regions.push(*r);
        }
    }
    let boundary_faces: Vec<[u32; 3]> = mesh
        .boundary_faces
        .iter()
        .map(|f| f.map(|v| new_id[v as usize]))
        .collect();
    let (mind1, frac1, nd1, nr1) = figures(&positions, &tets, options);
    let mut rep = w.rep;
    rep.work = w.work;
    rep.n_tets_after = tets.len();
    rep.min_dihedral_after = mind1;
    rep.fraction_radius_ratio_above_third_after = frac1;
    rep.n_below_min_dihedral_after = nd1;
    rep.n_below_min_radius_ratio_after = nr1;
    let out = TetMesh {
        positions,
        tets,
        regions,
        boundary_faces,
        boundary_markers: mesh.boundary_markers.clone(),
        region_table: mesh.region_table.clone(),
        boundary_table: mesh.boundary_table.clone(),
    };
    Ok((out, rep))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn orientation_convention() {
        let p = [
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
        ];
        assert!(positively_oriented(&p));
        assert!(!positively_oriented(&[p[1], p[0], p[2], p[3]]));
        let (d, r, v) = tet_quality(&p);
        assert!((v - 1.0 / 6.0).abs() < 1e-15);
        assert!(d > 54.0 && d < 55.0); // the corner tet's smallest dihedral is acos(1/√3)
        assert!(r > 0.0 && r < 1.0);
    }

    #[test]
    fn ring_orientation_gives_positive_tets() {
        // u above, v below, ring counter-clockwise seen from u: (u, v, p0, p1) is negative
        let u = [0.0, 0.0, 1.0];
        let v = [0.0, 0.0, -1.0];
        let p0 = [1.0, 0.0, 0.0];
        let p1 = [0.0, 1.0, 0.0];
        let p2 = [-1.0, 0.0, 0.0];
        assert!(!positively_oriented(&[u, v, p0, p1]));
        assert!(positively_oriented(&[p0, p1, p2, u]));
        assert!(positively_oriented(&[p0, p2, p1, v]));
    }
}
