//! Where a guarded sweep would stop against one hypothesis of the object: the time of
//! impact of the spherical tip moving along the sweep.
//!
//! The expected information gain (Eq. 2) needs, for every particle, the outcome the sweep
//! would have if that particle were the truth. The tip (a disc of radius r) moving along the
//! sweep first touches the object where its centre enters the polygon inflated by r. The
//! analytic form here ray-casts the centre against the inflated polygon: each face offset by
//! r along its outward normal and each vertex's circle of radius r. It agrees with parry's
//! shape cast to rounding (tested), and costs a few tens of nanoseconds per particle. The
//! expected information gain (Eq. 2) runs it batched over blocks of particles
//! (`impact_codes`, crate-internal), with the same arithmetic and bit-identical results.

use parry2d_f64::query::{cast_shapes, ShapeCastOptions};
use parry2d_f64::shape::Ball;

use crate::geometry::polygon::signed_distance_to_faces;
use crate::geometry::{ConvexPolygon, Face, Sweep};
use crate::math::{Real, Vector2};

/// The outcome a guarded sweep would have against one pose of the object.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Impact {
    /// The tip already touches the object at the start: the robot reports it blocked.
    Blocked,
    /// The tip first touches the object after travelling this distance (metres).
    Contact(Real),
    /// The sweep runs its whole length without contact.
    Free,
}

/// How the time of impact is computed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ImpactMethod {
    /// Ray cast of the tip's centre against the polygon inflated by the tip radius (exact,
    /// fast).
    #[default]
    Analytic,
    /// parry's `cast_shapes` of a ball against the polygon (the reference).
    Parry,
}

/// Outcome code of the batched kernel ([`PreparedSweep::impact_codes`]): the tip is
/// blocked at the start.
pub(crate) const CODE_BLOCKED: Real = -1.0;
/// Outcome code of the batched kernel: the sweep runs free. Any other code is the
/// distance travelled to the contact, in `[0, length]`.
pub(crate) const CODE_FREE: Real = Real::INFINITY;

/// Poses per call of the batched kernel ([`PreparedSweep::impact_codes`]): its per-pose
/// state stays on the stack.
pub(crate) const LANES: usize = 64;

/// Per-pose working arrays of the batched kernel, kept by the caller across calls so
/// that they are not initialised at every call.
pub(crate) struct KernelScratch {
    ox: [Real; LANES],
    oy: [Real; LANES],
    vx: [Real; LANES],
    vy: [Real; LANES],
    px: [Real; LANES],
    py: [Real; LANES],
    acc: [Real; LANES],
    pack: [u8; LANES],
    blocked: [bool; LANES],
}

impl KernelScratch {
    /// Zeroed arrays.
    pub(crate) fn new() -> Self {
        Self {
            ox: [0.0; LANES],
            oy: [0.0; LANES],
            vx: [0.0; LANES],
            vy: [0.0; LANES],
            px: [0.0; LANES],
            py: [0.0; LANES],
            acc: [0.0; LANES],
            pack: [0; LANES],
            blocked: [false; LANES],
        }
    }
}

/// One face of the polygon, unpacked into plain numbers for the batched kernel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct FaceConsts {
    ax: Real,
    ay: Real,
    nx: Real,
    ny: Real,
    dx: Real,
    dy: Real,
    len: Real,
}

impl FaceConsts {
    /// The faces of a polygon, unpacked.
    pub(crate) fn table(faces: &[Face]) -> Vec<FaceConsts> {
        faces
            .iter()
            .map(|f| FaceConsts {
                ax: f.a.x,
                ay: f.a.y,
                nx: f.normal.x,
                ny: f.normal.y,
                dx: f.direction.x,
                dy: f.direction.y,
                len: f.length,
            })
            .collect()
    }
}

/// A sweep prepared for many impact queries: start, unit direction and length.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PreparedSweep {
    sx: Real,
    sy: Real,
    ux: Real,
    uy: Real,
    length: Real,
    radius: Real,
    block_reach2: Real,
    sweep: Sweep,
}

impl PreparedSweep {
    /// Prepares `sweep`.
    pub fn new(sweep: &Sweep) -> Self {
        let u = sweep.direction();
        Self {
            sx: sweep.start().x,
            sy: sweep.start().y,
            ux: u.x,
            uy: u.y,
            length: sweep.length(),
            radius: sweep.radius(),
            block_reach2: Real::INFINITY,
            sweep: *sweep,
        }
    }

    /// Prepares `sweep` for queries against `shape`: starts farther than ρ + r from a
    /// pose's centre skip the blocked test.
    pub fn for_shape(sweep: &Sweep, shape: &ConvexPolygon) -> Self {
        let reach = shape.bounding_radius() + sweep.radius();
        Self {
            block_reach2: reach * reach * (1.0 + 1e-9),
            ..Self::new(sweep)
        }
    }

    /// The sweep's length, metres.
    pub fn length(&self) -> Real {
        self.length
    }

    /// The outcome of the sweep against `shape` at the pose `(x, y)` with `cos(yaw)`,
    /// `sin(yaw)`, computed by `method`.
    #[inline]
    pub fn impact(
        &self,
        shape: &ConvexPolygon,
        method: ImpactMethod,
        (x, y, c, s): (Real, Real, Real, Real),
    ) -> Impact {
        match method {
            ImpactMethod::Analytic => self.impact_analytic(shape.faces(), (x, y, c, s)),
            ImpactMethod::Parry => self.impact_parry(shape, (x, y, c, s)),
        }
    }

    /// The analytic time of impact (see the module docs).
    #[inline]
    pub fn impact_analytic(
        &self,
        faces: &[Face],
        (x, y, c, s): (Real, Real, Real, Real),
    ) -> Impact {
        // Start and direction in the object frame.
        let dx = self.sx - x;
        let dy = self.sy - y;
        let ox = c * dx + s * dy;
        let oy = -s * dx + c * dy;
        let vx = c * self.ux + s * self.uy;
        let vy = -s * self.ux + c * self.uy;
        let r = self.radius;
        // Blocked: the start disc touches the polygon (signed distance ≤ r); impossible
        // beyond ρ + r of the centre.
        if ox * ox + oy * oy <= self.block_reach2 && signed_distance_to_faces(faces, ox, oy) <= r {
            return Impact::Blocked;
        }
        if self.length <= 0.0 {
            return Impact::Free;
        }
        // A hit of an offset face with the ray moving against its normal is the entry into
        // the inflated (convex) polygon: return it at once.
        for f in faces {
            let dn = vx * f.normal.x + vy * f.normal.y;
            if dn >= 0.0 {
                continue;
            }
            let wx = ox - f.a.x;
            let wy = oy - f.a.y;
            let h = wx * f.normal.x + wy * f.normal.y;
            if h <= r {
                continue;
            }
            let t = (h - r) / -dn;
            if t > self.length {
                continue;
            }
            let along = (wx + t * vx) * f.direction.x + (wy + t * vy) * f.direction.y;
            if (0.0..=f.length).contains(&along) {
                return Impact::Contact(t);
            }
        }
        // Otherwise the entry, if any, is on a vertex's circle.
        let mut best = Real::INFINITY;
        for f in faces {
            let wx = ox - f.a.x;
            let wy = oy - f.a.y;
            // |w + t v|² = r², with |v| = 1: t² + 2 b t + c = 0.
            let b = wx * vx + wy * vy;
            if b >= 0.0 {
                continue; // moving away from this vertex
            }
            let cc = wx * wx + wy * wy - r * r;
            let disc = b * b - cc;
            if disc < 0.0 {
                continue;
            }
            let t = -b - disc.sqrt();
            if t >= 0.0 && t < best {
                best = t;
            }
        }
        if best <= self.length {
            Impact::Contact(best)
        } else {
            Impact::Free
        }
    }

    /// The analytic time of impact of up to [`LANES`] poses (structure of arrays: `x`,
    /// `y`, `cos(yaw)`, `sin(yaw)`) as outcome codes in `out`: [`CODE_BLOCKED`],
    /// [`CODE_FREE`] or the contact distance. Only the first `out.len()` poses are read;
    /// the inputs must be at least that long, and `out` at most [`LANES`] long.
    ///
    /// The same arithmetic as [`impact_analytic`](Self::impact_analytic), bit-identical
    /// (tested), organised for many poses: the face hits are evaluated for every face
    /// without early exits, face by face over all poses, so that the loop has no
    /// data-dependent branches and is vectorised; the first face hit in face order is
    /// kept (a ray enters a convex set once, so there is at most one). The blocked test
    /// runs only on the poses whose centre lies within ρ + r of the start, and the vertex
    /// circles only on the poses neither blocked nor hit on a face, each set packed first.
    pub(crate) fn impact_codes(
        &self,
        faces: &[FaceConsts],
        (x, y, c, s): (&[Real], &[Real], &[Real], &[Real]),
        out: &mut [Real],
        scratch: &mut KernelScratch,
    ) {
        let n = out.len().min(LANES);
        let (x, y, c, s) = (&x[..n], &y[..n], &c[..n], &s[..n]);
        let (sx, sy, ux, uy) = (self.sx, self.sy, self.ux, self.uy);
        let r = self.radius;
        let length = self.length;
        let r2 = r * r;
        let KernelScratch {
            ox,
            oy,
            vx,
            vy,
            px,
            py,
            acc,
            pack,
            blocked,
        } = scratch;
        // Start and direction in each pose's object frame, and the poses whose centre
        // lies within ρ + r of the start (the only ones that can be blocked), packed.
        let reach2 = self.block_reach2;
        for i in 0..n {
            let (c, s) = (c[i], s[i]);
            let dx = sx - x[i];
            let dy = sy - y[i];
            ox[i] = c * dx + s * dy;
            oy[i] = -s * dx + c * dy;
            vx[i] = c * ux + s * uy;
            vy[i] = -s * ux + c * uy;
        }
        let mut packed = 0;
        for i in 0..n {
            blocked[i] = false;
            pack[packed] = i as u8;
            packed += usize::from(ox[i] * ox[i] + oy[i] * oy[i] <= reach2);
        }
        let (ox, oy, vx, vy) = (&ox[..n], &oy[..n], &vx[..n], &vy[..n]);
        // Blocked test (`signed_distance_to_faces(..) <= r`) of the packed poses: the least
        // squared distance to a face the start lies outside of, or NOT_OUTSIDE if it lies
        // inside every face line.
        const NOT_OUTSIDE: Real = -1.0;
        for (k, &i) in pack[..packed].iter().enumerate() {
            px[k] = ox[usize::from(i)];
            py[k] = oy[usize::from(i)];
            acc[k] = NOT_OUTSIDE;
        }
        {
            let (px, py, min_d2s) = (&px[..packed], &py[..packed], &mut acc[..packed]);
            for f in faces {
                for k in 0..packed {
                    let wx = px[k] - f.ax;
                    let wy = py[k] - f.ay;
                    let h = wx * f.nx + wy * f.ny;
                    let p = (wx * f.dx + wy * f.dy).clamp(0.0, f.len);
                    let ex = wx - p * f.dx;
                    let ey = wy - p * f.dy;
                    let d2 = ex * ex + ey * ey;
                    let m = min_d2s[k];
                    min_d2s[k] = if (h > 0.0) & ((m < 0.0) | (d2 < m)) {
                        d2
                    } else {
                        m
                    };
                }
            }
            for (&i, &m) in pack[..packed].iter().zip(min_d2s.iter()) {
                blocked[usize::from(i)] = (m < 0.0) | (m.sqrt() <= r);
            }
        }
        let blocked = &blocked[..n];
        let out = &mut out[..n];
        if length <= 0.0 {
            for (o, &b) in out.iter_mut().zip(blocked) {
                *o = if b { CODE_BLOCKED } else { CODE_FREE };
            }
            return;
        }
        // The first face hit, for every pose: entry through a face offset by r.
        // (Faces in reverse order, each hit overwriting: the first hit in face order
        // stays.)
        let tfs = &mut acc[..n];
        tfs.fill(Real::INFINITY);
        for f in faces.iter().rev() {
            for i in 0..n {
                let (ox, oy, vx, vy) = (ox[i], oy[i], vx[i], vy[i]);
                let wx = ox - f.ax;
                let wy = oy - f.ay;
                let h = wx * f.nx + wy * f.ny;
                let dn = vx * f.nx + vy * f.ny;
                let t = (h - r) / -dn;
                let along = (wx + t * vx) * f.dx + (wy + t * vy) * f.dy;
                let tfi = tfs[i];
                let hit = (dn < 0.0) & (h > r) & (t <= length) & (along >= 0.0) & (along <= f.len);
                tfs[i] = if hit { t } else { tfi };
            }
        }
        for ((o, &b), &t) in out.iter_mut().zip(blocked).zip(tfs.iter()) {
            *o = if b { CODE_BLOCKED } else { t };
        }
        // The nearest vertex-circle hit (t² + 2 b t + c = 0) of the poses neither blocked
        // nor hit on a face. Few rays pass within r of a vertex: the root is taken (and
        // branched on) only for the circles the ray meets, a branch rarely taken.
        let mut packed = 0;
        for (i, &o) in out.iter().enumerate() {
            pack[packed] = i as u8;
            packed += usize::from(o == Real::INFINITY);
        }
        for &i in &pack[..packed] {
            let i = usize::from(i);
            let (ox, oy, vx, vy) = (ox[i], oy[i], vx[i], vy[i]);
            let mut best = Real::INFINITY;
            for f in faces {
                let wx = ox - f.ax;
                let wy = oy - f.ay;
                let b = wx * vx + wy * vy;
                let cc = wx * wx + wy * wy - r2;
                let disc = b * b - cc;
                if (b < 0.0) & (disc >= 0.0) {
                    let tc = -b - disc.sqrt();
                    if tc >= 0.0 && tc < best {
                        best = tc;
                    }
                }
            }
            out[i] = if best <= length { best } else { CODE_FREE };
        }
    }

    /// The time of impact from parry's shape cast of a ball against the polygon.
    pub fn impact_parry(
        &self,
        shape: &ConvexPolygon,
        (x, y, c, s): (Real, Real, Real, Real),
    ) -> Impact {
        let ball = Ball::new(self.radius);
        let tip = nalgebra::Isometry2::translation(self.sx, self.sy);
        let obj = nalgebra::Isometry2::from_parts(
            nalgebra::Translation2::new(x, y),
            nalgebra::UnitComplex::from_cos_sin_unchecked(c, s),
        );
        let vel = self.sweep.end() - self.sweep.start();
        let hit = cast_shapes(
            &tip,
            &vel,
            &ball,
            &obj,
            &Vector2::zeros(),
            shape.parry(),
            ShapeCastOptions {
                max_time_of_impact: 1.0,
                target_distance: 0.0,
                stop_at_penetration: true,
                compute_impact_geometry_on_penetration: false,
            },
        )
        .ok()
        .flatten();
        match hit {
            None => Impact::Free,
            Some(h) if h.time_of_impact <= 0.0 => Impact::Blocked,
            Some(h) => Impact::Contact(h.time_of_impact * self.length),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{Point2, Pose2};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn at(p: &Pose2) -> (Real, Real, Real, Real) {
        let (s, c) = p.yaw.sin_cos();
        (p.x, p.y, c, s)
    }

    #[test]
    fn face_vertex_blocked_and_free() {
        let shape = ConvexPolygon::rectangle(0.2, 0.1).unwrap();
        let q = Pose2::new(0.0, 0.0, 0.0).unwrap();
        let r = 0.01;
        // Straight at the +x face from x = 0.5: touches when the centre reaches 0.11.
        let sw = Sweep::new(Point2::new(0.5, 0.0), Point2::new(-0.5, 0.0), r).unwrap();
        let p = PreparedSweep::new(&sw);
        match p.impact(&shape, ImpactMethod::Analytic, at(&q)) {
            Impact::Contact(t) => assert!((t - 0.39).abs() < 1e-12, "{t}"),
            other => panic!("{other:?}"),
        }
        // Past the corner (0.1, 0.05) at y = 0.055: only the vertex's circle is met.
        let sw = Sweep::new(Point2::new(0.5, 0.055), Point2::new(-0.5, 0.055), r).unwrap();
        let p = PreparedSweep::new(&sw);
        let expect = 0.5 - (0.1 + (r * r - 0.005f64 * 0.005).sqrt());
        match p.impact(&shape, ImpactMethod::Analytic, at(&q)) {
            Impact::Contact(t) => assert!((t - expect).abs() < 1e-12, "{t} vs {expect}"),
            other => panic!("{other:?}"),
        }
        // Passing 1 mm clear of the corner: free.
        let sw = Sweep::new(Point2::new(0.5, 0.061), Point2::new(-0.5, 0.061), r).unwrap();
        assert_eq!(
            PreparedSweep::new(&sw).impact(&shape, ImpactMethod::Analytic, at(&q)),
            Impact::Free
        );
        // Stopping short of the face: free.
        let sw = Sweep::new(Point2::new(0.5, 0.0), Point2::new(0.2, 0.0), r).unwrap();
        assert_eq!(
            PreparedSweep::new(&sw).impact(&shape, ImpactMethod::Analytic, at(&q)),
            Impact::Free
        );
        // Starting inside, or touching: blocked.
        for s in [Point2::new(0.0, 0.0), Point2::new(0.105, 0.0)] {
            let sw = Sweep::new(s, Point2::new(0.5, 0.5), r).unwrap();
            assert_eq!(
                PreparedSweep::new(&sw).impact(&shape, ImpactMethod::Analytic, at(&q)),
                Impact::Blocked
            );
        }
    }

    #[test]
    fn batched_codes_are_bit_identical_to_the_per_pose_kernel() {
        let mut rng = ChaCha8Rng::seed_from_u64(13);
        let nine: Vec<Point2> = (0..9)
            .map(|k| {
                let a = k as Real * std::f64::consts::TAU / 9.0;
                Point2::new(0.09 * a.cos(), 0.07 * a.sin())
            })
            .collect();
        let shapes = [
            ConvexPolygon::rectangle(0.25, 0.15).unwrap(),
            ConvexPolygon::new(vec![
                Point2::new(0.1, 0.0),
                Point2::new(-0.05, 0.08),
                Point2::new(-0.04, -0.07),
            ])
            .unwrap(),
            ConvexPolygon::new(nine).unwrap(),
        ];
        let code = |i: Impact| match i {
            Impact::Blocked => CODE_BLOCKED,
            Impact::Free => CODE_FREE,
            Impact::Contact(t) => t,
        };
        let mut kinds = [0usize; 3];
        let mut scratch = KernelScratch::new();
        for shape in &shapes {
            let table = FaceConsts::table(shape.faces());
            for round in 0..300 {
                let a = Point2::new(rng.random_range(-0.3..0.3), rng.random_range(-0.3..0.3));
                // Some zero-length sweeps (discs), some short, most long.
                let b = match round % 10 {
                    0 => a,
                    1 => a + Vector2::new(rng.random_range(-0.02..0.02), 0.01),
                    _ => Point2::new(rng.random_range(-0.3..0.3), rng.random_range(-0.3..0.3)),
                };
                let sw = Sweep::new(a, b, rng.random_range(0.005..0.03)).unwrap();
                let p = if round % 2 == 0 {
                    PreparedSweep::for_shape(&sw, shape)
                } else {
                    PreparedSweep::new(&sw)
                };
                let n = rng.random_range(1..=LANES);
                let (mut x, mut y, mut c, mut s) = (vec![], vec![], vec![], vec![]);
                for _ in 0..n {
                    let yaw: Real = rng.random_range(0.0..std::f64::consts::TAU);
                    x.push(rng.random_range(-0.2..0.2));
                    y.push(rng.random_range(-0.2..0.2));
                    c.push(yaw.cos());
                    s.push(yaw.sin());
                }
                let mut out = vec![0.0; n];
                p.impact_codes(&table, (&x, &y, &c, &s), &mut out, &mut scratch);
                for i in 0..n {
                    let want = p.impact_analytic(shape.faces(), (x[i], y[i], c[i], s[i]));
                    kinds[match want {
                        Impact::Contact(_) => 0,
                        Impact::Free => 1,
                        Impact::Blocked => 2,
                    }] += 1;
                    assert_eq!(
                        out[i].to_bits(),
                        code(want).to_bits(),
                        "{want:?} vs {}",
                        out[i]
                    );
                }
            }
        }
        assert!(kinds.iter().all(|&k| k > 1000), "{kinds:?}");
    }

    #[test]
    fn analytic_agrees_with_parry() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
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
        let mut kinds = [0usize; 3];
        let mut grazing = 0;
        let mut worst: f64 = 0.0;
        for shape in &shapes {
            for _ in 0..4000 {
                let q = Pose2::new(
                    rng.random_range(-0.2..0.2),
                    rng.random_range(-0.2..0.2),
                    rng.random_range(0.0..std::f64::consts::TAU),
                )
                .unwrap();
                let a = Point2::new(rng.random_range(-0.4..0.4), rng.random_range(-0.4..0.4));
                let b = Point2::new(rng.random_range(-0.4..0.4), rng.random_range(-0.4..0.4));
                let sw = Sweep::new(a, b, rng.random_range(0.005..0.03)).unwrap();
                let p = PreparedSweep::new(&sw);
                let x = p.impact(shape, ImpactMethod::Analytic, at(&q));
                let y = p.impact(shape, ImpactMethod::Parry, at(&q));
                match (x, y) {
                    (Impact::Contact(t), Impact::Contact(u)) => {
                        kinds[0] += 1;
                        worst = worst.max((t - u).abs());
                        // Measured: at most 2.1e-8 m over these 8000 sweeps (parry's
                        // cast stops within its own tolerance of the exact root).
                        assert!((t - u).abs() < 5e-8, "{t} vs {u}");
                    }
                    (Impact::Free, Impact::Free) => kinds[1] += 1,
                    (Impact::Blocked, Impact::Blocked) => kinds[2] += 1,
                    // A grazing pass may fall either way at rounding level.
                    _ => grazing += 1,
                }
            }
        }
        eprintln!(
            "analytic vs parry: worst |t - u| {worst:e} m, {grazing} disagreements, {kinds:?}"
        );
        assert!(grazing <= 4, "{grazing} disagreements");
        assert!(kinds.iter().all(|&k| k > 200), "{kinds:?}");
    }
}
