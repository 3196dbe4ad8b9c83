//! The tip's sweep: the capsule swept by a spherical tip of radius r along a segment.

use std::f64::consts::PI;

use parry2d_f64::shape::Capsule;
use serde::{Deserialize, Serialize};

use crate::error::{check_finite, check_positive, Result};
use crate::math::{point_segment_distance, Point2, Real, Vector2};

/// A sweep τ from S to F: the capsule of radius `radius` around the segment SF
/// (paper, Fig. 5: the sweep path and its thickness ξ = 2r). If S = F it is a disc.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Sweep {
    start: Point2,
    end: Point2,
    radius: Real,
}

impl Sweep {
    /// A sweep from `start` to `end` with tip radius `radius`.
    /// Errors on non-finite coordinates and a non-positive radius.
    pub fn new(start: Point2, end: Point2, radius: Real) -> Result<Self> {
        check_finite("sweep.start.x", start.x)?;
        check_finite("sweep.start.y", start.y)?;
        check_finite("sweep.end.x", end.x)?;
        check_finite("sweep.end.y", end.y)?;
        check_positive("sweep.radius", radius)?;
        check_finite("sweep.length", (end - start).norm())?;
        Ok(Self { start, end, radius })
    }

    /// The disc of radius `radius` at `center`: the infinitesimal sweep of a contact (Eq. 7).
    pub fn disc(center: Point2, radius: Real) -> Result<Self> {
        Self::new(center, center, radius)
    }

    /// Start point S.
    pub fn start(&self) -> Point2 {
        self.start
    }

    /// End point F.
    pub fn end(&self) -> Point2 {
        self.end
    }

    /// Tip radius r.
    pub fn radius(&self) -> Real {
        self.radius
    }

    /// Length |SF|.
    pub fn length(&self) -> Real {
        (self.end - self.start).norm()
    }

    /// Unit direction from S to F, or +x for a disc.
    pub fn direction(&self) -> Vector2 {
        let d = self.end - self.start;
        let l = d.norm();
        if l > 0.0 {
            d / l
        } else {
            Vector2::x()
        }
    }

    /// Distance from `p` to the segment SF.
    pub fn distance_to_axis(&self, p: &Point2) -> Real {
        point_segment_distance(p.x, p.y, self.start.x, self.start.y, self.end.x, self.end.y)
    }

    /// Area of the capsule, `2 r L + π r²`.
    pub fn capsule_area(&self) -> Real {
        2.0 * self.radius * self.length() + PI * self.radius * self.radius
    }

    /// The capsule as a parry shape, in the table frame.
    pub fn to_parry(&self) -> Capsule {
        Capsule::new(self.start, self.end, self.radius)
    }

    /// The same sweep with the other end point (contact at `end`), keeping S and r.
    pub fn with_end(&self, end: Point2) -> Result<Self> {
        Self::new(self.start, end, self.radius)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn basic_properties() {
        let s = Sweep::new(Point2::new(0.0, 0.0), Point2::new(3.0, 4.0), 0.5).unwrap();
        assert_eq!(s.length(), 5.0);
        assert!((s.direction() - Vector2::new(0.6, 0.8)).norm() < 1e-15);
        assert!((s.capsule_area() - (5.0 + PI * 0.25)).abs() < 1e-14);
        assert!((s.distance_to_axis(&Point2::new(-4.0, 3.0)) - 5.0).abs() < 1e-12);
        let d = Sweep::disc(Point2::new(1.0, 1.0), 0.1).unwrap();
        assert_eq!(d.length(), 0.0);
        assert_eq!(d.direction(), Vector2::x());
        assert!(matches!(
            Sweep::new(Point2::origin(), Point2::origin(), 0.0),
            Err(crate::DdafsError::NonPositive {
                name: "sweep.radius",
                ..
            })
        ));
        assert!(matches!(
            Sweep::new(Point2::new(f64::NAN, 0.0), Point2::origin(), 1.0),
            Err(crate::DdafsError::NonFinite {
                name: "sweep.start.x",
                ..
            })
        ));
        assert_eq!(s.to_parry().radius, 0.5);
        let huge = Sweep::new(Point2::new(-1e308, 0.0), Point2::new(1e308, 0.0), 0.1);
        assert!(huge.unwrap_err().to_string().contains("sweep.length"));
    }
}
