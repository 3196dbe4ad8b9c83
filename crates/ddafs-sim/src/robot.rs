//! The robot side of the loop as a trait, so that arms of different fidelity slot in.

use ddafs_core::{GuardedSweep, Observation, Result};
use rand_chacha::ChaCha8Rng;

use crate::episode::WrenchSample;
use crate::faults::FaultCounts;
use crate::ideal::IdealSensor;
use crate::world::World;

/// Something that executes guarded sweeps and reports their outcome: a simulated arm here,
/// a real controller elsewhere.
pub trait Robot {
    /// Executes one guarded sweep.
    fn execute(&mut self, action: &GuardedSweep) -> Result<Observation>;

    /// Simulated time the sweep took, seconds (for records); 0 if unknown.
    fn last_duration(&self) -> f64 {
        0.0
    }

    /// Hands over the wrench stream recorded so far (the arm's FT samples); empty for
    /// sensors without one.
    fn take_wrenches(&mut self) -> Vec<WrenchSample> {
        Vec::new()
    }

    /// What the simulated sensor faults did so far ([`crate::faults`]); zero for sensors
    /// without faults.
    fn fault_counts(&self) -> FaultCounts {
        FaultCounts::default()
    }
}

/// The paper's Matlab-study robot: it stops at the first contact (a parry shape cast), with
/// the reported stop exact or off by the sensor's stop error ([`IdealSensor`]), noisy
/// point and normal, moving at the commanded speed.
pub struct IdealRobot {
    world: World,
    sensor: IdealSensor,
    rng: ChaCha8Rng,
    last: f64,
}

impl IdealRobot {
    /// An ideal robot in `world` with `sensor` noise, its noise drawn from `rng`.
    pub fn new(world: World, sensor: IdealSensor, rng: ChaCha8Rng) -> Self {
        Self {
            world,
            sensor,
            rng,
            last: 0.0,
        }
    }

    /// The world it acts in.
    pub fn world(&self) -> &World {
        &self.world
    }
}

impl Robot for IdealRobot {
    fn execute(&mut self, action: &GuardedSweep) -> Result<Observation> {
        let obs = self
            .sensor
            .execute(&self.world, &action.sweep, &mut self.rng)?;
        self.last = obs.travelled.length() / action.speed;
        Ok(obs)
    }

    fn last_duration(&self) -> f64 {
        self.last
    }
}
