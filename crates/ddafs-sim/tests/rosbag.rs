//! rosbag2 in and out: the `ros2` recording profile, bags replayed through the estimator,
//! and bad bags refused with the named errors.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use ddafs_core::{Pose2, TaskSpec};
use ddafs_sim::record::ros_msgs::{
    schema_text, BoolMsg, Header, MarkerArray, PointCloud2, PoseStamped, PoseWithCovarianceStamped,
    Quaternion, RosMessage, StringMsg, TfMessage, TransformStamped, Vector3, WrenchStamped,
};
use ddafs_sim::record::{
    read_bag, record_episode, replay_file, BagOptions, MoveSource, Profile, RecordError,
    RecordOptions, ReplayOptions,
};
use ddafs_sim::{EpisodeRecord, Scenario};

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ddafs-rosbag-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn arm_setup() -> (TaskSpec, Scenario) {
    let task = TaskSpec::paper_rectangle(1000, false).unwrap();
    let mut scenario = Scenario::paper(1.0, Pose2::new(0.62, 0.41, 0.7).unwrap()).unwrap();
    scenario.sensor = "arm".parse().unwrap();
    (task, scenario)
}

fn ros2_episode(name: &str) -> (PathBuf, EpisodeRecord) {
    let (task, scenario) = arm_setup();
    let path = dir(name).join("ep.mcap");
    let opts = RecordOptions {
        profile: Profile::Ros2,
        ..Default::default()
    };
    let rec = record_episode(&task, &scenario, 3, &path, opts).unwrap();
    (path, rec)
}

fn same_estimate(a: &ddafs_core::task::Estimate, b: &ddafs_core::task::Estimate) -> bool {
    a.x.to_bits() == b.x.to_bits()
        && a.y.to_bits() == b.y.to_bits()
        && a.yaw.map(f64::to_bits) == b.yaw.map(f64::to_bits)
        && a.covariance == b.covariance
}

#[test]
fn a_ros2_recording_of_an_arm_episode_replays_to_its_estimate() {
    let (path, rec) = ros2_episode("replay");
    // The file is a rosbag2 MCAP: profile ros2, ros2msg schemas, CDR messages, and every
    // message decodes as its type.
    let bytes = std::fs::read(&path).unwrap();
    let mut per_topic: BTreeMap<String, usize> = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let schema = m.channel.schema.as_ref().unwrap();
        assert_eq!(schema.encoding, "ros2msg");
        assert_eq!(m.channel.message_encoding, "cdr");
        assert_eq!(
            String::from_utf8(schema.data.to_vec()).unwrap(),
            schema_text(&schema.name).unwrap()
        );
        let ok = match schema.name.as_str() {
            "tf2_msgs/msg/TFMessage" => TfMessage::decode(&m.data).is_ok(),
            "geometry_msgs/msg/WrenchStamped" => WrenchStamped::decode(&m.data).is_ok(),
            "visualization_msgs/msg/MarkerArray" => MarkerArray::decode(&m.data).is_ok(),
            "geometry_msgs/msg/PoseWithCovarianceStamped" => {
                PoseWithCovarianceStamped::decode(&m.data).is_ok()
            }
            "sensor_msgs/msg/PointCloud2" => PointCloud2::decode(&m.data).is_ok(),
            "std_msgs/msg/Bool" => BoolMsg::decode(&m.data).is_ok(),
            "std_msgs/msg/String" => StringMsg::decode(&m.data).is_ok(),
            other => panic!("unexpected type {other}"),
        };
        assert!(ok, "{} on {}", schema.name, m.channel.topic);
        *per_topic.entry(m.channel.topic.clone()).or_default() += 1;
    }
    assert_eq!(per_topic["/wrench"], rec.wrenches.len());
    assert_eq!(per_topic["/estimate"], rec.sweeps.len());
    assert_eq!(per_topic["/ddafs/guarded_move"], 2 * rec.sweeps.len());
    let summary = mcap::read::Summary::read(&bytes).unwrap().unwrap();
    assert!(summary.chunk_indexes.len() >= rec.sweeps.len());
    // Moves from the Bool topic: bit for bit the episode's estimate, contacts recomputed
    // from the wrenches by the arm's own code.
    let (log, r) = replay_file(&path, &ReplayOptions::default()).unwrap();
    assert!(log.bag);
    assert_eq!(r.observations_in_log, rec.sweeps.len());
    assert!(same_estimate(&r.estimate, &rec.estimate));
    assert_eq!(r.matches_recording, Some(true));
    assert_eq!(r.plan_mismatches, 0);
    for (o, s) in log.observations.iter().zip(&rec.sweeps) {
        assert_eq!(
            o.1.travelled.start,
            [s.executed.start().x, s.executed.start().y]
        );
        assert_eq!(o.1.travelled.end, [s.executed.end().x, s.executed.end().y]);
    }
    // Moves from the tool's motion: the same moves, the same estimate.
    let mut opts = ReplayOptions::default();
    opts.bag.moves = MoveSource::Motion;
    let (mlog, m) = replay_file(&path, &opts).unwrap();
    let blocked = rec.sweeps.iter().filter(|s| s.blocked).count();
    assert_eq!(mlog.observations.len() + blocked, rec.sweeps.len());
    if blocked == 0 {
        assert!(same_estimate(&m.estimate, &rec.estimate));
    }
    // A task given explicitly (checks off, as for any robot's bag) gives it too.
    let (task, scenario) = arm_setup();
    let explicit = ReplayOptions {
        task: Some(task),
        shape: Some(scenario.shape.clone()),
        table: Some(scenario.table),
        seed: Some(3),
        ..Default::default()
    };
    let (_, e) = replay_file(&path, &explicit).unwrap();
    assert!(same_estimate(&e.estimate, &rec.estimate));
    // Another stop threshold reads the same wrenches differently.
    let mut low = ReplayOptions::default();
    low.bag.arm = Some(ddafs_sim::arm::ArmConfig {
        threshold: 20.0,
        ..Default::default()
    });
    let (_, l) = replay_file(&path, &low).unwrap();
    assert_eq!(l.matches_recording, Some(false));
    // A truncated bag is a truncation, with how many messages were read.
    let cut = dir("replay").join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let err = replay_file(&cut, &ReplayOptions::default()).unwrap_err();
    assert!(matches!(err, RecordError::Truncated { .. }), "{err}");
    assert!(err.to_string().contains("cut.mcap"), "{err}");
    // Leniently, its complete chunks replay: the moves before the cut (a move the cut
    // interrupted is dropped), the estimate of the sweeps they hold.
    let lenient = ReplayOptions {
        lenient: true,
        ..Default::default()
    };
    let (clog, c) = replay_file(&cut, &lenient).unwrap();
    assert!(clog.incomplete.is_some());
    assert!(c.observations_in_log >= 1 && c.observations_in_log < rec.sweeps.len());
    assert!(c.log_exhausted);
}

/// A small rosbag2 MCAP file of `msgs` (topic, type, log time, CDR bytes).
fn write_bag(path: &Path, msgs: &[(&str, &str, u64, Vec<u8>)]) {
    let f = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut w = mcap::WriteOptions::new().profile("ros2").create(f).unwrap();
    let mut ids = BTreeMap::new();
    for (topic, ty, t, data) in msgs {
        let id = *ids.entry(topic.to_string()).or_insert_with(|| {
            let text = schema_text(ty).unwrap_or_default();
            let s = w.add_schema(ty, "ros2msg", text.as_bytes()).unwrap();
            w.add_channel(s, topic, "cdr", &BTreeMap::new()).unwrap()
        });
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: id,
                sequence: 0,
                log_time: *t,
                publish_time: *t,
            },
            data,
        )
        .unwrap();
    }
    w.finish().unwrap();
}

fn wrench(ns: u64, fz: f64) -> Vec<u8> {
    WrenchStamped {
        header: Header::new(ns, "ft"),
        force: Vector3::new(0.0, 0.0, fz),
        torque: Vector3::default(),
    }
    .encode()
}

fn tip(ns: u64, x: f64) -> Vec<u8> {
    TfMessage {
        transforms: vec![TransformStamped {
            header: Header::new(ns, "table"),
            child_frame_id: "tip".into(),
            translation: Vector3::new(x, 0.5, 0.05),
            rotation: Quaternion::default(),
        }],
    }
    .encode()
}

/// One free guarded move from x = 0.1 to 0.2, 1 kHz, marked on the Bool topic.
fn good_bag() -> Vec<(&'static str, &'static str, u64, Vec<u8>)> {
    let ms = 1_000_000u64;
    let mut m = vec![(
        "/ddafs/guarded_move",
        "std_msgs/msg/Bool",
        0,
        BoolMsg { data: true }.encode(),
    )];
    m.push(("/tf", "tf2_msgs/msg/TFMessage", 0, tip(0, 0.1)));
    for k in 1..=100 {
        m.push((
            "/tf",
            "tf2_msgs/msg/TFMessage",
            k * ms,
            tip(k * ms, 0.1 + 0.001 * k as f64),
        ));
        m.push((
            "/wrench",
            "geometry_msgs/msg/WrenchStamped",
            k * ms,
            wrench(k * ms, 0.5),
        ));
    }
    m.push((
        "/ddafs/guarded_move",
        "std_msgs/msg/Bool",
        100 * ms,
        BoolMsg { data: false }.encode(),
    ));
    m
}

#[test]
fn bad_bags_give_the_named_errors() {
    let d = dir("bad");
    let opts = BagOptions::default();
    let path = d.join("good.mcap");
    write_bag(&path, &good_bag());
    let b = read_bag(&path, &opts, false).unwrap();
    assert_eq!(b.moves.len(), 1);
    assert!(b.moves_from_topic);
    let o = &b.log.observations[0].1;
    assert_eq!(o.travelled.start, [0.1, 0.5]);
    assert!((o.travelled.end[0] - 0.2).abs() < 1e-12);
    assert_eq!(b.log.wrenches.len(), 100);

    // The wrench topic with another type.
    let mut m2 = good_bag();
    for x in m2.iter_mut().filter(|x| x.0 == "/wrench") {
        x.1 = "std_msgs/msg/String";
    }
    let p = d.join("type.mcap");
    write_bag(&p, &m2);
    let e = read_bag(&p, &opts, false).unwrap_err();
    assert!(
        matches!(&e, RecordError::UnknownMessageType { topic, .. } if topic == "/wrench"),
        "{e}"
    );
    assert!(e.to_string().contains("std_msgs/msg/String"), "{e}");

    // No wrenches, no poses, no tool frame.
    let p = d.join("nowrench.mcap");
    write_bag(
        &p,
        &good_bag()
            .into_iter()
            .filter(|x| x.0 != "/wrench")
            .collect::<Vec<_>>(),
    );
    let e = read_bag(&p, &opts, false).unwrap_err();
    assert!(
        matches!(&e, RecordError::BagMissingTopic { topic, .. } if topic == "/wrench"),
        "{e}"
    );
    let p = d.join("notf.mcap");
    write_bag(
        &p,
        &good_bag()
            .into_iter()
            .filter(|x| x.0 != "/tf")
            .collect::<Vec<_>>(),
    );
    let e = read_bag(&p, &opts, false).unwrap_err();
    assert!(
        matches!(&e, RecordError::BagMissingTopic { topic, .. } if topic == "/tf"),
        "{e}"
    );
    let mut other = opts.clone();
    other.tool_frame = "tool0".into();
    let e = read_bag(&path, &other, false).unwrap_err();
    assert!(
        matches!(&e, RecordError::MissingFrame { frame, .. } if frame == "tool0"),
        "{e}"
    );
    assert!(e.to_string().contains("\"tip\""), "{e}");
    let mut other = opts.clone();
    other.moves = MoveSource::Topic;
    other.move_topic = "/moves".into();
    let e = read_bag(&path, &other, false).unwrap_err();
    assert!(
        matches!(&e, RecordError::BagMissingTopic { topic, .. } if topic == "/moves"),
        "{e}"
    );

    // A clock jump backwards on the wrench stream names the topic and the times.
    let mut m = good_bag();
    let i = m.iter().rposition(|x| x.0 == "/wrench").unwrap();
    m[i].3 = wrench(10_000_000, 0.5);
    let p = d.join("jump.mcap");
    write_bag(&p, &m);
    let e = read_bag(&p, &opts, false).unwrap_err();
    assert!(
        matches!(&e, RecordError::ClockJump { topic, index: 99, .. } if topic == "/wrench"),
        "{e}"
    );
    assert!(e.to_string().contains("t = 0.010000000 s"), "{e}");
    // A gap in the stream inside a move is a jump forwards.
    let m: Vec<_> = good_bag()
        .into_iter()
        .filter(|x| !(x.0 == "/wrench" && (10_000_000..=60_000_000).contains(&x.2)))
        .collect();
    let p = d.join("gap.mcap");
    write_bag(&p, &m);
    let mut tight = opts.clone();
    tight.max_gap = 0.02;
    let e = read_bag(&p, &tight, false).unwrap_err();
    assert!(matches!(&e, RecordError::ClockJump { .. }), "{e}");
    assert!(e.to_string().contains("inside move 0"), "{e}");
    // A pose missing around a wrench sample names the frame and the time.
    let m: Vec<_> = good_bag()
        .into_iter()
        .filter(|x| !(x.0 == "/tf" && (10_000_000..=80_000_000).contains(&x.2)))
        .collect();
    let p = d.join("nopose.mcap");
    write_bag(&p, &m);
    let e = read_bag(&p, &tight, false).unwrap_err();
    assert!(
        matches!(&e, RecordError::MissingFrame { frame, .. } if frame == "tip"),
        "{e}"
    );
    assert!(e.to_string().contains("at t = 0.0"), "{e}");
    // A move that never ends: the bag was cut inside it.
    let mut m = good_bag();
    m.pop();
    let p = d.join("open.mcap");
    write_bag(&p, &m);
    let e = read_bag(&p, &opts, false).unwrap_err();
    assert!(e.to_string().contains("ends inside the move"), "{e}");
    // A message that does not decode names its topic and index.
    let mut m = good_bag();
    m[1].3.truncate(10);
    let p = d.join("short.mcap");
    write_bag(&p, &m);
    let e = read_bag(&p, &opts, false).unwrap_err();
    assert!(
        matches!(&e, RecordError::BadMessage { topic, index: 0, .. } if topic == "/tf"),
        "{e}"
    );
}

#[test]
fn poses_from_pose_stamped_and_chains_of_frames() {
    let d = dir("poses");
    let ms = 1_000_000u64;
    // The tool in a chain world -> table (static), world -> base -> tip.
    let tf = |ns: u64, parent: &str, child: &str, x: f64| TfMessage {
        transforms: vec![TransformStamped {
            header: Header::new(ns, parent),
            child_frame_id: child.into(),
            translation: Vector3::new(x, 0.0, 0.0),
            rotation: Quaternion::default(),
        }],
    };
    let mut m: Vec<(&str, &str, u64, Vec<u8>)> =
        good_bag().into_iter().filter(|x| x.0 != "/tf").collect();
    m.push((
        "/tf_static",
        "tf2_msgs/msg/TFMessage",
        0,
        tf(0, "world", "table", 1.0).encode(),
    ));
    for k in 0..=100 {
        let mut t = tf(k * ms, "world", "base", 2.0);
        t.transforms.push(TransformStamped {
            header: Header::new(k * ms, "base"),
            child_frame_id: "tip".into(),
            translation: Vector3::new(0.001 * k as f64, 0.5, 0.05),
            rotation: Quaternion::default(),
        });
        m.push(("/tf", "tf2_msgs/msg/TFMessage", k * ms, t.encode()));
    }
    m.sort_by_key(|x| x.2);
    let p = d.join("chain.mcap");
    write_bag(&p, &m);
    let b = read_bag(&p, &BagOptions::default(), false).unwrap();
    let o = &b.log.observations[0].1;
    assert!(
        (o.travelled.start[0] - 1.0).abs() < 1e-12,
        "{:?}",
        o.travelled
    );
    assert!(
        (o.travelled.end[0] - 1.1).abs() < 1e-12,
        "{:?}",
        o.travelled
    );
    // PoseStamped instead of TF; another frame is refused by name.
    let mut m: Vec<(&str, &str, u64, Vec<u8>)> =
        good_bag().into_iter().filter(|x| x.0 != "/tf").collect();
    for k in 0..=100 {
        let pose = PoseStamped {
            header: Header::new(k * ms, "table"),
            pose: ddafs_sim::record::ros_msgs::Pose::planar(0.3 + 0.001 * k as f64, 0.5, 0.05, 0.0),
        };
        m.push((
            "/tool_pose",
            "geometry_msgs/msg/PoseStamped",
            k * ms,
            pose.encode(),
        ));
    }
    m.sort_by_key(|x| x.2);
    let p = d.join("pose.mcap");
    write_bag(&p, &m);
    let mut opts = BagOptions {
        pose_topic: Some("/tool_pose".into()),
        ..Default::default()
    };
    let b = read_bag(&p, &opts, false).unwrap();
    assert_eq!(b.log.observations[0].1.travelled.start, [0.3, 0.5]);
    opts.table_frame = "world".into();
    let e = read_bag(&p, &opts, false).unwrap_err();
    assert!(matches!(&e, RecordError::MissingFrame { .. }), "{e}");
    assert!(e.to_string().contains("in frame \"table\""), "{e}");
}

#[test]
fn a_bag_directory_is_read_from_its_metadata() {
    let d = dir("bagdir").join("bag");
    std::fs::create_dir_all(&d).unwrap();
    write_bag(&d.join("bag_0.mcap"), &good_bag());
    std::fs::write(
        d.join("metadata.yaml"),
        "rosbag2_bagfile_information:\n  version: 8\n  storage_identifier: mcap\n  relative_file_paths:\n    - bag_0.mcap\n  compression_mode: ''\n",
    )
    .unwrap();
    let b = read_bag(&d, &BagOptions::default(), false).unwrap();
    assert_eq!(b.moves.len(), 1);
    std::fs::write(
        d.join("metadata.yaml"),
        "rosbag2_bagfile_information:\n  storage_identifier: sqlite3\n  relative_file_paths:\n    - bag_0.db3\n",
    )
    .unwrap();
    let e = read_bag(&d, &BagOptions::default(), false).unwrap_err();
    assert!(matches!(&e, RecordError::NotABag { .. }), "{e}");
    assert!(e.to_string().contains("sqlite3"), "{e}");
    std::fs::remove_file(d.join("metadata.yaml")).unwrap();
    let e = read_bag(&d, &BagOptions::default(), false).unwrap_err();
    assert!(e.to_string().contains("metadata.yaml"), "{e}");
}
