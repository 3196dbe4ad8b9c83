//! Writes a 6-DOF episode as it runs: one MCAP file, a chunk per sweep, in the planar
//! recording's style ([`super::Recorder`]): Foxglove's protobuf schemas and ddafs's JSON
//! topics, the JSON ones 3-D ([`super::topics3`]), and each subtask's belief on its own
//! topic ([`super::topics3::subtask_topic`]).
//!
//! Frames: `world` is the robot frame, in which the sweeps, the contacts, the tip and the
//! estimate are (they are the robot's); `table` is the table's true frame
//! (`Scenario3::table_pose` in `world`), in which the table, the plate and the true object
//! are drawn; `table_estimate` is the table frame the table's subtasks estimate (the
//! chain's current estimate in `world`), in which the object's subtasks' grid and particles
//! are, for a task with table subtasks. Without them the estimator takes the table at the
//! robot frame, and its beliefs are in `world`.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use ddafs_core::geometry::pose3::Pose3;
use ddafs_core::geometry::Mesh;
use ddafs_core::models::table::top_slopes;
use ddafs_core::task::{
    Dof, EstimatorSpec, Event, GeometricModel, Localizer3, TableChain, TableEstimate,
};
use ddafs_core::{Bounds, Contact, GridBelief, Point2, Pose2, Sweep, TaskSpec, Vector2};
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
        table_pose: Some([
            scenario.table_pose.x,
            scenario.table_pose.y,
            scenario.table_pose.yaw,
        ]),
        truth_robot: Some(scenario.true_pose_robot().to_array()),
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

/// The frame of the estimator's beliefs (see the module docs).
const TABLE_ESTIMATE: &str = "table_estimate";

/// The robot frame.
const WORLD: &str = "world";

/// A subtask's own topics, by the kind of its belief.
enum SubtaskChannels {
    /// A table subtask: its Gaussian belief (JSON) and its drawing.
    Table {
        belief: Arc<RawChannel>,
        scene: Channel<SceneUpdate>,
    },
    /// A grid.
    Grid(Channel<Grid>),
    /// Particles, planar or 6-DOF.
    Cloud(Channel<PointCloud>),
}

impl SubtaskChannels {
    fn grid(&self) -> Option<&Channel<Grid>> {
        match self {
            SubtaskChannels::Grid(c) => Some(c),
            _ => None,
        }
    }

    fn cloud(&self) -> Option<&Channel<PointCloud>> {
        match self {
            SubtaskChannels::Cloud(c) => Some(c),
            _ => None,
        }
    }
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
    /// One per subtask of the task, in its order.
    subtasks: Vec<SubtaskChannels>,
}

/// Table subtask `index`'s belief in `chain`: the chain's estimate over its model (`None`
/// for a subtask that is not a table one, or a top not estimated yet).
fn table_belief_msg(
    task: &TaskSpec,
    chain: &TableChain,
    table: &Bounds,
    index: usize,
    sweeps: usize,
) -> Option<TableBeliefMsg> {
    let sub = task.subtasks.get(index)?;
    let e = chain.estimate();
    let flat = |c: &[[f64; 3]; 3]| std::array::from_fn(|k| c[k / 3][k % 3]);
    let (dofs, mean, covariance, centre) = match sub.model {
        GeometricModel::SupportPlane => {
            let c = table.center();
            (
                vec![Dof::Z, Dof::Roll, Dof::Pitch],
                e.top?,
                flat(&e.top_cov?),
                Some([c.x, c.y]),
            )
        }
        GeometricModel::TableEdges => (
            vec![Dof::TableX, Dof::TableY, Dof::TableYaw],
            e.pose,
            flat(&e.pose_cov),
            None,
        ),
        _ => return None,
    };
    Some(TableBeliefMsg {
        sweeps,
        subtask: index,
        name: sub.name.clone(),
        model: sub.model,
        dofs,
        mean,
        covariance,
        running: !chain.is_done() && chain.index() == index,
        centre,
    })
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
    task: TaskSpec,
    /// The frame of the estimator's beliefs: `table_estimate` with table subtasks, else
    /// `world`.
    belief_frame: &'static str,
    /// The table's true pose in the robot frame.
    table_pose: Pose2,
    /// The table's subtasks' current estimate, if the task has them.
    table_estimate: Option<TableEstimate>,
    /// The last belief published on each subtask's topic (table subtasks only).
    last_table: Vec<Option<TableBeliefMsg>>,
    /// The table subtask running at the last step, and the chain's observations then.
    table_running: Option<usize>,
    table_observations: usize,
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
        let world = scenario.world().map_err(RecordError::Episode)?;
        // The table's subtasks as they start: their prior, before the first sweep.
        let chain = TableChain::new(task, scenario.table).map_err(RecordError::Episode)?;
        let write_err = |reason: String| RecordError::Write {
            path: path.to_path_buf(),
            reason,
        };
        let (ctx, handle) = open_mcap(path)?;
        let mk = |t: &str, n: &str, s: String| json_channel(&ctx, t, n, s).map_err(write_err);
        let mut ch = Channels3 {
            subtasks: Vec::with_capacity(task.subtasks.len()),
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
        for (i, sub) in task.subtasks.iter().enumerate() {
            let topic = |leaf| subtask_topic(i, &sub.name, leaf);
            ch.subtasks.push(match sub.estimator {
                EstimatorSpec::LinearGaussian { .. } => SubtaskChannels::Table {
                    belief: mk(
                        &topic(BELIEF_LEAF),
                        "ddafs.TableBelief",
                        TABLE_BELIEF_SCHEMA.into(),
                    )?,
                    scene: ctx.channel_builder(topic(SCENE_LEAF)).build(),
                },
                EstimatorSpec::Grid { .. } => {
                    SubtaskChannels::Grid(ctx.channel_builder(topic(BELIEF_LEAF)).build())
                }
                EstimatorSpec::Particles { .. } | EstimatorSpec::Particles6 { .. } => {
                    SubtaskChannels::Cloud(ctx.channel_builder(topic(BELIEF_LEAF)).build())
                }
            });
        }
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
            task: task.clone(),
            belief_frame: if chain.is_some() {
                TABLE_ESTIMATE
            } else {
                WORLD
            },
            table_pose: scenario.table_pose,
            table_estimate: chain.as_ref().map(|c| c.estimate()),
            last_table: vec![None; task.subtasks.len()],
            table_running: None,
            table_observations: 0,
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
        if let Some(c) = &chain {
            r.table_beliefs(c, 0, 0);
        }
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
        let tp = self.table_pose;
        let mut transforms = vec![
            ft(WORLD, "table", tp.x, tp.y, 0.0, rpy_q(0.0, 0.0, tp.yaw)),
            ft(
                "table",
                "object_true",
                t.x,
                t.y,
                t.z,
                rpy_q(t.roll, t.pitch, t.yaw),
            ),
        ];
        if let Some(e) = &self.table_estimate {
            let [x, y, yaw] = e.pose;
            transforms.push(ft(WORLD, TABLE_ESTIMATE, x, y, 0.0, rpy_q(0.0, 0.0, yaw)));
        }
        // The tip and the estimate are the robot's: in its frame.
        if let Some(p) = tip {
            transforms.push(ft(WORLD, "tip", p.x, p.y, p.z, identity_q()));
        }
        if let Some(e) = est {
            transforms.push(ft(
                WORLD,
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
        // The sweeps and the contacts are the robot's: in its frame.
        let line = |id: &str, pts: &[Point3], th: f64, c: Option<Color>| SceneEntity {
            timestamp: t,
            frame_id: WORLD.into(),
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
            frame_id: WORLD.into(),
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

    /// Records one sweep of the loop: its observation, the estimate, the beliefs (on their
    /// subtasks' topics too), the frames, the scene and its events; then ends the chunk and
    /// flushes.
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
                frame_id: WORLD.into(),
                pose: pose6(&est),
            },
            at(ns),
        );
        // The beliefs first: the table's estimate in `/tf` is the one after this sweep.
        self.beliefs(step, ns);
        self.ch
            .tf
            .log_with_meta(&self.frames(ns, Some(&e.end()), Some(&est)), at(ns));
        self.ch
            .scene
            .log_with_meta(&self.scene(ns, Some(em.yaw_known)), at(ns));
        self.last_estimate = Some(em);
        for e in step.events {
            let t = if e.sweep == 0 { 0 } else { ns };
            self.ch.events.log_with_meta(&log_msg(e, t), at(t));
        }
        let table = loc.table_chain().map_or(0, |c| c.events().len());
        let planar = loc.planar().map_or(0, |p| p.events().len());
        self.seen_events = (table, planar, loc.events().len() - table - planar);
        self.flush();
    }

    /// Publishes the beliefs after a sweep: the table's subtasks' (those that changed), S1's
    /// grid (on the hand-off sweep, the posterior S1 handed over), S2's or S3's particles;
    /// each on its subtask's topic, the grid and the particles also on `/belief/grid` and
    /// `/belief/particles`.
    fn beliefs(&mut self, step: &Step3<'_>, ns: u64) {
        let loc = step.localizer;
        let o = step.observation;
        if let Some(chain) = loc.table_chain() {
            self.table_beliefs(chain, step.index + 1, ns);
        }
        let frame = self.belief_frame;
        let planar = loc.planar();
        let running = loc.subtask_index();
        // S1's grid while S1 runs (it is there, unchanged, while the table's subtasks run).
        let grid = planar.and_then(|p| p.grid());
        let s1 = self.ch.subtasks.get(running).and_then(|c| c.grid());
        if let Some(g) = grid {
            if let Some(c) = s1 {
                let mut m = grid_msg(g, ns);
                m.frame_id = frame.into();
                self.ch.grid.log_with_meta(&m, at(ns));
                c.log_with_meta(&m, at(ns));
                self.last_grid = Some(g.clone());
            }
        } else if let Some(mut g) = self.last_grid.take() {
            // S1 handed over on this sweep: record the posterior it handed over (the
            // previous grid updated with this sweep seen on the table, as S1 saw it: in
            // the table frame the table's subtasks estimated).
            let s1 = self.ch.subtasks.get(step.subtask).and_then(|c| c.grid());
            if let (Some(c), false, None) = (s1, o.blocked, step.lost) {
                let inv = loc.table_estimate().map(|e| e.frame().inverse());
                if let Some((s, c2)) = in_table(o, &step.action.sweep, inv.as_ref())
                    .and_then(|(o, p)| projected(&o, &p))
                {
                    if g.update(&s, c2.as_ref()).is_ok() {
                        let mut m = grid_msg(&g, ns);
                        m.frame_id = frame.into();
                        self.ch.grid.log_with_meta(&m, at(ns));
                        c.log_with_meta(&m, at(ns));
                    }
                }
            }
        }
        let max = self.opts.max_cloud_points;
        let cloud = if let Some(p) = loc.particles3() {
            let poses = p.poses();
            let w = p.weights();
            let pts = (0..poses.len()).map(|i| (poses[i].to_array(), w[i]));
            Some(cloud6_msg(pts, poses.len(), ns, max, frame))
        } else if let Some(p) = planar.and_then(|p| p.particles()) {
            let w = p.weights();
            let (xs, ys, yaws) = (p.xs(), p.ys(), p.yaws());
            let plate = loc.plate();
            let pts = (0..p.len()).map(|i| {
                let (x, y) = (xs[i], ys[i]);
                ([x, y, plate.height(x, y), 0.0, 0.0, yaws[i]], w[i])
            });
            Some(cloud6_msg(pts, p.len(), ns, max, frame))
        } else {
            None
        };
        if let Some(m) = cloud {
            self.ch.particles.log_with_meta(&m, at(ns));
            if let Some(c) = self.ch.subtasks.get(running).and_then(|c| c.cloud()) {
                c.log_with_meta(&m, at(ns));
            }
        }
    }

    /// Publishes the table subtasks' beliefs that changed since the last call, `sweeps`
    /// sweeps into the episode: the one that took the chain's last observation (if it took
    /// one since), the one running now (its prior when it starts), and the one that ran
    /// before if it ended without an observation (its last belief, no longer running).
    /// Keeps the chain's estimate for `/tf`.
    fn table_beliefs(&mut self, chain: &TableChain, sweeps: usize, ns: u64) {
        let count = self.task.table_count();
        let running = (!chain.is_done())
            .then(|| chain.index())
            .filter(|&i| i < count);
        let observer = chain
            .last_observed()
            .filter(|_| chain.observations() > self.table_observations);
        let mut fresh: Vec<TableBeliefMsg> = Vec::new();
        if let Some(prev) = self
            .table_running
            .filter(|&p| Some(p) != running && Some(p) != observer)
        {
            if let Some(mut m) = self.last_table[prev].clone() {
                m.running = false;
                m.sweeps = sweeps;
                fresh.push(m);
            }
        }
        let mut which: Vec<usize> = observer.into_iter().chain(running).collect();
        which.dedup();
        for i in which {
            if let Some(m) = table_belief_msg(&self.task, chain, &self.world.table(), i, sweeps) {
                fresh.push(m);
            }
        }
        fresh.sort_by_key(|m| m.subtask);
        self.table_estimate = Some(chain.estimate());
        self.table_running = running;
        self.table_observations = chain.observations();
        for m in fresh {
            let i = m.subtask;
            let changed = self.last_table[i].as_ref().is_none_or(|l| {
                l.mean != m.mean || l.covariance != m.covariance || l.running != m.running
            });
            if !changed {
                continue;
            }
            if let Some(SubtaskChannels::Table { belief, scene }) = self.ch.subtasks.get(i) {
                log_json(belief, &m, ns);
                scene.log_with_meta(&self.table_scene(&m, ns), at(ns));
            }
            self.last_table[i] = Some(m);
        }
    }

    /// The drawing of a table subtask's belief, in the robot frame: for `table-edges`, the
    /// table's outline where the belief's mean puts it (on the top as then estimated); for
    /// `support-plane`, the top the belief's mean gives, over the table where the table's
    /// subtasks estimate it stands.
    fn table_scene(&self, m: &TableBeliefMsg, ns: u64) -> SceneUpdate {
        let t = stamp(ns);
        let b = self.world.table();
        let a = b.to_array();
        let corners = [(a[0], a[1]), (a[2], a[1]), (a[2], a[3]), (a[0], a[3])];
        let est = self.table_estimate.as_ref();
        let top_z = |top: [f64; 3], x: f64, y: f64| {
            let c = b.center();
            let (sb, sc) = top_slopes(top[1], top[2]);
            top[0] + sb * (x - c.x) + sc * (y - c.y)
        };
        let id = format!("{}-{}", m.subtask, m.name);
        let entity = match m.model {
            GeometricModel::SupportPlane => {
                let [x, y, yaw] = est.map_or([0.0; 3], |e| e.pose);
                let p = corners.map(|(cx, cy)| Point3 {
                    x: cx,
                    y: cy,
                    z: top_z(m.mean, cx, cy),
                });
                SceneEntity {
                    timestamp: t,
                    frame_id: WORLD.into(),
                    id,
                    triangles: vec![TriangleListPrimitive {
                        pose: pose_q(x, y, 0.0, rpy_q(0.0, 0.0, yaw)),
                        points: vec![p[0], p[1], p[2], p[0], p[2], p[3]],
                        color: color(0.95, 0.5, 0.1, 0.35),
                        ..Default::default()
                    }],
                    ..Default::default()
                }
            }
            _ => {
                let [x, y, yaw] = m.mean;
                let top = est.and_then(|e| e.top);
                let p = corners.map(|(cx, cy)| Point3 {
                    x: cx,
                    y: cy,
                    z: top.map_or(0.0, |top| top_z(top, cx, cy)),
                });
                SceneEntity {
                    timestamp: t,
                    frame_id: WORLD.into(),
                    id,
                    lines: vec![LinePrimitive {
                        r#type: foxglove::messages::line_primitive::Type::LineLoop as i32,
                        pose: pose_q(x, y, 0.0, rpy_q(0.0, 0.0, yaw)),
                        thickness: 0.004,
                        scale_invariant: false,
                        points: p.to_vec(),
                        color: color(0.95, 0.5, 0.1, 0.9),
                        ..Default::default()
                    }],
                    ..Default::default()
                }
            }
        };
        SceneUpdate {
            entities: vec![entity],
            ..Default::default()
        }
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
        // The last plan may have ended a table subtask (its budget spent).
        if let Some(c) = loc.table_chain() {
            self.table_beliefs(c, sweeps, ns);
        }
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

/// A robot-frame observation and its planned sweep in the table frame whose inverse is
/// `inv` (as `Localizer3::observe` maps them for the object's subtasks); unchanged without.
fn in_table(
    o: &ddafs_core::Observation3,
    planned: &ddafs_core::geometry::Sweep3,
    inv: Option<&nalgebra::Isometry3<f64>>,
) -> Option<(ddafs_core::Observation3, ddafs_core::geometry::Sweep3)> {
    use ddafs_core::geometry::Sweep3;
    let Some(inv) = inv else {
        return Some((*o, *planned));
    };
    let t = &o.travelled;
    let travelled = Sweep3::new(inv * t.start(), inv * t.end(), t.radius()).ok()?;
    let contact = match o.contact {
        None => None,
        Some(c) => Some(
            ddafs_core::models::Contact3::new(inv * c.point(), c.normal().map(|n| inv * n)).ok()?,
        ),
    };
    let planned = Sweep3::new(inv * planned.start(), inv * planned.end(), planned.radius()).ok()?;
    Some((
        ddafs_core::Observation3 {
            travelled,
            contact,
            blocked: o.blocked,
        },
        planned,
    ))
}

/// A `/belief/particles` cloud of `n` 6-DOF points ((x, y, z, roll, pitch, yaw), weight),
/// every `ceil(n / max_points)`-th kept: float32 fields `x y z roll pitch yaw weight`.
fn cloud6_msg(
    points: impl Iterator<Item = ([f64; 6], f64)>,
    n: usize,
    ns: u64,
    max_points: usize,
    frame: &str,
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
        frame_id: frame.into(),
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
