//! S1's measurement model: the object as its bounding circle (paper, Eq. 5–9).

use serde::{Deserialize, Serialize};

use crate::geometry::{ConvexPolygon, Sweep};
use crate::math::{Point2, Real};

/// Penetration depth of the sweep into the bounding circle of radius ρ centred at `c`
/// (Eq. 5): `d(c; τ) = clamp(ρ + r − dist(c, SF), 0, ρ)`.
pub fn penetration_depth(rho: Real, sweep: &Sweep, c: &Point2) -> Real {
    depth_from_distance(rho, sweep.radius(), sweep.distance_to_axis(c))
}

/// Eq. 5 from a precomputed centre–axis distance.
#[inline]
pub fn depth_from_distance(rho: Real, radius: Real, distance: Real) -> Real {
    (rho + radius - distance).clamp(0.0, rho)
}

/// The function α(d) that turns a depth into a contact probability (Eq. 6–9):
/// `P(NC | d) = 1 − α(d)` (Eq. 6) and `P(C | d) = α(d)` (Eq. 7).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
pub enum DepthModel {
    /// The paper's implementation, Eq. 9: `α(d) = d / ρ`.
    #[default]
    Linear,
    /// Eq. 8 solved off-line: the shape's contact probability marginalised over yaw,
    /// tabulated by [`AlphaTable::for_shape`].
    Table(AlphaTable),
}

impl DepthModel {
    /// The paper's linear model (Eq. 9).
    pub fn linear() -> Self {
        Self::Linear
    }

    /// The look-up table of Eq. 8 for `shape`.
    pub fn table(shape: &ConvexPolygon) -> Self {
        Self::Table(AlphaTable::for_shape(shape))
    }

    /// α(d) for a circle of radius ρ; `d` is clamped to `[0, ρ]`.
    #[inline]
    pub fn alpha(&self, d: Real, rho: Real) -> Real {
        match self {
            Self::Linear => (d / rho).clamp(0.0, 1.0),
            Self::Table(t) => t.alpha(d),
        }
    }
}

/// Eq. 8 tabulated: `P(C | d) = (1/2π) ∫ P(C | d, γ) dγ` for a convex polygon inscribed in
/// its bounding circle.
///
/// A sweep whose capsule reaches depth d into the circle has its boundary at distance
/// `ρ − d` from the centre. Treating that boundary locally as a straight line (the sweep
/// much longer than the object), the polygon at yaw γ is touched iff its support value in
/// the direction of the sweep exceeds `ρ − d`. The table holds, for `d` on a uniform grid
/// over `[0, ρ]`, the fraction of yaw angles for which that holds; α is interpolated
/// linearly between entries.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AlphaTable {
    rho: Real,
    values: Vec<Real>,
}

impl AlphaTable {
    /// Number of depth intervals in the table.
    pub const INTERVALS: usize = 512;
    /// Number of yaw samples used to marginalise.
    pub const YAW_SAMPLES: usize = 8192;

    /// Tabulates Eq. 8 for `shape` (once per shape).
    pub fn for_shape(shape: &ConvexPolygon) -> Self {
        let rho = shape.bounding_radius();
        let m = Self::YAW_SAMPLES;
        let mut h: Vec<Real> = (0..m)
            .map(|i| {
                let g = (i as Real + 0.5) * std::f64::consts::TAU / m as Real;
                shape.support(g.cos(), g.sin())
            })
            .collect();
        h.sort_by(|a, b| a.total_cmp(b));
        let n = Self::INTERVALS;
        let values = (0..=n)
            .map(|k| {
                let d = rho * k as Real / n as Real;
                let threshold = rho - d;
                let below = h.partition_point(|&v| v <= threshold);
                (m - below) as Real / m as Real
            })
            .collect();
        Self { rho, values }
    }

    /// The circle radius ρ the table was built for.
    pub fn rho(&self) -> Real {
        self.rho
    }

    /// The tabulated values, `α(ρ k / INTERVALS)` for `k = 0..=INTERVALS`.
    pub fn values(&self) -> &[Real] {
        &self.values
    }

    /// α(d), linearly interpolated; `d` is clamped to `[0, ρ]`.
    pub fn alpha(&self, d: Real) -> Real {
        let n = self.values.len() - 1;
        let u = (d / self.rho).clamp(0.0, 1.0) * n as Real;
        let k = (u.floor() as usize).min(n - 1);
        let f = u - k as Real;
        self.values[k] * (1.0 - f) + self.values[k + 1] * f
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn depth_bounds() {
        let s = Sweep::new(Point2::new(0.0, 0.0), Point2::new(1.0, 0.0), 0.1).unwrap();
        let rho = 0.2;
        assert_eq!(penetration_depth(rho, &s, &Point2::new(0.5, 1.0)), 0.0);
        assert_eq!(penetration_depth(rho, &s, &Point2::new(0.5, 0.0)), rho);
        let d = penetration_depth(rho, &s, &Point2::new(0.5, 0.25));
        assert!((d - 0.05).abs() < 1e-15);
        let d = penetration_depth(rho, &s, &Point2::new(-0.25, 0.0));
        assert!((d - 0.05).abs() < 1e-15);
    }

    #[test]
    fn table_matches_rectangle_closed_form() {
        // Rectangle half-sides a, b: support a|cos γ| + b|sin γ| = ρ cos(γ − φ) near a
        // vertex direction φ = atan(b/a). P(h > ρ − d) has the closed form below.
        let r = ConvexPolygon::rectangle(0.25, 0.15).unwrap();
        let t = AlphaTable::for_shape(&r);
        let (a, b) = (0.125f64, 0.075f64);
        let rho = a.hypot(b);
        assert_eq!(t.alpha(0.0), 0.0);
        assert_eq!(t.alpha(rho), 1.0);
        for k in 1..20 {
            let d = rho * k as f64 / 20.0;
            let thr = rho - d;
            // Measure of γ in [0, π/2] with a cos γ + b sin γ > thr.
            let phi = (b / a).atan();
            let half = if thr <= 0.0 {
                f64::INFINITY
            } else {
                (thr / rho).acos()
            };
            let lo = (phi - half).max(0.0);
            let hi = (phi + half).min(std::f64::consts::FRAC_PI_2);
            let exact = ((hi - lo).max(0.0)) / std::f64::consts::FRAC_PI_2;
            assert!(
                (t.alpha(d) - exact).abs() < 2e-3,
                "d={d}: {} vs {exact}",
                t.alpha(d)
            );
        }
        // Monotone.
        assert!(t.values().windows(2).all(|w| w[0] <= w[1]));
    }

    #[test]
    fn models_agree_at_the_ends() {
        let r = ConvexPolygon::rectangle(0.2, 0.1).unwrap();
        let rho = r.bounding_radius();
        for m in [DepthModel::linear(), DepthModel::table(&r)] {
            assert_eq!(m.alpha(0.0, rho), 0.0);
            assert_eq!(m.alpha(rho, rho), 1.0);
            assert_eq!(m.alpha(2.0 * rho, rho), 1.0);
        }
    }
}
