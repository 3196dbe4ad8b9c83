//! S2's estimator: a particle filter over (x, y, yaw) with the polygon model.

use std::f64::consts::TAU;

use nalgebra::{Matrix2, Matrix3, SymmetricEigen};
use rand::Rng;
use rayon::prelude::*;

use crate::belief::grid::GridBelief;
use crate::belief::weights::{deterministic_sum, max_value, normalized, CHUNK};
use crate::error::{check_positive, DdafsError, Result};
use crate::geometry::{AreaScratch, Bounds, ConvexPolygon, Sweep};
use crate::math::{wrap_positive, wrap_to_period, Point2, Pose2, Real};
use crate::models::contact::{ContactModel, PreparedContact};
use crate::models::swept_area::{max_sweepable_area, NoContactModel, SweptAreaModel};
use crate::models::Contact;

/// Log-weight gap below the maximum at which a particle's probability is zero in double
/// precision (`exp(-745.2)` underflows); such particles are pruned, as the paper does.
pub const PRUNE_LOG_GAP: Real = 745.0;

/// One measurement the belief has incorporated: a sweep as travelled, its contact if any,
/// and its `A_max` (Eq. 13).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Evidence {
    /// The sweep as travelled.
    pub sweep: Sweep,
    /// The contact at its end, if any.
    pub contact: Option<Contact>,
    /// `A_max(τ)` of the sweep.
    pub a_max: Real,
    /// The tip was blocked at the start: the disc `sweep` touches the object.
    pub blocked: bool,
    prepared: Option<PreparedContact>,
    /// ε of the spurious-contact mixture, for a blocked start.
    spurious: Option<Real>,
}

impl Evidence {
    /// Evidence of a sweep, its contact (if any) and whether it was blocked at its start.
    pub fn new(
        sweep: Sweep,
        contact: Option<Contact>,
        a_max: Real,
        blocked: bool,
        model: &ContactModel,
    ) -> Self {
        Self {
            sweep,
            contact,
            a_max,
            blocked,
            prepared: contact.map(|c| model.prepare_for_sweep(&c, &sweep)),
            spurious: model.spurious().map(|sp| sp.epsilon),
        }
    }

    /// The contact prepared for evaluation, if any.
    pub fn prepared_contact(&self) -> Option<&PreparedContact> {
        self.prepared.as_ref()
    }

    /// `ln P(m | q)` of this evidence (Eq. 11–13 and 15) for the pose `(x, y, yaw)` with
    /// `cos(yaw)` and `sin(yaw)`. A blocked start counts as a contact of the disc at the
    /// start (Eq. 12, `P(C | A_int)`), with no point or normal; with the spurious mixture,
    /// `(1 − ε) P(C | A_int) + ε` (a spurious force fired at the start).
    #[inline]
    pub fn log_likelihood(
        &self,
        shape: &ConvexPolygon,
        nc: &NoContactModel,
        (x, y, yaw, c, s): (Real, Real, Real, Real, Real),
        scr: &mut AreaScratch,
    ) -> Real {
        let m = SweptAreaModel::with_a_max(shape, &self.sweep, self.a_max);
        self.log_likelihood_in(&m, shape, nc, (x, y, yaw, c, s), scr)
    }

    /// As [`log_likelihood`](Self::log_likelihood) with the sweep's area model built once
    /// by the caller (`SweptAreaModel::with_a_max(shape, &self.sweep, self.a_max)`), for
    /// loops over many poses.
    #[inline]
    pub fn log_likelihood_in(
        &self,
        m: &SweptAreaModel<'_>,
        shape: &ConvexPolygon,
        nc: &NoContactModel,
        q: (Real, Real, Real, Real, Real),
        scr: &mut AreaScratch,
    ) -> Real {
        self.log_likelihood_reach(m, shape, nc, q, m.in_reach(q.0, q.1), scr)
    }

    /// As [`log_likelihood_in`](Self::log_likelihood_in) with `in_reach =
    /// m.in_reach(x, y)` already known, so that a loop tests it once.
    #[inline(always)]
    pub(crate) fn log_likelihood_reach(
        &self,
        m: &SweptAreaModel<'_>,
        shape: &ConvexPolygon,
        nc: &NoContactModel,
        (x, y, yaw, c, s): (Real, Real, Real, Real, Real),
        in_reach: bool,
        scr: &mut AreaScratch,
    ) -> Real {
        if self.blocked {
            let l = if in_reach {
                let a = m.area(x, y, c, s, scr);
                nc.contact_log_likelihood(a, self.a_max)
            } else {
                Real::NEG_INFINITY
            };
            return match self.spurious {
                None => l,
                Some(eps) => crate::models::contact::log_add_exp((-eps).ln_1p() + l, eps.ln()),
            };
        }
        let mut v = 0.0;
        if in_reach {
            v += m.no_contact_log_likelihood_in_reach(nc, x, y, c, s, scr);
        }
        if let Some(pc) = &self.prepared {
            v += ContactModel::log_likelihood_prepared(shape, pc, x, y, yaw, c, s);
        }
        v
    }

    /// The part of [`log_likelihood_in`](Self::log_likelihood_in) that is not the contact
    /// term: the travelled sweep's no-contact term, or a blocked start's.
    #[inline]
    fn non_contact_log_likelihood_in(
        &self,
        m: &SweptAreaModel<'_>,
        shape: &ConvexPolygon,
        nc: &NoContactModel,
        q: (Real, Real, Real, Real, Real),
        scr: &mut AreaScratch,
    ) -> Real {
        if self.blocked {
            return self.log_likelihood_in(m, shape, nc, q, scr);
        }
        let (x, y, _, c, s) = q;
        if m.in_reach(x, y) {
            m.no_contact_log_likelihood_in_reach(nc, x, y, c, s, scr)
        } else {
            0.0
        }
    }
}

/// Per piece of evidence, its contact prepared at each μ_k of a shared-μ grid (empty
/// without a contact).
pub(crate) fn prepare_mu_grid(history: &[Evidence], mus: &[Real]) -> Vec<Vec<PreparedContact>> {
    history
        .iter()
        .map(|e| match &e.prepared {
            Some(pc) => mus
                .iter()
                .map(|&mu| ContactModel::with_known_mu(pc, mu))
                .collect(),
            None => Vec::new(),
        })
        .collect()
}

/// `ln L(history | q)`: the sum of every piece of evidence's log-likelihood or, with a
/// shared-μ grid (`grid`, from [`prepare_mu_grid`]), the no-contact terms plus
/// `ln((1/K) Σ_k Π_c L(c | q, μ_k))` over the contacts. `−∞` as soon as a term is.
pub(crate) fn history_log_likelihood(
    history: &[Evidence],
    models: &[SweptAreaModel<'_>],
    grid: Option<&[Vec<PreparedContact>]>,
    shape: &ConvexPolygon,
    nc: &NoContactModel,
    q: (Real, Real, Real, Real, Real),
    scr: &mut AreaScratch,
) -> Real {
    let Some(grid) = grid else {
        let mut ll = 0.0;
        for (e, m) in history.iter().zip(models) {
            ll += e.log_likelihood_in(m, shape, nc, q, scr);
            if ll == Real::NEG_INFINITY {
                return ll;
            }
        }
        return ll;
    };
    let k = grid.iter().map(Vec::len).max().unwrap_or(0);
    let mut acc = [0.0; crate::models::contact::MAX_MU_GRID];
    let acc = &mut acc[..k];
    let mut base = 0.0;
    let (x, y, yaw, c, s) = q;
    for ((e, m), pcs) in history.iter().zip(models).zip(grid) {
        base += e.non_contact_log_likelihood_in(m, shape, nc, q, scr);
        if base == Real::NEG_INFINITY {
            return base;
        }
        for (a, pc) in acc.iter_mut().zip(pcs) {
            *a += ContactModel::log_likelihood_prepared(shape, pc, x, y, yaw, c, s);
        }
    }
    if k == 0 {
        return base;
    }
    let mx = acc.iter().copied().fold(Real::NEG_INFINITY, Real::max);
    if !mx.is_finite() {
        return Real::NEG_INFINITY;
    }
    let sum: Real = acc.iter().map(|a| (a - mx).exp()).sum();
    base + mx + (sum / k as Real).ln()
}

/// The order in which [`accept_move`] evaluates the history's terms: blocked starts first
/// (each is `−∞` unless the pose touches its disc), then every other piece of evidence,
/// newest first (the newest sweeps are the nearest to the current belief, so the most
/// selective). The order only decides when a proposal can be rejected early; the sum that
/// decides acceptance is always taken in history order.
pub(crate) fn move_evaluation_order(history: &[Evidence]) -> Vec<usize> {
    let n = history.len();
    let blocked = (0..n).rev().filter(|&j| history[j].blocked);
    let others = (0..n).rev().filter(|&j| !history[j].blocked);
    blocked.chain(others).collect()
}

/// The sum of `terms` in order, exactly as [`history_log_likelihood`] sums the history
/// (left to right, stopping at `−∞`).
#[inline]
fn ordered_sum(terms: &[Real]) -> Real {
    let mut ll = 0.0;
    for &t in terms {
        ll += t;
        if ll == Real::NEG_INFINITY {
            return ll;
        }
    }
    ll
}

/// Per-particle buffers of [`accept_move`], reused across particles.
#[derive(Clone, Debug, Default)]
pub(crate) struct MoveScratch {
    /// The area kernel's buffers.
    pub(crate) area: AreaScratch,
    /// Per piece of evidence: its term if evaluated, else an upper bound of it.
    terms: Vec<Real>,
    /// Per piece of evidence with a contact (not blocked): the contact's term.
    contact: Vec<Real>,
}

/// The Metropolis–Hastings decision of a resample-move step (no shared-μ grid) for the
/// proposal `q`, with the same result, bit for bit, as summing every term of the history
/// with [`Evidence::log_likelihood_in`] in history order and accepting when
/// `ln_u < ll − old`: `Some(ll)` when the proposal is accepted, `None` otherwise.
///
/// It rejects early, without evaluating the remaining terms, once an upper bound of the
/// sum already fails the test. Each unevaluated term is bounded above: a sweep without
/// contact by 0 (`ln P(NC | A_int) ≤ 0`, Eq. 11, 13), a blocked start by 0 (`ln P(C | A_int)
/// ≤ 0`, Eq. 12; `+∞` with the spurious mixture), and a contact's sweep by its contact term
/// (Eq. 15), which is evaluated first, since the sweep's own no-contact part is `≤ 0`.
/// Floating-point addition is monotone in each operand, so the history-order sum of the
/// bounds bounds the history-order sum of the terms, and a proposal rejected early is one
/// the full evaluation rejects too. A term that is `−∞` or NaN rejects at once (the full
/// sum would stop there, or end in NaN, which fails the test).
#[allow(clippy::too_many_arguments)]
#[inline]
pub(crate) fn accept_move(
    history: &[Evidence],
    models: &[SweptAreaModel<'_>],
    order: &[usize],
    shape: &ConvexPolygon,
    nc: &NoContactModel,
    q: (Real, Real, Real, Real, Real),
    old: Real,
    ln_u: Real,
    scr: &mut MoveScratch,
) -> Option<Real> {
    let (x, y, yaw, c, s) = q;
    let n = history.len();
    let MoveScratch {
        area,
        terms,
        contact,
    } = scr;
    terms.clear();
    terms.resize(n, 0.0);
    contact.clear();
    contact.resize(n, 0.0);
    // The bounds' sum, in any order: only a hint of when the exact test may reject.
    let mut hint = 0.0;
    let mut unbounded = 0usize;
    for (j, e) in history.iter().enumerate() {
        if e.blocked {
            if e.spurious.is_some() {
                terms[j] = Real::INFINITY;
                unbounded += 1;
            }
        } else if let Some(pc) = &e.prepared {
            let v = ContactModel::log_likelihood_prepared(shape, pc, x, y, yaw, c, s);
            if v.is_nan() || v == Real::NEG_INFINITY {
                return None;
            }
            contact[j] = v;
            terms[j] = v;
            hint += v;
        }
    }
    // Not `ln_u < sum − old` (NaN fails too).
    let fails = |sum: Real| ln_u.partial_cmp(&(sum - old)) != Some(std::cmp::Ordering::Less);
    if unbounded == 0 && fails(hint) && fails(ordered_sum(terms)) {
        return None;
    }
    for &j in order {
        let (e, m) = (&history[j], &models[j]);
        let t = if e.blocked {
            e.log_likelihood_in(m, shape, nc, q, area)
        } else {
            if !m.in_reach(x, y) {
                // The term is `0.0 + contact` (or 0.0): its bound already, up to the sign
                // of a zero.
                terms[j] = if e.prepared.is_some() {
                    0.0 + contact[j]
                } else {
                    0.0
                };
                continue;
            }
            let mut v = 0.0;
            v += m.no_contact_log_likelihood_in_reach(nc, x, y, c, s, area);
            if e.prepared.is_some() {
                v += contact[j];
            }
            v
        };
        if t.is_nan() || t == Real::NEG_INFINITY {
            return None;
        }
        let bound = terms[j];
        terms[j] = t;
        if bound == Real::INFINITY {
            unbounded -= 1;
            hint += t;
        } else if t != bound {
            hint += t - bound;
        } else {
            continue;
        }
        if unbounded == 0 && fails(hint) && fails(ordered_sum(terms)) {
            return None;
        }
    }
    let ll = ordered_sum(terms);
    (ll != Real::NEG_INFINITY && ln_u < ll - old).then_some(ll)
}

/// What an update did.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct UpdateSummary {
    /// Particles whose likelihood was evaluated against the area model (within reach).
    pub in_reach: usize,
    /// Particles pruned for zero probability.
    pub pruned: usize,
    /// Particles left.
    pub remaining: usize,
}

/// The posterior over `(x_Q, y_Q, γ_Q)` of S2 (paper, Section V-D), as weighted particles.
///
/// Particles are stored as a structure of arrays with log weights (maximum 0), with the
/// cosine and sine of each yaw cached so that no likelihood evaluation calls a
/// trigonometric function. Updates never resample; [`resample`](Self::resample) is an
/// explicit call, guided by [`effective_sample_size`](Self::effective_sample_size).
#[derive(Clone, Debug)]
pub struct ParticleBelief {
    shape: ConvexPolygon,
    radius: Real,
    contact_model: ContactModel,
    no_contact: NoContactModel,
    support: Option<Bounds>,
    pub(crate) x: Vec<Real>,
    pub(crate) y: Vec<Real>,
    pub(crate) yaw: Vec<Real>,
    pub(crate) cos: Vec<Real>,
    pub(crate) sin: Vec<Real>,
    pub(crate) log_w: Vec<Real>,
    /// Per particle: the log-likelihood of every piece of evidence in `history`.
    pub(crate) log_lik: Vec<Real>,
    /// The evidence this belief has seen, for resample-move steps.
    pub(crate) history: Vec<Evidence>,
    scratch: Vec<Real>,
    scratch_ll: Vec<Real>,
    a_max_cache: Option<(Real, Real, Real)>,
    /// The normalised weights of `log_w`, computed on first use after each change of the
    /// log weights (the ESS, the mean, the covariance and the resampling all read them;
    /// each normalisation is an `exp` per particle). Every write of `log_w` clears it.
    normalized_w: std::sync::OnceLock<Vec<Real>>,
}

impl ParticleBelief {
    /// Particles at `poses` with optional (unnormalised, non-negative) `weights`, for the
    /// object `shape`, a tip of radius `radius` and the contact noise of `contact_model`.
    ///
    /// Errors: no poses; a non-finite pose; weights of the wrong length, negative, non-finite
    /// or all zero; a non-positive radius.
    pub fn new(
        shape: &ConvexPolygon,
        poses: &[Pose2],
        radius: Real,
        weights: Option<&[Real]>,
        contact_model: ContactModel,
    ) -> Result<Self> {
        check_positive("radius", radius)?;
        if poses.is_empty() {
            return Err(DdafsError::NoParticles);
        }
        for q in poses {
            Pose2::new(q.x, q.y, q.yaw)?;
        }
        let log_w = match weights {
            None => vec![0.0; poses.len()],
            Some(w) => {
                if w.len() != poses.len() {
                    return Err(DdafsError::LengthMismatch {
                        name: "weights",
                        got: w.len(),
                        expected: poses.len(),
                    });
                }
                if let Some(&bad) = w.iter().find(|v| !v.is_finite() || **v < 0.0) {
                    return Err(DdafsError::InvalidArgument {
                        name: "weights",
                        reason: format!("every weight must be finite and non-negative, got {bad}"),
                    });
                }
                let m = w.iter().copied().fold(0.0, Real::max);
                if m <= 0.0 {
                    return Err(DdafsError::WeightsVanished {
                        operation: "building a particle belief with all-zero weights",
                    });
                }
                w.iter().map(|&v| (v / m).ln()).collect()
            }
        };
        let mut b = Self {
            shape: shape.clone(),
            radius,
            contact_model,
            no_contact: NoContactModel::Linear,
            support: None,
            x: poses.iter().map(|q| q.x).collect(),
            y: poses.iter().map(|q| q.y).collect(),
            yaw: poses.iter().map(|q| wrap_positive(q.yaw, TAU)).collect(),
            cos: Vec::new(),
            sin: Vec::new(),
            log_w,
            scratch: Vec::new(),
            a_max_cache: None,
            normalized_w: std::sync::OnceLock::new(),
            log_lik: vec![0.0; poses.len()],
            history: Vec::new(),
            scratch_ll: Vec::new(),
        };
        b.refresh_trig();
        b.prune();
        Ok(b)
    }

    /// Draws `n` particles from S1's posterior (paper, V-D.1): a node by its probability,
    /// (x, y) uniformly within its cell, and yaw uniformly over `[0, 2π)`. The shape and the
    /// tip radius are the grid's.
    pub fn from_grid<R: Rng + ?Sized>(
        grid: &GridBelief,
        n: usize,
        contact_model: ContactModel,
        rng: &mut R,
    ) -> Result<Self> {
        if n == 0 {
            return Err(DdafsError::NoParticles);
        }
        let p = grid.probabilities();
        let mut cdf = Vec::with_capacity(p.len());
        let mut acc = 0.0;
        for v in &p {
            acc += v;
            cdf.push(acc);
        }
        let total = acc;
        let (dx, dy) = grid.cell_size();
        let mut poses = Vec::with_capacity(n);
        for _ in 0..n {
            let u = rng.random::<Real>() * total;
            let mut i = cdf.partition_point(|&c| c <= u).min(p.len() - 1);
            while p[i] == 0.0 && i > 0 {
                i -= 1;
            }
            let c = grid.center(i);
            let x = c.x + (rng.random::<Real>() - 0.5) * dx;
            let y = c.y + (rng.random::<Real>() - 0.5) * dy;
            let yaw = rng.random::<Real>() * TAU;
            poses.push(Pose2 { x, y, yaw });
        }
        Self::new(grid.shape(), &poses, grid.radius(), None, contact_model)
            .map(|b| b.with_support(grid.bounds()))
    }

    fn refresh_trig(&mut self) {
        let (c, s): (Vec<Real>, Vec<Real>) =
            self.yaw.par_iter().map(|a| (a.cos(), a.sin())).unzip();
        self.cos = c;
        self.sin = s;
    }

    /// The object shape.
    pub fn shape(&self) -> &ConvexPolygon {
        &self.shape
    }

    /// Tip radius r.
    pub fn radius(&self) -> Real {
        self.radius
    }

    /// The contact model (σ_P, σ_n).
    pub fn contact_model(&self) -> ContactModel {
        self.contact_model
    }

    /// Restricts regularisation and resample-move steps to poses whose reference point
    /// lies in `bounds` (the prior's support, e.g. the table): a move that would leave it
    /// is not made. Beliefs drawn from a grid get the grid's bounds.
    pub fn with_support(mut self, bounds: Bounds) -> Self {
        self.support = Some(bounds);
        self
    }

    /// The prior's support, if set.
    pub fn support(&self) -> Option<Bounds> {
        self.support
    }

    /// The no-contact model (the paper's linear one by default).
    pub fn no_contact_model(&self) -> NoContactModel {
        self.no_contact
    }

    /// Replaces the no-contact model for later updates. Errors on a non-positive area, and
    /// once evidence has been incorporated (the history would mix two models).
    pub fn with_no_contact_model(mut self, nc: NoContactModel) -> Result<Self> {
        nc.validate()?;
        if !self.history.is_empty() {
            return Err(DdafsError::InvalidArgument {
                name: "no_contact",
                reason: "the model cannot change once evidence has been incorporated".into(),
            });
        }
        self.no_contact = nc;
        Ok(self)
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.x.len()
    }

    /// Never true: a belief keeps at least one particle.
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }

    /// Particle `i` as a pose, yaw in `[0, 2π)`.
    pub fn pose(&self, i: usize) -> Pose2 {
        Pose2 {
            x: self.x[i],
            y: self.y[i],
            yaw: self.yaw[i],
        }
    }

    /// All particles as poses.
    pub fn poses(&self) -> Vec<Pose2> {
        (0..self.len()).map(|i| self.pose(i)).collect()
    }

    /// The x coordinates (structure of arrays).
    pub fn xs(&self) -> &[Real] {
        &self.x
    }

    /// The y coordinates.
    pub fn ys(&self) -> &[Real] {
        &self.y
    }

    /// The yaws, in `[0, 2π)`.
    pub fn yaws(&self) -> &[Real] {
        &self.yaw
    }

    /// Log weights, unnormalised (the maximum is 0).
    pub fn log_weights(&self) -> &[Real] {
        &self.log_w
    }

    /// Normalised weights, summing to 1.
    pub fn weights(&self) -> Vec<Real> {
        self.normalized_weights().to_vec()
    }

    /// The normalised weights, computed once per change of the log weights.
    pub(crate) fn normalized_weights(&self) -> &[Real] {
        self.normalized_w.get_or_init(|| normalized(&self.log_w))
    }

    /// Forgets the normalised weights: called by every write of `log_w`.
    fn log_weights_changed(&mut self) {
        self.normalized_w.take();
    }

    /// Effective sample size `1 / Σ w_i²`, between 1 and `len()`.
    pub fn effective_sample_size(&self) -> Real {
        let w = self.normalized_weights();
        let sq: Vec<Real> = w.iter().map(|v| v * v).collect();
        1.0 / deterministic_sum(&sq)
    }

    fn a_max(&mut self, sweep: &Sweep) -> Real {
        let key = (sweep.length(), sweep.radius());
        if let Some((l, r, a)) = self.a_max_cache {
            if l == key.0 && r == key.1 {
                return a;
            }
        }
        let a = max_sweepable_area(&self.shape, sweep);
        self.a_max_cache = Some((key.0, key.1, a));
        a
    }

    /// Bayes update with one sweep from S to F (paper, V-D.2).
    ///
    /// Every particle is multiplied by `P(NC | A_int) = 1 − A_int / A_max` over the sweep
    /// (Eq. 11, 13); with a contact, also by `P(C | q)` of Eq. 15 with the measured point and
    /// normal. Particles whose probability becomes zero are pruned. Particles out of the
    /// sweep's reach (centre farther than ρ + r) skip the area computation.
    ///
    /// Errors: a sweep radius that differs from the belief's; every weight vanishing
    /// ([`DdafsError::WeightsVanished`]). On error the belief is unchanged.
    pub fn update(&mut self, sweep: &Sweep, contact: Option<&Contact>) -> Result<UpdateSummary> {
        self.check_radius(sweep)?;
        let a_max = self.a_max(sweep);
        let evidence = Evidence::new(*sweep, contact.copied(), a_max, false, &self.contact_model);
        let operation = if contact.is_some() {
            "a contact particle update"
        } else {
            "a no-contact particle update"
        };
        self.incorporate(evidence, operation)
    }

    /// Bayes update with a sweep that was blocked at its start (the tip already touched the
    /// object there): the disc at the start must meet the object, weighed as a contact of
    /// that disc (Eq. 12 under the linear model). Errors and atomicity as for
    /// [`update`](Self::update).
    pub fn update_blocked(&mut self, start: Point2) -> Result<UpdateSummary> {
        let disc = Sweep::disc(start, self.radius)?;
        let a_max = self.a_max(&disc);
        let evidence = Evidence::new(disc, None, a_max, true, &self.contact_model);
        self.incorporate(evidence, "a blocked-start particle update")
    }

    /// The μ values of the model's shared-μ grid, if on.
    pub(crate) fn mu_grid(&self) -> Option<Vec<Real>> {
        self.contact_model.friction().and_then(|f| f.shared_grid())
    }

    /// With a shared-μ grid, a contact's likelihood is not a factor of its own: every
    /// particle's history likelihood is recomputed with the new evidence, and the weight
    /// changes by its ratio to the old one.
    fn incorporate_shared_mu(
        &mut self,
        evidence: Evidence,
        mus: &[Real],
        operation: &'static str,
    ) -> Result<UpdateSummary> {
        let model = SweptAreaModel::with_a_max(&self.shape, &evidence.sweep, evidence.a_max);
        let mut history = self.history.clone();
        history.push(evidence);
        let models: Vec<SweptAreaModel<'_>> = history
            .iter()
            .map(|e| SweptAreaModel::with_a_max(&self.shape, &e.sweep, e.a_max))
            .collect();
        let grid = prepare_mu_grid(&history, mus);
        let shape = &self.shape;
        let nc = &self.no_contact;
        let e = &evidence;
        let (xs, ys, yaws, cs, ss, lls) = (
            &self.x,
            &self.y,
            &self.yaw,
            &self.cos,
            &self.sin,
            &self.log_lik,
        );
        let out: Vec<(Real, bool)> = (0..xs.len())
            .into_par_iter()
            .with_min_len(CHUNK / 4)
            .map_init(AreaScratch::new, |scr, i| {
                let q = (xs[i], ys[i], yaws[i], cs[i], ss[i]);
                let in_reach = model.in_reach(xs[i], ys[i]);
                if !(in_reach || e.prepared.is_some() || e.blocked) {
                    return (lls[i], false);
                }
                let ll = history_log_likelihood(&history, &models, Some(&grid), shape, nc, q, scr);
                (ll, in_reach)
            })
            .collect();
        let new_w: Vec<Real> = out
            .iter()
            .zip(self.log_w.iter().zip(lls))
            .map(|((ll, _), (w, old))| if *ll == *old { *w } else { w + (ll - old) })
            .collect();
        let m = max_value(&new_w);
        if !m.is_finite() {
            return Err(DdafsError::WeightsVanished { operation });
        }
        let in_reach = out.iter().filter(|o| o.1).count();
        self.log_w = new_w.into_iter().map(|v| v - m).collect();
        self.log_weights_changed();
        self.log_lik = out.into_iter().map(|o| o.0).collect();
        self.history = history;
        let pruned = self.prune();
        Ok(UpdateSummary {
            in_reach,
            pruned,
            remaining: self.len(),
        })
    }

    fn incorporate(
        &mut self,
        evidence: Evidence,
        operation: &'static str,
    ) -> Result<UpdateSummary> {
        if let Some(mus) = self.mu_grid() {
            return self.incorporate_shared_mu(evidence, &mus, operation);
        }
        let n = self.len();
        let model = SweptAreaModel::with_a_max(&self.shape, &evidence.sweep, evidence.a_max);
        let mut out = std::mem::take(&mut self.scratch);
        out.resize(n, 0.0);
        let mut out_ll = std::mem::take(&mut self.scratch_ll);
        out_ll.resize(n, 0.0);
        let shape = &self.shape;
        let nc = &self.no_contact;
        let e = &evidence;
        let (xs, ys, yaws, cs, ss, lw) = (
            &self.x,
            &self.y,
            &self.yaw,
            &self.cos,
            &self.sin,
            &self.log_w,
        );
        let work = |scr: &mut AreaScratch,
                    (ci, (chunk_ll, chunk)): (usize, (&mut [Real], &mut [Real]))|
         -> usize {
            let base = ci * CHUNK;
            let mut reach = 0;
            // A free sweep: four particles at a time through the lane kernel, the same
            // values bit for bit (`free_sweep_lanes`); the rest one at a time below.
            let done = if e.prepared.is_none() && !e.blocked {
                let q = (&xs[..], &ys[..], &cs[..], &ss[..]);
                let (r, done) = free_sweep_lanes(&model, nc, q, base, chunk_ll, scr);
                for (o, (oll, w)) in chunk
                    .iter_mut()
                    .zip(chunk_ll.iter().zip(&lw[base..]))
                    .take(done)
                {
                    *o = w + oll;
                }
                reach += r;
                done
            } else {
                0
            };
            for (k, (o, oll)) in chunk
                .iter_mut()
                .zip(chunk_ll.iter_mut())
                .enumerate()
                .skip(done)
            {
                let i = base + k;
                let (x, y, c, s) = (xs[i], ys[i], cs[i], ss[i]);
                let in_reach = model.in_reach(x, y);
                reach += usize::from(in_reach);
                // Out of reach, a free sweep says nothing: skip the evaluation.
                let v = if in_reach || e.prepared.is_some() || e.blocked {
                    e.log_likelihood_reach(&model, shape, nc, (x, y, yaws[i], c, s), in_reach, scr)
                } else {
                    0.0
                };
                *oll = v;
                *o = lw[i] + v;
            }
            reach
        };
        // A single chunk stays on this thread: waking the pool costs more than the work.
        let in_reach: usize = if n <= CHUNK {
            let mut scr = AreaScratch::new();
            out_ll
                .chunks_mut(CHUNK)
                .zip(out.chunks_mut(CHUNK))
                .enumerate()
                .map(|x| work(&mut scr, x))
                .sum()
        } else {
            out_ll
                .par_chunks_mut(CHUNK)
                .zip(out.par_chunks_mut(CHUNK))
                .enumerate()
                .map_init(AreaScratch::new, work)
                .sum()
        };
        let m = max_value(&out);
        if !m.is_finite() {
            self.scratch = out;
            self.scratch_ll = out_ll;
            return Err(DdafsError::WeightsVanished { operation });
        }
        // Cheap passes on this thread: waking the pool would cost more than the work.
        out.iter_mut().for_each(|v| *v -= m);
        std::mem::swap(&mut self.log_w, &mut out);
        self.log_weights_changed();
        self.scratch = out;
        self.log_lik
            .iter_mut()
            .zip(out_ll.iter())
            .for_each(|(a, b)| *a += b);
        self.scratch_ll = out_ll;
        self.history.push(evidence);
        let pruned = self.prune();
        Ok(UpdateSummary {
            in_reach,
            pruned,
            remaining: self.len(),
        })
    }

    fn check_radius(&self, sweep: &Sweep) -> Result<()> {
        crate::belief::weights::check_radius(sweep, self.radius)
    }

    /// The evidence incorporated so far: every update, and what
    /// [`add_evidence`](Self::add_evidence) recorded.
    pub fn history(&self) -> &[Evidence] {
        &self.history
    }

    /// Per particle, the log-likelihood of all the evidence in [`history`](Self::history).
    pub fn log_likelihoods(&self) -> &[Real] {
        &self.log_lik
    }

    /// The posterior over μ on a grid of `n` values across the friction prior
    /// ([`Friction::grid`](crate::models::contact::Friction::grid)), given the contacts in
    /// the history and the current belief: `P(μ_k | D) = Σ_i w_i P(μ_k | D, q_i)` with
    /// `P(μ_k | D, q_i) ∝ Π_c L(c | q_i, μ_k)` (μ shared by every contact, uniform prior on
    /// the grid). Returns `(μ_k, P(μ_k | D))` pairs summing to 1; without contacts, the
    /// prior. Errors: friction off in the contact model, or `n = 0`.
    pub fn friction_posterior(&self, n: usize) -> Result<Vec<(Real, Real)>> {
        let Some(fr) = self.contact_model.friction() else {
            return Err(DdafsError::InvalidArgument {
                name: "friction",
                reason: "the contact model has no friction: nothing to estimate".into(),
            });
        };
        if n == 0 {
            return Err(DdafsError::InvalidArgument {
                name: "n",
                reason: "the grid over μ needs at least one value".into(),
            });
        }
        let grid = fr.grid(n);
        let k = grid.len();
        let prepared: Vec<Vec<PreparedContact>> = self
            .history
            .iter()
            .filter_map(|e| e.prepared.as_ref())
            .map(|pc| {
                grid.iter()
                    .map(|&mu| ContactModel::with_known_mu(pc, mu))
                    .collect()
            })
            .collect();
        let w = self.weights();
        let shape = &self.shape;
        let (xs, ys, yaws, cs, ss) = (&self.x, &self.y, &self.yaw, &self.cos, &self.sin);
        let per: Vec<Vec<Real>> = (0..xs.len())
            .into_par_iter()
            .with_min_len(CHUNK)
            .map(|i| {
                let mut ll = vec![0.0; k];
                for pcs in &prepared {
                    for (j, pc) in pcs.iter().enumerate() {
                        ll[j] += ContactModel::log_likelihood_prepared(
                            shape, pc, xs[i], ys[i], yaws[i], cs[i], ss[i],
                        );
                    }
                }
                let m = ll.iter().copied().fold(Real::NEG_INFINITY, Real::max);
                let p: Vec<Real> = ll.iter().map(|v| (v - m).exp()).collect();
                let z: Real = p.iter().sum();
                p.into_iter().map(|v| w[i] * v / z).collect()
            })
            .collect();
        // Summed in particle order: the same on any number of threads.
        let mut post = vec![0.0; k];
        for p in &per {
            for (a, b) in post.iter_mut().zip(p) {
                *a += b;
            }
        }
        let z: Real = post.iter().sum();
        Ok(grid
            .into_iter()
            .zip(post.into_iter().map(|v| v / z))
            .collect())
    }

    /// The posterior probability, under the current belief, that each contact in the
    /// history was spurious (`ε L_spurious / ((1 − ε) L_contact + ε L_spurious)`, averaged
    /// over the particles by weight), in history order; evidence without a contact gives
    /// 0. All zeros when the spurious mixture is off.
    pub fn spurious_probabilities(&self) -> Vec<Real> {
        let w = self.weights();
        let shape = &self.shape;
        let (xs, ys, yaws, cs, ss) = (&self.x, &self.y, &self.yaw, &self.cos, &self.sin);
        self.history
            .iter()
            .map(|e| {
                let Some(pc) = e.prepared.as_ref() else {
                    return 0.0;
                };
                let Some((ln_keep, ln_spur)) = ContactModel::spurious_terms(pc) else {
                    return 0.0;
                };
                let v: Vec<Real> = (0..xs.len())
                    .into_par_iter()
                    .with_min_len(CHUNK)
                    .map(|i| {
                        let q = (xs[i], ys[i], yaws[i], cs[i], ss[i]);
                        let lc =
                            ln_keep + ContactModel::contact_log_likelihood_prepared(shape, pc, q);
                        let p = 1.0 / (1.0 + (lc - ln_spur).exp());
                        w[i] * p
                    })
                    .collect();
                deterministic_sum(&v)
            })
            .collect()
    }

    /// Records evidence that the particles already reflect (for example S1's sweeps, which
    /// shaped the grid they were drawn from) without reweighting them, so that
    /// resample-move steps ([`ResampleConfig::move_steps`](crate::belief::ResampleConfig))
    /// keep particles out of regions that evidence rules out.
    pub fn add_evidence(&mut self, sweep: &Sweep, contact: Option<&Contact>) -> Result<()> {
        self.check_radius(sweep)?;
        let a_max = self.a_max(sweep);
        let e = Evidence::new(*sweep, contact.copied(), a_max, false, &self.contact_model);
        if let Some(mus) = self.mu_grid() {
            self.history.push(e);
            self.refresh_history_log_likelihoods(&mus);
            return Ok(());
        }
        let shape = &self.shape;
        let nc = &self.no_contact;

        let (xs, ys, yaws, cs, ss) = (&self.x, &self.y, &self.yaw, &self.cos, &self.sin);
        let add: Vec<Real> = (0..xs.len())
            .into_par_iter()
            .with_min_len(CHUNK)
            .map_init(AreaScratch::new, |scr, i| {
                e.log_likelihood(shape, nc, (xs[i], ys[i], yaws[i], cs[i], ss[i]), scr)
            })
            .collect();
        self.log_lik.iter_mut().zip(&add).for_each(|(a, b)| *a += b);
        self.history.push(e);
        Ok(())
    }

    /// Recomputes every particle's history log-likelihood with a shared-μ grid.
    fn refresh_history_log_likelihoods(&mut self, mus: &[Real]) {
        let models: Vec<SweptAreaModel<'_>> = self
            .history
            .iter()
            .map(|e| SweptAreaModel::with_a_max(&self.shape, &e.sweep, e.a_max))
            .collect();
        let grid = prepare_mu_grid(&self.history, mus);
        let (shape, nc, history) = (&self.shape, &self.no_contact, &self.history);
        let (xs, ys, yaws, cs, ss) = (&self.x, &self.y, &self.yaw, &self.cos, &self.sin);
        let ll: Vec<Real> = (0..xs.len())
            .into_par_iter()
            .with_min_len(CHUNK / 4)
            .map_init(AreaScratch::new, |scr, i| {
                let q = (xs[i], ys[i], yaws[i], cs[i], ss[i]);
                history_log_likelihood(history, &models, Some(&grid), shape, nc, q, scr)
            })
            .collect();
        self.log_lik = ll;
    }

    /// Removes particles whose probability is zero in double precision; returns how many.
    fn prune(&mut self) -> usize {
        self.log_weights_changed();
        let m = max_value(&self.log_w);
        let keep = |l: Real| l - m >= -PRUNE_LOG_GAP;
        if self.log_w.iter().all(|&l| keep(l)) {
            if m != 0.0 && m.is_finite() {
                self.log_w.iter_mut().for_each(|v| *v -= m);
            }
            return 0;
        }
        let n = self.len();
        let mut j = 0;
        for i in 0..n {
            if keep(self.log_w[i]) {
                self.x[j] = self.x[i];
                self.y[j] = self.y[i];
                self.yaw[j] = self.yaw[i];
                self.cos[j] = self.cos[i];
                self.sin[j] = self.sin[i];
                self.log_w[j] = self.log_w[i] - m;
                self.log_lik[j] = self.log_lik[i];
                j += 1;
            }
        }
        for v in [
            &mut self.x,
            &mut self.y,
            &mut self.yaw,
            &mut self.cos,
            &mut self.sin,
            &mut self.log_w,
            &mut self.log_lik,
        ] {
            v.truncate(j);
        }
        n - j
    }

    /// Replaces the particles (used by resampling); weights become uniform.
    ///
    /// `from`, if given, names for each new particle the current particle whose yaw it
    /// copies: its cached cosine and sine are copied with it (the cache always holds
    /// `yaw.cos()` and `yaw.sin()` of the stored yaw, so the copy is what `refresh_trig`
    /// would compute, bit for bit), unless the new yaw, wrapped, is not the source's stored
    /// yaw (a jittered or moved particle, or a yaw given unwrapped).
    pub(crate) fn set_particles(
        &mut self,
        x: Vec<Real>,
        y: Vec<Real>,
        yaw: Vec<Real>,
        log_lik: Vec<Real>,
        from: Option<&[usize]>,
    ) {
        let n = x.len();
        self.log_lik = log_lik;
        self.x = x;
        self.y = y;
        let wrapped: Vec<Real> = yaw.into_iter().map(|a| wrap_positive(a, TAU)).collect();
        match from {
            Some(idx) if idx.len() == n => {
                let (c, s): (Vec<Real>, Vec<Real>) = idx
                    .par_iter()
                    .zip(&wrapped)
                    .map(|(&i, &w)| {
                        // The source's cache is the trig of its stored yaw.
                        if self.yaw[i].to_bits() == w.to_bits() {
                            (self.cos[i], self.sin[i])
                        } else {
                            (w.cos(), w.sin())
                        }
                    })
                    .unzip();
                self.yaw = wrapped;
                self.cos = c;
                self.sin = s;
            }
            _ => {
                self.yaw = wrapped;
                self.refresh_trig();
            }
        }
        self.log_w = vec![0.0; n];
        self.log_weights_changed();
    }

    /// The weighted circular mean of yaw modulo the shape's symmetry period `2π / k`,
    /// in `[0, 2π / k)`, from `Σ w e^{i k γ}`.
    fn yaw_mean(&self, w: &[Real]) -> Real {
        let k = self.shape.symmetry() as i32;
        let (mut sc, mut ss) = (0.0, 0.0);
        for ((&wi, &ci), &si) in w.iter().zip(&self.cos).zip(&self.sin) {
            // (cos γ + i sin γ)^k without trigonometric calls.
            let (mut c, mut s) = (1.0, 0.0);
            for _ in 0..k {
                (c, s) = (c * ci - s * si, c * si + s * ci);
            }
            sc += wi * c;
            ss += wi * s;
        }
        let period = self.shape.yaw_period();
        wrap_positive(ss.atan2(sc) / k as Real, period)
    }

    /// The weighted mean pose, the yaw mean taken modulo the shape's rotational symmetry
    /// (a rectangle's yaw and yaw + π are the same object); yaw in `[0, 2π / k)`.
    pub fn mean(&self) -> Pose2 {
        let w = self.normalized_weights();
        let (mut mx, mut my) = (0.0, 0.0);
        for ((&wi, &x), &y) in w.iter().zip(&self.x).zip(&self.y) {
            mx += wi * x;
            my += wi * y;
        }
        Pose2 {
            x: mx,
            y: my,
            yaw: self.yaw_mean(w),
        }
    }

    /// The maximum-a-posteriori particle (highest weight; the first on ties).
    pub fn map_estimate(&self) -> Pose2 {
        let mut best = 0;
        for i in 1..self.len() {
            if self.log_w[i] > self.log_w[best] {
                best = i;
            }
        }
        self.pose(best)
    }

    /// Weighted covariance of (x, y, yaw), yaw deviations wrapped to the symmetry period
    /// around the circular mean.
    pub fn covariance(&self) -> Matrix3<Real> {
        let w = self.normalized_weights();
        let m = self.mean();
        let period = self.shape.yaw_period();
        let mut c = Matrix3::zeros();
        for (i, &wi) in w.iter().enumerate() {
            let d = nalgebra::Vector3::new(
                self.x[i] - m.x,
                self.y[i] - m.y,
                wrap_to_period(self.yaw[i] - m.yaw, period),
            );
            c += wi * d * d.transpose();
        }
        c
    }

    /// Whether the 1-σ spread is within the stop rule: the square root of the largest
    /// eigenvalue of the (x, y) covariance at most `max_linear` (metres), and the yaw
    /// standard deviation at most `max_angular` (radians). The paper's S2 target is
    /// 5 mm and 5°.
    pub fn is_converged(&self, max_linear: Real, max_angular: Real) -> bool {
        let c = self.covariance();
        let xy = Matrix2::new(c[(0, 0)], c[(0, 1)], c[(1, 0)], c[(1, 1)]);
        let lmax = SymmetricEigen::new(xy).eigenvalues.max().max(0.0);
        lmax.sqrt() <= max_linear && c[(2, 2)].max(0.0).sqrt() <= max_angular
    }
}

/// One piece of evidence as it is checkpointed (its prepared contact is rebuilt).
#[derive(serde::Serialize, serde::Deserialize)]
struct EvidenceState {
    sweep: Sweep,
    contact: Option<Contact>,
    a_max: Real,
    blocked: bool,
}

/// A [`ParticleBelief`]'s state as it is checkpointed; the yaw cosines and sines, the
/// prepared contacts and the caches are recomputed from it.
#[derive(serde::Serialize, serde::Deserialize)]
struct ParticleState {
    vertices: Vec<[Real; 2]>,
    radius: Real,
    contact_model: ContactModel,
    no_contact: NoContactModel,
    support: Option<[Real; 4]>,
    x: Vec<Real>,
    y: Vec<Real>,
    yaw: Vec<Real>,
    log_w: Vec<Real>,
    log_lik: Vec<Real>,
    history: Vec<EvidenceState>,
}

/// `m` rebuilt through its validating builders; an error if any part is out of range or
/// the rebuilt model differs.
fn revalidate_contact_model(m: &ContactModel) -> Result<ContactModel> {
    let mut out = ContactModel::new(m.sigma_p(), m.sigma_n())?
        .with_vertex_normals(m.vertex_normals())
        .with_stop_sigma(m.stop_sigma())?;
    if let Some(f) = m.friction() {
        let f = crate::models::Friction::new(f.mu_min, f.mu_max, f.point)?
            .with_grid(f.grid)?
            .with_sticking(f.stick);
        out = out.with_friction(Some(f));
    }
    if let Some(sp) = m.spurious() {
        out = out.with_spurious(sp.epsilon, sp.area)?;
    }
    if out != *m {
        return Err(DdafsError::InvalidArgument {
            name: "contact_model",
            reason: "not a model the builders make".into(),
        });
    }
    Ok(out)
}

impl ParticleBelief {
    /// The belief as a checkpoint ([`crate::checkpoint`]): shape, tip radius, models,
    /// support, particles, log weights, per-particle log-likelihoods and the evidence
    /// history. [`ParticleBelief::from_bytes`] restores it exactly.
    pub fn to_bytes(&self) -> Result<Vec<u8>> {
        let state = ParticleState {
            vertices: self.shape.vertices().iter().map(|v| [v.x, v.y]).collect(),
            radius: self.radius,
            contact_model: self.contact_model,
            no_contact: self.no_contact,
            support: self.support.map(|b| b.to_array()),
            x: self.x.clone(),
            y: self.y.clone(),
            yaw: self.yaw.clone(),
            log_w: self.log_w.clone(),
            log_lik: self.log_lik.clone(),
            history: self
                .history
                .iter()
                .map(|e| EvidenceState {
                    sweep: e.sweep,
                    contact: e.contact,
                    a_max: e.a_max,
                    blocked: e.blocked,
                })
                .collect(),
        };
        crate::checkpoint::encode(crate::checkpoint::Kind::ParticleBelief, &state)
    }

    /// The belief saved by [`ParticleBelief::to_bytes`], bit for bit (later updates and
    /// resamplings with the same inputs give the same results). Errors: anything that is
    /// not such a checkpoint, or a state a belief cannot have (arrays of different lengths
    /// or above `MAX_PARTICLES`, non-finite poses, a yaw outside [0, 2π), NaN or positive
    /// log weights, an invalid shape, model, support or piece of evidence).
    pub fn from_bytes(bytes: &[u8]) -> Result<Self> {
        use crate::checkpoint::{check_contact, check_sweep, corrupt, decode, Kind};
        let st: ParticleState = decode(Kind::ParticleBelief, bytes)?;
        let bad = |r: String| corrupt(Kind::ParticleBelief, r);
        let shape = ConvexPolygon::new(
            st.vertices
                .iter()
                .map(|v| Point2::new(v[0], v[1]))
                .collect(),
        )
        .map_err(|e| bad(format!("shape: {e}")))?;
        check_positive("radius", st.radius).map_err(|e| bad(e.to_string()))?;
        let contact_model =
            revalidate_contact_model(&st.contact_model).map_err(|e| bad(e.to_string()))?;
        st.no_contact.validate().map_err(|e| bad(e.to_string()))?;
        let support = st
            .support
            .map(|b| Bounds::new(b[0], b[1], b[2], b[3]))
            .transpose()
            .map_err(|e| bad(format!("support: {e}")))?;
        let n = st.x.len();
        if n == 0 || n > crate::limits::MAX_PARTICLES {
            return Err(bad(format!("{n} particles")));
        }
        for (name, v) in [
            ("y", st.y.len()),
            ("yaw", st.yaw.len()),
            ("log_w", st.log_w.len()),
            ("log_lik", st.log_lik.len()),
        ] {
            if v != n {
                return Err(bad(format!("{v} values of {name} for {n} particles")));
            }
        }
        if let Some(v) = st.x.iter().chain(&st.y).find(|v| !v.is_finite()) {
            return Err(bad(format!("non-finite position {v}")));
        }
        if let Some(v) = st.yaw.iter().find(|v| !(**v >= 0.0 && **v < TAU)) {
            return Err(bad(format!("yaw {v} outside [0, 2π)")));
        }
        if let Some(v) = st.log_w.iter().find(|v| !v.is_finite() || **v > 0.0) {
            return Err(bad(format!("log weight {v} (must be finite and <= 0)")));
        }
        if let Some(v) = st.log_lik.iter().find(|v| v.is_nan()) {
            return Err(bad(format!("log-likelihood {v}")));
        }
        let mut history = Vec::with_capacity(st.history.len().min(1 << 16));
        for (i, e) in st.history.iter().enumerate() {
            check_sweep(&e.sweep).map_err(|err| bad(format!("history[{i}]: {err}")))?;
            if let Some(c) = &e.contact {
                check_contact(c).map_err(|err| bad(format!("history[{i}]: {err}")))?;
            }
            if !(e.a_max.is_finite() && e.a_max >= 0.0) {
                return Err(bad(format!("history[{i}]: A_max {}", e.a_max)));
            }
            crate::belief::weights::check_radius(&e.sweep, st.radius)
                .map_err(|err| bad(format!("history[{i}]: {err}")))?;
            history.push(Evidence::new(
                e.sweep,
                e.contact,
                e.a_max,
                e.blocked,
                &contact_model,
            ));
        }
        let mut b = Self {
            shape,
            radius: st.radius,
            contact_model,
            no_contact: st.no_contact,
            support,
            x: st.x,
            y: st.y,
            yaw: st.yaw,
            cos: Vec::new(),
            sin: Vec::new(),
            log_w: st.log_w,
            log_lik: st.log_lik,
            history,
            scratch: Vec::new(),
            scratch_ll: Vec::new(),
            a_max_cache: None,
            normalized_w: std::sync::OnceLock::new(),
        };
        b.refresh_trig();
        Ok(b)
    }
}

/// The log-likelihoods `ln P(NC | q_i)` of a free sweep (no contact, not blocked) for the
/// particles `base..base + out.len()`, four at a time by the lane kernel
/// ([`SweptAreaModel::area_in_reach_lanes`]), a flagged lane by the scalar kernel: the
/// values of [`Evidence::log_likelihood_reach`] bit for bit, and 0 out of reach. Fills the
/// whole groups of four of `out` and returns how many particles were in reach and how many
/// it filled. A sweep shorter than the object's extent fills none: almost every lane would
/// reach past an end and fall to the scalar kernel.
#[inline]
fn free_sweep_lanes(
    model: &SweptAreaModel<'_>,
    nc: &NoContactModel,
    (xs, ys, cs, ss): (&[Real], &[Real], &[Real], &[Real]),
    base: usize,
    out: &mut [Real],
    scr: &mut AreaScratch,
) -> (usize, usize) {
    use crate::geometry::area_lanes::{Lanes, LANES};
    if !model.spans_the_object() {
        return (0, 0);
    }
    let lanes = |v: &[Real], i: usize| -> Lanes { std::array::from_fn(|l| v[i + l]) };
    let mut reach = 0;
    let groups = out.len() / LANES;
    for (g, o) in out.chunks_exact_mut(LANES).enumerate() {
        let i = base + g * LANES;
        let (x, y, c, s) = (lanes(xs, i), lanes(ys, i), lanes(cs, i), lanes(ss, i));
        let in_reach: [bool; LANES] = std::array::from_fn(|l| model.in_reach(x[l], y[l]));
        reach += in_reach.iter().filter(|&&b| b).count();
        if !in_reach.iter().any(|&b| b) {
            o.fill(0.0);
            continue;
        }
        let (area, scalar) = model.area_in_reach_lanes(&x, &y, &c, &s);
        for l in 0..LANES {
            let mut v = 0.0;
            if in_reach[l] {
                let a = if scalar[l] {
                    model.area_in_reach(x[l], y[l], c[l], s[l], scr)
                } else {
                    area[l]
                };
                v += nc.log_likelihood(a, model.a_max());
            }
            o[l] = v;
        }
    }
    (reach, groups * LANES)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Bounds;
    use crate::math::{Point2, Vector2};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn rect() -> ConvexPolygon {
        ConvexPolygon::rectangle(0.25, 0.15).unwrap()
    }

    /// A free sweep's update (four particles at a time by the lane kernel, the lanes whose
    /// polygon reaches past an end of the sweep by the scalar kernel, the tail one at a
    /// time) gives every particle the scalar model's `ln P(NC | q)` bit for bit, on one
    /// and on two threads, for counts that leave a tail.
    #[test]
    fn free_sweep_updates_equal_the_scalar_model_bit_for_bit() {
        let shape = rect();
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for &n in &[4099usize, 10] {
            let poses: Vec<Pose2> = (0..n)
                .map(|_| {
                    Pose2::new(
                        rng.random_range(0.0..1.0),
                        rng.random_range(0.2..0.5),
                        rng.random_range(0.0..TAU),
                    )
                    .unwrap()
                })
                .collect();
            let sweep = Sweep::new(Point2::new(0.2, 0.35), Point2::new(0.8, 0.3), 0.01).unwrap();
            let model = SweptAreaModel::new(&shape, &sweep);
            let nc = NoContactModel::Linear;
            let mut scr = AreaScratch::new();
            let want: Vec<Real> = poses
                .iter()
                .map(|q| {
                    let (s, c) = q.yaw.sin_cos();
                    if model.in_reach(q.x, q.y) {
                        0.0 + model
                            .no_contact_log_likelihood_in_reach(&nc, q.x, q.y, c, s, &mut scr)
                    } else {
                        0.0
                    }
                })
                .collect();
            assert!(want.iter().all(|v| v.is_finite()), "no particle is pruned");
            // Both kinds of lane occur: ones the lane kernel computes, and ones it leaves
            // to the scalar kernel (the polygon reaching past an end of the sweep).
            let (mut laned, mut flagged) = (0, 0);
            for g in poses.chunks_exact(4) {
                let x: [Real; 4] = std::array::from_fn(|l| g[l].x);
                let y: [Real; 4] = std::array::from_fn(|l| g[l].y);
                let c: [Real; 4] = std::array::from_fn(|l| g[l].yaw.cos());
                let s: [Real; 4] = std::array::from_fn(|l| g[l].yaw.sin());
                let (_, scalar) = model.area_in_reach_lanes(&x, &y, &c, &s);
                for (l, q) in g.iter().enumerate() {
                    if model.in_reach(q.x, q.y) {
                        flagged += usize::from(scalar[l]);
                        laned += usize::from(!scalar[l]);
                    }
                }
            }
            assert!(
                n < 100 || (laned > 500 && flagged > 500),
                "{laned} {flagged}"
            );
            for threads in [1, 2] {
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .unwrap();
                let mut b =
                    ParticleBelief::new(&shape, &poses, 0.01, None, ContactModel::PAPER).unwrap();
                pool.install(|| b.update(&sweep, None)).unwrap();
                assert_eq!(b.len(), n);
                for (i, (got, w)) in b.log_likelihoods().iter().zip(&want).enumerate() {
                    assert_eq!(
                        got.to_bits(),
                        w.to_bits(),
                        "particle {i} on {threads} threads"
                    );
                }
            }
        }
    }

    /// A contact update (one particle at a time: the lanes are for free sweeps) gives every
    /// particle the scalar models' sum bit for bit, for the options of the contact model,
    /// on one and two threads.
    #[test]
    fn contact_updates_equal_the_scalar_models_bit_for_bit() {
        let shape = rect();
        let base = ContactModel::new(0.005, 0.1).unwrap();
        let models = [
            ContactModel::PAPER,
            base.with_vertex_normals(true)
                .with_stop_sigma(Some(0.002))
                .unwrap(),
            base.with_vertex_normals(true)
                .with_spurious(0.05, 0.5)
                .unwrap(),
        ];
        let mut rng = ChaCha8Rng::seed_from_u64(12);
        let n = 2051;
        let poses: Vec<Pose2> = (0..n)
            .map(|_| {
                let yaw = rng.random_range(-TAU..2.0 * TAU);
                Pose2::new(rng.random_range(0.3..0.7), rng.random_range(0.3..0.7), yaw).unwrap()
            })
            .collect();
        // The poses as the belief stores them (its yaws wrapped), for the reference.
        let poses = ParticleBelief::new(&shape, &poses, 0.0125, None, ContactModel::PAPER)
            .unwrap()
            .poses();
        let sweep = Sweep::new(Point2::new(0.2, 0.5), Point2::new(0.37, 0.52), 0.0125).unwrap();
        let contact =
            Contact::new(Point2::new(0.3825, 0.52), Some(Vector2::new(-1.0, 0.05))).unwrap();
        let area = SweptAreaModel::new(&shape, &sweep);
        let nc = NoContactModel::Exponential { area: 1.0 };
        let mut scr = AreaScratch::new();
        for model in models {
            let pc = model.prepare_for_sweep(&contact, &sweep);
            let want: Vec<Real> = poses
                .iter()
                .map(|q| {
                    let (s, c) = q.yaw.sin_cos();
                    let mut v = 0.0;
                    if area.in_reach(q.x, q.y) {
                        v += area.no_contact_log_likelihood_in_reach(&nc, q.x, q.y, c, s, &mut scr);
                    }
                    v + ContactModel::log_likelihood_prepared(&shape, &pc, q.x, q.y, q.yaw, c, s)
                })
                .collect();
            for threads in [1, 2] {
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .unwrap();
                let mut b = ParticleBelief::new(&shape, &poses, 0.0125, None, model)
                    .unwrap()
                    .with_no_contact_model(nc)
                    .unwrap();
                pool.install(|| b.update(&sweep, Some(&contact))).unwrap();
                // Pruning keeps the survivors in order: match them to the poses.
                let kept = b.poses();
                assert!(kept.len() > 200, "{} kept", kept.len());
                let mut j = 0;
                for (i, (q, w)) in poses.iter().zip(&want).enumerate() {
                    if j < kept.len() && (kept[j].x, kept[j].y) == (q.x, q.y) {
                        let got = b.log_likelihoods()[j];
                        assert_eq!(
                            got.to_bits(),
                            w.to_bits(),
                            "particle {i} on {threads} threads"
                        );
                        j += 1;
                    }
                }
                assert_eq!(j, kept.len());
            }
        }
    }

    #[test]
    fn cached_weights_follow_every_change_of_the_log_weights() {
        use crate::geometry::Sweep;
        use crate::models::Contact;
        let s = rect();
        let poses: Vec<Pose2> = (0..3000)
            .map(|i| {
                let t = i as f64 / 3000.0;
                Pose2::new(0.3 + 0.4 * t, 0.5 + 0.05 * (t * 40.0).sin(), t * 6.0).unwrap()
            })
            .collect();
        let mut b = ParticleBelief::new(&s, &poses, 0.0125, None, ContactModel::PAPER).unwrap();
        let fresh = |b: &ParticleBelief| normalized(b.log_weights());
        let check = |b: &ParticleBelief, what: &str| {
            // Read the cache first, then compare with a fresh normalisation, bit for bit.
            let (ess, mean) = (b.effective_sample_size(), b.mean());
            assert_eq!(b.weights(), fresh(b), "{what}");
            let w = fresh(b);
            let sq: Vec<Real> = w.iter().map(|v| v * v).collect();
            assert_eq!(ess, 1.0 / deterministic_sum(&sq), "{what}");
            assert_eq!(mean, b.mean(), "{what}");
        };
        check(&b, "new");
        // A free sweep through part of the cloud (reweights, prunes nothing).
        let free = Sweep::new(Point2::new(0.2, 0.45), Point2::new(0.5, 0.45), 0.0125).unwrap();
        b.update(&free, None).unwrap();
        check(&b, "no-contact update");
        // A contact (reweights and prunes).
        let p = Point2::new(0.45, 0.5);
        let sweep = Sweep::new(
            Point2::new(0.45, 0.8),
            p + Vector2::new(0.0, 0.0125),
            0.0125,
        )
        .unwrap();
        b.update(
            &sweep,
            Some(&Contact::new(p, Some(Vector2::new(0.0, 1.0))).unwrap()),
        )
        .unwrap();
        assert!(b.effective_sample_size() < 2000.0, "the contact reweighted");
        check(&b, "contact update");
        b.resample(&mut ChaCha8Rng::seed_from_u64(3));
        check(&b, "resampling");
        assert!(b.weights().iter().all(|&w| w == 1.0 / b.len() as Real));
        b.update(&free, None).unwrap();
        check(&b, "an update after a resampling");
        // A refused update (the tip's radius differs) leaves the cached weights as they were.
        let before = b.weights();
        let wide = Sweep::new(Point2::new(0.2, 0.45), Point2::new(0.5, 0.45), 0.02).unwrap();
        assert!(b.update(&wide, None).is_err());
        assert_eq!(b.weights(), before);
        check(&b, "a refused update");
    }

    #[test]
    fn construction_validates() {
        let s = rect();
        let q = [Pose2::new(0.0, 0.0, 0.0).unwrap()];
        let m = ContactModel::PAPER;
        assert!(matches!(
            ParticleBelief::new(&s, &[], 0.01, None, m),
            Err(DdafsError::NoParticles)
        ));
        assert!(matches!(
            ParticleBelief::new(&s, &q, 0.01, Some(&[0.0]), m),
            Err(crate::DdafsError::WeightsVanished { operation, .. })
                if operation.contains("all-zero weights")
        ));
        assert!(matches!(
            ParticleBelief::new(&s, &q, 0.01, Some(&[1.0, 2.0]), m),
            Err(crate::DdafsError::LengthMismatch {
                name: "weights",
                got: 2,
                expected: 1
            })
        ));
        assert!(matches!(
            ParticleBelief::new(&s, &q, 0.01, Some(&[-1.0]), m),
            Err(crate::DdafsError::InvalidArgument { name: "weights", reason, .. })
                if reason.contains("non-negative, got -1")
        ));
        let nan = [Pose2 {
            x: f64::NAN,
            y: 0.0,
            yaw: 0.0,
        }];
        assert!(matches!(
            ParticleBelief::new(&s, &nan, 0.01, None, m),
            Err(crate::DdafsError::NonFinite { name: "pose.x", .. })
        ));
        let b = ParticleBelief::new(&s, &q, 0.01, Some(&[3.0]), m).unwrap();
        assert_eq!(b.weights(), vec![1.0]);
    }

    #[test]
    fn yaw_mean_is_modulo_symmetry() {
        let s = rect();
        let q = [
            Pose2::new(0.0, 0.0, 0.1).unwrap(),
            Pose2::new(0.0, 0.0, 0.1 + std::f64::consts::PI).unwrap(),
        ];
        let b = ParticleBelief::new(&s, &q, 0.01, None, ContactModel::PAPER).unwrap();
        assert!((b.mean().yaw - 0.1).abs() < 1e-12);
        assert!(b.covariance()[(2, 2)] < 1e-20);
        let q2 = [
            Pose2::new(0.0, 0.0, 3.1).unwrap(),
            Pose2::new(0.0, 0.0, 0.05).unwrap(),
        ];
        let b2 = ParticleBelief::new(&s, &q2, 0.01, None, ContactModel::PAPER).unwrap();
        let mean = b2.mean().yaw;
        let expect = wrap_positive(
            0.5 * (3.1 - std::f64::consts::PI + 0.05),
            std::f64::consts::PI,
        );
        assert!((mean - expect).abs() < 1e-12, "{mean} vs {expect}");
    }

    #[test]
    fn sweep_prunes_swept_particles_and_keeps_others() {
        // A capsule covering a whole small square particle: A_int = A_max = area, P(NC) = 0.
        let s = ConvexPolygon::rectangle(0.02, 0.02).unwrap();
        let q = [
            Pose2::new(0.5, 0.0, 0.3).unwrap(),
            Pose2::new(0.5, 1.0, 0.0).unwrap(),
        ];
        let mut b = ParticleBelief::new(&s, &q, 0.05, None, ContactModel::PAPER).unwrap();
        let sw = Sweep::new(Point2::new(0.0, 0.0), Point2::new(1.0, 0.0), 0.05).unwrap();
        let u = b.update(&sw, None).unwrap();
        assert_eq!(u.pruned, 1);
        assert_eq!(b.len(), 1);
        assert_eq!(b.pose(0).y, 1.0);
        // Sweeping the last one away is refused and leaves the belief unchanged.
        let sw2 = Sweep::new(Point2::new(0.0, 1.0), Point2::new(1.0, 1.0), 0.05).unwrap();
        let before = b.poses();
        assert!(matches!(
            b.update(&sw2, None),
            Err(DdafsError::WeightsVanished { .. })
        ));
        assert_eq!(b.poses(), before);
        assert_eq!(b.log_weights(), &[0.0]);
    }

    #[test]
    fn a_blocked_start_keeps_only_poses_that_touch_it() {
        let s = ConvexPolygon::rectangle(0.2, 0.1).unwrap();
        let near = Pose2::new(0.5, 0.5, 0.0).unwrap();
        let far = Pose2::new(0.5, 0.9, 0.0).unwrap();
        let mut b = ParticleBelief::new(&s, &[near, far], 0.01, None, ContactModel::PAPER).unwrap();
        let u = b.update_blocked(Point2::new(0.59, 0.5)).unwrap();
        assert_eq!(u.pruned, 1);
        assert_eq!(b.poses(), vec![near]);
        assert!(b.history()[0].blocked);
        // A start no particle touches is refused, and nothing changes.
        assert!(matches!(
            b.update_blocked(Point2::new(0.1, 0.1)),
            Err(crate::DdafsError::WeightsVanished { operation, .. })
                if operation.contains("blocked-start")
        ));
        assert_eq!(b.len(), 1);
        assert_eq!(b.history().len(), 1);
    }

    #[test]
    fn from_grid_respects_the_posterior() {
        let s = rect();
        let mut g =
            GridBelief::new(Bounds::new(0.0, 0.0, 1.0, 1.0).unwrap(), 0.02, &s, 0.0125).unwrap();
        let sw = Sweep::new(Point2::new(0.3, 0.3), Point2::new(0.3, 0.3), 0.0125).unwrap();
        g.update(
            &sw,
            Some(&Contact::new(Point2::new(0.3, 0.3), None).unwrap()),
        )
        .unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let b = ParticleBelief::from_grid(&g, 4000, ContactModel::PAPER, &mut rng).unwrap();
        assert_eq!(b.len(), 4000);
        let reach = g.rho() + g.radius() + 0.02;
        for q in b.poses() {
            assert!((q.x - 0.3).hypot(q.y - 0.3) < reach);
            assert!((0.0..TAU).contains(&q.yaw));
        }
        let mut rng2 = ChaCha8Rng::seed_from_u64(7);
        let b2 = ParticleBelief::from_grid(&g, 4000, ContactModel::PAPER, &mut rng2).unwrap();
        assert_eq!(b.poses(), b2.poses());
    }

    /// The naive decision `accept_move` must reproduce: every term in history order.
    fn naive_move(
        b: &ParticleBelief,
        q: (Real, Real, Real, Real, Real),
        old: Real,
        ln_u: Real,
    ) -> Option<Real> {
        let mut scr = AreaScratch::new();
        let mut ll = 0.0;
        for e in b.history() {
            ll += e.log_likelihood(b.shape(), &b.no_contact_model(), q, &mut scr);
            if ll == Real::NEG_INFINITY {
                return None;
            }
        }
        (ln_u < ll - old).then_some(ll)
    }

    #[test]
    fn early_rejection_decides_exactly_as_the_full_sum() {
        use rand::Rng;
        let s = rect();
        for model in [
            ContactModel::PAPER.with_vertex_normals(true),
            ContactModel::PAPER.with_spurious(0.05, 1.0).unwrap(),
        ] {
            let truth = Pose2::new(0.5, 0.5, 0.3).unwrap();
            let mut b = ParticleBelief::new(&s, &[truth], 0.0125, None, model)
                .unwrap()
                .with_no_contact_model(NoContactModel::Exponential { area: 2e-4 })
                .unwrap();
            let (sn, cs) = truth.yaw.sin_cos();
            let n = Vector2::new(cs, sn);
            let p = truth.position() + n * 0.125;
            let f = p + n * 0.0125;
            // A contact on the +x face, free sweeps past the object, a blocked start.
            b.add_evidence(
                &Sweep::new(f + n * 0.2, f, 0.0125).unwrap(),
                Some(&Contact::new(p, Some(n)).unwrap()),
            )
            .unwrap();
            for (a, z) in [((0.2, 0.62), (0.8, 0.62)), ((0.3, 0.3), (0.7, 0.45))] {
                let sw = Sweep::new(Point2::new(a.0, a.1), Point2::new(z.0, z.1), 0.0125).unwrap();
                b.add_evidence(&sw, None).unwrap();
            }
            b.update_blocked(p + n * 0.005).unwrap();
            let history = b.history().to_vec();
            let models: Vec<SweptAreaModel<'_>> = history
                .iter()
                .map(|e| SweptAreaModel::with_a_max(b.shape(), &e.sweep, e.a_max))
                .collect();
            let order = move_evaluation_order(&history);
            assert_eq!(order[0], 3, "the blocked start comes first");
            let mut scr = MoveScratch::default();
            let mut rng = ChaCha8Rng::seed_from_u64(5);
            let (mut accepted, mut rejected) = (0, 0);
            for _ in 0..20_000 {
                let x = 0.5 + 0.03 * (rng.random::<Real>() - 0.5);
                let y = 0.5 + 0.03 * (rng.random::<Real>() - 0.5);
                let yaw = 0.3 + 0.2 * (rng.random::<Real>() - 0.5);
                let (sn, cs) = yaw.sin_cos();
                let q = (x, y, yaw, cs, sn);
                let old = naive_move(&b, (0.5, 0.5, 0.3, 0.3f64.cos(), 0.3f64.sin()), -1e9, 0.0)
                    .unwrap()
                    - 40.0 * rng.random::<Real>();
                let ln_u = rng.random::<Real>().ln();
                let want = naive_move(&b, q, old, ln_u);
                let got = accept_move(
                    &history,
                    &models,
                    &order,
                    b.shape(),
                    &b.no_contact_model(),
                    q,
                    old,
                    ln_u,
                    &mut scr,
                );
                assert_eq!(got.map(Real::to_bits), want.map(Real::to_bits), "{q:?}");
                if got.is_some() {
                    accepted += 1;
                } else {
                    rejected += 1;
                }
            }
            // Both outcomes are exercised.
            assert!(accepted > 500 && rejected > 500, "{accepted} / {rejected}");
        }
    }

    #[test]
    fn contact_update_prefers_consistent_poses() {
        let s = rect();
        let truth = Pose2::new(0.5, 0.5, 0.0).unwrap();
        let wrong = Pose2::new(0.52, 0.5, 0.0).unwrap();
        let mut b =
            ParticleBelief::new(&s, &[truth, wrong], 0.0125, None, ContactModel::PAPER).unwrap();
        // Approach the +x face along -x; contact at x = 0.625 + r.
        let sw = Sweep::new(Point2::new(0.9, 0.5), Point2::new(0.6375, 0.5), 0.0125).unwrap();
        let c = Contact::new(Point2::new(0.625, 0.5), Some(Vector2::new(1.0, 0.0))).unwrap();
        b.update(&sw, Some(&c)).unwrap();
        let w = b.weights();
        assert!(w[0] > w[1], "{w:?}");
        assert_eq!(b.map_estimate(), truth);
    }
}
