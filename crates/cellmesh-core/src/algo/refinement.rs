//! Conforming refinement: 1→4 splits of selected faces with red–green closure, new vertices
//! placed on an interpolating subdivision surface.
//!
//! # Conventions
//! - One *round* splits a set of edges at once. Every face is then replaced according to how many
//!   of its edges are split (the red–green pattern):
//!   - 3 split edges: 1→4 ("red": three corner triangles and the middle one);
//!   - 2 split edges: the corner triangle at the vertex shared by the two split edges, and the
//!     remaining quadrilateral cut along the diagonal whose two triangles have the larger minimum
//!     angle (ties take the diagonal from the first split edge's midpoint, so the result is
//!     deterministic) — or, with [`TwoSplitRule::Promote`], the third edge is split too and the
//!     face becomes a 1→4 (this can spread through the mesh, like red refinement);
//!   - 1 split edge: 1→2 ("green": the midpoint is joined to the opposite corner);
//!   - 0: unchanged.
//!
//!   Since a face's children depend only on which of its edges are split, and a split edge gets
//!   one new vertex shared by all its faces, the result is conforming: no T-junctions, a closed
//!   input stays closed and the Euler characteristic is unchanged.
//! - With a face mask, the split edges are the edges of the selected faces (one round). With
//!   `max_edge_length`, the split edges are those longer than it, and rounds repeat until no edge
//!   is longer or `max_rounds` is reached.
//! - New vertex `i` of a round is the `i`-th split edge in ascending `(a, b)` order of the edge
//!   table; faces are emitted in input order, the children of a face together. Positions are
//!   computed in parallel from the mesh before the round, so the output is identical for any
//!   thread count.
//! - Markers: every child inherits the marker of its parent face; the marker table is kept.
//! - Faces are kept counter-clockwise: children have the orientation of their parent.
//!
//! # Placement of new vertices ([`Placement`])
//! - `Midpoint`: the edge midpoint. The refined mesh is the same piecewise-flat surface, so areas
//!   (also per marker) and the enclosed volume are exactly preserved.
//! - `Butterfly` (default): the modified butterfly scheme, interpolating (old vertices do not move):
//!   - interior edge, both endpoints of valence 6: the 8-point stencil
//!     `1/2 (v₁ + v₂) + 1/8 (a₁ + a₂) − 1/16 (c₁ + c₂ + c₃ + c₄)`;
//!   - one endpoint of valence `k ≠ 6`: its one-ring stencil `3/4 v + Σ sⱼ wⱼ` with
//!     `sⱼ = (1/4 + cos(2πj/k) + 1/2 cos(4πj/k)) / k` for `k ≥ 5`, `(5/12, −1/12, −1/12)` for `k = 3`,
//!     `(3/8, 0, −1/8, 0)` for `k = 4` (`w₀` is the other endpoint, the ring in fan order);
//!     both extraordinary: the mean of the two stencils;
//!   - an endpoint whose one-ring is not a closed fan (on the boundary, non-manifold, inconsistently
//!     oriented): the other endpoint's stencil if its ring is closed, else the midpoint;
//!   - boundary edges (one face) and marker-boundary edges (two faces with different markers) are
//!     curves: the 4-point rule `9/16 (v₁ + v₂) − 1/16 (v₀ + v₃)` on the polyline of such edges
//!     when both endpoints have exactly two such edges, else the midpoint. A marker interface
//!     thus stays a smooth curve and is not pulled across by surface stencils;
//!   - edges with more than two faces: the midpoint.
//!
//! # References
//! - Zorin, Schröder, Sweldens, "Interpolating subdivision for meshes with arbitrary topology",
//!   SIGGRAPH 1996 (modified butterfly weights).
//! - Dyn, Levin, Gregory, "A 4-point interpolatory subdivision scheme for curve design", CAGD 1987.
//! - Bank, Sherman, Weiser, "Refinement algorithms and data structures for regular local mesh
//!   refinement", 1983 (red–green closure).

use rayon::prelude::*;

use crate::algo::quality::angle_between;
use crate::error::{Error, Result};
use crate::geometry::{add, scale, sub, Vec3};
use crate::mesh::topology::NO_EDGE;
use crate::mesh::{EdgeTable, SurfaceMesh, VertexFaces};

/// Where new vertices go.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Placement {
    /// Edge midpoints: the surface does not change.
    Midpoint,
    /// Modified butterfly (interpolating, smooth away from extraordinary vertices); see the
    /// module documentation for the boundary rules.
    #[default]
    Butterfly,
}

/// What to do with a face that gets exactly two split edges.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum TwoSplitRule {
    /// Split 1→3, choosing the diagonal with the larger minimum angle.
    #[default]
    BestDiagonal,
    /// Split the third edge too (1→4); repeats until no face has exactly two split edges.
    Promote,
}

/// Options of [`refine`].
#[derive(Debug, Clone, PartialEq)]
pub struct RefineOptions {
    /// Faces to split 1→4 (one flag per face). `None` with `max_edge_length == None`: all faces.
    pub faces: Option<Vec<bool>>,
    /// Split every edge longer than this (finite, > 0), repeating up to `max_rounds` rounds.
    pub max_edge_length: Option<f64>,
    /// Upper bound on the rounds of `max_edge_length` refinement. Default 16.
    pub max_rounds: usize,
    /// Placement of new vertices. Default [`Placement::Butterfly`].
    pub placement: Placement,
    /// Closure of faces with two split edges. Default [`TwoSplitRule::BestDiagonal`].
    pub two_split: TwoSplitRule,
}

impl Default for RefineOptions {
    fn default() -> Self {
        RefineOptions {
            faces: None,
            max_edge_length: None,
            max_rounds: 16,
            placement: Placement::Butterfly,
            two_split: TwoSplitRule::BestDiagonal,
        }
    }
}

/// What [`refine`] did.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RefineReport {
    pub faces_before: usize,
    pub faces_after: usize,
    pub vertices_added: usize,
    /// Rounds that split at least one edge.
    pub rounds: usize,
    /// Longest edge of the result (0 for a mesh without edges).
    pub longest_edge: f64,
}

/// Refine a surface mesh conformingly (see the module documentation).
///
/// # Errors
/// - [`Error::InvalidArgument`] when both `faces` and `max_edge_length` are given, the mask has
///   the wrong length, or `max_edge_length` is not finite and positive.
/// - [`Error::InvalidMesh`] / [`Error::IndexOutOfRange`] from [`SurfaceMesh::check_indices`].
///
/// # Examples
/// ```
/// use cellmesh_core::algo::refinement::{refine, RefineOptions};
/// let sphere = cellmesh_core::shapes::icosphere(1.0, 1);
/// let (fine, report) = refine(&sphere, &RefineOptions::default()).unwrap();
/// assert_eq!(fine.n_faces(), 4 * sphere.n_faces());
/// assert_eq!(report.vertices_added, 120);
/// ```
pub fn refine(mesh: &SurfaceMesh, options: &RefineOptions) -> Result<(SurfaceMesh, RefineReport)> {
    mesh.check_indices()?;
    let faces_before = mesh.n_faces();
    if options.faces.is_some() && options.max_edge_length.is_some() {
        return Err(Error::InvalidArgument(
            "give either a face mask or max_edge_length, not both".into(),
        ));
    }
    let mut out = mesh.clone();
    let mut rounds = 0;
    if let Some(limit) = options.max_edge_length {
        if !(limit.is_finite() && limit > 0.0) {
            return Err(Error::InvalidArgument(format!(
                "max_edge_length must be finite and positive, got {limit}"
            )));
        }
        for _ in 0..options.max_rounds {
            let edges = EdgeTable::of(&out);
            let split: Vec<bool> = edges
                .edges
                .par_iter()
                .map(|&[a, b]| {
                    crate::geometry::dist(out.positions[a as usize], out.positions[b as usize])
                        > limit
                })
                .collect();
            if !split.iter().any(|&s| s) {
                break;
            }
            out = split_round(&out, &edges, split, options);
            rounds += 1;
        }
    } else {
        let edges = EdgeTable::of(&out);
        let mut split = vec![false; edges.n_edges()];
        match &options.faces {
            Some(mask) => {
                if mask.len() != mesh.n_faces() {
                    return Err(Error::InvalidArgument(format!(
                        "face mask has {} entries for {} faces",
                        mask.len(),
                        mesh.n_faces()
                    )));
                }
                for (f, &sel) in mask.iter().enumerate() {
                    if sel {
                        for &e in &edges.face_edges[f] {
                            if e != NO_EDGE {
                                split[e as usize] = true;
                            }
                        }
                    }
                }
            }
            None => split.iter_mut().for_each(|s| *s = true),
        }
        if split.iter().any(|&s| s) {
            out = split_round(&out, &edges, split, options);
            rounds = 1;
        }
    }
    let longest_edge = EdgeTable::of(&out)
        .edges
        .iter()
        .map(|&[a, b]| crate::geometry::dist(out.positions[a as usize], out.positions[b as usize]))
        .fold(0.0, f64::max);
    let report = RefineReport {
        faces_before,
        faces_after: out.n_faces(),
        vertices_added: out.n_vertices() - mesh.n_vertices(),
        rounds,
        longest_edge,
    };
    Ok((out, report))
}

/// Split the flagged edges of `mesh` (whose edge table is `edges`) and re-triangulate every face.
fn split_round(
    mesh: &SurfaceMesh,
    edges: &EdgeTable,
    mut split: Vec<bool>,
    options: &RefineOptions,
) -> SurfaceMesh {
    if options.two_split == TwoSplitRule::Promote {
        loop {
            let mut changed = false;
            for fe in &edges.face_edges {
                let flagged = fe
                    .iter()
                    .filter(|&&e| e != NO_EDGE && split[e as usize])
                    .count();
                if flagged == 2 {
                    for &e in fe {
                        if e != NO_EDGE && !split[e as usize] {
                            split[e as usize] = true;
                            changed = true;
                        }
                    }
                }
            }
            if !changed {
                break;
            }
        }
    }
    let split_edges: Vec<u32> = (0..edges.n_edges() as u32)
        .filter(|&e| split[e as usize])
        .collect();
    let n_old = mesh.n_vertices() as u32;
    let mut new_vertex = vec![u32::MAX; edges.n_edges()];
    for (i, &e) in split_edges.iter().enumerate() {
        new_vertex[e as usize] = n_old + i as u32;
    }
    let stencil = Stencils::new(mesh, edges, options.placement);
    let new_positions: Vec<Vec3> = split_edges
        .par_iter()
        .map(|&e| stencil.position(e as usize))
        .collect();
    let mut positions = mesh.positions.clone();
    positions.extend_from_slice(&new_positions);

    let mut faces = Vec::with_capacity(mesh.n_faces() * 2);
    let mut markers = Vec::with_capacity(mesh.n_faces() * 2);
    for (f, tri) in mesh.faces.iter().enumerate() {
        let mid = |i: usize| {
            let e = edges.face_edges[f][i];
            if e == NO_EDGE {
                u32::MAX
            } else {
                new_vertex[e as usize]
            }
        };
        let m = [mid(0), mid(1), mid(2)]; // m[i] on edge tri[i] → tri[i+1]
        let n_split = m.iter().filter(|&&x| x != u32::MAX).count();
        let start = faces.len();
        match n_split {
            0 => faces.push(*tri),
            3 => {
                let [a, b, c] = *tri;
                faces.push([a, m[0], m[2]]);
                faces.push([b, m[1], m[0]]);
                faces.push([c, m[2], m[1]]);
                faces.push([m[0], m[1], m[2]]);
            }
            1 => {
                let i = (0..3).find(|&i| m[i] != u32::MAX).unwrap_or(0);
                let (a, b, c) = (tri[i], tri[(i + 1) % 3], tri[(i + 2) % 3]);
                faces.push([a, m[i], c]);
                faces.push([m[i], b, c]);
            }
            _ => {
                // the unsplit edge is corner u: tri[u] → tri[u+1]
                let u = (0..3).find(|&i| m[i] == u32::MAX).unwrap_or(0);
                let (a, b, c) = (tri[u], tri[(u + 1) % 3], tri[(u + 2) % 3]);
                let mbc = m[(u + 1) % 3]; // on b → c
                let mca = m[(u + 2) % 3]; // on c → a
                // corner triangle at c, then the quad a, b, mbc, mca
                faces.push([c, mca, mbc]);
                let p = |v: u32| positions[v as usize];
                let quality = |t: [[u32; 3]; 2]| {
                    t.iter()
                        .map(|tr| min_angle(p(tr[0]), p(tr[1]), p(tr[2])))
                        .fold(f64::INFINITY, f64::min)
                };
                // diagonal a–mbc, or b–mca
                let option_a = [[a, b, mbc], [a, mbc, mca]];
                let option_b = [[a, b, mca], [b, mbc, mca]];
                let chosen = if quality(option_b) > quality(option_a) {
                    option_b
                } else {
                    option_a
                };
                faces.extend_from_slice(&chosen);
            }
        }
        markers.resize(markers.len() + faces.len() - start, mesh.markers[f]);
    }
    SurfaceMesh {
        positions,
        faces,
        markers,
        marker_table: mesh.marker_table.clone(),
    }
}

/// Smallest interior angle of a triangle; NaN-free (a degenerate triangle scores 0).
fn min_angle(a: Vec3, b: Vec3, c: Vec3) -> f64 {
    let x = angle_between(sub(b, a), sub(c, a));
    let y = angle_between(sub(c, b), sub(a, b));
    let z = angle_between(sub(a, c), sub(b, c));
    let m = x.min(y).min(z);
    if m.is_nan() {
        0.0
    } else {
        m
    }
}

/// Adjacency needed to evaluate the placement rules of one round.
struct Stencils<'a> {
    mesh: &'a SurfaceMesh,
    edges: &'a EdgeTable,
    vf: Option<VertexFaces>,
    /// Per vertex, its "curve" edges (boundary or marker-boundary) in edge-table order.
    curve_neighbours: Vec<Vec<u32>>,
    placement: Placement,
}

impl<'a> Stencils<'a> {
    fn new(mesh: &'a SurfaceMesh, edges: &'a EdgeTable, placement: Placement) -> Self {
        if placement == Placement::Midpoint {
            return Stencils {
                mesh,
                edges,
                vf: None,
                curve_neighbours: Vec::new(),
                placement,
            };
        }
        let mut curve_neighbours = vec![Vec::new(); mesh.n_vertices()];
        for e in 0..edges.n_edges() {
            if Self::is_curve(mesh, edges, e) {
                let [a, b] = edges.edges[e];
                curve_neighbours[a as usize].push(b);
                curve_neighbours[b as usize].push(a);
            }
        }
        Stencils {
            mesh,
            edges,
            vf: Some(VertexFaces::build(mesh.n_vertices(), &mesh.faces)),
            curve_neighbours,
            placement,
        }
    }

    fn is_curve(mesh: &SurfaceMesh, edges: &EdgeTable, e: usize) -> bool {
        let inc = edges.faces_of(e);
        match inc.len() {
            1 => true,
            2 => mesh.markers[inc[0] as usize] != mesh.markers[inc[1] as usize],
            _ => false,
        }
    }

    fn p(&self, v: u32) -> Vec3 {
        self.mesh.positions[v as usize]
    }

    fn position(&self, e: usize) -> Vec3 {
        let [a, b] = self.edges.edges[e];
        let midpoint = scale(add(self.p(a), self.p(b)), 0.5);
        if self.placement == Placement::Midpoint {
            return midpoint;
        }
        let valence = self.edges.valence(e);
        if valence > 2 {
            return midpoint;
        }
        if Self::is_curve(self.mesh, self.edges, e) {
            return self.four_point(a, b).unwrap_or(midpoint);
        }
        let ra = self.ring(a, b);
        let rb = self.ring(b, a);
        match (ra, rb) {
            (Some(ra), Some(rb)) => {
                let (ka, kb) = (ra.len(), rb.len());
                if ka == 6 && kb == 6 {
                    // ring of a from b: [b, x1, x2, x3, x4, x5]; the faces on edge ab have the
                    // opposite vertices ra[1] and ra[5]; the wings are ra[2], ra[4], rb[2], rb[4]
                    let mut q = scale(add(self.p(a), self.p(b)), 0.5);
                    q = add(q, scale(add(self.p(ra[1]), self.p(ra[5])), 1.0 / 8.0));
                    let wings = add(
                        add(self.p(ra[2]), self.p(ra[4])),
                        add(self.p(rb[2]), self.p(rb[4])),
                    );
                    add(q, scale(wings, -1.0 / 16.0))
                } else if ka != 6 && kb != 6 {
                    scale(add(self.one_ring(a, &ra), self.one_ring(b, &rb)), 0.5)
                } else if ka != 6 {
                    self.one_ring(a, &ra)
                } else {
                    self.one_ring(b, &rb)
                }
            }
            (Some(ra), None) => self.one_ring(a, &ra),
            (None, Some(rb)) => self.one_ring(b, &rb),
            (None, None) => midpoint,
        }
    }

    /// The neighbours of `v` in fan order starting at `start`, when the faces around `v` form one
    /// closed, consistently oriented fan without boundary; else `None`.
    fn ring(&self, v: u32, start: u32) -> Option<Vec<u32>> {
        let vf = self.vf.as_ref()?;
        let around = vf.of(v as usize);
        let mut next: Vec<(u32, u32)> = Vec::with_capacity(around.len());
        for &f in around {
            let t = self.mesh.faces[f as usize];
            if t[0] == t[1] || t[1] == t[2] || t[0] == t[2] {
                return None;
            }
            let i = t.iter().position(|&x| x == v)?;
            next.push((t[(i + 1) % 3], t[(i + 2) % 3]));
        }
        next.sort_unstable();
        if next.windows(2).any(|w| w[0].0 == w[1].0) {
            return None;
        }
        let k = next.len();
        if k < 3 {
            return None;
        }
        let mut ring = Vec::with_capacity(k);
        let mut cur = start;
        for _ in 0..k {
            ring.push(cur);
            let i = next.binary_search_by_key(&cur, |&(x, _)| x).ok()?;
            cur = next[i].1;
        }
        if cur != start {
            return None;
        }
        let mut sorted = ring.clone();
        sorted.sort_unstable();
        sorted.dedup();
        (sorted.len() == k).then_some(ring)
    }

    /// The butterfly stencil of an extraordinary (or lone regular) vertex `v` with `ring[0]` the
    /// other endpoint of the edge.
    fn one_ring(&self, v: u32, ring: &[u32]) -> Vec3 {
        let k = ring.len();
        let weights: Vec<f64> = match k {
            3 => vec![5.0 / 12.0, -1.0 / 12.0, -1.0 / 12.0],
            4 => vec![3.0 / 8.0, 0.0, -1.0 / 8.0, 0.0],
            _ => (0..k)
                .map(|j| {
                    let t = 2.0 * std::f64::consts::PI * j as f64 / k as f64;
                    (0.25 + t.cos() + 0.5 * (2.0 * t).cos()) / k as f64
                })
                .collect(),
        };
        let mut q = scale(self.p(v), 0.75);
        for (w, &u) in weights.iter().zip(ring) {
            q = add(q, scale(self.p(u), *w));
        }
        q
    }

    /// The 4-point rule on the curve through edge `a`–`b`.
    fn four_point(&self, a: u32, b: u32) -> Option<Vec3> {
        let na = &self.curve_neighbours[a as usize];
        let nb = &self.curve_neighbours[b as usize];
        if na.len() != 2 || nb.len() != 2 {
            return None;
        }
        let before = if na[0] == b { na[1] } else { na[0] };
        let after = if nb[0] == a { nb[1] } else { nb[0] };
        if before == b || after == a {
            return None;
        }
        let inner = scale(add(self.p(a), self.p(b)), 9.0 / 16.0);
        let outer = scale(add(self.p(before), self.p(after)), -1.0 / 16.0);
        Some(add(inner, outer))
    }
}
