//! Drawing S2's particles where the first contact says the object is.
//!
//! The paper draws S2's particles from S1's grid with uniform yaw (V-D.1), then applies the
//! measurements. After one contact the posterior lives near a thin set: poses for which
//! some face passes within σ_P of the contact point with its normal within σ_n of the
//! measured one. Few of the paper's particles land there, and the filter is left with a
//! handful of distinct poses. [`ParticleBelief::from_grid_and_contact`] instead samples that
//! set directly and corrects by importance weights, so that every particle is spent where
//! the contact allows the object to be.

use std::f64::consts::TAU;

use rand::Rng;
use rand_distr::{Distribution, Normal};
use rayon::prelude::*;

use crate::belief::grid::GridBelief;
use crate::belief::particles::ParticleBelief;
use crate::belief::weights::CHUNK;
use crate::error::{DdafsError, Result};
use crate::math::{wrap_angle, Point2, Pose2, Real};
use crate::models::contact::ContactModel;
use crate::models::Contact;

/// How a grid enters the weights of particles drawn from a contact.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GridPrior {
    /// The grid posterior's density (S1's bounding-circle evidence).
    Posterior,
    /// Only the grid's support: uniform where it has not ruled the object out.
    ///
    /// The support is judged at the nodes: a coarse grid (the paper's spacing is nearly
    /// the short side) can rule out a node whose cell still holds the true centre.
    Support,
    /// Only the grid's region (the initial uncertainty): the node values are ignored. Exact
    /// when every sweep the grid saw near the contact is then applied with the polygon
    /// model, since a sweep far from the contact says nothing about poses that explain it.
    Region,
}

impl ParticleBelief {
    /// `n` particles from the posterior after S1's grid and one contact (point and, if
    /// given, normal), by importance sampling.
    ///
    /// Proposal: a point on the perimeter uniformly (face f, offset t), a signed offset
    /// δ ~ N(0, σ_P²) of the contact along that face's normal, and yaw ~ N(φ − β_f, σ_n²)
    /// where φ is the measured normal's angle and β_f the face normal's (uniform yaw
    /// without a normal); the centre follows rigidly. Weight: grid prior density at the
    /// centre × Eq. 15 / proposal density, the proposal density summed over every face
    /// that could have generated the pose. Draws whose centre the grid rules out are drawn
    /// again (at most 64 n draws in all). The result has these weights; resample it to
    /// equalise them. The sweep that ended in the contact must still be applied as a
    /// no-contact update over its travelled part.
    ///
    /// With friction in the model ([`ContactModel::with_friction`]), the measured normal may
    /// be tilted from the face's by up to atan μ_max: half the yaw draws are then uniform
    /// within ±atan μ_max of φ − β_f instead of Gaussian. With the spurious mixture
    /// ([`ContactModel::with_spurious`], ε > 0), a fraction ε of the draws is uniform over
    /// the grid's bounds and yaw (the spurious hypothesis's prior), a defensive mixture,
    /// so that a spurious first contact still leaves particles where the object may be.
    ///
    /// Errors: `n == 0`; fewer than `n` draws inside the grid's support after 64 n draws
    /// (the contact is inconsistent with the grid).
    pub fn from_grid_and_contact<R: Rng + ?Sized>(
        grid: &GridBelief,
        contact: &Contact,
        n: usize,
        model: ContactModel,
        rng: &mut R,
    ) -> Result<Self> {
        Self::from_grid_and_contact_with(grid, contact, n, model, GridPrior::Posterior, rng)
    }

    /// As [`from_grid_and_contact`](Self::from_grid_and_contact), choosing how the grid
    /// enters the weights: its posterior values, or only its support (nodes it has not
    /// ruled out). With [`GridPrior::Support`], the bounding circle's crude likelihoods are
    /// left out; apply S1's sweeps near the contact as updates afterwards to weigh them with
    /// the exact polygon model instead.
    pub fn from_grid_and_contact_with<R: Rng + ?Sized>(
        grid: &GridBelief,
        contact: &Contact,
        n: usize,
        model: ContactModel,
        prior_use: GridPrior,
        rng: &mut R,
    ) -> Result<Self> {
        Self::draw_on_contact(grid, contact, n, model, prior_use, true, rng)
    }

    /// The proposal of [`from_grid_and_contact_with`](Self::from_grid_and_contact_with);
    /// without `weigh_contact`, the weights leave out the contact's likelihood, for a
    /// caller that then applies the contact as an update (which also records it in the
    /// history that resample-move targets).
    pub(crate) fn draw_on_contact<R: Rng + ?Sized>(
        grid: &GridBelief,
        contact: &Contact,
        n: usize,
        model: ContactModel,
        prior_use: GridPrior,
        weigh_contact: bool,
        rng: &mut R,
    ) -> Result<Self> {
        if n == 0 {
            return Err(DdafsError::NoParticles);
        }
        let shape = grid.shape();
        let faces = shape.faces();
        let perimeter: Real = faces.iter().map(|f| f.length).sum();
        let prior = grid.probabilities();
        let (dx, dy) = grid.cell_size();
        let cell_area = dx * dy;
        let sp = model.sigma_p();
        let sn = model.sigma_n();
        let normal_angle = contact.normal().map(|v| v.y.atan2(v.x));
        let nd = Normal::new(0.0, sp).expect("sigma_p is positive");
        let na = Normal::new(0.0, sn).expect("sigma_n is positive");
        let pc = contact.point();
        let ln_norm_p = -0.5 * (TAU).ln() - sp.ln();
        let ln_norm_n = -0.5 * (TAU).ln() - sn.ln();
        let nv = faces.len();
        // With vertex-aware normals, half the draws explain the contact by a vertex.
        let vertex_mix = if model.vertex_normals() && normal_angle.is_some() {
            0.5
        } else {
            0.0
        };
        // Friction widens the yaw proposal: half Gaussian, half uniform over ±atan μ_max.
        let fr_hi = model
            .friction()
            .filter(|f| f.mu_max > 0.0 && normal_angle.is_some())
            .map(|f| f.mu_max.atan());
        let ln_q_normal = |dn: Real| -> Real {
            let g = ln_norm_n - 0.5 * (dn / sn).powi(2);
            match fr_hi {
                None => g,
                Some(h) => {
                    let u = if dn.abs() <= h { 0.5 / (2.0 * h) } else { 0.0 };
                    (0.5 * g.exp() + u).ln()
                }
            }
        };
        // The defensive uniform component for the spurious hypothesis.
        let bounds = grid.bounds();
        let uniform_mix = model.spurious().map_or(0.0, |sp| sp.epsilon);
        let ln_q_uniform = -(bounds.width() * bounds.height() * TAU).ln();
        // Draws whose centre falls where the grid rules the object out are rejected and
        // drawn again (the proposal restricted to the prior's support); bounded, so that a
        // contact the grid cannot explain ends in an error rather than a long loop.
        let max_draws = 64 * n;
        // A candidate: its centre, its yaw, and the yaw's sine and cosine where its draw
        // computed them. Every random number is drawn by `candidate`, in order.
        type Candidate = (Real, Real, Real, Option<(Real, Real)>);
        let candidate = |rng: &mut R| -> Candidate {
            // A vertex (when vertex normals are on and a normal was measured), or a face
            // and an offset along it, uniform on the perimeter.
            let use_uniform = uniform_mix > 0.0 && rng.random::<Real>() < uniform_mix;
            let use_vertex = !use_uniform && vertex_mix > 0.0 && rng.random::<Real>() < vertex_mix;
            let (cx, cy, yaw, sc) = if use_uniform {
                (
                    bounds.x_min() + rng.random::<Real>() * bounds.width(),
                    bounds.y_min() + rng.random::<Real>() * bounds.height(),
                    rng.random::<Real>() * TAU,
                    None,
                )
            } else if use_vertex {
                let i = ((rng.random::<Real>() * nv as Real) as usize).min(nv - 1);
                let prev = faces[(i + nv - 1) % nv];
                let v = faces[i].a;
                let phi = normal_angle.expect("vertex draws need a normal");
                // The measured normal lies in the vertex's cone of normals.
                let yaw = phi - prev.normal_angle - rng.random::<Real>() * prev.exterior;
                let (s, c) = yaw.sin_cos();
                let px = pc.x + nd.sample(rng);
                let py = pc.y + nd.sample(rng);
                (
                    px - (c * v.x - s * v.y),
                    py - (s * v.x + c * v.y),
                    yaw,
                    Some((s, c)),
                )
            } else {
                let mut u = rng.random::<Real>() * perimeter;
                let mut k = 0;
                while k + 1 < faces.len() && u > faces[k].length {
                    u -= faces[k].length;
                    k += 1;
                }
                let f = faces[k];
                let t = u.min(f.length);
                let q = f.a + f.direction * t;
                let yaw = match (normal_angle, fr_hi) {
                    (Some(phi), Some(h)) if rng.random::<Real>() < 0.5 => {
                        phi - f.normal_angle + h * (2.0 * rng.random::<Real>() - 1.0)
                    }
                    (Some(phi), _) => phi - f.normal_angle + na.sample(rng),
                    (None, _) => rng.random::<Real>() * TAU,
                };
                let delta = nd.sample(rng);
                let (s, c) = yaw.sin_cos();
                let nw = (
                    c * f.normal.x - s * f.normal.y,
                    s * f.normal.x + c * f.normal.y,
                );
                let px = pc.x + delta * nw.0;
                let py = pc.y + delta * nw.1;
                (
                    px - (c * q.x - s * q.y),
                    py - (s * q.x + c * q.y),
                    yaw,
                    Some((s, c)),
                )
            };
            (cx, cy, yaw, sc)
        };
        // The contact prepared once (as `ContactModel::log_likelihood` prepares it per call).
        let prepared = model.prepare(contact);
        // A candidate's log weight (−∞ rejects it): no random number.
        let weigh = |(cx, cy, yaw, sc): Candidate| -> (Pose2, Real) {
            let (s, c) = sc.unwrap_or_else(|| yaw.sin_cos());
            let pose = Pose2 {
                x: cx,
                y: cy,
                yaw: crate::math::wrap_positive(yaw, TAU),
            };
            let lp = match grid.cell_index(&Point2::new(cx, cy)) {
                Some(_) if prior_use == GridPrior::Region => 0.0,
                Some(i) if prior[i] > 0.0 => match prior_use {
                    GridPrior::Posterior => (prior[i] / cell_area).ln(),
                    GridPrior::Support | GridPrior::Region => 0.0,
                },
                _ => Real::NEG_INFINITY,
            };
            let lw = if lp.is_finite() {
                // Proposal density: every face that could have produced this pose.
                let lx = c * (pc.x - cx) + s * (pc.y - cy);
                let ly = -s * (pc.x - cx) + c * (pc.y - cy);
                let mut g = 0.0;
                for h in faces {
                    let th = (lx - h.a.x) * h.direction.x + (ly - h.a.y) * h.direction.y;
                    if th < 0.0 || th > h.length {
                        continue;
                    }
                    let dh = (lx - h.a.x) * h.normal.x + (ly - h.a.y) * h.normal.y;
                    let mut e = ln_norm_p - 0.5 * (dh / sp).powi(2);
                    e += match normal_angle {
                        Some(phi) => ln_q_normal(wrap_angle(phi - yaw - h.normal_angle)),
                        None => -TAU.ln(),
                    };
                    g += e.exp();
                }
                let mut g = (1.0 - vertex_mix) * g / perimeter;
                if vertex_mix > 0.0 {
                    // Vertex components: the point offset (2-D Gaussian) and a yaw uniform
                    // over the vertex's cone.
                    let phi = normal_angle.expect("vertex draws need a normal");
                    let mut gv = 0.0;
                    for i in 0..nv {
                        let prev = faces[(i + nv - 1) % nv];
                        let v = faces[i].a;
                        let mut d = phi - yaw - prev.normal_angle;
                        d = crate::math::wrap_positive(d, TAU);
                        if d > prev.exterior {
                            continue;
                        }
                        let ex = lx - v.x;
                        let ey = ly - v.y;
                        let r2 = ex * ex + ey * ey;
                        gv += (-0.5 * r2 / (sp * sp)).exp() / (TAU * sp * sp) / prev.exterior;
                    }
                    g += vertex_mix * gv / nv as Real;
                }
                let ll = if weigh_contact {
                    // `model.log_likelihood(shape, &pose, contact)`, bit for bit.
                    let (ws, wc) = pose.yaw.sin_cos();
                    ContactModel::log_likelihood_prepared(
                        shape, &prepared, pose.x, pose.y, pose.yaw, wc, ws,
                    )
                } else {
                    0.0
                };
                let lg = if uniform_mix > 0.0 {
                    ((1.0 - uniform_mix) * g + uniform_mix * ln_q_uniform.exp()).ln()
                } else {
                    g.ln()
                };
                if lg.is_finite() {
                    lp + ll - lg
                } else {
                    Real::NEG_INFINITY
                }
            } else {
                Real::NEG_INFINITY
            };
            (pose, lw)
        };
        let (poses, log_w, _) = draw_rounds(n, max_draws, || candidate(rng), weigh);
        let m = log_w.iter().copied().fold(Real::NEG_INFINITY, Real::max);
        if poses.len() < n || !m.is_finite() {
            return Err(DdafsError::WeightsVanished {
                operation: "drawing particles from a grid and a contact",
            });
        }
        let weights: Vec<Real> = log_w.iter().map(|l| (l - m).exp()).collect();
        Self::new(shape, &poses, grid.radius(), Some(&weights), model)
            .map(|b| b.with_support(grid.bounds()))
    }
}

/// Draws candidates in order with `candidate` until `n` of them have a finite weight under
/// `weigh`, or `max` have been drawn; returns the kept ones and their weights in order, and
/// how many were drawn.
///
/// It draws in rounds of exactly as many candidates as are still missing (never past
/// `max`), weighs each round in parallel and keeps in order. A sequential loop that stops
/// at the `n`-th kept candidate draws the same candidates: each round's are all needed,
/// and a round that completes the count ends on the `n`-th kept one. So the result, and
/// the state `candidate`'s random numbers are left in, depend neither on the rounds nor on
/// the thread count.
fn draw_rounds<C, T>(
    n: usize,
    max: usize,
    mut candidate: impl FnMut() -> C,
    weigh: impl Fn(C) -> (T, Real) + Sync + Send,
) -> (Vec<T>, Vec<Real>, usize)
where
    C: Send,
    T: Send,
{
    let mut kept = Vec::with_capacity(n);
    let mut weights = Vec::with_capacity(n);
    let mut drawn = 0;
    while kept.len() < n && drawn < max {
        let m = (n - kept.len()).min(max - drawn);
        drawn += m;
        let cands: Vec<C> = (0..m).map(|_| candidate()).collect();
        // A short round stays on this thread: waking the pool costs more than the work
        // (the rounds shrink with the remainder, so most are short).
        let weighed: Vec<(T, Real)> = if m <= CHUNK {
            cands.into_iter().map(&weigh).collect()
        } else {
            cands
                .into_par_iter()
                .with_min_len(CHUNK / 8)
                .map(&weigh)
                .collect()
        };
        for (t, w) in weighed {
            if w.is_finite() {
                kept.push(t);
                weights.push(w);
            }
        }
    }
    (kept, weights, drawn)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{Bounds, ConvexPolygon, Sweep};
    use crate::math::{wrap_to_period, Vector2};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn particles_lie_on_the_contact_set() {
        let shape = ConvexPolygon::rectangle(0.25, 0.15).unwrap();
        let b = Bounds::new(0.0, 0.0, 1.0, 1.0).unwrap();
        let mut g = GridBelief::new(b, 0.1, &shape, 0.0125).unwrap();
        let truth = Pose2::new(0.5, 0.5, 0.3).unwrap();
        // Contact on the truth's +x face, at its middle.
        let (s, c) = truth.yaw.sin_cos();
        let n = Vector2::new(c, s);
        let p = truth.position() + n * 0.125;
        let f = p + n * 0.0125;
        let sweep = Sweep::new(f + n * 0.1, f, 0.0125).unwrap();
        let contact = Contact::new(p, Some(n)).unwrap();
        g.update(&sweep, Some(&contact)).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let model = ContactModel::PAPER;
        let belief =
            ParticleBelief::from_grid_and_contact(&g, &contact, 4000, model, &mut rng).unwrap();
        assert_eq!(belief.len(), 4000);
        let w = belief.weights();
        // Every weighted particle explains the contact: some face within a few σ_P.
        let mut near_truth = 0.0;
        for (i, q) in belief.poses().iter().enumerate() {
            let ll = model.log_likelihood(&shape, q, &contact);
            let peak = model.log_likelihood(&shape, &truth, &contact);
            assert!(
                ll > peak - 30.0,
                "particle {i} does not explain the contact"
            );
            let dyaw = wrap_to_period(q.yaw - truth.yaw, std::f64::consts::PI).abs();
            if (q.x - truth.x).hypot(q.y - truth.y) < 0.01 && dyaw < 0.1 {
                near_truth += w[i];
            }
        }
        // The truth's neighbourhood holds a fair share: one of four faces, spread along it.
        assert!(near_truth > 0.005, "{near_truth}");
        // The same seed gives the same particles.
        let mut rng2 = ChaCha8Rng::seed_from_u64(11);
        let again =
            ParticleBelief::from_grid_and_contact(&g, &contact, 4000, model, &mut rng2).unwrap();
        assert_eq!(again.poses(), belief.poses());
    }

    /// The rounds keep exactly what a sequential loop keeps, and draw exactly as many
    /// candidates, whatever the pattern of rejections, the count and the cap.
    #[test]
    fn rounds_draw_what_a_sequential_loop_draws() {
        let sequential = |n: usize, max: usize, keep: &(dyn Fn(usize) -> bool + Sync)| {
            let (mut kept, mut drawn) = (Vec::new(), 0);
            while kept.len() < n && drawn < max {
                if keep(drawn) {
                    kept.push(drawn);
                }
                drawn += 1;
            }
            (kept, drawn)
        };
        let patterns: [&(dyn Fn(usize) -> bool + Sync); 4] =
            [&|k| k % 3 != 0, &|k| k % 97 == 5, &|_| true, &|k| {
                (k * 2_654_435_761) % 1000 < 37
            }];
        for keep in patterns {
            for (n, max) in [(1, 64), (10, 640), (5000, 320_000), (3000, 3100), (7, 3)] {
                let mut next = 0usize;
                let (got, w, drawn) = draw_rounds(
                    n,
                    max,
                    || {
                        next += 1;
                        next - 1
                    },
                    |k| (k, if keep(k) { 0.0 } else { Real::NEG_INFINITY }),
                );
                let (want, want_drawn) = sequential(n, max, keep);
                assert_eq!(got, want, "n {n} max {max}");
                assert_eq!(drawn, want_drawn, "n {n} max {max}");
                assert_eq!(next, want_drawn, "candidates consumed, n {n} max {max}");
                assert_eq!(w.len(), got.len());
            }
        }
    }

    /// The hand-off's draw gives the same particles and leaves the generator in the same
    /// state on one and on two threads.
    #[test]
    fn the_draw_does_not_depend_on_the_thread_count() {
        let shape = ConvexPolygon::rectangle(0.25, 0.15).unwrap();
        let b = Bounds::new(0.0, 0.0, 1.0, 1.0).unwrap();
        let mut g = GridBelief::new(b, 0.1, &shape, 0.0125).unwrap();
        let p = Point2::new(0.625, 0.5);
        let sweep = Sweep::new(Point2::new(0.75, 0.5), Point2::new(0.6375, 0.5), 0.0125).unwrap();
        let contact = Contact::new(p, Some(Vector2::new(1.0, 0.0))).unwrap();
        g.update(&sweep, Some(&contact)).unwrap();
        let model = ContactModel::PAPER.with_vertex_normals(true);
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                let mut rng = ChaCha8Rng::seed_from_u64(5);
                let b = ParticleBelief::from_grid_and_contact(&g, &contact, 9000, model, &mut rng)
                    .unwrap();
                (b.poses(), b.weights(), rng.random::<u64>())
            })
        };
        let (p1, w1, r1) = run(1);
        let (p2, w2, r2) = run(2);
        assert_eq!(p1, p2);
        assert_eq!(
            w1.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            w2.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
        );
        assert_eq!(r1, r2);
    }

    #[test]
    fn inconsistent_contact_is_refused() {
        let shape = ConvexPolygon::rectangle(0.25, 0.15).unwrap();
        let b = Bounds::new(0.0, 0.0, 1.0, 1.0).unwrap();
        let g = GridBelief::new(b, 0.1, &shape, 0.0125).unwrap();
        let far = Contact::new(Point2::new(5.0, 5.0), None).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let r = ParticleBelief::from_grid_and_contact(&g, &far, 100, ContactModel::PAPER, &mut rng);
        assert!(matches!(r, Err(DdafsError::WeightsVanished { .. })));
        assert!(matches!(
            ParticleBelief::from_grid_and_contact(&g, &far, 0, ContactModel::PAPER, &mut rng),
            Err(DdafsError::NoParticles)
        ));
    }
}
