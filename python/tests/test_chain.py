"""Chains of subtasks from Python: the built-in human-experiment task (the table's long
side, a short side and its top, then S1, S2 and S3), a multi-stage Localizer driven by a
sensor written here (sphere tracing against a placed, tilted table with vertical sides and
the V-block on it), each table DOF's posterior handed on, skipping, and the chain's task
errors."""

import math

import numpy as np
import pytest

import ddafs

TABLE = (0.0, 0.0, 0.8, 0.6)


def vblock():
    return ddafs.Mesh.v_block(0.16, 0.10, 0.10, 0.05, 0.025, 0.03)


def rot_z(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rotation(roll, pitch, yaw):
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    return rot_z(yaw) @ ry @ rx


class PlacedTable:
    """The table frame at (tx, ty, yaw) in the robot frame; over TABLE, a solid from its top
    (the object frame's z = 0 plane) down 0.3 m, with vertical sides; the mesh on it."""

    def __init__(self, table_pose, mesh, pose):
        self.ft = np.array([table_pose[0], table_pose[1], 0.0])
        self.fr = rot_z(table_pose[2])
        self.mesh = mesh
        self.t = np.array(pose[:3])
        self.r = rotation(*pose[3:])

    def table_distance(self, q):
        # q in the table frame: the box-like distance to the slab under the tilted top.
        n = self.r @ np.array([0.0, 0.0, 1.0])
        above = float(n @ (q - self.t))
        below = -above - 0.3
        dx = max(TABLE[0] - q[0], q[0] - TABLE[2])
        dy = max(TABLE[1] - q[1], q[1] - TABLE[3])
        d = np.array([dx, dy, max(above, below)])
        outside = np.linalg.norm(np.maximum(d, 0.0))
        return outside + min(d.max(), 0.0)

    def distance(self, p):
        q = self.fr.T @ (np.asarray(p) - self.ft)
        local = self.r.T @ (q - self.t)
        d_mesh = float(self.mesh.signed_distance(local[None, :])[0])
        return min(d_mesh, self.table_distance(q))

    def normal(self, p):
        h = 1e-6
        g = np.zeros(3)
        for k in range(3):
            e = np.zeros(3)
            e[k] = h
            g[k] = self.distance(p + e) - self.distance(p - e)
        return g / np.linalg.norm(g)

    def execute(self, action):
        s = action.sweep
        a, b, radius = np.array(s.start), np.array(s.end), s.radius
        length = np.linalg.norm(b - a)
        u = (b - a) / length
        if self.distance(a) <= radius:
            return s, None, True
        t = 0.0
        while t < length:
            c = a + u * t
            d = self.distance(c) - radius
            if d < 1e-6:
                n = self.normal(c)
                return s.truncated(max(t, 1e-6)), ddafs.Contact3(c - n * radius, n), False
            t += max(d, 1e-5)
        return s, None, False

    def truth_robot(self):
        return self.ft + self.fr @ self.t, self.fr @ self.r


def small_task(**table):
    text = ddafs.TaskSpec.builtin("human-experiment").to_toml()
    text = text.replace("count = 16000", "count = 1500", 1)
    text = text.replace("count = 4000", "count = 600", 1)
    for key, value in table.items():
        text = text.replace(f"{key} = [-0.03, 0.03]", f"{key} = {value}", 1)
    return ddafs.TaskSpec.from_toml(text)


def test_the_builtin_human_experiment_task():
    assert "human-experiment" in ddafs.TaskSpec.builtin_names()
    task = ddafs.TaskSpec.builtin("human-experiment")
    assert task.subtasks == ["long-side", "short-side", "top", "S1", "S2", "S3"]
    again = ddafs.TaskSpec.from_toml(task.to_toml())
    assert again.subtasks == task.subtasks
    # The object's part needs a mesh: a planar Localizer cannot run it.
    with pytest.raises(ddafs.DdafsError):
        ddafs.Localizer(task, vblock().footprint, TABLE, 0)


def test_a_multi_stage_localizer_finds_a_placed_table_then_the_part():
    mesh = vblock()
    table_pose = (0.018, -0.022, math.radians(2.4))
    pose = (0.42, 0.31, 0.004, math.radians(1.2), math.radians(-0.8), 0.9)
    sensor = PlacedTable(table_pose, mesh, pose)
    loc = ddafs.Localizer(small_task(), mesh, TABLE, 7)
    est = loc.table_estimate()
    prior_sd = np.sqrt(np.diag(est["pose_covariance"]))
    assert est["top"] is None
    assert prior_sd[0] == pytest.approx(0.06 / math.sqrt(12.0))
    seen = []
    for _ in range(200):
        stage = loc.subtask()
        if stage not in seen:
            seen.append(stage)
            if stage == 1:
                # After the long side: table_y and table_yaw known, table_x still its prior.
                e = loc.table_estimate()
                sd = np.sqrt(np.diag(e["pose_covariance"]))
                assert sd[1] < 0.003 and sd[2] < math.radians(0.5)
                assert sd[0] > 0.9 * prior_sd[0]
                assert abs(e["pose"][1] - table_pose[1]) < 0.003
            if stage == 3:
                e = loc.table_estimate()
                assert np.allclose(e["pose"], table_pose, atol=0.003)
                assert e["top"] is not None and e["top_covariance"].shape == (3, 3)
        action = loc.next_action()
        if action is None:
            break
        travelled, contact, blocked = sensor.execute(action)
        loc.observe(travelled, contact, blocked=blocked)
    assert seen[:4] == [0, 1, 2, 3], seen
    assert loc.is_done()
    est = loc.estimate()
    t_true, r_true = sensor.truth_robot()
    assert math.dist(est[:3], t_true) < 0.01, (est, t_true)
    r_est = rotation(*est[3:])
    cos = (np.trace(r_est.T @ r_true) - 1.0) / 2.0
    assert math.acos(max(-1.0, min(1.0, cos))) < math.radians(5.0)
    kinds = [m for _, m in loc.events]
    assert any("long-side met its stop rule" in m for m in kinds)


def test_a_table_known_well_enough_skips_its_subtasks():
    task = small_task(x="[-0.001, 0.001]", y="[-0.001, 0.001]")
    text = task.to_toml().replace("yaw_deg = [-3.0, 3.0]", "yaw_deg = [-0.05, 0.05]", 1)
    loc = ddafs.Localizer(ddafs.TaskSpec.from_toml(text), vblock(), TABLE, 1)
    assert loc.subtask() == 2
    skipped = [m for _, m in loc.events if "already meet its stop rule" in m]
    assert len(skipped) == 2
    action = loc.next_action()
    s, e = np.array(action.sweep.start), np.array(action.sweep.end)
    assert e[2] < s[2] and np.allclose(s[:2], e[:2])


def test_an_inconsistent_chain_names_the_field():
    text = ddafs.TaskSpec.builtin("human-experiment").to_toml()
    with pytest.raises(ddafs.DdafsError, match=r"subtasks\[0\]\.target_dofs.*cannot be observed"):
        ddafs.TaskSpec.from_toml(text.replace('"table_y", "table_yaw"]', '"table_y", "roll"]', 1))
    with pytest.raises(ddafs.DdafsError, match=r"subtasks\[3\]\.target_dofs.*grid holds"):
        ddafs.TaskSpec.from_toml(
            text.replace('target_dofs = ["x", "y"]', 'target_dofs = ["x", "y", "yaw"]', 1)
        )
    with pytest.raises(ddafs.DdafsError, match=r"subtasks\[1\]\.trigger.*never fire"):
        ddafs.TaskSpec.from_toml(
            text.replace("min_contacts = 2\nmax_sweeps = 6", "min_contacts = 9\nmax_sweeps = 6", 1)
        )
    # The [table] section, up to the next blank line.
    start = text.index("[table]")
    end = text.find("\n\n", start)
    end = len(text) if end < 0 else end
    assert "yaw_deg" in text[start:end]
    with pytest.raises(ddafs.DdafsError, match=r"table.*prior"):
        ddafs.TaskSpec.from_toml(text[:start] + text[end:])


def test_the_info_choice_of_the_table_touches_runs_from_python():
    # human-experiment-info: the same chain with the table's touches chosen by Eq. 1.
    assert "human-experiment-info" in ddafs.TaskSpec.builtin_names()
    task = ddafs.TaskSpec.builtin("human-experiment-info")
    assert task.subtasks == ["long-side", "short-side", "top", "S1", "S2", "S3"]
    text = task.to_toml()
    assert text.count('choice = "info"') == 3
    text = text.replace("count = 16000", "count = 1500", 1).replace("count = 4000", "count = 600", 1)
    mesh = vblock()
    table_pose = (-0.021, 0.016, math.radians(-2.1))
    pose = (0.38, 0.27, 0.003, math.radians(-1.0), math.radians(1.4), -0.6)
    sensor = PlacedTable(table_pose, mesh, pose)
    loc = ddafs.Localizer(ddafs.TaskSpec.from_toml(text), mesh, TABLE, 5)
    table_sweeps = 0
    first = None
    for _ in range(200):
        action = loc.next_action()
        if action is None:
            break
        if loc.subtask() < 3:
            table_sweeps += 1
            if first is None:
                first = np.array(action.sweep.start)
        travelled, contact, blocked = sensor.execute(action)
        loc.observe(travelled, contact, blocked=blocked)
    # The first touch, planned on the prior's mean (the table where it was said to stand):
    # the long side (y-min) at its far end from the table frame's origin, 0.7 m along it
    # (the most leverage on the yaw), not the pattern's first (0.1 m).
    assert abs(first[0] - 0.7) < 1e-9 and first[1] < 0.0, first
    # Three, two and five touches, as planned.
    assert table_sweeps == 10, table_sweeps
    events = [m for _, m in loc.events]
    assert any("each chosen by Eq. 1 among 9 candidates" in m for m in events), events
    assert any("each chosen by Eq. 1 among 25 candidates" in m for m in events), events
    est = loc.table_estimate()
    assert np.allclose(est["pose"], table_pose, atol=0.003), est
    assert loc.is_done()
    t_true, _ = sensor.truth_robot()
    assert math.dist(loc.estimate()[:3], t_true) < 0.01


def test_the_joint_table_subtask_runs_from_python():
    # human-experiment-joint: the three table subtasks replaced by one joint subtask over
    # the table's pose and top, each touch a side's or a probe of the top as Eq. 1 chooses.
    assert "human-experiment-joint" in ddafs.TaskSpec.builtin_names()
    task = ddafs.TaskSpec.builtin("human-experiment-joint")
    assert task.subtasks == ["table", "S1", "S2", "S3"]
    text = task.to_toml()
    assert 'kind = "table-touches"' in text and 'model = "table"' in text
    text = text.replace("count = 16000", "count = 1500", 1).replace("count = 4000", "count = 600", 1)
    mesh = vblock()
    table_pose = (-0.021, 0.016, math.radians(-2.1))
    pose = (0.38, 0.27, 0.003, math.radians(-1.0), math.radians(1.4), -0.6)
    sensor = PlacedTable(table_pose, mesh, pose)
    loc = ddafs.Localizer(ddafs.TaskSpec.from_toml(text), mesh, TABLE, 5)
    table_sweeps, vertical, horizontal = 0, 0, 0
    for _ in range(200):
        action = loc.next_action()
        if action is None:
            break
        if loc.subtask() < 1:
            table_sweeps += 1
            d = np.array(action.sweep.end) - np.array(action.sweep.start)
            if abs(d[2]) > 0.99 * np.linalg.norm(d):
                vertical += 1
            else:
                horizontal += 1
        travelled, contact, blocked = sensor.execute(action)
        loc.observe(travelled, contact, blocked=blocked)
    # Both kinds of touch, ten planned (five of the sides, five of the top) before the
    # stop rule may end the subtask, and no more than its caps.
    assert vertical >= 3 and horizontal >= 3, (vertical, horizontal)
    assert 10 <= table_sweeps <= 19, table_sweeps
    events = [m for _, m in loc.events]
    assert any("each chosen by Eq. 1 among 43 candidates" in m for m in events), events
    assert any("table met its stop rule" in m for m in events), events
    # The pose block and the top block handed on, as the separate subtasks' are.
    est = loc.table_estimate()
    assert np.allclose(est["pose"], table_pose, atol=0.003), est
    assert est["top"] is not None and np.asarray(est["top_covariance"]).shape == (3, 3)
    assert loc.is_done()
    t_true, _ = sensor.truth_robot()
    assert math.dist(loc.estimate()[:3], t_true) < 0.01
