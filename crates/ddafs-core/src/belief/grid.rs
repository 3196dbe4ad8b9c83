//! S1's estimator: a uniform grid over the table of the bounding circle's centre (x, y).

use nalgebra::Matrix2;
use rayon::prelude::*;

use crate::belief::weights::{entropy, max_value, normalized};

/// Below this many touched nodes an update runs on the calling thread.
const PARALLEL_NODES: usize = 16_384;
use crate::error::{check_positive, DdafsError, Result};
use crate::geometry::{Bounds, ConvexPolygon, Sweep};
use crate::math::{point_segment_distance, Point2, Real};
use crate::models::circle::{depth_from_distance, DepthModel};
use crate::models::Contact;

/// The posterior `P(x_Q, y_Q | m)` of S1 on a uniform grid (paper, Section V-C).
///
/// Nodes sit at cell centres: the table is divided into `nx × ny` equal cells, with
/// `nx = ⌈width / spacing⌉`, so the actual spacing never exceeds the requested one.
/// Node `(ix, iy)` has index `iy · nx + ix` and centre
/// `(x_min + (ix + ½)·dx, y_min + (iy + ½)·dy)`. The prior is uniform. Each node stands
/// for the bounding circle (radius ρ) of the object centred there.
#[derive(Clone, Debug)]
pub struct GridBelief {
    bounds: Bounds,
    nx: usize,
    ny: usize,
    dx: Real,
    dy: Real,
    shape: ConvexPolygon,
    rho: Real,
    radius: Real,
    model: DepthModel,
    log_w: Vec<Real>,
    alive: usize,
    scratch: Vec<Real>,
}

impl GridBelief {
    /// A uniform grid over `bounds` with spacing at most `spacing`, for `shape` and a tip of
    /// radius `radius`, with the paper's linear α (Eq. 9).
    ///
    /// Errors: non-positive spacing or radius; a spacing not smaller than the object's short
    /// side (paper, V-C.1); a grid of more than 2³² nodes.
    pub fn new(bounds: Bounds, spacing: Real, shape: &ConvexPolygon, radius: Real) -> Result<Self> {
        check_positive("spacing", spacing)?;
        check_positive("radius", radius)?;
        if spacing >= shape.short_side() {
            return Err(DdafsError::SpacingTooLarge {
                spacing,
                short_side: shape.short_side(),
            });
        }
        let nx = (bounds.width() / spacing).ceil().max(1.0);
        let ny = (bounds.height() / spacing).ceil().max(1.0);
        crate::limits::check_limit(
            &format!("spacing {spacing} (grid nodes, {nx} × {ny})"),
            nx * ny,
            "MAX_GRID_NODES",
            crate::limits::MAX_GRID_NODES,
        )?;
        let (nx, ny) = (nx as usize, ny as usize);
        let n = nx * ny;
        Ok(Self {
            bounds,
            nx,
            ny,
            dx: bounds.width() / nx as Real,
            dy: bounds.height() / ny as Real,
            shape: shape.clone(),
            rho: shape.bounding_radius(),
            radius,
            model: DepthModel::Linear,
            log_w: vec![0.0; n],
            alive: n,
            scratch: vec![0.0; n],
        })
    }

    /// Replaces α(d): [`DepthModel::Linear`] (Eq. 9, the paper's) or the table of Eq. 8.
    pub fn with_depth_model(mut self, model: DepthModel) -> Self {
        self.model = model;
        self
    }

    /// The depth model in use.
    pub fn depth_model(&self) -> &DepthModel {
        &self.model
    }

    /// Number of nodes.
    pub fn len(&self) -> usize {
        self.log_w.len()
    }

    /// Always false: a grid has at least one node.
    pub fn is_empty(&self) -> bool {
        self.log_w.is_empty()
    }

    /// Nodes along x.
    pub fn nx(&self) -> usize {
        self.nx
    }

    /// Nodes along y.
    pub fn ny(&self) -> usize {
        self.ny
    }

    /// Cell size `(dx, dy)`: the actual node spacing.
    pub fn cell_size(&self) -> (Real, Real) {
        (self.dx, self.dy)
    }

    /// The table region the grid covers.
    pub fn bounds(&self) -> Bounds {
        self.bounds
    }

    /// The object shape (its bounding circle is S1's model).
    pub fn shape(&self) -> &ConvexPolygon {
        &self.shape
    }

    /// Bounding-circle radius ρ.
    pub fn rho(&self) -> Real {
        self.rho
    }

    /// Tip radius r.
    pub fn radius(&self) -> Real {
        self.radius
    }

    /// Centre of node `i`.
    pub fn center(&self, i: usize) -> Point2 {
        let ix = i % self.nx;
        let iy = i / self.nx;
        Point2::new(self.node_x(ix), self.node_y(iy))
    }

    /// Centres of all nodes, in index order.
    pub fn centers(&self) -> Vec<Point2> {
        (0..self.len()).map(|i| self.center(i)).collect()
    }

    #[inline]
    fn node_x(&self, ix: usize) -> Real {
        self.bounds.x_min() + (ix as Real + 0.5) * self.dx
    }

    #[inline]
    fn node_y(&self, iy: usize) -> Real {
        self.bounds.y_min() + (iy as Real + 0.5) * self.dy
    }

    /// Index of the cell that contains `p`, or `None` off the grid.
    pub fn cell_index(&self, p: &Point2) -> Option<usize> {
        if !self.bounds.contains(p) {
            return None;
        }
        let ix = (((p.x - self.bounds.x_min()) / self.dx) as usize).min(self.nx - 1);
        let iy = (((p.y - self.bounds.y_min()) / self.dy) as usize).min(self.ny - 1);
        Some(iy * self.nx + ix)
    }

    /// Log weights, unnormalised (the maximum is 0); `-inf` marks a node ruled out.
    pub fn log_weights(&self) -> &[Real] {
        &self.log_w
    }

    /// Node probabilities, summing to 1.
    pub fn probabilities(&self) -> Vec<Real> {
        normalized(&self.log_w)
    }

    /// Number of nodes with non-zero probability.
    pub fn support_size(&self) -> usize {
        self.alive
    }

    /// Posterior mean of (x, y).
    pub fn mean(&self) -> Point2 {
        let p = self.probabilities();
        let (mut mx, mut my) = (0.0, 0.0);
        for (i, &w) in p.iter().enumerate() {
            if w > 0.0 {
                let c = self.center(i);
                mx += w * c.x;
                my += w * c.y;
            }
        }
        Point2::new(mx, my)
    }

    /// Posterior covariance of (x, y) over the nodes.
    pub fn covariance(&self) -> Matrix2<Real> {
        let p = self.probabilities();
        let m = self.mean();
        let mut c = Matrix2::zeros();
        for (i, &w) in p.iter().enumerate() {
            if w > 0.0 {
                let d = self.center(i) - m;
                c += w * d * d.transpose();
            }
        }
        c
    }

    /// Shannon entropy of the node probabilities, in nats (`ln N` for the uniform prior).
    pub fn entropy(&self) -> Real {
        entropy(&self.probabilities())
    }

    fn check_radius(&self, sweep: &Sweep) -> Result<()> {
        crate::belief::weights::check_radius(sweep, self.radius)
    }

    /// Bayes update with one sweep (paper, V-C.2).
    ///
    /// - No contact: every node is multiplied by `P(NC | d) = 1 − α(d)` (Eq. 6), d being the
    ///   penetration depth of the sweep into the node's circle (Eq. 5).
    /// - Contact (at F, the sweep's end): Eq. 6 over the sweep, then `P(C | d) = α(d)`
    ///   (Eq. 7) for the infinitesimal sweep at F, the disc of radius r there. Only the
    ///   contact's presence matters to S1; its point and normal are S2's.
    ///
    /// The likelihood is evaluated only at the nodes in reach: within ρ + r of the sweep
    /// without a contact, within ρ + r of F with one. The others keep their weight, or after
    /// a contact drop to zero. The renormalisation that follows (subtracting the largest log
    /// weight) passes over every node, as does the zeroing after a contact, so an update
    /// costs one likelihood per node in reach plus one cheap pass over the whole grid.
    /// If every node would reach zero probability, returns
    /// [`DdafsError::WeightsVanished`] and leaves the belief unchanged.
    pub fn update(&mut self, sweep: &Sweep, contact: Option<&Contact>) -> Result<()> {
        self.check_radius(sweep)?;
        match contact {
            None => self.update_no_contact(sweep),
            Some(_) => self.update_contact(sweep),
        }
    }

    /// Index range of nodes in row `iy` whose centre is within `reach` of segment `s`–`f`.
    fn row_range(&self, iy: usize, s: Point2, f: Point2, reach: Real) -> Option<(usize, usize)> {
        let y = self.node_y(iy);
        let (lo, hi) = capsule_row_interval(s, f, reach, y)?;
        let x0 = self.bounds.x_min();
        let ilo = ((lo - x0) / self.dx - 0.5).ceil() - 1.0;
        let ihi = ((hi - x0) / self.dx - 0.5).floor() + 1.0;
        if ihi < 0.0 || ilo > (self.nx - 1) as Real {
            return None;
        }
        let ilo = ilo.max(0.0) as usize;
        let ihi = (ihi as usize).min(self.nx - 1);
        (ilo <= ihi).then_some((ilo, ihi))
    }

    fn row_ranges(&self, s: Point2, f: Point2, reach: Real) -> Vec<Option<(usize, usize)>> {
        let y_lo = s.y.min(f.y) - reach;
        let y_hi = s.y.max(f.y) + reach;
        (0..self.ny)
            .map(|iy| {
                let y = self.node_y(iy);
                if y < y_lo - self.dy || y > y_hi + self.dy {
                    None
                } else {
                    self.row_range(iy, s, f, reach)
                }
            })
            .collect()
    }

    fn update_no_contact(&mut self, sweep: &Sweep) -> Result<()> {
        let (s, f, r) = (sweep.start(), sweep.end(), sweep.radius());
        let rho = self.rho;
        let ranges = self.row_ranges(s, f, rho + r);
        let nx = self.nx;
        let mut scratch = std::mem::take(&mut self.scratch);
        let this = &*self;
        let touched: usize = ranges.iter().flatten().map(|(lo, hi)| hi - lo + 1).sum();
        let row_fn = |(iy, (out, row)): (usize, (&mut [Real], &[Real]))| -> usize {
            let Some((lo, hi)) = ranges[iy] else { return 0 };
            let y = this.node_y(iy);
            let mut killed = 0;
            for ix in lo..=hi {
                let dist = point_segment_distance(this.node_x(ix), y, s.x, s.y, f.x, f.y);
                let d = depth_from_distance(rho, r, dist);
                let l = 1.0 - this.model.alpha(d, rho);
                let v = if l > 0.0 {
                    row[ix] + l.ln()
                } else {
                    Real::NEG_INFINITY
                };
                if v == Real::NEG_INFINITY && row[ix] > Real::NEG_INFINITY {
                    killed += 1;
                }
                out[ix] = v;
            }
            killed
        };
        let killed = map_rows(&mut scratch, &this.log_w, nx, touched, row_fn);
        if killed >= self.alive {
            self.scratch = scratch;
            return Err(DdafsError::WeightsVanished {
                operation: "a no-contact grid update",
            });
        }
        let commit = |(iy, (row, src)): (usize, (&mut [Real], &[Real]))| {
            if let Some((lo, hi)) = ranges[iy] {
                row[lo..=hi].copy_from_slice(&src[lo..=hi]);
            }
        };
        map_rows(&mut self.log_w, &scratch, nx, touched, |r| {
            commit(r);
            0
        });
        self.scratch = scratch;
        self.alive -= killed;
        self.renormalize();
        Ok(())
    }

    fn update_contact(&mut self, sweep: &Sweep) -> Result<()> {
        let (s, f, r) = (sweep.start(), sweep.end(), sweep.radius());
        let rho = self.rho;
        // Only nodes whose circle the disc at F reaches can explain the contact.
        let ranges = self.row_ranges(f, f, rho + r);
        let nx = self.nx;
        let mut scratch = std::mem::take(&mut self.scratch);
        let this = &*self;
        let touched: usize = ranges.iter().flatten().map(|(lo, hi)| hi - lo + 1).sum();
        let row_fn = |(iy, (out, row)): (usize, (&mut [Real], &[Real]))| -> usize {
            let Some((lo, hi)) = ranges[iy] else { return 0 };
            let y = this.node_y(iy);
            let mut alive = 0;
            for ix in lo..=hi {
                let x = this.node_x(ix);
                let d_sweep =
                    depth_from_distance(rho, r, point_segment_distance(x, y, s.x, s.y, f.x, f.y));
                let d_f = depth_from_distance(rho, r, (x - f.x).hypot(y - f.y));
                let l_nc = 1.0 - this.model.alpha(d_sweep, rho);
                let l_c = this.model.alpha(d_f, rho);
                let v = if l_nc > 0.0 && l_c > 0.0 {
                    row[ix] + l_nc.ln() + l_c.ln()
                } else {
                    Real::NEG_INFINITY
                };
                if v > Real::NEG_INFINITY {
                    alive += 1;
                }
                out[ix] = v;
            }
            alive
        };
        let alive = map_rows(&mut scratch, &this.log_w, nx, touched, row_fn);
        if alive == 0 {
            self.scratch = scratch;
            return Err(DdafsError::WeightsVanished {
                operation: "a contact grid update",
            });
        }
        let commit = |(iy, (row, src)): (usize, (&mut [Real], &[Real]))| match ranges[iy] {
            Some((lo, hi)) => {
                row[..lo].fill(Real::NEG_INFINITY);
                row[lo..=hi].copy_from_slice(&src[lo..=hi]);
                row[hi + 1..].fill(Real::NEG_INFINITY);
            }
            None => row.fill(Real::NEG_INFINITY),
        };
        map_rows(&mut self.log_w, &scratch, nx, touched, |r| {
            commit(r);
            0
        });
        self.scratch = scratch;
        self.alive = alive;
        self.renormalize();
        Ok(())
    }

    fn renormalize(&mut self) {
        let m = max_value(&self.log_w);
        if m.is_finite() && m != 0.0 {
            if self.log_w.len() < crate::belief::weights::PARALLEL_MIN {
                self.log_w.iter_mut().for_each(|v| *v -= m);
            } else {
                self.log_w.par_iter_mut().for_each(|v| *v -= m);
            }
        }
    }
}

/// A [`GridBelief`]'s state as it is checkpointed: what the constructor takes, and the
/// log weights. The depth model's table is rebuilt from the shape (it is a function of it).
#[derive(serde::Serialize, serde::Deserialize)]
struct GridState {
    bounds: [Real; 4],
    nx: usize,
    ny: usize,
    vertices: Vec<[Real; 2]>,
    radius: Real,
    lut: bool,
    log_w: Vec<Real>,
}

impl GridBelief {
    /// The belief as a checkpoint ([`crate::checkpoint`]): bounds, node counts, shape, tip
    /// radius, depth model and log weights. [`GridBelief::from_bytes`] restores it exactly.
    pub fn to_bytes(&self) -> Result<Vec<u8>> {
        let state = GridState {
            bounds: self.bounds.to_array(),
            nx: self.nx,
            ny: self.ny,
            vertices: self.shape.vertices().iter().map(|v| [v.x, v.y]).collect(),
            radius: self.radius,
            lut: matches!(self.model, DepthModel::Table(_)),
            log_w: self.log_w.clone(),
        };
        crate::checkpoint::encode(crate::checkpoint::Kind::GridBelief, &state)
    }

    /// The belief saved by [`GridBelief::to_bytes`], bit for bit. Errors: anything that is
    /// not such a checkpoint, or one whose state a grid cannot have (node counts that do
    /// not match the weights or exceed `MAX_GRID_NODES`, a degenerate shape, a NaN or
    /// positive log weight, no node left).
    pub fn from_bytes(bytes: &[u8]) -> Result<Self> {
        use crate::checkpoint::{corrupt, decode, Kind};
        let st: GridState = decode(Kind::GridBelief, bytes)?;
        let bad = |r: String| corrupt(Kind::GridBelief, r);
        let bounds = Bounds::new(st.bounds[0], st.bounds[1], st.bounds[2], st.bounds[3])
            .map_err(|e| bad(format!("bounds: {e}")))?;
        let shape = ConvexPolygon::new(
            st.vertices
                .iter()
                .map(|v| Point2::new(v[0], v[1]))
                .collect(),
        )
        .map_err(|e| bad(format!("shape: {e}")))?;
        check_positive("radius", st.radius).map_err(|e| bad(e.to_string()))?;
        let n = st
            .nx
            .checked_mul(st.ny)
            .filter(|&n| n >= 1 && n as f64 <= crate::limits::MAX_GRID_NODES as f64)
            .ok_or_else(|| bad(format!("bad node counts {} x {}", st.nx, st.ny)))?;
        if st.log_w.len() != n {
            return Err(bad(format!(
                "{} log weights for {} x {} nodes",
                st.log_w.len(),
                st.nx,
                st.ny
            )));
        }
        if let Some(v) = st.log_w.iter().find(|v| v.is_nan() || **v > 0.0) {
            return Err(bad(format!("log weight {v} (must be <= 0 or -inf)")));
        }
        let alive = st.log_w.iter().filter(|v| v.is_finite()).count();
        if alive == 0 {
            return Err(bad("no node has a finite weight".into()));
        }
        let model = if st.lut {
            DepthModel::table(&shape)
        } else {
            DepthModel::Linear
        };
        Ok(Self {
            bounds,
            nx: st.nx,
            ny: st.ny,
            dx: bounds.width() / st.nx as Real,
            dy: bounds.height() / st.ny as Real,
            rho: shape.bounding_radius(),
            shape,
            radius: st.radius,
            model,
            log_w: st.log_w,
            alive,
            scratch: vec![0.0; n],
        })
    }
}

/// Applies `f` to every row `(index, (row of out, row of src))` and sums what it returns, on
/// this thread for small updates (waking the pool costs more than the work) and in parallel
/// otherwise; integer sums, so the result does not depend on the thread count.
fn map_rows<F>(out: &mut [Real], src: &[Real], nx: usize, touched: usize, f: F) -> usize
where
    F: Fn((usize, (&mut [Real], &[Real]))) -> usize + Sync + Send,
{
    if touched < PARALLEL_NODES {
        out.chunks_mut(nx)
            .zip(src.chunks(nx))
            .enumerate()
            .map(f)
            .sum()
    } else {
        out.par_chunks_mut(nx)
            .zip(src.par_chunks(nx))
            .enumerate()
            .map(f)
            .sum()
    }
}

/// The interval of x where the horizontal line at `y` meets the capsule of radius `reach`
/// around segment `s`–`f` (a convex set, so the union of its pieces' intervals is one interval).
fn capsule_row_interval(s: Point2, f: Point2, reach: Real, y: Real) -> Option<(Real, Real)> {
    let (mut lo, mut hi) = (Real::INFINITY, Real::NEG_INFINITY);
    for p in [s, f] {
        let dy = y - p.y;
        if dy.abs() <= reach {
            let w = (reach * reach - dy * dy).sqrt();
            lo = lo.min(p.x - w);
            hi = hi.max(p.x + w);
        }
    }
    let d = f - s;
    let len = d.norm();
    if len > 0.0 {
        let u = d / len;
        let n = (-u.y, u.x);
        let mut band = (Real::NEG_INFINITY, Real::INFINITY);
        // Constraints on x: lo_c <= k x + m <= hi_c.
        for (k, m, lo_c, hi_c) in [
            (n.0, (y - s.y) * n.1 - s.x * n.0, -reach, reach),
            (u.x, (y - s.y) * u.y - s.x * u.x, 0.0, len),
        ] {
            if k.abs() < 1e-15 {
                if m < lo_c || m > hi_c {
                    band = (1.0, -1.0);
                }
            } else {
                let a = (lo_c - m) / k;
                let b = (hi_c - m) / k;
                band = (band.0.max(a.min(b)), band.1.min(a.max(b)));
            }
        }
        if band.0 <= band.1 {
            lo = lo.min(band.0);
            hi = hi.max(band.1);
        }
    }
    (lo <= hi).then_some((lo, hi))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(spacing: f64) -> GridBelief {
        let shape = ConvexPolygon::rectangle(0.25, 0.15).unwrap();
        GridBelief::new(
            Bounds::new(0.0, 0.0, 1.0, 1.0).unwrap(),
            spacing,
            &shape,
            0.0125,
        )
        .unwrap()
    }

    /// The naive reference: every node, Eq. 6 and Eq. 7 directly.
    fn naive(g: &GridBelief, prior: &[f64], sweep: &Sweep, contact: bool) -> Vec<f64> {
        let rho = g.rho();
        let mut w: Vec<f64> = (0..g.len())
            .map(|i| {
                let c = g.center(i);
                let d = crate::models::penetration_depth(rho, sweep, &c);
                let mut l = 1.0 - g.depth_model().alpha(d, rho);
                if contact {
                    let disc = Sweep::disc(sweep.end(), sweep.radius()).unwrap();
                    l *= g
                        .depth_model()
                        .alpha(crate::models::penetration_depth(rho, &disc, &c), rho);
                }
                prior[i] * l
            })
            .collect();
        let t: f64 = w.iter().sum();
        w.iter_mut().for_each(|v| *v /= t);
        w
    }

    #[test]
    fn node_layout() {
        let g = grid(0.03);
        assert_eq!(g.nx(), 34);
        assert_eq!(g.ny(), 34);
        let (dx, _) = g.cell_size();
        assert!(dx <= 0.03);
        assert!((g.center(0) - Point2::new(0.5 * dx, 0.5 * dx)).norm() < 1e-15);
        assert!((g.center(35) - Point2::new(1.5 * dx, 1.5 * dx)).norm() < 1e-15);
        assert!((g.entropy() - (g.len() as f64).ln()).abs() < 1e-9);
    }

    #[test]
    fn spacing_must_be_below_short_side() {
        let shape = ConvexPolygon::rectangle(0.25, 0.15).unwrap();
        let b = Bounds::new(0.0, 0.0, 1.0, 1.0).unwrap();
        let e = GridBelief::new(b, 0.15, &shape, 0.01).unwrap_err();
        assert!(matches!(e, DdafsError::SpacingTooLarge { .. }));
        assert!(matches!(
            GridBelief::new(b, 0.0, &shape, 0.01),
            Err(crate::DdafsError::NonPositive {
                name: "spacing",
                ..
            })
        ));
        assert!(GridBelief::new(b, 0.149, &shape, 0.01).is_ok());
    }

    #[test]
    fn update_equals_naive_loop() {
        for model in [
            DepthModel::Linear,
            DepthModel::table(&ConvexPolygon::rectangle(0.25, 0.15).unwrap()),
        ] {
            let mut g = grid(0.02).with_depth_model(model);
            let sweeps = [
                (Point2::new(0.05, 0.1), Point2::new(0.95, 0.37), false),
                (Point2::new(0.9, 0.9), Point2::new(0.9, 0.9), false),
                (Point2::new(0.1, 0.8), Point2::new(0.6, 0.55), true),
            ];
            let mut prior = g.probabilities();
            for (s, f, contact) in sweeps {
                let sw = Sweep::new(s, f, 0.0125).unwrap();
                let expect = naive(&g, &prior, &sw, contact);
                let c = Contact::new(f, None).unwrap();
                g.update(&sw, contact.then_some(&c)).unwrap();
                let got = g.probabilities();
                for (a, b) in got.iter().zip(&expect) {
                    assert!(
                        (a - b).abs() <= 1e-12 * b.max(1e-300) + 1e-300,
                        "{a} vs {b}"
                    );
                }
                prior = got;
            }
        }
    }

    #[test]
    fn vanishing_update_is_refused_and_leaves_belief_unchanged() {
        let mut g = grid(0.05);
        let before = g.log_weights().to_vec();
        let far = Sweep::new(Point2::new(5.0, 5.0), Point2::new(5.0, 5.0), 0.0125).unwrap();
        let c = Contact::new(Point2::new(5.0, 5.0), None).unwrap();
        let e = g.update(&far, Some(&c)).unwrap_err();
        assert!(matches!(e, DdafsError::WeightsVanished { .. }));
        assert_eq!(g.log_weights(), &before[..]);
        let wrong = Sweep::new(Point2::new(0.5, 0.5), Point2::new(0.6, 0.5), 0.02).unwrap();
        assert!(matches!(
            g.update(&wrong, None),
            Err(DdafsError::RadiusMismatch { .. })
        ));
    }

    #[test]
    fn row_interval_matches_distance() {
        let s = Point2::new(0.1, 0.2);
        let f = Point2::new(0.7, 0.5);
        for k in 0..50 {
            let y = -0.2 + k as f64 * 0.02;
            let iv = capsule_row_interval(s, f, 0.15, y);
            for j in 0..200 {
                let x = -0.3 + j as f64 * 0.007;
                let inside = point_segment_distance(x, y, s.x, s.y, f.x, f.y) < 0.15 - 1e-12;
                if inside {
                    let (lo, hi) = iv.expect("interval");
                    assert!(x >= lo - 1e-12 && x <= hi + 1e-12);
                }
            }
        }
    }
}
