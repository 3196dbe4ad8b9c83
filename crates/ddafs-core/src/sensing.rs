//! Contact sensing from a wrist force-torque reading with a spherical tip.
//!
//! A real controller reads a wrench (force and torque) from the FT sensor at its wrist and
//! needs a [`Contact`] for the estimators. With a spherical tip touching a rigid object, and
//! modelling the touch as a *frictionless point contact on the sphere*, the contact force
//! acts along the sphere's normal at the contact point, so its line of action passes
//! through the sphere's centre:
//!
//! - the **normal** (outward from the object, towards the tip) is the direction of the force
//!   the object exerts on the tip, `n = F / |F|`;
//! - the **contact point** is where that line meets the sphere on the object's side,
//!   `p = c − r n`;
//! - the **torque** must then be `τ = c × F` (moments about the sensor origin, `c` the
//!   sphere centre in the sensor frame). The residual `|τ − c × F|` and the distance of the
//!   force's measured line of action from the centre tell how well the reading fits the
//!   model: friction, a second contact, a contact off the sphere (on the shaft) or a bad
//!   reading all show up there, and a caller can reject the reading on them.
//!
//! The wrench is the one the environment exerts on the tool, expressed in the sensor frame,
//! with torques taken about the sensor origin (the usual FT sensor convention, after tool
//! gravity compensation and biasing).
//!
//! ```
//! use ddafs_core::sensing::{contact_from_wrench, SphereTip, Wrench};
//! use nalgebra::{Isometry3, Point3, Vector3};
//!
//! // Sensor 0.2 m above the tip centre, axes aligned with the table; the object pushes
//! // the tip along +x, so the tip touches a face whose outward normal is +x.
//! let tip = SphereTip::new(Point3::new(0.0, 0.0, -0.2), 0.0125)?;
//! let f = Vector3::new(50.0, 0.0, 0.0);
//! let w = Wrench::new(f, Vector3::new(0.0, 0.0, -0.2).cross(&f));
//! let pose = Isometry3::translation(0.4, 0.3, 0.25);
//! let c = contact_from_wrench(&w, &tip, &pose, 1.0)?;
//! assert!((c.point - Point3::new(0.3875, 0.3, 0.05)).norm() < 1e-12);
//! assert!(c.torque_residual < 1e-12);
//! assert!((c.contact.normal().unwrap().x - 1.0).abs() < 1e-12);
//! # Ok::<(), ddafs_core::DdafsError>(())
//! ```

use nalgebra::{Isometry3, Point3, Vector3};

use crate::error::{check_finite, check_positive, DdafsError, Result};
use crate::math::{Point2, Real, Vector2};
use crate::models::Contact;

/// A force-torque reading: force (N) and torque about the sensor origin (N·m), both in the
/// sensor frame, as exerted by the environment on the tool.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Wrench {
    /// Force, newtons.
    pub force: Vector3<Real>,
    /// Torque about the sensor origin, newton metres.
    pub torque: Vector3<Real>,
}

impl Wrench {
    /// A wrench from its force and torque.
    pub fn new(force: Vector3<Real>, torque: Vector3<Real>) -> Self {
        Self { force, torque }
    }

    /// The component-wise mean of `wrenches` (`None` if empty).
    pub fn mean(wrenches: &[Wrench]) -> Option<Wrench> {
        if wrenches.is_empty() {
            return None;
        }
        let n = wrenches.len() as Real;
        let (f, t) = wrenches
            .iter()
            .fold((Vector3::zeros(), Vector3::zeros()), |(f, t), w| {
                (f + w.force, t + w.torque)
            });
        Some(Wrench::new(f / n, t / n))
    }

    fn check(&self) -> Result<()> {
        for (name, v) in [
            ("wrench.force.x", self.force.x),
            ("wrench.force.y", self.force.y),
            ("wrench.force.z", self.force.z),
            ("wrench.torque.x", self.torque.x),
            ("wrench.torque.y", self.torque.y),
            ("wrench.torque.z", self.torque.z),
        ] {
            check_finite(name, v)?;
        }
        Ok(())
    }
}

/// A spherical tip: its centre in the sensor frame and its radius.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SphereTip {
    /// The sphere's centre in the sensor frame, metres.
    pub centre: Point3<Real>,
    /// Its radius, metres.
    pub radius: Real,
}

impl SphereTip {
    /// A tip centred at `centre` (sensor frame) of `radius`; errors on non-finite values
    /// or a radius that is not positive.
    pub fn new(centre: Point3<Real>, radius: Real) -> Result<Self> {
        check_finite("tip.centre.x", centre.x)?;
        check_finite("tip.centre.y", centre.y)?;
        check_finite("tip.centre.z", centre.z)?;
        check_positive("tip.radius", radius)?;
        Ok(Self { centre, radius })
    }
}

/// A contact estimated from a wrench.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WrenchContact {
    /// The contact point in the table frame, metres.
    pub point: Point3<Real>,
    /// The unit normal in the table frame, out of the object (the direction of the force
    /// on the tip).
    pub normal: Vector3<Real>,
    /// The planar contact for the estimators: the point's (x, y) and the normal's
    /// horizontal part, normalised; no normal when that part is shorter than
    /// [`MIN_HORIZONTAL_NORMAL`] (a touch from above, which says nothing about a face).
    pub contact: Contact,
    /// Magnitude of the force, newtons.
    pub force: Real,
    /// `|τ − c × F|`, newton metres: how far the measured torque is from the one a
    /// frictionless contact on the sphere would produce. Includes any torque along the
    /// force, which no point contact produces.
    pub torque_residual: Real,
    /// Distance of the measured force's line of action from the sphere centre, metres
    /// (the residual's part perpendicular to the force, divided by `|F|`). A frictionless
    /// contact on the sphere gives 0; anything larger than the radius cannot be a contact
    /// on the sphere at all.
    pub line_distance: Real,
}

impl WrenchContact {
    /// Whether the reading fits a sphere contact within `max_line_distance` metres of the
    /// centre (e.g. a fraction of the radius, depending on friction and sensor noise).
    pub fn plausible(&self, max_line_distance: Real) -> bool {
        self.line_distance <= max_line_distance
    }
}

/// Below this length of the normal's horizontal part the planar contact carries no normal.
pub const MIN_HORIZONTAL_NORMAL: Real = 0.1;

/// Estimates the contact point and normal from `wrench`, for a spherical `tip` and the
/// sensor frame's pose `sensor_pose` in the table frame (see the module docs for the
/// model). A force weaker than `min_force` newtons says nothing reliable about a direction
/// and is refused with [`DdafsError::InvalidArgument`] naming `wrench.force`, as are
/// non-finite inputs.
pub fn contact_from_wrench(
    wrench: &Wrench,
    tip: &SphereTip,
    sensor_pose: &Isometry3<Real>,
    min_force: Real,
) -> Result<WrenchContact> {
    wrench.check()?;
    let tip = SphereTip::new(tip.centre, tip.radius)?;
    check_positive("min_force", min_force)?;
    let t = sensor_pose.translation.vector;
    let q = sensor_pose.rotation.coords;
    for (name, v) in [
        ("sensor_pose.translation.x", t.x),
        ("sensor_pose.translation.y", t.y),
        ("sensor_pose.translation.z", t.z),
        ("sensor_pose.rotation.i", q.x),
        ("sensor_pose.rotation.j", q.y),
        ("sensor_pose.rotation.k", q.z),
        ("sensor_pose.rotation.w", q.w),
    ] {
        check_finite(name, v)?;
    }
    let f = wrench.force;
    let fm = f.norm();
    if fm < min_force {
        return Err(DdafsError::InvalidArgument {
            name: "wrench.force",
            reason: format!(
                "|F| = {fm} N is below min_force = {min_force} N: too weak to give a contact normal"
            ),
        });
    }
    let n = f / fm;
    let c = tip.centre.coords;
    let p = c - tip.radius * n;
    let resid = wrench.torque - c.cross(&f);
    let torque_residual = resid.norm();
    // The part of the residual along the force is a pure moment; the perpendicular part
    // moves the line of action: τ = c × F + d × F with d ⟂ F gives |d| = |τ_⟂| / |F|.
    let perp = resid - n * resid.dot(&n);
    let line_distance = perp.norm() / fm;
    let point = sensor_pose * Point3::from(p);
    let normal = sensor_pose.rotation * n;
    let h = Vector2::new(normal.x, normal.y);
    let planar_normal = if h.norm() >= MIN_HORIZONTAL_NORMAL {
        Some(h)
    } else {
        None
    };
    let contact = Contact::new(Point2::new(point.x, point.y), planar_normal)?;
    Ok(WrenchContact {
        point,
        normal,
        contact,
        force: fm,
        torque_residual,
        line_distance,
    })
}

/// As [`contact_from_wrench`], but placing the contact where the force's measured line of
/// action enters the sphere instead of assuming it passes through the centre, with the
/// normal the sphere's at that point: the classic "intrinsic contact sensing" of a known
/// surface. A point contact with friction tilts the force away from the normal, so the
/// frictionless estimate's normal is off by up to atan μ; the line of action still passes
/// through the contact point, so this one is not, at the price of the torque's (and the
/// force's, through the lever arm to the sensor) noise moving the line. A line that misses
/// the sphere takes the sphere point nearest it. `torque_residual` and `line_distance`
/// are the same as [`contact_from_wrench`]'s.
pub fn contact_from_wrench_on_line(
    wrench: &Wrench,
    tip: &SphereTip,
    sensor_pose: &Isometry3<Real>,
    min_force: Real,
) -> Result<WrenchContact> {
    let base = contact_from_wrench(wrench, tip, sensor_pose, min_force)?;
    let f = wrench.force;
    let n = f / f.norm();
    let c = tip.centre.coords;
    // The line of action: x × F = τ⊥; its point nearest the centre is q.
    let tau_perp = wrench.torque - n * wrench.torque.dot(&n);
    let p0 = f.cross(&tau_perp) / f.norm_squared();
    let q = p0 + n * (c - p0).dot(&n);
    let d = (q - c).norm();
    let r = tip.radius;
    let p = if d < r {
        q - n * (r * r - d * d).sqrt()
    } else {
        c + (q - c) * (r / d)
    };
    let normal_s = (c - p) / r;
    let point = sensor_pose * Point3::from(p);
    let normal = sensor_pose.rotation * normal_s;
    let h = Vector2::new(normal.x, normal.y);
    let planar_normal = if h.norm() >= MIN_HORIZONTAL_NORMAL {
        Some(h)
    } else {
        None
    };
    Ok(WrenchContact {
        point,
        normal,
        contact: Contact::new(Point2::new(point.x, point.y), planar_normal)?,
        ..base
    })
}

/// The wrench that a point force `force` (table frame) applied at `point` (table frame)
/// produces at a sensor at `sensor_pose`: force and torque about the sensor origin, in the
/// sensor frame. The forward model of [`contact_from_wrench`], for simulators and tests.
pub fn wrench_from_point_force(
    force: &Vector3<Real>,
    point: &Point3<Real>,
    sensor_pose: &Isometry3<Real>,
) -> Wrench {
    let inv = sensor_pose.inverse();
    let f = inv.rotation * force;
    let p = inv * point;
    Wrench::new(f, p.coords.cross(&f))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    fn sensor() -> (Isometry3<Real>, SphereTip) {
        // A tool pointing down: sensor z along -z of the table, rotated 30° about it.
        let rot = UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.5);
        let pose = Isometry3::from_parts(Translation3::new(0.3, 0.4, 0.3), rot);
        let tip = SphereTip::new(Point3::new(0.0, 0.0, 0.25), 0.0125).unwrap();
        (pose, tip)
    }

    #[test]
    fn exact_contacts_are_recovered() {
        let (pose, tip) = sensor();
        let centre_w = pose * tip.centre;
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for _ in 0..50 {
            let a: Real = rng.random::<Real>() * std::f64::consts::TAU;
            let el: Real = (rng.random::<Real>() - 0.5) * 1.0;
            let n = Vector3::new(a.cos() * el.cos(), a.sin() * el.cos(), el.sin());
            let p = centre_w - tip.radius * n;
            let w = wrench_from_point_force(&(60.0 * n), &p, &pose);
            let c = contact_from_wrench(&w, &tip, &pose, 1.0).unwrap();
            assert!((c.point - p).norm() < 1e-12);
            assert!((c.normal - n).norm() < 1e-12);
            assert!(c.torque_residual < 1e-10 && c.line_distance < 1e-12);
            assert!((c.force - 60.0).abs() < 1e-9);
            let pn = Vector2::new(n.x, n.y).normalize();
            assert!((c.contact.normal().unwrap() - pn).norm() < 1e-12);
            assert!((c.contact.point() - Point2::new(p.x, p.y)).norm() < 1e-12);
            assert!(c.plausible(1e-6));
        }
    }

    #[test]
    fn noisy_contacts_match_to_the_noise_level() {
        let (pose, tip) = sensor();
        let centre_w = pose * tip.centre;
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let nf = Normal::new(0.0, 1.0).unwrap();
        let nt = Normal::new(0.0, 0.02).unwrap();
        let (mut sa, mut sp, mut sl) = (0.0, 0.0, 0.0);
        let k = 400;
        for i in 0..k {
            let a = i as Real * 0.1;
            let n = Vector3::new(a.cos(), a.sin(), 0.0);
            let p = centre_w - tip.radius * n;
            let mut w = wrench_from_point_force(&(50.0 * n), &p, &pose);
            w.force += Vector3::from_fn(|_, _| nf.sample(&mut rng));
            w.torque += Vector3::from_fn(|_, _| nt.sample(&mut rng));
            let c = contact_from_wrench(&w, &tip, &pose, 1.0).unwrap();
            sa += c.normal.angle(&n).powi(2);
            sp += (c.point - p).norm_squared();
            sl += c.line_distance;
        }
        // 1 N on 50 N: about 0.02 rad per perpendicular axis, so 0.028 rad RMS in 3-D;
        // the point moves by r times that.
        let rms_a = (sa / k as Real).sqrt();
        let rms_p = (sp / k as Real).sqrt();
        assert!(rms_a > 0.02 && rms_a < 0.036, "{rms_a}");
        assert!(rms_p > 0.0125 * 0.02 && rms_p < 0.0125 * 0.036, "{rms_p}");
        // Torque noise of 0.02 N·m on 50 N moves the line by ~0.4 mm per axis, plus the
        // force noise times the 0.25 m lever: a few millimetres at most.
        let mean_l = sl / k as Real;
        assert!(mean_l > 1e-4 && mean_l < 0.01, "{mean_l}");
    }

    #[test]
    fn impossible_wrenches_are_flagged() {
        let (pose, tip) = sensor();
        let centre_w = pose * tip.centre;
        let n = Vector3::new(1.0, 0.0, 0.0);
        // The same force applied 5 cm up the shaft, not on the sphere.
        let p = centre_w + Vector3::new(-0.005, 0.0, 0.05);
        let w = wrench_from_point_force(&(50.0 * n), &p, &pose);
        let c = contact_from_wrench(&w, &tip, &pose, 1.0).unwrap();
        assert!((c.line_distance - 0.05).abs() < 1e-9, "{}", c.line_distance);
        assert!(c.line_distance > tip.radius && !c.plausible(0.5 * tip.radius));
        assert!((c.torque_residual - 2.5).abs() < 1e-9);
        // A torque along the force (a twist) that no point contact can produce.
        let good = wrench_from_point_force(&(50.0 * n), &(centre_w - 0.0125 * n), &pose);
        let twist = Wrench::new(
            good.force,
            good.torque + good.force.normalize() * 1.0, // 1 N·m about the force's own axis
        );
        let c = contact_from_wrench(&twist, &tip, &pose, 1.0).unwrap();
        assert!((c.torque_residual - 1.0).abs() < 1e-9);
        assert!(c.line_distance < 1e-9);
    }

    #[test]
    fn the_line_of_action_undoes_friction() {
        let (pose, tip) = sensor();
        let centre_w = pose * tip.centre;
        let n = Vector3::new(0.6, 0.8, 0.0);
        let t = Vector3::new(-0.8, 0.6, 0.0);
        let p = centre_w - tip.radius * n;
        // Coulomb friction μ = 0.3 along the face tilts the force by atan 0.3.
        let w = wrench_from_point_force(&(50.0 * n + 15.0 * t), &p, &pose);
        let plain = contact_from_wrench(&w, &tip, &pose, 1.0).unwrap();
        assert!((plain.normal.angle(&n) - 0.3f64.atan()).abs() < 1e-9);
        let line = contact_from_wrench_on_line(&w, &tip, &pose, 1.0).unwrap();
        assert!(line.normal.angle(&n) < 1e-9, "{}", line.normal.angle(&n));
        assert!((line.point - p).norm() < 1e-12);
        assert_eq!(line.torque_residual, plain.torque_residual);
        // The frictional line passes r sin φ from the centre.
        assert!((plain.line_distance - tip.radius * 0.3f64.atan().sin()).abs() < 1e-9);
        // Frictionless: the two agree.
        let w = wrench_from_point_force(&(50.0 * n), &p, &pose);
        let a = contact_from_wrench(&w, &tip, &pose, 1.0).unwrap();
        let b = contact_from_wrench_on_line(&w, &tip, &pose, 1.0).unwrap();
        assert!((a.point - b.point).norm() < 1e-12 && (a.normal - b.normal).norm() < 1e-12);
        // A line that misses the sphere: the nearest sphere point, still on the sphere.
        let far = wrench_from_point_force(&(50.0 * n), &(p + Vector3::new(0.0, 0.0, 0.05)), &pose);
        let c = contact_from_wrench_on_line(&far, &tip, &pose, 1.0).unwrap();
        assert!(((c.point - centre_w).norm() - tip.radius).abs() < 1e-12);
    }

    #[test]
    fn bad_input_is_refused() {
        let (pose, tip) = sensor();
        let weak = Wrench::new(Vector3::new(0.1, 0.0, 0.0), Vector3::zeros());
        let e = contact_from_wrench(&weak, &tip, &pose, 1.0).unwrap_err();
        assert!(e.to_string().contains("wrench.force"), "{e}");
        let nan = Wrench::new(Vector3::new(f64::NAN, 0.0, 0.0), Vector3::zeros());
        let e = contact_from_wrench(&nan, &tip, &pose, 1.0).unwrap_err();
        assert!(e.to_string().contains("wrench.force.x"), "{e}");
        assert!(matches!(
            SphereTip::new(Point3::origin(), 0.0),
            Err(crate::DdafsError::NonPositive {
                name: "tip.radius",
                ..
            })
        ));
        let ok = Wrench::new(Vector3::new(10.0, 0.0, 0.0), Vector3::zeros());
        assert!(matches!(
            contact_from_wrench(&ok, &tip, &pose, -1.0),
            Err(crate::DdafsError::NonPositive {
                name: "min_force",
                ..
            })
        ));
        // A push from straight below: no planar normal.
        let up = Wrench::new(
            pose.inverse().rotation * Vector3::z() * 40.0,
            Vector3::zeros(),
        );
        let c = contact_from_wrench(
            &up,
            &SphereTip::new(Point3::origin(), 0.01).unwrap(),
            &pose,
            1.0,
        )
        .unwrap();
        assert!(c.contact.normal().is_none());
        assert_eq!(Wrench::mean(&[]), None);
        let m = Wrench::mean(&[ok, weak]).unwrap();
        assert!((m.force.x - 5.05).abs() < 1e-12);
    }
}
