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
use crate::models::{ContactModel, DepthModel, NoContactModel};
use crate::observation::{GuardedSweep, Observation};
use crate::planning::{InfoPolicy, OpenLoopPolicy, RasterPolicy, RewardTerms};
use crate::task::spec::{
    DepthModelSpec, EstimatorSpec, Handoff, MotionSpec, NoContactSpec, PolicySpec, ResamplingSpec,
    SubtaskSpec, TaskSpec, Trigger,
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
    /// What happened.
    pub message: String,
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
pub struct Localizer {
    spec: TaskSpec,
    shape: ConvexPolygon,
    region: Bounds,
    contact_model: ContactModel,
    rng: ChaCha8Rng,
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
}

impl Localizer {
    /// A localizer for `shape` on `table`, reproducible from `seed`.
    ///
    /// The search region is the task's `initial_region`, or the table. Errors: an invalid
    /// task, or one that does not fit the shape (grid spacing not below its short side).
    pub fn new(spec: &TaskSpec, shape: &ConvexPolygon, table: Bounds, seed: u64) -> Result<Self> {
        spec.validate()?;
        spec.validate_for(shape)?;
        let region = match spec.initial_region {
            Some(r) => Bounds::new(r[0], r[1], r[2], r[3])?,
            None => table,
        };
        let contact_model = ContactModel::new(spec.sigma_p, spec.sigma_n())?;
        let mut this = Self {
            spec: spec.clone(),
            shape: shape.clone(),
            region,
            contact_model,
            rng: ChaCha8Rng::seed_from_u64(seed),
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
        };
        this.stage = this.start_grid(&spec.subtasks[0])?;
        this.event(format!("start {}", spec.subtasks[0].name));
        Ok(this)
    }

    fn event(&mut self, message: String) {
        self.events.push(Event {
            sweep: self.observations,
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
        let MotionSpec::Guarded { speed } = self.spec.subtasks[self.index].motion;
        speed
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
                                message: msg,
                            });
                            None
                        }
                        Err(e) => {
                            self.events.push(Event {
                                sweep: self.total_sweeps,
                                message: format!("info policy: {e}"),
                            });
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
                    self.event("S1 raster complete without a contact: object not found".into());
                } else {
                    self.state = SubtaskState::Finished;
                }
                None
            }
        }
    }

    /// Takes the outcome of the last planned sweep and updates the current belief; may end
    /// the subtask and hand its belief to the next.
    ///
    /// Errors: the task has ended; an observation whose radius differs from the tip's; an
    /// observation with which every particle or node would vanish. On error nothing changes.
    pub fn observe(&mut self, obs: &Observation) -> Result<()> {
        if self.is_done() {
            return Err(DdafsError::InvalidArgument {
                name: "observation",
                reason: "the task has ended".into(),
            });
        }
        let sub = self.spec.subtasks[self.index].clone();
        let last = self.index + 1 == self.spec.subtasks.len();
        self.observations += 1;
        // Where the tip is now, for the next sweep's motion cost.
        let tip = if obs.blocked {
            obs.travelled.start()
        } else {
            obs.travelled.end()
        };
        let stage = std::mem::replace(&mut self.stage, Stage::Done);
        let result = self.observe_in(stage, &sub, last, obs);
        match result {
            Ok(stage) => {
                self.stage = stage;
                self.tip = Some(tip);
                Ok(())
            }
            Err((stage, e)) => {
                self.stage = stage;
                self.observations -= 1;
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
                    self.event("S1 sweep blocked at its start".into());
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
                        self.last_estimate = Some(grid_estimate(self.index, &belief));
                        self.event("S1 ruled out the whole region: object not found".into());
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
                        "no grid node explains the contact (the grid is coarser than the bounding circle); handing off on the contact alone"
                            .into(),
                    );
                }
                policy.advance();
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
                    self.event(format!("S2 sweep {what} blocked: backing off"));
                    return Ok(Stage::Particles {
                        belief,
                        policy,
                        count,
                        resampling,
                    });
                }
                if let Err(e) = belief.update(&obs.travelled, obs.contact.as_ref()) {
                    return Err((
                        Stage::Particles {
                            belief,
                            policy,
                            count,
                            resampling,
                        },
                        e,
                    ));
                }
                policy.advance();
                self.pending = None;
                self.sweeps += 1;
                self.total_sweeps += 1;
                if obs.contact.is_some() {
                    self.contacts += 1;
                }
                self.maybe_resample(&mut belief, count, &resampling);
                let stop = &sub.stop;
                let k = stop.sigmas;
                let converged = (stop.max_linear.is_some() || stop.max_angular.is_some())
                    && self.contacts >= stop.min_contacts
                    && belief.is_converged(
                        stop.max_linear.unwrap_or(Real::INFINITY) / k,
                        stop.max_angular.unwrap_or(Real::INFINITY) / k,
                    );
                let out_of_contacts = stop.max_contacts.is_some_and(|m| self.contacts >= m);
                let out_of_sweeps = stop.max_sweeps.is_some_and(|m| self.sweeps >= m);
                if converged || out_of_contacts || out_of_sweeps {
                    self.state = SubtaskState::Finished;
                    let why = if converged {
                        "converged"
                    } else if out_of_contacts {
                        "contact budget spent"
                    } else {
                        "sweep budget spent"
                    };
                    self.event(format!("{} finished: {why}", sub.name));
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
        if rs.ess_threshold <= 0.0 {
            return;
        }
        if belief.effective_sample_size() < rs.ess_threshold * count as Real {
            let cfg = ResampleConfig {
                jitter_scale: rs.jitter_scale,
                max_std_noise_scale: Some(rs.max_std_noise_scale),
                move_steps: rs.move_steps,
                particles: Some(count),
                ..ResampleConfig::default()
            };
            // The configuration was validated with the task.
            if belief.resample_with(&cfg, &mut self.rng).is_ok() {
                self.event(format!("resampled to {count} particles"));
            }
        }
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
                    GridPrior::Region,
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
                    self.event("contact hand-off failed; drawing from the grid".into());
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
        self.event(format!(
            "{from} -> {}: first contact at ({:.4}, {:.4}), {count} particles",
            sub.name,
            contact.point().x,
            contact.point().y
        ));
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
                    covariance: belief.covariance(),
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
