//! rosbag2 out: an episode as a rosbag2 MCAP file (profile `ros2`, schemas `ros2msg`,
//! messages CDR) of standard ROS 2 types, for ROS 2 tools (`ros2 bag`, RViz, rosbags).
//!
//! | topic | type | content |
//! |---|---|---|
//! | `/tf_static` | `tf2_msgs/msg/TFMessage` | `world→table`, once |
//! | `/tf` | `tf2_msgs/msg/TFMessage` | `table→tip` at each sweep's start and each wrench sample, `table→object_true` and `table→object_estimate` after each sweep |
//! | `/wrench` | `geometry_msgs/msg/WrenchStamped` | the FT stream (frame `ft_sensor`), when the sensor has one |
//! | `/scene` | `visualization_msgs/msg/MarkerArray` | table, true object, estimate, planned and executed sweeps, contacts and normals |
//! | `/estimate` | `geometry_msgs/msg/PoseWithCovarianceStamped` | the estimate after each sweep, its (x, y, yaw) covariance in the x, y and rotation-about-z entries |
//! | `/belief/particles` | `sensor_msgs/msg/PointCloud2` | S2's particles, float32 `x y z yaw weight` |
//! | `/ddafs/guarded_move` | `std_msgs/msg/Bool` | `true` at each sweep's start, `false` at its end |
//! | `/ddafs/setup`, `/ddafs/summary` | `std_msgs/msg/String` | the setup and summary JSON of ddafs's own profile |
//!
//! Times: sweep `k` starts at the sum of the durations of sweeps `0..k` plus `k` times
//! [`ROS2_TRANSFER_S`]: the transfers between sweeps, which the simulation does not
//! simulate, are written as a lift of [`ROS2_LIFT_M`], a move and a descent, so that TF has
//! one pose per stamp (tf2 drops repeated stamps) and the bag's guarded moves can be found
//! from the tool's motion as well as from `/ddafs/guarded_move`.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use ddafs_core::{ConvexPolygon, Localizer, Point2, Pose2, TaskSpec};
use mcap::records::MessageHeader;

use super::ros_msgs::{
    marker, schema_text, BoolMsg, ColorRgba, Header, Marker, MarkerArray, PointCloud2, PointField,
    Pose, PoseWithCovarianceStamped, Quaternion, RosMessage, StringMsg, TfMessage,
    TransformStamped, Vector3, WrenchStamped,
};
use super::rosbag::{BAG_SETUP, BAG_SUMMARY, TF_STATIC};
use super::topics::{EstimateMsg, SummaryMsg};
use super::writer::{nanos, setup_msg, RecordOptions};
use super::RecordError;
use crate::episode::{EpisodeRecord, SweepStep};
use crate::scenario::{Scenario, SensorKind};

/// Time the `ros2` profile gives each transfer between two sweeps, seconds.
pub const ROS2_TRANSFER_S: f64 = 0.5;
/// Height the `ros2` profile lifts the tool by for a transfer, metres.
pub const ROS2_LIFT_M: f64 = 0.1;

/// Topics of the `ros2` profile.
pub mod ros2_topics {
    /// `tf2_msgs/msg/TFMessage`.
    pub const TF: &str = "/tf";
    /// `geometry_msgs/msg/WrenchStamped`.
    pub const WRENCH: &str = "/wrench";
    /// `visualization_msgs/msg/MarkerArray`.
    pub const SCENE: &str = "/scene";
    /// `geometry_msgs/msg/PoseWithCovarianceStamped`.
    pub const ESTIMATE: &str = "/estimate";
    /// `sensor_msgs/msg/PointCloud2`.
    pub const PARTICLES: &str = "/belief/particles";
    /// `std_msgs/msg/Bool`.
    pub const GUARDED_MOVE: &str = "/ddafs/guarded_move";
}

struct Chan {
    id: u16,
    seq: u32,
}

/// A `ros2` profile recording in progress (see the module docs); fed as
/// [`super::Recorder`] is.
pub struct Ros2Recorder {
    path: PathBuf,
    w: Option<mcap::Writer<BufWriter<File>>>,
    ch: BTreeMap<&'static str, Chan>,
    opts: RecordOptions,
    shape: ConvexPolygon,
    height: f64,
    tip_radius: f64,
    tip_z: f64,
    table: ddafs_core::Bounds,
    truth: Option<Pose2>,
    planned: Vec<Vector3>,
    executed: Vec<Vector3>,
    contacts: Vec<Vector3>,
    normals: Vec<(Vector3, Vector3)>,
    last_end: Option<(u64, Point2)>,
    t_end: u64,
    error: Option<RecordError>,
}

fn tf(ns: u64, parent: &str, child: &str, x: f64, y: f64, z: f64, yaw: f64) -> TransformStamped {
    TransformStamped {
        header: Header::new(ns, parent),
        child_frame_id: child.into(),
        translation: Vector3::new(x, y, z),
        rotation: Quaternion::yaw(yaw),
    }
}

impl Ros2Recorder {
    /// Starts a recording at `path` (created or truncated), writing the setup and the
    /// static transform at t = 0.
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
        let file = File::create(path).map_err(|source| RecordError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let mut w = mcap::WriteOptions::new()
            .profile("ros2")
            .library(format!("ddafs {}", env!("CARGO_PKG_VERSION")))
            .compression(Some(mcap::Compression::Zstd))
            .compression_threads(0)
            .create(BufWriter::new(file))
            .map_err(|e| write_err(e.to_string()))?;
        let mut ch = BTreeMap::new();
        let topics: [(&'static str, &str); 9] = [
            (TF_STATIC, TfMessage::TYPE),
            (ros2_topics::TF, TfMessage::TYPE),
            (ros2_topics::WRENCH, WrenchStamped::TYPE),
            (ros2_topics::SCENE, MarkerArray::TYPE),
            (ros2_topics::ESTIMATE, PoseWithCovarianceStamped::TYPE),
            (ros2_topics::PARTICLES, PointCloud2::TYPE),
            (ros2_topics::GUARDED_MOVE, BoolMsg::TYPE),
            (BAG_SETUP, StringMsg::TYPE),
            (BAG_SUMMARY, StringMsg::TYPE),
        ];
        let mut schemas = BTreeMap::new();
        for (topic, ty) in topics {
            let sid = match schemas.get(ty) {
                Some(&id) => id,
                None => {
                    let text = schema_text(ty)
                        .ok_or_else(|| write_err(format!("no definition of {ty}")))?;
                    let id = w
                        .add_schema(ty, "ros2msg", text.as_bytes())
                        .map_err(|e| write_err(e.to_string()))?;
                    schemas.insert(ty, id);
                    id
                }
            };
            let id = w
                .add_channel(sid, topic, "cdr", &BTreeMap::new())
                .map_err(|e| write_err(e.to_string()))?;
            ch.insert(topic, Chan { id, seq: 0 });
        }
        let tip_z = match scenario.sensor {
            SensorKind::Arm(cfg) => cfg.tip_height,
            SensorKind::Ideal(_) => task.tip_radius,
        };
        let mut r = Self {
            path: path.to_path_buf(),
            w: Some(w),
            ch,
            opts,
            shape: scenario.shape.clone(),
            height: scenario.height,
            tip_radius: task.tip_radius,
            tip_z,
            table: scenario.table,
            truth: Some(scenario.pose),
            planned: Vec::new(),
            executed: Vec::new(),
            contacts: Vec::new(),
            normals: Vec::new(),
            last_end: None,
            t_end: 0,
            error: None,
        };
        let setup = setup_msg(task, scenario, seed, opts);
        let json = serde_json::to_string(&setup).map_err(|e| write_err(e.to_string()))?;
        r.put(BAG_SETUP, 0, &StringMsg { data: json });
        r.put(
            TF_STATIC,
            0,
            &TfMessage {
                transforms: vec![tf(0, "world", "table", 0.0, 0.0, 0.0, 0.0)],
            },
        );
        r.put(ros2_topics::SCENE, 0, &r.scene(0, None));
        r.flush();
        if let Some(e) = r.error.take() {
            return Err(e);
        }
        Ok(r)
    }

    fn put<M: RosMessage>(&mut self, topic: &'static str, ns: u64, m: &M) {
        let (Some(w), Some(c)) = (self.w.as_mut(), self.ch.get_mut(topic)) else {
            return;
        };
        c.seq += 1;
        let header = MessageHeader {
            channel_id: c.id,
            sequence: c.seq,
            log_time: ns,
            publish_time: ns,
        };
        if let Err(e) = w.write_to_known_channel(&header, &m.encode()) {
            self.error.get_or_insert(RecordError::Write {
                path: self.path.clone(),
                reason: e.to_string(),
            });
        }
    }

    fn flush(&mut self) {
        if let Some(w) = self.w.as_mut() {
            if let Err(e) = w.flush() {
                self.error.get_or_insert(RecordError::Write {
                    path: self.path.clone(),
                    reason: e.to_string(),
                });
            }
        }
    }

    fn tip(&mut self, ns: u64, x: f64, y: f64, z: f64) {
        self.put(
            ros2_topics::TF,
            ns,
            &TfMessage {
                transforms: vec![tf(ns, "table", "tip", x, y, z, 0.0)],
            },
        );
    }

    /// The polygon extruded to the object's height, as a line list in `frame`.
    fn prism(&self, ns: u64, name: &str, frame: &str, c: ColorRgba) -> Marker {
        let v = self.shape.vertices();
        let n = v.len();
        let h = self.height;
        let mut points = Vec::with_capacity(6 * n);
        for i in 0..n {
            let (a, b) = (v[i], v[(i + 1) % n]);
            points.extend([
                Vector3::new(a.x, a.y, 0.0),
                Vector3::new(b.x, b.y, 0.0),
                Vector3::new(a.x, a.y, h),
                Vector3::new(b.x, b.y, h),
                Vector3::new(a.x, a.y, 0.0),
                Vector3::new(a.x, a.y, h),
            ]);
        }
        Marker {
            header: Header::new(ns, frame),
            ns: name.into(),
            kind: marker::LINE_LIST,
            pose: Pose::planar(0.0, 0.0, 0.0, 0.0),
            scale: Vector3::new(0.003, 0.0, 0.0),
            color: c,
            points,
            ..Default::default()
        }
    }

    fn scene(&self, ns: u64, est_yaw_known: Option<bool>) -> MarkerArray {
        let b = self.table;
        let c = b.center();
        let mut markers = vec![
            Marker {
                header: Header::new(ns, "table"),
                action: marker::DELETEALL,
                ..Default::default()
            },
            Marker {
                header: Header::new(ns, "table"),
                ns: "table".into(),
                kind: marker::CUBE,
                pose: Pose::planar(c.x, c.y, -0.01, 0.0),
                scale: Vector3::new(b.width(), b.height(), 0.02),
                color: ColorRgba::new(0.75, 0.72, 0.65, 1.0),
                ..Default::default()
            },
        ];
        if self.truth.is_some() {
            markers.push(self.prism(
                ns,
                "object_true",
                "object_true",
                ColorRgba::new(0.1, 0.6, 0.2, 1.0),
            ));
        }
        match est_yaw_known {
            Some(true) => markers.push(self.prism(
                ns,
                "estimate",
                "object_estimate",
                ColorRgba::new(0.95, 0.5, 0.1, 1.0),
            )),
            Some(false) => markers.push(Marker {
                header: Header::new(ns, "object_estimate"),
                ns: "estimate".into(),
                kind: marker::SPHERE,
                pose: Pose::planar(0.0, 0.0, 0.5 * self.height, 0.0),
                scale: Vector3::new(0.03, 0.03, 0.03),
                color: ColorRgba::new(0.95, 0.5, 0.1, 0.9),
                ..Default::default()
            }),
            None => {}
        }
        let lines = |name: &str, pts: &[Vector3], width: f64, c: ColorRgba| Marker {
            header: Header::new(ns, "table"),
            ns: name.into(),
            kind: marker::LINE_LIST,
            pose: Pose::planar(0.0, 0.0, 0.0, 0.0),
            scale: Vector3::new(width, 0.0, 0.0),
            color: c,
            points: pts.to_vec(),
            ..Default::default()
        };
        markers.push(lines(
            "sweeps_planned",
            &self.planned,
            0.002,
            ColorRgba::new(0.3, 0.5, 1.0, 0.6),
        ));
        markers.push(lines(
            "sweeps_executed",
            &self.executed,
            2.0 * self.tip_radius,
            ColorRgba::new(0.1, 0.1, 0.5, 0.5),
        ));
        let red = ColorRgba::new(0.9, 0.1, 0.1, 1.0);
        markers.push(Marker {
            header: Header::new(ns, "table"),
            ns: "contacts".into(),
            kind: marker::SPHERE_LIST,
            pose: Pose::planar(0.0, 0.0, 0.0, 0.0),
            scale: Vector3::new(0.008, 0.008, 0.008),
            color: red,
            points: self.contacts.clone(),
            ..Default::default()
        });
        for (i, (p, q)) in self.normals.iter().enumerate() {
            markers.push(Marker {
                header: Header::new(ns, "table"),
                ns: "normals".into(),
                id: i as i32,
                kind: marker::ARROW,
                pose: Pose::planar(0.0, 0.0, 0.0, 0.0),
                scale: Vector3::new(0.003, 0.008, 0.012),
                color: red,
                points: vec![*p, *q],
                ..Default::default()
            });
        }
        MarkerArray { markers }
    }

    /// Records one sweep: the transfer to it, its start, its wrench samples with the tool
    /// frame, its end, the estimate, the scene and the particles; then ends the chunk.
    pub fn on_step(&mut self, step: &SweepStep<'_>) {
        let rec = step.record;
        let offset = step.index as f64 * ROS2_TRANSFER_S;
        let t0 = nanos(step.t_start + offset);
        let t1 = nanos(step.t_start + rec.duration_s + offset);
        self.t_end = t1;
        let z = self.tip_z;
        let (s, e) = (rec.executed.start(), rec.executed.end());
        // The transfer from the last sweep's end: lift, move, descend.
        if let Some((t_prev, p)) = self.last_end {
            let lift = nanos(0.2 * ROS2_TRANSFER_S);
            if t0 > t_prev + 2 * lift {
                self.tip(t_prev + lift, p.x, p.y, z + ROS2_LIFT_M);
                self.tip(t0 - lift, s.x, s.y, z + ROS2_LIFT_M);
            }
        }
        self.put(ros2_topics::GUARDED_MOVE, t0, &BoolMsg { data: true });
        self.tip(t0, s.x, s.y, z);
        for w in step.wrenches {
            let ns = nanos(w.t + offset);
            self.put(
                ros2_topics::WRENCH,
                ns,
                &WrenchStamped {
                    header: Header::new(ns, "ft_sensor"),
                    force: Vector3::new(w.force[0], w.force[1], w.force[2]),
                    torque: Vector3::new(w.torque[0], w.torque[1], w.torque[2]),
                },
            );
            if ns > t0 {
                self.tip(ns, w.tip[0], w.tip[1], w.tip[2]);
            }
        }
        if step.wrenches.is_empty() && t1 > t0 {
            self.tip(t1, e.x, e.y, z);
        }
        self.put(ros2_topics::GUARDED_MOVE, t1, &BoolMsg { data: false });
        self.last_end = Some((t1, e));
        let zl = self.tip_radius;
        self.planned.extend([
            Vector3::new(rec.planned.start().x, rec.planned.start().y, zl),
            Vector3::new(rec.planned.end().x, rec.planned.end().y, zl),
        ]);
        self.executed
            .extend([Vector3::new(s.x, s.y, zl), Vector3::new(e.x, e.y, zl)]);
        if let Some(c) = rec.contact {
            let p = c.point();
            self.contacts.push(Vector3::new(p.x, p.y, zl));
            if let Some(n) = c.normal() {
                self.normals.push((
                    Vector3::new(p.x, p.y, zl),
                    Vector3::new(p.x + 0.04 * n.x, p.y + 0.04 * n.y, zl),
                ));
            }
        }
        let loc: &Localizer = step.localizer;
        let est = loc.estimate();
        let c = est.covariance;
        let mut cov = [0.0; 36];
        // (x, y, yaw) into the (x, y, z, rot x, rot y, rot z) covariance.
        let idx = [0usize, 1, 5];
        for (i, &a) in idx.iter().enumerate() {
            for (j, &b) in idx.iter().enumerate() {
                cov[6 * a + b] = c[(i, j)];
            }
        }
        self.put(
            ros2_topics::ESTIMATE,
            t1,
            &PoseWithCovarianceStamped {
                header: Header::new(t1, "table"),
                pose: Pose::planar(est.x, est.y, 0.0, est.yaw.unwrap_or(0.0)),
                covariance: cov,
            },
        );
        let mut transforms = Vec::new();
        if let Some(t) = self.truth {
            transforms.push(tf(t1, "table", "object_true", t.x, t.y, 0.0, t.yaw));
        }
        transforms.push(tf(
            t1,
            "table",
            "object_estimate",
            est.x,
            est.y,
            0.0,
            est.yaw.unwrap_or(0.0),
        ));
        self.put(ros2_topics::TF, t1, &TfMessage { transforms });
        let scene = self.scene(t1, Some(est.yaw.is_some()));
        self.put(ros2_topics::SCENE, t1, &scene);
        if let Some(p) = loc.particles() {
            let cloud = cloud_msg(p, t1, self.opts.max_cloud_points);
            self.put(ros2_topics::PARTICLES, t1, &cloud);
        }
        self.flush();
    }

    /// Writes the summary and closes the file; returns the first write error met.
    pub fn finish(mut self, rec: &EpisodeRecord) -> Result<(), RecordError> {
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
        let json = serde_json::to_string(&summary).map_err(|e| RecordError::Write {
            path: self.path.clone(),
            reason: e.to_string(),
        })?;
        let t = self.t_end;
        self.put(BAG_SUMMARY, t, &StringMsg { data: json });
        if let Some(e) = self.error.take() {
            return Err(e);
        }
        if let Some(mut w) = self.w.take() {
            w.finish().map_err(|e| RecordError::Write {
                path: self.path.clone(),
                reason: e.to_string(),
            })?;
        }
        Ok(())
    }
}

fn cloud_msg(p: &ddafs_core::ParticleBelief, ns: u64, max_points: usize) -> PointCloud2 {
    let n = p.len();
    let stride = n.div_ceil(max_points).max(1);
    let w = p.weights();
    let (xs, ys, yaws) = (p.xs(), p.ys(), p.yaws());
    let count = n.div_ceil(stride);
    let mut data = Vec::with_capacity(20 * count);
    for i in (0..n).step_by(stride) {
        for v in [xs[i], ys[i], 0.0, yaws[i], w[i]] {
            data.extend_from_slice(&(v as f32).to_le_bytes());
        }
    }
    let field = |name: &str, offset: u32| PointField {
        name: name.into(),
        offset,
        datatype: 7,
        count: 1,
    };
    PointCloud2 {
        header: Header::new(ns, "table"),
        height: 1,
        width: count as u32,
        fields: vec![
            field("x", 0),
            field("y", 4),
            field("z", 8),
            field("yaw", 12),
            field("weight", 16),
        ],
        is_bigendian: false,
        point_step: 20,
        row_step: 20 * count as u32,
        data,
        is_dense: true,
    }
}
