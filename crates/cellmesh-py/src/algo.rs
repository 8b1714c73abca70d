//! Analysis and metrics, exposed to Python. Each function converts arrays, releases the GIL,
//! calls one core function and converts the result back.

use cellmesh_core::algo::{intersection, quality, report};
use numpy::{PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert::{
    array1, array2, fields_dict, report_dict, set_fields, surface_fn, surface_in, tet_from,
};
use crate::error::IntoPyResult;

fn summary<'py>(py: Python<'py>, s: &quality::Summary) -> PyResult<Bound<'py, PyDict>> {
    Ok(fields_dict!(py, s; min, max, mean, std, count))
}

surface_fn! {
    /// info(vertices, faces, markers, *, weld, self_intersections, histogram_bins) -> dict
    #[pyo3(signature = (vertices, faces, markers, *, weld=true, self_intersections=true, histogram_bins=18))]
    fn info<'py>(
        py,
        mesh,
        weld: bool,
        self_intersections: bool,
        histogram_bins: usize,
    ) -> PyResult<Bound<'py, PyDict>> {
        let options = report::InfoOptions {
            weld,
            self_intersections,
            histogram_bins,
        };
        let r = py.detach(|| report::info(&mesh, &options)).into_py_result(py)?;
        let a = &r.analysis;
        let d = PyDict::new(py);
        d.set_item("n_vertices", a.n_vertices)?;
        d.set_item("n_vertices_before_weld", r.n_vertices_before_weld)?;
        set_fields!(d, a;
            n_faces, n_edges, n_boundary_edges, n_boundary_loops, n_nonmanifold_edges,
            n_nonmanifold_vertices, n_unreferenced_vertices, n_nonfinite_vertices, n_degenerate_faces,
            n_zero_area_faces, n_duplicate_faces, n_inconsistently_oriented_edges, is_orientable);
        d.set_item("is_closed_oriented_manifold", a.is_closed_oriented_manifold())?;
        set_fields!(d, a; n_components, n_closed_components, euler_characteristic);
        match &a.betti {
            Ok(b) => {
                d.set_item("betti", b.to_vec())?;
                d.set_item("betti_reason", py.None())?;
            }
            Err(why) => {
                d.set_item("betti", py.None())?;
                d.set_item("betti_reason", why.to_string())?;
            }
        }
        d.set_item("area", a.area)?;
        d.set_item("volume", a.volume())?;
        d.set_item("component_volumes", a.component_volumes.clone())?;
        match &r.self_intersecting_faces {
            Some(f) => {
                d.set_item("n_self_intersecting_faces", f.len())?;
                d.set_item("self_intersecting_faces", array1(py, f.clone()))?;
            }
            None => {
                d.set_item("n_self_intersecting_faces", py.None())?;
                d.set_item("self_intersecting_faces", py.None())?;
            }
        }
        d.set_item("angle_min_deg", r.angles.min_deg)?;
        d.set_item("angle_max_deg", r.angles.max_deg)?;
        d.set_item("angle_mean_deg", r.angles.mean_deg)?;
        d.set_item("angle_std_deg", r.angles.std_deg)?;
        d.set_item("angle_histogram", r.angles.histogram.clone())?;
        d.set_item("radius_ratio_min", r.radius_ratio.min)?;
        d.set_item("radius_ratio_mean", r.radius_ratio.mean)?;
        d.set_item("edge_length", summary(py, &r.edge_length)?)?;
        let markers = PyDict::new(py);
        for (k, n) in &r.marker_counts {
            markers.set_item(*k, *n)?;
        }
        d.set_item("markers", markers)?;
        d.set_item("nonmanifold_vertices", array1(py, a.nonmanifold_vertices.clone()))?;
        Ok(d)
    }
}

surface_fn! {
    /// face_angles(vertices, faces) -> (m, 3) float64 radians
    fn face_angles<'py>(py, mesh) -> PyResult<Bound<'py, PyArray2<f64>>> {
        Ok(array2(py, py.detach(|| quality::face_angles(&mesh))))
    }
}

surface_fn! {
    /// face_radius_ratios(vertices, faces) -> (m,) float64
    fn face_radius_ratios<'py>(py, mesh) -> PyResult<Bound<'py, PyArray1<f64>>> {
        Ok(array1(py, py.detach(|| quality::face_radius_ratios(&mesh))))
    }
}

surface_fn! {
    /// self_intersecting_faces(vertices, faces, markers) -> (k,) uint32
    fn self_intersecting_faces<'py>(py, mesh) -> PyResult<Bound<'py, PyArray1<u32>>> {
        Ok(array1(
            py,
            py.detach(|| intersection::self_intersecting_faces(&mesh)),
        ))
    }
}

surface_fn! {
    /// self_intersecting_pairs(vertices, faces, markers) -> (k, 2) uint32, i < j, sorted
    fn self_intersecting_pairs<'py>(py, mesh) -> PyResult<Bound<'py, PyArray2<u32>>> {
        Ok(array2(
            py,
            py.detach(|| intersection::self_intersecting_pairs(&mesh)),
        ))
    }
}

type TetMetrics<'py> = (
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray2<f64>>,
);

/// tet_metrics(vertices, tets) -> (volumes, radius_ratios, dihedral_angles (n, 6) radians)
#[pyfunction]
pub fn tet_metrics<'py>(
    py: Python<'py>,
    vertices: PyReadonlyArray2<'py, f64>,
    tets: PyReadonlyArray2<'py, u32>,
) -> PyResult<TetMetrics<'py>> {
    let mesh = tet_from(&vertices, &tets).into_py_result(py)?;
    let (v, r, d) = py.detach(|| {
        (
            quality::tet_volumes(&mesh),
            quality::tet_radius_ratios(&mesh),
            quality::tet_dihedral_angles(&mesh),
        )
    });
    Ok((array1(py, v), array1(py, r), array2(py, d)))
}

/// hausdorff_distance(va, fa, ma, vb, fb, mb) -> (a_to_b_max, b_to_a_max)
///
/// The two one-sided maxima of `surface_distance`, to the bit, without the means.
#[pyfunction]
#[allow(clippy::too_many_arguments)]
pub fn hausdorff_distance<'py>(
    py: Python<'py>,
    va: PyReadonlyArray2<'py, f64>,
    fa: PyReadonlyArray2<'py, u32>,
    ma: PyReadonlyArray1<'py, i32>,
    vb: PyReadonlyArray2<'py, f64>,
    fb: PyReadonlyArray2<'py, u32>,
    mb: PyReadonlyArray1<'py, i32>,
) -> PyResult<(f64, f64)> {
    let a = surface_in(py, &va, &fa, &ma)?;
    let b = surface_in(py, &vb, &fb, &mb)?;
    py.detach(|| cellmesh_core::algo::distance::hausdorff_distance(&a, &b))
        .into_py_result(py)
}

/// surface_distance(va, fa, ma, vb, fb, mb) -> {"a_to_b": {...}, "b_to_a": {...}}
///
/// Sampled one-sided point-to-surface distances both ways (vertices, face centroids, edge
/// midpoints of one mesh to the other's triangles).
#[pyfunction]
#[allow(clippy::too_many_arguments)]
pub fn surface_distance<'py>(
    py: Python<'py>,
    va: PyReadonlyArray2<'py, f64>,
    fa: PyReadonlyArray2<'py, u32>,
    ma: PyReadonlyArray1<'py, i32>,
    vb: PyReadonlyArray2<'py, f64>,
    fb: PyReadonlyArray2<'py, u32>,
    mb: PyReadonlyArray1<'py, i32>,
) -> PyResult<Bound<'py, PyDict>> {
    let a = surface_in(py, &va, &fa, &ma)?;
    let b = surface_in(py, &vb, &fb, &mb)?;
    let d = py
        .detach(|| cellmesh_core::algo::distance::surface_distance(&a, &b))
        .into_py_result(py)?;
    report_dict(py, &d)
}
