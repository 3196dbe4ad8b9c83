//! Whether S2's particles hold the likelihood's peak: a local search of the whole evidence
//! history's likelihood from the estimate, part of the consistency diagnostic
//! ([`crate::task::consistency`]).
//!
//! The particles' spread stands for the posterior only while they cover it. A belief that
//! settles in the wrong one of two nearby modes, or whose surviving mode was resampled from
//! a few ancestors, can report a spread far narrower than the distance to where the
//! evidence actually peaks; every contact may still fit within σ_P, so the χ² test is
//! silent. The search maximises `Σ_k ln P(m_k | q)` over the evidence the belief holds
//! (Eq. 11–15, with the task's no-contact, contact, stop, friction and spurious terms,
//! exactly as the filter weighs them; the prior is flat on its support) with Nelder–Mead
//! from the posterior mean and the highest-weight particle. The peak is *missed* when the
//! best pose found beats the estimate by more than [`ConsistencySpec::peak_gain`] nats and
//! lies more than [`ConsistencySpec::peak_sigmas`] reported standard deviations
//! (Mahalanobis, in the reported covariance) from it.
//!
//! [`ConsistencySpec::peak_gain`]: crate::task::ConsistencySpec::peak_gain
//! [`ConsistencySpec::peak_sigmas`]: crate::task::ConsistencySpec::peak_sigmas

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use crate::belief::ParticleBelief;
use crate::geometry::AreaScratch;
use crate::math::{Pose2, Real};

/// Likelihood evaluations per start of the search.
pub const MAX_EVALUATIONS: usize = 150;

/// What the search found ([`Consistency::peak`](crate::task::Consistency::peak)).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PeakSearch {
    /// `Σ ln P(m | q)` over the evidence at the estimate (the better of the mean and the
    /// highest-weight particle).
    pub log_likelihood: Real,
    /// The same at the best pose found (at least `log_likelihood`).
    pub best_log_likelihood: Real,
    /// The best pose found, as (x, y, yaw).
    pub best: [Real; 3],
    /// Its Mahalanobis distance from the estimate in the reported covariance.
    pub sigmas: Real,
    /// `best_log_likelihood − log_likelihood > peak_gain` and `sigmas > peak_sigmas`.
    pub missed: bool,
}

/// The whole history's log-likelihood at `q` (`-inf` off the prior's support).
pub fn history_log_likelihood(belief: &ParticleBelief, q: &Pose2, scr: &mut AreaScratch) -> Real {
    if let Some(b) = belief.support() {
        if !b.contains(&q.position()) {
            return Real::NEG_INFINITY;
        }
    }
    if !(q.x.is_finite() && q.y.is_finite() && q.yaw.is_finite()) {
        return Real::NEG_INFINITY;
    }
    let nc = belief.no_contact_model();
    // The particles' convention, [0, 2π).
    let yaw = q.yaw.rem_euclid(std::f64::consts::TAU);
    let (c, s) = (yaw.cos(), yaw.sin());
    let mut total = 0.0;
    for e in belief.history() {
        total += e.log_likelihood(belief.shape(), &nc, (q.x, q.y, yaw, c, s), scr);
        if total == Real::NEG_INFINITY {
            break;
        }
    }
    total
}

/// Nelder–Mead maximisation of `f` over (x, y, yaw) from `start` with the initial simplex
/// `step` along each axis; at most `max_evaluations` evaluations. Returns the best point
/// and its value. Deterministic.
pub fn nelder_mead(
    f: &mut dyn FnMut(&Vector3<Real>) -> Real,
    start: Vector3<Real>,
    step: Vector3<Real>,
    max_evaluations: usize,
) -> (Vector3<Real>, Real) {
    // Minimise −f; −inf values (off the support) are +inf costs.
    let mut cost = |v: &Vector3<Real>| {
        let y = -f(v);
        if y.is_nan() {
            Real::INFINITY
        } else {
            y
        }
    };
    let mut pts: Vec<(Vector3<Real>, Real)> = Vec::with_capacity(4);
    let c0 = cost(&start);
    pts.push((start, c0));
    for i in 0..3 {
        let mut v = start;
        v[i] += step[i];
        let c = cost(&v);
        pts.push((v, c));
    }
    let mut evaluations = 4;
    while evaluations < max_evaluations {
        pts.sort_by(|a, b| a.1.total_cmp(&b.1));
        let (best, worst) = (pts[0].1, pts[3].1);
        if worst.is_finite() && (worst - best).abs() < 1e-9 {
            break;
        }
        let centroid = (pts[0].0 + pts[1].0 + pts[2].0) / 3.0;
        let xr = centroid + (centroid - pts[3].0);
        let cr = cost(&xr);
        evaluations += 1;
        if cr < pts[0].1 {
            let xe = centroid + 2.0 * (centroid - pts[3].0);
            let ce = cost(&xe);
            evaluations += 1;
            pts[3] = if ce < cr { (xe, ce) } else { (xr, cr) };
        } else if cr < pts[2].1 {
            pts[3] = (xr, cr);
        } else {
            let xc = if cr < pts[3].1 {
                centroid + 0.5 * (xr - centroid)
            } else {
                centroid + 0.5 * (pts[3].0 - centroid)
            };
            let cc = cost(&xc);
            evaluations += 1;
            if cc < pts[3].1.min(cr) {
                pts[3] = (xc, cc);
            } else {
                // Shrink towards the best point.
                let b = pts[0].0;
                for p in pts.iter_mut().skip(1) {
                    p.0 = b + 0.5 * (p.0 - b);
                    p.1 = cost(&p.0);
                }
                evaluations += 3;
            }
        }
    }
    pts.sort_by(|a, b| a.1.total_cmp(&b.1));
    (pts[0].0, -pts[0].1)
}

/// The search from `estimate` and `map` (the highest-weight particle), with initial
/// steps of `step` (x, y in metres, yaw in radians); `reported` is the reported covariance
/// and `period` the shape's yaw period. `None` if neither start has a finite likelihood.
#[allow(clippy::too_many_arguments)]
pub fn search(
    belief: &ParticleBelief,
    estimate: &Pose2,
    map: &Pose2,
    step: [Real; 3],
    reported: &Matrix3<Real>,
    period: Real,
    gain: Real,
    sigmas: Real,
) -> Option<PeakSearch> {
    let mut scr = AreaScratch::new();
    let at_estimate = history_log_likelihood(belief, estimate, &mut scr)
        .max(history_log_likelihood(belief, map, &mut scr));
    if !at_estimate.is_finite() {
        return None;
    }
    let mut f = |v: &Vector3<Real>| {
        history_log_likelihood(
            belief,
            &Pose2 {
                x: v[0],
                y: v[1],
                yaw: v[2],
            },
            &mut scr,
        )
    };
    // Steps no longer than a metre and half a turn (a task may set σ_P or σ_n absurdly
    // large), and never zero.
    let clamp = |v: Real, max: Real| {
        if v.is_finite() && v > 0.0 {
            v.min(max)
        } else {
            max
        }
    };
    let step = Vector3::new(
        clamp(step[0], 1.0),
        clamp(step[1], 1.0),
        clamp(step[2], std::f64::consts::PI),
    );
    let mut best = (
        Vector3::new(estimate.x, estimate.y, estimate.yaw),
        at_estimate,
    );
    for start in [estimate, map] {
        let (v, ll) = nelder_mead(
            &mut f,
            Vector3::new(start.x, start.y, start.yaw),
            step,
            MAX_EVALUATIONS,
        );
        if ll > best.1 {
            best = (v, ll);
        }
    }
    let mut d = best.0 - Vector3::new(estimate.x, estimate.y, estimate.yaw);
    d[2] = crate::math::wrap_to_period(d[2], period);
    let distance = match reported.cholesky() {
        Some(ch) => ch.solve(&d).dot(&d).max(0.0).sqrt(),
        None => {
            if d.norm() == 0.0 {
                0.0
            } else {
                Real::INFINITY
            }
        }
    };
    let gained = best.1 - at_estimate;
    Some(PeakSearch {
        log_likelihood: at_estimate,
        best_log_likelihood: best.1,
        best: [best.0[0], best.0[1], best.0[2]],
        sigmas: distance,
        missed: gained > gain && distance > sigmas,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{ConvexPolygon, Sweep};
    use crate::math::{Point2, Vector2};
    use crate::models::{Contact, ContactModel};

    /// A 0.2 × 0.1 box at (0.5, 0.5, yaw 0) touched on three faces by a 12.5 mm tip; the
    /// particles in a tight cloud around `centre`.
    fn belief_at(centre: Pose2) -> ParticleBelief {
        let shape = ConvexPolygon::rectangle(0.2, 0.1).unwrap();
        let r = 0.0125;
        let model = ContactModel::new(0.002, 6f64.to_radians()).unwrap();
        let poses: Vec<Pose2> = (0..64)
            .map(|k| {
                let t = k as Real / 64.0 * std::f64::consts::TAU;
                Pose2 {
                    x: centre.x + 2e-4 * t.cos(),
                    y: centre.y + 2e-4 * t.sin(),
                    yaw: centre.yaw + 2e-3 * (2.0 * t).sin(),
                }
            })
            .collect();
        let mut b = ParticleBelief::new(&shape, &poses, r, None, model).unwrap();
        // (start, stop of the tip centre, contact point, outward normal)
        let touches = [
            ((0.3, 0.47), (0.4 - r, 0.47), (0.4, 0.47), (-1.0, 0.0)),
            ((0.3, 0.53), (0.4 - r, 0.53), (0.4, 0.53), (-1.0, 0.0)),
            ((0.5, 0.7), (0.5, 0.55 + r), (0.5, 0.55), (0.0, 1.0)),
            ((0.7, 0.5), (0.6 + r, 0.5), (0.6, 0.5), (1.0, 0.0)),
        ];
        for (s, e, p, n) in touches {
            let sw = Sweep::new(Point2::new(s.0, s.1), Point2::new(e.0, e.1), r).unwrap();
            let c = Contact::new(Point2::new(p.0, p.1), Some(Vector2::new(n.0, n.1))).unwrap();
            b.add_evidence(&sw, Some(&c)).unwrap();
        }
        b
    }

    #[test]
    fn a_cloud_off_the_evidence_peak_misses_it_and_one_on_it_does_not() {
        let truth = Pose2 {
            x: 0.5,
            y: 0.5,
            yaw: 0.0,
        };
        let off = Pose2 {
            x: 0.508,
            y: 0.496,
            yaw: 0.05,
        };
        for (centre, missed) in [(off, true), (truth, false)] {
            let b = belief_at(centre);
            let mean = b.mean();
            let cov = b.covariance() * 9.0;
            let found = search(
                &b,
                &mean,
                &b.map_estimate(),
                [0.005, 0.005, 0.1],
                &cov,
                std::f64::consts::PI,
                1.0,
                3.0,
            )
            .unwrap();
            assert_eq!(found.missed, missed, "{centre:?}: {found:?}");
            assert!(found.best_log_likelihood >= found.log_likelihood);
            if missed {
                // The peak found is near the truth, far in the cloud's σ.
                assert!(
                    (found.best[0] - 0.5).abs() < 0.002 && (found.best[1] - 0.5).abs() < 0.002,
                    "{found:?}"
                );
                assert!(
                    found.sigmas > 3.0 && found.best_log_likelihood - found.log_likelihood > 1.0
                );
            }
        }
        // Absurd steps (a task with σ_n = 6e30°, found by the fuzzer, hung the search on
        // turn-by-turn angle wrapping) are clamped and the search returns.
        let b = belief_at(off);
        let found = search(
            &b,
            &b.mean(),
            &b.map_estimate(),
            [1e30, f64::NAN, 1e29],
            &(b.covariance() * 9.0),
            std::f64::consts::PI,
            1.0,
            3.0,
        )
        .unwrap();
        assert!(found.best.iter().all(|v| v.is_finite()), "{found:?}");
        // Off the prior's support, no pose is better.
        let b = belief_at(off)
            .with_support(crate::geometry::Bounds::new(0.505, 0.49, 0.52, 0.51).unwrap());
        let found = search(
            &b,
            &b.mean(),
            &b.map_estimate(),
            [0.005, 0.005, 0.1],
            &(b.covariance() * 9.0),
            std::f64::consts::PI,
            1.0,
            3.0,
        )
        .unwrap();
        assert!(found.best[0] >= 0.505, "{found:?}");
    }

    #[test]
    fn nelder_mead_finds_the_peak_of_a_quadratic() {
        let mut f = |v: &Vector3<Real>| {
            -((v[0] - 0.3).powi(2) * 100.0 + (v[1] + 0.2).powi(2) * 50.0 + (v[2] - 1.0).powi(2))
        };
        let (v, y) = nelder_mead(&mut f, Vector3::zeros(), Vector3::new(0.1, 0.1, 0.5), 400);
        assert!(
            (v[0] - 0.3).abs() < 1e-3 && (v[1] + 0.2).abs() < 1e-3 && (v[2] - 1.0).abs() < 1e-2,
            "{v:?}"
        );
        assert!(y > -1e-4);
        // Off the support (−inf) is never chosen.
        let mut g = |v: &Vector3<Real>| {
            if v[0] < 0.0 {
                Real::NEG_INFINITY
            } else {
                -(v[0] - 1.0).powi(2) - v[1].powi(2) - v[2].powi(2)
            }
        };
        let (v, _) = nelder_mead(
            &mut g,
            Vector3::new(0.5, 0.0, 0.0),
            Vector3::new(-0.6, 0.1, 0.1),
            400,
        );
        assert!((v[0] - 1.0).abs() < 1e-2, "{v:?}");
    }
}
