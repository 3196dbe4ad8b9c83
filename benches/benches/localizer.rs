//! `localizer`: the Localizer's consistency diagnostic (the χ² of S2's contacts at the
//! estimate) and one whole ideal-sensor episode of the paper's task, whose S2 updates each
//! derive the observation's surprise from the update's own normaliser.
#![allow(missing_docs)] // criterion_group! generates undocumented functions.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use ddafs_core::prelude::*;
use ddafs_sim::{run_episode, Scenario};

fn finished(particles: usize) -> Localizer {
    let task = TaskSpec::paper_rectangle(particles, false).unwrap();
    let scenario = Scenario::paper(1.0, Pose2::new(0.62, 0.41, 0.7).unwrap()).unwrap();
    let world =
        ddafs_sim::World::new(scenario.table, scenario.shape.clone(), scenario.pose).unwrap();
    let sensor = ddafs_sim::IdealSensor {
        sigma_p: scenario.sigma_p,
        sigma_n: scenario.sigma_n,
        stop: ddafs_sim::StopError::default(),
    };
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(3);
    let mut loc = Localizer::new(&task, &scenario.shape, scenario.table, 3).unwrap();
    while let Some(a) = loc.next_action() {
        let obs = sensor.execute(&world, &a.sweep, &mut rng).unwrap();
        loc.observe(&obs).unwrap();
    }
    loc
}

fn localizer(c: &mut Criterion) {
    let mut g = c.benchmark_group("localizer");
    for &n in &[4_000usize, 16_000] {
        let loc = finished(n);
        g.bench_with_input(BenchmarkId::new("consistency", n), &n, |b, _| {
            b.iter(|| loc.consistency())
        });
    }
    g.sample_size(10);
    let task = TaskSpec::paper_rectangle(4_000, false).unwrap();
    let scenario = Scenario::paper(1.0, Pose2::new(0.62, 0.41, 0.7).unwrap()).unwrap();
    g.bench_function("episode-ideal-4000", |b| {
        b.iter(|| run_episode(&task, &scenario, 1).unwrap())
    });
    g.finish();
}

criterion_group!(benches, localizer);
criterion_main!(benches);
