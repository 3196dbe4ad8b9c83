//! The expected information gain of a guarded sweep (paper, Eq. 2).
//!
//! `I(b, a)` is the expected Kullback–Leibler divergence between the belief after the
//! sweep and the belief now, which equals the mutual information between the sweep's
//! outcome Z and the pose Q: `I = H(Z) − H(Z | Q)`.
//!
//! The outcome of a guarded sweep is where along it the first contact happens, or that
//! none happens, or that the tip was blocked at its start. For every hypothesis (a particle,
//! or a grid node), the outcome it predicts is the tip's time of impact
//! ([`impact`](super::impact)). Contact outcomes are binned along the sweep at the
//! contact-point resolution (σ_P by default), and the measurement noise enters as a
//! discrete Gaussian kernel over the bins (σ_P by default): a hypothesis predicting a
//! contact at bin j produces an observed bin j + k with probability K(k). Then
//!
//! - `P(Z)` is the weighted histogram of predicted outcomes convolved with K,
//! - `H(Z | Q) = P(contact) · H(K)`, since a free or blocked outcome is certain given the
//!   pose and a contact's is spread by K alone,
//!
//! and `I = H(Z) − P(contact) · H(K)`, in nats. A sweep that no hypothesis touches has
//! I = 0; one that splits the belief into two equally likely, distinguishable outcomes has
//! I = ln 2.
//!
//! The per-hypothesis pass runs in parallel over fixed chunks whose histograms are summed
//! in chunk order, so the result does not depend on the thread count.

use rayon::prelude::*;

use crate::belief::weights::CHUNK;
use crate::belief::{GridBelief, ParticleBelief};
use crate::error::{check_positive, DdafsError, Result};
use crate::geometry::Sweep;
use crate::math::{point_segment_distance, point_segment_distance_sq, Real};
use crate::planning::impact::{Impact, ImpactMethod, PreparedSweep};

/// Below this many hypotheses the pass stays on the calling thread.
const PARALLEL_MIN: usize = 2 * CHUNK;

/// How the gain is estimated.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GainConfig {
    /// Width of the outcome bins along the sweep, metres (the paper's σ_P).
    pub resolution: Real,
    /// Standard deviation of the observed contact position along the sweep, metres.
    pub noise: Real,
    /// How the time of impact is computed.
    #[serde(default)]
    pub method: ImpactMethod,
    /// Estimate from at most this many particles, chosen by systematic sampling on the
    /// weights (deterministic); all of them if `None`.
    #[serde(default)]
    pub max_hypotheses: Option<usize>,
}

impl GainConfig {
    /// Bins and noise both at `sigma_p`, every particle, the analytic time of impact.
    pub fn new(sigma_p: Real) -> Result<Self> {
        let c = Self {
            resolution: sigma_p,
            noise: sigma_p,
            method: ImpactMethod::Analytic,
            max_hypotheses: None,
        };
        c.validate()?;
        Ok(c)
    }

    /// Checks the fields: positive resolution and noise, a positive hypothesis cap.
    pub fn validate(&self) -> Result<()> {
        check_positive("resolution", self.resolution)?;
        check_positive("noise", self.noise)?;
        if self.max_hypotheses == Some(0) {
            return Err(DdafsError::InvalidArgument {
                name: "max_hypotheses",
                reason: "must be at least 1".into(),
            });
        }
        Ok(())
    }
}

/// The expected information gain of one sweep and what went into it.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct GainReport {
    /// `I(b, a)`, nats.
    pub gain: Real,
    /// Probability that the sweep ends in a contact.
    pub p_contact: Real,
    /// Probability that the tip is blocked at the start.
    pub p_blocked: Real,
    /// Probability that it runs free.
    pub p_free: Real,
    /// Hypotheses whose update the sweep would touch (centre within reach of the sweep).
    pub in_reach: usize,
    /// Hypotheses evaluated.
    pub hypotheses: usize,
}

/// The weighted histogram of predicted outcomes: contact bins, then free, then blocked.
pub(crate) struct Histogram {
    bins: Vec<Real>,
    free: Real,
    blocked: Real,
    pub(crate) in_reach: usize,
}

impl Histogram {
    pub(crate) fn new(n: usize) -> Self {
        Self {
            bins: vec![0.0; n],
            free: 0.0,
            blocked: 0.0,
            in_reach: 0,
        }
    }

    fn add(&mut self, other: &Histogram) {
        self.bins
            .iter_mut()
            .zip(&other.bins)
            .for_each(|(a, b)| *a += b);
        self.free += other.free;
        self.blocked += other.blocked;
        self.in_reach += other.in_reach;
    }

    pub(crate) fn record(&mut self, w: Real, impact: Impact, resolution: Real) {
        match impact {
            Impact::Free => self.free += w,
            Impact::Blocked => self.blocked += w,
            Impact::Contact(t) => {
                let n = self.bins.len();
                let j = ((t / resolution) as usize).min(n - 1);
                self.bins[j] += w;
            }
        }
    }
}

/// The discrete Gaussian kernel of the contact noise over bin offsets −k..=k, normalised,
/// with its entropy.
fn noise_kernel(resolution: Real, noise: Real) -> (Vec<Real>, Real) {
    let k = ((3.0 * noise / resolution).ceil() as usize).clamp(0, 4096);
    let mut ker: Vec<Real> = (0..=2 * k)
        .map(|j| {
            let d = (j as Real - k as Real) * resolution / noise;
            (-0.5 * d * d).exp()
        })
        .collect();
    let s: Real = ker.iter().sum();
    ker.iter_mut().for_each(|v| *v /= s);
    let h = -ker
        .iter()
        .filter(|&&v| v > 0.0)
        .map(|&v| v * v.ln())
        .sum::<Real>();
    (ker, h)
}

fn entropy_term(p: Real) -> Real {
    if p > 0.0 {
        -p * p.ln()
    } else {
        0.0
    }
}

/// `I = H(Z) − P(contact) · H(K)` from a histogram of total weight `total`: (gain,
/// p_contact, p_free, p_blocked).
pub(crate) fn gain_from(
    hist: &Histogram,
    total: Real,
    resolution: Real,
    noise: Real,
) -> (Real, Real, Real, Real) {
    let (ker, hk) = noise_kernel(resolution, noise);
    let k = ker.len() / 2;
    let n = hist.bins.len();
    let mut h = entropy_term(hist.free / total) + entropy_term(hist.blocked / total);
    let mut p_contact = 0.0;
    // Convolve only where the histogram has mass: most bins are empty.
    let mut observed = vec![0.0; n + 2 * k];
    for (j, &w) in hist.bins.iter().enumerate() {
        if w > 0.0 {
            p_contact += w;
            for (o, kv) in observed[j..j + 2 * k + 1].iter_mut().zip(&ker) {
                *o += w * kv;
            }
        }
    }
    h += observed
        .iter()
        .map(|&v| entropy_term(v / total))
        .sum::<Real>();
    let p_contact = p_contact / total;
    let gain = (h - p_contact * hk).max(0.0);
    (gain, p_contact, hist.free / total, hist.blocked / total)
}

/// Runs `eval(i, hists)` for every hypothesis in fixed chunks, in parallel for many, and
/// sums the chunk histograms in order (so the sum does not depend on the thread count).
fn accumulate<N, F>(n: usize, new_set: &N, eval: F) -> Vec<Histogram>
where
    N: Fn() -> Vec<Histogram> + Sync,
    F: Fn(usize, &mut [Histogram]) + Sync,
{
    let chunk = |c: usize| {
        let mut h = new_set();
        for i in c * CHUNK..((c + 1) * CHUNK).min(n) {
            eval(i, &mut h);
        }
        h
    };
    let chunks = n.div_ceil(CHUNK);
    let parts: Vec<Vec<Histogram>> = if n < PARALLEL_MIN {
        (0..chunks).map(chunk).collect()
    } else {
        (0..chunks).into_par_iter().map(chunk).collect()
    };
    let mut total = new_set();
    for p in &parts {
        for (t, h) in total.iter_mut().zip(p) {
            t.add(h);
        }
    }
    total
}

fn bins_for(sweep: &Sweep, resolution: Real) -> Result<usize> {
    let b = (sweep.length() / resolution).ceil().max(1.0);
    if b > 1e6 {
        return Err(DdafsError::InvalidArgument {
            name: "resolution",
            reason: format!(
                "{resolution} m gives {b} bins along a {:.3} m sweep; at most 10⁶",
                sweep.length()
            ),
        });
    }
    Ok(b as usize)
}

/// Indices of at most `m` particles by systematic sampling on the weights, with equal
/// weights (deterministic: the comb starts half a tooth in).
pub(crate) fn subsample(weights: &[Real], m: usize) -> Vec<usize> {
    let total: Real = weights.iter().sum();
    let step = total / m as Real;
    let mut out = Vec::with_capacity(m);
    let mut acc = 0.0;
    let mut next = 0.5 * step;
    for (i, &w) in weights.iter().enumerate() {
        acc += w;
        while next < acc && out.len() < m {
            out.push(i);
            next += step;
        }
    }
    out
}

/// The expected information gain of `sweep` for S2's particle belief (Eq. 2).
///
/// Errors: a sweep whose radius differs from the belief's tip, or a bad `config`.
pub fn expected_information_gain(
    belief: &ParticleBelief,
    sweep: &Sweep,
    config: &GainConfig,
) -> Result<GainReport> {
    Ok(expected_information_gains(belief, std::slice::from_ref(sweep), config)?[0])
}

/// The expected information gain of each of `sweeps` for S2's particle belief (Eq. 2), in
/// one pass over the particles (each particle is loaded once for all sweeps).
///
/// Errors: a sweep whose radius differs from the belief's tip, or a bad `config`.
pub fn expected_information_gains(
    belief: &ParticleBelief,
    sweeps: &[Sweep],
    config: &GainConfig,
) -> Result<Vec<GainReport>> {
    config.validate()?;
    for sweep in sweeps {
        if (sweep.radius() - belief.radius()).abs() > 1e-12 {
            return Err(DdafsError::RadiusMismatch {
                sweep: sweep.radius(),
                belief: belief.radius(),
            });
        }
    }
    let bins: Vec<usize> = sweeps
        .iter()
        .map(|s| bins_for(s, config.resolution))
        .collect::<Result<_>>()?;
    let prepared: Vec<PreparedSweep> = sweeps
        .iter()
        .map(|s| PreparedSweep::for_shape(s, belief.shape()))
        .collect();
    let shape = belief.shape();
    let faces = shape.faces();
    let reach = shape.bounding_radius() + belief.radius();
    let reach2 = reach * reach;
    let (xs, ys, cs, ss) = (&belief.x, &belief.y, &belief.cos, &belief.sin);
    let weights = belief.weights();
    let method = config.method;
    let res = config.resolution;
    let k = sweeps.len();
    // Per sweep: start, end, and whether a particle's centre can be within reach.
    let ends: Vec<(Real, Real, Real, Real)> = sweeps
        .iter()
        .map(|s| (s.start().x, s.start().y, s.end().x, s.end().y))
        .collect();
    let one = |i: usize, w: Real, hs: &mut [Histogram]| {
        let (x, y) = (xs[i], ys[i]);
        for j in 0..k {
            let h = &mut hs[j];
            let (ax, ay, bx, by) = ends[j];
            if point_segment_distance_sq(x, y, ax, ay, bx, by) > reach2 {
                h.free += w;
                continue;
            }
            h.in_reach += 1;
            let q = (x, y, cs[i], ss[i]);
            let impact = match method {
                ImpactMethod::Analytic => prepared[j].impact_analytic(faces, q),
                ImpactMethod::Parry => prepared[j].impact_parry(shape, q),
            };
            h.record(w, impact, res);
        }
    };
    let new_set = || -> Vec<Histogram> { bins.iter().map(|&b| Histogram::new(b)).collect() };
    let (hists, total, n) = match config.max_hypotheses {
        Some(m) if m < weights.len() => {
            let idx = subsample(&weights, m);
            let w = 1.0 / idx.len() as Real;
            let h = accumulate(idx.len(), &new_set, |t, h| one(idx[t], w, h));
            (h, 1.0, idx.len())
        }
        _ => {
            let h = accumulate(weights.len(), &new_set, |i, h| one(i, weights[i], h));
            (h, weights.iter().sum::<Real>(), weights.len())
        }
    };
    Ok(hists
        .iter()
        .map(|hist| {
            let (gain, p_contact, p_free, p_blocked) = gain_from(hist, total, res, config.noise);
            GainReport {
                gain,
                p_contact,
                p_blocked,
                p_free,
                in_reach: hist.in_reach,
                hypotheses: n,
            }
        })
        .collect())
}

/// The expected information gain of `sweep` for S1's grid belief, with S1's model: the
/// object as its bounding circle of radius ρ at each node.
///
/// Errors: a sweep whose radius differs from the grid's tip, or a bad `config`.
pub fn expected_information_gain_grid(
    grid: &GridBelief,
    sweep: &Sweep,
    config: &GainConfig,
) -> Result<GainReport> {
    config.validate()?;
    if (sweep.radius() - grid.radius()).abs() > 1e-12 {
        return Err(DdafsError::RadiusMismatch {
            sweep: sweep.radius(),
            belief: grid.radius(),
        });
    }
    let bins = bins_for(sweep, config.resolution)?;
    let p = grid.probabilities();
    let centres = grid.centers();
    let rr = grid.rho() + sweep.radius();
    let s0 = sweep.start();
    let e = sweep.end();
    let u = sweep.direction();
    let len = sweep.length();
    let res = config.resolution;
    let new_set = || vec![Histogram::new(bins)];
    let hists = accumulate(p.len(), &new_set, |i, hs| {
        let h = &mut hs[0];
        let w = p[i];
        if w <= 0.0 {
            return;
        }
        let c = centres[i];
        if point_segment_distance(c.x, c.y, s0.x, s0.y, e.x, e.y) > rr {
            h.free += w;
            return;
        }
        h.in_reach += 1;
        let d = s0 - c;
        let cc = d.norm_squared() - rr * rr;
        if cc <= 0.0 {
            h.blocked += w;
            return;
        }
        let bq = d.dot(&u);
        let disc = bq * bq - cc;
        let t = -bq - disc.max(0.0).sqrt();
        if bq < 0.0 && disc >= 0.0 && t <= len {
            h.record(w, Impact::Contact(t.max(0.0)), res);
        } else {
            h.free += w;
        }
    });
    let hist = &hists[0];
    let total: Real = p.iter().sum();
    let (gain, p_contact, p_free, p_blocked) = gain_from(hist, total, res, config.noise);
    Ok(GainReport {
        gain,
        p_contact,
        p_blocked,
        p_free,
        in_reach: hist.in_reach,
        hypotheses: p.len(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{Bounds, ConvexPolygon};
    use crate::math::{Point2, Pose2};
    use crate::models::ContactModel;

    fn belief(poses: &[Pose2]) -> ParticleBelief {
        let shape = ConvexPolygon::rectangle(0.2, 0.1).unwrap();
        ParticleBelief::new(&shape, poses, 0.01, None, ContactModel::PAPER).unwrap()
    }

    #[test]
    fn far_sweep_gains_nothing_and_a_half_split_gains_ln2() {
        let cfg = GainConfig::new(0.005).unwrap();
        let poses: Vec<Pose2> = (0..100)
            .map(|i| Pose2::new(0.5 + 0.001 * (i % 10) as Real, 0.5, 0.0).unwrap())
            .collect();
        let b = belief(&poses);
        let far = Sweep::new(Point2::new(2.0, 2.0), Point2::new(3.0, 2.0), 0.01).unwrap();
        let g = expected_information_gain(&b, &far, &cfg).unwrap();
        assert_eq!(g.gain, 0.0);
        assert_eq!(g.p_free, 1.0);
        assert_eq!(g.in_reach, 0);
        // Half the particles at x = 0.5, half at x = 0.8; a sweep along y at x = 0.5 hits
        // the first half at one place and misses the rest.
        let mut poses = vec![Pose2::new(0.5, 0.5, 0.0).unwrap(); 50];
        poses.extend(vec![Pose2::new(0.8, 0.5, 0.0).unwrap(); 50]);
        let b = belief(&poses);
        let s = Sweep::new(Point2::new(0.5, 0.2), Point2::new(0.5, 0.5), 0.01).unwrap();
        let g = expected_information_gain(&b, &s, &cfg).unwrap();
        assert!((g.gain - std::f64::consts::LN_2).abs() < 1e-9, "{}", g.gain);
        assert!((g.p_contact - 0.5).abs() < 1e-12);
        // The same split by contact position: two places 10 σ apart along the sweep.
        let mut poses = vec![Pose2::new(0.5, 0.5, 0.0).unwrap(); 50];
        poses.extend(vec![Pose2::new(0.5, 0.55, 0.0).unwrap(); 50]);
        let b = belief(&poses);
        let g = expected_information_gain(&b, &s, &cfg).unwrap();
        assert!((g.gain - std::f64::consts::LN_2).abs() < 1e-6, "{}", g.gain);
        // Two places closer than the noise are hard to tell apart: less than ln 2.
        let mut poses = vec![Pose2::new(0.5, 0.5, 0.0).unwrap(); 50];
        poses.extend(vec![Pose2::new(0.5, 0.508, 0.0).unwrap(); 50]);
        let g = expected_information_gain(&belief(&poses), &s, &cfg).unwrap();
        assert!(g.gain > 0.01 && g.gain < 0.5, "{}", g.gain);
    }

    #[test]
    fn blocked_outcomes_count_and_sampling_is_deterministic() {
        let cfg = GainConfig::new(0.005).unwrap();
        let mut poses = vec![Pose2::new(0.5, 0.5, 0.0).unwrap(); 30];
        poses.extend(vec![Pose2::new(0.5, 0.25, 0.0).unwrap(); 70]);
        let b = belief(&poses);
        let s = Sweep::new(Point2::new(0.5, 0.2), Point2::new(0.5, 0.6), 0.01).unwrap();
        let g = expected_information_gain(&b, &s, &cfg).unwrap();
        assert!((g.p_blocked - 0.7).abs() < 1e-12);
        let expect = -(0.3f64 * 0.3f64.ln() + 0.7 * 0.7f64.ln());
        assert!((g.gain - expect).abs() < 1e-9);
        let sub = GainConfig {
            max_hypotheses: Some(10),
            ..cfg
        };
        let g2 = expected_information_gain(&b, &s, &sub).unwrap();
        assert_eq!(g2.hypotheses, 10);
        assert!((g2.p_blocked - 0.7).abs() < 1e-12);
        assert!(matches!(
            GainConfig {
                resolution: 0.0,
                ..cfg
            }
            .validate(),
            Err(crate::DdafsError::NonPositive {
                name: "resolution",
                ..
            })
        ));
        let wrong = Sweep::new(Point2::new(0.5, 0.2), Point2::new(0.5, 0.6), 0.02).unwrap();
        assert!(matches!(
            expected_information_gain(&b, &wrong, &cfg),
            Err(crate::DdafsError::RadiusMismatch { .. })
        ));
    }

    #[test]
    fn thread_count_does_not_change_the_gain() {
        let poses: Vec<Pose2> = (0..20000)
            .map(|i| {
                let f = i as Real / 20000.0;
                Pose2::new(0.4 + 0.2 * f, 0.5 + 0.05 * (f * 37.0).sin(), 3.0 * f).unwrap()
            })
            .collect();
        let b = belief(&poses);
        let s = Sweep::new(Point2::new(0.2, 0.3), Point2::new(0.8, 0.7), 0.01).unwrap();
        let cfg = GainConfig::new(0.005).unwrap();
        let one = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap()
            .install(|| expected_information_gain(&b, &s, &cfg).unwrap());
        let two = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap()
            .install(|| expected_information_gain(&b, &s, &cfg).unwrap());
        assert_eq!(one, two);
        assert!(one.gain > 0.5);
    }

    #[test]
    fn grid_gain_uses_the_bounding_circle() {
        let shape = ConvexPolygon::rectangle(0.2, 0.1).unwrap();
        let t = Bounds::new(0.0, 0.0, 1.0, 1.0).unwrap();
        let g = GridBelief::new(t, 0.05, &shape, 0.01).unwrap();
        let cfg = GainConfig::new(0.005).unwrap();
        let outside = Sweep::new(Point2::new(-0.5, -0.5), Point2::new(-0.5, 1.5), 0.01).unwrap();
        assert_eq!(
            expected_information_gain_grid(&g, &outside, &cfg)
                .unwrap()
                .gain,
            0.0
        );
        let across = Sweep::new(Point2::new(0.5, -0.2), Point2::new(0.5, 1.2), 0.01).unwrap();
        let r = expected_information_gain_grid(&g, &across, &cfg).unwrap();
        assert!(
            r.gain > 0.3 && r.p_contact > 0.2 && r.p_contact < 0.6,
            "{r:?}"
        );
    }
}
