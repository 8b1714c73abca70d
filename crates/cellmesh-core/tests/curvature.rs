//! Curvature estimation against analytic surfaces: spheres at three refinements, an irregularly
//! sampled torus, a triaxial ellipsoid's four umbilics, discrete Gauss–Bonnet, boundaries and
//! degenerate input (finite values and flags), the sign convention and thread-count determinism.

use std::f64::consts::PI;

use cellmesh_core::algo::curvature::{
    curvature, umbilics, Curvature, CurvatureMethod, CurvatureOptions, CurvatureSign, Neighborhood,
    UmbilicOptions, FLAG_BOUNDARY, FLAG_DEGENERATE, FLAG_FILLED, FLAG_NONMANIFOLD,
    FLAG_UNREFERENCED,
};
use cellmesh_core::geometry::{cross, dot, norm, sub};
use cellmesh_core::mesh::SurfaceMesh;
use cellmesh_core::shapes;

fn opts(method: CurvatureMethod) -> CurvatureOptions {
    CurvatureOptions {
        method,
        ..Default::default()
    }
}

fn all_finite(c: &Curvature) -> bool {
    let s =
        c.k1.iter()
            .chain(&c.k2)
            .chain(&c.mean)
            .chain(&c.gaussian)
            .chain(&c.area)
            .all(|x| x.is_finite());
    let d = c
        .dir1
        .iter()
        .chain(&c.dir2)
        .chain(&c.normal)
        .all(|x| x.iter().all(|y| y.is_finite()));
    s && d
}

fn mean_edge_length(m: &SurfaceMesh) -> f64 {
    let mut t = 0.0;
    for f in &m.faces {
        for i in 0..3 {
            t += norm(sub(
                m.positions[f[i] as usize],
                m.positions[f[(i + 1) % 3] as usize],
            ));
        }
    }
    t / (3 * m.n_faces()) as f64
}

/// Deterministic uniform numbers in [0, 1) (SplitMix64).
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
}

const R_MAJOR: f64 = 3.0;
const R_MINOR: f64 = 1.0;

/// A regular torus grid whose vertices are moved by 1% of the edge length in a random direction
/// and projected back onto the exact torus.
fn irregular_torus() -> SurfaceMesh {
    let mut m = shapes::torus(R_MAJOR, R_MINOR, 120, 40);
    let h = mean_edge_length(&m);
    let mut rng = Rng(7);
    for p in &mut m.positions {
        let d = [rng.next() - 0.5, rng.next() - 0.5, rng.next() - 0.5];
        let l = norm(d).max(1e-9);
        for k in 0..3 {
            p[k] += 0.01 * h * d[k] / l;
        }
        let u = p[1].atan2(p[0]);
        let c = [R_MAJOR * u.cos(), R_MAJOR * u.sin(), 0.0];
        let q = sub(*p, c);
        let lq = norm(q);
        for k in 0..3 {
            p[k] = c[k] + R_MINOR * q[k] / lq;
        }
    }
    m
}

/// Analytic `(k1, k2)` of the torus at `p` (outward normal, convex positive).
fn torus_k(p: [f64; 3]) -> (f64, f64) {
    let rho = (p[0] * p[0] + p[1] * p[1]).sqrt();
    let cos_v = ((rho - R_MAJOR) / R_MINOR).clamp(-1.0, 1.0);
    (1.0 / R_MINOR, cos_v / (R_MAJOR + R_MINOR * cos_v))
}

fn sphere_error(method: CurvatureMethod, r: f64, k: u32) -> f64 {
    let (c, rep) = curvature(&shapes::icosphere(r, k), &opts(method)).unwrap();
    assert!(all_finite(&c));
    assert_eq!(rep.n_filled_vertices, 0);
    c.mean
        .iter()
        .map(|h| (h.abs() - 1.0 / r).abs() * r)
        .sum::<f64>()
        / c.mean.len() as f64
}

#[test]
fn sphere_mean_curvature_converges_for_both_methods() {
    let r = 2.5;
    for method in [CurvatureMethod::Mdsb, CurvatureMethod::Jets] {
        let e: Vec<f64> = (2..=4).map(|k| sphere_error(method, r, k)).collect();
        eprintln!("sphere {method:?}: mean ||H| - 1/r|·r at subdivisions 2, 3, 4 = {e:?}");
        assert!(e[2] < 0.01, "{method:?}: {e:?}");
        assert!(
            e[0] > e[1] && e[1] > e[2],
            "{method:?} not decreasing: {e:?}"
        );
    }
}

#[test]
fn irregular_sphere_jets_converge() {
    // vertices moved by 10% of the edge length and put back on the sphere: the jets' error still
    // falls with refinement (MDSB's pointwise error does not fall on irregular meshes, a known
    // property of the cotangent formula; its integral, Gauss–Bonnet, stays exact)
    let mut errors = Vec::new();
    for k in [3, 4, 5] {
        let mut m = shapes::icosphere(1.0, k);
        let h = mean_edge_length(&m);
        let mut rng = Rng(5);
        for p in &mut m.positions {
            for x in p.iter_mut() {
                *x += 0.1 * h * (2.0 * rng.next() - 1.0);
            }
            let l = norm(*p);
            *p = [p[0] / l, p[1] / l, p[2] / l];
        }
        let (c, _) = curvature(&m, &opts(CurvatureMethod::Jets)).unwrap();
        errors.push(c.mean.iter().map(|x| (x - 1.0).abs()).sum::<f64>() / c.mean.len() as f64);
    }
    assert!(errors[0] > errors[1] && errors[1] > errors[2], "{errors:?}");
    assert!(errors[2] < 0.01, "{errors:?}");
}

#[test]
fn sphere_principal_curvatures_and_frame() {
    let r = 2.0;
    let m = shapes::icosphere(r, 4);
    for method in [CurvatureMethod::Mdsb, CurvatureMethod::Jets] {
        let (c, _) = curvature(&m, &opts(method)).unwrap();
        for v in 0..m.n_vertices() {
            assert!(c.k1[v] >= c.k2[v]);
            assert!(
                (c.k1[v] - 1.0 / r).abs() < 0.03,
                "{method:?} k1 {}",
                c.k1[v]
            );
            assert!(
                (c.k2[v] - 1.0 / r).abs() < 0.03,
                "{method:?} k2 {}",
                c.k2[v]
            );
            assert!((c.gaussian[v] - 1.0 / (r * r)).abs() < 0.03);
            let n = c.normal[v];
            // outward unit normal, orthonormal right-handed frame
            assert!(dot(n, m.positions[v]) / r > 0.999);
            assert!((norm(c.dir1[v]) - 1.0).abs() < 1e-9);
            assert!(dot(c.dir1[v], n).abs() < 1e-9);
            let d2 = cross(n, c.dir1[v]);
            assert!(norm(sub(d2, c.dir2[v])) < 1e-9);
        }
    }
}

#[test]
fn irregular_torus_principal_curvatures_within_tolerance() {
    let m = irregular_torus();
    let kmax = 1.0 / R_MINOR;
    for (method, limit) in [(CurvatureMethod::Jets, 0.03), (CurvatureMethod::Mdsb, 0.05)] {
        let (c, rep) = curvature(&m, &opts(method)).unwrap();
        assert!(all_finite(&c));
        assert_eq!(rep.n_filled_vertices, 0);
        let (mut e1, mut e2) = (0.0, 0.0);
        for v in 0..m.n_vertices() {
            let (a1, a2) = torus_k(m.positions[v]);
            e1 += (c.k1[v] - a1).powi(2);
            e2 += (c.k2[v] - a2).powi(2);
        }
        let n = m.n_vertices() as f64;
        let (rms1, rms2) = ((e1 / n).sqrt() / kmax, (e2 / n).sqrt() / kmax);
        eprintln!("torus {method:?}: RMS k1 error {rms1:.5}, k2 error {rms2:.5} of max curvature");
        assert!(rms1 < limit && rms2 < limit, "{method:?}: {rms1} {rms2}");
    }
}

#[test]
fn torus_principal_directions_follow_the_tube() {
    // k1 = 1/r belongs to the tube's circle: dir1 is orthogonal to the azimuthal direction
    let m = irregular_torus();
    for method in [CurvatureMethod::Jets, CurvatureMethod::Mdsb] {
        let (c, _) = curvature(&m, &opts(method)).unwrap();
        let mut worst: f64 = 0.0;
        for v in 0..m.n_vertices() {
            let p = m.positions[v];
            let azimuth = [-p[1], p[0], 0.0];
            let cosang = dot(c.dir1[v], azimuth).abs() / norm(azimuth);
            worst = worst.max(cosang);
        }
        eprintln!("torus {method:?}: worst |cos(dir1, azimuth)| = {worst:.4}");
        assert!(
            worst < 0.1,
            "{method:?}: dir1 off the tube circle by cos {worst}"
        );
    }
}

#[test]
fn gauss_bonnet_holds_exactly_for_mdsb() {
    let cases = [
        (shapes::icosphere(1.3, 3), 2),
        (shapes::torus(2.0, 0.7, 40, 16), 0),
        (irregular_torus(), 0),
        (shapes::ellipsoid(3.0, 2.0, 1.0, 3), 2),
    ];
    for (m, chi) in cases {
        let (c, rep) = curvature(&m, &opts(CurvatureMethod::Mdsb)).unwrap();
        let total: f64 = (0..m.n_vertices()).map(|v| c.gaussian[v] * c.area[v]).sum();
        assert!(
            (total - 2.0 * PI * chi as f64).abs() < 1e-6,
            "{total} vs χ = {chi}"
        );
        assert!((rep.total_gaussian_curvature - total).abs() < 1e-9);
        assert_eq!(rep.euler_characteristic, chi);
        let area: f64 = c.area.iter().sum();
        let faces: f64 = (0..m.n_faces())
            .map(|f| {
                let t = m.triangle(f);
                0.5 * norm(cross(sub(t[1], t[0]), sub(t[2], t[0])))
            })
            .sum();
        assert!(
            (area - faces).abs() < 1e-9 * faces,
            "mixed areas sum to the area"
        );
    }
}

#[test]
fn ellipsoid_umbilics_are_the_four_analytic_ones() {
    let (a, b, c) = (3.0, 2.0, 1.0);
    let m = shapes::ellipsoid(a, b, c, 5);
    let h = mean_edge_length(&m);
    let x = a * ((a * a - b * b) / (a * a - c * c)).sqrt();
    let z = c * ((b * b - c * c) / (a * a - c * c)).sqrt();
    let exact = [[x, 0.0, z], [x, 0.0, -z], [-x, 0.0, z], [-x, 0.0, -z]];
    let found = umbilics(&m, &UmbilicOptions::default()).unwrap();
    eprintln!("umbilics: {found:?}");
    assert_eq!(found.len(), 4, "{found:?}");
    for e in exact {
        let d = found
            .iter()
            .map(|u| norm(sub(u.position, e)))
            .fold(f64::INFINITY, f64::min);
        eprintln!("umbilic {e:?}: nearest found at {:.3} edge lengths", d / h);
        assert!(
            d < 2.0 * h,
            "umbilic {e:?}: nearest found {d} > 2 edges ({h})"
        );
        assert!(found.iter().all(|u| (u.index - 0.5).abs() < 0.1));
    }
}

#[test]
fn umbilics_of_a_rotated_jittered_ellipsoid() {
    // vertices moved by 5% of the edge length, put back on the ellipsoid, then rotated
    let (a, b, c) = (3.0, 2.0, 1.0);
    let mut m = shapes::ellipsoid(a, b, c, 5);
    let h = mean_edge_length(&m);
    let mut rng = Rng(11);
    let (ca, sa, cb, sb) = (0.6f64.cos(), 0.6f64.sin(), 1.1f64.cos(), 1.1f64.sin());
    let rotate = |p: [f64; 3]| {
        let q = [ca * p[0] - sa * p[1], sa * p[0] + ca * p[1], p[2]];
        [q[0], cb * q[1] - sb * q[2], sb * q[1] + cb * q[2]]
    };
    for p in &mut m.positions {
        for x in p.iter_mut() {
            *x += 0.05 * h * (2.0 * rng.next() - 1.0);
        }
        let s = ((p[0] / a).powi(2) + (p[1] / b).powi(2) + (p[2] / c).powi(2)).sqrt();
        *p = rotate([p[0] / s, p[1] / s, p[2] / s]);
    }
    let x = a * ((a * a - b * b) / (a * a - c * c)).sqrt();
    let z = c * ((b * b - c * c) / (a * a - c * c)).sqrt();
    let found = umbilics(&m, &UmbilicOptions::default()).unwrap();
    assert_eq!(found.len(), 4, "{found:?}");
    for e in [[x, 0.0, z], [x, 0.0, -z], [-x, 0.0, z], [-x, 0.0, -z]] {
        let e = rotate(e);
        let d = found
            .iter()
            .map(|u| norm(sub(u.position, e)))
            .fold(f64::INFINITY, f64::min);
        assert!(
            d < 2.0 * h,
            "umbilic {e:?}: nearest found at {} edges",
            d / h
        );
    }
}

#[test]
fn sphere_has_no_isolated_umbilics() {
    // every point of a sphere is umbilic: nothing is isolated, nothing is reported
    for k in [3, 4] {
        let m = shapes::icosphere(1.0, k);
        let found = umbilics(&m, &UmbilicOptions::default()).unwrap();
        assert!(found.is_empty(), "{found:?}");
    }
}

#[test]
fn torus_has_no_umbilics() {
    // k1 − k2 ≥ 1/r − 1/(R − r) > 0 everywhere on this torus
    let found = umbilics(&irregular_torus(), &UmbilicOptions::default()).unwrap();
    assert!(found.is_empty(), "{found:?}");
}

#[test]
fn sign_convention_negates_and_swaps() {
    let m = irregular_torus();
    for method in [CurvatureMethod::Mdsb, CurvatureMethod::Jets] {
        let (p, _) = curvature(&m, &opts(method)).unwrap();
        let (q, rep) = curvature(
            &m,
            &CurvatureOptions {
                method,
                sign: CurvatureSign::ConvexNegative,
                ..Default::default()
            },
        )
        .unwrap();
        assert_eq!(rep.sign, CurvatureSign::ConvexNegative);
        for v in 0..m.n_vertices() {
            assert_eq!(q.k1[v], -p.k2[v]);
            assert_eq!(q.k2[v], -p.k1[v]);
            assert_eq!(q.mean[v], -p.mean[v]);
            assert_eq!(q.gaussian[v], p.gaussian[v]);
            assert!(q.k1[v] >= q.k2[v]);
            // dir1 is now the old dir2 (up to the line's sign)
            assert!(dot(q.dir1[v], p.dir2[v]).abs() > 1.0 - 1e-9);
        }
    }
}

#[test]
fn open_disc_boundary_is_flagged_and_flat_is_zero() {
    // a flat grid: zero curvature everywhere, boundary vertices flagged
    let n = 12;
    let mut p = Vec::new();
    for i in 0..=n {
        for j in 0..=n {
            p.push([i as f64 * 0.1, j as f64 * 0.1 + 0.03 * (i % 2) as f64, 0.0]);
        }
    }
    let id = |i: u32, j: u32| i * (n + 1) + j;
    let mut f = Vec::new();
    for i in 0..n {
        for j in 0..n {
            f.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            f.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    let m = SurfaceMesh::new(p, f).unwrap();
    for method in [CurvatureMethod::Mdsb, CurvatureMethod::Jets] {
        let (c, rep) = curvature(&m, &opts(method)).unwrap();
        assert!(all_finite(&c));
        assert_eq!(rep.n_boundary_vertices, 4 * n as usize);
        for v in 0..m.n_vertices() {
            assert!(
                c.mean[v].abs() < 1e-9 && c.gaussian[v].abs() < 1e-9,
                "{method:?} {v}"
            );
            let (i, j) = (v as u32 / (n + 1), v as u32 % (n + 1));
            let on_boundary = i == 0 || j == 0 || i == n || j == n;
            assert_eq!(c.flags[v] & FLAG_BOUNDARY != 0, on_boundary);
        }
    }
}

#[test]
fn hemisphere_boundary_values_are_sensible() {
    // the upper half of an icosphere: boundary vertices get one-sided jet estimates near 1/r
    let s = shapes::icosphere(1.0, 4);
    let keep: Vec<[u32; 3]> = s
        .faces
        .iter()
        .copied()
        .filter(|f| f.iter().all(|&v| s.positions[v as usize][2] > -1e-9))
        .collect();
    let m = SurfaceMesh::new(s.positions.clone(), keep).unwrap();
    let (c, rep) = curvature(&m, &opts(CurvatureMethod::Mdsb)).unwrap();
    assert!(rep.n_boundary_vertices > 0);
    assert!(all_finite(&c));
    for v in 0..m.n_vertices() {
        if c.flags[v] & FLAG_UNREFERENCED != 0 {
            assert_eq!(c.mean[v], 0.0);
            continue;
        }
        assert!((c.mean[v] - 1.0).abs() < 0.1, "vertex {v}: {}", c.mean[v]);
    }
}

#[test]
fn degenerate_and_nonmanifold_input_gives_flags_and_finite_values() {
    // a sphere with an unused vertex, a zero-area face glued on, and a bow-tie elsewhere
    let mut m = shapes::icosphere(1.0, 2);
    let n0 = m.n_vertices() as u32;
    m.positions.push([5.0, 5.0, 5.0]); // unreferenced
    let (a, b) = (m.faces[0][0], m.faces[0][1]);
    let pa = m.positions[a as usize];
    let pb = m.positions[b as usize];
    m.positions.push([
        (pa[0] + pb[0]) / 2.0,
        (pa[1] + pb[1]) / 2.0,
        (pa[2] + pb[2]) / 2.0,
    ]);
    m.faces.push([a, b, n0 + 1]); // zero area, a non-manifold edge a–b
    m.markers.push(0);
    let bow = shapes::bowtie_tetrahedra();
    let off = m.n_vertices() as u32;
    m.positions
        .extend(bow.positions.iter().map(|p| [p[0] + 10.0, p[1], p[2]]));
    m.faces.extend(
        bow.faces
            .iter()
            .map(|f| [f[0] + off, f[1] + off, f[2] + off]),
    );
    m.markers.extend(std::iter::repeat(0).take(bow.n_faces()));
    for method in [CurvatureMethod::Mdsb, CurvatureMethod::Jets] {
        let (c, rep) = curvature(&m, &opts(method)).unwrap();
        assert!(all_finite(&c), "{method:?}");
        assert_eq!(c.flags[n0 as usize], FLAG_UNREFERENCED | FLAG_FILLED);
        assert_eq!(c.mean[n0 as usize], 0.0);
        assert!(c.flags[(n0 + 1) as usize] & FLAG_DEGENERATE != 0);
        assert!(c.flags[a as usize] & (FLAG_NONMANIFOLD | FLAG_DEGENERATE) != 0);
        assert!(
            c.flags[off as usize] & FLAG_NONMANIFOLD != 0,
            "bow-tie apex"
        );
        assert!(rep.n_filled_vertices >= 4);
        // filled values are neighbour averages: near the sphere's 1 for the glued face's corners
        assert!((c.mean[a as usize] - 1.0).abs() < 0.2);
    }
}

#[test]
fn smoothing_reduces_noise_and_keeps_finite() {
    let mut m = shapes::icosphere(1.0, 4);
    let mut rng = Rng(3);
    for p in &mut m.positions {
        let s = 1.0 + 0.004 * (rng.next() - 0.5);
        *p = [p[0] * s, p[1] * s, p[2] * s];
    }
    let spread = |it: u32| {
        let (c, _) = curvature(
            &m,
            &CurvatureOptions {
                smoothing_iterations: it,
                ..Default::default()
            },
        )
        .unwrap();
        assert!(all_finite(&c));
        let mu = c.mean.iter().sum::<f64>() / c.mean.len() as f64;
        (c.mean.iter().map(|h| (h - mu).powi(2)).sum::<f64>() / c.mean.len() as f64).sqrt()
    };
    let (s0, s3) = (spread(0), spread(3));
    assert!(s3 < 0.5 * s0, "{s0} -> {s3}");
}

#[test]
fn jets_of_degree_3_and_4_and_radius_neighbourhoods_work() {
    let m = shapes::icosphere(1.0, 4);
    let h = mean_edge_length(&m);
    for (degree, hood) in [
        (3, Neighborhood::Rings(2)),
        (4, Neighborhood::Rings(3)),
        (2, Neighborhood::Radius(2.5 * h)),
    ] {
        let (c, rep) = curvature(
            &m,
            &CurvatureOptions {
                method: CurvatureMethod::Jets,
                degree,
                neighborhood: hood,
                ..Default::default()
            },
        )
        .unwrap();
        assert_eq!(rep.n_filled_vertices, 0);
        let err = c.mean.iter().map(|x| (x - 1.0).abs()).fold(0.0, f64::max);
        assert!(err < 0.01, "degree {degree} {hood:?}: {err}");
    }
}

#[test]
fn covariant_under_rotation_and_scaling() {
    // curvatures scale as 1/s (Gaussian 1/s²), directions and normals rotate with the mesh
    let m = irregular_torus();
    let s = 3.7;
    let (ca, sa) = (0.8f64.cos(), 0.8f64.sin());
    let rot = |p: [f64; 3]| [ca * p[0] - sa * p[2], p[1], sa * p[0] + ca * p[2]];
    let mut q = m.clone();
    for p in &mut q.positions {
        let r = rot(*p);
        *p = [s * r[0], s * r[1], s * r[2]];
    }
    for method in [CurvatureMethod::Mdsb, CurvatureMethod::Jets] {
        let (a, _) = curvature(&m, &opts(method)).unwrap();
        let (b, _) = curvature(&q, &opts(method)).unwrap();
        for v in 0..m.n_vertices() {
            assert!((b.k1[v] * s - a.k1[v]).abs() < 1e-8 * (1.0 + a.k1[v].abs()));
            assert!((b.k2[v] * s - a.k2[v]).abs() < 1e-8 * (1.0 + a.k2[v].abs()));
            assert!((b.gaussian[v] * s * s - a.gaussian[v]).abs() < 1e-8);
            assert!(norm(sub(b.normal[v], rot(a.normal[v]))) < 1e-8);
            assert!(dot(b.dir1[v], rot(a.dir1[v])).abs() > 1.0 - 1e-6);
        }
    }
}

#[test]
fn deterministic_for_any_thread_count() {
    let m = irregular_torus();
    let run = |threads: usize, method| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| curvature(&m, &opts(method)).unwrap().0)
    };
    for method in [CurvatureMethod::Mdsb, CurvatureMethod::Jets] {
        assert_eq!(run(1, method), run(3, method));
    }
}

#[test]
fn bad_options_are_errors_not_panics() {
    let m = shapes::icosphere(1.0, 1);
    for o in [
        CurvatureOptions {
            degree: 5,
            ..Default::default()
        },
        CurvatureOptions {
            degree: 1,
            ..Default::default()
        },
        CurvatureOptions {
            neighborhood: Neighborhood::Rings(0),
            ..Default::default()
        },
        CurvatureOptions {
            neighborhood: Neighborhood::Radius(-1.0),
            ..Default::default()
        },
    ] {
        assert!(curvature(&m, &o).is_err());
    }
    let mut bad = m.clone();
    bad.positions[0][1] = f64::NAN;
    assert!(curvature(&bad, &CurvatureOptions::default()).is_err());
    let empty = SurfaceMesh::default();
    let (c, _) = curvature(&empty, &CurvatureOptions::default()).unwrap();
    assert!(c.k1.is_empty());
}
