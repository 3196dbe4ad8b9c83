//! The measurement models evaluated over many poses or centres at once, in parallel.
//!
//! Results are element-wise, so they do not depend on the number of threads.

use rayon::prelude::*;

use crate::belief::weights::CHUNK;
use crate::geometry::{AreaScratch, ConvexPolygon, Sweep};
use crate::math::{Point2, Pose2, Real};
use crate::models::circle::{penetration_depth, DepthModel};
use crate::models::contact::{Contact, ContactModel};
use crate::models::swept_area::SweptAreaModel;

/// Eq. 5 at every centre.
pub fn penetration_depths(rho: Real, sweep: &Sweep, centers: &[Point2]) -> Vec<Real> {
    centers
        .par_iter()
        .with_min_len(CHUNK)
        .map(|c| penetration_depth(rho, sweep, c))
        .collect()
}

/// α(d) (Eq. 7–9) at every centre, for the circle of `shape` and the chosen depth model.
pub fn depth_alphas(
    shape: &ConvexPolygon,
    model: &DepthModel,
    sweep: &Sweep,
    centers: &[Point2],
) -> Vec<Real> {
    let rho = shape.bounding_radius();
    centers
        .par_iter()
        .with_min_len(CHUNK)
        .map(|c| model.alpha(penetration_depth(rho, sweep, c), rho))
        .collect()
}

fn per_pose<F>(poses: &[Pose2], f: F) -> Vec<Real>
where
    F: Fn(&Pose2, Real, Real, &mut AreaScratch) -> Real + Sync,
{
    poses
        .par_iter()
        .with_min_len(CHUNK)
        .map_init(AreaScratch::new, |scr, q| {
            let (s, c) = q.yaw.sin_cos();
            f(q, c, s, scr)
        })
        .collect()
}

/// `A_int(q; τ)` (Eq. 10) at every pose.
pub fn intersected_areas(shape: &ConvexPolygon, sweep: &Sweep, poses: &[Pose2]) -> Vec<Real> {
    let m = SweptAreaModel::with_a_max(shape, sweep, 0.0);
    per_pose(poses, |q, c, s, scr| m.area(q.x, q.y, c, s, scr))
}

/// `P(NC | A_int) = 1 − A_int / A_max` (Eq. 11, 13) at every pose.
pub fn no_contact_likelihoods(shape: &ConvexPolygon, sweep: &Sweep, poses: &[Pose2]) -> Vec<Real> {
    let m = SweptAreaModel::new(shape, sweep);
    per_pose(poses, |q, c, s, scr| {
        m.no_contact_likelihood(q.x, q.y, c, s, scr)
    })
}

/// `ln P(NC | A_int)` at every pose; `-inf` where the sweep covers `A_max`.
pub fn no_contact_log_likelihoods(
    shape: &ConvexPolygon,
    sweep: &Sweep,
    poses: &[Pose2],
) -> Vec<Real> {
    let m = SweptAreaModel::new(shape, sweep);
    per_pose(poses, |q, c, s, scr| {
        m.no_contact_likelihood(q.x, q.y, c, s, scr).ln()
    })
}

/// `ln P(C | q)` (log of Eq. 15) at every pose; always finite.
pub fn contact_log_likelihoods(
    shape: &ConvexPolygon,
    model: &ContactModel,
    contact: &Contact,
    poses: &[Pose2],
) -> Vec<Real> {
    let pc = model.prepare(contact);
    per_pose(poses, |q, c, s, _| {
        ContactModel::log_likelihood_prepared(shape, &pc, q.x, q.y, q.yaw, c, s)
    })
}

/// `ln P(C | q)` at every pose for the contact that ended `sweep` (as travelled), with the
/// model's friction, spurious mixture and stop term
/// ([`ContactModel::prepare_for_sweep`]); always finite for ε > 0 or a finite input.
pub fn contact_log_likelihoods_on_sweep(
    shape: &ConvexPolygon,
    model: &ContactModel,
    contact: &Contact,
    sweep: &Sweep,
    poses: &[Pose2],
) -> Vec<Real> {
    let pc = model.prepare_for_sweep(contact, sweep);
    per_pose(poses, |q, c, s, _| {
        ContactModel::log_likelihood_prepared(shape, &pc, q.x, q.y, q.yaw, c, s)
    })
}

/// `P(C | q)` (Eq. 15, a density) at every pose.
pub fn contact_likelihoods(
    shape: &ConvexPolygon,
    model: &ContactModel,
    contact: &Contact,
    poses: &[Pose2],
) -> Vec<Real> {
    let mut v = contact_log_likelihoods(shape, model, contact, poses);
    v.par_iter_mut().for_each(|l| *l = l.exp());
    v
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::models::swept_area::intersected_area;

    #[test]
    fn batch_equals_single() {
        let shape = ConvexPolygon::rectangle(0.2, 0.1).unwrap();
        let sweep = Sweep::new(Point2::new(0.0, 0.0), Point2::new(0.5, 0.1), 0.02).unwrap();
        let poses: Vec<Pose2> = (0..5000)
            .map(|i| {
                Pose2::new(
                    (i % 71) as f64 * 0.01,
                    (i % 13) as f64 * 0.02 - 0.1,
                    i as f64 * 0.01,
                )
                .unwrap()
            })
            .collect();
        let a = intersected_areas(&shape, &sweep, &poses);
        for (q, v) in poses.iter().zip(&a).step_by(97) {
            assert_eq!(*v, intersected_area(&shape, &sweep, q));
        }
        let l = no_contact_likelihoods(&shape, &sweep, &poses);
        assert!(l.iter().all(|v| (0.0..=1.0).contains(v)));
        assert!(l.iter().any(|v| *v < 1.0));
        let c = Contact::new(Point2::new(0.3, 0.1), None).unwrap();
        let m = ContactModel::PAPER;
        let ll = contact_log_likelihoods(&shape, &m, &c, &poses);
        assert!((ll[10] - m.log_likelihood(&shape, &poses[10], &c)).abs() < 1e-12);
    }
}
