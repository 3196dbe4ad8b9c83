//! S2's contact model: the measured contact point and normal (Eq. 14–15).

use std::f64::consts::PI;

use serde::{Deserialize, Serialize};

use crate::error::{check_finite, check_positive, DdafsError, Result};
use crate::geometry::ConvexPolygon;
use crate::math::{wrap_angle_near, Point2, Pose2, Real, Vector2};

/// A measured contact: the point p_C and, if the sensor gives one, the unit normal n_C.
///
/// The normal points out of the object, towards the tip.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Contact {
    point: Point2,
    normal: Option<Vector2>,
}

impl Contact {
    /// A contact at `point` with an optional normal, normalised here.
    /// Errors on non-finite values and a zero-length normal.
    pub fn new(point: Point2, normal: Option<Vector2>) -> Result<Self> {
        check_finite("contact.point.x", point.x)?;
        check_finite("contact.point.y", point.y)?;
        let normal = match normal {
            None => None,
            Some(n) => {
                check_finite("contact.normal.x", n.x)?;
                check_finite("contact.normal.y", n.y)?;
                // Scale first so that huge components do not overflow the norm.
                let m = n.x.abs().max(n.y.abs());
                if m <= 0.0 {
                    return Err(DdafsError::ZeroNormal { x: n.x, y: n.y });
                }
                let u = n / m;
                Some(u / u.norm())
            }
        };
        Ok(Self { point, normal })
    }

    /// The measured contact point p_C, table frame.
    pub fn point(&self) -> Point2 {
        self.point
    }

    /// The measured unit normal n_C, if any.
    pub fn normal(&self) -> Option<Vector2> {
        self.normal
    }
}

/// The contact likelihood of Eq. 14–15 with its noise levels σ_P (point) and σ_n (normal).
///
/// `P(C | q) = max_f N(Δ_fc; 0, σ_P²) · N(Δ_fn; 0, σ_n²)` (Eq. 15, hard assignment), where
/// Δ_fc is the distance from p_C to face f (a segment) and Δ_fn the angle between n_C and
/// the face's outward normal. Without a measured normal the point term stands alone
/// (Eq. 14 without `P(n_C | q)`). Densities include the Gaussian normalising constants.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ContactModel {
    sigma_p: Real,
    sigma_n: Real,
}

/// A contact prepared for fast evaluation against many particles.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PreparedContact {
    px: Real,
    py: Real,
    normal_angle: Option<Real>,
    inv_2sp2: Real,
    inv_2sn2: Real,
    log_norm: Real,
}

impl ContactModel {
    /// The paper's robot settings: σ_P = 5 mm, σ_n = 6°.
    pub const PAPER: ContactModel = ContactModel {
        sigma_p: 0.005,
        sigma_n: 6.0 * PI / 180.0,
    };

    /// A model with point noise `sigma_p` (metres) and normal noise `sigma_n` (radians).
    pub fn new(sigma_p: Real, sigma_n: Real) -> Result<Self> {
        Ok(Self {
            sigma_p: check_positive("sigma_p", sigma_p)?,
            sigma_n: check_positive("sigma_n", sigma_n)?,
        })
    }

    /// σ_P, metres.
    pub fn sigma_p(&self) -> Real {
        self.sigma_p
    }

    /// σ_n, radians.
    pub fn sigma_n(&self) -> Real {
        self.sigma_n
    }

    /// Precomputes what does not depend on the particle (one `atan2` per contact).
    pub fn prepare(&self, contact: &Contact) -> PreparedContact {
        let ln_sqrt_2pi = 0.5 * (2.0 * PI).ln();
        let mut log_norm = -ln_sqrt_2pi - self.sigma_p.ln();
        let normal_angle = contact.normal.map(|n| {
            log_norm += -ln_sqrt_2pi - self.sigma_n.ln();
            n.y.atan2(n.x)
        });
        PreparedContact {
            px: contact.point.x,
            py: contact.point.y,
            normal_angle,
            inv_2sp2: 0.5 / (self.sigma_p * self.sigma_p),
            inv_2sn2: 0.5 / (self.sigma_n * self.sigma_n),
            log_norm,
        }
    }

    /// `ln P(C | q)` (log of Eq. 15) for a pose given by `x`, `y`, `yaw` and its cosine and sine.
    /// Finite for every finite input: the log form never underflows.
    #[inline]
    pub fn log_likelihood_prepared(
        shape: &ConvexPolygon,
        pc: &PreparedContact,
        x: Real,
        y: Real,
        yaw: Real,
        cos_yaw: Real,
        sin_yaw: Real,
    ) -> Real {
        // Contact point in the object frame.
        let dx = pc.px - x;
        let dy = pc.py - y;
        let lx = cos_yaw * dx + sin_yaw * dy;
        let ly = -sin_yaw * dx + cos_yaw * dy;
        let local_normal = pc.normal_angle.map(|phi| phi - yaw);
        let mut best = Real::NEG_INFINITY;
        for f in shape.faces() {
            let wx = lx - f.a.x;
            let wy = ly - f.a.y;
            let t = (wx * f.direction.x + wy * f.direction.y).clamp(0.0, f.length);
            let ex = wx - t * f.direction.x;
            let ey = wy - t * f.direction.y;
            let mut e = -(ex * ex + ey * ey) * pc.inv_2sp2;
            if let Some(phi) = local_normal {
                let dn = wrap_angle_near(phi - f.normal_angle);
                e -= dn * dn * pc.inv_2sn2;
            }
            if e > best {
                best = e;
            }
        }
        // Squared distances beyond ~1e154 m overflow; keep the log form finite.
        best.max(-Real::MAX) + pc.log_norm
    }

    /// `ln P(C | q)` for one pose (log of Eq. 15).
    pub fn log_likelihood(&self, shape: &ConvexPolygon, pose: &Pose2, contact: &Contact) -> Real {
        let pc = self.prepare(contact);
        let (s, c) = pose.yaw.sin_cos();
        Self::log_likelihood_prepared(shape, &pc, pose.x, pose.y, pose.yaw, c, s)
    }

    /// `P(C | q)`, the density of Eq. 15 for one pose.
    pub fn likelihood(&self, shape: &ConvexPolygon, pose: &Pose2, contact: &Contact) -> Real {
        self.log_likelihood(shape, pose, contact).exp()
    }
}

impl Default for ContactModel {
    fn default() -> Self {
        Self::PAPER
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn contact_on_a_face() {
        let r = ConvexPolygon::rectangle(0.2, 0.1).unwrap();
        let m = ContactModel::new(0.005, 0.1).unwrap();
        let q = Pose2::new(1.0, 2.0, 0.0).unwrap();
        // On the +x face, normal +x: both deviations zero, the density is the constant.
        let c = Contact::new(Point2::new(1.1, 2.0), Some(Vector2::new(2.0, 0.0))).unwrap();
        let peak = 1.0 / (2.0 * PI * 0.005 * 0.1);
        assert!((m.likelihood(&r, &q, &c) - peak).abs() < 1e-9 * peak);
        // 5 mm off the face: one sigma.
        let c2 = Contact::new(Point2::new(1.105, 2.0), Some(Vector2::new(1.0, 0.0))).unwrap();
        let ratio = m.likelihood(&r, &q, &c2) / peak;
        assert!((ratio - (-0.5f64).exp()).abs() < 1e-12);
        // Wrong normal: the +y face's normal at a +x face point prefers neither strongly.
        let c3 = Contact::new(Point2::new(1.1, 2.0), Some(Vector2::new(-1.0, 0.0))).unwrap();
        assert!(m.likelihood(&r, &q, &c3) < 1e-20 * peak);
        // Far away: log stays finite.
        let far = Contact::new(Point2::new(100.0, 2.0), None).unwrap();
        let ll = m.log_likelihood(&r, &q, &far);
        assert!(ll.is_finite() && ll < -1e7);
    }

    #[test]
    fn rotated_pose() {
        let r = ConvexPolygon::rectangle(0.2, 0.1).unwrap();
        let m = ContactModel::PAPER;
        let q = Pose2::new(0.0, 0.0, PI / 2.0).unwrap();
        // The local +x face is now at world +y, distance 0.1.
        let c = Contact::new(Point2::new(0.0, 0.1), Some(Vector2::new(0.0, 1.0))).unwrap();
        let peak = 1.0 / (2.0 * PI * m.sigma_p() * m.sigma_n());
        assert!((m.likelihood(&r, &q, &c) / peak - 1.0).abs() < 1e-9);
    }

    #[test]
    fn rejects_bad_input() {
        assert!(Contact::new(Point2::origin(), Some(Vector2::zeros())).is_err());
        let big = Contact::new(Point2::origin(), Some(Vector2::new(1e300, 1e300))).unwrap();
        let n = big.normal().unwrap();
        assert!((n.x - std::f64::consts::FRAC_1_SQRT_2).abs() < 1e-15);
        let tiny = Contact::new(Point2::origin(), Some(Vector2::new(0.0, -1e-310))).unwrap();
        assert_eq!(tiny.normal().unwrap(), Vector2::new(0.0, -1.0));
        let r = ConvexPolygon::rectangle(0.2, 0.1).unwrap();
        let far = Contact::new(Point2::new(1e200, 0.0), None).unwrap();
        let q = Pose2::new(0.0, 0.0, 0.0).unwrap();
        assert!(ContactModel::PAPER.log_likelihood(&r, &q, &far).is_finite());
        assert!(Contact::new(Point2::new(f64::NAN, 0.0), None).is_err());
        assert!(ContactModel::new(0.0, 0.1).is_err());
        assert!(ContactModel::new(0.1, f64::NAN).is_err());
    }
}
