"""Recording episodes to MCAP, reading them with the official mcap reader (CRCs checked,
Foxglove protobuf schemas decoded), read_episode, replay_log, plots, and bad files."""

from __future__ import annotations

import importlib
import json
import math
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from mcap.decoder import DecoderFactory as _DecoderFactory
from mcap.exceptions import EndOfFile
from mcap.reader import NonSeekingReader, make_reader
from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoderFactory

import ddafs
from ddafs import DdafsError

PARTICLES = 2000
TRUTH = (0.62, 0.41, 0.7)

FOXGLOVE_TOPICS = {
    "/tf": "foxglove.FrameTransforms",
    "/scene": "foxglove.SceneUpdate",
    "/belief/particles": "foxglove.PointCloud",
    "/belief/grid": "foxglove.Grid",
    "/estimate": "foxglove.PoseInFrame",
    "/events": "foxglove.Log",
}
JSON_TOPICS = ["/ddafs/setup", "/ddafs/observation", "/ddafs/estimate", "/ddafs/summary"]


class JsonDecoderFactory(_DecoderFactory):
    """Decodes ddafs's own JSON-schema topics."""

    def decoder_for(self, message_encoding, schema):
        if message_encoding == "json" and schema is not None and schema.encoding == "jsonschema":
            return lambda data: json.loads(data)
        return None


def ddafs_program():
    """The `ddafs` CLI: $DDAFS_BIN, on PATH, or built in the cargo target directory."""
    root = Path(__file__).resolve().parents[2]
    cands = [os.environ.get("DDAFS_BIN"), shutil.which("ddafs")]
    for target in [os.environ.get("CARGO_TARGET_DIR"), str(root / "target")]:
        if target:
            cands += [str(Path(target) / p / "ddafs") for p in ("debug", "release")]
    for c in cands:
        if c and Path(c).is_file() and os.access(c, os.X_OK):
            return c
    return None


def foxglove_class(schema_name: str):
    """The generated class of foxglove-schemas-protobuf for e.g. "foxglove.PointCloud"."""
    name = schema_name.split(".", 1)[1]
    return getattr(importlib.import_module(f"foxglove_schemas_protobuf.{name}_pb2"), name)


@pytest.fixture(scope="module")
def task():
    return ddafs.TaskSpec.paper_rectangle(PARTICLES)


@pytest.fixture(scope="module")
def scenario():
    return ddafs.Scenario(ddafs.Rectangle(0.25, 0.15), TRUTH, table=(0.0, 0.0, 1.0, 1.0))


@pytest.fixture(scope="module")
def recorded(tmp_path_factory, task, scenario):
    path = tmp_path_factory.mktemp("rec") / "ep.mcap"
    ep = ddafs.run_episode(task, scenario, 1, record=path)
    return path, ep


def streamed_observations(path: Path) -> int:
    """/ddafs/observation messages the official streaming reader yields, in file order and
    with CRCs checked, before it meets the end of an unfinished file."""
    seen = 0
    with open(path, "rb") as f:
        reader = NonSeekingReader(f, validate_crcs=True)
        with pytest.raises(EndOfFile):
            for _, channel, _ in reader.iter_messages(log_time_order=False):
                seen += channel.topic == "/ddafs/observation"
    return seen


def decoded_messages(path: Path):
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


def test_recording_does_not_change_the_episode(recorded, task, scenario):
    _, ep = recorded
    plain = ddafs.run_episode(task, scenario, 1)
    assert ep.estimate == plain.estimate
    assert ep.sweeps == plain.sweeps


def test_official_reader_decodes_every_message_with_crcs_checked(recorded):
    path, ep = recorded
    msgs = decoded_messages(path)
    counts: dict[str, int] = {}
    for topic, schema, message, obj in msgs:
        counts[topic] = counts.get(topic, 0) + 1
        if topic in FOXGLOVE_TOPICS:
            assert schema.name == FOXGLOVE_TOPICS[topic]
            assert schema.encoding == "protobuf"
            # The same bytes parse with the published Foxglove classes, to the same message.
            cls = foxglove_class(schema.name)
            again = cls()
            again.ParseFromString(message.data)
            assert again.SerializeToString(deterministic=True) == obj.SerializeToString(
                deterministic=True
            )
        else:
            assert topic in JSON_TOPICS, topic
            assert isinstance(obj, dict)
    n = ep.sweeps
    records = ep.sweep_records
    s1 = sum(1 for r in records if r.subtask == 0)
    s2 = sum(1 for r in records if r.subtask == 1)
    assert counts["/ddafs/observation"] == n
    assert counts["/estimate"] == n
    assert counts["/ddafs/estimate"] == n
    assert counts["/tf"] == n + 1
    assert counts["/scene"] == n + 1
    assert counts["/belief/grid"] == s1
    assert counts["/belief/particles"] == s2 + 1
    assert counts["/events"] == len(ep.events)
    assert counts["/ddafs/setup"] == 1
    assert counts["/ddafs/summary"] == 1
    assert "/wrench" not in counts  # the ideal sensor has no FT stream
    # Log times are simulated time: each sweep ends at the sum of the durations so far.
    obs_times = [m.log_time for t, _, m, _ in msgs if t == "/ddafs/observation"]
    ends = np.cumsum([r.duration_s for r in records])
    np.testing.assert_array_equal(obs_times, np.round(ends * 1e9).astype(np.int64))
    # The last estimate is the episode's.
    last = [o for t, _, _, o in msgs if t == "/estimate"][-1]
    x, y, yaw = ep.estimate
    assert last.pose.position.x == x and last.pose.position.y == y
    assert 2.0 * math.atan2(last.pose.orientation.z, last.pose.orientation.w) == pytest.approx(yaw)
    # The particle cloud has a weight field and the weights sum to 1.
    cloud = [o for t, _, _, o in msgs if t == "/belief/particles"][-1]
    names = [f.name for f in cloud.fields]
    assert names == ["x", "y", "z", "yaw", "weight"]
    pts = np.frombuffer(cloud.data, dtype=np.float32).reshape(-1, 5)
    assert len(pts) == PARTICLES
    assert pts[:, 4].sum() == pytest.approx(1.0, abs=1e-3)
    grid = [o for t, _, _, o in msgs if t == "/belief/grid"][0]
    probs = np.frombuffer(grid.data, dtype=np.float32)
    assert probs.sum() == pytest.approx(1.0, abs=1e-3)
    assert len(probs) % grid.column_count == 0


def test_read_episode_returns_numpy_arrays(recorded):
    path, ep = recorded
    d = ddafs.read_episode(path)
    n = ep.sweeps
    assert d["incomplete"] is None
    assert d["travelled"].shape == (n, 2, 2)
    assert d["planned"].shape == (n, 2, 2)
    for r, trav, plan in zip(ep.sweep_records, d["travelled"], d["planned"]):
        np.testing.assert_array_equal(trav, [r.executed.start, r.executed.end])
        np.testing.assert_array_equal(plan, [r.planned.start, r.planned.end])
    np.testing.assert_array_equal(d["has_contact"], [r.contact is not None for r in ep.sweep_records])
    assert np.isnan(d["contact_point"][~d["has_contact"]]).all()
    assert not np.isnan(d["contact_point"][d["has_contact"]]).any()
    assert d["estimates"].shape == (n, 3)
    assert d["covariances"].shape == (n, 3, 3)
    np.testing.assert_array_equal(d["estimates"][-1], ep.estimate)
    np.testing.assert_array_equal(d["covariances"][-1], ep.covariance)
    # S1's estimates have no yaw.
    assert np.isnan(d["estimates"][0, 2])
    assert all(p.shape == (PARTICLES, 4) for p in d["particles"])
    assert len(d["particles"]) == len(d["particles_t"])
    assert all(g.ndim == 2 and g.sum() == pytest.approx(1.0, abs=1e-3) for g in d["grids"])
    assert d["force"].shape == (0, 3) and d["wrench_t"].shape == (0,)
    assert [m for _, m in d["events"]] == [m for _, m in ep.events]
    assert d["setup"]["seed"] == 1
    assert d["setup"]["truth"] == list(TRUTH)
    assert ddafs.TaskSpec.from_toml(d["setup"]["task_toml"]).name == "paper-rectangle"
    assert d["summary"]["sweeps"] == n
    assert d["counts"]["/ddafs/observation"] == n


def test_replay_reproduces_the_estimate_bit_for_bit(recorded):
    path, ep = recorded
    r = ddafs.replay_log(path)
    assert r["matches_recording"] is True
    assert r["estimate"] == ep.estimate
    np.testing.assert_array_equal(r["covariance"], ep.covariance)
    assert r["observations_used"] == ep.sweeps
    assert r["plan_mismatches"] == 0
    assert r["state"] == ep.state


def test_replay_with_another_task(recorded):
    path, ep = recorded
    other = ddafs.TaskSpec.paper_rectangle(500)
    r = ddafs.replay_log(path, task=other, seed=7)
    assert r["matches_recording"] is False
    assert r["seed"] == 7
    assert math.hypot(r["estimate"][0] - ep.estimate[0], r["estimate"][1] - ep.estimate[1]) < 0.05


def test_plots_are_pngs(recorded, tmp_path):
    path, _ = recorded
    files = ddafs.plot_episode(path, tmp_path / "png")
    assert [Path(f).name for f in files] == ["grid.png", "particles.png"]
    for f in files:
        data = Path(f).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n"
        assert int.from_bytes(data[16:20], "big") == 800


def test_a_truncated_file_keeps_its_complete_chunks(recorded, tmp_path):
    path, ep = recorded
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(DdafsError, match=r"cut\.mcap.*truncated"):
        ddafs.read_episode(cut)
    with pytest.raises(DdafsError, match=r"cut\.mcap.*truncated"):
        ddafs.replay_log(cut)
    d = ddafs.read_episode(cut, lenient=True)
    assert "truncated" in d["incomplete"]
    k = len(d["t"])
    assert 0 < k < ep.sweeps
    # The official streaming reader reads the same complete chunks, then stops at the cut.
    assert streamed_observations(cut) == k
    r = ddafs.replay_log(cut, lenient=True)
    assert r["observations_used"] == k
    assert r["log_exhausted"] is True
    assert r["matches_recording"] is True


def test_a_killed_recording_is_readable(task, scenario, tmp_path):
    """`ddafs demo --record` killed mid-episode (abort, no destructors): the file on disk
    holds every sweep written before the kill."""
    import subprocess

    exe = ddafs_program()
    if exe is None:
        pytest.skip("the ddafs program is not built (cargo build -p ddafs-sim)")
    out = tmp_path / "killed.mcap"
    p = subprocess.run(
        [exe, "demo", "--particles", "2000", "--record", str(out), "--abort-after", "5"],
        capture_output=True,
    )
    assert p.returncode != 0
    d = ddafs.read_episode(out, lenient=True)
    assert len(d["t"]) == 5
    assert streamed_observations(out) == 5


def test_corrupt_and_foreign_files_raise_errors_that_name_them(recorded, tmp_path):
    path, _ = recorded
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0x5A
    bad = tmp_path / "flipped.mcap"
    bad.write_bytes(bytes(data))
    # The chunk's CRC catches the flip or, when it lands in a record's length, the size cap
    # does (which one depends on the episode's bytes): a typed error naming the file.
    with pytest.raises(DdafsError, match=r"flipped\.mcap.*(corrupt (MCAP|.*CRC)|MAX_RECORD_BYTES)"):
        ddafs.read_episode(bad)
    with pytest.raises(DdafsError, match=r"flipped\.mcap"):
        ddafs.replay_log(bad)
    text = tmp_path / "notes.mcap"
    text.write_text("not a log\n")
    with pytest.raises(DdafsError, match=r"notes\.mcap.*not an MCAP file"):
        ddafs.read_episode(text)
    with pytest.raises(DdafsError, match=r"missing\.mcap"):
        ddafs.replay_log(tmp_path / "missing.mcap")
    with pytest.raises(DdafsError, match=r"missing\.mcap"):
        ddafs.run_episode(
            ddafs.TaskSpec.paper_rectangle(PARTICLES),
            ddafs.Scenario(ddafs.Rectangle(0.25, 0.15), TRUTH, table=(0.0, 0.0, 1.0, 1.0)),
            1,
            record=tmp_path / "no" / "such" / "dir" / "missing.mcap",
        )
    # Many flips and cuts: always a DdafsError or a clean read, never a crash.
    rng = np.random.default_rng(5)
    orig = path.read_bytes()
    for k in range(40):
        b = bytearray(orig)
        b[int(rng.integers(8, len(b)))] ^= int(rng.integers(1, 256))
        f = tmp_path / f"fuzz{k}.mcap"
        f.write_bytes(bytes(b[: int(rng.integers(len(b) // 2, len(b) + 1))]))
        try:
            ddafs.read_episode(f)
        except DdafsError:
            pass


def test_a_robot_log_with_only_observations_replays(recorded, task, tmp_path):
    """The documented minimum: /ddafs/observation with travelled, contact and blocked."""
    from mcap.writer import Writer

    path, ep = recorded
    d = ddafs.read_episode(path)
    robot = tmp_path / "robot.mcap"
    with open(robot, "wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("Observation", "jsonschema", b"{}")
        cid = w.register_channel("/ddafs/observation", "json", sid)
        for i in range(len(d["t"])):
            contact = None
            if d["has_contact"][i]:
                contact = {
                    "point": d["contact_point"][i].tolist(),
                    "normal": d["contact_normal"][i].tolist(),
                }
            msg = {
                "travelled": {
                    "start": d["travelled"][i, 0].tolist(),
                    "end": d["travelled"][i, 1].tolist(),
                },
                "contact": contact,
                "blocked": bool(d["blocked"][i]),
            }
            t = int(d["t"][i] * 1e9)
            w.add_message(cid, log_time=t, data=json.dumps(msg).encode(), publish_time=t)
        w.finish()
    with pytest.raises(DdafsError, match=r"robot\.mcap.*--task"):
        ddafs.replay_log(robot)
    r = ddafs.replay_log(
        robot,
        task=task,
        shape=ddafs.Rectangle(0.25, 0.15),
        table=(0.0, 0.0, 1.0, 1.0),
        seed=1,
    )
    assert r["matches_recording"] is None
    assert r["estimate"] == ep.estimate


def test_an_arm_episode_records_its_wrench_stream(task, tmp_path):
    """With the arm sensor, /wrench carries the 1 kHz FT stream: the official reader decodes
    one message per sample (CRCs checked) and read_episode returns the same samples as the
    episode's own record."""
    sc = ddafs.Scenario(ddafs.Rectangle(0.25, 0.15), TRUTH, table=(0.0, 0.0, 1.0, 1.0), sensor="arm")
    path = tmp_path / "arm.mcap"
    ep = ddafs.run_episode(task, sc, 2, record=path)
    w = np.asarray(ep.wrenches)
    assert w.ndim == 2 and w.shape[1] == 11 and len(w) > 100
    n = sum(topic == "/wrench" for topic, _, _, _ in decoded_messages(path))
    assert n == len(w)
    d = ddafs.read_episode(path)
    np.testing.assert_array_equal(d["wrench_t"], w[:, 0])
    np.testing.assert_array_equal(d["force"], w[:, 2:5])
    np.testing.assert_array_equal(d["torque"], w[:, 5:8])
    # The simulated clock runs forward, and the stop fires above the 50 N threshold.
    assert np.all(np.diff(d["wrench_t"]) >= 0.0)
    assert np.linalg.norm(d["force"], axis=1).max() > 50.0
    r = ddafs.replay_log(path)
    assert r["matches_recording"] is True
    assert r["estimate"] == ep.estimate


def test_replay_can_compute_contacts_from_the_wrench_stream(task, tmp_path):
    """An arm log replayed with contacts_from_wrenches=True recomputes every contact from
    /wrench (force, torque, reported tip) and gets the recorded estimate; another threshold
    reads the same stream differently; a log without an FT stream is refused by name."""
    sc = ddafs.Scenario(ddafs.Rectangle(0.25, 0.15), TRUTH, table=(0.0, 0.0, 1.0, 1.0), sensor="arm")
    path = tmp_path / "arm.mcap"
    ep = ddafs.run_episode(task, sc, 3, record=path)
    r = ddafs.replay_log(path, contacts_from_wrenches=True)
    assert r["matches_recording"] is True and r["estimate"] == ep.estimate
    low = ddafs.replay_log(path, contacts_from_wrenches=True, arm={"threshold": 20.0})
    assert low["matches_recording"] is False
    with pytest.raises(DdafsError, match="contacts_from_wrenches"):
        ddafs.replay_log(path, arm={"threshold": 20.0})
    with pytest.raises(DdafsError, match="threshold"):
        ddafs.replay_log(path, contacts_from_wrenches=True, arm={"threshold": -1.0})
    # speed 0 is refused here too, with the message of Scenario(speed=0) and `--arm speed=0`
    with pytest.raises(DdafsError, match="^arm.speed must be positive, got 0$"):
        ddafs.replay_log(path, contacts_from_wrenches=True, arm={"speed": 0.0})
    ideal = tmp_path / "ideal.mcap"
    ddafs.run_episode(task, ddafs.Scenario(ddafs.Rectangle(0.25, 0.15), TRUTH, table=(0.0, 0.0, 1.0, 1.0)), 1, record=ideal)
    with pytest.raises(DdafsError, match="/wrench"):
        ddafs.replay_log(ideal, contacts_from_wrenches=True)
