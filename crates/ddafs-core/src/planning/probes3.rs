//! S3's open-loop probes: feature points in the object's frame, each approached along the
//! inward direction of its normal, relative to the current estimate, as S2's open-loop
//! policy approaches the faces of its estimate (paper V-D.3, in 3-D).

use crate::error::{check_positive, Result};
use crate::geometry::pose3::{Isometry3, Point3, Vector3};
use crate::geometry::{Bounds, Mesh, Sweep3};
use crate::math::Real;
use crate::task::spec::FeatureSpec;

/// A feature of the mesh to probe, object frame: the probe comes in along `-normal` to
/// `point`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Feature {
    /// The point on the scene's surface (the mesh, or the plate at z = 0).
    pub point: Point3,
    /// The unit direction the probe comes from (the outward normal for a face).
    pub normal: Vector3,
}

impl Feature {
    /// The feature of a task file's `features` entry (its normal made unit).
    pub fn from_spec(f: &FeatureSpec) -> Self {
        let n = Vector3::new(f.normal[0], f.normal[1], f.normal[2]);
        Self {
            point: Point3::new(f.point[0], f.point[1], f.point[2]),
            normal: n / n.norm(),
        }
    }

    /// The probe at the estimate `iso`: from `standoff` outside the feature along its
    /// normal to `depth` inside, for a tip of `radius` (whose centre stands `radius`
    /// farther out, so that the sphere, not its centre, reaches the surface).
    pub fn probe(
        &self,
        iso: &Isometry3,
        standoff: Real,
        depth: Real,
        radius: Real,
    ) -> Result<Sweep3> {
        let a = self.point + self.normal * (standoff + radius);
        let b = self.point - self.normal * (depth - radius).max(0.0);
        Sweep3::new(iso * a, iso * b, radius)
    }
}

/// The features S3 probes when the task lists none, for `mesh` and a tip of `radius`, in
/// the order they are probed (interleaved so that each round of three constrains every
/// DOF a little):
///
/// - **sides**: the footprint's faces at half the mesh's height, where a horizontal ray
///   along the face's inward normal meets the mesh (x, y, yaw);
/// - **plate**: three points on the plate around the footprint, `radius` + 10 mm outside
///   its bounding circle at 90°, 210° and 330°, probed from above (z, roll, pitch);
/// - **top**: over the footprint's centroid and half-way to each of its vertices (at most
///   six), where a vertical ray from above meets the mesh (z, roll, pitch, and the
///   features, a groove, that tell apart poses the footprint cannot).
pub fn auto_features(mesh: &Mesh, radius: Real) -> Result<Vec<Feature>> {
    check_positive("radius", radius)?;
    let fp = mesh.footprint();
    let top = mesh.height();
    let reach = mesh.bounding_radius() + radius + 0.1;
    // Where the tip's sphere, coming along `dir` through `from`, first touches the mesh:
    // the feature point is then one radius short of the sphere's centre along the probe's
    // axis, so that the probe ([`Feature::probe`]) meets the mesh there.
    let cast = |from: Point3, dir: Vector3| -> Option<Point3> {
        let s = Sweep3::new(from, from + dir * (2.0 * reach), radius).ok()?;
        let hit = s.cast(mesh, &Isometry3::identity())?;
        (hit.travel > 0.0).then(|| hit.centre + dir * radius)
    };
    let mut sides = Vec::new();
    for face in fp.faces() {
        let mid = face.a + (face.b - face.a) * 0.5;
        let n = Vector3::new(face.normal.x, face.normal.y, 0.0);
        let from = Point3::new(mid.x, mid.y, 0.5 * top) + n * reach;
        if let Some(p) = cast(from, -n) {
            sides.push(Feature {
                point: p,
                normal: n,
            });
        }
    }
    let ring = fp.bounding_radius() + radius + 0.01;
    let plate: Vec<Feature> = [90.0, 210.0, 330.0]
        .iter()
        .map(|deg: &Real| {
            let a = deg.to_radians();
            Feature {
                point: Point3::new(ring * a.cos(), ring * a.sin(), 0.0),
                normal: Vector3::z(),
            }
        })
        .collect();
    let c = fp.centroid();
    let vs = fp.vertices();
    let stride = vs.len().div_ceil(6).max(1);
    let mut xy = vec![c];
    xy.extend(
        vs.iter()
            .step_by(stride)
            .map(|v| crate::math::Point2::new(0.5 * (c.x + v.x), 0.5 * (c.y + v.y))),
    );
    let mut tops = Vec::new();
    for q in xy {
        if let Some(p) = cast(Point3::new(q.x, q.y, top + reach), -Vector3::z()) {
            tops.push(Feature {
                point: p,
                normal: Vector3::z(),
            });
        }
    }
    let mut out = Vec::new();
    let rounds = sides.len().max(plate.len()).max(tops.len());
    for k in 0..rounds {
        for list in [&sides, &plate, &tops] {
            if let Some(f) = list.get(k) {
                out.push(*f);
            }
        }
    }
    Ok(out)
}

/// Whether the probe `s` of feature `f` (with its `standoff` and `depth`, for a tip of
/// `radius`) can run over `table`: a probe that comes down to the plate needs the plate
/// under it, the table's outline, at its start and end; one that stays more than two tip
/// radii above the plate (object frame; a side at half height) may start beyond the
/// table's edge, as an object near the edge needs.
pub fn probe_fits_table(
    f: &Feature,
    s: &Sweep3,
    standoff: Real,
    depth: Real,
    radius: Real,
    table: &Bounds,
) -> bool {
    let lowest = (f.point - f.normal * (depth - radius))
        .z
        .min((f.point + f.normal * (standoff + radius)).z);
    let on = |p: Point3| table.contains(&crate::math::Point2::new(p.x, p.y));
    lowest > 2.0 * radius || (on(s.start()) && on(s.end()))
}

/// S3's open-loop policy: the features in order, each probed at the current estimate, and
/// then again from the first.
#[derive(Clone, Debug)]
pub struct FeaturePolicy {
    features: Vec<Feature>,
    standoff: Real,
    depth: Real,
    next: usize,
}

impl FeaturePolicy {
    /// The policy over `features` (at least one) with the probes' `standoff` and `depth`
    /// (metres, positive).
    pub fn new(features: Vec<Feature>, standoff: Real, depth: Real) -> Result<Self> {
        check_positive("standoff", standoff)?;
        check_positive("depth", depth)?;
        if features.is_empty() {
            return Err(crate::error::DdafsError::InvalidArgument {
                name: "features",
                reason: "the feature policy needs at least one feature".into(),
            });
        }
        Ok(Self {
            features,
            standoff,
            depth,
            next: 0,
        })
    }

    /// The features, in probing order.
    pub fn features(&self) -> &[Feature] {
        &self.features
    }

    /// The next probe at the estimate `iso`, for a tip of `radius`, and its index: the next
    /// feature whose probe stays more than two tip radii above the plate (object frame), or
    /// else starts and ends over `table` (a plate point off the table has nothing under
    /// it); `None` if there is none.
    pub fn plan(
        &mut self,
        iso: &Isometry3,
        radius: Real,
        table: &Bounds,
    ) -> Option<(usize, Sweep3)> {
        let n = self.features.len();
        for k in 0..n {
            let i = (self.next + k) % n;
            let f = &self.features[i];
            let Ok(s) = f.probe(iso, self.standoff, self.depth, radius) else {
                continue;
            };
            if probe_fits_table(f, &s, self.standoff, self.depth, radius, table) {
                self.next = i;
                return Some((i, s));
            }
        }
        None
    }

    /// Moves on to the feature after the one last planned.
    pub fn advance(&mut self) {
        self.next = (self.next + 1) % self.features.len();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::pose3::Pose3;

    fn vblock() -> Mesh {
        Mesh::v_block(0.16, 0.10, 0.10, 0.05, 0.025, 0.03).unwrap()
    }

    #[test]
    fn auto_features_lie_on_the_scene_and_cover_every_kind() {
        let m = vblock();
        let f = auto_features(&m, 0.0125).unwrap();
        let top = m
            .vertices()
            .iter()
            .map(|v| v.z)
            .fold(Real::NEG_INFINITY, Real::max);
        assert_eq!(m.height(), top);
        // 4 sides, 3 plate points, centroid + 4 half-way points on top.
        assert_eq!(f.len(), 4 + 3 + 5, "{f:?}");
        for ft in &f {
            // The tip's sphere, one radius out along the normal, touches the scene.
            let on_plate = ft.point.z.abs() < 1e-12;
            let centre = ft.point + ft.normal * 0.0125;
            let on_mesh = (m.signed_distance(&centre) - 0.0125).abs() < 1e-6;
            assert!(on_plate || on_mesh, "{ft:?}");
            assert!((ft.normal.norm() - 1.0).abs() < 1e-12);
        }
        // The top probe half-way to a +x vertex lands in the groove (x = 0.03 ± 0.025 at
        // the top), below the top face; the one towards −x on the top face.
        let tops: Vec<_> = f
            .iter()
            .filter(|ft| ft.normal.z == 1.0 && ft.point.z > 0.0)
            .collect();
        assert!(tops
            .iter()
            .any(|ft| ft.point.z < 0.1 - 1e-3 && ft.point.x > 0.0));
        assert!(tops
            .iter()
            .any(|ft| (ft.point.z - 0.1).abs() < 1e-9 && ft.point.x < 0.0));
        // Interleaved: side, plate, top first.
        assert!(f[0].normal.z == 0.0 && f[1].point.z == 0.0 && f[2].point.z > 0.0);
    }

    #[test]
    fn probes_reach_their_feature_at_the_true_pose() {
        let m = vblock();
        let r = 0.0125;
        let truth = Pose3::new(0.3, 0.4, 0.006, 0.02, -0.03, 0.7).unwrap();
        let iso = truth.to_isometry();
        for ft in auto_features(&m, r).unwrap() {
            let s = ft.probe(&iso, 0.03, 0.03, r).unwrap();
            let expect = iso * (ft.point + ft.normal * r);
            if ft.point.z.abs() < 1e-12 {
                // The plate: the sweep's axis passes through the tip centre touching it.
                let t = (expect - s.start()).norm();
                assert!((s.at(t) - expect).norm() < 1e-9);
                continue;
            }
            let hit = s.cast(&m, &iso).expect("the probe meets the mesh");
            assert!((hit.centre - expect).norm() < 1e-6, "{ft:?}: {hit:?}");
        }
    }

    #[test]
    fn plan_skips_features_off_the_table_and_cycles() {
        let m = vblock();
        let f = auto_features(&m, 0.0125).unwrap();
        let n = f.len();
        let mut p = FeaturePolicy::new(f, 0.03, 0.03).unwrap();
        // The object at the table's corner: plate points off the table are skipped.
        let table = Bounds::new(0.0, 0.0, 0.5, 0.8).unwrap();
        let iso = Pose3::new(0.09, 0.07, 0.0, 0.0, 0.0, 0.0)
            .unwrap()
            .to_isometry();
        let mut seen = Vec::new();
        for _ in 0..n {
            let (i, s) = p.plan(&iso, 0.0125, &table).unwrap();
            let low = p.features()[i].point.z < 0.025;
            let on = |q: Point3| table.contains(&crate::math::Point2::new(q.x, q.y));
            // Probes down to the plate stay over the table; the sides may start beyond it.
            assert!(!low || (on(s.start()) && on(s.end())), "{i}: {s:?}");
            seen.push(i);
            p.advance();
        }
        assert!(seen.windows(2).all(|w| w[0] != w[1]));
        // Some plate point of the object at the corner is off the table and skipped; the
        // side facing the corner (−x, starting beyond x = 0) is not.
        let skipped: Vec<usize> = (0..n).filter(|i| !seen.contains(i)).collect();
        assert!(!skipped.is_empty());
        assert!(
            skipped
                .iter()
                .all(|&i| p.features()[i].point.z.abs() < 1e-12),
            "{skipped:?}"
        );
        assert!(seen.iter().any(|&i| p.features()[i].normal.x < -0.9));
        let far = Bounds::new(5.0, 5.0, 6.0, 6.0).unwrap();
        // On a table far away only the probes that stay above the plate remain.
        for _ in 0..n {
            let (i, _) = p.plan(&iso, 0.0125, &far).unwrap();
            assert!(p.features()[i].point.z > 0.025, "{i}");
            p.advance();
        }
        let plate_only: Vec<Feature> = p
            .features()
            .iter()
            .copied()
            .filter(|f| f.point.z.abs() < 1e-12)
            .collect();
        let mut q = FeaturePolicy::new(plate_only, 0.03, 0.03).unwrap();
        assert!(q.plan(&iso, 0.0125, &far).is_none());
        assert!(FeaturePolicy::new(Vec::new(), 0.03, 0.03).is_err());
        assert!(FeaturePolicy::new(p.features().to_vec(), 0.0, 0.03).is_err());
    }
}
