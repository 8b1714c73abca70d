//! Smoothing: topology kept, angles improved, geometry kept, boundaries and markers respected,
//! deterministic, and safe on real segmentation meshes.

use std::collections::BTreeMap;
use std::path::PathBuf;

use cellmesh_core::algo::intersection::self_intersecting_faces;
use cellmesh_core::algo::quality::{angle_stats, face_angles, AngleStats};
use cellmesh_core::algo::decimation::{decimate, DecimateOptions};
use cellmesh_core::algo::smoothing::{
    closed_component_volumes, restore_volumes, restore_volumes_to, smooth, smooth_normals,
    smooth_vertices_in_place, BoundaryMode, NormalSmoothOptions, SmoothOptions,
};
use cellmesh_core::algo::validate::analyze;
use cellmesh_core::geometry::{dist, dot, norm, sub, Vec3};
use cellmesh_core::mesh::EdgeTable;
use cellmesh_core::{io, shapes, SurfaceMesh};

/// splitmix64: a deterministic stream of uniform numbers in [-1, 1).
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E3779B97F4A7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58476D1CE4E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D049BB133111EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
}

/// Move every vertex by up to `amount` in each coordinate.
fn jitter(mesh: &mut SurfaceMesh, amount: f64, seed: u64) {
    let mut rng = Rng(seed);
    for p in &mut mesh.positions {
        for c in p.iter_mut() {
            *c += amount * rng.next();
        }
    }
}

fn stats(mesh: &SurfaceMesh) -> AngleStats {
    angle_stats(&face_angles(mesh), 18)
}

fn no_flips() -> SmoothOptions {
    SmoothOptions {
        flips: false,
        ..Default::default()
    }
}

fn jittered_sphere(k: u32, amount: f64) -> SurfaceMesh {
    let mut m = shapes::icosphere(1.0, k);
    jitter(&mut m, amount, 7);
    m
}

#[test]
fn topology_and_face_count_are_kept() {
    let mut torus = shapes::torus(2.0, 0.6, 40, 20);
    jitter(&mut torus, 0.02, 3);
    for m in [jittered_sphere(3, 0.02), torus, shapes::open_cone(1.0, 1.0, 12)] {
        let before = analyze(&m).unwrap();
        let (s, _) = smooth(&m, &no_flips()).unwrap();
        let after = analyze(&s).unwrap();
        assert_eq!(s.n_faces(), m.n_faces());
        assert_eq!(s.faces, m.faces);
        assert_eq!(s.markers, m.markers);
        assert_eq!(after.euler_characteristic, before.euler_characteristic);
        assert_eq!(after.betti, before.betti);
        assert_eq!(after.n_inconsistently_oriented_edges, 0);
    }
}

#[test]
fn jittered_sphere_angles_improve_and_shape_is_kept() {
    let m = jittered_sphere(4, 0.015);
    let (s, report) = smooth(&m, &no_flips()).unwrap();
    let (b, a) = (stats(&m), stats(&s));
    assert!(a.min_deg > b.min_deg + 5.0, "min {} → {}", b.min_deg, a.min_deg);
    assert!(a.std_deg < 0.8 * b.std_deg, "std {} → {}", b.std_deg, a.std_deg);
    let mean_dev = s.positions.iter().map(|p| (norm(*p) - 1.0).abs()).sum::<f64>()
        / s.n_vertices() as f64;
    assert!(mean_dev < 0.01, "mean |r − 1| = {mean_dev}");
    let (v0, v1) = (
        analyze(&m).unwrap().volume().unwrap(),
        analyze(&s).unwrap().volume().unwrap(),
    );
    assert!(((v1 - v0) / v0).abs() < 0.02, "volume {v0} → {v1}");
    assert_eq!(report.iterations, 10);
    assert_eq!(report.flips, 0);
    assert!(report.vertices_moved > m.n_vertices() / 2);
    assert!(report.max_displacement > 0.0 && report.max_displacement < 0.1);
    assert_eq!(report.fixed_vertices, 0);
    assert_eq!(report.curve_vertices, 0);
}

#[test]
fn lst_damping_keeps_the_surface_closer() {
    let m = jittered_sphere(4, 0.015);
    let dev = |s: &SurfaceMesh| {
        s.positions.iter().map(|p| (norm(*p) - 1.0).abs()).sum::<f64>() / s.n_vertices() as f64
    };
    let opts = |lst_damping| SmoothOptions {
        iterations: 30,
        lst_damping,
        // the comparison is of the smoothing's own shrinkage
        preserve_volume: false,
        ..no_flips()
    };
    let (damped, _) = smooth(&m, &opts(true)).unwrap();
    let (plain, _) = smooth(&m, &opts(false)).unwrap();
    let vol = |s: &SurfaceMesh| analyze(s).unwrap().volume().unwrap();
    let v0 = vol(&m);
    assert!(
        (vol(&damped) - v0).abs() < (vol(&plain) - v0).abs(),
        "damped {} plain {} original {v0}",
        vol(&damped),
        vol(&plain)
    );
    assert!(dev(&damped) < 0.01);
}

#[test]
fn smoothing_a_smooth_regular_mesh_barely_moves_it() {
    let m = shapes::icosphere(1.0, 3);
    let (s, r) = smooth(&m, &no_flips()).unwrap();
    assert!(r.max_displacement < 0.02, "{}", r.max_displacement);
    let b = stats(&m);
    let a = stats(&s);
    assert!(a.min_deg >= b.min_deg - 1e-9);
}

/// Distance from `p` to the closed polygon through `loop_points`.
fn distance_to_polygon(p: Vec3, loop_points: &[Vec3]) -> f64 {
    let n = loop_points.len();
    (0..n)
        .map(|i| {
            let (s, e) = (loop_points[i], loop_points[(i + 1) % n]);
            let d = sub(e, s);
            let t = (dot(sub(p, s), d) / dot(d, d)).clamp(0.0, 1.0);
            dist(p, [s[0] + t * d[0], s[1] + t * d[1], s[2] + t * d[2]])
        })
        .fold(f64::INFINITY, f64::min)
}

/// Vertices on boundary edges.
fn boundary_vertices(m: &SurfaceMesh) -> Vec<u32> {
    let e = EdgeTable::of(m);
    let mut out: Vec<u32> = (0..e.n_edges())
        .filter(|&i| e.is_boundary(i))
        .flat_map(|i| e.edges[i])
        .collect();
    out.sort_unstable();
    out.dedup();
    out
}

/// A jittered sphere with its top cap (z > 0.5) cut away: an open surface, one boundary loop.
fn open_sphere() -> (SurfaceMesh, Vec<u32>) {
    let mut m = shapes::icosphere(1.0, 4);
    let keep: Vec<[u32; 3]> = m
        .faces
        .iter()
        .copied()
        .filter(|f| f.iter().map(|&v| m.positions[v as usize][2]).sum::<f64>() / 3.0 < 0.5)
        .collect();
    m.markers = vec![0; keep.len()];
    m.faces = keep;
    jitter(&mut m, 0.01, 11);
    // the boundary loop in order
    let e = EdgeTable::of(&m);
    let bedges: Vec<[u32; 2]> = (0..e.n_edges())
        .filter(|&i| e.is_boundary(i))
        .map(|i| e.edges[i])
        .collect();
    let mut order = vec![bedges[0][0]];
    let mut prev = u32::MAX;
    loop {
        let cur = *order.last().unwrap();
        let next = bedges
            .iter()
            .find_map(|&[a, b]| {
                if a == cur && b != prev {
                    Some(b)
                } else if b == cur && a != prev {
                    Some(a)
                } else {
                    None
                }
            })
            .unwrap();
        if next == order[0] {
            break;
        }
        prev = cur;
        order.push(next);
    }
    assert_eq!(order.len(), boundary_vertices(&m).len());
    (m, order)
}

#[test]
fn open_boundary_fixed_does_not_move() {
    for (m, _) in [open_sphere()] {
        let opts = SmoothOptions {
            boundary: BoundaryMode::Fixed,
            ..no_flips()
        };
        let (s, r) = smooth(&m, &opts).unwrap();
        for v in boundary_vertices(&m) {
            assert_eq!(s.positions[v as usize], m.positions[v as usize]);
        }
        assert!(r.fixed_vertices >= boundary_vertices(&m).len());
        assert!(stats(&s).min_deg > stats(&m).min_deg);
    }
    let cone = shapes::open_cone(1.0, 1.0, 16);
    let (s, _) = smooth(
        &cone,
        &SmoothOptions {
            boundary: BoundaryMode::Fixed,
            ..no_flips()
        },
    )
    .unwrap();
    assert_eq!(s.positions[1..], cone.positions[1..]);
}

#[test]
fn open_boundary_slides_along_its_polyline() {
    let (m, order) = open_sphere();
    let loop_points: Vec<Vec3> = order.iter().map(|&v| m.positions[v as usize]).collect();
    let (s, r) = smooth(&m, &no_flips()).unwrap();
    assert_eq!(r.curve_vertices, order.len());
    for &v in &order {
        let p = s.positions[v as usize];
        assert!(distance_to_polygon(p, &loop_points) < 1e-9);
    }
    // boundary length shrinks only a little (corners cut on a jagged loop)
    let len = |mesh: &SurfaceMesh| {
        (0..order.len())
            .map(|i| {
                dist(
                    mesh.positions[order[i] as usize],
                    mesh.positions[order[(i + 1) % order.len()] as usize],
                )
            })
            .sum::<f64>()
    };
    assert!((len(&s) - len(&m)).abs() / len(&m) < 0.02);
    assert!(stats(&s).min_deg > stats(&m).min_deg);

    // an unevenly sampled cone rim: the rim vertices even out along the rim polygon
    let n = 64;
    let mut cone = shapes::open_cone(1.0, 0.5, n);
    let mut rng = Rng(99);
    for i in 0..n as usize {
        let a = (i as f64 + 0.35 * rng.next()) * std::f64::consts::TAU / n as f64;
        cone.positions[1 + i] = [a.cos(), a.sin(), 0.0];
    }
    let rim: Vec<Vec3> = cone.positions[1..].to_vec();
    let (s, r) = smooth(&cone, &no_flips()).unwrap();
    assert_eq!(r.curve_vertices, n as usize);
    let mut slid = 0;
    for (p, q) in s.positions[1..].iter().zip(&rim) {
        assert!(distance_to_polygon(*p, &rim) < 1e-12);
        slid += (p != q) as usize;
    }
    assert!(slid > n as usize / 2, "{slid} rim vertices slid");
    assert!(stats(&s).min_deg > stats(&cone).min_deg + 1.0);
    let perimeter = |pts: &[Vec3]| {
        (0..pts.len()).map(|i| dist(pts[i], pts[(i + 1) % pts.len()])).sum::<f64>()
    };
    let (l0, l1) = (perimeter(&rim), perimeter(&s.positions[1..]));
    assert!((l1 - l0).abs() / l0 < 0.002, "rim {l0} → {l1}");
}

fn marker_boundary_length(m: &SurfaceMesh) -> f64 {
    let e = EdgeTable::of(m);
    (0..e.n_edges())
        .filter(|&i| {
            let fs = e.faces_of(i);
            fs.len() == 2 && m.markers[fs[0] as usize] != m.markers[fs[1] as usize]
        })
        .map(|i| {
            let [a, b] = e.edges[i];
            dist(m.positions[a as usize], m.positions[b as usize])
        })
        .sum()
}

fn marker_counts(m: &SurfaceMesh) -> BTreeMap<i32, usize> {
    let mut c = BTreeMap::new();
    for &k in &m.markers {
        *c.entry(k).or_insert(0) += 1;
    }
    c
}

#[test]
fn marker_boundary_survives_and_keeps_its_length() {
    let mut m = jittered_sphere(4, 0.01);
    m.markers = m
        .faces
        .iter()
        .map(|f| {
            let z = f.iter().map(|&v| m.positions[v as usize][2]).sum::<f64>() / 3.0;
            if z > 0.6 {
                2
            } else {
                1
            }
        })
        .collect();
    m.marker_table.insert(2, "PSD", None);
    let (s, r) = smooth(&m, &SmoothOptions::default()).unwrap();
    assert!(r.curve_vertices > 0);
    let (before, after) = (marker_counts(&m), marker_counts(&s));
    assert_eq!(before.keys().collect::<Vec<_>>(), after.keys().collect::<Vec<_>>());
    assert_eq!(s.marker_table, m.marker_table);
    let (l0, l1) = (marker_boundary_length(&m), marker_boundary_length(&s));
    assert!((l1 - l0).abs() / l0 < 0.02, "marker boundary {l0} → {l1}");
    assert!(stats(&s).min_deg > stats(&m).min_deg);
    // Fixed: the marker boundary does not move at all
    let (f, _) = smooth(
        &m,
        &SmoothOptions {
            boundary: BoundaryMode::Fixed,
            ..no_flips()
        },
    )
    .unwrap();
    assert_eq!(marker_boundary_length(&f), l0);
}

/// The unit cube with every face split into an `n × n` grid of squares, two triangles each,
/// oriented outward.
fn subdivided_cube(n: u32) -> SurfaceMesh {
    let mut p = Vec::new();
    let mut faces = Vec::new();
    let mut index = BTreeMap::new();
    let mut id = |q: [i64; 3], p: &mut Vec<Vec3>| {
        *index.entry(q).or_insert_with(|| {
            p.push([q[0] as f64 / n as f64, q[1] as f64 / n as f64, q[2] as f64 / n as f64]);
            (p.len() - 1) as u32
        })
    };
    let n = n as i64;
    for axis in 0..3 {
        for side in [0, n] {
            for i in 0..n {
                for j in 0..n {
                    let at = |a: i64, b: i64| {
                        let mut q = [0i64; 3];
                        q[axis] = side;
                        q[(axis + 1) % 3] = a;
                        q[(axis + 2) % 3] = b;
                        q
                    };
                    let (q0, q1, q2, q3) = (at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
                    let (a, b, c, d) = (id(q0, &mut p), id(q1, &mut p), id(q2, &mut p), id(q3, &mut p));
                    if side == n {
                        faces.push([a, b, c]);
                        faces.push([a, c, d]);
                    } else {
                        faces.push([a, c, b]);
                        faces.push([a, d, c]);
                    }
                }
            }
        }
    }
    SurfaceMesh::new(p, faces).unwrap()
}

#[test]
fn feature_angle_pins_cube_edges() {
    // its 12 edges are features, its 8 corners fixed
    let mut cube = subdivided_cube(6);
    let on_edge: Vec<bool> = cube
        .positions
        .iter()
        .map(|q| q.iter().filter(|&&c| c == 0.0 || c == 1.0).count() >= 2)
        .collect();
    jitter(&mut cube, 0.0, 1);
    let (s, r) = smooth(
        &cube,
        &SmoothOptions {
            feature_angle_deg: Some(45.0),
            lst_damping: false,
            ..no_flips()
        },
    )
    .unwrap();
    assert!(r.fixed_vertices >= 8);
    for (v, q) in s.positions.iter().enumerate() {
        if on_edge[v] {
            // stays on its cube edge: two coordinates still 0 or 1
            let k = q.iter().filter(|&&c| c.abs() < 1e-12 || (c - 1.0).abs() < 1e-12).count();
            assert!(k >= 2, "vertex {v} left its edge: {q:?}");
        }
    }
}

#[test]
fn vertex_mask_pins_vertices() {
    let m = jittered_sphere(3, 0.02);
    let mask: Vec<bool> = (0..m.n_vertices()).map(|v| v % 2 == 0).collect();
    let opts = SmoothOptions {
        vertex_mask: Some(mask.clone()),
        ..no_flips()
    };
    let (s, _) = smooth(&m, &opts).unwrap();
    for v in 0..m.n_vertices() {
        if !mask[v] {
            assert_eq!(s.positions[v], m.positions[v]);
        }
    }
    let bad = SmoothOptions {
        vertex_mask: Some(vec![true; 3]),
        ..no_flips()
    };
    assert!(smooth(&m, &bad).is_err());
}

#[test]
fn folds_are_never_created() {
    // a violent jitter: the guard must keep every face's orientation
    let m = jittered_sphere(3, 0.08);
    let before_normals: Vec<Vec3> = (0..m.n_faces()).map(|f| tri_normal(&m, f)).collect();
    // without volume preservation one 10-iteration call equals ten 1-iteration calls (with it,
    // each call keeps the volume of its own start)
    let opts = |iterations| SmoothOptions {
        iterations,
        preserve_volume: false,
        ..no_flips()
    };
    let (s, r) = smooth(&m, &opts(10)).unwrap();
    let _ = r;
    let mut reversed = 0;
    let mut s_step = m.clone();
    for _ in 0..10 {
        let prev = s_step.clone();
        s_step = smooth(&prev, &opts(1)).unwrap().0;
        for f in 0..m.n_faces() {
            if dot(tri_normal(&prev, f), tri_normal(&s_step, f)) <= 0.0 {
                reversed += 1;
            }
        }
    }
    assert_eq!(reversed, 0);
    assert_eq!(s.positions, s_step.positions);
    let _ = before_normals;
}

fn tri_normal(m: &SurfaceMesh, f: usize) -> Vec3 {
    let [a, b, c] = m.triangle(f);
    cellmesh_core::geometry::cross(sub(b, a), sub(c, a))
}

#[test]
fn deterministic_across_thread_counts() {
    let mut m = shapes::torus(2.0, 0.6, 60, 30);
    jitter(&mut m, 0.03, 5);
    m.markers = (0..m.n_faces()).map(|f| (f % 7 == 0) as i32).collect();
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| {
                let a = smooth(&m, &SmoothOptions::default()).unwrap().0;
                let b = smooth_normals(
                    &m,
                    &NormalSmoothOptions {
                        iterations: 3,
                        ..Default::default()
                    },
                )
                .unwrap()
                .0;
                (a, b)
            })
    };
    let (a1, b1) = run(1);
    let (a2, b2) = run(2);
    let (a4, b4) = run(4);
    let bits = |m: &SurfaceMesh| {
        m.positions
            .iter()
            .flat_map(|p| p.iter().map(|c| c.to_bits()))
            .collect::<Vec<u64>>()
    };
    assert_eq!(bits(&a1), bits(&a2));
    assert_eq!(bits(&a1), bits(&a4));
    assert_eq!(bits(&b1), bits(&b2));
    assert_eq!(bits(&b1), bits(&b4));
    assert_eq!(a1.faces, a2.faces);
}

#[test]
fn in_place_matches_masked_smoothing() {
    let m = jittered_sphere(4, 0.015);
    let vertices: Vec<u32> = (0..m.n_vertices() as u32).filter(|v| v % 5 == 0).collect();
    let mut local = m.clone();
    let r = smooth_vertices_in_place(&mut local, &vertices, &SmoothOptions::default());
    let mut mask = vec![false; m.n_vertices()];
    for &v in &vertices {
        mask[v as usize] = true;
    }
    let (global, _) = smooth(
        &m,
        &SmoothOptions {
            vertex_mask: Some(mask.clone()),
            // the local clean-up does not preserve volume
            preserve_volume: false,
            ..no_flips()
        },
    )
    .unwrap();
    assert!(r.vertices_moved > 0);
    for v in 0..m.n_vertices() {
        if !mask[v] {
            assert_eq!(local.positions[v], m.positions[v]);
        }
        assert!(dist(local.positions[v], global.positions[v]) < 1e-12);
    }
    assert_eq!(local.faces, m.faces);
}

#[test]
fn normal_smoothing_flattens_bumps_and_keeps_shape() {
    let m = jittered_sphere(4, 0.01);
    let roughness = |s: &SurfaceMesh| {
        // mean angle between neighbouring face normals
        let e = EdgeTable::of(s);
        let mut sum = 0.0;
        let mut n = 0;
        for i in 0..e.n_edges() {
            let fs = e.faces_of(i);
            if fs.len() == 2 {
                let (a, b) = (tri_normal(s, fs[0] as usize), tri_normal(s, fs[1] as usize));
                sum += (dot(a, b) / (norm(a) * norm(b))).clamp(-1.0, 1.0).acos();
                n += 1;
            }
        }
        sum / n as f64
    };
    let (s, r) = smooth_normals(
        &m,
        &NormalSmoothOptions {
            iterations: 5,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(r.iterations, 5);
    assert!(roughness(&s) < 0.7 * roughness(&m), "{} → {}", roughness(&m), roughness(&s));
    let v0 = analyze(&m).unwrap().volume().unwrap();
    let v1 = analyze(&s).unwrap().volume().unwrap();
    assert!(((v1 - v0) / v0).abs() < 0.02);
    let a = analyze(&s).unwrap();
    assert_eq!(a.betti, analyze(&m).unwrap().betti);
    assert!(smooth_normals(&m, &NormalSmoothOptions { k: f64::NAN, ..Default::default() }).is_err());
}

fn data_dir() -> Option<PathBuf> {
    let d = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data");
    if d.is_dir() {
        Some(d)
    } else {
        eprintln!("skipping: {} is absent", d.display());
        None
    }
}

fn check_real(rel: &str) {
    let Some(dir) = data_dir() else { return };
    let path = dir.join(rel);
    if !path.is_file() {
        eprintln!("skipping: {} is absent", path.display());
        return;
    }
    let m = io::read(&path).unwrap();
    let opts = SmoothOptions {
        iterations: 15,
        ..Default::default()
    };
    let t = std::time::Instant::now();
    let (s, r) = smooth(&m, &opts).unwrap();
    let elapsed = t.elapsed();
    let (a0, a1) = (analyze(&m).unwrap(), analyze(&s).unwrap());
    assert_eq!(a0.betti, a1.betti, "{rel}");
    assert_eq!(a0.euler_characteristic, a1.euler_characteristic, "{rel}");
    let (x0, x1) = (self_intersecting_faces(&m).len(), self_intersecting_faces(&s).len());
    assert!(x1 <= x0, "{rel}: self-intersecting faces {x0} → {x1}");
    let (b, a) = (stats(&m), stats(&s));
    eprintln!(
        "{rel}: V={} F={} angles min {:.2}° → {:.2}°, std {:.2}° → {:.2}°, mean {:.2}° → {:.2}°; \
         {r:?}; {elapsed:?}",
        m.n_vertices(),
        m.n_faces(),
        b.min_deg,
        a.min_deg,
        b.std_deg,
        a.std_deg,
        b.mean_deg,
        a.mean_deg
    );
    assert!(a.min_deg > b.min_deg, "{rel}: min angle {} → {}", b.min_deg, a.min_deg);
    if let (Some(v0), Some(v1)) = (a0.volume(), a1.volume()) {
        // preserve_volume is on by default
        assert!(((v1 - v0) / v0).abs() < 1e-4, "{rel}: volume {v0} → {v1}");
        assert!(r.max_volume_change < 1e-4, "{rel}: {r:?}");
    }
}

#[test]
fn real_mushroom_spine() {
    check_real("rangamani_StochasticSpineSimulations/mushroom_PM_idealized.stl");
}

#[test]
fn real_1cid_molecular_surface() {
    check_real("mcellteam_gamer-v1/1CID_molecular_surface.off");
}

#[test]
fn real_fertility() {
    check_real("libigl-tutorial-data/fertility.off");
}

#[test]
fn non_manifold_vertex_stays_and_nothing_breaks() {
    let mut m = shapes::bowtie_tetrahedra();
    jitter(&mut m, 0.01, 17);
    let (s, r) = smooth(&m, &SmoothOptions::default()).unwrap();
    assert_eq!(s.positions[0], m.positions[0], "the shared vertex must not move");
    assert!(r.fixed_vertices >= 1);
    assert!(r.flips_skipped_nonmanifold);
    let (n, _) = smooth_normals(&m, &NormalSmoothOptions::default()).unwrap();
    assert_eq!(n.positions[0], m.positions[0]);
    // empty and unreferenced-vertex meshes
    let empty = SurfaceMesh::default();
    assert_eq!(smooth(&empty, &SmoothOptions::default()).unwrap().0, empty);
    let mut lonely = shapes::icosphere(1.0, 1);
    lonely.positions.push([9.0, 9.0, 9.0]);
    let (s, _) = smooth(&lonely, &SmoothOptions::default()).unwrap();
    assert_eq!(s.positions.last(), Some(&[9.0, 9.0, 9.0]));
}

#[test]
fn invalid_input_is_an_error_not_a_panic() {
    let mut m = shapes::icosphere(1.0, 1);
    m.faces.push([0, 1, 999]);
    m.markers.push(0);
    assert!(smooth(&m, &SmoothOptions::default()).is_err());
    assert!(smooth_normals(&m, &NormalSmoothOptions::default()).is_err());
    let good = shapes::icosphere(1.0, 1);
    let bad_angle = SmoothOptions {
        feature_angle_deg: Some(f64::NAN),
        ..Default::default()
    };
    assert!(smooth(&good, &bad_angle).is_err());
    // the in-place variant ignores what it cannot use
    let mut g = good.clone();
    let r = smooth_vertices_in_place(&mut g, &[5_000, 3, 3], &SmoothOptions::default());
    assert!(r.iterations <= 10);
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(24))]
    /// Any jitter: no face turns over in any single iteration, topology is kept.
    #[test]
    fn no_iteration_reverses_a_face(seed in 0u64..10_000, amount in 0.0f64..0.12) {
        let mut m = shapes::icosphere(1.0, 2);
        jitter(&mut m, amount, seed);
        let betti = analyze(&m).unwrap().betti;
        let mut cur = m.clone();
        for _ in 0..4 {
            let (next, _) = smooth(&cur, &SmoothOptions { iterations: 1, ..no_flips() }).unwrap();
            for f in 0..cur.n_faces() {
                let (a, b) = (tri_normal(&cur, f), tri_normal(&next, f));
                if norm(a) > 0.0 {
                    proptest::prop_assert!(dot(a, b) > 0.0);
                }
            }
            cur = next;
        }
        proptest::prop_assert_eq!(analyze(&cur).unwrap().betti, betti.clone());
        let (n, _) = smooth_normals(&m, &NormalSmoothOptions { iterations: 2, ..Default::default() }).unwrap();
        proptest::prop_assert_eq!(analyze(&n).unwrap().betti, betti);
    }
}

#[test]
fn anisotropic_normal_smoothing_keeps_sharp_edges() {
    let cube = subdivided_cube(6);
    let volume = |m: &SurfaceMesh| analyze(m).unwrap().volume().unwrap();
    let run = |k: f64| {
        smooth_normals(
            &cube,
            &NormalSmoothOptions {
                iterations: 5,
                k,
                // the comparison is of the smoothing's own volume loss; the cube's faces all
                // have 45° angles, which the angle guard would keep from shrinking at all
                preserve_volume: false,
                guard_min_angle: false,
                ..Default::default()
            },
        )
        .unwrap()
        .0
    };
    let (sharp, round) = (run(20.0), run(0.0));
    let loss = |m: &SurfaceMesh| (volume(&cube) - volume(m)).abs() / volume(&cube);
    assert!(loss(&sharp) < 1e-3, "K = 20 lost {}", loss(&sharp));
    assert!(loss(&round) > 10.0 * loss(&sharp), "K = 0 lost {}", loss(&round));
}

#[test]
fn zero_iterations_change_nothing_and_flips_keep_topology() {
    let m = jittered_sphere(2, 0.02);
    let (s, r) = smooth(&m, &SmoothOptions { iterations: 0, ..Default::default() }).unwrap();
    assert_eq!(s, m);
    assert_eq!((r.iterations, r.vertices_moved, r.max_displacement), (0, 0, 0.0));
    let mut torus = shapes::torus(2.0, 0.6, 40, 12);
    jitter(&mut torus, 0.03, 21);
    let before = analyze(&torus).unwrap();
    let (s, r) = smooth(&torus, &SmoothOptions::default()).unwrap();
    let after = analyze(&s).unwrap();
    assert!(r.flips > 0);
    assert_eq!(s.n_faces(), torus.n_faces());
    assert_eq!(after.betti, before.betti);
    assert_eq!(after.betti, Ok([1, 2, 1]));
    assert!(after.is_closed_oriented_manifold());
    assert!(self_intersecting_faces(&s).is_empty());
    assert!(stats(&s).min_deg > stats(&torus).min_deg);
}

// ---------------------------------------------------------------------------------------------
// Volume preservation

fn rel_change(a: &SurfaceMesh, b: &SurfaceMesh) -> f64 {
    let (v0, v1) = (
        analyze(a).unwrap().volume().unwrap(),
        analyze(b).unwrap().volume().unwrap(),
    );
    ((v1 - v0) / v0).abs()
}

#[test]
fn preserve_volume_keeps_a_jittered_sphere_and_still_improves_angles() {
    let m = jittered_sphere(4, 0.015);
    let opts = |preserve_volume| SmoothOptions {
        iterations: 20,
        preserve_volume,
        ..Default::default()
    };
    let (s, r) = smooth(&m, &opts(true)).unwrap();
    let (plain, rp) = smooth(&m, &opts(false)).unwrap();
    let dv = rel_change(&m, &s);
    assert!(dv < 1e-6, "|ΔV|/V = {dv}");
    assert!(r.max_volume_change < 1e-6, "{r:?}");
    assert_eq!(r.closed_components, 1);
    assert_eq!(r.volume_corrections_skipped, 0);
    // the correction is what keeps it: without it the sphere shrinks measurably
    assert!(rel_change(&m, &plain) > 100.0 * dv.max(1e-12), "{}", rel_change(&m, &plain));
    assert!((rp.max_volume_change - rel_change(&m, &plain)).abs() < 1e-9);
    let (b, a, ap) = (stats(&m), stats(&s), stats(&plain));
    assert!(a.min_deg > b.min_deg + 5.0, "min {} → {}", b.min_deg, a.min_deg);
    assert!(a.std_deg < 0.8 * b.std_deg, "std {} → {}", b.std_deg, a.std_deg);
    assert!((a.min_deg - ap.min_deg).abs() < 2.0, "{} vs {}", a.min_deg, ap.min_deg);
    assert_eq!(analyze(&s).unwrap().betti, analyze(&m).unwrap().betti);
    // normal smoothing keeps it as well
    let (n, rn) = smooth_normals(
        &m,
        &NormalSmoothOptions {
            iterations: 3,
            ..Default::default()
        },
    )
    .unwrap();
    assert!(rel_change(&m, &n) < 1e-6, "{rn:?}");
    assert!(rn.max_volume_change < 1e-6);
}

#[test]
fn preserve_volume_on_a_torus_and_a_cube() {
    let mut torus = shapes::torus(2.0, 0.6, 40, 20);
    jitter(&mut torus, 0.03, 3);
    let (s, r) = smooth(
        &torus,
        &SmoothOptions {
            iterations: 20,
            ..Default::default()
        },
    )
    .unwrap();
    assert!(rel_change(&torus, &s) < 1e-6, "{r:?}");
    assert_eq!(analyze(&s).unwrap().betti, analyze(&torus).unwrap().betti);
    assert!(stats(&s).min_deg > stats(&torus).min_deg);
    // cube with its edges as feature curves: only the face interiors take the correction, the
    // edges and corners stay where they are
    let cube = subdivided_cube(6);
    let mut jittered = cube.clone();
    jitter(&mut jittered, 0.01, 9);
    // the unit cube [0, 1]³: a vertex with two coordinates 0 or 1 is on an edge
    let on_edge = |q: &Vec3| q.iter().filter(|&&c| c.abs() < 1e-12 || (c - 1.0).abs() < 1e-12).count() >= 2;
    for (p, q) in jittered.positions.iter_mut().zip(&cube.positions) {
        // jitter the face interiors only
        if on_edge(q) {
            *p = *q;
        }
    }
    let opts = SmoothOptions {
        iterations: 15,
        feature_angle_deg: Some(60.0),
        flips: false,
        ..Default::default()
    };
    let (s, r) = smooth(&jittered, &opts).unwrap();
    assert!(rel_change(&jittered, &s) < 1e-6, "{r:?}");
    let mut n_edge = 0;
    for (v, q) in cube.positions.iter().enumerate() {
        if on_edge(q) {
            // on a cube edge: slides along it at most
            assert!(on_edge(&s.positions[v]), "{v}: {:?} → {:?}", q, s.positions[v]);
            n_edge += 1;
        }
    }
    assert!(n_edge >= 12 * 5 && r.curve_vertices > 0 && r.fixed_vertices >= 8);
}

#[test]
fn preserve_volume_leaves_curves_and_open_components_alone() {
    // an open surface is not corrected at all
    let (m, order) = open_sphere();
    let loop_points: Vec<Vec3> = order.iter().map(|&v| m.positions[v as usize]).collect();
    let (on, r) = smooth(&m, &no_flips()).unwrap();
    let (off, _) = smooth(
        &m,
        &SmoothOptions {
            preserve_volume: false,
            ..no_flips()
        },
    )
    .unwrap();
    assert_eq!(on.positions, off.positions);
    assert_eq!((r.closed_components, r.max_volume_change), (0, 0.0));
    for &v in &order {
        assert!(distance_to_polygon(on.positions[v as usize], &loop_points) < 1e-9);
    }
    // a closed sphere with a marker curve: volume kept, the curve stays on its polyline
    let mut m = jittered_sphere(4, 0.01);
    m.markers = m
        .faces
        .iter()
        .map(|f| (f.iter().map(|&v| m.positions[v as usize][2]).sum::<f64>() / 3.0 > 0.6) as i32)
        .collect();
    let e = EdgeTable::of(&m);
    let curve: Vec<[u32; 2]> = (0..e.n_edges())
        .filter(|&i| {
            let fs = e.faces_of(i);
            m.markers[fs[0] as usize] != m.markers[fs[1] as usize]
        })
        .map(|i| e.edges[i])
        .collect();
    let on_curve = |p: Vec3| {
        curve
            .iter()
            .map(|&[a, b]| distance_to_polygon(p, &[m.positions[a as usize], m.positions[b as usize]]))
            .fold(f64::INFINITY, f64::min)
    };
    let (s, r) = smooth(
        &m,
        &SmoothOptions {
            iterations: 20,
            ..Default::default()
        },
    )
    .unwrap();
    assert!(rel_change(&m, &s) < 1e-6, "{r:?}");
    assert!(r.curve_vertices > 0);
    for v in curve.iter().flat_map(|e| e.iter()) {
        let d = on_curve(s.positions[*v as usize]);
        assert!(d < 1e-9, "curve vertex {v} is {d} off its curve");
    }
    // Fixed boundaries and masked-out vertices do not move either
    let mut mask = vec![true; m.n_vertices()];
    for v in (0..m.n_vertices()).step_by(3) {
        mask[v] = false;
    }
    let (f, r) = smooth(
        &m,
        &SmoothOptions {
            boundary: BoundaryMode::Fixed,
            vertex_mask: Some(mask.clone()),
            ..no_flips()
        },
    )
    .unwrap();
    assert!(rel_change(&m, &f) < 1e-6, "{r:?}");
    for v in curve.iter().flat_map(|e| e.iter()) {
        assert_eq!(f.positions[*v as usize], m.positions[*v as usize]);
    }
    for v in 0..m.n_vertices() {
        if !mask[v] {
            assert_eq!(f.positions[v], m.positions[v]);
        }
    }
}

#[test]
fn preserve_volume_is_deterministic_across_thread_counts() {
    let mut m = shapes::torus(2.0, 0.6, 60, 30);
    jitter(&mut m, 0.03, 5);
    let mut two = shapes::icosphere(0.5, 3);
    jitter(&mut two, 0.01, 8);
    // a second component: a small sphere inside the torus' hole
    let off = m.n_vertices() as u32;
    m.positions.extend_from_slice(&two.positions);
    m.faces.extend(two.faces.iter().map(|f| [f[0] + off, f[1] + off, f[2] + off]));
    m.markers.extend(two.markers.iter());
    let reference = m.clone();
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| {
                let (a, ra) = smooth(&m, &SmoothOptions { iterations: 12, ..Default::default() }).unwrap();
                let (b, _) = smooth_normals(&m, &NormalSmoothOptions { iterations: 3, ..Default::default() }).unwrap();
                let mut c = m.clone();
                for p in &mut c.positions {
                    *p = [p[0] * 0.99, p[1] * 0.99, p[2] * 1.01];
                }
                restore_volumes(&mut c, &reference).unwrap();
                assert_eq!(ra.closed_components, 2);
                (a, b, c)
            })
    };
    let bits = |m: &SurfaceMesh| {
        m.positions
            .iter()
            .flat_map(|p| p.iter().map(|c| c.to_bits()))
            .collect::<Vec<u64>>()
    };
    let (a1, b1, c1) = run(1);
    let (a2, b2, c2) = run(2);
    let (a4, b4, c4) = run(4);
    assert_eq!(bits(&a1), bits(&a2));
    assert_eq!(bits(&a1), bits(&a4));
    assert_eq!(bits(&b1), bits(&b2));
    assert_eq!(bits(&b1), bits(&b4));
    assert_eq!(bits(&c1), bits(&c2));
    assert_eq!(bits(&c1), bits(&c4));
    assert_eq!(a1.faces, a2.faces);
    let v0 = closed_component_volumes(&m);
    for (v, w) in closed_component_volumes(&a1).iter().zip(&v0) {
        assert!(((v - w) / w).abs() < 1e-9);
    }
}

#[test]
fn restore_volumes_matches_components_and_refuses_mismatches() {
    // two separate spheres, one scaled down by 1 %, the other up by 1 %, and listed in the other
    // order: matching is by position and volume, not by order
    let a = shapes::icosphere(1.0, 3);
    let mut b = shapes::icosphere(0.6, 3);
    for p in &mut b.positions {
        p[0] += 3.0;
    }
    let join = |x: &SurfaceMesh, y: &SurfaceMesh| {
        let mut m = x.clone();
        let off = m.n_vertices() as u32;
        m.positions.extend_from_slice(&y.positions);
        m.faces.extend(y.faces.iter().map(|f| [f[0] + off, f[1] + off, f[2] + off]));
        m.markers.extend(y.markers.iter());
        m
    };
    let reference = join(&a, &b);
    let scaled = |m: &SurfaceMesh, s: f64| {
        let mut m = m.clone();
        let c = closed_component_centroid(&m);
        for p in &mut m.positions {
            *p = [c[0] + s * (p[0] - c[0]), c[1] + s * (p[1] - c[1]), c[2] + s * (p[2] - c[2])];
        }
        m
    };
    let mut cur = join(&scaled(&b, 1.01), &scaled(&a, 0.99));
    let r = restore_volumes(&mut cur, &reference).unwrap();
    assert_eq!(r.closed_components, 2);
    assert!(r.max_volume_change_before > 0.02 && r.max_volume_change < 1e-9, "{r:?}");
    let (v, w) = (closed_component_volumes(&cur), closed_component_volumes(&reference));
    assert!(((v[0] - w[1]) / w[1]).abs() < 1e-9 && ((v[1] - w[0]) / w[0]).abs() < 1e-9);
    // explicit targets, in component order
    let mut t = a.clone();
    let r = restore_volumes_to(&mut t, &[4.0]).unwrap();
    assert!(r.max_volume_change < 1e-9 && (closed_component_volumes(&t)[0] - 4.0).abs() < 1e-8);
    // mismatches are errors and leave the mesh alone
    let mut one = a.clone();
    assert!(restore_volumes(&mut one, &reference).is_err());
    assert!(restore_volumes_to(&mut one, &[1.0, 2.0]).is_err());
    assert!(restore_volumes_to(&mut one, &[100.0]).is_err());
    assert!(restore_volumes_to(&mut one, &[-4.0]).is_err());
    assert_eq!(one, a);
    // an open mesh has nothing to restore
    let (mut open, _) = open_sphere();
    let copy = open.clone();
    let r = restore_volumes(&mut open, &copy).unwrap();
    assert_eq!((r.closed_components, r.vertices_moved), (0, 0));
}

fn closed_component_centroid(m: &SurfaceMesh) -> Vec3 {
    let n = m.n_vertices() as f64;
    let s = m.positions.iter().fold([0.0; 3], |a, p| [a[0] + p[0], a[1] + p[1], a[2] + p[2]]);
    [s[0] / n, s[1] / n, s[2] / n]
}

fn check_restore_after_decimation(m: &SurfaceMesh, name: &str) {
    let (mut d, dr) = decimate(
        m,
        &DecimateOptions {
            edge_length_ratio: Some(1.5),
            iterations: 5,
            ..Default::default()
        },
    )
    .unwrap();
    let loss = rel_change(m, &d);
    let x_dec = self_intersecting_faces(&d).len();
    let t = std::time::Instant::now();
    let r = restore_volumes(&mut d, m).unwrap();
    let elapsed = t.elapsed();
    let dv = rel_change(m, &d);
    eprintln!(
        "{name}: decimated {} → {} vertices, |ΔV|/V {loss:.2e} → {dv:.2e}; {r:?}; {elapsed:?}",
        dr.vertices_before, dr.vertices_after
    );
    assert!(dv < 1e-3, "{name}: |ΔV|/V {loss} → {dv}");
    assert_eq!(analyze(&d).unwrap().betti, analyze(m).unwrap().betti, "{name}");
    let x = self_intersecting_faces(&d).len();
    assert!(x <= x_dec.max(self_intersecting_faces(m).len()), "{name}: self-intersections {x_dec} → {x}");
}

#[test]
fn restore_volumes_after_decimation_synthetic() {
    let mut torus = shapes::torus(2.0, 0.6, 60, 30);
    jitter(&mut torus, 0.01, 4);
    check_restore_after_decimation(&torus, "torus");
    check_restore_after_decimation(&jittered_sphere(4, 0.01), "sphere");
}

fn check_real_restore(rel: &str) {
    let Some(dir) = data_dir() else { return };
    let path = dir.join(rel);
    if !path.is_file() {
        eprintln!("skipping: {} is absent", path.display());
        return;
    }
    let m = io::read(&path).unwrap();
    check_restore_after_decimation(&m, rel);
}

#[test]
fn real_mushroom_restore_after_decimation() {
    check_real_restore("rangamani_StochasticSpineSimulations/mushroom_PM_idealized.stl");
}

#[test]
fn real_fertility_restore_after_decimation() {
    check_real_restore("libigl-tutorial-data/fertility.off");
}

fn min_angle_deg(m: &SurfaceMesh) -> f64 {
    stats(m).min_deg
}

#[test]
fn angle_guard_keeps_the_smallest_angle_of_normal_smoothing() {
    // K = 0 rounds the cube's edges, which squeezes its 45° corners; a jittered sphere's
    // smallest angle can only be kept
    let mut sphere = shapes::icosphere(1.0, 3);
    jitter(&mut sphere, 0.02, 11);
    for (name, mesh, k) in [("cube", subdivided_cube(6), 0.0), ("sphere", sphere, 1.0)] {
        let run = |guard: bool, preserve_volume: bool| {
            smooth_normals(
                &mesh,
                &NormalSmoothOptions {
                    iterations: 3,
                    k,
                    preserve_volume,
                    guard_min_angle: guard,
                    ..Default::default()
                },
            )
            .unwrap()
        };
        let before = min_angle_deg(&mesh);
        let (unguarded, r0) = run(false, false);
        let (guarded, r1) = run(true, false);
        assert_eq!(r0.skipped_angle, 0);
        assert!(r1.skipped_angle > 0, "{name}: the guard never acted");
        assert!(
            min_angle_deg(&unguarded) < before - 0.1,
            "{name}: unguarded {before} → {}",
            min_angle_deg(&unguarded)
        );
        assert!(
            min_angle_deg(&guarded) >= before - 1e-6,
            "{name}: guarded {before} → {}",
            min_angle_deg(&guarded)
        );
        if name == "sphere" {
            // (every move on the cube squeezes some 45° angle, so there the guard keeps it all)
            assert!(guarded.positions != mesh.positions, "{name}: nothing moved");
        }
        // with the volume correction the smallest angle may move by second-order amounts only
        let (with_volume, _) = run(true, true);
        assert!(min_angle_deg(&with_volume) >= before - 0.1, "{name}: {}", min_angle_deg(&with_volume));
    }
}

#[test]
fn angle_guard_in_smooth_keeps_the_smallest_angle_and_is_deterministic() {
    let mut mesh = shapes::icosphere(1.0, 3);
    jitter(&mut mesh, 0.03, 5);
    let options = SmoothOptions { preserve_volume: false, ..Default::default() };
    let before = min_angle_deg(&mesh);
    let (out, _) = smooth(&mesh, &options).unwrap();
    assert!(min_angle_deg(&out) >= before - 1e-6);
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| smooth_normals(&mesh, &NormalSmoothOptions { iterations: 3, ..Default::default() }).unwrap())
    };
    let (a, ra) = run(1);
    let (b, rb) = run(2);
    assert_eq!(a.positions, b.positions);
    assert_eq!(ra, rb);
}

/// With a feature angle, flips change which edges are features: a vertex can become a curve
/// vertex that had no curve at the start. It has no original polyline to slide on and stays
/// (this used to index out of range and panic).
#[test]
fn feature_angle_with_flips_new_curve_vertices_stay() {
    let mesh = shapes::jittered_torus(2.0, 0.6, 300, 150, 0.01, 12345);
    let options = SmoothOptions {
        feature_angle_deg: Some(45.0),
        ..Default::default()
    };
    let (out, report) = smooth(&mesh, &options).unwrap();
    assert!(report.flips > 0);
    assert_eq!(out.n_faces(), mesh.n_faces());
    let (a, b) = (analyze(&mesh).unwrap(), analyze(&out).unwrap());
    assert_eq!(a.betti, b.betti);
    assert_eq!(self_intersecting_faces(&out).len(), 0);
}
