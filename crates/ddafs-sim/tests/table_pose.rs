//! The table as a placed, touchable solid in the 6-DOF simulator: casts and the arm in the
//! robot frame against a table at a planar pose, its vertical sides under the plate, the
//! identity pose's results unchanged, the scenario's robot-frame truth, its bytes, and the
//! human experiment's scene generator.

use std::f64::consts::PI;
use std::sync::Arc;

use ddafs_core::geometry::pose3::{Point3, Pose3, Vector3};
use ddafs_core::geometry::{Mesh, Sweep3};
use ddafs_core::task::GuardedSweep3;
use ddafs_core::{Bounds, DdafsError, Point2, Pose2};
use ddafs_sim::episode3::{plate_part, PLATE_TABLE};
use ddafs_sim::human_experiment::{
    human_experiment_scene, PLATE_HEIGHT, PLATE_TILT, TABLE_OFFSET, TABLE_YAW,
};
use ddafs_sim::ideal::StopError;
use ddafs_sim::ideal3::{pose_in_robot_frame, TABLE_DEPTH};
use ddafs_sim::{ArmConfig, ArmRobot, IdealSensor3, Robot, Scenario3, SensorKind, World3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const R: f64 = 0.0125;

fn table() -> Bounds {
    let t = PLATE_TABLE;
    Bounds::new(t[0], t[1], t[2], t[3]).unwrap()
}

fn part() -> Arc<Mesh> {
    Arc::new(plate_part().unwrap())
}

/// A table-frame point in the robot frame, by hand: rotate by `yaw` about z, translate.
fn by_hand(tp: &Pose2, p: [f64; 3]) -> Point3 {
    let (s, c) = tp.yaw.sin_cos();
    Point3::new(tp.x + c * p[0] - s * p[1], tp.y + s * p[0] + c * p[1], p[2])
}

/// A table-frame direction in the robot frame, by hand.
fn dir_by_hand(tp: &Pose2, v: [f64; 3]) -> Vector3 {
    let (s, c) = tp.yaw.sin_cos();
    Vector3::new(c * v[0] - s * v[1], s * v[0] + c * v[1], v[2])
}

fn placed() -> Pose2 {
    Pose2::new(0.12, -0.07, 0.35).unwrap()
}

/// Level and unraised, the object in the middle: the table top is z = 0.
fn level_world(tp: Pose2) -> World3 {
    World3::new(
        table(),
        part(),
        Pose3::new(0.25, 0.4, 0.0, 0.0, 0.0, 0.4).unwrap(),
    )
    .unwrap()
    .with_table_pose(tp)
    .unwrap()
}

fn exact() -> IdealSensor3 {
    IdealSensor3 {
        sigma_p: 1e-12,
        sigma_n: 1e-12,
        stop: StopError::exact(),
    }
}

#[test]
fn a_horizontal_cast_below_the_top_touches_the_side_of_a_yawed_offset_table() {
    let tp = placed();
    let w = level_world(tp);
    assert_eq!(w.table_pose(), tp);
    // The +x side (table frame x = 0.5) 5 cm under the top, 0.2 m along it; and the −y
    // side (y = 0) at x = 0.1, 10 cm under the top.
    for (on_face, out) in [
        ([0.5, 0.2, -0.05], [1.0, 0.0, 0.0]),
        ([0.1, 0.0, -0.1], [0.0, -1.0, 0.0]),
    ] {
        let p = by_hand(&tp, on_face);
        let n = dir_by_hand(&tp, out);
        let start = p + n * 0.1;
        let (travel, centre, point, normal) = w
            .cast(&start, &-n, 0.3, R)
            .unwrap()
            .expect("the side stops the sweep");
        assert!((travel - (0.1 - R)).abs() < 1e-12, "{travel}");
        assert!((point - p).norm() < 1e-12, "{point:?} vs {p:?}");
        assert!((centre - (p + n * R)).norm() < 1e-12);
        assert!((normal - n).norm() < 1e-12, "{normal:?} vs {n:?}");
        assert!(normal.z.abs() < 1e-15);
        // The ideal sensor, noise-free, reports the same contact in the robot frame.
        let planned = Sweep3::new(start, start - n * 0.3, R).unwrap();
        let obs = exact()
            .execute(&w, &planned, &mut ChaCha8Rng::seed_from_u64(1))
            .unwrap();
        let c = obs.contact.expect("a contact");
        assert!((c.point() - p).norm() < 1e-9);
        assert!((c.normal().unwrap() - n).norm() < 1e-9);
        assert!((obs.travelled.end() - centre).norm() < 1e-9);
    }
    // The same sweep with the tip over the top's level (its sphere clear of it) passes
    // over the table's side.
    let p = by_hand(&tp, [0.5, 0.2, R + 0.001]);
    let n = dir_by_hand(&tp, [1.0, 0.0, 0.0]);
    assert!(w.cast(&(p + n * 0.03), &-n, 0.06, R).unwrap().is_none());
    // Level with the top's edge (the centre 5 mm over it), the tip meets the edge: the
    // normal leans out from the side and up, the touch is on the edge.
    let edge = by_hand(&tp, [0.5, 0.2, 0.0]);
    let start = edge + n * 0.05 + Vector3::z() * 0.005;
    let (travel, centre, point, normal) = w.cast(&start, &-n, 0.1, R).unwrap().unwrap();
    let horizontal = (R * R - 0.005f64.powi(2)).sqrt();
    assert!((travel - (0.05 - horizontal)).abs() < 1e-9, "{travel}");
    assert!((point - edge).norm() < 1e-9, "{point:?}");
    assert!((normal - (centre - edge) / R).norm() < 1e-9);
    assert!(normal.z > 0.3 && normal.dot(&n) > 0.9, "{normal:?}");
    // A sweep along the side, 2 cm out of it, below the top: misses.
    let along = dir_by_hand(&tp, [0.0, 1.0, 0.0]);
    let s = by_hand(&tp, [0.52, -0.1, -0.05]);
    assert!(w.cast(&s, &along, 1.0, R).unwrap().is_none());
    // Below the solid (deeper than TABLE_DEPTH under the top) the tip passes under.
    let deep = by_hand(&tp, [0.6, 0.2, -TABLE_DEPTH - 0.02]);
    assert!((w.table_bottom() + TABLE_DEPTH).abs() < 1e-12);
    assert!(w.cast(&deep, &-n, 0.5, R).unwrap().is_none());
    // The unplaced table's side is elsewhere: the same robot-frame sweep misses it there
    // or meets it at another place.
    let unplaced = level_world(Pose2::default());
    let start = by_hand(&tp, [0.5, 0.2, -0.05]) + n * 0.1;
    let other = unplaced.cast(&start, &-n, 0.3, R).unwrap();
    assert!(
        other.is_none_or(|h| (h.0 - (0.1 - R)).abs() > 1e-3),
        "{other:?}"
    );
}

#[test]
fn a_vertical_cast_lands_on_the_top_of_a_placed_tilted_table() {
    let tp = Pose2::new(-0.2, 0.15, -0.5).unwrap();
    let pose = Pose3::new(0.25, 0.4, 0.008, 0.03, -0.02, 0.9).unwrap();
    let w = World3::new(table(), part(), pose)
        .unwrap()
        .with_table_pose(tp)
        .unwrap();
    // The plate by hand: through the object's origin, normal the object frame's z axis
    // (the rotation matrix's third column), in the table frame; rotated by the yaw.
    let m = pose.rotation_matrix();
    let nt = [m[(0, 2)], m[(1, 2)], m[(2, 2)]];
    let n = dir_by_hand(&tp, nt);
    assert!((w.plate_normal() - n).norm() < 1e-12);
    let height = |x: f64, y: f64| pose.z - (nt[0] * (x - pose.x) + nt[1] * (y - pose.y)) / nt[2];
    for (x, y) in [(0.05, 0.05), (0.45, 0.1), (0.06, 0.72), (0.42, 0.75)] {
        let over = by_hand(&tp, [x, y, 0.0]);
        assert!((w.plate_height(over.x, over.y) - height(x, y)).abs() < 1e-12);
        let start = Point3::new(over.x, over.y, 0.3);
        let (travel, centre, point, normal) = w
            .cast(&start, &-Vector3::z(), 0.6, R)
            .unwrap()
            .expect("the top is under the probe");
        let want = height(x, y) + R / nt[2];
        assert!((centre.z - want).abs() < 1e-9, "{} vs {want}", centre.z);
        assert!((travel - (0.3 - want)).abs() < 1e-9);
        assert!((normal - n).norm() < 1e-12);
        assert!(((centre - point) - n * R).norm() < 1e-9);
    }
    // A robot-frame point over the unplaced outline but off the placed one: the probe
    // passes the table by.
    let q = by_hand(&tp, [-0.05, 0.7, 0.3]);
    assert!(table().contains(&Point2::new(q.x, q.y)));
    assert!(w.cast(&q, &-Vector3::z(), 0.6, R).unwrap().is_none());
    let unplaced = World3::new(table(), part(), pose).unwrap();
    assert!(unplaced.cast(&q, &-Vector3::z(), 0.6, R).unwrap().is_some());
}

/// The cast of the simulator before the table had a pose or sides, kept here as the
/// reference: the mesh, then the plate where the centre or the touch point is over the
/// table; `Err(())` where the tip came over the table below the plate's level (that case,
/// now the table's side, reported the plate's normal).
fn reference_cast(
    w: &World3,
    start: &Point3,
    dir: &Vector3,
    len: f64,
    radius: f64,
) -> Result<Option<(f64, Point3, Point3, Vector3)>, ()> {
    let iso = w.pose().to_isometry();
    let mut best = None;
    if let Ok(s) = Sweep3::new(*start, start + dir * len.max(1e-12), radius) {
        if let Some(h) = s.cast(w.mesh(), &iso) {
            best = Some((h.travel, h.centre, h.point, h.normal));
        }
    }
    let n = iso * Vector3::z();
    let origin = Point3::from(iso.translation.vector);
    let z0 = (start - origin).dot(&n);
    let dz = dir.dot(&n);
    let t = if z0 <= radius {
        Some(0.0)
    } else if dz < 0.0 {
        Some((z0 - radius) / -dz)
    } else {
        None
    };
    let table = w.table();
    let mut plate = None;
    if let Some(t) = t.filter(|t| *t <= len) {
        let centre = start + dir * t;
        let point = centre - n * radius;
        if table.contains(&Point2::new(centre.x, centre.y))
            || table.contains(&Point2::new(point.x, point.y))
        {
            plate = Some((t, centre, point, n));
        } else {
            return Err(());
        }
    }
    if let Some(p) = plate {
        if best.is_none_or(|b: (f64, Point3, Point3, Vector3)| p.0 < b.0) {
            best = Some(p);
        }
    }
    Ok(best)
}

#[test]
fn the_identity_table_pose_gives_the_previous_casts_bit_for_bit() {
    let pose = Pose3::new(0.25, 0.4, 0.008, 0.04, -0.03, 0.6).unwrap();
    let plain = World3::new(table(), part(), pose).unwrap();
    let identity = plain.clone().with_table_pose(Pose2::default()).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let (mut compared, mut sides) = (0, 0);
    for _ in 0..3000 {
        // Starts over and around the table, from under the plate to well above it; any
        // direction, half of them straight down or level.
        let start = Point3::new(
            rng.random_range(-0.1..0.6),
            rng.random_range(-0.1..0.9),
            rng.random_range(-0.05..0.2),
        );
        let dir = match rng.random_range(0..4) {
            0 => -Vector3::z(),
            1 => {
                let a: f64 = rng.random_range(0.0..2.0 * PI);
                Vector3::new(a.cos(), a.sin(), 0.0)
            }
            _ => Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..0.3),
            )
            .normalize(),
        };
        let len = rng.random_range(0.01..0.6);
        let got = identity.cast(&start, &dir, len, R).unwrap();
        assert_eq!(got, plain.cast(&start, &dir, len, R).unwrap());
        match reference_cast(&plain, &start, &dir, len, R) {
            Ok(want) => {
                // Bit for bit: the same f64s.
                assert_eq!(got, want, "start {start:?} dir {dir:?} len {len}");
                compared += 1;
            }
            // The replaced case: the tip reaching the plate's level off the table. The
            // table's side (or edge) stops it now, wherever it meets it.
            Err(()) => {
                sides += 1;
                if let Some((_, _, point, _)) = got {
                    let on_table = point.z <= plain.plate_height(point.x, point.y) + 1e-9;
                    let on_mesh = plain
                        .mesh()
                        .project(&pose.to_isometry().inverse_transform_point(&point))
                        .signed_distance
                        .abs()
                        < 1e-6;
                    assert!(on_table || on_mesh, "{got:?}");
                }
            }
        }
    }
    assert!(
        compared > 2000 && sides > 50,
        "{compared} compared, {sides} sides"
    );
}

fn quiet() -> ArmConfig {
    ArmConfig {
        force_noise: 0.0,
        torque_noise: 0.0,
        force_bias: 0.0,
        torque_bias: 0.0,
        kinematic_sigma: 0.0,
        friction: 0.0,
        ..ArmConfig::default()
    }
}

fn side_sweep(tp: &Pose2) -> (GuardedSweep3, Point3, Vector3) {
    let p = by_hand(tp, [0.5, 0.3, -0.04]);
    let n = dir_by_hand(tp, [1.0, 0.0, 0.0]);
    let action = GuardedSweep3 {
        sweep: Sweep3::new(p + n * 0.06, p - n * 0.03, R).unwrap(),
        speed: 0.02,
    };
    (action, p, n)
}

#[test]
fn the_arm_stops_on_the_side_of_a_placed_table_with_the_wrench_of_the_robot_frame() {
    let tp = Pose2::new(0.1, 0.05, 0.5).unwrap();
    let w = level_world(tp);
    let (action, p, n) = side_sweep(&tp);
    // Noise-free and frictionless: the force is along the face's normal in the robot
    // frame, which the wrist sensor (x along the robot's x, z down) reads as (n_x, −n_y,
    // −n_z) times its size.
    let mut a = ArmRobot::spatial(&w, R, quiet(), ChaCha8Rng::seed_from_u64(0)).unwrap();
    let obs = a.execute3(&action).unwrap();
    let c = obs.contact.expect("the side stops the arm");
    let (witness, true_n) = a.last_true_contact().unwrap();
    assert!((true_n - n).norm() < 1e-9, "{true_n:?} vs {n:?}");
    assert!((witness - p).dot(&n).abs() < 1e-9 && (witness - p).norm() < 1e-3);
    let last = a.take_wrenches().pop().unwrap();
    let f = Vector3::from(last.force);
    let want = Vector3::new(n.x, -n.y, -n.z);
    assert!(f.normalize().angle(&want) < 1e-6, "{f:?} vs {want:?}");
    assert!(f.norm() > 50.0);
    assert!((c.point() - p).norm() < 2e-3, "{:?} vs {p:?}", c.point());
    assert!(c.normal().unwrap().angle(&n) < 0.5f64.to_radians());
    // The tip stopped a radius off the face, past the touch by the compression and the
    // overshoot.
    let past = (p + n * R - obs.travelled.end()).dot(&n);
    assert!(past > 0.0 && past < 2e-3, "{past}");
    // At the defaults (friction 0.1, noise, bias, 1 mm kinematic error per axis): the
    // contact within the noise of the truth; the normal, with the estimate's friction
    // bound at 0.2 (as tests/arm3.rs bounds it for the mesh's faces), within a few degrees.
    // (Head-on at the default bound of 0.5, the normal's RMS error is about 9° here, as
    // for the V-block's end face head-on in the same world: the estimate's, not the
    // table's.)
    let tight = ArmConfig {
        friction_bound: 0.2,
        ..ArmConfig::default()
    };
    let mut errs = Vec::new();
    for seed in 0..12 {
        let mut a = ArmRobot::spatial(&w, R, tight, ChaCha8Rng::seed_from_u64(seed)).unwrap();
        let c = a.execute3(&action).unwrap().contact.expect("contact");
        let (witness, true_n) = a.last_true_contact().unwrap();
        assert!((true_n - n).norm() < 1e-9);
        // The kinematic error moves the real touch by about 1 mm per axis; the estimate
        // adds the compression at the stop.
        assert!((c.point() - witness).norm() < 8e-3, "seed {seed}");
        assert!((c.point() - p).dot(&n).abs() < 5e-3, "seed {seed}");
        errs.push(c.normal().map_or(PI, |m| m.angle(&n)));
    }
    let rms = (errs.iter().map(|e| e * e).sum::<f64>() / errs.len() as f64).sqrt();
    assert!(rms < 5f64.to_radians(), "normal RMS {}°", rms.to_degrees());
    // A start beside the table within a radius of its side is blocked.
    let blocked = GuardedSweep3 {
        sweep: Sweep3::new(p + n * (0.5 * R), p + n * 0.1, R).unwrap(),
        speed: 0.02,
    };
    let mut a = ArmRobot::spatial(&w, R, quiet(), ChaCha8Rng::seed_from_u64(0)).unwrap();
    assert!(a.execute3(&blocked).unwrap().blocked);
}

#[test]
fn the_arm_probing_down_onto_a_placed_table_measures_the_plate() {
    let tp = Pose2::new(-0.05, 0.08, -0.3).unwrap();
    let pose = Pose3::new(0.25, 0.4, 0.006, 0.03, -0.02, 0.7).unwrap();
    let w = World3::new(table(), part(), pose)
        .unwrap()
        .with_table_pose(tp)
        .unwrap();
    let top = by_hand(&tp, [0.06, 0.1, 0.0]);
    let h = w.plate_height(top.x, top.y);
    let mut a = ArmRobot::spatial(&w, R, quiet(), ChaCha8Rng::seed_from_u64(0)).unwrap();
    let obs = a
        .execute3(&GuardedSweep3 {
            sweep: Sweep3::new(
                Point3::new(top.x, top.y, h + 0.1),
                Point3::new(top.x, top.y, h - 0.05),
                R,
            )
            .unwrap(),
            speed: 0.02,
        })
        .unwrap();
    let c = obs.contact.expect("the plate");
    let (witness, n) = a.last_true_contact().unwrap();
    assert!((n - w.plate_normal()).norm() < 1e-9);
    assert!((witness.z - w.plate_height(witness.x, witness.y)).abs() < 1e-9);
    assert!((c.point().z - w.plate_height(c.point().x, c.point().y)).abs() < 5e-3);
}

#[test]
fn the_true_pose_in_the_robot_frame_composes_the_table_pose() {
    let pose = Pose3::new(0.3, 0.45, 0.007, 0.02, -0.03, 3.1).unwrap();
    let tp = Pose2::new(0.02, -0.025, 0.08).unwrap();
    let mut sc = Scenario3::new(part(), pose, table()).unwrap();
    // Identity: the pose itself, bit for bit.
    assert_eq!(sc.true_pose_robot(), pose);
    sc = sc.with_table_pose(tp).unwrap();
    let q = sc.true_pose_robot();
    // A planar table pose adds its yaw and moves (x, y); z, roll and pitch stay (the
    // rotation Rz(θ)·Rz(ψ)·Ry(β)·Rx(α) is Rz(θ + ψ)·Ry(β)·Rx(α)).
    let p = by_hand(&tp, [pose.x, pose.y, pose.z]);
    assert!((q.x - p.x).abs() < 1e-12 && (q.y - p.y).abs() < 1e-12);
    assert!((q.z - pose.z).abs() < 1e-12);
    assert!((q.roll - pose.roll).abs() < 1e-12 && (q.pitch - pose.pitch).abs() < 1e-12);
    // 3.18 rad wraps to −3.10.
    let yaw = ddafs_core::math::wrap_angle(pose.yaw + tp.yaw);
    assert!(yaw < 0.0);
    assert!((q.yaw - yaw).abs() < 1e-12, "{} vs {yaw}", q.yaw);
    // The object's points map alike either way.
    let v = Point3::new(0.05, -0.02, 0.07);
    let a = q.to_isometry() * v;
    let t = pose.to_isometry() * v;
    let b = by_hand(&tp, [t.x, t.y, t.z]);
    assert!((a - b).norm() < 1e-12);
    assert_eq!(sc.world().unwrap().pose_robot(), q);
    assert_eq!(pose_in_robot_frame(&tp, &pose), q);
}

#[test]
fn bad_table_poses_are_refused_with_the_value_named() {
    let w = level_world(Pose2::default());
    for (tp, name) in [
        (
            Pose2 {
                x: f64::NAN,
                y: 0.0,
                yaw: 0.0,
            },
            "table_pose.x",
        ),
        (
            Pose2 {
                x: 0.0,
                y: f64::INFINITY,
                yaw: 0.0,
            },
            "table_pose.y",
        ),
        (
            Pose2 {
                x: 0.0,
                y: 0.0,
                yaw: f64::NAN,
            },
            "table_pose.yaw",
        ),
    ] {
        let e = w.clone().with_table_pose(tp).unwrap_err();
        assert!(
            matches!(&e, DdafsError::NonFinite { name: n, .. } if *n == name),
            "{e}"
        );
        let mut sc = Scenario3::new(part(), w.pose(), table()).unwrap();
        sc.table_pose = tp;
        let e = sc.validate().unwrap_err().to_string();
        assert!(e.contains(name), "{e}");
        let e = Scenario3::new(part(), w.pose(), table())
            .unwrap()
            .with_table_pose(tp)
            .unwrap_err()
            .to_string();
        assert!(e.contains(name), "{e}");
    }
}

#[test]
fn scenarios_with_a_table_pose_round_trip_through_bytes() {
    let tp = Pose2::new(0.013, -0.021, 0.031).unwrap();
    let sc = Scenario3::new(
        part(),
        Pose3::new(0.25, 0.4, 0.004, 0.01, -0.02, 1.0).unwrap(),
        table(),
    )
    .unwrap()
    .with_table_pose(tp)
    .unwrap();
    let back = Scenario3::from_bytes(&sc.to_bytes().unwrap()).unwrap();
    assert_eq!(back.table_pose, tp);
    assert_eq!(back.pose, sc.pose);
    assert_eq!(back.true_pose_robot(), sc.true_pose_robot());
    assert_eq!(back.to_bytes().unwrap(), sc.to_bytes().unwrap());
    let plain = Scenario3::new(part(), sc.pose, table()).unwrap();
    assert_eq!(
        Scenario3::from_bytes(&plain.to_bytes().unwrap())
            .unwrap()
            .table_pose,
        Pose2::default()
    );
}

#[test]
fn the_human_experiment_scenes_keep_their_ranges_and_their_seed() {
    let draw = |seed| {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..150)
            .map(|_| human_experiment_scene(&mut rng).unwrap())
            .collect::<Vec<_>>()
    };
    let scenes = draw(11);
    let mut most = [0.0f64; 6];
    for s in &scenes {
        let tp = s.table_pose;
        let q = s.pose;
        for (k, (v, bound)) in [
            (tp.x, TABLE_OFFSET),
            (tp.y, TABLE_OFFSET),
            (tp.yaw, TABLE_YAW),
            (q.z, PLATE_HEIGHT),
            (q.roll, PLATE_TILT),
            (q.pitch, PLATE_TILT),
        ]
        .into_iter()
        .enumerate()
        {
            assert!(v.abs() <= bound, "{k}: {v} beyond ±{bound}");
            most[k] = most[k].max(v.abs() / bound);
        }
        assert!(q.yaw > -PI && q.yaw <= PI);
        assert!(table().contains(&Point2::new(q.x, q.y)));
        assert_eq!(s.table.to_array(), PLATE_TABLE);
        assert_eq!(s.sensor, SensorKind::Arm(ArmConfig::default()));
        assert_eq!(s.tip_radius, R);
        s.validate().unwrap();
        assert_eq!(s.mesh.triangles(), part().triangles());
    }
    // The ranges are used to their ends, and the yaw over the full turn.
    assert!(most.iter().all(|m| *m > 0.9), "{most:?}");
    assert!(scenes.iter().any(|s| s.pose.yaw < -PI / 2.0));
    assert!(scenes.iter().any(|s| s.pose.yaw > PI / 2.0));
    assert!(scenes.iter().any(|s| s.pose.x < 0.15) && scenes.iter().any(|s| s.pose.x > 0.35));
    // Reproducible from the seed; another seed, another scene.
    let again = draw(11);
    for (a, b) in scenes.iter().zip(&again) {
        assert_eq!((a.pose, a.table_pose), (b.pose, b.table_pose));
    }
    let other = draw(12);
    assert_ne!(scenes[0].pose, other[0].pose);
    assert_ne!(scenes[0].table_pose, other[0].table_pose);
}

/// The plate task with few particles and S3 cut to three sweeps, for the dev profile.
fn short_task() -> ddafs_core::TaskSpec {
    ddafs_core::TaskSpec::from_toml_str(
        &ddafs_core::task::PLATE_6DOF_TOML
            .replacen("count = 16000,", "count = 1000,", 1)
            .replacen("min_count = 4000", "min_count = 500", 1)
            .replacen(
                "count = 4000, no_contact_scale",
                "count = 300, no_contact_scale",
                1,
            )
            .replacen(
                "min_contacts = 6, max_sweeps = 30",
                "min_contacts = 6, max_sweeps = 3",
                1,
            ),
    )
    .unwrap()
}

#[test]
fn an_episode_on_a_placed_table_scores_against_the_robot_frame_truth() {
    let task = short_task();
    let tp = Pose2::new(0.01, -0.02, 0.03).unwrap();
    let pose = Pose3::new(0.26, 0.38, 0.006, 0.03, -0.04, 0.9).unwrap();
    let sc = Scenario3::new(part(), pose, table())
        .unwrap()
        .with_table_pose(tp)
        .unwrap();
    let rec = ddafs_sim::run_episode3(&task, &sc, 3).unwrap();
    assert_eq!(rec.truth, sc.true_pose_robot().to_array());
    assert_ne!(rec.truth, pose.to_array());
    let est = Pose3::from_slice(&rec.estimate).unwrap();
    let et = ddafs_core::geometry::pose3::translation_error(&est, &sc.true_pose_robot());
    assert_eq!(rec.error_translation, et);
}

#[test]
fn an_episode_on_a_placed_table_records_its_frames_and_replays() {
    // A task without table subtasks on a placed table: its estimator takes the table at
    // the robot frame (`world`), where its beliefs are drawn; `/tf` has the true table.
    let task = short_task();
    let tp = Pose2::new(0.01, -0.02, 0.03).unwrap();
    let sc = Scenario3::new(
        part(),
        Pose3::new(0.26, 0.38, 0.006, 0.03, -0.04, 0.9).unwrap(),
        table(),
    )
    .unwrap()
    .with_table_pose(tp)
    .unwrap();
    let path = std::env::temp_dir().join(format!("ddafs-placed-{}.mcap", std::process::id()));
    let rec = ddafs_sim::record::record_episode3(
        &task,
        &sc,
        1,
        &path,
        ddafs_sim::record::RecordOptions::default(),
    )
    .unwrap();
    let log = ddafs_sim::record::read_log3(&path, false).unwrap();
    let setup = log.setup.as_ref().unwrap();
    assert_eq!(setup.table_pose, Some([tp.x, tp.y, tp.yaw]));
    assert_eq!(setup.truth_robot, Some(rec.truth));
    assert!(log.table_beliefs.is_empty());
    let buf = std::fs::read(&path).unwrap();
    let mut frames = 0;
    for m in mcap::MessageStream::new(&buf).unwrap() {
        let m = m.unwrap();
        match m.channel.topic.as_str() {
            "/tf" => {
                use foxglove::Decode;
                let tf = foxglove::messages::FrameTransforms::decode(&m.data[..]).unwrap();
                let t = tf
                    .transforms
                    .iter()
                    .find(|f| f.child_frame_id == "table")
                    .unwrap();
                assert_eq!(t.parent_frame_id, "world");
                let v = t.translation.unwrap();
                assert_eq!([v.x, v.y], [tp.x, tp.y]);
                assert!(!tf
                    .transforms
                    .iter()
                    .any(|f| f.child_frame_id == "table_estimate"));
                frames += 1;
            }
            "/belief/particles" => {
                use foxglove::Decode;
                let pc = foxglove::messages::PointCloud::decode(&m.data[..]).unwrap();
                assert_eq!(pc.frame_id, "world");
            }
            _ => {}
        }
    }
    assert_eq!(frames, rec.sweeps.len() + 1);
    let (_, r) =
        ddafs_sim::record::replay3_file(&path, &ddafs_sim::record::ReplayOptions::default())
            .unwrap();
    assert_eq!(r.matches_recording, Some(true), "{r:?}");
    assert!(r.table_estimate.is_none() && r.table_matches_recording.is_none());
    std::fs::remove_file(&path).ok();
}

#[test]
fn a_human_experiment_scene_runs_an_arm_episode_to_its_end() {
    let sc = human_experiment_scene(&mut ChaCha8Rng::seed_from_u64(3)).unwrap();
    let rec = ddafs_sim::run_episode3(&short_task(), &sc, 1).unwrap();
    assert_eq!(rec.truth, sc.true_pose_robot().to_array());
    assert!(!rec.sweeps.is_empty());
    // Every contact the arm reported lies on the part or the table, in the robot frame:
    // within a few mm of the part's surface, or on or under the plate's level.
    let w = sc.world().unwrap();
    let object = w.pose_robot().to_isometry();
    let mut contacts = 0;
    for s in &rec.sweeps {
        if let Some([p, _]) = s.contact {
            let p = Point3::new(p[0], p[1], p[2]);
            let on_part = sc
                .mesh
                .project(&object.inverse_transform_point(&p))
                .signed_distance
                .abs()
                < 0.006;
            let on_table = p.z < w.plate_height(p.x, p.y) + 0.006;
            assert!(on_part || on_table, "{p:?} in sweep {s:?}");
            contacts += 1;
        }
    }
    assert!(contacts > 0);
}
