//! Self-intersection detection and the BVH it runs on.
//!
//! Hand-built configurations have exact expected answers under the MeshLab rules documented in
//! `algo::intersection`; closed analytic shapes have none; the BVH queries equal brute force.

use cellmesh_core::algo::bvh::{closest_point_on_triangle, Aabb, Bvh};
use cellmesh_core::algo::intersection::{
    faces_intersect, intersecting_pairs_between, self_intersecting_faces, self_intersecting_pairs,
    triangles_intersect,
};
use cellmesh_core::{shapes, SurfaceMesh};
use proptest::prelude::*;

type V = [f64; 3];

fn mesh(p: Vec<V>, f: Vec<[u32; 3]>) -> SurfaceMesh {
    SurfaceMesh::new(p, f).unwrap()
}

/// Two triangles as a mesh with six distinct vertices (no shared ids).
fn pair(t0: [V; 3], t1: [V; 3]) -> SurfaceMesh {
    mesh(
        vec![t0[0], t0[1], t0[2], t1[0], t1[1], t1[2]],
        vec![[0, 1, 2], [3, 4, 5]],
    )
}

/// A tilted triangle (not in an axis-aligned plane): the plane z = (x + y) / 2.
const TILTED: [V; 3] = [[0.0, 0.0, 0.0], [2.0, 0.0, 1.0], [0.0, 2.0, 1.0]];

fn on_tilted(x: f64, y: f64) -> V {
    [x, y, (x + y) / 2.0]
}

#[test]
fn crossing_triangles_intersect() {
    let t1 = [[0.5, 0.5, -1.0], [0.6, 0.4, 2.0], [3.0, 3.0, 0.5]];
    let m = pair(TILTED, t1);
    assert_eq!(self_intersecting_pairs(&m), vec![[0, 1]]);
    assert_eq!(self_intersecting_faces(&m), vec![0, 1]);
    assert!(triangles_intersect(&TILTED, &t1));
    assert!(triangles_intersect(&t1, &TILTED));
}

#[test]
fn separated_triangles_do_not_intersect() {
    let t1 = [[0.5, 0.5, 1.5], [1.0, 0.5, 2.0], [0.5, 1.0, 2.0]];
    assert!(!triangles_intersect(&TILTED, &t1));
    assert!(self_intersecting_faces(&pair(TILTED, t1)).is_empty());
}

#[test]
fn touching_at_a_vertex_counts_without_shared_ids() {
    // A corner of t1 lies in the interior of the tilted triangle, the rest above it.
    let t1 = [on_tilted(0.5, 0.5), [1.0, 0.0, 2.0], [0.0, 1.0, 2.0]];
    assert!(triangles_intersect(&TILTED, &t1));
    assert_eq!(self_intersecting_faces(&pair(TILTED, t1)), vec![0, 1]);
    // Lift it by a tiny amount: no contact.
    let mut lifted = t1;
    lifted[0][2] = f64::from_bits(lifted[0][2].to_bits() + 1);
    assert!(!triangles_intersect(&TILTED, &lifted));
    assert!(self_intersecting_faces(&pair(TILTED, lifted)).is_empty());
}

#[test]
fn touching_along_an_edge_counts_without_shared_ids() {
    // An edge of t1 lies in the plane of the tilted triangle, inside it; t1 rises above it.
    let t1 = [on_tilted(0.5, 0.5), on_tilted(1.0, 0.5), [0.75, 0.75, 3.0]];
    assert!(triangles_intersect(&TILTED, &t1));
    assert_eq!(self_intersecting_faces(&pair(TILTED, t1)), vec![0, 1]);
    // Corner to corner along the boundary counts too.
    let t2 = [TILTED[1], [3.0, 0.0, 1.0], [3.0, 1.0, 2.0]];
    assert!(triangles_intersect(&TILTED, &t2));
}

#[test]
fn coplanar_overlap_counts_and_coplanar_gap_does_not() {
    let overlapping = [
        on_tilted(0.5, 0.5),
        on_tilted(3.0, 0.5),
        on_tilted(0.5, 3.0),
    ];
    assert!(triangles_intersect(&TILTED, &overlapping));
    assert_eq!(
        self_intersecting_faces(&pair(TILTED, overlapping)),
        vec![0, 1]
    );
    // Coplanar, boxes overlapping, but the triangles are apart (beyond the hypotenuse).
    let apart = [
        on_tilted(1.5, 1.5),
        on_tilted(3.0, 1.5),
        on_tilted(1.5, 3.0),
    ];
    assert!(!triangles_intersect(&TILTED, &apart));
    assert!(self_intersecting_faces(&pair(TILTED, apart)).is_empty());
    // Coplanar and containing the other entirely.
    let inside = [
        on_tilted(0.2, 0.2),
        on_tilted(0.6, 0.2),
        on_tilted(0.2, 0.6),
    ];
    assert!(triangles_intersect(&TILTED, &inside));
    assert!(triangles_intersect(&inside, &TILTED));
}

#[test]
fn axis_aligned_coplanar_faces_are_not_candidates() {
    // MeshLab's candidate rule: flat boxes in one plane never overlap in the interior, so even
    // a duplicate in an axis-aligned plane is not reported; the exact predicate still sees it.
    let flat = [[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, 2.0, 0.0]];
    let other = [[0.5, 0.5, 0.0], [3.0, 0.5, 0.0], [0.5, 3.0, 0.0]];
    assert!(triangles_intersect(&flat, &other));
    assert!(self_intersecting_faces(&pair(flat, other)).is_empty());
    let dup = mesh(flat.to_vec(), vec![[0, 1, 2], [0, 1, 2]]);
    assert!(self_intersecting_faces(&dup).is_empty());
    // A face touching the flat one from above has a box touching it only: not a candidate.
    let above = [[0.5, 0.5, 0.0], [1.0, 0.0, 2.0], [0.0, 1.0, 2.0]];
    assert!(triangles_intersect(&flat, &above));
    assert!(self_intersecting_faces(&pair(flat, above)).is_empty());
}

#[test]
fn duplicate_faces_intersect() {
    let m = mesh(TILTED.to_vec(), vec![[0, 1, 2], [2, 0, 1], [0, 2, 1]]);
    assert_eq!(self_intersecting_pairs(&m), vec![[0, 1], [0, 2], [1, 2]]);
    assert_eq!(self_intersecting_faces(&m), vec![0, 1, 2]);
}

#[test]
fn shared_vertex_with_piercing_intersects() {
    // f1 shares vertex 0 with f0 and passes through f0's interior.
    let p = vec![
        [0.0, 0.0, 0.0],
        [2.0, 0.0, 0.0],
        [0.0, 2.0, 0.0],
        [1.0, 0.5, -1.0],
        [0.5, 1.0, 1.0],
    ];
    let m = mesh(p.clone(), vec![[0, 1, 2], [0, 3, 4]]);
    assert_eq!(self_intersecting_pairs(&m), vec![[0, 1]]);
    // Either face first: f0's probe misses f1, so f1's probe decides.
    assert!(faces_intersect(&p, [0, 1, 2], [0, 3, 4]));
    assert!(faces_intersect(&p, [0, 3, 4], [0, 1, 2]));
}

#[test]
fn shared_vertex_only_does_not_intersect() {
    assert!(self_intersecting_faces(&shapes::one_ring(7)).is_empty());
    assert!(self_intersecting_faces(&shapes::open_cone(1.0, 0.5, 9)).is_empty());
    assert!(self_intersecting_faces(&shapes::bowtie_tetrahedra()).is_empty());
    // A folded fan: f1 lies above f0 on the same side, touching only at the shared vertex.
    let p = vec![
        [0.0, 0.0, 0.0],
        [2.0, 0.0, 1.0],
        [0.0, 2.0, 1.0],
        [1.0, 0.2, 2.0],
        [0.2, 1.0, 2.0],
    ];
    assert!(self_intersecting_faces(&mesh(p, vec![[0, 1, 2], [0, 3, 4]])).is_empty());
}

#[test]
fn shared_vertex_coplanar_overlap_is_not_detected() {
    // MeshLab's mid-segment probe never hits a face in its own plane.
    let p = vec![
        [0.0, 0.0, 0.0],
        on_tilted(2.0, 0.0),
        on_tilted(0.0, 2.0),
        on_tilted(1.0, 0.2),
        on_tilted(0.2, 1.0),
    ];
    let m = mesh(p, vec![[0, 1, 2], [0, 3, 4]]);
    assert!(self_intersecting_faces(&m).is_empty());
}

#[test]
fn shared_edge_folded_over_does_not_intersect() {
    // f1 = (0, 1, 3) is folded flat onto f0 = (0, 1, 2): they overlap, but share an edge.
    let p = vec![
        [0.0, 0.0, 0.0],
        on_tilted(2.0, 0.0),
        on_tilted(0.0, 2.0),
        on_tilted(0.5, 1.0),
    ];
    let m = mesh(p, vec![[0, 1, 2], [0, 1, 3]]);
    assert!(self_intersecting_faces(&m).is_empty());
}

#[test]
fn degenerate_face_piercing_a_triangle_intersects() {
    // A zero-area face (three collinear points) crossing a triangle, no shared vertex.
    let needle = [[0.5, 0.5, -1.0], [0.5, 0.5, 0.0], [0.5, 0.5, 2.0]];
    assert!(triangles_intersect(&TILTED, &needle));
    // A repeated vertex id makes the second face a segment from (0.4, 0.5, -1) to (0.6, 0.5, 2),
    // which crosses the tilted triangle at (0.5, 0.5, 0.5).
    let m2 = mesh(
        vec![
            TILTED[0],
            TILTED[1],
            TILTED[2],
            [0.4, 0.5, -1.0],
            [0.6, 0.5, 2.0],
        ],
        vec![[0, 1, 2], [3, 4, 4]],
    );
    assert_eq!(self_intersecting_faces(&m2), vec![0, 1]);
    // Degenerate against degenerate: two crossing segments.
    let s0 = [[0.0, 0.0, 0.0], [1.0, 1.0, 1.0], [2.0, 2.0, 2.0]];
    let s1 = [[2.0, 0.0, 0.0], [1.0, 1.0, 1.0], [0.0, 2.0, 2.0]];
    let s2 = [[2.0, 0.0, 0.1], [1.0, 1.0, 1.1], [0.0, 2.0, 2.1]];
    assert!(triangles_intersect(&s0, &s1));
    assert!(!triangles_intersect(&s0, &s2));
}

#[test]
fn closed_shapes_have_no_self_intersections() {
    for k in 0..5 {
        assert!(
            self_intersecting_faces(&shapes::icosphere(1.0, k)).is_empty(),
            "icosphere({k})"
        );
    }
    assert!(self_intersecting_faces(&shapes::torus(2.0, 0.5, 48, 24)).is_empty());
    assert!(self_intersecting_faces(&shapes::torus(1.0, 0.9, 16, 7)).is_empty());
    assert!(self_intersecting_faces(&shapes::tetrahedron()).is_empty());
}

/// Two unit icospheres, the second shifted by `shift` along x, as one mesh.
fn two_spheres(k: u32, shift: f64) -> SurfaceMesh {
    let a = shapes::icosphere(1.0, k);
    let n = a.positions.len() as u32;
    let mut p = a.positions.clone();
    p.extend(a.positions.iter().map(|q| [q[0] + shift, q[1], q[2]]));
    let mut f = a.faces.clone();
    f.extend(a.faces.iter().map(|t| [t[0] + n, t[1] + n, t[2] + n]));
    mesh(p, f)
}

#[test]
fn overlapping_spheres_are_flagged_along_the_intersection_circle() {
    let m = two_spheres(4, 1.0);
    let flagged = self_intersecting_faces(&m);
    let half = m.n_faces() as u32 / 2;
    assert!(flagged.iter().any(|&f| f < half) && flagged.iter().any(|&f| f >= half));
    // The unit spheres at x = 0 and x = 1 meet on the circle x = 1/2, radius sqrt(3)/2. Every
    // flagged face must come within its own size of that circle.
    let r = 3f64.sqrt() / 2.0;
    for &f in &flagged {
        let t = m.triangle(f as usize);
        let size = (0..3)
            .map(|i| cellmesh_core::geometry::dist(t[i], t[(i + 1) % 3]))
            .fold(0.0, f64::max);
        let near = t.iter().any(|q| {
            let rho = (q[1] * q[1] + q[2] * q[2]).sqrt();
            ((q[0] - 0.5).powi(2) + (rho - r).powi(2)).sqrt() <= size
        });
        assert!(near, "face {f} is far from the intersection circle");
    }
    // The circle has length about 5.44 and faces are about 0.08 across: a band of faces.
    assert!(flagged.len() > 100, "{} faces flagged", flagged.len());
    // Far apart: nothing.
    assert!(self_intersecting_faces(&two_spheres(3, 2.5)).is_empty());
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let m = two_spheres(4, 0.7);
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| (self_intersecting_pairs(&m), self_intersecting_faces(&m)))
    };
    let one = run(1);
    assert!(!one.0.is_empty());
    assert_eq!(one, run(2));
    assert_eq!(one, run(3));
    assert!(one.0.windows(2).all(|w| w[0] < w[1]));
    assert!(one.0.iter().all(|p| p[0] < p[1]));
}

#[test]
fn pairs_between_meshes() {
    let outer = shapes::icosphere(1.0, 3);
    let mut inner = shapes::icosphere(0.5, 3);
    assert!(intersecting_pairs_between(&outer, &inner).is_empty());
    for p in &mut inner.positions {
        p[0] += 0.7;
    }
    let pairs = intersecting_pairs_between(&outer, &inner);
    assert!(!pairs.is_empty());
    assert!(pairs.windows(2).all(|w| w[0] < w[1]));
    for &[i, j] in &pairs {
        assert!(triangles_intersect(
            &outer.triangle(i as usize),
            &inner.triangle(j as usize)
        ));
    }
    // Touching counts between meshes: a copy of one face.
    let one = mesh(outer.triangle(5).to_vec(), vec![[0, 1, 2]]);
    assert!(intersecting_pairs_between(&outer, &one).contains(&[5, 0]));
}

#[test]
fn exact_on_nearly_touching_configurations() {
    // The tip of t1 is one ulp above / on / below the plane of a triangle with awkward
    // coordinates: orientation signs decide exactly.
    let t0 = [[0.1, 0.2, 0.3], [1.7, 0.3, 0.9], [0.4, 1.9, 0.7]];
    let w = [0.3, 0.3, 0.4];
    let tip = [
        w[0] * t0[0][0] + w[1] * t0[1][0] + w[2] * t0[2][0],
        w[0] * t0[0][1] + w[1] * t0[1][1] + w[2] * t0[2][1],
        0.0,
    ];
    // Solve z on the plane approximately, then scan neighbours for exact answers.
    let n = cellmesh_core::geometry::cross(
        cellmesh_core::geometry::sub(t0[1], t0[0]),
        cellmesh_core::geometry::sub(t0[2], t0[0]),
    );
    let z = t0[0][2] - (n[0] * (tip[0] - t0[0][0]) + n[1] * (tip[1] - t0[0][1])) / n[2];
    let mut answers = Vec::new();
    for dz in -3i64..=3 {
        let zt = f64::from_bits((z.to_bits() as i64 + dz) as u64);
        let t1 = [
            [tip[0], tip[1], zt],
            [tip[0] + 0.1, tip[1], 5.0],
            [tip[0], tip[1] + 0.1, 5.0],
        ];
        let o = robust::orient3d(
            robust::Coord3D {
                x: t0[0][0],
                y: t0[0][1],
                z: t0[0][2],
            },
            robust::Coord3D {
                x: t0[1][0],
                y: t0[1][1],
                z: t0[1][2],
            },
            robust::Coord3D {
                x: t0[2][0],
                y: t0[2][1],
                z: t0[2][2],
            },
            robust::Coord3D {
                x: tip[0],
                y: tip[1],
                z: zt,
            },
        );
        // The tip is on the far side (or on the plane) iff the triangles meet.
        let above = o * robust::orient3d(
            robust::Coord3D {
                x: t0[0][0],
                y: t0[0][1],
                z: t0[0][2],
            },
            robust::Coord3D {
                x: t0[1][0],
                y: t0[1][1],
                z: t0[1][2],
            },
            robust::Coord3D {
                x: t0[2][0],
                y: t0[2][1],
                z: t0[2][2],
            },
            robust::Coord3D {
                x: tip[0],
                y: tip[1],
                z: 5.0,
            },
        ) > 0.0;
        assert_eq!(triangles_intersect(&t0, &t1), !above, "dz = {dz}");
        answers.push(!above);
    }
    assert!(answers.iter().any(|&a| a) && answers.iter().any(|&a| !a));
}

fn arb_box() -> impl Strategy<Value = Aabb> {
    (
        0.0..10.0f64,
        0.0..10.0f64,
        0.0..10.0f64,
        0.0..2.0f64,
        0.0..2.0f64,
        0.0..2.0f64,
    )
        .prop_map(|(x, y, z, a, b, c)| {
            // Snap to a coarse grid so that exactly touching boxes occur.
            let s = |v: f64| (v * 4.0).round() / 4.0;
            Aabb {
                min: [s(x), s(y), s(z)],
                max: [s(x) + s(a), s(y) + s(b), s(z) + s(c)],
            }
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn bvh_self_pairs_equal_brute_force(boxes in prop::collection::vec(arb_box(), 0..300)) {
        let bvh = Bvh::build(&boxes);
        let mut want = Vec::new();
        for i in 0..boxes.len() {
            for j in i + 1..boxes.len() {
                if boxes[i].overlaps(&boxes[j]) {
                    want.push([i as u32, j as u32]);
                }
            }
        }
        prop_assert_eq!(bvh.self_overlapping_pairs(), want);
    }

    #[test]
    fn bvh_pairs_between_and_box_queries_equal_brute_force(
        a in prop::collection::vec(arb_box(), 0..150),
        b in prop::collection::vec(arb_box(), 0..150),
        q in arb_box(),
    ) {
        let (ta, tb) = (Bvh::build(&a), Bvh::build(&b));
        let mut want = Vec::new();
        for i in 0..a.len() {
            for j in 0..b.len() {
                if a[i].overlaps(&b[j]) {
                    want.push([i as u32, j as u32]);
                }
            }
        }
        prop_assert_eq!(ta.overlapping_pairs_with(&tb), want);
        let hits: Vec<u32> = (0..a.len() as u32).filter(|&i| a[i as usize].overlaps(&q)).collect();
        prop_assert_eq!(ta.query_box(&q), hits);
    }

    #[test]
    fn closest_point_equals_brute_force(x in -2.0..2.0f64, y in -2.0..2.0f64, z in -2.0..2.0f64) {
        let m = shapes::torus(1.0, 0.4, 24, 12);
        let bvh = Bvh::of_faces(&m);
        let p = [x, y, z];
        let got = bvh.closest_point_on_mesh(&m, p).unwrap();
        let mut best = (f64::INFINITY, 0u32);
        for f in 0..m.n_faces() {
            let q = closest_point_on_triangle(p, &m.triangle(f));
            let d = cellmesh_core::geometry::sub(q, p);
            let d2 = cellmesh_core::geometry::dot(d, d);
            if d2 < best.0 {
                best = (d2, f as u32);
            }
        }
        prop_assert_eq!(got.squared_distance, best.0);
        prop_assert_eq!(got.face, best.1);
    }
}
