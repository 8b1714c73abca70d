//! The one mapping from the core's error enum to Python exceptions.
//!
//! The exception classes live in Python (`cellmesh/exceptions.py`) so that they can inherit from
//! both `cellmesh.CellmeshError` and the matching built-in (`ValueError`, `FileNotFoundError`, ...).

use cellmesh_core::Error;
use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;

/// Convert a core error into the Python exception of `cellmesh.exceptions`.
pub fn to_py(py: Python<'_>, err: Error) -> PyErr {
    let message = err.to_string();
    let class = match &err {
        Error::Io { source, .. } => match source.kind() {
            std::io::ErrorKind::NotFound => "MeshFileNotFoundError",
            std::io::ErrorKind::PermissionDenied => "MeshPermissionError",
            std::io::ErrorKind::IsADirectory => "MeshIsADirectoryError",
            _ => "MeshIOError",
        },
        Error::Parse { .. } => "MeshParseError",
        Error::UnsupportedFormat { .. } => "UnsupportedFormatError",
        Error::IndexOutOfRange { .. } | Error::InvalidMesh(_) => "InvalidMeshError",
        Error::InvalidArgument(_) => "InvalidArgumentError",
    };
    let made = (|| -> PyResult<PyErr> {
        let module = py.import("cellmesh.exceptions")?;
        let cls = module.getattr(class)?;
        let value = cls.call1((message.clone(),))?;
        Ok(PyErr::from_value(value))
    })();
    made.unwrap_or_else(|e| PyRuntimeError::new_err(format!("{message} (and {e})")))
}

/// `Result<T, Error>` → `PyResult<T>`.
pub trait IntoPyResult<T> {
    fn into_py_result(self, py: Python<'_>) -> PyResult<T>;
}

impl<T> IntoPyResult<T> for Result<T, Error> {
    fn into_py_result(self, py: Python<'_>) -> PyResult<T> {
        self.map_err(|e| to_py(py, e))
    }
}
