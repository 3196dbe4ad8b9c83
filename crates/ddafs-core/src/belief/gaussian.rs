//! The linear-Gaussian estimator of the table's subtasks: a Gaussian prior over a few
//! parameters and scalar measurements with Gaussian noise
//! ([`ScalarMeasurement`]). The posterior's mode is found by Gauss–Newton over the prior
//! and all the evidence (exact in one step for a linear model, the Kalman filter's answer),
//! and its covariance is the inverse of the information at the mode (Laplace).
//!
//! Updates are transactional, like the particle filters': a measurement that is not
//! finite, or that leaves the information singular, returns an error and changes nothing.

use nalgebra::{DMatrix, DVector};

use crate::error::{DdafsError, Result};
use crate::math::Real;
use crate::models::table::ScalarMeasurement;
use crate::task::Dof;

/// The most parameters a [`GaussianBelief`] holds (a 6-DOF pose).
pub const MAX_GAUSSIAN_DIM: usize = 6;

/// A Gaussian belief over the parameters `dofs`, from a Gaussian prior and the scalar
/// measurements taken so far.
#[derive(Clone, Debug, PartialEq)]
pub struct GaussianBelief<M> {
    dofs: Vec<Dof>,
    prior_mean: DVector<Real>,
    prior_info: DMatrix<Real>,
    evidence: Vec<M>,
    mean: DVector<Real>,
    cov: DMatrix<Real>,
    iterations: usize,
}

/// The central-difference step of the Jacobian, per parameter.
const STEP: Real = 1e-6;

impl<M: ScalarMeasurement + Clone> GaussianBelief<M> {
    /// A belief with prior `N(mean, cov)` over `dofs` (one mean each, `cov` symmetric
    /// positive definite), solved by at most `iterations` Gauss–Newton steps per update
    /// (from 1 to 50). Errors name the argument.
    pub fn new(
        dofs: Vec<Dof>,
        mean: Vec<Real>,
        cov: DMatrix<Real>,
        iterations: usize,
    ) -> Result<Self> {
        let k = dofs.len();
        if k == 0 || k > MAX_GAUSSIAN_DIM {
            return Err(DdafsError::InvalidArgument {
                name: "dofs",
                reason: format!("{k} DOFs; from 1 to {MAX_GAUSSIAN_DIM} expected"),
            });
        }
        if mean.len() != k || cov.nrows() != k || cov.ncols() != k {
            return Err(DdafsError::InvalidArgument {
                name: "cov",
                reason: format!(
                    "a mean of {} and a {}×{} covariance for {k} DOFs",
                    mean.len(),
                    cov.nrows(),
                    cov.ncols()
                ),
            });
        }
        if mean.iter().chain(cov.iter()).any(|v| !v.is_finite()) {
            return Err(DdafsError::InvalidArgument {
                name: "prior",
                reason: format!("mean {mean:?} and covariance {cov} must be finite"),
            });
        }
        if !(1..=50).contains(&iterations) {
            return Err(DdafsError::InvalidArgument {
                name: "iterations",
                reason: format!("must be from 1 to 50, got {iterations}"),
            });
        }
        let sym = (&cov + cov.transpose()) * 0.5;
        let info = sym
            .clone()
            .cholesky()
            .ok_or_else(|| DdafsError::InvalidArgument {
                name: "cov",
                reason: format!("must be positive definite, got {sym}"),
            })?
            .inverse();
        Ok(Self {
            dofs,
            prior_mean: DVector::from_vec(mean.clone()),
            prior_info: info,
            evidence: Vec::new(),
            mean: DVector::from_vec(mean),
            cov: sym,
            iterations,
        })
    }

    /// A belief whose prior is uniform over `ranges` (lo, hi) taken as the Gaussian of the
    /// same mean and variance, `(hi − lo)² / 12` (a range of zero width gets a variance of
    /// 10⁻¹⁸).
    pub fn from_ranges(dofs: Vec<Dof>, ranges: &[(Real, Real)], iterations: usize) -> Result<Self> {
        let mean = ranges.iter().map(|(lo, hi)| 0.5 * (lo + hi)).collect();
        let var: Vec<Real> = ranges
            .iter()
            .map(|(lo, hi)| ((hi - lo) * (hi - lo) / 12.0).max(1e-18))
            .collect();
        Self::new(
            dofs,
            mean,
            DMatrix::from_diagonal(&DVector::from_vec(var)),
            iterations,
        )
    }

    /// The parameters, in order.
    pub fn dofs(&self) -> &[Dof] {
        &self.dofs
    }

    /// The posterior mode (the mean of its Laplace approximation).
    pub fn mean(&self) -> &[Real] {
        self.mean.as_slice()
    }

    /// The posterior covariance.
    pub fn covariance(&self) -> &DMatrix<Real> {
        &self.cov
    }

    /// The standard deviation of parameter `dof`, if the belief holds it.
    pub fn std_of(&self, dof: Dof) -> Option<Real> {
        let k = self.dofs.iter().position(|d| *d == dof)?;
        Some(self.cov[(k, k)].max(0.0).sqrt())
    }

    /// The mean of parameter `dof`, if the belief holds it.
    pub fn mean_of(&self, dof: Dof) -> Option<Real> {
        let k = self.dofs.iter().position(|d| *d == dof)?;
        Some(self.mean[k])
    }

    /// The measurements taken, in order.
    pub fn evidence(&self) -> &[M] {
        &self.evidence
    }

    fn jacobian(&self, m: &M, x: &DVector<Real>) -> DVector<Real> {
        let mut j = DVector::zeros(x.len());
        let mut t = x.clone();
        for i in 0..x.len() {
            let h = STEP * (1.0 + x[i].abs());
            t[i] = x[i] + h;
            let up = m.predict(t.as_slice());
            t[i] = x[i] - h;
            let down = m.predict(t.as_slice());
            t[i] = x[i];
            j[i] = (up - down) / (2.0 * h);
        }
        j
    }

    /// The Gauss–Newton iterations per update.
    pub fn iterations(&self) -> usize {
        self.iterations
    }

    /// Sets the Gauss–Newton iterations per update (from 1 to 50).
    pub fn set_iterations(&mut self, iterations: usize) -> Result<()> {
        if !(1..=50).contains(&iterations) {
            return Err(DdafsError::InvalidArgument {
                name: "iterations",
                reason: format!("must be from 1 to 50, got {iterations}"),
            });
        }
        self.iterations = iterations;
        Ok(())
    }

    /// The variance of `m`'s measured value under the current belief: its noise's plus
    /// its prediction's to first order, `σ² + J Σ Jᵀ`.
    pub fn innovation_scale(&self, m: &M) -> Real {
        let j = self.jacobian(m, &self.mean);
        m.sigma() * m.sigma() + (j.transpose() * &self.cov * &j)[(0, 0)]
    }

    /// The expected information gain of `m` on the parameters `targets` (nats): the
    /// mutual information between `m`'s outcome and their marginal, which for a
    /// linear(ized)-Gaussian belief is the expected KL divergence of Eq. 2 and exact,
    /// `I = ½ ln det Σ_TT − ½ ln det Σ'_TT`, the log-det reduction of the targets' block of
    /// the covariance, with `Σ' = Σ − Σh hᵀΣ / (hᵀΣh + σ²)` (`h` the Jacobian of `m` at
    /// the mean, `σ` its noise). Over every parameter it is `½ ln(1 + hᵀΣh / σ²)`. Only
    /// `m`'s Jacobian and noise enter, not its value. Errors name a target the belief does
    /// not hold (or no target), or a target block that is not positive definite.
    pub fn information_gain(&self, m: &M, targets: &[Dof]) -> Result<Real> {
        if targets.is_empty() {
            return Err(DdafsError::InvalidArgument {
                name: "targets",
                reason: "name at least one of the belief's parameters".into(),
            });
        }
        let idx = targets
            .iter()
            .map(|d| {
                self.dofs
                    .iter()
                    .position(|e| e == d)
                    .ok_or_else(|| DdafsError::InvalidArgument {
                        name: "targets",
                        reason: format!("{d:?} is not one of the belief's {:?}", self.dofs),
                    })
            })
            .collect::<Result<Vec<usize>>>()?;
        let h = self.jacobian(m, &self.mean);
        let u = &self.cov * &h;
        let var = m.sigma() * m.sigma() + h.dot(&u);
        if !(var.is_finite() && var > 0.0) {
            return Err(DdafsError::InvalidArgument {
                name: "measurement",
                reason: format!("its predictive variance is {var}"),
            });
        }
        let k = idx.len();
        let block = DMatrix::from_fn(k, k, |i, j| self.cov[(idx[i], idx[j])]);
        let ut = DVector::from_fn(k, |i, _| u[idx[i]]);
        let ch = block
            .cholesky()
            .ok_or_else(|| DdafsError::InvalidArgument {
                name: "targets",
                reason: format!("the covariance of {targets:?} is not positive definite"),
            })?;
        // det Σ'_TT / det Σ_TT = 1 − u_Tᵀ Σ_TT⁻¹ u_T / (hᵀΣh + σ²) (the determinant lemma).
        let q = (ut.dot(&ch.solve(&ut)) / var).clamp(0.0, 1.0);
        let gain = if k == self.dofs.len() {
            // The same, without the cancellation of 1 − q: ½ ln(1 + hᵀΣh / σ²).
            0.5 * (h.dot(&u) / (m.sigma() * m.sigma())).ln_1p()
        } else {
            -0.5 * (-q).ln_1p()
        };
        Ok(if gain.is_finite() { gain } else { Real::MAX })
    }

    /// The normalised innovation of `m` under the current belief: its residual over the
    /// standard deviation of its prediction, `(value − predict(mean)) / √(σ² + J Σ Jᵀ)`.
    pub fn innovation(&self, m: &M) -> Real {
        (m.value() - m.predict(self.mean.as_slice())) / self.innovation_scale(m).sqrt()
    }

    /// Solves for the mode and covariance with `evidence`, from the current mean.
    fn solve(&self, evidence: &[M]) -> Result<(DVector<Real>, DMatrix<Real>)> {
        let mut x = self.mean.clone();
        for _ in 0..self.iterations {
            let mut info = self.prior_info.clone();
            let mut g = &self.prior_info * (&self.prior_mean - &x);
            for m in evidence {
                let j = self.jacobian(m, &x);
                let w = 1.0 / (m.sigma() * m.sigma());
                info += &j * j.transpose() * w;
                g += &j * ((m.value() - m.predict(x.as_slice())) * w);
            }
            let ch = info
                .clone()
                .cholesky()
                .ok_or_else(|| DdafsError::InvalidArgument {
                    name: "measurement",
                    reason: "the information matrix is not positive definite".into(),
                })?;
            let dx = ch.solve(&g);
            x += &dx;
            if dx.iter().any(|v| !v.is_finite()) {
                break;
            }
            if dx.amax() < 1e-13 {
                break;
            }
        }
        // The covariance at the final mode.
        let mut info = self.prior_info.clone();
        for m in evidence {
            let j = self.jacobian(m, &x);
            info += &j * j.transpose() / (m.sigma() * m.sigma());
        }
        let cov = info
            .cholesky()
            .ok_or_else(|| DdafsError::InvalidArgument {
                name: "measurement",
                reason: "the information matrix is not positive definite".into(),
            })?
            .inverse();
        if x.iter().chain(cov.iter()).any(|v| !v.is_finite()) {
            return Err(DdafsError::InvalidArgument {
                name: "measurement",
                reason: "the posterior is not finite".into(),
            });
        }
        Ok((x, (&cov + cov.transpose()) * 0.5))
    }

    /// Takes `m`: the mode and covariance of the prior and every measurement so far.
    /// Errors (nothing changes): a measurement whose value, noise or prediction at the
    /// current mean is not finite, or a posterior that is not.
    pub fn update(&mut self, m: M) -> Result<()> {
        let p = m.predict(self.mean.as_slice());
        if !(m.value().is_finite() && p.is_finite() && m.sigma().is_finite() && m.sigma() > 0.0) {
            return Err(DdafsError::InvalidArgument {
                name: "measurement",
                reason: format!(
                    "measurement {} (σ {}, predicted {p}) is not finite",
                    m.value(),
                    m.sigma()
                ),
            });
        }
        let mut ev = self.evidence.clone();
        ev.push(m);
        let (x, cov) = self.solve(&ev)?;
        self.evidence = ev;
        self.mean = x;
        self.cov = cov;
        Ok(())
    }

    /// Removes measurement `k` (an outlier found afterwards) and solves again. Errors
    /// (nothing changes): no such measurement.
    pub fn remove(&mut self, k: usize) -> Result<M> {
        if k >= self.evidence.len() {
            return Err(DdafsError::InvalidArgument {
                name: "k",
                reason: format!("{k}: the belief holds {} measurements", self.evidence.len()),
            });
        }
        let mut ev = self.evidence.clone();
        let m = ev.remove(k);
        let (x, cov) = self.solve(&ev)?;
        self.evidence = ev;
        self.mean = x;
        self.cov = cov;
        Ok(m)
    }

    /// The normalised leave-one-out residual of each measurement: its residual under the
    /// belief solved without it, over the standard deviation of that prediction. An
    /// outlier stands out here even when it dragged the joint fit towards itself.
    pub fn leave_one_out(&self) -> Vec<Real> {
        (0..self.evidence.len())
            .map(|k| {
                let mut ev = self.evidence.clone();
                let m = ev.remove(k);
                match self.solve(&ev) {
                    Ok((x, cov)) => {
                        let j = self.jacobian(&m, &x);
                        let s = m.sigma() * m.sigma() + (j.transpose() * &cov * &j)[(0, 0)];
                        (m.value() - m.predict(x.as_slice())) / s.sqrt()
                    }
                    Err(_) => Real::NAN,
                }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::models::table::TopProbe;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// A linear model `value = θ · a`.
    #[derive(Clone, Debug, PartialEq)]
    struct Lin {
        a: Vec<Real>,
        v: Real,
        s: Real,
    }

    impl ScalarMeasurement for Lin {
        fn predict(&self, t: &[Real]) -> Real {
            self.a.iter().zip(t).map(|(a, t)| a * t).sum()
        }
        fn value(&self) -> Real {
            self.v
        }
        fn sigma(&self) -> Real {
            self.s
        }
    }

    #[test]
    fn linear_model_gives_the_kalman_posterior() {
        // Prior N(0, diag(4, 1)); measurements θ0 + θ1 = 1 (σ 0.5) and θ0 = 2 (σ 1).
        let mut b = GaussianBelief::new(
            vec![Dof::X, Dof::Y],
            vec![0.0, 0.0],
            DMatrix::from_diagonal(&DVector::from_vec(vec![4.0, 1.0])),
            1,
        )
        .unwrap();
        b.update(Lin {
            a: vec![1.0, 1.0],
            v: 1.0,
            s: 0.5,
        })
        .unwrap();
        b.update(Lin {
            a: vec![1.0, 0.0],
            v: 2.0,
            s: 1.0,
        })
        .unwrap();
        // Information form by hand.
        let info = DMatrix::from_row_slice(2, 2, &[0.25 + 4.0 + 1.0, 4.0, 4.0, 1.0 + 4.0]);
        let rhs = DVector::from_vec(vec![4.0 + 2.0, 4.0]);
        let cov = info.clone().try_inverse().unwrap();
        let mean = &cov * rhs;
        assert!(
            (b.mean()[0] - mean[0]).abs() < 1e-9,
            "{:?} vs {mean}",
            b.mean()
        );
        assert!((b.mean()[1] - mean[1]).abs() < 1e-9);
        assert!((b.covariance() - &cov).amax() < 1e-9);
        assert!((b.std_of(Dof::Y).unwrap() - cov[(1, 1)].sqrt()).abs() < 1e-9);
    }

    #[test]
    fn the_gain_is_the_log_det_reduction_of_the_targets_block() {
        // Prior N(0, diag(4, 1)); θ0 + θ1 measured with σ 0.5: hᵀΣh = 5.
        let b = GaussianBelief::new(
            vec![Dof::X, Dof::Y],
            vec![0.0, 0.0],
            DMatrix::from_diagonal(&DVector::from_vec(vec![4.0, 1.0])),
            1,
        )
        .unwrap();
        let m = Lin {
            a: vec![1.0, 1.0],
            v: 0.3,
            s: 0.5,
        };
        let all = b.information_gain(&m, &[Dof::X, Dof::Y]).unwrap();
        assert!((all - 0.5 * 21f64.ln()).abs() < 1e-9, "{all}");
        // θ1 alone: Σh = (4, 1), so its variance falls from 1 to 1 − 1/5.25.
        let y = b.information_gain(&m, &[Dof::Y]).unwrap();
        assert!((y + 0.5 * (1.0 - 1.0 / 5.25f64).ln()).abs() < 1e-9, "{y}");
        // ... which the update's posterior confirms.
        let mut after = b.clone();
        after.update(m.clone()).unwrap();
        let want = 0.5 * (1.0 / after.covariance()[(1, 1)]).ln();
        assert!((y - want).abs() < 1e-9, "{y} vs {want}");
        let x = b.information_gain(&m, &[Dof::X]).unwrap();
        assert!(x > y && x < all);
        // A measurement of θ0 alone says nothing of θ1 (independent in the prior).
        let only0 = Lin {
            a: vec![1.0, 0.0],
            v: 0.0,
            s: 0.5,
        };
        assert!(b.information_gain(&only0, &[Dof::Y]).unwrap().abs() < 1e-12);
        assert!(b.information_gain(&m, &[Dof::Z]).is_err());
        assert!(b.information_gain(&m, &[]).is_err());
    }

    #[test]
    fn bad_measurements_change_nothing() {
        let mut b = GaussianBelief::<Lin>::from_ranges(vec![Dof::X], &[(-1.0, 1.0)], 5).unwrap();
        let before = b.clone();
        assert!(b
            .update(Lin {
                a: vec![1.0],
                v: Real::NAN,
                s: 1.0
            })
            .is_err());
        assert!(b
            .update(Lin {
                a: vec![1.0],
                v: 0.0,
                s: 0.0
            })
            .is_err());
        assert!(b
            .update(Lin {
                a: vec![Real::INFINITY],
                v: 0.0,
                s: 1.0
            })
            .is_err());
        assert_eq!(b, before);
        assert!(b.remove(0).is_err());
        assert!(GaussianBelief::<Lin>::from_ranges(vec![], &[], 5).is_err());
        assert!(GaussianBelief::<Lin>::from_ranges(vec![Dof::X], &[(0.0, Real::NAN)], 5).is_err());
        assert!(GaussianBelief::<Lin>::new(
            vec![Dof::X],
            vec![0.0],
            DMatrix::from_element(1, 1, -1.0),
            5
        )
        .is_err());
    }

    #[test]
    fn plane_probes_recover_a_tilted_top_and_flag_an_outlier() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let truth = [0.006, 1.5f64.to_radians(), -1.2f64.to_radians()];
        let centre = [0.5, 0.5];
        let mut b = GaussianBelief::from_ranges(
            vec![Dof::Z, Dof::Roll, Dof::Pitch],
            &[(-0.01, 0.01), (-0.035, 0.035), (-0.035, 0.035)],
            5,
        )
        .unwrap();
        let pts = [[0.1, 0.1], [0.9, 0.1], [0.9, 0.9], [0.1, 0.9], [0.5, 0.1]];
        for (k, p) in pts.iter().enumerate() {
            let clean = TopProbe::new([p[0], p[1], 0.0], centre, 0.0125, 5e-4).unwrap();
            let mut z = clean.predict(&truth) + 5e-4 * (rng.random::<Real>() - 0.5);
            if k == 2 {
                z += 0.04; // the object's top
            }
            b.update(TopProbe::new([p[0], p[1], z], centre, 0.0125, 5e-4).unwrap())
                .unwrap();
        }
        let loo = b.leave_one_out();
        let worst = (0..loo.len())
            .max_by(|&i, &j| loo[i].abs().total_cmp(&loo[j].abs()))
            .unwrap();
        assert_eq!(worst, 2, "{loo:?}");
        assert!(loo[2] > 10.0, "{loo:?}");
        b.remove(2).unwrap();
        for (k, t) in truth.iter().enumerate() {
            let err = (b.mean()[k] - t).abs();
            assert!(
                err < 4.0 * b.covariance()[(k, k)].sqrt() + 1e-5,
                "{k}: {err}"
            );
        }
        assert!((b.mean()[0] - truth[0]).abs() < 1e-3);
        assert!((b.mean()[1] - truth[1]).abs() < 0.2f64.to_radians());
    }
}
