//! Hole filling: patches close the surface with the right topology and orientation, blend in
//! (volume of a sphere recovered), respect the limits, and fill the holes of real meshes.

use std::path::PathBuf;

use cellmesh_core::algo::holes::{
    fill_holes, FillHolesOptions, FillMarker, PatchShape, SkipReason,
};
use cellmesh_core::algo::intersection::self_intersecting_faces;
use cellmesh_core::algo::quality::{angle_stats, face_angles};
use cellmesh_core::algo::validate::{analyze, Analysis};
use cellmesh_core::{shapes, Error, SurfaceMesh};

/// Remove the faces listed, keeping vertices (unreferenced ones are harmless).
fn without_faces(m: &SurfaceMesh, remove: &[usize]) -> SurfaceMesh {
    let mut out = m.clone();
    let keep: Vec<usize> = (0..m.n_faces()).filter(|f| !remove.contains(f)).collect();
    out.faces = keep.iter().map(|&f| m.faces[f]).collect();
    out.markers = keep.iter().map(|&f| m.markers[f]).collect();
    out
}

/// Faces within `rings` rings of faces around vertex `v`.
fn faces_around(m: &SurfaceMesh, v: u32, rings: usize) -> Vec<usize> {
    let mut verts = vec![v];
    let mut faces = Vec::new();
    for _ in 0..rings {
        faces = (0..m.n_faces())
            .filter(|&f| m.faces[f].iter().any(|x| verts.contains(x)))
            .collect();
        verts = faces.iter().flat_map(|&f| m.faces[f]).collect();
        verts.sort_unstable();
        verts.dedup();
    }
    faces
}

fn patch_min_angle(m: &SurfaceMesh, first_patch_face: usize) -> f64 {
    let patch = SurfaceMesh {
        positions: m.positions.clone(),
        faces: m.faces[first_patch_face..].to_vec(),
        markers: m.markers[first_patch_face..].to_vec(),
        marker_table: Default::default(),
    };
    angle_stats(&face_angles(&patch), 18).min_deg
}

fn assert_closed_oriented(a: &Analysis) {
    assert_eq!(a.n_boundary_edges, 0);
    assert_eq!(a.n_nonmanifold_edges, 0);
    assert_eq!(a.n_nonmanifold_vertices, 0);
    assert_eq!(a.n_inconsistently_oriented_edges, 0);
    assert!(a.is_orientable);
}

#[test]
fn one_ring_hole_in_icosphere_is_filled_like_a_sphere() {
    let sphere = shapes::icosphere(1.0, 3);
    let v_full = analyze(&sphere).unwrap().volume().unwrap();
    for rings in [1, 2, 3] {
        let removed = faces_around(&sphere, 0, rings);
        let holed = without_faces(&sphere, &removed);
        let before = analyze(&holed).unwrap();
        assert_eq!(before.n_boundary_loops, 1);
        assert_eq!(before.betti, Ok([1, 0, 0]));
        let (filled, rep) = fill_holes(&holed, &FillHolesOptions::default()).unwrap();
        assert_eq!(rep.holes_found, 1);
        assert_eq!(rep.holes_filled, 1);
        assert!(rep.holes_skipped.is_empty());
        assert_eq!(filled.n_faces(), holed.n_faces() + rep.faces_added);
        let a = analyze(&filled).unwrap();
        assert_closed_oriented(&a);
        assert_eq!(a.euler_characteristic, 2);
        assert_eq!(a.betti, Ok([1, 0, 1]));
        let vol = a.volume().unwrap();
        let min_angle = patch_min_angle(&filled, holed.n_faces());
        eprintln!(
            "icosphere(3) minus {} faces ({rings} rings): +{} faces, +{} vertices, volume error {:.2e}, patch min angle {:.1}°",
            removed.len(),
            rep.faces_added,
            rep.vertices_added,
            (vol - v_full).abs() / v_full,
            min_angle
        );
        assert!(
            (vol - v_full).abs() / v_full < 2e-3,
            "volume {vol} vs {v_full}"
        );
        assert!(min_angle > 15.0);
        assert!(self_intersecting_faces(&filled).is_empty());
        if rings >= 2 {
            assert!(rep.vertices_added > 0, "a wide hole gets interior vertices");
        }
    }
}

#[test]
fn fairing_beats_the_flat_triangulation() {
    let sphere = shapes::icosphere(1.0, 3);
    let v_full = analyze(&sphere).unwrap().volume().unwrap();
    let holed = without_faces(&sphere, &faces_around(&sphere, 0, 3));
    let err = |shape| {
        let (m, _) = fill_holes(
            &holed,
            &FillHolesOptions {
                patch: shape,
                ..Default::default()
            },
        )
        .unwrap();
        let a = analyze(&m).unwrap();
        assert_closed_oriented(&a);
        (a.volume().unwrap() - v_full).abs()
    };
    let flat = err(PatchShape::Triangulation);
    let refined = err(PatchShape::Refined);
    let faired = err(PatchShape::Faired);
    eprintln!("volume error: triangulation {flat:.2e}, refined {refined:.2e}, faired {faired:.2e}");
    assert!(faired < flat / 3.0);
}

#[test]
fn two_separate_holes_and_markers() {
    let mut sphere = shapes::icosphere(1.0, 2);
    for (f, m) in sphere.markers.iter_mut().enumerate() {
        *m = if f % 2 == 0 {
            5
        } else {
            5 + (f % 7 == 1) as i32
        };
    }
    sphere.marker_table.insert(5, "membrane", None);
    let north = faces_around(&sphere, 0, 1);
    // vertex 3 is far from vertex 0 in the icosahedron
    let south = faces_around(&sphere, 3, 1);
    assert!(north.iter().all(|f| !south.contains(f)));
    let removed: Vec<usize> = north.iter().chain(&south).copied().collect();
    let holed = without_faces(&sphere, &removed);
    assert_eq!(analyze(&holed).unwrap().n_boundary_loops, 2);
    for marker in [FillMarker::Fixed(9), FillMarker::FromNeighbours] {
        let (filled, rep) = fill_holes(
            &holed,
            &FillHolesOptions {
                marker,
                ..Default::default()
            },
        )
        .unwrap();
        assert_eq!((rep.holes_found, rep.holes_filled), (2, 2));
        let a = analyze(&filled).unwrap();
        assert_closed_oriented(&a);
        assert_eq!(a.betti, Ok([1, 0, 1]));
        assert_eq!(filled.marker_table, sphere.marker_table);
        let expected = match marker {
            FillMarker::Fixed(m) => m,
            FillMarker::FromNeighbours => 5,
        };
        assert!(filled.markers[holed.n_faces()..]
            .iter()
            .all(|&m| m == expected));
        assert_eq!(&filled.markers[..holed.n_faces()], &holed.markers[..]);
    }
}

#[test]
fn limits_leave_holes_and_report_them() {
    let sphere = shapes::icosphere(1.0, 2);
    let small = faces_around(&sphere, 0, 1); // 5 faces: loop of 5 edges
    let large = faces_around(&sphere, 3, 2); // a wider loop
    let removed: Vec<usize> = small.iter().chain(&large).copied().collect();
    let holed = without_faces(&sphere, &removed);
    let (m, rep) = fill_holes(
        &holed,
        &FillHolesOptions {
            max_loop_edges: Some(5),
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!((rep.holes_found, rep.holes_filled), (2, 1));
    assert_eq!(rep.holes_skipped.len(), 1);
    assert!(rep.holes_skipped[0].n_edges > 5);
    assert_eq!(
        rep.holes_skipped[0].reason,
        SkipReason::TooManyEdges { limit: 5 }
    );
    let a = analyze(&m).unwrap();
    assert_eq!(a.n_boundary_loops, 1);

    let d_small = rep.holes_skipped[0].diameter;
    let (_, rep) = fill_holes(
        &holed,
        &FillHolesOptions {
            max_hole_diameter: Some(d_small * 0.99),
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(rep.holes_filled, 1);
    assert!(matches!(
        rep.holes_skipped[0].reason,
        SkipReason::TooWide { .. }
    ));

    let bad = FillHolesOptions {
        max_hole_diameter: Some(f64::NAN),
        ..Default::default()
    };
    assert!(matches!(
        fill_holes(&holed, &bad),
        Err(Error::InvalidArgument(_))
    ));
}

#[test]
fn closed_mesh_is_unchanged() {
    let t = shapes::torus(2.0, 0.5, 16, 8);
    let (m, rep) = fill_holes(&t, &FillHolesOptions::default()).unwrap();
    assert_eq!(m, t);
    assert_eq!(rep.holes_found, 0);
}

#[test]
fn open_cone_and_torus_holes() {
    let cone = shapes::open_cone(1.0, 1.0, 24);
    let (m, rep) = fill_holes(&cone, &FillHolesOptions::default()).unwrap();
    assert_eq!(rep.holes_filled, 1);
    let a = analyze(&m).unwrap();
    assert_closed_oriented(&a);
    assert_eq!(a.betti, Ok([1, 0, 1]));
    // the base is a crease: the faired patch bulges a little but stays near z = 0 and does not
    // cut the cone
    let z: Vec<f64> = m.positions[cone.n_vertices()..]
        .iter()
        .map(|p| p[2])
        .collect();
    let (zmin, zmax) = z
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
            (a.min(x), b.max(x))
        });
    eprintln!("cone base patch: z in [{zmin:.3}, {zmax:.3}]");
    assert!(zmin > -0.5 && zmax < 0.5);
    assert!(self_intersecting_faces(&m).is_empty());
    eprintln!(
        "cone base: patch min angle {:.1}°",
        patch_min_angle(&m, cone.n_faces())
    );

    let torus = shapes::torus(2.0, 0.7, 32, 16);
    let holed = without_faces(&torus, &[0, 1, 2, 3, 40, 41]);
    let (m, _) = fill_holes(&holed, &FillHolesOptions::default()).unwrap();
    let a = analyze(&m).unwrap();
    assert_closed_oriented(&a);
    assert_eq!(a.betti, Ok([1, 2, 1]));
}

#[test]
fn hole_pinched_at_a_vertex_is_split_into_two_loops() {
    // remove two faces of the icosahedron that share only vertex 0
    let m = shapes::icosphere(1.0, 1);
    let around: Vec<usize> = (0..m.n_faces())
        .filter(|&f| m.faces[f].contains(&0))
        .collect();
    // pick two faces at 0 sharing no edge
    let f0 = around[0];
    let f1 = *around
        .iter()
        .find(|&&g| {
            g != f0
                && m.faces[g]
                    .iter()
                    .filter(|v| m.faces[f0].contains(v))
                    .count()
                    == 1
        })
        .unwrap();
    let holed = without_faces(&m, &[f0, f1]);
    let before = analyze(&holed).unwrap();
    assert_eq!(before.n_boundary_edges, 6);
    let (filled, rep) = fill_holes(&holed, &FillHolesOptions::default()).unwrap();
    assert_eq!((rep.holes_found, rep.holes_filled), (2, 2));
    let a = analyze(&filled).unwrap();
    assert_closed_oriented(&a);
    assert_eq!(a.betti, Ok([1, 0, 1]));
}

/// Regression: removing the three corner triangles of a subdivided triangle leaves its middle
/// triangle touching the rest only at its corners. Pairing boundary edges within each fan filled
/// the middle triangle's back and left a pillow hanging at three non-manifold vertices; pairing
/// across fans refills the three sectors and the sphere is manifold again.
#[test]
fn hole_around_a_floating_triangle_is_filled_by_sectors() {
    let s = shapes::icosphere(1.0, 2);
    let holed = without_faces(&s, &[97, 111, 102]);
    let before = analyze(&holed).unwrap();
    assert_eq!(before.n_nonmanifold_vertices, 3);
    let (r, rep) = fill_holes(&holed, &FillHolesOptions::default()).unwrap();
    assert_eq!((rep.holes_found, rep.holes_filled), (3, 3));
    let a = analyze(&r).unwrap();
    assert_closed_oriented(&a);
    assert_eq!(a.betti, Ok([1, 0, 1]));
}

#[test]
fn existing_edge_is_never_used_as_a_diagonal() {
    // a square triangulated along a–c, facing down: its one hole is the square again, and the
    // only manifold fill uses the other diagonal b–d
    let p = vec![
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [1.0, 1.0, 0.0],
        [0.0, 1.0, 0.0],
    ];
    let m = SurfaceMesh::new(p, vec![[2, 1, 0], [0, 3, 2]]).unwrap();
    for patch in [PatchShape::Triangulation, PatchShape::Faired] {
        let (filled, rep) = fill_holes(
            &m,
            &FillHolesOptions {
                patch,
                ..Default::default()
            },
        )
        .unwrap();
        assert_eq!(rep.holes_filled, 1);
        let a = analyze(&filled).unwrap();
        assert_eq!(a.n_nonmanifold_edges, 0);
        assert_eq!(a.n_duplicate_faces, 0);
        assert_closed_oriented(&a);
        assert_eq!(a.betti, Ok([1, 0, 1]));
        let has = |x: u32, y: u32| {
            filled.faces[2..]
                .iter()
                .any(|f| f.contains(&x) && f.contains(&y))
        };
        assert!(has(1, 3) && !has(0, 2));
    }
}

#[test]
fn long_loop_uses_valence_balanced_triangulation() {
    let n = cellmesh_core::algo::holes::MAX_DP_EDGES as u32 + 200;
    let cone = shapes::open_cone(1.0, 1.0, n);
    let (m, rep) = fill_holes(&cone, &FillHolesOptions::default()).unwrap();
    assert_eq!(rep.holes_filled, 1);
    let a = analyze(&m).unwrap();
    assert_closed_oriented(&a);
    assert_eq!(a.betti, Ok([1, 0, 1]));
    let exact = std::f64::consts::PI / 3.0;
    eprintln!(
        "cone with {n} rim edges: volume {:.4} (cone {exact:.4}), +{} vertices",
        a.volume().unwrap(),
        rep.vertices_added
    );
    assert!(a.volume().unwrap() > 0.9 * exact);
}

// ---------------------------------------------------------------------------------------------
// Real meshes

fn data(rel: &str) -> Option<SurfaceMesh> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/data")
        .join(rel);
    if !p.exists() {
        eprintln!("skipping: {} not found", p.display());
        return None;
    }
    Some(cellmesh_core::io::read(&p).unwrap())
}

fn report_real(name: &str, m: &SurfaceMesh) -> (Analysis, Analysis, SurfaceMesh) {
    let before = analyze(m).unwrap();
    let t = std::time::Instant::now();
    let (filled, rep) = fill_holes(m, &FillHolesOptions::default()).unwrap();
    let dt = t.elapsed();
    let after = analyze(&filled).unwrap();
    eprintln!(
        "{name}: {} boundary edges, {} loops, betti {:?} → holes found {}, filled {}, skipped {:?}; +{} faces, +{} vertices; after: {} boundary edges, betti {:?}, {} components, patch min angle {:.1}°, {:.2?}",
        before.n_boundary_edges,
        before.n_boundary_loops,
        before.betti,
        rep.holes_found,
        rep.holes_filled,
        rep.holes_skipped.iter().map(|h| (h.n_edges, h.reason.clone())).collect::<Vec<_>>(),
        rep.faces_added,
        rep.vertices_added,
        after.n_boundary_edges,
        after.betti,
        after.n_components,
        patch_min_angle(&filled, m.n_faces()),
        dt,
    );
    (before, after, filled)
}

#[test]
fn real_hole_capsule() {
    let Some(m) = data("pmp-library/hole_capsule.off") else {
        return;
    };
    let (before, after, filled) = report_real("hole_capsule", &m);
    assert_eq!(before.n_boundary_edges, 28);
    assert_closed_oriented(&after);
    assert_eq!(after.betti, Ok([1, 0, 1]));
    assert!(self_intersecting_faces(&filled).is_empty());
}

#[test]
fn real_stanford_bunny() {
    let Some(m) = data("common-3d-test-models/stanford-bunny.obj") else {
        return;
    };
    let (before, after, filled) = report_real("stanford-bunny", &m);
    assert!(before.n_boundary_loops > 0);
    assert!(self_intersecting_faces(&filled).is_empty());
    assert_eq!(after.betti, Ok([1, 0, 1]));
    assert_eq!(after.n_boundary_edges, 0);
    assert_eq!(after.n_components, 1);
    assert_eq!(after.n_inconsistently_oriented_edges, 0);
}

#[test]
fn real_nmj() {
    let Some(m) = data("mcellteam_mesh_tools/nmj_opt.obj") else {
        return;
    };
    let (before, after, _) = report_real("nmj_opt", &m);
    assert_eq!(before.n_boundary_edges, 628);
    assert_eq!(after.n_boundary_edges, 0);
    assert_eq!(
        after.n_inconsistently_oriented_edges,
        before.n_inconsistently_oriented_edges
    );
}

mod properties {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(128))]

        /// Arbitrary triangle soups (repeated ids, non-manifold edges, inconsistent orientation)
        /// never make fill_holes panic, and the input faces are kept in front.
        #[test]
        fn soups_do_not_panic(faces in proptest::collection::vec([0u32..10, 0u32..10, 0u32..10], 1..30),
                              from_neighbours in any::<bool>()) {
            let positions: Vec<[f64; 3]> = (0..10).map(|i| {
                let t = i as f64;
                [t.cos(), (1.3 * t).sin(), 0.2 * t]
            }).collect();
            let m = SurfaceMesh::new(positions, faces).unwrap();
            let opts = FillHolesOptions {
                marker: if from_neighbours { FillMarker::FromNeighbours } else { FillMarker::Fixed(3) },
                ..Default::default()
            };
            let (r, rep) = fill_holes(&m, &opts).unwrap();
            prop_assert!(r.check_indices().is_ok());
            prop_assert_eq!(&r.faces[..m.n_faces()], &m.faces[..]);
            prop_assert_eq!(r.n_faces(), m.n_faces() + rep.faces_added);
            prop_assert_eq!(rep.holes_found, rep.holes_filled + rep.holes_skipped.len());
            prop_assert!(r.positions.iter().flatten().all(|x| x.is_finite()));
        }

        /// Removing random faces from a sphere and filling never makes an edge non-manifold, and
        /// the patches are oriented like the surface.
        #[test]
        fn random_holes_in_a_sphere(remove in proptest::collection::vec(0usize..320, 1..40)) {
            let s = shapes::icosphere(1.0, 2);
            let holed = without_faces(&s, &remove);
            let before = analyze(&holed).unwrap();
            let (r, rep) = fill_holes(&holed, &FillHolesOptions::default()).unwrap();
            let a = analyze(&r).unwrap();
            prop_assert_eq!(a.n_nonmanifold_edges, 0);
            prop_assert_eq!(a.n_inconsistently_oriented_edges, 0);
            if rep.holes_skipped.is_empty() {
                prop_assert_eq!(a.n_boundary_edges, 0);
                prop_assert_eq!(a.n_nonmanifold_vertices, 0);
                // every hole filled by a disc: χ rises by one per hole
                prop_assert_eq!(a.euler_characteristic, before.euler_characteristic + rep.holes_filled as i64);
            }
        }
    }
}

/// A prism with a square-ish cross-section (`n` sides) whose top face, at z = 1, has a
/// star-shaped hole of `n` rim edges (radius 0.5 + 0.3·cos 9θ: strongly non-convex). The top
/// face is made of `rings` rings of quads between the star and the prism's rim.
fn prism_with_star_hole(n: usize, rings: usize) -> (SurfaceMesh, f64) {
    let tau = std::f64::consts::TAU;
    let star = |i: usize| {
        let t = tau * i as f64 / n as f64;
        let r = 0.5 + 0.3 * (9.0 * t).cos();
        [r * t.cos(), r * t.sin()]
    };
    let square = |i: usize| {
        let t = tau * i as f64 / n as f64;
        let (c, s) = (t.cos(), t.sin());
        let k = 1.2 / c.abs().max(s.abs());
        [k * c, k * s]
    };
    let mut positions = Vec::new();
    // top rings 0 (star) ..= rings (outer rim), then the bottom ring, then the bottom centre
    for k in 0..=rings {
        let w = k as f64 / rings as f64;
        for i in 0..n {
            let (a, b) = (star(i), square(i));
            positions.push([
                (1.0 - w) * a[0] + w * b[0],
                (1.0 - w) * a[1] + w * b[1],
                1.0,
            ]);
        }
    }
    let bottom = positions.len() as u32;
    for i in 0..n {
        let b = square(i);
        positions.push([b[0], b[1], -1.0]);
    }
    let centre = positions.len() as u32;
    positions.push([0.0, 0.0, -1.0]);
    let at = |k: usize, i: usize| (k * n + i % n) as u32;
    let mut faces = Vec::new();
    for k in 0..rings {
        for i in 0..n {
            faces.push([at(k, i), at(k + 1, i), at(k + 1, i + 1)]);
            faces.push([at(k, i), at(k + 1, i + 1), at(k, i + 1)]);
        }
    }
    for i in 0..n {
        let (o0, o1) = (at(rings, i), at(rings, i + 1));
        let (b0, b1) = (bottom + i as u32, bottom + ((i + 1) % n) as u32);
        faces.push([o0, b0, b1]);
        faces.push([o0, b1, o1]);
        faces.push([centre, b1, b0]);
    }
    // area of the star polygon (shoelace)
    let area = (0..n)
        .map(|i| {
            let (a, b) = (star(i), star(i + 1));
            a[0] * b[1] - a[1] * b[0]
        })
        .sum::<f64>()
        / 2.0;
    (SurfaceMesh::new(positions, faces).unwrap(), area)
}

#[test]
fn large_planar_star_hole_is_filled_flat_without_folds() {
    for (n, rings) in [(300usize, 2usize), (1500, 4)] {
        let (m, star_area) = prism_with_star_hole(n, rings);
        let before = analyze(&m).unwrap();
        assert_eq!(before.n_boundary_edges, n);
        assert_eq!(before.n_boundary_loops, 1);
        for patch in [
            PatchShape::Triangulation,
            PatchShape::Refined,
            PatchShape::Faired,
        ] {
            let t = std::time::Instant::now();
            let (filled, rep) = fill_holes(
                &m,
                &FillHolesOptions {
                    patch,
                    ..Default::default()
                },
            )
            .unwrap();
            let dt = t.elapsed();
            assert_eq!((rep.holes_found, rep.holes_filled), (1, 1));
            let a = analyze(&filled).unwrap();
            assert_closed_oriented(&a);
            assert_eq!(a.betti, Ok([1, 0, 1]));
            // flat: the new vertices stay in the plane of the rim
            for p in &filled.positions[m.n_vertices()..] {
                assert!(
                    (p[2] - 1.0).abs() < 1e-9,
                    "{patch:?}: vertex off the plane: {p:?}"
                );
            }
            // no face folds (all face +z, like the top face around them) and they tile the star
            // exactly: unsigned areas sum to the polygon's area, so nothing overlaps
            let mut sum = 0.0;
            let mut min_nz = f64::INFINITY;
            for f in m.n_faces()..filled.n_faces() {
                let [a, b, c] = filled.triangle(f);
                let nz = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
                min_nz = min_nz.min(nz);
                sum += nz.abs() / 2.0;
            }
            assert!(
                min_nz > 0.0,
                "{patch:?}: a patch face folds (n_z = {min_nz:e})"
            );
            assert!(
                (sum - star_area).abs() < 1e-9 * star_area,
                "{patch:?}: patch area {sum} vs star {star_area}"
            );
            assert_eq!(rep.faces_added, n - 2 + 2 * rep.vertices_added);
            assert!(self_intersecting_faces(&filled).is_empty());
            eprintln!(
                "star hole with {n} rim edges, {patch:?}: +{} faces, +{} vertices, patch min angle {:.1}°, {dt:.2?}",
                rep.faces_added,
                rep.vertices_added,
                patch_min_angle(&filled, m.n_faces())
            );
        }
    }
}
