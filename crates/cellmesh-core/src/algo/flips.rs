//! Angle-improving edge flips.
//!
//! An interior edge `a–b` between the triangles `(a, b, c)` and `(b, a, d)` is replaced by `c–d`
//! when that improves the triangles by the chosen [`FlipCriterion`]; sweeps over all edges repeat
//! until a sweep flips nothing or `max_sweeps` is reached.
//!
//! # Conventions
//! - Flips never change the vertices, so the topology (Euler characteristic, Betti numbers) and
//!   the vertex positions are unchanged by construction; the faces keep their markers.
//! - Never flipped: boundary edges; edges between faces of different markers (marker boundaries
//!   stay where they are); edges whose dihedral angle (between the two face normals) exceeds
//!   `feature_angle_deg` (ridges stay); flips that would duplicate an edge `c–d` or drop a vertex
//!   below valence 3; flips whose new faces are degenerate (zero area), turn over, or whose normals
//!   deviate from the mean of the old ones by more than `max_normal_change_deg`.
//! - Deterministic: each sweep judges every edge in parallel on the state at its start, then
//!   applies the flips in ascending edge id (the input's sorted edge order), judging each again
//!   on the current state first; an edge that only becomes worth flipping through a flip of the
//!   same sweep waits for the next one. Later sweeps judge only the edges of faces that a flip
//!   changed. The result does not depend on the thread count.
//!
//! # References
//! C. T. Lee et al., GAMer 2, PLoS Comput. Biol. 16(4) (2020), Methods, "Feature preserving mesh
//! smoothing" ("conventional angle based edge flipping"); J. R. Shewchuk, "Lecture notes on
//! Delaunay mesh generation" (1999) for the Delaunay criterion.

use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::geometry::{add, cross, dot, norm, scale, sub, Vec3};
use crate::mesh::{EdgeId, HalfedgeMesh, SurfaceMesh, VertexId};

/// When an edge is worth flipping.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FlipCriterion {
    /// Flip when the smallest of the six angles of the two triangles grows (its cosine drops by
    /// more than 1e-9, so no flip can undo another in the same state).
    #[default]
    MaxMinAngle,
    /// Flip when the two angles opposite the edge sum to more than π (the Delaunay criterion,
    /// with the same 1e-9 rad margin).
    Delaunay,
}

/// Options of [`flip_edges`].
#[derive(Debug, Clone, PartialEq)]
pub struct FlipOptions {
    /// Which flips improve the mesh. Default [`FlipCriterion::MaxMinAngle`].
    pub criterion: FlipCriterion,
    /// Maximum number of sweeps over all edges. Default 10.
    pub max_sweeps: usize,
    /// Edges whose two face normals differ by more than this (degrees) are features and never
    /// flipped; `None` flips across any dihedral angle. Default `Some(60.0)`.
    pub feature_angle_deg: Option<f64>,
    /// A flip is refused when a new face normal deviates from the mean old normal by more than
    /// this (degrees). Default 30.
    pub max_normal_change_deg: f64,
    /// When given (one entry per vertex), only edges with both ends selected are flipped.
    pub vertex_mask: Option<Vec<bool>>,
}

impl Default for FlipOptions {
    fn default() -> Self {
        FlipOptions {
            criterion: FlipCriterion::MaxMinAngle,
            max_sweeps: 10,
            feature_angle_deg: Some(60.0),
            max_normal_change_deg: 30.0,
            vertex_mask: None,
        }
    }
}

/// What [`flip_edges`] did.
///
/// The `skipped_*` counts are numbers of distinct edges refused for that reason at least once
/// (an edge keeps its id through flips). Boundary and marker-boundary edges are counted whether
/// or not a flip would have improved them (among the edges judged); the feature, non-manifold
/// and fold reasons only for flips that would have improved the mesh.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct FlipReport {
    pub flips: usize,
    pub sweeps: usize,
    pub skipped_boundary: usize,
    pub skipped_marker_boundary: usize,
    pub skipped_feature: usize,
    pub skipped_nonmanifold: usize,
    pub skipped_fold_or_degenerate: usize,
}

/// Flip edges of `mesh` to improve its angles. See the module documentation for the rules.
///
/// # Errors
/// [`Error::InvalidMesh`] when the mesh is not an oriented manifold (see
/// [`HalfedgeMesh::from_surface`]); [`Error::InvalidArgument`] for options out of range.
///
/// # Examples
/// ```
/// use cellmesh_core::algo::flips::{flip_edges, FlipOptions};
/// use cellmesh_core::shapes;
/// let (out, report) = flip_edges(&shapes::icosphere(1.0, 2), &FlipOptions::default()).unwrap();
/// assert_eq!(out.n_faces(), 320);
/// assert!(report.sweeps >= 1);
/// ```
pub fn flip_edges(mesh: &SurfaceMesh, options: &FlipOptions) -> Result<(SurfaceMesh, FlipReport)> {
    let mut h = HalfedgeMesh::from_surface(mesh)?;
    let report = flip_edges_in(&mut h, options)?;
    Ok((h.to_surface(), report))
}

/// [`flip_edges`] on a halfedge mesh, in place (`vertex_mask` is indexed by its vertex ids).
///
/// # Errors
/// [`Error::InvalidArgument`] for options out of range.
pub fn flip_edges_in(mesh: &mut HalfedgeMesh, options: &FlipOptions) -> Result<FlipReport> {
    let all = (0..mesh.edge_capacity() as u32).collect();
    flip_edges_from(mesh, all, options)
}

/// [`flip_edges_in`] whose first sweep judges only `edges` (ascending edge ids); later sweeps
/// judge the edges of the faces a flip changed, as always. For callers that know where the mesh
/// changed (decimation flips only around the faces it created).
///
/// # Errors
/// [`Error::InvalidArgument`] for options out of range or an edge id out of range.
pub fn flip_edges_from(
    mesh: &mut HalfedgeMesh,
    edges: Vec<u32>,
    options: &FlipOptions,
) -> Result<FlipReport> {
    flip_edges_tracked(mesh, edges, options, &mut Vec::new())
}

/// [`flip_edges_from`] that also appends the id of every flipped edge to `flipped`, in the
/// order of the flips (an edge flipped twice is listed twice). A flip changes only the two
/// faces of its edge.
pub(crate) fn flip_edges_tracked(
    mesh: &mut HalfedgeMesh,
    edges: Vec<u32>,
    options: &FlipOptions,
    flipped_edges: &mut Vec<u32>,
) -> Result<FlipReport> {
    if let Some(&e) = edges.iter().find(|&&e| e as usize >= mesh.edge_capacity()) {
        return Err(Error::InvalidArgument(format!(
            "edge {e} is out of range ({} edges)",
            mesh.edge_capacity()
        )));
    }
    if !(options.max_normal_change_deg > 0.0 && options.max_normal_change_deg <= 180.0) {
        return Err(Error::InvalidArgument(format!(
            "max_normal_change_deg must be in (0, 180], got {}",
            options.max_normal_change_deg
        )));
    }
    if let Some(a) = options.feature_angle_deg {
        if !(0.0..=180.0).contains(&a) {
            return Err(Error::InvalidArgument(format!(
                "feature_angle_deg must be in [0, 180], got {a}"
            )));
        }
    }
    if let Some(mask) = &options.vertex_mask {
        if mask.len() != mesh.vertex_capacity() {
            return Err(Error::InvalidArgument(format!(
                "vertex_mask has {} entries for {} vertices",
                mask.len(),
                mesh.vertex_capacity()
            )));
        }
    }
    let cos_feature = options.feature_angle_deg.map(|a| a.to_radians().cos());
    let cos_change = options.max_normal_change_deg.to_radians().cos();
    let mut report = FlipReport::default();
    let ne = mesh.edge_capacity();
    let mut counted = vec![0u8; ne];
    let mut count = |report: &mut FlipReport, e: usize, reason: Refusal| {
        let bit = 1u8 << (reason as u8);
        if counted[e] & bit == 0 {
            counted[e] |= bit;
            match reason {
                Refusal::Boundary => report.skipped_boundary += 1,
                Refusal::Marker => report.skipped_marker_boundary += 1,
                Refusal::Feature => report.skipped_feature += 1,
                Refusal::NonManifold => report.skipped_nonmanifold += 1,
                Refusal::Fold => report.skipped_fold_or_degenerate += 1,
            }
        }
    };
    let mask = options.vertex_mask.as_deref();
    // edges to judge: all in the first sweep, then those of the faces a flip changed
    let mut dirty = edges;
    let mut marked = EdgeSet::new(ne);
    for _ in 0..options.max_sweeps {
        if dirty.is_empty() {
            break;
        }
        report.sweeps += 1;
        // verdicts on the state at the start of the sweep, in parallel (only the edges that
        // are not kept, in ascending edge id) ...
        let he = &*mesh;
        let verdicts: Vec<(u32, Verdict)> = dirty
            .par_iter()
            .filter_map(|&e| {
                let edge = EdgeId(e);
                if he.is_edge_deleted(edge) {
                    return None;
                }
                if let Some(mask) = mask {
                    let [a, b] = he.edge_vertices(edge);
                    if !mask[a.idx()] || !mask[b.idx()] {
                        return None;
                    }
                }
                match evaluate(he, edge, options, cos_feature, cos_change) {
                    Verdict::Keep => None,
                    v => Some((e, v)),
                }
            })
            .collect();
        // ... then the flips in ascending edge id, each re-evaluated on the current state
        // (an earlier flip of the sweep may have changed its triangles)
        let mut flipped = 0;
        for (e, verdict) in verdicts {
            let edge = EdgeId(e);
            let verdict = match verdict {
                // unless a flip of this sweep changed the two triangles of `e`, its geometry
                // is the one it was judged on: only the connectivity preconditions may have
                // changed since (another flip may have joined c–d or lowered a valence),
                // and `flip` checks those
                Verdict::Flip if !marked.contains(e) => Verdict::Flip,
                Verdict::Flip => evaluate(mesh, edge, options, cos_feature, cos_change),
                other => other,
            };
            match verdict {
                Verdict::Keep => {}
                Verdict::Refuse(r) => count(&mut report, e as usize, r),
                Verdict::Flip => {
                    if mesh.flip(edge).is_err() {
                        // `flip` refuses exactly what `flip_obstacle` names
                        count(&mut report, e as usize, Refusal::NonManifold);
                        continue;
                    }
                    flipped += 1;
                    flipped_edges.push(e);
                    marked.insert(e);
                    for side in [edge.halfedge(0), edge.halfedge(1)] {
                        let n = mesh.next(side);
                        marked.insert(n.edge().0);
                        marked.insert(mesh.next(n).edge().0);
                    }
                }
            }
        }
        report.flips += flipped;
        marked.drain_into(&mut dirty);
    }
    debug_assert!(mesh.check().is_ok());
    Ok(report)
}

/// A set of edge ids (a bit per edge) that hands its members out in ascending order: the edges
/// of the faces the flips of a sweep changed, without sorting them.
pub(crate) struct EdgeSet {
    bits: Vec<u64>,
    /// Words with a bit set.
    words: Vec<u32>,
}

impl EdgeSet {
    pub(crate) fn new(n: usize) -> Self {
        EdgeSet {
            bits: vec![0; n.div_ceil(64)],
            words: Vec::new(),
        }
    }

    #[inline]
    pub(crate) fn insert(&mut self, e: u32) {
        let w = &mut self.bits[(e >> 6) as usize];
        if *w == 0 {
            self.words.push(e >> 6);
        }
        *w |= 1u64 << (e & 63);
    }

    #[inline]
    pub(crate) fn contains(&self, e: u32) -> bool {
        self.bits[(e >> 6) as usize] & (1u64 << (e & 63)) != 0
    }

    /// Replace `out` by the members, ascending, and empty the set.
    pub(crate) fn drain_into(&mut self, out: &mut Vec<u32>) {
        out.clear();
        self.words.sort_unstable();
        for &w in &self.words {
            let mut bits = std::mem::take(&mut self.bits[w as usize]);
            while bits != 0 {
                out.push((w << 6) | bits.trailing_zeros());
                bits &= bits - 1;
            }
        }
        self.words.clear();
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Refusal {
    Boundary = 0,
    Marker = 1,
    Feature = 2,
    NonManifold = 3,
    Fold = 4,
}

enum Verdict {
    Keep,
    Refuse(Refusal),
    Flip,
}

/// Largest corner cosine of a triangle with squared side lengths `x, y, z`, 1 for a degenerate
/// one. The smallest angle lies opposite the shortest side `s`, `cos = (u + v − s) / (2 √(u v))`
/// (law of cosines: one square root per triangle), and is below 90°, where the cosine
/// decreases, so comparing these compares the smallest angles without any trigonometry.
#[inline]
fn max_cosine_sides(x: f64, y: f64, z: f64) -> f64 {
    let (s, u, v) = if x <= y && x <= z {
        (x, y, z)
    } else if y <= z {
        (y, z, x)
    } else {
        (z, x, y)
    };
    let d = 2.0 * (u * v).sqrt();
    if d > 0.0 {
        ((u + v - s) / d).min(1.0)
    } else {
        1.0
    }
}

/// Angle at `p` in triangle `p q r`.
fn angle_at(p: Vec3, q: Vec3, r: Vec3) -> f64 {
    let (u, v) = (sub(q, p), sub(r, p));
    norm(cross(u, v)).atan2(dot(u, v))
}

fn unit(v: Vec3) -> Option<Vec3> {
    let l = norm(v);
    (l > 0.0 && l.is_finite()).then(|| scale(v, 1.0 / l))
}

/// True when triangle `abc` has an area that is zero relative to its longest edge.
fn is_degenerate(a: Vec3, b: Vec3, c: Vec3) -> bool {
    let n = norm(cross(sub(b, a), sub(c, a)));
    let l2 = dot(sub(b, a), sub(b, a))
        .max(dot(sub(c, b), sub(c, b)))
        .max(dot(sub(a, c), sub(a, c)));
    !(n > 1e-12 * l2)
}

const MARGIN: f64 = 1e-9;

/// The max-min angle criterion for the edge `a–b` between the triangles `(a, b, c)` and
/// `(b, a, d)`: true when flipping it to `c–d` grows the smallest of the six angles (its
/// cosine drops by more than [`MARGIN`]); [`evaluate`]'s test.
#[inline]
fn max_min_improves(pa: Vec3, pb: Vec3, pc: Vec3, pd: Vec3) -> bool {
    // the six squared edge lengths of the quad and its two diagonals
    let l2 = |p: Vec3, q: Vec3| {
        let d = sub(q, p);
        dot(d, d)
    };
    let (ab, bc, ca, ad, db, cd) = (
        l2(pa, pb),
        l2(pb, pc),
        l2(pc, pa),
        l2(pa, pd),
        l2(pd, pb),
        l2(pc, pd),
    );
    let before = max_cosine_sides(ab, bc, ca).max(max_cosine_sides(ab, ad, db));
    // `after` is the larger of the two new triangles' values: when the first does not
    // improve on `before`, the second need not be computed
    let after0 = max_cosine_sides(ad, cd, ca);
    after0 < before - MARGIN && after0.max(max_cosine_sides(bc, cd, db)) < before - MARGIN
}

fn evaluate(
    mesh: &HalfedgeMesh,
    e: EdgeId,
    options: &FlipOptions,
    cos_feature: Option<f64>,
    cos_change: f64,
) -> Verdict {
    if mesh.is_boundary_edge(e) {
        return Verdict::Refuse(Refusal::Boundary);
    }
    let h = e.halfedge(0);
    let t = h.twin();
    let (f0, f1) = (mesh.face(h), mesh.face(t));
    if mesh.marker(f0) != mesh.marker(f1) {
        return Verdict::Refuse(Refusal::Marker);
    }
    let a: VertexId = mesh.from_vertex(h);
    let b = mesh.to_vertex(h);
    let c = mesh.to_vertex(mesh.next(h));
    let d = mesh.to_vertex(mesh.next(t));
    let (pa, pb, pc, pd) = (
        mesh.position(a),
        mesh.position(b),
        mesh.position(c),
        mesh.position(d),
    );
    let margin = MARGIN;
    let improves = match options.criterion {
        FlipCriterion::MaxMinAngle => max_min_improves(pa, pb, pc, pd),
        FlipCriterion::Delaunay => {
            angle_at(pc, pa, pb) + angle_at(pd, pb, pa) > std::f64::consts::PI + margin
        }
    };
    if !improves {
        return Verdict::Keep;
    }
    let n0 = unit(cross(sub(pb, pa), sub(pc, pa)));
    let n1 = unit(cross(sub(pa, pb), sub(pd, pb)));
    if let (Some(cf), Some(n0), Some(n1)) = (cos_feature, n0, n1) {
        if dot(n0, n1) < cf {
            return Verdict::Refuse(Refusal::Feature);
        }
    }
    if mesh.flip_obstacle(e).is_some() {
        return Verdict::Refuse(Refusal::NonManifold);
    }
    // new faces (a, d, c) and (b, c, d)
    if is_degenerate(pa, pd, pc) || is_degenerate(pb, pc, pd) {
        return Verdict::Refuse(Refusal::Fold);
    }
    let mean = match (n0, n1) {
        (Some(x), Some(y)) => unit(add(x, y)),
        (Some(x), None) | (None, Some(x)) => Some(x),
        (None, None) => None,
    };
    let Some(mean) = mean else {
        return Verdict::Refuse(Refusal::Fold);
    };
    let m0 = unit(cross(sub(pd, pa), sub(pc, pa)));
    let m1 = unit(cross(sub(pc, pb), sub(pd, pb)));
    match (m0, m1) {
        (Some(m0), Some(m1))
            if dot(m0, mean) > 0.0
                && dot(m1, mean) > 0.0
                && dot(m0, mean) >= cos_change
                && dot(m1, mean) >= cos_change => {}
        _ => return Verdict::Refuse(Refusal::Fold),
    }
    Verdict::Flip
}
