//! `s3-update`: one S3 (6-DOF) particle update on a ~1000-triangle non-convex mesh with
//! 16 000 particles: a contact, a sweep without contact, and one resample-move step; with
//! the exact models (`contact-16k`, ...) and with the mesh's 2 mm distance grid
//! (`grid-contact-16k`, ...; `distance_grid = 0.002` in a task file).
#![allow(missing_docs)] // criterion_group! generates undocumented functions.

use std::f64::consts::TAU;
use std::sync::Arc;

use criterion::{criterion_group, criterion_main, BatchSize, Criterion, Throughput};
use ddafs_core::belief::{Evidence3, Models3, ParticleBelief3, ResampleConfig};
use ddafs_core::geometry::{Mesh, Point3, Pose3, Sweep3};
use ddafs_core::math::Point2;
use ddafs_core::models::{Contact3, ContactModel3, NoContactModel3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

const N: usize = 16_000;
const R: f64 = 0.004;

/// A wavy, non-convex, asymmetric prism: 250 outline vertices, 996 triangles.
fn part() -> Mesh {
    let outline: Vec<Point2> = (0..250)
        .map(|i| {
            let a = TAU * i as f64 / 250.0;
            let r = 0.05 + 0.012 * (5.0 * a).sin() + 0.004 * (3.0 * a + 0.4).cos();
            Point2::new(r * a.cos(), r * a.sin())
        })
        .collect();
    Mesh::prism(&outline, 0.03).expect("a simple outline")
}

fn s3_update(c: &mut Criterion) {
    let mesh = Arc::new(part());
    assert!((990..=1010).contains(&mesh.triangles().len()));
    let exact = Models3 {
        contact: ContactModel3::new(0.001, 0.05)
            .and_then(|m| m.with_stop_sigma(Some(0.001)))
            .expect("valid"),
        no_contact: NoContactModel3::new(0.003)
            .and_then(|m| m.with_floor(1e-3))
            .expect("valid"),
        plate: false,
        grid: None,
    };
    let h = 0.002;
    let grid = mesh
        .distance_grid(h, R + exact.no_contact.scale() + 2.0 * h)
        .expect("a grid");
    let gridded = Models3 {
        grid: Some(grid),
        ..exact.clone()
    };
    let mut g = c.benchmark_group("s3-update");
    g.sample_size(10);
    g.throughput(Throughput::Elements(N as u64));
    for (prefix, models) in [("", exact), ("grid-", gridded)] {
        bench_models(&mut g, prefix, &mesh, models);
    }
    g.finish();
}

fn bench_models(
    g: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    prefix: &str,
    mesh: &Arc<Mesh>,
    models: Models3,
) {
    let truth = Pose3::new(0.5, 0.4, 0.003, 0.02, -0.01, 0.7).expect("finite");
    let iso = truth.to_isometry();
    // The hand-off from S2: a few mm and degrees in x, y, yaw; z ±10 mm; roll, pitch ±3°.
    let d = 3f64.to_radians();
    let base = ParticleBelief3::uniform(
        mesh.clone(),
        &truth,
        [0.005, 0.005, 0.01, d, d, 5f64.to_radians()],
        N,
        R,
        models,
        &mut ChaCha8Rng::seed_from_u64(1),
    )
    .expect("valid prior");
    // A horizontal probe at mid-height that meets the side wall.
    let s = Sweep3::new(
        Point3::new(0.35, 0.4, 0.018),
        Point3::new(0.65, 0.4, 0.018),
        R,
    )
    .expect("valid");
    let hit = s.cast(mesh, &iso).expect("the probe touches");
    let contact = Evidence3::Contact {
        travelled: s.truncated(hit.travel),
        contact: Contact3::new(hit.point, Some(hit.normal)).expect("valid"),
    };
    // A free sweep skimming 1 mm above the top: every particle within reach.
    let top = 0.03 + truth.z + R + 0.001;
    let free = Evidence3::Free(
        Sweep3::new(
            Point3::new(0.35, 0.41, top),
            Point3::new(0.65, 0.39, top),
            R,
        )
        .expect("valid"),
    );
    g.bench_function(format!("{prefix}contact-16k"), |b| {
        b.iter_batched_ref(
            || base.clone(),
            |bel| bel.update(contact).expect("update"),
            BatchSize::LargeInput,
        )
    });
    g.bench_function(format!("{prefix}no-contact-16k"), |b| {
        b.iter_batched_ref(
            || base.clone(),
            |bel| bel.update(free).expect("update"),
            BatchSize::LargeInput,
        )
    });
    // One resample-move step against a history of both sweeps.
    let mut after = base.clone();
    after.update(contact).expect("update");
    after.update(free).expect("update");
    let cfg = ResampleConfig {
        move_steps: 1,
        ..ResampleConfig::default()
    };
    g.bench_function(format!("{prefix}resample-move-1-step-16k"), |b| {
        b.iter_batched_ref(
            || (after.clone(), ChaCha8Rng::seed_from_u64(2)),
            |(bel, rng)| bel.resample_with(&cfg, rng).expect("resample"),
            BatchSize::LargeInput,
        )
    });
}

criterion_group!(benches, s3_update);
criterion_main!(benches);
