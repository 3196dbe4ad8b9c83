//! Property tests of the area kernel and the measurement models, against references
//! written here independently of `src/`.
//!
//! - `A_int` against a fine polygonal approximation of the capsule (inscribed and
//!   circumscribed polygons, Sutherland–Hodgman, shoelace), with an analytic bound on the
//!   discretisation error;
//! - `0 ≤ A_int ≤ min(area(Q), area(capsule))`;
//! - rigid-motion invariance;
//! - `A_int == 0` iff parry says the capsule and the polygon do not intersect;
//! - the bounds of the penetration depth `d`;
//! - `A_max` against a brute-force maximisation;
//! - the contact likelihood against the direct formula of Eq. 15.

use std::f64::consts::{PI, TAU};

use ddafs_core::models::{intersected_area, max_sweepable_area, penetration_depth};
use ddafs_core::prelude::*;
use parry2d_f64::math::Isometry;
use parry2d_f64::query;
use proptest::prelude::*;

// ---------------------------------------------------------------------------------------
// Independent reference geometry.
// ---------------------------------------------------------------------------------------

type P = [f64; 2];

/// Vertices per half-circle arc of the reference capsule polygons.
const ARC_N: usize = 20_000;

/// Allowed `|A_int − (lower + 2 upper) / 3|` and slack on the reference bracket, m². The
/// worst seen over 10 000 random cases of each of the two A_int properties was 8.8e-16 m²
/// (`DDAFS_AREA_CASES=10000 cargo test --release -p ddafs-core --test area_properties area
/// -- --nocapture` prints the worst as it grows).
const EXTRAPOLATED_TOL: f64 = 2e-15;

/// Cases of the A_int reference properties: `DDAFS_AREA_CASES`, default 64.
fn reference_cases() -> u32 {
    std::env::var("DDAFS_AREA_CASES")
        .ok()
        .and_then(|v| v.trim().parse().ok())
        .unwrap_or(64)
}

/// Capsule polygon of radius `r` around `s`–`f`, counter-clockwise, in coordinates
/// relative to `origin`.
///
/// - `outer == false`: the inscribed polygon, vertices on the arcs at angular step
///   δ = π / n. It lies inside the capsule.
/// - `outer == true`: the circumscribed polygon, vertices at radius r / cos(δ/2) at the
///   half-steps, so that every edge of it lies on a tangent of the arc. It contains the
///   capsule.
fn capsule_polygon(s: P, f: P, r: f64, n: usize, outer: bool, origin: P) -> Vec<P> {
    let (dx, dy) = (f[0] - s[0], f[1] - s[1]);
    let l = dx.hypot(dy);
    let theta = if l > 0.0 { dy.atan2(dx) } else { 0.0 };
    let delta = PI / n as f64;
    let big_r = r / (0.5 * delta).cos();
    let mut out = Vec::with_capacity(2 * (n + 2));
    for (c, a0) in [(f, theta - 0.5 * PI), (s, theta + 0.5 * PI)] {
        let (cx, cy) = (c[0] - origin[0], c[1] - origin[1]);
        let mut push = |rad: f64, a: f64| {
            let (sa, ca) = a.sin_cos();
            out.push([cx + rad * ca, cy + rad * sa]);
        };
        if outer {
            push(r, a0);
            for k in 0..n {
                push(big_r, a0 + (k as f64 + 0.5) * delta);
            }
            push(r, a0 + PI);
        } else {
            for k in 0..=n {
                push(r, a0 + k as f64 * delta);
            }
        }
    }
    out
}

/// Sutherland–Hodgman: clips `subject` to the left of the directed line `a`→`b`.
fn clip_half_plane(subject: &[P], a: P, b: P, out: &mut Vec<P>) {
    out.clear();
    let n = subject.len();
    if n == 0 {
        return;
    }
    let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
    let side = |p: &P| ex * (p[1] - a[1]) - ey * (p[0] - a[0]);
    let mut prev = subject[n - 1];
    let mut sp = side(&prev);
    for &cur in subject {
        let sc = side(&cur);
        if sc >= 0.0 {
            if sp < 0.0 {
                let t = sp / (sp - sc);
                out.push([
                    prev[0] + t * (cur[0] - prev[0]),
                    prev[1] + t * (cur[1] - prev[1]),
                ]);
            }
            out.push(cur);
        } else if sp >= 0.0 {
            let t = sp / (sp - sc);
            out.push([
                prev[0] + t * (cur[0] - prev[0]),
                prev[1] + t * (cur[1] - prev[1]),
            ]);
        }
        prev = cur;
        sp = sc;
    }
}

fn shoelace(vs: &[P]) -> f64 {
    let n = vs.len();
    if n < 3 {
        return 0.0;
    }
    let mut s = 0.0;
    for i in 0..n {
        let a = vs[i];
        let b = vs[(i + 1) % n];
        s += a[0] * b[1] - a[1] * b[0];
    }
    0.5 * s
}

/// Area of (convex) `subject` ∩ (convex, counter-clockwise) `clipper`.
fn convex_intersection_area(subject: Vec<P>, clipper: &[P]) -> f64 {
    let mut cur = subject;
    let mut tmp = Vec::with_capacity(cur.len() + clipper.len());
    let m = clipper.len();
    for i in 0..m {
        clip_half_plane(&cur, clipper[i], clipper[(i + 1) % m], &mut tmp);
        std::mem::swap(&mut cur, &mut tmp);
        if cur.is_empty() {
            return 0.0;
        }
    }
    shoelace(&cur)
}

/// The object's vertices in the table frame, computed here from the pose.
fn world_vertices(shape: &ConvexPolygon, q: &Pose2) -> Vec<P> {
    let (s, c) = q.yaw.sin_cos();
    shape
        .vertices()
        .iter()
        .map(|v| [q.x + c * v.x - s * v.y, q.y + s * v.x + c * v.y])
        .collect()
}

/// `(lower, upper)` reference values of `A_int`: the object intersected with the inscribed
/// and with the circumscribed capsule polygon, `lower ≤ A_int ≤ upper` up to rounding.
///
/// Everything is expressed relative to the object's first vertex so that the shoelace sums
/// small products (the clipped polygon lies inside the object).
fn reference_area(shape: &ConvexPolygon, sweep: &Sweep, q: &Pose2) -> (f64, f64) {
    let wv = world_vertices(shape, q);
    let origin = wv[0];
    let local: Vec<P> = wv
        .iter()
        .map(|v| [v[0] - origin[0], v[1] - origin[1]])
        .collect();
    let (s, f) = (sweep.start(), sweep.end());
    let (s, f) = ([s.x, s.y], [f.x, f.y]);
    let r = sweep.radius();
    let lower = convex_intersection_area(capsule_polygon(s, f, r, ARC_N, false, origin), &local);
    let upper = convex_intersection_area(capsule_polygon(s, f, r, ARC_N, true, origin), &local);
    (lower, upper)
}

/// Analytic bounds on the discretisation error of [`reference_area`], for `n` vertices
/// per half-arc (δ = π / n), whatever the object:
///
/// - The inscribed polygon misses 2n circular segments of angle δ, each of area
///   `r²/2 (δ − sin δ) ≤ r² δ³ / 12`, so `A_int − lower ≤ n r² δ³ / 6 = π³ r² / (6 n²)`.
/// - The circumscribed polygon adds, per half-arc, n tangent pieces of area
///   `r² (tan(δ/2) − δ/2) ≤ 1.01 · r² (δ/2)³ / 3` each (δ < 0.1), so
///   `upper − A_int ≤ 1.01 · π³ r² / (12 n²)`.
///
/// For n = 20 000 and r = 5 cm: 3.2e-11 m² and 1.6e-11 m².
fn discretisation_bounds(r: f64, n: usize) -> (f64, f64) {
    let n2 = (n * n) as f64;
    (
        PI.powi(3) * r * r / (6.0 * n2),
        1.01 * PI.powi(3) * r * r / (12.0 * n2),
    )
}

/// Distance from `p` to the segment `a`–`b`, written here independently.
fn seg_dist(p: P, a: P, b: P) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let (wx, wy) = (p[0] - a[0], p[1] - a[1]);
    let l2 = dx * dx + dy * dy;
    let t = if l2 > 0.0 {
        ((wx * dx + wy * dy) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (wx - t * dx).hypot(wy - t * dy)
}

// ---------------------------------------------------------------------------------------
// Strategies.
// ---------------------------------------------------------------------------------------

/// A rectangle (centred) or a random convex polygon: `k` points in angular order on an
/// ellipse of random size, aspect and orientation, with the origin moved off the centre
/// (possibly outside the polygon).
fn shape_strategy() -> impl Strategy<Value = ConvexPolygon> {
    let rect =
        (0.01f64..0.4, 0.01f64..0.4).prop_map(|(l, w)| ConvexPolygon::rectangle(l, w).unwrap());
    let poly = (
        prop::collection::vec(0.2f64..1.0, 3..10),
        0.0f64..TAU,
        0.02f64..0.2,
        0.3f64..1.0,
        0.0f64..TAU,
        (-0.7f64..0.7, -0.7f64..0.7),
    )
        .prop_map(|(gaps, phase, radius, aspect, rot, (ox, oy))| {
            let total: f64 = gaps.iter().sum();
            let (sr, cr) = rot.sin_cos();
            let mut acc = 0.0;
            let verts = gaps
                .iter()
                .map(|g| {
                    let a = phase + TAU * acc / total;
                    acc += g;
                    let (x, y) = (radius * a.cos(), radius * aspect * a.sin());
                    Point2::new(cr * x - sr * y - ox * radius, sr * x + cr * y - oy * radius)
                })
                .collect();
            ConvexPolygon::new(verts).unwrap()
        });
    prop_oneof![rect, poly]
}

/// A sweep somewhere on a 1 m table: length 0 (a disc), short, or up to 1 m; radius
/// 1 mm – 5 cm.
fn sweep_strategy() -> impl Strategy<Value = Sweep> {
    (
        (0.0f64..1.0, 0.0f64..1.0),
        0.0f64..TAU,
        prop_oneof![Just(0.0), 0.0f64..0.05, 0.0f64..1.0],
        0.001f64..0.05,
    )
        .prop_map(|((sx, sy), heading, l, r)| {
            let s = Point2::new(sx, sy);
            let f = s + l * Vector2::new(heading.cos(), heading.sin());
            Sweep::new(s, f, r).unwrap()
        })
}

/// A shape, a sweep and a pose near the sweep: the object's origin at a parameter
/// `t ∈ [−0.3, 1.3]` along the segment and a lateral offset within 1.2 (ρ + r), any yaw.
fn case_strategy() -> impl Strategy<Value = (ConvexPolygon, Sweep, Pose2)> {
    (
        shape_strategy(),
        sweep_strategy(),
        -0.3f64..1.3,
        -1.2f64..1.2,
        0.0f64..TAU,
    )
        .prop_map(|(shape, sweep, t, lat, yaw)| {
            let reach = shape.bounding_radius() + sweep.radius();
            let d = sweep.direction();
            let n = Vector2::new(-d.y, d.x);
            let p = sweep.start() + t * (sweep.end() - sweep.start()) + lat * reach * n;
            let pose = Pose2::new(p.x, p.y, yaw).unwrap();
            (shape, sweep, pose)
        })
}

fn rigid_motion(theta: f64, t: (f64, f64), p: Point2) -> Point2 {
    let (s, c) = theta.sin_cos();
    Point2::new(c * p.x - s * p.y + t.0, s * p.x + c * p.y + t.1)
}

// ---------------------------------------------------------------------------------------
// A_int.
// ---------------------------------------------------------------------------------------

/// The worst `|A_int − extrapolated reference|` seen so far (f64 bits), printed with
/// `--nocapture` when it grows.
static WORST_AREA_ERROR: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

fn check_against_reference(shape: &ConvexPolygon, sweep: &Sweep, pose: &Pose2) {
    let a = intersected_area(shape, sweep, pose);
    let (lower, upper) = reference_area(shape, sweep, pose);
    let (bl, bu) = discretisation_bounds(sweep.radius(), ARC_N);
    // The inscribed polygon misses twice what the circumscribed one adds (r² δ³ / 12 per
    // chord against r² δ³ / 24 per tangent piece), so (lower + 2 upper) / 3 cancels the
    // leading discretisation error of both.
    let extrapolated = (lower + 2.0 * upper) / 3.0;
    let err = (a - extrapolated).abs();
    let prev = WORST_AREA_ERROR.fetch_max(err.to_bits(), std::sync::atomic::Ordering::Relaxed);
    if err.to_bits() > prev {
        eprintln!("A_int: worst |A_int - extrapolated reference| so far {err:e} m^2");
    }
    assert!(
        err <= EXTRAPOLATED_TOL,
        "A_int {a:e} vs extrapolated reference {extrapolated:e}: {err:e} m^2; {sweep:?} {pose:?} {:?}",
        shape.vertices()
    );
    let tol = EXTRAPOLATED_TOL;
    assert!(
        a >= lower - tol && a <= lower + bl + tol,
        "A_int {a:e} vs inscribed reference {lower:e} (bound {bl:e}); {sweep:?} {pose:?} {:?}",
        shape.vertices()
    );
    assert!(
        a <= upper + tol && a >= upper - bu - tol,
        "A_int {a:e} vs circumscribed reference {upper:e} (bound {bu:e}); {sweep:?} {pose:?} {:?}",
        shape.vertices()
    );
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(reference_cases()))]

    /// `A_int` agrees with the fine-polygon reference within 2e-15 m² plus the stated
    /// discretisation bound, on both sides, and with the extrapolated reference
    /// `(lower + 2 upper) / 3` within 2e-15 m².
    #[test]
    fn area_matches_fine_polygon_reference((shape, sweep, pose) in case_strategy()) {
        check_against_reference(&shape, &sweep, &pose);
    }

    /// The same, for rectangles only, at poses that straddle the sweep's end caps (where
    /// the arcs matter most).
    #[test]
    fn rectangle_area_matches_reference_at_the_caps(
        (l, w) in (0.01f64..0.4, 0.01f64..0.4),
        sweep in sweep_strategy(),
        end in prop::bool::ANY,
        (u, v) in (-1.0f64..1.0, -1.0f64..1.0),
        yaw in 0.0f64..TAU,
    ) {
        let shape = ConvexPolygon::rectangle(l, w).unwrap();
        let c = if end { sweep.end() } else { sweep.start() };
        let reach = shape.bounding_radius() + sweep.radius();
        let pose = Pose2::new(c.x + u * reach, c.y + v * reach, yaw).unwrap();
        check_against_reference(&shape, &sweep, &pose);
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// `0 ≤ A_int ≤ min(area(Q), 2 r L + π r²)`. The upper bound is allowed a few ulps
    /// (4 ε relative): `2 r L + π r²` rounds differently depending on how it is written
    /// (`π · (r · r)` in the kernel, `(π · r) · r` here), and a fully covered capsule
    /// returns the kernel's value.
    #[test]
    fn area_is_bounded((shape, sweep, pose) in case_strategy()) {
        let a = intersected_area(&shape, &sweep, &pose);
        let r = sweep.radius();
        let capsule = 2.0 * r * sweep.length() + PI * r * r;
        let upper = shape.area().min(capsule);
        prop_assert!(a.is_finite());
        prop_assert!(a >= 0.0, "{a}");
        prop_assert!(
            a <= upper * (1.0 + 4.0 * f64::EPSILON),
            "{a} > min({}, {capsule})", shape.area()
        );
    }

    /// A rigid motion applied to the sweep and to the pose together leaves `A_int`
    /// unchanged, to 1e-12 relative (with an absolute floor of 1e-16 m², the rounding of a
    /// table-frame coordinate times a perimeter, for grazing intersections).
    #[test]
    fn area_is_rigid_motion_invariant(
        (shape, sweep, pose) in case_strategy(),
        theta in 0.0f64..TAU,
        t in (-2.0f64..2.0, -2.0f64..2.0),
    ) {
        let a = intersected_area(&shape, &sweep, &pose);
        let s2 = rigid_motion(theta, t, sweep.start());
        let f2 = rigid_motion(theta, t, sweep.end());
        let sweep2 = Sweep::new(s2, f2, sweep.radius()).unwrap();
        let p2 = rigid_motion(theta, t, pose.position());
        let pose2 = Pose2::new(p2.x, p2.y, pose.yaw + theta).unwrap();
        let b = intersected_area(&shape, &sweep2, &pose2);
        prop_assert!(
            (a - b).abs() <= 1e-12 * a.max(b) + 1e-16,
            "{a:e} vs {b:e} (diff {:e})", (a - b).abs()
        );
    }

    /// `A_int == 0` exactly when parry finds no intersection, away from tangency: only
    /// cases with a separation distance > 1e-9 m or a penetration depth > 1e-9 m count.
    ///
    /// "Zero" allows rounding noise of `16 ε r²` (≈ 1e-19 m² at r = 12.5 mm): the kernel
    /// returns values like 5.4e-20 m² for polygons millimetres away from the capsule (the
    /// sum of arc sectors of a clipped piece that lies outside the cap's disc does not
    /// cancel exactly); see `disjoint_area_rounding_noise` below.
    #[test]
    fn area_zero_iff_parry_disjoint((shape, sweep, pose) in case_strategy()) {
        let a = intersected_area(&shape, &sweep, &pose);
        let capsule = sweep.to_parry();
        let id = Isometry::identity();
        let iso = pose.to_isometry();
        let hit = query::intersection_test(&id, &capsule, &iso, shape.parry()).unwrap();
        let dist = query::distance(&id, &capsule, &iso, shape.parry()).unwrap();
        let contact = query::contact(&id, &capsule, &iso, shape.parry(), 0.0).unwrap();
        let penetration = contact.map_or(0.0, |c| -c.dist);
        if dist > 1e-9 {
            let r = sweep.radius();
            prop_assert!(!hit);
            prop_assert!(
                a <= 16.0 * f64::EPSILON * r * r,
                "A_int = {:e} but parry distance {:e}", a, dist
            );
        } else if penetration > 1e-9 {
            prop_assert!(hit);
            prop_assert!(a > 0.0, "parry penetration {:e} but A_int = 0", penetration);
        }
    }

    /// Penetration depth (Eq. 5): `0 ≤ d ≤ ρ`; `d = ρ` when the centre is within r of the
    /// segment; `d = 0` when farther than ρ + r; `d = ρ + r − dist` in between.
    #[test]
    fn penetration_depth_bounds(
        sweep in sweep_strategy(),
        rho in 0.01f64..0.3,
        (t, lat) in (-0.5f64..1.5, -1.3f64..1.3),
    ) {
        let r = sweep.radius();
        let d = sweep.direction();
        let n = Vector2::new(-d.y, d.x);
        let c = sweep.start() + t * (sweep.end() - sweep.start()) + lat * (rho + r) * n;
        let depth = penetration_depth(rho, &sweep, &c);
        let (s, f) = (sweep.start(), sweep.end());
        let dist = seg_dist([c.x, c.y], [s.x, s.y], [f.x, f.y]);
        prop_assert!((0.0..=rho).contains(&depth), "{depth} not in [0, {rho}]");
        let tol = 1e-12;
        if dist <= r - tol {
            prop_assert_eq!(depth, rho);
        } else if dist >= rho + r + tol {
            prop_assert_eq!(depth, 0.0);
        } else {
            let expect = (rho + r - dist).clamp(0.0, rho);
            prop_assert!((depth - expect).abs() <= tol, "{depth} vs {expect}");
        }
        // A disc at the centre itself: full depth.
        let disc = Sweep::disc(c, r).unwrap();
        prop_assert_eq!(penetration_depth(rho, &disc, &c), rho);
    }
}

/// A case found by `area_zero_iff_parry_disjoint`: the rectangle is 7.9 mm from the
/// capsule, once gave `A_int` = 2⁻⁶⁴ ≈ 5.4e-20 m² of rounding noise
/// instead of the exact zero of a disjoint pair.
/// The kernel snaps such rounding noise to an exact 0.
#[test]
fn disjoint_area_is_exactly_zero() {
    let shape =
        ConvexPolygon::rectangle(2.0 * 0.13025558228997944, 2.0 * 0.04761044200846705).unwrap();
    let sweep = Sweep::new(
        Point2::new(0.0, 0.9402149852617038),
        Point2::new(-0.014589400133340286, 1.6338222582524065),
        0.02129489195324856,
    )
    .unwrap();
    let pose = Pose2::new(0.11666840833704642, 1.6765084699278892, 6.007072794703047).unwrap();
    let id = Isometry::identity();
    let dist = query::distance(&id, &sweep.to_parry(), &pose.to_isometry(), shape.parry()).unwrap();
    assert!(dist > 7e-3, "{dist}");
    assert_eq!(intersected_area(&shape, &sweep, &pose), 0.0);
}

// ---------------------------------------------------------------------------------------
// A_max.
// ---------------------------------------------------------------------------------------

/// `A_int` with the object's centroid at `(u, v)` and yaw `yaw`, in the frame of a sweep
/// from (0, 0) to (L, 0).
fn area_at_centroid(shape: &ConvexPolygon, sweep: &Sweep, yaw: f64, u: f64, v: f64) -> f64 {
    let g = shape.centroid();
    let (s, c) = yaw.sin_cos();
    let x = u - (c * g.x - s * g.y);
    let y = v - (s * g.x + c * g.y);
    intersected_area(shape, sweep, &Pose2 { x, y, yaw })
}

/// Brute-force maximum of `A_int` over poses: a grid over yaw in [0, π) (the capsule is
/// point-symmetric) and over the centroid's position in the box where the object can touch
/// the capsule, then a compass search in (yaw, u, v) from each of the best eight grid
/// poses. (The maximum can sit on a sharp ridge, e.g. a triangle's edge flush with the
/// capsule's flat side, which a grid alone misses by about 1%.)
fn brute_force_max(shape: &ConvexPolygon, sweep: &Sweep) -> f64 {
    let l = sweep.length();
    let r = sweep.radius();
    let g = shape.centroid();
    let rc = shape
        .vertices()
        .iter()
        .map(|v| (v - g).norm())
        .fold(0.0, f64::max);
    let reach = rc + r;
    let (ny, nu, nv) = (48usize, 25usize, 25usize);
    let mut cands: Vec<(f64, f64, f64, f64)> = Vec::new();
    for iy in 0..ny {
        let yaw = PI * iy as f64 / ny as f64;
        for iu in 0..nu {
            let u = -reach + (l + 2.0 * reach) * iu as f64 / (nu - 1) as f64;
            for iv in 0..nv {
                let v = -reach + 2.0 * reach * iv as f64 / (nv - 1) as f64;
                cands.push((area_at_centroid(shape, sweep, yaw, u, v), yaw, u, v));
            }
        }
    }
    cands.sort_by(|a, b| b.0.total_cmp(&a.0));
    let mut best = cands[0].0;
    for &(a0, y0, u0, v0) in cands.iter().take(8) {
        let (mut a, mut p) = (a0, [y0, u0, v0]);
        // Steps: yaw in radians, translation in metres (yaw step × rc ≈ translation step).
        let mut step = 0.25 * reach;
        while step > 1e-7 * reach {
            let mut moved = false;
            for k in 0..6 {
                let mut q = p;
                let sgn = if k % 2 == 0 { 1.0 } else { -1.0 };
                q[k / 2] += sgn * if k < 2 { step / rc } else { step };
                let aq = area_at_centroid(shape, sweep, q[0], q[1], q[2]);
                if aq > a {
                    (a, p, moved) = (aq, q, true);
                    break;
                }
            }
            if !moved {
                step *= 0.5;
            }
        }
        best = best.max(a);
    }
    best
}

fn check_a_max(name: &str, shape: &ConvexPolygon, length: f64, r: f64) {
    // The sweep frame itself: A_max is rigid-invariant.
    let sweep = Sweep::new(Point2::origin(), Point2::new(length, 0.0), r).unwrap();
    let a_max = max_sweepable_area(shape, &sweep);
    let brute = brute_force_max(shape, &sweep);
    let upper = shape.area().min(2.0 * r * length + PI * r * r);
    eprintln!(
        "{name}, L = {length}, r = {r}: A_max / brute force - 1 = {:e}",
        a_max / brute - 1.0
    );
    // Measured: A_max / brute − 1 ≥ −1.5e-6 over these cases (the pentagon at L = 1,
    // r = 5 cm; the others agree to 1e-7 or better).
    assert!(
        a_max >= (1.0 - 3e-6) * brute,
        "{name}, L = {length}: A_max {a_max:e} < (1 − 3e-6) × brute force {brute:e}"
    );
    assert!(
        a_max <= upper + 1e-15,
        "{name}, L = {length}: A_max {a_max:e} > upper bound {upper:e}"
    );
    // A_max is the area at some pose, so it cannot exceed the true maximum, and the
    // refined brute force finds that maximum: A_max exceeds it by 2e-15 relative at most
    // (rounding; measured).
    assert!(
        a_max <= brute * (1.0 + 1e-14) + 1e-15,
        "{name}, L = {length}: A_max {a_max:e} well above brute force {brute:e}"
    );
    // Moving the sweep does not change A_max.
    let moved = Sweep::new(
        Point2::new(0.3, -0.2),
        Point2::new(0.3, -0.2) + length * Vector2::new(0.6, 0.8),
        r,
    )
    .unwrap();
    let a2 = max_sweepable_area(shape, &moved);
    assert!(
        (a2 - a_max).abs() <= 1e-6 * a_max,
        "{name}, L = {length}: A_max not rigid-invariant: {a_max:e} vs {a2:e}"
    );
}

#[test]
fn a_max_rectangle_paper_tip() {
    let rect = ConvexPolygon::rectangle(0.25, 0.15).unwrap();
    for l in [0.0, 0.05, 0.2, 1.0] {
        check_a_max("rectangle 0.25 × 0.15", &rect, l, 0.0125);
    }
}

#[test]
fn a_max_triangle() {
    let tri = ConvexPolygon::new(vec![
        Point2::new(0.0, 0.0),
        Point2::new(0.12, 0.0),
        Point2::new(0.02, 0.05),
    ])
    .unwrap();
    for (l, r) in [(0.0, 0.0125), (0.05, 0.0125), (0.2, 0.02), (0.6, 0.03)] {
        check_a_max("triangle", &tri, l, r);
    }
}

#[test]
fn a_max_off_centre_pentagon() {
    // An irregular pentagon whose origin is far from its centroid.
    let pent = ConvexPolygon::new(vec![
        Point2::new(0.05, 0.02),
        Point2::new(0.17, 0.00),
        Point2::new(0.21, 0.07),
        Point2::new(0.13, 0.13),
        Point2::new(0.04, 0.09),
    ])
    .unwrap();
    assert!(pent.centroid().coords.norm() > 0.1);
    for (l, r) in [(0.0, 0.0125), (0.05, 0.0125), (0.2, 0.0125), (1.0, 0.05)] {
        check_a_max("pentagon", &pent, l, r);
    }
}

// ---------------------------------------------------------------------------------------
// Contact likelihood (Eq. 15).
// ---------------------------------------------------------------------------------------

/// ln of Eq. 15, computed directly in the table frame: for each face (taken from the
/// posed vertices), the distance from the point to the segment and the angle between the
/// measured normal and the outward normal, each under a normalised Gaussian; the maximum
/// over faces. Logs, so that it is comparable far from the object.
fn direct_log_likelihood(
    shape: &ConvexPolygon,
    q: &Pose2,
    point: Point2,
    normal: Option<Vector2>,
    sp: f64,
    sn: f64,
) -> f64 {
    let ln_gauss = |x: f64, s: f64| -0.5 * (x / s) * (x / s) - (s * (2.0 * PI).sqrt()).ln();
    let wv = world_vertices(shape, q);
    let m = wv.len();
    (0..m)
        .map(|i| {
            let (a, b) = (wv[i], wv[(i + 1) % m]);
            let dist = seg_dist([point.x, point.y], a, b);
            let mut ll = ln_gauss(dist, sp);
            if let Some(nm) = normal {
                // Outward normal of a counter-clockwise edge: the edge direction turned
                // clockwise.
                let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
                let (ox, oy) = (ey, -ex);
                let ang = (nm.x * oy - nm.y * ox).atan2(nm.x * ox + nm.y * oy);
                ll += ln_gauss(ang, sn);
            }
            ll
        })
        .fold(f64::NEG_INFINITY, f64::max)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// `ContactModel::log_likelihood` equals the direct formula, and `likelihood` its
    /// exponential, for points near and far from the object, with and without a normal.
    #[test]
    fn contact_likelihood_matches_direct_formula(
        shape in shape_strategy(),
        (x, y, yaw) in (0.0f64..1.0, 0.0f64..1.0, -10.0f64..10.0),
        (pr, pa) in (0.0f64..1.5, 0.0f64..TAU),
        far in prop::bool::weighted(0.2),
        normal in prop::option::of(0.0f64..TAU),
        (sp, sn) in (0.001f64..0.02, 0.02f64..0.3),
    ) {
        let q = Pose2::new(x, y, yaw).unwrap();
        let scale = if far { 1000.0 } else { shape.bounding_radius() };
        let point = Point2::new(x + pr * scale * pa.cos(), y + pr * scale * pa.sin());
        let nvec = normal.map(|a| Vector2::new(a.cos(), a.sin()));
        let contact = Contact::new(point, nvec.map(|v| 3.0 * v)).unwrap();
        let model = ContactModel::new(sp, sn).unwrap();
        let ll = model.log_likelihood(&shape, &q, &contact);
        let expect = direct_log_likelihood(&shape, &q, point, nvec, sp, sn);
        prop_assert!(ll.is_finite(), "{ll}");
        prop_assert!(
            (ll - expect).abs() <= 1e-9 * expect.abs().max(1.0),
            "{ll} vs {expect}"
        );
        let lik = model.likelihood(&shape, &q, &contact);
        prop_assert!(lik.is_finite() && lik >= 0.0);
        if expect > -700.0 {
            let e = expect.exp();
            prop_assert!((lik - e).abs() <= 1e-9 * e, "{lik} vs {e}");
        }
    }
}

#[test]
fn contact_likelihood_far_away_is_finite() {
    let rect = ConvexPolygon::rectangle(0.25, 0.15).unwrap();
    let q = Pose2::new(0.62, 0.41, 0.7).unwrap();
    let m = ContactModel::PAPER;
    for d in [10.0, 1e3, 1e6, 1e9] {
        for normal in [None, Some(Vector2::new(-1.0, 0.2))] {
            let c = Contact::new(Point2::new(0.62 + d, 0.41 - d), normal).unwrap();
            let ll = m.log_likelihood(&rect, &q, &c);
            let expect =
                direct_log_likelihood(&rect, &q, c.point(), c.normal(), m.sigma_p(), m.sigma_n());
            assert!(ll.is_finite() && ll < -1e5, "d = {d}: {ll}");
            assert!(
                (ll - expect).abs() <= 1e-9 * expect.abs(),
                "{ll} vs {expect}"
            );
            assert_eq!(m.likelihood(&rect, &q, &c), 0.0);
        }
    }
}
