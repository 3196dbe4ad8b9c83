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
//! in chunk order, so the result does not depend on the thread count. With the analytic
//! time of impact, each chunk runs in blocks of 64 particles, sweep by sweep, through a
//! vectorised kernel; every histogram receives the same additions in the same order as a
//! particle-by-particle pass, so the gains are bit-identical to it (tested).

use rayon::prelude::*;

use crate::belief::weights::CHUNK;
use crate::belief::{GridBelief, ParticleBelief};
use crate::error::{check_positive, DdafsError, Result};
use crate::geometry::Sweep;
use crate::math::{point_segment_distance, point_segment_distance_sq, Real};
use crate::planning::impact::{
    FaceConsts, Impact, ImpactMethod, KernelScratch, PreparedSweep, CODE_FREE, LANES,
};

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

/// Spare slots of a [`Histogram`] (a power of two): additions of zero land there.
const SPARE: usize = 8;

/// The weighted histogram of predicted outcomes: contact bins, then free, then blocked, in
/// one array (so that recording an outcome is one indexed add), then [`SPARE`] slots that
/// only ever hold zero.
pub(crate) struct Histogram {
    slots: Vec<Real>,
    pub(crate) in_reach: usize,
}

impl Histogram {
    pub(crate) fn new(n: usize) -> Self {
        Self {
            slots: vec![0.0; n.max(1) + 2 + SPARE],
            in_reach: 0,
        }
    }

    /// Number of contact bins.
    fn bins(&self) -> usize {
        self.slots.len() - 2 - SPARE
    }

    fn free(&self) -> Real {
        self.slots[self.bins()]
    }

    fn blocked(&self) -> Real {
        self.slots[self.bins() + 1]
    }

    fn add_free(&mut self, w: Real) {
        let j = self.bins();
        self.slots[j] += w;
    }

    fn add(&mut self, other: &Histogram) {
        self.slots
            .iter_mut()
            .zip(&other.slots)
            .for_each(|(a, b)| *a += b);
        self.in_reach += other.in_reach;
    }

    pub(crate) fn record(&mut self, w: Real, impact: Impact, resolution: Real) {
        let n = self.bins();
        let j = match impact {
            Impact::Free => n,
            Impact::Blocked => n + 1,
            Impact::Contact(t) => ((t / resolution) as usize).min(n - 1),
        };
        self.slots[j] += w;
    }

    /// Records the outcome codes of [`PreparedSweep::impact_codes`] of a block of
    /// hypotheses (free where not `near`), with the same additions in the same order as
    /// [`record`](Self::record) of each: the free and blocked sums are kept in registers
    /// (adding an exact zero where the outcome is another), and a contact adds to its bin
    /// while another outcome adds zero to a spare slot, so that the loop does not branch
    /// on the outcome nor wait on a store to the same slot.
    fn record_codes(&mut self, near: &[bool], codes: &[Real], weights: &[Real], resolution: Real) {
        let n = self.bins();
        let mut free = self.slots[n];
        let mut blocked = self.slots[n + 1];
        let mut in_reach = 0;
        for (t, ((&nr, &code), &w)) in near.iter().zip(codes).zip(weights).enumerate() {
            let is_free = !nr | (code == CODE_FREE);
            let is_blocked = nr & (code < 0.0);
            let contact = !(is_free | is_blocked);
            free += if is_free { w } else { 0.0 };
            blocked += if is_blocked { w } else { 0.0 };
            in_reach += usize::from(nr);
            let bin = ((code / resolution) as usize).min(n - 1);
            let j = if contact {
                bin
            } else {
                n + 2 + (t & (SPARE - 1))
            };
            self.slots[j] += if contact { w } else { 0.0 };
        }
        self.slots[n] = free;
        self.slots[n + 1] = blocked;
        self.in_reach += in_reach;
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
    let n = hist.bins();
    let mut h = entropy_term(hist.free() / total) + entropy_term(hist.blocked() / total);
    let mut p_contact = 0.0;
    // Convolve only where the histogram has mass: most bins are empty.
    let mut observed = vec![0.0; n + 2 * k];
    for (j, &w) in hist.slots[..n].iter().enumerate() {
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
    (gain, p_contact, hist.free() / total, hist.blocked() / total)
}

/// Runs `eval(lo, hi, hists)` for every fixed chunk `lo..hi` of `n` hypotheses, in
/// parallel for many, and sums the chunk histograms in order (so the sum does not depend
/// on the thread count).
fn accumulate_chunks<N, F>(n: usize, new_set: &N, eval: F) -> Vec<Histogram>
where
    N: Fn() -> Vec<Histogram> + Sync,
    F: Fn(usize, usize, &mut [Histogram]) + Sync,
{
    let chunk = |c: usize| {
        let mut h = new_set();
        eval(c * CHUNK, ((c + 1) * CHUNK).min(n), &mut h);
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

/// Runs `eval(i, hists)` for every hypothesis in fixed chunks (see [`accumulate_chunks`]).
fn accumulate<N, F>(n: usize, new_set: &N, eval: F) -> Vec<Histogram>
where
    N: Fn() -> Vec<Histogram> + Sync,
    F: Fn(usize, &mut [Histogram]) + Sync,
{
    accumulate_chunks(n, new_set, |lo, hi, h| (lo..hi).for_each(|i| eval(i, h)))
}

/// Hypotheses per block of the batched pass: the outcome codes of one sweep over a block
/// stay on the stack, and a block that no particle of reaches costs only distance tests.
const BLOCK: usize = LANES;

/// The sweeps of one batched pass, with the constants every block needs.
struct Batch<'a> {
    faces: Vec<FaceConsts>,
    prepared: &'a [PreparedSweep],
    /// Per sweep: start and end, for the reach test.
    ends: &'a [(Real, Real, Real, Real)],
    reach2: Real,
    resolution: Real,
}

impl Batch<'_> {
    /// Records the outcome of every sweep for the poses `lo..hi` of the structure of
    /// arrays `soa` (x, y, cos, sin), hypothesis `i` weighing `weights[i]`. Per sweep, the
    /// histogram receives the same additions in the same (index) order as the
    /// per-hypothesis pass, so the sums are bit-identical to it.
    fn run(
        &self,
        soa: (&[Real], &[Real], &[Real], &[Real]),
        weights: &[Real],
        lo: usize,
        hi: usize,
        hs: &mut [Histogram],
    ) {
        let mut near = [false; BLOCK];
        let mut codes = [CODE_FREE; BLOCK];
        let mut scratch = KernelScratch::new();
        let mut b = lo;
        while b < hi {
            let e = (b + BLOCK).min(hi);
            let m = e - b;
            let blk = (&soa.0[b..e], &soa.1[b..e], &soa.2[b..e], &soa.3[b..e]);
            let wb = &weights[b..e];
            for ((h, p), &(ax, ay, bx, by)) in hs.iter_mut().zip(self.prepared).zip(self.ends) {
                let mut any = false;
                for ((nr, &x), &y) in near[..m].iter_mut().zip(blk.0).zip(blk.1) {
                    *nr = point_segment_distance_sq(x, y, ax, ay, bx, by) <= self.reach2;
                    any |= *nr;
                }
                if any {
                    p.impact_codes(&self.faces, blk, &mut codes[..m], &mut scratch);
                }
                h.record_codes(&near[..m], &codes[..m], wb, self.resolution);
            }
            b = e;
        }
    }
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
                h.add_free(w);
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
    // The analytic time of impact runs in the batched (vectorised) kernel, bit-identical
    // to the per-hypothesis pass `one`; parry's stays per hypothesis.
    let batch = Batch {
        faces: FaceConsts::table(faces),
        prepared: &prepared,
        ends: &ends,
        reach2,
        resolution: res,
    };
    let batched_pass =
        |soa: (&[Real], &[Real], &[Real], &[Real]), weights: &[Real]| -> Option<Vec<Histogram>> {
            (method == ImpactMethod::Analytic).then(|| {
                accumulate_chunks(weights.len(), &new_set, |lo, hi, h| {
                    batch.run(soa, weights, lo, hi, h)
                })
            })
        };
    let (hists, total, n) = match config.max_hypotheses {
        Some(m) if m < weights.len() => {
            let idx = subsample(&weights, m);
            let w = 1.0 / idx.len() as Real;
            let gather = |v: &[Real]| -> Vec<Real> { idx.iter().map(|&i| v[i]).collect() };
            let (gx, gy, gc, gs) = (gather(xs), gather(ys), gather(cs), gather(ss));
            let h = batched_pass((&gx, &gy, &gc, &gs), &vec![w; idx.len()])
                .unwrap_or_else(|| accumulate(idx.len(), &new_set, |t, h| one(idx[t], w, h)));
            (h, 1.0, idx.len())
        }
        _ => {
            // The weights' (sequential) sum runs beside the pass.
            let (h, total) = rayon::join(
                || {
                    batched_pass((xs, ys, cs, ss), &weights).unwrap_or_else(|| {
                        accumulate(weights.len(), &new_set, |i, h| one(i, weights[i], h))
                    })
                },
                || weights.iter().sum::<Real>(),
            );
            (h, total, weights.len())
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
            h.add_free(w);
            return;
        }
        h.in_reach += 1;
        let d = s0 - c;
        let cc = d.norm_squared() - rr * rr;
        if cc <= 0.0 {
            h.record(w, Impact::Blocked, res);
            return;
        }
        let bq = d.dot(&u);
        let disc = bq * bq - cc;
        let t = -bq - disc.max(0.0).sqrt();
        if bq < 0.0 && disc >= 0.0 && t <= len {
            h.record(w, Impact::Contact(t.max(0.0)), res);
        } else {
            h.add_free(w);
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

    /// The gains by the straightforward per-hypothesis pass: every particle's time of
    /// impact by `impact_analytic`, recorded in index order within the fixed chunks.
    fn reference_gains(
        b: &ParticleBelief,
        sweeps: &[Sweep],
        cfg: &GainConfig,
    ) -> Vec<(Real, Real, Real, Real, usize)> {
        let w = b.weights();
        let (idx, w, total): (Vec<usize>, Vec<Real>, Real) = match cfg.max_hypotheses {
            Some(m) if m < w.len() => {
                let idx = subsample(&w, m);
                let n = idx.len();
                (idx, vec![1.0 / n as Real; n], 1.0)
            }
            _ => ((0..w.len()).collect(), w.clone(), w.iter().sum()),
        };
        let reach = b.shape().bounding_radius() + b.radius();
        sweeps
            .iter()
            .map(|s| {
                let p = PreparedSweep::for_shape(s, b.shape());
                let bins = bins_for(s, cfg.resolution).unwrap();
                let new_set = || vec![Histogram::new(bins)];
                let h = accumulate(idx.len(), &new_set, |t, h| {
                    let i = idx[t];
                    let d2 = point_segment_distance_sq(
                        b.x[i],
                        b.y[i],
                        s.start().x,
                        s.start().y,
                        s.end().x,
                        s.end().y,
                    );
                    if d2 > reach * reach {
                        h[0].record(w[t], Impact::Free, cfg.resolution);
                        return;
                    }
                    h[0].in_reach += 1;
                    let q = (b.x[i], b.y[i], b.cos[i], b.sin[i]);
                    let imp = p.impact_analytic(b.shape().faces(), q);
                    h[0].record(w[t], imp, cfg.resolution);
                });
                let (g, pc, pf, pb) = gain_from(&h[0], total, cfg.resolution, cfg.noise);
                (g, pc, pf, pb, h[0].in_reach)
            })
            .collect()
    }

    #[test]
    fn batched_gains_are_bit_identical_to_the_reference() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(21);
        let shapes = [
            ConvexPolygon::rectangle(0.25, 0.15).unwrap(),
            ConvexPolygon::new(vec![
                Point2::new(0.1, 0.0),
                Point2::new(0.03, 0.09),
                Point2::new(-0.08, 0.05),
                Point2::new(-0.07, -0.06),
                Point2::new(0.04, -0.08),
            ])
            .unwrap(),
        ];
        for (si, shape) in shapes.iter().enumerate() {
            // More than two chunks and a partial block; unequal weights.
            let n = 2 * CHUNK + 2 * 64 + 37;
            let poses: Vec<Pose2> = (0..n)
                .map(|_| {
                    Pose2::new(
                        0.5 + rng.random_range(-0.15..0.15),
                        0.5 + rng.random_range(-0.15..0.15),
                        rng.random_range(0.0..std::f64::consts::TAU),
                    )
                    .unwrap()
                })
                .collect();
            let weights: Vec<Real> = (0..n).map(|_| rng.random_range(0.01..1.0)).collect();
            let b = ParticleBelief::new(shape, &poses, 0.0125, Some(&weights), ContactModel::PAPER)
                .unwrap();
            let mut sweeps = vec![
                // Far from every particle.
                Sweep::new(Point2::new(3.0, 3.0), Point2::new(3.5, 3.0), 0.0125).unwrap(),
                // A disc at the centre (blocked for most).
                Sweep::disc(Point2::new(0.5, 0.5), 0.0125).unwrap(),
            ];
            for _ in 0..6 {
                let a = Point2::new(rng.random_range(0.1..0.9), rng.random_range(0.1..0.9));
                let e = Point2::new(rng.random_range(0.1..0.9), rng.random_range(0.1..0.9));
                sweeps.push(Sweep::new(a, e, 0.0125).unwrap());
            }
            for cfg in [
                GainConfig::new(0.005).unwrap(),
                GainConfig {
                    resolution: 0.003,
                    noise: 0.007,
                    ..GainConfig::new(0.005).unwrap()
                },
                GainConfig {
                    max_hypotheses: Some(1000),
                    ..GainConfig::new(0.005).unwrap()
                },
            ] {
                let got = expected_information_gains(&b, &sweeps, &cfg).unwrap();
                let want = reference_gains(&b, &sweeps, &cfg);
                for (g, w) in got.iter().zip(&want) {
                    let g = (g.gain, g.p_contact, g.p_free, g.p_blocked, g.in_reach);
                    assert_eq!(g, *w, "shape {si}, {cfg:?}");
                }
                assert!(got.iter().any(|g| g.gain > 0.3), "{got:?}");
            }
        }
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
