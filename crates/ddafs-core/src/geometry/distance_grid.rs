//! A mesh's signed distance sampled on a regular grid in its own frame, for fast 6-DOF
//! likelihoods: trilinear interpolation replaces the BVH queries of
//! [`Mesh::project`] (a few nanoseconds against a microsecond or more), at an error that
//! vanishes on flat faces and stays below `h² / (8 d)` at distance `d` from an edge.
//!
//! Every node holds the exact signed distance (parry's [`Mesh::signed_distance`]), computed
//! node by node in parallel and independently of the thread count. Beyond the grid's box,
//! the value at the nearest node of the box plus the distance to it (an upper bound: the
//! signed distance is 1-Lipschitz).

use rayon::prelude::*;

use crate::error::{check_positive, DdafsError, Result};
use crate::geometry::pose3::{Point3, Vector3};
use crate::geometry::Mesh;
use crate::math::Real;

/// Most nodes a distance grid may hold (64 Mi: 256 MiB of `f32`).
pub const MAX_GRID_VOXELS: usize = 1 << 26;

/// The signed distance of a mesh on a regular grid (object frame).
#[derive(Clone, Debug, PartialEq)]
pub struct DistanceGrid {
    origin: Point3,
    h: Real,
    margin: Real,
    n: [usize; 3],
    values: Vec<f32>,
}

impl DistanceGrid {
    /// The grid of `mesh` with node spacing `spacing` over its bounding box grown by
    /// `margin` on every side (both positive, metres). Errors: a non-positive spacing or
    /// margin, or more than [`MAX_GRID_VOXELS`] nodes.
    pub fn new(mesh: &Mesh, spacing: Real, margin: Real) -> Result<Self> {
        let h = check_positive("spacing", spacing)?;
        let m = check_positive("margin", margin)?;
        let aabb = mesh.trimesh().local_aabb();
        let origin = Point3::new(aabb.mins.x - m, aabb.mins.y - m, aabb.mins.z - m);
        let ext = aabb.maxs - aabb.mins;
        let mut n = [0usize; 3];
        let mut total: f64 = 1.0;
        for k in 0..3 {
            let c = ((ext[k] + 2.0 * m) / h).ceil() + 1.0;
            total *= c;
            n[k] = c as usize;
        }
        if !(total.is_finite() && total <= MAX_GRID_VOXELS as f64) {
            return Err(DdafsError::InvalidArgument {
                name: "spacing",
                reason: format!(
                    "a {h} m grid over the mesh's box grown by {m} m needs {total:.3e} nodes, more than MAX_GRID_VOXELS = {MAX_GRID_VOXELS}"
                ),
            });
        }
        let [nx, ny, nz] = n;
        let values: Vec<f32> = (0..nx * ny * nz)
            .into_par_iter()
            .with_min_len(4096)
            .map(|idx| {
                let (i, j, k) = (idx % nx, (idx / nx) % ny, idx / (nx * ny));
                let p = origin + Vector3::new(i as Real, j as Real, k as Real) * h;
                mesh.signed_distance(&p) as f32
            })
            .collect();
        Ok(Self {
            origin,
            h,
            margin: m,
            n,
            values,
        })
    }

    /// The node spacing, metres.
    pub fn spacing(&self) -> Real {
        self.h
    }

    /// How far the grid's box reaches past the mesh's, metres.
    pub fn margin(&self) -> Real {
        self.margin
    }

    /// Nodes along x, y and z.
    pub fn dims(&self) -> [usize; 3] {
        self.n
    }

    /// The grid's box, object frame: its lowest and highest corners.
    pub fn bounds(&self) -> (Point3, Point3) {
        let hi = self.origin
            + Vector3::new(
                (self.n[0] - 1) as Real,
                (self.n[1] - 1) as Real,
                (self.n[2] - 1) as Real,
            ) * self.h;
        (self.origin, hi)
    }

    #[inline]
    fn at(&self, i: usize, j: usize, k: usize) -> Real {
        self.values[i + self.n[0] * (j + self.n[1] * k)] as Real
    }

    /// The cell of `p` (clamped into the box), its fractional coordinates, and the
    /// distance from `p` to the box.
    #[inline]
    fn locate(&self, p: &Point3) -> ([usize; 3], [Real; 3], Real) {
        let mut cell = [0usize; 3];
        let mut frac = [0.0; 3];
        let mut outside2 = 0.0;
        for k in 0..3 {
            let g = (p[k] - self.origin[k]) / self.h;
            let top = (self.n[k] - 1) as Real;
            let gc = if g.is_nan() { 0.0 } else { g.clamp(0.0, top) };
            let d = (g - gc) * self.h;
            if d.is_finite() {
                outside2 += d * d;
            } else {
                outside2 = Real::INFINITY;
            }
            let c = (gc.floor() as usize).min(self.n[k] - 2);
            cell[k] = c;
            frac[k] = gc - c as Real;
        }
        (cell, frac, outside2.sqrt())
    }

    /// The interpolated signed distance at `p` (object frame), metres.
    #[inline]
    pub fn sample(&self, p: &Point3) -> Real {
        let ([i, j, k], [fx, fy, fz], out) = self.locate(p);
        let c = |di, dj, dk| self.at(i + di, j + dj, k + dk);
        let x00 = c(0, 0, 0) + (c(1, 0, 0) - c(0, 0, 0)) * fx;
        let x10 = c(0, 1, 0) + (c(1, 1, 0) - c(0, 1, 0)) * fx;
        let x01 = c(0, 0, 1) + (c(1, 0, 1) - c(0, 0, 1)) * fx;
        let x11 = c(0, 1, 1) + (c(1, 1, 1) - c(0, 1, 1)) * fx;
        let y0 = x00 + (x10 - x00) * fy;
        let y1 = x01 + (x11 - x01) * fy;
        y0 + (y1 - y0) * fz + out
    }

    /// The interpolated signed distance and its gradient at `p` (the trilinear
    /// interpolant's; outside the box, the direction away from it is added).
    #[inline]
    pub fn sample_gradient(&self, p: &Point3) -> (Real, Vector3) {
        let ([i, j, k], [fx, fy, fz], out) = self.locate(p);
        let c = |di, dj, dk| self.at(i + di, j + dj, k + dk);
        let (c000, c100, c010, c110) = (c(0, 0, 0), c(1, 0, 0), c(0, 1, 0), c(1, 1, 0));
        let (c001, c101, c011, c111) = (c(0, 0, 1), c(1, 0, 1), c(0, 1, 1), c(1, 1, 1));
        let x00 = c000 + (c100 - c000) * fx;
        let x10 = c010 + (c110 - c010) * fx;
        let x01 = c001 + (c101 - c001) * fx;
        let x11 = c011 + (c111 - c011) * fx;
        let y0 = x00 + (x10 - x00) * fy;
        let y1 = x01 + (x11 - x01) * fy;
        let v = y0 + (y1 - y0) * fz;
        let dx0 = (c100 - c000) + ((c110 - c010) - (c100 - c000)) * fy;
        let dx1 = (c101 - c001) + ((c111 - c011) - (c101 - c001)) * fy;
        let gx = (dx0 + (dx1 - dx0) * fz) / self.h;
        let gy = ((x10 - x00) + ((x11 - x01) - (x10 - x00)) * fz) / self.h;
        let gz = (y1 - y0) / self.h;
        let mut g = Vector3::new(gx, gy, gz);
        if out > 0.0 {
            let (lo, hi) = self.bounds();
            let q = Point3::new(
                p.x.clamp(lo.x, hi.x),
                p.y.clamp(lo.y, hi.y),
                p.z.clamp(lo.z, hi.z),
            );
            g += (p - q) / out;
        }
        (v + out, g)
    }

    /// The smallest interpolated signed distance along the segment `a → b`: sphere
    /// tracing (steps of the distance above `floor`, at least two cells) finds the lowest
    /// sample, and a golden-section search over the steps on either side of it refines it
    /// to a tenth of a cell; it stops early once a value is at or below `stop`. Another
    /// local minimum between samples can be missed by at most half a step (one cell, the
    /// distance being 1-Lipschitz); tested against dense sampling.
    pub fn segment_min(&self, a: &Point3, b: &Point3, floor: Real, stop: Real) -> Real {
        let d = b - a;
        let len = d.norm();
        let first = self.sample(a);
        if len.is_nan() || len <= 0.0 || !len.is_finite() || first <= stop {
            return first;
        }
        let u = d / len;
        let at = |t: Real| self.sample(&(a + u * t));
        let min_step = 2.0 * self.h;
        let mut best = first;
        // The samples before and after the lowest one bracket the minimum.
        let (mut lo_t, mut hi_t) = (0.0, 0.0);
        let mut open = true;
        let (mut prev_t, mut t) = (0.0, 0.0);
        loop {
            let v = if t == 0.0 { first } else { at(t) };
            if v < best {
                best = v;
                lo_t = prev_t;
                hi_t = t;
                open = true;
            } else if open {
                hi_t = t;
                open = false;
            }
            if best <= stop || t >= len {
                break;
            }
            let step = (v - floor).max(min_step);
            prev_t = t;
            t = (t + step).min(len);
        }
        if best <= stop || best > floor + min_step {
            return best;
        }
        let (mut x0, mut x1) = (lo_t, hi_t);
        let g = 0.5 * (5f64.sqrt() - 1.0);
        let (mut c, mut e) = (x1 - g * (x1 - x0), x0 + g * (x1 - x0));
        let (mut fc, mut fe) = (at(c), at(e));
        while x1 - x0 > 0.1 * self.h {
            if fc < fe {
                x1 = e;
                e = c;
                fe = fc;
                c = x1 - g * (x1 - x0);
                fc = at(c);
            } else {
                x0 = c;
                c = e;
                fc = fe;
                e = x0 + g * (x1 - x0);
                fe = at(e);
            }
            best = best.min(fc).min(fe);
            if best <= stop {
                break;
            }
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn interpolation_is_close_to_the_exact_distance_near_the_surface() {
        let m = Mesh::v_block(0.16, 0.10, 0.10, 0.05, 0.025, 0.03).unwrap();
        let g = DistanceGrid::new(&m, 0.002, 0.03).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut worst: Real = 0.0;
        for _ in 0..2000 {
            let p = Point3::new(
                rng.random_range(-0.1..0.1),
                rng.random_range(-0.07..0.07),
                rng.random_range(-0.02..0.12),
            );
            let exact = m.signed_distance(&p);
            if exact.abs() > 0.02 {
                continue;
            }
            worst = worst.max((g.sample(&p) - exact).abs());
        }
        // h = 2 mm: the kinks of the distance at the groove and inside stay within h / 2.
        assert!(worst < 1e-3, "worst {worst}");
        // On a flat face's normal line, exact to f32.
        let p = Point3::new(-0.05, 0.0, 0.1 + 0.004);
        assert!((g.sample(&p) - 0.004).abs() < 1e-6);
        let (_, n) = g.sample_gradient(&p);
        assert!((n.normalize() - Vector3::z()).norm() < 1e-6, "{n:?}");
    }

    #[test]
    fn outside_the_box_the_value_bounds_the_distance_from_above() {
        let m = Mesh::cuboid(0.1, 0.1, 0.1).unwrap();
        let g = DistanceGrid::new(&m, 0.005, 0.02).unwrap();
        for p in [
            Point3::new(0.5, 0.0, 0.05),
            Point3::new(0.0, -0.3, 0.3),
            Point3::new(1e9, 0.0, 0.0),
        ] {
            let v = g.sample(&p);
            assert!(v >= m.signed_distance(&p) - 1e-9, "{p:?}: {v}");
            assert!(v > 0.02);
        }
        assert_eq!(g.sample(&Point3::new(Real::NAN, 0.0, 0.0)), Real::INFINITY);
    }

    #[test]
    fn segment_min_finds_the_deepest_point_and_stops_early() {
        let m = Mesh::cuboid(0.1, 0.1, 0.1).unwrap();
        let g = DistanceGrid::new(&m, 0.002, 0.03).unwrap();
        // A horizontal segment 3 mm inside the top face, crossing the box.
        let (a, b) = (
            Point3::new(-0.12, 0.0, 0.097),
            Point3::new(0.12, 0.0, 0.097),
        );
        let v = g.segment_min(&a, &b, 0.0125, Real::NEG_INFINITY);
        assert!((v + 0.003).abs() < 1e-4, "{v}");
        // One passing 5 mm above: the closest approach is 5 mm.
        let (a, b) = (
            Point3::new(-0.12, 0.0, 0.105),
            Point3::new(0.12, 0.0, 0.105),
        );
        let v = g.segment_min(&a, &b, 0.0125, Real::NEG_INFINITY);
        assert!((v - 0.005).abs() < 1e-4, "{v}");
        // With a stop above it, the search ends at a value at or below the stop.
        let v = g.segment_min(&a, &b, 0.0125, 0.02);
        assert!(v <= 0.02);
    }

    #[test]
    fn segment_min_agrees_with_dense_sampling() {
        let m = Mesh::v_block(0.16, 0.10, 0.10, 0.05, 0.025, 0.03).unwrap();
        let g = DistanceGrid::new(&m, 0.002, 0.04).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let mut checked = 0;
        let mut errors: Vec<Real> = Vec::new();
        for _ in 0..400 {
            let mut p = || {
                Point3::new(
                    rng.random_range(-0.12..0.12),
                    rng.random_range(-0.09..0.09),
                    rng.random_range(0.0..0.14),
                )
            };
            let (a, b) = (p(), p());
            let dense = (0..=4000)
                .map(|i| g.sample(&(a + (b - a) * (i as Real / 4000.0))))
                .fold(Real::INFINITY, Real::min);
            let r = 0.0125;
            if dense > r + 0.005 {
                continue;
            }
            checked += 1;
            // As the depth model calls it: floor r, stop at r − λ (the depth is clamped
            // at λ below that, so only values above the stop need be exact).
            let stop = r - 0.005;
            let v = g.segment_min(&a, &b, r, stop);
            assert!(v >= dense - 1e-5, "{v} below the dense minimum {dense}");
            // A minimum between two samples is within half a step (two cells) of the
            // sampled ones, the distance being 1-Lipschitz: the bound; the refinement
            // makes the typical error far smaller.
            let bound = 0.002;
            if dense > stop + bound {
                assert!(v - dense <= bound, "{a:?} {b:?}: {v} vs {dense}");
                errors.push(v - dense);
            } else {
                assert!(
                    v <= stop + bound,
                    "{a:?} {b:?}: {v} vs {dense}, stop {stop}"
                );
            }
        }
        assert!(checked > 50, "{checked}");
        errors.sort_by(|a, b| a.total_cmp(b));
        let median = errors[errors.len() / 2];
        assert!(median < 1e-5, "median error {median}");
    }

    #[test]
    fn the_grid_is_the_same_on_one_and_two_threads_and_refuses_bad_sizes() {
        let m = Mesh::l_bracket(0.08, 0.05, 0.05, 0.01).unwrap();
        let one = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let two = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap();
        let a = one.install(|| DistanceGrid::new(&m, 0.003, 0.02).unwrap());
        let b = two.install(|| DistanceGrid::new(&m, 0.003, 0.02).unwrap());
        assert_eq!(a, b);
        // The mesh keeps the first grid and shares it for the same spacing and margin.
        let g1 = m.distance_grid(0.003, 0.02).unwrap();
        let g2 = m.distance_grid(0.003, 0.02).unwrap();
        assert!(std::sync::Arc::ptr_eq(&g1, &g2));
        assert_eq!(*g1, a);
        let other = m.distance_grid(0.003, 0.03).unwrap();
        assert!(!std::sync::Arc::ptr_eq(&g1, &other));
        assert_eq!(other.margin(), 0.03);
        assert!(DistanceGrid::new(&m, 0.0, 0.02).is_err());
        assert!(DistanceGrid::new(&m, 0.003, -1.0).is_err());
        let e = DistanceGrid::new(&m, 1e-6, 0.02).unwrap_err().to_string();
        assert!(e.contains("MAX_GRID_VOXELS"), "{e}");
    }
}
