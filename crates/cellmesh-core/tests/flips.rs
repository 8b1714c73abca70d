//! Angle-improving edge flips: angles improve, topology, markers, boundaries and features stay,
//! and the refusals are counted.

use cellmesh_core::algo::flips::{flip_edges, FlipCriterion, FlipOptions};
use cellmesh_core::algo::quality::{angle_stats, face_angles};
use cellmesh_core::algo::validate::analyze;
use cellmesh_core::mesh::{EdgeId, EdgeTable, HalfedgeMesh};
use cellmesh_core::{shapes, SurfaceMesh};

/// Deterministic pseudo-random numbers in [0, 1).
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// An `n × n` grid on [0, n]² with jittered interior vertices; `z(x, y)` lifts it.
fn jittered_grid(n: u32, jitter: f64, z: impl Fn(f64, f64) -> f64) -> SurfaceMesh {
    let mut rng = Lcg(42);
    let mut p = Vec::new();
    for j in 0..=n {
        for i in 0..=n {
            let interior = i > 0 && i < n && j > 0 && j < n;
            let (dx, dy) = if interior {
                (jitter * (rng.next() - 0.5), jitter * (rng.next() - 0.5))
            } else {
                (0.0, 0.0)
            };
            let (x, y) = (i as f64 + dx, j as f64 + dy);
            p.push([x, y, z(x, y)]);
        }
    }
    let id = |i: u32, j: u32| j * (n + 1) + i;
    let mut f = Vec::new();
    for j in 0..n {
        for i in 0..n {
            f.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            f.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    SurfaceMesh::new(p, f).unwrap()
}

/// Icosphere with vertices moved radially at random and some edges flipped to spoil it.
fn spoiled_sphere() -> SurfaceMesh {
    let m = shapes::icosphere(1.0, 3);
    let mut h = HalfedgeMesh::from_surface(&m).unwrap();
    for e in (0..h.edge_capacity() as u32).step_by(7) {
        let _ = h.flip(EdgeId(e));
    }
    let mut s = h.to_surface();
    let mut rng = Lcg(7);
    for p in &mut s.positions {
        let r = 1.0 + 0.02 * (rng.next() - 0.5);
        *p = [p[0] * r, p[1] * r, p[2] * r];
    }
    s
}

fn min_angle_deg(m: &SurfaceMesh) -> f64 {
    angle_stats(&face_angles(m), 18).min_deg
}

fn edge_set(m: &SurfaceMesh) -> Vec<[u32; 2]> {
    EdgeTable::of(m).edges
}

#[test]
fn flips_improve_the_minimum_angle_and_keep_topology() {
    let cases = vec![
        spoiled_sphere(),
        jittered_grid(12, 0.8, |_, _| 0.0),
        {
            let mut t = shapes::torus(2.0, 0.6, 24, 6);
            let mut rng = Lcg(3);
            for p in &mut t.positions {
                p[2] += 0.01 * (rng.next() - 0.5);
            }
            t
        },
    ];
    for m in cases {
        let before = analyze(&m).unwrap();
        let (out, report) = flip_edges(&m, &FlipOptions::default()).unwrap();
        assert!(report.flips > 0, "{report:?}");
        let after = analyze(&out).unwrap();
        assert_eq!(after.euler_characteristic, before.euler_characteristic);
        assert_eq!(after.betti, before.betti);
        assert_eq!(after.n_edges, before.n_edges);
        assert_eq!(after.n_nonmanifold_edges, 0);
        assert_eq!(after.n_inconsistently_oriented_edges, 0);
        assert_eq!(out.positions, m.positions);
        assert!(min_angle_deg(&out) >= min_angle_deg(&m) - 1e-9);
        let (_, again) = flip_edges(&out, &FlipOptions::default()).unwrap();
        assert_eq!(again.flips, 0, "converged meshes stay put");
    }
}

#[test]
fn delaunay_criterion_makes_planar_grid_delaunay() {
    let m = jittered_grid(10, 0.6, |_, _| 0.0);
    let h0 = HalfedgeMesh::from_surface(&m).unwrap();
    assert!((0..m.n_faces() as u32).all(|f| h0.face_normal(cellmesh_core::mesh::FaceId(f))[2] > 0.0));
    let opts = FlipOptions {
        criterion: FlipCriterion::Delaunay,
        max_sweeps: 100,
        ..Default::default()
    };
    let (out, report) = flip_edges(&m, &opts).unwrap();
    assert!(report.flips > 0);
    // every interior edge is locally Delaunay: opposite angles sum to at most π
    let h = HalfedgeMesh::from_surface(&out).unwrap();
    for e in 0..h.edge_capacity() as u32 {
        let e = EdgeId(e);
        if h.flip_obstacle(e).is_some() {
            continue; // boundary edge, or a corner vertex of valence 3
        }
        let hh = e.halfedge(0);
        let opp = |x: cellmesh_core::mesh::HalfedgeId| {
            let a = h.position(h.from_vertex(x));
            let b = h.position(h.to_vertex(x));
            let c = h.position(h.to_vertex(h.next(x)));
            let (u, v) = ([a[0] - c[0], a[1] - c[1]], [b[0] - c[0], b[1] - c[1]]);
            (u[0] * v[1] - u[1] * v[0]).abs().atan2(u[0] * v[0] + u[1] * v[1])
        };
        assert!(opp(hh) + opp(hh.twin()) <= std::f64::consts::PI + 1e-6, "{report:?} {:?} {} {}", h.edge_vertices(e), opp(hh), opp(hh.twin()));
    }
    // boundary edges are counted once each
    let boundary = analyze(&m).unwrap().n_boundary_edges;
    assert_eq!(report.skipped_boundary, boundary);
}

#[test]
fn marker_boundaries_stay() {
    let mut m = spoiled_sphere();
    for (f, k) in m.faces.iter().zip(m.markers.iter_mut()) {
        let z = (m.positions[f[0] as usize][2] + m.positions[f[1] as usize][2] + m.positions[f[2] as usize][2]) / 3.0;
        *k = if z > 0.1 { 2 } else { 1 };
    }
    m.marker_table.insert(2, "cap", None);
    let interface = |m: &SurfaceMesh| {
        let t = EdgeTable::of(m);
        let mut out: Vec<[u32; 2]> = (0..t.n_edges())
            .filter(|&e| {
                let fs = t.faces_of(e);
                m.markers[fs[0] as usize] != m.markers[fs[1] as usize]
            })
            .map(|e| t.edges[e])
            .collect();
        out.sort_unstable();
        out
    };
    let (out, report) = flip_edges(&m, &FlipOptions::default()).unwrap();
    assert!(report.flips > 0);
    assert_eq!(interface(&out), interface(&m));
    assert_eq!(report.skipped_marker_boundary, interface(&m).len());
    let count = |m: &SurfaceMesh, k: i32| m.markers.iter().filter(|&&x| x == k).count();
    assert_eq!(count(&out, 1), count(&m, 1));
    assert_eq!(count(&out, 2), count(&m, 2));
    assert_eq!(out.marker_table, m.marker_table);
}

#[test]
fn feature_ridges_stay_unless_disabled() {
    // a roof: z = |x − 5|, ridge at x = 5 with a 90° dihedral; vertices on the ridge are not
    // jittered across it
    let mut m = jittered_grid(10, 0.0, |x, _| (x - 5.0).abs());
    let mut rng = Lcg(11);
    for p in &mut m.positions {
        if p[0] > 0.0 && p[0] < 10.0 && p[0] != 5.0 && p[1] > 0.0 && p[1] < 10.0 {
            p[1] += 0.8 * (rng.next() - 0.5);
        }
    }
    let ridge: Vec<[u32; 2]> = edge_set(&m)
        .into_iter()
        .filter(|&[a, b]| m.positions[a as usize][0] == 5.0 && m.positions[b as usize][0] == 5.0)
        .collect();
    assert_eq!(ridge.len(), 10);
    let (out, report) = flip_edges(&m, &FlipOptions::default()).unwrap();
    let edges = edge_set(&out);
    assert!(ridge.iter().all(|e| edges.binary_search(e).is_ok()));
    assert!(report.skipped_feature > 0, "{report:?}");
    // the fold check alone also protects a ridge of 90°: no flip across it can stay within 30°
    let opts = FlipOptions {
        feature_angle_deg: None,
        ..Default::default()
    };
    let (out2, report2) = flip_edges(&m, &opts).unwrap();
    assert_eq!(report2.skipped_feature, 0);
    let edges2 = edge_set(&out2);
    assert!(ridge.iter().all(|e| edges2.binary_search(e).is_ok()));
}

#[test]
fn vertex_mask_restricts_flips() {
    let m = spoiled_sphere();
    let none = FlipOptions {
        vertex_mask: Some(vec![false; m.n_vertices()]),
        ..Default::default()
    };
    let (out, report) = flip_edges(&m, &none).unwrap();
    assert_eq!(report.flips, 0);
    assert_eq!(out, m);
    // only the upper half: edges with an end below stay
    let mask: Vec<bool> = m.positions.iter().map(|p| p[2] > 0.0).collect();
    let (out, report) = flip_edges(&m, &FlipOptions { vertex_mask: Some(mask.clone()), ..Default::default() }).unwrap();
    assert!(report.flips > 0);
    let edges = edge_set(&out);
    for [a, b] in edge_set(&m) {
        if !mask[a as usize] || !mask[b as usize] {
            assert!(edges.binary_search(&[a, b]).is_ok());
        }
    }
    let bad = FlipOptions { vertex_mask: Some(vec![true; 3]), ..Default::default() };
    assert!(flip_edges(&m, &bad).is_err());
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let m = spoiled_sphere();
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| flip_edges(&m, &FlipOptions::default()).unwrap())
    };
    let (a, ra) = run(1);
    let (b, rb) = run(2);
    assert_eq!(a, b);
    assert_eq!(ra, rb);
}

#[test]
fn non_manifold_input_and_bad_options_are_errors() {
    assert!(flip_edges(&shapes::bowtie_tetrahedra(), &FlipOptions::default()).is_err());
    let m = shapes::icosphere(1.0, 1);
    assert!(flip_edges(&m, &FlipOptions { max_normal_change_deg: 0.0, ..Default::default() }).is_err());
    assert!(flip_edges(&m, &FlipOptions { feature_angle_deg: Some(-1.0), ..Default::default() }).is_err());
}

#[test]
fn flipping_from_a_few_edges_only_touches_their_neighbourhood() {
    use cellmesh_core::algo::flips::{flip_edges_from, flip_edges_in};
    let m = spoiled_sphere();
    let mut all = HalfedgeMesh::from_surface(&m).unwrap();
    let full = flip_edges_in(&mut all, &FlipOptions::default()).unwrap();
    let mut none = HalfedgeMesh::from_surface(&m).unwrap();
    let r = flip_edges_from(&mut none, Vec::new(), &FlipOptions::default()).unwrap();
    assert_eq!((r.flips, r.sweeps), (0, 0));
    // starting from every edge is the full run
    let mut same = HalfedgeMesh::from_surface(&m).unwrap();
    let every = (0..same.edge_capacity() as u32).collect();
    let r = flip_edges_from(&mut same, every, &FlipOptions::default()).unwrap();
    assert_eq!(r, full);
    assert_eq!(same.to_surface(), all.to_surface());
    // out-of-range ids are refused
    assert!(flip_edges_from(&mut same, vec![u32::MAX - 1], &FlipOptions::default()).is_err());
    same.check().unwrap();
}
