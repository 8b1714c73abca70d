//! Tet sliver optimizer: planted slivers are removed, the boundary, the regions and their volumes
//! stay exactly, no tet is ever inverted, and the result does not depend on the thread count.

use std::collections::{BTreeMap, BTreeSet};

use cellmesh_core::algo::tetopt::{
    optimize_tets, positively_oriented, tet_quality, TetOptOptions, TetOptReport,
};
use cellmesh_core::geometry::Vec3;
use cellmesh_core::{shapes, Error, TetMesh};

/// Deterministic pseudo-random numbers in [0, 1).
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn pts(x: &[Vec3], t: &[u32; 4]) -> [Vec3; 4] {
    [
        x[t[0] as usize],
        x[t[1] as usize],
        x[t[2] as usize],
        x[t[3] as usize],
    ]
}

fn volume(x: &[Vec3], t: &[u32; 4]) -> f64 {
    tet_quality(&pts(x, t)).2
}

fn sorted3(mut f: [u32; 3]) -> [u32; 3] {
    f.sort_unstable();
    f
}

/// Faces with one tet (hull) and faces between two regions, sorted.
fn boundary_set(m: &TetMesh) -> BTreeSet<[u32; 3]> {
    let mut faces: BTreeMap<[u32; 3], Vec<i32>> = BTreeMap::new();
    for (t, r) in m.tets.iter().zip(&m.regions) {
        for k in 0..4 {
            let f = sorted3([t[(k + 1) % 4], t[(k + 2) % 4], t[(k + 3) % 4]]);
            faces.entry(f).or_default().push(*r);
        }
    }
    for (f, rs) in &faces {
        assert!(rs.len() <= 2, "face {f:?} shared by {} tets", rs.len());
    }
    faces
        .into_iter()
        .filter(|(_, rs)| rs.len() == 1 || rs[0] != rs[1])
        .map(|(f, _)| f)
        .collect()
}

/// The boundary set as sorted triples of vertex coordinates (bit patterns).
fn boundary_coords(m: &TetMesh) -> BTreeSet<[[u64; 3]; 3]> {
    boundary_set(m)
        .into_iter()
        .map(|f| {
            let mut c = f.map(|v| m.positions[v as usize].map(f64::to_bits));
            c.sort_unstable();
            c
        })
        .collect()
}

fn region_volumes(m: &TetMesh) -> BTreeMap<i32, f64> {
    let mut out = BTreeMap::new();
    for (t, r) in m.tets.iter().zip(&m.regions) {
        *out.entry(*r).or_insert(0.0) += volume(&m.positions, t);
    }
    out
}

fn min_dihedral(m: &TetMesh) -> f64 {
    m.tets
        .iter()
        .map(|t| tet_quality(&pts(&m.positions, t)).0)
        .fold(f64::INFINITY, f64::min)
}

/// An `n³` grid of the unit cube, each cell split into the six Kuhn tets (positively oriented);
/// region 1 for x < 1/2, 2 beyond. Boundary faces: the hull and the interface x = 1/2.
fn kuhn_cube(n: usize) -> TetMesh {
    let id = |i: usize, j: usize, k: usize| (i + (n + 1) * (j + (n + 1) * k)) as u32;
    let h = 1.0 / n as f64;
    let mut positions = Vec::new();
    for k in 0..=n {
        for j in 0..=n {
            for i in 0..=n {
                positions.push([i as f64 * h, j as f64 * h, k as f64 * h]);
            }
        }
    }
    let perms = [
        [0, 1, 2],
        [0, 2, 1],
        [1, 0, 2],
        [1, 2, 0],
        [2, 0, 1],
        [2, 1, 0],
    ];
    let mut tets = Vec::new();
    let mut regions = Vec::new();
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                for p in &perms {
                    let mut c = [i, j, k];
                    let mut t = [id(c[0], c[1], c[2]); 4];
                    for (s, &axis) in p.iter().enumerate() {
                        c[axis] += 1;
                        t[s + 1] = id(c[0], c[1], c[2]);
                    }
                    if volume(&positions, &t) < 0.0 {
                        t.swap(0, 1);
                    }
                    tets.push(t);
                    regions.push(if 2 * i < n { 1 } else { 2 });
                }
            }
        }
    }
    let mut m = TetMesh {
        positions,
        tets,
        regions,
        ..Default::default()
    };
    m.boundary_faces = boundary_set(&m).into_iter().collect();
    m.boundary_markers = vec![1; m.boundary_faces.len()];
    m
}

/// Move free interior vertices (off the hull and the interface) by up to `amount` × spacing in
/// random directions, keeping every tet positive: this plants slivers and flat tets.
fn jitter(m: &mut TetMesh, amount: f64, seed: u64) {
    let fixed: BTreeSet<u32> = m.boundary_faces.iter().flatten().copied().collect();
    let mut star: Vec<Vec<usize>> = vec![Vec::new(); m.positions.len()];
    for (i, t) in m.tets.iter().enumerate() {
        for &v in t {
            star[v as usize].push(i);
        }
    }
    let h = (m.tets.len() as f64 / 6.0).cbrt().recip();
    let mut rng = Lcg(seed);
    for (v, st) in star.iter().enumerate() {
        if fixed.contains(&(v as u32)) {
            continue;
        }
        for _ in 0..20 {
            let d = [rng.next() - 0.5, rng.next() - 0.5, rng.next() - 0.5];
            let old = m.positions[v];
            m.positions[v] = [
                old[0] + 2.0 * amount * h * d[0],
                old[1] + 2.0 * amount * h * d[1],
                old[2] + 2.0 * amount * h * d[2],
            ];
            if st
                .iter()
                .all(|&t| positively_oriented(&pts(&m.positions, &m.tets[t])))
            {
                break;
            }
            m.positions[v] = old;
        }
    }
}

/// Every property the optimizer guarantees, between input `a` and output `b`.
fn assert_guarantees(a: &TetMesh, b: &TetMesh, rep: &TetOptReport) {
    for (i, t) in b.tets.iter().enumerate() {
        assert!(
            positively_oriented(&pts(&b.positions, t)),
            "tet {i} {t:?} is not positive"
        );
    }
    // the boundary (hull and interfaces) is the same set of triangles, at the same places
    assert_eq!(boundary_coords(a), boundary_coords(b));
    assert_eq!(a.boundary_markers, b.boundary_markers);
    assert_eq!(a.boundary_faces.len(), b.boundary_faces.len());
    for (fa, fb) in a.boundary_faces.iter().zip(&b.boundary_faces) {
        for k in 0..3 {
            assert_eq!(a.positions[fa[k] as usize], b.positions[fb[k] as usize]);
        }
    }
    // inserted vertices are appended, collapsed ones dropped
    assert_eq!(
        b.positions.len() + rep.vertex_removals,
        a.positions.len() + rep.steiner_points
    );
    let used: BTreeSet<u32> = b.tets.iter().flatten().copied().collect();
    assert_eq!(used.len(), b.positions.len(), "a vertex is used by no tet");
    // volume per region is kept
    let (va, vb) = (region_volumes(a), region_volumes(b));
    assert_eq!(va.keys().collect::<Vec<_>>(), vb.keys().collect::<Vec<_>>());
    for (r, v) in &va {
        assert!(
            (vb[r] - v).abs() <= 1e-12 * v.abs(),
            "region {r}: volume {} -> {}",
            v,
            vb[r]
        );
    }
    assert_eq!(rep.n_tets_after, b.tets.len());
    assert!((rep.min_dihedral_after - min_dihedral(b)).abs() < 1e-12);
}

#[test]
fn planted_slivers_in_a_two_region_cube_are_removed() {
    let mut m = kuhn_cube(6);
    jitter(&mut m, 0.45, 7);
    let before = min_dihedral(&m);
    assert!(before < 3.0, "the jitter planted no sliver ({before}°)");
    let (out, rep) = optimize_tets(&m, &TetOptOptions::default()).unwrap();
    assert_guarantees(&m, &out, &rep);
    assert!(rep.min_dihedral_after >= 10.0, "{rep:?}");
    assert!(
        rep.fraction_radius_ratio_above_third_after >= 0.99,
        "{rep:?}"
    );
    assert_eq!(rep.n_below_min_dihedral_after, 0);
    // both regions keep their analytic volume 1/2
    for v in region_volumes(&out).values() {
        assert!((v - 0.5).abs() < 1e-12, "{v}");
    }
    assert!(rep.flips23 + rep.flips32 + rep.flips44 + rep.edge_removals > 0);
    assert!(rep.vertex_moves > 0);
}

#[test]
fn result_is_the_same_for_any_thread_count() {
    let mut m = kuhn_cube(5);
    jitter(&mut m, 0.45, 3);
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| optimize_tets(&m, &TetOptOptions::default()).unwrap())
    };
    let (a, ra) = run(1);
    let (b, rb) = run(4);
    assert_eq!(a, b);
    assert_eq!(ra, rb);
}

#[test]
fn a_flat_pair_is_fixed_by_a_two_three_flip() {
    // two flat tets on an equilateral triangle, apexes just above and below its centroid: every
    // vertex and edge is on the hull, so only the 2-3 flip (or a face split) can help
    let s3 = 3.0f64.sqrt();
    let positions = vec![
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.5, 0.5 * s3, 0.0],
        [0.5, s3 / 6.0, 0.06],
        [0.5, s3 / 6.0, -0.06],
    ];
    let m = TetMesh {
        tets: vec![[0, 1, 2, 3], [1, 0, 2, 4]],
        regions: vec![1, 1],
        positions,
        ..Default::default()
    };
    let (out, rep) = optimize_tets(&m, &TetOptOptions::default()).unwrap();
    assert_eq!(rep.flips23, 1, "{rep:?}");
    assert_eq!(out.tets.len(), 3);
    assert!(rep.min_dihedral_after > 1.9 * rep.min_dihedral_before);
    assert_guarantees(&m, &out, &rep);
}

#[test]
fn a_sliver_around_an_edge_is_removed_by_a_three_two_flip() {
    // edge u–v pierces the triangle p0 p1 p2 near its edge p0–p1: the tet (u, v, p0, p1) is a
    // sliver and removing the edge leaves two good tets
    let positions = vec![
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.5, 0.9, 0.0],
        [0.5, 0.03, 0.5],  // u
        [0.5, 0.03, -0.5], // v
    ];
    let (p0, p1, p2, u, v) = (0u32, 1, 2, 3, 4);
    let mut tets = Vec::new();
    for (a, b) in [(p0, p1), (p1, p2), (p2, p0)] {
        let mut t = [u, v, a, b];
        if volume(&positions, &t) < 0.0 {
            t.swap(2, 3);
        }
        tets.push(t);
    }
    let m = TetMesh {
        tets,
        regions: vec![1; 3],
        positions,
        ..Default::default()
    };
    assert!(min_dihedral(&m) < 5.0);
    let (out, rep) = optimize_tets(&m, &TetOptOptions::default()).unwrap();
    assert_eq!(rep.flips32, 1, "{rep:?}");
    assert_eq!(out.tets.len(), 2);
    assert!(rep.min_dihedral_after > 10.0);
    assert_guarantees(&m, &out, &rep);
}

/// An ellipsoid with half-axes 1, 1, `flat`: the cone from its centre to every face of an
/// icosphere. Every tet has three fixed vertices; the only interior vertex is the centre.
fn cone_ball(subdivisions: u32, flat: f64) -> TetMesh {
    let s = shapes::icosphere(1.0, subdivisions);
    let c = s.positions.len() as u32;
    let mut positions: Vec<Vec3> = s
        .positions
        .iter()
        .map(|p| [p[0], p[1], flat * p[2]])
        .collect();
    positions.push([0.0, 0.0, 0.0]);
    let tets: Vec<[u32; 4]> = s
        .faces
        .iter()
        .map(|f| {
            let t = [f[0], f[1], f[2], c];
            if volume(&positions, &t) < 0.0 {
                [f[1], f[0], f[2], c]
            } else {
                t
            }
        })
        .collect();
    TetMesh {
        regions: vec![1; tets.len()],
        boundary_markers: vec![3; s.faces.len()],
        boundary_faces: s.faces.clone(),
        tets,
        positions,
        ..Default::default()
    }
}

#[test]
fn needles_of_a_cone_ball_are_removed_by_edge_removal() {
    let m = cone_ball(1, 0.25);
    let (out, rep) = optimize_tets(&m, &TetOptOptions::default()).unwrap();
    assert_guarantees(&m, &out, &rep);
    assert!(
        rep.fraction_radius_ratio_above_third_before < 0.35,
        "{rep:?}"
    );
    assert!(rep.fraction_radius_ratio_above_third_after > 0.9, "{rep:?}");
    assert!(rep.edge_removals + rep.flips44 > 0, "{rep:?}");
    assert!(rep.min_dihedral_after >= 12.0);
}

/// A bipyramid: the edge between the poles has `m` tets around it.
fn bipyramid(m: usize, height: f64) -> TetMesh {
    let mut positions = vec![[0.0, 0.0, height], [0.0, 0.0, -height]];
    for i in 0..m {
        let a = 2.0 * std::f64::consts::PI * i as f64 / m as f64;
        positions.push([a.cos(), a.sin(), 0.0]);
    }
    let tets: Vec<[u32; 4]> = (0..m)
        .map(|i| {
            let (p, q) = (2 + i as u32, 2 + ((i + 1) % m) as u32);
            let t = [0, 1, p, q];
            if volume(&positions, &t) < 0.0 {
                [0, 1, q, p]
            } else {
                t
            }
        })
        .collect();
    TetMesh {
        regions: vec![1; tets.len()],
        tets,
        positions,
        ..Default::default()
    }
}

fn min_ratio(m: &TetMesh) -> f64 {
    m.tets
        .iter()
        .map(|t| tet_quality(&pts(&m.positions, t)).1)
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn a_vertex_is_inserted_where_no_flip_or_move_helps() {
    // every vertex is on the hull and the one interior edge has 40 tets (beyond edge removal):
    // only a new vertex on it can improve the needle-like wedges
    let m = bipyramid(40, 1.0);
    let (out, rep) = optimize_tets(&m, &TetOptOptions::default()).unwrap();
    assert_guarantees(&m, &out, &rep);
    assert!(rep.edge_splits >= 1, "{rep:?}");
    assert!(min_ratio(&out) > min_ratio(&m));
    let (out2, rep2) = optimize_tets(
        &m,
        &TetOptOptions {
            steiner_points: false,
            ..Default::default()
        },
    )
    .unwrap();
    assert_guarantees(&m, &out2, &rep2);
    assert_eq!(rep2.steiner_points, 0);
    assert_eq!(out2, m);
}

#[test]
fn a_vertex_splitting_a_narrow_wedge_is_removed() {
    // a tet with a 16° dihedral at edge a–b (and larger ones elsewhere), split at an interior
    // point x: the two tets at a–b share the 16° between them, which no position of x can bring
    // to 10° each; collapsing x restores the single tet
    let w = 16f64.to_radians();
    let mut positions = vec![
        [0.0, 0.0, 0.0],
        [0.0, 0.0, 1.0],
        [1.0, 0.0, 0.5],
        [w.cos(), w.sin(), 0.5],
    ];
    let mut k = [0u32, 1, 2, 3];
    if volume(&positions, &k) < 0.0 {
        k.swap(0, 1);
    }
    let whole = TetMesh {
        tets: vec![k],
        regions: vec![4],
        positions: positions.clone(),
        ..Default::default()
    };
    assert!((min_dihedral(&whole) - 16.0).abs() < 1e-9);
    let c = (0..3).map(|i| positions.iter().map(|p| p[i]).sum::<f64>() / 4.0);
    let c: Vec<f64> = c.collect();
    positions.push([c[0], c[1], c[2]]);
    let tets: Vec<[u32; 4]> = (0..4)
        .map(|i| {
            let mut t = k;
            t[i] = 4;
            t
        })
        .collect();
    let m = TetMesh {
        regions: vec![4; 4],
        tets,
        positions,
        ..Default::default()
    };
    assert!(min_dihedral(&m) < 10.0);
    let (out, rep) = optimize_tets(&m, &TetOptOptions::default()).unwrap();
    assert_guarantees(&m, &out, &rep);
    assert_eq!(rep.vertex_removals, 1, "{rep:?}");
    assert_eq!(out.tets.len(), 1);
    assert!((rep.min_dihedral_after - 16.0).abs() < 1e-9);
}

#[test]
fn volume_bounds_are_respected() {
    let mut m = kuhn_cube(4);
    jitter(&mut m, 0.45, 11);
    let vmax = m
        .tets
        .iter()
        .map(|t| volume(&m.positions, t))
        .fold(0.0, f64::max);
    let o = TetOptOptions {
        global_max_volume: Some(vmax),
        max_volume: vec![(2, 0.8 * vmax)],
        ..Default::default()
    };
    let (out, rep) = optimize_tets(&m, &o).unwrap();
    assert_guarantees(&m, &out, &rep);
    let vmax2 = m
        .tets
        .iter()
        .zip(&m.regions)
        .filter(|(_, r)| **r == 2)
        .map(|(t, _)| volume(&m.positions, t))
        .fold(0.0, f64::max);
    for (t, r) in out.tets.iter().zip(&out.regions) {
        let v = volume(&out.positions, t);
        // a change never creates a tet above its bound (tets that were above it may stay)
        let bound = if *r == 2 {
            (0.8 * vmax).max(vmax2)
        } else {
            vmax
        };
        assert!(
            v <= bound * (1.0 + 1e-12),
            "tet {t:?} of region {r}: {v} > {bound}"
        );
    }
}

#[test]
fn a_good_mesh_is_left_alone() {
    let m = kuhn_cube(3);
    let (out, rep) = optimize_tets(&m, &TetOptOptions::default()).unwrap();
    assert_eq!(out, m);
    assert_eq!(rep.passes, 0);
    assert_eq!(rep.n_tets_before, rep.n_tets_after);
}

#[test]
fn bad_input_is_refused_with_the_element() {
    let mut m = kuhn_cube(2);
    m.tets[5].swap(0, 1);
    match optimize_tets(&m, &TetOptOptions::default()) {
        Err(Error::InvalidMesh(msg)) => assert!(msg.contains("tet 5"), "{msg}"),
        other => panic!("{other:?}"),
    }
    let mut m = kuhn_cube(2);
    let t = m.tets[0];
    m.tets.push(t);
    m.regions.push(1);
    assert!(matches!(
        optimize_tets(&m, &TetOptOptions::default()),
        Err(Error::InvalidMesh(_))
    ));
    let m = kuhn_cube(2);
    for o in [
        TetOptOptions {
            min_dihedral_deg: 70.0,
            ..Default::default()
        },
        TetOptOptions {
            max_volume: vec![(1, -1.0)],
            ..Default::default()
        },
    ] {
        assert!(matches!(
            optimize_tets(&m, &o),
            Err(Error::InvalidArgument(_))
        ));
    }
    let mut m = kuhn_cube(2);
    m.positions[3][1] = f64::NAN;
    assert!(matches!(
        optimize_tets(&m, &TetOptOptions::default()),
        Err(Error::InvalidMesh(_))
    ));
}

#[test]
fn a_cap_triangle_in_the_interface_is_met_by_joint_moves() {
    // move an interface vertex c (in the plane x = 1/2, so both regions keep volume 1/2) toward
    // the midpoint of the opposite edge a–b of one of its interface triangles: that triangle gets
    // an angle of about 173° at c, and the tet on each side of it needs its apex within a few
    // times the triangle's height of c while its neighbours keep the tets around that short
    // edge well shaped
    let mut m = kuhn_cube(6);
    let on_plane = |m: &TetMesh, v: u32| m.positions[v as usize][0] == 0.5;
    let interface: Vec<[u32; 3]> = m
        .boundary_faces
        .iter()
        .copied()
        .filter(|f| f.iter().all(|&v| on_plane(&m, v)))
        .collect();
    let c = (0..m.positions.len() as u32)
        .filter(|&v| on_plane(&m, v))
        .min_by(|&u, &v| {
            let d = |w: u32| {
                let p = m.positions[w as usize];
                (p[1] - 0.5).powi(2) + (p[2] - 0.5).powi(2)
            };
            d(u).total_cmp(&d(v)).then(u.cmp(&v))
        })
        .unwrap();
    let mut planted = false;
    for f in interface.iter().filter(|f| f.contains(&c)) {
        let ab: Vec<u32> = f.iter().copied().filter(|&v| v != c).collect();
        let (pa, pb) = (m.positions[ab[0] as usize], m.positions[ab[1] as usize]);
        let old = m.positions[c as usize];
        let mid = [0.5, 0.5 * (pa[1] + pb[1]), 0.5 * (pa[2] + pb[2])];
        m.positions[c as usize] = [
            0.5,
            old[1] + 0.97 * (mid[1] - old[1]),
            old[2] + 0.97 * (mid[2] - old[2]),
        ];
        if m.tets
            .iter()
            .all(|t| positively_oriented(&pts(&m.positions, t)))
        {
            let p = m.positions[c as usize];
            let (u, w) = (
                [pa[0] - p[0], pa[1] - p[1], pa[2] - p[2]],
                [pb[0] - p[0], pb[1] - p[1], pb[2] - p[2]],
            );
            let cos = (u[0] * w[0] + u[1] * w[1] + u[2] * w[2])
                / ((u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt()
                    * (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]).sqrt());
            assert!(cos.acos().to_degrees() > 170.0);
            planted = true;
            break;
        }
        m.positions[c as usize] = old;
    }
    assert!(planted, "no interface triangle at {c} could be made a cap");
    assert!(min_dihedral(&m) < 2.0);
    let (out, rep) = optimize_tets(&m, &TetOptOptions::default()).unwrap();
    assert_guarantees(&m, &out, &rep);
    assert!(rep.min_dihedral_after >= 10.0, "{rep:?}");
    assert_eq!(rep.n_below_min_dihedral_after, 0);
    assert!(rep.joint_moves > 0, "{rep:?}");
    for v in region_volumes(&out).values() {
        assert!((v - 0.5).abs() < 1e-12, "{v}");
    }
}
