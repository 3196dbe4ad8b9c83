//! The arm against a mesh on its plate (the 6-DOF scene): guarded 3-D sweeps stepped at the
//! control rate with the penalty contact against the mesh and the plate, and the
//! friction-bounded contact estimate.

use std::sync::Arc;

use ddafs_core::geometry::pose3::{Isometry3, Point3, Pose3, Vector3};
use ddafs_core::geometry::Sweep3;
use ddafs_core::task::GuardedSweep3;
use ddafs_core::Bounds;
use ddafs_sim::{ArmConfig, ArmRobot, Robot, World3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

const R: f64 = 0.0125;

fn world() -> World3 {
    let mesh = Arc::new(ddafs_sim::episode3::plate_part().unwrap());
    let table = Bounds::new(0.0, 0.0, 0.5, 0.8).unwrap();
    World3::new(
        table,
        mesh,
        Pose3::new(0.25, 0.4, 0.006, 0.03, -0.02, 0.7).unwrap(),
    )
    .unwrap()
}

fn arm(w: &World3, cfg: ArmConfig, seed: u64) -> ArmRobot {
    ArmRobot::spatial(w, R, cfg, ChaCha8Rng::seed_from_u64(seed)).unwrap()
}

/// The default arm (μ = 0.1) with its contact estimate bounded at twice that.
fn tight() -> ArmConfig {
    ArmConfig {
        friction_bound: 0.2,
        ..ArmConfig::default()
    }
}

fn probe(a: Point3, b: Point3) -> GuardedSweep3 {
    GuardedSweep3 {
        sweep: Sweep3::new(a, b, R).unwrap(),
        speed: 0.02,
    }
}

fn angle(a: &Vector3, b: &Vector3) -> f64 {
    a.dot(b).clamp(-1.0, 1.0).acos()
}

#[test]
fn a_probe_down_onto_the_plate_stops_on_it() {
    let w = world();
    let (x, y) = (0.06, 0.1);
    let h = w.plate_height(x, y);
    let mut errs = Vec::new();
    for seed in 0..20 {
        let mut a = arm(&w, tight(), seed);
        let obs = a
            .execute3(&probe(
                Point3::new(x, y, h + 0.1),
                Point3::new(x, y, h - 0.05),
            ))
            .unwrap();
        assert!(!obs.blocked);
        let c = obs.contact.expect("the plate stops the probe");
        // The tip stops a radius over the plate (along its normal), past the touch by the
        // penalty's compression and the overshoot (a few mm at most), off by the arm's
        // kinematic error.
        let end = obs.travelled.end();
        let over = end.z - (w.plate_height(end.x, end.y) + R / w.plate_normal().z);
        assert!((-0.006..0.004).contains(&over), "seed {seed}: {over}");
        assert!((c.point().z - w.plate_height(c.point().x, c.point().y)).abs() < 0.005);
        errs.push(angle(&c.normal().unwrap(), &w.plate_normal()));
        let (witness, n) = a.last_true_contact().unwrap();
        assert!((n - w.plate_normal()).norm() < 1e-9);
        assert!((witness.z - w.plate_height(witness.x, witness.y)).abs() < 1e-9);
    }
    // A push along the tool: the torque places the line of action badly (about 19° RMS
    // here), and the friction bound keeps the normal to about the friction angle (5.7°).
    let rms = (errs.iter().map(|e| e * e).sum::<f64>() / errs.len() as f64).sqrt();
    assert!(rms < 8f64.to_radians(), "normal RMS {}°", rms.to_degrees());
}

#[test]
fn a_horizontal_sweep_stops_on_the_side_it_meets() {
    let w = world();
    let iso: Isometry3 = w.pose().to_isometry();
    // The V-block's +x end face (object frame x = 0.08), at half its height.
    let face = iso * Point3::new(0.08, 0.0, 0.05);
    let n = iso * Vector3::x();
    let mut errs = Vec::new();
    for seed in 0..20 {
        let mut a = arm(&w, tight(), 100 + seed);
        let obs = a
            .execute3(&probe(face + n * 0.06, face - n * 0.03))
            .unwrap();
        let c = obs.contact.expect("the end face stops the sweep");
        // On the face's plane to the estimate's noise (kinematic 1 mm per axis, the
        // compression at the stop).
        assert!((c.point() - face).dot(&n).abs() < 0.005, "seed {seed}");
        errs.push(angle(&c.normal().unwrap(), &n));
        // The tip stopped within a few mm past its first touch of the face.
        let travel = (obs.travelled.end() - obs.travelled.start()).norm();
        assert!((travel - (0.06 - R)).abs() < 0.006, "seed {seed}: {travel}");
    }
    let rms = (errs.iter().map(|e| e * e).sum::<f64>() / errs.len() as f64).sqrt();
    assert!(rms < 5f64.to_radians(), "normal RMS {}°", rms.to_degrees());
}

#[test]
fn the_friction_bounded_estimate_beats_the_raw_line_of_action_in_3d() {
    // Probes down onto the block's top (the force along the tool), where the torque
    // places the raw line of action worst.
    let w = world();
    let iso: Isometry3 = w.pose().to_isometry();
    let top = iso * Point3::new(-0.06, 0.0, 0.1);
    let up = iso * Vector3::z();
    let slant = (iso * Vector3::new(0.03, 0.02, 0.0)) - up;
    let rms = |cfg: ArmConfig| {
        let mut s = 0.0;
        for seed in 0..30 {
            let mut a = arm(&w, cfg, 200 + seed);
            let start = top - slant * 0.05;
            let obs = a.execute3(&probe(start, start + slant * 0.1)).unwrap();
            let c = obs.contact.expect("the top face stops the probe");
            s += angle(&c.normal().unwrap(), &up).powi(2);
        }
        (s / 30.0).sqrt()
    };
    let raw = rms(ArmConfig {
        friction_cone: false,
        ..ArmConfig::default()
    });
    // The default bound (0.5, five times the friction) and a tight one (0.2).
    let (loose, close) = (rms(ArmConfig::default()), rms(tight()));
    assert!(
        loose < 0.7 * raw && close < 0.5 * raw && close < 8f64.to_radians(),
        "bound 0.5 {:.1}°, 0.2 {:.1}° vs raw {:.1}°",
        loose.to_degrees(),
        close.to_degrees(),
        raw.to_degrees()
    );
}

#[test]
fn a_start_in_the_mesh_is_blocked_and_a_miss_runs_free() {
    let w = world();
    let iso: Isometry3 = w.pose().to_isometry();
    let mut a = arm(&w, ArmConfig::default(), 1);
    let inside = iso * Point3::new(0.05, 0.0, 0.05);
    let obs = a
        .execute3(&probe(inside, inside + Vector3::z() * 0.2))
        .unwrap();
    assert!(obs.blocked && obs.contact.is_none());
    // High over the block, sideways: nothing to touch.
    let above = iso * Point3::new(0.0, 0.0, 0.2);
    let planned = probe(above, above + Vector3::x() * 0.1);
    let obs = a.execute3(&planned).unwrap();
    assert!(!obs.blocked && obs.contact.is_none());
    assert_eq!(obs.travelled, planned.sweep);
    assert!(a.last_duration() > 0.1 / 0.02);
}

#[test]
fn the_spatial_arm_is_reproducible_and_the_planar_one_refuses_3d_sweeps() {
    let w = world();
    let run = |seed| {
        let mut a = arm(&w, ArmConfig::default(), seed);
        let p = w.pose().to_isometry() * Point3::new(0.0, 0.0, 0.1);
        (0..3)
            .map(|k| {
                let s = p + Vector3::new(0.01 * k as f64, 0.0, 0.08);
                a.execute3(&probe(s, s - Vector3::z() * 0.2)).unwrap()
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(run(7), run(7));
    assert_ne!(run(7), run(8));
    let planar = ddafs_sim::World::new(
        Bounds::new(0.0, 0.0, 0.5, 0.8).unwrap(),
        ddafs_core::ConvexPolygon::rectangle(0.1, 0.1).unwrap(),
        ddafs_core::Pose2::new(0.25, 0.4, 0.0).unwrap(),
    )
    .unwrap();
    let mut a = ArmRobot::new(
        &planar,
        0.1,
        R,
        ArmConfig::default(),
        ChaCha8Rng::seed_from_u64(1),
    )
    .unwrap();
    let e = a
        .execute3(&probe(
            Point3::new(0.1, 0.1, 0.2),
            Point3::new(0.1, 0.1, 0.0),
        ))
        .unwrap_err()
        .to_string();
    assert!(e.contains("ArmRobot::spatial"), "{e}");
    // A bad config is refused by name.
    let bad = ArmConfig {
        friction_bound: -1.0,
        ..ArmConfig::default()
    };
    let e = ArmRobot::spatial(&w, R, bad, ChaCha8Rng::seed_from_u64(1))
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("arm.friction_bound"), "{e}");
}

#[test]
fn a_6dof_episode_with_the_arm_localises_the_part() {
    let mesh = Arc::new(ddafs_sim::episode3::plate_part().unwrap());
    let table = Bounds::new(0.0, 0.0, 0.5, 0.8).unwrap();
    let pose = Pose3::new(0.22, 0.45, -0.004, 0.02, 0.035, 2.1).unwrap();
    let mut sc = ddafs_sim::Scenario3::new(mesh.clone(), pose, table).unwrap();
    sc.sensor = "arm".parse().unwrap();
    let task = ddafs_core::TaskSpec::builtin("plate-6dof").unwrap();
    let r = ddafs_sim::run_episode3(&task, &sc, 3).unwrap();
    assert!(
        r.success,
        "{} mm, {}°: {:?}",
        r.error_translation * 1e3,
        r.error_rotation.to_degrees(),
        r.event_log
    );
    assert!(r.s3_sweeps >= 6 && r.lost.is_none());
    // The same seed, the same episode (timings aside).
    let again = ddafs_sim::run_episode3(&task, &sc, 3).unwrap();
    assert_eq!(again.estimate, r.estimate);
}
