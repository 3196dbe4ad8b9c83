//! Force-torque sensor and stop-logic faults of the simulated arm ([`crate::arm`]).
//!
//! A real wrist sensor does not deliver the clean, Gaussian stream of the paper's model
//! (Section V-F assumes Gaussian point and normal noise). [`Faults`] adds, each behind
//! its own parameter and off by default:
//!
//! - **impulse spikes**: a short impulse on all six channels (ESD, a flexing cable) that
//!   can fire a guarded stop in free space;
//! - **dropped samples**: a sample lost on the way to the controller, which holds the last
//!   value or skips the cycle;
//! - **stale samples**: the controller reads the previous sample again;
//! - **bias drift** within an episode: linear and random-walk, force and torque;
//! - **saturation** at the sensor's range, per axis;
//! - **noise bursts**: a stretch of samples with extra Gaussian noise;
//! - **late stops**: the threshold crossing acted on several control cycles late, so the
//!   tip goes deeper;
//! - a **kinematic error** override of [`crate::ArmConfig::kinematic_sigma`].
//!
//! The sensor faults act on the 1 kHz stream in this order: the arm's measured wrench
//! (physics, bias, noise) plus drift, spike and burst, clamped at the range (the
//! sensor's electronics), then dropped or repeated (the transport). What the controller
//! receives is what the stop logic and the contact estimate use and what the episode
//! records. Each fault draws from its own stream of the arm's random generator
//! ([`rand_chacha::ChaCha8Rng::set_stream`] on a copy), so that a fault-free arm draws
//! exactly the numbers it drew before faults existed (results are bit for bit the same),
//! and turning one fault on does not change when another fires.
//!
//! [`Faults::profile`]`("harsh")` turns every fault on at a level a real cell can show;
//! each field's documentation gives its `harsh` value and why. `docs/faults.md` has the
//! table.

use ddafs_core::sensing::Wrench;
use ddafs_core::{DdafsError, Result};
use nalgebra::Vector3;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::Serialize;

/// Torque per unit force of the spikes and bursts, metres: a disturbance in the strain
/// gauges reaches every channel through the calibration matrix; 0.02 m is the ratio of the
/// arm's default torque to force noise (0.02 N·m to 1 N).
pub const DISTURBANCE_LEVER: f64 = 0.02;

/// The simulated faults of the arm's force-torque sensor and stop logic. Every fault is
/// off by default ([`Faults::none`]); the field that switches it on is named in its
/// documentation, the others only shape it. [`Faults::validate`] names a bad field
/// (`faults.<field>`), [`Faults::set`] sets one by name.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, serde::Deserialize)]
pub struct Faults {
    /// Impulse spikes per second of motion (default 0: none; `harsh` 0.01, one in 100 s
    /// of motion, about one per `paper-robot` episode: glitches from ESD, a flexing cable
    /// through a moving wrist or a loose connector come at random and rarely, but a
    /// localisation that cannot survive one in a whole episode is fragile).
    pub spike_rate: f64,
    /// A spike's force, newtons, in a random direction, with a torque of
    /// [`DISTURBANCE_LEVER`] times it in another (default and `harsh` 100: twice the 50 N
    /// threshold, a glitch in the gauges' amplifier reaches a good part of the range).
    pub spike_magnitude: f64,
    /// A spike's length, samples (default and `harsh` 2).
    pub spike_duration: usize,
    /// Probability that a sample is lost on the way to the controller (default 0;
    /// `harsh` 0.01: UDP streaming of a 1 kHz sensor, as ATI's Net F/T does, loses of the
    /// order of 0.1–1 % of packets on a shared network; a healthy EtherCAT line loses far
    /// fewer, a poor cable or connector in a drag chain more).
    pub drop_probability: f64,
    /// What the controller does with a lost sample: hold the last value (true, the
    /// default) or skip the cycle (false: no value, no threshold check, nothing recorded).
    pub drop_hold: bool,
    /// Probability that the controller reads the previous sample again (a stale
    /// buffer; default 0; `harsh` 0.01: a sensor and a controller on unsynchronised
    /// 1 kHz clocks with a millisecond of jitter re-read or skip samples at this rate).
    pub stale_probability: f64,
    /// Linear force-bias drift, N/s of motion, in a direction drawn per episode (default
    /// 0; `harsh` 0.02, 1.2 N a minute: the warm-up drift of a strain-gauge sensor, a few
    /// tenths of a percent of a 130 N range per minute, before it is re-zeroed).
    pub force_drift: f64,
    /// Linear torque-bias drift, N·m/s, in a direction drawn per episode (default 0;
    /// `harsh` 0.0004: the force drift times the default bias ratio, 0.02 m).
    pub torque_drift: f64,
    /// Random-walk force-bias drift, N/√s per axis (default 0; `harsh` 0.05: 0.5 N after
    /// 100 s, half the default per-sample noise).
    pub force_walk: f64,
    /// Random-walk torque-bias drift, N·m/√s per axis (default 0; `harsh` 0.001).
    pub torque_walk: f64,
    /// The sensor's force range per axis, newtons: readings clamp at ±this (default 0:
    /// no limit; `harsh` 130, the Fx/Fy range of an ATI Gamma SI-130-10, a common wrist
    /// sensor for this payload; the stop's overshoot and damping peaks reach it).
    pub force_range: f64,
    /// The sensor's torque range per axis, N·m (default 0: no limit; `harsh` 10, the
    /// Gamma SI-130-10's: with the sensor 0.2 m up the tool, a 50 N stop already needs
    /// 10 N·m, so the torque clamps around every stop).
    pub torque_range: f64,
    /// Noise bursts per second of motion (default 0; `harsh` 0.05, one in 20 s: a drive's
    /// PWM or a welding cell nearby coupling into an unshielded sensor cable).
    pub burst_rate: f64,
    /// A burst's length, samples (default and `harsh` 50, 50 ms).
    pub burst_duration: usize,
    /// A burst's force noise, standard deviation per axis, newtons, with
    /// [`DISTURBANCE_LEVER`] times it on the torques (default and `harsh` 8: eight times
    /// the sensor's own noise; now and then a burst alone crosses a 50 N threshold).
    pub burst_sigma: f64,
    /// Control cycles by which the stop acts after the threshold crossing (default 0:
    /// at once; `harsh` 10, 10 ms: a controller reading the sensor through a filter and a
    /// 4 ms robot interface, as KUKA's RSI, that misses its cycle now and then).
    pub late_stop_samples: usize,
    /// Probability that a stop is late, given `late_stop_samples` > 0 (default 1: every
    /// stop, a fixed latency; `harsh` 0.3: jitter, one stop in three).
    pub late_stop_probability: f64,
    /// Kinematic error override: replaces [`crate::ArmConfig::kinematic_sigma`], metres
    /// (default `None`: the arm's own; `harsh` 0.003, the configuration-dependent absolute
    /// accuracy of an uncalibrated six-axis arm with its tool, a few millimetres).
    pub kinematic_sigma: Option<f64>,
}

impl Default for Faults {
    fn default() -> Self {
        Self::none()
    }
}

/// What fired during an episode (or a sweep), as counted by the arm.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, serde::Deserialize)]
pub struct FaultCounts {
    /// Impulse spikes started.
    pub spikes: usize,
    /// Samples lost (held or skipped).
    pub drops: usize,
    /// Samples read again (stale).
    pub stale: usize,
    /// Samples with at least one channel clamped at the sensor's range.
    pub saturated: usize,
    /// Noise bursts started.
    pub bursts: usize,
    /// Stops acted on late.
    pub late_stops: usize,
    /// Guarded stops that fired with the tip touching nothing (a spike, a burst, a stale
    /// or held value): contacts that no pose explains.
    pub free_space_stops: usize,
    /// Guarded stops the stop-profile check judged transient
    /// ([`crate::ArmConfig::profile_fraction`]); the arm re-armed the guard and went on.
    #[serde(default)]
    pub transient_stops: usize,
    /// Of those, stops that fired while the tip was touching the object: real contacts the
    /// check threw away (a graze that let go within the window).
    #[serde(default)]
    pub rejected_contacts: usize,
}

impl FaultCounts {
    /// Whether nothing fired.
    pub fn is_empty(&self) -> bool {
        *self == Self::default()
    }
}

impl std::ops::AddAssign for FaultCounts {
    fn add_assign(&mut self, o: Self) {
        self.spikes += o.spikes;
        self.drops += o.drops;
        self.stale += o.stale;
        self.saturated += o.saturated;
        self.bursts += o.bursts;
        self.late_stops += o.late_stops;
        self.free_space_stops += o.free_space_stops;
        self.transient_stops += o.transient_stops;
        self.rejected_contacts += o.rejected_contacts;
    }
}

impl std::iter::Sum for FaultCounts {
    fn sum<I: Iterator<Item = Self>>(iter: I) -> Self {
        let mut s = Self::default();
        for c in iter {
            s += c;
        }
        s
    }
}

fn non_negative(name: &'static str, v: f64) -> Result<()> {
    ddafs_core::error::check_finite(name, v)?;
    if v < 0.0 {
        return Err(DdafsError::InvalidArgument {
            name,
            reason: format!("must not be negative, got {v}"),
        });
    }
    Ok(())
}

fn probability(name: &'static str, v: f64) -> Result<()> {
    ddafs_core::error::check_finite(name, v)?;
    if !(0.0..=1.0).contains(&v) {
        return Err(DdafsError::InvalidArgument {
            name,
            reason: format!("must be a probability in [0, 1], got {v}"),
        });
    }
    Ok(())
}

fn count(name: &'static str, v: f64, min: f64) -> Result<usize> {
    if !(v.is_finite() && (min..=1e6).contains(&v)) {
        return Err(DdafsError::InvalidArgument {
            name,
            reason: format!("must be a count from {min} to 1e6, got {v}"),
        });
    }
    Ok(v.round() as usize)
}

impl Faults {
    /// No faults: the arm as it was (every field at its default).
    pub const fn none() -> Self {
        Self {
            spike_rate: 0.0,
            spike_magnitude: 100.0,
            spike_duration: 2,
            drop_probability: 0.0,
            drop_hold: true,
            stale_probability: 0.0,
            force_drift: 0.0,
            torque_drift: 0.0,
            force_walk: 0.0,
            torque_walk: 0.0,
            force_range: 0.0,
            torque_range: 0.0,
            burst_rate: 0.0,
            burst_duration: 50,
            burst_sigma: 8.0,
            late_stop_samples: 0,
            late_stop_probability: 1.0,
            kinematic_sigma: None,
        }
    }

    /// Every fault on at the levels of its field's documentation.
    pub const fn harsh() -> Self {
        Self {
            spike_rate: 0.01,
            drop_probability: 0.01,
            stale_probability: 0.01,
            force_drift: 0.02,
            torque_drift: 0.0004,
            force_walk: 0.05,
            torque_walk: 0.001,
            force_range: 130.0,
            torque_range: 10.0,
            burst_rate: 0.05,
            late_stop_samples: 10,
            late_stop_probability: 0.3,
            kinematic_sigma: Some(0.003),
            ..Self::none()
        }
    }

    /// The names [`Faults::profile`] takes.
    pub const PROFILES: [&'static str; 2] = ["none", "harsh"];

    /// A named profile: `"none"` ([`Faults::none`]) or `"harsh"` ([`Faults::harsh`]).
    pub fn profile(name: &str) -> Result<Self> {
        match name.trim() {
            "none" => Ok(Self::none()),
            "harsh" => Ok(Self::harsh()),
            other => Err(DdafsError::InvalidArgument {
                name: "faults",
                reason: format!(
                    "unknown fault profile {other:?}; expected one of {} or key=value with a key from {}",
                    Self::PROFILES.join(", "),
                    Self::FIELDS.join(", ")
                ),
            }),
        }
    }

    /// Whether any fault is on (the kinematic override counts).
    pub fn any(&self) -> bool {
        self.spike_rate > 0.0
            || self.drop_probability > 0.0
            || self.stale_probability > 0.0
            || self.force_drift > 0.0
            || self.torque_drift > 0.0
            || self.force_walk > 0.0
            || self.torque_walk > 0.0
            || self.force_range > 0.0
            || self.torque_range > 0.0
            || self.burst_rate > 0.0
            || self.late_stop_samples > 0
            || self.kinematic_sigma.is_some()
    }

    /// Checks every field: non-negative rates, drifts, magnitudes and ranges;
    /// probabilities in [0, 1]; spikes and bursts at least one sample long. Errors name
    /// the field (`faults.<field>`).
    pub fn validate(&self) -> Result<()> {
        non_negative("faults.spike_rate", self.spike_rate)?;
        non_negative("faults.spike_magnitude", self.spike_magnitude)?;
        if self.spike_duration == 0 {
            return Err(DdafsError::InvalidArgument {
                name: "faults.spike_duration",
                reason: "must be at least 1 sample, got 0".into(),
            });
        }
        probability("faults.drop_probability", self.drop_probability)?;
        probability("faults.stale_probability", self.stale_probability)?;
        non_negative("faults.force_drift", self.force_drift)?;
        non_negative("faults.torque_drift", self.torque_drift)?;
        non_negative("faults.force_walk", self.force_walk)?;
        non_negative("faults.torque_walk", self.torque_walk)?;
        non_negative("faults.force_range", self.force_range)?;
        non_negative("faults.torque_range", self.torque_range)?;
        non_negative("faults.burst_rate", self.burst_rate)?;
        if self.burst_duration == 0 {
            return Err(DdafsError::InvalidArgument {
                name: "faults.burst_duration",
                reason: "must be at least 1 sample, got 0".into(),
            });
        }
        non_negative("faults.burst_sigma", self.burst_sigma)?;
        probability("faults.late_stop_probability", self.late_stop_probability)?;
        if let Some(k) = self.kinematic_sigma {
            non_negative("faults.kinematic_sigma", k)?;
        }
        Ok(())
    }

    /// The names [`Faults::set`] takes, one per field.
    pub const FIELDS: [&'static str; 18] = [
        "spike_rate",
        "spike_magnitude",
        "spike_duration",
        "drop_probability",
        "drop_hold",
        "stale_probability",
        "force_drift",
        "torque_drift",
        "force_walk",
        "torque_walk",
        "force_range",
        "torque_range",
        "burst_rate",
        "burst_duration",
        "burst_sigma",
        "late_stop_samples",
        "late_stop_probability",
        "kinematic_sigma",
    ];

    /// Sets the field `name` (one of [`Faults::FIELDS`]) from a number and validates the
    /// result; on error nothing changes. Counts (`spike_duration`, `burst_duration`,
    /// `late_stop_samples`) round, `drop_hold` is true when non-zero, and
    /// `kinematic_sigma` 0 removes the override (the arm's own applies; set the arm's
    /// `kinematic_sigma` to 0 for none).
    pub fn set(&mut self, name: &str, value: f64) -> Result<()> {
        let mut f = *self;
        match name {
            "spike_rate" => f.spike_rate = value,
            "spike_magnitude" => f.spike_magnitude = value,
            "spike_duration" => f.spike_duration = count("faults.spike_duration", value, 1.0)?,
            "drop_probability" => f.drop_probability = value,
            "drop_hold" => {
                ddafs_core::error::check_finite("faults.drop_hold", value)?;
                f.drop_hold = value != 0.0
            }
            "stale_probability" => f.stale_probability = value,
            "force_drift" => f.force_drift = value,
            "torque_drift" => f.torque_drift = value,
            "force_walk" => f.force_walk = value,
            "torque_walk" => f.torque_walk = value,
            "force_range" => f.force_range = value,
            "torque_range" => f.torque_range = value,
            "burst_rate" => f.burst_rate = value,
            "burst_duration" => f.burst_duration = count("faults.burst_duration", value, 1.0)?,
            "burst_sigma" => f.burst_sigma = value,
            "late_stop_samples" => {
                f.late_stop_samples = count("faults.late_stop_samples", value, 0.0)?
            }
            "late_stop_probability" => f.late_stop_probability = value,
            "kinematic_sigma" => f.kinematic_sigma = if value == 0.0 { None } else { Some(value) },
            other => {
                return Err(DdafsError::InvalidArgument {
                    name: "faults",
                    reason: format!(
                        "unknown fault parameter {other:?}; expected one of {}",
                        Self::FIELDS.join(", ")
                    ),
                })
            }
        }
        f.validate()?;
        *self = f;
        Ok(())
    }

    /// Applies settings in order, as on the command line: a profile name
    /// ([`Faults::profile`]) replaces every field, `key=value` sets one
    /// ([`Faults::set`]); so `["harsh", "spike_rate=0"]` is the harsh profile without
    /// spikes. On error nothing changes.
    pub fn apply(&mut self, settings: &[String]) -> Result<()> {
        let mut f = *self;
        for item in settings {
            match item.split_once('=') {
                None => f = Self::profile(item)?,
                Some((k, v)) => {
                    let v: f64 = v.trim().parse().map_err(|_| DdafsError::InvalidArgument {
                        name: "faults",
                        reason: format!("{}: {v:?} is not a number", k.trim()),
                    })?;
                    f.set(k.trim(), v)?;
                }
            }
        }
        *self = f;
        Ok(())
    }

    /// The faults as `(name, value)` pairs in [`Faults::FIELDS`] order (booleans as 0/1,
    /// no kinematic override as 0): what [`Faults::set`] takes back.
    pub fn values(&self) -> [(&'static str, f64); 18] {
        let v = [
            self.spike_rate,
            self.spike_magnitude,
            self.spike_duration as f64,
            self.drop_probability,
            if self.drop_hold { 1.0 } else { 0.0 },
            self.stale_probability,
            self.force_drift,
            self.torque_drift,
            self.force_walk,
            self.torque_walk,
            self.force_range,
            self.torque_range,
            self.burst_rate,
            self.burst_duration as f64,
            self.burst_sigma,
            self.late_stop_samples as f64,
            self.late_stop_probability,
            self.kinematic_sigma.unwrap_or(0.0),
        ];
        std::array::from_fn(|i| (Self::FIELDS[i], v[i]))
    }
}

fn gauss3(rng: &mut ChaCha8Rng, sigma: f64) -> Vector3<f64> {
    let x: f64 = StandardNormal.sample(rng);
    let y: f64 = StandardNormal.sample(rng);
    let z: f64 = StandardNormal.sample(rng);
    Vector3::new(x, y, z) * sigma
}

fn unit3(rng: &mut ChaCha8Rng) -> Vector3<f64> {
    loop {
        let v = gauss3(rng, 1.0);
        let n = v.norm();
        if n > 1e-9 {
            return v / n;
        }
    }
}

/// One fault's own random stream.
fn stream(base: &ChaCha8Rng, k: u64) -> ChaCha8Rng {
    let mut r = base.clone();
    r.set_stream(base.get_stream().wrapping_add(k));
    r
}

/// The arm's running fault state: what is active, the drift so far, the last value the
/// controller received, and the counts.
pub(crate) struct FaultState {
    f: Faults,
    spike_rng: ChaCha8Rng,
    drop_rng: ChaCha8Rng,
    stale_rng: ChaCha8Rng,
    drift_rng: ChaCha8Rng,
    burst_rng: ChaCha8Rng,
    late_rng: ChaCha8Rng,
    spike_left: usize,
    spike: Wrench,
    burst_left: usize,
    drift_force_dir: Vector3<f64>,
    drift_torque_dir: Vector3<f64>,
    walk: Wrench,
    last: Option<Wrench>,
    counts: FaultCounts,
}

impl FaultState {
    /// The state for `f`, its streams split off `base` (which is not advanced).
    pub(crate) fn new(f: Faults, base: &ChaCha8Rng) -> Self {
        let mut drift_rng = stream(base, 4);
        let (drift_force_dir, drift_torque_dir) = if f.force_drift > 0.0 || f.torque_drift > 0.0 {
            (unit3(&mut drift_rng), unit3(&mut drift_rng))
        } else {
            (Vector3::zeros(), Vector3::zeros())
        };
        let zero = Wrench::new(Vector3::zeros(), Vector3::zeros());
        Self {
            f,
            spike_rng: stream(base, 1),
            drop_rng: stream(base, 2),
            stale_rng: stream(base, 3),
            drift_rng,
            burst_rng: stream(base, 5),
            late_rng: stream(base, 6),
            spike_left: 0,
            spike: zero,
            burst_left: 0,
            drift_force_dir,
            drift_torque_dir,
            walk: zero,
            last: None,
            counts: FaultCounts::default(),
        }
    }

    /// The counts so far.
    pub(crate) fn counts(&self) -> FaultCounts {
        self.counts
    }

    /// A new sweep: nothing carries over from the last one's transport (the transfer
    /// between sweeps, not simulated, refreshed the controller's value) or disturbances.
    pub(crate) fn start_sweep(&mut self) {
        self.last = None;
        self.spike_left = 0;
        self.burst_left = 0;
    }

    /// What the controller receives for the sensor's `measured` wrench at time `t`
    /// (seconds of motion since the episode began) with control period `dt`: `None` for a
    /// skipped cycle.
    pub(crate) fn deliver(&mut self, measured: Wrench, t: f64, dt: f64) -> Option<Wrench> {
        let f = self.f;
        let mut force = measured.force;
        let mut torque = measured.torque;
        // Drift of the bias.
        if f.force_drift > 0.0 || f.torque_drift > 0.0 {
            force += self.drift_force_dir * (f.force_drift * t);
            torque += self.drift_torque_dir * (f.torque_drift * t);
        }
        if f.force_walk > 0.0 || f.torque_walk > 0.0 {
            let s = dt.sqrt();
            self.walk.force += gauss3(&mut self.drift_rng, f.force_walk * s);
            self.walk.torque += gauss3(&mut self.drift_rng, f.torque_walk * s);
            force += self.walk.force;
            torque += self.walk.torque;
        }
        // Spikes.
        if f.spike_rate > 0.0 {
            if self.spike_left == 0 && self.spike_rng.random::<f64>() < f.spike_rate * dt {
                self.spike_left = f.spike_duration;
                self.spike = Wrench::new(
                    unit3(&mut self.spike_rng) * f.spike_magnitude,
                    unit3(&mut self.spike_rng) * (f.spike_magnitude * DISTURBANCE_LEVER),
                );
                self.counts.spikes += 1;
            }
            if self.spike_left > 0 {
                self.spike_left -= 1;
                force += self.spike.force;
                torque += self.spike.torque;
            }
        }
        // Noise bursts.
        if f.burst_rate > 0.0 {
            if self.burst_left == 0 && self.burst_rng.random::<f64>() < f.burst_rate * dt {
                self.burst_left = f.burst_duration;
                self.counts.bursts += 1;
            }
            if self.burst_left > 0 {
                self.burst_left -= 1;
                force += gauss3(&mut self.burst_rng, f.burst_sigma);
                torque += gauss3(&mut self.burst_rng, f.burst_sigma * DISTURBANCE_LEVER);
            }
        }
        // Saturation at the sensor's range.
        let mut clamped = false;
        let mut clamp = |v: &mut Vector3<f64>, range: f64| {
            if range > 0.0 {
                for x in v.iter_mut() {
                    if x.abs() > range {
                        *x = x.clamp(-range, range);
                        clamped = true;
                    }
                }
            }
        };
        clamp(&mut force, f.force_range);
        clamp(&mut torque, f.torque_range);
        if clamped {
            self.counts.saturated += 1;
        }
        let sample = Wrench::new(force, torque);
        // The transport: a lost sample, or a stale one.
        if f.drop_probability > 0.0 && self.drop_rng.random::<f64>() < f.drop_probability {
            self.counts.drops += 1;
            if !f.drop_hold {
                return None;
            }
            // Held: the last value received, or the sensor's zero before any.
            let held = self
                .last
                .unwrap_or(Wrench::new(Vector3::zeros(), Vector3::zeros()));
            self.last = Some(held);
            return Some(held);
        }
        if f.stale_probability > 0.0 && self.stale_rng.random::<f64>() < f.stale_probability {
            if let Some(prev) = self.last {
                self.counts.stale += 1;
                return Some(prev);
            }
        }
        self.last = Some(sample);
        Some(sample)
    }

    /// At a threshold crossing: the control cycles until the stop acts (0 at once).
    pub(crate) fn stop_delay(&mut self) -> usize {
        let f = self.f;
        if f.late_stop_samples == 0 {
            return 0;
        }
        if f.late_stop_probability >= 1.0 || self.late_rng.random::<f64>() < f.late_stop_probability
        {
            self.counts.late_stops += 1;
            f.late_stop_samples
        } else {
            0
        }
    }

    /// A stop fired with the tip touching nothing.
    pub(crate) fn free_space_stop(&mut self) {
        self.counts.free_space_stops += 1;
    }

    /// A stop the stop-profile check judged transient; `touching` when the tip was in
    /// contact as it fired.
    pub(crate) fn transient_stop(&mut self, touching: bool) {
        self.counts.transient_stops += 1;
        if touching {
            self.counts.rejected_contacts += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn w(f: [f64; 3]) -> Wrench {
        Wrench::new(Vector3::from(f), Vector3::zeros())
    }

    #[test]
    fn the_profiles_validate_and_none_is_the_default() {
        assert_eq!(Faults::default(), Faults::none());
        assert!(!Faults::none().any());
        let h = Faults::profile("harsh").unwrap();
        assert_eq!(h, Faults::harsh());
        h.validate().unwrap();
        assert!(h.any());
        // Every fault is on in harsh.
        assert!(h.spike_rate > 0.0 && h.drop_probability > 0.0 && h.stale_probability > 0.0);
        assert!(h.force_drift > 0.0 && h.force_walk > 0.0 && h.torque_drift > 0.0);
        assert!(h.force_range > 0.0 && h.torque_range > 0.0 && h.burst_rate > 0.0);
        assert!(h.late_stop_samples > 0 && h.late_stop_probability > 0.0);
        assert_eq!(h.kinematic_sigma, Some(0.003));
        let e = Faults::profile("gentle").unwrap_err().to_string();
        assert!(e.contains("gentle") && e.contains("harsh"), "{e}");
    }

    #[test]
    fn invalid_values_are_refused_naming_the_field() {
        for (k, v) in [
            ("spike_rate", -1.0),
            ("spike_magnitude", f64::NAN),
            ("spike_duration", 0.0),
            ("drop_probability", 1.5),
            ("stale_probability", -0.1),
            ("force_drift", f64::INFINITY),
            ("torque_walk", -1.0),
            ("force_range", -130.0),
            ("burst_duration", 1e9),
            ("burst_sigma", -1.0),
            ("late_stop_samples", -1.0),
            ("late_stop_probability", 2.0),
            ("kinematic_sigma", -0.003),
            ("drop_hold", f64::NAN),
        ] {
            let mut f = Faults::harsh();
            let e = f.set(k, v).unwrap_err().to_string();
            assert!(e.contains(&format!("faults.{k}")), "{k}: {e}");
            assert_eq!(f, Faults::harsh(), "{k} changed on error");
        }
        let mut f = Faults::none();
        let e = f.set("spike_speed", 1.0).unwrap_err().to_string();
        assert!(e.contains("spike_speed") && e.contains("spike_rate"), "{e}");
        let e = f.apply(&["spike_rate=x".into()]).unwrap_err().to_string();
        assert!(
            e.contains("spike_rate") && e.contains("not a number"),
            "{e}"
        );
        // A failing list changes nothing, even after good items.
        assert!(f
            .apply(&["harsh".into(), "drop_probability=2".into()])
            .is_err());
        assert_eq!(f, Faults::none());
        // A struct built by hand is checked too.
        let bad = Faults {
            kinematic_sigma: Some(f64::NAN),
            ..Faults::none()
        };
        assert!(bad
            .validate()
            .unwrap_err()
            .to_string()
            .contains("faults.kinematic_sigma"));
    }

    #[test]
    fn set_and_apply_by_name_round_trip() {
        let mut f = Faults::none();
        f.apply(&[
            "harsh".into(),
            "spike_rate=0".into(),
            "late_stop_samples=3".into(),
            "drop_hold=0".into(),
            "kinematic_sigma=0".into(),
        ])
        .unwrap();
        assert_eq!(f.spike_rate, 0.0);
        assert_eq!(f.late_stop_samples, 3);
        assert!(!f.drop_hold);
        assert_eq!(f.kinematic_sigma, None);
        assert_eq!(f.force_range, 130.0);
        // values() gives back what set() takes.
        let mut g = Faults::none();
        for (k, v) in Faults::harsh().values() {
            g.set(k, v).unwrap();
        }
        assert_eq!(g, Faults::harsh());
        assert_eq!(Faults::FIELDS.len(), Faults::harsh().values().len());
    }

    #[test]
    fn saturation_clamps_each_axis() {
        let f = Faults {
            force_range: 130.0,
            torque_range: 10.0,
            ..Faults::none()
        };
        let mut s = FaultState::new(f, &ChaCha8Rng::seed_from_u64(1));
        let out = s
            .deliver(
                Wrench::new(
                    Vector3::new(200.0, -150.0, 20.0),
                    Vector3::new(-12.0, 3.0, 0.0),
                ),
                0.0,
                1e-3,
            )
            .unwrap();
        assert_eq!(out.force, Vector3::new(130.0, -130.0, 20.0));
        assert_eq!(out.torque, Vector3::new(-10.0, 3.0, 0.0));
        assert_eq!(s.counts().saturated, 1);
        let inside = s.deliver(w([50.0, 0.0, 0.0]), 0.0, 1e-3).unwrap();
        assert_eq!(inside.force.x, 50.0);
        assert_eq!(s.counts().saturated, 1);
    }

    #[test]
    fn drops_hold_or_skip_and_stale_repeats() {
        let hold = Faults {
            drop_probability: 0.3,
            ..Faults::none()
        };
        let mut s = FaultState::new(hold, &ChaCha8Rng::seed_from_u64(2));
        let mut prev: Option<Wrench> = None;
        let mut repeats = 0;
        for i in 1..=1000 {
            let x = w([i as f64, 0.0, 0.0]);
            let out = s.deliver(x, 0.0, 1e-3).unwrap();
            if out.force.x != i as f64 {
                // A held sample is the last one received (or zero at first).
                assert_eq!(out, prev.unwrap_or(w([0.0; 3])));
                repeats += 1;
            }
            prev = Some(out);
        }
        assert_eq!(repeats, s.counts().drops);
        assert!((250..350).contains(&repeats), "{repeats}");
        let skip = Faults {
            drop_hold: false,
            ..hold
        };
        let mut s = FaultState::new(skip, &ChaCha8Rng::seed_from_u64(2));
        let skipped = (0..1000)
            .filter(|&i| s.deliver(w([i as f64, 0.0, 0.0]), 0.0, 1e-3).is_none())
            .count();
        assert_eq!(skipped, s.counts().drops);
        assert!(skipped > 250);
        let stale = Faults {
            stale_probability: 0.2,
            ..Faults::none()
        };
        let mut s = FaultState::new(stale, &ChaCha8Rng::seed_from_u64(3));
        let outs: Vec<f64> = (0..1000)
            .map(|i| {
                s.deliver(w([i as f64, 0.0, 0.0]), 0.0, 1e-3)
                    .unwrap()
                    .force
                    .x
            })
            .collect();
        let repeated = outs.windows(2).filter(|p| p[0] == p[1]).count();
        assert_eq!(repeated, s.counts().stale);
        assert!((150..250).contains(&repeated), "{repeated}");
        // A stale sample is never newer than the one it replaces.
        assert!(outs.iter().enumerate().all(|(i, &x)| x <= i as f64));
    }

    #[test]
    fn drift_is_linear_or_a_random_walk() {
        let lin = Faults {
            force_drift: 0.02,
            ..Faults::none()
        };
        let mut s = FaultState::new(lin, &ChaCha8Rng::seed_from_u64(4));
        let a = s.deliver(w([0.0; 3]), 10.0, 1e-3).unwrap().force;
        let b = s.deliver(w([0.0; 3]), 100.0, 1e-3).unwrap().force;
        assert!((a.norm() - 0.2).abs() < 1e-12 && (b.norm() - 2.0).abs() < 1e-12);
        assert!((b - a * 10.0).norm() < 1e-12, "one direction");
        let walk = Faults {
            force_walk: 0.05,
            ..Faults::none()
        };
        let mut s = FaultState::new(walk, &ChaCha8Rng::seed_from_u64(5));
        let mut last = Vector3::zeros();
        for _ in 0..100_000 {
            last = s.deliver(w([0.0; 3]), 0.0, 1e-3).unwrap().force;
        }
        // After 100 s, σ = 0.05 √100 = 0.5 N per axis.
        assert!(last.norm() > 0.05 && last.norm() < 3.0, "{}", last.norm());
    }

    #[test]
    fn spikes_and_bursts_fire_at_their_rate() {
        let f = Faults {
            spike_rate: 2.0,
            spike_duration: 3,
            ..Faults::none()
        };
        let mut s = FaultState::new(f, &ChaCha8Rng::seed_from_u64(6));
        let big = (0..100_000)
            .filter(|_| s.deliver(w([0.0; 3]), 0.0, 1e-3).unwrap().force.norm() > 99.0)
            .count();
        let n = s.counts().spikes;
        // 2 per second over 100 s, each 3 samples of 100 N.
        assert!((140..260).contains(&n), "{n}");
        assert_eq!(big, 3 * n);
        let b = Faults {
            burst_rate: 1.0,
            ..Faults::none()
        };
        let mut s = FaultState::new(b, &ChaCha8Rng::seed_from_u64(7));
        let noisy = (0..100_000)
            .filter(|_| s.deliver(w([0.0; 3]), 0.0, 1e-3).unwrap().force.norm() > 0.0)
            .count();
        assert!((60..140).contains(&s.counts().bursts));
        assert_eq!(noisy, 50 * s.counts().bursts);
    }

    #[test]
    fn each_fault_has_its_own_stream() {
        let base = ChaCha8Rng::seed_from_u64(8);
        // Spikes fire at the same samples with or without the other faults.
        let only = Faults {
            spike_rate: 5.0,
            ..Faults::none()
        };
        let all = Faults {
            spike_rate: 5.0,
            force_range: 0.0,
            ..Faults::harsh()
        };
        let times = |f: Faults| {
            let mut s = FaultState::new(f, &base);
            (0..20_000)
                .filter(|_| {
                    let before = s.counts().spikes;
                    s.deliver(w([0.0; 3]), 0.0, 1e-3);
                    s.counts().spikes > before
                })
                .collect::<Vec<_>>()
        };
        let t = times(only);
        assert!(!t.is_empty());
        assert_eq!(t, times(all));
    }

    #[test]
    fn late_stops_at_their_probability() {
        let f = Faults {
            late_stop_samples: 4,
            late_stop_probability: 0.3,
            ..Faults::none()
        };
        let mut s = FaultState::new(f, &ChaCha8Rng::seed_from_u64(9));
        let d: Vec<usize> = (0..1000).map(|_| s.stop_delay()).collect();
        assert!(d.iter().all(|&k| k == 0 || k == 4));
        let late = d.iter().filter(|&&k| k == 4).count();
        assert_eq!(late, s.counts().late_stops);
        assert!((230..370).contains(&late), "{late}");
        let mut none = FaultState::new(Faults::none(), &ChaCha8Rng::seed_from_u64(9));
        assert_eq!(none.stop_delay(), 0);
        assert_eq!(none.counts().late_stops, 0);
    }

    #[test]
    fn counts_add_up() {
        let a = FaultCounts {
            spikes: 1,
            drops: 2,
            ..FaultCounts::default()
        };
        let total: FaultCounts = [a, a, FaultCounts::default()].into_iter().sum();
        assert_eq!((total.spikes, total.drops, total.stale), (2, 4, 0));
        assert!(!total.is_empty() && FaultCounts::default().is_empty());
    }
}

/// The faults in the arm: each changes the stream or the stop as claimed.
#[cfg(test)]
mod arm_tests {
    use super::*;
    use crate::arm::{ArmConfig, ArmRobot};
    use crate::robot::Robot;
    use crate::world::World;
    use ddafs_core::{Bounds, ConvexPolygon, GuardedSweep, Point2, Pose2, Sweep};
    use rand::SeedableRng;

    fn world() -> World {
        World::new(
            Bounds::new(0.0, 0.0, 1.0, 1.0).unwrap(),
            ConvexPolygon::rectangle(0.2, 0.1).unwrap(),
            Pose2::new(0.5, 0.5, 0.0).unwrap(),
        )
        .unwrap()
    }

    fn quiet(faults: Faults) -> ArmConfig {
        ArmConfig {
            force_noise: 0.0,
            torque_noise: 0.0,
            force_bias: 0.0,
            torque_bias: 0.0,
            kinematic_sigma: 0.0,
            friction: 0.0,
            faults,
            ..ArmConfig::default()
        }
    }

    fn arm(cfg: ArmConfig, seed: u64) -> ArmRobot {
        ArmRobot::new(&world(), 0.1, 0.0125, cfg, ChaCha8Rng::seed_from_u64(seed)).unwrap()
    }

    /// Towards the +x face (x = 0.6), first touch of the tip centre at 0.6125.
    fn towards_face(speed: f64) -> GuardedSweep {
        GuardedSweep {
            sweep: Sweep::new(Point2::new(0.9, 0.52), Point2::new(0.3, 0.52), 0.0125).unwrap(),
            speed,
        }
    }

    /// Along the table, far from the object.
    fn free() -> GuardedSweep {
        GuardedSweep {
            sweep: Sweep::new(Point2::new(0.9, 0.9), Point2::new(0.1, 0.9), 0.0125).unwrap(),
            speed: 0.05,
        }
    }

    fn run(cfg: ArmConfig, seed: u64, s: &GuardedSweep) -> (ddafs_core::Observation, Vec<WS>) {
        let mut a = arm(cfg, seed);
        let o = a.execute(s).unwrap();
        (o, a.take_wrenches())
    }

    type WS = crate::episode::WrenchSample;

    fn force(s: &WS) -> Vector3<f64> {
        Vector3::from(s.force)
    }

    #[test]
    fn without_faults_the_arm_draws_exactly_what_it_did() {
        // Parameters that only shape a fault that is off change nothing, bit for bit.
        let shaped = Faults {
            spike_magnitude: 7.0,
            burst_sigma: 1.0,
            late_stop_probability: 0.5,
            drop_hold: false,
            ..Faults::none()
        };
        assert!(!shaped.any());
        for s in [towards_face(0.02), free()] {
            let base = run(ArmConfig::default(), 11, &s);
            let same = run(
                ArmConfig {
                    faults: shaped,
                    ..ArmConfig::default()
                },
                11,
                &s,
            );
            assert_eq!(base, same);
        }
        let mut a = arm(ArmConfig::default(), 11);
        a.execute(&towards_face(0.02)).unwrap();
        assert!(a.fault_counts().is_empty());
    }

    #[test]
    fn a_spike_fires_a_stop_in_free_space_without_the_profile_check() {
        let f = Faults {
            spike_rate: 5.0,
            ..Faults::none()
        };
        let (clean, _) = run(quiet(Faults::none()), 1, &free());
        assert!(clean.contact.is_none());
        let unchecked = ArmConfig {
            profile_fraction: 0.0,
            ..quiet(f)
        };
        let mut a = arm(unchecked, 1);
        let o = a.execute(&free()).unwrap();
        assert!(o.contact.is_some(), "a spike stops the sweep as a contact");
        assert!(o.travelled.length() < 0.5 * free().sweep.length());
        let c = a.fault_counts();
        assert_eq!((c.spikes, c.free_space_stops, c.transient_stops), (1, 1, 0));
        // The arm had no true contact to report.
        assert!(a.last_true_contact().is_none());
        let w = a.take_wrenches();
        let peak = w.iter().map(|s| force(s).norm()).fold(0.0, f64::max);
        assert!((peak - 100.0).abs() < 1e-9, "{peak}");
        // The recorded stream gives the same contact.
        let from_stream = unchecked.contact_from_stream(&w, 0.0125).unwrap();
        assert_eq!(from_stream, o.contact);
    }

    #[test]
    fn the_profile_check_throws_a_spike_away_and_the_sweep_goes_on() {
        let f = Faults {
            spike_rate: 5.0,
            ..Faults::none()
        };
        let mut a = arm(quiet(f), 1);
        let o = a.execute(&free()).unwrap();
        assert!(o.contact.is_none(), "{o:?}");
        assert!(!o.blocked);
        // Re-armed, the sweep reached its planned end.
        assert!((o.travelled.end() - free().sweep.end()).norm() < 1e-9);
        // The whole 16 s sweep meets some 80 spikes; each fired a stop and each stop was
        // thrown away.
        let c = a.fault_counts();
        assert!(c.transient_stops > 20, "{c:?}");
        assert!(c.spikes >= c.transient_stops, "{c:?}");
        assert_eq!(c.free_space_stops, c.transient_stops, "{c:?}");
        assert_eq!(c.rejected_contacts, 0);
        // The stream replays to no contact as well.
        let w = a.take_wrenches();
        assert!(w.iter().any(|s| force(s).norm() > 50.0));
        assert_eq!(quiet(f).contact_from_stream(&w, 0.0125).unwrap(), None);
        // The pause cost time: the checked sweep is longer than a clean one.
        let mut clean = arm(quiet(Faults::none()), 1);
        clean.execute(&free()).unwrap();
        assert!(a.last_duration() > clean.last_duration() + 0.01);
        // A real contact passes the check and stops where it did before.
        for speed in [0.02, 0.05] {
            let (checked, _) = run(ArmConfig::default(), 4, &towards_face(speed));
            let mut b = arm(
                ArmConfig {
                    profile_fraction: 0.0,
                    ..ArmConfig::default()
                },
                4,
            );
            assert_eq!(checked, b.execute(&towards_face(speed)).unwrap());
            assert!(checked.contact.is_some());
        }
    }

    #[test]
    fn a_burst_that_crosses_the_threshold_is_transient() {
        // Short bursts loud enough to cross 50 N, about one a second (two in one window
        // would look like a contact): every stop they fire falls back within the window.
        let f = Faults {
            burst_rate: 1.0,
            burst_duration: 3,
            burst_sigma: 60.0,
            ..Faults::none()
        };
        let mut a = arm(quiet(f), 5);
        let o = a.execute(&free()).unwrap();
        let c = a.fault_counts();
        assert!(c.bursts >= 5 && c.transient_stops >= 5, "{c:?}");
        assert!(o.contact.is_none(), "{o:?} {c:?}");
        assert_eq!(c.transient_stops, c.free_space_stops, "{c:?}");
        assert_eq!(c.rejected_contacts, 0);
    }

    #[test]
    fn saturation_clamps_the_stream_at_the_range() {
        let s = towards_face(0.05);
        let (o, w) = run(quiet(Faults::none()), 2, &s);
        assert!(o.contact.is_some());
        let peak = w.iter().map(|s| s.force[0].abs()).fold(0.0, f64::max);
        assert!(peak > 100.0, "{peak}");
        let f = Faults {
            force_range: 80.0,
            torque_range: 12.0,
            ..Faults::none()
        };
        let mut a = arm(quiet(f), 2);
        let o2 = a.execute(&s).unwrap();
        let w2 = a.take_wrenches();
        assert!(o2.contact.is_some());
        assert!(w2
            .iter()
            .all(|s| s.force.iter().all(|x| x.abs() <= 80.0)
                && s.torque.iter().all(|x| x.abs() <= 12.0)));
        let over = w
            .iter()
            .filter(|s| {
                s.force.iter().any(|x| x.abs() > 80.0) || s.torque.iter().any(|x| x.abs() > 12.0)
            })
            .count();
        assert!(over > 0);
        assert_eq!(a.fault_counts().saturated, over);
        // Until the range is reached the streams agree.
        let first = w
            .iter()
            .position(|s| {
                s.force.iter().any(|x| x.abs() > 80.0) || s.torque.iter().any(|x| x.abs() > 12.0)
            })
            .unwrap();
        assert_eq!(w[..first], w2[..first]);
    }

    #[test]
    fn a_late_stop_goes_deeper_by_v_k_dt() {
        let s = towards_face(0.02);
        let (o, _) = run(quiet(Faults::none()), 3, &s);
        for k in [10usize, 30] {
            let f = Faults {
                late_stop_samples: k,
                ..Faults::none()
            };
            let mut a = arm(quiet(f), 3);
            let late = a.execute(&s).unwrap();
            assert_eq!(a.fault_counts().late_stops, 1);
            let deeper = o.travelled.end().x - late.travelled.end().x;
            let expected = 0.02 * k as f64 * 1e-3;
            assert!(
                (deeper - expected).abs() < 0.05 * expected,
                "{k}: {deeper} vs {expected}"
            );
            assert!(late.contact.is_some());
        }
        // With probability 0 no stop is late.
        let f = Faults {
            late_stop_samples: 10,
            late_stop_probability: 0.0,
            ..Faults::none()
        };
        let mut a = arm(quiet(f), 3);
        assert_eq!(a.execute(&s).unwrap(), o);
        assert_eq!(a.fault_counts().late_stops, 0);
    }

    #[test]
    fn drops_and_stale_samples_repeat_values_or_leave_gaps() {
        let s = free();
        let noisy = ArmConfig::default();
        let (_, clean) = run(noisy, 4, &s);
        // With noise on, two equal consecutive samples are a repeat.
        let repeats = |w: &[WS]| w.windows(2).filter(|p| p[0].force == p[1].force).count();
        assert_eq!(repeats(&clean), 0);
        for (f, hold) in [
            (
                Faults {
                    stale_probability: 0.05,
                    ..Faults::none()
                },
                true,
            ),
            (
                Faults {
                    drop_probability: 0.05,
                    ..Faults::none()
                },
                true,
            ),
        ] {
            let mut a = arm(ArmConfig { faults: f, ..noisy }, 4);
            a.execute(&s).unwrap();
            let w = a.take_wrenches();
            let c = a.fault_counts();
            assert!(hold && w.len() == clean.len());
            let n = c.stale + c.drops;
            assert!(n > 100, "{n}");
            // Every lost or stale sample repeats the one before (two in a row are one
            // repeat each, so the windows count them all).
            assert_eq!(repeats(&w), n);
            // The samples' times and tips are those of the clean stream.
            assert!(w
                .iter()
                .zip(&clean)
                .all(|(x, y)| x.t == y.t && x.tip == y.tip));
        }
        let f = Faults {
            drop_probability: 0.05,
            drop_hold: false,
            ..Faults::none()
        };
        let mut a = arm(ArmConfig { faults: f, ..noisy }, 4);
        a.execute(&s).unwrap();
        let w = a.take_wrenches();
        let c = a.fault_counts();
        assert!(c.drops > 100);
        assert_eq!(w.len() + c.drops, clean.len());
        assert_eq!(repeats(&w), 0);
    }

    #[test]
    fn drift_moves_the_bias_during_the_episode() {
        let f = Faults {
            force_drift: 1.0,
            ..Faults::none()
        };
        let mut a = arm(quiet(f), 5);
        a.execute(&free()).unwrap();
        let w = a.take_wrenches();
        let last = w.last().unwrap();
        assert!((force(last).norm() - last.t).abs() < 1e-9, "1 N/s");
        // The second sweep carries on from the first one's drift.
        a.execute(&free()).unwrap();
        let w2 = a.take_wrenches();
        assert!(force(&w2[0]).norm() > force(last).norm());
    }

    #[test]
    fn bursts_add_noise_for_their_duration() {
        let f = Faults {
            burst_rate: 2.0,
            ..Faults::none()
        };
        let mut a = arm(quiet(f), 6);
        a.execute(&free()).unwrap();
        let w = a.take_wrenches();
        let noisy = w.iter().filter(|s| force(s).norm() > 0.0).count();
        let c = a.fault_counts();
        assert!(c.bursts > 5, "{}", c.bursts);
        assert_eq!(noisy, 50 * c.bursts);
        let rms = (w.iter().map(|s| force(s).norm_squared()).sum::<f64>() / noisy as f64).sqrt();
        // σ = 8 N per axis: RMS |F| = 8 √3.
        assert!((rms - 8.0 * 3f64.sqrt()).abs() < 1.0, "{rms}");
    }

    #[test]
    fn the_kinematic_override_replaces_the_arms_error() {
        let s = towards_face(0.02);
        let base = quiet(Faults::none());
        let f = Faults {
            kinematic_sigma: Some(0.003),
            ..Faults::none()
        };
        assert_eq!(quiet(f).effective_kinematic_sigma(), 0.003);
        assert_eq!(base.effective_kinematic_sigma(), 0.0);
        // The real tip's offset along the sweep moves the stop, so the reported contact.
        let (o, _) = run(base, 0, &s);
        let x0 = o.contact.unwrap().point().x;
        let mut dx = Vec::new();
        for seed in 0..20 {
            let (o, _) = run(quiet(f), seed, &s);
            dx.push(o.contact.unwrap().point().x - x0);
        }
        let rms = (dx.iter().map(|d| d * d).sum::<f64>() / dx.len() as f64).sqrt();
        assert!(rms > 0.0015 && rms < 0.005, "{rms}");
    }

    #[test]
    fn harsh_is_reproducible_and_counted_in_the_episode() {
        use crate::{run_episode, Scenario, SensorKind};
        let task = ddafs_core::TaskSpec::paper_rectangle(1000, false).unwrap();
        let mut scene = Scenario::paper(1.0, Pose2::new(0.62, 0.41, 0.7).unwrap()).unwrap();
        let mut sensor = SensorKind::Arm(ArmConfig {
            record_wrenches: false,
            ..ArmConfig::default()
        });
        sensor
            .apply_faults(&["harsh".into(), "spike_rate=0.1".into()])
            .unwrap();
        scene.sensor = sensor;
        let a = run_episode(&task, &scene, 2).unwrap();
        let b = run_episode(&task, &scene, 2).unwrap();
        assert_eq!(a.faults, b.faults);
        assert_eq!(a.estimate_pose, b.estimate_pose);
        let c = a.faults;
        assert!(c.spikes > 0 && c.drops > 0 && c.stale > 0, "{c:?}");
        // Only a spike or a burst crosses 50 N in free space.
        assert!(c.free_space_stops <= c.spikes + c.bursts, "{c:?}");
        let json = serde_json::to_string(&a).unwrap();
        assert!(json.contains("\"faults\":{\"spikes\":"), "{json}");
        // A cell's summary totals its episodes' counts.
        let other = run_episode(&task, &scene, 3).unwrap();
        let cell = crate::campaign::Cell {
            table_m: 1.0,
            particles: 1000,
            mode: "ddafs".into(),
            policy: "open-loop".into(),
            task: task.clone(),
            scenario: scene.clone(),
        };
        let sum = crate::campaign::summarise(&cell, &[a.clone(), other.clone()]).faults;
        let mut expected = a.faults;
        expected += other.faults;
        assert_eq!(sum, expected);
        assert_eq!(sum.drops, a.faults.drops + other.faults.drops);
        // The ideal sensor has no faults to set.
        let mut ideal = SensorKind::Ideal(crate::StopError::default());
        assert!(ideal.apply_faults(&[]).is_ok());
        let e = ideal
            .apply_faults(&["harsh".into()])
            .unwrap_err()
            .to_string();
        assert!(e.contains("faults") && e.contains("arm"), "{e}");
        // A bad fault in the arm's config is refused by the scenario, naming it.
        scene.sensor = SensorKind::Arm(ArmConfig {
            faults: Faults {
                drop_probability: 3.0,
                ..Faults::none()
            },
            ..ArmConfig::default()
        });
        let e = run_episode(&task, &scene, 2).unwrap_err().to_string();
        assert!(e.contains("faults.drop_probability"), "{e}");
    }
}
