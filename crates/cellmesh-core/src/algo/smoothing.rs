//! Feature-preserving smoothing: angle-weighted vertex smoothing with local-structure-tensor
//! damping, and anisotropic normal-based smoothing.
//!
//! # Conventions
//! - **Jacobi updates.** Every iteration computes all new positions from the positions at the
//!   start of the iteration, in parallel; results are identical bit for bit for any number of
//!   threads.
//! - **Guards.** After an iteration's positions are proposed, every face whose normal would turn
//!   by more than 90° (`n_old · n_new ≤ 0`, an orientation reversal) or that would become
//!   degenerate (`2·area < 10⁻⁶ · longest edge²` and worse than before) has its moved vertices
//!   put back to where they were; this repeats until no face is bad. The reverted vertices are
//!   counted in [`SmoothReport::skipped_fold`] / [`SmoothReport::skipped_degenerate`]. The mesh
//!   is never left with a fold or a new degenerate face created by smoothing.
//! - **Angle guard.** With [`SmoothOptions::guard_min_angle`] /
//!   [`NormalSmoothOptions::guard_min_angle`] (default true), a face is bad too when its
//!   smallest angle would shrink (its largest corner cosine grows by more than 10⁻¹²) and end
//!   below `θ₀`, the smallest angle over the non-degenerate faces of the mesh at the start of
//!   the call; its moved vertices are put back in the same Jacobi loop
//!   ([`SmoothReport::skipped_angle`]). So the smoothing step of an iteration never lowers the
//!   mesh's smallest angle below `min(θ₀, smallest angle at the start of the iteration)`: the
//!   worst angle does not get worse (the volume correction below, a uniform offset along the
//!   normals, is not angle-guarded; its effect on angles is of second order).
//! - **Curves.** An edge is a *curve edge* when it is on an open boundary (one face), between two
//!   faces of different markers (a marker boundary), or — when
//!   [`SmoothOptions::feature_angle_deg`] is set — when the angle between its two face normals
//!   exceeds the feature angle. A vertex with exactly two curve edges slides along its curve: its
//!   update is projected onto the direction between its two curve neighbours and the result is
//!   put back onto the curve's original polyline, so the curve keeps its shape over any number
//!   of iterations; where the curve turns by more than [`CURVE_CORNER_DEG`] the vertex stays, so
//!   corners are not cut and a curve's length is kept. A
//!   vertex with one or more than two curve edges (a corner) does not move, nor does a vertex
//!   that only becomes a curve vertex after flips changed the feature edges (it has no original
//!   polyline).
//!   [`BoundaryMode::Fixed`] pins every vertex on an open or marker boundary instead.
//! - Vertices that do not move at all: those not used by any face, on a non-manifold edge or
//!   vertex, on a face with a repeated vertex id, with a non-finite coordinate, or masked out by
//!   `vertex_mask`. Faces and markers are never changed by smoothing itself (edge flips change
//!   faces, never the marker set).
//! - **Volume.** A *closed component* is a vertex-connected component of the faces in which
//!   every edge is used by exactly two faces traversing it in opposite directions (closed and
//!   consistently oriented) and no face repeats a vertex id; components are numbered in the
//!   order of their first face. With [`SmoothOptions::preserve_volume`] /
//!   [`NormalSmoothOptions::preserve_volume`] (default true), every closed component keeps the
//!   signed volume it had at the start of the call: after each iteration (after the guard) its
//!   volume `V` is summed about a fixed local centre and its **free** vertices (those that may
//!   move anywhere: not on a boundary, marker or feature curve, not fixed or masked out) move by
//!   one uniform offset `δ` along their unit area-weighted vertex normals, `δ = (V₀ − V) /
//!   Σ_free |∇_v V|` with `∇_v V = Σ_{f∋v} (b − a) × (c − a) / 6`, the first-order volume change
//!   per unit offset, refined by solving the exact volume `V(δ)`, a cubic in `δ`, by Newton's
//!   method; one such step usually brings the error to rounding level, and up to three are
//!   made until it is below `10⁻¹²` relative.
//!   Curve and fixed vertices are excluded, so curves stay on their polylines. A step that would
//!   fold or degenerate a face (the guard above, judged against the positions before the step)
//!   is halved, up to 6 times, and otherwise dropped for that component and iteration
//!   ([`SmoothReport::volume_corrections_skipped`]); the next iteration makes up for it. Open
//!   components are left alone. [`SmoothReport::max_volume_change`] gives the final largest
//!   relative change. [`restore_volumes`] applies the same correction against a reference mesh
//!   (e.g. after decimation).
//!
//! # References
//! C. T. Lee et al., "3D mesh processing using GAMer 2 to enable reaction-diffusion simulations
//! in realistic cellular geometries", PLoS Comput. Biol. 16(4) (2020), Methods, "Feature
//! preserving mesh smoothing" (angle-weighted smoothing and LST damping) and "Feature preserving
//! anisotropic normal-based smoothing"; Z. Yu, M. Holst, J. A. McCammon, "High-fidelity
//! geometric modeling for biomedical applications", Finite Elem. Anal. Des. 44 (2008);
//! T. Zhou, K. Shimada, "An angle-based approach to two-dimensional mesh smoothing" (2000).

// `!(x > 0.0)` is meant: it is true for NaN, which must take the degenerate branch.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use std::sync::atomic::{AtomicBool, Ordering};

use rayon::prelude::*;

use super::flips::{flip_edges_tracked, FlipOptions};
use super::lst::{
    add_outer, face_area_normal, face_area_normals, normalize_or_zero, rings_of, RingScratch, Sym3,
};
use crate::error::{Error, Result};
use crate::geometry::{add, cross, dist, dot, norm, scale, sub, Vec3};
use crate::mesh::{EdgeId, EdgeTable, FaceId, HalfedgeMesh, SurfaceMesh, VertexFaces, VertexId};

/// What vertices on open boundaries and marker boundaries may do.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum BoundaryMode {
    /// They do not move.
    Fixed,
    /// They move along their boundary curve only (the default).
    #[default]
    Slide,
}

/// Options of [`smooth`].
#[derive(Debug, Clone, PartialEq)]
pub struct SmoothOptions {
    /// Smoothing iterations (Jacobi sweeps). Default 10.
    pub iterations: usize,
    /// Size of the neighbourhood of the local structure tensor, in rings. Default 2.
    pub rings: usize,
    /// Damp each update with the local structure tensor, `x̂ = x + Σ_k (1 + λ_k)⁻¹ ((x̄ − x)·E_k) E_k`,
    /// which keeps vertices from moving across curved features. Default true.
    pub lst_damping: bool,
    /// Angle-improving edge flips between iterations. Default true.
    pub flips: bool,
    /// Edges whose two faces' normals differ by more than this angle (degrees) are feature edges
    /// that vertices only slide along. Default `None`: no dihedral features (LST damping already
    /// keeps sharp features).
    pub feature_angle_deg: Option<f64>,
    /// Open and marker boundaries: slide along them (default) or stay fixed.
    pub boundary: BoundaryMode,
    /// When given, one entry per vertex: only vertices marked `true` may move.
    pub vertex_mask: Option<Vec<bool>>,
    /// Keep the enclosed volume of every closed component at its value at the start of the
    /// call, by a uniform offset of its free vertices along their normals after every iteration
    /// (see "Volume" in the module docs). Default true.
    pub preserve_volume: bool,
    /// The angle guard (see "Guards" in the module docs): undo vertex updates that would shrink
    /// a face's smallest angle below the smallest angle the mesh had at the start of the call.
    /// Default true.
    pub guard_min_angle: bool,
}

impl Default for SmoothOptions {
    fn default() -> Self {
        SmoothOptions {
            iterations: 10,
            rings: 2,
            lst_damping: true,
            flips: true,
            feature_angle_deg: None,
            boundary: BoundaryMode::Slide,
            vertex_mask: None,
            preserve_volume: true,
            guard_min_angle: true,
        }
    }
}

/// Options of [`smooth_normals`].
#[derive(Debug, Clone, PartialEq)]
pub struct NormalSmoothOptions {
    /// Iterations (Jacobi sweeps). Default 1.
    pub iterations: usize,
    /// Anisotropy `K > 0` of the weights `exp(K n_i · n_ij)`: larger keeps sharper features.
    /// Default 1.0.
    pub k: f64,
    /// Open and marker boundaries: slide along them (default) or stay fixed.
    pub boundary: BoundaryMode,
    /// When given, one entry per vertex: only vertices marked `true` may move.
    pub vertex_mask: Option<Vec<bool>>,
    /// Keep the enclosed volume of every closed component, as [`SmoothOptions::preserve_volume`].
    /// Default true.
    pub preserve_volume: bool,
    /// The angle guard, as [`SmoothOptions::guard_min_angle`]. Default true.
    pub guard_min_angle: bool,
}

impl Default for NormalSmoothOptions {
    fn default() -> Self {
        NormalSmoothOptions {
            iterations: 1,
            k: 1.0,
            boundary: BoundaryMode::Slide,
            vertex_mask: None,
            preserve_volume: true,
            guard_min_angle: true,
        }
    }
}

/// What a smoothing call did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SmoothReport {
    /// Iterations run.
    pub iterations: usize,
    /// Edge flips made between iterations.
    pub flips: usize,
    /// Largest distance between a vertex's final and original position.
    pub max_displacement: f64,
    /// Vertices whose final position differs from the original one.
    pub vertices_moved: usize,
    /// Vertex updates undone because a face would have reversed its orientation (summed over
    /// iterations).
    pub skipped_fold: usize,
    /// Vertex updates undone because a face would have become degenerate (summed over
    /// iterations).
    pub skipped_degenerate: usize,
    /// Vertex updates undone by the angle guard (a face's smallest angle would have shrunk
    /// below the mesh's smallest angle at the start of the call; summed over iterations).
    pub skipped_angle: usize,
    /// Vertices that never move (corners, pinned boundaries, non-manifold, masked out, unused),
    /// as classified at the start.
    pub fixed_vertices: usize,
    /// Vertices that slide along a boundary, marker or feature curve, as classified at the start.
    pub curve_vertices: usize,
    /// Flips were asked for but not made because the mesh is not manifold (edge flips need a
    /// halfedge mesh); the smoothing itself ran. Repair the mesh first to get them.
    pub flips_skipped_nonmanifold: bool,
    /// Closed components (see "Volume" in the module docs) whose volume is tracked.
    pub closed_components: usize,
    /// Largest relative volume change `|V − V₀| / |V₀|` over the closed components between the
    /// start and the end of the call (reported whether or not the volume is preserved); 0 when
    /// there is no closed component.
    pub max_volume_change: f64,
    /// Volume-correction steps (one per closed component and correction step) that the
    /// fold/degenerate guard scaled down or dropped, or that a component without free vertices
    /// could not make.
    pub volume_corrections_skipped: usize,
}

/// How a vertex may move during one pass.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Kind {
    /// Anywhere; its ring is a closed cycle.
    Free,
    /// Along the polyline `a – v – b`; `closed` tells whether its ring is a cycle or a fan.
    Curve { a: u32, b: u32, closed: bool },
    /// Not at all. Its ring lists its neighbours in no particular order.
    Fixed,
}

/// Per-vertex lists of `u32` with spare room after every list, so the lists of a few vertices
/// can be rewritten in place when the faces around them change (flips), without copying the
/// others. Vertices are grouped in blocks of [`BLOCK`], each block a small CSR of its own, so
/// blocks are built and updated in parallel and a list that outgrows its slot only makes its
/// block be laid out again.
struct Slots {
    blocks: Vec<SlotBlock>,
}

/// One block of [`Slots`]: with `slot[i] = [start, len]`, slot `i` is
/// `data[start..slot[i + 1][0]]`, its list the first `len` entries (start and length side by
/// side: one cache line for both). `slot` has one more entry than the block has lists.
struct SlotBlock {
    slot: Vec<[u32; 2]>,
    data: Vec<u32>,
}

/// Vertices per block of [`Slots`] (a power of two).
const BLOCK: usize = 4096;
const BLOCK_SHIFT: u32 = BLOCK.trailing_zeros();

impl SlotBlock {
    /// A block of the lists `lists(i, out)` appends for `i` in `0..n`, with `slack` spare
    /// entries per slot.
    fn layout(
        n: usize,
        slack: u32,
        size_hint: usize,
        mut lists: impl FnMut(usize, &mut Vec<u32>),
    ) -> Self {
        let mut data = Vec::with_capacity(size_hint + n * slack as usize);
        let mut slot = Vec::with_capacity(n + 1);
        for i in 0..n {
            let before = data.len();
            lists(i, &mut data);
            slot.push([before as u32, (data.len() - before) as u32]);
            data.resize(data.len() + slack as usize, 0);
        }
        slot.push([data.len() as u32, 0]);
        SlotBlock { slot, data }
    }

    /// Number of lists.
    #[inline]
    fn n(&self) -> usize {
        self.slot.len() - 1
    }

    #[inline]
    fn of(&self, i: usize) -> &[u32] {
        let [s, n] = self.slot[i];
        &self.data[s as usize..(s + n) as usize]
    }
}

impl Slots {
    #[inline]
    fn of(&self, v: usize) -> &[u32] {
        self.blocks[v >> BLOCK_SHIFT].of(v & (BLOCK - 1))
    }

    /// The lists of vertices `0..n`, `fill(v, scratch, out)` appending the list of `v` to
    /// `out`, each slot with `slack` spare entries. Parallel blocks; the result does not depend
    /// on the number of threads.
    fn build<S, F>(n: usize, slack: u32, fill: F) -> Self
    where
        S: Default,
        F: Fn(usize, &mut S, &mut Vec<u32>) + Sync,
    {
        Self::build_with(n, slack, fill).0
    }

    /// [`Self::build`] where `fill` also returns a value per vertex, collected in order.
    fn build_with<S, T, F>(n: usize, slack: u32, fill: F) -> (Self, Vec<T>)
    where
        S: Default,
        T: Send,
        F: Fn(usize, &mut S, &mut Vec<u32>) -> T + Sync,
    {
        let (blocks, sides): (Vec<SlotBlock>, Vec<Vec<T>>) = (0..n.div_ceil(BLOCK))
            .into_par_iter()
            .map(|b| {
                let (lo, hi) = (b * BLOCK, ((b + 1) * BLOCK).min(n));
                let mut scratch = S::default();
                let mut side = Vec::with_capacity(hi - lo);
                let block = SlotBlock::layout(hi - lo, slack, (hi - lo) * 8, |i, out| {
                    side.push(fill(lo + i, &mut scratch, out));
                });
                (block, side)
            })
            .unzip();
        (Slots { blocks }, sides.into_iter().flatten().collect())
    }

    /// [`Self::build`] of the lists of `csr` (offsets, values), with `slack` spare entries.
    fn from_csr(offsets: &[u32], values: &[u32], slack: u32) -> Self {
        let n = offsets.len() - 1;
        Self::build(n, slack, |v, _: &mut (), out| {
            out.extend_from_slice(&values[offsets[v] as usize..offsets[v + 1] as usize])
        })
    }

    /// Rewrite the lists of the vertices marked in `which`: `fill(v, old, scratch, out)` puts
    /// the new list of `v` into the empty `out`, given its `old` list, and returns the value
    /// for `side[v]`. A block where a new list does not fit its slot is laid out again, with
    /// `slack` spare entries per slot.
    fn update<S, T, F>(&mut self, which: &[bool], side: &mut [T], slack: u32, fill: F)
    where
        S: Default,
        T: Send,
        F: Fn(usize, &[u32], &mut S, &mut Vec<u32>) -> T + Sync,
    {
        self.blocks
            .par_iter_mut()
            .zip(side.par_chunks_mut(BLOCK))
            .enumerate()
            .for_each(|(b, (block, side))| {
                let lo = b * BLOCK;
                let mut scratch = S::default();
                let mut out = Vec::new();
                // lists that did not fit: (slot, offset in `spill`, length)
                let mut spilled: Vec<(usize, usize, usize)> = Vec::new();
                let mut spill: Vec<u32> = Vec::new();
                for i in 0..block.n() {
                    if !which[lo + i] {
                        continue;
                    }
                    out.clear();
                    side[i] = fill(lo + i, block.of(i), &mut scratch, &mut out);
                    let s = block.slot[i][0] as usize;
                    if out.len() <= block.slot[i + 1][0] as usize - s {
                        block.data[s..s + out.len()].copy_from_slice(&out);
                        block.slot[i][1] = out.len() as u32;
                    } else {
                        spilled.push((i, spill.len(), out.len()));
                        spill.extend_from_slice(&out);
                    }
                }
                if !spilled.is_empty() {
                    let old = std::mem::replace(block, SlotBlock::layout(0, 0, 0, |_, _| {}));
                    let mut next = spilled.iter().peekable();
                    *block = SlotBlock::layout(
                        old.n(),
                        slack,
                        old.data.len() + spill.len(),
                        |i, dst| match next.peek() {
                            Some(&&(j, at, n)) if j == i => {
                                dst.extend_from_slice(&spill[at..at + n]);
                                next.next();
                            }
                            _ => dst.extend_from_slice(old.of(i)),
                        },
                    );
                }
            });
    }
}

/// Faces around every vertex, ascending: [`VertexFaces`] or its in-place updatable form.
trait Incidence: Sync {
    fn faces_of(&self, v: usize) -> &[u32];
}

impl Incidence for VertexFaces {
    #[inline]
    fn faces_of(&self, v: usize) -> &[u32] {
        self.of(v)
    }
}

impl Incidence for Slots {
    #[inline]
    fn faces_of(&self, v: usize) -> &[u32] {
        self.of(v)
    }
}

/// Spare entries per vertex in the slots of faces, rings and neighbourhoods that flips update
/// in place (a flip changes a valence by one); a list that outgrows its slot makes its block be
/// laid out again.
const SLACK_RING: u32 = 3;
const SLACK_NEIGHBOURHOOD: u32 = 8;

/// Per-pass topology: ordered one-rings and what each vertex may do.
///
/// A closed ring `r_0 … r_{N−1}` lists the neighbours counter-clockwise seen from outside
/// (`[v, r_i, r_{i+1}]` is a face); an open fan `r_0 … r_N` runs from one boundary edge to the
/// other.
struct Frame {
    rings: Slots,
    kind: Vec<Kind>,
}

impl Frame {
    #[inline]
    fn ring(&self, v: usize) -> &[u32] {
        self.rings.of(v)
    }
}

/// Classification rules shared by both smoothers.
struct Rules<'a> {
    boundary: BoundaryMode,
    /// cos of the feature angle; an edge with `n1 · n2 < feature_cos` is a feature edge.
    feature_cos: Option<f64>,
    mask: Option<&'a [bool]>,
}

#[derive(Default)]
struct FrameScratch {
    wedges: Vec<(u32, u32, u32)>,
    chain_faces: Vec<u32>,
}

/// Ordered ring of `v` into `out` and its kind.
#[allow(clippy::too_many_arguments)]
fn vertex_frame<I: Incidence>(
    v: u32,
    mesh: &SurfaceMesh,
    vf: &I,
    unit_normals: &[Vec3],
    rules: &Rules,
    scratch: &mut FrameScratch,
    out: &mut Vec<u32>,
) -> Kind {
    let start_len = out.len();
    let fs = vf.faces_of(v as usize);
    let wedges = &mut scratch.wedges;
    wedges.clear();
    let mut bad = fs.is_empty() || mesh.positions[v as usize].iter().any(|x| !x.is_finite());
    for &f in fs {
        let face = mesh.faces[f as usize];
        if face[0] == face[1] || face[1] == face[2] || face[0] == face[2] {
            bad = true;
            continue;
        }
        let k = face.iter().position(|&w| w == v).unwrap_or(0);
        wedges.push((face[(k + 1) % 3], face[(k + 2) % 3], f));
    }
    let fixed_with_neighbours = |wedges: &Vec<(u32, u32, u32)>, out: &mut Vec<u32>| {
        out.truncate(start_len);
        for &(a, b, _) in wedges.iter() {
            out.push(a);
            out.push(b);
        }
        out[start_len..].sort_unstable();
        let mut n = start_len;
        for i in start_len..out.len() {
            if i == start_len || out[i] != out[n - 1] {
                out[n] = out[i];
                n += 1;
            }
        }
        out.truncate(n);
        Kind::Fixed
    };
    if bad {
        return fixed_with_neighbours(wedges, out);
    }
    // a manifold, consistently oriented fan: every neighbour starts at most one wedge and ends
    // at most one wedge
    let n = wedges.len();
    for i in 0..n {
        for j in i + 1..n {
            if wedges[i].0 == wedges[j].0 || wedges[i].1 == wedges[j].1 {
                return fixed_with_neighbours(wedges, out);
            }
        }
    }
    let start = (0..n)
        .find(|&i| !wedges.iter().any(|w| w.1 == wedges[i].0))
        .unwrap_or(0);
    let closed = (0..n).all(|i| wedges.iter().any(|w| w.1 == wedges[i].0));
    let chain = &mut scratch.chain_faces;
    chain.clear();
    let mut cur = start;
    loop {
        out.push(wedges[cur].0);
        chain.push(wedges[cur].2);
        let next_b = wedges[cur].1;
        match wedges.iter().position(|w| w.0 == next_b) {
            Some(j) if j == start => break,
            Some(j) => {
                if chain.len() >= n {
                    break;
                }
                cur = j;
            }
            None => {
                out.push(next_b);
                break;
            }
        }
    }
    if chain.len() != n {
        // more than one fan around the vertex
        return fixed_with_neighbours(wedges, out);
    }
    // curve edges around the vertex
    let ring = &out[start_len..];
    let mut n_boundary = 0usize;
    let mut n_feature = 0usize;
    let mut ends = [u32::MAX; 2];
    let mut n_ends = 0usize;
    let mut note = |w: u32, ends: &mut [u32; 2]| {
        if n_ends < 2 {
            ends[n_ends] = w;
        }
        n_ends += 1;
    };
    for i in 0..ring.len() {
        // faces on either side of edge (v, ring[i]): chain[i−1] and chain[i]
        let (f0, f1) = if closed {
            (chain[(i + n - 1) % n], chain[i])
        } else if i == 0 || i == n {
            n_boundary += 1;
            note(ring[i], &mut ends);
            continue;
        } else {
            (chain[i - 1], chain[i])
        };
        if mesh.markers[f0 as usize] != mesh.markers[f1 as usize] {
            n_boundary += 1;
            note(ring[i], &mut ends);
        } else if let Some(c) = rules.feature_cos {
            if dot(unit_normals[f0 as usize], unit_normals[f1 as usize]) < c {
                n_feature += 1;
                note(ring[i], &mut ends);
            }
        }
    }
    if let Some(mask) = rules.mask {
        if !mask.get(v as usize).copied().unwrap_or(false) {
            return Kind::Fixed;
        }
    }
    if rules.boundary == BoundaryMode::Fixed && n_boundary > 0 {
        return Kind::Fixed;
    }
    match n_boundary + n_feature {
        0 if closed => Kind::Free,
        2 => Kind::Curve {
            a: ends[0],
            b: ends[1],
            closed,
        },
        _ => Kind::Fixed,
    }
}

/// Build the frame of every vertex, with `slack` spare entries per ring.
fn build_frame<I: Incidence>(
    mesh: &SurfaceMesh,
    vf: &I,
    area_normals: &[Vec3],
    rules: &Rules,
    slack: u32,
) -> Frame {
    let unit: Vec<Vec3> = if rules.feature_cos.is_some() {
        area_normals
            .par_iter()
            .map(|&n| normalize_or_zero(n))
            .collect()
    } else {
        Vec::new()
    };
    let (rings, kind) = Slots::build_with(
        mesh.n_vertices(),
        slack,
        |v, scratch: &mut FrameScratch, out| {
            vertex_frame(v as u32, mesh, vf, &unit, rules, scratch, out)
        },
    );
    Frame { rings, kind }
}

/// Rebuild, in place, the frames of the vertices marked in `changed` after flips changed the
/// faces around them; `h` is the flipped halfedge mesh (face ids those of `mesh`). Only valid
/// without dihedral features (`rules.feature_cos` is `None`), where a frame depends on the
/// faces around its vertex only.
fn rebuild_frame<I: Incidence>(
    frame: &mut Frame,
    changed: &[bool],
    mesh: &SurfaceMesh,
    vf: &I,
    h: &HalfedgeMesh,
    rules: &Rules,
) {
    debug_assert!(rules.feature_cos.is_none());
    frame.rings.update(
        changed,
        &mut frame.kind,
        SLACK_RING,
        |v, _, scratch: &mut FrameScratch, out| {
            interior_frame(v as u32, mesh, h, rules, scratch, out)
                .unwrap_or_else(|| vertex_frame(v as u32, mesh, vf, &[], rules, scratch, out))
        },
    );
}

/// [`vertex_frame`] (without dihedral features) of a vertex inside the halfedge mesh `h`,
/// read off its halfedges: the same ring and kind. `None` (and `out` unchanged) for a vertex
/// on an open boundary, without faces or with a non-finite position, which
/// [`vertex_frame`] handles.
///
/// The faces around an interior vertex of a halfedge mesh form one closed, consistently
/// oriented fan without repeated vertex ids, so [`vertex_frame`]'s ring is the fan's
/// counter-clockwise ring starting at the face of lowest id, `[v, r_0, r_1]`.
fn interior_frame(
    v: u32,
    mesh: &SurfaceMesh,
    h: &HalfedgeMesh,
    rules: &Rules,
    scratch: &mut FrameScratch,
    out: &mut Vec<u32>,
) -> Option<Kind> {
    let vid = VertexId(v);
    if h.is_boundary_vertex(vid) || mesh.positions[v as usize].iter().any(|x| !x.is_finite()) {
        return None;
    }
    // outgoing halfedges clockwise; start at the one in the lowest face, then go
    // counter-clockwise (the next outgoing halfedge counter-clockwise is the twin of the
    // previous one in the face)
    let mut start = h.outgoing(vid);
    let mut best = h.face(start).0;
    for x in h.outgoing_halfedges(vid) {
        let f = h.face(x).0;
        if f < best {
            best = f;
            start = x;
        }
    }
    let chain = &mut scratch.chain_faces;
    chain.clear();
    let start_len = out.len();
    let mut x = start;
    loop {
        out.push(h.to_vertex(x).0);
        chain.push(h.face(x).0);
        x = h.prev(x).twin();
        if x == start {
            break;
        }
    }
    // marker boundaries: the edge (v, ring[i]) lies between chain[i − 1] and chain[i]
    let n = chain.len();
    let mut n_boundary = 0usize;
    let mut ends = [u32::MAX; 2];
    for i in 0..n {
        let (f0, f1) = (chain[(i + n - 1) % n], chain[i]);
        if mesh.markers[f0 as usize] != mesh.markers[f1 as usize] {
            if n_boundary < 2 {
                ends[n_boundary] = out[start_len + i];
            }
            n_boundary += 1;
        }
    }
    if let Some(mask) = rules.mask {
        if !mask.get(v as usize).copied().unwrap_or(false) {
            return Some(Kind::Fixed);
        }
    }
    if rules.boundary == BoundaryMode::Fixed && n_boundary > 0 {
        return Some(Kind::Fixed);
    }
    Some(match n_boundary {
        0 => Kind::Free,
        2 => Kind::Curve {
            a: ends[0],
            b: ends[1],
            closed: true,
        },
        _ => Kind::Fixed,
    })
}

/// Unit vertex normals from face area-normals into `out` (one per vertex), as
/// `lst::vertex_normals_from` (the same sums in the same order) for any [`Incidence`].
fn vertex_normals_into<I: Incidence>(face_normals: &[Vec3], vf: &I, out: &mut [Vec3]) {
    out.par_iter_mut().enumerate().for_each(|(v, o)| {
        let mut s = [0.0; 3];
        for &f in vf.faces_of(v) {
            let fnrm = face_normals[f as usize];
            s = [s[0] + fnrm[0], s[1] + fnrm[1], s[2] + fnrm[2]];
        }
        *o = normalize_or_zero(s);
    });
}

/// `marked` grown by `passes` rings of `frame`.
fn dilate(marked: &[bool], frame: &Frame, passes: usize) -> Vec<bool> {
    let mut cur = marked.to_vec();
    for _ in 0..passes {
        cur = (0..cur.len())
            .into_par_iter()
            .map(|v| cur[v] || frame.ring(v).iter().any(|&w| cur[w as usize]))
            .collect();
    }
    cur
}

/// Angle-weighted target `x̄` of a vertex at `x` with ordered ring `ring` (closed cycle, or an
/// open fan whose end vertices have no angle of their own).
///
/// For each ring vertex `v_i` with ring neighbours `v_{i−1}`, `v_{i+1}`, the plane `Π_i` goes
/// through `v_i`, contains the bisector `ê_{i−1} + ê_{i+1}` of the angle `∠(v_{i−1}, v_i,
/// v_{i+1})` and is perpendicular to that angle's plane; its normal is therefore
/// `ê_{i+1} − ê_{i−1}` (unit edge vectors from `v_i`). Projecting `x` onto `Π_i` makes the two
/// angles at `v_i` in the faces `(x, v_{i−1}, v_i)` and `(x, v_i, v_{i+1})` equal, the torsion
/// spring of Zhou and Shimada. The projections are averaged with weights `α_i + 1`,
/// `α_i = ê_{i−1} · ê_{i+1}` (the angle's cosine, so small angles weigh more).
#[inline]
fn angle_weighted_target(x: Vec3, ring: &[u32], closed: bool, positions: &[Vec3]) -> Option<Vec3> {
    let n = ring.len();
    let (first, last) = if closed {
        (0, n)
    } else {
        (1, n.saturating_sub(1))
    };
    if (n < 3 && closed) || first >= last {
        return None;
    }
    let mut acc = [0.0; 3];
    let mut sum_w = 0.0;
    // the edge from ring vertex i to i + 1 is e1 at i and, reversed, e0 at i + 1: its length
    // and unit vector are computed once (negation is exact, so the values are the same)
    let mut cur = positions[ring[first] as usize];
    let e0 = sub(positions[ring[(first + n - 1) % n] as usize], cur);
    let mut l0 = norm(e0);
    let mut u0 = scale(e0, 1.0 / l0);
    for i in first..last {
        let next = positions[ring[(i + 1) % n] as usize];
        let e1 = sub(next, cur);
        let l1 = norm(e1);
        let u1 = scale(e1, 1.0 / l1);
        if l0 > 0.0 && l1 > 0.0 {
            let alpha = dot(u0, u1);
            let m = sub(u1, u0);
            let lm = norm(m);
            if lm > 1e-12 {
                let m = scale(m, 1.0 / lm);
                let xi = sub(x, scale(m, dot(sub(x, cur), m)));
                let w = alpha + 1.0;
                acc = add(acc, scale(xi, w));
                sum_w += w;
            }
        }
        cur = next;
        l0 = l1;
        u0 = [-u1[0], -u1[1], -u1[2]];
    }
    if sum_w > 0.0 && sum_w.is_finite() {
        Some(scale(acc, 1.0 / sum_w))
    } else {
        None
    }
}

/// Solve `(I + T) y = d` for symmetric positive semi-definite `T` (Cramer's rule; `I + T` has
/// eigenvalues ≥ 1). This is the LST damping `Σ_k (1 + λ_k)⁻¹ (d · E_k) E_k` without an
/// eigen-decomposition.
#[inline]
fn damp(t: &Sym3, d: Vec3) -> Vec3 {
    let (a, b, c) = (1.0 + t[0], 1.0 + t[1], 1.0 + t[2]);
    let (xy, xz, yz) = (t[3], t[4], t[5]);
    let c00 = b * c - yz * yz;
    let c01 = xz * yz - xy * c;
    let c02 = xy * yz - b * xz;
    let c11 = a * c - xz * xz;
    let c12 = xy * xz - a * yz;
    let c22 = a * b - xy * xy;
    let det = a * c00 + xy * c01 + xz * c02;
    if !(det > 0.0) || !det.is_finite() {
        return d;
    }
    let inv = 1.0 / det;
    [
        (c00 * d[0] + c01 * d[1] + c02 * d[2]) * inv,
        (c01 * d[0] + c11 * d[1] + c12 * d[2]) * inv,
        (c02 * d[0] + c12 * d[1] + c22 * d[2]) * inv,
    ]
}

/// Closest point to `p` on segment `[s, e]`.
#[inline]
fn closest_on_segment(p: Vec3, s: Vec3, e: Vec3) -> Vec3 {
    let d = sub(e, s);
    let l2 = dot(d, d);
    if !(l2 > 0.0) {
        return s;
    }
    let t = (dot(sub(p, s), d) / l2).clamp(0.0, 1.0);
    add(s, scale(d, t))
}

/// The curves (boundary, marker and feature polylines) as they were before smoothing: curve
/// vertices slide on these original polylines, so a curve keeps its shape over any number of
/// iterations (Jacobi updates of neighbouring curve vertices would otherwise drift off it).
struct Curves {
    /// Original curve neighbours of every curve vertex (`[u32::MAX; 2]` for the others).
    neighbours: Vec<[u32; 2]>,
    /// Original positions.
    origin: Vec<Vec3>,
    /// The original curve segment each curve vertex lies on.
    segment: Vec<[u32; 2]>,
}

/// A curve vertex where the curve turns by more than this angle (degrees) does not slide.
pub const CURVE_CORNER_DEG: f64 = 30.0;
/// `cos(CURVE_CORNER_DEG)`.
const CURVE_CORNER_COS: f64 = 0.866_025_403_784_438_6;

/// How many original segments away from its current one a curve vertex may land in one step.
const CURVE_REACH: usize = 3;

impl Curves {
    fn new(frame: &Frame, positions: &[Vec3]) -> Self {
        let mut neighbours = vec![[u32::MAX; 2]; positions.len()];
        let mut segment = vec![[u32::MAX; 2]; positions.len()];
        for (v, k) in frame.kind.iter().enumerate() {
            if let Kind::Curve { a, b, .. } = *k {
                neighbours[v] = [a, b];
                segment[v] = [v as u32, a];
            }
        }
        // only curve vertices and their curve neighbours are ever looked up
        let any = segment.iter().any(|s| s[0] != u32::MAX);
        Curves {
            neighbours,
            origin: if any { positions.to_vec() } else { Vec::new() },
            segment,
        }
    }

    /// The vertex after `to` when walking the original curve from `from`.
    #[inline]
    fn step(&self, from: u32, to: u32) -> Option<u32> {
        let [a, b] = *self.neighbours.get(to as usize)?;
        if a == u32::MAX {
            None
        } else if a == from {
            Some(b)
        } else if b == from {
            Some(a)
        } else {
            None
        }
    }

    /// Record the segment of every curve vertex that moved.
    fn update(&mut self, old: &[Vec3], new: &[Vec3]) {
        let moved: Vec<(usize, [u32; 2])> = (0..new.len())
            .into_par_iter()
            .filter(|&v| self.neighbours[v][0] != u32::MAX && new[v] != old[v])
            .map(|v| (v, self.project(v, new[v]).1))
            .collect();
        for (v, seg) in moved {
            self.segment[v] = seg;
        }
    }

    /// Closest point to `p` on the original polyline within [`CURVE_REACH`] segments of the
    /// segment `v` lies on, and that segment.
    fn project(&self, v: usize, p: Vec3) -> (Vec3, [u32; 2]) {
        let [s0, e0] = self.segment[v];
        let mut best_seg = [s0, e0];
        let mut best = closest_on_segment(p, self.origin[s0 as usize], self.origin[e0 as usize]);
        let mut best_d = dot(sub(p, best), sub(p, best));
        for (from, to) in [(s0, e0), (e0, s0)] {
            let (mut from, mut to) = (from, to);
            for _ in 0..CURVE_REACH {
                let Some(next) = self.step(from, to) else {
                    break;
                };
                if next == s0 || next == e0 {
                    break;
                }
                let q = closest_on_segment(p, self.origin[to as usize], self.origin[next as usize]);
                let d = dot(sub(p, q), sub(p, q));
                if d < best_d {
                    best_d = d;
                    best = q;
                    best_seg = [to, next];
                }
                from = to;
                to = next;
            }
        }
        (best, best_seg)
    }
}

/// Restrict the update `x → x + d` of a curve vertex to its curve `a – x – b`: keep the part of
/// `d` along `b − a`, then put the point back onto the original polyline near it.
///
/// Where the curve turns by more than [`CURVE_CORNER_DEG`] at `x` the vertex stays: sliding
/// away from a corner would cut it and shorten (and reshape) the curve, which matters for
/// jagged segmentation boundaries whose staircase is their measured length.
#[inline]
fn slide_on_curve(v: usize, x: Vec3, d: Vec3, pa: Vec3, pb: Vec3, curves: &Curves) -> Vec3 {
    if curves.segment[v][0] == u32::MAX {
        // a vertex that became a curve vertex only after flips changed the feature edges (with
        // `feature_angle_deg`) has no original polyline to slide on: it stays
        return x;
    }
    let (ua, ub) = (normalize_or_zero(sub(x, pa)), normalize_or_zero(sub(pb, x)));
    if dot(ua, ub) < CURVE_CORNER_COS {
        return x;
    }
    let t = normalize_or_zero(sub(pb, pa));
    curves.project(v, add(x, scale(t, dot(d, t)))).0
}

/// Relative size below which a face counts as degenerate: `2·area < DEGENERATE · longest edge²`.
const DEGENERATE: f64 = 1e-6;

/// `2·area / longest edge²` of a triangle, from its area normal.
#[inline]
fn shape_ratio(n: Vec3, p: [Vec3; 3]) -> f64 {
    let l = [sub(p[1], p[0]), sub(p[2], p[1]), sub(p[0], p[2])];
    let lmax = l.iter().map(|e| dot(*e, *e)).fold(0.0, f64::max);
    if lmax > 0.0 {
        norm(n) / lmax
    } else {
        0.0
    }
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum Bad {
    Fold,
    Degenerate,
    Angle,
}

/// Largest corner cosine of the triangle `p` (1 for a degenerate one): the smallest angle is
/// below 90°, where the cosine decreases, so comparing these compares smallest angles.
#[inline]
fn max_corner_cosine(p: [Vec3; 3]) -> f64 {
    let e = [sub(p[1], p[0]), sub(p[2], p[1]), sub(p[0], p[2])];
    let l = [dot(e[0], e[0]), dot(e[1], e[1]), dot(e[2], e[2])];
    // corner k lies between edges e[k] (outgoing) and e[k+2] (incoming, reversed)
    let mut worst = f64::NEG_INFINITY;
    for k in 0..3 {
        let j = (k + 2) % 3;
        let d = (l[k] * l[j]).sqrt();
        let c = if d > 0.0 { -dot(e[k], e[j]) / d } else { 1.0 };
        worst = worst.max(c);
    }
    if worst.is_finite() {
        worst
    } else {
        1.0
    }
}

/// True when every corner cosine of `p` is certainly at most `threshold > 0`, so that
/// `max_corner_cosine(p) <= threshold` (then the angle guard has nothing to check): decided
/// from squares, without square roots, with a relative margin far above rounding; false when
/// unsure (the exact test decides then).
#[inline]
fn surely_below(p: [Vec3; 3], threshold: f64) -> bool {
    if !(threshold > 0.0) {
        return false;
    }
    let e = [sub(p[1], p[0]), sub(p[2], p[1]), sub(p[0], p[2])];
    let l = [dot(e[0], e[0]), dot(e[1], e[1]), dot(e[2], e[2])];
    let t2 = threshold * threshold * (1.0 - 1e-6);
    (0..3).all(|k| {
        let j = (k + 2) % 3;
        let g = -dot(e[k], e[j]);
        let m = l[k] * l[j];
        m > 0.0 && m.is_finite() && g.is_finite() && (g <= 0.0 || g * g < t2 * m)
    })
}

/// Margin (in cosine) by which a face's smallest angle must shrink for the angle guard.
const ANGLE_MARGIN: f64 = 1e-12;

/// The angle guard's threshold: the largest corner cosine (smallest angle) over the faces of
/// the mesh that are not degenerate, or `None` when there is none.
fn min_angle_cosine(positions: &[Vec3], faces: &[[u32; 3]]) -> Option<f64> {
    let worst = faces
        .par_iter()
        .filter_map(|f| {
            if f[0] == f[1] || f[1] == f[2] || f[0] == f[2] {
                return None;
            }
            let p = [
                positions[f[0] as usize],
                positions[f[1] as usize],
                positions[f[2] as usize],
            ];
            let n = cross(sub(p[1], p[0]), sub(p[2], p[0]));
            let r = shape_ratio(n, p);
            (r.is_finite() && r >= DEGENERATE).then(|| max_corner_cosine(p))
        })
        .reduce(|| f64::NEG_INFINITY, f64::max);
    worst.is_finite().then_some(worst)
}

/// Check face `f` after a step: `old_normal` is its area normal before. With `angle_cos`
/// (the angle guard's threshold cosine), a face whose smallest angle shrinks and ends below the
/// threshold angle is bad too.
#[inline]
fn check_face(
    face: [u32; 3],
    old_normal: Vec3,
    old: &[Vec3],
    new: &[Vec3],
    angle_cos: Option<f64>,
) -> Option<Bad> {
    if face[0] == face[1] || face[1] == face[2] || face[0] == face[2] {
        return None;
    }
    let p = [
        new[face[0] as usize],
        new[face[1] as usize],
        new[face[2] as usize],
    ];
    let n = cross(sub(p[1], p[0]), sub(p[2], p[0]));
    check_face_with(face, n, old_normal, old, new, angle_cos)
}

/// [`check_face`] of a face without a repeated vertex id, given its new area normal `n`
/// (`(b − a) × (c − a)` of its new corners).
#[inline]
fn check_face_with(
    face: [u32; 3],
    n: Vec3,
    old_normal: Vec3,
    old: &[Vec3],
    new: &[Vec3],
    angle_cos: Option<f64>,
) -> Option<Bad> {
    let p = [
        new[face[0] as usize],
        new[face[1] as usize],
        new[face[2] as usize],
    ];
    let q = || {
        [
            old[face[0] as usize],
            old[face[1] as usize],
            old[face[2] as usize],
        ]
    };
    // the common case without square roots: `n · n_old > 0` (no fold) and `|n|² > (2·10⁻⁶)²
    // · lmax⁴`, so `shape_ratio` is finite and above twice `DEGENERATE` whatever its rounding
    let lmax = [sub(p[1], p[0]), sub(p[2], p[1]), sub(p[0], p[2])]
        .iter()
        .map(|e| dot(*e, *e))
        .fold(0.0, f64::max);
    let nn = dot(n, n);
    let clearly_fine = dot(n, old_normal) > 0.0
        && nn.is_finite()
        && lmax > 0.0
        && nn > 4.0 * DEGENERATE * DEGENERATE * (lmax * lmax);
    if !clearly_fine {
        let ratio = shape_ratio(n, p);
        if !ratio.is_finite() {
            return Some(Bad::Degenerate);
        }
        if dot(n, old_normal) <= 0.0 && norm(old_normal) > 0.0 {
            return Some(Bad::Fold);
        }
        if ratio < DEGENERATE && ratio < shape_ratio(old_normal, q()) {
            return Some(Bad::Degenerate);
        }
    }
    if let Some(threshold) = angle_cos {
        if surely_below(p, threshold) {
            return None;
        }
        let c = max_corner_cosine(p);
        if c > threshold && c > max_corner_cosine(q()) + ANGLE_MARGIN {
            return Some(Bad::Angle);
        }
    }
    None
}

/// Vertex updates undone by [`guard`], by reason.
#[derive(Default, Clone, Copy)]
struct Skipped {
    fold: usize,
    degenerate: usize,
    angle: usize,
}

/// Undo the updates that would fold or degenerate a face (or, with `angle_cos`, shrink its
/// smallest angle below the threshold), until no face is bad. Returns the reverted vertex
/// counts.
///
/// Also gives, for the final `new` positions, every face's area normal in `normals` and, with
/// `comps`, its volume term in `terms` ([`face_area_normal`], [`ClosedComponents::volume_term`]),
/// so the caller needs no other pass over the faces: they come out of the check of the
/// proposed positions and are computed again around the reverted vertices.
#[allow(clippy::too_many_arguments)]
fn guard<I: Incidence>(
    faces: &[[u32; 3]],
    vf: &I,
    old_normals: &[Vec3],
    old: &[Vec3],
    new: &mut [Vec3],
    angle_cos: Option<f64>,
    comps: Option<&ClosedComponents>,
    normals: &mut Vec<Vec3>,
    terms: &mut Vec<f64>,
) -> Skipped {
    let moved = |v: u32, new: &[Vec3]| new[v as usize] != old[v as usize];
    par_resize(normals, faces.len(), [0.0; 3]);
    par_resize(terms, faces.len(), 0.0);
    let new_ref = &*new;
    let mut bad: Vec<(u32, Bad)> = faces
        .par_iter()
        .zip(normals.par_iter_mut())
        .zip(terms.par_iter_mut())
        .enumerate()
        .filter_map(|(f, ((face, n), t))| {
            *n = face_area_normal(new_ref, face);
            if let Some(c) = comps {
                *t = c.volume_term(new_ref, f, face);
            }
            let any = face.iter().any(|&v| moved(v, new_ref));
            if !any || face[0] == face[1] || face[1] == face[2] || face[0] == face[2] {
                return None;
            }
            check_face_with(*face, *n, old_normals[f], old, new_ref, angle_cos)
                .map(|b| (f as u32, b))
        })
        .collect();
    let mut skipped = Skipped::default();
    let mut all_reverted = Vec::new();
    while !bad.is_empty() {
        let mut reverted = Vec::new();
        for &(f, why) in &bad {
            for &v in &faces[f as usize] {
                if moved(v, new) {
                    new[v as usize] = old[v as usize];
                    reverted.push(v);
                    match why {
                        Bad::Fold => skipped.fold += 1,
                        Bad::Degenerate => skipped.degenerate += 1,
                        Bad::Angle => skipped.angle += 1,
                    }
                }
            }
        }
        all_reverted.extend_from_slice(&reverted);
        let mut check: Vec<u32> = reverted
            .iter()
            .flat_map(|&v| vf.faces_of(v as usize).iter().copied())
            .collect();
        check.sort_unstable();
        check.dedup();
        bad = check
            .into_iter()
            .filter_map(|f| {
                let face = faces[f as usize];
                if !face.iter().any(|&v| moved(v, new)) {
                    return None;
                }
                check_face(face, old_normals[f as usize], old, new, angle_cos).map(|b| (f, b))
            })
            .collect();
    }
    // the faces around the reverted vertices changed again
    for &v in &all_reverted {
        for &f in vf.faces_of(v as usize) {
            let face = &faces[f as usize];
            normals[f as usize] = face_area_normal(new, face);
            if let Some(c) = comps {
                terms[f as usize] = c.volume_term(new, f as usize, face);
            }
        }
    }
    skipped
}

fn check_mask(mask: &Option<Vec<bool>>, n: usize) -> Result<()> {
    if let Some(m) = mask {
        if m.len() != n {
            return Err(Error::InvalidArgument(format!(
                "vertex_mask has {} entries for {} vertices",
                m.len(),
                n
            )));
        }
    }
    Ok(())
}

fn finish_report(report: &mut SmoothReport, before: &[Vec3], after: &[Vec3]) {
    let (moved, max_d) = before
        .par_iter()
        .zip(after.par_iter())
        .map(|(a, b)| {
            if a == b {
                (0usize, 0.0f64)
            } else {
                (1, norm(sub(*a, *b)))
            }
        })
        .reduce(|| (0, 0.0), |x, y| (x.0 + y.0, x.1.max(y.1)));
    report.vertices_moved = moved;
    report.max_displacement = max_d;
}

fn count_kinds(frame: &Frame, report: &mut SmoothReport) {
    report.fixed_vertices = frame
        .kind
        .iter()
        .filter(|k| matches!(k, Kind::Fixed))
        .count();
    report.curve_vertices = frame
        .kind
        .iter()
        .filter(|k| matches!(k, Kind::Curve { .. }))
        .count();
}

/// The `rings`-ring neighbourhood of every vertex that may move, for the LST; empty for fixed
/// vertices. Built once per topology and updated in place after flips, so iterations only
/// read it.
struct Neighbourhoods(Slots);

impl Neighbourhoods {
    fn build(frame: &Frame, rings: usize) -> Self {
        let nv = frame.kind.len();
        Neighbourhoods(Slots::build(
            nv,
            SLACK_NEIGHBOURHOOD,
            |v, scratch: &mut RingScratch, out| {
                if !matches!(frame.kind[v], Kind::Fixed) {
                    rings_of(v as u32, rings, nv, |u| frame.ring(u as usize), scratch);
                    out.extend_from_slice(&scratch.set);
                }
            },
        ))
    }

    /// Build again, in place, the neighbourhoods of the vertices marked in `affected` (their
    /// neighbourhood may have changed).
    fn rebuild(&mut self, frame: &Frame, rings: usize, affected: &[bool]) {
        let nv = frame.kind.len();
        let mut side = vec![(); nv];
        self.0.update(
            affected,
            &mut side,
            SLACK_NEIGHBOURHOOD,
            |v, _, scratch: &mut RingScratch, out| {
                if !matches!(frame.kind[v], Kind::Fixed) {
                    rings_of(v as u32, rings, nv, |u| frame.ring(u as usize), scratch);
                    out.extend_from_slice(&scratch.set);
                }
            },
        );
    }

    #[inline]
    fn of(&self, v: usize) -> &[u32] {
        self.0.of(v)
    }
}

/// One angle-weighted Jacobi step over all vertices: the proposed positions into `out`.
fn propose_angle_weighted(
    positions: &[Vec3],
    frame: &Frame,
    lst: Option<(&[Vec3], &Neighbourhoods)>,
    curves: &Curves,
    out: &mut Vec<Vec3>,
) {
    par_resize(out, positions.len(), [0.0; 3]);
    let step = |v: usize| -> Vec3 {
        let x = positions[v];
        let closed = match frame.kind[v] {
            Kind::Fixed => return x,
            Kind::Free => true,
            Kind::Curve { closed, .. } => closed,
        };
        let Some(target) = angle_weighted_target(x, frame.ring(v), closed, positions) else {
            return x;
        };
        let mut d = sub(target, x);
        if let Some((normals, neighbourhoods)) = lst {
            let mut t = [0.0; 6];
            for &w in neighbourhoods.of(v) {
                add_outer(&mut t, normals[w as usize]);
            }
            d = damp(&t, d);
        }
        let out = match frame.kind[v] {
            Kind::Curve { a, b, .. } => slide_on_curve(
                v,
                x,
                d,
                positions[a as usize],
                positions[b as usize],
                curves,
            ),
            _ => add(x, d),
        };
        if out.iter().all(|c| c.is_finite()) {
            out
        } else {
            x
        }
    };
    out.par_iter_mut()
        .enumerate()
        .for_each(|(v, o)| *o = step(v));
}

/// Angle-improving edge flips between smoothing iterations ([`crate::algo::flips`], max-min
/// angle criterion). Edges on open boundaries, marker boundaries and features are never flipped
/// (features: `feature_angle_deg` when set, else the flips' default of 60°); with a
/// `vertex_mask`, only edges between movable vertices flip.
///
/// One halfedge mesh is kept across the iterations of a call, its positions synced. The first
/// time, every edge is judged; afterwards only the edges of the two triangles of any edge with a
/// vertex that moved since the last flips (an edge's verdict depends on the four vertices of its
/// two triangles), plus, within [`flip_edges_from`], the edges of the faces a flip changed. An
/// edge left out was judged on exactly the same two triangles by the last flips (unless their
/// `max_sweeps` ran out), so this finds what a full sweep over all edges would, without
/// rebuilding the halfedge mesh or judging still regions again; edges keep the ids of the first
/// build through flips, which fixes the order flips are applied in. Deterministic: the worklist
/// depends on the positions only.
struct Flipper {
    mesh: HalfedgeMesh,
    options: FlipOptions,
    /// Whether every edge has been judged once.
    started: bool,
}

impl Flipper {
    fn new(mesh: &SurfaceMesh, options: &SmoothOptions, edges: Option<&EdgeTable>) -> Result<Self> {
        let defaults = FlipOptions::default();
        let flip_options = FlipOptions {
            feature_angle_deg: options.feature_angle_deg.or(defaults.feature_angle_deg),
            vertex_mask: options.vertex_mask.clone(),
            ..defaults
        };
        Ok(Flipper {
            mesh: HalfedgeMesh::from_surface_with(mesh, edges)?,
            options: flip_options,
            started: false,
        })
    }

    /// Flip on the current positions of `mesh`; updates `mesh.faces` when something flipped.
    /// Returns the number of flips and, when there were any, which vertices belong to a face
    /// that changed (their rings changed) and the ids of the changed faces (ascending).
    fn run(&mut self, mesh: &mut SurfaceMesh) -> Result<(usize, Vec<bool>, Vec<u32>)> {
        let edges: Vec<u32> = if !self.started {
            // built on the positions before the first smoothing iteration
            self.started = true;
            self.mesh.set_positions(&mesh.positions);
            (0..self.mesh.edge_capacity() as u32).collect()
        } else {
            let h = &self.mesh;
            let dirty: Vec<bool> = mesh
                .positions
                .par_iter()
                .enumerate()
                .map(|(v, p)| *p != h.position(VertexId(v as u32)))
                .collect();
            // an edge's verdict depends on its two triangles' four vertices (when every
            // vertex moved, as smoothing usually does, that is every edge)
            let all_dirty = dirty.par_iter().all(|&d| d);
            let edges = if all_dirty && h.n_edges() == h.edge_capacity() {
                // every edge, none deleted: written in place in parallel
                (0..h.edge_capacity() as u32).into_par_iter().collect()
            } else {
                (0..h.edge_capacity() as u32)
                    .into_par_iter()
                    .filter(|&e| {
                        let e = EdgeId(e);
                        if h.is_edge_deleted(e) {
                            return false;
                        }
                        all_dirty
                            || [e.halfedge(0), e.halfedge(1)].iter().any(|&x| {
                                dirty[h.to_vertex(x).idx()]
                                    || (!h.face(x).is_none() && dirty[h.to_vertex(h.next(x)).idx()])
                            })
                    })
                    .collect()
            };
            self.mesh.set_positions(&mesh.positions);
            edges
        };
        let mut flipped = Vec::new();
        let report = flip_edges_tracked(&mut self.mesh, edges, &self.options, &mut flipped)?;
        let mut changed = Vec::new();
        let mut face_ids = Vec::new();
        if report.flips > 0 {
            // a flip changes only the two faces of its edge: those of the flipped edges whose
            // vertices differ now, ascending
            let h = &self.mesh;
            let mut candidates: Vec<u32> = flipped
                .iter()
                .flat_map(|&e| {
                    let e = EdgeId(e);
                    [h.face(e.halfedge(0)).0, h.face(e.halfedge(1)).0]
                })
                .collect();
            candidates.par_sort_unstable();
            candidates.dedup();
            let faces = &mesh.faces;
            let updates: Vec<(u32, [u32; 3])> = candidates
                .par_iter()
                .filter_map(|&f| {
                    let [a, b, c] = h.face_vertices(FaceId(f));
                    let new = [a.0, b.0, c.0];
                    (faces[f as usize] != new).then_some((f, new))
                })
                .collect();
            // the vertices of the old and new faces, marked in parallel
            let marks: Vec<AtomicBool> = (0..mesh.n_vertices())
                .into_par_iter()
                .map(|_| AtomicBool::new(false))
                .collect();
            updates.par_iter().for_each(|&(f, new)| {
                for v in faces[f as usize].into_iter().chain(new) {
                    marks[v as usize].store(true, Ordering::Relaxed);
                }
            });
            changed = marks.into_par_iter().map(AtomicBool::into_inner).collect();
            face_ids.reserve(updates.len());
            for (f, new) in updates {
                mesh.faces[f as usize] = new;
                face_ids.push(f);
            }
        }
        Ok((report.flips, changed, face_ids))
    }
}

/// Update, in place, the vertex → face incidences `vf` after flips: the lists of the vertices
/// marked in `changed` are read off the flipped halfedge mesh `h` (whose face ids are those of
/// the surface mesh) and sorted, which gives [`VertexFaces::build`]'s lists.
fn update_vertex_faces(vf: &mut Slots, changed: &[bool], h: &HalfedgeMesh) {
    let mut side = vec![(); changed.len()];
    vf.update(changed, &mut side, SLACK_RING, |v, _, _: &mut (), out| {
        out.extend(
            h.outgoing_halfedges(VertexId(v as u32))
                .map(|x| h.face(x))
                .filter(|f| !f.is_none())
                .map(|f| f.0),
        );
        out.sort_unstable();
    });
}

/// The engine behind [`smooth`] and [`smooth_vertices_in_place`]: smooths `mesh` in place.
/// `original` holds the positions of `mesh` on entry (for the report's displacements).
/// `angle_cos` is the angle guard's threshold ([`min_angle_cosine`] of the whole mesh), `None`
/// without the guard.
fn smooth_mesh(
    mesh: &mut SurfaceMesh,
    original: &[Vec3],
    options: &SmoothOptions,
    flips: bool,
    angle_cos: Option<f64>,
) -> Result<SmoothReport> {
    let rules = Rules {
        boundary: options.boundary,
        feature_cos: options
            .feature_angle_deg
            .map(|a| a.clamp(0.0, 180.0).to_radians().cos()),
        mask: options.vertex_mask.as_deref(),
    };
    let mut report = SmoothReport::default();
    let nv = mesh.n_vertices();
    let full_vf = |mesh: &SurfaceMesh| {
        let vf = VertexFaces::build(mesh.n_vertices(), &mesh.faces);
        Slots::from_csr(&vf.offsets, &vf.faces, if flips { SLACK_RING } else { 0 })
    };
    let ring_slack = if flips { SLACK_RING } else { 0 };
    let neighbourhoods = |frame: &Frame| {
        options
            .lst_damping
            .then(|| Neighbourhoods::build(frame, options.rings))
    };
    // two independent set-ups side by side (the first is mostly serial): the edge table, the
    // closed components and the halfedge mesh of the flips (one edge table serves both); and
    // the incidences, frames and neighbourhoods
    let input: &SurfaceMesh = mesh;
    let want_flipper = flips && options.iterations > 1;
    let ((comps, targets, flipper_built), (mut vf, mut area_normals, mut frame, mut nbhd)) =
        rayon::join(
            || {
                let edges = EdgeTable::build(&input.faces);
                let comps = ClosedComponents::build_with(input, &edges);
                let targets = comps.volumes(&input.positions, &input.faces);
                let flipper = want_flipper.then(|| Flipper::new(input, options, Some(&edges)));
                (comps, targets, flipper)
            },
            || {
                let vf = full_vf(input);
                let area_normals = face_area_normals(&input.positions, &input.faces);
                let frame = build_frame(input, &vf, &area_normals, &rules, ring_slack);
                let nbhd = neighbourhoods(&frame);
                (vf, area_normals, frame, nbhd)
            },
        );
    count_kinds(&frame, &mut report);
    let mut curves = Curves::new(&frame, &mesh.positions);
    let mut flips = flips;
    // a halfedge mesh that cannot be built turns the flips off at their first round
    let (mut flipper, mut flipper_error) = match flipper_built {
        Some(Ok(f)) => (Some(f), None),
        Some(Err(e)) => (None, Some(e)),
        None => (None, None),
    };
    let mut volume_scratch = VolumeScratch::default();
    let mut new = Vec::new();
    let mut vertex_normals = Vec::new();
    par_resize(&mut vertex_normals, nv, [0.0; 3]);
    // the volume correction's movable vertices (they change only with the frame)
    let mut free = free_vertices(&frame);
    for it in 0..options.iterations {
        if it > 0 && flips {
            let result = match (flipper_error.take(), flipper.as_mut()) {
                (Some(e), _) => Err(e),
                (None, Some(f)) => f.run(mesh),
                (None, None) => unreachable!("built for flips with more than one iteration"),
            };
            let (n, changed, changed_faces) = match result {
                Ok(r) => r,
                Err(Error::InvalidMesh(_)) => {
                    flips = false;
                    report.flips_skipped_nonmanifold = true;
                    (0, Vec::new(), Vec::new())
                }
                Err(e) => return Err(e),
            };
            report.flips += n;
            if n > 0 {
                // flips change only the faces in `changed_faces` and the incidences of the
                // vertices in `changed`; the rest is kept (the same as a full build)
                let h = &flipper.as_ref().expect("flips ran").mesh;
                update_vertex_faces(&mut vf, &changed, h);
                if 4 * changed_faces.len() > mesh.n_faces() {
                    // many changed: all again, in parallel (the others come out the same)
                    let (p, faces) = (&mesh.positions, &mesh.faces);
                    area_normals
                        .par_iter_mut()
                        .zip(faces.par_iter())
                        .for_each(|(n, face)| *n = face_area_normal(p, face));
                } else {
                    let fresh: Vec<Vec3> = changed_faces
                        .par_iter()
                        .map(|&f| face_area_normal(&mesh.positions, &mesh.faces[f as usize]))
                        .collect();
                    for (&f, n) in changed_faces.iter().zip(fresh) {
                        area_normals[f as usize] = n;
                    }
                }
                #[cfg(debug_assertions)]
                {
                    let full = VertexFaces::build(nv, &mesh.faces);
                    debug_assert!(
                        (0..nv).all(|v| full.of(v) == vf.of(v)),
                        "incremental vertex faces differ from a full build"
                    );
                    debug_assert!(
                        face_area_normals(&mesh.positions, &mesh.faces) == area_normals,
                        "incremental face normals differ from a full build"
                    );
                }
                if rules.feature_cos.is_none() {
                    // without dihedral features, a vertex's frame depends on its faces only:
                    // only those around a flip are built again, and the neighbourhoods of the
                    // vertices within `rings − 1` rings of them
                    let h = &flipper.as_ref().expect("flips ran").mesh;
                    rebuild_frame(&mut frame, &changed, mesh, &vf, h, &rules);
                    if let Some(n) = nbhd.as_mut() {
                        let affected = dilate(&changed, &frame, options.rings.saturating_sub(1));
                        n.rebuild(&frame, options.rings, &affected);
                    }
                    #[cfg(debug_assertions)]
                    {
                        let full = build_frame(mesh, &vf, &area_normals, &rules, 0);
                        debug_assert!(
                            (0..nv).all(|v| full.ring(v) == frame.ring(v))
                                && full.kind == frame.kind,
                            "incremental frame differs from a full build"
                        );
                        if let (Some(n), Some(f)) = (nbhd.as_ref(), neighbourhoods(&full)) {
                            debug_assert!(
                                (0..nv).all(|v| n.of(v) == f.of(v)),
                                "incremental neighbourhoods differ from a full build"
                            );
                        }
                    }
                } else {
                    frame = build_frame(mesh, &vf, &area_normals, &rules, ring_slack);
                    nbhd = neighbourhoods(&frame);
                }
                free = free_vertices(&frame);
            }
        }
        if options.lst_damping {
            vertex_normals_into(&area_normals, &vf, &mut vertex_normals);
        }
        let lst = nbhd.as_ref().map(|n| (&vertex_normals[..], n));
        propose_angle_weighted(&mesh.positions, &frame, lst, &curves, &mut new);
        let with_volume = options.preserve_volume && comps.len() > 0;
        let skipped = guard(
            &mesh.faces,
            &vf,
            &area_normals,
            &mesh.positions,
            &mut new,
            angle_cos,
            with_volume.then_some(&comps),
            &mut volume_scratch.normals,
            &mut volume_scratch.terms,
        );
        // the area normals of the new positions (the old ones are scratch now)
        std::mem::swap(&mut area_normals, &mut volume_scratch.normals);
        curves.update(&mesh.positions, &new);
        report.skipped_fold += skipped.fold;
        report.skipped_degenerate += skipped.degenerate;
        report.skipped_angle += skipped.angle;
        // `new` keeps the old positions as the buffer of the next proposal
        std::mem::swap(&mut mesh.positions, &mut new);
        if with_volume {
            let volumes = comps.sum_terms(&volume_scratch.terms);
            report.volume_corrections_skipped += correct_volumes(
                &mut mesh.positions,
                &mut area_normals,
                volumes,
                &mesh.faces,
                &vf,
                &comps,
                &targets,
                &free,
                VOLUME_STEPS_SMOOTH,
                &mut volume_scratch,
            );
        }
        report.iterations += 1;
    }
    finish_report(&mut report, original, &mesh.positions);
    report.closed_components = comps.len();
    report.max_volume_change =
        max_relative_change(&comps.volumes(&mesh.positions, &mesh.faces), &targets);
    Ok(report)
}

/// `mesh.clone()`, its large arrays copied in parallel.
fn par_clone(mesh: &SurfaceMesh) -> SurfaceMesh {
    SurfaceMesh {
        positions: mesh.positions.par_iter().copied().collect(),
        faces: mesh.faces.par_iter().copied().collect(),
        markers: mesh.markers.par_iter().copied().collect(),
        marker_table: mesh.marker_table.clone(),
    }
}

/// Angle-weighted, feature-preserving smoothing with optional LST damping and edge flips.
///
/// Each iteration moves every free vertex `x` to `x̄ = Σ (α_i + 1) x_i / Σ (α_i + 1)`, where
/// `x_i` is the projection of `x` onto the plane that perpendicularly bisects the angle
/// `∠(v_{i−1}, v_i, v_{i+1})` at the ring vertex `v_i` (see the module docs and
/// [`SmoothOptions`]), then, with `lst_damping`, damps the move by the local structure tensor
/// `T` of the vertex's `rings`-ring: `x̂ = x + (I + T)⁻¹ (x̄ − x)`, which equals the paper's
/// `x + Σ_k (1 + λ_k)⁻¹ ((x̄ − x)·E_k) E_k`. Between iterations, angle-improving edge flips
/// (when `flips`).
///
/// The input is not changed. Faces, markers and the marker table are kept (flips change faces
/// but never a marker boundary).
///
/// # Errors
/// [`Error::IndexOutOfRange`] / [`Error::InvalidMesh`] for a mesh that fails
/// [`SurfaceMesh::check_indices`]; [`Error::InvalidArgument`] for a `vertex_mask` of the wrong
/// length or a negative or NaN feature angle.
///
/// # References
/// GAMer 2 (Lee et al. 2020), Methods, "Feature preserving mesh smoothing", equations for
/// `x̄` and `x̂`.
///
/// # Examples
/// ```
/// use cellmesh_core::algo::smoothing::{smooth, SmoothOptions};
/// use cellmesh_core::shapes;
/// let mesh = shapes::icosphere(1.0, 2);
/// let (smoothed, report) = smooth(&mesh, &SmoothOptions::default()).unwrap();
/// assert_eq!(smoothed.n_faces(), mesh.n_faces());
/// assert_eq!(report.iterations, 10);
/// ```
pub fn smooth(mesh: &SurfaceMesh, options: &SmoothOptions) -> Result<(SurfaceMesh, SmoothReport)> {
    mesh.check_indices()?;
    check_mask(&options.vertex_mask, mesh.n_vertices())?;
    if let Some(a) = options.feature_angle_deg {
        if !(a >= 0.0) {
            return Err(Error::InvalidArgument(format!(
                "feature_angle_deg must be a non-negative angle in degrees, got {a}"
            )));
        }
    }
    let mut out = par_clone(mesh);
    let angle_cos = if options.guard_min_angle {
        min_angle_cosine(&mesh.positions, &mesh.faces)
    } else {
        None
    };
    let report = smooth_mesh(&mut out, &mesh.positions, options, options.flips, angle_cos)?;
    Ok((out, report))
}

/// Smooth only `vertices` of `mesh`, in place, without edge flips (for local clean-up after
/// decimation or hole filling).
///
/// The smoothing is [`smooth`]'s, restricted to a region: the faces within `options.rings + 1`
/// rings of `vertices` are copied out, smoothed with every other vertex held fixed, and the
/// positions written back, so every listed vertex sees exactly the neighbourhood (and LST) it
/// has in the whole mesh. `options.flips` is ignored; `options.vertex_mask`, when given, further
/// restricts which of the listed vertices move. Ids out of range and duplicates are ignored.
/// `options.preserve_volume` is ignored too (a local clean-up has no closed component to
/// keep): call [`restore_volumes`] after a batch of local operations.
///
/// Costs one `O(V + F)` pass to find the region plus work proportional to the region: call it
/// once for a batch of vertices rather than once per vertex.
pub fn smooth_vertices_in_place(
    mesh: &mut SurfaceMesh,
    vertices: &[u32],
    options: &SmoothOptions,
) -> SmoothReport {
    let nv = mesh.n_vertices();
    if mesh.check_indices().is_err() || vertices.is_empty() {
        return SmoothReport::default();
    }
    let mask_ok = |v: usize| {
        options
            .vertex_mask
            .as_ref()
            .map_or(true, |m| m.get(v).copied().unwrap_or(false))
    };
    let vf = VertexFaces::build(nv, &mesh.faces);
    // region: vertices within `rings` rings of the seeds, then every face touching them
    let mut in_region = vec![false; nv];
    let mut frontier: Vec<u32> = vertices
        .iter()
        .copied()
        .filter(|&v| (v as usize) < nv)
        .collect();
    frontier.sort_unstable();
    frontier.dedup();
    let seeds = frontier.clone();
    for &v in &frontier {
        in_region[v as usize] = true;
    }
    for _ in 0..options.rings.max(1) {
        let mut next = Vec::new();
        for &v in &frontier {
            for &f in vf.of(v as usize) {
                for &w in &mesh.faces[f as usize] {
                    if !in_region[w as usize] {
                        in_region[w as usize] = true;
                        next.push(w);
                    }
                }
            }
        }
        next.sort_unstable();
        frontier = next;
    }
    let mut region_faces: Vec<u32> = (0..nv as u32)
        .filter(|&v| in_region[v as usize])
        .flat_map(|v| vf.of(v as usize).iter().copied())
        .collect();
    region_faces.sort_unstable();
    region_faces.dedup();
    // compact sub-mesh
    let mut local = vec![u32::MAX; nv];
    let mut global = Vec::new();
    let mut faces = Vec::with_capacity(region_faces.len());
    let mut markers = Vec::with_capacity(region_faces.len());
    for &f in &region_faces {
        let face = mesh.faces[f as usize];
        let mut lf = [0u32; 3];
        for k in 0..3 {
            let w = face[k] as usize;
            if local[w] == u32::MAX {
                local[w] = global.len() as u32;
                global.push(face[k]);
            }
            lf[k] = local[w];
        }
        faces.push(lf);
        markers.push(mesh.markers[f as usize]);
    }
    for &s in &seeds {
        // a seed no face uses
        if local[s as usize] == u32::MAX {
            local[s as usize] = global.len() as u32;
            global.push(s);
        }
    }
    let mut sub_mesh = SurfaceMesh {
        positions: global.iter().map(|&g| mesh.positions[g as usize]).collect(),
        faces,
        markers,
        marker_table: Default::default(),
    };
    let mut mask = vec![false; global.len()];
    for &s in &seeds {
        mask[local[s as usize] as usize] = mask_ok(s as usize);
    }
    // the sub-mesh's rim is an open boundary that is not the mesh's: its vertices are masked
    // out, and a seed never touches it (its whole neighbourhood is inside)
    let sub_options = SmoothOptions {
        vertex_mask: Some(mask),
        flips: false,
        preserve_volume: false,
        ..options.clone()
    };
    // the angle guard's threshold is the whole mesh's, as for a masked smoothing of it
    let angle_cos = if options.guard_min_angle {
        min_angle_cosine(&mesh.positions, &mesh.faces)
    } else {
        None
    };
    let before = sub_mesh.positions.clone();
    let report = match smooth_mesh(&mut sub_mesh, &before, &sub_options, false, angle_cos) {
        Ok(r) => r,
        Err(_) => return SmoothReport::default(),
    };
    for (l, &g) in global.iter().enumerate() {
        mesh.positions[g as usize] = sub_mesh.positions[l];
    }
    report
}

/// Face neighbours across each edge (`u32::MAX` on boundary and non-manifold edges).
fn face_neighbours(faces: &[[u32; 3]]) -> Vec<[u32; 3]> {
    let edges = EdgeTable::build(faces);
    (0..faces.len())
        .into_par_iter()
        .map(|f| {
            let mut out = [u32::MAX; 3];
            for (k, o) in out.iter_mut().enumerate() {
                let e = edges.face_edges[f][k];
                if e == crate::mesh::topology::NO_EDGE {
                    continue;
                }
                let fs = edges.faces_of(e as usize);
                if fs.len() == 2 {
                    *o = if fs[0] as usize == f { fs[1] } else { fs[0] };
                }
            }
            out
        })
        .collect()
}

/// Rotate `p` about the axis through `a` with unit direction `u` by the angle whose cosine and
/// sine are `c`, `s` (right hand; Rodrigues' formula).
#[inline]
fn rotate_about(p: Vec3, a: Vec3, u: Vec3, c: f64, s: f64) -> Vec3 {
    let r = sub(p, a);
    let along = scale(u, dot(u, r) * (1.0 - c));
    add(a, add(add(scale(r, c), scale(cross(u, r), s)), along))
}

/// Anisotropic normal-based smoothing: faces are turned towards the weighted mean normal of
/// their neighbours, which removes bumps while keeping sharp features.
///
/// For a vertex `x` and each incident face `i = (x, a, b)` with unit normal `n_i`, the
/// anisotropic mean normal of the (up to three) faces `j` sharing an edge with face `i` is
/// `n̄_i = Σ_j e^{K n_i·n_ij} n_ij / Σ_j e^{K n_i·n_ij}`. `x` is rotated about the opposite
/// edge `ab` by the angle that takes `n_i` onto `n̄_i` (onto its component perpendicular to
/// `ab`, the only part a rotation about `ab` can reach), giving `R(x; e_i, θ_i)`; the new
/// position is the area-weighted mean `Σ a_i R(x; e_i, θ_i) / Σ a_i`. Boundaries, masks,
/// Jacobi updates and the fold/degenerate guards are those of [`smooth`].
///
/// # Errors
/// As [`smooth`]; also [`Error::InvalidArgument`] for `k` negative or not finite.
///
/// # References
/// GAMer 2 (Lee et al. 2020), Methods, "Feature preserving anisotropic normal-based smoothing";
/// Yu, Holst, McCammon (2008); P. Perona, J. Malik (1990) for the exponential weights.
///
/// # Examples
/// ```
/// use cellmesh_core::algo::smoothing::{smooth_normals, NormalSmoothOptions};
/// use cellmesh_core::shapes;
/// let mesh = shapes::icosphere(1.0, 3);
/// let options = NormalSmoothOptions { iterations: 2, k: 2.0, ..Default::default() };
/// let (smoothed, report) = smooth_normals(&mesh, &options).unwrap();
/// assert_eq!(smoothed.faces, mesh.faces);
/// assert!(report.max_displacement < 0.01); // a sphere is already smooth
/// ```
pub fn smooth_normals(
    mesh: &SurfaceMesh,
    options: &NormalSmoothOptions,
) -> Result<(SurfaceMesh, SmoothReport)> {
    mesh.check_indices()?;
    check_mask(&options.vertex_mask, mesh.n_vertices())?;
    if !(options.k >= 0.0) || !options.k.is_finite() {
        return Err(Error::InvalidArgument(format!(
            "k must be a finite non-negative number, got {}",
            options.k
        )));
    }
    let rules = Rules {
        boundary: options.boundary,
        feature_cos: None,
        mask: options.vertex_mask.as_deref(),
    };
    let mut out = mesh.clone();
    let mut report = SmoothReport::default();
    let vf = VertexFaces::build(out.n_vertices(), &out.faces);
    let neighbours = face_neighbours(&out.faces);
    let mut area_normals = face_area_normals(&out.positions, &out.faces);
    let frame = build_frame(&out, &vf, &area_normals, &rules, 0);
    count_kinds(&frame, &mut report);
    let mut curves = Curves::new(&frame, &out.positions);
    let comps = ClosedComponents::build(&out);
    let targets = comps.volumes(&out.positions, &out.faces);
    let movable = free_vertices(&frame);
    let angle_cos = if options.guard_min_angle {
        min_angle_cosine(&out.positions, &out.faces)
    } else {
        None
    };
    let k = options.k;
    let mut volume_scratch = VolumeScratch::default();
    for _ in 0..options.iterations {
        let unit: Vec<Vec3> = area_normals
            .par_iter()
            .map(|&n| normalize_or_zero(n))
            .collect();
        // anisotropic mean normal of every face's neighbours
        let mean: Vec<Vec3> = (0..out.n_faces())
            .into_par_iter()
            .map(|f| {
                let ni = unit[f];
                let mut acc = [0.0; 3];
                let mut sw = 0.0;
                for &j in &neighbours[f] {
                    if j == u32::MAX {
                        continue;
                    }
                    let nj = unit[j as usize];
                    if nj == [0.0; 3] {
                        continue;
                    }
                    // e^{K(n_i·n_j − 1)}: the common factor e^{−K} cancels and nothing overflows
                    let w = (k * (dot(ni, nj) - 1.0)).exp();
                    acc = add(acc, scale(nj, w));
                    sw += w;
                }
                if sw > 0.0 {
                    normalize_or_zero(acc)
                } else {
                    ni
                }
            })
            .collect();
        let positions = &out.positions;
        let faces = &out.faces;
        let mut new: Vec<Vec3> = (0..positions.len())
            .into_par_iter()
            .map(|v| {
                let x = positions[v];
                if matches!(frame.kind[v], Kind::Fixed) {
                    return x;
                }
                let mut acc = [0.0; 3];
                let mut sw = 0.0;
                for &f in vf.of(v) {
                    let face = faces[f as usize];
                    let c = face.iter().position(|&w| w as usize == v).unwrap_or(0);
                    let pa = positions[face[(c + 1) % 3] as usize];
                    let pb = positions[face[(c + 2) % 3] as usize];
                    let area = 0.5 * norm(area_normals[f as usize]);
                    let ni = unit[f as usize];
                    let u = normalize_or_zero(sub(pb, pa));
                    if !(area > 0.0) || u == [0.0; 3] {
                        continue;
                    }
                    // the rotation about u taking n_i onto the part of n̄_i perpendicular to
                    // u: cos θ = n_i · t, sin θ = u · (n_i × t), t that part normalised
                    let target = mean[f as usize];
                    let t = normalize_or_zero(sub(target, scale(u, dot(target, u))));
                    let r = if t == [0.0; 3] {
                        x
                    } else {
                        rotate_about(x, pa, u, dot(ni, t), dot(u, cross(ni, t)))
                    };
                    acc = add(acc, scale(r, area));
                    sw += area;
                }
                if !(sw > 0.0) {
                    return x;
                }
                let d = sub(scale(acc, 1.0 / sw), x);
                let p = match frame.kind[v] {
                    Kind::Curve { a, b, .. } => slide_on_curve(
                        v,
                        x,
                        d,
                        positions[a as usize],
                        positions[b as usize],
                        &curves,
                    ),
                    _ => add(x, d),
                };
                if p.iter().all(|c| c.is_finite()) {
                    p
                } else {
                    x
                }
            })
            .collect();
        let with_volume = options.preserve_volume && comps.len() > 0;
        let skipped = guard(
            faces,
            &vf,
            &area_normals,
            positions,
            &mut new,
            angle_cos,
            with_volume.then_some(&comps),
            &mut volume_scratch.normals,
            &mut volume_scratch.terms,
        );
        std::mem::swap(&mut area_normals, &mut volume_scratch.normals);
        curves.update(positions, &new);
        report.skipped_fold += skipped.fold;
        report.skipped_degenerate += skipped.degenerate;
        report.skipped_angle += skipped.angle;
        out.positions = new;
        if with_volume {
            let volumes = comps.sum_terms(&volume_scratch.terms);
            report.volume_corrections_skipped += correct_volumes(
                &mut out.positions,
                &mut area_normals,
                volumes,
                &out.faces,
                &vf,
                &comps,
                &targets,
                &movable,
                VOLUME_STEPS_SMOOTH,
                &mut volume_scratch,
            );
        }
        report.iterations += 1;
    }
    finish_report(&mut report, &mesh.positions, &out.positions);
    report.closed_components = comps.len();
    report.max_volume_change =
        max_relative_change(&comps.volumes(&out.positions, &out.faces), &targets);
    Ok((out, report))
}

// ---------------------------------------------------------------------------------------------
// Volume preservation

/// Relative volume error below which a component needs no further correction step.
const VOLUME_TOL: f64 = 1e-12;
/// Correction steps after each smoothing iteration (one reaches rounding level; the others are
/// a reserve for steps the guard scaled down).
const VOLUME_STEPS_SMOOTH: usize = 3;
/// Correction steps of [`restore_volumes`] (larger changes, and halved steps to make up).
const VOLUME_STEPS_RESTORE: usize = 16;
/// Halvings of a step that would fold or degenerate a face before it is dropped.
const VOLUME_HALVINGS: usize = 6;
/// A matched pair of components whose volumes differ by more than this factor is refused.
const VOLUME_RATIO_LIMIT: f64 = 2.0;
/// Above this many closed components, [`restore_volumes`] matches them by order only.
const MATCH_BY_POSITION_LIMIT: usize = 2048;

/// The closed components of a mesh: vertex-connected components of the faces in which every
/// edge is used by exactly two faces traversing it in opposite directions and no face repeats
/// a vertex id, numbered in the order of their first face.
struct ClosedComponents {
    /// Closed component of every vertex, `u32::MAX` for the others.
    of_vertex: Vec<u32>,
    /// Closed component of every face, `u32::MAX` for the others: that of its vertices, so it
    /// stays the same when flips change the face (they keep it in its component).
    of_face: Vec<u32>,
    /// Per closed component: the centre the volume is summed about (mean of its vertices when
    /// built), so the tetrahedra are small and the sum accurate.
    centre: Vec<Vec3>,
}

impl ClosedComponents {
    fn build(mesh: &SurfaceMesh) -> Self {
        Self::build_with(mesh, &EdgeTable::build(&mesh.faces))
    }

    /// [`Self::build`] given the mesh's edge table.
    fn build_with(mesh: &SurfaceMesh, edges: &EdgeTable) -> Self {
        let nv = mesh.n_vertices();
        let faces = &mesh.faces;
        let mut parent: Vec<u32> = (0..nv as u32).collect();
        fn find(parent: &mut [u32], mut x: u32) -> u32 {
            while parent[x as usize] != x {
                let g = parent[parent[x as usize] as usize];
                parent[x as usize] = g;
                x = g;
            }
            x
        }
        for f in faces {
            for (a, b) in [(f[0], f[1]), (f[1], f[2])] {
                let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
                if ra != rb {
                    parent[ra.max(rb) as usize] = ra.min(rb);
                }
            }
        }
        let mut id_of_root = vec![u32::MAX; nv];
        let mut face_comp = Vec::with_capacity(faces.len());
        let mut n = 0u32;
        for f in faces {
            let r = find(&mut parent, f[0]) as usize;
            if id_of_root[r] == u32::MAX {
                id_of_root[r] = n;
                n += 1;
            }
            face_comp.push(id_of_root[r]);
        }
        let mut closed = vec![true; n as usize];
        for (fi, f) in faces.iter().enumerate() {
            let finite = f
                .iter()
                .all(|&v| mesh.positions[v as usize].iter().all(|c| c.is_finite()));
            if f[0] == f[1] || f[1] == f[2] || f[0] == f[2] || !finite {
                closed[face_comp[fi] as usize] = false;
            }
        }
        let ne = edges.n_edges();
        let (mut up, mut down) = (vec![0u8; ne], vec![0u8; ne]);
        for (fi, f) in faces.iter().enumerate() {
            for c in 0..3 {
                let e = edges.face_edges[fi][c];
                if e == crate::mesh::topology::NO_EDGE {
                    continue;
                }
                let count = if f[c] < f[(c + 1) % 3] {
                    &mut up
                } else {
                    &mut down
                };
                count[e as usize] = count[e as usize].saturating_add(1);
            }
        }
        for e in 0..ne {
            if up[e] != 1 || down[e] != 1 {
                if let Some(&f) = edges.faces_of(e).first() {
                    closed[face_comp[f as usize] as usize] = false;
                }
            }
        }
        let mut closed_id = vec![u32::MAX; n as usize];
        let mut n_closed = 0u32;
        for c in 0..n as usize {
            if closed[c] {
                closed_id[c] = n_closed;
                n_closed += 1;
            }
        }
        let mut of_vertex = vec![u32::MAX; nv];
        for (fi, f) in faces.iter().enumerate() {
            let c = closed_id[face_comp[fi] as usize];
            for &v in f {
                of_vertex[v as usize] = c;
            }
        }
        let mut sum = vec![[0.0; 3]; n_closed as usize];
        let mut count = vec![0usize; n_closed as usize];
        for (v, &c) in of_vertex.iter().enumerate() {
            if c != u32::MAX {
                sum[c as usize] = add(sum[c as usize], mesh.positions[v]);
                count[c as usize] += 1;
            }
        }
        let centre = sum
            .iter()
            .zip(&count)
            .map(|(&s, &k)| scale(s, 1.0 / k.max(1) as f64))
            .collect();
        let of_face = face_comp.iter().map(|&c| closed_id[c as usize]).collect();
        ClosedComponents {
            of_vertex,
            of_face,
            centre,
        }
    }

    fn len(&self) -> usize {
        self.centre.len()
    }

    /// Closed component of face `f`, `u32::MAX` for the others.
    #[inline]
    fn of_face(&self, f: usize) -> u32 {
        self.of_face[f]
    }

    /// Signed enclosed volume of every closed component (positive for outward faces); the
    /// face terms are computed in parallel and summed in face order, so the result does not
    /// depend on the number of threads.
    fn volumes(&self, positions: &[Vec3], faces: &[[u32; 3]]) -> Vec<f64> {
        let terms: Vec<f64> = faces
            .par_iter()
            .enumerate()
            .map(|(fi, f)| self.volume_term(positions, fi, f))
            .collect();
        self.sum_terms(&terms)
    }

    /// The term of face `f` in its component's volume (0 outside closed components).
    #[inline]
    fn volume_term(&self, positions: &[Vec3], fi: usize, f: &[u32; 3]) -> f64 {
        let c = self.of_face(fi);
        if c == u32::MAX {
            return 0.0;
        }
        let o = self.centre[c as usize];
        let a = sub(positions[f[0] as usize], o);
        let b = sub(positions[f[1] as usize], o);
        let d = sub(positions[f[2] as usize], o);
        dot(a, cross(b, d)) / 6.0
    }

    /// The volumes from the face terms, summed in face order.
    fn sum_terms(&self, terms: &[f64]) -> Vec<f64> {
        sum_in_order(
            self.len(),
            self.of_face
                .iter()
                .zip(terms)
                .map(|(&c, &t)| ((c != u32::MAX).then_some(c as usize), t)),
        )
    }

    /// Area-weighted centroid of every closed component's surface.
    fn centroids(&self, positions: &[Vec3], faces: &[[u32; 3]]) -> Vec<Vec3> {
        let mut acc = vec![[0.0; 3]; self.len()];
        let mut area = vec![0.0; self.len()];
        for (fi, f) in faces.iter().enumerate() {
            let c = self.of_face(fi);
            if c == u32::MAX {
                continue;
            }
            let p = [
                positions[f[0] as usize],
                positions[f[1] as usize],
                positions[f[2] as usize],
            ];
            let a = 0.5 * norm(cross(sub(p[1], p[0]), sub(p[2], p[0])));
            let m = scale(add(add(p[0], p[1]), p[2]), a / 3.0);
            acc[c as usize] = add(acc[c as usize], m);
            area[c as usize] += a;
        }
        acc.iter()
            .zip(&area)
            .map(|(&s, &a)| if a > 0.0 { scale(s, 1.0 / a) } else { s })
            .collect()
    }
}

/// `out[c] += x` for every `(Some(c), x)` of `items` in their order, into `n` zeros: the same
/// sums, rounding included, as that loop, with the running sum of the current `c` kept in a
/// register (a long run of one `c` does not wait for a store and a reload per item).
fn sum_in_order(n: usize, items: impl Iterator<Item = (Option<usize>, f64)>) -> Vec<f64> {
    let mut out = vec![0.0; n];
    let mut cur = usize::MAX;
    let mut acc = 0.0;
    for (c, x) in items {
        let Some(c) = c else { continue };
        if c != cur {
            if cur != usize::MAX {
                out[cur] = acc;
            }
            cur = c;
            acc = out[c];
        }
        acc += x;
    }
    if cur != usize::MAX {
        out[cur] = acc;
    }
    out
}

/// Largest `|V − target| / |target|` over the components with a usable target.
fn max_relative_change(volumes: &[f64], targets: &[f64]) -> f64 {
    volumes
        .iter()
        .zip(targets)
        .filter(|(_, t)| t.is_finite() && **t != 0.0)
        .map(|(v, t)| ((v - t) / t).abs())
        .fold(0.0, f64::max)
}

/// Buffers of [`correct_volumes`], kept across calls so the large arrays are not allocated
/// (and faulted in) again every iteration.
#[derive(Default)]
struct VolumeScratch {
    positions: Vec<Vec3>,
    normals: Vec<Vec3>,
    terms: Vec<f64>,
    grad: Vec<(Vec3, f64)>,
}

/// Bring every closed component's volume back to its target: each step moves the component's
/// `movable` vertices by a uniform `δ` along their unit area-weighted vertex normals, with
/// `δ = (V_target − V) / Σ |∇_v V|` (`∇_v V = Σ_{f∋v} (b − a) × (c − a) / 6`, so the volume
/// changes by `δ Σ |∇_v V|` to first order) as the start of Newton's method on the exact
/// volume along those directions, a cubic in `δ` ([`volume_cubics`]), and repeats for up to
/// `steps` steps until the relative error is below [`VOLUME_TOL`]. A step that would fold or degenerate a face (the
/// guard of [`smooth`], judged against the positions before the step) is halved up to
/// [`VOLUME_HALVINGS`] times and then dropped for that component; a component with no movable
/// vertex is left as it is. Returns the number of steps scaled down, dropped or impossible.
///
/// `area_normals` and `volumes` are those of `positions` on entry (as [`guard`] gives them);
/// `area_normals` are those of the corrected positions on return. Each step's check of the
/// faces also gives their new normals and volume terms, so a step costs one pass over the
/// faces.
#[allow(clippy::too_many_arguments)]
fn correct_volumes(
    positions: &mut Vec<Vec3>,
    area_normals: &mut Vec<Vec3>,
    volumes: Vec<f64>,
    faces: &[[u32; 3]],
    vf: &impl Incidence,
    comps: &ClosedComponents,
    targets: &[f64],
    movable: &[bool],
    steps: usize,
    scratch: &mut VolumeScratch,
) -> usize {
    let nc = comps.len();
    let nv = positions.len();
    let mut skipped = 0usize;
    let mut given_up = vec![false; nc];
    let mut vol = volumes;
    for _ in 0..steps {
        let active: Vec<bool> = (0..nc)
            .map(|c| {
                let t = targets[c];
                !given_up[c]
                    && t.is_finite()
                    && t != 0.0
                    && vol[c].is_finite()
                    && ((t - vol[c]) / t).abs() > VOLUME_TOL
            })
            .collect();
        if !active.iter().any(|&a| a) {
            break;
        }
        let comp_of = |v: usize| {
            let c = comps.of_vertex[v];
            (c != u32::MAX && active[c as usize] && movable[v]).then_some(c as usize)
        };
        // unit normal and |∇V| of every movable vertex of an active component
        let normals = &*area_normals;
        par_resize(&mut scratch.grad, nv, ([0.0; 3], 0.0));
        scratch.grad.par_iter_mut().enumerate().for_each(|(v, g)| {
            *g = if comp_of(v).is_none() {
                ([0.0; 3], 0.0)
            } else {
                let mut s = [0.0; 3];
                for &f in vf.faces_of(v) {
                    s = add(s, normals[f as usize]);
                }
                let l = norm(s);
                if l > 0.0 && l.is_finite() {
                    (scale(s, 1.0 / l), l / 6.0)
                } else {
                    ([0.0; 3], 0.0)
                }
            }
        });
        let grad = &scratch.grad;
        let weight = sum_in_order(nc, grad.iter().enumerate().map(|(v, g)| (comp_of(v), g.1)));
        let mut delta = vec![0.0; nc];
        for c in 0..nc {
            if !active[c] {
                continue;
            }
            if weight[c] > 0.0 {
                delta[c] = (targets[c] - vol[c]) / weight[c];
            } else {
                given_up[c] = true;
                skipped += 1;
            }
        }
        // with every movable vertex moving by δ along its fixed direction, a component's
        // volume is a cubic in δ: solve it rather than take the first-order step, so that one
        // step reaches the target up to rounding
        let cubics = volume_cubics(positions, faces, comps, grad, &delta);
        for c in 0..nc {
            if delta[c] != 0.0 {
                delta[c] = solve_volume_cubic(vol[c], cubics[c], targets[c], delta[c]);
            }
        }
        let old = &*positions;
        let new = &mut scratch.positions;
        par_resize(new, nv, [0.0; 3]);
        par_resize(&mut scratch.normals, faces.len(), [0.0; 3]);
        par_resize(&mut scratch.terms, faces.len(), 0.0);
        let mut halvings = vec![0usize; nc];
        loop {
            new.par_iter_mut().enumerate().for_each(|(v, p)| {
                *p = match comp_of(v) {
                    Some(c) if delta[c] != 0.0 => {
                        let q = add(old[v], scale(grad[v].0, delta[c]));
                        if q.iter().all(|x| x.is_finite()) {
                            q
                        } else {
                            old[v]
                        }
                    }
                    _ => old[v],
                }
            });
            // new normals and volume terms of every face, and the components a bad face stops
            let new_ref = &*new;
            let mut bad: Vec<u32> = faces
                .par_iter()
                .zip(scratch.normals.par_iter_mut())
                .zip(scratch.terms.par_iter_mut())
                .enumerate()
                .filter_map(|(f, ((face, n), t))| {
                    *n = face_area_normal(new_ref, face);
                    *t = comps.volume_term(new_ref, f, face);
                    let c = comps.of_face(f);
                    let degenerate_ids =
                        face[0] == face[1] || face[1] == face[2] || face[0] == face[2];
                    let bad = c != u32::MAX
                        && delta[c as usize] != 0.0
                        && !degenerate_ids
                        && check_face_with(*face, *n, normals[f], old, new_ref, None).is_some();
                    bad.then_some(c)
                })
                .collect();
            bad.sort_unstable();
            bad.dedup();
            if bad.is_empty() {
                break;
            }
            for &c in &bad {
                let c = c as usize;
                if halvings[c] == 0 {
                    skipped += 1;
                }
                halvings[c] += 1;
                if halvings[c] > VOLUME_HALVINGS {
                    delta[c] = 0.0;
                    given_up[c] = true;
                } else {
                    delta[c] *= 0.5;
                }
            }
        }
        vol = comps.sum_terms(&scratch.terms);
        std::mem::swap(positions, &mut scratch.positions);
        std::mem::swap(area_normals, &mut scratch.normals);
    }
    skipped
}

/// Coefficients `[k1, k2, k3]` of every closed component's volume `V(δ) = V + k1 δ + k2 δ² +
/// k3 δ³` when each vertex `v` moves to `x_v + δ d_v`, with `d_v = grad[v].0` (zero for the
/// vertices that stay), for the components with `delta ≠ 0` (zeros for the others). Each face
/// `(a, b, c)` (about its component's centre) adds the expansion of `det(a + δA, b + δB, c +
/// δC) / 6`. Summed in fixed chunks of faces, so the result does not depend on the number of
/// threads.
fn volume_cubics(
    positions: &[Vec3],
    faces: &[[u32; 3]],
    comps: &ClosedComponents,
    grad: &[(Vec3, f64)],
    delta: &[f64],
) -> Vec<[f64; 3]> {
    const CHUNK: usize = 8192;
    let nc = comps.len();
    let partial: Vec<Vec<[f64; 3]>> = faces
        .par_chunks(CHUNK)
        .zip(comps.of_face.par_chunks(CHUNK))
        .map(|(chunk, comp)| {
            let mut sums = vec![[0.0; 3]; nc];
            for (f, &c) in chunk.iter().zip(comp) {
                if c == u32::MAX || delta[c as usize] == 0.0 {
                    continue;
                }
                if f[0] == f[1] || f[1] == f[2] || f[0] == f[2] {
                    continue;
                }
                let o = comps.centre[c as usize];
                let a = sub(positions[f[0] as usize], o);
                let b = sub(positions[f[1] as usize], o);
                let d = sub(positions[f[2] as usize], o);
                let (da, db, dd) = (
                    grad[f[0] as usize].0,
                    grad[f[1] as usize].0,
                    grad[f[2] as usize].0,
                );
                let bd = cross(b, d);
                let bd_ = cross(db, d);
                let b_d = cross(b, dd);
                let dbdd = cross(db, dd);
                let k1 = dot(da, bd) + dot(a, bd_) + dot(a, b_d);
                let k2 = dot(da, bd_) + dot(da, b_d) + dot(a, dbdd);
                let k3 = dot(da, dbdd);
                let s = &mut sums[c as usize];
                s[0] += k1 / 6.0;
                s[1] += k2 / 6.0;
                s[2] += k3 / 6.0;
            }
            sums
        })
        .collect();
    let mut total = vec![[0.0; 3]; nc];
    for sums in &partial {
        for (t, s) in total.iter_mut().zip(sums) {
            for k in 0..3 {
                t[k] += s[k];
            }
        }
    }
    total
}

/// The offset `δ` with `v + k1 δ + k2 δ² + k3 δ³ = target`, by Newton's method from the
/// first-order guess `guess`; the guess itself when Newton does not settle on a root near it.
fn solve_volume_cubic(v: f64, [k1, k2, k3]: [f64; 3], target: f64, guess: f64) -> f64 {
    let mut d = guess;
    for _ in 0..30 {
        let g = v - target + d * (k1 + d * (k2 + d * k3));
        let dg = k1 + d * (2.0 * k2 + d * 3.0 * k3);
        if !(dg != 0.0) || !dg.is_finite() {
            break;
        }
        let step = g / dg;
        d -= step;
        if !(step.abs() > 1e-15 * d.abs()) {
            break;
        }
    }
    if d.is_finite() && (d - guess).abs() <= 0.5 * guess.abs() {
        d
    } else {
        guess
    }
}

/// Movable vertices for the volume correction: the free ones (not on a curve, not fixed).
fn free_vertices(frame: &Frame) -> Vec<bool> {
    frame
        .kind
        .par_iter()
        .map(|k| matches!(k, Kind::Free))
        .collect()
}

/// `v.resize(n, x)` for a scratch buffer that is overwritten before it is read: a buffer of
/// another length is allocated anew and filled in parallel (the pages of a large one are
/// first touched by all threads, not one).
fn par_resize<T: Copy + Send + Sync>(v: &mut Vec<T>, n: usize, x: T) {
    if v.len() != n {
        *v = Vec::new();
        *v = (0..n).into_par_iter().map(|_| x).collect();
    }
}

/// What [`restore_volumes`] / [`restore_volumes_to`] did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct VolumeReport {
    /// Closed components of the mesh (each matched with a reference component or a target).
    pub closed_components: usize,
    /// Signed volumes of the closed components before the correction, in component order
    /// (order of their first face).
    pub volumes_before: Vec<f64>,
    /// The target volumes, in the same order.
    pub targets: Vec<f64>,
    /// Largest `|V − V_target| / |V_target|` over the closed components before the correction.
    pub max_volume_change_before: f64,
    /// The same after the correction.
    pub max_volume_change: f64,
    /// Correction steps scaled down or dropped by the fold/degenerate guard, or impossible
    /// for a component without free vertices.
    pub corrections_skipped: usize,
    /// Vertices moved.
    pub vertices_moved: usize,
    /// Largest distance a vertex moved.
    pub max_displacement: f64,
}

/// Signed enclosed volume of every closed component of `mesh` (positive when its faces point
/// outward), in the order of each component's first face.
///
/// A closed component is a vertex-connected component of the faces in which every edge is used
/// by exactly two faces that traverse it in opposite directions (so it is closed and
/// consistently oriented) and no face repeats a vertex id. Other components are left out.
/// Volumes are summed about each component's vertex centroid, for accuracy.
///
/// # Examples
/// ```
/// use cellmesh_core::algo::smoothing::closed_component_volumes;
/// use cellmesh_core::shapes;
/// let v = closed_component_volumes(&shapes::icosphere(1.0, 4));
/// assert_eq!(v.len(), 1);
/// assert!((v[0] - 4.0 / 3.0 * std::f64::consts::PI).abs() < 0.02);
/// ```
pub fn closed_component_volumes(mesh: &SurfaceMesh) -> Vec<f64> {
    if mesh.check_indices().is_err() {
        return Vec::new();
    }
    ClosedComponents::build(mesh).volumes(&mesh.positions, &mesh.faces)
}

/// Restore the enclosed volume of every closed component of `mesh` to the volume of the
/// matching closed component of `reference` (e.g. the mesh before decimation), in place.
///
/// Closed components are those of [`closed_component_volumes`]. Both meshes must have the same
/// number of them. They are matched greedily by the cost `|ln(V/V_ref)| + |c − c_ref| /
/// V_ref^{1/3}` (`c` the area-weighted centroid of the surface), cheapest pair first, so
/// the matching does not depend on how an operation reordered faces or vertices; above
/// 2048 closed components they are matched by the order of their first face. Each
/// component is then corrected as by [`restore_volumes_to`].
///
/// # Errors
/// [`Error::IndexOutOfRange`] / [`Error::InvalidMesh`] for a mesh that fails
/// [`SurfaceMesh::check_indices`]; [`Error::InvalidArgument`] when the numbers of closed
/// components differ, or a matched pair has volumes of opposite sign or differing by more than
/// a factor 2 (the components do not correspond). `mesh` is unchanged on error.
///
/// # Examples
/// ```
/// use cellmesh_core::algo::smoothing::{closed_component_volumes, restore_volumes};
/// use cellmesh_core::shapes;
/// let reference = shapes::icosphere(1.0, 3);
/// let mut shrunk = reference.clone();
/// for p in &mut shrunk.positions {
///     *p = [p[0] * 0.98, p[1] * 0.98, p[2] * 0.98];
/// }
/// let report = restore_volumes(&mut shrunk, &reference).unwrap();
/// assert!(report.max_volume_change < 1e-9);
/// let (v, v0) = (closed_component_volumes(&shrunk)[0], closed_component_volumes(&reference)[0]);
/// assert!(((v - v0) / v0).abs() < 1e-9);
/// ```
pub fn restore_volumes(mesh: &mut SurfaceMesh, reference: &SurfaceMesh) -> Result<VolumeReport> {
    mesh.check_indices()?;
    reference.check_indices()?;
    let ref_comps = ClosedComponents::build(reference);
    let comps = ClosedComponents::build(mesh);
    let (n, n_ref) = (comps.len(), ref_comps.len());
    if n != n_ref {
        return Err(Error::InvalidArgument(format!(
            "the mesh has {n} closed components but the reference has {n_ref}: cannot match volumes"
        )));
    }
    let ref_vol = ref_comps.volumes(&reference.positions, &reference.faces);
    let vol = comps.volumes(&mesh.positions, &mesh.faces);
    let targets: Vec<f64> = if n <= 1 || n > MATCH_BY_POSITION_LIMIT {
        ref_vol.clone()
    } else {
        let rc = ref_comps.centroids(&reference.positions, &reference.faces);
        let cc = comps.centroids(&mesh.positions, &mesh.faces);
        let mut pairs: Vec<(f64, u32, u32)> = Vec::with_capacity(n * n);
        for i in 0..n {
            for j in 0..n {
                let (v, r) = (vol[i], ref_vol[j]);
                let ratio = v / r;
                let cost = if ratio > 0.0 && ratio.is_finite() {
                    ratio.ln().abs() + dist(cc[i], rc[j]) / r.abs().cbrt()
                } else {
                    f64::INFINITY
                };
                pairs.push((cost, i as u32, j as u32));
            }
        }
        pairs.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
        let mut target = vec![f64::NAN; n];
        let mut used = vec![false; n];
        for (_, i, j) in pairs {
            if target[i as usize].is_nan() && !used[j as usize] {
                target[i as usize] = ref_vol[j as usize];
                used[j as usize] = true;
            }
        }
        target
    };
    restore_with(mesh, &comps, vol, targets)
}

/// Set the enclosed volume of every closed component of `mesh` (in the order of
/// [`closed_component_volumes`]) to `targets`, in place.
///
/// Each component's free vertices (not on an open or marker boundary, on one fan of faces,
/// with a finite position) move by a uniform offset `δ` along their unit area-weighted vertex
/// normals, `δ = (V_target − V) / Σ_v |∇_v V|`, repeated (Newton steps, up to 16) until the
/// relative error is below `1e-12`. Boundary and marker-curve vertices do not move, so curves
/// keep their place. A step that would turn a face over or degenerate it (the guard of
/// [`smooth`]) is halved, up to 6 times, then dropped (counted in
/// [`VolumeReport::corrections_skipped`]). A uniform offset suits small changes (a few per
/// cent, like those of decimation or smoothing); larger ones are refused.
///
/// # Errors
/// As [`restore_volumes`]: wrong number of targets, or a target of the other sign or more than
/// a factor 2 from the current volume.
pub fn restore_volumes_to(mesh: &mut SurfaceMesh, targets: &[f64]) -> Result<VolumeReport> {
    mesh.check_indices()?;
    let comps = ClosedComponents::build(mesh);
    if targets.len() != comps.len() {
        return Err(Error::InvalidArgument(format!(
            "{} target volumes for {} closed components",
            targets.len(),
            comps.len()
        )));
    }
    let vol = comps.volumes(&mesh.positions, &mesh.faces);
    restore_with(mesh, &comps, vol, targets.to_vec())
}

fn restore_with(
    mesh: &mut SurfaceMesh,
    comps: &ClosedComponents,
    volumes_before: Vec<f64>,
    targets: Vec<f64>,
) -> Result<VolumeReport> {
    for (c, (&v, &t)) in volumes_before.iter().zip(&targets).enumerate() {
        let ratio = v / t;
        if !(1.0 / VOLUME_RATIO_LIMIT..=VOLUME_RATIO_LIMIT).contains(&ratio) {
            return Err(Error::InvalidArgument(format!(
                "closed component {c}: volume {v} cannot be restored to {t} (opposite sign or \
                 more than a factor {VOLUME_RATIO_LIMIT} apart; the components do not match)"
            )));
        }
    }
    let mut report = VolumeReport {
        closed_components: comps.len(),
        max_volume_change_before: max_relative_change(&volumes_before, &targets),
        volumes_before,
        targets,
        ..Default::default()
    };
    if comps.len() == 0 {
        return Ok(report);
    }
    let rules = Rules {
        boundary: BoundaryMode::Slide,
        feature_cos: None,
        mask: None,
    };
    let vf = VertexFaces::build(mesh.n_vertices(), &mesh.faces);
    let mut area_normals = face_area_normals(&mesh.positions, &mesh.faces);
    let frame = build_frame(mesh, &vf, &area_normals, &rules, 0);
    let movable = free_vertices(&frame);
    let before = mesh.positions.clone();
    report.corrections_skipped = correct_volumes(
        &mut mesh.positions,
        &mut area_normals,
        report.volumes_before.clone(),
        &mesh.faces,
        &vf,
        comps,
        &report.targets,
        &movable,
        VOLUME_STEPS_RESTORE,
        &mut VolumeScratch::default(),
    );
    let after = comps.volumes(&mesh.positions, &mesh.faces);
    report.max_volume_change = max_relative_change(&after, &report.targets);
    let mut tmp = SmoothReport::default();
    finish_report(&mut tmp, &before, &mesh.positions);
    report.vertices_moved = tmp.vertices_moved;
    report.max_displacement = tmp.max_displacement;
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shapes;

    #[test]
    fn damping_matches_eigen_form() {
        let t: Sym3 = [2.0, 0.5, 0.1, 0.3, -0.2, 0.05];
        let d = [0.3, -0.7, 0.2];
        let lst = super::super::lst::eigen_symmetric(&t);
        let mut expect = [0.0; 3];
        for k in 0..3 {
            let e = lst.eigenvectors[k];
            expect = add(expect, scale(e, dot(d, e) / (1.0 + lst.eigenvalues[k])));
        }
        let got = damp(&t, d);
        for c in 0..3 {
            assert!((got[c] - expect[c]).abs() < 1e-12);
        }
    }

    #[test]
    fn one_ring_frame() {
        let m = shapes::one_ring(6);
        let vf = VertexFaces::build(m.n_vertices(), &m.faces);
        let an = face_area_normals(&m.positions, &m.faces);
        let rules = Rules {
            boundary: BoundaryMode::Slide,
            feature_cos: None,
            mask: None,
        };
        let f = build_frame(&m, &vf, &an, &rules, 0);
        assert_eq!(f.kind[0], Kind::Free);
        assert_eq!(f.ring(0), &[1, 2, 3, 4, 5, 6]);
        // rim vertex 1: fan 2 → 0 → 6, curve ends 2 and 6
        assert_eq!(f.ring(1), &[2, 0, 6]);
        assert_eq!(
            f.kind[1],
            Kind::Curve {
                a: 2,
                b: 6,
                closed: false
            }
        );
    }

    #[test]
    fn regular_one_ring_centre_stays() {
        let m = shapes::one_ring(6);
        let vf = VertexFaces::build(m.n_vertices(), &m.faces);
        let an = face_area_normals(&m.positions, &m.faces);
        let rules = Rules {
            boundary: BoundaryMode::Fixed,
            feature_cos: None,
            mask: None,
        };
        let f = build_frame(&m, &vf, &an, &rules, 0);
        let t = angle_weighted_target([0.1, 0.05, 0.0], f.ring(0), true, &m.positions).unwrap();
        // the regular hexagon's balanced point is its centre: the target moves towards it
        assert!(norm(t) < norm([0.1, 0.05, 0.0]));
    }
}
