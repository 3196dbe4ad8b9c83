//! Driving the [`Localizer`] from a hand-written robot loop, as a real controller would.
//!
//! The "robot" here is twenty lines: it moves a disc tip along each guarded sweep and stops
//! at the first contact with a box it alone knows the pose of (a parry shape cast), then
//! reports the stop and the contact with a little noise. Replace `execute` with your arm's
//! guarded move and your force-torque contact estimate; nothing else changes.
//!
//! Run: `cargo run --release -p ddafs-core --example robot_loop`

use ddafs_core::prelude::*;
use parry2d_f64::query::{cast_shapes, ShapeCastOptions};
use parry2d_f64::shape::Ball;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The robot side: executes a guarded sweep against the (hidden) true object.
fn execute(
    action: &GuardedSweep,
    shape: &ConvexPolygon,
    truth: &Pose2,
    rng: &mut ChaCha8Rng,
) -> Observation {
    let (s, f, r) = (
        action.sweep.start(),
        action.sweep.end(),
        action.sweep.radius(),
    );
    let tip = nalgebra::Isometry2::translation(s.x, s.y);
    let hit = cast_shapes(
        &tip,
        &(f - s),
        &Ball::new(r),
        &truth.to_isometry(),
        &Vector2::zeros(),
        shape.parry(),
        ShapeCastOptions::with_max_time_of_impact(1.0),
    )
    .ok()
    .flatten();
    match hit {
        None => Observation::free(action.sweep),
        Some(h) if h.time_of_impact <= 0.0 => Observation {
            travelled: Sweep::disc(s, r).expect("valid radius"),
            contact: None,
            blocked: true,
        },
        Some(h) => {
            let stop = s + (f - s) * h.time_of_impact;
            let p = truth.to_isometry() * h.witness2;
            let n = truth.to_isometry() * h.normal2.into_inner();
            let noisy = Point2::new(
                p.x + 0.002 * (rng.random::<f64>() - 0.5),
                p.y + 0.002 * (rng.random::<f64>() - 0.5),
            );
            let contact = Contact::new(noisy, Some(n)).expect("finite contact");
            Observation::contact(action.sweep.with_end(stop).expect("finite stop"), contact)
        }
    }
}

fn main() -> Result<()> {
    let shape = ConvexPolygon::rectangle(0.25, 0.15)?;
    let table = Bounds::new(0.0, 0.0, 1.0, 1.0)?;
    let truth = Pose2::new(0.31, 0.66, 1.2)?;
    let task = TaskSpec::paper_rectangle(8000, false)?;
    let mut localizer = Localizer::new(&task, &shape, table, 7)?;
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    while let Some(action) = localizer.next_action() {
        let obs = execute(&action, &shape, &truth, &mut rng);
        localizer.observe(&obs)?;
        let e = localizer.estimate();
        println!(
            "subtask {} sweep to ({:.3}, {:.3}): {:10}  estimate ({:.4}, {:.4}, {})",
            e.subtask,
            obs.travelled.end().x,
            obs.travelled.end().y,
            match (obs.contact, obs.blocked) {
                (_, true) => "blocked",
                (Some(_), _) => "contact",
                (None, _) => "free",
            },
            e.x,
            e.y,
            e.yaw.map_or("yaw unknown".to_string(), |y| format!(
                "{:.2}°",
                y.to_degrees()
            ))
        );
    }
    let e = localizer.estimate();
    let yaw = e.yaw.expect("S2 estimates yaw");
    let err_t = (e.x - truth.x).hypot(e.y - truth.y);
    let err_yaw = ddafs_core::math::wrap_to_period(yaw - truth.yaw, shape.yaw_period()).abs();
    println!(
        "finished as {:?}: error {:.2} mm, {:.2}°",
        localizer.subtask(),
        err_t * 1e3,
        err_yaw.to_degrees()
    );
    let c = localizer.consistency();
    println!(
        "finish reason {:?}; evidence {} (chi2 {:.1} of {:.1} allowed, {} terms), {} collapse(s)",
        localizer.finish_reason().map(|r| r.as_str()),
        if c.consistent {
            "consistent"
        } else {
            "inconsistent"
        },
        c.chi2,
        c.threshold,
        c.dof,
        c.collapses
    );
    assert_eq!(localizer.subtask(), SubtaskState::Finished);
    assert!(
        err_t < 0.005 && err_yaw < 5f64.to_radians(),
        "localisation failed"
    );
    Ok(())
}
