//! Vertex normals and the local structure tensor (LST) of a surface mesh.
//!
//! The LST of a vertex `v` sums the outer products of the vertex normals over its `r`-ring
//! neighbourhood, `T(v) = Σ_i n_i ⊗ n_i`. Its eigenvalues `λ1 ≥ λ2 ≥ λ3` say how the normals
//! spread: one dominant direction on a plane, two on a ridge or valley, three on a sphere or
//! saddle. Smoothing uses `T` to damp motion across the surface; decimation uses the eigenvalue
//! ratios to pick flat regions.
//!
//! # Conventions
//! - Vertex normals are the area-weighted mean of the incident face normals (the sum of the
//!   unnormalised `(b − a) × (c − a)`), scaled to unit length; a vertex no face uses, or whose
//!   faces cancel or have zero area, gets the zero vector (and adds nothing to any tensor).
//! - The `r`-ring neighbourhood of `v` is every vertex within `r` edges of `v`, **including `v`
//!   itself** (ring 0), each counted once. With `r = 0` the tensor is `n_v ⊗ n_v`.
//! - Eigenvalues are not normalised: on a plane `λ1` equals the number of neighbourhood vertices
//!   with a non-zero normal. [`classify`] works on the ratios `λ2/λ1`, `λ3/λ1`.
//! - Eigenvectors are unit length, mutually orthogonal, and their sign is fixed so that the
//!   component of largest magnitude is positive (first such component on ties).
//! - Results do not depend on the number of threads: every sum runs in a fixed order (faces
//!   ascending around a vertex, neighbourhood vertices in breadth-first order over the
//!   ascending adjacency lists).
//!
//! # References
//! C. T. Lee et al., "3D mesh processing using GAMer 2 to enable reaction-diffusion simulations
//! in realistic cellular geometries", PLoS Comput. Biol. 16(4) (2020), Methods, "Local Structure
//! Tensor". The eigen-decomposition is the cyclic Jacobi method (Golub & Van Loan, "Matrix
//! Computations", §8.5).

// `!(x > 0.0)` is meant: it is true for NaN, which must take the degenerate branch.
#![allow(clippy::neg_cmp_op_on_partial_ord)]
#![allow(clippy::needless_range_loop)]

use rayon::prelude::*;

use crate::geometry::{cross, norm, scale, sub, Vec3};
use crate::mesh::{EdgeTable, SurfaceMesh, VertexFaces};

/// `(b − a) × (c − a)` of face `f` (zero for a repeated vertex id), as [`face_area_normals`].
#[inline]
pub(crate) fn face_area_normal(positions: &[Vec3], f: &[u32; 3]) -> Vec3 {
    if f[0] == f[1] || f[1] == f[2] || f[0] == f[2] {
        return [0.0; 3];
    }
    let a = positions[f[0] as usize];
    cross(
        sub(positions[f[1] as usize], a),
        sub(positions[f[2] as usize], a),
    )
}

/// Unnormalised normal `(b − a) × (c − a)` of every face (twice its area in length); zero for a
/// face that repeats a vertex id.
pub(crate) fn face_area_normals(positions: &[Vec3], faces: &[[u32; 3]]) -> Vec<Vec3> {
    faces
        .par_iter()
        .map(|f| face_area_normal(positions, f))
        .collect()
}

/// Unit vector along `v`, or the zero vector when `v` has no finite non-zero length.
#[inline]
pub(crate) fn normalize_or_zero(v: Vec3) -> Vec3 {
    let l = norm(v);
    if l > 0.0 && l.is_finite() {
        scale(v, 1.0 / l)
    } else {
        [0.0; 3]
    }
}

/// Vertex normals from face area-normals and vertex → face incidence.
pub(crate) fn vertex_normals_from(face_normals: &[Vec3], vf: &VertexFaces) -> Vec<Vec3> {
    let n = vf.offsets.len().saturating_sub(1);
    (0..n)
        .into_par_iter()
        .map(|v| {
            let mut s = [0.0; 3];
            for &f in vf.of(v) {
                let fnrm = face_normals[f as usize];
                s = [s[0] + fnrm[0], s[1] + fnrm[1], s[2] + fnrm[2]];
            }
            normalize_or_zero(s)
        })
        .collect()
}

/// Unit vertex normals: the area-weighted mean of the incident face normals.
///
/// A vertex that no face uses, or whose incident faces have zero total area-normal, gets
/// `[0, 0, 0]`. Faces are counter-clockwise seen from outside, so on an outward-oriented closed
/// mesh the normals point outward.
///
/// # Examples
/// ```
/// use cellmesh_core::{algo::lst::vertex_normals, shapes};
/// let m = shapes::one_ring(6);
/// let n = vertex_normals(&m);
/// assert!((n[0][2] - 1.0).abs() < 1e-12);
/// ```
pub fn vertex_normals(mesh: &SurfaceMesh) -> Vec<[f64; 3]> {
    let vf = VertexFaces::build(mesh.n_vertices(), &mesh.faces);
    vertex_normals_from(&face_area_normals(&mesh.positions, &mesh.faces), &vf)
}

/// Eigen-decomposition of a local structure tensor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lst {
    /// `λ1 ≥ λ2 ≥ λ3` (all ≥ 0 up to rounding: the tensor is positive semi-definite).
    pub eigenvalues: [f64; 3],
    /// `eigenvectors[k]` is the unit eigenvector `E_{k+1}` of `eigenvalues[k]`.
    pub eigenvectors: [[f64; 3]; 3],
}

/// Symmetric 3×3 matrix stored as `[xx, yy, zz, xy, xz, yz]`.
pub(crate) type Sym3 = [f64; 6];

#[inline]
pub(crate) fn add_outer(t: &mut Sym3, n: Vec3) {
    t[0] += n[0] * n[0];
    t[1] += n[1] * n[1];
    t[2] += n[2] * n[2];
    t[3] += n[0] * n[1];
    t[4] += n[0] * n[2];
    t[5] += n[1] * n[2];
}

/// Eigen-decomposition of a symmetric 3×3 matrix by cyclic Jacobi rotations, eigenvalues
/// descending. Deterministic and accurate also for repeated eigenvalues.
pub(crate) fn eigen_symmetric(t: &Sym3) -> Lst {
    let mut a = [[t[0], t[3], t[4]], [t[3], t[1], t[5]], [t[4], t[5], t[2]]];
    let mut v = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    let scale_sq: f64 = a.iter().flatten().map(|x| x * x).sum();
    if scale_sq.is_finite() && scale_sq > 0.0 {
        for _sweep in 0..32 {
            let off = a[0][1] * a[0][1] + a[0][2] * a[0][2] + a[1][2] * a[1][2];
            if off <= 1e-30 * scale_sq {
                break;
            }
            for (p, q) in [(0usize, 1usize), (0, 2), (1, 2)] {
                let apq = a[p][q];
                if apq == 0.0 {
                    continue;
                }
                // rotation angle zeroing a[p][q]: tan(2θ) = 2 a_pq / (a_qq − a_pp)
                let theta = (a[q][q] - a[p][p]) / (2.0 * apq);
                let tn = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let tn = if theta == 0.0 { 1.0 } else { tn };
                let c = 1.0 / (tn * tn + 1.0).sqrt();
                let s = tn * c;
                // A ← Jᵀ A J with J the rotation in the (p, q) plane
                for k in 0..3 {
                    let (akp, akq) = (a[k][p], a[k][q]);
                    a[k][p] = c * akp - s * akq;
                    a[k][q] = s * akp + c * akq;
                }
                for k in 0..3 {
                    let (apk, aqk) = (a[p][k], a[q][k]);
                    a[p][k] = c * apk - s * aqk;
                    a[q][k] = s * apk + c * aqk;
                }
                a[p][q] = 0.0;
                a[q][p] = 0.0;
                for row in v.iter_mut() {
                    let (vp, vq) = (row[p], row[q]);
                    row[p] = c * vp - s * vq;
                    row[q] = s * vp + c * vq;
                }
            }
        }
    }
    let mut order = [0usize, 1, 2];
    // stable descending sort of three values
    order.sort_by(|&i, &j| a[j][j].partial_cmp(&a[i][i]).unwrap_or(std::cmp::Ordering::Equal));
    let mut eigenvalues = [0.0; 3];
    let mut eigenvectors = [[0.0; 3]; 3];
    for (k, &i) in order.iter().enumerate() {
        eigenvalues[k] = a[i][i];
        let mut e = [v[0][i], v[1][i], v[2][i]];
        let big = (0..3).fold(0, |b, c| if e[c].abs() > e[b].abs() { c } else { b });
        if e[big] < 0.0 {
            e = scale(e, -1.0);
        }
        eigenvectors[k] = e;
    }
    Lst {
        eigenvalues,
        eigenvectors,
    }
}

/// Vertex adjacency (CSR, neighbours ascending) from the unique edges of a face array.
pub(crate) struct Adjacency {
    pub offsets: Vec<u32>,
    pub neighbours: Vec<u32>,
}

impl Adjacency {
    pub(crate) fn build(n_vertices: usize, faces: &[[u32; 3]]) -> Self {
        let edges = EdgeTable::build(faces);
        let mut offsets = vec![0u32; n_vertices + 1];
        for &[a, b] in &edges.edges {
            offsets[a as usize + 1] += 1;
            offsets[b as usize + 1] += 1;
        }
        for i in 0..n_vertices {
            offsets[i + 1] += offsets[i];
        }
        let mut cursor = offsets.clone();
        let mut neighbours = vec![0u32; offsets[n_vertices] as usize];
        // edges are sorted by (a, b): pushing b into a's list and a into b's list keeps every
        // list ascending (a's list receives smaller ids first from edges [x, a], then [a, y])
        for &[a, b] in &edges.edges {
            neighbours[cursor[b as usize] as usize] = a;
            cursor[b as usize] += 1;
        }
        for &[a, b] in &edges.edges {
            neighbours[cursor[a as usize] as usize] = b;
            cursor[a as usize] += 1;
        }
        Adjacency {
            offsets,
            neighbours,
        }
    }

    #[inline]
    pub(crate) fn of(&self, v: usize) -> &[u32] {
        &self.neighbours[self.offsets[v] as usize..self.offsets[v + 1] as usize]
    }
}

/// Scratch buffers for [`rings_of`].
#[derive(Default)]
pub(crate) struct RingScratch {
    /// The neighbourhood found by the last [`rings_of`] call.
    pub set: Vec<u32>,
}

thread_local! {
    /// Per-thread visit stamps (one per vertex) and the current generation: a vertex is in the
    /// neighbourhood being built when its stamp equals the generation. Rayon's worker threads
    /// live as long as the pool, so the array is allocated once per thread and mesh size.
    static STAMPS: std::cell::RefCell<(Vec<u32>, u32)> = const { std::cell::RefCell::new((Vec::new(), 0)) };
}

/// The `rings`-ring neighbourhood of `v` (including `v`) into `scratch.set`, in breadth-first
/// order: `v`, then its ring in the order `neighbours(v)` lists it, then each next ring in
/// discovery order. The order depends only on the connectivity, never on threads.
/// `neighbours(u)` gives the 1-ring of `u`; ids must be below `n_vertices`.
pub(crate) fn rings_of<'a, F>(
    v: u32,
    rings: usize,
    n_vertices: usize,
    neighbours: F,
    scratch: &mut RingScratch,
) where
    F: Fn(u32) -> &'a [u32],
{
    let set = &mut scratch.set;
    set.clear();
    set.push(v);
    if rings == 0 {
        return;
    }
    if rings == 1 {
        set.extend(neighbours(v).iter().copied().filter(|&w| w != v));
        return;
    }
    STAMPS.with(|cell| {
        let mut guard = cell.borrow_mut();
        let (stamps, generation) = &mut *guard;
        if stamps.len() < n_vertices {
            stamps.clear();
            stamps.resize(n_vertices, 0);
            *generation = 0;
        }
        if *generation == u32::MAX {
            stamps.iter_mut().for_each(|s| *s = 0);
            *generation = 0;
        }
        *generation += 1;
        let g = *generation;
        stamps[v as usize] = g;
        let mut layer_start = 0;
        for _ in 0..rings {
            let layer_end = set.len();
            for i in layer_start..layer_end {
                for &w in neighbours(set[i]) {
                    let s = &mut stamps[w as usize];
                    if *s != g {
                        *s = g;
                        set.push(w);
                    }
                }
            }
            if set.len() == layer_end {
                break;
            }
            layer_start = layer_end;
        }
    });
}

/// Local structure tensor `Σ n_i ⊗ n_i` of every vertex over its `rings`-ring neighbourhood
/// (the vertex itself included), eigen-decomposed.
///
/// `rings = 2` is the usual choice (GAMer's default). Vertices no face uses have a zero tensor
/// (eigenvalues 0, eigenvectors the coordinate axes). Runs in parallel; the result does not
/// depend on the number of threads.
///
/// # Examples
/// ```
/// use cellmesh_core::{algo::lst::local_structure_tensors, shapes};
/// let t = local_structure_tensors(&shapes::one_ring(6), 2);
/// // a plane: one dominant direction, the normal
/// assert!((t[0].eigenvalues[0] - 7.0).abs() < 1e-9 && t[0].eigenvalues[1].abs() < 1e-9);
/// assert!((t[0].eigenvectors[0][2] - 1.0).abs() < 1e-9);
/// ```
pub fn local_structure_tensors(mesh: &SurfaceMesh, rings: usize) -> Vec<Lst> {
    let normals = vertex_normals(mesh);
    let adjacency = Adjacency::build(mesh.n_vertices(), &mesh.faces);
    (0..mesh.n_vertices() as u32)
        .into_par_iter()
        .map_init(RingScratch::default, |scratch, v| {
            rings_of(v, rings, normals.len(), |u| adjacency.of(u as usize), scratch);
            let mut t = [0.0; 6];
            for &w in &scratch.set {
                add_outer(&mut t, normals[w as usize]);
            }
            eigen_symmetric(&t)
        })
        .collect()
}

/// The local shape that the eigenvalues of an LST describe.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum VertexClass {
    /// `λ1 ≫ λ2 ≈ λ3 ≈ 0`: the normals agree.
    Plane,
    /// `λ1 ≈ λ2 ≫ λ3 ≈ 0`: the normals turn about one axis (`E3`, along the ridge).
    RidgeValley,
    /// `λ1 ≈ λ2 ≈ λ3 > 0`: the normals turn in every direction.
    SphereSaddle,
}

/// Thresholds of [`classify`] on the normalised eigenvalues `λ2/λ1` and `λ3/λ1`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClassifyOptions {
    /// A vertex is a [`VertexClass::Plane`] when `λ2/λ1 < flat_ratio`. Default 0.1 (about a
    /// 35° spread of normals over the neighbourhood, for an even spread).
    pub flat_ratio: f64,
    /// A non-planar vertex is a [`VertexClass::SphereSaddle`] when `λ3/λ1 ≥ round_ratio`,
    /// otherwise a [`VertexClass::RidgeValley`]. Default 0.1.
    pub round_ratio: f64,
}

impl Default for ClassifyOptions {
    fn default() -> Self {
        ClassifyOptions {
            flat_ratio: 0.1,
            round_ratio: 0.1,
        }
    }
}

/// Classify a vertex from its LST: `Plane` when `λ2/λ1 < flat_ratio`, else `SphereSaddle` when
/// `λ3/λ1 ≥ round_ratio`, else `RidgeValley`. A zero (or non-finite) tensor is a `Plane`.
///
/// The classes depend on the neighbourhood size relative to the curvature: on a fine mesh a
/// 2-ring of a sphere sees nearly parallel normals and is a `Plane`.
pub fn classify(lst: &Lst, options: &ClassifyOptions) -> VertexClass {
    let [l1, l2, l3] = lst.eigenvalues;
    if !(l1 > 0.0) || !l1.is_finite() {
        return VertexClass::Plane;
    }
    if l2 / l1 < options.flat_ratio {
        VertexClass::Plane
    } else if l3 / l1 >= options.round_ratio {
        VertexClass::SphereSaddle
    } else {
        VertexClass::RidgeValley
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::dot;

    #[test]
    fn jacobi_diagonalises() {
        let t: Sym3 = [2.0, 3.0, 4.0, 0.5, -0.25, 1.0];
        let l = eigen_symmetric(&t);
        let m = [[t[0], t[3], t[4]], [t[3], t[1], t[5]], [t[4], t[5], t[2]]];
        for k in 0..3 {
            let e = l.eigenvectors[k];
            let me = [dot(m[0], e), dot(m[1], e), dot(m[2], e)];
            for c in 0..3 {
                assert!((me[c] - l.eigenvalues[k] * e[c]).abs() < 1e-12);
            }
            assert!((norm(e) - 1.0).abs() < 1e-12);
        }
        assert!(l.eigenvalues[0] >= l.eigenvalues[1] && l.eigenvalues[1] >= l.eigenvalues[2]);
        let trace: f64 = l.eigenvalues.iter().sum();
        assert!((trace - 9.0).abs() < 1e-12);
    }

    #[test]
    fn repeated_eigenvalues() {
        let l = eigen_symmetric(&[1.0, 1.0, 1.0, 0.0, 0.0, 0.0]);
        assert_eq!(l.eigenvalues, [1.0, 1.0, 1.0]);
        let z = eigen_symmetric(&[0.0; 6]);
        assert_eq!(z.eigenvalues, [0.0; 3]);
    }

    #[test]
    fn adjacency_sorted() {
        let m = crate::shapes::icosphere(1.0, 1);
        let a = Adjacency::build(m.n_vertices(), &m.faces);
        for v in 0..m.n_vertices() {
            assert!(a.of(v).windows(2).all(|w| w[0] < w[1]));
            assert!(a.of(v).len() == 5 || a.of(v).len() == 6);
        }
    }
}
