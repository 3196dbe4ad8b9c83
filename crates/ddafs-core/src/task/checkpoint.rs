//! [`Localizer`] checkpoints: the state of a running task as bytes, and back.
//!
//! A checkpoint holds what the Localizer was built from (the task, the shape, the table,
//! the seed) and its journal: every `next_action` that planned a sweep and every accepted
//! observation, in order, with the observations exactly as given. [`Localizer::restore`]
//! builds the Localizer again and replays the journal through the public loop, so a
//! restored Localizer went through the same checks and updates as the original and is
//! bit-identical to it: the same beliefs, random stream, events, next action and estimate.
//! Replay is deterministic whatever the thread count (see [`crate::belief`]).
//!
//! The checkpoint also records a fingerprint of the state it was taken in (the random
//! stream's position, the counts of observations, sweeps and events, the finish reason
//! and the estimate's bits). A checkpoint that replays to another state, e.g. one written
//! by a version of ddafs whose estimators have since changed, is refused with
//! [`DdafsError::CorruptCheckpoint`] rather than resumed silently.
//!
//! Replaying costs what the original updates cost (milliseconds per sweep with the
//! paper's 16 000 particles). The envelope (magic, format version, checksum) is that of
//! [`crate::checkpoint`].

use serde::{Deserialize, Serialize};

use super::Localizer;
use crate::checkpoint::{check_observation, corrupt, decode, encode, Kind};
#[cfg(doc)]
use crate::error::DdafsError;
use crate::error::Result;
use crate::geometry::{Bounds, ConvexPolygon};
use crate::math::Point2;
use crate::observation::Observation;
use crate::task::spec::TaskSpec;

/// Largest journal a checkpoint may hold (calls to `next_action` and `observe`).
pub const MAX_JOURNAL: usize = 1 << 20;

/// One call that changed a Localizer.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub(crate) enum Step {
    /// `next_action` planned a sweep (or found there was none).
    Plan,
    /// `observe` accepted this observation.
    Observe(Observation),
}

/// The constructor's table and seed, and every call that changed the state.
#[derive(Clone, Debug)]
pub(crate) struct Journal {
    table: Bounds,
    seed: u64,
    steps: Vec<Step>,
}

impl Journal {
    pub(crate) fn new(table: Bounds, seed: u64) -> Self {
        Self {
            table,
            seed,
            steps: Vec::new(),
        }
    }

    pub(crate) fn plan(&mut self) {
        self.steps.push(Step::Plan);
    }

    pub(crate) fn observed(&mut self, obs: &Observation) {
        self.steps.push(Step::Observe(*obs));
    }

    fn observations(&self) -> usize {
        self.steps
            .iter()
            .filter(|s| matches!(s, Step::Observe(_)))
            .count()
    }
}

/// What a state looked like, to check a replay against.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct Fingerprint {
    rng_word_pos: [u64; 2],
    observations: usize,
    total_sweeps: usize,
    events: usize,
    finish: Option<String>,
    pending: bool,
    estimate: [u64; 3],
}

/// A checkpoint's payload.
#[derive(Serialize, Deserialize)]
struct State {
    /// The ddafs version that wrote it, for error messages.
    ddafs: String,
    task_toml: String,
    vertices: Vec<[f64; 2]>,
    table: [f64; 4],
    seed: u64,
    steps: Vec<Step>,
    fingerprint: Fingerprint,
}

/// What a checkpoint holds, without replaying it ([`Localizer::inspect_checkpoint`]).
#[derive(Clone, Debug)]
pub struct CheckpointInfo {
    /// The ddafs version that wrote it.
    pub ddafs_version: String,
    /// The task.
    pub spec: TaskSpec,
    /// The object model.
    pub shape: ConvexPolygon,
    /// The table the Localizer was built with.
    pub table: Bounds,
    /// The seed it was built with.
    pub seed: u64,
    /// Observations accepted before the checkpoint.
    pub observations: usize,
    /// Journal entries (plans and observations).
    pub steps: usize,
}

impl Localizer {
    fn fingerprint(&self) -> Fingerprint {
        let pos = self.rng_word_pos();
        let e = self.estimate();
        Fingerprint {
            rng_word_pos: [pos as u64, (pos >> 64) as u64],
            observations: self.journal.observations(),
            total_sweeps: self.total_sweeps(),
            events: self.events().len(),
            finish: self.finish_reason().map(|f| f.as_str().to_string()),
            pending: self.pending().is_some(),
            estimate: [
                e.x.to_bits(),
                e.y.to_bits(),
                e.yaw.map_or(u64::MAX, f64::to_bits),
            ],
        }
    }

    /// The Localizer as a checkpoint: versioned bytes that [`Localizer::restore`] turns back
    /// into a Localizer in exactly this state (the same next action, the same estimate).
    /// See [`crate::task::checkpoint`] for what it holds.
    pub fn checkpoint(&self) -> Result<Vec<u8>> {
        let state = State {
            ddafs: env!("CARGO_PKG_VERSION").to_string(),
            task_toml: self.spec().to_toml_string(),
            vertices: self.shape().vertices().iter().map(|v| [v.x, v.y]).collect(),
            table: self.journal.table.to_array(),
            seed: self.journal.seed,
            steps: self.journal.steps.clone(),
            fingerprint: self.fingerprint(),
        };
        encode(Kind::Localizer, &state)
    }

    fn decode_checkpoint(bytes: &[u8]) -> Result<(State, CheckpointInfo)> {
        let bad = |r: String| corrupt(Kind::Localizer, r);
        let st: State = decode(Kind::Localizer, bytes)?;
        let spec = TaskSpec::from_toml_str(&st.task_toml).map_err(|e| bad(format!("task: {e}")))?;
        let shape = ConvexPolygon::new(
            st.vertices
                .iter()
                .map(|v| Point2::new(v[0], v[1]))
                .collect(),
        )
        .map_err(|e| bad(format!("shape: {e}")))?;
        let table = Bounds::new(st.table[0], st.table[1], st.table[2], st.table[3])
            .map_err(|e| bad(format!("table: {e}")))?;
        if st.steps.len() > MAX_JOURNAL {
            return Err(bad(format!(
                "{} journal entries (at most {MAX_JOURNAL})",
                st.steps.len()
            )));
        }
        let observations = st
            .steps
            .iter()
            .filter(|s| matches!(s, Step::Observe(_)))
            .count();
        let info = CheckpointInfo {
            ddafs_version: st.ddafs.clone(),
            spec,
            shape,
            table,
            seed: st.seed,
            observations,
            steps: st.steps.len(),
        };
        Ok((st, info))
    }

    /// What a checkpoint holds (the task, the shape, the table, the seed, how far it had
    /// got), after checking its envelope and contents but without replaying it: e.g. to
    /// refuse a task too large to resume here. Errors as for [`Localizer::restore`].
    pub fn inspect_checkpoint(bytes: &[u8]) -> Result<CheckpointInfo> {
        Self::decode_checkpoint(bytes).map(|(_, info)| info)
    }

    /// The Localizer saved by [`Localizer::checkpoint`], in exactly the state it was saved
    /// in.
    ///
    /// Errors: [`DdafsError::CheckpointVersion`] for a checkpoint of another format
    /// version; [`DdafsError::CorruptCheckpoint`] for bytes that are not a Localizer
    /// checkpoint, are truncated or corrupt, hold an invalid task, shape, table or
    /// observation, or replay to a state other than the one recorded (a checkpoint from
    /// a build whose estimators differ). Never panics on arbitrary bytes.
    pub fn restore(bytes: &[u8]) -> Result<Self> {
        let (st, info) = Self::decode_checkpoint(bytes)?;
        let bad = |r: String| corrupt(Kind::Localizer, r);
        let mut loc = Localizer::new(&info.spec, &info.shape, info.table, info.seed)
            .map_err(|e| bad(format!("the task does not build a Localizer: {e}")))?;
        for (i, step) in st.steps.iter().enumerate() {
            match step {
                Step::Plan => {
                    loc.next_action();
                }
                Step::Observe(obs) => {
                    check_observation(obs).map_err(|e| bad(format!("journal entry {i}: {e}")))?;
                    loc.observe(obs).map_err(|e| {
                        bad(format!(
                            "journal entry {i}: the observation is refused on replay ({e})"
                        ))
                    })?;
                }
            }
        }
        let now = loc.fingerprint();
        if now != st.fingerprint {
            return Err(bad(replays_elsewhere(
                &st.ddafs,
                &describe_difference(&st.fingerprint, &now),
            )));
        }
        Ok(loc)
    }
}

/// Why a checkpoint written by ddafs `written_in` is refused when its replay ends in
/// another state than the saved one: `difference` says how they differ.
pub(crate) fn replays_elsewhere(written_in: &str, difference: &str) -> String {
    format!(
        "it replays to another state in this build (ddafs {}) than the one it was written in \
         (ddafs {written_in}): {difference}",
        env!("CARGO_PKG_VERSION")
    )
}

fn describe_difference(saved: &Fingerprint, now: &Fingerprint) -> String {
    let mut parts = Vec::new();
    if saved.observations != now.observations {
        parts.push(format!(
            "observations {} vs {}",
            saved.observations, now.observations
        ));
    }
    if saved.total_sweeps != now.total_sweeps {
        parts.push(format!(
            "sweeps {} vs {}",
            saved.total_sweeps, now.total_sweeps
        ));
    }
    if saved.events != now.events {
        parts.push(format!("events {} vs {}", saved.events, now.events));
    }
    if saved.finish != now.finish {
        parts.push(format!("finish {:?} vs {:?}", saved.finish, now.finish));
    }
    if saved.pending != now.pending {
        parts.push(format!(
            "pending sweep {} vs {}",
            saved.pending, now.pending
        ));
    }
    if saved.rng_word_pos != now.rng_word_pos {
        parts.push("the random stream's position".into());
    }
    if saved.estimate != now.estimate {
        parts.push("the estimate".into());
    }
    if parts.is_empty() {
        parts.push("unknown".into());
    }
    parts.join(", ")
}
