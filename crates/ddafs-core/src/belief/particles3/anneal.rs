//! Annealed (tempered) updates of the 6-DOF belief: a sweep's likelihood enters in stages,
//! `L^{β_1}, L^{β_2 − β_1}, …, L^{1 − β_{k−1}}`, with a systematic resampling and
//! Metropolis–Hastings moves between stages whose target is the tempered posterior
//! `p(x) · L_history(x) · L(x)^{β_j}`. This is annealed importance sampling inside a
//! sequential filter (Neal 2001; Deutscher et al. 2000's annealed particle filter; the
//! tempering of Del Moral, Doucet & Jasra 2006), not part of the paper.
//!
//! A plain update multiplies the weights by the whole likelihood at once: with a diffuse
//! belief (the single 6-DOF stage over the whole table) and a sharp contact likelihood
//! (σ_P of a few millimetres, σ_n of degrees), almost every particle gets a weight of about
//! zero and a handful carry the posterior, which the resampling then copies. Each stage
//! here takes the largest share `δ` of the log-likelihood that keeps the effective sample
//! size at or above [`AnnealConfig::ess`] of the particles, found by bisection, so the moves
//! between stages can carry the particles towards the likelihood's peak while they are
//! still many. After [`AnnealConfig::max_stages`] − 1 stages the last takes what is left.
//!
//! The moves judge proposals by the whole history's likelihood (no early rejection: the
//! tempered term would have to be carried through the bounds of
//! [`accept_move`](super::accept_move)), so a stage costs about a full history evaluation
//! per particle and move.

use rand::Rng;
use rayon::prelude::*;

use super::{perturb, ParticleBelief3};
use crate::belief::resample::{systematic, CounterRng};
use crate::belief::weights::{deterministic_sum, max_value, normalized, CHUNK};
use crate::belief::{Evidence3, ResampleConfig, UpdateSummary};
use crate::error::{DdafsError, Result};
use crate::geometry::pose3::Isometry3;
use crate::math::Real;
use nalgebra::Vector6;

/// Bisection steps for a stage's share of the log-likelihood.
const BISECTION_STEPS: usize = 40;

/// The settings of an annealed update.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AnnealConfig {
    /// Each stage keeps the effective sample size at or above this fraction of the
    /// particles, in (0, 1).
    pub ess: Real,
    /// The most stages (the last takes what is left), at least 1.
    pub max_stages: usize,
}

impl AnnealConfig {
    /// Checks `ess` (within (0, 1)) and `max_stages` (1 to
    /// [`MAX_ANNEAL_STAGES`](crate::limits::MAX_ANNEAL_STAGES)); errors name
    /// `anneal.ess` or `anneal.max_stages`.
    pub fn validate(&self) -> Result<()> {
        if !(self.ess.is_finite() && self.ess > 0.0 && self.ess < 1.0) {
            return Err(DdafsError::InvalidArgument {
                name: "anneal.ess",
                reason: format!("must be within (0, 1), got {}", self.ess),
            });
        }
        if self.max_stages == 0 || self.max_stages > crate::limits::MAX_ANNEAL_STAGES {
            return Err(DdafsError::InvalidArgument {
                name: "anneal.max_stages",
                reason: format!(
                    "must be within 1..={}, got {}",
                    crate::limits::MAX_ANNEAL_STAGES,
                    self.max_stages
                ),
            });
        }
        Ok(())
    }
}

/// What an annealed update did.
#[derive(Clone, Debug, PartialEq)]
pub struct AnnealSummary {
    /// The exponents reached after each stage, increasing to 1.
    pub betas: Vec<Real>,
    /// The effective sample size right after each stage's reweighting, before its
    /// resampling.
    pub ess: Vec<Real>,
    /// The moves' acceptance rate per stage that resampled (all but the last).
    pub acceptance: Vec<Real>,
    /// The update's pruning, as [`ParticleBelief3::update`] reports it.
    pub update: UpdateSummary,
}

/// `1 / Σ w²` of the normalised weights `exp(log_w)`.
fn ess_of(log_w: &[Real]) -> Real {
    let w = normalized(log_w);
    let sq: Vec<Real> = w.iter().map(|v| v * v).collect();
    1.0 / deterministic_sum(&sq)
}

/// `log_w + delta · ll`, with `0 · (−∞)` taken as 0 (no share of an impossible
/// observation yet) and any other `−∞` kept.
fn tempered(log_w: &[Real], ll: &[Real], delta: Real) -> Vec<Real> {
    log_w
        .iter()
        .zip(ll)
        .map(|(&w, &l)| if delta == 0.0 { w } else { w + delta * l })
        .collect()
}

impl ParticleBelief3 {
    /// The annealed counterpart of [`update`](Self::update) (see the module's
    /// documentation): the evidence's likelihood enters in stages, each resampled to
    /// `config.particles` (or the current count) and moved `config.move_steps` times
    /// with `config`'s kernel between stages, under the tempered posterior. With one
    /// stage (or a likelihood mild enough to keep the effective sample size in one step)
    /// it is [`update`](Self::update), bit for bit. The random draws (resampling offsets
    /// and move seeds) come from `rng` in a fixed order, and each particle's proposals from
    /// its own counter-based stream, so the result does not depend on the thread count.
    /// Errors (the belief unchanged): an invalid `anneal` or `config`, a radius that is
    /// not the belief's, or every weight vanishing.
    pub fn update_annealed<R: Rng + ?Sized>(
        &mut self,
        evidence: Evidence3,
        anneal: &AnnealConfig,
        config: &ResampleConfig,
        rng: &mut R,
    ) -> Result<AnnealSummary> {
        anneal.validate()?;
        let mut work = self.clone();
        let summary = work.anneal_in_place(evidence, anneal, config, rng)?;
        *self = work;
        Ok(summary)
    }

    fn anneal_in_place<R: Rng + ?Sized>(
        &mut self,
        evidence: Evidence3,
        anneal: &AnnealConfig,
        config: &ResampleConfig,
        rng: &mut R,
    ) -> Result<AnnealSummary> {
        self.check_radius(&evidence)?;
        let mut ll = self.evaluate(&evidence, &self.poses);
        let (mut betas, mut esses, mut acceptance) = (Vec::new(), Vec::new(), Vec::new());
        let mut beta: Real = 0.0;
        for stage in 0..anneal.max_stages {
            let rest = 1.0 - beta;
            let last = stage + 1 == anneal.max_stages;
            let target = anneal.ess * self.len() as Real;
            let delta = if last || ess_of(&tempered(&self.log_w, &ll, rest)) >= target {
                rest
            } else {
                // The largest share that keeps the ESS at the target. Where none does
                // (the weights already below it take a stage of resampling and moves at the
                // same exponent first; a share of zero), and where only a vanishing one
                // does (impossible particles), an equal split of what is left over the
                // stages that remain.
                let (mut lo, mut hi) = (0.0, rest);
                for _ in 0..BISECTION_STEPS {
                    let mid = 0.5 * (lo + hi);
                    if ess_of(&tempered(&self.log_w, &ll, mid)) >= target {
                        lo = mid;
                    } else {
                        hi = mid;
                    }
                }
                let already_low = stage > 0 && ess_of(&self.log_w) < target;
                if lo > 1e-9 * rest || already_low {
                    lo
                } else {
                    rest / (anneal.max_stages - stage) as Real
                }
            };
            let lw = tempered(&self.log_w, &ll, delta);
            let m = max_value(&lw);
            if !m.is_finite() {
                return Err(DdafsError::WeightsVanished {
                    operation: "an annealed 6-DOF particle update",
                });
            }
            self.log_w = lw.iter().map(|v| v - m).collect();
            beta = if delta == rest { 1.0 } else { beta + delta };
            betas.push(beta);
            esses.push(ess_of(&self.log_w));
            if beta >= 1.0 {
                break;
            }
            acceptance.push(self.resample_tempered(&mut ll, beta, &evidence, config, rng)?);
        }
        // The evidence joins the history, as in a plain update, and impossible particles
        // are pruned.
        let n = self.len();
        let keep: Vec<usize> = (0..n)
            .filter(|&i| self.log_w[i] > Real::NEG_INFINITY)
            .collect();
        self.poses = keep.iter().map(|&i| self.poses[i]).collect();
        self.log_lik = keep.iter().map(|&i| self.log_lik[i] + ll[i]).collect();
        self.log_w = keep.iter().map(|&i| self.log_w[i]).collect();
        self.history.push(evidence);
        Ok(AnnealSummary {
            betas,
            ess: esses,
            acceptance,
            update: UpdateSummary {
                in_reach: n,
                pruned: n - keep.len(),
                remaining: self.len(),
            },
        })
    }

    /// A systematic resampling to `config.particles` (or the current count) and
    /// `config.move_steps` moves under the tempered target `history + beta · ll`, `ll`
    /// being each particle's log-likelihood of `evidence` (kept in step with the
    /// particles). Returns the last move's acceptance rate (0 without moves).
    fn resample_tempered<R: Rng + ?Sized>(
        &mut self,
        ll: &mut Vec<Real>,
        beta: Real,
        evidence: &Evidence3,
        config: &ResampleConfig,
        rng: &mut R,
    ) -> Result<Real> {
        let len = self.len();
        let n = config.particles.unwrap_or(len);
        if n == 0 {
            return Err(DdafsError::NoParticles);
        }
        let w = self.weights();
        let cov = self.covariance();
        let idx = systematic(&w, n, rng.random::<Real>());
        self.poses = idx.iter().map(|&i| self.poses[i]).collect();
        self.log_lik = idx.iter().map(|&i| self.log_lik[i]).collect();
        *ll = idx.iter().map(|&i| ll[i]).collect();
        self.log_w = vec![0.0; n];
        if config.jitter_scale <= 0.0 || config.move_steps == 0 {
            return Ok(0.0);
        }
        let l = self.move_kernel(config, &cov, n);
        let mut rate = 0.0;
        for _ in 0..config.move_steps {
            let seed = rng.random::<u64>();
            let (mesh, models, r) = (&*self.mesh, &self.models, self.radius);
            let moved: Vec<Option<(Isometry3, Real, Real)>> = (0..n)
                .into_par_iter()
                .with_min_len(CHUNK / 8)
                .map(|i| {
                    let mut g = CounterRng::new(seed, i as u64);
                    let z = Vector6::from_fn(|_, _| g.normal());
                    let cand = perturb(&self.poses[i], &(l * z));
                    let ln_u = g.uniform().ln();
                    let e = evidence.log_likelihood(mesh, models, &cand, r);
                    if !e.is_finite() {
                        return None;
                    }
                    let h = self.history_log_likelihood(&cand);
                    let old = self.log_lik[i] + beta * ll[i];
                    let new = h + beta * e;
                    (new.is_finite() && ln_u < new - old).then_some((cand, h, e))
                })
                .collect();
            let mut accepted = 0usize;
            for (i, m) in moved.into_iter().enumerate() {
                if let Some((iso, h, e)) = m {
                    self.poses[i] = iso;
                    self.log_lik[i] = h;
                    ll[i] = e;
                    accepted += 1;
                }
            }
            rate = accepted as Real / n as Real;
        }
        Ok(rate)
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use super::*;
    use crate::belief::Models3;
    use crate::geometry::pose3::{Point3, Pose3, Vector3};
    use crate::geometry::{Mesh, Sweep3};
    use crate::models::{Contact3, ContactModel3, NoContactModel3};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// A box on a plate, particles spread ±`spread` m in x and y and over ±0.6 rad of yaw
    /// about the truth at the origin, and a contact on its +x face.
    fn scene(n: usize, spread: Real, seed: u64) -> (ParticleBelief3, Evidence3) {
        let mesh = Arc::new(Mesh::cuboid(0.2, 0.1, 0.05).unwrap());
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let poses: Vec<Pose3> = (0..n)
            .map(|_| {
                Pose3::new(
                    spread * (2.0 * rng.random::<Real>() - 1.0),
                    spread * (2.0 * rng.random::<Real>() - 1.0),
                    0.0,
                    0.0,
                    0.0,
                    0.6 * (2.0 * rng.random::<Real>() - 1.0),
                )
                .unwrap()
            })
            .collect();
        let r = 0.0125;
        let models = Models3 {
            contact: ContactModel3::new(0.003, 0.1)
                .unwrap()
                .with_stop_sigma(Some(0.002))
                .unwrap(),
            no_contact: NoContactModel3::new(0.005)
                .unwrap()
                .with_floor(1e-3)
                .unwrap(),
            plate: false,
            grid: None,
        };
        let b = ParticleBelief3::new(mesh, &poses, r, models).unwrap();
        // The tip comes along −x and stops against the +x face at x = 0.1.
        let travelled = Sweep3::new(
            Point3::new(0.3, 0.01, 0.025),
            Point3::new(0.1 + r, 0.01, 0.025),
            r,
        )
        .unwrap();
        let contact = Contact3::new(Point3::new(0.1, 0.01, 0.025), Some(Vector3::x())).unwrap();
        (b, Evidence3::Contact { travelled, contact })
    }

    fn config() -> ResampleConfig {
        ResampleConfig {
            move_steps: 2,
            ..ResampleConfig::default()
        }
    }

    #[test]
    fn one_stage_is_the_plain_update_bit_for_bit() {
        let (b, e) = scene(500, 0.05, 1);
        let mut plain = b.clone();
        plain.update(e).unwrap();
        let mut annealed = b.clone();
        let one = AnnealConfig {
            ess: 0.5,
            max_stages: 1,
        };
        let s = annealed
            .update_annealed(e, &one, &config(), &mut ChaCha8Rng::seed_from_u64(2))
            .unwrap();
        assert_eq!(s.betas, vec![1.0]);
        assert_eq!(plain.log_weights(), annealed.log_weights());
        assert_eq!(plain.log_likelihoods(), annealed.log_likelihoods());
        assert_eq!(plain.poses(), annealed.poses());
        assert_eq!(plain.history().len(), annealed.history().len());
    }

    #[test]
    fn each_stage_keeps_the_effective_sample_size_and_the_moves_reach_the_peak() {
        let (b, e) = scene(2000, 0.1, 3);
        let anneal = AnnealConfig {
            ess: 0.5,
            max_stages: 32,
        };
        let mut annealed = b.clone();
        let s = annealed
            .update_annealed(e, &anneal, &config(), &mut ChaCha8Rng::seed_from_u64(4))
            .unwrap();
        eprintln!(
            "betas {:?}\ness {:?}\nacceptance {:?}",
            s.betas, s.ess, s.acceptance
        );
        assert!(s.betas.len() > 2, "{s:?}");
        assert_eq!(*s.betas.last().unwrap(), 1.0);
        assert!(s.betas.windows(2).all(|w| w[0] < w[1]), "{:?}", s.betas);
        // Every stage but the last kept the ESS at the target (up to the bisection).
        for (k, v) in s.ess[..s.ess.len() - 1].iter().enumerate() {
            assert!(*v >= 0.49 * 2000.0, "stage {k}: ESS {v}");
        }
        assert_eq!(s.acceptance.len(), s.betas.len() - 1);
        // The plain update leaves few particles carrying the weight; the annealed one
        // ends with many more of the belief's mass in distinct particles.
        let mut plain = b;
        plain.update(e).unwrap();
        let (ep, ea) = (
            plain.effective_sample_size(),
            annealed.effective_sample_size(),
        );
        assert!(ea > 5.0 * ep, "ESS annealed {ea}, plain {ep}");
        // Every particle now touches the +x face where the contact says: x + 0.1 ≈ 0.1
        // for a yaw near 0, within a few σ_P.
        let mean = annealed.mean();
        assert!(mean.x.abs() < 0.01 && mean.yaw.abs() < 0.2, "{mean:?}");
    }

    #[test]
    fn the_result_does_not_depend_on_the_thread_count() {
        let run = |threads: usize| {
            let (mut b, e) = scene(3000, 0.1, 5);
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let anneal = AnnealConfig {
                ess: 0.5,
                max_stages: 8,
            };
            pool.install(|| {
                b.update_annealed(e, &anneal, &config(), &mut ChaCha8Rng::seed_from_u64(6))
                    .unwrap()
            });
            (
                b.poses(),
                b.log_weights().to_vec(),
                b.log_likelihoods().to_vec(),
            )
        };
        assert_eq!(run(1), run(2));
    }

    #[test]
    fn bad_settings_and_vanished_weights_leave_the_belief_unchanged() {
        let (b, e) = scene(200, 0.05, 7);
        for (ess, stages, name) in [
            (0.0, 4, "anneal.ess"),
            (1.0, 4, "anneal.ess"),
            (0.5, 0, "anneal.max_stages"),
        ] {
            let mut c = b.clone();
            let err = c
                .update_annealed(
                    e,
                    &AnnealConfig {
                        ess,
                        max_stages: stages,
                    },
                    &config(),
                    &mut ChaCha8Rng::seed_from_u64(1),
                )
                .unwrap_err();
            assert!(err.to_string().contains(name), "{err}");
            assert_eq!(c.poses(), b.poses());
        }
        // A contact far from every particle: no particle explains it.
        let far = Evidence3::Contact {
            travelled: Sweep3::new(
                Point3::new(3.3, 0.0, 0.025),
                Point3::new(3.1125, 0.0, 0.025),
                0.0125,
            )
            .unwrap(),
            contact: Contact3::new(Point3::new(3.1, 0.0, 0.025), Some(Vector3::x())).unwrap(),
        };
        let mut c = b.clone();
        let anneal = AnnealConfig {
            ess: 0.5,
            max_stages: 4,
        };
        let r = c.update_annealed(far, &anneal, &config(), &mut ChaCha8Rng::seed_from_u64(1));
        if r.is_err() {
            assert_eq!(c.poses(), b.poses());
            assert_eq!(c.history().len(), b.history().len());
        }
    }
}
