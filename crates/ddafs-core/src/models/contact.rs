//! S2's contact model: the measured contact point and normal (Eq. 14–15).

use std::f64::consts::PI;

use serde::{Deserialize, Serialize};

use crate::error::{check_finite, check_positive, DdafsError, Result};
use crate::geometry::polygon::signed_distance_to_faces;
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
    /// Vertex-aware normals: at a vertex, any normal between the two faces' normals fits.
    #[serde(default)]
    vertex_normals: bool,
    /// Noise of the stop position, metres: with it, the tip's centre where the sweep
    /// stopped must lie one tip radius from the object (see [`ContactModel::with_stop_sigma`]).
    #[serde(default)]
    stop_sigma: Option<Real>,
}

/// The stop-position term of a contact, prepared.
#[derive(Clone, Copy, Debug, PartialEq)]
struct PreparedStop {
    sx: Real,
    sy: Real,
    radius: Real,
    inv_2ss2: Real,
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
    vertex_normals: bool,
    stop: Option<PreparedStop>,
}

impl ContactModel {
    /// The paper's robot settings: σ_P = 5 mm, σ_n = 6°.
    pub const PAPER: ContactModel = ContactModel {
        sigma_p: 0.005,
        sigma_n: 6.0 * PI / 180.0,
        vertex_normals: false,
        stop_sigma: None,
    };

    /// A model with point noise `sigma_p` (metres) and normal noise `sigma_n` (radians).
    pub fn new(sigma_p: Real, sigma_n: Real) -> Result<Self> {
        Ok(Self {
            sigma_p: check_positive("sigma_p", sigma_p)?,
            sigma_n: check_positive("sigma_n", sigma_n)?,
            vertex_normals: false,
            stop_sigma: None,
        })
    }

    /// The same model with stop-position evidence of noise `sigma` (metres), or without it
    /// (`None`, the paper's Eq. 15 alone).
    ///
    /// A guarded sweep stops where the tip first touches the object, and the robot knows
    /// where its tip stopped far better than the contact point it infers from a wrench: the
    /// stop position comes from the joint encoders, the contact point from the direction
    /// of a noisy force. With this term, a contact at the end of a sweep whose tip stopped
    /// with its centre at s multiplies Eq. 15 by `N(d(s, O(q)) − r; 0, σ_s²)`, where
    /// `d(s, O(q))` is the signed distance from s to the object at pose q (negative inside)
    /// and r the tip radius: the stopped tip touches the object. σ_s covers the stop's
    /// overshoot and the arm's positioning error.
    pub fn with_stop_sigma(mut self, sigma: Option<Real>) -> Result<Self> {
        if let Some(v) = sigma {
            check_positive("stop_sigma", v)?;
        }
        self.stop_sigma = sigma;
        Ok(self)
    }

    /// σ_s of the stop-position term, if it is on.
    pub fn stop_sigma(&self) -> Option<Real> {
        self.stop_sigma
    }

    /// The same model with vertex-aware normals (`true`) or the paper's face normals.
    ///
    /// Eq. 15 compares the measured normal with the normal of the face nearest the point.
    /// A spherical tip that touches a vertex, which is where a straight sweep first meets a
    /// rotated polygon, measures a normal between the two faces' normals, which Eq. 15
    /// penalises by up to half the exterior angle. With vertex normals, when the point's
    /// nearest place on the face is its end vertex, the angular deviation is measured to
    /// the cone of normals at that vertex instead (zero inside it).
    pub fn with_vertex_normals(mut self, on: bool) -> Self {
        self.vertex_normals = on;
        self
    }

    /// Whether normals are vertex-aware.
    pub fn vertex_normals(&self) -> bool {
        self.vertex_normals
    }

    /// σ_P, metres.
    pub fn sigma_p(&self) -> Real {
        self.sigma_p
    }

    /// σ_n, radians.
    pub fn sigma_n(&self) -> Real {
        self.sigma_n
    }

    /// As [`prepare`](Self::prepare), for a contact at the end of a sweep whose tip (of
    /// radius `radius`) stopped with its centre at `stop`: with a stop σ set, the
    /// stop-position term is included ([`with_stop_sigma`](Self::with_stop_sigma)).
    pub fn prepare_at_stop(
        &self,
        contact: &Contact,
        stop: Point2,
        radius: Real,
    ) -> PreparedContact {
        let mut pc = self.prepare(contact);
        if let Some(ss) = self.stop_sigma {
            pc.stop = Some(PreparedStop {
                sx: stop.x,
                sy: stop.y,
                radius,
                inv_2ss2: 0.5 / (ss * ss),
            });
            pc.log_norm += -0.5 * (2.0 * PI).ln() - ss.ln();
        }
        pc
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
            vertex_normals: self.vertex_normals,
            stop: None,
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
        let faces = shape.faces();
        let m = faces.len();
        for (k, f) in faces.iter().enumerate() {
            let wx = lx - f.a.x;
            let wy = ly - f.a.y;
            let t_raw = wx * f.direction.x + wy * f.direction.y;
            let t = t_raw.clamp(0.0, f.length);
            let ex = wx - t * f.direction.x;
            let ey = wy - t * f.direction.y;
            let mut e = -(ex * ex + ey * ey) * pc.inv_2sp2;
            if let Some(phi) = local_normal {
                let dn = if pc.vertex_normals && t_raw >= f.length {
                    cone_deviation(phi, f.normal_angle, f.exterior)
                } else if pc.vertex_normals && t_raw <= 0.0 {
                    let g = &faces[(k + m - 1) % m];
                    cone_deviation(phi, g.normal_angle, g.exterior)
                } else {
                    wrap_angle_near(phi - f.normal_angle)
                };
                e -= dn * dn * pc.inv_2sn2;
            }
            if e > best {
                best = e;
            }
        }
        if let Some(st) = &pc.stop {
            let dx = st.sx - x;
            let dy = st.sy - y;
            let lx = cos_yaw * dx + sin_yaw * dy;
            let ly = -sin_yaw * dx + cos_yaw * dy;
            let e = signed_distance_to_faces(faces, lx, ly) - st.radius;
            best -= e * e * st.inv_2ss2;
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

/// Angular distance from `phi` to the arc of normals `[start, start + width]` (zero inside).
#[inline]
fn cone_deviation(phi: Real, start: Real, width: Real) -> Real {
    let mut d = phi - start;
    while d < 0.0 {
        d += std::f64::consts::TAU;
    }
    while d >= std::f64::consts::TAU {
        d -= std::f64::consts::TAU;
    }
    if d <= width {
        0.0
    } else {
        (d - width).min(std::f64::consts::TAU - d)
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
    fn vertex_normals_accept_the_normals_between_two_faces() {
        let r = ConvexPolygon::rectangle(0.2, 0.1).unwrap();
        let q = Pose2::new(0.0, 0.0, 0.0).unwrap();
        // A tip touching the (+x, +y) corner from the diagonal measures a 45° normal.
        let n = Vector2::new(1.0, 1.0);
        let c = Contact::new(Point2::new(0.1, 0.05), Some(n)).unwrap();
        let faces_only = ContactModel::PAPER;
        let vertex = ContactModel::PAPER.with_vertex_normals(true);
        let peak = 1.0 / (2.0 * PI * faces_only.sigma_p() * faces_only.sigma_n());
        assert!((vertex.likelihood(&r, &q, &c) / peak - 1.0).abs() < 1e-9);
        // Eq. 15 as published sees a 45° deviation.
        let dev: f64 = 45f64.to_radians();
        let expect = (-(dev * dev) / (2.0 * faces_only.sigma_n().powi(2))).exp();
        assert!((faces_only.likelihood(&r, &q, &c) / peak - expect).abs() < 1e-9);
        // Off the cone, the deviation is to its nearer edge: a -30° normal at that corner
        // is 30° from the +x face's normal.
        let c2 = Contact::new(
            Point2::new(0.1, 0.05),
            Some(Vector2::new(
                30f64.to_radians().cos(),
                -(30f64.to_radians().sin()),
            )),
        )
        .unwrap();
        let dev2: f64 = 30f64.to_radians();
        let expect2 = (-(dev2 * dev2) / (2.0 * faces_only.sigma_n().powi(2))).exp();
        assert!((vertex.likelihood(&r, &q, &c2) / peak - expect2).abs() < 1e-9);
        // On a face the two agree.
        let c3 = Contact::new(Point2::new(0.1, 0.0), Some(Vector2::new(1.0, 0.1))).unwrap();
        assert_eq!(
            vertex.log_likelihood(&r, &q, &c3),
            faces_only.log_likelihood(&r, &q, &c3)
        );
        assert!(cone_deviation(0.1, 0.0, 0.2) == 0.0);
        assert!((cone_deviation(-0.1, 0.0, 0.2) - 0.1).abs() < 1e-12);
    }

    #[test]
    fn stop_term_wants_the_stopped_tip_to_touch_the_object() {
        let r = ConvexPolygon::rectangle(0.2, 0.1).unwrap();
        let q = Pose2::new(0.0, 0.0, 0.0).unwrap();
        let radius = 0.0125;
        let c = Contact::new(Point2::new(0.1, 0.0), Some(Vector2::new(1.0, 0.0))).unwrap();
        let plain = ContactModel::PAPER;
        let stop = plain.with_stop_sigma(Some(0.002)).unwrap();
        assert_eq!(stop.stop_sigma(), Some(0.002));
        let eval = |m: &ContactModel, s: Point2| {
            let pc = m.prepare_at_stop(&c, s, radius);
            ContactModel::log_likelihood_prepared(&r, &pc, 0.0, 0.0, 0.0, 1.0, 0.0)
        };
        // Without the term the stop position is ignored.
        let touching = Point2::new(0.1 + radius, 0.0);
        assert_eq!(eval(&plain, touching), plain.log_likelihood(&r, &q, &c));
        assert_eq!(eval(&plain, Point2::new(0.5, 0.0)), eval(&plain, touching));
        // With it, a touching stop costs only the normalising constant.
        let norm = -0.5 * (2.0 * PI).ln() - 0.002f64.ln();
        let base = plain.log_likelihood(&r, &q, &c);
        assert!((eval(&stop, touching) - base - norm).abs() < 1e-9);
        // 2 mm short of touching (outside) and 2 mm too deep (penetrating): one σ each.
        for s in [
            Point2::new(0.1 + radius + 0.002, 0.0),
            Point2::new(0.1 + radius - 0.002, 0.0),
        ] {
            assert!((eval(&stop, s) - base - norm + 0.5).abs() < 1e-9, "{s:?}");
        }
        // A stop inside the object: the signed distance is negative (depth to the nearest
        // face, 0.05 - 0.01 from the +y face), far from touching.
        let inside = eval(&stop, Point2::new(0.0, 0.01));
        let d: f64 = -0.04 - radius;
        assert!((inside - base - norm + 0.5 * (d / 0.002).powi(2)).abs() < 1e-6);
        // Beyond a corner, the distance is to the vertex.
        let corner = Point2::new(0.1 + 0.009, 0.05 + 0.012);
        let d = 0.015 - radius;
        assert!((eval(&stop, corner) - base - norm + 0.5 * (d / 0.002).powi(2)).abs() < 1e-9);
        assert!(matches!(
            plain.with_stop_sigma(Some(0.0)),
            Err(crate::DdafsError::NonPositive {
                name: "stop_sigma",
                ..
            })
        ));
        assert!(matches!(
            plain.with_stop_sigma(Some(f64::NAN)),
            Err(crate::DdafsError::NonFinite {
                name: "stop_sigma",
                ..
            })
        ));
    }

    #[test]
    fn rejects_bad_input() {
        assert!(matches!(
            Contact::new(Point2::origin(), Some(Vector2::zeros())),
            Err(crate::DdafsError::ZeroNormal { .. })
        ));
        let big = Contact::new(Point2::origin(), Some(Vector2::new(1e300, 1e300))).unwrap();
        let n = big.normal().unwrap();
        assert!((n.x - std::f64::consts::FRAC_1_SQRT_2).abs() < 1e-15);
        let tiny = Contact::new(Point2::origin(), Some(Vector2::new(0.0, -1e-310))).unwrap();
        assert_eq!(tiny.normal().unwrap(), Vector2::new(0.0, -1.0));
        let r = ConvexPolygon::rectangle(0.2, 0.1).unwrap();
        let far = Contact::new(Point2::new(1e200, 0.0), None).unwrap();
        let q = Pose2::new(0.0, 0.0, 0.0).unwrap();
        assert!(ContactModel::PAPER.log_likelihood(&r, &q, &far).is_finite());
        assert!(matches!(
            Contact::new(Point2::new(f64::NAN, 0.0), None),
            Err(crate::DdafsError::NonFinite {
                name: "contact.point.x",
                ..
            })
        ));
        assert!(matches!(
            ContactModel::new(0.0, 0.1),
            Err(crate::DdafsError::NonPositive {
                name: "sigma_p",
                ..
            })
        ));
        assert!(matches!(
            ContactModel::new(0.1, f64::NAN),
            Err(crate::DdafsError::NonFinite {
                name: "sigma_n",
                ..
            })
        ));
    }
}
