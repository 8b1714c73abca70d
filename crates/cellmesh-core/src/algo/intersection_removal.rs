//! Removal of self-intersections and separation of touching or crossing components.
//!
//! (Implementation being written; the public API below is stable.)

use crate::algo::holes::{FillHolesOptions, FillMarker, PatchShape};
use crate::error::{Error, Result};
use crate::mesh::SurfaceMesh;

/// Which face pairs count as intersecting.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Detection {
    /// Exactly the rules of [`crate::algo::intersection::self_intersecting_pairs`] (MeshLab's).
    MeshLab,
    /// MeshLab's rules, plus faces sharing no vertex whose closed boxes only touch (e.g. two
    /// coplanar faces in one axis-aligned plane) and whose closed triangles meet. TetGen rejects
    /// those too. The default.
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
    /// Default [`ComponentContacts::Separate`].
    pub contacts: ComponentContacts,
    /// Gap between separated components as a fraction of the local mean edge length. Default 0.1.
    pub gap: f64,
    /// Default [`Detection::Strict`].
    pub detection: Detection,
    /// How removed regions are re-triangulated. Default: faired patches
    /// ([`PatchShape::Faired`]) taking the marker of the neighbouring faces
    /// ([`FillMarker::FromNeighbours`]).
    pub fill: FillHolesOptions,
}

impl Default for IntersectionRemovalOptions {
    fn default() -> Self {
        IntersectionRemovalOptions {
            max_rounds: 30,
            initial_ring: 1,
            max_ring: 8,
            max_region_fraction: 0.25,
            contacts: ComponentContacts::Separate,
            gap: 0.1,
            detection: Detection::Strict,
            fill: FillHolesOptions {
                marker: FillMarker::FromNeighbours,
                patch: PatchShape::Faired,
                ..Default::default()
            },
        }
    }
}

/// One pair of components pulled apart.
#[derive(Debug, Clone, PartialEq)]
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
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UnresolvedReason {
    /// Removing the region needed would take more than `max_region_fraction` of the component.
    RegionTooLarge,
    /// Contacts between components are kept ([`ComponentContacts::Keep`]).
    ContactsKept,
    /// Moving vertices apart did not separate the components.
    SeparationFailed,
    /// `max_rounds` ran out.
    OutOfRounds,
}

/// An intersecting pair left in the output.
#[derive(Debug, Clone, PartialEq)]
pub struct Unresolved {
    /// Face ids in the output mesh.
    pub faces: [u32; 2],
    /// Their components (numbered as in the input).
    pub components: [u32; 2],
    pub reason: UnresolvedReason,
}

/// What [`remove_self_intersections`] did.
#[derive(Debug, Clone, PartialEq, Default)]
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
}

/// Remove self-intersections and separate touching components.
pub fn remove_self_intersections(
    mesh: &SurfaceMesh,
    options: &IntersectionRemovalOptions,
) -> Result<(SurfaceMesh, IntersectionRemovalReport)> {
    let _ = options;
    mesh.check_indices()?;
    Err(Error::InvalidArgument("remove_self_intersections: being written".into()))
}
