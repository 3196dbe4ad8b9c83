//! The Rust side of `ddafs.campaign` (python/ddafs/campaign.py): a preset's plan, a
//! custom cell's episodes, one batch of episodes, and a cell's summary. The scheduling
//! (executors, retries, progress) is Python's.

use ddafs_core::task::EstimatorSpec;
use ddafs_core::Pose2;
use ddafs_sim::batch::{
    episode_seed, run_batch, study_episodes, summarise_cell, EpisodeSpec, PlannedCell,
};
use ddafs_sim::campaign::Cell;
use ddafs_sim::request::CampaignRequest;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::error::{invalid, to_py, PyRes};
use crate::sim::{PyEpisode, PyScenario};
use crate::task::PyTaskSpec;

/// An episode as it crosses to Python: (index, x, y, yaw, seed).
type SpecTuple = (usize, f64, f64, f64, u64);

fn spec_tuple(e: &EpisodeSpec) -> SpecTuple {
    (e.index, e.pose.x, e.pose.y, e.pose.yaw, e.seed)
}

fn spec_from(t: &SpecTuple) -> PyRes<EpisodeSpec> {
    Ok(EpisodeSpec {
        index: t.0,
        pose: Pose2::new(t.1, t.2, t.3).map_err(to_py)?,
        seed: t.4,
    })
}

/// The episodes of a preset, as `ddafs campaign` runs them: a dict with "preset", "trials",
/// "poses_deg" and "cells", each cell a dict (task, scenario, table_m, particles, mode,
/// policy, label, sensor, episodes as (index, x, y, yaw, seed) tuples).
#[pyfunction]
#[pyo3(name = "_campaign_plan")]
#[pyo3(signature = (preset, episodes=100, runs=3, seed=1, policy=None, task=None, particles=Vec::new(), mode=None, sensor=None, arm=Vec::new(), faults=Vec::new()))]
#[allow(clippy::too_many_arguments)]
fn campaign_plan<'py>(
    py: Python<'py>,
    preset: &str,
    episodes: usize,
    runs: usize,
    seed: u64,
    policy: Option<String>,
    task: Option<&PyTaskSpec>,
    particles: Vec<usize>,
    mode: Option<String>,
    sensor: Option<String>,
    arm: Vec<String>,
    faults: Vec<String>,
) -> PyRes<Bound<'py, PyDict>> {
    let mut r = CampaignRequest::new(preset);
    r.episodes = crate::convert::count(episodes, "episodes", "MAX_EPISODES", MAX_EPISODES)?;
    r.runs = crate::convert::count(runs, "runs", "MAX_EPISODES", MAX_EPISODES)?;
    r.seed = seed;
    r.policy = policy;
    r.task = task.map(|t| ("python".to_string(), t.inner.clone()));
    r.particles = particles;
    r.mode = mode;
    r.sensor = sensor;
    r.arm = arm;
    r.faults = faults;
    let plan = py.detach(|| r.plan()).map_err(to_py)?;
    let d = PyDict::new(py);
    d.set_item("preset", &plan.preset)?;
    d.set_item("trials", plan.trials)?;
    d.set_item("poses_deg", plan.poses_deg.to_vec())?;
    d.set_item("command_line", r.command_line())?;
    let cells = PyList::empty(py);
    for c in &plan.cells {
        let cd = PyDict::new(py);
        cd.set_item(
            "task",
            PyTaskSpec {
                inner: c.cell.task.clone(),
            },
        )?;
        cd.set_item(
            "scenario",
            PyScenario::planar_scenario(c.cell.scenario.clone()),
        )?;
        cd.set_item("table_m", c.cell.table_m)?;
        cd.set_item("particles", c.cell.particles)?;
        cd.set_item("mode", &c.cell.mode)?;
        cd.set_item("policy", &c.cell.policy)?;
        cd.set_item("label", c.trial.as_ref().map(|t| t.0.clone()))?;
        cd.set_item("sensor", c.trial.as_ref().map(|t| t.1.clone()))?;
        let eps: Vec<SpecTuple> = c.episodes.iter().map(spec_tuple).collect();
        cd.set_item("episodes", eps)?;
        cells.append(cd)?;
    }
    d.set_item("cells", cells)?;
    Ok(d)
}

/// Most episodes per cell a campaign may ask for.
const MAX_EPISODES: usize = 10_000_000;

/// Episodes `start..stop` of a custom cell on `scenario`: random poses with the whole
/// object on the table, drawn from (seed, episode index, table width) as the simulation
/// presets draw them, and seeds `seed + 1 000 003 k`.
#[pyfunction]
#[pyo3(name = "_cell_episodes")]
fn cell_episodes(
    py: Python<'_>,
    scenario: &PyScenario,
    seed: u64,
    start: usize,
    stop: usize,
) -> PyRes<Vec<SpecTuple>> {
    if stop < start || stop - start > MAX_EPISODES {
        return Err(invalid(format!(
            "episodes {start}..{stop}: need start <= stop and at most {MAX_EPISODES}"
        )));
    }
    let s = scenario.planar("campaign episodes")?;
    let v = py.detach(|| study_episodes(s, s.table.width(), seed, start..stop));
    Ok(v.iter().map(spec_tuple).collect())
}

/// The seed of episode `k` of a cell with base seed `seed`: `seed + 1 000 003 k`.
#[pyfunction]
#[pyo3(name = "_episode_seed")]
fn py_episode_seed(seed: u64, k: usize) -> u64 {
    episode_seed(seed, k)
}

/// Runs one batch: `task` on each episode (index, x, y, yaw, seed) in `scenarios` (one
/// per episode, or one for all) with the episode's pose and seed, in parallel on
/// `threads` threads (None: one per core), with the GIL released. Returns the Episodes in
/// the order given.
#[pyfunction]
#[pyo3(name = "_run_batch")]
#[pyo3(signature = (task, scenarios, episodes, threads=None))]
fn py_run_batch(
    py: Python<'_>,
    task: &PyTaskSpec,
    scenarios: Vec<PyRef<'_, PyScenario>>,
    episodes: Vec<SpecTuple>,
    threads: Option<usize>,
) -> PyRes<Vec<PyEpisode>> {
    if scenarios.len() != 1 && scenarios.len() != episodes.len() {
        return Err(invalid(format!(
            "scenarios: {} given for {} episodes (give one, or one per episode)",
            scenarios.len(),
            episodes.len()
        )));
    }
    let mut items = Vec::with_capacity(episodes.len());
    for (i, e) in episodes.iter().enumerate() {
        let s = scenarios[if scenarios.len() == 1 { 0 } else { i }].planar("a campaign batch")?;
        items.push((s.clone(), spec_from(e)?));
    }
    let t = &task.inner;
    let records = py
        .detach(|| match threads {
            None => run_batch(t, &items),
            Some(n) => rayon::ThreadPoolBuilder::new()
                .num_threads(n.max(1))
                .build()
                .map_err(|e| ddafs_core::DdafsError::InvalidArgument {
                    name: "threads",
                    reason: e.to_string(),
                })
                .and_then(|pool| pool.install(|| run_batch(t, &items))),
        })
        .map_err(to_py)?;
    Ok(records.into_iter().map(PyEpisode::planar_episode).collect())
}

/// The summary of a cell's episodes as JSON text: the fields of one cell of
/// `ddafs campaign --json` (with "label" and "sensor" for a robot-trial cell).
#[pyfunction]
#[pyo3(name = "_summarise_cell")]
#[pyo3(signature = (task, scenario, table_m, particles, mode, policy, episodes, label=None, sensor=None))]
#[allow(clippy::too_many_arguments)]
fn summarise(
    py: Python<'_>,
    task: &PyTaskSpec,
    scenario: &PyScenario,
    table_m: f64,
    particles: usize,
    mode: String,
    policy: String,
    episodes: Vec<PyRef<'_, PyEpisode>>,
    label: Option<String>,
    sensor: Option<String>,
) -> PyRes<String> {
    let trial = match (label, sensor) {
        (Some(l), Some(s)) => Some((l, s)),
        (None, None) => None,
        _ => return Err(invalid("label and sensor go together (a robot-trial cell)")),
    };
    let cell = PlannedCell {
        cell: Cell {
            table_m,
            particles,
            mode,
            policy,
            task: task.inner.clone(),
            scenario: scenario.planar("a campaign summary")?.clone(),
        },
        trial,
        episodes: Vec::new(),
    };
    let records: Vec<ddafs_sim::EpisodeRecord> = episodes
        .iter()
        .map(|e| e.planar("a campaign summary").cloned())
        .collect::<PyRes<_>>()?;
    let v = py.detach(|| summarise_cell(&cell, &records));
    serde_json::to_string(&v).map_err(|e| invalid(e.to_string()))
}

/// The S2 particle count of a task (0 without a particle subtask) and its last subtask's
/// policy name, for a custom cell's summary.
#[pyfunction]
#[pyo3(name = "_task_labels")]
fn task_labels(task: &PyTaskSpec) -> (usize, String) {
    let t = &task.inner;
    let particles = t
        .subtasks
        .iter()
        .find_map(|s| match s.estimator {
            EstimatorSpec::Particles { count, .. } => Some(count),
            _ => None,
        })
        .unwrap_or(0);
    let policy = t
        .subtasks
        .last()
        .map(|s| s.policy.name().to_string())
        .unwrap_or_default();
    (particles, policy)
}

/// The `decoupling` preset's rows, in order: (row name, task).
#[pyfunction]
#[pyo3(name = "_decoupling_rows")]
fn decoupling_rows() -> PyRes<Vec<(String, PyTaskSpec)>> {
    let rows = ddafs_sim::decoupling::decoupling_rows().map_err(to_py)?;
    Ok(rows
        .into_iter()
        .map(|(n, t)| (n, PyTaskSpec { inner: t }))
        .collect())
}

/// Runs the decoupling campaign (`ddafs campaign --preset decoupling`) on `rows` (name,
/// 6-DOF task) over the human experiment's scenes from `seed`, with the GIL released;
/// returns the summary as JSON text (the CLI's `--json` document).
#[pyfunction]
#[pyo3(name = "_run_decoupling")]
#[pyo3(signature = (rows, episodes=100, seed=1, sensor=None, arm=Vec::new(), faults=Vec::new(), threads=None))]
#[allow(clippy::too_many_arguments)]
fn run_decoupling(
    py: Python<'_>,
    rows: Vec<(String, PyRef<'_, PyTaskSpec>)>,
    episodes: usize,
    seed: u64,
    sensor: Option<String>,
    arm: Vec<String>,
    faults: Vec<String>,
    threads: Option<usize>,
) -> PyRes<String> {
    let mut r = CampaignRequest::new(ddafs_sim::decoupling::DECOUPLING);
    r.episodes = crate::convert::count(episodes, "episodes", "MAX_EPISODES", MAX_EPISODES)?;
    r.seed = seed;
    r.sensor = sensor;
    r.arm = arm;
    r.faults = faults;
    r.threads = threads;
    let rows: Vec<(String, ddafs_core::TaskSpec)> = rows
        .iter()
        .map(|(n, t)| (n.clone(), t.inner.clone()))
        .collect();
    let summary = py
        .detach(|| r.run_decoupling_rows(&rows, &|| {}))
        .map_err(to_py)?;
    serde_json::to_string(&summary).map_err(|e| invalid(e.to_string()))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(decoupling_rows, m)?)?;
    m.add_function(wrap_pyfunction!(run_decoupling, m)?)?;
    m.add_function(wrap_pyfunction!(campaign_plan, m)?)?;
    m.add_function(wrap_pyfunction!(cell_episodes, m)?)?;
    m.add_function(wrap_pyfunction!(py_episode_seed, m)?)?;
    m.add_function(wrap_pyfunction!(py_run_batch, m)?)?;
    m.add_function(wrap_pyfunction!(summarise, m)?)?;
    m.add_function(wrap_pyfunction!(task_labels, m)?)?;
    Ok(())
}
