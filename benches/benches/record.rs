//! `record`: the cost of recording an episode to MCAP, and of reading and replaying it.
//! One episode of the paper's task (seed 1, truth (0.62, 0.41, 40°)) per particle count.
#![allow(missing_docs)] // criterion_group! generates undocumented functions.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use ddafs_core::{Pose2, TaskSpec};
use ddafs_sim::record::{read_log, record_episode, replay, RecordOptions, ReplayOptions};
use ddafs_sim::{run_episode, Scenario};

fn record(c: &mut Criterion) {
    let mut g = c.benchmark_group("record");
    g.sample_size(10);
    let scenario =
        Scenario::paper(1.0, Pose2::new(0.62, 0.41, 40f64.to_radians()).unwrap()).unwrap();
    let dir = std::env::temp_dir().join(format!("ddafs-bench-record-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for particles in [2000usize, 16000] {
        let task = TaskSpec::paper_rectangle(particles, false).unwrap();
        let path = dir.join(format!("ep-{particles}.mcap"));
        g.bench_with_input(
            BenchmarkId::new("episode", particles),
            &particles,
            |b, _| b.iter(|| run_episode(&task, &scenario, 1).unwrap()),
        );
        g.bench_with_input(
            BenchmarkId::new("episode+record", particles),
            &particles,
            |b, _| {
                b.iter(|| {
                    record_episode(&task, &scenario, 1, &path, RecordOptions::default()).unwrap()
                })
            },
        );
        g.bench_with_input(BenchmarkId::new("read", particles), &particles, |b, _| {
            b.iter(|| read_log(&path, false).unwrap())
        });
        let log = read_log(&path, false).unwrap();
        g.bench_with_input(BenchmarkId::new("replay", particles), &particles, |b, _| {
            b.iter(|| replay(&log, &ReplayOptions::default()).unwrap())
        });
    }
    g.finish();
    let _ = std::fs::remove_dir_all(&dir);
}

criterion_group!(benches, record);
criterion_main!(benches);
