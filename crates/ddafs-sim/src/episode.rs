//! One localisation episode: a task, a scenario and a seed, run to the end.

use std::time::Instant;

use ddafs_core::math::wrap_to_period;
use ddafs_core::task::{Consistency, Estimate, Event, EventKind};
use ddafs_core::{Contact, DdafsError, Localizer, Pose2, Result, SubtaskState, Sweep, TaskSpec};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::arm::ArmRobot;
use crate::faults::FaultCounts;
use crate::ideal::IdealSensor;
use crate::robot::{IdealRobot, Robot};
use crate::scenario::{Scenario, SensorKind};
use crate::world::World;

/// Success threshold on the translation error (paper: 5 mm).
pub const SUCCESS_LINEAR: f64 = 0.005;
/// Success threshold on the yaw error (paper: 5°).
pub const SUCCESS_ANGULAR: f64 = 5.0 * std::f64::consts::PI / 180.0;
/// Upper bound on the sweeps of one episode, against a policy that never ends.
pub const MAX_SWEEPS: usize = 2000;

/// One sweep of an episode.
#[derive(Clone, Debug, Serialize, serde::Deserialize)]
pub struct SweepRecord {
    /// Index of the subtask that planned it.
    pub subtask: usize,
    /// The sweep as planned.
    pub planned: Sweep,
    /// The sweep as executed (to the stop).
    pub executed: Sweep,
    /// The contact it ended in, if any.
    pub contact: Option<Contact>,
    /// Whether the tip was blocked at the start.
    pub blocked: bool,
    /// Wall-clock time the estimator spent on it (planning and update), seconds.
    pub compute_s: f64,
    /// Simulated execution time, seconds.
    pub duration_s: f64,
}

/// The record of one episode.
#[derive(Clone, Debug, Serialize)]
pub struct EpisodeRecord {
    /// The seed it ran with.
    pub seed: u64,
    /// The true pose.
    pub truth: Pose2,
    /// Every sweep, in order.
    pub sweeps: Vec<SweepRecord>,
    /// Subtask switches and other events.
    #[serde(skip)]
    pub events: Vec<Event>,
    /// Event messages, for serialisation.
    pub event_log: Vec<(usize, String)>,
    /// The final estimate.
    #[serde(skip)]
    pub estimate: Estimate,
    /// The final estimate as (x, y, yaw); yaw 0 if the task ended before estimating it.
    pub estimate_pose: Pose2,
    /// Translation error, metres.
    pub error_translation: f64,
    /// Yaw error modulo the shape's symmetry, radians (half the period if never estimated).
    pub error_yaw: f64,
    /// Error within 5 mm and 5°.
    pub success: bool,
    /// Tip path: sweeps as executed plus straight transfers between them, metres.
    pub path_length: f64,
    /// Total estimator time, seconds.
    pub compute_time_s: f64,
    /// How the task ended.
    #[serde(skip)]
    pub state: SubtaskState,
    /// Whether S1 found the object.
    pub found: bool,
    /// The estimator refused an observation (every hypothesis would have been ruled out)
    /// and the episode ended there; the message says why.
    pub lost: Option<String>,
    /// The kind of the event recording `lost`: [`EventKind::Rejected`] for an observation
    /// that failed the Localizer's checks, [`EventKind::Lost`] otherwise.
    #[serde(skip)]
    pub lost_kind: EventKind,
    /// Why the task ended ([`ddafs_core::task::FinishReason::as_str`]), if it did.
    pub finish_reason: Option<&'static str>,
    /// The consistency diagnostic at the end ([`Localizer::consistency`]).
    pub consistency: Consistency,
    /// The simulated wrist wrench stream with the tip positions, at the control rate, when
    /// the sensor produces one (the arm); empty for the ideal sensor.
    pub wrenches: Vec<WrenchSample>,
    /// What the arm's simulated sensor faults did in the episode
    /// ([`crate::faults::Faults`]); all zero without faults and for the ideal sensor.
    pub faults: FaultCounts,
    /// The task ended with its last subtask reporting "converged": its stop rule's
    /// uncertainty bounds met while the consistency diagnostic found the evidence explained
    /// (not on a budget, not "inconsistent").
    pub converged: bool,
    /// How far the truth lies from the final estimate in the estimate's own covariance: the
    /// Mahalanobis distance of the (x, y, yaw) error, yaw modulo the shape's symmetry
    /// (`inf` if the covariance is singular and the error is not zero; over (x, y) alone
    /// before yaw is estimated). A value above 3 is the truth outside the 3σ ellipsoid.
    pub truth_sigmas: f64,
}

/// The Mahalanobis distance of `err` under `cov` (`inf` if `cov` is not positive definite
/// and `err` is not zero).
fn mahalanobis(err: &[f64], cov: &nalgebra::DMatrix<f64>) -> f64 {
    let e = nalgebra::DVector::from_row_slice(err);
    if e.iter().all(|v| *v == 0.0) {
        return 0.0;
    }
    match cov.clone().cholesky() {
        Some(ch) => {
            let d2 = e.dot(&ch.solve(&e));
            if d2.is_finite() {
                d2.max(0.0).sqrt()
            } else {
                f64::INFINITY
            }
        }
        None => f64::INFINITY,
    }
}

/// One sample of the simulated wrist force-torque stream.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, serde::Deserialize)]
pub struct WrenchSample {
    /// Simulated time since the episode began, seconds.
    pub t: f64,
    /// Index of the sweep it belongs to.
    pub sweep: usize,
    /// Force at the wrist, sensor frame, newtons (as measured: with noise and bias).
    pub force: [f64; 3],
    /// Torque at the wrist, sensor frame, newton metres (as measured).
    pub torque: [f64; 3],
    /// The tip centre as the controller reports it, robot frame (a planar scene's table
    /// frame), metres.
    pub tip: [f64; 3],
}

impl EpisodeRecord {
    /// A confident wrong answer that the diagnostic did not flag: the task ended
    /// "converged" with the consistency diagnostic silent at the end and the truth outside
    /// the estimate's 3σ ellipsoid (`truth_sigmas > 3`). With the task's consistency gate
    /// on (ddafs), "converged" implies a silent diagnostic; with it off (the paper's stop
    /// rule) an episode may end "converged" while the diagnostic flags it, and is then not
    /// counted.
    pub fn is_converged_wrong(&self) -> bool {
        self.converged && self.consistency.consistent && self.truth_sigmas > 3.0
    }

    /// Sweeps planned by subtask `index`.
    pub fn sweeps_of(&self, index: usize) -> impl Iterator<Item = &SweepRecord> {
        self.sweeps.iter().filter(move |s| s.subtask == index)
    }
}

/// Runs one episode of `task` in `scenario`, reproducibly from `seed`: the estimator's and
/// the sensor's random streams both derive from it.
pub fn run_episode(task: &TaskSpec, scenario: &Scenario, seed: u64) -> Result<EpisodeRecord> {
    run_episode_with(task, scenario, seed, &mut |_, _| {})
}

/// As [`run_episode`], calling `on_sweep` after every sweep with its record and the events
/// it caused, as it happens.
pub fn run_episode_with(
    task: &TaskSpec,
    scenario: &Scenario,
    seed: u64,
    on_sweep: &mut dyn FnMut(&SweepRecord, &[Event]),
) -> Result<EpisodeRecord> {
    run_episode_observed(task, scenario, seed, &mut |step| {
        if step.lost.is_none() {
            on_sweep(step.record, step.events)
        }
    })
}

/// What an observer of the loop sees after one sweep (see [`run_episode_observed`]).
pub struct SweepStep<'a> {
    /// Index of the sweep in the episode, from 0.
    pub index: usize,
    /// Simulated time at which the sweep started, seconds: the sum of the durations of the
    /// sweeps before it (transfers between sweeps are not simulated).
    pub t_start: f64,
    /// The sweep's record.
    pub record: &'a SweepRecord,
    /// The commanded tip speed, metres per second.
    pub speed: f64,
    /// Events the sweep caused.
    pub events: &'a [Event],
    /// The estimator after it took the sweep's observation.
    pub localizer: &'a Localizer,
    /// The wrench samples the sensor produced during the sweep (empty for the ideal sensor).
    pub wrenches: &'a [WrenchSample],
    /// `Some(reason)` if the estimator refused this observation and the episode ends here.
    pub lost: Option<&'a str>,
}

/// As [`run_episode`], calling `on_step` after every sweep, including one the estimator
/// refused, with the sweep, its events, its wrench samples and the estimator itself.
/// Recording ([`crate::record`]) listens to the loop through it.
pub fn run_episode_observed(
    task: &TaskSpec,
    scenario: &Scenario,
    seed: u64,
    on_step: &mut dyn FnMut(&SweepStep<'_>),
) -> Result<EpisodeRecord> {
    scenario.validate()?;
    if (task.tip_radius - scenario.tip_radius).abs() > 1e-12 {
        return Err(DdafsError::RadiusMismatch {
            sweep: scenario.tip_radius,
            belief: task.tip_radius,
        });
    }
    let world = World::new(scenario.table, scenario.shape.clone(), scenario.pose)?;
    let mut robot: Box<dyn Robot> = match scenario.sensor {
        SensorKind::Ideal(stop) => Box::new(IdealRobot::new(
            world,
            IdealSensor {
                sigma_p: scenario.sigma_p,
                sigma_n: scenario.sigma_n,
                stop,
            },
            ChaCha8Rng::seed_from_u64(seed ^ 0x05EE_D0F5_E450_u64),
        )),
        SensorKind::Arm(cfg) => Box::new(ArmRobot::new(
            &world,
            scenario.height,
            scenario.tip_radius,
            cfg,
            ChaCha8Rng::seed_from_u64(seed ^ 0x0A57_F0CE_7042_u64),
        )?),
    };
    let mut loc = Localizer::new(task, &scenario.shape, scenario.table, seed)?;
    let mut sweeps = Vec::new();
    let mut path = 0.0;
    let mut tip: Option<ddafs_core::Point2> = None;
    let mut compute = 0.0;
    let mut lost = None;
    let mut lost_kind = EventKind::Lost;
    let mut seen_events = 0;
    let mut wrenches: Vec<WrenchSample> = Vec::new();
    let mut t_sim = 0.0;
    while sweeps.len() < MAX_SWEEPS {
        let t0 = Instant::now();
        let subtask = match loc.subtask() {
            SubtaskState::Running { index } => index,
            _ => break,
        };
        let Some(action) = loc.next_action() else {
            break;
        };
        let plan_s = t0.elapsed().as_secs_f64();
        let obs = robot.execute(&action)?;
        let t1 = Instant::now();
        let observed = loc.observe(&obs);
        let update_s = t1.elapsed().as_secs_f64();
        compute += plan_s + update_s;
        let record = SweepRecord {
            subtask,
            planned: action.sweep,
            executed: obs.travelled,
            contact: obs.contact,
            blocked: obs.blocked,
            compute_s: plan_s + update_s,
            duration_s: robot.last_duration(),
        };
        let new_wrenches = robot.take_wrenches();
        let t_start = t_sim;
        t_sim += record.duration_s;
        if let Err(e) = observed {
            // An observation the belief cannot take (every hypothesis ruled out): the
            // estimator is lost; end the episode with what it has.
            let why = e.to_string();
            if matches!(e, DdafsError::ObservationRejected { .. }) {
                lost_kind = EventKind::Rejected;
            }
            on_step(&SweepStep {
                index: sweeps.len(),
                t_start,
                record: &record,
                speed: action.speed,
                events: &[],
                localizer: &loc,
                wrenches: &new_wrenches,
                lost: Some(&why),
            });
            wrenches.extend(new_wrenches);
            sweeps.push(record);
            lost = Some(why);
            break;
        }
        if let Some(t) = tip {
            path += (action.sweep.start() - t).norm();
        }
        path += obs.travelled.length();
        tip = Some(obs.travelled.end());
        let new_events: Vec<Event> = loc.events()[seen_events..].to_vec();
        seen_events = loc.events().len();
        on_step(&SweepStep {
            index: sweeps.len(),
            t_start,
            record: &record,
            speed: action.speed,
            events: &new_events,
            localizer: &loc,
            wrenches: &new_wrenches,
            lost: None,
        });
        wrenches.extend(new_wrenches);
        sweeps.push(record);
    }
    let estimate = loc.estimate();
    let truth = scenario.pose;
    let period = scenario.shape.yaw_period();
    let error_translation = (estimate.x - truth.x).hypot(estimate.y - truth.y);
    let error_yaw = match estimate.yaw {
        Some(y) => wrap_to_period(y - truth.yaw, period).abs(),
        None => 0.5 * period,
    };
    let found = loc.subtask() != SubtaskState::NotFound;
    let success = found
        && estimate.yaw.is_some()
        && error_translation <= SUCCESS_LINEAR
        && error_yaw <= SUCCESS_ANGULAR;
    let dx = estimate.x - truth.x;
    let dy = estimate.y - truth.y;
    let truth_sigmas = match estimate.yaw {
        Some(y) => mahalanobis(
            &[dx, dy, wrap_to_period(y - truth.yaw, period)],
            &nalgebra::DMatrix::from_iterator(3, 3, estimate.covariance.iter().copied()),
        ),
        None => mahalanobis(
            &[dx, dy],
            &nalgebra::DMatrix::from_iterator(
                2,
                2,
                estimate.covariance.fixed_view::<2, 2>(0, 0).iter().copied(),
            ),
        ),
    };
    let converged = loc.finish_reason() == Some(ddafs_core::task::FinishReason::Converged);
    let mut events = loc.events().to_vec();
    if let Some(why) = &lost {
        events.push(Event {
            sweep: sweeps.len(),
            kind: lost_kind,
            message: format!("estimator lost: {why}"),
        });
    }
    Ok(EpisodeRecord {
        seed,
        truth,
        event_log: events
            .iter()
            .map(|e| (e.sweep, e.message.clone()))
            .collect(),
        events,
        estimate_pose: estimate.pose(),
        estimate,
        sweeps,
        error_translation,
        error_yaw,
        success,
        path_length: path,
        compute_time_s: compute,
        state: loc.subtask(),
        found,
        lost,
        faults: robot.fault_counts(),
        converged,
        truth_sigmas,
        lost_kind,
        finish_reason: loc.finish_reason().map(|r| r.as_str()),
        consistency: loc.consistency(),
        wrenches: {
            wrenches.extend(robot.take_wrenches());
            wrenches
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mahalanobis_distances_and_singular_covariances() {
        let cov = nalgebra::DMatrix::from_row_slice(2, 2, &[4.0, 0.0, 0.0, 1.0]);
        assert!((mahalanobis(&[2.0, 0.0], &cov) - 1.0).abs() < 1e-12);
        assert!((mahalanobis(&[0.0, 3.0], &cov) - 3.0).abs() < 1e-12);
        let zero = nalgebra::DMatrix::zeros(2, 2);
        assert_eq!(mahalanobis(&[0.0, 0.0], &zero), 0.0);
        assert_eq!(mahalanobis(&[1e-6, 0.0], &zero), f64::INFINITY);
    }

    #[test]
    fn a_converged_episode_reports_where_the_truth_lies_in_its_covariance() {
        let task = TaskSpec::paper_rectangle(2000, false).unwrap();
        let scenario = Scenario::paper(1.0, Pose2::new(0.62, 0.41, 0.7).unwrap()).unwrap();
        let rec = run_episode(&task, &scenario, 1).unwrap();
        assert!(rec.success);
        assert!(
            rec.truth_sigmas.is_finite() && rec.truth_sigmas < 6.0,
            "{}",
            rec.truth_sigmas
        );
        assert!(rec.converged);
        assert_eq!(rec.finish_reason, Some("converged"));
    }

    #[test]
    fn paper_task_localises_a_rectangle() {
        let task = TaskSpec::paper_rectangle(4000, false).unwrap();
        let scenario = Scenario::paper(1.0, Pose2::new(0.62, 0.41, 0.7).unwrap()).unwrap();
        let rec = run_episode(&task, &scenario, 1).unwrap();
        eprintln!(
            "paper task: {:.3} mm, {:.3}°",
            rec.error_translation * 1e3,
            rec.error_yaw.to_degrees()
        );
        assert!(rec.found);
        assert!(rec.sweeps.iter().any(|s| s.subtask == 1));
        // Achieved (ideal sensor, its default stop noise, seed 1): 2.99 mm, 1.19°.
        assert!(rec.error_translation < 0.007, "{}", rec.error_translation);
        assert!(rec.error_yaw < 3f64.to_radians(), "{}", rec.error_yaw);
        assert!(rec.path_length > 1.0);
        assert_eq!(rec.finish_reason, Some("converged"));
        assert!(rec.consistency.consistent && rec.consistency.contacts >= 3);
        assert_eq!(rec.events[0].kind, EventKind::Start);
        let again = run_episode(&task, &scenario, 1).unwrap();
        assert_eq!(again.estimate_pose, rec.estimate_pose);
        assert_eq!(again.sweeps.len(), rec.sweeps.len());
    }

    #[test]
    fn handoff_keeps_a_pose_whose_grid_node_was_ruled_out() {
        // The paper's grid spacing is nearly the short side, so the node of the cell that
        // holds this centre is ruled out by the first raster row although the object
        // itself is not touched by it. The hand-off must still find it, and the first
        // contact must stay in the history that resample-move targets.
        let task = TaskSpec::paper_rectangle(2000, false).unwrap();
        let truth = Pose2::new(0.18333, 0.52389, 87.75f64.to_radians()).unwrap();
        let scenario = Scenario::paper(1.0, truth).unwrap();
        let rec = run_episode(&task, &scenario, 1).unwrap();
        eprintln!(
            "ruled-out node: {:.3} mm, {:.3}°",
            rec.error_translation * 1e3,
            rec.error_yaw.to_degrees()
        );
        assert!(
            rec.success,
            "error {:.1} mm, {:.1}°",
            rec.error_translation * 1e3,
            rec.error_yaw.to_degrees()
        );
        // Achieved: 2.81 mm, 0.66°.
        assert!(rec.error_translation < 0.007 && rec.error_yaw < 2f64.to_radians());
    }

    #[test]
    fn a_round_object_whose_contact_no_grid_node_explains_is_still_found() {
        // A hexagon of circumradius 7 cm: the paper's spacing (99% of its 12 cm short side)
        // leaves points farther than ρ + r from every node, so S1's contact update has no
        // node to keep; the contact hand-off goes on from the contact alone.
        let hex: Vec<ddafs_core::Point2> = (0..6)
            .map(|i| {
                let a = i as f64 * std::f64::consts::FRAC_PI_3;
                ddafs_core::Point2::new(0.07 * a.cos(), 0.07 * a.sin())
            })
            .collect();
        let mut scenario = Scenario::paper(1.0, Pose2::new(0.5, 0.5, 0.0).unwrap()).unwrap();
        scenario.shape = ddafs_core::ConvexPolygon::new(hex).unwrap();
        scenario.table = ddafs_core::Bounds::new(0.0, 0.0, 0.5, 0.8).unwrap();
        scenario.pose = Pose2::new(0.10912, 0.23156, 2.51728).unwrap();
        let task = TaskSpec::paper_rectangle(2000, false).unwrap();
        let rec = run_episode(&task, &scenario, 0).unwrap();
        eprintln!(
            "hexagon: {:.3} mm, {:.3}°",
            rec.error_translation * 1e3,
            rec.error_yaw.to_degrees()
        );
        assert!(rec.lost.is_none(), "{:?}", rec.lost);
        assert!(rec
            .event_log
            .iter()
            .any(|(_, m)| m.contains("handing off on the contact alone")));
        assert!(rec.success, "{:.1} mm", rec.error_translation * 1e3);
        // Achieved: 1.86 mm, 1.15°.
        assert!(rec.error_translation < 0.005 && rec.error_yaw < 3f64.to_radians());
        // The paper's hand-off needs the grid: there the estimator is lost.
        let paper = TaskSpec::paper_rectangle(2000, true).unwrap();
        assert!(run_episode(&paper, &scenario, 0).unwrap().lost.is_some());
    }

    #[test]
    fn object_off_the_table_is_refused() {
        let r = Scenario::paper(1.0, Pose2::new(0.98, 0.5, 0.0).unwrap());
        let e = r.unwrap_err().to_string();
        assert!(e.contains("off the table"), "{e}");
    }
}
