//! Face pairs that lie in one plane up to rounding, where floating-point triangle–triangle tests
//! decide at random, and a sub-visible offset that makes them decidable.
//!
//! Two faces that share no vertex, whose boxes overlap and whose corners all lie within rounding
//! of the other face's plane (a flat wall remeshed with vertices projected onto it) do not
//! intersect, and cellmesh's exact test says so. A floating-point interval test (Möller's, as
//! MeshLab runs it without its coplanarity snap) sees the signed plane distances as rounding
//! noise of random sign: when the noise makes each triangle straddle the other's plane, it
//! intersects two intervals on a "line of intersection" computed from two nearly parallel
//! normals, which is noise too, and may report an intersection between faces almost an edge
//! length apart. Only planes that are not axis-aligned do this (an axis-aligned plane gives
//! exact zeros and the coplanar branch, which is sound).
//!
//! [`separate_coplanar_pairs`] moves the corners of such pairs off their plane by a tiny
//! deterministic offset along the vertex normal (a millionth of the mean edge length, and at
//! least `1e-8` of the largest coordinate so that it stays far above rounding, but never more
//! than `1e-4` of the mean edge length), alternating in
//! sign from vertex to vertex, so that the two planes are no longer parallel within rounding:
//! every plane distance is then much larger than its rounding error and any floating-point
//! test gets the answer right. A move that would make a face cross another one (exact test,
//! the rules of [`crate::algo::intersection`]) or flip a face is undone.
//!
//! # Conventions
//! Coplanar within rounding: every corner of each face is within `relative_tolerance` times
//! the largest absolute coordinate of the two faces (at most `1e-7` of their longest edge) of
//! the other face's plane. Faces sharing a vertex are not concerned (MeshLab probes those with
//! a line–triangle test that treats a probe in the plane as a miss).
//!
//! # References
//! - T. Möller, "A fast triangle-triangle intersection test", J. Graphics Tools 2(2) (1997):
//!   the interval test whose coplanar case needs exact zero plane distances.

use rayon::prelude::*;

use super::bvh::{face_boxes, Aabb, Bvh};
use super::intersection::faces_intersect;
use crate::algo::lst::vertex_normals;
use crate::geometry::{add, cross, dist, dot, norm, scale, sub, Vec3};
use crate::mesh::topology::VertexFaces;
use crate::mesh::SurfaceMesh;

/// Options of [`separate_coplanar_pairs`].
#[derive(Debug, Clone, PartialEq)]
pub struct CoplanarOptions {
    /// Plane distances up to this fraction of the largest absolute coordinate count as zero
    /// (default `1e-10`; rounding errors of a plane distance are about `1e-15` of it).
    pub relative_tolerance: f64,
    /// Size of the offset (default: `1e-6` times the mean edge length, at least `1e-8` times the
    /// largest absolute coordinate, at most `1e-4` times the mean edge length). Each moved vertex
    /// moves by between half of it and all of it.
    pub offset: Option<f64>,
    /// Rounds of detection and offset (default 4); each round moves only what is still coplanar.
    pub rounds: usize,
    /// Vertices that must not move (indexed by vertex; shorter than the vertex array or empty:
    /// the rest may move), e.g. the corners of the input that a remesh keeps exactly.
    pub fixed_vertices: Vec<bool>,
}

impl Default for CoplanarOptions {
    fn default() -> Self {
        Self {
            relative_tolerance: 1e-10,
            offset: None,
            rounds: 4,
            fixed_vertices: Vec::new(),
        }
    }
}

/// What [`separate_coplanar_pairs`] found and did.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct CoplanarReport {
    /// Coplanar-within-rounding pairs of the input mesh.
    pub pairs_before: usize,
    /// Such pairs left in the output (moves that were undone, or the round budget).
    pub pairs_after: usize,
    /// Vertices moved off their plane.
    pub vertices_moved: usize,
    /// Largest move (the offset used).
    pub offset: f64,
    /// Moves undone because a face would have crossed another one or flipped.
    pub moves_undone: usize,
}

/// Pairs `[i, j]` (`i < j`, sorted) of faces sharing no vertex, with overlapping closed boxes,
/// that lie in one plane within `relative_tolerance` (see the module documentation).
pub fn coplanar_pairs(mesh: &SurfaceMesh, relative_tolerance: f64) -> Vec<[u32; 2]> {
    let n = mesh.positions.len();
    let boxes = face_boxes(mesh);
    let bvh = Bvh::build(&boxes);
    bvh.self_overlaps(|i, j| {
        let (fi, fj) = (mesh.faces[i as usize], mesh.faces[j as usize]);
        if fi.iter().chain(&fj).any(|&v| v as usize >= n) || fi.iter().any(|v| fj.contains(v)) {
            return None;
        }
        let ti = fi.map(|v| mesh.positions[v as usize]);
        let tj = fj.map(|v| mesh.positions[v as usize]);
        coplanar_within(&ti, &tj, relative_tolerance).then_some([i, j])
    })
}

/// Whether every corner of each triangle lies within `rel` × (largest absolute coordinate of
/// the six corners) of the other's plane, and the plane is not axis-aligned (then floating-point
/// plane distances are exact zeros, which the coplanar branch of a float test handles). A
/// degenerate triangle has no plane: false. The distance bound is at most `1e-7` of the longest
/// edge of the two triangles: far from the origin `rel` × the coordinate would count faces
/// visibly apart as one plane.
fn coplanar_within(a: &[Vec3; 3], b: &[Vec3; 3], rel: f64) -> bool {
    // six corners with one equal coordinate: the plane distances are exact zeros
    if (0..3).any(|k| a.iter().chain(b).all(|p| p[k] == a[0][k])) {
        return false;
    }
    let s = a
        .iter()
        .chain(b)
        .flatten()
        .fold(0.0f64, |m, x| m.max(x.abs()));
    let longest = a
        .iter()
        .zip(a.iter().cycle().skip(1))
        .chain(b.iter().zip(b.iter().cycle().skip(1)))
        .fold(0.0f64, |m, (&p, &q)| m.max(dist(p, q)));
    let tol = (rel * s).min(1e-7 * longest);
    let near = |t: &[Vec3; 3], q: &[Vec3; 3]| {
        let n = cross(sub(t[1], t[0]), sub(t[2], t[0]));
        let nn = norm(n);
        if nn.is_nan() || nn <= 0.0 {
            return false;
        }
        let n = scale(n, 1.0 / nn);
        q.iter().all(|&p| dot(n, sub(p, t[0])).abs() <= tol)
    };
    near(a, b) && near(b, a)
}

/// A deterministic factor in `[-1, -0.5] ∪ [0.5, 1]` for vertex `v` in round `round`.
fn sign_factor(v: u32, round: usize) -> f64 {
    // splitmix64 of (v, round)
    let mut z = (u64::from(v) << 8 | round as u64).wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    let u = (z >> 11) as f64 / (1u64 << 53) as f64; // [0, 1)
    let m = 0.5 + 0.5 * (2.0 * u).fract();
    if u < 0.5 {
        -m
    } else {
        m
    }
}

/// Move the corners of coplanar-within-rounding face pairs off their plane by a tiny offset
/// (see the module documentation); returns the mesh and a report. Faces, markers and the
/// marker table are unchanged; so is every vertex that is not a corner of such a pair, and
/// every vertex of `options.fixed_vertices` (a pair whose six corners are all fixed stays).
///
/// # Examples
/// ```
/// use cellmesh_core::algo::coplanar::{coplanar_pairs, separate_coplanar_pairs, CoplanarOptions};
/// use cellmesh_core::mesh::SurfaceMesh;
/// // two triangles in the plane x + y = 1 (not axis-aligned) whose boxes overlap, a gap apart
/// let p = |x: f64, z: f64| [x, 1.0 - x, z];
/// let positions = vec![p(0.0, 0.0), p(0.3, 0.0), p(0.0, 0.3), p(0.3, 0.3), p(0.05, 0.3), p(0.3, 0.05)];
/// let mesh = SurfaceMesh::new(positions, vec![[0, 1, 2], [3, 4, 5]]).unwrap();
/// assert_eq!(coplanar_pairs(&mesh, 1e-10).len(), 1);
/// let (out, report) = separate_coplanar_pairs(&mesh, &CoplanarOptions::default());
/// assert_eq!((report.pairs_before, report.pairs_after), (1, 0));
/// assert!(coplanar_pairs(&out, 1e-10).is_empty());
/// ```
pub fn separate_coplanar_pairs(
    mesh: &SurfaceMesh,
    options: &CoplanarOptions,
) -> (SurfaceMesh, CoplanarReport) {
    let mut report = CoplanarReport::default();
    let mut out = mesh.clone();
    let mut pairs = coplanar_pairs(&out, options.relative_tolerance);
    report.pairs_before = pairs.len();
    if pairs.is_empty() {
        return (out, report);
    }
    let n = out.positions.len();
    let offset = options.offset.unwrap_or_else(|| {
        let (mut sum, mut count) = (0.0, 0usize);
        for f in &out.faces {
            for k in 0..3 {
                sum += dist(
                    out.positions[f[k] as usize],
                    out.positions[f[(k + 1) % 3] as usize],
                );
                count += 1;
            }
        }
        let largest = out
            .positions
            .iter()
            .flatten()
            .fold(0.0f64, |m, x| m.max(x.abs()));
        // never more than 1e-4 of an edge: far from the origin (coordinates 10⁶ edge lengths
        // and more) the share of the coordinate would move vertices by edge lengths
        let mean = sum / count.max(1) as f64;
        (1e-6 * mean).max(1e-8 * largest).min(1e-4 * mean)
    });
    report.offset = offset;
    let vf = VertexFaces::build(n, &out.faces);
    let mut moved = vec![false; n];
    for round in 0..options.rounds {
        if pairs.is_empty() {
            break;
        }
        let mut vertices: Vec<u32> = pairs
            .iter()
            .flat_map(|&[i, j]| {
                let (fi, fj) = (out.faces[i as usize], out.faces[j as usize]);
                [fi, fj].into_iter().flatten()
            })
            .collect();
        vertices.sort_unstable();
        vertices.dedup();
        vertices.retain(|&v| {
            !options
                .fixed_vertices
                .get(v as usize)
                .copied()
                .unwrap_or(false)
        });
        if vertices.is_empty() {
            break;
        }
        let normals = vertex_normals(&out);
        let old: Vec<Vec3> = vertices
            .iter()
            .map(|&v| out.positions[v as usize])
            .collect();
        for &v in &vertices {
            let nv = normals[v as usize];
            let p = out.positions[v as usize];
            out.positions[v as usize] = add(p, scale(nv, offset * sign_factor(v, round)));
        }
        // undo moves that make a face cross another one or flip, until none is left
        let mut todo: Vec<u32> = vertices.clone();
        for _ in 0..8 {
            let bad = bad_vertices(mesh, &out, &vf, &todo, &vertices);
            if bad.is_empty() {
                break;
            }
            for &v in &bad {
                let k = vertices.binary_search(&v).expect("a moved vertex");
                if out.positions[v as usize] != old[k] {
                    out.positions[v as usize] = old[k];
                    report.moves_undone += 1;
                }
            }
            todo = bad;
        }
        for (k, &v) in vertices.iter().enumerate() {
            if out.positions[v as usize] != old[k] {
                moved[v as usize] = true;
            }
        }
        pairs = coplanar_pairs(&out, options.relative_tolerance);
    }
    report.pairs_after = pairs.len();
    report.vertices_moved = moved.iter().filter(|&&m| m).count();
    (out, report)
}

/// Vertices of `movable` (sorted) at the corners of faces around `around` that now cross a face
/// they did not cross in `before` (exact test, MeshLab's rules) or point the other way.
fn bad_vertices(
    before: &SurfaceMesh,
    out: &SurfaceMesh,
    vf: &VertexFaces,
    around: &[u32],
    movable: &[u32],
) -> Vec<u32> {
    let mut faces: Vec<u32> = around
        .iter()
        .flat_map(|&v| vf.of(v as usize).iter().copied())
        .collect();
    faces.sort_unstable();
    faces.dedup();
    let boxes = face_boxes(out);
    let bvh = Bvh::build(&boxes);
    let tri = |m: &SurfaceMesh, f: u32| m.faces[f as usize].map(|v| m.positions[v as usize]);
    let normal = |t: [Vec3; 3]| cross(sub(t[1], t[0]), sub(t[2], t[0]));
    let mut bad: Vec<u32> = faces
        .par_iter()
        .flat_map_iter(|&f| {
            let flipped = dot(normal(tri(before, f)), normal(tri(out, f))) <= 0.0;
            let crossing = !flipped && {
                let query: Aabb = boxes[f as usize];
                let mut hit = false;
                bvh.for_each_in_box(&query, |g| {
                    if hit || g == f || !boxes[f as usize].overlaps_interior(&boxes[g as usize]) {
                        return;
                    }
                    let (a, b) = if f < g { (f, g) } else { (g, f) };
                    let (fa, fb) = (out.faces[a as usize], out.faces[b as usize]);
                    if faces_intersect(&out.positions, fa, fb)
                        && !faces_intersect(&before.positions, fa, fb)
                    {
                        hit = true;
                    }
                });
                hit
            };
            let fv = out.faces[f as usize];
            (flipped || crossing).then_some(fv).into_iter().flatten()
        })
        .filter(|v| movable.binary_search(v).is_ok())
        .collect();
    bad.sort_unstable();
    bad.dedup();
    bad
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::algo::intersection::self_intersecting_pairs;
    use crate::shapes;

    /// An icosphere rotated so that no face is axis-aligned, its faces flattened onto a few
    /// planes is hard to build; instead: a cube-like prism with a 45° wall, finely triangulated.
    fn diagonal_wall(n: usize) -> SurfaceMesh {
        // a grid on the plane x + y = 10 (u along (1,-1,0)/√2, w along z), coordinates rounded
        let mut positions = Vec::new();
        let mut faces = Vec::new();
        let h = 0.5;
        for i in 0..=n {
            for j in 0..=n {
                let u = i as f64 * h + if j % 2 == 1 { 0.5 * h } else { 0.0 };
                let x = 3.0 + u / 2f64.sqrt();
                positions.push([x, 10.0 - x, j as f64 * h * 0.866]);
            }
        }
        let id = |i: usize, j: usize| (i * (n + 1) + j) as u32;
        for i in 0..n {
            for j in 0..n {
                faces.push([id(i, j), id(i + 1, j), id(i, j + 1)]);
                faces.push([id(i + 1, j), id(i + 1, j + 1), id(i, j + 1)]);
            }
        }
        SurfaceMesh::new(positions, faces).unwrap()
    }

    /// Largest distance a vertex moved from `before` to `after`.
    fn max_move(before: &SurfaceMesh, after: &SurfaceMesh) -> f64 {
        before
            .positions
            .iter()
            .zip(&after.positions)
            .map(|(a, b)| dist(*a, *b))
            .fold(0.0, f64::max)
    }

    #[test]
    fn a_diagonal_flat_wall_has_coplanar_pairs_and_loses_them_with_sub_visible_moves() {
        let wall = diagonal_wall(12);
        let before = coplanar_pairs(&wall, 1e-10);
        assert!(!before.is_empty());
        let (out, report) = separate_coplanar_pairs(&wall, &CoplanarOptions::default());
        assert_eq!(report.pairs_before, before.len());
        assert_eq!(report.pairs_after, 0);
        assert!(coplanar_pairs(&out, 1e-10).is_empty());
        assert_eq!(out.faces, wall.faces);
        assert!(report.vertices_moved > 0);
        // nothing moved by more than the offset, and the offset is a millionth of an edge
        assert!(max_move(&wall, &out) <= report.offset * (1.0 + 1e-12));
        assert!(report.offset < 1e-5);
        assert!(self_intersecting_pairs(&out).is_empty());
    }

    /// Far from the origin the bounds follow the faces, not the coordinates: at 10⁷ the share
    /// of the coordinate (1e-10 × 10⁷ = 1e-3 as the distance bound, 1e-8 × 10⁷ = 0.1 as the
    /// offset) would take faces a fiftieth of an edge apart for one plane and move vertices by
    /// a fifth of an edge.
    #[test]
    fn far_from_the_origin_only_true_coplanar_pairs_count_and_moves_stay_tiny() {
        let far = |m: &SurfaceMesh, lift: f64| {
            let mut m = m.clone();
            for (i, p) in m.positions.iter_mut().enumerate() {
                // every other row of the wall lifted off the plane by `lift` along its normal
                let d = if (i / 13) % 2 == 1 { lift } else { 0.0 };
                *p = [
                    p[0] + 1e7 + d / 2f64.sqrt(),
                    p[1] + 1e7 + d / 2f64.sqrt(),
                    p[2] + 1e7,
                ];
            }
            m
        };
        let wall = diagonal_wall(12);
        // a wavy wall (rows a thousandth of an edge apart, within the 1e-3 that 1e-10 of the
        // coordinate would allow): no pair is coplanar
        let wavy = far(&wall, 5e-4);
        assert!(coplanar_pairs(&wavy, 1e-10).is_empty());
        let (out, report) = separate_coplanar_pairs(&wavy, &CoplanarOptions::default());
        assert_eq!(report.pairs_before, 0);
        assert_eq!(out.positions, wavy.positions);
        // the flat wall at 10⁷: its pairs are found, and moved by at most 1e-4 of an edge
        let flat = far(&wall, 0.0);
        assert!(!coplanar_pairs(&flat, 1e-10).is_empty());
        let (out, report) = separate_coplanar_pairs(&flat, &CoplanarOptions::default());
        assert!(report.vertices_moved > 0);
        let edges: Vec<f64> = flat
            .faces
            .iter()
            .flat_map(|f| (0..3).map(|k| (f[k], f[(k + 1) % 3])))
            .map(|(a, b)| dist(flat.positions[a as usize], flat.positions[b as usize]))
            .collect();
        let mean = edges.iter().sum::<f64>() / edges.len() as f64;
        assert!(
            report.offset <= 1e-4 * mean * (1.0 + 1e-9),
            "offset {}",
            report.offset
        );
        assert!(max_move(&flat, &out) <= report.offset * (1.0 + 1e-6));
    }

    #[test]
    fn curved_surfaces_and_axis_aligned_planes_are_left_alone() {
        let sphere = shapes::icosphere(1.0, 3);
        let (out, report) = separate_coplanar_pairs(&sphere, &CoplanarOptions::default());
        assert_eq!(report, CoplanarReport::default());
        assert_eq!(out.positions, sphere.positions);
        // the same wall turned into the plane y = 7: exact zeros, nothing to do
        let mut wall = diagonal_wall(8);
        for p in &mut wall.positions {
            p[1] = 7.0;
        }
        assert!(coplanar_pairs(&wall, 1e-10).is_empty());
        let (out, report) = separate_coplanar_pairs(&wall, &CoplanarOptions::default());
        assert_eq!(report.vertices_moved, 0);
        assert_eq!(out.positions, wall.positions);
    }

    #[test]
    fn fixed_vertices_stay_and_the_others_still_separate_the_pairs() {
        let wall = diagonal_wall(12);
        // every other vertex fixed
        let fixed: Vec<bool> = (0..wall.n_vertices()).map(|v| v % 2 == 0).collect();
        let options = CoplanarOptions {
            fixed_vertices: fixed.clone(),
            ..CoplanarOptions::default()
        };
        let (out, report) = separate_coplanar_pairs(&wall, &options);
        assert_eq!(report.pairs_after, 0);
        for (v, &f) in fixed.iter().enumerate() {
            if f {
                assert_eq!(out.positions[v], wall.positions[v]);
            }
        }
        // all fixed: nothing can move, the pairs stay
        let options = CoplanarOptions {
            fixed_vertices: vec![true; wall.n_vertices()],
            ..CoplanarOptions::default()
        };
        let (out, report) = separate_coplanar_pairs(&wall, &options);
        assert_eq!(out.positions, wall.positions);
        assert_eq!(report.pairs_after, report.pairs_before);
        assert_eq!(report.vertices_moved, 0);
    }

    #[test]
    fn the_result_does_not_depend_on_the_thread_count() {
        let wall = diagonal_wall(10);
        let run = |threads| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| separate_coplanar_pairs(&wall, &CoplanarOptions::default()))
        };
        let (a, ra) = run(1);
        let (b, rb) = run(2);
        assert_eq!(ra, rb);
        assert_eq!(a.positions, b.positions);
    }
}
