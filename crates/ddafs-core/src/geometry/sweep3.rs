//! A guarded sweep in space, the 6-DOF twin of [`Sweep`](crate::geometry::Sweep): the
//! spherical tip's centre moves in a straight line from `start` to `end`, sweeping a capsule.
//! Horizontal at any height, vertical (probing down onto a top face) or slanted.

use parry3d_f64::query::{self, ClosestPoints, ShapeCastOptions};
use parry3d_f64::shape::{Ball, Segment};

use crate::error::{check_finite, check_positive, DdafsError, Result};
use crate::geometry::mesh::Mesh;
use crate::geometry::pose3::{Isometry3, Point3, Vector3};
use crate::math::Real;

/// A 3-D guarded sweep of a spherical tip: segment `start → end` (table frame), tip radius `r`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sweep3 {
    start: Point3,
    end: Point3,
    radius: Real,
}

/// Where a sphere cast along a sweep first touches the mesh.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SweepHit {
    /// Distance travelled by the tip's centre before it touches, in metres (0: blocked at
    /// the start).
    pub travel: Real,
    /// The tip's centre when it touches, table frame.
    pub centre: Point3,
    /// The touching point on the mesh's surface, table frame.
    pub point: Point3,
    /// The mesh's outward unit normal at that point, table frame.
    pub normal: Vector3,
}

impl Sweep3 {
    /// A sweep from `start` to `end` with tip radius `radius`. Errors: non-finite
    /// coordinates, a non-positive radius, coincident ends.
    pub fn new(start: Point3, end: Point3, radius: Real) -> Result<Self> {
        for (name, v) in [
            ("sweep.start.x", start.x),
            ("sweep.start.y", start.y),
            ("sweep.start.z", start.z),
            ("sweep.end.x", end.x),
            ("sweep.end.y", end.y),
            ("sweep.end.z", end.z),
        ] {
            check_finite(name, v)?;
        }
        check_positive("sweep.radius", radius)?;
        let len = (end - start).norm();
        if !(len > 0.0 && len.is_finite()) {
            return Err(DdafsError::InvalidArgument {
                name: "sweep",
                reason: format!(
                    "start and end must differ and be a finite distance apart, got length {len}"
                ),
            });
        }
        Ok(Self { start, end, radius })
    }

    /// The tip centre's start, table frame.
    pub fn start(&self) -> Point3 {
        self.start
    }

    /// The tip centre's end, table frame.
    pub fn end(&self) -> Point3 {
        self.end
    }

    /// The tip radius r.
    pub fn radius(&self) -> Real {
        self.radius
    }

    /// The sweep's length, in metres.
    pub fn length(&self) -> Real {
        (self.end - self.start).norm()
    }

    /// The unit direction of travel.
    pub fn direction(&self) -> Vector3 {
        (self.end - self.start) / self.length()
    }

    /// The point `travel` metres along the sweep from its start.
    pub fn at(&self, travel: Real) -> Point3 {
        self.start + self.direction() * travel
    }

    /// The same sweep cut at `travel` metres from its start (at least a micrometre long).
    pub fn truncated(&self, travel: Real) -> Self {
        let t = travel.clamp(1e-6f64.min(self.length()), self.length());
        Self {
            end: self.at(t),
            ..*self
        }
    }

    /// The axis segment in the object frame of a mesh at pose `iso`.
    pub fn local_segment(&self, iso: &Isometry3) -> Segment {
        Segment::new(
            iso.inverse_transform_point(&self.start),
            iso.inverse_transform_point(&self.end),
        )
    }

    /// The ideal sensor: casts the tip's sphere along the sweep against `mesh` at pose `iso`
    /// (parry3d's time of impact) and returns the first touch, or `None` if the sweep runs to
    /// its end freely. A start whose sphere already overlaps the mesh is a hit at travel 0
    /// (a blocked start).
    pub fn cast(&self, mesh: &Mesh, iso: &Isometry3) -> Option<SweepHit> {
        let s_local = iso.inverse_transform_point(&self.start);
        let sp0 = mesh.project(&s_local);
        if sp0.signed_distance <= self.radius {
            let normal = surface_normal(mesh, &s_local, &sp0.point, sp0.signed_distance);
            return Some(SweepHit {
                travel: 0.0,
                centre: self.start,
                point: iso * sp0.point,
                normal: iso * normal,
            });
        }
        let len = self.length();
        let dir_local = iso.inverse_transform_vector(&self.direction());
        let ball = Ball::new(self.radius);
        let start_iso = Isometry3::translation(s_local.x, s_local.y, s_local.z);
        let hit = query::cast_shapes(
            &start_iso,
            &dir_local,
            &ball,
            &Isometry3::identity(),
            &Vector3::zeros(),
            mesh.trimesh(),
            ShapeCastOptions::with_max_time_of_impact(len),
        )
        .ok()
        .flatten()?;
        let travel = hit.time_of_impact.clamp(0.0, len);
        let centre_local = s_local + dir_local * travel;
        let sp = mesh.project(&centre_local);
        let normal = surface_normal(mesh, &centre_local, &sp.point, sp.signed_distance);
        Some(SweepHit {
            travel,
            centre: self.at(travel),
            point: iso * sp.point,
            normal: iso * normal,
        })
    }

    /// Where along the sweep the tip's sphere first touches `mesh` at pose `iso`, the time
    /// of impact alone (what [`cast`](Self::cast) finds, without the touch's point and
    /// normal): `Some(0)` for a start already touching, `None` for a free sweep.
    pub fn time_of_impact(&self, mesh: &Mesh, iso: &Isometry3) -> Option<Real> {
        let s_local = iso.inverse_transform_point(&self.start);
        if mesh.project(&s_local).signed_distance <= self.radius {
            return Some(0.0);
        }
        let len = self.length();
        let dir_local = iso.inverse_transform_vector(&self.direction());
        let start_iso = Isometry3::translation(s_local.x, s_local.y, s_local.z);
        query::cast_shapes(
            &start_iso,
            &dir_local,
            &Ball::new(self.radius),
            &Isometry3::identity(),
            &Vector3::zeros(),
            mesh.trimesh(),
            ShapeCastOptions::with_max_time_of_impact(len),
        )
        .ok()
        .flatten()
        .map(|h| h.time_of_impact.clamp(0.0, len))
    }

    /// Whether the capsule's axis passes within `radius` of the mesh's surface, or inside
    /// it, at pose `iso`: `min_{s ∈ axis} sd(s) ≤ r`.
    pub fn touches(&self, mesh: &Mesh, iso: &Isometry3) -> bool {
        let seg = self.local_segment(iso);
        match query::closest_points(
            &Isometry3::identity(),
            &seg,
            &Isometry3::identity(),
            mesh.trimesh(),
            self.radius,
        ) {
            Ok(ClosestPoints::Disjoint) => mesh.contains(&seg.a),
            _ => true,
        }
    }
}

/// The outward normal at the surface point `q` closest to `p`: along `p − q` outside, the
/// face normal (or the feature's mean normal) when `p` is on or inside the surface.
fn surface_normal(mesh: &Mesh, p: &Point3, q: &Point3, sd: Real) -> Vector3 {
    let d = p - q;
    if sd > 1e-12 && d.norm() > 1e-12 {
        return d / d.norm();
    }
    let sp = mesh.project(p);
    let s: Vector3 = mesh.feature_normals(sp.feature).iter().sum();
    if s.norm() > 1e-12 {
        s / s.norm()
    } else {
        Vector3::z()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::pose3::Pose3;

    #[test]
    fn sphere_cast_hits_faces_edges_and_misses() {
        let m = Mesh::cuboid(0.2, 0.1, 0.05).unwrap();
        let pose = Pose3::new(0.5, 0.4, 0.0, 0.0, 0.0, 0.0).unwrap();
        let iso = pose.to_isometry();
        // Horizontal, at mid height, along +x: touches the −x face at x = 0.4 − r.
        let r = 0.01;
        let s = Sweep3::new(Point3::new(0.0, 0.4, 0.02), Point3::new(1.0, 0.4, 0.02), r).unwrap();
        let h = s.cast(&m, &iso).unwrap();
        assert!((h.travel - (0.4 - r)).abs() < 1e-9, "{h:?}");
        assert!((h.normal - Vector3::new(-1.0, 0.0, 0.0)).norm() < 1e-9);
        assert!((h.point - Point3::new(0.4, 0.4, 0.02)).norm() < 1e-9);
        // Vertical, probing down onto the top face.
        let v = Sweep3::new(
            Point3::new(0.45, 0.42, 0.3),
            Point3::new(0.45, 0.42, 0.0),
            r,
        )
        .unwrap();
        let h = v.cast(&m, &iso).unwrap();
        assert!((h.centre.z - (0.05 + r)).abs() < 1e-9, "{h:?}");
        assert!((h.normal - Vector3::z()).norm() < 1e-9);
        // Above the box: misses.
        let over =
            Sweep3::new(Point3::new(0.0, 0.4, 0.07), Point3::new(1.0, 0.4, 0.07), r).unwrap();
        assert!(over.cast(&m, &iso).is_none());
        assert!(!over.touches(&m, &iso));
        // Grazing the top edge, the sphere meets it when its centre is r from the edge.
        let z = 0.05 + 0.5 * r;
        let g = Sweep3::new(Point3::new(0.0, 0.4, z), Point3::new(1.0, 0.4, z), r).unwrap();
        let h = g.cast(&m, &iso).unwrap();
        let dx = (r * r - (0.5 * r) * (0.5 * r)).sqrt();
        assert!((h.travel - (0.4 - dx)).abs() < 1e-7, "{h:?}");
        assert!(g.touches(&m, &iso));
        // Blocked at the start.
        let b = Sweep3::new(
            Point3::new(0.5, 0.4, 0.055),
            Point3::new(1.0, 0.4, 0.055),
            r,
        )
        .unwrap();
        assert_eq!(b.cast(&m, &iso).unwrap().travel, 0.0);
        // Rotated and tilted: the hit lies on the surface, r from the centre.
        let tilted = Pose3::new(0.5, 0.4, 0.01, 0.05, -0.04, 0.7)
            .unwrap()
            .to_isometry();
        let h = s.cast(&m, &tilted).unwrap();
        let local = tilted.inverse_transform_point(&h.centre);
        assert!((m.signed_distance(&local) - r).abs() < 1e-7);
        assert!((h.centre - h.point).norm() - r < 1e-7);
    }

    #[test]
    fn sphere_cast_enters_the_groove_of_a_non_convex_part() {
        // V-block: groove 30 mm wide at the top, 15 mm deep, centred at x = 15 mm.
        let m = Mesh::v_block(0.1, 0.05, 0.04, 0.03, 0.015, 0.015).unwrap();
        let iso = Isometry3::identity();
        let r = 0.003;
        let down = Sweep3::new(
            Point3::new(0.015, 0.0, 0.2),
            Point3::new(0.015, 0.0, 0.0),
            r,
        )
        .unwrap();
        let h = down.cast(&m, &iso).unwrap();
        // The groove's walls slope at atan(15/15) = 45°: the sphere rests r·√2 above the apex.
        let want = 0.04 - 0.015 + r * 2f64.sqrt();
        assert!((h.centre.z - want).abs() < 1e-7, "{h:?} {want}");
        // Beside the groove, it lands on the top face.
        let top = Sweep3::new(
            Point3::new(-0.03, 0.0, 0.2),
            Point3::new(-0.03, 0.0, 0.0),
            r,
        )
        .unwrap();
        assert!((top.cast(&m, &iso).unwrap().centre.z - (0.04 + r)).abs() < 1e-9);
    }

    #[test]
    fn bad_sweeps_are_refused() {
        let p = Point3::new(0.0, 0.0, 0.0);
        assert!(Sweep3::new(p, p, 0.01).is_err());
        assert!(Sweep3::new(p, Point3::new(1.0, 0.0, 0.0), 0.0).is_err());
        assert!(Sweep3::new(p, Point3::new(f64::NAN, 0.0, 0.0), 0.01).is_err());
        assert!(Sweep3::new(p, Point3::new(1e150, 0.0, 0.0), 0.01).is_ok());
        assert!(Sweep3::new(p, Point3::new(f64::MAX, 0.0, 0.0), 0.01).is_err());
        assert!(Sweep3::new(
            Point3::new(-f64::MAX, 0.0, 0.0),
            Point3::new(f64::MAX, 0.0, 0.0),
            0.01
        )
        .is_err());
    }
}
