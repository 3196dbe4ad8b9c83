//! `info-gain`: the information-driven policy's work between two sweeps (Eq. 1–2): the
//! expected information gain of each candidate over every particle, by particle count and
//! candidate count, with the analytic and parry times of impact and with sub-sampling.
#![allow(missing_docs)] // criterion_group! generates undocumented functions.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use ddafs_benches::{post_contact_particles, TIP_RADIUS};
use ddafs_core::planning::{
    expected_information_gain, expected_information_gains, CandidateSet, GainConfig, ImpactMethod,
    InfoPolicy, MotionCost, RewardWeights,
};
use ddafs_core::prelude::*;

fn candidates(n: usize, belief: &ParticleBelief) -> Vec<Sweep> {
    // The paper's four faces, then offsets and angles to reach larger sets.
    let (offsets, angles) = match n {
        4 => (vec![0.0], vec![0.0]),
        16 => (vec![-0.25, 0.25], vec![-0.3, 0.3]),
        36 => (vec![-0.25, 0.0, 0.25], vec![-0.3, 0.0, 0.3]),
        _ => unreachable!(),
    };
    let set = CandidateSet {
        standoff: 0.105,
        depth: 0.29,
        offsets,
        angles,
    };
    let c = set
        .generate(belief.shape(), &belief.mean(), TIP_RADIUS, None)
        .unwrap();
    assert_eq!(c.len(), n);
    c.into_iter().map(|c| c.sweep).collect()
}

fn info_gain(c: &mut Criterion) {
    let mut g = c.benchmark_group("info-gain");
    let center = Point2::new(0.5, 0.5);
    let cfg = GainConfig::new(0.005).unwrap();
    for &n in &[2_000usize, 4_000, 8_000, 16_000, 64_000] {
        let belief = post_contact_particles(n, center, 1);
        let four = candidates(4, &belief);
        g.throughput(Throughput::Elements((n * 4) as u64));
        g.bench_with_input(BenchmarkId::new("4-candidates", n), &n, |b, _| {
            b.iter(|| expected_information_gains(&belief, &four, &cfg).unwrap())
        });
        if n == 16_000 {
            g.bench_with_input(
                BenchmarkId::new("4-candidates-one-by-one", n),
                &n,
                |b, _| {
                    b.iter(|| {
                        four.iter()
                            .map(|s| expected_information_gain(&belief, s, &cfg).unwrap().gain)
                            .sum::<f64>()
                    })
                },
            );
            let parry = GainConfig {
                method: ImpactMethod::Parry,
                ..cfg
            };
            g.bench_with_input(BenchmarkId::new("4-candidates-parry", n), &n, |b, _| {
                b.iter(|| expected_information_gains(&belief, &four, &parry).unwrap())
            });
            for m in [1_000usize, 4_000] {
                let sub = GainConfig {
                    max_hypotheses: Some(m),
                    ..cfg
                };
                g.bench_with_input(
                    BenchmarkId::new(format!("4-candidates-sub{m}"), n),
                    &n,
                    |b, _| b.iter(|| expected_information_gains(&belief, &four, &sub).unwrap()),
                );
            }
            for k in [16usize, 36] {
                let set = candidates(k, &belief);
                g.throughput(Throughput::Elements((n * k) as u64));
                g.bench_with_input(
                    BenchmarkId::new(format!("{k}-candidates"), n),
                    &n,
                    |b, _| b.iter(|| expected_information_gains(&belief, &set, &cfg).unwrap()),
                );
            }
            // The whole choice with the task's default candidate set (three offsets per
            // face, around the mean and up to three modes): gains, costs, argmax.
            let default = ddafs_core::task::spec::InfoPolicySpec::with_lengths(
                ddafs_core::task::Length::Metres(0.105),
                ddafs_core::task::Length::Metres(0.29),
            )
            .build(belief.shape(), 0.005)
            .unwrap();
            g.bench_with_input(BenchmarkId::new("policy-choose", n), &n, |b, _| {
                b.iter(|| {
                    default
                        .choose(&belief, None, Some(Point2::new(0.9, 0.9)))
                        .unwrap()
                })
            });
            // The paper's set: the four faces of the best estimate, no offsets, no modes.
            let policy = InfoPolicy::new(
                CandidateSet::paper(0.105, 0.29),
                cfg,
                RewardWeights::default(),
                MotionCost::Length,
                0.05,
                90e-9,
            )
            .unwrap();
            g.throughput(Throughput::Elements(n as u64));
            g.bench_with_input(
                BenchmarkId::new("policy-choose-paper-set", n),
                &n,
                |b, _| {
                    b.iter(|| {
                        policy
                            .choose(&belief, None, Some(Point2::new(0.9, 0.9)))
                            .unwrap()
                    })
                },
            );
        }
    }
    g.finish();
}

criterion_group!(benches, info_gain);
criterion_main!(benches);
