//! The ideal sensor in 3-D: a mesh resting on a support plate over the table, the plate
//! raised and tilted with the object (the plane z = 0 of its frame, over the table's
//! outline), the table a solid under the plate with vertical sides, and guarded 3-D sweeps
//! that stop at the first touch of either, found by a parry3d sphere cast against the mesh
//! and closed-form casts against the plate and the table's sides, edges and corners.
//!
//! **Frames.** The table stands at a planar pose in the robot frame
//! ([`World3::with_table_pose`]; the identity by default): a robot-frame point is
//! `table_pose ∘ p_table` (a rotation about the robot's z axis by the pose's yaw, then its
//! translation). The object's pose and the table's outline are given in the table frame;
//! every point, direction and normal a sweep takes or reports is in the robot frame. With
//! the identity table pose no transform is applied at all, so the results are bit for bit
//! those of the unplaced table.
//!
//! The reported contact carries Gaussian point noise (σ_P per axis) and normal noise (a
//! rotation by an angle of standard deviation σ_n about a random axis perpendicular to the
//! normal); the reported stop carries the [`StopError`] of the planar ideal sensor, in 3-D
//! (a kinematic offset per axis and the travel past the touch).

use std::sync::Arc;

use ddafs_core::geometry::pose3::{Isometry3, Point3, Pose3, UnitQuaternion, Vector3};
use ddafs_core::geometry::{Mesh, Sweep3};
use ddafs_core::models::Contact3;
use ddafs_core::{Bounds, DdafsError, Observation3, Point2, Pose2, Result};
use rand::Rng;
use rand_distr::{Distribution, Normal, StandardNormal};

use crate::ideal::StopError;

/// How far the table's solid reaches below the lowest corner of its plate, metres: the
/// table is the solid over its outline from the plate down to this far below the plate's
/// lowest corner, with vertical sides (table-frame z) at the outline's four edges.
pub const TABLE_DEPTH: f64 = 0.3;

/// A first touch of a moving sphere: `(travel, centre, point, normal)`.
pub type CastHit = (f64, Point3, Point3, Vector3);

/// The isometry of a planar table pose: table frame to robot frame, a rotation about z by
/// the pose's yaw, then the translation `(x, y, 0)`.
pub fn table_isometry(table_pose: &Pose2) -> Isometry3 {
    Isometry3::from_parts(
        nalgebra::Translation3::new(table_pose.x, table_pose.y, 0.0),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), table_pose.yaw),
    )
}

/// The pose `pose` (table frame) of an object on a table at `table_pose`, in the robot
/// frame: the isometries composed (`table_pose ∘ pose`) and converted back with
/// [`Pose3::from_isometry`] (roll and pitch stay the table-frame ones, the yaw gains the
/// table's, wrapped to (−π, π]). The identity table pose (all three zero) returns `pose`
/// itself, bit for bit.
pub fn pose_in_robot_frame(table_pose: &Pose2, pose: &Pose3) -> Pose3 {
    if is_identity(table_pose) {
        return *pose;
    }
    Pose3::from_isometry(&(table_isometry(table_pose) * pose.to_isometry()))
}

fn is_identity(p: &Pose2) -> bool {
    p.x == 0.0 && p.y == 0.0 && p.yaw == 0.0
}

/// A table, and a mesh at a 6-DOF pose resting on a plate raised and tilted with it; the
/// table at a planar pose in the robot frame.
#[derive(Clone, Debug)]
pub struct World3 {
    table: Bounds,
    mesh: Arc<Mesh>,
    pose: Pose3,
    iso: Isometry3,
    table_pose: Pose2,
    /// The table frame in the robot frame; `None` for the identity (no transform applied).
    placed: Option<Isometry3>,
}

impl World3 {
    /// The world, its table at the identity pose in the robot frame (see
    /// [`World3::with_table_pose`]); every vertex of the mesh must lie over the table, and
    /// no part of the plate over the table may rise higher than 0.5 m or sink below
    /// −0.5 m (a pose no robot cell has). `pose` and `table` are in the table frame.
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
            table_pose: Pose2::default(),
            placed: None,
        };
        let t = table.to_array();
        for (x, y) in [(t[0], t[1]), (t[2], t[1]), (t[0], t[3]), (t[2], t[3])] {
            let h = this.plate_height_table(x, y);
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

    /// The world with its table at `pose` in the robot frame: a robot-frame point is
    /// `pose ∘ p_table` (the rotation about z by `pose.yaw`, then the translation). Errors:
    /// a non-finite coordinate, named `table_pose.x`, `table_pose.y` or `table_pose.yaw`.
    pub fn with_table_pose(mut self, pose: Pose2) -> Result<Self> {
        for (name, v) in [
            ("table_pose.x", pose.x),
            ("table_pose.y", pose.y),
            ("table_pose.yaw", pose.yaw),
        ] {
            ddafs_core::error::check_finite(name, v)?;
        }
        self.table_pose = pose;
        self.placed = (!is_identity(&pose)).then(|| table_isometry(&pose));
        Ok(self)
    }

    /// The table's pose in the robot frame (the identity unless set by
    /// [`World3::with_table_pose`]).
    pub fn table_pose(&self) -> Pose2 {
        self.table_pose
    }

    /// The table frame in the robot frame, as an isometry ([`table_isometry`]).
    pub fn table_isometry(&self) -> Isometry3 {
        self.placed.unwrap_or_else(Isometry3::identity)
    }

    /// The table frame in the robot frame, `None` for the identity.
    pub(crate) fn placement(&self) -> Option<&Isometry3> {
        self.placed.as_ref()
    }

    /// The table's outline, table frame.
    pub fn table(&self) -> Bounds {
        self.table
    }

    /// The object.
    pub fn mesh(&self) -> &Arc<Mesh> {
        &self.mesh
    }

    /// Its true pose, table frame.
    pub fn pose(&self) -> Pose3 {
        self.pose
    }

    /// Its true pose, robot frame ([`pose_in_robot_frame`]).
    pub fn pose_robot(&self) -> Pose3 {
        pose_in_robot_frame(&self.table_pose, &self.pose)
    }

    /// The plate's unit normal (the object frame's +z), robot frame.
    pub fn plate_normal(&self) -> Vector3 {
        match &self.placed {
            None => self.plate_normal_table(),
            Some(p) => p * self.plate_normal_table(),
        }
    }

    /// The plate's unit normal, table frame.
    pub fn plate_normal_table(&self) -> Vector3 {
        self.iso * Vector3::z()
    }

    /// The height of the plate's plane over the robot-frame point `(x, y)` (the robot's
    /// and the table's z axes coincide).
    pub fn plate_height(&self, x: f64, y: f64) -> f64 {
        match &self.placed {
            None => self.plate_height_table(x, y),
            Some(p) => {
                let q = p.inverse_transform_point(&Point3::new(x, y, 0.0));
                self.plate_height_table(q.x, q.y)
            }
        }
    }

    /// The plate's height at the table-frame point `(x, y)`.
    pub fn plate_height_table(&self, x: f64, y: f64) -> f64 {
        let n = self.plate_normal_table();
        let o = self.iso.translation.vector;
        o.z - (n.x * (x - o.x) + n.y * (y - o.y)) / n.z
    }

    /// The table-frame height of the table's flat bottom: [`TABLE_DEPTH`] below the
    /// plate's lowest corner.
    pub fn table_bottom(&self) -> f64 {
        let t = self.table.to_array();
        [(t[0], t[1]), (t[2], t[1]), (t[0], t[3]), (t[2], t[3])]
            .iter()
            .map(|&(x, y)| self.plate_height_table(x, y))
            .fold(f64::INFINITY, f64::min)
            - TABLE_DEPTH
    }

    /// The first touch of a sphere of `radius` moving from `start` along `dir` (unit) for
    /// at most `len`: `(travel, centre, point, normal)`, travel 0 for a start already
    /// touching; the earliest of the mesh, the plate (the table's top) and the table's
    /// sides, edges and corners. Everything in the robot frame.
    pub fn cast(
        &self,
        start: &Point3,
        dir: &Vector3,
        len: f64,
        radius: f64,
    ) -> Result<Option<CastHit>> {
        match &self.placed {
            None => self.cast_table(start, dir, len, radius),
            Some(p) => {
                let s = p.inverse_transform_point(start);
                let d = p.inverse_transform_vector(dir);
                Ok(self
                    .cast_table(&s, &d, len, radius)?
                    .map(|(t, c, q, n)| (t, p * c, p * q, p * n)))
            }
        }
    }

    /// [`World3::cast`] in the table frame.
    fn cast_table(
        &self,
        start: &Point3,
        dir: &Vector3,
        len: f64,
        radius: f64,
    ) -> Result<Option<CastHit>> {
        let mut best = None;
        if let Ok(s) = Sweep3::new(*start, start + dir * len.max(1e-12), radius) {
            if let Some(h) = s.cast(&self.mesh, &self.iso) {
                best = Some((h.travel, h.centre, h.point, h.normal));
            }
        }
        let n = self.plate_normal_table();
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
        // centre or the touch point is over the table. Elsewhere the tip, clear of the
        // plane until then, may meet the table's sides, edges or corners later (never
        // sooner: the table lies under the plane).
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
            } else {
                plate = self.solid_cast(start, dir, len, radius);
            }
        }
        if let Some(p) = plate {
            if best.is_none_or(|b: CastHit| p.0 < b.0) {
                best = Some(p);
            }
        }
        Ok(best)
    }

    /// The table solid's eight corners, table frame: the top ones (on the plate) at
    /// `i + 2 j` for `(x_i, y_j)`, the bottom ones at `4 + i + 2 j`.
    fn corners(&self) -> [Point3; 8] {
        let t = self.table.to_array();
        let (xs, ys) = ([t[0], t[2]], [t[1], t[3]]);
        let zb = self.table_bottom();
        std::array::from_fn(|k| {
            let (i, j) = (k & 1, (k >> 1) & 1);
            let (x, y) = (xs[i], ys[j]);
            let z = if k < 4 {
                self.plate_height_table(x, y)
            } else {
                zb
            };
            Point3::new(x, y, z)
        })
    }

    /// The solid's twelve edges as pairs of corner indices ([`World3::corners`]).
    const EDGES: [(usize, usize); 12] = [
        (0, 1),
        (2, 3),
        (0, 2),
        (1, 3),
        (4, 5),
        (6, 7),
        (4, 6),
        (5, 7),
        (0, 4),
        (1, 5),
        (2, 6),
        (3, 7),
    ];

    /// The solid's six faces: `(outward unit normal, a point of its plane)`, table frame;
    /// [`World3::in_face`] says whether a point of the plane lies on the face.
    fn faces(&self) -> [(Vector3, Point3); 6] {
        let t = self.table.to_array();
        let zb = self.table_bottom();
        [
            (-Vector3::x(), Point3::new(t[0], 0.0, 0.0)),
            (Vector3::x(), Point3::new(t[2], 0.0, 0.0)),
            (-Vector3::y(), Point3::new(0.0, t[1], 0.0)),
            (Vector3::y(), Point3::new(0.0, t[3], 0.0)),
            (
                self.plate_normal_table(),
                Point3::from(self.iso.translation.vector),
            ),
            (-Vector3::z(), Point3::new(0.0, 0.0, zb)),
        ]
    }

    /// Whether `q`, a point of face `k`'s plane ([`World3::faces`]), lies on the face.
    fn in_face(&self, k: usize, q: &Point3) -> bool {
        let t = self.table.to_array();
        let zb = self.table_bottom();
        let within = |v: f64, lo: f64, hi: f64| v >= lo && v <= hi;
        match k {
            0 | 1 => {
                let x = if k == 0 { t[0] } else { t[2] };
                within(q.y, t[1], t[3]) && within(q.z, zb, self.plate_height_table(x, q.y))
            }
            2 | 3 => {
                let y = if k == 2 { t[1] } else { t[3] };
                within(q.x, t[0], t[2]) && within(q.z, zb, self.plate_height_table(q.x, y))
            }
            _ => self.table.contains(&Point2::new(q.x, q.y)),
        }
    }

    /// The table solid's closest point to `p` (table frame, a point outside the solid):
    /// `(point, outward unit normal there, distance)`.
    pub(crate) fn solid_closest(&self, p: &Point3) -> (Point3, Vector3, f64) {
        let mut best: Option<(Point3, Vector3, f64)> = None;
        let mut take = |q: Point3, n: Vector3, d: f64| {
            if best.is_none_or(|b| d < b.2) {
                best = Some((q, n, d));
            }
        };
        for (k, (n, o)) in self.faces().iter().enumerate() {
            let h = (p - o).dot(n);
            let q = p - n * h;
            if self.in_face(k, &q) {
                take(q, *n, h.abs());
            }
        }
        let c = self.corners();
        for (a, b) in Self::EDGES {
            let (a, b) = (c[a], c[b]);
            let e = b - a;
            let u = ((p - a).dot(&e) / e.norm_squared()).clamp(0.0, 1.0);
            let q = a + e * u;
            let d = (p - q).norm();
            let n = if d > 1e-12 { (p - q) / d } else { Vector3::z() };
            take(q, n, d);
        }
        let (q, n, d) = best.unwrap_or((*p, Vector3::z(), 0.0));
        // The direction to a point off the surface is the outward normal there.
        let n = if d > 1e-12 { (p - q) / d } else { n };
        (q, n, d)
    }

    /// The first touch of the sphere with the table solid (its sides, edges, corners and
    /// bottom; the top face too, exactly), table frame, for a start outside the solid.
    fn solid_cast(&self, start: &Point3, dir: &Vector3, len: f64, r: f64) -> Option<CastHit> {
        let (q0, n0, d0) = self.solid_closest(start);
        if d0 <= r {
            return Some((0.0, *start, q0, n0));
        }
        let mut best: Option<(f64, Point3)> = None;
        let mut take = |t: f64, q: Point3| {
            if (0.0..=len).contains(&t) && best.is_none_or(|b| t < b.0) {
                best = Some((t, q));
            }
        };
        for (k, (n, o)) in self.faces().iter().enumerate() {
            let dn = dir.dot(n);
            let h = (start - o).dot(n);
            if dn < 0.0 && h > r {
                let t = (h - r) / -dn;
                let q = start + dir * t - n * r;
                if self.in_face(k, &q) {
                    take(t, q);
                }
            }
        }
        let c = self.corners();
        for (a, b) in Self::EDGES {
            let (a, b) = (c[a], c[b]);
            let l = (b - a).norm();
            let e = (b - a) / l;
            let w = start - a;
            let dp = dir - e * dir.dot(&e);
            let wp = w - e * w.dot(&e);
            let aa = dp.norm_squared();
            let bb = wp.dot(&dp);
            let cc = wp.norm_squared() - r * r;
            let disc = bb * bb - aa * cc;
            if aa < 1e-18 || cc <= 0.0 || disc < 0.0 {
                continue;
            }
            let t = (-bb - disc.sqrt()) / aa;
            let u = (w + dir * t).dot(&e);
            if (0.0..=l).contains(&u) {
                take(t, a + e * u);
            }
        }
        for v in c {
            let w = start - v;
            let bb = w.dot(dir);
            let cc = w.norm_squared() - r * r;
            let disc = bb * bb - cc;
            if cc > 0.0 && disc >= 0.0 {
                take(-bb - disc.sqrt(), v);
            }
        }
        best.map(|(t, q)| {
            let centre = start + dir * t;
            let n = (centre - q).normalize();
            (t, centre, q, n)
        })
    }

    /// The table's contact with a tip of `radius` centred at `c` (table frame) beside the
    /// table (its centre not over the outline): `(depth, outward normal, witness point)`
    /// when it presses into a side, an edge or a corner.
    pub(crate) fn side_contact(&self, c: &Point3, radius: f64) -> Option<(f64, Vector3, Point3)> {
        let (q, n, d) = self.solid_closest(c);
        (d < radius).then_some((radius - d, n, q))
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
    /// Executes the guarded sweep `planned` (robot frame) in `world`: the observation's
    /// sweep and contact are in the robot frame too, the kinematic offset and the point
    /// noise drawn along the robot's axes.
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
