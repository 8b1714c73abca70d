//! Element quality metrics: triangle angles and radius ratios, edge lengths, tet radius ratios,
//! dihedral angles and volumes.
//!
//! # Conventions
//! Angles are in radians in the per-element arrays and in degrees in [`AngleStats`]. A metric that
//! is undefined for an element (a triangle with a repeated vertex, coincident corners) is NaN in the
//! per-element arrays and left out of the statistics, which count how many were left out.
//!
//! # References
//! Radius ratios: triangle `2r/R`, tetrahedron `3r/R`, both 1 for the regular element and 0 for a
//! degenerate one (Shewchuk, "What is a good linear finite element?", 2002).

use rayon::prelude::*;

use crate::geometry::{cross, dist, dot, norm, sub, triangle_area, Vec3};
use crate::mesh::{EdgeTable, SurfaceMesh, TetMesh};

/// The three interior angles (radians) of every face, at corners 0, 1, 2.
pub fn face_angles(mesh: &SurfaceMesh) -> Vec<[f64; 3]> {
    mesh.faces
        .par_iter()
        .map(|f| {
            if f[0] == f[1] || f[1] == f[2] || f[0] == f[2] {
                return [f64::NAN; 3];
            }
            let p = [
                mesh.positions[f[0] as usize],
                mesh.positions[f[1] as usize],
                mesh.positions[f[2] as usize],
            ];
            let mut out = [0.0; 3];
            for i in 0..3 {
                out[i] = angle_between(sub(p[(i + 1) % 3], p[i]), sub(p[(i + 2) % 3], p[i]));
            }
            out
        })
        .collect()
}

/// Angle between two vectors in radians, NaN if either is zero. Uses `atan2(|u×v|, u·v)`, which is
/// accurate for angles near 0 and π, unlike `acos`.
#[inline]
pub fn angle_between(u: Vec3, v: Vec3) -> f64 {
    let c = norm(cross(u, v));
    let d = dot(u, v);
    if c == 0.0 && d == 0.0 {
        return f64::NAN;
    }
    c.atan2(d)
}

/// Radius ratio `2r/R` of every face (1 for equilateral, 0 for degenerate; NaN for a face with a
/// repeated vertex id or coincident corners).
pub fn face_radius_ratios(mesh: &SurfaceMesh) -> Vec<f64> {
    mesh.faces
        .par_iter()
        .map(|f| {
            if f[0] == f[1] || f[1] == f[2] || f[0] == f[2] {
                return f64::NAN;
            }
            let [a, b, c] = [
                mesh.positions[f[0] as usize],
                mesh.positions[f[1] as usize],
                mesh.positions[f[2] as usize],
            ];
            triangle_radius_ratio(a, b, c)
        })
        .collect()
}

/// `2r/R = 16·A² / ((l₀+l₁+l₂)·l₀·l₁·l₂)` of one triangle.
#[inline]
pub fn triangle_radius_ratio(a: Vec3, b: Vec3, c: Vec3) -> f64 {
    let (l0, l1, l2) = (dist(a, b), dist(b, c), dist(c, a));
    let denom = (l0 + l1 + l2) * l0 * l1 * l2;
    if denom == 0.0 {
        return f64::NAN;
    }
    let area = triangle_area(a, b, c);
    (16.0 * area * area / denom).min(1.0)
}

/// Summary of a set of angles, in degrees.
#[derive(Debug, Clone, PartialEq)]
pub struct AngleStats {
    pub min_deg: f64,
    pub max_deg: f64,
    pub mean_deg: f64,
    /// Population standard deviation.
    pub std_deg: f64,
    /// Counts in bins of `180 / histogram.len()` degrees from 0 to 180.
    pub histogram: Vec<u64>,
    /// Angles that were undefined (NaN) and left out.
    pub n_undefined: usize,
}

/// Statistics of all face angles with `n_bins` histogram bins over 0–180°.
pub fn angle_stats(angles: &[[f64; 3]], n_bins: usize) -> AngleStats {
    let n_bins = n_bins.max(1);
    let mut hist = vec![0u64; n_bins];
    let (mut lo, mut hi, mut sum, mut sum2, mut n, mut bad) =
        (f64::INFINITY, f64::NEG_INFINITY, 0.0, 0.0, 0usize, 0usize);
    for a in angles.iter().flatten() {
        if !a.is_finite() {
            bad += 1;
            continue;
        }
        let d = a.to_degrees();
        lo = lo.min(d);
        hi = hi.max(d);
        sum += d;
        sum2 += d * d;
        n += 1;
        let bin = ((d / 180.0 * n_bins as f64) as usize).min(n_bins - 1);
        hist[bin] += 1;
    }
    if n == 0 {
        return AngleStats {
            min_deg: f64::NAN,
            max_deg: f64::NAN,
            mean_deg: f64::NAN,
            std_deg: f64::NAN,
            histogram: hist,
            n_undefined: bad,
        };
    }
    let mean = sum / n as f64;
    let var = (sum2 / n as f64 - mean * mean).max(0.0);
    AngleStats {
        min_deg: lo,
        max_deg: hi,
        mean_deg: mean,
        std_deg: var.sqrt(),
        histogram: hist,
        n_undefined: bad,
    }
}

/// Minimum, maximum, mean and population standard deviation of finite values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Summary {
    pub min: f64,
    pub max: f64,
    pub mean: f64,
    pub std: f64,
    pub count: usize,
}

/// Summarise the finite values of `values` (NaN everywhere when there are none).
pub fn summarize(values: &[f64]) -> Summary {
    let (mut lo, mut hi, mut sum, mut n) = (f64::INFINITY, f64::NEG_INFINITY, 0.0, 0usize);
    for &x in values.iter().filter(|x| x.is_finite()) {
        lo = lo.min(x);
        hi = hi.max(x);
        sum += x;
        n += 1;
    }
    if n == 0 {
        return Summary {
            min: f64::NAN,
            max: f64::NAN,
            mean: f64::NAN,
            std: f64::NAN,
            count: 0,
        };
    }
    let mean = sum / n as f64;
    let var = values
        .iter()
        .filter(|x| x.is_finite())
        .map(|x| (x - mean) * (x - mean))
        .sum::<f64>()
        / n as f64;
    Summary {
        min: lo,
        max: hi,
        mean,
        std: var.sqrt(),
        count: n,
    }
}

/// Length of every unique edge, in the order of [`EdgeTable::edges`].
pub fn edge_lengths(mesh: &SurfaceMesh, edges: &EdgeTable) -> Vec<f64> {
    edges
        .edges
        .par_iter()
        .map(|&[a, b]| dist(mesh.positions[a as usize], mesh.positions[b as usize]))
        .collect()
}

/// Area of every face.
pub fn face_areas(mesh: &SurfaceMesh) -> Vec<f64> {
    mesh.faces
        .par_iter()
        .map(|f| {
            triangle_area(
                mesh.positions[f[0] as usize],
                mesh.positions[f[1] as usize],
                mesh.positions[f[2] as usize],
            )
        })
        .collect()
}

/// Signed volume of every tet (positive for the documented orientation).
pub fn tet_volumes(mesh: &TetMesh) -> Vec<f64> {
    mesh.tets
        .par_iter()
        .map(|t| {
            let p = tet_points(mesh, t);
            tet_signed_volume(p)
        })
        .collect()
}

/// Radius ratio `3r/R` of every tet (1 for the regular tet, 0 for a flat one).
pub fn tet_radius_ratios(mesh: &TetMesh) -> Vec<f64> {
    mesh.tets
        .par_iter()
        .map(|t| tet_radius_ratio(tet_points(mesh, t)))
        .collect()
}

/// The six dihedral angles (radians) of every tet, at edges 01, 02, 03, 12, 13, 23.
pub fn tet_dihedral_angles(mesh: &TetMesh) -> Vec<[f64; 6]> {
    mesh.tets
        .par_iter()
        .map(|t| tet_dihedrals(tet_points(mesh, t)))
        .collect()
}

fn tet_points(mesh: &TetMesh, t: &[u32; 4]) -> [Vec3; 4] {
    [
        mesh.positions[t[0] as usize],
        mesh.positions[t[1] as usize],
        mesh.positions[t[2] as usize],
        mesh.positions[t[3] as usize],
    ]
}

/// Signed volume `(b−a)·((c−a)×(d−a))/6`.
#[inline]
pub fn tet_signed_volume(p: [Vec3; 4]) -> f64 {
    dot(sub(p[1], p[0]), cross(sub(p[2], p[0]), sub(p[3], p[0]))) / 6.0
}

/// `3r/R` of one tet: `r = 3|V| / Σ face areas`, `R = |a²(b×c) + b²(c×a) + c²(a×b)| / (12|V|)`
/// with `a, b, c` the edge vectors from the first vertex.
pub fn tet_radius_ratio(p: [Vec3; 4]) -> f64 {
    let v = tet_signed_volume(p).abs();
    if v == 0.0 {
        return 0.0;
    }
    let area = triangle_area(p[0], p[1], p[2])
        + triangle_area(p[0], p[1], p[3])
        + triangle_area(p[0], p[2], p[3])
        + triangle_area(p[1], p[2], p[3]);
    let r = 3.0 * v / area;
    let (a, b, c) = (sub(p[1], p[0]), sub(p[2], p[0]), sub(p[3], p[0]));
    let t = |s: f64, u: Vec3| [u[0] * s, u[1] * s, u[2] * s];
    let num = {
        let x = t(dot(a, a), cross(b, c));
        let y = t(dot(b, b), cross(c, a));
        let z = t(dot(c, c), cross(a, b));
        norm([x[0] + y[0] + z[0], x[1] + y[1] + z[1], x[2] + y[2] + z[2]])
    };
    let big_r = num / (12.0 * v);
    (3.0 * r / big_r).min(1.0)
}

/// Interior dihedral angles at the six edges 01, 02, 03, 12, 13, 23 (radians).
pub fn tet_dihedrals(p: [Vec3; 4]) -> [f64; 6] {
    // The dihedral at edge (i, j) is the angle between the two faces containing it, i.e. between
    // the components of (k − i) and (l − i) orthogonal to the edge.
    const EDGES: [(usize, usize, usize, usize); 6] = [
        (0, 1, 2, 3),
        (0, 2, 1, 3),
        (0, 3, 1, 2),
        (1, 2, 0, 3),
        (1, 3, 0, 2),
        (2, 3, 0, 1),
    ];
    let mut out = [0.0; 6];
    for (n, &(i, j, k, l)) in EDGES.iter().enumerate() {
        let e = sub(p[j], p[i]);
        let nk = cross(e, sub(p[k], p[i]));
        let nl = cross(e, sub(p[l], p[i]));
        out[n] = angle_between(nk, nl);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shapes;

    #[test]
    fn regular_tetrahedron_metrics() {
        let s = shapes::tetrahedron();
        let p = [s.positions[0], s.positions[1], s.positions[2], s.positions[3]];
        assert!((tet_radius_ratio(p) - 1.0).abs() < 1e-12);
        let expected = (1.0f64 / 3.0).acos();
        for d in tet_dihedrals(p) {
            assert!((d - expected).abs() < 1e-12);
        }
        let angles = face_angles(&s);
        let st = angle_stats(&angles, 18);
        assert!((st.min_deg - 60.0).abs() < 1e-9 && (st.max_deg - 60.0).abs() < 1e-9);
        assert!(st.std_deg < 1e-6);
        for r in face_radius_ratios(&s) {
            assert!((r - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn right_isoceles_triangle() {
        let r = triangle_radius_ratio([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]);
        // r = (2 - √2)/2, R = √2/2 → 2r/R = 2(√2 − 1)
        assert!((r - 2.0 * (2f64.sqrt() - 1.0)).abs() < 1e-12);
    }

    #[test]
    fn flat_tet_has_zero_ratio() {
        let p = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 1.0, 0.0]];
        assert_eq!(tet_radius_ratio(p), 0.0);
    }
}
