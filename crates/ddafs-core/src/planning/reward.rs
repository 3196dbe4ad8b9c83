//! The greedy reward of Eq. 1: information gain against motion and computation cost.
//!
//! `r(a) = w_I · I(b, a) − w_m · C_m(a) − w_c · C_c(a)` and `a* = argmax_a r(a)`, with a
//! horizon of one action. `I` is the expected information gain in nats
//! ([`info_gain`](super::info_gain), Eq. 2). `C_m` is the motion: the path from the tip's
//! current position to the sweep's start plus the sweep itself, as a length or as a time
//! at the arm's speed and acceleration limits. `C_c` is the computation the update would
//! cost: the number of hypotheses the sweep can touch times a measured cost per element.
//! Both costs are normalised by a reference action, the costliest candidate of the set,
//! so that they lie in [0, 1].

use serde::{Deserialize, Serialize};

use crate::error::{check_finite, check_positive, DdafsError, Result};
use crate::geometry::Sweep;
use crate::math::{Point2, Real};

/// The weights `w_I`, `w_m`, `w_c` of Eq. 1.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RewardWeights {
    /// Weight of the information gain (per nat).
    pub information: Real,
    /// Weight of the normalised motion cost.
    pub motion: Real,
    /// Weight of the normalised computation cost.
    pub computation: Real,
}

impl Default for RewardWeights {
    /// `w_I = 1`, `w_m = 0.1`, `w_c = 0.05`: information first, motion and computation as
    /// tie-breakers of a tenth and a twentieth of a nat.
    fn default() -> Self {
        Self {
            information: 1.0,
            motion: 0.1,
            computation: 0.05,
        }
    }
}

impl RewardWeights {
    /// Checks that every weight is finite and non-negative.
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("weights.information", self.information),
            ("weights.motion", self.motion),
            ("weights.computation", self.computation),
        ] {
            check_finite(name, v)?;
            if v < 0.0 {
                return Err(DdafsError::InvalidArgument {
                    name,
                    reason: format!("must be non-negative, got {v}"),
                });
            }
        }
        Ok(())
    }
}

/// How `C_m` measures the motion.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum MotionCost {
    /// Path length, metres.
    #[default]
    Length,
    /// Time, seconds, of each straight leg under a trapezoidal velocity profile.
    Time {
        /// Speed limit, m/s.
        speed: Real,
        /// Acceleration limit, m/s².
        acceleration: Real,
    },
}

impl MotionCost {
    /// Checks the limits of [`MotionCost::Time`].
    pub fn validate(&self) -> Result<()> {
        if let MotionCost::Time {
            speed,
            acceleration,
        } = self
        {
            check_positive("motion_cost.speed", *speed)?;
            check_positive("motion_cost.acceleration", *acceleration)?;
        }
        Ok(())
    }

    /// The cost of one straight leg of length `d`.
    pub fn leg(&self, d: Real) -> Real {
        match *self {
            MotionCost::Length => d,
            MotionCost::Time {
                speed: v,
                acceleration: a,
            } => {
                // Accelerate, cruise, decelerate; a triangle when the leg is short.
                if d >= v * v / a {
                    d / v + v / a
                } else {
                    2.0 * (d / a).sqrt()
                }
            }
        }
    }

    /// `C_m` before normalisation: from `tip` (if known) to the sweep's start, then the
    /// sweep.
    pub fn of(&self, tip: Option<Point2>, sweep: &Sweep) -> Real {
        let approach = tip.map_or(0.0, |t| self.leg((sweep.start() - t).norm()));
        approach + self.leg(sweep.length())
    }
}

/// The terms of Eq. 1 for one candidate.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct RewardTerms {
    /// `I(b, a)`, nats.
    pub information: Real,
    /// `C_m`, normalised to [0, 1].
    pub motion: Real,
    /// `C_c`, normalised to [0, 1].
    pub computation: Real,
    /// `C_m` before normalisation (metres or seconds).
    pub motion_raw: Real,
    /// `C_c` before normalisation: the estimated update time, seconds.
    pub computation_s: Real,
    /// Probability that the sweep is blocked at its start.
    pub p_blocked: Real,
    /// Probability that the sweep ends in a contact.
    pub p_contact: Real,
    /// `r(a)`.
    pub reward: Real,
}

/// The terms of Eq. 1 for `sweeps` before normalisation (`motion`, `computation` and
/// `reward` left at 0 for [`score`]): the expected information gain of each (one pass over
/// the particles, [`expected_information_gains`](super::expected_information_gains)), its
/// motion from `tip`, and its update cost at `per_element_s` seconds per particle in reach.
pub fn raw_terms(
    belief: &crate::belief::ParticleBelief,
    sweeps: &[Sweep],
    tip: Option<Point2>,
    gain: &super::GainConfig,
    motion: &MotionCost,
    per_element_s: Real,
) -> Result<Vec<RewardTerms>> {
    let gains = super::expected_information_gains(belief, sweeps, gain)?;
    Ok(sweeps
        .iter()
        .zip(gains)
        .map(|(s, g)| RewardTerms {
            information: g.gain,
            motion: 0.0,
            computation: 0.0,
            motion_raw: motion.of(tip, s),
            computation_s: g.in_reach as Real * per_element_s,
            p_blocked: g.p_blocked,
            p_contact: g.p_contact,
            reward: 0.0,
        })
        .collect())
}

/// Fills in the normalised costs and the rewards of `terms` in place, the reference action
/// being the costliest candidate; returns the index of the best (the first on ties), or
/// `None` for an empty set.
pub fn score(terms: &mut [RewardTerms], weights: &RewardWeights) -> Option<usize> {
    let max_m = terms.iter().map(|t| t.motion_raw).fold(0.0, Real::max);
    let max_c = terms.iter().map(|t| t.computation_s).fold(0.0, Real::max);
    for t in terms.iter_mut() {
        t.motion = if max_m > 0.0 {
            t.motion_raw / max_m
        } else {
            0.0
        };
        t.computation = if max_c > 0.0 {
            t.computation_s / max_c
        } else {
            0.0
        };
        t.reward = weights.information * t.information
            - weights.motion * t.motion
            - weights.computation * t.computation;
    }
    let mut best: Option<usize> = None;
    for (i, t) in terms.iter().enumerate() {
        if best.is_none_or(|b| t.reward > terms[b].reward) {
            best = Some(i);
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    fn t(info: Real, m: Real, c: Real) -> RewardTerms {
        RewardTerms {
            information: info,
            motion: 0.0,
            computation: 0.0,
            motion_raw: m,
            computation_s: c,
            p_blocked: 0.0,
            p_contact: 0.0,
            reward: 0.0,
        }
    }

    #[test]
    fn weights_trade_information_against_costs() {
        // A: much information, far and costly. B: less information, near and cheap.
        let mut terms = vec![t(0.8, 2.0, 1e-3), t(0.5, 0.5, 1e-4)];
        let info_only = RewardWeights {
            information: 1.0,
            motion: 0.0,
            computation: 0.0,
        };
        assert_eq!(score(&mut terms, &info_only), Some(0));
        assert_eq!(terms[0].motion, 1.0);
        assert_eq!(terms[1].motion, 0.25);
        let thrifty = RewardWeights {
            information: 1.0,
            motion: 0.5,
            computation: 0.0,
        };
        // r_A = 0.8 − 0.5, r_B = 0.5 − 0.125.
        assert_eq!(score(&mut terms, &thrifty), Some(1));
        assert!((terms[0].reward - 0.3).abs() < 1e-12);
        assert!((terms[1].reward - 0.375).abs() < 1e-12);
        let compute_bound = RewardWeights {
            information: 1.0,
            motion: 0.0,
            computation: 0.4,
        };
        // r_A = 0.8 − 0.4, r_B = 0.5 − 0.04.
        assert_eq!(score(&mut terms, &compute_bound), Some(1));
        assert_eq!(score(&mut [], &info_only), None);
        assert!(matches!(
            RewardWeights {
                motion: -1.0,
                ..info_only
            }
            .validate(),
            Err(crate::DdafsError::InvalidArgument {
                name: "weights.motion",
                ..
            })
        ));
    }

    #[test]
    fn motion_as_length_or_time() {
        let s = Sweep::new(Point2::new(1.0, 0.0), Point2::new(1.0, 0.3), 0.01).unwrap();
        let tip = Some(Point2::new(0.0, 0.0));
        assert!((MotionCost::Length.of(tip, &s) - 1.3).abs() < 1e-12);
        assert!((MotionCost::Length.of(None, &s) - 0.3).abs() < 1e-12);
        let tm = MotionCost::Time {
            speed: 0.5,
            acceleration: 1.0,
        };
        // 1 m leg: 2 s cruise-equivalent + 0.5 s ramps; 0.3 m leg (< v²/a = 0.25? no, 0.3 ≥
        // 0.25): 0.6 + 0.5 s.
        assert!((tm.of(tip, &s) - (2.5 + 1.1)).abs() < 1e-12);
        // A short leg never reaches the speed limit: 2 √(d / a).
        assert!((tm.leg(0.04) - 0.4).abs() < 1e-12);
        assert!(matches!(
            MotionCost::Time {
                speed: 0.0,
                acceleration: 1.0
            }
            .validate(),
            Err(crate::DdafsError::NonPositive {
                name: "motion_cost.speed",
                ..
            })
        ));
    }
}
