//! Re-probing a contact before the belief commits to it (the task's `[reprobe]` section).
//!
//! A wrist sensor's impulse spike, a burst of noise or a stale sample can fire a guarded
//! stop with the tip touching nothing. Taken as it is, such a stop is a contact that no
//! pose explains. In S1 it is worse: the first contact triggers the hand-off, so a spike
//! during the raster sends S2 to a place where there is no object. The paper's loop
//! (Section IV) commits to every stop; its Gaussian point and normal noise (Section V-F)
//! has no room for a stop without a contact.
//!
//! With re-probing on, the Localizer holds such a contact back and plans a confirmation
//! sweep along the same line: from [`ReprobeSpec::back_off`] before the stop to
//! [`ReprobeSpec::overshoot`] past it (never past the held sweep's planned end). A real
//! surface stops the tip again at about the same place; a transient does not repeat. The
//! [`Verdict`] of the confirmation sweep:
//!
//! - **confirmed**: it stopped within [`ReprobeSpec::tolerance`] of the first stop, along
//!   the line. Both contacts are evidence (their kinematic errors are independent draws).
//! - **spurious**: it ran through the first stop's place without a contact. The held
//!   contact is discarded; both sweeps are taken as free travel (a guarded stop fires at
//!   the first touch, so the travel before a spurious stop was free too).
//! - **moved**: it stopped somewhere else. Its own contact is held in turn and re-probed,
//!   up to [`ReprobeSpec::max_attempts`] confirmation sweeps; after that the latest contact
//!   is taken unconfirmed.
//! - **blocked**: it could not start (the object covers the backed-off start). The held
//!   contact is taken as it is: the object is there.
//!
//! Which contacts are re-probed: S1's contact that would trigger the hand-off
//! ([`ReprobeSpec::first_contact`]), and S2 contacts that the belief finds surprising at
//! the consistency diagnostic's `surprise_level` ([`ReprobeSpec::surprising`]). Every held
//! contact, confirmation and discard is an event (`reprobe`, `confirmed`, `spurious`).
//! Off by default (the paper's loop); the arm task turns it on.

use serde::{Deserialize, Serialize};

use crate::error::Result;
use crate::geometry::Sweep;
use crate::math::{Point2, Real};
use crate::observation::Observation;
use crate::task::spec::spec_error;

/// The task's `[reprobe]` section: which contacts are confirmed by a second sweep before
/// the belief takes them, and how that sweep is planned and judged.
///
/// ```toml
/// [reprobe]
/// first_contact = true   # confirm S1's hand-off contact
/// surprising = true      # confirm S2 contacts the belief finds surprising
/// tolerance = 0.012      # m: two stops this close along the line confirm each other
/// back_off = 0.03        # m: the confirmation starts this far before the stop
/// overshoot = 0.03       # m: and runs this far past it
/// max_attempts = 2       # confirmation sweeps per held contact
/// ```
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReprobeSpec {
    /// Confirm the S1 contact that would hand off to S2 (default false, the paper's).
    #[serde(default)]
    pub first_contact: bool,
    /// Confirm S2 contacts whose surprise under the belief before them is at the
    /// consistency diagnostic's `surprise_level` (default false, the paper's).
    #[serde(default)]
    pub surprising: bool,
    /// Largest distance along the line between the held stop and the confirmation's stop
    /// for the two to confirm each other, metres (default 0.012: about three standard
    /// deviations of the difference of two stops with a 3 mm kinematic error per axis).
    #[serde(default = "default_tolerance")]
    pub tolerance: Real,
    /// How far before the held stop the confirmation starts, metres (default 0.03; capped
    /// at the held sweep's travelled length, which is known to be free).
    #[serde(default = "default_distance")]
    pub back_off: Real,
    /// How far past the held stop the confirmation runs, metres (default 0.03; capped at
    /// the held sweep's planned end). Must exceed `tolerance`.
    #[serde(default = "default_distance")]
    pub overshoot: Real,
    /// Confirmation sweeps per held contact before the latest contact is taken unconfirmed
    /// (default 2).
    #[serde(default = "default_attempts")]
    pub max_attempts: usize,
}

fn default_tolerance() -> Real {
    0.012
}
fn default_distance() -> Real {
    0.03
}
fn default_attempts() -> usize {
    2
}

impl Default for ReprobeSpec {
    fn default() -> Self {
        Self::paper()
    }
}

impl ReprobeSpec {
    /// The paper's loop: every stop is taken as it is.
    pub fn paper() -> Self {
        Self {
            first_contact: false,
            surprising: false,
            tolerance: default_tolerance(),
            back_off: default_distance(),
            overshoot: default_distance(),
            max_attempts: default_attempts(),
        }
    }

    /// Re-probing on for the hand-off contact and for surprising S2 contacts, with the
    /// default distances.
    pub fn on() -> Self {
        Self {
            first_contact: true,
            surprising: true,
            ..Self::paper()
        }
    }

    /// Whether any contact is re-probed.
    pub fn enabled(&self) -> bool {
        self.first_contact || self.surprising
    }

    /// Checks the settings; errors name the field (`reprobe.<name>`).
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("tolerance", self.tolerance),
            ("back_off", self.back_off),
            ("overshoot", self.overshoot),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(spec_error(
                    &format!("reprobe.{name}"),
                    format!("must be positive, got {v}"),
                ));
            }
        }
        if self.overshoot <= self.tolerance {
            return Err(spec_error(
                "reprobe.overshoot",
                format!(
                    "must exceed reprobe.tolerance ({}) so that a transient is run through, got {}",
                    self.tolerance, self.overshoot
                ),
            ));
        }
        if self.max_attempts == 0 || self.max_attempts > 10 {
            return Err(spec_error(
                "reprobe.max_attempts",
                format!("must be from 1 to 10, got {}", self.max_attempts),
            ));
        }
        Ok(())
    }

    /// The confirmation sweep for a contact observed on `held` whose planned sweep was
    /// `planned`: along the same line, from `back_off` before the stop (at most back to the
    /// travelled start) to `overshoot` past it (at most to the planned end).
    pub fn plan(&self, held: &Observation, planned: &Sweep) -> Result<Sweep> {
        let t = held.travelled;
        let stop = t.end();
        let u = planned.direction();
        let back = self.back_off.min(t.length());
        let ahead = self.overshoot.min((planned.end() - stop).dot(&u).max(0.0));
        let start = Point2::from(stop.coords - u * back);
        let end = Point2::from(stop.coords + u * ahead);
        Sweep::new(start, end, t.radius())
    }

    /// Judges the outcome `second` of the confirmation sweep `planned` (from
    /// [`plan`](Self::plan)) against the held observation.
    pub fn judge(&self, held: &Observation, planned: &Sweep, second: &Observation) -> Verdict {
        if second.blocked {
            return Verdict::Blocked;
        }
        let u = planned.direction();
        let along = |p: Point2| p.coords.dot(&u);
        let first = along(held.travelled.end());
        let then = along(second.travelled.end());
        match second.contact {
            None => Verdict::Spurious,
            Some(_) if (then - first).abs() <= self.tolerance => Verdict::Confirmed,
            Some(_) => Verdict::Moved,
        }
    }
}

/// The outcome of a confirmation sweep ([`ReprobeSpec::judge`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verdict {
    /// It stopped within the tolerance of the held stop: both contacts are real.
    Confirmed,
    /// It ran through the held stop's place: the held contact was a transient.
    Spurious,
    /// It stopped elsewhere: its contact is held in turn.
    Moved,
    /// It could not start: the held contact is taken as it is.
    Blocked,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::models::Contact;

    fn held() -> (Observation, Sweep) {
        let planned = Sweep::new(Point2::new(0.0, 0.0), Point2::new(0.0, 1.0), 0.01).unwrap();
        let travelled = planned.with_end(Point2::new(0.0, 0.5)).unwrap();
        let c = Contact::new(Point2::new(0.0, 0.51), None).unwrap();
        (Observation::contact(travelled, c), planned)
    }

    #[test]
    fn the_confirmation_runs_through_the_stop_within_the_planned_sweep() {
        let (obs, planned) = held();
        let s = ReprobeSpec::on().plan(&obs, &planned).unwrap();
        assert!((s.start().y - 0.47).abs() < 1e-12 && (s.end().y - 0.53).abs() < 1e-12);
        // Near the planned end, the overshoot is cut there; near the start, the back-off.
        let near_end = planned.with_end(Point2::new(0.0, 0.99)).unwrap();
        let o = Observation::contact(near_end, obs.contact.unwrap());
        let s = ReprobeSpec::on().plan(&o, &planned).unwrap();
        assert!((s.end().y - 1.0).abs() < 1e-12);
        let near_start = planned.with_end(Point2::new(0.0, 0.01)).unwrap();
        let o = Observation::contact(near_start, obs.contact.unwrap());
        let s = ReprobeSpec::on().plan(&o, &planned).unwrap();
        assert!(s.start().y.abs() < 1e-12);
    }

    #[test]
    fn verdicts_follow_where_the_second_sweep_stopped() {
        let (obs, planned) = held();
        let spec = ReprobeSpec::on();
        let second = spec.plan(&obs, &planned).unwrap();
        let c = obs.contact.unwrap();
        let stop_at =
            |y: Real| Observation::contact(second.with_end(Point2::new(0.0, y)).unwrap(), c);
        assert_eq!(
            spec.judge(&obs, &second, &stop_at(0.505)),
            Verdict::Confirmed
        );
        assert_eq!(
            spec.judge(&obs, &second, &stop_at(0.489)),
            Verdict::Confirmed
        );
        assert_eq!(spec.judge(&obs, &second, &stop_at(0.48)), Verdict::Moved);
        assert_eq!(
            spec.judge(&obs, &second, &Observation::free(second)),
            Verdict::Spurious
        );
        let blocked = Observation {
            travelled: Sweep::disc(second.start(), 0.01).unwrap(),
            contact: None,
            blocked: true,
        };
        assert_eq!(spec.judge(&obs, &second, &blocked), Verdict::Blocked);
    }

    #[test]
    fn bad_settings_name_the_field() {
        let mut s = ReprobeSpec::on();
        s.tolerance = -1.0;
        assert!(s
            .validate()
            .unwrap_err()
            .to_string()
            .contains("reprobe.tolerance"));
        let mut s = ReprobeSpec::on();
        s.overshoot = 0.01;
        assert!(s
            .validate()
            .unwrap_err()
            .to_string()
            .contains("reprobe.overshoot"));
        let mut s = ReprobeSpec::on();
        s.max_attempts = 0;
        assert!(s
            .validate()
            .unwrap_err()
            .to_string()
            .contains("reprobe.max_attempts"));
        assert!(!ReprobeSpec::paper().enabled() && ReprobeSpec::on().enabled());
    }
}
