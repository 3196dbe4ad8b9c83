//! One 6-DOF localisation episode: a 6-DOF task ([`Localizer3`]), a mesh on its support
//! plate at a 6-DOF pose on a table (itself at a planar pose in the robot frame), the 3-D
//! ideal sensor or the arm, and a seed, run to the end; and the `plate-6dof` campaign over
//! random poses.

use std::sync::Arc;
use std::time::Instant;

use ddafs_core::geometry::pose3::{rotation_error, translation_error, Pose3};
use ddafs_core::geometry::{Mesh, Sweep3};
use ddafs_core::task::{Event, FinishReason, GuardedSweep3, Localizer3};
use ddafs_core::Observation3;
use ddafs_core::{Bounds, DdafsError, Pose2, Result, TaskSpec};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::Serialize;

use crate::arm::ArmRobot;
use crate::episode::{MAX_SWEEPS, SUCCESS_ANGULAR, SUCCESS_LINEAR};
use crate::ideal::StopError;
use crate::ideal3::{pose_in_robot_frame, IdealSensor3, World3};
use crate::robot::Robot;
use crate::scenario::SensorKind;

/// The sensor an episode runs.
enum Sensor3 {
    Ideal(IdealSensor3),
    Arm(Box<ArmRobot>),
}

/// A 6-DOF scene: a mesh at a pose on its plate, over a table standing at a planar pose in
/// the robot frame, with the 3-D ideal sensor or the arm.
#[derive(Clone, Debug)]
pub struct Scenario3 {
    /// The object.
    pub mesh: Arc<Mesh>,
    /// Its true pose in the table frame: (x, y, z, roll, pitch, yaw); z, roll and pitch
    /// are the plate's ([`Scenario3::true_pose_robot`] gives it in the robot frame).
    pub pose: Pose3,
    /// The table's outline, table frame (the plate covers it; the table is a solid under
    /// it with vertical sides at the outline's edges).
    pub table: Bounds,
    /// The table's pose in the robot frame (x, y, yaw): a robot-frame point is
    /// `table_pose ∘ p_table`. The identity ([`Pose2::default`]) by default, and for
    /// scenarios saved before it existed.
    pub table_pose: Pose2,
    /// The sensor: the 3-D ideal sensor with its stop error ([`IdealSensor3`]), or the
    /// arm with its FT sensor against the mesh and the table ([`ArmRobot::spatial`]; its
    /// `tip_height` is unused).
    pub sensor: SensorKind,
    /// The ideal sensor's contact point noise, metres per axis (unused by the arm).
    pub sigma_p: f64,
    /// The ideal sensor's contact normal noise, radians (unused by the arm).
    pub sigma_n: f64,
    /// Tip radius, metres (must match the task's).
    pub tip_radius: f64,
}

impl Scenario3 {
    /// The scene with the ideal sensor at the paper's noise (σ_P = 5 mm, σ_n = 6°), a
    /// 12.5 mm tip and the default stop error.
    pub fn new(mesh: Arc<Mesh>, pose: Pose3, table: Bounds) -> Result<Self> {
        let s = Self {
            mesh,
            pose,
            table,
            table_pose: Pose2::default(),
            sensor: SensorKind::Ideal(StopError::default()),
            sigma_p: 0.005,
            sigma_n: 6f64.to_radians(),
            tip_radius: 0.0125,
        };
        s.validate()?;
        Ok(s)
    }

    /// The scene with its table at `table_pose` in the robot frame. Errors: a non-finite
    /// coordinate, named `table_pose.x`, `table_pose.y` or `table_pose.yaw`.
    pub fn with_table_pose(mut self, table_pose: Pose2) -> Result<Self> {
        self.table_pose = table_pose;
        self.validate()?;
        Ok(self)
    }

    /// The object's true pose in the robot frame: the table's pose composed with the
    /// table-frame pose ([`crate::ideal3::pose_in_robot_frame`]); `pose` itself for the
    /// identity table pose. This is what an episode compares the estimate with.
    pub fn true_pose_robot(&self) -> Pose3 {
        pose_in_robot_frame(&self.table_pose, &self.pose)
    }

    /// The scene's world: the table, the object on its plate, the table at its pose.
    pub fn world(&self) -> Result<World3> {
        World3::new(self.table, self.mesh.clone(), self.pose)?.with_table_pose(self.table_pose)
    }

    /// Checks the noise, the tip, the sensor, the table's pose and that the object stands
    /// on the table.
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("sigma_p", self.sigma_p),
            ("sigma_n", self.sigma_n),
            ("tip_radius", self.tip_radius),
        ] {
            ddafs_core::error::check_positive(name, v)?;
        }
        match &self.sensor {
            SensorKind::Ideal(stop) => stop.validate()?,
            SensorKind::Arm(cfg) => cfg.validate()?,
        }
        self.world()?;
        Ok(())
    }
}

/// One sweep of a 6-DOF episode.
#[derive(Clone, Debug, PartialEq, Serialize, serde::Deserialize)]
pub struct Sweep3Record {
    /// Index of the subtask that planned it.
    pub subtask: usize,
    /// Planned start and end, robot frame.
    pub planned: [[f64; 3]; 2],
    /// Where the tip stopped (the planned end if it ran freely, the start if blocked).
    pub stop: [f64; 3],
    /// The reported contact point and normal, if any (robot frame).
    pub contact: Option<[[f64; 3]; 2]>,
    /// Blocked at its start.
    pub blocked: bool,
    /// Estimator time on it (planning and update), seconds.
    pub compute_s: f64,
}

/// The record of one 6-DOF episode.
#[derive(Clone, Debug, PartialEq, Serialize, serde::Deserialize)]
pub struct Episode3Record {
    /// The seed.
    pub seed: u64,
    /// The true pose (x, y, z, roll, pitch, yaw), robot frame
    /// ([`Scenario3::true_pose_robot`]: the scenario's own pose for the identity table
    /// pose).
    pub truth: [f64; 6],
    /// The final estimate (x, y, z, roll, pitch, yaw), as the localizer reports it (robot
    /// frame).
    pub estimate: [f64; 6],
    /// 3-D distance of the origins, metres.
    pub error_translation: f64,
    /// Geodesic rotation error modulo the mesh's symmetries, radians.
    pub error_rotation: f64,
    /// Within 5 mm and 5°.
    pub success: bool,
    /// The task ended with S3 reporting "converged".
    pub converged: bool,
    /// Why the task ended ([`FinishReason::as_str`]).
    pub finish_reason: Option<String>,
    /// Whether S1 found the object.
    pub found: bool,
    /// Every sweep.
    pub sweeps: Vec<Sweep3Record>,
    /// Sweeps of S3.
    pub s3_sweeps: usize,
    /// Events, as (sweep, message).
    pub event_log: Vec<(usize, String)>,
    /// Total estimator time, seconds.
    pub compute_time_s: f64,
    /// The largest S3 time on one sweep, seconds.
    pub max_s3_compute_s: f64,
    /// The estimator refused an observation and the episode ended there.
    pub lost: Option<String>,
}

fn arr(p: &ddafs_core::geometry::Point3) -> [f64; 3] {
    [p.x, p.y, p.z]
}

/// What an observer of a 6-DOF episode sees after one sweep (see
/// [`run_episode3_observed`]).
pub struct Step3<'a> {
    /// Index of the sweep in the episode, from 0.
    pub index: usize,
    /// Simulated time at which the sweep started, seconds: the sum of the durations of the
    /// sweeps before it (transfers between sweeps are not simulated).
    pub t_start: f64,
    /// Simulated time the sweep took, seconds: the arm's guarded motion
    /// ([`Robot::last_duration`]), or the travelled length over the commanded speed for the
    /// ideal sensor (0 for a blocked sweep).
    pub duration_s: f64,
    /// Index of the subtask that planned it.
    pub subtask: usize,
    /// The guarded sweep the estimator planned.
    pub action: &'a GuardedSweep3,
    /// What the sensor reported.
    pub observation: &'a Observation3,
    /// The sweep's record, as it goes into [`Episode3Record::sweeps`].
    pub record: &'a Sweep3Record,
    /// Events the sweep caused (the planar subtasks' and the task's own).
    pub events: &'a [Event],
    /// The estimator after it took the observation.
    pub localizer: &'a Localizer3,
    /// `Some(reason)` if the estimator refused this observation and the episode ends here.
    pub lost: Option<&'a str>,
}

/// Runs one episode of the 6-DOF `task` in `scenario` with its sensor (the 3-D ideal
/// sensor, or the arm), reproducibly from `seed`.
pub fn run_episode3(task: &TaskSpec, scenario: &Scenario3, seed: u64) -> Result<Episode3Record> {
    run_episode3_observed(task, scenario, seed, &mut |_| {})
}

/// As [`run_episode3`], calling `on_step` after every sweep (including one the estimator
/// refused) with the sweep, its observation, its events, its simulated time and the
/// estimator itself; the episode is the same with any observer. Recording
/// ([`crate::record::record_episode3`]) listens to the loop through it.
pub fn run_episode3_observed(
    task: &TaskSpec,
    scenario: &Scenario3,
    seed: u64,
    on_step: &mut dyn FnMut(&Step3<'_>),
) -> Result<Episode3Record> {
    run_episode3_full(task, scenario, seed, on_step, &mut |_| {})
}

/// [`run_episode3_observed`], also calling `on_end` with the estimator once the loop has
/// ended (after its last `next_action`), before the record is made.
pub(crate) fn run_episode3_full(
    task: &TaskSpec,
    scenario: &Scenario3,
    seed: u64,
    on_step: &mut dyn FnMut(&Step3<'_>),
    on_end: &mut dyn FnMut(&Localizer3),
) -> Result<Episode3Record> {
    scenario.validate()?;
    if (task.tip_radius - scenario.tip_radius).abs() > 1e-12 {
        return Err(DdafsError::RadiusMismatch {
            sweep: scenario.tip_radius,
            belief: task.tip_radius,
        });
    }
    let world = scenario.world()?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x05EE_D0F5_E450_u64);
    let mut sensor = match scenario.sensor {
        SensorKind::Ideal(stop) => Sensor3::Ideal(IdealSensor3 {
            sigma_p: scenario.sigma_p,
            sigma_n: scenario.sigma_n,
            stop,
        }),
        SensorKind::Arm(mut cfg) => {
            // A campaign does not keep the FT streams.
            cfg.record_wrenches = false;
            let arm_rng = ChaCha8Rng::seed_from_u64(seed ^ 0xA53D_A53D_0006_u64);
            Sensor3::Arm(Box::new(ArmRobot::spatial(
                &world,
                scenario.tip_radius,
                cfg,
                arm_rng,
            )?))
        }
    };
    let mut loc = Localizer3::new(task, scenario.mesh.clone(), scenario.table, seed)?;
    let last = task.subtasks.len() - 1;
    let mut sweeps = Vec::new();
    let mut compute = 0.0;
    let mut max_s3: f64 = 0.0;
    let mut lost = None;
    let mut t_sim = 0.0;
    // Events seen so far: the table's subtasks', the planar Localizer's, and the task's own.
    let (mut seen_table, mut seen_planar, mut seen_own) = (0, 0, 0);
    while sweeps.len() < MAX_SWEEPS {
        let t0 = Instant::now();
        let subtask = loc.subtask_index();
        let Some(action) = loc.next_action() else {
            break;
        };
        let plan_s = t0.elapsed().as_secs_f64();
        let (obs, duration_s) = match &mut sensor {
            Sensor3::Ideal(s) => {
                let obs = s.execute(&world, &action.sweep, &mut rng)?;
                let d = if obs.blocked {
                    0.0
                } else {
                    obs.travelled.length() / action.speed
                };
                (obs, d)
            }
            Sensor3::Arm(arm) => {
                let obs = arm.execute3(&action)?;
                (obs, arm.last_duration())
            }
        };
        let t1 = Instant::now();
        let r = loc.observe(&obs);
        let c = plan_s + t1.elapsed().as_secs_f64();
        compute += c;
        if subtask == last {
            max_s3 = max_s3.max(c);
        }
        let record = Sweep3Record {
            subtask,
            planned: [arr(&action.sweep.start()), arr(&action.sweep.end())],
            // A blocked sweep never left its start.
            stop: arr(&if obs.blocked {
                obs.travelled.start()
            } else {
                obs.travelled.end()
            }),
            contact: obs.contact.map(|c| {
                [
                    arr(&c.point()),
                    c.normal().map_or([0.0; 3], |n| [n.x, n.y, n.z]),
                ]
            }),
            blocked: obs.blocked,
            compute_s: c,
        };
        let why = r.as_ref().err().map(|e| e.to_string());
        let new_events = {
            // `events()` is the table's subtasks' events, then the planar Localizer's,
            // then the task's own: each part grows at its end.
            let table = loc.table_chain().map_or(&[][..], |c| c.events());
            let planar = loc.planar().map_or(&[][..], |p| p.events());
            let all = loc.events();
            let own = &all[table.len() + planar.len()..];
            let mut e: Vec<Event> = table[seen_table.min(table.len())..].to_vec();
            e.extend(planar[seen_planar.min(planar.len())..].iter().cloned());
            e.extend(own[seen_own.min(own.len())..].iter().cloned());
            (seen_table, seen_planar, seen_own) = (table.len(), planar.len(), own.len());
            e
        };
        on_step(&Step3 {
            index: sweeps.len(),
            t_start: t_sim,
            duration_s,
            subtask,
            action: &action,
            observation: &obs,
            record: &record,
            events: if why.is_some() { &[] } else { &new_events },
            localizer: &loc,
            lost: why.as_deref(),
        });
        t_sim += duration_s;
        sweeps.push(record);
        if let Some(why) = why {
            lost = Some(why);
            break;
        }
    }
    on_end(&loc);
    let estimate = loc.estimate();
    let truth = scenario.true_pose_robot();
    let et = translation_error(&estimate, &truth);
    let er = rotation_error(&estimate, &truth, &scenario.mesh.symmetry());
    let found = loc.finish_reason() != Some(FinishReason::NotFound);
    Ok(Episode3Record {
        seed,
        truth: truth.to_array(),
        estimate: estimate.to_array(),
        error_translation: et,
        error_rotation: er,
        success: found
            && loc.particles3().is_some()
            && et <= SUCCESS_LINEAR
            && er <= SUCCESS_ANGULAR,
        converged: loc.finish_reason() == Some(FinishReason::Converged),
        finish_reason: loc.finish_reason().map(|r| r.as_str().to_string()),
        found,
        s3_sweeps: sweeps.iter().filter(|s| s.subtask == last).count(),
        sweeps,
        event_log: loc
            .events()
            .iter()
            .map(|e| (e.sweep, e.message.clone()))
            .collect(),
        compute_time_s: compute,
        max_s3_compute_s: max_s3,
        lost,
    })
}

/// The table of the `plate-6dof` preset: `paper-robot`'s 0.5 × 0.8 m.
pub const PLATE_TABLE: [f64; 4] = crate::trials::ROBOT_TABLE;

/// The asymmetric non-convex part of the `plate-6dof` preset: a 0.16 × 0.10 × 0.10 m
/// V-block with a 50 mm wide, 25 mm deep groove 30 mm off centre.
pub fn plate_part() -> Result<Mesh> {
    Mesh::v_block(0.16, 0.10, 0.10, 0.05, 0.025, 0.03)
}

/// A random pose of `mesh` for the `plate-6dof` preset: x, y and yaw as `paper-robot`'s
/// random poses (uniform over the table, yaw over [0, π), the object wholly on the
/// table), z uniform in ±10 mm, roll and pitch in ±3°.
pub fn random_pose3<R: Rng + ?Sized>(mesh: &Arc<Mesh>, table: &Bounds, rng: &mut R) -> Pose3 {
    let tilt = 3f64.to_radians();
    loop {
        let q = Pose3 {
            x: table.x_min() + rng.random::<f64>() * table.width(),
            y: table.y_min() + rng.random::<f64>() * table.height(),
            z: 0.01 * (2.0 * rng.random::<f64>() - 1.0),
            roll: tilt * (2.0 * rng.random::<f64>() - 1.0),
            pitch: tilt * (2.0 * rng.random::<f64>() - 1.0),
            yaw: rng.random::<f64>() * std::f64::consts::PI,
        };
        if World3::new(*table, mesh.clone(), q).is_ok() {
            return q;
        }
    }
}

/// The summary of a `plate-6dof` campaign.
#[derive(Clone, Debug, Serialize)]
pub struct Plate6Summary {
    /// Episodes.
    pub episodes: usize,
    /// Within 5 mm (3-D) and 5° (geodesic).
    pub successes: usize,
    /// Ended "converged".
    pub converged: usize,
    /// Ended "converged" outside 5 mm / 5°.
    pub converged_wrong: usize,
    /// Median and largest 3-D error, metres.
    pub median_translation: f64,
    /// The largest 3-D error, metres.
    pub max_translation: f64,
    /// Median geodesic error, radians.
    pub median_rotation: f64,
    /// The largest geodesic error, radians.
    pub max_rotation: f64,
    /// Mean sweeps per episode, and of S3.
    pub mean_sweeps: f64,
    /// Mean S3 sweeps per episode.
    pub mean_s3_sweeps: f64,
    /// Median estimator time per S3 sweep, seconds.
    pub median_s3_sweep_s: f64,
    /// Mean path of the tip per episode, metres: each sweep's travel to its stop, and the
    /// straight move from each stop to the next sweep's start.
    pub mean_path_m: f64,
    /// Mean estimator time per episode, seconds (planning and updates, every subtask).
    pub mean_compute_s: f64,
    /// The estimator's time over all sweeps divided by the sweeps, seconds.
    pub mean_compute_per_sweep_s: f64,
    /// Every episode.
    pub records: Vec<Episode3Record>,
}

/// Runs the `plate-6dof` campaign: `episodes` random poses ([`random_pose3`], drawn from
/// `seed`) of `mesh` on [`PLATE_TABLE`], each run with `task` and `sensor` (the 3-D ideal
/// sensor with its stop error, or the arm); episodes run in parallel on `threads` threads, with results independent of it.
pub fn run_plate6(
    task: &TaskSpec,
    mesh: Arc<Mesh>,
    sensor: SensorKind,
    episodes: usize,
    seed: u64,
    threads: Option<usize>,
    progress: &(dyn Fn() + Sync),
) -> Result<Plate6Summary> {
    let t = PLATE_TABLE;
    let table = Bounds::new(t[0], t[1], t[2], t[3])?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x6D0F_6D0F);
    let poses: Vec<Pose3> = (0..episodes)
        .map(|_| random_pose3(&mesh, &table, &mut rng))
        .collect();
    let pool = episode_pool(threads)?;
    let records: Vec<Episode3Record> = pool.install(|| {
        poses
            .par_iter()
            .enumerate()
            .map(|(i, pose)| {
                let mut sc = Scenario3::new(mesh.clone(), *pose, table)?;
                sc.sensor = sensor;
                sc.tip_radius = task.tip_radius;
                let r = run_episode3(task, &sc, seed.wrapping_add(i as u64));
                progress();
                r
            })
            .collect::<Result<_>>()
    })?;
    Ok(summarise(records, task.subtasks.len() - 1))
}

/// The summary as a Markdown table.
pub fn plate6_table(s: &Plate6Summary) -> String {
    format!(
        "| episodes | success (5 mm, 5°) | converged | converged wrong | median / max error | median / max rotation | sweeps (S3) | S3 time per sweep (median) |\n\
         |---|---|---|---|---|---|---|---|\n\
         | {} | {}/{} | {} | {} | {:.2} / {:.2} mm | {:.2} / {:.2}° | {:.1} ({:.1}) | {:.1} ms |\n",
        s.episodes,
        s.successes,
        s.episodes,
        s.converged,
        s.converged_wrong,
        s.median_translation * 1e3,
        s.max_translation * 1e3,
        s.median_rotation.to_degrees(),
        s.max_rotation.to_degrees(),
        s.mean_sweeps,
        s.mean_s3_sweeps,
        s.median_s3_sweep_s * 1e3
    )
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

/// The summary of `records`, whose S3 is subtask `s3` of the task.
/// The pool the 6-DOF campaigns run their episodes on: `threads` threads (at least 1), or
/// rayon's default.
pub(crate) fn episode_pool(threads: Option<usize>) -> Result<rayon::ThreadPool> {
    let mut b = rayon::ThreadPoolBuilder::new();
    if let Some(n) = threads {
        b = b.num_threads(n.max(1));
    }
    b.build().map_err(|e| DdafsError::InvalidArgument {
        name: "threads",
        reason: e.to_string(),
    })
}

/// The tip's path in an episode: each sweep from its start to its stop, and the straight
/// move from each stop to the next sweep's start, metres.
pub fn path_length(r: &Episode3Record) -> f64 {
    let d = |a: &[f64; 3], b: &[f64; 3]| {
        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
    };
    let mut total = 0.0;
    let mut last: Option<[f64; 3]> = None;
    for s in &r.sweeps {
        if let Some(p) = last {
            total += d(&p, &s.planned[0]);
        }
        total += d(&s.planned[0], &s.stop);
        last = Some(s.stop);
    }
    total
}

pub(crate) fn summarise(records: Vec<Episode3Record>, s3: usize) -> Plate6Summary {
    let n = records.len().max(1) as f64;
    let s3_times: Vec<f64> = records
        .iter()
        .flat_map(|r| {
            r.sweeps
                .iter()
                .filter(|s| s.subtask == s3)
                .map(|s| s.compute_s)
        })
        .collect();
    Plate6Summary {
        episodes: records.len(),
        successes: records.iter().filter(|r| r.success).count(),
        converged: records.iter().filter(|r| r.converged).count(),
        converged_wrong: records.iter().filter(|r| r.converged && !r.success).count(),
        median_translation: median(records.iter().map(|r| r.error_translation).collect()),
        max_translation: records
            .iter()
            .map(|r| r.error_translation)
            .fold(0.0, f64::max),
        median_rotation: median(records.iter().map(|r| r.error_rotation).collect()),
        max_rotation: records.iter().map(|r| r.error_rotation).fold(0.0, f64::max),
        mean_sweeps: records.iter().map(|r| r.sweeps.len() as f64).sum::<f64>() / n,
        mean_s3_sweeps: records.iter().map(|r| r.s3_sweeps as f64).sum::<f64>() / n,
        median_s3_sweep_s: median(s3_times),
        mean_path_m: records.iter().map(path_length).sum::<f64>() / n,
        mean_compute_s: records.iter().map(|r| r.compute_time_s).sum::<f64>() / n,
        mean_compute_per_sweep_s: records.iter().map(|r| r.compute_time_s).sum::<f64>()
            / (records.iter().map(|r| r.sweeps.len()).sum::<usize>().max(1) as f64),
        records,
    }
}

/// The pose as an array, for records (re-exported for the Python wrapper).
pub fn pose_array(p: &Pose3) -> [f64; 6] {
    p.to_array()
}

/// A sweep's ends as arrays.
pub fn sweep_arrays(s: &Sweep3) -> [[f64; 3]; 2] {
    [arr(&s.start()), arr(&s.end())]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table() -> Bounds {
        let t = PLATE_TABLE;
        Bounds::new(t[0], t[1], t[2], t[3]).unwrap()
    }

    #[test]
    fn plate_6dof_localises_the_v_block_in_6dof() {
        let task = TaskSpec::builtin("plate-6dof").unwrap();
        let mesh = Arc::new(plate_part().unwrap());
        let pose = Pose3::new(0.26, 0.38, 0.006, 0.03, -0.04, 0.9).unwrap();
        let sc = Scenario3::new(mesh, pose, table()).unwrap();
        let rec = run_episode3(&task, &sc, 3).unwrap();
        eprintln!(
            "{:?} {:.2} mm {:.2}° in {} sweeps ({} S3); {:?}",
            rec.finish_reason,
            rec.error_translation * 1e3,
            rec.error_rotation.to_degrees(),
            rec.sweeps.len(),
            rec.s3_sweeps,
            rec.event_log
        );
        assert!(rec.s3_sweeps > 0);
        assert!(rec.success, "{rec:?}");
    }
}
