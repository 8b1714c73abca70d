//! Repair, self-intersection removal and remeshing, exposed to Python.
//!
//! Each function takes the mesh arrays and keyword options, builds the core options struct from
//! its `Default` (so a new core option never breaks the binding), releases the GIL around one
//! core call, and returns `(vertices, faces, markers, report)` with the core report converted to
//! a dict through serde (the Python layer turns it into its typed dataclass).

use cellmesh_core::algo::holes::FillMarker;
use cellmesh_core::algo::intersection_removal::{
    self as ir, ComponentContacts, IntersectionRemovalOptions,
};
use cellmesh_core::algo::remeshing::{self, RemeshOptions};
use cellmesh_core::algo::repair::{self as core_repair, OpenSheets, RepairOptions};
use pyo3::prelude::*;

use crate::convert::{choice, run_surface_op, surface_fn, MeshOut};
use crate::error::IntoPyResult;

fn fill_marker(marker: Option<i32>) -> FillMarker {
    match marker {
        Some(m) => FillMarker::Fixed(m),
        None => FillMarker::FromNeighbours,
    }
}

fn contacts(separate: bool) -> ComponentContacts {
    if separate {
        ComponentContacts::Separate
    } else {
        ComponentContacts::Keep
    }
}

surface_fn! {
    /// repair(vertices, faces, markers, *, weld_tolerance, min_component_area, fill_holes,
    /// hole_marker, open_sheets, open_sheet_thickness, remove_self_intersections,
    /// separate_components, gap) -> (vertices, faces, markers, report)
    #[pyo3(signature = (vertices, faces, markers, *, weld_tolerance=None, min_component_area=None, fill_holes=true, hole_marker=None, open_sheets="keep", open_sheet_thickness=None, remove_self_intersections=true, separate_components=true, gap=None))]
    fn repair<'py>(
        py,
        mesh,
        weld_tolerance: Option<f64>,
        min_component_area: Option<f64>,
        fill_holes: bool,
        hole_marker: Option<i32>,
        open_sheets: &str,
        open_sheet_thickness: Option<f64>,
        remove_self_intersections: bool,
        separate_components: bool,
        gap: Option<f64>,
    ) -> PyResult<MeshOut<'py>> {
        let d = RepairOptions::default();
        let open_sheets = choice(
            "open_sheets",
            open_sheets,
            &[("keep", OpenSheets::Keep), ("drop", OpenSheets::Drop)],
        )
        .into_py_result(py)?;
        let mut holes = d.holes.clone();
        holes.marker = fill_marker(hole_marker);
        let intersection_removal = IntersectionRemovalOptions {
            contacts: contacts(separate_components),
            gap: gap.unwrap_or(d.intersection_removal.gap),
            ..d.intersection_removal.clone()
        };
        let options = RepairOptions {
            weld_tolerance: weld_tolerance.unwrap_or(d.weld_tolerance),
            min_component_area: min_component_area.unwrap_or(d.min_component_area),
            fill_holes,
            holes,
            open_sheets,
            open_sheet_thickness: open_sheet_thickness.unwrap_or(d.open_sheet_thickness),
            remove_self_intersections,
            intersection_removal,
            ..d
        };
        run_surface_op(py, || core_repair::repair(&mesh, &options))
    }
}

surface_fn! {
    /// remove_self_intersections(vertices, faces, markers, *, separate_components, gap, max_rounds,
    /// patch_marker, keep_handles) -> (vertices, faces, markers, report)
    #[pyo3(signature = (vertices, faces, markers, *, separate_components=true, gap=None, max_rounds=None, patch_marker=None, keep_handles=false))]
    fn remove_self_intersections<'py>(
        py,
        mesh,
        separate_components: bool,
        gap: Option<f64>,
        max_rounds: Option<usize>,
        patch_marker: Option<i32>,
        keep_handles: bool,
    ) -> PyResult<MeshOut<'py>> {
        let d = IntersectionRemovalOptions::default();
        let mut fill = d.fill.clone();
        fill.marker = fill_marker(patch_marker);
        let options = IntersectionRemovalOptions {
            contacts: contacts(separate_components),
            gap: gap.unwrap_or(d.gap),
            max_rounds: max_rounds.unwrap_or(d.max_rounds),
            fill,
            bridge_handles: keep_handles,
            ..d
        };
        run_surface_op(py, || ir::remove_self_intersections(&mesh, &options))
    }
}

surface_fn! {
    /// remesh(vertices, faces, markers, *, target_edge_length, adaptive, tolerance, iterations,
    /// min_angle, feature_angle, adaptive_min_ratio, smoothing_iterations, repair_rounds,
    /// min_marker_width) -> (vertices, faces, markers, report)
    #[pyo3(signature = (vertices, faces, markers, *, target_edge_length=None, adaptive=false, tolerance=None, iterations=None, min_angle=None, feature_angle=None, adaptive_min_ratio=None, smoothing_iterations=None, repair_rounds=None, min_marker_width=None))]
    fn remesh<'py>(
        py,
        mesh,
        target_edge_length: Option<f64>,
        adaptive: bool,
        tolerance: Option<f64>,
        iterations: Option<usize>,
        min_angle: Option<f64>,
        feature_angle: Option<f64>,
        adaptive_min_ratio: Option<f64>,
        smoothing_iterations: Option<usize>,
        repair_rounds: Option<usize>,
        min_marker_width: Option<f64>,
    ) -> PyResult<MeshOut<'py>> {
        let d = RemeshOptions::default();
        let options = RemeshOptions {
            target_edge_length,
            adaptive,
            tolerance,
            iterations: iterations.or(d.iterations),
            min_angle: min_angle.unwrap_or(d.min_angle),
            feature_angle: feature_angle.or(d.feature_angle),
            adaptive_min_ratio: adaptive_min_ratio.unwrap_or(d.adaptive_min_ratio),
            smoothing_iterations: smoothing_iterations.unwrap_or(d.smoothing_iterations),
            repair_rounds: repair_rounds.unwrap_or(d.repair_rounds),
            min_marker_width: min_marker_width.unwrap_or(d.min_marker_width),
            ..d
        };
        run_surface_op(py, || remeshing::remesh(&mesh, &options))
    }
}
