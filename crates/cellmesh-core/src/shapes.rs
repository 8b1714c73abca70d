//! Small analytic meshes for tests, examples and benchmarks.
//!
//! Every shape is closed and oriented outward unless its doc says otherwise, so tests can state
//! exact expected counts (V − E + F, boundary edges, Betti numbers).

use std::collections::HashMap;

use crate::mesh::SurfaceMesh;

/// Regular tetrahedron with unit-length edges along the cube diagonals: 4 vertices, 4 faces.
pub fn tetrahedron() -> SurfaceMesh {
    let s = 1.0 / (2.0f64).sqrt() / 2.0;
    let p = vec![[s, s, s], [s, -s, -s], [-s, s, -s], [-s, -s, s]];
    let f = vec![[0, 1, 2], [0, 3, 1], [0, 2, 3], [1, 3, 2]];
    SurfaceMesh::new(p, f).expect("valid by construction")
}

/// Icosphere of radius `radius` centred at the origin after `subdivisions` 1→4 splits:
/// `10·4^k + 2` vertices and `20·4^k` faces.
pub fn icosphere(radius: f64, subdivisions: u32) -> SurfaceMesh {
    let t = (1.0 + 5f64.sqrt()) / 2.0;
    let mut p: Vec<[f64; 3]> = vec![
        [-1.0, t, 0.0],
        [1.0, t, 0.0],
        [-1.0, -t, 0.0],
        [1.0, -t, 0.0],
        [0.0, -1.0, t],
        [0.0, 1.0, t],
        [0.0, -1.0, -t],
        [0.0, 1.0, -t],
        [t, 0.0, -1.0],
        [t, 0.0, 1.0],
        [-t, 0.0, -1.0],
        [-t, 0.0, 1.0],
    ];
    let mut f: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..subdivisions {
        let mut mid: HashMap<(u32, u32), u32> = HashMap::new();
        let mut nf = Vec::with_capacity(f.len() * 4);
        let mut midpoint = |a: u32, b: u32, p: &mut Vec<[f64; 3]>| {
            let key = (a.min(b), a.max(b));
            *mid.entry(key).or_insert_with(|| {
                let (pa, pb) = (p[a as usize], p[b as usize]);
                p.push([
                    (pa[0] + pb[0]) / 2.0,
                    (pa[1] + pb[1]) / 2.0,
                    (pa[2] + pb[2]) / 2.0,
                ]);
                (p.len() - 1) as u32
            })
        };
        for &[a, b, c] in &f {
            let ab = midpoint(a, b, &mut p);
            let bc = midpoint(b, c, &mut p);
            let ca = midpoint(c, a, &mut p);
            nf.extend_from_slice(&[[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        f = nf;
    }
    for q in &mut p {
        let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2]).sqrt();
        for x in q.iter_mut() {
            *x *= radius / n;
        }
    }
    SurfaceMesh::new(p, f).expect("valid by construction")
}

/// Triaxial ellipsoid `x²/a² + y²/b² + z²/c² = 1`: the icosphere of radius 1 after
/// `subdivisions` splits, scaled by `(a, b, c)` (same counts as [`icosphere`]).
pub fn ellipsoid(a: f64, b: f64, c: f64, subdivisions: u32) -> SurfaceMesh {
    let mut m = icosphere(1.0, subdivisions);
    for p in &mut m.positions {
        *p = [p[0] * a, p[1] * b, p[2] * c];
    }
    m
}

/// Torus around the z axis with major radius `major`, minor radius `minor`, sampled on an
/// `n_major × n_minor` grid: genus 1, χ = 0, `n_major·n_minor` vertices, twice as many faces.
pub fn torus(major: f64, minor: f64, n_major: u32, n_minor: u32) -> SurfaceMesh {
    let mut p = Vec::with_capacity((n_major * n_minor) as usize);
    for i in 0..n_major {
        let u = 2.0 * std::f64::consts::PI * i as f64 / n_major as f64;
        for j in 0..n_minor {
            let v = 2.0 * std::f64::consts::PI * j as f64 / n_minor as f64;
            let r = major + minor * v.cos();
            p.push([r * u.cos(), r * u.sin(), minor * v.sin()]);
        }
    }
    let id = |i: u32, j: u32| (i % n_major) * n_minor + (j % n_minor);
    let mut f = Vec::with_capacity((2 * n_major * n_minor) as usize);
    for i in 0..n_major {
        for j in 0..n_minor {
            let (a, b, c, d) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
            f.push([a, b, c]);
            f.push([a, c, d]);
        }
    }
    SurfaceMesh::new(p, f).expect("valid by construction")
}

/// [`torus`] with every coordinate moved by a pseudo-random offset, uniform in
/// `[−amplitude/2, amplitude/2)`, from a fixed linear congruential sequence started at `seed`:
/// the same mesh on every run and platform. The benchmarks' noisy test surface (e.g.
/// `jittered_torus(2.0, 0.6, 1000, 500, 0.002, 12345)`: 500k vertices, 1M faces).
pub fn jittered_torus(
    major: f64,
    minor: f64,
    n_major: u32,
    n_minor: u32,
    amplitude: f64,
    seed: u64,
) -> SurfaceMesh {
    let mut mesh = torus(major, minor, n_major, n_minor);
    let mut state = seed;
    for p in &mut mesh.positions {
        for c in p.iter_mut() {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            *c += amplitude * ((state >> 11) as f64 / (1u64 << 53) as f64 - 0.5);
        }
    }
    mesh
}

/// Open cone (no base): apex at `(0, 0, height)` and a boundary circle of `n` vertices in z = 0.
/// One boundary loop of `n` edges, χ = 1 (a disc).
pub fn open_cone(radius: f64, height: f64, n: u32) -> SurfaceMesh {
    let mut p = vec![[0.0, 0.0, height]];
    for i in 0..n {
        let a = 2.0 * std::f64::consts::PI * i as f64 / n as f64;
        p.push([radius * a.cos(), radius * a.sin(), 0.0]);
    }
    let f = (0..n).map(|i| [0, 1 + i, 1 + (i + 1) % n]).collect();
    SurfaceMesh::new(p, f).expect("valid by construction")
}

/// Flat one-ring: a centre vertex surrounded by `n` triangles in the plane z = 0.
pub fn one_ring(n: u32) -> SurfaceMesh {
    open_cone(1.0, 0.0, n)
}

/// Two tetrahedra sharing exactly one vertex: a non-manifold vertex, every edge manifold.
pub fn bowtie_tetrahedra() -> SurfaceMesh {
    let a = tetrahedron();
    let mut p = a.positions.clone();
    let apex = p[0];
    for q in &a.positions[1..] {
        p.push([
            2.0 * apex[0] - q[0],
            2.0 * apex[1] - q[1],
            2.0 * apex[2] - q[2],
        ]);
    }
    let mut f = a.faces.clone();
    // point reflection reverses orientation: flip the copies back outward
    for t in &a.faces {
        let m = |v: u32| if v == 0 { 0 } else { v + 3 };
        f.push([m(t[0]), m(t[2]), m(t[1])]);
    }
    SurfaceMesh::new(p, f).expect("valid by construction")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn icosphere_counts() {
        for k in 0..4 {
            let m = icosphere(1.0, k);
            assert_eq!(m.n_vertices(), 10 * 4usize.pow(k) + 2);
            assert_eq!(m.n_faces(), 20 * 4usize.pow(k));
        }
    }
}
