//! The ideal sensor of the paper's Matlab study: a guarded sweep stops at its first contact,
//! found with a parry shape cast; the reported point and normal carry Gaussian noise.
//!
//! Where the sweep is reported to have stopped carries an error of its own ([`StopError`]):
//! by default the one the arm simulator's stop measures (`ddafs sensing-stats`: the arm's
//! kinematic error, 1 mm per axis, and the tip's travel past the first touch, 1.4 mm), so
//! that the stop-position evidence of `ddafs` mode is not given a noise-free channel. The
//! paper's study stops exactly: [`StopError::exact`] (sensor `ideal-exact`).

use ddafs_core::{Contact, Observation, Point2, Result, Sweep, Vector2};
use parry2d_f64::query::{cast_shapes, ShapeCastOptions};
use parry2d_f64::shape::Ball;
use rand::Rng;
use rand_distr::{Distribution, Normal};

use crate::world::World;

/// The error of the stop position an ideal sweep reports.
///
/// Each sweep draws a kinematic offset `e ~ N(0, kinematic_sigma² I₂)` (the tip is really at
/// the reported position plus `e`, as with the arm's calibration error) and a travel past the
/// first touch `δ ~ N(depth_mean, depth_sigma²)`, clamped at 0, along the sweep: the real
/// tip stops `δ` past the place where it first touches the object, and the reported stop is
/// that place minus `e`. The contact point and normal keep the sensor's σ_P / σ_n noise
/// about the true contact.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StopError {
    /// Standard deviation of the kinematic offset, per horizontal axis, metres.
    pub kinematic_sigma: f64,
    /// Mean travel of the tip past its first touch, metres.
    pub depth_mean: f64,
    /// Standard deviation of that travel, metres.
    pub depth_sigma: f64,
}

impl StopError {
    /// The arm simulator's kinematic error at its default (`ArmConfig::kinematic_sigma`).
    pub const DEFAULT_KINEMATIC_SIGMA: f64 = 0.001;
    /// The arm's mean travel past the first touch at its defaults (50 N threshold,
    /// 50 kN/m contact, 20 mm/s, 1 m/s²), measured by `ddafs sensing-stats`.
    pub const DEFAULT_DEPTH_MEAN: f64 = 0.0014;
    /// Its spread: an assumption, not a measurement (`ddafs sensing-stats` reports only the
    /// mean travel); the kinematic offset dominates the stop's error either way.
    pub const DEFAULT_DEPTH_SIGMA: f64 = 0.0002;

    /// The paper's study: the sweep stops exactly at the first touch.
    pub const fn exact() -> Self {
        Self {
            kinematic_sigma: 0.0,
            depth_mean: 0.0,
            depth_sigma: 0.0,
        }
    }

    /// Whether this is [`StopError::exact`].
    pub fn is_exact(&self) -> bool {
        *self == Self::exact()
    }

    /// Checks that every field is finite and non-negative.
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("stop.kinematic_sigma", self.kinematic_sigma),
            ("stop.depth_mean", self.depth_mean),
            ("stop.depth_sigma", self.depth_sigma),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(ddafs_core::DdafsError::InvalidArgument {
                    name: "stop",
                    reason: format!("{name} must be finite and non-negative, got {v}"),
                });
            }
        }
        Ok(())
    }
}

impl Default for StopError {
    /// What the arm simulator's stop measures at its defaults.
    fn default() -> Self {
        Self {
            kinematic_sigma: Self::DEFAULT_KINEMATIC_SIGMA,
            depth_mean: Self::DEFAULT_DEPTH_MEAN,
            depth_sigma: Self::DEFAULT_DEPTH_SIGMA,
        }
    }
}

/// A contact sensor with Gaussian point (σ_P, per axis) and normal (σ_n, an angle) noise,
/// stopping at the first contact with the reported stop off by [`StopError`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IdealSensor {
    /// Standard deviation of the reported point, per axis, metres.
    pub sigma_p: f64,
    /// Standard deviation of the reported normal's angle, radians.
    pub sigma_n: f64,
    /// The error of the reported stop position.
    pub stop: StopError,
}

impl IdealSensor {
    /// Executes the guarded sweep `planned` in `world`: the tip (a disc of the sweep's radius)
    /// moves from S towards F and stops at the first contact with the object.
    pub fn execute<R: Rng + ?Sized>(
        &self,
        world: &World,
        planned: &Sweep,
        rng: &mut R,
    ) -> Result<Observation> {
        let s = planned.start();
        let f = planned.end();
        let ball = Ball::new(planned.radius());
        let obj = world.pose().to_isometry();
        let vel = f - s;
        // The real tip runs `e` off the reported path; drawn first so that the draws of a
        // sweep do not depend on its outcome. An exact stop draws nothing.
        let (e, depth) = if self.stop.is_exact() {
            (Vector2::zeros(), 0.0)
        } else {
            let k = Normal::new(0.0, self.stop.kinematic_sigma)
                .map_err(|_| bad_stop("kinematic_sigma", self.stop.kinematic_sigma))?;
            let d = Normal::new(self.stop.depth_mean, self.stop.depth_sigma)
                .map_err(|_| bad_stop("depth_sigma", self.stop.depth_sigma))?;
            (
                Vector2::new(k.sample(rng), k.sample(rng)),
                d.sample(rng).max(0.0),
            )
        };
        let real_start = s + e;
        let tip = nalgebra::Isometry2::translation(real_start.x, real_start.y);
        let hit = cast_shapes(
            &tip,
            &vel,
            &ball,
            &obj,
            &Vector2::zeros(),
            world.shape().parry(),
            ShapeCastOptions {
                max_time_of_impact: 1.0,
                target_distance: 0.0,
                stop_at_penetration: true,
                compute_impact_geometry_on_penetration: true,
            },
        )
        .ok()
        .flatten();
        let Some(hit) = hit else {
            return Ok(Observation {
                travelled: *planned,
                contact: None,
                blocked: false,
            });
        };
        if hit.time_of_impact <= 0.0 {
            return Ok(Observation {
                travelled: Sweep::disc(s, planned.radius())?,
                contact: None,
                blocked: true,
            });
        }
        // The real tip travels `depth` past its first touch (never past the planned end),
        // and the controller reports that place without the offset `e`.
        let len = vel.norm();
        let t = (hit.time_of_impact + depth / len).min(1.0);
        let stop = s + vel * t;
        let point = obj * hit.witness2;
        let normal = obj * hit.normal2.into_inner();
        let np = Normal::new(0.0, self.sigma_p).expect("sigma_p validated positive");
        let nn = Normal::new(0.0, self.sigma_n).expect("sigma_n validated positive");
        let noisy = Point2::new(point.x + np.sample(rng), point.y + np.sample(rng));
        let a = normal.y.atan2(normal.x) + nn.sample(rng);
        let contact = Contact::new(noisy, Some(Vector2::new(a.cos(), a.sin())))?;
        if t <= 0.0 {
            return Ok(Observation {
                travelled: Sweep::disc(s, planned.radius())?,
                contact: None,
                blocked: true,
            });
        }
        Ok(Observation {
            travelled: planned.with_end(stop)?,
            contact: Some(contact),
            blocked: false,
        })
    }
}

fn bad_stop(field: &str, v: f64) -> ddafs_core::DdafsError {
    ddafs_core::DdafsError::InvalidArgument {
        name: "stop",
        reason: format!("{field} must be finite and non-negative, got {v}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ddafs_core::{Bounds, ConvexPolygon, Pose2};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn stops_at_the_face() {
        let world = World::new(
            Bounds::new(0.0, 0.0, 1.0, 1.0).unwrap(),
            ConvexPolygon::rectangle(0.2, 0.1).unwrap(),
            Pose2::new(0.5, 0.5, 0.0).unwrap(),
        )
        .unwrap();
        let sensor = IdealSensor {
            sigma_p: 1e-9,
            sigma_n: 1e-9,
            stop: StopError::exact(),
        };
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let sweep = Sweep::new(Point2::new(0.9, 0.52), Point2::new(0.3, 0.52), 0.01).unwrap();
        let obs = sensor.execute(&world, &sweep, &mut rng).unwrap();
        let c = obs.contact.expect("contact");
        assert!(
            (obs.travelled.end().x - 0.61).abs() < 1e-6,
            "{:?}",
            obs.travelled.end()
        );
        assert!((c.point() - Point2::new(0.6, 0.52)).norm() < 1e-6);
        assert!((c.normal().unwrap() - Vector2::x()).norm() < 1e-6);
        let miss = Sweep::new(Point2::new(0.9, 0.9), Point2::new(0.1, 0.9), 0.01).unwrap();
        let obs = sensor.execute(&world, &miss, &mut rng).unwrap();
        assert!(obs.contact.is_none());
        assert!(!obs.blocked);
        assert_eq!(obs.travelled, miss);
        let inside = Sweep::new(Point2::new(0.55, 0.5), Point2::new(0.9, 0.5), 0.01).unwrap();
        let obs = sensor.execute(&world, &inside, &mut rng).unwrap();
        assert!(obs.blocked && obs.contact.is_none());
    }

    #[test]
    fn world_refuses_object_off_the_table() {
        let r = World::new(
            Bounds::new(0.0, 0.0, 1.0, 1.0).unwrap(),
            ConvexPolygon::rectangle(0.2, 0.1).unwrap(),
            Pose2::new(1.5, 0.5, 0.0).unwrap(),
        );
        assert!(r.unwrap_err().to_string().contains("off the table"));
    }

    #[test]
    fn the_default_stop_is_off_by_the_arms_error_and_exact_is_exact() {
        let world = World::new(
            Bounds::new(0.0, 0.0, 1.0, 1.0).unwrap(),
            ConvexPolygon::rectangle(0.2, 0.1).unwrap(),
            Pose2::new(0.5, 0.5, 0.0).unwrap(),
        )
        .unwrap();
        let sweep = Sweep::new(Point2::new(0.9, 0.52), Point2::new(0.3, 0.52), 0.01).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let exact = IdealSensor {
            sigma_p: 0.005,
            sigma_n: 0.1,
            stop: StopError::exact(),
        };
        for _ in 0..20 {
            let obs = exact.execute(&world, &sweep, &mut rng).unwrap();
            assert!((obs.travelled.end().x - 0.61).abs() < 1e-9);
        }
        let noisy = IdealSensor {
            stop: StopError::default(),
            ..exact
        };
        let n = 4000;
        let (mut along, mut lateral) = (Vec::new(), Vec::new());
        for _ in 0..n {
            let obs = noisy.execute(&world, &sweep, &mut rng).unwrap();
            let end = obs.travelled.end();
            // Past the first touch (x = 0.61) is towards -x; the lateral error is in y.
            along.push(0.61 - end.x);
            lateral.push(end.y - 0.52);
        }
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        let sd = |v: &[f64]| {
            let m = mean(v);
            (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len() as f64).sqrt()
        };
        // Along the sweep: the depth (1.4 mm) plus the offset's x component (1 mm).
        assert!((mean(&along) - 0.0014).abs() < 1e-4, "{}", mean(&along));
        let expect = (0.001f64.powi(2) + 0.0002f64.powi(2)).sqrt();
        assert!((sd(&along) - expect).abs() < 1e-4, "{}", sd(&along));
        // Across it: the reported path is the planned one; the offset shows only as
        // where along it the tip stopped, so y stays exact.
        assert!(sd(&lateral) < 1e-12);
        assert!(StopError {
            depth_sigma: -1.0,
            ..StopError::default()
        }
        .validate()
        .unwrap_err()
        .to_string()
        .contains("stop.depth_sigma"));
    }
}
