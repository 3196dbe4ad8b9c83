//! The 6-DOF plate scene of the simulator: the plate's geometry in `World3`, the checks of
//! `Scenario3` and `run_episode3`, and `run_plate6`'s independence of the thread count.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;

use ddafs_core::geometry::pose3::{Isometry3, Point3, Pose3, Vector3};
use ddafs_core::geometry::Mesh;
use ddafs_core::task::PLATE_6DOF_TOML;
use ddafs_core::{Bounds, DdafsError, TaskSpec};
use ddafs_sim::episode3::{plate_part, random_pose3, PLATE_TABLE};
use ddafs_sim::ideal::StopError;
use ddafs_sim::{run_episode3, run_plate6, IdealSensor3, Scenario3, World3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn table() -> Bounds {
    let t = PLATE_TABLE;
    Bounds::new(t[0], t[1], t[2], t[3]).unwrap()
}

fn part() -> Arc<Mesh> {
    Arc::new(plate_part().unwrap())
}

/// `text` with `from` replaced by `to`; `from` must occur exactly once.
fn edit(text: &str, from: &str, to: &str) -> String {
    assert_eq!(text.matches(from).count(), 1, "{from:?}");
    text.replacen(from, to, 1)
}

/// The plate task with fewer particles (S2 `s2`, S3 `s3`), for the dev profile.
fn small_task(s2: usize, s3: usize) -> TaskSpec {
    let t = edit(PLATE_6DOF_TOML, "count = 16000,", &format!("count = {s2},"));
    let t = edit(
        &t,
        "count = 4000, no_contact_scale",
        &format!("count = {s3}, no_contact_scale"),
    );
    TaskSpec::from_toml_str(&t).unwrap()
}

/// [`small_task`] with S3 cut short (at most `s3_sweeps` sweeps, one move step per
/// resampling), for campaigns in the dev profile.
fn short_task(s2: usize, s3: usize, s3_sweeps: usize) -> TaskSpec {
    let mut t = small_task(s2, s3);
    let s3_spec = t.subtasks.last_mut().unwrap();
    s3_spec.stop.max_sweeps = Some(s3_sweeps);
    if let ddafs_core::task::EstimatorSpec::Particles6 { resampling, .. } = &mut s3_spec.estimator {
        resampling.move_steps = 1;
    } else {
        panic!("S3 is particles-6dof");
    }
    t.validate().unwrap();
    t
}

fn tilted_pose() -> Pose3 {
    Pose3::new(0.25, 0.4, 0.008, 0.04, -0.03, 0.6).unwrap()
}

#[test]
fn the_plate_passes_through_the_object_origin() {
    let w = World3::new(table(), part(), tilted_pose()).unwrap();
    let pose = w.pose();
    let iso = pose.to_isometry();
    assert!((w.plate_height(pose.x, pose.y) - pose.z).abs() < 1e-12);
    // The plate is the object frame's z = 0 plane: its normal is the frame's +z, and every
    // point of that plane (under the object or far from it) lies on it.
    assert!((w.plate_normal() - iso * Vector3::z()).norm() < 1e-12);
    assert!((w.plate_normal().norm() - 1.0).abs() < 1e-12);
    for (x, y) in [(0.2, -0.1), (-1.0, 2.0), (0.0, 0.0), (3.0, 0.5)] {
        let p = iso * Point3::new(x, y, 0.0);
        assert!(
            (w.plate_height(p.x, p.y) - p.z).abs() < 1e-12,
            "({x}, {y}): {} vs {}",
            w.plate_height(p.x, p.y),
            p.z
        );
        // A point above the plane is above the plate.
        let q = iso * Point3::new(x, y, 0.01);
        assert!(q.z > w.plate_height(q.x, q.y));
    }
    // The object rests on it: its lowest vertices lie on the plate, none below.
    for v in w.mesh().vertices() {
        let p = iso * v;
        assert!(p.z >= w.plate_height(p.x, p.y) - 1e-12);
    }
    // Level and unraised: the table's plane.
    let flat = World3::new(
        table(),
        part(),
        Pose3::new(0.25, 0.4, 0.0, 0.0, 0.0, 1.1).unwrap(),
    )
    .unwrap();
    for (x, y) in [(0.0, 0.0), (0.5, 0.8), (0.1, 0.7)] {
        assert!(flat.plate_height(x, y).abs() < 1e-15);
    }
}

#[test]
fn a_vertical_probe_stops_on_the_plate_at_r_over_cos_tilt() {
    let w = World3::new(table(), part(), tilted_pose()).unwrap();
    let n = w.plate_normal();
    let cos_tilt = n.z;
    assert!(cos_tilt < 0.999, "the pose is tilted: {cos_tilt}");
    let r = 0.0125;
    // Far from the object (near the table's corners), straight down.
    for (x, y) in [(0.05, 0.05), (0.45, 0.05), (0.05, 0.75), (0.45, 0.75)] {
        let start = Point3::new(x, y, 0.3);
        let (travel, centre, point, normal) = w
            .cast(&start, &-Vector3::z(), 0.6, r)
            .unwrap()
            .expect("the plate is under the probe");
        let h = w.plate_height(x, y);
        let want = h + r / cos_tilt;
        assert!((centre.z - want).abs() < 1e-9, "{} vs {want}", centre.z);
        assert!((travel - (0.3 - want)).abs() < 1e-9);
        assert!((centre.x - x).abs() < 1e-12 && (centre.y - y).abs() < 1e-12);
        // The touching point is on the plate, one radius from the centre along the normal.
        assert!((point.z - w.plate_height(point.x, point.y)).abs() < 1e-9);
        assert!(((centre - point) - n * r).norm() < 1e-9);
        assert!((normal - n).norm() < 1e-12);
        // The same with the ideal sensor, noise-free.
        let exact = IdealSensor3 {
            sigma_p: 1e-12,
            sigma_n: 1e-12,
            stop: StopError::exact(),
        };
        let planned = ddafs_core::geometry::Sweep3::new(start, Point3::new(x, y, -0.3), r).unwrap();
        let obs = exact
            .execute(&w, &planned, &mut ChaCha8Rng::seed_from_u64(1))
            .unwrap();
        assert!(!obs.blocked);
        assert!((obs.travelled.end().z - want).abs() < 1e-9);
        let c = obs.contact.unwrap();
        assert!((c.point() - point).norm() < 1e-9);
        assert!((c.normal().unwrap() - n).norm() < 1e-9);
    }
    // A probe too short to reach the plate runs freely; one rising from above it too.
    let (x, y) = (0.05, 0.05);
    let h = w.plate_height(x, y);
    let start = Point3::new(x, y, h + 0.1);
    assert!(w.cast(&start, &-Vector3::z(), 0.05, r).unwrap().is_none());
    assert!(w.cast(&start, &Vector3::z(), 0.5, r).unwrap().is_none());
    // A start whose sphere reaches into the plate is blocked (travel 0).
    let low = Point3::new(x, y, h + 0.5 * r);
    let (travel, ..) = w.cast(&low, &Vector3::x(), 0.1, r).unwrap().unwrap();
    assert_eq!(travel, 0.0);
    // Level: r above the plate.
    let flat = World3::new(
        table(),
        part(),
        Pose3::new(0.25, 0.4, 0.007, 0.0, 0.0, 0.3).unwrap(),
    )
    .unwrap();
    let (_, centre, ..) = flat
        .cast(&Point3::new(x, y, 0.3), &-Vector3::z(), 0.6, r)
        .unwrap()
        .unwrap();
    assert!((centre.z - (0.007 + r)).abs() < 1e-12);
}

#[test]
fn a_sweep_from_the_table_edge_through_the_plate_is_not_free() {
    // The plate rises towards +y (its normal leans to −y): at the table's far edge
    // (y = 0.8) the point under a touching tip lies just beyond the edge.
    let w = World3::new(table(), part(), tilted_pose()).unwrap();
    let n = w.plate_normal();
    assert!(n.y < -0.01, "{n:?}");
    let r = 0.0125;
    let (x, y) = (0.1, 0.8);
    let exact = IdealSensor3 {
        sigma_p: 1e-12,
        sigma_n: 1e-12,
        stop: StopError::exact(),
    };
    // The tip's centre half a radius over the plate (its sphere in the plate), and then
    // 5 mm under the plate's surface, moving 0.3 m over the table along −y: for the first
    // 10 cm its centre stays inside the plate.
    for dz in [0.5 * r, -0.005] {
        let start = Point3::new(x, y, w.plate_height(x, y) + dz);
        let hit = w.cast(&start, &-Vector3::y(), 0.3, r).unwrap();
        let planned =
            ddafs_core::geometry::Sweep3::new(start, start - Vector3::y() * 0.3, r).unwrap();
        let obs = exact
            .execute(&w, &planned, &mut ChaCha8Rng::seed_from_u64(1))
            .unwrap();
        assert!(
            hit.is_some() && (obs.blocked || obs.contact.is_some()),
            "dz = {dz}: the cast found {hit:?}, the sensor reported {obs:?}"
        );
    }
}

#[test]
fn a_probe_onto_the_object_stops_on_the_mesh_not_the_plate() {
    let w = World3::new(table(), part(), tilted_pose()).unwrap();
    let iso: Isometry3 = w.pose().to_isometry();
    let r = 0.0125;
    // Down onto the block's top (z = 0.1 in its frame) over x = −0.05.
    let top = iso * Point3::new(-0.05, 0.0, 0.1);
    let (_, centre, point, normal) = w
        .cast(&(top + Vector3::z() * 0.1), &-Vector3::z(), 0.3, r)
        .unwrap()
        .unwrap();
    assert!((point - top).norm() < 3e-3, "{point:?} vs {top:?}");
    assert!((normal - iso * Vector3::z()).norm() < 1e-6);
    assert!(centre.z > w.plate_height(centre.x, centre.y) + 0.09);
}

#[test]
fn scenario3_refuses_a_pose_off_the_table() {
    let mesh = part();
    // The V-block (0.16 × 0.10) centred 2 cm from the table's edge overhangs it.
    for pose in [
        Pose3::new(0.02, 0.4, 0.0, 0.0, 0.0, 0.0).unwrap(),
        Pose3::new(0.25, 0.79, 0.0, 0.0, 0.0, 0.3).unwrap(),
        Pose3::new(-1.0, -1.0, 0.0, 0.0, 0.0, 0.0).unwrap(),
    ] {
        let e = Scenario3::new(mesh.clone(), pose, table()).unwrap_err();
        assert!(
            matches!(e, DdafsError::InvalidArgument { name: "pose", .. }),
            "{e}"
        );
        assert!(e.to_string().contains("pose"), "{e}");
    }
    // A plate so steep that it leaves ±0.5 m over the table: refused, naming the pose.
    let steep = Pose3::new(0.25, 0.4, 0.0, 1.2, 0.0, 0.0).unwrap();
    let e = Scenario3::new(mesh.clone(), steep, table()).unwrap_err();
    assert!(e.to_string().contains("pose"), "{e}");
    // On the table: accepted, with the documented defaults.
    let ok = Scenario3::new(mesh, tilted_pose(), table()).unwrap();
    assert_eq!(ok.tip_radius, 0.0125);
    assert_eq!(ok.sigma_p, 0.005);
    assert!((ok.sigma_n - 6f64.to_radians()).abs() < 1e-15);
}

#[test]
fn run_episode3_refuses_a_task_with_another_tip() {
    let mut task = small_task(500, 300);
    task.tip_radius = 0.01;
    task.validate().unwrap();
    let sc = Scenario3::new(part(), tilted_pose(), table()).unwrap();
    let e = run_episode3(&task, &sc, 1).unwrap_err();
    assert!(matches!(e, DdafsError::RadiusMismatch { .. }), "{e}");
    // A scenario made invalid after construction is refused too.
    let mut bad = sc.clone();
    bad.pose.x = -0.5;
    let task = small_task(500, 300);
    let e = run_episode3(&task, &bad, 1).unwrap_err();
    assert!(e.to_string().contains("pose"), "{e}");
    let mut bad = sc;
    bad.sigma_p = 0.0;
    assert!(run_episode3(&task, &bad, 1).is_err());
}

#[test]
fn random_poses_stand_on_the_table_within_the_prior() {
    let mesh = part();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let tilt = 3f64.to_radians();
    for _ in 0..50 {
        let q = random_pose3(&mesh, &table(), &mut rng);
        assert!(q.z.abs() <= 0.01 && q.roll.abs() <= tilt && q.pitch.abs() <= tilt);
        assert!((0.0..std::f64::consts::PI).contains(&q.yaw));
        Scenario3::new(mesh.clone(), q, table()).unwrap();
    }
}

/// What an episode's record holds apart from its timings.
fn comparable(r: &ddafs_sim::Episode3Record) -> String {
    let sweeps: Vec<_> = r
        .sweeps
        .iter()
        .map(|s| (s.subtask, s.planned, s.stop, s.contact, s.blocked))
        .collect();
    format!(
        "{} {:?} {:?} {:?} {:?} {} {} {:?} {} {:?} {} {:?} {:?}",
        r.seed,
        r.truth.map(f64::to_bits),
        r.estimate.map(f64::to_bits),
        r.error_translation.to_bits(),
        r.error_rotation.to_bits(),
        r.success,
        r.converged,
        r.finish_reason,
        r.found,
        sweeps,
        r.s3_sweeps,
        r.event_log,
        r.lost
    )
}

/// `run_plate6` of `task` with 4 episodes on one and on two threads with `sensor`:
/// identical records.
fn assert_plate6_thread_count_independent(task: &TaskSpec, sensor: ddafs_sim::SensorKind) {
    let run = |threads: usize| {
        let calls = AtomicUsize::new(0);
        let s = run_plate6(task, part(), sensor, 4, 21, Some(threads), &|| {
            calls.fetch_add(1, Ordering::Relaxed);
        })
        .unwrap();
        assert_eq!(
            calls.load(Ordering::Relaxed),
            4,
            "one progress call per episode"
        );
        s
    };
    let (a, b) = (run(1), run(2));
    assert_eq!(a.episodes, 4);
    assert_eq!(a.records.len(), 4);
    for (i, (x, y)) in a.records.iter().zip(&b.records).enumerate() {
        assert_eq!(x.seed, 21 + i as u64, "records in episode order");
        assert!(!x.sweeps.is_empty());
        assert_eq!(comparable(x), comparable(y), "episode {i} differs");
    }
    assert!(
        a.records.iter().any(|r| r.s3_sweeps > 0),
        "S3 must run in some episode"
    );
    // Distinct poses per episode.
    assert!(a.records[0].truth != a.records[1].truth);
    assert_eq!(
        (a.successes, a.converged, a.converged_wrong),
        (b.successes, b.converged, b.converged_wrong)
    );
    assert_eq!(
        a.median_translation.to_bits(),
        b.median_translation.to_bits()
    );
    assert_eq!(a.max_rotation.to_bits(), b.max_rotation.to_bits());
    // The same campaign's episode equals run_episode3 of its pose and seed.
    let rec = &a.records[2];
    let mut sc = Scenario3::new(part(), Pose3::from_slice(&rec.truth).unwrap(), table()).unwrap();
    sc.sensor = sensor;
    let solo = run_episode3(task, &sc, rec.seed).unwrap();
    assert_eq!(comparable(&solo), comparable(rec));
}

#[test]
fn run_plate6_is_identical_on_one_and_two_threads() {
    let ideal = ddafs_sim::SensorKind::Ideal(StopError::default());
    assert_plate6_thread_count_independent(&short_task(400, 200, 6), ideal);
}

#[test]
fn run_plate6_with_the_info_policy_is_identical_on_one_and_two_threads() {
    let mut t = short_task(400, 200, 6);
    let ddafs_core::task::PolicySpec::Features { info, .. } =
        &mut t.subtasks.last_mut().unwrap().policy
    else {
        panic!("S3 has the features policy");
    };
    *info = Some(ddafs_core::task::FeatureInfoSpec {
        hypotheses: 64,
        faces: true,
        weights: Default::default(),
        max_blocked: 0.2,
    });
    t.validate().unwrap();
    let ideal = ddafs_sim::SensorKind::Ideal(StopError::default());
    assert_plate6_thread_count_independent(&t, ideal);
}

#[test]
fn run_plate6_with_the_arm_is_identical_on_one_and_two_threads() {
    let arm = "arm".parse().unwrap();
    assert_plate6_thread_count_independent(&short_task(400, 200, 6), arm);
}

#[test]
#[cfg_attr(debug_assertions, ignore = "release only")]
fn run_plate6_is_identical_on_one_and_two_threads_at_full_counts() {
    assert_plate6_thread_count_independent(
        &TaskSpec::builtin("plate-6dof").unwrap(),
        ddafs_sim::SensorKind::Ideal(StopError::default()),
    );
}
