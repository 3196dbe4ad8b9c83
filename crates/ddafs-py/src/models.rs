//! The measurement-model kernels, vectorised over numpy arrays.

use ddafs_core::models::batch;
use ddafs_core::{ContactModel, DepthModel};
use numpy::{IntoPyArray, PyArray1};
use pyo3::prelude::*;

use crate::convert;
use crate::error::{invalid, to_py, PyRes};
use crate::shapes::{PyContact, PyConvexPolygon, PySweep};

/// Parses a depth-model name: "linear" (Eq. 9) or "lut" (Eq. 8 tabulated).
pub fn depth_model(name: &str, shape: &ddafs_core::ConvexPolygon) -> PyRes<DepthModel> {
    match name {
        "linear" => Ok(DepthModel::Linear),
        "lut" => Ok(DepthModel::table(shape)),
        other => Err(invalid(format!(
            "model must be 'linear' or 'lut', got {other:?}"
        ))),
    }
}

/// Eq. 5: d = clip(ρ + r − dist(c, SF), 0, ρ) for centres of shape (N, 2).
#[pyfunction]
fn penetration_depth<'py>(
    py: Python<'py>,
    rho: f64,
    sweep: &PySweep,
    centers: &Bound<'py, PyAny>,
) -> PyRes<Bound<'py, PyArray1<f64>>> {
    ddafs_core::error::check_positive("rho", rho).map_err(to_py)?;
    let c = convert::points(centers, "centers")?;
    let s = sweep.inner;
    Ok(py
        .detach(|| batch::penetration_depths(rho, &s, &c))
        .into_pyarray(py))
}

/// α(d) of Eq. 7–9 at each centre: "linear" (d/ρ) or "lut" (Eq. 8, yaw-marginalised).
#[pyfunction]
#[pyo3(signature = (shape, sweep, centers, model="linear"))]
fn depth_alpha<'py>(
    py: Python<'py>,
    shape: &PyConvexPolygon,
    sweep: &PySweep,
    centers: &Bound<'py, PyAny>,
    model: &str,
) -> PyRes<Bound<'py, PyArray1<f64>>> {
    let c = convert::points(centers, "centers")?;
    let m = depth_model(model, &shape.inner)?;
    let s = sweep.inner;
    Ok(py
        .detach(|| batch::depth_alphas(&shape.inner, &m, &s, &c))
        .into_pyarray(py))
}

/// A_int: exact area of the sweep's capsule ∩ the shape at each pose (N, 3).
#[pyfunction]
fn intersected_area<'py>(
    py: Python<'py>,
    shape: &PyConvexPolygon,
    sweep: &PySweep,
    poses: &Bound<'py, PyAny>,
) -> PyRes<Bound<'py, PyArray1<f64>>> {
    let q = convert::poses(poses, "poses")?;
    let s = sweep.inner;
    Ok(py
        .detach(|| batch::intersected_areas(&shape.inner, &s, &q))
        .into_pyarray(py))
}

/// A_max (Eq. 13): the maximum of A_int over all poses for this sweep.
#[pyfunction]
fn max_sweepable_area(py: Python<'_>, shape: &PyConvexPolygon, sweep: &PySweep) -> f64 {
    let s = sweep.inner;
    py.detach(|| ddafs_core::models::max_sweepable_area(&shape.inner, &s))
}

/// P(NC) = 1 − A_int / A_max (Eq. 11) at each pose; with log=True, its logarithm.
#[pyfunction]
#[pyo3(signature = (shape, sweep, poses, log=false))]
fn no_contact_likelihood<'py>(
    py: Python<'py>,
    shape: &PyConvexPolygon,
    sweep: &PySweep,
    poses: &Bound<'py, PyAny>,
    log: bool,
) -> PyRes<Bound<'py, PyArray1<f64>>> {
    let q = convert::poses(poses, "poses")?;
    let s = sweep.inner;
    let v = py.detach(|| {
        if log {
            batch::no_contact_log_likelihoods(&shape.inner, &s, &q)
        } else {
            batch::no_contact_likelihoods(&shape.inner, &s, &q)
        }
    });
    Ok(v.into_pyarray(py))
}

/// P(C | q) of Eq. 15 (densities, normalising constants included) at each pose; with
/// log=True, its logarithm; with vertex_normals=True, normals at a vertex are compared with
/// the vertex's cone of normals.
#[pyfunction]
#[pyo3(signature = (shape, poses, contact, sigma_p, sigma_n, log=false, vertex_normals=false))]
#[allow(clippy::too_many_arguments)]
fn contact_likelihood<'py>(
    py: Python<'py>,
    shape: &PyConvexPolygon,
    poses: &Bound<'py, PyAny>,
    contact: &PyContact,
    sigma_p: f64,
    sigma_n: f64,
    log: bool,
    vertex_normals: bool,
) -> PyRes<Bound<'py, PyArray1<f64>>> {
    let model = ContactModel::new(sigma_p, sigma_n)
        .map_err(to_py)?
        .with_vertex_normals(vertex_normals);
    let q = convert::poses(poses, "poses")?;
    let c = contact.inner;
    let v = py.detach(|| {
        if log {
            batch::contact_log_likelihoods(&shape.inner, &model, &c, &q)
        } else {
            batch::contact_likelihoods(&shape.inner, &model, &c, &q)
        }
    });
    Ok(v.into_pyarray(py))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(penetration_depth, m)?)?;
    m.add_function(wrap_pyfunction!(depth_alpha, m)?)?;
    m.add_function(wrap_pyfunction!(intersected_area, m)?)?;
    m.add_function(wrap_pyfunction!(max_sweepable_area, m)?)?;
    m.add_function(wrap_pyfunction!(no_contact_likelihood, m)?)?;
    m.add_function(wrap_pyfunction!(contact_likelihood, m)?)?;
    Ok(())
}
