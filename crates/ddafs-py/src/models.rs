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
/// the vertex's cone of normals. `friction` (μ, or a (min, max) prior), `friction_point`,
/// `spurious` (ε) and `spurious_area` select the robust models (see `ParticleBelief`);
/// `sweep`, the travelled sweep that ended in the contact, gives friction its sliding
/// direction (without it the tilt may go either way).
#[pyfunction]
#[pyo3(signature = (shape, poses, contact, sigma_p, sigma_n, log=false, vertex_normals=false, sweep=None, friction=None, friction_point="frictionless", spurious=0.0, spurious_area=1.0))]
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
    sweep: Option<&PySweep>,
    friction: Option<&Bound<'py, PyAny>>,
    friction_point: &str,
    spurious: f64,
    spurious_area: f64,
) -> PyRes<Bound<'py, PyArray1<f64>>> {
    let model = ContactModel::new(sigma_p, sigma_n)
        .map_err(to_py)?
        .with_vertex_normals(vertex_normals);
    let model = robust_model(model, friction, friction_point, spurious, spurious_area)?;
    let q = convert::poses(poses, "poses")?;
    let c = contact.inner;
    let sw = sweep.map(|s| s.inner);
    let v = py.detach(|| {
        let mut v = match &sw {
            Some(s) => batch::contact_log_likelihoods_on_sweep(&shape.inner, &model, &c, s, &q),
            None => batch::contact_log_likelihoods(&shape.inner, &model, &c, &q),
        };
        if !log {
            v.iter_mut().for_each(|l| *l = l.exp());
        }
        v
    });
    Ok(v.into_pyarray(py))
}

/// The contact model with the robust options of issue 10: `friction` a known μ (float) or
/// a (min, max) uniform prior, `friction_point` "frictionless" (the sensor reports the
/// sphere point opposite the force) or "line", and the spurious mixture's ε and region area.
pub fn robust_model(
    model: ContactModel,
    friction: Option<&Bound<'_, PyAny>>,
    friction_point: &str,
    spurious: f64,
    spurious_area: f64,
) -> PyRes<ContactModel> {
    robust_model_grid(model, friction, friction_point, 0, spurious, spurious_area)
}

/// As [`robust_model`], with one μ shared by every contact marginalised over
/// `friction_grid` values across the prior (0: off).
pub fn robust_model_grid(
    model: ContactModel,
    friction: Option<&Bound<'_, PyAny>>,
    friction_point: &str,
    friction_grid: usize,
    spurious: f64,
    spurious_area: f64,
) -> PyRes<ContactModel> {
    use ddafs_core::models::{Friction, ReportedPoint};
    let point = match friction_point {
        "frictionless" => ReportedPoint::Frictionless,
        "line" => ReportedPoint::Line,
        other => {
            return Err(invalid(format!(
                "friction_point must be 'frictionless' or 'line', got {other:?}"
            )))
        }
    };
    let friction = match friction {
        None => None,
        Some(obj) if obj.is_none() => None,
        Some(obj) => {
            let f = if let Ok(mu) = obj.extract::<f64>() {
                Friction::known(mu, point)
            } else if let Ok((lo, hi)) = obj.extract::<(f64, f64)>() {
                Friction::new(lo, hi, point)
            } else {
                return Err(invalid(
                    "friction must be a coefficient μ or a (min, max) pair".to_string(),
                ));
            };
            Some(f.and_then(|f| f.with_grid(friction_grid)).map_err(to_py)?)
        }
    };
    model
        .with_friction(friction)
        .with_spurious(spurious, spurious_area)
        .map_err(to_py)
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
