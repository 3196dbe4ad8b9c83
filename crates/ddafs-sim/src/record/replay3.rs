//! Reads 6-DOF recordings back ([`read_log3`]) and replays their observations through a
//! [`Localizer3`] ([`replay3`]). A chain's recording (table subtasks first, on a placed
//! table or not) replays as any other: the observations are in the robot frame, and the
//! replayed `Localizer3` estimates the table from them again.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use ddafs_core::geometry::pose3::{Point3, Pose3, Vector3};
use ddafs_core::geometry::{Mesh, Sweep3};
use ddafs_core::models::Contact3;
use ddafs_core::task::{GeometricModel, TableEstimate};
use ddafs_core::{Bounds, Localizer3, Observation3};
use foxglove::messages::{Grid, Log, PointCloud};
use nalgebra::Matrix6;

use super::replay::{
    bad, decode_json, decode_proto, f32_at, grid, is_setup3, limit_error, next_index, raw_messages,
    Raw,
};
use super::topics::*;
use super::topics3::*;
use super::{GridFrame, LogEvent, RecordError, ReplayOptions, MAX_LOG_BYTES};
use crate::episode::MAX_SWEEPS;

/// The 6-DOF particle cloud of one `/belief/particles` message.
#[derive(Clone, Debug, PartialEq)]
pub struct Cloud3Frame {
    /// Log time, nanoseconds of simulated time.
    pub t_ns: u64,
    /// (x, y, z, roll, pitch, yaw, weight) per point.
    pub points: Vec<[f32; 7]>,
}

/// What [`read_log3`] found in a 6-DOF recording.
#[derive(Clone, Debug, Default)]
pub struct Log3Contents {
    /// The file.
    pub path: PathBuf,
    /// The setup, if recorded.
    pub setup: Option<Setup3Msg>,
    /// `/ddafs/observation`, in order, with their log times.
    pub observations: Vec<(u64, Observation3Msg)>,
    /// `/ddafs/estimate`, in order.
    pub estimates: Vec<(u64, Estimate3Msg)>,
    /// `/belief/particles`, in order (S2's particles with z on the plate estimate and roll
    /// and pitch 0, then S3's).
    pub clouds: Vec<Cloud3Frame>,
    /// `/belief/grid`, in order.
    pub grids: Vec<GridFrame>,
    /// `/events`, in order.
    pub events: Vec<LogEvent>,
    /// The table subtasks' beliefs (`ddafs.TableBelief` on their
    /// `/ddafs/subtask/<index>-<name>/belief` topics), in order, with their log times.
    pub table_beliefs: Vec<(u64, TableBeliefMsg)>,
    /// The summary, if the recording finished.
    pub summary: Option<Summary3Msg>,
    /// Messages per topic, every topic.
    pub counts: BTreeMap<String, usize>,
    /// `None` if the whole file read cleanly; otherwise why reading stopped early (lenient
    /// reads only).
    pub incomplete: Option<String>,
}

impl Log3Contents {
    /// The recorded final estimate: the summary's, else the last `/ddafs/estimate`.
    pub fn recorded_estimate(&self) -> Option<&Estimate3Msg> {
        self.summary
            .as_ref()
            .map(|s| &s.estimate)
            .or_else(|| self.estimates.last().map(|(_, e)| e))
    }
}

fn cloud3(
    path: &Path,
    index: usize,
    t_ns: u64,
    pc: &PointCloud,
) -> Result<Cloud3Frame, RecordError> {
    const NAMES: [&str; 7] = ["x", "y", "z", "roll", "pitch", "yaw", "weight"];
    let mut offs = [0usize; 7];
    for (k, name) in NAMES.iter().enumerate() {
        let Some(f) = pc.fields.iter().find(|f| f.name == *name && f.r#type == 7) else {
            return Err(bad(
                path,
                PARTICLES,
                index,
                "needs float32 fields x, y, z, roll, pitch, yaw, weight",
            ));
        };
        offs[k] = f.offset as usize;
    }
    let stride = pc.point_stride as usize;
    if offs.iter().any(|&o| o.saturating_add(4) > stride) {
        return Err(bad(
            path,
            PARTICLES,
            index,
            format!("a field offset runs past the point stride {stride}"),
        ));
    }
    if stride == 0 || !pc.data.len().is_multiple_of(stride) {
        return Err(bad(
            path,
            PARTICLES,
            index,
            "data is not a whole number of points",
        ));
    }
    let mut points = Vec::with_capacity(pc.data.len() / stride);
    for p in pc.data.chunks(stride) {
        let mut v = [0f32; 7];
        for (k, &o) in offs.iter().enumerate() {
            v[k] = f32_at(p, o).ok_or_else(|| {
                bad(
                    path,
                    PARTICLES,
                    index,
                    "field offset beyond the point stride",
                )
            })?;
        }
        points.push(v);
    }
    Ok(Cloud3Frame { t_ns, points })
}

/// Reads every message of a 6-DOF recording ([`super::record_episode3`]), checking chunk
/// CRCs, with the caps and the `lenient` handling of [`super::read_log`]. A file whose
/// `/ddafs/setup` is not a 6-DOF one (`"dofs": 6`) is refused.
pub fn read_log3(path: &Path, lenient: bool) -> Result<Log3Contents, RecordError> {
    let io = |source| RecordError::Io {
        path: path.to_path_buf(),
        source,
    };
    let size = std::fs::metadata(path).map_err(io)?.len();
    if size > MAX_LOG_BYTES {
        return Err(limit_error(
            path,
            "the file's size".into(),
            size,
            "MAX_LOG_BYTES",
            MAX_LOG_BYTES,
        ));
    }
    let buf = std::fs::read(path).map_err(io)?;
    read_log3_bytes(path, &buf, lenient)
}

/// [`read_log3`] of a file already in memory; `path` only names it in errors.
pub fn read_log3_bytes(
    path: &Path,
    buf: &[u8],
    lenient: bool,
) -> Result<Log3Contents, RecordError> {
    if buf.len() as u64 > MAX_LOG_BYTES {
        return Err(limit_error(
            path,
            "the file's size".into(),
            buf.len() as u64,
            "MAX_LOG_BYTES",
            MAX_LOG_BYTES,
        ));
    }
    let (raw, incomplete) = raw_messages(path, buf, lenient)?;
    log3_from_raw(path, raw, incomplete)
}

fn log3_from_raw(
    path: &Path,
    raw: Vec<Raw>,
    incomplete: Option<String>,
) -> Result<Log3Contents, RecordError> {
    let mut log = Log3Contents {
        path: path.to_path_buf(),
        incomplete,
        ..Default::default()
    };
    for (topic, schema, encoding, t, data) in raw {
        let index = next_index(&mut log.counts, &topic);
        macro_rules! json {
            () => {
                decode_json(path, &topic, index, &encoding, &data)?
            };
        }
        macro_rules! proto {
            ($t:ty, $name:expr) => {
                decode_proto::<$t>(path, &topic, index, &encoding, &schema, $name, &data)?
            };
        }
        match topic.as_str() {
            SETUP if !is_setup3(&encoding, &data) => {
                return Err(bad(
                    path,
                    &topic,
                    index,
                    "not a 6-DOF setup (no \"dofs\": 6): a planar log, read it with read_log",
                ));
            }
            SETUP => log.setup = Some(json!()),
            OBSERVATION => log.observations.push((t, json!())),
            ESTIMATE_JSON => log.estimates.push((t, json!())),
            SUMMARY => log.summary = Some(json!()),
            PARTICLES => {
                let pc = proto!(PointCloud, "foxglove.PointCloud");
                log.clouds.push(cloud3(path, index, t, &pc)?);
            }
            GRID => {
                let g = proto!(Grid, "foxglove.Grid");
                log.grids.push(grid(path, index, t, &g)?);
            }
            EVENTS => {
                let l = proto!(Log, "foxglove.Log");
                log.events.push(LogEvent {
                    t_ns: t,
                    message: l.message,
                });
            }
            _ if topic.starts_with(SUBTASK_PREFIX) && schema == "ddafs.TableBelief" => {
                log.table_beliefs.push((t, json!()));
            }
            _ => {}
        }
    }
    Ok(log)
}

/// The outcome of a 6-DOF replay.
#[derive(Clone, Debug)]
pub struct Replay3Result {
    /// The estimate after the last observation replayed (and the estimator's last plan).
    pub estimate: Pose3,
    /// Its covariance in S3 ([`Localizer3::covariance`]); `None` before S3.
    pub covariance: Option<Matrix6<f64>>,
    /// The subtask running at the end (the last once the task ended).
    pub subtask: usize,
    /// Why the task ended ([`ddafs_core::task::FinishReason::as_str`]), if it did.
    pub finish_reason: Option<String>,
    /// Observations the estimator took (or refused, once).
    pub observations_used: usize,
    /// Observations in the log.
    pub observations_in_log: usize,
    /// Whether the estimator wanted more sweeps than the log has.
    pub log_exhausted: bool,
    /// The estimator refused an observation, with why.
    pub lost: Option<String>,
    /// Observations whose recorded planned sweep differs from the one the estimator planned.
    pub plan_mismatches: usize,
    /// The recorded final estimate, if the log has one.
    pub recorded: Option<Estimate3Msg>,
    /// Whether the replayed estimate equals the recorded one bit for bit (the six numbers
    /// and the covariance); `None` without a recorded estimate.
    pub matches_recording: Option<bool>,
    /// The table's subtasks' estimate at the end ([`Localizer3::table_estimate`]), for a
    /// task with table subtasks.
    pub table_estimate: Option<TableEstimate>,
    /// Whether it equals the recorded one bit for bit: the last recorded belief of each
    /// table model (`table-edges`: the pose, `support-plane`: the top), mean and
    /// covariance; `None` without recorded table beliefs or a table estimate.
    pub table_matches_recording: Option<bool>,
    /// The seed the estimator ran with.
    pub seed: u64,
    /// The task's name.
    pub task_name: String,
}

fn sweep3_of(path: &Path, i: usize, s: &Sweep3Msg, radius: f64) -> Result<Sweep3, RecordError> {
    let p = |v: [f64; 3]| Point3::new(v[0], v[1], v[2]);
    Sweep3::new(p(s.start), p(s.end), s.radius.unwrap_or(radius))
        .map_err(|e| bad(path, OBSERVATION, i, e))
}

fn observation3_of(
    path: &Path,
    i: usize,
    o: &Observation3Msg,
    radius: f64,
) -> Result<Observation3, RecordError> {
    let travelled = sweep3_of(path, i, &o.travelled, radius)?;
    let contact = match &o.contact {
        None => None,
        Some(c) => {
            let p = Point3::new(c.point[0], c.point[1], c.point[2]);
            let n = c.normal.map(Vector3::from);
            // A recorded normal is the unit vector the estimator saw: keep its bits
            // (normalising again could move the last one). Others are normalised.
            let unit = n.is_none_or(|v| (v.norm() - 1.0).abs() <= 1e-12);
            let c = if unit {
                Contact3::with_unit_normal(p, n)
            } else {
                Contact3::new(p, n)
            };
            Some(c.map_err(|e| bad(path, OBSERVATION, i, e))?)
        }
    };
    if o.blocked && contact.is_some() {
        return Err(bad(
            path,
            OBSERVATION,
            i,
            "a blocked sweep carries no contact",
        ));
    }
    Ok(Observation3 {
        travelled,
        contact,
        blocked: o.blocked,
    })
}

fn same(a: f64, b: f64) -> bool {
    a.to_bits() == b.to_bits()
}

/// Replays a 6-DOF `log` through a fresh [`Localizer3`] built from its setup (the task,
/// the mesh, the table, the seed; `opts.task`, `opts.table` and `opts.seed` replace them):
/// for each observation in order, `next_action()` then `observe()`, until the log or the
/// task ends; then, as the episode's loop did, one more `next_action()`. With the
/// recording's own task and seed it reproduces the recorded estimate bit for bit. Another
/// task plans other sweeps, which the estimator refuses as not its plan (`lost`).
///
/// `opts.shape`, `opts.contacts_from_wrenches` and arm settings do not apply to a 6-DOF
/// log and are refused.
pub fn replay3(log: &Log3Contents, opts: &ReplayOptions) -> Result<Replay3Result, RecordError> {
    let path = log.path.as_path();
    if opts.shape.is_some() {
        return Err(RecordError::InvalidOption {
            name: "shape",
            reason: format!(
                "{}: a 6-DOF log replays with its recorded mesh; a polygon does not apply",
                path.display()
            ),
        });
    }
    if opts.contacts_from_wrenches.is_some() || opts.bag.arm.is_some() {
        return Err(RecordError::InvalidOption {
            name: "contacts_from_wrenches",
            reason: format!(
                "{}: a 6-DOF log has no wrench stream: its contacts are the recorded ones",
                path.display()
            ),
        });
    }
    let Some(setup) = log.setup.as_ref() else {
        return Err(RecordError::MissingSetup {
            path: path.to_path_buf(),
            what: "the mesh",
        });
    };
    let est_err = |source| RecordError::Estimator {
        path: path.to_path_buf(),
        source,
    };
    let mut task = opts.task.clone().unwrap_or_else(|| setup.task.clone());
    let own_plan = opts.task.is_none() && opts.seed.is_none_or(|s| s == setup.seed);
    if !own_plan {
        task.checks.enabled = false;
    }
    let mesh = Mesh::new(
        setup
            .mesh
            .vertices
            .iter()
            .map(|v| Point3::new(v[0], v[1], v[2]))
            .collect(),
        setup.mesh.triangles.clone(),
    )
    .map_err(est_err)?;
    let table = match opts.table {
        Some(t) => t,
        None => {
            let t = setup.table;
            Bounds::new(t[0], t[1], t[2], t[3]).map_err(est_err)?
        }
    };
    let seed = opts.seed.unwrap_or(setup.seed);
    if log.observations.is_empty() {
        return Err(RecordError::MissingTopic {
            path: path.to_path_buf(),
            topic: OBSERVATION,
            reason: "replay runs the estimator on these observations",
        });
    }
    let mut loc = Localizer3::new(&task, Arc::new(mesh), table, seed).map_err(est_err)?;
    let radius = task.tip_radius;
    let mut used = 0;
    let mut lost = None;
    let mut mismatches = 0;
    let mut exhausted = true;
    for (i, (_, o)) in log.observations.iter().enumerate() {
        let Some(action) = loc.next_action() else {
            exhausted = false;
            break;
        };
        let obs = observation3_of(path, i, o, radius)?;
        if let Some(p) = &o.planned {
            if sweep3_of(path, i, p, radius)? != action.sweep {
                mismatches += 1;
            }
        }
        used += 1;
        if let Err(e) = loc.observe(&obs) {
            lost = Some(e.to_string());
            exhausted = false;
            break;
        }
    }
    // The episode's loop plans once more after its last sweep (unless it stopped at its
    // sweep cap): that plan may end the task or start S3.
    if exhausted && log.observations.len() < MAX_SWEEPS {
        exhausted = loc.next_action().is_some();
    }
    let estimate = loc.estimate();
    let covariance = loc.covariance();
    let table_estimate = loc.table_estimate();
    let table_matches_recording = table_estimate
        .as_ref()
        .and_then(|e| table_matches(&log.table_beliefs, e));
    let recorded = log.recorded_estimate().cloned();
    let matches_recording = recorded.as_ref().map(|r| {
        r.pose()
            .iter()
            .zip(estimate.to_array())
            .all(|(a, b)| same(*a, b))
            && match (&r.covariance, &covariance) {
                (None, None) => true,
                (Some(rc), Some(c)) => {
                    rc.len() == 36 && (0..36).all(|k| same(rc[k], c[(k / 6, k % 6)]))
                }
                _ => false,
            }
    });
    Ok(Replay3Result {
        estimate,
        covariance,
        subtask: loc.subtask_index(),
        finish_reason: loc.finish_reason().map(|r| r.as_str().to_string()),
        observations_used: used,
        observations_in_log: log.observations.len(),
        log_exhausted: exhausted,
        lost,
        plan_mismatches: mismatches,
        recorded,
        matches_recording,
        table_estimate,
        table_matches_recording,
        seed,
        task_name: task.name.clone(),
    })
}

/// Whether `e` is, bit for bit, the last of `beliefs` for each table model recorded;
/// `None` if none is.
fn table_matches(beliefs: &[(u64, TableBeliefMsg)], e: &TableEstimate) -> Option<bool> {
    let last = |model| beliefs.iter().rev().find(|(_, b)| b.model == model);
    let bits = |m: &TableBeliefMsg, mean: &[f64; 3], cov: &[[f64; 3]; 3]| {
        (0..3).all(|i| same(m.mean[i], mean[i]))
            && (0..9).all(|k| same(m.covariance[k], cov[k / 3][k % 3]))
    };
    let pose = last(GeometricModel::TableEdges).map(|(_, m)| bits(m, &e.pose, &e.pose_cov));
    let top = last(GeometricModel::SupportPlane).map(|(_, m)| match (&e.top, &e.top_cov) {
        (Some(t), Some(c)) => bits(m, t, c),
        _ => false,
    });
    match (pose, top) {
        (None, None) => None,
        (a, b) => Some(a.unwrap_or(true) && b.unwrap_or(true)),
    }
}

/// [`read_log3`] (lenient with `opts.lenient`) then [`replay3`].
pub fn replay3_file(
    path: &Path,
    opts: &ReplayOptions,
) -> Result<(Log3Contents, Replay3Result), RecordError> {
    let log = read_log3(path, opts.lenient)?;
    let r = replay3(&log, opts)?;
    Ok((log, r))
}
