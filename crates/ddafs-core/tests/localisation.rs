//! End-to-end scripted localisation with the real estimators (paper, Section V):
//! S1 (grid over the bounding circle's centre) from raster rows over the table until the
//! first contact, then S2 (particles over (x, y, yaw)) from approach sweeps toward the
//! faces of the current estimate. The true outcome of every sweep is computed here, from
//! the true pose, independently of the measurement models under test.
//!
//! How robust the script is: by default the multi-seed test checks seeds 1–3 (and the
//! determinism test seed 20 240 611). `DDAFS_LOCALISATION_SEEDS=200 cargo test --release -p
//! ddafs-core --test localisation` checks seeds 1–200 and prints every seed's error. On the
//! current code that run FAILS: 10 of the 200 seeds end outside 5 mm / 5° (seeds 15, 67, 70,
//! 85, 87, 91, 105, 130, 141, 165; the worst 8.6 mm on seed 15, eight of the ten within
//! 5.0–5.8 mm), the median error is 2.45 mm and the worst yaw error 3.2°. Script choices
//! that matter for robustness:
//!
//! - S2 also applies the contact that ended S1 (its sweep, point and normal): it is a
//!   measurement like any other. Without it the first approach is aimed with a yaw drawn
//!   uniformly, and about a third of the seeds end more than 5 mm off, because sweeps
//!   miss (the paper reports the same failure mode of the open-loop strategy).
//! - Each approach is a guarded move that runs from 0.1 m off the estimated face's
//!   midpoint, along the face's inward normal, to 0.35 m past the midpoint (beyond the
//!   estimated object), stopping at the true first contact.
//!
//! The paper's 16 000 particles are used: the five scripted runs below (two for the
//! determinism check, three more seeds) take about a second in the dev profile.

use std::f64::consts::PI;

use ddafs_core::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

const RADIUS: f64 = 0.0125;
const SPACING: f64 = 0.03;
/// Particles drawn from the grid (the paper's count).
const PARTICLES: usize = 16_000;
/// Standard deviation of the simulated contact-point noise, metres.
const POINT_NOISE: f64 = 0.001;
const SEED: u64 = 20_240_611;
/// Extra seeds whose final accuracy is checked too: 1..=MORE_SEEDS unless
/// `DDAFS_LOCALISATION_SEEDS` says otherwise.
const MORE_SEEDS: u64 = 3;

fn shape() -> ConvexPolygon {
    ConvexPolygon::rectangle(0.25, 0.15).unwrap()
}

fn truth() -> Pose2 {
    Pose2::new(0.62, 0.41, 0.7).unwrap()
}

fn table() -> Bounds {
    Bounds::new(0.0, 0.0, 1.0, 1.0).unwrap()
}

/// Where the moving tip first touches the object.
#[derive(Clone, Copy, Debug)]
struct Touch {
    /// The tip centre at first contact: the sweep's end F.
    tip: Point2,
    /// The touching point on the object's boundary.
    point: Point2,
    /// The unit normal there, out of the object, towards the tip.
    normal: Vector2,
}

/// The first contact of a tip of radius `r` moving from `s` to `f` with `shape` at `q`,
/// computed exactly: the tip centre enters the object dilated by r (each face shifted by r
/// along its outward normal, each vertex a circle of radius r) at the smallest parameter
/// t ∈ [0, 1] where the segment meets one of those pieces.
fn first_contact(shape: &ConvexPolygon, q: &Pose2, s: Point2, f: Point2, r: f64) -> Option<Touch> {
    let verts: Vec<Point2> = shape
        .vertices()
        .iter()
        .map(|v| q.transform_point(v))
        .collect();
    let m = verts.len();
    let d = f - s;
    // Tip at the start must be clear of the object (the robot got there without contact).
    let clear = (0..m).any(|i| {
        let (a, b) = (verts[i], verts[(i + 1) % m]);
        let e = (b - a).normalize();
        let n = Vector2::new(e.y, -e.x);
        (s - a).dot(&n) > r
    }) || verts.iter().all(|v| (s - v).norm() > r);
    let mut best: Option<(f64, Touch)> = None;
    let mut consider = |t: f64, touch: Touch| {
        if (0.0..=1.0).contains(&t) && best.is_none_or(|(bt, _)| t < bt) {
            best = Some((t, touch));
        }
    };
    for i in 0..m {
        let (a, b) = (verts[i], verts[(i + 1) % m]);
        let len = (b - a).norm();
        let e = (b - a) / len;
        let n = Vector2::new(e.y, -e.x);
        // Face: (P(t) − a) · n = r, approached from outside (d · n < 0).
        let dn = d.dot(&n);
        if dn < 0.0 {
            let t = (r - (s - a).dot(&n)) / dn;
            let p = s + t * d;
            let lambda = (p - a).dot(&e);
            if (0.0..=len).contains(&lambda) {
                consider(
                    t,
                    Touch {
                        tip: p,
                        point: p - r * n,
                        normal: n,
                    },
                );
            }
        }
        // Vertex a: |P(t) − a| = r, the smaller root.
        let w = s - a;
        let (qa, qb, qc) = (d.dot(&d), w.dot(&d), w.dot(&w) - r * r);
        let disc = qb * qb - qa * qc;
        if qa > 0.0 && disc >= 0.0 {
            let t = (-qb - disc.sqrt()) / qa;
            let p = s + t * d;
            consider(
                t,
                Touch {
                    tip: p,
                    point: a,
                    normal: (p - a) / r,
                },
            );
        }
    }
    let best = best.map(|(_, touch)| touch);
    assert!(
        clear || best.is_none(),
        "the scripted sweep starts in contact with the object at {s:?}"
    );
    best
}

/// What the script produced.
struct Outcome {
    grid: GridBelief,
    /// Index of the grid node nearest the true position.
    true_node: usize,
    belief: ParticleBelief,
    /// Contacts S2 used (S1's last one included).
    contacts: usize,
}

fn distance(a: Point2, b: Point2) -> f64 {
    (a - b).norm()
}

/// S1's raster: rows along x (alternating direction), spaced by 0.15 m (the short side),
/// each row one sweep across the table, until the first contact. Returns the grid and
/// the sweep and contact that ended S1.
fn run_s1(shape: &ConvexPolygon, q: &Pose2) -> (GridBelief, Sweep, Contact) {
    let mut grid = GridBelief::new(table(), SPACING, shape, RADIUS).unwrap();
    for k in 0..7 {
        let y = 0.05 + 0.15 * k as f64;
        let (x0, x1) = if k % 2 == 0 { (0.0, 1.0) } else { (1.0, 0.0) };
        let (s, f) = (Point2::new(x0, y), Point2::new(x1, y));
        match first_contact(shape, q, s, f, RADIUS) {
            Some(touch) => {
                let sweep = Sweep::new(s, touch.tip, RADIUS).unwrap();
                let c = Contact::new(touch.point, Some(touch.normal)).unwrap();
                grid.update(&sweep, Some(&c)).unwrap();
                return (grid, sweep, c);
            }
            None => grid
                .update(&Sweep::new(s, f, RADIUS).unwrap(), None)
                .unwrap(),
        }
    }
    panic!("the raster never touched the object");
}

/// Resamples when the effective sample size falls below half the particles.
fn maybe_resample(belief: &mut ParticleBelief, rng: &mut ChaCha8Rng) {
    if belief.effective_sample_size() < 0.5 * belief.len() as f64 {
        belief.resample(rng);
    }
}

/// The whole script: S1, then S2 from S1's posterior: S1's final contact, then four
/// approach sweeps, one per face of the current estimate (faces −y, +x, +y, −x of the
/// object frame, the estimate updated after each), each stopping at the true first
/// contact. Contact points carry seeded Gaussian noise (σ 1 mm); normals are exact.
fn run_script(n_particles: usize, seed: u64) -> Outcome {
    let shape = shape();
    let q = truth();
    let (grid, s1_sweep, s1_contact) = run_s1(&shape, &q);
    let true_node = (0..grid.len())
        .min_by(|&i, &j| {
            distance(grid.center(i), q.position())
                .total_cmp(&distance(grid.center(j), q.position()))
        })
        .unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut belief =
        ParticleBelief::from_grid(&grid, n_particles, ContactModel::PAPER, &mut rng).unwrap();
    belief.update(&s1_sweep, Some(&s1_contact)).unwrap();
    maybe_resample(&mut belief, &mut rng);
    let mut contacts = 1;
    for face in shape.faces() {
        let est = belief.mean();
        let mid = Point2::from((face.a.coords + face.b.coords) * 0.5);
        let c = est.transform_point(&mid);
        let (sy, cy) = est.yaw.sin_cos();
        let n = Vector2::new(
            cy * face.normal.x - sy * face.normal.y,
            sy * face.normal.x + cy * face.normal.y,
        );
        let s = c + 0.1 * n;
        let f = c - 0.35 * n;
        match first_contact(&shape, &q, s, f, RADIUS) {
            Some(touch) => {
                contacts += 1;
                let noise = Vector2::new(
                    POINT_NOISE * rng.sample::<f64, _>(StandardNormal),
                    POINT_NOISE * rng.sample::<f64, _>(StandardNormal),
                );
                let contact = Contact::new(touch.point + noise, Some(touch.normal)).unwrap();
                let sweep = Sweep::new(s, touch.tip, RADIUS).unwrap();
                belief.update(&sweep, Some(&contact)).unwrap();
            }
            None => {
                belief
                    .update(&Sweep::new(s, f, RADIUS).unwrap(), None)
                    .unwrap();
            }
        }
        maybe_resample(&mut belief, &mut rng);
    }
    Outcome {
        grid,
        true_node,
        belief,
        contacts,
    }
}

fn in_pool<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
        .install(f)
}

/// Yaw error modulo the rectangle's symmetry period π, in [0, π/2].
fn yaw_error(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(PI);
    d.min(PI - d)
}

/// The final estimate's (translation m, yaw rad) error, printed (`--nocapture`).
fn errors(o: &Outcome, seed: u64) -> (f64, f64) {
    let q = truth();
    let est = o.belief.mean();
    let lin = distance(est.position(), q.position());
    let ang = yaw_error(est.yaw, q.yaw);
    eprintln!(
        "seed {seed}: {:.3} mm, {:.3}° ({} contacts)",
        lin * 1e3,
        ang.to_degrees(),
        o.contacts
    );
    (lin, ang)
}

/// Checks the final estimate of `o` (within 5 mm and 5°) and returns its error.
fn check_accuracy(o: &Outcome, seed: u64) -> (f64, f64) {
    let (lin, ang) = errors(o, seed);
    let (q, est) = (truth(), o.belief.mean());
    assert!(
        lin <= 0.005 && ang <= 5f64.to_radians(),
        "seed {seed}: estimate {est:?} vs truth {q:?}: {:.2} mm, {:.2}° ({} contacts, {} particles)",
        lin * 1e3,
        ang.to_degrees(),
        o.contacts,
        o.belief.len()
    );
    (lin, ang)
}

#[test]
fn scripted_sweeps_localise_the_rectangle_deterministically() {
    let one = in_pool(1, || run_script(PARTICLES, SEED));
    let two = in_pool(2, || run_script(PARTICLES, SEED));
    let q = truth();
    let shape = shape();

    // S1: the grid's mean is within ρ + r of the truth, and the truth keeps probability.
    let rho = shape.bounding_radius();
    let gm = one.grid.mean();
    assert!(
        distance(gm, q.position()) < rho + RADIUS,
        "grid mean {gm:?} is {} m from the truth",
        distance(gm, q.position())
    );
    let p = one.grid.probabilities();
    assert!(
        p[one.true_node] > 0.0,
        "the node nearest the truth was ruled out"
    );
    let near: f64 = (0..one.grid.len())
        .filter(|&i| distance(one.grid.center(i), q.position()) <= SPACING)
        .map(|i| p[i])
        .sum();
    assert!(
        near > 0.0,
        "no probability left within one spacing of the truth"
    );

    // S2: within 5 mm and 5° of the truth; achieved on this seed: 1.83 mm, 0.18°.
    let (lin, ang) = check_accuracy(&one, SEED);
    assert!(
        lin < 0.004 && ang < 0.5f64.to_radians(),
        "{lin} m, {ang} rad"
    );

    // Determinism: bit-identical with one thread and with two.
    let bits = |b: &ParticleBelief| -> Vec<[u64; 4]> {
        let w = b.weights();
        b.poses()
            .iter()
            .zip(&w)
            .map(|(q, w)| [q.x.to_bits(), q.y.to_bits(), q.yaw.to_bits(), w.to_bits()])
            .collect()
    };
    assert_eq!(one.belief.len(), two.belief.len());
    assert!(
        bits(&one.belief) == bits(&two.belief),
        "particles differ between 1 and 2 threads"
    );
    let gbits =
        |g: &GridBelief| -> Vec<u64> { g.log_weights().iter().map(|v| v.to_bits()).collect() };
    assert!(
        gbits(&one.grid) == gbits(&two.grid),
        "grid differs between 1 and 2 threads"
    );
    let (m1, m2) = (one.belief.mean(), two.belief.mean());
    assert_eq!(
        [m1.x.to_bits(), m1.y.to_bits(), m1.yaw.to_bits()],
        [m2.x.to_bits(), m2.y.to_bits(), m2.yaw.to_bits()]
    );
}

/// The seeds of [`scripted_sweeps_localise_with_other_seeds`]: 1..=N with N from the
/// environment variable `DDAFS_LOCALISATION_SEEDS`, default [`MORE_SEEDS`].
fn more_seeds() -> Vec<u64> {
    match std::env::var("DDAFS_LOCALISATION_SEEDS") {
        Ok(v) => {
            let n: u64 = v
                .trim()
                .parse()
                .unwrap_or_else(|_| panic!("DDAFS_LOCALISATION_SEEDS={v:?} is not a count"));
            (1..=n).collect()
        }
        Err(_) => (1..=MORE_SEEDS).collect(),
    }
}

/// The same script with other seeds (the default thread pool) also ends within 5 mm and 5°.
#[test]
fn scripted_sweeps_localise_with_other_seeds() {
    let (mut worst_lin, mut worst_ang) = (0.0f64, 0.0f64);
    let seeds = more_seeds();
    let mut failed = Vec::new();
    let mut lins = Vec::new();
    for &seed in &seeds {
        let o = run_script(PARTICLES, seed);
        // Every seed runs, so that a long sweep reports all its failures at once.
        let (lin, ang) = errors(&o, seed);
        if !(lin <= 0.005 && ang <= 5f64.to_radians()) {
            failed.push((seed, lin * 1e3, ang.to_degrees()));
        }
        lins.push(lin);
        worst_lin = worst_lin.max(lin);
        worst_ang = worst_ang.max(ang);
    }
    lins.sort_by(f64::total_cmp);
    eprintln!(
        "{} seeds: median {:.3} mm, worst {:.3} mm, worst {:.3}°; {} outside 5 mm / 5°: {failed:?}",
        seeds.len(),
        lins[lins.len() / 2] * 1e3,
        worst_lin * 1e3,
        worst_ang.to_degrees(),
        failed.len()
    );
    assert!(
        failed.is_empty(),
        "{} of {} seeds outside 5 mm / 5° (seed, mm, °): {failed:?}",
        failed.len(),
        seeds.len()
    );
}

/// The exact first-contact helper itself, on cases with known answers.
#[test]
fn first_contact_helper() {
    let shape = shape();
    let q = Pose2::new(0.5, 0.5, 0.0).unwrap();
    // Face hit: along −x toward the +x face at x = 0.625.
    let t = first_contact(
        &shape,
        &q,
        Point2::new(0.9, 0.5),
        Point2::new(0.5, 0.5),
        RADIUS,
    )
    .unwrap();
    assert!((t.tip - Point2::new(0.625 + RADIUS, 0.5)).norm() < 1e-15);
    assert!((t.point - Point2::new(0.625, 0.5)).norm() < 1e-15);
    assert!((t.normal - Vector2::new(1.0, 0.0)).norm() < 1e-15);
    // Vertex hit: along −x at y just above the corner (0.625, 0.575).
    let y = 0.575 + 0.5 * RADIUS;
    let t = first_contact(&shape, &q, Point2::new(0.9, y), Point2::new(0.3, y), RADIUS).unwrap();
    assert!((t.point - Point2::new(0.625, 0.575)).norm() < 1e-15);
    assert!(((t.tip - t.point).norm() - RADIUS).abs() < 1e-15);
    // Miss: passes above the object.
    let y = 0.575 + 1.01 * RADIUS;
    assert!(first_contact(&shape, &q, Point2::new(0.9, y), Point2::new(0.1, y), RADIUS).is_none());
    // Stops short.
    assert!(first_contact(
        &shape,
        &q,
        Point2::new(0.9, 0.5),
        Point2::new(0.7, 0.5),
        RADIUS
    )
    .is_none());
}
