//! S3's estimator: weighted particles over SE(3), the 6-DOF twin of S2's
//! [`ParticleBelief`](crate::belief::ParticleBelief), for a [`Mesh`] object.
//!
//! The same guarantees as S2: log weights (maximum 0), transactional updates (an update that
//! fails leaves the belief exactly as it was), the effective sample size, explicit
//! resampling with a regularising kernel or resample-move (Metropolis–Hastings against the
//! whole history), and results that are bit-identical whatever the number of rayon threads:
//! per-particle work is independent, collected in particle order, and every random number of
//! a move comes from a counter-based generator keyed by the particle's index.

use std::sync::Arc;

use nalgebra::{Cholesky, Matrix6, Vector6};
use rand::Rng;
use rand_distr::StandardNormal;
use rayon::prelude::*;

// S2's counter-based generator: each particle's stream is fixed by its index.
use crate::belief::resample::{systematic, CounterRng};

use crate::belief::weights::{deterministic_sum, max_value, normalized, CHUNK};
use crate::belief::{ResampleConfig, UpdateSummary};
use crate::error::{check_positive, DdafsError, Result};
use crate::geometry::pose3::{rotation_angle, Isometry3, Point3, Pose3, UnitQuaternion, Vector3};
use crate::geometry::{DistanceGrid, Mesh, Sweep3};
use crate::limits::{check_limit, MAX_MOVE_STEPS, MAX_PARTICLES};
use crate::math::Real;
use crate::models::contact3::log_gauss;
use crate::models::{Contact3, ContactModel3, NoContactModel3};

/// One guarded sweep's evidence in 3-D.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Evidence3 {
    /// The sweep ran to its end without contact: its capsule did not enter the object.
    Free(Sweep3),
    /// The sweep stopped in contact: `travelled` is the part the tip swept (start to stop,
    /// a no-contact capsule), `contact` the measured point and normal, and the tip's centre
    /// stopped at `travelled.end()` (the stop-position term).
    Contact {
        /// The swept part of the sweep, from its start to where the tip stopped.
        travelled: Sweep3,
        /// The measured contact.
        contact: Contact3,
    },
    /// The tip could not leave `start`: the sphere there touches the object.
    Blocked {
        /// The tip's centre at the blocked start, table frame.
        start: Point3,
    },
}

/// The models an S3 belief weighs evidence with.
#[derive(Clone, Debug, PartialEq)]
pub struct Models3 {
    /// Eq. 14–15 in 3-D, with the stop-position term.
    pub contact: ContactModel3,
    /// The capsule's depth model (Eq. 5–7 generalised), also for blocked starts.
    pub no_contact: NoContactModel3,
    /// The support plate is part of the scene: the half-space below the object frame's
    /// z = 0 plane (the object rests on it, raised and tilted with it), which the tip can
    /// touch and which a free sweep did not enter. The scene's signed distance is then
    /// `min(sd_mesh, z_local)`, its penetration depth the larger of the two depths.
    pub plate: bool,
    /// The mesh's signed distance from a grid ([`DistanceGrid`], trilinear) instead of
    /// parry's exact queries: the capsule's depth by sphere tracing the grid, the stop and
    /// blocked terms from it, and the contact's closest feature as the grid's value and
    /// gradient ([`ContactModel3::log_likelihood_grid`]; Eq. 15's joint faces, if on, stay
    /// exact). `None`: the exact models.
    pub grid: Option<Arc<DistanceGrid>>,
}

/// The scene's signed distance at `p` (object frame) and whether the plate is the nearer
/// surface: the mesh's, or with the plate the smaller of it and `p.z`.
fn scene_distance(mesh: &Mesh, plate: bool, p: &Point3) -> (Real, bool) {
    let d = mesh.signed_distance(p);
    if plate && p.z < d {
        (p.z, true)
    } else {
        (d, false)
    }
}

/// The contact's score on the plate (one more face of the scene, Eq. 14–15): its point's
/// height over the object frame's z = 0 plane against σ_P, its normal's angle to +z against
/// σ_n.
fn plate_contact_log_likelihood(
    model: &ContactModel3,
    iso: &Isometry3,
    contact: &Contact3,
) -> Real {
    let p = iso.inverse_transform_point(&contact.point());
    let mut ll = log_gauss(p.z, model.sigma_p());
    if let Some(n) = contact.normal() {
        let n_local = iso.inverse_transform_vector(&n);
        ll += log_gauss(
            crate::geometry::mesh::angle_between(&n_local, &Vector3::z()),
            model.sigma_n(),
        );
    }
    ll
}

/// The plate's penetration depth of the capsule `a → b` (object frame) of radius `r`,
/// clamped to `[0, lam]`: the axis's lowest point is an end.
fn plate_depth(a: &Point3, b: &Point3, r: Real, lam: Real) -> Real {
    (r - a.z.min(b.z)).clamp(0.0, lam)
}

/// One of the (at most three) factors of a piece of evidence's likelihood, which a
/// resample-move evaluates separately, the most selective first.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Part {
    /// The sweep's no-contact term (Eq. 6 generalised: the capsule of a free sweep, or the
    /// travelled part of a contact's), or a blocked start's contact term (Eq. 7).
    Sweep,
    /// A contact's point and normal term (Eq. 14–15 in 3-D).
    Contact,
    /// A contact's stop-position term.
    Stop,
}

impl Evidence3 {
    /// `ln P(evidence | q)` for the mesh at pose `iso`, tip radius `radius`.
    pub fn log_likelihood(
        &self,
        mesh: &Mesh,
        models: &Models3,
        iso: &Isometry3,
        radius: Real,
    ) -> Real {
        match self {
            Self::Contact { .. } => {
                let free = self.part(Part::Sweep, mesh, models, iso, radius);
                if free == Real::NEG_INFINITY {
                    return free;
                }
                combine(
                    free,
                    self.part(Part::Contact, mesh, models, iso, radius),
                    self.part(Part::Stop, mesh, models, iso, radius),
                )
            }
            _ => self.part(Part::Sweep, mesh, models, iso, radius),
        }
    }

    /// The factor `part` of [`log_likelihood`](Self::log_likelihood) (0 for a part the
    /// evidence does not have): a contact's log-likelihood is
    /// `combine(sweep, contact, stop)`, any other evidence's its sweep part.
    fn part(
        &self,
        part: Part,
        mesh: &Mesh,
        models: &Models3,
        iso: &Isometry3,
        radius: Real,
    ) -> Real {
        if let Some(g) = &models.grid {
            return self.grid_part(part, mesh, g, models, iso, radius);
        }
        let reach = mesh.bounding_radius() + radius;
        let nc = &models.no_contact;
        // The capsule's depth into the scene: the mesh's (zero beyond its reach), and the
        // plate's with the plate.
        let depth = |s: &Sweep3| {
            let mesh_depth = if segment_distance(&iso.translation.vector.into(), s) > reach {
                0.0
            } else {
                nc.depth(mesh, iso, s)
            };
            if models.plate {
                let seg = s.local_segment(iso);
                mesh_depth.max(plate_depth(&seg.a, &seg.b, s.radius(), nc.scale()))
            } else {
                mesh_depth
            }
        };
        match (self, part) {
            (Self::Free(s), Part::Sweep) => nc.log_no_contact(depth(s)),
            (Self::Contact { travelled, .. }, Part::Sweep) => nc.log_no_contact(depth(travelled)),
            (Self::Contact { contact, .. }, Part::Contact) => {
                if !models.plate {
                    return models.contact.log_likelihood(mesh, iso, contact);
                }
                // The plate is one more face of the scene: Eq. 15's maximum over features
                // takes the better of it and the mesh.
                plate_contact_log_likelihood(&models.contact, iso, contact)
                    .max(models.contact.log_likelihood(mesh, iso, contact))
            }
            (Self::Contact { travelled, .. }, Part::Stop) => {
                if !models.plate {
                    return models
                        .contact
                        .stop_log_likelihood(mesh, iso, &travelled.end(), radius);
                }
                match models.contact.stop_sigma() {
                    None => 0.0,
                    Some(sig) => {
                        let c = iso.inverse_transform_point(&travelled.end());
                        log_gauss(scene_distance(mesh, true, &c).0 - radius, sig)
                    }
                }
            }
            (Self::Blocked { start }, Part::Sweep) => {
                let c = iso.inverse_transform_point(start);
                let d = (radius - scene_distance(mesh, models.plate, &c).0).clamp(0.0, nc.scale());
                nc.log_contact(d)
            }
            _ => 0.0,
        }
    }

    /// [`part`](Self::part) on the distance grid `g`.
    fn grid_part(
        &self,
        part: Part,
        mesh: &Mesh,
        g: &DistanceGrid,
        models: &Models3,
        iso: &Isometry3,
        radius: Real,
    ) -> Real {
        let nc = &models.no_contact;
        let lam = nc.scale();
        let scene = |p: &Point3| {
            let d = g.sample(p);
            if models.plate {
                d.min(p.z)
            } else {
                d
            }
        };
        let reach = mesh.bounding_radius() + radius;
        let depth = |s: &Sweep3| {
            let (a, b) = (
                iso.inverse_transform_point(&s.start()),
                iso.inverse_transform_point(&s.end()),
            );
            let r = s.radius();
            let mut d = if segment_distance(&iso.translation.vector.into(), s) > reach {
                0.0
            } else {
                (r - g.segment_min(&a, &b, r, r - lam)).clamp(0.0, lam)
            };
            if models.plate {
                d = d.max(plate_depth(&a, &b, r, lam));
            }
            d
        };
        match (self, part) {
            (Self::Free(s), Part::Sweep) => nc.log_no_contact(depth(s)),
            (Self::Contact { travelled, .. }, Part::Sweep) => nc.log_no_contact(depth(travelled)),
            (Self::Contact { contact, .. }, Part::Contact) => {
                let mesh_ll = models.contact.log_likelihood_grid(mesh, g, iso, contact);
                if models.plate {
                    plate_contact_log_likelihood(&models.contact, iso, contact).max(mesh_ll)
                } else {
                    mesh_ll
                }
            }
            (Self::Contact { travelled, .. }, Part::Stop) => match models.contact.stop_sigma() {
                None => 0.0,
                Some(sig) => {
                    let c = iso.inverse_transform_point(&travelled.end());
                    log_gauss(scene(&c) - radius, sig)
                }
            },
            (Self::Blocked { start }, Part::Sweep) => {
                let c = iso.inverse_transform_point(start);
                nc.log_contact((radius - scene(&c)).clamp(0.0, lam))
            }
            _ => 0.0,
        }
    }

    /// An upper bound of [`part`](Self::part) over every pose: a no-contact term's value at
    /// zero depth (`ln P(NC | δ) ≤ ln P(NC | 0)`, Eq. 6), a blocked start's at full depth
    /// (Eq. 7), a contact's Gaussians at zero error (Eq. 14–15: each factor, and Eq. 15's
    /// maximum over faces, is at most its peak), the stop term's likewise. Every part is
    /// a monotone function of its error, so the bound holds for the computed values too.
    fn part_bound(&self, part: Part, models: &Models3) -> Real {
        let nc = &models.no_contact;
        let cm = &models.contact;
        match (self, part) {
            (Self::Free(_) | Self::Contact { .. }, Part::Sweep) => nc.log_no_contact(0.0),
            (Self::Blocked { .. }, Part::Sweep) => nc.log_contact(nc.scale()),
            (Self::Contact { contact, .. }, Part::Contact) => {
                let lp = log_gauss(0.0, cm.sigma_p());
                if contact.normal().is_some() {
                    lp + log_gauss(0.0, cm.sigma_n())
                } else {
                    lp
                }
            }
            (Self::Contact { .. }, Part::Stop) => match cm.stop_sigma() {
                None => 0.0,
                Some(sig) => log_gauss(0.0, sig),
            },
            _ => 0.0,
        }
    }

    fn radius(&self) -> Option<Real> {
        match self {
            Self::Free(s) => Some(s.radius()),
            Self::Contact { travelled, .. } => Some(travelled.radius()),
            Self::Blocked { .. } => None,
        }
    }
}

/// A contact's log-likelihood from its three parts, in the order the update adds them.
#[inline]
fn combine(sweep: Real, contact: Real, stop: Real) -> Real {
    sweep + contact + stop
}

/// Distance from `p` to the sweep's axis segment.
fn segment_distance(p: &Point3, s: &Sweep3) -> Real {
    let (a, b) = (s.start(), s.end());
    let ab = b - a;
    let t = ((p - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0);
    (p - (a + ab * t)).norm()
}

/// The posterior over the 6-DOF pose of a mesh, as weighted particles (S3).
#[derive(Clone, Debug)]
pub struct ParticleBelief3 {
    mesh: Arc<Mesh>,
    radius: Real,
    models: Models3,
    poses: Vec<Isometry3>,
    log_w: Vec<Real>,
    log_lik: Vec<Real>,
    history: Vec<Evidence3>,
}

impl ParticleBelief3 {
    /// Particles at `poses` with equal weights, for `mesh`, a tip of radius `radius` and
    /// `models`. Errors: no poses, more than [`MAX_PARTICLES`], a non-finite pose (checked
    /// by [`Pose3::new`]), a non-positive radius.
    pub fn new(mesh: Arc<Mesh>, poses: &[Pose3], radius: Real, models: Models3) -> Result<Self> {
        check_positive("radius", radius)?;
        if poses.is_empty() {
            return Err(DdafsError::NoParticles);
        }
        check_limit(
            "particles",
            poses.len() as f64,
            "MAX_PARTICLES",
            MAX_PARTICLES,
        )?;
        let mut isos = Vec::with_capacity(poses.len());
        for p in poses {
            let p = Pose3::new(p.x, p.y, p.z, p.roll, p.pitch, p.yaw)?;
            isos.push(p.to_isometry());
        }
        let n = isos.len();
        Ok(Self {
            mesh,
            radius,
            models,
            poses: isos,
            log_w: vec![0.0; n],
            log_lik: vec![0.0; n],
            history: Vec::new(),
        })
    }

    /// `n` particles drawn uniformly from the box `centre ± half_range` in
    /// (x, y, z, roll, pitch, yaw) (each half-range non-negative and finite), in draw order.
    pub fn uniform<R: Rng + ?Sized>(
        mesh: Arc<Mesh>,
        centre: &Pose3,
        half_range: [Real; 6],
        n: usize,
        radius: Real,
        models: Models3,
        rng: &mut R,
    ) -> Result<Self> {
        check_limit("particles", n as f64, "MAX_PARTICLES", MAX_PARTICLES)?;
        for h in half_range {
            crate::error::check_finite("half_range", h)?;
            if h < 0.0 {
                return Err(DdafsError::InvalidArgument {
                    name: "half_range",
                    reason: format!("must be non-negative, got {h}"),
                });
            }
        }
        let c = centre.to_array();
        let poses: Vec<Pose3> = (0..n)
            .map(|_| {
                let mut v = [0.0; 6];
                for k in 0..6 {
                    v[k] = c[k] + half_range[k] * (2.0 * rng.random::<Real>() - 1.0);
                }
                Pose3 {
                    x: v[0],
                    y: v[1],
                    z: v[2],
                    roll: v[3],
                    pitch: v[4],
                    yaw: v[5],
                }
            })
            .collect();
        Self::new(mesh, &poses, radius, models)
    }

    /// The hand-off from S2: one particle per particle of `planar` (S2's belief over
    /// (x, y, yaw)), keeping its x, y, yaw and log weight, with z, roll and pitch drawn
    /// uniformly from `prior` (`[(z_lo, z_hi), (roll_lo, roll_hi), (pitch_lo, pitch_hi)]`,
    /// finite, lo ≤ hi), three uniforms per particle in particle order. S2's evidence is not
    /// carried over: its history is of planar sweeps.
    pub fn from_planar<R: Rng + ?Sized>(
        mesh: Arc<Mesh>,
        planar: &crate::belief::ParticleBelief,
        prior: [(Real, Real); 3],
        radius: Real,
        models: Models3,
        rng: &mut R,
    ) -> Result<Self> {
        Self::from_planar_poses(
            mesh,
            &planar.poses(),
            planar.log_weights(),
            prior,
            radius,
            models,
            rng,
        )
    }

    /// As [`from_planar`](Self::from_planar), from planar `poses` and their `log_weights`
    /// (one each; finite or `−∞`, at least one finite).
    pub fn from_planar_poses<R: Rng + ?Sized>(
        mesh: Arc<Mesh>,
        poses: &[crate::math::Pose2],
        log_weights: &[Real],
        prior: [(Real, Real); 3],
        radius: Real,
        models: Models3,
        rng: &mut R,
    ) -> Result<Self> {
        check_log_weights(poses.len(), log_weights)?;
        for (lo, hi) in prior {
            crate::error::check_finite("prior", lo)?;
            crate::error::check_finite("prior", hi)?;
            if lo > hi {
                return Err(DdafsError::InvalidArgument {
                    name: "prior",
                    reason: format!("range ({lo}, {hi}) has lo > hi"),
                });
            }
        }
        let draw = |rng: &mut R, (lo, hi): (Real, Real)| lo + (hi - lo) * rng.random::<Real>();
        let poses: Vec<Pose3> = poses
            .iter()
            .map(|p| Pose3 {
                x: p.x,
                y: p.y,
                z: draw(rng, prior[0]),
                roll: draw(rng, prior[1]),
                pitch: draw(rng, prior[2]),
                yaw: p.yaw,
            })
            .collect();
        Self::with_log_weights(mesh, &poses, log_weights, radius, models)
    }

    /// A belief of the 6-DOF `poses` with their `log_weights` (one each; finite or `−∞`,
    /// at least one finite).
    pub fn from_poses(
        mesh: Arc<Mesh>,
        poses: &[Pose3],
        log_weights: &[Real],
        radius: Real,
        models: Models3,
    ) -> Result<Self> {
        check_log_weights(poses.len(), log_weights)?;
        Self::with_log_weights(mesh, poses, log_weights, radius, models)
    }

    /// [`from_poses`](Self::from_poses) once the log weights are checked.
    fn with_log_weights(
        mesh: Arc<Mesh>,
        poses: &[Pose3],
        log_weights: &[Real],
        radius: Real,
        models: Models3,
    ) -> Result<Self> {
        let mut b = Self::new(mesh, poses, radius, models)?;
        let m = max_value(log_weights);
        b.log_w = log_weights.iter().map(|w| w - m).collect();
        Ok(b)
    }

    /// The object.
    pub fn mesh(&self) -> &Mesh {
        &self.mesh
    }

    /// The tip radius.
    pub fn radius(&self) -> Real {
        self.radius
    }

    /// The models.
    pub fn models(&self) -> &Models3 {
        &self.models
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.poses.len()
    }

    /// Whether there are no particles (never true of a constructed belief).
    pub fn is_empty(&self) -> bool {
        self.poses.is_empty()
    }

    /// Particle `i` as an isometry (object to table frame).
    pub fn isometry(&self, i: usize) -> Option<&Isometry3> {
        self.poses.get(i)
    }

    /// All particles as 6-DOF poses.
    pub fn poses(&self) -> Vec<Pose3> {
        self.poses.iter().map(Pose3::from_isometry).collect()
    }

    /// Log weights, maximum 0.
    pub fn log_weights(&self) -> &[Real] {
        &self.log_w
    }

    /// Per particle, the log-likelihood of the whole history.
    pub fn log_likelihoods(&self) -> &[Real] {
        &self.log_lik
    }

    /// The evidence seen so far.
    pub fn history(&self) -> &[Evidence3] {
        &self.history
    }

    /// Normalised weights.
    pub fn weights(&self) -> Vec<Real> {
        normalized(&self.log_w)
    }

    /// The effective sample size `1 / Σ w²`.
    pub fn effective_sample_size(&self) -> Real {
        let w = self.weights();
        let sq: Vec<Real> = w.iter().map(|v| v * v).collect();
        1.0 / deterministic_sum(&sq)
    }

    fn evaluate(&self, e: &Evidence3, poses: &[Isometry3]) -> Vec<Real> {
        let (mesh, models, r) = (&*self.mesh, &self.models, self.radius);
        let f = |iso: &Isometry3| {
            let v = e.log_likelihood(mesh, models, iso, r);
            if v.is_nan() {
                Real::NEG_INFINITY
            } else {
                v
            }
        };
        if poses.len() <= CHUNK {
            poses.iter().map(f).collect()
        } else {
            poses.par_iter().with_min_len(CHUNK / 8).map(f).collect()
        }
    }

    /// Refuses evidence whose sweep radius is not the belief's.
    fn check_radius(&self, evidence: &Evidence3) -> Result<()> {
        match evidence.radius() {
            Some(r) if (r - self.radius).abs() > 1e-9 * self.radius => {
                Err(DdafsError::RadiusMismatch {
                    sweep: r,
                    belief: self.radius,
                })
            }
            _ => Ok(()),
        }
    }

    /// Bayes update with one sweep's evidence: each particle's log weight gains the
    /// evidence's log-likelihood; particles of zero probability are pruned. Errors (the
    /// belief unchanged): a sweep whose radius is not the belief's, or every weight
    /// vanishing ([`DdafsError::WeightsVanished`]).
    pub fn update(&mut self, evidence: Evidence3) -> Result<UpdateSummary> {
        self.check_radius(&evidence)?;
        let ll = self.evaluate(&evidence, &self.poses);
        let mut lw: Vec<Real> = self.log_w.iter().zip(&ll).map(|(a, b)| a + b).collect();
        let m = max_value(&lw);
        if !m.is_finite() {
            return Err(DdafsError::WeightsVanished {
                operation: "a 6-DOF particle update",
            });
        }
        lw.iter_mut().for_each(|v| *v -= m);
        let keep: Vec<bool> = lw.iter().map(|v| *v > Real::NEG_INFINITY).collect();
        let n = self.len();
        let mut poses = Vec::with_capacity(n);
        let mut log_w = Vec::with_capacity(n);
        let mut log_lik = Vec::with_capacity(n);
        for i in 0..n {
            if keep[i] {
                poses.push(self.poses[i]);
                log_w.push(lw[i]);
                log_lik.push(self.log_lik[i] + ll[i]);
            }
        }
        let pruned = n - poses.len();
        self.poses = poses;
        self.log_w = log_w;
        self.log_lik = log_lik;
        self.history.push(evidence);
        Ok(UpdateSummary {
            in_reach: n,
            pruned,
            remaining: self.len(),
        })
    }

    /// Adds evidence that the particles' distribution already reflects (a planar
    /// subtask's sweeps, seen again in 3-D at the hand-off) to the history that
    /// resample-move judges moves by, without changing the weights: each particle's
    /// history log-likelihood gains the evidence's, and no particle is pruned. Errors (the
    /// belief unchanged): a radius that is not the belief's.
    pub fn extend_history(&mut self, evidence: Evidence3) -> Result<()> {
        self.check_radius(&evidence)?;
        let ll = self.evaluate(&evidence, &self.poses);
        self.log_lik.iter_mut().zip(&ll).for_each(|(a, b)| *a += b);
        self.history.push(evidence);
        Ok(())
    }

    /// The index of the heaviest particle (the first on ties).
    fn heaviest(&self) -> usize {
        let mut best = 0;
        for i in 1..self.len() {
            if self.log_w[i] > self.log_w[best] {
                best = i;
            }
        }
        best
    }

    /// The maximum-a-posteriori particle.
    pub fn map_estimate(&self) -> Pose3 {
        Pose3::from_isometry(&self.poses[self.heaviest()])
    }

    /// Each particle's rotation mapped, by the mesh's symmetries, to the copy nearest `reference`.
    fn aligned_rotations(&self, reference: &UnitQuaternion) -> Vec<UnitQuaternion> {
        let sym = self.mesh.symmetry().rotations();
        self.poses
            .iter()
            .map(|iso| {
                let mut best = iso.rotation;
                let mut best_angle = Real::INFINITY;
                for s in &sym {
                    let q = iso.rotation * s;
                    let a = rotation_angle(&(reference.inverse() * q));
                    if a < best_angle {
                        best_angle = a;
                        best = q;
                    }
                }
                best
            })
            .collect()
    }

    /// The weighted mean on SE(3): the mean position, and the Karcher (geodesic) mean
    /// rotation, each particle taken modulo the mesh's symmetries to the copy nearest the
    /// heaviest particle. Angle wrap needs no care: rotations are averaged on SO(3), as
    /// quaternions in the tangent space of the running mean.
    pub fn mean(&self) -> Pose3 {
        Pose3::from_isometry(&self.mean_isometry())
    }

    /// [`mean`](Self::mean) as an isometry.
    pub fn mean_isometry(&self) -> Isometry3 {
        let w = self.weights();
        let mut t = Vector3::zeros();
        for (wi, iso) in w.iter().zip(&self.poses) {
            t += *wi * iso.translation.vector;
        }
        let reference = self.poses[self.heaviest()].rotation;
        let qs = self.aligned_rotations(&reference);
        let mut mean = reference;
        for _ in 0..8 {
            let mut v = Vector3::zeros();
            for (wi, q) in w.iter().zip(&qs) {
                v += *wi * (mean.inverse() * q).scaled_axis();
            }
            mean *= UnitQuaternion::from_scaled_axis(v);
            if v.norm() < 1e-14 {
                break;
            }
        }
        Isometry3::from_parts(t.into(), mean)
    }

    /// The weighted 6×6 covariance in the tangent space at the mean:
    /// `(dx, dy, dz)` in the table frame (metres), then the rotation vector of
    /// `R_meanᵀ · R_i` (radians, about the mean's own axes), each particle modulo the
    /// mesh's symmetries.
    pub fn covariance(&self) -> Matrix6<Real> {
        let w = self.weights();
        let m = self.mean_isometry();
        let qs = self.aligned_rotations(&m.rotation);
        let mut c = Matrix6::zeros();
        for ((wi, iso), q) in w.iter().zip(&self.poses).zip(&qs) {
            let dt = iso.translation.vector - m.translation.vector;
            let dr = (m.rotation.inverse() * q).scaled_axis();
            let d = Vector6::new(dt.x, dt.y, dt.z, dr.x, dr.y, dr.z);
            c += *wi * d * d.transpose();
        }
        c
    }

    /// Whether the 1-σ spread is within `max_linear` metres (the largest eigenvalue of the
    /// position block) and `max_angular` radians (of the rotation block).
    pub fn is_converged(&self, max_linear: Real, max_angular: Real) -> bool {
        let c = self.covariance();
        let lin = c.fixed_view::<3, 3>(0, 0).into_owned();
        let ang = c.fixed_view::<3, 3>(3, 3).into_owned();
        let l = nalgebra::SymmetricEigen::new(lin)
            .eigenvalues
            .max()
            .max(0.0)
            .sqrt();
        let a = nalgebra::SymmetricEigen::new(ang)
            .eigenvalues
            .max()
            .max(0.0)
            .sqrt();
        l <= max_linear && a <= max_angular
    }

    /// Systematic resampling to `config.particles` (default: the current number), then
    /// `config`'s regularisation on SE(3): the kernel `h · L`, where `L Lᵀ` is the
    /// [`covariance`](Self::covariance) with its position and rotation standard deviations
    /// floored at `min_std_linear` / `min_std_angular` and capped at
    /// `max_std_noise_scale` × σ_P / σ_n, and `h` Silverman's bandwidth for d = 6. With
    /// `move_steps = 0` each particle moves once by the kernel (position in the table
    /// frame, rotation by `R · exp(δ)`) and its likelihood is recomputed; with `k > 0`, each
    /// makes `k` Metropolis–Hastings random-walk proposals with the kernel, accepted by the
    /// likelihood of the whole history (a flat prior). Weights become uniform. Errors: an
    /// invalid `config`; the belief is then unchanged.
    pub fn resample_with<R: Rng + ?Sized>(
        &mut self,
        config: &ResampleConfig,
        rng: &mut R,
    ) -> Result<()> {
        validate_config(config)?;
        let len = self.len();
        let n = config.particles.unwrap_or(len);
        let w = self.weights();
        let cov = self.covariance();
        let idx = systematic(&w, n, rng.random::<Real>());
        self.poses = idx.iter().map(|&i| self.poses[i]).collect();
        self.log_lik = idx.iter().map(|&i| self.log_lik[i]).collect();
        self.log_w = vec![0.0; n];
        if config.jitter_scale <= 0.0 {
            return Ok(());
        }
        let l = self.move_kernel(config, &cov, n);
        if config.move_steps > 0 {
            crate::belief::moves::run_moves(config, &idx, rng, |seed, mask| {
                self.move_step(&l, seed, mask)
            });
            return Ok(());
        }
        let moved: Vec<Isometry3> = self
            .poses
            .iter()
            .map(|iso| {
                let z = Vector6::from_fn(|_, _| rng.sample::<Real, _>(StandardNormal));
                perturb(iso, &(l * z))
            })
            .collect();
        self.poses = moved;
        self.refresh_log_likelihoods();
        Ok(())
    }

    /// The Cholesky factor of the regularisation and move kernel for `n` particles of
    /// covariance `cov`: the Gaussian-optimal bandwidth times `config.jitter_scale`, each
    /// axis at least the configured floor and at most `max_std_noise_scale` times the
    /// contact noise.
    fn move_kernel(&self, config: &ResampleConfig, cov: &Matrix6<Real>, n: usize) -> Matrix6<Real> {
        let cov = *cov;
        let d = 6.0;
        let h = config.jitter_scale * (4.0 / ((d + 2.0) * n as Real)).powf(1.0 / (d + 4.0));
        let mut c = cov;
        for k in 0..6 {
            let f = if k < 3 {
                config.min_std_linear
            } else {
                config.min_std_angular
            };
            c[(k, k)] = c[(k, k)].max(f * f);
        }
        let mut l = Cholesky::new(c)
            .map(|ch| ch.l())
            .unwrap_or_else(|| Matrix6::from_diagonal(&c.diagonal().map(|v| v.max(0.0).sqrt())))
            * h;
        if let Some(k) = config.max_std_noise_scale {
            for row in 0..6 {
                let cap = if row < 3 {
                    k * self.models.contact.sigma_p()
                } else {
                    k * self.models.contact.sigma_n()
                };
                let sd = l.row(row).norm();
                if sd > cap {
                    l.row_mut(row).scale_mut(cap / sd);
                }
            }
        }
        l
    }

    fn history_log_likelihood(&self, iso: &Isometry3) -> Real {
        let mut ll = 0.0;
        for e in &self.history {
            ll += e.log_likelihood(&self.mesh, &self.models, iso, self.radius);
            if ll == Real::NEG_INFINITY || ll.is_nan() {
                return Real::NEG_INFINITY;
            }
        }
        ll
    }

    fn refresh_log_likelihoods(&mut self) {
        let ll: Vec<Real> = self
            .poses
            .par_iter()
            .with_min_len(CHUNK / 8)
            .map(|iso| self.history_log_likelihood(iso))
            .collect();
        self.log_lik = ll;
    }

    /// One Metropolis–Hastings random-walk step per particle (those whose `mask` entry is
    /// false stay); returns the number of proposals accepted.
    ///
    /// Each proposal is judged by [`accept_move`], which gives the decision of summing the
    /// whole history ([`history_log_likelihood`](Self::history_log_likelihood)) bit for bit,
    /// but rejects early once an upper bound of the sum fails the test.
    fn move_step(&mut self, l: &Matrix6<Real>, seed: u64, mask: Option<&[bool]>) -> usize {
        let plan = MovePlan::new(&self.history, &self.models);
        let moved: Vec<Option<(Isometry3, Real)>> = (0..self.len())
            .into_par_iter()
            .with_min_len(CHUNK / 8)
            .map_init(Vec::new, |parts, i| {
                if mask.is_some_and(|m| !m[i]) {
                    return None;
                }
                let mut r = CounterRng::new(seed, i as u64);
                let z = Vector6::from_fn(|_, _| r.normal());
                let cand = perturb(&self.poses[i], &(l * z));
                let ln_u = r.uniform().ln();
                let ll = accept_move(
                    &self.history,
                    &plan,
                    &self.mesh,
                    &self.models,
                    self.radius,
                    &cand,
                    self.log_lik[i],
                    ln_u,
                    parts,
                )?;
                Some((cand, ll))
            })
            .collect();
        let mut accepted = 0;
        for (i, m) in moved.into_iter().enumerate() {
            if let Some((iso, ll)) = m {
                self.poses[i] = iso;
                self.log_lik[i] = ll;
                accepted += 1;
            }
        }
        accepted
    }
}

/// The history's parts in the order a resample-move evaluates them, and their bounds.
struct MovePlan {
    /// `(evidence index, part)`: every contact's point and normal term (σ_P, the most
    /// selective), then every stop term, then blocked starts, then the sweeps' no-contact
    /// terms (the most costly, and bounded by 0 the least tightly); each group newest first.
    order: Vec<(usize, Part)>,
    /// Per piece of evidence, the bounds of its sweep, contact and stop parts.
    bounds: Vec<[Real; 3]>,
}

impl MovePlan {
    fn new(history: &[Evidence3], models: &Models3) -> Self {
        let n = history.len();
        let mut order = Vec::with_capacity(3 * n);
        let contacts = |j: &usize| matches!(history[*j], Evidence3::Contact { .. });
        order.extend((0..n).rev().filter(contacts).map(|j| (j, Part::Contact)));
        order.extend((0..n).rev().filter(contacts).map(|j| (j, Part::Stop)));
        order.extend(
            (0..n)
                .rev()
                .filter(|&j| matches!(history[j], Evidence3::Blocked { .. }))
                .map(|j| (j, Part::Sweep)),
        );
        order.extend(
            (0..n)
                .rev()
                .filter(|&j| !matches!(history[j], Evidence3::Blocked { .. }))
                .map(|j| (j, Part::Sweep)),
        );
        let bounds = history
            .iter()
            .map(|e| [Part::Sweep, Part::Contact, Part::Stop].map(|p| e.part_bound(p, models)))
            .collect();
        Self { order, bounds }
    }
}

#[inline]
fn part_index(p: Part) -> usize {
    match p {
        Part::Sweep => 0,
        Part::Contact => 1,
        Part::Stop => 2,
    }
}

/// The history's log-likelihood from its parts (each evaluated or bounded), summed exactly
/// as [`ParticleBelief3::history_log_likelihood`] sums the terms: in history order, a
/// contact's term `combine(sweep, contact, stop)`, stopping at `−∞` or NaN (`−∞`).
fn ordered_sum(history: &[Evidence3], parts: &[[Real; 3]]) -> Real {
    let mut ll = 0.0;
    for (e, p) in history.iter().zip(parts) {
        ll += match e {
            Evidence3::Contact { .. } => combine(p[0], p[1], p[2]),
            _ => p[0],
        };
        if ll == Real::NEG_INFINITY || ll.is_nan() {
            return Real::NEG_INFINITY;
        }
    }
    ll
}

/// The Metropolis–Hastings decision for the proposal `cand` of a particle whose history
/// log-likelihood is `old`, with `ln_u` the log of its uniform: `Some(ll)` (the proposal's
/// history log-likelihood) when `ln_u < ll − old`, else `None`; the same decision and value,
/// bit for bit, as evaluating every term with [`Evidence3::log_likelihood`] and summing in
/// history order.
///
/// The parts are evaluated in `plan`'s order, each unevaluated one standing at its upper
/// bound ([`Evidence3::part_bound`]). Floating-point addition and subtraction are monotone
/// in each operand, so the history-order sum with the bounds bounds the exact sum: once it
/// fails the test, so would the exact one, and the proposal is rejected without evaluating
/// the rest. A part that is `−∞` or NaN rejects at once (the exact sum is then `−∞`).
#[allow(clippy::too_many_arguments)]
fn accept_move(
    history: &[Evidence3],
    plan: &MovePlan,
    mesh: &Mesh,
    models: &Models3,
    radius: Real,
    cand: &Isometry3,
    old: Real,
    ln_u: Real,
    parts: &mut Vec<[Real; 3]>,
) -> Option<Real> {
    // Not `ln_u < sum − old` (NaN fails too).
    let fails = |sum: Real| ln_u.partial_cmp(&(sum - old)) != Some(std::cmp::Ordering::Less);
    parts.clear();
    parts.extend_from_slice(&plan.bounds);
    // The bounds' sum in any order, kept up to date: only a hint of when the exact,
    // history-order test may reject.
    let mut hint: Real = parts.iter().flatten().sum();
    for &(j, part) in &plan.order {
        let k = part_index(part);
        let v = history[j].part(part, mesh, models, cand, radius);
        if v.is_nan() || v == Real::NEG_INFINITY {
            return None;
        }
        hint += v - parts[j][k];
        parts[j][k] = v;
        if fails(hint) && fails(ordered_sum(history, parts)) {
            return None;
        }
    }
    let ll = ordered_sum(history, parts);
    if ll == Real::NEG_INFINITY || fails(ll) {
        return None;
    }
    Some(ll)
}

/// `iso` moved by the tangent vector `d = (dx, dy, dz, ω)`: translation plus `d[..3]`,
/// rotation `R · exp(ω)`.
fn perturb(iso: &Isometry3, d: &Vector6<Real>) -> Isometry3 {
    let t = iso.translation.vector + Vector3::new(d[0], d[1], d[2]);
    let q = iso.rotation * UnitQuaternion::from_scaled_axis(Vector3::new(d[3], d[4], d[5]));
    Isometry3::from_parts(t.into(), q)
}

fn validate_config(c: &ResampleConfig) -> Result<()> {
    for (name, v) in [
        ("jitter_scale", c.jitter_scale),
        ("min_std_linear", c.min_std_linear),
        ("min_std_angular", c.min_std_angular),
    ] {
        crate::error::check_finite(name, v)?;
        if v < 0.0 {
            return Err(DdafsError::InvalidArgument {
                name,
                reason: format!("must be non-negative, got {v}"),
            });
        }
    }
    if let Some(v) = c.max_std_noise_scale {
        check_positive("max_std_noise_scale", v)?;
    }
    if c.particles == Some(0) {
        return Err(DdafsError::NoParticles);
    }
    if let Some(p) = c.particles {
        check_limit("particles", p as f64, "MAX_PARTICLES", MAX_PARTICLES)?;
    }
    check_limit(
        "move_steps",
        c.move_steps as f64,
        "MAX_MOVE_STEPS",
        MAX_MOVE_STEPS,
    )?;
    crate::belief::moves::validate(c)
}

/// Checks log weights for `n` poses: one each, finite or `−∞`, at least one finite.
fn check_log_weights(n: usize, log_weights: &[Real]) -> Result<()> {
    if n != log_weights.len() {
        return Err(DdafsError::InvalidArgument {
            name: "log_weights",
            reason: format!(
                "{} log weights for {n} poses; one each expected",
                log_weights.len()
            ),
        });
    }
    if log_weights
        .iter()
        .any(|w| w.is_nan() || *w == Real::INFINITY)
        || !log_weights.iter().any(|w| w.is_finite())
    {
        return Err(DdafsError::InvalidArgument {
            name: "log_weights",
            reason: "must be finite or -inf, with at least one finite".into(),
        });
    }
    Ok(())
}

mod anneal;
pub use anneal::{AnnealConfig, AnnealSummary};

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::pose3::{rotation_error, translation_error};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use std::f64::consts::PI;

    fn models() -> Models3 {
        Models3 {
            contact: ContactModel3::new(0.001, 0.05)
                .unwrap()
                .with_stop_sigma(Some(0.001))
                .unwrap(),
            no_contact: NoContactModel3::new(0.003)
                .unwrap()
                .with_floor(1e-3)
                .unwrap(),
            plate: false,
            grid: None,
        }
    }

    fn part() -> Arc<Mesh> {
        Arc::new(Mesh::l_bracket(0.08, 0.05, 0.05, 0.01).unwrap())
    }

    fn truth() -> Pose3 {
        Pose3::new(0.3, 0.2, 0.004, 0.02, -0.015, 0.5).unwrap()
    }

    /// Probes with the ideal sensor (sphere cast) at the true pose: vertical ones onto the
    /// foot and the wall's top, horizontal ones onto the wall's faces and the foot's ends.
    fn probes(mesh: &Mesh, truth: &Pose3, r: Real) -> Vec<Evidence3> {
        let iso = truth.to_isometry();
        let local = [
            // (start, end) in the object frame.
            ([0.02, 0.0, 0.15], [0.02, 0.0, -0.05]),
            ([0.03, 0.015, 0.15], [0.03, 0.015, -0.05]),
            ([-0.035, -0.01, 0.15], [-0.035, -0.01, -0.05]),
            ([0.1, 0.0, 0.005], [-0.1, 0.0, 0.005]),
            ([0.1, 0.01, 0.03], [-0.1, 0.01, 0.03]),
            ([0.0, 0.1, 0.005], [0.0, -0.1, 0.005]),
            ([-0.01, -0.1, 0.03], [-0.01, 0.1, 0.03]),
            ([-0.15, 0.01, 0.03], [0.15, 0.01, 0.03]),
            ([0.02, 0.0, 0.08], [0.12, 0.0, 0.08]),
        ];
        local
            .iter()
            .map(|(a, b)| {
                let a = iso * Point3::new(a[0], a[1], a[2]);
                let b = iso * Point3::new(b[0], b[1], b[2]);
                let s = Sweep3::new(a, b, r).unwrap();
                match s.cast(mesh, &iso) {
                    None => Evidence3::Free(s),
                    Some(h) if h.travel == 0.0 => Evidence3::Blocked { start: a },
                    Some(h) => Evidence3::Contact {
                        travelled: s.truncated(h.travel),
                        contact: Contact3::new(h.point, Some(h.normal)).unwrap(),
                    },
                }
            })
            .collect()
    }

    fn prior(n: usize, seed: u64) -> ParticleBelief3 {
        let t = truth();
        let centre = Pose3::new(t.x + 0.002, t.y - 0.003, 0.0, 0.0, 0.0, t.yaw + 0.05).unwrap();
        ParticleBelief3::uniform(
            part(),
            &centre,
            [0.01, 0.01, 0.01, 0.05, 0.05, 0.15],
            n,
            0.004,
            models(),
            &mut ChaCha8Rng::seed_from_u64(seed),
        )
        .unwrap()
    }

    #[test]
    fn probes_localise_the_bracket_in_6_dof() {
        let mut b = prior(4000, 1);
        let t = truth();
        let mesh = b.mesh().clone();
        let ev = probes(&mesh, &t, 0.004);
        assert!(
            ev.iter()
                .filter(|e| matches!(e, Evidence3::Contact { .. }))
                .count()
                >= 7
        );
        assert!(ev.iter().any(|e| matches!(e, Evidence3::Free(_))));
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let cfg = ResampleConfig {
            move_steps: 2,
            ..ResampleConfig::default()
        };
        for e in ev {
            b.update(e).unwrap();
            if b.effective_sample_size() < 0.3 * b.len() as Real {
                b.resample_with(&cfg, &mut rng).unwrap();
            }
        }
        let m = b.mean();
        let sym = b.mesh().symmetry();
        assert!(translation_error(&m, &t) < 0.003, "{m:?}");
        assert!(rotation_error(&m, &t, &sym) < 0.05, "{m:?}");
        let c = b.covariance();
        assert!(c[(0, 0)].sqrt() < 0.005 && c[(5, 5)].sqrt() < 0.1, "{c}");
    }

    #[test]
    fn updates_are_transactional() {
        let mut b = prior(500, 2);
        let before = (b.poses(), b.log_weights().to_vec(), b.history().len());
        // A free sweep straight through the object's every particle: every weight vanishes
        // without a floor.
        let mut hard = b.models().clone();
        hard.no_contact = NoContactModel3::new(0.003).unwrap();
        let t = truth();
        let level: Vec<Pose3> = b.poses().iter().map(|p| Pose3 { z: t.z, ..*p }).collect();
        let mut hb = ParticleBelief3::new(b.mesh.clone(), &level, 0.004, hard).unwrap();
        let before_h = hb.poses();
        let through = Sweep3::new(
            Point3::new(t.x - 0.2, t.y, t.z + 0.005),
            Point3::new(t.x + 0.2, t.y, t.z + 0.005),
            0.004,
        )
        .unwrap();
        assert!(matches!(
            hb.update(Evidence3::Free(through)),
            Err(DdafsError::WeightsVanished { .. })
        ));
        assert_eq!(hb.poses(), before_h);
        assert!(hb.log_weights().iter().all(|&w| w == 0.0));
        assert!(hb.history().is_empty());
        // With the floor, the same sweep is a (heavy) penalty, not a veto.
        assert!(b.clone().update(Evidence3::Free(through)).is_ok());
        // A sweep of the wrong radius.
        let wrong = Sweep3::new(through.start(), through.end(), 0.01).unwrap();
        assert!(matches!(
            b.update(Evidence3::Free(wrong)),
            Err(DdafsError::RadiusMismatch { .. })
        ));
        assert_eq!(
            (b.poses(), b.log_weights().to_vec(), b.history().len()),
            before
        );
        // A bad resampling configuration.
        let bad = ResampleConfig {
            jitter_scale: -1.0,
            ..ResampleConfig::default()
        };
        assert!(b
            .resample_with(&bad, &mut ChaCha8Rng::seed_from_u64(0))
            .is_err());
        assert_eq!(b.poses(), before.0);
        assert!(ParticleBelief3::new(part(), &[], 0.004, models()).is_err());
        assert!(ParticleBelief3::new(part(), &[truth()], 0.0, models()).is_err());
        let nan = Pose3 {
            z: f64::NAN,
            ..truth()
        };
        assert!(ParticleBelief3::new(part(), &[nan], 0.004, models()).is_err());
    }

    #[test]
    fn mean_and_covariance_on_se3_handle_wrap_and_symmetry() {
        let mesh = Arc::new(Mesh::cuboid(0.1, 0.1, 0.05).unwrap());
        assert_eq!(mesh.symmetry().order(), 4);
        // Yaws straddling ±π, and copies a quarter-turn apart (the same square box).
        let poses: Vec<Pose3> = [
            PI - 0.02,
            -PI + 0.02,
            PI - 0.02 + PI / 2.0,
            -PI / 2.0 + 0.02,
        ]
        .iter()
        .map(|&yaw| Pose3::new(0.1, 0.2, 0.0, 0.0, 0.0, yaw).unwrap())
        .collect();
        let b = ParticleBelief3::new(mesh, &poses, 0.004, models()).unwrap();
        let m = b.mean();
        let target = Pose3::new(0.1, 0.2, 0.0, 0.0, 0.0, PI).unwrap();
        assert!(
            rotation_error(&m, &target, &b.mesh().symmetry()) < 1e-9,
            "{m:?}"
        );
        let c = b.covariance();
        assert!((c[(5, 5)] - 0.02 * 0.02).abs() < 1e-9, "{c}");
        assert!(c[(0, 0)].abs() < 1e-20 && c[(3, 3)].abs() < 1e-12);
        assert!(b.is_converged(0.001, 0.03) && !b.is_converged(0.001, 0.01));
        // Without symmetry, a roll spread is seen in the rotation block.
        let l = part();
        let poses: Vec<Pose3> = [-0.1, 0.1]
            .iter()
            .map(|&roll| Pose3::new(0.0, 0.0, 0.0, roll, 0.0, 3.0).unwrap())
            .collect();
        let b = ParticleBelief3::new(l, &poses, 0.004, models()).unwrap();
        let c = b.covariance();
        let m = b.mean();
        assert!(m.roll.abs() < 1e-12 && (m.yaw - 3.0).abs() < 1e-12, "{m:?}");
        // The roll axis, seen from the mean (yaw 3), is the body x axis.
        assert!((c[(3, 3)] - 0.01).abs() < 1e-9, "{c}");
    }

    #[test]
    fn hand_off_from_s2_keeps_x_y_yaw_and_weights() {
        use crate::belief::ParticleBelief;
        use crate::math::Pose2;
        use crate::models::ContactModel;
        let mesh = part();
        let planar: Vec<Pose2> = (0..50)
            .map(|i| Pose2::new(0.3 + 1e-3 * i as Real, 0.2, 0.1 * i as Real).unwrap())
            .collect();
        let w: Vec<Real> = (0..50).map(|i| 1.0 + i as Real).collect();
        let s2 = ParticleBelief::new(
            mesh.footprint(),
            &planar,
            0.004,
            Some(&w),
            ContactModel::PAPER,
        )
        .unwrap();
        let d = 3f64.to_radians();
        let prior = [(-0.01, 0.01), (-d, d), (-d, d)];
        let b = ParticleBelief3::from_planar(
            mesh.clone(),
            &s2,
            prior,
            0.004,
            models(),
            &mut ChaCha8Rng::seed_from_u64(3),
        )
        .unwrap();
        assert_eq!(b.len(), 50);
        assert_eq!(b.log_weights(), s2.log_weights());
        for (p, q) in b.poses().iter().zip(s2.poses()) {
            assert!((p.x - q.x).abs() < 1e-12 && (p.y - q.y).abs() < 1e-12);
            assert!(
                crate::math::wrap_angle(p.yaw - q.yaw).abs() < 1e-9,
                "{p:?} {q:?}"
            );
            assert!(p.z.abs() <= 0.01 && p.roll.abs() <= d + 1e-12 && p.pitch.abs() <= d + 1e-12);
        }
        let zs: Vec<Real> = b.poses().iter().map(|p| p.z).collect();
        assert!(zs.iter().any(|&z| z > 0.005) && zs.iter().any(|&z| z < -0.005));
        let bad = [(0.01, -0.01), (-d, d), (-d, d)];
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        assert!(
            ParticleBelief3::from_planar(mesh.clone(), &s2, bad, 0.004, models(), &mut rng)
                .is_err()
        );
        let nan = [(f64::NAN, 0.0), (-d, d), (-d, d)];
        assert!(ParticleBelief3::from_planar(mesh, &s2, nan, 0.004, models(), &mut rng).is_err());
    }

    #[test]
    fn early_rejection_matches_the_full_history() {
        let mesh = part();
        let t = truth();
        let mut ev = probes(&mesh, &t, 0.004);
        // A blocked start: the tip's sphere 1 mm into the foot's top.
        let iso = t.to_isometry();
        ev.push(Evidence3::Blocked {
            start: iso * Point3::new(0.02, 0.0, 0.01 + 0.003),
        });
        let mut rng = ChaCha8Rng::seed_from_u64(31);
        for (plate, gridded) in [(false, false), (true, false), (false, true), (true, true)] {
            let mut m = models();
            m.plate = plate;
            if gridded {
                m.grid = Some(mesh.distance_grid(0.002, 0.02).unwrap());
            }
            m.contact = m.contact.with_joint_faces(plate);
            let mut b = ParticleBelief3::new(mesh.clone(), &[t], 0.004, m.clone()).unwrap();
            b.history = ev.clone();
            let plan = MovePlan::new(&b.history, &m);
            let (mut acc, mut rej) = (0, 0);
            let mut parts = Vec::new();
            for _ in 0..300 {
                let d = Vector6::from_fn(|k, _| {
                    let s = if k < 3 { 0.002 } else { 0.02 };
                    s * rng.sample::<Real, _>(StandardNormal)
                });
                let cand = perturb(&iso, &d);
                let full = b.history_log_likelihood(&cand);
                let old = if full.is_finite() {
                    full + rng.random_range(-3.0..3.0)
                } else {
                    rng.random_range(-50.0..0.0)
                };
                let ln_u = rng.random::<Real>().ln();
                let want = (full != Real::NEG_INFINITY && ln_u < full - old).then_some(full);
                let got = accept_move(
                    &b.history, &plan, &mesh, &m, 0.004, &cand, old, ln_u, &mut parts,
                );
                assert_eq!(
                    got.map(Real::to_bits),
                    want.map(Real::to_bits),
                    "{plate} {gridded} {cand:?}"
                );
                if want.is_some() {
                    acc += 1;
                } else {
                    rej += 1;
                }
                // Every part, evaluated, is below its bound.
                for (e, bounds) in b.history.iter().zip(&plan.bounds) {
                    for (k, p) in [Part::Sweep, Part::Contact, Part::Stop]
                        .into_iter()
                        .enumerate()
                    {
                        let v = e.part(p, &mesh, &m, &cand, 0.004);
                        assert!(v <= bounds[k], "{e:?} {p:?}: {v} > {}", bounds[k]);
                    }
                }
            }
            assert!(acc > 20 && rej > 20, "{acc} accepted, {rej} rejected");
        }
    }

    #[test]
    fn identical_on_one_and_two_threads() {
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                let mut b = prior(3 * CHUNK, 5);
                let mesh = b.mesh().clone();
                let mut rng = ChaCha8Rng::seed_from_u64(6);
                for e in probes(&mesh, &truth(), 0.004).into_iter().take(4) {
                    b.update(e).unwrap();
                }
                let cfg = ResampleConfig {
                    move_steps: 1,
                    ..ResampleConfig::default()
                };
                b.resample_with(&cfg, &mut rng).unwrap();
                b.resample_with(&ResampleConfig::default(), &mut rng)
                    .unwrap();
                let ess = b.effective_sample_size();
                (
                    b.poses(),
                    b.log_weights().to_vec(),
                    b.log_likelihoods().to_vec(),
                    ess.to_bits(),
                    b.mean(),
                )
            })
        };
        let (a, b) = (run(1), run(2));
        assert!(a == b, "results differ between 1 and 2 threads");
    }
}
