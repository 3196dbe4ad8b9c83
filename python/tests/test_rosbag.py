"""rosbag2 in and out, checked with the independent `rosbags` library: bags that rosbags
writes from an arm episode's wrench stream and tool poses replay through ddafs to the
episode's estimate; every message of ddafs's `ros2` profile deserialises in rosbags (with
its own Humble type store and with the schema text in the file); bad bags give the named
errors."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2 import Reader, Writer
from rosbags.rosbag2.enums import StoragePlugin
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

import ddafs
from ddafs import DdafsError

TABLE = (0.0, 0.0, 1.0, 1.0)
TRUTH = (0.62, 0.41, 0.7)
SEED = 3
GAP_NS = 500_000_000  # a transfer between two sweeps
LIFT = 0.1

TS = get_typestore(Stores.ROS2_HUMBLE)
T = TS.types
Time = T["builtin_interfaces/msg/Time"]
Header = T["std_msgs/msg/Header"]
Vector3 = T["geometry_msgs/msg/Vector3"]
Quaternion = T["geometry_msgs/msg/Quaternion"]


def stamp(ns: int):
    return Header(stamp=Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000), frame_id="")


@pytest.fixture(scope="module")
def arm_episode():
    task = ddafs.TaskSpec.paper_rectangle(particles=1000, mode="ddafs")
    shape = ddafs.Rectangle(0.25, 0.15)
    scene = ddafs.Scenario(shape, TRUTH, table=TABLE, sensor="arm")
    episode = ddafs.run_episode(task, scene, seed=SEED)
    assert episode.found and episode.wrenches.shape[0] > 1000
    return task, shape, episode


def tool_track(episode):
    """The episode's tool poses and wrenches on a bag clock with a lifted transfer of
    GAP_NS between sweeps: (tf samples [(ns, x, y, z)], wrenches [(ns, f, t)], moves)."""
    w = episode.wrenches
    poses, wrenches, moves = [], [], []
    t_prev_end = None
    for k, rec in enumerate(episode.sweep_records):
        mine = w[w[:, 1] == k]
        offset = k * GAP_NS
        if len(mine):
            start = round((mine[0, 0] - 1e-3) * 1e9) + offset
            end = round(mine[-1, 0] * 1e9) + offset
        else:
            start = end = (t_prev_end or 0) + GAP_NS
        sx, sy = rec.executed.start
        z = 0.05
        if t_prev_end is not None:
            px, py = episode.sweep_records[k - 1].executed.end
            poses.append((t_prev_end + GAP_NS // 5, px, py, z + LIFT))
            poses.append((start - GAP_NS // 5, sx, sy, z + LIFT))
        poses.append((start, sx, sy, z))
        for row in mine:
            ns = round(row[0] * 1e9) + offset
            wrenches.append((ns, row[2:5], row[5:8]))
            poses.append((ns, row[8], row[9], row[10]))
        moves.append((start, end))
        t_prev_end = end
    return poses, wrenches, moves


def write_bag(path: Path, episode, *, tf=True, markers=True, wrench_type=None):
    """A rosbag2 directory (MCAP storage) written by rosbags from the episode's streams."""
    poses, wrenches, moves = tool_track(episode)
    msgs = []
    with Writer(path, version=8, storage_plugin=StoragePlugin.MCAP) as writer:
        wt = wrench_type or "geometry_msgs/msg/WrenchStamped"
        cw = writer.add_connection("/wrench", wt, typestore=TS)
        if tf:
            cp = writer.add_connection("/tf", "tf2_msgs/msg/TFMessage", typestore=TS)
        else:
            cp = writer.add_connection("/tool_pose", "geometry_msgs/msg/PoseStamped", typestore=TS)
        cm = writer.add_connection("/ddafs/guarded_move", "std_msgs/msg/Bool", typestore=TS)
        for ns, x, y, z in poses:
            h = stamp(ns)
            h.frame_id = "table"
            if tf:
                m = T["tf2_msgs/msg/TFMessage"](
                    transforms=[
                        T["geometry_msgs/msg/TransformStamped"](
                            header=h,
                            child_frame_id="tip",
                            transform=T["geometry_msgs/msg/Transform"](
                                translation=Vector3(x=x, y=y, z=z),
                                rotation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0),
                            ),
                        )
                    ]
                )
                msgs.append((ns, 1, cp, TS.serialize_cdr(m, "tf2_msgs/msg/TFMessage")))
            else:
                m = T["geometry_msgs/msg/PoseStamped"](
                    header=h,
                    pose=T["geometry_msgs/msg/Pose"](
                        position=T["geometry_msgs/msg/Point"](x=x, y=y, z=z),
                        orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0),
                    ),
                )
                msgs.append((ns, 1, cp, TS.serialize_cdr(m, "geometry_msgs/msg/PoseStamped")))
        for ns, f, t in wrenches:
            h = stamp(ns)
            h.frame_id = "ft_sensor"
            if wt == "geometry_msgs/msg/WrenchStamped":
                m = T[wt](
                    header=h,
                    wrench=T["geometry_msgs/msg/Wrench"](
                        force=Vector3(x=f[0], y=f[1], z=f[2]),
                        torque=Vector3(x=t[0], y=t[1], z=t[2]),
                    ),
                )
            else:
                m = T[wt](data="not a wrench")
            msgs.append((ns, 2, cw, TS.serialize_cdr(m, wt)))
        if markers:
            for a, b in moves:
                msgs.append((a, 0, cm, TS.serialize_cdr(T["std_msgs/msg/Bool"](data=True), "std_msgs/msg/Bool")))
                msgs.append((b, 3, cm, TS.serialize_cdr(T["std_msgs/msg/Bool"](data=False), "std_msgs/msg/Bool")))
        msgs.sort(key=lambda m: (m[0], m[1]))
        for ns, _, conn, data in msgs:
            writer.write(conn, ns, data)
    return moves


def same_estimate(r, episode):
    x, y, yaw = r["estimate"]
    ex, ey, eyaw = episode.estimate
    return (x, y, yaw) == (ex, ey, eyaw) and np.array_equal(r["covariance"], episode.covariance)


def test_a_rosbags_bag_of_an_arm_episode_replays_to_its_estimate(arm_episode, tmp_path):
    task, shape, episode = arm_episode
    bag = tmp_path / "bag"
    moves = write_bag(bag, episode)
    assert (bag / "metadata.yaml").is_file()
    r = ddafs.replay_log(bag, task=task, shape=shape, table=TABLE, seed=SEED)
    assert r["moves_from_bag"] is True
    assert r["observations_in_log"] == len(moves) == episode.sweeps
    assert same_estimate(r, episode), (r["estimate"], episode.estimate)
    # The moves found from the tool's motion alone (no Bool topic), and the pose from
    # geometry_msgs/msg/PoseStamped instead of TF: the same estimate.
    if not any(s.blocked for s in episode.sweep_records):
        bag2 = tmp_path / "bag2"
        write_bag(bag2, episode, tf=False, markers=False)
        r2 = ddafs.replay_log(
            bag2, task=task, shape=shape, table=TABLE, seed=SEED, bag={"pose_topic": "/tool_pose"}
        )
        assert r2["observations_in_log"] == episode.sweeps
        assert same_estimate(r2, episode)
    # Another stop threshold reads the same wrenches to another estimate.
    r3 = ddafs.replay_log(bag, task=task, shape=shape, table=TABLE, seed=SEED, arm={"threshold": 20.0})
    assert r3["estimate"] != r["estimate"]


def test_ddafs_ros2_recordings_deserialise_in_rosbags(arm_episode, tmp_path):
    task, shape, episode = arm_episode
    scene = ddafs.Scenario(shape, TRUTH, table=TABLE, sensor="arm")
    path = tmp_path / "ep.mcap"
    again = ddafs.run_episode(task, scene, seed=SEED, record=path, profile="ros2")
    assert again.estimate == episode.estimate
    expected = {
        "/tf": "tf2_msgs/msg/TFMessage",
        "/tf_static": "tf2_msgs/msg/TFMessage",
        "/wrench": "geometry_msgs/msg/WrenchStamped",
        "/scene": "visualization_msgs/msg/MarkerArray",
        "/estimate": "geometry_msgs/msg/PoseWithCovarianceStamped",
        "/belief/particles": "sensor_msgs/msg/PointCloud2",
        "/ddafs/guarded_move": "std_msgs/msg/Bool",
        "/ddafs/setup": "std_msgs/msg/String",
        "/ddafs/summary": "std_msgs/msg/String",
    }
    counts: dict[str, int] = {}
    # A type store built only from the schema texts in the file: they must be complete.
    own = get_typestore(Stores.EMPTY)
    with Reader(path) as reader:
        topics = {c.topic: c.msgtype for c in reader.connections}
        assert topics == expected
        for c in reader.connections:
            assert c.msgdef.format.name == "MSG" or c.msgdef.data
            own.register(get_types_from_msg(c.msgdef.data, c.msgtype))
        for conn, t, raw in reader.messages():
            msg = TS.deserialize_cdr(raw, conn.msgtype)
            mine = own.deserialize_cdr(raw, conn.msgtype)
            assert type(msg).__name__.split("__")[-1] == type(mine).__name__.split("__")[-1]
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
            if conn.topic == "/wrench":
                assert msg.header.frame_id == "ft_sensor"
            if conn.topic == "/belief/particles":
                assert [f.name for f in msg.fields] == ["x", "y", "z", "yaw", "weight"]
                assert msg.point_step == 20 and len(msg.data) == 20 * msg.width
            if conn.topic == "/estimate":
                last = msg
            if conn.topic == "/scene":
                assert {m.ns for m in msg.markers} >= {"table", "object_true"}
    assert counts["/wrench"] == episode.wrenches.shape[0]
    assert counts["/estimate"] == episode.sweeps
    x, y, yaw = episode.estimate
    assert (last.pose.pose.position.x, last.pose.pose.position.y) == (x, y)
    assert math.isclose(2 * math.atan2(last.pose.pose.orientation.z, last.pose.pose.orientation.w), yaw, abs_tol=1e-12)
    cov = np.array(last.pose.covariance).reshape(6, 6)
    assert cov[0, 0] == episode.covariance[0, 0] and cov[5, 5] == episode.covariance[2, 2]
    # And ddafs replays its own bag, with its setup, to the recorded estimate bit for bit.
    r = ddafs.replay_log(path)
    assert r["moves_from_bag"] and r["matches_recording"] is True


def test_bad_bags_give_the_named_errors(arm_episode, tmp_path):
    task, shape, episode = arm_episode
    kw = dict(task=task, shape=shape, table=TABLE, seed=SEED)
    bad = tmp_path / "wrongtype"
    write_bag(bad, episode, wrench_type="std_msgs/msg/String")
    with pytest.raises(DdafsError, match=r"topic /wrench has message type std_msgs/msg/String"):
        ddafs.replay_log(bad, **kw)
    bag = tmp_path / "bag"
    write_bag(bag, episode)
    with pytest.raises(DdafsError, match=r"topic /ft: contacts are computed from the wrist wrench"):
        ddafs.replay_log(bag, bag={"wrench_topic": "/ft"}, **kw)
    with pytest.raises(DdafsError, match=r"frame tool0 on /tf: no transform has it as child"):
        ddafs.replay_log(bag, bag={"tool_frame": "tool0"}, **kw)
    with pytest.raises(DdafsError, match=r"topic /moves: moves=topic"):
        ddafs.replay_log(bag, bag={"moves": "topic", "move_topic": "/moves"}, **kw)
    with pytest.raises(DdafsError, match=r"unknown bag option \"nope\""):
        ddafs.replay_log(bag, bag={"nope": 1}, **kw)
    # Truncated: the storage file cut in half.
    (mcap_file,) = bag.glob("*.mcap")
    data = mcap_file.read_bytes()
    mcap_file.write_bytes(data[: len(data) // 2])
    with pytest.raises(DdafsError, match=r"truncated MCAP file"):
        ddafs.replay_log(bag, **kw)
    # A directory that is not a bag.
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(DdafsError, match=r"not a rosbag2 MCAP bag: no readable metadata.yaml"):
        ddafs.replay_log(empty, **kw)
    # Stamps that run backwards on the wrench stream: a clock jump naming the topic.
    jump = tmp_path / "jump"
    poses, wrenches, moves = tool_track(episode)
    with Writer(jump, version=8, storage_plugin=StoragePlugin.MCAP) as writer:
        cw = writer.add_connection("/wrench", "geometry_msgs/msg/WrenchStamped", typestore=TS)
        for i, ns in enumerate([2_000_000, 1_000_000]):
            h = stamp(ns)
            m = T["geometry_msgs/msg/WrenchStamped"](
                header=h,
                wrench=T["geometry_msgs/msg/Wrench"](force=Vector3(x=0.0, y=0.0, z=1.0), torque=Vector3(x=0.0, y=0.0, z=0.0)),
            )
            writer.write(cw, 2_000_000 + i, TS.serialize_cdr(m, "geometry_msgs/msg/WrenchStamped"))
    with pytest.raises(DdafsError, match=r"clock jump on /wrench at message 1: from t = 0.002000000 s to t = 0.001000000 s"):
        ddafs.replay_log(jump, **kw)
