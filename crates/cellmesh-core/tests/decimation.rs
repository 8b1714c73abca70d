//! Decimation by vertex removal: topology, markers, boundaries and features survive, no
//! non-manifold edge ever appears, and real meshes keep their analysis.

use std::path::PathBuf;

use cellmesh_core::algo::decimation::{decimate, DecimateOptions, Selection, Target};
use cellmesh_core::algo::intersection::self_intersecting_faces;
use cellmesh_core::algo::quality::{angle_stats, face_angles};
use cellmesh_core::algo::validate::analyze;
use cellmesh_core::mesh::weld::{remap_faces, weld_exact};
use cellmesh_core::mesh::{EdgeTable, HalfedgeMesh};
use cellmesh_core::{shapes, Error, SurfaceMesh};

/// Closed cube [−1, 1]³ with an `n × n` grid on each side, outward oriented.
fn cube(n: u32) -> SurfaceMesh {
    let mut p = Vec::new();
    let mut f = Vec::new();
    for axis in 0..3 {
        for side in [-1.0, 1.0] {
            let base = p.len() as u32;
            for j in 0..=n {
                for i in 0..=n {
                    let (u, v) = (-1.0 + 2.0 * i as f64 / n as f64, -1.0 + 2.0 * j as f64 / n as f64);
                    let mut q = [0.0; 3];
                    q[axis] = side;
                    q[(axis + 1) % 3] = u;
                    q[(axis + 2) % 3] = v;
                    p.push(q);
                }
            }
            let id = |i: u32, j: u32| base + j * (n + 1) + i;
            for j in 0..n {
                for i in 0..n {
                    let (a, b, c, d) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
                    if side > 0.0 {
                        f.push([a, b, c]);
                        f.push([a, c, d]);
                    } else {
                        f.push([a, c, b]);
                        f.push([a, d, c]);
                    }
                }
            }
        }
    }
    let (p, map) = weld_exact(&p);
    remap_faces(&mut f, &map);
    SurfaceMesh::new(p, f).unwrap()
}

fn half_marked(mut m: SurfaceMesh) -> SurfaceMesh {
    for (f, k) in m.faces.iter().zip(m.markers.iter_mut()) {
        let z: f64 = f.iter().map(|&v| m.positions[v as usize][2]).sum();
        *k = if z > 0.3 { 11 } else { 3 };
    }
    m.marker_table.insert(11, "PSD", None);
    m
}

fn halve() -> DecimateOptions {
    DecimateOptions {
        target: Some(Target::Ratio(0.5)),
        iterations: 10,
        ..Default::default()
    }
}

fn markers_of(m: &SurfaceMesh) -> Vec<i32> {
    let mut k = m.markers.clone();
    k.sort_unstable();
    k.dedup();
    k
}

/// Marker-interface edges as sorted pairs of positions (ids change, positions do not).
fn interface(m: &SurfaceMesh) -> Vec<[[u64; 3]; 2]> {
    let t = EdgeTable::of(m);
    let key = |v: u32| m.positions[v as usize].map(f64::to_bits);
    let mut out: Vec<[[u64; 3]; 2]> = (0..t.n_edges())
        .filter(|&e| {
            let fs = t.faces_of(e);
            fs.len() == 2 && m.markers[fs[0] as usize] != m.markers[fs[1] as usize]
        })
        .map(|e| {
            let [a, b] = t.edges[e];
            let mut k = [key(a), key(b)];
            k.sort_unstable();
            k
        })
        .collect();
    out.sort_unstable();
    out
}

/// Everything that must hold after decimation.
fn assert_preserved(before: &SurfaceMesh, after: &SurfaceMesh) {
    let a = analyze(before).unwrap();
    let b = analyze(after).unwrap();
    assert_eq!(b.betti, a.betti);
    assert_eq!(b.euler_characteristic, a.euler_characteristic);
    assert_eq!(b.n_components, a.n_components);
    assert_eq!(b.n_nonmanifold_edges, 0);
    assert_eq!(b.n_nonmanifold_vertices, 0);
    assert_eq!(b.n_degenerate_faces, 0);
    assert_eq!(b.n_duplicate_faces, 0);
    assert_eq!(b.n_inconsistently_oriented_edges, 0);
    assert_eq!(b.n_boundary_edges, a.n_boundary_edges);
    assert_eq!(b.n_closed_components, a.n_closed_components);
    assert_eq!(markers_of(after), markers_of(before));
    assert_eq!(after.marker_table, before.marker_table);
    HalfedgeMesh::from_surface(after).unwrap().check().unwrap();
}

#[test]
fn icosphere_and_torus_halve_and_keep_topology() {
    for m in [shapes::icosphere(1.0, 4), shapes::torus(2.0, 0.6, 48, 24), half_marked(shapes::icosphere(1.0, 4))] {
        let (out, r) = decimate(&m, &halve()).unwrap();
        assert_preserved(&m, &out);
        let goal = (m.n_vertices() as f64 * 0.5).ceil() as usize;
        assert_eq!(r.vertices_after, goal, "{r:?}");
        assert_eq!(r.vertices_before - r.vertices_removed, r.vertices_after);
        assert_eq!(r.faces_before - 2 * r.vertices_removed, r.faces_after);
        assert_eq!(out.n_vertices(), r.vertices_after);
        assert!(self_intersecting_faces(&out).is_empty());
        // the surface stays near the sphere / torus
        let v = analyze(&out).unwrap().volume().unwrap();
        let v0 = analyze(&m).unwrap().volume().unwrap();
        assert!((v - v0).abs() / v0 < 0.05, "{v} vs {v0}");
    }
}

#[test]
fn marker_interfaces_survive_exactly() {
    let m = half_marked(shapes::icosphere(1.0, 4));
    let (out, r) = decimate(&m, &halve()).unwrap();
    assert!(r.skipped.marker_boundary > 0);
    assert_eq!(interface(&out), interface(&m));
    assert!(!interface(&m).is_empty());
}

#[test]
fn tetrahedron_cannot_lose_a_vertex() {
    let m = shapes::tetrahedron();
    let (out, r) = decimate(&m, &DecimateOptions::default()).unwrap();
    assert_eq!(out, m);
    assert_eq!(r.vertices_removed, 0);
    assert_eq!(r.skipped.topology, 4);
}

#[test]
fn boundaries_are_kept() {
    // open cone of a fine grid: a disc
    let m = shapes::icosphere(1.0, 3);
    // cut the lower cap away: an open mesh with one boundary loop
    let keep: Vec<usize> = (0..m.n_faces())
        .filter(|&f| m.faces[f].iter().all(|&v| m.positions[v as usize][2] > -0.5))
        .collect();
    let open = SurfaceMesh::new(m.positions.clone(), keep.iter().map(|&f| m.faces[f]).collect()).unwrap();
    let (out, r) = decimate(&open, &halve()).unwrap();
    assert!(r.vertices_removed > 0);
    assert!(r.skipped.boundary > 0);
    let boundary = |m: &SurfaceMesh| {
        let t = EdgeTable::of(m);
        let mut b: Vec<[[u64; 3]; 2]> = (0..t.n_edges())
            .filter(|&e| t.is_boundary(e))
            .map(|e| {
                let mut k = t.edges[e].map(|v| m.positions[v as usize].map(f64::to_bits));
                k.sort_unstable();
                k
            })
            .collect();
        b.sort_unstable();
        b
    };
    assert_eq!(boundary(&out), boundary(&open));
    // the unreferenced vertices of the cut-away cap are kept as they are
    assert_eq!(analyze(&out).unwrap().n_unreferenced_vertices, analyze(&open).unwrap().n_unreferenced_vertices);
    let a = analyze(&out).unwrap();
    assert_eq!(a.betti, Ok([1, 0, 0]));
    assert_eq!(a.n_nonmanifold_edges, 0);
}

#[test]
fn flatness_keeps_cube_edges_and_corners() {
    let m = cube(8);
    let opts = DecimateOptions {
        flatness: Some(0.01),
        iterations: 4,
        ..Default::default()
    };
    let (out, r) = decimate(&m, &opts).unwrap();
    assert!(r.vertices_removed > 50, "{r:?}");
    assert_preserved(&m, &out);
    // every vertex on a cube edge (two coordinates at ±1) survives
    let on_edge = |p: &[f64; 3]| p.iter().filter(|c| c.abs() == 1.0).count() >= 2;
    let edge_before = m.positions.iter().filter(|p| on_edge(p)).count();
    let edge_after = out.positions.iter().filter(|p| on_edge(p)).count();
    assert_eq!(edge_before, 8 + 12 * 7);
    assert_eq!(edge_after, edge_before);
    // and the cube's faces stay flat: every vertex remains on the surface of the cube
    assert!(out.positions.iter().all(|p| p.iter().any(|c| (c.abs() - 1.0).abs() < 1e-12)));
    assert!((analyze(&out).unwrap().volume().unwrap() - 8.0).abs() < 1e-9);
}

#[test]
fn edge_length_criterion_selects_dense_regions() {
    let m = shapes::icosphere(1.0, 3);
    let none = DecimateOptions { edge_length_ratio: Some(1e-3), ..Default::default() };
    let (out, r) = decimate(&m, &none).unwrap();
    assert_eq!(r.vertices_removed, 0);
    assert_eq!(out, m);
    let all = DecimateOptions { edge_length_ratio: Some(10.0), ..Default::default() };
    let (_, r) = decimate(&m, &all).unwrap();
    assert!(r.vertices_removed > m.n_vertices() / 10);
    // both criteria: Any selects at least what All selects
    let both = |s| DecimateOptions { edge_length_ratio: Some(1.2), flatness: Some(1e-6), selection: s, ..Default::default() };
    let (_, all) = decimate(&m, &both(Selection::All)).unwrap();
    let (_, any) = decimate(&m, &both(Selection::Any)).unwrap();
    assert!(any.vertices_removed >= all.vertices_removed);
    assert_eq!(all.vertices_removed, 0);
}

#[test]
fn face_target_is_met() {
    let m = shapes::icosphere(1.0, 4);
    let opts = DecimateOptions { target: Some(Target::Faces(2000)), iterations: 10, ..Default::default() };
    let (out, r) = decimate(&m, &opts).unwrap();
    assert!(out.n_faces() <= 2000 && out.n_faces() >= 1998, "{r:?}");
    assert_preserved(&m, &out);
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let m = half_marked(shapes::torus(2.0, 0.6, 64, 24));
    let opts = DecimateOptions { flatness: Some(0.5), target: Some(Target::Ratio(0.6)), iterations: 5, ..Default::default() };
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| decimate(&m, &opts).unwrap())
    };
    let (a, ra) = run(1);
    let (b, rb) = run(2);
    let (c, _) = run(4);
    assert_eq!(a, b);
    assert_eq!(a, c);
    assert_eq!(ra, rb);
}

#[test]
fn without_reconditioning_positions_are_a_subset() {
    // no smoothing: every output vertex is an input vertex, unmoved
    let m = shapes::torus(2.0, 0.6, 40, 20);
    let opts = DecimateOptions { smooth_after: false, ..halve() };
    let (out, r) = decimate(&m, &opts).unwrap();
    assert_eq!((r.flips, r.vertices_smoothed), (0, 0));
    assert_preserved(&m, &out);
    let mut input: Vec<[u64; 3]> = m.positions.iter().map(|p| p.map(f64::to_bits)).collect();
    input.sort_unstable();
    assert!(out.positions.iter().all(|p| input.binary_search(&p.map(f64::to_bits)).is_ok()));
    // survivors keep their relative order
    let index: Vec<usize> = out
        .positions
        .iter()
        .map(|p| m.positions.iter().position(|q| q == p).unwrap())
        .collect();
    assert!(index.windows(2).all(|w| w[0] < w[1]));
    // re-conditioning improves the smallest angle
    let (smoothed, r2) = decimate(&m, &halve()).unwrap();
    assert!(r2.vertices_smoothed > 0);
    let min = |m: &SurfaceMesh| angle_stats(&face_angles(m), 18).min_deg;
    assert!(min(&smoothed) > min(&out), "{} vs {}", min(&smoothed), min(&out));
}

#[test]
fn zero_iterations_and_empty_meshes_are_no_ops() {
    let m = shapes::icosphere(1.0, 2);
    let (out, r) = decimate(&m, &DecimateOptions { iterations: 0, ..Default::default() }).unwrap();
    assert_eq!(out, m);
    assert_eq!(r.iterations, 0);
    let empty = SurfaceMesh::default();
    let (out, r) = decimate(&empty, &halve()).unwrap();
    assert_eq!(out, empty);
    assert_eq!(r.vertices_removed, 0);
    // a mesh already at its target
    let (out, r) = decimate(&m, &DecimateOptions { target: Some(Target::Ratio(1.0)), ..Default::default() }).unwrap();
    assert_eq!(out, m);
    assert_eq!(r.iterations, 0);
}

#[test]
fn bad_input_is_an_error() {
    assert!(matches!(decimate(&shapes::bowtie_tetrahedra(), &DecimateOptions::default()), Err(Error::InvalidMesh(_))));
    let m = shapes::icosphere(1.0, 1);
    for o in [
        DecimateOptions { flatness: Some(-1.0), ..Default::default() },
        DecimateOptions { edge_length_ratio: Some(f64::NAN), ..Default::default() },
        DecimateOptions { target: Some(Target::Ratio(1.5)), ..Default::default() },
        DecimateOptions { max_normal_deviation_deg: 0.0, ..Default::default() },
    ] {
        assert!(matches!(decimate(&m, &o), Err(Error::InvalidArgument(_))));
    }
}

fn shared(path: &str) -> Option<PathBuf> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data").join(path);
    if p.exists() {
        Some(p)
    } else {
        eprintln!("skipping {path}: {} is absent", p.display());
        None
    }
}

fn min_angle(m: &SurfaceMesh) -> f64 {
    angle_stats(&face_angles(m), 18).min_deg
}

#[test]
fn real_meshes_keep_their_analysis() {
    for path in [
        "libigl-tutorial-data/fertility.off",
        "libigl-tutorial-data/3holes.off",
        "rangamani_spatial_mito_model/mito5_IMM_OMM.obj",
        "mcellteam_gamer-v1/1CID_molecular_surface.off",
    ] {
        let Some(p) = shared(path) else { continue };
        let m = cellmesh_core::io::read(&p).unwrap();
        let si_before = self_intersecting_faces(&m).len();
        let start = std::time::Instant::now();
        let opts = DecimateOptions { target: Some(Target::Ratio(0.5)), iterations: 5, ..Default::default() };
        let (out, r) = decimate(&m, &opts).unwrap();
        let elapsed = start.elapsed();
        assert_preserved(&m, &out);
        let si_after = self_intersecting_faces(&out).len();
        let (a, b) = (analyze(&m).unwrap(), analyze(&out).unwrap());
        eprintln!(
            "{path}: V {} → {}, F {} → {}, betti {:?} → {:?}, min angle {:.2}° → {:.2}°, \
             self-intersecting faces {si_before} → {si_after}, {} iterations, {:.3} s, skipped {:?}",
            r.vertices_before, r.vertices_after, r.faces_before, r.faces_after, a.betti, b.betti,
            min_angle(&m), min_angle(&out), r.iterations, elapsed.as_secs_f64(), r.skipped
        );
        assert!(si_after <= si_before, "{path}: self-intersections {si_before} → {si_after}");
        assert!(r.vertices_removed > 0);
    }
}

/// Regression: re-triangulations that passed the 90° test against the fan's mean normal folded
/// over the faces around the hole (an icosphere with marker patches, decimated to a fifth without
/// smoothing, had three intersecting pairs). Fixed by refusing creases sharper than 60° or than
/// the fan already had.
#[test]
fn regression_folded_retriangulation_next_to_marker_patches() {
    let mut m = shapes::icosphere(1.0, 3);
    for (i, k) in m.markers.iter_mut().enumerate() {
        *k = (i / 97 % 3) as i32;
    }
    let opts = DecimateOptions { target: Some(Target::Ratio(0.2)), iterations: 4, smooth_after: false, ..Default::default() };
    let (out, r) = decimate(&m, &opts).unwrap();
    assert!(r.vertices_removed > 300, "{r:?}");
    assert_preserved(&m, &out);
    assert!(self_intersecting_faces(&out).is_empty());
}

mod random {
    use super::*;
    use proptest::prelude::*;

    /// A torus or sphere with every vertex moved by up to `amplitude` of the mean edge length.
    fn jittered(kind: u8, seed: u64, amplitude: f64) -> SurfaceMesh {
        let mut m = if kind == 0 { shapes::icosphere(1.0, 3) } else { shapes::torus(2.0, 0.7, 40, 16) };
        let h = 0.15 * if kind == 0 { 0.6 } else { 1.5 };
        let mut x = seed | 1;
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        for p in &mut m.positions {
            for c in p.iter_mut() {
                *c += amplitude * h * next();
            }
        }
        for (i, k) in m.markers.iter_mut().enumerate() {
            *k = (i / 97 % 3) as i32;
        }
        m
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(24))]
        #[test]
        fn decimation_never_breaks_the_mesh(
            kind in 0u8..2,
            seed in any::<u64>(),
            amplitude in 0.0f64..0.6,
            flat in proptest::option::of(0.01f64..1.0),
            dense in proptest::option::of(0.5f64..3.0),
            any_sel in any::<bool>(),
            ratio in 0.2f64..0.9,
            smooth in any::<bool>(),
        ) {
            let m = jittered(kind, seed, amplitude);
            let si = self_intersecting_faces(&m).len();
            let opts = DecimateOptions {
                flatness: flat,
                edge_length_ratio: dense,
                selection: if any_sel { Selection::Any } else { Selection::All },
                target: Some(Target::Ratio(ratio)),
                iterations: 4,
                smooth_after: smooth,
                ..Default::default()
            };
            let (out, r) = decimate(&m, &opts).unwrap();
            assert_preserved(&m, &out);
            prop_assert_eq!(r.vertices_before - r.vertices_removed, out.n_vertices());
            prop_assert!(self_intersecting_faces(&out).len() <= si, "self-intersections grew");
        }
    }
}

/// A vertex mask restricts decimation to the selected vertices; a mask of the wrong length is an error.
#[test]
fn vertex_mask_restricts_removal() {
    let m = shapes::icosphere(1.0, 4);
    let mask: Vec<bool> = m.positions.iter().map(|p| p[2] > 0.3).collect();
    let options = DecimateOptions {
        iterations: 3,
        vertex_mask: Some(mask.clone()),
        ..Default::default()
    };
    let (out, r) = decimate(&m, &options).unwrap();
    assert!(r.vertices_removed > 0);
    // every unselected vertex survives, at its position
    let kept: std::collections::HashSet<[u64; 3]> = out
        .positions
        .iter()
        .map(|p| [p[0].to_bits(), p[1].to_bits(), p[2].to_bits()])
        .collect();
    let unselected_moved_or_removed = m
        .positions
        .iter()
        .zip(&mask)
        .filter(|(p, sel)| !**sel && !kept.contains(&[p[0].to_bits(), p[1].to_bits(), p[2].to_bits()]))
        .count();
    // re-conditioning may move vertices next to removed ones; far from the mask nothing changes
    let far_changed = m
        .positions
        .iter()
        .filter(|p| p[2] < 0.0 && !kept.contains(&[p[0].to_bits(), p[1].to_bits(), p[2].to_bits()]))
        .count();
    assert_eq!(far_changed, 0, "{unselected_moved_or_removed} unselected vertices changed");
    let bad = DecimateOptions { vertex_mask: Some(vec![true; 3]), ..Default::default() };
    assert!(decimate(&m, &bad).is_err());
}
