//! Explicit resampling of a particle belief: systematic (low-variance) with regularisation.

use nalgebra::{Cholesky, Matrix3, Vector3};
use rand::Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use crate::belief::moves::{run_moves, MoveParticles};
use crate::belief::particles::{
    accept_move, history_log_likelihood, move_evaluation_order, prepare_mu_grid, Evidence,
    MoveScratch, ParticleBelief,
};
use crate::error::{check_finite, DdafsError, Result};
use crate::geometry::ConvexPolygon;
use crate::models::SweptAreaModel;
use std::f64::consts::TAU;

use rayon::prelude::*;

use crate::belief::weights::CHUNK;
use crate::geometry::AreaScratch;
use crate::math::{wrap_positive, Point2, Real};

/// How [`ParticleBelief::resample_with`] regularises.
///
/// After systematic resampling, each particle moves by `h · L z`, z standard normal, where
/// `L Lᵀ` is the belief's weighted covariance before resampling (yaw wrapped to the
/// symmetry period) and `h = jitter_scale · (4 / ((d + 2) n))^{1/(d + 4)}` with d = 3, the
/// Gaussian-kernel optimal bandwidth (Silverman). Each standard deviation is floored at
/// `min_std_linear` / `min_std_angular` so that a collapsed cloud can spread again.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ResampleConfig {
    /// Multiplies the optimal kernel bandwidth; 0 disables regularisation.
    pub jitter_scale: Real,
    /// Floor on the x and y standard deviations used for the jitter, metres.
    pub min_std_linear: Real,
    /// Floor on the yaw standard deviation used for the jitter, radians.
    pub min_std_angular: Real,
    /// Cap on each jitter standard deviation, as a multiple of the contact model's noise
    /// (σ_P for x and y, σ_n for yaw); `None` leaves the jitter uncapped. A global kernel on
    /// a multi-modal or thin posterior (right after a contact) would otherwise blur the
    /// particles far beyond what one measurement resolves.
    pub max_std_noise_scale: Option<Real>,
    /// Metropolis–Hastings move steps after resampling (resample-move). With `0`, the
    /// kernel below is applied once as plain jitter (a regularised particle filter). With
    /// `k > 0`, the resampled particles are not jittered; instead each makes `k` random-walk
    /// proposals with that kernel, accepted by the likelihood of the whole
    /// [`history`](ParticleBelief::history), which leaves the posterior invariant and lets a
    /// depleted cloud spread over it again.
    pub move_steps: usize,
    /// Number of particles after resampling; `None` keeps the current number. Setting it to
    /// the initial count lets a belief recover the particles that pruning removed. With
    /// [`kld`](Self::kld), the most particles.
    pub particles: Option<usize>,
    /// KLD-adaptive particle count ([`KldConfig`]); `None` (the default, the paper's fixed
    /// count) resamples to [`particles`](Self::particles).
    #[serde(default)]
    pub kld: Option<KldConfig>,
    /// Which resampled particles make the moves ([`MoveParticles`]): all of them (the
    /// default) or only the later copies of a particle selected more than once.
    #[serde(default)]
    pub move_particles: MoveParticles,
    /// Stop the moves once the accepted proposals, summed over the steps, reach this many
    /// per moving particle (at most [`move_steps`](Self::move_steps) steps); `None` (the
    /// default): always `move_steps`.
    #[serde(default)]
    pub move_until_accepted: Option<Real>,
}

/// KLD-sampling (Fox, "Adapting the sample size in particle filters through KLD-sampling",
/// IJRR 2003): the number of particles after resampling is the smallest that keeps, with
/// probability `1 − δ`, the Kullback–Leibler divergence between the particles' histogram
/// and the belief's below `epsilon`, over a histogram of `(x, y, yaw)` bins:
/// `n = (k − 1) / (2ε) · (1 − 2 / (9(k − 1)) + √(2 / (9(k − 1))) z)³` (Fox's Eq. 13, the
/// Wilson–Hilferty approximation of the χ² quantile), with `k` the number of bins that a
/// systematic resampling to the largest count occupies and `z` the standard normal
/// `1 − δ` quantile; clamped to `[min_particles, particles]`. The count follows the
/// belief's spread: thin beliefs (converged) get few particles, spread ones many. Changes
/// results, so it is off unless a task asks for it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KldConfig {
    /// ε, the bound on the Kullback–Leibler divergence (nats).
    pub epsilon: Real,
    /// z, the upper `1 − δ` quantile of the standard normal (2.33 for δ = 0.01).
    pub z: Real,
    /// Side of the histogram's x and y bins, metres.
    pub bin_linear: Real,
    /// Width of the histogram's yaw bins, radians (yaw taken modulo the shape's symmetry).
    pub bin_angular: Real,
    /// The fewest particles kept.
    pub min_particles: usize,
}

impl KldConfig {
    /// Checks every field: ε, z and the bins positive and finite, `min_particles ≥ 1`.
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("kld.epsilon", self.epsilon),
            ("kld.z", self.z),
            ("kld.bin_linear", self.bin_linear),
            ("kld.bin_angular", self.bin_angular),
        ] {
            crate::error::check_positive(name, v)?;
        }
        if self.min_particles == 0 {
            return Err(DdafsError::InvalidArgument {
                name: "kld.min_particles",
                reason: "must be at least 1".into(),
            });
        }
        Ok(())
    }

    /// Fox's bound for `k` occupied bins (before clamping): 1 for `k ≤ 1`.
    pub fn count_for_bins(&self, k: usize) -> usize {
        if k <= 1 {
            return 1;
        }
        let km1 = (k - 1) as Real;
        let a = 2.0 / (9.0 * km1);
        let n = km1 / (2.0 * self.epsilon) * (1.0 - a + a.sqrt() * self.z).powi(3);
        if n.is_finite() {
            n.ceil().min(crate::limits::MAX_PARTICLES as Real) as usize
        } else {
            crate::limits::MAX_PARTICLES
        }
    }
}

/// Systematic (low-variance) selection of `n` indices by the normalised weights `w`, with
/// the offset `u01 · (1 / n)`; non-decreasing.
pub(crate) fn systematic(w: &[Real], n: usize, u01: Real) -> Vec<usize> {
    let len = w.len();
    let step = 1.0 / n as Real;
    let u0 = u01 * step;
    let mut idx = Vec::with_capacity(n);
    let mut acc = w[0];
    let mut i = 0;
    for k in 0..n {
        let u = u0 + k as Real * step;
        while u > acc && i + 1 < len {
            i += 1;
            acc += w[i];
        }
        idx.push(i);
    }
    idx
}

impl Default for ResampleConfig {
    fn default() -> Self {
        Self {
            jitter_scale: 1.0,
            min_std_linear: 1e-4,
            min_std_angular: 1e-3,
            max_std_noise_scale: Some(0.5),
            move_steps: 0,
            particles: None,
            kld: None,
            move_particles: MoveParticles::All,
            move_until_accepted: None,
        }
    }
}

impl ResampleConfig {
    /// Plain systematic resampling, without jitter.
    pub fn no_jitter() -> Self {
        Self {
            jitter_scale: 0.0,
            min_std_linear: 0.0,
            min_std_angular: 0.0,
            max_std_noise_scale: None,
            move_steps: 0,
            particles: None,
            kld: None,
            move_particles: MoveParticles::All,
            move_until_accepted: None,
        }
    }

    fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("jitter_scale", self.jitter_scale),
            ("min_std_linear", self.min_std_linear),
            ("min_std_angular", self.min_std_angular),
        ] {
            check_finite(name, v)?;
            if v < 0.0 {
                return Err(DdafsError::InvalidArgument {
                    name,
                    reason: format!("must be non-negative, got {v}"),
                });
            }
        }
        if let Some(v) = self.max_std_noise_scale {
            check_finite("max_std_noise_scale", v)?;
            if v <= 0.0 {
                return Err(DdafsError::InvalidArgument {
                    name: "max_std_noise_scale",
                    reason: format!("must be positive, got {v}"),
                });
            }
        }
        if self.particles == Some(0) {
            return Err(DdafsError::NoParticles);
        }
        if let Some(k) = &self.kld {
            k.validate()?;
        }
        crate::belief::moves::validate(self)
    }
}

impl ParticleBelief {
    /// Systematic resampling with the default regularisation ([`ResampleConfig::default`]).
    pub fn resample<R: Rng + ?Sized>(&mut self, rng: &mut R) {
        self.resample_with(&ResampleConfig::default(), rng)
            .expect("the default resampling configuration is valid");
    }

    /// Systematic (low-variance) resampling to `config.particles` (default: the current
    /// number), then the
    /// regularisation jitter of `config`. Weights become uniform. Draws one uniform and,
    /// with jitter, three normals per particle, in particle order, so the result depends
    /// only on the RNG's state.
    pub fn resample_with<R: Rng + ?Sized>(
        &mut self,
        config: &ResampleConfig,
        rng: &mut R,
    ) -> Result<()> {
        config.validate()?;
        let len = self.len();
        let n_max = config.particles.unwrap_or(len);
        let w = self.weights();
        let cov = self.covariance();
        let u01 = rng.random::<Real>();
        let n = match &config.kld {
            // A floor at or above the cap: the count is the cap, whatever the bins.
            Some(k) if k.min_particles < n_max => {
                self.kld_count(k, &systematic(&w, n_max, u01), n_max)
            }
            _ => n_max,
        };
        let idx = systematic(&w, n, u01);
        let mut x: Vec<Real> = idx.iter().map(|&i| self.x[i]).collect();
        let mut y: Vec<Real> = idx.iter().map(|&i| self.y[i]).collect();
        let mut yaw: Vec<Real> = idx.iter().map(|&i| self.yaw[i]).collect();
        let log_lik: Vec<Real> = idx.iter().map(|&i| self.log_lik[i]).collect();
        if config.jitter_scale > 0.0 {
            let d = 3.0;
            let h = config.jitter_scale * (4.0 / ((d + 2.0) * n as Real)).powf(1.0 / (d + 4.0));
            let floor = Vector3::new(
                config.min_std_linear,
                config.min_std_linear,
                config.min_std_angular,
            );
            let mut c = cov;
            for k in 0..3 {
                c[(k, k)] = c[(k, k)].max(floor[k] * floor[k]);
            }
            let l = Cholesky::new(c).map(|ch| ch.l()).unwrap_or_else(|| {
                Matrix3::from_diagonal(&c.diagonal().map(|v| v.max(0.0).sqrt()))
            });
            let mut l = l * h;
            if let Some(k) = config.max_std_noise_scale {
                let m = self.contact_model();
                let cap = [k * m.sigma_p(), k * m.sigma_p(), k * m.sigma_n()];
                for (i, &c) in cap.iter().enumerate() {
                    let sd = l.row(i).norm();
                    if sd > c {
                        l.row_mut(i).scale_mut(c / sd);
                    }
                }
            }
            if config.move_steps > 0 {
                self.set_particles(x, y, yaw, log_lik, Some(&idx));
                run_moves(config, &idx, rng, |seed, mask| {
                    self.move_step(&l, seed, mask)
                });
                return Ok(());
            }
            for k in 0..n {
                let z = Vector3::new(
                    rng.sample::<Real, _>(StandardNormal),
                    rng.sample::<Real, _>(StandardNormal),
                    rng.sample::<Real, _>(StandardNormal),
                );
                let j = l * z;
                let moved = Point2::new(x[k] + j[0], y[k] + j[1]);
                if self.support().is_some_and(|b| !b.contains(&moved)) {
                    continue;
                }
                x[k] = moved.x;
                y[k] = moved.y;
                yaw[k] += j[2];
            }
        }
        // Plain jitter moved the particles away from where their likelihoods were
        // evaluated: recompute them against the history.
        // A jittered yaw is not its source's: `set_particles` recomputes its trig.
        self.set_particles(x, y, yaw, log_lik, Some(&idx));
        if config.jitter_scale > 0.0 && !self.history.is_empty() {
            self.refresh_log_likelihoods();
        }
        Ok(())
    }

    /// The KLD-sampling count ([`KldConfig`]) for the resampled indices `idx`
    /// (non-decreasing), clamped to `[min(min_particles, n_max), n_max]`.
    fn kld_count(&self, k: &KldConfig, idx: &[usize], n_max: usize) -> usize {
        let period = self.shape().yaw_period();
        let mut bins: Vec<(i64, i64, i64)> = Vec::with_capacity(idx.len());
        let mut last = usize::MAX;
        for &i in idx {
            if i == last {
                continue;
            }
            last = i;
            let yaw = wrap_positive(self.yaw[i], period);
            bins.push((
                (self.x[i] / k.bin_linear).floor() as i64,
                (self.y[i] / k.bin_linear).floor() as i64,
                (yaw / k.bin_angular).floor() as i64,
            ));
        }
        bins.sort_unstable();
        bins.dedup();
        k.count_for_bins(bins.len())
            .clamp(k.min_particles.min(n_max), n_max)
    }

    /// Recomputes every particle's log-likelihood of the whole history.
    fn refresh_log_likelihoods(&mut self) {
        let shape = self.shape().clone();
        let nc = self.no_contact_model();
        let history = &self.history;
        let models = area_models(&shape, history);
        let grid = self.mu_grid().map(|mus| prepare_mu_grid(history, &mus));
        let (xs, ys, yaws, cs, ss) = (&self.x, &self.y, &self.yaw, &self.cos, &self.sin);
        let ll: Vec<Real> = (0..xs.len())
            .into_par_iter()
            .with_min_len(CHUNK)
            .map_init(AreaScratch::new, |scr, i| {
                let q = (xs[i], ys[i], yaws[i], cs[i], ss[i]);
                match &grid {
                    Some(g) => {
                        history_log_likelihood(history, &models, Some(g), &shape, &nc, q, scr)
                    }
                    None => history
                        .iter()
                        .zip(&models)
                        .map(|(e, m)| e.log_likelihood_in(m, &shape, &nc, q, scr))
                        .sum(),
                }
            })
            .collect();
        self.log_lik = ll;
    }

    /// One Metropolis–Hastings random-walk step per particle with proposal `L z`, z standard
    /// normal, targeting the likelihood of the history (flat prior). Per-particle random
    /// numbers come from `seed` and the particle's index, so the result does not depend on
    /// the number of threads. Particles whose `mask` entry is false stay. Returns the number
    /// of proposals accepted.
    fn move_step(&mut self, l: &Matrix3<Real>, seed: u64, mask: Option<&[bool]>) -> usize {
        let shape = self.shape().clone();
        let nc = self.no_contact_model();
        let support = self.support();
        let history = &self.history;
        let models = area_models(&shape, history);
        let grid = self.mu_grid().map(|mus| prepare_mu_grid(history, &mus));
        let order = move_evaluation_order(history);
        let (xs, ys, yaws, lls) = (&self.x, &self.y, &self.yaw, &self.log_lik);
        type Moved = Option<(Real, Real, Real, Real, Real, Real)>;
        let moved: Vec<Moved> = (0..xs.len())
            .into_par_iter()
            .with_min_len(CHUNK / 4)
            .map_init(MoveScratch::default, |scr, i| {
                if mask.is_some_and(|m| !m[i]) {
                    return None;
                }
                let mut r = CounterRng::new(seed, i as u64);
                let z = Vector3::new(r.fast_normal(), r.fast_normal(), r.fast_normal());
                let d = l * z;
                let (x, y) = (xs[i] + d[0], ys[i] + d[1]);
                if support.is_some_and(|b| !b.contains(&Point2::new(x, y))) {
                    return None;
                }
                // The proposal's yaw wrapped to [0, 2π) before its cosine and sine: the models
                // are periodic in the yaw, and an accepted pose is stored wrapped.
                let yaw = wrap_positive(yaws[i] + d[2], TAU);
                // As `refresh_trig` computes them, so that a restored belief matches.
                let (c, s) = (yaw.cos(), yaw.sin());
                let q = (x, y, yaw, c, s);
                let ll = match &grid {
                    Some(g) => {
                        let ll = history_log_likelihood(
                            history,
                            &models,
                            Some(g),
                            &shape,
                            &nc,
                            q,
                            &mut scr.area,
                        );
                        if ll == Real::NEG_INFINITY {
                            return None;
                        }
                        let u = r.uniform();
                        (u.ln() < ll - lls[i]).then_some(ll)?
                    }
                    // The uniform is the particle's fourth draw either way.
                    None => {
                        let ln_u = r.uniform().ln();
                        accept_move(history, &models, &order, &shape, &nc, q, lls[i], ln_u, scr)?
                    }
                };
                Some((x, y, yaw, c, s, ll))
            })
            .collect();
        let mut accepted = 0;
        for (i, m) in moved.into_iter().enumerate() {
            if let Some((x, y, yaw, c, s, ll)) = m {
                self.x[i] = x;
                self.y[i] = y;
                self.yaw[i] = yaw;
                self.cos[i] = c;
                self.sin[i] = s;
                self.log_lik[i] = ll;
                accepted += 1;
            }
        }
        accepted
    }
}

/// Each piece of evidence's area model, built once per pass over the particles.
fn area_models<'a>(shape: &'a ConvexPolygon, history: &[Evidence]) -> Vec<SweptAreaModel<'a>> {
    history
        .iter()
        .map(|e| SweptAreaModel::with_a_max(shape, &e.sweep, e.a_max))
        .collect()
}

/// A counter-based generator (SplitMix64 over `seed`, particle index and draw count): each
/// particle's stream is fixed by its index, whatever thread runs it. S3's resample-move
/// (`particles3`) draws from it too.
pub(crate) struct CounterRng {
    state: u64,
}

impl CounterRng {
    /// The stream of particle `index` under `seed`.
    pub(crate) fn new(seed: u64, index: u64) -> Self {
        Self {
            state: seed ^ index.wrapping_mul(0xD1B5_4A32_D192_ED03),
        }
    }

    fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform on (0, 1).
    pub(crate) fn uniform(&mut self) -> Real {
        ((self.next_u64() >> 11) as Real + 0.5) * (1.0 / (1u64 << 53) as Real)
    }

    /// Standard normal by the ziggurat method (`rand_distr::StandardNormal`): about one
    /// 64-bit draw and no transcendental call in 98.8% of the draws.
    pub(crate) fn fast_normal(&mut self) -> Real {
        self.sample(StandardNormal)
    }

    /// Standard normal (Box–Muller, one of the pair).
    pub(crate) fn normal(&mut self) -> Real {
        let u1 = self.uniform();
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (TAU * u2).cos()
    }
}

impl rand::RngCore for CounterRng {
    fn next_u32(&mut self) -> u32 {
        (self.next_u64() >> 32) as u32
    }

    fn next_u64(&mut self) -> u64 {
        CounterRng::next_u64(self)
    }

    fn fill_bytes(&mut self, dst: &mut [u8]) {
        for chunk in dst.chunks_mut(8) {
            let b = CounterRng::next_u64(self).to_le_bytes();
            chunk.copy_from_slice(&b[..chunk.len()]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::ConvexPolygon;
    use crate::math::Pose2;
    use crate::models::ContactModel;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn belief() -> ParticleBelief {
        let s = ConvexPolygon::rectangle(0.2, 0.1).unwrap();
        let poses: Vec<Pose2> = (0..1000)
            .map(|i| Pose2::new(i as f64 * 1e-3, 0.0, 0.5).unwrap())
            .collect();
        let w: Vec<f64> = (0..1000)
            .map(|i| if i < 100 { 1.0 } else { 1e-6 })
            .collect();
        ParticleBelief::new(&s, &poses, 0.01, Some(&w), ContactModel::PAPER).unwrap()
    }

    #[test]
    fn systematic_without_jitter_follows_weights() {
        let mut b = belief();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        b.resample_with(&ResampleConfig::no_jitter(), &mut rng)
            .unwrap();
        assert_eq!(b.len(), 1000);
        let heavy = b.xs().iter().filter(|&&x| x < 0.1).count();
        // Expected share 100 / (100 + 900e-6) ≈ 0.99999 of 1000.
        assert!(heavy >= 998, "{heavy}");
        assert!((b.effective_sample_size() - 1000.0).abs() < 1e-6);
    }

    #[test]
    fn jitter_is_seeded_and_scaled() {
        let mut a = belief();
        let mut b = belief();
        a.resample(&mut ChaCha8Rng::seed_from_u64(3));
        b.resample(&mut ChaCha8Rng::seed_from_u64(3));
        assert_eq!(a.poses(), b.poses());
        let mut c = belief();
        c.resample(&mut ChaCha8Rng::seed_from_u64(4));
        assert_ne!(a.poses(), c.poses());
        // The spread stays of the order of the original (x std ≈ 0.029 for the heavy part).
        let sx = a.covariance()[(0, 0)].sqrt();
        assert!(sx > 0.02 && sx < 0.05, "{sx}");
        assert!(matches!(
            ResampleConfig {
                jitter_scale: -1.0,
                ..Default::default()
            }
            .validate(),
            Err(crate::DdafsError::InvalidArgument {
                name: "jitter_scale",
                ..
            })
        ));
    }

    /// A depleted cloud: every particle a copy of one pose 2 cm off the truth, with the
    /// evidence of contacts on the truth's four faces in its history.
    fn depleted() -> (ParticleBelief, Pose2) {
        use crate::geometry::Sweep;
        use crate::math::{Point2, Vector2};
        use crate::models::Contact;
        let s = ConvexPolygon::rectangle(0.2, 0.1).unwrap();
        let truth = Pose2::new(0.5, 0.5, 0.0).unwrap();
        let off = Pose2::new(0.52, 0.49, 0.05).unwrap();
        let mut b =
            ParticleBelief::new(&s, &vec![off; 2000], 0.01, None, ContactModel::PAPER).unwrap();
        for (p, n) in [
            (Point2::new(0.6, 0.5), Vector2::new(1.0, 0.0)),
            (Point2::new(0.4, 0.5), Vector2::new(-1.0, 0.0)),
            (Point2::new(0.5, 0.55), Vector2::new(0.0, 1.0)),
            (Point2::new(0.5, 0.45), Vector2::new(0.0, -1.0)),
        ] {
            let f = p + n * 0.01;
            let sweep = Sweep::new(f + n * 0.1, f, 0.01).unwrap();
            b.add_evidence(&sweep, Some(&Contact::new(p, Some(n)).unwrap()))
                .unwrap();
        }
        (b, truth)
    }

    /// The log-likelihood of a belief's whole history at `q`, evaluated directly.
    fn history_log_likelihood(b: &ParticleBelief, q: &Pose2) -> f64 {
        let (sn, cs) = q.yaw.sin_cos();
        let mut scr = crate::geometry::AreaScratch::new();
        b.history()
            .iter()
            .map(|e| {
                let qq = (q.x, q.y, q.yaw, cs, sn);
                e.log_likelihood(b.shape(), &b.no_contact_model(), qq, &mut scr)
            })
            .sum()
    }

    #[test]
    fn evidence_log_likelihoods_are_kept_per_particle() {
        let (b, _) = depleted();
        assert_eq!(b.history().len(), 4);
        let q = b.pose(0);
        let direct = history_log_likelihood(&b, &q);
        assert!((b.log_likelihoods()[0] - direct).abs() < 1e-9);
        // Adding evidence does not reweight.
        assert!(b.weights().iter().all(|w| (w - 1.0 / 2000.0).abs() < 1e-15));
    }

    #[test]
    fn resample_move_recovers_a_depleted_cloud() {
        let (mut b, truth) = depleted();
        let cfg = ResampleConfig {
            move_steps: 30,
            max_std_noise_scale: Some(1.0),
            min_std_linear: 0.005,
            min_std_angular: 0.05,
            ..ResampleConfig::default()
        };
        b.resample_with(&cfg, &mut ChaCha8Rng::seed_from_u64(9))
            .unwrap();
        let m = b.mean();
        let before = (0.52f64 - truth.x).hypot(0.49 - truth.y);
        let after = (m.x - truth.x).hypot(m.y - truth.y);
        assert!(
            after < 0.5 * before,
            "mean {m:?} did not move toward the truth"
        );
        assert!(b.covariance()[(0, 0)] > 0.0);
        // The moves keep every particle's likelihood consistent with its pose.
        let q = b.pose(7);
        let direct = history_log_likelihood(&b, &q);
        assert!((b.log_likelihoods()[7] - direct).abs() < 1e-9);
    }

    /// A belief of 2000 distinct poses around `depleted`'s, half of the weight on the first
    /// ten: a resampling selects those many times and the rest at most once.
    fn skewed() -> ParticleBelief {
        use crate::geometry::Sweep;
        use crate::math::{Point2, Vector2};
        use crate::models::Contact;
        let s = ConvexPolygon::rectangle(0.2, 0.1).unwrap();
        let poses: Vec<Pose2> = (0..2000)
            .map(|i| {
                let (x, y) = ((i % 40) as f64 * 1e-4, (i / 40) as f64 * 1e-4);
                Pose2::new(0.5 + x, 0.5 + y, 0.01).unwrap()
            })
            .collect();
        let w: Vec<f64> = (0..2000)
            .map(|i| if i < 10 { 100.0 } else { 1.0 })
            .collect();
        let mut c = ParticleBelief::new(&s, &poses, 0.01, Some(&w), ContactModel::PAPER).unwrap();
        let (p, n) = (Point2::new(0.6, 0.5), Vector2::new(1.0, 0.0));
        let f = p + n * 0.01;
        let sweep = Sweep::new(f + n * 0.1, f, 0.01).unwrap();
        c.add_evidence(&sweep, Some(&Contact::new(p, Some(n)).unwrap()))
            .unwrap();
        c
    }

    fn moving(extra: impl Fn(&mut ResampleConfig)) -> ResampleConfig {
        let mut cfg = ResampleConfig {
            move_steps: 5,
            max_std_noise_scale: Some(1.0),
            min_std_linear: 0.002,
            min_std_angular: 0.02,
            ..ResampleConfig::default()
        };
        extra(&mut cfg);
        cfg
    }

    #[test]
    fn copies_only_moves_the_later_copies() {
        let b = skewed();
        let mut all = b.clone();
        all.resample_with(&moving(|_| {}), &mut ChaCha8Rng::seed_from_u64(4))
            .unwrap();
        let mut copies = b.clone();
        copies
            .resample_with(
                &moving(|c| c.move_particles = MoveParticles::Copies),
                &mut ChaCha8Rng::seed_from_u64(4),
            )
            .unwrap();
        // The same selection: replay it without moves.
        let w = b.weights();
        let mut r = ChaCha8Rng::seed_from_u64(4);
        let idx = systematic(&w, b.len(), r.random::<Real>());
        let (mut stayed, mut moved_copies, mut moved_all) = (0, 0, 0);
        for (k, &i) in idx.iter().enumerate() {
            let first = k == 0 || idx[k - 1] != i;
            let same = copies.xs()[k] == b.xs()[i] && copies.ys()[k] == b.ys()[i];
            if first {
                assert!(same, "the first copy of {i} moved");
                stayed += 1;
            } else if !same {
                moved_copies += 1;
            }
            if all.xs()[k] != b.xs()[i] {
                moved_all += 1;
            }
        }
        assert!(
            stayed > 1000 && moved_copies > 200,
            "{stayed} {moved_copies}"
        );
        assert!(
            moved_all > stayed,
            "every particle moves by default: {moved_all}"
        );
        // Every particle's stored likelihood is still its pose's.
        for k in [0, 5, 999] {
            let direct = history_log_likelihood(&copies, &copies.pose(k));
            assert!((copies.log_likelihoods()[k] - direct).abs() < 1e-9);
        }
    }

    #[test]
    fn moves_stop_once_enough_proposals_are_accepted() {
        let b = skewed();
        // Five steps with the budget already met after the first: the result is the one
        // of a single step, and differs from five.
        let mut budget = b.clone();
        budget
            .resample_with(
                &moving(|c| c.move_until_accepted = Some(1e-9)),
                &mut ChaCha8Rng::seed_from_u64(6),
            )
            .unwrap();
        let mut one = b.clone();
        one.resample_with(
            &moving(|c| c.move_steps = 1),
            &mut ChaCha8Rng::seed_from_u64(6),
        )
        .unwrap();
        let mut five = b.clone();
        five.resample_with(&moving(|_| {}), &mut ChaCha8Rng::seed_from_u64(6))
            .unwrap();
        assert_eq!(budget.xs(), one.xs());
        assert_eq!(budget.yaws(), one.yaws());
        assert_ne!(budget.xs(), five.xs());
        // A budget never met: every step.
        let mut never = b.clone();
        never
            .resample_with(
                &moving(|c| c.move_until_accepted = Some(1e9)),
                &mut ChaCha8Rng::seed_from_u64(6),
            )
            .unwrap();
        assert_eq!(never.xs(), five.xs());
        // Invalid budgets are named, and leave the belief as it was.
        let mut bad = b.clone();
        let e = bad
            .resample_with(
                &moving(|c| c.move_until_accepted = Some(-1.0)),
                &mut ChaCha8Rng::seed_from_u64(6),
            )
            .unwrap_err();
        assert!(e.to_string().contains("move_until_accepted"), "{e}");
        assert_eq!(bad.xs(), b.xs());
    }

    #[test]
    fn the_schedule_does_not_depend_on_the_thread_count() {
        let b = skewed();
        let cfg = moving(|c| {
            c.move_particles = MoveParticles::Copies;
            c.move_until_accepted = Some(1.5);
        });
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let mut c = b.clone();
            pool.install(|| c.resample_with(&cfg, &mut ChaCha8Rng::seed_from_u64(8)))
                .unwrap();
            (
                c.xs().to_vec(),
                c.ys().to_vec(),
                c.yaws().to_vec(),
                c.log_likelihoods().to_vec(),
            )
        };
        assert_eq!(run(1), run(2));
    }

    #[test]
    fn moves_stay_in_the_support() {
        let (b, _) = depleted();
        let bounds = crate::geometry::Bounds::new(0.5, 0.0, 1.0, 1.0).unwrap();
        let mut b = b.with_support(bounds);
        let cfg = ResampleConfig {
            move_steps: 20,
            min_std_linear: 0.02,
            max_std_noise_scale: None,
            ..ResampleConfig::default()
        };
        b.resample_with(&cfg, &mut ChaCha8Rng::seed_from_u64(2))
            .unwrap();
        assert!(b.xs().iter().all(|&x| x >= 0.5), "a move left the support");
        let mut c =
            belief().with_support(crate::geometry::Bounds::new(0.0, -0.001, 1.0, 0.001).unwrap());
        c.resample(&mut ChaCha8Rng::seed_from_u64(2));
        assert!(c.ys().iter().all(|&y| y.abs() <= 0.001));
    }

    fn kld() -> KldConfig {
        KldConfig {
            epsilon: 0.05,
            z: 2.33,
            bin_linear: 0.002,
            bin_angular: 2f64.to_radians(),
            min_particles: 50,
        }
    }

    #[test]
    fn kld_count_follows_fox_bound() {
        let k = kld();
        assert_eq!(k.count_for_bins(0), 1);
        assert_eq!(k.count_for_bins(1), 1);
        // k = 50: 49 / 0.1 · (1 − 2/441 + √(2/441) · 2.33)³ = 749.86…
        assert_eq!(k.count_for_bins(50), 750);
        let mut last = 0;
        for b in [2, 3, 10, 100, 1000, 10_000] {
            let n = k.count_for_bins(b);
            assert!(n > last, "{b} bins: {n}");
            last = n;
        }
        // A tighter ε needs more particles.
        let tight = KldConfig { epsilon: 0.01, ..k };
        assert!(tight.count_for_bins(50) > 4 * k.count_for_bins(50));
        for bad in [
            KldConfig { epsilon: 0.0, ..k },
            KldConfig { z: f64::NAN, ..k },
            KldConfig {
                bin_linear: -1.0,
                ..k
            },
            KldConfig {
                min_particles: 0,
                ..k
            },
        ] {
            let cfg = ResampleConfig {
                kld: Some(bad),
                ..Default::default()
            };
            assert!(matches!(
                cfg.validate(),
                Err(DdafsError::InvalidArgument { name, .. }
                    | DdafsError::NonFinite { name, .. }
                    | DdafsError::NonPositive { name, .. })
                    if name.starts_with("kld.")
            ));
        }
    }

    #[test]
    fn kld_resampling_shrinks_thin_beliefs_and_keeps_spread_ones() {
        let s = ConvexPolygon::rectangle(0.2, 0.1).unwrap();
        let cfg = ResampleConfig {
            particles: Some(4000),
            kld: Some(kld()),
            ..ResampleConfig::default()
        };
        // Every particle within one bin: the floor.
        let thin: Vec<Pose2> = (0..4000)
            .map(|i| Pose2::new(0.5001 + (i % 7) as f64 * 1e-5, 0.5001, 0.01).unwrap())
            .collect();
        let mut b = ParticleBelief::new(&s, &thin, 0.01, None, ContactModel::PAPER).unwrap();
        b.resample_with(&cfg, &mut ChaCha8Rng::seed_from_u64(1))
            .unwrap();
        assert_eq!(b.len(), 50);
        // Spread over 20 cm and all yaws: thousands of bins, so the cap.
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let wide: Vec<Pose2> = (0..4000)
            .map(|_| {
                Pose2::new(
                    0.4 + 0.2 * rng.random::<f64>(),
                    0.4 + 0.2 * rng.random::<f64>(),
                    rng.random::<f64>() * TAU,
                )
                .unwrap()
            })
            .collect();
        let mut b = ParticleBelief::new(&s, &wide, 0.01, None, ContactModel::PAPER).unwrap();
        b.resample_with(&cfg, &mut ChaCha8Rng::seed_from_u64(1))
            .unwrap();
        assert_eq!(b.len(), 4000);
        // In between: a cloud of a few millimetres and degrees gets a count in between.
        let mid: Vec<Pose2> = (0..4000)
            .map(|_| {
                Pose2::new(
                    0.5 + 0.004 * rng.random::<f64>(),
                    0.5 + 0.004 * rng.random::<f64>(),
                    0.3 + 0.05 * rng.random::<f64>(),
                )
                .unwrap()
            })
            .collect();
        let mut b = ParticleBelief::new(&s, &mid, 0.01, None, ContactModel::PAPER).unwrap();
        b.resample_with(&cfg, &mut ChaCha8Rng::seed_from_u64(1))
            .unwrap();
        assert!(b.len() > 50 && b.len() < 4000, "{}", b.len());
        // Without KLD, the fixed count, and the same particles as before this option.
        let mut c = ParticleBelief::new(&s, &mid, 0.01, None, ContactModel::PAPER).unwrap();
        c.resample_with(
            &ResampleConfig { kld: None, ..cfg },
            &mut ChaCha8Rng::seed_from_u64(1),
        )
        .unwrap();
        assert_eq!(c.len(), 4000);
    }

    #[test]
    fn resample_move_is_identical_on_one_and_two_threads() {
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                let (mut b, _) = depleted();
                let cfg = ResampleConfig {
                    move_steps: 3,
                    ..ResampleConfig::default()
                };
                b.resample_with(&cfg, &mut ChaCha8Rng::seed_from_u64(4))
                    .unwrap();
                (b.poses(), b.log_likelihoods().to_vec())
            })
        };
        assert_eq!(run(1), run(2));
    }

    #[test]
    fn counter_rng_fast_normal_is_standard_normal_and_reproducible() {
        // Moments and tails of 200 000 draws over many particle streams.
        let n = 200_000u64;
        let (mut s1, mut s2, mut s4, mut tail) = (0.0, 0.0, 0.0, 0u64);
        for i in 0..n {
            let z = CounterRng::new(7, i).fast_normal();
            s1 += z;
            s2 += z * z;
            s4 += z.powi(4);
            tail += u64::from(z.abs() > 3.0);
        }
        let nf = n as f64;
        let (m, v) = (s1 / nf, s2 / nf);
        assert!(m.abs() < 0.01, "mean {m}");
        assert!((v - 1.0).abs() < 0.01, "variance {v}");
        assert!((s4 / nf - 3.0).abs() < 0.06, "fourth moment {}", s4 / nf);
        // P(|z| > 3) = 0.0027: 540 expected, sd 23.
        assert!((440..=640).contains(&tail), "{tail}");
        // A stream depends on its seed and index only.
        let a: Vec<f64> = (0..5)
            .map(|_| CounterRng::new(3, 11).fast_normal())
            .collect();
        let mut r = CounterRng::new(3, 11);
        let b: Vec<f64> = (0..5).map(|_| r.fast_normal()).collect();
        assert!(a.iter().all(|&x| x == a[0]));
        assert_eq!(b[0], a[0]);
        assert_ne!(b[0], b[1]);
    }

    #[test]
    fn moved_yaws_are_wrapped_and_their_trig_cached() {
        // Resampled copies take their source's cached trig, jittered and moved particles
        // compute theirs: every cache is `yaw.cos()`, `yaw.sin()` of the stored yaw, with
        // moves, with plain jitter, without jitter, and from yaws given unwrapped.
        for (steps, jitter) in [(3, 1.0), (0, 1.0), (0, 0.0), (3, 0.0)] {
            let (mut b, _) = depleted();
            // Unwrapped yaws: the belief stores them wrapped, so copies keep the cache.
            let yaws: Vec<Real> = b.yaws().iter().map(|y| y + 3.0 * TAU).collect();
            let poses: Vec<Pose2> = b
                .poses()
                .iter()
                .zip(&yaws)
                .map(|(q, &yaw)| Pose2 { yaw, ..*q })
                .collect();
            b.set_particles(
                poses.iter().map(|q| q.x).collect(),
                poses.iter().map(|q| q.y).collect(),
                yaws,
                b.log_likelihoods().to_vec(),
                None,
            );
            let cfg = ResampleConfig {
                move_steps: steps,
                jitter_scale: jitter,
                ..ResampleConfig::default()
            };
            b.resample_with(&cfg, &mut ChaCha8Rng::seed_from_u64(9))
                .unwrap();
            for i in 0..b.len() {
                let yaw = b.yaws()[i];
                assert!((0.0..TAU).contains(&yaw), "{yaw}");
                assert_eq!(b.cos[i].to_bits(), yaw.cos().to_bits(), "{steps} {jitter}");
                assert_eq!(b.sin[i].to_bits(), yaw.sin().to_bits(), "{steps} {jitter}");
            }
        }
    }
}
