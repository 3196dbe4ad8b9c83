"""Recording 6-DOF episodes to MCAP from Python: the official mcap reader (CRCs checked,
Foxglove protobuf schemas decoded), read_episode's 3-D dict, and replay_log bit for bit."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from mcap.decoder import DecoderFactory as _DecoderFactory
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoderFactory

import ddafs
from ddafs import DdafsError

TABLE = (0.0, 0.0, 0.5, 0.8)
TRUTH = (0.26, 0.38, 0.006, 0.03, -0.04, 0.9)

FOXGLOVE_TOPICS = {
    "/tf": "foxglove.FrameTransforms",
    "/scene": "foxglove.SceneUpdate",
    "/belief/particles": "foxglove.PointCloud",
    "/belief/grid": "foxglove.Grid",
    "/estimate": "foxglove.PoseInFrame",
    "/events": "foxglove.Log",
}
# Each subtask's own belief topic: /ddafs/subtask/<index>-<name>/belief.
SUBTASK_TOPICS = {
    "/ddafs/subtask/0-S1/belief": "foxglove.Grid",
    "/ddafs/subtask/1-S2/belief": "foxglove.PointCloud",
    "/ddafs/subtask/2-S3/belief": "foxglove.PointCloud",
}
JSON_TOPICS = {
    "/ddafs/setup": "ddafs.Setup3",
    "/ddafs/observation": "ddafs.Observation3",
    "/ddafs/estimate": "ddafs.Estimate3",
    "/ddafs/summary": "ddafs.Summary3",
}


class JsonDecoderFactory(_DecoderFactory):
    """Decodes ddafs's own JSON-schema topics."""

    def decoder_for(self, message_encoding, schema):
        if message_encoding == "json" and schema is not None and schema.encoding == "jsonschema":
            return lambda data: json.loads(data)
        return None


def vblock():
    return ddafs.Mesh.v_block(0.16, 0.10, 0.10, 0.05, 0.025, 0.03)


def rpy_quaternion(roll, pitch, yaw):
    """(x, y, z, w) of R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    )


@pytest.fixture(scope="module")
def task():
    return ddafs.TaskSpec.builtin("plate-6dof")


@pytest.fixture(scope="module")
def scenario():
    return ddafs.Scenario(vblock(), TRUTH, TABLE)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory, task, scenario):
    path = tmp_path_factory.mktemp("rec3") / "ep.mcap"
    ep = ddafs.run_episode(task, scenario, 3, record=path)
    return path, ep


def decoded_messages(path):
    with open(path, "rb") as f:
        reader = make_reader(
            f,
            validate_crcs=True,
            decoder_factories=[ProtobufDecoderFactory(), JsonDecoderFactory()],
        )
        return [
            (channel.topic, schema, message, obj)
            for schema, channel, message, obj in reader.iter_decoded_messages()
        ]


def test_recording_does_not_change_the_episode_and_is_deterministic(
    recorded, task, scenario, tmp_path
):
    path, ep = recorded
    plain = ddafs.run_episode(task, scenario, 3)
    assert ep.estimate == plain.estimate and len(ep.estimate) == 6
    assert ep.sweeps == plain.sweeps
    again = tmp_path / "again.mcap"
    ddafs.run_episode(task, scenario, 3, record=again)
    assert again.read_bytes() == path.read_bytes()


def test_official_reader_decodes_every_topic_of_a_6dof_log(recorded, scenario):
    path, ep = recorded
    msgs = decoded_messages(path)
    counts: dict[str, int] = {}
    for topic, schema, _, obj in msgs:
        counts[topic] = counts.get(topic, 0) + 1
        if topic in FOXGLOVE_TOPICS or topic in SUBTASK_TOPICS:
            want = FOXGLOVE_TOPICS.get(topic) or SUBTASK_TOPICS[topic]
            assert schema.name == want and schema.encoding == "protobuf"
        else:
            assert schema.name == JSON_TOPICS[topic] and schema.encoding == "jsonschema"
            assert isinstance(obj, dict)
    n = ep.sweeps
    s1 = sum(1 for s in ep.sweeps3 if s["subtask"] == 0)
    assert counts["/ddafs/observation"] == n
    assert counts["/ddafs/estimate"] == n
    assert counts["/estimate"] == n
    assert counts["/tf"] == n + 1
    assert counts["/scene"] == n + 1
    assert counts["/belief/grid"] == s1
    assert counts["/belief/particles"] == n - s1 + 1
    # S1's grids on its own topic; S2's and S3's particles on theirs.
    assert counts["/ddafs/subtask/0-S1/belief"] == s1
    assert (
        counts["/ddafs/subtask/1-S2/belief"] + counts["/ddafs/subtask/2-S3/belief"]
        == counts["/belief/particles"]
    )
    assert counts["/events"] == len(ep.events)
    assert counts["/ddafs/setup"] == counts["/ddafs/summary"] == 1
    assert "/wrench" not in counts
    # The scene draws the mesh as a triangle list: three points a triangle.
    tris = len(scenario.mesh.triangles)
    scenes = [o for t, _, _, o in msgs if t == "/scene"]
    ents = {e.id: e for e in scenes[-1].entities}
    assert len(ents["object_true"].triangles[0].points) == 3 * tris
    assert len(ents["object_estimate"].triangles[0].points) == 3 * tris
    assert ents["object_estimate"].frame_id == "object_estimate"
    assert len(ents["plate"].triangles[0].points) == 6
    assert len(ents["sweeps_executed"].lines[0].points) == 2 * n
    # The frames carry the full 6-DOF rotation (REP 103 fixed-axis roll, pitch, yaw).
    tf = [o for t, _, _, o in msgs if t == "/tf"][0]
    true = next(f for f in tf.transforms if f.child_frame_id == "object_true")
    q = true.rotation
    np.testing.assert_allclose((q.x, q.y, q.z, q.w), rpy_quaternion(*TRUTH[3:]), atol=1e-12)
    assert (true.translation.x, true.translation.y, true.translation.z) == TRUTH[:3]
    last = [o for t, _, _, o in msgs if t == "/tf"][-1]
    assert {f.child_frame_id for f in last.transforms} == {
        "table",
        "object_true",
        "tip",
        "object_estimate",
    }
    pose = [o for t, _, _, o in msgs if t == "/estimate"][-1].pose
    assert (pose.position.x, pose.position.y, pose.position.z) == tuple(ep.estimate[:3])
    # S3's particles: float32 x y z roll pitch yaw weight, weights summing to 1.
    cloud = [o for t, _, _, o in msgs if t == "/belief/particles"][-1]
    assert [f.name for f in cloud.fields] == ["x", "y", "z", "roll", "pitch", "yaw", "weight"]
    pts = np.frombuffer(cloud.data, dtype=np.float32).reshape(-1, 7)
    assert len(pts) == 4000
    assert pts[:, 6].sum() == pytest.approx(1.0, abs=1e-3)
    setup = [o for t, _, _, o in msgs if t == "/ddafs/setup"][0]
    assert setup["dofs"] == 6 and setup["truth"] == list(TRUTH)
    assert len(setup["mesh"]["triangles"]) == tris


def test_read_episode_returns_the_3d_dict(recorded, scenario):
    path, ep = recorded
    d = ddafs.read_episode(path)
    n = ep.sweeps
    assert d["dofs"] == 6 and d["incomplete"] is None
    assert d["planned"].shape == (n, 2, 3) and d["travelled"].shape == (n, 2, 3)
    for s, plan, trav in zip(ep.sweeps3, d["planned"], d["travelled"]):
        np.testing.assert_array_equal(plan, s["planned"])
        np.testing.assert_array_equal(trav[1], s["stop"])
    has = d["has_contact"]
    np.testing.assert_array_equal(has, [s["contact"] is not None for s in ep.sweeps3])
    assert d["contact_point"].shape == (n, 3) and np.isnan(d["contact_point"][~has]).all()
    assert d["estimates"].shape == (n, 6) and d["covariances"].shape == (n, 6, 6)
    np.testing.assert_array_equal(d["estimates"][-1], ep.estimate)
    # No 6-DOF covariance before S3; a symmetric one in it.
    s3 = np.array([s["subtask"] == 2 for s in ep.sweeps3])
    assert np.isnan(d["covariances"][0]).all()
    c = d["covariances"][-1]
    np.testing.assert_allclose(c, c.T, rtol=1e-9, atol=1e-18)
    assert (np.diag(c) > 0).all()
    assert not d["yaw_known"][0] and d["yaw_known"][-1]
    assert all(p.shape[1] == 7 for p in d["particles"])
    assert d["particles"][-1].shape == (4000, 7)
    assert (d["duration"] >= 0).all() and (np.diff(d["t"]) >= 0).all()
    assert d["mesh"]["vertices"].shape == (len(scenario.mesh.vertices), 3)
    np.testing.assert_array_equal(d["mesh"]["triangles"], scenario.mesh.triangles)
    assert tuple(d["truth"]) == TRUTH
    assert d["setup"]["seed"] == 3 and d["summary"]["sweeps"] == n
    assert d["summary"]["success"] == ep.success
    assert d["summary"]["finish_reason"] == ep.finish_reason
    assert s3.sum() > 0


def test_replay_reproduces_a_6dof_estimate_bit_for_bit(recorded):
    path, ep = recorded
    r = ddafs.replay_log(path)
    assert r["dofs"] == 6
    assert r["matches_recording"] is True
    assert tuple(r["estimate"]) == tuple(ep.estimate)
    assert r["covariance"].shape == (6, 6)
    assert r["observations_used"] == r["observations_in_log"] == ep.sweeps
    assert r["plan_mismatches"] == 0 and r["lost"] is None and r["log_exhausted"] is False
    assert r["finish_reason"] == ep.finish_reason
    # Another seed plans other sweeps.
    other = ddafs.replay_log(path, seed=99)
    assert other["matches_recording"] is False
    with pytest.raises(DdafsError, match="polygon"):
        ddafs.replay_log(path, shape=ddafs.Rectangle(0.16, 0.1))


def test_a_truncated_6dof_log_reads_leniently(recorded, tmp_path):
    path, ep = recorded
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(DdafsError, match=r"cut\.mcap.*truncated"):
        ddafs.read_episode(cut)
    d = ddafs.read_episode(cut, lenient=True)
    assert d["dofs"] == 6 and "truncated" in d["incomplete"]
    k = len(d["t"])
    assert 0 < k < ep.sweeps
    r = ddafs.replay_log(cut, lenient=True)
    assert r["observations_used"] == k and r["log_exhausted"] is True
    assert r["matches_recording"] is True


def test_6dof_rosbag2_recording_is_refused(task, scenario, tmp_path):
    out = tmp_path / "bag.mcap"
    with pytest.raises(DdafsError, match="rosbag2"):
        ddafs.run_episode(task, scenario, 3, record=out, profile="ros2")
    assert not out.exists()
