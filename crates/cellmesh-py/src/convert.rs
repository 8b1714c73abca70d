//! numpy ↔ core array conversions and the steps every binding shares. Shapes and dtypes are
//! checked by the Python layer; these functions check them again and fail with
//! `InvalidMeshError` rather than panic.
//!
//! A surface operation's binding is: [`surface_in`] (arrays → core mesh), its options from the
//! keyword arguments ([`choice`] for string options, [`mask`] for boolean arrays), then
//! [`run_surface_op`] (the core call with the GIL released, the report as a dict through serde,
//! and `(vertices, faces, markers, report)` back); [`run_surface_op_with`] and [`fields_dict!`]
//! / [`set_fields!`] serve core reports without `serde::Serialize`.

use cellmesh_core::{Error, MarkerTable, SurfaceMesh, TetMesh};
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyTuple};

use crate::error::IntoPyResult;

fn rows<const N: usize, T: Copy + numpy::Element + Default>(
    a: &PyReadonlyArray2<'_, T>,
    what: &str,
) -> Result<Vec<[T; N]>, Error> {
    let view = a.as_array();
    if view.ncols() != N {
        return Err(Error::InvalidMesh(format!(
            "{what} must have shape (n, {N}), got {:?}",
            view.shape()
        )));
    }
    let mut out = Vec::with_capacity(view.nrows());
    if let Some(flat) = view.as_slice() {
        for c in flat.chunks_exact(N) {
            let mut r = [T::default(); N];
            r.copy_from_slice(c);
            out.push(r);
        }
    } else {
        for row in view.rows() {
            let mut r = [T::default(); N];
            for (k, x) in row.iter().enumerate() {
                r[k] = *x;
            }
            out.push(r);
        }
    }
    Ok(out)
}

pub fn positions_from(a: &PyReadonlyArray2<'_, f64>) -> Result<Vec<[f64; 3]>, Error> {
    rows::<3, f64>(a, "vertices")
}

pub fn faces_from(a: &PyReadonlyArray2<'_, u32>) -> Result<Vec<[u32; 3]>, Error> {
    rows::<3, u32>(a, "faces")
}

pub fn tets_from(a: &PyReadonlyArray2<'_, u32>) -> Result<Vec<[u32; 4]>, Error> {
    rows::<4, u32>(a, "tets")
}

pub fn markers_from(a: &PyReadonlyArray1<'_, i32>) -> Vec<i32> {
    a.as_array().iter().copied().collect()
}

/// `[(id, name, rgba or None), ...]` → table.
pub fn table_from(entries: &Bound<'_, PyList>) -> PyResult<MarkerTable> {
    let mut t = MarkerTable::new();
    for item in entries.iter() {
        let (id, name, color): (i32, String, Option<(f32, f32, f32, f32)>) = item.extract()?;
        t.insert(id, name, color.map(|c| [c.0, c.1, c.2, c.3]));
    }
    Ok(t)
}

pub fn table_to<'py>(py: Python<'py>, t: &MarkerTable) -> PyResult<Bound<'py, PyList>> {
    let items: Vec<Bound<'py, PyTuple>> = t
        .iter()
        .map(|(id, m)| {
            let color = m.color.map(|c| (c[0], c[1], c[2], c[3]));
            (id, m.name.clone(), color).into_pyobject(py)
        })
        .collect::<PyResult<_>>()?;
    PyList::new(py, items)
}

pub fn array2<'py, T: numpy::Element, const N: usize>(
    py: Python<'py>,
    v: Vec<[T; N]>,
) -> Bound<'py, PyArray2<T>> {
    let n = v.len();
    let flat: Vec<T> = v.into_iter().flatten().collect();
    Array2::from_shape_vec((n, N), flat)
        .expect("length is n·N by construction")
        .into_pyarray(py)
}

pub fn array1<'py, T: numpy::Element>(py: Python<'py>, v: Vec<T>) -> Bound<'py, PyArray1<T>> {
    v.into_pyarray(py)
}

/// Build a core mesh from Python arrays.
pub fn surface_from(
    positions: &PyReadonlyArray2<'_, f64>,
    faces: &PyReadonlyArray2<'_, u32>,
    markers: &PyReadonlyArray1<'_, i32>,
) -> Result<SurfaceMesh, Error> {
    let mesh = SurfaceMesh {
        positions: positions_from(positions)?,
        faces: faces_from(faces)?,
        markers: markers_from(markers),
        marker_table: MarkerTable::new(),
    };
    mesh.check_indices()?;
    Ok(mesh)
}

/// [`surface_from`] with the error as the Python exception.
pub fn surface_in(
    py: Python<'_>,
    positions: &PyReadonlyArray2<'_, f64>,
    faces: &PyReadonlyArray2<'_, u32>,
    markers: &PyReadonlyArray1<'_, i32>,
) -> PyResult<SurfaceMesh> {
    surface_from(positions, faces, markers).into_py_result(py)
}

/// An optional boolean array (per face or per vertex) as a mask.
pub fn mask(m: Option<PyReadonlyArray1<'_, bool>>) -> Option<Vec<bool>> {
    m.map(|a| a.as_array().iter().copied().collect())
}

/// The value named `value` among `options` (name, value), or `InvalidArgument` naming the
/// option `what` and its choices: "placement must be 'butterfly' or 'midpoint', not \"x\"".
pub fn choice<T: Copy>(what: &str, value: &str, options: &[(&str, T)]) -> Result<T, Error> {
    if let Some((_, v)) = options.iter().find(|(name, _)| *name == value) {
        return Ok(*v);
    }
    let names: Vec<String> = options.iter().map(|(name, _)| format!("'{name}'")).collect();
    let listed = match names.split_last() {
        Some((last, rest)) if !rest.is_empty() => format!("{} or {last}", rest.join(", ")),
        _ => names.concat(),
    };
    Err(Error::InvalidArgument(format!(
        "{what} must be {listed}, not {value:?}"
    )))
}

/// What a mesh operation returns to Python: `(vertices, faces (or tets), markers (or regions),
/// report)`.
pub type MeshOut<'py> = (
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<u32>>,
    Bound<'py, PyArray1<i32>>,
    Bound<'py, PyDict>,
);

pub fn mesh_out<'py>(py: Python<'py>, m: SurfaceMesh, report: Bound<'py, PyDict>) -> MeshOut<'py> {
    (array2(py, m.positions), array2(py, m.faces), array1(py, m.markers), report)
}

/// Run the core operation `op` with the GIL released and return its mesh with its report
/// converted by `report`.
pub fn run_surface_op_with<'py, R: Send>(
    py: Python<'py>,
    op: impl FnOnce() -> Result<(SurfaceMesh, R), Error> + Send,
    report: impl FnOnce(Python<'py>, &R) -> PyResult<Bound<'py, PyDict>>,
) -> PyResult<MeshOut<'py>> {
    let (out, r) = py.detach(op).into_py_result(py)?;
    let d = report(py, &r)?;
    Ok(mesh_out(py, out, d))
}

/// [`run_surface_op_with`] for a core report that derives `serde::Serialize` ([`report_dict`]).
pub fn run_surface_op<'py, R: serde::Serialize + Send>(
    py: Python<'py>,
    op: impl FnOnce() -> Result<(SurfaceMesh, R), Error> + Send,
) -> PyResult<MeshOut<'py>> {
    run_surface_op_with(py, op, |py, r| report_dict(py, r))
}

/// Set the named fields of a report in the dict `d`: `set_fields!(d, r; a, b)` sets `"a"` to
/// `r.a` and `"b"` to `r.b` (errors leave the calling function through `?`).
macro_rules! set_fields {
    ($d:expr, $r:expr; $($field:ident),+ $(,)?) => {
        $($d.set_item(stringify!($field), $r.$field)?;)+
    };
}
pub(crate) use set_fields;

/// A new dict of the named fields of a report (in that order), for core reports without
/// `serde::Serialize`: `fields_dict!(py, r; a, b)` is `{"a": r.a, "b": r.b}`.
macro_rules! fields_dict {
    ($py:expr, $r:expr; $($field:ident),+ $(,)?) => {{
        let d = pyo3::types::PyDict::new($py);
        $crate::convert::set_fields!(d, $r; $($field),+);
        d
    }};
}
pub(crate) use fields_dict;

/// A `#[pyfunction]` whose first parameters are the arrays `vertices`, `faces`, `markers` of a
/// surface mesh, converted into the core mesh `$mesh` (an `InvalidMeshError` for bad arrays)
/// before the body runs:
///
/// ```ignore
/// surface_fn! {
///     /// face_angles(vertices, faces, markers) -> (m, 3) float64 radians
///     fn face_angles<'py>(py, mesh) -> PyResult<Bound<'py, PyArray2<f64>>> {
///         Ok(array2(py, py.detach(|| quality::face_angles(&mesh))))
///     }
/// }
/// ```
///
/// Further parameters follow `mesh` (`fn smooth<'py>(py, mesh, iterations: usize, ...)`); a
/// `#[pyo3(signature = (vertices, faces, markers, *, ...))]` attribute names all of them.
macro_rules! surface_fn {
    (
        $(#[$attr:meta])*
        fn $name:ident<$lt:lifetime>($py:ident, $mesh:ident $(, $arg:ident: $ty:ty)* $(,)?) -> $ret:ty
        $body:block
    ) => {
        #[pyfunction]
        $(#[$attr])*
        #[allow(clippy::too_many_arguments)]
        pub fn $name<$lt>(
            $py: Python<$lt>,
            vertices: numpy::PyReadonlyArray2<$lt, f64>,
            faces: numpy::PyReadonlyArray2<$lt, u32>,
            markers: numpy::PyReadonlyArray1<$lt, i32>,
            $($arg: $ty),*
        ) -> $ret {
            let $mesh = $crate::convert::surface_in($py, &vertices, &faces, &markers)?;
            $body
        }
    };
}
pub(crate) use surface_fn;

/// Build a core tet mesh from Python arrays (no boundary faces).
pub fn tet_from(
    positions: &PyReadonlyArray2<'_, f64>,
    tets: &PyReadonlyArray2<'_, u32>,
) -> Result<TetMesh, Error> {
    let tets = tets_from(tets)?;
    let mesh = TetMesh {
        positions: positions_from(positions)?,
        regions: vec![0; tets.len()],
        tets,
        ..Default::default()
    };
    mesh.check_indices()?;
    Ok(mesh)
}

/// A core report (any `serde::Serialize` struct) as a Python dict of plain values: the Python
/// layer turns it into its typed dataclass.
pub fn report_dict<'py, T: serde::Serialize>(
    py: Python<'py>,
    report: &T,
) -> PyResult<Bound<'py, pyo3::types::PyDict>> {
    let obj = pythonize::pythonize(py, report)
        .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(format!("report conversion: {e}")))?;
    Ok(obj.cast_into::<pyo3::types::PyDict>()?)
}
