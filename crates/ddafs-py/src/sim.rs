//! The simulator: `Scenario`, `run_episode`, and its record (`Episode`, `SweepRecord`).

use ddafs_core::Pose2;
use ddafs_sim::{
    ArmConfig, Episode3Record, EpisodeRecord, Scenario, Scenario3, SensorKind, SweepRecord,
};
use ddafs_sim::{FaultCounts, Faults};
use numpy::{PyArray1, PyArray2, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::belief::matrix;
use crate::convert;
use crate::error::{invalid, to_py, PyRes};
use crate::mesh::PyMesh;
use crate::shapes::{PyContact, PyConvexPolygon, PySweep};
use crate::task::{bounds, bounds_tuple, py_sweep, state_to_py, PyTaskSpec};

fn sensor_name(s: SensorKind) -> &'static str {
    s.name()
}

/// The arm parameters given to `Scenario(...)`, each `None` for its default.
#[derive(Default)]
struct ArmArgs {
    f: Vec<(&'static str, Option<f64>)>,
    average_samples: Option<usize>,
    record_wrenches: Option<bool>,
    line_of_action: Option<bool>,
    friction_cone: Option<bool>,
}

impl ArmArgs {
    fn any(&self) -> bool {
        self.f.iter().any(|(_, v)| v.is_some())
            || self.average_samples.is_some()
            || self.record_wrenches.is_some()
            || self.line_of_action.is_some()
            || self.friction_cone.is_some()
    }

    fn config(&self) -> PyRes<ArmConfig> {
        let mut c = ArmConfig::default();
        for (name, v) in &self.f {
            if let Some(v) = v {
                c.set(name, *v).map_err(to_py)?;
            }
        }
        if let Some(n) = self.average_samples {
            if n == 0 {
                return Err(invalid(
                    "invalid arm.average_samples: must be at least 1, got 0",
                ));
            }
            c.average_samples = n;
        }
        if let Some(b) = self.record_wrenches {
            c.record_wrenches = b;
        }
        if let Some(b) = self.line_of_action {
            c.line_of_action = b;
        }
        if let Some(b) = self.friction_cone {
            c.friction_cone = b;
        }
        c.validate().map_err(to_py)?;
        Ok(c)
    }
}

fn arm_dict<'py>(py: Python<'py>, c: &ArmConfig) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("threshold", c.threshold)?;
    d.set_item("stiffness", c.stiffness)?;
    d.set_item("damping", c.damping)?;
    d.set_item("friction", c.friction)?;
    d.set_item("force_noise", c.force_noise)?;
    d.set_item("torque_noise", c.torque_noise)?;
    d.set_item("force_bias", c.force_bias)?;
    d.set_item("torque_bias", c.torque_bias)?;
    d.set_item("speed", c.speed)?;
    d.set_item("acceleration", c.acceleration)?;
    d.set_item("control_rate", c.control_rate)?;
    d.set_item("sensor_offset", c.sensor_offset)?;
    d.set_item("tip_height", c.tip_height)?;
    d.set_item("kinematic_sigma", c.kinematic_sigma)?;
    d.set_item("average_samples", c.average_samples)?;
    d.set_item("max_line_distance", c.max_line_distance)?;
    d.set_item("record_wrenches", c.record_wrenches)?;
    d.set_item("line_of_action", c.line_of_action)?;
    d.set_item("profile_fraction", c.profile_fraction)?;
    d.set_item("profile_samples", c.profile_samples)?;
    d.set_item("friction_bound", c.friction_bound)?;
    d.set_item("friction_cone", c.friction_cone)?;
    Ok(d)
}

/// The `faults=` argument of `Scenario`: a profile name ("none", "harsh") or a dict of
/// parameter names (`Faults::FIELDS`) to values, with an optional "profile" key applied
/// first; `kinematic_sigma` may be None (no override).
fn faults_from_py(obj: &Bound<'_, PyAny>) -> PyRes<Faults> {
    if let Ok(name) = obj.extract::<String>() {
        return Faults::profile(&name).map_err(to_py);
    }
    let Ok(d) = obj.cast::<PyDict>() else {
        return Err(invalid(format!(
            "faults must be a profile name (\"none\", \"harsh\") or a dict of fault parameters, got {}",
            obj.get_type().name()?
        )));
    };
    let mut f = Faults::none();
    if let Some(p) = d.get_item("profile")? {
        let name: String = p
            .extract()
            .map_err(|_| invalid(format!("faults[\"profile\"] must be a string, got {p}")))?;
        f = Faults::profile(&name).map_err(to_py)?;
    }
    for (k, v) in d.iter() {
        let key: String = k
            .extract()
            .map_err(|_| invalid(format!("faults keys must be strings, got {k}")))?;
        if key == "profile" {
            continue;
        }
        let value = if key == "kinematic_sigma" && v.is_none() {
            0.0
        } else {
            v.extract::<f64>().map_err(|_| {
                invalid(format!(
                    "invalid faults.{key}: expected a number, got {}",
                    v.repr().map(|r| r.to_string()).unwrap_or_default()
                ))
            })?
        };
        f.set(&key, value).map_err(to_py)?;
    }
    Ok(f)
}

/// The faults as a dict of their parameters (counts as ints, drop_hold a bool,
/// kinematic_sigma None without an override).
fn faults_dict<'py>(py: Python<'py>, f: &Faults) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (k, v) in f.values() {
        match k {
            "spike_duration" | "burst_duration" | "late_stop_samples" => {
                d.set_item(k, v as usize)?
            }
            "drop_hold" => d.set_item(k, f.drop_hold)?,
            "kinematic_sigma" => d.set_item(k, f.kinematic_sigma)?,
            _ => d.set_item(k, v)?,
        }
    }
    Ok(d)
}

/// What fired, as a dict of counts.
fn fault_counts_dict<'py>(py: Python<'py>, c: &FaultCounts) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("spikes", c.spikes)?;
    d.set_item("drops", c.drops)?;
    d.set_item("stale", c.stale)?;
    d.set_item("saturated", c.saturated)?;
    d.set_item("bursts", c.bursts)?;
    d.set_item("late_stops", c.late_stops)?;
    d.set_item("free_space_stops", c.free_space_stops)?;
    d.set_item("transient_stops", c.transient_stops)?;
    d.set_item("rejected_contacts", c.rejected_contacts)?;
    Ok(d)
}

/// A simulation scenario: the object's shape and true pose (x, y, yaw), the table
/// (x_min, y_min, x_max, y_max), and the simulated sensor ("ideal": Gaussian point noise
/// sigma_p in metres and normal noise sigma_n in radians, the reported stop off by the arm's
/// stop error (kinematic 1 mm per axis, 1.4 mm past the first touch; see stop_error);
/// "ideal-exact": the same with the paper's exact stop; "arm": a 1 kHz
/// guarded-motion arm with a wrist force-torque sensor, whose keyword-only parameters
/// threshold (50 N), stiffness (50 000 N/m), damping (100 N s/m), friction (0.1),
/// force_noise (1 N), torque_noise (0.02 N m), force_bias (0.5 N), torque_bias
/// (0.01 N m), speed (None: the task's; a given speed must be positive), acceleration
/// (1 m/s^2), control_rate (1000 Hz), sensor_offset (0.2 m), tip_height (0.05 m), kinematic_sigma (0.001 m),
/// average_samples (5), max_line_distance (0.01 m), record_wrenches (True),
/// line_of_action (True: the friction-aware line-of-action contact estimate; False: the
/// frictionless one), friction_bound (0.5: the bound on the friction coefficient the 3-D
/// contact estimate of a Mesh scene assumes) and friction_cone (True: that estimate;
/// False: the raw line of action in 3-D) default as shown). The whole object must lie on the table.
/// With sensor "arm", `faults` adds simulated sensor faults: a profile name ("none",
/// "harsh") or a dict of fault parameters (spike_rate, spike_magnitude, spike_duration,
/// drop_probability, drop_hold, stale_probability, force_drift, torque_drift, force_walk,
/// torque_walk, force_range, torque_range, burst_rate, burst_duration, burst_sigma,
/// late_stop_samples, late_stop_probability, kinematic_sigma), optionally with a
/// "profile" key applied first; see docs/faults.md.
///
/// With a Mesh for `shape`, the scene is 6-DOF: `pose` has six numbers (x, y, z, roll,
/// pitch, yaw; roll, pitch, yaw fixed-axis X, Y, Z, REP 103), the object rests on a support
/// plate raised and tilted with it (the table's outline stays `table`; the plate's height
/// and tilt are the pose's z, roll and pitch) that the tip can touch too, and the sensor is
/// the 3-D ideal one ("ideal" or "ideal-exact") or the arm ("arm", with the same keyword
/// parameters and faults; its contact physics acts on the mesh and the plate, and
/// `tip_height` is unused since every 3-D sweep carries its own heights). `height` is the
/// mesh's own: another value is refused. `table_pose` (keyword-only, 6-DOF only) is the
/// table's planar pose (x, y, yaw) in the robot frame, (0, 0, 0) by default: `pose` and
/// `table` stay in the table's frame, the sweeps, contacts and the episode's truth and
/// estimate are in the robot's; the table is a solid under the plate with vertical sides
/// that the tip can touch too.
#[pyclass(name = "Scenario", module = "ddafs", frozen)]
#[derive(Clone)]
pub struct PyScenario {
    /// The scene, or a 6-DOF scene's planar view (the mesh's footprint at its (x, y, yaw)).
    pub inner: Scenario,
    /// The 6-DOF scene, for a mesh.
    pub spatial: Option<Scenario3>,
}

impl PyScenario {
    /// A planar scenario.
    pub(crate) fn planar_scenario(inner: Scenario) -> Self {
        Self {
            inner,
            spatial: None,
        }
    }

    /// A 6-DOF scenario with its planar view.
    pub(crate) fn spatial_scenario(s: Scenario3) -> PyRes<Self> {
        let height = s.mesh.height();
        let inner = Scenario {
            shape: s.mesh.footprint().clone(),
            pose: Pose2::new(s.pose.x, s.pose.y, s.pose.yaw).map_err(to_py)?,
            table: s.table,
            sensor: s.sensor,
            sigma_p: s.sigma_p,
            sigma_n: s.sigma_n,
            tip_radius: s.tip_radius,
            height,
        };
        Ok(Self {
            inner,
            spatial: Some(s),
        })
    }

    /// The planar scenario, or an error naming `what` for a 6-DOF one.
    pub(crate) fn planar(&self, what: &str) -> PyRes<&Scenario> {
        if self.spatial.is_some() {
            return Err(invalid(format!(
                "{what}: a 6-DOF scenario (a Mesh) runs with run_episode only; its campaign is `ddafs campaign --preset plate-6dof`"
            )));
        }
        Ok(&self.inner)
    }
}

#[pymethods]
impl PyScenario {
    #[new]
    #[pyo3(signature = (shape, pose, table, sensor="ideal", sigma_p=0.005, sigma_n=6.0_f64.to_radians(), tip_radius=0.0125, height=0.1, *, threshold=None, stiffness=None, damping=None, friction=None, force_noise=None, torque_noise=None, force_bias=None, torque_bias=None, speed=None, acceleration=None, control_rate=None, sensor_offset=None, tip_height=None, kinematic_sigma=None, average_samples=None, max_line_distance=None, record_wrenches=None, line_of_action=None, profile_fraction=None, profile_samples=None, friction_bound=None, friction_cone=None, faults=None, table_pose=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        shape: &Bound<'_, PyAny>,
        pose: &Bound<'_, PyAny>,
        table: (f64, f64, f64, f64),
        sensor: &str,
        sigma_p: f64,
        sigma_n: f64,
        tip_radius: f64,
        height: f64,
        threshold: Option<f64>,
        stiffness: Option<f64>,
        damping: Option<f64>,
        friction: Option<f64>,
        force_noise: Option<f64>,
        torque_noise: Option<f64>,
        force_bias: Option<f64>,
        torque_bias: Option<f64>,
        speed: Option<f64>,
        acceleration: Option<f64>,
        control_rate: Option<f64>,
        sensor_offset: Option<f64>,
        tip_height: Option<f64>,
        kinematic_sigma: Option<f64>,
        average_samples: Option<usize>,
        max_line_distance: Option<f64>,
        record_wrenches: Option<bool>,
        line_of_action: Option<bool>,
        profile_fraction: Option<f64>,
        profile_samples: Option<usize>,
        friction_bound: Option<f64>,
        friction_cone: Option<bool>,
        faults: Option<&Bound<'_, PyAny>>,
        table_pose: Option<(f64, f64, f64)>,
    ) -> PyRes<Self> {
        let arm = ArmArgs {
            f: vec![
                ("threshold", threshold),
                ("stiffness", stiffness),
                ("damping", damping),
                ("friction", friction),
                ("force_noise", force_noise),
                ("torque_noise", torque_noise),
                ("force_bias", force_bias),
                ("torque_bias", torque_bias),
                ("speed", speed),
                ("acceleration", acceleration),
                ("control_rate", control_rate),
                ("sensor_offset", sensor_offset),
                ("tip_height", tip_height),
                ("kinematic_sigma", kinematic_sigma),
                ("max_line_distance", max_line_distance),
                ("profile_fraction", profile_fraction),
                ("profile_samples", profile_samples.map(|n| n as f64)),
                ("friction_bound", friction_bound),
            ],
            average_samples,
            record_wrenches,
            line_of_action,
            friction_cone,
        };
        let kind: SensorKind = match sensor.parse().map_err(to_py)? {
            SensorKind::Arm(_) => {
                let mut cfg = arm.config()?;
                if let Some(f) = faults {
                    cfg.faults = faults_from_py(f)?;
                }
                SensorKind::Arm(cfg)
            }
            k => {
                if faults.is_some() {
                    return Err(invalid(format!(
                        "faults need sensor=\"arm\", got sensor={sensor:?}"
                    )));
                }
                if arm.any() {
                    return Err(invalid(format!(
                        "arm parameters (threshold, stiffness, ...) need sensor=\"arm\", got sensor={sensor:?}"
                    )));
                }
                k
            }
        };
        if let Ok(mesh) = shape.cast::<PyMesh>() {
            let q = convert::vector(pose, "pose")?;
            if q.len() != 6 {
                return Err(invalid(format!(
                    "pose of a Mesh must be (x, y, z, roll, pitch, yaw), got {} value(s)",
                    q.len()
                )));
            }
            let s3 = Scenario3 {
                mesh: mesh.get().inner.clone(),
                pose: ddafs_core::geometry::Pose3::from_slice(&q).map_err(to_py)?,
                table: bounds(table)?,
                sensor: kind,
                sigma_p,
                sigma_n,
                tip_radius,
                table_pose: table_pose.map_or(Pose2::default(), |(x, y, yaw)| Pose2 { x, y, yaw }),
            };
            s3.validate().map_err(to_py)?;
            if height != 0.1 {
                return Err(invalid(format!(
                    "height={height}: a Mesh scenario's height is the mesh's own ({} m); leave height at its default",
                    s3.mesh.height()
                )));
            }
            return Self::spatial_scenario(s3);
        }
        let Ok(shape) = shape.cast::<PyConvexPolygon>() else {
            return Err(invalid(format!(
                "shape must be a ConvexPolygon or a Mesh, got {}",
                shape.get_type().name()?
            )));
        };
        if table_pose.is_some() {
            return Err(invalid(
                "table_pose needs a 6-DOF scenario (a Mesh for shape); a planar scene's table is the robot's frame".to_string(),
            ));
        }
        let shape = shape.get();
        let q = convert::vector(pose, "pose")?;
        if q.len() != 3 {
            return Err(invalid(format!(
                "pose must be (x, y, yaw), got {} value(s)",
                q.len()
            )));
        }
        let inner = Scenario {
            shape: shape.inner.clone(),
            pose: Pose2::new(q[0], q[1], q[2]).map_err(to_py)?,
            table: bounds(table)?,
            sensor: kind,
            sigma_p,
            sigma_n,
            tip_radius,
            height,
        };
        inner.validate().map_err(to_py)?;
        Ok(Self::planar_scenario(inner))
    }

    /// The object's shape (a Mesh scenario: the mesh's footprint).
    #[getter]
    fn shape(&self) -> PyConvexPolygon {
        PyConvexPolygon {
            inner: self.inner.shape.clone(),
        }
    }

    /// The mesh of a 6-DOF scenario, else None.
    #[getter]
    fn mesh(&self) -> Option<PyMesh> {
        self.spatial.as_ref().map(|s| PyMesh {
            inner: s.mesh.clone(),
        })
    }

    /// The object's true pose: (x, y, yaw), or (x, y, z, roll, pitch, yaw) for a Mesh.
    #[getter]
    fn pose(&self, py: Python<'_>) -> PyRes<Py<PyAny>> {
        match &self.spatial {
            Some(s) => six(py, &s.pose.to_array()),
            None => {
                let p = self.inner.pose;
                Ok((p.x, p.y, p.yaw).into_pyobject(py)?.into_any().unbind())
            }
        }
    }

    /// The table (x_min, y_min, x_max, y_max), in its own frame.
    #[getter]
    fn table(&self) -> (f64, f64, f64, f64) {
        bounds_tuple(&self.inner.table)
    }

    /// The table's pose (x, y, yaw) in the robot frame of a 6-DOF scenario ((0, 0, 0)
    /// unless given), else None.
    #[getter]
    fn table_pose(&self) -> Option<(f64, f64, f64)> {
        self.spatial
            .as_ref()
            .map(|s| (s.table_pose.x, s.table_pose.y, s.table_pose.yaw))
    }

    /// The sensor model's name.
    #[getter]
    fn sensor(&self) -> &'static str {
        sensor_name(self.inner.sensor)
    }

    /// The ideal sensor's stop error as a dict (kinematic_sigma, depth_mean, depth_sigma,
    /// metres: all 0 for "ideal-exact"), else None.
    #[getter]
    fn stop_error<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        match &self.inner.sensor {
            SensorKind::Ideal(s) => {
                let d = PyDict::new(py);
                d.set_item("kinematic_sigma", s.kinematic_sigma)?;
                d.set_item("depth_mean", s.depth_mean)?;
                d.set_item("depth_sigma", s.depth_sigma)?;
                Ok(Some(d))
            }
            SensorKind::Arm(_) => Ok(None),
        }
    }

    /// The arm's parameters as a dict (sensor "arm"), else None.
    #[getter]
    fn arm<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        match &self.inner.sensor {
            SensorKind::Arm(c) => Ok(Some(arm_dict(py, c)?)),
            SensorKind::Ideal(_) => Ok(None),
        }
    }

    /// The arm's simulated sensor faults as a dict of their parameters (sensor "arm"),
    /// else None.
    #[getter]
    fn faults<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        match &self.inner.sensor {
            SensorKind::Arm(c) => Ok(Some(faults_dict(py, &c.faults)?)),
            SensorKind::Ideal(_) => Ok(None),
        }
    }

    /// Contact point noise of the simulated sensor, metres.
    #[getter]
    fn sigma_p(&self) -> f64 {
        self.inner.sigma_p
    }

    /// Contact normal noise of the simulated sensor, radians.
    #[getter]
    fn sigma_n(&self) -> f64 {
        self.inner.sigma_n
    }

    /// Tip radius, metres (must match the task's).
    #[getter]
    fn tip_radius(&self) -> f64 {
        self.inner.tip_radius
    }

    /// Object height, metres.
    #[getter]
    fn height(&self) -> f64 {
        self.inner.height
    }

    fn __reduce__(&self, py: Python<'_>) -> PyRes<crate::pickle::Reduced> {
        match &self.spatial {
            Some(s3) => crate::pickle::reduce(py, "Scenario3", s3.to_bytes()),
            None => crate::pickle::reduce(py, "Scenario", self.inner.to_bytes()),
        }
    }

    fn __repr__(&self) -> String {
        if let Some(s3) = &self.spatial {
            let p = s3.pose.to_array();
            let t = s3.table.to_array();
            let tp = s3.table_pose;
            // The table's pose only when it is not the identity (the repr of older scenes).
            let placed = if tp == Pose2::default() {
                String::new()
            } else {
                format!(", table_pose=({}, {}, {})", tp.x, tp.y, tp.yaw)
            };
            return format!(
                "Scenario(mesh=<{} triangles>, pose=({}, {}, {}, {}, {}, {}), table=({}, {}, {}, {}), sensor={:?}, sigma_p={}, sigma_n={}, tip_radius={}{placed})",
                s3.mesh.triangles().len(),
                p[0],
                p[1],
                p[2],
                p[3],
                p[4],
                p[5],
                t[0],
                t[1],
                t[2],
                t[3],
                sensor_name(self.inner.sensor),
                s3.sigma_p,
                s3.sigma_n,
                s3.tip_radius
            );
        }
        let s = &self.inner;
        let t = s.table.to_array();
        format!(
            "Scenario(pose=({}, {}, {}), table=({}, {}, {}, {}), sensor={:?}, sigma_p={}, sigma_n={}, tip_radius={}, height={})",
            s.pose.x,
            s.pose.y,
            s.pose.yaw,
            t[0],
            t[1],
            t[2],
            t[3],
            sensor_name(s.sensor),
            s.sigma_p,
            s.sigma_n,
            s.tip_radius,
            s.height
        )
    }
}

/// One sweep of an episode: as planned and as executed (to the stop), its contact, the
/// subtask that planned it and the estimator's compute time.
#[pyclass(name = "SweepRecord", module = "ddafs", frozen)]
pub struct PySweepRecord {
    pub(crate) inner: SweepRecord,
}

#[pymethods]
impl PySweepRecord {
    /// Index of the subtask that planned it.
    #[getter]
    fn subtask(&self) -> usize {
        self.inner.subtask
    }

    /// The sweep as planned.
    #[getter]
    fn planned(&self) -> PySweep {
        py_sweep(&self.inner.planned)
    }

    /// The sweep as executed: from its start to where the tip stopped.
    #[getter]
    fn executed(&self) -> PySweep {
        py_sweep(&self.inner.executed)
    }

    /// The (noisy) contact it ended in, or None.
    #[getter]
    fn contact(&self) -> Option<PyContact> {
        self.inner.contact.map(|inner| PyContact { inner })
    }

    /// Whether the tip was blocked at the start.
    #[getter]
    fn blocked(&self) -> bool {
        self.inner.blocked
    }

    /// Wall-clock time the estimator spent on it (planning and update), seconds.
    #[getter]
    fn compute_s(&self) -> f64 {
        self.inner.compute_s
    }

    /// Simulated execution time, seconds.
    #[getter]
    fn duration_s(&self) -> f64 {
        self.inner.duration_s
    }

    fn __reduce__(&self, py: Python<'_>) -> PyRes<crate::pickle::Reduced> {
        crate::pickle::reduce(py, "SweepRecord", crate::pickle::value_state(&self.inner))
    }

    fn __repr__(&self) -> String {
        let r = &self.inner;
        let (s, e) = (r.executed.start(), r.executed.end());
        format!(
            "SweepRecord(subtask={}, executed=(({:.4}, {:.4}), ({:.4}, {:.4})), contact={}, blocked={})",
            r.subtask,
            s.x,
            s.y,
            e.x,
            e.y,
            if r.contact.is_some() { "True" } else { "False" },
            if r.blocked { "True" } else { "False" }
        )
    }
}

/// The record of one episode (`run_episode`): of a planar task, or of a 6-DOF task (whose
/// estimate and truth have six numbers; the fields of the planar sensors and diagnostics
/// raise DdafsError for it).
#[pyclass(name = "Episode", module = "ddafs", frozen)]
pub struct PyEpisode {
    pub(crate) inner: EpisodeKind,
}

/// A planar episode's record, or a 6-DOF one's (boxed: planar records are what campaigns
/// make by the thousand, so they stay inline).
#[derive(Clone)]
#[allow(clippy::large_enum_variant)]
pub(crate) enum EpisodeKind {
    Planar(EpisodeRecord),
    Spatial(Box<Episode3Record>),
}

impl PyEpisode {
    /// A planar episode.
    pub(crate) fn planar_episode(inner: EpisodeRecord) -> Self {
        Self {
            inner: EpisodeKind::Planar(inner),
        }
    }

    /// The planar record, or an error naming `what` for a 6-DOF episode.
    pub(crate) fn planar(&self, what: &str) -> PyRes<&EpisodeRecord> {
        match &self.inner {
            EpisodeKind::Planar(r) => Ok(r),
            EpisodeKind::Spatial(_) => Err(invalid(format!(
                "Episode.{what}: a 6-DOF episode has none (it has estimate, truth, error_translation, error_rotation, success, converged, finish_reason, found, sweeps, compute_time_s, events)"
            ))),
        }
    }
}

#[pymethods]
impl PyEpisode {
    /// The final estimate: (x, y, yaw) for a planar task (yaw 0.0 if the task ended before
    /// estimating it); (x, y, z, roll, pitch, yaw) for a 6-DOF task.
    #[getter]
    fn estimate(&self, py: Python<'_>) -> PyRes<Py<PyAny>> {
        Ok(match &self.inner {
            EpisodeKind::Planar(r) => {
                let p = r.estimate_pose;
                (p.x, p.y, p.yaw).into_pyobject(py)?.into_any().unbind()
            }
            EpisodeKind::Spatial(r) => six(py, &r.estimate)?,
        })
    }

    /// Covariance of the final estimate's (x, y, yaw), shape (3, 3) (planar tasks).
    #[getter]
    fn covariance<'py>(&self, py: Python<'py>) -> PyRes<Bound<'py, PyArray2<f64>>> {
        let c = self.planar("covariance")?.estimate.covariance;
        Ok(matrix::<3, 3>(py, |i, j| c[(i, j)]))
    }

    /// The true pose: (x, y, yaw), or (x, y, z, roll, pitch, yaw) for a 6-DOF task, in the
    /// robot frame (the scenario's pose on its table at `table_pose`).
    #[getter]
    fn truth(&self, py: Python<'_>) -> PyRes<Py<PyAny>> {
        Ok(match &self.inner {
            EpisodeKind::Planar(r) => {
                let p = r.truth;
                (p.x, p.y, p.yaw).into_pyobject(py)?.into_any().unbind()
            }
            EpisodeKind::Spatial(r) => six(py, &r.truth)?,
        })
    }

    /// The seed it ran with.
    #[getter]
    fn seed(&self) -> u64 {
        match &self.inner {
            EpisodeKind::Planar(r) => r.seed,
            EpisodeKind::Spatial(r) => r.seed,
        }
    }

    /// Translation error, metres: in the plane for a planar task, the 3-D distance of the
    /// origins for a 6-DOF one.
    #[getter]
    fn error_translation(&self) -> f64 {
        match &self.inner {
            EpisodeKind::Planar(r) => r.error_translation,
            EpisodeKind::Spatial(r) => r.error_translation,
        }
    }

    /// Yaw error modulo the shape's symmetry, radians (half the period if never
    /// estimated); planar tasks (a 6-DOF one has error_rotation).
    #[getter]
    fn error_yaw(&self) -> PyRes<f64> {
        Ok(self.planar("error_yaw")?.error_yaw)
    }

    /// Rotation error, radians: the geodesic angle between the estimated and the true
    /// rotation modulo the mesh's symmetries (a 6-DOF task), or the yaw error (a planar
    /// one, where the two agree).
    #[getter]
    fn error_rotation(&self) -> f64 {
        match &self.inner {
            EpisodeKind::Planar(r) => r.error_yaw,
            EpisodeKind::Spatial(r) => r.error_rotation,
        }
    }

    /// Error within 5 mm and 5°.
    #[getter]
    fn success(&self) -> bool {
        match &self.inner {
            EpisodeKind::Planar(r) => r.success,
            EpisodeKind::Spatial(r) => r.success,
        }
    }

    /// Number of sweeps executed.
    #[getter]
    fn sweeps(&self) -> usize {
        match &self.inner {
            EpisodeKind::Planar(r) => r.sweeps.len(),
            EpisodeKind::Spatial(r) => r.sweeps.len(),
        }
    }

    /// Total estimator time, seconds.
    #[getter]
    fn compute_time_s(&self) -> f64 {
        match &self.inner {
            EpisodeKind::Planar(r) => r.compute_time_s,
            EpisodeKind::Spatial(r) => r.compute_time_s,
        }
    }

    /// Tip path: sweeps as executed plus straight transfers between them, metres
    /// (planar tasks).
    #[getter]
    fn path_length(&self) -> PyRes<f64> {
        Ok(self.planar("path_length")?.path_length)
    }

    /// Whether S1 found the object.
    #[getter]
    fn found(&self) -> bool {
        match &self.inner {
            EpisodeKind::Planar(r) => r.found,
            EpisodeKind::Spatial(r) => r.found,
        }
    }

    /// How the task ended: "finished", "not-found", or the index of the subtask still
    /// running when the episode stopped (the estimator was lost or the sweep cap was hit)
    /// (planar tasks).
    #[getter]
    fn state(&self, py: Python<'_>) -> PyRes<Py<PyAny>> {
        state_to_py(py, self.planar("state")?.state)
    }

    /// Subtask switches and other events, as (observations before it, message).
    #[getter]
    fn events(&self) -> Vec<(usize, String)> {
        match &self.inner {
            EpisodeKind::Planar(r) => r.event_log.clone(),
            EpisodeKind::Spatial(r) => r.event_log.clone(),
        }
    }

    /// Every event as (observations before it, kind, message), kinds as
    /// `Localizer.event_records` (planar tasks).
    #[getter]
    fn event_records(&self) -> PyRes<Vec<(usize, &'static str, String)>> {
        Ok(self
            .planar("event_records")?
            .events
            .iter()
            .map(|e| (e.sweep, e.kind.as_str(), e.message.clone()))
            .collect())
    }

    /// Why the task ended (as `Localizer.finish_reason()`), or None if the episode stopped
    /// before it did (lost, or the sweep cap).
    #[getter]
    fn finish_reason(&self) -> Option<String> {
        match &self.inner {
            EpisodeKind::Planar(r) => r.finish_reason.map(str::to_string),
            EpisodeKind::Spatial(r) => r.finish_reason.clone(),
        }
    }

    /// Whether the consistency diagnostic held at the end (`Localizer.consistency()`)
    /// (planar tasks).
    #[getter]
    fn consistent(&self) -> PyRes<bool> {
        Ok(self.planar("consistent")?.consistency.consistent)
    }

    /// Collapses the guard re-seeded from during the episode (planar tasks).
    #[getter]
    fn collapses(&self) -> PyRes<usize> {
        Ok(self.planar("collapses")?.consistency.collapses)
    }

    /// Whether the task ended "converged" (its stop rule's bounds met; for a planar task
    /// with the consistency diagnostic silent; not on a budget, not "inconsistent").
    #[getter]
    fn converged(&self) -> bool {
        match &self.inner {
            EpisodeKind::Planar(r) => r.converged,
            EpisodeKind::Spatial(r) => r.converged,
        }
    }

    /// The truth's Mahalanobis distance from the final estimate in the estimate's own
    /// (reported) covariance, yaw modulo the shape's symmetry; above 3 the truth lies
    /// outside the 3σ ellipsoid (inf for a singular covariance and a non-zero error)
    /// (planar tasks).
    #[getter]
    fn truth_sigmas(&self) -> PyRes<f64> {
        Ok(self.planar("truth_sigmas")?.truth_sigmas)
    }

    /// A confident wrong answer: a planar task's "converged" with the diagnostic silent and
    /// the truth outside the 3σ ellipsoid (`truth_sigmas > 3`), as the campaign summaries'
    /// `converged_wrong` counts; a 6-DOF task's "converged" outside 5 mm and 5°.
    #[getter]
    fn converged_wrong(&self) -> bool {
        match &self.inner {
            EpisodeKind::Planar(r) => r.is_converged_wrong(),
            EpisodeKind::Spatial(r) => r.converged && !r.success,
        }
    }

    /// The simulated wrist FT stream (sensor "arm"; empty for "ideal"), shape (N, 11): one
    /// row per control period with t (simulated seconds of sweep motion since the episode
    /// began), the sweep's index, the measured force (3, N) and torque (3, N m) in the
    /// sensor frame, and the tip centre (3, m) in the table frame (planar tasks).
    #[getter]
    fn wrenches<'py>(&self, py: Python<'py>) -> PyRes<Bound<'py, PyArray2<f64>>> {
        let w = &self.planar("wrenches")?.wrenches;
        let flat: Vec<f64> = w
            .iter()
            .flat_map(|s| {
                let mut row = vec![s.t, s.sweep as f64];
                row.extend_from_slice(&s.force);
                row.extend_from_slice(&s.torque);
                row.extend_from_slice(&s.tip);
                row
            })
            .collect();
        PyArray1::from_vec(py, flat)
            .reshape([w.len(), 11])
            .map_err(|e| invalid(e.to_string()))
    }

    /// What the arm's simulated sensor faults did in the episode: counts of spikes,
    /// drops, stale, saturated (samples), bursts, late_stops, free_space_stops,
    /// transient_stops (stops the stop-profile check threw away) and rejected_contacts (of
    /// those, with the tip touching); all 0 without faults and for the ideal sensor
    /// (planar tasks).
    #[getter]
    fn faults<'py>(&self, py: Python<'py>) -> PyRes<Bound<'py, PyDict>> {
        fault_counts_dict(py, &self.planar("faults")?.faults)
    }

    /// Every sweep, in order (planar tasks; a 6-DOF task's are `sweeps3`).
    #[getter]
    fn sweep_records(&self) -> PyRes<Vec<PySweepRecord>> {
        Ok(self
            .planar("sweep_records")?
            .sweeps
            .iter()
            .map(|s| PySweepRecord { inner: s.clone() })
            .collect())
    }

    /// A 6-DOF task's sweeps, in order, as dicts: subtask, planned (start, end), stop,
    /// contact ((point, normal) or None), blocked, compute_s; empty for a planar task.
    #[getter]
    fn sweeps3<'py>(&self, py: Python<'py>) -> PyRes<Vec<Bound<'py, PyDict>>> {
        let EpisodeKind::Spatial(r) = &self.inner else {
            return Ok(Vec::new());
        };
        r.sweeps
            .iter()
            .map(|s| {
                let d = PyDict::new(py);
                d.set_item("subtask", s.subtask)?;
                d.set_item("planned", (s.planned[0], s.planned[1]))?;
                d.set_item("stop", s.stop)?;
                d.set_item("contact", s.contact.map(|c| (c[0], c[1])))?;
                d.set_item("blocked", s.blocked)?;
                d.set_item("compute_s", s.compute_s)?;
                Ok(d)
            })
            .collect()
    }

    fn __reduce__(&self, py: Python<'_>) -> PyRes<crate::pickle::Reduced> {
        match &self.inner {
            EpisodeKind::Planar(r) => crate::pickle::reduce(py, "Episode", r.to_bytes()),
            EpisodeKind::Spatial(r) => crate::pickle::reduce(py, "Episode3", r.to_bytes()),
        }
    }

    fn __repr__(&self) -> String {
        match &self.inner {
            EpisodeKind::Planar(r) => {
                let p = r.estimate_pose;
                format!(
                    "Episode(estimate=({:.4}, {:.4}, {:.4}), error_translation={:.4}, error_yaw={:.4}, success={}, sweeps={})",
                    p.x,
                    p.y,
                    p.yaw,
                    r.error_translation,
                    r.error_yaw,
                    if r.success { "True" } else { "False" },
                    r.sweeps.len()
                )
            }
            EpisodeKind::Spatial(r) => {
                let e = r.estimate;
                format!(
                    "Episode(estimate=({:.4}, {:.4}, {:.4}, {:.4}, {:.4}, {:.4}), error_translation={:.4}, error_rotation={:.4}, success={}, sweeps={})",
                    e[0],
                    e[1],
                    e[2],
                    e[3],
                    e[4],
                    e[5],
                    r.error_translation,
                    r.error_rotation,
                    if r.success { "True" } else { "False" },
                    r.sweeps.len()
                )
            }
        }
    }
}

/// Six numbers as a Python tuple.
fn six(py: Python<'_>, v: &[f64; 6]) -> PyRes<Py<PyAny>> {
    Ok((v[0], v[1], v[2], v[3], v[4], v[5])
        .into_pyobject(py)?
        .into_any()
        .unbind())
}

/// Runs one episode of `task` in `scenario` with the simulated robot, reproducibly from
/// `seed` (an int or a numpy Generator); the GIL is released while it runs. With `record`
/// (a path), the episode is also written there as an MCAP file (see `read_episode`), with
/// `profile` "foxglove" (the default) or "ros2" (a rosbag2 MCAP file of standard ROS 2
/// types in CDR; docs/ros2.md). A 6-DOF episode (a Mesh scenario) is recorded as a 6-DOF
/// log (the mesh, the 6-DOF frames, estimates and particles; docs/recording.md), with the
/// "foxglove" profile only: "ros2" raises DdafsError.
#[pyfunction]
#[pyo3(signature = (task, scenario, seed, record=None, profile="foxglove"))]
fn run_episode(
    py: Python<'_>,
    task: &PyTaskSpec,
    scenario: &PyScenario,
    seed: &Bound<'_, PyAny>,
    record: Option<std::path::PathBuf>,
    profile: &str,
) -> PyRes<PyEpisode> {
    let seed = convert::seed(seed)?;
    let profile: ddafs_sim::record::Profile = profile
        .parse()
        .map_err(|e: ddafs_sim::record::RecordError| invalid(e.to_string()))?;
    let t = &task.inner;
    if let Some(s3) = &scenario.spatial {
        let inner = match record {
            None => py
                .detach(|| ddafs_sim::run_episode3(t, s3, seed))
                .map_err(to_py)?,
            Some(path) => py
                .detach(|| {
                    ddafs_sim::record::record_episode3(
                        t,
                        s3,
                        seed,
                        &path,
                        ddafs_sim::record::RecordOptions {
                            profile,
                            ..Default::default()
                        },
                    )
                })
                .map_err(|e| invalid(e.to_string()))?,
        };
        return Ok(PyEpisode {
            inner: EpisodeKind::Spatial(Box::new(inner)),
        });
    }
    let s = &scenario.inner;
    let inner = match record {
        None => py
            .detach(|| ddafs_sim::run_episode(t, s, seed))
            .map_err(to_py)?,
        Some(path) => py
            .detach(|| {
                ddafs_sim::record::record_episode(
                    t,
                    s,
                    seed,
                    &path,
                    ddafs_sim::record::RecordOptions {
                        profile,
                        ..Default::default()
                    },
                )
            })
            .map_err(|e| invalid(e.to_string()))?,
    };
    Ok(PyEpisode::planar_episode(inner))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyScenario>()?;
    m.add_class::<PySweepRecord>()?;
    m.add_class::<PyEpisode>()?;
    m.add_function(wrap_pyfunction!(run_episode, m)?)?;
    Ok(())
}
