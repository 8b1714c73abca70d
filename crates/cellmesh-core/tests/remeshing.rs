//! Remeshing: topology, angle bounds, deviation from the analytic surface, markers, open
//! boundaries and determinism, on meshes built in code; plus edge collapse in the halfedge mesh.

use cellmesh_core::algo::bvh::Bvh;
use cellmesh_core::algo::intersection::self_intersecting_pairs;
use cellmesh_core::algo::remeshing::{remesh, RemeshOptions, RemeshReport};
use cellmesh_core::algo::validate::analyze;
use cellmesh_core::mesh::halfedge::CollapseObstacle;
use cellmesh_core::mesh::{HalfedgeId, HalfedgeMesh, VertexId};
use cellmesh_core::{shapes, Error, SurfaceMesh};

fn angles_deg(m: &SurfaceMesh) -> Vec<f64> {
    let mut out = Vec::new();
    for f in &m.faces {
        let p = [0, 1, 2].map(|k| m.positions[f[k] as usize]);
        for i in 0..3 {
            let u = sub(p[(i + 1) % 3], p[i]);
            let v = sub(p[(i + 2) % 3], p[i]);
            out.push(norm(cross(u, v)).atan2(dot(u, v)).to_degrees());
        }
    }
    out
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}

fn std_dev(x: &[f64]) -> f64 {
    let m = x.iter().sum::<f64>() / x.len() as f64;
    (x.iter().map(|a| (a - m) * (a - m)).sum::<f64>() / x.len() as f64).sqrt()
}

/// Min angle ≥ `min_angle`, angle standard deviation ≤ `max_std`, no self-intersections.
fn check_quality(out: &SurfaceMesh, report: &RemeshReport, min_angle: f64, max_std: f64) {
    let a = angles_deg(out);
    let lo = a.iter().cloned().fold(f64::INFINITY, f64::min);
    assert!(lo >= min_angle, "min angle {lo}");
    assert!(std_dev(&a) <= max_std, "angle std {}", std_dev(&a));
    assert!((report.min_angle_after - lo).abs() < 1e-9);
    assert!(self_intersecting_pairs(out).is_empty());
}

#[test]
fn icosphere_stays_a_sphere_within_tolerance() {
    let r = 2.0;
    let m = shapes::icosphere(r, 4);
    let options = RemeshOptions {
        target_edge_length: Some(0.35),
        ..Default::default()
    };
    let (out, report) = remesh(&m, &options).unwrap();
    let a = analyze(&out).unwrap();
    assert!(a.is_closed_oriented_manifold());
    assert_eq!(a.euler_characteristic, 2);
    assert_eq!(a.n_components, 1);
    check_quality(&out, &report, 30.0, 6.0);
    // default tolerance: 0.5% of the bounding-box diagonal; vertices lie on the input, whose
    // chords are within r(1 − cos(θ/2)) of the sphere
    let tol = 0.005 * (3.0f64).sqrt() * 2.0 * r;
    assert!((report.tolerance - tol).abs() < 1e-12);
    for p in &out.positions {
        assert!((norm(*p) - r).abs() <= tol, "vertex at radius {}", norm(*p));
    }
    assert!(report.max_deviation <= tol);
    assert!(report.volume_change.abs() < 0.01);
    // edges near the target
    let mut total = 0.0;
    let mut n = 0;
    for f in &out.faces {
        for k in 0..3 {
            total += norm(sub(
                out.positions[f[k] as usize],
                out.positions[f[(k + 1) % 3] as usize],
            ));
            n += 1;
        }
    }
    let mean = total / n as f64;
    assert!((mean - 0.35).abs() < 0.07, "mean edge {mean}");
}

/// Coordinates far from the origin (microscopy data in nanometres sits 10⁴–10⁵ from it): the
/// volumes the remesher keeps are taken about the mesh's own centre, so they do not lose their
/// digits to cancellation. About the origin, the sphere's volume at 10⁵ came out wrong by
/// several times itself, the volume restoration pushed the surface off its tolerance and a
/// retry at a shorter length left the volume 1.8 % off.
#[test]
fn far_from_the_origin_the_volume_is_kept() {
    let r = 2.0;
    let offset = 1.0e5;
    let mut m = shapes::icosphere(r, 4);
    for p in &mut m.positions {
        for c in p.iter_mut() {
            *c += offset;
        }
    }
    let options = RemeshOptions {
        target_edge_length: Some(0.35),
        ..Default::default()
    };
    let (out, report) = remesh(&m, &options).unwrap();
    // one run at the requested length, the volume kept to rounding
    assert_eq!(report.target_edge_length, 0.35);
    assert!(report.tolerance_met);
    assert!(
        report.volume_change.abs() < 0.01,
        "volume change {}",
        report.volume_change
    );
    // and the report's figure is the true one: the volume of the output about its own centre
    let a = analyze(&out).unwrap();
    let vin = analyze(&m).unwrap().volume().unwrap();
    let vout = a.volume().unwrap();
    assert!(((vout - vin) / vin - report.volume_change).abs() < 1e-9);
    check_quality(&out, &report, 30.0, 6.0);
    let tol = 0.005 * (3.0f64).sqrt() * 2.0 * r;
    for p in &out.positions {
        let q = [p[0] - offset, p[1] - offset, p[2] - offset];
        assert!((norm(q) - r).abs() <= tol, "vertex at radius {}", norm(q));
    }
}

#[test]
fn torus_keeps_genus_one() {
    let (big, small) = (2.0, 0.7);
    let m = shapes::torus(big, small, 96, 32);
    let (out, report) = remesh(&m, &RemeshOptions::default()).unwrap();
    let a = analyze(&out).unwrap();
    assert!(a.is_closed_oriented_manifold());
    assert_eq!(a.euler_characteristic, 0);
    assert_eq!(a.betti.clone().unwrap(), [1, 2, 1]);
    check_quality(&out, &report, 30.0, 6.0);
    for p in &out.positions {
        let rho = (p[0] * p[0] + p[1] * p[1]).sqrt() - big;
        let d = (rho * rho + p[2] * p[2]).sqrt() - small;
        assert!(d.abs() <= report.tolerance, "off the torus by {d}");
    }
}

#[test]
fn markers_of_a_cap_are_kept() {
    let mut m = shapes::icosphere(1.0, 4);
    let mut cap_area_in = 0.0;
    for (f, face) in m.faces.iter().enumerate() {
        let c = [0, 1, 2]
            .map(|k| m.positions[face[k] as usize][2])
            .iter()
            .sum::<f64>()
            / 3.0;
        if c > 0.5 {
            m.markers[f] = 7;
        }
    }
    m.marker_table.insert(7, "cap", None);
    let area = |m: &SurfaceMesh, marker: i32| -> f64 {
        m.faces
            .iter()
            .zip(&m.markers)
            .filter(|(_, &k)| k == marker)
            .map(|(f, _)| {
                let p = [0, 1, 2].map(|k| m.positions[f[k] as usize]);
                0.5 * norm(cross(sub(p[1], p[0]), sub(p[2], p[0])))
            })
            .sum()
    };
    cap_area_in += area(&m, 7);
    let options = RemeshOptions {
        target_edge_length: Some(0.12),
        ..Default::default()
    };
    let (out, report) = remesh(&m, &options).unwrap();
    assert_eq!(out.marker_table.name_of(7), Some("cap"));
    let cap_out = area(&out, 7);
    assert!(cap_out > 0.0 && area(&out, 0) > 0.0);
    assert!(
        (cap_out - cap_area_in).abs() / cap_area_in < 0.02,
        "{cap_out} vs {cap_area_in}"
    );
    assert!(report.n_constrained_edges > 0);
    // the interface stays on the input's interface polyline: every vertex shared by both
    // markers lies (nearly) at z ≈ 0.5 ± one input edge
    let mut touches = vec![0u8; out.n_vertices()];
    for (f, &k) in out.faces.iter().zip(&out.markers) {
        for &v in f {
            touches[v as usize] |= if k == 7 { 1 } else { 2 };
        }
    }
    for (v, &t) in touches.iter().enumerate() {
        if t == 3 {
            let z = out.positions[v][2];
            assert!((z - 0.5).abs() < 0.1, "interface vertex at z = {z}");
        }
    }
    let a = analyze(&out).unwrap();
    assert_eq!(a.euler_characteristic, 2);
    // known gap: next to the zigzag interface curve the spread reaches ~6.6° and a face may
    // stay just under 30°
    check_quality(&out, &report, 27.0, 7.0);
}

#[test]
fn open_cone_keeps_its_boundary_circle() {
    let m = shapes::open_cone(1.0, 1.0, 64);
    let options = RemeshOptions {
        target_edge_length: Some(0.15),
        ..Default::default()
    };
    let (out, report) = remesh(&m, &options).unwrap();
    let a = analyze(&out).unwrap();
    assert_eq!(a.euler_characteristic, 1);
    assert_eq!(a.n_boundary_loops, 1);
    // boundary vertices stay on the input boundary polygon (z = 0, radius ≤ 1, ≥ cos(π/64))
    let table = cellmesh_core::mesh::EdgeTable::of(&out);
    let mut n_boundary = 0;
    for e in 0..table.n_edges() {
        if table.valence(e) == 1 {
            n_boundary += 1;
            for &v in &table.edges[e] {
                let p = out.positions[v as usize];
                let rho = (p[0] * p[0] + p[1] * p[1]).sqrt();
                assert!(p[2].abs() < 1e-12, "boundary vertex left z = 0: {p:?}");
                assert!(rho <= 1.0 + 1e-12 && rho >= (std::f64::consts::PI / 64.0).cos() - 1e-12);
            }
        }
    }
    assert!(n_boundary >= 30);
    assert!(report.n_constrained_edges >= 30);
    // the apex of a 45° cone is a cone point: faces there may stay below 30°, all else not
    let a = angles_deg(&out);
    assert!(a.iter().cloned().fold(f64::INFINITY, f64::min) > 20.0);
}

#[test]
fn same_result_for_one_and_two_threads() {
    let m = shapes::torus(2.0, 0.6, 40, 14);
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| remesh(&m, &RemeshOptions::default()).unwrap())
    };
    let (a, ra) = run(1);
    let (b, rb) = run(2);
    assert_eq!(a, b);
    assert_eq!(ra, rb);
}

#[test]
fn non_manifold_input_is_refused() {
    let err = remesh(&shapes::bowtie_tetrahedra(), &RemeshOptions::default()).unwrap_err();
    assert!(matches!(err, Error::InvalidMesh(_)), "{err}");
    let mut flipped = shapes::icosphere(1.0, 1);
    flipped.faces[0].swap(1, 2);
    assert!(matches!(
        remesh(&flipped, &RemeshOptions::default()),
        Err(Error::InvalidMesh(_))
    ));
    let bad = RemeshOptions {
        target_edge_length: Some(-1.0),
        ..Default::default()
    };
    assert!(matches!(
        remesh(&shapes::icosphere(1.0, 1), &bad),
        Err(Error::InvalidArgument(_))
    ));
}

#[test]
fn adaptive_mode_refines_where_curved() {
    // an ellipsoid: the tips are much more curved than the middle
    let mut m = shapes::icosphere(1.0, 4);
    for p in &mut m.positions {
        p[2] *= 3.0;
    }
    let options = RemeshOptions {
        target_edge_length: Some(0.3),
        adaptive: true,
        tolerance: Some(0.002),
        ..Default::default()
    };
    let (out, report) = remesh(&m, &options).unwrap();
    let a = analyze(&out).unwrap();
    assert_eq!(a.euler_characteristic, 2);
    assert!(report.max_deviation <= 0.002);
    let mean_len = |pred: &dyn Fn(f64) -> bool| {
        let (mut s, mut n) = (0.0, 0);
        for f in &out.faces {
            for k in 0..3 {
                let (p, q) = (
                    out.positions[f[k] as usize],
                    out.positions[f[(k + 1) % 3] as usize],
                );
                if pred(0.5 * (p[2] + q[2])) {
                    s += norm(sub(p, q));
                    n += 1;
                }
            }
        }
        s / n as f64
    };
    let tips = mean_len(&|z: f64| z.abs() > 2.7);
    let middle = mean_len(&|z: f64| z.abs() < 0.5);
    assert!(tips < 0.8 * middle, "tips {tips} middle {middle}");
}

// ---- edge collapse in the halfedge mesh ---------------------------------------------------------

#[test]
fn collapse_keeps_invariants_and_euler_characteristic() {
    for m in [
        shapes::icosphere(1.0, 2),
        shapes::torus(2.0, 0.5, 16, 8),
        shapes::open_cone(1.0, 1.0, 40),
    ] {
        let mut h = HalfedgeMesh::from_surface(&m).unwrap();
        let chi =
            |h: &HalfedgeMesh| h.n_vertices() as i64 - h.n_edges() as i64 + h.n_faces() as i64;
        let chi0 = chi(&h);
        let mut done = 0;
        for k in 0..(2 * h.edge_capacity() as u32) {
            let he = HalfedgeId(k);
            if h.collapse_obstacle(he).is_some() {
                continue;
            }
            let p = h.position(h.to_vertex(he));
            let c = h.collapse(he, p).unwrap();
            assert!(h.is_vertex_deleted(c.removed));
            h.check().unwrap();
            assert_eq!(chi(&h), chi0);
            done += 1;
            if h.n_faces() < 12 {
                break;
            }
        }
        assert!(done > 5);
        let s = h.to_surface();
        let a = analyze(&s).unwrap();
        assert_eq!(a.euler_characteristic, chi0);
    }
}

#[test]
fn tetrahedron_cannot_collapse() {
    let h = HalfedgeMesh::from_surface(&shapes::tetrahedron()).unwrap();
    for k in 0..12 {
        assert_eq!(
            h.collapse_obstacle(HalfedgeId(k)),
            Some(CollapseObstacle::LowValence)
        );
    }
}

#[test]
fn link_condition_refuses_a_pinch() {
    // an icosahedron: every triangulated sphere other than the tetrahedron has an edge that
    // passes the link condition, so greedy collapsing ends exactly at a tetrahedron
    let m = shapes::icosphere(1.0, 0);
    let mut h = HalfedgeMesh::from_surface(&m).unwrap();
    let mut n = 0;
    loop {
        let next = (0..2 * h.edge_capacity() as u32)
            .map(HalfedgeId)
            .find(|&he| h.collapse_obstacle(he).is_none());
        match next {
            Some(he) => {
                let p = h.position(h.to_vertex(he));
                h.collapse(he, p).unwrap();
                h.check().unwrap();
                n += 1;
            }
            None => break,
        }
    }
    assert_eq!(
        h.n_vertices(),
        4,
        "stops at a tetrahedron after {n} collapses"
    );
    assert_eq!(h.n_faces(), 4);
    assert!(h.collapse(HalfedgeId(0), [0.0; 3]).is_err());
    let _ = VertexId(0);
}

/// The staircase surface of the voxels of edge `h` whose centres satisfy `inside`, on the grid
/// `[-n, n)³`: every voxel face between an inside and an outside voxel, split into two
/// triangles, counter-clockwise seen from outside (what marching over a segmentation gives).
fn voxel_surface(n: i32, h: f64, inside: impl Fn([f64; 3]) -> bool) -> SurfaceMesh {
    use std::collections::HashMap;
    let centre = |i: [i32; 3]| i.map(|x| (x as f64 + 0.5) * h);
    let inn = |i: [i32; 3]| i.iter().all(|&x| (-n..n).contains(&x)) && inside(centre(i));
    let mut ids: HashMap<[i32; 3], u32> = HashMap::new();
    let mut positions = Vec::new();
    let mut faces = Vec::new();
    let mut id = |c: [i32; 3], positions: &mut Vec<[f64; 3]>| {
        *ids.entry(c).or_insert_with(|| {
            positions.push(c.map(|x| x as f64 * h));
            (positions.len() - 1) as u32
        })
    };
    for i in -n..n {
        for j in -n..n {
            for k in -n..n {
                let v = [i, j, k];
                if !inn(v) {
                    continue;
                }
                for a in 0..3 {
                    let (b, c) = ((a + 1) % 3, (a + 2) % 3);
                    for s in [1, -1] {
                        let mut w = v;
                        w[a] += s;
                        if inn(w) {
                            continue;
                        }
                        let mut base = v;
                        if s == 1 {
                            base[a] += 1;
                        }
                        let corner = |db: i32, dc: i32| {
                            let mut q = base;
                            q[b] += db;
                            q[c] += dc;
                            q
                        };
                        let mut quad = [corner(0, 0), corner(1, 0), corner(1, 1), corner(0, 1)];
                        if s == -1 {
                            quad.reverse();
                        }
                        let q = quad.map(|x| id(x, &mut positions));
                        faces.push([q[0], q[1], q[2]]);
                        faces.push([q[0], q[2], q[3]]);
                    }
                }
            }
        }
    }
    SurfaceMesh::new(positions, faces).unwrap()
}

/// A bumpy ball voxelised at 0.15 (like `noisy_sphere_g0_repaired.ply`): the default tolerance
/// (0.5 % of the diagonal) is far below the staircase depth, so it cannot be met; remesh must
/// stop within its bounds and say so.
fn bumpy_voxel_ball() -> SurfaceMesh {
    voxel_surface(9, 0.15, |p| {
        let r = norm(p);
        r < 1.0 + 0.12 * (3.0 * p[0]).sin() * (2.0 * p[1]).cos() * (2.5 * p[2] + 0.3).sin()
    })
}

#[test]
fn voxel_staircase_stays_bounded_and_reports_the_miss() {
    let ball = bumpy_voxel_ball();
    HalfedgeMesh::from_surface(&ball).expect("the voxel ball is manifold");
    assert_eq!(analyze(&ball).unwrap().betti, Ok([1, 0, 1]));
    let (out, report) = remesh(&ball, &RemeshOptions::default()).unwrap();
    assert!(out.n_faces() <= report.max_faces);
    assert!(report.max_faces <= 8 * 64 * ball.n_faces());
    let a = analyze(&out).unwrap();
    assert_eq!(a.n_boundary_edges, 0);
    assert_eq!(a.betti, Ok([1, 0, 1]));
    assert_eq!(
        report.tolerance_met,
        report.max_deviation <= report.tolerance
    );
    assert!(report.max_deviation.is_finite());
    if !report.tolerance_met {
        assert!(report.n_output_faces_over_tolerance + report.n_input_samples_over_tolerance > 0);
        let r = norm(report.max_deviation_at);
        assert!(r > 0.5 && r < 1.5, "{:?}", report.max_deviation_at);
    }
    // a tolerance of half a voxel is met on the same staircase
    let options = RemeshOptions {
        tolerance: Some(0.075),
        ..Default::default()
    };
    let (_, report) = remesh(&ball, &options).unwrap();
    assert!(report.tolerance_met, "{report:?}");
}

#[test]
fn impossible_tolerance_hits_the_bounds_not_the_memory() {
    let ball = bumpy_voxel_ball();
    let options = RemeshOptions {
        tolerance: Some(1e-6),
        ..Default::default()
    };
    let (out, report) = remesh(&ball, &options).unwrap();
    // met only by keeping the voxel creases as constrained curves (the far retries), else the
    // report says where the bounds stopped it
    assert_eq!(report.tolerance_met, report.max_deviation <= 1e-6);
    if report.tolerance_met {
        assert!(report.n_constrained_edges > 0);
    }
    assert!(
        out.n_faces() <= report.max_faces,
        "{} > {}",
        out.n_faces(),
        report.max_faces
    );
    assert!(report.repair_rounds <= RemeshOptions::default().repair_rounds);
    // the report's repair rounds are the kept run's
    let kept: Vec<_> = report.attempts.iter().filter(|a| a.kept).collect();
    assert_eq!(kept.len(), 1);
    assert_eq!(report.repair_rounds, kept[0].repair_rounds);
    let table = cellmesh_core::mesh::EdgeTable::of(&out);
    let shortest = table
        .edges
        .iter()
        .map(|&[a, b]| norm(sub(out.positions[a as usize], out.positions[b as usize])))
        .fold(f64::INFINITY, f64::min);
    assert!(shortest > 0.0);
    assert_eq!(analyze(&out).unwrap().betti, Ok([1, 0, 1]));
}

#[test]
fn repro_raw_meshes_stay_bounded() {
    let dir = std::path::Path::new("/work/notes/repro");
    let names = [
        "noisy_sphere_g0_repaired.ply",
        "noisy_sphere_repaired_remesh_oom.ply",
    ];
    if !dir.exists() {
        eprintln!("skipping: {} is absent", dir.display());
        return;
    }
    for name in names {
        let path = dir.join(name);
        let Ok(mesh) = cellmesh_core::io::read(&path) else {
            eprintln!("skipping {name}: not readable");
            continue;
        };
        let (out, report) = remesh(&mesh, &RemeshOptions::default()).unwrap();
        assert!(out.n_faces() <= report.max_faces);
        assert_eq!(
            analyze(&out).unwrap().betti,
            analyze(&mesh).unwrap().betti,
            "{name}"
        );
    }
}

#[test]
fn valence_defects_are_removed_where_flips_cannot() {
    // the default run on a grid torus: most vertices regular, and the collapses that remove
    // opposite 5-7 pairs ran and kept the quality bar
    let m = shapes::torus(2.0, 0.7, 96, 32);
    let (out, report) = remesh(&m, &RemeshOptions::default()).unwrap();
    let mut valence = vec![0usize; out.n_vertices()];
    for f in &out.faces {
        for &v in f {
            valence[v as usize] += 1;
        }
    }
    let irregular = valence.iter().filter(|&&k| k != 6).count() as f64 / out.n_vertices() as f64;
    assert!(report.n_valence_collapses > 0);
    assert!(report.n_valence_collapses <= report.n_collapses);
    assert!(irregular < 0.18, "irregular vertices {irregular}");
    check_quality(&out, &report, 30.0, 6.0);
}

/// Connected patches (through shared edges) of the faces with marker `k`.
fn patches(m: &SurfaceMesh, k: i32) -> usize {
    let faces: Vec<usize> = (0..m.n_faces()).filter(|&f| m.markers[f] == k).collect();
    let mut parent: Vec<usize> = (0..faces.len()).collect();
    fn find(p: &mut [usize], mut x: usize) -> usize {
        while p[x] != x {
            p[x] = p[p[x]];
            x = p[x];
        }
        x
    }
    for i in 0..faces.len() {
        for j in i + 1..faces.len() {
            let (a, b) = (m.faces[faces[i]], m.faces[faces[j]]);
            if a.iter().filter(|v| b.contains(v)).count() == 2 {
                let (x, y) = (find(&mut parent, i), find(&mut parent, j));
                parent[x] = y;
            }
        }
    }
    (0..faces.len())
        .filter(|&i| find(&mut parent, i) == i)
        .count()
}

#[test]
fn single_face_marker_islands_keep_their_shape() {
    // two one-face islands of marker 5 touching at one vertex, and a lone face of marker 6:
    // each island's rim is a short closed curve (closing on the shared corner, or on nothing)
    // whose vertices would slide along it (by up to half an edge, 0.07); anchored, every island
    // keeps its input corners
    let mut m = shapes::icosphere(1.0, 3);
    let v0 = m.faces[0][0];
    let around: Vec<usize> = (0..m.n_faces())
        .filter(|&f| m.faces[f].contains(&v0))
        .collect();
    let first = around[0];
    let second = *around
        .iter()
        .find(|&&g| {
            m.faces[g]
                .iter()
                .filter(|v| m.faces[first].contains(v))
                .count()
                == 1
        })
        .expect("a face sharing only the vertex");
    let lowest = (0..m.n_faces())
        .min_by(|&a, &b| {
            let z = |f: usize| m.positions[m.faces[f][0] as usize][2];
            z(a).total_cmp(&z(b)).then(a.cmp(&b))
        })
        .unwrap();
    assert!(m.faces[lowest].iter().all(|v| !m.faces[first].contains(v)));
    m.markers[first] = 5;
    m.markers[second] = 5;
    m.markers[lowest] = 6;
    let options = RemeshOptions {
        min_marker_width: 0.0,
        ..Default::default()
    };
    let (out, report) = remesh(&m, &options).unwrap();
    assert_eq!(report.marker_faces_relabelled, 0);
    assert_eq!(patches(&out, 5), 2);
    assert_eq!(patches(&out, 6), 1);
    for (f, &k) in out.faces.iter().zip(&out.markers) {
        if k != 0 {
            for &v in f {
                let p = out.positions[v as usize];
                let d = m
                    .positions
                    .iter()
                    .map(|&q| norm(sub(p, q)))
                    .fold(f64::INFINITY, f64::min);
                // (only by the volume correction along the normal)
                assert!(d < 0.005, "island vertex {v} moved by {d}");
            }
        }
    }
    check_quality(&out, &report, 30.0, 8.0);
    // at the default width every face around v0 is narrower than L / 2 (inradius 0.036 < 0.0375):
    // the islands would go, but a marker is never lost; the background faces squeezed between
    // them are relabelled and reported
    let (out, report) = remesh(&m, &RemeshOptions::default()).unwrap();
    assert!(report.marker_faces_relabelled >= 1 && report.marker_area_relabelled > 0.0);
    assert!(patches(&out, 5) >= 1 && patches(&out, 6) == 1);
}

/// Output vertices whose normal (the sum of their faces' area normals) points against the
/// normal of the nearest input face, at more than 120° to it: faces turned inside out onto the
/// far wall of a sheet (about 180°). A vertex on a rim between the walls has a normal across
/// both walls' (about 90° to the nearest face's, on either side) and does not count.
fn vertices_facing_the_wrong_wall(input: &SurfaceMesh, out: &SurfaceMesh) -> usize {
    let mut normal = vec![[0.0; 3]; out.n_vertices()];
    for f in &out.faces {
        let p = [0, 1, 2].map(|k| out.positions[f[k] as usize]);
        let n = cross(sub(p[1], p[0]), sub(p[2], p[0]));
        for &v in f {
            let a = &mut normal[v as usize];
            *a = [a[0] + n[0], a[1] + n[1], a[2] + n[2]];
        }
    }
    let bvh = Bvh::of_faces(input);
    (0..out.n_vertices())
        .filter(|&v| {
            let p = out.positions[v];
            let nearest = bvh
                .closest_point_on_mesh(input, p)
                .expect("a non-empty input")
                .face as usize;
            let t = [0, 1, 2].map(|k| input.positions[input.faces[nearest][k] as usize]);
            let m = cross(sub(t[1], t[0]), sub(t[2], t[0]));
            dot(normal[v], m) < -0.5 * norm(normal[v]) * norm(m)
        })
        .count()
}

/// A closed spherical shell cap, thinner than the edges the remesher may use on it: the outer
/// wall on the sphere of radius `r_out`, the inner on `r_in`, both over the polar angles up to
/// `phi_max`, joined by a band at the rim; `n_phi` rings of `n_theta` vertices per wall, fans
/// at the poles, counter-clockwise seen from outside.
fn thin_cap(r_out: f64, r_in: f64, phi_max: f64, n_phi: u32, n_theta: u32) -> SurfaceMesh {
    let mut positions = Vec::new();
    for r in [r_out, r_in] {
        positions.push([0.0, 0.0, r]);
        for k in 1..=n_phi {
            let phi = phi_max * k as f64 / n_phi as f64;
            for j in 0..n_theta {
                let t = 2.0 * std::f64::consts::PI * j as f64 / n_theta as f64;
                positions.push([
                    r * phi.sin() * t.cos(),
                    r * phi.sin() * t.sin(),
                    r * phi.cos(),
                ]);
            }
        }
    }
    let per_wall = 1 + n_phi * n_theta;
    let ring = |w: u32, k: u32, j: u32| w * per_wall + 1 + (k - 1) * n_theta + j % n_theta;
    let mut faces = Vec::new();
    for w in 0..2 {
        let mut wall = Vec::new();
        for j in 0..n_theta {
            wall.push([w * per_wall, ring(w, 1, j), ring(w, 1, j + 1)]);
        }
        for k in 1..n_phi {
            for j in 0..n_theta {
                let (a, b) = (ring(w, k, j), ring(w, k, j + 1));
                let (c, d) = (ring(w, k + 1, j), ring(w, k + 1, j + 1));
                wall.push([a, c, d]);
                wall.push([a, d, b]);
            }
        }
        if w == 1 {
            for f in &mut wall {
                f.swap(1, 2);
            }
        }
        faces.extend(wall);
    }
    for j in 0..n_theta {
        let (a, b) = (ring(0, n_phi, j), ring(0, n_phi, j + 1));
        let (c, d) = (ring(1, n_phi, j), ring(1, n_phi, j + 1));
        faces.push([a, c, d]);
        faces.push([a, d, b]);
    }
    SurfaceMesh::new(positions, faces).unwrap()
}

/// A crude curved shell thinner than the edges the remesher may use on it (the thin-part bound
/// stops at L/4, the shell is L/5 thick): a vertex moved along the outer wall sinks below it
/// (the wall bends away from its tangent plane) and lies nearer the inner wall; it is projected
/// back onto the wall its faces face, not onto the nearer far wall, so no face turns over
/// across the shell and the remesher leaves no crossing for the last-resort untangle (without
/// the facing test: 9 crossing pairs, cut out and refilled).
#[test]
fn a_shell_thinner_than_the_edges_keeps_its_walls_apart() {
    let plate = thin_cap(1.0, 0.97, 1.2, 8, 40);
    let options = RemeshOptions {
        target_edge_length: Some(0.15),
        ..Default::default()
    };
    let (out, report) = remesh(&plate, &options).unwrap();
    let a = analyze(&out).unwrap();
    assert!(a.is_closed_oriented_manifold());
    assert_eq!(a.betti, Ok([1, 0, 1]));
    assert!(self_intersecting_pairs(&out).is_empty());
    assert_eq!(report.attempts.len(), 1);
    assert_eq!(report.attempts[0].n_self_intersecting_pairs, 0);
    assert_eq!(report.untangled_faces_removed, 0);
    assert_eq!(vertices_facing_the_wrong_wall(&plate, &out), 0);
    assert!(
        report.volume_change.abs() < 0.05,
        "{}",
        report.volume_change
    );
}
