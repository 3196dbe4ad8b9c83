//! S3's contact model: a measured 3-D contact point and normal against a [`Mesh`] at a 6-DOF
//! pose (Eq. 14–15 in 3-D), and the stop-position term. The spatial twin of
//! [`contact`](crate::models::contact).

use std::f64::consts::PI;

use crate::error::{check_finite, check_positive, DdafsError, Result};
use crate::geometry::pose3::{Isometry3, Point3, Vector3};
use crate::geometry::Mesh;
use crate::math::Real;

/// A measured 3-D contact: the point p_C and, if the sensor gives one, the unit normal n_C
/// (pointing out of the object, towards the tip), table frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Contact3 {
    point: Point3,
    normal: Option<Vector3>,
}

impl Contact3 {
    /// A contact at `point` with an optional normal, normalised here. Errors on non-finite
    /// values and a zero-length normal.
    pub fn new(point: Point3, normal: Option<Vector3>) -> Result<Self> {
        check_finite("contact.point.x", point.x)?;
        check_finite("contact.point.y", point.y)?;
        check_finite("contact.point.z", point.z)?;
        let normal = match normal {
            None => None,
            Some(n) => {
                check_finite("contact.normal.x", n.x)?;
                check_finite("contact.normal.y", n.y)?;
                check_finite("contact.normal.z", n.z)?;
                let m = n.amax();
                if m <= 0.0 {
                    return Err(DdafsError::ZeroNormal { x: n.x, y: n.y });
                }
                let u = n / m;
                Some(u / u.norm())
            }
        };
        Ok(Self { point, normal })
    }

    /// A contact whose `normal` is already a unit vector, kept bit for bit (not normalised
    /// again): a recorded contact replayed exactly as the estimator first saw it. Errors on
    /// non-finite values and a normal whose length is not 1 within 1e-9
    /// ([`check_contact3`](crate::checkpoint::check_contact3)).
    pub fn with_unit_normal(point: Point3, normal: Option<Vector3>) -> Result<Self> {
        let c = Self { point, normal };
        crate::checkpoint::check_contact3(&c)?;
        Ok(c)
    }

    /// A contact with `normal` kept bit for bit (not normalised again), for a checkpoint's
    /// replay: the caller checks it ([`check_contact3`](crate::checkpoint::check_contact3)).
    pub(crate) fn from_stored(point: Point3, normal: Option<Vector3>) -> Self {
        Self { point, normal }
    }

    /// The measured contact point p_C, table frame.
    pub fn point(&self) -> Point3 {
        self.point
    }

    /// The measured unit normal n_C, if any.
    pub fn normal(&self) -> Option<Vector3> {
        self.normal
    }
}

/// Eq. 14–15 in 3-D, with noise levels σ_P (point) and σ_n (normal):
///
/// `P(C | q) = N(Δ_c; 0, σ_P²) · N(Δ_n; 0, σ_n²)`, where, in the object frame at pose q,
/// Δ_c is the distance from p_C to the mesh's surface (the magnitude of its signed distance)
/// and Δ_n the angle from n_C to the normal cone of the closest feature (face, edge or
/// vertex; [`Mesh::normal_cone_angle`]). The closest feature is Eq. 15's `max_f` taken as a
/// hard assignment, as S2 does. Without a measured normal the point term stands alone.
/// Densities include their Gaussian normalising constants.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactModel3 {
    sigma_p: Real,
    sigma_n: Real,
    stop_sigma: Option<Real>,
    joint: bool,
}

impl ContactModel3 {
    /// The model with σ_P (metres) and σ_n (radians); both must be positive.
    pub fn new(sigma_p: Real, sigma_n: Real) -> Result<Self> {
        Ok(Self {
            sigma_p: check_positive("sigma_p", sigma_p)?,
            sigma_n: check_positive("sigma_n", sigma_n)?,
            stop_sigma: None,
            joint: false,
        })
    }

    /// With Eq. 15's maximum over faces of the joint point–normal likelihood: besides the
    /// closest feature (with its normal cone), every triangle within `|d_closest| + 4 σ_P`
    /// of the point is scored by its distance and its face normal, and the best score
    /// counts. Without it (the default), the closest feature alone is scored, which near an
    /// edge judges a noisy point by the wrong face's normal.
    pub fn with_joint_faces(mut self, joint: bool) -> Self {
        self.joint = joint;
        self
    }

    /// Whether Eq. 15's joint maximum over faces is on ([`with_joint_faces`](Self::with_joint_faces)).
    pub fn joint_faces(&self) -> bool {
        self.joint
    }

    /// With a stop-position term of standard deviation `sigma` (metres): the tip that stopped
    /// has its centre one tip radius from the surface, as S2's `stop_sigma`.
    pub fn with_stop_sigma(mut self, sigma: Option<Real>) -> Result<Self> {
        if let Some(s) = sigma {
            check_positive("stop_sigma", s)?;
        }
        self.stop_sigma = sigma;
        Ok(self)
    }

    /// σ_P, metres.
    pub fn sigma_p(&self) -> Real {
        self.sigma_p
    }

    /// σ_n, radians.
    pub fn sigma_n(&self) -> Real {
        self.sigma_n
    }

    /// The stop-position σ, if set.
    pub fn stop_sigma(&self) -> Option<Real> {
        self.stop_sigma
    }

    /// `ln P(C | q)`, the log of Eq. 15 in 3-D, for the mesh at pose `iso`. Finite for every
    /// finite input.
    pub fn log_likelihood(&self, mesh: &Mesh, iso: &Isometry3, contact: &Contact3) -> Real {
        let p = iso.inverse_transform_point(&contact.point);
        let sp = mesh.project(&p);
        let dc = sp.signed_distance;
        let mut ll = log_gauss(dc, self.sigma_p);
        let Some(n) = contact.normal else {
            return ll;
        };
        let n_local = iso.inverse_transform_vector(&n);
        let dn = mesh.normal_cone_angle(sp.feature, &n_local);
        ll += log_gauss(dn, self.sigma_n);
        if !self.joint || !dc.is_finite() {
            return ll;
        }
        self.best_face(mesh, &p, &n_local, ll)
    }

    /// [`log_likelihood`](Self::log_likelihood) with the closest feature's distance and
    /// normal from the distance grid `grid` (its trilinear value and gradient, the
    /// direction to the closest feature) instead of parry's projection; with joint faces
    /// on, Eq. 15's maximum over the faces near the point as in the exact model.
    pub fn log_likelihood_grid(
        &self,
        mesh: &Mesh,
        grid: &crate::geometry::DistanceGrid,
        iso: &Isometry3,
        contact: &Contact3,
    ) -> Real {
        let p = iso.inverse_transform_point(&contact.point);
        let (dc, grad) = grid.sample_gradient(&p);
        let mut ll = log_gauss(dc, self.sigma_p);
        let Some(n) = contact.normal else {
            return ll;
        };
        let n_local = iso.inverse_transform_vector(&n);
        ll += log_gauss(
            crate::geometry::mesh::angle_between(&n_local, &grad),
            self.sigma_n,
        );
        if !self.joint || !dc.is_finite() {
            return ll;
        }
        self.best_face(mesh, &p, &n_local, ll)
    }

    /// Eq. 15's maximum over faces of the joint score at the object-frame point `p` with
    /// unit normal `n`, starting from the closest feature's score `ll`: a face can beat
    /// `ll` only if its distance is below `d_max` (where the point term alone, with a
    /// perfect normal, reaches `ll`) and its normal's angle to `n` below `a_max` (likewise
    /// with a zero distance); the others are skipped on their bounding boxes and on their
    /// normals' dot product, before any distance is computed.
    fn best_face(&self, mesh: &Mesh, p: &Point3, n: &Vector3, ll: Real) -> Real {
        let lp0 = log_gauss(0.0, self.sigma_p);
        let ln0 = log_gauss(0.0, self.sigma_n);
        // A face beats `ll` only if its normal term exceeds `ll − lp0`: its angle to `n` is
        // below `a_max`.
        let slack = ln0 - (ll - lp0);
        if slack <= 0.0 {
            return ll;
        }
        let a_max = self.sigma_n * (2.0 * slack).sqrt();
        let cos_min = if a_max >= PI { -2.0 } else { a_max.cos() };
        // log N(d; σ_P) + ln0 > ll  ⇔  d < σ_P √(2 slack).
        let bound = self.sigma_p * (2.0 * slack).sqrt();
        let tm = mesh.trimesh();
        let vs = mesh.vertices();
        let near = |mins: &Point3, maxs: &Point3| {
            let mut d2 = 0.0;
            for k in 0..3 {
                let e = (mins[k] - p[k]).max(p[k] - maxs[k]).max(0.0);
                d2 += e * e;
            }
            d2 <= bound * bound
        };
        let mut best = ll;
        for leaf in tm.bvh().leaves(|node| near(&node.mins(), &node.maxs())) {
            let Some(fnorm) = mesh.face_normal(leaf) else {
                continue;
            };
            if n.dot(&fnorm) < cos_min {
                continue;
            }
            let Some(&[i, j, k]) = mesh.triangles().get(leaf as usize) else {
                continue;
            };
            let d = crate::models::no_contact3::point_triangle_distance(
                p,
                &vs[i as usize],
                &vs[j as usize],
                &vs[k as usize],
            );
            if d > bound {
                continue;
            }
            let point_term = log_gauss(d, self.sigma_p);
            if point_term <= best - ln0 {
                continue;
            }
            let score = point_term
                + log_gauss(
                    crate::geometry::mesh::angle_between(n, &fnorm),
                    self.sigma_n,
                );
            best = best.max(score);
        }
        best
    }

    /// The stop-position term: `ln N(sd(c) − r; 0, σ_stop²)` for a tip of radius `radius`
    /// that stopped with its centre at `centre` (table frame); 0 without a stop σ.
    pub fn stop_log_likelihood(
        &self,
        mesh: &Mesh,
        iso: &Isometry3,
        centre: &Point3,
        radius: Real,
    ) -> Real {
        match self.stop_sigma {
            None => 0.0,
            Some(s) => {
                let c = iso.inverse_transform_point(centre);
                log_gauss(mesh.signed_distance(&c) - radius, s)
            }
        }
    }
}

/// `ln N(x; 0, σ²)`.
#[inline]
pub fn log_gauss(x: Real, sigma: Real) -> Real {
    -0.5 * (x / sigma).powi(2) - sigma.ln() - 0.5 * (2.0 * PI).ln()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::mesh::angle_between;
    use crate::geometry::mesh::tests::{inside_brute, surface_samples};
    use crate::geometry::pose3::Pose3;
    use parry3d_f64::query::PointQuery;
    use parry3d_f64::shape::Triangle;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// The reference normal term: the minimum angle from `n` to dense convex combinations of
    /// the normals of every triangle within `eps` of the minimum distance (the triangles
    /// that meet at the closest point), computed triangle by triangle, without the BVH.
    fn cone_reference(m: &Mesh, p: &Point3, n: &Vector3) -> Real {
        let d: Vec<Real> = m
            .triangles()
            .iter()
            .map(|&[a, b, c]| {
                Triangle::new(
                    m.vertices()[a as usize],
                    m.vertices()[b as usize],
                    m.vertices()[c as usize],
                )
                .distance_to_local_point(p, false)
            })
            .collect();
        let dmin = d.iter().copied().fold(Real::INFINITY, Real::min);
        let ms: Vec<Vector3> = (0..d.len())
            .filter(|&t| d[t] <= dmin + 1e-9)
            .filter_map(|t| m.face_normal(t as u32))
            .collect();
        let mean: Vector3 = ms.iter().sum::<Vector3>() / ms.len() as Real;
        let k = 40;
        let mut best = Real::INFINITY;
        for i in 0..ms.len() {
            for j in i..ms.len() {
                for s in 0..=k {
                    for t in 0..=k - s {
                        let (u, v) = (s as Real / k as Real, t as Real / k as Real);
                        let w = mean * (1.0 - u - v) + ms[i] * u + ms[j] * v;
                        if w.norm() > 1e-9 {
                            best = best.min(angle_between(n, &w));
                        }
                    }
                }
            }
        }
        best
    }

    fn random_pose(rng: &mut ChaCha8Rng) -> Pose3 {
        Pose3::new(
            rng.random_range(-0.1..0.1),
            rng.random_range(-0.1..0.1),
            rng.random_range(-0.01..0.01),
            rng.random_range(-0.1..0.1),
            rng.random_range(-0.1..0.1),
            rng.random_range(-PI..PI),
        )
        .unwrap()
    }

    #[test]
    fn contact_likelihood_against_brute_force() {
        let model = ContactModel3::new(0.002, 0.1).unwrap();
        let k = 80;
        for (mesh, edge) in [
            (Mesh::cuboid(0.05, 0.04, 0.03).unwrap(), 0.05),
            (Mesh::l_bracket(0.05, 0.04, 0.04, 0.01).unwrap(), 0.05),
        ] {
            let samples = surface_samples(&mesh, k);
            let h = edge / k as Real * 2f64.sqrt();
            let mut rng = ChaCha8Rng::seed_from_u64(21);
            let mut features = [0usize; 3];
            for i in 0..60 {
                let pose = random_pose(&mut rng);
                let iso = pose.to_isometry();
                // A point near the surface: a surface sample pushed off by a few mm.
                // A third of them off a vertex, so that vertex cones are exercised too.
                let s = if i % 3 == 0 {
                    mesh.vertices()[rng.random_range(0..mesh.vertices().len())]
                } else {
                    samples[rng.random_range(0..samples.len())]
                };
                let off = Vector3::new(
                    rng.random_range(-0.004..0.004),
                    rng.random_range(-0.004..0.004),
                    rng.random_range(-0.004..0.004),
                );
                let p_local = s + off;
                let n_local = Vector3::new(
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                )
                .normalize();
                let contact = Contact3::new(iso * p_local, Some(iso * n_local)).unwrap();
                let got = model.log_likelihood(&mesh, &iso, &contact);
                // Reference, in the object frame.
                let dist = samples
                    .iter()
                    .map(|q| (q - p_local).norm())
                    .fold(Real::INFINITY, Real::min);
                let sp = mesh.project(&p_local);
                match sp.feature {
                    crate::geometry::MeshFeature::Face(_) => features[0] += 1,
                    crate::geometry::MeshFeature::Edge(..) => features[1] += 1,
                    crate::geometry::MeshFeature::Vertex(_) => features[2] += 1,
                }
                assert!(sp.signed_distance.abs() <= dist + 1e-12);
                assert!(dist - sp.signed_distance.abs() <= h, "{p_local:?}");
                assert_eq!(sp.signed_distance < 0.0, inside_brute(&mesh, &p_local));
                let dn = cone_reference(&mesh, &p_local, &n_local);
                let want = log_gauss(dist, 0.002) + log_gauss(dn, 0.1);
                // Sampling errors: ≤ h in distance, ≤ 0.05 rad in angle (k = 40 fans).
                let tol = (2.0 * dist * h + h * h) / (2.0 * 0.002 * 0.002)
                    + (2.0 * dn * 0.05 + 0.05 * 0.05) / (2.0 * 0.01);
                assert!(
                    (got - want).abs() <= tol + 1e-9,
                    "{pose:?} {p_local:?}: {got} vs {want}"
                );
                // Without a normal, the point term alone.
                let c0 = Contact3::new(iso * p_local, None).unwrap();
                let g0 = model.log_likelihood(&mesh, &iso, &c0);
                assert!((g0 - log_gauss(sp.signed_distance, 0.002)).abs() < 1e-12);
            }
            assert!(
                features.iter().all(|&c| c > 0),
                "every feature kind exercised: {features:?}"
            );
        }
    }

    #[test]
    fn true_pose_scores_highest() {
        let mesh = Mesh::v_block(0.1, 0.05, 0.04, 0.03, 0.015, 0.015).unwrap();
        let model = ContactModel3::new(0.001, 0.05)
            .unwrap()
            .with_stop_sigma(Some(0.001))
            .unwrap();
        let truth = Pose3::new(0.3, 0.2, 0.005, 0.02, -0.01, 0.4).unwrap();
        let iso = truth.to_isometry();
        // A point on the groove's wall, with its normal.
        let p = Point3::new(0.015 + 0.0075, 0.0, 0.04 - 0.0075);
        let n = Vector3::new(-1.0, 0.0, 1.0).normalize();
        let c = Contact3::new(iso * p, Some(iso * n)).unwrap();
        let best = model.log_likelihood(&mesh, &iso, &c);
        let stop = iso * (p + n * 0.005);
        assert!(model.stop_log_likelihood(&mesh, &iso, &stop, 0.005) > 5.0);
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        for _ in 0..50 {
            let mut q = truth;
            q.x += rng.random_range(-0.01..0.01);
            q.pitch += rng.random_range(-0.1..0.1);
            q.yaw += rng.random_range(-0.2..0.2);
            assert!(model.log_likelihood(&mesh, &q.to_isometry(), &c) <= best + 1e-9);
        }
        assert!(ContactModel3::new(0.0, 0.1).is_err());
        assert!(ContactModel3::new(0.1, 0.1)
            .unwrap()
            .with_stop_sigma(Some(-1.0))
            .is_err());
        assert!(Contact3::new(Point3::origin(), Some(Vector3::zeros())).is_err());
        assert!(Contact3::new(Point3::new(0.0, f64::NAN, 0.0), None).is_err());
        let big = Contact3::new(
            Point3::origin(),
            Some(Vector3::new(f64::MAX, f64::MAX, 0.0)),
        )
        .unwrap();
        assert!((big.normal().unwrap().norm() - 1.0).abs() < 1e-15);
    }
}
