//! `pf-update`: one S2 particle-filter update, no contact and contact, per particle count.
#![allow(missing_docs)] // criterion_group! generates undocumented functions.

use criterion::{criterion_group, criterion_main, BatchSize, BenchmarkId, Criterion, Throughput};
use ddafs_benches::{approach_sweep, post_contact_particles, TIP_RADIUS};
use ddafs_core::prelude::*;
use rand::SeedableRng;

fn pf_update(c: &mut Criterion) {
    let mut g = c.benchmark_group("pf-update");
    let center = Point2::new(0.5, 0.5);
    for &n in &[2_000usize, 4_000, 8_000, 16_000, 128_000] {
        g.throughput(Throughput::Elements(n as u64));
        let base = post_contact_particles(n, center, 1);
        // A raster-like no-contact sweep crossing the particle cloud.
        let nc = Sweep::new(Point2::new(0.0, 0.45), Point2::new(1.0, 0.45), TIP_RADIUS).unwrap();
        g.bench_with_input(BenchmarkId::new("no-contact", n), &n, |b, _| {
            b.iter_batched_ref(
                || base.clone(),
                |belief| belief.update(&nc, None).unwrap(),
                BatchSize::LargeInput,
            )
        });
        let (sweep, contact) = approach_sweep(center);
        // Eq. 15 alone (the contact term of a contact update), for every particle.
        let poses = base.poses();
        let shape = base.shape().clone();
        g.bench_with_input(BenchmarkId::new("contact-term-eq15", n), &n, |b, _| {
            b.iter(|| {
                ddafs_core::models::batch::contact_log_likelihoods(
                    &shape,
                    &ContactModel::PAPER,
                    &contact,
                    &poses,
                )
            })
        });
        g.bench_with_input(BenchmarkId::new("contact", n), &n, |b, _| {
            b.iter_batched_ref(
                || base.clone(),
                |belief| belief.update(&sweep, Some(&contact)).unwrap(),
                BatchSize::LargeInput,
            )
        });
    }
    // The hand-off: 16 000 particles drawn from S1's grid and the first contact (the
    // importance draw of `from_grid_and_contact`, the contact's likelihood included).
    let shape = ddafs_benches::paper_rectangle();
    let bounds = Bounds::new(0.0, 0.0, 1.0, 1.0).unwrap();
    let mut grid = GridBelief::new(bounds, 0.149, &shape, TIP_RADIUS).unwrap();
    let (sweep, contact) = approach_sweep(center);
    grid.update(&sweep, Some(&contact)).unwrap();
    g.throughput(Throughput::Elements(16_000));
    g.bench_with_input(BenchmarkId::new("handoff", 16_000), &16_000, |b, &n| {
        b.iter(|| {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
            ParticleBelief::from_grid_and_contact(&grid, &contact, n, ContactModel::PAPER, &mut rng)
                .unwrap()
        })
    });
    g.finish();
}

criterion_group!(benches, pf_update);
criterion_main!(benches);
