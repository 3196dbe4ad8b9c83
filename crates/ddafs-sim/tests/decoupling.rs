//! The `decoupling` preset (issue 12): its rows run the same scenes with the same seeds, its
//! results do not depend on the thread count, its peak heap follows the particle budget,
//! and the CLI request refuses what the preset cannot use, by name.
//!
//! The rows here are the single 6-DOF stage at small budgets with a short sweep budget, so
//! that the dev-profile test stays fast; the preset's own rows are checked by name and
//! budget in the module's unit tests, and measured by `ddafs campaign --preset decoupling`.

use ddafs_core::TaskSpec;
use ddafs_sim::decoupling::{run_decoupling, DecouplingSummary};
use ddafs_sim::request::{CampaignOutcome, CampaignRequest};

#[global_allocator]
static HEAP: ddafs_heap::HeapMeter = ddafs_heap::HeapMeter;

/// The tests share the heap meter's counters: they run one at a time.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// single-6dof-human with `count` particles and at most `sweeps` sweeps.
fn single(count: usize, sweeps: usize) -> TaskSpec {
    let t = include_str!("../../../examples/tasks/single-6dof-human.toml");
    let t = t
        .replace("count = 16000", &format!("count = {count}"))
        .replace("max_sweeps = 45", &format!("max_sweeps = {sweeps}"));
    let spec = TaskSpec::from_toml_str(&t).unwrap();
    assert_eq!(ddafs_sim::decoupling::particle_budget(&spec), count, "{t}");
    spec
}

/// The summary without the fields that measure the machine (wall time, heap, compute).
fn reproducible(s: &DecouplingSummary) -> Vec<String> {
    s.rows
        .iter()
        .flat_map(|r| {
            r.summary.records.iter().map(move |e| {
                format!(
                    "{} {} {:?} {:?} {} {:?} {}",
                    r.row,
                    e.seed,
                    e.truth,
                    e.estimate,
                    e.success,
                    e.finish_reason,
                    e.sweeps.len()
                )
            })
        })
        .collect()
}

#[test]
fn every_row_runs_the_same_scenes_and_seeds_whatever_the_thread_count() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let rows = vec![
        ("small".to_string(), single(300, 3)),
        ("large".to_string(), single(3000, 3)),
    ];
    let one = run_decoupling(&rows, None, 2, 7, Some(1), &|| {}).unwrap();
    assert_eq!(one.preset, "decoupling");
    assert_eq!((one.episodes, one.seed, one.rows.len()), (2, 7, 2));
    let (a, b) = (&one.rows[0], &one.rows[1]);
    assert_eq!((a.row.as_str(), b.row.as_str()), ("small", "large"));
    assert_eq!((a.particles, b.particles), (300, 3000));
    for (ea, eb) in a.summary.records.iter().zip(&b.summary.records) {
        assert_eq!(ea.truth, eb.truth, "the rows' scenes differ");
        assert_eq!(ea.seed, eb.seed, "the rows' episode seeds differ");
    }
    assert_ne!(
        a.summary.records[0].truth, a.summary.records[1].truth,
        "two scenes of one row are the same"
    );
    for r in &one.rows {
        assert_eq!(r.summary.episodes, 2);
        assert!(r.summary.mean_sweeps > 0.0 && r.summary.mean_sweeps <= 3.0);
        assert!(r.summary.mean_path_m > 0.0 && r.summary.mean_compute_s > 0.0);
        assert!(r.wall_s > 0.0);
    }
    let two = run_decoupling(&rows, None, 2, 7, Some(2), &|| {}).unwrap();
    assert_eq!(reproducible(&one), reproducible(&two));
}

#[test]
fn the_peak_heap_of_a_row_follows_its_particle_budget() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let rows = vec![
        ("small".to_string(), single(300, 2)),
        ("large".to_string(), single(6000, 2)),
    ];
    let s = run_decoupling(&rows, None, 1, 3, Some(1), &|| {}).unwrap();
    let small = s.rows[0].peak_heap_bytes.expect("the meter is installed");
    let large = s.rows[1].peak_heap_bytes.expect("the meter is installed");
    eprintln!("peak heap: 300 particles {small} B, 6000 particles {large} B");
    // 5700 more particles of 6 DOFs (poses, weights and their copies at resampling) need
    // at least 5700 × 2 × 6 × 8 bytes more at the peak (a pose before and after resampling).
    assert!(
        large > small + 5700 * 2 * 6 * 8,
        "peak heap {large} B at 6000 particles against {small} B at 300"
    );
}

#[test]
fn the_preset_refuses_what_it_cannot_use_by_name() {
    let mut r = CampaignRequest::new("decoupling");
    assert_eq!(r.total_episodes().unwrap(), 400);
    r.mode = Some("single-6dof".into());
    assert_eq!(r.total_episodes().unwrap(), 100);
    r.mode = Some("annealing".into());
    let e = r.total_episodes().unwrap_err().to_string();
    assert!(
        e.contains("\"annealing\"") && e.contains("single-6dof-10x"),
        "{e}"
    );
    let mut r = CampaignRequest::new("decoupling");
    r.task = Some((
        "x.toml".into(),
        TaskSpec::builtin("human-experiment").unwrap(),
    ));
    let e = r.total_episodes().unwrap_err().to_string();
    assert!(e.contains("its own rows"), "{e}");
    let mut r = CampaignRequest::new("decoupling");
    r.particles = vec![2000];
    let e = r.total_episodes().unwrap_err().to_string();
    assert!(e.contains("--particles"), "{e}");
    let mut r = CampaignRequest::new("decoupling");
    r.sensor = Some("ideal".into());
    r.faults = vec!["harsh".into()];
    r.episodes = 1;
    r.mode = Some("chain".into());
    let e = r.run(&|| {}).unwrap_err().to_string();
    assert!(e.contains("--arm and --faults need the arm"), "{e}");
    // A row list of one's own takes no --mode.
    let mut r = CampaignRequest::new("decoupling");
    r.mode = Some("chain".into());
    let e = r
        .run_decoupling_rows(&[("a".into(), single(300, 1))], &|| {})
        .unwrap_err()
        .to_string();
    assert!(e.contains("--mode"), "{e}");
    let mut r = CampaignRequest::new("decoupling");
    r.episodes = 0;
    let e = r
        .run_decoupling_rows(&[("a".into(), single(300, 1))], &|| {})
        .unwrap_err()
        .to_string();
    assert!(e.contains("at least one scene"), "{e}");
    // The outcome serialises as the CLI's --json document.
    let mut r = CampaignRequest::new("decoupling");
    r.episodes = 1;
    let out = r
        .run_decoupling_rows(&[("a".into(), single(300, 1))], &|| {})
        .unwrap();
    let j = serde_json::to_value(CampaignOutcome::Decoupling(out)).unwrap();
    for k in ["preset", "episodes", "seed", "rows"] {
        assert!(j.get(k).is_some(), "{k} missing from {j}");
    }
    let row = &j["rows"][0];
    for k in [
        "row",
        "task",
        "particles",
        "subtasks",
        "wall_s",
        "peak_heap_bytes",
        "summary",
    ] {
        assert!(row.get(k).is_some(), "{k} missing from the row");
    }
    for k in [
        "successes",
        "converged_wrong",
        "mean_sweeps",
        "mean_path_m",
        "mean_compute_s",
        "mean_compute_per_sweep_s",
    ] {
        assert!(
            row["summary"].get(k).is_some(),
            "{k} missing from the summary"
        );
    }
}
