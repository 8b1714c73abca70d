//! Removal of self-intersections and separation of touching or crossing components.
//!
//! [`remove_self_intersections`] takes an edge-manifold, consistently oriented mesh (usually
//! closed) and returns one in which no two faces intersect under the exact rules of
//! [`crate::algo::intersection`], by small local changes.
//!
//! # Method
//! Rounds of *repair* and *local re-check*, then one full exact check:
//! 1. **Within a component** (both faces of an intersecting pair in one surface component): the
//!    intersecting faces plus a ring of `k` vertex-neighbour rings around them are removed, and
//!    the holes are filled with faired patches ([`crate::algo::holes::fill_holes`]: Liepa's
//!    triangulation, refinement to the surrounding edge length and bi-Laplacian fairing), which
//!    meet the surface with continuous tangent planes. Each vertex remembers the ring size last
//!    used around it; a region that still intersects (or whose hole could not be filled) is
//!    removed again with one ring more, up to `max_ring`. Regions are grown until removing them
//!    pinches no vertex and cuts off no island (a remaining piece at most a quarter of the
//!    largest one), do not grow over the input's own boundary, and are left (reported) when one
//!    would take more than `max_region_fraction` of its component (after falling back to the
//!    intersecting faces alone) or the removals more than `max_removed_fraction` over all
//!    rounds. A removed region is a topological disk
//!    in the common case, so the topology is kept; when it is not (it wraps a handle, or two
//!    sheets of a thin part) the filled surface may have other Betti numbers, which the report
//!    gives before and after.
//! 2. **Between components** (a face of component `A` meets one of `B`): `B`, the component of
//!    smaller enclosed volume, is *nested* in `A` when most of its vertices lie inside `A`
//!    (signs from angle-weighted pseudo-normals at the closest point). The vertices of `B`'s
//!    intersecting faces and a ring around them move along `B`'s inward vertex normals (`B`
//!    shrinks there) until they lie on their side of `A` at least `gap` local edge lengths away
//!    (sphere tracing with the signed distance to `A`). When a pair still meets in a later
//!    round, `A`'s vertices of the pair are pushed out of `B` too and the gap grows by 1.5 per
//!    round. Components that do not meet are never touched, nested or not. Pairs are separated
//!    only once both components are free of self-intersections, and never when one of them is
//!    open (inside and outside are undefined then).
//! 3. **Local re-check**: only faces created or moved in a round are tested against the mesh
//!    (BVH box queries with the exact pair test); pairs between untouched faces carry over.
//!    When the local checks find nothing, one full exact check confirms it.
//!
//! # Conventions
//! - Faces are counter-clockwise seen from outside; a component with negative signed volume is
//!   treated as oriented inward (its normals are flipped for the moves).
//! - Surviving faces keep their order, markers and vertex ids; patches are appended and take the
//!   marker given by `options.fill.marker` (default: the most common marker of the rim faces).
//!   Vertices no face uses any more are removed at the end (vertices the input left unused stay).
//! - Components are numbered as in [`crate::algo::validate::Analysis::face_component`] of the
//!   input. A mesh without intersections is returned unchanged.
//! - Open inputs are accepted: their own boundary loops are left open.
//! - Deterministic for any number of threads: parallel steps return results in index order and
//!   every edit is applied in a fixed order.
//!
//! # References
//! - P. Liepa, "Filling holes in meshes", SGP 2003; L. Kobbelt et al., "Interactive
//!   multi-resolution modeling on arbitrary meshes", SIGGRAPH 1998 (the patches).
//! - J. A. Bærentzen, H. Aanæs, "Signed distance computation using the angle weighted
//!   pseudonormal", IEEE TVCG 11(3) (2005): the inside/outside sign at the closest point.
//! - J. C. Hart, "Sphere tracing", The Visual Computer 12 (1996): stepping along a normal by the
//!   distance still missing.
//! - M. Attene, "Direct repair of self-intersecting meshes", Graphical Models 76 (2014): removing
//!   intersecting regions and re-filling them, the approach of MeshFix's `-a` mode, here with
//!   faired patches and growing rings.

use std::collections::{BTreeMap, BTreeSet, HashMap, HashSet};

use rayon::prelude::*;

use crate::algo::bvh::{closest_point_on_triangle, Aabb, Bvh};
use crate::algo::holes::{fill_holes, FillHolesOptions, FillMarker, PatchShape};
use crate::algo::intersection::{
    faces_intersect, touching_triangles_intersect, triangles_intersect,
};
use crate::algo::timing::{PhaseSeconds, Stopwatch};
use crate::algo::validate::analyze;
use crate::error::{Error, Result};
use crate::geometry::{add, cross, dist, dot, norm, scale, signed_volume_about, sub, Vec3};
use crate::mesh::{SurfaceMesh, VertexFaces};

/// Which face pairs count as intersecting.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Detection {
    /// Exactly the rules of [`crate::algo::intersection::self_intersecting_pairs`] (MeshLab's).
    MeshLab,
    /// MeshLab's rules plus the contacts TetGen also rejects, with `t` =
    /// [`IntersectionRemovalOptions::contact_tolerance`] times the longest edge of the two faces:
    /// faces sharing no vertex that meet (exact test, also when their boxes only touch, e.g.
    /// coplanar faces in one axis-aligned plane) or come closer than `t`; faces sharing one
    /// vertex that lie in one plane (within `t`) with overlapping interiors; and faces sharing an
    /// edge folded flat onto each other (the third corner of one within `t` of the other's plane,
    /// on the same side of the edge). The default.
    #[default]
    Strict,
}

/// What to do with faces of different surface components that touch or cross.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ComponentContacts {
    /// Move vertices of the smaller component (and, if needed, of the other) apart until a gap
    /// of [`IntersectionRemovalOptions::gap`] local edge lengths separates them. The default.
    #[default]
    Separate,
    /// Leave them; they are reported as unresolved.
    Keep,
}

/// Options of [`remove_self_intersections`].
#[derive(Debug, Clone, PartialEq)]
pub struct IntersectionRemovalOptions {
    /// Rounds of detect → repair → local re-check. Default 30.
    pub max_rounds: usize,
    /// Rings of faces around the intersecting faces removed and re-triangulated the first time.
    /// Default 1.
    pub initial_ring: usize,
    /// A region that keeps failing grows by one ring per round up to this. Default 8.
    pub max_ring: usize,
    /// A region may remove at most this fraction of its component's faces. Default 0.25.
    pub max_region_fraction: f64,
    /// Over all rounds, at most this fraction of a component's faces (counted in the input) is
    /// removed; regions beyond it are left. Default 0.5.
    pub max_removed_fraction: f64,
    /// Default [`ComponentContacts::Separate`].
    pub contacts: ComponentContacts,
    /// Gap between separated components as a fraction of the local mean edge length. Default 0.1.
    pub gap: f64,
    /// Default [`Detection::Strict`].
    pub detection: Detection,
    /// Distance below which two faces count as touching under [`Detection::Strict`], as a
    /// fraction of the longest edge of the two. Default 1e-9: on the MCell axon meshes (layers
    /// of vertices 1e-6 nm apart, edges of 10–300 nm) it catches every contact TetGen 1.6
    /// rejects, while larger values remove near-coplanar layers TetGen accepts.
    pub contact_tolerance: f64,
    /// How removed regions are re-triangulated. Default: faired patches
    /// ([`PatchShape::Faired`]) taking the marker of the neighbouring faces
    /// ([`FillMarker::FromNeighbours`]).
    pub fill: FillHolesOptions,
    /// A removed region that is an annulus (two rim loops, Euler characteristic 0: a handle runs
    /// through it) is re-triangulated as a strip between its two loops, not as two discs that
    /// would cut the handle. An island that such a region alone cuts off (the tip of a thin tube
    /// beyond a crossing) is then kept too, attached through the strip, instead of being
    /// removed with the region. Default false.
    pub bridge_handles: bool,
}

impl Default for IntersectionRemovalOptions {
    fn default() -> Self {
        IntersectionRemovalOptions {
            max_rounds: 30,
            initial_ring: 1,
            max_ring: 8,
            max_region_fraction: 0.25,
            max_removed_fraction: 0.5,
            contacts: ComponentContacts::Separate,
            gap: 0.1,
            detection: Detection::Strict,
            contact_tolerance: 1e-9,
            fill: FillHolesOptions {
                marker: FillMarker::FromNeighbours,
                patch: PatchShape::Faired,
                ..Default::default()
            },
            bridge_handles: false,
        }
    }
}

/// One pair of components pulled apart.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ComponentSeparation {
    /// Component (numbered as in [`crate::algo::validate::Analysis`] of the input) whose
    /// vertices were moved first: the smaller one.
    pub moved: u32,
    /// The other component.
    pub other: u32,
    /// Whether `moved` lies inside `other` (it was shrunk inward, away from `other`'s surface).
    pub nested: bool,
    /// Distinct vertices moved for this pair (of both components).
    pub vertices_moved: usize,
    /// Largest distance a vertex moved for this pair.
    pub max_displacement: f64,
    /// Rounds in which this pair needed moves.
    pub rounds: usize,
}

/// Why an intersection was left.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum UnresolvedReason {
    /// Removing the region needed would take more than `max_region_fraction` of the component,
    /// or more than `max_removed_fraction` over all rounds.
    RegionTooLarge,
    /// A contact with an open component (inside and outside undefined): not moved apart.
    OpenComponent,
    /// Contacts between components are kept ([`ComponentContacts::Keep`]).
    ContactsKept,
    /// Moving vertices apart did not separate the components.
    SeparationFailed,
    /// `max_rounds` ran out.
    OutOfRounds,
    /// A contact with a component whose own self-intersections remain (its inside and
    /// outside are undefined, so the two are not moved apart).
    ComponentSelfIntersecting,
}

/// An intersecting pair left in the output.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Unresolved {
    /// Face ids in the output mesh.
    pub faces: [u32; 2],
    /// Their components (numbered as in the input).
    pub components: [u32; 2],
    pub reason: UnresolvedReason,
}

/// What [`remove_self_intersections`] did.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize)]
pub struct IntersectionRemovalReport {
    /// Intersecting pairs / faces of the input (under `options.detection`).
    pub pairs_before: usize,
    pub faces_before: usize,
    /// Intersecting pairs / faces of the output (one full exact check at the end).
    pub pairs_after: usize,
    pub faces_after: usize,
    /// Rounds run and full checks made.
    pub rounds: usize,
    pub full_checks: usize,
    /// Input faces not in the output, output faces not from the input.
    pub faces_removed: usize,
    pub faces_added: usize,
    /// Input vertices not in the output, output vertices not from the input.
    pub vertices_removed: usize,
    pub vertices_added: usize,
    /// Regions removed and filled with patches.
    pub regions_retriangulated: usize,
    /// Largest ring size used for a region.
    pub max_ring_used: usize,
    /// Holes that could not be filled (the output is then open there).
    pub holes_left_open: usize,
    pub separations: Vec<ComponentSeparation>,
    /// Input vertices kept in the output at another position, and the largest such move.
    pub vertices_moved: usize,
    pub max_displacement: f64,
    /// Betti numbers of input and output (`None` when undefined).
    pub betti_before: Option<[usize; 3]>,
    pub betti_after: Option<[usize; 3]>,
    /// Enclosed volume of the closed components of input and output.
    pub volume_before: Option<f64>,
    pub volume_after: Option<f64>,
    pub unresolved: Vec<Unresolved>,
    /// Wall time per step (`analyze`, `detect`, `remove`, `finish`, `summary`), seconds.
    /// Ignored by `==`.
    pub seconds: PhaseSeconds,
}

/// Remove self-intersections and separate touching or crossing components (see the module
/// documentation for the method).
///
/// Returns the repaired mesh and what was done. The report's `pairs_after` comes from one full
/// exact check of the output under `options.detection`; pairs that could not be removed are
/// listed in `unresolved` with the reason.
///
/// # Errors
/// - [`Error::InvalidArgument`] for options out of range (`gap` negative or not finite,
///   `max_region_fraction` outside `(0, 1]`, `initial_ring > max_ring`).
/// - [`Error::InvalidMesh`] / [`Error::IndexOutOfRange`] for arrays that do not fit together, and
///   [`Error::InvalidMesh`] for a mesh with non-manifold edges, faces repeating a vertex id,
///   non-finite coordinates, or inconsistent orientation (repair those first).
///
/// # Conventions
/// Faces counter-clockwise seen from outside; markers of surviving faces are kept, patch faces
/// take `options.fill.marker`; the gap is measured in units of the mean length of the edges at
/// each moved vertex. See the module documentation.
///
/// # References
/// See the module documentation (Liepa 2003; Bærentzen & Aanæs 2005; Attene 2014).
///
/// # Examples
/// ```
/// use cellmesh_core::algo::intersection::self_intersecting_pairs;
/// use cellmesh_core::algo::intersection_removal::{remove_self_intersections, IntersectionRemovalOptions};
/// use cellmesh_core::mesh::SurfaceMesh;
/// use cellmesh_core::shapes::icosphere;
/// // Two unit spheres, centres 1.5 apart, in one mesh: they cross.
/// let a = icosphere(1.0, 2);
/// let mut b = icosphere(1.0, 2);
/// let n = a.positions.len() as u32;
/// let positions: Vec<[f64; 3]> = a.positions.iter().copied()
///     .chain(b.positions.iter().map(|p| [p[0] + 1.5, p[1], p[2]])).collect();
/// let faces: Vec<[u32; 3]> = a.faces.iter().copied()
///     .chain(b.faces.drain(..).map(|f| [f[0] + n, f[1] + n, f[2] + n])).collect();
/// let mesh = SurfaceMesh::new(positions, faces).unwrap();
/// assert!(!self_intersecting_pairs(&mesh).is_empty());
/// let (out, report) = remove_self_intersections(&mesh, &IntersectionRemovalOptions::default()).unwrap();
/// assert_eq!(report.pairs_after, 0);
/// assert!(self_intersecting_pairs(&out).is_empty());
/// assert_eq!(report.separations.len(), 1);
/// ```
pub fn remove_self_intersections(
    mesh: &SurfaceMesh,
    options: &IntersectionRemovalOptions,
) -> Result<(SurfaceMesh, IntersectionRemovalReport)> {
    check_options(options)?;
    let mut watch = Stopwatch::start();
    let mut seconds = PhaseSeconds::default();
    let before = analyze(mesh)?;
    watch.lap(&mut seconds, "analyze");
    if before.n_nonmanifold_edges > 0 {
        return Err(Error::InvalidMesh(format!(
            "{} edges have more than two faces: remove_self_intersections needs an edge-manifold mesh (repair it first)",
            before.n_nonmanifold_edges
        )));
    }
    if before.n_degenerate_faces > 0 {
        return Err(Error::InvalidMesh(format!(
            "{} faces repeat a vertex id: remove them before removing self-intersections",
            before.n_degenerate_faces
        )));
    }
    if before.n_nonfinite_vertices > 0 {
        return Err(Error::InvalidMesh(format!(
            "{} vertices have NaN or infinite coordinates",
            before.n_nonfinite_vertices
        )));
    }
    if before.n_inconsistently_oriented_edges > 0 || !before.is_orientable {
        return Err(Error::InvalidMesh(format!(
            "the mesh is not consistently oriented ({} edges traversed twice in one direction): orient it first",
            before.n_inconsistently_oriented_edges
        )));
    }
    let pairs = detect_all(&mesh.positions, &mesh.faces, Detector::of(options));
    watch.lap(&mut seconds, "detect");
    let mut report = IntersectionRemovalReport {
        pairs_before: pairs.len(),
        faces_before: count_faces(&pairs),
        full_checks: 1,
        betti_before: before.betti.clone().ok(),
        volume_before: before.volume(),
        seconds,
        ..Default::default()
    };
    if pairs.is_empty() {
        report.betti_after = report.betti_before;
        report.volume_after = report.volume_before;
        return Ok((mesh.clone(), report));
    }
    let mut state = State::new(
        mesh,
        &before.face_component,
        before.n_components,
        options.max_removed_fraction,
    );
    let pairs_after = state.run(pairs, options, &mut report)?;
    watch.lap(&mut report.seconds, "remove");
    let out = state.finish(mesh, &pairs_after, options, &mut report);
    watch.lap(&mut report.seconds, "finish");
    let after = analyze(&out)?;
    report.betti_after = after.betti.clone().ok();
    report.volume_after = after.volume();
    report.holes_left_open = after
        .n_boundary_loops
        .saturating_sub(before.n_boundary_loops);
    watch.lap(&mut report.seconds, "summary");
    Ok((out, report))
}

fn check_options(options: &IntersectionRemovalOptions) -> Result<()> {
    if !(options.gap.is_finite() && options.gap >= 0.0) {
        return Err(Error::InvalidArgument(format!(
            "gap must be a finite non-negative fraction of the edge length, got {}",
            options.gap
        )));
    }
    if !(options.contact_tolerance.is_finite() && options.contact_tolerance >= 0.0) {
        return Err(Error::InvalidArgument(format!(
            "contact_tolerance must be a finite non-negative fraction of the edge length, got {}",
            options.contact_tolerance
        )));
    }
    if !(options.max_region_fraction > 0.0 && options.max_region_fraction <= 1.0) {
        return Err(Error::InvalidArgument(format!(
            "max_region_fraction must be in (0, 1], got {}",
            options.max_region_fraction
        )));
    }
    if !(options.max_removed_fraction > 0.0 && options.max_removed_fraction <= 1.0) {
        return Err(Error::InvalidArgument(format!(
            "max_removed_fraction must be in (0, 1], got {}",
            options.max_removed_fraction
        )));
    }
    if options.initial_ring > options.max_ring {
        return Err(Error::InvalidArgument(format!(
            "initial_ring ({}) must not exceed max_ring ({})",
            options.initial_ring, options.max_ring
        )));
    }
    Ok(())
}

/// A face id or vertex id that does not exist (removed, or new).
const NONE: u32 = u32::MAX;
/// Moves of one component pair stop after this many rounds.
const MAX_SEPARATION_ROUNDS: u32 = 8;
/// Steps of the sphere tracing of one vertex.
const TRACE_STEPS: usize = 48;

fn count_faces(pairs: &[[u32; 2]]) -> usize {
    let mut f: Vec<u32> = pairs.iter().flatten().copied().collect();
    f.sort_unstable();
    f.dedup();
    f.len()
}

#[inline]
fn edge_key(a: u32, b: u32) -> u64 {
    let (lo, hi) = if a < b { (a, b) } else { (b, a) };
    ((lo as u64) << 32) | hi as u64
}

#[inline]
fn corners(positions: &[Vec3], f: [u32; 3]) -> [Vec3; 3] {
    [
        positions[f[0] as usize],
        positions[f[1] as usize],
        positions[f[2] as usize],
    ]
}

fn boxes_of(positions: &[Vec3], faces: &[[u32; 3]]) -> Vec<Aabb> {
    faces
        .par_iter()
        .map(|&f| Aabb::of_triangle(&corners(positions, f)))
        .collect()
}

/// The pair test in force: MeshLab's rules, or the strict rules with their tolerance.
#[derive(Debug, Clone, Copy)]
struct Detector {
    strict: bool,
    /// Contact tolerance as a fraction of the longest edge of the two faces.
    tolerance: f64,
}

impl Detector {
    fn of(options: &IntersectionRemovalOptions) -> Detector {
        Detector {
            strict: options.detection == Detection::Strict,
            tolerance: options.contact_tolerance,
        }
    }

    /// Exact face boxes, and the boxes the candidate pairs are searched with (grown by the
    /// tolerance in strict mode).
    fn boxes(&self, positions: &[Vec3], faces: &[[u32; 3]]) -> (Vec<Aabb>, Vec<Aabb>) {
        let exact = boxes_of(positions, faces);
        if !self.strict || self.tolerance == 0.0 {
            return (exact.clone(), exact);
        }
        let grown = faces
            .par_iter()
            .zip(&exact)
            .map(|(&f, b)| {
                let r = self.tolerance * longest_edge(&corners(positions, f));
                Aabb {
                    min: [b.min[0] - r, b.min[1] - r, b.min[2] - r],
                    max: [b.max[0] + r, b.max[1] + r, b.max[2] + r],
                }
            })
            .collect();
        (exact, grown)
    }
}

fn longest_edge(t: &[Vec3; 3]) -> f64 {
    dist(t[0], t[1]).max(dist(t[1], t[2])).max(dist(t[2], t[0]))
}

/// Whether faces `i < j` intersect under the detector (see [`Detection`]).
fn pair_intersects(
    positions: &[Vec3],
    faces: &[[u32; 3]],
    boxes: &[Aabb],
    i: u32,
    j: u32,
    detector: Detector,
) -> bool {
    let (bi, bj) = (&boxes[i as usize], &boxes[j as usize]);
    let (fi, fj) = (faces[i as usize], faces[j as usize]);
    let interior = bi.overlaps_interior(bj);
    if interior && faces_intersect(positions, fi, fj) {
        return true;
    }
    if !detector.strict {
        return false;
    }
    let (ti, tj) = (corners(positions, fi), corners(positions, fj));
    let eps = detector.tolerance * longest_edge(&ti).max(longest_edge(&tj));
    let mut shared = [(0usize, 0usize); 9];
    let mut n_shared = 0;
    for a in 0..3 {
        for b in 0..3 {
            if fi[a] == fj[b] {
                shared[n_shared] = (a, b);
                n_shared += 1;
            }
        }
    }
    let shared = &shared[..n_shared];
    match shared.len() {
        // (with overlapping box interiors, `faces_intersect` decided `triangles_intersect`)
        0 => {
            (!interior
                && bi.overlaps(bj)
                && touching_triangles_intersect(&ti, &tj, bi, bj)
                    .unwrap_or_else(|| triangles_intersect(&ti, &tj)))
                || closer_than(&ti, &tj, eps)
        }
        1 => {
            let (a, b) = shared[0];
            coplanar_fans_overlap(&ti, a, &tj, b, eps)
        }
        2 => {
            // The corners not on the shared edge.
            let c = (0..3)
                .find(|&a| shared.iter().all(|s| s.0 != a))
                .unwrap_or(0);
            let d = (0..3)
                .find(|&b| shared.iter().all(|s| s.1 != b))
                .unwrap_or(0);
            folded_flat(ti[shared[0].0], ti[shared[1].0], ti[c], tj[d], eps)
        }
        _ => false,
    }
}

/// Whether two faces on the edge `ab`, with third corners `c` and `d`, lie folded onto each
/// other: `d` within `eps` of the plane of `abc` and on the same side of `ab` as `c`.
fn folded_flat(a: Vec3, b: Vec3, c: Vec3, d: Vec3, eps: f64) -> bool {
    let e = sub(b, a);
    let nc = cross(e, sub(c, a));
    let nd = cross(e, sub(d, a));
    let l = norm(nc);
    if l == 0.0 {
        return false;
    }
    (dot(nc, sub(d, a)) / l).abs() <= eps && dot(nc, nd) > 0.0
}

/// Whether two faces sharing one vertex (corner `i` of `t0`, corner `j` of `t1`) lie in one
/// plane (within `eps`) with overlapping interiors: their angular sectors at the shared vertex
/// overlap.
fn coplanar_fans_overlap(t0: &[Vec3; 3], i: usize, t1: &[Vec3; 3], j: usize, eps: f64) -> bool {
    let v = t0[i];
    let (a0, b0) = (sub(t0[(i + 1) % 3], v), sub(t0[(i + 2) % 3], v));
    let (a1, b1) = (sub(t1[(j + 1) % 3], v), sub(t1[(j + 2) % 3], v));
    let n = unit(cross(a0, b0));
    if n == [0.0; 3] || dot(n, a1).abs() > eps || dot(n, b1).abs() > eps {
        return false;
    }
    let e1 = unit(a0);
    let e2 = cross(n, e1);
    let flat = |x: Vec3| {
        let (p, q) = (dot(x, e1), dot(x, e2));
        let l = (p * p + q * q).sqrt();
        if l > 0.0 {
            [p / l, q / l]
        } else {
            [0.0, 0.0]
        }
    };
    let cross2 = |u: [f64; 2], w: [f64; 2]| u[0] * w[1] - u[1] * w[0];
    let cone = |u: [f64; 2], w: [f64; 2]| if cross2(u, w) < 0.0 { (w, u) } else { (u, w) };
    let (u0, w0) = cone(flat(a0), flat(b0));
    let (u1, w1) = cone(flat(a1), flat(b1));
    const ANGLE: f64 = 1e-9;
    let inside =
        |d: [f64; 2], u: [f64; 2], w: [f64; 2]| cross2(u, d) > ANGLE && cross2(d, w) > ANGLE;
    let same =
        |p: [f64; 2], q: [f64; 2]| cross2(p, q).abs() <= ANGLE && p[0] * q[0] + p[1] * q[1] > 0.0;
    inside(u1, u0, w0)
        || inside(w1, u0, w0)
        || inside(u0, u1, w1)
        || inside(w0, u1, w1)
        || (same(u0, u1) && same(w0, w1))
}

/// Whether two triangles sharing no vertex come closer than `eps` (and are not known to
/// intersect: the exact test is done apart).
fn closer_than(t0: &[Vec3; 3], t1: &[Vec3; 3], eps: f64) -> bool {
    if eps <= 0.0 {
        return false;
    }
    // Plane rejection: all corners of one triangle farther than eps on one side of the other.
    let beyond = |s: &[Vec3; 3], t: &[Vec3; 3]| {
        let n = unit(cross(sub(s[1], s[0]), sub(s[2], s[0])));
        if n == [0.0; 3] {
            return false;
        }
        let h = t.map(|p| dot(n, sub(p, s[0])));
        h.iter().all(|&x| x > eps) || h.iter().all(|&x| x < -eps)
    };
    if beyond(t0, t1) || beyond(t1, t0) {
        return false;
    }
    let eps2 = eps * eps;
    let near = |p: Vec3, t: &[Vec3; 3]| {
        let q = closest_point_on_triangle(p, t);
        let d = sub(q, p);
        dot(d, d) < eps2
    };
    if t0.iter().any(|&p| near(p, t1)) || t1.iter().any(|&p| near(p, t0)) {
        return true;
    }
    for a in 0..3 {
        for b in 0..3 {
            let d2 = segment_distance_squared(t0[a], t0[(a + 1) % 3], t1[b], t1[(b + 1) % 3]);
            if d2 < eps2 {
                return true;
            }
        }
    }
    false
}

/// Squared distance between the closed segments `[p0, p1]` and `[q0, q1]`.
fn segment_distance_squared(p0: Vec3, p1: Vec3, q0: Vec3, q1: Vec3) -> f64 {
    let d1 = sub(p1, p0);
    let d2 = sub(q1, q0);
    let r = sub(p0, q0);
    let (a, e, f) = (dot(d1, d1), dot(d2, d2), dot(d2, r));
    let (s, t);
    if a <= f64::MIN_POSITIVE && e <= f64::MIN_POSITIVE {
        return dot(r, r);
    }
    if a <= f64::MIN_POSITIVE {
        s = 0.0;
        t = (f / e).clamp(0.0, 1.0);
    } else {
        let c = dot(d1, r);
        if e <= f64::MIN_POSITIVE {
            t = 0.0;
            s = (-c / a).clamp(0.0, 1.0);
        } else {
            let b = dot(d1, d2);
            let denom = a * e - b * b;
            let mut s0 = if denom > 0.0 {
                ((b * f - c * e) / denom).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let mut t0 = (b * s0 + f) / e;
            if t0 < 0.0 {
                t0 = 0.0;
                s0 = (-c / a).clamp(0.0, 1.0);
            } else if t0 > 1.0 {
                t0 = 1.0;
                s0 = ((b - c) / a).clamp(0.0, 1.0);
            }
            s = s0;
            t = t0;
        }
    }
    let cp = add(p0, scale(d1, s));
    let cq = add(q0, scale(d2, t));
    let d = sub(cp, cq);
    dot(d, d)
}

/// The pairs of faces of `mesh` that [`remove_self_intersections`] with `options` would find
/// (under [`Detection::Strict`], the crossings of the exact check and the contacts): every
/// pair `[i, j]`, `i < j`, sorted. Only the detection: nothing is checked or removed.
pub fn detected_pairs(mesh: &SurfaceMesh, options: &IntersectionRemovalOptions) -> Vec<[u32; 2]> {
    detect_all(&mesh.positions, &mesh.faces, Detector::of(options))
}

/// Every intersecting pair `[i, j]`, `i < j`, sorted.
fn detect_all(positions: &[Vec3], faces: &[[u32; 3]], detector: Detector) -> Vec<[u32; 2]> {
    let (boxes, search) = detector.boxes(positions, faces);
    let bvh = Bvh::build(&search);
    bvh.self_overlaps(|i, j| {
        pair_intersects(positions, faces, &boxes, i, j, detector).then_some([i, j])
    })
}

/// Intersecting pairs with at least one face marked in `changed`, sorted.
fn local_pairs(
    positions: &[Vec3],
    faces: &[[u32; 3]],
    changed: &[bool],
    detector: Detector,
) -> Vec<[u32; 2]> {
    let list: Vec<u32> = (0..faces.len() as u32)
        .filter(|&f| changed[f as usize])
        .collect();
    if list.is_empty() {
        return Vec::new();
    }
    let (boxes, search) = detector.boxes(positions, faces);
    let bvh = Bvh::build(&search);
    let mut out: Vec<[u32; 2]> = list
        .par_iter()
        .flat_map_iter(|&c| {
            let mut found = Vec::new();
            bvh.for_each_in_box(&search[c as usize], |g| {
                if g == c || (changed[g as usize] && g < c) {
                    return;
                }
                let (i, j) = if c < g { (c, g) } else { (g, c) };
                if pair_intersects(positions, faces, &boxes, i, j, detector) {
                    found.push([i, j]);
                }
            });
            found
        })
        .collect();
    out.sort_unstable();
    out.dedup();
    out
}

/// Per-pair bookkeeping of the separation.
struct Separation {
    moved: u32,
    other: u32,
    nested: bool,
    rounds: u32,
    vertices: BTreeSet<u32>,
}

/// The working mesh: vertex ids are stable during the rounds (new vertices are appended), face
/// ids change when regions are removed.
struct State {
    positions: Vec<Vec3>,
    faces: Vec<[u32; 3]>,
    markers: Vec<i32>,
    /// Input face id of every face, [`NONE`] for patch faces.
    origin: Vec<u32>,
    /// Input component of every vertex ([`NONE`] for vertices no face used).
    vertex_comp: Vec<u32>,
    /// Ring size last used for a region containing the vertex (0: never).
    ring: Vec<u32>,
    /// +1 for components oriented outward, −1 for inward ones.
    comp_sign: Vec<f64>,
    /// Reference point of the component volumes (the centre of the input's bounding box).
    volume_centre: Vec3,
    /// Boundary edges of the input (its own holes are not filled).
    input_boundary: HashSet<u64>,
    /// Vertices on the input's boundary: regions do not grow over them.
    boundary_vertex: Vec<bool>,
    /// Whether each input component is closed.
    comp_closed: Vec<bool>,
    /// Faces each component may still lose (budget of `max_removed_fraction`).
    comp_budget: Vec<f64>,
    /// Position of a vertex before its first separation move.
    first_position: HashMap<u32, Vec3>,
    /// Faces whose region was too large to remove: their pairs are left.
    given_up: Vec<bool>,
    blocked_pair: BTreeMap<(u32, u32), UnresolvedReason>,
    separations: BTreeMap<(u32, u32), Separation>,
    /// Faces next to holes that could not be filled: removed with a larger ring next round.
    pending: Vec<u32>,
}

impl State {
    fn new(
        mesh: &SurfaceMesh,
        face_component: &[u32],
        n_components: usize,
        max_removed_fraction: f64,
    ) -> State {
        let nv = mesh.positions.len();
        let mut vertex_comp = vec![NONE; nv];
        for (f, face) in mesh.faces.iter().enumerate() {
            for &v in face {
                vertex_comp[v as usize] = face_component[f];
            }
        }
        let mut volume = vec![0.0; n_components];
        let volume_centre = mesh.bounding_box_centre();
        for (f, &[a, b, c]) in mesh.faces.iter().enumerate() {
            let (pa, pb, pc) = (
                mesh.positions[a as usize],
                mesh.positions[b as usize],
                mesh.positions[c as usize],
            );
            volume[face_component[f] as usize] += signed_volume_about(volume_centre, pa, pb, pc);
        }
        let comp_sign = volume
            .iter()
            .map(|&v| if v < 0.0 { -1.0 } else { 1.0 })
            .collect();
        let edges = crate::mesh::EdgeTable::of(mesh);
        let input_boundary = (0..edges.n_edges())
            .filter(|&e| edges.is_boundary(e))
            .map(|e| edge_key(edges.edges[e][0], edges.edges[e][1]))
            .collect();
        let mut boundary_vertex = vec![false; nv];
        let mut comp_closed = vec![true; n_components];
        for e in 0..edges.n_edges() {
            if edges.is_boundary(e) {
                let [a, b] = edges.edges[e];
                boundary_vertex[a as usize] = true;
                boundary_vertex[b as usize] = true;
                comp_closed[vertex_comp[a as usize] as usize] = false;
            }
        }
        let mut comp_budget = vec![0.0; n_components];
        for &c in face_component {
            comp_budget[c as usize] += max_removed_fraction;
        }
        State {
            positions: mesh.positions.clone(),
            faces: mesh.faces.clone(),
            markers: mesh.markers.clone(),
            origin: (0..mesh.faces.len() as u32).collect(),
            vertex_comp,
            ring: vec![0; nv],
            comp_sign,
            volume_centre,
            input_boundary,
            boundary_vertex,
            comp_closed,
            comp_budget,
            first_position: HashMap::new(),
            given_up: vec![false; mesh.faces.len()],
            blocked_pair: BTreeMap::new(),
            separations: BTreeMap::new(),
            pending: Vec::new(),
        }
    }

    #[inline]
    fn face_comp(&self, f: u32) -> u32 {
        self.vertex_comp[self.faces[f as usize][0] as usize]
    }

    /// Rounds until no pair is left (or none can be acted on); returns the pairs of the final
    /// state, from a full check.
    fn run(
        &mut self,
        mut pairs: Vec<[u32; 2]>,
        options: &IntersectionRemovalOptions,
        report: &mut IntersectionRemovalReport,
    ) -> Result<Vec<[u32; 2]>> {
        // `pairs` come from a full check of the current state.
        let mut verified = true;
        loop {
            if pairs.is_empty() && self.pending.is_empty() {
                if verified {
                    break;
                }
                pairs = detect_all(&self.positions, &self.faces, Detector::of(options));
                report.full_checks += 1;
                verified = true;
                if pairs.is_empty() {
                    break;
                }
            }
            if report.rounds >= options.max_rounds {
                break;
            }
            let mut intra: Vec<[u32; 2]> = Vec::new();
            let mut postponed = false;
            let mut inter: BTreeMap<(u32, u32), Vec<[u32; 2]>> = BTreeMap::new();
            // Components with self-intersections: being repaired, or left (given up).
            let mut repairing: BTreeSet<u32> = BTreeSet::new();
            let mut tangled: BTreeSet<u32> = BTreeSet::new();
            for &p in &pairs {
                let (ca, cb) = (self.face_comp(p[0]), self.face_comp(p[1]));
                if ca == cb {
                    if self.given_up[p[0] as usize] || self.given_up[p[1] as usize] {
                        tangled.insert(ca);
                    } else {
                        repairing.insert(ca);
                    }
                }
            }
            for &f in &self.pending {
                repairing.insert(self.face_comp(f));
            }
            for &p in &pairs {
                let (ca, cb) = (self.face_comp(p[0]), self.face_comp(p[1]));
                if ca == cb {
                    if !(self.given_up[p[0] as usize] || self.given_up[p[1] as usize]) {
                        intra.push(p);
                    }
                } else if tangled.contains(&ca)
                    || tangled.contains(&cb)
                    || !self.comp_closed[ca as usize]
                    || !self.comp_closed[cb as usize]
                {
                    // Inside and outside of a self-intersecting or open surface are undefined.
                } else if repairing.contains(&ca) || repairing.contains(&cb) {
                    // Separate once both surfaces are free of self-intersections (their
                    // inside and outside are only meaningful then); the pair carries over.
                    postponed = true;
                } else if options.contacts == ComponentContacts::Separate {
                    let key = (ca.min(cb), ca.max(cb));
                    if !self.blocked_pair.contains_key(&key) {
                        inter.entry(key).or_default().push(p);
                    }
                }
            }
            if intra.is_empty() && inter.is_empty() && self.pending.is_empty() {
                debug_assert!(!postponed);
                break;
            }
            report.rounds += 1;
            let vf = VertexFaces::build(self.positions.len(), &self.faces);
            let moved = if inter.is_empty() {
                Vec::new()
            } else {
                self.separate(&inter, &vf, options)
            };
            let n_faces_before = self.faces.len();
            let (face_map, first_patch_face) = if intra.is_empty() && self.pending.is_empty() {
                ((0..n_faces_before as u32).collect(), n_faces_before)
            } else {
                self.retriangulate(&intra, &vf, options, report)?
            };
            let mut changed = vec![false; self.faces.len()];
            for c in changed.iter_mut().skip(first_patch_face) {
                *c = true;
            }
            for &v in &moved {
                for &f in vf.of(v as usize) {
                    let g = face_map[f as usize];
                    if g != NONE {
                        changed[g as usize] = true;
                    }
                }
            }
            let mut next: Vec<[u32; 2]> = pairs
                .iter()
                .filter_map(|p| {
                    let (a, b) = (face_map[p[0] as usize], face_map[p[1] as usize]);
                    (a != NONE && b != NONE && !changed[a as usize] && !changed[b as usize])
                        .then_some([a.min(b), a.max(b)])
                })
                .collect();
            next.extend(local_pairs(
                &self.positions,
                &self.faces,
                &changed,
                Detector::of(options),
            ));
            next.sort_unstable();
            next.dedup();
            pairs = next;
            verified = false;
        }
        if !verified {
            pairs = detect_all(&self.positions, &self.faces, Detector::of(options));
            report.full_checks += 1;
        }
        Ok(pairs)
    }

    /// Signed volume of every input component at the current positions.
    fn comp_volumes(&self) -> Vec<f64> {
        let mut volume = vec![0.0; self.comp_sign.len()];
        for (f, &face) in self.faces.iter().enumerate() {
            let [pa, pb, pc] = corners(&self.positions, face);
            volume[self.face_comp(f as u32) as usize] +=
                signed_volume_about(self.volume_centre, pa, pb, pc);
        }
        volume
    }

    /// Diagonal of the bounding box of component `c`'s vertices.
    fn comp_diagonal(&self, c: u32) -> f64 {
        let mut b = Aabb::EMPTY;
        for (v, &p) in self.positions.iter().enumerate() {
            if self.vertex_comp[v] == c {
                b.grow(p);
            }
        }
        if b.is_empty() {
            0.0
        } else {
            dist(b.min, b.max)
        }
    }

    /// Outward unit normal at `v` (area-weighted), zero when undefined.
    fn vertex_normal(&self, vf: &VertexFaces, v: u32) -> Vec3 {
        let mut n = [0.0; 3];
        for &f in vf.of(v as usize) {
            let [a, b, c] = corners(&self.positions, self.faces[f as usize]);
            n = add(n, cross(sub(b, a), sub(c, a)));
        }
        let l = norm(n);
        let s = self.comp_sign[self.vertex_comp[v as usize] as usize];
        if l > 0.0 {
            scale(n, s / l)
        } else {
            [0.0; 3]
        }
    }

    /// Mean length of the edges at `v`.
    fn mean_edge_length(&self, vf: &VertexFaces, v: u32) -> f64 {
        let (mut sum, mut n) = (0.0, 0usize);
        let p = self.positions[v as usize];
        for &f in vf.of(v as usize) {
            for &w in &self.faces[f as usize] {
                if w != v {
                    sum += dist(p, self.positions[w as usize]);
                    n += 1;
                }
            }
        }
        if n == 0 {
            0.0
        } else {
            sum / n as f64
        }
    }

    /// The vertices of `faces` and `rings` vertex rings around them, ascending.
    fn vertex_rings(&self, vf: &VertexFaces, faces: &BTreeSet<u32>, rings: usize) -> Vec<u32> {
        let mut seen: BTreeSet<u32> = faces.iter().flat_map(|&f| self.faces[f as usize]).collect();
        let mut front: Vec<u32> = seen.iter().copied().collect();
        for _ in 0..rings {
            let mut next = Vec::new();
            for &v in &front {
                for &f in vf.of(v as usize) {
                    for &w in &self.faces[f as usize] {
                        if seen.insert(w) {
                            next.push(w);
                        }
                    }
                }
            }
            front = next;
        }
        seen.into_iter().collect()
    }

    /// The vertices of `faces` with `rings` rings around them, plus every vertex connected to
    /// them through vertices of the same component lying on the wrong side of `query` (closer
    /// than `gap` local edge lengths on the side `sigma`, or beyond it), ascending.
    fn wrong_side_region(
        &self,
        vf: &VertexFaces,
        query: &CompQuery,
        faces: &BTreeSet<u32>,
        rings: usize,
        sigma: f64,
        gap: f64,
    ) -> Vec<u32> {
        let mut region: BTreeSet<u32> = self.vertex_rings(vf, faces, rings).into_iter().collect();
        let mut stack: Vec<u32> = region.iter().copied().collect();
        let mut rejected: HashSet<u32> = HashSet::new();
        while let Some(v) = stack.pop() {
            for &f in vf.of(v as usize) {
                for &w in &self.faces[f as usize] {
                    if region.contains(&w) || rejected.contains(&w) {
                        continue;
                    }
                    let g = gap * self.mean_edge_length(vf, w);
                    if sigma * query.signed_distance(self, vf, self.positions[w as usize]) < g {
                        region.insert(w);
                        stack.push(w);
                    } else {
                        rejected.insert(w);
                    }
                }
            }
        }
        region.into_iter().collect()
    }

    /// Move vertices apart for every touching or crossing component pair; returns the moved
    /// vertices, ascending.
    fn separate(
        &mut self,
        groups: &BTreeMap<(u32, u32), Vec<[u32; 2]>>,
        vf: &VertexFaces,
        options: &IntersectionRemovalOptions,
    ) -> Vec<u32> {
        let volume = self.comp_volumes();
        let mut moved_all: BTreeSet<u32> = BTreeSet::new();
        for (&key, pairs) in groups {
            let (ca, cb) = key;
            let (m, o) = if volume[cb as usize].abs() < volume[ca as usize].abs() {
                (cb, ca)
            } else {
                (ca, cb)
            };
            let other = CompQuery::build(self, o);
            if !self.separations.contains_key(&key) {
                let verts: Vec<u32> = (0..self.positions.len() as u32)
                    .filter(|&v| self.vertex_comp[v as usize] == m && !vf.of(v as usize).is_empty())
                    .collect();
                let inside: usize = verts
                    .par_iter()
                    .map(|&v| {
                        (other.signed_distance(self, vf, self.positions[v as usize]) < 0.0) as usize
                    })
                    .sum();
                self.separations.insert(
                    key,
                    Separation {
                        moved: m,
                        other: o,
                        nested: 2 * inside > verts.len(),
                        rounds: 0,
                        vertices: BTreeSet::new(),
                    },
                );
            }
            let (nested, escalation) = {
                let s = &self.separations[&key];
                (s.nested, s.rounds)
            };
            let gap = options.gap * 1.5f64.powi(escalation as i32);
            let faces_of = |c: u32| -> BTreeSet<u32> {
                pairs
                    .iter()
                    .flatten()
                    .copied()
                    .filter(|&f| self.face_comp(f) == c)
                    .collect()
            };
            let mover_faces = faces_of(m);
            let other_faces = faces_of(o);
            // No vertex travels more than half its component's size in one round.
            let mover_travel = 0.5 * self.comp_diagonal(m);
            let other_travel = 0.5 * self.comp_diagonal(o);
            // The mover shrinks (inward normals) until it is on its side of the other.
            let sigma = if nested { -1.0 } else { 1.0 };
            let candidates = self.wrong_side_region(
                vf,
                &other,
                &mover_faces,
                options.initial_ring + escalation as usize,
                sigma,
                gap,
            );
            let targets: Vec<Option<Vec3>> = candidates
                .par_iter()
                .map(|&v| {
                    let dir = scale(self.vertex_normal(vf, v), -1.0);
                    let g = gap * self.mean_edge_length(vf, v);
                    let goal = Goal {
                        sigma,
                        gap: g,
                        max_travel: mover_travel,
                    };
                    trace(self, vf, &other, v, dir, goal)
                })
                .collect();
            let mut moved_here = self.apply(&candidates, &targets);
            if escalation >= 1 {
                // The other's vertices of the pair leave the mover too.
                let mover = CompQuery::build(self, m);
                let candidates = self.wrong_side_region(
                    vf,
                    &mover,
                    &other_faces,
                    options.initial_ring,
                    1.0,
                    gap,
                );
                let sign = if nested { 1.0 } else { -1.0 };
                let targets: Vec<Option<Vec3>> = candidates
                    .par_iter()
                    .map(|&v| {
                        let dir = scale(self.vertex_normal(vf, v), sign);
                        let g = gap * self.mean_edge_length(vf, v);
                        let goal = Goal {
                            sigma: 1.0,
                            gap: g,
                            max_travel: other_travel,
                        };
                        trace(self, vf, &mover, v, dir, goal)
                    })
                    .collect();
                moved_here.extend(self.apply(&candidates, &targets));
            }
            let s = self.separations.get_mut(&key).expect("inserted above");
            s.rounds += 1;
            s.vertices.extend(moved_here.iter().copied());
            if s.rounds >= MAX_SEPARATION_ROUNDS {
                self.blocked_pair
                    .insert(key, UnresolvedReason::SeparationFailed);
            }
            moved_all.extend(moved_here);
        }
        moved_all.into_iter().collect()
    }

    /// Move `vertices[i]` to `targets[i]` where given; returns the moved vertices.
    fn apply(&mut self, vertices: &[u32], targets: &[Option<Vec3>]) -> Vec<u32> {
        let mut moved = Vec::new();
        for (&v, t) in vertices.iter().zip(targets) {
            if let Some(p) = *t {
                self.first_position
                    .entry(v)
                    .or_insert(self.positions[v as usize]);
                self.positions[v as usize] = p;
                moved.push(v);
            }
        }
        moved
    }

    /// Grow a region of faces to remove until removing it creates no pinched vertex (a vertex
    /// whose remaining faces form more fans than before) and cuts off no island (an
    /// edge-connected piece of remaining faces smaller than the largest one left of the same
    /// piece, and at most a quarter of it). With `bridge_handles`, an island that an annulus
    /// region will keep attached through its strip is not one ([`State::bridged_islands`]).
    fn clean_region(&self, removed: &mut [bool], vf: &VertexFaces, bridge_handles: bool) {
        let nf = self.faces.len();
        let fans = |v: u32, keep: &dyn Fn(u32) -> bool| -> usize {
            let around: Vec<u32> = vf
                .of(v as usize)
                .iter()
                .copied()
                .filter(|&f| keep(f))
                .collect();
            let mut parent: Vec<usize> = (0..around.len()).collect();
            fn root(p: &mut [usize], mut x: usize) -> usize {
                while p[x] != x {
                    p[x] = p[p[x]];
                    x = p[x];
                }
                x
            }
            for a in 0..around.len() {
                for b in a + 1..around.len() {
                    let (fa, fb) = (
                        self.faces[around[a] as usize],
                        self.faces[around[b] as usize],
                    );
                    if fa.iter().any(|&w| w != v && fb.contains(&w)) {
                        let (ra, rb) = (root(&mut parent, a), root(&mut parent, b));
                        parent[ra.max(rb)] = ra.min(rb);
                    }
                }
            }
            (0..around.len())
                .filter(|&a| root(&mut parent, a) == a)
                .count()
        };
        let pieces_before = edge_pieces(&self.faces, &vec![true; nf]);
        loop {
            let mut grew = false;
            // Pinches at the rim.
            let mut rim: BTreeSet<u32> = BTreeSet::new();
            for (f, &r) in removed.iter().enumerate() {
                if r {
                    rim.extend(self.faces[f]);
                }
            }
            for &v in &rim {
                let kept = |f: u32| !removed[f as usize];
                let n_kept = fans(v, &kept);
                if n_kept > 1 && n_kept > fans(v, &|_| true) {
                    for &f in vf.of(v as usize) {
                        if !removed[f as usize] {
                            removed[f as usize] = true;
                            grew = true;
                        }
                    }
                }
            }
            // Islands.
            let keep: Vec<bool> = removed.iter().map(|&r| !r).collect();
            let pieces = edge_pieces(&self.faces, &keep);
            let mut size: HashMap<u32, usize> = HashMap::new();
            for f in 0..nf {
                if keep[f] {
                    *size.entry(pieces[f]).or_default() += 1;
                }
            }
            let mut largest: BTreeMap<u32, (usize, u32)> = BTreeMap::new();
            for f in 0..nf {
                if keep[f] {
                    let s = (size[&pieces[f]], pieces[f]);
                    let e = largest.entry(pieces_before[f]).or_insert(s);
                    if s.0 > e.0 || (s.0 == e.0 && s.1 < e.1) {
                        *e = s;
                    }
                }
            }
            // (only kept faces have an entry in `largest`)
            let island = |f: usize| {
                keep[f] && {
                    let (big, id) = largest[&pieces_before[f]];
                    pieces[f] != id && 4 * size[&pieces[f]] <= big
                }
            };
            // (an island that a bridged annulus will keep attached stays)
            let attached = if bridge_handles && (0..nf).any(island) {
                self.bridged_islands(removed, &pieces)
            } else {
                BTreeSet::new()
            };
            for f in 0..nf {
                if island(f) && !attached.contains(&pieces[f]) {
                    removed[f] = true;
                    grew = true;
                }
            }
            if !grew {
                break;
            }
        }
    }

    /// The kept pieces (ids of `pieces`, the edge-connected pieces of the faces not `removed`)
    /// that touch exactly one removed region, an annulus ([`annulus_rims`]) with one rim loop
    /// in the piece and the other outside it: the strip that refills the annulus keeps the
    /// piece attached, as it was (the tip of a thin tube beyond a crossing), where the hole
    /// filling would cut it off.
    fn bridged_islands(&self, removed: &[bool], pieces: &[u32]) -> BTreeSet<u32> {
        let regions = vertex_pieces(&self.faces, removed, self.positions.len());
        let mut by_region: BTreeMap<u32, Vec<u32>> = BTreeMap::new();
        for (f, &r) in regions.iter().enumerate() {
            if r != NONE {
                by_region.entry(r).or_default().push(f as u32);
            }
        }
        // the region of every vertex of a removed face, and the kept pieces at every vertex
        let mut region_at: HashMap<u32, u32> = HashMap::new();
        for (f, &r) in regions.iter().enumerate() {
            if r != NONE {
                for &v in &self.faces[f] {
                    region_at.insert(v, r);
                }
            }
        }
        let mut touches: BTreeMap<u32, BTreeSet<u32>> = BTreeMap::new();
        let mut piece_at: HashMap<u32, BTreeSet<u32>> = HashMap::new();
        for (f, &p) in pieces.iter().enumerate() {
            if p == NONE {
                continue;
            }
            for &v in &self.faces[f] {
                if let Some(&r) = region_at.get(&v) {
                    touches.entry(p).or_default().insert(r);
                    piece_at.entry(v).or_default().insert(p);
                }
            }
        }
        let mut out = BTreeSet::new();
        for (p, rs) in touches {
            let &[r] = rs.iter().copied().collect::<Vec<u32>>().as_slice() else {
                continue;
            };
            let Some([a, b]) = annulus_rims(&self.faces, &by_region[&r], &self.input_boundary)
            else {
                continue;
            };
            let inside = |lp: &[u32]| {
                lp.iter().all(|v| {
                    piece_at
                        .get(v)
                        .is_some_and(|s| s.len() == 1 && s.contains(&p))
                })
            };
            let outside = |lp: &[u32]| {
                lp.iter()
                    .all(|v| piece_at.get(v).is_some_and(|s| !s.contains(&p)))
            };
            if (inside(&a) && outside(&b)) || (inside(&b) && outside(&a)) {
                out.insert(p);
            }
        }
        out
    }

    /// Remove the intersecting faces of `intra` (and the pending faces) with their rings and
    /// fill the holes. Returns the map from old to new face ids ([`NONE`] for removed faces) and
    /// the id of the first patch face.
    fn retriangulate(
        &mut self,
        intra: &[[u32; 2]],
        vf: &VertexFaces,
        options: &IntersectionRemovalOptions,
        report: &mut IntersectionRemovalReport,
    ) -> Result<(Vec<u32>, usize)> {
        let nf = self.faces.len();
        let max_ring = options.max_ring;
        let seed_ring = |f: u32| -> usize {
            let r = self.faces[f as usize]
                .iter()
                .map(|&v| self.ring[v as usize])
                .max()
                .unwrap_or(0) as usize;
            if r == 0 {
                options.initial_ring
            } else {
                (r + 1).clamp(options.initial_ring, max_ring)
            }
        };
        // Multi-source ring growth: each face keeps the largest remaining budget reaching it.
        let mut budget: Vec<i64> = vec![-1; nf];
        let mut source_ring: Vec<u32> = vec![0; nf];
        let mut buckets: Vec<Vec<u32>> = vec![Vec::new(); max_ring + 1];
        let mut seeds: Vec<u32> = intra.iter().flatten().copied().collect();
        seeds.append(&mut self.pending);
        seeds.sort_unstable();
        seeds.dedup();
        for &s in &seeds {
            let k = seed_ring(s);
            if k as i64 > budget[s as usize] {
                budget[s as usize] = k as i64;
                source_ring[s as usize] = k as u32;
                buckets[k].push(s);
            }
        }
        for b in (1..=max_ring).rev() {
            let list = std::mem::take(&mut buckets[b]);
            for f in list {
                if budget[f as usize] != b as i64 {
                    continue;
                }
                for &v in &self.faces[f as usize] {
                    if self
                        .boundary_vertex
                        .get(v as usize)
                        .copied()
                        .unwrap_or(false)
                    {
                        continue;
                    }
                    for &g in vf.of(v as usize) {
                        if budget[g as usize] < b as i64 - 1 {
                            budget[g as usize] = b as i64 - 1;
                            source_ring[g as usize] = source_ring[f as usize];
                            buckets[b - 1].push(g);
                        }
                    }
                }
            }
        }
        // The region, made removable (no new pinched vertex, no cut-off islands). A connected
        // region too large for its component falls back to its intersecting faces alone; when
        // that is still too large it is left and its intersecting faces are given up.
        let mut removed: Vec<bool> = (0..nf).map(|f| budget[f] >= 0).collect();
        self.clean_region(&mut removed, vf, options.bridge_handles);
        let mut comp_faces = vec![0usize; self.comp_sign.len()];
        for f in 0..nf as u32 {
            comp_faces[self.face_comp(f) as usize] += 1;
        }
        let seed_set: HashSet<u32> = seeds.iter().copied().collect();
        for attempt in 0..2 {
            let regions = vertex_pieces(&self.faces, &removed, self.positions.len());
            let mut size: BTreeMap<u32, usize> = BTreeMap::new();
            for f in 0..nf {
                if removed[f] {
                    *size.entry(regions[f]).or_default() += 1;
                }
            }
            let large: BTreeSet<u32> = size
                .iter()
                .filter(|&(&r, &n)| {
                    n as f64
                        > options.max_region_fraction
                            * comp_faces[self.face_comp(r) as usize] as f64
                })
                .map(|(&r, _)| r)
                .collect();
            if large.is_empty() {
                break;
            }
            for f in 0..nf {
                if removed[f] && large.contains(&regions[f]) {
                    let seed = seed_set.contains(&(f as u32));
                    removed[f] = attempt == 0 && seed;
                    if attempt == 1 && seed {
                        self.given_up[f] = true;
                    }
                }
            }
            if attempt == 0 {
                self.clean_region(&mut removed, vf, options.bridge_handles);
            }
        }
        // The budget over all rounds, region by region in order.
        let regions = vertex_pieces(&self.faces, &removed, self.positions.len());
        let mut size: BTreeMap<u32, usize> = BTreeMap::new();
        for f in 0..nf {
            if removed[f] {
                *size.entry(regions[f]).or_default() += 1;
            }
        }
        let mut refused: BTreeSet<u32> = BTreeSet::new();
        for (&r, &n) in &size {
            let c = self.face_comp(r) as usize;
            if n as f64 <= self.comp_budget[c] {
                self.comp_budget[c] -= n as f64;
            } else {
                refused.insert(r);
            }
        }
        if !refused.is_empty() {
            for f in 0..nf {
                if removed[f] && refused.contains(&regions[f]) {
                    removed[f] = false;
                    if seed_set.contains(&(f as u32)) {
                        self.given_up[f] = true;
                    }
                }
            }
        }
        if !removed.iter().any(|&r| r) {
            return Ok(((0..nf as u32).collect(), nf));
        }
        for f in 0..nf {
            if removed[f] {
                let k = source_ring[f];
                report.max_ring_used = report.max_ring_used.max(k as usize);
                for &v in &self.faces[f] {
                    self.ring[v as usize] = self.ring[v as usize].max(k);
                }
            }
        }
        let mut face_map = vec![NONE; nf];
        let mut kept = SurfaceMesh {
            positions: std::mem::take(&mut self.positions),
            faces: Vec::with_capacity(nf),
            markers: Vec::with_capacity(nf),
            marker_table: Default::default(),
        };
        let mut origin = Vec::with_capacity(nf);
        for f in 0..nf {
            if !removed[f] {
                face_map[f] = kept.faces.len() as u32;
                kept.faces.push(self.faces[f]);
                kept.markers.push(self.markers[f]);
                origin.push(self.origin[f]);
            }
        }
        if options.bridge_handles {
            // (`regions` still holds: the budget only took whole regions out)
            let strips = annulus_strips(
                &self.faces,
                &self.markers,
                &removed,
                &regions,
                &self.input_boundary,
                &kept.positions,
            );
            report.regions_retriangulated += strips.len();
            for strip in strips {
                for (f, m) in strip {
                    kept.faces.push(f);
                    kept.markers.push(m);
                    origin.push(NONE);
                }
            }
        }
        let n_kept = kept.faces.len();
        let (filled, fill_report) = fill_holes(&kept, &options.fill)?;
        // Patches are the edge-connected groups of new faces; those closing a hole of the input
        // itself are dropped (the input's own boundary stays open).
        let new_faces = &filled.faces[n_kept..];
        let mut group: Vec<u32> = (0..new_faces.len() as u32).collect();
        fn find(g: &mut [u32], mut x: u32) -> u32 {
            while g[x as usize] != x {
                g[x as usize] = g[g[x as usize] as usize];
                x = g[x as usize];
            }
            x
        }
        let mut by_edge: HashMap<u64, u32> = HashMap::new();
        for (i, f) in new_faces.iter().enumerate() {
            for k in 0..3 {
                let e = edge_key(f[k], f[(k + 1) % 3]);
                if let Some(&j) = by_edge.get(&e) {
                    let (ri, rj) = (find(&mut group, i as u32), find(&mut group, j));
                    if ri != rj {
                        group[ri.max(rj) as usize] = ri.min(rj);
                    }
                } else {
                    by_edge.insert(e, i as u32);
                }
            }
        }
        let mut drop_group: BTreeSet<u32> = BTreeSet::new();
        let mut groups: BTreeSet<u32> = BTreeSet::new();
        for (i, f) in new_faces.iter().enumerate() {
            let r = find(&mut group, i as u32);
            groups.insert(r);
            if (0..3).any(|k| {
                self.input_boundary
                    .contains(&edge_key(f[k], f[(k + 1) % 3]))
            }) {
                drop_group.insert(r);
            }
        }
        report.regions_retriangulated += groups.len() - drop_group.len();
        // Holes left open: their rim faces are removed with a larger ring next round.
        let mut open_rim: BTreeSet<u32> = BTreeSet::new();
        for hole in &fill_report.holes_skipped {
            let n = hole.vertices.len();
            let own = (0..n).all(|i| {
                self.input_boundary
                    .contains(&edge_key(hole.vertices[i], hole.vertices[(i + 1) % n]))
            });
            if !own {
                open_rim.extend(hole.vertices.iter().copied());
            }
        }
        let mut faces = kept.faces;
        let mut markers = kept.markers;
        for (i, f) in new_faces.iter().enumerate() {
            if !drop_group.contains(&find(&mut group, i as u32)) {
                faces.push(*f);
                markers.push(filled.markers[n_kept + i]);
                origin.push(NONE);
            }
        }
        let mut given_up = vec![false; faces.len()];
        for f in 0..nf {
            if face_map[f] != NONE {
                given_up[face_map[f] as usize] = self.given_up[f];
            }
        }
        self.given_up = given_up;
        self.positions = filled.positions;
        self.faces = faces;
        self.markers = markers;
        self.origin = origin;
        // New vertices take the component and ring of the rim (propagated through the patch).
        let nv = self.positions.len();
        self.vertex_comp.resize(nv, NONE);
        self.ring.resize(nv, 0);
        let mut changed = true;
        while changed {
            changed = false;
            for f in &self.faces[n_kept..] {
                let c = f
                    .iter()
                    .map(|&v| self.vertex_comp[v as usize])
                    .find(|&c| c != NONE);
                let r = f.iter().map(|&v| self.ring[v as usize]).max().unwrap_or(0);
                for &v in f {
                    if let Some(c) = c {
                        if self.vertex_comp[v as usize] == NONE {
                            self.vertex_comp[v as usize] = c;
                            changed = true;
                        }
                    }
                    if self.ring[v as usize] < r {
                        self.ring[v as usize] = r;
                        changed = true;
                    }
                }
            }
        }
        for &v in &open_rim {
            self.ring[v as usize] += 1;
            for &f in vf.of(v as usize) {
                let g = face_map[f as usize];
                if g != NONE {
                    self.pending.push(g);
                }
            }
        }
        self.pending.sort_unstable();
        self.pending.dedup();
        Ok((face_map, n_kept))
    }

    /// The output mesh: unused vertices removed (except those the input left unused), report
    /// figures filled in.
    fn finish(
        self,
        input: &SurfaceMesh,
        pairs: &[[u32; 2]],
        options: &IntersectionRemovalOptions,
        report: &mut IntersectionRemovalReport,
    ) -> SurfaceMesh {
        let n_in = input.positions.len();
        let mut used = vec![false; self.positions.len()];
        for f in &self.faces {
            for &v in f {
                used[v as usize] = true;
            }
        }
        let mut input_used = vec![false; n_in];
        for f in &input.faces {
            for &v in f {
                input_used[v as usize] = true;
            }
        }
        let mut new_id = vec![NONE; self.positions.len()];
        let mut positions = Vec::with_capacity(self.positions.len());
        for v in 0..self.positions.len() {
            if used[v] || (v < n_in && !input_used[v]) {
                new_id[v] = positions.len() as u32;
                positions.push(self.positions[v]);
            }
        }
        report.vertices_removed = (0..n_in).filter(|&v| new_id[v] == NONE).count();
        report.vertices_added = (n_in..self.positions.len())
            .filter(|&v| new_id[v] != NONE)
            .count();
        report.vertices_moved = 0;
        report.max_displacement = 0.0;
        for (v, &p) in input.positions.iter().enumerate() {
            if new_id[v] != NONE && self.positions[v] != p {
                report.vertices_moved += 1;
                report.max_displacement = report.max_displacement.max(dist(self.positions[v], p));
            }
        }
        report.separations = self
            .separations
            .values()
            .map(|s| {
                let kept: Vec<u32> = s
                    .vertices
                    .iter()
                    .copied()
                    .filter(|&v| new_id[v as usize] != NONE)
                    .collect();
                let max_displacement = kept
                    .iter()
                    .map(|&v| dist(self.positions[v as usize], self.first_position[&v]))
                    .fold(0.0, f64::max);
                ComponentSeparation {
                    moved: s.moved,
                    other: s.other,
                    nested: s.nested,
                    vertices_moved: kept.len(),
                    max_displacement,
                    rounds: s.rounds as usize,
                }
            })
            .collect();
        let kept_faces = self.origin.iter().filter(|&&o| o != NONE).count();
        report.faces_removed = input.faces.len() - kept_faces;
        report.faces_added = self.faces.len() - kept_faces;
        report.pairs_after = pairs.len();
        report.faces_after = count_faces(pairs);
        let tangled: BTreeSet<u32> = pairs
            .iter()
            .map(|p| (self.face_comp(p[0]), self.face_comp(p[1])))
            .filter(|(a, b)| a == b)
            .map(|(a, _)| a)
            .collect();
        report.unresolved = pairs
            .iter()
            .map(|&p| {
                let (ca, cb) = (self.face_comp(p[0]), self.face_comp(p[1]));
                let reason = if ca == cb {
                    if self.given_up[p[0] as usize] || self.given_up[p[1] as usize] {
                        UnresolvedReason::RegionTooLarge
                    } else {
                        UnresolvedReason::OutOfRounds
                    }
                } else if options.contacts == ComponentContacts::Keep {
                    UnresolvedReason::ContactsKept
                } else if tangled.contains(&ca) || tangled.contains(&cb) {
                    UnresolvedReason::ComponentSelfIntersecting
                } else if !self.comp_closed[ca as usize] || !self.comp_closed[cb as usize] {
                    UnresolvedReason::OpenComponent
                } else {
                    self.blocked_pair
                        .get(&(ca.min(cb), ca.max(cb)))
                        .copied()
                        .unwrap_or(UnresolvedReason::OutOfRounds)
                };
                Unresolved {
                    faces: p,
                    components: [ca, cb],
                    reason,
                }
            })
            .collect();
        let faces = self
            .faces
            .iter()
            .map(|f| {
                [
                    new_id[f[0] as usize],
                    new_id[f[1] as usize],
                    new_id[f[2] as usize],
                ]
            })
            .collect();
        SurfaceMesh {
            positions,
            faces,
            markers: self.markers,
            marker_table: input.marker_table.clone(),
        }
    }
}

/// Closest-point queries on one component, with the sign of the angle-weighted pseudo-normal.
struct CompQuery {
    comp: u32,
    /// Global face id of every item of `bvh`.
    faces: Vec<u32>,
    bvh: Bvh,
    /// Angle-weighted vertex normals (zero off the component), not oriented by `comp_sign`.
    vertex_normals: Vec<Vec3>,
}

impl CompQuery {
    fn build(state: &State, comp: u32) -> CompQuery {
        let faces: Vec<u32> = (0..state.faces.len() as u32)
            .filter(|&f| state.face_comp(f) == comp)
            .collect();
        let boxes: Vec<Aabb> = faces
            .iter()
            .map(|&f| Aabb::of_triangle(&corners(&state.positions, state.faces[f as usize])))
            .collect();
        let mut vertex_normals = vec![[0.0; 3]; state.positions.len()];
        for &f in &faces {
            let face = state.faces[f as usize];
            let t = corners(&state.positions, face);
            let n = unit(cross(sub(t[1], t[0]), sub(t[2], t[0])));
            for i in 0..3 {
                let u = sub(t[(i + 1) % 3], t[i]);
                let w = sub(t[(i + 2) % 3], t[i]);
                let angle = crate::algo::quality::angle_between(u, w);
                if angle.is_finite() {
                    let v = face[i] as usize;
                    vertex_normals[v] = add(vertex_normals[v], scale(n, angle));
                }
            }
        }
        CompQuery {
            comp,
            bvh: Bvh::build(&boxes),
            faces,
            vertex_normals,
        }
    }

    /// Signed distance of `x` to the component: negative inside (for its orientation).
    fn signed_distance(&self, state: &State, vf: &VertexFaces, x: Vec3) -> f64 {
        let tri = |k: u32| {
            corners(
                &state.positions,
                state.faces[self.faces[k as usize] as usize],
            )
        };
        let Some((k, d2)) = self.bvh.nearest(x, |k| {
            let q = closest_point_on_triangle(x, &tri(k));
            let d = sub(q, x);
            dot(d, d)
        }) else {
            return f64::INFINITY;
        };
        let f = self.faces[k as usize];
        let face = state.faces[f as usize];
        let t = tri(k);
        let q = closest_point_on_triangle(x, &t);
        let d = d2.sqrt();
        if d == 0.0 {
            return 0.0;
        }
        let nf = cross(sub(t[1], t[0]), sub(t[2], t[0]));
        let nn = dot(nf, nf);
        let normal = if nn == 0.0 {
            [0.0; 3]
        } else {
            // Barycentric coordinates of q decide the feature (face, edge or vertex) it lies on.
            let l = [
                dot(cross(sub(t[2], t[1]), sub(q, t[1])), nf) / nn,
                dot(cross(sub(t[0], t[2]), sub(q, t[2])), nf) / nn,
                dot(cross(sub(t[1], t[0]), sub(q, t[0])), nf) / nn,
            ];
            const EPS: f64 = 1e-9;
            let zero: Vec<usize> = (0..3).filter(|&i| l[i] <= EPS).collect();
            match zero.len() {
                0 => nf,
                1 => {
                    let i = zero[0];
                    let (a, b) = (face[(i + 1) % 3], face[(i + 2) % 3]);
                    let mut n = unit(nf);
                    for &g in vf.of(a as usize) {
                        let gf = state.faces[g as usize];
                        if g != f && gf.contains(&b) {
                            let s = corners(&state.positions, gf);
                            n = add(n, unit(cross(sub(s[1], s[0]), sub(s[2], s[0]))));
                            break;
                        }
                    }
                    n
                }
                _ => {
                    let i = (0..3).find(|i| !zero.contains(i)).unwrap_or(0);
                    self.vertex_normals[face[i] as usize]
                }
            }
        };
        let s = dot(sub(x, q), normal) * state.comp_sign[self.comp as usize];
        if s < 0.0 {
            -d
        } else {
            d
        }
    }
}

/// The strips that replace the removed regions (`removed`, grouped by `regions`) that are
/// annuli: a region whose rim (its edges whose other face is kept) forms two vertex-disjoint
/// loops and whose Euler characteristic is 0. Each strip zips the two loops together, the
/// shorter new edge first, oriented like the removed faces, with the marker of the region's
/// first face. Regions on the input's own boundary, pinched rims and strips with a degenerate
/// face are left to the hole filling.
fn annulus_strips(
    faces: &[[u32; 3]],
    markers: &[i32],
    removed: &[bool],
    regions: &[u32],
    input_boundary: &HashSet<u64>,
    positions: &[Vec3],
) -> Vec<Vec<([u32; 3], i32)>> {
    let mut by_region: BTreeMap<u32, Vec<u32>> = BTreeMap::new();
    for f in 0..faces.len() {
        if removed[f] {
            by_region.entry(regions[f]).or_default().push(f as u32);
        }
    }
    let mut strips = Vec::new();
    if by_region.is_empty() {
        return strips;
    }
    let mut kept_edges: HashSet<u64> = HashSet::new();
    for f in (0..faces.len()).filter(|&f| !removed[f]) {
        let t = faces[f];
        for k in 0..3 {
            kept_edges.insert(edge_key(t[k], t[(k + 1) % 3]));
        }
    }
    'region: for (_, fs) in by_region {
        let Some([p, q]) = annulus_rims(faces, &fs, input_boundary) else {
            continue;
        };
        let next: HashMap<u32, u32> = p
            .iter()
            .zip(p.iter().cycle().skip(1))
            .chain(q.iter().zip(q.iter().cycle().skip(1)))
            .map(|(&a, &b)| (a, b))
            .collect();
        let marker = markers[fs[0] as usize];
        let Some(strip) = zip_rims(&p, &q, positions) else {
            continue;
        };
        let strip: Vec<([u32; 3], i32)> = strip.into_iter().map(|t| (t, marker)).collect();
        // the strip must be a manifold annulus glued to the kept faces along the rims only: each
        // new edge twice (both ways) and not an edge of a kept face already
        let mut strip_half: HashSet<(u32, u32)> = HashSet::new();
        for (t, _) in &strip {
            for k in 0..3 {
                if !strip_half.insert((t[k], t[(k + 1) % 3])) {
                    continue 'region;
                }
            }
        }
        for &(x, y) in &strip_half {
            let rim = next.get(&x) == Some(&y);
            if !rim && (!strip_half.contains(&(y, x)) || kept_edges.contains(&edge_key(x, y))) {
                continue 'region;
            }
        }
        strips.push(strip);
    }
    strips
}

/// The strip of `p.len() + q.len()` triangles that zips rim loop `p` (forward) to rim loop `q`
/// (backward: the two rims of an oriented annulus run opposite ways), from `p[0]` and the
/// vertex of `q` nearest to it, each step along the rim whose new diagonal is the shorter;
/// `None` when a triangle is degenerate. Every diagonal is used once: the zip starts with a
/// step on P, makes a step on Q before its last step on P, and a step on P between its first
/// and its last step on Q (all steps of one rim at one vertex of the other would come back to
/// the first diagonal and wrap that rim in a fan, used twice).
fn zip_rims(p: &[u32], q: &[u32], positions: &[Vec3]) -> Option<Vec<[u32; 3]>> {
    let (n, m) = (p.len(), q.len());
    let at = |v: u32| positions[v as usize];
    let j0 = (0..m).min_by(|&a, &b| {
        dist(at(p[0]), at(q[a]))
            .total_cmp(&dist(at(p[0]), at(q[b])))
            .then(a.cmp(&b))
    })?;
    let (mut i, mut j) = (0usize, j0);
    let (mut a, mut b) = (0usize, 0usize);
    // the step on P at which the first step on Q was made
    let mut first_q: Option<usize> = None;
    let mut strip = Vec::with_capacity(n + m);
    while a < n || b < m {
        let (pi, pn) = (p[i % n], p[(i + 1) % n]);
        let (qj, qp) = (q[j % m], q[(j + m - 1) % m]);
        let shorter = dist(at(pn), at(qj)) <= dist(at(pi), at(qp));
        let wraps_q = b + 1 == m && first_q == Some(a);
        let advance_p =
            a == 0 || b == m || (a < n && !(a + 1 == n && b == 0) && (shorter || wraps_q));
        let t = if advance_p {
            i += 1;
            a += 1;
            [pi, pn, qj]
        } else {
            first_q.get_or_insert(a);
            j = (j + m - 1) % m;
            b += 1;
            [qp, qj, pi]
        };
        let [x, y, z] = t.map(at);
        if norm(cross(sub(y, x), sub(z, x))) <= 0.0 {
            return None;
        }
        strip.push(t);
    }
    Some(strip)
}

/// The two rim loops of the region `fs` (faces of `faces`) when it is an annulus: its rim (the
/// halfedges of its faces whose twins are not in it) forms two vertex-disjoint loops, each in
/// the order of its halfedges, none on the input's own boundary, and its Euler characteristic
/// is 0. `None` for any other region (a disc, a pinched rim, more holes).
fn annulus_rims(
    faces: &[[u32; 3]],
    fs: &[u32],
    input_boundary: &HashSet<u64>,
) -> Option<[Vec<u32>; 2]> {
    let mut half: HashSet<(u32, u32)> = HashSet::new();
    let mut verts: BTreeSet<u32> = BTreeSet::new();
    for &f in fs {
        let t = faces[f as usize];
        for k in 0..3 {
            half.insert((t[k], t[(k + 1) % 3]));
            verts.insert(t[k]);
        }
    }
    let edges: HashSet<u64> = half.iter().map(|&(a, b)| edge_key(a, b)).collect();
    let euler = verts.len() as i64 - edges.len() as i64 + fs.len() as i64;
    if euler != 0 {
        return None;
    }
    let mut next: HashMap<u32, u32> = HashMap::new();
    for &(a, b) in &half {
        if half.contains(&(b, a)) {
            continue;
        }
        if input_boundary.contains(&edge_key(a, b)) || next.insert(a, b).is_some() {
            return None;
        }
    }
    let mut starts: Vec<u32> = next.keys().copied().collect();
    starts.sort_unstable();
    let mut seen: HashSet<u32> = HashSet::new();
    let mut loops: Vec<Vec<u32>> = Vec::new();
    for s in starts {
        if seen.contains(&s) {
            continue;
        }
        let mut lp = vec![s];
        seen.insert(s);
        let mut v = s;
        loop {
            let &w = next.get(&v)?;
            if w == s {
                break;
            }
            if !seen.insert(w) {
                return None;
            }
            lp.push(w);
            v = w;
        }
        loops.push(lp);
    }
    let q = loops.pop()?;
    let p = loops.pop()?;
    loops.is_empty().then_some([p, q])
}

/// Vertex-connected pieces of the faces marked in `keep`: the smallest face id of its piece
/// for every kept face, [`NONE`] for the others.
fn vertex_pieces(faces: &[[u32; 3]], keep: &[bool], n_vertices: usize) -> Vec<u32> {
    let mut first = vec![NONE; n_vertices];
    let mut parent: Vec<u32> = (0..faces.len() as u32).collect();
    fn root(p: &mut [u32], mut x: u32) -> u32 {
        while p[x as usize] != x {
            p[x as usize] = p[p[x as usize] as usize];
            x = p[x as usize];
        }
        x
    }
    for (f, face) in faces.iter().enumerate() {
        if !keep[f] {
            continue;
        }
        for &v in face {
            let g = first[v as usize];
            if g == NONE {
                first[v as usize] = f as u32;
            } else {
                let (ra, rb) = (root(&mut parent, g), root(&mut parent, f as u32));
                if ra != rb {
                    parent[ra.max(rb) as usize] = ra.min(rb);
                }
            }
        }
    }
    (0..faces.len() as u32)
        .map(|f| {
            if keep[f as usize] {
                root(&mut parent, f)
            } else {
                NONE
            }
        })
        .collect()
}

/// Edge-connected pieces of the faces marked in `keep` (through edges with exactly two such
/// faces): the smallest face id of its piece for every kept face, [`NONE`] for the others.
fn edge_pieces(faces: &[[u32; 3]], keep: &[bool]) -> Vec<u32> {
    let mut by_edge: HashMap<u64, (u32, u32, u32)> = HashMap::new();
    for (f, face) in faces.iter().enumerate() {
        if !keep[f] {
            continue;
        }
        for k in 0..3 {
            let e = by_edge
                .entry(edge_key(face[k], face[(k + 1) % 3]))
                .or_insert((0, f as u32, NONE));
            e.0 += 1;
            if e.0 == 2 {
                e.2 = f as u32;
            }
        }
    }
    let mut parent: Vec<u32> = (0..faces.len() as u32).collect();
    fn root(p: &mut [u32], mut x: u32) -> u32 {
        while p[x as usize] != x {
            p[x as usize] = p[p[x as usize] as usize];
            x = p[x as usize];
        }
        x
    }
    let mut joins: Vec<(u32, u32)> = by_edge
        .values()
        .filter(|e| e.0 == 2)
        .map(|e| (e.1, e.2))
        .collect();
    joins.sort_unstable();
    for (a, b) in joins {
        let (ra, rb) = (root(&mut parent, a), root(&mut parent, b));
        if ra != rb {
            parent[ra.max(rb) as usize] = ra.min(rb);
        }
    }
    (0..faces.len() as u32)
        .map(|f| {
            if keep[f as usize] {
                root(&mut parent, f)
            } else {
                NONE
            }
        })
        .collect()
}

#[inline]
fn unit(v: Vec3) -> Vec3 {
    let l = norm(v);
    if l > 0.0 {
        scale(v, 1.0 / l)
    } else {
        v
    }
}

/// Where a traced vertex must get: `sigma · signed distance ≥ gap`, travelling (in all
/// rounds together) at most `max_travel`.
#[derive(Clone, Copy)]
struct Goal {
    sigma: f64,
    gap: f64,
    max_travel: f64,
}

/// Step vertex `v` along `dir` until `goal` holds (sphere tracing by the distance still
/// missing); `None` when it already holds, `dir` is undefined, or the trace does not get there
/// within a bounded number of steps and distance.
fn trace(
    state: &State,
    vf: &VertexFaces,
    query: &CompQuery,
    v: u32,
    dir: Vec3,
    goal: Goal,
) -> Option<Vec3> {
    let Goal {
        sigma,
        gap,
        max_travel,
    } = goal;
    let p = state.positions[v as usize];
    let start = state.first_position.get(&v).copied().unwrap_or(p);
    if dir == [0.0; 3] {
        return None;
    }
    let mut x = p;
    let mut travelled = 0.0;
    let mut limit = f64::INFINITY;
    for _ in 0..TRACE_STEPS {
        let s = sigma * query.signed_distance(state, vf, x);
        if s >= gap {
            return (travelled > 0.0 && dist(x, start) <= max_travel).then_some(x);
        }
        if limit.is_infinite() {
            // Along a direction within about 70 degrees of the way out, the surface is crossed
            // within three times the distance still missing.
            limit = (3.0 * (gap - s) + gap).min(max_travel);
        }
        if travelled > limit {
            return None;
        }
        let step = (gap - s) * 1.05 + 1e-3 * gap.max(f64::EPSILON * norm(x));
        travelled += step;
        x = add(x, scale(dir, step));
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A square rim P (0..4) and a tiny triangle rim Q (4..7) above P's vertex 2: every diagonal
    /// from vertex 2 to Q is the shorter one, so zipping by length alone makes all three steps
    /// on Q at vertex 2 and uses the diagonal 2-q twice.
    #[test]
    fn a_zip_never_wraps_one_rim_around_a_vertex_of_the_other() {
        let mut positions: Vec<Vec3> = vec![
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [-1.0, 0.0, 0.0],
            [0.0, -1.0, 0.0],
        ];
        for k in 0..3 {
            let a = std::f64::consts::TAU * k as f64 / 3.0;
            positions.push([-1.0 + 0.05 * a.cos(), 0.05 * a.sin(), 0.3]);
        }
        let (p, q) = ([0u32, 1, 2, 3], [4u32, 5, 6]);
        let strip = zip_rims(&p, &q, &positions).expect("no degenerate triangle");
        assert_eq!(strip.len(), p.len() + q.len());
        let mut half: HashSet<(u32, u32)> = HashSet::new();
        for t in &strip {
            for k in 0..3 {
                assert!(half.insert((t[k], t[(k + 1) % 3])), "{strip:?}");
            }
        }
        let rim: HashSet<(u32, u32)> = [&p[..], &q[..]]
            .iter()
            .flat_map(|lp| (0..lp.len()).map(|k| (lp[k], lp[(k + 1) % lp.len()])))
            .collect();
        for &(x, y) in &half {
            assert!(rim.contains(&(x, y)) || half.contains(&(y, x)), "{strip:?}");
        }
        assert!(rim.iter().all(|e| half.contains(e)));
    }
}
