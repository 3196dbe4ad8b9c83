//! The friction-aware contact model and the spurious-contact mixture, end to end on a
//! particle belief: the posterior over μ, recovery from a spurious stop, determinism.

use std::f64::consts::PI;

use ddafs_core::belief::ResampleConfig;
use ddafs_core::models::{Friction, ReportedPoint};
use ddafs_core::{
    Contact, ContactModel, ConvexPolygon, DdafsError, ParticleBelief, Point2, Pose2, Sweep, Vector2,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

const R: f64 = 0.0125;

fn shape() -> ConvexPolygon {
    ConvexPolygon::rectangle(0.25, 0.15).unwrap()
}

fn truth() -> Pose2 {
    Pose2::new(0.5, 0.4, 0.3).unwrap()
}

/// A sweep that slides into face `k` of the truth at `approach` radians off its inward
/// normal, aimed at the fraction `u` along it, and the contact the frictionless wrench
/// model reports with Coulomb friction `mu`: normal `normalize(n − μ t)` (the tip
/// slides), point the sphere point opposite it.
fn sliding_contact(k: usize, u: f64, approach: f64, mu: f64) -> (Sweep, Contact) {
    let s = shape();
    let q = truth();
    let f = s.faces()[k];
    let (sn, cs) = q.yaw.sin_cos();
    let rot = |v: Vector2| Vector2::new(cs * v.x - sn * v.y, sn * v.x + cs * v.y);
    let p_local = f.a + f.direction * (u * f.length);
    let p = Point2::new(q.x, q.y) + rot(p_local.coords);
    let n = rot(f.normal);
    // The sliding direction: along the face, the way the sweep goes.
    let t = rot(f.direction) * approach.signum();
    let d = -n * approach.cos() + t * approach.abs().sin();
    let theta = mu.atan();
    let m = n * theta.cos() - t * theta.sin();
    let centre = p + n * R;
    let sweep = Sweep::new(centre - d * 0.08, centre, R).unwrap();
    let contact = Contact::new(centre - m * R, Some(m)).unwrap();
    (sweep, contact)
}

fn cloud(n: usize, sp: f64, sa: f64, seed: u64) -> Vec<Pose2> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let np = Normal::new(0.0, sp).unwrap();
    let na = Normal::new(0.0, sa).unwrap();
    let q = truth();
    (0..n)
        .map(|_| Pose2 {
            x: q.x + np.sample(&mut rng),
            y: q.y + np.sample(&mut rng),
            yaw: q.yaw + na.sample(&mut rng),
        })
        .collect()
}

fn friction_model(lo: f64, hi: f64) -> ContactModel {
    ContactModel::PAPER.with_friction(Some(
        Friction::new(lo, hi, ReportedPoint::Frictionless).unwrap(),
    ))
}

#[test]
fn mu_posterior_peaks_near_the_true_mu() {
    for true_mu in [0.25, 0.4, 0.55] {
        let mut b = ParticleBelief::new(
            &shape(),
            &cloud(2000, 0.002, 0.02, 3),
            R,
            None,
            friction_model(0.1, 0.7),
        )
        .unwrap();
        for (k, u, a) in [
            (0, 0.3, 0.8),
            (1, 0.6, -0.8),
            (2, 0.5, 0.7),
            (3, 0.4, -0.9),
            (0, 0.7, -0.8),
        ] {
            let (s, c) = sliding_contact(k, u, a, true_mu);
            b.update(&s, Some(&c)).unwrap();
        }
        let post = b.friction_posterior(13).unwrap();
        assert_eq!(post.len(), 13);
        assert!((post.iter().map(|p| p.1).sum::<f64>() - 1.0).abs() < 1e-12);
        let best = post
            .iter()
            .copied()
            .fold((0.0, -1.0), |a, p| if p.1 > a.1 { p } else { a });
        assert!(
            (best.0 - true_mu).abs() <= 0.05 + 1e-12,
            "true {true_mu}: {post:?}"
        );
        let mean: f64 = post.iter().map(|(m, p)| m * p).sum();
        assert!((mean - true_mu).abs() < 0.06, "true {true_mu}: mean {mean}");
    }
    // Without friction there is nothing to estimate.
    let b = ParticleBelief::new(
        &shape(),
        &cloud(10, 0.002, 0.02, 3),
        R,
        None,
        ContactModel::PAPER,
    )
    .unwrap();
    assert!(matches!(
        b.friction_posterior(11),
        Err(DdafsError::InvalidArgument {
            name: "friction",
            ..
        })
    ));
    let b = ParticleBelief::new(
        &shape(),
        &cloud(10, 0.002, 0.02, 3),
        R,
        None,
        friction_model(0.2, 0.6),
    )
    .unwrap();
    assert!(b.friction_posterior(0).is_err());
    // No contacts yet: the prior.
    let prior = b.friction_posterior(5).unwrap();
    assert!(prior.iter().all(|p| (p.1 - 0.2).abs() < 1e-12), "{prior:?}");
}

#[test]
fn the_friction_model_removes_the_yaw_bias_of_sliding_contacts() {
    // Every contact slides the same way round the object: the paper's model reads the
    // friction tilt as a yaw error; the friction-aware model does not.
    let mu = 0.5;
    let run = |m: ContactModel| {
        let mut b =
            ParticleBelief::new(&shape(), &cloud(4000, 0.006, 0.08, 5), R, None, m).unwrap();
        for (k, u) in [(0, 0.5), (1, 0.5), (2, 0.5), (3, 0.5), (0, 0.3), (2, 0.7)] {
            let (s, c) = sliding_contact(k, u, 0.7, mu);
            b.update(&s, Some(&c)).unwrap();
        }
        let e = b.mean();
        let d = (e.yaw - truth().yaw).rem_euclid(PI);
        d.min(PI - d)
    };
    let paper = run(ContactModel::PAPER);
    let aware = run(friction_model(0.3, 0.7));
    assert!(
        aware < 1f64.to_radians(),
        "friction-aware yaw error {:.2}°",
        aware.to_degrees()
    );
    assert!(
        paper > 2.0 * aware,
        "paper {:.2}° vs aware {:.2}°",
        paper.to_degrees(),
        aware.to_degrees()
    );
}

/// A good belief, one spurious stop in free space 0.3 m from the object, then four real
/// contacts, with resample-move after each update as the localizer does. Returns the
/// final estimate's position error, or the error the filter gave.
fn spurious_episode(eps: f64) -> Result<(f64, ParticleBelief), DdafsError> {
    let m = friction_model(0.3, 0.7).with_spurious(eps, 0.4).unwrap();
    let mut b = ParticleBelief::new(&shape(), &cloud(3000, 0.004, 0.05, 9), R, None, m)?;
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let cfg = ResampleConfig {
        move_steps: 5,
        max_std_noise_scale: Some(1.0),
        ..ResampleConfig::default()
    };
    let resample = |b: &mut ParticleBelief, rng: &mut ChaCha8Rng| -> Result<(), DdafsError> {
        if b.effective_sample_size() < 0.5 * b.len() as f64 {
            b.resample_with(&cfg, rng)?;
        }
        Ok(())
    };
    // The spurious stop: a sweep through free space that "stopped" with a contact there.
    let stop = Point2::new(0.5, 0.75);
    let sweep = Sweep::new(Point2::new(0.3, 0.75), stop, R).unwrap();
    let ghost = Contact::new(Point2::new(0.5, 0.7625), Some(Vector2::new(0.0, -1.0))).unwrap();
    b.update(&sweep, Some(&ghost))?;
    resample(&mut b, &mut rng)?;
    for (k, u, a) in [(0, 0.5, 0.6), (1, 0.5, -0.6), (2, 0.5, 0.6), (3, 0.5, -0.6)] {
        let (s, c) = sliding_contact(k, u, a, 0.5);
        b.update(&s, Some(&c))?;
        resample(&mut b, &mut rng)?;
    }
    let e = b.mean();
    Ok(((e.x - truth().x).hypot(e.y - truth().y), b))
}

#[test]
fn a_spurious_stop_no_longer_wipes_out_the_true_pose() {
    let (err, b) = spurious_episode(0.05).unwrap();
    assert!(err < 0.003, "robust error {:.2} mm", err * 1e3);
    // The belief knows which contact was spurious.
    let p = b.spurious_probabilities();
    assert_eq!(p.len(), 5);
    assert!(p[0] > 0.999, "{p:?}");
    assert!(p[1..].iter().all(|&v| v < 1e-3), "{p:?}");
    // The pure model either errors or is dragged off by the spurious contact.
    let pure = spurious_episode(0.0);
    eprintln!(
        "robust {:.3} mm; pure: {:?}",
        err * 1e3,
        pure.as_ref().map(|r| r.0 * 1e3)
    );
    match pure {
        Err(e) => assert!(matches!(e, DdafsError::WeightsVanished { .. }), "{e}"),
        Ok((err0, b0)) => {
            assert!(err0 > 0.005, "pure model error {:.2} mm", err0 * 1e3);
            assert!(b0.spurious_probabilities().iter().all(|&v| v == 0.0));
        }
    }
}

#[test]
fn robust_updates_are_bit_identical_on_1_and_2_threads() {
    let run = || {
        let (_, b) = spurious_episode(0.05).unwrap();
        let post = b.friction_posterior(11).unwrap();
        (
            b.poses()
                .iter()
                .flat_map(|q| [q.x.to_bits(), q.y.to_bits(), q.yaw.to_bits()])
                .collect::<Vec<_>>(),
            post.iter().map(|p| p.1.to_bits()).collect::<Vec<_>>(),
            b.spurious_probabilities()
                .iter()
                .map(|v| v.to_bits())
                .collect::<Vec<_>>(),
        )
    };
    let pool = |n: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .unwrap()
    };
    let one = pool(1).install(run);
    let two = pool(2).install(run);
    assert_eq!(one, two);
}

#[test]
fn a_blocked_start_no_particle_explains_is_spurious_under_the_mixture() {
    let poses = cloud(200, 0.002, 0.02, 1);
    let mut pure = ParticleBelief::new(&shape(), &poses, R, None, ContactModel::PAPER).unwrap();
    assert!(pure.update_blocked(Point2::new(0.1, 0.1)).is_err());
    let m = ContactModel::PAPER.with_spurious(0.05, 0.4).unwrap();
    let mut robust = ParticleBelief::new(&shape(), &poses, R, None, m).unwrap();
    let before = robust.poses();
    robust.update_blocked(Point2::new(0.1, 0.1)).unwrap();
    assert_eq!(robust.poses(), before);
    assert!((robust.log_likelihoods()[0] - 0.05f64.ln()).abs() < 1e-12);
}

#[test]
fn a_shared_mu_is_marginalised_over_its_grid() {
    // The weights of a shared-μ belief are (1/K) Σ_k Π_c L(c | q, μ_k), computed here from
    // the per-contact likelihoods of known-μ models.
    let mus = [0.2, 0.4, 0.6];
    let fr = Friction::new(0.2, 0.6, ReportedPoint::Frictionless)
        .unwrap()
        .with_grid(3)
        .unwrap();
    assert_eq!(fr.shared_grid().unwrap(), mus.to_vec());
    let poses = cloud(300, 0.004, 0.04, 21);
    let shared = ContactModel::PAPER.with_friction(Some(fr));
    let mut b = ParticleBelief::new(&shape(), &poses, R, None, shared).unwrap();
    let contacts: Vec<(Sweep, Contact)> = [(0, 0.4, 0.7), (1, 0.5, -0.7), (2, 0.6, 0.7)]
        .iter()
        .map(|&(k, u, a)| sliding_contact(k, u, a, 0.4))
        .collect();
    for (s, c) in &contacts {
        b.update(s, Some(c)).unwrap();
    }
    // The same evidence under each known μ, one belief per μ (no pruning at this spread).
    let per_mu: Vec<Vec<f64>> = mus
        .iter()
        .map(|&mu| {
            let m = ContactModel::PAPER.with_friction(Some(
                Friction::known(mu, ReportedPoint::Frictionless).unwrap(),
            ));
            let mut bk = ParticleBelief::new(&shape(), &poses, R, None, m).unwrap();
            for (s, c) in &contacts {
                bk.update(s, Some(c)).unwrap();
            }
            assert_eq!(bk.len(), poses.len());
            bk.log_likelihoods().to_vec()
        })
        .collect();
    assert_eq!(b.len(), poses.len());
    for i in 0..poses.len() {
        let mx = per_mu
            .iter()
            .map(|v| v[i])
            .fold(f64::NEG_INFINITY, f64::max);
        let want = mx + (per_mu.iter().map(|v| (v[i] - mx).exp()).sum::<f64>() / 3.0).ln();
        let got = b.log_likelihoods()[i];
        assert!(
            (got - want).abs() < 1e-9 * want.abs().max(1.0),
            "{i}: {got} vs {want}"
        );
    }
    // The weights follow the marginal, and the per-contact interval model differs from it.
    let mut lw: Vec<f64> = b.log_likelihoods().to_vec();
    let m = lw.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    lw.iter_mut().for_each(|v| *v -= m);
    for (a, w) in lw.iter().zip(b.log_weights()) {
        assert!((a - w).abs() < 1e-9, "{a} vs {w}");
    }
    // Resample-move keeps every particle's history likelihood consistent with the marginal.
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let cfg = ResampleConfig {
        move_steps: 3,
        max_std_noise_scale: Some(1.0),
        ..ResampleConfig::default()
    };
    b.resample_with(&cfg, &mut rng).unwrap();
    let mut check = ParticleBelief::new(&shape(), &b.poses(), R, None, shared).unwrap();
    for (s, c) in &contacts {
        check.update(s, Some(c)).unwrap();
    }
    for (a, c) in b.log_likelihoods().iter().zip(check.log_likelihoods()) {
        assert!((a - c).abs() < 1e-9 * a.abs().max(1.0), "{a} vs {c}");
    }
    assert!(Friction::known(0.3, ReportedPoint::Line)
        .unwrap()
        .with_grid(1)
        .is_err());
    assert!(Friction::known(0.3, ReportedPoint::Line)
        .unwrap()
        .with_grid(65)
        .is_err());
}

#[test]
fn task_fields_parse_validate_and_reach_the_model() {
    use ddafs_core::task::{EstimatorSpec, FrictionSpec};
    use ddafs_core::TaskSpec;
    // The task for a controller with the frictionless wrench model turns the friction
    // model on; rectangle-arm.toml (the line-of-action model) leaves it off.
    let text = include_str!("../../../examples/tasks/rectangle-arm-frictionless.toml");
    let t = TaskSpec::from_toml_str(text).unwrap();
    let arm = TaskSpec::from_toml_str(ddafs_core::task::ARM_RECTANGLE_TOML).unwrap();
    assert!(matches!(
        &arm.subtasks[1].estimator,
        EstimatorSpec::Particles { friction: None, spurious_contact, .. } if *spurious_contact == 0.05
    ));
    let EstimatorSpec::Particles {
        friction,
        spurious_contact,
        ..
    } = &t.subtasks[1].estimator
    else {
        panic!("S2 has particles");
    };
    assert_eq!(*spurious_contact, 0.01);
    let f = friction.unwrap().build("f").unwrap();
    assert_eq!(
        (f.mu_min, f.mu_max, f.point, f.grid, f.stick),
        (0.05, 0.6, ReportedPoint::Frictionless, 7, false)
    );
    assert_eq!(TaskSpec::from_toml_str(&t.to_toml_string()).unwrap(), t);
    // The paper's task has neither, and paper mode turns them off.
    let base = TaskSpec::paper_rectangle(1000, false).unwrap();
    assert!(
        matches!(&base.subtasks[1].estimator, EstimatorSpec::Particles { friction: None, spurious_contact, .. } if *spurious_contact == 0.0)
    );
    let mut p = t.clone();
    p.set_particles(1000, true).unwrap();
    assert!(
        matches!(&p.subtasks[1].estimator, EstimatorSpec::Particles { friction: None, spurious_contact, .. } if *spurious_contact == 0.0)
    );
    // Bad values name the field.
    let old = "spurious_contact = 0.01";
    for (bad, needle) in [
        (
            "spurious_contact = 1.0",
            "subtasks[1].estimator.spurious_contact: must be within [0, 1), got 1",
        ),
        (
            "spurious_contact = -0.1",
            "subtasks[1].estimator.spurious_contact",
        ),
    ] {
        let e = TaskSpec::from_toml_str(&text.replace(old, bad))
            .unwrap_err()
            .to_string();
        assert!(e.contains(needle), "{e}");
    }
    let fr = "friction = { min = 0.05, max = 0.6, point = \"frictionless\", grid = 7 }";
    assert!(text.contains(fr));
    for (bad, needle) in [
        (
            "friction = { mu = 0.5, min = 0.1 }",
            "subtasks[1].estimator.friction: give either mu, or both min and max",
        ),
        ("friction = { min = 0.6, max = 0.1 }", "friction.min"),
        ("friction = { mu = 0.3, grid = 1 }", "friction.grid"),
        ("friction = { mu = -0.3 }", "friction.min"),
        ("friction = { mu = 0.3, slip = 1 }", "unknown field"),
    ] {
        let e = TaskSpec::from_toml_str(&text.replace(fr, bad))
            .unwrap_err()
            .to_string();
        assert!(e.contains(needle), "{bad}: {e}");
    }
    assert!(FrictionSpec::default().build("x").is_err());
}
