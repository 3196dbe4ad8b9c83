//! The D-DAFS loop: a state machine over the task's subtasks.
//!
//! ```text
//! next_action() -> GuardedSweep -> robot -> Observation -> observe() -> ... -> estimate()
//! ```
//! The Localizer knows nothing of the simulator: a real controller drives it the same way.

use nalgebra::Matrix3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::belief::{GridBelief, GridPrior, ParticleBelief, ResampleConfig};
use crate::error::{DdafsError, Result};
use crate::geometry::{Bounds, ConvexPolygon, Sweep};
use crate::math::{Point2, Pose2, Real};
use crate::models::Contact;
use crate::models::{ContactModel, DepthModel, NoContactModel};
use crate::observation::{GuardedSweep, Observation};
use crate::planning::{InfoPolicy, OpenLoopPolicy, RasterPolicy, RewardTerms};
use crate::task::checkpoint::Journal;
use crate::task::consistency::{
    chi2_cdf, chi2_quantile, contact_chi2, is_surprising, log_peak, log_predictive, CollapsePolicy,
    Consistency, ObservationFit, PriorSnapshot,
};
use crate::task::reprobe::Verdict;
use crate::task::spec::{
    DepthModelSpec, EstimatorSpec, Handoff, HandoffPrior, NoContactSpec, PolicySpec,
    ResamplingSpec, SubtaskSpec, TaskSpec, Trigger,
};

/// The current estimate of the object's pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Estimate {
    /// Index of the subtask that produced it.
    pub subtask: usize,
    /// Position, table frame.
    pub x: Real,
    /// Position, table frame.
    pub y: Real,
    /// Yaw modulo the shape's symmetry, once a subtask estimates it (S2); `None` in S1.
    pub yaw: Option<Real>,
    /// Covariance of (x, y, yaw); the yaw row and column are zero while yaw is unknown.
    pub covariance: Matrix3<Real>,
}

impl Estimate {
    /// The estimate as a pose (yaw 0 while unknown).
    pub fn pose(&self) -> Pose2 {
        Pose2 {
            x: self.x,
            y: self.y,
            yaw: self.yaw.unwrap_or(0.0),
        }
    }
}

/// Something that happened in the loop, for logs and records.
#[derive(Clone, Debug, PartialEq)]
pub struct Event {
    /// Number of observations taken before it (so an event caused by observation `k`,
    /// counting from 0, carries `k + 1`; the start of the task carries 0).
    pub sweep: usize,
    /// What kind of thing happened, for counting.
    pub kind: EventKind,
    /// What happened.
    pub message: String,
}

/// The kind of an [`Event`], machine-readable ([`EventKind::as_str`] gives its name).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum EventKind {
    /// A subtask started (`start`).
    Start,
    /// One subtask handed its belief to the next (`switch`).
    Switch,
    /// An S1 sweep was blocked at its start (`blocked`).
    Blocked,
    /// An S2 sweep was blocked at its start; the policy backs off (`back-off`).
    BackOff,
    /// The particles were resampled (`resample`).
    Resample,
    /// The last subtask met its stop rule with consistent evidence (`converged`).
    Converged,
    /// A subtask's contact or sweep budget ran out (`budget-spent`).
    BudgetSpent,
    /// The consistency test turned to "inconsistent", or a subtask finished while it said
    /// so (`inconsistent`).
    Inconsistent,
    /// The consistency test turned back to "consistent" (`consistent`).
    Consistent,
    /// No particle explained an observation and S2 was re-seeded (`collapse`).
    Collapse,
    /// The object is not in the region (`not-found`).
    NotFound,
    /// A hand-off fell back to a weaker method (`fallback`).
    Fallback,
    /// The information-driven policy found no sweep worth making (`no-gain`).
    NoGain,
    /// The policy could not plan (`policy-error`).
    PolicyError,
    /// An observation no particle explains was left out (a blocked start) (`ignored`).
    Ignored,
    /// The Localizer refused an observation (recorded by callers such as the simulator;
    /// the Localizer itself is unchanged by a refusal) (`rejected`).
    Rejected,
    /// The caller stopped on an error it could not recover from (`lost`; callers only).
    Lost,
    /// A contact was held back for a confirmation sweep (`reprobe`; see
    /// [`ReprobeSpec`](crate::task::ReprobeSpec)).
    Reprobe,
    /// A confirmation sweep met the held contact again, and both were taken (`confirmed`).
    Confirmed,
    /// A confirmation sweep ran through the held contact's place: the held stop was a
    /// transient, and was taken as free travel (`spurious`).
    Spurious,
    /// A subtask was skipped: its target DOFs already met its stop rule when it would
    /// have started (`skipped`).
    Skipped,
}

impl EventKind {
    /// Every kind, in order.
    pub const ALL: [EventKind; 21] = [
        EventKind::Start,
        EventKind::Switch,
        EventKind::Blocked,
        EventKind::BackOff,
        EventKind::Resample,
        EventKind::Converged,
        EventKind::BudgetSpent,
        EventKind::Inconsistent,
        EventKind::Consistent,
        EventKind::Collapse,
        EventKind::NotFound,
        EventKind::Fallback,
        EventKind::NoGain,
        EventKind::PolicyError,
        EventKind::Ignored,
        EventKind::Rejected,
        EventKind::Lost,
        EventKind::Reprobe,
        EventKind::Confirmed,
        EventKind::Spurious,
        EventKind::Skipped,
    ];

    /// The kind's name, kebab-case (`"collapse"`, `"back-off"`, ...).
    pub fn as_str(&self) -> &'static str {
        match self {
            EventKind::Start => "start",
            EventKind::Switch => "switch",
            EventKind::Blocked => "blocked",
            EventKind::BackOff => "back-off",
            EventKind::Resample => "resample",
            EventKind::Converged => "converged",
            EventKind::BudgetSpent => "budget-spent",
            EventKind::Inconsistent => "inconsistent",
            EventKind::Consistent => "consistent",
            EventKind::Collapse => "collapse",
            EventKind::NotFound => "not-found",
            EventKind::Fallback => "fallback",
            EventKind::NoGain => "no-gain",
            EventKind::PolicyError => "policy-error",
            EventKind::Ignored => "ignored",
            EventKind::Rejected => "rejected",
            EventKind::Lost => "lost",
            EventKind::Reprobe => "reprobe",
            EventKind::Confirmed => "confirmed",
            EventKind::Spurious => "spurious",
            EventKind::Skipped => "skipped",
        }
    }
}

impl std::fmt::Display for EventKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Why the task ended ([`Localizer::finish_reason`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum FinishReason {
    /// The stop rule's uncertainty bounds were met and the evidence is consistent
    /// (`converged`).
    Converged,
    /// The contact budget (`stop.max_contacts`) ran out (`contact-budget`).
    ContactBudget,
    /// The sweep budget (`stop.max_sweeps`) ran out (`sweep-budget`).
    SweepBudget,
    /// The subtask ended (bounds met or budget spent) while the consistency test said the
    /// evidence contradicts the estimate (`inconsistent`): do not trust the estimate.
    Inconsistent,
    /// The information-driven policy found no sweep worth making (`no-gain`).
    NoGain,
    /// The policy could not plan a sweep (`policy-error`).
    PolicyError,
    /// A last subtask with a grid ended on its first contact (`contact`).
    Contact,
    /// S1 found no object in the region (`not-found`).
    NotFound,
}

impl FinishReason {
    /// The reason's name, kebab-case.
    pub fn as_str(&self) -> &'static str {
        match self {
            FinishReason::Converged => "converged",
            FinishReason::ContactBudget => "contact-budget",
            FinishReason::SweepBudget => "sweep-budget",
            FinishReason::Inconsistent => "inconsistent",
            FinishReason::NoGain => "no-gain",
            FinishReason::PolicyError => "policy-error",
            FinishReason::Contact => "contact",
            FinishReason::NotFound => "not-found",
        }
    }
}

impl std::fmt::Display for FinishReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Where the localizer stands.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SubtaskState {
    /// Running subtask `index`.
    Running {
        /// The subtask's index in the task.
        index: usize,
    },
    /// The last subtask met its stop rule.
    Finished,
    /// S1's raster ended without a contact: the object is not in the region.
    NotFound,
}

#[allow(clippy::large_enum_variant)] // one Stage per Localizer; boxing buys nothing
#[derive(Clone)]
enum Stage {
    Grid {
        belief: GridBelief,
        policy: RasterPolicy,
    },
    Particles {
        belief: ParticleBelief,
        policy: S2Policy,
        count: usize,
        resampling: ResamplingSpec,
    },
    Done,
}

/// S2's policy: the paper's open-loop face sequence, or the information-driven choice.
#[allow(clippy::large_enum_variant)]
#[derive(Clone)]
enum S2Policy {
    OpenLoop(OpenLoopPolicy),
    Info { policy: InfoPolicy, min_gain: Real },
}

impl S2Policy {
    /// A sweep ran: the open-loop policy moves to its next face; the info policy resets
    /// its standoff.
    fn advance(&mut self) {
        match self {
            S2Policy::OpenLoop(p) => p.advance(),
            S2Policy::Info { policy, .. } => policy.reset(),
        }
    }

    /// The sweep was blocked at its start: plan again from farther out. False once the
    /// standoff has grown past its limit.
    fn back_off(&mut self) -> bool {
        match self {
            S2Policy::OpenLoop(p) => p.back_off(),
            S2Policy::Info { policy, .. } => policy.back_off(),
        }
    }
}

/// Runs a [`TaskSpec`] for one object on one table: plans sweeps, takes their outcomes, and
/// hands each subtask's belief to the next (S1's grid posterior to S2's particles).
///
/// Cloning copies the whole state (beliefs, policy, random stream): the clone plans and
/// updates exactly as the original would.
#[derive(Clone)]
pub struct Localizer {
    spec: TaskSpec,
    shape: ConvexPolygon,
    region: Bounds,
    contact_model: ContactModel,
    rng: ChaCha8Rng,
    /// What [`Localizer::checkpoint`] saves and replays (see [`crate::task::checkpoint`]).
    pub(crate) journal: Journal,
    stage: Stage,
    state: SubtaskState,
    index: usize,
    sweeps: usize,
    contacts: usize,
    total_sweeps: usize,
    observations: usize,
    s1_sweeps: Vec<Sweep>,
    pending: Option<GuardedSweep>,
    tip: Option<Point2>,
    last_choice: Option<RewardTerms>,
    events: Vec<Event>,
    last_estimate: Option<Estimate>,
    finish: Option<FinishReason>,
    /// S1's grid, kept at the hand-off for re-seeding (only its region is used).
    s1_grid: Option<GridBelief>,
    /// The contacts S2's belief holds, with their travelled sweeps, oldest first.
    s2_contacts: Vec<(Sweep, Contact)>,
    /// S2's free sweeps, oldest first.
    s2_free: Vec<Sweep>,
    fits: Vec<ObservationFit>,
    collapses: usize,
    inconsistent: bool,
    /// S2 observations after which the bounds were met but the gate held "converged" back.
    held_back: usize,
    /// A contact held back for its confirmation sweep (`[reprobe]`).
    held: Option<Held>,
}

/// A contact held back until its confirmation sweep has run ([`ReprobeSpec`](crate::task::ReprobeSpec)).
#[derive(Clone, Copy, Debug)]
struct Held {
    /// The observation that stopped on the contact.
    obs: Observation,
    /// The confirmation sweep planned for it.
    confirm: Sweep,
    /// Confirmation sweeps run so far for this contact (and the ones it replaced).
    attempts: usize,
}

impl Localizer {
    /// A localizer for `shape` on `table`, reproducible from `seed`.
    ///
    /// The search region is the task's `initial_region`, or the table. Errors: an invalid
    /// task, or one that does not fit the shape (grid spacing not below its short side).
    pub fn new(spec: &TaskSpec, shape: &ConvexPolygon, table: Bounds, seed: u64) -> Result<Self> {
        spec.validate()?;
        if spec.is_spatial() {
            return Err(DdafsError::InvalidArgument {
                name: "task",
                reason: format!(
                    "{:?} ends in a 6-DOF (mesh) subtask; run it with Localizer3 and the mesh",
                    spec.name
                ),
            });
        }
        spec.validate_for(shape)?;
        let region = match spec.initial_region {
            Some(r) => Bounds::new(r[0], r[1], r[2], r[3])?,
            None => table,
        };
        spec.validate_sizes(shape, &region)?;
        let contact_model = ContactModel::new(spec.sigma_p, spec.sigma_n())?;
        let mut this = Self {
            spec: spec.clone(),
            shape: shape.clone(),
            region,
            contact_model,
            rng: ChaCha8Rng::seed_from_u64(seed),
            journal: Journal::new(table, seed),
            stage: Stage::Done,
            state: SubtaskState::Running { index: 0 },
            index: 0,
            sweeps: 0,
            contacts: 0,
            total_sweeps: 0,
            observations: 0,
            s1_sweeps: Vec::new(),
            pending: None,
            tip: None,
            last_choice: None,
            events: Vec::new(),
            last_estimate: None,
            finish: None,
            s1_grid: None,
            s2_contacts: Vec::new(),
            s2_free: Vec::new(),
            fits: Vec::new(),
            collapses: 0,
            inconsistent: false,
            held_back: 0,
            held: None,
        };
        this.stage = this.start_grid(&spec.subtasks[0])?;
        this.event(EventKind::Start, format!("start {}", spec.subtasks[0].name));
        Ok(this)
    }

    fn event(&mut self, kind: EventKind, message: String) {
        self.events.push(Event {
            sweep: self.observations,
            kind,
            message,
        });
    }

    fn start_grid(&self, sub: &SubtaskSpec) -> Result<Stage> {
        let EstimatorSpec::Grid {
            spacing,
            depth_model,
        } = &sub.estimator
        else {
            return Err(DdafsError::InvalidArgument {
                name: "task",
                reason: "subtasks[0].estimator: the first subtask must be a grid".into(),
            });
        };
        let h = spacing.resolve(&self.shape);
        let model = match depth_model {
            DepthModelSpec::Linear => DepthModel::Linear,
            DepthModelSpec::Lut => DepthModel::table(&self.shape),
        };
        let belief = GridBelief::new(self.region, h, &self.shape, self.spec.tip_radius)?
            .with_depth_model(model);
        let pitch = match &sub.policy {
            PolicySpec::Raster { pitch } => pitch
                .map(|p| p.resolve(&self.shape))
                .unwrap_or(belief.cell_size().0),
            _ => belief.cell_size().0,
        };
        Ok(Stage::Grid {
            belief,
            policy: RasterPolicy::new(self.region, pitch)?,
        })
    }

    /// The task being run.
    pub fn spec(&self) -> &TaskSpec {
        &self.spec
    }

    /// The object model.
    pub fn shape(&self) -> &ConvexPolygon {
        &self.shape
    }

    /// The current subtask, or how the task ended.
    pub fn subtask(&self) -> SubtaskState {
        self.state
    }

    /// The current subtask's spec, while one runs.
    pub fn subtask_spec(&self) -> Option<&SubtaskSpec> {
        match self.state {
            SubtaskState::Running { index } => self.spec.subtasks.get(index),
            _ => None,
        }
    }

    /// Whether the task has ended (finished or not found).
    pub fn is_done(&self) -> bool {
        !matches!(self.state, SubtaskState::Running { .. })
    }

    /// What happened so far: subtask starts and switches, back-offs, resamplings.
    pub fn events(&self) -> &[Event] {
        &self.events
    }

    /// Sweeps observed so far (blocked starts not counted).
    pub fn total_sweeps(&self) -> usize {
        self.total_sweeps
    }

    /// The reward terms (Eq. 1) of the sweep the information-driven policy chose last, if
    /// it has chosen one.
    pub fn last_choice(&self) -> Option<RewardTerms> {
        self.last_choice
    }

    /// S1's grid, while S1 runs.
    pub fn grid(&self) -> Option<&GridBelief> {
        match &self.stage {
            Stage::Grid { belief, .. } => Some(belief),
            _ => None,
        }
    }

    /// S2's particles, while S2 runs or after it finished.
    pub fn particles(&self) -> Option<&ParticleBelief> {
        match &self.stage {
            Stage::Particles { belief, .. } => Some(belief),
            _ => None,
        }
    }

    fn speed(&self) -> Real {
        self.spec.subtasks[self.index].motion.speed()
    }

    /// The next guarded sweep to execute, or `None` once the task has ended. Calling it
    /// twice without an observation returns the same sweep.
    pub fn next_action(&mut self) -> Option<GuardedSweep> {
        if self.is_done() {
            return None;
        }
        if let Some(p) = self.pending {
            return Some(p);
        }
        self.journal.plan();
        if let Some(h) = self.held {
            let a = GuardedSweep {
                sweep: h.confirm,
                speed: self.speed(),
            };
            self.pending = Some(a);
            return Some(a);
        }
        let r = self.spec.tip_radius;
        let sweep = match &self.stage {
            Stage::Grid { policy, .. } => policy.peek(r),
            Stage::Particles { belief, policy, .. } => match policy {
                S2Policy::OpenLoop(p) => p.plan(&self.shape, &belief.mean(), r).ok(),
                S2Policy::Info { policy, min_gain } => {
                    match policy.choose(belief, Some(&self.region), self.tip) {
                        Ok(c) if c.terms.information >= *min_gain => {
                            self.last_choice = Some(c.terms);
                            Some(c.candidate.sweep)
                        }
                        Ok(c) => {
                            let msg = format!(
                                "no candidate sweep is expected to gain information (best {:.2e} nats)",
                                c.terms.information
                            );
                            self.events.push(Event {
                                sweep: self.total_sweeps,
                                kind: EventKind::NoGain,
                                message: msg,
                            });
                            self.finish = Some(FinishReason::NoGain);
                            None
                        }
                        Err(e) => {
                            self.events.push(Event {
                                sweep: self.total_sweeps,
                                kind: EventKind::PolicyError,
                                message: format!("info policy: {e}"),
                            });
                            self.finish = Some(FinishReason::PolicyError);
                            None
                        }
                    }
                }
            },
            Stage::Done => None,
        };
        match sweep {
            Some(sweep) => {
                let a = GuardedSweep {
                    sweep,
                    speed: self.speed(),
                };
                self.pending = Some(a);
                Some(a)
            }
            None => {
                if matches!(self.stage, Stage::Grid { .. }) {
                    self.state = SubtaskState::NotFound;
                    self.finish = Some(FinishReason::NotFound);
                    self.event(
                        EventKind::NotFound,
                        "S1 raster complete without a contact: object not found".into(),
                    );
                } else {
                    self.state = SubtaskState::Finished;
                    if self.finish.is_none() {
                        self.finish = Some(FinishReason::PolicyError);
                        self.event(
                            EventKind::PolicyError,
                            "the open-loop policy could not plan a sweep".into(),
                        );
                    }
                }
                None
            }
        }
    }

    /// Takes the outcome of the last planned sweep and updates the current belief; may end
    /// the subtask and hand its belief to the next.
    ///
    /// The observation is first checked against the pending sweep with the task's
    /// [`ObservationChecks`](crate::task::ObservationChecks) (start, direction, length, a
    /// contact's reach from the stop and its normal against the motion, a contact on a
    /// sweep that ran to its end, a blocked sweep that moved, an observation with no sweep
    /// pending); a violation is [`DdafsError::ObservationRejected`] naming the check.
    ///
    /// In S2, an observation no particle explains (every weight would vanish, or its
    /// surprise exceeds `consistency.collapse_surprise`) re-seeds the particles from the
    /// region and the trusted evidence, with a `collapse` event, under the default
    /// `consistency.collapse = "reseed"`; with `"error"` (the paper's) the update is refused.
    ///
    /// With the task's `[reprobe]` section on ([`ReprobeSpec`](crate::task::ReprobeSpec)), S1's hand-off contact and
    /// S2 contacts the belief finds surprising are held back: the next action is then a
    /// confirmation sweep along the same line, and its outcome decides whether the held
    /// contact is taken (with the confirmation's own contact) or was a transient (both
    /// sweeps are then taken as free travel). [`confirming`](Self::confirming) says when
    /// a contact is held.
    ///
    /// Errors: the task has ended; an observation whose radius differs from the tip's; a
    /// failed check; an observation with which every node (S1) or, without the collapse
    /// guard, every particle would vanish. On error nothing changes.
    pub fn observe(&mut self, obs: &Observation) -> Result<()> {
        if self.is_done() {
            return Err(DdafsError::InvalidArgument {
                name: "observation",
                reason: "the task has ended".into(),
            });
        }
        crate::belief::weights::check_radius(&obs.travelled, self.spec.tip_radius)?;
        self.spec.checks.check(
            self.pending.as_ref(),
            obs,
            self.spec.tip_radius,
            self.spec.sigma_p,
        )?;
        if let Some(held) = self.held {
            // The confirmation sweep of a held contact: judged, then the evidence it
            // decides on is taken, all or nothing.
            let backup = self.clone();
            self.observations += 1;
            let r = self.resolve(held, obs);
            if r.is_err() {
                *self = backup;
            } else {
                self.journal.observed(obs);
            }
            return r;
        }
        if let Some(planned) = self.pending.map(|p| p.sweep) {
            if self.should_hold(obs)? {
                let confirm = self.spec.reprobe.plan(obs, &planned)?;
                self.observations += 1;
                self.hold(obs, confirm, 0);
                self.journal.observed(obs);
                return Ok(());
            }
        }
        self.observations += 1;
        let r = self.commit(obs, true);
        if r.is_err() {
            self.observations -= 1;
        } else {
            self.journal.observed(obs);
        }
        r
    }

    /// Whether `obs` is a contact to hold back for a confirmation sweep
    /// ([`ReprobeSpec`](crate::task::ReprobeSpec)): S1's hand-off contact, or an S2 contact the belief before it
    /// finds surprising.
    fn should_hold(&self, obs: &Observation) -> Result<bool> {
        let rp = self.spec.reprobe;
        if !rp.enabled() || obs.blocked || obs.contact.is_none() {
            return Ok(false);
        }
        let sub = &self.spec.subtasks[self.index];
        let last = self.index + 1 == self.spec.subtasks.len();
        match &self.stage {
            Stage::Grid { .. } => {
                Ok(rp.first_contact && sub.trigger == Trigger::FirstContact && !last)
            }
            Stage::Particles { belief, .. } if rp.surprising => {
                // The update on a copy: the belief itself is untouched until the contact
                // is confirmed.
                let mut trial = belief.clone();
                let before = PriorSnapshot::of(&trial);
                let (peak, terms) = log_peak(&trial.contact_model(), obs.contact.as_ref());
                let lp = match trial.update(&obs.travelled, obs.contact.as_ref()) {
                    Ok(_) => before.log_predictive(&trial),
                    Err(DdafsError::WeightsVanished { .. }) => Real::NEG_INFINITY,
                    Err(e) => return Err(e),
                };
                let surprise = peak - lp;
                Ok(surprise.is_nan()
                    || lp == Real::NEG_INFINITY
                    || is_surprising(surprise, terms, self.spec.consistency.surprise_level))
            }
            _ => Ok(false),
        }
    }

    /// Holds `obs` back until its confirmation sweep `confirm` has run.
    fn hold(&mut self, obs: &Observation, confirm: Sweep, attempts: usize) {
        let at = obs.travelled.end();
        self.held = Some(Held {
            obs: *obs,
            confirm,
            attempts,
        });
        self.pending = None;
        self.tip = Some(at);
        self.event(
            EventKind::Reprobe,
            format!(
                "contact with the tip stopped at ({:.4}, {:.4}) m held for confirmation sweep {}",
                at.x,
                at.y,
                attempts + 1
            ),
        );
    }

    /// Takes the outcome `obs` of the confirmation sweep of `held`. On error the caller
    /// restores the Localizer.
    fn resolve(&mut self, held: Held, obs: &Observation) -> Result<()> {
        let rp = self.spec.reprobe;
        self.held = None;
        let at = held.obs.travelled.end();
        let gap = |o: &Observation| (o.travelled.end() - at).dot(&held.confirm.direction()) * 1e3;
        match rp.judge(&held.obs, &held.confirm, obs) {
            Verdict::Confirmed => {
                self.event(
                    EventKind::Confirmed,
                    format!(
                        "contact at ({:.4}, {:.4}) m confirmed: the confirmation stopped {:+.1} mm from it",
                        at.x,
                        at.y,
                        gap(obs)
                    ),
                );
                self.commit(&held.obs, true)?;
                if !self.is_done() {
                    self.commit(obs, false)?;
                }
            }
            Verdict::Blocked => {
                self.event(
                    EventKind::Confirmed,
                    format!(
                        "confirmation of the contact at ({:.4}, {:.4}) m blocked at its start: the object is there; contact taken",
                        at.x, at.y
                    ),
                );
                self.commit(&held.obs, true)?;
            }
            Verdict::Spurious => {
                self.event(
                    EventKind::Spurious,
                    format!(
                        "no contact again at ({:.4}, {:.4}) m: the stop was a transient, taken as free travel",
                        at.x, at.y
                    ),
                );
                self.commit(&Observation::free(held.obs.travelled), false)?;
                if !self.is_done() {
                    self.commit(&Observation::free(obs.travelled), false)?;
                }
                if let Stage::Grid { policy, .. } = &mut self.stage {
                    // The raster leg goes on from where the confirmation ended.
                    policy.resume_from(obs.travelled.end());
                }
            }
            Verdict::Moved => {
                // The held sweep is dropped, but it ran.
                self.sweeps += 1;
                self.total_sweeps += 1;
                if held.attempts + 1 >= rp.max_attempts {
                    self.event(
                        EventKind::Reprobe,
                        format!(
                            "confirmation stopped {:+.1} mm from the held contact; after {} confirmation sweeps its contact is taken unconfirmed",
                            gap(obs),
                            held.attempts + 1
                        ),
                    );
                    self.commit(obs, true)?;
                } else {
                    let confirm = rp.plan(obs, &held.confirm)?;
                    self.hold(obs, confirm, held.attempts + 1);
                }
            }
        }
        Ok(())
    }

    /// Applies `obs` to the current subtask (and hands off if it ends); `advance` moves
    /// the policy on (false for evidence the policy did not plan: a confirmation sweep).
    /// On error the stage is as it was.
    fn commit(&mut self, obs: &Observation, advance: bool) -> Result<()> {
        let sub = self.spec.subtasks[self.index].clone();
        let last = self.index + 1 == self.spec.subtasks.len();
        // Where the tip is now, for the next sweep's motion cost.
        let tip = if obs.blocked {
            obs.travelled.start()
        } else {
            obs.travelled.end()
        };
        let stage = std::mem::replace(&mut self.stage, Stage::Done);
        match self.observe_in(stage, &sub, last, obs, advance) {
            Ok(stage) => {
                self.stage = stage;
                self.tip = Some(tip);
                Ok(())
            }
            Err((stage, e)) => {
                self.stage = stage;
                Err(e)
            }
        }
    }

    #[allow(clippy::result_large_err)]
    fn observe_in(
        &mut self,
        stage: Stage,
        sub: &SubtaskSpec,
        last: bool,
        obs: &Observation,
        advance: bool,
    ) -> std::result::Result<Stage, (Stage, DdafsError)> {
        match stage {
            Stage::Grid {
                mut belief,
                mut policy,
            } => {
                if obs.blocked {
                    // The tip could not move to the raster start: the object covers it. The
                    // next leg starts elsewhere; note it and move on.
                    policy.advance();
                    self.pending = None;
                    self.event(EventKind::Blocked, "S1 sweep blocked at its start".into());
                    return Ok(Stage::Grid { belief, policy });
                }
                if let Err(e) = belief.update(&obs.travelled, obs.contact.as_ref()) {
                    if obs.contact.is_none() && matches!(e, DdafsError::WeightsVanished { .. }) {
                        // The free sweeps have ruled out every node: the object is not in
                        // the search region.
                        self.pending = None;
                        self.sweeps += 1;
                        self.total_sweeps += 1;
                        self.state = SubtaskState::NotFound;
                        self.finish = Some(FinishReason::NotFound);
                        self.last_estimate = Some(grid_estimate(self.index, &belief));
                        self.event(
                            EventKind::NotFound,
                            "S1 ruled out the whole region: object not found".into(),
                        );
                        return Ok(Stage::Grid { belief, policy });
                    }
                    let contact_handoff = obs.contact.is_some()
                        && matches!(e, DdafsError::WeightsVanished { .. })
                        && sub.trigger == Trigger::FirstContact
                        && !last
                        && matches!(
                            self.spec.subtasks[self.index + 1].estimator,
                            EstimatorSpec::Particles {
                                handoff: Handoff::Contact,
                                ..
                            }
                        );
                    if !contact_handoff {
                        return Err((Stage::Grid { belief, policy }, e));
                    }
                    // No node explains the contact: the grid is coarser than the object's
                    // bounding circle (a round object whose ρ + r is below the nodes'
                    // half-diagonal). The contact hand-off draws from the grid's region,
                    // not its nodes, so it can go on from the contact alone.
                    self.event(
                        EventKind::Fallback,
                        "no grid node explains the contact (the grid is coarser than the bounding circle); handing off on the contact alone"
                            .into(),
                    );
                }
                if advance {
                    policy.advance();
                }
                self.pending = None;
                self.sweeps += 1;
                self.total_sweeps += 1;
                if obs.contact.is_none() {
                    self.s1_sweeps.push(obs.travelled);
                }
                let Some(contact) = obs.contact else {
                    return Ok(Stage::Grid { belief, policy });
                };
                self.contacts += 1;
                self.last_estimate = Some(grid_estimate(self.index, &belief));
                if sub.trigger == Trigger::FirstContact && !last {
                    match self.hand_off(&belief, obs, &contact) {
                        Ok(stage) => Ok(stage),
                        Err(e) => Err((Stage::Grid { belief, policy }, e)),
                    }
                } else {
                    if last {
                        self.state = SubtaskState::Finished;
                        self.finish = Some(FinishReason::Contact);
                    }
                    Ok(Stage::Grid { belief, policy })
                }
            }
            Stage::Particles {
                mut belief,
                mut policy,
                count,
                resampling,
            } => {
                if obs.blocked {
                    self.pending = None;
                    // The tip met the object at the start: that is evidence too. If no
                    // particle can explain it, it is dropped (the belief is unchanged).
                    if belief.update_blocked(obs.travelled.start()).is_err() {
                        self.event(
                            EventKind::Ignored,
                            "blocked start inconsistent with every particle; ignored".into(),
                        );
                    }
                    self.maybe_resample(&mut belief, count, &resampling);
                    if !policy.back_off() {
                        policy.advance();
                    }
                    let what = match &policy {
                        S2Policy::OpenLoop(p) => format!("towards face {}", p.face()),
                        S2Policy::Info { .. } => "chosen by information gain".into(),
                    };
                    self.event(
                        EventKind::BackOff,
                        format!("S2 sweep {what} blocked: backing off"),
                    );
                    return Ok(Stage::Particles {
                        belief,
                        policy,
                        count,
                        resampling,
                    });
                }
                // How well the belief before it predicted the observation: the update's
                // normaliser, from the per-particle log-likelihoods it added.
                let model = belief.contact_model();
                let before = PriorSnapshot::of(&belief);
                let (peak, terms) = log_peak(&model, obs.contact.as_ref());
                let lp = match belief.update(&obs.travelled, obs.contact.as_ref()) {
                    Ok(_) => before.log_predictive(&belief),
                    Err(DdafsError::WeightsVanished { .. }) => Real::NEG_INFINITY,
                    Err(e) => {
                        return Err((
                            Stage::Particles {
                                belief,
                                policy,
                                count,
                                resampling,
                            },
                            e,
                        ))
                    }
                };
                let surprise = peak - lp;
                let cs = self.spec.consistency;
                let collapse = cs.collapse == CollapsePolicy::Reseed
                    && (surprise.is_nan() || surprise > cs.collapse_surprise);
                let rng_before = self.rng.clone();
                let reseeded = if collapse {
                    self.reseed(sub, count, &resampling, obs, surprise)
                } else {
                    None
                };
                match reseeded {
                    Some((b, msg)) => {
                        belief = b;
                        self.collapses += 1;
                        self.event(EventKind::Collapse, msg);
                    }
                    None if lp == Real::NEG_INFINITY => {
                        // Every particle would vanish and nothing re-seeds: refuse it (the
                        // belief, and the random stream, are unchanged).
                        self.rng = rng_before;
                        return Err((
                            Stage::Particles {
                                belief,
                                policy,
                                count,
                                resampling,
                            },
                            DdafsError::WeightsVanished {
                                operation: if obs.contact.is_some() {
                                    "a contact particle update"
                                } else {
                                    "a no-contact particle update"
                                },
                            },
                        ));
                    }
                    None => self.record_s2(obs),
                }
                self.fits.push(ObservationFit {
                    observation: self.observations - 1,
                    contact: obs.contact.is_some(),
                    log_predictive: lp,
                    log_peak: peak,
                    surprise,
                    terms,
                    surprising: is_surprising(surprise, terms, cs.surprise_level),
                });
                if advance {
                    policy.advance();
                }
                self.pending = None;
                self.sweeps += 1;
                self.total_sweeps += 1;
                if obs.contact.is_some() {
                    self.contacts += 1;
                }
                self.maybe_resample(&mut belief, count, &resampling);
                let verdict = self.consistency_of(&belief);
                if !verdict.consistent && !self.inconsistent {
                    self.event(
                        EventKind::Inconsistent,
                        format!(
                            "evidence inconsistent with the estimate: chi2 = {:.1} (limit {:.1}, {} terms, {} contacts, p = {:.1e}); {} of the last {} observations surprising{}",
                            verdict.chi2, verdict.threshold, verdict.dof, verdict.contacts, verdict.p_value,
                            verdict.recent_surprising, cs.window,
                            match verdict.peak {
                                Some(p) if p.missed => format!(
                                    "; peak missed: a pose {:.1} reported sigma away explains the evidence better by {:.1} nats",
                                    p.sigmas,
                                    p.best_log_likelihood - p.log_likelihood
                                ),
                                _ => String::new(),
                            }
                        ),
                    );
                } else if verdict.consistent && self.inconsistent {
                    self.event(
                        EventKind::Consistent,
                        format!(
                            "evidence consistent with the estimate again: chi2 = {:.1} <= {:.1} ({} terms)",
                            verdict.chi2, verdict.threshold, verdict.dof
                        ),
                    );
                }
                self.inconsistent = !verdict.consistent;
                let stop = &sub.stop;
                // The bounds hold for the reported (inflated) covariance.
                let k = stop.sigmas * cs.covariance_inflation.sqrt();
                let bounds_met = (stop.max_linear.is_some() || stop.max_angular.is_some())
                    && self.contacts >= stop.min_contacts
                    && belief.is_converged(
                        stop.max_linear.unwrap_or(Real::INFINITY) / k,
                        stop.max_angular.unwrap_or(Real::INFINITY) / k,
                    );
                let held_back = cs.gate && !verdict.consistent;
                let converged = bounds_met && !held_back;
                let out_of_contacts = stop.max_contacts.is_some_and(|m| self.contacts >= m);
                let out_of_sweeps = stop.max_sweeps.is_some_and(|m| self.sweeps >= m);
                // Without a budget, a subtask held back by the gate gives up after `window`
                // more sweeps rather than sensing for ever.
                if bounds_met && held_back {
                    self.held_back += 1;
                }
                let out_of_patience = bounds_met
                    && held_back
                    && stop.max_contacts.is_none()
                    && stop.max_sweeps.is_none()
                    && self.held_back >= cs.window;
                if converged || out_of_contacts || out_of_sweeps || out_of_patience {
                    self.state = SubtaskState::Finished;
                    let (kind, reason, why) = if converged {
                        (EventKind::Converged, FinishReason::Converged, "converged")
                    } else if out_of_patience {
                        (
                            EventKind::Inconsistent,
                            FinishReason::Inconsistent,
                            "bounds met but held back for the consistency window",
                        )
                    } else if out_of_contacts {
                        (
                            EventKind::BudgetSpent,
                            FinishReason::ContactBudget,
                            "contact budget spent",
                        )
                    } else {
                        (
                            EventKind::BudgetSpent,
                            FinishReason::SweepBudget,
                            "sweep budget spent",
                        )
                    };
                    if held_back {
                        self.finish = Some(FinishReason::Inconsistent);
                        self.event(
                            EventKind::Inconsistent,
                            format!(
                                "{} finished: {why}, but the evidence is inconsistent with the estimate (chi2 = {:.1}, limit {:.1}; {} recent observations surprising)",
                                sub.name, verdict.chi2, verdict.threshold, verdict.recent_surprising
                            ),
                        );
                    } else {
                        self.finish = Some(reason);
                        self.event(kind, format!("{} finished: {why}", sub.name));
                    }
                }
                Ok(Stage::Particles {
                    belief,
                    policy,
                    count,
                    resampling,
                })
            }
            Stage::Done => Ok(Stage::Done),
        }
    }

    fn maybe_resample(&mut self, belief: &mut ParticleBelief, count: usize, rs: &ResamplingSpec) {
        if self.resample_quietly(belief, count, rs) {
            // `count` unless the count is adaptive.
            let n = belief.len();
            self.event(EventKind::Resample, format!("resampled to {n} particles"));
        }
    }

    /// Resamples when the effective sample size is below the threshold; true if it did.
    fn resample_quietly(
        &mut self,
        belief: &mut ParticleBelief,
        count: usize,
        rs: &ResamplingSpec,
    ) -> bool {
        if rs.ess_threshold <= 0.0 {
            return false;
        }
        // A floor at or above the cap leaves the count fixed: no adaptive count then.
        let kld = rs.kld.filter(|k| k.min_count < count);
        // With an adaptive count, the threshold is relative to the particles held.
        let held = if kld.is_some() { belief.len() } else { count };
        if belief.effective_sample_size() < rs.ess_threshold * held as Real {
            let cfg = ResampleConfig {
                jitter_scale: rs.jitter_scale,
                max_std_noise_scale: Some(rs.max_std_noise_scale),
                move_steps: rs.move_steps,
                move_particles: rs.move_particles,
                move_until_accepted: rs.move_until_accepted,
                particles: Some(count),
                kld: kld.map(|k| k.config()),
                ..ResampleConfig::default()
            };
            // The configuration was validated with the task.
            return belief.resample_with(&cfg, &mut self.rng).is_ok();
        }
        false
    }

    /// Notes an S2 observation the belief took, for the χ² test and for re-seeding.
    fn record_s2(&mut self, obs: &Observation) {
        match obs.contact {
            Some(c) => self.s2_contacts.push((obs.travelled, c)),
            None => self.s2_free.push(obs.travelled),
        }
    }

    /// The collapse guard: new particles drawn on one of the contacts (trying the newest
    /// first, at most eight), weighed by the free sweeps near it (S1's and S2's, and the
    /// observation's own if free), then by every other contact whose surprise under them
    /// is at most `collapse_surprise`. The anchor that keeps the most contacts wins (the
    /// newest on ties). `None` if there is no grid region or no anchor works.
    fn reseed(
        &mut self,
        sub: &SubtaskSpec,
        count: usize,
        rs: &ResamplingSpec,
        obs: &Observation,
        surprise: Real,
    ) -> Option<(ParticleBelief, String)> {
        let grid = self.s1_grid.clone()?;
        let EstimatorSpec::Particles {
            no_contact,
            vertex_normals,
            stop_sigma,
            ..
        } = sub.estimator
        else {
            return None;
        };
        let model = self
            .contact_model
            .with_vertex_normals(vertex_normals)
            .with_stop_sigma(stop_sigma)
            .ok()?;
        let nc = match no_contact {
            NoContactSpec::Linear => NoContactModel::Linear,
            NoContactSpec::Exponential(k) => NoContactModel::Exponential {
                area: k * 2.0 * self.spec.tip_radius * self.spec.sigma_p,
            },
        };
        let mut contacts = self.s2_contacts.clone();
        let mut free = self.s2_free.clone();
        match obs.contact {
            Some(c) => contacts.push((obs.travelled, c)),
            None => free.push(obs.travelled),
        }
        let reach =
            2.0 * self.shape.bounding_radius() + self.spec.tip_radius + 3.0 * self.spec.sigma_p;
        let limit = self.spec.consistency.collapse_surprise;
        let s1 = self.s1_sweeps.clone();
        // Score: contacts kept, then their total surprise (lower is better).
        let mut best: Option<(ParticleBelief, Vec<usize>, usize, Real)> = None;
        for a in (0..contacts.len()).rev().take(8) {
            let (asw, ac) = contacts[a];
            let Ok(b) = ParticleBelief::draw_on_contact(
                &grid,
                &ac,
                count,
                model,
                GridPrior::Region,
                false,
                &mut self.rng,
            ) else {
                continue;
            };
            let Ok(mut b) = b.with_no_contact_model(nc) else {
                continue;
            };
            let mut dropped_free = 0;
            for sw in s1.iter().chain(free.iter()) {
                if sw.distance_to_axis(&ac.point()) <= reach && b.update(sw, None).is_err() {
                    dropped_free += 1;
                }
            }
            if b.update(&asw, Some(&ac)).is_err() {
                continue;
            }
            self.resample_quietly(&mut b, count, rs);
            let mut kept = vec![a];
            let mut total = 0.0;
            for j in (0..contacts.len()).rev() {
                if j == a {
                    continue;
                }
                let (sw, c) = contacts[j];
                let lp = log_predictive(&b, &sw, Some(&c), false);
                let (peak, _) = log_peak(&model, Some(&c));
                if peak - lp <= limit && b.update(&sw, Some(&c)).is_ok() {
                    kept.push(j);
                    total += peak - lp;
                    self.resample_quietly(&mut b, count, rs);
                }
            }
            let better = best.as_ref().is_none_or(|(_, k, _, t)| {
                kept.len() > k.len() || (kept.len() == k.len() && total < *t)
            });
            if better {
                best = Some((b, kept, dropped_free, total));
            }
        }
        let (mut b, mut kept, dropped_free, _) = best?;
        kept.sort_unstable();
        let n = contacts.len();
        let anchor = kept.iter().max().copied().unwrap_or(0);
        self.s2_contacts = kept.iter().map(|&j| contacts[j]).collect();
        self.s2_free = free;
        // The importance weights are unequal by construction: equalise them.
        self.resample_quietly(
            &mut b,
            count,
            &ResamplingSpec {
                ess_threshold: 1.0,
                ..*rs
            },
        );
        let msg = format!(
            "no particle explains the observation (surprise {surprise:.1} nats): re-seeded {count} particles from the region on a contact, keeping {} of {n} contacts (newest kept: #{anchor}, counting from 0) and dropping {} free sweep(s)",
            kept.len(),
            dropped_free
        );
        Some((b, msg))
    }

    fn consistency_of(&self, belief: &ParticleBelief) -> Consistency {
        let model = belief.contact_model();
        let r = self.spec.tip_radius;
        let chi = |pose: &Pose2| {
            self.s2_contacts
                .iter()
                .map(|(sw, c)| contact_chi2(&self.shape, &model, pose, c, sw.end(), r))
                .fold((0.0, 0), |(a, n), (q, t)| (a + q, n + t))
        };
        let (c_mean, dof) = chi(&belief.mean());
        let (c_map, _) = chi(&belief.map_estimate());
        let chi2 = c_mean.min(c_map);
        let cs = &self.spec.consistency;
        let threshold = chi2_quantile(cs.level, dof);
        let chi2_consistent = dof == 0 || chi2 <= threshold;
        let p_value = if dof == 0 {
            1.0
        } else {
            1.0 - chi2_cdf(chi2, dof)
        };
        let recent = self
            .fits
            .iter()
            .rev()
            .take(cs.window)
            .filter(|f| f.surprising)
            .count();
        let peak = if dof > 0 && cs.peak_sigmas > 0.0 {
            let mean = belief.mean();
            let cov = belief.covariance();
            let step = [
                (3.0 * cov[(0, 0)].max(0.0).sqrt()).max(self.spec.sigma_p),
                (3.0 * cov[(1, 1)].max(0.0).sqrt()).max(self.spec.sigma_p),
                (3.0 * cov[(2, 2)].max(0.0).sqrt()).max(self.spec.sigma_n()),
            ];
            crate::task::peak::search(
                belief,
                &mean,
                &belief.map_estimate(),
                step,
                &(cov * cs.covariance_inflation),
                self.shape.yaw_period(),
                cs.peak_gain,
                cs.peak_sigmas,
            )
        } else {
            None
        };
        let consistent =
            chi2_consistent && recent <= cs.max_surprising && !peak.is_some_and(|p| p.missed);
        Consistency {
            contacts: self.s2_contacts.len(),
            chi2,
            dof,
            threshold,
            p_value,
            consistent,
            chi2_consistent,
            last_surprise: self.fits.last().map(|f| f.surprise),
            max_surprise: self.fits.iter().map(|f| f.surprise).reduce(Real::max),
            recent_surprising: recent,
            observations: self.fits.len(),
            collapses: self.collapses,
            peak,
        }
    }

    /// The consistency diagnostic (see [`crate::task::consistency`]): the χ² of S2's
    /// contacts at the estimate against its quantile at `consistency.level`, the surprise
    /// of the observations, and the collapses. Before S2 there is nothing to test: zero
    /// contacts and `consistent`.
    pub fn consistency(&self) -> Consistency {
        match &self.stage {
            Stage::Particles { belief, .. } => self.consistency_of(belief),
            _ => Consistency {
                contacts: 0,
                chi2: 0.0,
                dof: 0,
                threshold: 0.0,
                p_value: 1.0,
                consistent: true,
                chi2_consistent: true,
                last_surprise: None,
                max_surprise: None,
                recent_surprising: 0,
                observations: 0,
                collapses: self.collapses,
                peak: None,
            },
        }
    }

    /// How well the belief before each S2 observation predicted it, in order.
    pub fn fits(&self) -> &[ObservationFit] {
        &self.fits
    }

    /// Why the task ended, once it has.
    pub fn finish_reason(&self) -> Option<FinishReason> {
        if self.is_done() {
            self.finish
        } else {
            None
        }
    }

    /// How many events of `kind` happened so far.
    pub fn count_events(&self, kind: EventKind) -> usize {
        self.events.iter().filter(|e| e.kind == kind).count()
    }

    /// The sweep `next_action` planned and no observation has answered yet.
    pub fn pending(&self) -> Option<GuardedSweep> {
        self.pending
    }

    /// Whether a contact is held back for its confirmation sweep (`[reprobe]`): the next
    /// action is that sweep, and the belief has not yet taken the contact.
    pub fn confirming(&self) -> bool {
        self.held.is_some()
    }

    fn hand_off(
        &mut self,
        grid: &GridBelief,
        obs: &Observation,
        contact: &crate::models::Contact,
    ) -> Result<Stage> {
        let next = self.index + 1;
        let sub = self.spec.subtasks[next].clone();
        let EstimatorSpec::Particles {
            count,
            handoff,
            handoff_prior,
            no_contact,
            vertex_normals,
            stop_sigma,
            resampling,
            friction,
            spurious_contact,
            ..
        } = sub.estimator
        else {
            return Err(DdafsError::InvalidArgument {
                name: "task",
                reason: format!("subtasks[{next}].estimator: expected particles after the grid"),
            });
        };
        let model = self
            .contact_model
            .with_vertex_normals(vertex_normals)
            .with_stop_sigma(stop_sigma)?
            .with_friction(
                friction
                    .map(|f| f.build("estimator.friction"))
                    .transpose()?,
            )
            .with_spurious(spurious_contact, self.region.width() * self.region.height())?;
        let nc = match no_contact {
            NoContactSpec::Linear => NoContactModel::Linear,
            NoContactSpec::Exponential(k) => NoContactModel::Exponential {
                area: k * 2.0 * self.spec.tip_radius * self.spec.sigma_p,
            },
        };
        // A pose explaining the contact has its centre within ρ of the contact point, and a
        // sweep touches it only if its axis passes within ρ + r of that centre.
        let reach =
            2.0 * self.shape.bounding_radius() + self.spec.tip_radius + 3.0 * self.spec.sigma_p;
        // With the spurious mixture the hand-off's defensive draws may lie anywhere in the
        // region: every S1 sweep then weighs them.
        let near: Vec<Sweep> = self
            .s1_sweeps
            .iter()
            .filter(|s| spurious_contact > 0.0 || s.distance_to_axis(&contact.point()) <= reach)
            .copied()
            .collect();
        let drawn = match handoff {
            Handoff::Contact => {
                // Drawn on the contact set within the grid's support; S1's sweeps near the
                // contact then weigh the particles with the exact polygon model.
                // The contact is applied as an update rather than in the proposal weights,
                // so that it enters the history that resample-move targets.
                ParticleBelief::draw_on_contact(
                    grid,
                    contact,
                    count,
                    model,
                    match handoff_prior {
                        HandoffPrior::Region => GridPrior::Region,
                        HandoffPrior::Support => GridPrior::Support,
                        HandoffPrior::Posterior => GridPrior::Posterior,
                    },
                    false,
                    &mut self.rng,
                )
                .and_then(|b| b.with_no_contact_model(nc))
                .and_then(|mut b| {
                    for s in &near {
                        b.update(s, None)?;
                    }
                    b.update(&obs.travelled, Some(contact))?;
                    Ok(b)
                })
            }
            Handoff::Grid => Err(DdafsError::NoParticles),
        };
        let mut belief = match drawn {
            Ok(b) => b,
            Err(_) => {
                if handoff == Handoff::Contact {
                    self.event(
                        EventKind::Fallback,
                        "contact hand-off failed; drawing from the grid".into(),
                    );
                }
                let mut b = ParticleBelief::from_grid(grid, count, model, &mut self.rng)?
                    .with_no_contact_model(nc)?;
                b.update(&obs.travelled, Some(contact))?;
                b
            }
        };
        if handoff == Handoff::Grid && resampling.move_steps > 0 {
            // Only S1 sweeps that can touch a pose explaining the contact matter to the
            // moves; the rest would only cost time (and make it grow with the table).
            for s in &near {
                belief.add_evidence(s, None)?;
            }
        }
        let (standoff, depth) = match &sub.policy {
            PolicySpec::OpenLoop { standoff, depth } => {
                (standoff.resolve(&self.shape), depth.resolve(&self.shape))
            }
            PolicySpec::Info(p) => (
                p.standoff.resolve(&self.shape),
                p.depth.resolve(&self.shape),
            ),
            _ => (self.shape.short_side(), 2.0 * self.shape.bounding_radius()),
        };
        let from = self.spec.subtasks[next - 1].name.clone();
        self.s1_grid = Some(grid.clone());
        self.s2_contacts = vec![(obs.travelled, *contact)];
        self.s2_free.clear();
        self.event(
            EventKind::Switch,
            format!(
                "{from} -> {}: first contact at ({:.4}, {:.4}), {count} particles",
                sub.name,
                contact.point().x,
                contact.point().y
            ),
        );
        if handoff == Handoff::Contact {
            // The importance weights are unequal by construction: equalise them now.
            self.maybe_resample(
                &mut belief,
                count,
                &ResamplingSpec {
                    ess_threshold: 1.0,
                    ..resampling
                },
            );
        }
        self.index = next;
        self.sweeps = 0;
        self.contacts = 0;
        self.state = SubtaskState::Running { index: next };
        let policy = match &sub.policy {
            PolicySpec::Info(p) => S2Policy::Info {
                policy: p.build(&self.shape, self.spec.sigma_p)?,
                min_gain: p.min_gain,
            },
            _ => S2Policy::OpenLoop(OpenLoopPolicy::new(standoff, depth)),
        };
        Ok(Stage::Particles {
            belief,
            policy,
            count,
            resampling,
        })
    }

    /// The current estimate: S1's grid mean (no yaw) or S2's particle mean.
    pub fn estimate(&self) -> Estimate {
        match &self.stage {
            Stage::Grid { belief, .. } => grid_estimate(self.index, belief),
            Stage::Particles { belief, .. } => {
                let m = belief.mean();
                Estimate {
                    subtask: self.index,
                    x: m.x,
                    y: m.y,
                    yaw: Some(m.yaw),
                    covariance: belief.covariance() * self.spec.consistency.covariance_inflation,
                }
            }
            Stage::Done => self.last_estimate.unwrap_or(Estimate {
                subtask: self.index,
                x: self.region.center().x,
                y: self.region.center().y,
                yaw: None,
                covariance: Matrix3::zeros(),
            }),
        }
    }

    /// The search region.
    pub fn region(&self) -> Bounds {
        self.region
    }

    /// The random stream's position, for checkpoint fingerprints.
    pub(crate) fn rng_word_pos(&self) -> u128 {
        self.rng.get_word_pos()
    }
}

fn grid_estimate(index: usize, belief: &GridBelief) -> Estimate {
    let m = belief.mean();
    let c = belief.covariance();
    let mut cov = Matrix3::zeros();
    cov[(0, 0)] = c[(0, 0)];
    cov[(0, 1)] = c[(0, 1)];
    cov[(1, 0)] = c[(1, 0)];
    cov[(1, 1)] = c[(1, 1)];
    Estimate {
        subtask: index,
        x: m.x,
        y: m.y,
        yaw: None,
        covariance: cov,
    }
}
