//! Self-intersection detection with exact predicates, following MeshLab's conventions.
//!
//! A face is *self-intersecting* when it intersects at least one other face of the same mesh.
//! Whether two faces intersect depends on how many vertex ids they share, because faces that
//! share vertices always touch there and that contact is not a defect.
//!
//! # Conventions
//! These are the rules of VCG's `Clean::SelfIntersections`, which MeshLab's and pymeshlab's
//! `compute_selection_by_self_intersections_per_face` apply, evaluated here with exact
//! arithmetic instead of floating point with tolerances:
//!
//! 1. **Candidate pairs.** Only two faces whose bounding boxes overlap *in their interiors*
//!    ([`Aabb::overlaps_interior`]) are tested. Faces whose boxes merely touch are never
//!    reported, and neither are two faces lying in the same axis-aligned plane (flat boxes),
//!    not even duplicates of each other.
//! 2. **Shared vertices** are counted with multiplicity: `k` is the number of corner pairs
//!    `(i, j)` with `f0[i] == f1[j]`, so a face with a repeated vertex id can give `k > 3`.
//!    - `k == 3`: the faces are the same triangle (duplicates) and intersect.
//!    - `k == 0`: the faces intersect when the closed triangles share a point — crossing,
//!      touching at a point or along a segment, or overlapping in a common plane
//!      ([`triangles_intersect`]).
//!    - `k == 1` (one shared vertex `v`): the faces intersect when the *mid-segment* of one
//!      face (from the midpoint of `v a` to the midpoint of `v b`, where `a`, `b` are its other
//!      corners) passes through the relative interior of the other face. The mid-segment of the
//!      face with the smaller id is probed first; if it meets the other face only on its
//!      boundary the pair does not intersect and the second probe is skipped; if it misses, the
//!      mid-segment of the other face is probed against the first. A probe lying in the plane
//!      of the probed face never hits, so coplanar overlapping fans are not reported, and a
//!      probe is only considered when its box overlaps the probed face's box in the interior.
//!    - any other `k` (a shared edge, or repeated ids): not intersecting.
//!
//! The mid-segment endpoints `(v + a) / 2` are generally not representable in floating point;
//! the probe is evaluated exactly anyway, by scaling about `v` by 2 (orientation signs are
//! invariant under that map): the plane test and the tests against the edges through `v`
//! become ordinary orientation tests of the mesh's points, and the test against the edge
//! opposite `v` becomes one orientation determinant with coordinates `2c - v`, evaluated with
//! a floating-point filter and an exact expansion fallback.
//!
//! MeshLab evaluates these tests in floating point: faces sharing no vertex go through
//! Möller's interval test (`NoDivTriTriIsect<double>`), and the probe through a line–triangle
//! test with absolute tolerances of `1e-6` on its determinant and on the barycentric
//! coordinates of the hit. On nearly degenerate configurations (slivers, vertices within about
//! `1e-12` of another face's plane, probes passing within `1e-6` of an edge) the two may
//! disagree; cellmesh's answer is the exact one for the rules above.
//!
//! **Degenerate faces** (repeated vertex ids, or three distinct collinear points) follow the
//! same rules: a zero-area face intersects a face sharing no vertex with it whenever the two
//! point sets meet, its mid-segment probes never hit and probes against it never hit (it has
//! no interior), and repeated ids raise `k` as described above.
//!
//! Faces that refer to missing vertices are skipped (call
//! [`SurfaceMesh::check_indices`](crate::mesh::SurfaceMesh::check_indices) to have them
//! reported). The results are sorted and do not depend on the number of threads.
//!
//! # References
//! - J. R. Shewchuk, "Adaptive precision floating-point arithmetic and fast robust geometric
//!   predicates", Discrete Comput. Geom. 18 (1997): orientation predicates and expansion
//!   arithmetic (two-sum, two-product, grow-expansion, scale-expansion).
//! - P. Guigue, O. Devillers, "Fast and robust triangle-triangle overlap test using orientation
//!   predicates", J. Graphics Tools 8(1) (2003): the plane-side rejection used first.

use rayon::prelude::*;
use robust::{orient2d, orient3d, Coord, Coord3D};

use super::bvh::{face_boxes, Aabb, Bvh};
use crate::geometry::Vec3;
use crate::mesh::SurfaceMesh;

/// Faces that intersect another face of the same mesh, ascending.
///
/// See the module documentation for the rules (MeshLab's, evaluated exactly).
///
/// # Examples
/// ```
/// use cellmesh_core::{algo::intersection::self_intersecting_faces, shapes};
/// assert!(self_intersecting_faces(&shapes::icosphere(1.0, 2)).is_empty());
/// ```
pub fn self_intersecting_faces(mesh: &SurfaceMesh) -> Vec<u32> {
    let mut faces: Vec<u32> = self_intersecting_pairs(mesh)
        .into_iter()
        .flatten()
        .collect();
    faces.par_sort_unstable();
    faces.dedup();
    faces
}

/// Pairs of intersecting faces `[i, j]` with `i < j`, sorted.
///
/// See the module documentation for the rules (MeshLab's, evaluated exactly).
pub fn self_intersecting_pairs(mesh: &SurfaceMesh) -> Vec<[u32; 2]> {
    let boxes = face_boxes(mesh);
    let bvh = Bvh::build(&boxes);
    bvh.self_overlaps(|i, j| {
        if !boxes[i as usize].overlaps_interior(&boxes[j as usize]) {
            return None;
        }
        let (fi, fj) = (mesh.faces[i as usize], mesh.faces[j as usize]);
        faces_intersect(&mesh.positions, fi, fj).then_some([i, j])
    })
}

/// Pairs `[i, j]` of a face `i` of `a` and a face `j` of `b` whose closed triangles share a
/// point (crossing, touching or overlapping), sorted.
///
/// The two meshes are separate vertex arrays, so no vertex is shared: this is the exact test
/// [`triangles_intersect`] on every pair whose closed boxes overlap (touching boxes included,
/// unlike the MeshLab convention of [`self_intersecting_pairs`]). Use it to check that nested
/// surfaces do not cross or touch.
pub fn intersecting_pairs_between(a: &SurfaceMesh, b: &SurfaceMesh) -> Vec<[u32; 2]> {
    let (ba, bb) = (Bvh::of_faces(a), Bvh::of_faces(b));
    let (na, nb) = (a.positions.len(), b.positions.len());
    ba.overlaps_with(&bb, |i, j| {
        let (fi, fj) = (a.faces[i as usize], b.faces[j as usize]);
        if !in_range(fi, na) || !in_range(fj, nb) {
            return None;
        }
        let ti = corners(&a.positions, fi);
        let tj = corners(&b.positions, fj);
        triangles_intersect(&ti, &tj).then_some([i, j])
    })
}

/// Whether two faces of one mesh intersect under the shared-vertex rules of the module
/// documentation (rule 2; the box prefilter of rule 1 is not applied here). `f0` is probed
/// first when the faces share one vertex, which matters only when its probe touches the other
/// face's boundary; [`self_intersecting_pairs`] passes the smaller face id first. A face
/// referring to a vertex missing from `positions` intersects nothing.
pub fn faces_intersect(positions: &[Vec3], f0: [u32; 3], f1: [u32; 3]) -> bool {
    if !in_range(f0, positions.len()) || !in_range(f1, positions.len()) {
        return false;
    }
    let mut shared = 0;
    let mut at = (0, 0);
    for i in 0..3 {
        for j in 0..3 {
            if f0[i] == f1[j] {
                if shared == 0 {
                    at = (i, j);
                }
                shared += 1;
            }
        }
    }
    let t0 = corners(positions, f0);
    let t1 = corners(positions, f1);
    match shared {
        3 => true,
        0 => triangles_intersect(&t0, &t1),
        1 => {
            let (i, j) = at;
            match probe(&t0, i, &t1, j) {
                Probe::Interior => true,
                Probe::Boundary => false,
                Probe::Miss => probe(&t1, j, &t0, i) == Probe::Interior,
            }
        }
        _ => false,
    }
}

/// Whether the closed triangles `t0` and `t1` share at least one point, decided exactly.
///
/// Touching at a point or along a segment counts, and so does overlap within a common plane.
/// Degenerate triangles (collinear or coincident corners) are treated as the segment or point
/// they are.
///
/// # Examples
/// ```
/// use cellmesh_core::algo::intersection::triangles_intersect;
/// let t0 = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
/// let crossing = [[0.2, 0.2, -1.0], [0.2, 0.2, 1.0], [3.0, 3.0, 0.0]];
/// let touching = [[1.0, 0.0, 0.0], [2.0, 0.0, 1.0], [2.0, 0.0, -1.0]];
/// let apart = [[0.0, 0.0, 1.0], [1.0, 0.0, 1.0], [0.0, 1.0, 1.0]];
/// assert!(triangles_intersect(&t0, &crossing));
/// assert!(triangles_intersect(&t0, &touching));
/// assert!(!triangles_intersect(&t0, &apart));
/// ```
pub fn triangles_intersect(t0: &[Vec3; 3], t1: &[Vec3; 3]) -> bool {
    // Side of each corner of one triangle with respect to the other's plane (all zero when the
    // other triangle is degenerate, so a degenerate triangle never causes a rejection here).
    let s0 = [
        o3(t1[0], t1[1], t1[2], t0[0]),
        o3(t1[0], t1[1], t1[2], t0[1]),
        o3(t1[0], t1[1], t1[2], t0[2]),
    ];
    if s0[0] != 0 && s0[0] == s0[1] && s0[0] == s0[2] {
        return false;
    }
    let s1 = [
        o3(t0[0], t0[1], t0[2], t1[0]),
        o3(t0[0], t0[1], t0[2], t1[1]),
        o3(t0[0], t0[1], t0[2], t1[2]),
    ];
    if s1[0] != 0 && s1[0] == s1[1] && s1[0] == s1[2] {
        return false;
    }
    let zero0 = s0 == [0, 0, 0];
    let zero1 = s1 == [0, 0, 0];
    if zero0 || zero1 {
        // All of t0 in the plane of t1 (or t1 degenerate), or the other way round.
        if let Some(k) = injective_projection(t1) {
            if zero0 {
                return triangles_intersect_2d(&project3(t0, k), &project3(t1, k));
            }
        }
        if let Some(k) = injective_projection(t0) {
            if zero1 {
                return triangles_intersect_2d(&project3(t0, k), &project3(t1, k));
            }
        }
        // Both degenerate: fall through to the edge tests (segments against segments).
    }
    // Not coplanar: the intersection, if any, contains a boundary point of one triangle, so it
    // is enough to test the edges of each triangle against the other triangle.
    for e in 0..3 {
        if segment_meets_triangle(t0[e], t0[(e + 1) % 3], t1) {
            return true;
        }
    }
    for e in 0..3 {
        if segment_meets_triangle(t1[e], t1[(e + 1) % 3], t0) {
            return true;
        }
    }
    false
}

/// [`triangles_intersect`] of two triangles whose closed boxes `b0` and `b1` (the exact boxes of
/// their corners) overlap but only touch on some axis `k` (one box ends at `c` where the other
/// begins), decided in the plane `x_k = c`; `None` when no axis touches.
///
/// Each triangle lies on one side of that plane, so they can meet only in it, and a triangle's
/// part in it is the hull of its corners there (one, two or three of them): the answer is whether
/// those hulls meet, an exact test in the other two coordinates (dropping `k` maps the plane onto
/// the coordinate plane without rounding). Faces of voxel surfaces touch so along the grid
/// planes, where the three-dimensional test falls to the slowest stage of its exact predicates.
pub fn touching_triangles_intersect(
    t0: &[Vec3; 3],
    t1: &[Vec3; 3],
    b0: &Aabb,
    b1: &Aabb,
) -> Option<bool> {
    for k in 0..3 {
        let c = if b0.max[k] == b1.min[k] {
            b0.max[k]
        } else if b1.max[k] == b0.min[k] {
            b1.max[k]
        } else {
            continue;
        };
        let on_plane = |t: &[Vec3; 3]| -> Option<[P2; 3]> {
            let mut out = [[0.0; 2]; 3];
            let mut n = 0;
            for p in t {
                if p[k] == c {
                    out[n] = project(*p, k);
                    n += 1;
                }
            }
            if n == 0 {
                return None;
            }
            for i in n..3 {
                out[i] = out[n - 1];
            }
            Some(out)
        };
        // (a box ending at `c` has a corner there; without one the boxes were not exact)
        let (Some(h0), Some(h1)) = (on_plane(t0), on_plane(t1)) else {
            return None;
        };
        return Some(triangles_intersect_2d(&h0, &h1));
    }
    None
}

#[inline]
fn in_range(f: [u32; 3], n: usize) -> bool {
    f.iter().all(|&v| (v as usize) < n)
}

#[inline]
fn corners(positions: &[Vec3], f: [u32; 3]) -> [Vec3; 3] {
    [
        positions[f[0] as usize],
        positions[f[1] as usize],
        positions[f[2] as usize],
    ]
}

// ---------------------------------------------------------------------------------------------
// One shared vertex: MeshLab's mid-segment probe, evaluated exactly.

/// Outcome of probing a triangle with the mid-segment of another.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Probe {
    /// The mid-segment misses the triangle, is parallel to its plane, or its box does not
    /// overlap the triangle's box in the interior.
    Miss,
    /// The mid-segment meets the closed triangle only on its boundary.
    Boundary,
    /// The mid-segment passes through the relative interior of the triangle.
    Interior,
}

/// Probe triangle `target` (whose corner `j` is the shared vertex) with the mid-segment of
/// triangle `source` (whose corner `i` is the shared vertex).
fn probe(source: &[Vec3; 3], i: usize, target: &[Vec3; 3], j: usize) -> Probe {
    let v = source[i];
    let a = source[(i + 1) % 3];
    let b = source[(i + 2) % 3];
    // target = (v, c, d) up to a cyclic rotation, which keeps its orientation.
    let c = target[(j + 1) % 3];
    let d = target[(j + 2) % 3];

    // Plane of the target: the endpoint (v + a)/2 = v + (a - v)/2 is on the same side as a.
    let sa = o3(v, c, d, a);
    let sb = o3(v, c, d, b);
    if sa == sb {
        // Both on one side, or the probe lies in the plane (or the target is degenerate).
        return Probe::Miss;
    }
    if !midsegment_box_overlaps_interior(v, a, b, &Aabb::of_triangle(target)) {
        return Probe::Miss;
    }
    // Side of the probe line against the three edges of the target, after scaling about v by
    // 2 (which maps the probe to the segment ab and c, d to 2c - v, 2d - v): against the edges
    // through v the scaled corner can be replaced by the original one.
    let e_vc = o3(a, b, v, c);
    let e_dv = o3(a, b, d, v);
    let e_cd = orient_scaled_edge(v, a, b, c, d);
    let e = [e_vc, e_cd, e_dv];
    let nonneg = e.iter().all(|&s| s >= 0);
    let nonpos = e.iter().all(|&s| s <= 0);
    if !(nonneg || nonpos) {
        Probe::Miss
    } else if e.iter().all(|&s| s != 0) {
        Probe::Interior
    } else {
        Probe::Boundary
    }
}

/// Whether the box of the segment from `(v + a)/2` to `(v + b)/2` overlaps `target` in the
/// interior ([`Aabb::overlaps_interior`]), with the midpoint coordinates compared exactly.
fn midsegment_box_overlaps_interior(v: Vec3, a: Vec3, b: Vec3, target: &Aabb) -> bool {
    for k in 0..3 {
        // min(p, q) < max_k  and  max(p, q) > min_k
        let below_max = cmp_midpoint(v[k], a[k], target.max[k]) < 0
            || cmp_midpoint(v[k], b[k], target.max[k]) < 0;
        let above_min = cmp_midpoint(v[k], a[k], target.min[k]) > 0
            || cmp_midpoint(v[k], b[k], target.min[k]) > 0;
        if !(below_max && above_min) {
            return false;
        }
    }
    true
}

/// Sign of `(x + y)/2 - t`, exact.
#[inline]
fn cmp_midpoint(x: f64, y: f64, t: f64) -> i8 {
    let (s, e) = two_sum(x, y);
    let t2 = 2.0 * t;
    if s < t2 {
        -1
    } else if s > t2 {
        1
    } else {
        sign(e)
    }
}

/// Sign of `orient3d(a, b, 2c - v, 2d - v)` (the orientation of the scaled probe `ab` against
/// the scaled edge opposite `v`), exact.
///
/// With Shewchuk's convention `orient3d(p, q, r, s) = det[p - s; q - s; r - s]`, this is the
/// sign of `det[a + v - 2d; b + v - 2d; c - d]` (the last row halved).
fn orient_scaled_edge(v: Vec3, a: Vec3, b: Vec3, c: Vec3, d: Vec3) -> i8 {
    // Floating-point filter.
    let mut r1 = [0.0; 3];
    let mut r2 = [0.0; 3];
    let mut r3 = [0.0; 3];
    let mut m1 = [0.0; 3];
    let mut m2 = [0.0; 3];
    let mut m3 = [0.0; 3];
    for k in 0..3 {
        r1[k] = (a[k] + v[k]) - 2.0 * d[k];
        r2[k] = (b[k] + v[k]) - 2.0 * d[k];
        r3[k] = c[k] - d[k];
        m1[k] = a[k].abs() + v[k].abs() + 2.0 * d[k].abs();
        m2[k] = b[k].abs() + v[k].abs() + 2.0 * d[k].abs();
        m3[k] = c[k].abs() + d[k].abs();
    }
    let det = r1[0] * (r2[1] * r3[2] - r2[2] * r3[1])
        + r1[1] * (r2[2] * r3[0] - r2[0] * r3[2])
        + r1[2] * (r2[0] * r3[1] - r2[1] * r3[0]);
    let permanent = m1[0] * (m2[1] * m3[2] + m2[2] * m3[1])
        + m1[1] * (m2[2] * m3[0] + m2[0] * m3[2])
        + m1[2] * (m2[0] * m3[1] + m2[1] * m3[0]);
    // Each of the six products carries at most about 12 rounding errors of relative size
    // f64::EPSILON / 2 with respect to the magnitudes above; 32 leaves a wide margin.
    let bound = 32.0 * f64::EPSILON * permanent;
    if det.is_finite() && bound.is_finite() && det.abs() > bound {
        return sign(det);
    }
    // Exact: rows as floating-point expansions.
    let row = |p: Vec3, k: usize| -> Vec<f64> {
        let mut e = vec![p[k]];
        e = grow_expansion(&e, v[k]);
        grow_expansion(&e, -2.0 * d[k])
    };
    let e1: Vec<Vec<f64>> = (0..3).map(|k| row(a, k)).collect();
    let e2: Vec<Vec<f64>> = (0..3).map(|k| row(b, k)).collect();
    let e3: Vec<Vec<f64>> = (0..3)
        .map(|k| {
            let (s, t) = two_sum(c[k], -d[k]);
            vec![t, s]
        })
        .collect();
    let minor = |j: usize, k: usize| -> Vec<f64> {
        let p = expansion_product(&e2[j], &e3[k]);
        let q = expansion_product(&e2[k], &e3[j]);
        expansion_diff(&p, &q)
    };
    let t0 = expansion_product(&e1[0], &minor(1, 2));
    let t1 = expansion_product(&e1[1], &minor(2, 0));
    let t2 = expansion_product(&e1[2], &minor(0, 1));
    let total = expansion_sum(&expansion_sum(&t0, &t1), &t2);
    expansion_sign(&total)
}

// ---------------------------------------------------------------------------------------------
// Exact predicates on closed segments and triangles.

#[inline]
fn sign(x: f64) -> i8 {
    if x > 0.0 {
        1
    } else if x < 0.0 {
        -1
    } else {
        0
    }
}

/// A point as the `robust` crate's coordinate type.
#[inline]
pub(crate) fn c3(p: Vec3) -> Coord3D<f64> {
    Coord3D {
        x: p[0],
        y: p[1],
        z: p[2],
    }
}

/// Sign of Shewchuk's `orient3d(a, b, c, d)`: positive when `d` is below the plane of `a, b, c`
/// seen counter-clockwise from above.
#[inline]
fn o3(a: Vec3, b: Vec3, c: Vec3, d: Vec3) -> i8 {
    sign(orient3d(c3(a), c3(b), c3(c), c3(d)))
}

type P2 = [f64; 2];

#[inline]
fn o2(a: P2, b: P2, c: P2) -> i8 {
    sign(orient2d(
        Coord { x: a[0], y: a[1] },
        Coord { x: b[0], y: b[1] },
        Coord { x: c[0], y: c[1] },
    ))
}

/// Drop coordinate `k`.
#[inline]
fn project(p: Vec3, k: usize) -> P2 {
    match k {
        0 => [p[1], p[2]],
        1 => [p[0], p[2]],
        _ => [p[0], p[1]],
    }
}

#[inline]
fn project3(t: &[Vec3; 3], k: usize) -> [P2; 3] {
    [project(t[0], k), project(t[1], k), project(t[2], k)]
}

/// A coordinate whose dropping keeps the triangle non-degenerate (so the projection is a
/// bijection of its plane onto a coordinate plane); `None` for a degenerate triangle.
fn injective_projection(t: &[Vec3; 3]) -> Option<usize> {
    (0..3).rev().find(|&k| {
        let p = project3(t, k);
        o2(p[0], p[1], p[2]) != 0
    })
}

/// Whether the closed segment `[p, q]` meets the closed triangle `t` (both possibly
/// degenerate).
fn segment_meets_triangle(p: Vec3, q: Vec3, t: &[Vec3; 3]) -> bool {
    let Some(k) = injective_projection(t) else {
        // A degenerate triangle is the segment between its extreme corners.
        let (h0, h1) = hull_of_collinear(t);
        return segments_meet_3d(p, q, h0, h1);
    };
    let sp = o3(t[0], t[1], t[2], p);
    let sq = o3(t[0], t[1], t[2], q);
    if sp == sq && sp != 0 {
        return false;
    }
    if sp == 0 && sq == 0 {
        let tp = project3(t, k);
        return segment_meets_triangle_2d(project(p, k), project(q, k), &tp);
    }
    // The line pq crosses the plane at one point, inside the segment: it lies in the closed
    // triangle iff the line passes no edge on the wrong side.
    let e = [
        o3(p, q, t[0], t[1]),
        o3(p, q, t[1], t[2]),
        o3(p, q, t[2], t[0]),
    ];
    e.iter().all(|&s| s >= 0) || e.iter().all(|&s| s <= 0)
}

/// The extreme corners of a degenerate (collinear) triangle.
fn hull_of_collinear(t: &[Vec3; 3]) -> (Vec3, Vec3) {
    for k in 0..3 {
        if t[0][k] != t[1][k] || t[0][k] != t[2][k] {
            let mut lo = t[0];
            let mut hi = t[0];
            for &p in &t[1..] {
                if p[k] < lo[k] {
                    lo = p;
                }
                if p[k] > hi[k] {
                    hi = p;
                }
            }
            return (lo, hi);
        }
    }
    (t[0], t[0])
}

/// Whether the closed segments `[p, q]` and `[r, s]` (possibly points) meet.
fn segments_meet_3d(p: Vec3, q: Vec3, r: Vec3, s: Vec3) -> bool {
    if o3(p, q, r, s) != 0 {
        return false;
    }
    // Coplanar: some coordinate projection is a bijection of a common plane, and the sets meet
    // iff they meet in that projection; every projection of meeting sets meets.
    (0..3).all(|k| segments_meet_2d(project(p, k), project(q, k), project(r, k), project(s, k)))
}

/// Whether the closed segments `[p, q]` and `[r, s]` of the plane (possibly points) meet.
fn segments_meet_2d(p: P2, q: P2, r: P2, s: P2) -> bool {
    if p == q {
        return point_on_segment_2d(p, r, s);
    }
    if r == s {
        return point_on_segment_2d(r, p, q);
    }
    let a = o2(p, q, r);
    let b = o2(p, q, s);
    if a == 0 && b == 0 {
        // Collinear: on a common line the closed boxes meet iff the segments do.
        return (0..2)
            .all(|k| p[k].min(q[k]) <= r[k].max(s[k]) && r[k].min(s[k]) <= p[k].max(q[k]));
    }
    if a * b > 0 {
        return false;
    }
    let c = o2(r, s, p);
    let d = o2(r, s, q);
    c * d <= 0
}

fn point_on_segment_2d(x: P2, r: P2, s: P2) -> bool {
    if r == s {
        return x == r;
    }
    o2(r, s, x) == 0 && (0..2).all(|k| r[k].min(s[k]) <= x[k] && x[k] <= r[k].max(s[k]))
}

/// Whether `x` lies in the closed non-degenerate triangle `t`.
fn point_in_triangle_2d(x: P2, t: &[P2; 3]) -> bool {
    let e = [o2(t[0], t[1], x), o2(t[1], t[2], x), o2(t[2], t[0], x)];
    e.iter().all(|&s| s >= 0) || e.iter().all(|&s| s <= 0)
}

#[inline]
fn is_degenerate_2d(t: &[P2; 3]) -> bool {
    o2(t[0], t[1], t[2]) == 0
}

fn segment_meets_triangle_2d(p: P2, q: P2, t: &[P2; 3]) -> bool {
    if !is_degenerate_2d(t) && (point_in_triangle_2d(p, t) || point_in_triangle_2d(q, t)) {
        return true;
    }
    (0..3).any(|e| segments_meet_2d(p, q, t[e], t[(e + 1) % 3]))
}

/// Whether two closed triangles of the plane (possibly degenerate) meet: some edges cross, or
/// one triangle holds a corner of the other.
fn triangles_intersect_2d(t0: &[P2; 3], t1: &[P2; 3]) -> bool {
    for i in 0..3 {
        for j in 0..3 {
            if segments_meet_2d(t0[i], t0[(i + 1) % 3], t1[j], t1[(j + 1) % 3]) {
                return true;
            }
        }
    }
    (!is_degenerate_2d(t1) && point_in_triangle_2d(t0[0], t1))
        || (!is_degenerate_2d(t0) && point_in_triangle_2d(t1[0], t0))
}

// ---------------------------------------------------------------------------------------------
// Floating-point expansion arithmetic (Shewchuk 1997): a value is an unevaluated sum of f64
// components, non-overlapping and ordered by increasing magnitude (zeros allowed).

/// `a + b = s + e` exactly, with `s = fl(a + b)`.
#[inline]
fn two_sum(a: f64, b: f64) -> (f64, f64) {
    let s = a + b;
    let bb = s - a;
    let err = (a - (s - bb)) + (b - bb);
    (s, err)
}

/// `a * b = p + e` exactly, with `p = fl(a * b)` (fused multiply-add gives the error).
#[inline]
fn two_product(a: f64, b: f64) -> (f64, f64) {
    let p = a * b;
    (p, a.mul_add(b, -p))
}

/// `e + b` as an expansion.
fn grow_expansion(e: &[f64], b: f64) -> Vec<f64> {
    let mut out = Vec::with_capacity(e.len() + 1);
    let mut q = b;
    for &x in e {
        let (s, err) = two_sum(q, x);
        if err != 0.0 {
            out.push(err);
        }
        q = s;
    }
    if q != 0.0 || out.is_empty() {
        out.push(q);
    }
    out
}

fn expansion_sum(e: &[f64], f: &[f64]) -> Vec<f64> {
    let mut out = e.to_vec();
    for &x in f {
        out = grow_expansion(&out, x);
    }
    out
}

fn expansion_diff(e: &[f64], f: &[f64]) -> Vec<f64> {
    let neg: Vec<f64> = f.iter().map(|x| -x).collect();
    expansion_sum(e, &neg)
}

/// `e * b` as an expansion.
fn scale_expansion(e: &[f64], b: f64) -> Vec<f64> {
    let mut out = Vec::with_capacity(2 * e.len());
    if e.is_empty() {
        return out;
    }
    let (mut q, lo) = two_product(e[0], b);
    out.push(lo);
    for &x in &e[1..] {
        let (p1, p0) = two_product(x, b);
        let (s, err) = two_sum(q, p0);
        out.push(err);
        let (s2, err2) = two_sum(p1, s);
        out.push(err2);
        q = s2;
    }
    out.push(q);
    out
}

fn expansion_product(e: &[f64], f: &[f64]) -> Vec<f64> {
    let mut out: Vec<f64> = Vec::new();
    for &x in f {
        out = expansion_sum(&out, &scale_expansion(e, x));
    }
    out
}

/// Sign of a non-overlapping expansion: that of its largest-magnitude component.
fn expansion_sign(e: &[f64]) -> i8 {
    let mut best = 0.0f64;
    for &x in e {
        if x.abs() > best.abs() {
            best = x;
        }
    }
    sign(best)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn touching_boxes_decide_as_the_full_test() {
        // triangles with corners on a coarse grid (many coplanar, collinear, repeated and
        // touching configurations): wherever the boxes only touch, the plane test agrees with
        // triangles_intersect, and both answers occur
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state % 5) as f64 * 0.5
        };
        let (mut touching, mut meeting) = (0, 0);
        for _ in 0..200_000 {
            let mut tri = || {
                [
                    [next(), next(), next()],
                    [next(), next(), next()],
                    [next(), next(), next()],
                ]
            };
            let (t0, t1) = (tri(), tri());
            let (b0, b1) = (Aabb::of_triangle(&t0), Aabb::of_triangle(&t1));
            if !b0.overlaps(&b1) || b0.overlaps_interior(&b1) {
                continue;
            }
            let fast = touching_triangles_intersect(&t0, &t1, &b0, &b1);
            assert_eq!(fast, Some(triangles_intersect(&t0, &t1)), "{t0:?} {t1:?}");
            touching += 1;
            meeting += usize::from(fast == Some(true));
        }
        assert!(
            touching > 10_000 && meeting > 1000 && meeting < touching,
            "{touching} {meeting}"
        );
        let unit = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
        let far = [[5.0, 5.0, 5.0], [6.0, 5.0, 5.0], [5.0, 6.0, 5.0]];
        let b = (Aabb::of_triangle(&unit), Aabb::of_triangle(&far));
        assert_eq!(touching_triangles_intersect(&unit, &far, &b.0, &b.1), None);
    }

    #[test]
    fn scaled_edge_orientation_matches_orient3d_when_representable() {
        // With small integers, 2c - v is exact, so orient3d on the scaled points is exact too.
        let pts: Vec<Vec3> = (0..40)
            .map(|i| {
                let x = ((i * 7919) % 13) as f64 - 6.0;
                let y = ((i * 104729) % 11) as f64 - 5.0;
                let z = ((i * 1299709) % 7) as f64 - 3.0;
                [x, y, z]
            })
            .collect();
        let mut nonzero = 0;
        for w in pts.windows(5) {
            let [v, a, b, c, d] = [w[0], w[1], w[2], w[3], w[4]];
            let c2 = [2.0 * c[0] - v[0], 2.0 * c[1] - v[1], 2.0 * c[2] - v[2]];
            let d2 = [2.0 * d[0] - v[0], 2.0 * d[1] - v[1], 2.0 * d[2] - v[2]];
            let want = o3(a, b, c2, d2);
            assert_eq!(orient_scaled_edge(v, a, b, c, d), want);
            nonzero += (want != 0) as i32;
        }
        assert!(nonzero > 10);
    }

    #[test]
    fn scaled_edge_orientation_exact_on_near_degenerate_input() {
        // d on the line through the scaled points, perturbed by one ulp: the filter must defer
        // to the exact path and still get the sign right.
        let v = [0.1, 0.2, 0.3];
        let a = [1.0, 0.0, 0.0];
        let b = [0.0, 1.0, 0.0];
        let c = [0.3, 0.3, 0.7];
        let d = [0.3, 0.3, 0.7];
        assert_eq!(orient_scaled_edge(v, a, b, c, d), 0);
        let d_up = [0.3, 0.3, f64::from_bits(0.7f64.to_bits() + 1)];
        let d_dn = [0.3, 0.3, f64::from_bits(0.7f64.to_bits() - 1)];
        let s_up = orient_scaled_edge(v, a, b, c, d_up);
        let s_dn = orient_scaled_edge(v, a, b, c, d_dn);
        assert!(s_up != 0 && s_dn != 0 && s_up == -s_dn);
    }

    #[test]
    fn expansions_are_exact() {
        let x = 1.0 + f64::EPSILON;
        let e = scale_expansion(&[x], x); // 1 + 2eps + eps^2
        let minus_one = grow_expansion(&e, -1.0);
        let minus_2eps = grow_expansion(&minus_one, -2.0 * f64::EPSILON);
        assert_eq!(expansion_sign(&minus_2eps), 1);
        let rest = grow_expansion(&minus_2eps, -f64::EPSILON * f64::EPSILON);
        assert_eq!(expansion_sign(&rest), 0);
        assert_eq!(cmp_midpoint(1.0, f64::EPSILON, 0.5), 1);
        assert_eq!(cmp_midpoint(1.0, 0.0, 0.5), 0);
    }
}
