"""The 6-DOF task from Python: Scenario and Localizer with a Mesh, Sweep3 / Contact3 /
GuardedSweep3, six-number Episodes, and a Localizer driven by a sensor written here (sphere
tracing on Mesh.signed_distance and the plate), not by ddafs's simulator."""

import copy
import math
import pickle

import numpy as np
import pytest

import ddafs

TABLE = (0.0, 0.0, 0.5, 0.8)


def vblock():
    return ddafs.Mesh.v_block(0.16, 0.10, 0.10, 0.05, 0.025, 0.03)


def rotation(roll, pitch, yaw):
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return rz @ ry @ rx


class TracingSensor:
    """An exact guarded-motion sensor by sphere tracing: the tip's centre advances by the
    scene's distance minus the radius (the mesh's signed distance, and the plate: the
    object frame's z = 0 plane over the table) until it touches."""

    def __init__(self, mesh, pose):
        self.mesh = mesh
        self.t = np.array(pose[:3])
        self.r = rotation(*pose[3:])

    def local(self, p):
        return self.r.T @ (np.asarray(p) - self.t)

    def distance(self, p):
        q = self.local(p)
        d_mesh = float(self.mesh.signed_distance(q[None, :])[0])
        on_table = TABLE[0] <= p[0] <= TABLE[2] and TABLE[1] <= p[1] <= TABLE[3]
        d_plate = q[2] if on_table else math.inf
        return min(d_mesh, d_plate), d_plate < d_mesh

    def normal(self, p):
        _, plate = self.distance(p)
        if plate:
            return self.r @ np.array([0.0, 0.0, 1.0])
        h = 1e-6
        g = np.zeros(3)
        for k in range(3):
            e = np.zeros(3)
            e[k] = h
            g[k] = self.distance(p + e)[0] - self.distance(p - e)[0]
        return g / np.linalg.norm(g)

    def execute(self, action):
        s = action.sweep
        a, b, radius = np.array(s.start), np.array(s.end), s.radius
        length = np.linalg.norm(b - a)
        u = (b - a) / length
        if self.distance(a)[0] <= radius:
            return s, None, True
        t = 0.0
        while t < length:
            c = a + u * t
            d = self.distance(c)[0] - radius
            if d < 1e-6:
                n = self.normal(c)
                contact = ddafs.Contact3(c - n * radius, n)
                return s.truncated(max(t, 1e-6)), contact, False
            t += max(d, 1e-5)
        return s, None, False


def run(loc, sensor, cap=200):
    for _ in range(cap):
        action = loc.next_action()
        if action is None:
            return
        travelled, contact, blocked = sensor.execute(action)
        loc.observe(travelled, contact, blocked=blocked)
    raise AssertionError("the task did not end")


def test_the_builtin_task_and_its_names():
    assert "plate-6dof" in ddafs.TaskSpec.builtin_names()
    task = ddafs.TaskSpec.builtin("plate-6dof")
    assert task.subtasks == ["S1", "S2", "S3"]
    with pytest.raises(ddafs.DdafsError, match="Localizer3"):
        ddafs.Localizer(task, vblock().footprint, TABLE, 0)
    with pytest.raises(ddafs.DdafsError, match="no 6-DOF"):
        ddafs.Localizer(ddafs.TaskSpec.builtin("paper-rectangle"), vblock(), TABLE, 0)
    with pytest.raises(ddafs.DdafsError, match="ConvexPolygon .* or a Mesh"):
        ddafs.Localizer(task, "box", TABLE, 0)


def test_an_independent_sensor_drives_the_6dof_localizer_to_the_truth():
    mesh = vblock()
    truth = (0.27, 0.41, 0.005, math.radians(2.0), math.radians(-1.5), 2.2)
    loc = ddafs.Localizer(ddafs.TaskSpec.builtin("plate-6dof"), mesh, TABLE, 5)
    assert loc.mesh is not None and loc.particles3() is None
    run(loc, TracingSensor(mesh, truth))
    assert loc.is_done()
    assert loc.finish_reason() == "converged"
    est = loc.estimate()
    assert len(est) == 6
    err_t = math.dist(est[:3], truth[:3])
    r_est, r_true = rotation(*est[3:]), rotation(*truth[3:])
    cos = (np.trace(r_est.T @ r_true) - 1.0) / 2.0
    err_r = math.acos(max(-1.0, min(1.0, cos)))
    assert err_t < 0.005, err_t
    assert err_r < math.radians(5.0), math.degrees(err_r)
    poses, weights = loc.particles3()
    assert poses.shape[1] == 6 and poses.shape[0] == weights.shape[0]
    assert abs(weights.sum() - 1.0) < 1e-9
    assert loc.covariance().shape == (6, 6)
    assert loc.subtask() == "finished"


def test_6dof_observations_are_checked_and_leave_the_localizer_unchanged():
    mesh = vblock()
    loc = ddafs.Localizer(ddafs.TaskSpec.builtin("plate-6dof"), mesh, TABLE, 1)
    with pytest.raises(ddafs.DdafsError, match="pending"):
        loc.observe(ddafs.Sweep3((0, 0, 0.05), (0, 0.1, 0.05), 0.0125))
    a = loc.next_action()
    assert isinstance(a, ddafs.GuardedSweep3)
    assert len(a.sweep.start) == 3 and a.speed > 0
    before = (loc.estimate(), loc.pending().sweep.start, loc.total_sweeps)
    with pytest.raises(ddafs.DdafsError, match="Sweep3"):
        loc.observe(ddafs.Sweep((0, 0), (0, 0.1), 0.0125))
    with pytest.raises(ddafs.DdafsError, match="radius"):
        loc.observe(ddafs.Sweep3(a.sweep.start, a.sweep.end, 0.01))
    with pytest.raises(ddafs.DdafsError, match="start"):
        s = a.sweep.start
        loc.observe(ddafs.Sweep3((s[0] + 0.01, s[1], s[2]), a.sweep.end, 0.0125))
    with pytest.raises(ddafs.DdafsError, match="Contact3"):
        loc.observe(a.sweep, ddafs.Contact((0.0, 0.0), (1.0, 0.0)))
    with pytest.raises(ddafs.DdafsError, match="blocked"):
        loc.observe(a.sweep, ddafs.Contact3((0, 0, 0), (0, 0, 1)), blocked=True)
    assert (loc.estimate(), loc.pending().sweep.start, loc.total_sweeps) == before
    # A copy plans and updates as the original does.
    twin = loc.copy()
    loc.observe(a.sweep)
    twin.observe(a.sweep)
    assert loc.next_action().sweep.start == twin.next_action().sweep.start
    assert copy.deepcopy(loc).estimate() == loc.estimate()
    # A 6-DOF Localizer checkpoints and pickles (test_a_6dof_localizer_checkpointed_* below).
    assert pickle.loads(pickle.dumps(loc)).estimate() == loc.estimate()
    assert ddafs.Localizer.restore(loc.checkpoint()).total_sweeps == loc.total_sweeps


def test_the_3d_values_validate_and_pickle():
    s = ddafs.Sweep3((0, 0, 0.1), (0.1, 0, 0.1), 0.0125)
    assert s.length == pytest.approx(0.1)
    assert pickle.loads(pickle.dumps(s)).end == s.end
    assert s.truncated(0.05).end == pytest.approx((0.05, 0.0, 0.1))
    with pytest.raises(ddafs.DdafsError):
        s.truncated(0.2)
    with pytest.raises(ddafs.DdafsError, match="3 coordinates"):
        ddafs.Sweep3((0, 0), (0.1, 0, 0.1), 0.0125)
    with pytest.raises(ddafs.DdafsError):
        ddafs.Sweep3((0, 0, 0), (0, 0, 0), 0.0125)
    with pytest.raises(ddafs.DdafsError, match="not finite"):
        ddafs.Sweep3((0, 0, float("nan")), (0, 0, 1), 0.0125)
    c = ddafs.Contact3((0.1, 0.2, 0.3), (0, 0, 2.0))
    assert c.normal == pytest.approx((0.0, 0.0, 1.0))
    assert pickle.loads(pickle.dumps(c)).point == c.point
    with pytest.raises(ddafs.DdafsError):
        ddafs.Contact3((0, 0, 0), (0, 0, 0))
    g = ddafs.GuardedSweep3(s, 0.02)
    assert pickle.loads(pickle.dumps(g)).sweep.start == s.start
    with pytest.raises(ddafs.DdafsError):
        ddafs.GuardedSweep3(s, 0.0)


def test_a_mesh_scenario_has_six_numbers_and_refuses_bad_input():
    mesh = vblock()
    pose = (0.25, 0.4, 0.004, 0.02, -0.03, 1.1)
    sc = ddafs.Scenario(mesh, pose, TABLE)
    assert sc.pose == pose
    assert sc.mesh is not None and sc.mesh.volume == pytest.approx(mesh.volume)
    assert sc.shape.area == pytest.approx(0.16 * 0.10)
    back = pickle.loads(pickle.dumps(sc))
    assert back.pose == pose and back.mesh.triangles.shape == mesh.triangles.shape
    with pytest.raises(ddafs.DdafsError, match="x, y, z, roll, pitch, yaw"):
        ddafs.Scenario(mesh, (0.25, 0.4, 1.1), TABLE)
    with pytest.raises(ddafs.DdafsError, match="off the table"):
        ddafs.Scenario(mesh, (0.02, 0.4, 0.0, 0.0, 0.0, 0.0), TABLE)
    with pytest.raises(ddafs.DdafsError, match="not finite"):
        ddafs.Scenario(mesh, (0.25, 0.4, float("nan"), 0.0, 0.0, 0.0), TABLE)
    # Arm parameters need the arm; a Mesh's height is its own.
    with pytest.raises(ddafs.DdafsError, match='need sensor="arm"'):
        ddafs.Scenario(mesh, pose, TABLE, threshold=40.0)
    with pytest.raises(ddafs.DdafsError, match="height=0.2"):
        ddafs.Scenario(mesh, pose, TABLE, height=0.2)
    # A planar scenario keeps three numbers and no mesh.
    flat = ddafs.Scenario(ddafs.Rectangle(0.2, 0.1), (0.25, 0.4, 0.3), TABLE)
    assert flat.pose == (0.25, 0.4, 0.3) and flat.mesh is None


def test_a_6dof_episode_reports_3d_errors_and_pickles():
    mesh = vblock()
    truth = (0.26, 0.38, 0.006, 0.03, -0.04, 0.9)
    sc = ddafs.Scenario(mesh, truth, TABLE)
    ep = ddafs.run_episode(ddafs.TaskSpec.builtin("plate-6dof"), sc, 3)
    assert len(ep.estimate) == 6 and ep.truth == truth
    assert ep.success and ep.converged and not ep.converged_wrong
    assert ep.finish_reason == "converged"
    assert ep.error_translation == pytest.approx(math.dist(ep.estimate[:3], truth[:3]))
    assert 0.0 <= ep.error_rotation < math.radians(5.0)
    assert ep.sweeps == len(ep.sweeps3) and ep.sweeps3[-1]["subtask"] == 2
    with pytest.raises(ddafs.DdafsError, match="error_rotation"):
        ep.error_yaw
    with pytest.raises(ddafs.DdafsError, match="6-DOF"):
        ep.wrenches
    back = pickle.loads(pickle.dumps(ep))
    assert back.estimate == ep.estimate and back.error_rotation == ep.error_rotation
    # Reproducible from the seed; another seed is another episode.
    again = ddafs.run_episode(ddafs.TaskSpec.builtin("plate-6dof"), sc, 3)
    assert again.estimate == ep.estimate
    assert ddafs.run_episode(ddafs.TaskSpec.builtin("plate-6dof"), sc, 4).estimate != ep.estimate
    # It records as a 6-DOF MCAP log (test_record3.py), with the foxglove profile only.
    with pytest.raises(ddafs.DdafsError, match="rosbag2"):
        ddafs.run_episode(
            ddafs.TaskSpec.builtin("plate-6dof"), sc, 3, record="x.mcap", profile="ros2"
        )
    # The planar campaign machinery refuses a 6-DOF scenario instead of running its view.
    with pytest.raises(ddafs.DdafsError, match="6-DOF"):
        ddafs._ddafs._cell_episodes(sc, 1, 0, 2)


def test_planar_episodes_report_error_rotation_as_the_yaw_error():
    task = ddafs.TaskSpec.paper_rectangle(2000)
    sc = ddafs.Scenario(ddafs.Rectangle(0.25, 0.15), (0.5, 0.5, 0.4), (0, 0, 1, 1))
    ep = ddafs.run_episode(task, sc, 1)
    assert ep.error_rotation == ep.error_yaw
    assert ep.sweeps3 == []


# ---------------------------------------------------------------------------------------
# Checkpoints and pickles of a 6-DOF Localizer.


def state(loc):
    """Everything a caller sees of a 6-DOF Localizer, to compare exactly."""
    pending = loc.pending()
    particles = loc.particles3()
    return (
        loc.estimate(),
        loc.total_sweeps,
        loc.subtask(),
        loc.finish_reason(),
        None if pending is None else (pending.sweep.start, pending.sweep.end, pending.speed),
        None if particles is None else (particles[0].tobytes(), particles[1].tobytes()),
        loc.events,
    )


def step(loc, sensor):
    action = loc.next_action()
    if action is None:
        return False
    travelled, contact, blocked = sensor.execute(action)
    loc.observe(travelled, contact, blocked=blocked)
    return True


def into_s3(seed=3, sweeps=2):
    """A 6-DOF Localizer ``sweeps`` sweeps into S3 with a sweep pending, and its sensor."""
    mesh = vblock()
    truth = (0.25, 0.4, 0.005, math.radians(2.0), math.radians(-1.5), 0.8)
    sensor = TracingSensor(mesh, truth)
    loc = ddafs.Localizer(ddafs.TaskSpec.builtin("plate-6dof"), mesh, TABLE, seed)
    for _ in range(100):
        if loc.particles3() is not None:
            break
        assert step(loc, sensor), "the task ended before S3"
    assert loc.particles3() is not None, "S3 not reached"
    for _ in range(sweeps):
        assert step(loc, sensor)
    assert not loc.is_done(), "S3 should not end this early"
    assert loc.next_action() is not None
    return loc, sensor


def test_a_6dof_localizer_checkpointed_mid_s3_resumes_identically():
    loc, sensor = into_s3()
    data = loc.checkpoint()
    assert isinstance(data, bytes) and data[:8] == b"DDAFS-CK"
    back = ddafs.Localizer.restore(data)
    assert back.mesh is not None and back.mesh.volume == loc.mesh.volume
    assert state(back) == state(loc)
    assert back.checkpoint() == data
    a, b = loc.next_action(), back.next_action()
    assert (a.sweep.start, a.sweep.end, a.speed) == (b.sweep.start, b.sweep.end, b.speed)
    # Both go on identically for a few sweeps (the same observations, the same results).
    for _ in range(3):
        assert step(loc, sensor) == step(back, sensor)
        assert state(back) == state(loc)
    assert repr(back) == repr(loc)


def test_a_6dof_localizer_pickles_and_the_copy_goes_on_identically():
    loc, sensor = into_s3(seed=4, sweeps=1)
    back = pickle.loads(pickle.dumps(loc))
    assert isinstance(back, ddafs.Localizer)
    assert state(back) == state(loc)
    for protocol in range(2, pickle.HIGHEST_PROTOCOL + 1):
        assert state(pickle.loads(pickle.dumps(loc, protocol=protocol))) == state(loc)
    for _ in range(2):
        assert step(loc, sensor) == step(back, sensor)
        assert state(back) == state(loc)
    # A fresh one pickles too.
    fresh = ddafs.Localizer(ddafs.TaskSpec.builtin("plate-6dof"), vblock(), TABLE, 2)
    again = pickle.loads(pickle.dumps(fresh))
    assert state(again) == state(fresh)
    assert again.next_action().sweep.start == fresh.next_action().sweep.start


def test_bad_6dof_checkpoints_raise_ddafs_errors():
    mesh = vblock()
    loc = ddafs.Localizer(ddafs.TaskSpec.builtin("plate-6dof"), mesh, TABLE, 1)
    sensor = TracingSensor(mesh, (0.25, 0.4, 0.005, 0.03, -0.02, 0.8))
    for _ in range(3):
        assert step(loc, sensor)
    data = loc.checkpoint()
    with pytest.raises(ddafs.DdafsError, match="not a ddafs checkpoint"):
        ddafs.Localizer.restore(b"garbage")
    with pytest.raises(ddafs.DdafsError, match="truncated"):
        ddafs.Localizer.restore(data[:-3])
    for n in (0, 9, 15, len(data) // 2):
        with pytest.raises(ddafs.DdafsError):
            ddafs.Localizer.restore(data[:n])
    bad = bytearray(data)
    bad[len(data) // 2] ^= 0x10
    with pytest.raises(ddafs.DdafsError, match="checksum"):
        ddafs.Localizer.restore(bytes(bad))
    with pytest.raises(ddafs.DdafsError, match="6-DOF Localizer checkpoint"):
        ddafs.Localizer.restore(bytes(bad))
    newer = bytearray(data)
    newer[8] += 1
    with pytest.raises(ddafs.DdafsError, match="format version"):
        ddafs.Localizer.restore(bytes(newer))
    with pytest.raises(ddafs.DdafsError, match="checksum"):
        ddafs._ddafs._restore("Localizer", bytes(bad))
    # Neither kind of Localizer: the error says what the bytes hold.
    grid = ddafs.GridBelief(TABLE, 0.05, mesh.footprint, 0.0125).to_bytes()
    with pytest.raises(ddafs.DdafsError, match="holds a GridBelief checkpoint, not a Localizer"):
        ddafs.Localizer.restore(grid)
    # The planar kind still restores as a planar Localizer.
    planar = ddafs.Localizer(ddafs.TaskSpec.paper_rectangle(300), ddafs.Rectangle(0.16, 0.1), TABLE, 1)
    planar.next_action()
    back = ddafs.Localizer.restore(planar.checkpoint())
    assert back.mesh is None and back.estimate() == planar.estimate()
    # The original is untouched and still checkpoints to the same bytes.
    assert loc.checkpoint() == data
