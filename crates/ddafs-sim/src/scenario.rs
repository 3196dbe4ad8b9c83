//! A simulation scenario: object, pose, table and sensor.

use ddafs_core::{Bounds, ConvexPolygon, DdafsError, Pose2, Result};

use crate::arm::ArmConfig;
use crate::ideal::StopError;

/// Which sensor model executes the sweeps.
// The arm's config (with its faults) is a few hundred bytes; a scenario is built once per
// episode, so keeping it inline (and `Copy`) costs nothing worth a box.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum SensorKind {
    /// The paper's ideal sensor: Gaussian point and normal noise, stopping at the first
    /// touch with the reported stop off by the [`StopError`] (`ideal`: the arm's stop error,
    /// the default; `ideal-exact`: [`StopError::exact`], the paper's study).
    Ideal(StopError),
    /// The guarded-motion arm with a wrist FT sensor ([`crate::arm`]); the scenario's
    /// `sigma_p`/`sigma_n` are unused, the contact noise is what the sensor produces.
    Arm(ArmConfig),
}

impl SensorKind {
    /// The sensor's name as `FromStr` reads it: `ideal`, `ideal-exact` (or `ideal-custom` for
    /// a stop error that is neither), `arm`.
    pub fn name(&self) -> &'static str {
        match self {
            SensorKind::Ideal(s) if s.is_exact() => "ideal-exact",
            SensorKind::Ideal(s) if *s == StopError::default() => "ideal",
            SensorKind::Ideal(_) => "ideal-custom",
            SensorKind::Arm(_) => "arm",
        }
    }
}

impl std::str::FromStr for SensorKind {
    type Err = DdafsError;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "ideal" => Ok(Self::Ideal(StopError::default())),
            "ideal-exact" => Ok(Self::Ideal(StopError::exact())),
            "arm" => Ok(Self::Arm(ArmConfig::default())),
            other => Err(DdafsError::InvalidArgument {
                name: "sensor",
                reason: format!(
                    "unknown sensor {other:?}; expected \"ideal\", \"ideal-exact\" or \"arm\""
                ),
            }),
        }
    }
}

impl SensorKind {
    /// Applies fault settings to the arm's [`crate::faults::Faults`]
    /// ([`crate::faults::Faults::apply`]: profile names and `key=value`). No settings is a
    /// no-op for any sensor; settings for the ideal sensor are refused.
    pub fn apply_faults(&mut self, settings: &[String]) -> Result<()> {
        match self {
            Self::Arm(cfg) => cfg.faults.apply(settings),
            Self::Ideal(_) if settings.is_empty() => Ok(()),
            Self::Ideal(_) => Err(DdafsError::InvalidArgument {
                name: "faults",
                reason: format!(
                    "faults {settings:?} need the arm sensor; the ideal sensor has none"
                ),
            }),
        }
    }
}

/// Everything the simulator needs besides the task and the seed.
#[derive(Clone, Debug)]
pub struct Scenario {
    /// The object's shape.
    pub shape: ConvexPolygon,
    /// Its true pose.
    pub pose: Pose2,
    /// The table.
    pub table: Bounds,
    /// The sensor model.
    pub sensor: SensorKind,
    /// Contact point noise of the simulated sensor, metres.
    pub sigma_p: f64,
    /// Contact normal noise of the simulated sensor, radians.
    pub sigma_n: f64,
    /// Tip radius, metres (must match the task's).
    pub tip_radius: f64,
    /// Object height, metres (for 3-D sensors and records).
    pub height: f64,
}

impl Scenario {
    /// The paper's simulation scene: a 0.25 × 0.15 m rectangle on a `table_m` square table,
    /// σ_P = 5 mm, σ_n = 6°, a 12.5 mm tip.
    pub fn paper(table_m: f64, pose: Pose2) -> Result<Self> {
        let s = Self {
            shape: ConvexPolygon::rectangle(0.25, 0.15)?,
            pose,
            table: Bounds::new(0.0, 0.0, table_m, table_m)?,
            sensor: SensorKind::Ideal(StopError::default()),
            sigma_p: 0.005,
            sigma_n: 6f64.to_radians(),
            tip_radius: 0.0125,
            height: 0.1,
        };
        s.validate()?;
        Ok(s)
    }

    /// Checks the scenario: positive noise and sizes, and the whole object on the table.
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("sigma_p", self.sigma_p),
            ("sigma_n", self.sigma_n),
            ("tip_radius", self.tip_radius),
            ("height", self.height),
        ] {
            ddafs_core::error::check_positive(name, v)?;
        }
        Pose2::new(self.pose.x, self.pose.y, self.pose.yaw)?;
        match &self.sensor {
            SensorKind::Arm(cfg) => cfg.validate_for(self.tip_radius, self.height)?,
            SensorKind::Ideal(stop) => stop.validate()?,
        }
        for v in self.shape.vertices() {
            let w = self.pose.transform_point(v);
            if !self.table.contains(&w) {
                return Err(DdafsError::InvalidArgument {
                    name: "pose",
                    reason: format!(
                        "the object at ({}, {}, {} rad) is off the table {:?}: vertex ({:.4}, {:.4}) lies outside",
                        self.pose.x,
                        self.pose.y,
                        self.pose.yaw,
                        self.table.to_array(),
                        w.x,
                        w.y
                    ),
                });
            }
        }
        Ok(())
    }
}
