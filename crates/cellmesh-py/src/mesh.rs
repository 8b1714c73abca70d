//! File I/O and welding, exposed to Python.

use std::path::PathBuf;

use cellmesh_core::io::{self, PlyEncoding, StlEncoding, WriteOptions};
use cellmesh_core::mesh::weld;
use numpy::{PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyList;

use crate::convert::{array1, array2, surface_in, table_from, table_to};
use crate::error::IntoPyResult;

type MeshTuple<'py> = (
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<u32>>,
    Bound<'py, PyArray1<i32>>,
    Bound<'py, PyList>,
);

/// read_surface(path) -> (vertices, faces, markers, marker_table)
///
/// Read a native format (.off .obj .ply .stl). The GIL is released while parsing.
#[pyfunction]
pub fn read_surface<'py>(py: Python<'py>, path: PathBuf) -> PyResult<MeshTuple<'py>> {
    let mesh = py.detach(|| io::read(&path)).into_py_result(py)?;
    let table = table_to(py, &mesh.marker_table)?;
    Ok((
        array2(py, mesh.positions),
        array2(py, mesh.faces),
        array1(py, mesh.markers),
        table,
    ))
}

fn parse_ply(encoding: &str) -> PyResult<PlyEncoding> {
    match encoding {
        "ascii" => Ok(PlyEncoding::Ascii),
        "binary" | "binary_little_endian" => Ok(PlyEncoding::BinaryLittleEndian),
        "binary_big_endian" => Ok(PlyEncoding::BinaryBigEndian),
        other => Err(PyValueError::new_err(format!(
            "ply encoding must be 'ascii', 'binary_little_endian' or 'binary_big_endian', not {other:?}"
        ))),
    }
}

fn parse_stl(encoding: &str) -> PyResult<StlEncoding> {
    match encoding {
        "ascii" => Ok(StlEncoding::Ascii),
        "binary" => Ok(StlEncoding::Binary),
        other => Err(PyValueError::new_err(format!(
            "stl encoding must be 'ascii' or 'binary', not {other:?}"
        ))),
    }
}

/// write_surface(path, vertices, faces, markers, marker_table, ply_encoding, stl_encoding)
///
/// Write a native format atomically (temporary file, then rename).
#[pyfunction]
#[allow(clippy::too_many_arguments)]
pub fn write_surface(
    py: Python<'_>,
    path: PathBuf,
    vertices: PyReadonlyArray2<'_, f64>,
    faces: PyReadonlyArray2<'_, u32>,
    markers: PyReadonlyArray1<'_, i32>,
    marker_table: Bound<'_, PyList>,
    ply_encoding: &str,
    stl_encoding: &str,
) -> PyResult<()> {
    let mut mesh = surface_in(py, &vertices, &faces, &markers)?;
    mesh.marker_table = table_from(&marker_table)?;
    let options = WriteOptions {
        ply: parse_ply(ply_encoding)?,
        stl: parse_stl(stl_encoding)?,
    };
    py.detach(|| io::write(&mesh, &path, &options))
        .into_py_result(py)
}

/// weld_exact(vertices) -> (welded_vertices, index_map)
#[pyfunction]
pub fn weld_exact<'py>(
    py: Python<'py>,
    vertices: PyReadonlyArray2<'py, f64>,
) -> PyResult<(Bound<'py, PyArray2<f64>>, Bound<'py, PyArray1<u32>>)> {
    let p = crate::convert::positions_from(&vertices).into_py_result(py)?;
    let (w, map) = py.detach(|| weld::weld_exact(&p));
    Ok((array2(py, w), array1(py, map)))
}

type Shape<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<u32>>);

fn shape_out<'py>(py: Python<'py>, m: cellmesh_core::SurfaceMesh) -> Shape<'py> {
    (array2(py, m.positions), array2(py, m.faces))
}

/// icosphere(radius, subdivisions) -> (vertices, faces)
#[pyfunction]
pub fn icosphere<'py>(py: Python<'py>, radius: f64, subdivisions: u32) -> PyResult<Shape<'py>> {
    if subdivisions > 10 {
        return Err(PyValueError::new_err("subdivisions must be at most 10 (20·4^10 faces)"));
    }
    Ok(shape_out(py, cellmesh_core::shapes::icosphere(radius, subdivisions)))
}

/// torus(major, minor, n_major, n_minor) -> (vertices, faces)
#[pyfunction]
pub fn torus<'py>(
    py: Python<'py>,
    major: f64,
    minor: f64,
    n_major: u32,
    n_minor: u32,
) -> PyResult<Shape<'py>> {
    if n_major < 3 || n_minor < 3 {
        return Err(PyValueError::new_err("n_major and n_minor must be at least 3"));
    }
    Ok(shape_out(py, cellmesh_core::shapes::torus(major, minor, n_major, n_minor)))
}
