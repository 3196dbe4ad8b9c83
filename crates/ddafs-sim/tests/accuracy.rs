//! Accuracy pinned near what the code achieves: the regression campaign of `ddafs report`
//! (`ddafs campaign --preset ablation --particles 2000 --episodes 30`: the paper-fig8 scenes,
//! the ideal sensor with its default noisy stop, open-loop S2).
//!
//! The thresholds sit just outside today's figures (in the comments), so that losing a
//! departure from the paper, or accuracy in general, fails here; `ddafs report --check`
//! additionally compares every figure of the same campaign with the committed
//! `docs/results/regression.json` exactly.
//!
//! Release-only (`cargo test --release -p ddafs-sim --test accuracy`, run by
//! `scripts/test-all.sh`): 300 episodes take about 10 s there and minutes in the dev profile.

use ddafs_core::TaskSpec;
use ddafs_sim::campaign::CellSummary;
use ddafs_sim::request::{CampaignOutcome, CampaignRequest};

fn regression_cells() -> Vec<CellSummary> {
    let mut req = CampaignRequest::new("ablation");
    req.particles = vec![2000];
    req.episodes = 30;
    match req.run(&|| {}).unwrap() {
        CampaignOutcome::Study(s) => s.cells,
        _ => unreachable!("ablation is a simulation preset"),
    }
}

/// The bounds ddafs's full task must meet on the regression campaign.
struct Bounds {
    min_successes: usize,
    max_median_mm: f64,
    max_p90_mm: f64,
    max_max_mm: f64,
    max_yaw_p90_deg: f64,
}

const DDAFS: Bounds = Bounds {
    // Today: 30/30, median 2.08 mm, p90 2.74 mm, max 4.34 mm, yaw p90 1.83° (with every
    // particle moving five times, `every-particle-moves`: 30/30, 2.03 / 2.81 / 4.32 mm).
    min_successes: 28,
    max_median_mm: 2.3,
    max_p90_mm: 4.0,
    max_max_mm: 8.0,
    max_yaw_p90_deg: 2.3,
};

fn violations(c: &CellSummary, b: &Bounds) -> Vec<String> {
    let mut v = Vec::new();
    if c.successes < b.min_successes {
        v.push(format!("successes {} < {}", c.successes, b.min_successes));
    }
    let med = c.error_translation_m.median * 1e3;
    if med > b.max_median_mm {
        v.push(format!("median {med:.2} mm > {}", b.max_median_mm));
    }
    let p90 = c.error_translation_m.p90 * 1e3;
    if p90 > b.max_p90_mm {
        v.push(format!("p90 {p90:.2} mm > {}", b.max_p90_mm));
    }
    let max = c.error_translation_m.max * 1e3;
    if max > b.max_max_mm {
        v.push(format!("max {max:.2} mm > {}", b.max_max_mm));
    }
    let yaw = c.error_yaw_rad.p90.to_degrees();
    if yaw > b.max_yaw_p90_deg {
        v.push(format!("yaw p90 {yaw:.2}° > {}", b.max_yaw_p90_deg));
    }
    v
}

#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "release only: cargo test --release -p ddafs-sim --test accuracy"
)]
fn ddafs_keeps_its_accuracy_and_each_departure_matters() {
    let cells = regression_cells();
    let get = |mode: &str| {
        cells
            .iter()
            .find(|c| c.mode == mode)
            .unwrap_or_else(|| panic!("no row {mode}"))
    };
    let full = get("ddafs");
    let v = violations(full, &DDAFS);
    assert!(v.is_empty(), "ddafs lost accuracy: {v:?}");
    // Switching a departure off alone loses accuracy that this campaign resolves. The
    // exponential no-contact model is not in the list: its gain (see the ablation table,
    // 100 episodes) is below what 30 episodes resolve.
    for mode in [
        "no-contact-handoff", // today 24/30, p90 5.93 mm, max 70.2 mm
        "no-region-prior",    // 29/30, max 70.2 mm
        "no-resampling",      // 27/30, p90 4.72 mm
        "no-moves",           // 26/30, yaw p90 3.85°
        "no-vertex-normals",  // 27/30, yaw p90 3.16°
        "no-stop-evidence",   // 27/30, median 3.46 mm
        "paper-stop-rule",    // 25/30, p90 5.15 mm
        "paper",              // 4/30
    ] {
        let c = get(mode);
        assert!(
            !violations(c, &DDAFS).is_empty(),
            "{mode} meets ddafs's bounds: the departure no longer shows ({} successes, median {:.2} mm, p90 {:.2} mm, yaw p90 {:.2}°)",
            c.successes,
            c.error_translation_m.median * 1e3,
            c.error_translation_m.p90 * 1e3,
            c.error_yaw_rad.p90.to_degrees()
        );
    }
    // The paper's filter as published stays far behind (today 4/30, median 8.9 mm).
    let paper = get("paper");
    assert!(paper.successes <= 10, "{}", paper.successes);
    assert!(paper.error_translation_m.median > 0.005);
}

/// The 6-DOF plate task on its first 40 poses (`ddafs campaign --preset plate-6dof
/// --episodes 40`), with the exact models and with the distance grid; and the joint faces
/// matter: without them, the V-block's 180° ambiguity costs episodes.
#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "release only: cargo test --release -p ddafs-sim --test accuracy"
)]
fn the_plate_task_keeps_its_6dof_accuracy() {
    let run = |task: TaskSpec| {
        let mut req = CampaignRequest::new("plate-6dof");
        req.episodes = 40;
        req.task = Some(("test".into(), task));
        match req.run(&|| {}).unwrap() {
            CampaignOutcome::Plate6(p) => p,
            _ => unreachable!("plate-6dof is the 6-DOF preset"),
        }
    };
    let mut full = None;
    for name in ["plate-6dof", "plate-6dof-grid"] {
        let p = run(TaskSpec::builtin(name).unwrap());
        full.get_or_insert(p.successes);
        // Today 40/40 (the 100-pose campaign: 100/100), medians 2.2–2.3 mm and 1.5–1.6°.
        assert!(p.successes >= 39, "{name}: {} of 40", p.successes);
        assert!(p.converged_wrong <= 1, "{name}: {}", p.converged_wrong);
        assert!(
            p.median_translation < 0.003,
            "{name}: {}",
            p.median_translation
        );
        assert!(
            p.median_rotation < 2.2f64.to_radians(),
            "{name}: {}",
            p.median_rotation
        );
    }
    let closest = TaskSpec::from_toml_str(&ddafs_core::task::PLATE_6DOF_TOML.replace(
        "plate = true, resampling",
        "plate = true, joint_faces = false, resampling",
    ))
    .unwrap();
    let p = run(closest);
    // On the same 40 poses and seeds it loses episodes to the flip (today 39 of 40 against
    // 40; the 100-pose figures are in docs/mesh.md).
    let full = full.expect("plate-6dof ran");
    assert!(
        p.successes < full,
        "without the joint faces {} of 40, with them {full}: the departure no longer shows",
        p.successes
    );
    // --sensor both: the ideal sensor's and the arm's, on the same poses.
    let mut req = CampaignRequest::new("plate-6dof");
    req.episodes = 6;
    req.sensor = Some("both".into());
    req.arm = vec!["friction=0.3".into()];
    assert_eq!(req.total_episodes().unwrap(), 12);
    let CampaignOutcome::Plate6Sensors(v) = req.run(&|| {}).unwrap() else {
        unreachable!("--sensor both gives both summaries")
    };
    assert_eq!(v.len(), 2);
    assert_eq!((v[0].0.as_str(), v[1].0.as_str()), ("ideal", "arm"));
    for i in 0..6 {
        assert_eq!(v[0].1.records[i].truth, v[1].1.records[i].truth);
    }
    assert_ne!(v[0].1.records[0].estimate, v[1].1.records[0].estimate);
    // The arm (its penalty contact against the mesh and the plate, the friction-bounded
    // 3-D contact estimate) with the arm's task, at μ = 0.1 and 0.5: today 39 of 40 each,
    // the misses within 5.4 mm and 4.5°, and no flip of the part.
    for friction in ["0.1", "0.5"] {
        let mut req = CampaignRequest::new("plate-6dof");
        req.episodes = 40;
        req.sensor = Some("arm".into());
        req.arm = vec![format!("friction={friction}")];
        req.task = Some((
            "plate-6dof-arm".into(),
            TaskSpec::builtin("plate-6dof-arm").unwrap(),
        ));
        let CampaignOutcome::Plate6(p) = req.run(&|| {}).unwrap() else {
            unreachable!("plate-6dof is the 6-DOF preset")
        };
        assert!(p.successes >= 37, "arm μ {friction}: {} of 40", p.successes);
        assert!(
            p.max_rotation < 10f64.to_radians() && p.max_translation < 0.01,
            "arm μ {friction}: worst {} mm, {}°",
            p.max_translation * 1e3,
            p.max_rotation.to_degrees()
        );
    }
}

/// The human experiment's chain with the arm (`ddafs campaign --preset human-experiment
/// --episodes 40`): the table's sides and top, then S1, S2 and S3, scored against the
/// part's pose in the robot frame on a table placed within ±3 cm and ±3°. Today 40 of 40
/// (100 of 100 on seeds 1, 2 and 3, and at μ = 0.5), none converged wrong.
#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "release only: cargo test --release -p ddafs-sim --test accuracy"
)]
fn the_human_experiment_chain_keeps_its_accuracy() {
    let mut req = CampaignRequest::new("human-experiment");
    req.episodes = 40;
    let CampaignOutcome::Plate6(p) = req.run(&|| {}).unwrap() else {
        unreachable!("human-experiment is a 6-DOF preset")
    };
    assert!(p.successes >= 38, "{} of 40", p.successes);
    assert!(
        p.converged_wrong <= 1,
        "{} converged wrong",
        p.converged_wrong
    );
    assert!(
        p.max_translation < 0.008,
        "worst {} mm",
        p.max_translation * 1e3
    );
    // Every episode ran the table's three subtasks before S1.
    for r in &p.records {
        let switches = r
            .event_log
            .iter()
            .filter(|(_, m)| m.contains("met its stop rule"))
            .count();
        assert!(switches >= 2, "seed {}: {:?}", r.seed, r.event_log);
        assert_ne!(r.truth[..2], [0.0, 0.0]);
    }
}

#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "release only: cargo test --release -p ddafs-sim --test accuracy"
)]
fn the_table_choices_and_the_annealed_single_stage_keep_their_accuracy() {
    // 20 human-experiment scenes (seed 1) for each: the table's information-driven touches,
    // the joint table subtask, and the annealed single 6-DOF stage of the decoupling study.
    let rows: Vec<(String, TaskSpec)> = [
        "human-experiment-info",
        "human-experiment-joint",
        "single-6dof-human-annealed",
    ]
    .iter()
    .map(|n| (n.to_string(), TaskSpec::builtin(n).unwrap()))
    .collect();
    let mut req = CampaignRequest::new("decoupling");
    req.episodes = 20;
    let d = req.run_decoupling_rows(&rows, &|| {}).unwrap();
    let got: Vec<(usize, usize)> = d
        .rows
        .iter()
        .map(|r| (r.summary.successes, r.summary.converged_wrong))
        .collect();
    eprintln!("info, joint, annealed: (successes, converged wrong) of 20: {got:?}");
    let (info, joint, annealed) = (got[0], got[1], got[2]);
    assert!(info.0 >= 19 && info.1 <= 1, "info {info:?}");
    assert!(joint.0 >= 19 && joint.1 <= 1, "joint {joint:?}");
    assert!(annealed.0 >= 18 && annealed.1 <= 2, "annealed {annealed:?}");
}
