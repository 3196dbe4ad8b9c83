//! Writes a 6-DOF episode as it runs: one MCAP file, a chunk per sweep, in the planar
//! recording's style ([`super::Recorder`]): Foxglove's protobuf schemas and ddafs's JSON
//! topics, the JSON ones 3-D ([`super::topics3`]).

use std::path::{Path, PathBuf};
use std::sync::Arc;

use ddafs_core::geometry::pose3::Pose3;
use ddafs_core::geometry::Mesh;
use ddafs_core::task::{Event, Localizer3};
use ddafs_core::{Contact, GridBelief, Point2, Sweep, TaskSpec, Vector2};
use foxglove::bytes::Bytes;
use foxglove::messages::{
    log, ArrowPrimitive, Color, CubePrimitive, FrameTransform, FrameTransforms, Grid,
    LinePrimitive, Log, Point3, PointCloud, Pose, PoseInFrame, Quaternion, SceneEntity,
    SceneUpdate, SpherePrimitive, TriangleListPrimitive, Vector3,
};
use foxglove::{Channel, Context, RawChannel};
use nalgebra::{UnitQuaternion, Vector3 as NVector3};

use super::topics::*;
use super::topics3::*;
use super::writer::{
    at, color, field, flush_mcap, grid_msg, json_channel, log_json, log_msg, nanos, open_mcap,
    stamp, write_setup_metadata, McapHandle, Profile, RecordOptions,
};
use super::RecordError;
use crate::episode3::{run_episode3_full, Episode3Record, Scenario3, Step3};
use crate::ideal3::World3;

/// The `/ddafs/setup` message of a 6-DOF recording.
pub(crate) fn setup3_msg(
    task: &TaskSpec,
    scenario: &Scenario3,
    seed: u64,
    opts: RecordOptions,
) -> Setup3Msg {
    let m = &scenario.mesh;
    Setup3Msg {
        format: FORMAT_VERSION,
        dofs: DOFS_6,
        task: task.clone(),
        task_toml: task.to_toml_string(),
        mesh: MeshMsg {
            vertices: m.vertices().iter().map(|v| [v.x, v.y, v.z]).collect(),
            triangles: m.triangles().to_vec(),
        },
        footprint: m
            .footprint()
            .vertices()
            .iter()
            .map(|v| [v.x, v.y])
            .collect(),
        table: scenario.table.to_array(),
        tip_radius: task.tip_radius,
        seed,
        truth: Some(scenario.pose.to_array()),
        sensor: Some(scenario.sensor.name().into()),
        max_cloud_points: Some(opts.max_cloud_points),
    }
}

/// The rotation of roll, pitch, yaw about the fixed x, y, z axes (REP 103: R = Rz·Ry·Rx),
/// as [`Pose3`] defines it.
fn rpy_q(roll: f64, pitch: f64, yaw: f64) -> Quaternion {
    let q = UnitQuaternion::from_euler_angles(roll, pitch, yaw);
    Quaternion {
        x: q.i,
        y: q.j,
        z: q.k,
        w: q.w,
    }
}

fn identity_q() -> Quaternion {
    Quaternion {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        w: 1.0,
    }
}

fn pose_q(x: f64, y: f64, z: f64, q: Quaternion) -> Option<Pose> {
    Some(Pose {
        position: Some(Vector3 { x, y, z }),
        orientation: Some(q),
    })
}

fn pose6(p: &Pose3) -> Option<Pose> {
    pose_q(p.x, p.y, p.z, rpy_q(p.roll, p.pitch, p.yaw))
}

/// The rotation taking +x (a Foxglove arrow's axis) to `n`.
fn arrow_q(n: [f64; 3]) -> Quaternion {
    let to = NVector3::new(n[0], n[1], n[2]);
    let q = UnitQuaternion::rotation_between(&NVector3::x(), &to).unwrap_or_else(|| {
        // Opposite to +x: half a turn about z.
        UnitQuaternion::from_axis_angle(&NVector3::z_axis(), std::f64::consts::PI)
    });
    Quaternion {
        x: q.i,
        y: q.j,
        z: q.k,
        w: q.w,
    }
}

fn pt(p: &ddafs_core::geometry::Point3) -> Point3 {
    Point3 {
        x: p.x,
        y: p.y,
        z: p.z,
    }
}

/// The mesh as a triangle list in its own frame: three points per triangle.
fn mesh_points(mesh: &Mesh) -> Vec<Point3> {
    let v = mesh.vertices();
    mesh.triangles()
        .iter()
        .flat_map(|t| t.iter().map(|&i| pt(&v[i as usize])))
        .collect()
}

struct Channels3 {
    tf: Channel<FrameTransforms>,
    scene: Channel<SceneUpdate>,
    particles: Channel<PointCloud>,
    grid: Channel<Grid>,
    estimate: Channel<PoseInFrame>,
    events: Channel<Log>,
    setup: Arc<RawChannel>,
    observation: Arc<RawChannel>,
    estimate_json: Arc<RawChannel>,
    summary: Arc<RawChannel>,
}

/// An MCAP recording of a 6-DOF episode in progress: create it before the episode, feed
/// it every [`Step3`], then the estimator at the end ([`Recorder3::on_end`]), then
/// [`Recorder3::finish`] it with the episode's record.
///
/// Every sweep ends the current chunk and flushes the file, so that a process killed
/// mid-episode leaves a file whose completed chunks any MCAP reader reads.
pub struct Recorder3 {
    path: PathBuf,
    // Dropped before `handle`: channels first, then the writer closes.
    ch: Channels3,
    handle: Option<McapHandle>,
    _ctx: Arc<Context>,
    opts: RecordOptions,
    world: World3,
    mesh_points: Vec<Point3>,
    tip_radius: f64,
    planned: Vec<Point3>,
    executed: Vec<Point3>,
    contacts: Vec<ArrowPrimitive>,
    contact_points: Vec<SpherePrimitive>,
    t_end: f64,
    last_grid: Option<GridBelief>,
    /// Events written so far: the planar Localizer's and the task's own.
    seen_events: (usize, usize, usize),
    last_estimate: Option<Estimate3Msg>,
    final_estimate: Option<Estimate3Msg>,
    error: Option<RecordError>,
}

impl Recorder3 {
    /// Starts a recording of the 6-DOF `task` in `scenario` with `seed` at `path` (created
    /// or truncated), writing the setup, the scene and the frames at t = 0. Only
    /// [`Profile::Foxglove`] is supported.
    pub fn create(
        path: &Path,
        task: &TaskSpec,
        scenario: &Scenario3,
        seed: u64,
        opts: RecordOptions,
    ) -> Result<Self, RecordError> {
        if opts.max_cloud_points == 0 {
            return Err(RecordError::InvalidOption {
                name: "max_cloud_points",
                reason: "must be at least 1".into(),
            });
        }
        if opts.profile != Profile::Foxglove {
            return Err(ros2_unsupported());
        }
        placed_table_unsupported(scenario)?;
        let world = scenario.world().map_err(RecordError::Episode)?;
        let write_err = |reason: String| RecordError::Write {
            path: path.to_path_buf(),
            reason,
        };
        let (ctx, handle) = open_mcap(path)?;
        let mk = |t: &str, n: &str, s: String| json_channel(&ctx, t, n, s).map_err(write_err);
        let ch = Channels3 {
            tf: ctx.channel_builder(TF).build(),
            scene: ctx.channel_builder(SCENE).build(),
            particles: ctx.channel_builder(PARTICLES).build(),
            grid: ctx.channel_builder(GRID).build(),
            estimate: ctx.channel_builder(ESTIMATE).build(),
            events: ctx.channel_builder(EVENTS).build(),
            setup: mk(SETUP, "ddafs.Setup3", SETUP3_SCHEMA.into())?,
            observation: mk(OBSERVATION, "ddafs.Observation3", observation3_schema())?,
            estimate_json: mk(ESTIMATE_JSON, "ddafs.Estimate3", ESTIMATE3_SCHEMA.into())?,
            summary: mk(SUMMARY, "ddafs.Summary3", SUMMARY3_SCHEMA.into())?,
        };
        let mut r = Self {
            path: path.to_path_buf(),
            ch,
            handle: Some(handle),
            _ctx: ctx,
            opts,
            mesh_points: mesh_points(&scenario.mesh),
            world,
            tip_radius: task.tip_radius,
            planned: Vec::new(),
            executed: Vec::new(),
            contacts: Vec::new(),
            contact_points: Vec::new(),
            t_end: 0.0,
            last_grid: None,
            seen_events: (0, 0, 0),
            last_estimate: None,
            final_estimate: None,
            error: None,
        };
        let setup = setup3_msg(task, scenario, seed, opts);
        r.json(&r.ch.setup, &setup, 0);
        write_setup_metadata(
            r.handle.as_ref(),
            path,
            &setup.task_toml,
            seed,
            &[("dofs", DOFS_6.to_string())],
            &setup,
        )?;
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

    fn frames(
        &self,
        ns: u64,
        tip: Option<&ddafs_core::geometry::Point3>,
        est: Option<&Pose3>,
    ) -> FrameTransforms {
        let ft =
            |parent: &str, child: &str, x: f64, y: f64, z: f64, q: Quaternion| FrameTransform {
                timestamp: stamp(ns),
                parent_frame_id: parent.into(),
                child_frame_id: child.into(),
                translation: Some(Vector3 { x, y, z }),
                rotation: Some(q),
            };
        let t = self.world.pose();
        let mut transforms = vec![
            ft("world", "table", 0.0, 0.0, 0.0, identity_q()),
            ft(
                "table",
                "object_true",
                t.x,
                t.y,
                t.z,
                rpy_q(t.roll, t.pitch, t.yaw),
            ),
        ];
        if let Some(p) = tip {
            transforms.push(ft("table", "tip", p.x, p.y, p.z, identity_q()));
        }
        if let Some(e) = est {
            transforms.push(ft(
                "table",
                "object_estimate",
                e.x,
                e.y,
                e.z,
                rpy_q(e.roll, e.pitch, e.yaw),
            ));
        }
        FrameTransforms { transforms }
    }

    fn mesh_entity(
        &self,
        id: &str,
        ts: Option<foxglove::messages::Timestamp>,
        c: Option<Color>,
    ) -> SceneEntity {
        SceneEntity {
            timestamp: ts,
            frame_id: id.into(),
            id: id.into(),
            triangles: vec![TriangleListPrimitive {
                pose: pose_q(0.0, 0.0, 0.0, identity_q()),
                points: self.mesh_points.clone(),
                color: c,
                ..Default::default()
            }],
            ..Default::default()
        }
    }

    /// The scene: the table under the plate, the plate at its true pose, the true object,
    /// the estimate (`Some(yaw_known)` once there is one: the mesh, or a marker while the
    /// yaw is unknown), the sweeps and the contacts.
    fn scene(&self, ns: u64, est_yaw_known: Option<bool>) -> SceneUpdate {
        let t = stamp(ns);
        let b = self.world.table();
        let c = b.center();
        let corners = {
            let a = b.to_array();
            [(a[0], a[1]), (a[2], a[1]), (a[2], a[3]), (a[0], a[3])].map(|(x, y)| Point3 {
                x,
                y,
                z: self.world.plate_height_table(x, y),
            })
        };
        let lowest = corners.iter().map(|p| p.z).fold(f64::INFINITY, f64::min);
        let mut entities = vec![
            SceneEntity {
                timestamp: t,
                frame_id: "table".into(),
                id: "table".into(),
                cubes: vec![CubePrimitive {
                    pose: pose_q(c.x, c.y, lowest - 0.012, identity_q()),
                    size: Some(Vector3 {
                        x: b.width(),
                        y: b.height(),
                        z: 0.02,
                    }),
                    color: color(0.75, 0.72, 0.65, 1.0),
                }],
                ..Default::default()
            },
            SceneEntity {
                timestamp: t,
                frame_id: "table".into(),
                id: "plate".into(),
                triangles: vec![TriangleListPrimitive {
                    pose: pose_q(0.0, 0.0, 0.0, identity_q()),
                    points: vec![
                        corners[0], corners[1], corners[2], corners[0], corners[2], corners[3],
                    ],
                    color: color(0.55, 0.6, 0.7, 0.5),
                    ..Default::default()
                }],
                ..Default::default()
            },
            self.mesh_entity("object_true", t, color(0.1, 0.6, 0.2, 0.6)),
        ];
        if let Some(yaw_known) = est_yaw_known {
            let e = if yaw_known {
                self.mesh_entity("object_estimate", t, color(0.95, 0.5, 0.1, 0.5))
            } else {
                SceneEntity {
                    timestamp: t,
                    frame_id: "object_estimate".into(),
                    id: "object_estimate".into(),
                    spheres: vec![SpherePrimitive {
                        pose: pose_q(0.0, 0.0, 0.0, identity_q()),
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
            entities.push(e);
        }
        let line = |id: &str, pts: &[Point3], th: f64, c: Option<Color>| SceneEntity {
            timestamp: t,
            frame_id: "table".into(),
            id: id.into(),
            lines: vec![LinePrimitive {
                r#type: foxglove::messages::line_primitive::Type::LineList as i32,
                pose: pose_q(0.0, 0.0, 0.0, identity_q()),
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
    /// the frames and its events; then ends the chunk and flushes.
    pub fn on_step(&mut self, step: &Step3<'_>) {
        let t_end = step.t_start + step.duration_s;
        self.t_end = t_end;
        let ns = nanos(t_end);
        let o = step.observation;
        let sw = |s: &ddafs_core::geometry::Sweep3| Sweep3Msg {
            start: s.start().coords.into(),
            end: s.end().coords.into(),
            radius: Some(s.radius()),
        };
        let obs = Observation3Msg {
            index: step.index,
            subtask: Some(step.subtask),
            planned: Some(sw(&step.action.sweep)),
            travelled: sw(&o.travelled),
            contact: o.contact.map(|c| Contact3Msg {
                point: c.point().coords.into(),
                normal: c.normal().map(Into::into),
            }),
            blocked: o.blocked,
            t_start: Some(step.t_start),
            duration: Some(step.duration_s),
        };
        self.json(&self.ch.observation, &obs, ns);
        let (p, e) = (step.action.sweep, o.travelled);
        self.planned.extend([pt(&p.start()), pt(&p.end())]);
        self.executed.extend([pt(&e.start()), pt(&e.end())]);
        if let Some(c) = o.contact {
            let q = c.point();
            self.contact_points.push(SpherePrimitive {
                pose: pose_q(q.x, q.y, q.z, identity_q()),
                size: Some(Vector3 {
                    x: 0.008,
                    y: 0.008,
                    z: 0.008,
                }),
                color: color(0.9, 0.1, 0.1, 1.0),
            });
            if let Some(n) = c.normal() {
                self.contacts.push(ArrowPrimitive {
                    pose: pose_q(q.x, q.y, q.z, arrow_q(n.into())),
                    shaft_length: 0.04,
                    shaft_diameter: 0.003,
                    head_length: 0.012,
                    head_diameter: 0.008,
                    color: color(0.9, 0.1, 0.1, 1.0),
                });
            }
        }
        let loc = step.localizer;
        let em = estimate3_msg(loc, step.index + 1);
        self.json(&self.ch.estimate_json, &em, ns);
        let est = loc.estimate();
        self.ch.estimate.log_with_meta(
            &PoseInFrame {
                timestamp: stamp(ns),
                frame_id: "table".into(),
                pose: pose6(&est),
            },
            at(ns),
        );
        self.ch
            .tf
            .log_with_meta(&self.frames(ns, Some(&e.end()), Some(&est)), at(ns));
        self.ch
            .scene
            .log_with_meta(&self.scene(ns, Some(em.yaw_known)), at(ns));
        self.last_estimate = Some(em);
        let planar = loc.planar();
        if let Some(g) = planar.and_then(|p| p.grid()) {
            self.ch.grid.log_with_meta(&grid_msg(g, ns), at(ns));
            self.last_grid = Some(g.clone());
        } else if let Some(mut g) = self.last_grid.take() {
            // S1 handed over on this sweep: record the posterior it handed over (the
            // previous grid updated with this sweep seen on the table, as S1 saw it).
            if step.subtask == 0 && !o.blocked && step.lost.is_none() {
                if let Some((s, c)) = projected(o, &step.action.sweep) {
                    if g.update(&s, c.as_ref()).is_ok() {
                        self.ch.grid.log_with_meta(&grid_msg(&g, ns), at(ns));
                    }
                }
            }
        }
        if let Some(p) = loc.particles3() {
            let poses = p.poses();
            let w = p.weights();
            let pts = (0..poses.len()).map(|i| (poses[i].to_array(), w[i]));
            self.ch.particles.log_with_meta(
                &cloud6_msg(pts, poses.len(), ns, self.opts.max_cloud_points),
                at(ns),
            );
        } else if let Some(p) = planar.and_then(|p| p.particles()) {
            let w = p.weights();
            let (xs, ys, yaws) = (p.xs(), p.ys(), p.yaws());
            let plate = loc.plate();
            let pts = (0..p.len()).map(|i| {
                let (x, y) = (xs[i], ys[i]);
                ([x, y, plate.height(x, y), 0.0, 0.0, yaws[i]], w[i])
            });
            self.ch.particles.log_with_meta(
                &cloud6_msg(pts, p.len(), ns, self.opts.max_cloud_points),
                at(ns),
            );
        }
        for e in step.events {
            let t = if e.sweep == 0 { 0 } else { ns };
            self.ch.events.log_with_meta(&log_msg(e, t), at(t));
        }
        let table = loc.table_chain().map_or(0, |c| c.events().len());
        let planar = planar.map_or(0, |p| p.events().len());
        self.seen_events = (table, planar, loc.events().len() - table - planar);
        self.flush();
    }

    /// Takes the estimator once the episode's loop has ended: the final estimate (its last
    /// `next_action` may have changed it) and the events it raised after the last sweep.
    pub fn on_end(&mut self, loc: &Localizer3) {
        let ns = nanos(self.t_end);
        // `events()` is the table's subtasks' events, the planar Localizer's, then the
        // task's own: each part grows at its end.
        let table = loc.table_chain().map_or(&[][..], |c| c.events());
        let planar = loc.planar().map_or(&[][..], |p| p.events());
        let all = loc.events();
        let own = &all[table.len() + planar.len()..];
        let (st, sp, so) = self.seen_events;
        let fresh: Vec<Event> = table[st.min(table.len())..]
            .iter()
            .chain(&planar[sp.min(planar.len())..])
            .chain(&own[so.min(own.len())..])
            .cloned()
            .collect();
        for e in &fresh {
            self.ch.events.log_with_meta(&log_msg(e, ns), at(ns));
        }
        self.seen_events = (table.len(), planar.len(), own.len());
        let sweeps = self.last_estimate.as_ref().map_or(0, |e| e.sweeps);
        self.final_estimate = Some(estimate3_msg(loc, sweeps));
    }

    /// Writes the summary (and an event for an estimator that was lost) and closes the
    /// file. Returns the first write error met on the way.
    pub fn finish(mut self, rec: &Episode3Record) -> Result<(), RecordError> {
        let ns = nanos(self.t_end);
        if let Some(why) = &rec.lost {
            let e = Event {
                sweep: rec.sweeps.len(),
                kind: ddafs_core::task::EventKind::Lost,
                message: format!("estimator lost: {why}"),
            };
            let mut m = log_msg(&e, ns);
            m.level = log::Level::Warning as i32;
            self.ch.events.log_with_meta(&m, at(ns));
        }
        let estimate = match self.final_estimate.take() {
            Some(e) => e,
            // Without `on_end`: the record's estimate, with the last sweep's covariance if
            // it is the same estimate.
            None => {
                let [x, y, z, roll, pitch, yaw] = rec.estimate;
                let last = self.last_estimate.take();
                let same = last.as_ref().is_some_and(|l| l.pose() == rec.estimate);
                Estimate3Msg {
                    sweeps: rec.sweeps.len(),
                    subtask: rec.sweeps.last().map_or(0, |s| s.subtask),
                    x,
                    y,
                    z,
                    roll,
                    pitch,
                    yaw,
                    yaw_known: last.as_ref().is_some_and(|l| l.yaw_known),
                    covariance: last
                        .as_ref()
                        .filter(|_| same)
                        .and_then(|l| l.covariance.clone()),
                    planar_covariance: last.filter(|_| same).and_then(|l| l.planar_covariance),
                }
            }
        };
        let summary = Summary3Msg {
            sweeps: rec.sweeps.len(),
            estimate,
            error_translation: rec.error_translation,
            error_rotation: rec.error_rotation,
            success: rec.success,
            converged: rec.converged,
            finish_reason: rec.finish_reason.clone(),
            found: rec.found,
            lost: rec.lost.clone(),
            events: rec.event_log.len(),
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

/// The recording draws the sweeps, contacts and estimates in the table's frame, which is
/// the robot's only for the identity table pose: a placed table is refused for now.
fn placed_table_unsupported(scenario: &Scenario3) -> Result<(), RecordError> {
    let p = scenario.table_pose;
    if p.x != 0.0 || p.y != 0.0 || p.yaw != 0.0 {
        return Err(RecordError::InvalidOption {
            name: "table_pose",
            reason: format!(
                "recording a 6-DOF episode on a table at a pose other than the identity is not supported yet, got ({}, {}, {})",
                p.x, p.y, p.yaw
            ),
        });
    }
    Ok(())
}

fn ros2_unsupported() -> RecordError {
    RecordError::InvalidOption {
        name: "profile",
        reason: "6-DOF episodes are recorded with the foxglove profile only: rosbag2 (ros2) recording of 6-DOF episodes is not supported".into(),
    }
}

/// The estimate of `loc` after `sweeps` sweeps.
pub(crate) fn estimate3_msg(loc: &Localizer3, sweeps: usize) -> Estimate3Msg {
    let e = loc.estimate();
    let s3 = loc.covariance();
    let planar = loc.planar().map(|p| p.estimate());
    Estimate3Msg {
        sweeps,
        subtask: loc.subtask_index(),
        x: e.x,
        y: e.y,
        z: e.z,
        roll: e.roll,
        pitch: e.pitch,
        yaw: e.yaw,
        yaw_known: s3.is_some() || planar.as_ref().is_some_and(|p| p.yaw.is_some()),
        covariance: s3.map(|c| (0..36).map(|k| c[(k / 6, k % 6)]).collect()),
        planar_covariance: match s3 {
            Some(_) => None,
            None => planar.map(|p| std::array::from_fn(|k| p.covariance[(k / 3, k % 3)])),
        },
    }
}

/// A lifted planar sweep's observation as S1 sees it (see `Localizer3::observe`): its travel
/// on the table from the planned start and the contact's point and horizontal normal.
fn projected(
    o: &ddafs_core::Observation3,
    planned: &ddafs_core::geometry::Sweep3,
) -> Option<(Sweep, Option<Contact>)> {
    let start = Point2::new(planned.start().x, planned.start().y);
    let end = Point2::new(o.travelled.end().x, o.travelled.end().y);
    let s = Sweep::new(start, end, planned.radius()).ok()?;
    let c = match o.contact {
        None => None,
        Some(c) => {
            let p = c.point();
            let n = c.normal().and_then(|n| {
                let h = Vector2::new(n.x, n.y);
                (h.norm() > 1e-9).then(|| h / h.norm())
            });
            Some(Contact::new(Point2::new(p.x, p.y), n).ok()?)
        }
    };
    Some((s, c))
}

/// A `/belief/particles` cloud of `n` 6-DOF points ((x, y, z, roll, pitch, yaw), weight),
/// every `ceil(n / max_points)`-th kept: float32 fields `x y z roll pitch yaw weight`.
fn cloud6_msg(
    points: impl Iterator<Item = ([f64; 6], f64)>,
    n: usize,
    ns: u64,
    max_points: usize,
) -> PointCloud {
    let stride = n.div_ceil(max_points).max(1);
    let mut data = Vec::with_capacity(28 * n.div_ceil(stride));
    for (p, w) in points.step_by(stride) {
        for v in p.iter().chain([&w]) {
            data.extend_from_slice(&(*v as f32).to_le_bytes());
        }
    }
    PointCloud {
        timestamp: stamp(ns),
        frame_id: "table".into(),
        pose: pose_q(0.0, 0.0, 0.0, identity_q()),
        point_stride: 28,
        fields: ["x", "y", "z", "roll", "pitch", "yaw", "weight"]
            .iter()
            .enumerate()
            .map(|(i, f)| field(f, 4 * i as u32))
            .collect(),
        data: Bytes::from(data),
    }
}

/// Runs one 6-DOF episode as [`crate::run_episode3`] does and records it at `path`
/// (profile [`Profile::Foxglove`] only; see the module docs of [`super`]).
pub fn record_episode3(
    task: &TaskSpec,
    scenario: &Scenario3,
    seed: u64,
    path: &Path,
    opts: RecordOptions,
) -> Result<Episode3Record, RecordError> {
    record_episode3_with(task, scenario, seed, path, opts, &mut |_| {})
}

/// As [`record_episode3`], also calling `on_step` after each sweep has been written.
pub fn record_episode3_with(
    task: &TaskSpec,
    scenario: &Scenario3,
    seed: u64,
    path: &Path,
    opts: RecordOptions,
    on_step: &mut dyn FnMut(&Step3<'_>),
) -> Result<Episode3Record, RecordError> {
    // Check the inputs before creating a file.
    if opts.profile != Profile::Foxglove {
        return Err(ros2_unsupported());
    }
    scenario.validate().map_err(RecordError::Episode)?;
    placed_table_unsupported(scenario)?;
    task.validate().map_err(RecordError::Episode)?;
    if !task.is_spatial() {
        return Err(RecordError::Episode(
            ddafs_core::DdafsError::InvalidArgument {
                name: "task",
                reason: format!(
                    "{:?} has no 6-DOF (mesh) subtask; record it with a planar scenario",
                    task.name
                ),
            },
        ));
    }
    if (task.tip_radius - scenario.tip_radius).abs() > 1e-12 {
        return Err(RecordError::Episode(
            ddafs_core::DdafsError::RadiusMismatch {
                sweep: scenario.tip_radius,
                belief: task.tip_radius,
            },
        ));
    }
    let mut rec = Recorder3::create(path, task, scenario, seed, opts)?;
    let record = {
        let rec_cell = std::cell::RefCell::new(&mut rec);
        run_episode3_full(
            task,
            scenario,
            seed,
            &mut |step| {
                rec_cell.borrow_mut().on_step(step);
                on_step(step);
            },
            &mut |loc| rec_cell.borrow_mut().on_end(loc),
        )
        .map_err(RecordError::Episode)?
    };
    rec.finish(&record)?;
    Ok(record)
}
