//! S3's model of a sweep without contact, and of a blocked start: the spatial generalisation
//! of the paper's depth model (Eq. 5–7, with Eq. 9's linear α).
//!
//! A guarded sweep that ran to its end says that the swept sphere, a capsule of radius r
//! around the segment `start → end`, did not enter the mesh. Its penetration depth at pose q
//! is
//!
//! `δ(q) = clamp(r − min_{s ∈ axis} sd_q(s), 0, λ)`,
//!
//! where `sd_q` is the signed distance to the mesh at q (negative inside): how far the
//! capsule's radius would have to shrink for it to clear the mesh. For the bounding circle of
//! S1 this is Eq. 5 with ρ replaced by the scale λ. Then, as Eq. 6–7 with Eq. 9:
//!
//! `P(NC | q) = ε + (1 − ε) (1 − δ/λ)`,   `P(C | q) = ε + (1 − ε) δ/λ`,
//!
//! with a floor ε ≥ 0 (0: the paper's hard model) for a missed or spurious contact.

use crate::error::{check_finite, check_positive, DdafsError, Result};
use crate::geometry::pose3::{Isometry3, Point3, Vector3};
use crate::geometry::{Mesh, Sweep3};
use crate::math::Real;

/// Most axis samples of the inside-depth search (see [`NoContactModel3::depth`]).
pub const MAX_AXIS_SAMPLES: usize = 64;

/// The 3-D depth model: scale λ (metres) and floor ε.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NoContactModel3 {
    scale: Real,
    floor: Real,
}

impl NoContactModel3 {
    /// The model with depth scale λ > 0 (metres) and no floor.
    pub fn new(scale: Real) -> Result<Self> {
        Ok(Self {
            scale: check_positive("no_contact.scale", scale)?,
            floor: 0.0,
        })
    }

    /// With the floor ε ∈ [0, 1).
    pub fn with_floor(mut self, epsilon: Real) -> Result<Self> {
        check_finite("no_contact.floor", epsilon)?;
        if !(0.0..1.0).contains(&epsilon) {
            return Err(DdafsError::InvalidArgument {
                name: "no_contact.floor",
                reason: format!("must be in [0, 1), got {epsilon}"),
            });
        }
        self.floor = epsilon;
        Ok(self)
    }

    /// λ, metres.
    pub fn scale(&self) -> Real {
        self.scale
    }

    /// ε.
    pub fn floor(&self) -> Real {
        self.floor
    }

    /// The capsule's penetration depth δ ∈ [0, λ] into the mesh at pose `iso`.
    ///
    /// Exact while the axis stays outside the mesh: the BVH's candidate triangles, then the
    /// closed-form segment–triangle distance.
    /// When the axis crosses into the mesh, δ ≥ r; if λ > r, the deepest axis point is found
    /// by sampling the axis at spacing `h = max(len / MAX_AXIS_SAMPLES, (λ − r) / 8)`, which
    /// underestimates δ by at most `h / 2` (the signed distance is 1-Lipschitz).
    pub fn depth(&self, mesh: &Mesh, iso: &Isometry3, sweep: &Sweep3) -> Real {
        let seg = sweep.local_segment(iso);
        let r = sweep.radius();
        let lam = self.scale;
        match axis_distance(mesh, &seg.a, &seg.b, r) {
            AxisDistance::Beyond if !may_be_inside(mesh, &seg.a) => return 0.0,
            AxisDistance::Within(d) if !may_be_inside(mesh, &seg.a) => {
                return (r - d).clamp(0.0, lam)
            }
            // Without a crossing, the axis is wholly inside or wholly outside.
            AxisDistance::Beyond => {
                if !mesh.contains(&seg.a) {
                    return 0.0;
                }
            }
            AxisDistance::Within(d) => {
                if !mesh.contains(&seg.a) {
                    return (r - d).clamp(0.0, lam);
                }
            }
            AxisDistance::Crossing => {}
        }
        if lam <= r {
            return lam;
        }
        let len = seg.length();
        let h = (len / MAX_AXIS_SAMPLES as Real).max((lam - r) / 8.0);
        let n = ((len / h).ceil() as usize).clamp(1, MAX_AXIS_SAMPLES);
        let mut min_sd: Real = 0.0;
        for i in 0..=n {
            let s = seg.a + (seg.b - seg.a) * (i as Real / n as Real);
            min_sd = min_sd.min(mesh.signed_distance(&s));
            if r - min_sd >= lam {
                return lam;
            }
        }
        (r - min_sd).clamp(0.0, lam)
    }

    /// `ln P(NC | q)` for a sweep that ran to its end (Eq. 6 generalised); `−∞` when ε = 0
    /// and δ = λ.
    pub fn log_likelihood(&self, mesh: &Mesh, iso: &Isometry3, sweep: &Sweep3) -> Real {
        let d = self.depth(mesh, iso, sweep);
        self.log_no_contact(d)
    }

    /// `ln P(NC | δ)`.
    pub fn log_no_contact(&self, depth: Real) -> Real {
        let a = (depth / self.scale).clamp(0.0, 1.0);
        (self.floor + (1.0 - self.floor) * (1.0 - a)).ln()
    }

    /// `ln P(C | δ)` (Eq. 7 generalised).
    pub fn log_contact(&self, depth: Real) -> Real {
        let a = (depth / self.scale).clamp(0.0, 1.0);
        (self.floor + (1.0 - self.floor) * a).ln()
    }

    /// The depth of a sphere of radius `radius` at `centre` (table frame) into the mesh at
    /// pose `iso`: `clamp(r − sd(c), 0, λ)`.
    pub fn sphere_depth(
        &self,
        mesh: &Mesh,
        iso: &Isometry3,
        centre: &Point3,
        radius: Real,
    ) -> Real {
        let c = iso.inverse_transform_point(centre);
        (radius - mesh.signed_distance(&c)).clamp(0.0, self.scale)
    }

    /// A blocked start: the tip of radius `radius` could not leave `start` because it
    /// already touched the object, `ln P(C | δ_start)` with the start sphere's depth.
    pub fn blocked_log_likelihood(
        &self,
        mesh: &Mesh,
        iso: &Isometry3,
        start: &Point3,
        radius: Real,
    ) -> Real {
        self.log_contact(self.sphere_depth(mesh, iso, start, radius))
    }
}

/// The distance from a segment to a mesh's surface, if less than a bound.
#[derive(Clone, Copy, Debug, PartialEq)]
enum AxisDistance {
    /// Every point of the segment is at least the bound from the surface.
    Beyond,
    /// The smallest distance, below the bound, without crossing the surface.
    Within(Real),
    /// The segment crosses (or touches) the surface.
    Crossing,
}

/// Whether `p` is inside the mesh's bounding box (else it is certainly outside the mesh).
fn may_be_inside(mesh: &Mesh, p: &Point3) -> bool {
    mesh.trimesh().local_aabb().contains_local_point(p)
}

/// The parameter interval `[t0, t1] ⊂ [0, 1]` of the segment `a + t d` (with `inv` the
/// componentwise inverse of `d`) inside the box `[mins, maxs]` loosened by `bound` on every
/// side, if the segment meets it (the slab test).
#[inline]
fn segment_box_interval(
    a: &Point3,
    d: &Vector3,
    inv: &Vector3,
    mins: &Point3,
    maxs: &Point3,
    bound: Real,
) -> Option<(Real, Real)> {
    let (mut t0, mut t1) = (0.0 as Real, 1.0 as Real);
    for k in 0..3 {
        let (lo, hi) = (mins[k] - bound, maxs[k] + bound);
        if d[k] == 0.0 {
            if a[k] < lo || a[k] > hi {
                return None;
            }
            continue;
        }
        let (mut u, mut v) = ((lo - a[k]) * inv[k], (hi - a[k]) * inv[k]);
        if u > v {
            std::mem::swap(&mut u, &mut v);
        }
        t0 = t0.max(u);
        t1 = t1.min(v);
        if t0 > t1 {
            return None;
        }
    }
    Some((t0, t1))
}

/// The segment `a → b`'s distance to the surface, if below `bound`: the triangles whose
/// bounding boxes, loosened by `bound`, the segment meets (BVH), then the exact closed-form
/// segment–triangle distance (Ericson, *Real-Time Collision Detection*, 5.1.5 and 5.1.9).
///
/// Three exact shortcuts, which give the result of testing every such triangle bit for bit
/// (the minimum does not depend on the order):
/// - the crossing is looked for first, among the triangles whose boxes, loosened only by a
///   slack far above the rounding of the box test, the segment meets (a triangle the
///   segment crosses is among them, and among the candidates within `bound`);
/// - the BVH is walked with a shrinking bound: once a triangle at distance `best` is found,
///   a box is loosened only by `prune = min(bound, best + slack)`, with a slack far above the
///   rounding of the box test, so that no triangle that could lower the minimum, and none
///   the segment crosses, is skipped;
/// - a triangle is skipped when a separating axis (its plane's normal, its edges' normals
///   in its plane, or the normal to the segment in its plane) puts the part of the segment
///   inside its loosened box more than `prune + slack` from it: its distance then exceeds
///   `prune`, and the segment cannot cross it.
fn axis_distance(mesh: &Mesh, a: &Point3, b: &Point3, bound: Real) -> AxisDistance {
    use parry3d_f64::partitioning::TraversalAction;
    let tm = mesh.trimesh();
    let d = b - a;
    let inv = Vector3::new(1.0 / d.x, 1.0 / d.y, 1.0 / d.z);
    let clip = |mins: &Point3, maxs: &Point3, bound: Real| {
        segment_box_interval(a, &d, &inv, mins, maxs, bound)
    };
    let whole = tm.local_aabb();
    if clip(&whole.mins, &whole.maxs, bound).is_none() {
        return AxisDistance::Beyond;
    }
    let scale = a
        .coords
        .amax()
        .max(b.coords.amax())
        .max(whole.mins.coords.amax())
        .max(whole.maxs.coords.amax());
    let slack = (1e-9 * scale).min(bound);
    let vs = mesh.vertices();
    let tris = mesh.triangles();
    let tri = |leaf: u32| {
        let &[i, j, k] = tris.get(leaf as usize)?;
        Some((vs[i as usize], vs[j as usize], vs[k as usize]))
    };
    // First the crossing alone, on the triangles whose boxes loosened by the slack (not
    // `bound`) the segment meets: a triangle the segment crosses is one of them.
    let mut crossing = false;
    tm.bvh().traverse(|node| {
        if clip(&node.mins(), &node.maxs(), slack).is_none() {
            return TraversalAction::Prune;
        }
        match node.leaf_data().and_then(tri) {
            Some((p, q, r)) if segment_crosses_triangle(a, b, &p, &q, &r) => {
                crossing = true;
                TraversalAction::EarlyExit
            }
            _ => TraversalAction::Continue,
        }
    });
    if crossing {
        return AxisDistance::Crossing;
    }
    let mut best = bound;
    tm.bvh().traverse(|node| {
        let prune = bound.min(best + slack);
        let Some((t0, t1)) = clip(&node.mins(), &node.maxs(), prune) else {
            return TraversalAction::Prune;
        };
        let Some(leaf) = node.leaf_data() else {
            return TraversalAction::Continue;
        };
        let Some((p, q, r)) = tri(leaf) else {
            return TraversalAction::Continue;
        };
        if let (Some(n), Some(ms)) = (mesh.face_normal(leaf), mesh.edge_normals(leaf)) {
            let (a0, b0) = (a + d * t0, a + d * t1);
            if separated(&a0, &b0, &d, [&p, &q, &r], &n, ms, prune + slack) {
                return TraversalAction::Continue;
            }
        }
        // Found in the first pass unless the segment lies in the triangle's plane to within
        // rounding, where the test is ill-conditioned: kept, as in the plain scan.
        if segment_crosses_triangle(a, b, &p, &q, &r) {
            crossing = true;
            return TraversalAction::EarlyExit;
        }
        let mut dd = point_triangle_distance_sq(a, &p, &q, &r)
            .min(point_triangle_distance_sq(b, &p, &q, &r));
        for (u, v) in [(p, q), (q, r), (r, p)] {
            dd = dd.min(segment_segment_distance_sq(a, b, &u, &v));
        }
        // min √x = √min x: √ is monotone and correctly rounded.
        best = best.min(dd.sqrt());
        if best <= 0.0 {
            crossing = true;
            return TraversalAction::EarlyExit;
        }
        TraversalAction::Continue
    });
    if crossing {
        AxisDistance::Crossing
    } else if best < bound {
        AxisDistance::Within(best)
    } else {
        AxisDistance::Beyond
    }
}

/// Whether a separating axis puts the segment `a0 → b0` (direction `d`) more than `gap`
/// from the triangle `v` with unit normal `n` and in-plane unit edge normals `ms` (edge `k`
/// from `v[k]`): every point of the triangle is on the inner side of each axis's plane
/// through it, so an axis's least separation over the segment's two ends (linear along
/// it) is a lower bound of the distance.
#[inline]
fn separated(
    a0: &Point3,
    b0: &Point3,
    d: &Vector3,
    v: [&Point3; 3],
    n: &Vector3,
    ms: &[Vector3; 3],
    gap: Real,
) -> bool {
    // The plane: both ends on one side, farther than `gap`.
    let (sa, sb) = (n.dot(&(a0 - v[0])), n.dot(&(b0 - v[0])));
    if sa.min(sb) > gap || -(sa.max(sb)) > gap {
        return true;
    }
    for (m, p) in ms.iter().zip(v) {
        if m.dot(&(a0 - p)).min(m.dot(&(b0 - p))) > gap {
            return true;
        }
    }
    // The normal to the segment in the triangle's plane: the segment projects to a point.
    let w = d.cross(n);
    let wl = w.norm();
    if wl > 0.0 {
        let w = w / wl;
        let s = w.dot(&a0.coords);
        let (x, y, z) = (
            w.dot(&v[0].coords),
            w.dot(&v[1].coords),
            w.dot(&v[2].coords),
        );
        if s - x.max(y).max(z) > gap || x.min(y).min(z) - s > gap {
            return true;
        }
    }
    false
}

/// Whether segment `a → b` meets the closed triangle `p q r` (Möller–Trumbore, t ∈ [0, 1]).
fn segment_crosses_triangle(a: &Point3, b: &Point3, p: &Point3, q: &Point3, r: &Point3) -> bool {
    let dir = b - a;
    let (e1, e2) = (q - p, r - p);
    let h = dir.cross(&e2);
    let det = e1.dot(&h);
    if det.abs() <= 1e-300 {
        return false; // parallel: the edge distances cover it
    }
    let f = 1.0 / det;
    let s = a - p;
    let u = f * s.dot(&h);
    if !(0.0..=1.0).contains(&u) {
        return false;
    }
    let qv = s.cross(&e1);
    let v = f * dir.dot(&qv);
    if v < 0.0 || u + v > 1.0 {
        return false;
    }
    let t = f * e2.dot(&qv);
    (0.0..=1.0).contains(&t)
}

/// Distance from `x` to the closed triangle `a b c` (Ericson 5.1.5, Voronoi regions).
pub(crate) fn point_triangle_distance(x: &Point3, a: &Point3, b: &Point3, c: &Point3) -> Real {
    point_triangle_distance_sq(x, a, b, c).sqrt()
}

/// The square of [`point_triangle_distance`] (its square root is that distance, bit for bit).
#[inline]
fn point_triangle_distance_sq(x: &Point3, a: &Point3, b: &Point3, c: &Point3) -> Real {
    let (ab, ac, ax) = (b - a, c - a, x - a);
    let (d1, d2) = (ab.dot(&ax), ac.dot(&ax));
    if d1 <= 0.0 && d2 <= 0.0 {
        return ax.norm_squared();
    }
    let bx = x - b;
    let (d3, d4) = (ab.dot(&bx), ac.dot(&bx));
    if d3 >= 0.0 && d4 <= d3 {
        return bx.norm_squared();
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return (x - (a + ab * v)).norm_squared();
    }
    let cx = x - c;
    let (d5, d6) = (ab.dot(&cx), ac.dot(&cx));
    if d6 >= 0.0 && d5 <= d6 {
        return cx.norm_squared();
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return (x - (a + ac * w)).norm_squared();
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return (x - (b + (c - b) * w)).norm_squared();
    }
    let denom = 1.0 / (va + vb + vc);
    let (v, w) = (vb * denom, vc * denom);
    (x - (a + ab * v + ac * w)).norm_squared()
}

/// Distance between segments `p1 q1` and `p2 q2` (Ericson 5.1.9).
#[cfg(test)]
fn segment_segment_distance(p1: &Point3, q1: &Point3, p2: &Point3, q2: &Point3) -> Real {
    segment_segment_distance_sq(p1, q1, p2, q2).sqrt()
}

/// The square of the distance between segments `p1 q1` and `p2 q2`.
#[inline]
fn segment_segment_distance_sq(p1: &Point3, q1: &Point3, p2: &Point3, q2: &Point3) -> Real {
    let (d1, d2, r) = (q1 - p1, q2 - p2, p1 - p2);
    let (a, e, f) = (d1.dot(&d1), d2.dot(&d2), d2.dot(&r));
    let eps = 1e-300;
    let (s, t);
    if a <= eps && e <= eps {
        return r.norm_squared();
    }
    if a <= eps {
        s = 0.0;
        t = (f / e).clamp(0.0, 1.0);
    } else {
        let c = d1.dot(&r);
        if e <= eps {
            t = 0.0;
            s = (-c / a).clamp(0.0, 1.0);
        } else {
            let b = d1.dot(&d2);
            let denom = a * e - b * b;
            let mut s0 = if denom > 0.0 {
                ((b * f - c * e) / denom).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let mut t0 = (b * s0 + f) / e;
            if t0 < 0.0 {
                t0 = 0.0;
                s0 = (-c / a).clamp(0.0, 1.0);
            } else if t0 > 1.0 {
                t0 = 1.0;
                s0 = ((b - c) / a).clamp(0.0, 1.0);
            }
            s = s0;
            t = t0;
        }
    }
    ((p1 + d1 * s) - (p2 + d2 * t)).norm_squared()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::mesh::tests::inside_brute;
    use crate::geometry::pose3::{Pose3, Vector3};
    use parry3d_f64::query::PointQuery;
    use parry3d_f64::shape::Triangle;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Signed distance by brute force: every triangle, and ray parity for the sign.
    fn sd_brute(m: &Mesh, p: &Point3) -> Real {
        let d = m
            .triangles()
            .iter()
            .map(|&[a, b, c]| {
                Triangle::new(
                    m.vertices()[a as usize],
                    m.vertices()[b as usize],
                    m.vertices()[c as usize],
                )
                .distance_to_local_point(p, false)
            })
            .fold(Real::INFINITY, Real::min);
        if inside_brute(m, p) {
            -d
        } else {
            d
        }
    }

    /// Dense samples of a capsule's solid: 31 axis steps × 40 points on spheres of radii r/2 and r.
    fn capsule_samples(a: &Point3, b: &Point3, r: Real) -> Vec<Point3> {
        let mut out = Vec::new();
        let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
        for i in 0..=30 {
            let c = a + (b - a) * (i as Real / 30.0);
            out.push(c);
            for shell in 1..=2 {
                let rr = r * shell as Real / 2.0;
                for j in 0..40 {
                    let z = 1.0 - 2.0 * (j as Real + 0.5) / 40.0;
                    let rho = (1.0 - z * z).sqrt();
                    let th = golden * j as Real;
                    out.push(c + Vector3::new(rho * th.cos(), rho * th.sin(), z) * rr);
                }
            }
        }
        out
    }

    #[test]
    fn depth_against_brute_force() {
        let r = 0.005;
        for mesh in [
            Mesh::cuboid(0.05, 0.04, 0.03).unwrap(),
            Mesh::v_block(0.06, 0.04, 0.04, 0.03, 0.02, 0.01).unwrap(),
        ] {
            for lam in [0.004, 0.012] {
                let model = NoContactModel3::new(lam).unwrap();
                let mut rng = ChaCha8Rng::seed_from_u64(7);
                let mut kinds = [0usize; 3];
                for k in 0..25 {
                    let pose = Pose3::new(
                        rng.random_range(-0.01..0.01),
                        rng.random_range(-0.01..0.01),
                        0.0,
                        rng.random_range(-0.05..0.05),
                        rng.random_range(-0.05..0.05),
                        rng.random_range(-3.0..3.0),
                    )
                    .unwrap();
                    let iso = pose.to_isometry();
                    // Sweeps across the part at heights that miss, graze and cut it; every
                    // other one level, skimming the top by less than λ.
                    let top = mesh.vertices().iter().map(|v| v.z).fold(0.0, Real::max);
                    let skim = k % 2 == 0;
                    let z = if skim {
                        top + r - rng.random_range(0.0..lam)
                    } else {
                        rng.random_range(0.0..0.055)
                    };
                    let y = rng.random_range(-0.02..0.02);
                    let a = Point3::new(-0.1, y, z);
                    let dz = if skim {
                        0.0
                    } else {
                        rng.random_range(-0.02..0.02)
                    };
                    let b = Point3::new(0.1, y + rng.random_range(-0.02..0.02), z + dz);
                    let sweep = Sweep3::new(a, b, r).unwrap();
                    let got = model.depth(&mesh, &iso, &sweep);
                    // Reference: r minus the smallest brute signed distance over 400 axis samples.
                    let (la, lb) = (
                        iso.inverse_transform_point(&a),
                        iso.inverse_transform_point(&b),
                    );
                    let n = 400;
                    let min_sd = (0..=n)
                        .map(|i| sd_brute(&mesh, &(la + (lb - la) * (i as Real / n as Real))))
                        .fold(Real::INFINITY, Real::min);
                    let want = (r - min_sd).clamp(0.0, lam);
                    let h_axis = (lb - la).norm() / n as Real;
                    let h_model =
                        ((lb - la).norm() / MAX_AXIS_SAMPLES as Real).max((lam - r) / 8.0);
                    assert!(
                        got >= want - h_axis - 1e-9 - if want > r { h_model } else { 0.0 },
                        "{pose:?} z={z}: {got} vs {want}"
                    );
                    assert!(
                        got <= want + h_axis + 1e-9,
                        "{pose:?} z={z}: {got} vs {want}"
                    );
                    kinds[if want == 0.0 {
                        0
                    } else if want < lam {
                        1
                    } else {
                        2
                    }] += 1;
                    // The capsule's solid, sampled: it enters the mesh iff δ > 0.
                    let entered = capsule_samples(&la, &lb, r)
                        .iter()
                        .any(|p| inside_brute(&mesh, p));
                    if got > 0.002 {
                        assert!(entered, "δ = {got} but no capsule sample is inside");
                    }
                    if got == 0.0 {
                        assert!(!entered, "δ = 0 but a capsule sample is inside");
                    }
                    // The likelihood is Eq. 6 with α = δ/λ.
                    let ll = model.log_likelihood(&mesh, &iso, &sweep);
                    assert_eq!(ll, (1.0 - got / lam).ln());
                }
                assert!(
                    kinds.iter().all(|&k| k > 0),
                    "misses, partial and full depths: {kinds:?}"
                );
            }
        }
    }

    /// The axis distance without the shrinking bound: every triangle whose box, loosened
    /// by `bound`, the segment meets (the reference the BVH walk must reproduce bit for bit).
    fn axis_distance_every_candidate(
        mesh: &Mesh,
        a: &Point3,
        b: &Point3,
        bound: Real,
    ) -> AxisDistance {
        let d = b - a;
        let inv = Vector3::new(1.0 / d.x, 1.0 / d.y, 1.0 / d.z);
        let hits_box = |mins: &Point3, maxs: &Point3| {
            segment_box_interval(a, &d, &inv, mins, maxs, bound).is_some()
        };
        let vs = mesh.vertices();
        let mut best = bound;
        for &[i, j, k] in mesh.triangles() {
            let (p, q, r) = (vs[i as usize], vs[j as usize], vs[k as usize]);
            let mins = p.inf(&q).inf(&r);
            let maxs = p.sup(&q).sup(&r);
            if !hits_box(&mins, &maxs) {
                continue;
            }
            if segment_crosses_triangle(a, b, &p, &q, &r) {
                return AxisDistance::Crossing;
            }
            let mut dd =
                point_triangle_distance(a, &p, &q, &r).min(point_triangle_distance(b, &p, &q, &r));
            for (u, v) in [(p, q), (q, r), (r, p)] {
                dd = dd.min(segment_segment_distance(a, b, &u, &v));
            }
            best = best.min(dd);
        }
        if best <= 0.0 {
            AxisDistance::Crossing
        } else if best < bound {
            AxisDistance::Within(best)
        } else {
            AxisDistance::Beyond
        }
    }

    #[test]
    fn shrinking_bound_walk_matches_every_candidate() {
        // A wavy non-convex prism (the bench's part, coarser) and a V-block.
        let outline: Vec<crate::math::Point2> = (0..60)
            .map(|i| {
                let a = std::f64::consts::TAU * i as Real / 60.0;
                let r = 0.05 + 0.012 * (5.0 * a).sin();
                crate::math::Point2::new(r * a.cos(), r * a.sin())
            })
            .collect();
        let mut rng = ChaCha8Rng::seed_from_u64(23);
        let mut kinds = [0usize; 3];
        for mesh in [
            Mesh::prism(&outline, 0.03).unwrap(),
            Mesh::v_block(0.06, 0.04, 0.04, 0.03, 0.02, 0.01).unwrap(),
        ] {
            for k in 0..400 {
                let pose = Pose3::new(
                    rng.random_range(-0.01..0.01),
                    rng.random_range(-0.01..0.01),
                    rng.random_range(-0.01..0.01),
                    rng.random_range(-0.06..0.06),
                    rng.random_range(-0.06..0.06),
                    rng.random_range(-3.0..3.0),
                )
                .unwrap();
                let iso = pose.to_isometry();
                let z = rng.random_range(0.0..0.045);
                let y = rng.random_range(-0.06..0.06);
                // Long sweeps across, short ones ending near the surface, vertical ones.
                let (a, b) = match k % 3 {
                    0 => (
                        Point3::new(-0.15, y, z),
                        Point3::new(0.15, y + rng.random_range(-0.03..0.03), z),
                    ),
                    1 => (
                        Point3::new(-0.15, y, z),
                        Point3::new(rng.random_range(-0.07..0.0), y, z),
                    ),
                    _ => (Point3::new(0.0, y, 0.1), Point3::new(0.0, y, z)),
                };
                let (la, lb) = (
                    iso.inverse_transform_point(&a),
                    iso.inverse_transform_point(&b),
                );
                for bound in [0.001, 0.004, 0.02] {
                    let got = axis_distance(&mesh, &la, &lb, bound);
                    let want = axis_distance_every_candidate(&mesh, &la, &lb, bound);
                    assert_eq!(got, want, "{pose:?} {a:?} {b:?} {bound}");
                    kinds[match got {
                        AxisDistance::Beyond => 0,
                        AxisDistance::Within(_) => 1,
                        AxisDistance::Crossing => 2,
                    }] += 1;
                }
            }
        }
        assert!(kinds.iter().all(|&k| k > 50), "{kinds:?}");
    }

    #[test]
    fn closed_form_segment_triangle_distance_matches_parry() {
        use parry3d_f64::shape::Segment;
        let mut rng = ChaCha8Rng::seed_from_u64(17);
        let mut pt = || {
            Point3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            )
        };
        let id = Isometry3::identity();
        let mut crossings = 0;
        for k in 0..2000 {
            let (a, b, p, q) = (pt(), pt(), pt(), pt());
            // Every tenth case parallel to the triangle's plane.
            let r = if k % 10 == 0 { p + (b - a) } else { pt() };
            let cross = segment_crosses_triangle(&a, &b, &p, &q, &r);
            let mut d = point_triangle_distance(&a, &p, &q, &r)
                .min(point_triangle_distance(&b, &p, &q, &r));
            for (u, v) in [(p, q), (q, r), (r, p)] {
                d = d.min(segment_segment_distance(&a, &b, &u, &v));
            }
            let want = parry3d_f64::query::distance(
                &id,
                &Segment::new(a, b),
                &id,
                &Triangle::new(p, q, r),
            )
            .unwrap();
            if cross {
                crossings += 1;
                assert!(want < 1e-9, "{k}: crossing but parry says {want}");
            } else {
                assert!((d - want).abs() < 1e-9, "{k}: {d} vs {want}");
            }
        }
        assert!(crossings > 50, "{crossings}");
    }

    #[test]
    fn axis_wholly_inside_and_blocked_starts() {
        let mesh = Mesh::cuboid(0.2, 0.2, 0.2).unwrap();
        let iso = Isometry3::identity();
        let model = NoContactModel3::new(0.05)
            .unwrap()
            .with_floor(0.01)
            .unwrap();
        // A short sweep deep inside: the deepest axis point is 0.08 inside, δ = λ.
        let s = Sweep3::new(
            Point3::new(-0.01, 0.0, 0.1),
            Point3::new(0.01, 0.0, 0.1),
            0.005,
        )
        .unwrap();
        assert_eq!(model.depth(&mesh, &iso, &s), 0.05);
        assert!((model.log_likelihood(&mesh, &iso, &s) - 0.01f64.ln()).abs() < 1e-12);
        // Half a centimetre inside the top: δ = r + 0.005.
        let s = Sweep3::new(
            Point3::new(-0.01, 0.0, 0.195),
            Point3::new(0.01, 0.0, 0.195),
            0.005,
        )
        .unwrap();
        assert!((model.depth(&mesh, &iso, &s) - 0.01).abs() < 1e-9);
        // Blocked start: a sphere 2 mm into the top face.
        let start = Point3::new(0.0, 0.0, 0.203);
        let d = model.sphere_depth(&mesh, &iso, &start, 0.005);
        assert!((d - 0.002).abs() < 1e-12);
        let want = (0.01 + 0.99 * 0.002 / 0.05f64).ln();
        assert!((model.blocked_log_likelihood(&mesh, &iso, &start, 0.005) - want).abs() < 1e-12);
        // Clear of the object: a blocked start is only the floor.
        let far = Point3::new(0.5, 0.0, 0.1);
        assert!(
            (model.blocked_log_likelihood(&mesh, &iso, &far, 0.005) - 0.01f64.ln()).abs() < 1e-12
        );
        assert!(NoContactModel3::new(0.0).is_err());
        assert!(NoContactModel3::new(0.01).unwrap().with_floor(1.0).is_err());
        assert!(NoContactModel3::new(0.01)
            .unwrap()
            .with_floor(f64::NAN)
            .is_err());
    }
}
