//! `s2-sweep`: S2's sweeps of simulated episodes replayed through the filter (plan, then
//! observe), per scene, particle count and mode, so that the per-sweep cost is measured
//! on the beliefs real episodes hold (resample-move included) rather than on one
//! synthetic cloud. Throughput is in sweeps: criterion's time per element is the cost of
//! one S2 sweep.
#![allow(missing_docs)] // criterion_group! generates undocumented functions.

use criterion::{criterion_group, criterion_main, BatchSize, BenchmarkId, Criterion, Throughput};
use ddafs_benches::S2Replay;
use ddafs_core::prelude::*;

/// The scenes: (table side, object pose), the paper's 1 m and 2 m tables.
const SCENES: [(&str, f64, [f64; 3]); 3] = [
    ("1m-centre", 1.0, [0.5, 0.5, 0.0]),
    ("1m-off", 1.0, [0.62, 0.41, 0.7]),
    ("2m-corner", 2.0, [0.55, 1.4, 2.2]),
];

fn s2_sweep(c: &mut Criterion) {
    let mut g = c.benchmark_group("s2-sweep");
    g.sample_size(10);
    for &n in &[2_000usize, 16_000] {
        for (mode, paper) in [("ddafs", false), ("paper", true)] {
            let task = TaskSpec::paper_rectangle(n, paper).unwrap();
            for (name, table, p) in SCENES {
                let pose = Pose2::new(p[0], p[1], p[2]).unwrap();
                let Some(rec) = S2Replay::record(&task, table, pose, 7) else {
                    continue;
                };
                let sweeps = rec.replay_on(&mut rec.start.clone());
                if sweeps == 0 {
                    continue;
                }
                g.throughput(Throughput::Elements(sweeps as u64));
                let id = BenchmarkId::new(format!("{mode}-{n}"), name);
                g.bench_with_input(id, &rec, |b, rec| {
                    b.iter_batched_ref(
                        || rec.start.clone(),
                        |loc| rec.replay_on(loc),
                        BatchSize::LargeInput,
                    )
                });
            }
        }
    }
    g.finish();
}

criterion_group!(benches, s2_sweep);
criterion_main!(benches);
