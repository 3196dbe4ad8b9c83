//! What the robot side reports back to the estimators after a guarded sweep.

use serde::{Deserialize, Serialize};

use crate::geometry::Sweep;
use crate::models::Contact;

/// A guarded point-to-point sweep for the robot to execute: move the tip from the sweep's
/// start towards its end at `speed`, stopping at the first contact.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct GuardedSweep {
    /// The planned sweep (start, end, tip radius).
    pub sweep: Sweep,
    /// Commanded tip speed, metres per second.
    pub speed: f64,
}

/// The outcome of a guarded sweep, as the robot (real or simulated) reports it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Observation {
    /// The sweep as travelled: from its start to where the tip stopped.
    pub travelled: Sweep,
    /// The contact at the stop, if the sweep ended in one.
    pub contact: Option<Contact>,
    /// The tip was already touching the object at the start and could not move: a real
    /// arm would have met the object on its way there. Carries no contact; the planner
    /// backs off and tries again.
    pub blocked: bool,
}

impl Observation {
    /// A sweep that ran its full length without contact.
    pub fn free(sweep: Sweep) -> Self {
        Self {
            travelled: sweep,
            contact: None,
            blocked: false,
        }
    }

    /// A sweep that stopped on a contact; `travelled` ends where the tip stopped.
    pub fn contact(travelled: Sweep, contact: Contact) -> Self {
        Self {
            travelled,
            contact: Some(contact),
            blocked: false,
        }
    }
}
