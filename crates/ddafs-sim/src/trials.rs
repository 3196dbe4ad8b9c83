//! The paper's robot trials (Section V-F) in simulation, and a held-out comparison.
//!
//! - `paper-robot`: a 0.18 × 0.10 × 0.10 m box on a 0.5 × 0.8 m table (the initial
//!   uncertainty 0.5 m × 0.8 m × 180°), 16 000 particles, σ_P = 5 mm, σ_n = 6°, a 50 N
//!   guarded stop; 9 poses (3 random positions × 3 random yaws, drawn from the seed) × 3
//!   runs = 27 episodes per cell, one cell per mode (`paper`, `ddafs`).
//! - `paper-robot-random`: the same box on the same table at `--episodes` random poses
//!   (100 by default from the CLI, as for every preset), ddafs mode only.
//! - `robot-heldout`: other prisms on the same table at random poses, each with the ideal
//!   sensor and the arm, so that the two sensors face the same scenes.
//!
//! The summaries carry the same cell fields as the other presets, plus a label and the
//! sensor's name.

use ddafs_core::{Bounds, ConvexPolygon, DdafsError, Point2, Pose2, Result, TaskSpec};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::Serialize;

use crate::campaign::{random_pose, summarise, Cell, CellSummary};
use crate::episode::{run_episode, EpisodeRecord};
use crate::scenario::{Scenario, SensorKind};

/// Table of the paper's robot trials: 0.5 × 0.8 m.
pub const ROBOT_TABLE: [f64; 4] = [0.0, 0.0, 0.5, 0.8];

/// A robot-trial cell: a campaign cell with a label and its sensor's name.
#[derive(Clone, Debug)]
pub struct TrialCell {
    /// What distinguishes it (object, sensor).
    pub label: String,
    /// "ideal" or "arm".
    pub sensor: String,
    /// The task and scene (its `table_m` is the table's longer side, 0.8 m).
    pub cell: Cell,
}

/// A cell's summary with its label and sensor.
#[derive(Clone, Debug, Serialize)]
pub struct TrialCellSummary {
    /// The cell's label.
    pub label: String,
    /// "ideal" or "arm".
    pub sensor: String,
    /// The same fields as every campaign cell.
    #[serde(flatten)]
    pub summary: CellSummary,
}

/// The summary of a robot-trial preset.
#[derive(Clone, Debug, Serialize)]
pub struct TrialSummary {
    /// The preset's name.
    pub preset: String,
    /// The poses of `paper-robot` (x, y, yaw in degrees); empty for random poses.
    pub poses_deg: Vec<[f64; 3]>,
    /// One summary per cell.
    pub cells: Vec<TrialCellSummary>,
}

/// Whether `preset` is one of this module's.
pub fn is_trial_preset(preset: &str) -> bool {
    matches!(
        preset,
        "paper-robot" | "paper-robot-random" | "robot-heldout"
    )
}

/// The sensor of a robot trial: the arm at its defaults changed by `arm` (`key=value`
/// settings, [`crate::arm::ArmConfig::apply`]), not keeping the wrench stream, or the ideal sensor with
/// the paper's noise.
pub fn trial_sensor(name: &str, arm: &[String]) -> Result<SensorKind> {
    match name.parse::<SensorKind>()? {
        SensorKind::Arm(mut cfg) => {
            cfg.apply(arm)?;
            cfg.record_wrenches = false;
            Ok(SensorKind::Arm(cfg))
        }
        k => Ok(k),
    }
}

fn prism_scene(shape: ConvexPolygon, height: f64, sensor: SensorKind) -> Result<Scenario> {
    let t = ROBOT_TABLE;
    let s = Scenario {
        shape,
        pose: Pose2::new(0.5 * (t[0] + t[2]), 0.5 * (t[1] + t[3]), 0.0)?,
        table: Bounds::new(t[0], t[1], t[2], t[3])?,
        sensor,
        sigma_p: 0.005,
        sigma_n: 6f64.to_radians(),
        tip_radius: 0.0125,
        height,
    };
    s.validate()?;
    Ok(s)
}

fn sensor_name(k: &SensorKind) -> &'static str {
    k.name()
}

/// The task of a robot-trial cell with 16 000 particles in `mode`, for `policy`: the
/// paper's task (the simulation study's) for the ideal sensor, the arm's task
/// ([`TaskSpec::arm_rectangle`]) for the arm.
fn preset_task(policy: &str, mode: &str, arm: bool) -> Result<TaskSpec> {
    if policy != "open-loop" && policy != "info" {
        return Err(DdafsError::InvalidArgument {
            name: "policy",
            reason: format!("unknown policy {policy:?}; available: open-loop, info"),
        });
    }
    let paper = match mode {
        "paper" => true,
        "ddafs" => false,
        other => {
            return Err(DdafsError::InvalidArgument {
                name: "mode",
                reason: format!("unknown mode {other:?}; expected paper or ddafs"),
            })
        }
    };
    let mut t = if arm {
        TaskSpec::arm_rectangle(16_000, paper)?
    } else {
        TaskSpec::paper_rectangle(16_000, paper)?
    };
    t.set_policy(policy)?;
    Ok(t)
}

/// The cells of a robot-trial preset with `policy` and the sensors named in `sensors`
/// ("ideal", "arm").
/// `arm` holds `key=value` settings for the arm ([`crate::arm::ArmConfig::apply`]).
pub fn trial_cells(
    preset: &str,
    policy: &str,
    sensors: &[&str],
    arm: &[String],
) -> Result<Vec<TrialCell>> {
    let mut objects: Vec<(String, ConvexPolygon, f64)> = Vec::new();
    let mut modes: Vec<&str> = vec!["ddafs"];
    match preset {
        "paper-robot" => {
            objects.push((
                "box 0.18x0.10x0.10".into(),
                ConvexPolygon::rectangle(0.18, 0.10)?,
                0.10,
            ));
            modes.insert(0, "paper");
        }
        "paper-robot-random" => {
            objects.push((
                "box 0.18x0.10x0.10".into(),
                ConvexPolygon::rectangle(0.18, 0.10)?,
                0.10,
            ));
        }
        "robot-heldout" => {
            objects.push((
                "box 0.22x0.12x0.10".into(),
                ConvexPolygon::rectangle(0.22, 0.12)?,
                0.10,
            ));
            objects.push((
                "box 0.15x0.08x0.08".into(),
                ConvexPolygon::rectangle(0.15, 0.08)?,
                0.08,
            ));
            objects.push((
                "box 0.25x0.15x0.12".into(),
                ConvexPolygon::rectangle(0.25, 0.15)?,
                0.12,
            ));
            let hex: Vec<Point2> = (0..6)
                .map(|i| {
                    let a = i as f64 * std::f64::consts::FRAC_PI_3;
                    Point2::new(0.07 * a.cos(), 0.07 * a.sin())
                })
                .collect();
            objects.push(("hexagon r0.07x0.10".into(), ConvexPolygon::new(hex)?, 0.10));
        }
        other => {
            return Err(DdafsError::InvalidArgument {
                name: "preset",
                reason: format!(
                    "unknown robot preset {other:?}; expected paper-robot, paper-robot-random or robot-heldout"
                ),
            })
        }
    }
    let mut cells = Vec::new();
    for (label, shape, height) in &objects {
        for &sensor in sensors {
            let kind = trial_sensor(sensor, arm)?;
            let is_arm = matches!(kind, SensorKind::Arm(_));
            let tasks: Vec<(&str, TaskSpec)> = modes
                .iter()
                .map(|&m| Ok((m, preset_task(policy, m, is_arm)?)))
                .collect::<Result<_>>()?;
            for (mode, task) in &tasks {
                cells.push(TrialCell {
                    label: label.clone(),
                    sensor: sensor_name(&kind).into(),
                    cell: Cell {
                        table_m: ROBOT_TABLE[2].max(ROBOT_TABLE[3]),
                        particles: 16_000,
                        mode: (*mode).into(),
                        policy: policy.into(),
                        task: task.clone(),
                        scenario: prism_scene(shape.clone(), *height, kind)?,
                    },
                });
            }
        }
    }
    Ok(cells)
}

/// The 9 poses of `paper-robot`: 3 positions × 3 yaws drawn from `seed`, each position
/// chosen so that the object lies on the table at all three yaws.
pub fn paper_robot_poses(scenario: &Scenario, seed: u64) -> Vec<Pose2> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x9A9E_5EED);
    let yaws: Vec<f64> = (0..3)
        .map(|_| rng.random::<f64>() * std::f64::consts::PI)
        .collect();
    let mut poses = Vec::new();
    while poses.len() < 9 {
        let p = random_pose(scenario, &mut rng);
        let fits = yaws.iter().all(|&yaw| {
            let mut s = scenario.clone();
            s.pose = Pose2 { yaw, ..p };
            s.validate().is_ok()
        });
        if fits {
            poses.extend(yaws.iter().map(|&yaw| Pose2 { yaw, ..p }));
        }
    }
    poses
}

/// Runs a robot-trial preset: `paper-robot` on its 9 poses × `runs` runs, or
/// `robot-heldout` on `episodes` random poses per cell (the same poses for every cell of
/// one object). Episodes run in parallel on `threads` threads; results do not depend on
/// the thread count. `progress` is called once per finished episode.
#[allow(clippy::too_many_arguments)]
pub fn run_trials(
    preset: &str,
    cells: &[TrialCell],
    episodes: usize,
    runs: usize,
    seed: u64,
    threads: Option<usize>,
    progress: &(dyn Fn() + Sync),
) -> Result<TrialSummary> {
    let pool = {
        let mut b = rayon::ThreadPoolBuilder::new();
        if let Some(t) = threads {
            b = b.num_threads(t.max(1));
        }
        b.build().map_err(|e| DdafsError::InvalidArgument {
            name: "threads",
            reason: e.to_string(),
        })?
    };
    let fixed = preset == "paper-robot";
    let poses = match cells.first() {
        Some(c) if fixed => paper_robot_poses(&c.cell.scenario, seed),
        _ => Vec::new(),
    };
    let n = if fixed { poses.len() * runs } else { episodes };
    pool.install(|| {
        let mut out = Vec::with_capacity(cells.len());
        for tc in cells {
            let records: Vec<Result<EpisodeRecord>> = (0..n)
                .into_par_iter()
                .map(|k| {
                    let mut s = tc.cell.scenario.clone();
                    s.pose = if fixed {
                        poses[k / runs]
                    } else {
                        let mut prng = ChaCha8Rng::seed_from_u64(
                            seed ^ (k as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15),
                        );
                        random_pose(&s, &mut prng)
                    };
                    let r = run_episode(&tc.cell.task, &s, seed.wrapping_add(1_000_003 * k as u64));
                    progress();
                    r
                })
                .collect();
            let records: Vec<EpisodeRecord> = records.into_iter().collect::<Result<_>>()?;
            out.push(TrialCellSummary {
                label: tc.label.clone(),
                sensor: tc.sensor.clone(),
                summary: summarise(&tc.cell, &records),
            });
        }
        Ok(TrialSummary {
            preset: preset.into(),
            poses_deg: poses
                .iter()
                .map(|p| [p.x, p.y, p.yaw.to_degrees()])
                .collect(),
            cells: out,
        })
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::arm::ArmConfig;

    #[test]
    fn arm_cells_run_the_arm_task_and_ideal_cells_the_papers() {
        use ddafs_core::task::EstimatorSpec;
        let stop_and_spurious = |t: &TaskSpec| match &t.subtasks[1].estimator {
            EstimatorSpec::Particles {
                stop_sigma,
                spurious_contact,
                ..
            } => (*stop_sigma, *spurious_contact),
            other => panic!("{other:?}"),
        };
        let cells = trial_cells("robot-heldout", "open-loop", &["ideal", "arm"], &[]).unwrap();
        for c in &cells {
            let (stop, eps) = stop_and_spurious(&c.cell.task);
            match c.sensor.as_str() {
                "arm" => {
                    assert_eq!((stop, eps), (Some(0.004), 0.05));
                    assert!(c.cell.task.reprobe.enabled());
                }
                "ideal" => assert_eq!((stop, eps), (Some(0.002), 0.0)),
                other => panic!("{other}"),
            }
        }
        // The paper's filter has neither, whatever the sensor.
        let paper = trial_cells("paper-robot", "open-loop", &["arm"], &[]).unwrap();
        let p = paper.iter().find(|c| c.cell.mode == "paper").unwrap();
        assert_eq!(stop_and_spurious(&p.cell.task), (None, 0.0));
        assert!(!p.cell.task.reprobe.enabled());
    }

    #[test]
    fn paper_robot_cells_and_poses() {
        let cells = trial_cells("paper-robot", "open-loop", &["arm"], &[]).unwrap();
        assert_eq!(cells.len(), 2);
        assert!(cells.iter().all(|c| c.sensor == "arm"));
        assert!(matches!(
            cells[0].cell.scenario.sensor,
            SensorKind::Arm(ArmConfig {
                record_wrenches: false,
                ..
            })
        ));
        let poses = paper_robot_poses(&cells[0].cell.scenario, 4);
        assert_eq!(poses.len(), 9);
        // 3 positions × 3 yaws, the same yaws at every position.
        for i in 0..3 {
            for j in 0..3 {
                assert_eq!(poses[3 * i + j].yaw, poses[j].yaw);
                assert_eq!(poses[3 * i + j].x, poses[3 * i].x);
            }
        }
        assert_eq!(poses, paper_robot_poses(&cells[0].cell.scenario, 4));
        assert_ne!(poses, paper_robot_poses(&cells[0].cell.scenario, 5));
        assert!(matches!(
            trial_cells("paper-robot", "nope", &["arm"], &[]),
            Err(ddafs_core::DdafsError::InvalidArgument { name: "policy", reason, .. })
                if reason.contains("unknown policy \"nope\"")
        ));
        assert!(matches!(
            trial_cells("nope", "open-loop", &["arm"], &[]),
            Err(ddafs_core::DdafsError::InvalidArgument { name: "preset", reason, .. })
                if reason.contains("unknown robot preset \"nope\"")
        ));
        assert!(matches!(
            trial_cells("paper-robot", "open-loop", &["laser"], &[]),
            Err(ddafs_core::DdafsError::InvalidArgument { name: "sensor", reason, .. })
                if reason.contains("unknown sensor \"laser\"")
        ));
        let held = trial_cells("robot-heldout", "open-loop", &["ideal", "arm"], &[]).unwrap();
        assert_eq!(held.len(), 8);
        // The same box at random poses: ddafs mode only, with the policy asked for.
        let random = trial_cells("paper-robot-random", "info", &["arm"], &[]).unwrap();
        assert_eq!(random.len(), 1);
        assert_eq!(random[0].cell.mode, "ddafs");
        assert_eq!(random[0].cell.task.subtasks[1].policy.name(), "info");
        assert!(is_trial_preset("paper-robot-random"));
        let soft = trial_cells(
            "paper-robot",
            "open-loop",
            &["arm"],
            &["friction=0.3".into()],
        )
        .unwrap();
        assert!(matches!(soft[0].cell.scenario.sensor, SensorKind::Arm(c) if c.friction == 0.3));
        assert!(matches!(
            trial_cells(
                "paper-robot",
                "open-loop",
                &["arm"],
                &["friction=-1".into()]
            ),
            Err(ddafs_core::DdafsError::InvalidArgument {
                name: "arm.friction",
                ..
            })
        ));
        assert!(matches!(
            trial_cells("paper-robot", "open-loop", &["arm"], &["mass=1".into()]),
            Err(ddafs_core::DdafsError::InvalidArgument { name: "arm", reason, .. })
                if reason.contains("unknown arm parameter \"mass\"")
        ));
    }
}
