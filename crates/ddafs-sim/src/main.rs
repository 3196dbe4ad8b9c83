//! `ddafs`: run a localisation episode you can watch, or the paper's simulation study.
//!
//! ```text
//! ddafs demo [--seed S] [--task FILE] [--particles N] [--paper] [--record OUT.mcap] [--plot DIR]
//! ddafs campaign --preset paper-fig8|paper-fig9 [--episodes N] [--seed S] [--threads T]
//!                [--policy open-loop] [--task FILE] [--json] [--plot DIR]
//! ddafs replay LOG.mcap [--task FILE] [--rectangle L W | --polygon X,Y,...] [--table X0 Y0 X1 Y1]
//!              [--seed S] [--lenient] [--json]
//! ddafs plot LOG.mcap --out DIR
//! ```

use std::process::ExitCode;

use clap::{Parser, Subcommand};
use ddafs_core::{Bounds, ConvexPolygon, Point2, Pose2, TaskSpec};
use ddafs_sim::campaign::{preset_cells, run_campaign, CampaignConfig, CampaignSummary};
use ddafs_sim::record::{self, RecordOptions, ReplayOptions};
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
        /// A task file (TOML); the paper's rectangle task by default.
        #[arg(long)]
        task: Option<std::path::PathBuf>,
        /// S2 particles (with the built-in task).
        #[arg(long, default_value_t = 16000)]
        particles: usize,
        /// The paper's hand-off and pruning-only filter instead of ddafs's defaults.
        #[arg(long)]
        paper: bool,
        /// True object pose x y yaw_deg.
        #[arg(long, num_args = 3, value_names = ["X", "Y", "YAW_DEG"], allow_negative_numbers = true)]
        pose: Option<Vec<f64>>,
        /// Record the episode to this MCAP file (Foxglove's schemas; see README).
        #[arg(long, value_name = "OUT.mcap")]
        record: Option<std::path::PathBuf>,
        /// Write PNGs of the belief (grid.png, particles.png) into this directory.
        #[arg(long, value_name = "DIR")]
        plot: Option<std::path::PathBuf>,
        /// Testing aid: abort the process after this many sweeps, as a kill would.
        #[arg(long, hide = true)]
        abort_after: Option<usize>,
    },
    /// Re-run the estimator on the observations of an MCAP log and print the estimate.
    Replay {
        /// The log (a `ddafs demo --record` file, or a robot's log with /ddafs/observation).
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
        /// paper-fig8 (1 m table) or paper-fig9 (1 m and 2 m).
        #[arg(long)]
        preset: String,
        /// Episodes per cell.
        #[arg(long, default_value_t = 100)]
        episodes: usize,
        /// Base seed.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Worker threads (default: one per core).
        #[arg(long)]
        threads: Option<usize>,
        /// S2 policy.
        #[arg(long, default_value = "open-loop")]
        policy: String,
        /// A task file replacing the paper's task in every cell; each cell still sets the
        /// particle count, and `paper` cells switch its particle filter to the paper's.
        #[arg(long)]
        task: Option<std::path::PathBuf>,
        /// Print one JSON document instead of tables.
        #[arg(long)]
        json: bool,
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
    pose: Option<Vec<f64>>,
    record_to: Option<std::path::PathBuf>,
    plot: Option<std::path::PathBuf>,
    abort_after: Option<usize>,
) -> Result<(), String> {
    let spec = match task {
        Some(p) => load_task(&p)?,
        None => TaskSpec::paper_rectangle(particles, paper).map_err(|e| e.to_string())?,
    };
    let truth = match pose {
        Some(v) => Pose2::new(v[0], v[1], v[2].to_radians()).map_err(|e| e.to_string())?,
        None => Pose2 {
            x: 0.62,
            y: 0.41,
            yaw: 40f64.to_radians(),
        },
    };
    let scenario = Scenario::paper(1.0, truth).map_err(|e| e.to_string())?;
    println!(
        "task {:?}: a 0.25 × 0.15 m rectangle on a {:.1} m table, truth ({:.4}, {:.4}, {:.1}°), seed {seed}",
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
            RecordOptions::default(),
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

#[allow(clippy::too_many_arguments)]
fn replay(
    log: &std::path::Path,
    task: Option<std::path::PathBuf>,
    rectangle: Option<Vec<f64>>,
    polygon: Option<Vec<f64>>,
    table: Option<Vec<f64>>,
    seed: Option<u64>,
    lenient: bool,
    json: bool,
) -> Result<(), String> {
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
    };
    let (contents, r) = record::replay_file(log, &opts).map_err(|e| e.to_string())?;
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
        "replayed {} of {} observations of {} with task {:?}, seed {}",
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
        "{:>6} {:>9} {:>6} {:>9} {:>8} | {:>8} {:>8} {:>8} | {:>7} {:>7} {:>7} | {:>6} {:>9} {:>9} {:>9}",
        "table", "particles", "mode", "policy", "success", "e med mm", "e p90", "e max", "yaw med", "p90", "max", "sweeps", "S2 ms med", "S2 ms p90", "S1 ms med"
    );
    for c in &s.cells {
        println!(
            "{:>5.1}m {:>9} {:>6} {:>9} {:>4}/{:<3} | {:>8.2} {:>8.2} {:>8.1} | {:>6.2}° {:>6.2}° {:>6.1}° | {:>6.1} {:>9.2} {:>9.2} {:>9.3}",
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
            c.sweep_compute_ms.median,
            c.sweep_compute_ms.p90,
            c.s1_sweep_compute_ms.median
        );
    }
}

#[allow(clippy::too_many_arguments)]
fn campaign(
    preset: &str,
    episodes: usize,
    seed: u64,
    threads: Option<usize>,
    policy: &str,
    task: Option<std::path::PathBuf>,
    json: bool,
    plot: Option<std::path::PathBuf>,
) -> Result<(), String> {
    let mut cells = preset_cells(preset, policy).map_err(|e| e.to_string())?;
    if let Some(p) = task {
        let base = load_task(&p)?;
        for c in &mut cells {
            let mut t = base.clone();
            t.set_particles(c.particles, c.mode == "paper")
                .map_err(|e| e.to_string())?;
            c.task = t;
        }
    }
    let total = (cells.len() * episodes) as u64;
    let bar = ProgressBar::new(total);
    bar.set_style(
        ProgressStyle::with_template(
            "{bar:40} {pos}/{len} episodes  {elapsed_precise} (eta {eta})",
        )
        .map_err(|e| e.to_string())?,
    );
    let cfg = CampaignConfig {
        episodes,
        seed,
        threads,
    };
    let summary = run_campaign(preset, &cells, &cfg, &|| bar.inc(1)).map_err(|e| e.to_string())?;
    bar.finish_and_clear();
    if json {
        println!(
            "{}",
            serde_json::to_string_pretty(&summary).map_err(|e| e.to_string())?
        );
    } else {
        print_table(&summary);
    }
    if let Some(dir) = plot {
        std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        let p = dir.join("campaign_errors.png");
        record::plot_campaign_histograms(&p, &summary).map_err(|e| e.to_string())?;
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
            pose,
            record,
            plot,
            abort_after,
        } => demo(
            seed,
            task,
            particles,
            paper,
            pose,
            record,
            plot,
            abort_after,
        ),
        Command::Replay {
            log,
            task,
            rectangle,
            polygon,
            table,
            seed,
            lenient,
            json,
        } => replay(&log, task, rectangle, polygon, table, seed, lenient, json),
        Command::Plot { log, out } => plot(&log, &out),
        Command::Campaign {
            preset,
            episodes,
            seed,
            threads,
            policy,
            task,
            json,
            plot,
        } => campaign(&preset, episodes, seed, threads, &policy, task, json, plot),
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("ddafs: error: {e}");
            ExitCode::from(2)
        }
    }
}
