//! Automatic repair of raw segmentation meshes, and orientation.
//!
//! [`repair`] turns a raw surface (a triangle soup, a contour-tiled reconstruction, a voxel
//! isosurface, a connectomics mesh) into a closed (when possible), consistently and outward
//! oriented, edge- and vertex-manifold mesh. [`orient`] alone makes the orientation of every
//! edge-connected piece consistent, and outward for closed pieces.
//!
//! # Method
//! [`repair`] runs these steps in this order; each one prepares the next.
//! 1. **Weld** vertices closer than the weld tolerance
//!    ([`RepairOptions::weld_tolerance`] × the mean edge length of the input). Exactly
//!    coincident vertices are merged by sorting, the others through a spatial hash with cells of
//!    the tolerance's size (linear time for meshes without pathological clusters). Welding is
//!    transitive; a cluster takes the position and id of its smallest vertex id. Faces that
//!    then repeat a vertex id are removed (they covered an edge or a point only).
//! 2. **Flat faces and T-junctions**, repeated until nothing changes (at most
//!    [`MAX_STITCH_ROUNDS`] rounds). A face whose corner opposite its longest edge lies within the
//!    tolerance of that edge (zero area, collinear corners) is removed. This opens a slit with a
//!    vertex on an edge, i.e. a T-junction, and T-junctions are stitched: a boundary vertex lying
//!    on a boundary edge (within the tolerance, not at its ends) splits the face of that edge.
//!    For a sliver between two faces, removal plus stitching is the flip of its long edge, so no
//!    hole appears; panels of a soup meeting along edges become one surface.
//! 3. **Duplicate faces** (the same three vertex ids): copies with the same orientation are
//!    reduced to the first; a pair of copies with opposite orientations is an internal wall
//!    between two solids and both copies are removed.
//! 4. **Non-manifold edges and vertices** are split by duplicating vertices (the faces around a
//!    non-manifold edge are paired so that each pair bounds one wedge of solid, then every fan of
//!    faces around a vertex gets its own vertex). Pieces are oriented (as [`orient`]) before the
//!    pairing, which reads orientations, and after it. An edge that pairing leaves non-manifold
//!    (a surface pinched onto itself along it) is cut: its faces are separated there (at most
//!    [`MAX_CUT_ROUNDS`] rounds), and the boundary this makes is filled in step 7. Splitting a
//!    pinched vertex can cut small closed pieces off a thin structure; step 6 drops those below
//!    the area threshold.
//! 5. **Orientation**: every piece consistently, closed pieces outward (positive signed volume).
//!    A non-orientable piece (a Möbius strip) cannot become a closed oriented surface: that is an
//!    error.
//! 6. **Tiny components** (area below [`RepairOptions::min_component_area`] × the largest
//!    component's area) are dropped.
//! 7. **Holes** are filled with faired patches ([`crate::algo::holes::fill_holes`], options
//!    [`RepairOptions::holes`]); a hole whose rim lies in a plane (where the imaging volume cut
//!    the object) gets a flat refined patch instead ([`RepairOptions::flat_planar_holes`]). An open component whose filled version is thin (volume / area
//!    below [`RepairOptions::open_sheet_thickness`] mean edge lengths) and flat (sphericity below
//!    [`RepairOptions::open_sheet_sphericity`]) is an *open sheet* (e.g. a disk whose patch
//!    would lie on the sheet itself, a membrane layer): its patches are undone and it is kept
//!    open or dropped ([`OpenSheets`]), and reported either way. Closed pieces are then
//!    oriented outward again.
//! 8. **Self-intersections** are removed last
//!    ([`crate::algo::intersection_removal::remove_self_intersections`]), which also separates
//!    touching or crossing components. Open sheets kept open are left out of this step and
//!    appended unchanged after the rest: they are not volumes, and cutting them out of the way
//!    would remove the very surface the caller has to judge.
//!
//! Then pieces are oriented outward again and tiny components dropped (the removal can cut a
//! piece off). Finally unreferenced vertices are dropped (the others keep their order) and the
//! result is analysed ([`RepairReport::after`]).
//!
//! # Conventions
//! - Faces that survive keep their marker; faces made by splitting a face keep its marker and its
//!   orientation; hole patches get the marker of [`RepairOptions::holes`] (by default the most
//!   common marker around the hole). The marker table is kept.
//! - Deterministic: the same output for any number of threads.
//! - Vertex and face ids change: welded, split and unreferenced vertices are renumbered, faces
//!   removed and added.

use super::holes::{fill_holes, FillHolesOptions, FillHolesReport, FillMarker, PatchShape};
use super::intersection_removal::{
    remove_self_intersections, IntersectionRemovalOptions, IntersectionRemovalReport,
};
use super::timing::{PhaseSeconds, Stopwatch};
use super::validate::{analyze, orient_pieces};
use crate::error::{Error, Result};
use crate::geometry::{cross, dist, dot, signed_volume_about, sub, triangle_area};
use crate::mesh::{EdgeTable, SurfaceMesh};

mod manifold;
mod stitch;
mod weld;

/// At most this many rounds of cutting edges that pairing left non-manifold.
pub const MAX_CUT_ROUNDS: usize = 4;

/// At most this many rounds of flat-face removal and T-junction stitching.
pub const MAX_STITCH_ROUNDS: usize = 8;

/// What to do with an open sheet: an open component that encloses no volume even once its holes
/// are filled (see [`RepairOptions::open_sheet_thickness`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum OpenSheets {
    /// Leave the sheet open (its holes unfilled) and report it, so the caller can refuse the
    /// mesh or handle it. The default: a sheet is not a volume, and closing it would make two
    /// coinciding surfaces.
    #[default]
    Keep,
    /// Remove the sheet's faces (reported).
    Drop,
}

/// Options of [`repair`].
#[derive(Debug, Clone, PartialEq)]
pub struct RepairOptions {
    /// Vertices closer than this many mean edge lengths (of the input) are welded, and a vertex
    /// this close to an edge is on it (T-junctions, flat faces). Default `1e-3`. `0` welds only
    /// exactly coincident vertices and stitches nothing. Must be finite and non-negative.
    pub weld_tolerance: f64,
    /// Components whose area is below this fraction of the largest component's area are
    /// dropped. Default `1e-3`; `0` keeps every component. Must be in `[0, 1]`.
    pub min_component_area: f64,
    /// Fill holes with faired patches. Default true.
    pub fill_holes: bool,
    /// Options of the hole filling. Default: [`FillHolesOptions::default`] with the marker
    /// [`FillMarker::FromNeighbours`] (faired patches, no size limit).
    pub holes: FillHolesOptions,
    /// Fill holes whose rim lies in a plane with flat patches (refined to the surrounding edge
    /// length, not faired), e.g. where the imaging volume cut the object: a faired patch would
    /// bulge there to meet the cut walls tangentially. Only when [`RepairOptions::holes`] asks
    /// for faired patches. Default true.
    pub flat_planar_holes: bool,
    /// A rim is planar when its vertices are within this many mean rim edge lengths of a plane.
    /// Default `0.01`. Must be finite and non-negative.
    pub planar_hole_tolerance: f64,
    /// An open component is an open sheet when, with its holes filled, it is both thin and flat:
    /// its enclosed volume `V` divided by its (unfilled) area is below this many mean edge
    /// lengths of the component, and its sphericity `36π V² / A³` (`A` the filled area; 1 for a
    /// ball) is below [`RepairOptions::open_sheet_sphericity`]. Default `0.5`: on average the
    /// patch would lie within half an edge of the sheet. Must be finite and non-negative.
    pub open_sheet_thickness: f64,
    /// See [`RepairOptions::open_sheet_thickness`]. Default `1e-4` (a cone or a cup is near
    /// 0.3, a tube a thousand radii long 5e-3, a flat sheet 0). Must be finite and
    /// non-negative.
    pub open_sheet_sphericity: f64,
    /// What to do with open sheets. Default [`OpenSheets::Keep`].
    pub open_sheets: OpenSheets,
    /// Remove self-intersections (and separate touching components) as the last step.
    /// Default true.
    pub remove_self_intersections: bool,
    /// Options of the self-intersection removal. Default [`IntersectionRemovalOptions::default`].
    pub intersection_removal: IntersectionRemovalOptions,
}

impl Default for RepairOptions {
    fn default() -> Self {
        RepairOptions {
            weld_tolerance: 1e-3,
            min_component_area: 1e-3,
            fill_holes: true,
            holes: FillHolesOptions {
                marker: FillMarker::FromNeighbours,
                ..Default::default()
            },
            flat_planar_holes: true,
            planar_hole_tolerance: 0.01,
            open_sheet_thickness: 0.5,
            open_sheet_sphericity: 1e-4,
            open_sheets: OpenSheets::Keep,
            remove_self_intersections: true,
            intersection_removal: IntersectionRemovalOptions::default(),
        }
    }
}

/// Topology of a mesh as found by [`crate::algo::validate::analyze`], before or after repair.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TopologySummary {
    pub n_vertices: usize,
    pub n_faces: usize,
    /// Vertex-connected components.
    pub n_components: usize,
    pub n_boundary_edges: usize,
    pub n_nonmanifold_edges: usize,
    pub n_nonmanifold_vertices: usize,
    /// Faces that repeat a vertex id.
    pub n_degenerate_faces: usize,
    pub n_duplicate_faces: usize,
    pub n_inconsistently_oriented_edges: usize,
    pub is_orientable: bool,
    pub euler_characteristic: i64,
    /// (β0, β1, β2); `None` when undefined (non-manifold, degenerate or non-orientable).
    pub betti: Option<[usize; 3]>,
    /// Closed, edge- and vertex-manifold, consistently oriented, no degenerate face.
    pub is_closed_oriented_manifold: bool,
    /// Sum of the enclosed volumes of the closed components (`None` when none is closed).
    pub volume: Option<f64>,
}

impl TopologySummary {
    /// The summary of `mesh`.
    ///
    /// # Errors
    /// As [`crate::algo::validate::analyze`].
    pub fn of(mesh: &SurfaceMesh) -> Result<Self> {
        let a = analyze(mesh)?;
        Ok(TopologySummary {
            n_vertices: a.n_vertices - a.n_unreferenced_vertices,
            n_faces: a.n_faces,
            n_components: a.n_components,
            n_boundary_edges: a.n_boundary_edges,
            n_nonmanifold_edges: a.n_nonmanifold_edges,
            n_nonmanifold_vertices: a.n_nonmanifold_vertices,
            n_degenerate_faces: a.n_degenerate_faces,
            n_duplicate_faces: a.n_duplicate_faces,
            n_inconsistently_oriented_edges: a.n_inconsistently_oriented_edges,
            is_orientable: a.is_orientable,
            euler_characteristic: a.euler_characteristic,
            betti: a.betti.clone().ok(),
            is_closed_oriented_manifold: a.is_closed_oriented_manifold(),
            volume: a.volume(),
        })
    }
}

/// An open component that encloses no volume (see [`RepairOptions::open_sheet_thickness`]).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct OpenSheet {
    /// Faces of the sheet (before hole filling).
    pub n_faces: usize,
    pub area: f64,
    pub n_boundary_edges: usize,
    /// Volume / area of the sheet with its holes filled, in mean edge lengths.
    pub thickness: f64,
    /// `36π V² / A³` of the sheet with its holes filled.
    pub sphericity: f64,
    /// Whether it was dropped ([`OpenSheets::Drop`]) rather than kept open.
    pub dropped: bool,
    /// Faces of the output that belong to the sheet (empty when dropped). With the
    /// self-intersection removal, the sheets are the last faces of the output.
    pub faces: Vec<u32>,
}

/// What [`repair`] did, step by step (see the module documentation).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RepairReport {
    /// The weld tolerance used, in the mesh's length unit.
    pub weld_distance: f64,
    /// Vertices merged into another vertex (exact and within the tolerance).
    pub vertices_welded: usize,
    /// Faces removed because a corner has a NaN or infinite coordinate.
    pub nonfinite_faces_removed: usize,
    /// Faces removed because they repeat a vertex id (in the input or after welding).
    pub repeated_vertex_faces_removed: usize,
    /// Flat faces (zero area, collinear corners) removed.
    pub flat_faces_removed: usize,
    /// Vertices inserted into edges they lay on (T-junctions), and faces split for them.
    pub t_junctions_stitched: usize,
    pub faces_split: usize,
    /// Extra copies of a face with the same orientation removed.
    pub duplicate_faces_removed: usize,
    /// Pairs of oppositely oriented copies of a face (internal walls) removed, both faces each.
    pub internal_wall_pairs_removed: usize,
    /// Edges with more than two faces, and vertices with more than one fan of faces, split.
    pub nonmanifold_edges_split: usize,
    pub nonmanifold_vertices_split: usize,
    /// Edges still non-manifold after pairing (a surface pinched onto itself along an edge),
    /// whose faces were separated there without pairing.
    pub nonmanifold_edges_cut: usize,
    /// Faces of the output whose orientation is reversed with respect to the input face they
    /// come from.
    pub faces_flipped: usize,
    /// Faces reversed after the self-intersection removal (pieces it cut off inside out).
    pub faces_flipped_after_intersection_removal: usize,
    /// Tiny components dropped (before hole filling, and among pieces the self-intersection
    /// removal cut off), and their total area.
    pub components_dropped: usize,
    pub area_dropped: f64,
    /// The hole filling (`None` when not run). Patches undone on open sheets still count here.
    pub holes: Option<FillHolesReport>,
    /// Holes (patches; pinched holes sharing a vertex count once) with a planar rim filled flat
    /// ([`RepairOptions::flat_planar_holes`]).
    pub planar_holes_filled_flat: usize,
    /// Open components that enclose no volume.
    pub open_sheets: Vec<OpenSheet>,
    /// The self-intersection removal (`None` when not run).
    pub self_intersections: Option<IntersectionRemovalReport>,
    /// The input as given (vertices compared by id: a soup has as many components as faces).
    pub before: TopologySummary,
    /// The output.
    pub after: TopologySummary,
    /// Wall time per step (`check`, `weld`, `stitch`, `duplicates`, `manifold` (with orientation),
    /// `components`, `holes`, `self_intersections`, `summary`), seconds. Ignored by `==`.
    pub seconds: PhaseSeconds,
}

/// Repair a raw surface mesh (see the module documentation for the steps).
///
/// # Conventions
/// Faces of the output are counter-clockwise seen from outside; every closed component encloses
/// a positive volume. Markers of surviving faces are kept, the marker table is copied.
///
/// # Errors
/// - [`Error::InvalidMesh`] when a piece of the surface is not orientable (a Möbius strip): it
///   cannot become a closed oriented surface. The message names an input face of the piece.
/// - [`Error::InvalidArgument`] for an option out of its documented range.
/// - [`Error::InvalidMesh`] / [`Error::IndexOutOfRange`] from [`SurfaceMesh::check_indices`];
///   errors of the self-intersection removal.
///
/// # Examples
/// ```
/// use cellmesh_core::algo::repair::{repair, RepairOptions};
/// use cellmesh_core::algo::validate::analyze;
/// // an icosphere as a triangle soup with one face missing
/// let sphere = cellmesh_core::shapes::icosphere(1.0, 2);
/// let mut positions = Vec::new();
/// let mut faces = Vec::new();
/// for f in 1..sphere.n_faces() {
///     let n = positions.len() as u32;
///     positions.extend(sphere.triangle(f));
///     faces.push([n, n + 1, n + 2]);
/// }
/// let soup = cellmesh_core::SurfaceMesh::new(positions, faces).unwrap();
/// let (out, report) = repair(&soup, &RepairOptions::default()).unwrap();
/// assert_eq!(report.before.n_components, 319);
/// assert_eq!(report.holes.unwrap().holes_filled, 1);
/// assert!(report.after.is_closed_oriented_manifold);
/// assert_eq!(analyze(&out).unwrap().betti, Ok([1, 0, 1]));
/// ```
pub fn repair(mesh: &SurfaceMesh, options: &RepairOptions) -> Result<(SurfaceMesh, RepairReport)> {
    mesh.check_indices()?;
    check_options(options)?;
    let mut watch = Stopwatch::start();
    let before = TopologySummary::of(mesh)?;
    let mut w = Work::new(mesh);
    let mut report = RepairReport {
        weld_distance: 0.0,
        vertices_welded: 0,
        nonfinite_faces_removed: 0,
        repeated_vertex_faces_removed: 0,
        flat_faces_removed: 0,
        t_junctions_stitched: 0,
        faces_split: 0,
        duplicate_faces_removed: 0,
        internal_wall_pairs_removed: 0,
        nonmanifold_edges_split: 0,
        nonmanifold_vertices_split: 0,
        nonmanifold_edges_cut: 0,
        faces_flipped: 0,
        faces_flipped_after_intersection_removal: 0,
        components_dropped: 0,
        area_dropped: 0.0,
        holes: None,
        planar_holes_filled_flat: 0,
        open_sheets: Vec::new(),
        self_intersections: None,
        before: before.clone(),
        after: before,
        seconds: PhaseSeconds::default(),
    };
    watch.lap(&mut report.seconds, "check");

    // 0. faces on non-finite vertices cannot be repaired geometrically
    let finite: Vec<bool> = w
        .positions
        .iter()
        .map(|p| p.iter().all(|x| x.is_finite()))
        .collect();
    let keep: Vec<bool> = w
        .faces
        .iter()
        .map(|f| f.iter().all(|&v| finite[v as usize]))
        .collect();
    report.nonfinite_faces_removed = w.retain(&keep);

    // 1. weld
    let tolerance = options.weld_tolerance * mean_edge_length(&w.positions, &w.faces);
    report.weld_distance = tolerance;
    let mut used = vec![false; w.positions.len()];
    for f in &w.faces {
        for &v in f {
            used[v as usize] = true;
        }
    }
    let map = weld::weld_map(&w.positions, &used, tolerance);
    report.vertices_welded = (0..map.len())
        .filter(|&v| used[v] && map[v] != v as u32)
        .count();
    for f in &mut w.faces {
        for v in f.iter_mut() {
            *v = map[*v as usize];
        }
    }
    let keep: Vec<bool> = w.faces.iter().map(|f| !repeats(f)).collect();
    report.repeated_vertex_faces_removed = w.retain(&keep);
    watch.lap(&mut report.seconds, "weld");

    // 2. flat faces and T-junctions
    if tolerance > 0.0 {
        for _ in 0..MAX_STITCH_ROUNDS {
            let keep: Vec<bool> = (0..w.faces.len())
                .map(|f| !stitch::is_flat(w.triangle(f), tolerance))
                .collect();
            let removed = w.retain(&keep);
            report.flat_faces_removed += removed;
            let (stitched, split) = stitch::stitch_t_junctions(&mut w, tolerance);
            report.t_junctions_stitched += stitched;
            report.faces_split += split;
            if removed == 0 && stitched == 0 {
                break;
            }
        }
    }

    watch.lap(&mut report.seconds, "stitch");

    // 3. duplicate faces
    let (duplicates, walls) = remove_duplicate_faces(&mut w);
    report.duplicate_faces_removed = duplicates;
    report.internal_wall_pairs_removed = walls;
    watch.lap(&mut report.seconds, "duplicates");

    // 4. non-manifold edges and vertices; 5. orientation
    w.orient(true);
    let (edges_split, vertices_split) =
        manifold::split_nonmanifold(&mut w.positions, &mut w.faces, false);
    report.nonmanifold_edges_split = edges_split;
    report.nonmanifold_vertices_split = vertices_split;
    for _ in 0..MAX_CUT_ROUNDS {
        let (e, v) = manifold::split_nonmanifold(&mut w.positions, &mut w.faces, true);
        report.nonmanifold_edges_cut += e;
        report.nonmanifold_vertices_split += v;
        if e == 0 && v == 0 {
            break;
        }
    }
    w.orient(true);
    {
        let edges = EdgeTable::build(&w.faces);
        let (_, piece, orientable, _) = orient_pieces(&w.faces, &edges);
        if let Some(f) = (0..w.faces.len()).find(|&f| !orientable[piece[f] as usize]) {
            return Err(Error::InvalidMesh(format!(
                "the surface is not orientable (like a Möbius strip; the piece with input face {}) \
                 and cannot become a closed oriented surface",
                w.origin[f]
            )));
        }
    }

    watch.lap(&mut report.seconds, "manifold");

    // 6. tiny components
    if options.min_component_area > 0.0 {
        let (dropped, area) = drop_tiny_components(&mut w, options.min_component_area);
        report.components_dropped = dropped;
        report.area_dropped = area;
    }

    watch.lap(&mut report.seconds, "components");

    // 7. holes and open sheets
    if options.fill_holes {
        let (holes, sheets, planar) = fill_and_find_sheets(&mut w, options)?;
        report.holes = Some(holes);
        report.planar_holes_filled_flat = planar;
        report.open_sheets = sheets;
        w.orient(true);
    }

    let (mut out, flipped) = w.into_mesh(&mesh.marker_table);
    report.faces_flipped = flipped;
    watch.lap(&mut report.seconds, "holes");
    // 8. self-intersections, on everything but the open sheets kept, which stay as they are
    // (appended after the rest) for the caller to judge
    if options.remove_self_intersections && !out.faces.is_empty() {
        let mut in_sheet = vec![false; out.n_faces()];
        for s in &report.open_sheets {
            for &f in &s.faces {
                in_sheet[f as usize] = true;
            }
        }
        let rest = submesh(&out, &in_sheet, false);
        let sheets = submesh(&out, &in_sheet, true);
        let (untangled, r) = if rest.faces.is_empty() {
            (rest, IntersectionRemovalReport::default())
        } else {
            remove_self_intersections(&rest, &options.intersection_removal)?
        };
        report.self_intersections = Some(r);
        // re-check: pieces the removal cut off are oriented outward, tiny ones dropped
        let (untangled, orient_report) = orient(&untangled, &OrientOptions { outward: true })?;
        report.faces_flipped_after_intersection_removal = orient_report.faces_flipped;
        let untangled = if options.min_component_area > 0.0 {
            let mut w = Work::new(&untangled);
            let (dropped, area) = drop_tiny_components(&mut w, options.min_component_area);
            report.components_dropped += dropped;
            report.area_dropped += area;
            w.into_mesh(&untangled.marker_table).0
        } else {
            untangled
        };
        let first_sheet_face = untangled.n_faces() as u32;
        out = append(untangled, &sheets);
        out.marker_table = mesh.marker_table.clone();
        let mut next = first_sheet_face;
        for s in &mut report.open_sheets {
            let n = s.faces.len() as u32;
            s.faces = (next..next + n).collect();
            next += n;
        }
    }
    watch.lap(&mut report.seconds, "self_intersections");
    report.after = TopologySummary::of(&out)?;
    watch.lap(&mut report.seconds, "summary");
    Ok((out, report))
}

/// The faces `f` with `select[f] == wanted`, in order, with the vertices they use (in order).
pub(crate) fn submesh(mesh: &SurfaceMesh, select: &[bool], wanted: bool) -> SurfaceMesh {
    let mut new_id = vec![u32::MAX; mesh.n_vertices()];
    let mut out = SurfaceMesh {
        marker_table: mesh.marker_table.clone(),
        ..Default::default()
    };
    for (f, face) in mesh.faces.iter().enumerate() {
        if select[f] == wanted {
            for &v in face {
                new_id[v as usize] = 0;
            }
        }
    }
    for (v, id) in new_id.iter_mut().enumerate() {
        if *id == 0 {
            *id = out.positions.len() as u32;
            out.positions.push(mesh.positions[v]);
        }
    }
    for (f, face) in mesh.faces.iter().enumerate() {
        if select[f] == wanted {
            out.faces.push(face.map(|v| new_id[v as usize]));
            out.markers.push(mesh.markers[f]);
        }
    }
    out
}

/// `a` followed by the vertices and faces of `b`.
fn append(mut a: SurfaceMesh, b: &SurfaceMesh) -> SurfaceMesh {
    let offset = a.positions.len() as u32;
    a.positions.extend_from_slice(&b.positions);
    a.faces
        .extend(b.faces.iter().map(|f| f.map(|v| v + offset)));
    a.markers.extend_from_slice(&b.markers);
    a
}

fn check_options(o: &RepairOptions) -> Result<()> {
    if !(o.weld_tolerance >= 0.0 && o.weld_tolerance.is_finite()) {
        return Err(Error::InvalidArgument(format!(
            "weld_tolerance must be a finite non-negative number, got {}",
            o.weld_tolerance
        )));
    }
    if !(0.0..=1.0).contains(&o.min_component_area) {
        return Err(Error::InvalidArgument(format!(
            "min_component_area must be in [0, 1], got {}",
            o.min_component_area
        )));
    }
    for (name, value) in [
        ("planar_hole_tolerance", o.planar_hole_tolerance),
        ("open_sheet_thickness", o.open_sheet_thickness),
        ("open_sheet_sphericity", o.open_sheet_sphericity),
    ] {
        if !(value >= 0.0 && value.is_finite()) {
            return Err(Error::InvalidArgument(format!(
                "{name} must be a finite non-negative number, got {value}"
            )));
        }
    }
    Ok(())
}

fn repeats(f: &[u32; 3]) -> bool {
    f[0] == f[1] || f[1] == f[2] || f[0] == f[2]
}

/// Mean length of the face edges between distinct, finite vertices (0 when there is none).
fn mean_edge_length(positions: &[[f64; 3]], faces: &[[u32; 3]]) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for f in faces {
        for i in 0..3 {
            let (a, b) = (f[i], f[(i + 1) % 3]);
            if a != b {
                let l = dist(positions[a as usize], positions[b as usize]);
                if l.is_finite() {
                    sum += l;
                    n += 1;
                }
            }
        }
    }
    if n == 0 {
        0.0
    } else {
        sum / n as f64
    }
}

/// The mesh being repaired, with the input face every face comes from.
struct Work {
    positions: Vec<[f64; 3]>,
    faces: Vec<[u32; 3]>,
    markers: Vec<i32>,
    /// Input face of every face (`u32::MAX` for hole patches).
    origin: Vec<u32>,
    /// Whether the face's orientation is reversed with respect to its input face.
    flipped: Vec<bool>,
}

impl Work {
    fn new(mesh: &SurfaceMesh) -> Self {
        Work {
            positions: mesh.positions.clone(),
            faces: mesh.faces.clone(),
            markers: mesh.markers.clone(),
            origin: (0..mesh.n_faces() as u32).collect(),
            flipped: vec![false; mesh.n_faces()],
        }
    }

    fn triangle(&self, f: usize) -> [[f64; 3]; 3] {
        self.faces[f].map(|v| self.positions[v as usize])
    }

    /// Keep the faces with `keep[f]`, in order. Returns the number removed.
    fn retain(&mut self, keep: &[bool]) -> usize {
        let before = self.faces.len();
        let mut k = 0;
        for (f, &kept) in keep.iter().enumerate().take(before) {
            if kept {
                self.faces[k] = self.faces[f];
                self.markers[k] = self.markers[f];
                self.origin[k] = self.origin[f];
                self.flipped[k] = self.flipped[f];
                k += 1;
            }
        }
        self.faces.truncate(k);
        self.markers.truncate(k);
        self.origin.truncate(k);
        self.flipped.truncate(k);
        before - k
    }

    /// Append a face made from face `f` (same marker, origin and orientation state).
    fn push_like(&mut self, f: usize, face: [u32; 3]) {
        self.faces.push(face);
        self.markers.push(self.markers[f]);
        self.origin.push(self.origin[f]);
        self.flipped.push(self.flipped[f]);
    }

    fn as_mesh(&self) -> SurfaceMesh {
        SurfaceMesh {
            positions: self.positions.clone(),
            faces: self.faces.clone(),
            markers: self.markers.clone(),
            marker_table: Default::default(),
        }
    }

    /// Orient every piece as [`orient`] does.
    fn orient(&mut self, outward: bool) {
        let mesh = self.as_mesh();
        if let Ok((out, _)) = orient(&mesh, &OrientOptions { outward }) {
            for (f, (new, old)) in out.faces.iter().zip(&mesh.faces).enumerate() {
                if new != old {
                    self.faces[f] = *new;
                    self.flipped[f] = !self.flipped[f];
                }
            }
        }
    }

    /// The output mesh (unreferenced vertices dropped, order kept) and the number of faces
    /// whose orientation is reversed with respect to their input face.
    fn into_mesh(self, table: &crate::mesh::MarkerTable) -> (SurfaceMesh, usize) {
        let mut new_id = vec![u32::MAX; self.positions.len()];
        for f in &self.faces {
            for &v in f {
                new_id[v as usize] = 0;
            }
        }
        let mut positions = Vec::new();
        for (v, id) in new_id.iter_mut().enumerate() {
            if *id == 0 {
                *id = positions.len() as u32;
                positions.push(self.positions[v]);
            }
        }
        let faces = self
            .faces
            .iter()
            .map(|f| f.map(|v| new_id[v as usize]))
            .collect();
        let flipped = self
            .flipped
            .iter()
            .zip(&self.origin)
            .filter(|(fl, o)| **fl && **o != u32::MAX)
            .count();
        (
            SurfaceMesh {
                positions,
                faces,
                markers: self.markers,
                marker_table: table.clone(),
            },
            flipped,
        )
    }
}

/// Remove extra same-orientation copies of a face and both faces of oppositely oriented pairs.
/// Returns (extra copies removed, opposite pairs removed).
fn remove_duplicate_faces(w: &mut Work) -> (usize, usize) {
    // (sorted ids, orientation parity, face)
    let mut keyed: Vec<([u32; 3], bool, u32)> = w
        .faces
        .iter()
        .enumerate()
        .map(|(i, f)| {
            let mut k = *f;
            k.sort_unstable();
            // even permutations of the sorted ids are rotations of it
            let even = (0..3).any(|r| [f[r], f[(r + 1) % 3], f[(r + 2) % 3]] == k);
            (k, even, i as u32)
        })
        .collect();
    keyed.sort_unstable();
    let mut keep = vec![true; w.faces.len()];
    let (mut extra, mut walls) = (0, 0);
    let mut i = 0;
    while i < keyed.len() {
        let mut j = i;
        while j < keyed.len() && keyed[j].0 == keyed[i].0 {
            j += 1;
        }
        if j - i > 1 {
            let group = &keyed[i..j];
            let odd: Vec<u32> = group.iter().filter(|g| !g.1).map(|g| g.2).collect();
            let even: Vec<u32> = group.iter().filter(|g| g.1).map(|g| g.2).collect();
            let pairs = odd.len().min(even.len());
            walls += pairs;
            // the majority orientation keeps its first copy when one is left over
            let (major, minor) = if odd.len() > even.len() {
                (odd, even)
            } else {
                (even, odd)
            };
            for &f in &minor {
                keep[f as usize] = false;
            }
            if major.len() == pairs {
                for &f in &major {
                    keep[f as usize] = false;
                }
            } else {
                let first = *major.iter().min().unwrap_or(&major[0]);
                for &f in &major {
                    if f != first {
                        keep[f as usize] = false;
                    }
                }
                extra += major.len() - pairs - 1;
            }
        }
        i = j;
    }
    w.retain(&keep);
    (extra, walls)
}

fn find(parent: &mut [u32], mut x: u32) -> u32 {
    while parent[x as usize] != x {
        let p = parent[x as usize];
        parent[x as usize] = parent[p as usize];
        x = p;
    }
    x
}

/// Vertex-connected component of every face, numbered by first face.
fn face_components(n_vertices: usize, faces: &[[u32; 3]]) -> (Vec<u32>, usize) {
    let mut parent: Vec<u32> = (0..n_vertices as u32).collect();
    for f in faces {
        for i in 0..2 {
            let (a, b) = (find(&mut parent, f[i]), find(&mut parent, f[i + 1]));
            if a != b {
                parent[a.max(b) as usize] = a.min(b);
            }
        }
    }
    let mut id = vec![u32::MAX; n_vertices];
    let mut n = 0;
    let comp = faces
        .iter()
        .map(|f| {
            let r = find(&mut parent, f[0]) as usize;
            if id[r] == u32::MAX {
                id[r] = n;
                n += 1;
            }
            id[r]
        })
        .collect();
    (comp, n as usize)
}

/// Drop components whose area is below `fraction` of the largest one's. Returns (components
/// dropped, their area).
fn drop_tiny_components(w: &mut Work, fraction: f64) -> (usize, f64) {
    let (comp, n) = face_components(w.positions.len(), &w.faces);
    let mut area = vec![0.0f64; n];
    for (f, &c) in comp.iter().enumerate() {
        let [a, b, c3] = w.triangle(f);
        area[c as usize] += triangle_area(a, b, c3);
    }
    let largest = area.iter().cloned().fold(0.0f64, f64::max);
    let tiny: Vec<bool> = area.iter().map(|&a| a < fraction * largest).collect();
    let keep: Vec<bool> = comp.iter().map(|&c| !tiny[c as usize]).collect();
    w.retain(&keep);
    let dropped = tiny.iter().filter(|&&t| t).count();
    let dropped_area = (0..n).filter(|&c| tiny[c]).fold(0.0, |s, c| s + area[c]);
    (dropped, dropped_area)
}

/// Per vertex: whether it is on a rim (a connected set of boundary edges) that lies in a plane
/// within [`RepairOptions::planar_hole_tolerance`] mean rim edge lengths; and the number of such
/// rims. The plane passes through the rim's centroid, normal to the rim's vector area
/// `½ Σ a × b` over its directed boundary edges.
fn planar_rims(mesh: &SurfaceMesh, tolerance: f64) -> (Vec<bool>, usize) {
    let nv = mesh.n_vertices();
    let edges = EdgeTable::of(mesh);
    let mut parent: Vec<u32> = (0..nv as u32).collect();
    let mut boundary: Vec<[u32; 2]> = Vec::new();
    for e in 0..edges.n_edges() {
        if edges.is_boundary(e) {
            let f = edges.faces_of(e)[0] as usize;
            let c = (0..3)
                .find(|&c| edges.face_edges[f][c] == e as u32)
                .unwrap_or(0);
            let t = mesh.faces[f];
            let (a, b) = (t[c], t[(c + 1) % 3]);
            boundary.push([a, b]);
            let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
            if ra != rb {
                parent[ra.max(rb) as usize] = ra.min(rb);
            }
        }
    }
    let mut vector_area = vec![[0.0f64; 3]; nv];
    let mut length = vec![0.0f64; nv];
    let mut n_edges = vec![0usize; nv];
    let mut on_rim = vec![false; nv];
    for &[a, b] in &boundary {
        let r = find(&mut parent, a) as usize;
        let (pa, pb) = (mesh.positions[a as usize], mesh.positions[b as usize]);
        let x = cross(pa, pb);
        for k in 0..3 {
            vector_area[r][k] += x[k] / 2.0;
        }
        length[r] += dist(pa, pb);
        n_edges[r] += 1;
        on_rim[a as usize] = true;
        on_rim[b as usize] = true;
    }
    let mut centroid = vec![[0.0f64; 3]; nv];
    let mut count = vec![0usize; nv];
    let rim: Vec<u32> = (0..nv as u32).filter(|&v| on_rim[v as usize]).collect();
    for &v in &rim {
        let r = find(&mut parent, v) as usize;
        let p = mesh.positions[v as usize];
        centroid[r] = [
            centroid[r][0] + p[0],
            centroid[r][1] + p[1],
            centroid[r][2] + p[2],
        ];
        count[r] += 1;
    }
    let mut off_plane = vec![0.0f64; nv];
    for &v in &rim {
        let r = find(&mut parent, v) as usize;
        let c = centroid[r].map(|x| x / count[r] as f64);
        let n = vector_area[r];
        let len = dot(n, n).sqrt();
        let d = if len > 0.0 {
            dot(sub(mesh.positions[v as usize], c), n).abs() / len
        } else {
            f64::INFINITY
        };
        off_plane[r] = off_plane[r].max(d);
    }
    let planar_root: Vec<bool> = (0..nv)
        .map(|r| n_edges[r] > 0 && off_plane[r] <= tolerance * length[r] / n_edges[r] as f64)
        .collect();
    let n_planar = planar_root.iter().filter(|&&p| p).count();
    let planar = (0..nv)
        .map(|v| on_rim[v] && planar_root[find(&mut parent, v as u32) as usize])
        .collect();
    (planar, n_planar)
}

/// Fill the holes: faired patches ([`RepairOptions::holes`]) except on planar rims
/// ([`RepairOptions::flat_planar_holes`]), which get flat (refined, not faired) patches: a
/// faired patch would bulge there to meet the cut walls tangentially. Returns the filled mesh,
/// the report and the number of planar rims filled flat.
fn fill_with_flat_planar_holes(
    mesh: &SurfaceMesh,
    options: &RepairOptions,
) -> Result<(SurfaceMesh, FillHolesReport, usize)> {
    let flat = FillHolesOptions {
        patch: PatchShape::Refined,
        ..options.holes.clone()
    };
    if !options.flat_planar_holes || options.holes.patch != PatchShape::Faired {
        let (filled, holes) = fill_holes(mesh, &options.holes)?;
        return Ok((filled, holes, 0));
    }
    let (planar, n_planar) = planar_rims(mesh, options.planar_hole_tolerance);
    let (n_faces, n_vertices) = (mesh.n_faces(), mesh.n_vertices());
    let edges = EdgeTable::of(mesh);
    let all_planar = (0..edges.n_edges())
        .filter(|&e| edges.is_boundary(e))
        .all(|e| planar[edges.edges[e][0] as usize]);
    if n_planar == 0 || all_planar {
        let shape = if n_planar == 0 { &options.holes } else { &flat };
        let (filled, holes) = fill_holes(mesh, shape)?;
        let n = if n_planar == 0 {
            0
        } else {
            n_planar.min(holes.holes_filled)
        };
        return Ok((filled, holes, n));
    }
    // both kinds: fill all faired, take the patches on planar rims out and fill those flat
    let (filled, holes) = fill_holes(mesh, &options.holes)?;
    let mut parent: Vec<u32> = (0..filled.n_vertices() as u32).collect();
    for f in &filled.faces[n_faces..] {
        for i in 0..2 {
            let (a, b) = (find(&mut parent, f[i]), find(&mut parent, f[i + 1]));
            if a != b {
                parent[a.max(b) as usize] = a.min(b);
            }
        }
    }
    let mut patch_planar = vec![false; filled.n_vertices()];
    for (v, &p) in planar.iter().enumerate() {
        if p {
            patch_planar[find(&mut parent, v as u32) as usize] = true;
        }
    }
    let mut partial = filled.clone();
    partial.faces.truncate(n_faces);
    partial.markers.truncate(n_faces);
    for f in n_faces..filled.n_faces() {
        if !patch_planar[find(&mut parent, filled.faces[f][0]) as usize] {
            partial.faces.push(filled.faces[f]);
            partial.markers.push(filled.markers[f]);
        }
    }
    let (refilled, second) = fill_holes(&partial, &flat)?;
    let mut used = vec![false; refilled.n_vertices()];
    for f in &refilled.faces {
        for &v in f {
            used[v as usize] = true;
        }
    }
    let refilled_holes = second.holes_filled;
    let combined = FillHolesReport {
        holes_found: holes.holes_found,
        // pass 2 finds the holes taken out and again those pass 1 skipped
        holes_filled: (holes.holes_filled + refilled_holes)
            .saturating_sub(second.holes_found.saturating_sub(holes.holes_skipped.len())),
        holes_skipped: second.holes_skipped,
        faces_added: refilled.n_faces() - n_faces,
        vertices_added: used[n_vertices..].iter().filter(|&&u| u).count(),
    };
    Ok((refilled, combined, n_planar.min(refilled_holes)))
}

/// Fill the holes, then undo the patches of open sheets (or drop the sheets).
fn fill_and_find_sheets(
    w: &mut Work,
    options: &RepairOptions,
) -> Result<(FillHolesReport, Vec<OpenSheet>, usize)> {
    let mesh = w.as_mesh();
    let n_before = mesh.n_faces();
    let (filled, holes, planar) = fill_with_flat_planar_holes(&mesh, options)?;
    if holes.holes_filled == 0 {
        return Ok((holes, Vec::new(), 0));
    }
    let (comp, n) = face_components(filled.n_vertices(), &filled.faces);
    // boundary edges per component before and after filling
    let boundary_per_component = |faces: &[[u32; 3]]| {
        let edges = EdgeTable::build(faces);
        let mut count = vec![0usize; n];
        for e in 0..edges.n_edges() {
            if edges.is_boundary(e) {
                count[comp[edges.faces_of(e)[0] as usize] as usize] += 1;
            }
        }
        count
    };
    let open_before = boundary_per_component(&filled.faces[..n_before]);
    let open_after = boundary_per_component(&filled.faces);
    let centre = filled.bounding_box_centre();
    let mut volume = vec![0.0f64; n];
    let mut area = vec![0.0f64; n];
    let mut edge_sum = vec![0.0f64; n];
    let mut n_faces = vec![0usize; n];
    let mut filled_area = vec![0.0f64; n];
    for (f, &c) in comp.iter().enumerate() {
        let c = c as usize;
        let t = filled.triangle(f);
        volume[c] += signed_volume_about(centre, t[0], t[1], t[2]);
        filled_area[c] += triangle_area(t[0], t[1], t[2]);
        if f < n_before {
            area[c] += triangle_area(t[0], t[1], t[2]);
            edge_sum[c] += (0..3).map(|i| dist(t[i], t[(i + 1) % 3])).sum::<f64>();
            n_faces[c] += 1;
        }
    }
    let mut sheet = vec![false; n];
    let mut thickness = vec![0.0f64; n];
    let mut sphericity = vec![0.0f64; n];
    for c in 0..n {
        if open_before[c] == 0
            || open_after[c] != 0
            || n_faces[c] == 0
            || area[c].is_nan()
            || area[c] <= 0.0
        {
            continue;
        }
        let mean_edge = edge_sum[c] / (3 * n_faces[c]) as f64;
        thickness[c] = volume[c].abs() / area[c] / mean_edge;
        sphericity[c] =
            36.0 * std::f64::consts::PI * volume[c] * volume[c] / filled_area[c].powi(3);
        sheet[c] = thickness[c] < options.open_sheet_thickness
            && sphericity[c] < options.open_sheet_sphericity;
    }
    let drop = options.open_sheets == OpenSheets::Drop;
    w.positions = filled.positions.clone();
    let keep: Vec<bool> = (0..n_before)
        .map(|f| !(drop && sheet[comp[f] as usize]))
        .collect();
    for f in n_before..filled.n_faces() {
        if !sheet[comp[f] as usize] {
            w.faces.push(filled.faces[f]);
            w.markers.push(filled.markers[f]);
            w.origin.push(u32::MAX);
            w.flipped.push(false);
        }
    }
    let mut keep = keep;
    keep.resize(w.faces.len(), true);
    // component of every face kept, to list the sheets' faces in the new numbering
    let mut kept_comp = Vec::with_capacity(w.faces.len());
    kept_comp.extend((0..n_before).filter(|&f| keep[f]).map(|f| comp[f]));
    kept_comp.extend(
        (n_before..filled.n_faces())
            .filter(|&f| !sheet[comp[f] as usize])
            .map(|f| comp[f]),
    );
    w.retain(&keep);
    let sheets = (0..n)
        .filter(|&c| sheet[c])
        .map(|c| OpenSheet {
            n_faces: n_faces[c],
            area: area[c],
            n_boundary_edges: open_before[c],
            thickness: thickness[c],
            sphericity: sphericity[c],
            dropped: drop,
            faces: if drop {
                Vec::new()
            } else {
                (0..kept_comp.len() as u32)
                    .filter(|&f| kept_comp[f as usize] == c as u32)
                    .collect()
            },
        })
        .collect();
    Ok((holes, sheets, planar))
}

/// Options of [`orient`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct OrientOptions {
    /// Turn closed pieces so that their normals point out of the enclosed volume (positive signed
    /// volume). Default true. Open pieces keep the orientation most of their faces had.
    pub outward: bool,
}

impl Default for OrientOptions {
    fn default() -> Self {
        OrientOptions { outward: true }
    }
}

/// What [`orient`] did.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct OrientReport {
    /// Faces whose vertex order was reversed.
    pub faces_flipped: usize,
    /// Edge-connected pieces (connected through edges with exactly two faces).
    pub pieces: usize,
    /// Pieces that cannot be oriented (Möbius-like); their faces are left as they were.
    pub non_orientable_pieces: usize,
}

/// Orient every edge-connected piece consistently; closed pieces outward (see [`OrientOptions`]).
///
/// Pieces are connected through edges with exactly two faces, so a non-manifold edge separates
/// pieces. Markers and the marker table are kept; vertices are untouched.
///
/// # Errors
/// [`crate::Error::IndexOutOfRange`] / [`crate::Error::InvalidMesh`] from
/// [`SurfaceMesh::check_indices`].
///
/// # Examples
/// ```
/// use cellmesh_core::algo::repair::{orient, OrientOptions};
/// let mut m = cellmesh_core::shapes::icosphere(1.0, 1);
/// for f in &mut m.faces { f.swap(1, 2); } // inside out
/// let (out, report) = orient(&m, &OrientOptions::default()).unwrap();
/// assert_eq!(report.faces_flipped, 80);
/// assert_eq!(out, cellmesh_core::shapes::icosphere(1.0, 1));
/// ```
pub fn orient(mesh: &SurfaceMesh, options: &OrientOptions) -> Result<(SurfaceMesh, OrientReport)> {
    mesh.check_indices()?;
    let edges = EdgeTable::of(mesh);
    let (mut flip, piece, orientable, _) = orient_pieces(&mesh.faces, &edges);
    let n_pieces = orientable.len();
    // closed pieces: every edge of the piece has exactly two faces
    let mut closed = vec![true; n_pieces];
    for e in 0..edges.n_edges() {
        if edges.valence(e) != 2 {
            for &f in edges.faces_of(e) {
                closed[piece[f as usize] as usize] = false;
            }
        }
    }
    let centre = mesh.bounding_box_centre();
    let mut volume = vec![0.0f64; n_pieces];
    let mut flipped_count = vec![0usize; n_pieces];
    let mut size = vec![0usize; n_pieces];
    for (fi, f) in mesh.faces.iter().enumerate() {
        let p = piece[fi] as usize;
        let [a, b, c] = [0, 1, 2].map(|k| mesh.positions[f[k] as usize]);
        let v = signed_volume_about(centre, a, b, c);
        volume[p] += if flip[fi] { -v } else { v };
        flipped_count[p] += flip[fi] as usize;
        size[p] += 1;
    }
    // per piece, whether to reverse the whole propagated orientation
    let reverse: Vec<bool> = (0..n_pieces)
        .map(|p| {
            if !orientable[p] {
                false
            } else if options.outward && closed[p] {
                volume[p] < 0.0
            } else {
                2 * flipped_count[p] > size[p]
            }
        })
        .collect();
    let mut out = mesh.clone();
    let mut report = OrientReport {
        pieces: n_pieces,
        non_orientable_pieces: orientable.iter().filter(|o| !**o).count(),
        ..Default::default()
    };
    for (fi, f) in out.faces.iter_mut().enumerate() {
        let p = piece[fi] as usize;
        if !orientable[p] {
            flip[fi] = false;
        }
        if flip[fi] ^ reverse[p] && orientable[p] {
            f.swap(1, 2);
            report.faces_flipped += 1;
        }
    }
    Ok((out, report))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::algo::validate::analyze;
    use crate::shapes;

    #[test]
    fn scrambled_torus_becomes_consistent_and_outward() {
        let t = shapes::torus(2.0, 0.5, 24, 12);
        let mut m = t.clone();
        for (i, f) in m.faces.iter_mut().enumerate() {
            if i % 3 == 0 {
                f.swap(0, 1);
            }
        }
        assert!(analyze(&m).unwrap().n_inconsistently_oriented_edges > 0);
        let (out, r) = orient(&m, &OrientOptions::default()).unwrap();
        let same_up_to_rotation =
            |a: [u32; 3], b: [u32; 3]| (0..3).any(|k| a == [b[k], b[(k + 1) % 3], b[(k + 2) % 3]]);
        assert!(out
            .faces
            .iter()
            .zip(&t.faces)
            .all(|(a, b)| same_up_to_rotation(*a, *b)));
        assert_eq!(r.faces_flipped, t.n_faces().div_ceil(3));
        assert_eq!(analyze(&out).unwrap().n_inconsistently_oriented_edges, 0);
    }

    #[test]
    fn open_piece_keeps_majority_orientation() {
        let c = shapes::open_cone(1.0, 1.0, 10);
        let mut m = c.clone();
        m.faces[3].swap(1, 2);
        let (out, r) = orient(&m, &OrientOptions::default()).unwrap();
        assert_eq!(out, c);
        assert_eq!(r.faces_flipped, 1);
    }
}
