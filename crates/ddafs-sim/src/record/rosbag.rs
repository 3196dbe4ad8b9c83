//! rosbag2 logs in: a wrist wrench stream and the tool's pose, from a robot's bag, become
//! the guarded sweeps and contacts the estimator takes.
//!
//! A bag is a rosbag2 MCAP file (messages CDR-encoded), or a bag directory with its
//! `metadata.yaml` (storage `mcap`). [`read_bag`] reads
//!
//! - the wrench, `geometry_msgs/msg/WrenchStamped` on [`BagOptions::wrench_topic`]
//!   (`/wrench`), in the sensor frame of the arm's model: `sensor_offset` up the tool from
//!   the tip centre, its z axis pointing down the tool ([`ArmConfig::sensor_pose`]);
//! - the tool's pose: the tip centre's frame [`BagOptions::tool_frame`] (`tip`) in the table
//!   frame [`BagOptions::table_frame`] (`table`) from `tf2_msgs/msg/TFMessage` on `/tf` and
//!   `/tf_static` (chains of frames are composed), or `geometry_msgs/msg/PoseStamped` on
//!   [`BagOptions::pose_topic`] (its `frame_id` must be the table frame);
//! - the guarded moves: from `std_msgs/msg/Bool` on [`BagOptions::move_topic`]
//!   (`/ddafs/guarded_move`: `true` when a move starts, `false` when it ends, at their log
//!   times), or, without it, from the tool's motion (see [`BagOptions::motion_speed`]).
//!
//! Each move becomes an observation: `travelled` from the tool's position at the move's
//! start to its position at its end, and its contact from the wrench samples inside it by
//! the arm's own stop-and-estimate code, [`ArmConfig::contact_from_stream`] (the first
//! sample above the threshold fires, `ddafs-core::sensing` runs on the window's mean at the
//! tool pose of that sample). Replay then runs the Localizer on them as for ddafs's logs.
//! A `std_msgs/msg/String` on `/ddafs/setup` or `/ddafs/summary` (ddafs's `ros2` profile
//! writes them) carries the setup or summary JSON.
//!
//! Errors name the topic or the time: a topic of another type
//! ([`RecordError::UnknownMessageType`]), no messages on a needed topic
//! ([`RecordError::BagMissingTopic`]), a tool frame not connected to the table or no pose
//! near a wrench sample ([`RecordError::MissingFrame`]), stamps that run backwards or a gap
//! in the wrench stream inside a move ([`RecordError::ClockJump`]), and a truncated file
//! ([`RecordError::Truncated`]).

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Translation3, UnitQuaternion};

use super::replay::{raw_messages, Raw, MAX_LOG_BYTES};
use super::ros_msgs::{
    BoolMsg, PoseStamped, RosMessage, StringMsg, TfMessage, Time, WrenchStamped,
};
use super::topics::{ObservationMsg, SetupMsg, SummaryMsg, SweepMsg, WrenchMsg};
use super::{LogContents, RecordError};
use crate::arm::ArmConfig;

/// Largest `metadata.yaml` read: 1 MiB.
pub const MAX_METADATA_BYTES: u64 = 1 << 20;
/// Most storage files a bag directory may list: 1000.
pub const MAX_BAG_FILES: usize = 1000;

/// How guarded moves are found in a bag.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum MoveSource {
    /// The move topic if the bag has it, else the tool's motion.
    #[default]
    Auto,
    /// The move topic only (an error if the bag has none).
    Topic,
    /// The tool's motion only.
    Motion,
}

/// Where a bag keeps what replay needs, and the thresholds of finding moves from motion.
/// [`BagOptions::set`] sets a field by name (`--bag KEY=VALUE`, Python `bag={...}`).
#[derive(Clone, Debug, PartialEq)]
pub struct BagOptions {
    /// `geometry_msgs/msg/WrenchStamped` topic (default `/wrench`).
    pub wrench_topic: String,
    /// `tf2_msgs/msg/TFMessage` topic (default `/tf`; `/tf_static` is read too).
    pub tf_topic: String,
    /// A `geometry_msgs/msg/PoseStamped` topic with the tool's pose in the table frame,
    /// instead of TF (default none).
    pub pose_topic: Option<String>,
    /// The table frame (default `table`): the estimator's frame.
    pub table_frame: String,
    /// The tool frame (default `tip`): its origin is the tip's centre.
    pub tool_frame: String,
    /// `std_msgs/msg/Bool` topic marking guarded moves (default `/ddafs/guarded_move`).
    pub move_topic: String,
    /// Where moves come from (default [`MoveSource::Auto`]).
    pub moves: MoveSource,
    /// Moves from motion: the tool moves when its planar speed between two pose samples is
    /// above this, m/s (default 0.002). A move runs from the last pose sample before its
    /// first such step, extended back over the slower steps of its start (while the tool
    /// still advances along the move, for at most `motion_rest`), to the last sample of its
    /// deceleration, likewise extended.
    pub motion_speed: f64,
    /// Moves from motion: a move ends when the tool has been slower than `motion_speed` for
    /// this long, s (default 0.05); shorter slow stretches are part of the move.
    pub motion_rest: f64,
    /// Moves from motion: the tip centre's height over the table during guarded moves, m
    /// (default 0.05, the arm's `tip_height`); motion farther than `z_tolerance` from it
    /// (a lifted transfer) is not a guarded move.
    pub sweep_height: f64,
    /// Moves from motion: how far from `sweep_height` a guarded move may be, m (default
    /// 0.005).
    pub z_tolerance: f64,
    /// Longest gap between two wrench samples inside a move, and between the two pose
    /// samples a wrench sample's pose is interpolated from, s (default 0.1): a longer one
    /// is a [`RecordError::ClockJump`] or a [`RecordError::MissingFrame`].
    pub max_gap: f64,
    /// The arm's stop threshold, averaging window and sensor geometry for the bag's
    /// contacts ([`ArmConfig::contact_from_stream`]); `None`: [`ArmConfig::default`]. Set
    /// with `--arm KEY=VALUE` (Python `arm={...}`), not [`BagOptions::set`].
    pub arm: Option<ArmConfig>,
}

impl Default for BagOptions {
    fn default() -> Self {
        Self {
            wrench_topic: "/wrench".into(),
            tf_topic: "/tf".into(),
            pose_topic: None,
            table_frame: "table".into(),
            tool_frame: "tip".into(),
            move_topic: "/ddafs/guarded_move".into(),
            moves: MoveSource::Auto,
            motion_speed: 0.002,
            motion_rest: 0.05,
            sweep_height: 0.05,
            z_tolerance: 0.005,
            max_gap: 0.1,
            arm: None,
        }
    }
}

/// The topic of ddafs's setup JSON in a bag (`std_msgs/msg/String`).
pub const BAG_SETUP: &str = "/ddafs/setup";
/// The topic of ddafs's summary JSON in a bag (`std_msgs/msg/String`).
pub const BAG_SUMMARY: &str = "/ddafs/summary";
/// The static TF topic.
pub const TF_STATIC: &str = "/tf_static";

impl BagOptions {
    /// The names [`BagOptions::set`] takes.
    pub const FIELDS: [&'static str; 12] = [
        "wrench_topic",
        "tf_topic",
        "pose_topic",
        "table_frame",
        "tool_frame",
        "move_topic",
        "moves",
        "motion_speed",
        "motion_rest",
        "sweep_height",
        "z_tolerance",
        "max_gap",
    ];

    /// Sets the field `name` from text: topic and frame names as given, `moves` one of
    /// `auto`, `topic`, `motion`, the thresholds as positive numbers.
    pub fn set(&mut self, name: &str, value: &str) -> Result<(), RecordError> {
        let bad = |reason: String| RecordError::InvalidOption {
            name: "bag",
            reason,
        };
        let num = |v: &str| -> Result<f64, RecordError> {
            match v.trim().parse::<f64>() {
                Ok(x) if x.is_finite() && x > 0.0 => Ok(x),
                _ => Err(bad(format!("{name}: must be a positive number, got {v:?}"))),
            }
        };
        let text = |v: &str| -> Result<String, RecordError> {
            if v.is_empty() {
                Err(bad(format!("{name}: must not be empty")))
            } else {
                Ok(v.to_string())
            }
        };
        match name {
            "wrench_topic" => self.wrench_topic = text(value)?,
            "tf_topic" => self.tf_topic = text(value)?,
            "pose_topic" => self.pose_topic = Some(text(value)?),
            "table_frame" => self.table_frame = text(value)?,
            "tool_frame" => self.tool_frame = text(value)?,
            "move_topic" => self.move_topic = text(value)?,
            "moves" => {
                self.moves = match value {
                    "auto" => MoveSource::Auto,
                    "topic" => MoveSource::Topic,
                    "motion" => MoveSource::Motion,
                    v => {
                        return Err(bad(format!(
                            "moves: expected auto, topic or motion, got {v:?}"
                        )))
                    }
                }
            }
            "motion_speed" => self.motion_speed = num(value)?,
            "motion_rest" => self.motion_rest = num(value)?,
            "sweep_height" => self.sweep_height = num(value)?,
            "z_tolerance" => self.z_tolerance = num(value)?,
            "max_gap" => self.max_gap = num(value)?,
            other => {
                return Err(bad(format!(
                    "unknown bag option {other:?}; expected one of {}",
                    Self::FIELDS.join(", ")
                )))
            }
        }
        Ok(())
    }

    /// Applies `key=value` settings with [`BagOptions::set`].
    pub fn apply(&mut self, settings: &[String]) -> Result<(), RecordError> {
        for kv in settings {
            let (k, v) = kv
                .split_once('=')
                .ok_or_else(|| RecordError::InvalidOption {
                    name: "bag",
                    reason: format!("expected key=value, got {kv:?}"),
                })?;
            self.set(k.trim(), v.trim())?;
        }
        Ok(())
    }
}

/// Whether raw messages read from an MCAP file are a rosbag2 file's (CDR-encoded).
pub(crate) fn is_cdr(raw: &[Raw]) -> bool {
    raw.iter().any(|(_, _, enc, _, _)| enc == "cdr")
}

fn secs(ns: u64) -> f64 {
    ns as f64 * 1e-9
}

/// The storage files a `metadata.yaml` lists (`relative_file_paths`), checking that the
/// storage is MCAP and the files are not compressed.
fn bag_files(dir: &Path) -> Result<Vec<PathBuf>, RecordError> {
    let meta = dir.join("metadata.yaml");
    let not_bag = |reason: String| RecordError::NotABag {
        path: dir.to_path_buf(),
        reason,
    };
    let size = std::fs::metadata(&meta)
        .map_err(|e| not_bag(format!("no readable metadata.yaml ({e})")))?
        .len();
    if size > MAX_METADATA_BYTES {
        return Err(RecordError::LimitExceeded {
            path: meta,
            what: "metadata.yaml's size".into(),
            value: size,
            limit: "MAX_METADATA_BYTES",
            max: MAX_METADATA_BYTES,
        });
    }
    let text = std::fs::read_to_string(&meta).map_err(|source| RecordError::Io {
        path: meta.clone(),
        source,
    })?;
    if !text.contains("rosbag2_bagfile_information") {
        return Err(not_bag(
            "metadata.yaml has no rosbag2_bagfile_information".into(),
        ));
    }
    let value = |key: &str| {
        text.lines()
            .map(str::trim)
            .find_map(|l| l.strip_prefix(key).and_then(|r| r.strip_prefix(':')))
            .map(|v| v.trim().trim_matches(['"', '\'']).to_string())
    };
    match value("storage_identifier").as_deref() {
        Some("mcap") => {}
        Some(other) => {
            return Err(not_bag(format!(
                "storage {other:?}; ddafs reads rosbag2's MCAP storage only (convert with `ros2 bag convert`)"
            )))
        }
        None => return Err(not_bag("metadata.yaml has no storage_identifier".into())),
    }
    if let Some(mode) = value("compression_mode") {
        if !mode.is_empty() && !mode.eq_ignore_ascii_case("none") {
            return Err(not_bag(format!(
                "compression mode {mode:?}; ddafs reads uncompressed bags (MCAP's own chunk compression is fine)"
            )));
        }
    }
    let mut files = Vec::new();
    let mut in_list = false;
    for line in text.lines() {
        let t = line.trim();
        if t.starts_with("relative_file_paths:") {
            in_list = true;
            continue;
        }
        if in_list {
            if let Some(item) = t.strip_prefix("- ") {
                let name = item.trim().trim_matches(['"', '\'']);
                // As rosbag2 readers do: the file name only, inside the bag directory.
                let Some(file) = Path::new(name).file_name() else {
                    return Err(not_bag(format!("a storage file name {name:?}")));
                };
                files.push(dir.join(file));
                if files.len() > MAX_BAG_FILES {
                    return Err(RecordError::LimitExceeded {
                        path: meta,
                        what: "storage files listed".into(),
                        value: files.len() as u64,
                        limit: "MAX_BAG_FILES",
                        max: MAX_BAG_FILES as u64,
                    });
                }
            } else if !t.is_empty() {
                in_list = false;
            }
        }
    }
    if files.is_empty() {
        return Err(not_bag("metadata.yaml lists no relative_file_paths".into()));
    }
    Ok(files)
}

/// Reads the messages of a bag: a directory's storage files in order, or one MCAP file.
/// Files together above [`MAX_LOG_BYTES`] are refused.
pub fn bag_messages(path: &Path, lenient: bool) -> Result<(Vec<Raw>, Option<String>), RecordError> {
    let files = if path.is_dir() {
        bag_files(path)?
    } else {
        vec![path.to_path_buf()]
    };
    let mut total = 0u64;
    let mut all = Vec::new();
    let mut incomplete = None;
    for f in files {
        let size = std::fs::metadata(&f)
            .map_err(|source| RecordError::Io {
                path: f.clone(),
                source,
            })?
            .len();
        total = total.saturating_add(size);
        if total > MAX_LOG_BYTES {
            return Err(RecordError::LimitExceeded {
                path: f,
                what: "the bag's files' size".into(),
                value: total,
                limit: "MAX_LOG_BYTES",
                max: MAX_LOG_BYTES,
            });
        }
        let buf = std::fs::read(&f).map_err(|source| RecordError::Io {
            path: f.clone(),
            source,
        })?;
        let (raw, stop) = raw_messages(&f, &buf, lenient)?;
        all.extend(raw);
        if stop.is_some() {
            incomplete = stop;
            break;
        }
    }
    Ok((all, incomplete))
}

/// One planar position of the tool over time.
#[derive(Clone, Copy, Debug)]
struct ToolSample {
    t: u64,
    p: [f64; 3],
}

/// A TF edge: its parent and its values over time (a static edge has one, at time 0).
struct Edge {
    parent: String,
    stat: bool,
    values: Vec<(u64, Isometry3<f64>)>,
}

fn iso(t: &super::ros_msgs::TransformStamped) -> Isometry3<f64> {
    let q = nalgebra::Quaternion::new(t.rotation.w, t.rotation.x, t.rotation.y, t.rotation.z);
    Isometry3::from_parts(
        Translation3::new(t.translation.x, t.translation.y, t.translation.z),
        UnitQuaternion::from_quaternion(q),
    )
}

/// What [`read_bag`] found.
#[derive(Clone, Debug)]
pub struct BagContents {
    /// The log replay runs on: one observation per guarded move (no contacts: those come
    /// from `wrenches`), the wrench samples numbered by move with the tool's position, and
    /// the setup and summary if the bag has them.
    pub log: LogContents,
    /// The guarded moves, (start, end) in nanoseconds.
    pub moves: Vec<(u64, u64)>,
    /// Whether the moves came from the move topic (else from the tool's motion).
    pub moves_from_topic: bool,
}

struct Ctx<'a> {
    path: &'a Path,
}

impl Ctx<'_> {
    fn bad(&self, topic: &str, index: usize, reason: impl ToString) -> RecordError {
        RecordError::BadMessage {
            path: self.path.to_path_buf(),
            topic: topic.to_string(),
            index,
            reason: reason.to_string(),
        }
    }
    fn missing_topic(&self, topic: &str, reason: &str) -> RecordError {
        RecordError::BagMissingTopic {
            path: self.path.to_path_buf(),
            topic: topic.to_string(),
            reason: reason.to_string(),
        }
    }
    fn missing_frame(&self, topic: &str, frame: &str, reason: String) -> RecordError {
        RecordError::MissingFrame {
            path: self.path.to_path_buf(),
            topic: topic.to_string(),
            frame: frame.to_string(),
            reason,
        }
    }
    fn jump(&self, topic: &str, index: usize, from: u64, to: u64, reason: &str) -> RecordError {
        RecordError::ClockJump {
            path: self.path.to_path_buf(),
            topic: topic.to_string(),
            index,
            from_s: secs(from),
            to_s: secs(to),
            reason: reason.to_string(),
        }
    }
}

fn stamp(ctx: &Ctx<'_>, topic: &str, index: usize, t: Time) -> Result<u64, RecordError> {
    t.to_nanos().ok_or_else(|| {
        ctx.bad(
            topic,
            index,
            format!("stamp {}.{:09} is not a valid time", t.sec, t.nanosec),
        )
    })
}

/// Reads a bag's wrench stream, tool poses and guarded moves into a log replay can run.
pub fn read_bag(path: &Path, opts: &BagOptions, lenient: bool) -> Result<BagContents, RecordError> {
    let (raw, incomplete) = bag_messages(path, lenient)?;
    bag_from_messages(path, &raw, incomplete, opts)
}

/// [`read_bag`] on messages already read (from [`bag_messages`] or an MCAP file in memory).
pub fn bag_from_messages(
    path: &Path,
    raw: &[Raw],
    incomplete: Option<String>,
    opts: &BagOptions,
) -> Result<BagContents, RecordError> {
    let ctx = Ctx { path };
    let mut counts = std::collections::BTreeMap::new();
    let mut wrenches: Vec<(u64, [f64; 3], [f64; 3])> = Vec::new();
    let mut edges: HashMap<String, Edge> = HashMap::new();
    let mut poses: Vec<ToolSample> = Vec::new();
    let mut marks: Vec<(u64, bool, usize)> = Vec::new();
    let mut setup = None;
    let mut summary = None;
    let pose_topic = opts.pose_topic.as_deref();
    let check_type = |topic: &str, schema: &str, enc: &str, want: &str| {
        if schema != want || enc != "cdr" {
            Err(RecordError::UnknownMessageType {
                path: path.to_path_buf(),
                topic: topic.to_string(),
                found: format!("{schema} ({enc})"),
                expected: format!("{want} (cdr)"),
            })
        } else {
            Ok(())
        }
    };
    for (topic, schema, enc, log_time, data) in raw {
        let index = {
            let c = counts.entry(topic.clone()).or_insert(0usize);
            *c += 1;
            *c - 1
        };
        let t = topic.as_str();
        if t == opts.wrench_topic {
            check_type(t, schema, enc, WrenchStamped::TYPE)?;
            let w = WrenchStamped::decode(data).map_err(|e| ctx.bad(t, index, e))?;
            let ns = stamp(&ctx, t, index, w.header.stamp)?;
            if let Some(&(prev, _, _)) = wrenches.last() {
                if ns < prev {
                    return Err(ctx.jump(t, index, prev, ns, "the stamps run backwards"));
                }
            }
            wrenches.push((
                ns,
                [w.force.x, w.force.y, w.force.z],
                [w.torque.x, w.torque.y, w.torque.z],
            ));
        } else if pose_topic == Some(t) {
            check_type(t, schema, enc, PoseStamped::TYPE)?;
            let p = PoseStamped::decode(data).map_err(|e| ctx.bad(t, index, e))?;
            if p.header.frame_id != opts.table_frame {
                return Err(ctx.missing_frame(
                    t,
                    &opts.table_frame,
                    format!(
                        "message {index} is in frame {:?}, not the table frame",
                        p.header.frame_id
                    ),
                ));
            }
            let ns = stamp(&ctx, t, index, p.header.stamp)?;
            if let Some(prev) = poses.last() {
                if ns < prev.t {
                    return Err(ctx.jump(t, index, prev.t, ns, "the stamps run backwards"));
                }
            }
            let q = p.pose.position;
            poses.push(ToolSample {
                t: ns,
                p: [q.x, q.y, q.z],
            });
        } else if pose_topic.is_none() && (t == opts.tf_topic || t == TF_STATIC) {
            check_type(t, schema, enc, TfMessage::TYPE)?;
            let m = TfMessage::decode(data).map_err(|e| ctx.bad(t, index, e))?;
            let stat = t == TF_STATIC;
            for tr in &m.transforms {
                let ns = stamp(&ctx, t, index, tr.header.stamp)?;
                let e = edges
                    .entry(tr.child_frame_id.clone())
                    .or_insert_with(|| Edge {
                        parent: tr.header.frame_id.clone(),
                        stat,
                        values: Vec::new(),
                    });
                if e.parent != tr.header.frame_id {
                    return Err(ctx.bad(
                        t,
                        index,
                        format!(
                            "frame {:?} has two parents, {:?} and {:?}",
                            tr.child_frame_id, e.parent, tr.header.frame_id
                        ),
                    ));
                }
                if stat || e.stat {
                    e.stat = true;
                    e.values = vec![(0, iso(tr))];
                    continue;
                }
                if let Some(&(prev, _)) = e.values.last() {
                    if ns < prev {
                        return Err(ctx.jump(
                            t,
                            index,
                            prev,
                            ns,
                            &format!(
                                "the stamps of {} -> {} run backwards",
                                e.parent, tr.child_frame_id
                            ),
                        ));
                    }
                }
                e.values.push((ns, iso(tr)));
            }
        } else if t == opts.move_topic {
            check_type(t, schema, enc, BoolMsg::TYPE)?;
            let b = BoolMsg::decode(data).map_err(|e| ctx.bad(t, index, e))?;
            marks.push((*log_time, b.data, index));
        } else if t == BAG_SETUP || t == BAG_SUMMARY {
            check_type(t, schema, enc, StringMsg::TYPE)?;
            let s = StringMsg::decode(data).map_err(|e| ctx.bad(t, index, e))?;
            if t == BAG_SETUP {
                setup = Some(
                    serde_json::from_str::<SetupMsg>(&s.data).map_err(|e| ctx.bad(t, index, e))?,
                );
            } else {
                summary = Some(
                    serde_json::from_str::<SummaryMsg>(&s.data)
                        .map_err(|e| ctx.bad(t, index, e))?,
                );
            }
        }
    }
    if wrenches.is_empty() {
        return Err(ctx.missing_topic(
            &opts.wrench_topic,
            "contacts are computed from the wrist wrench (geometry_msgs/msg/WrenchStamped)",
        ));
    }
    let pose_source = pose_topic.unwrap_or(&opts.tf_topic).to_string();
    if pose_topic.is_none() {
        poses = tool_poses(&ctx, &edges, opts)?;
    }
    if poses.is_empty() {
        return Err(ctx.missing_topic(&pose_source, "the tool's pose gives each move's sweep"));
    }
    // Moves.
    let have_marks = !marks.is_empty();
    let (moves, from_topic) = match (opts.moves, have_marks) {
        (MoveSource::Topic, false) => {
            return Err(ctx.missing_topic(
                &opts.move_topic,
                "moves=topic takes the guarded moves from it (std_msgs/msg/Bool)",
            ))
        }
        (MoveSource::Motion, _) | (MoveSource::Auto, false) => {
            (moves_from_motion(&poses, opts), false)
        }
        (_, true) => (
            moves_from_marks(&ctx, &opts.move_topic, &marks, incomplete.is_some())?,
            true,
        ),
    };
    if moves.is_empty() {
        return Err(ctx.missing_topic(
            if from_topic {
                &opts.move_topic
            } else {
                &pose_source
            },
            "no guarded move found (see the motion thresholds in docs/ros2.md)",
        ));
    }
    // Observations and the wrench samples of each move.
    let lookup = |t: u64, what: &str| -> Result<[f64; 3], RecordError> {
        pose_at(&poses, t, opts.max_gap).ok_or_else(|| {
            ctx.missing_frame(
                &pose_source,
                &opts.tool_frame,
                format!(
                    "no pose of the tool within {} s of {what} at t = {:.9} s",
                    opts.max_gap,
                    secs(t)
                ),
            )
        })
    };
    let gap_ns = (opts.max_gap * 1e9) as u64;
    let mut observations = Vec::with_capacity(moves.len());
    let mut samples = Vec::new();
    let mut w = 0usize;
    for (i, &(t0, t1)) in moves.iter().enumerate() {
        let a = lookup(t0, &format!("the start of move {i}"))?;
        let b = lookup(t1, &format!("the end of move {i}"))?;
        while w < wrenches.len() && wrenches[w].0 <= t0 {
            w += 1;
        }
        let first = samples.len();
        let mut prev = t0;
        while w < wrenches.len() && wrenches[w].0 <= t1 {
            let (t, force, torque) = wrenches[w];
            if samples.len() > first && t - prev > gap_ns {
                return Err(ctx.jump(
                    &opts.wrench_topic,
                    w,
                    prev,
                    t,
                    &format!(
                        "a gap of more than max_gap = {} s inside move {i}",
                        opts.max_gap
                    ),
                ));
            }
            let tip = lookup(t, &format!("wrench sample {w}"))?;
            samples.push(WrenchMsg {
                t: secs(t),
                sweep: i,
                force,
                torque,
                tip,
            });
            prev = t;
            w += 1;
        }
        let moved = (b[0] - a[0]).hypot(b[1] - a[1]);
        let blocked = samples.len() == first && moved == 0.0;
        observations.push((
            t1,
            ObservationMsg {
                index: i,
                subtask: None,
                planned: None,
                travelled: SweepMsg {
                    start: [a[0], a[1]],
                    end: [b[0], b[1]],
                    radius: None,
                },
                contact: None,
                blocked,
                t_start: Some(secs(t0)),
                duration: Some(secs(t1 - t0)),
            },
        ));
    }
    let log = LogContents {
        path: path.to_path_buf(),
        setup,
        observations,
        wrenches: samples,
        summary,
        counts,
        incomplete,
        ..Default::default()
    };
    Ok(BagContents {
        log,
        moves,
        moves_from_topic: from_topic,
    })
}

/// The tool's positions in the table frame at the stamps of its own TF edge, composing the
/// other edges of the chain at their latest value.
fn tool_poses(
    ctx: &Ctx<'_>,
    edges: &HashMap<String, Edge>,
    opts: &BagOptions,
) -> Result<Vec<ToolSample>, RecordError> {
    let topic = &opts.tf_topic;
    let Some(tool) = edges.get(&opts.tool_frame) else {
        if edges.is_empty() {
            return Err(ctx.missing_topic(
                topic,
                "the tool's pose gives each move's sweep (or give pose_topic)",
            ));
        }
        let mut known: Vec<&String> = edges.keys().collect();
        known.sort();
        return Err(ctx.missing_frame(
            topic,
            &opts.tool_frame,
            format!("no transform has it as child frame (child frames: {known:?})"),
        ));
    };
    // The chain from a frame up to the root (at most as many hops as edges).
    let chain = |from: &str| -> Vec<String> {
        let mut c = vec![from.to_string()];
        while let Some(e) = edges.get(c.last().map(String::as_str).unwrap_or_default()) {
            if c.contains(&e.parent) || c.len() > edges.len() {
                break;
            }
            c.push(e.parent.clone());
        }
        c
    };
    let up_tool = chain(&opts.tool_frame);
    let up_table = chain(&opts.table_frame);
    let Some(common) = up_tool.iter().find(|f| up_table.contains(f)).cloned() else {
        return Err(ctx.missing_frame(
            topic,
            &opts.table_frame,
            format!(
                "the tool frame's chain {up_tool:?} does not meet the table frame's {up_table:?}"
            ),
        ));
    };
    // A direct child of the table: its translations exactly, no composition.
    if tool.parent == opts.table_frame {
        return Ok(tool
            .values
            .iter()
            .map(|(t, v)| ToolSample {
                t: *t,
                p: [v.translation.x, v.translation.y, v.translation.z],
            })
            .collect());
    }
    let at = |frame: &str, t: u64| -> Result<Isometry3<f64>, RecordError> {
        let Some(e) = edges.get(frame) else {
            return Err(ctx.missing_frame(
                topic,
                frame,
                "no transform has it as child frame".into(),
            ));
        };
        if e.stat {
            return Ok(e.values[0].1);
        }
        let k = e.values.partition_point(|(s, _)| *s <= t);
        if k > 0 {
            return Ok(e.values[k - 1].1);
        }
        Err(ctx.missing_frame(
            topic,
            frame,
            format!(
                "no transform {} -> {frame} at or before t = {:.9} s",
                e.parent,
                secs(t)
            ),
        ))
    };
    // The pose of `from` in `common`.
    let to_common = |from: &[String], t: u64| -> Result<Isometry3<f64>, RecordError> {
        let mut p = Isometry3::identity();
        for f in from.iter().take_while(|f| **f != common) {
            p = at(f, t)? * p;
        }
        Ok(p)
    };
    let mut out = Vec::with_capacity(tool.values.len());
    for (t, _) in &tool.values {
        let tool_in = to_common(&up_tool, *t)?;
        let table_in = to_common(&up_table, *t)?;
        let p = table_in.inverse() * tool_in;
        out.push(ToolSample {
            t: *t,
            p: [p.translation.x, p.translation.y, p.translation.z],
        });
    }
    Ok(out)
}

/// The tool's position at `t`: a sample's at its own stamp (the last of equal stamps),
/// else linear between the samples around `t` if they are at most `max_gap` apart.
fn pose_at(poses: &[ToolSample], t: u64, max_gap: f64) -> Option<[f64; 3]> {
    let k = poses.partition_point(|s| s.t <= t);
    if k > 0 && poses[k - 1].t == t {
        return Some(poses[k - 1].p);
    }
    let (a, b) = (poses.get(k.checked_sub(1)?)?, poses.get(k)?);
    let span = secs(b.t - a.t);
    if span > max_gap {
        return None;
    }
    let f = (t - a.t) as f64 / (b.t - a.t) as f64;
    Some(std::array::from_fn(|i| a.p[i] + (b.p[i] - a.p[i]) * f))
}

/// Moves between `true` and `false` on the move topic. A move still open at the end is an
/// error, unless the bag is known to be cut (a lenient read of a damaged file): then it is
/// dropped.
fn moves_from_marks(
    ctx: &Ctx<'_>,
    topic: &str,
    marks: &[(u64, bool, usize)],
    cut: bool,
) -> Result<Vec<(u64, u64)>, RecordError> {
    let mut out = Vec::new();
    let mut open: Option<u64> = None;
    let mut last = 0;
    for &(t, start, index) in marks {
        if t < last {
            return Err(ctx.jump(topic, index, last, t, "the log times run backwards"));
        }
        last = t;
        match (start, open) {
            (true, None) => open = Some(t),
            (false, Some(t0)) => {
                out.push((t0, t));
                open = None;
            }
            (true, Some(t0)) => {
                return Err(ctx.bad(
                    topic,
                    index,
                    format!(
                        "a move starts at t = {:.9} s while the one from t = {:.9} s has not ended",
                        secs(t),
                        secs(t0)
                    ),
                ))
            }
            (false, None) => {
                return Err(ctx.bad(
                    topic,
                    index,
                    format!("a move ends at t = {:.9} s without having started", secs(t)),
                ))
            }
        }
    }
    if let (Some(t0), false) = (open, cut) {
        return Err(RecordError::BagMissingTopic {
            path: ctx.path.to_path_buf(),
            topic: topic.to_string(),
            reason: format!(
                "the bag ends inside the move started at t = {:.9} s (a truncated bag?)",
                secs(t0)
            ),
        });
    }
    Ok(out)
}

/// Moves from the tool's planar motion, with the thresholds of [`BagOptions`].
fn moves_from_motion(poses: &[ToolSample], o: &BagOptions) -> Vec<(u64, u64)> {
    let n = poses.len();
    if n < 2 {
        return Vec::new();
    }
    let step = |i: usize| -> ([f64; 2], f64) {
        let (a, b) = (poses[i - 1], poses[i]);
        let d = [b.p[0] - a.p[0], b.p[1] - a.p[1]];
        let dt = secs(b.t.saturating_sub(a.t));
        let v = if dt > 0.0 {
            d[0].hypot(d[1]) / dt
        } else if d[0] != 0.0 || d[1] != 0.0 {
            f64::INFINITY
        } else {
            0.0
        };
        (d, v)
    };
    let fast: Vec<bool> = (1..n).map(|i| step(i).1 > o.motion_speed).collect();
    let rest_ns = (o.motion_rest * 1e9) as u64;
    let mut out = Vec::new();
    let mut i = 1;
    while i < n {
        if !fast[i - 1] {
            i += 1;
            continue;
        }
        // Steps i..=j are the move's core: fast steps, with slow stretches shorter than the
        // rest time between them.
        let first = i;
        let mut last = i;
        let mut k = i + 1;
        while k < n {
            if fast[k - 1] {
                last = k;
            } else if poses[k].t - poses[last].t >= rest_ns {
                break;
            }
            k += 1;
        }
        let (d, _) = step(first);
        let dir = {
            let e = [
                poses[last].p[0] - poses[first - 1].p[0],
                poses[last].p[1] - poses[first - 1].p[1],
            ];
            let m = e[0].hypot(e[1]);
            if m > 0.0 {
                [e[0] / m, e[1] / m]
            } else {
                let m = d[0].hypot(d[1]).max(f64::MIN_POSITIVE);
                [d[0] / m, d[1] / m]
            }
        };
        let advances = |s: usize| {
            let (d, _) = step(s);
            d[0] * dir[0] + d[1] * dir[1] > 0.0
        };
        // Back over the start's slow steps while the tool advanced, within the rest time.
        let mut start = first - 1;
        while start >= 1
            && !fast[start - 1]
            && advances(start)
            && poses[first - 1].t - poses[start - 1].t <= rest_ns
        {
            start -= 1;
        }
        // On over the deceleration's slow steps while the tool advances.
        let mut end = last;
        while end + 1 < n
            && !fast[end]
            && advances(end + 1)
            && poses[end + 1].t - poses[last].t <= rest_ns
        {
            end += 1;
        }
        let in_plane = poses[start..=end]
            .iter()
            .all(|s| (s.p[2] - o.sweep_height).abs() <= o.z_tolerance);
        if in_plane {
            out.push((poses[start].t, poses[end].t));
        }
        i = end + 1;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(t_ms: u64, x: f64) -> ToolSample {
        ToolSample {
            t: t_ms * 1_000_000,
            p: [x, 0.5, 0.05],
        }
    }

    #[test]
    fn motion_finds_a_move_from_rest_to_rest_exactly() {
        // At rest at x = 0.1, accelerate at 1 m/s² sampled at 1 kHz, cruise at 20 mm/s,
        // decelerate, rest; then a lifted transfer (z = 0.15) that is not a move.
        let mut p = vec![s(0, 0.1), s(50, 0.1), s(100, 0.1)];
        let (mut x, mut v, mut t) = (0.1, 0.0, 100);
        for k in 0..300 {
            let vn: f64 = if k < 20 {
                v + 0.001
            } else if k >= 280 {
                (v - 0.001f64).max(0.0)
            } else {
                v
            };
            x += 0.5 * (v + vn) * 0.001;
            v = vn;
            t += 1;
            p.push(s(t, x));
        }
        let end = *p.last().unwrap();
        for k in 1..10 {
            p.push(s(t + 10 * k, x));
        }
        let mut lifted = s(t + 200, x + 0.2);
        lifted.p[2] = 0.15;
        p.push(lifted);
        let moves = moves_from_motion(&p, &BagOptions::default());
        assert_eq!(moves, vec![(100_000_000, end.t)], "{moves:?}");
        // Interpolation: at a sample's stamp exactly that sample, between two linear.
        assert_eq!(pose_at(&p, 100_000_000, 0.1), Some([0.1, 0.5, 0.05]));
        let mid = pose_at(&p, 25_000_000, 0.1).unwrap();
        assert_eq!(mid[0], 0.1);
        assert_eq!(pose_at(&p, 10_000_000_000, 0.1), None);
    }

    #[test]
    fn options_are_set_by_name() {
        let mut o = BagOptions::default();
        o.apply(&[
            "tool_frame=tool0".into(),
            "moves=motion".into(),
            "max_gap=0.2".into(),
        ])
        .unwrap();
        assert_eq!(
            (o.tool_frame.as_str(), o.moves, o.max_gap),
            ("tool0", MoveSource::Motion, 0.2)
        );
        let e = o.set("moves", "sometimes").unwrap_err().to_string();
        assert!(e.contains("expected auto, topic or motion"), "{e}");
        let e = o.set("max_gap", "-1").unwrap_err().to_string();
        assert!(e.contains("max_gap: must be a positive number"), "{e}");
        let e = o.set("nope", "1").unwrap_err().to_string();
        assert!(e.contains("unknown bag option \"nope\""), "{e}");
    }
}
