//! The force profile of a guarded stop: did the force that fired it last?
//!
//! A guarded sweep stops when the measured |F| crosses a threshold. A real contact keeps
//! pushing after the crossing: the arm needs a few tens of milliseconds to decelerate, and
//! the tip presses further into the compliance of the sensor, tool and object, so |F| stays
//! at or above the threshold. A fault that crosses the threshold for a moment (an impulse
//! spike from ESD or a flexing cable, a spike in a noise burst) is gone a sample or two
//! later. [`StopProfile::judge`] tells the two apart from the first
//! [`samples`](StopProfile::samples) force readings after the one that fired: the stop is
//! [`Sustained`](StopVerdict::Sustained) when at least half of them keep |F| at or above
//! [`fraction`](StopProfile::fraction) · threshold, and
//! [`Transient`](StopVerdict::Transient) otherwise. A controller re-arms the guard and
//! carries on with the sweep after a transient stop; it never reaches the estimator.
//!
//! This is the second of the wrench plausibility checks. The first, the torque residual of
//! a single contact on the sphere ([`WrenchContact::plausible`](crate::sensing::WrenchContact::plausible)),
//! judges the wrench's geometry; this one judges its time course. Neither is in the paper,
//! whose experiment had no sensor faults.
//!
//! ```
//! use ddafs_core::stop_profile::{StopProfile, StopVerdict};
//! use nalgebra::Vector3;
//!
//! let check = StopProfile::default();
//! // A contact: the force keeps rising while the arm decelerates into the face.
//! let contact: Vec<_> = (0..10).map(|k| Vector3::new(52.0 + k as f64, 0.0, 0.0)).collect();
//! assert_eq!(check.judge(50.0, &contact)?, StopVerdict::Sustained);
//! // A spike: one sample over the threshold, then the sensor's noise floor again.
//! let spike = vec![Vector3::new(0.8, -0.3, 0.4); 10];
//! assert_eq!(check.judge(50.0, &spike)?, StopVerdict::Transient);
//! # Ok::<(), ddafs_core::DdafsError>(())
//! ```

use nalgebra::Vector3;

use crate::error::{check_positive, DdafsError, Result};
use crate::math::Real;

/// What the force after a guarded stop says about it ([`StopProfile::judge`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum StopVerdict {
    /// The force lasted: a contact.
    Sustained,
    /// The force fell back below `fraction` · threshold: a transient, not a contact.
    Transient,
    /// No reading after the one that fired (the stop coincided with the end of the motion,
    /// or every later sample was lost): nothing to judge, and the stop stands.
    Unjudged,
}

impl StopVerdict {
    /// The verdict's name: `"sustained"`, `"transient"` or `"unjudged"`.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Sustained => "sustained",
            Self::Transient => "transient",
            Self::Unjudged => "unjudged",
        }
    }
}

/// The stop-profile check: how many readings after the firing one it looks at, and what
/// share of the threshold they must keep.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StopProfile {
    fraction: Real,
    samples: usize,
}

impl Default for StopProfile {
    /// [`StopProfile::DEFAULT_FRACTION`] over [`StopProfile::DEFAULT_SAMPLES`] readings.
    fn default() -> Self {
        Self {
            fraction: Self::DEFAULT_FRACTION,
            samples: Self::DEFAULT_SAMPLES,
        }
    }
}

impl StopProfile {
    /// The default share of the threshold a contact keeps: one half. At the simulated
    /// arm's 50 kN/m and 1 N of noise a contact stays above the threshold itself; a spike
    /// or a burst falls to the noise floor, far below half of it.
    pub const DEFAULT_FRACTION: Real = 0.5;
    /// The default number of readings judged: 10, i.e. 10 ms at 1 kHz, shorter than the
    /// deceleration of a guarded stop from 2 cm/s at 1 m/s² (20 ms) and longer than a
    /// spike (a few samples).
    pub const DEFAULT_SAMPLES: usize = 10;

    /// A check with `fraction` in (0, 1] of the threshold over `samples` ≥ 1 readings.
    /// Errors name `stop_profile.fraction` or `stop_profile.samples`.
    pub fn new(fraction: Real, samples: usize) -> Result<Self> {
        check_positive("stop_profile.fraction", fraction)?;
        if fraction > 1.0 {
            return Err(DdafsError::InvalidArgument {
                name: "stop_profile.fraction",
                reason: format!("must be in (0, 1], got {fraction}"),
            });
        }
        if samples == 0 {
            return Err(DdafsError::InvalidArgument {
                name: "stop_profile.samples",
                reason: "must be at least 1, got 0".into(),
            });
        }
        Ok(Self { fraction, samples })
    }

    /// The share of the threshold a lasting force keeps.
    pub fn fraction(&self) -> Real {
        self.fraction
    }

    /// The readings after the firing one that are judged.
    pub fn samples(&self) -> usize {
        self.samples
    }

    /// Judges a stop that fired at `threshold` (N, positive) from the force readings that
    /// followed the firing one, oldest first (sensor or table frame: only |F| counts). Only
    /// the first [`samples`](Self::samples) are used; fewer are judged as they are (the
    /// motion may end sooner), none give [`StopVerdict::Unjudged`]. `Sustained` when at
    /// least half of them have |F| ≥ `fraction` · `threshold`. A non-finite reading is an
    /// error naming `after[i]`.
    pub fn judge(&self, threshold: Real, after: &[Vector3<Real>]) -> Result<StopVerdict> {
        check_positive("threshold", threshold)?;
        let used = &after[..after.len().min(self.samples)];
        if used.is_empty() {
            return Ok(StopVerdict::Unjudged);
        }
        let level = self.fraction * threshold;
        let mut kept = 0usize;
        for (i, f) in used.iter().enumerate() {
            if !f.iter().all(|v| v.is_finite()) {
                return Err(DdafsError::InvalidArgument {
                    name: "after",
                    reason: format!("reading {i} is not finite: {:?}", [f.x, f.y, f.z]),
                });
            }
            if f.norm() >= level {
                kept += 1;
            }
        }
        Ok(if 2 * kept >= used.len() {
            StopVerdict::Sustained
        } else {
            StopVerdict::Transient
        })
    }

    /// Whether the check has seen enough: `after` holds [`samples`](Self::samples)
    /// readings. A controller judges then, or when the motion ends, whichever is first.
    pub fn is_ready(&self, after: &[Vector3<Real>]) -> bool {
        after.len() >= self.samples
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn forces(mags: &[Real]) -> Vec<Vector3<Real>> {
        mags.iter().map(|&m| Vector3::new(0.0, m, 0.0)).collect()
    }

    #[test]
    fn half_of_the_window_decides_and_only_the_window_counts() {
        let p = StopProfile::new(0.5, 4).unwrap();
        // Two of four at or above 25 N: sustained (ties go to the contact).
        assert_eq!(
            p.judge(50.0, &forces(&[30.0, 25.0, 1.0, 2.0])).unwrap(),
            StopVerdict::Sustained
        );
        // One of four: transient, whatever follows the window.
        assert_eq!(
            p.judge(50.0, &forces(&[30.0, 24.9, 1.0, 2.0, 90.0, 90.0, 90.0]))
                .unwrap(),
            StopVerdict::Transient
        );
        // A short window is judged as it is.
        assert_eq!(
            p.judge(50.0, &forces(&[3.0])).unwrap(),
            StopVerdict::Transient
        );
        assert_eq!(p.judge(50.0, &[]).unwrap(), StopVerdict::Unjudged);
        assert!(p.is_ready(&forces(&[1.0; 4])));
        assert!(!p.is_ready(&forces(&[1.0; 3])));
    }

    #[test]
    fn the_direction_does_not_matter_only_the_magnitude() {
        let p = StopProfile::default();
        let f: Vec<_> = (0..10)
            .map(|k| Vector3::new(-40.0, 30.0 * (k as Real).cos(), 10.0))
            .collect();
        assert_eq!(p.judge(50.0, &f).unwrap(), StopVerdict::Sustained);
        assert_eq!(p.judge(200.0, &f).unwrap(), StopVerdict::Transient);
    }

    #[test]
    fn bad_settings_and_readings_are_named() {
        for (f, n, field) in [
            (0.0, 10, "stop_profile.fraction"),
            (1.5, 10, "stop_profile.fraction"),
            (Real::NAN, 10, "stop_profile.fraction"),
            (0.5, 0, "stop_profile.samples"),
        ] {
            let e = StopProfile::new(f, n).unwrap_err().to_string();
            assert!(e.contains(field), "{e}");
        }
        let p = StopProfile::default();
        let e = p.judge(0.0, &forces(&[1.0])).unwrap_err().to_string();
        assert!(e.contains("threshold"), "{e}");
        let mut f = forces(&[60.0; 5]);
        f[3].x = Real::NAN;
        let e = p.judge(50.0, &f).unwrap_err().to_string();
        assert!(e.contains("after") && e.contains("reading 3"), "{e}");
        assert_eq!(StopVerdict::Transient.as_str(), "transient");
        // Python's `judge_stop_profile(fraction=0.5, samples=10)` spells these out.
        assert_eq!(
            (StopProfile::DEFAULT_FRACTION, StopProfile::DEFAULT_SAMPLES),
            (0.5, 10)
        );
    }
}
