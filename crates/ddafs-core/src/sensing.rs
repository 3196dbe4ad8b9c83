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
//! # Frames
//!
//! - **Sensor frame**: the FT sensor's own axes and origin. The wrench ([`Wrench`]) and the
//!   tip centre ([`SphereTip::centre`], a fixed offset of the tool, e.g. `(0, 0, 0.2)` for a
//!   tip 0.2 m down a tool along the sensor's +z) are given in it.
//! - **Table (world) frame**: the frame the estimators work in, the one of the task's
//!   region and of every [`Sweep`](crate::Sweep). `sensor_pose` maps sensor to table
//!   coordinates (the arm's forward kinematics at the reading). The returned point and
//!   normal, the planar contact, and the direction of travel given to
//!   [`WrenchContact::with_travel`] are in it.
//!
//! A tip centre given in the table frame where the sensor frame is expected moves the
//! point by the sensor's whole position; [`Localizer::observe`](crate::Localizer::observe)
//! refuses such a contact (its `reach` check).
//!
//! # Checks
//!
//! - `line_distance` against [`DEFAULT_LINE_DISTANCE_RATIO`] · r + [`DEFAULT_LINE_DISTANCE_NOISE`]
//!   ([`WrenchContact::plausible_default`]): a force line that misses the sphere by more
//!   is not a single contact on it (a contact on the shaft, a second contact, a bad reading).
//! - With the direction of travel ([`WrenchContact::with_travel`]): the normal must oppose
//!   the motion ([`WrenchContact::opposes_travel`], at most [`MAX_NORMAL_ALONG_TRAVEL`]
//!   along it). A force with the wrong sign (a sensor convention giving the force the tool
//!   exerts, not the one it receives) puts the point on the far side of the tip and the
//!   normal along the motion, which no other check sees.
//!
//! # Which model for a sliding tip
//!
//! With friction μ the measured force tilts by up to atan μ from the normal, against the
//! sliding; the frictionless [`contact_from_wrench`] reports that tilt as the normal.
//! [`contact_from_wrench_on_line`] (Python `model="line"`) places the contact where the
//! force's line of action meets the sphere instead, and is the one to use when the tip
//! slides along the object, as guarded sweeps do (μ of 0.4–0.6 for steel on aluminium or
//! painted steel).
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

/// A contact estimated from a wrench. Point, normal and planar contact are in the table
/// frame (see the module docs on frames).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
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
    /// The tip radius the estimate was made with, metres.
    pub tip_radius: Real,
    /// `n · t̂`: the cosine of the angle between the normal and the direction of travel
    /// (table frame), once given with [`with_travel`](Self::with_travel); `None` before.
    /// Negative for a normal that opposes the motion, as it must.
    pub along_travel: Option<Real>,
}

/// The largest `n · t̂` a normal may have along the direction of travel t̂ (the cosine of
/// 60°: a normal at most 30° past perpendicular to the motion, the same limit as the
/// Localizer's default `checks.normal_tolerance_deg`). A grazing touch of the tip's side is
/// near 0; friction makes it more negative; a force with the wrong sign gives about +1.
pub const MAX_NORMAL_ALONG_TRAVEL: Real = 0.5;

/// [`WrenchContact::plausible_default`]'s allowance for the line of action's distance from
/// the centre, as a fraction of the tip radius: `sin(atan 1)`, the distance friction up to
/// μ = 1 produces.
pub const DEFAULT_LINE_DISTANCE_RATIO: Real = std::f64::consts::FRAC_1_SQRT_2;

/// [`WrenchContact::plausible_default`]'s allowance for sensor noise in the line's
/// distance, metres (3 mm: a few newtons of force noise on a 50 N stop at a 0.2 m lever, a
/// few hundredths of a newton metre of torque noise).
pub const DEFAULT_LINE_DISTANCE_NOISE: Real = 0.003;

impl WrenchContact {
    /// Whether the reading fits a sphere contact within `max_line_distance` metres of the
    /// centre (e.g. a fraction of the radius, depending on friction and sensor noise), and,
    /// once the direction of travel is known ([`with_travel`](Self::with_travel)), its
    /// normal opposes the motion ([`opposes_travel`](Self::opposes_travel)).
    pub fn plausible(&self, max_line_distance: Real) -> bool {
        self.line_distance <= max_line_distance && self.opposes_travel() != Some(false)
    }

    /// [`plausible`](Self::plausible) at the recommended allowance,
    /// `DEFAULT_LINE_DISTANCE_RATIO · r + DEFAULT_LINE_DISTANCE_NOISE`
    /// ([`DEFAULT_LINE_DISTANCE_RATIO`], [`DEFAULT_LINE_DISTANCE_NOISE`]).
    pub fn plausible_default(&self) -> bool {
        self.plausible(self.default_max_line_distance())
    }

    /// The allowance [`plausible_default`](Self::plausible_default) uses, metres.
    pub fn default_max_line_distance(&self) -> Real {
        DEFAULT_LINE_DISTANCE_RATIO * self.tip_radius + DEFAULT_LINE_DISTANCE_NOISE
    }

    /// The same contact with the direction in which the tip was moving when it touched,
    /// `travel` (table frame, any length; e.g. the planned sweep's direction with z = 0).
    /// Errors on a non-finite or zero vector.
    pub fn with_travel(mut self, travel: &Vector3<Real>) -> Result<Self> {
        check_finite("travel.x", travel.x)?;
        check_finite("travel.y", travel.y)?;
        check_finite("travel.z", travel.z)?;
        let m = travel.amax();
        if m <= 0.0 {
            return Err(DdafsError::InvalidArgument {
                name: "travel",
                reason: "the direction of travel must have non-zero length".into(),
            });
        }
        let u = travel / m;
        self.along_travel = Some(self.normal.dot(&(u / u.norm())));
        Ok(self)
    }

    /// Whether the normal opposes the direction of travel (`n · t̂ ≤`
    /// [`MAX_NORMAL_ALONG_TRAVEL`]); `None` until [`with_travel`](Self::with_travel). False
    /// is the signature of a force with the wrong sign.
    pub fn opposes_travel(&self) -> Option<bool> {
        self.along_travel.map(|c| c <= MAX_NORMAL_ALONG_TRAVEL)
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
        tip_radius: tip.radius,
        along_travel: None,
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

/// Below this sine of the angle between the direction of travel and the force's line, a
/// touch counts as head-on in [`contact_from_wrench_in_cone`]: the tip barely slides, so
/// friction has no known direction.
pub const MIN_SLIDING: Real = 0.05;

/// What [`contact_from_wrench_in_cone`] assumes of the friction and the sensor's noise.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrictionCone {
    /// A bound on the friction coefficient μ between tip and object (the cell's
    /// calibration: 0.1 for a lubricated steel ball, 0.5 for steel on painted steel); 0
    /// gives the force's direction as the normal.
    pub bound: Real,
    /// Standard deviation per axis of the force reading's error, newtons (noise after
    /// averaging, and bias).
    pub force_sigma: Real,
    /// Standard deviation per axis of the torque reading's error, newton metres.
    pub torque_sigma: Real,
}

impl FrictionCone {
    fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("cone.bound", self.bound),
            ("cone.force_sigma", self.force_sigma),
            ("cone.torque_sigma", self.torque_sigma),
        ] {
            check_finite(name, v)?;
            if v < 0.0 {
                return Err(DdafsError::InvalidArgument {
                    name,
                    reason: format!("must be >= 0, got {v}"),
                });
            }
        }
        Ok(())
    }
}

/// The angle of `[−t, t]` without the open interval `(lo, hi)` (which holds 0) nearest
/// `theta`.
fn feasible_nearest(theta: Real, t: Real, lo: Real, hi: Real) -> Real {
    let c = theta.clamp(-t, t);
    if !(c > lo && c < hi) {
        return c;
    }
    // The ends of the gap that lie in [−t, t] (0 always does).
    let ends = [lo, hi].into_iter().filter(|e| (-t..=t).contains(e));
    ends.min_by(|a, b| (c - a).abs().total_cmp(&(c - b).abs()))
        .unwrap_or(0.0)
}

/// Cells of the angle grid [`contact_from_wrench_in_cone`] integrates over.
const CONE_CELLS: usize = 256;

/// As [`contact_from_wrench_on_line`], with the normal estimated where Coulomb friction
/// can put it, given the noise of the reading.
///
/// Why: the line of action is placed by the torque about the sensor, and a force error δF
/// moves it by about `L δF / |F|` at the tip, `L` the lever from the sensor to the contact
/// (0.2 m: 1 N of noise on a 50 N stop moves it 4 mm, a third of a 12.5 mm tip's radius).
/// Seen from above, that error lies where a planar estimate throws it away: along the tool
/// for a horizontal push, where it only tilts the normal out of the horizontal. In 3-D it
/// tilts the normal by up to 20°, and a push along the tool (a probe onto a top face) has
/// it across the force too.
///
/// Friction bounds the true normal. The force on a sliding tip is `f_n (n − μ t̂)`, `t̂`
/// the direction of sliding, so `n` lies in the plane of the force and the travel, at an
/// angle θ of at most atan μ from the force, on the side the tip slides towards; the
/// angles between the force and the head-on normal (−travel, where the tip would not
/// slide) cannot occur, since there the tip would slide one way and friction tilt the
/// force the other. The estimate is the posterior mean of θ over those feasible angles
/// (uniform prior, `|θ| ≤ atan cone.bound`) given the line-of-action angle, whose
/// standard deviation follows from the geometry and `cone`'s noise: close to the line of
/// action where the torque places it well (a horizontal push, seen from above), close to
/// the force where it does not (a push along the tool). The out-of-plane part of the
/// line-of-action normal, which friction cannot produce, is dropped. A head-on touch (the
/// sine of the angle between travel and force below [`MIN_SLIDING`]) has no known sliding:
/// the normal may lie anywhere in the cone around the force (a tip sliding at the friction
/// angle is pushed straight back), and the estimate is the posterior mean over the cone's
/// disc given the line of action's two-dimensional error. The point is the sphere's at
/// the normal.
///
/// Errors as [`contact_from_wrench_on_line`], on a negative or non-finite `cone` field,
/// and on a zero or non-finite `travel`.
pub fn contact_from_wrench_in_cone(
    wrench: &Wrench,
    tip: &SphereTip,
    sensor_pose: &Isometry3<Real>,
    min_force: Real,
    travel: &Vector3<Real>,
    cone: &FrictionCone,
) -> Result<WrenchContact> {
    cone.validate()?;
    let base =
        contact_from_wrench_on_line(wrench, tip, sensor_pose, min_force)?.with_travel(travel)?;
    let f = sensor_pose.rotation * wrench.force;
    let fm = f.norm();
    let fh = f / fm;
    // Scaled first, as `with_travel` does: a tiny or huge vector keeps its direction.
    let u = travel / travel.amax();
    let u = u / u.norm();
    let max_angle = cone.bound.atan();
    let centre = sensor_pose * tip.centre;
    let slide = u - fh * u.dot(&fh);
    // The line-of-action normal's error: a force error δF moves the line by
    // F × (c × δF) / |F|² (c the contact from the sensor's origin), a torque error by
    // δτ / |F|; an angle on the sphere is a move across it divided by r. Its covariance in
    // the directions `a`, `b` across the force.
    let c = base.point - sensor_pose.translation.vector;
    let r = tip.radius;
    let cov = |a: &Vector3<Real>, b: &Vector3<Real>| {
        let mut v = 0.0;
        for k in 0..3 {
            let e = Vector3::ith(k, 1.0);
            let shift = f.cross(&c.coords.cross(&e)) / (fm * fm);
            v += shift.dot(a) * shift.dot(b);
        }
        let iso = if a == b {
            (cone.torque_sigma / fm).powi(2)
        } else {
            0.0
        };
        (v * cone.force_sigma.powi(2) + iso) / (r * r)
    };
    let nl = base.normal;
    let normal = if max_angle <= 0.0 {
        fh
    } else if slide.norm() >= MIN_SLIDING {
        // The plane of the force and the travel holds the normal and the sliding. In it,
        // θ is the normal's angle from the force towards `s`; the head-on normal (−u, no
        // sliding) is at θ_h. A normal at θ slides the tip towards the side of θ − θ_h,
        // and friction tilts the force away from that side: θ and θ − θ_h have one sign.
        // The feasible set is [−T, T] without the interval between 0 and θ_h.
        let s = slide / slide.norm();
        let theta_l = nl.dot(&s).atan2(nl.dot(&fh));
        let head = (-u).dot(&s).atan2((-u).dot(&fh));
        let (lo, hi) = if head < 0.0 { (head, 0.0) } else { (0.0, head) };
        let m = -fh * theta_l.sin() + s * theta_l.cos();
        let var = cov(&m, &m);
        // The feasible angle nearest the line of action's: the MAP estimate, and what a
        // noise-free reading gives.
        let nearest = feasible_nearest(theta_l, max_angle, lo, hi);
        let angle = if var <= 1e-12 {
            nearest
        } else {
            // Log weights relative to the largest, so that a sharp posterior does not
            // underflow to nothing.
            let step = 2.0 * max_angle / CONE_CELLS as Real;
            let cells: Vec<Real> = (0..CONE_CELLS)
                .map(|i| -max_angle + (i as Real + 0.5) * step)
                .filter(|t| !(*t > lo && *t < hi))
                .collect();
            let logw = |t: Real| -(t - theta_l).powi(2) / (2.0 * var);
            let top = cells
                .iter()
                .map(|&t| logw(t))
                .fold(Real::NEG_INFINITY, Real::max);
            let (mut sw, mut swt) = (0.0, 0.0);
            for &t in &cells {
                let w = (logw(t) - top).exp();
                sw += w;
                swt += w * t;
            }
            if sw > 0.0 && top.is_finite() {
                swt / sw
            } else {
                nearest
            }
        };
        fh * angle.cos() + s * angle.sin()
    } else {
        // Head-on: no known sliding, so the normal may be anywhere in the cone (a tip that
        // slides at the friction angle pushes straight back). The posterior mean over the
        // cone's disc given the line of action's two-dimensional error.
        let e1 = if fh.x.abs() < 0.9 {
            fh.cross(&Vector3::x()).normalize()
        } else {
            fh.cross(&Vector3::y()).normalize()
        };
        let e2 = fh.cross(&e1);
        let (al, bl) = (
            nl.dot(&e1).atan2(nl.dot(&fh)),
            nl.dot(&e2).atan2(nl.dot(&fh)),
        );
        let (s11, s12, s22) = (cov(&e1, &e1), cov(&e1, &e2), cov(&e2, &e2));
        let det = s11 * s22 - s12 * s12;
        let (a, b) = if det <= 1e-24 {
            let k = (al * al + bl * bl).sqrt();
            if k > max_angle {
                (al * max_angle / k, bl * max_angle / k)
            } else {
                (al, bl)
            }
        } else {
            let (i11, i12, i22) = (s22 / det, -s12 / det, s11 / det);
            let n = CONE_CELLS / 8;
            let step = 2.0 * max_angle / n as Real;
            let mut cells = Vec::with_capacity(n * n);
            for i in 0..n {
                for j in 0..n {
                    let (a, b) = (
                        -max_angle + (i as Real + 0.5) * step,
                        -max_angle + (j as Real + 0.5) * step,
                    );
                    if a * a + b * b <= max_angle * max_angle {
                        let (da, db) = (a - al, b - bl);
                        let lw = -0.5 * (i11 * da * da + 2.0 * i12 * da * db + i22 * db * db);
                        cells.push((a, b, lw));
                    }
                }
            }
            // Relative to the largest log weight: a sharp posterior does not underflow.
            let top = cells
                .iter()
                .map(|c| c.2)
                .fold(Real::NEG_INFINITY, Real::max);
            let (mut sw, mut sa, mut sb) = (0.0, 0.0, 0.0);
            for &(a, b, lw) in &cells {
                let w = (lw - top).exp();
                sw += w;
                sa += w * a;
                sb += w * b;
            }
            if sw > 0.0 && top.is_finite() {
                (sa / sw, sb / sw)
            } else {
                // The line of action's own angles, moved into the disc.
                let k = (al * al + bl * bl).sqrt();
                if k > max_angle {
                    (al * max_angle / k, bl * max_angle / k)
                } else {
                    (al, bl)
                }
            }
        };
        (fh + e1 * a.tan() + e2 * b.tan()).normalize()
    };
    let point = centre - normal * tip.radius;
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
        along_travel: Some(normal.dot(&u)),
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
    fn the_direction_of_travel_flags_a_force_with_the_wrong_sign() {
        let (pose, tip) = sensor();
        let centre_w = pose * tip.centre;
        // Moving along -x into a face whose outward normal is +x.
        let n = Vector3::new(1.0, 0.0, 0.0);
        let travel = Vector3::new(-0.02, 0.0, 0.0);
        let p = centre_w - tip.radius * n;
        let w = wrench_from_point_force(&(50.0 * n), &p, &pose);
        let c = contact_from_wrench(&w, &tip, &pose, 1.0).unwrap();
        assert_eq!(c.opposes_travel(), None);
        assert!(c.plausible_default());
        let c = c.with_travel(&travel).unwrap();
        assert!((c.along_travel.unwrap() + 1.0).abs() < 1e-12);
        assert_eq!(c.opposes_travel(), Some(true));
        assert!(c.plausible_default());
        assert!((c.default_max_line_distance() - (0.0125 * 0.5f64.sqrt() + 0.003)).abs() < 1e-15);
        // The sign error: the sensor reports the force the tool exerts.
        let flipped = Wrench::new(-w.force, -w.torque);
        let bad = contact_from_wrench(&flipped, &tip, &pose, 1.0).unwrap();
        // Still a perfect fit of the torque model, so the old check passes ...
        assert!(bad.plausible(1e-9));
        // ... but the normal points along the motion and the point lies on the far side.
        assert!((bad.point - (centre_w + tip.radius * n)).norm() < 1e-12);
        let bad = bad.with_travel(&travel).unwrap();
        assert_eq!(bad.opposes_travel(), Some(false));
        assert!(!bad.plausible_default() && !bad.plausible(1.0));
        // A grazing touch (normal perpendicular to the motion) is fine; 60° along is not.
        let side = Vector3::new(0.0, 1.0, 0.0);
        let w = wrench_from_point_force(&(50.0 * side), &(centre_w - tip.radius * side), &pose);
        let c = contact_from_wrench(&w, &tip, &pose, 1.0).unwrap();
        assert_eq!(c.with_travel(&travel).unwrap().opposes_travel(), Some(true));
        let a = 61f64.to_radians();
        let t = Vector3::new(a.cos(), a.sin(), 0.0);
        let c = contact_from_wrench(
            &wrench_from_point_force(&(50.0 * t), &(centre_w - tip.radius * t), &pose),
            &tip,
            &pose,
            1.0,
        )
        .unwrap();
        assert_eq!(
            c.with_travel(&Vector3::x()).unwrap().opposes_travel(),
            Some(true)
        );
        let a = 59f64.to_radians();
        let t = Vector3::new(a.cos(), a.sin(), 0.0);
        let c = contact_from_wrench(
            &wrench_from_point_force(&(50.0 * t), &(centre_w - tip.radius * t), &pose),
            &tip,
            &pose,
            1.0,
        )
        .unwrap();
        assert_eq!(
            c.with_travel(&Vector3::x()).unwrap().opposes_travel(),
            Some(false)
        );
        // Bad directions are refused.
        assert!(c.with_travel(&Vector3::zeros()).is_err());
        let e = c
            .with_travel(&Vector3::new(f64::NAN, 0.0, 0.0))
            .unwrap_err();
        assert!(e.to_string().contains("travel.x"), "{e}");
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

    /// A tool pointing straight down, the tip 0.2 m below the sensor.
    fn down() -> (Isometry3<Real>, SphereTip) {
        let rot = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
        let pose = Isometry3::from_parts(Translation3::new(0.3, 0.4, 0.3), rot);
        (
            pose,
            SphereTip::new(Point3::new(0.0, 0.0, 0.2), 0.0125).unwrap(),
        )
    }

    /// The force on a tip moving along `u` into a face of normal `n` with kinetic friction
    /// μ, and its wrench at the sensor.
    fn sliding(
        n: &Vector3<Real>,
        u: &Vector3<Real>,
        mu: Real,
        pose: &Isometry3<Real>,
        tip: &SphereTip,
    ) -> Wrench {
        let centre = pose * tip.centre;
        let p = centre - tip.radius * n;
        let vt = u - n * u.dot(n);
        let t = if vt.norm() > 1e-12 {
            vt.normalize()
        } else {
            Vector3::zeros()
        };
        wrench_from_point_force(&(50.0 * (n - mu * t)), &p, pose)
    }

    fn angle(a: &Vector3<Real>, b: &Vector3<Real>) -> Real {
        a.dot(b).clamp(-1.0, 1.0).acos()
    }

    #[test]
    fn the_cone_recovers_sliding_contacts_without_noise() {
        let (pose, tip) = down();
        let exact = FrictionCone {
            bound: 0.2,
            force_sigma: 0.0,
            torque_sigma: 0.0,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for k in 0..200 {
            let a: Real = rng.random::<Real>() * std::f64::consts::TAU;
            let el: Real = (rng.random::<Real>() - 0.3) * 1.4;
            let n = Vector3::new(a.cos() * el.cos(), a.sin() * el.cos(), el.sin());
            // Any approach: head-on to grazing, with the sliding in any direction (some
            // nearly head-on, where the tip slides less than friction tilts the force).
            let side = n
                .cross(&Vector3::new(rng.random(), rng.random(), rng.random()))
                .normalize();
            let graze = if k % 3 == 0 {
                0.03
            } else {
                rng.random::<Real>() * 2.0
            };
            let u = (-n + side * graze).normalize();
            let mu = 0.15 * rng.random::<Real>();
            let w = sliding(&n, &u, mu, &pose, &tip);
            let c = contact_from_wrench_in_cone(&w, &tip, &pose, 1.0, &u, &exact).unwrap();
            assert!((c.normal - n).norm() < 1e-9, "{k}: {:?} vs {n:?}", c.normal);
            assert!((c.point - (pose * tip.centre - tip.radius * n)).norm() < 1e-9);
            assert!(c.along_travel.unwrap() < 0.0);
        }
        // A bound of 0: the force's direction, the frictionless normal.
        let n = Vector3::new(1.0, 0.0, 0.0);
        let u = Vector3::new(-1.0, 0.5, 0.0).normalize();
        let w = sliding(&n, &u, 0.1, &pose, &tip);
        let zero = FrictionCone {
            bound: 0.0,
            ..exact
        };
        let c = contact_from_wrench_in_cone(&w, &tip, &pose, 1.0, &u, &zero).unwrap();
        let f = (pose.rotation * w.force).normalize();
        assert!(angle(&c.normal, &f) < 1e-12);
        assert!((angle(&c.normal, &n) - 0.1f64.atan()).abs() < 1e-9);
    }

    #[test]
    fn the_cone_beats_the_line_of_action_along_the_tool() {
        // Probes straight down onto a level face (the force along the tool: the torque
        // places the line of action worst), and pushes at a vertical face.
        let (pose, tip) = down();
        let cone = FrictionCone {
            bound: 0.2,
            force_sigma: 0.5,
            torque_sigma: 0.01,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let nf = Normal::new(0.0, 0.5).unwrap();
        let nt = Normal::new(0.0, 0.01).unwrap();
        for (n, u) in [
            (Vector3::z(), Vector3::new(0.03, 0.01, -1.0).normalize()),
            (Vector3::x(), Vector3::new(-1.0, 0.3, 0.0).normalize()),
        ] {
            let (mut e_line, mut e_cone) = (0.0, 0.0);
            let trials = 400;
            for _ in 0..trials {
                let mut w = sliding(&n, &u, 0.1, &pose, &tip);
                w.force += Vector3::new(
                    nf.sample(&mut rng),
                    nf.sample(&mut rng),
                    nf.sample(&mut rng),
                );
                w.torque += Vector3::new(
                    nt.sample(&mut rng),
                    nt.sample(&mut rng),
                    nt.sample(&mut rng),
                );
                let l = contact_from_wrench_on_line(&w, &tip, &pose, 1.0).unwrap();
                let c = contact_from_wrench_in_cone(&w, &tip, &pose, 1.0, &u, &cone).unwrap();
                e_line += angle(&l.normal, &n).powi(2);
                e_cone += angle(&c.normal, &n).powi(2);
            }
            let (rl, rc) = (
                (e_line / trials as Real).sqrt(),
                (e_cone / trials as Real).sqrt(),
            );
            assert!(
                rc < 0.6 * rl,
                "n {n:?}: cone {:.2}° vs line {:.2}°",
                rc.to_degrees(),
                rl.to_degrees()
            );
            // At most about the friction angle (5.7°), where the line of action is 10° or
            // more off along the tool.
            assert!(
                rc < 1.2 * 0.1f64.atan(),
                "n {n:?}: cone {:.2}°",
                rc.to_degrees()
            );
        }
    }

    #[test]
    fn the_nearest_feasible_angle_stays_in_the_cone() {
        // The gap reaches beyond the cone: only [0, T] is feasible.
        assert_eq!(feasible_nearest(-0.19, 0.197, -0.3, 0.0), 0.0);
        assert_eq!(feasible_nearest(0.1, 0.197, -0.3, 0.0), 0.1);
        assert_eq!(feasible_nearest(0.5, 0.197, -0.3, 0.0), 0.197);
        // A gap inside the cone: the nearer end.
        assert_eq!(feasible_nearest(0.03, 0.197, 0.0, 0.05), 0.05);
        assert_eq!(feasible_nearest(0.01, 0.197, 0.0, 0.05), 0.0);
        assert_eq!(feasible_nearest(-0.1, 0.197, 0.0, 0.05), -0.1);
    }

    #[test]
    fn the_cone_takes_travel_of_any_scale_and_sharp_readings() {
        let (pose, tip) = down();
        let n = Vector3::new(1.0, 0.0, 0.0);
        let u = Vector3::new(-1.0, 0.4, 0.0).normalize();
        let w = sliding(&n, &u, 0.1, &pose, &tip);
        // A reading far sharper than its grid (the weights must not underflow): the
        // noise-free answer.
        let sharp = FrictionCone {
            bound: 0.2,
            force_sigma: 1e-7,
            torque_sigma: 1e-9,
        };
        for scale in [1e-170, 1.0, 1e200] {
            let c =
                contact_from_wrench_in_cone(&w, &tip, &pose, 1.0, &(u * scale), &sharp).unwrap();
            assert!((c.normal - n).norm() < 1e-3, "{scale}: {:?}", c.normal);
            assert!(c.along_travel.unwrap() < 0.0);
        }
    }

    #[test]
    fn the_cone_refuses_bad_bounds_and_travel() {
        let (pose, tip) = down();
        let n = Vector3::z();
        let u = -Vector3::z();
        let w = sliding(&n, &u, 0.1, &pose, &tip);
        let ok = FrictionCone {
            bound: 0.2,
            force_sigma: 0.5,
            torque_sigma: 0.01,
        };
        for (cone, name) in [
            (FrictionCone { bound: -0.1, ..ok }, "cone.bound"),
            (
                FrictionCone {
                    force_sigma: Real::NAN,
                    ..ok
                },
                "cone.force_sigma",
            ),
            (
                FrictionCone {
                    torque_sigma: -1.0,
                    ..ok
                },
                "cone.torque_sigma",
            ),
        ] {
            let e = contact_from_wrench_in_cone(&w, &tip, &pose, 1.0, &u, &cone).unwrap_err();
            assert!(e.to_string().contains(name), "{e}");
        }
        let e =
            contact_from_wrench_in_cone(&w, &tip, &pose, 1.0, &Vector3::zeros(), &ok).unwrap_err();
        assert!(e.to_string().contains("travel"), "{e}");
        // Head-on: the line of action within the cone stands.
        let c = contact_from_wrench_in_cone(&w, &tip, &pose, 1.0, &u, &ok).unwrap();
        assert!((c.normal - n).norm() < 1e-9);
    }
}
