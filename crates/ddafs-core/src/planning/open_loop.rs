//! S2's open-loop policy: the faces of the current estimate in a fixed order (paper, V-D.3).

use crate::error::Result;
use crate::geometry::{ConvexPolygon, Sweep};
use crate::math::{Pose2, Real};
use crate::planning::candidates::face_approach;

/// Approaches the faces of the current best estimate in order (face 0, 1, 2, ...), each
/// along its inward normal: from `standoff` outside the face's midpoint to `depth` past it.
/// A sweep whose start turns out to be inside the object (the robot reports it blocked) is
/// planned again from twice as far out.
#[derive(Clone, Debug, PartialEq)]
pub struct OpenLoopPolicy {
    standoff: Real,
    depth: Real,
    face: usize,
    back_off: Real,
}

impl OpenLoopPolicy {
    /// A policy with the given standoff and depth, in metres.
    pub fn new(standoff: Real, depth: Real) -> Self {
        Self {
            standoff,
            depth,
            face: 0,
            back_off: 1.0,
        }
    }

    /// Index of the face the next sweep aims at.
    pub fn face(&self) -> usize {
        self.face
    }

    /// The sweep towards the current face of `shape` at the estimate `estimate`.
    pub fn plan(&self, shape: &ConvexPolygon, estimate: &Pose2, radius: Real) -> Result<Sweep> {
        let f = shape.faces()[self.face % shape.faces().len()];
        let standoff = self.standoff * self.back_off;
        let (_, start, end) = face_approach(estimate, &f, 0.0, 0.0, standoff, self.depth, radius);
        Sweep::new(start, end, radius)
    }

    /// Moves on to the next face after a sweep that ran.
    pub fn advance(&mut self) {
        self.face += 1;
        self.back_off = 1.0;
    }

    /// The last sweep was blocked at its start: plan the same face from twice as far.
    /// Returns false once the standoff has grown past 64 times its base.
    pub fn back_off(&mut self) -> bool {
        self.back_off *= 2.0;
        self.back_off <= 64.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Point2;

    #[test]
    fn faces_in_order_along_inward_normals() {
        let shape = ConvexPolygon::rectangle(0.2, 0.1).unwrap();
        let est = Pose2::new(0.5, 0.5, 0.0).unwrap();
        let mut p = OpenLoopPolicy::new(0.1, 0.2);
        // Face 0 is the -y face: approach from below, moving +y.
        let s = p.plan(&shape, &est, 0.01).unwrap();
        assert!((s.start() - Point2::new(0.5, 0.5 - 0.05 - 0.11)).norm() < 1e-12);
        assert!((s.end() - Point2::new(0.5, 0.5 - 0.05 + 0.2)).norm() < 1e-12);
        p.advance();
        let s = p.plan(&shape, &est, 0.01).unwrap();
        assert!((s.start() - Point2::new(0.6 + 0.11, 0.5)).norm() < 1e-12);
        assert!(p.back_off());
        let far = p.plan(&shape, &est, 0.01).unwrap();
        assert!((far.start() - Point2::new(0.6 + 0.21, 0.5)).norm() < 1e-12);
        p.advance();
        assert_eq!(p.face(), 2);
        let rotated = Pose2::new(0.5, 0.5, std::f64::consts::FRAC_PI_2).unwrap();
        // Face 2 (+y local) of a quarter-turned estimate faces -x.
        let s = p.plan(&shape, &rotated, 0.01).unwrap();
        assert!(s.start().x < 0.5 && (s.start().y - 0.5).abs() < 1e-12);
    }
}
