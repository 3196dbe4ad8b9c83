//! The fuzzing loop: pick a corpus entry, mutate it, run it under `catch_unwind` with the
//! allocation guard armed and a watchdog on its time; keep inputs whose outcome is new.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering::Relaxed};
use std::sync::{Mutex, OnceLock};
use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng};

use crate::mutate::FuzzRng;

/// What running one input gave.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Outcome {
    /// The input was accepted; the string says how far it got (its "outcome kind").
    Accepted(String),
    /// The input was refused with this (normalised) error message.
    Rejected(String),
    /// An oracle other than a panic failed (e.g. a non-finite estimate).
    Bug(String),
}

/// A fuzz target.
pub trait Target: Sync {
    /// Its name on the command line (`task-toml`, `mcap`).
    fn name(&self) -> &'static str;
    /// File extension of its inputs.
    fn extension(&self) -> &'static str;
    /// The seed corpus.
    fn seeds(&self) -> Vec<Vec<u8>>;
    /// Runs one input. A panic in here is a failure.
    fn run(&self, input: &[u8]) -> Outcome;
    /// Mutates `input` in place; `corpus` is the current corpus.
    fn mutate(&self, rng: &mut FuzzRng, input: &mut Vec<u8>, corpus: &[Vec<u8>]);
    /// Longest input worth running.
    fn max_len(&self) -> usize;
}

/// Settings of a run.
#[derive(Clone, Debug)]
pub struct Config {
    /// Time budget per target.
    pub duration: Duration,
    /// Seed of the mutation generator.
    pub seed: u64,
    /// Where the corpus is loaded from and saved to (`<dir>/<target>/`), if anywhere.
    pub corpus_dir: Option<PathBuf>,
    /// Where failing inputs are saved.
    pub crashes_dir: PathBuf,
    /// An input running longer than this is a failure (a hang).
    pub exec_timeout: Duration,
    /// The allocation guard's caps: one allocation, and live bytes.
    pub max_alloc: usize,
    /// See `max_alloc`.
    pub max_live: usize,
    /// Most entries kept in the in-memory corpus.
    pub max_corpus: usize,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            duration: Duration::from_secs(10),
            seed: 0,
            corpus_dir: None,
            crashes_dir: PathBuf::from("fuzz-crashes"),
            exec_timeout: Duration::from_secs(60),
            max_alloc: 1 << 30,
            max_live: 3 << 30,
            max_corpus: 2000,
        }
    }
}

/// A failing input.
#[derive(Clone, Debug)]
pub struct Failure {
    /// The target.
    pub target: &'static str,
    /// The panic message (with its location) or the oracle that failed.
    pub message: String,
    /// Where the input was saved.
    pub saved: Option<PathBuf>,
}

/// What a run of one target did.
#[derive(Clone, Debug, Default)]
pub struct Stats {
    /// The target.
    pub target: &'static str,
    /// Inputs run.
    pub execs: u64,
    /// Inputs accepted.
    pub accepted: u64,
    /// Inputs refused with an error.
    pub rejected: u64,
    /// Corpus size at the end (seeds included).
    pub corpus: usize,
    /// Seeds.
    pub seeds: usize,
    /// Distinct normalised error messages seen (at most [`MAX_DISTINCT`] kept).
    pub errors: BTreeSet<String>,
    /// Distinct outcome kinds of accepted inputs (at most [`MAX_DISTINCT`] kept).
    pub kinds: BTreeSet<String>,
    /// Failures (the run stops at the first).
    pub failures: Vec<Failure>,
    /// Wall time.
    pub elapsed: Duration,
}

impl Stats {
    /// One line: executions, rate, corpus, errors, outcome kinds.
    pub fn summary(&self) -> String {
        format!(
            "{}: {} execs ({:.0}/s), {} accepted, {} rejected, corpus {} ({} seeds), {} unique error messages, {} outcome kinds, {} failures",
            self.target,
            self.execs,
            self.execs as f64 / self.elapsed.as_secs_f64().max(1e-9),
            self.accepted,
            self.rejected,
            self.corpus,
            self.seeds,
            self.errors.len(),
            self.kinds.len(),
            self.failures.len()
        )
    }
}

struct Current {
    target: &'static str,
    extension: &'static str,
    input: Vec<u8>,
}

static CURRENT: Mutex<Option<Current>> = Mutex::new(None);
static CRASHES: OnceLock<Mutex<PathBuf>> = OnceLock::new();
static LAST_PANIC: Mutex<Option<String>> = Mutex::new(None);
static PANICKED: AtomicBool = AtomicBool::new(false);
/// Milliseconds since `EPOCH` at which the running input started; 0 when idle.
static EXEC_START_MS: AtomicU64 = AtomicU64::new(0);
static TIMEOUT_MS: AtomicU64 = AtomicU64::new(60_000);
static EPOCH: OnceLock<Instant> = OnceLock::new();

fn now_ms() -> u64 {
    EPOCH.get_or_init(Instant::now).elapsed().as_millis() as u64 + 1
}

/// FNV-1a, for file names.
pub fn fnv(data: &[u8]) -> u64 {
    data.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| {
        (h ^ b as u64).wrapping_mul(0x100_0000_01b3)
    })
}

fn save(dir: &Path, target: &str, ext: &str, input: &[u8]) -> Option<PathBuf> {
    std::fs::create_dir_all(dir).ok()?;
    let p = dir.join(format!("{target}-{:016x}.{ext}", fnv(input)));
    std::fs::write(&p, input).ok()?;
    Some(p)
}

/// Saves the running input and exits the process with status 3: called by the allocation
/// guard and the watchdog, for failures that cannot unwind.
pub fn report_fatal(what: &str) {
    let dir = CRASHES
        .get()
        .and_then(|d| d.try_lock().ok().map(|d| d.clone()))
        .unwrap_or_else(|| PathBuf::from("fuzz-crashes"));
    let (target, saved) = match CURRENT.try_lock() {
        Ok(g) => match g.as_ref() {
            Some(c) => (c.target, save(&dir, c.target, c.extension, &c.input)),
            None => ("(none)", None),
        },
        Err(_) => ("(unknown)", None),
    };
    eprintln!("FAILURE in target {target}: {what}");
    if std::env::var_os("DDAFS_FUZZ_BACKTRACE").is_some() {
        eprintln!("{}", std::backtrace::Backtrace::force_capture());
    }
    match saved {
        Some(p) => eprintln!("input saved to {}", p.display()),
        None => eprintln!("the input could not be saved"),
    }
    std::process::exit(3);
}

fn install_hooks(cfg: &Config) {
    static ONCE: OnceLock<()> = OnceLock::new();
    let dir = CRASHES.get_or_init(|| Mutex::new(cfg.crashes_dir.clone()));
    if let Ok(mut d) = dir.lock() {
        *d = cfg.crashes_dir.clone();
    }
    TIMEOUT_MS.store(cfg.exec_timeout.as_millis() as u64, Relaxed);
    ONCE.get_or_init(|| {
        let default = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if EXEC_START_MS.load(Relaxed) == 0 {
                // Not inside an input (e.g. a failing assertion of a test): as usual.
                return default(info);
            }
            PANICKED.store(true, Relaxed);
            let msg = format!("{info}");
            if let Ok(mut p) = LAST_PANIC.lock() {
                *p = Some(msg);
            }
        }));
        std::thread::spawn(|| loop {
            std::thread::sleep(Duration::from_millis(200));
            let started = EXEC_START_MS.load(Relaxed);
            if started != 0 && now_ms().saturating_sub(started) > TIMEOUT_MS.load(Relaxed) {
                report_fatal(&format!(
                    "timeout: the input ran longer than {} ms",
                    TIMEOUT_MS.load(Relaxed)
                ));
            }
        });
    });
}

/// The most distinct error messages, outcome kinds and outcome signatures a run keeps
/// (about 20 MB of strings); past it, outcomes count as already seen.
pub const MAX_DISTINCT: usize = 100_000;

/// Normalises an error message for counting: digits become `#`, quoted text `_`, and a
/// TOML parse error keeps its last line (the reason, not the excerpt of the input).
pub fn normalise(msg: &str) -> String {
    let msg = if msg.contains("TOML parse error") {
        msg.lines().last().unwrap_or(msg)
    } else {
        msg
    };
    let mut out = String::new();
    let mut quote: Option<char> = None;
    let mut last_hash = false;
    let mut hex = false;
    for c in msg.chars() {
        // 0x1f and the like: one `#`.
        if last_hash && c == 'x' && out.ends_with('#') {
            hex = true;
            continue;
        }
        if hex && c.is_ascii_hexdigit() {
            continue;
        }
        hex = false;
        if let Some(q) = quote {
            if c == q {
                quote = None;
                out.push('_');
                out.push(c);
            }
            continue;
        }
        if c == '`' || c == '"' {
            quote = Some(c);
            out.push(c);
            continue;
        }
        if c.is_ascii_digit() || (last_hash && (c == '.' || c == 'e' || c == '-')) {
            if !last_hash {
                out.push('#');
            }
            last_hash = true;
            continue;
        }
        last_hash = false;
        out.push(c);
    }
    out.chars().take(200).collect()
}

/// Runs `input` on `target` guarded: `Err` is a failure (a panic, caught by ddafs or not, or a
/// failed oracle).
pub fn run_guarded(target: &dyn Target, input: &[u8], cfg: &Config) -> Result<Outcome, String> {
    install_hooks(cfg);
    if let Ok(mut c) = CURRENT.lock() {
        *c = Some(Current {
            target: target.name(),
            extension: target.extension(),
            input: input.to_vec(),
        });
    }
    PANICKED.store(false, Relaxed);
    crate::alloc_guard::arm(cfg.max_alloc, cfg.max_live);
    EXEC_START_MS.store(now_ms(), Relaxed);
    let t0 = Instant::now();
    let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| target.run(input)));
    EXEC_START_MS.store(0, Relaxed);
    if std::env::var_os("DDAFS_FUZZ_SLOW").is_some() && t0.elapsed() > Duration::from_millis(100) {
        eprintln!(
            "slow input: {} bytes, {:.0} ms, {:?}",
            input.len(),
            t0.elapsed().as_secs_f64() * 1e3,
            r.as_ref().ok()
        );
    }
    crate::alloc_guard::disarm();
    let panic_msg = || {
        LAST_PANIC
            .lock()
            .ok()
            .and_then(|mut p| p.take())
            .unwrap_or_else(|| "(no message)".into())
    };
    match r {
        Err(_) => Err(format!("panic: {}", panic_msg())),
        Ok(_) if PANICKED.load(Relaxed) => Err(format!(
            "panic caught inside ddafs (an error was returned, but the code panicked): {}",
            panic_msg()
        )),
        Ok(Outcome::Bug(m)) => Err(format!("oracle: {m}")),
        Ok(o) => Ok(o),
    }
}

fn signature(o: &Outcome) -> String {
    match o {
        Outcome::Accepted(k) => format!("A:{k}"),
        Outcome::Rejected(e) => format!("R:{e}"),
        Outcome::Bug(m) => format!("B:{m}"),
    }
}

/// Fuzzes `target` for `cfg.duration`; stops at the first failure, which it saves.
pub fn fuzz(target: &dyn Target, cfg: &Config) -> Stats {
    install_hooks(cfg);
    let start = Instant::now();
    let mut rng = FuzzRng::seed_from_u64(cfg.seed ^ fnv(target.name().as_bytes()));
    let mut stats = Stats {
        target: target.name(),
        ..Default::default()
    };
    let mut corpus = target.seeds();
    stats.seeds = corpus.len();
    let corpus_dir = cfg.corpus_dir.as_ref().map(|d| d.join(target.name()));
    if let Some(dir) = &corpus_dir {
        if let Ok(entries) = std::fs::read_dir(dir) {
            let mut files: Vec<PathBuf> = entries.flatten().map(|e| e.path()).collect();
            files.sort();
            for p in files {
                if let Ok(b) = std::fs::read(&p) {
                    if b.len() <= target.max_len() {
                        corpus.push(b);
                    }
                }
            }
        }
    }
    let mut seen: BTreeSet<String> = BTreeSet::new();
    let mut fresh: Vec<Vec<u8>> = Vec::new();
    // The sets of distinct outcomes are capped, so that a target whose error messages are
    // nearly all distinct (a third-party parser quoting its input) cannot grow the harness
    // past the allocation guard in a long run: past the cap an outcome counts as seen.
    let remember = |set: &mut BTreeSet<String>, key: String| -> bool {
        if set.len() < MAX_DISTINCT {
            set.insert(key)
        } else {
            false
        }
    };
    let mut record = |stats: &mut Stats, input: &[u8], r: Result<Outcome, String>| -> bool {
        stats.execs += 1;
        match r {
            Ok(o) => {
                match &o {
                    Outcome::Accepted(k) => {
                        stats.accepted += 1;
                        remember(&mut stats.kinds, k.clone());
                    }
                    Outcome::Rejected(e) => {
                        stats.rejected += 1;
                        remember(&mut stats.errors, e.clone());
                    }
                    Outcome::Bug(_) => {}
                }
                remember(&mut seen, signature(&o))
            }
            Err(message) => {
                let saved = save(&cfg.crashes_dir, target.name(), target.extension(), input);
                stats.failures.push(Failure {
                    target: target.name(),
                    message,
                    saved,
                });
                false
            }
        }
    };
    let initial = corpus.clone();
    for input in &initial {
        let r = run_guarded(target, input, cfg);
        record(&mut stats, input, r);
        if !stats.failures.is_empty() {
            stats.corpus = corpus.len();
            stats.elapsed = start.elapsed();
            return stats;
        }
    }
    while start.elapsed() < cfg.duration && !corpus.is_empty() {
        let mut child = corpus[rng.random_range(0..corpus.len())].clone();
        for _ in 0..rng.random_range(1..=4) {
            target.mutate(&mut rng, &mut child, &corpus);
        }
        child.truncate(target.max_len());
        let r = run_guarded(target, &child, cfg);
        let new = record(&mut stats, &child, r);
        if !stats.failures.is_empty() {
            break;
        }
        if new {
            if corpus.len() < cfg.max_corpus {
                corpus.push(child.clone());
            } else {
                let i = rng.random_range(stats.seeds..corpus.len().max(stats.seeds + 1));
                if i < corpus.len() {
                    corpus[i] = child.clone();
                }
            }
            fresh.push(child);
        }
    }
    if let Some(dir) = &corpus_dir {
        for input in &fresh {
            save(dir, "entry", target.extension(), input);
        }
    }
    stats.corpus = corpus.len();
    stats.elapsed = start.elapsed();
    stats
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_are_normalised() {
        assert_eq!(
            normalise("invalid task: subtasks[1].estimator.count: must be at least 1, got 0.5e-3"),
            "invalid task: subtasks[#].estimator.count: must be at least #, got #"
        );
        assert_eq!(
            normalise("unknown variant `foo`, expected"),
            "unknown variant `_`, expected"
        );
        assert_eq!(
            normalise("record (opcode 0xfe) at byte 12"),
            "record (opcode #) at byte #"
        );
        assert_eq!(
            normalise("TOML parse error at line 3, column 1\n  |\n3 | x\n  | ^\nexpected `=`"),
            "expected `_`"
        );
    }
}
