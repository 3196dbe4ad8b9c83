//! Recording 6-DOF episodes to MCAP, reading them back with the `mcap` crate and with
//! `read_log3`, replaying them bit for bit, and truncated files.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;

use ddafs_core::geometry::pose3::Pose3;
use ddafs_core::task::EstimatorSpec;
use ddafs_core::{Bounds, TaskSpec};
use ddafs_sim::episode3::{plate_part, PLATE_TABLE};
use ddafs_sim::record::{
    self, read_log, read_log3, read_log3_bytes, record_episode, record_episode3, replay3,
    replay3_file, topics, Profile, RecordError, RecordOptions, ReplayOptions,
};
use ddafs_sim::{run_episode3, Episode3Record, Scenario, Scenario3};
use foxglove::messages::{FrameTransforms, PointCloud, PoseInFrame, SceneUpdate};
use foxglove::Decode;

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ddafs-record3-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// `name` (a plate-6dof task) cut short for the dev profile: fewer particles, one move
/// step per resampling, at most `s3_sweeps` S3 sweeps.
fn short_task(name: &str, s3_sweeps: usize) -> TaskSpec {
    let mut t = TaskSpec::builtin(name).unwrap();
    for s in &mut t.subtasks {
        match &mut s.estimator {
            EstimatorSpec::Particles { count, .. } => *count = 1000,
            EstimatorSpec::Particles6 {
                count, resampling, ..
            } => {
                *count = 400;
                resampling.move_steps = 1;
            }
            _ => {}
        }
    }
    t.subtasks.last_mut().unwrap().stop.max_sweeps = Some(s3_sweeps);
    t.validate().unwrap();
    t
}

fn scenario(sensor: &str) -> Scenario3 {
    let t = PLATE_TABLE;
    let table = Bounds::new(t[0], t[1], t[2], t[3]).unwrap();
    let pose = Pose3::new(0.26, 0.38, 0.006, 0.03, -0.04, 0.9).unwrap();
    let mut sc = Scenario3::new(Arc::new(plate_part().unwrap()), pose, table).unwrap();
    sc.sensor = sensor.parse().unwrap();
    sc
}

fn recorded(
    name: &str,
    task: &TaskSpec,
    sc: &Scenario3,
    seed: u64,
    opts: RecordOptions,
) -> (PathBuf, Episode3Record) {
    let path = dir(name).join("ep.mcap");
    let rec = record_episode3(task, sc, seed, &path, opts).unwrap();
    (path, rec)
}

/// Every message of a file as the `mcap` crate reads it: (topic, schema name, data).
fn messages(path: &PathBuf) -> Vec<(String, String, Vec<u8>)> {
    let buf = std::fs::read(path).unwrap();
    mcap::MessageStream::new(&buf)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            let schema = m
                .channel
                .schema
                .as_ref()
                .map(|s| s.name.clone())
                .unwrap_or_default();
            (m.channel.topic.clone(), schema, m.data.into_owned())
        })
        .collect()
}

fn check_recording(path: &PathBuf, rec: &Episode3Record, sc: &Scenario3) {
    let msgs = messages(path);
    let mut counts: BTreeMap<&str, usize> = BTreeMap::new();
    let mut schemas: BTreeMap<&str, &str> = BTreeMap::new();
    for (t, s, _) in &msgs {
        *counts.entry(t.as_str()).or_default() += 1;
        schemas.insert(t.as_str(), s.as_str());
    }
    let n = rec.sweeps.len();
    let s1 = rec.sweeps.iter().filter(|s| s.subtask == 0).count();
    assert!(n > 5 && rec.s3_sweeps > 0, "{n} sweeps, {rec:?}");
    let count = |t: &str| counts.get(t).copied().unwrap_or(0);
    assert_eq!(count(topics::SETUP), 1);
    assert_eq!(count(topics::SUMMARY), 1);
    assert_eq!(count(topics::OBSERVATION), n);
    assert_eq!(count(topics::ESTIMATE_JSON), n);
    assert_eq!(count(topics::ESTIMATE), n);
    assert_eq!(count(topics::TF), n + 1);
    assert_eq!(count(topics::SCENE), n + 1);
    assert_eq!(
        count(topics::EVENTS),
        rec.event_log.len() + usize::from(rec.lost.is_some())
    );
    // S1's grid after each of its sweeps (the last: the posterior it handed over), then the
    // particles of S2 and S3 after every sweep from the hand-off on.
    assert_eq!(count(topics::GRID), s1);
    assert_eq!(count(topics::PARTICLES), n - s1 + 1);
    assert_eq!(count(topics::WRENCH), 0);
    for (topic, schema) in [
        (topics::TF, "foxglove.FrameTransforms"),
        (topics::SCENE, "foxglove.SceneUpdate"),
        (topics::PARTICLES, "foxglove.PointCloud"),
        (topics::GRID, "foxglove.Grid"),
        (topics::ESTIMATE, "foxglove.PoseInFrame"),
        (topics::EVENTS, "foxglove.Log"),
        (topics::SETUP, "ddafs.Setup3"),
        (topics::OBSERVATION, "ddafs.Observation3"),
        (topics::ESTIMATE_JSON, "ddafs.Estimate3"),
        (topics::SUMMARY, "ddafs.Summary3"),
    ] {
        assert_eq!(schemas.get(topic).copied(), Some(schema), "{topic}");
    }
    // The scene: the mesh as a triangle list (three points a triangle) at the truth, and at
    // the estimate after each sweep once the yaw is known; the plate; the sweeps.
    let tris = sc.mesh.triangles().len();
    let scenes: Vec<SceneUpdate> = msgs
        .iter()
        .filter(|(t, _, _)| t == topics::SCENE)
        .map(|(_, _, d)| SceneUpdate::decode(&d[..]).unwrap())
        .collect();
    let entity = |s: &SceneUpdate, id: &str| s.entities.iter().find(|e| e.id == id).cloned();
    let first = &scenes[0];
    let truth = entity(first, "object_true").unwrap();
    assert_eq!(truth.frame_id, "object_true");
    assert_eq!(truth.triangles.len(), 1);
    assert_eq!(truth.triangles[0].points.len(), 3 * tris);
    assert_eq!(entity(first, "plate").unwrap().triangles[0].points.len(), 6);
    assert!(entity(first, "object_estimate").is_none());
    let last = scenes.last().unwrap();
    let est = entity(last, "object_estimate").unwrap();
    assert_eq!(est.triangles[0].points.len(), 3 * tris);
    assert_eq!(
        entity(last, "sweeps_executed").unwrap().lines[0]
            .points
            .len(),
        2 * n
    );
    let contacts = rec.sweeps.iter().filter(|s| s.contact.is_some()).count();
    assert_eq!(entity(last, "contacts").unwrap().spheres.len(), contacts);
    // The frames: the truth's full 6-DOF rotation (R = Rz·Ry·Rx).
    let tf = FrameTransforms::decode(&msgs.iter().find(|(t, _, _)| t == topics::TF).unwrap().2[..])
        .unwrap();
    let ot = tf
        .transforms
        .iter()
        .find(|f| f.child_frame_id == "object_true")
        .unwrap();
    let q = ot.rotation.unwrap();
    let p = sc.pose;
    let want = nalgebra::UnitQuaternion::from_euler_angles(p.roll, p.pitch, p.yaw);
    assert!((q.w - want.w).abs() < 1e-12 && (q.x - want.i).abs() < 1e-12);
    assert!((q.y - want.j).abs() < 1e-12 && (q.z - want.k).abs() < 1e-12);
    assert_eq!(ot.translation.unwrap().z, p.z);
    // The last /estimate is the final estimate's pose.
    let e = PoseInFrame::decode(
        &msgs
            .iter()
            .rev()
            .find(|(t, _, _)| t == topics::ESTIMATE)
            .unwrap()
            .2[..],
    )
    .unwrap();
    let pos = e.pose.unwrap().position.unwrap();
    assert_eq!(
        [pos.x, pos.y, pos.z],
        [rec.estimate[0], rec.estimate[1], rec.estimate[2]]
    );
    // S3's particles: 6-DOF, float32 x y z roll pitch yaw weight.
    let pc = PointCloud::decode(
        &msgs
            .iter()
            .rev()
            .find(|(t, _, _)| t == topics::PARTICLES)
            .unwrap()
            .2[..],
    )
    .unwrap();
    let names: Vec<&str> = pc.fields.iter().map(|f| f.name.as_str()).collect();
    assert_eq!(names, ["x", "y", "z", "roll", "pitch", "yaw", "weight"]);
    assert_eq!(pc.point_stride, 28);
    assert_eq!(pc.data.len(), 28 * 400);

    // read_log3: the setup (a 6-DOF one), the observations, the estimates.
    let log = read_log3(path, false).unwrap();
    assert!(log.incomplete.is_none());
    let s = log.setup.as_ref().unwrap();
    assert_eq!(s.dofs, 6);
    assert_eq!(s.truth, Some(sc.pose.to_array()));
    assert_eq!(s.mesh.triangles.len(), tris);
    assert_eq!(s.mesh.vertices.len(), sc.mesh.vertices().len());
    assert_eq!(log.observations.len(), n);
    for ((_, o), r) in log.observations.iter().zip(&rec.sweeps) {
        assert_eq!(o.subtask, Some(r.subtask));
        assert_eq!(o.travelled.end, r.stop);
        assert_eq!(o.blocked, r.blocked);
        assert_eq!(o.contact.map(|c| c.point), r.contact.map(|c| c[0]));
        let p = o.planned.unwrap();
        assert_eq!([p.start, p.end], r.planned);
    }
    let summary = log.summary.as_ref().unwrap();
    assert_eq!(summary.estimate.pose(), rec.estimate);
    assert_eq!(summary.sweeps, n);
    assert_eq!(summary.success, rec.success);
    let cov = summary.estimate.covariance.as_ref().unwrap();
    assert_eq!(cov.len(), 36);
    assert_eq!(log.clouds.last().unwrap().points.len(), 400);
    // Simulated time runs forward.
    assert!(log.observations.windows(2).all(|w| w[0].0 <= w[1].0));
    assert!(log.observations.last().unwrap().0 > 0);
    // The planar reader names a 6-DOF log as such.
    let e = read_log(path, false).unwrap_err();
    assert!(matches!(e, RecordError::SpatialLog { .. }), "{e}");
    assert!(e.to_string().contains("6-DOF"), "{e}");

    // Replay reproduces the recorded estimate bit for bit.
    let (_, r) = replay3_file(path, &ReplayOptions::default()).unwrap();
    assert_eq!(r.matches_recording, Some(true), "{r:?}");
    assert_eq!(r.plan_mismatches, 0);
    assert_eq!(r.observations_used, n);
    assert!(r.lost.is_none() && !r.log_exhausted);
    assert_eq!(r.estimate.to_array(), rec.estimate);
    assert_eq!(r.finish_reason, rec.finish_reason);
}

#[test]
fn a_6dof_ideal_episode_records_every_topic_and_replays_bit_for_bit() {
    let task = short_task("plate-6dof", 6);
    let sc = scenario("ideal");
    let (path, rec) = recorded("ideal", &task, &sc, 3, RecordOptions::default());
    check_recording(&path, &rec, &sc);
    // Recording does not change the episode, and the same seed gives the same bytes.
    let plain = run_episode3(&task, &sc, 3).unwrap();
    assert_eq!(plain.estimate, rec.estimate);
    assert_eq!(plain.sweeps.len(), rec.sweeps.len());
    assert_eq!(plain.event_log, rec.event_log);
    let (again, _) = recorded("ideal-again", &task, &sc, 3, RecordOptions::default());
    assert_eq!(
        std::fs::read(&path).unwrap(),
        std::fs::read(&again).unwrap()
    );
    // Another seed is another file.
    let (other, _) = recorded("ideal-other", &task, &sc, 4, RecordOptions::default());
    assert_ne!(
        std::fs::read(&path).unwrap(),
        std::fs::read(&other).unwrap()
    );
}

#[test]
fn a_6dof_arm_episode_records_and_replays_bit_for_bit() {
    let task = short_task("plate-6dof-arm", 6);
    let sc = scenario("arm");
    let (path, rec) = recorded("arm", &task, &sc, 5, RecordOptions::default());
    check_recording(&path, &rec, &sc);
    let log = read_log3(&path, false).unwrap();
    assert_eq!(log.setup.unwrap().sensor.as_deref(), Some("arm"));
    // The arm's guarded motion takes time: every free or contact sweep has a duration.
    for (_, o) in &log.observations {
        assert!(o.blocked || o.duration.unwrap() > 0.0, "{o:?}");
    }
    let plain = run_episode3(&task, &sc, 5).unwrap();
    assert_eq!(plain.estimate, rec.estimate);
}

#[test]
fn a_truncated_6dof_log_reads_leniently_and_replays_its_complete_sweeps() {
    let task = short_task("plate-6dof", 4);
    let sc = scenario("ideal");
    let (path, rec) = recorded("trunc", &task, &sc, 2, RecordOptions::default());
    let bytes = std::fs::read(&path).unwrap();
    let cut = &bytes[..bytes.len() * 2 / 3];
    let e = read_log3_bytes(&path, cut, false).unwrap_err();
    assert!(matches!(e, RecordError::Truncated { .. }), "{e}");
    let log = read_log3_bytes(&path, cut, true).unwrap();
    assert!(log.incomplete.is_some());
    let k = log.observations.len();
    assert!(k > 0 && k < rec.sweeps.len(), "{k} of {}", rec.sweeps.len());
    assert!(log.summary.is_none());
    let r = replay3(&log, &ReplayOptions::default()).unwrap();
    assert_eq!(r.observations_used, k);
    assert!(r.log_exhausted && r.lost.is_none());
    assert_eq!(r.plan_mismatches, 0);
    // It matches the estimate recorded after its last complete sweep.
    assert_eq!(
        r.estimate.to_array(),
        log.estimates.last().unwrap().1.pose()
    );
}

#[test]
fn recording_options_and_mismatched_inputs_are_refused_clearly() {
    let task = short_task("plate-6dof", 2);
    let sc = scenario("ideal");
    let d = dir("refused");
    let path = d.join("ros2.mcap");
    let e = record_episode3(
        &task,
        &sc,
        1,
        &path,
        RecordOptions {
            profile: Profile::Ros2,
            ..Default::default()
        },
    )
    .unwrap_err();
    assert!(e.to_string().contains("rosbag2"), "{e}");
    assert!(!path.exists());
    // A planar task for a mesh scene, and the cloud subsampled by a fixed stride.
    let planar = TaskSpec::paper_rectangle(500, false).unwrap();
    let e =
        record_episode3(&planar, &sc, 1, &d.join("p.mcap"), RecordOptions::default()).unwrap_err();
    assert!(e.to_string().contains("6-DOF"), "{e}");
    let (path, _) = recorded(
        "stride",
        &task,
        &sc,
        1,
        RecordOptions {
            max_cloud_points: 150,
            ..Default::default()
        },
    );
    let log = read_log3(&path, false).unwrap();
    // 400 particles at stride ceil(400 / 150) = 3: 134 points.
    assert_eq!(log.clouds.last().unwrap().points.len(), 134);
    // A planar log is not a 6-DOF one.
    let planar_path = d.join("planar.mcap");
    let psc = Scenario::paper(1.0, ddafs_core::Pose2::new(0.62, 0.41, 0.7).unwrap()).unwrap();
    record_episode(&planar, &psc, 1, &planar_path, RecordOptions::default()).unwrap();
    let e = read_log3(&planar_path, false).unwrap_err();
    assert!(e.to_string().contains("not a 6-DOF setup"), "{e}");
    let _ = record::read_log(&planar_path, false).unwrap();
}
