//! The JSON messages of a 6-DOF recording ([`super::record_episode3`]), with their JSON
//! Schemas, and the names of its per-subtask topics ([`subtask_topic`]). The other topics
//! are the planar recording's ([`super::topics`]); the setup carries `"dofs": 6`, which is
//! how a reader tells a 6-DOF log from a planar one.

use serde::{Deserialize, Serialize};

use ddafs_core::task::{Dof, GeometricModel};
use ddafs_core::TaskSpec;

/// The prefix of the per-subtask topics: `/ddafs/subtask/<index>-<name>/<leaf>`.
pub const SUBTASK_PREFIX: &str = "/ddafs/subtask/";

/// The leaf of a subtask's belief topic ([`subtask_topic`]): a JSON [`TableBeliefMsg`]
/// (`ddafs.TableBelief`) for a table subtask, a `foxglove.Grid` for a grid, a
/// `foxglove.PointCloud` (float32 `x y z roll pitch yaw weight`) for particles.
pub const BELIEF_LEAF: &str = "belief";

/// The leaf of a table subtask's drawing ([`subtask_topic`]): a `foxglove.SceneUpdate` of
/// the table as that subtask estimates it (its outline, or its top).
pub const SCENE_LEAF: &str = "scene";

/// The topic `/ddafs/subtask/<index>-<name>/<leaf>` of subtask `index` (of the whole task,
/// from 0) named `name`, every character of the name other than an ASCII letter, digit,
/// `-` or `_` replaced by `_` (the index keeps the topics apart).
pub fn subtask_topic(index: usize, name: &str, leaf: &str) -> String {
    let name: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect();
    format!("{SUBTASK_PREFIX}{index}-{name}/{leaf}")
}

/// The Gaussian belief of a table subtask (`table-edges` or `support-plane`), on its
/// belief topic ([`subtask_topic`] with [`BELIEF_LEAF`]) whenever it changes: its prior
/// when the subtask starts, then after each sweep that changed it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TableBeliefMsg {
    /// Sweeps of the episode taken when it was published (0: before the first).
    pub sweeps: usize,
    /// The subtask's index in the task, from 0.
    pub subtask: usize,
    /// Its name.
    pub name: String,
    /// Its model: `table-edges` or `support-plane`.
    pub model: GeometricModel,
    /// The DOFs of `mean`: `table_x`, `table_y`, `table_yaw` (the table frame in the robot
    /// frame) for `table-edges`; `z`, `roll`, `pitch` (the top at the table's centre, in
    /// the table frame) for `support-plane`.
    pub dofs: Vec<Dof>,
    /// The mean, metres and radians.
    pub mean: [f64; 3],
    /// The covariance of `mean`, row-major 3 × 3.
    pub covariance: [f64; 9],
    /// Whether the subtask is still running (false on the posterior it handed on).
    pub running: bool,
    /// The table-frame point (x, y) the top's height is given at (the table's centre), for
    /// `support-plane`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub centre: Option<[f64; 2]>,
}

/// JSON Schema of [`TableBeliefMsg`].
pub const TABLE_BELIEF_SCHEMA: &str = r#"{"title":"ddafs.TableBelief","type":"object","properties":{"sweeps":{"type":"integer"},"subtask":{"type":"integer"},"name":{"type":"string"},"model":{"enum":["table-edges","support-plane"]},"dofs":{"type":"array","items":{"type":"string"},"minItems":3,"maxItems":3},"mean":{"type":"array","items":{"type":"number"},"minItems":3,"maxItems":3},"covariance":{"type":"array","items":{"type":"number"},"minItems":9,"maxItems":9},"running":{"type":"boolean"},"centre":{"type":"array","items":{"type":"number"},"minItems":2,"maxItems":2}},"required":["subtask","name","model","dofs","mean","covariance"]}"#;

/// The value of [`Setup3Msg::dofs`].
pub const DOFS_6: u32 = 6;

/// A segment of the tip centre's path in the table frame, in 3-D.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Sweep3Msg {
    /// Start (x, y, z), metres.
    pub start: [f64; 3],
    /// End (x, y, z), metres.
    pub end: [f64; 3],
    /// Tip radius, metres; the setup's if absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub radius: Option<f64>,
}

/// A measured 3-D contact in the table frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Contact3Msg {
    /// Contact point (x, y, z), metres.
    pub point: [f64; 3],
    /// Unit contact normal (x, y, z), pointing out of the object; `null` if the sensor
    /// gives none. A unit normal is replayed bit for bit; another is normalised.
    #[serde(default)]
    pub normal: Option<[f64; 3]>,
}

/// One guarded 3-D sweep and its outcome: the estimator's input.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Observation3Msg {
    /// Index of the sweep, from 0.
    #[serde(default)]
    pub index: usize,
    /// Subtask that planned it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub subtask: Option<usize>,
    /// The sweep as planned.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub planned: Option<Sweep3Msg>,
    /// The sweep as travelled, from its start to where the tip stopped (the planned sweep
    /// for a blocked one). Required.
    pub travelled: Sweep3Msg,
    /// The contact it ended in, if any.
    #[serde(default)]
    pub contact: Option<Contact3Msg>,
    /// The tip could not move off its start.
    #[serde(default)]
    pub blocked: bool,
    /// Simulated time the sweep started, seconds.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub t_start: Option<f64>,
    /// How long it took, seconds.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub duration: Option<f64>,
}

/// The 6-DOF estimate after a sweep ([`ddafs_core::Localizer3::estimate`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Estimate3Msg {
    /// Sweeps taken, counting this one.
    pub sweeps: usize,
    /// Subtask running after it.
    pub subtask: usize,
    /// Position x, metres.
    pub x: f64,
    /// Position y, metres.
    pub y: f64,
    /// Position z, metres (the plate's estimated height before S3).
    pub z: f64,
    /// Roll, radians (0 before S3).
    pub roll: f64,
    /// Pitch, radians (0 before S3).
    pub pitch: f64,
    /// Yaw, radians (0 while S1 runs: see `yaw_known`).
    pub yaw: f64,
    /// Whether the yaw is estimated (false during S1).
    pub yaw_known: bool,
    /// S3's covariance of (x, y, z, roll, pitch, yaw) in the tangent space at the mean,
    /// row-major 6 × 6 (36 numbers); `null` before S3.
    #[serde(default)]
    pub covariance: Option<Vec<f64>>,
    /// Before S3, the planar estimate's covariance of (x, y, yaw), row-major 3 × 3.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub planar_covariance: Option<[f64; 9]>,
}

impl Estimate3Msg {
    /// (x, y, z, roll, pitch, yaw).
    pub fn pose(&self) -> [f64; 6] {
        [self.x, self.y, self.z, self.roll, self.pitch, self.yaw]
    }
}

/// The object: a closed triangle mesh in its own frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MeshMsg {
    /// Vertices (x, y, z), metres.
    pub vertices: Vec<[f64; 3]>,
    /// Triangles, counter-clockwise seen from outside, as vertex indices.
    pub triangles: Vec<[u32; 3]>,
}

/// What a 6-DOF run was: enough to rebuild the estimator.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Setup3Msg {
    /// [`super::topics::FORMAT_VERSION`].
    pub format: u32,
    /// [`DOFS_6`]: a 6-DOF log.
    pub dofs: u32,
    /// The task, as its serde form.
    pub task: TaskSpec,
    /// The task as TOML, for people.
    pub task_toml: String,
    /// The object.
    pub mesh: MeshMsg,
    /// The mesh's footprint (the convex hull of its projection), counter-clockwise, metres.
    pub footprint: Vec<[f64; 2]>,
    /// Table bounds (x_min, y_min, x_max, y_max), metres.
    pub table: [f64; 4],
    /// Tip radius, metres.
    pub tip_radius: f64,
    /// Seed of the estimator.
    pub seed: u64,
    /// True pose (x, y, z, roll, pitch, yaw) in the table frame, simulation only.
    #[serde(default)]
    pub truth: Option<[f64; 6]>,
    /// The table's true pose (x, y, yaw) in the robot frame, simulation only (absent in
    /// recordings made before it was written, whose table was the robot frame).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub table_pose: Option<[f64; 3]>,
    /// True pose (x, y, z, roll, pitch, yaw) in the robot frame, which the summary's
    /// errors compare with, simulation only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub truth_robot: Option<[f64; 6]>,
    /// The sensor model.
    #[serde(default)]
    pub sensor: Option<String>,
    /// Particles per `/belief/particles` message at most.
    #[serde(default)]
    pub max_cloud_points: Option<usize>,
}

/// How a 6-DOF episode ended.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary3Msg {
    /// Sweeps in the episode.
    pub sweeps: usize,
    /// The final estimate.
    pub estimate: Estimate3Msg,
    /// 3-D distance of the origins, metres.
    pub error_translation: f64,
    /// Geodesic rotation error modulo the mesh's symmetries, radians.
    pub error_rotation: f64,
    /// Within 5 mm and 5°.
    pub success: bool,
    /// The task ended with S3 reporting "converged".
    pub converged: bool,
    /// Why the task ended.
    pub finish_reason: Option<String>,
    /// S1 found the object.
    pub found: bool,
    /// Why the estimator refused an observation, if it did.
    pub lost: Option<String>,
    /// Events in the episode.
    pub events: usize,
}

const SWEEP3_SCHEMA: &str = r#"{"type":"object","properties":{"start":{"type":"array","items":{"type":"number"},"minItems":3,"maxItems":3},"end":{"type":"array","items":{"type":"number"},"minItems":3,"maxItems":3},"radius":{"type":"number"}},"required":["start","end"]}"#;

/// JSON Schema of [`Observation3Msg`].
pub fn observation3_schema() -> String {
    format!(
        r#"{{"title":"ddafs.Observation3","type":"object","properties":{{"index":{{"type":"integer"}},"subtask":{{"type":"integer"}},"planned":{s},"travelled":{s},"contact":{{"type":["object","null"],"properties":{{"point":{{"type":"array","items":{{"type":"number"}},"minItems":3,"maxItems":3}},"normal":{{"type":["array","null"],"items":{{"type":"number"}},"minItems":3,"maxItems":3}}}},"required":["point"]}},"blocked":{{"type":"boolean"}},"t_start":{{"type":"number"}},"duration":{{"type":"number"}}}},"required":["travelled"]}}"#,
        s = SWEEP3_SCHEMA
    )
}

/// JSON Schema of [`Estimate3Msg`].
pub const ESTIMATE3_SCHEMA: &str = r#"{"title":"ddafs.Estimate3","type":"object","properties":{"sweeps":{"type":"integer"},"subtask":{"type":"integer"},"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"},"roll":{"type":"number"},"pitch":{"type":"number"},"yaw":{"type":"number"},"yaw_known":{"type":"boolean"},"covariance":{"type":["array","null"],"items":{"type":"number"},"minItems":36,"maxItems":36},"planar_covariance":{"type":"array","items":{"type":"number"},"minItems":9,"maxItems":9}},"required":["x","y","z","roll","pitch","yaw"]}"#;

/// JSON Schema of [`Setup3Msg`] (the task is left open: see `TaskSpec`).
pub const SETUP3_SCHEMA: &str = r#"{"title":"ddafs.Setup3","type":"object","properties":{"format":{"type":"integer"},"dofs":{"const":6},"task":{"type":"object"},"task_toml":{"type":"string"},"mesh":{"type":"object","properties":{"vertices":{"type":"array","items":{"type":"array","items":{"type":"number"},"minItems":3,"maxItems":3}},"triangles":{"type":"array","items":{"type":"array","items":{"type":"integer"},"minItems":3,"maxItems":3}}},"required":["vertices","triangles"]},"footprint":{"type":"array","items":{"type":"array","items":{"type":"number"}}},"table":{"type":"array","items":{"type":"number"},"minItems":4,"maxItems":4},"tip_radius":{"type":"number"},"seed":{"type":"integer"},"truth":{"type":["array","null"],"items":{"type":"number"},"minItems":6,"maxItems":6},"table_pose":{"type":"array","items":{"type":"number"},"minItems":3,"maxItems":3},"truth_robot":{"type":"array","items":{"type":"number"},"minItems":6,"maxItems":6},"sensor":{"type":["string","null"]},"max_cloud_points":{"type":["integer","null"]}},"required":["dofs","task","mesh","table","tip_radius","seed"]}"#;

/// JSON Schema of [`Summary3Msg`].
pub const SUMMARY3_SCHEMA: &str = r#"{"title":"ddafs.Summary3","type":"object","properties":{"sweeps":{"type":"integer"},"estimate":{"type":"object"},"error_translation":{"type":"number"},"error_rotation":{"type":"number"},"success":{"type":"boolean"},"converged":{"type":"boolean"},"finish_reason":{"type":["string","null"]},"found":{"type":"boolean"},"lost":{"type":["string","null"]},"events":{"type":"integer"}}}"#;
