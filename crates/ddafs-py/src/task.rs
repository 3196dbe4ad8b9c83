//! Tasks and the loop: `TaskSpec`, `GuardedSweep`, `Localizer`.

use std::path::{Path, PathBuf};

use ddafs_core::task::{EstimatorSpec, FinishReason, Localizer3, Observation3};
use ddafs_core::{Bounds, GuardedSweep, Localizer, Observation, SubtaskState, Sweep, TaskSpec};
use numpy::{PyArray2, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyString};

use crate::belief::{matrix, PyGridBelief, PyParticleBelief};
use crate::convert::SeedArg;
use crate::error::{invalid, to_py, PyRes};
use crate::mesh::PyMesh;
use crate::shapes::{PyContact, PyConvexPolygon, PySweep};
use crate::spatial::{PyContact3, PyGuardedSweep3, PySweep3};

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

/// `mode="paper"` or `"ddafs"` as the paper-mode flag of the built-in tasks.
fn paper_mode(mode: &str) -> PyRes<bool> {
    match mode {
        "paper" => Ok(true),
        "ddafs" => Ok(false),
        other => Err(invalid(format!(
            "unknown mode {other:?}; expected \"ddafs\" or \"paper\""
        ))),
    }
}

#[pymethods]
impl PyTaskSpec {
    /// The paper's rectangle task: S1 a grid and raster until the first contact, then S2 with
    /// `particles` particles, stopping at 5 mm / 5° (2σ) or after four contacts. policy
    /// "open-loop" (default; the paper's face sequence) or "info" (information-driven,
    /// Eq. 1). mode "ddafs" (default): contact hand-off and resample-move; "paper": the
    /// paper's grid hand-off and pruning-only filter, convergence on the bounds alone and an
    /// error when no particle survives an update.
    #[staticmethod]
    #[pyo3(signature = (particles=16000, policy="open-loop", mode="ddafs"))]
    fn paper_rectangle(particles: usize, policy: &str, mode: &str) -> PyRes<Self> {
        let paper_mode = paper_mode(mode)?;
        let mut inner = TaskSpec::paper_rectangle(particles, paper_mode).map_err(to_py)?;
        inner.set_policy(policy).map_err(to_py)?;
        Ok(Self { inner })
    }

    /// The rectangle task for an arm with a wrist FT sensor and the line-of-action wrench
    /// model (examples/tasks/rectangle-arm.toml): the paper's task with stop_sigma 4 mm
    /// (the arm's kinematic error), the spurious-contact mixture (0.05), re-probing, the
    /// covariance inflated 9 times and the stop at 1.2 reported σ with a budget of 10
    /// contacts. policy and mode as for paper_rectangle; mode "paper" turns the filter's
    /// departures off.
    #[staticmethod]
    #[pyo3(signature = (particles=16000, policy="open-loop", mode="ddafs"))]
    fn arm_rectangle(particles: usize, policy: &str, mode: &str) -> PyRes<Self> {
        let paper_mode = paper_mode(mode)?;
        let mut inner = TaskSpec::arm_rectangle(particles, paper_mode).map_err(to_py)?;
        inner.set_policy(policy).map_err(to_py)?;
        Ok(Self { inner })
    }

    /// A built-in task by name (TaskSpec.builtin_names()): the shipped task files, each
    /// under its `name`, with 16 000 particles. An unknown name raises DdafsError listing
    /// the built-in ones.
    #[staticmethod]
    fn builtin(name: &str) -> PyRes<Self> {
        Ok(Self {
            inner: TaskSpec::builtin(name).map_err(to_py)?,
        })
    }

    /// The names TaskSpec.builtin takes.
    #[staticmethod]
    fn builtin_names() -> Vec<&'static str> {
        TaskSpec::builtin_names()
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

    /// The observation checks (the `[checks]` section) as a dict.
    #[getter]
    fn checks(&self, py: Python<'_>) -> PyRes<Py<PyAny>> {
        section_to_py(py, &self.inner.checks)
    }

    /// The consistency diagnostic and collapse guard settings (`[consistency]`) as a dict.
    #[getter]
    fn consistency(&self, py: Python<'_>) -> PyRes<Py<PyAny>> {
        section_to_py(py, &self.inner.consistency)
    }

    /// The re-probe settings (`[reprobe]`) as a dict.
    #[getter]
    fn reprobe(&self, py: Python<'_>) -> PyRes<Py<PyAny>> {
        section_to_py(py, &self.inner.reprobe)
    }

    /// A copy with fields of the `[reprobe]` section replaced, e.g.
    /// `with_reprobe(first_contact=True, surprising=True)`.
    #[pyo3(signature = (**fields))]
    fn with_reprobe(&self, fields: Option<&Bound<'_, PyDict>>) -> PyRes<Self> {
        let mut inner = self.inner.clone();
        inner.reprobe = replace_section(&inner.reprobe, fields, "reprobe")?;
        inner.validate().map_err(to_py)?;
        Ok(Self { inner })
    }

    /// A copy with fields of the `[checks]` section replaced, e.g.
    /// `with_checks(start_tolerance=0.02)` or `with_checks(enabled=False)`. Unknown names
    /// and bad values raise DdafsError naming the field.
    #[pyo3(signature = (**fields))]
    fn with_checks(&self, fields: Option<&Bound<'_, PyDict>>) -> PyRes<Self> {
        let mut inner = self.inner.clone();
        inner.checks = replace_section(&inner.checks, fields, "checks")?;
        inner.validate().map_err(to_py)?;
        Ok(Self { inner })
    }

    /// A copy with fields of the `[consistency]` section replaced, e.g.
    /// `with_consistency(collapse="error", gate=False)`.
    #[pyo3(signature = (**fields))]
    fn with_consistency(&self, fields: Option<&Bound<'_, PyDict>>) -> PyRes<Self> {
        let mut inner = self.inner.clone();
        inner.consistency = replace_section(&inner.consistency, fields, "consistency")?;
        inner.validate().map_err(to_py)?;
        Ok(Self { inner })
    }

    fn __reduce__(&self, py: Python<'_>) -> PyRes<crate::pickle::Reduced> {
        let text = self.inner.to_toml_string();
        crate::pickle::reduce(py, "TaskSpec", crate::pickle::value_state(&text))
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

    fn __reduce__(&self, py: Python<'_>) -> PyRes<crate::pickle::Reduced> {
        crate::pickle::reduce(py, "GuardedSweep", crate::pickle::value_state(&self.inner))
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
    pub(crate) inner: LocalizerKind,
}

/// A planar task's Localizer, or a 6-DOF task's (which runs its planar subtasks on a
/// planar one inside).
#[derive(Clone)]
#[allow(clippy::large_enum_variant)] // one per Python object; boxing buys nothing
pub(crate) enum LocalizerKind {
    Planar(Localizer),
    Spatial(Localizer3),
}

impl PyLocalizer {
    /// The planar Localizer: the Localizer itself, or a 6-DOF one's planar subtasks (None
    /// for a 6-DOF task without them, a single 6-DOF stage).
    fn planar(&self) -> Option<&Localizer> {
        match &self.inner {
            LocalizerKind::Planar(l) => Some(l),
            LocalizerKind::Spatial(s) => s.planar(),
        }
    }

    fn events_all(&self) -> Vec<ddafs_core::task::Event> {
        match &self.inner {
            LocalizerKind::Planar(l) => l.events().to_vec(),
            LocalizerKind::Spatial(s) => s.events(),
        }
    }
}

impl LocalizerKind {
    /// The Localizer's checkpoint (a planar or a 6-DOF one's, by its own kind).
    pub(crate) fn checkpoint(&self) -> ddafs_core::Result<Vec<u8>> {
        match self {
            LocalizerKind::Planar(l) => l.checkpoint(),
            LocalizerKind::Spatial(l) => l.checkpoint(),
        }
    }

    /// The Localizer a checkpoint holds, planar or 6-DOF as its header says; bytes of
    /// neither kind get the planar Localizer's error (which names what they hold).
    pub(crate) fn restore(data: &[u8]) -> ddafs_core::Result<Self> {
        match ddafs_core::checkpoint::kind_of(data) {
            Some(ddafs_core::checkpoint::Kind::Localizer3) => {
                Localizer3::restore(data).map(LocalizerKind::Spatial)
            }
            _ => Localizer::restore(data).map(LocalizerKind::Planar),
        }
    }
}

#[pymethods]
impl PyLocalizer {
    #[new]
    #[pyo3(signature = (task, shape, table, seed=SeedArg(0)))]
    fn new(
        py: Python<'_>,
        task: &PyTaskSpec,
        shape: &Bound<'_, PyAny>,
        table: (f64, f64, f64, f64),
        seed: SeedArg,
    ) -> PyRes<Self> {
        let table = bounds(table)?;
        let t = &task.inner;
        if let Ok(mesh) = shape.cast::<PyMesh>() {
            let m = mesh.get().inner.clone();
            let inner = py
                .detach(|| Localizer3::new(t, m, table, seed.0))
                .map_err(to_py)?;
            return Ok(Self {
                inner: LocalizerKind::Spatial(inner),
            });
        }
        let Ok(poly) = shape.cast::<PyConvexPolygon>() else {
            return Err(invalid(format!(
                "shape must be a ConvexPolygon (a planar task) or a Mesh (a 6-DOF task), got {}",
                shape.get_type().name()?
            )));
        };
        let s = poly.get().inner.clone();
        let inner = py
            .detach(|| Localizer::new(t, &s, table, seed.0))
            .map_err(to_py)?;
        Ok(Self {
            inner: LocalizerKind::Planar(inner),
        })
    }

    /// The next guarded sweep to execute (a GuardedSweep, or a GuardedSweep3 for a 6-DOF
    /// task), or None once the task has ended. Calling it twice without an observation
    /// returns the same sweep.
    fn next_action(&mut self, py: Python<'_>) -> PyRes<Option<Py<PyAny>>> {
        Ok(match &mut self.inner {
            LocalizerKind::Planar(l) => match py.detach(|| l.next_action()) {
                Some(inner) => Some(Py::new(py, PyGuardedSweep { inner })?.into_any()),
                None => None,
            },
            LocalizerKind::Spatial(l) => match py.detach(|| l.next_action()) {
                Some(inner) => Some(Py::new(py, PyGuardedSweep3 { inner })?.into_any()),
                None => None,
            },
        })
    }

    /// Takes the outcome of the last planned sweep, in the table frame: `travelled` runs
    /// from its start to where the tip stopped; `contact` is the contact it stopped on, if
    /// any; `blocked` says the tip could not start (it carries no contact). A planar task
    /// takes a Sweep and a Contact; a 6-DOF task a Sweep3 and a Contact3. The outcome is
    /// checked against the planned sweep (the task's `[checks]`: pending, start, direction,
    /// length, end, reach, normal, blocked); a violation raises DdafsError naming the check.
    /// On error nothing changes.
    #[pyo3(signature = (travelled, contact=None, blocked=false))]
    fn observe(
        &mut self,
        py: Python<'_>,
        travelled: &Bound<'_, PyAny>,
        contact: Option<&Bound<'_, PyAny>>,
        blocked: bool,
    ) -> PyRes<()> {
        if blocked && contact.is_some_and(|c| !c.is_none()) {
            return Err(invalid(
                "observation: a blocked sweep carries no contact; pass contact=None",
            ));
        }
        let contact = contact.filter(|c| !c.is_none());
        match &mut self.inner {
            LocalizerKind::Planar(l) => {
                let t = travelled.cast::<PySweep>().map_err(|_| {
                    invalid(
                        "observation: this Localizer runs a planar task; travelled must be a Sweep",
                    )
                })?;
                let c = contact
                    .map(|c| {
                        c.cast::<PyContact>().map(|c| c.get().inner).map_err(|_| {
                            invalid("observation: this Localizer runs a planar task; contact must be a Contact")
                        })
                    })
                    .transpose()?;
                let obs = Observation {
                    travelled: t.get().inner,
                    contact: c,
                    blocked,
                };
                py.detach(|| l.observe(&obs)).map_err(to_py)
            }
            LocalizerKind::Spatial(l) => {
                let t = travelled.cast::<PySweep3>().map_err(|_| {
                    invalid(
                        "observation: this Localizer runs a 6-DOF task; travelled must be a Sweep3",
                    )
                })?;
                let c = contact
                    .map(|c| {
                        c.cast::<PyContact3>().map(|c| c.get().inner).map_err(|_| {
                            invalid("observation: this Localizer runs a 6-DOF task; contact must be a Contact3")
                        })
                    })
                    .transpose()?;
                let obs = Observation3 {
                    travelled: t.get().inner,
                    contact: c,
                    blocked,
                };
                py.detach(|| l.observe(&obs)).map_err(to_py)
            }
        }
    }

    /// The current estimate, table frame. A planar task: (x, y, yaw), yaw None until a
    /// subtask estimates it (S2) and reduced modulo the shape's rotational symmetry, in
    /// [0, 2 pi / k) (a rectangle: [0, pi)). A 6-DOF task: (x, y, z, roll, pitch, yaw), S3's
    /// mean once it runs, before it the planar estimate at the plate's estimated height
    /// (yaw 0 before S2).
    fn estimate(&self, py: Python<'_>) -> PyRes<Py<PyAny>> {
        Ok(match &self.inner {
            LocalizerKind::Planar(l) => {
                let e = py.detach(|| l.estimate());
                (e.x, e.y, e.yaw).into_pyobject(py)?.into_any().unbind()
            }
            LocalizerKind::Spatial(l) => {
                let e = py.detach(|| l.estimate()).to_array();
                (e[0], e[1], e[2], e[3], e[4], e[5])
                    .into_pyobject(py)?
                    .into_any()
                    .unbind()
            }
        })
    }

    /// Covariance of the estimate. A planar task: (x, y, yaw), shape (3, 3), the yaw row
    /// and column zero while yaw is unknown. A 6-DOF task: shape (6, 6), S3's in the tangent
    /// space at its mean ((dx, dy, dz) metres, then the rotation vector about the mean's
    /// axes, radians); before S3, the planar one's (x, y) and yaw in rows 0, 1 and 5.
    fn covariance<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        match &self.inner {
            LocalizerKind::Planar(l) => {
                let c = py.detach(|| l.estimate().covariance);
                matrix::<3, 3>(py, |i, j| c[(i, j)])
            }
            LocalizerKind::Spatial(l) => match py.detach(|| l.covariance()) {
                Some(c) => matrix::<6, 6>(py, |i, j| c[(i, j)]),
                None => {
                    let Some(p) = l.planar() else {
                        // A single 6-DOF stage before its first sweep: nothing known yet.
                        return matrix::<6, 6>(py, |i, j| if i == j { f64::INFINITY } else { 0.0 });
                    };
                    let c = py.detach(|| p.estimate().covariance);
                    let k = |i: usize| match i {
                        0 => Some(0),
                        1 => Some(1),
                        5 => Some(2),
                        _ => None,
                    };
                    matrix::<6, 6>(py, |i, j| match (k(i), k(j)) {
                        (Some(a), Some(b)) => c[(a, b)],
                        _ => 0.0,
                    })
                }
            },
        }
    }

    /// The running subtask's index, or "finished" / "not-found" once the task has ended.
    fn subtask(&self, py: Python<'_>) -> PyRes<Py<PyAny>> {
        match &self.inner {
            LocalizerKind::Planar(l) => state_to_py(py, l.subtask()),
            LocalizerKind::Spatial(l) => state_to_py(
                py,
                match l.finish_reason() {
                    Some(FinishReason::NotFound) => SubtaskState::NotFound,
                    Some(_) => SubtaskState::Finished,
                    None => SubtaskState::Running {
                        index: l.subtask_index(),
                    },
                },
            ),
        }
    }

    /// Whether the task has ended (finished or not found).
    fn is_done(&self) -> bool {
        match &self.inner {
            LocalizerKind::Planar(l) => l.is_done(),
            LocalizerKind::Spatial(l) => l.is_done(),
        }
    }

    /// What happened so far, as (observations before it, message).
    #[getter]
    fn events(&self) -> Vec<(usize, String)> {
        self.events_all()
            .iter()
            .map(|e| (e.sweep, e.message.clone()))
            .collect()
    }

    /// Sweeps observed so far (a planar task: blocked starts not counted; a 6-DOF task:
    /// every observation, the plate's touches included).
    #[getter]
    fn total_sweeps(&self) -> usize {
        match &self.inner {
            LocalizerKind::Planar(l) => l.total_sweeps(),
            LocalizerKind::Spatial(l) => l.total_sweeps(),
        }
    }

    /// The task being run.
    #[getter]
    fn task(&self) -> PyTaskSpec {
        PyTaskSpec {
            inner: match &self.inner {
                LocalizerKind::Planar(l) => l.spec().clone(),
                LocalizerKind::Spatial(l) => l.spec().clone(),
            },
        }
    }

    /// The object model of the planar subtasks (a 6-DOF task: the mesh's footprint).
    #[getter]
    fn shape(&self) -> PyConvexPolygon {
        PyConvexPolygon {
            inner: match &self.inner {
                LocalizerKind::Planar(l) => l.shape().clone(),
                LocalizerKind::Spatial(l) => l.mesh().footprint().clone(),
            },
        }
    }

    /// The mesh of a 6-DOF task, else None.
    #[getter]
    fn mesh(&self) -> Option<PyMesh> {
        match &self.inner {
            LocalizerKind::Planar(_) => None,
            LocalizerKind::Spatial(l) => Some(PyMesh {
                inner: l.mesh().clone(),
            }),
        }
    }

    /// S3's 6-DOF particles once S3 runs (a 6-DOF task), as (poses (N, 6): x, y, z, roll,
    /// pitch, yaw; normalised weights (N,)), else None.
    #[allow(clippy::type_complexity)]
    fn particles3<'py>(
        &self,
        py: Python<'py>,
    ) -> PyRes<Option<(Bound<'py, PyArray2<f64>>, Bound<'py, numpy::PyArray1<f64>>)>> {
        let LocalizerKind::Spatial(l) = &self.inner else {
            return Ok(None);
        };
        let Some(b) = l.particles3() else {
            return Ok(None);
        };
        let poses = b.poses();
        let flat: Vec<f64> = poses.iter().flat_map(|p| p.to_array()).collect();
        let p = numpy::PyArray1::from_vec(py, flat)
            .reshape([poses.len(), 6])
            .map_err(|e| invalid(e.to_string()))?;
        Ok(Some((p, numpy::PyArray1::from_vec(py, b.weights()))))
    }

    /// What the table's subtasks estimated (a task with `table-edges` or `support-plane`
    /// subtasks; their current estimate while they run), else None: a dict with "pose"
    /// (table_x, table_y, table_yaw: the table frame in the robot frame), "pose_covariance"
    /// (3, 3), "top" ((z at the table's centre, roll, pitch), table frame, or None) and
    /// "top_covariance" ((3, 3) or None).
    fn table_estimate<'py>(
        &self,
        py: Python<'py>,
    ) -> PyRes<Option<Bound<'py, pyo3::types::PyDict>>> {
        let LocalizerKind::Spatial(l) = &self.inner else {
            return Ok(None);
        };
        let Some(e) = l.table_estimate() else {
            return Ok(None);
        };
        let mat = |m: [[f64; 3]; 3]| numpy::PyArray2::from_vec2(py, m.map(|r| r.to_vec()).as_ref());
        let d = pyo3::types::PyDict::new(py);
        d.set_item("pose", (e.pose[0], e.pose[1], e.pose[2]))?;
        d.set_item(
            "pose_covariance",
            mat(e.pose_cov).map_err(|x| invalid(x.to_string()))?,
        )?;
        d.set_item("top", e.top.map(|t| (t[0], t[1], t[2])))?;
        match e.top_cov {
            Some(c) => d.set_item(
                "top_covariance",
                mat(c).map_err(|x| invalid(x.to_string()))?,
            )?,
            None => d.set_item("top_covariance", py.None())?,
        }
        Ok(Some(d))
    }

    /// The search region (x_min, y_min, x_max, y_max).
    #[getter]
    fn region(&self) -> (f64, f64, f64, f64) {
        match &self.inner {
            LocalizerKind::Planar(l) => bounds_tuple(&l.region()),
            LocalizerKind::Spatial(l) => bounds_tuple(&l.region()),
        }
    }

    /// A copy of S1's grid while S1 runs, else None.
    fn grid(&self) -> Option<PyGridBelief> {
        self.planar()
            .and_then(|p| p.grid())
            .map(|g| PyGridBelief { inner: g.clone() })
    }

    /// A copy of S2's particles while S2 runs or after it finished, else None.
    fn particles(&self) -> Option<PyParticleBelief> {
        self.planar()
            .and_then(|p| p.particles())
            .map(|p| PyParticleBelief { inner: p.clone() })
    }

    /// The reward terms (Eq. 1) of the sweep the information-driven policy chose last, as a
    /// dict (information, motion, computation, motion_raw, computation_s, p_blocked,
    /// p_contact, reward), or None if it has not chosen one.
    fn last_choice(&self) -> Option<std::collections::HashMap<&'static str, f64>> {
        self.planar().and_then(|p| p.last_choice()).map(|t| {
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

    /// The consistency diagnostic as a dict: contacts, chi2, dof, threshold, p_value,
    /// consistent, chi2_consistent, last_surprise, max_surprise, recent_surprising,
    /// observations, collapses, peak (the peak search: None, or a dict of log_likelihood,
    /// best_log_likelihood, best (x, y, yaw), sigmas, missed) (see docs/controller.md).
    fn consistency<'py>(&self, py: Python<'py>) -> PyRes<Bound<'py, PyDict>> {
        let Some(planar) = self.planar() else {
            return Err(invalid(
                "the task has no planar subtasks (a single 6-DOF stage): no consistency diagnostic",
            ));
        };
        let c = planar.consistency();
        let d = PyDict::new(py);
        d.set_item("contacts", c.contacts)?;
        d.set_item("chi2", c.chi2)?;
        d.set_item("dof", c.dof)?;
        d.set_item("threshold", c.threshold)?;
        d.set_item("p_value", c.p_value)?;
        d.set_item("consistent", c.consistent)?;
        d.set_item("chi2_consistent", c.chi2_consistent)?;
        d.set_item("last_surprise", c.last_surprise)?;
        d.set_item("max_surprise", c.max_surprise)?;
        d.set_item("recent_surprising", c.recent_surprising)?;
        d.set_item("observations", c.observations)?;
        d.set_item("collapses", c.collapses)?;
        match c.peak {
            Some(p) => {
                let pd = PyDict::new(py);
                pd.set_item("log_likelihood", p.log_likelihood)?;
                pd.set_item("best_log_likelihood", p.best_log_likelihood)?;
                pd.set_item("best", (p.best[0], p.best[1], p.best[2]))?;
                pd.set_item("sigmas", p.sigmas)?;
                pd.set_item("missed", p.missed)?;
                d.set_item("peak", pd)?;
            }
            None => d.set_item("peak", py.None())?,
        }
        Ok(d)
    }

    /// How well the belief before each S2 observation predicted it, as a list of dicts
    /// (observation, contact, log_predictive, log_peak, surprise, terms, surprising).
    fn fits<'py>(&self, py: Python<'py>) -> PyRes<Vec<Bound<'py, PyDict>>> {
        self.planar()
            .map_or(&[][..], |p| p.fits())
            .iter()
            .map(|f| {
                let d = PyDict::new(py);
                d.set_item("observation", f.observation)?;
                d.set_item("contact", f.contact)?;
                d.set_item("log_predictive", f.log_predictive)?;
                d.set_item("log_peak", f.log_peak)?;
                d.set_item("surprise", f.surprise)?;
                d.set_item("terms", f.terms)?;
                d.set_item("surprising", f.surprising)?;
                Ok(d)
            })
            .collect()
    }

    /// Why the task ended ("converged", "contact-budget", "sweep-budget", "inconsistent",
    /// "no-gain", "policy-error", "contact", "not-found"), or None while it runs.
    fn finish_reason(&self) -> Option<&'static str> {
        match &self.inner {
            LocalizerKind::Planar(l) => l.finish_reason(),
            LocalizerKind::Spatial(l) => l.finish_reason(),
        }
        .map(|r| r.as_str())
    }

    /// Every event so far as (observations before it, kind, message); kinds are "start",
    /// "switch", "blocked", "back-off", "resample", "converged", "budget-spent",
    /// "inconsistent", "consistent", "collapse", "not-found", "fallback", "no-gain",
    /// "policy-error", "ignored", "reprobe", "confirmed", "spurious" (and "rejected",
    /// "lost" from callers).
    #[getter]
    fn event_records(&self) -> Vec<(usize, &'static str, String)> {
        self.events_all()
            .iter()
            .map(|e| (e.sweep, e.kind.as_str(), e.message.clone()))
            .collect()
    }

    /// The number of events of each kind so far (kinds that did not occur are left out).
    fn event_counts(&self) -> std::collections::BTreeMap<&'static str, usize> {
        let mut m = std::collections::BTreeMap::new();
        for e in &self.events_all() {
            *m.entry(e.kind.as_str()).or_insert(0) += 1;
        }
        m
    }

    /// The sweep `next_action()` planned that no observation has answered yet (a
    /// GuardedSweep, or a GuardedSweep3 for a 6-DOF task), or None.
    fn pending(&self, py: Python<'_>) -> PyRes<Option<Py<PyAny>>> {
        Ok(match &self.inner {
            LocalizerKind::Planar(l) => match l.pending() {
                Some(inner) => Some(Py::new(py, PyGuardedSweep { inner })?.into_any()),
                None => None,
            },
            LocalizerKind::Spatial(l) => match l.pending() {
                Some(inner) => Some(Py::new(py, PyGuardedSweep3 { inner })?.into_any()),
                None => None,
            },
        })
    }

    /// The Localizer's state as bytes (a versioned checkpoint, of a planar or a 6-DOF
    /// task): `Localizer.restore(b)` gives a Localizer in exactly this state (the same next
    /// action, the same estimate).
    fn checkpoint<'py>(&self, py: Python<'py>) -> PyRes<Bound<'py, pyo3::types::PyBytes>> {
        let inner = &self.inner;
        let b = py.detach(|| inner.checkpoint()).map_err(to_py)?;
        Ok(pyo3::types::PyBytes::new(py, &b))
    }

    /// The Localizer saved by `checkpoint()`, planar or 6-DOF. Raises DdafsError for
    /// bytes that are not a Localizer checkpoint, are truncated or corrupt, come from an
    /// incompatible format version, or replay to another state in this build.
    #[staticmethod]
    fn restore(py: Python<'_>, data: &[u8]) -> PyRes<Self> {
        let inner = py.detach(|| LocalizerKind::restore(data)).map_err(to_py)?;
        Ok(Self { inner })
    }

    fn __reduce__(&self, py: Python<'_>) -> PyRes<crate::pickle::Reduced> {
        let inner = &self.inner;
        let state = py.detach(|| inner.checkpoint());
        crate::pickle::reduce(py, "Localizer", state)
    }

    /// An independent copy (the Rust value cloned, without the checkpoint round trip): it
    /// plans and updates exactly as the original would, random stream included.
    fn copy(&self, py: Python<'_>) -> Self {
        let inner = &self.inner;
        Self {
            inner: py.detach(|| inner.clone()),
        }
    }

    fn __copy__(&self, py: Python<'_>) -> Self {
        self.copy(py)
    }

    fn __deepcopy__(&self, py: Python<'_>, _memo: &Bound<'_, PyAny>) -> Self {
        self.copy(py)
    }

    /// Whether a contact is held back for its confirmation sweep (the task's `[reprobe]`):
    /// the next action is that sweep, and the belief has not taken the contact yet.
    #[getter]
    fn confirming(&self) -> bool {
        self.planar().is_some_and(|p| p.confirming())
    }

    fn __repr__(&self) -> String {
        let (name, state, sweeps) = match &self.inner {
            LocalizerKind::Planar(l) => (
                l.spec().name.clone(),
                match l.subtask() {
                    SubtaskState::Running { index } => index.to_string(),
                    SubtaskState::Finished => "'finished'".into(),
                    SubtaskState::NotFound => "'not-found'".into(),
                },
                l.total_sweeps(),
            ),
            LocalizerKind::Spatial(l) => (
                l.spec().name.clone(),
                match l.finish_reason() {
                    Some(FinishReason::NotFound) => "'not-found'".into(),
                    Some(_) => "'finished'".into(),
                    None => l.subtask_index().to_string(),
                },
                l.total_sweeps(),
            ),
        };
        format!("Localizer(task={name:?}, subtask={state}, sweeps={sweeps})")
    }
}

/// A task section (a serde struct of numbers, booleans and strings) as a Python dict.
fn section_to_py<T: serde::Serialize>(py: Python<'_>, section: &T) -> PyRes<Py<PyAny>> {
    let v = serde_json::to_value(section).map_err(|e| invalid(e.to_string()))?;
    let d = PyDict::new(py);
    if let serde_json::Value::Object(m) = v {
        for (k, v) in m {
            match v {
                serde_json::Value::Bool(b) => d.set_item(k, b)?,
                serde_json::Value::Number(n) if n.is_u64() => d.set_item(k, n.as_u64())?,
                serde_json::Value::Number(n) => d.set_item(k, n.as_f64())?,
                serde_json::Value::String(s) => d.set_item(k, s)?,
                _ => d.set_item(k, py.None())?,
            }
        }
    }
    Ok(d.into_any().unbind())
}

/// `section` with the fields in `fields` replaced (by serde, so that names and types are
/// checked as in a task file); errors name `<name>.<field>`.
pub(crate) fn replace_section<T: serde::Serialize + serde::de::DeserializeOwned>(
    section: &T,
    fields: Option<&Bound<'_, PyDict>>,
    name: &str,
) -> PyRes<T> {
    let mut v = serde_json::to_value(section).map_err(|e| invalid(e.to_string()))?;
    let Some(fields) = fields else {
        return serde_json::from_value(v).map_err(|e| invalid(format!("{name}: {e}")));
    };
    let serde_json::Value::Object(m) = &mut v else {
        return Err(invalid(format!("{name}: not a table")));
    };
    let original = m.clone();
    for (k, val) in fields.iter() {
        let key: String = k.extract()?;
        let json = if let Ok(b) = val.cast::<pyo3::types::PyBool>() {
            serde_json::Value::Bool(b.is_true())
        } else if let Ok(i) = val.extract::<u64>() {
            serde_json::Value::from(i)
        } else if let Ok(f) = val.extract::<f64>() {
            serde_json::Number::from_f64(f)
                .map(serde_json::Value::Number)
                .ok_or_else(|| invalid(format!("{name}.{key} must be finite, got {f}")))?
        } else if let Ok(s) = val.extract::<String>() {
            serde_json::Value::String(s)
        } else {
            return Err(invalid(format!(
                "{name}.{key}: expected a number, a bool or a str, got {}",
                val.get_type().name()?
            )));
        };
        // Each field on its own first, so that the error names it.
        let mut one = original.clone();
        one.insert(key.clone(), json.clone());
        if let Err(e) = serde_json::from_value::<T>(serde_json::Value::Object(one)) {
            return Err(invalid(format!("invalid task: {name}.{key}: {e}")));
        }
        m.insert(key, json);
    }
    serde_json::from_value(v).map_err(|e| invalid(format!("invalid task: {name}: {e}")))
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
