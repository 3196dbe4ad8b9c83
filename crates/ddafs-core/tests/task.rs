//! Task specs from TOML and the Localizer driven by a hand-written robot.

use ddafs_core::prelude::*;
use ddafs_core::task::{EstimatorSpec, Handoff, PAPER_RECTANGLE_FIXED_TOML, PAPER_RECTANGLE_TOML};

mod common;

fn err_of(text: &str) -> String {
    TaskSpec::from_toml_str(text).unwrap_err().to_string()
}

#[test]
fn the_paper_task_parses_and_round_trips() {
    let t = TaskSpec::from_toml_str(PAPER_RECTANGLE_TOML).unwrap();
    assert_eq!(t.subtasks.len(), 2);
    assert_eq!(t.subtasks[0].name, "S1");
    let back = TaskSpec::from_toml_str(&t.to_toml_string()).unwrap();
    assert_eq!(back, t);
    let ddafs = TaskSpec::paper_rectangle(3000, false).unwrap();
    match &ddafs.subtasks[1].estimator {
        EstimatorSpec::Particles {
            count,
            handoff,
            no_contact,
            ..
        } => {
            assert_eq!(*count, 3000);
            assert_eq!(*handoff, Handoff::Contact);
            assert!(matches!(
                no_contact,
                ddafs_core::task::NoContactSpec::Exponential(_)
            ));
        }
        other => panic!("{other:?}"),
    }
    let paper = TaskSpec::paper_rectangle(2000, true).unwrap();
    match &paper.subtasks[1].estimator {
        EstimatorSpec::Particles {
            count,
            handoff,
            no_contact,
            vertex_normals,
            stop_sigma,
            resampling,
            ..
        } => {
            assert!(!vertex_normals);
            assert_eq!(*stop_sigma, None);
            assert_eq!(*no_contact, ddafs_core::task::NoContactSpec::Linear);
            assert_eq!(*count, 2000);
            assert_eq!(*handoff, Handoff::Grid);
            assert_eq!(resampling.ess_threshold, 0.0);
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn bad_task_files_name_the_field() {
    let e = err_of(&PAPER_RECTANGLE_TOML.replace("tip_radius = 0.0125", "tip_radius = -1.0"));
    assert!(e.contains("tip_radius") && e.contains("positive"), "{e}");
    let e = err_of(&PAPER_RECTANGLE_TOML.replace("sigma_p = 0.005", "sigma_p = 0.005\nbogus = 1"));
    assert!(e.contains("bogus"), "{e}");
    let e = err_of(&PAPER_RECTANGLE_TOML.replace("count = 16000", "count = 0"));
    assert!(e.contains("subtasks[1].estimator.count"), "{e}");
    let e =
        err_of(&PAPER_RECTANGLE_TOML.replace("model = \"polygon\"", "model = \"bounding-circle\""));
    assert!(e.contains("subtasks[1].model"), "{e}");
    let e = err_of(&PAPER_RECTANGLE_TOML.replace(
        "target_dofs = [\"x\", \"y\", \"yaw\"]",
        "target_dofs = [\"x\", \"z\"]",
    ));
    assert!(e.contains("target_dofs") || e.contains("z"), "{e}");
    let e = err_of(&PAPER_RECTANGLE_TOML.replace("ess_threshold = 0.5", "ess_threshold = 1.5"));
    assert!(e.contains("ess_threshold"), "{e}");
    // What the Localizer would not run as written is refused: a grid that would never hand
    // off, and a third subtask.
    let e = err_of(&PAPER_RECTANGLE_TOML.replacen(
        "trigger = \"first-contact\"",
        "trigger = \"converged\"",
        1,
    ));
    assert!(
        e.contains("subtasks[0].trigger") && e.contains("first-contact"),
        "{e}"
    );
    // The last subtask, up to the task's [consistency] section.
    let s2 = &PAPER_RECTANGLE_TOML[PAPER_RECTANGLE_TOML.rfind("[[subtasks]]").unwrap()
        ..PAPER_RECTANGLE_TOML.find("[consistency]").unwrap()];
    let e = err_of(&format!(
        "{PAPER_RECTANGLE_TOML}\n{}",
        s2.replace("\"S2\"", "\"S3\"")
    ));
    assert!(
        e.contains("subtasks")
            && e.contains("holds 3 planar subtasks")
            && e.contains("at most two"),
        "{e}"
    );
    let e = err_of(&PAPER_RECTANGLE_TOML.replace(
        "handoff = \"contact\"",
        "handoff = \"contact\", handoff_prior = \"everywhere\"",
    ));
    assert!(e.contains("everywhere") && e.contains("region"), "{e}");
    let e = err_of("name = 3");
    assert!(e.contains("name") || e.contains("string"), "{e}");
    // A spacing that does not fit the object is refused when the Localizer is built.
    let t = TaskSpec::from_toml_str(
        &PAPER_RECTANGLE_TOML.replace("short_side = 0.99", "short_side = 1.5"),
    )
    .unwrap();
    let shape = ConvexPolygon::rectangle(0.25, 0.15).unwrap();
    let table = Bounds::new(0.0, 0.0, 1.0, 1.0).unwrap();
    let e = Localizer::new(&t, &shape, table, 0)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("subtasks[0].estimator.spacing"), "{e}");
}

fn run(truth: Pose2, seed: u64, particles: usize) -> (Localizer, usize) {
    run_policy(truth, seed, particles, "open-loop")
}

fn run_policy(truth: Pose2, seed: u64, particles: usize, policy: &str) -> (Localizer, usize) {
    let shape = ConvexPolygon::rectangle(0.25, 0.15).unwrap();
    let table = Bounds::new(0.0, 0.0, 1.0, 1.0).unwrap();
    let mut task = TaskSpec::paper_rectangle(particles, false).unwrap();
    task.set_policy(policy).unwrap();
    let mut loc = Localizer::new(&task, &shape, table, seed).unwrap();
    let mut n = 0;
    while let Some(a) = loc.next_action() {
        // The same action until observed.
        assert_eq!(loc.next_action(), Some(a));
        let obs = common::execute(&a, &shape, &truth, 0.0);
        loc.observe(&obs).unwrap();
        n += 1;
        assert!(n < 200, "the loop does not end");
    }
    (loc, n)
}

#[test]
fn the_localizer_runs_s1_then_s2_to_the_truth() {
    let truth = Pose2::new(0.62, 0.41, 0.7).unwrap();
    let (mut loc, n) = run(truth, 3, 3000);
    assert_eq!(loc.subtask(), SubtaskState::Finished);
    assert!(loc.events().iter().any(|e| e.message.contains("S1 -> S2")));
    let e = loc.estimate();
    assert_eq!(e.subtask, 1);
    let yaw = e.yaw.unwrap();
    eprintln!(
        "open-loop: {:.4} mm, {:.4}°, {n} sweeps",
        (e.x - truth.x).hypot(e.y - truth.y) * 1e3,
        ddafs_core::math::wrap_to_period(yaw - truth.yaw, std::f64::consts::PI).to_degrees()
    );
    // Achieved (exact contacts, seed 3, 3000 particles): 0.94 mm, 0.38°.
    assert!((e.x - truth.x).hypot(e.y - truth.y) < 0.0025, "{e:?}");
    assert!(
        ddafs_core::math::wrap_to_period(yaw - truth.yaw, std::f64::consts::PI).abs()
            < 1f64.to_radians()
    );
    assert!(n > 4);
    assert!(loc.next_action().is_none());
    assert!(matches!(
    loc
            .observe(&Observation::free(
                Sweep::disc(Point2::new(0.1, 0.1), 0.0125).unwrap()
            ))
            ,
    Err(ddafs_core::DdafsError::InvalidArgument { name: "observation", reason, .. }) if reason.contains("the task has ended")
    ));
    // Reproducible from the seed.
    let (again, _) = run(truth, 3, 3000);
    assert_eq!(again.estimate(), e);
}

#[test]
fn an_object_off_the_region_is_not_found() {
    let shape = ConvexPolygon::rectangle(0.25, 0.15).unwrap();
    let table = Bounds::new(0.0, 0.0, 1.0, 1.0).unwrap();
    let task = TaskSpec::paper_rectangle(1000, false).unwrap();
    let mut loc = Localizer::new(&task, &shape, table, 1).unwrap();
    let mut n = 0;
    while let Some(a) = loc.next_action() {
        loc.observe(&Observation::free(a.sweep)).unwrap();
        n += 1;
    }
    assert_eq!(loc.subtask(), SubtaskState::NotFound);
    assert_eq!(n, 13);
    assert!(loc.estimate().yaw.is_none());
}

#[test]
fn the_info_policy_localises_and_reports_its_reward_terms() {
    let truth = Pose2::new(0.38, 0.57, 2.1).unwrap();
    let (loc, n) = run_policy(truth, 5, 2000, "info");
    assert_eq!(loc.subtask(), SubtaskState::Finished);
    let e = loc.estimate();
    let yaw = e.yaw.unwrap();
    eprintln!(
        "info: {:.4} mm, {:.4}°, {n} sweeps",
        (e.x - truth.x).hypot(e.y - truth.y) * 1e3,
        ddafs_core::math::wrap_to_period(yaw - truth.yaw, std::f64::consts::PI).to_degrees()
    );
    // Achieved (exact contacts, seed 5, 2000 particles): 0.67 mm, 0.07°.
    assert!((e.x - truth.x).hypot(e.y - truth.y) < 0.002, "{e:?}");
    assert!(
        ddafs_core::math::wrap_to_period(yaw - truth.yaw, std::f64::consts::PI).abs()
            < 0.2f64.to_radians()
    );
    let t = loc.last_choice().expect("the info policy chose a sweep");
    assert!(t.information > 0.0 && t.reward.is_finite(), "{t:?}");
    assert!(n < 40);
    let (again, _) = run_policy(truth, 5, 2000, "info");
    assert_eq!(again.estimate(), e);
}

#[test]
fn info_policy_settings_are_validated_by_name() {
    let info = PAPER_RECTANGLE_TOML.replace(
        "policy = { kind = \"open-loop\", standoff = { short_side = 0.7 }, depth = { bounding_radius = 2.0 } }",
        "policy = { kind = \"info\", standoff = { short_side = 0.7 }, depth = { bounding_radius = 2.0 }, offsets = [-0.25, 0.0, 0.25], angles_deg = [-20.0, 0.0, 20.0], weights = { information = 1.0, motion = 0.3, computation = 0.0 }, motion_cost = { kind = \"time\", speed = 0.1, acceleration = 0.5 } }",
    );
    assert_ne!(info, PAPER_RECTANGLE_TOML, "the policy line was replaced");
    let t = TaskSpec::from_toml_str(&info).unwrap();
    match &t.subtasks[1].policy {
        ddafs_core::task::PolicySpec::Info(p) => {
            assert_eq!(p.offsets.len(), 3);
            assert_eq!(p.weights.motion, 0.3);
        }
        other => panic!("{other:?}"),
    }
    let e = err_of(&info.replace("motion = 0.3", "motion = -0.3"));
    assert!(
        e.contains("subtasks[1].policy") && e.contains("weights.motion"),
        "{e}"
    );
    let e = err_of(&info.replace("angles_deg = [-20.0", "angles_deg = [-95.0"));
    assert!(e.contains("angles"), "{e}");
    let e = err_of(&info.replace("speed = 0.1", "speed = 0.0"));
    assert!(e.contains("motion_cost.speed"), "{e}");
    let e = err_of(&info.replace("offsets = [", "bogus = 1, offsets = ["));
    assert!(e.contains("bogus"), "{e}");
    let mut t = TaskSpec::paper_rectangle(1000, false).unwrap();
    t.set_policy("info").unwrap();
    assert_eq!(t.subtasks[1].policy.name(), "info");
    t.set_policy("open-loop").unwrap();
    assert_eq!(t.subtasks[1].policy.name(), "open-loop");
    let e = t.set_policy("random").unwrap_err().to_string();
    assert!(e.contains("random"), "{e}");
}

#[test]
fn the_info_task_file_spells_out_the_defaults() {
    let text = include_str!("../../../examples/tasks/rectangle-info.toml");
    let t = TaskSpec::from_toml_str(text).unwrap();
    let mut d = TaskSpec::paper_rectangle(16000, false).unwrap();
    d.set_policy("info").unwrap();
    // The file's policy is exactly what --policy info builds.
    assert_eq!(t.subtasks[1].policy, d.subtasks[1].policy);
    assert_eq!(t.subtasks[1].estimator, d.subtasks[1].estimator);
    assert_eq!(t.subtasks[1].stop, d.subtasks[1].stop);
    assert_eq!(t.consistency, d.consistency);
}

/// The paper's fixed-count task with `kld` set on S2's resampling.
fn kld_task(kld: &str) -> String {
    PAPER_RECTANGLE_FIXED_TOML.replace(
        "move_until_accepted = 1.5 }",
        &format!("move_until_accepted = 1.5, kld = {kld} }}"),
    )
}

#[test]
fn the_kld_count_is_a_task_field_validated_by_name() {
    // The paper's task adapts the count, at least 4000 on 10 mm × 10 mm × 10° bins; the
    // fixed-count task leaves it out.
    let resampling_of = |t: &TaskSpec| match &t.subtasks[1].estimator {
        EstimatorSpec::Particles { resampling, .. } => *resampling,
        _ => panic!("S2 holds particles"),
    };
    let t = TaskSpec::paper_rectangle(3000, false).unwrap();
    let k = resampling_of(&t)
        .kld
        .expect("the paper's task adapts the count");
    assert_eq!(
        k,
        ddafs_core::task::KldSpec {
            epsilon: 0.05,
            min_count: 4000,
            bin_linear: 0.01,
            bin_angular_deg: 10.0,
            ..Default::default()
        }
    );
    // The paper's filter keeps its fixed count.
    let p = TaskSpec::paper_rectangle(3000, true).unwrap();
    assert_eq!(resampling_of(&p).kld, None);
    let fixed = TaskSpec::from_toml_str(PAPER_RECTANGLE_FIXED_TOML).unwrap();
    assert_eq!(resampling_of(&fixed).kld, None);
    assert!(!fixed.to_toml_string().contains("kld"));
    // Otherwise the two shipped tasks are the same.
    let mut a = TaskSpec::from_toml_str(PAPER_RECTANGLE_TOML).unwrap();
    if let EstimatorSpec::Particles { resampling, .. } = &mut a.subtasks[1].estimator {
        resampling.kld = None;
    }
    a.name = fixed.name.clone();
    assert_eq!(a, fixed);
    let text = kld_task("{ epsilon = 0.1, min_count = 300 }");
    assert_ne!(text, PAPER_RECTANGLE_FIXED_TOML);
    let t = TaskSpec::from_toml_str(&text).unwrap();
    let EstimatorSpec::Particles { resampling, .. } = &t.subtasks[1].estimator else {
        panic!()
    };
    let k = resampling.kld.unwrap();
    assert_eq!((k.epsilon, k.min_count), (0.1, 300));
    assert_eq!(
        k,
        ddafs_core::task::KldSpec {
            epsilon: 0.1,
            min_count: 300,
            ..Default::default()
        }
    );
    let back = TaskSpec::from_toml_str(&t.to_toml_string()).unwrap();
    assert_eq!(back, t);
    for (bad, field) in [
        ("{ epsilon = 0.0 }", "kld.epsilon"),
        ("{ z = -1.0 }", "kld.z"),
        ("{ bin_linear = nan }", "kld.bin_linear"),
        ("{ bin_angular_deg = 0.0 }", "kld.bin_angular_deg"),
        ("{ min_count = 0 }", "kld.min_count"),
        ("{ min_count = 20000000 }", "kld.min_count"),
    ] {
        let e = err_of(&kld_task(bad));
        assert!(
            e.contains(&format!("subtasks[1].estimator.resampling.{field}")),
            "{bad}: {e}"
        );
    }
    let e = err_of(&kld_task("{ epsilon = 0.1, typo = 1 }"));
    assert!(e.contains("typo"), "{e}");
}

#[test]
fn a_kld_task_localises_with_fewer_particles_reproducibly() {
    let shape = ConvexPolygon::rectangle(0.25, 0.15).unwrap();
    let table = Bounds::new(0.0, 0.0, 1.0, 1.0).unwrap();
    let truth = Pose2::new(0.62, 0.41, 0.7).unwrap();
    let mut task = TaskSpec::from_toml_str(&kld_task("{ min_count = 200 }")).unwrap();
    task.set_particles(3000, false).unwrap();
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut loc = Localizer::new(&task, &shape, table, 3).unwrap();
            let mut n = 0;
            while let Some(a) = loc.next_action() {
                let obs = common::execute(&a, &shape, &truth, 0.0);
                loc.observe(&obs).unwrap();
                n += 1;
                assert!(n < 200, "the loop does not end");
            }
            loc
        })
    };
    let loc = run(1);
    let e = loc.estimate();
    let err = (e.x - truth.x).hypot(e.y - truth.y);
    let yaw = ddafs_core::math::wrap_to_period(e.yaw.unwrap() - truth.yaw, std::f64::consts::PI);
    eprintln!(
        "kld: {:.3} mm, {:.3}°, {} particles",
        err * 1e3,
        yaw.to_degrees(),
        loc.particles().unwrap().len()
    );
    assert!(err < 0.0025 && yaw.abs() < 1f64.to_radians(), "{e:?}");
    // The converged belief holds far fewer than the cap, at least the floor.
    let n = loc.particles().unwrap().len();
    assert!((200..1500).contains(&n), "{n}");
    assert!(loc
        .events()
        .iter()
        .any(|ev| ev.message == format!("resampled to {n} particles")));
    // Reproducible, and the same on two threads.
    let two = run(2);
    assert_eq!(two.estimate(), e);
    assert_eq!(
        two.particles().unwrap().poses(),
        loc.particles().unwrap().poses()
    );
}

#[test]
fn the_paper_task_runs_as_the_fixed_count_up_to_its_floor_and_adapts_above_it() {
    let shape = ConvexPolygon::rectangle(0.25, 0.15).unwrap();
    let table = Bounds::new(0.0, 0.0, 1.0, 1.0).unwrap();
    let truth = Pose2::new(0.43, 0.58, 2.1).unwrap();
    let run = |toml: &str, n: usize| {
        let mut task = TaskSpec::from_toml_str(toml).unwrap();
        task.set_particles(n, false).unwrap();
        let mut loc = Localizer::new(&task, &shape, table, 11).unwrap();
        let mut sweeps = 0;
        while let Some(a) = loc.next_action() {
            let obs = common::execute(&a, &shape, &truth, 0.0);
            loc.observe(&obs).unwrap();
            sweeps += 1;
            assert!(sweeps < 200, "the loop does not end");
        }
        loc
    };
    // At most the floor (4000) particles: the same run, bit for bit.
    let (a, b) = (
        run(PAPER_RECTANGLE_TOML, 1500),
        run(PAPER_RECTANGLE_FIXED_TOML, 1500),
    );
    assert_eq!(a.estimate(), b.estimate());
    assert_eq!(
        a.particles().unwrap().poses(),
        b.particles().unwrap().poses()
    );
    assert_eq!(a.total_sweeps(), b.total_sweeps());
    // Above it, the converged belief drops towards the floor and stays accurate.
    let c = run(PAPER_RECTANGLE_TOML, 8000);
    let n = c.particles().unwrap().len();
    assert!((4000..8000).contains(&n), "{n}");
    let e = c.estimate();
    let err = (e.x - truth.x).hypot(e.y - truth.y);
    let yaw = ddafs_core::math::wrap_to_period(e.yaw.unwrap() - truth.yaw, std::f64::consts::PI);
    assert!(err < 0.005 && yaw.abs() < 5f64.to_radians(), "{e:?}");
}

#[test]
fn every_shipped_task_file_is_built_in_under_its_name() {
    let names = TaskSpec::builtin_names();
    assert!(names.contains(&"paper-rectangle") && names.contains(&"paper-rectangle-info"));
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/tasks");
    let mut files = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().and_then(|e| e.to_str()) != Some("toml") {
            continue;
        }
        files += 1;
        let from_file = TaskSpec::from_toml_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        let built = TaskSpec::builtin(&from_file.name)
            .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert_eq!(built, from_file, "{}", path.display());
    }
    assert_eq!(files, names.len());
    assert_eq!(
        TaskSpec::builtin("paper-rectangle").unwrap(),
        TaskSpec::paper_rectangle(16000, false).unwrap()
    );
    let e = TaskSpec::builtin("paper-rectangel")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("\"paper-rectangel\"") && e.contains("paper-rectangle-info"),
        "{e}"
    );
}

#[test]
fn every_builtin_task_round_trips_through_toml() {
    for name in TaskSpec::builtin_names() {
        let t = TaskSpec::builtin(name).unwrap();
        let back =
            TaskSpec::from_toml_str(&t.to_toml_string()).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(back, t, "{name}");
    }
    // The info policy's settings survive, and a bad one is named.
    let info = TaskSpec::builtin("plate-6dof-info").unwrap();
    let text = info.to_toml_string();
    assert!(text.contains("hypotheses = 256"), "{text}");
    let e = TaskSpec::from_toml_str(&text.replace("hypotheses = 256", "hypotheses = 0"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("policy.info.hypotheses"), "{e}");
}
