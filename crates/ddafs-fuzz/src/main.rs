//! `ddafs-fuzz --seconds N [--target task-toml|mcap|rosbag|checkpoint|mesh|all] [--seed S] [--corpus DIR] [--crashes DIR]`
//!
//! Fuzzes each target for N seconds; prints per target the executions, corpus size and
//! unique error messages; on a failure prints the target and the panic message, saves the
//! input to the crashes directory and exits with status 1.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use ddafs_fuzz::targets::{Budget, Checkpoint, Mcap, MeshFiles, Rosbag, TaskToml};
use ddafs_fuzz::{fuzz, Config, Target};

const USAGE: &str = "usage: ddafs-fuzz --seconds N [--target task-toml|mcap|rosbag|checkpoint|all] [--seed S] [--corpus DIR] [--crashes DIR] [--timeout SECONDS] [--verbose] [--reproduce FILE]";

fn main() -> ExitCode {
    let mut cfg = Config {
        crashes_dir: PathBuf::from("target/fuzz-crashes"),
        ..Config::default()
    };
    let mut target = "all".to_string();
    let mut seconds = None;
    let mut verbose = false;
    let mut reproduce: Option<PathBuf> = None;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut value = |name: &str| -> Result<String, String> {
            args.next().ok_or_else(|| format!("{name} needs a value"))
        };
        let r: Result<(), String> = (|| {
            match a.as_str() {
                "--seconds" => {
                    let v: f64 = value("--seconds")?
                        .parse()
                        .map_err(|e| format!("--seconds: {e}"))?;
                    if !(v.is_finite() && v >= 0.0) {
                        return Err(format!("--seconds must be non-negative, got {v}"));
                    }
                    seconds = Some(v);
                }
                "--target" => target = value("--target")?,
                "--seed" => {
                    cfg.seed = value("--seed")?
                        .parse()
                        .map_err(|e| format!("--seed: {e}"))?
                }
                "--corpus" => cfg.corpus_dir = Some(PathBuf::from(value("--corpus")?)),
                "--crashes" => cfg.crashes_dir = PathBuf::from(value("--crashes")?),
                "--timeout" => {
                    let v: f64 = value("--timeout")?
                        .parse()
                        .map_err(|e| format!("--timeout: {e}"))?;
                    cfg.exec_timeout = Duration::from_secs_f64(v.max(0.1));
                }
                "--verbose" => verbose = true,
                "--reproduce" => reproduce = Some(PathBuf::from(value("--reproduce")?)),
                "-h" | "--help" => {
                    println!("{USAGE}");
                    std::process::exit(0);
                }
                other => return Err(format!("unknown argument {other:?}")),
            }
            Ok(())
        })();
        if let Err(e) = r {
            eprintln!("error: {e}\n{USAGE}");
            return ExitCode::from(2);
        }
    }
    if let Some(file) = &reproduce {
        // Runs one saved input (with --target task-toml, mcap or rosbag) and prints its outcome.
        let input = match std::fs::read(file) {
            Ok(b) => b,
            Err(e) => {
                eprintln!("error: {}: {e}", file.display());
                return ExitCode::from(2);
            }
        };
        let t: Box<dyn Target> = match target.as_str() {
            "task-toml" => Box::new(TaskToml {
                budget: Budget::release(),
            }),
            "mcap" => Box::new(Mcap::new(Budget::release())),
            "rosbag" => Box::new(Rosbag::new(Budget::release())),
            "checkpoint" => Box::new(Checkpoint {
                budget: Budget::release(),
            }),
            "mesh" => Box::new(MeshFiles),
            other => {
                eprintln!(
                    "error: --reproduce needs --target task-toml, mcap, rosbag, checkpoint or mesh, got {other:?}"
                );
                return ExitCode::from(2);
            }
        };
        return match ddafs_fuzz::engine::run_guarded(t.as_ref(), &input, &cfg) {
            Ok(o) => {
                println!("{o:?}");
                ExitCode::SUCCESS
            }
            Err(m) => {
                println!("FAILURE in target {}: {m}", t.name());
                ExitCode::from(1)
            }
        };
    }
    let Some(seconds) = seconds else {
        eprintln!("error: --seconds is required\n{USAGE}");
        return ExitCode::from(2);
    };
    cfg.duration = Duration::from_secs_f64(seconds);
    let names: Vec<&str> = match target.as_str() {
        "all" => vec!["task-toml", "mcap", "rosbag", "checkpoint", "mesh"],
        "task-toml" | "mcap" | "rosbag" | "checkpoint" | "mesh" => vec![target.as_str()],
        other => {
            eprintln!(
                "error: unknown target {other:?} (task-toml, mcap, rosbag, checkpoint, mesh or all)"
            );
            return ExitCode::from(2);
        }
    };
    let mut failed = false;
    for name in names {
        let t: Box<dyn Target> = match name {
            "task-toml" => Box::new(TaskToml {
                budget: Budget::release(),
            }),
            "rosbag" => Box::new(Rosbag::new(Budget::release())),
            "checkpoint" => Box::new(Checkpoint {
                budget: Budget::release(),
            }),
            "mesh" => Box::new(MeshFiles),
            _ => {
                eprintln!("mcap: recording the seed episodes...");
                Box::new(Mcap::new(Budget::release()))
            }
        };
        eprintln!("{name}: fuzzing for {seconds} s (seed {})", cfg.seed);
        let stats = fuzz(t.as_ref(), &cfg);
        println!("{}", stats.summary());
        if verbose {
            for e in &stats.errors {
                println!("  error: {e}");
            }
            for k in &stats.kinds {
                println!("  outcome: {k}");
            }
        }
        for f in &stats.failures {
            failed = true;
            println!("FAILURE in target {}: {}", f.target, f.message);
            match &f.saved {
                Some(p) => println!("input saved to {}", p.display()),
                None => println!("the input could not be saved"),
            }
        }
    }
    if failed {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    }
}
