//! `cellmesh._core`: the native module behind the `cellmesh` Python package.
//!
//! A thin layer: numpy arrays in and out, the GIL released around every heavy call, and one
//! typed mapping from the core's error enum to Python exceptions ([`error::to_py`]). Logic lives in
//! `cellmesh-core`; users import `cellmesh`, never this module.

mod algo;
mod conditioning;
mod convert;
mod curvature;
mod error;
mod marking;
mod mesh;
mod repairing;
mod tetopt;

use pyo3::prelude::*;

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_function(wrap_pyfunction!(mesh::read_surface, m)?)?;
    m.add_function(wrap_pyfunction!(mesh::write_surface, m)?)?;
    m.add_function(wrap_pyfunction!(mesh::weld_exact, m)?)?;
    m.add_function(wrap_pyfunction!(mesh::icosphere, m)?)?;
    m.add_function(wrap_pyfunction!(mesh::torus, m)?)?;
    m.add_function(wrap_pyfunction!(algo::info, m)?)?;
    m.add_function(wrap_pyfunction!(algo::face_angles, m)?)?;
    m.add_function(wrap_pyfunction!(algo::face_radius_ratios, m)?)?;
    m.add_function(wrap_pyfunction!(algo::self_intersecting_faces, m)?)?;
    m.add_function(wrap_pyfunction!(algo::self_intersecting_pairs, m)?)?;
    m.add_function(wrap_pyfunction!(algo::tet_metrics, m)?)?;
    m.add_function(wrap_pyfunction!(algo::surface_distance, m)?)?;
    m.add_function(wrap_pyfunction!(algo::hausdorff_distance, m)?)?;
    m.add_function(wrap_pyfunction!(conditioning::refine, m)?)?;
    m.add_function(wrap_pyfunction!(conditioning::fill_holes, m)?)?;
    m.add_function(wrap_pyfunction!(conditioning::flip_edges, m)?)?;
    m.add_function(wrap_pyfunction!(conditioning::smooth, m)?)?;
    m.add_function(wrap_pyfunction!(conditioning::smooth_normals, m)?)?;
    m.add_function(wrap_pyfunction!(conditioning::decimate, m)?)?;
    m.add_function(wrap_pyfunction!(conditioning::orient, m)?)?;
    m.add_function(wrap_pyfunction!(conditioning::restore_volumes, m)?)?;
    m.add_function(wrap_pyfunction!(repairing::repair, m)?)?;
    m.add_function(wrap_pyfunction!(repairing::remove_self_intersections, m)?)?;
    m.add_function(wrap_pyfunction!(repairing::remesh, m)?)?;
    m.add_function(wrap_pyfunction!(marking::closest_points_on_patch, m)?)?;
    m.add_function(wrap_pyfunction!(marking::region_measures, m)?)?;
    m.add_function(wrap_pyfunction!(curvature::curvature, m)?)?;
    m.add_function(wrap_pyfunction!(curvature::umbilics, m)?)?;
    m.add_function(wrap_pyfunction!(tetopt::optimize_tets, m)?)?;
    Ok(())
}
