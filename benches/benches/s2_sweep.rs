//! `s2-sweep`: S2's sweeps of simulated episodes replayed through the filter (plan, then
//! observe), per scene, particle count and mode, so that the per-sweep cost is measured
//! on the beliefs real episodes hold (resample-move included) rather than on one
//! synthetic cloud. One criterion iteration is one S2 sweep: each timed replay of an
//! episode's S2 is divided by its number of sweeps (the copy of the start state is not
//! timed), so the medians are per sweep, as the campaigns' "S2 ms/sweep".
#![allow(missing_docs)] // criterion_group! generates undocumented functions.

use std::time::{Duration, Instant};

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use ddafs_benches::S2Replay;
use ddafs_core::prelude::*;

/// The scenes: (table side, object pose), the paper's 1 m and 2 m tables.
const SCENES: [(&str, f64, [f64; 3]); 3] = [
    ("1m-centre", 1.0, [0.5, 0.5, 0.0]),
    ("1m-off", 1.0, [0.62, 0.41, 0.7]),
    ("2m-corner", 2.0, [0.55, 1.4, 2.2]),
];

/// ddafs mode with the paper's fixed particle count (the default task adapts it;
/// docs/speed.md).
const FIXED_TOML: &str = ddafs_core::task::PAPER_RECTANGLE_FIXED_TOML;

fn s2_sweep(c: &mut Criterion) {
    let mut g = c.benchmark_group("s2-sweep");
    g.sample_size(10);
    for &n in &[2_000usize, 16_000] {
        let mut fixed = TaskSpec::from_toml_str(FIXED_TOML).unwrap();
        fixed.set_particles(n, false).unwrap();
        let mut modes = vec![
            ("ddafs", TaskSpec::paper_rectangle(n, false).unwrap()),
            ("paper", TaskSpec::paper_rectangle(n, true).unwrap()),
        ];
        // Up to the adaptive count's floor (4000) the fixed count runs the same filter.
        if n > 4000 {
            modes.insert(1, ("ddafs-fixed", fixed));
        }
        for (mode, task) in modes {
            for (name, table, p) in SCENES {
                let pose = Pose2::new(p[0], p[1], p[2]).unwrap();
                let Some(rec) = S2Replay::record(&task, table, pose, 7) else {
                    continue;
                };
                let sweeps = rec.replay_on(&mut rec.start.clone());
                if sweeps == 0 {
                    continue;
                }
                let id = BenchmarkId::new(format!("{mode}-{n}"), name);
                g.bench_with_input(id, &rec, |b, rec| {
                    b.iter_custom(|iters| {
                        let mut total = Duration::ZERO;
                        for _ in 0..iters {
                            let mut loc = rec.start.clone();
                            let t0 = Instant::now();
                            std::hint::black_box(rec.replay_on(&mut loc));
                            total += t0.elapsed();
                        }
                        total / sweeps as u32
                    })
                });
            }
        }
    }
    g.finish();
}

criterion_group!(benches, s2_sweep);
criterion_main!(benches);
