"""Recording a chain episode from Python (issue 12): the human-experiment task on a placed
table, read back with the official mcap reader (CRCs checked, Foxglove protobuf schemas
decoded): one belief topic per subtask, the table subtasks' Gaussian beliefs ending at the
table's estimate, the true and estimated table frames in /tf, the sweeps drawn in the robot
frame, and replay_log reproducing the episode and the table's estimate."""

from __future__ import annotations

import json
import math

import pytest
from mcap.decoder import DecoderFactory as _DecoderFactory
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoderFactory

import ddafs

TABLE = (0.0, 0.0, 0.5, 0.8)
POSE = (0.26, 0.38, 0.004, 0.01, -0.015, 0.9)
PLACED = (0.018, -0.022, math.radians(2.4))

# /ddafs/subtask/<index>-<name>/belief of the human-experiment task, and its schema.
BELIEFS = {
    "/ddafs/subtask/0-long-side/belief": "ddafs.TableBelief",
    "/ddafs/subtask/1-short-side/belief": "ddafs.TableBelief",
    "/ddafs/subtask/2-top/belief": "ddafs.TableBelief",
    "/ddafs/subtask/3-S1/belief": "foxglove.Grid",
    "/ddafs/subtask/4-S2/belief": "foxglove.PointCloud",
    "/ddafs/subtask/5-S3/belief": "foxglove.PointCloud",
}


class JsonDecoderFactory(_DecoderFactory):
    """Decodes ddafs's own JSON-schema topics."""

    def decoder_for(self, message_encoding, schema):
        if message_encoding == "json" and schema is not None and schema.encoding == "jsonschema":
            return lambda data: json.loads(data)
        return None


def short_chain():
    """The human-experiment task with fewer particles and S3 cut to two sweeps."""
    text = ddafs.TaskSpec.builtin("human-experiment").to_toml()
    text = text.replace("count = 16000", "count = 800", 1)
    text = text.replace("count = 4000", "count = 200", 1)
    assert text.count("max_sweeps = 30") == 1
    text = text.replace("max_sweeps = 30", "max_sweeps = 2", 1)
    return ddafs.TaskSpec.from_toml(text)


def yaw_of(q):
    assert abs(q.x) < 1e-15 and abs(q.y) < 1e-15
    return 2.0 * math.atan2(q.z, q.w)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    vblock = ddafs.Mesh.v_block(0.16, 0.10, 0.10, 0.05, 0.025, 0.03)
    scenario = ddafs.Scenario(vblock, POSE, TABLE, sensor="arm", table_pose=PLACED)
    path = tmp_path_factory.mktemp("chain") / "chain.mcap"
    ep = ddafs.run_episode(short_chain(), scenario, 2, record=path)
    with open(path, "rb") as f:
        reader = make_reader(
            f,
            validate_crcs=True,
            decoder_factories=[ProtobufDecoderFactory(), JsonDecoderFactory()],
        )
        msgs = [
            (channel.topic, schema.name, message.log_time, obj)
            for schema, channel, message, obj in reader.iter_decoded_messages()
        ]
    return path, ep, msgs


def test_each_subtask_has_its_belief_topic(recorded):
    _, ep, msgs = recorded
    schemas = {t: s for t, s, _, _ in msgs}
    for topic, schema in BELIEFS.items():
        assert schemas.get(topic) == schema, topic
    for i, name in enumerate(["long-side", "short-side", "top"]):
        assert schemas[f"/ddafs/subtask/{i}-{name}/scene"] == "foxglove.SceneUpdate"
    count = lambda t: sum(1 for m in msgs if m[0] == t)  # noqa: E731
    assert count("/ddafs/subtask/3-S1/belief") == count("/belief/grid") > 0
    s2, s3 = count("/ddafs/subtask/4-S2/belief"), count("/ddafs/subtask/5-S3/belief")
    assert s2 > 0 and s3 > 0 and s2 + s3 == count("/belief/particles")
    cloud = [o for t, _, _, o in msgs if t == "/ddafs/subtask/5-S3/belief"][-1]
    assert cloud.frame_id == "table_estimate"
    assert [f.name for f in cloud.fields] == ["x", "y", "z", "roll", "pitch", "yaw", "weight"]


def test_table_beliefs_end_at_the_table_estimate_and_tf_carries_both_tables(recorded):
    path, ep, msgs = recorded

    def beliefs(topic):
        return [(t, o) for tp, _, t, o in msgs if tp == topic]

    long_side = beliefs("/ddafs/subtask/0-long-side/belief")
    short_side = beliefs("/ddafs/subtask/1-short-side/belief")
    top = beliefs("/ddafs/subtask/2-top/belief")
    # The long side's prior at t = 0: the [table] section's centre.
    t0, prior = long_side[0]
    assert t0 == 0 and prior["sweeps"] == 0 and prior["running"] is True
    assert prior["mean"] == [0.0, 0.0, 0.0]
    for _, b in long_side + short_side:
        assert b["model"] == "table-edges" and b["dofs"] == ["table_x", "table_y", "table_yaw"]
        assert len(b["covariance"]) == 9
    for _, b in top:
        assert b["model"] == "support-plane" and b["dofs"] == ["z", "roll", "pitch"]
        assert b["centre"] == [0.25, 0.4]
    # Each subtask starts from the posterior the one before handed on.
    assert short_side[0][1]["mean"] == long_side[-1][1]["mean"]
    assert not long_side[-1][1]["running"] and not short_side[-1][1]["running"]
    assert not top[-1][1]["running"]
    # The replayed Localizer3's table estimate is the last recorded belief, bit for bit.
    r = ddafs.replay_log(path)
    assert r["matches_recording"] is True and r["table_matches_recording"] is True
    pose = short_side[-1][1]["mean"]
    assert r["table_pose"] == pose
    assert list(r["table_top"]) == top[-1][1]["mean"]
    # ... and it found the placed table.
    assert abs(pose[0] - PLACED[0]) < 0.005 and abs(pose[1] - PLACED[1]) < 0.005
    assert abs(pose[2] - PLACED[2]) < math.radians(1.0)
    # /tf: world→table at the scenario's table pose, world→table_estimate at the estimate.
    last = [o for t, _, _, o in msgs if t == "/tf"][-1]
    frames = {f.child_frame_id: f for f in last.transforms}
    assert {"table", "table_estimate", "object_true", "tip", "object_estimate"} <= set(frames)
    table, est = frames["table"], frames["table_estimate"]
    assert table.parent_frame_id == est.parent_frame_id == "world"
    assert (table.translation.x, table.translation.y) == PLACED[:2]
    assert yaw_of(table.rotation) == pytest.approx(PLACED[2], abs=1e-12)
    assert (est.translation.x, est.translation.y, est.translation.z) == (pose[0], pose[1], 0.0)
    assert yaw_of(est.rotation) == pytest.approx(pose[2], abs=1e-12)
    assert frames["tip"].parent_frame_id == "world"
    assert frames["object_true"].parent_frame_id == "table"


def test_sweeps_are_drawn_in_the_robot_frame(recorded):
    path, ep, msgs = recorded
    scene = [o for t, _, _, o in msgs if t == "/scene"][-1]
    ents = {e.id: e for e in scene.entities}
    assert ents["table"].frame_id == ents["plate"].frame_id == "table"
    planned = ents["sweeps_planned"]
    assert planned.frame_id == ents["contacts"].frame_id == "world"
    pts = [(p.x, p.y, p.z) for p in planned.lines[0].points]
    want = [tuple(e) for s in ep.sweeps3 for e in s["planned"]]
    assert pts == want
    d = ddafs.read_episode(path)
    assert d["setup"]["table_pose"] == list(PLACED)
    assert d["dofs"] == 6 and d["estimates"].shape[1] == 6
