//! The scene of the human experiment: the `plate-6dof` preset's V-block placed anywhere on
//! its table, the table itself set down by hand at an uncertain pose in the robot frame
//! (x and y within ±3 cm, yaw within ±3°), its top at an uncertain height (±10 mm) and
//! tilt (roll and pitch within ±2°), touched by the arm with its FT sensor at its defaults.
//!
//! Every quantity is drawn uniformly from the generator it is given, in a fixed order (the
//! table's x, y and yaw, then the object's pose: x, y, z, roll, pitch, yaw, redrawn until
//! the object lies wholly on the table), so a seeded generator reproduces the scene.

use std::f64::consts::PI;
use std::sync::Arc;

use ddafs_core::geometry::pose3::Pose3;
use ddafs_core::geometry::Mesh;
use ddafs_core::{Bounds, DdafsError, Pose2, Result};
use rand::Rng;

use crate::arm::ArmConfig;
use crate::episode3::{plate_part, Scenario3, PLATE_TABLE};
use crate::ideal3::World3;
use crate::scenario::SensorKind;

/// The largest offset of the table from its nominal place along the robot's x and y axes,
/// metres (uniform within ±this).
pub const TABLE_OFFSET: f64 = 0.03;

/// The largest yaw of the table about the robot's z axis, radians (±3°).
pub const TABLE_YAW: f64 = 3.0 * PI / 180.0;

/// The largest height of the table top (the plate, at the object's origin) above or below
/// its nominal level, metres (±10 mm).
pub const PLATE_HEIGHT: f64 = 0.01;

/// The largest tilt of the table top about either of the table's horizontal axes (roll
/// and pitch), radians (±2°).
pub const PLATE_TILT: f64 = 2.0 * PI / 180.0;

/// Draws of the object's pose before the generator gives up (the object fits the table
/// at almost every draw; this bounds a table it cannot fit).
const MAX_DRAWS: usize = 10_000;

/// The table of the human experiment, table frame: the `plate-6dof` preset's
/// ([`PLATE_TABLE`], 0.5 × 0.8 m).
pub fn human_experiment_table() -> Result<Bounds> {
    let t = PLATE_TABLE;
    Bounds::new(t[0], t[1], t[2], t[3])
}

/// The part of the human experiment: the `plate-6dof` preset's V-block ([`plate_part`],
/// 0.16 × 0.10 × 0.10 m with a 50 mm wide, 25 mm deep groove 30 mm off centre), the part
/// the 6-DOF tasks are tuned and measured on.
pub fn human_experiment_part() -> Result<Mesh> {
    plate_part()
}

/// `±bound`, uniformly.
fn symmetric<R: Rng + ?Sized>(rng: &mut R, bound: f64) -> f64 {
    bound * (2.0 * rng.random::<f64>() - 1.0)
}

/// A random scene of the human experiment, drawn from `rng`: the V-block
/// ([`human_experiment_part`]) on the table ([`human_experiment_table`]) at a table pose
/// uniform within ±[`TABLE_OFFSET`] in x and y and ±[`TABLE_YAW`] in yaw, the object at a
/// uniform (x, y) with the whole object on the table, a yaw uniform over the full turn
/// (−π, π] (the part has no symmetry), the plate's height uniform within ±[`PLATE_HEIGHT`]
/// and its roll and pitch within ±[`PLATE_TILT`]; the arm (`SensorKind::Arm` with
/// [`ArmConfig::default`]) and the default 12.5 mm tip. Errors only if the object never
/// fits the table (it always does).
pub fn human_experiment_scene<R: Rng + ?Sized>(rng: &mut R) -> Result<Scenario3> {
    let mesh = Arc::new(human_experiment_part()?);
    let table = human_experiment_table()?;
    let table_pose = Pose2::new(
        symmetric(rng, TABLE_OFFSET),
        symmetric(rng, TABLE_OFFSET),
        symmetric(rng, TABLE_YAW),
    )?;
    for _ in 0..MAX_DRAWS {
        let pose = Pose3::new(
            table.x_min() + rng.random::<f64>() * table.width(),
            table.y_min() + rng.random::<f64>() * table.height(),
            symmetric(rng, PLATE_HEIGHT),
            symmetric(rng, PLATE_TILT),
            symmetric(rng, PLATE_TILT),
            PI - rng.random::<f64>() * 2.0 * PI,
        )?;
        if World3::new(table, mesh.clone(), pose).is_err() {
            continue;
        }
        let mut scene = Scenario3::new(mesh, pose, table)?.with_table_pose(table_pose)?;
        scene.sensor = SensorKind::Arm(ArmConfig::default());
        scene.validate()?;
        return Ok(scene);
    }
    Err(DdafsError::InvalidArgument {
        name: "table",
        reason: format!(
            "the part fits the table {:?} at none of {MAX_DRAWS} random poses",
            table.to_array()
        ),
    })
}

/// Runs the `human-experiment` campaign: `episodes` random scenes
/// ([`human_experiment_scene`], drawn in order from `seed`), each run with `task` (the
/// built-in `human-experiment` by default in `ddafs campaign`) and `sensor` (the arm at its
/// defaults if `None`), episode `i` with seed `seed + i`; episodes run in parallel on
/// `threads` threads, with results independent of it. Success is within 5 mm and 5° of
/// the object's true pose in the robot frame.
pub fn run_human_experiment(
    task: &ddafs_core::TaskSpec,
    sensor: Option<SensorKind>,
    episodes: usize,
    seed: u64,
    threads: Option<usize>,
    progress: &(dyn Fn() + Sync),
) -> Result<crate::episode3::Plate6Summary> {
    use rand::SeedableRng;
    use rayon::prelude::*;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x4855_4D41_4E45_5850);
    let scenes = (0..episodes)
        .map(|_| {
            let mut s = human_experiment_scene(&mut rng)?;
            if let Some(k) = sensor {
                s.sensor = k;
            }
            s.tip_radius = task.tip_radius;
            Ok(s)
        })
        .collect::<Result<Vec<_>>>()?;
    let pool = crate::episode3::episode_pool(threads)?;
    let records = pool.install(|| {
        scenes
            .par_iter()
            .enumerate()
            .map(|(i, sc)| {
                let r = crate::episode3::run_episode3(task, sc, seed.wrapping_add(i as u64));
                progress();
                r
            })
            .collect::<Result<Vec<_>>>()
    })?;
    Ok(crate::episode3::summarise(records, task.subtasks.len() - 1))
}
