//! `grid-update`: one S1 grid update for a sweep across the table, per table and spacing.
#![allow(missing_docs)] // criterion_group! generates undocumented functions.

use criterion::{criterion_group, criterion_main, BatchSize, BenchmarkId, Criterion, Throughput};
use ddafs_benches::{paper_rectangle, TIP_RADIUS};
use ddafs_core::prelude::*;

fn grid_update(c: &mut Criterion) {
    let mut g = c.benchmark_group("grid-update");
    let shape = paper_rectangle();
    // The paper's spacing: just under the short side; and a fine 5 mm grid.
    for &(table, spacing, label) in &[
        (1.0, 0.149, "1m/paper"),
        (1.0, 0.005, "1m/5mm"),
        (2.0, 0.149, "2m/paper"),
        (2.0, 0.005, "2m/5mm"),
    ] {
        let bounds = Bounds::new(0.0, 0.0, table, table).unwrap();
        let base = GridBelief::new(bounds, spacing, &shape, TIP_RADIUS).unwrap();
        g.throughput(Throughput::Elements(base.len() as u64));
        // A sweep the length of the table, along a raster row.
        let row = Sweep::new(
            Point2::new(0.0, 0.4 * table),
            Point2::new(table, 0.4 * table),
            TIP_RADIUS,
        )
        .unwrap();
        g.bench_with_input(BenchmarkId::new("row", label), &label, |b, _| {
            b.iter_batched_ref(
                || base.clone(),
                |grid| grid.update(&row, None).unwrap(),
                BatchSize::LargeInput,
            )
        });
        // The same length, diagonal (touches more rows).
        let diag = Sweep::new(
            Point2::new(0.1 * table, 0.1 * table),
            Point2::new(
                0.1 * table + table / 2f64.sqrt(),
                0.1 * table + table / 2f64.sqrt(),
            ),
            TIP_RADIUS,
        )
        .unwrap();
        g.bench_with_input(BenchmarkId::new("diagonal", label), &label, |b, _| {
            b.iter_batched_ref(
                || base.clone(),
                |grid| grid.update(&diag, None).unwrap(),
                BatchSize::LargeInput,
            )
        });
    }
    g.finish();
}

criterion_group!(benches, grid_update);
criterion_main!(benches);
