//! Whether the evidence still explains the estimate: a consistency diagnostic for S2, and
//! the settings of the collapse guard.
//!
//! Two figures, both for the particle subtask:
//!
//! - **Surprise** of each observation z: its predictive likelihood under the belief before
//!   it, `p(z) = Σ_i w_i L(z | x_i)` (the normaliser of the Bayes update, with the
//!   normalised weights w_i and the likelihood L of Eq. 11–15), compared with the largest
//!   value the likelihood can take, `L_max`: `surprise = ln L_max − ln p(z)`, in nats, never
//!   negative up to rounding. `L_max` is 1 for a free or blocked sweep (a probability) and
//!   the product of the Gaussian normalising constants of Eq. 15 (and of the stop term,
//!   when on) for a contact, so that a contact exactly where the belief expects it has
//!   surprise 0 whatever σ_P and σ_n. For a contact explained by a point-like belief, twice
//!   the surprise is the χ² of its residuals; an observation is *surprising* when
//!   `2 · surprise` exceeds the χ² quantile for its residual terms (1 for the point, 1 for
//!   the normal, 1 for the stop position) at [`ConsistencySpec::surprise_level`], and, for a
//!   free or blocked sweep, when `p(z) < 1 − surprise_level`.
//! - **χ² test** of all the contacts the belief holds, at the current estimate: for each,
//!   the distance of its point from the nearest face in units of σ_P, the angle of its
//!   normal from that face's (or, with vertex normals, from the vertex's cone) in units of
//!   σ_n, and, with the stop term, the distance of the stopped tip's surface from the
//!   object in units of σ_s, squared and summed. It is evaluated at the posterior mean and
//!   at the highest-weight particle, and the smaller is kept (a mean between two modes is
//!   no pose at all). Its degrees of freedom are the number of residual terms; none are
//!   taken off for the three estimated DOFs, since the estimate is the posterior of all the
//!   evidence (free sweeps too), not a least-squares fit of these residuals, which makes
//!   the test conservative.
//! - **Peak search** ([`crate::task::peak`]): a local search of the whole evidence's
//!   likelihood from the estimate; the peak is missed when it finds a pose more than
//!   [`ConsistencySpec::peak_sigmas`] reported standard deviations away that explains the
//!   evidence better by more than [`ConsistencySpec::peak_gain`] nats: the particles'
//!   spread does not cover where the evidence points.
//!
//! The evidence is *consistent* while χ² stays at or below the χ² quantile at
//! [`ConsistencySpec::level`] (default 0.999), no more than
//! [`ConsistencySpec::max_surprising`] of the last [`ConsistencySpec::window`]
//! observations were surprising, and the peak search missed no peak.
//!
//! With [`ConsistencySpec::gate`] (the default), the Localizer never reports "converged"
//! while the test says the evidence contradicts the estimate: the subtask keeps sensing if
//! its budget allows, and otherwise finishes with
//! [`FinishReason::Inconsistent`](crate::task::FinishReason::Inconsistent).

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::belief::weights::{deterministic_sum, max_value, CHUNK};
use crate::belief::{Evidence, ParticleBelief};
use crate::error::Result;
use crate::geometry::polygon::signed_distance_to_faces;
use crate::geometry::{AreaScratch, ConvexPolygon, Sweep};
use crate::math::{wrap_angle_near, Pose2, Real};
use crate::models::swept_area::{max_sweepable_area, SweptAreaModel};
use crate::models::{Contact, ContactModel};
use crate::task::peak::PeakSearch;
use crate::task::spec::spec_error;

/// What the Localizer does when no particle explains an observation.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum CollapsePolicy {
    /// ddafs: re-seed S2 from the region and the evidence it trusts (see
    /// [`ConsistencySpec::collapse_surprise`]), log a `collapse` event and go on.
    #[default]
    Reseed,
    /// The paper's: the update is refused with
    /// [`DdafsError::WeightsVanished`](crate::DdafsError::WeightsVanished) (the simulator's
    /// episode then ends "lost"), and an observation explained only very badly is taken as
    /// it is.
    Error,
}

/// The consistency diagnostic and the collapse guard (the task's `[consistency]` section;
/// every field has a default).
///
/// ```toml
/// [consistency]
/// level = 0.999
/// surprise_level = 0.999
/// window = 5
/// max_surprising = 2
/// gate = true
/// collapse = "reseed"      # or "error", the paper's
/// collapse_surprise = 50.0
/// covariance_inflation = 1.0
/// peak_sigmas = 3.0
/// peak_gain = 1.0
/// ```
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConsistencySpec {
    /// Level of the χ² test of the contacts at the estimate, in (0, 1) (default 0.999).
    #[serde(default = "default_level")]
    pub level: Real,
    /// Level at which one observation counts as surprising, in (0, 1) (default 0.999).
    #[serde(default = "default_level")]
    pub surprise_level: Real,
    /// Recent observations over which surprising ones are counted (default 5).
    #[serde(default = "default_window")]
    pub window: usize,
    /// The evidence is also inconsistent when more than this many of the last `window` S2
    /// observations were surprising (default 2): a bias that the collapse guard keeps
    /// re-seeding away shows up here rather than in the χ² of the contacts it kept.
    #[serde(default = "default_max_surprising")]
    pub max_surprising: usize,
    /// "Converged" only while the evidence is consistent (default true; false is the
    /// paper's stop rule, on the uncertainty bounds alone). A subtask whose bounds are met
    /// but whose evidence is inconsistent keeps sensing until its budget is spent, or, with
    /// no budget (`max_sweeps`, `max_contacts`), for `window` more sweeps; it then finishes
    /// as `inconsistent`.
    #[serde(default = "default_true")]
    pub gate: bool,
    /// What to do when no particle explains an observation (default `reseed`).
    #[serde(default)]
    pub collapse: CollapsePolicy,
    /// With `collapse = "reseed"`, an observation whose surprise exceeds this many nats is
    /// one that no particle explains, as is one after which every weight would vanish
    /// (default 50: a contact point about 10 σ_P from every particle). On re-seeding, an
    /// earlier contact is trusted again when its surprise under the re-seeded belief is at
    /// most this.
    #[serde(default = "default_collapse_surprise")]
    pub collapse_surprise: Real,
    /// Factor on the particle covariance, at least 1, in the reported estimate
    /// ([`Localizer::estimate`](crate::task::Localizer::estimate)) and in the stop rule's
    /// bounds (default 1, the paper's: the particles' own spread). Above 1 it stands for
    /// errors the measurement models leave out, so that "converged" is not a confident
    /// wrong answer: with a wrist sensor, the arm's per-sweep kinematic offset moves both the
    /// reported stop and the contact point, which the models take as independent.
    #[serde(default = "default_inflation")]
    pub covariance_inflation: Real,
    /// The peak search ([`crate::task::peak`]): the evidence is also inconsistent when a
    /// local search of the evidence's likelihood from the estimate finds a pose more than
    /// this many reported standard deviations from it (default 3; 0 turns the search off)
    /// that explains the evidence better by more than `peak_gain` nats.
    #[serde(default = "default_peak_sigmas")]
    pub peak_sigmas: Real,
    /// The log-likelihood gain, nats, above which a distant pose counts (default 1).
    #[serde(default = "default_peak_gain")]
    pub peak_gain: Real,
}

fn default_level() -> Real {
    0.999
}
fn default_window() -> usize {
    5
}
fn default_max_surprising() -> usize {
    2
}
fn default_true() -> bool {
    true
}
fn default_collapse_surprise() -> Real {
    50.0
}
fn default_inflation() -> Real {
    1.0
}
fn default_peak_sigmas() -> Real {
    3.0
}
fn default_peak_gain() -> Real {
    1.0
}

impl Default for ConsistencySpec {
    fn default() -> Self {
        Self {
            level: default_level(),
            surprise_level: default_level(),
            window: default_window(),
            max_surprising: default_max_surprising(),
            gate: true,
            collapse: CollapsePolicy::Reseed,
            collapse_surprise: default_collapse_surprise(),
            covariance_inflation: default_inflation(),
            peak_sigmas: default_peak_sigmas(),
            peak_gain: default_peak_gain(),
        }
    }
}

impl ConsistencySpec {
    /// The paper's behaviour: the diagnostic is reported but does not hold back
    /// "converged", and a collapse is an error.
    pub fn paper() -> Self {
        Self {
            gate: false,
            collapse: CollapsePolicy::Error,
            ..Self::default()
        }
    }

    /// Checks the settings; errors name the field (`consistency.<name>`).
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("level", self.level),
            ("surprise_level", self.surprise_level),
        ] {
            if !(v > 0.0 && v < 1.0) {
                return Err(spec_error(
                    &format!("consistency.{name}"),
                    format!("must be within (0, 1), got {v}"),
                ));
            }
        }
        if self.window == 0 {
            return Err(spec_error(
                "consistency.window",
                "must be at least 1".into(),
            ));
        }
        if !(self.covariance_inflation.is_finite() && self.covariance_inflation >= 1.0) {
            return Err(spec_error(
                "consistency.covariance_inflation",
                format!(
                    "must be finite and at least 1, got {}",
                    self.covariance_inflation
                ),
            ));
        }
        if !(self.peak_sigmas.is_finite() && self.peak_sigmas >= 0.0) {
            return Err(spec_error(
                "consistency.peak_sigmas",
                format!(
                    "must be finite and at least 0 (0: off), got {}",
                    self.peak_sigmas
                ),
            ));
        }
        if !(self.peak_gain.is_finite() && self.peak_gain >= 0.0) {
            return Err(spec_error(
                "consistency.peak_gain",
                format!("must be finite and at least 0, got {}", self.peak_gain),
            ));
        }
        if !(self.collapse_surprise.is_finite() && self.collapse_surprise > 0.0) {
            return Err(spec_error(
                "consistency.collapse_surprise",
                format!("must be positive, got {}", self.collapse_surprise),
            ));
        }
        Ok(())
    }
}

/// How well one S2 observation was predicted by the belief before it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ObservationFit {
    /// Observations taken before it (as [`Event::sweep`](crate::task::Event::sweep)).
    pub observation: usize,
    /// Whether it ended in a contact.
    pub contact: bool,
    /// `ln Σ_i w_i L(z | x_i)`: its log predictive likelihood (a log density for a
    /// contact, a log probability otherwise); `-inf` if no particle explains it at all.
    pub log_predictive: Real,
    /// `ln L_max`, the largest value its log-likelihood can take.
    pub log_peak: Real,
    /// `log_peak − log_predictive`, nats.
    pub surprise: Real,
    /// Its residual terms (0 for a free or blocked sweep).
    pub terms: usize,
    /// Whether it was surprising at the task's `surprise_level`.
    pub surprising: bool,
}

/// The diagnostic's figures ([`Localizer::consistency`](crate::Localizer::consistency)).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Consistency {
    /// Contacts in the test (those the belief holds; dropped ones not counted).
    pub contacts: usize,
    /// χ² of their residuals at the better of the mean and the highest-weight particle.
    pub chi2: Real,
    /// Its degrees of freedom (the residual terms).
    pub dof: usize,
    /// The χ² quantile at the task's `level` for `dof` (0 when there is nothing to test).
    pub threshold: Real,
    /// `P(χ²_dof ≥ chi2)`; 1 with nothing to test.
    pub p_value: Real,
    /// `chi2 ≤ threshold` and `recent_surprising ≤ max_surprising`: the evidence explains
    /// the estimate.
    pub consistent: bool,
    /// `chi2 ≤ threshold` alone.
    pub chi2_consistent: bool,
    /// The surprise of the last S2 observation, nats.
    pub last_surprise: Option<Real>,
    /// The largest surprise of an S2 observation so far, nats.
    pub max_surprise: Option<Real>,
    /// Surprising observations among the last `window`.
    pub recent_surprising: usize,
    /// S2 observations scored so far.
    pub observations: usize,
    /// Collapses the guard has re-seeded from.
    pub collapses: usize,
    /// The peak search at the estimate ([`crate::task::peak`]); `None` when it is off,
    /// before S2's first contact, or when no start has a finite likelihood.
    #[serde(default)]
    pub peak: Option<PeakSearch>,
}

/// `ln L_max` of an observation: 0 without a contact; with one, the Gaussian normalising
/// constants of Eq. 15 (point, and normal if measured) and of the stop term if `model`
/// has it.
pub fn log_peak(model: &ContactModel, contact: Option<&Contact>) -> (Real, usize) {
    let Some(c) = contact else {
        return (0.0, 0);
    };
    let ln_sqrt_2pi = 0.5 * std::f64::consts::TAU.ln();
    let mut v = -ln_sqrt_2pi - model.sigma_p().ln();
    let mut terms = 1;
    if c.normal().is_some() {
        v += -ln_sqrt_2pi - model.sigma_n().ln();
        terms += 1;
    }
    if let Some(s) = model.stop_sigma() {
        v += -ln_sqrt_2pi - s.ln();
        terms += 1;
    }
    (v, terms)
}

/// `ln Σ_i w_i L(z | x_i)` of the sweep `sweep` with `contact` (or blocked at its start)
/// under `belief`, without changing it; the same likelihood as
/// [`ParticleBelief::update`]. Deterministic whatever the thread count.
pub fn log_predictive(
    belief: &ParticleBelief,
    sweep: &Sweep,
    contact: Option<&Contact>,
    blocked: bool,
) -> Real {
    let shape = belief.shape();
    let a_max = max_sweepable_area(shape, sweep);
    let e = Evidence::new(
        *sweep,
        contact.copied(),
        a_max,
        blocked,
        &belief.contact_model(),
    );
    let model = SweptAreaModel::with_a_max(shape, sweep, a_max);
    let nc = belief.no_contact_model();
    let (xs, ys, yaws, cs, ss, lw) = (
        &belief.x,
        &belief.y,
        &belief.yaw,
        &belief.cos,
        &belief.sin,
        &belief.log_w,
    );
    let eval = |scr: &mut AreaScratch, i: usize| -> Real {
        lw[i]
            + e.log_likelihood_in(
                &model,
                shape,
                &nc,
                (xs[i], ys[i], yaws[i], cs[i], ss[i]),
                scr,
            )
    };
    let n = belief.len();
    let joint: Vec<Real> = if n <= CHUNK {
        let mut scr = AreaScratch::new();
        (0..n).map(|i| eval(&mut scr, i)).collect()
    } else {
        (0..n)
            .into_par_iter()
            .with_min_len(CHUNK)
            .map_init(AreaScratch::new, eval)
            .collect()
    };
    log_sum_exp(&joint) - log_sum_exp(lw)
}

/// A particle belief's poses, log weights and per-particle log-likelihoods before an
/// update, from which the update's normaliser `ln Σ_i w_i L(z | x_i)` follows without
/// evaluating the likelihood again: `L(z | x_i)` is the increase of particle i's
/// log-likelihood, and the particles the update pruned (below `exp(−745)` of the best)
/// contribute nothing in double precision.
pub(crate) struct PriorSnapshot {
    x: Vec<Real>,
    y: Vec<Real>,
    yaw: Vec<Real>,
    log_w: Vec<Real>,
    log_lik: Vec<Real>,
}

impl PriorSnapshot {
    pub(crate) fn of(b: &ParticleBelief) -> Self {
        Self {
            x: b.x.clone(),
            y: b.y.clone(),
            yaw: b.yaw.clone(),
            log_w: b.log_w.clone(),
            log_lik: b.log_lik.clone(),
        }
    }

    /// The normaliser of the update that turned this snapshot into `after` (which must
    /// have been one `update`, without resampling: pruning keeps the order of the rest).
    pub(crate) fn log_predictive(&self, after: &ParticleBelief) -> Real {
        let mut terms = Vec::with_capacity(after.len());
        let mut j = 0;
        for i in 0..after.len() {
            while j < self.x.len()
                && !(self.x[j] == after.x[i]
                    && self.y[j] == after.y[i]
                    && self.yaw[j] == after.yaw[i])
            {
                j += 1;
            }
            if j == self.x.len() {
                break;
            }
            terms.push(self.log_w[j] + (after.log_lik[i] - self.log_lik[j]));
            j += 1;
        }
        log_sum_exp(&terms) - log_sum_exp(&self.log_w)
    }
}

fn log_sum_exp(v: &[Real]) -> Real {
    let m = max_value(v);
    if !m.is_finite() {
        return m;
    }
    let e: Vec<Real> = v.iter().map(|&l| (l - m).exp()).collect();
    m + deterministic_sum(&e).ln()
}

/// The squared normalised residuals of a contact at `pose` and their number: the point's
/// distance from the face that best explains it (as Eq. 15's hard assignment) over σ_P,
/// its normal's angle from that face's normal (or vertex cone) over σ_n, and, with the
/// stop term, the stopped tip surface's signed distance from the object over σ_s. `stop` is
/// the tip centre where the sweep stopped and `radius` the tip's.
pub fn contact_chi2(
    shape: &ConvexPolygon,
    model: &ContactModel,
    pose: &Pose2,
    contact: &Contact,
    stop: crate::math::Point2,
    radius: Real,
) -> (Real, usize) {
    let (s, c) = pose.yaw.sin_cos();
    let to_local = |p: crate::math::Point2| {
        let dx = p.x - pose.x;
        let dy = p.y - pose.y;
        (c * dx + s * dy, -s * dx + c * dy)
    };
    let (lx, ly) = to_local(contact.point());
    let local_normal = contact.normal().map(|n| n.y.atan2(n.x) - pose.yaw);
    let sp2 = model.sigma_p().powi(2);
    let sn2 = model.sigma_n().powi(2);
    let faces = shape.faces();
    let m = faces.len();
    let mut best = Real::INFINITY;
    for (k, f) in faces.iter().enumerate() {
        let wx = lx - f.a.x;
        let wy = ly - f.a.y;
        let t_raw = wx * f.direction.x + wy * f.direction.y;
        let t = t_raw.clamp(0.0, f.length);
        let ex = wx - t * f.direction.x;
        let ey = wy - t * f.direction.y;
        let mut q = (ex * ex + ey * ey) / sp2;
        if let Some(phi) = local_normal {
            let dn = if model.vertex_normals() && t_raw >= f.length {
                cone_deviation(phi, f.normal_angle, f.exterior)
            } else if model.vertex_normals() && t_raw <= 0.0 {
                let g = &faces[(k + m - 1) % m];
                cone_deviation(phi, g.normal_angle, g.exterior)
            } else {
                wrap_angle_near(phi - f.normal_angle)
            };
            q += dn * dn / sn2;
        }
        best = best.min(q);
    }
    let mut terms = 1 + usize::from(local_normal.is_some());
    if let Some(ss) = model.stop_sigma() {
        let (sx, sy) = to_local(stop);
        let e = signed_distance_to_faces(faces, sx, sy) - radius;
        best += e * e / (ss * ss);
        terms += 1;
    }
    (best, terms)
}

/// Angular distance from `phi` to the arc `[start, start + width]` (zero inside).
fn cone_deviation(phi: Real, start: Real, width: Real) -> Real {
    let tau = std::f64::consts::TAU;
    let d = (phi - start).rem_euclid(tau);
    if d <= width {
        0.0
    } else {
        (d - width).min(tau - d)
    }
}

/// `ln Γ(x)` for `x > 0` (Lanczos, g = 7, 9 terms; relative error below 1e-14).
fn ln_gamma(x: Real) -> Real {
    const G: [Real; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        let pi = std::f64::consts::PI;
        return (pi / (pi * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = G[0];
    let t = x + 7.5;
    for (i, g) in G.iter().enumerate().skip(1) {
        a += g / (x + i as Real);
    }
    0.5 * std::f64::consts::TAU.ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// The regularised lower incomplete gamma function `P(a, x)`.
fn gamma_p(a: Real, x: Real) -> Real {
    if x <= 0.0 {
        return 0.0;
    }
    let lg = ln_gamma(a);
    if x < a + 1.0 {
        // Series.
        let mut sum = 1.0 / a;
        let mut term = sum;
        let mut n = a;
        for _ in 0..1000 {
            n += 1.0;
            term *= x / n;
            sum += term;
            if term.abs() < sum.abs() * 1e-16 {
                break;
            }
        }
        (sum.ln() - x + a * x.ln() - lg).exp().min(1.0)
    } else {
        // Continued fraction (modified Lentz) for Q = 1 − P.
        let tiny = 1e-300;
        let mut b = x + 1.0 - a;
        let mut c = 1.0 / tiny;
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..1000 {
            let an = -(i as Real) * (i as Real - a);
            b += 2.0;
            d = an * d + b;
            if d.abs() < tiny {
                d = tiny;
            }
            c = b + an / c;
            if c.abs() < tiny {
                c = tiny;
            }
            d = 1.0 / d;
            let del = d * c;
            h *= del;
            if (del - 1.0).abs() < 1e-16 {
                break;
            }
        }
        let q = (-x + a * x.ln() - lg).exp() * h;
        (1.0 - q).clamp(0.0, 1.0)
    }
}

/// `P(χ²_k ≤ x)`.
pub fn chi2_cdf(x: Real, k: usize) -> Real {
    if k == 0 {
        return 1.0;
    }
    gamma_p(0.5 * k as Real, 0.5 * x.max(0.0))
}

/// The `level` quantile of χ² with `k` degrees of freedom (0 for `k = 0`), by bisection on
/// [`chi2_cdf`] to 1e-10 relative.
pub fn chi2_quantile(level: Real, k: usize) -> Real {
    if k == 0 || level <= 0.0 {
        return 0.0;
    }
    let mut hi = (k as Real).max(1.0);
    while chi2_cdf(hi, k) < level && hi < 1e12 {
        hi *= 2.0;
    }
    let mut lo = 0.0;
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if chi2_cdf(mid, k) < level {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo <= 1e-10 * hi {
            break;
        }
    }
    0.5 * (lo + hi)
}

/// Whether an observation with this surprise and these residual terms is surprising at
/// `level`.
pub fn is_surprising(surprise: Real, terms: usize, level: Real) -> bool {
    if !surprise.is_finite() {
        return true;
    }
    if terms == 0 {
        surprise > -(1.0 - level).ln()
    } else {
        2.0 * surprise > chi2_quantile(level, terms)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{Point2, Vector2};

    #[test]
    fn chi2_quantiles_match_the_tables() {
        // Standard table values.
        for (k, level, q) in [
            (1, 0.95, 3.841_458_820_694_124),
            (1, 0.999, 10.827_566_170_662_733),
            (2, 0.999, 13.815_510_557_964_274),
            (3, 0.999, 16.266_236_196_238_13),
            (10, 0.95, 18.307_038_053_275_146),
            (30, 0.999, 59.703_064_304_429_93),
        ] {
            let got = chi2_quantile(level, k);
            assert!(
                (got - q).abs() < 1e-7 * q,
                "k {k} level {level}: {got} vs {q}"
            );
            assert!((chi2_cdf(q, k) - level).abs() < 1e-9);
        }
        assert_eq!(chi2_quantile(0.999, 0), 0.0);
        assert!((ln_gamma(5.0) - 24f64.ln()).abs() < 1e-12);
        assert!((ln_gamma(0.5) - std::f64::consts::PI.sqrt().ln()).abs() < 1e-12);
    }

    #[test]
    fn residuals_of_a_contact() {
        let shape = ConvexPolygon::rectangle(0.2, 0.1).unwrap();
        let model = ContactModel::new(0.005, 0.1).unwrap();
        let pose = Pose2::new(1.0, 2.0, 0.0).unwrap();
        let exact = Contact::new(Point2::new(1.1, 2.0), Some(Vector2::x())).unwrap();
        let stop = Point2::new(1.11, 2.0);
        let (q, t) = contact_chi2(&shape, &model, &pose, &exact, stop, 0.01);
        assert!(q < 1e-20 && t == 2, "{q} {t}");
        // 10 mm off the face (2 σ) and 0.1 rad off the normal (1 σ): χ² = 5.
        let off = Contact::new(
            Point2::new(1.11, 2.0),
            Some(Vector2::new(0.1f64.cos(), 0.1f64.sin())),
        )
        .unwrap();
        let (q, _) = contact_chi2(&shape, &model, &pose, &off, stop, 0.01);
        assert!((q - 5.0).abs() < 1e-9, "{q}");
        // With the stop term, a tip stopped 4 mm clear of the face at σ_s = 2 mm adds 4.
        let m2 = model.with_stop_sigma(Some(0.002)).unwrap();
        let (q, t) = contact_chi2(&shape, &m2, &pose, &exact, Point2::new(1.114, 2.0), 0.01);
        assert!((q - 4.0).abs() < 1e-9 && t == 3, "{q}");
        // It agrees with the log-likelihood of Eq. 15: χ² = 2 (ln L_max − ln L).
        let ll = model.log_likelihood(&shape, &pose, &off);
        let (peak, _) = log_peak(&model, Some(&off));
        assert!((2.0 * (peak - ll) - 5.0).abs() < 1e-9);
        // A vertex contact with a normal inside the cone is exact with vertex normals.
        let mv = model.with_vertex_normals(true);
        let corner = Contact::new(
            Point2::new(1.1, 2.05),
            Some(Vector2::new(1.0, 1.0).normalize()),
        )
        .unwrap();
        let (q, _) = contact_chi2(&shape, &mv, &pose, &corner, stop, 0.01);
        assert!(q < 1e-20, "{q}");
        let (q, _) = contact_chi2(&shape, &model, &pose, &corner, stop, 0.01);
        let expect = (std::f64::consts::FRAC_PI_4 / 0.1).powi(2);
        assert!((q - expect).abs() < 1e-9, "{q} vs {expect}");
    }

    #[test]
    fn predictive_likelihood_is_the_update_normaliser() {
        let shape = ConvexPolygon::rectangle(0.25, 0.15).unwrap();
        let poses = [
            Pose2::new(0.5, 0.5, 0.0).unwrap(),
            Pose2::new(0.52, 0.5, 0.0).unwrap(),
            Pose2::new(0.5, 0.53, 0.1).unwrap(),
        ];
        let w = [0.5, 0.3, 0.2];
        let b = ParticleBelief::new(&shape, &poses, 0.0125, Some(&w), ContactModel::PAPER).unwrap();
        let sw = Sweep::new(Point2::new(0.9, 0.5), Point2::new(0.6375, 0.5), 0.0125).unwrap();
        let c = Contact::new(Point2::new(0.625, 0.5), Some(Vector2::x())).unwrap();
        let got = log_predictive(&b, &sw, Some(&c), false);
        // By hand: Σ w_i L_i with the belief's own evidence model.
        let a_max = max_sweepable_area(&shape, &sw);
        let e = Evidence::new(sw, Some(c), a_max, false, &ContactModel::PAPER);
        let mut scr = AreaScratch::new();
        let sum: Real = poses
            .iter()
            .zip(w)
            .map(|(q, wi)| {
                let (s, co) = q.yaw.sin_cos();
                wi * e
                    .log_likelihood(
                        &shape,
                        &b.no_contact_model(),
                        (q.x, q.y, q.yaw, co, s),
                        &mut scr,
                    )
                    .exp()
            })
            .sum();
        assert!((got - sum.ln()).abs() < 1e-9, "{got} vs {}", sum.ln());
        // The same from the update itself, with a particle pruned on the way.
        let mut b2 = ParticleBelief::new(
            &shape,
            &[
                poses[0],
                poses[1],
                poses[2],
                Pose2::new(0.9, 0.9, 0.0).unwrap(),
            ],
            0.0125,
            Some(&[0.5, 0.3, 0.2, 1e-300]),
            ContactModel::PAPER,
        )
        .unwrap();
        let snap = PriorSnapshot::of(&b2);
        b2.update(&sw, Some(&c)).unwrap();
        assert_eq!(b2.len(), 3);
        let from_update = snap.log_predictive(&b2);
        assert!((from_update - got).abs() < 1e-9, "{from_update} vs {got}");
        // A contact far from every particle is very surprising.
        let far = Contact::new(Point2::new(0.625, 0.9), Some(Vector2::x())).unwrap();
        let sw2 = Sweep::new(Point2::new(0.9, 0.9), Point2::new(0.6375, 0.9), 0.0125).unwrap();
        let lp = log_predictive(&b, &sw2, Some(&far), false);
        let (peak, terms) = log_peak(&ContactModel::PAPER, Some(&far));
        assert!(peak - lp > 1000.0 && is_surprising(peak - lp, terms, 0.999));
        assert!(!is_surprising(peak - got, terms, 0.999), "{}", peak - got);
    }

    #[test]
    fn settings_are_validated() {
        assert!(ConsistencySpec::default().validate().is_ok());
        let e = ConsistencySpec {
            level: 1.0,
            ..Default::default()
        }
        .validate()
        .unwrap_err()
        .to_string();
        assert!(e.contains("consistency.level"), "{e}");
        assert!(ConsistencySpec {
            window: 0,
            ..Default::default()
        }
        .validate()
        .is_err());
        assert!(ConsistencySpec {
            collapse_surprise: -1.0,
            ..Default::default()
        }
        .validate()
        .is_err());
    }
}
