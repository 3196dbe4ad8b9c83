//! Re-probing (`[reprobe]`): a contact is confirmed by a second sweep before the belief
//! takes it; a transient is found out and taken as free travel.

use ddafs_core::prelude::*;
use ddafs_core::task::{EventKind, ReprobeSpec};

mod common;
use common::execute;

fn rect() -> ConvexPolygon {
    ConvexPolygon::rectangle(0.25, 0.15).unwrap()
}

fn table() -> Bounds {
    Bounds::new(0.0, 0.0, 1.0, 1.0).unwrap()
}

fn task(reprobe: ReprobeSpec) -> TaskSpec {
    let mut t = TaskSpec::paper_rectangle(3000, false).unwrap();
    t.reprobe = reprobe;
    t.validate().unwrap();
    t
}

/// A spurious stop `at` (a fraction) along the planned sweep: a contact just ahead of the
/// tip, its normal against the motion, where there is no object.
fn spurious(a: &GuardedSweep, at: f64) -> Observation {
    let s = a.sweep;
    let stop = s.start() + (s.end() - s.start()) * at;
    let u = s.direction();
    Observation::contact(
        s.with_end(stop).unwrap(),
        Contact::new(stop + 0.0125 * u, Some(-u)).unwrap(),
    )
}

/// A fault: what the robot reports instead of the true outcome of an action.
type Fault<'a> = &'a dyn Fn(&GuardedSweep) -> Observation;

/// Runs the task against the exact robot, replacing observation `k` (counting from 0) by
/// `fault(action)` when given.
fn run(loc: &mut Localizer, truth: &Pose2, fault: Option<(usize, Fault<'_>)>) -> Vec<GuardedSweep> {
    let shape = rect();
    let mut actions = Vec::new();
    let mut k = 0;
    while let Some(a) = loc.next_action() {
        actions.push(a);
        let obs = match fault {
            Some((at, f)) if at == k => f(&a),
            _ => execute(&a, &shape, truth, 0.0),
        };
        loc.observe(&obs).unwrap();
        k += 1;
    }
    actions
}

/// Runs S1's raster against the exact robot until its first contact.
fn raster_to_first_contact(loc: &mut Localizer, truth: &Pose2) {
    let shape = rect();
    loop {
        let a = loc.next_action().unwrap();
        let obs = execute(&a, &shape, truth, 0.0);
        loc.observe(&obs).unwrap();
        if obs.contact.is_some() {
            return;
        }
    }
}

#[test]
fn the_hand_off_contact_is_confirmed_and_both_contacts_count() {
    let truth = Pose2::new(0.62, 0.41, 0.7).unwrap();
    let shape = rect();
    let mut loc = Localizer::new(&task(ReprobeSpec::on()), &shape, table(), 3).unwrap();
    // The raster until the first contact: held, not handed off.
    raster_to_first_contact(&mut loc, &truth);
    assert!(loc.confirming());
    assert!(matches!(loc.subtask(), SubtaskState::Running { index: 0 }));
    assert_eq!(loc.count_events(EventKind::Reprobe), 1);
    let confirm = loc.next_action().unwrap();
    assert_eq!(loc.pending(), Some(confirm));
    let obs = execute(&confirm, &shape, &truth, 0.0);
    assert!(
        obs.contact.is_some(),
        "the confirmation meets the object again"
    );
    loc.observe(&obs).unwrap();
    assert!(!loc.confirming());
    assert_eq!(loc.count_events(EventKind::Confirmed), 1);
    assert!(matches!(loc.subtask(), SubtaskState::Running { index: 1 }));
    // S2 holds both contacts: the hand-off's and the confirmation's.
    assert_eq!(loc.consistency().contacts, 2, "{:?}", loc.consistency());
    run(&mut loc, &truth, None);
    let e = loc.estimate();
    assert!((e.x - truth.x).hypot(e.y - truth.y) < 0.005, "{e:?}");
}

#[test]
fn a_spurious_stop_in_the_raster_is_run_through_and_the_leg_resumes() {
    let truth = Pose2::new(0.62, 0.41, 0.7).unwrap();
    let shape = rect();
    // Without re-probing, a spike on the first raster leg hands off to where there is
    // no object.
    let fault = |a: &GuardedSweep| spurious(a, 0.3);
    let mut paper = Localizer::new(&task(ReprobeSpec::paper()), &shape, table(), 3).unwrap();
    let a = paper.next_action().unwrap();
    paper.observe(&fault(&a)).unwrap();
    assert!(matches!(
        paper.subtask(),
        SubtaskState::Running { index: 1 }
    ));

    let mut loc = Localizer::new(&task(ReprobeSpec::on()), &shape, table(), 3).unwrap();
    let first = loc.next_action().unwrap();
    loc.observe(&fault(&first)).unwrap();
    assert!(loc.confirming());
    let confirm = loc.next_action().unwrap();
    // Along the same line, through the stop.
    let stop = first.sweep.start() + (first.sweep.end() - first.sweep.start()) * 0.3;
    assert!(first.sweep.distance_to_axis(&confirm.sweep.start()) < 1e-9);
    assert!(first.sweep.distance_to_axis(&confirm.sweep.end()) < 1e-9);
    let u = first.sweep.direction();
    assert!((confirm.sweep.start() - stop).dot(&u) < -0.02);
    assert!((confirm.sweep.end() - stop).dot(&u) > 0.02);
    let obs = execute(&confirm, &shape, &truth, 0.0);
    assert!(obs.contact.is_none());
    loc.observe(&obs).unwrap();
    assert_eq!(loc.count_events(EventKind::Spurious), 1);
    assert!(matches!(loc.subtask(), SubtaskState::Running { index: 0 }));
    // The leg goes on from where the confirmation ended, to the leg's planned end.
    let next = loc.next_action().unwrap();
    assert_eq!(next.sweep.start(), confirm.sweep.end());
    assert_eq!(next.sweep.end(), first.sweep.end());
    // Both sweeps were free travel: the grid ruled out what they covered.
    let g = loc.grid().unwrap();
    let p = g.probabilities();
    let c = g.centers();
    let near = (0..p.len())
        .filter(|&i| first.sweep.distance_to_axis(&Point2::new(c[i][0], c[i][1])) < 0.01)
        .filter(|&i| {
            (Point2::new(c[i][0], c[i][1]) - first.sweep.start()).dot(&u)
                < 0.3 * first.sweep.length()
        })
        .map(|i| p[i])
        .fold(0.0, f64::max);
    assert!(
        near < 1e-3 * p.iter().cloned().fold(0.0, f64::max),
        "{near}"
    );
    run(&mut loc, &truth, None);
    let e = loc.estimate();
    assert!((e.x - truth.x).hypot(e.y - truth.y) < 0.005, "{e:?}");
}

#[test]
fn a_confirmation_that_stops_elsewhere_is_held_in_turn_up_to_max_attempts() {
    let shape = rect();
    let spec = ReprobeSpec {
        max_attempts: 2,
        ..ReprobeSpec::on()
    };
    let mut loc = Localizer::new(&task(spec), &shape, table(), 3).unwrap();
    let first = loc.next_action().unwrap();
    loc.observe(&spurious(&first, 0.5)).unwrap();
    // The confirmation stops early too (another transient).
    let c1 = loc.next_action().unwrap();
    loc.observe(&spurious(&c1, 0.1)).unwrap();
    assert!(loc.confirming(), "{:?}", loc.events());
    assert_eq!(loc.count_events(EventKind::Reprobe), 2);
    let c2 = loc.next_action().unwrap();
    assert_ne!(c1, c2);
    // And again, away from the held stop: after two confirmation sweeps the latest
    // contact is taken unconfirmed.
    loc.observe(&spurious(&c2, 0.9)).unwrap();
    assert!(!loc.confirming());
    assert_eq!(loc.count_events(EventKind::Reprobe), 3);
    assert!(matches!(loc.subtask(), SubtaskState::Running { index: 1 }));
    assert_eq!(loc.total_sweeps(), 3, "{:?}", loc.events());
}

#[test]
fn a_blocked_confirmation_takes_the_contact() {
    let truth = Pose2::new(0.62, 0.41, 0.7).unwrap();
    let shape = rect();
    let mut loc = Localizer::new(&task(ReprobeSpec::on()), &shape, table(), 3).unwrap();
    raster_to_first_contact(&mut loc, &truth);
    let c = loc.next_action().unwrap();
    loc.observe(&Observation {
        travelled: Sweep::disc(c.sweep.start(), c.sweep.radius()).unwrap(),
        contact: None,
        blocked: true,
    })
    .unwrap();
    assert_eq!(loc.count_events(EventKind::Confirmed), 1);
    assert!(matches!(loc.subtask(), SubtaskState::Running { index: 1 }));
    assert_eq!(loc.consistency().contacts, 1);
}

#[test]
fn a_surprising_s2_contact_is_reprobed_and_an_expected_one_is_not() {
    let truth = Pose2::new(0.62, 0.41, 0.7).unwrap();
    let shape = rect();
    let spec = ReprobeSpec {
        first_contact: false,
        ..ReprobeSpec::on()
    };
    let mut loc = Localizer::new(&task(spec), &shape, table(), 7).unwrap();
    // Into S2 with no re-probe of the hand-off contact.
    while matches!(loc.subtask(), SubtaskState::Running { index: 0 }) {
        let a = loc.next_action().unwrap();
        loc.observe(&execute(&a, &shape, &truth, 0.0)).unwrap();
    }
    assert_eq!(loc.count_events(EventKind::Reprobe), 0);
    // Two true contacts: expected enough to be taken at once.
    let mut taken = 0;
    while taken < 2 {
        let a = loc.next_action().unwrap();
        let obs = execute(&a, &shape, &truth, 0.0);
        loc.observe(&obs).unwrap();
        taken += usize::from(obs.contact.is_some());
    }
    let before = loc.consistency().contacts;
    assert_eq!(
        loc.count_events(EventKind::Reprobe),
        0,
        "{:?}",
        loc.events()
    );
    // A spike early in the next sweep, far from every particle: held, and found out.
    let a = loc.next_action().unwrap();
    let estimate = loc.estimate();
    loc.observe(&spurious(&a, 0.02)).unwrap();
    assert!(loc.confirming());
    assert_eq!(
        loc.estimate(),
        estimate,
        "the belief is untouched while held"
    );
    let c = loc.next_action().unwrap();
    loc.observe(&execute(&c, &shape, &truth, 0.0)).unwrap();
    assert_eq!(loc.count_events(EventKind::Spurious), 1);
    assert_eq!(loc.consistency().contacts, before);
    assert_eq!(loc.count_events(EventKind::Collapse), 0);
    run(&mut loc, &truth, None);
    let e = loc.estimate();
    assert!((e.x - truth.x).hypot(e.y - truth.y) < 0.005, "{e:?}");
}

#[test]
fn reprobing_is_reproducible_and_a_clone_goes_on_identically() {
    let truth = Pose2::new(0.3, 0.7, 2.0).unwrap();
    let shape = rect();
    let fault = |a: &GuardedSweep| spurious(a, 0.4);
    let t = task(ReprobeSpec::on());
    let mut a = Localizer::new(&t, &shape, table(), 11).unwrap();
    let mut b = Localizer::new(&t, &shape, table(), 11).unwrap();
    let sa = run(&mut a, &truth, Some((1, &fault)));
    // A clone taken mid-way plans and estimates as the original does.
    let step = b.next_action().unwrap();
    b.observe(&execute(&step, &shape, &truth, 0.0)).unwrap();
    let step = b.next_action().unwrap();
    b.observe(&fault(&step)).unwrap();
    let mut c = b.clone();
    let sb = run(&mut b, &truth, None);
    let sc = run(&mut c, &truth, None);
    assert_eq!(sa[2..], sb[..]);
    assert_eq!(sb, sc);
    assert_eq!(a.estimate(), b.estimate());
    assert_eq!(b.estimate(), c.estimate());
}

#[test]
fn bad_reprobe_settings_in_a_task_file_name_the_field() {
    let text = format!(
        "{}\n[reprobe]\nfirst_contact = true\ntolerance = 0.05\novershoot = 0.02\n",
        ddafs_core::task::PAPER_RECTANGLE_TOML
    );
    let e = TaskSpec::from_toml_str(&text).unwrap_err().to_string();
    assert!(e.contains("reprobe.overshoot"), "{e}");
    let text = format!(
        "{}\n[reprobe]\nfirst_contac = true\n",
        ddafs_core::task::PAPER_RECTANGLE_TOML
    );
    let e = TaskSpec::from_toml_str(&text).unwrap_err().to_string();
    assert!(e.contains("first_contac"), "{e}");
    // The arm task turns it on; the paper's task leaves it off.
    assert!(TaskSpec::arm_rectangle(2000, false)
        .unwrap()
        .reprobe
        .enabled());
    assert!(!TaskSpec::paper_rectangle(2000, false)
        .unwrap()
        .reprobe
        .enabled());
    assert!(!TaskSpec::arm_rectangle(2000, true)
        .unwrap()
        .reprobe
        .enabled());
}
