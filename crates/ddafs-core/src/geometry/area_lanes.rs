//! The exact area kernel four particles at a time, for the case that dominates a
//! no-contact update: a long sweep whose middle rectangle holds the whole of the placed
//! polygon's x-range, so that no end cap and no clipping is needed.
//!
//! Per lane it performs the operations of the scalar kernel
//! ([`capsule_area_posed`](crate::geometry::capsule_area_posed)) in the same order: the
//! placement of the vertices, the bounding box and the containment test, the strip area by
//! Green's theorem (branch-free, selected by bit masks) and the snap to zero. So a lane's
//! area is the scalar kernel's bit for bit, and a lane whose polygon reaches past either
//! end of the sweep (`x < 0` or `x > L`, where the scalar kernel clips and adds a
//! half-disc) is flagged for the scalar kernel instead. Without data-dependent branches the
//! lanes are plain arrays that the compiler vectorises (two lanes per SSE2 register on
//! baseline x86-64).

use std::f64::consts::PI;

use crate::geometry::area::select;
use crate::math::{Point2, Real};

/// How many particles the lane kernel evaluates at once.
pub const LANES: usize = 4;

/// One value per lane.
pub type Lanes = [Real; LANES];

/// `x.clamp(lo, hi)` as the standard library computes it (the same result for every
/// non-NaN `x`, signed zeros included), by selections that vectorise.
#[inline(always)]
fn clamp(x: Real, lo: Real, hi: Real) -> Real {
    let x = if x < lo { lo } else { x };
    if x > hi {
        hi
    } else {
        x
    }
}

/// The areas of the capsule of radius `r` around the segment from `(0, 0)` to
/// `(length, 0)` intersected with the convex polygon `vertices` (counter-clockwise, in its
/// own frame) placed in lane `l` by the rotation `(c[l], s[l])` and the translation
/// `(tx[l], ty[l])`; `poly_area` is the polygon's area.
///
/// Returns the areas and, per lane, whether the lane needs the scalar kernel (its placed
/// polygon reaches past an end of the sweep and is not wholly inside the capsule or
/// beyond it); a flagged lane's area is meaningless. Every other lane's area equals
/// [`capsule_area_posed`](crate::geometry::capsule_area_posed)'s bit for bit.
#[inline(always)]
#[allow(clippy::too_many_arguments, clippy::needless_range_loop)]
pub fn capsule_area_posed_lanes(
    vertices: &[Point2],
    c: &Lanes,
    s: &Lanes,
    tx: &Lanes,
    ty: &Lanes,
    poly_area: Real,
    length: Real,
    r: Real,
) -> (Lanes, [bool; LANES]) {
    let r2 = r * r;
    let mut minx = [Real::MAX; LANES];
    let mut maxx = [Real::MIN; LANES];
    let mut miny = [Real::MAX; LANES];
    let mut maxy = [Real::MIN; LANES];
    let mut all_inside = [true; LANES];
    for v in vertices {
        for l in 0..LANES {
            let px = tx[l] + c[l] * v.x - s[l] * v.y;
            let py = ty[l] + s[l] * v.x + c[l] * v.y;
            minx[l] = minx[l].min(px);
            maxx[l] = maxx[l].max(px);
            miny[l] = miny[l].min(py);
            maxy[l] = maxy[l].max(py);
            let t = clamp(px, 0.0, length);
            let dx = px - t;
            all_inside[l] &= dx * dx + py * py <= r2;
        }
    }
    // The strip |y| <= r, computed for every lane (it is selected below).
    let mut strip = [0.0; LANES];
    let n = vertices.len();
    if n >= 3 {
        let last = vertices[n - 1];
        let mut p0 = [0.0; LANES];
        let mut p1 = [0.0; LANES];
        for l in 0..LANES {
            p0[l] = tx[l] + c[l] * last.x - s[l] * last.y;
            p1[l] = ty[l] + s[l] * last.x + c[l] * last.y;
        }
        for v in vertices {
            for l in 0..LANES {
                let q0 = tx[l] + c[l] * v.x - s[l] * v.y;
                let q1 = ty[l] + s[l] * v.x + c[l] * v.y;
                let dy = q1 - p1[l];
                let ya = clamp(p1[l], -r, r);
                let yb = clamp(q1, -r, r);
                let inside = ya == p1[l] && yb == q1;
                let k = (q0 - p0[l]) / dy;
                let xa = select(inside, p0[l], p0[l] + (ya - p1[l]) * k);
                let xb = select(inside, q0, p0[l] + (yb - p1[l]) * k);
                let h = select(inside, dy, yb - ya);
                strip[l] += select(ya != yb, 0.5 * (xa + xb) * h, 0.0);
                p0[l] = q0;
                p1[l] = q1;
            }
        }
    }
    let cap = poly_area.min(2.0 * r * length + PI * r2);
    let mut area = [0.0; LANES];
    let mut scalar = [false; LANES];
    for l in 0..LANES {
        let disjoint = maxx[l] <= -r || minx[l] >= length + r || maxy[l] <= -r || miny[l] >= r;
        let within = minx[l] >= 0.0 && maxx[l] <= length;
        let crosses = length > 0.0 && maxx[l] > 0.0 && minx[l] < length;
        let mut total = 0.0;
        total += select(crosses, strip[l], 0.0);
        let snapped = select(total <= 64.0 * Real::EPSILON * cap, 0.0, total.min(cap));
        area[l] = select(disjoint, 0.0, select(all_inside[l], poly_area, snapped));
        scalar[l] = !disjoint && !all_inside[l] && !within;
    }
    (area, scalar)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{capsule_area_posed, AreaScratch, ConvexPolygon};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn shapes() -> Vec<ConvexPolygon> {
        vec![
            ConvexPolygon::rectangle(0.08, 0.05).unwrap(),
            ConvexPolygon::rectangle(0.3, 0.01).unwrap(),
            ConvexPolygon::new(vec![
                Point2::new(0.0, 0.0),
                Point2::new(0.06, 0.01),
                Point2::new(0.05, 0.05),
                Point2::new(0.01, 0.07),
                Point2::new(-0.03, 0.03),
            ])
            .unwrap(),
        ]
    }

    /// Every lane not flagged equals the scalar kernel bit for bit; the flagged lanes are
    /// exactly those whose polygon reaches past an end and is neither disjoint nor inside;
    /// and both kinds occur.
    #[test]
    fn lanes_equal_the_scalar_kernel_bit_for_bit() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut scr = AreaScratch::new();
        let (mut fast, mut flagged, mut nonzero) = (0, 0, 0);
        for shape in shapes() {
            for _ in 0..2500 {
                let length = if rng.random_bool(0.1) {
                    0.0
                } else {
                    rng.random_range(0.0..0.6)
                };
                let r = rng.random_range(0.002..0.06);
                let mut c = [0.0; LANES];
                let mut s = [0.0; LANES];
                let mut tx = [0.0; LANES];
                let mut ty = [0.0; LANES];
                for l in 0..LANES {
                    let yaw: Real = rng.random_range(-4.0..4.0);
                    c[l] = yaw.cos();
                    s[l] = yaw.sin();
                    tx[l] = rng.random_range(-0.15..length + 0.15);
                    ty[l] = rng.random_range(-0.12..0.12);
                }
                let (area, scalar) = capsule_area_posed_lanes(
                    shape.vertices(),
                    &c,
                    &s,
                    &tx,
                    &ty,
                    shape.area(),
                    length,
                    r,
                );
                for l in 0..LANES {
                    let want = capsule_area_posed(
                        shape.vertices(),
                        (c[l], s[l]),
                        (tx[l], ty[l]),
                        shape.area(),
                        length,
                        r,
                        &mut scr,
                    );
                    let placed: Vec<(Real, Real)> = shape
                        .vertices()
                        .iter()
                        .map(|v| {
                            (
                                tx[l] + c[l] * v.x - s[l] * v.y,
                                ty[l] + s[l] * v.x + c[l] * v.y,
                            )
                        })
                        .collect();
                    let within = placed.iter().all(|p| p.0 >= 0.0 && p.0 <= length);
                    if scalar[l] {
                        flagged += 1;
                        assert!(!within, "lane {l} flagged though within the sweep");
                    } else {
                        fast += 1;
                        nonzero += usize::from(want > 0.0);
                        assert_eq!(
                            area[l].to_bits(),
                            want.to_bits(),
                            "lane {l}: {} vs {want}",
                            area[l]
                        );
                    }
                }
            }
        }
        assert!(
            fast > 5000 && flagged > 5000 && nonzero > 2000,
            "{fast} {flagged} {nonzero}"
        );
    }
}
