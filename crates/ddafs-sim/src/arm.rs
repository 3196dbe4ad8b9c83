//! A guarded-motion arm with a spherical tip and a wrist force-torque sensor, in 3-D.
//!
//! The paper's robot trials (Section V-F) used a Staubli RX90 with a wrist FT sensor and a
//! spherical tip, making guarded motions that stop at a 50 N threshold. This simulates that
//! robot, stepped at the control rate (1 kHz by default):
//!
//! - **Motion**: the tip centre moves in a straight line at `tip_height` over the table from
//!   the sweep's start towards its end, with a trapezoidal speed profile (the commanded
//!   speed, an acceleration limit). The arm is position-controlled and stiff: contact forces
//!   do not deflect the motion.
//! - **Contact**: the object is the polygon extruded to the scenario's height standing on
//!   the table (a parry3d `Cuboid` for rectangles, a `ConvexPolyhedron` otherwise). A parry
//!   contact query gives the tip–object penetration δ and the normal n; the normal force is
//!   the penalty `k δ + c δ̇` (never pulling), plus Coulomb friction `μ F_n` against the
//!   tangential sliding velocity (regularised below 0.1 mm/s).
//! - **FT sensor**: the wrench at the wrist, `sensor_offset` above the tip centre with its
//!   z axis pointing down the tool, plus Gaussian noise per sample and a bias drawn once per
//!   episode.
//! - **Guarded stop**: when the measured |F| exceeds `threshold`, the arm decelerates at its
//!   acceleration limit; the tip overshoots into the contact by about `v² / 2a`.
//! - **Contact estimate**: [`ddafs_core::sensing::contact_from_wrench`] applied to the mean
//!   of the last `average_samples` measured wrenches up to the one that fired the stop, with
//!   the tip pose the controller believes. The arm's kinematic error (`kinematic_sigma`, a
//!   horizontal offset of the real tip from the reported one, drawn per sweep, standing for
//!   the configuration-dependent absolute accuracy of the arm and tool calibration) is in
//!   the physics but not in what the controller knows.
//!
//! By default (`line_of_action`), the estimate is the friction-aware
//! [`ddafs_core::sensing::contact_from_wrench_on_line`]: a sliding tip's friction tilts
//! the force by up to atan μ, which the frictionless estimate takes for the normal; the
//! line of action still passes through the contact. `line_of_action = false` gives the
//! frictionless [`ddafs_core::sensing::contact_from_wrench`] (the paper's point-and-normal
//! reading of the force) back. On `paper-robot` (open-loop, seeds 1–3) the line of action
//! gives 27, 26, 27 of 27 against 27, 26, 26, and at μ = 0.5 27, 25, 27 against 0, 3, 3.
//!
//! `faults` ([`crate::faults::Faults`], none by default) corrupts the stream the controller
//! receives (spikes, drops, stale samples, drift, saturation, bursts), delays the stop and
//! can raise the kinematic error; [`ArmRobot::fault_counts`] says what fired.
//!
//! The observation's `travelled` ends where the controller believes the tip stopped, after
//! the overshoot. A reading whose force line passes farther than `max_line_distance` from
//! the tip centre (the torque check) is reported as a contact without a normal.
//!
//! **The 6-DOF scene** ([`ArmRobot::spatial`], [`ArmRobot::execute3`]): the same stepping,
//! stop and sensor along any 3-D sweep (no `tip_height`: each sweep has its heights), the
//! penalty contact against the mesh (the tip centre's closest surface point and side, by
//! parry3d's pseudo-normals) and against the table (its top, the support plate: the object
//! frame's z = 0 plane over the table's outline; below it, the table's vertical sides,
//! edges and corners, [`World3`]), both at once in a corner; the kinematic error in all
//! three axes; and the 3-D contact estimate bounded by friction
//! ([`ArmConfig::estimate_contact3`]: `friction_bound`, `friction_cone`). Sweeps, contacts,
//! the true contact and the FT sensor's pose are in the robot frame: the table may stand at
//! a planar pose in it ([`World3::with_table_pose`]); the physics runs in the table's frame
//! and its forces are turned into the robot's before the wrist sensor measures them.

use ddafs_core::geometry::Sweep3;
use ddafs_core::models::Contact3;
use ddafs_core::sensing::{
    contact_from_wrench, contact_from_wrench_in_cone, contact_from_wrench_on_line, FrictionCone,
    SphereTip, Wrench, WrenchContact,
};
use ddafs_core::stop_profile::{StopProfile, StopVerdict};
use ddafs_core::task::GuardedSweep3;
use ddafs_core::{
    ConvexPolygon, DdafsError, GuardedSweep, Observation, Observation3, Point2, Pose2, Result,
    Sweep,
};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use parry3d_f64::query::contact;
use parry3d_f64::shape::{Ball, ConvexPolyhedron, Cuboid, Shape};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::Serialize;

use crate::episode::WrenchSample;
use crate::faults::{FaultCounts, FaultState, Faults};
use crate::ideal3::World3;
use crate::robot::Robot;
use crate::world::World;

/// The arm's parameters. Every field has a documented default ([`ArmConfig::default`]);
/// [`ArmConfig::validate`] names a bad field.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, serde::Deserialize)]
pub struct ArmConfig {
    /// Guarded-stop force threshold on the measured |F|, newtons (paper: 50).
    pub threshold: f64,
    /// Contact stiffness of the penalty model, N/m (default 50 000: 1 mm per 50 N, the
    /// compliance of the sensor, tool and arm in series).
    pub stiffness: f64,
    /// Contact damping, N·s/m (default 100).
    pub damping: f64,
    /// Coulomb friction coefficient μ between tip and object (default 0.1; 0 for none).
    pub friction: f64,
    /// Force noise, standard deviation per axis and sample, newtons (default 1.0).
    pub force_noise: f64,
    /// Torque noise, standard deviation per axis and sample, N·m (default 0.02).
    pub torque_noise: f64,
    /// Force bias: standard deviation per axis of the offset drawn once per episode, N
    /// (default 0.5).
    pub force_bias: f64,
    /// Torque bias: standard deviation per axis of the per-episode offset, N·m (default
    /// 0.01).
    pub torque_bias: f64,
    /// Commanded tip speed, m/s; `None` (default) uses each sweep's own speed from the task.
    pub speed: Option<f64>,
    /// Acceleration limit, m/s², for starting, arriving and the guarded stop (default 1.0).
    pub acceleration: f64,
    /// Control and FT sampling rate, Hz (default 1000).
    pub control_rate: f64,
    /// Distance of the FT sensor's origin above the tip centre, metres (default 0.2).
    pub sensor_offset: f64,
    /// Height of the tip centre over the table, metres (default 0.05); must be below the
    /// object's height.
    pub tip_height: f64,
    /// Kinematic error: standard deviation per horizontal axis of the real tip's offset from
    /// the reported one, drawn per sweep, metres (default 0.001: an industrial arm repeats
    /// to a few hundredths of a millimetre, and the tool and sensor-mount calibration adds
    /// about a millimetre).
    pub kinematic_sigma: f64,
    /// Wrenches averaged for the contact estimate, ending at the one that fired the stop
    /// (default 5, i.e. 5 ms at 1 kHz).
    pub average_samples: usize,
    /// Readings whose force line misses the tip centre by more than this (metres) give a
    /// contact without a normal (default 0.01).
    pub max_line_distance: f64,
    /// Keep the wrench stream in the episode record (default true; campaigns turn it off
    /// to bound memory).
    pub record_wrenches: bool,
    /// Estimate the contact from the force's line of action
    /// ([`ddafs_core::sensing::contact_from_wrench_on_line`], friction-aware; default
    /// true, the recommended model for a sliding tip) instead of the frictionless model
    /// ([`ddafs_core::sensing::contact_from_wrench`], false).
    pub line_of_action: bool,
    /// The stop-profile check ([`ddafs_core::stop_profile::StopProfile`]): a guarded stop
    /// whose force does not keep at least this share of `threshold` over half of the
    /// `profile_samples` readings after the one that fired is a transient (a spike, a
    /// burst); the controller re-arms the guard and carries on with the sweep. Default
    /// 0.5; 0 turns the check off (every crossing is a contact, as in the paper).
    #[serde(default = "default_profile_fraction")]
    pub profile_fraction: f64,
    /// Readings after the firing one that the stop-profile check judges (default 10,
    /// 10 ms at 1 kHz); fewer when the motion ends sooner.
    #[serde(default = "default_profile_samples")]
    pub profile_samples: usize,
    /// The bound on the friction coefficient the 3-D contact estimate assumes
    /// ([`ddafs_core::sensing::contact_from_wrench_in_cone`]): the line-of-action normal is
    /// estimated in the plane of the force and the sliding, within atan of this of the
    /// force. Default 0.5 (steel on aluminium or painted steel; the simulated default μ is
    /// 0.1): a bound below the cell's friction is wrong at every sliding contact, one above
    /// it only loses a little precision (docs/mesh.md measures both); 0 gives the force's
    /// direction. Only the 6-DOF scene's 3-D contacts use it (with `line_of_action` and
    /// `friction_cone`); the planar estimate keeps the line of action's horizontal part,
    /// where its error does not fall.
    #[serde(default = "default_friction_bound")]
    pub friction_bound: f64,
    /// Whether the 6-DOF scene's 3-D contacts use the friction-bounded estimate (default
    /// true) or, false, the raw line of action (or the frictionless estimate without
    /// `line_of_action`), for comparison.
    #[serde(default = "default_true")]
    pub friction_cone: bool,
    /// Sensor and stop-logic faults ([`Faults`]; default [`Faults::none`]). Set by name
    /// with [`Faults::set`] (`--faults KEY=VALUE`), not [`ArmConfig::set`].
    pub faults: Faults,
}

impl Default for ArmConfig {
    fn default() -> Self {
        Self {
            threshold: 50.0,
            stiffness: 50_000.0,
            damping: 100.0,
            friction: 0.1,
            force_noise: 1.0,
            torque_noise: 0.02,
            force_bias: 0.5,
            torque_bias: 0.01,
            speed: None,
            acceleration: 1.0,
            control_rate: 1000.0,
            sensor_offset: 0.2,
            tip_height: 0.05,
            kinematic_sigma: 0.001,
            average_samples: 5,
            max_line_distance: 0.01,
            record_wrenches: true,
            line_of_action: true,
            profile_fraction: default_profile_fraction(),
            profile_samples: default_profile_samples(),
            friction_bound: default_friction_bound(),
            friction_cone: true,
            faults: Faults::none(),
        }
    }
}

fn default_profile_fraction() -> f64 {
    StopProfile::DEFAULT_FRACTION
}

fn default_profile_samples() -> usize {
    StopProfile::DEFAULT_SAMPLES
}

fn default_friction_bound() -> f64 {
    0.5
}

fn default_true() -> bool {
    true
}

fn check_non_negative(name: &'static str, v: f64) -> Result<()> {
    ddafs_core::error::check_finite(name, v)?;
    if v < 0.0 {
        return Err(DdafsError::InvalidArgument {
            name,
            reason: format!("must not be negative, got {v}"),
        });
    }
    Ok(())
}

impl ArmConfig {
    /// Checks every field: positive rates, sizes and threshold, non-negative noise and
    /// friction, at least one averaged sample. Errors name the field (`arm.<field>`).
    pub fn validate(&self) -> Result<()> {
        use ddafs_core::error::check_positive;
        check_positive("arm.threshold", self.threshold)?;
        check_positive("arm.stiffness", self.stiffness)?;
        check_non_negative("arm.damping", self.damping)?;
        check_non_negative("arm.friction", self.friction)?;
        check_non_negative("arm.force_noise", self.force_noise)?;
        check_non_negative("arm.torque_noise", self.torque_noise)?;
        check_non_negative("arm.force_bias", self.force_bias)?;
        check_non_negative("arm.torque_bias", self.torque_bias)?;
        if let Some(v) = self.speed {
            check_positive("arm.speed", v)?;
        }
        check_positive("arm.acceleration", self.acceleration)?;
        check_positive("arm.control_rate", self.control_rate)?;
        check_positive("arm.sensor_offset", self.sensor_offset)?;
        check_positive("arm.tip_height", self.tip_height)?;
        check_non_negative("arm.kinematic_sigma", self.kinematic_sigma)?;
        check_positive("arm.max_line_distance", self.max_line_distance)?;
        check_non_negative("arm.friction_bound", self.friction_bound)?;
        self.stop_profile()?;
        if self.average_samples == 0 {
            return Err(DdafsError::InvalidArgument {
                name: "arm.average_samples",
                reason: "must be at least 1, got 0".into(),
            });
        }
        self.faults.validate()?;
        Ok(())
    }

    /// The stop-profile check the arm applies, `None` when `profile_fraction` is 0. Errors
    /// name `arm.profile_fraction` or `arm.profile_samples`.
    pub fn stop_profile(&self) -> Result<Option<StopProfile>> {
        check_non_negative("arm.profile_fraction", self.profile_fraction)?;
        if self.profile_fraction > 1.0 {
            return Err(DdafsError::InvalidArgument {
                name: "arm.profile_fraction",
                reason: format!("must be in [0, 1], got {}", self.profile_fraction),
            });
        }
        if self.profile_samples == 0 {
            return Err(DdafsError::InvalidArgument {
                name: "arm.profile_samples",
                reason: "must be at least 1, got 0".into(),
            });
        }
        if self.profile_fraction == 0.0 {
            return Ok(None);
        }
        StopProfile::new(self.profile_fraction, self.profile_samples).map(Some)
    }

    /// The kinematic error the arm applies: the faults' override
    /// ([`Faults::kinematic_sigma`]) if set, else `kinematic_sigma`.
    pub fn effective_kinematic_sigma(&self) -> f64 {
        self.faults.kinematic_sigma.unwrap_or(self.kinematic_sigma)
    }

    /// The names [`ArmConfig::set`] takes, one per field.
    pub const FIELDS: [&'static str; 22] = [
        "threshold",
        "stiffness",
        "damping",
        "friction",
        "force_noise",
        "torque_noise",
        "force_bias",
        "torque_bias",
        "speed",
        "acceleration",
        "control_rate",
        "sensor_offset",
        "tip_height",
        "kinematic_sigma",
        "average_samples",
        "max_line_distance",
        "record_wrenches",
        "line_of_action",
        "profile_fraction",
        "profile_samples",
        "friction_bound",
        "friction_cone",
    ];

    /// Sets the field `name` (one of [`ArmConfig::FIELDS`]) from a number (`average_samples`
    /// rounds it, `record_wrenches`, `line_of_action` and `friction_cone` are true when non-zero) and
    /// validates the result. `speed` must be positive (`arm.speed must be positive, got 0`
    /// otherwise, as from Python's `Scenario(speed=0)`); leaving it unset keeps the task's
    /// own speed.
    pub fn set(&mut self, name: &str, value: f64) -> Result<()> {
        let mut c = *self;
        match name {
            "threshold" => c.threshold = value,
            "stiffness" => c.stiffness = value,
            "damping" => c.damping = value,
            "friction" => c.friction = value,
            "force_noise" => c.force_noise = value,
            "torque_noise" => c.torque_noise = value,
            "force_bias" => c.force_bias = value,
            "torque_bias" => c.torque_bias = value,
            "speed" => c.speed = Some(value),
            "acceleration" => c.acceleration = value,
            "control_rate" => c.control_rate = value,
            "sensor_offset" => c.sensor_offset = value,
            "tip_height" => c.tip_height = value,
            "kinematic_sigma" => c.kinematic_sigma = value,
            "average_samples" => {
                if !(value.is_finite() && (1.0..=1e6).contains(&value)) {
                    return Err(DdafsError::InvalidArgument {
                        name: "arm.average_samples",
                        reason: format!("must be a count from 1 to 1e6, got {value}"),
                    });
                }
                c.average_samples = value.round() as usize
            }
            "max_line_distance" => c.max_line_distance = value,
            "record_wrenches" => c.record_wrenches = value != 0.0,
            "line_of_action" => c.line_of_action = value != 0.0,
            "profile_fraction" => c.profile_fraction = value,
            "friction_bound" => c.friction_bound = value,
            "friction_cone" => c.friction_cone = value != 0.0,
            "profile_samples" => {
                if !(value.is_finite() && (1.0..=1e6).contains(&value)) {
                    return Err(DdafsError::InvalidArgument {
                        name: "arm.profile_samples",
                        reason: format!("must be a count from 1 to 1e6, got {value}"),
                    });
                }
                c.profile_samples = value.round() as usize
            }
            other => {
                return Err(DdafsError::InvalidArgument {
                    name: "arm",
                    reason: format!(
                        "unknown arm parameter {other:?}; expected one of {}",
                        Self::FIELDS.join(", ")
                    ),
                })
            }
        }
        c.validate()?;
        *self = c;
        Ok(())
    }

    /// Applies `key=value` settings (as on the command line) with [`ArmConfig::set`].
    pub fn apply(&mut self, settings: &[String]) -> Result<()> {
        for kv in settings {
            let (k, v) = kv
                .split_once('=')
                .ok_or_else(|| DdafsError::InvalidArgument {
                    name: "arm",
                    reason: format!("expected key=value, got {kv:?}"),
                })?;
            let v: f64 = v.trim().parse().map_err(|_| DdafsError::InvalidArgument {
                name: "arm",
                reason: format!("{k}: {v:?} is not a number"),
            })?;
            self.set(k.trim(), v)?;
        }
        Ok(())
    }

    /// Checks the config against a scene: the tip centre must be above the tip's radius
    /// (off the table) and below the object's top.
    pub fn validate_for(&self, tip_radius: f64, height: f64) -> Result<()> {
        self.validate()?;
        if self.tip_height < tip_radius || self.tip_height >= height {
            return Err(DdafsError::InvalidArgument {
                name: "arm.tip_height",
                reason: format!(
                    "the tip centre at {} m must be at least the tip radius {tip_radius} m over the table and below the object's height {height} m",
                    self.tip_height
                ),
            });
        }
        Ok(())
    }
}

/// The object as a parry3d shape standing on the table.
enum Prism {
    Cuboid(Cuboid, Isometry3<f64>),
    Poly(ConvexPolyhedron),
}

impl Prism {
    fn new(shape: &ConvexPolygon, height: f64) -> Result<Self> {
        let v = shape.vertices();
        if v.len() == 4 {
            let e0 = v[1] - v[0];
            let e1 = v[2] - v[1];
            let e2 = v[3] - v[2];
            let right = e0.dot(&e1).abs() <= 1e-9 * e0.norm() * e1.norm()
                && (e0 + e2).norm() <= 1e-9 * e0.norm();
            if right {
                let c = Point2::from((v[0].coords + v[2].coords) * 0.5);
                let yaw = e0.y.atan2(e0.x);
                let half = Vector3::new(0.5 * e0.norm(), 0.5 * e1.norm(), 0.5 * height);
                let local = Isometry3::from_parts(
                    Translation3::new(c.x, c.y, 0.5 * height),
                    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
                );
                return Ok(Prism::Cuboid(Cuboid::new(half), local));
            }
        }
        let pts: Vec<Point3<f64>> = v
            .iter()
            .flat_map(|p| [Point3::new(p.x, p.y, 0.0), Point3::new(p.x, p.y, height)])
            .collect();
        ConvexPolyhedron::from_convex_hull(&pts)
            .map(Prism::Poly)
            .ok_or_else(|| DdafsError::DegeneratePolygon {
                reason: "its prism has no convex hull".into(),
            })
    }

    fn shape_and_local(&self) -> (&dyn Shape, Isometry3<f64>) {
        match self {
            Prism::Cuboid(c, l) => (c, *l),
            Prism::Poly(p) => (p, Isometry3::identity()),
        }
    }
}

/// What the contact physics gives at one tip position.
#[derive(Clone, Copy, Debug)]
struct Touch {
    /// Force on the tip (the planar scene's table frame; the 6-DOF scene's robot frame
    /// once [`ArmRobot::touch`] returns it).
    force: Vector3<f64>,
    /// Where it acts, in the same frame.
    point: Point3<f64>,
    /// A second contact's force and point at the same time (the tip in a corner between
    /// the mesh and its plate), if any.
    second: Option<(Vector3<f64>, Point3<f64>)>,
    /// The object's witness point and outward normal (ground truth; the larger force's,
    /// when there are two).
    witness: Point3<f64>,
    normal: Vector3<f64>,
}

/// One surface the tip presses into: (force, point of action, witness point, outward
/// normal), in the frame of the computation (the table's).
type Part = (Vector3<f64>, Point3<f64>, Point3<f64>, Vector3<f64>);

/// A guarded stop that fired: the window's mean wrench, the firing wrench and the reported
/// tip centre there.
type Fired = (Wrench, Wrench, Point3<f64>);

/// What the arm pushes against.
// A world is a few hundred bytes and one is built per episode.
#[allow(clippy::large_enum_variant)]
enum Body {
    /// The planar scene: the polygon extruded to its height, standing on the table.
    Prism {
        prism: Prism,
        object: Isometry3<f64>,
        centre: Point2,
        radius_max: f64,
    },
    /// The 6-DOF scene: a mesh resting on its support plate, raised and tilted with it
    /// over the table's outline ([`World3`]).
    Mesh {
        world: World3,
        object: Isometry3<f64>,
        inverse: Isometry3<f64>,
        reach: f64,
    },
}

/// The simulated arm: a [`Robot`] whose sweeps are stepped at the control rate with a
/// penalty contact and a noisy wrist FT sensor.
pub struct ArmRobot {
    config: ArmConfig,
    body: Body,
    force_bias: Vector3<f64>,
    torque_bias: Vector3<f64>,
    rng: ChaCha8Rng,
    last: f64,
    elapsed: f64,
    sweeps: usize,
    wrenches: Vec<WrenchSample>,
    last_truth: Option<(Point3<f64>, Vector3<f64>)>,
    faults: FaultState,
}

fn gauss3(rng: &mut ChaCha8Rng, sigma: f64) -> Vector3<f64> {
    let x: f64 = StandardNormal.sample(rng);
    let y: f64 = StandardNormal.sample(rng);
    let z: f64 = StandardNormal.sample(rng);
    Vector3::new(x, y, z) * sigma
}

impl ArmRobot {
    /// An arm acting in `world` on an object of `height`, with `config`; its sensor bias is
    /// drawn from `rng` now, its noise as it runs. Errors on a bad config.
    pub fn new(
        world: &World,
        height: f64,
        tip_radius: f64,
        config: ArmConfig,
        rng: ChaCha8Rng,
    ) -> Result<Self> {
        config.validate_for(tip_radius, height)?;
        // The faults' streams split off the arm's before it draws anything; the arm's own
        // draws are the same with or without faults.
        let faults = FaultState::new(config.faults, &rng);
        let prism = Prism::new(world.shape(), height)?;
        let pose = world.pose();
        let radius_max = world
            .shape()
            .vertices()
            .iter()
            .map(|v| v.coords.norm())
            .fold(0.0, f64::max);
        let object = Isometry3::from_parts(
            Translation3::new(pose.x, pose.y, 0.0),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), pose.yaw),
        );
        let body = Body::Prism {
            prism,
            object,
            centre: pose.position(),
            radius_max,
        };
        Ok(Self::with_body(config, body, faults, rng))
    }

    /// An arm acting on the mesh of `world` resting on its plate (the 6-DOF scene), with a
    /// tip of `tip_radius` and `config` (whose `tip_height` is unused: every 3-D sweep
    /// carries its own heights); its sensor bias is drawn from `rng` now, its noise as it
    /// runs. The contact physics is the planar arm's, against the mesh (the closest
    /// surface point and the side it lies on, by parry3d's pseudo-normals) and against the
    /// table (the plate, a plane over the table's outline, and under it the table's sides,
    /// edges and corners); a tip in a corner touches both at once. The kinematic error is
    /// drawn per sweep in all three axes, in the robot frame. Errors on a bad config.
    pub fn spatial(
        world: &World3,
        tip_radius: f64,
        config: ArmConfig,
        rng: ChaCha8Rng,
    ) -> Result<Self> {
        config.validate()?;
        ddafs_core::error::check_positive("tip_radius", tip_radius)?;
        let faults = FaultState::new(config.faults, &rng);
        let object = world.pose().to_isometry();
        let body = Body::Mesh {
            world: world.clone(),
            object,
            inverse: object.inverse(),
            reach: world.mesh().bounding_radius(),
        };
        Ok(Self::with_body(config, body, faults, rng))
    }

    fn with_body(config: ArmConfig, body: Body, faults: FaultState, mut rng: ChaCha8Rng) -> Self {
        let force_bias = gauss3(&mut rng, config.force_bias);
        let torque_bias = gauss3(&mut rng, config.torque_bias);
        Self {
            config,
            body,
            // The tool points down: sensor x along robot x, sensor z along robot −z.
            force_bias,
            torque_bias,
            rng,
            last: 0.0,
            elapsed: 0.0,
            sweeps: 0,
            wrenches: Vec::new(),
            last_truth: None,
            faults,
        }
    }

    /// What the faults did so far in this arm's episode ([`Faults`]; all zero without).
    pub fn fault_counts(&self) -> FaultCounts {
        self.faults.counts()
    }

    /// The configuration.
    pub fn config(&self) -> &ArmConfig {
        &self.config
    }

    /// The true contact (object or table witness point and outward normal, robot frame; the
    /// table frame of a planar scene, whose table is the robot's frame) at the
    /// moment the last sweep's guarded stop fired, if it did: ground truth for measuring
    /// the sensing error.
    pub fn last_true_contact(&self) -> Option<(Point3<f64>, Vector3<f64>)> {
        self.last_truth
    }

    /// Executes the guarded 3-D sweep `action` (robot frame) against the mesh and the table
    /// (an arm built with [`ArmRobot::spatial`]): the tip moves in a straight line from the
    /// sweep's start towards its end, stepped at the control rate as a planar sweep is,
    /// and the contact estimate is the wrench's in 3-D (robot frame). A start already in contact is
    /// blocked. Errors for a planar arm, a bad speed, or an unusable reading.
    pub fn execute3(&mut self, action: &GuardedSweep3) -> Result<Observation3> {
        if !matches!(self.body, Body::Mesh { .. }) {
            return Err(DdafsError::InvalidArgument {
                name: "action",
                reason: "a 3-D sweep needs the arm of a 6-DOF scene (ArmRobot::spatial); this arm acts on a planar prism".into(),
            });
        }
        let planned = action.sweep;
        let vmax = match self.config.speed {
            Some(v) => v,
            None => ddafs_core::error::check_positive("action.speed", action.speed)?,
        };
        let index = self.sweeps;
        self.sweeps += 1;
        self.last = 0.0;
        self.last_truth = None;
        let r = planned.radius();
        let kin = gauss3(&mut self.rng, self.config.effective_kinematic_sigma());
        let start = planned.start();
        let len = planned.length();
        let u = if len > 0.0 {
            planned.direction()
        } else {
            Vector3::zeros()
        };
        if self.touch(&(start + kin), &Vector3::zeros(), r).is_some() {
            return Ok(Observation3 {
                travelled: planned,
                contact: None,
                blocked: true,
            });
        }
        let (s, fired) = self.guarded(index, start, u, len, r, vmax, kin)?;
        let travelled = Sweep3::new(start, start + u * s, r)?;
        let Some((mean, firing, at)) = fired else {
            return Ok(Observation3::free(travelled));
        };
        let contact = self.config.estimate_contact3(&mean, &firing, &at, r, &u)?;
        Ok(Observation3 {
            travelled,
            contact: Some(contact),
            blocked: false,
        })
    }

    /// The contact physics for a tip centred at `c` moving at `vel`: the planar scene's
    /// table frame, the 6-DOF scene's robot frame (the result too).
    fn touch(&self, c: &Point3<f64>, vel: &Vector3<f64>, radius: f64) -> Option<Touch> {
        match &self.body {
            Body::Prism {
                prism,
                object,
                centre,
                radius_max,
            } => {
                let dx = c.x - centre.x;
                let dy = c.y - centre.y;
                let reach = radius_max + radius + 1e-3;
                if dx * dx + dy * dy > reach * reach {
                    return None;
                }
                let (shape, local) = prism.shape_and_local();
                let ball = Ball::new(radius);
                let tip = Isometry3::translation(c.x, c.y, c.z);
                let hit = contact(&tip, &ball, &(object * local), shape, 0.0)
                    .ok()
                    .flatten()?;
                if hit.dist >= 0.0 {
                    return None;
                }
                let n = hit.normal2.into_inner();
                let (force, point) = self.penalty(-hit.dist, &n, vel, c, radius);
                Some(Touch {
                    force,
                    point,
                    second: None,
                    witness: hit.point2,
                    normal: n,
                })
            }
            Body::Mesh { world, .. } => match world.placement() {
                None => self.touch_table_frame(c, vel, radius),
                Some(p) => {
                    // The physics in the table frame, the result back in the robot frame
                    // (the FT sensor is on the robot's wrist).
                    let ct = p.inverse_transform_point(c);
                    let vt = p.inverse_transform_vector(vel);
                    self.touch_table_frame(&ct, &vt, radius).map(|t| Touch {
                        force: p * t.force,
                        point: p * t.point,
                        second: t.second.map(|(f, q)| (p * f, p * q)),
                        witness: p * t.witness,
                        normal: p * t.normal,
                    })
                }
            },
        }
    }

    /// The 6-DOF scene's contact physics for a tip centred at `c` moving at `vel`, both in
    /// the table frame (the result too).
    fn touch_table_frame(&self, c: &Point3<f64>, vel: &Vector3<f64>, radius: f64) -> Option<Touch> {
        let Body::Mesh {
            world,
            object,
            inverse,
            reach,
        } = &self.body
        else {
            return None;
        };
        // (force, point, witness, normal) of the mesh and of the table (its plate, or a
        // side, edge or corner), if the tip presses into them (no allocation: this runs at
        // the control rate).
        let (mut on_mesh, mut on_plate): (Option<Part>, Option<Part>) = (None, None);
        let origin = Point3::from(object.translation.vector);
        if (c - origin).norm() <= reach + radius + 1e-3 {
            let local = inverse * c;
            let sp = world.mesh().project(&local);
            let d = sp.signed_distance;
            if d < radius {
                let away = local - sp.point;
                let n_local = if away.norm() > 1e-12 {
                    // Outward: from the surface towards a centre outside, away
                    // from one inside.
                    away.normalize() * d.signum()
                } else {
                    match sp.feature {
                        ddafs_core::geometry::MeshFeature::Face(t) => {
                            world.mesh().face_normal(t).unwrap_or(Vector3::z())
                        }
                        _ => Vector3::z(),
                    }
                };
                let n = object.rotation * n_local;
                let (f, p) = self.penalty(radius - d, &n, vel, c, radius);
                on_mesh = Some((f, p, object * sp.point, n));
            }
        }
        // The table: its plate over the outline (the tip's centre over it, or above the
        // plate's level with its foot over it), else its sides, edges and corners.
        let pn = world.plate_normal_table();
        let height = (c - origin).dot(&pn);
        if height < radius {
            let foot = c - pn * height;
            let table = world.table();
            if table.contains(&Point2::new(c.x, c.y))
                || (height >= 0.0 && table.contains(&Point2::new(foot.x, foot.y)))
            {
                let (f, p) = self.penalty(radius - height, &pn, vel, c, radius);
                on_plate = Some((f, p, foot, pn));
            } else if let Some((depth, n, witness)) = world.side_contact(c, radius) {
                let (f, p) = self.penalty(depth, &n, vel, c, radius);
                on_plate = Some((f, p, witness, n));
            }
        }
        // The larger force first (the mesh's on a tie).
        let (first, second) = match (on_mesh, on_plate) {
            (Some(m), Some(p)) if p.0.norm() > m.0.norm() => (p, Some(m)),
            (Some(m), p) => (m, p),
            (None, p) => (p?, None),
        };
        Some(Touch {
            force: first.0,
            point: first.1,
            second: second.map(|q| (q.0, q.1)),
            witness: first.2,
            normal: first.3,
        })
    }

    /// The penalty force on a tip centred at `c` moving at `vel`, pressed `depth` into a
    /// surface of outward normal `n`: `k δ + c δ̇` along the normal (never pulling) and
    /// Coulomb friction against the sliding velocity; `(force, point of action)`.
    fn penalty(
        &self,
        depth: f64,
        n: &Vector3<f64>,
        vel: &Vector3<f64>,
        c: &Point3<f64>,
        radius: f64,
    ) -> (Vector3<f64>, Point3<f64>) {
        let rate = -vel.dot(n);
        let fn_ = (self.config.stiffness * depth + self.config.damping * rate).max(0.0);
        let vt = vel - n * vel.dot(n);
        let eps = 1e-4;
        let ft = -vt * (self.config.friction * fn_ / (vt.norm_squared() + eps * eps).sqrt());
        (n * fn_ + ft, c - n * radius)
    }

    /// Steps one guarded motion at the control rate: the reported tip from `start` along
    /// the unit `u` for at most `len` at up to `vmax`, the real one off by `kin`; returns
    /// the distance travelled when the arm came to rest and, if the guard fired (and the
    /// stop-profile check kept it), the window's mean wrench, the firing wrench and the
    /// reported tip centre there. Records the wrenches and the duration.
    #[allow(clippy::too_many_arguments)]
    fn guarded(
        &mut self,
        index: usize,
        start: Point3<f64>,
        u: Vector3<f64>,
        len: f64,
        r: f64,
        vmax: f64,
        kin: Vector3<f64>,
    ) -> Result<(f64, Option<Fired>)> {
        let a = self.config.acceleration;
        let dt = 1.0 / self.config.control_rate;
        let window = self.config.average_samples;
        let mut recent: Vec<Wrench> = Vec::with_capacity(window);
        let mut s = 0.0_f64;
        let mut v = 0.0_f64;
        let mut steps = 0usize;
        let mut fired: Option<(Wrench, Wrench, Point3<f64>)> = None;
        let faulty = self.config.faults.any();
        self.faults.start_sweep();
        // A threshold crossing the stop acts on later (a late stop): the cycles left and
        // the sample that crossed.
        let mut pending: Option<(usize, Wrench)> = None;
        // The stop-profile check: the forces received after the firing sample, until it
        // judges (once per stop).
        let profile = self.config.stop_profile()?;
        let mut after: Vec<Vector3<f64>> = Vec::new();
        let mut judged = false;
        let mut fired_step = 0usize;
        // A generous cap against a profile that never arrives (it always does).
        let cap = ((len / vmax + 4.0 * vmax / a + 1.0) * self.config.control_rate * 4.0) as usize
            + 10_000;
        while steps < cap {
            let remaining = len - s;
            let acc = if fired.is_some() || v * v / (2.0 * a) >= remaining {
                -a
            } else if v < vmax {
                a
            } else {
                0.0
            };
            let vn = (v + acc * dt).clamp(0.0, vmax);
            s += 0.5 * (v + vn) * dt;
            v = vn;
            steps += 1;
            let arrived = fired.is_none() && (s >= len || (v == 0.0 && remaining <= 1e-9));
            if arrived {
                s = len;
                v = 0.0;
            }
            let reported = start + u * s;
            let true_c = reported + kin;
            let vel = u * v;
            let touch = self.touch(&true_c, &vel, r);
            let t_now = self.elapsed + steps as f64 * dt;
            let measured = self.measure(touch.as_ref(), &true_c);
            // What the controller receives: the faults act on the stream (a skipped
            // cycle gives nothing to record or check).
            let received = if faulty {
                self.faults.deliver(measured, t_now, dt)
            } else {
                Some(measured)
            };
            if let Some(w) = received {
                if fired.is_some() && profile.is_some() && !judged {
                    after.push(w.force);
                }
                if self.config.record_wrenches {
                    self.wrenches.push(WrenchSample {
                        t: t_now,
                        sweep: index,
                        force: [w.force.x, w.force.y, w.force.z],
                        torque: [w.torque.x, w.torque.y, w.torque.z],
                        tip: [reported.x, reported.y, reported.z],
                    });
                }
                if recent.len() == window {
                    recent.remove(0);
                }
                recent.push(w);
                if fired.is_none() && pending.is_none() && w.force.norm() > self.config.threshold {
                    let delay = if faulty { self.faults.stop_delay() } else { 0 };
                    pending = Some((delay, w));
                }
            }
            if fired.is_none() {
                if let Some((left, crossing)) = pending {
                    // The stop acts once the delay has run out, or when the motion ends.
                    if left == 0 || arrived {
                        let mean = Wrench::mean(&recent).unwrap_or(crossing);
                        fired = Some((mean, crossing, reported));
                        fired_step = steps;
                        self.last_truth = touch.map(|t| (t.witness, t.normal));
                        if touch.is_none() {
                            self.faults.free_space_stop();
                        }
                    } else {
                        pending = Some((left - 1, crossing));
                    }
                }
            }
            // The check judges a full window; an arm that stopped sooner holds still and
            // reads on (at most 4 windows of cycles, in case the samples stop coming).
            if let (Some(check), true) = (profile.as_ref(), fired.is_some() && !judged) {
                let gave_up = v <= 0.0 && steps - fired_step >= 4 * check.samples();
                if check.is_ready(&after) || gave_up {
                    if check.judge(self.config.threshold, &after)? == StopVerdict::Transient {
                        // Not a contact: re-arm the guard and carry on with the sweep.
                        self.faults.transient_stop(self.last_truth.is_some());
                        fired = None;
                        pending = None;
                        self.last_truth = None;
                        after.clear();
                    } else {
                        judged = true;
                    }
                }
            }
            let settled = judged || profile.is_none();
            if (arrived && fired.is_none()) || (fired.is_some() && v <= 0.0 && settled) {
                break;
            }
        }
        let duration = steps as f64 * dt;
        self.last = duration;
        self.elapsed += duration;
        Ok((s, fired))
    }

    fn sensor_pose(&self, reported: &Point3<f64>) -> Isometry3<f64> {
        self.config.sensor_pose(reported)
    }

    fn measure(&mut self, touch: Option<&Touch>, true_c: &Point3<f64>) -> Wrench {
        let pose = self.sensor_pose(true_c);
        let clean = match touch {
            Some(t) => {
                let w = ddafs_core::sensing::wrench_from_point_force(&t.force, &t.point, &pose);
                match t.second {
                    Some((f, p)) => {
                        let w2 = ddafs_core::sensing::wrench_from_point_force(&f, &p, &pose);
                        Wrench::new(w.force + w2.force, w.torque + w2.torque)
                    }
                    None => w,
                }
            }
            None => Wrench::new(Vector3::zeros(), Vector3::zeros()),
        };
        let nf = gauss3(&mut self.rng, self.config.force_noise);
        let nt = gauss3(&mut self.rng, self.config.torque_noise);
        Wrench::new(
            clean.force + self.force_bias + nf,
            clean.torque + self.torque_bias + nt,
        )
    }
}

impl Robot for ArmRobot {
    fn execute(&mut self, action: &GuardedSweep) -> Result<Observation> {
        let planned = action.sweep;
        let index = self.sweeps;
        self.sweeps += 1;
        self.last = 0.0;
        self.last_truth = None;
        let r = planned.radius();
        let z = self.config.tip_height;
        let vmax = match self.config.speed {
            Some(v) => v,
            None => ddafs_core::error::check_positive("action.speed", action.speed)?,
        };
        let kin_sigma = self.config.effective_kinematic_sigma();
        let kin = if kin_sigma > 0.0 {
            let x: f64 = StandardNormal.sample(&mut self.rng);
            let y: f64 = StandardNormal.sample(&mut self.rng);
            Vector3::new(x, y, 0.0) * kin_sigma
        } else {
            Vector3::zeros()
        };
        let s0 = planned.start();
        let len = planned.length();
        let u = if len > 0.0 {
            let d = planned.direction();
            Vector3::new(d.x, d.y, 0.0)
        } else {
            Vector3::zeros()
        };
        let start = Point3::new(s0.x, s0.y, z);
        if self.touch(&(start + kin), &Vector3::zeros(), r).is_some() {
            return Ok(Observation {
                travelled: Sweep::disc(s0, r)?,
                contact: None,
                blocked: true,
            });
        }
        let (s, fired) = self.guarded(index, start, u, len, r, vmax, kin)?;
        let stop = Point2::new(s0.x + u.x * s, s0.y + u.y * s);
        let travelled = planned.with_end(stop)?;
        let Some((mean, firing, at)) = fired else {
            return Ok(Observation::free(travelled));
        };
        let contact = self.config.estimate_contact(&mean, &firing, &at, r)?;
        Ok(Observation::contact(travelled, contact))
    }

    fn last_duration(&self) -> f64 {
        self.last
    }

    fn take_wrenches(&mut self) -> Vec<WrenchSample> {
        std::mem::take(&mut self.wrenches)
    }

    fn fault_counts(&self) -> FaultCounts {
        ArmRobot::fault_counts(self)
    }
}

impl ArmConfig {
    /// The FT sensor's pose in the robot frame (the table frame of a planar scene) when
    /// the controller reports the tip centre at `reported`: `sensor_offset` up the tool,
    /// sensor x along robot x and sensor z along robot −z (the tool points down; the
    /// sensor is on the robot's wrist, whatever the table's pose).
    pub fn sensor_pose(&self, reported: &Point3<f64>) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(reported.x, reported.y, reported.z + self.sensor_offset),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
        )
    }

    /// The contact the arm reports when the guarded stop fires: `sensing` on `mean` (the
    /// mean of the last `average_samples` wrenches up to the firing one), or on the firing
    /// wrench itself if the mean is too weak, with the sensor at the reported tip `at`; the
    /// normal is dropped when the force's line misses the tip centre by more than
    /// `max_line_distance` (an implausible reading).
    pub fn estimate_contact(
        &self,
        mean: &Wrench,
        firing: &Wrench,
        at: &Point3<f64>,
        radius: f64,
    ) -> Result<ddafs_core::Contact> {
        let (est, plausible) = self.estimate_wrench_contact(mean, firing, at, radius)?;
        if plausible {
            Ok(est.contact)
        } else {
            ddafs_core::Contact::new(est.contact.point(), None)
        }
    }

    /// As [`estimate_contact`](Self::estimate_contact), in 3-D: the contact point and the
    /// full normal (robot frame) for the 6-DOF estimators, for a tip moving along `travel`,
    /// without a normal for an implausible reading. With `line_of_action` and
    /// `friction_cone`, the normal is the friction-bounded one ([`ddafs_core::sensing::contact_from_wrench_in_cone`] with
    /// `friction_bound`): the raw line of action tilts by up to 20° along the tool in 3-D.
    pub fn estimate_contact3(
        &self,
        mean: &Wrench,
        firing: &Wrench,
        at: &Point3<f64>,
        radius: f64,
        travel: &Vector3<f64>,
    ) -> Result<Contact3> {
        if !(self.line_of_action && self.friction_cone) {
            let (est, plausible) = self.estimate_wrench_contact(mean, firing, at, radius)?;
            return Contact3::new(est.point, plausible.then_some(est.normal));
        }
        let tip = SphereTip::new(Point3::new(0.0, 0.0, self.sensor_offset), radius)?;
        let pose = self.sensor_pose(at);
        let min_force = 0.1 * self.threshold;
        // The reading's error: the noise averaged over the window, and the bias.
        let n = self.average_samples as f64;
        let cone = FrictionCone {
            bound: self.friction_bound,
            force_sigma: (self.force_noise.powi(2) / n + self.force_bias.powi(2)).sqrt(),
            torque_sigma: (self.torque_noise.powi(2) / n + self.torque_bias.powi(2)).sqrt(),
        };
        let est = match contact_from_wrench_in_cone(mean, &tip, &pose, min_force, travel, &cone) {
            Ok(c) => c,
            Err(_) => contact_from_wrench_in_cone(firing, &tip, &pose, min_force, travel, &cone)?,
        };
        let plausible = est.line_distance <= self.max_line_distance;
        Contact3::new(est.point, plausible.then_some(est.normal))
    }

    /// The wrench reading's contact and whether it is plausible (its force line within
    /// `max_line_distance` of the tip centre).
    fn estimate_wrench_contact(
        &self,
        mean: &Wrench,
        firing: &Wrench,
        at: &Point3<f64>,
        radius: f64,
    ) -> Result<(WrenchContact, bool)> {
        let tip = SphereTip::new(Point3::new(0.0, 0.0, self.sensor_offset), radius)?;
        let pose = self.sensor_pose(at);
        let min_force = 0.1 * self.threshold;
        let estimate = if self.line_of_action {
            contact_from_wrench_on_line
        } else {
            contact_from_wrench
        };
        let est = match estimate(mean, &tip, &pose, min_force) {
            Ok(c) => c,
            // The window's mean was weaker than the sample that fired: use that sample.
            Err(_) => estimate(firing, &tip, &pose, min_force)?,
        };
        let plausible = est.plausible(self.max_line_distance);
        Ok((est, plausible))
    }

    /// The contact a recorded FT stream of one sweep implies, as the arm computed it live:
    /// the first sample whose |F| exceeds `threshold` fires the stop, and
    /// [`estimate_contact`](Self::estimate_contact) runs on the window ending there, with the
    /// sample's reported tip, unless the stop-profile check ([`Self::stop_profile`]) finds
    /// the crossing transient over the samples after it (then the scan goes on, as the arm
    /// re-armed its guard). `None` if no crossing stands (a free sweep). The live arm judges
    /// the readings after the stop acted (late by the fault's delay, if any) and no later
    /// than the end of its deceleration; the stream judges those after the crossing.
    /// This is how a log of raw wrenches and tip poses from a robot becomes contacts.
    pub fn contact_from_stream(
        &self,
        samples: &[WrenchSample],
        radius: f64,
    ) -> Result<Option<ddafs_core::Contact>> {
        let window = self.average_samples.max(1);
        let profile = self.stop_profile()?;
        let mut recent: Vec<Wrench> = Vec::with_capacity(window);
        for (i, s) in samples.iter().enumerate() {
            let w = Wrench::new(
                Vector3::new(s.force[0], s.force[1], s.force[2]),
                Vector3::new(s.torque[0], s.torque[1], s.torque[2]),
            );
            if recent.len() == window {
                recent.remove(0);
            }
            recent.push(w);
            if w.force.norm() > self.threshold {
                if let Some(check) = profile {
                    let after: Vec<Vector3<f64>> = samples[i + 1..]
                        .iter()
                        .take(check.samples())
                        .map(|a| Vector3::new(a.force[0], a.force[1], a.force[2]))
                        .collect();
                    if check.judge(self.threshold, &after)? == StopVerdict::Transient {
                        continue;
                    }
                }
                let mean = Wrench::mean(&recent).unwrap_or(w);
                let at = Point3::new(s.tip[0], s.tip[1], s.tip[2]);
                return self.estimate_contact(&mean, &w, &at, radius).map(Some);
            }
        }
        Ok(None)
    }
}

/// Point and normal error statistics of the arm's contact estimates.
#[derive(Clone, Copy, Debug, Serialize, PartialEq)]
pub struct SensingErrors {
    /// Contacts measured.
    pub contacts: usize,
    /// RMS of the planar point error per axis, metres (compare σ_P).
    pub point_rms_per_axis: f64,
    /// Mean signed distance of the reported point outside the true face, metres
    /// (negative: inside the object, from the penetration at the stop).
    pub point_normal_mean: f64,
    /// Standard deviation of that distance, metres.
    pub point_normal_std: f64,
    /// RMS of the planar normal's angle error, radians (compare σ_n).
    pub normal_rms: f64,
    /// 90th percentile of the absolute normal angle error, radians.
    pub normal_p90: f64,
    /// Contacts whose true contact was on a vertical edge (a polygon vertex).
    pub edge_contacts: usize,
    /// RMS normal error of the edge contacts, radians (0 if none).
    pub edge_normal_rms: f64,
    /// RMS normal error of the face contacts, radians.
    pub face_normal_rms: f64,
    /// For the edge contacts, RMS angle between the measured normal and the nearest face's
    /// normal, radians: the deviation the paper's Eq. 15 (face normals only) sees, which is
    /// there however good the sensor (the ambiguous normals at corners).
    pub edge_face_deviation_rms: f64,
    /// Mean distance the tip travelled past its first touch of a face (the penetration at
    /// the threshold plus the stopping overshoot), metres; face contacts only.
    pub mean_stop_depth: f64,
}

/// Measures the arm's contact estimates against the truth on `contacts` random sweeps at
/// the faces of `shape` (standing `height` tall): a random face, a point uniform along it
/// (so some sweeps meet an edge first), and an approach at up to ±60° from the face's
/// inward normal, each in a fresh arm from `seed`. The command `ddafs sensing-stats`
/// prints these figures.
pub fn sensing_errors(
    config: &ArmConfig,
    shape: &ConvexPolygon,
    height: f64,
    tip_radius: f64,
    contacts: usize,
    seed: u64,
) -> Result<SensingErrors> {
    use rand::SeedableRng;
    let table = ddafs_core::Bounds::new(-1.0, -1.0, 1.0, 1.0)?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut d_axis = Vec::new();
    let mut d_norm = Vec::new();
    let mut ang = Vec::new();
    let mut edge = Vec::new();
    let mut face = Vec::new();
    let mut edge_dev = Vec::new();
    let mut depth = Vec::new();
    let mut attempts = 0;
    while ang.len() < contacts && attempts < 10 * contacts + 10 {
        attempts += 1;
        let yaw = rng.random::<f64>() * std::f64::consts::TAU;
        let world = World::new(table, shape.clone(), Pose2::new(0.0, 0.0, yaw)?)?;
        let mut arm = ArmRobot::new(
            &world,
            height,
            tip_radius,
            *config,
            ChaCha8Rng::seed_from_u64(rng.random()),
        )?;
        let faces = shape.vertices().len();
        let f = rng.random_range(0..faces);
        let v0 = world.pose().transform_point(&shape.vertices()[f]);
        let v1 = world
            .pose()
            .transform_point(&shape.vertices()[(f + 1) % faces]);
        let along = v1 - v0;
        let out = nalgebra::Vector2::new(along.y, -along.x).normalize();
        let q = v0 + along * rng.random::<f64>();
        let th = (rng.random::<f64>() - 0.5) * 2.0 * 60f64.to_radians();
        let (sn, cs) = th.sin_cos();
        let inward = -out;
        let d =
            nalgebra::Vector2::new(cs * inward.x - sn * inward.y, sn * inward.x + cs * inward.y);
        let start = q - d * (tip_radius + 0.05) / cs.max(0.2);
        let end = q + d * 0.05;
        let sweep = Sweep::new(start, end, tip_radius)?;
        let obs = arm.execute(&GuardedSweep { sweep, speed: 0.02 })?;
        let (Some(c), Some((wp, wn))) = (obs.contact, arm.last_true_contact()) else {
            continue;
        };
        let p = c.point();
        d_axis.push((p.x - wp.x).powi(2));
        d_axis.push((p.y - wp.y).powi(2));
        let n2 = nalgebra::Vector2::new(wn.x, wn.y).normalize();
        d_norm.push((p - Point2::new(wp.x, wp.y)).dot(&n2));
        let e = match c.normal() {
            Some(n) => n.angle(&n2),
            None => std::f64::consts::FRAC_PI_2,
        };
        ang.push(e);
        let at_vertex = shape.vertices().iter().any(|v| {
            let w = world.pose().transform_point(v);
            (w - Point2::new(wp.x, wp.y)).norm() < 1e-4
        });
        if at_vertex {
            edge.push(e);
            if let Some(n) = c.normal() {
                let dev = (0..faces)
                    .map(|k| {
                        let a = world.pose().transform_point(&shape.vertices()[k]);
                        let b = world
                            .pose()
                            .transform_point(&shape.vertices()[(k + 1) % faces]);
                        let fo = nalgebra::Vector2::new(b.y - a.y, a.x - b.x).normalize();
                        n.angle(&fo)
                    })
                    .fold(f64::INFINITY, f64::min);
                edge_dev.push(dev);
            }
        } else {
            face.push(e);
            // The centre first touches the face's line r / cos θ before q.
            let first = (q - start).dot(&d) - tip_radius / cs;
            depth.push(obs.travelled.length() - first);
        }
    }
    if ang.is_empty() {
        return Err(DdafsError::InvalidArgument {
            name: "contacts",
            reason: "no sweep ended in a contact".into(),
        });
    }
    let rms = |v: &[f64]| {
        if v.is_empty() {
            0.0
        } else {
            (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt()
        }
    };
    let mean = d_norm.iter().sum::<f64>() / d_norm.len() as f64;
    let var = d_norm.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / d_norm.len() as f64;
    let mut sorted = ang.clone();
    sorted.sort_by(|a, b| a.total_cmp(b));
    let p90 = sorted[((0.9 * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len()) - 1];
    Ok(SensingErrors {
        contacts: ang.len(),
        point_rms_per_axis: (d_axis.iter().sum::<f64>() / d_axis.len() as f64).sqrt(),
        point_normal_mean: mean,
        point_normal_std: var.sqrt(),
        normal_rms: rms(&ang),
        normal_p90: p90,
        edge_contacts: edge.len(),
        edge_normal_rms: rms(&edge),
        face_normal_rms: rms(&face),
        edge_face_deviation_rms: rms(&edge_dev),
        mean_stop_depth: if depth.is_empty() {
            0.0
        } else {
            depth.iter().sum::<f64>() / depth.len() as f64
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use ddafs_core::Bounds;
    use rand::SeedableRng;

    fn world(yaw: f64) -> World {
        World::new(
            Bounds::new(0.0, 0.0, 1.0, 1.0).unwrap(),
            ConvexPolygon::rectangle(0.2, 0.1).unwrap(),
            Pose2::new(0.5, 0.5, yaw).unwrap(),
        )
        .unwrap()
    }

    fn quiet() -> ArmConfig {
        ArmConfig {
            force_noise: 0.0,
            torque_noise: 0.0,
            force_bias: 0.0,
            torque_bias: 0.0,
            kinematic_sigma: 0.0,
            friction: 0.0,
            ..ArmConfig::default()
        }
    }

    fn arm(cfg: ArmConfig, seed: u64) -> ArmRobot {
        ArmRobot::new(
            &world(0.0),
            0.1,
            0.0125,
            cfg,
            ChaCha8Rng::seed_from_u64(seed),
        )
        .unwrap()
    }

    fn towards_face(speed: f64) -> GuardedSweep {
        GuardedSweep {
            sweep: Sweep::new(Point2::new(0.9, 0.52), Point2::new(0.3, 0.52), 0.0125).unwrap(),
            speed,
        }
    }

    #[test]
    fn stops_at_the_face_with_the_expected_overshoot() {
        let cfg = quiet();
        for speed in [0.02, 0.05] {
            let mut a = arm(cfg, 0);
            let obs = a.execute(&towards_face(speed)).unwrap();
            let c = obs.contact.expect("a contact");
            // First touch at x = 0.6 + r = 0.6125; the threshold needs 1 mm of spring (minus
            // the damping's share), then the stop overshoots by v² / 2a.
            let past = 0.6125 - obs.travelled.end().x;
            let expected = (50.0 - 100.0 * speed) / 50_000.0 + speed * speed / 2.0;
            assert!(
                (past - expected).abs() < 2.5e-4,
                "{speed}: {past} vs {expected}"
            );
            assert!(
                (c.point() - Point2::new(0.6, 0.52)).norm() < 2e-3,
                "{:?}",
                c.point()
            );
            assert!((c.normal().unwrap() - nalgebra::Vector2::x()).norm() < 1e-6);
            let w = a.take_wrenches();
            assert!(a.take_wrenches().is_empty());
            let peak = w
                .iter()
                .map(|s| Vector3::from(s.force).norm())
                .fold(0.0, f64::max);
            // The force at the stop exceeds the threshold by the overshoot's spring force.
            let last = Vector3::from(w.last().unwrap().force).norm();
            assert!(last > 50.0 && peak >= last, "{last} {peak}");
            let over = 50_000.0 * speed * speed / 2.0;
            assert!(
                (last - 50.0 - over).abs() < 0.25 * over + 2.0,
                "{last} vs {over}"
            );
            // One sample per control period, times from 1 ms, all of sweep 0, the tip at
            // the table height.
            assert!((w[0].t - 1e-3).abs() < 1e-12 && w.iter().all(|s| s.sweep == 0));
            assert!((a.last_duration() - w.len() as f64 * 1e-3).abs() < 1e-9);
            assert!(w.iter().all(|s| (s.tip[2] - 0.05).abs() < 1e-12));
        }
    }

    #[test]
    fn free_sweeps_run_their_full_length_and_times_accumulate() {
        let mut a = arm(ArmConfig::default(), 3);
        let miss = GuardedSweep {
            sweep: Sweep::new(Point2::new(0.9, 0.9), Point2::new(0.1, 0.9), 0.0125).unwrap(),
            speed: 0.05,
        };
        let obs = a.execute(&miss).unwrap();
        assert!(obs.contact.is_none() && !obs.blocked);
        assert!((obs.travelled.end() - miss.sweep.end()).norm() < 1e-12);
        // 0.8 m at 0.05 m/s with 1 m/s² ramps: 16 s plus v / a.
        assert!(
            (a.last_duration() - 16.05).abs() < 0.01,
            "{}",
            a.last_duration()
        );
        let d0 = a.last_duration();
        let obs = a.execute(&towards_face(0.02)).unwrap();
        assert!(obs.contact.is_some());
        let w = a.take_wrenches();
        let first_of_1 = w.iter().find(|s| s.sweep == 1).unwrap();
        assert!((first_of_1.t - d0 - 1e-3).abs() < 1e-9);
        // Without contact the sensor reads only its noise and bias.
        assert!(w
            .iter()
            .filter(|s| s.sweep == 0)
            .all(|s| Vector3::from(s.force).norm() < 10.0));
    }

    #[test]
    fn blocked_at_the_start() {
        let mut a = arm(quiet(), 0);
        let inside = GuardedSweep {
            sweep: Sweep::new(Point2::new(0.55, 0.5), Point2::new(0.9, 0.5), 0.0125).unwrap(),
            speed: 0.02,
        };
        let obs = a.execute(&inside).unwrap();
        assert!(obs.blocked && obs.contact.is_none());
        assert_eq!(obs.travelled.length(), 0.0);
    }

    #[test]
    fn reproducible_from_the_seed_and_noisy() {
        let run = |seed| {
            let mut a = arm(ArmConfig::default(), seed);
            let o = a.execute(&towards_face(0.02)).unwrap();
            (o, a.take_wrenches())
        };
        let (o1, w1) = run(5);
        let (o2, w2) = run(5);
        let (o3, w3) = run(6);
        assert_eq!(o1, o2);
        assert_eq!(w1, w2);
        assert_ne!(o1.contact, o3.contact);
        assert_ne!(w1[0].force, w3[0].force);
        // Turning the record off changes nothing else.
        let mut a = arm(
            ArmConfig {
                record_wrenches: false,
                ..ArmConfig::default()
            },
            5,
        );
        assert_eq!(a.execute(&towards_face(0.02)).unwrap(), o1);
        assert!(a.take_wrenches().is_empty());
    }

    #[test]
    fn corners_give_normals_between_the_faces() {
        // A sweep straight down −x at the height of the +x,+y corner's vertical edge meets
        // the edge, not a face: the normal leans towards +y.
        let mut a = arm(quiet(), 0);
        let at_corner = GuardedSweep {
            sweep: Sweep::new(Point2::new(0.9, 0.555), Point2::new(0.4, 0.555), 0.0125).unwrap(),
            speed: 0.02,
        };
        let c = a.execute(&at_corner).unwrap().contact.expect("contact");
        let n = c.normal().unwrap();
        let ang = n.y.atan2(n.x).to_degrees();
        assert!(ang > 10.0 && ang < 80.0, "{ang}");
        let (p, tn) = a.last_true_contact().unwrap();
        assert!((p.x - 0.6).abs() < 1e-9 && (p.y - 0.55).abs() < 1e-9);
        assert!((tn.y.atan2(tn.x).to_degrees() - ang).abs() < 1.0);
    }

    #[test]
    fn friction_tilts_the_normal_against_the_slide() {
        // An oblique approach slides along the face: Coulomb friction tilts the force, and
        // so the frictionless estimate of the normal, by atan μ.
        let cfg = ArmConfig {
            friction: 0.2,
            line_of_action: false,
            ..quiet()
        };
        let mut a = arm(cfg, 0);
        let oblique = GuardedSweep {
            sweep: Sweep::new(Point2::new(0.8, 0.4), Point2::new(0.5, 0.55), 0.0125).unwrap(),
            speed: 0.02,
        };
        let c = a.execute(&oblique).unwrap().contact.expect("contact");
        let n = c.normal().unwrap();
        let tilt = n.y.atan2(n.x);
        assert!((tilt + 0.2f64.atan()).abs() < 0.01, "{}", tilt.to_degrees());
        // The friction-aware estimate from the line of action does not tilt.
        let mut a = arm(
            ArmConfig {
                line_of_action: true,
                ..cfg
            },
            0,
        );
        let n = a
            .execute(&oblique)
            .unwrap()
            .contact
            .unwrap()
            .normal()
            .unwrap();
        assert!(
            n.y.atan2(n.x).abs() < 0.01,
            "{}",
            n.y.atan2(n.x).to_degrees()
        );
    }

    #[test]
    fn bad_configs_are_refused() {
        let w = world(0.0);
        let rng = || ChaCha8Rng::seed_from_u64(0);
        for (cfg, field) in [
            (
                ArmConfig {
                    profile_fraction: 1.5,
                    ..ArmConfig::default()
                },
                "arm.profile_fraction",
            ),
            (
                ArmConfig {
                    profile_fraction: f64::NAN,
                    ..ArmConfig::default()
                },
                "arm.profile_fraction",
            ),
            (
                ArmConfig {
                    profile_samples: 0,
                    ..ArmConfig::default()
                },
                "arm.profile_samples",
            ),
            (
                ArmConfig {
                    threshold: 0.0,
                    ..ArmConfig::default()
                },
                "arm.threshold",
            ),
            (
                ArmConfig {
                    stiffness: -1.0,
                    ..ArmConfig::default()
                },
                "arm.stiffness",
            ),
            (
                ArmConfig {
                    friction: -0.1,
                    ..ArmConfig::default()
                },
                "arm.friction",
            ),
            (
                ArmConfig {
                    force_noise: f64::NAN,
                    ..ArmConfig::default()
                },
                "arm.force_noise",
            ),
            (
                ArmConfig {
                    control_rate: 0.0,
                    ..ArmConfig::default()
                },
                "arm.control_rate",
            ),
            (
                ArmConfig {
                    speed: Some(0.0),
                    ..ArmConfig::default()
                },
                "arm.speed",
            ),
            (
                ArmConfig {
                    average_samples: 0,
                    ..ArmConfig::default()
                },
                "arm.average_samples",
            ),
            (
                ArmConfig {
                    tip_height: 0.2,
                    ..ArmConfig::default()
                },
                "arm.tip_height",
            ),
            (
                ArmConfig {
                    tip_height: 0.005,
                    ..ArmConfig::default()
                },
                "arm.tip_height",
            ),
        ] {
            let e = ArmRobot::new(&w, 0.1, 0.0125, cfg, rng())
                .err()
                .expect(field);
            assert!(e.to_string().contains(field), "{field}: {e}");
        }
        let mut c = ArmConfig::default();
        assert!(matches!(
            c.set("friction", -1.0),
            Err(ddafs_core::DdafsError::InvalidArgument {
                name: "arm.friction",
                ..
            })
        ));
        assert_eq!(c, ArmConfig::default());
        c.apply(&["friction=0.3".into(), "average_samples=2".into()])
            .unwrap();
        assert_eq!((c.friction, c.average_samples, c.speed), (0.3, 2, None));
        // speed=0 is refused, as Python's Scenario(speed=0) refuses it, and leaves the
        // config unchanged; a positive speed overrides the task's.
        let e = c.apply(&["speed=0".into()]).unwrap_err();
        assert_eq!(e.to_string(), "arm.speed must be positive, got 0");
        assert!(matches!(
            e,
            ddafs_core::DdafsError::NonPositive {
                name: "arm.speed",
                ..
            }
        ));
        assert_eq!(c.speed, None);
        c.apply(&["speed=0.08".into()]).unwrap();
        assert_eq!(c.speed, Some(0.08));
        assert!(matches!(
            c.apply(&["nope=1".into()]),
            Err(ddafs_core::DdafsError::InvalidArgument { name: "arm", reason, .. })
                if reason.contains("unknown arm parameter \"nope\"")
        ));
        assert!(matches!(
            c.apply(&["friction".into()]),
            Err(ddafs_core::DdafsError::InvalidArgument { name: "arm", reason, .. })
                if reason.contains("expected key=value")
        ));
        assert!(matches!(
            c.apply(&["friction=x".into()]),
            Err(ddafs_core::DdafsError::InvalidArgument { name: "arm", reason, .. })
                if reason.contains("is not a number")
        ));
    }

    #[test]
    fn episodes_with_the_arm_keep_the_stream_on_the_agreed_clock() {
        use crate::{run_episode, Scenario, SensorKind};
        let task = ddafs_core::TaskSpec::paper_rectangle(1000, false).unwrap();
        let mut scene = Scenario::paper(1.0, Pose2::new(0.62, 0.41, 0.7).unwrap()).unwrap();
        scene.sensor = SensorKind::Arm(ArmConfig::default());
        let rec = run_episode(&task, &scene, 3).unwrap();
        assert!(rec.found && !rec.wrenches.is_empty());
        eprintln!(
            "arm episode: {:.3} mm, {:.3}°",
            rec.error_translation * 1e3,
            rec.error_yaw.to_degrees()
        );
        // Achieved (seed 3, 1000 particles): 3.34 mm, 0.58°.
        assert!(rec.error_translation < 0.008 && rec.error_yaw < 1.5f64.to_radians());
        // Sweep k's samples run from the sum of the durations of sweeps 0..k, 1 ms apart.
        let mut start = 0.0;
        for (k, s) in rec.sweeps.iter().enumerate() {
            let mine: Vec<_> = rec.wrenches.iter().filter(|w| w.sweep == k).collect();
            assert_eq!(mine.len() as f64, (s.duration_s * 1000.0).round());
            if let (Some(a), Some(b)) = (mine.first(), mine.last()) {
                assert!((a.t - start - 1e-3).abs() < 1e-9);
                assert!((b.t - start - s.duration_s).abs() < 1e-9);
            }
            start += s.duration_s;
        }
        let again = run_episode(&task, &scene, 3).unwrap();
        assert_eq!(again.wrenches, rec.wrenches);
        assert_eq!(again.estimate_pose, rec.estimate_pose);
        scene.sensor = SensorKind::Arm(ArmConfig {
            tip_height: 0.2,
            ..ArmConfig::default()
        });
        let e = run_episode(&task, &scene, 3).unwrap_err().to_string();
        assert!(e.contains("arm.tip_height"), "{e}");
    }

    #[test]
    fn sensing_errors_at_defaults() {
        let shape = ConvexPolygon::rectangle(0.18, 0.10).unwrap();
        let s = sensing_errors(&ArmConfig::default(), &shape, 0.1, 0.0125, 200, 1).unwrap();
        assert_eq!(s.contacts, 200);
        // 1 mm of kinematic error per axis and the stop's ~1 mm penetration.
        assert!(
            s.point_rms_per_axis > 0.001 && s.point_rms_per_axis < 0.0025,
            "{}",
            s.point_rms_per_axis
        );
        // The line of action (the default) undoes the friction tilt: the normal's error is
        // the noise's, well under the paper's σ_n = 6°.
        let deg = s.normal_rms.to_degrees();
        assert!(deg > 0.5 && deg < 3.0, "{deg}");
        assert!(s.point_normal_mean < 0.0 && s.mean_stop_depth > 0.0);
        // The frictionless estimate's normal error is the friction tilt, near σ_n = 6°.
        let frictionless = ArmConfig {
            line_of_action: false,
            ..ArmConfig::default()
        };
        let f = sensing_errors(&frictionless, &shape, 0.1, 0.0125, 200, 1).unwrap();
        let deg = f.normal_rms.to_degrees();
        assert!(deg > 4.0 && deg < 8.0, "{deg}");
        // Edge contacts measure normals between the faces'.
        assert!(s.edge_contacts > 0 && s.edge_face_deviation_rms > 10f64.to_radians());
        // Without friction and noise the estimate is exact up to the stop's penetration (and
        // at an edge, the normal turning within the averaged window).
        let s = sensing_errors(&quiet(), &shape, 0.1, 0.0125, 50, 2).unwrap();
        assert!(s.normal_rms < 0.01, "{}", s.normal_rms);
        assert!(s.point_normal_std < 5e-4);
    }
}
