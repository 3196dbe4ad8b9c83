//! Writes an episode as it runs: one MCAP file, a chunk per sweep.

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use ddafs_core::task::Event;
use ddafs_core::{ConvexPolygon, Localizer, Point2, Pose2, TaskSpec};
use foxglove::bytes::Bytes;
use foxglove::messages::{
    log, packed_element_field::NumericType, ArrowPrimitive, Color, CubePrimitive, FrameTransform,
    FrameTransforms, Grid, LinePrimitive, Log, PackedElementField, Point3, PointCloud, Pose,
    PoseInFrame, Quaternion, SceneEntity, SceneUpdate, SpherePrimitive, Timestamp,
    TriangleListPrimitive, Vector2, Vector3,
};
use foxglove::{
    Channel, Context, McapCompression, McapWriteOptions, McapWriterHandle, PartialMetadata,
    RawChannel, Schema,
};

use super::topics::*;
use super::RecordError;
use crate::episode::{run_episode_observed, EpisodeRecord, SweepStep};
use crate::scenario::Scenario;

/// Which topics and encodings a recording has.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Profile {
    /// Foxglove's protobuf schemas and ddafs's JSON topics (the default; see the module docs).
    #[default]
    Foxglove,
    /// A rosbag2 MCAP file of standard ROS 2 types in CDR ([`super::Ros2Recorder`]).
    Ros2,
}

impl std::str::FromStr for Profile {
    type Err = RecordError;
    fn from_str(s: &str) -> Result<Self, RecordError> {
        match s {
            "foxglove" => Ok(Profile::Foxglove),
            "ros2" => Ok(Profile::Ros2),
            other => Err(RecordError::InvalidOption {
                name: "profile",
                reason: format!("expected foxglove or ros2, got {other:?}"),
            }),
        }
    }
}

/// How a recording is written.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RecordOptions {
    /// At most this many particles per `/belief/particles` message: above it the cloud is
    /// subsampled by the fixed stride `ceil(N / max_cloud_points)` (particles 0, s, 2s, …),
    /// so that files stay small; the weights are those of the full belief.
    pub max_cloud_points: usize,
    /// The topics and encodings ([`Profile::Foxglove`] by default).
    pub profile: Profile,
}

impl Default for RecordOptions {
    fn default() -> Self {
        Self {
            max_cloud_points: 4000,
            profile: Profile::Foxglove,
        }
    }
}

/// The `/ddafs/setup` message of a recording.
pub(crate) fn setup_msg(
    task: &TaskSpec,
    scenario: &Scenario,
    seed: u64,
    opts: RecordOptions,
) -> SetupMsg {
    SetupMsg {
        format: FORMAT_VERSION,
        task: task.clone(),
        task_toml: task.to_toml_string(),
        shape: scenario
            .shape
            .vertices()
            .iter()
            .map(|v| [v.x, v.y])
            .collect(),
        table: scenario.table.to_array(),
        tip_radius: task.tip_radius,
        seed,
        truth: Some([scenario.pose.x, scenario.pose.y, scenario.pose.yaw]),
        height: Some(scenario.height),
        sensor: Some(scenario.sensor.name().into()),
        max_cloud_points: Some(opts.max_cloud_points),
    }
}

/// Simulated time, seconds, as MCAP nanoseconds.
pub(crate) fn nanos(t: f64) -> u64 {
    if t.is_finite() && t > 0.0 {
        (t * 1e9).round() as u64
    } else {
        0
    }
}

pub(crate) fn stamp(ns: u64) -> Option<Timestamp> {
    Some(Timestamp::new(
        (ns / 1_000_000_000).min(u32::MAX as u64) as u32,
        (ns % 1_000_000_000) as u32,
    ))
}

fn yaw_q(yaw: f64) -> Quaternion {
    Quaternion {
        x: 0.0,
        y: 0.0,
        z: (0.5 * yaw).sin(),
        w: (0.5 * yaw).cos(),
    }
}

fn pose(x: f64, y: f64, z: f64, yaw: f64) -> Option<Pose> {
    Some(Pose {
        position: Some(Vector3 { x, y, z }),
        orientation: Some(yaw_q(yaw)),
    })
}

pub(crate) fn color(r: f64, g: f64, b: f64, a: f64) -> Option<Color> {
    Some(Color { r, g, b, a })
}

fn p3(p: Point2, z: f64) -> Point3 {
    Point3 { x: p.x, y: p.y, z }
}

/// Lines and translucent faces of the polygon extruded to `height`, in the object's frame.
fn prism(
    id: &str,
    frame: &str,
    shape: &ConvexPolygon,
    height: f64,
    c: (f64, f64, f64),
) -> SceneEntity {
    let v = shape.vertices();
    let n = v.len();
    let mut edges = Vec::with_capacity(6 * n);
    let mut tris = Vec::with_capacity(12 * n);
    for i in 0..n {
        let (a, b) = (v[i], v[(i + 1) % n]);
        edges.extend([p3(a, 0.0), p3(b, 0.0), p3(a, height), p3(b, height)]);
        edges.extend([p3(a, 0.0), p3(a, height)]);
        tris.extend([p3(a, 0.0), p3(b, 0.0), p3(b, height)]);
        tris.extend([p3(a, 0.0), p3(b, height), p3(a, height)]);
        if i >= 1 && i + 1 < n {
            tris.extend([p3(v[0], height), p3(a, height), p3(b, height)]);
        }
    }
    SceneEntity {
        frame_id: frame.into(),
        id: id.into(),
        lines: vec![LinePrimitive {
            r#type: foxglove::messages::line_primitive::Type::LineList as i32,
            pose: pose(0.0, 0.0, 0.0, 0.0),
            thickness: 0.003,
            scale_invariant: false,
            points: edges,
            color: color(c.0, c.1, c.2, 1.0),
            ..Default::default()
        }],
        triangles: vec![TriangleListPrimitive {
            pose: pose(0.0, 0.0, 0.0, 0.0),
            points: tris,
            color: color(c.0, c.1, c.2, 0.35),
            ..Default::default()
        }],
        ..Default::default()
    }
}

struct Channels {
    tf: Channel<FrameTransforms>,
    scene: Channel<SceneUpdate>,
    particles: Channel<PointCloud>,
    grid: Channel<Grid>,
    estimate: Channel<PoseInFrame>,
    events: Channel<Log>,
    wrench: Arc<RawChannel>,
    setup: Arc<RawChannel>,
    observation: Arc<RawChannel>,
    estimate_json: Arc<RawChannel>,
    summary: Arc<RawChannel>,
}

/// An MCAP recording in progress: create it before the episode, feed it every
/// [`SweepStep`], then [`Recorder::finish`] it with the episode's record.
///
/// Every sweep ends the current chunk and flushes the file, so that a process killed
/// mid-episode leaves a file whose completed chunks any MCAP reader reads.
pub struct Recorder {
    path: PathBuf,
    // Dropped before `handle`: channels first, then the writer closes.
    ch: Channels,
    handle: Option<McapHandle>,
    _ctx: Arc<Context>,
    opts: RecordOptions,
    shape: ConvexPolygon,
    height: f64,
    tip_radius: f64,
    table: ddafs_core::Bounds,
    truth: Option<Pose2>,
    planned: Vec<Point3>,
    executed: Vec<Point3>,
    contacts: Vec<ArrowPrimitive>,
    contact_points: Vec<SpherePrimitive>,
    t_end: f64,
    last_grid: Option<ddafs_core::GridBelief>,
    error: Option<RecordError>,
}

pub(crate) fn json_channel(
    ctx: &Arc<Context>,
    topic: &str,
    name: &str,
    schema: String,
) -> Result<Arc<RawChannel>, String> {
    ctx.channel_builder(topic)
        .message_encoding("json")
        .schema(Schema::new(name, "jsonschema", schema.into_bytes()))
        .build_raw()
        .map_err(|e| e.to_string())
}

/// The writer of a recording's MCAP file.
pub(crate) type McapHandle = McapWriterHandle<BufWriter<File>>;

/// Opens the MCAP file of a recording at `path` (created or truncated) with ddafs's writer
/// options (zstd chunks, the `ddafs` profile and library); returns it with the context its
/// channels are built on.
pub(crate) fn open_mcap(path: &Path) -> Result<(Arc<Context>, McapHandle), RecordError> {
    let file = File::create(path).map_err(|source| RecordError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let ctx = Context::new();
    let options = McapWriteOptions::new()
        .compression(Some(McapCompression::Zstd))
        .compression_threads(0)
        .profile("ddafs")
        .library(format!("ddafs {}", env!("CARGO_PKG_VERSION")));
    let handle = ctx
        .mcap_writer_with_options(options)
        .create(BufWriter::new(file))
        .map_err(|e| RecordError::Write {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })?;
    Ok((ctx, handle))
}

/// Writes the `ddafs` metadata record: the task's TOML, the seed, `extra` entries and the
/// setup message as JSON.
pub(crate) fn write_setup_metadata<T: serde::Serialize>(
    handle: Option<&McapHandle>,
    path: &Path,
    task_toml: &str,
    seed: u64,
    extra: &[(&str, String)],
    setup: &T,
) -> Result<(), RecordError> {
    let write_err = |reason: String| RecordError::Write {
        path: path.to_path_buf(),
        reason,
    };
    let mut meta = std::collections::BTreeMap::new();
    meta.insert("task_toml".to_string(), task_toml.to_string());
    meta.insert("seed".to_string(), seed.to_string());
    for (k, v) in extra {
        meta.insert(k.to_string(), v.clone());
    }
    meta.insert(
        "setup".to_string(),
        serde_json::to_string(setup).map_err(|e| write_err(e.to_string()))?,
    );
    if let Some(h) = handle {
        h.write_metadata("ddafs", meta)
            .map_err(|e| write_err(e.to_string()))?;
    }
    Ok(())
}

/// Logs `msg` as JSON on `ch` at `ns`. Serialising these plain structs cannot fail; the
/// message is skipped if it somehow does.
pub(crate) fn log_json<T: serde::Serialize>(ch: &RawChannel, msg: &T, ns: u64) {
    if let Ok(bytes) = serde_json::to_vec(msg) {
        ch.log_with_meta(&bytes, at(ns));
    }
}

/// Flushes `handle` (ending the current chunk), keeping the first error in `error`.
pub(crate) fn flush_mcap(
    handle: Option<&McapHandle>,
    path: &Path,
    error: &mut Option<RecordError>,
) {
    if let Some(h) = handle {
        if let Err(e) = h.flush() {
            error.get_or_insert(RecordError::Write {
                path: path.to_path_buf(),
                reason: e.to_string(),
            });
        }
    }
}

impl Recorder {
    /// Starts a recording of `task` in `scenario` with `seed` at `path` (created or
    /// truncated), writing the setup at t = 0.
    pub fn create(
        path: &Path,
        task: &TaskSpec,
        scenario: &Scenario,
        seed: u64,
        opts: RecordOptions,
    ) -> Result<Self, RecordError> {
        if opts.max_cloud_points == 0 {
            return Err(RecordError::InvalidOption {
                name: "max_cloud_points",
                reason: "must be at least 1".into(),
            });
        }
        let write_err = |reason: String| RecordError::Write {
            path: path.to_path_buf(),
            reason,
        };
        let (ctx, handle) = open_mcap(path)?;
        let mk = |t: &str, n: &str, s: String| json_channel(&ctx, t, n, s).map_err(write_err);
        let ch = Channels {
            tf: ctx.channel_builder(TF).build(),
            scene: ctx.channel_builder(SCENE).build(),
            particles: ctx.channel_builder(PARTICLES).build(),
            grid: ctx.channel_builder(GRID).build(),
            estimate: ctx.channel_builder(ESTIMATE).build(),
            events: ctx.channel_builder(EVENTS).build(),
            wrench: mk(WRENCH, "ddafs.Wrench", WRENCH_SCHEMA.into())?,
            setup: mk(SETUP, "ddafs.Setup", SETUP_SCHEMA.into())?,
            observation: mk(OBSERVATION, "ddafs.Observation", observation_schema())?,
            estimate_json: mk(ESTIMATE_JSON, "ddafs.Estimate", ESTIMATE_SCHEMA.into())?,
            summary: mk(SUMMARY, "ddafs.Summary", SUMMARY_SCHEMA.into())?,
        };
        let mut r = Self {
            path: path.to_path_buf(),
            ch,
            handle: Some(handle),
            _ctx: ctx,
            opts,
            shape: scenario.shape.clone(),
            height: scenario.height,
            tip_radius: task.tip_radius,
            table: scenario.table,
            truth: Some(scenario.pose),
            planned: Vec::new(),
            executed: Vec::new(),
            contacts: Vec::new(),
            contact_points: Vec::new(),
            t_end: 0.0,
            last_grid: None,
            error: None,
        };
        let setup = setup_msg(task, scenario, seed, opts);
        r.json(&r.ch.setup, &setup, 0);
        write_setup_metadata(r.handle.as_ref(), path, &setup.task_toml, seed, &[], &setup)?;
        r.ch.tf.log_with_meta(&r.frames(0, None, None), at(0));
        r.ch.scene.log_with_meta(&r.scene(0, None), at(0));
        r.flush();
        if let Some(e) = r.error.take() {
            return Err(e);
        }
        Ok(r)
    }

    fn json<T: serde::Serialize>(&self, ch: &RawChannel, msg: &T, ns: u64) {
        log_json(ch, msg, ns);
    }

    fn flush(&mut self) {
        flush_mcap(self.handle.as_ref(), &self.path, &mut self.error);
    }

    fn frames(&self, ns: u64, tip: Option<Point2>, est: Option<Pose2>) -> FrameTransforms {
        let ft = |parent: &str, child: &str, x: f64, y: f64, z: f64, yaw: f64| FrameTransform {
            timestamp: stamp(ns),
            parent_frame_id: parent.into(),
            child_frame_id: child.into(),
            translation: Some(Vector3 { x, y, z }),
            rotation: Some(yaw_q(yaw)),
        };
        let mut transforms = vec![ft("world", "table", 0.0, 0.0, 0.0, 0.0)];
        if let Some(t) = self.truth {
            transforms.push(ft("table", "object_true", t.x, t.y, 0.0, t.yaw));
        }
        if let Some(p) = tip {
            transforms.push(ft("table", "tip", p.x, p.y, self.tip_radius, 0.0));
        }
        if let Some(e) = est {
            transforms.push(ft("table", "object_estimate", e.x, e.y, 0.0, e.yaw));
        }
        FrameTransforms { transforms }
    }

    fn scene(&self, ns: u64, est_yaw_known: Option<bool>) -> SceneUpdate {
        let t = stamp(ns);
        let b = self.table;
        let c = b.center();
        let mut entities = vec![SceneEntity {
            timestamp: t,
            frame_id: "table".into(),
            id: "table".into(),
            cubes: vec![CubePrimitive {
                pose: pose(c.x, c.y, -0.01, 0.0),
                size: Some(Vector3 {
                    x: b.width(),
                    y: b.height(),
                    z: 0.02,
                }),
                color: color(0.75, 0.72, 0.65, 1.0),
            }],
            ..Default::default()
        }];
        if self.truth.is_some() {
            let mut e = prism(
                "object_true",
                "object_true",
                &self.shape,
                self.height,
                (0.1, 0.6, 0.2),
            );
            e.timestamp = t;
            entities.push(e);
        }
        if let Some(yaw_known) = est_yaw_known {
            let mut e = if yaw_known {
                prism(
                    "object_estimate",
                    "object_estimate",
                    &self.shape,
                    self.height,
                    (0.95, 0.5, 0.1),
                )
            } else {
                SceneEntity {
                    frame_id: "object_estimate".into(),
                    id: "object_estimate".into(),
                    spheres: vec![SpherePrimitive {
                        pose: pose(0.0, 0.0, 0.5 * self.height, 0.0),
                        size: Some(Vector3 {
                            x: 0.03,
                            y: 0.03,
                            z: 0.03,
                        }),
                        color: color(0.95, 0.5, 0.1, 0.9),
                    }],
                    ..Default::default()
                }
            };
            e.timestamp = t;
            entities.push(e);
        }
        let line = |id: &str, pts: &[Point3], th: f64, c: Option<Color>| SceneEntity {
            timestamp: t,
            frame_id: "table".into(),
            id: id.into(),
            lines: vec![LinePrimitive {
                r#type: foxglove::messages::line_primitive::Type::LineList as i32,
                pose: pose(0.0, 0.0, 0.0, 0.0),
                thickness: th,
                scale_invariant: false,
                points: pts.to_vec(),
                color: c,
                ..Default::default()
            }],
            ..Default::default()
        };
        entities.push(line(
            "sweeps_planned",
            &self.planned,
            0.002,
            color(0.3, 0.5, 1.0, 0.6),
        ));
        entities.push(line(
            "sweeps_executed",
            &self.executed,
            2.0 * self.tip_radius,
            color(0.1, 0.1, 0.5, 0.5),
        ));
        entities.push(SceneEntity {
            timestamp: t,
            frame_id: "table".into(),
            id: "contacts".into(),
            arrows: self.contacts.clone(),
            spheres: self.contact_points.clone(),
            ..Default::default()
        });
        SceneUpdate {
            entities,
            ..Default::default()
        }
    }

    /// Records one sweep of the loop: its observation, the estimate, the belief, the scene,
    /// the frames, its events and its wrench samples; then ends the chunk and flushes.
    pub fn on_step(&mut self, step: &SweepStep<'_>) {
        let rec = step.record;
        let t_end = step.t_start + rec.duration_s;
        self.t_end = t_end;
        let ns = nanos(t_end);
        let z = self.tip_radius;
        let sw = |s: &ddafs_core::Sweep| SweepMsg {
            start: [s.start().x, s.start().y],
            end: [s.end().x, s.end().y],
            radius: Some(s.radius()),
        };
        let obs = ObservationMsg {
            index: step.index,
            subtask: Some(rec.subtask),
            planned: Some(sw(&rec.planned)),
            travelled: sw(&rec.executed),
            contact: rec.contact.map(|c| ContactMsg {
                point: [c.point().x, c.point().y],
                normal: c.normal().map(|n| [n.x, n.y]),
            }),
            blocked: rec.blocked,
            t_start: Some(step.t_start),
            duration: Some(rec.duration_s),
        };
        self.json(&self.ch.observation, &obs, ns);
        // Wrench stream of the sweep, with the tip frame at the control rate.
        for w in step.wrenches {
            let wns = nanos(w.t);
            let msg = WrenchMsg {
                t: w.t,
                sweep: w.sweep,
                force: w.force,
                torque: w.torque,
                tip: w.tip,
            };
            self.json(&self.ch.wrench, &msg, wns);
            let f = FrameTransforms {
                transforms: vec![FrameTransform {
                    timestamp: stamp(wns),
                    parent_frame_id: "table".into(),
                    child_frame_id: "tip".into(),
                    translation: Some(Vector3 {
                        x: w.tip[0],
                        y: w.tip[1],
                        z: w.tip[2],
                    }),
                    rotation: Some(yaw_q(0.0)),
                }],
            };
            self.ch.tf.log_with_meta(&f, at(wns));
        }
        self.planned
            .extend([p3(rec.planned.start(), z), p3(rec.planned.end(), z)]);
        self.executed
            .extend([p3(rec.executed.start(), z), p3(rec.executed.end(), z)]);
        if let Some(c) = rec.contact {
            let p = c.point();
            self.contact_points.push(SpherePrimitive {
                pose: pose(p.x, p.y, z, 0.0),
                size: Some(Vector3 {
                    x: 0.008,
                    y: 0.008,
                    z: 0.008,
                }),
                color: color(0.9, 0.1, 0.1, 1.0),
            });
            if let Some(n) = c.normal() {
                self.contacts.push(ArrowPrimitive {
                    pose: pose(p.x, p.y, z, n.y.atan2(n.x)),
                    shaft_length: 0.04,
                    shaft_diameter: 0.003,
                    head_length: 0.012,
                    head_diameter: 0.008,
                    color: color(0.9, 0.1, 0.1, 1.0),
                });
            }
        }
        let loc: &Localizer = step.localizer;
        let est = loc.estimate();
        let c = est.covariance;
        let em = EstimateMsg {
            sweeps: step.index + 1,
            subtask: est.subtask,
            x: est.x,
            y: est.y,
            yaw: est.yaw,
            covariance: [
                c[(0, 0)],
                c[(0, 1)],
                c[(0, 2)],
                c[(1, 0)],
                c[(1, 1)],
                c[(1, 2)],
                c[(2, 0)],
                c[(2, 1)],
                c[(2, 2)],
            ],
        };
        self.json(&self.ch.estimate_json, &em, ns);
        self.ch.estimate.log_with_meta(
            &PoseInFrame {
                timestamp: stamp(ns),
                frame_id: "table".into(),
                pose: pose(est.x, est.y, 0.0, est.yaw.unwrap_or(0.0)),
            },
            at(ns),
        );
        self.ch.tf.log_with_meta(
            &self.frames(ns, Some(rec.executed.end()), Some(est.pose())),
            at(ns),
        );
        self.ch
            .scene
            .log_with_meta(&self.scene(ns, Some(est.yaw.is_some())), at(ns));
        if let Some(g) = loc.grid() {
            self.ch.grid.log_with_meta(&grid_msg(g, ns), at(ns));
            self.last_grid = Some(g.clone());
        } else if let Some(mut g) = self.last_grid.take() {
            // S1 just handed over to S2 on this sweep's contact: record the grid posterior
            // it handed over (the previous grid updated with this sweep, as S1 did).
            if rec.subtask == 0
                && !rec.blocked
                && g.update(&rec.executed, rec.contact.as_ref()).is_ok()
            {
                self.ch.grid.log_with_meta(&grid_msg(&g, ns), at(ns));
            }
        }
        if let Some(p) = loc.particles() {
            self.ch
                .particles
                .log_with_meta(&cloud_msg(p, ns, self.opts.max_cloud_points), at(ns));
        }
        for e in step.events {
            let t = if e.sweep == 0 { 0 } else { ns };
            self.ch.events.log_with_meta(&log_msg(e, t), at(t));
        }
        self.flush();
    }

    /// Writes the summary and the events not yet written (an estimator that was lost), and
    /// closes the file. Returns the first write error met on the way.
    pub fn finish(mut self, rec: &EpisodeRecord) -> Result<(), RecordError> {
        let ns = nanos(self.t_end);
        if let Some(why) = &rec.lost {
            let e = Event {
                sweep: rec.sweeps.len(),
                kind: rec.lost_kind,
                message: format!("estimator lost: {why}"),
            };
            let mut m = log_msg(&e, ns);
            m.level = log::Level::Warning as i32;
            self.ch.events.log_with_meta(&m, at(ns));
        }
        let c = rec.estimate.covariance;
        let summary = SummaryMsg {
            sweeps: rec.sweeps.len(),
            estimate: EstimateMsg {
                sweeps: rec.sweeps.len(),
                subtask: rec.estimate.subtask,
                x: rec.estimate.x,
                y: rec.estimate.y,
                yaw: rec.estimate.yaw,
                covariance: std::array::from_fn(|i| c[(i / 3, i % 3)]),
            },
            error_translation: rec.error_translation,
            error_yaw: rec.error_yaw,
            success: rec.success,
            found: rec.found,
            lost: rec.lost.clone(),
            events: rec.events.len(),
            wrenches: rec.wrenches.len(),
        };
        self.json(&self.ch.summary, &summary, ns);
        self.flush();
        if let Some(e) = self.error.take() {
            return Err(e);
        }
        let path = self.path.clone();
        let handle = self.handle.take();
        drop(self);
        if let Some(h) = handle {
            h.close().map_err(|e| RecordError::Write {
                path,
                reason: e.to_string(),
            })?;
        }
        Ok(())
    }
}

pub(crate) fn at(ns: u64) -> PartialMetadata {
    PartialMetadata { log_time: Some(ns) }
}

pub(crate) fn log_msg(e: &Event, ns: u64) -> Log {
    Log {
        timestamp: stamp(ns),
        level: log::Level::Info as i32,
        message: e.message.clone(),
        name: "ddafs".into(),
        file: String::new(),
        line: 0,
    }
}

pub(crate) fn field(name: &str, offset: u32) -> PackedElementField {
    PackedElementField {
        name: name.into(),
        offset,
        r#type: NumericType::Float32 as i32,
    }
}

pub(crate) fn grid_msg(g: &ddafs_core::GridBelief, ns: u64) -> Grid {
    let (dx, dy) = g.cell_size();
    let b = g.bounds();
    let mut data = Vec::with_capacity(4 * g.len());
    for p in g.probabilities() {
        data.extend_from_slice(&(p as f32).to_le_bytes());
    }
    Grid {
        timestamp: stamp(ns),
        frame_id: "table".into(),
        pose: pose(b.x_min(), b.y_min(), 0.0, 0.0),
        column_count: g.nx() as u32,
        cell_size: Some(Vector2 { x: dx, y: dy }),
        row_stride: 4 * g.nx() as u32,
        cell_stride: 4,
        fields: vec![field("probability", 0)],
        data: Bytes::from(data),
    }
}

fn cloud_msg(p: &ddafs_core::ParticleBelief, ns: u64, max_points: usize) -> PointCloud {
    let n = p.len();
    let stride = n.div_ceil(max_points).max(1);
    let w = p.weights();
    let (xs, ys, yaws) = (p.xs(), p.ys(), p.yaws());
    let mut data = Vec::with_capacity(20 * n.div_ceil(stride));
    for i in (0..n).step_by(stride) {
        for v in [xs[i], ys[i], 0.0, yaws[i], w[i]] {
            data.extend_from_slice(&(v as f32).to_le_bytes());
        }
    }
    PointCloud {
        timestamp: stamp(ns),
        frame_id: "table".into(),
        pose: pose(0.0, 0.0, 0.0, 0.0),
        point_stride: 20,
        fields: vec![
            field("x", 0),
            field("y", 4),
            field("z", 8),
            field("yaw", 12),
            field("weight", 16),
        ],
        data: Bytes::from(data),
    }
}

/// Runs one episode as [`crate::run_episode`] does and records it at `path`, in
/// `opts.profile`'s format.
pub fn record_episode(
    task: &TaskSpec,
    scenario: &Scenario,
    seed: u64,
    path: &Path,
    opts: RecordOptions,
) -> Result<EpisodeRecord, RecordError> {
    record_episode_with(task, scenario, seed, path, opts, &mut |_| {})
}

/// As [`record_episode`], also calling `on_step` after each sweep has been written.
pub fn record_episode_with(
    task: &TaskSpec,
    scenario: &Scenario,
    seed: u64,
    path: &Path,
    opts: RecordOptions,
    on_step: &mut dyn FnMut(&SweepStep<'_>),
) -> Result<EpisodeRecord, RecordError> {
    // Check the inputs before creating a file.
    scenario.validate().map_err(RecordError::Episode)?;
    task.validate().map_err(RecordError::Episode)?;
    task.validate_for(&scenario.shape)
        .map_err(RecordError::Episode)?;
    if (task.tip_radius - scenario.tip_radius).abs() > 1e-12 {
        return Err(RecordError::Episode(
            ddafs_core::DdafsError::RadiusMismatch {
                sweep: scenario.tip_radius,
                belief: task.tip_radius,
            },
        ));
    }
    if opts.profile == Profile::Ros2 {
        let mut rec = super::Ros2Recorder::create(path, task, scenario, seed, opts)?;
        let record = run_episode_observed(task, scenario, seed, &mut |step| {
            rec.on_step(step);
            on_step(step);
        })
        .map_err(RecordError::Episode)?;
        rec.finish(&record)?;
        return Ok(record);
    }
    let mut rec = Recorder::create(path, task, scenario, seed, opts)?;
    let record = run_episode_observed(task, scenario, seed, &mut |step| {
        rec.on_step(step);
        on_step(step);
    })
    .map_err(RecordError::Episode)?;
    rec.finish(&record)?;
    Ok(record)
}
