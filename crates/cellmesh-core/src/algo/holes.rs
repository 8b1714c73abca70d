//! Hole filling: boundary loops are triangulated, refined to the density of the surrounding
//! surface and faired so the patch blends in.
//!
//! # Conventions
//! - A *hole* is a closed loop of boundary edges (edges with exactly one face). Loops are traced in
//!   the direction opposite to the faces' own traversal of their boundary edges, so every patch
//!   triangle traverses the rim edge opposite to the surface face there: the patch is oriented
//!   like the surface (counter-clockwise seen from outside).
//! - Which boundary edge follows an incoming one at a vertex `v`: at a manifold boundary vertex
//!   the other boundary edge of the vertex's one fan of faces. At a non-manifold boundary vertex,
//!   where several fans of faces meet (found by walking around `v` across manifold, consistently
//!   oriented edges), the loop continues into a *different* fan: around `v` fans and hole sectors
//!   alternate, and a sector is bounded by the edges of two different fans. With two fans the
//!   choice is unique; with more, the outgoing edge making the smallest angle with the incoming one
//!   (the tightest sector) is taken. Each loop thus bounds one sector at `v`, and once every sector
//!   is filled `v` has a single fan: the loops are split cleanly at pinched vertices and the
//!   result is manifold there. A loop that still visits a vertex twice is split there into simple
//!   loops, each filled on its own. A chain of boundary edges that does not close (inconsistent
//!   orientation) is reported, not filled.
//! - Holes are numbered in the order of their first boundary edge in the edge table; new vertices
//!   and faces are appended after the existing ones in hole order. The existing arrays are not
//!   changed, so `faces[n_faces_before..]` are the patches.
//! - The marker of new faces is given by [`FillMarker`]; the marker table is kept.
//!
//! # Method
//! 1. Triangulation: the dynamic programme of Liepa over the loop's polygon, minimising
//!    lexicographically (largest dihedral angle between neighbouring triangles — including the
//!    surface faces on the rim —, total area). A diagonal that is already an edge of the mesh is
//!    never used (it would make a non-manifold edge); the programme takes the best triangulation
//!    without such diagonals, and the hole is skipped when there is none. O(n³) time and O(n²)
//!    memory in the loop size `n`. Loops that are long — more than [`MAX_DP_EDGES`] edges — or
//!    planar — no rim vertex farther than [`PLANAR_TOLERANCE`] times the loop's diameter from
//!    its best-fit plane — and longer than [`PLANAR_DP_EDGES`] edges are triangulated in their
//!    best-fit plane instead: the rim is projected onto the plane normal to its Newell normal
//!    (the polygon then runs counter-clockwise, so triangles in polygon order are oriented like
//!    the surface) and, when the projection is a simple polygon, cut by ear clipping (exact
//!    orientation predicates; the best-shaped ear first — largest `4√3·area / Σ edge²` —; an
//!    ear is a strictly convex corner whose triangle holds no other remaining corner and whose
//!    diagonal is not an edge of the mesh). No triangle of it folds against the plane. O(n·r)
//!    for `r` non-convex corners, plus an O(n log n) sweep for the simplicity test. When the
//!    projection is not simple (or ear clipping gets stuck on existing edges), short loops go to
//!    the dynamic programme and long ones are triangulated like GAMer's vertex-removal holes:
//!    recursively connect the loop vertex of lowest valence (edges in the mesh plus diagonals
//!    made so far) to the admissible vertex of lowest valence (not a loop neighbour, no existing
//!    edge; ties: the nearer one), splitting the loop in two, until triangles remain; this
//!    ignores the geometry and may fold. Either way the refinement and fairing below shape the
//!    patch.
//! 2. Refinement (Liepa): every rim vertex gets the scale σ = mean length of its edges in the
//!    surface; a patch triangle is split at its centroid `c` (σ_c the mean of its corners) when
//!    `√2·|c − vᵢ| > max(σ_c, σ(vᵢ))` for all three corners, and patch edges are relaxed by flips
//!    (flip when the two opposite angles sum to more than π, the new edge does not exist yet and
//!    the flip folds nothing), until no triangle is split. Relaxation sweeps the patch faces in
//!    index order but visits only faces changed by a split or flip or next to one (the others
//!    cannot flip, unless a flip elsewhere freed the very edge theirs would create), and each round of splits tests only the faces changed since the previous
//!    one: the result is (up to that case) that of full sweeps at a cost proportional to the changes. Splits and
//!    flips keep a planar patch planar and unfolded.
//! 3. Fairing: the positions of the new interior vertices solve the bi-Laplace equation
//!    `(L²x)ᵢ = 0` with the combinatorial graph Laplacian `L` of the mesh and everything outside
//!    the patch interior fixed. This is the discrete thin-plate condition: the patch meets the
//!    surface with continuous tangent planes. `(L²)` restricted to the interior is symmetric
//!    positive definite, and the system is solved by conjugate gradients (three right-hand sides
//!    at once, matrix-free). Patch edges are relaxed once more afterwards, then the new vertices
//!    are moved tangentially towards their neighbours' centroid (five rounds, each followed by
//!    relaxation). A planar loop triangulated in its plane whose faired patch has a face facing
//!    against the plane (fairing bends the patch to meet the surrounding surface tangentially,
//!    e.g. at a cut through a closed surface) keeps its flat refined patch instead.
//!
//! # References
//! - P. Liepa, "Filling holes in meshes", Eurographics Symposium on Geometry Processing, 2003
//!   (weights and refinement).
//! - L. Kobbelt, S. Campagna, J. Vorsatz, H.-P. Seidel, "Interactive multi-resolution modeling on
//!   arbitrary meshes", SIGGRAPH 1998 (fairing by the discrete bi-Laplacian).

use std::collections::{BTreeSet, BinaryHeap, HashMap, HashSet};

use crate::algo::quality::angle_between;
use crate::error::{Error, Result};
use rayon::prelude::*;

use crate::geometry::{add, cross, dist, dot, norm, scale, sub, Vec3};
use crate::mesh::{EdgeTable, SurfaceMesh};

/// Rounds of tangential smoothing and relaxation after fairing.
const TANGENTIAL_ITERATIONS: usize = 5;

/// Loops with more edges than this are triangulated by valence balancing instead of the
/// (cubic-time, quadratic-memory) dynamic programme.
pub const MAX_DP_EDGES: usize = 1000;

/// Planar loops longer than this are triangulated in their plane instead of by the dynamic
/// programme.
pub const PLANAR_DP_EDGES: usize = 64;

/// A loop is planar when no rim vertex is farther than this times the loop's diameter from its
/// best-fit plane.
pub const PLANAR_TOLERANCE: f64 = 1e-3;

/// Marker of the faces that fill a hole.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FillMarker {
    /// This marker for every patch.
    Fixed(i32),
    /// The most common marker of the faces on the hole's rim (ties: the smallest id).
    FromNeighbours,
}

impl Default for FillMarker {
    fn default() -> Self {
        FillMarker::Fixed(0)
    }
}

/// How far a patch is processed after triangulating the hole.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PatchShape {
    /// The triangulation of the rim only (no new vertices): minimum-dihedral, or in the plane
    /// for long and planar loops (see the module documentation).
    Triangulation,
    /// Triangulated, then refined to the surrounding edge length, vertices left on the
    /// triangulation.
    Refined,
    /// Triangulated, refined and faired (bi-Laplacian): the patch blends in. The default.
    #[default]
    Faired,
}

/// Options of [`fill_holes`].
#[derive(Debug, Clone, PartialEq)]
pub struct FillHolesOptions {
    /// Fill only holes with at most this many boundary edges. Default `None`: no limit.
    pub max_loop_edges: Option<usize>,
    /// Fill only holes whose diameter (largest distance between two rim vertices) is at most this.
    /// Default `None`: no limit.
    pub max_hole_diameter: Option<f64>,
    /// Marker of the new faces. Default `Fixed(0)`.
    pub marker: FillMarker,
    /// Default [`PatchShape::Faired`].
    pub patch: PatchShape,
}

impl Default for FillHolesOptions {
    fn default() -> Self {
        FillHolesOptions {
            max_loop_edges: None,
            max_hole_diameter: None,
            marker: FillMarker::default(),
            patch: PatchShape::default(),
        }
    }
}

/// Why a hole was left open.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub enum SkipReason {
    /// More boundary edges than `max_loop_edges`.
    TooManyEdges { limit: usize },
    /// Wider than `max_hole_diameter`.
    TooWide { limit: f64 },
    /// Every triangulation would use a diagonal that is already an edge of the mesh.
    NoManifoldTriangulation,
    /// The boundary edges form a chain that does not close (e.g. inconsistent orientation).
    OpenChain,
}

/// A hole that was not filled.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SkippedHole {
    /// Rim vertices in loop order.
    pub vertices: Vec<u32>,
    pub n_edges: usize,
    /// Largest distance between two rim vertices.
    pub diameter: f64,
    pub reason: SkipReason,
}

/// What [`fill_holes`] did.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct FillHolesReport {
    /// Loops found (after splitting at pinched vertices), open chains included.
    pub holes_found: usize,
    pub holes_filled: usize,
    pub holes_skipped: Vec<SkippedHole>,
    pub faces_added: usize,
    pub vertices_added: usize,
}

/// Fill the holes of a surface mesh (see the module documentation).
///
/// # Errors
/// - [`Error::InvalidArgument`] when `max_hole_diameter` is NaN or negative.
/// - [`Error::InvalidMesh`] / [`Error::IndexOutOfRange`] from [`SurfaceMesh::check_indices`].
///
/// # Examples
/// ```
/// use cellmesh_core::algo::holes::{fill_holes, FillHolesOptions};
/// let cone = cellmesh_core::shapes::open_cone(1.0, 1.0, 12);
/// let (closed, report) = fill_holes(&cone, &FillHolesOptions::default()).unwrap();
/// assert_eq!(report.holes_filled, 1);
/// let a = cellmesh_core::algo::validate::analyze(&closed).unwrap();
/// assert_eq!(a.n_boundary_edges, 0);
/// assert_eq!(a.betti, Ok([1, 0, 1]));
/// ```
pub fn fill_holes(
    mesh: &SurfaceMesh,
    options: &FillHolesOptions,
) -> Result<(SurfaceMesh, FillHolesReport)> {
    mesh.check_indices()?;
    if let Some(d) = options.max_hole_diameter {
        if d.is_nan() || d < 0.0 {
            return Err(Error::InvalidArgument(format!(
                "max_hole_diameter must be a non-negative number, got {d}"
            )));
        }
    }
    let edges = EdgeTable::of(mesh);
    let loops = trace_loops(mesh, &edges);

    let mut out = mesh.clone();
    let mut edge_set: HashSet<u64> = edges.edges.iter().map(|&[a, b]| key(a, b)).collect();
    let adjacency = Adjacency::build(mesh.n_vertices(), &edges);
    let sigma_rim = edges.mean_length_at_vertices(mesh);
    let mut report = FillHolesReport {
        holes_found: loops.len(),
        holes_filled: 0,
        holes_skipped: Vec::new(),
        faces_added: 0,
        vertices_added: 0,
    };
    for hole in loops {
        let diameter = loop_diameter(&mesh.positions, &hole.vertices);
        let n_edges = hole.vertices.len();
        let skip = |reason| SkippedHole {
            vertices: hole.vertices.clone(),
            n_edges,
            diameter,
            reason,
        };
        if !hole.closed {
            report.holes_skipped.push(skip(SkipReason::OpenChain));
            continue;
        }
        if let Some(limit) = options.max_loop_edges {
            if n_edges > limit {
                report
                    .holes_skipped
                    .push(skip(SkipReason::TooManyEdges { limit }));
                continue;
            }
        }
        if let Some(limit) = options.max_hole_diameter {
            if diameter > limit {
                report
                    .holes_skipped
                    .push(skip(SkipReason::TooWide { limit }));
                continue;
            }
        }
        let rim: Vec<Vec3> = hole
            .vertices
            .iter()
            .map(|&v| mesh.positions[v as usize])
            .collect();
        let plane_normal = polygon_normal(&rim);
        let planar = distance_from_plane(&rim, plane_normal) <= PLANAR_TOLERANCE * diameter;
        let in_plane = if n_edges > MAX_DP_EDGES || (planar && n_edges > PLANAR_DP_EDGES) {
            triangulate_in_plane(mesh, &hole, plane_normal, &edge_set)
        } else {
            None
        };
        // a planar patch triangulated in its plane must not fold: checked after fairing
        let fold_check =
            (planar && in_plane.is_some()).then(|| scale(plane_normal, 1.0 / norm(plane_normal)));
        let triangles = if in_plane.is_some() {
            in_plane
        } else if n_edges <= MAX_DP_EDGES {
            triangulate(mesh, &hole, &edge_set)
        } else {
            triangulate_by_valence(mesh, &hole, &edge_set, &adjacency)
        };
        let Some(triangles) = triangles else {
            report
                .holes_skipped
                .push(skip(SkipReason::NoManifoldTriangulation));
            continue;
        };
        let mut patch = Patch::default();
        for t in triangles {
            for i in 0..3 {
                edge_set.insert(key(t[i], t[(i + 1) % 3]));
            }
            patch.push(t);
        }
        let first_new_vertex = out.positions.len();
        if options.patch != PatchShape::Triangulation {
            let mut sigma: HashMap<u32, f64> = hole
                .vertices
                .iter()
                .map(|&v| (v, sigma_rim[v as usize]))
                .collect();
            refine_patch(&mut patch, &mut out.positions, &mut sigma, &mut edge_set);
            if options.patch == PatchShape::Faired && out.positions.len() > first_new_vertex {
                let refined = fold_check.map(|_| {
                    (
                        patch.faces.clone(),
                        out.positions[first_new_vertex..].to_vec(),
                    )
                });
                fair_patch(&patch, &mut out.positions, first_new_vertex, &adjacency);
                relax(&mut patch, &out.positions, &mut edge_set);
                for _ in 0..TANGENTIAL_ITERATIONS {
                    smooth_tangentially(&patch, &mut out.positions, first_new_vertex);
                    relax(&mut patch, &out.positions, &mut edge_set);
                }
                if let (Some(n), Some((faces, positions))) = (fold_check, refined) {
                    if folds(&patch.faces, &out.positions, n) {
                        // back to the flat refined patch
                        for t in &patch.faces {
                            for i in 0..3 {
                                edge_set.remove(&key(t[i], t[(i + 1) % 3]));
                            }
                        }
                        for t in &faces {
                            for i in 0..3 {
                                edge_set.insert(key(t[i], t[(i + 1) % 3]));
                            }
                        }
                        for e in &hole_rim_keys(&hole) {
                            edge_set.insert(*e);
                        }
                        patch = Patch::default();
                        for t in faces {
                            patch.push(t);
                        }
                        out.positions.truncate(first_new_vertex);
                        out.positions.extend_from_slice(&positions);
                    }
                }
            }
        }
        let marker = match options.marker {
            FillMarker::Fixed(m) => m,
            FillMarker::FromNeighbours => {
                majority(hole.rim_faces.iter().map(|&f| mesh.markers[f as usize]))
            }
        };
        report.holes_filled += 1;
        report.faces_added += patch.faces.len();
        out.markers
            .extend(std::iter::repeat(marker).take(patch.faces.len()));
        out.faces.extend_from_slice(&patch.faces);
    }
    report.vertices_added = out.positions.len() - mesh.positions.len();
    Ok((out, report))
}

/// True when a patch face's normal points against `n` (or vanishes).
fn folds(faces: &[[u32; 3]], positions: &[Vec3], n: Vec3) -> bool {
    faces.iter().any(|t| {
        let [a, b, c] = t.map(|v| positions[v as usize]);
        let d = dot(cross(sub(b, a), sub(c, a)), n);
        d.is_nan() || d <= 0.0
    })
}

/// Keys of the rim edges of a hole (edges of the surface).
fn hole_rim_keys(hole: &Hole) -> Vec<u64> {
    let n = hole.vertices.len();
    (0..n)
        .map(|i| key(hole.vertices[i], hole.vertices[(i + 1) % n]))
        .collect()
}

#[inline]
fn key(a: u32, b: u32) -> u64 {
    let (lo, hi) = if a < b { (a, b) } else { (b, a) };
    ((lo as u64) << 32) | hi as u64
}

fn majority(markers: impl Iterator<Item = i32>) -> i32 {
    let mut all: Vec<i32> = markers.collect();
    all.sort_unstable();
    let mut best = (0usize, 0i32);
    let mut i = 0;
    while i < all.len() {
        let j = all[i..]
            .iter()
            .position(|&m| m != all[i])
            .map_or(all.len(), |k| i + k);
        if j - i > best.0 {
            best = (j - i, all[i]);
        }
        i = j;
    }
    best.1
}

fn loop_diameter(positions: &[Vec3], vertices: &[u32]) -> f64 {
    let mut d: f64 = 0.0;
    for (i, &a) in vertices.iter().enumerate() {
        for &b in &vertices[i + 1..] {
            d = d.max(dist(positions[a as usize], positions[b as usize]));
        }
    }
    d
}

/// Vertex neighbours of the input mesh (CSR).
struct Adjacency {
    offsets: Vec<usize>,
    neighbours: Vec<u32>,
}

impl Adjacency {
    fn build(n: usize, edges: &EdgeTable) -> Self {
        let mut offsets = vec![0usize; n + 1];
        for &[a, b] in &edges.edges {
            offsets[a as usize + 1] += 1;
            offsets[b as usize + 1] += 1;
        }
        for i in 0..n {
            offsets[i + 1] += offsets[i];
        }
        let mut cursor = offsets.clone();
        let mut neighbours = vec![0u32; offsets[n]];
        for &[a, b] in &edges.edges {
            neighbours[cursor[a as usize]] = b;
            cursor[a as usize] += 1;
            neighbours[cursor[b as usize]] = a;
            cursor[b as usize] += 1;
        }
        Adjacency {
            offsets,
            neighbours,
        }
    }

    fn of(&self, v: u32) -> &[u32] {
        let v = v as usize;
        if v + 1 >= self.offsets.len() {
            return &[];
        }
        &self.neighbours[self.offsets[v]..self.offsets[v + 1]]
    }
}

// ---------------------------------------------------------------------------------------------
// Loops

/// One hole: rim vertices in hole order (`vertices[i] → vertices[i+1]` is the direction patch
/// triangles traverse the rim), and the surface face on each rim edge.
struct Hole {
    vertices: Vec<u32>,
    rim_faces: Vec<u32>,
    closed: bool,
}

/// A boundary edge seen from the hole: `from → to`, the reverse of the surface face's traversal.
#[derive(Clone, Copy)]
struct HoleEdge {
    from: u32,
    to: u32,
    face: u32,
}

fn find_edge(edges: &EdgeTable, a: u32, b: u32) -> Option<usize> {
    let k = [a.min(b), a.max(b)];
    edges.edges.binary_search(&k).ok()
}

fn trace_loops(mesh: &SurfaceMesh, edges: &EdgeTable) -> Vec<Hole> {
    let mut hole_edges: Vec<HoleEdge> = Vec::new();
    let mut hole_of_edge: HashMap<usize, usize> = HashMap::new();
    for e in 0..edges.n_edges() {
        if !edges.is_boundary(e) {
            continue;
        }
        let f = edges.faces_of(e)[0];
        let Some(c) = edges.face_edges[f as usize]
            .iter()
            .position(|&x| x as usize == e)
        else {
            continue;
        };
        let t = mesh.faces[f as usize];
        hole_of_edge.insert(e, hole_edges.len());
        hole_edges.push(HoleEdge {
            from: t[(c + 1) % 3],
            to: t[c],
            face: f,
        });
    }
    // hole edges leaving each vertex, in edge-table order
    let mut leaving: Vec<(u32, usize)> = hole_edges
        .iter()
        .enumerate()
        .map(|(i, h)| (h.from, i))
        .collect();
    leaving.sort_unstable();
    let leaving_of = |v: u32| {
        let lo = leaving.partition_point(|&(x, _)| x < v);
        let hi = leaving.partition_point(|&(x, _)| x <= v);
        &leaving[lo..hi]
    };

    // the boundary edge that follows `h` in the fan of faces at h.to
    let fan_next = |h: &HoleEdge| -> Option<usize> {
        let v = h.to;
        let mut f = h.face as usize;
        let mut entered = h.from; // the face f has the directed edge v → entered
        for _ in 0..1024 {
            let t = mesh.faces[f];
            let j = (0..3).find(|&j| t[j] == v && t[(j + 1) % 3] == entered)?;
            let w = t[(j + 2) % 3];
            let e = find_edge(edges, w, v)?;
            match edges.valence(e) {
                1 => return hole_of_edge.get(&e).copied(),
                2 => {
                    let inc = edges.faces_of(e);
                    let g = if inc[0] as usize == f { inc[1] } else { inc[0] } as usize;
                    if g == f {
                        return None;
                    }
                    f = g;
                    entered = w;
                }
                _ => return None,
            }
        }
        None
    };

    let mut used = vec![false; hole_edges.len()];
    let mut holes = Vec::new();
    for start in 0..hole_edges.len() {
        if used[start] {
            continue;
        }
        let mut chain = Vec::new();
        let mut cur = start;
        let closed = loop {
            used[cur] = true;
            chain.push(cur);
            let h = hole_edges[cur];
            let same_fan = fan_next(&h).filter(|&n| hole_edges[n].from == h.to);
            let available = |i: usize| i == start || !used[i];
            // at a vertex with several fans, continue into another fan: the loop then bounds one
            // sector of the hole around the vertex (the tightest one when there is a choice)
            let pv = mesh.positions[h.to as usize];
            let incoming = sub(mesh.positions[h.from as usize], pv);
            let other_fan = leaving_of(h.to)
                .iter()
                .map(|&(_, i)| i)
                .filter(|&i| available(i) && Some(i) != same_fan)
                .map(|i| {
                    let out = sub(mesh.positions[hole_edges[i].to as usize], pv);
                    let a = angle_between(incoming, out);
                    (if a.is_nan() { 4.0 } else { a }, i)
                })
                .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)))
                .map(|(_, i)| i);
            let next = other_fan.or(same_fan.filter(|&n| available(n)));
            match next {
                Some(n) if n == start => break true,
                Some(n) => cur = n,
                None => break false,
            }
        };
        if !closed {
            holes.push(Hole {
                vertices: chain.iter().map(|&i| hole_edges[i].from).collect(),
                rim_faces: chain.iter().map(|&i| hole_edges[i].face).collect(),
                closed: false,
            });
            continue;
        }
        // split at vertices visited twice
        let mut stack: Vec<usize> = Vec::new();
        let mut position: HashMap<u32, usize> = HashMap::new();
        let emit = |part: &[usize], holes: &mut Vec<Hole>| {
            holes.push(Hole {
                vertices: part.iter().map(|&i| hole_edges[i].from).collect(),
                rim_faces: part.iter().map(|&i| hole_edges[i].face).collect(),
                closed: true,
            });
        };
        for &h in &chain {
            let v = hole_edges[h].from;
            if let Some(&p) = position.get(&v) {
                let part: Vec<usize> = stack.drain(p..).collect();
                for &i in &part {
                    position.remove(&hole_edges[i].from);
                }
                emit(&part, &mut holes);
            }
            position.insert(v, stack.len());
            stack.push(h);
        }
        emit(&stack, &mut holes);
    }
    holes
}

// ---------------------------------------------------------------------------------------------
// Triangulation

fn unit_normal(a: Vec3, b: Vec3, c: Vec3) -> Vec3 {
    let n = cross(sub(b, a), sub(c, a));
    let l = norm(n);
    if l > 0.0 && l.is_finite() {
        scale(n, 1.0 / l)
    } else {
        [0.0; 3]
    }
}

/// Bending between two unit normals, `1 − cos θ` (monotone in the dihedral angle θ, in [0, 2]);
/// 3, worse than any angle, when either normal is undefined.
#[inline]
fn bend(n: Vec3, m: Vec3) -> f64 {
    if n == [0.0; 3] || m == [0.0; 3] {
        return 3.0;
    }
    1.0 - dot(n, m)
}

#[derive(Clone, Copy)]
struct Weight {
    dihedral: f64,
    area: f64,
}

impl Weight {
    const INFINITE: Weight = Weight {
        dihedral: f64::INFINITY,
        area: f64::INFINITY,
    };
    fn is_finite(&self) -> bool {
        self.dihedral.is_finite()
    }
    fn better_than(&self, o: &Weight) -> bool {
        let tol = 1e-9 * (1.0 + self.dihedral.abs().max(o.dihedral.abs()).min(10.0));
        if (self.dihedral - o.dihedral).abs() > tol {
            self.dihedral < o.dihedral
        } else {
            self.area < o.area
        }
    }
}

/// Liepa's minimum-weight triangulation of the hole, or `None` when every triangulation would
/// reuse an existing edge.
fn triangulate(mesh: &SurfaceMesh, hole: &Hole, edge_set: &HashSet<u64>) -> Option<Vec<[u32; 3]>> {
    let v = &hole.vertices;
    let n = v.len();
    if n < 3 {
        return None;
    }
    let p: Vec<Vec3> = v.iter().map(|&i| mesh.positions[i as usize]).collect();
    // normal of the surface face on rim edge i (v[i] → v[i+1])
    let rim_normal: Vec<Vec3> = hole
        .rim_faces
        .iter()
        .map(|&f| {
            let [a, b, c] = mesh.triangle(f as usize);
            unit_normal(a, b, c)
        })
        .collect();
    let idx = |i: usize, k: usize| i * n + k;
    let mut weight = vec![Weight::INFINITE; n * n];
    let mut choice = vec![u32::MAX; n * n];
    let mut normal = vec![[0.0; 3]; n * n];
    // column copies (`[k * n + m]` holds cell (m, k)), so the inner loop reads both operands
    // contiguously
    let mut weight_t = vec![Weight::INFINITE; n * n];
    let mut normal_t = vec![[0.0; 3]; n * n];
    let zero = Weight {
        dihedral: 0.0,
        area: 0.0,
    };
    for i in 0..n - 1 {
        weight[idx(i, i + 1)] = zero;
        weight_t[idx(i + 1, i)] = zero;
    }
    for len in 2..n {
        // cells of one diagonal depend only on shorter ones: computed in parallel, written after
        let cell = |i: usize| -> (Weight, u32, Vec3) {
            let k = i + len;
            let top = i == 0 && k == n - 1;
            if !top && edge_set.contains(&key(v[i], v[k])) {
                return (Weight::INFINITE, u32::MAX, [0.0; 3]);
            }
            let mut best = Weight::INFINITE;
            let mut best_m = u32::MAX;
            let mut best_n = [0.0; 3];
            for m in i + 1..k {
                let (wl, wr) = (weight[idx(i, m)], weight_t[idx(k, m)]);
                if !wl.is_finite() || !wr.is_finite() {
                    continue;
                }
                let c = cross(sub(p[m], p[i]), sub(p[k], p[i]));
                let l = norm(c);
                let nt = if l > 0.0 && l.is_finite() {
                    scale(c, 1.0 / l)
                } else {
                    [0.0; 3]
                };
                let nl = if m == i + 1 {
                    rim_normal[i]
                } else {
                    normal[idx(i, m)]
                };
                let nr = if k == m + 1 {
                    rim_normal[m]
                } else {
                    normal_t[idx(k, m)]
                };
                let mut d = wl
                    .dihedral
                    .max(wr.dihedral)
                    .max(bend(nt, nl))
                    .max(bend(nt, nr));
                if top {
                    d = d.max(bend(nt, rim_normal[n - 1]));
                }
                let w = Weight {
                    dihedral: d,
                    area: wl.area + wr.area + 0.5 * l,
                };
                if best_m == u32::MAX || w.better_than(&best) {
                    best = w;
                    best_m = m as u32;
                    best_n = nt;
                }
            }
            (best, best_m, best_n)
        };
        let cells: Vec<(Weight, u32, Vec3)> = if n - len > 64 {
            (0..n - len).into_par_iter().map(cell).collect()
        } else {
            (0..n - len).map(cell).collect()
        };
        for (i, (w, m, nt)) in cells.into_iter().enumerate() {
            let k = i + len;
            weight[idx(i, k)] = w;
            weight_t[idx(k, i)] = w;
            choice[idx(i, k)] = m;
            normal[idx(i, k)] = nt;
            normal_t[idx(k, i)] = nt;
        }
    }
    if choice[idx(0, n - 1)] == u32::MAX {
        return None;
    }
    let mut out = Vec::with_capacity(n - 2);
    let mut todo = vec![(0usize, n - 1)];
    while let Some((i, k)) = todo.pop() {
        if k <= i + 1 {
            continue;
        }
        let m = choice[idx(i, k)] as usize;
        out.push([v[i], v[m], v[k]]);
        todo.push((m, k));
        todo.push((i, m));
    }
    Some(out)
}

/// GAMer-like valence-balanced triangulation (see the module documentation), or `None` when some
/// sub-loop admits no new diagonal.
fn triangulate_by_valence(
    mesh: &SurfaceMesh,
    hole: &Hole,
    edge_set: &HashSet<u64>,
    adjacency: &Adjacency,
) -> Option<Vec<[u32; 3]>> {
    let mut valence: HashMap<u32, usize> = hole
        .vertices
        .iter()
        .map(|&v| (v, adjacency.of(v).len()))
        .collect();
    let mut made: HashSet<u64> = HashSet::new();
    let mut out = Vec::with_capacity(hole.vertices.len());
    let mut todo = vec![hole.vertices.clone()];
    while let Some(lp) = todo.pop() {
        let m = lp.len();
        if m < 3 {
            continue;
        }
        if m == 3 {
            out.push([lp[0], lp[1], lp[2]]);
            continue;
        }
        let mut order: Vec<usize> = (0..m).collect();
        order.sort_by_key(|&i| (valence[&lp[i]], i));
        let mut split = None;
        for &i in &order {
            let pi = mesh.positions[lp[i] as usize];
            let best = (0..m)
                .filter(|&j| {
                    let d = (i + m - j) % m;
                    d > 1 && d < m - 1 && {
                        let k = key(lp[i], lp[j]);
                        !edge_set.contains(&k) && !made.contains(&k)
                    }
                })
                .min_by(|&a, &b| {
                    let da = dist(pi, mesh.positions[lp[a] as usize]);
                    let db = dist(pi, mesh.positions[lp[b] as usize]);
                    valence[&lp[a]]
                        .cmp(&valence[&lp[b]])
                        .then(da.total_cmp(&db))
                        .then(a.cmp(&b))
                });
            if let Some(j) = best {
                split = Some((i.min(j), i.max(j)));
                break;
            }
        }
        let (i, j) = split?;
        made.insert(key(lp[i], lp[j]));
        *valence.get_mut(&lp[i])? += 1;
        *valence.get_mut(&lp[j])? += 1;
        let first: Vec<u32> = lp[i..=j].to_vec();
        let second: Vec<u32> = lp[j..].iter().chain(&lp[..=i]).copied().collect();
        todo.push(second);
        todo.push(first);
    }
    Some(out)
}

// ---------------------------------------------------------------------------------------------
// Polygons in a plane (long and planar loops; also used by the OBJ reader)

/// Twice the vector area of a closed polygon (Newell's normal): its direction is the normal of
/// the best-fit plane, oriented so the polygon runs counter-clockwise around it.
pub(crate) fn polygon_normal(p: &[Vec3]) -> Vec3 {
    let mut n = [0.0; 3];
    let Some(&o) = p.first() else {
        return n;
    };
    for i in 0..p.len() {
        let (a, b) = (sub(p[i], o), sub(p[(i + 1) % p.len()], o));
        n = add(n, cross(a, b));
    }
    n
}

/// The polygon projected onto the plane through its centroid normal to `n`, in coordinates
/// `(u, w)` with `u × w = n/|n|` (a polygon counter-clockwise around `n` stays counter-clockwise),
/// or `None` when `n` is zero or not finite.
pub(crate) fn project_to_plane(p: &[Vec3], n: Vec3) -> Option<Vec<[f64; 2]>> {
    let l = norm(n);
    if !(l > 0.0 && l.is_finite()) || p.is_empty() {
        return None;
    }
    let n = scale(n, 1.0 / l);
    // the axis least aligned with n gives a well-conditioned first tangent
    let k = (0..3)
        .min_by(|&i, &j| n[i].abs().total_cmp(&n[j].abs()))
        .unwrap_or(0);
    let mut e = [0.0; 3];
    e[k] = 1.0;
    let u = sub(e, scale(n, dot(e, n)));
    let u = scale(u, 1.0 / norm(u));
    let w = cross(n, u);
    let c = scale(
        p.iter().fold([0.0; 3], |s, &x| add(s, x)),
        1.0 / p.len() as f64,
    );
    let out: Vec<[f64; 2]> = p
        .iter()
        .map(|&x| {
            let d = sub(x, c);
            [dot(d, u), dot(d, w)]
        })
        .collect();
    out.iter().flatten().all(|x| x.is_finite()).then_some(out)
}

/// Orientation of `abc` in the plane (exact sign): positive when counter-clockwise.
#[inline]
pub(crate) fn orient(a: [f64; 2], b: [f64; 2], c: [f64; 2]) -> f64 {
    use robust::{orient2d, Coord};
    orient2d(
        Coord { x: a[0], y: a[1] },
        Coord { x: b[0], y: b[1] },
        Coord { x: c[0], y: c[1] },
    )
}

/// Closed segments `ab` and `cd` share a point (exact predicates).
fn segments_touch(a: [f64; 2], b: [f64; 2], c: [f64; 2], d: [f64; 2]) -> bool {
    let on = |p: [f64; 2], q: [f64; 2], r: [f64; 2]| {
        r[0] >= p[0].min(q[0])
            && r[0] <= p[0].max(q[0])
            && r[1] >= p[1].min(q[1])
            && r[1] <= p[1].max(q[1])
    };
    let (o1, o2, o3, o4) = (
        orient(a, b, c),
        orient(a, b, d),
        orient(c, d, a),
        orient(c, d, b),
    );
    if o1 * o2 < 0.0 && o3 * o4 < 0.0 {
        return true;
    }
    (o1 == 0.0 && on(a, b, c))
        || (o2 == 0.0 && on(a, b, d))
        || (o3 == 0.0 && on(c, d, a))
        || (o4 == 0.0 && on(c, d, b))
}

/// True when the closed polygon is simple: no repeated points, no two edges meeting except
/// consecutive ones at their shared corner, and consecutive edges not doubling back. Edges are
/// swept in order of their smallest x, so the cost is O(n log n) plus the pairs whose x ranges
/// overlap.
pub(crate) fn is_simple_polygon(p: &[[f64; 2]]) -> bool {
    let n = p.len();
    if n < 3 {
        return false;
    }
    let seg = |i: usize| (p[i], p[(i + 1) % n]);
    let mut order: Vec<usize> = (0..n).collect();
    let xmin = |i: usize| p[i][0].min(p[(i + 1) % n][0]);
    order.sort_by(|&i, &j| xmin(i).total_cmp(&xmin(j)).then(i.cmp(&j)));
    for (oi, &i) in order.iter().enumerate() {
        let (a, b) = seg(i);
        if a == b {
            return false;
        }
        let xmax = a[0].max(b[0]);
        let (ylo, yhi) = (a[1].min(b[1]), a[1].max(b[1]));
        for &j in &order[oi + 1..] {
            if xmin(j) > xmax {
                break;
            }
            let (c, d) = seg(j);
            if c[1].max(d[1]) < ylo || c[1].min(d[1]) > yhi {
                continue;
            }
            let adjacent = (i + 1) % n == j || (j + 1) % n == i;
            if adjacent && n > 3 || n == 3 {
                // shared corner s, other ends x (of i) and y (of j)
                let (s, x, y) = if (i + 1) % n == j {
                    (b, a, d)
                } else {
                    (a, b, c)
                };
                if orient(s, x, y) == 0.0 && dot2(sub2(x, s), sub2(y, s)) > 0.0 {
                    return false;
                }
                if n == 3 {
                    continue;
                }
                // the far ends must not touch the other segment
                if segments_touch(x, x, c, d) || segments_touch(y, y, a, b) {
                    return false;
                }
                continue;
            }
            if segments_touch(a, b, c, d) {
                return false;
            }
        }
    }
    true
}

#[inline]
fn sub2(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [a[0] - b[0], a[1] - b[1]]
}

#[inline]
fn dot2(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}

/// Ear clipping of a simple polygon, counter-clockwise in the plane (positive area). Among the
/// ears the best-shaped one (largest `4√3·area / Σ edge²`, ties: the smaller index) is cut first
/// (a heap with lazy invalidation); an ear is a strictly convex corner whose triangle holds no
/// other remaining corner (only non-convex corners need testing) and whose diagonal is not
/// `forbidden`. Returns triangles as corner indices in polygon order (counter-clockwise), or
/// `None` when the polygon is not simple, has no positive area, or gets stuck (every remaining
/// ear forbidden). O(n·r) time for `r` non-convex corners.
pub(crate) fn ear_clip(
    p: &[[f64; 2]],
    forbidden: impl Fn(usize, usize) -> bool,
) -> Option<Vec<[usize; 3]>> {
    let n = p.len();
    if n < 3 || !is_simple_polygon(p) {
        return None;
    }
    let area2: f64 = (0..n)
        .map(|i| {
            let (a, b) = (p[i], p[(i + 1) % n]);
            a[0] * b[1] - a[1] * b[0]
        })
        .sum();
    if area2.is_nan() || area2 <= 0.0 {
        return None;
    }
    let mut prev: Vec<usize> = (0..n).map(|i| (i + n - 1) % n).collect();
    let mut next: Vec<usize> = (0..n).map(|i| (i + 1) % n).collect();
    let mut alive = vec![true; n];
    let mut version = vec![0u32; n];
    let convex =
        |i: usize, prev: &[usize], next: &[usize]| orient(p[prev[i]], p[i], p[next[i]]) > 0.0;
    let mut nonconvex: std::collections::BTreeSet<usize> =
        (0..n).filter(|&i| !convex(i, &prev, &next)).collect();
    let ear_quality = |i: usize,
                       prev: &[usize],
                       next: &[usize],
                       nonconvex: &std::collections::BTreeSet<usize>|
     -> Option<f64> {
        let (a, b, c) = (prev[i], i, next[i]);
        if orient(p[a], p[b], p[c]) <= 0.0 || forbidden(a, c) {
            return None;
        }
        for &q in nonconvex {
            if q == a || q == c {
                continue;
            }
            let x = p[q];
            if orient(p[a], p[b], x) >= 0.0
                && orient(p[b], p[c], x) >= 0.0
                && orient(p[c], p[a], x) >= 0.0
            {
                return None;
            }
        }
        let (u, v, w) = (sub2(p[b], p[a]), sub2(p[c], p[b]), sub2(p[a], p[c]));
        let s = dot2(u, u) + dot2(v, v) + dot2(w, w);
        let area = 0.5 * (u[0] * (-w[1]) - u[1] * (-w[0])).abs();
        let q = 4.0 * 3f64.sqrt() * area / s;
        Some(if q.is_finite() { q.max(0.0) } else { 0.0 })
    };
    let mut heap: BinaryHeap<(u64, std::cmp::Reverse<usize>, u32)> = BinaryHeap::new();
    for i in 0..n {
        if let Some(q) = ear_quality(i, &prev, &next, &nonconvex) {
            heap.push((q.to_bits(), std::cmp::Reverse(i), 0));
        }
    }
    let mut out = Vec::with_capacity(n - 2);
    let mut remaining = n;
    while remaining > 3 {
        let (_, std::cmp::Reverse(i), ver) = heap.pop()?;
        if !alive[i] || ver != version[i] {
            continue;
        }
        let (a, c) = (prev[i], next[i]);
        out.push([a, i, c]);
        alive[i] = false;
        nonconvex.remove(&i);
        next[a] = c;
        prev[c] = a;
        remaining -= 1;
        for j in [a, c] {
            version[j] += 1;
            if convex(j, &prev, &next) {
                nonconvex.remove(&j);
            } else {
                nonconvex.insert(j);
            }
        }
        // the ear status of corners near the cut may change too: neighbours of a and c
        for j in [prev[a], a, c, next[c]] {
            if !alive[j] {
                continue;
            }
            if j != a && j != c {
                version[j] += 1;
            }
            if let Some(q) = ear_quality(j, &prev, &next, &nonconvex) {
                heap.push((q.to_bits(), std::cmp::Reverse(j), version[j]));
            }
        }
    }
    let a = (0..n).find(|&i| alive[i])?;
    let (b, c) = (next[a], next[next[a]]);
    out.push([a, b, c]);
    Some(out)
}

/// Largest distance of a rim vertex from the plane through the rim's centroid normal to `n`.
fn distance_from_plane(p: &[Vec3], n: Vec3) -> f64 {
    let l = norm(n);
    if !(l > 0.0 && l.is_finite()) || p.is_empty() {
        return f64::INFINITY;
    }
    let n = scale(n, 1.0 / l);
    let c = scale(
        p.iter().fold([0.0; 3], |s, &x| add(s, x)),
        1.0 / p.len() as f64,
    );
    p.iter()
        .map(|&x| dot(sub(x, c), n).abs())
        .fold(0.0, f64::max)
}

/// Triangulation of the loop projected onto its best-fit plane (Newell normal), by ear
/// clipping; `None` when the projection is not a simple polygon or every remaining ear would
/// use an existing edge as diagonal.
fn triangulate_in_plane(
    mesh: &SurfaceMesh,
    hole: &Hole,
    normal: Vec3,
    edge_set: &HashSet<u64>,
) -> Option<Vec<[u32; 3]>> {
    let v = &hole.vertices;
    let p: Vec<Vec3> = v.iter().map(|&i| mesh.positions[i as usize]).collect();
    let q = project_to_plane(&p, normal)?;
    let tris = ear_clip(&q, |i, j| edge_set.contains(&key(v[i], v[j])))?;
    Some(
        tris.into_iter()
            .map(|[a, b, c]| [v[a], v[b], v[c]])
            .collect(),
    )
}

// ---------------------------------------------------------------------------------------------
// Refinement and relaxation of a patch

/// The faces of one patch with a directed-edge index.
#[derive(Default)]
struct Patch {
    faces: Vec<[u32; 3]>,
    half: HashMap<(u32, u32), usize>,
}

impl Patch {
    fn push(&mut self, t: [u32; 3]) {
        let f = self.faces.len();
        self.faces.push(t);
        for i in 0..3 {
            self.half.insert((t[i], t[(i + 1) % 3]), f);
        }
    }

    fn set(&mut self, f: usize, t: [u32; 3]) {
        let old = self.faces[f];
        for i in 0..3 {
            if self.half.get(&(old[i], old[(i + 1) % 3])) == Some(&f) {
                self.half.remove(&(old[i], old[(i + 1) % 3]));
            }
        }
        self.faces[f] = t;
        for i in 0..3 {
            self.half.insert((t[i], t[(i + 1) % 3]), f);
        }
    }
}

fn third(t: [u32; 3], a: u32, b: u32) -> u32 {
    t.into_iter().find(|&x| x != a && x != b).unwrap_or(a)
}

/// Flip patch edges until every interior patch edge is locally Delaunay (opposite angles sum to at
/// most π), skipping flips that would create an existing edge or fold the surface.
///
/// Sweeps over the patch faces in index order, but only over *dirty* faces: the faces in `seeds`
/// and afterwards those changed by a flip or next to one (a face whose edges and neighbours did
/// not change since its last examination cannot flip). A face dirtied ahead of the current one is
/// visited in the same sweep, one behind in the next, so the flips are those of full sweeps, at a
/// cost proportional to the work done. At most 100 sweeps.
fn relax_faces(
    patch: &mut Patch,
    positions: &[Vec3],
    edge_set: &mut HashSet<u64>,
    seeds: impl IntoIterator<Item = usize>,
) -> usize {
    let mut current: BTreeSet<usize> = seeds.into_iter().collect();
    let mut next: BTreeSet<usize> = BTreeSet::new();
    let mut total = 0;
    for _ in 0..100 {
        if current.is_empty() {
            break;
        }
        while let Some(f1) = current.pop_first() {
            let mut flipped = false;
            for i in 0..3 {
                let t1 = patch.faces[f1];
                let (a, b) = (t1[i], t1[(i + 1) % 3]);
                let Some(&f2) = patch.half.get(&(b, a)) else {
                    continue;
                };
                if f2 == f1 {
                    continue;
                }
                let t2 = patch.faces[f2];
                let c = third(t1, a, b);
                let d = third(t2, a, b);
                if c == d || edge_set.contains(&key(c, d)) {
                    continue;
                }
                let p = |x: u32| positions[x as usize];
                let angle_c = angle_between(sub(p(a), p(c)), sub(p(b), p(c)));
                let angle_d = angle_between(sub(p(a), p(d)), sub(p(b), p(d)));
                if !(angle_c + angle_d > std::f64::consts::PI + 1e-9) {
                    continue;
                }
                let n_old = add(unit_normal(p(a), p(b), p(c)), unit_normal(p(b), p(a), p(d)));
                let n1 = unit_normal(p(a), p(d), p(c));
                let n2 = unit_normal(p(d), p(b), p(c));
                if dot(n1, n2) <= 0.0 || dot(n1, n_old) <= 0.0 || dot(n2, n_old) <= 0.0 {
                    continue;
                }
                patch.set(f1, [a, d, c]);
                patch.set(f2, [d, b, c]);
                edge_set.remove(&key(a, b));
                edge_set.insert(key(c, d));
                total += 1;
                flipped = true;
                // f2 and the faces across the four outer edges see a new configuration
                let mut touched = vec![f2];
                for (x, y) in [(a, d), (d, b), (b, c), (c, a)] {
                    if let Some(&g) = patch.half.get(&(y, x)) {
                        touched.push(g);
                    }
                }
                for g in touched {
                    if g > f1 {
                        current.insert(g);
                    } else if g != f1 {
                        next.insert(g);
                    }
                }
            }
            if flipped {
                next.insert(f1);
            }
        }
        std::mem::swap(&mut current, &mut next);
    }
    total
}

/// [`relax_faces`] over the whole patch.
fn relax(patch: &mut Patch, positions: &[Vec3], edge_set: &mut HashSet<u64>) -> usize {
    let n = patch.faces.len();
    relax_faces(patch, positions, edge_set, 0..n)
}

/// Liepa's refinement: centroid splits until the patch density matches the rim's, with relaxation
/// after every round (of the faces the splits changed and their neighbours; only faces changed
/// since the previous round can split).
fn refine_patch(
    patch: &mut Patch,
    positions: &mut Vec<Vec3>,
    sigma: &mut HashMap<u32, f64>,
    edge_set: &mut HashSet<u64>,
) {
    let alpha = std::f64::consts::SQRT_2;
    relax(patch, positions, edge_set);
    let mut candidates: Vec<usize> = (0..patch.faces.len()).collect();
    for _ in 0..64 {
        let mut dirty: BTreeSet<usize> = BTreeSet::new();
        for &f in &candidates {
            let t = patch.faces[f];
            let q = [
                positions[t[0] as usize],
                positions[t[1] as usize],
                positions[t[2] as usize],
            ];
            let s = [sigma[&t[0]], sigma[&t[1]], sigma[&t[2]]];
            let centre = scale(add(add(q[0], q[1]), q[2]), 1.0 / 3.0);
            let s_c = (s[0] + s[1] + s[2]) / 3.0;
            let dense_enough = (0..3).any(|m| !(alpha * dist(centre, q[m]) > s_c.max(s[m])));
            if dense_enough {
                continue;
            }
            let x = positions.len() as u32;
            positions.push(centre);
            sigma.insert(x, s_c);
            patch.set(f, [t[0], t[1], x]);
            dirty.insert(f);
            dirty.insert(patch.faces.len());
            patch.push([t[1], t[2], x]);
            dirty.insert(patch.faces.len());
            patch.push([t[2], t[0], x]);
            for &v in &t {
                edge_set.insert(key(v, x));
            }
        }
        if dirty.is_empty() {
            break;
        }
        // neighbours across the split faces' outer edges
        let split: Vec<usize> = dirty.iter().copied().collect();
        for &f in &split {
            let t = patch.faces[f];
            for i in 0..3 {
                if let Some(&g) = patch.half.get(&(t[(i + 1) % 3], t[i])) {
                    dirty.insert(g);
                }
            }
        }
        // faces changed by this round's splits and flips are the candidates of the next round
        let before: Vec<[u32; 3]> = patch.faces.clone();
        let n_old = before.len();
        relax_faces(patch, positions, edge_set, dirty.iter().copied());
        candidates = split
            .into_iter()
            .chain((0..n_old).filter(|&f| before[f] != patch.faces[f]))
            .collect();
        candidates.sort_unstable();
        candidates.dedup();
    }
}

// ---------------------------------------------------------------------------------------------
// Fairing

/// Solve `(L²x)ᵢ = 0` for the patch's new vertices (ids ≥ `first_new`), everything else fixed.
fn fair_patch(patch: &Patch, positions: &mut [Vec3], first_new: usize, adjacency: &Adjacency) {
    // local numbering: interior vertices first, then every other vertex met
    let mut local: HashMap<u32, usize> = HashMap::new();
    let mut ids: Vec<u32> = Vec::new();
    let mut interior: Vec<u32> = patch
        .faces
        .iter()
        .flatten()
        .copied()
        .filter(|&v| v as usize >= first_new)
        .collect();
    interior.sort_unstable();
    interior.dedup();
    for &v in &interior {
        local.insert(v, ids.len());
        ids.push(v);
    }
    let ni = interior.len();
    // patch neighbours of every vertex in the patch
    let mut patch_nbrs: HashMap<u32, Vec<u32>> = HashMap::new();
    for t in &patch.faces {
        for i in 0..3 {
            let (a, b) = (t[i], t[(i + 1) % 3]);
            patch_nbrs.entry(a).or_default().push(b);
            patch_nbrs.entry(b).or_default().push(a);
        }
    }
    for list in patch_nbrs.values_mut() {
        list.sort_unstable();
        list.dedup();
    }
    let mut intern = |v: u32, ids: &mut Vec<u32>| -> usize {
        *local.entry(v).or_insert_with(|| {
            ids.push(v);
            ids.len() - 1
        })
    };
    // neighbour lists (local) of interior vertices and of their fixed neighbours (the rim)
    let mut nbrs: Vec<Vec<usize>> = Vec::new();
    for k in 0..ni {
        let v = ids[k];
        let list: Vec<usize> = patch_nbrs[&v]
            .iter()
            .map(|&u| intern(u, &mut ids))
            .collect();
        nbrs.push(list);
    }
    let n_ring = ids.len();
    for k in ni..n_ring {
        let v = ids[k];
        let mut all: Vec<u32> = adjacency.of(v).to_vec();
        if let Some(p) = patch_nbrs.get(&v) {
            all.extend_from_slice(p);
        }
        all.sort_unstable();
        all.dedup();
        let list: Vec<usize> = all.iter().map(|&u| intern(u, &mut ids)).collect();
        nbrs.push(list);
    }
    let n_all = ids.len();
    // L applied to values on all local vertices, evaluated at interior and ring vertices
    let laplace = |x: &[Vec3], out: &mut [Vec3]| {
        for k in 0..n_ring {
            let mut s = scale(x[k], nbrs[k].len() as f64);
            for &j in &nbrs[k] {
                s = sub(s, x[j]);
            }
            out[k] = s;
        }
    };
    let bilaplace_interior = |x: &[Vec3], work: &mut Vec<Vec3>, out: &mut [Vec3]| {
        work.resize(n_all, [0.0; 3]);
        laplace(x, work);
        for w in work.iter_mut().skip(n_ring) {
            *w = [0.0; 3];
        }
        for k in 0..ni {
            let mut s = scale(work[k], nbrs[k].len() as f64);
            for &j in &nbrs[k] {
                s = sub(s, work[j]);
            }
            out[k] = s;
        }
    };
    // right-hand side: b = −(L² x_fixed) on the interior
    let mut x_fixed: Vec<Vec3> = ids.iter().map(|&v| positions[v as usize]).collect();
    for x in x_fixed.iter_mut().take(ni) {
        *x = [0.0; 3];
    }
    let mut work = Vec::new();
    let mut b = vec![[0.0; 3]; ni];
    bilaplace_interior(&x_fixed, &mut work, &mut b);
    for v in b.iter_mut() {
        *v = scale(*v, -1.0);
    }
    // conjugate gradients, one per coordinate, sharing the operator
    let mut x: Vec<Vec3> = interior.iter().map(|&v| positions[v as usize]).collect();
    let apply = |y: &[Vec3], work: &mut Vec<Vec3>, out: &mut [Vec3]| {
        let mut ext = vec![[0.0; 3]; n_all];
        ext[..ni].copy_from_slice(y);
        bilaplace_interior(&ext, work, out);
    };
    let mut ax = vec![[0.0; 3]; ni];
    apply(&x, &mut work, &mut ax);
    let mut r: Vec<Vec3> = b.iter().zip(&ax).map(|(bi, ai)| sub(*bi, *ai)).collect();
    let mut d = r.clone();
    let dot3 = |u: &[Vec3], w: &[Vec3]| -> Vec3 {
        let mut s = [0.0; 3];
        for (a, c) in u.iter().zip(w) {
            for k in 0..3 {
                s[k] += a[k] * c[k];
            }
        }
        s
    };
    let mut rr = dot3(&r, &r);
    let bb = dot3(&b, &b);
    let mut ad = vec![[0.0; 3]; ni];
    for _ in 0..(10 * ni + 100).min(5000) {
        if (0..3).all(|k| rr[k] <= 1e-20 * bb[k].max(1e-300)) {
            break;
        }
        apply(&d, &mut work, &mut ad);
        let dad = dot3(&d, &ad);
        let mut alpha = [0.0; 3];
        for k in 0..3 {
            alpha[k] = if dad[k] > 0.0 { rr[k] / dad[k] } else { 0.0 };
        }
        for i in 0..ni {
            for k in 0..3 {
                x[i][k] += alpha[k] * d[i][k];
                r[i][k] -= alpha[k] * ad[i][k];
            }
        }
        let rr_new = dot3(&r, &r);
        for i in 0..ni {
            for k in 0..3 {
                let beta = if rr[k] > 0.0 { rr_new[k] / rr[k] } else { 0.0 };
                d[i][k] = r[i][k] + beta * d[i][k];
            }
        }
        rr = rr_new;
    }
    if x.iter().all(|p| p.iter().all(|c| c.is_finite())) {
        for (k, &v) in interior.iter().enumerate() {
            positions[v as usize] = x[k];
        }
    }
}

/// Move every new patch vertex towards the centroid of its neighbours within its tangent plane
/// (Gauss–Seidel, in vertex order): evens out the triangles the fairing left, without moving the
/// vertices off the faired surface to first order.
fn smooth_tangentially(patch: &Patch, positions: &mut [Vec3], first_new: usize) {
    let mut around: HashMap<u32, Vec<usize>> = HashMap::new();
    for (f, t) in patch.faces.iter().enumerate() {
        for &v in t {
            if v as usize >= first_new {
                around.entry(v).or_default().push(f);
            }
        }
    }
    let mut vertices: Vec<u32> = around.keys().copied().collect();
    vertices.sort_unstable();
    for v in vertices {
        let faces = &around[&v];
        let x = positions[v as usize];
        let mut centroid = [0.0; 3];
        let mut normal = [0.0; 3];
        let mut count = 0.0;
        for &f in faces {
            let t = patch.faces[f];
            let [a, b, c] = [
                positions[t[0] as usize],
                positions[t[1] as usize],
                positions[t[2] as usize],
            ];
            normal = add(normal, cross(sub(b, a), sub(c, a)));
            // each neighbour appears in two faces around an interior vertex: weight 1/2 each
            for &u in &t {
                if u != v {
                    centroid = add(centroid, positions[u as usize]);
                    count += 1.0;
                }
            }
        }
        let l = norm(normal);
        if count == 0.0 || !(l > 0.0) {
            continue;
        }
        let n = scale(normal, 1.0 / l);
        let step = sub(scale(centroid, 1.0 / count), x);
        let tangential = sub(step, scale(n, dot(step, n)));
        let moved = add(x, tangential);
        if moved.iter().all(|c| c.is_finite()) {
            positions[v as usize] = moved;
        }
    }
}
