//! Exact area of the intersection of a capsule (the sweep) and a convex polygon (the object).
//!
//! The capsule of radius r around the segment from (0, 0) to (L, 0) is split into three
//! pieces with disjoint interiors: the rectangle `[0, L] × [−r, r]`, the half-disc of
//! radius r at S on the side `x ≤ 0`, and the half-disc at F on the side `x ≥ L`. The
//! polygon is clipped exactly against the rectangle (Sutherland–Hodgman, four half-planes)
//! and against each half-disc's half-plane; the clipped pieces meet the discs in an area
//! computed exactly, with the caps as circular arcs (the sum over the polygon's edges of
//! the signed area of triangle ∩ disc). No arc is ever approximated by a polygon.

use std::f64::consts::PI;

use crate::geometry::sweep::Sweep;
use crate::math::{cross, Point2, Real};

/// Reusable buffers for the area kernel, so that the inner loop never allocates: they
/// grow to the polygon's size on first use and are then only overwritten.
#[derive(Clone, Debug, Default)]
pub struct AreaScratch {
    pub(crate) verts: Vec<[Real; 2]>,
    a: Vec<[Real; 2]>,
    b: Vec<[Real; 2]>,
}

impl AreaScratch {
    /// Empty buffers; they grow to the polygon's size on first use.
    pub fn new() -> Self {
        Self::default()
    }
}

/// Area of the capsule of `sweep` intersected with the convex polygon whose vertices,
/// counter-clockwise, are given in the table frame.
pub fn capsule_polygon_area(sweep: &Sweep, polygon: &[Point2], scratch: &mut AreaScratch) -> Real {
    let s = sweep.start();
    let d = sweep.direction();
    let mut verts = std::mem::take(&mut scratch.verts);
    verts.clear();
    verts.extend(polygon.iter().map(|p| {
        let wx = p.x - s.x;
        let wy = p.y - s.y;
        [wx * d.x + wy * d.y, -wx * d.y + wy * d.x]
    }));
    let area = crate::geometry::polygon::signed_area(polygon);
    let out = capsule_area_local(&verts, area, sweep.length(), sweep.radius(), scratch);
    scratch.verts = verts;
    out
}

/// The kernel in the sweep frame: S at the origin, F at `(length, 0)`.
///
/// `verts` are the polygon's vertices (counter-clockwise) in that frame and `poly_area`
/// its area. Returns `area(capsule ∩ polygon)`, exact up to rounding.
pub fn capsule_area_local(
    verts: &[[Real; 2]],
    poly_area: Real,
    length: Real,
    radius: Real,
    scratch: &mut AreaScratch,
) -> Real {
    let n = verts.len();
    let AreaScratch { a, b, .. } = scratch;
    if a.len() < n + 6 {
        a.resize(n + 6, [0.0; 2]);
        b.resize(n + 6, [0.0; 2]);
    }
    kernel(verts, poly_area, length, radius, a, b)
}

/// The kernel for a polygon given in its own frame and placed in the sweep frame by the
/// rotation `(c, s)` (cosine and sine) and translation `(tx, ty)`.
#[inline]
pub fn capsule_area_posed(
    vertices: &[Point2],
    (c, s): (Real, Real),
    (tx, ty): (Real, Real),
    poly_area: Real,
    length: Real,
    radius: Real,
    scratch: &mut AreaScratch,
) -> Real {
    let n = vertices.len();
    let AreaScratch { verts, a, b } = scratch;
    if verts.len() < n {
        verts.resize(n, [0.0; 2]);
    }
    if a.len() < n + 6 {
        a.resize(n + 6, [0.0; 2]);
        b.resize(n + 6, [0.0; 2]);
    }
    for (o, v) in verts.iter_mut().zip(vertices) {
        *o = [tx + c * v.x - s * v.y, ty + s * v.x + c * v.y];
    }
    kernel(&verts[..n], poly_area, length, radius, a, b)
}

#[inline(always)]
fn kernel(
    verts: &[[Real; 2]],
    poly_area: Real,
    length: Real,
    r: Real,
    a: &mut [[Real; 2]],
    b: &mut [[Real; 2]],
) -> Real {
    let r2 = r * r;
    let (mut minx, mut maxx, mut miny, mut maxy) = (Real::MAX, Real::MIN, Real::MAX, Real::MIN);
    let mut all_inside = true;
    for v in verts {
        minx = minx.min(v[0]);
        maxx = maxx.max(v[0]);
        miny = miny.min(v[1]);
        maxy = maxy.max(v[1]);
        let t = v[0].clamp(0.0, length);
        let dx = v[0] - t;
        all_inside &= dx * dx + v[1] * v[1] <= r2;
    }
    if maxx <= -r || minx >= length + r || maxy <= -r || miny >= r {
        return 0.0;
    }
    if all_inside {
        // A convex capsule holding every vertex holds the polygon.
        return poly_area;
    }
    let mut total = 0.0;
    // Middle rectangle [0, L] x [-r, r]: clip to 0 <= x <= L where needed, then the
    // strip |y| <= r in closed form.
    if length > 0.0 && maxx > 0.0 && minx < length {
        total += if minx >= 0.0 && maxx <= length {
            strip_area(verts, r)
        } else if minx >= 0.0 {
            let m = clip(verts, a, 0, true, length);
            strip_area(&a[..m], r)
        } else if maxx <= length {
            let m = clip(verts, a, 0, false, 0.0);
            strip_area(&a[..m], r)
        } else {
            let m = clip(verts, b, 0, false, 0.0);
            let m = clip(&b[..m], a, 0, true, length);
            strip_area(&a[..m], r)
        };
    }
    // Half-disc at S, x <= 0.
    if minx < 0.0 {
        let src: &[[Real; 2]] = if maxx > 0.0 {
            let m = clip(verts, b, 0, true, 0.0);
            &b[..m]
        } else {
            verts
        };
        total += disc_polygon_area(src, 0.0, r2);
    }
    // Half-disc at F, x >= L.
    if maxx > length {
        let src: &[[Real; 2]] = if minx < length {
            let m = clip(verts, b, 0, false, length);
            &b[..m]
        } else {
            verts
        };
        total += disc_polygon_area(src, length, r2);
    }
    // Rounding leaves areas of order ε·r² where the shapes only nearly touch; snap them to
    // zero so that A_int = 0 exactly when the capsule and the polygon are disjoint.
    let cap = poly_area.min(2.0 * r * length + PI * r2);
    if total <= 64.0 * Real::EPSILON * cap {
        return 0.0;
    }
    total.min(cap)
}

/// Area of the convex polygon `vs` (counter-clockwise) within the strip `|y| <= r`.
///
/// Green's theorem, `area = ∮ x dy`: the boundary of the clipped polygon is the polygon's
/// edges with y clamped to `[-r, r]` (moving along each edge's line) plus horizontal pieces
/// on `y = ±r`, which contribute nothing since `dy = 0`. Exact, and without a
/// data-dependent branch: which case an edge is in (beyond the strip, inside it, or
/// crossing it) changes from particle to particle, so each edge computes both terms and
/// selects one by bit masks. The selected term is the one the branching form computes,
/// operation for operation ([`strip_area_branching`], kept for the tests), so the result
/// is the same bit for bit.
#[inline(always)]
fn strip_area(vs: &[[Real; 2]], r: Real) -> Real {
    let n = vs.len();
    if n < 3 {
        return 0.0;
    }
    let mut s = 0.0;
    let mut p = vs[n - 1];
    for &q in vs {
        let dy = q[1] - p[1];
        let ya = p[1].clamp(-r, r);
        let yb = q[1].clamp(-r, r);
        // An edge wholly beyond one side of the strip is clamped to a horizontal piece
        // (`ya == yb`): it adds nothing. An edge wholly inside needs no clamping: its term
        // is the trapezoid's. A crossing edge moves its clamped ends along its line (the
        // division is computed for every edge, and discarded where it is not needed).
        let inside = ya == p[1] && yb == q[1];
        let k = (q[0] - p[0]) / dy;
        let xa = select(inside, p[0], p[0] + (ya - p[1]) * k);
        let xb = select(inside, q[0], p[0] + (yb - p[1]) * k);
        let h = select(inside, dy, yb - ya);
        s += select(ya != yb, 0.5 * (xa + xb) * h, 0.0);
        p = q;
    }
    s
}

/// `if c { a } else { b }` by bit masks, so that the compiler emits no branch.
#[inline(always)]
pub(crate) fn select(c: bool, a: Real, b: Real) -> Real {
    let m = (c as u64).wrapping_neg();
    Real::from_bits((a.to_bits() & m) | (b.to_bits() & !m))
}

/// The branching form of [`strip_area`] (what it was before it selected by masks), which
/// the tests hold it to bit for bit.
#[cfg(test)]
fn strip_area_branching(vs: &[[Real; 2]], r: Real) -> Real {
    let n = vs.len();
    if n < 3 {
        return 0.0;
    }
    (0..n)
        .map(|i| (vs[(i + n - 1) % n], vs[i]))
        .fold(0.0, |s, (p, q)| {
            let (ya, yb) = (p[1].clamp(-r, r), q[1].clamp(-r, r));
            match (ya != yb, ya == p[1] && yb == q[1]) {
                (false, _) => s,
                (true, true) => s + 0.5 * (p[0] + q[0]) * (q[1] - p[1]),
                (true, false) => {
                    let k = (q[0] - p[0]) / (q[1] - p[1]);
                    s + 0.5 * ((p[0] + (ya - p[1]) * k) + (p[0] + (yb - p[1]) * k)) * (yb - ya)
                }
            }
        })
}

/// Sutherland–Hodgman against one axis-aligned half-plane:
/// keeps `p[axis] <= bound` if `keep_le`, else `p[axis] >= bound`. Writes the clipped
/// polygon to `out` (which must hold `input.len() + 1` vertices) and returns its length.
#[inline(always)]
fn clip(
    input: &[[Real; 2]],
    out: &mut [[Real; 2]],
    axis: usize,
    keep_le: bool,
    bound: Real,
) -> usize {
    let n = input.len();
    if n == 0 {
        return 0;
    }
    let sign = if keep_le { -1.0 } else { 1.0 };
    let side = |p: &[Real; 2]| sign * (p[axis] - bound);
    let mut m = 0;
    let mut prev = input[n - 1];
    let mut sp = side(&prev);
    for &cur in input {
        let sc = side(&cur);
        if sc >= 0.0 {
            if sp < 0.0 {
                out[m] = intersect(prev, cur, sp, sc);
                m += 1;
            }
            out[m] = cur;
            m += 1;
        } else if sp >= 0.0 {
            out[m] = intersect(prev, cur, sp, sc);
            m += 1;
        }
        prev = cur;
        sp = sc;
    }
    m
}

#[inline]
fn intersect(p: [Real; 2], q: [Real; 2], sp: Real, sq: Real) -> [Real; 2] {
    let t = sp / (sp - sq);
    [p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1])]
}

/// Area of (disc of radius √r2 centred at (cx, 0)) ∩ (convex polygon `vs`), exact:
/// the sum over edges of the signed area of triangle(centre, a, b) ∩ disc. Each such piece
/// is a triangle (inside the disc) or a circular sector (outside); the sector angles are
/// summed as the argument of a running complex product, so that the whole polygon costs
/// one `atan2`, whatever its number of edges.
fn disc_polygon_area(vs: &[[Real; 2]], cx: Real, r2: Real) -> Real {
    let n = vs.len();
    if n < 3 {
        return 0.0;
    }
    let mut tri = 0.0;
    let mut angle = AngleSum::new();
    let last = vs[n - 1];
    let mut prev = [last[0] - cx, last[1]];
    for v in vs {
        let cur = [v[0] - cx, v[1]];
        tri += triangle_disc_piece(prev, cur, r2, &mut angle);
        prev = cur;
    }
    (tri + 0.5 * r2 * angle.total()).max(0.0)
}

/// A sum of angles `Σ arg(z_k)`, each in `(-π, π)`, kept as the product `Π z_k` (rescaled)
/// and a count of its crossings of the negative real axis.
struct AngleSum {
    re: Real,
    im: Real,
    turns: i32,
    used: bool,
}

impl AngleSum {
    /// 2^500 and 2^-500: rescaling by them is exact.
    const HI: Real = 3.273_390_607_896_142e150;
    const LO: Real = 3.054_936_363_499_605e-151;

    fn new() -> Self {
        Self {
            re: 1.0,
            im: 0.0,
            turns: 0,
            used: false,
        }
    }

    /// Adds the signed angle from `u` to `v`.
    ///
    /// The product is rescaled by a power of two (exact) only when its magnitude leaves
    /// `[2^-500, 2^500]`, so that no division is needed; a zero factor (a vertex at the
    /// centre) carries no angle and is skipped.
    #[inline(always)]
    fn add(&mut self, u: [Real; 2], v: [Real; 2]) {
        let zr = u[0] * v[0] + u[1] * v[1];
        let zi = cross(u[0], u[1], v[0], v[1]);
        let mut nr = self.re * zr - self.im * zi;
        let mut ni = self.re * zi + self.im * zr;
        if self.im >= 0.0 && ni < 0.0 && zi > 0.0 {
            self.turns += 1;
        } else if self.im < 0.0 && ni >= 0.0 && zi < 0.0 {
            self.turns -= 1;
        }
        let m = nr.abs().max(ni.abs());
        if m > 0.0 {
            if !(Self::LO..=Self::HI).contains(&m) {
                let k = if m > Self::HI { Self::LO } else { Self::HI };
                nr *= k;
                ni *= k;
                if !(Self::LO..=Self::HI).contains(&nr.abs().max(ni.abs())) {
                    // Beyond 2^±1000 (a degenerate, huge or tiny polygon): normalise.
                    let m = nr.abs().max(ni.abs());
                    nr /= m;
                    ni /= m;
                }
            }
            self.re = nr;
            self.im = ni;
        }
        self.used = true;
    }

    fn total(&self) -> Real {
        if !self.used {
            return 0.0;
        }
        self.im.atan2(self.re) + std::f64::consts::TAU * self.turns as Real
    }
}

/// Signed area of triangle(origin, a, b) ∩ disc(origin, √r2): returns the triangle parts
/// and adds the sector parts' angles to `angle`.
#[inline]
fn triangle_disc_piece(a: [Real; 2], b: [Real; 2], r2: Real, angle: &mut AngleSum) -> Real {
    let dx = b[0] - a[0];
    let dy = b[1] - a[1];
    let qa = dx * dx + dy * dy;
    if qa == 0.0 {
        return 0.0;
    }
    let qb = a[0] * dx + a[1] * dy;
    let qc = a[0] * a[0] + a[1] * a[1] - r2;
    let disc = qb * qb - qa * qc;
    if disc <= 0.0 {
        angle.add(a, b);
        return 0.0;
    }
    let sq = disc.sqrt();
    let inv = 1.0 / qa;
    let t1 = (-qb - sq) * inv;
    let t2 = (-qb + sq) * inv;
    if t1 >= 1.0 || t2 <= 0.0 {
        angle.add(a, b);
        return 0.0;
    }
    let t1c = t1.max(0.0);
    let t2c = t2.min(1.0);
    let p1 = [a[0] + t1c * dx, a[1] + t1c * dy];
    let p2 = [a[0] + t2c * dx, a[1] + t2c * dy];
    if t1 > 0.0 {
        angle.add(a, p1);
    }
    if t2 < 1.0 {
        angle.add(p2, b);
    }
    0.5 * cross(p1[0], p1[1], p2[0], p2[1])
}

/// Reference for the tests: the same piece with one `atan2` per sector.
#[cfg(test)]
fn triangle_disc_signed_area(a: [Real; 2], b: [Real; 2], r2: Real) -> Real {
    let mut angle = AngleSum::new();
    let t = triangle_disc_piece(a, b, r2, &mut angle);
    t + 0.5 * r2 * angle.total()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square(cx: Real, cy: Real, h: Real) -> Vec<[Real; 2]> {
        vec![
            [cx - h, cy - h],
            [cx + h, cy - h],
            [cx + h, cy + h],
            [cx - h, cy + h],
        ]
    }

    #[test]
    fn disc_inside_square_is_disc_area() {
        let mut s = AreaScratch::new();
        let a = capsule_area_local(&square(0.0, 0.0, 1.0), 4.0, 0.0, 0.5, &mut s);
        assert!((a - PI * 0.25).abs() < 1e-15);
        let a = capsule_area_local(&square(1.0, 0.0, 2.0), 16.0, 2.0, 0.5, &mut s);
        assert!((a - (2.0 + PI * 0.25)).abs() < 1e-14, "{a}");
    }

    #[test]
    fn half_plane_cuts() {
        let mut s = AreaScratch::new();
        // Square covering x >= 0 half of a disc: half the disc.
        let a = capsule_area_local(&square(1.0, 0.0, 1.0), 4.0, 0.0, 0.5, &mut s);
        assert!((a - PI * 0.125).abs() < 1e-15, "{a}");
        // Square above the axis covers the upper half of the capsule.
        let a = capsule_area_local(&square(0.5, 1.0, 1.0), 4.0, 1.0, 0.5, &mut s);
        assert!((a - (0.5 + PI * 0.125)).abs() < 1e-14, "{a}");
    }

    #[test]
    fn far_and_contained() {
        let mut s = AreaScratch::new();
        assert_eq!(
            capsule_area_local(&square(5.0, 5.0, 1.0), 4.0, 1.0, 0.5, &mut s),
            0.0
        );
        let small = square(0.5, 0.0, 0.1);
        let a = capsule_area_local(&small, 0.04, 1.0, 0.5, &mut s);
        assert_eq!(a, 0.04);
    }

    fn shoelace(vs: &[[Real; 2]]) -> Real {
        let n = vs.len();
        if n < 3 {
            return 0.0;
        }
        let mut s = 0.0;
        let mut prev = vs[n - 1];
        for &v in vs {
            s += cross(prev[0], prev[1], v[0], v[1]);
            prev = v;
        }
        0.5 * s
    }

    #[test]
    fn strip_formula_equals_clipping() {
        let mut a = vec![[0.0; 2]; 16];
        let mut b = vec![[0.0; 2]; 16];
        for k in 0..200 {
            let t = k as f64 * 0.37;
            let poly: Vec<[f64; 2]> = (0..5)
                .map(|i| {
                    let ang = t + i as f64 * std::f64::consts::TAU / 5.0;
                    [
                        0.3 * t.sin() + 0.2 * ang.cos(),
                        0.1 * t.cos() + 0.15 * ang.sin(),
                    ]
                })
                .collect();
            let r = 0.02 + 0.05 * (t * 1.3).sin().abs();
            let m = clip(&poly, &mut a, 1, false, -r);
            let m = clip(&a[..m], &mut b, 1, true, r);
            let reference = shoelace(&b[..m]);
            assert!((strip_area(&poly, r) - reference).abs() < 1e-15, "case {k}");
        }
    }

    #[test]
    fn branchless_strip_is_the_branching_one_bit_for_bit() {
        // Random polygons across, inside and beyond strips, with vertices on the strip's
        // lines and edges parallel to them, as posed rectangles produce.
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut u = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        for k in 0..20_000 {
            let r = 0.0125;
            let (cx, cy) = (u() * 0.3 - 0.15, u() * 0.3 - 0.15);
            let (w, h) = (0.01 + 0.2 * u(), 0.01 + 0.2 * u());
            let yaw = if k % 7 == 0 {
                0.0
            } else {
                u() * std::f64::consts::TAU
            };
            let (c, s) = (yaw.cos(), yaw.sin());
            let mut poly: Vec<[f64; 2]> = [(-w, -h), (w, -h), (w, h), (-w, h)]
                .iter()
                .map(|&(x, y)| [cx + c * x - s * y, cy + s * x + c * y])
                .collect();
            if k % 11 == 0 {
                poly[1][1] = r;
                poly[2][1] = r;
            }
            let (a, b) = (strip_area(&poly, r), strip_area_branching(&poly, r));
            assert_eq!(a.to_bits(), b.to_bits(), "case {k}: {a} against {b}");
        }
    }

    #[test]
    fn one_atan2_equals_per_edge_sectors() {
        // Polygons around, across and beside the disc, with many edges outside it.
        for k in 0..400 {
            let t = k as f64 * 0.731;
            let n = 3 + k % 9;
            let (ox, oy) = (0.8 * (t * 0.37).sin(), 0.8 * (t * 0.53).cos());
            let rad = 0.2 + 1.5 * (t * 0.91).sin().abs();
            let poly: Vec<[f64; 2]> = (0..n)
                .map(|i| {
                    let a = t + i as f64 * std::f64::consts::TAU / n as f64;
                    [ox + rad * a.cos(), oy + rad * a.sin()]
                })
                .collect();
            let r2 = 0.25;
            let fast = disc_polygon_area(&poly, 0.0, r2);
            let mut slow = 0.0;
            for i in 0..n {
                slow += triangle_disc_signed_area(poly[i], poly[(i + 1) % n], r2);
            }
            assert!(
                (fast - slow.max(0.0)).abs() < 1e-13,
                "case {k}: {fast} vs {slow}"
            );
            assert!(fast <= std::f64::consts::PI * r2 + 1e-15);
        }
        // The disc inside a large polygon: the angles sum to a full turn.
        let big = vec![[-5.0, -5.0], [5.0, -5.0], [5.0, 5.0], [-5.0, 5.0]];
        assert!((disc_polygon_area(&big, 0.0, 1.0) - std::f64::consts::PI).abs() < 1e-14);
    }

    #[test]
    fn angle_sum_rescales_by_exact_powers_of_two() {
        assert_eq!(AngleSum::HI, 2f64.powi(500));
        assert_eq!(AngleSum::LO, 2f64.powi(-500));
        // Many tiny factors: the product would underflow without rescaling.
        let mut a = AngleSum::new();
        let step = 0.1f64;
        for _ in 0..40 {
            let u = [1e-30, 0.0];
            let v = [1e-30 * step.cos(), 1e-30 * step.sin()];
            a.add(u, v);
        }
        assert!((a.total() - 4.0).abs() < 1e-12, "{}", a.total());
        // And many huge ones, past a full turn.
        let mut a = AngleSum::new();
        for _ in 0..70 {
            a.add([1e30, 0.0], [1e30 * step.cos(), 1e30 * step.sin()]);
        }
        assert!((a.total() - 7.0).abs() < 1e-12, "{}", a.total());
    }

    #[test]
    fn circular_segment() {
        // Disc radius 1 at origin cut by the half-plane y >= 0.5 (a big square above it).
        let mut s = AreaScratch::new();
        let poly = vec![[-3.0, 0.5], [3.0, 0.5], [3.0, 5.0], [-3.0, 5.0]];
        let a = capsule_area_local(&poly, 27.0, 0.0, 1.0, &mut s);
        let theta = 2.0 * (0.5f64).acos();
        let exact = 0.5 * (theta - theta.sin());
        assert!((a - exact).abs() < 1e-15, "{a} vs {exact}");
    }
}
