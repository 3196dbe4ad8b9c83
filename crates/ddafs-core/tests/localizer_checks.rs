//! The Localizer catches its caller's mistakes, reports whether the evidence explains the
//! estimate, and survives an observation no particle explains.

use ddafs_core::prelude::*;
use ddafs_core::task::{
    CollapsePolicy, EventKind, FinishReason, ObservationChecks, PAPER_RECTANGLE_TOML,
};

mod common;
use common::execute;

fn rect() -> ConvexPolygon {
    ConvexPolygon::rectangle(0.25, 0.15).unwrap()
}

fn table() -> Bounds {
    Bounds::new(0.0, 0.0, 1.0, 1.0).unwrap()
}

/// Everything a caller can see of a Localizer.
fn snapshot(l: &Localizer) -> String {
    format!(
        "{:?} {:?} {:?} {:?} {} {:?} {:?} {:?}",
        l.subtask(),
        l.estimate(),
        l.events(),
        l.pending(),
        l.total_sweeps(),
        l.particles().map(|p| (p.poses(), p.log_weights().to_vec())),
        l.grid().map(|g| g.probabilities()),
        l.consistency(),
    )
}

fn rejected(r: Result<()>) -> &'static str {
    match r {
        Err(DdafsError::ObservationRejected { check, .. }) => check,
        other => panic!("expected a rejection, got {other:?}"),
    }
}

/// Drives `loc` until S2 runs and has taken `contacts` of its own contacts.
fn drive_into_s2(loc: &mut Localizer, truth: &Pose2, contacts: usize) {
    let shape = rect();
    let mut n = 0;
    while let Some(a) = loc.next_action() {
        let obs = execute(&a, &shape, truth, 0.0);
        let s2 = matches!(loc.subtask(), SubtaskState::Running { index: 1 });
        loc.observe(&obs).unwrap();
        if s2 && obs.contact.is_some() {
            n += 1;
        }
        if n >= contacts && matches!(loc.subtask(), SubtaskState::Running { index: 1 }) {
            return;
        }
    }
    panic!("the task ended before S2 took {contacts} contacts");
}

#[test]
fn tasks_without_the_new_sections_get_the_defaults() {
    let t = TaskSpec::from_toml_str(PAPER_RECTANGLE_TOML).unwrap();
    assert_eq!(t.checks, ObservationChecks::default());
    assert_eq!(t.consistency.collapse, CollapsePolicy::Reseed);
    assert!(t.consistency.gate);
    // The paper's task has a [consistency] section (its covariance inflation): add to it.
    let with = |extra: &str| {
        PAPER_RECTANGLE_TOML.replace("[consistency]\n", &format!("[consistency]\n{extra}"))
    };
    let text = format!(
        "{}\n[checks]\nstart_tolerance = 0.02\n",
        with("collapse = \"error\"\nlevel = 0.99\n")
    );
    let t = TaskSpec::from_toml_str(&text).unwrap();
    assert_eq!(t.checks.start_tolerance, 0.02);
    assert_eq!(t.checks.reach_sigmas, 6.0);
    assert_eq!(t.consistency.collapse, CollapsePolicy::Error);
    assert_eq!(t.consistency.level, 0.99);
    assert_eq!(TaskSpec::from_toml_str(&t.to_toml_string()).unwrap(), t);
    let bad = format!("{PAPER_RECTANGLE_TOML}\n[checks]\nreach_tolerance = -0.1\n");
    let e = TaskSpec::from_toml_str(&bad).unwrap_err().to_string();
    assert!(e.contains("checks.reach_tolerance"), "{e}");
    let bad = with("collapse = \"ignore\"\n");
    let e = TaskSpec::from_toml_str(&bad).unwrap_err().to_string();
    assert!(e.contains("collapse") || e.contains("ignore"), "{e}");
    let bad = with("level = 1.5\n");
    let e = TaskSpec::from_toml_str(&bad).unwrap_err().to_string();
    assert!(e.contains("consistency.level"), "{e}");
    // The paper's mode is the paper's stop rule and refusal.
    let p = TaskSpec::paper_rectangle(1000, true).unwrap();
    assert_eq!(p.consistency.collapse, CollapsePolicy::Error);
    assert!(!p.consistency.gate);
    // The paper's task reports the particles' covariance inflated 9 times and asks for
    // 2/3 of a reported σ; the paper's filter reports the particles' own and keeps the
    // bound on their spread (2 σ).
    let d = TaskSpec::paper_rectangle(1000, false).unwrap();
    assert_eq!(d.consistency.covariance_inflation, 9.0);
    let s2 = |t: &TaskSpec| t.subtasks.last().unwrap().stop.sigmas;
    assert!((s2(&d) * 3.0 - 2.0).abs() < 1e-15, "{}", s2(&d));
    assert_eq!(p.consistency.covariance_inflation, 1.0);
    assert_eq!(s2(&p), 2.0);
    let a = TaskSpec::arm_rectangle(1000, true).unwrap();
    assert_eq!(a.consistency.covariance_inflation, 1.0);
    assert!((s2(&a) - 3.6).abs() < 1e-12, "{}", s2(&a));
}

#[test]
fn mistakes_are_rejected_and_leave_the_localizer_unchanged() {
    let truth = Pose2::new(0.62, 0.41, 0.7).unwrap();
    let shape = rect();
    let task = TaskSpec::paper_rectangle(2000, false).unwrap();
    let mut loc = Localizer::new(&task, &shape, table(), 3).unwrap();
    // Nothing pending yet.
    let before = snapshot(&loc);
    let free = Observation::free(
        Sweep::new(Point2::new(0.0, 0.0), Point2::new(0.0, 1.0), 0.0125).unwrap(),
    );
    assert_eq!(rejected(loc.observe(&free)), "pending");
    assert_eq!(snapshot(&loc), before);
    // In S2, with a contact pending.
    drive_into_s2(&mut loc, &truth, 1);
    let (a, good) = loop {
        let a = loc.next_action().unwrap();
        let obs = execute(&a, &shape, &truth, 0.0);
        if obs.contact.is_some() {
            break (a, obs);
        }
        loc.observe(&obs).unwrap();
    };
    let before = snapshot(&loc);
    let c = good.contact.unwrap();
    let t = good.travelled;
    let u = a.sweep.direction();
    let shift = Vector2::new(0.2, 0.0);
    let mut mistakes: Vec<(&str, Observation)> = vec![
        (
            "start",
            Observation::contact(
                Sweep::new(t.start() + shift, t.end() + shift, t.radius()).unwrap(),
                Contact::new(c.point() + shift, c.normal()).unwrap(),
            ),
        ),
        (
            "reach",
            Observation::contact(
                t,
                Contact::new(c.point() + Vector2::new(0.0, 0.5), c.normal()).unwrap(),
            ),
        ),
        (
            "normal",
            Observation::contact(t, Contact::new(c.point(), Some(u)).unwrap()),
        ),
        ("end", Observation::contact(a.sweep, c)),
        (
            "blocked",
            Observation {
                travelled: t,
                contact: None,
                blocked: true,
            },
        ),
    ];
    let rot = nalgebra::Rotation2::new(0.3);
    let end = t.start() + rot * (t.end() - t.start());
    mistakes.push((
        "direction",
        Observation::contact(
            Sweep::new(t.start(), end, t.radius()).unwrap(),
            Contact::new(end - 0.0125 * (rot * u), Some(-(rot * u))).unwrap(),
        ),
    ));
    for (check, obs) in &mistakes {
        assert_eq!(rejected(loc.observe(obs)), *check);
        assert_eq!(snapshot(&loc), before, "after the {check} check");
    }
    let e = loc.observe(&mistakes[1].1).unwrap_err().to_string();
    assert!(e.contains("'reach'") && e.contains("unchanged"), "{e}");
    // The same observation, corrected, succeeds.
    loc.observe(&good).unwrap();
    assert_ne!(snapshot(&loc), before);
    // With the checks off the mistakes would go through.
    let mut off = task.clone();
    off.checks = ObservationChecks::off();
    let mut loc = Localizer::new(&off, &shape, table(), 3).unwrap();
    loc.observe(&free).unwrap();
}

#[test]
fn a_clean_run_is_consistent_and_converges() {
    let truth = Pose2::new(0.62, 0.41, 0.7).unwrap();
    let shape = rect();
    let task = TaskSpec::paper_rectangle(3000, false).unwrap();
    let mut loc = Localizer::new(&task, &shape, table(), 3).unwrap();
    assert_eq!(loc.finish_reason(), None);
    assert!(loc.consistency().consistent && loc.consistency().dof == 0);
    while let Some(a) = loc.next_action() {
        loc.observe(&execute(&a, &shape, &truth, 0.0)).unwrap();
    }
    let c = loc.consistency();
    assert!(c.consistent, "{c:?}");
    assert!(c.contacts >= 3 && c.dof == 3 * c.contacts, "{c:?}");
    assert!(c.chi2 < c.threshold && c.p_value > 0.001);
    assert!(!loc.fits().is_empty());
    assert!(loc
        .fits()
        .iter()
        .all(|f| f.surprise.is_finite() && f.surprise > -1e-9));
    assert_eq!(loc.finish_reason(), Some(FinishReason::Converged));
    assert_eq!(loc.count_events(EventKind::Start), 1);
    assert_eq!(loc.count_events(EventKind::Switch), 1);
    assert_eq!(loc.count_events(EventKind::Converged), 1);
    assert_eq!(loc.count_events(EventKind::Inconsistent), 0);
    assert_eq!(loc.count_events(EventKind::Collapse), 0);
    assert_eq!(loc.events()[0].kind.as_str(), "start");
}

#[test]
fn contradicting_evidence_is_never_reported_converged() {
    // Every normal tilted by 35° the same way (uncompensated friction). On most paths no
    // pose explains both the points and the normals; on some, a pose turned by about the
    // tilt explains all three contacts well, and nothing in the evidence can tell it from
    // the truth. Over six seeds: whenever the evidence contradicts the estimate, the
    // Localizer must say so and never report "converged"; it must report "converged" only
    // with a fit that explains the evidence (and no better pose outside 3σ); and most
    // paths must be caught.
    let truth = Pose2::new(0.62, 0.41, 0.7).unwrap();
    let shape = rect();
    let tilt = 35f64.to_radians();
    let mut task = TaskSpec::paper_rectangle(3000, false).unwrap();
    let run = |task: &TaskSpec, seed: u64| {
        let mut loc = Localizer::new(task, &shape, table(), seed).unwrap();
        while let Some(a) = loc.next_action() {
            loc.observe(&execute(&a, &shape, &truth, tilt)).unwrap();
        }
        loc
    };
    let mut caught = Vec::new();
    for seed in 1..=6 {
        let loc = run(&task, seed);
        let c = loc.consistency();
        if c.consistent {
            assert!(
                c.chi2_consistent && c.chi2 < c.threshold,
                "seed {seed}: {c:?}"
            );
            assert!(c.peak.is_some_and(|p| !p.missed), "seed {seed}: {c:?}");
            continue;
        }
        assert!(c.recent_surprising > task.consistency.max_surprising || !c.chi2_consistent);
        assert!(
            loc.count_events(EventKind::Inconsistent) >= 1,
            "seed {seed}"
        );
        assert_ne!(
            loc.finish_reason(),
            Some(FinishReason::Converged),
            "seed {seed}"
        );
        assert_eq!(
            loc.finish_reason(),
            Some(FinishReason::Inconsistent),
            "seed {seed}"
        );
        assert!(loc.fits().iter().any(|f| f.surprising), "seed {seed}");
        caught.push(seed);
    }
    assert!(caught.len() >= 4, "caught on seeds {caught:?} of 1..=6");
    let seed = caught[0];
    // Without a budget, the held-back subtask still ends.
    let mut unbounded = task.clone();
    if let Some(s) = unbounded.subtasks.get_mut(1) {
        s.stop.max_contacts = None;
        s.stop.max_sweeps = None;
    }
    let loc = run(&unbounded, seed);
    assert_eq!(loc.finish_reason(), Some(FinishReason::Inconsistent));
    assert!(loc.total_sweeps() < 100, "{}", loc.total_sweeps());
    // Without the gate (the paper's stop rule) the same evidence is reported converged.
    task.consistency.gate = false;
    let loc = run(&task, seed);
    assert!(!loc.consistency().consistent);
    assert_ne!(loc.finish_reason(), Some(FinishReason::Inconsistent));
}

/// A spurious stop in free space: the travelled sweep stops short of where it would meet
/// the object, with a contact just ahead of the tip, normal against the motion.
fn spurious(a: &GuardedSweep, at: f64) -> Observation {
    let s = a.sweep;
    let stop = s.start() + (s.end() - s.start()) * at;
    let u = s.direction();
    Observation::contact(
        s.with_end(stop).unwrap(),
        Contact::new(stop + 0.0125 * u, Some(-u)).unwrap(),
    )
}

#[test]
fn the_collapse_guard_reseeds_and_goes_on() {
    let truth = Pose2::new(0.62, 0.41, 0.7).unwrap();
    let shape = rect();
    let task = TaskSpec::paper_rectangle(3000, false).unwrap();
    let mut loc = Localizer::new(&task, &shape, table(), 5).unwrap();
    drive_into_s2(&mut loc, &truth, 2);
    let a = loc.next_action().unwrap();
    // Stop 5 % into the sweep, far outside the object.
    let fake = spurious(&a, 0.05);
    loc.observe(&fake).unwrap();
    assert_eq!(
        loc.count_events(EventKind::Collapse),
        1,
        "{:?}",
        loc.events()
    );
    assert_eq!(loc.consistency().collapses, 1);
    let last = loc.fits().last().unwrap();
    assert!(last.surprise > task.consistency.collapse_surprise && last.surprising);
    // The re-seeded belief kept the true contacts and dropped the spurious one.
    assert!(loc.consistency().consistent, "{:?}", loc.consistency());
    while let Some(a) = loc.next_action() {
        loc.observe(&execute(&a, &shape, &truth, 0.0)).unwrap();
    }
    let e = loc.estimate();
    assert!((e.x - truth.x).hypot(e.y - truth.y) < 0.005, "{e:?}");
    // Reproducible.
    let mut again = Localizer::new(&task, &shape, table(), 5).unwrap();
    drive_into_s2(&mut again, &truth, 2);
    let a = again.next_action().unwrap();
    again.observe(&spurious(&a, 0.05)).unwrap();
    while let Some(a) = again.next_action() {
        again.observe(&execute(&a, &shape, &truth, 0.0)).unwrap();
    }
    assert_eq!(again.estimate(), e);
}

#[test]
fn with_collapse_error_the_paper_filter_refuses_or_locks_on() {
    let truth = Pose2::new(0.62, 0.41, 0.7).unwrap();
    let shape = rect();
    // The paper's filter: the linear no-contact model makes a sweep through every particle
    // rule them all out.
    let task = TaskSpec::paper_rectangle(3000, true).unwrap();
    assert_eq!(task.consistency.collapse, CollapsePolicy::Error);
    let mut loc = Localizer::new(&task, &shape, table(), 5).unwrap();
    drive_into_s2(&mut loc, &truth, 2);
    let a = loc.next_action().unwrap();
    let fake = spurious(&a, 0.05);
    loc.observe(&fake).unwrap();
    // Taken as it comes: no collapse event, and the diagnostic sees the damage.
    assert_eq!(loc.count_events(EventKind::Collapse), 0);
    assert!(loc.fits().last().unwrap().surprising);
    // A free sweep right through the belief, which no particle explains.
    let through = |loc: &Localizer| {
        let e = loc.estimate();
        Sweep::new(
            Point2::new(e.x - 0.3, e.y),
            Point2::new(e.x + 0.3, e.y),
            0.0125,
        )
        .unwrap()
    };
    let mut paper = task.clone();
    paper.checks = ObservationChecks::off();
    let mut loc = Localizer::new(&paper, &shape, table(), 5).unwrap();
    drive_into_s2(&mut loc, &truth, 1);
    loc.observe(&Observation::free(through(&loc))).unwrap();
    assert_eq!(loc.count_events(EventKind::Collapse), 0);
    // ddafs's filter with the guard and a sharp exponential no-contact model (A0 = 0.1 x
    // 2 r sigma_P, so that a free sweep through the whole cloud rules every particle out):
    // re-seeded, no error.
    let mut guarded = TaskSpec::paper_rectangle(3000, false).unwrap();
    guarded.checks = ObservationChecks::off();
    for s in &mut guarded.subtasks {
        if let ddafs_core::task::EstimatorSpec::Particles { no_contact, .. } = &mut s.estimator {
            *no_contact = ddafs_core::task::NoContactSpec::Exponential(0.1);
        }
    }
    let mut loc = Localizer::new(&guarded, &shape, table(), 5).unwrap();
    drive_into_s2(&mut loc, &truth, 1);
    let sw = through(&loc);
    loc.observe(&Observation::free(sw)).unwrap();
    assert_eq!(
        loc.count_events(EventKind::Collapse),
        1,
        "{:?}",
        loc.events()
    );
    let ev = loc
        .events()
        .iter()
        .find(|e| e.kind == EventKind::Collapse)
        .unwrap();
    assert!(ev.message.contains("re-seeded"), "{}", ev.message);
    // Drawn at the cap; the task's adaptive count keeps it (its floor, 4000, is above).
    assert_eq!(loc.particles().unwrap().len(), 3000);
}
