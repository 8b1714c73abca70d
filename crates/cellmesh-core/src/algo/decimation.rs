//! Feature-preserving decimation by vertex removal, as in GAMer 2.
//!
//! Each iteration selects vertices by the local-structure-tensor flatness and/or the edge-length
//! criterion, picks an independent set of them (no two removed vertices adjacent), removes each
//! one with its fan of faces and re-triangulates the hole with the recursive valence-balancing
//! scheme: join the two loop vertices with the fewest incident edges, which splits the loop in
//! two, and recurse; a loop of three becomes a face. Optionally the vertices around the removed
//! ones are then re-smoothed.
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
//!   has a degenerate face or a face whose normal deviates from the removed fan's area-weighted
//!   normal by more than `max_normal_deviation_deg`. New faces take the marker of the fan.
//! - Each removal takes one vertex, three edges and two faces away: the Euler characteristic,
//!   the Betti numbers and the set of markers never change.
//! - Deterministic: scores and re-triangulations are computed in parallel into per-vertex slots,
//!   every choice and every edit is made sequentially in a fixed order, so the output is the same
//!   for any number of threads.
//!
//! # References
//! C. T. Lee et al., "3D mesh processing using GAMer 2 to enable reaction-diffusion simulations
//! in realistic cellular geometries", PLoS Comput. Biol. 16(4) (2020), Methods, "Feature
//! preserving mesh decimation" (selection equations and the recursive re-triangulation) and
//! "Feature preserving mesh smoothing" (the angle-weighted update used for the local re-smoothing).

use rayon::prelude::*;

use crate::algo::lst::local_structure_tensors;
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
    /// Re-smooth the neighbours of removed vertices after each pass. Default true.
    pub smooth_after: bool,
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
        }
    }
}

/// Why selected vertices were kept, summed over iterations (a vertex counts once per iteration
/// in which it met the selection criteria and could not be removed for that reason).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct DecimateSkipped {
    /// On the boundary or next to it.
    pub boundary: usize,
    /// On a marker interface.
    pub marker_boundary: usize,
    /// Removal would change the topology (ring already bounds a face).
    pub topology: usize,
    /// Every re-triangulation would repeat an existing edge (non-manifold).
    pub nonmanifold: usize,
    /// The re-triangulation has a degenerate or turned-over face.
    pub fold_or_degenerate: usize,
}

/// What [`decimate`] did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct DecimateReport {
    /// Passes run.
    pub iterations: usize,
    pub vertices_removed: usize,
    pub vertices_before: usize,
    pub vertices_after: usize,
    pub faces_before: usize,
    pub faces_after: usize,
    /// Vertices smoothed after removal (summed over passes).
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
    check_options(options)?;
    let mut current = mesh.clone();
    // validates the input once, with the element that is wrong
    HalfedgeMesh::from_surface(&current)?;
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
        if current.n_vertices() <= vertex_goal || current.n_faces() <= face_goal {
            break;
        }
        report.iterations += 1;
        let mut he = HalfedgeMesh::from_surface(&current)?;
        let lst = options
            .flatness
            .map(|_| local_structure_tensors(&current, options.rings));
        let mean_edge = mean_edge_length(&he);
        let nv = he.vertex_capacity();

        // score, eligibility and re-triangulation of every vertex, in parallel
        let he_ref = &he;
        let slots: Vec<Slot> = (0..nv as u32)
            .into_par_iter()
            .map(|v| {
                let v = VertexId(v);
                let Some(score) = select(he_ref, v, options, lst.as_deref(), mean_edge) else {
                    return Slot::NotSelected;
                };
                match plan(he_ref, v, cos_dev) {
                    Ok(p) => Slot::Planned(score, p),
                    Err(reason) => Slot::Kept(reason),
                }
            })
            .collect();

        let mut order: Vec<(f64, u32)> = Vec::new();
        for (v, s) in slots.iter().enumerate() {
            match s {
                Slot::NotSelected => {}
                Slot::Kept(r) => count(&mut report.skipped, *r),
                Slot::Planned(score, _) => order.push((*score, v as u32)),
            }
        }
        order.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));

        // independent set, then sequential application with the edge check against the
        // current state (a neighbouring removal may have added a diagonal of ours)
        let mut blocked = vec![false; nv];
        let mut removed_here = 0usize;
        let mut touched: Vec<u32> = Vec::new();
        for &(_, v) in &order {
            if current.n_vertices() - removed_here <= vertex_goal
                || current.n_faces() - 2 * removed_here <= face_goal
            {
                break;
            }
            let vid = VertexId(v);
            if blocked[v as usize] {
                continue;
            }
            let Slot::Planned(_, p) = &slots[v as usize] else {
                unreachable!()
            };
            if let Err(r) = still_valid(&he, p) {
                count(&mut report.skipped, r);
                continue;
            }
            blocked[v as usize] = true;
            for &w in &p.ring {
                blocked[w.idx()] = true;
            }
            let hole = he.remove_vertex(vid).map_err(internal)?;
            debug_assert_eq!(hole, p.ring);
            he.fill_loop(&hole, &p.triangles, p.marker).map_err(internal)?;
            touched.extend(p.ring.iter().map(|w| w.0));
            removed_here += 1;
        }
        report.vertices_removed += removed_here;
        if options.smooth_after && removed_here > 0 {
            touched.sort_unstable();
            touched.dedup();
            report.vertices_smoothed += smooth_locally(&mut he, &touched);
        }
        debug_assert!(he.check().is_ok(), "{:?}", he.check());
        current = he.to_surface();
        if removed_here == 0 {
            break;
        }
    }
    report.vertices_after = current.n_vertices();
    report.faces_after = current.n_faces();
    Ok((current, report))
}

fn internal(e: Error) -> Error {
    Error::InvalidMesh(format!("decimation: internal inconsistency: {e}"))
}

fn check_options(o: &DecimateOptions) -> Result<()> {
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
    Planned(f64, Plan),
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
fn plan(he: &HalfedgeMesh, v: VertexId, cos_dev: f64) -> std::result::Result<Plan, Reason> {
    if he.is_boundary_vertex(v) {
        return Err(Reason::Boundary);
    }
    let mut ring = he.vertices_around(v);
    ring.reverse(); // counter-clockwise, as remove_vertex returns it
    if ring.iter().any(|&w| he.is_boundary_vertex(w)) {
        return Err(Reason::Boundary);
    }
    let faces = he.faces_around(v);
    let marker = he.marker(faces[0]);
    if faces.iter().any(|&f| he.marker(f) != marker) {
        return Err(Reason::Marker);
    }
    let n = ring.len();
    if n == 3 && ring_bounds_face(he, &ring) {
        return Err(Reason::Topology);
    }
    let fan_normal = faces
        .iter()
        .fold([0.0; 3], |acc, &f| add(acc, he.face_area_normal(f)));
    let Some(fan_normal) = unit(fan_normal) else {
        return Err(Reason::Fold);
    };
    let pos: Vec<Vec3> = ring.iter().map(|&w| he.position(w)).collect();
    // valences after removal
    let mut valence: Vec<usize> = ring.iter().map(|&w| he.valence(w) - 1).collect();
    let mut triangles = Vec::with_capacity(n - 2);
    let mut diagonals = Vec::with_capacity(n - 3);
    let mut stack: Vec<Vec<usize>> = vec![(0..n).collect()];
    while let Some(poly) = stack.pop() {
        let k = poly.len();
        if k == 3 {
            triangles.push([poly[0], poly[1], poly[2]]);
            continue;
        }
        // the pair of non-adjacent loop vertices with the fewest incident edges (the smaller
        // valence first, then the larger), ties to the shorter diagonal, then position
        let mut best: Option<((usize, usize, f64, usize, usize), usize, usize)> = None;
        for i in 0..k {
            for j in i + 2..k {
                if i == 0 && j == k - 1 {
                    continue;
                }
                let (a, b) = (poly[i], poly[j]);
                if he.find_halfedge(ring[a], ring[b]).is_some() {
                    continue;
                }
                let (va, vb) = (valence[a], valence[b]);
                let key = (va.min(vb), va.max(vb), dist(pos[a], pos[b]), i, j);
                let better = match &best {
                    None => true,
                    Some((bk, _, _)) => {
                        (key.0, key.1)
                            .cmp(&(bk.0, bk.1))
                            .then(key.2.total_cmp(&bk.2))
                            .then((key.3, key.4).cmp(&(bk.3, bk.4)))
                            == std::cmp::Ordering::Less
                    }
                };
                if better {
                    best = Some((key, i, j));
                }
            }
        }
        let Some((_, i, j)) = best else {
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
        let c = dot(nn, fan_normal) / len;
        if !(c > 0.0 && c >= cos_dev) {
            return Err(Reason::Fold);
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

/// Smallest angle (radians) of the faces around `v` with `v` at position `x`, and whether every
/// face normal stays within 60° of `normals[i]` (pass `None` to skip that test).
fn fan_quality(he: &HalfedgeMesh, v: VertexId, x: Vec3, old: Option<&[Vec3]>) -> (f64, bool) {
    let mut min_angle = f64::INFINITY;
    let mut ok = true;
    let ang = |p: Vec3, q: Vec3, r: Vec3| {
        let (u, w) = (sub(q, p), sub(r, p));
        norm(cross(u, w)).atan2(dot(u, w))
    };
    for (i, h) in he.outgoing_halfedges(v).enumerate() {
        // face (v, b, c) of outgoing h
        let b = he.position(he.to_vertex(h));
        let c = he.position(he.to_vertex(he.next(h)));
        min_angle = min_angle.min(ang(x, b, c)).min(ang(b, c, x)).min(ang(c, x, b));
        if let Some(old) = old {
            let n = cross(sub(b, x), sub(c, x));
            match unit(n) {
                Some(n) if dot(n, old[i]) >= 0.5 => {}
                _ => ok = false,
            }
        }
    }
    (min_angle, ok)
}

/// One Gauss–Seidel pass of the angle-weighted update (GAMer 2, "Feature preserving mesh
/// smoothing") over `vertices`, restricted to the tangent plane of each vertex and accepted only
/// when the smallest angle of its faces grows and no face normal turns by more than 60°.
/// Vertices on a boundary or a marker interface do not move. Returns how many moved.
fn smooth_locally(he: &mut HalfedgeMesh, vertices: &[u32]) -> usize {
    let mut moved = 0;
    for &v in vertices {
        let v = VertexId(v);
        if he.is_vertex_deleted(v) || he.is_boundary_vertex(v) {
            continue;
        }
        let faces = he.faces_around(v);
        let m0 = he.marker(faces[0]);
        if faces.iter().any(|&f| he.marker(f) != m0) {
            continue;
        }
        let ring = he.vertices_around(v);
        let n = ring.len();
        let x = he.position(v);
        let normal = faces
            .iter()
            .fold([0.0; 3], |acc, &f| add(acc, he.face_area_normal(f)));
        let Some(normal) = unit(normal) else { continue };
        let mut sum = [0.0; 3];
        let mut weight = 0.0;
        for i in 0..n {
            let vi = he.position(ring[i]);
            let Some(e_prev) = unit(sub(he.position(ring[(i + n - 1) % n]), vi)) else {
                continue;
            };
            let Some(e_next) = unit(sub(he.position(ring[(i + 1) % n]), vi)) else {
                continue;
            };
            // the plane through v_i bisecting the angle (v_{i−1}, v_i, v_{i+1}) perpendicularly
            let Some(u) = unit(sub(e_next, e_prev)) else { continue };
            let xi = sub(x, scale(u, dot(sub(x, vi), u)));
            let alpha = dot(e_prev, e_next);
            sum = add(sum, scale(xi, alpha + 1.0));
            weight += alpha + 1.0;
        }
        if !(weight > 0.0) {
            continue;
        }
        let target = scale(sum, 1.0 / weight);
        let mut d = sub(target, x);
        d = sub(d, scale(normal, dot(d, normal)));
        let candidate = add(x, d);
        if !candidate.iter().all(|c| c.is_finite()) || norm(d) == 0.0 {
            continue;
        }
        let old: Vec<Vec3> = he
            .outgoing_halfedges(v)
            .map(|h| {
                let b = he.position(he.to_vertex(h));
                let c = he.position(he.to_vertex(he.next(h)));
                unit(cross(sub(b, x), sub(c, x))).unwrap_or([0.0; 3])
            })
            .collect();
        let (before, _) = fan_quality(he, v, x, None);
        let (after, ok) = fan_quality(he, v, candidate, Some(&old));
        if ok && after > before {
            he.set_position(v, candidate);
            moved += 1;
        }
    }
    moved
}
