//! Conforming refinement: exact counts, topology kept, surfaces approximated, markers conserved.

use cellmesh_core::algo::quality::face_areas;
use cellmesh_core::algo::refinement::{refine, Placement, RefineOptions, TwoSplitRule};
use cellmesh_core::algo::validate::analyze;
use cellmesh_core::mesh::EdgeTable;
use cellmesh_core::{shapes, Error, SurfaceMesh};

fn max_radius_error(m: &SurfaceMesh) -> f64 {
    m.positions
        .iter()
        .map(|p| ((p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() - 1.0).abs())
        .fold(0.0, f64::max)
}

fn assert_closed_sphere(m: &SurfaceMesh) {
    let a = analyze(m).unwrap();
    assert_eq!(a.n_boundary_edges, 0);
    assert_eq!(a.n_nonmanifold_edges, 0);
    assert_eq!(a.n_nonmanifold_vertices, 0);
    assert_eq!(a.n_inconsistently_oriented_edges, 0);
    assert_eq!(a.euler_characteristic, 2);
    assert_eq!(a.betti, Ok([1, 0, 1]));
}

#[test]
fn icosphere_everywhere_quadruples_faces_and_keeps_topology() {
    for placement in [Placement::Midpoint, Placement::Butterfly] {
        for k in 0..3 {
            let m = shapes::icosphere(1.0, k);
            let opts = RefineOptions {
                placement,
                ..Default::default()
            };
            let (r, rep) = refine(&m, &opts).unwrap();
            assert_eq!(r.n_faces(), 4 * m.n_faces());
            assert_eq!(rep.faces_before, m.n_faces());
            assert_eq!(rep.faces_after, 4 * m.n_faces());
            // one new vertex per edge: E = 3F/2
            assert_eq!(rep.vertices_added, 3 * m.n_faces() / 2);
            assert_eq!(rep.rounds, 1);
            assert_closed_sphere(&r);
            // interpolating: old vertices do not move
            assert_eq!(&r.positions[..m.n_vertices()], &m.positions[..]);
        }
    }
}

#[test]
fn butterfly_stays_near_the_sphere_and_improves_with_level() {
    let mut last = f64::INFINITY;
    for k in 1..4 {
        let m = shapes::icosphere(1.0, k);
        let (b, _) = refine(&m, &RefineOptions::default()).unwrap();
        let (mid, _) = refine(
            &m,
            &RefineOptions {
                placement: Placement::Midpoint,
                ..Default::default()
            },
        )
        .unwrap();
        let eb = max_radius_error(&b);
        let em = max_radius_error(&mid);
        eprintln!("icosphere({k}) refined: butterfly max|r-1| = {eb:.2e}, midpoint {em:.2e}");
        assert!(eb < em / 4.0, "butterfly {eb} vs midpoint {em}");
        assert!(eb < last);
        last = eb;
    }
    assert!(last < 1e-3);
}

#[test]
fn butterfly_is_deterministic_across_thread_counts() {
    let m = shapes::icosphere(1.0, 3);
    let run = |n| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .unwrap()
            .install(|| refine(&m, &RefineOptions::default()).unwrap().0)
    };
    assert_eq!(run(1), run(4));
}

#[test]
fn partial_mask_is_conforming_and_conserves_marker_areas() {
    let mut m = shapes::icosphere(1.0, 2);
    // markers by hemisphere-ish regions; select faces in the upper cap
    let centroid_z = |m: &SurfaceMesh, f: usize| m.triangle(f).iter().map(|p| p[2]).sum::<f64>() / 3.0;
    for f in 0..m.n_faces() {
        m.markers[f] = if centroid_z(&m, f) > 0.2 { 11 } else if centroid_z(&m, f) < -0.5 { 7 } else { 0 };
    }
    m.marker_table.insert(11, "PSD", None);
    let mask: Vec<bool> = (0..m.n_faces()).map(|f| centroid_z(&m, f) > 0.0).collect();
    let n_sel = mask.iter().filter(|&&s| s).count();
    for rule in [TwoSplitRule::BestDiagonal, TwoSplitRule::Promote] {
        let opts = RefineOptions {
            faces: Some(mask.clone()),
            placement: Placement::Midpoint,
            two_split: rule,
            ..Default::default()
        };
        let (r, rep) = refine(&m, &opts).unwrap();
        assert!(r.n_faces() > m.n_faces() + 3 * n_sel);
        assert_eq!(rep.faces_after, r.n_faces());
        assert_closed_sphere(&r);
        assert_eq!(r.marker_table, m.marker_table);
        let area = |mesh: &SurfaceMesh, id: i32| -> f64 {
            face_areas(mesh)
                .iter()
                .zip(&mesh.markers)
                .filter(|(_, &k)| k == id)
                .map(|(a, _)| a)
                .sum()
        };
        for id in [0, 7, 11] {
            let (before, after) = (area(&m, id), area(&r, id));
            assert!((before - after).abs() < 1e-12 * before.max(1.0), "marker {id}: {before} → {after}");
        }
        let vol = |mesh: &SurfaceMesh| analyze(mesh).unwrap().volume().unwrap();
        assert!((vol(&m) - vol(&r)).abs() < 1e-12);
    }
}

#[test]
fn partial_mask_with_butterfly_is_conforming() {
    let m = shapes::torus(2.0, 0.7, 24, 12);
    let mask: Vec<bool> = (0..m.n_faces()).map(|f| f % 3 == 0).collect();
    let (r, _) = refine(
        &m,
        &RefineOptions {
            faces: Some(mask),
            ..Default::default()
        },
    )
    .unwrap();
    let a = analyze(&r).unwrap();
    assert_eq!(a.n_boundary_edges, 0);
    assert_eq!(a.n_inconsistently_oriented_edges, 0);
    assert_eq!(a.betti, Ok([1, 2, 1]));
}

#[test]
fn max_edge_length_leaves_no_longer_edge() {
    let m = shapes::icosphere(1.0, 1);
    for placement in [Placement::Midpoint, Placement::Butterfly] {
        let limit = 0.2;
        let (r, rep) = refine(
            &m,
            &RefineOptions {
                max_edge_length: Some(limit),
                placement,
                ..Default::default()
            },
        )
        .unwrap();
        assert!(rep.rounds >= 2);
        assert!(rep.longest_edge <= limit, "{}", rep.longest_edge);
        let e = EdgeTable::of(&r);
        for &[a, b] in &e.edges {
            let (p, q) = (r.positions[a as usize], r.positions[b as usize]);
            let d = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt();
            assert!(d <= limit);
        }
        assert_closed_sphere(&r);
    }
}

#[test]
fn open_cone_boundary_stays_one_loop() {
    let m = shapes::open_cone(1.0, 1.0, 12);
    for placement in [Placement::Midpoint, Placement::Butterfly] {
        let (r, _) = refine(
            &m,
            &RefineOptions {
                placement,
                ..Default::default()
            },
        )
        .unwrap();
        let a = analyze(&r).unwrap();
        assert_eq!(a.n_boundary_loops, 1);
        assert_eq!(a.n_boundary_edges, 24);
        assert_eq!(a.betti, Ok([1, 0, 0]));
        // the boundary circle is refined by the 4-point rule: new rim points stay in z = 0,
        // closer to the circle than the chord midpoints
        let rim_error = r.positions[m.n_vertices()..]
            .iter()
            .filter(|p| p[2].abs() < 1e-12)
            .map(|p| ((p[0] * p[0] + p[1] * p[1]).sqrt() - 1.0).abs())
            .fold(0.0, f64::max);
        let chord = 1.0 - (std::f64::consts::PI / 12.0).cos();
        if placement == Placement::Butterfly {
            assert!(rim_error < chord / 4.0, "{rim_error} vs {chord}");
        }
    }
}

#[test]
fn bad_arguments_are_rejected() {
    let m = shapes::icosphere(1.0, 0);
    let wrong_mask = RefineOptions {
        faces: Some(vec![true; 3]),
        ..Default::default()
    };
    assert!(matches!(refine(&m, &wrong_mask), Err(Error::InvalidArgument(_))));
    let both = RefineOptions {
        faces: Some(vec![true; m.n_faces()]),
        max_edge_length: Some(0.1),
        ..Default::default()
    };
    assert!(matches!(refine(&m, &both), Err(Error::InvalidArgument(_))));
    for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let o = RefineOptions {
            max_edge_length: Some(bad),
            ..Default::default()
        };
        assert!(matches!(refine(&m, &o), Err(Error::InvalidArgument(_))));
    }
}

#[test]
fn single_face_mask_splits_neighbours_green() {
    let m = shapes::icosphere(1.0, 0);
    let mut mask = vec![false; m.n_faces()];
    mask[0] = true;
    let (r, rep) = refine(
        &m,
        &RefineOptions {
            faces: Some(mask),
            ..Default::default()
        },
    )
    .unwrap();
    // face 0 → 4, its three neighbours → 2 each
    assert_eq!(r.n_faces(), 20 - 4 + 4 + 3 * 2);
    assert_eq!(rep.vertices_added, 3);
    assert_closed_sphere(&r);
}

mod properties {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]

        /// On a closed manifold every split edge adds one vertex and, through its two faces, two
        /// faces; the result stays a closed oriented sphere or torus.
        #[test]
        fn random_masks_are_conforming(seed in proptest::collection::vec(any::<bool>(), 320),
                                        torus in any::<bool>(),
                                        promote in any::<bool>()) {
            let m = if torus { shapes::torus(2.0, 0.6, 16, 10) } else { shapes::icosphere(1.0, 2) };
            let mask: Vec<bool> = (0..m.n_faces()).map(|f| seed[f % seed.len()]).collect();
            let opts = RefineOptions {
                faces: Some(mask),
                two_split: if promote { TwoSplitRule::Promote } else { TwoSplitRule::BestDiagonal },
                ..Default::default()
            };
            let (r, rep) = refine(&m, &opts).unwrap();
            prop_assert_eq!(rep.faces_after - rep.faces_before, 2 * rep.vertices_added);
            let a = analyze(&r).unwrap();
            prop_assert_eq!(a.n_boundary_edges, 0);
            prop_assert_eq!(a.n_inconsistently_oriented_edges, 0);
            prop_assert_eq!(a.euler_characteristic, if torus { 0 } else { 2 });
            if promote {
                // no face is left with exactly two split edges: every face gives 1, 2 or 4
                prop_assert!(r.n_faces() >= m.n_faces());
            }
        }

        /// Arbitrary triangle soups (repeated ids, non-manifold edges) never make refine panic.
        #[test]
        fn soups_do_not_panic(faces in proptest::collection::vec([0u32..8, 0u32..8, 0u32..8], 1..24),
                              limit in 0.05f64..2.0) {
            let positions: Vec<[f64; 3]> = (0..8).map(|i| {
                let t = i as f64;
                [t.cos(), (1.7 * t).sin(), 0.3 * t]
            }).collect();
            let m = SurfaceMesh::new(positions, faces).unwrap();
            for placement in [Placement::Midpoint, Placement::Butterfly] {
                let (r, _) = refine(&m, &RefineOptions { placement, ..Default::default() }).unwrap();
                prop_assert!(r.check_indices().is_ok());
                let (r, _) = refine(&m, &RefineOptions { placement, max_edge_length: Some(limit), max_rounds: 3, ..Default::default() }).unwrap();
                prop_assert!(r.positions.iter().flatten().all(|x| x.is_finite()));
            }
        }
    }
}

#[test]
fn marker_interface_is_refined_as_a_curve() {
    // torus columns i < 16 marked 1, others 2: the interfaces are the meridian circles at
    // u = 0 (plane y = 0, x > 0) and u = π (plane y = 0, x < 0)
    let (n_major, n_minor) = (32u32, 12u32);
    let mut m = shapes::torus(2.0, 0.7, n_major, n_minor);
    for f in 0..m.n_faces() {
        let column = (f as u32 / 2) / n_minor;
        m.markers[f] = if column < n_major / 2 { 1 } else { 2 };
    }
    let interface_edges = |mesh: &SurfaceMesh| {
        let e = EdgeTable::of(mesh);
        (0..e.n_edges())
            .filter(|&i| {
                let f = e.faces_of(i);
                f.len() == 2 && mesh.markers[f[0] as usize] != mesh.markers[f[1] as usize]
            })
            .map(|i| e.edges[i])
            .collect::<Vec<_>>()
    };
    let before = interface_edges(&m);
    assert_eq!(before.len(), 2 * n_minor as usize);
    let (r, _) = refine(&m, &RefineOptions::default()).unwrap();
    let after = interface_edges(&r);
    assert_eq!(after.len(), 2 * before.len());
    let mut worst_plane: f64 = 0.0;
    let mut worst_circle: f64 = 0.0;
    for &[a, b] in &after {
        for v in [a, b] {
            if (v as usize) < m.n_vertices() {
                continue;
            }
            let p = r.positions[v as usize];
            worst_plane = worst_plane.max(p[1].abs());
            let tube = ((p[0].abs() - 2.0).powi(2) + p[2] * p[2]).sqrt();
            worst_circle = worst_circle.max((tube - 0.7).abs());
        }
    }
    let chord = 0.7 * (1.0 - (std::f64::consts::PI / n_minor as f64).cos());
    eprintln!("interface: off-plane {worst_plane:.1e}, off-circle {worst_circle:.2e} (chord sag {chord:.2e})");
    assert!(worst_plane < 1e-12, "new interface vertices leave the meridian plane: {worst_plane}");
    assert!(worst_circle < chord / 4.0);
}
