//! `contact_from_wrench`: a wrist FT reading and a spherical tip turned into a contact.

use ddafs_core::sensing::{
    contact_from_wrench as core_contact, contact_from_wrench_in_cone, contact_from_wrench_on_line,
    FrictionCone, SphereTip, Wrench, WrenchContact,
};
use ddafs_core::stop_profile::StopProfile;
use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use pyo3::prelude::*;

use crate::convert;
use crate::error::{invalid, to_py, PyRes};
use crate::shapes::PyContact;

fn vec3(obj: &Bound<'_, PyAny>, name: &str) -> PyRes<Vector3<f64>> {
    let v = convert::vector(obj, name)?;
    if v.len() != 3 {
        return Err(invalid(format!(
            "{name} must have 3 values, got {}",
            v.len()
        )));
    }
    Ok(Vector3::new(v[0], v[1], v[2]))
}

fn rotation(obj: &Bound<'_, PyAny>) -> PyRes<UnitQuaternion<f64>> {
    let rows = convert::rows::<3>(obj, "sensor_rotation")?;
    if rows.len() != 3 {
        return Err(invalid(format!(
            "sensor_rotation must be a 3 x 3 rotation matrix, got {} row(s)",
            rows.len()
        )));
    }
    let m = Matrix3::from_fn(|i, j| rows[i][j]);
    if !m.iter().all(|v| v.is_finite()) {
        return Err(invalid("sensor_rotation must be finite"));
    }
    let err = (m.transpose() * m - Matrix3::identity()).norm();
    if err > 1e-6 || m.determinant() <= 0.0 {
        return Err(invalid(format!(
            "sensor_rotation must be a rotation matrix (orthonormal, determinant +1); |RᵀR − I| = {err:.3e}, det = {:.6}",
            m.determinant()
        )));
    }
    Ok(UnitQuaternion::from_rotation_matrix(
        &Rotation3::from_matrix_unchecked(m),
    ))
}

/// A contact estimated from a wrist wrench (`contact_from_wrench`).
#[pyclass(name = "WrenchContact", module = "ddafs", frozen)]
pub struct PyWrenchContact {
    pub(crate) inner: WrenchContact,
}

#[pymethods]
impl PyWrenchContact {
    /// The contact point (x, y, z), table frame, metres.
    #[getter]
    fn point(&self) -> (f64, f64, f64) {
        let p = self.inner.point;
        (p.x, p.y, p.z)
    }

    /// The unit normal (x, y, z), table frame, out of the object.
    #[getter]
    fn normal(&self) -> (f64, f64, f64) {
        let n = self.inner.normal;
        (n.x, n.y, n.z)
    }

    /// The planar contact for the estimators (no normal for a touch from above).
    #[getter]
    fn contact(&self) -> PyContact {
        PyContact {
            inner: self.inner.contact,
        }
    }

    /// |F|, newtons.
    #[getter]
    fn force(&self) -> f64 {
        self.inner.force
    }

    /// |τ − c × F|, N m: how far the torque is from a frictionless sphere contact's.
    #[getter]
    fn torque_residual(&self) -> f64 {
        self.inner.torque_residual
    }

    /// Distance of the force's line of action from the sphere centre, metres.
    #[getter]
    fn line_distance(&self) -> f64 {
        self.inner.line_distance
    }

    /// Whether the force line passes within `max_line_distance` metres of the centre
    /// (default: DEFAULT_LINE_DISTANCE_RATIO x tip_radius + DEFAULT_LINE_DISTANCE_NOISE,
    /// i.e. friction up to mu = 1 plus 3 mm of sensor noise) and, when `travel` was given,
    /// the normal opposes the motion.
    #[pyo3(signature = (max_line_distance=None))]
    fn plausible(&self, max_line_distance: Option<f64>) -> PyRes<bool> {
        match max_line_distance {
            None => Ok(self.inner.plausible_default()),
            Some(d) if d.is_finite() && d >= 0.0 => Ok(self.inner.plausible(d)),
            Some(d) => Err(invalid(format!(
                "max_line_distance must be finite and non-negative, got {d}"
            ))),
        }
    }

    /// Whether the normal opposes the direction of travel (n . t <= 0.5, at most 30 degrees
    /// past perpendicular to the motion); None if no `travel` was given. False is the
    /// signature of a force with the wrong sign.
    #[getter]
    fn opposes_travel(&self) -> Option<bool> {
        self.inner.opposes_travel()
    }

    /// n . t: the cosine of the angle between the normal and the direction of travel, or
    /// None if no `travel` was given.
    #[getter]
    fn along_travel(&self) -> Option<f64> {
        self.inner.along_travel
    }

    /// The tip radius the estimate was made with, metres.
    #[getter]
    fn tip_radius(&self) -> f64 {
        self.inner.tip_radius
    }

    fn __reduce__(&self, py: Python<'_>) -> PyRes<crate::pickle::Reduced> {
        crate::pickle::reduce(py, "WrenchContact", crate::pickle::value_state(&self.inner))
    }

    fn __repr__(&self) -> String {
        let (p, n) = (self.inner.point, self.inner.normal);
        format!(
            "WrenchContact(point=({:.4}, {:.4}, {:.4}), normal=({:.4}, {:.4}, {:.4}), force={:.3}, torque_residual={:.4}, line_distance={:.5})",
            p.x, p.y, p.z, n.x, n.y, n.z, self.inner.force, self.inner.torque_residual, self.inner.line_distance
        )
    }
}

/// Estimates the contact point and normal from a wrist wrench, modelling the touch as a
/// frictionless point contact on a spherical tip: the normal is the force's direction
/// (the force the object exerts on the tool) and the point lies on the sphere opposite it;
/// the torque is checked against that model (`torque_residual`, `line_distance`).
///
/// `force` (N) and `torque` (N m, about the sensor origin) are in the sensor frame;
/// `tip_centre` is the sphere's centre in the sensor frame and `tip_radius` its radius; the
/// sensor frame's pose in the table frame is `sensor_position` and `sensor_rotation` (a
/// 3 x 3 rotation matrix, sensor to table; identity if None). A force below `min_force`
/// newtons raises `DdafsError`. `model="line"` instead places the contact where the force's
/// line of action enters the sphere (friction-aware), with the sphere's normal there: the
/// model to use for a tip that slides along the object. `travel` (table frame, 2 or 3
/// values, any length) is the direction in which the tip was moving; with it
/// `opposes_travel` flags a force with the wrong sign. `model="cone"` (needs `travel`) keeps
/// the line of action's normal where Coulomb friction can put it, within atan
/// `friction_bound` of the force, as the posterior mean given the reading's errors
/// (`force_sigma` N and `torque_sigma` N m per axis; the defaults are the arm's: 1 N and
/// 0.02 N m of noise averaged over 5 samples, with 0.5 N and 0.01 N m of bias):
/// `contact_from_wrench_in_cone`, the arm's estimate in 3-D.
#[pyfunction]
#[pyo3(signature = (force, torque, tip_centre, tip_radius, sensor_position=None, sensor_rotation=None, min_force=1.0, model="frictionless", travel=None, friction_bound=0.5, force_sigma=0.67, torque_sigma=0.0134))]
#[allow(clippy::too_many_arguments)]
fn contact_from_wrench(
    force: &Bound<'_, PyAny>,
    torque: &Bound<'_, PyAny>,
    tip_centre: &Bound<'_, PyAny>,
    tip_radius: f64,
    sensor_position: Option<&Bound<'_, PyAny>>,
    sensor_rotation: Option<&Bound<'_, PyAny>>,
    min_force: f64,
    model: &str,
    travel: Option<&Bound<'_, PyAny>>,
    friction_bound: f64,
    force_sigma: f64,
    torque_sigma: f64,
) -> PyRes<PyWrenchContact> {
    let estimate = match model {
        "frictionless" => core_contact,
        "line" | "cone" => contact_from_wrench_on_line,
        other => {
            return Err(invalid(format!(
                "unknown model {other:?}; expected \"frictionless\", \"line\" or \"cone\""
            )))
        }
    };
    let w = Wrench::new(vec3(force, "force")?, vec3(torque, "torque")?);
    let c = vec3(tip_centre, "tip_centre")?;
    let tip = SphereTip::new(Point3::from(c), tip_radius).map_err(to_py)?;
    let t = match sensor_position {
        Some(p) => vec3(p, "sensor_position")?,
        None => Vector3::zeros(),
    };
    let r = match sensor_rotation {
        Some(m) => rotation(m)?,
        None => UnitQuaternion::identity(),
    };
    let pose = Isometry3::from_parts(Translation3::from(t), r);
    let travel = match travel {
        Some(t) => {
            let v = convert::vector(t, "travel")?;
            Some(match v.len() {
                2 => Vector3::new(v[0], v[1], 0.0),
                3 => Vector3::new(v[0], v[1], v[2]),
                n => return Err(invalid(format!("travel must have 2 or 3 values, got {n}"))),
            })
        }
        None => None,
    };
    if model == "cone" {
        let Some(t) = travel else {
            return Err(invalid(
                "model=\"cone\" needs travel: the direction the tip was moving",
            ));
        };
        let cone = FrictionCone {
            bound: friction_bound,
            force_sigma,
            torque_sigma,
        };
        let inner =
            contact_from_wrench_in_cone(&w, &tip, &pose, min_force, &t, &cone).map_err(to_py)?;
        return Ok(PyWrenchContact { inner });
    }
    let mut inner = estimate(&w, &tip, &pose, min_force).map_err(to_py)?;
    if let Some(t) = travel {
        inner = inner.with_travel(&t).map_err(to_py)?;
    }
    Ok(PyWrenchContact { inner })
}

/// Judges a guarded stop from its force profile (`StopProfile::judge`): `forces` (N, 3), the
/// readings after the one that fired, oldest first, and the stop's `threshold` (N).
/// "sustained" when at least half of the first `samples` keep |F| at or above `fraction` ·
/// threshold (a contact), "transient" otherwise (a spike, a burst), "unjudged" for none.
/// The defaults are `StopProfile::DEFAULT_FRACTION` and `DEFAULT_SAMPLES`, spelt out for
/// the signature (a core unit test pins them).
#[pyfunction]
#[pyo3(signature = (forces, threshold, fraction=0.5, samples=10))]
fn judge_stop_profile(
    forces: &Bound<'_, PyAny>,
    threshold: f64,
    fraction: f64,
    samples: usize,
) -> PyRes<&'static str> {
    let check = StopProfile::new(fraction, samples).map_err(to_py)?;
    let f: Vec<Vector3<f64>> = convert::rows::<3>(forces, "forces")?
        .into_iter()
        .map(Vector3::from)
        .collect();
    Ok(check.judge(threshold, &f).map_err(to_py)?.as_str())
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyWrenchContact>()?;
    m.add_function(wrap_pyfunction!(contact_from_wrench, m)?)?;
    m.add_function(wrap_pyfunction!(judge_stop_profile, m)?)?;
    m.add(
        "DEFAULT_LINE_DISTANCE_RATIO",
        ddafs_core::sensing::DEFAULT_LINE_DISTANCE_RATIO,
    )?;
    m.add(
        "DEFAULT_LINE_DISTANCE_NOISE",
        ddafs_core::sensing::DEFAULT_LINE_DISTANCE_NOISE,
    )?;
    m.add(
        "MAX_NORMAL_ALONG_TRAVEL",
        ddafs_core::sensing::MAX_NORMAL_ALONG_TRAVEL,
    )?;
    Ok(())
}
