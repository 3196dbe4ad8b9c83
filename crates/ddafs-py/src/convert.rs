//! Conversions between Python objects and core types.

use ddafs_core::{Point2, Pose2, Vector2};
use numpy::{PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::PyAnyMethods;

use crate::error::{invalid, PyRes};

/// Most elements of an array argument: three per particle at
/// [`MAX_PARTICLES`](ddafs_core::limits::MAX_PARTICLES). A larger array (e.g. a broadcast
/// view of (10**8, 3), which costs numpy nothing) is refused before it is copied.
pub const MAX_ARRAY_ELEMENTS: usize = 3 * ddafs_core::limits::MAX_PARTICLES;

/// Any array-like of real numbers as a float64 numpy array.
///
/// Integer and floating dtypes of any byte order are converted (losslessly for floats and
/// for integers below 2^53); bool, complex, object, string, bytes and datetime arrays are
/// refused with their dtype, as are arrays above [`MAX_ARRAY_ELEMENTS`]. Non-contiguous
/// (strided, Fortran-order, negative-stride, broadcast) float64 arrays are accepted and read
/// through their strides; every converter copies the values into Rust, so a view is never
/// kept.
fn as_float_array<'py>(obj: &Bound<'py, PyAny>, name: &str) -> PyRes<Bound<'py, PyAny>> {
    let np = obj.py().import("numpy")?;
    let arr = np
        .call_method1("asarray", (obj,))
        .map_err(|e| invalid(format!("{name} must be an array of numbers: {e}")))?;
    let dtype = arr.getattr("dtype")?;
    let kind: String = dtype.getattr("kind")?.extract()?;
    if !matches!(kind.as_str(), "i" | "u" | "f") {
        return Err(invalid(format!(
            "{name} must be an array of real numbers (an int or float dtype), got dtype {}",
            dtype.str()?
        )));
    }
    let size: usize = arr.getattr("size")?.extract()?;
    if size > MAX_ARRAY_ELEMENTS {
        let shape = arr.getattr("shape")?.str()?.to_string();
        return Err(invalid(format!(
            "{name} has {size} elements (shape {shape}), more than the limit MAX_ARRAY_ELEMENTS = {MAX_ARRAY_ELEMENTS}"
        )));
    }
    let aligned: bool = arr.getattr("flags")?.getattr("aligned")?.extract()?;
    let arr = if aligned {
        arr
    } else {
        // Unaligned data (e.g. np.frombuffer at an odd offset): an aligned copy.
        np.call_method1("array", (arr,))?
    };
    np.call_method1("asarray", (arr, "float64"))
        .map_err(|e| invalid(format!("{name} must be an array of numbers: {e}")))
}

/// A count argument checked against one of [`ddafs_core::limits`]'s caps.
pub fn count(value: usize, name: &str, limit: &'static str, max: usize) -> PyRes<usize> {
    ddafs_core::limits::check_limit(name, value as f64, limit, max).map_err(crate::error::to_py)?;
    Ok(value)
}

/// An (N, k) float64 array as rows, validated finite.
pub fn rows<const K: usize>(obj: &Bound<'_, PyAny>, name: &str) -> PyRes<Vec<[f64; K]>> {
    let arr = as_float_array(obj, name)?;
    let arr: PyReadonlyArray2<'_, f64> = match arr.extract() {
        Ok(a) => a,
        Err(_) => {
            let ndim: usize = arr.getattr("ndim")?.extract()?;
            if ndim == 1 && K > 1 {
                let len: usize = arr.len()?;
                if len == K {
                    let one: PyReadonlyArray1<'_, f64> = arr.extract()?;
                    let v = one.as_array();
                    let mut row = [0.0; K];
                    for (k, r) in row.iter_mut().enumerate() {
                        *r = v[k];
                    }
                    return check_rows(vec![row], name);
                }
            }
            return Err(invalid(format!(
                "{name} must be an array of shape (N, {K}), got {ndim} dimension(s)"
            )));
        }
    };
    let view = arr.as_array();
    if view.ncols() != K {
        return Err(invalid(format!(
            "{name} must have shape (N, {K}), got ({}, {})",
            view.nrows(),
            view.ncols()
        )));
    }
    let out: Vec<[f64; K]> = view
        .rows()
        .into_iter()
        .map(|r| {
            let mut row = [0.0; K];
            for (k, v) in row.iter_mut().enumerate() {
                *v = r[k];
            }
            row
        })
        .collect();
    check_rows(out, name)
}

fn check_rows<const K: usize>(out: Vec<[f64; K]>, name: &str) -> PyRes<Vec<[f64; K]>> {
    if let Some((i, r)) = out
        .iter()
        .enumerate()
        .find(|(_, r)| r.iter().any(|v| !v.is_finite()))
    {
        return Err(invalid(format!("{name}[{i}] is not finite: {r:?}")));
    }
    Ok(out)
}

/// A 1-D float array, validated finite.
pub fn vector(obj: &Bound<'_, PyAny>, name: &str) -> PyRes<Vec<f64>> {
    let arr = as_float_array(obj, name)?;
    let arr: PyReadonlyArray1<'_, f64> = arr.extract().map_err(|_| {
        let ndim = arr
            .getattr("ndim")
            .and_then(|n| n.extract::<usize>())
            .unwrap_or(0);
        invalid(format!(
            "{name} must be a 1-D array, got {ndim} dimension(s)"
        ))
    })?;
    let v = arr.as_array().to_vec();
    if let Some((i, x)) = v.iter().enumerate().find(|(_, x)| !x.is_finite()) {
        return Err(invalid(format!("{name}[{i}] is not finite: {x}")));
    }
    Ok(v)
}

/// A point from any length-2 sequence of numbers.
pub fn point(obj: &Bound<'_, PyAny>, name: &str) -> PyRes<Point2> {
    let v = vector(obj, name)?;
    if v.len() != 2 {
        return Err(invalid(format!(
            "{name} must have 2 coordinates, got {}",
            v.len()
        )));
    }
    Ok(Point2::new(v[0], v[1]))
}

/// A vector from any length-2 sequence of numbers.
pub fn vector2(obj: &Bound<'_, PyAny>, name: &str) -> PyRes<Vector2> {
    point(obj, name).map(|p| p.coords)
}

/// (N, 3) poses.
pub fn poses(obj: &Bound<'_, PyAny>, name: &str) -> PyRes<Vec<Pose2>> {
    Ok(rows::<3>(obj, name)?
        .into_iter()
        .map(|r| Pose2 {
            x: r[0],
            y: r[1],
            yaw: r[2],
        })
        .collect())
}

/// (N, 2) points.
pub fn points(obj: &Bound<'_, PyAny>, name: &str) -> PyRes<Vec<Point2>> {
    Ok(rows::<2>(obj, name)?
        .into_iter()
        .map(|r| Point2::new(r[0], r[1]))
        .collect())
}

/// A seed: a non-negative int, or a `numpy.random.Generator` (SPEC 7) from which one
/// 63-bit integer is drawn.
pub fn seed(obj: &Bound<'_, PyAny>) -> PyRes<u64> {
    if let Ok(v) = obj.extract::<i128>() {
        if v < 0 || v > u64::MAX as i128 {
            return Err(invalid(format!(
                "seed must be a non-negative 64-bit integer, got {v}"
            )));
        }
        return Ok(v as u64);
    }
    if obj.hasattr("integers")? {
        let v: u64 = obj
            .call_method1("integers", (0u64, 1u64 << 63))?
            .extract()?;
        return Ok(v);
    }
    Err(invalid(format!(
        "seed must be an int or a numpy.random.Generator, got {}",
        obj.get_type().name()?
    )))
}

/// A seed argument ([`seed`]) that can carry a Rust default in a `#[pyo3(signature)]`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SeedArg(pub u64);

impl<'a, 'py> FromPyObject<'a, 'py> for SeedArg {
    type Error = PyErr;

    fn extract(obj: Borrowed<'a, 'py, PyAny>) -> PyRes<Self> {
        seed(&obj).map(SeedArg)
    }
}
