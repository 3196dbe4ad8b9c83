//! S2's no-contact model: the intersected area of the sweep and the object (Eq. 10–13).

use std::f64::consts::PI;

use crate::geometry::area::{capsule_area_posed, AreaScratch};
use crate::geometry::area_lanes::{capsule_area_posed_lanes, Lanes, LANES};
use crate::geometry::{ConvexPolygon, Sweep};
use crate::math::{Pose2, Real};

/// The sweep's data, precomputed once, for evaluating `A_int(q; τ)` at many poses.
///
/// Holds the sweep frame (S at the origin, SF along +x), the reach `ρ + r` beyond which
/// a pose cannot touch the sweep, and `A_max(τ)` (Eq. 13).
#[derive(Clone, Debug)]
pub struct SweptAreaModel<'a> {
    shape: &'a ConvexPolygon,
    sx: Real,
    sy: Real,
    c: Real,
    s: Real,
    length: Real,
    radius: Real,
    reach_sq: Real,
    a_max: Real,
}

impl<'a> SweptAreaModel<'a> {
    /// Precomputes the sweep frame and `A_max` for `shape` and `sweep`.
    pub fn new(shape: &'a ConvexPolygon, sweep: &Sweep) -> Self {
        Self::with_a_max(shape, sweep, max_sweepable_area(shape, sweep))
    }

    /// As [`new`](Self::new) with a known `A_max` (e.g. cached for sweeps of equal length).
    pub fn with_a_max(shape: &'a ConvexPolygon, sweep: &Sweep, a_max: Real) -> Self {
        let d = sweep.direction();
        let reach = shape.bounding_radius() + sweep.radius();
        Self {
            shape,
            sx: sweep.start().x,
            sy: sweep.start().y,
            c: d.x,
            s: d.y,
            length: sweep.length(),
            radius: sweep.radius(),
            reach_sq: reach * reach,
            a_max,
        }
    }

    /// `A_max(τ)`, the maximum sweepable area (Eq. 13).
    pub fn a_max(&self) -> Real {
        self.a_max
    }

    /// Whether a pose at `(x, y)` can touch the sweep at all (centre within `ρ + r`).
    #[inline]
    pub fn in_reach(&self, x: Real, y: Real) -> bool {
        // In the sweep frame (the same products as the area's, so that an inlined caller
        // computes them once): the distance to the segment from (0, 0) to (L, 0).
        let (tx, ty) = self.local(x, y);
        let dx = tx - tx.clamp(0.0, self.length);
        dx * dx + ty * ty < self.reach_sq
    }

    /// `(x, y)` in the sweep frame: S at the origin, F at `(L, 0)`.
    #[inline(always)]
    fn local(&self, x: Real, y: Real) -> (Real, Real) {
        let wx = x - self.sx;
        let wy = y - self.sy;
        (wx * self.c + wy * self.s, -wx * self.s + wy * self.c)
    }

    /// `A_int` for the pose `(x, y, yaw)` given by `cos(yaw)`, `sin(yaw)`.
    #[inline]
    pub fn area(
        &self,
        x: Real,
        y: Real,
        cos_yaw: Real,
        sin_yaw: Real,
        scr: &mut AreaScratch,
    ) -> Real {
        if !self.in_reach(x, y) {
            return 0.0;
        }
        self.area_in_reach(x, y, cos_yaw, sin_yaw, scr)
    }

    #[inline]
    pub(crate) fn area_in_reach(
        &self,
        x: Real,
        y: Real,
        cy: Real,
        sy: Real,
        scr: &mut AreaScratch,
    ) -> Real {
        // Rotation of the object frame relative to the sweep frame, and its origin there.
        let cp = cy * self.c + sy * self.s;
        let sp = sy * self.c - cy * self.s;
        let (tx, ty) = self.local(x, y);
        capsule_area_posed(
            self.shape.vertices(),
            (cp, sp),
            (tx, ty),
            self.shape.area(),
            self.length,
            self.radius,
            scr,
        )
    }

    /// Whether the sweep is at least as long as the object's extent (twice its bounding
    /// radius), so that a placed polygon can lie between its ends.
    pub(crate) fn spans_the_object(&self) -> bool {
        self.length >= 2.0 * self.shape.bounding_radius()
    }

    /// `A_int` for four poses at once, each known to be in reach, by the lane kernel
    /// ([`capsule_area_posed_lanes`]): the areas and, per lane, whether the lane needs
    /// [`area_in_reach`](Self::area_in_reach) instead (its polygon reaches past an end of
    /// the sweep). Every other lane's area is `area_in_reach`'s bit for bit.
    #[inline]
    pub(crate) fn area_in_reach_lanes(
        &self,
        x: &Lanes,
        y: &Lanes,
        cy: &Lanes,
        sy: &Lanes,
    ) -> (Lanes, [bool; LANES]) {
        let mut cp = [0.0; LANES];
        let mut sp = [0.0; LANES];
        let mut tx = [0.0; LANES];
        let mut ty = [0.0; LANES];
        for l in 0..LANES {
            cp[l] = cy[l] * self.c + sy[l] * self.s;
            sp[l] = sy[l] * self.c - cy[l] * self.s;
            (tx[l], ty[l]) = self.local(x[l], y[l]);
        }
        capsule_area_posed_lanes(
            self.shape.vertices(),
            &cp,
            &sp,
            &tx,
            &ty,
            self.shape.area(),
            self.length,
            self.radius,
        )
    }

    /// The no-contact likelihood `P(NC | A_int) = 1 − A_int / A_max` (Eq. 11, 13), in `[0, 1]`.
    #[inline]
    pub fn no_contact_likelihood(
        &self,
        x: Real,
        y: Real,
        cos_yaw: Real,
        sin_yaw: Real,
        scr: &mut AreaScratch,
    ) -> Real {
        if !self.in_reach(x, y) || self.a_max <= 0.0 {
            return 1.0;
        }
        let a = self.area_in_reach(x, y, cos_yaw, sin_yaw, scr);
        (1.0 - a / self.a_max).clamp(0.0, 1.0)
    }

    /// `ln P(NC | q)` under `nc` for a pose already known to be in reach.
    #[inline]
    pub fn no_contact_log_likelihood_in_reach(
        &self,
        nc: &NoContactModel,
        x: Real,
        y: Real,
        cos_yaw: Real,
        sin_yaw: Real,
        scr: &mut AreaScratch,
    ) -> Real {
        let a = self.area_in_reach(x, y, cos_yaw, sin_yaw, scr);
        nc.log_likelihood(a, self.a_max)
    }
}

/// How the intersected area becomes the no-contact likelihood.
#[derive(Clone, Copy, Debug, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub enum NoContactModel {
    /// Eq. 11–13, the paper's: `P(NC | A_int) = 1 − A_int / A_max`. Soft: a sweep straight
    /// through a hypothesis only scales it down unless it covers `A_max`.
    #[default]
    Linear,
    /// `P(NC | A_int) = exp(−A_int / A₀)`: a guarded sweep that would have cut into the
    /// object by much more than the sensing noise would have stopped, so the likelihood
    /// falls fast with the overlap. `A₀` is the overlap area at which it drops by e.
    Exponential {
        /// `A₀`, square metres.
        area: Real,
    },
}

impl NoContactModel {
    /// `ln P(NC | A_int)`; `-inf` where the linear model reaches zero.
    #[inline]
    pub fn log_likelihood(&self, a_int: Real, a_max: Real) -> Real {
        if a_int <= 0.0 {
            return 0.0;
        }
        match *self {
            NoContactModel::Linear => {
                if a_max <= 0.0 {
                    return 0.0;
                }
                let l = 1.0 - a_int / a_max;
                if l > 0.0 {
                    l.ln()
                } else {
                    Real::NEG_INFINITY
                }
            }
            NoContactModel::Exponential { area } => -a_int / area,
        }
    }

    /// `ln P(C | A_int)` of a contact of the sweep (Eq. 12 under the linear model,
    /// `1 − exp(−A_int / A₀)` under the exponential one); `-inf` without overlap.
    #[inline]
    pub fn contact_log_likelihood(&self, a_int: Real, a_max: Real) -> Real {
        if a_int <= 0.0 {
            return Real::NEG_INFINITY;
        }
        match *self {
            NoContactModel::Linear => {
                if a_max <= 0.0 {
                    0.0
                } else {
                    (a_int / a_max).min(1.0).ln()
                }
            }
            NoContactModel::Exponential { area } => (-(-a_int / area).exp_m1()).ln(),
        }
    }

    /// Checks the parameter.
    pub fn validate(&self) -> crate::error::Result<()> {
        if let NoContactModel::Exponential { area } = *self {
            crate::error::check_positive("no_contact.area", area)?;
        }
        Ok(())
    }
}

/// `A_int(q; τ)`: the exact area of the sweep's capsule intersected with `shape` at `pose`.
pub fn intersected_area(shape: &ConvexPolygon, sweep: &Sweep, pose: &Pose2) -> Real {
    let m = SweptAreaModel::with_a_max(shape, sweep, 0.0);
    let (s, c) = pose.yaw.sin_cos();
    m.area(pose.x, pose.y, c, s, &mut AreaScratch::new())
}

/// Area of the shape at yaw `(c, s)` with its centroid at `(tx, ty)`, in the sweep frame.
fn local_area(
    shape: &ConvexPolygon,
    length: Real,
    r: Real,
    (c, s): (Real, Real),
    (tx, ty): (Real, Real),
    scr: &mut AreaScratch,
) -> Real {
    let g = shape.centroid();
    let ox = tx - (c * g.x - s * g.y);
    let oy = ty - (s * g.x + c * g.y);
    capsule_area_posed(
        shape.vertices(),
        (c, s),
        (ox, oy),
        shape.area(),
        length,
        r,
        scr,
    )
}

/// `A_max(τ)`, the maximum of `A_int(q; τ)` over all object poses q (Eq. 13).
///
/// By rigid invariance it depends only on the sweep's length L and radius r, so it is
/// computed in the sweep frame. Method:
///
/// 1. **Translation.** For a fixed yaw, `t ↦ √A(t)` is concave where positive
///    (Brunn–Minkowski: both the capsule and the polygon are convex), so a local maximum is
///    global. If the polygon is point-symmetric about its centroid (rectangles), `A(t)` is
///    also even about the capsule's centre, so the maximum is at the centroid on the centre.
///    Otherwise a compass (pattern) search on `t`, started there, converges to it.
/// 2. **Yaw.** The capsule is point-symmetric, so yaw has period π. A(yaw) is sampled at 48
///    yaws over `[0, π)`, and the three best samples are refined by golden-section search
///    within one sample spacing.
///
/// The result is clamped to `min(area(Q), area(capsule))`; it is exact when the polygon
/// fits inside the capsule. Tests check it against a dense brute-force search (within 0.5%).
pub fn max_sweepable_area(shape: &ConvexPolygon, sweep: &Sweep) -> Real {
    let length = sweep.length();
    let r = sweep.radius();
    let upper = shape.area().min(2.0 * r * length + PI * r * r);
    let mut scr = AreaScratch::new();
    let symmetric = shape.is_centrally_symmetric();
    let scale = shape.bounding_radius() + 0.5 * length + r;
    let mut at_yaw = |yaw: Real| -> Real {
        let cs = (yaw.cos(), yaw.sin());
        let centre = (0.5 * length, 0.0);
        if symmetric {
            return local_area(shape, length, r, cs, centre, &mut scr);
        }
        let mut best = local_area(shape, length, r, cs, centre, &mut scr);
        let (mut tx, mut ty) = centre;
        let mut step = 0.25 * scale;
        const H: Real = std::f64::consts::FRAC_1_SQRT_2;
        const DIRS: [(Real, Real); 8] = [
            (1.0, 0.0),
            (-1.0, 0.0),
            (0.0, 1.0),
            (0.0, -1.0),
            (H, H),
            (-H, H),
            (H, -H),
            (-H, -H),
        ];
        while step > 1e-6 * scale {
            let mut moved = false;
            for (dx, dy) in DIRS {
                let cand = (tx + step * dx, ty + step * dy);
                let a = local_area(shape, length, r, cs, cand, &mut scr);
                if a > best {
                    best = a;
                    (tx, ty) = cand;
                    moved = true;
                    break;
                }
            }
            if !moved {
                step *= 0.5;
            }
            if best >= upper {
                break;
            }
        }
        best
    };
    const SAMPLES: usize = 48;
    let h = PI / SAMPLES as Real;
    let mut samples: Vec<(Real, Real)> = (0..SAMPLES)
        .map(|i| {
            let yaw = i as Real * h;
            (at_yaw(yaw), yaw)
        })
        .collect();
    samples.sort_by(|a, b| b.0.total_cmp(&a.0));
    let mut best = samples[0].0;
    if best < upper {
        for &(_, yaw0) in samples.iter().take(3) {
            best = best.max(golden_max(&mut at_yaw, yaw0 - h, yaw0 + h, 1e-7));
            if best >= upper {
                break;
            }
        }
    }
    best.min(upper)
}

/// Golden-section search for the maximum of `f` on `[a, b]` (assumed unimodal there).
fn golden_max(f: &mut impl FnMut(Real) -> Real, mut a: Real, mut b: Real, tol: Real) -> Real {
    let g = 0.5 * (5f64.sqrt() - 1.0);
    let mut x1 = b - g * (b - a);
    let mut x2 = a + g * (b - a);
    let mut f1 = f(x1);
    let mut f2 = f(x2);
    let mut best = f1.max(f2);
    while b - a > tol {
        if f1 < f2 {
            a = x1;
            x1 = x2;
            f1 = f2;
            x2 = a + g * (b - a);
            f2 = f(x2);
        } else {
            b = x2;
            x2 = x1;
            f2 = f1;
            x1 = b - g * (b - a);
            f1 = f(x1);
        }
        best = best.max(f1).max(f2);
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Point2;

    #[test]
    fn long_thin_sweep_over_rectangle() {
        // A long sweep of radius r through a rectangle along its diagonal.
        let rect = ConvexPolygon::rectangle(0.25, 0.15).unwrap();
        let sweep = Sweep::new(Point2::new(-1.0, 0.0), Point2::new(1.0, 0.0), 0.0125).unwrap();
        let a_max = max_sweepable_area(&rect, &sweep);
        // Strip of width 2r through a rectangle: max is near the diagonal, roughly 2r · diag.
        let diag = 0.25f64.hypot(0.15);
        assert!(
            a_max > 2.0 * 0.0125 * 0.25 && a_max < 2.0 * 0.0125 * diag * 1.05,
            "{a_max}"
        );
        // Axis-aligned through the centre: exactly 2r · 0.25.
        let a = intersected_area(&rect, &sweep, &Pose2::new(0.0, 0.0, 0.0).unwrap());
        assert!((a - 2.0 * 0.0125 * 0.25).abs() < 1e-15);
        assert!(a_max >= a);
    }

    #[test]
    fn no_contact_models() {
        let lin = NoContactModel::Linear;
        assert_eq!(lin.log_likelihood(0.0, 1.0), 0.0);
        assert!((lin.log_likelihood(0.5, 1.0) - 0.5f64.ln()).abs() < 1e-15);
        assert_eq!(lin.log_likelihood(1.0, 1.0), f64::NEG_INFINITY);
        let exp = NoContactModel::Exponential { area: 0.01 };
        assert!((exp.log_likelihood(0.02, 1.0) + 2.0).abs() < 1e-15);
        assert_eq!(exp.log_likelihood(0.0, 1.0), 0.0);
        assert!(matches!(
            NoContactModel::Exponential { area: 0.0 }.validate(),
            Err(crate::DdafsError::NonPositive {
                name: "no_contact.area",
                ..
            })
        ));
        assert!(exp.validate().is_ok());
        assert_eq!(lin.contact_log_likelihood(0.0, 1.0), f64::NEG_INFINITY);
        assert!((lin.contact_log_likelihood(0.25, 1.0) - 0.25f64.ln()).abs() < 1e-15);
        let e = exp.contact_log_likelihood(0.01, 1.0);
        assert!((e - (1.0 - (-1.0f64).exp()).ln()).abs() < 1e-15);
    }

    #[test]
    fn contained_polygon_gives_its_area() {
        let rect = ConvexPolygon::rectangle(0.05, 0.02).unwrap();
        let sweep = Sweep::new(Point2::new(0.0, 0.0), Point2::new(1.0, 0.0), 0.05).unwrap();
        assert_eq!(max_sweepable_area(&rect, &sweep), rect.area());
    }

    #[test]
    fn disc_sweep_over_small_triangle_search() {
        let tri = ConvexPolygon::new(vec![
            Point2::new(0.0, 0.0),
            Point2::new(0.2, 0.0),
            Point2::new(0.0, 0.1),
        ])
        .unwrap();
        let sweep = Sweep::disc(Point2::new(0.0, 0.0), 0.04).unwrap();
        let a_max = max_sweepable_area(&tri, &sweep);
        // Brute force over translations (yaw irrelevant for a disc).
        let mut scr = AreaScratch::new();
        let mut brute: f64 = 0.0;
        for i in 0..120 {
            for j in 0..120 {
                let p = (-0.2 + i as f64 * 0.2 / 119.0, -0.1 + j as f64 * 0.2 / 119.0);
                brute = brute.max(local_area(&tri, 0.0, 0.04, (1.0, 0.0), p, &mut scr));
            }
        }
        assert!(a_max >= brute * 0.999, "{a_max} < {brute}");
        assert!(a_max <= PI * 0.04 * 0.04);
    }
}
