//! `ddafs`: run a localisation episode you can watch, or the paper's simulation study.
//!
//! ```text
//! ddafs demo [--seed S] [--task FILE|NAME] [--particles N] [--paper] [--policy open-loop|info]
//!            [--pose X Y YAW_DEG | --pose X Y Z ROLL_DEG PITCH_DEG YAW_DEG]
//!            [--sensor ideal|ideal-exact|arm] [--arm KEY=VALUE ...] [--faults harsh|KEY=VALUE ...]
//!            [--record OUT.mcap [--profile foxglove|ros2]] [--plot DIR]
//! ddafs campaign --preset paper-fig8|paper-fig9|ablation [--episodes N] [--seed S] [--threads T]
//!                [--policy open-loop|info] [--task FILE] [--json] [--particles N,..] [--mode M]
//!                [--sensor ideal|ideal-exact|arm]
//! ddafs campaign --preset paper-robot|paper-robot-random|robot-heldout [--runs R] [--episodes N] [--sensor ideal|arm|both]
//!                [--policy open-loop|info] [--arm KEY=VALUE ...] [--faults harsh|KEY=VALUE ...]
//! ddafs campaign --preset plate-6dof [--episodes N] [--seed S] [--task FILE]
//!                [--sensor ideal|ideal-exact|arm|both] [--arm KEY=VALUE ...] [--faults ...]
//! ddafs campaign --preset human-experiment [--episodes N] [--seed S] [--task FILE]
//!                [--sensor ideal|ideal-exact|arm] [--arm KEY=VALUE ...] [--faults ...]
//! ddafs campaign --preset decoupling [--episodes N] [--seed S] [--mode ROW]
//!                [--sensor ideal|ideal-exact|arm] [--arm KEY=VALUE ...] [--faults ...]
//! ddafs sensing-stats [--contacts N] [--seed S] [--json] [--arm KEY=VALUE ...] [--faults ...]
//!            [--record OUT.mcap] [--plot DIR]
//! ddafs replay LOG.mcap|BAG [--task FILE] [--rectangle L W | --polygon X,Y,...] [--table X0 Y0 X1 Y1]
//!              [--seed S] [--lenient] [--contacts-from-wrenches] [--arm KEY=VALUE ...]
//!              [--bag KEY=VALUE ...] [--json]
//! ddafs plot LOG.mcap --out DIR
//! ddafs report [--only ID,...] [--check] [--out docs/results] [--readme README.md]
//! (campaign also takes --plot DIR)
//! ```
//!
//! `--task` takes a task file or a built-in task's name. A 6-DOF task (`--task plate-6dof`,
//! `plate-6dof-arm`, ...) runs the `plate-6dof` preset's V-block on its plate over the
//! 0.5 × 0.8 m table, at a random pose drawn from the seed (or `--pose` with six numbers),
//! with the 3-D ideal sensor or the arm; `--record` writes it as a 6-DOF MCAP log (foxglove
//! profile only; no `--plot`), which `ddafs replay` recognises from its setup and replays
//! through a `Localizer3` (docs/recording.md).

use std::process::ExitCode;

/// The heap meter counts what the program holds live, for the decoupling preset's peak
/// memory per row.
#[global_allocator]
static HEAP: ddafs_heap::HeapMeter = ddafs_heap::HeapMeter;

use clap::{Parser, Subcommand};
use ddafs_core::{Bounds, ConvexPolygon, Point2, Pose2, TaskSpec};
use ddafs_sim::arm::{sensing_errors, ArmConfig};
use ddafs_sim::campaign::CampaignSummary;
use ddafs_sim::record::{self, RecordOptions, ReplayOptions};
use ddafs_sim::request::{CampaignOutcome, CampaignRequest};
use ddafs_sim::trials::{is_trial_preset, TrialSummary};
use ddafs_sim::{run_episode_with, Scenario};
use indicatif::{ProgressBar, ProgressStyle};

#[derive(Parser)]
#[command(
    name = "ddafs",
    version,
    about = "Touch-based object localisation (D-DAFS)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// One episode of the paper's task on its 1 m table, printed sweep by sweep.
    Demo {
        /// Seed of the episode (estimator and sensor noise).
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// A task file (TOML) or a built-in task's name (e.g. `plate-6dof`: a 6-DOF episode
        /// of the V-block on its plate); the paper's rectangle task by default.
        #[arg(long)]
        task: Option<std::path::PathBuf>,
        /// S2 particles (with the built-in task).
        #[arg(long, default_value_t = 16000)]
        particles: usize,
        /// The paper's hand-off and pruning-only filter instead of ddafs's defaults.
        #[arg(long)]
        paper: bool,
        /// S2 policy: open-loop (the paper's face sequence) or info (Eq. 1); the task's own
        /// if not given.
        #[arg(long)]
        policy: Option<String>,
        /// True object pose x y yaw_deg; for a 6-DOF task also x y z roll_deg pitch_deg
        /// yaw_deg (default: a random pose of the plate-6dof preset, from the seed).
        #[arg(long, num_args = 3..=6, value_names = ["X", "Y", "YAW_DEG"], allow_negative_numbers = true)]
        pose: Option<Vec<f64>>,
        /// Sensor: `ideal` (the reported stop carries the arm's stop error), `ideal-exact`
        /// (the paper's exact stop) or `arm` (1 kHz guarded motion, 50 N stop, wrist FT sensor
        /// at its defaults).
        #[arg(long, default_value = "ideal")]
        sensor: String,
        /// An arm parameter, key=value (repeatable), with `--sensor arm`.
        #[arg(long = "arm", value_name = "KEY=VALUE")]
        arm: Vec<String>,
        /// Sensor faults of the arm (repeatable): a profile (`harsh`, `none`) or
        /// key=value (e.g. `spike_rate=0.5`), applied in order; see docs/faults.md.
        #[arg(long = "faults", value_name = "PROFILE|KEY=VALUE")]
        faults: Vec<String>,
        /// Record the episode to this MCAP file (Foxglove's schemas; see README).
        #[arg(long, value_name = "OUT.mcap")]
        record: Option<std::path::PathBuf>,
        /// The recording's profile: `foxglove` (Foxglove's schemas and ddafs's JSON topics)
        /// or `ros2` (a rosbag2 MCAP file of standard ROS 2 types in CDR; docs/ros2.md).
        #[arg(long, default_value = "foxglove", requires = "record")]
        profile: String,
        /// Write PNGs of the belief (grid.png, particles.png) into this directory.
        #[arg(long, value_name = "DIR")]
        plot: Option<std::path::PathBuf>,
        /// Testing aid: abort the process after this many sweeps, as a kill would.
        #[arg(long, hide = true)]
        abort_after: Option<usize>,
    },
    /// The arm's contact-estimate errors against the truth over many random contacts with
    /// the paper-robot box, at the arm's default settings.
    SensingStats {
        /// An arm parameter, key=value (repeatable).
        #[arg(long = "arm", value_name = "KEY=VALUE")]
        arm: Vec<String>,
        /// Sensor faults of the arm (repeatable): a profile (`harsh`, `none`) or
        /// key=value (e.g. `spike_rate=0.5`), applied in order; see docs/faults.md.
        #[arg(long = "faults", value_name = "PROFILE|KEY=VALUE")]
        faults: Vec<String>,
        /// Contacts to measure.
        #[arg(long, default_value_t = 2000)]
        contacts: usize,
        /// Seed.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Regenerate the results tables (docs/results/*.md and .json, the README's headline)
    /// from the commands that produce them, or check committed ones with --check.
    Report {
        /// Sections to run (comma-separated): regression, sensing, fig9, fig9-exact,
        /// fig8-info, ablation, robot, robot-random, heldout; all if absent.
        #[arg(long, value_delimiter = ',')]
        only: Vec<String>,
        /// Directory of the result pages.
        #[arg(long, default_value = "docs/results")]
        out: std::path::PathBuf,
        /// Re-run the sections (default: the cheap ones, regression and sensing) and
        /// compare their figures with the committed JSON instead of writing anything.
        #[arg(long)]
        check: bool,
        /// The README whose headline block is rewritten (after writing the sections).
        #[arg(long, default_value = "README.md")]
        readme: std::path::PathBuf,
    },
    /// Re-run the estimator on the observations of an MCAP log, or on the guarded moves of
    /// a rosbag2 bag, and print the estimate.
    Replay {
        /// The log (a `ddafs demo --record` file, planar or 6-DOF, a robot's log with
        /// /ddafs/observation, or a rosbag2 bag: an MCAP file of CDR messages or a
        /// directory with metadata.yaml).
        log: std::path::PathBuf,
        /// A task file (TOML) instead of the recorded task.
        #[arg(long)]
        task: Option<std::path::PathBuf>,
        /// The object as a rectangle, length and width in metres (logs without a setup).
        #[arg(long, num_args = 2, value_names = ["L", "W"])]
        rectangle: Option<Vec<f64>>,
        /// The object as a convex polygon x1,y1,x2,y2,... counter-clockwise, metres.
        #[arg(
            long,
            value_delimiter = ',',
            allow_negative_numbers = true,
            conflicts_with = "rectangle"
        )]
        polygon: Option<Vec<f64>>,
        /// The table bounds, metres (logs without a setup).
        #[arg(long, num_args = 4, value_names = ["X0", "Y0", "X1", "Y1"], allow_negative_numbers = true)]
        table: Option<Vec<f64>>,
        /// The estimator's seed instead of the recorded one.
        #[arg(long)]
        seed: Option<u64>,
        /// Use the complete chunks of a truncated or damaged file instead of failing.
        #[arg(long)]
        lenient: bool,
        /// Compute each sweep's contact from its /wrench samples (stop threshold, averaging
        /// window and sensor geometry of the arm, changed by --arm) instead of the logged
        /// contact.
        #[arg(long)]
        contacts_from_wrenches: bool,
        /// An arm parameter for --contacts-from-wrenches or a bag's contacts, key=value
        /// (repeatable), e.g. `--arm threshold=40 --arm sensor_offset=0.15`.
        #[arg(long = "arm", value_name = "KEY=VALUE")]
        arm: Vec<String>,
        /// A rosbag2 option, key=value (repeatable): wrench_topic, tf_topic, pose_topic,
        /// table_frame, tool_frame, move_topic, moves (auto|topic|motion), motion_speed,
        /// motion_rest, sweep_height, z_tolerance, max_gap; see docs/ros2.md.
        #[arg(long = "bag", value_name = "KEY=VALUE")]
        bag: Vec<String>,
        /// Print one JSON document.
        #[arg(long)]
        json: bool,
    },
    /// Pictures of a recorded episode: grid.png and particles.png.
    Plot {
        /// The log.
        log: std::path::PathBuf,
        /// Output directory.
        #[arg(long, default_value = ".")]
        out: std::path::PathBuf,
    },
    /// Many episodes per configuration, summarised (the paper's Fig. 8/9 study).
    Campaign {
        /// paper-fig8 (1 m table), paper-fig9 (1 m and 2 m), paper-robot (the robot trials:
        /// 9 poses × 3 runs on a 0.5 × 0.8 m table), paper-robot-random (the same box at
        /// --episodes random poses), robot-heldout (other prisms), plate-6dof (the 6-DOF
        /// task on an off-centre V-block on a raised, tilted plate: z ±10 mm, roll and
        /// pitch ±3°; the 3-D ideal sensor, the arm, or both), human-experiment (the
        /// table's subtasks, then the V-block anywhere on a table placed within ±3 cm and
        /// ±3°; the arm) or decoupling (the human experiment's chain against one 6-DOF
        /// particle stage with its budget, ten times it, and annealed, on the same scenes;
        /// --mode picks one row: chain, single-6dof, single-6dof-10x,
        /// single-6dof-annealed).
        #[arg(long)]
        preset: String,
        /// Episodes per cell (paper-robot: ignored, 9 poses × --runs).
        #[arg(long, default_value_t = 100)]
        episodes: usize,
        /// Runs per pose (paper-robot).
        #[arg(long, default_value_t = 3)]
        runs: usize,
        /// Sensor: ideal (stop with the arm's stop error), ideal-exact (the paper's exact
        /// stop), arm, or both (ideal and arm; robot presets and plate-6dof); default ideal
        /// for paper-fig* and plate-6dof, arm for paper-robot and paper-robot-random, both
        /// for robot-heldout.
        #[arg(long)]
        sensor: Option<String>,
        /// An arm parameter, key=value (repeatable), e.g. `--arm friction=0.3`; see
        /// `ArmConfig` for the names and defaults.
        #[arg(long = "arm", value_name = "KEY=VALUE")]
        arm: Vec<String>,
        /// Sensor faults of the arm (repeatable): a profile (`harsh`, `none`) or
        /// key=value (e.g. `spike_rate=0.5`), applied in order; see docs/faults.md.
        #[arg(long = "faults", value_name = "PROFILE|KEY=VALUE")]
        faults: Vec<String>,
        /// Base seed.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Worker threads (default: one per core).
        #[arg(long)]
        threads: Option<usize>,
        /// S2 policy: open-loop (the paper's face sequence) or info (Eq. 1). With --task,
        /// the task file's own policy unless given.
        #[arg(long)]
        policy: Option<String>,
        /// A task file replacing the paper's task in every cell; each cell still sets the
        /// particle count, and `paper` cells switch its particle filter to the paper's.
        #[arg(long)]
        task: Option<std::path::PathBuf>,
        /// Print one JSON document instead of tables.
        #[arg(long)]
        json: bool,
        /// Run only the cells with these particle counts (comma-separated).
        #[arg(long, value_delimiter = ',')]
        particles: Vec<usize>,
        /// Run only the cells of this mode (paper or ddafs).
        #[arg(long)]
        mode: Option<String>,
        /// Write the error histograms per particle count (campaign_errors.png) here.
        #[arg(long, value_name = "DIR")]
        plot: Option<std::path::PathBuf>,
    },
}

fn load_task(path: &std::path::Path) -> Result<TaskSpec, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    TaskSpec::from_toml_str(&text).map_err(|e| format!("{}: {e}", path.display()))
}

#[allow(clippy::too_many_arguments)]
fn demo(
    seed: u64,
    task: Option<std::path::PathBuf>,
    particles: usize,
    paper: bool,
    policy: Option<String>,
    pose: Option<Vec<f64>>,
    sensor: &str,
    arm: &[String],
    faults: &[String],
    record_to: Option<std::path::PathBuf>,
    profile: &str,
    plot: Option<std::path::PathBuf>,
    abort_after: Option<usize>,
) -> Result<(), String> {
    let profile: record::Profile = profile
        .parse()
        .map_err(|e: record::RecordError| e.to_string())?;
    if profile == record::Profile::Ros2 && plot.is_some() {
        return Err("--plot reads a foxglove recording: record the ros2 profile without --plot (plot from a foxglove run)".into());
    }
    let mut spec = match task {
        // A file, or else a built-in task's name.
        Some(p) if !p.exists() && TaskSpec::builtin(&p.to_string_lossy()).is_ok() => {
            TaskSpec::builtin(&p.to_string_lossy()).map_err(|e| e.to_string())?
        }
        Some(p) => load_task(&p)?,
        None => TaskSpec::paper_rectangle(particles, paper).map_err(|e| e.to_string())?,
    };
    if let Some(p) = &policy {
        spec.set_policy(p).map_err(|e| e.to_string())?;
    }
    if spec.is_spatial() {
        return demo3(
            &spec,
            seed,
            pose,
            sensor,
            arm,
            faults,
            record_to,
            profile,
            plot,
            abort_after,
        );
    }
    let truth = match pose {
        Some(v) if v.len() != 3 => {
            return Err(format!(
                "--pose takes x y yaw_deg (six numbers for a 6-DOF task), got {} numbers",
                v.len()
            ))
        }
        Some(v) => Pose2::new(v[0], v[1], v[2].to_radians()).map_err(|e| e.to_string())?,
        None => Pose2 {
            x: 0.62,
            y: 0.41,
            yaw: 40f64.to_radians(),
        },
    };
    let mut scenario = Scenario::paper(1.0, truth).map_err(|e| e.to_string())?;
    scenario.sensor = demo_sensor(sensor, arm, faults)?;
    scenario.validate().map_err(|e| e.to_string())?;
    println!(
        "task {:?}: a 0.25 × 0.15 m rectangle on a {:.1} m table, truth ({:.4}, {:.4}, {:.1}°), seed {seed}, sensor {sensor}",
        spec.name,
        scenario.table.width(),
        truth.x,
        truth.y,
        truth.yaw.to_degrees()
    );
    println!("  -- start {}", spec.subtasks[0].name);
    let mut i = 0;
    let mut print = |s: &ddafs_sim::SweepRecord, events: &[ddafs_core::task::Event]| {
        let name = &spec.subtasks[s.subtask].name;
        let outcome = match (&s.contact, s.blocked) {
            (_, true) => "blocked at start".to_string(),
            (Some(c), _) => format!("CONTACT at ({:.4}, {:.4})", c.point().x, c.point().y),
            (None, _) => "no contact".to_string(),
        };
        println!(
            "{name} sweep {i:3}: ({:.3}, {:.3}) -> ({:.3}, {:.3})  {outcome}  [{:.2} ms]",
            s.executed.start().x,
            s.executed.start().y,
            s.executed.end().x,
            s.executed.end().y,
            s.compute_s * 1e3
        );
        for e in events {
            println!("  -- {}", e.message);
        }
        i += 1;
    };
    // Plots come from a recording: a temporary one in the plot directory if none was asked for.
    let record_path = match (&record_to, &plot) {
        (Some(p), _) => Some(p.clone()),
        (None, Some(d)) => {
            std::fs::create_dir_all(d).map_err(|e| format!("{}: {e}", d.display()))?;
            Some(d.join("episode.mcap"))
        }
        (None, None) => None,
    };
    let rec = match &record_path {
        None => run_episode_with(&spec, &scenario, seed, &mut print).map_err(|e| e.to_string())?,
        Some(path) => record::record_episode_with(
            &spec,
            &scenario,
            seed,
            path,
            RecordOptions {
                // The plots read a Foxglove recording.
                profile: if record_to.is_some() {
                    profile
                } else {
                    record::Profile::Foxglove
                },
                ..RecordOptions::default()
            },
            &mut |step| {
                if step.lost.is_none() {
                    print(step.record, step.events);
                }
                if abort_after.is_some_and(|n| step.index + 1 >= n) {
                    std::process::abort();
                }
            },
        )
        .map_err(|e| e.to_string())?,
    };
    if let Some(why) = &rec.lost {
        println!("  -- estimator lost: {why}");
    }
    let e = rec.estimate_pose;
    println!(
        "truth    ({:.4}, {:.4}, {:.2}°)",
        truth.x,
        truth.y,
        truth.yaw.to_degrees()
    );
    println!(
        "estimate ({:.4}, {:.4}, {:.2}°)",
        e.x,
        e.y,
        e.yaw.to_degrees()
    );
    if !rec.wrenches.is_empty() {
        let peak = rec
            .wrenches
            .iter()
            .map(|w| (w.force[0].powi(2) + w.force[1].powi(2) + w.force[2].powi(2)).sqrt())
            .fold(0.0, f64::max);
        let t: f64 = rec.sweeps.iter().map(|s| s.duration_s).sum();
        println!(
            "arm      {} FT samples over {:.1} s of motion, peak |F| {:.1} N",
            rec.wrenches.len(),
            t,
            peak
        );
    }
    if !rec.faults.is_empty() {
        println!("faults   {}", fault_line(&rec.faults));
    }
    println!(
        "error    {:.2} mm, {:.2}°  -> {}  ({} sweeps, path {:.2} m, compute {:.1} ms)",
        rec.error_translation * 1e3,
        rec.error_yaw.to_degrees(),
        if rec.success { "SUCCESS" } else { "FAILURE" },
        rec.sweeps.len(),
        rec.path_length,
        rec.compute_time_s * 1e3
    );
    if let Some(p) = &record_to {
        println!("recorded {}", p.display());
    }
    if let (Some(dir), Some(path)) = (&plot, &record_path) {
        let log = record::read_log(path, false).map_err(|e| e.to_string())?;
        for f in record::plot_episode(&log, dir).map_err(|e| e.to_string())? {
            println!("wrote {}", f.display());
        }
    }
    Ok(())
}

/// `ddafs demo` with a 6-DOF task: the `plate-6dof` preset's V-block on its plate.
#[allow(clippy::too_many_arguments)]
fn demo3(
    spec: &TaskSpec,
    seed: u64,
    pose: Option<Vec<f64>>,
    sensor: &str,
    arm: &[String],
    faults: &[String],
    record_to: Option<std::path::PathBuf>,
    profile: record::Profile,
    plot: Option<std::path::PathBuf>,
    abort_after: Option<usize>,
) -> Result<(), String> {
    use ddafs_core::geometry::pose3::Pose3;
    use rand::SeedableRng;
    if plot.is_some() {
        return Err("--plot draws planar episodes; record a 6-DOF one with --record".into());
    }
    if profile != record::Profile::Foxglove {
        return Err("--profile ros2: rosbag2 recording of 6-DOF episodes is not supported; use the foxglove profile".into());
    }
    let t = ddafs_sim::episode3::PLATE_TABLE;
    let table = Bounds::new(t[0], t[1], t[2], t[3]).map_err(|e| e.to_string())?;
    let mesh = std::sync::Arc::new(ddafs_sim::episode3::plate_part().map_err(|e| e.to_string())?);
    let truth = match pose.as_deref() {
        None => {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0xDE30_6D0F);
            Ok(ddafs_sim::episode3::random_pose3(&mesh, &table, &mut rng))
        }
        Some([x, y, yaw]) => Pose3::new(*x, *y, 0.0, 0.0, 0.0, yaw.to_radians()),
        Some([x, y, z, roll, pitch, yaw]) => Pose3::new(
            *x,
            *y,
            *z,
            roll.to_radians(),
            pitch.to_radians(),
            yaw.to_radians(),
        ),
        Some(v) => {
            return Err(format!(
                "--pose takes x y yaw_deg or x y z roll_deg pitch_deg yaw_deg, got {} numbers",
                v.len()
            ))
        }
    }
    .map_err(|e| e.to_string())?;
    let mut scenario = ddafs_sim::Scenario3::new(mesh, truth, table).map_err(|e| e.to_string())?;
    if spec.table_count() > 0 {
        // The human experiment's scene: the table placed at a random pose in the robot
        // frame and its top at a random height and tilt, the part anywhere on it (from the
        // seed); `--pose` sets the part's pose on the table.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0xDE30_7AB1);
        let scene = ddafs_sim::human_experiment_scene(&mut rng).map_err(|e| e.to_string())?;
        let pose = if pose.is_some() { truth } else { scene.pose };
        scenario = ddafs_sim::Scenario3::new(scene.mesh.clone(), pose, scene.table)
            .and_then(|s| s.with_table_pose(scene.table_pose))
            .map_err(|e| e.to_string())?;
    }
    scenario.tip_radius = spec.tip_radius;
    scenario.sensor = demo_sensor(sensor, arm, faults)?;
    scenario.validate().map_err(|e| e.to_string())?;
    let deg = |p: &Pose3| {
        format!(
            "({:.4}, {:.4}, {:.4}, {:.2}°, {:.2}°, {:.2}°)",
            p.x,
            p.y,
            p.z,
            p.roll.to_degrees(),
            p.pitch.to_degrees(),
            p.yaw.to_degrees()
        )
    };
    let tp = scenario.table_pose;
    println!(
        "task {:?}: the plate-6dof V-block on its plate over a {:.1} × {:.1} m table at ({:.4}, {:.4}, {:.2}°) in the robot frame, the part at {} on it, seed {seed}, sensor {sensor}",
        spec.name,
        table.width(),
        table.height(),
        tp.x,
        tp.y,
        tp.yaw.to_degrees(),
        deg(&scenario.pose),
    );
    // The truth the estimate is scored against: the part in the robot frame.
    let truth = scenario.true_pose_robot();
    let mut print = |step: &ddafs_sim::Step3<'_>| {
        let name = &spec.subtasks[step.subtask].name;
        let o = step.observation;
        let outcome = match (&o.contact, o.blocked) {
            (_, true) => "blocked at start".to_string(),
            (Some(c), _) => {
                let p = c.point();
                format!("CONTACT at ({:.4}, {:.4}, {:.4})", p.x, p.y, p.z)
            }
            (None, _) => "no contact".to_string(),
        };
        let (a, b) = (o.travelled.start(), o.travelled.end());
        println!(
            "{name} sweep {:3}: ({:.3}, {:.3}, {:.3}) -> ({:.3}, {:.3}, {:.3})  {outcome}  [{:.2} ms]",
            step.index,
            a.x,
            a.y,
            a.z,
            b.x,
            b.y,
            b.z,
            step.record.compute_s * 1e3
        );
        for e in step.events {
            println!("  -- {}", e.message);
        }
        if abort_after.is_some_and(|n| step.index + 1 >= n) {
            std::process::abort();
        }
    };
    let rec = match &record_to {
        None => ddafs_sim::run_episode3_observed(spec, &scenario, seed, &mut print)
            .map_err(|e| e.to_string())?,
        Some(path) => record::record_episode3_with(
            spec,
            &scenario,
            seed,
            path,
            RecordOptions::default(),
            &mut print,
        )
        .map_err(|e| e.to_string())?,
    };
    if let Some(why) = &rec.lost {
        println!("  -- estimator lost: {why}");
    }
    let e = Pose3::from_slice(&rec.estimate).map_err(|e| e.to_string())?;
    println!("truth    {}", deg(&truth));
    println!("estimate {}", deg(&e));
    println!(
        "error    {:.2} mm, {:.2}°  -> {}  ({} sweeps, {} of S3; {})",
        rec.error_translation * 1e3,
        rec.error_rotation.to_degrees(),
        if rec.success { "SUCCESS" } else { "FAILURE" },
        rec.sweeps.len(),
        rec.s3_sweeps,
        rec.finish_reason.as_deref().unwrap_or("unfinished")
    );
    if let Some(p) = &record_to {
        println!("recorded {}", p.display());
    }
    Ok(())
}

/// `ddafs replay` of a 6-DOF log.
fn replay3(log: &std::path::Path, opts: &ReplayOptions, json: bool) -> Result<(), String> {
    let (contents, r) = record::replay3_file(log, opts).map_err(|e| e.to_string())?;
    let e = r.estimate;
    if json {
        let doc = serde_json::json!({
            "log": log.display().to_string(),
            "dofs": 6,
            "task": r.task_name,
            "seed": r.seed,
            "observations_in_log": r.observations_in_log,
            "observations_used": r.observations_used,
            "estimate": e.to_array(),
            "covariance": r.covariance.map(|c| (0..36).map(|k| c[(k / 6, k % 6)]).collect::<Vec<_>>()),
            "subtask": r.subtask,
            "finish_reason": r.finish_reason,
            "log_exhausted": r.log_exhausted,
            "lost": r.lost,
            "plan_mismatches": r.plan_mismatches,
            "matches_recording": r.matches_recording,
            "table_pose": r.table_estimate.as_ref().map(|t| t.pose),
            "table_top": r.table_estimate.as_ref().and_then(|t| t.top),
            "table_matches_recording": r.table_matches_recording,
            "incomplete": contents.incomplete,
        });
        println!(
            "{}",
            serde_json::to_string_pretty(&doc).map_err(|e| e.to_string())?
        );
        return Ok(());
    }
    if let Some(why) = &contents.incomplete {
        println!("warning: {why}");
    }
    println!(
        "replayed {} of {} 6-DOF observations of {} with task {:?}, seed {}",
        r.observations_used,
        r.observations_in_log,
        log.display(),
        r.task_name,
        r.seed
    );
    if let Some(why) = &r.lost {
        println!("  -- estimator lost: {why}");
    }
    if r.log_exhausted {
        println!("  -- the log ended before the task did");
    }
    if r.plan_mismatches > 0 {
        println!(
            "  -- {} recorded sweeps differ from the ones this task plans",
            r.plan_mismatches
        );
    }
    println!(
        "estimate ({:.4}, {:.4}, {:.4}, {:.2}°, {:.2}°, {:.2}°){}",
        e.x,
        e.y,
        e.z,
        e.roll.to_degrees(),
        e.pitch.to_degrees(),
        e.yaw.to_degrees(),
        match &r.finish_reason {
            Some(f) => format!("  ({f})"),
            None => String::new(),
        }
    );
    match r.matches_recording {
        Some(true) => println!("identical to the recorded estimate"),
        Some(false) => println!("differs from the recorded estimate"),
        None => {}
    }
    if let Some(t) = &r.table_estimate {
        println!(
            "table at ({:.4}, {:.4}, {:.2}°) in the robot frame{}{}",
            t.pose[0],
            t.pose[1],
            t.pose[2].to_degrees(),
            match t.top {
                Some([z, roll, pitch]) => format!(
                    ", its top at {z:.4} m, roll {:.2}°, pitch {:.2}°",
                    roll.to_degrees(),
                    pitch.to_degrees()
                ),
                None => String::new(),
            },
            match r.table_matches_recording {
                Some(true) => " (identical to the recorded table beliefs)",
                Some(false) => " (differs from the recorded table beliefs)",
                None => "",
            }
        );
    }
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn replay(
    log: &std::path::Path,
    task: Option<std::path::PathBuf>,
    rectangle: Option<Vec<f64>>,
    polygon: Option<Vec<f64>>,
    table: Option<Vec<f64>>,
    seed: Option<u64>,
    lenient: bool,
    contacts_from_wrenches: bool,
    arm: &[String],
    bag: &[String],
    json: bool,
) -> Result<(), String> {
    let mut cfg = ArmConfig::default();
    cfg.apply(arm).map_err(|e| e.to_string())?;
    let from_wrenches = contacts_from_wrenches.then_some(cfg);
    let mut bag_opts = record::BagOptions::default();
    bag_opts.apply(bag).map_err(|e| e.to_string())?;
    if !arm.is_empty() && !contacts_from_wrenches {
        // For a bag; replay refuses it for a ddafs log.
        bag_opts.arm = Some(cfg);
    }
    let shape = match (rectangle, polygon) {
        (Some(r), _) => Some(ConvexPolygon::rectangle(r[0], r[1]).map_err(|e| e.to_string())?),
        (None, Some(p)) => {
            if p.len() < 6 || p.len() % 2 != 0 {
                return Err(format!(
                    "--polygon needs at least three x,y pairs, got {} numbers",
                    p.len()
                ));
            }
            let v = p.chunks(2).map(|c| Point2::new(c[0], c[1])).collect();
            Some(ConvexPolygon::new(v).map_err(|e| format!("--polygon: {e}"))?)
        }
        (None, None) => None,
    };
    let table = match table {
        Some(t) => Some(Bounds::new(t[0], t[1], t[2], t[3]).map_err(|e| format!("--table: {e}"))?),
        None => None,
    };
    let opts = ReplayOptions {
        task: task.as_deref().map(load_task).transpose()?,
        shape,
        table,
        seed,
        lenient,
        contacts_from_wrenches: from_wrenches,
        bag: bag_opts,
    };
    let (contents, r) = match record::replay_file(log, &opts) {
        // A 6-DOF recording: replayed through a Localizer3.
        Err(record::RecordError::SpatialLog { .. }) => return replay3(log, &opts, json),
        r => r.map_err(|e| e.to_string())?,
    };
    let e = r.estimate;
    if json {
        let doc = serde_json::json!({
            "log": log.display().to_string(),
            "task": r.task_name,
            "seed": r.seed,
            "observations_in_log": r.observations_in_log,
            "observations_used": r.observations_used,
            "estimate": {"x": e.x, "y": e.y, "yaw": e.yaw, "subtask": e.subtask,
                "covariance": (0..9).map(|k| e.covariance[(k / 3, k % 3)]).collect::<Vec<_>>()},
            "state": format!("{:?}", r.state),
            "log_exhausted": r.log_exhausted,
            "lost": r.lost,
            "plan_mismatches": r.plan_mismatches,
            "matches_recording": r.matches_recording,
            "incomplete": contents.incomplete,
            "bag": contents.bag,
        });
        println!(
            "{}",
            serde_json::to_string_pretty(&doc).map_err(|e| e.to_string())?
        );
        return Ok(());
    }
    if let Some(why) = &contents.incomplete {
        println!("warning: {why}");
    }
    println!(
        "replayed {} of {} {} of {} with task {:?}, seed {}",
        r.observations_used,
        r.observations_in_log,
        if contents.bag {
            "guarded moves (contacts from the wrenches)"
        } else {
            "observations"
        },
        log.display(),
        r.task_name,
        r.seed
    );
    if let Some(why) = &r.lost {
        println!("  -- estimator lost: {why}");
    }
    if r.log_exhausted {
        println!("  -- the log ended before the task did");
    }
    if r.plan_mismatches > 0 {
        println!(
            "  -- {} recorded sweeps differ from the ones this task plans",
            r.plan_mismatches
        );
    }
    match e.yaw {
        Some(y) => println!(
            "estimate ({:.4}, {:.4}, {:.2}°)  σ = ({:.2} mm, {:.2} mm, {:.2}°)",
            e.x,
            e.y,
            y.to_degrees(),
            e.covariance[(0, 0)].sqrt() * 1e3,
            e.covariance[(1, 1)].sqrt() * 1e3,
            e.covariance[(2, 2)].sqrt().to_degrees()
        ),
        None => println!("estimate ({:.4}, {:.4}), yaw not estimated", e.x, e.y),
    }
    match r.matches_recording {
        Some(true) => println!("identical to the recorded estimate"),
        Some(false) => println!("differs from the recorded estimate"),
        None => {}
    }
    Ok(())
}

fn plot(log: &std::path::Path, out: &std::path::Path) -> Result<(), String> {
    let contents = record::read_log(log, false).map_err(|e| e.to_string())?;
    let files = record::plot_episode(&contents, out).map_err(|e| e.to_string())?;
    if files.is_empty() {
        return Err(format!("{}: no belief recorded to plot", log.display()));
    }
    for f in files {
        println!("wrote {}", f.display());
    }
    Ok(())
}

fn print_table(s: &CampaignSummary) {
    println!("preset {}", s.preset);
    println!(
        "{:>6} {:>9} {:>6} {:>9} {:>8} | {:>8} {:>8} {:>8} | {:>7} {:>7} {:>7} | {:>6} {:>7} {:>9} {:>9} {:>9}",
        "table", "particles", "mode", "policy", "success", "e med mm", "e p90", "e max", "yaw med", "p90", "max", "sweeps", "S2 mean", "S2 ms med", "S2 ms p90", "S1 ms med"
    );
    for c in &s.cells {
        println!(
            "{:>5.1}m {:>9} {:>6} {:>9} {:>4}/{:<3} | {:>8.2} {:>8.2} {:>8.1} | {:>6.2}° {:>6.2}° {:>6.1}° | {:>6.1} {:>7.2} {:>9.2} {:>9.2} {:>9.3}",
            c.table_m,
            c.particles,
            c.mode,
            c.policy,
            c.successes,
            c.episodes,
            c.error_translation_m.median * 1e3,
            c.error_translation_m.p90 * 1e3,
            c.error_translation_m.max * 1e3,
            c.error_yaw_rad.median.to_degrees(),
            c.error_yaw_rad.p90.to_degrees(),
            c.error_yaw_rad.max.to_degrees(),
            c.sweeps.median,
            c.s2_sweeps.mean,
            c.sweep_compute_ms.median,
            c.sweep_compute_ms.p90,
            c.s1_sweep_compute_ms.median
        );
    }
}

fn sensing_stats(
    arm: &[String],
    faults: &[String],
    contacts: usize,
    seed: u64,
    json: bool,
) -> Result<(), String> {
    let mut cfg = ArmConfig::default();
    cfg.apply(arm).map_err(|e| e.to_string())?;
    cfg.faults.apply(faults).map_err(|e| e.to_string())?;
    let shape = ddafs_core::ConvexPolygon::rectangle(0.18, 0.10).map_err(|e| e.to_string())?;
    let s =
        sensing_errors(&cfg, &shape, 0.10, 0.0125, contacts, seed).map_err(|e| e.to_string())?;
    if json {
        println!(
            "{}",
            serde_json::to_string_pretty(&s).map_err(|e| e.to_string())?
        );
        return Ok(());
    }
    println!(
        "arm (threshold {} N, k {} N/m, μ {}, force noise {} N, kinematic σ {} mm, {} estimate{}), 0.18 × 0.10 × 0.10 m box, {} contacts (seed {seed})",
        cfg.threshold, cfg.stiffness, cfg.friction, cfg.force_noise, cfg.effective_kinematic_sigma() * 1e3,
        if cfg.line_of_action { "line-of-action" } else { "frictionless" },
        if cfg.faults.any() { ", with faults" } else { "" },
        s.contacts
    );
    println!(
        "point  RMS per axis {:.2} mm; along the normal mean {:+.2} mm, std {:.2} mm",
        s.point_rms_per_axis * 1e3,
        s.point_normal_mean * 1e3,
        s.point_normal_std * 1e3
    );
    println!(
        "normal RMS {:.2}°, p90 {:.2}°; faces {:.2}° RMS, edges ({} contacts) {:.2}° RMS",
        s.normal_rms.to_degrees(),
        s.normal_p90.to_degrees(),
        s.face_normal_rms.to_degrees(),
        s.edge_contacts,
        s.edge_normal_rms.to_degrees()
    );
    println!(
        "edges  measured normal vs the nearest face's normal: {:.1}° RMS (what Eq. 15's face normals see)",
        s.edge_face_deviation_rms.to_degrees()
    );
    println!(
        "stop   {:.2} mm past the first touch of a face (mean)",
        s.mean_stop_depth * 1e3
    );
    Ok(())
}

fn print_plate6(s: &ddafs_sim::Plate6Summary) {
    print!("{}", ddafs_sim::episode3::plate6_table(s));
}

fn print_trials(s: &TrialSummary) {
    println!("preset {}", s.preset);
    if !s.poses_deg.is_empty() {
        let p: Vec<String> = s
            .poses_deg
            .iter()
            .map(|p| format!("({:.3}, {:.3}, {:.0}°)", p[0], p[1], p[2]))
            .collect();
        println!("poses  {}", p.join(" "));
    }
    println!(
        "{:>20} {:>6} {:>6} {:>9} {:>8} | {:>8} {:>8} {:>8} | {:>7} {:>7} | {:>6} {:>7}",
        "object",
        "sensor",
        "mode",
        "policy",
        "success",
        "e med mm",
        "e p90",
        "e max",
        "yaw med",
        "p90",
        "sweeps",
        "S2 mean"
    );
    for c in &s.cells {
        let m = &c.summary;
        println!(
            "{:>20} {:>6} {:>6} {:>9} {:>4}/{:<3} | {:>8.2} {:>8.2} {:>8.1} | {:>6.2}° {:>6.2}° | {:>6.1} {:>7.2}",
            c.label,
            c.sensor,
            m.mode,
            m.policy,
            m.successes,
            m.episodes,
            m.error_translation_m.median * 1e3,
            m.error_translation_m.p90 * 1e3,
            m.error_translation_m.max * 1e3,
            m.error_yaw_rad.median.to_degrees(),
            m.error_yaw_rad.p90.to_degrees(),
            m.sweeps.median,
            m.s2_sweeps.mean
        );
    }
    for c in s.cells.iter().filter(|c| !c.summary.faults.is_empty()) {
        println!(
            "faults {} {} {}: {}",
            c.label,
            c.summary.mode,
            c.sensor,
            fault_line(&c.summary.faults)
        );
    }
}

/// The fault counts on one line.
fn fault_line(f: &ddafs_sim::FaultCounts) -> String {
    format!(
        "{} spikes, {} drops, {} stale, {} saturated samples, {} bursts, {} late stops, {} free-space stops, {} transient stops ({} while touching)",
        f.spikes,
        f.drops,
        f.stale,
        f.saturated,
        f.bursts,
        f.late_stops,
        f.free_space_stops,
        f.transient_stops,
        f.rejected_contacts
    )
}

/// The commit the report runs on (`git rev-parse`), marked when the tree has changes.
fn commit_description() -> String {
    let git = |args: &[&str]| {
        std::process::Command::new("git")
            .args(args)
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
    };
    match git(&["rev-parse", "--short=12", "HEAD"]) {
        Some(c) => {
            let dirty = git(&["status", "--porcelain", "--untracked-files=no"])
                .is_some_and(|s| !s.is_empty());
            if dirty {
                format!("{c} (with uncommitted changes)")
            } else {
                c
            }
        }
        None => "unknown (not a git checkout)".into(),
    }
}

/// `ddafs report`: runs the sections, writes their pages and JSON and the README's
/// headline, or with `check` compares them with the committed JSON.
fn report(
    only: &[String],
    out: &std::path::Path,
    check: bool,
    readme: &std::path::Path,
) -> Result<(), String> {
    use ddafs_sim::report;
    let ids: Vec<String> = if !only.is_empty() {
        only.to_vec()
    } else if check {
        report::CHEAP_SECTIONS
            .iter()
            .map(|s| s.to_string())
            .collect()
    } else {
        report::SECTIONS.iter().map(|s| s.to_string()).collect()
    };
    for id in &ids {
        if !report::SECTIONS.contains(&id.as_str()) {
            return Err(format!(
                "--only {id:?}: unknown section; known: {}",
                report::SECTIONS.join(", ")
            ));
        }
    }
    let machine = report::machine_description();
    let commit = commit_description();
    let mut failed = Vec::new();
    for id in &ids {
        let bar = ProgressBar::new_spinner();
        bar.set_message(format!("section {id}"));
        let mut s = report::run_section(id, &|| bar.inc(1)).map_err(|e| e.to_string())?;
        bar.finish_and_clear();
        s.machine = machine.clone();
        s.commit = commit.clone();
        let json_path = out.join(format!("{id}.json"));
        if check {
            let text = std::fs::read_to_string(&json_path)
                .map_err(|e| format!("{}: {e}", json_path.display()))?;
            let committed: report::Section =
                serde_json::from_str(&text).map_err(|e| format!("{}: {e}", json_path.display()))?;
            let m = report::compare(&committed, &s);
            if m.is_empty() {
                println!(
                    "{id}: {} figures match {} ({:.0} s)",
                    s.figures.len(),
                    json_path.display(),
                    s.elapsed_s
                );
            } else {
                println!(
                    "{id}: {} figures differ from {}:",
                    m.len(),
                    json_path.display()
                );
                for x in &m {
                    println!(
                        "  {}: committed {:?}, now {:?}",
                        x.figure, x.committed, x.now
                    );
                }
                failed.push(id.clone());
            }
            continue;
        }
        std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
        let md_path = out.join(format!("{id}.md"));
        std::fs::write(&md_path, report::markdown(&s))
            .map_err(|e| format!("{}: {e}", md_path.display()))?;
        let json = serde_json::to_string_pretty(&s).map_err(|e| e.to_string())?;
        std::fs::write(&json_path, json + "\n")
            .map_err(|e| format!("{}: {e}", json_path.display()))?;
        eprintln!("wrote {} ({:.0} s)", md_path.display(), s.elapsed_s);
    }
    if check {
        if failed.is_empty() {
            return Ok(());
        }
        return Err(format!(
            "figures changed in {}; if the change is intended, regenerate with `ddafs report --only {}` and commit",
            failed.join(", "),
            failed.join(",")
        ));
    }
    // The README's headline, from every section on disk (this run's and earlier ones).
    let mut sections = std::collections::BTreeMap::new();
    for id in report::SECTIONS {
        let p = out.join(format!("{id}.json"));
        if let Ok(text) = std::fs::read_to_string(&p) {
            let s: report::Section =
                serde_json::from_str(&text).map_err(|e| format!("{}: {e}", p.display()))?;
            sections.insert(id.to_string(), s);
        }
    }
    let mut index = String::from("# Results

Every table here is generated by `ddafs report` (`cargo run --release -p ddafs-sim --bin ddafs -- report`) from the commands it shows; nothing is copied by hand. `ddafs report --only ID` regenerates one page, `ddafs report --check` re-runs the cheap ones and compares them with the committed figures.\n\n");
    for (id, s) in &sections {
        index += &format!(
            "- [{}]({id}.md) — commit {}, {:.0} s\n",
            s.title, s.commit, s.elapsed_s
        );
    }
    let ip = out.join("README.md");
    std::fs::write(&ip, index).map_err(|e| format!("{}: {e}", ip.display()))?;
    let text = std::fs::read_to_string(readme).map_err(|e| format!("{}: {e}", readme.display()))?;
    let mut new = report::splice_headline(&text, &report::headline(&sections))
        .map_err(|e| format!("{}: {e}", readme.display()))?;
    if let (Some(p), true) = (sections.get("plate6"), new.contains(report::PLATE6_BEGIN)) {
        new = report::splice_block(&new, report::PLATE6_BEGIN, &p.table.markdown())
            .map_err(|e| format!("{}: {e}", readme.display()))?;
    }
    std::fs::write(readme, new).map_err(|e| format!("{}: {e}", readme.display()))?;
    eprintln!(
        "wrote {} and the headline of {}",
        ip.display(),
        readme.display()
    );
    Ok(())
}

/// Runs `ddafs campaign` from its request: tables or JSON on stdout, histograms with `plot`.
fn campaign(
    req: &CampaignRequest,
    json: bool,
    plot: Option<std::path::PathBuf>,
) -> Result<(), String> {
    if plot.is_some() && is_trial_preset(&req.preset) {
        return Err(format!(
            "--plot applies to paper-fig8, paper-fig9 and ablation, not to preset {}",
            req.preset
        ));
    }
    let total = req.total_episodes().map_err(|e| e.to_string())? as u64;
    let bar = ProgressBar::new(total);
    bar.set_style(
        ProgressStyle::with_template(
            "{bar:40} {pos}/{len} episodes  {elapsed_precise} (eta {eta})",
        )
        .map_err(|e| e.to_string())?,
    );
    let outcome = req.run(&|| bar.inc(1)).map_err(|e| e.to_string())?;
    bar.finish_and_clear();
    if json {
        println!(
            "{}",
            serde_json::to_string_pretty(&outcome).map_err(|e| e.to_string())?
        );
    } else {
        match &outcome {
            CampaignOutcome::Study(s) => print_table(s),
            CampaignOutcome::Trials(t) => print_trials(t),
            CampaignOutcome::Plate6(p) => print_plate6(p),
            CampaignOutcome::Plate6Sensors(v) => {
                for (sensor, p) in v {
                    println!("{sensor}:");
                    print_plate6(p);
                }
            }
            CampaignOutcome::Decoupling(d) => {
                println!(
                    "preset {}: {} scenes of the human experiment, seed {}",
                    d.preset, d.episodes, d.seed
                );
                print!("{}", ddafs_sim::decoupling::decoupling_table(d));
            }
        }
    }
    if let (Some(dir), CampaignOutcome::Study(summary)) = (plot, &outcome) {
        std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        let p = dir.join("campaign_errors.png");
        record::plot_campaign_histograms(&p, summary).map_err(|e| e.to_string())?;
        eprintln!("wrote {}", p.display());
    }
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let r = match cli.command {
        Command::Demo {
            seed,
            task,
            particles,
            paper,
            policy,
            pose,
            sensor,
            arm,
            faults,
            record,
            profile,
            plot,
            abort_after,
        } => demo(
            seed,
            task,
            particles,
            paper,
            policy,
            pose,
            &sensor,
            &arm,
            &faults,
            record,
            &profile,
            plot,
            abort_after,
        ),
        Command::SensingStats {
            arm,
            faults,
            contacts,
            seed,
            json,
        } => sensing_stats(&arm, &faults, contacts, seed, json),
        Command::Replay {
            log,
            task,
            rectangle,
            polygon,
            table,
            seed,
            lenient,
            contacts_from_wrenches,
            arm,
            bag,
            json,
        } => replay(
            &log,
            task,
            rectangle,
            polygon,
            table,
            seed,
            lenient,
            contacts_from_wrenches,
            &arm,
            &bag,
            json,
        ),
        Command::Plot { log, out } => plot(&log, &out),
        Command::Report {
            only,
            out,
            check,
            readme,
        } => report(&only, &out, check, &readme),
        Command::Campaign {
            preset,
            episodes,
            runs,
            sensor,
            arm,
            faults,
            seed,
            threads,
            policy,
            task,
            json,
            particles,
            mode,
            plot,
        } => (|| {
            let task = match task {
                Some(p) => Some((p.display().to_string(), load_task(&p)?)),
                None => None,
            };
            let req = CampaignRequest {
                preset,
                episodes,
                runs,
                seed,
                threads,
                policy,
                task,
                particles,
                mode,
                sensor,
                arm,
                faults,
            };
            campaign(&req, json, plot)
        })(),
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("ddafs: error: {e}");
            ExitCode::from(2)
        }
    }
}

/// `ddafs demo`'s sensor: `--sensor` by name, with `--arm` settings and `--faults`, which
/// need the arm.
fn demo_sensor(
    sensor: &str,
    arm: &[String],
    faults: &[String],
) -> Result<ddafs_sim::SensorKind, String> {
    let mut kind: ddafs_sim::SensorKind = sensor
        .parse()
        .map_err(|e: ddafs_core::DdafsError| e.to_string())?;
    if let ddafs_sim::SensorKind::Arm(cfg) = &mut kind {
        cfg.apply(arm).map_err(|e| e.to_string())?;
    } else if !arm.is_empty() {
        return Err("--arm needs --sensor arm".into());
    }
    if !faults.is_empty() && !matches!(kind, ddafs_sim::SensorKind::Arm(_)) {
        return Err("--faults needs --sensor arm".into());
    }
    kind.apply_faults(faults).map_err(|e| e.to_string())?;
    Ok(kind)
}
