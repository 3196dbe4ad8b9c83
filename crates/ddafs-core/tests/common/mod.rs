//! What the integration tests share: an exact robot that executes guarded sweeps against
//! the true pose, independently of the measurement models under test.

use ddafs_core::prelude::*;
use parry2d_f64::query::{cast_shapes, ShapeCastOptions};
use parry2d_f64::shape::Ball;

/// An exact robot: stops at the first contact of the disc tip, reports it without noise;
/// `tilt` rotates every reported normal (radians), as an uncompensated friction bias would.
pub fn execute(
    action: &GuardedSweep,
    shape: &ConvexPolygon,
    truth: &Pose2,
    tilt: f64,
) -> Observation {
    let (s, f, r) = (
        action.sweep.start(),
        action.sweep.end(),
        action.sweep.radius(),
    );
    let hit = cast_shapes(
        &nalgebra::Isometry2::translation(s.x, s.y),
        &(f - s),
        &Ball::new(r),
        &truth.to_isometry(),
        &Vector2::zeros(),
        shape.parry(),
        ShapeCastOptions::with_max_time_of_impact(1.0),
    )
    .unwrap();
    match hit {
        None => Observation::free(action.sweep),
        Some(h) if h.time_of_impact <= 0.0 => Observation {
            travelled: Sweep::disc(s, r).unwrap(),
            contact: None,
            blocked: true,
        },
        Some(h) => {
            let stop = s + (f - s) * h.time_of_impact;
            let p = truth.to_isometry() * h.witness2;
            let n = truth.to_isometry() * h.normal2.into_inner();
            let n = nalgebra::Rotation2::new(tilt) * n;
            Observation::contact(
                action.sweep.with_end(stop).unwrap(),
                Contact::new(p, Some(n)).unwrap(),
            )
        }
    }
}
