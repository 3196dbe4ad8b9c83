//! Shared fixtures for the ddafs criterion benchmarks (`cargo bench -p ddafs-benches`).
//!
//! The scenes follow the paper's simulation study: a 0.25 m × 0.15 m rectangle, a tip of
//! radius 12.5 mm, σ_P = 5 mm and σ_n = 6°.

use ddafs_core::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Tip radius of the paper's robot (25 mm diameter).
pub const TIP_RADIUS: f64 = 0.0125;

/// The paper's rectangle.
pub fn paper_rectangle() -> ConvexPolygon {
    ConvexPolygon::rectangle(0.25, 0.15).expect("valid rectangle")
}

/// A particle belief as S2 holds it right after the first contact: `n` particles spread
/// over a disc of radius ρ + r around `center` with uniform yaw.
pub fn post_contact_particles(n: usize, center: Point2, seed: u64) -> ParticleBelief {
    let shape = paper_rectangle();
    let reach = shape.bounding_radius() + TIP_RADIUS;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let poses: Vec<Pose2> = (0..n)
        .map(|_| {
            let r = reach * rng.random::<f64>().sqrt();
            let a = rng.random::<f64>() * std::f64::consts::TAU;
            Pose2 {
                x: center.x + r * a.cos(),
                y: center.y + r * a.sin(),
                yaw: rng.random::<f64>() * std::f64::consts::TAU,
            }
        })
        .collect();
    ParticleBelief::new(&shape, &poses, TIP_RADIUS, None, ContactModel::PAPER)
        .expect("valid belief")
}

/// An S2 approach sweep: 10 cm towards the particles' centre from a standoff, ending in a
/// contact at a face of the object at `center` (the open-loop policy's kind of sweep).
pub fn approach_sweep(center: Point2) -> (Sweep, Contact) {
    let face_x = center.x + 0.125;
    let end = Point2::new(face_x + TIP_RADIUS, center.y);
    let start = Point2::new(end.x + 0.1, center.y);
    let sweep = Sweep::new(start, end, TIP_RADIUS).expect("valid sweep");
    let contact =
        Contact::new(Point2::new(face_x, center.y), Some(Vector2::x())).expect("valid contact");
    (sweep, contact)
}

/// The S2 part of one recorded episode: the [`Localizer`] as it stood when S2 began (right
/// after the hand-off) and every observation S2 then took, for replaying S2's sweeps
/// through the filter on the beliefs a real episode holds.
#[derive(Clone)]
pub struct S2Replay {
    /// The localizer at the start of S2.
    pub start: Localizer,
    /// S2's observations, in order.
    pub observations: Vec<Observation>,
}

impl S2Replay {
    /// Runs `task` on the paper's rectangle at `pose` on a square table of side `table_m`
    /// with the ideal sensor (the campaign's), seeded by `seed`, and keeps S2's part.
    /// `None` if the episode never reached S2.
    pub fn record(task: &TaskSpec, table_m: f64, pose: Pose2, seed: u64) -> Option<Self> {
        let scenario = ddafs_sim::Scenario::paper(table_m, pose).ok()?;
        let world =
            ddafs_sim::World::new(scenario.table, scenario.shape.clone(), scenario.pose).ok()?;
        let sensor = ddafs_sim::IdealSensor {
            sigma_p: scenario.sigma_p,
            sigma_n: scenario.sigma_n,
            stop: ddafs_sim::StopError::default(),
        };
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5EED);
        let mut loc = Localizer::new(task, &scenario.shape, scenario.table, seed).ok()?;
        let mut start = None;
        let mut observations = Vec::new();
        while let Some(a) = loc.next_action() {
            let in_s2 = matches!(loc.subtask(), SubtaskState::Running { index: 1 });
            if in_s2 && start.is_none() {
                // The action is pending in the copy: replay returns it again.
                start = Some(loc.clone());
            }
            let obs = sensor.execute(&world, &a.sweep, &mut rng).ok()?;
            if loc.observe(&obs).is_err() {
                break;
            }
            if in_s2 {
                observations.push(obs);
            }
        }
        Some(Self {
            start: start?,
            observations,
        })
    }

    /// Replays S2's sweeps on a copy of the start: plans each and observes it. Returns the
    /// number of sweeps taken. The copy is taken before timing by callers that exclude it.
    pub fn replay_on(&self, loc: &mut Localizer) -> usize {
        let mut n = 0;
        for obs in &self.observations {
            if loc.next_action().is_none() || loc.observe(obs).is_err() {
                break;
            }
            n += 1;
        }
        n
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_replay_of_s2_ends_where_the_episode_ended() {
        let task = TaskSpec::paper_rectangle(500, false).unwrap();
        let pose = Pose2::new(0.62, 0.41, 0.7).unwrap();
        let rec = S2Replay::record(&task, 1.0, pose, 7).unwrap();
        assert!(matches!(
            rec.start.subtask(),
            SubtaskState::Running { index: 1 }
        ));
        assert!(!rec.observations.is_empty());
        let mut a = rec.start.clone();
        assert_eq!(rec.replay_on(&mut a), rec.observations.len());
        assert!(a.is_done());
        // The same state and observations give the same estimate, bit for bit.
        let mut b = rec.start.clone();
        rec.replay_on(&mut b);
        assert_eq!(a.estimate(), b.estimate());
        let e = a.estimate();
        assert!((e.x - pose.x).hypot(e.y - pose.y) < 0.01, "{e:?}");
    }
}
