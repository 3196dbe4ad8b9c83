//! Episodes as MCAP files, for Foxglove, and MCAP logs replayed through the estimator.
//!
//! # Recording
//!
//! [`record_episode`] (and `ddafs demo --record out.mcap`) runs an episode and writes one MCAP
//! file, zstd-compressed, ending a chunk after every sweep so that a process killed
//! mid-episode leaves a file whose completed chunks every MCAP reader reads. Log times are
//! simulated time: sweep `k` starts at the sum of the durations of sweeps `0..k` (transfers
//! between sweeps are not simulated) and its messages are stamped with its end.
//!
//! | topic | schema | what |
//! |---|---|---|
//! | `/tf` | `foxglove.FrameTransforms` | `world→table`, `table→object_true`, `table→tip`, `table→object_estimate`, per sweep (and `table→tip` per wrench sample) |
//! | `/scene` | `foxglove.SceneUpdate` | table, true object, estimate, planned and executed sweeps (lines), contacts (spheres) and normals (arrows) |
//! | `/belief/particles` | `foxglove.PointCloud` | S2's particles: float32 fields `x y z yaw weight` (subsampled by a fixed stride above [`RecordOptions::max_cloud_points`]) |
//! | `/belief/grid` | `foxglove.Grid` | S1's node probabilities after each S1 sweep (on the hand-off sweep, the posterior S1 handed to S2), float32 field `probability`, row-major from the region's lower-left corner |
//! | `/estimate` | `foxglove.PoseInFrame` | the estimate after each sweep (yaw 0 while unknown) |
//! | `/events` | `foxglove.Log` | subtask starts and switches, back-offs, resamplings |
//! | `/wrench` | JSON [`topics::WrenchMsg`] | the FT stream at the control rate, when the sensor produces one |
//! | `/ddafs/setup` | JSON [`topics::SetupMsg`] | task (serde and TOML), object polygon, table, tip radius, seed, truth; also an MCAP metadata record `ddafs` |
//! | `/ddafs/observation` | JSON [`topics::ObservationMsg`] | per sweep: planned and travelled sweep, contact point and normal, blocked, subtask |
//! | `/ddafs/estimate` | JSON [`topics::EstimateMsg`] | the estimate after each sweep with its 3 × 3 covariance |
//! | `/ddafs/summary` | JSON [`topics::SummaryMsg`] | how the episode ended |
//!
//! # 6-DOF episodes
//!
//! [`record_episode3`] (and `ddafs demo --task plate-6dof --record out.mcap`) records a
//! 6-DOF episode ([`crate::run_episode3`]) on the same topics in 3-D: the mesh as a
//! triangle list at the true and the estimated pose, the plate, 3-D sweeps and contacts,
//! 6-DOF frames (roll, pitch, yaw about the fixed axes: R = Rz·Ry·Rx), S3's particles with
//! float32 fields `x y z roll pitch yaw weight`, and the JSON messages of [`topics3`], the
//! setup marked `"dofs": 6` and carrying the mesh. [`read_log3`] reads it back (the planar
//! [`read_log`] refuses it with [`RecordError::SpatialLog`]) and [`replay3`] runs a
//! [`ddafs_core::Localizer3`] from its setup through its observations, reproducing the
//! recorded estimate bit for bit. Profile [`Profile::Foxglove`] only.
//!
//! Its frames: `world` is the robot frame, where the sweeps, the contacts, the tip
//! (`world→tip`) and the estimate (`world→object_estimate`, `/estimate`) are drawn;
//! `world→table` is the table's true pose (`Scenario3::table_pose`, the identity by
//! default), under which the table, the plate and the true object (`table→object_true`)
//! are; for a task with table subtasks, `world→table_estimate` is the table frame they
//! estimate (their current estimate after each sweep), in which the grid and the particles
//! are (in `world` without table subtasks, whose estimator takes the table at the robot's
//! origin). A scenario on a placed table records as any other.
//!
//! Each subtask also has its own topics ([`topics3::subtask_topic`]):
//! `/ddafs/subtask/<index>-<name>/belief`, a JSON [`topics3::TableBeliefMsg`] (mean and
//! covariance) for a table subtask whenever its belief changes (its prior when it starts,
//! the posterior it hands on with `running` false), a `foxglove.Grid` for a grid and a
//! `foxglove.PointCloud` for particles (the `/belief/grid` and `/belief/particles` messages
//! of the sweeps that leave it running, and S1's hand-off posterior); and for a table
//! subtask `/ddafs/subtask/<index>-<name>/scene`, a
//! `foxglove.SceneUpdate` of its estimate (the table's outline at the pose it estimates, or
//! the top it estimates). [`replay3`] also compares the replayed table estimate with the
//! last recorded table beliefs ([`Replay3Result::table_matches_recording`]).
//!
//! # Replay, and logs from a real robot
//!
//! [`replay_file`] (and `ddafs replay log.mcap`) reads the observations and runs a
//! [`ddafs_core::Localizer`] on them, calling `next_action()` and `observe()` in order. With
//! the recording's own task it reproduces the recorded estimate bit for bit.
//!
//! A log from a real robot needs one topic only: **`/ddafs/observation`**, message encoding
//! `json`, one message per guarded sweep in execution order, each an object with
//!
//! - `travelled`: `{"start": [x, y], "end": [x, y]}` (table frame, metres; optional
//!   `"radius"`, which must equal the task's tip radius): where the tip went, from the
//!   sweep's start to where it stopped;
//! - `contact`: `{"point": [x, y], "normal": [nx, ny] | null}` or `null` for a free sweep
//!   (the normal points out of the object and is normalised on reading);
//! - `blocked`: `true` if the tip could not leave its start (optional, default `false`).
//!
//! The sweeps should be the ones the estimator plans (run the same task live), since
//! [`ddafs_core::Localizer::observe`] takes them as the outcome of its last plan. Without a
//! `/ddafs/setup` message the task, the object polygon and the table come from the caller
//! (`--task`, `--rectangle`/`--polygon`, `--table`, `--seed`). Wrench samples and tip poses
//! are read back when present but the estimator does not use them: it takes contacts.
//!
//! # rosbag2
//!
//! [`RecordOptions::profile`] = [`Profile::Ros2`] (`--profile ros2`) writes a rosbag2 MCAP
//! file of standard ROS 2 types in CDR instead ([`Ros2Recorder`]); [`replay_file`] reads a
//! rosbag2 bag (an MCAP file of CDR messages, or a bag directory with its `metadata.yaml`)
//! with [`read_bag`]: its wrench stream, the tool's pose from TF or a `PoseStamped` topic,
//! and its guarded moves from a `std_msgs/msg/Bool` topic or the tool's motion
//! ([`BagOptions`]); each move's contact comes from its wrenches by the arm's own code. The
//! CDR codec ([`cdr`]) and the message types ([`ros_msgs`]) are written by hand; see
//! `docs/ros2.md`.
//!
//! # Bad files
//!
//! Reading never panics: a missing file, one that is not MCAP, a truncated one (replay with
//! `lenient` to use its complete chunks), a corrupt one (chunk CRCs are checked), or one
//! without `/ddafs/observation` each give a [`RecordError`] that names the file and the
//! problem.

pub mod cdr;
mod plot;
mod replay;
mod replay3;
mod ros2_writer;
pub mod ros_msgs;
pub mod rosbag;
pub mod topics;
pub mod topics3;
mod writer;
mod writer3;

use std::path::PathBuf;

use ddafs_core::DdafsError;
use thiserror::Error;

pub use plot::{
    plot_campaign_histograms, plot_episode, plot_grid, plot_particles, PlotScene, PLOT_FONT,
};
pub use replay::{
    read_any_bytes, read_log, replay, replay_file, CloudFrame, GridFrame, LogContents, LogEvent,
    ReplayOptions, ReplayResult,
};
pub use replay::{
    read_log_bytes, MAX_CHUNK_UNCOMPRESSED_BYTES, MAX_COMPRESSION_RATIO, MAX_LOG_BYTES,
    MAX_MESSAGES, MAX_RECORD_BYTES, MAX_UNCOMPRESSED_BYTES,
};
pub use replay3::{
    read_log3, read_log3_bytes, replay3, replay3_file, Cloud3Frame, Log3Contents, Replay3Result,
};
pub use ros2_writer::{ros2_topics, Ros2Recorder, ROS2_LIFT_M, ROS2_TRANSFER_S};
pub use rosbag::{read_bag, BagContents, BagOptions, MoveSource};
pub use writer::{record_episode, record_episode_with, Profile, RecordOptions, Recorder};
pub use writer3::{record_episode3, record_episode3_with, Recorder3};

/// Every way recording, reading, replaying or plotting can fail. Each names the file.
#[derive(Debug, Error)]
pub enum RecordError {
    /// The file could not be opened, read or created.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The file does not start with the MCAP magic bytes.
    #[error("{}: not an MCAP file ({reason})", path.display())]
    NotMcap {
        /// The file.
        path: PathBuf,
        /// What was found instead.
        reason: String,
    },
    /// The file ends in the middle of the data section: a recording that was interrupted.
    #[error("{}: truncated MCAP file: {reason} after {messages} complete messages (replay with --lenient, or lenient=True, to use its complete chunks)", path.display())]
    Truncated {
        /// The file.
        path: PathBuf,
        /// Messages read before the end.
        messages: usize,
        /// What the reader met.
        reason: String,
    },
    /// The file is damaged: a CRC mismatch or a record that does not parse.
    #[error("{}: corrupt MCAP file: {reason} (after {messages} messages)", path.display())]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// Messages read before the damage.
        messages: usize,
        /// What is wrong.
        reason: String,
    },
    /// A topic replay needs has no messages.
    #[error("{}: no messages on topic {topic}: {reason}", path.display())]
    MissingTopic {
        /// The file.
        path: PathBuf,
        /// The topic.
        topic: &'static str,
        /// Why it is needed.
        reason: &'static str,
    },
    /// A message that does not decode or has invalid values.
    #[error("{}: message {index} on {topic}: {reason}", path.display())]
    BadMessage {
        /// The file.
        path: PathBuf,
        /// Its topic.
        topic: String,
        /// Its index on the topic, from 0.
        index: usize,
        /// What is wrong.
        reason: String,
    },
    /// Replay needs something the log does not carry and the caller did not give.
    #[error("{}: {what} is not in the log (no /ddafs/setup); give it explicitly", path.display())]
    MissingSetup {
        /// The file.
        path: PathBuf,
        /// What is missing.
        what: &'static str,
    },
    /// The estimator refused the task or the setup read from the log.
    #[error("{}: {source}", path.display())]
    Estimator {
        /// The file.
        path: PathBuf,
        /// The estimator's error.
        source: DdafsError,
    },
    /// Writing the recording failed.
    #[error("{}: writing the recording failed: {reason}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// What failed.
        reason: String,
    },
    /// Drawing or encoding a picture failed.
    #[error("{}: plotting failed: {reason}", path.display())]
    Plot {
        /// The file.
        path: PathBuf,
        /// What failed.
        reason: String,
    },
    /// A 6-DOF recording (its `/ddafs/setup` has `"dofs": 6`) given to a reader of planar
    /// logs: read it with [`read_log3`], replay it with [`replay3_file`].
    #[error("{}: a 6-DOF log (its /ddafs/setup has \"dofs\": 6), which this reader of planar logs does not take: `ddafs replay` and Python's read_episode and replay_log read both (Rust: read_log3, replay3_file); plots are of planar episodes only", path.display())]
    SpatialLog {
        /// The file.
        path: PathBuf,
    },
    /// The episode itself refused its inputs.
    #[error(transparent)]
    Episode(DdafsError),
    /// An option out of range.
    #[error("{name}: {reason}")]
    InvalidOption {
        /// The option.
        name: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// A bag topic has a message type other than the one ddafs reads there.
    #[error("{}: topic {topic} has message type {found}, expected {expected}", path.display())]
    UnknownMessageType {
        /// The bag.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// Its schema name and message encoding.
        found: String,
        /// What ddafs reads on it.
        expected: String,
    },
    /// A topic a bag replay needs has no messages (or ends inside a guarded move).
    #[error("{}: topic {topic}: {reason}", path.display())]
    BagMissingTopic {
        /// The bag.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// Why it is needed, or what is missing on it.
        reason: String,
    },
    /// The tool's pose in the table frame cannot be had: a frame missing from TF, a chain
    /// that does not reach the table, or no pose near a time.
    #[error("{}: frame {frame} on {topic}: {reason}", path.display())]
    MissingFrame {
        /// The bag.
        path: PathBuf,
        /// The pose topic.
        topic: String,
        /// The frame.
        frame: String,
        /// What is missing, with the time.
        reason: String,
    },
    /// Stamps on a topic run backwards, or the wrench stream has a gap inside a move.
    #[error("{}: clock jump on {topic} at message {index}: from t = {from_s:.9} s to t = {to_s:.9} s ({reason})", path.display())]
    ClockJump {
        /// The bag.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// The message's index on the topic.
        index: usize,
        /// The previous stamp, seconds.
        from_s: f64,
        /// This stamp, seconds.
        to_s: f64,
        /// What kind of jump.
        reason: String,
    },
    /// A directory that is not a rosbag2 bag ddafs reads.
    #[error("{}: not a rosbag2 MCAP bag: {reason}", path.display())]
    NotABag {
        /// The directory.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// A file, record, chunk or message count above one of the reader's caps
    /// ([`MAX_LOG_BYTES`], [`MAX_RECORD_BYTES`], [`MAX_CHUNK_UNCOMPRESSED_BYTES`],
    /// [`MAX_UNCOMPRESSED_BYTES`], [`MAX_MESSAGES`]): refused before it is allocated.
    #[error("{}: {what} {value}, above the limit {limit} = {max}", path.display())]
    LimitExceeded {
        /// The file.
        path: PathBuf,
        /// What exceeded the limit.
        what: String,
        /// Its size or count.
        value: u64,
        /// The limit's name.
        limit: &'static str,
        /// The limit's value.
        max: u64,
    },
}
