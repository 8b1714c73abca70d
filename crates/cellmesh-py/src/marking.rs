//! Marking helpers exposed to Python: closest points on a patch mesh with a border flag.

use cellmesh_core::algo::marking;
use numpy::{PyArray1, PyArray2, PyReadonlyArray2};
use pyo3::prelude::*;

use crate::convert::{array1, array2, positions_from, surface_fn};
use crate::error::IntoPyResult;

/// Arrays answering `closest_points_on_patch`: distances, patch faces, closest points, border flags.
type PatchAnswer<'py> = (
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<u32>>,
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray1<bool>>,
);

surface_fn! {
    /// closest_points_on_patch(vertices, faces, markers, points) -> (distance, face, point, on_border)
    ///
    /// For each query point (n×3), the distance to the patch (float64), the patch face holding the
    /// closest point (uint32), the closest point (n×3) and whether it lies on the patch's border.
    fn closest_points_on_patch<'py>(
        py,
        patch,
        points: PyReadonlyArray2<'py, f64>,
    ) -> PyResult<PatchAnswer<'py>> {
        let points = positions_from(&points).into_py_result(py)?;
        let answers = py
            .detach(|| marking::closest_points_on_patch(&patch, &points))
            .into_py_result(py)?;
        Ok((
            array1(py, answers.iter().map(|a| a.distance).collect()),
            array1(py, answers.iter().map(|a| a.face).collect()),
            array2(py, answers.iter().map(|a| a.point).collect()),
            array1(py, answers.iter().map(|a| a.on_border).collect()),
        ))
    }
}

surface_fn! {
    /// region_measures(vertices, faces, markers) -> [(id, faces, area, boundary_length), ...]
    ///
    /// Every non-zero marker by ascending id.
    fn region_measures<'py>(py, mesh) -> PyResult<Vec<(i32, usize, f64, f64)>> {
        let r = py
            .detach(|| marking::region_measures(&mesh))
            .into_py_result(py)?;
        Ok(r.iter()
            .map(|m| (m.id, m.faces, m.area, m.boundary_length))
            .collect())
    }
}
