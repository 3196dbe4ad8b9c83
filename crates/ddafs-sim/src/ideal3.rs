//! The ideal sensor in 3-D: a mesh resting on a support plate over the table, the plate
//! raised and tilted with the object (the plane z = 0 of its frame, over the table's
//! outline), and guarded 3-D sweeps that stop at the first touch of either, found by a
//! parry3d sphere cast against the mesh and a closed-form cast against the plate.
//!
//! The reported contact carries Gaussian point noise (σ_P per axis) and normal noise (a
//! rotation by an angle of standard deviation σ_n about a random axis perpendicular to the
//! normal); the reported stop carries the [`StopError`] of the planar ideal sensor, in 3-D
//! (a kinematic offset per axis and the travel past the touch).

use std::sync::Arc;

use ddafs_core::geometry::pose3::{Isometry3, Point3, Pose3, Vector3};
use ddafs_core::geometry::{Mesh, Sweep3};
use ddafs_core::models::Contact3;
use ddafs_core::{Bounds, DdafsError, Observation3, Point2, Result};
use rand::Rng;
use rand_distr::{Distribution, Normal, StandardNormal};

use crate::ideal::StopError;

/// A table, and a mesh at a 6-DOF pose resting on a plate raised and tilted with it.
#[derive(Clone, Debug)]
pub struct World3 {
    table: Bounds,
    mesh: Arc<Mesh>,
    pose: Pose3,
    iso: Isometry3,
}

impl World3 {
    /// The world; every vertex of the mesh must lie over the table, and no part of the
    /// plate over the table may rise higher than 0.5 m or sink below −0.5 m (a pose no
    /// robot cell has).
    pub fn new(table: Bounds, mesh: Arc<Mesh>, pose: Pose3) -> Result<Self> {
        let pose = Pose3::new(pose.x, pose.y, pose.z, pose.roll, pose.pitch, pose.yaw)?;
        let iso = pose.to_isometry();
        for v in mesh.vertices() {
            let w = iso * v;
            if !table.contains(&Point2::new(w.x, w.y)) {
                return Err(DdafsError::InvalidArgument {
                    name: "pose",
                    reason: format!(
                        "the object at {:?} is off the table {:?}: vertex ({:.4}, {:.4}, {:.4}) lies outside",
                        pose.to_array(),
                        table.to_array(),
                        w.x,
                        w.y,
                        w.z
                    ),
                });
            }
        }
        let this = Self {
            table,
            mesh,
            pose,
            iso,
        };
        let t = table.to_array();
        for (x, y) in [(t[0], t[1]), (t[2], t[1]), (t[0], t[3]), (t[2], t[3])] {
            let h = this.plate_height(x, y);
            if h.is_nan() || h.abs() > 0.5 {
                return Err(DdafsError::InvalidArgument {
                    name: "pose",
                    reason: format!(
                        "the plate of the pose {:?} is at {h:.3} m at the table's corner ({x}, {y}); within ±0.5 m expected",
                        pose.to_array()
                    ),
                });
            }
        }
        Ok(this)
    }

    /// The table.
    pub fn table(&self) -> Bounds {
        self.table
    }

    /// The object.
    pub fn mesh(&self) -> &Arc<Mesh> {
        &self.mesh
    }

    /// Its true pose.
    pub fn pose(&self) -> Pose3 {
        self.pose
    }

    /// The plate's unit normal, table frame (the object frame's +z).
    pub fn plate_normal(&self) -> Vector3 {
        self.iso * Vector3::z()
    }

    /// The plate's height at `(x, y)` (table frame).
    pub fn plate_height(&self, x: f64, y: f64) -> f64 {
        let n = self.plate_normal();
        let o = self.iso.translation.vector;
        o.z - (n.x * (x - o.x) + n.y * (y - o.y)) / n.z
    }

    /// The first touch of a sphere of `radius` moving from `start` along `dir` (unit) for
    /// at most `len`: `(travel, centre, point, normal)`, travel 0 for a start already
    /// touching; the earlier of the mesh and the plate (over the table).
    pub fn cast(
        &self,
        start: &Point3,
        dir: &Vector3,
        len: f64,
        radius: f64,
    ) -> Result<Option<(f64, Point3, Point3, Vector3)>> {
        let mut best = None;
        if let Ok(s) = Sweep3::new(*start, start + dir * len.max(1e-12), radius) {
            if let Some(h) = s.cast(&self.mesh, &self.iso) {
                best = Some((h.travel, h.centre, h.point, h.normal));
            }
        }
        let n = self.plate_normal();
        let origin = Point3::from(self.iso.translation.vector);
        let z0 = (start - origin).dot(&n);
        let dz = dir.dot(&n);
        let t = if z0 <= radius {
            Some(0.0)
        } else if dz < 0.0 {
            Some((z0 - radius) / -dz)
        } else {
            None
        };
        // The plate covers the table's outline: a touch of its plane counts where the tip's
        // centre or the touch point is over the table; else the tip, already below the
        // plane's level, meets the plate's edge where its centre comes over the table.
        let over = |c: &Point3, p: &Point3| {
            self.table.contains(&Point2::new(c.x, c.y))
                || self.table.contains(&Point2::new(p.x, p.y))
        };
        let mut plate = None;
        if let Some(t) = t.filter(|t| *t <= len) {
            let centre = start + dir * t;
            let point = centre - n * radius;
            if over(&centre, &point) {
                plate = Some((t, centre, point, n));
            } else if let Some(t_in) = self.entry(start, dir, len).filter(|t_in| *t_in > t) {
                let centre = start + dir * t_in;
                if (centre - origin).dot(&n) <= radius {
                    plate = Some((t_in, centre, centre - n * radius, n));
                }
            }
        }
        if let Some(p) = plate {
            if best.is_none_or(|b: (f64, _, _, _)| p.0 < b.0) {
                best = Some(p);
            }
        }
        Ok(best)
    }

    /// Where the centre moving from `start` along `dir` (unit) first comes over the table
    /// within `len`, if it does (`0` if it starts over it).
    fn entry(&self, start: &Point3, dir: &Vector3, len: f64) -> Option<f64> {
        let t = self.table.to_array();
        let (lo, hi) = ([t[0], t[1]], [t[2], t[3]]);
        let (mut t0, mut t1) = (0.0f64, len);
        for k in 0..2 {
            let (s, d) = (start[k], dir[k]);
            if d.abs() < 1e-15 {
                if s < lo[k] || s > hi[k] {
                    return None;
                }
                continue;
            }
            let (mut a, mut b) = ((lo[k] - s) / d, (hi[k] - s) / d);
            if a > b {
                std::mem::swap(&mut a, &mut b);
            }
            t0 = t0.max(a);
            t1 = t1.min(b);
        }
        (t0 <= t1).then_some(t0)
    }
}

/// The ideal sensor in 3-D.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IdealSensor3 {
    /// Standard deviation of the reported point, per axis, metres.
    pub sigma_p: f64,
    /// Standard deviation of the reported normal's angle, radians.
    pub sigma_n: f64,
    /// The error of the reported stop position (the kinematic offset in all three axes).
    pub stop: StopError,
}

impl IdealSensor3 {
    /// Executes the guarded sweep `planned` in `world`.
    pub fn execute<R: Rng + ?Sized>(
        &self,
        world: &World3,
        planned: &Sweep3,
        rng: &mut R,
    ) -> Result<Observation3> {
        let s = planned.start();
        let dir = planned.direction();
        let len = planned.length();
        let r = planned.radius();
        let (e, depth) = if self.stop.is_exact() {
            (Vector3::zeros(), 0.0)
        } else {
            let k = Normal::new(0.0, self.stop.kinematic_sigma).map_err(|_| bad("kinematic"))?;
            let d = Normal::new(self.stop.depth_mean, self.stop.depth_sigma)
                .map_err(|_| bad("depth"))?;
            (
                Vector3::new(k.sample(rng), k.sample(rng), k.sample(rng)),
                d.sample(rng).max(0.0),
            )
        };
        let real_start = s + e;
        let Some((travel, _, point, normal)) = world.cast(&real_start, &dir, len, r)? else {
            return Ok(Observation3::free(*planned));
        };
        if travel <= 0.0 {
            return Ok(Observation3 {
                travelled: *planned,
                contact: None,
                blocked: true,
            });
        }
        let t = (travel + depth).min(len);
        let np = Normal::new(0.0, self.sigma_p).map_err(|_| bad("sigma_p"))?;
        let noisy = Point3::new(
            point.x + np.sample(rng),
            point.y + np.sample(rng),
            point.z + np.sample(rng),
        );
        let n = perturb_normal(&normal, self.sigma_n, rng);
        Ok(Observation3 {
            travelled: Sweep3::new(s, s + dir * t, r)?,
            contact: Some(Contact3::new(noisy, Some(n))?),
            blocked: false,
        })
    }
}

/// `n` rotated by an angle `N(0, σ²)` about a uniformly random axis perpendicular to it.
fn perturb_normal<R: Rng + ?Sized>(n: &Vector3, sigma: f64, rng: &mut R) -> Vector3 {
    let g = Vector3::new(
        rng.sample(StandardNormal),
        rng.sample(StandardNormal),
        rng.sample(StandardNormal),
    );
    let mut axis = g - n * g.dot(n);
    if axis.norm() < 1e-12 {
        axis = n.cross(&Vector3::x());
        if axis.norm() < 1e-12 {
            axis = n.cross(&Vector3::y());
        }
    }
    let angle: f64 = sigma * rng.sample::<f64, _>(StandardNormal);
    let rot =
        nalgebra::UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(axis), angle);
    (rot * n).normalize()
}

fn bad(field: &str) -> DdafsError {
    DdafsError::InvalidArgument {
        name: "stop",
        reason: format!("the stop error's {field} must be finite and non-negative"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn world() -> World3 {
        let mesh = Arc::new(Mesh::v_block(0.16, 0.10, 0.10, 0.05, 0.025, 0.03).unwrap());
        let table = Bounds::new(0.0, 0.0, 0.5, 0.8).unwrap();
        let pose = Pose3::new(0.25, 0.4, 0.008, 0.04, -0.03, 0.6).unwrap();
        World3::new(table, mesh, pose).unwrap()
    }

    #[test]
    fn the_plate_passes_through_the_object_origin_along_its_frame() {
        let w = world();
        assert!((w.plate_height(0.25, 0.4) - 0.008).abs() < 1e-12);
        // A point of the object frame's z = 0 plane lies on the plate.
        let iso = w.pose().to_isometry();
        let p = iso * Point3::new(0.2, -0.1, 0.0);
        assert!((w.plate_height(p.x, p.y) - p.z).abs() < 1e-12);
    }

    #[test]
    fn exact_sensor_stops_on_the_plate_and_on_the_mesh() {
        let w = world();
        let exact = IdealSensor3 {
            sigma_p: 1e-9,
            sigma_n: 1e-9,
            stop: StopError::exact(),
        };
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let r = 0.0125;
        // Straight down onto the plate far from the object.
        let (x, y) = (0.05, 0.05);
        let s = Sweep3::new(Point3::new(x, y, 0.2), Point3::new(x, y, -0.2), r).unwrap();
        let o = exact.execute(&w, &s, &mut rng).unwrap();
        let c = o.contact.expect("the plate");
        assert!((c.point().z - w.plate_height(c.point().x, c.point().y)).abs() < 1e-6);
        assert!((c.normal().unwrap() - w.plate_normal()).norm() < 1e-6);
        let stop = o.travelled.end();
        assert!((stop.z - (w.plate_height(x, y) + r / w.plate_normal().z)).abs() < 1e-6);
        // Straight down onto the object's top: stops above the plate, on the mesh.
        let top = w.pose().to_isometry() * Point3::new(-0.05, 0.0, 0.1);
        let s = Sweep3::new(top + Vector3::z() * 0.1, top - Vector3::z() * 0.1, r).unwrap();
        let o = exact.execute(&w, &s, &mut rng).unwrap();
        let c = o.contact.unwrap();
        assert!(
            (c.point() - top).norm() < 2e-3,
            "{:?} vs {top:?}",
            c.point()
        );
        // Off the table's edge, nothing under the tip.
        let s = Sweep3::new(Point3::new(-0.1, 0.4, 0.2), Point3::new(-0.1, 0.4, -0.2), r).unwrap();
        assert!(exact.execute(&w, &s, &mut rng).unwrap().contact.is_none());
        // A start inside the plate is blocked.
        let s = Sweep3::new(Point3::new(x, y, -0.1), Point3::new(x, y, 0.1), r).unwrap();
        assert!(exact.execute(&w, &s, &mut rng).unwrap().blocked);
    }

    #[test]
    fn a_pose_off_the_table_is_refused_with_the_vertex() {
        let mesh = Arc::new(Mesh::cuboid(0.1, 0.1, 0.1).unwrap());
        let table = Bounds::new(0.0, 0.0, 0.5, 0.8).unwrap();
        let e = World3::new(
            table,
            mesh,
            Pose3::new(0.02, 0.4, 0.0, 0.0, 0.0, 0.0).unwrap(),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("off the table"), "{e}");
    }
}
