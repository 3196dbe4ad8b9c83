//! `area-kernel`: the exact capsule–polygon area and A_max, per evaluation.
#![allow(missing_docs)] // criterion_group! generates undocumented functions.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use ddafs_benches::{paper_rectangle, TIP_RADIUS};
use ddafs_core::geometry::area_lanes::{capsule_area_posed_lanes, Lanes, LANES};
use ddafs_core::geometry::AreaScratch;
use ddafs_core::models::batch;
use ddafs_core::models::{max_sweepable_area, SweptAreaModel};
use ddafs_core::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn area_kernel(c: &mut Criterion) {
    let mut g = c.benchmark_group("area-kernel");
    let shape = paper_rectangle();
    let sweep = Sweep::new(Point2::new(0.0, 0.5), Point2::new(1.0, 0.5), TIP_RADIUS).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let n = 16_000;
    // Every pose within reach of the sweep, so every evaluation runs the full kernel.
    let reach = shape.bounding_radius() + TIP_RADIUS;
    let poses: Vec<Pose2> = (0..n)
        .map(|_| Pose2 {
            x: 0.1 + 0.8 * rng.random::<f64>(),
            y: 0.5 + (2.0 * rng.random::<f64>() - 1.0) * reach * 0.9,
            yaw: rng.random::<f64>() * std::f64::consts::TAU,
        })
        .collect();
    g.throughput(Throughput::Elements(n as u64));
    // The kernel as the particle filter runs it: cos/sin cached, one core.
    let trig: Vec<(f64, f64)> = poses.iter().map(|q| (q.yaw.cos(), q.yaw.sin())).collect();
    let model = SweptAreaModel::with_a_max(&shape, &sweep, 1.0);
    g.bench_function(BenchmarkId::new("kernel-1-core", "in-reach-16k"), |b| {
        let mut scr = AreaScratch::new();
        b.iter(|| {
            let mut acc = 0.0;
            for (q, &(c, s)) in poses.iter().zip(&trig) {
                acc += model.area(q.x, q.y, c, s, &mut scr);
            }
            acc
        })
    });
    // The same poses four at a time by the lane kernel, as a free sweep's update runs it
    // (a lane whose polygon reaches past an end of the sweep by the scalar kernel).
    g.bench_function(BenchmarkId::new("lanes-1-core", "in-reach-16k"), |b| {
        let mut scr = AreaScratch::new();
        let (sx, sy) = (sweep.start().x, sweep.start().y);
        b.iter(|| {
            let mut acc = 0.0;
            for (qs, ts) in poses.chunks_exact(LANES).zip(trig.chunks_exact(LANES)) {
                // The sweep runs along +x, so the sweep frame is a translation.
                let c: Lanes = std::array::from_fn(|l| ts[l].0);
                let s: Lanes = std::array::from_fn(|l| ts[l].1);
                let tx: Lanes = std::array::from_fn(|l| qs[l].x - sx);
                let ty: Lanes = std::array::from_fn(|l| qs[l].y - sy);
                let (a, flag) = capsule_area_posed_lanes(
                    shape.vertices(),
                    &c,
                    &s,
                    &tx,
                    &ty,
                    shape.area(),
                    sweep.length(),
                    TIP_RADIUS,
                );
                for l in 0..LANES {
                    acc += if flag[l] {
                        model.area(qs[l].x, qs[l].y, c[l], s[l], &mut scr)
                    } else {
                        a[l]
                    };
                }
            }
            acc
        })
    });
    // The batch API from (x, y, yaw) poses, on all cores.
    g.bench_function(BenchmarkId::new("batch-api", "in-reach-16k"), |b| {
        b.iter(|| batch::intersected_areas(&shape, &sweep, &poses))
    });
    g.throughput(Throughput::Elements(1));
    for &len in &[0.0, 0.1, 1.0] {
        let s = Sweep::new(Point2::new(0.0, 0.0), Point2::new(len, 0.0), TIP_RADIUS).unwrap();
        g.bench_with_input(BenchmarkId::new("a-max", format!("L={len}")), &s, |b, s| {
            b.iter(|| max_sweepable_area(&shape, s))
        });
    }
    g.finish();
}

criterion_group!(benches, area_kernel);
criterion_main!(benches);
