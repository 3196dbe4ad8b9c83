//! `pf-update`: one S2 particle-filter update, no contact and contact, per particle count.
#![allow(missing_docs)] // criterion_group! generates undocumented functions.

use criterion::{criterion_group, criterion_main, BatchSize, BenchmarkId, Criterion, Throughput};
use ddafs_benches::{approach_sweep, post_contact_particles, TIP_RADIUS};
use ddafs_core::prelude::*;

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
    g.finish();
}

criterion_group!(benches, pf_update);
criterion_main!(benches);
