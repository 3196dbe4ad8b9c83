//! [`Localizer3`] checkpoints: the state of a running 6-DOF task as bytes, and back.
//!
//! The design is [`crate::task::checkpoint`]'s. A checkpoint holds what the Localizer3 was
//! built from (the task as TOML, the mesh's vertices and triangles, the table, the seed)
//! and its journal: every `next_action` that could plan a sweep and every observation it
//! took, in order, with the observations exactly as given (every `f64` bit for bit).
//! [`Localizer3::restore`] builds the mesh again through [`Mesh::new`] (so it is validated
//! as any mesh is) and the Localizer3 through [`Localizer3::new`], then replays the journal
//! through the public loop: the restored Localizer3 went through the same checks and
//! updates as the original and is bit-identical to it (the same planar beliefs, S3
//! particles, plate fit, random streams, events, next action and estimate).
//!
//! An observation is journaled once the Localizer3 has taken it: a refused one (on which
//! nothing changes) is not. One case takes an observation and still reports an error: the
//! planar subtasks accept it and S3's hand-off then fails; its replay fails the same way,
//! and is accepted as long as the observation is taken again.
//!
//! The checkpoint records a fingerprint of the state it was taken in (both random streams'
//! positions, the counts of observations, planar sweeps, plate touches and events (a single
//! 6-DOF stage has no planar Localizer: its stream's position and sweeps count 0), whether
//! S3 runs, the finish reason and the estimate's bits). A checkpoint that replays to
//! another state, e.g. one written by a version of ddafs whose estimators have since
//! changed, is refused with [`DdafsError::CorruptCheckpoint`] rather than resumed silently.
//!
//! Its envelope is [`crate::checkpoint`]'s, with its own kind
//! ([`Kind::Localizer3`]): a planar Localizer's bytes given to [`Localizer3::restore`], or a
//! 6-DOF one's given to [`Localizer::restore`](crate::Localizer::restore), are refused with
//! an error that says which kind they hold. Replaying costs what the original updates cost.

use std::sync::Arc;

use serde::{Deserialize, Serialize};

use super::spatial::{Localizer3, Observation3};
use crate::checkpoint::{check_observation3, corrupt, decode, encode, Kind};
#[cfg(doc)]
use crate::error::DdafsError;
use crate::error::Result;
use crate::geometry::pose3::{Point3, Vector3};
use crate::geometry::{Bounds, Mesh, Sweep3};
use crate::models::Contact3;
use crate::task::checkpoint::replays_elsewhere;
use crate::task::checkpoint::MAX_JOURNAL;
use crate::task::spec::TaskSpec;

/// One call that changed a Localizer3.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Step3 {
    /// `next_action` planned a sweep (or found there was none).
    Plan,
    /// `observe` took this observation.
    Observe(Observation3),
}

/// The constructor's table and seed, and every call that changed the state.
#[derive(Clone, Debug)]
pub(crate) struct Journal3 {
    table: Bounds,
    seed: u64,
    steps: Vec<Step3>,
}

impl Journal3 {
    pub(crate) fn new(table: Bounds, seed: u64) -> Self {
        Self {
            table,
            seed,
            steps: Vec::new(),
        }
    }

    pub(crate) fn plan(&mut self) {
        self.steps.push(Step3::Plan);
    }

    pub(crate) fn observed(&mut self, obs: &Observation3) {
        self.steps.push(Step3::Observe(*obs));
    }
}

/// A 3-D contact as stored: its point and its unit normal, bit for bit.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
struct StoredContact3 {
    point: [f64; 3],
    normal: Option<[f64; 3]>,
}

/// An [`Observation3`] as stored.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
struct StoredObservation3 {
    start: [f64; 3],
    end: [f64; 3],
    radius: f64,
    contact: Option<StoredContact3>,
    blocked: bool,
}

impl StoredObservation3 {
    fn of(o: &Observation3) -> Self {
        let s = &o.travelled;
        Self {
            start: s.start().coords.into(),
            end: s.end().coords.into(),
            radius: s.radius(),
            contact: o.contact.map(|c| StoredContact3 {
                point: c.point().coords.into(),
                normal: c.normal().map(Into::into),
            }),
            blocked: o.blocked,
        }
    }

    /// The observation, checked as the constructors and
    /// [`check_observation3`] check one.
    fn to_observation(self) -> Result<Observation3> {
        let p = |v: [f64; 3]| Point3::new(v[0], v[1], v[2]);
        let travelled = Sweep3::new(p(self.start), p(self.end), self.radius)?;
        let contact = self
            .contact
            .map(|c| Contact3::from_stored(p(c.point), c.normal.map(Vector3::from)));
        let o = Observation3 {
            travelled,
            contact,
            blocked: self.blocked,
        };
        check_observation3(&o)?;
        Ok(o)
    }
}

/// A journal entry as stored.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
enum StoredStep3 {
    Plan,
    Observe(StoredObservation3),
}

/// What a state looked like, to check a replay against.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct Fingerprint3 {
    rng_word_pos: [u64; 2],
    planar_rng_word_pos: [u64; 2],
    observations: usize,
    planar_sweeps: usize,
    plate_touches: usize,
    events: usize,
    s3: bool,
    finish: Option<String>,
    pending: bool,
    estimate: [u64; 6],
}

/// A checkpoint's payload.
#[derive(Serialize, Deserialize)]
struct State3 {
    /// The ddafs version that wrote it, for error messages.
    ddafs: String,
    task_toml: String,
    vertices: Vec<[f64; 3]>,
    triangles: Vec<[u32; 3]>,
    table: [f64; 4],
    seed: u64,
    steps: Vec<StoredStep3>,
    fingerprint: Fingerprint3,
}

fn split(pos: u128) -> [u64; 2] {
    [pos as u64, (pos >> 64) as u64]
}

impl Localizer3 {
    fn fingerprint(&self) -> Fingerprint3 {
        Fingerprint3 {
            rng_word_pos: split(self.rng_word_pos()),
            planar_rng_word_pos: split(self.planar().map_or(0, |p| p.rng_word_pos())),
            observations: self.total_sweeps(),
            planar_sweeps: self.planar().map_or(0, |p| p.total_sweeps()),
            plate_touches: self.plate().points().len(),
            events: self.events().len(),
            s3: self.particles3().is_some(),
            finish: self.finish_reason().map(|f| f.as_str().to_string()),
            pending: self.pending().is_some(),
            estimate: self.estimate().to_array().map(f64::to_bits),
        }
    }

    /// The Localizer3 as a checkpoint: versioned bytes that [`Localizer3::restore`] turns
    /// back into a Localizer3 in exactly this state (the same next action, the same
    /// estimate). See [`crate::task::checkpoint3`] for what it holds.
    pub fn checkpoint(&self) -> Result<Vec<u8>> {
        let mesh = self.mesh();
        let state = State3 {
            ddafs: env!("CARGO_PKG_VERSION").to_string(),
            task_toml: self.spec().to_toml_string(),
            vertices: mesh.vertices().iter().map(|v| v.coords.into()).collect(),
            triangles: mesh.triangles().to_vec(),
            table: self.journal.table.to_array(),
            seed: self.journal.seed,
            steps: self
                .journal
                .steps
                .iter()
                .map(|s| match s {
                    Step3::Plan => StoredStep3::Plan,
                    Step3::Observe(o) => StoredStep3::Observe(StoredObservation3::of(o)),
                })
                .collect(),
            fingerprint: self.fingerprint(),
        };
        encode(Kind::Localizer3, &state)
    }

    /// The Localizer3 saved by [`Localizer3::checkpoint`], in exactly the state it was
    /// saved in.
    ///
    /// Errors: [`DdafsError::CheckpointVersion`] for a checkpoint of another format
    /// version; [`DdafsError::CorruptCheckpoint`] for bytes that are not a 6-DOF Localizer
    /// checkpoint (a planar Localizer's included: the message names the kind they hold),
    /// are truncated or corrupt, hold an invalid task, mesh, table or observation, or
    /// replay to a state other than the one recorded (a checkpoint from a build whose
    /// estimators differ). Never panics on arbitrary bytes.
    pub fn restore(bytes: &[u8]) -> Result<Self> {
        let bad = |r: String| corrupt(Kind::Localizer3, r);
        let st: State3 = decode(Kind::Localizer3, bytes)?;
        if st.steps.len() > MAX_JOURNAL {
            return Err(bad(format!(
                "{} journal entries (at most {MAX_JOURNAL})",
                st.steps.len()
            )));
        }
        let spec = TaskSpec::from_toml_str(&st.task_toml).map_err(|e| bad(format!("task: {e}")))?;
        let mesh = Mesh::new(
            st.vertices
                .iter()
                .map(|v| Point3::new(v[0], v[1], v[2]))
                .collect(),
            st.triangles.clone(),
        )
        .map_err(|e| bad(format!("mesh: {e}")))?;
        let table = Bounds::new(st.table[0], st.table[1], st.table[2], st.table[3])
            .map_err(|e| bad(format!("table: {e}")))?;
        // Every observation is checked before the (costly) replay starts.
        let steps = st
            .steps
            .iter()
            .enumerate()
            .map(|(i, s)| match s {
                StoredStep3::Plan => Ok(Step3::Plan),
                StoredStep3::Observe(o) => o
                    .to_observation()
                    .map(Step3::Observe)
                    .map_err(|e| bad(format!("journal entry {i}: {e}"))),
            })
            .collect::<Result<Vec<_>>>()?;
        let mut loc = Localizer3::new(&spec, Arc::new(mesh), table, st.seed)
            .map_err(|e| bad(format!("the task does not build a 6-DOF Localizer: {e}")))?;
        for (i, step) in steps.iter().enumerate() {
            match step {
                Step3::Plan => {
                    loc.next_action();
                }
                Step3::Observe(obs) => {
                    let before = loc.total_sweeps();
                    if let Err(e) = loc.observe(obs) {
                        // Taken, then an error (S3's hand-off), as when it was journaled.
                        if loc.total_sweeps() == before {
                            return Err(bad(format!(
                                "journal entry {i}: the observation is refused on replay ({e})"
                            )));
                        }
                    }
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

fn describe_difference(saved: &Fingerprint3, now: &Fingerprint3) -> String {
    let mut parts = Vec::new();
    let mut count = |name: &str, a: usize, b: usize| {
        if a != b {
            parts.push(format!("{name} {a} vs {b}"));
        }
    };
    count("observations", saved.observations, now.observations);
    count("planar sweeps", saved.planar_sweeps, now.planar_sweeps);
    count("plate touches", saved.plate_touches, now.plate_touches);
    count("events", saved.events, now.events);
    if saved.s3 != now.s3 {
        parts.push(format!("S3 running {} vs {}", saved.s3, now.s3));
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
    if saved.rng_word_pos != now.rng_word_pos
        || saved.planar_rng_word_pos != now.planar_rng_word_pos
    {
        parts.push("the random streams' positions".into());
    }
    if saved.estimate != now.estimate {
        parts.push("the estimate".into());
    }
    if parts.is_empty() {
        parts.push("unknown".into());
    }
    parts.join(", ")
}
