//! The single 6-DOF stage (issue 12's baseline, `single-6dof`) through the public API: the
//! task validates and builds; its prior spans the table; it sweeps S1's raster until its
//! first contact with the object and then probes features; it runs to its end against
//! the exact in-test sensor (tests/plate/mod.rs), reproducibly from the seed and on one or
//! two threads; a checkpoint restores it mid-run; bad `explore` values name the field.

#[allow(dead_code)]
mod plate;
use plate::{sense, table, v_block};

use std::f64::consts::PI;

use ddafs_core::geometry::Pose3;
use ddafs_core::planning::RasterPolicy;
use ddafs_core::task::{
    EventKind, Exploration, FinishReason, Localizer3, PolicySpec, PLATE_6DOF_TOML, SINGLE_6DOF_TOML,
};
use ddafs_core::TaskSpec;

// ---------------------------------------------------------------------------------------
// Helpers.

/// `text` with `from` replaced by `to`; `from` must occur exactly once.
fn edit(text: &str, from: &str, to: &str) -> String {
    assert_eq!(text.matches(from).count(), 1, "{from:?} must occur once");
    text.replacen(from, to, 1)
}

/// The single-stage task with `n` particles instead of 16 000 (for the dev profile).
fn small_text(n: usize) -> String {
    edit(SINGLE_6DOF_TOML, "count = 16000,", &format!("count = {n},"))
}

fn small(n: usize) -> TaskSpec {
    TaskSpec::from_toml_str(&small_text(n)).unwrap()
}

fn err_of(text: &str) -> String {
    match TaskSpec::from_toml_str(text) {
        Ok(t) => panic!("the task was accepted: {t:?}"),
        Err(e) => e.to_string(),
    }
}

/// The V-block off the table's centre, the plate slightly raised and tilted.
fn truth() -> Pose3 {
    Pose3::new(
        0.33,
        0.52,
        0.004,
        1f64.to_radians(),
        (-1.0f64).to_radians(),
        0.3,
    )
    .unwrap()
}

/// One step against the exact sensor: plan, sense, observe. False once the task ended.
fn step(loc: &mut Localizer3, truth: &Pose3) -> bool {
    let Some(a) = loc.next_action() else {
        return false;
    };
    let obs = sense(loc.mesh(), &truth.to_isometry(), &table(), &a.sweep);
    loc.observe(&obs).unwrap();
    true
}

/// Everything observable of the state, bit for bit where it is a number.
fn state(loc: &Localizer3) -> String {
    let bits = loc.estimate().to_array().map(f64::to_bits);
    let p = loc.particles3().map(|b| {
        let w: Vec<u64> = b.log_weights().iter().map(|v| v.to_bits()).collect();
        let q: Vec<[u64; 6]> = b
            .poses()
            .iter()
            .map(|p| p.to_array().map(f64::to_bits))
            .collect();
        (w, q)
    });
    format!(
        "{bits:?} {:?} {:?} {} {:?} {:?} {:?} {p:?}",
        loc.covariance(),
        loc.subtask_index(),
        loc.total_sweeps(),
        loc.finish_reason(),
        loc.events(),
        loc.pending(),
    )
}

// ---------------------------------------------------------------------------------------
// 1. The task.

#[test]
fn the_single_stage_task_validates_and_builds() {
    let t = TaskSpec::builtin("single-6dof").unwrap();
    assert_eq!(t, TaskSpec::from_toml_str(SINGLE_6DOF_TOML).unwrap());
    assert_eq!(TaskSpec::from_toml_str(&t.to_toml_string()).unwrap(), t);
    assert!(t.is_spatial());
    assert_eq!(
        (t.subtasks.len(), t.planar_count(), t.table_count()),
        (1, 0, 0)
    );
    let s = &t.subtasks[0];
    assert_eq!(
        s.policy.exploration("p").unwrap(),
        Some(Exploration::Raster)
    );
    let PolicySpec::Features { explore, .. } = &s.policy else {
        panic!("a features policy")
    };
    assert_eq!(explore.as_deref(), Some("raster"));
    // plate-6dof-arm's S3 settings with S2's 16 000 particles and the prior narrowed.
    let arm = TaskSpec::builtin("plate-6dof-arm").unwrap();
    let a = arm.subtasks.last().unwrap();
    assert_eq!(
        (t.sigma_n_deg, t.sigma_p, t.tip_radius),
        (12.0, 0.005, 0.0125)
    );
    let ddafs_core::task::EstimatorSpec::Particles6 { count, .. } = s.estimator else {
        panic!("particles-6dof")
    };
    assert_eq!(count, 16000);
    let mut same = s.estimator.clone();
    if let (
        ddafs_core::task::EstimatorSpec::Particles6 { count: c, .. },
        ddafs_core::task::EstimatorSpec::Particles6 { count: ac, .. },
    ) = (&mut same, &a.estimator)
    {
        *c = *ac;
    }
    assert_eq!(same, a.estimator);
    assert_eq!(s.motion, a.motion);
    assert_eq!(
        (s.stop.max_linear, s.stop.max_angular, s.stop.sigmas),
        (a.stop.max_linear, a.stop.max_angular, a.stop.sigmas)
    );
    assert_eq!(s.stop.min_contacts, a.stop.min_contacts);
    let r = s.prior.unwrap().ranges();
    assert!((r[0].0 + 0.01).abs() < 1e-12 && (r[0].1 - 0.01).abs() < 1e-12);
    for (lo, hi) in [r[1], r[2]] {
        assert!((lo + 2f64.to_radians()).abs() < 1e-12 && (hi - 2f64.to_radians()).abs() < 1e-12);
    }
    // The sweep budget covers the whole raster of the 0.5 × 0.8 m table for the V-block
    // (5 columns one short side apart, 9 legs) and then S3's 30.
    let mesh = v_block();
    let raster = RasterPolicy::new(table(), mesh.footprint().short_side()).unwrap();
    assert_eq!(raster.legs(), 9);
    assert!(s.stop.max_sweeps.unwrap() >= raster.legs() + a.stop.max_sweeps.unwrap());

    let loc = Localizer3::new(&t, mesh, table(), 1).unwrap();
    assert!(loc.planar().is_none());
    assert_eq!(loc.subtask_index(), 0);
    assert!(loc.particles3().is_none() && loc.covariance().is_none());
    assert!(loc.events().is_empty());
    // Before its first sweep, the estimate is the table's centre on the plate.
    let e = loc.estimate();
    assert_eq!((e.x, e.y, e.z, e.yaw), (0.25, 0.4, 0.0, 0.0));
}

#[test]
fn the_prior_spans_the_table_and_the_turn() {
    let t = TaskSpec::builtin("single-6dof").unwrap();
    let mut loc = Localizer3::new(&t, v_block(), table(), 3).unwrap();
    assert!(loc.next_action().is_some());
    let b = loc
        .particles3()
        .expect("the single stage starts at its first sweep");
    assert_eq!(b.len(), 16000);
    assert!(b.log_weights().iter().all(|w| *w == 0.0));
    let poses = b.poses();
    let span = |f: &dyn Fn(&Pose3) -> f64| {
        let lo = poses.iter().map(f).fold(f64::INFINITY, f64::min);
        let hi = poses.iter().map(f).fold(f64::NEG_INFINITY, f64::max);
        (lo, hi)
    };
    let (x0, x1) = span(&|p| p.x);
    let (y0, y1) = span(&|p| p.y);
    let (a0, a1) = span(&|p| p.yaw);
    assert!(
        (0.0..0.005).contains(&x0) && (0.495..=0.5).contains(&x1),
        "x {x0} {x1}"
    );
    assert!(
        (0.0..0.005).contains(&y0) && (0.795..=0.8).contains(&y1),
        "y {y0} {y1}"
    );
    assert!(
        (-PI..-PI + 0.01).contains(&a0) && (PI - 0.01..=PI).contains(&a1),
        "yaw {a0} {a1}"
    );
    // Uniform over x: each fifth of the table holds about a fifth of the particles.
    for k in 0..5 {
        let n = poses
            .iter()
            .filter(|p| p.x >= 0.1 * k as f64 && p.x < 0.1 * (k + 1) as f64)
            .count();
        assert!((2900..3500).contains(&n), "fifth {k}: {n}");
    }
    let (z0, z1) = span(&|p| p.z);
    let (r0, r1) = span(&|p| p.roll);
    let (p0, p1) = span(&|p| p.pitch);
    let two = 2f64.to_radians();
    assert!(
        z0 >= -0.01 && z1 <= 0.01 && z0 < -0.0099 && z1 > 0.0099,
        "z {z0} {z1}"
    );
    for (lo, hi) in [(r0, r1), (p0, p1)] {
        assert!(lo >= -two - 1e-12 && hi <= two + 1e-12 && lo < -0.99 * two && hi > 0.99 * two);
    }
    // The start is an event naming the count.
    let ev = loc.events();
    assert_eq!(ev.len(), 1);
    assert_eq!(ev[0].kind, EventKind::Start);
    assert!(
        ev[0].message.contains("16000 particles"),
        "{}",
        ev[0].message
    );

    // Drawn from the seed: the same seed draws the same particles, another seed others.
    let mut again = Localizer3::new(&t, v_block(), table(), 3).unwrap();
    again.next_action();
    assert_eq!(again.particles3().unwrap().poses(), poses);
    let mut other = Localizer3::new(&t, v_block(), table(), 4).unwrap();
    other.next_action();
    assert_ne!(other.particles3().unwrap().poses(), poses);

    // An initial_region narrows x and y to it.
    let text = format!("initial_region = [0.1, 0.2, 0.3, 0.5]\n{SINGLE_6DOF_TOML}");
    let t = TaskSpec::from_toml_str(&text).unwrap();
    let mut loc = Localizer3::new(&t, v_block(), table(), 3).unwrap();
    let first = loc.next_action().unwrap();
    let poses = loc.particles3().unwrap().poses();
    assert!(poses
        .iter()
        .all(|p| (0.1..=0.3).contains(&p.x) && (0.2..=0.5).contains(&p.y)));
    // The raster covers the region only: its first leg along x = 0.15 from y = 0.2.
    assert!((first.sweep.start().x - 0.15).abs() < 1e-12, "{first:?}");
    assert_eq!((first.sweep.start().y, first.sweep.end().y), (0.2, 0.5));
}

// ---------------------------------------------------------------------------------------
// 2. The policy: the raster until the first contact, then the features.

#[test]
fn the_raster_runs_until_the_first_contact_then_the_features() {
    let mesh = v_block();
    let mut loc = Localizer3::new(&small(400), mesh.clone(), table(), 5).unwrap();
    let mut raster = RasterPolicy::new(table(), mesh.footprint().short_side()).unwrap();
    let h = 0.5 * mesh.height();
    let iso = truth().to_isometry();
    let mut legs = 0;
    loop {
        let a = loc.next_action().unwrap();
        assert!(loc.is_exploring());
        assert!(loc.s3_choice(None).is_none());
        // S1's raster leg at the planar sweep height over the (untouched) plate.
        let leg = raster.peek(a.sweep.radius()).unwrap();
        let (s, e) = (a.sweep.start(), a.sweep.end());
        assert!((s.x - leg.start().x).abs() < 1e-12 && (s.y - leg.start().y).abs() < 1e-12);
        assert!((e.x - leg.end().x).abs() < 1e-12 && (e.y - leg.end().y).abs() < 1e-12);
        assert!((s.z - h).abs() < 1e-12 && (e.z - h).abs() < 1e-12, "{a:?}");
        let obs = sense(&mesh, &iso, &table(), &a.sweep);
        let before = loc.particles3().unwrap().log_weights().to_vec();
        loc.observe(&obs).unwrap();
        legs += 1;
        // Every raster sweep weighs the 6-DOF particles, free ones included.
        assert_ne!(loc.particles3().unwrap().log_weights(), &before[..]);
        raster.advance();
        if let Some(c) = obs.contact {
            // The object's side, not the plate.
            assert!(c.normal().unwrap().z.abs() < 0.5, "{c:?}");
            break;
        }
        assert!(legs < raster.legs(), "the raster missed the object");
    }
    // The V-block at x = 0.33 is first met by the third or fourth column.
    assert!(legs >= 5, "{legs} legs");
    assert!(!loc.is_exploring());
    let ev = loc.events();
    let switch = ev.last().unwrap();
    assert_eq!(switch.kind, EventKind::Switch);
    assert_eq!(switch.sweep, legs);
    // Then the features of the estimate: the information-free open-loop order, probes
    // that are not the raster's next leg.
    let next = loc.next_action().unwrap();
    let leg = raster.peek(next.sweep.radius());
    assert!(
        leg.is_none_or(|l| (l.start().x - next.sweep.start().x).abs() > 1e-9
            || (l.end().y - next.sweep.end().y).abs() > 1e-9
            || (next.sweep.start().z - h).abs() > 1e-9)
    );
}

#[test]
fn without_explore_the_features_are_probed_from_the_first_sweep() {
    let text = edit(&small_text(300), ", explore = \"raster\"", "");
    let t = TaskSpec::from_toml_str(&text).unwrap();
    assert_eq!(t.subtasks[0].policy.exploration("p").unwrap(), None);
    let mesh = v_block();
    let mut loc = Localizer3::new(&t, mesh.clone(), table(), 5).unwrap();
    let a = loc.next_action().unwrap();
    assert!(!loc.is_exploring());
    let leg = RasterPolicy::new(table(), mesh.footprint().short_side())
        .unwrap()
        .peek(a.sweep.radius())
        .unwrap();
    assert_ne!(a.sweep.start().x, leg.start().x);
    assert!(loc.events()[0].message.contains("from the first sweep"));
}

#[test]
fn a_raster_that_touches_nothing_ends_not_found_after_its_legs() {
    let mut loc = Localizer3::new(&small(200), v_block(), table(), 2).unwrap();
    let mut n = 0;
    while let Some(a) = loc.next_action() {
        loc.observe(&ddafs_core::task::Observation3::free(a.sweep))
            .unwrap();
        n += 1;
        assert!(n <= 9);
    }
    assert_eq!(n, 9);
    assert_eq!(loc.finish_reason(), Some(FinishReason::NotFound));
    assert_eq!(loc.events().last().unwrap().kind, EventKind::NotFound);
}

// ---------------------------------------------------------------------------------------
// 3. End to end, reproducibility, checkpoints.

/// Runs the single stage with `n` particles and `seed` to its end; its final state and
/// the number of sweeps.
fn run(n: usize, seed: u64) -> (Localizer3, usize) {
    let mut loc = Localizer3::new(&small(n), v_block(), table(), seed).unwrap();
    let mut k = 0;
    while step(&mut loc, &truth()) {
        k += 1;
        assert!(k <= 45, "past the sweep budget");
    }
    (loc, k)
}

#[test]
fn it_runs_to_its_end_reproducibly_on_one_and_two_threads() {
    let t0 = std::time::Instant::now();
    let (a, k) = run(500, 11);
    let reason = a.finish_reason().unwrap();
    let (e, t) = (a.estimate(), truth());
    eprintln!(
        "single stage, 500 particles: {reason:?} after {k} sweeps in {:?}, {:.1} mm and {:.1}° of yaw off",
        t0.elapsed(),
        1e3 * ((e.x - t.x).powi(2) + (e.y - t.y).powi(2) + (e.z - t.z).powi(2)).sqrt(),
        ddafs_core::math::wrap_angle(e.yaw - t.yaw).to_degrees()
    );
    assert!(
        matches!(reason, FinishReason::Converged | FinishReason::SweepBudget),
        "{reason:?}: {:?}",
        a.events()
    );
    assert!(a.covariance().is_some() && a.pending().is_none());
    // The same seed, on one thread and on two: the same run, bit for bit.
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let (b, kb) = pool.install(|| run(500, 11));
        assert_eq!(kb, k, "{threads} threads");
        assert_eq!(state(&b), state(&a), "{threads} threads");
    }
    // Another seed, another run.
    let (c, _) = run(500, 12);
    assert_ne!(state(&c), state(&a));
}

#[test]
fn the_annealed_stage_runs_its_stages_reproducibly_on_one_and_two_threads() {
    let text = edit(
        &small_text(500),
        "move_steps = 1 }",
        "move_steps = 1, anneal = { ess = 0.5, max_stages = 8 } }",
    );
    let task = TaskSpec::from_toml_str(&text).unwrap();
    let run = || {
        let mut loc = Localizer3::new(&task, v_block(), table(), 11).unwrap();
        let mut k = 0;
        while step(&mut loc, &truth()) {
            k += 1;
            assert!(k <= 45, "past the sweep budget");
        }
        loc
    };
    let a = run();
    let staged: Vec<String> = a
        .events()
        .iter()
        .map(|e| e.message.clone())
        .filter(|m| m.starts_with("annealed update in"))
        .collect();
    eprintln!("{:?}: {staged:?}", a.finish_reason());
    assert!(
        !staged.is_empty(),
        "no sweep was annealed: {:?}",
        a.events()
    );
    assert!(a.finish_reason().is_some());
    // Annealing changes the run: the plain stage with the same seed differs.
    let (plain, _) = run_plain();
    assert_ne!(state(&plain), state(&a));
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let b = pool.install(run);
        assert_eq!(state(&b), state(&a), "{threads} threads");
    }
}

fn run_plain() -> (Localizer3, usize) {
    run(500, 11)
}

#[test]
fn a_checkpoint_restores_and_continues_identically() {
    let mut loc = Localizer3::new(&small(300), v_block(), table(), 7).unwrap();
    let resume = |loc: &Localizer3| {
        let mut back = Localizer3::restore(&loc.checkpoint().unwrap()).unwrap();
        assert_eq!(state(&back), state(loc));
        // Both go on the same way to the end.
        let mut orig = loc.clone();
        while step(&mut orig, &truth()) {
            assert!(step(&mut back, &truth()));
            assert_eq!(state(&back), state(&orig));
        }
        assert!(!step(&mut back, &truth()));
        assert_eq!(state(&back), state(&orig));
    };
    // Before anything, two raster legs in (nothing pending), mid-leg (one pending), after
    // the switch to the features.
    resume(&loc);
    step(&mut loc, &truth());
    step(&mut loc, &truth());
    assert!(loc.is_exploring());
    resume(&loc);
    loc.next_action();
    assert!(loc.pending().is_some());
    resume(&loc);
    while loc.is_exploring() {
        step(&mut loc, &truth());
    }
    step(&mut loc, &truth());
    assert!(!loc.is_done());
    resume(&loc);
}

// ---------------------------------------------------------------------------------------
// 4. Validation.

#[test]
fn a_bad_explore_names_the_field() {
    let bad = edit(
        SINGLE_6DOF_TOML,
        "explore = \"raster\" }",
        "explore = \"spiral\" }",
    );
    let e = err_of(&bad);
    assert!(
        e.contains("subtasks[0].policy.explore")
            && e.contains("\"spiral\"")
            && e.contains("\"raster\""),
        "{e}"
    );
    // Not a string.
    let e = err_of(&edit(
        SINGLE_6DOF_TOML,
        "explore = \"raster\" }",
        "explore = 3 }",
    ));
    assert!(e.contains("explore"), "{e}");
    // On the mesh subtask after S2: refused, naming it.
    let chain = edit(
        PLATE_6DOF_TOML,
        "policy = { kind = \"features\", standoff = 0.02, depth = 0.03 }",
        "policy = { kind = \"features\", standoff = 0.02, depth = 0.03, explore = \"raster\" }",
    );
    let e = err_of(&chain);
    assert!(
        e.contains("subtasks[2].policy.explore") && e.contains("single-stage"),
        "{e}"
    );
    // After the table's subtasks, the index counts them.
    let human = ddafs_core::task::HUMAN_EXPERIMENT_TOML;
    let parts: Vec<&str> = human.split("[[subtasks]]").collect();
    let tables = TaskSpec::builtin("human-experiment").unwrap().table_count();
    assert_eq!(tables, 3);
    let mesh_part = parts.last().unwrap();
    let single = format!(
        "{}[[subtasks]]{mesh_part}",
        parts[..=tables].join("[[subtasks]]")
    );
    let ok = TaskSpec::from_toml_str(&single).unwrap();
    assert_eq!((ok.table_count(), ok.planar_count()), (tables, 0));
    let field = format!("subtasks[{tables}].policy.explore");
    let bad = single.replacen(
        "kind = \"features\",",
        "kind = \"features\", explore = \"spiral\",",
        1,
    );
    assert_ne!(bad, single);
    let e = err_of(&bad);
    assert!(e.contains(&field), "{e}");
    // A grid alone before the mesh subtask stays refused.
    let grid = PLATE_6DOF_TOML.split("[[subtasks]]").collect::<Vec<_>>();
    let e = err_of(&format!(
        "{}[[subtasks]]{}[[subtasks]]{}",
        grid[0], grid[1], grid[3]
    ));
    assert!(
        e.contains("subtasks[1]") && e.contains("single 6-DOF stage"),
        "{e}"
    );
}

#[test]
fn a_raster_leg_that_touches_the_plate_runs_again_lifted() {
    // The plate raised 10 mm and tilted 2° in roll and pitch (the prior's edges), rising
    // towards the raster's first column: the plate there is higher than the planar sweep.
    let truth = Pose3::new(
        0.42,
        0.70,
        0.01,
        (-2f64).to_radians(),
        2f64.to_radians(),
        0.2,
    )
    .unwrap();
    let mesh = v_block();
    let mut loc = Localizer3::new(&small(300), mesh.clone(), table(), 9).unwrap();
    let iso = truth.to_isometry();
    let (mut touches, mut k) = (0, 0);
    while loc.is_exploring() || k == 0 {
        let a = loc.next_action().unwrap();
        let obs = sense(&mesh, &iso, &table(), &a.sweep);
        let plate = obs.contact.filter(|c| c.normal().unwrap().z > 0.7);
        let before = loc.plate().points().len();
        let weights = loc.particles3().map(|b| b.log_weights().to_vec());
        loc.observe(&obs).unwrap();
        k += 1;
        assert!(k < 40 && !loc.is_done(), "{:?}", loc.events());
        if let Some(c) = plate {
            touches += 1;
            // Refitted, and the same leg planned again, higher where it touched.
            assert_eq!(loc.plate().points().len(), before + 1);
            let again = loc.next_action().unwrap();
            let (s0, e0) = (a.sweep.start(), a.sweep.end());
            let (s1, e1) = (again.sweep.start(), again.sweep.end());
            assert_eq!((s0.x, s0.y, e0.x, e0.y), (s1.x, s1.y, e1.x, e1.y));
            let p = c.point();
            let lift = |s: &ddafs_core::geometry::Point3, e: &ddafs_core::geometry::Point3| {
                let t = ((p.x - s.x) * (e.x - s.x) + (p.y - s.y) * (e.y - s.y))
                    / ((e.x - s.x).powi(2) + (e.y - s.y).powi(2));
                s.z + t * (e.z - s.z)
            };
            assert!(lift(&s1, &e1) > lift(&s0, &e0) + 1e-4);
            // The touch weighed the 6-DOF particles (the plate is in their model), and
            // it is no first contact with the object: the raster goes on.
            assert_ne!(
                weights.as_deref(),
                loc.particles3().map(|b| b.log_weights())
            );
            assert!(loc.is_exploring());
        }
    }
    assert!(touches >= 1, "the plate was never touched");
    eprintln!("{touches} plate touches, the object met at sweep {k}");
}
