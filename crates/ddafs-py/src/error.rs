//! The Python exception for every ddafs error.

use pyo3::create_exception;
use pyo3::exceptions::PyValueError;
use pyo3::PyErr;

create_exception!(
    _ddafs,
    DdafsError,
    PyValueError,
    "Raised for invalid input to ddafs; a subclass of ValueError."
);

/// Converts a core error into a Python `DdafsError`.
pub fn to_py(e: ddafs_core::DdafsError) -> PyErr {
    DdafsError::new_err(e.to_string())
}

/// A `DdafsError` with a message.
pub fn invalid(msg: impl Into<String>) -> PyErr {
    DdafsError::new_err(msg.into())
}

/// `Result` of a binding.
pub type PyRes<T> = Result<T, PyErr>;
