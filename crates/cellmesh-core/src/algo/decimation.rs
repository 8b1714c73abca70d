//! Feature-preserving decimation by vertex removal, as in GAMer 2.
//!
//! Each iteration selects vertices by the local-structure-tensor flatness and/or the edge-length
//! criterion, picks an independent set of them (no two removed vertices adjacent), removes each
//! one with its fan of faces and re-triangulates the hole with the recursive valence-balancing
//! scheme: join the two loop vertices with the fewest incident edges, which splits the loop in
//! two, and recurse; a loop of three becomes a face. Optionally the neighbourhood of the removed
//! vertices is then re-conditioned: angle-improving edge flips, then a few rounds of GAMer's
//! angle-weighted vertex update, moved only within the tangent plane and only when the smallest
//! angle around the vertex grows (so quality never drops locally and no face turns over).
//!
//! # Conventions
//! - Selection (paper eqs. for `R1`, `R2`): with eigenvalues `λ1 ≥ λ2 ≥ λ3` of the local structure
//!   tensor over the `rings`-ring ([`crate::algo::lst::local_structure_tensors`]), a vertex is
//!   flat when `λ2/λ1 < flatness`; it is in a dense region when
//!   `max_i |x − v_i| / D̄ < edge_length_ratio`, where `D̄` is the mean edge length of the mesh at
//!   the start of the iteration. Both given: [`Selection`] says whether both or either must hold.
//!   Neither given: every vertex is a candidate (use a [`Target`] to stop).
//! - Order: candidates are taken by ascending score, then vertex id — the edge-length ratio, or
//!   `λ2/λ1` when only `flatness` is given — so the densest / flattest regions go first.
//! - Never removed: boundary vertices and their neighbours (the hole would touch the boundary);
//!   vertices on marker interfaces (faces of two or more markers around them), so every marker
//!   and every interface survives; vertices whose removal would change the topology (a valence-3
//!   vertex whose ring already bounds a face on the other side, as on a tetrahedron) or make a
//!   non-manifold edge (a new diagonal that already exists); and vertices whose re-triangulation
//!   has a degenerate face, a face whose normal deviates from the removed fan's area-weighted
//!   normal by more than `max_normal_deviation_deg`, or a crease sharper than 60° (or than the
//!   sharpest one the fan already had at that place) with a face around the hole or between two
//!   new faces. New faces take the marker of the fan.
//! - Each removal takes one vertex, three edges and two faces away: the Euler characteristic,
//!   the Betti numbers and the set of markers never change.
//! - One pass: scores and eligibility of every vertex are computed in parallel; the independent
//!   set is chosen greedily in score order; the re-triangulations of the chosen vertices are
//!   planned in parallel (the fans of an independent set do not change before their own removal)
//!   and applied one by one in score order, each re-checked against the edges that earlier
//!   removals of the pass created. The output is the same for any number of threads.
//!
//! # References
//! C. T. Lee et al., "3D mesh processing using GAMer 2 to enable reaction-diffusion simulations
//! in realistic cellular geometries", PLoS Comput. Biol. 16(4) (2020), Methods, "Feature
//! preserving mesh decimation" (selection equations and the recursive re-triangulation) and
//! "Feature preserving mesh smoothing" (the angle-weighted update used for the local re-smoothing).

use rayon::prelude::*;

use crate::algo::flips::{flip_edges_from, FlipOptions};
use crate::algo::lst::{local_structure_tensors, Lst};
use crate::error::{Error, Result};
use crate::geometry::{add, cross, dist, dot, norm, scale, sub, Vec3};
use crate::mesh::{HalfedgeMesh, SurfaceMesh, VertexId};

/// How the two selection criteria combine when both are given.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Selection {
    /// A vertex must satisfy both criteria.
    #[default]
    All,
    /// A vertex must satisfy at least one.
    Any,
}

/// When to stop removing vertices.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Target {
    /// Keep this fraction (0 < r ≤ 1) of the input's vertices.
    Ratio(f64),
    /// Stop once the mesh has at most this many faces.
    Faces(usize),
}

/// Options of [`decimate`].
#[derive(Debug, Clone, PartialEq)]
pub struct DecimateOptions {
    /// LST flatness threshold `R1`: select vertices with `λ2/λ1 < flatness`. Default `None`.
    pub flatness: Option<f64>,
    /// Edge-length threshold `R2`: select vertices with `max_i |x − v_i| / D̄ < R2`. Default `None`.
    pub edge_length_ratio: Option<f64>,
    /// How `flatness` and `edge_length_ratio` combine when both are given. Default [`Selection::All`].
    pub selection: Selection,
    /// Size of the neighbourhood of the local structure tensor. Default 2.
    pub rings: usize,
    /// Stop once reached; `None` runs all iterations. Default `None`.
    pub target: Option<Target>,
    /// Number of select–remove passes (fewer when the target is reached or nothing was removed).
    /// One pass removes at most an independent set, roughly a sixth of the vertices; halving a
    /// mesh takes several. Default 1.
    pub iterations: usize,
    /// Largest allowed angle (degrees) between a new face's normal and the removed fan's
    /// area-weighted normal. Default 90: a new face must not turn over.
    pub max_normal_deviation_deg: f64,
    /// Re-condition the neighbourhood of the removed vertices after each pass, as GAMer alternates
    /// flips and smoothing: angle-improving edge flips starting from the edges of the new faces
    /// ([`crate::algo::flips::flip_edges_from`] with its defaults, at most 3 sweeps), then up to
    /// three rounds of the angle-weighted update restricted to the tangent plane over the former
    /// neighbours (see the module documentation). Neither moves a boundary or marker-interface
    /// vertex nor flips a marker-interface or feature edge. Default true.
    pub smooth_after: bool,
    /// When given (one flag per vertex), only selected vertices may be removed. Default `None`:
    /// every vertex is a candidate.
    pub vertex_mask: Option<Vec<bool>>,
}

impl Default for DecimateOptions {
    fn default() -> Self {
        DecimateOptions {
            flatness: None,
            edge_length_ratio: None,
            selection: Selection::All,
            rings: 2,
            target: None,
            iterations: 1,
            max_normal_deviation_deg: 90.0,
            smooth_after: true,
            vertex_mask: None,
        }
    }
}

/// Why selected vertices were kept, summed over iterations: a vertex counts once per iteration in
/// which it met the selection criteria and could not be removed for that reason (for the last
/// three reasons: once it had been chosen for the independent set).
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct DecimateSkipped {
    /// On the boundary or next to it.
    pub boundary: usize,
    /// On a marker interface.
    pub marker_boundary: usize,
    /// Removal would change the topology (ring already bounds a face).
    pub topology: usize,
    /// A new diagonal would repeat an existing edge (non-manifold): no pair of loop vertices was
    /// free, or an earlier removal of the same pass created the edge.
    pub nonmanifold: usize,
    /// The re-triangulation has a degenerate, turned-over or too sharply creased face.
    pub fold_or_degenerate: usize,
}

/// What [`decimate`] did.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct DecimateReport {
    /// Passes run.
    pub iterations: usize,
    pub vertices_removed: usize,
    pub vertices_before: usize,
    pub vertices_after: usize,
    pub faces_before: usize,
    pub faces_after: usize,
    /// Edge flips made by the re-conditioning after removal (summed over passes).
    pub flips: usize,
    /// Vertex moves made by the re-conditioning after removal (summed over passes and rounds).
    pub vertices_smoothed: usize,
    pub skipped: DecimateSkipped,
}

/// Decimate `mesh` by vertex removal. See the module documentation.
///
/// # Errors
/// [`Error::InvalidMesh`] when the mesh is not an oriented manifold (see
/// [`HalfedgeMesh::from_surface`]); [`Error::InvalidArgument`] for options out of range.
///
/// # Examples
/// ```
/// use cellmesh_core::algo::decimation::{decimate, DecimateOptions, Target};
/// use cellmesh_core::algo::validate::analyze;
/// use cellmesh_core::shapes;
/// let sphere = shapes::icosphere(1.0, 3);
/// let options = DecimateOptions { target: Some(Target::Ratio(0.5)), iterations: 10, ..Default::default() };
/// let (out, report) = decimate(&sphere, &options).unwrap();
/// assert!(report.vertices_after <= 321);
/// assert_eq!(analyze(&out).unwrap().betti, Ok([1, 0, 1]));
/// ```
pub fn decimate(
    mesh: &SurfaceMesh,
    options: &DecimateOptions,
) -> Result<(SurfaceMesh, DecimateReport)> {
    check_options(options, mesh.n_vertices())?;
    let mut he = HalfedgeMesh::from_surface(mesh)?;
    let mut report = DecimateReport {
        vertices_before: mesh.n_vertices(),
        faces_before: mesh.n_faces(),
        ..Default::default()
    };
    let vertex_goal = match options.target {
        Some(Target::Ratio(r)) => (r * mesh.n_vertices() as f64).ceil() as usize,
        _ => 0,
    };
    let face_goal = match options.target {
        Some(Target::Faces(n)) => n,
        _ => 0,
    };
    let cos_dev = options.max_normal_deviation_deg.to_radians().cos();
    for _ in 0..options.iterations {
        if he.n_vertices() <= vertex_goal || he.n_faces() <= face_goal {
            break;
        }
        report.iterations += 1;
        // tensors of the compacted surface, spread back to the (sparse) ids of `he`
        let lst = options.flatness.map(|_| {
            let compact = local_structure_tensors(&he.to_surface(), options.rings);
            let mut full = vec![compact.first().copied().unwrap_or(ZERO_LST); he.vertex_capacity()];
            let mut next = 0;
            for (v, slot) in full.iter_mut().enumerate() {
                if !he.is_vertex_deleted(VertexId(v as u32)) {
                    *slot = compact[next];
                    next += 1;
                }
            }
            full
        });
        let mean_edge = mean_edge_length(&he);
        let nv = he.vertex_capacity();

        // selection and cheap eligibility of every vertex, in parallel
        let he_ref = &he;
        let slots: Vec<Slot> = (0..nv as u32)
            .into_par_iter()
            .map(|v| {
                let v = VertexId(v);
                match select(he_ref, v, options, lst.as_deref(), mean_edge) {
                    None => Slot::NotSelected,
                    Some(score) => match eligible(he_ref, v) {
                        Ok(()) => Slot::Candidate(score),
                        Err(r) => Slot::Kept(r),
                    },
                }
            })
            .collect();
        let mut order: Vec<(f64, u32)> = Vec::new();
        for (v, s) in slots.iter().enumerate() {
            match s {
                Slot::NotSelected => {}
                Slot::Kept(r) => count(&mut report.skipped, *r),
                Slot::Candidate(score) => order.push((*score, v as u32)),
            }
        }
        drop(slots);
        order.par_sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));

        // greedy independent set in score order, bounded by the target
        let budget = (he.n_vertices() - vertex_goal.min(he.n_vertices()))
            .min((he.n_faces() - face_goal.min(he.n_faces())) / 2);
        let mut blocked = vec![false; nv];
        let mut chosen: Vec<VertexId> = Vec::new();
        for &(_, v) in &order {
            if blocked[v as usize] {
                continue;
            }
            let vid = VertexId(v);
            blocked[v as usize] = true;
            for h in he.outgoing_halfedges(vid) {
                blocked[he.to_vertex(h).idx()] = true;
            }
            chosen.push(vid);
        }
        drop(order);
        // some plans fail: keep a margin over the budget, but do not plan the whole set when
        // the target is near
        chosen.truncate(budget.saturating_add(budget / 4 + 16));

        // re-triangulations in parallel (the fans of an independent set do not change until
        // their own removal), then applied in order with the edge check against the current
        // state: a neighbouring removal may have added one of our diagonals
        let he_ref = &he;
        let valences: Vec<u32> = (0..nv as u32)
            .into_par_iter()
            .map(|v| he_ref.valence(VertexId(v)) as u32)
            .collect();
        let plans: Vec<std::result::Result<Plan, Reason>> =
            chosen.par_iter().map(|&v| plan(he_ref, v, &valences, cos_dev)).collect();
        let mut removed_here = 0usize;
        let mut touched: Vec<u32> = Vec::new();
        let mut new_edges: Vec<u32> = Vec::new();
        for (&v, p) in chosen.iter().zip(&plans) {
            if removed_here >= budget {
                break;
            }
            let p = match p {
                Ok(p) => p,
                Err(r) => {
                    count(&mut report.skipped, *r);
                    continue;
                }
            };
            if let Err(r) = still_valid(&he, p) {
                count(&mut report.skipped, r);
                continue;
            }
            let hole = he.remove_vertex(v).map_err(internal)?;
            debug_assert_eq!(hole, p.ring);
            let new_faces = he.fill_loop(&hole, &p.triangles, p.marker).map_err(internal)?;
            for f in new_faces {
                let h = he.face_halfedge(f);
                new_edges.extend([h.edge().0, he.next(h).edge().0, he.prev(h).edge().0]);
            }
            touched.extend(p.ring.iter().map(|w| w.0));
            removed_here += 1;
        }
        report.vertices_removed += removed_here;
        if options.smooth_after && removed_here > 0 {
            touched.par_sort_unstable();
            touched.dedup();
            // only the edges of the new faces can have become worth flipping
            new_edges.par_sort_unstable();
            new_edges.dedup();
            let flips = flip_edges_from(
                &mut he,
                new_edges,
                &FlipOptions {
                    max_sweeps: 3,
                    ..Default::default()
                },
            )?;
            report.flips += flips.flips;
            // later rounds revisit only the touched vertices next to one that moved
            let mut round: Vec<u32> = touched.clone();
            let mut in_round = vec![false; he.vertex_capacity()];
            for _ in 0..SMOOTHING_ROUNDS {
                let moved = smooth_locally(&mut he, &round);
                report.vertices_smoothed += moved.len();
                let mut next = Vec::new();
                for &v in &moved {
                    for h in he.outgoing_halfedges(VertexId(v)) {
                        let w = he.to_vertex(h).0;
                        if mask_has(&touched, w) && !in_round[w as usize] {
                            in_round[w as usize] = true;
                            next.push(w);
                        }
                    }
                }
                next.sort_unstable();
                for &w in &next {
                    in_round[w as usize] = false;
                }
                round = next;
                if round.is_empty() {
                    break;
                }
            }
        }
        debug_assert!(he.check().is_ok(), "{:?}", he.check());
        if removed_here == 0 {
            break;
        }
    }
    let out = he.to_surface();
    report.vertices_after = out.n_vertices();
    report.faces_after = out.n_faces();
    Ok((out, report))
}

const ZERO_LST: Lst = Lst {
    eigenvalues: [0.0; 3],
    eigenvectors: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
};

/// cos 60°: a re-triangulation may crease by up to 60° between faces, or by as much as the fan
/// already did at that place.
const MAX_NEW_DIHEDRAL_COS: f64 = 0.5;

/// `touched` is sorted.
fn mask_has(touched: &[u32], v: u32) -> bool {
    touched.binary_search(&v).is_ok()
}

fn internal(e: Error) -> Error {
    Error::InvalidMesh(format!("decimation: internal inconsistency: {e}"))
}

fn check_options(o: &DecimateOptions, n_vertices: usize) -> Result<()> {
    if let Some(mask) = &o.vertex_mask {
        if mask.len() != n_vertices {
            return Err(Error::InvalidArgument(format!(
                "vertex_mask has {} entries for {} vertices",
                mask.len(),
                n_vertices
            )));
        }
    }
    let positive = |name: &str, x: Option<f64>| match x {
        Some(x) if !(x > 0.0 && x.is_finite()) => Err(Error::InvalidArgument(format!(
            "{name} must be positive and finite, got {x}"
        ))),
        _ => Ok(()),
    };
    positive("flatness", o.flatness)?;
    positive("edge_length_ratio", o.edge_length_ratio)?;
    if let Some(Target::Ratio(r)) = o.target {
        if !(r > 0.0 && r <= 1.0) {
            return Err(Error::InvalidArgument(format!(
                "target ratio must be in (0, 1], got {r}"
            )));
        }
    }
    if !(o.max_normal_deviation_deg > 0.0 && o.max_normal_deviation_deg <= 180.0) {
        return Err(Error::InvalidArgument(format!(
            "max_normal_deviation_deg must be in (0, 180], got {}",
            o.max_normal_deviation_deg
        )));
    }
    Ok(())
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Reason {
    Boundary,
    Marker,
    Topology,
    NonManifold,
    Fold,
}

fn count(s: &mut DecimateSkipped, r: Reason) {
    match r {
        Reason::Boundary => s.boundary += 1,
        Reason::Marker => s.marker_boundary += 1,
        Reason::Topology => s.topology += 1,
        Reason::NonManifold => s.nonmanifold += 1,
        Reason::Fold => s.fold_or_degenerate += 1,
    }
}

/// A re-triangulation of the hole of a vertex.
struct Plan {
    /// The hole loop, counter-clockwise (the order [`HalfedgeMesh::remove_vertex`] returns).
    ring: Vec<VertexId>,
    /// Triangles as indices into `ring`, counter-clockwise.
    triangles: Vec<[usize; 3]>,
    /// Diagonals as index pairs into `ring`.
    diagonals: Vec<[usize; 2]>,
    marker: i32,
}

enum Slot {
    NotSelected,
    Kept(Reason),
    Candidate(f64),
}

/// Mean length of the live edges, summed in edge order.
fn mean_edge_length(he: &HalfedgeMesh) -> f64 {
    let lengths: Vec<f64> = (0..he.edge_capacity() as u32)
        .into_par_iter()
        .map(|e| {
            let e = crate::mesh::EdgeId(e);
            if he.is_edge_deleted(e) {
                return 0.0;
            }
            let [a, b] = he.edge_vertices(e);
            dist(he.position(a), he.position(b))
        })
        .collect();
    let n = he.n_edges();
    if n == 0 {
        0.0
    } else {
        lengths.iter().sum::<f64>() / n as f64
    }
}

/// The score of `v` when it meets the selection criteria.
fn select(
    he: &HalfedgeMesh,
    v: VertexId,
    o: &DecimateOptions,
    lst: Option<&[crate::algo::lst::Lst]>,
    mean_edge: f64,
) -> Option<f64> {
    if he.is_vertex_deleted(v) || he.is_isolated(v) {
        return None;
    }
    // vertex ids of the halfedge mesh are the input's: decimation only deletes vertices
    if o.vertex_mask.as_ref().is_some_and(|m| !m[v.idx()]) {
        return None;
    }
    let x = he.position(v);
    let longest = he
        .outgoing_halfedges(v)
        .map(|h| dist(x, he.position(he.to_vertex(h))))
        .fold(0.0f64, f64::max);
    let edge_ratio = if mean_edge > 0.0 { longest / mean_edge } else { 0.0 };
    let flat_ratio = lst.map(|t| {
        let l = t[v.idx()].eigenvalues;
        if l[0] > 0.0 {
            l[1] / l[0]
        } else {
            1.0
        }
    });
    let dense = o.edge_length_ratio.map(|r| edge_ratio < r);
    let flat = o.flatness.zip(flat_ratio).map(|(r, f)| f < r);
    let selected = match (dense, flat) {
        (None, None) => true,
        (Some(d), None) => d,
        (None, Some(f)) => f,
        (Some(d), Some(f)) => match o.selection {
            Selection::All => d && f,
            Selection::Any => d || f,
        },
    };
    if !selected {
        return None;
    }
    Some(match (o.edge_length_ratio, flat_ratio) {
        (None, Some(f)) => f,
        _ => edge_ratio,
    })
}

/// Plan the removal of `v`: eligibility and the re-triangulation of its hole.
/// Whether `v` may be removed at all: interior, away from the boundary, inside one marker, and
/// not the apex of a tetrahedron-like valence-3 fan.
fn eligible(he: &HalfedgeMesh, v: VertexId) -> std::result::Result<(), Reason> {
    if he.is_boundary_vertex(v) {
        return Err(Reason::Boundary);
    }
    let mut marker = None;
    let mut n = 0;
    for h in he.outgoing_halfedges(v) {
        n += 1;
        if he.is_boundary_vertex(he.to_vertex(h)) {
            return Err(Reason::Boundary);
        }
        let m = he.marker(he.face(h));
        if *marker.get_or_insert(m) != m {
            return Err(Reason::Marker);
        }
    }
    if n == 3 {
        let mut ring = he.vertices_around(v);
        ring.reverse();
        if ring_bounds_face(he, &ring) {
            return Err(Reason::Topology);
        }
    }
    Ok(())
}

/// Plan the re-triangulation of the hole of an eligible vertex `v`.
fn plan(
    he: &HalfedgeMesh,
    v: VertexId,
    valences: &[u32],
    cos_dev: f64,
) -> std::result::Result<Plan, Reason> {
    let mut out_halfedges: Vec<_> = he.outgoing_halfedges(v).collect();
    out_halfedges.reverse(); // counter-clockwise, as remove_vertex returns the ring
    let ring: Vec<VertexId> = out_halfedges.iter().map(|&h| he.to_vertex(h)).collect();
    let marker = he.marker(he.face(out_halfedges[0]));
    let n = ring.len();
    let pos: Vec<Vec3> = ring.iter().map(|&w| he.position(w)).collect();
    let x = he.position(v);
    // per loop side i (ring[i] → ring[i+1]): the unit normals of the fan face on it, (v, ring[i],
    // ring[i+1]), and of the face outside the hole across it; the fan's area-weighted normal;
    // the sharpest dihedral inside the fan
    let mut side_old = vec![[0.0; 3]; n];
    let mut side_out = vec![[0.0; 3]; n];
    let mut fan_normal = [0.0; 3];
    for i in 0..n {
        let j = (i + 1) % n;
        let area_normal = cross(sub(pos[i], x), sub(pos[j], x));
        fan_normal = add(fan_normal, area_normal);
        side_old[i] = unit(area_normal).unwrap_or([0.0; 3]);
        let side = he.next(out_halfedges[i]);
        let outside = he.position(he.to_vertex(he.next(side.twin())));
        side_out[i] = unit(cross(sub(pos[i], outside), sub(pos[j], outside)))
            .map_or([0.0; 3], |n| scale(n, -1.0));
    }
    let Some(fan_normal) = unit(fan_normal) else {
        return Err(Reason::Fold);
    };
    let mut fold_limit = MAX_NEW_DIHEDRAL_COS;
    for i in 0..n {
        fold_limit = fold_limit.min(dot(side_old[i], side_old[(i + 1) % n]));
    }
    // valences after removal
    let mut valence: Vec<usize> = ring.iter().map(|&w| valences[w.idx()] as usize - 1).collect();
    let mut triangles = Vec::with_capacity(n - 2);
    let mut diagonals = Vec::with_capacity(n - 3);
    let mut stack: Vec<Vec<usize>> = vec![(0..n).collect()];
    let mut candidates: Vec<(usize, usize, f64, usize, usize)> = Vec::new();
    while let Some(poly) = stack.pop() {
        let k = poly.len();
        if k == 3 {
            triangles.push([poly[0], poly[1], poly[2]]);
            continue;
        }
        // the pair of non-adjacent loop vertices with the fewest incident edges (the smaller
        // valence first, then the larger), ties to the shorter diagonal, then position; pairs
        // already joined by an edge are passed over (checked lazily, best first: the mesh
        // look-up is the expensive part)
        candidates.clear();
        for i in 0..k {
            for j in i + 2..k {
                if i == 0 && j == k - 1 {
                    continue;
                }
                let (a, b) = (poly[i], poly[j]);
                let (va, vb) = (valence[a], valence[b]);
                candidates.push((va.min(vb), va.max(vb), dist(pos[a], pos[b]), i, j));
            }
        }
        candidates.sort_unstable_by(|x, y| {
            (x.0, x.1)
                .cmp(&(y.0, y.1))
                .then(x.2.total_cmp(&y.2))
                .then((x.3, x.4).cmp(&(y.3, y.4)))
        });
        let Some(&(_, _, _, i, j)) = candidates
            .iter()
            .find(|c| he.find_halfedge(ring[poly[c.3]], ring[poly[c.4]]).is_none())
        else {
            return Err(Reason::NonManifold);
        };
        valence[poly[i]] += 1;
        valence[poly[j]] += 1;
        diagonals.push([poly[i], poly[j]]);
        stack.push(poly[i..=j].to_vec());
        let mut other: Vec<usize> = poly[j..].to_vec();
        other.extend_from_slice(&poly[..=i]);
        stack.push(other);
    }
    let mut normals = Vec::with_capacity(triangles.len());
    for t in &triangles {
        let (a, b, c) = (pos[t[0]], pos[t[1]], pos[t[2]]);
        let nn = cross(sub(b, a), sub(c, a));
        let l2 = dot(sub(b, a), sub(b, a))
            .max(dot(sub(c, b), sub(c, b)))
            .max(dot(sub(a, c), sub(a, c)));
        let len = norm(nn);
        if !(len > 1e-12 * l2) {
            return Err(Reason::Fold);
        }
        let nn = scale(nn, 1.0 / len);
        let c = dot(nn, fan_normal);
        if !(c > 0.0 && c >= cos_dev) {
            return Err(Reason::Fold);
        }
        // no sharper crease with the faces around the hole than there was, or than 60°
        for k in 0..3 {
            let (i, j) = (t[k], t[(k + 1) % 3]);
            if j == (i + 1) % n {
                let limit = dot(side_old[i], side_out[i]).min(MAX_NEW_DIHEDRAL_COS);
                if dot(nn, side_out[i]) < limit - 1e-12 {
                    return Err(Reason::Fold);
                }
            }
        }
        normals.push(nn);
    }
    // nor between two new faces
    for (x, tx) in triangles.iter().enumerate() {
        for (y, ty) in triangles.iter().enumerate().skip(x + 1) {
            let shared = tx.iter().filter(|i| ty.contains(i)).count();
            if shared == 2 && dot(normals[x], normals[y]) < fold_limit - 1e-12 {
                return Err(Reason::Fold);
            }
        }
    }
    Ok(Plan {
        ring,
        triangles,
        diagonals,
        marker,
    })
}

/// For a ring of three: the triangle already exists on the other side of the loop sides.
fn ring_bounds_face(he: &HalfedgeMesh, ring: &[VertexId]) -> bool {
    match he.find_halfedge(ring[1], ring[0]) {
        Some(h) if !he.face(h).is_none() => he.to_vertex(he.next(h)) == ring[2],
        _ => false,
    }
}

/// Re-check a plan against the current mesh before applying it.
fn still_valid(he: &HalfedgeMesh, p: &Plan) -> std::result::Result<(), Reason> {
    if p
        .diagonals
        .iter()
        .any(|d| he.find_halfedge(p.ring[d[0]], p.ring[d[1]]).is_some())
    {
        return Err(Reason::NonManifold);
    }
    if p.ring.len() == 3 && ring_bounds_face(he, &p.ring) {
        return Err(Reason::Topology);
    }
    Ok(())
}

fn unit(v: Vec3) -> Option<Vec3> {
    let l = norm(v);
    (l > 0.0 && l.is_finite()).then(|| scale(v, 1.0 / l))
}

/// Largest corner cosine of the fan of `x` with the ring `ring` (clockwise: the faces are
/// `(x, ring[k], ring[k − 1])`). The smallest angle of a triangle is below 90°, so a smaller
/// value means a larger smallest angle.
fn fan_max_cosine(x: Vec3, ring: &[Vec3]) -> f64 {
    let cosine = |p: Vec3, q: Vec3, r: Vec3| {
        let (u, w) = (sub(q, p), sub(r, p));
        let d = norm(u) * norm(w);
        if d > 0.0 {
            dot(u, w) / d
        } else {
            1.0
        }
    };
    let n = ring.len();
    let mut worst = f64::NEG_INFINITY;
    for k in 0..n {
        let (b, c) = (ring[k], ring[(k + n - 1) % n]);
        worst = worst
            .max(cosine(x, b, c))
            .max(cosine(b, c, x))
            .max(cosine(c, x, b));
    }
    worst
}

/// The angle-weighted update of GAMer 2 ("Feature preserving mesh smoothing") for `v`,
/// restricted to its tangent plane, when it makes the smallest angle of the fan grow and turns no
/// face normal by more than 60°. `None` for vertices that must not move (boundary, marker
/// interface), have no defined update, or whose update does not pass.
fn smoothed_position(he: &HalfedgeMesh, v: VertexId, ring: &mut Vec<Vec3>) -> Option<Vec3> {
    if he.is_vertex_deleted(v) || he.is_boundary_vertex(v) {
        return None;
    }
    let mut marker = None;
    ring.clear();
    for h in he.outgoing_halfedges(v) {
        let m = he.marker(he.face(h));
        if *marker.get_or_insert(m) != m {
            return None;
        }
        ring.push(he.position(he.to_vertex(h)));
    }
    let n = ring.len();
    let x = he.position(v);
    let face_normal = |x: Vec3, k: usize| {
        cross(sub(ring[k], x), sub(ring[(k + n - 1) % n], x))
    };
    let normal = unit((0..n).fold([0.0; 3], |acc, k| add(acc, face_normal(x, k))))?;
    let mut sum = [0.0; 3];
    let mut weight = 0.0;
    for i in 0..n {
        let vi = ring[i];
        let (Some(e_prev), Some(e_next)) = (
            unit(sub(ring[(i + n - 1) % n], vi)),
            unit(sub(ring[(i + 1) % n], vi)),
        ) else {
            continue;
        };
        // the plane through v_i bisecting the angle (v_{i−1}, v_i, v_{i+1}) perpendicularly
        let Some(u) = unit(sub(e_next, e_prev)) else {
            continue;
        };
        let xi = sub(x, scale(u, dot(sub(x, vi), u)));
        let alpha = dot(e_prev, e_next);
        sum = add(sum, scale(xi, alpha + 1.0));
        weight += alpha + 1.0;
    }
    if !(weight > 0.0) {
        return None;
    }
    let d = sub(scale(sum, 1.0 / weight), x);
    let d = sub(d, scale(normal, dot(d, normal)));
    let candidate = add(x, d);
    if !(norm(d) > 0.0 && candidate.iter().all(|c| c.is_finite())) {
        return None;
    }
    for k in 0..n {
        match (unit(face_normal(x, k)), unit(face_normal(candidate, k))) {
            (Some(old), Some(new)) if dot(old, new) >= 0.5 => {}
            _ => return None,
        }
    }
    (fan_max_cosine(candidate, ring) < fan_max_cosine(x, ring)).then_some(candidate)
}

/// Rounds of the local angle-weighted update after each decimation pass.
const SMOOTHING_ROUNDS: usize = 3;

/// One pass of the angle-weighted update (GAMer 2, "Feature preserving mesh smoothing") over
/// `vertices` (ascending ids), restricted to each vertex's tangent plane. Updates are computed and
/// tested in parallel from the current positions — a move is kept only when the smallest angle of
/// the vertex's faces grows and no face normal turns by more than 60° — then applied in id order,
/// leaving out vertices next to one that already moved. Vertices on a boundary or a marker
/// interface do not move. Returns the vertices that moved.
fn smooth_locally(he: &mut HalfedgeMesh, vertices: &[u32]) -> Vec<u32> {
    let he_ref = &*he;
    let accepted: Vec<Option<Vec3>> = vertices
        .par_iter()
        .map_init(Vec::new, |ring, &v| smoothed_position(he_ref, VertexId(v), ring))
        .collect();
    // apply in id order, skipping a vertex with a neighbour that already moved: every applied
    // move was tested with its whole one-ring where it is
    let mut moved_flag = vec![false; he.vertex_capacity()];
    let mut moved = Vec::new();
    for (&v, p) in vertices.iter().zip(&accepted) {
        let Some(candidate) = *p else { continue };
        let v = VertexId(v);
        if he
            .outgoing_halfedges(v)
            .any(|h| moved_flag[he.to_vertex(h).idx()])
        {
            continue;
        }
        he.set_position(v, candidate);
        moved_flag[v.idx()] = true;
        moved.push(v.0);
    }
    moved
}
