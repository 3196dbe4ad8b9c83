//! The table's subtasks (the human subjects' first steps, paper Section III, Table II):
//! the table's pose in the robot frame from touches of its sides (`table-edges`), then the
//! top's height and tilt from vertical probes (`support-plane`), each a
//! [`GaussianBelief`] with its own policy and stop rule; or both in one joint `table`
//! subtask. [`TableChain`] runs them in the
//! task's order; [`Localizer3`](crate::task::Localizer3) runs it before the object's
//! subtasks and then places them in the table frame it estimated.
//!
//! Each subtask starts from the posterior the earlier ones left over its model's
//! parameters (the table's pose, or its top), the `[table]` prior or the subtask's `prior`
//! before any, and hands its posterior on. A subtask whose target DOFs already meet its stop
//! rule's bounds when it would start is skipped (a `skipped` event).
//!
//! A policy with `choice = "info"` ([`TableChoice::Info`]) picks each touch by the greedy
//! reward of Eq. 1 (Eq. 3, a horizon of one): among candidate touches (points along each
//! side listed, or the nodes of a grid over the top), the one whose expected information
//! gain on the subtask's target DOFs, `I` of Eq. 2, is best against its motion cost `C_m`.
//! For the linear(ized)-Gaussian belief the gain is exact
//! ([`GaussianBelief::information_gain`]): `½ ln det Σ_TT − ½ ln det Σ'_TT` over the target
//! block, `½ ln(1 + hᵀΣh/σ²)` when the targets are all of the model's parameters. `C_m` is
//! the time of the path from where the tip stopped last to the sweep's start plus the sweep,
//! at the subtask's motion speed; `C_c` (one Gauss–Newton solve over the few measurements,
//! the same for every candidate) ranks nothing and is left at 0. Both are normalised by the
//! costliest candidate ([`score`]), as in the other information-driven policies.
//!
//! In `edge-touches` and `top-probes` subtasks the kinds stay apart: a `table-edges` belief
//! holds the table's pose and a `support-plane` one its top, and a touch of a side says
//! nothing of the top's height and tilt (nor a probe of the top of the table's pose), so the
//! other kind's gain on a subtask's targets would be zero. A joint `table` subtask (policy
//! `table-touches`) holds all six in one belief: its candidates are the sides' touches and
//! the top's probes side by side, each scored by Eq. 1 with the exact gain on its target
//! DOFs and the motion cost at its kind's speed (the sides' guarded `motion`, the probes'
//! `probe_speed`), "decisions about different forms of sensing". A probe's measurement is
//! its robot-frame point ([`PlacedTopProbe`]), so its Jacobian carries the pose through
//! where it lands on the tilted top. When it ends, its pose block and top block are handed
//! on as the separate subtasks' posteriors are (docs/chains.md).

use nalgebra::{DMatrix, Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

use super::localizer::{Event, EventKind};
use super::spatial::{GuardedSweep3, Observation3};
use super::spec::{
    Dof, EstimatorSpec, GeometricModel, PolicySpec, SubtaskSpec, TableChoice, TableEdge, TaskSpec,
    TABLE_INFO_TOP_GRID, TABLE_INFO_TOUCHES_PER_SIDE,
};
use crate::belief::GaussianBelief;
use crate::error::{DdafsError, Result};
use crate::geometry::{Bounds, Sweep3};
use crate::math::Real;
use crate::models::table::{
    edge_outward, top_slopes, EdgeTouch, PlacedTopProbe, TableMeasurement, TopProbe,
};
use crate::models::ScalarMeasurement;
use crate::planning::reward::{score, RewardTerms};

/// Normalised leave-one-out residual beyond which a probe of the top is taken for a touch
/// of something on it (the object) and dropped.
pub const TOP_OUTLIER_SIGMAS: Real = 5.0;

/// The table's pose in the robot frame and the top's height and tilt, as the table's
/// subtasks estimated them: means and covariances.
#[derive(Clone, Debug, PartialEq)]
pub struct TableEstimate {
    /// (`table_x`, `table_y`, `table_yaw`).
    pub pose: [Real; 3],
    /// Their covariance.
    pub pose_cov: [[Real; 3]; 3],
    /// The top (`z` at the table's centre, `roll`, `pitch`, table frame), if a
    /// support-plane subtask ran.
    pub top: Option<[Real; 3]>,
    /// Its covariance.
    pub top_cov: Option<[[Real; 3]; 3]>,
}

impl TableEstimate {
    /// The table frame in the robot frame.
    pub fn frame(&self) -> Isometry3<Real> {
        planar_isometry(self.pose)
    }
}

/// The isometry of a planar pose (x, y, yaw).
pub fn planar_isometry(p: [Real; 3]) -> Isometry3<Real> {
    Isometry3::from_parts(
        Translation3::new(p[0], p[1], 0.0),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), p[2]),
    )
}

/// The 3 × 3 block of `m` from row and column `k`.
fn block3(m: &DMatrix<Real>, k: usize) -> [[Real; 3]; 3] {
    let mut a = [[0.0; 3]; 3];
    for (i, row) in a.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = m[(k + i, k + j)];
        }
    }
    a
}

/// The table's pose DOFs, in the order of the beliefs over it.
const POSE_DOFS: [Dof; 3] = [Dof::TableX, Dof::TableY, Dof::TableYaw];

/// The top's DOFs, in the order of the beliefs over it.
const TOP_DOFS: [Dof; 3] = [Dof::Z, Dof::Roll, Dof::Pitch];

fn to_array3(m: &DMatrix<Real>) -> [[Real; 3]; 3] {
    let mut a = [[0.0; 3]; 3];
    for (i, row) in a.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = m[(i, j)];
        }
    }
    a
}

/// The length of the `top-probes` pattern (corners, middles of the sides, centre): the
/// most probes a `support-plane` subtask sweeps, whatever its choice.
const TOP_PATTERN_LEN: usize = 9;

/// The probability that a table sweep ends in a contact, as the information-driven choice
/// reports it: the Gaussian mass of the ±3σ band the sweep spans (plus its standoff).
const BAND_MASS: Real = 0.9973;

/// What a planned sweep of a table subtask aims at.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TableAim {
    /// A side, at table-frame position `along` on it.
    Edge {
        /// The side.
        edge: TableEdge,
        /// The table-frame coordinate along the side (x for `y-min`, `y-max`; y for the
        /// others), metres.
        along: Real,
    },
    /// The top, at table-frame `(x, y)`.
    Top {
        /// Table-frame x, metres.
        x: Real,
        /// Table-frame y, metres.
        y: Real,
    },
}

/// The information-driven choice of a table subtask's sweep (`choice = "info"`; Eq. 1–3),
/// as [`TableChain::last_choice`] reports it.
#[derive(Clone, Debug, PartialEq)]
pub struct TableInfoChoice {
    index: usize,
    scored: Vec<(TableAim, RewardTerms)>,
}

impl TableInfoChoice {
    /// The chosen candidate's index in [`scored`](Self::scored).
    pub fn index(&self) -> usize {
        self.index
    }

    /// Every candidate, in order, with its terms of Eq. 1 (`information` in nats on the
    /// subtask's target DOFs, `motion_raw` in seconds, `computation` 0); a candidate whose
    /// sweep touched nothing, was blocked at its start or landed on something on the table
    /// has a reward of −∞.
    pub fn scored(&self) -> &[(TableAim, RewardTerms)] {
        &self.scored
    }

    /// The chosen candidate and its terms.
    pub fn chosen(&self) -> (TableAim, RewardTerms) {
        // Built by `TableChain::choose` with `index` in range.
        self.scored[self.index]
    }
}

/// The running subtask.
#[derive(Clone, Debug)]
struct Running {
    index: usize,
    belief: GaussianBelief<TableMeasurement>,
    /// The pattern's touches in order, or the information-driven choice's candidates.
    aims: Vec<TableAim>,
    choice: TableChoice,
    /// The candidates whose sweep gave nothing (info only).
    spent: Vec<bool>,
    /// The candidate behind each of the belief's measurements.
    taken: Vec<usize>,
    next: usize,
    sweeps: usize,
    contacts: usize,
}

/// Runs a task's table subtasks in order.
#[derive(Clone, Debug)]
pub struct TableChain {
    subtasks: Vec<SubtaskSpec>,
    table: Bounds,
    tip_radius: Real,
    sigma_p: Real,
    pose: GaussianBelief<TableMeasurement>,
    top: Option<GaussianBelief<TableMeasurement>>,
    running: Option<Running>,
    started: usize,
    /// The pending sweep, its aim and the aim's index in the running subtask's.
    pending: Option<(GuardedSweep3, TableAim, usize)>,
    events: Vec<Event>,
    observations: usize,
    /// Where the tip stopped after the last observation (robot frame).
    tip: Option<Point3<Real>>,
    /// The last information-driven choice.
    last_choice: Option<TableInfoChoice>,
    /// The subtask that took the last observation.
    last_observed: Option<usize>,
}

impl TableChain {
    /// The chain of `spec`'s table subtasks (its first [`TaskSpec::table_count`]) over
    /// `table` (the table's outline in its own frame); `None` if it has none. Errors: an
    /// invalid task.
    pub fn new(spec: &TaskSpec, table: Bounds) -> Result<Option<Self>> {
        let n = spec.table_count();
        if n == 0 {
            return Ok(None);
        }
        spec.validate()?;
        let ranges = spec.table.map(|t| t.ranges()).unwrap_or([(0.0, 0.0); 3]);
        let pose = GaussianBelief::from_ranges(
            vec![Dof::TableX, Dof::TableY, Dof::TableYaw],
            &ranges,
            50,
        )?;
        let mut chain = Self {
            subtasks: spec.subtasks[..n].to_vec(),
            table,
            tip_radius: spec.tip_radius,
            sigma_p: spec.sigma_p,
            pose,
            top: None,
            running: None,
            started: 0,
            pending: None,
            events: Vec::new(),
            observations: 0,
            tip: None,
            last_choice: None,
            last_observed: None,
        };
        chain.start_next()?;
        Ok(Some(chain))
    }

    fn event(&mut self, kind: EventKind, message: String) {
        self.events.push(Event {
            sweep: self.observations,
            kind,
            message,
        });
    }

    /// Whether every table subtask has ended.
    pub fn is_done(&self) -> bool {
        self.running.is_none()
    }

    /// The index of the running subtask (the number of table subtasks once done).
    pub fn index(&self) -> usize {
        self.running
            .as_ref()
            .map_or(self.subtasks.len(), |r| r.index)
    }

    /// The chain's events.
    pub fn events(&self) -> &[Event] {
        &self.events
    }

    /// The sweep planned and not yet observed, robot frame.
    pub fn pending(&self) -> Option<GuardedSweep3> {
        self.pending.map(|(a, _, _)| a)
    }

    /// The last choice of a subtask whose policy has `choice = "info"` (the pending
    /// sweep's while one is pending), with every candidate's terms of Eq. 1; `None` before
    /// any.
    pub fn last_choice(&self) -> Option<&TableInfoChoice> {
        self.last_choice.as_ref()
    }

    /// The sweeps observed.
    pub fn observations(&self) -> usize {
        self.observations
    }

    /// The index of the subtask that took the last observation (`None` before the first).
    /// Its belief is now the [`estimate`](Self::estimate)'s over its model: the one it
    /// still updates, or the posterior it handed on if that observation ended it.
    pub fn last_observed(&self) -> Option<usize> {
        self.last_observed
    }

    /// The current estimate: the running subtask's belief over its model, the others' as
    /// they were handed on.
    pub fn estimate(&self) -> TableEstimate {
        let (mut pose, mut top) = (&self.pose, self.top.as_ref());
        if let Some(r) = &self.running {
            match self.subtasks[r.index].model {
                GeometricModel::TableEdges => pose = &r.belief,
                GeometricModel::Table => {
                    // The joint belief's pose block and top block.
                    let (m, c) = (r.belief.mean(), r.belief.covariance());
                    return TableEstimate {
                        pose: [m[0], m[1], m[2]],
                        pose_cov: block3(c, 0),
                        top: Some([m[3], m[4], m[5]]),
                        top_cov: Some(block3(c, 3)),
                    };
                }
                _ => top = Some(&r.belief),
            }
        }
        let m = pose.mean();
        TableEstimate {
            pose: [m[0], m[1], m[2]],
            pose_cov: to_array3(pose.covariance()),
            top: top.map(|t| [t.mean()[0], t.mean()[1], t.mean()[2]]),
            top_cov: top.map(|t| to_array3(t.covariance())),
        }
    }

    /// The top's belief a subtask starts from: the one handed on, or `sub`'s `prior`.
    fn top_belief(
        &self,
        sub: &SubtaskSpec,
        iterations: usize,
    ) -> Result<GaussianBelief<TableMeasurement>> {
        match &self.top {
            Some(t) => {
                let mut b = t.clone();
                b.set_iterations(iterations)?;
                Ok(b)
            }
            None => {
                let r = sub
                    .prior
                    .ok_or_else(|| DdafsError::InvalidArgument {
                        name: "task",
                        reason: format!(
                            "{}: the top's prior range (prior) is needed and absent",
                            sub.name
                        ),
                    })?
                    .ranges();
                GaussianBelief::from_ranges(TOP_DOFS.to_vec(), &r, iterations)
            }
        }
    }

    /// The belief a subtask of `model` starts from.
    fn belief_for(&self, sub: &SubtaskSpec) -> Result<GaussianBelief<TableMeasurement>> {
        let EstimatorSpec::LinearGaussian { iterations, .. } = sub.estimator else {
            unreachable!("validated: a table subtask is linear-gaussian")
        };
        if sub.model == GeometricModel::Table {
            // One Gaussian over the pose and the top, independent before their touches.
            let top = self.top_belief(sub, iterations)?;
            let mean: Vec<Real> = self.pose.mean().iter().chain(top.mean()).copied().collect();
            let mut cov = DMatrix::zeros(6, 6);
            cov.view_mut((0, 0), (3, 3))
                .copy_from(self.pose.covariance());
            cov.view_mut((3, 3), (3, 3)).copy_from(top.covariance());
            let dofs = POSE_DOFS.iter().chain(&TOP_DOFS).copied().collect();
            return GaussianBelief::new(dofs, mean, cov, iterations);
        }
        match sub.model {
            GeometricModel::TableEdges => {
                let mut b = self.pose.clone();
                b.set_iterations(iterations)?;
                Ok(b)
            }
            _ => self.top_belief(sub, iterations),
        }
    }

    /// Whether `belief` meets the uncertainty bounds of `sub`'s stop rule on its targets.
    fn bounds_met(sub: &SubtaskSpec, belief: &GaussianBelief<TableMeasurement>) -> bool {
        sub.target_dofs.iter().all(|d| {
            let bound = if d.is_angular() {
                sub.stop.max_angular
            } else {
                sub.stop.max_linear
            };
            match (bound, belief.std_of(*d)) {
                (Some(b), Some(s)) => sub.stop.sigmas * s <= b,
                (None, _) => true,
                (_, None) => false,
            }
        })
    }

    /// Starts the next subtask, skipping those whose bounds already hold.
    fn start_next(&mut self) -> Result<()> {
        while self.started < self.subtasks.len() {
            let i = self.started;
            self.started += 1;
            let sub = self.subtasks[i].clone();
            let belief = self.belief_for(&sub)?;
            if Self::bounds_met(&sub, &belief) {
                self.event(
                    EventKind::Skipped,
                    format!(
                        "{}: its target DOFs {:?} already meet its stop rule",
                        sub.name, sub.target_dofs
                    ),
                );
                continue;
            }
            let choice = sub.policy.table_choice(&format!("subtasks[{i}].policy"))?;
            let aims = self.aims(&sub, choice);
            let message = match choice {
                TableChoice::Pattern => {
                    format!("start {} ({} planned touches)", sub.name, aims.len())
                }
                TableChoice::Info => format!(
                    "start {} ({} planned touches, each chosen by Eq. 1 among {} candidates)",
                    sub.name,
                    planned_touches(&sub),
                    aims.len()
                ),
            };
            self.event(EventKind::Start, message);
            self.running = Some(Running {
                index: i,
                belief,
                spent: vec![false; aims.len()],
                aims,
                choice,
                taken: Vec::new(),
                next: 0,
                sweeps: 0,
                contacts: 0,
            });
            return Ok(());
        }
        self.running = None;
        Ok(())
    }

    /// The touches `sub`'s policy plans, in order (the pattern), or its candidates (info).
    fn aims(&self, sub: &SubtaskSpec, choice: TableChoice) -> Vec<TableAim> {
        let t = &self.table;
        match (&sub.policy, choice) {
            (PolicySpec::EdgeTouches { edges, margin, .. }, TableChoice::Info) => {
                self.side_candidates(edges, *margin)
            }
            (PolicySpec::TopProbes { margin, .. }, TableChoice::Info) => {
                self.top_candidates(*margin)
            }
            // Both kinds side by side: the sides' candidates, then the top's.
            (
                PolicySpec::TableTouches {
                    edges,
                    margin,
                    top_margin,
                    ..
                },
                _,
            ) => {
                let mut v = self.side_candidates(edges, *margin);
                v.extend(self.top_candidates(top_margin.unwrap_or(*margin)));
                v
            }
            (
                PolicySpec::EdgeTouches {
                    edges,
                    touches,
                    margin,
                    ..
                },
                _,
            ) => {
                let mut v = Vec::new();
                for e in edges {
                    let (lo, hi) = if e.along_x() {
                        (t.x_min(), t.x_max())
                    } else {
                        (t.y_min(), t.y_max())
                    };
                    let (a, b) = (
                        lo + margin.min(0.5 * (hi - lo)),
                        hi - margin.min(0.5 * (hi - lo)),
                    );
                    for k in 0..*touches {
                        let along = if *touches == 1 {
                            0.5 * (a + b)
                        } else {
                            a + (b - a) * k as Real / (*touches - 1) as Real
                        };
                        v.push(TableAim::Edge { edge: *e, along });
                    }
                }
                v
            }
            (PolicySpec::TopProbes { probes, margin, .. }, _) => {
                let m = margin.min(0.5 * t.width()).min(0.5 * t.height());
                let (x0, x1, y0, y1) = (t.x_min() + m, t.x_max() - m, t.y_min() + m, t.y_max() - m);
                let (xm, ym) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
                let pattern = [
                    (x0, y0),
                    (x1, y0),
                    (x1, y1),
                    (x0, y1),
                    (xm, y0),
                    (x1, ym),
                    (xm, y1),
                    (x0, ym),
                    (xm, ym),
                ];
                // The planned probes first, then the rest of the pattern for those dropped.
                let _ = probes;
                pattern
                    .iter()
                    .map(|&(x, y)| TableAim::Top { x, y })
                    .collect()
            }
            _ => Vec::new(),
        }
    }

    /// The information-driven choice's candidates along `edges`:
    /// [`TABLE_INFO_TOUCHES_PER_SIDE`] per side, evenly from `margin` to `margin` in from
    /// its ends.
    fn side_candidates(&self, edges: &[TableEdge], margin: Real) -> Vec<TableAim> {
        let mut v = Vec::new();
        for e in edges {
            let (a, b) = self.side_span(*e, margin);
            let n = TABLE_INFO_TOUCHES_PER_SIDE;
            for k in 0..n {
                let f = k as Real / (n - 1) as Real;
                let along = a * (1.0 - f) + b * f;
                v.push(TableAim::Edge { edge: *e, along });
            }
        }
        v
    }

    /// The information-driven choice's candidates on the top: the nodes of a
    /// [`TABLE_INFO_TOP_GRID`]² grid, `margin` in from the table's sides, row by row.
    fn top_candidates(&self, margin: Real) -> Vec<TableAim> {
        let t = &self.table;
        let m = margin.min(0.5 * t.width()).min(0.5 * t.height());
        let (x0, x1, y0, y1) = (t.x_min() + m, t.x_max() - m, t.y_min() + m, t.y_max() - m);
        let n = TABLE_INFO_TOP_GRID;
        let f = |k: usize| k as Real / (n - 1) as Real;
        (0..n)
            .flat_map(|j| {
                (0..n).map(move |i| TableAim::Top {
                    x: x0 * (1.0 - f(i)) + x1 * f(i),
                    y: y0 * (1.0 - f(j)) + y1 * f(j),
                })
            })
            .collect()
    }

    /// Whether the running subtask is a joint `table` one (its belief over the pose and
    /// the top).
    fn running_joint(&self) -> bool {
        self.running
            .as_ref()
            .is_some_and(|r| self.subtasks[r.index].model == GeometricModel::Table)
    }

    /// The speed a touch of `aim` sweeps at: a joint subtask's probes at its policy's
    /// `probe_speed`, anything else at the subtask's motion's.
    fn speed_of(sub: &SubtaskSpec, aim: TableAim) -> Real {
        match (aim, &sub.policy) {
            (TableAim::Top { .. }, PolicySpec::TableTouches { probe_speed, .. }) => *probe_speed,
            _ => sub.motion.speed(),
        }
    }

    /// The span of side `edge` that touches may aim at, `margin` in from its ends (its
    /// middle if it is shorter than twice that), table frame.
    fn side_span(&self, edge: TableEdge, margin: Real) -> (Real, Real) {
        let t = &self.table;
        let (lo, hi) = if edge.along_x() {
            (t.x_min(), t.x_max())
        } else {
            (t.y_min(), t.y_max())
        };
        let m = margin.min(0.5 * (hi - lo));
        (lo + m, hi - m)
    }

    /// The measurement a touch of `aim` would give if the table stood where the running
    /// belief's mean says (its value is immaterial to the gain: only its Jacobian and noise
    /// enter), taken as [`observe`](Self::observe) takes it: the stop position with
    /// `stop_sigma`, else the sensed point with σ_P.
    fn expected_measurement(
        &self,
        aim: TableAim,
        stop_sigma: Option<Real>,
    ) -> Result<TableMeasurement> {
        let r = self.tip_radius;
        let (offset, sigma) = match stop_sigma {
            Some(s) => (r, s),
            None => (0.0, self.sigma_p),
        };
        let c = self.table.center();
        match aim {
            TableAim::Edge { edge, along } => {
                let t = &self.table;
                let (coord, p) = match edge {
                    TableEdge::XMin => (t.x_min(), [t.x_min(), along]),
                    TableEdge::XMax => (t.x_max(), [t.x_max(), along]),
                    TableEdge::YMin => (t.y_min(), [along, t.y_min()]),
                    TableEdge::YMax => (t.y_max(), [along, t.y_max()]),
                };
                let n = edge_outward(edge);
                let q = self.estimate().frame()
                    * Point3::new(p[0] + n[0] * offset, p[1] + n[1] * offset, 0.0);
                Ok(TableMeasurement::Edge(EdgeTouch::new(
                    [q.x, q.y],
                    edge,
                    coord,
                    offset,
                    sigma,
                )?))
            }
            TableAim::Top { x, y } if self.running_joint() => {
                // Where the probe lands in the robot frame under the estimate; the joint
                // belief places it on the top through the pose.
                let q = self.estimate().frame() * Point3::new(x, y, 0.0);
                Ok(TableMeasurement::PlacedTop(PlacedTopProbe::new(
                    [q.x, q.y, 0.0],
                    [c.x, c.y],
                    offset,
                    sigma,
                )?))
            }
            TableAim::Top { x, y } => Ok(TableMeasurement::Top(TopProbe::new(
                [x, y, 0.0],
                [c.x, c.y],
                offset,
                sigma,
            )?)),
        }
    }

    /// The information-driven choice (Eq. 1–3) of the running subtask's next touch among
    /// its candidates not spent; `None` if every one is.
    fn choose(&self, sub: &SubtaskSpec) -> Result<Option<TableInfoChoice>> {
        let Some(run) = &self.running else {
            return Ok(None);
        };
        let EstimatorSpec::LinearGaussian { stop_sigma, .. } = sub.estimator else {
            return Err(DdafsError::InvalidArgument {
                name: "task",
                reason: format!("{}: a table subtask is linear-gaussian", sub.name),
            });
        };
        let mut terms = Vec::with_capacity(run.aims.len());
        for &aim in &run.aims {
            let speed = Self::speed_of(sub, aim);
            let sweep = self.plan(sub, aim)?;
            let m = self.expected_measurement(aim, stop_sigma)?;
            let gain = run.belief.information_gain(&m, &sub.target_dofs)?;
            let path = self.tip.map_or(0.0, |t| (sweep.start() - t).norm()) + sweep.length();
            terms.push(RewardTerms {
                information: gain,
                motion: 0.0,
                computation: 0.0,
                motion_raw: path / speed,
                computation_s: 0.0,
                p_blocked: 0.0,
                p_contact: BAND_MASS,
                reward: 0.0,
            });
        }
        let keep: Vec<usize> = (0..terms.len()).filter(|&k| !run.spent[k]).collect();
        let mut kept: Vec<RewardTerms> = keep.iter().map(|&k| terms[k]).collect();
        let Some(best) = score(&mut kept, &sub.policy.table_weights()) else {
            return Ok(None);
        };
        for t in terms.iter_mut() {
            t.reward = Real::NEG_INFINITY;
        }
        for (j, &k) in keep.iter().enumerate() {
            terms[k] = kept[j];
        }
        Ok(Some(TableInfoChoice {
            index: keep[best],
            scored: run.aims.iter().copied().zip(terms).collect(),
        }))
    }

    /// The top's height at table-frame `(x, y)` under the current estimate (0 before any
    /// support-plane subtask), and its standard deviation.
    fn top_height(&self, x: Real, y: Real) -> (Real, Real) {
        if let Some(r) = self.running.as_ref().filter(|_| self.running_joint()) {
            // The joint belief: the probe placed through the pose's estimate, its spread
            // the top's and the pose's together.
            let c = self.table.center();
            let q = self.estimate().frame() * Point3::new(x, y, 0.0);
            let m = TableMeasurement::PlacedTop(PlacedTopProbe {
                x: q.x,
                y: q.y,
                z: 0.0,
                centre: [c.x, c.y],
                offset: 0.0,
                sigma: 1.0,
            });
            return (m.predict(r.belief.mean()), r.belief.predictive_std(&m));
        }
        let top = match &self.running {
            Some(r) if self.subtasks[r.index].model == GeometricModel::SupportPlane => {
                Some(&r.belief)
            }
            _ => self.top.as_ref(),
        };
        match top {
            None => (0.0, 0.0),
            Some(b) => {
                let c = self.table.center();
                let m = TableMeasurement::Top(TopProbe {
                    x,
                    y,
                    z: 0.0,
                    centre: [c.x, c.y],
                    offset: 0.0,
                    sigma: 1.0,
                });
                (m.predict(b.mean()), b.predictive_std(&m))
            }
        }
    }

    /// The next sweep (robot frame), or `None` once every table subtask has ended.
    /// Calling it twice without an observation returns the same sweep.
    pub fn next_action(&mut self) -> Result<Option<GuardedSweep3>> {
        if let Some((a, _, _)) = self.pending {
            return Ok(Some(a));
        }
        loop {
            let Some(run) = &self.running else {
                return Ok(None);
            };
            let sub = self.subtasks[run.index].clone();
            let exhausted = match (&sub.policy, run.choice) {
                // As many sweeps as the pattern would make, or every candidate spent.
                (PolicySpec::TopProbes { .. }, TableChoice::Info) => {
                    run.sweeps >= TOP_PATTERN_LEN || run.spent.iter().all(|s| *s)
                }
                // The sides' cap and the top's together.
                (PolicySpec::TableTouches { touches, .. }, _) => {
                    run.sweeps >= 2 * touches + TOP_PATTERN_LEN || run.spent.iter().all(|s| *s)
                }
                (_, TableChoice::Info) => {
                    run.sweeps >= 2 * planned_touches(&sub) || run.spent.iter().all(|s| *s)
                }
                (PolicySpec::TopProbes { .. }, _) => run.next >= run.aims.len(),
                // The sides' touches run twice at most.
                _ => run.next >= 2 * run.aims.len(),
            };
            let budget = sub.stop.max_sweeps.is_some_and(|m| run.sweeps >= m);
            if exhausted || budget || run.aims.is_empty() {
                let why = if budget {
                    "its sweep budget is spent"
                } else {
                    "its touches are spent"
                };
                self.event(
                    EventKind::BudgetSpent,
                    format!("{}: {why} before its stop rule was met", sub.name),
                );
                self.finish_running()?;
                continue;
            }
            let picked = match run.choice {
                TableChoice::Pattern => {
                    let k = run.next % run.aims.len();
                    Some((k, run.aims[k], None))
                }
                TableChoice::Info => self.choose(&sub)?.map(|c| (c.index, c.chosen().0, Some(c))),
            };
            let Some((k, aim, choice)) = picked else {
                self.event(
                    EventKind::BudgetSpent,
                    format!(
                        "{}: its touches are spent before its stop rule was met",
                        sub.name
                    ),
                );
                self.finish_running()?;
                continue;
            };
            if choice.is_some() {
                self.last_choice = choice;
            }
            let sweep = self.plan(&sub, aim)?;
            let action = GuardedSweep3 {
                sweep,
                speed: Self::speed_of(&sub, aim),
            };
            self.pending = Some((action, aim, k));
            return Ok(Some(action));
        }
    }

    /// The sweep for `aim` under the current estimate, robot frame.
    fn plan(&self, sub: &SubtaskSpec, aim: TableAim) -> Result<Sweep3> {
        let r = self.tip_radius;
        let est = self.estimate();
        let frame = est.frame();
        match (aim, &sub.policy) {
            (
                TableAim::Edge { edge, along },
                PolicySpec::EdgeTouches {
                    standoff,
                    below_top,
                    ..
                }
                | PolicySpec::TableTouches {
                    standoff,
                    below_top,
                    ..
                },
            ) => {
                let t = &self.table;
                let (coord, p) = match edge {
                    TableEdge::XMin => (t.x_min(), [t.x_min(), along]),
                    TableEdge::XMax => (t.x_max(), [t.x_max(), along]),
                    TableEdge::YMin => (t.y_min(), [along, t.y_min()]),
                    TableEdge::YMax => (t.y_max(), [along, t.y_max()]),
                };
                let n = edge_outward(edge);
                // The side's spread at the aim point, across it.
                let world = frame * Point3::new(p[0], p[1], 0.0);
                let m = TableMeasurement::Edge(EdgeTouch {
                    x: world.x,
                    y: world.y,
                    edge,
                    coordinate: coord,
                    offset: 0.0,
                    sigma: 1.0,
                });
                let running = &self.running.as_ref().expect("running").belief;
                let spread = 3.0 * running.predictive_std(&m);
                let (h, _) = self.top_height(p[0], p[1]);
                let z = h - below_top;
                let out = r + standoff + spread;
                let inside = standoff + spread;
                let start = Point3::new(p[0] + n[0] * out, p[1] + n[1] * out, z);
                let end = Point3::new(p[0] - n[0] * inside, p[1] - n[1] * inside, z);
                Sweep3::new(frame * start, frame * end, r)
            }
            (
                TableAim::Top { x, y },
                PolicySpec::TopProbes { standoff, .. } | PolicySpec::TableTouches { standoff, .. },
            ) => {
                let (h, s) = self.top_height(x, y);
                // Before any estimate of the top, its spread is the prior's.
                let b = &self.running.as_ref().expect("running").belief;
                let c = self.table.center();
                let m = TableMeasurement::Top(TopProbe {
                    x,
                    y,
                    z: 0.0,
                    centre: [c.x, c.y],
                    offset: 0.0,
                    sigma: 1.0,
                });
                // (A joint belief's is always its own: the fallback reads the top's model.)
                let (h, s) = if s > 0.0 || self.running_joint() {
                    (h, s)
                } else {
                    (m.predict(b.mean()), b.predictive_std(&m))
                };
                let band = 3.0 * s + standoff;
                let start = Point3::new(x, y, h + r + band);
                let end = Point3::new(x, y, h + r - band);
                Sweep3::new(frame * start, frame * end, r)
            }
            _ => Err(DdafsError::InvalidArgument {
                name: "task",
                reason: format!("{}: its policy does not plan table touches", sub.name),
            }),
        }
    }

    /// Takes the outcome of the pending sweep (robot frame). A touch becomes a measurement
    /// of the running subtask's belief; a sweep without one, or blocked at its start, is
    /// counted and logged, and the next touch is planned. Errors (nothing changes): no
    /// sweep pending, or a sweep that is not the pending one.
    pub fn observe(&mut self, obs: &Observation3) -> Result<()> {
        let Some((action, aim, aim_index)) = self.pending else {
            return Err(DdafsError::InvalidArgument {
                name: "observation",
                reason: "no table sweep is pending: call next_action first".into(),
            });
        };
        if (obs.travelled.start() - action.sweep.start()).norm() > 1e-6 {
            return Err(DdafsError::InvalidArgument {
                name: "observation",
                reason: format!(
                    "the sweep starts at {:?}, not at the pending sweep's start {:?}",
                    obs.travelled.start(),
                    action.sweep.start()
                ),
            });
        }
        let index = self.running.as_ref().expect("a sweep is pending").index;
        let sub = self.subtasks[index].clone();
        let EstimatorSpec::LinearGaussian { stop_sigma, .. } = sub.estimator else {
            unreachable!("validated")
        };
        let frame = self.estimate().frame();
        let measurement = match (obs.contact, obs.blocked) {
            (_, true) | (None, _) => None,
            (Some(c), false) => {
                // The stop position (the tip's centre) with its noise, or the sensed point.
                let (p, offset, sigma) = match stop_sigma {
                    Some(s) => (obs.travelled.end(), self.tip_radius, s),
                    None => (c.point(), 0.0, self.sigma_p),
                };
                Some(match aim {
                    TableAim::Edge { edge, .. } => {
                        let t = &self.table;
                        let coord = match edge {
                            TableEdge::XMin => t.x_min(),
                            TableEdge::XMax => t.x_max(),
                            TableEdge::YMin => t.y_min(),
                            TableEdge::YMax => t.y_max(),
                        };
                        TableMeasurement::Edge(EdgeTouch::new(
                            [p.x, p.y],
                            edge,
                            coord,
                            offset,
                            sigma,
                        )?)
                    }
                    TableAim::Top { .. } if sub.model == GeometricModel::Table => {
                        // The joint belief places the robot-frame probe on the top itself.
                        let c = self.table.center();
                        TableMeasurement::PlacedTop(PlacedTopProbe::new(
                            [p.x, p.y, p.z],
                            [c.x, c.y],
                            offset,
                            sigma,
                        )?)
                    }
                    TableAim::Top { .. } => {
                        let q = frame.inverse() * p;
                        let c = self.table.center();
                        TableMeasurement::Top(TopProbe::new(
                            [q.x, q.y, q.z],
                            [c.x, c.y],
                            offset,
                            sigma,
                        )?)
                    }
                })
            }
        };
        let mut run = self.running.clone().expect("running");
        let mut notes = Vec::new();
        if let Some(m) = measurement {
            run.belief.update(m)?;
            run.taken.push(aim_index);
            run.contacts += 1;
            if let TableAim::Top { .. } = aim {
                // A probe that touched something on the top (the object) stands out once
                // the others fix the plane.
                // Only probes are candidates (a joint belief holds the sides' touches too).
                let is_probe: Vec<bool> = run
                    .belief
                    .evidence()
                    .iter()
                    .map(|m| !matches!(m, TableMeasurement::Edge(_)))
                    .collect();
                if is_probe.iter().filter(|p| **p).count() >= 4 {
                    let loo = run.belief.leave_one_out();
                    if let Some((k, v)) = loo
                        .iter()
                        .enumerate()
                        .filter(|(k, v)| is_probe[*k] && v.is_finite())
                        .max_by(|a, b| a.1.abs().total_cmp(&b.1.abs()))
                    {
                        if v.abs() > TOP_OUTLIER_SIGMAS {
                            let dropped = run.belief.remove(k)?;
                            let behind = run.taken.remove(k);
                            if run.choice == TableChoice::Info {
                                // Not chosen again: something stands there.
                                run.spent[behind] = true;
                            }
                            run.contacts -= 1;
                            notes.push(format!(
                                "probe {k} of {} at {:.4} m is {v:.1}σ off the top the others fit: dropped (something on the table)",
                                sub.name,
                                dropped.value()
                            ));
                        }
                    }
                }
            }
        } else {
            if run.choice == TableChoice::Info {
                run.spent[aim_index] = true;
            }
            notes.push(format!(
                "{}: the sweep {}; nothing taken",
                sub.name,
                if obs.blocked {
                    "was blocked at its start"
                } else {
                    "touched nothing"
                }
            ));
        }
        run.sweeps += 1;
        run.next += 1;
        self.observations += 1;
        self.last_observed = Some(index);
        self.pending = None;
        // A blocked sweep never left its start.
        self.tip = Some(if obs.blocked {
            obs.travelled.start()
        } else {
            obs.travelled.end()
        });
        let planned = planned_touches(&sub);
        let done = run.contacts >= sub.stop.min_contacts.max(1)
            && Self::bounds_met(&sub, &run.belief)
            && run.contacts >= planned.min(run.aims.len());
        self.running = Some(run);
        for n in notes {
            self.event(EventKind::Ignored, n);
        }
        if done {
            self.event(EventKind::Switch, format!("{} met its stop rule", sub.name));
            self.finish_running()?;
        }
        Ok(())
    }

    /// Hands the running subtask's posterior on and starts the next.
    fn finish_running(&mut self) -> Result<()> {
        if let Some(run) = self.running.take() {
            match self.subtasks[run.index].model {
                GeometricModel::TableEdges => self.pose = run.belief,
                GeometricModel::Table => {
                    // The joint posterior's pose block and top block, handed on as the
                    // separate subtasks' posteriors are (their cross-covariance, second
                    // order through the probes' placement, is not carried on).
                    let (m, c) = (run.belief.mean(), run.belief.covariance());
                    let iterations = run.belief.iterations();
                    self.pose = GaussianBelief::new(
                        POSE_DOFS.to_vec(),
                        m[..3].to_vec(),
                        c.view((0, 0), (3, 3)).into_owned(),
                        iterations,
                    )?;
                    self.top = Some(GaussianBelief::new(
                        TOP_DOFS.to_vec(),
                        m[3..].to_vec(),
                        c.view((3, 3), (3, 3)).into_owned(),
                        iterations,
                    )?);
                }
                _ => self.top = Some(run.belief),
            }
        }
        self.start_next()
    }
}

/// The touches a table subtask plans: `touches` per side listed, or `probes`; the contacts
/// it takes before its stop rule may end it, whatever its choice.
fn planned_touches(sub: &SubtaskSpec) -> usize {
    match &sub.policy {
        PolicySpec::TopProbes { probes, .. } => *probes,
        PolicySpec::EdgeTouches { edges, touches, .. } => edges.len() * touches,
        PolicySpec::TableTouches {
            touches, probes, ..
        } => touches + probes,
        _ => 0,
    }
}

impl GaussianBelief<TableMeasurement> {
    /// The standard deviation of `m`'s prediction under the belief, without its noise.
    pub fn predictive_std(&self, m: &TableMeasurement) -> Real {
        let s = self.innovation_scale(m);
        (s - m.sigma() * m.sigma()).max(0.0).sqrt()
    }
}

/// The object's `(z, roll, pitch)` for an object at table-frame planar pose `(x, y, yaw)`
/// standing on the top `(z, roll, pitch)` (at the table's `centre`): its height there, and
/// the top's normal expressed as the object's fixed-axis angles at that yaw.
pub fn pose_on_top(top: [Real; 3], centre: [Real; 2], x: Real, y: Real, yaw: Real) -> [Real; 3] {
    let (b, c) = top_slopes(top[1], top[2]);
    let z = top[0] + b * (x - centre[0]) + c * (y - centre[1]);
    let n = Vector3::new(-b, -c, 1.0).normalize();
    let (s, co) = yaw.sin_cos();
    // The normal in the object's yawed frame: R_z(−yaw) n = (sin p cos r, −sin r, cos p cos r).
    let (nx, ny, nz) = (co * n.x + s * n.y, -s * n.x + co * n.y, n.z);
    [z, (-ny).clamp(-1.0, 1.0).asin(), nx.atan2(nz)]
}

/// Draws, for each table-frame planar pose, the object's `(z, roll, pitch)` from the top's
/// Gaussian posterior `N(top, cov)` ([`pose_on_top`] of a drawn top).
pub fn poses_on_top<R: rand::Rng + ?Sized>(
    poses: &[crate::math::Pose2],
    top: [Real; 3],
    cov: [[Real; 3]; 3],
    centre: [Real; 2],
    rng: &mut R,
) -> Result<Vec<crate::geometry::pose3::Pose3>> {
    use rand_distr::{Distribution, StandardNormal};
    let m = nalgebra::Matrix3::from_fn(|i, j| cov[i][j]);
    let l = m
        .cholesky()
        .ok_or_else(|| DdafsError::InvalidArgument {
            name: "top covariance",
            reason: format!("{cov:?} is not positive definite"),
        })?
        .l();
    Ok(poses
        .iter()
        .map(|p| {
            let e = nalgebra::Vector3::from_fn(|_, _| StandardNormal.sample(rng));
            let t = nalgebra::Vector3::from(top) + l * e;
            let [z, roll, pitch] = pose_on_top([t[0], t[1], t[2]], centre, p.x, p.y, p.yaw);
            crate::geometry::pose3::Pose3 {
                x: p.x,
                y: p.y,
                z,
                roll,
                pitch,
                yaw: p.yaw,
            }
        })
        .collect())
}
