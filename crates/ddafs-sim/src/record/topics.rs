//! Topic names and the JSON messages of ddafs's own topics, with their JSON Schemas.
//!
//! Foxglove's well-known topics (`/tf`, `/scene`, `/belief/particles`, `/belief/grid`,
//! `/estimate`, `/events`) use Foxglove's protobuf schemas; the topics below that start with
//! `/ddafs/`, and `/wrench`, are JSON with a JSON Schema, so that any MCAP tool can read them.

use serde::{Deserialize, Serialize};

use ddafs_core::TaskSpec;

/// Version of the `/ddafs/*` message layout written by this crate.
pub const FORMAT_VERSION: u32 = 1;

/// Foxglove `FrameTransforms`: table, tip, true object and estimate frames.
pub const TF: &str = "/tf";
/// Foxglove `SceneUpdate`: table, objects, sweeps, contacts.
pub const SCENE: &str = "/scene";
/// Foxglove `PointCloud`: S2's particles with their weights.
pub const PARTICLES: &str = "/belief/particles";
/// Foxglove `Grid`: S1's node probabilities.
pub const GRID: &str = "/belief/grid";
/// Foxglove `PoseInFrame`: the estimate after each sweep.
pub const ESTIMATE: &str = "/estimate";
/// Foxglove `Log`: subtask switches and other events.
pub const EVENTS: &str = "/events";
/// JSON [`WrenchMsg`]: the wrist force-torque stream with the tip position.
pub const WRENCH: &str = "/wrench";
/// JSON [`SetupMsg`]: task, shape, table, tip radius, seed (once, at t = 0).
pub const SETUP: &str = "/ddafs/setup";
/// JSON [`ObservationMsg`]: one per sweep, what the estimator took. The only topic replay needs.
pub const OBSERVATION: &str = "/ddafs/observation";
/// JSON [`EstimateMsg`]: the estimate after each sweep, with its covariance.
pub const ESTIMATE_JSON: &str = "/ddafs/estimate";
/// JSON [`SummaryMsg`]: how the episode ended (once, at the end).
pub const SUMMARY: &str = "/ddafs/summary";

/// A segment of the tip's path in the table frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SweepMsg {
    /// Start (x, y), metres.
    pub start: [f64; 2],
    /// End (x, y), metres.
    pub end: [f64; 2],
    /// Tip radius, metres; the setup's (or `--tip-radius`) if absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub radius: Option<f64>,
}

/// A measured contact in the table frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ContactMsg {
    /// Contact point (x, y), metres.
    pub point: [f64; 2],
    /// Contact normal (x, y), pointing out of the object; normalised on reading; `null` if
    /// the sensor gives none.
    #[serde(default)]
    pub normal: Option<[f64; 2]>,
}

/// One guarded sweep and its outcome: the estimator's input.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObservationMsg {
    /// Index of the sweep, from 0.
    #[serde(default)]
    pub index: usize,
    /// Subtask that planned it (recordings only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub subtask: Option<usize>,
    /// The sweep as planned (recordings only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub planned: Option<SweepMsg>,
    /// The sweep as travelled, from its start to where the tip stopped. Required.
    pub travelled: SweepMsg,
    /// The contact it ended in, if any.
    #[serde(default)]
    pub contact: Option<ContactMsg>,
    /// The tip could not move off its start (touching the object already).
    #[serde(default)]
    pub blocked: bool,
    /// Simulated (or robot) time the sweep started, seconds.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub t_start: Option<f64>,
    /// How long it took, seconds.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub duration: Option<f64>,
}

/// The estimate after a sweep.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EstimateMsg {
    /// Sweeps taken, counting this one.
    pub sweeps: usize,
    /// Subtask that produced it.
    pub subtask: usize,
    /// Position x, metres.
    pub x: f64,
    /// Position y, metres.
    pub y: f64,
    /// Yaw, radians, once estimated (S2); `null` before.
    pub yaw: Option<f64>,
    /// Covariance of (x, y, yaw), row-major 3 × 3.
    pub covariance: [f64; 9],
}

/// One sample of the wrist force-torque stream.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct WrenchMsg {
    /// Time since the episode began, seconds.
    pub t: f64,
    /// Sweep it belongs to.
    pub sweep: usize,
    /// Force, sensor frame, newtons.
    pub force: [f64; 3],
    /// Torque, sensor frame, newton metres.
    pub torque: [f64; 3],
    /// Tip centre, table frame, metres.
    pub tip: [f64; 3],
}

/// What the run was: enough to rebuild the estimator.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SetupMsg {
    /// [`FORMAT_VERSION`].
    pub format: u32,
    /// The task, as its serde form.
    pub task: TaskSpec,
    /// The task as TOML, for people.
    pub task_toml: String,
    /// Object polygon vertices in its own frame, counter-clockwise, metres.
    pub shape: Vec<[f64; 2]>,
    /// Table bounds (x_min, y_min, x_max, y_max), metres.
    pub table: [f64; 4],
    /// Tip radius, metres.
    pub tip_radius: f64,
    /// Seed of the estimator.
    pub seed: u64,
    /// True pose (x, y, yaw), simulation only.
    #[serde(default)]
    pub truth: Option<[f64; 3]>,
    /// Object height, metres.
    #[serde(default)]
    pub height: Option<f64>,
    /// The sensor model.
    #[serde(default)]
    pub sensor: Option<String>,
    /// Particles per `/belief/particles` message at most (the cloud is subsampled by a
    /// fixed stride above that).
    #[serde(default)]
    pub max_cloud_points: Option<usize>,
}

/// How the episode ended.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SummaryMsg {
    /// Sweeps in the episode.
    pub sweeps: usize,
    /// The final estimate.
    pub estimate: EstimateMsg,
    /// Translation error, metres.
    pub error_translation: f64,
    /// Yaw error modulo symmetry, radians.
    pub error_yaw: f64,
    /// Within 5 mm and 5°.
    pub success: bool,
    /// S1 found the object.
    pub found: bool,
    /// Why the estimator refused an observation, if it did.
    pub lost: Option<String>,
    /// Events in the episode.
    pub events: usize,
    /// Wrench samples in the episode.
    pub wrenches: usize,
}

const SWEEP_SCHEMA: &str = r#"{"type":"object","properties":{"start":{"type":"array","items":{"type":"number"},"minItems":2,"maxItems":2},"end":{"type":"array","items":{"type":"number"},"minItems":2,"maxItems":2},"radius":{"type":"number"}},"required":["start","end"]}"#;

/// JSON Schema of [`ObservationMsg`].
pub fn observation_schema() -> String {
    format!(
        r#"{{"title":"ddafs.Observation","type":"object","properties":{{"index":{{"type":"integer"}},"subtask":{{"type":"integer"}},"planned":{s},"travelled":{s},"contact":{{"type":["object","null"],"properties":{{"point":{{"type":"array","items":{{"type":"number"}}}},"normal":{{"type":["array","null"],"items":{{"type":"number"}}}}}},"required":["point"]}},"blocked":{{"type":"boolean"}},"t_start":{{"type":"number"}},"duration":{{"type":"number"}}}},"required":["travelled"]}}"#,
        s = SWEEP_SCHEMA
    )
}

/// JSON Schema of [`EstimateMsg`].
pub const ESTIMATE_SCHEMA: &str = r#"{"title":"ddafs.Estimate","type":"object","properties":{"sweeps":{"type":"integer"},"subtask":{"type":"integer"},"x":{"type":"number"},"y":{"type":"number"},"yaw":{"type":["number","null"]},"covariance":{"type":"array","items":{"type":"number"},"minItems":9,"maxItems":9}},"required":["x","y","covariance"]}"#;

/// JSON Schema of [`WrenchMsg`].
pub const WRENCH_SCHEMA: &str = r#"{"title":"ddafs.Wrench","type":"object","properties":{"t":{"type":"number"},"sweep":{"type":"integer"},"force":{"type":"array","items":{"type":"number"},"minItems":3,"maxItems":3},"torque":{"type":"array","items":{"type":"number"},"minItems":3,"maxItems":3},"tip":{"type":"array","items":{"type":"number"},"minItems":3,"maxItems":3}},"required":["t","force","torque","tip"]}"#;

/// JSON Schema of [`SetupMsg`] (the task is left open: see `TaskSpec`).
pub const SETUP_SCHEMA: &str = r#"{"title":"ddafs.Setup","type":"object","properties":{"format":{"type":"integer"},"task":{"type":"object"},"task_toml":{"type":"string"},"shape":{"type":"array","items":{"type":"array","items":{"type":"number"}}},"table":{"type":"array","items":{"type":"number"},"minItems":4,"maxItems":4},"tip_radius":{"type":"number"},"seed":{"type":"integer"},"truth":{"type":["array","null"]},"height":{"type":["number","null"]},"sensor":{"type":["string","null"]},"max_cloud_points":{"type":["integer","null"]}},"required":["task","shape","table","tip_radius","seed"]}"#;

/// JSON Schema of [`SummaryMsg`].
pub const SUMMARY_SCHEMA: &str = r#"{"title":"ddafs.Summary","type":"object","properties":{"sweeps":{"type":"integer"},"estimate":{"type":"object"},"error_translation":{"type":"number"},"error_yaw":{"type":"number"},"success":{"type":"boolean"},"found":{"type":"boolean"},"lost":{"type":["string","null"]},"events":{"type":"integer"},"wrenches":{"type":"integer"}}}"#;
