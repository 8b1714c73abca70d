//! Conditioning operations (GAMer's algorithms and hole filling), exposed to Python.
//!
//! Each function takes the mesh arrays and keyword options, releases the GIL around one core
//! call, and returns `(vertices, faces, markers, report)` with the report as a dict of the core
//! report's fields (the Python layer turns it into a typed dataclass).

use cellmesh_core::algo::{decimation, flips, holes, refinement, repair, smoothing};
use cellmesh_core::Error;
use numpy::{PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert::{
    choice, fields_dict, mask, mesh_out, run_surface_op, run_surface_op_with, surface_fn, surface_in,
    MeshOut,
};
use crate::error::IntoPyResult;

surface_fn! {
    /// refine(vertices, faces, markers, *, faces_mask, max_edge_length, max_rounds, placement, two_split)
    #[pyo3(signature = (vertices, faces, markers, *, faces_mask=None, max_edge_length=None, max_rounds=16, placement="butterfly", two_split="best_diagonal"))]
    fn refine<'py>(
        py,
        mesh,
        faces_mask: Option<PyReadonlyArray1<'py, bool>>,
        max_edge_length: Option<f64>,
        max_rounds: usize,
        placement: &str,
        two_split: &str,
    ) -> PyResult<MeshOut<'py>> {
        use refinement::{Placement, TwoSplitRule};
        let placement = choice(
            "placement",
            placement,
            &[("butterfly", Placement::Butterfly), ("midpoint", Placement::Midpoint)],
        );
        let two_split = choice(
            "two_split",
            two_split,
            &[("best_diagonal", TwoSplitRule::BestDiagonal), ("promote", TwoSplitRule::Promote)],
        );
        let options = refinement::RefineOptions {
            faces: mask(faces_mask),
            max_edge_length,
            max_rounds,
            placement: placement.into_py_result(py)?,
            two_split: two_split.into_py_result(py)?,
        };
        run_surface_op(py, || refinement::refine(&mesh, &options))
    }
}

surface_fn! {
    /// fill_holes(vertices, faces, markers, *, max_loop_edges, max_hole_diameter, marker, patch)
    ///
    /// `marker` is an int, or None for "the most common marker of the rim".
    #[pyo3(signature = (vertices, faces, markers, *, max_loop_edges=None, max_hole_diameter=None, marker=Some(0), patch="faired"))]
    fn fill_holes<'py>(
        py,
        mesh,
        max_loop_edges: Option<usize>,
        max_hole_diameter: Option<f64>,
        marker: Option<i32>,
        patch: &str,
    ) -> PyResult<MeshOut<'py>> {
        use holes::PatchShape;
        let patch = choice(
            "patch",
            patch,
            &[
                ("faired", PatchShape::Faired),
                ("refined", PatchShape::Refined),
                ("triangulation", PatchShape::Triangulation),
            ],
        );
        let options = holes::FillHolesOptions {
            max_loop_edges,
            max_hole_diameter,
            marker: marker.map_or(holes::FillMarker::FromNeighbours, holes::FillMarker::Fixed),
            patch: patch.into_py_result(py)?,
        };
        // holes_skipped as (n_edges, diameter, reason) tuples, as the Python layer documents them
        run_surface_op_with(
            py,
            || holes::fill_holes(&mesh, &options),
            |py, r| {
                let d = fields_dict!(py, r; holes_found, holes_filled, faces_added, vertices_added);
                let skipped: Vec<(usize, f64, String)> = r
                    .holes_skipped
                    .iter()
                    .map(|s| (s.n_edges, s.diameter, format!("{:?}", s.reason)))
                    .collect();
                d.set_item("holes_skipped", skipped)?;
                Ok(d)
            },
        )
    }
}

surface_fn! {
    /// flip_edges(vertices, faces, markers, *, criterion, max_sweeps, feature_angle_deg, max_normal_change_deg, vertex_mask)
    #[pyo3(signature = (vertices, faces, markers, *, criterion="max_min_angle", max_sweeps=10, feature_angle_deg=Some(60.0), max_normal_change_deg=30.0, vertex_mask=None))]
    fn flip_edges<'py>(
        py,
        mesh,
        criterion: &str,
        max_sweeps: usize,
        feature_angle_deg: Option<f64>,
        max_normal_change_deg: f64,
        vertex_mask: Option<PyReadonlyArray1<'py, bool>>,
    ) -> PyResult<MeshOut<'py>> {
        use flips::FlipCriterion;
        let criterion = choice(
            "criterion",
            criterion,
            &[("max_min_angle", FlipCriterion::MaxMinAngle), ("delaunay", FlipCriterion::Delaunay)],
        );
        let options = flips::FlipOptions {
            criterion: criterion.into_py_result(py)?,
            max_sweeps,
            feature_angle_deg,
            max_normal_change_deg,
            vertex_mask: mask(vertex_mask),
            ..Default::default()
        };
        run_surface_op(py, || flips::flip_edges(&mesh, &options))
    }
}

fn boundary_mode(s: &str) -> Result<smoothing::BoundaryMode, Error> {
    use smoothing::BoundaryMode;
    choice("boundary", s, &[("slide", BoundaryMode::Slide), ("fixed", BoundaryMode::Fixed)])
}

fn smooth_report<'py>(py: Python<'py>, r: &smoothing::SmoothReport) -> PyResult<Bound<'py, PyDict>> {
    Ok(fields_dict!(py, r;
        iterations, flips, max_displacement, vertices_moved, skipped_fold, skipped_degenerate,
        skipped_angle, fixed_vertices, curve_vertices, flips_skipped_nonmanifold,
        closed_components, max_volume_change, volume_corrections_skipped))
}

surface_fn! {
    /// smooth(vertices, faces, markers, *, iterations, rings, lst_damping, flips, feature_angle_deg, boundary, vertex_mask)
    #[pyo3(signature = (vertices, faces, markers, *, iterations=10, rings=2, lst_damping=true, flips=true, feature_angle_deg=None, boundary="slide", vertex_mask=None, preserve_volume=true, guard_min_angle=true))]
    fn smooth<'py>(
        py,
        mesh,
        iterations: usize,
        rings: usize,
        lst_damping: bool,
        flips: bool,
        feature_angle_deg: Option<f64>,
        boundary: &str,
        vertex_mask: Option<PyReadonlyArray1<'py, bool>>,
        preserve_volume: bool,
        guard_min_angle: bool,
    ) -> PyResult<MeshOut<'py>> {
        let options = smoothing::SmoothOptions {
            preserve_volume,
            guard_min_angle,
            iterations,
            rings,
            lst_damping,
            flips,
            feature_angle_deg,
            boundary: boundary_mode(boundary).into_py_result(py)?,
            vertex_mask: mask(vertex_mask),
            ..Default::default()
        };
        run_surface_op_with(py, || smoothing::smooth(&mesh, &options), smooth_report)
    }
}

surface_fn! {
    /// smooth_normals(vertices, faces, markers, *, iterations, k, boundary, vertex_mask)
    #[pyo3(signature = (vertices, faces, markers, *, iterations=1, k=1.0, boundary="slide", vertex_mask=None, preserve_volume=true, guard_min_angle=true))]
    fn smooth_normals<'py>(
        py,
        mesh,
        iterations: usize,
        k: f64,
        boundary: &str,
        vertex_mask: Option<PyReadonlyArray1<'py, bool>>,
        preserve_volume: bool,
        guard_min_angle: bool,
    ) -> PyResult<MeshOut<'py>> {
        let options = smoothing::NormalSmoothOptions {
            preserve_volume,
            guard_min_angle,
            iterations,
            k,
            boundary: boundary_mode(boundary).into_py_result(py)?,
            vertex_mask: mask(vertex_mask),
            ..Default::default()
        };
        run_surface_op_with(py, || smoothing::smooth_normals(&mesh, &options), smooth_report)
    }
}

surface_fn! {
    /// decimate(vertices, faces, markers, *, flatness, edge_length_ratio, selection, rings,
    ///          target_ratio, target_faces, iterations, max_normal_deviation_deg, smooth_after)
    #[pyo3(signature = (vertices, faces, markers, *, flatness=None, edge_length_ratio=None, selection="all", rings=2, target_ratio=None, target_faces=None, iterations=1, max_normal_deviation_deg=90.0, smooth_after=true, vertex_mask=None))]
    fn decimate<'py>(
        py,
        mesh,
        flatness: Option<f64>,
        edge_length_ratio: Option<f64>,
        selection: &str,
        rings: usize,
        target_ratio: Option<f64>,
        target_faces: Option<usize>,
        iterations: usize,
        max_normal_deviation_deg: f64,
        smooth_after: bool,
        vertex_mask: Option<PyReadonlyArray1<'py, bool>>,
    ) -> PyResult<MeshOut<'py>> {
        use decimation::Selection;
        let selection = choice("selection", selection, &[("all", Selection::All), ("any", Selection::Any)])
            .into_py_result(py)?;
        let target = match (target_ratio, target_faces) {
            (Some(_), Some(_)) => Err(Error::InvalidArgument(
                "give target_ratio or target_faces, not both".into(),
            ))
            .into_py_result(py)?,
            (Some(r), None) => Some(decimation::Target::Ratio(r)),
            (None, Some(n)) => Some(decimation::Target::Faces(n)),
            (None, None) => None,
        };
        let options = decimation::DecimateOptions {
            flatness,
            edge_length_ratio,
            selection,
            rings,
            target,
            iterations,
            max_normal_deviation_deg,
            smooth_after,
            vertex_mask: mask(vertex_mask),
        };
        run_surface_op(py, || decimation::decimate(&mesh, &options))
    }
}

surface_fn! {
    /// orient(vertices, faces, markers, *, outward) -> (vertices, faces, markers, report)
    #[pyo3(signature = (vertices, faces, markers, *, outward=true))]
    fn orient<'py>(py, mesh, outward: bool) -> PyResult<MeshOut<'py>> {
        let options = repair::OrientOptions { outward };
        run_surface_op_with(
            py,
            || repair::orient(&mesh, &options),
            |py, r| Ok(fields_dict!(py, r; faces_flipped, pieces, non_orientable_pieces)),
        )
    }
}

/// restore_volumes(vertices, faces, markers, ref_vertices, ref_faces, ref_markers) -> (vertices, faces, markers, report)
///
/// Offset the closed components of the first mesh along their normals so that their enclosed
/// volumes equal those of the matching closed components of the reference mesh.
#[pyfunction]
#[allow(clippy::too_many_arguments)]
pub fn restore_volumes<'py>(
    py: Python<'py>,
    vertices: PyReadonlyArray2<'py, f64>,
    faces: PyReadonlyArray2<'py, u32>,
    markers: PyReadonlyArray1<'py, i32>,
    ref_vertices: PyReadonlyArray2<'py, f64>,
    ref_faces: PyReadonlyArray2<'py, u32>,
    ref_markers: PyReadonlyArray1<'py, i32>,
) -> PyResult<MeshOut<'py>> {
    let mut mesh = surface_in(py, &vertices, &faces, &markers)?;
    let reference = surface_in(py, &ref_vertices, &ref_faces, &ref_markers)?;
    let r = py
        .detach(|| smoothing::restore_volumes(&mut mesh, &reference))
        .into_py_result(py)?;
    let d = fields_dict!(py, r;
        closed_components, max_volume_change_before, max_volume_change, corrections_skipped,
        vertices_moved, max_displacement);
    Ok(mesh_out(py, mesh, d))
}
