//! The human experiment's campaign (`ddafs campaign --preset human-experiment`): its
//! scenes placed in the robot frame, its records scored in the robot frame, reproducible
//! from the seed whatever the thread count, and its arguments checked. A task with fewer
//! particles keeps the dev profile fast; the full preset's accuracy is pinned in
//! `tests/accuracy.rs` (release).

use ddafs_core::TaskSpec;
use ddafs_sim::human_experiment::run_human_experiment;
use ddafs_sim::request::{CampaignOutcome, CampaignRequest};

fn small() -> TaskSpec {
    let t = ddafs_core::task::HUMAN_EXPERIMENT_TOML
        .replacen("count = 16000,", "count = 1500,", 1)
        .replacen(
            "count = 4000, no_contact_scale",
            "count = 500, no_contact_scale",
            1,
        );
    TaskSpec::from_toml_str(&t).unwrap()
}

#[test]
fn the_campaign_localises_the_part_in_the_robot_frame_reproducibly() {
    let task = small();
    let a = run_human_experiment(&task, None, 2, 5, Some(2), &|| {}).unwrap();
    let b = run_human_experiment(&task, None, 2, 5, Some(1), &|| {}).unwrap();
    assert_eq!(a.records.len(), 2);
    for (x, y) in a.records.iter().zip(&b.records) {
        assert_eq!(x.estimate, y.estimate, "1 and 2 threads differ");
        assert_eq!(x.event_log, y.event_log);
    }
    for r in &a.records {
        // Scored against the robot-frame truth: within a centimetre even with few particles.
        let d: f64 = (0..3)
            .map(|k| (r.estimate[k] - r.truth[k]).powi(2))
            .sum::<f64>()
            .sqrt();
        assert!((d - r.error_translation).abs() < 1e-9);
        assert!(
            r.error_translation < 0.01,
            "seed {}: {} m",
            r.seed,
            r.error_translation
        );
        // The table's subtasks ran first: their sweeps carry subtask indices 0, 1, 2.
        assert_eq!(r.sweeps[0].subtask, 0);
        assert!(r.sweeps.iter().any(|s| s.subtask == 2));
        let first_s1 = r.sweeps.iter().position(|s| s.subtask == 3).unwrap();
        assert!(r.sweeps[..first_s1].iter().all(|s| s.subtask < 3));
    }
    // The summary's path and compute: the tip's path is at least its sweeps' travel and
    // at least the straight line from the first start to the last stop.
    let norm =
        |a: &[f64; 3], b: &[f64; 3]| (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f64>().sqrt();
    let mut paths = 0.0;
    for r in &a.records {
        let p = ddafs_sim::episode3::path_length(r);
        let travel: f64 = r.sweeps.iter().map(|s| norm(&s.planned[0], &s.stop)).sum();
        let line = norm(&r.sweeps[0].planned[0], &r.sweeps.last().unwrap().stop);
        assert!(
            p >= travel - 1e-12 && p >= line - 1e-12 && p > travel,
            "{p} {travel} {line}"
        );
        paths += p;
    }
    assert!((a.mean_path_m - paths / 2.0).abs() < 1e-12);
    let compute: f64 = a.records.iter().map(|r| r.compute_time_s).sum();
    let sweeps: usize = a.records.iter().map(|r| r.sweeps.len()).sum();
    assert!((a.mean_compute_s - compute / 2.0).abs() < 1e-12);
    assert!((a.mean_compute_per_sweep_s - compute / sweeps as f64).abs() < 1e-12);
    // Another seed, other scenes.
    let c = run_human_experiment(&task, None, 1, 6, Some(2), &|| {}).unwrap();
    assert_ne!(c.records[0].truth, a.records[0].truth);
}

#[test]
fn the_preset_checks_its_arguments() {
    let mut r = CampaignRequest::new("human-experiment");
    r.episodes = 1;
    r.particles = vec![2000];
    let e = r.run(&|| {}).unwrap_err().to_string();
    assert!(
        e.contains("particles") && e.contains("human-experiment"),
        "{e}"
    );
    let mut r = CampaignRequest::new("human-experiment");
    r.sensor = Some("ideal".into());
    r.faults = vec!["harsh".into()];
    let e = r.run(&|| {}).unwrap_err().to_string();
    assert!(e.contains("faults"), "{e}");
    let mut r = CampaignRequest::new("human-experiment");
    r.task = Some((
        "planar".into(),
        TaskSpec::builtin("paper-rectangle").unwrap(),
    ));
    let e = r.run(&|| {}).unwrap_err().to_string();
    assert!(e.contains("6-DOF"), "{e}");
    assert_eq!(
        CampaignRequest::new("human-experiment")
            .total_episodes()
            .unwrap(),
        100
    );
    // One episode of the preset's own task with the ideal sensor runs (dev profile: the
    // full particle counts, one episode).
    let mut r = CampaignRequest::new("human-experiment");
    r.episodes = 1;
    r.sensor = Some("ideal".into());
    r.task = Some(("small".into(), small()));
    let CampaignOutcome::Plate6(p) = r.run(&|| {}).unwrap() else {
        unreachable!()
    };
    assert_eq!(p.episodes, 1);
}
