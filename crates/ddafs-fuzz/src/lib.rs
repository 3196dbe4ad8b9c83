//! # ddafs-fuzz
//!
//! A small mutation fuzzer on stable Rust for the inputs ddafs must not trust (issue 10):
//! task TOML ([`targets::TaskToml`]), MCAP logs ([`targets::Mcap`]), rosbag2 bags
//! ([`targets::Rosbag`]: CDR messages, TF, guarded moves), checkpoints
//! ([`targets::Checkpoint`]) and STL and OBJ mesh files ([`targets::MeshFiles`]). No
//! libFuzzer: the
//! [`engine`] mutates a corpus ([`mutate`]: byte flips, inserts, deletes, splices, boundary
//! integers and floats, truncation; numbers in TOML and JSON replaced by NaN, inf, huge,
//! negative or zero values, tables and lines duplicated; MCAP messages edited and
//! re-encoded, chunk sizes and record lengths set to boundary values) and runs each input
//! under `catch_unwind`, with an allocation guard ([`alloc_guard`]) and a watchdog on its
//! time. Any panic, even one ddafs catches itself, is a failure; so are an allocation above
//! the guard's caps, a hang, and a failed oracle (a non-finite estimate, a task that does
//! not survive a TOML round trip). Inputs whose outcome (error message or outcome kind) is
//! new join the corpus: a cheap coverage proxy.
//!
//! See `docs/fuzzing.md`.

pub mod alloc_guard;
pub mod engine;
pub mod mutate;
pub mod targets;

#[global_allocator]
static GLOBAL: alloc_guard::GuardAlloc = alloc_guard::GuardAlloc;

pub use engine::{fuzz, Config, Outcome, Stats, Target};

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    /// The engine's panic flag, watchdog and allocation guard are process-wide: one fuzz
    /// run at a time.
    static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

    fn serial() -> std::sync::MutexGuard<'static, ()> {
        SERIAL.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn config(name: &str) -> Config {
        Config {
            duration: Duration::from_secs(4),
            seed: 11,
            crashes_dir: std::env::temp_dir().join(format!("ddafs-fuzz-test-crashes-{name}")),
            ..Config::default()
        }
    }

    fn check(stats: &Stats) {
        println!("{}", stats.summary());
        assert!(stats.failures.is_empty(), "{:?}", stats.failures);
        assert!(stats.execs > stats.seeds as u64, "{}", stats.summary());
        assert!(
            stats.accepted > 0,
            "no input was accepted: {}",
            stats.summary()
        );
        assert!(
            stats.rejected > 0,
            "no input was rejected: {}",
            stats.summary()
        );
        assert!(stats.errors.len() > 1, "{:?}", stats.errors);
    }

    #[test]
    fn task_toml_target_runs_without_panics() {
        let _one = serial();
        let t = targets::TaskToml {
            budget: targets::Budget::test(),
        };
        check(&fuzz(&t, &config("toml")));
    }

    #[test]
    fn checkpoint_target_runs_without_panics() {
        let _one = serial();
        let t = targets::Checkpoint {
            budget: targets::Budget::test(),
        };
        assert!(t.seeds().len() >= 4);
        check(&fuzz(&t, &config("checkpoint")));
    }

    #[test]
    fn mesh_target_runs_without_panics() {
        let _one = serial();
        let t = targets::MeshFiles;
        let seeds = t.seeds();
        assert_eq!(seeds.len(), 9);
        // Every seed is a valid mesh in one of the formats.
        for s in &seeds {
            let o = t.run(s);
            assert!(
                matches!(&o, Outcome::Accepted(k) if k.contains("triangles")),
                "{o:?}"
            );
        }
        check(&fuzz(&t, &config("mesh")));
    }

    #[test]
    fn mcap_target_runs_without_panics() {
        let _one = serial();
        let t = targets::Mcap::new(targets::Budget::test());
        assert!(t.files.len() >= 4, "seed recordings: {}", t.files.len());
        assert!(!t.parsed.is_empty());
        check(&fuzz(&t, &config("mcap")));
    }

    #[test]
    fn rosbag_target_runs_without_panics() {
        let _one = serial();
        let t = targets::Rosbag::new(targets::Budget::test());
        assert_eq!(t.files.len(), 4);
        // The seeds are valid bags whose moves replay (one with a contact).
        for f in &t.files {
            let o = t.run(f);
            assert!(
                matches!(&o, Outcome::Accepted(k) if k.contains("2 moves")),
                "{o:?}"
            );
        }
        check(&fuzz(&t, &config("rosbag")));
    }

    #[test]
    fn a_panicking_target_is_a_failure_with_a_saved_input() {
        let _one = serial();
        struct Panics;
        impl Target for Panics {
            fn name(&self) -> &'static str {
                "panics"
            }
            fn extension(&self) -> &'static str {
                "bin"
            }
            fn seeds(&self) -> Vec<Vec<u8>> {
                vec![b"ok".to_vec()]
            }
            fn run(&self, input: &[u8]) -> Outcome {
                if input != b"ok" {
                    panic!("boom on {} bytes", input.len());
                }
                Outcome::Accepted("ok".into())
            }
            fn mutate(&self, rng: &mut mutate::FuzzRng, input: &mut Vec<u8>, corpus: &[Vec<u8>]) {
                mutate::mutate_bytes(rng, input, corpus);
            }
            fn max_len(&self) -> usize {
                64
            }
        }
        let stats = fuzz(&Panics, &config("panics"));
        assert_eq!(stats.failures.len(), 1);
        let f = &stats.failures[0];
        assert!(f.message.contains("boom on"), "{}", f.message);
        let saved = f.saved.as_ref().expect("saved");
        assert_ne!(std::fs::read(saved).unwrap(), b"ok");
    }
}
