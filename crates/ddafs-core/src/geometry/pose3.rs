//! Spatial poses (x, y, z, roll, pitch, yaw), the 6-DOF twin of [`Pose2`], and the pose
//! errors of a 6-DOF estimate: the 3-D distance of the origins and the geodesic rotation
//! angle modulo the object's rotational symmetries.
//!
//! Conventions (ROS REP 103): roll, pitch and yaw are fixed-axis rotations about X, then Y,
//! then Z, so that `R = Rz(yaw) · Ry(pitch) · Rx(roll)`, applied about the object frame's
//! origin. A pose maps the object frame to the table frame: `p_table = R · p_object + t`.

use std::f64::consts::{FRAC_PI_2, PI, TAU};

use serde::{Deserialize, Serialize};

use crate::error::{check_finite, DdafsError, Result};
use crate::math::{Pose2, Real};

/// A point in space.
pub type Point3 = nalgebra::Point3<Real>;
/// A vector in space.
pub type Vector3 = nalgebra::Vector3<Real>;
/// A rigid motion of space.
pub type Isometry3 = nalgebra::Isometry3<Real>;
/// A rotation of space as a unit quaternion.
pub type UnitQuaternion = nalgebra::UnitQuaternion<Real>;
/// A rotation of space as a 3×3 matrix.
pub type Rotation3 = nalgebra::Rotation3<Real>;

/// A 6-DOF pose `q = (x, y, z, roll, pitch, yaw)`: the object frame expressed in the table
/// frame, in metres and radians, with `R = Rz(yaw) · Ry(pitch) · Rx(roll)` (REP 103).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, Default)]
pub struct Pose3 {
    /// Position along the table's x axis, in metres.
    pub x: Real,
    /// Position along the table's y axis, in metres.
    pub y: Real,
    /// Height above the table, in metres (for a resting pose, the height of the surface
    /// under the object's base).
    pub z: Real,
    /// Rotation about the fixed X axis, applied first, in radians.
    pub roll: Real,
    /// Rotation about the fixed Y axis, applied second, in radians.
    pub pitch: Real,
    /// Rotation about the fixed Z axis, applied last, in radians.
    pub yaw: Real,
}

impl Pose3 {
    /// A pose from its six coordinates; rejects non-finite values.
    pub fn new(x: Real, y: Real, z: Real, roll: Real, pitch: Real, yaw: Real) -> Result<Self> {
        Ok(Self {
            x: check_finite("pose.x", x)?,
            y: check_finite("pose.y", y)?,
            z: check_finite("pose.z", z)?,
            roll: check_finite("pose.roll", roll)?,
            pitch: check_finite("pose.pitch", pitch)?,
            yaw: check_finite("pose.yaw", yaw)?,
        })
    }

    /// A pose from a slice of exactly six numbers `[x, y, z, roll, pitch, yaw]`.
    pub fn from_slice(v: &[Real]) -> Result<Self> {
        if v.len() != 6 {
            return Err(DdafsError::LengthMismatch {
                name: "pose",
                got: v.len(),
                expected: 6,
            });
        }
        Self::new(v[0], v[1], v[2], v[3], v[4], v[5])
    }

    /// The coordinates as `[x, y, z, roll, pitch, yaw]`.
    pub fn to_array(&self) -> [Real; 6] {
        [self.x, self.y, self.z, self.roll, self.pitch, self.yaw]
    }

    /// The planar pose `(x, y, yaw)` lifted to 6-DOF with `z = roll = pitch = 0`.
    pub fn from_planar(p: &Pose2) -> Self {
        Self {
            x: p.x,
            y: p.y,
            yaw: p.yaw,
            ..Self::default()
        }
    }

    /// The origin's position in the table frame.
    pub fn position(&self) -> Point3 {
        Point3::new(self.x, self.y, self.z)
    }

    /// The rotation matrix `R = Rz(yaw) · Ry(pitch) · Rx(roll)`, written out.
    pub fn rotation_matrix(&self) -> nalgebra::Matrix3<Real> {
        let (sr, cr) = self.roll.sin_cos();
        let (sp, cp) = self.pitch.sin_cos();
        let (sy, cy) = self.yaw.sin_cos();
        nalgebra::Matrix3::new(
            cy * cp,
            cy * sp * sr - sy * cr,
            cy * sp * cr + sy * sr,
            sy * cp,
            sy * sp * sr + cy * cr,
            sy * sp * cr - cy * sr,
            -sp,
            cp * sr,
            cp * cr,
        )
    }

    /// The pose as a nalgebra isometry (object frame to table frame).
    pub fn to_isometry(&self) -> Isometry3 {
        // nalgebra's `from_euler_angles` is this convention (checked against
        // `rotation_matrix` in the tests), built from half-angles without a matrix.
        Isometry3::from_parts(
            nalgebra::Translation3::new(self.x, self.y, self.z),
            UnitQuaternion::from_euler_angles(self.roll, self.pitch, self.yaw),
        )
    }

    /// The pose of an isometry: the inverse of [`to_isometry`](Self::to_isometry), with
    /// `pitch ∈ [−π/2, π/2]`, `roll, yaw ∈ (−π, π]`. At gimbal lock (|pitch| = π/2, where
    /// only `yaw − roll` or `yaw + roll` is defined) roll is set to 0.
    pub fn from_isometry(iso: &Isometry3) -> Self {
        let m = iso.rotation.to_rotation_matrix().into_inner();
        let t = iso.translation.vector;
        // m[(2,0)] = −sin(pitch); m[(2,1)] = cos(pitch) sin(roll); m[(2,2)] = cos(pitch) cos(roll).
        let sp = (-m[(2, 0)]).clamp(-1.0, 1.0);
        let cp = m[(2, 1)].hypot(m[(2, 2)]);
        let pitch = sp.atan2(cp);
        let (roll, yaw) = if cp > 1e-12 {
            (m[(2, 1)].atan2(m[(2, 2)]), m[(1, 0)].atan2(m[(0, 0)]))
        } else if sp > 0.0 {
            // pitch = +π/2: m01 = sin(roll − yaw), m11 = cos(roll − yaw); set roll = 0.
            (0.0, (-m[(0, 1)]).atan2(m[(1, 1)]))
        } else {
            // pitch = −π/2: m01 = −sin(roll + yaw), m11 = cos(roll + yaw).
            (0.0, (-m[(0, 1)]).atan2(m[(1, 1)]))
        };
        let pitch = if cp <= 1e-12 {
            FRAC_PI_2.copysign(sp)
        } else {
            pitch
        };
        Self {
            x: t.x,
            y: t.y,
            z: t.z,
            roll,
            pitch,
            yaw,
        }
    }

    /// Maps a point given in the object frame to the table frame.
    pub fn transform_point(&self, p: &Point3) -> Point3 {
        self.to_isometry().transform_point(p)
    }

    /// Maps a point given in the table frame to the object frame.
    pub fn inverse_transform_point(&self, p: &Point3) -> Point3 {
        self.to_isometry().inverse_transform_point(p)
    }
}

/// The rotational symmetries of an object: the cyclic group of `order` rotations by
/// multiples of `2π / order` about `axis`, a unit vector through the object frame's origin.
/// `order = 1` is an object without rotational symmetry.
///
/// A rigid object with its base on z = 0 has its volume centroid above its origin, and every
/// rotation that maps it onto itself and fixes its origin also fixes its centroid: the group
/// is then cyclic about the origin–centroid line (see
/// [`Mesh::symmetry`](crate::geometry::Mesh::symmetry)).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Symmetry {
    axis: Vector3,
    order: u32,
}

impl Symmetry {
    /// No rotational symmetry.
    pub fn none() -> Self {
        Self {
            axis: Vector3::z(),
            order: 1,
        }
    }

    /// A declared cyclic symmetry of `order ≥ 1` about `axis` (normalised here).
    /// Errors: a non-finite or zero axis, `order = 0`.
    pub fn cyclic(axis: Vector3, order: u32) -> Result<Self> {
        for (name, v) in [
            ("symmetry.axis.x", axis.x),
            ("symmetry.axis.y", axis.y),
            ("symmetry.axis.z", axis.z),
        ] {
            check_finite(name, v)?;
        }
        let m = axis.amax();
        if m <= 0.0 {
            return Err(DdafsError::InvalidArgument {
                name: "symmetry.axis",
                reason: "must have non-zero length".into(),
            });
        }
        if order == 0 {
            return Err(DdafsError::InvalidArgument {
                name: "symmetry.order",
                reason: "must be at least 1".into(),
            });
        }
        let a = axis / m;
        Ok(Self {
            axis: a / a.norm(),
            order,
        })
    }

    /// The unit axis, in the object frame.
    pub fn axis(&self) -> Vector3 {
        self.axis
    }

    /// The number of rotations in the group (1: none but the identity).
    pub fn order(&self) -> u32 {
        self.order
    }

    /// The group's rotations, identity first.
    pub fn rotations(&self) -> Vec<UnitQuaternion> {
        let axis = nalgebra::Unit::new_unchecked(self.axis);
        (0..self.order)
            .map(|k| UnitQuaternion::from_axis_angle(&axis, TAU * k as Real / self.order as Real))
            .collect()
    }
}

/// The geodesic angle of a rotation, in `[0, π]`.
pub fn rotation_angle(q: &UnitQuaternion) -> Real {
    let v = q.imag().norm();
    (2.0 * v.atan2(q.w.abs())).min(PI)
}

/// The 3-D distance between the origins of two poses, in metres.
pub fn translation_error(a: &Pose3, b: &Pose3) -> Real {
    (a.position() - b.position()).norm()
}

/// The geodesic angle between the rotations of `estimate` and `truth`, modulo the object's
/// symmetries: `min_k angle(R_truthᵀ · R_estimate · S_k)` over the rotations `S_k` of
/// `symmetry`, in `[0, π]`.
pub fn rotation_error(estimate: &Pose3, truth: &Pose3, symmetry: &Symmetry) -> Real {
    let qe = estimate.to_isometry().rotation;
    let qt = truth.to_isometry().rotation;
    let rel = qt.inverse() * qe;
    symmetry
        .rotations()
        .iter()
        .map(|s| rotation_angle(&(rel * s)))
        .fold(PI, Real::min)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn rotation_matches_nalgebra_euler_angles() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for _ in 0..500 {
            let p = Pose3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-PI..PI),
                rng.random_range(-FRAC_PI_2..FRAC_PI_2),
                rng.random_range(-PI..PI),
            )
            .unwrap();
            let na = UnitQuaternion::from_euler_angles(p.roll, p.pitch, p.yaw);
            let diff = (na.to_rotation_matrix().into_inner() - p.rotation_matrix()).amax();
            assert!(diff < 1e-12, "{p:?}: {diff}");
            // And REP 103's product Rz · Ry · Rx, factor by factor.
            let rz = Rotation3::from_axis_angle(&Vector3::z_axis(), p.yaw);
            let ry = Rotation3::from_axis_angle(&Vector3::y_axis(), p.pitch);
            let rx = Rotation3::from_axis_angle(&Vector3::x_axis(), p.roll);
            let prod = (rz * ry * rx).into_inner();
            assert!((prod - p.rotation_matrix()).amax() < 1e-12);
            // Round trip through the isometry, and agreement with nalgebra's extraction.
            let iso = p.to_isometry();
            let im = iso.rotation.to_rotation_matrix().into_inner();
            assert!((im - p.rotation_matrix()).amax() < 1e-12);
            let back = Pose3::from_isometry(&iso);
            for (u, v) in p.to_array().iter().zip(back.to_array()) {
                assert!((u - v).abs() < 1e-9, "{p:?} -> {back:?}");
            }
            let (r, pi, y) = iso.rotation.euler_angles();
            assert!((r - back.roll).abs() < 1e-9);
            assert!((pi - back.pitch).abs() < 1e-9);
            assert!((y - back.yaw).abs() < 1e-9);
            let q = Point3::new(0.3, -0.2, 0.1);
            let tq = p.transform_point(&q);
            assert!((p.inverse_transform_point(&tq) - q).norm() < 1e-12);
            assert!((tq - (iso * q)).norm() < 1e-15);
        }
    }

    #[test]
    fn gimbal_lock_round_trips_the_rotation() {
        for pitch in [FRAC_PI_2, -FRAC_PI_2] {
            let p = Pose3::new(0.0, 0.0, 0.0, 0.4, pitch, -1.1).unwrap();
            let back = Pose3::from_isometry(&p.to_isometry());
            assert_eq!(back.roll, 0.0);
            assert!((back.pitch - pitch).abs() < 1e-12);
            let d = (back.rotation_matrix() - p.rotation_matrix()).amax();
            assert!(d < 1e-9, "{back:?}: {d}");
        }
    }

    #[test]
    fn errors_are_distance_and_geodesic_angle_modulo_symmetry() {
        let a = Pose3::new(1.0, 2.0, 0.5, 0.0, 0.0, 0.3).unwrap();
        let b = Pose3::new(1.0, 2.0 + 0.03, 0.5 + 0.04, 0.0, 0.0, 0.3 + PI / 2.0 + 0.01).unwrap();
        assert!((translation_error(&a, &b) - 0.05).abs() < 1e-12);
        let none = Symmetry::none();
        assert!((rotation_error(&b, &a, &none) - (PI / 2.0 + 0.01)).abs() < 1e-9);
        let c4 = Symmetry::cyclic(Vector3::z(), 4).unwrap();
        assert!((rotation_error(&b, &a, &c4) - 0.01).abs() < 1e-9);
        let c2 = Symmetry::cyclic(Vector3::new(0.0, 0.0, 2.0), 2).unwrap();
        assert!((rotation_error(&b, &a, &c2) - (PI / 2.0 - 0.01)).abs() < 1e-9);
        // A roll error is not absorbed by a symmetry about z.
        let r = Pose3::new(1.0, 2.0, 0.5, 0.05, 0.0, 0.3 + PI / 2.0).unwrap();
        assert!((rotation_error(&r, &a, &c4) - 0.05).abs() < 1e-9);
        // The angle wraps: yaw π − ε against −π + ε is 2ε apart.
        let u = Pose3::new(0.0, 0.0, 0.0, 0.0, 0.0, PI - 0.01).unwrap();
        let v = Pose3::new(0.0, 0.0, 0.0, 0.0, 0.0, -PI + 0.01).unwrap();
        assert!((rotation_error(&u, &v, &none) - 0.02).abs() < 1e-9);
    }

    #[test]
    fn bad_inputs_are_refused() {
        assert!(matches!(
            Pose3::new(0.0, f64::NAN, 0.0, 0.0, 0.0, 0.0),
            Err(DdafsError::NonFinite { name: "pose.y", .. })
        ));
        assert!(matches!(
            Pose3::from_slice(&[0.0; 5]),
            Err(DdafsError::LengthMismatch { got: 5, .. })
        ));
        assert!(Symmetry::cyclic(Vector3::zeros(), 2).is_err());
        assert!(Symmetry::cyclic(Vector3::z(), 0).is_err());
        assert!(Symmetry::cyclic(Vector3::new(f64::INFINITY, 0.0, 0.0), 2).is_err());
    }
}
