//! Conditioning operations (GAMer's algorithms and hole filling), exposed to Python.
//!
//! Each function takes the mesh arrays and keyword options, releases the GIL around one core
//! call, and returns `(vertices, faces, markers, report)` with the report as a dict of the core
//! report's fields (the Python layer turns it into a typed dataclass).

use cellmesh_core::algo::{decimation, flips, holes, refinement, repair, smoothing};
use cellmesh_core::{Error, SurfaceMesh};
use numpy::{PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert::{array1, array2, surface_from};
use crate::error::IntoPyResult;

pub type MeshOut<'py> = (
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<u32>>,
    Bound<'py, PyArray1<i32>>,
    Bound<'py, PyDict>,
);

pub fn mesh_out<'py>(
    py: Python<'py>,
    m: SurfaceMesh,
    report: Bound<'py, PyDict>,
) -> MeshOut<'py> {
    (array2(py, m.positions), array2(py, m.faces), array1(py, m.markers), report)
}

pub fn mask(m: Option<PyReadonlyArray1<'_, bool>>) -> Option<Vec<bool>> {
    m.map(|a| a.as_array().iter().copied().collect())
}

fn bad(msg: String) -> Error {
    Error::InvalidArgument(msg)
}

/// refine(vertices, faces, markers, *, faces_mask, max_edge_length, max_rounds, placement, two_split)
#[pyfunction]
#[pyo3(signature = (vertices, faces, markers, *, faces_mask=None, max_edge_length=None, max_rounds=16, placement="butterfly", two_split="best_diagonal"))]
#[allow(clippy::too_many_arguments)]
pub fn refine<'py>(
    py: Python<'py>,
    vertices: PyReadonlyArray2<'py, f64>,
    faces: PyReadonlyArray2<'py, u32>,
    markers: PyReadonlyArray1<'py, i32>,
    faces_mask: Option<PyReadonlyArray1<'py, bool>>,
    max_edge_length: Option<f64>,
    max_rounds: usize,
    placement: &str,
    two_split: &str,
) -> PyResult<MeshOut<'py>> {
    let mesh = surface_from(&vertices, &faces, &markers).into_py_result(py)?;
    let placement = match placement {
        "butterfly" => Ok(refinement::Placement::Butterfly),
        "midpoint" => Ok(refinement::Placement::Midpoint),
        o => Err(bad(format!("placement must be 'butterfly' or 'midpoint', not {o:?}"))),
    }
    .into_py_result(py)?;
    let two_split = match two_split {
        "best_diagonal" => Ok(refinement::TwoSplitRule::BestDiagonal),
        "promote" => Ok(refinement::TwoSplitRule::Promote),
        o => Err(bad(format!("two_split must be 'best_diagonal' or 'promote', not {o:?}"))),
    }
    .into_py_result(py)?;
    let options = refinement::RefineOptions {
        faces: mask(faces_mask),
        max_edge_length,
        max_rounds,
        placement,
        two_split,
    };
    let (out, r) = py
        .detach(|| refinement::refine(&mesh, &options))
        .into_py_result(py)?;
    let d = PyDict::new(py);
    d.set_item("faces_before", r.faces_before)?;
    d.set_item("faces_after", r.faces_after)?;
    d.set_item("vertices_added", r.vertices_added)?;
    d.set_item("rounds", r.rounds)?;
    d.set_item("longest_edge", r.longest_edge)?;
    Ok(mesh_out(py, out, d))
}

/// fill_holes(vertices, faces, markers, *, max_loop_edges, max_hole_diameter, marker, patch)
///
/// `marker` is an int, or None for "the most common marker of the rim".
#[pyfunction]
#[pyo3(signature = (vertices, faces, markers, *, max_loop_edges=None, max_hole_diameter=None, marker=Some(0), patch="faired"))]
#[allow(clippy::too_many_arguments)]
pub fn fill_holes<'py>(
    py: Python<'py>,
    vertices: PyReadonlyArray2<'py, f64>,
    faces: PyReadonlyArray2<'py, u32>,
    markers: PyReadonlyArray1<'py, i32>,
    max_loop_edges: Option<usize>,
    max_hole_diameter: Option<f64>,
    marker: Option<i32>,
    patch: &str,
) -> PyResult<MeshOut<'py>> {
    let mesh = surface_from(&vertices, &faces, &markers).into_py_result(py)?;
    let patch = match patch {
        "faired" => Ok(holes::PatchShape::Faired),
        "refined" => Ok(holes::PatchShape::Refined),
        "triangulation" => Ok(holes::PatchShape::Triangulation),
        o => Err(bad(format!(
            "patch must be 'faired', 'refined' or 'triangulation', not {o:?}"
        ))),
    }
    .into_py_result(py)?;
    let options = holes::FillHolesOptions {
        max_loop_edges,
        max_hole_diameter,
        marker: marker.map_or(holes::FillMarker::FromNeighbours, holes::FillMarker::Fixed),
        patch,
    };
    let (out, r) = py
        .detach(|| holes::fill_holes(&mesh, &options))
        .into_py_result(py)?;
    let d = PyDict::new(py);
    d.set_item("holes_found", r.holes_found)?;
    d.set_item("holes_filled", r.holes_filled)?;
    d.set_item("faces_added", r.faces_added)?;
    d.set_item("vertices_added", r.vertices_added)?;
    let skipped: Vec<(usize, f64, String)> = r
        .holes_skipped
        .iter()
        .map(|s| (s.n_edges, s.diameter, format!("{:?}", s.reason)))
        .collect();
    d.set_item("holes_skipped", skipped)?;
    Ok(mesh_out(py, out, d))
}

/// flip_edges(vertices, faces, markers, *, criterion, max_sweeps, feature_angle_deg, max_normal_change_deg, vertex_mask)
#[pyfunction]
#[pyo3(signature = (vertices, faces, markers, *, criterion="max_min_angle", max_sweeps=10, feature_angle_deg=Some(60.0), max_normal_change_deg=30.0, vertex_mask=None))]
#[allow(clippy::too_many_arguments)]
pub fn flip_edges<'py>(
    py: Python<'py>,
    vertices: PyReadonlyArray2<'py, f64>,
    faces: PyReadonlyArray2<'py, u32>,
    markers: PyReadonlyArray1<'py, i32>,
    criterion: &str,
    max_sweeps: usize,
    feature_angle_deg: Option<f64>,
    max_normal_change_deg: f64,
    vertex_mask: Option<PyReadonlyArray1<'py, bool>>,
) -> PyResult<MeshOut<'py>> {
    let mesh = surface_from(&vertices, &faces, &markers).into_py_result(py)?;
    let criterion = match criterion {
        "max_min_angle" => Ok(flips::FlipCriterion::MaxMinAngle),
        "delaunay" => Ok(flips::FlipCriterion::Delaunay),
        o => Err(bad(format!(
            "criterion must be 'max_min_angle' or 'delaunay', not {o:?}"
        ))),
    }
    .into_py_result(py)?;
    let options = flips::FlipOptions {
        criterion,
        max_sweeps,
        feature_angle_deg,
        max_normal_change_deg,
        vertex_mask: mask(vertex_mask),
        ..Default::default()
    };
    let (out, r) = py
        .detach(|| flips::flip_edges(&mesh, &options))
        .into_py_result(py)?;
    let d = PyDict::new(py);
    d.set_item("flips", r.flips)?;
    d.set_item("sweeps", r.sweeps)?;
    d.set_item("skipped_boundary", r.skipped_boundary)?;
    d.set_item("skipped_marker_boundary", r.skipped_marker_boundary)?;
    d.set_item("skipped_feature", r.skipped_feature)?;
    d.set_item("skipped_nonmanifold", r.skipped_nonmanifold)?;
    d.set_item("skipped_fold_or_degenerate", r.skipped_fold_or_degenerate)?;
    Ok(mesh_out(py, out, d))
}

fn boundary_mode(s: &str) -> Result<smoothing::BoundaryMode, Error> {
    match s {
        "slide" => Ok(smoothing::BoundaryMode::Slide),
        "fixed" => Ok(smoothing::BoundaryMode::Fixed),
        o => Err(bad(format!("boundary must be 'slide' or 'fixed', not {o:?}"))),
    }
}

fn smooth_report<'py>(py: Python<'py>, r: &smoothing::SmoothReport) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("iterations", r.iterations)?;
    d.set_item("flips", r.flips)?;
    d.set_item("max_displacement", r.max_displacement)?;
    d.set_item("vertices_moved", r.vertices_moved)?;
    d.set_item("skipped_fold", r.skipped_fold)?;
    d.set_item("skipped_degenerate", r.skipped_degenerate)?;
    d.set_item("skipped_angle", r.skipped_angle)?;
    d.set_item("fixed_vertices", r.fixed_vertices)?;
    d.set_item("curve_vertices", r.curve_vertices)?;
    d.set_item("flips_skipped_nonmanifold", r.flips_skipped_nonmanifold)?;
    d.set_item("closed_components", r.closed_components)?;
    d.set_item("max_volume_change", r.max_volume_change)?;
    d.set_item("volume_corrections_skipped", r.volume_corrections_skipped)?;
    Ok(d)
}

/// smooth(vertices, faces, markers, *, iterations, rings, lst_damping, flips, feature_angle_deg, boundary, vertex_mask)
#[pyfunction]
#[pyo3(signature = (vertices, faces, markers, *, iterations=10, rings=2, lst_damping=true, flips=true, feature_angle_deg=None, boundary="slide", vertex_mask=None, preserve_volume=true, guard_min_angle=true))]
#[allow(clippy::too_many_arguments)]
pub fn smooth<'py>(
    py: Python<'py>,
    vertices: PyReadonlyArray2<'py, f64>,
    faces: PyReadonlyArray2<'py, u32>,
    markers: PyReadonlyArray1<'py, i32>,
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
    let mesh = surface_from(&vertices, &faces, &markers).into_py_result(py)?;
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
    let (out, r) = py
        .detach(|| smoothing::smooth(&mesh, &options))
        .into_py_result(py)?;
    let d = smooth_report(py, &r)?;
    Ok(mesh_out(py, out, d))
}

/// smooth_normals(vertices, faces, markers, *, iterations, k, boundary, vertex_mask)
#[pyfunction]
#[pyo3(signature = (vertices, faces, markers, *, iterations=1, k=1.0, boundary="slide", vertex_mask=None, preserve_volume=true, guard_min_angle=true))]
#[allow(clippy::too_many_arguments)]
pub fn smooth_normals<'py>(
    py: Python<'py>,
    vertices: PyReadonlyArray2<'py, f64>,
    faces: PyReadonlyArray2<'py, u32>,
    markers: PyReadonlyArray1<'py, i32>,
    iterations: usize,
    k: f64,
    boundary: &str,
    vertex_mask: Option<PyReadonlyArray1<'py, bool>>,
    preserve_volume: bool,
    guard_min_angle: bool,
) -> PyResult<MeshOut<'py>> {
    let mesh = surface_from(&vertices, &faces, &markers).into_py_result(py)?;
    let options = smoothing::NormalSmoothOptions {
        preserve_volume,
        guard_min_angle,
        iterations,
        k,
        boundary: boundary_mode(boundary).into_py_result(py)?,
        vertex_mask: mask(vertex_mask),
        ..Default::default()
    };
    let (out, r) = py
        .detach(|| smoothing::smooth_normals(&mesh, &options))
        .into_py_result(py)?;
    let d = smooth_report(py, &r)?;
    Ok(mesh_out(py, out, d))
}

/// decimate(vertices, faces, markers, *, flatness, edge_length_ratio, selection, rings,
///          target_ratio, target_faces, iterations, max_normal_deviation_deg, smooth_after)
#[pyfunction]
#[pyo3(signature = (vertices, faces, markers, *, flatness=None, edge_length_ratio=None, selection="all", rings=2, target_ratio=None, target_faces=None, iterations=1, max_normal_deviation_deg=90.0, smooth_after=true, vertex_mask=None))]
#[allow(clippy::too_many_arguments)]
pub fn decimate<'py>(
    py: Python<'py>,
    vertices: PyReadonlyArray2<'py, f64>,
    faces: PyReadonlyArray2<'py, u32>,
    markers: PyReadonlyArray1<'py, i32>,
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
    let mesh = surface_from(&vertices, &faces, &markers).into_py_result(py)?;
    let selection = match selection {
        "all" => Ok(decimation::Selection::All),
        "any" => Ok(decimation::Selection::Any),
        o => Err(bad(format!("selection must be 'all' or 'any', not {o:?}"))),
    }
    .into_py_result(py)?;
    let target = match (target_ratio, target_faces) {
        (Some(_), Some(_)) => {
            Err(bad("give target_ratio or target_faces, not both".into())).into_py_result(py)?
        }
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
    let (out, r) = py
        .detach(|| decimation::decimate(&mesh, &options))
        .into_py_result(py)?;
    let d = PyDict::new(py);
    d.set_item("iterations", r.iterations)?;
    d.set_item("vertices_removed", r.vertices_removed)?;
    d.set_item("vertices_before", r.vertices_before)?;
    d.set_item("vertices_after", r.vertices_after)?;
    d.set_item("faces_before", r.faces_before)?;
    d.set_item("faces_after", r.faces_after)?;
    d.set_item("flips", r.flips)?;
    d.set_item("vertices_smoothed", r.vertices_smoothed)?;
    let s = PyDict::new(py);
    s.set_item("boundary", r.skipped.boundary)?;
    s.set_item("marker_boundary", r.skipped.marker_boundary)?;
    s.set_item("topology", r.skipped.topology)?;
    s.set_item("nonmanifold", r.skipped.nonmanifold)?;
    s.set_item("fold_or_degenerate", r.skipped.fold_or_degenerate)?;
    d.set_item("skipped", s)?;
    Ok(mesh_out(py, out, d))
}

/// orient(vertices, faces, markers, *, outward) -> (vertices, faces, markers, report)
#[pyfunction]
#[pyo3(signature = (vertices, faces, markers, *, outward=true))]
pub fn orient<'py>(
    py: Python<'py>,
    vertices: PyReadonlyArray2<'py, f64>,
    faces: PyReadonlyArray2<'py, u32>,
    markers: PyReadonlyArray1<'py, i32>,
    outward: bool,
) -> PyResult<MeshOut<'py>> {
    let mesh = surface_from(&vertices, &faces, &markers).into_py_result(py)?;
    let options = repair::OrientOptions { outward };
    let (out, r) = py
        .detach(|| repair::orient(&mesh, &options))
        .into_py_result(py)?;
    let d = PyDict::new(py);
    d.set_item("faces_flipped", r.faces_flipped)?;
    d.set_item("pieces", r.pieces)?;
    d.set_item("non_orientable_pieces", r.non_orientable_pieces)?;
    Ok(mesh_out(py, out, d))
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
    let mut mesh = surface_from(&vertices, &faces, &markers).into_py_result(py)?;
    let reference = surface_from(&ref_vertices, &ref_faces, &ref_markers).into_py_result(py)?;
    let r = py
        .detach(|| smoothing::restore_volumes(&mut mesh, &reference))
        .into_py_result(py)?;
    let d = PyDict::new(py);
    d.set_item("closed_components", r.closed_components)?;
    d.set_item("max_volume_change_before", r.max_volume_change_before)?;
    d.set_item("max_volume_change", r.max_volume_change)?;
    d.set_item("corrections_skipped", r.corrections_skipped)?;
    d.set_item("vertices_moved", r.vertices_moved)?;
    d.set_item("max_displacement", r.max_displacement)?;
    Ok(mesh_out(py, mesh, d))
}
