//! Per-vertex curvature of surface meshes: principal curvatures and directions, mean and Gaussian
//! curvature, by two estimators, and umbilic detection.
//!
//! - [`CurvatureMethod::Mdsb`] (Meyer, Desbrun, Schröder, Barr): the mean-curvature normal from
//!   the cotangent Laplace–Beltrami operator over mixed Voronoi areas, the Gaussian curvature from
//!   the angle defect, principal curvatures from both, principal directions from a curvature
//!   tensor fitted to the normal curvatures along the edges.
//! - [`CurvatureMethod::Jets`] (Cazals, Pouget): a least-squares height polynomial ("jet") of
//!   degree 2–4 over an n-ring or a radius, in the frame of the vertex's angle-weighted normal;
//!   principal curvatures and directions are the eigen-pairs of the fitted surface's Weingarten
//!   map at the vertex (`I⁻¹ II` of the graph, so a tilted jet, `∇f ≠ 0`, is handled exactly).
//!   The jet has no constant term: it passes through the vertex (on the irregular-torus test this
//!   lowers the degree-2 RMS error of k1 from 2.7% to 2.2% of the maximum curvature, compared
//!   with a free constant). Coordinates are scaled by the
//!   neighbourhood's radius and the fit is solved by Householder QR; when the points cannot
//!   determine the asked degree (too few, or coplanar in the tangent plane for degree ≥ 3), the
//!   degree is lowered (`FLAG_REDUCED_DEGREE`), and below 2 the vertex is degenerate.
//!
//! # Conventions
//! - Units are 1/length (the mesh's length unit); Gaussian curvature 1/length².
//! - Normals point outward for meshes oriented outward (faces counter-clockwise seen from
//!   outside). With the default [`CurvatureSign::ConvexPositive`], a sphere of radius `r` has
//!   `k1 = k2 = mean = 1/r`; [`CurvatureSign::ConvexNegative`] (GAMer 2's convention) negates
//!   `k1`, `k2` and `mean` (and swaps them, so `k1 >= k2` still holds). `gaussian` is the same in
//!   both conventions.
//! - `mean = (k1 + k2) / 2`, `gaussian = k1 · k2` (for MDSB, `k1, k2 = H ± sqrt(max(H² − K, 0))`).
//! - `dir1`, `dir2` are unit tangent vectors of `k1`, `k2` with `dir2 = normal × dir1`; a principal
//!   direction is a line, so its sign is arbitrary.
//! - `area` is the vertex's mixed Voronoi area (Meyer et al.): it sums to the mesh area, and for
//!   MDSB on a closed mesh `Σ gaussian[v] · area[v] = 2πχ` up to rounding (discrete Gauss–Bonnet),
//!   as long as `smoothing_iterations == 0` and no vertex is flagged.
//! - Accuracy: MDSB is exact in the integral sense (Gauss–Bonnet) and very accurate on regular
//!   meshes, but its pointwise values follow the triangulation: on an irregular mesh they do not
//!   converge under refinement (a sphere jittered by 10% of the edge length keeps a ~0.2% mean
//!   error, by 20% a 7–14% one that grows with refinement). Jets average over more points and
//!   converge there; prefer them on noisy or irregular meshes.
//! - Values are always finite. Vertices where an estimate cannot be made (see the `FLAG_*`
//!   constants) get the area-weighted average of their valid neighbours' values (zero when none
//!   is valid) and are flagged.
//!
//! # References
//! - M. Meyer, M. Desbrun, P. Schröder, A. H. Barr, "Discrete differential-geometry operators for
//!   triangulated 2-manifolds", VisMath 2002 (eq. 8 mean-curvature normal, §3.3–3.4 mixed area,
//!   eq. 9 angle defect, §4 principal curvatures and the curvature tensor).
//! - F. Cazals, M. Pouget, "Estimating differential quantities using polynomial fitting of
//!   osculating jets", CAGD 22 (2005) (§4 the fit, §5 the Weingarten map of the jet).
//! - C. T. Lee et al., "3D mesh processing using GAMer 2 to enable reaction-diffusion simulations
//!   in realistic cellular geometries", PLoS Comput Biol 2020 ("Estimating Membrane Curvatures").

// `!(x > 0.0)` is meant: it is also true for NaN, which is what rejects degenerate input
#![allow(clippy::neg_cmp_op_on_partial_ord)]
#![allow(clippy::needless_range_loop)]

use rayon::prelude::*;
use serde::Serialize;

use crate::error::{Error, Result};
use crate::geometry::{add, cross, dot, norm, scale, sub, Vec3};
use crate::mesh::topology::VertexFaces;
use crate::mesh::SurfaceMesh;

/// The vertex is on an open boundary (an edge with one face). MDSB takes the jet fit there
/// (the cotangent formula needs a closed one-ring); both methods' estimates are one-sided.
pub const FLAG_BOUNDARY: u8 = 1;
/// The vertex has no usable neighbourhood: zero mixed area, a zero-area or collapsed face around
/// it, a zero normal, or too few points for even a quadratic jet. Its values are filled.
pub const FLAG_DEGENERATE: u8 = 2;
/// The vertex is non-manifold (an edge of more than two faces, or more than one fan of faces).
/// Its values are filled.
pub const FLAG_NONMANIFOLD: u8 = 4;
/// No face uses the vertex: every field is zero (also `normal`, `dir1`, `dir2`).
pub const FLAG_UNREFERENCED: u8 = 8;
/// The jet was fitted with a lower degree than asked (too few or too coplanar points).
pub const FLAG_REDUCED_DEGREE: u8 = 16;
/// The values are the average of neighbours' values, not an estimate at the vertex.
pub const FLAG_FILLED: u8 = 32;

/// Which estimator [`curvature`] runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum CurvatureMethod {
    /// Meyer–Desbrun–Schröder–Barr: cotangent Laplacian and angle defect (one-ring).
    #[default]
    Mdsb,
    /// Cazals–Pouget jet fitting over [`CurvatureOptions::neighborhood`].
    Jets,
}

/// The vertices a jet is fitted to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Neighborhood {
    /// The vertex and every vertex at most this many edges away (at least 1).
    Rings(u32),
    /// The vertex and the vertices within this Euclidean distance that can be reached through
    /// edges without leaving the ball (an approximation of a geodesic disc), plus always the
    /// one-ring.
    Radius(f64),
}

impl Default for Neighborhood {
    fn default() -> Self {
        Neighborhood::Rings(2)
    }
}

/// Sign convention of `k1`, `k2` and `mean`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum CurvatureSign {
    /// Convex (sphere-like) regions have positive curvature, measured against the outward normal.
    #[default]
    ConvexPositive,
    /// Convex regions have negative curvature, as in the GAMer 2 paper.
    ConvexNegative,
}

/// Options of [`curvature`].
#[derive(Debug, Clone, PartialEq)]
pub struct CurvatureOptions {
    /// Estimator (default [`CurvatureMethod::Mdsb`]).
    pub method: CurvatureMethod,
    /// Jet degree, 2 to 4 (default 2). Used by [`CurvatureMethod::Jets`], and at MDSB's boundary
    /// vertices.
    pub degree: u32,
    /// Points of each jet fit (default 2 rings).
    pub neighborhood: Neighborhood,
    /// Rounds of area-weighted averaging of `mean` and `gaussian` over each vertex's closed
    /// one-ring, `k1`, `k2` recomputed from them and the directions averaged too (default 0).
    pub smoothing_iterations: u32,
    /// Sign convention (default [`CurvatureSign::ConvexPositive`]).
    pub sign: CurvatureSign,
}

impl Default for CurvatureOptions {
    fn default() -> Self {
        CurvatureOptions {
            method: CurvatureMethod::Mdsb,
            degree: 2,
            neighborhood: Neighborhood::Rings(2),
            smoothing_iterations: 0,
            sign: CurvatureSign::ConvexPositive,
        }
    }
}

/// Per-vertex curvature fields (one entry per vertex of the mesh, unused vertices included).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Curvature {
    /// Maximum principal curvature (1/length), `k1 >= k2`.
    pub k1: Vec<f64>,
    /// Minimum principal curvature (1/length).
    pub k2: Vec<f64>,
    /// Mean curvature `(k1 + k2) / 2` (1/length).
    pub mean: Vec<f64>,
    /// Gaussian curvature `k1 · k2` (1/length²).
    pub gaussian: Vec<f64>,
    /// Unit principal direction of `k1`.
    pub dir1: Vec<Vec3>,
    /// Unit principal direction of `k2`, `normal × dir1`.
    pub dir2: Vec<Vec3>,
    /// Unit outward normal (angle-weighted for MDSB, the jet's normal for jets).
    pub normal: Vec<Vec3>,
    /// Mixed Voronoi area of each vertex (length²).
    pub area: Vec<f64>,
    /// Bit set of `FLAG_*` per vertex.
    pub flags: Vec<u8>,
}

/// What [`curvature`] did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CurvatureReport {
    pub method: CurvatureMethod,
    pub sign: CurvatureSign,
    /// Jet degree asked for (MDSB: used at boundary vertices only).
    pub degree: u32,
    pub smoothing_iterations: u32,
    pub n_vertices: usize,
    pub n_boundary_vertices: usize,
    pub n_degenerate_vertices: usize,
    pub n_nonmanifold_vertices: usize,
    pub n_unreferenced_vertices: usize,
    pub n_reduced_degree_vertices: usize,
    pub n_filled_vertices: usize,
    /// Surface area (sum of `area`).
    pub area: f64,
    /// `Σ gaussian · area` of the returned fields (1 for the integral of K, dimensionless).
    pub total_gaussian_curvature: f64,
    /// Sum of the discrete angle defects (`2π − Σθ` inside, `π − Σθ` on boundaries): exactly
    /// `2πχ` for a closed mesh.
    pub total_angle_defect: f64,
    /// `V − E + F` over the vertices faces use.
    pub euler_characteristic: i64,
    /// `min`, `max` of `mean` and `gaussian`.
    pub mean_min: f64,
    pub mean_max: f64,
    pub gaussian_min: f64,
    pub gaussian_max: f64,
}

// ---------------------------------------------------------------------------------------------
// Shared machinery: one vertex-centric pass gives each vertex its sums over the incident faces
// (mixed area, angle sum, angle-weighted normal, cotangent Laplacian) and its topology flags;
// a second fills the vertex → vertex adjacency. Nothing is stored per face.

/// Per-vertex sums over the incident faces.
#[derive(Debug, Clone, Copy, Default)]
struct VertexSums {
    /// Mixed Voronoi area (Meyer et al. §3.3–3.4).
    area: f64,
    /// Sum of the face angles at the vertex (radians).
    angle_sum: f64,
    /// Angle-weighted normal (not normalized).
    normal: Vec3,
    /// `Σ_j (cot α_ij + cot β_ij) (x_i − x_j)`.
    laplacian: Vec3,
}

/// Vertex → vertex adjacency (CSR, neighbours ascending), per-vertex flags from the topology
/// and the one-ring sums.
struct Topology {
    vertex_faces: VertexFaces,
    offsets: Vec<u32>,
    neighbors: Vec<u32>,
    flags: Vec<u8>,
    sums: Vec<VertexSums>,
    euler_characteristic: i64,
}

/// Work buffers of one thread's one-ring classification.
#[derive(Default)]
struct RingScratch {
    /// (neighbour, index of the face around the vertex)
    pairs: Vec<(u32, u32)>,
    parent: Vec<u32>,
    seen: Vec<bool>,
}

/// The two other corners `(j, k)` of face `t` seen from `v` (counter-clockwise), `None` for a
/// face with a repeated vertex id.
#[inline]
fn corners_from(t: [u32; 3], v: u32) -> Option<(u32, u32)> {
    if t[0] == t[1] || t[1] == t[2] || t[0] == t[2] {
        return None;
    }
    let c = t.iter().position(|&x| x == v)?;
    Some((t[(c + 1) % 3], t[(c + 2) % 3]))
}

/// Sorted `(neighbour, face index)` pairs of vertex `v` into `s.pairs`; returns whether a face
/// with a repeated vertex id touches `v`.
fn ring_pairs(mesh: &SurfaceMesh, fs: &[u32], v: u32, s: &mut RingScratch) -> bool {
    s.pairs.clear();
    let mut collapsed = false;
    for (i, &f) in fs.iter().enumerate() {
        match corners_from(mesh.faces[f as usize], v) {
            Some((j, k)) => {
                s.pairs.push((j, i as u32));
                s.pairs.push((k, i as u32));
            }
            None => collapsed = true,
        }
    }
    s.pairs.sort_unstable();
    collapsed
}

fn find(parent: &mut [u32], mut i: u32) -> u32 {
    while parent[i as usize] != i {
        let g = parent[parent[i as usize] as usize];
        parent[i as usize] = g;
        i = g;
    }
    i
}

/// Flags and neighbour count of vertex `v` from its sorted ring pairs.
fn classify(fs: &[u32], collapsed: bool, s: &mut RingScratch) -> (u8, u32) {
    if fs.is_empty() {
        return (FLAG_UNREFERENCED, 0);
    }
    let mut flag = if collapsed { FLAG_DEGENERATE } else { 0 };
    s.parent.clear();
    s.parent.extend(0..fs.len() as u32);
    let (mut degree, mut n_boundary) = (0u32, 0u32);
    let mut i = 0;
    while i < s.pairs.len() {
        let mut j = i + 1;
        while j < s.pairs.len() && s.pairs[j].0 == s.pairs[i].0 {
            j += 1;
        }
        degree += 1;
        // the faces sharing edge v–u: one is a boundary, two an interior edge, more non-manifold
        match j - i {
            1 => n_boundary += 1,
            2 => {
                let (a, b) = (
                    find(&mut s.parent, s.pairs[i].1),
                    find(&mut s.parent, s.pairs[i + 1].1),
                );
                if a != b {
                    s.parent[a.max(b) as usize] = a.min(b);
                }
            }
            _ => flag |= FLAG_NONMANIFOLD,
        }
        i = j;
    }
    if n_boundary > 0 {
        flag |= FLAG_BOUNDARY;
    }
    if n_boundary > 2 {
        flag |= FLAG_NONMANIFOLD;
    }
    // more than one fan of faces (a pinched vertex)
    s.seen.clear();
    s.seen.resize(fs.len(), false);
    let mut fans = 0;
    for i in 0..s.pairs.len() {
        let r = find(&mut s.parent, s.pairs[i].1) as usize;
        if !s.seen[r] {
            s.seen[r] = true;
            fans += 1;
        }
    }
    if fans > 1 {
        flag |= FLAG_NONMANIFOLD;
    }
    (flag, degree)
}

/// The one-ring sums of vertex `v`; sets `FLAG_DEGENERATE` in `flag` for a zero-area face.
fn one_ring_sums(mesh: &SurfaceMesh, fs: &[u32], v: u32, flag: &mut u8) -> VertexSums {
    let mut s = VertexSums::default();
    let pv = mesh.positions[v as usize];
    for &f in fs {
        let Some((j, k)) = corners_from(mesh.faces[f as usize], v) else {
            continue;
        };
        let pj = mesh.positions[j as usize];
        let pk = mesh.positions[k as usize];
        let (ej, ek, ejk) = (sub(pj, pv), sub(pk, pv), sub(pk, pj));
        let c = cross(ej, ek);
        let twice_area = norm(c);
        let (lj, lk, ljk) = (dot(ej, ej), dot(ek, ek), dot(ejk, ejk));
        let dv = dot(ej, ek);
        let angle = twice_area.atan2(dv);
        // the angle of a zero-area face is still defined (0 or π) when its corners differ
        s.angle_sum += if angle.is_finite() { angle } else { 0.0 };
        if !(twice_area > 1e-13 * lj.max(lk).max(ljk)) || !twice_area.is_finite() {
            *flag |= FLAG_DEGENERATE;
            continue;
        }
        let dj = -dot(ej, ejk); // at j: (pv − pj)·(pk − pj)
        let dk = dot(ek, ejk); // at k: (pv − pk)·(pj − pk)
        let (cot_j, cot_k) = (dj / twice_area, dk / twice_area);
        let area = 0.5 * twice_area;
        s.area += if dv < 0.0 {
            area / 2.0
        } else if dj < 0.0 || dk < 0.0 {
            area / 4.0
        } else {
            // Voronoi region: (|vk|² cot j + |vj|² cot k) / 8
            (lk * cot_j + lj * cot_k) / 8.0
        };
        // edge v–j is opposite corner k, edge v–k opposite corner j
        s.laplacian = add(s.laplacian, add(scale(ej, -cot_k), scale(ek, -cot_j)));
        s.normal = add(s.normal, scale(c, angle / twice_area));
    }
    s
}

impl Topology {
    fn build(mesh: &SurfaceMesh) -> Topology {
        let n = mesh.n_vertices();
        let vertex_faces = VertexFaces::build(n, &mesh.faces);
        let per_vertex: Vec<(VertexSums, u8, u32)> = (0..n)
            .into_par_iter()
            .map_init(RingScratch::default, |s, v| {
                let fs = vertex_faces.of(v);
                let collapsed = ring_pairs(mesh, fs, v as u32, s);
                let (mut flag, degree) = classify(fs, collapsed, s);
                let sums = one_ring_sums(mesh, fs, v as u32, &mut flag);
                (sums, flag, degree)
            })
            .collect();
        let mut offsets = vec![0u32; n + 1];
        for v in 0..n {
            offsets[v + 1] = offsets[v] + per_vertex[v].2;
        }
        let mut neighbors = vec![0u32; offsets[n] as usize];
        // fill in blocks of vertices, each block owning its slice of the output
        const BLOCK: usize = 4096;
        let mut blocks: Vec<(usize, &mut [u32])> = Vec::with_capacity(n / BLOCK + 1);
        let mut rest: &mut [u32] = &mut neighbors;
        for b in (0..n).step_by(BLOCK) {
            let e = (b + BLOCK).min(n);
            let (head, tail) = rest.split_at_mut((offsets[e] - offsets[b]) as usize);
            blocks.push((b, head));
            rest = tail;
        }
        blocks.into_par_iter().for_each(|(b, out)| {
            let mut s = RingScratch::default();
            let mut at = 0;
            for v in b..(b + BLOCK).min(n) {
                ring_pairs(mesh, vertex_faces.of(v), v as u32, &mut s);
                let mut last = u32::MAX;
                for &(u, _) in &s.pairs {
                    if u != last {
                        out[at] = u;
                        at += 1;
                        last = u;
                    }
                }
            }
        });
        let used_vertices = per_vertex
            .iter()
            .filter(|p| p.1 & FLAG_UNREFERENCED == 0)
            .count() as i64;
        let n_faces = mesh
            .faces
            .iter()
            .filter(|f| f[0] != f[1] && f[1] != f[2] && f[0] != f[2])
            .count() as i64;
        let euler_characteristic = used_vertices - (offsets[n] / 2) as i64 + n_faces;
        let (sums, flags): (Vec<VertexSums>, Vec<u8>) =
            per_vertex.into_par_iter().map(|(s, f, _)| (s, f)).unzip();
        Topology {
            vertex_faces,
            offsets,
            neighbors,
            flags,
            sums,
            euler_characteristic,
        }
    }

    #[inline]
    fn neighbors_of(&self, v: usize) -> &[u32] {
        &self.neighbors[self.offsets[v] as usize..self.offsets[v + 1] as usize]
    }
}

/// An orthonormal tangent basis `(e1, e2)` with `e1 × e2 = n`.
fn tangent_basis(n: Vec3) -> (Vec3, Vec3) {
    let a = if n[0].abs() < 0.6 {
        [1.0, 0.0, 0.0]
    } else if n[1].abs() < 0.6 {
        [0.0, 1.0, 0.0]
    } else {
        [0.0, 0.0, 1.0]
    };
    let e1 = normalize(sub(a, scale(n, dot(a, n))));
    let e2 = cross(n, e1);
    (e1, e2)
}

#[inline]
fn normalize(a: Vec3) -> Vec3 {
    let l = norm(a);
    if l > 0.0 && l.is_finite() {
        scale(a, 1.0 / l)
    } else {
        [0.0; 3]
    }
}

/// One vertex's estimate (before the sign convention).
#[derive(Debug, Clone, Copy, Default)]
struct Estimate {
    k1: f64,
    k2: f64,
    mean: f64,
    gaussian: f64,
    dir1: Vec3,
    normal: Vec3,
    /// Added flags (degenerate, reduced degree).
    flags: u8,
}

fn principal_from_mean_gaussian(h: f64, k: f64) -> (f64, f64) {
    let d = (h * h - k).max(0.0).sqrt();
    (h + d, h - d)
}

// ---------------------------------------------------------------------------------------------
// MDSB

fn mdsb_vertex(mesh: &SurfaceMesh, topo: &Topology, sums: &VertexSums, v: usize) -> Estimate {
    let mut e = Estimate::default();
    let n = normalize(sums.normal);
    if !(sums.area > 0.0) || n == [0.0; 3] {
        e.flags |= FLAG_DEGENERATE;
        return e;
    }
    let h = dot(sums.laplacian, n) / (4.0 * sums.area);
    let k = (2.0 * std::f64::consts::PI - sums.angle_sum) / sums.area;
    let (k1, k2) = principal_from_mean_gaussian(h, k);
    // curvature tensor: normal curvatures along the edges, κ(φ) − H = p cos 2φ + q sin 2φ
    let (t1, t2) = tangent_basis(n);
    let pv = mesh.positions[v];
    let (mut scc, mut scs, mut sss, mut sc, mut ss) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for &j in topo.neighbors_of(v) {
        let d = sub(mesh.positions[j as usize], pv);
        let l2 = dot(d, d);
        if !(l2 > 0.0) {
            continue;
        }
        let kappa = -2.0 * dot(d, n) / l2;
        let (x, y) = (dot(d, t1), dot(d, t2));
        let r2 = x * x + y * y;
        if !(r2 > 0.0) {
            continue;
        }
        let (c2, s2) = ((x * x - y * y) / r2, 2.0 * x * y / r2);
        let r = kappa - h;
        scc += c2 * c2;
        scs += c2 * s2;
        sss += s2 * s2;
        sc += c2 * r;
        ss += s2 * r;
    }
    let det = scc * sss - scs * scs;
    let (p, q) = if det > 1e-12 * (scc + sss).powi(2) {
        ((sc * sss - ss * scs) / det, (ss * scc - sc * scs) / det)
    } else {
        (0.0, 0.0)
    };
    let psi = 0.5 * q.atan2(p);
    e.dir1 = add(scale(t1, psi.cos()), scale(t2, psi.sin()));
    e.k1 = k1;
    e.k2 = k2;
    e.mean = h;
    e.gaussian = k;
    e.normal = n;
    e
}

// ---------------------------------------------------------------------------------------------
// Jets

/// Work buffers of one thread's jet fits.
#[derive(Default)]
struct JetScratch {
    points: Vec<u32>,
    depth: Vec<u32>,
    matrix: Vec<f64>,
    rhs: Vec<f64>,
    /// Open-addressing set of the gathered vertex ids (`u32::MAX` = empty slot), emptied after
    /// each gather by visiting only the slots it filled.
    table: Vec<u32>,
}

/// Coefficients of a jet of `degree` without its constant term (the jet passes through the
/// vertex, which is the origin of the fit's frame).
fn n_coefficients(degree: u32) -> usize {
    ((degree + 1) * (degree + 2) / 2) as usize - 1
}

impl JetScratch {
    /// Insert `w` into the set; false when it was already there.
    #[inline]
    fn insert(&mut self, w: u32) -> bool {
        let mask = self.table.len() - 1;
        let mut i = (w.wrapping_mul(0x9E37_79B1) as usize) & mask;
        loop {
            let t = self.table[i];
            if t == w {
                return false;
            }
            if t == u32::MAX {
                self.table[i] = w;
                return true;
            }
            i = (i + 1) & mask;
        }
    }

    fn clear_table(&mut self) {
        let mask = self.table.len() - 1;
        for k in 0..self.points.len() {
            let w = self.points[k];
            let mut i = (w.wrapping_mul(0x9E37_79B1) as usize) & mask;
            while self.table[i] != u32::MAX {
                self.table[i] = u32::MAX;
                i = (i + 1) & mask;
            }
        }
    }

    /// Grow the table to keep its load under one half.
    fn reserve(&mut self, n: usize) {
        if self.table.len() < 2 * n {
            let size = (2 * n).next_power_of_two().max(64);
            self.table.clear();
            self.table.resize(size, u32::MAX);
            for k in 0..self.points.len() {
                let w = self.points[k];
                self.insert(w);
            }
        }
    }
}

/// Collect the fit's vertices into `s.points` (the vertex first, then ring by ring).
fn gather(mesh: &SurfaceMesh, topo: &Topology, v: usize, hood: Neighborhood, s: &mut JetScratch) {
    s.points.clear();
    s.depth.clear();
    s.reserve(64);
    s.points.push(v as u32);
    s.depth.push(0);
    s.insert(v as u32);
    let (max_rings, radius2) = match hood {
        Neighborhood::Rings(r) => (r, f64::INFINITY),
        Neighborhood::Radius(r) => (u32::MAX, r * r),
    };
    let pv = mesh.positions[v];
    let mut head = 0;
    while head < s.points.len() {
        let (u, du) = (s.points[head] as usize, s.depth[head]);
        head += 1;
        if du >= max_rings {
            continue;
        }
        for &w in topo.neighbors_of(u) {
            let inside = du == 0 || {
                let d = sub(mesh.positions[w as usize], pv);
                dot(d, d) <= radius2
            };
            if inside && s.insert(w) {
                s.points.push(w);
                s.depth.push(du + 1);
                s.reserve(s.points.len());
            }
        }
    }
    s.clear_table();
}

/// Columns of the largest jet (degree 4, no constant term).
const MAX_COLS: usize = 14;

/// Householder least squares of the `rows × cols` row-major `a` against `b`; `None` when the
/// columns are (numerically) dependent. `a` and `b` are overwritten.
fn least_squares(
    a: &mut [f64],
    b: &mut [f64],
    rows: usize,
    cols: usize,
) -> Option<[f64; MAX_COLS]> {
    debug_assert!(cols <= MAX_COLS);
    let mut diag_max: f64 = 0.0;
    let mut rdiag = [0.0; MAX_COLS];
    for k in 0..cols {
        let mut nrm = 0.0;
        for i in k..rows {
            nrm += a[i * cols + k] * a[i * cols + k];
        }
        let mut nrm = nrm.sqrt();
        if nrm == 0.0 {
            return None;
        }
        if a[k * cols + k] > 0.0 {
            nrm = -nrm;
        }
        // v = x − nrm·e_k stored in column k below the diagonal
        a[k * cols + k] -= nrm;
        let vnorm2: f64 = (k..rows).map(|i| a[i * cols + k] * a[i * cols + k]).sum();
        if vnorm2 > 0.0 {
            for j in k + 1..cols {
                let s: f64 = (k..rows).map(|i| a[i * cols + k] * a[i * cols + j]).sum();
                let f = 2.0 * s / vnorm2;
                for i in k..rows {
                    a[i * cols + j] -= f * a[i * cols + k];
                }
            }
            let s: f64 = (k..rows).map(|i| a[i * cols + k] * b[i]).sum();
            let f = 2.0 * s / vnorm2;
            for i in k..rows {
                b[i] -= f * a[i * cols + k];
            }
        }
        rdiag[k] = nrm;
        diag_max = diag_max.max(nrm.abs());
    }
    if rdiag[..cols].iter().any(|d| !(d.abs() > 1e-9 * diag_max)) {
        return None;
    }
    let mut x = [0.0; MAX_COLS];
    for k in (0..cols).rev() {
        let mut s = b[k];
        for j in k + 1..cols {
            s -= a[k * cols + j] * x[j];
        }
        x[k] = s / rdiag[k];
    }
    Some(x)
}

/// Eigen-pairs of the symmetric 2×2 `[[a, b], [b, c]]`: `(λ1 >= λ2, unit eigenvector of λ1)`.
fn symmetric_eigen2(a: f64, b: f64, c: f64) -> (f64, f64, [f64; 2]) {
    let m = 0.5 * (a + c);
    let d = (0.25 * (a - c) * (a - c) + b * b).sqrt();
    let theta = 0.5 * (2.0 * b).atan2(a - c);
    (m + d, m - d, [theta.cos(), theta.sin()])
}

fn jet_vertex(
    mesh: &SurfaceMesh,
    topo: &Topology,
    sums: &VertexSums,
    v: usize,
    degree: u32,
    hood: Neighborhood,
    s: &mut JetScratch,
) -> Estimate {
    let mut e = Estimate::default();
    let n = normalize(sums.normal);
    if n == [0.0; 3] {
        e.flags |= FLAG_DEGENERATE;
        return e;
    }
    gather(mesh, topo, v, hood, s);
    let (t1, t2) = tangent_basis(n);
    let pv = mesh.positions[v];
    let m = s.points.len();
    let mut h: f64 = 0.0;
    for &w in &s.points {
        h = h.max(norm(sub(mesh.positions[w as usize], pv)));
    }
    if !(h > 0.0) || !h.is_finite() {
        e.flags |= FLAG_DEGENERATE;
        return e;
    }
    let inv_h = 1.0 / h;
    let mut coeffs = None;
    let mut used = degree;
    while used >= 2 {
        let cols = n_coefficients(used);
        if m >= cols {
            s.matrix.clear();
            s.rhs.clear();
            for &w in &s.points {
                let d = sub(mesh.positions[w as usize], pv);
                let (x, y, z) = (dot(d, t1) * inv_h, dot(d, t2) * inv_h, dot(d, n) * inv_h);
                let (mut xp, mut yp) = ([1.0; 5], [1.0; 5]);
                for k in 1..=used as usize {
                    xp[k] = xp[k - 1] * x;
                    yp[k] = yp[k - 1] * y;
                }
                for k in 1..=used as usize {
                    for j in 0..=k {
                        s.matrix.push(xp[k - j] * yp[j]);
                    }
                }
                s.rhs.push(z);
            }
            if let Some(c) = least_squares(&mut s.matrix, &mut s.rhs, m, cols) {
                coeffs = Some(c);
                break;
            }
        }
        used -= 1;
    }
    let Some(c) = coeffs else {
        e.flags |= FLAG_DEGENERATE;
        return e;
    };
    if used < degree {
        e.flags |= FLAG_REDUCED_DEGREE;
    }
    // monomials x, y, x², xy, y², ...; scaled back to lengths
    let (fx, fy) = (c[0], c[1]);
    let (fxx, fxy, fyy) = (2.0 * c[2] * inv_h, c[3] * inv_h, 2.0 * c[4] * inv_h);
    let w = (1.0 + fx * fx + fy * fy).sqrt();
    // first fundamental form I and the second against −N (so convex is positive)
    let (ee, ff, gg) = (1.0 + fx * fx, fx * fy, 1.0 + fy * fy);
    let (l, mm, nn) = (-fxx / w, -fxy / w, -fyy / w);
    // generalized eigenproblem II x = λ I x via Cholesky of I
    let l11 = ee.sqrt();
    let l21 = ff / l11;
    let l22 = (gg - l21 * l21).max(1e-300).sqrt();
    // C = L⁻¹ II L⁻ᵀ
    let (i11, i21, i22) = (1.0 / l11, -l21 / (l11 * l22), 1.0 / l22); // L⁻¹ lower-triangular
    let a11 = i11 * i11 * l;
    let a12 = i11 * (i21 * l + i22 * mm);
    let a22 = i21 * i21 * l + 2.0 * i21 * i22 * mm + i22 * i22 * nn;
    let (k1, k2, y) = symmetric_eigen2(a11, a12, a22);
    // x = L⁻ᵀ y
    let x1 = i22 * y[1];
    let x0 = i11 * y[0] + i21 * y[1];
    let tangent = add(
        add(scale(t1, x0), scale(t2, x1)),
        scale(n, x0 * fx + x1 * fy),
    );
    let jet_normal = normalize(add(add(scale(t1, -fx), scale(t2, -fy)), n));
    e.k1 = k1;
    e.k2 = k2;
    e.mean = 0.5 * (k1 + k2);
    e.gaussian = k1 * k2;
    e.normal = if jet_normal == [0.0; 3] {
        n
    } else {
        jet_normal
    };
    e.dir1 = normalize(sub(tangent, scale(e.normal, dot(tangent, e.normal))));
    if e.dir1 == [0.0; 3] || !(k1.is_finite() && k2.is_finite()) {
        return Estimate {
            flags: FLAG_DEGENERATE,
            ..Default::default()
        };
    }
    e
}

// ---------------------------------------------------------------------------------------------
// Driver

fn check_input(mesh: &SurfaceMesh, options: &CurvatureOptions) -> Result<()> {
    mesh.check_indices()?;
    if let Some(v) = mesh
        .positions
        .iter()
        .position(|p| !p.iter().all(|x| x.is_finite()))
    {
        return Err(Error::InvalidMesh(format!(
            "vertex {v} has a non-finite coordinate: curvature needs finite positions (repair or drop the vertex)"
        )));
    }
    if !(2..=4).contains(&options.degree) {
        return Err(Error::InvalidArgument(format!(
            "jet degree must be 2, 3 or 4, got {}",
            options.degree
        )));
    }
    match options.neighborhood {
        Neighborhood::Rings(0) => {
            return Err(Error::InvalidArgument(
                "rings must be at least 1".to_string(),
            ))
        }
        Neighborhood::Radius(r) if !(r > 0.0 && r.is_finite()) => {
            return Err(Error::InvalidArgument(format!(
                "radius must be a positive length, got {r}"
            )))
        }
        _ => {}
    }
    Ok(())
}

/// Estimate per-vertex curvature of `mesh`.
///
/// # Errors
/// [`Error::InvalidMesh`] / [`Error::IndexOutOfRange`] for inconsistent arrays or non-finite
/// coordinates; [`Error::InvalidArgument`] for a degree outside 2–4, zero rings or a radius that
/// is not a positive length.
///
/// # Conventions
/// See the module documentation: outward normals, convex positive by default, 1/length.
///
/// # Examples
/// ```
/// use cellmesh_core::algo::curvature::{curvature, CurvatureOptions};
/// use cellmesh_core::shapes::icosphere;
/// let (c, report) = curvature(&icosphere(2.0, 4), &CurvatureOptions::default()).unwrap();
/// assert!(c.mean.iter().all(|h| (h - 0.5).abs() < 0.01));
/// assert!((report.total_gaussian_curvature - 4.0 * std::f64::consts::PI).abs() < 1e-9);
/// ```
pub fn curvature(
    mesh: &SurfaceMesh,
    options: &CurvatureOptions,
) -> Result<(Curvature, CurvatureReport)> {
    check_input(mesh, options)?;
    let topo = Topology::build(mesh);
    let sums = &topo.sums;
    let n = mesh.n_vertices();
    let estimates: Vec<Estimate> = (0..n)
        .into_par_iter()
        .map_init(JetScratch::default, |scratch, v| {
            let f = topo.flags[v];
            if f & (FLAG_UNREFERENCED | FLAG_NONMANIFOLD | FLAG_DEGENERATE) != 0 {
                return Estimate {
                    flags: FLAG_FILLED,
                    normal: normalize(sums[v].normal),
                    ..Default::default()
                };
            }
            let use_jet = options.method == CurvatureMethod::Jets || f & FLAG_BOUNDARY != 0;
            let mut e = if use_jet {
                jet_vertex(
                    mesh,
                    &topo,
                    &sums[v],
                    v,
                    options.degree,
                    options.neighborhood,
                    scratch,
                )
            } else {
                mdsb_vertex(mesh, &topo, &sums[v], v)
            };
            if e.flags & FLAG_DEGENERATE != 0 {
                e.flags |= FLAG_FILLED;
                e.normal = normalize(sums[v].normal);
            }
            e
        })
        .collect();
    let mut flags: Vec<u8> = (0..n).map(|v| topo.flags[v] | estimates[v].flags).collect();
    for v in 0..n {
        if flags[v] & (FLAG_UNREFERENCED | FLAG_NONMANIFOLD) != 0 {
            flags[v] |= FLAG_FILLED;
        }
    }
    let area: Vec<f64> = sums.iter().map(|s| s.area).collect();
    let mut fields = Fields {
        mean: estimates.par_iter().map(|e| e.mean).collect(),
        gaussian: estimates.par_iter().map(|e| e.gaussian).collect(),
        k1: estimates.par_iter().map(|e| e.k1).collect(),
        k2: estimates.par_iter().map(|e| e.k2).collect(),
        dir1: estimates.par_iter().map(|e| e.dir1).collect(),
        normal: estimates.par_iter().map(|e| e.normal).collect(),
    };
    fill_invalid(&topo, &area, &flags, &mut fields);
    for _ in 0..options.smoothing_iterations {
        smooth_once(&topo, &area, &flags, &mut fields);
    }
    // the convention, then dir2 = normal × dir1
    if options.sign == CurvatureSign::ConvexNegative {
        for v in 0..n {
            let (k1, k2) = (fields.k1[v], fields.k2[v]);
            fields.k1[v] = -k2;
            fields.k2[v] = -k1;
            fields.mean[v] = -fields.mean[v];
            fields.dir1[v] = cross(fields.normal[v], fields.dir1[v]);
        }
    }
    let dir2: Vec<Vec3> = (0..n)
        .map(|v| cross(fields.normal[v], fields.dir1[v]))
        .collect();
    for v in 0..n {
        if flags[v] & FLAG_UNREFERENCED != 0 {
            fields.normal[v] = [0.0; 3];
            fields.dir1[v] = [0.0; 3];
        }
    }
    let count = |bit: u8| flags.iter().filter(|&&f| f & bit != 0).count();
    let total_angle_defect: f64 = (0..n)
        .filter(|&v| flags[v] & FLAG_UNREFERENCED == 0)
        .map(|v| {
            let full = if flags[v] & FLAG_BOUNDARY != 0 {
                std::f64::consts::PI
            } else {
                2.0 * std::f64::consts::PI
            };
            full - sums[v].angle_sum
        })
        .sum();
    let minmax = |x: &[f64]| {
        x.iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &y| {
                (a.min(y), b.max(y))
            })
    };
    let (mean_min, mean_max) = minmax(&fields.mean);
    let (gaussian_min, gaussian_max) = minmax(&fields.gaussian);
    let finite_or_zero = |x: f64| if x.is_finite() { x } else { 0.0 };
    let report = CurvatureReport {
        method: options.method,
        sign: options.sign,
        degree: options.degree,
        smoothing_iterations: options.smoothing_iterations,
        n_vertices: n,
        n_boundary_vertices: count(FLAG_BOUNDARY),
        n_degenerate_vertices: count(FLAG_DEGENERATE),
        n_nonmanifold_vertices: count(FLAG_NONMANIFOLD),
        n_unreferenced_vertices: count(FLAG_UNREFERENCED),
        n_reduced_degree_vertices: count(FLAG_REDUCED_DEGREE),
        n_filled_vertices: count(FLAG_FILLED),
        area: area.iter().sum(),
        total_gaussian_curvature: (0..n).map(|v| fields.gaussian[v] * area[v]).sum(),
        total_angle_defect,
        euler_characteristic: topo.euler_characteristic,
        mean_min: finite_or_zero(mean_min),
        mean_max: finite_or_zero(mean_max),
        gaussian_min: finite_or_zero(gaussian_min),
        gaussian_max: finite_or_zero(gaussian_max),
    };
    Ok((
        Curvature {
            k1: fields.k1,
            k2: fields.k2,
            mean: fields.mean,
            gaussian: fields.gaussian,
            dir1: fields.dir1,
            dir2,
            normal: fields.normal,
            area,
            flags,
        },
        report,
    ))
}

struct Fields {
    mean: Vec<f64>,
    gaussian: Vec<f64>,
    k1: Vec<f64>,
    k2: Vec<f64>,
    dir1: Vec<Vec3>,
    normal: Vec<Vec3>,
}

/// Give each `FLAG_FILLED` vertex the area-weighted average of its already valid neighbours,
/// growing inwards over clusters of invalid vertices (Jacobi rounds, deterministic); vertices
/// with no valid vertex in reach keep zeros.
fn fill_invalid(topo: &Topology, area: &[f64], flags: &[u8], f: &mut Fields) {
    let n = flags.len();
    let mut valid: Vec<bool> = (0..n).map(|v| flags[v] & FLAG_FILLED == 0).collect();
    loop {
        let updates: Vec<(usize, f64, f64, Vec3)> = (0..n)
            .into_par_iter()
            .filter(|&v| !valid[v] && flags[v] & FLAG_UNREFERENCED == 0)
            .filter_map(|v| {
                let (mut w, mut h, mut k, mut d) = (0.0, 0.0, 0.0, [0.0; 3]);
                let mut any = false;
                for &u in topo.neighbors_of(v) {
                    let u = u as usize;
                    if !valid[u] {
                        continue;
                    }
                    any = true;
                    let a = area[u].max(1e-300);
                    w += a;
                    h += a * f.mean[u];
                    k += a * f.gaussian[u];
                    let du = f.dir1[u];
                    d = add(d, scale(du, if dot(du, d) < 0.0 { -a } else { a }));
                }
                any.then(|| (v, h / w, k / w, d))
            })
            .collect();
        if updates.is_empty() {
            break;
        }
        for (v, h, k, d) in updates {
            f.mean[v] = h;
            f.gaussian[v] = k;
            let (k1, k2) = principal_from_mean_gaussian(h, k);
            f.k1[v] = k1;
            f.k2[v] = k2;
            f.dir1[v] = tangent_direction(f.normal[v], d);
            valid[v] = true;
        }
    }
    for v in 0..n {
        if !valid[v] && flags[v] & FLAG_UNREFERENCED == 0 {
            f.dir1[v] = tangent_direction(f.normal[v], [0.0; 3]);
        }
    }
}

/// `d` projected onto the plane of `normal` and normalized; a fixed tangent when that vanishes.
fn tangent_direction(normal: Vec3, d: Vec3) -> Vec3 {
    let t = normalize(sub(d, scale(normal, dot(d, normal))));
    if t != [0.0; 3] {
        return t;
    }
    if normal == [0.0; 3] {
        return [0.0; 3];
    }
    tangent_basis(normal).0
}

/// One Jacobi round of area-weighted averaging over each vertex's closed one-ring.
fn smooth_once(topo: &Topology, area: &[f64], flags: &[u8], f: &mut Fields) {
    let n = flags.len();
    let new: Vec<(f64, f64, Vec3)> = (0..n)
        .into_par_iter()
        .map(|v| {
            if flags[v] & FLAG_UNREFERENCED != 0 {
                return (f.mean[v], f.gaussian[v], f.dir1[v]);
            }
            let own = f.dir1[v];
            let a0 = area[v].max(1e-300);
            let (mut w, mut h, mut k) = (a0, a0 * f.mean[v], a0 * f.gaussian[v]);
            let mut d = scale(own, a0);
            for &u in topo.neighbors_of(v) {
                let u = u as usize;
                let a = area[u].max(1e-300);
                w += a;
                h += a * f.mean[u];
                k += a * f.gaussian[u];
                let du = f.dir1[u];
                d = add(d, scale(du, if dot(du, own) < 0.0 { -a } else { a }));
            }
            (h / w, k / w, tangent_direction(f.normal[v], d))
        })
        .collect();
    for (v, (h, k, d)) in new.into_iter().enumerate() {
        f.mean[v] = h;
        f.gaussian[v] = k;
        let (k1, k2) = principal_from_mean_gaussian(h, k);
        f.k1[v] = k1;
        f.k2[v] = k2;
        f.dir1[v] = d;
    }
}

// ---------------------------------------------------------------------------------------------
// Umbilics

/// Options of [`umbilics`].
#[derive(Debug, Clone, PartialEq)]
pub struct UmbilicOptions {
    /// How the curvature is estimated (default: jets of degree 2 over 2 rings).
    pub curvature: CurvatureOptions,
    /// A vertex is a candidate when `(k1 − k2) / (|k1| + |k2|)` is at most this and a local
    /// minimum over its one-ring (default 0.1).
    pub max_relative_anisotropy: f64,
    /// Rings of the loop around a candidate along which the index of the principal direction
    /// field is measured (default 2).
    pub index_rings: u32,
    /// Candidates closer than this to a better one are merged into it; `None` (default) is
    /// 4 × the mean edge length.
    pub min_separation: Option<f64>,
}

impl Default for UmbilicOptions {
    fn default() -> Self {
        UmbilicOptions {
            curvature: CurvatureOptions {
                method: CurvatureMethod::Jets,
                ..Default::default()
            },
            max_relative_anisotropy: 0.1,
            index_rings: 2,
            min_separation: None,
        }
    }
}

/// One umbilic found by [`umbilics`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Umbilic {
    pub vertex: u32,
    pub position: Vec3,
    /// `(k1 − k2) / (|k1| + |k2|)` at the vertex.
    pub relative_anisotropy: f64,
    /// Index of the `dir1` line field along the loop around the vertex: ±1/2 at a generic
    /// umbilic (+1/2 for the "lemon" and "monstar" types, −1/2 for the "star").
    pub index: f64,
}

/// Find umbilics: isolated points where `k1 = k2`.
///
/// Candidates are vertices whose relative anisotropy is a strict local minimum (ties broken by
/// vertex id) below [`UmbilicOptions::max_relative_anisotropy`]; a candidate is kept when the
/// principal direction field turns by ±π (index ±1/2) along the boundary loop of its
/// `index_rings`-ring and the mean anisotropy on that loop is above twice its own and above
/// 10⁻³ (so a patch that is umbilic everywhere, like a sphere, yields nothing), and candidates within `min_separation` of a kept one with a lower
/// anisotropy are merged into it. Boundary, flagged and non-disc neighbourhoods are skipped.
/// Returned sorted by anisotropy, then vertex id.
///
/// # Errors
/// As [`curvature`]; [`Error::InvalidArgument`] for `index_rings == 0` or a negative separation.
pub fn umbilics(mesh: &SurfaceMesh, options: &UmbilicOptions) -> Result<Vec<Umbilic>> {
    if options.index_rings == 0 {
        return Err(Error::InvalidArgument(
            "index_rings must be at least 1".to_string(),
        ));
    }
    if let Some(s) = options.min_separation {
        if !(s >= 0.0 && s.is_finite()) {
            return Err(Error::InvalidArgument(format!(
                "min_separation must be a non-negative length, got {s}"
            )));
        }
    }
    let (c, _) = curvature(mesh, &options.curvature)?;
    let topo = Topology::build(mesh);
    let n = mesh.n_vertices();
    let aniso: Vec<f64> = (0..n)
        .map(|v| {
            let s = c.k1[v].abs() + c.k2[v].abs();
            if s > 0.0 {
                (c.k1[v] - c.k2[v]) / s
            } else {
                0.0
            }
        })
        .collect();
    let bad = FLAG_BOUNDARY | FLAG_FILLED | FLAG_NONMANIFOLD | FLAG_UNREFERENCED;
    let mut found: Vec<Umbilic> = (0..n)
        .into_par_iter()
        .filter(|&v| c.flags[v] & bad == 0 && aniso[v] <= options.max_relative_anisotropy)
        .filter(|&v| {
            topo.neighbors_of(v)
                .iter()
                .all(|&u| (aniso[v], v) < (aniso[u as usize], u as usize))
        })
        .filter_map(|v| {
            let (index, loop_anisotropy) =
                direction_index(mesh, &topo, &c, &aniso, v, options.index_rings)?;
            // a half turn of the direction field, and an anisotropy that grows away from the
            // vertex (where it is noise everywhere, as on a sphere, nothing is isolated)
            let half_turn = (index.abs() - 0.5).abs() < 0.2;
            let isolated = loop_anisotropy > (2.0 * aniso[v]).max(MIN_LOOP_ANISOTROPY);
            (half_turn && isolated).then_some(Umbilic {
                vertex: v as u32,
                position: mesh.positions[v],
                relative_anisotropy: aniso[v],
                index,
            })
        })
        .collect();
    found.sort_by(|a, b| {
        a.relative_anisotropy
            .total_cmp(&b.relative_anisotropy)
            .then(a.vertex.cmp(&b.vertex))
    });
    let separation = options.min_separation.unwrap_or_else(|| {
        let mut total = 0.0;
        let mut count = 0usize;
        for v in 0..n {
            for &u in topo.neighbors_of(v) {
                if (u as usize) > v {
                    total += norm(sub(mesh.positions[u as usize], mesh.positions[v]));
                    count += 1;
                }
            }
        }
        if count > 0 {
            4.0 * total / count as f64
        } else {
            0.0
        }
    });
    let mut kept: Vec<Umbilic> = Vec::new();
    for u in found {
        if kept
            .iter()
            .all(|k| norm(sub(k.position, u.position)) >= separation)
        {
            kept.push(u);
        }
    }
    Ok(kept)
}

/// Below this mean relative anisotropy around a candidate, its neighbourhood counts as umbilic
/// everywhere (a sphere-like patch), not as an isolated umbilic.
const MIN_LOOP_ANISOTROPY: f64 = 1e-3;

/// Index of the `dir1` line field along the boundary loop of `v`'s `rings`-ring disc and the
/// mean relative anisotropy on that loop; `None` when that boundary is not one loop.
fn direction_index(
    mesh: &SurfaceMesh,
    topo: &Topology,
    c: &Curvature,
    aniso: &[f64],
    v: usize,
    rings: u32,
) -> Option<(f64, f64)> {
    let mut s = JetScratch::default();
    gather(mesh, topo, v, Neighborhood::Rings(rings), &mut s);
    let inside = |w: u32| s.points.contains(&w);
    // directed boundary edges of the faces whose corners are all inside
    let mut next: Vec<(u32, u32)> = Vec::new();
    let mut faces: Vec<u32> = Vec::new();
    for &w in &s.points {
        for &f in topo.vertex_faces.of(w as usize) {
            let t = mesh.faces[f as usize];
            if t.iter().all(|&x| inside(x)) && !faces.contains(&f) {
                faces.push(f);
            }
        }
    }
    for &f in &faces {
        let t = mesh.faces[f as usize];
        for i in 0..3 {
            let (a, b) = (t[i], t[(i + 1) % 3]);
            let twin = faces.iter().any(|&g| {
                let u = mesh.faces[g as usize];
                (0..3).any(|j| u[j] == b && u[(j + 1) % 3] == a)
            });
            if !twin {
                next.push((a, b));
            }
        }
    }
    if next.len() < 3 {
        return None;
    }
    next.sort_unstable();
    if next.windows(2).any(|w| w[0].0 == w[1].0) {
        return None;
    }
    let start = next[0].0;
    let mut loop_vertices = vec![start];
    let mut cur = start;
    loop {
        let i = next.binary_search_by(|e| e.0.cmp(&cur)).ok()?;
        cur = next[i].1;
        if cur == start {
            break;
        }
        loop_vertices.push(cur);
        if loop_vertices.len() > next.len() {
            return None;
        }
    }
    if loop_vertices.len() != next.len() {
        return None;
    }
    let nrm = c.normal[v];
    let (t1, t2) = tangent_basis(nrm);
    let angle = |w: u32| {
        let d = c.dir1[w as usize];
        dot(d, t2).atan2(dot(d, t1))
    };
    let mut total = 0.0;
    let k = loop_vertices.len();
    for i in 0..k {
        let (a, b) = (angle(loop_vertices[i]), angle(loop_vertices[(i + 1) % k]));
        let mut d = b - a;
        // a line field: wrap into (−π/2, π/2]
        while d > std::f64::consts::FRAC_PI_2 {
            d -= std::f64::consts::PI;
        }
        while d <= -std::f64::consts::FRAC_PI_2 {
            d += std::f64::consts::PI;
        }
        total += d;
    }
    let loop_anisotropy = loop_vertices
        .iter()
        .map(|&w| aniso[w as usize])
        .sum::<f64>()
        / k as f64;
    Some((total / (2.0 * std::f64::consts::PI), loop_anisotropy))
}
