//! Tasks and the loop: `TaskSpec`, `GuardedSweep`, `Localizer`.

use std::path::{Path, PathBuf};

use ddafs_core::task::EstimatorSpec;
use ddafs_core::{Bounds, GuardedSweep, Localizer, Observation, SubtaskState, Sweep, TaskSpec};
use numpy::PyArray2;
use pyo3::prelude::*;
use pyo3::types::PyString;

use crate::belief::{matrix, PyGridBelief, PyParticleBelief};
use crate::convert::SeedArg;
use crate::error::{invalid, to_py, PyRes};
use crate::shapes::{PyContact, PyConvexPolygon, PySweep};

/// A subtask state as Python sees it: the running subtask's index, or "finished" /
/// "not-found".
pub(crate) fn state_to_py(py: Python<'_>, state: SubtaskState) -> PyRes<Py<PyAny>> {
    Ok(match state {
        SubtaskState::Running { index } => index.into_pyobject(py)?.into_any().unbind(),
        SubtaskState::Finished => PyString::new(py, "finished").into_any().unbind(),
        SubtaskState::NotFound => PyString::new(py, "not-found").into_any().unbind(),
    })
}

/// (x_min, y_min, x_max, y_max) as validated bounds.
pub(crate) fn bounds(b: (f64, f64, f64, f64)) -> PyRes<Bounds> {
    Bounds::new(b.0, b.1, b.2, b.3).map_err(to_py)
}

/// Bounds as a Python tuple.
pub(crate) fn bounds_tuple(b: &Bounds) -> (f64, f64, f64, f64) {
    let a = b.to_array();
    (a[0], a[1], a[2], a[3])
}

/// A localisation task (paper, Section IV-B): its uncertain DOFs, the sensor noise it
/// assumes, the tip, and its subtasks. The object's shape and the table are not part of it.
#[pyclass(name = "TaskSpec", module = "ddafs", frozen)]
#[derive(Clone)]
pub struct PyTaskSpec {
    pub inner: TaskSpec,
}

fn read_task_file(path: &Path) -> PyRes<TaskSpec> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| invalid(format!("cannot read task file {}: {e}", path.display())))?;
    TaskSpec::from_toml_str(&text).map_err(|e| invalid(format!("{}: {e}", path.display())))
}

#[pymethods]
impl PyTaskSpec {
    /// The paper's rectangle task: S1 a grid and raster until the first contact, then S2 with
    /// `particles` particles and the open-loop face sequence, stopping at 5 mm / 5° (2σ) or
    /// after four contacts. mode "ddafs" (default): contact hand-off and resample-move;
    /// "paper": the paper's grid hand-off and pruning-only filter.
    #[staticmethod]
    #[pyo3(signature = (particles=16000, policy="open-loop", mode="ddafs"))]
    fn paper_rectangle(particles: usize, policy: &str, mode: &str) -> PyRes<Self> {
        let paper_mode = match mode {
            "paper" => true,
            "ddafs" => false,
            other => {
                return Err(invalid(format!(
                    "unknown mode {other:?}; expected \"ddafs\" or \"paper\""
                )))
            }
        };
        let mut inner = TaskSpec::paper_rectangle(particles, paper_mode).map_err(to_py)?;
        inner.set_policy(policy).map_err(to_py)?;
        Ok(Self { inner })
    }

    /// A task from TOML: a str that names an existing file (or an os.PathLike) is read,
    /// any other str is parsed as TOML text. Errors name the field and the problem.
    #[staticmethod]
    fn from_toml(py: Python<'_>, text_or_path: &Bound<'_, PyAny>) -> PyRes<Self> {
        let inner = if text_or_path.is_instance_of::<PyString>() {
            let s: String = text_or_path.extract()?;
            let path = PathBuf::from(&s);
            if path.is_file() {
                py.detach(|| read_task_file(&path))?
            } else if !s.contains('\n') && !s.contains('=') {
                return Err(invalid(format!(
                    "no task file {s:?}, and the text is not TOML (no key = value)"
                )));
            } else {
                py.detach(|| TaskSpec::from_toml_str(&s)).map_err(to_py)?
            }
        } else if let Ok(path) = text_or_path.extract::<PathBuf>() {
            py.detach(|| read_task_file(&path))?
        } else {
            return Err(invalid(format!(
                "text_or_path must be TOML text or a path, got {}",
                text_or_path.get_type().name()?
            )));
        };
        Ok(Self { inner })
    }

    /// The task as TOML text (from_toml reads it back).
    fn to_toml(&self) -> String {
        self.inner.to_toml_string()
    }

    /// The task's name.
    #[getter]
    fn name(&self) -> String {
        self.inner.name.clone()
    }

    /// The particle count of the first particle subtask (S2), or None.
    #[getter]
    fn particles(&self) -> Option<usize> {
        self.inner.subtasks.iter().find_map(|s| match s.estimator {
            EstimatorSpec::Particles { count, .. } => Some(count),
            _ => None,
        })
    }

    /// The subtasks' names, in order.
    #[getter]
    fn subtasks(&self) -> Vec<String> {
        self.inner.subtasks.iter().map(|s| s.name.clone()).collect()
    }

    /// Tip radius r, metres.
    #[getter]
    fn tip_radius(&self) -> f64 {
        self.inner.tip_radius
    }

    /// Assumed contact-point noise σ_P, metres.
    #[getter]
    fn sigma_p(&self) -> f64 {
        self.inner.sigma_p
    }

    /// Assumed contact-normal noise σ_n, radians.
    #[getter]
    fn sigma_n(&self) -> f64 {
        self.inner.sigma_n()
    }

    fn __repr__(&self) -> String {
        let particles = self
            .particles()
            .map_or_else(|| "None".to_string(), |n| n.to_string());
        let names: Vec<String> = self.subtasks().iter().map(|n| format!("{n:?}")).collect();
        format!(
            "TaskSpec(name={:?}, subtasks=[{}], particles={particles})",
            self.inner.name,
            names.join(", ")
        )
    }
}

/// A guarded point-to-point sweep for the robot: move the tip from `sweep.start` towards
/// `sweep.end` at `speed` (m/s), stopping at the first contact.
#[pyclass(name = "GuardedSweep", module = "ddafs", frozen)]
#[derive(Clone)]
pub struct PyGuardedSweep {
    pub inner: GuardedSweep,
}

#[pymethods]
impl PyGuardedSweep {
    #[new]
    fn new(sweep: &PySweep, speed: f64) -> PyRes<Self> {
        ddafs_core::error::check_positive("speed", speed).map_err(to_py)?;
        Ok(Self {
            inner: GuardedSweep {
                sweep: sweep.inner,
                speed,
            },
        })
    }

    /// The planned sweep (start, end, tip radius).
    #[getter]
    fn sweep(&self) -> PySweep {
        PySweep {
            inner: self.inner.sweep,
        }
    }

    /// Commanded tip speed, metres per second.
    #[getter]
    fn speed(&self) -> f64 {
        self.inner.speed
    }

    fn __repr__(&self) -> String {
        let s = &self.inner.sweep;
        format!(
            "GuardedSweep(Sweep(({}, {}), ({}, {}), radius={}), speed={})",
            s.start().x,
            s.start().y,
            s.end().x,
            s.end().y,
            s.radius(),
            self.inner.speed
        )
    }
}

/// Runs a TaskSpec for one object on one table: `next_action()` plans a guarded sweep, the
/// robot executes it, `observe()` takes the outcome; each subtask's belief is handed to the
/// next (S1's grid posterior to S2's particles).
#[pyclass(name = "Localizer", module = "ddafs")]
pub struct PyLocalizer {
    inner: Localizer,
}

#[pymethods]
impl PyLocalizer {
    #[new]
    #[pyo3(signature = (task, shape, table, seed=SeedArg(0)))]
    fn new(
        py: Python<'_>,
        task: &PyTaskSpec,
        shape: &PyConvexPolygon,
        table: (f64, f64, f64, f64),
        seed: SeedArg,
    ) -> PyRes<Self> {
        let table = bounds(table)?;
        let (t, s) = (&task.inner, &shape.inner);
        let inner = py
            .detach(|| Localizer::new(t, s, table, seed.0))
            .map_err(to_py)?;
        Ok(Self { inner })
    }

    /// The next guarded sweep to execute, or None once the task has ended. Calling it twice
    /// without an observation returns the same sweep.
    fn next_action(&mut self, py: Python<'_>) -> Option<PyGuardedSweep> {
        let inner = &mut self.inner;
        py.detach(|| inner.next_action())
            .map(|inner| PyGuardedSweep { inner })
    }

    /// Takes the outcome of the last planned sweep: `travelled` runs from its start to where
    /// the tip stopped; `contact` is the contact it stopped on, if any; `blocked` says the
    /// tip could not start (it carries no contact). On error nothing changes.
    #[pyo3(signature = (travelled, contact=None, blocked=false))]
    fn observe(
        &mut self,
        py: Python<'_>,
        travelled: &PySweep,
        contact: Option<&PyContact>,
        blocked: bool,
    ) -> PyRes<()> {
        if blocked && contact.is_some() {
            return Err(invalid(
                "observation: a blocked sweep carries no contact; pass contact=None",
            ));
        }
        let obs = Observation {
            travelled: travelled.inner,
            contact: contact.map(|c| c.inner),
            blocked,
        };
        let inner = &mut self.inner;
        py.detach(|| inner.observe(&obs)).map_err(to_py)
    }

    /// The current estimate (x, y, yaw): yaw is None until a subtask estimates it (S2).
    fn estimate(&self, py: Python<'_>) -> (f64, f64, Option<f64>) {
        let inner = &self.inner;
        let e = py.detach(|| inner.estimate());
        (e.x, e.y, e.yaw)
    }

    /// Covariance of (x, y, yaw), shape (3, 3); the yaw row and column are zero while yaw
    /// is unknown.
    fn covariance<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let inner = &self.inner;
        let c = py.detach(|| inner.estimate().covariance);
        matrix::<3, 3>(py, |i, j| c[(i, j)])
    }

    /// The running subtask's index, or "finished" / "not-found" once the task has ended.
    fn subtask(&self, py: Python<'_>) -> PyRes<Py<PyAny>> {
        state_to_py(py, self.inner.subtask())
    }

    /// Whether the task has ended (finished or not found).
    fn is_done(&self) -> bool {
        self.inner.is_done()
    }

    /// What happened so far, as (observations before it, message).
    #[getter]
    fn events(&self) -> Vec<(usize, String)> {
        self.inner
            .events()
            .iter()
            .map(|e| (e.sweep, e.message.clone()))
            .collect()
    }

    /// Sweeps observed so far (blocked starts not counted).
    #[getter]
    fn total_sweeps(&self) -> usize {
        self.inner.total_sweeps()
    }

    /// The task being run.
    #[getter]
    fn task(&self) -> PyTaskSpec {
        PyTaskSpec {
            inner: self.inner.spec().clone(),
        }
    }

    /// The object model.
    #[getter]
    fn shape(&self) -> PyConvexPolygon {
        PyConvexPolygon {
            inner: self.inner.shape().clone(),
        }
    }

    /// The search region (x_min, y_min, x_max, y_max).
    #[getter]
    fn region(&self) -> (f64, f64, f64, f64) {
        bounds_tuple(&self.inner.region())
    }

    /// A copy of S1's grid while S1 runs, else None.
    fn grid(&self) -> Option<PyGridBelief> {
        self.inner.grid().map(|g| PyGridBelief { inner: g.clone() })
    }

    /// A copy of S2's particles while S2 runs or after it finished, else None.
    fn particles(&self) -> Option<PyParticleBelief> {
        self.inner
            .particles()
            .map(|p| PyParticleBelief { inner: p.clone() })
    }

    /// The reward terms (Eq. 1) of the sweep the information-driven policy chose last, as a
    /// dict (information, motion, computation, motion_raw, computation_s, p_blocked,
    /// p_contact, reward), or None if it has not chosen one.
    fn last_choice(&self) -> Option<std::collections::HashMap<&'static str, f64>> {
        self.inner.last_choice().map(|t| {
            std::collections::HashMap::from([
                ("information", t.information),
                ("motion", t.motion),
                ("computation", t.computation),
                ("motion_raw", t.motion_raw),
                ("computation_s", t.computation_s),
                ("p_blocked", t.p_blocked),
                ("p_contact", t.p_contact),
                ("reward", t.reward),
            ])
        })
    }

    fn __repr__(&self) -> String {
        let state = match self.inner.subtask() {
            SubtaskState::Running { index } => index.to_string(),
            SubtaskState::Finished => "'finished'".into(),
            SubtaskState::NotFound => "'not-found'".into(),
        };
        format!(
            "Localizer(task={:?}, subtask={state}, sweeps={})",
            self.inner.spec().name,
            self.inner.total_sweeps()
        )
    }
}

/// A sweep as a core value, for records.
pub(crate) fn py_sweep(s: &Sweep) -> PySweep {
    PySweep { inner: *s }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyTaskSpec>()?;
    m.add_class::<PyGuardedSweep>()?;
    m.add_class::<PyLocalizer>()?;
    Ok(())
}
