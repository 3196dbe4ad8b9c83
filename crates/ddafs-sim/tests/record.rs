//! Recording episodes to MCAP, reading them back, replaying them, bad files, and plots.

use std::path::{Path, PathBuf};

use ddafs_core::{Pose2, TaskSpec};
use ddafs_sim::campaign::{preset_cells, summarise, CampaignSummary};
use ddafs_sim::record::{
    self, plot_campaign_histograms, plot_episode, read_log, record_episode, record_episode_with,
    replay, replay_file, topics, RecordError, RecordOptions, Recorder, ReplayOptions,
};
use ddafs_sim::{
    run_episode, run_episode_observed, EpisodeRecord, Scenario, SweepStep, WrenchSample,
};

const PARTICLES: usize = 2000;

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ddafs-record-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn setup() -> (TaskSpec, Scenario) {
    let task = TaskSpec::paper_rectangle(PARTICLES, false).unwrap();
    let scenario = Scenario::paper(1.0, Pose2::new(0.62, 0.41, 0.7).unwrap()).unwrap();
    (task, scenario)
}

fn recorded(name: &str, seed: u64) -> (PathBuf, EpisodeRecord) {
    let (task, scenario) = setup();
    let path = dir(name).join("ep.mcap");
    let rec = record_episode(&task, &scenario, seed, &path, RecordOptions::default()).unwrap();
    (path, rec)
}

fn count(log: &record::LogContents, topic: &str) -> usize {
    log.counts.get(topic).copied().unwrap_or(0)
}

#[test]
fn a_recording_holds_every_topic_with_counts_that_match_the_episode() {
    let (path, rec) = recorded("counts", 1);
    let log = read_log(&path, false).unwrap();
    let n = rec.sweeps.len();
    assert!(n > 3, "{n}");
    assert!(log.incomplete.is_none());
    assert_eq!(count(&log, topics::OBSERVATION), n);
    assert_eq!(count(&log, topics::ESTIMATE), n);
    assert_eq!(count(&log, topics::ESTIMATE_JSON), n);
    assert_eq!(count(&log, topics::SCENE), n + 1);
    assert_eq!(count(&log, topics::TF), n + 1);
    assert_eq!(count(&log, topics::EVENTS), rec.events.len());
    assert_eq!(count(&log, topics::SETUP), 1);
    assert_eq!(count(&log, topics::SUMMARY), 1);
    assert_eq!(count(&log, topics::WRENCH), 0);
    // S1's grid after every S1 sweep (the last one: what it handed over); S2's particles
    // from the hand-off on.
    let s1 = rec.sweeps_of(0).count();
    let s2 = rec.sweeps_of(1).count();
    assert_eq!(count(&log, topics::GRID), s1);
    assert_eq!(count(&log, topics::PARTICLES), s2 + 1);
    // The observations are the episode's sweeps, bit for bit.
    for ((_, o), s) in log.observations.iter().zip(&rec.sweeps) {
        assert_eq!(
            o.travelled.start,
            [s.executed.start().x, s.executed.start().y]
        );
        assert_eq!(o.travelled.end, [s.executed.end().x, s.executed.end().y]);
        assert_eq!(o.blocked, s.blocked);
        assert_eq!(
            o.contact.map(|c| c.point),
            s.contact.map(|c| [c.point().x, c.point().y])
        );
        assert_eq!(o.subtask, Some(s.subtask));
    }
    // Simulated time: each sweep is stamped with the sum of the durations so far.
    let mut t = 0.0;
    for ((ns, _), s) in log.observations.iter().zip(&rec.sweeps) {
        t += s.duration_s;
        assert_eq!(*ns, (t * 1e9).round() as u64);
    }
    let (task, _) = setup();
    let s = log.setup.as_ref().unwrap();
    assert_eq!(s.task, task);
    assert_eq!(TaskSpec::from_toml_str(&s.task_toml).unwrap(), task);
    assert_eq!(s.seed, 1);
    assert_eq!(s.truth, Some([0.62, 0.41, 0.7]));
    // Particles carry their weights; each cloud's weights sum to about 1 (not subsampled here).
    let cloud = log.clouds.last().unwrap();
    assert_eq!(cloud.points.len(), PARTICLES);
    let w: f64 = cloud.points.iter().map(|p| p[3] as f64).sum();
    assert!((w - 1.0).abs() < 1e-3, "{w}");
    let g = log.grids.first().unwrap();
    assert_eq!(g.probabilities.len(), g.nx * g.ny);
    let total: f64 = g.probabilities.iter().map(|p| *p as f64).sum();
    assert!((total - 1.0).abs() < 1e-3, "{total}");
    let summary = log.summary.as_ref().unwrap();
    assert_eq!(summary.sweeps, n);
    assert_eq!(summary.estimate.x, rec.estimate.x);
    assert_eq!(summary.success, rec.success);
}

#[test]
fn recording_does_not_change_the_episode_and_is_byte_identical_run_to_run() {
    let (task, scenario) = setup();
    let (a, ra) = recorded("bytes-a", 2);
    let (b, _) = recorded("bytes-b", 2);
    let plain = run_episode(&task, &scenario, 2).unwrap();
    assert_eq!(ra.estimate_pose, plain.estimate_pose);
    assert_eq!(ra.sweeps.len(), plain.sweeps.len());
    assert_eq!(std::fs::read(a).unwrap(), std::fs::read(b).unwrap());
}

#[test]
fn the_cloud_is_subsampled_by_a_fixed_stride() {
    let (task, scenario) = setup();
    let path = dir("stride").join("ep.mcap");
    let opts = RecordOptions {
        max_cloud_points: 300,
        ..Default::default()
    };
    record_episode(&task, &scenario, 1, &path, opts).unwrap();
    let log = read_log(&path, false).unwrap();
    // ceil(2000 / 300) = 7: particles 0, 7, …, 1995.
    assert!(log
        .clouds
        .iter()
        .all(|c| c.points.len() == 2000usize.div_ceil(7)));
    let e = record_episode(
        &task,
        &scenario,
        1,
        &path,
        RecordOptions {
            max_cloud_points: 0,
            ..Default::default()
        },
    )
    .unwrap_err();
    assert!(matches!(e, RecordError::InvalidOption { .. }), "{e}");
}

fn bits_equal(a: &ddafs_core::task::Estimate, b: &ddafs_core::task::Estimate) -> bool {
    a.x.to_bits() == b.x.to_bits()
        && a.y.to_bits() == b.y.to_bits()
        && a.yaw.map(f64::to_bits) == b.yaw.map(f64::to_bits)
        && (0..9).all(|k| {
            a.covariance[(k / 3, k % 3)].to_bits() == b.covariance[(k / 3, k % 3)].to_bits()
        })
}

#[test]
fn replay_with_the_recorded_task_reproduces_the_estimate_bit_for_bit() {
    for seed in [1, 4] {
        let (path, rec) = recorded(&format!("replay-{seed}"), seed);
        let (_, r) = replay_file(&path, &ReplayOptions::default()).unwrap();
        assert!(bits_equal(&r.estimate, &rec.estimate), "seed {seed}");
        assert_eq!(r.matches_recording, Some(true));
        assert_eq!(r.plan_mismatches, 0);
        assert_eq!(r.observations_used, rec.sweeps.len());
        assert_eq!(r.state, rec.state);
        assert!(!r.log_exhausted);
    }
}

#[test]
fn replay_with_another_task_runs_it_on_the_same_observations() {
    let (path, rec) = recorded("other-task", 1);
    let mut other = TaskSpec::paper_rectangle(500, false).unwrap();
    other.name = "fewer particles".into();
    let opts = ReplayOptions {
        task: Some(other),
        ..Default::default()
    };
    let (_, r) = replay_file(&path, &opts).unwrap();
    assert_eq!(r.task_name, "fewer particles");
    assert_eq!(r.matches_recording, Some(false));
    assert!(!bits_equal(&r.estimate, &rec.estimate));
    assert!((r.estimate.x - rec.estimate.x).abs() < 0.05);
}

/// A log as a robot would write it: only /ddafs/observation, with the three required
/// fields, written with the plain `mcap` crate.
fn minimal_log(path: &Path, from: &record::LogContents, extra: Option<&[u8]>) {
    let file = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut w = mcap::Writer::new(file).unwrap();
    let schema = w.add_schema("Observation", "jsonschema", b"{}").unwrap();
    let ch = w
        .add_channel(schema, topics::OBSERVATION, "json", &Default::default())
        .unwrap();
    let mut seq = 0;
    let mut write = |w: &mut mcap::Writer<_>, data: &[u8], t: u64| {
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: ch,
                sequence: seq,
                log_time: t,
                publish_time: t,
            },
            data,
        )
        .unwrap();
        seq += 1;
    };
    for (t, o) in &from.observations {
        let mut v = serde_json::json!({
            "travelled": {"start": o.travelled.start, "end": o.travelled.end},
            "contact": o.contact.map(|c| serde_json::json!({"point": c.point, "normal": c.normal})),
        });
        if o.blocked {
            v["blocked"] = true.into();
        }
        write(&mut w, &serde_json::to_vec(&v).unwrap(), *t);
    }
    if let Some(d) = extra {
        write(&mut w, d, 0);
    }
    w.finish().unwrap();
}

#[test]
fn a_log_with_only_the_observation_topic_replays_given_task_shape_and_table() {
    let (path, rec) = recorded("minimal-src", 3);
    let full = read_log(&path, false).unwrap();
    let min = dir("minimal").join("robot.mcap");
    minimal_log(&min, &full, None);
    let (task, scenario) = setup();
    let e = replay_file(&min, &ReplayOptions::default()).unwrap_err();
    assert!(matches!(e, RecordError::MissingSetup { .. }), "{e}");
    assert!(
        e.to_string().contains("robot.mcap") && e.to_string().contains("--task"),
        "{e}"
    );
    let opts = ReplayOptions {
        task: Some(task),
        shape: Some(scenario.shape.clone()),
        table: Some(scenario.table),
        seed: Some(3),
        lenient: false,
        contacts_from_wrenches: None,
        ..Default::default()
    };
    let (log, r) = replay_file(&min, &opts).unwrap();
    assert!(log.setup.is_none() && log.summary.is_none());
    assert_eq!(r.matches_recording, None);
    assert!(bits_equal(&r.estimate, &rec.estimate));
    // A message without the required `travelled` is refused, naming topic and index.
    let bad = dir("minimal").join("bad.mcap");
    minimal_log(&bad, &full, Some(br#"{"contact": null}"#));
    let e = replay_file(&bad, &opts).unwrap_err();
    let s = e.to_string();
    assert!(matches!(e, RecordError::BadMessage { .. }), "{s}");
    assert!(
        s.contains("bad.mcap") && s.contains("/ddafs/observation") && s.contains("travelled"),
        "{s}"
    );
}

#[test]
fn a_log_without_observations_is_refused() {
    let (path, _) = recorded("no-obs-src", 1);
    let full = read_log(&path, false).unwrap();
    let mut empty = full.clone();
    empty.observations.clear();
    let e = replay(&empty, &ReplayOptions::default()).unwrap_err();
    assert!(
        matches!(
            e,
            RecordError::MissingTopic {
                topic: "/ddafs/observation",
                ..
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("ep.mcap"), "{e}");
}

#[test]
fn an_interrupted_recording_keeps_its_completed_chunks() {
    let (task, scenario) = setup();
    let d = dir("interrupted");
    let path = d.join("ep.mcap");
    let copy = d.join("killed.mcap");
    // Copy the file as it is on disk after sweep 5 has been written: what a process killed
    // then would leave.
    let rec = record_episode_with(
        &task,
        &scenario,
        1,
        &path,
        RecordOptions::default(),
        &mut |s| {
            if s.index == 4 {
                std::fs::copy(&path, &copy).unwrap();
            }
        },
    )
    .unwrap();
    let e = read_log(&copy, false).unwrap_err();
    assert!(matches!(e, RecordError::Truncated { .. }), "{e}");
    assert!(e.to_string().contains("killed.mcap"), "{e}");
    let log = read_log(&copy, true).unwrap();
    assert!(log.incomplete.is_some());
    assert_eq!(log.observations.len(), 5);
    assert_eq!(count(&log, topics::ESTIMATE), 5);
    let opts = ReplayOptions {
        lenient: true,
        ..Default::default()
    };
    let (_, r) = replay_file(&copy, &opts).unwrap();
    assert_eq!(r.observations_used, 5);
    assert!(r.log_exhausted);
    assert_eq!(r.matches_recording, Some(true));
    assert!(rec.sweeps.len() > 5);
}

#[test]
fn truncated_corrupt_and_foreign_files_give_errors_that_name_the_file() {
    let (path, _) = recorded("bad-files", 1);
    let bytes = std::fs::read(&path).unwrap();
    let d = dir("bad-files");
    let write = |name: &str, data: &[u8]| {
        let p = d.join(name);
        std::fs::write(&p, data).unwrap();
        p
    };
    let check = |p: &Path, lenient: bool| -> Option<RecordError> {
        match read_log(p, lenient) {
            Ok(_) => None,
            Err(e) => {
                let s = e.to_string();
                assert!(s.contains(p.file_name().unwrap().to_str().unwrap()), "{s}");
                assert!(
                    !s.contains("failed on a malformed record"),
                    "the reader panicked: {s}"
                );
                Some(e)
            }
        }
    };
    let p = write("half.mcap", &bytes[..bytes.len() / 2]);
    assert!(matches!(
        check(&p, false),
        Some(RecordError::Truncated { .. })
    ));
    let p = write("text.mcap", b"hello, world\n");
    assert!(matches!(
        check(&p, false),
        Some(RecordError::NotMcap { .. })
    ));
    let p = write("empty.mcap", b"");
    assert!(matches!(check(&p, true), Some(RecordError::NotMcap { .. })));
    assert!(matches!(
        check(&d.join("missing.mcap"), false),
        Some(RecordError::Io { .. })
    ));
    // A flipped byte in the middle of the file, inside a chunk: the chunk's CRC catches it
    // or, when the flip lands in a record's length, the size cap does. Either is a typed
    // error that names the file (which byte the middle is depends on the episode).
    let mut c = bytes.clone();
    let mid = c.len() / 2;
    c[mid] ^= 0x5a;
    let p = write("flipped.mcap", &c);
    assert!(
        matches!(
            check(&p, false),
            Some(RecordError::Corrupt { .. } | RecordError::LimitExceeded { .. })
        ),
        "{:?}",
        check(&p, false)
    );
    // Every truncation and many flips: errors, never a panic, in both modes.
    let step = bytes.len() / 150;
    for cut in (0..bytes.len()).step_by(step) {
        let p = write("cut.mcap", &bytes[..cut]);
        assert!(check(&p, false).is_some(), "cut at {cut}");
        check(&p, true);
    }
    for at in (8..bytes.len()).step_by(step + 7) {
        let mut c = bytes.clone();
        c[at] ^= 0xff;
        let p = write("flip.mcap", &c);
        check(&p, false);
        check(&p, true);
    }
}

#[test]
fn the_wrench_stream_is_written_when_the_sensor_has_one() {
    // The ideal sensor has no FT stream: feed the recorder a synthetic one, 4 samples per
    // sweep at 1 ms, as the arm's sensor will.
    let (task, scenario) = setup();
    let path = dir("wrench").join("ep.mcap");
    let mut r = Recorder::create(&path, &task, &scenario, 1, RecordOptions::default()).unwrap();
    let mut all = Vec::new();
    let mut rec = run_episode_observed(&task, &scenario, 1, &mut |step| {
        let w: Vec<WrenchSample> = (0..4)
            .map(|k| WrenchSample {
                t: step.t_start + 0.001 * k as f64,
                sweep: step.index,
                force: [k as f64, -1.5, 0.25 * step.index as f64],
                torque: [0.01, 0.02, 0.03 * k as f64],
                tip: [0.1 * k as f64, 0.2, 0.0125],
            })
            .collect();
        r.on_step(&SweepStep {
            wrenches: &w,
            ..*step
        });
        all.extend(w);
    })
    .unwrap();
    rec.wrenches = all.clone();
    r.finish(&rec).unwrap();
    let log = read_log(&path, false).unwrap();
    assert_eq!(log.wrenches.len(), all.len());
    for (m, w) in log.wrenches.iter().zip(&all) {
        assert_eq!(
            (m.t, m.sweep, m.force, m.torque, m.tip),
            (w.t, w.sweep, w.force, w.torque, w.tip)
        );
    }
    assert_eq!(count(&log, topics::TF), 1 + rec.sweeps.len() + all.len());
    assert_eq!(log.summary.unwrap().wrenches, all.len());
}

fn png_size(p: &Path) -> (u32, u32) {
    let b = std::fs::read(p).unwrap();
    assert_eq!(&b[..8], b"\x89PNG\r\n\x1a\n", "{}", p.display());
    assert_eq!(&b[12..16], b"IHDR");
    let be = |i: usize| u32::from_be_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]);
    assert!(b.len() > 5000, "{} is suspiciously small", p.display());
    (be(16), be(20))
}

#[test]
fn plots_of_an_episode_and_of_a_campaign_are_pngs() {
    let (path, _) = recorded("plots", 1);
    let log = read_log(&path, false).unwrap();
    let out = dir("plots").join("png");
    let files = plot_episode(&log, &out).unwrap();
    let names: Vec<_> = files
        .iter()
        .map(|f| f.file_name().unwrap().to_str().unwrap().to_string())
        .collect();
    assert_eq!(names, ["grid.png", "particles.png"]);
    for f in &files {
        assert_eq!(png_size(f), (800, 800));
    }
    let cells = preset_cells("paper-fig8", "open-loop").unwrap();
    let (_, scenario) = setup();
    let mut summaries = Vec::new();
    for cell in cells.iter().take(2) {
        let mut t = cell.task.clone();
        t.set_particles(500, cell.mode == "paper").unwrap();
        let recs: Vec<_> = (1..=3)
            .map(|s| run_episode(&t, &scenario, s).unwrap())
            .collect();
        summaries.push(summarise(cell, &recs));
    }
    assert_eq!(summaries[0].error_samples.len(), 3);
    let summary = CampaignSummary {
        preset: "test".into(),
        cells: summaries,
    };
    let p = out.join("campaign.png");
    plot_campaign_histograms(&p, &summary).unwrap();
    assert_eq!(png_size(&p), (1000, 2 * 180 + 60));
    let empty = CampaignSummary {
        preset: "none".into(),
        cells: vec![],
    };
    let e = plot_campaign_histograms(&out.join("none.png"), &empty).unwrap_err();
    assert!(
        e.to_string().contains("none.png") && e.to_string().contains("no cells"),
        "{e}"
    );
    let mut no_setup = log.clone();
    no_setup.setup = None;
    assert!(matches!(
        plot_episode(&no_setup, &out),
        Err(RecordError::MissingSetup { .. })
    ));
}

#[test]
fn a_killed_demo_leaves_a_file_with_its_completed_sweeps() {
    // `ddafs demo --record` aborted after 5 sweeps: no destructor runs, as with a kill.
    let path = dir("killed").join("killed.mcap");
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_ddafs"))
        .args(["demo", "--particles", "2000", "--record"])
        .arg(&path)
        .args(["--abort-after", "5"])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .status()
        .unwrap();
    assert!(!status.success());
    let e = read_log(&path, false).unwrap_err();
    assert!(matches!(e, RecordError::Truncated { .. }), "{e}");
    let log = read_log(&path, true).unwrap();
    assert_eq!(log.observations.len(), 5);
    assert!(log.setup.is_some() && log.summary.is_none());
    let (_, r) = replay_file(
        &path,
        &ReplayOptions {
            lenient: true,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(r.matches_recording, Some(true));
}

#[test]
fn bad_inputs_are_refused_before_a_file_is_created() {
    let (task, mut scenario) = setup();
    scenario.tip_radius = 0.02;
    let path = dir("refused").join("never.mcap");
    let e = record_episode(&task, &scenario, 1, &path, RecordOptions::default()).unwrap_err();
    assert!(matches!(e, RecordError::Episode(_)), "{e}");
    assert!(!path.exists());
}

#[test]
fn an_arm_episode_records_its_ft_stream_and_replays_exactly() {
    // The arm sensor: its 1 kHz wrench stream goes to /wrench sample by sample, with the
    // simulated clock, and replay reproduces the recorded estimate.
    let (task, mut scenario) = setup();
    scenario.sensor = "arm".parse().unwrap();
    let path = dir("arm").join("ep.mcap");
    let rec = record_episode(&task, &scenario, 2, &path, RecordOptions::default()).unwrap();
    assert!(!rec.wrenches.is_empty());
    let log = read_log(&path, false).unwrap();
    assert_eq!(count(&log, topics::WRENCH), rec.wrenches.len());
    assert_eq!(log.wrenches.len(), rec.wrenches.len());
    for (m, w) in log.wrenches.iter().zip(&rec.wrenches) {
        assert_eq!(
            (m.t, m.sweep, m.force, m.torque),
            (w.t, w.sweep, w.force, w.torque)
        );
    }
    // Samples are in time order and belong to sweeps in order.
    assert!(rec
        .wrenches
        .windows(2)
        .all(|p| p[0].t <= p[1].t && p[0].sweep <= p[1].sweep));
    let (_, again) = replay_file(&path, &ReplayOptions::default()).unwrap();
    assert!(bits_equal(&again.estimate, &rec.estimate));
    assert_eq!(again.matches_recording, Some(true));
}

#[test]
fn contacts_computed_from_the_wrench_stream_reproduce_the_arm_episode() {
    // The arm's contacts come from its wrenches; replay can recompute them from /wrench
    // alone (as for a robot log of raw FT readings), and gets the same estimate.
    let (task, mut scenario) = setup();
    scenario.sensor = "arm".parse().unwrap();
    let path = dir("from-wrenches").join("ep.mcap");
    let rec = record_episode(&task, &scenario, 3, &path, RecordOptions::default()).unwrap();
    let opts = ReplayOptions {
        contacts_from_wrenches: Some(ddafs_sim::arm::ArmConfig::default()),
        ..Default::default()
    };
    let (log, r) = replay_file(&path, &opts).unwrap();
    assert!(bits_equal(&r.estimate, &rec.estimate));
    assert_eq!(r.matches_recording, Some(true));
    // A different stop threshold reads the same stream differently.
    let low = ddafs_sim::arm::ArmConfig {
        threshold: 20.0,
        ..Default::default()
    };
    let r2 = replay(
        &log,
        &ReplayOptions {
            contacts_from_wrenches: Some(low),
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(r2.matches_recording, Some(false));
    // The ideal sensor's log has no FT stream to compute contacts from.
    let (ideal, _) = recorded("no-wrenches", 1);
    let e = replay_file(&ideal, &opts).unwrap_err().to_string();
    assert!(e.contains("/wrench") && e.contains("ep.mcap"), "{e}");
}
