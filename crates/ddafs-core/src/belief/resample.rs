//! Explicit resampling of a particle belief: systematic (low-variance) with regularisation.

use nalgebra::{Cholesky, Matrix3, Vector3};
use rand::Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use crate::belief::particles::ParticleBelief;
use crate::error::{check_finite, DdafsError, Result};
use crate::math::Real;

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
    /// Number of particles after resampling; `None` keeps the current number. Setting it to
    /// the initial count lets a belief recover the particles that pruning removed.
    pub particles: Option<usize>,
}

impl Default for ResampleConfig {
    fn default() -> Self {
        Self {
            jitter_scale: 1.0,
            min_std_linear: 1e-4,
            min_std_angular: 1e-3,
            max_std_noise_scale: Some(0.5),
            particles: None,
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
            particles: None,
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
        Ok(())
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
        let n = config.particles.unwrap_or(len);
        let w = self.weights();
        let cov = self.covariance();
        let step = 1.0 / n as Real;
        let u0 = rng.random::<Real>() * step;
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
        let mut x: Vec<Real> = idx.iter().map(|&i| self.x[i]).collect();
        let mut y: Vec<Real> = idx.iter().map(|&i| self.y[i]).collect();
        let mut yaw: Vec<Real> = idx.iter().map(|&i| self.yaw[i]).collect();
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
            for k in 0..n {
                let z = Vector3::new(
                    rng.sample::<Real, _>(StandardNormal),
                    rng.sample::<Real, _>(StandardNormal),
                    rng.sample::<Real, _>(StandardNormal),
                );
                let j = l * z;
                x[k] += j[0];
                y[k] += j[1];
                yaw[k] += j[2];
            }
        }
        self.set_particles(x, y, yaw);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::ConvexPolygon;
    use crate::math::Pose2;
    use crate::models::ContactModel;
    use rand::SeedableRng;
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
        assert!(ResampleConfig {
            jitter_scale: -1.0,
            ..Default::default()
        }
        .validate()
        .is_err());
    }
}
