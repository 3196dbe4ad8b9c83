//! `arm-sweep`: one guarded sweep of the simulated arm at 1 kHz: a 0.5 m free sweep past
//! the object (10 000 control steps, mostly out of reach of the contact query) and a sweep
//! that ends on a face (contact queries every step near the object, the guarded stop, the
//! contact estimate); with and without keeping the wrench stream. Throughput counts the
//! planned sweep's control steps (the sweep to the face stops about halfway).
#![allow(missing_docs)] // criterion_group! generates undocumented functions.

use criterion::{criterion_group, criterion_main, BatchSize, BenchmarkId, Criterion, Throughput};
use ddafs_core::prelude::*;
use ddafs_sim::arm::{ArmConfig, ArmRobot};
use ddafs_sim::{Robot, World};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn arm_sweep(c: &mut Criterion) {
    let mut g = c.benchmark_group("arm-sweep");
    let world = World::new(
        Bounds::new(0.0, 0.0, 1.0, 1.0).unwrap(),
        ConvexPolygon::rectangle(0.18, 0.10).unwrap(),
        Pose2::new(0.5, 0.5, 0.3).unwrap(),
    )
    .unwrap();
    let r = 0.0125;
    let sweeps = [
        (
            "free-0.5m",
            Sweep::new(Point2::new(0.25, 0.9), Point2::new(0.75, 0.9), r).unwrap(),
        ),
        (
            "to-face",
            Sweep::new(Point2::new(0.5, 0.85), Point2::new(0.5, 0.35), r).unwrap(),
        ),
    ];
    for record in [false, true] {
        let cfg = ArmConfig {
            record_wrenches: record,
            ..ArmConfig::default()
        };
        for (name, sweep) in &sweeps {
            let action = GuardedSweep {
                sweep: *sweep,
                speed: 0.05,
            };
            g.throughput(Throughput::Elements(
                (sweep.length() / 0.05 * 1000.0) as u64,
            ));
            let label = format!("{name}/{}", if record { "record" } else { "no-record" });
            g.bench_with_input(BenchmarkId::from_parameter(label), &action, |b, a| {
                b.iter_batched_ref(
                    || ArmRobot::new(&world, 0.1, r, cfg, ChaCha8Rng::seed_from_u64(1)).unwrap(),
                    |arm| arm.execute(a).unwrap(),
                    BatchSize::SmallInput,
                )
            });
        }
    }
    g.finish();
}

criterion_group!(benches, arm_sweep);
criterion_main!(benches);
