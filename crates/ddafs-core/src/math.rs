//! Scalar and linear-algebra aliases, and the planar pose type.
//!
//! Conventions (ROS REP 103): SI units, radians, right-handed frames with z up,
//! yaw counter-clockwise about +z. A planar pose is `(x, y, yaw)` in the table frame.

use serde::{Deserialize, Serialize};

use crate::error::{check_finite, Result};

/// The scalar type of every computation in ddafs.
pub type Real = f64;
/// A point in the plane.
pub type Point2 = nalgebra::Point2<Real>;
/// A vector in the plane.
pub type Vector2 = nalgebra::Vector2<Real>;
/// A rigid motion of the plane.
pub type Isometry2 = nalgebra::Isometry2<Real>;

/// A planar pose `q = (x, y, yaw)`: the object frame expressed in the table frame,
/// in metres and radians, yaw counter-clockwise.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, Default)]
pub struct Pose2 {
    /// Position along the table's x axis, in metres.
    pub x: Real,
    /// Position along the table's y axis, in metres.
    pub y: Real,
    /// Rotation about +z, counter-clockwise, in radians.
    pub yaw: Real,
}

impl Pose2 {
    /// A pose from its three coordinates; rejects non-finite values.
    pub fn new(x: Real, y: Real, yaw: Real) -> Result<Self> {
        Ok(Self {
            x: check_finite("pose.x", x)?,
            y: check_finite("pose.y", y)?,
            yaw: check_finite("pose.yaw", yaw)?,
        })
    }

    /// The pose's position as a point.
    pub fn position(&self) -> Point2 {
        Point2::new(self.x, self.y)
    }

    /// The pose as a nalgebra isometry (object frame to table frame).
    pub fn to_isometry(&self) -> Isometry2 {
        Isometry2::new(Vector2::new(self.x, self.y), self.yaw)
    }

    /// Maps a point given in the object frame to the table frame.
    pub fn transform_point(&self, p: &Point2) -> Point2 {
        let (s, c) = self.yaw.sin_cos();
        Point2::new(self.x + c * p.x - s * p.y, self.y + s * p.x + c * p.y)
    }

    /// Maps a point given in the table frame to the object frame.
    pub fn inverse_transform_point(&self, p: &Point2) -> Point2 {
        let (s, c) = self.yaw.sin_cos();
        let dx = p.x - self.x;
        let dy = p.y - self.y;
        Point2::new(c * dx + s * dy, -s * dx + c * dy)
    }
}

/// Wraps an angle to `(-π, π]`.
pub fn wrap_angle(a: Real) -> Real {
    wrap_to_period(a, std::f64::consts::TAU)
}

/// Wraps an angle that is already within a few turns of zero to `(-π, π]` by adding or
/// subtracting whole turns; cheaper than [`wrap_angle`] in inner loops. An angle more than
/// four turns from zero goes through [`wrap_angle`] (turn by turn, a huge angle would take
/// for ever: beyond 2^53 turns, subtracting one changes nothing).
#[inline(always)]
pub fn wrap_angle_near(mut a: Real) -> Real {
    const TAU: Real = std::f64::consts::TAU;
    const PI: Real = std::f64::consts::PI;
    if !a.is_finite() {
        return a;
    }
    if a.abs() > 4.0 * TAU {
        return wrap_angle(a);
    }
    while a > PI {
        a -= TAU;
    }
    while a <= -PI {
        a += TAU;
    }
    a
}

/// Wraps `a` to `(-period/2, period/2]`.
pub fn wrap_to_period(a: Real, period: Real) -> Real {
    let mut r = a - period * (a / period).round();
    if r <= -0.5 * period {
        r += period;
    } else if r > 0.5 * period {
        r -= period;
    }
    r
}

/// Wraps `a` to `[0, period)`.
pub fn wrap_positive(a: Real, period: Real) -> Real {
    let r = a.rem_euclid(period);
    if r >= period {
        0.0
    } else {
        r
    }
}

/// 2-D cross product (z component of `a × b`).
#[inline(always)]
pub fn cross(ax: Real, ay: Real, bx: Real, by: Real) -> Real {
    ax * by - ay * bx
}

/// Distance from point `p` to the segment `a`–`b` (a point if `a == b`).
#[inline]
pub fn point_segment_distance(px: Real, py: Real, ax: Real, ay: Real, bx: Real, by: Real) -> Real {
    point_segment_distance_sq(px, py, ax, ay, bx, by).sqrt()
}

/// Squared distance from point `p` to the segment `a`–`b`.
#[inline]
pub fn point_segment_distance_sq(
    px: Real,
    py: Real,
    ax: Real,
    ay: Real,
    bx: Real,
    by: Real,
) -> Real {
    let dx = bx - ax;
    let dy = by - ay;
    let wx = px - ax;
    let wy = py - ay;
    let l2 = dx * dx + dy * dy;
    let t = if l2 > 0.0 {
        ((wx * dx + wy * dy) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let ex = wx - t * dx;
    let ey = wy - t * dy;
    ex * ex + ey * ey
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn wrap_angle_range() {
        assert!((wrap_angle(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(-PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(0.5) - 0.5).abs() < 1e-15);
        assert!((wrap_angle(-0.5 - 4.0 * PI) + 0.5).abs() < 1e-12);
    }

    #[test]
    fn wrap_near_agrees_with_wrap() {
        for k in -200..200 {
            let a = k as f64 * 0.0777;
            assert!((wrap_angle_near(a) - wrap_angle(a)).abs() < 1e-12, "{a}");
        }
        // A huge angle returns (turn by turn, beyond 2^53 turns, it never would).
        for a in [1e29, -6e30, 3.0e16, 40.0] {
            let w = wrap_angle_near(a);
            assert!(w > -PI && w <= PI, "{a} -> {w}");
            assert_eq!(w, wrap_angle(a));
        }
    }

    #[test]
    fn pose_round_trip() {
        let q = Pose2::new(0.3, -0.2, 1.1).unwrap();
        let p = Point2::new(0.05, 0.07);
        let w = q.transform_point(&p);
        let back = q.inverse_transform_point(&w);
        assert!((back - p).norm() < 1e-15);
        let iso = q.to_isometry() * p;
        assert!((iso - w).norm() < 1e-15);
        assert!(matches!(
            Pose2::new(f64::NAN, 0.0, 0.0),
            Err(crate::DdafsError::NonFinite { name: "pose.x", .. })
        ));
    }

    #[test]
    fn segment_distance() {
        assert!((point_segment_distance(0.5, 1.0, 0.0, 0.0, 1.0, 0.0) - 1.0).abs() < 1e-15);
        assert!((point_segment_distance(2.0, 0.0, 0.0, 0.0, 1.0, 0.0) - 1.0).abs() < 1e-15);
        assert!((point_segment_distance(3.0, 4.0, 0.0, 0.0, 0.0, 0.0) - 5.0).abs() < 1e-15);
    }
}
