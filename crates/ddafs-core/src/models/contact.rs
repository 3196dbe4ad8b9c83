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
    /// Friction-aware normals and points (see [`ContactModel::with_friction`]); `None` is
    /// the paper's frictionless Eq. 15.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    friction: Option<Friction>,
    /// The spurious-contact mixture (see [`ContactModel::with_spurious`]); `None` is the
    /// paper's pure model.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    spurious: Option<Spurious>,
}

/// Which contact point the sensor reports when friction tilts the force.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum ReportedPoint {
    /// The frictionless wrench model (`sensing::contact_from_wrench`): the sphere point
    /// opposite the measured force, displaced from the true contact by
    /// `r [(1 − cos θ) n + sin θ t]` when the force is tilted by θ.
    #[default]
    Frictionless,
    /// The line-of-action model (`sensing::contact_from_wrench_on_line`): the true contact.
    Line,
}

/// Coulomb friction between the tip and the object, for [`ContactModel::with_friction`]:
/// μ uniform over `[mu_min, mu_max]` (equal for a known μ).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Friction {
    /// Smallest μ of the prior.
    pub mu_min: Real,
    /// Largest μ of the prior.
    pub mu_max: Real,
    /// Which point the sensor reports.
    #[serde(default)]
    pub point: ReportedPoint,
    /// Whether the tip may stick: an approach within the friction cone (α < atan μ) then
    /// tilts the force by α only. A stiff position-controlled arm forces the tip along its
    /// path, so it slides at any approach angle and the tilt is atan μ (false, the default).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub stick: bool,
    /// Shared μ: with `grid` ≥ 2 values the particle belief marginalises one μ, common to
    /// every contact, over that many values across the prior
    /// (`L(D | q) = (1/K) Σ_k Π_c L(c | q, μ_k)`); 0 (the default) weighs each contact
    /// with the whole tilt interval on its own.
    #[serde(default, skip_serializing_if = "is_zero_usize")]
    pub grid: usize,
}

fn is_zero_usize(v: &usize) -> bool {
    *v == 0
}

/// The largest shared-μ grid ([`Friction::with_grid`]).
pub const MAX_MU_GRID: usize = 64;

impl Friction {
    /// μ uniform over `[mu_min, mu_max]`. Errors: negative or non-finite bounds, or
    /// `mu_min > mu_max`.
    pub fn new(mu_min: Real, mu_max: Real, point: ReportedPoint) -> Result<Self> {
        for (name, v) in [("friction.min", mu_min), ("friction.max", mu_max)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(DdafsError::InvalidArgument {
                    name,
                    reason: format!("must be a finite non-negative coefficient, got {v}"),
                });
            }
        }
        if mu_min > mu_max {
            return Err(DdafsError::InvalidArgument {
                name: "friction.min",
                reason: format!("must not exceed friction.max ({mu_min} > {mu_max})"),
            });
        }
        Ok(Self {
            mu_min,
            mu_max,
            point,
            stick: false,
            grid: 0,
        })
    }

    /// The same friction with one μ shared by every contact, marginalised over `k` values
    /// across the prior (0: each contact weighed with the whole interval on its own).
    /// Errors: 1 or more than [`MAX_MU_GRID`] values.
    pub fn with_grid(mut self, k: usize) -> Result<Self> {
        if k == 1 || k > MAX_MU_GRID {
            return Err(DdafsError::InvalidArgument {
                name: "friction.grid",
                reason: format!("must be 0 (off) or within [2, {MAX_MU_GRID}], got {k}"),
            });
        }
        self.grid = k;
        Ok(self)
    }

    /// The μ values of the shared-μ grid, if it is on and the prior is an interval.
    pub fn shared_grid(&self) -> Option<Vec<Real>> {
        (self.grid >= 2 && self.mu_max > self.mu_min).then(|| self.grid(self.grid))
    }

    /// The same friction with sticking inside the cone allowed (`true`) or not.
    pub fn with_sticking(mut self, stick: bool) -> Self {
        self.stick = stick;
        self
    }

    /// A known μ.
    pub fn known(mu: Real, point: ReportedPoint) -> Result<Self> {
        Self::new(mu, mu, point)
    }

    /// The grid of `n` values of μ across the prior (one value for a known μ).
    pub fn grid(&self, n: usize) -> Vec<Real> {
        if n <= 1 || self.mu_max == self.mu_min {
            return vec![0.5 * (self.mu_min + self.mu_max)];
        }
        (0..n)
            .map(|k| self.mu_min + (self.mu_max - self.mu_min) * k as Real / (n - 1) as Real)
            .collect()
    }
}

/// The spurious-contact component of the mixture of [`ContactModel::with_spurious`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Spurious {
    /// Prior probability ε that a stop is spurious (the tip stopped in free space).
    pub epsilon: Real,
    /// Area A, m², of the region over which a spurious contact point is uniform.
    pub area: Real,
}

/// The friction term of a prepared contact.
#[derive(Clone, Copy, Debug, PartialEq)]
struct PreparedFriction {
    /// atan μ_min and atan μ_max: the force's tilt while sliding.
    th_lo: Real,
    th_hi: Real,
    /// The sweep's unit direction, if it moved.
    dir: Option<(Real, Real)>,
    /// Tip radius for the reported point's shift (0: no shift).
    shift_radius: Real,
    /// √(2π) σ_n, for the normaliser of the tilt interval.
    sqrt_2pi_sn: Real,
    /// Sticking inside the friction cone.
    stick: bool,
    /// `(sin, cos)` of `th_hi`, for the point's shift at a known μ.
    sc_hi: (Real, Real),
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
    friction: Option<PreparedFriction>,
    /// `(ln(1 − ε), ln ε + ln c_spurious)` of the mixture.
    spurious: Option<(Real, Real)>,
}

impl ContactModel {
    /// The paper's robot settings: σ_P = 5 mm, σ_n = 6°.
    pub const PAPER: ContactModel = ContactModel {
        sigma_p: 0.005,
        sigma_n: 6.0 * PI / 180.0,
        vertex_normals: false,
        stop_sigma: None,
        friction: None,
        spurious: None,
    };

    /// A model with point noise `sigma_p` (metres) and normal noise `sigma_n` (radians).
    pub fn new(sigma_p: Real, sigma_n: Real) -> Result<Self> {
        Ok(Self {
            sigma_p: check_positive("sigma_p", sigma_p)?,
            sigma_n: check_positive("sigma_n", sigma_n)?,
            vertex_normals: false,
            stop_sigma: None,
            friction: None,
            spurious: None,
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

    /// The same model with friction-aware normals and points (`Some`), or the paper's
    /// frictionless Eq. 15 (`None`).
    ///
    /// A tip sliding along a face with sliding direction t feels Coulomb friction −μ F_n t,
    /// so the measured force, and with it the measured normal, is the face normal n tilted
    /// by θ = atan μ away from the sliding direction: `normalize(n − μ t)`. For a sweep of
    /// direction d, `t = normalize(d − (d·n) n)`. A stiff position-controlled arm drives the
    /// tip along its path, so it slides at any approach angle α ≠ 0 and θ = atan μ; with
    /// [`Friction::with_sticking`] (compliant or force-controlled motion) an approach within
    /// the friction cone (α below atan μ) sticks and the force opposes the motion (θ = α).
    /// The measured normal's tilt towards −t is compared with the interval
    /// `[atan μ_min, atan μ_max]` (each end clipped to α when sticking): zero deviation inside,
    /// Gaussian σ_n beyond (the same distance-to-a-cone machinery as the vertex normals),
    /// normalised by `1 / (√(2π) σ_n + width)`. With [`ReportedPoint::Frictionless`] the
    /// point term compares the measured point with the point that wrench model reports,
    /// `p + r [(1 − cos θ) n + sin θ t]`, at the tilt θ in the interval nearest the measured
    /// one. At a vertex (vertex normals on) the cone's deviation is reduced by atan μ_max.
    /// Without a sweep direction ([`prepare`](Self::prepare)) the tilt may go either way:
    /// the deviation is `max(0, |Δ_fn| − atan μ_max)` and the point is not shifted.
    pub fn with_friction(mut self, friction: Option<Friction>) -> Self {
        self.friction = friction;
        self
    }

    /// The friction model, if on.
    pub fn friction(&self) -> Option<Friction> {
        self.friction
    }

    /// The same model as the mixture `L = (1 − ε) L_contact + ε L_spurious` with prior
    /// probability `epsilon` of a spurious stop (the tip stopped in free space, e.g. on a
    /// force spike), or the pure model for `epsilon = 0`.
    ///
    /// Under the spurious hypothesis the reported point and normal carry no information
    /// about the pose: the point is uniform over the region of area `area` (m²), the
    /// normal uniform over [0, 2π), and, with the stop-position term, the stop's signed
    /// distance uniform over a length √`area`. So
    /// `L_spurious = 1 / (A · 2π · √A)` (m⁻³ rad⁻¹, the units of Eq. 15 with the stop
    /// term; without a normal the 2π, without a stop term the √A are left out). The
    /// travelled sweep up to the stop is no-contact evidence under both hypotheses (the
    /// belief applies it as for any contact). Errors: ε outside [0, 1), a non-positive area.
    pub fn with_spurious(mut self, epsilon: Real, area: Real) -> Result<Self> {
        if !(epsilon.is_finite() && (0.0..1.0).contains(&epsilon)) {
            return Err(DdafsError::InvalidArgument {
                name: "spurious_contact",
                reason: format!("must be within [0, 1), got {epsilon}"),
            });
        }
        check_positive("spurious_area", area)?;
        self.spurious = (epsilon > 0.0).then_some(Spurious { epsilon, area });
        Ok(self)
    }

    /// The spurious-contact mixture, if on (ε > 0).
    pub fn spurious(&self) -> Option<Spurious> {
        self.spurious
    }

    /// As [`prepare_at_stop`](Self::prepare_at_stop) for the contact that ended `sweep` (as
    /// travelled): the stop is its end, the tip radius its radius, and with friction on its
    /// direction gives the sliding direction on each face.
    pub fn prepare_for_sweep(
        &self,
        contact: &Contact,
        sweep: &crate::geometry::Sweep,
    ) -> PreparedContact {
        let mut pc = self.prepare_at_stop(contact, sweep.end(), sweep.radius());
        if let Some(fr) = &mut pc.friction {
            if sweep.length() > 0.0 {
                let d = sweep.direction();
                fr.dir = Some((d.x, d.y));
                if self
                    .friction
                    .is_some_and(|f| f.point == ReportedPoint::Frictionless)
                {
                    fr.shift_radius = sweep.radius();
                }
            }
        }
        pc
    }

    /// This prepared contact with μ fixed at `mu` (for the posterior over μ), keeping
    /// everything else; unchanged when friction is off.
    pub fn with_known_mu(pc: &PreparedContact, mu: Real) -> PreparedContact {
        let mut out = *pc;
        if let Some(fr) = &mut out.friction {
            fr.th_lo = mu.atan();
            fr.th_hi = fr.th_lo;
            fr.sc_hi = fr.th_hi.sin_cos();
        }
        out
    }

    /// Whether this prepared contact has friction on.
    pub fn has_friction(pc: &PreparedContact) -> bool {
        pc.friction.is_some()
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
            if let (Some(sp), Some(v)) = (self.spurious, pc.spurious.as_mut()) {
                // The stop's signed distance is uniform over √A under the spurious hypothesis.
                v.1 -= 0.5 * sp.area.ln();
            }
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
        let friction = self.friction.map(|f| PreparedFriction {
            th_lo: f.mu_min.atan(),
            th_hi: f.mu_max.atan(),
            dir: None,
            shift_radius: 0.0,
            sqrt_2pi_sn: (2.0 * PI).sqrt() * self.sigma_n,
            stick: f.stick,
            sc_hi: f.mu_max.atan().sin_cos(),
        });
        if friction.is_some() && normal_angle.is_some() {
            // The friction branch normalises the normal term per face (the interval's width).
            log_norm += ln_sqrt_2pi + self.sigma_n.ln();
        }
        let spurious = self.spurious.map(|sp| {
            let mut ln_c = -sp.area.ln();
            if normal_angle.is_some() {
                ln_c -= (2.0 * PI).ln();
            }
            ((-sp.epsilon).ln_1p(), sp.epsilon.ln() + ln_c)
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
            friction,
            spurious,
        }
    }

    /// `ln P(C | q)` (log of Eq. 15) for a pose given by `x`, `y`, `yaw` and its cosine and sine.
    /// Finite for every finite input: the log form never underflows.
    /// With the spurious mixture on, `ln((1 − ε) L_contact + ε L_spurious)`.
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
        let l = if pc.friction.is_some() {
            Self::friction_log_likelihood(shape, pc, x, y, yaw, cos_yaw, sin_yaw)
        } else {
            Self::pure_log_likelihood(shape, pc, x, y, yaw, cos_yaw, sin_yaw)
        };
        match pc.spurious {
            None => l,
            Some((ln_keep, ln_spur)) => log_add_exp(ln_keep + l, ln_spur),
        }
    }

    /// `ln L_contact` of the contact hypothesis alone (no spurious mixture), for the
    /// posterior probability that a contact was spurious.
    #[inline]
    pub fn contact_log_likelihood_prepared(
        shape: &ConvexPolygon,
        pc: &PreparedContact,
        (x, y, yaw, c, s): (Real, Real, Real, Real, Real),
    ) -> Real {
        if pc.friction.is_some() {
            Self::friction_log_likelihood(shape, pc, x, y, yaw, c, s)
        } else {
            Self::pure_log_likelihood(shape, pc, x, y, yaw, c, s)
        }
    }

    /// `ln(ε L_spurious)` and `ln(1 − ε)` of a prepared contact, if the mixture is on.
    pub fn spurious_terms(pc: &PreparedContact) -> Option<(Real, Real)> {
        pc.spurious
    }

    /// The paper's Eq. 15 (with the optional vertex normals and stop term).
    #[inline]
    fn pure_log_likelihood(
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
            // The normal's term only lowers `e` (it subtracts a square): a face whose point
            // term alone does not beat the best cannot win, so its normal is not needed.
            // Exact: `a − b ≤ a` for b ≥ 0 in floating point, and a NaN is never skipped.
            if e <= best {
                continue;
            }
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

    /// Eq. 15 with the friction-aware normals and points of [`with_friction`](Self::with_friction).
    #[inline]
    #[allow(clippy::too_many_arguments)]
    fn friction_log_likelihood(
        shape: &ConvexPolygon,
        pc: &PreparedContact,
        x: Real,
        y: Real,
        yaw: Real,
        cos_yaw: Real,
        sin_yaw: Real,
    ) -> Real {
        let fr = pc.friction.as_ref().expect("friction branch");
        let dx = pc.px - x;
        let dy = pc.py - y;
        let lx0 = cos_yaw * dx + sin_yaw * dy;
        let ly0 = -sin_yaw * dx + cos_yaw * dy;
        let local_normal = pc.normal_angle.map(|phi| phi - yaw);
        // The sweep's direction in the object frame.
        let dir = fr
            .dir
            .map(|(ux, uy)| (cos_yaw * ux + sin_yaw * uy, -sin_yaw * ux + cos_yaw * uy));
        let mut best = Real::NEG_INFINITY;
        let faces = shape.faces();
        let m = faces.len();
        for (k, f) in faces.iter().enumerate() {
            // The tilt interval [lo, hi] towards −t and the sign that maps a signed angle
            // from n to a tilt towards −t.
            let (lo, hi, side, t_sign) = match dir {
                Some((ux, uy)) => {
                    let dn = ux * f.normal.x + uy * f.normal.y;
                    let de = ux * f.direction.x + uy * f.direction.y;
                    let into = -dn;
                    let ade = de.abs();
                    // Approach angle α from the inward normal; sticking below atan μ.
                    let clip = |th: Real| -> Real {
                        if fr.stick && into > 0.0 && ade < th.tan() * into {
                            ade.atan2(into)
                        } else {
                            th
                        }
                    };
                    let t_sign = if de >= 0.0 { 1.0 } else { -1.0 };
                    // −t = −t_sign e; the tilt towards −t is positive in the sense of
                    // cross(n, −t).
                    let cross_ne = f.normal.x * f.direction.y - f.normal.y * f.direction.x;
                    (clip(fr.th_lo), clip(fr.th_hi), -t_sign * cross_ne, t_sign)
                }
                None => (0.0, fr.th_hi, 0.0, 0.0),
            };
            let dev_face = |phi: Real| -> (Real, Real) {
                let psi = wrap_angle_near(phi - f.normal_angle);
                if dir.is_some() {
                    let tau = side * psi;
                    let th = tau.clamp(lo, hi);
                    (tau - th, th)
                } else {
                    ((psi.abs() - hi).max(0.0), 0.0)
                }
            };
            // The tilt used for the point's shift: the nearest to the measured one.
            let (dn_face, theta) = match local_normal {
                Some(phi) => {
                    let (d, th) = dev_face(phi);
                    (Some(d), th)
                }
                None => (None, 0.5 * (lo + hi)),
            };
            let (mut lx, mut ly) = (lx0, ly0);
            if fr.shift_radius > 0.0 && dir.is_some() && theta != 0.0 {
                let (st, ct) = if theta == fr.th_hi {
                    fr.sc_hi
                } else {
                    theta.sin_cos()
                };
                let a = fr.shift_radius * (1.0 - ct);
                let b = fr.shift_radius * st * t_sign;
                lx -= a * f.normal.x + b * f.direction.x;
                ly -= a * f.normal.y + b * f.direction.y;
            }
            let wx = lx - f.a.x;
            let wy = ly - f.a.y;
            let t_raw = wx * f.direction.x + wy * f.direction.y;
            let t = t_raw.clamp(0.0, f.length);
            let ex = wx - t * f.direction.x;
            let ey = wy - t * f.direction.y;
            let mut e = -(ex * ex + ey * ey) * pc.inv_2sp2;
            if let (Some(phi), Some(dface)) = (local_normal, dn_face) {
                let width = if dir.is_some() { hi - lo } else { 2.0 * hi };
                let dn = if pc.vertex_normals && t_raw >= f.length {
                    (cone_deviation(phi, f.normal_angle, f.exterior) - fr.th_hi).max(0.0)
                } else if pc.vertex_normals && t_raw <= 0.0 {
                    let g = &faces[(k + m - 1) % m];
                    (cone_deviation(phi, g.normal_angle, g.exterior) - fr.th_hi).max(0.0)
                } else {
                    dface
                };
                e -= dn * dn * pc.inv_2sn2 + (fr.sqrt_2pi_sn + width).ln();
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

/// `ln(e^a + e^b)` without overflow; exact when one side is −∞.
#[inline]
pub fn log_add_exp(a: Real, b: Real) -> Real {
    let (hi, lo) = if a >= b { (a, b) } else { (b, a) };
    if lo == Real::NEG_INFINITY {
        return hi;
    }
    hi + (lo - hi).exp().ln_1p()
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

    /// The rectangle 0.2 × 0.1 at the origin, a sweep of direction `d` ending at `end`.
    fn friction_setup(d: Vector2, end: Point2) -> (ConvexPolygon, crate::geometry::Sweep) {
        let r = ConvexPolygon::rectangle(0.2, 0.1).unwrap();
        let d = d / d.norm();
        let start = end - d * 0.1;
        (r, crate::geometry::Sweep::new(start, end, 0.0125).unwrap())
    }

    fn eval_sweep(
        m: &ContactModel,
        r: &ConvexPolygon,
        c: &Contact,
        s: &crate::geometry::Sweep,
    ) -> f64 {
        let pc = m.prepare_for_sweep(c, s);
        ContactModel::log_likelihood_prepared(r, &pc, 0.0, 0.0, 0.0, 1.0, 0.0)
    }

    #[test]
    fn friction_tilts_the_normal_away_from_the_slide() {
        // Sliding up (+y) along the +x face at 45°: the force tilts towards −y by atan μ.
        let mu: f64 = 0.3;
        let th = mu.atan();
        let radius = 0.0125;
        let (r, sw) = friction_setup(Vector2::new(-1.0, 1.0), Point2::new(0.1 + radius, 0.0));
        let line = ContactModel::PAPER
            .with_friction(Some(Friction::known(mu, ReportedPoint::Line).unwrap()));
        let peak = -(2.0 * PI).ln() - 0.005f64.ln() - ContactModel::PAPER.sigma_n().ln();
        let tilted = Vector2::new(th.cos(), -th.sin());
        let c = Contact::new(Point2::new(0.1, 0.0), Some(tilted)).unwrap();
        assert!((eval_sweep(&line, &r, &c, &sw) - peak).abs() < 1e-9);
        // The paper's model sees the tilt as a deviation of atan μ.
        let paper = eval_sweep(&ContactModel::PAPER, &r, &c, &sw);
        let sn = ContactModel::PAPER.sigma_n();
        assert!((paper - (peak - th * th / (2.0 * sn * sn))).abs() < 1e-9);
        // The other side (towards the slide) is 2 atan μ from the predicted tilt.
        let wrong = Contact::new(
            Point2::new(0.1, 0.0),
            Some(Vector2::new(th.cos(), th.sin())),
        )
        .unwrap();
        let v = eval_sweep(&line, &r, &wrong, &sw);
        assert!((v - (peak - (2.0 * th).powi(2) / (2.0 * sn * sn))).abs() < 1e-9);
        // Sliding the other way (−y) flips the side.
        let (_, down) = friction_setup(Vector2::new(-1.0, -1.0), Point2::new(0.1 + radius, 0.0));
        assert!((eval_sweep(&line, &r, &wrong, &down) - peak).abs() < 1e-9);
        // The frictionless wrench model reports the sphere point opposite the force:
        // p + r [(1 − cos θ) n + sin θ t], t = +y.
        let shifted = ContactModel::PAPER.with_friction(Some(
            Friction::known(mu, ReportedPoint::Frictionless).unwrap(),
        ));
        let reported = Point2::new(0.1 + radius * (1.0 - th.cos()), radius * th.sin());
        let c2 = Contact::new(reported, Some(tilted)).unwrap();
        assert!((eval_sweep(&shifted, &r, &c2, &sw) - peak).abs() < 1e-9);
        // The line model takes that point as the contact: r (1 − cos θ) off the face.
        let off = radius * (1.0 - th.cos());
        let v = eval_sweep(&line, &r, &c2, &sw);
        assert!((v - (peak - off * off / (2.0 * 0.005f64.powi(2)))).abs() < 1e-9);
        // Without a sweep direction the tilt may go either way, and the point is not shifted.
        // normalised over the interval [−atan μ, atan μ].
        let either =
            -0.5 * (2.0 * PI).ln() - 0.005f64.ln() - ((2.0 * PI).sqrt() * sn + 2.0 * th).ln();
        let q0 = Pose2::new(0.0, 0.0, 0.0).unwrap();
        assert!((line.log_likelihood(&r, &q0, &wrong) - either).abs() < 1e-9);
        assert!((line.log_likelihood(&r, &q0, &c) - either).abs() < 1e-9);
    }

    #[test]
    fn friction_sticks_inside_the_cone_and_marginalises_an_interval() {
        let radius = 0.0125;
        let sn = ContactModel::PAPER.sigma_n();
        // Approaching 10° off the inward normal with μ = 0.5 (cone 26.6°): the tip sticks
        // and the force opposes the motion, tilted by 10°, not atan μ.
        let a = 10f64.to_radians();
        let d = Vector2::new(-a.cos(), a.sin());
        let (r, sw) = friction_setup(d, Point2::new(0.1 + radius, 0.0));
        let m = ContactModel::PAPER.with_friction(Some(
            Friction::known(0.5, ReportedPoint::Line)
                .unwrap()
                .with_sticking(true),
        ));
        let peak = -(2.0 * PI).ln() - 0.005f64.ln() - sn.ln();
        // Without sticking (the default) the tip slides and the tilt is atan μ.
        let sliding = ContactModel::PAPER
            .with_friction(Some(Friction::known(0.5, ReportedPoint::Line).unwrap()));
        let th = 0.5f64.atan();
        let m_slide = Vector2::new(th.cos(), -th.sin());
        let c_slide = Contact::new(Point2::new(0.1, 0.0), Some(m_slide)).unwrap();
        assert!((eval_sweep(&sliding, &r, &c_slide, &sw) - peak).abs() < 1e-9);
        let against = Contact::new(Point2::new(0.1, 0.0), Some(-d)).unwrap();
        assert!((eval_sweep(&m, &r, &against, &sw) - peak).abs() < 1e-9);
        let face = Contact::new(Point2::new(0.1, 0.0), Some(Vector2::new(1.0, 0.0))).unwrap();
        assert!((eval_sweep(&m, &r, &face, &sw) - (peak - a * a / (2.0 * sn * sn))).abs() < 1e-9);
        // μ uniform over [0.2, 0.6] while sliding at 45°: any tilt in [atan 0.2, atan 0.6]
        // fits, normalised by 1 / (√(2π) σ_n + width).
        let (_, sw45) = friction_setup(Vector2::new(-1.0, 1.0), Point2::new(0.1 + radius, 0.0));
        let m2 = ContactModel::PAPER
            .with_friction(Some(Friction::new(0.2, 0.6, ReportedPoint::Line).unwrap()));
        let width = 0.6f64.atan() - 0.2f64.atan();
        let flat = -0.5 * (2.0 * PI).ln() - 0.005f64.ln() - ((2.0 * PI).sqrt() * sn + width).ln();
        for mu in [0.2f64, 0.4, 0.6] {
            let th = mu.atan();
            let c = Contact::new(
                Point2::new(0.1, 0.0),
                Some(Vector2::new(th.cos(), -th.sin())),
            )
            .unwrap();
            assert!((eval_sweep(&m2, &r, &c, &sw45) - flat).abs() < 1e-9, "{mu}");
        }
        // Beyond the interval: Gaussian in the distance to its nearer end.
        let th = 0.6f64.atan() + 0.05;
        let c = Contact::new(
            Point2::new(0.1, 0.0),
            Some(Vector2::new(th.cos(), -th.sin())),
        )
        .unwrap();
        let v = eval_sweep(&m2, &r, &c, &sw45);
        assert!((v - (flat - 0.05f64.powi(2) / (2.0 * sn * sn))).abs() < 1e-9);
        // A known μ is the interval of zero width: the Gaussian normaliser of Eq. 15.
        assert!(Friction::new(0.6, 0.2, ReportedPoint::Line).is_err());
        assert!(Friction::known(-0.1, ReportedPoint::Line).is_err());
        assert!(Friction::known(f64::NAN, ReportedPoint::Line).is_err());
        assert_eq!(
            Friction::new(0.2, 0.6, ReportedPoint::Line)
                .unwrap()
                .grid(3),
            vec![0.2, 0.4, 0.6]
        );
    }

    #[test]
    fn friction_off_is_the_paper_model_bit_for_bit() {
        let r = ConvexPolygon::rectangle(0.2, 0.1).unwrap();
        let (_, sw) = friction_setup(Vector2::new(-1.0, 0.3), Point2::new(0.11, 0.01));
        let base = ContactModel::PAPER
            .with_vertex_normals(true)
            .with_stop_sigma(Some(0.002))
            .unwrap();
        let same = base.with_friction(None).with_spurious(0.0, 0.4).unwrap();
        assert_eq!(same, base);
        for (k, yaw) in [0.0f64, 0.3, 2.0, 4.0].iter().enumerate() {
            let c = Contact::new(
                Point2::new(0.1 + 0.01 * k as f64, -0.02),
                Some(Vector2::new(1.0, 0.2 * k as f64)),
            )
            .unwrap();
            let (s, co) = yaw.sin_cos();
            let a = ContactModel::log_likelihood_prepared(
                &r,
                &base.prepare_for_sweep(&c, &sw),
                0.01,
                0.0,
                *yaw,
                co,
                s,
            );
            let b = ContactModel::log_likelihood_prepared(
                &r,
                &base.prepare_at_stop(&c, sw.end(), sw.radius()),
                0.01,
                0.0,
                *yaw,
                co,
                s,
            );
            assert_eq!(a.to_bits(), b.to_bits());
        }
    }

    #[test]
    fn spurious_mixture_has_the_documented_constant_and_limits() {
        let r = ConvexPolygon::rectangle(0.2, 0.1).unwrap();
        let q = Pose2::new(0.0, 0.0, 0.0).unwrap();
        let area = 0.4;
        let eps = 0.05;
        let pure = ContactModel::PAPER;
        let mix = pure.with_spurious(eps, area).unwrap();
        assert_eq!(mix.spurious(), Some(Spurious { epsilon: eps, area }));
        // On the face: (1 − ε) L + ε / (2π A).
        let c = Contact::new(Point2::new(0.1, 0.0), Some(Vector2::new(1.0, 0.0))).unwrap();
        let l = pure.likelihood(&r, &q, &c);
        let want = (1.0 - eps) * l + eps / (2.0 * PI * area);
        assert!((mix.likelihood(&r, &q, &c) / want - 1.0).abs() < 1e-12);
        // Far from the object the pure model is ~0 and the mixture is ε L_spurious.
        let far = Contact::new(Point2::new(0.5, 0.5), Some(Vector2::new(0.0, 1.0))).unwrap();
        let ll = mix.log_likelihood(&r, &q, &far);
        assert!((ll - (eps / (2.0 * PI * area)).ln()).abs() < 1e-9);
        assert!(pure.log_likelihood(&r, &q, &far) < -1000.0);
        // Without a normal the 2π is left out; with the stop term a √A is added.
        let far_pt = Contact::new(Point2::new(0.5, 0.5), None).unwrap();
        assert!((mix.log_likelihood(&r, &q, &far_pt) - (eps / area).ln()).abs() < 1e-9);
        let ms = mix.with_stop_sigma(Some(0.002)).unwrap();
        let pc = ms.prepare_at_stop(&far, Point2::new(0.5, 0.51), 0.0125);
        let v = ContactModel::log_likelihood_prepared(&r, &pc, 0.0, 0.0, 0.0, 1.0, 0.0);
        assert!((v - (eps / (2.0 * PI * area * area.sqrt())).ln()).abs() < 1e-9);
        // ε → 0: the pure model bit for bit at ε = 0, and continuously below.
        let zero = pure.with_spurious(0.0, area).unwrap();
        assert_eq!(zero.spurious(), None);
        assert_eq!(
            zero.log_likelihood(&r, &q, &c).to_bits(),
            pure.log_likelihood(&r, &q, &c).to_bits()
        );
        let tiny = pure.with_spurious(1e-12, area).unwrap();
        assert!((tiny.log_likelihood(&r, &q, &c) - pure.log_likelihood(&r, &q, &c)).abs() < 1e-11);
        // Validation.
        for bad in [-0.1, 1.0, 1.5, f64::NAN] {
            let e = pure.with_spurious(bad, area).unwrap_err();
            assert!(e.to_string().contains("spurious_contact"), "{e}");
        }
        assert!(pure.with_spurious(0.1, 0.0).is_err());
        assert_eq!(log_add_exp(f64::NEG_INFINITY, 1.0), 1.0);
        assert!((log_add_exp(0.0, 0.0) - 2f64.ln()).abs() < 1e-15);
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
