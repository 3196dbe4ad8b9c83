//! Checks that [`Localizer::observe`](crate::Localizer::observe) applies to an observation
//! against the sweep it planned, to catch a controller's mistakes before they reach the
//! belief: a travelled sweep in the wrong frame, a force-torque reading with the wrong sign,
//! a contact on a sweep that ran to its end, an `observe` with no action pending.
//!
//! The tolerances come from the task's `[checks]` section; the defaults accept what a
//! correct robot reports (the simulators' ideal sensor and arm, with their kinematic error,
//! penetration, overshoot and sensor noise, and contacts at vertices) and refuse the
//! mistakes by a wide margin. A violation is a
//! [`DdafsError::ObservationRejected`] naming the check; the localizer is unchanged.

use serde::{Deserialize, Serialize};

use crate::error::{DdafsError, Result};
use crate::math::Real;
use crate::observation::{GuardedSweep, Observation};
use crate::task::spec::spec_error;

/// Tolerances of the observation checks (the task's `[checks]` section). Every field has a
/// default, so a task without the section gets them all.
///
/// ```toml
/// [checks]
/// enabled = true
/// start_tolerance = 0.01        # m
/// direction_tolerance_deg = 5.0
/// min_direction_length = 0.002  # m
/// reach_tolerance = 0.01        # m, beyond the tip radius
/// reach_sigmas = 6.0            # and this many σ_P
/// normal_tolerance_deg = 30.0   # beyond perpendicular to the motion
/// end_tolerance = 1e-6          # m
/// ```
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObservationChecks {
    /// Apply the checks (default true). `false` takes every observation as it comes, as
    /// before the checks existed (the paper has none).
    #[serde(default = "default_true")]
    pub enabled: bool,
    /// `start`: the travelled sweep must start within this distance of the planned start,
    /// metres (default 0.01). Also the `length` check's allowance for a travelled sweep
    /// longer than the planned one, and the `blocked` check's for a blocked sweep that
    /// moved.
    #[serde(default = "default_start")]
    pub start_tolerance: Real,
    /// `direction`: the travelled direction must be within this angle of the planned one,
    /// degrees (default 5).
    #[serde(default = "default_direction")]
    pub direction_tolerance_deg: Real,
    /// The `direction` check applies to travelled sweeps at least this long, metres
    /// (default 0.002): the direction of a shorter one is not measured well.
    #[serde(default = "default_min_direction_length")]
    pub min_direction_length: Real,
    /// `reach`: a contact point must lie within `r + reach_tolerance + reach_sigmas · σ_P`
    /// of the tip centre where the sweep stopped (the travelled end), metres (default
    /// 0.01). A tip centre given in the wrong frame lands far outside it.
    #[serde(default = "default_reach")]
    pub reach_tolerance: Real,
    /// `reach`: the allowance for the point noise, in multiples of the task's σ_P
    /// (default 6).
    #[serde(default = "default_reach_sigmas")]
    pub reach_sigmas: Real,
    /// `normal`: a contact normal points out of the object towards the tip, so it opposes
    /// the motion: its angle from the reversed travel direction must not exceed
    /// 90° + this, degrees (default 30). A grazing touch of a vertex by the tip's side is
    /// near 90°; friction tilts the measured normal further against the motion; a force
    /// with the wrong sign gives a normal along the motion (near 180°).
    #[serde(default = "default_normal")]
    pub normal_tolerance_deg: Real,
    /// `end`: a contact is refused on a sweep whose travelled length is within this of the
    /// planned length, metres (default 1e-6): the guarded stop did not fire, the sweep ran
    /// to its end.
    #[serde(default = "default_end")]
    pub end_tolerance: Real,
}

fn default_true() -> bool {
    true
}
fn default_start() -> Real {
    0.01
}
fn default_direction() -> Real {
    5.0
}
fn default_min_direction_length() -> Real {
    0.002
}
fn default_reach() -> Real {
    0.01
}
fn default_reach_sigmas() -> Real {
    6.0
}
fn default_normal() -> Real {
    30.0
}
fn default_end() -> Real {
    1e-6
}

impl Default for ObservationChecks {
    fn default() -> Self {
        Self {
            enabled: true,
            start_tolerance: default_start(),
            direction_tolerance_deg: default_direction(),
            min_direction_length: default_min_direction_length(),
            reach_tolerance: default_reach(),
            reach_sigmas: default_reach_sigmas(),
            normal_tolerance_deg: default_normal(),
            end_tolerance: default_end(),
        }
    }
}

impl ObservationChecks {
    /// No checks: every observation is taken as it comes.
    pub fn off() -> Self {
        Self {
            enabled: false,
            ..Self::default()
        }
    }

    /// Checks the tolerances; errors name the field (`checks.<name>`).
    pub fn validate(&self) -> Result<()> {
        let non_negative = |name: &str, v: Real| -> Result<()> {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(spec_error(
                    &format!("checks.{name}"),
                    format!("must be finite and non-negative, got {v}"),
                ))
            }
        };
        non_negative("start_tolerance", self.start_tolerance)?;
        non_negative("direction_tolerance_deg", self.direction_tolerance_deg)?;
        non_negative("min_direction_length", self.min_direction_length)?;
        non_negative("reach_tolerance", self.reach_tolerance)?;
        non_negative("reach_sigmas", self.reach_sigmas)?;
        non_negative("normal_tolerance_deg", self.normal_tolerance_deg)?;
        non_negative("end_tolerance", self.end_tolerance)?;
        if self.direction_tolerance_deg > 180.0 {
            return Err(spec_error(
                "checks.direction_tolerance_deg",
                format!("must be at most 180, got {}", self.direction_tolerance_deg),
            ));
        }
        if self.normal_tolerance_deg > 90.0 {
            return Err(spec_error(
                "checks.normal_tolerance_deg",
                format!("must be at most 90, got {}", self.normal_tolerance_deg),
            ));
        }
        Ok(())
    }

    /// Checks `obs` against `planned` (the pending action, `None` if there is none) for a
    /// tip of radius `tip_radius` and a task point noise `sigma_p`. Returns the first
    /// violation as [`DdafsError::ObservationRejected`]. A blocked observation with a
    /// contact is always refused (check `blocked`); the rest only when `enabled`.
    pub fn check(
        &self,
        planned: Option<&GuardedSweep>,
        obs: &Observation,
        tip_radius: Real,
        sigma_p: Real,
    ) -> Result<()> {
        let reject = |check: &'static str, reason: String| -> Result<()> {
            Err(DdafsError::ObservationRejected { check, reason })
        };
        if obs.blocked && obs.contact.is_some() {
            return reject(
                "blocked",
                "a blocked sweep carries no contact (the tip could not start)".into(),
            );
        }
        if !self.enabled {
            return Ok(());
        }
        let Some(planned) = planned else {
            return reject(
                "pending",
                "no sweep is pending: call next_action() and execute its sweep first".into(),
            );
        };
        let plan = &planned.sweep;
        let got = &obs.travelled;
        let ds = (got.start() - plan.start()).norm();
        if ds > self.start_tolerance {
            return reject(
                "start",
                format!(
                    "the travelled sweep starts at ({:.4}, {:.4}), {:.4} m from the planned start ({:.4}, {:.4}) (tolerance {} m; are both in the table frame?)",
                    got.start().x, got.start().y, ds, plan.start().x, plan.start().y, self.start_tolerance
                ),
            );
        }
        if obs.blocked {
            if got.length() > self.start_tolerance {
                return reject(
                    "blocked",
                    format!(
                        "a blocked sweep must not move, but it travelled {:.4} m (tolerance {} m)",
                        got.length(),
                        self.start_tolerance
                    ),
                );
            }
            return Ok(());
        }
        if got.length() > plan.length() + self.start_tolerance {
            return reject(
                "length",
                format!(
                    "the travelled sweep is {:.4} m long, longer than the planned {:.4} m (tolerance {} m)",
                    got.length(),
                    plan.length(),
                    self.start_tolerance
                ),
            );
        }
        if got.length() >= self.min_direction_length && plan.length() > 0.0 {
            let c = got.direction().dot(&plan.direction()).clamp(-1.0, 1.0);
            let angle = c.acos().to_degrees();
            if angle > self.direction_tolerance_deg {
                return reject(
                    "direction",
                    format!(
                        "the travelled direction is {angle:.2}° from the planned one (tolerance {}°)",
                        self.direction_tolerance_deg
                    ),
                );
            }
        }
        let Some(contact) = obs.contact else {
            return Ok(());
        };
        if plan.length() - got.length() <= self.end_tolerance {
            return reject(
                "end",
                format!(
                    "a contact on a sweep that ran to its planned end ({:.6} m of {:.6} m): the guarded stop did not fire; report the sweep without a contact, or the travelled sweep up to the stop",
                    got.length(),
                    plan.length()
                ),
            );
        }
        let stop = got.end();
        let reach = tip_radius + self.reach_tolerance + self.reach_sigmas * sigma_p;
        let d = (contact.point() - stop).norm();
        if d > reach {
            return reject(
                "reach",
                format!(
                    "the contact point ({:.4}, {:.4}) is {:.4} m from the tip centre where the sweep stopped ({:.4}, {:.4}), beyond r + tolerance = {:.4} m (is the tip centre in the right frame?)",
                    contact.point().x, contact.point().y, d, stop.x, stop.y, reach
                ),
            );
        }
        if let Some(n) = contact.normal() {
            if plan.length() > 0.0 {
                // Angle between the normal and the reversed motion.
                let u = if got.length() >= self.min_direction_length {
                    got.direction()
                } else {
                    plan.direction()
                };
                let c = (-n.dot(&u)).clamp(-1.0, 1.0);
                let angle = c.acos().to_degrees();
                let limit = 90.0 + self.normal_tolerance_deg;
                if angle > limit {
                    return reject(
                        "normal",
                        format!(
                            "the contact normal ({:.3}, {:.3}) is {angle:.1}° from the reversed motion (limit {limit}°): it points along the motion, not out of the object towards the tip (a force with the wrong sign?)",
                            n.x, n.y
                        ),
                    );
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Sweep;
    use crate::math::{Point2, Vector2};
    use crate::models::Contact;

    const R: Real = 0.0125;
    const SP: Real = 0.005;

    fn planned() -> GuardedSweep {
        GuardedSweep {
            sweep: Sweep::new(Point2::new(0.9, 0.5), Point2::new(0.3, 0.5), R).unwrap(),
            speed: 0.02,
        }
    }

    fn good() -> Observation {
        let p = planned().sweep;
        let stop = Point2::new(0.6125, 0.5);
        Observation::contact(
            p.with_end(stop).unwrap(),
            Contact::new(Point2::new(0.6, 0.5), Some(Vector2::new(1.0, 0.0))).unwrap(),
        )
    }

    fn check_name(obs: &Observation) -> Option<&'static str> {
        match ObservationChecks::default().check(Some(&planned()), obs, R, SP) {
            Ok(()) => None,
            Err(DdafsError::ObservationRejected { check, .. }) => Some(check),
            Err(e) => panic!("unexpected error {e}"),
        }
    }

    #[test]
    fn a_correct_observation_passes() {
        assert_eq!(check_name(&good()), None);
        assert_eq!(check_name(&Observation::free(planned().sweep)), None);
        let blocked = Observation {
            travelled: Sweep::disc(planned().sweep.start(), R).unwrap(),
            contact: None,
            blocked: true,
        };
        assert_eq!(check_name(&blocked), None);
        // A grazing touch of a vertex by the side of the tip: normal perpendicular to the
        // motion, with 6° of noise the wrong way.
        // The motion is along -x; the normal (0, 1) tilted 6° towards -x is 96° from +x.
        let a = 6.0f64.to_radians();
        let mut g = good();
        g.contact = Some(
            Contact::new(
                Point2::new(0.6125, 0.5 - R),
                Some(Vector2::new(-a.sin(), a.cos())),
            )
            .unwrap(),
        );
        assert_eq!(check_name(&g), None);
        // Disabled: anything but a blocked contact goes.
        let off = ObservationChecks::off();
        let mut far = good();
        far.travelled = Sweep::new(Point2::new(0.0, 0.0), Point2::new(0.1, 0.0), R).unwrap();
        assert!(off.check(None, &far, R, SP).is_ok());
    }

    #[test]
    fn each_mistake_is_named() {
        let p = planned().sweep;
        // The start 0.2 m off.
        let mut o = good();
        o.travelled = Sweep::new(Point2::new(0.9, 0.7), Point2::new(0.6125, 0.7), R).unwrap();
        assert_eq!(check_name(&o), Some("start"));
        // 20° off the planned direction.
        let a = (180.0f64 + 20.0).to_radians();
        let end = p.start() + 0.2 * Vector2::new(a.cos(), a.sin());
        o = Observation::free(Sweep::new(p.start(), end, R).unwrap());
        assert_eq!(check_name(&o), Some("direction"));
        // Longer than planned.
        o = Observation::free(Sweep::new(p.start(), Point2::new(0.2, 0.5), R).unwrap());
        assert_eq!(check_name(&o), Some("length"));
        // A contact 0.5 m from the stop.
        o = good();
        o.contact = Some(Contact::new(Point2::new(0.6, 1.0), None).unwrap());
        assert_eq!(check_name(&o), Some("reach"));
        // A normal along the motion (the sign error).
        o = good();
        o.contact =
            Some(Contact::new(Point2::new(0.625, 0.5), Some(Vector2::new(-1.0, 0.0))).unwrap());
        assert_eq!(check_name(&o), Some("normal"));
        // A contact on a sweep that ran to its end.
        o = Observation::contact(
            p,
            Contact::new(Point2::new(0.2875, 0.5), Some(Vector2::new(1.0, 0.0))).unwrap(),
        );
        assert_eq!(check_name(&o), Some("end"));
        // A blocked sweep that moved, and one with a contact.
        o = Observation {
            travelled: p.with_end(Point2::new(0.8, 0.5)).unwrap(),
            contact: None,
            blocked: true,
        };
        assert_eq!(check_name(&o), Some("blocked"));
        o.contact = good().contact;
        assert_eq!(check_name(&o), Some("blocked"));
        // Nothing pending.
        let e = ObservationChecks::default()
            .check(None, &good(), R, SP)
            .unwrap_err();
        assert!(
            matches!(
                e,
                DdafsError::ObservationRejected {
                    check: "pending",
                    ..
                }
            ),
            "{e}"
        );
        assert!(e.to_string().contains("'pending'") && e.to_string().contains("next_action"));
    }

    #[test]
    fn tolerances_are_validated() {
        assert!(ObservationChecks::default().validate().is_ok());
        let bad = ObservationChecks {
            start_tolerance: -1.0,
            ..Default::default()
        };
        let e = bad.validate().unwrap_err().to_string();
        assert!(e.contains("checks.start_tolerance"), "{e}");
        let bad = ObservationChecks {
            normal_tolerance_deg: 120.0,
            ..Default::default()
        };
        assert!(bad
            .validate()
            .unwrap_err()
            .to_string()
            .contains("normal_tolerance_deg"));
        let bad = ObservationChecks {
            reach_sigmas: f64::NAN,
            ..Default::default()
        };
        assert!(bad.validate().is_err());
    }
}
