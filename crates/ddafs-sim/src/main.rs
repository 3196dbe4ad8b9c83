//! `ddafs`: run a localisation episode you can watch, or the paper's simulation study.
//!
//! ```text
//! ddafs demo [--seed S] [--task FILE] [--particles N] [--paper] [--policy open-loop|info]
//! ddafs campaign --preset paper-fig8|paper-fig9 [--episodes N] [--seed S] [--threads T]
//!                [--policy open-loop|info] [--task FILE] [--json] [--particles N,..] [--mode M]
//! ```

use std::process::ExitCode;

use clap::{Parser, Subcommand};
use ddafs_core::{Pose2, TaskSpec};
use ddafs_sim::campaign::{preset_cells, run_campaign, CampaignConfig, CampaignSummary};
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
        /// S2 policy: open-loop (the paper's face sequence) or info (Eq. 1); the task's own
        /// if not given.
        #[arg(long)]
        policy: Option<String>,
        /// True object pose x y yaw_deg.
        #[arg(long, num_args = 3, value_names = ["X", "Y", "YAW_DEG"], allow_negative_numbers = true)]
        pose: Option<Vec<f64>>,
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
    },
}

fn load_task(path: &std::path::Path) -> Result<TaskSpec, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    TaskSpec::from_toml_str(&text).map_err(|e| format!("{}: {e}", path.display()))
}

fn demo(
    seed: u64,
    task: Option<std::path::PathBuf>,
    particles: usize,
    paper: bool,
    policy: Option<String>,
    pose: Option<Vec<f64>>,
) -> Result<(), String> {
    let mut spec = match task {
        Some(p) => load_task(&p)?,
        None => TaskSpec::paper_rectangle(particles, paper).map_err(|e| e.to_string())?,
    };
    if let Some(p) = &policy {
        spec.set_policy(p).map_err(|e| e.to_string())?;
    }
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
    let rec = run_episode_with(&spec, &scenario, seed, &mut |s, events| {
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
    })
    .map_err(|e| e.to_string())?;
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
    policy: Option<&str>,
    task: Option<std::path::PathBuf>,
    json: bool,
    particles: &[usize],
    mode: Option<&str>,
) -> Result<(), String> {
    let policy_given = policy;
    let policy = policy.unwrap_or("open-loop");
    let mut cells = preset_cells(preset, policy).map_err(|e| e.to_string())?;
    if let Some(m) = mode {
        if m != "paper" && m != "ddafs" {
            return Err(format!("--mode {m:?}: expected paper or ddafs"));
        }
        cells.retain(|c| c.mode == m);
    }
    if !particles.is_empty() {
        cells.retain(|c| particles.contains(&c.particles));
        if cells.is_empty() {
            return Err(format!(
                "--particles {particles:?}: no cell of preset {preset} has these counts"
            ));
        }
    }
    if let Some(p) = task {
        let base = load_task(&p)?;
        for c in &mut cells {
            let mut t = base.clone();
            t.set_particles(c.particles, c.mode == "paper")
                .map_err(|e| e.to_string())?;
            if let Some(p) = policy_given {
                t.set_policy(p).map_err(|e| e.to_string())?;
            }
            if let Some(last) = t.subtasks.last() {
                c.policy = last.policy.name().into();
            }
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
        } => demo(seed, task, particles, paper, policy, pose),
        Command::Campaign {
            preset,
            episodes,
            seed,
            threads,
            policy,
            task,
            json,
            particles,
            mode,
        } => campaign(
            &preset,
            episodes,
            seed,
            threads,
            policy.as_deref(),
            task,
            json,
            &particles,
            mode.as_deref(),
        ),
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("ddafs: error: {e}");
            ExitCode::from(2)
        }
    }
}
