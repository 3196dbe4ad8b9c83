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
