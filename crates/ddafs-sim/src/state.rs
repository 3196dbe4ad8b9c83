//! Scenarios and episode records as bytes, and back (for Python's pickle and for shipping
//! campaign batches between processes).
//!
//! The envelope is ddafs-core's [`ddafs_core::checkpoint`] (magic, format version,
//! checksum) with a CBOR payload; restoring validates as the constructors do and never
//! panics on arbitrary bytes.

use ddafs_core::checkpoint::{check_contact, check_sweep, corrupt, decode, encode, Kind};
use ddafs_core::task::{Consistency, Estimate, Event, EventKind, FinishReason};
use ddafs_core::{Bounds, ConvexPolygon, Point2, Pose2, Result, SubtaskState};
use nalgebra::Matrix3;
use serde::{Deserialize, Serialize};

use crate::episode::{EpisodeRecord, SweepRecord, WrenchSample};
use crate::faults::FaultCounts;
use crate::scenario::{Scenario, SensorKind};

/// Tags the payloads of this module, inside [`Kind::Value`].
#[derive(Serialize, Deserialize)]
enum Tagged<S, E> {
    Scenario(S),
    Episode(E),
}

#[derive(Serialize, Deserialize)]
struct ScenarioState {
    vertices: Vec<[f64; 2]>,
    pose: [f64; 3],
    table: [f64; 4],
    sensor: SensorKind,
    sigma_p: f64,
    sigma_n: f64,
    tip_radius: f64,
    height: f64,
}

#[derive(Serialize, Deserialize)]
struct EpisodeState {
    seed: u64,
    truth: [f64; 3],
    sweeps: Vec<SweepRecord>,
    events: Vec<(usize, String, String)>,
    event_log: Vec<(usize, String)>,
    estimate: (usize, f64, f64, Option<f64>, [f64; 9]),
    estimate_pose: [f64; 3],
    error_translation: f64,
    error_yaw: f64,
    success: bool,
    path_length: f64,
    compute_time_s: f64,
    state: (u8, usize),
    found: bool,
    lost: Option<String>,
    lost_kind: String,
    finish_reason: Option<String>,
    consistency: Consistency,
    wrenches: Vec<WrenchSample>,
    faults: FaultCounts,
    converged: bool,
    truth_sigmas: f64,
}

type Payload = Tagged<ScenarioState, EpisodeState>;

const FINISH_REASONS: [FinishReason; 8] = [
    FinishReason::Converged,
    FinishReason::ContactBudget,
    FinishReason::SweepBudget,
    FinishReason::Inconsistent,
    FinishReason::NoGain,
    FinishReason::PolicyError,
    FinishReason::Contact,
    FinishReason::NotFound,
];

fn shape_of(v: &[[f64; 2]]) -> Result<ConvexPolygon> {
    ConvexPolygon::new(v.iter().map(|p| Point2::new(p[0], p[1])).collect())
}

fn vertices(shape: &ConvexPolygon) -> Vec<[f64; 2]> {
    shape.vertices().iter().map(|v| [v.x, v.y]).collect()
}

fn pose_array(p: &Pose2) -> [f64; 3] {
    [p.x, p.y, p.yaw]
}

fn event_kind(name: &str) -> Option<EventKind> {
    EventKind::ALL.into_iter().find(|k| k.as_str() == name)
}

impl Scenario {
    /// The scenario as bytes ([`ddafs_core::checkpoint`] envelope, CBOR payload);
    /// [`Scenario::from_bytes`] restores it exactly.
    pub fn to_bytes(&self) -> Result<Vec<u8>> {
        let st: Payload = Tagged::Scenario(ScenarioState {
            vertices: vertices(&self.shape),
            pose: pose_array(&self.pose),
            table: self.table.to_array(),
            sensor: self.sensor,
            sigma_p: self.sigma_p,
            sigma_n: self.sigma_n,
            tip_radius: self.tip_radius,
            height: self.height,
        });
        encode(Kind::Value, &st)
    }

    /// The scenario saved by [`Scenario::to_bytes`]. Errors: bytes that are not a saved
    /// scenario, or one that [`Scenario::validate`] refuses.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self> {
        let bad = |r: String| corrupt(Kind::Value, format!("scenario: {r}"));
        let Tagged::Scenario(st) = decode::<Payload>(Kind::Value, bytes)? else {
            return Err(bad("the bytes hold an episode".into()));
        };
        let s = Scenario {
            shape: shape_of(&st.vertices).map_err(|e| bad(e.to_string()))?,
            pose: Pose2::new(st.pose[0], st.pose[1], st.pose[2]).map_err(|e| bad(e.to_string()))?,
            table: Bounds::new(st.table[0], st.table[1], st.table[2], st.table[3])
                .map_err(|e| bad(e.to_string()))?,
            sensor: st.sensor,
            sigma_p: st.sigma_p,
            sigma_n: st.sigma_n,
            tip_radius: st.tip_radius,
            height: st.height,
        };
        s.validate().map_err(|e| bad(e.to_string()))?;
        Ok(s)
    }
}

impl EpisodeRecord {
    /// The record as bytes ([`ddafs_core::checkpoint`] envelope, CBOR payload);
    /// [`EpisodeRecord::from_bytes`] restores it exactly.
    pub fn to_bytes(&self) -> Result<Vec<u8>> {
        let e = &self.estimate;
        let st: Payload = Tagged::Episode(EpisodeState {
            seed: self.seed,
            truth: pose_array(&self.truth),
            sweeps: self.sweeps.clone(),
            events: self
                .events
                .iter()
                .map(|ev| (ev.sweep, ev.kind.as_str().to_string(), ev.message.clone()))
                .collect(),
            event_log: self.event_log.clone(),
            estimate: (
                e.subtask,
                e.x,
                e.y,
                e.yaw,
                std::array::from_fn(|k| e.covariance[(k / 3, k % 3)]),
            ),
            estimate_pose: pose_array(&self.estimate_pose),
            error_translation: self.error_translation,
            error_yaw: self.error_yaw,
            success: self.success,
            path_length: self.path_length,
            compute_time_s: self.compute_time_s,
            state: match self.state {
                SubtaskState::Running { index } => (0, index),
                SubtaskState::Finished => (1, 0),
                SubtaskState::NotFound => (2, 0),
            },
            found: self.found,
            lost: self.lost.clone(),
            lost_kind: self.lost_kind.as_str().to_string(),
            finish_reason: self.finish_reason.map(str::to_string),
            consistency: self.consistency,
            wrenches: self.wrenches.clone(),
            faults: self.faults,
            converged: self.converged,
            truth_sigmas: self.truth_sigmas,
        });
        encode(Kind::Value, &st)
    }

    /// The record saved by [`EpisodeRecord::to_bytes`], bit for bit. Errors: bytes that
    /// are not a saved record, or one with an invalid sweep, contact, event kind, finish
    /// reason or state.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self> {
        let bad = |r: String| corrupt(Kind::Value, format!("episode: {r}"));
        let Tagged::Episode(st) = decode::<Payload>(Kind::Value, bytes)? else {
            return Err(bad("the bytes hold a scenario".into()));
        };
        for (i, s) in st.sweeps.iter().enumerate() {
            check_sweep(&s.planned).map_err(|e| bad(format!("sweeps[{i}].planned: {e}")))?;
            check_sweep(&s.executed).map_err(|e| bad(format!("sweeps[{i}].executed: {e}")))?;
            if let Some(c) = &s.contact {
                check_contact(c).map_err(|e| bad(format!("sweeps[{i}].contact: {e}")))?;
            }
        }
        let mut events = Vec::with_capacity(st.events.len().min(1 << 16));
        for (sweep, kind, message) in st.events {
            let kind = event_kind(&kind).ok_or_else(|| bad(format!("event kind {kind:?}")))?;
            events.push(Event {
                sweep,
                kind,
                message,
            });
        }
        let lost_kind = event_kind(&st.lost_kind)
            .ok_or_else(|| bad(format!("lost kind {:?}", st.lost_kind)))?;
        let finish_reason = match &st.finish_reason {
            None => None,
            Some(name) => Some(
                FINISH_REASONS
                    .iter()
                    .map(|f| f.as_str())
                    .find(|s| s == name)
                    .ok_or_else(|| bad(format!("finish reason {name:?}")))?,
            ),
        };
        let state = match st.state {
            (0, index) => SubtaskState::Running { index },
            (1, _) => SubtaskState::Finished,
            (2, _) => SubtaskState::NotFound,
            (k, _) => return Err(bad(format!("state {k}"))),
        };
        let (subtask, x, y, yaw, c) = st.estimate;
        let pose = |p: [f64; 3]| Pose2 {
            x: p[0],
            y: p[1],
            yaw: p[2],
        };
        Ok(EpisodeRecord {
            seed: st.seed,
            truth: pose(st.truth),
            sweeps: st.sweeps,
            events,
            event_log: st.event_log,
            estimate: Estimate {
                subtask,
                x,
                y,
                yaw,
                covariance: Matrix3::from_fn(|i, j| c[3 * i + j]),
            },
            estimate_pose: pose(st.estimate_pose),
            error_translation: st.error_translation,
            error_yaw: st.error_yaw,
            success: st.success,
            path_length: st.path_length,
            compute_time_s: st.compute_time_s,
            state,
            found: st.found,
            lost: st.lost,
            lost_kind,
            finish_reason,
            consistency: st.consistency,
            wrenches: st.wrenches,
            faults: st.faults,
            converged: st.converged,
            truth_sigmas: st.truth_sigmas,
        })
    }
}
