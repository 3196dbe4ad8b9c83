//! The simulator: `Scenario`, `run_episode`, and its record (`Episode`, `SweepRecord`).

use ddafs_core::Pose2;
use ddafs_sim::{EpisodeRecord, Scenario, SensorKind, SweepRecord};
use numpy::PyArray2;
use pyo3::prelude::*;

use crate::belief::matrix;
use crate::convert;
use crate::error::{invalid, to_py, PyRes};
use crate::shapes::{PyContact, PyConvexPolygon, PySweep};
use crate::task::{bounds, bounds_tuple, py_sweep, state_to_py, PyTaskSpec};

fn sensor_name(s: SensorKind) -> &'static str {
    match s {
        SensorKind::Ideal => "ideal",
    }
}

/// A simulation scenario: the object's shape and true pose (x, y, yaw), the table
/// (x_min, y_min, x_max, y_max), and the simulated sensor ("ideal": exact stops, Gaussian
/// point noise sigma_p in metres and normal noise sigma_n in radians). The whole object
/// must lie on the table.
#[pyclass(name = "Scenario", module = "ddafs", frozen)]
#[derive(Clone)]
pub struct PyScenario {
    pub inner: Scenario,
}

#[pymethods]
impl PyScenario {
    #[new]
    #[pyo3(signature = (shape, pose, table, sensor="ideal", sigma_p=0.005, sigma_n=6.0_f64.to_radians(), tip_radius=0.0125, height=0.1))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        shape: &PyConvexPolygon,
        pose: &Bound<'_, PyAny>,
        table: (f64, f64, f64, f64),
        sensor: &str,
        sigma_p: f64,
        sigma_n: f64,
        tip_radius: f64,
        height: f64,
    ) -> PyRes<Self> {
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
            sensor: sensor.parse().map_err(to_py)?,
            sigma_p,
            sigma_n,
            tip_radius,
            height,
        };
        inner.validate().map_err(to_py)?;
        Ok(Self { inner })
    }

    /// The object's shape.
    #[getter]
    fn shape(&self) -> PyConvexPolygon {
        PyConvexPolygon {
            inner: self.inner.shape.clone(),
        }
    }

    /// The object's true pose (x, y, yaw).
    #[getter]
    fn pose(&self) -> (f64, f64, f64) {
        let p = self.inner.pose;
        (p.x, p.y, p.yaw)
    }

    /// The table (x_min, y_min, x_max, y_max).
    #[getter]
    fn table(&self) -> (f64, f64, f64, f64) {
        bounds_tuple(&self.inner.table)
    }

    /// The sensor model's name.
    #[getter]
    fn sensor(&self) -> &'static str {
        sensor_name(self.inner.sensor)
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

    fn __repr__(&self) -> String {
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
    inner: SweepRecord,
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

/// The record of one episode (`run_episode`).
#[pyclass(name = "Episode", module = "ddafs", frozen)]
pub struct PyEpisode {
    inner: EpisodeRecord,
}

#[pymethods]
impl PyEpisode {
    /// The final estimate (x, y, yaw); yaw is 0.0 if the task ended before estimating it.
    #[getter]
    fn estimate(&self) -> (f64, f64, f64) {
        let p = self.inner.estimate_pose;
        (p.x, p.y, p.yaw)
    }

    /// Covariance of the final estimate's (x, y, yaw), shape (3, 3).
    #[getter]
    fn covariance<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let c = self.inner.estimate.covariance;
        matrix::<3, 3>(py, |i, j| c[(i, j)])
    }

    /// The true pose (x, y, yaw).
    #[getter]
    fn truth(&self) -> (f64, f64, f64) {
        let p = self.inner.truth;
        (p.x, p.y, p.yaw)
    }

    /// The seed it ran with.
    #[getter]
    fn seed(&self) -> u64 {
        self.inner.seed
    }

    /// Translation error, metres.
    #[getter]
    fn error_translation(&self) -> f64 {
        self.inner.error_translation
    }

    /// Yaw error modulo the shape's symmetry, radians (half the period if never estimated).
    #[getter]
    fn error_yaw(&self) -> f64 {
        self.inner.error_yaw
    }

    /// Error within 5 mm and 5°.
    #[getter]
    fn success(&self) -> bool {
        self.inner.success
    }

    /// Number of sweeps executed.
    #[getter]
    fn sweeps(&self) -> usize {
        self.inner.sweeps.len()
    }

    /// Total estimator time, seconds.
    #[getter]
    fn compute_time_s(&self) -> f64 {
        self.inner.compute_time_s
    }

    /// Tip path: sweeps as executed plus straight transfers between them, metres.
    #[getter]
    fn path_length(&self) -> f64 {
        self.inner.path_length
    }

    /// Whether S1 found the object.
    #[getter]
    fn found(&self) -> bool {
        self.inner.found
    }

    /// How the task ended: "finished", "not-found", or the index of the subtask still
    /// running when the episode stopped (the estimator was lost or the sweep cap was hit).
    #[getter]
    fn state(&self, py: Python<'_>) -> PyRes<Py<PyAny>> {
        state_to_py(py, self.inner.state)
    }

    /// Subtask switches and other events, as (observations before it, message).
    #[getter]
    fn events(&self) -> Vec<(usize, String)> {
        self.inner.event_log.clone()
    }

    /// Every sweep, in order.
    #[getter]
    fn sweep_records(&self) -> Vec<PySweepRecord> {
        self.inner
            .sweeps
            .iter()
            .map(|s| PySweepRecord { inner: s.clone() })
            .collect()
    }

    fn __repr__(&self) -> String {
        let (x, y, yaw) = self.estimate();
        format!(
            "Episode(estimate=({x:.4}, {y:.4}, {yaw:.4}), error_translation={:.4}, error_yaw={:.4}, success={}, sweeps={})",
            self.inner.error_translation,
            self.inner.error_yaw,
            if self.inner.success { "True" } else { "False" },
            self.inner.sweeps.len()
        )
    }
}

/// Runs one episode of `task` in `scenario` with the simulated robot, reproducibly from
/// `seed` (an int or a numpy Generator); the GIL is released while it runs. With `record`
/// (a path), the episode is also written there as an MCAP file (see `read_episode`).
#[pyfunction]
#[pyo3(signature = (task, scenario, seed, record=None))]
fn run_episode(
    py: Python<'_>,
    task: &PyTaskSpec,
    scenario: &PyScenario,
    seed: &Bound<'_, PyAny>,
    record: Option<std::path::PathBuf>,
) -> PyRes<PyEpisode> {
    let seed = convert::seed(seed)?;
    let (t, s) = (&task.inner, &scenario.inner);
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
                    ddafs_sim::record::RecordOptions::default(),
                )
            })
            .map_err(|e| invalid(e.to_string()))?,
    };
    Ok(PyEpisode { inner })
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyScenario>()?;
    m.add_class::<PySweepRecord>()?;
    m.add_class::<PyEpisode>()?;
    m.add_function(wrap_pyfunction!(run_episode, m)?)?;
    Ok(())
}
