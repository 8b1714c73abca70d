//! Curvature estimation and umbilics, exposed to Python. No logic: options in, one core call with
//! the GIL released, arrays and a report dict out.

use cellmesh_core::algo::curvature::{
    self as core, CurvatureMethod, CurvatureOptions, CurvatureSign, Neighborhood, UmbilicOptions,
};
use cellmesh_core::Error;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert::{array1, array2, choice, report_dict, surface_fn};
use crate::error::IntoPyResult;

fn options(
    method: &str,
    degree: u32,
    rings: u32,
    radius: Option<f64>,
    smoothing: u32,
    sign: &str,
) -> Result<CurvatureOptions, Error> {
    let method = choice(
        "method",
        method,
        &[("mdsb", CurvatureMethod::Mdsb), ("jets", CurvatureMethod::Jets)],
    )?;
    let sign = choice(
        "sign",
        sign,
        &[
            ("convex-positive", CurvatureSign::ConvexPositive),
            ("convex-negative", CurvatureSign::ConvexNegative),
        ],
    )?;
    Ok(CurvatureOptions {
        method,
        degree,
        neighborhood: match radius {
            Some(r) => Neighborhood::Radius(r),
            None => Neighborhood::Rings(rings),
        },
        smoothing_iterations: smoothing,
        sign,
    })
}

surface_fn! {
    /// curvature(vertices, faces, markers, *, method, degree, rings, radius, smoothing, sign) -> dict
    ///
    /// The dict holds the per-vertex arrays (k1, k2, mean, gaussian (n,), dir1, dir2, normal (n, 3),
    /// area (n,), flags (n,) uint8) and `report` (the core report's fields).
    #[pyo3(signature = (vertices, faces, markers, *, method="mdsb", degree=2, rings=2, radius=None, smoothing=0, sign="convex-positive"))]
    fn curvature<'py>(
        py,
        mesh,
        method: &str,
        degree: u32,
        rings: u32,
        radius: Option<f64>,
        smoothing: u32,
        sign: &str,
    ) -> PyResult<Bound<'py, PyDict>> {
        let o = options(method, degree, rings, radius, smoothing, sign).into_py_result(py)?;
        let (c, r) = py
            .detach(|| core::curvature(&mesh, &o))
            .into_py_result(py)?;
        let d = PyDict::new(py);
        d.set_item("k1", array1(py, c.k1))?;
        d.set_item("k2", array1(py, c.k2))?;
        d.set_item("mean", array1(py, c.mean))?;
        d.set_item("gaussian", array1(py, c.gaussian))?;
        d.set_item("dir1", array2(py, c.dir1))?;
        d.set_item("dir2", array2(py, c.dir2))?;
        d.set_item("normal", array2(py, c.normal))?;
        d.set_item("area", array1(py, c.area))?;
        d.set_item("flags", array1(py, c.flags))?;
        d.set_item("report", report_dict(py, &r)?)?;
        Ok(d)
    }
}

surface_fn! {
    /// umbilics(vertices, faces, markers, *, method, degree, rings, radius, smoothing,
    /// max_relative_anisotropy, index_rings, min_separation) -> list of dicts
    /// (vertex, position, relative_anisotropy, index)
    #[pyo3(signature = (vertices, faces, markers, *, method="jets", degree=2, rings=2, radius=None, smoothing=0, max_relative_anisotropy=0.1, index_rings=2, min_separation=None))]
    fn umbilics<'py>(
        py,
        mesh,
        method: &str,
        degree: u32,
        rings: u32,
        radius: Option<f64>,
        smoothing: u32,
        max_relative_anisotropy: f64,
        index_rings: u32,
        min_separation: Option<f64>,
    ) -> PyResult<Vec<Bound<'py, PyDict>>> {
        let o = UmbilicOptions {
            curvature: options(method, degree, rings, radius, smoothing, "convex-positive")
                .into_py_result(py)?,
            max_relative_anisotropy,
            index_rings,
            min_separation,
        };
        let found = py.detach(|| core::umbilics(&mesh, &o)).into_py_result(py)?;
        found.iter().map(|u| report_dict(py, u)).collect()
    }
}
