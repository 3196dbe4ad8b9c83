//! Recordings: `read_episode`, `replay_log` and `plot_episode` over MCAP files
//! (`run_episode(..., record=path)` writes them; see `sim.rs`).

use std::path::PathBuf;

use ddafs_sim::record::{self, Log3Contents, LogContents, RecordError, ReplayOptions};
use numpy::{PyArray1, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::convert;
use crate::error::{invalid, to_py, PyRes};
use crate::shapes::PyConvexPolygon;
use crate::task::{bounds, PyTaskSpec};

fn array<'py>(py: Python<'py>, flat: Vec<f64>, shape: &[usize]) -> PyRes<Bound<'py, PyAny>> {
    let a = PyArray1::from_vec(py, flat);
    Ok(match shape.len() {
        1 => a.into_any(),
        2 => a.reshape([shape[0], shape[1]])?.into_any(),
        _ => a.reshape([shape[0], shape[1], shape[2]])?.into_any(),
    })
}

fn json_obj<'py, T: serde::Serialize>(py: Python<'py>, v: &T) -> PyRes<Bound<'py, PyAny>> {
    let s = serde_json::to_string(v).map_err(|e| invalid(e.to_string()))?;
    py.import("json")?.call_method1("loads", (s,))
}

fn nan_or(v: Option<f64>) -> f64 {
    v.unwrap_or(f64::NAN)
}

fn contents<'py>(py: Python<'py>, log: &LogContents) -> PyRes<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let n = log.observations.len();
    d.set_item("path", log.path.display().to_string())?;
    d.set_item("dofs", 3)?;
    d.set_item(
        "setup",
        match &log.setup {
            Some(s) => json_obj(py, s)?,
            None => py.None().into_bound(py),
        },
    )?;
    d.set_item(
        "summary",
        match &log.summary {
            Some(s) => json_obj(py, s)?,
            None => py.None().into_bound(py),
        },
    )?;
    d.set_item("counts", log.counts.clone())?;
    d.set_item("incomplete", log.incomplete.clone())?;
    let obs = &log.observations;
    d.set_item(
        "t",
        array(py, obs.iter().map(|(t, _)| secs(*t)).collect(), &[n])?,
    )?;
    d.set_item(
        "subtask",
        PyArray1::from_vec(
            py,
            obs.iter()
                .map(|(_, o)| o.subtask.map_or(-1, |s| s as i64))
                .collect(),
        ),
    )?;
    let seg = |s: Option<&record::topics::SweepMsg>| match s {
        Some(s) => vec![s.start[0], s.start[1], s.end[0], s.end[1]],
        None => vec![f64::NAN; 4],
    };
    d.set_item(
        "planned",
        array(
            py,
            obs.iter()
                .flat_map(|(_, o)| seg(o.planned.as_ref()))
                .collect(),
            &[n, 2, 2],
        )?,
    )?;
    d.set_item(
        "travelled",
        array(
            py,
            obs.iter()
                .flat_map(|(_, o)| seg(Some(&o.travelled)))
                .collect(),
            &[n, 2, 2],
        )?,
    )?;
    d.set_item(
        "contact_point",
        array(
            py,
            obs.iter()
                .flat_map(|(_, o)| o.contact.map_or([f64::NAN; 2], |c| c.point))
                .collect(),
            &[n, 2],
        )?,
    )?;
    d.set_item(
        "contact_normal",
        array(
            py,
            obs.iter()
                .flat_map(|(_, o)| o.contact.and_then(|c| c.normal).unwrap_or([f64::NAN; 2]))
                .collect(),
            &[n, 2],
        )?,
    )?;
    d.set_item(
        "has_contact",
        PyArray1::from_vec(py, obs.iter().map(|(_, o)| o.contact.is_some()).collect()),
    )?;
    d.set_item(
        "blocked",
        PyArray1::from_vec(py, obs.iter().map(|(_, o)| o.blocked).collect()),
    )?;
    let est = &log.estimates;
    let m = est.len();
    d.set_item(
        "estimate_t",
        array(py, est.iter().map(|(t, _)| secs(*t)).collect(), &[m])?,
    )?;
    d.set_item(
        "estimates",
        array(
            py,
            est.iter()
                .flat_map(|(_, e)| [e.x, e.y, nan_or(e.yaw)])
                .collect(),
            &[m, 3],
        )?,
    )?;
    d.set_item(
        "covariances",
        array(
            py,
            est.iter().flat_map(|(_, e)| e.covariance).collect(),
            &[m, 3, 3],
        )?,
    )?;
    let clouds: Vec<(u64, &[[f32; 4]])> = log
        .clouds
        .iter()
        .map(|c| (c.t_ns, c.points.as_slice()))
        .collect();
    set_clouds_and_grids(py, &d, &clouds, &log.grids)?;
    let w = &log.wrenches;
    let k = w.len();
    d.set_item(
        "wrench_t",
        array(py, w.iter().map(|s| s.t).collect(), &[k])?,
    )?;
    d.set_item(
        "wrench_sweep",
        PyArray1::from_vec(py, w.iter().map(|s| s.sweep as i64).collect()),
    )?;
    d.set_item(
        "force",
        array(py, w.iter().flat_map(|s| s.force).collect(), &[k, 3])?,
    )?;
    d.set_item(
        "torque",
        array(py, w.iter().flat_map(|s| s.torque).collect(), &[k, 3])?,
    )?;
    d.set_item(
        "tip",
        array(py, w.iter().flat_map(|s| s.tip).collect(), &[k, 3])?,
    )?;
    d.set_item(
        "events",
        log.events
            .iter()
            .map(|e| (secs(e.t_ns), e.message.clone()))
            .collect::<Vec<_>>(),
    )?;
    Ok(d)
}

/// The dict of a 6-DOF recording: as [`contents`]'s, in 3-D.
fn contents3<'py>(py: Python<'py>, log: &Log3Contents) -> PyRes<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let n = log.observations.len();
    d.set_item("path", log.path.display().to_string())?;
    d.set_item("dofs", 6)?;
    d.set_item(
        "setup",
        match &log.setup {
            Some(s) => json_obj(py, s)?,
            None => py.None().into_bound(py),
        },
    )?;
    d.set_item(
        "summary",
        match &log.summary {
            Some(s) => json_obj(py, s)?,
            None => py.None().into_bound(py),
        },
    )?;
    d.set_item("counts", log.counts.clone())?;
    d.set_item("incomplete", log.incomplete.clone())?;
    match &log.setup {
        Some(s) => {
            let m = &s.mesh;
            let mesh = PyDict::new(py);
            mesh.set_item(
                "vertices",
                array(
                    py,
                    m.vertices.iter().flatten().copied().collect(),
                    &[m.vertices.len(), 3],
                )?,
            )?;
            mesh.set_item(
                "triangles",
                PyArray1::from_vec(
                    py,
                    m.triangles.iter().flatten().map(|&i| i as i64).collect(),
                )
                .reshape([m.triangles.len(), 3])?,
            )?;
            d.set_item("mesh", mesh)?;
            d.set_item("truth", s.truth.map(|t| t.to_vec()))?;
        }
        None => {
            d.set_item("mesh", py.None())?;
            d.set_item("truth", py.None())?;
        }
    }
    let obs = &log.observations;
    d.set_item(
        "t",
        array(py, obs.iter().map(|(t, _)| secs(*t)).collect(), &[n])?,
    )?;
    d.set_item(
        "duration",
        array(
            py,
            obs.iter().map(|(_, o)| nan_or(o.duration)).collect(),
            &[n],
        )?,
    )?;
    d.set_item(
        "subtask",
        PyArray1::from_vec(
            py,
            obs.iter()
                .map(|(_, o)| o.subtask.map_or(-1, |s| s as i64))
                .collect(),
        ),
    )?;
    let seg = |s: Option<&record::topics3::Sweep3Msg>| match s {
        Some(s) => [s.start, s.end].concat(),
        None => vec![f64::NAN; 6],
    };
    d.set_item(
        "planned",
        array(
            py,
            obs.iter()
                .flat_map(|(_, o)| seg(o.planned.as_ref()))
                .collect(),
            &[n, 2, 3],
        )?,
    )?;
    d.set_item(
        "travelled",
        array(
            py,
            obs.iter()
                .flat_map(|(_, o)| seg(Some(&o.travelled)))
                .collect(),
            &[n, 2, 3],
        )?,
    )?;
    d.set_item(
        "contact_point",
        array(
            py,
            obs.iter()
                .flat_map(|(_, o)| o.contact.map_or([f64::NAN; 3], |c| c.point))
                .collect(),
            &[n, 3],
        )?,
    )?;
    d.set_item(
        "contact_normal",
        array(
            py,
            obs.iter()
                .flat_map(|(_, o)| o.contact.and_then(|c| c.normal).unwrap_or([f64::NAN; 3]))
                .collect(),
            &[n, 3],
        )?,
    )?;
    d.set_item(
        "has_contact",
        PyArray1::from_vec(py, obs.iter().map(|(_, o)| o.contact.is_some()).collect()),
    )?;
    d.set_item(
        "blocked",
        PyArray1::from_vec(py, obs.iter().map(|(_, o)| o.blocked).collect()),
    )?;
    let est = &log.estimates;
    let m = est.len();
    d.set_item(
        "estimate_t",
        array(py, est.iter().map(|(t, _)| secs(*t)).collect(), &[m])?,
    )?;
    d.set_item(
        "estimates",
        array(
            py,
            est.iter().flat_map(|(_, e)| e.pose()).collect(),
            &[m, 6],
        )?,
    )?;
    d.set_item(
        "covariances",
        array(
            py,
            est.iter()
                .flat_map(|(_, e)| match &e.covariance {
                    Some(c) if c.len() == 36 => c.clone(),
                    _ => vec![f64::NAN; 36],
                })
                .collect(),
            &[m, 6, 6],
        )?,
    )?;
    d.set_item(
        "yaw_known",
        PyArray1::from_vec(py, est.iter().map(|(_, e)| e.yaw_known).collect()),
    )?;
    let clouds: Vec<(u64, &[[f32; 7]])> = log
        .clouds
        .iter()
        .map(|c| (c.t_ns, c.points.as_slice()))
        .collect();
    set_clouds_and_grids(py, &d, &clouds, &log.grids)?;
    d.set_item(
        "events",
        log.events
            .iter()
            .map(|e| (secs(e.t_ns), e.message.clone()))
            .collect::<Vec<_>>(),
    )?;
    Ok(d)
}

/// Reads a recorded episode (or any MCAP log with ddafs's topics) into a dict of numpy
/// arrays: per sweep `t` (end time, s), `subtask`, `planned` and `travelled` (N, 2, 2),
/// `contact_point` and `contact_normal` (N, 2; NaN without), `has_contact`, `blocked`; the
/// estimates over time `estimate_t`, `estimates` (M, 3; yaw NaN while unknown),
/// `covariances` (M, 3, 3); `particles` (list of (K, 4): x, y, yaw, weight) at
/// `particles_t`; `grids` (list of (ny, nx) probabilities) at `grids_t` with `grid_origin`
/// and `grid_cell`; the wrench stream `wrench_t`, `wrench_sweep`, `force`, `torque`, `tip`;
/// `events` as (t, message); `setup`, `summary` (dicts or None), `counts` (messages per
/// topic) and `incomplete` (why a lenient read stopped early, or None). Chunk CRCs are
/// checked; a truncated or damaged file raises DdafsError naming it unless `lenient`.
///
/// `dofs` is 3 for a planar episode and 6 for a 6-DOF one, whose dict has the same keys in
/// 3-D: `planned` and `travelled` (N, 2, 3), `contact_point` and `contact_normal` (N, 3),
/// `duration` (N), `estimates` (M, 6: x, y, z, roll, pitch, yaw), `covariances`
/// (M, 6, 6; NaN before S3), `yaw_known` (M), `particles` (list of (K, 7): x, y, z, roll,
/// pitch, yaw, weight), `mesh` ({"vertices": (V, 3), "triangles": (T, 3)}) and `truth` (six
/// numbers); it has no wrench stream.
#[pyfunction]
#[pyo3(signature = (path, lenient=false))]
fn read_episode<'py>(py: Python<'py>, path: PathBuf, lenient: bool) -> PyRes<Bound<'py, PyDict>> {
    enum Any {
        Planar(Box<LogContents>),
        Spatial(Box<Log3Contents>),
    }
    let log = py
        .detach(|| match record::read_log(&path, lenient) {
            Err(RecordError::SpatialLog { .. }) => {
                record::read_log3(&path, lenient).map(|l| Any::Spatial(Box::new(l)))
            }
            r => r.map(|l| Any::Planar(Box::new(l))),
        })
        .map_err(|e| invalid(e.to_string()))?;
    match log {
        Any::Planar(log) => contents(py, &log),
        Any::Spatial(log) => contents3(py, &log),
    }
}

/// Replays the observations of an MCAP log through a fresh Localizer and returns
/// `{"estimate": (x, y, yaw or None), "covariance": (3, 3), "observations_used",
/// "observations_in_log", "matches_recording" (bitwise, or None without a recorded
/// estimate), "plan_mismatches", "log_exhausted", "lost", "state", "seed", "task"}`.
/// `task`, `shape`, `table` (x_min, y_min, x_max, y_max) and `seed` default to the log's
/// /ddafs/setup; a log from a robot that only has /ddafs/observation needs them given.
/// With `contacts_from_wrenches`, each sweep's contact is computed from its /wrench samples
/// with the arm's stop threshold, averaging window and sensor geometry (`arm`: a dict of
/// ArmConfig settings, e.g. {"threshold": 40.0}) instead of taken from the log.
///
/// `path` may also be a rosbag2 bag (an MCAP file of CDR messages, or a bag directory with
/// its metadata.yaml): its guarded moves become the observations and their contacts are
/// computed from the bag's WrenchStamped stream by the arm's stop-and-estimate code (`arm`
/// sets it, without contacts_from_wrenches). `bag` sets where the bag keeps things and the
/// thresholds of finding moves from motion: a dict with keys wrench_topic, tf_topic,
/// pose_topic, table_frame, tool_frame, move_topic, moves ("auto", "topic", "motion"),
/// motion_speed, motion_rest, sweep_height, z_tolerance, max_gap (docs/ros2.md). The
/// result then has "moves_from_bag" True.
///
/// A 6-DOF recording (`run_episode(..., record=path)` of a 6-DOF scenario) replays through
/// a fresh Localizer3 built from its setup (task, mesh, table, seed; `task`, `table` and
/// `seed` replace them; `shape`, `contacts_from_wrenches` and `arm` do not apply): the
/// result has "dofs" 6, "estimate" (x, y, z, roll, pitch, yaw), "covariance" (6, 6, or None
/// before S3), "subtask" and "finish_reason" instead of "state", and the same other keys;
/// with table subtasks, "table_pose" (x, y, yaw, robot frame), "table_top" (z, roll, pitch,
/// or None) and "table_matches_recording" (the recorded table beliefs reproduced bit for
/// bit; None without them).
#[pyfunction]
#[pyo3(signature = (path, task=None, shape=None, table=None, seed=None, lenient=false, contacts_from_wrenches=false, arm=None, bag=None))]
#[allow(clippy::too_many_arguments)]
fn replay_log<'py>(
    py: Python<'py>,
    path: PathBuf,
    task: Option<&PyTaskSpec>,
    shape: Option<&PyConvexPolygon>,
    table: Option<(f64, f64, f64, f64)>,
    seed: Option<&Bound<'py, PyAny>>,
    lenient: bool,
    contacts_from_wrenches: bool,
    arm: Option<std::collections::BTreeMap<String, f64>>,
    bag: Option<std::collections::BTreeMap<String, Bound<'py, PyAny>>>,
) -> PyRes<Bound<'py, PyDict>> {
    let cfg = match &arm {
        None => None,
        Some(arm) => {
            let mut cfg = ddafs_sim::arm::ArmConfig::default();
            let kv: Vec<String> = arm.iter().map(|(k, v)| format!("{k}={v}")).collect();
            cfg.apply(&kv).map_err(to_py)?;
            Some(cfg)
        }
    };
    let from_wrenches = contacts_from_wrenches.then(|| cfg.unwrap_or_default());
    let mut bag_opts = record::BagOptions::default();
    for (k, v) in bag.unwrap_or_default() {
        let text = match v.extract::<String>() {
            Ok(s) => s,
            Err(_) => v.str()?.to_string(),
        };
        bag_opts
            .set(&k, &text)
            .map_err(|e| invalid(e.to_string()))?;
    }
    if !contacts_from_wrenches {
        // Arm settings for a bag's contacts; replay refuses them for a ddafs log.
        bag_opts.arm = cfg;
    }
    let opts = ReplayOptions {
        task: task.map(|t| t.inner.clone()),
        shape: shape.map(|s| s.inner.clone()),
        table: table.map(bounds).transpose()?,
        seed: seed.map(convert::seed).transpose()?,
        lenient,
        contacts_from_wrenches: from_wrenches,
        bag: bag_opts,
    };
    enum Any {
        Planar(Box<(LogContents, record::ReplayResult)>),
        Spatial(Box<record::Replay3Result>),
    }
    let any = py
        .detach(|| match record::replay_file(&path, &opts) {
            Err(RecordError::SpatialLog { .. }) => {
                record::replay3_file(&path, &opts).map(|(_, r)| Any::Spatial(Box::new(r)))
            }
            r => r.map(|lr| Any::Planar(Box::new(lr))),
        })
        .map_err(|e| invalid(e.to_string()))?;
    let (log, r) = match any {
        Any::Planar(lr) => *lr,
        Any::Spatial(r) => return replay3_dict(py, *r),
    };
    let d = PyDict::new(py);
    d.set_item("dofs", 3)?;
    d.set_item("moves_from_bag", log.bag)?;
    let e = r.estimate;
    d.set_item("estimate", (e.x, e.y, e.yaw))?;
    d.set_item(
        "covariance",
        crate::belief::matrix::<3, 3>(py, |i, j| e.covariance[(i, j)]),
    )?;
    d.set_item("subtask", e.subtask)?;
    d.set_item("observations_used", r.observations_used)?;
    d.set_item("observations_in_log", r.observations_in_log)?;
    d.set_item("matches_recording", r.matches_recording)?;
    d.set_item("plan_mismatches", r.plan_mismatches)?;
    d.set_item("log_exhausted", r.log_exhausted)?;
    d.set_item("lost", r.lost)?;
    d.set_item("state", crate::task::state_to_py(py, r.state)?)?;
    d.set_item("seed", r.seed)?;
    d.set_item("task", r.task_name)?;
    Ok(d)
}

/// The result of a 6-DOF replay as `replay_log`'s dict.
fn replay3_dict(py: Python<'_>, r: record::Replay3Result) -> PyRes<Bound<'_, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("dofs", 6)?;
    d.set_item("moves_from_bag", false)?;
    d.set_item("estimate", r.estimate.to_array().to_vec())?;
    d.set_item(
        "covariance",
        r.covariance
            .map(|c| crate::belief::matrix::<6, 6>(py, |i, j| c[(i, j)])),
    )?;
    d.set_item("subtask", r.subtask)?;
    d.set_item("finish_reason", r.finish_reason)?;
    d.set_item("observations_used", r.observations_used)?;
    d.set_item("observations_in_log", r.observations_in_log)?;
    d.set_item("matches_recording", r.matches_recording)?;
    d.set_item(
        "table_pose",
        r.table_estimate.as_ref().map(|t| t.pose.to_vec()),
    )?;
    d.set_item("table_top", r.table_estimate.as_ref().and_then(|t| t.top))?;
    d.set_item("table_matches_recording", r.table_matches_recording)?;
    d.set_item("plan_mismatches", r.plan_mismatches)?;
    d.set_item("log_exhausted", r.log_exhausted)?;
    d.set_item("lost", r.lost)?;
    d.set_item("seed", r.seed)?;
    d.set_item("task", r.task_name)?;
    Ok(d)
}

/// Writes `grid.png` (the last S1 grid posterior with the sweeps) and `particles.png` (the
/// last S2 particles coloured by weight, with the true and estimated outlines) of a
/// recorded episode into `out_dir`; returns the paths written.
#[pyfunction]
fn plot_episode(py: Python<'_>, path: PathBuf, out_dir: PathBuf) -> PyRes<Vec<String>> {
    let files = py
        .detach(|| {
            let log = record::read_log(&path, false)?;
            record::plot_episode(&log, &out_dir)
        })
        .map_err(|e| invalid(e.to_string()))?;
    Ok(files.iter().map(|f| f.display().to_string()).collect())
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(read_episode, m)?)?;
    m.add_function(wrap_pyfunction!(replay_log, m)?)?;
    m.add_function(wrap_pyfunction!(plot_episode, m)?)?;
    Ok(())
}

/// `particles_t` and `particles` (one (K, N) array per cloud: the fields of the log's
/// particle clouds), `grids_t`, `grids` ((ny, nx) node probabilities), and the grids'
/// `grid_origin` and `grid_cell` (None without grids) of a `read_episode` dict.
fn set_clouds_and_grids<const N: usize>(
    py: Python<'_>,
    d: &Bound<'_, PyDict>,
    clouds: &[(u64, &[[f32; N]])],
    grids: &[ddafs_sim::record::GridFrame],
) -> PyResult<()> {
    d.set_item(
        "particles_t",
        array(
            py,
            clouds.iter().map(|c| secs(c.0)).collect(),
            &[clouds.len()],
        )?,
    )?;
    let list = PyList::empty(py);
    for (_, points) in clouds {
        let flat: Vec<f64> = points.iter().flat_map(|p| p.map(f64::from)).collect();
        list.append(array(py, flat, &[points.len(), N])?)?;
    }
    d.set_item("particles", list)?;
    d.set_item(
        "grids_t",
        array(
            py,
            grids.iter().map(|g| secs(g.t_ns)).collect(),
            &[grids.len()],
        )?,
    )?;
    let list = PyList::empty(py);
    for g in grids {
        let flat: Vec<f64> = g.probabilities.iter().map(|p| f64::from(*p)).collect();
        list.append(array(py, flat, &[g.ny, g.nx])?)?;
    }
    d.set_item("grids", list)?;
    if let Some(g) = grids.first() {
        d.set_item("grid_origin", (g.origin[0], g.origin[1]))?;
        d.set_item("grid_cell", (g.cell[0], g.cell[1]))?;
    } else {
        d.set_item("grid_origin", py.None())?;
        d.set_item("grid_cell", py.None())?;
    }
    Ok(())
}

/// A log time in seconds.
fn secs(ns: u64) -> f64 {
    ns as f64 * 1e-9
}
