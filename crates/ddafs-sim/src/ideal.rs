//! The ideal sensor of the paper's Matlab study: a guarded sweep stops at the exact first
//! contact, found with a parry shape cast; the reported point and normal carry Gaussian noise.

use ddafs_core::{Contact, Observation, Point2, Result, Sweep, Vector2};
use parry2d_f64::query::{cast_shapes, ShapeCastOptions};
use parry2d_f64::shape::Ball;
use rand::Rng;
use rand_distr::{Distribution, Normal};

use crate::world::World;

/// A contact sensor with exact stops and Gaussian point (σ_P, per axis) and normal (σ_n,
/// an angle) noise.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IdealSensor {
    /// Standard deviation of the reported point, per axis, metres.
    pub sigma_p: f64,
    /// Standard deviation of the reported normal's angle, radians.
    pub sigma_n: f64,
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
        let tip = nalgebra::Isometry2::translation(s.x, s.y);
        let obj = world.pose().to_isometry();
        let vel = f - s;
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
        let stop = s + vel * hit.time_of_impact;
        let point = obj * hit.witness2;
        let normal = obj * hit.normal2.into_inner();
        let np = Normal::new(0.0, self.sigma_p).expect("sigma_p validated positive");
        let nn = Normal::new(0.0, self.sigma_n).expect("sigma_n validated positive");
        let noisy = Point2::new(point.x + np.sample(rng), point.y + np.sample(rng));
        let a = normal.y.atan2(normal.x) + nn.sample(rng);
        let contact = Contact::new(noisy, Some(Vector2::new(a.cos(), a.sin())))?;
        Ok(Observation {
            travelled: planned.with_end(stop)?,
            contact: Some(contact),
            blocked: false,
        })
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
}
