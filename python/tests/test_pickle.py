"""Every ddafs value type pickles and copies exactly, and a Localizer checkpointed mid-task
resumes bit-identically: the same next action, the same estimate, to the end."""

from __future__ import annotations

import copy
import math
import pickle

import numpy as np
import pytest

import ddafs
from ddafs import DdafsError

from test_task import TABLE, TRUTH, Robot

PARTICLES = 800


def same(a, b):
    """Both values give the same attributes (arrays bit for bit)."""
    assert type(a) is type(b)
    assert repr(a) == repr(b)


def roundtrips(x):
    """x through pickle (every protocol), copy and deepcopy."""
    out = [pickle.loads(pickle.dumps(x, protocol=p)) for p in range(2, pickle.HIGHEST_PROTOCOL + 1)]
    out += [copy.copy(x), copy.deepcopy(x)]
    for y in out:
        assert y is not x
        assert type(y) is type(x)
    return out


def test_shapes_sweeps_contacts_and_actions():
    rect = ddafs.Rectangle(0.25, 0.15)
    poly = ddafs.ConvexPolygon([[-0.05, -0.04], [0.12, -0.02], [0.03, 0.09]])
    sweep = ddafs.Sweep((0.1, 0.2), (0.9, 0.3), 0.0125)
    contact = ddafs.Contact((0.3, 0.4), (0.3, -0.7))
    bare = ddafs.Contact((0.3, 0.4))
    action = ddafs.GuardedSweep(sweep, 0.05)
    for x in (rect, poly):
        for y in roundtrips(x):
            same(x, y)
            assert np.array_equal(x.vertices, y.vertices)
            assert (x.area, x.symmetry, x.bounding_radius) == (y.area, y.symmetry, y.bounding_radius)
    for y in roundtrips(rect):
        assert isinstance(y, ddafs.Rectangle) and (y.length, y.width) == (0.25, 0.15)
    for y in roundtrips(sweep):
        assert (y.start, y.end, y.radius) == (sweep.start, sweep.end, sweep.radius)
    for c in (contact, bare):
        for y in roundtrips(c):
            # The normal is kept as stored, not normalised again.
            assert y.point == c.point and y.normal == c.normal
    for y in roundtrips(action):
        assert y.speed == 0.05 and y.sweep.end == sweep.end


def test_wrench_contact():
    w = ddafs.contact_from_wrench((0.0, -30.0, 4.0), (0.0, 0.0, 0.0), (0.5, 0.5, 0.1), 0.0125)
    for y in roundtrips(w):
        assert (y.point, y.normal, y.force, y.line_distance) == (w.point, w.normal, w.force, w.line_distance)
        assert y.contact.point == w.contact.point


def test_task_and_scenario():
    task = ddafs.TaskSpec.paper_rectangle(particles=1234, policy="info").with_checks(start_tolerance=0.02)
    arm = ddafs.Scenario(
        ddafs.Rectangle(0.18, 0.1), (0.25, 0.4, 0.3), table=(0.0, 0.0, 0.5, 0.8), sensor="arm",
        friction=0.4, faults="harsh",
    )
    ideal = ddafs.Scenario(ddafs.Rectangle(0.25, 0.15), TRUTH, table=TABLE, sensor="ideal-exact")
    for y in roundtrips(task):
        assert y.to_toml() == task.to_toml() and y.particles == 1234 and y.checks == task.checks
    for s in (arm, ideal):
        for y in roundtrips(s):
            same(s, y)
            assert (y.pose, y.table, y.sensor) == (s.pose, s.table, s.sensor)
    # The arm's settings and faults survive: the same episode comes out.
    t = ddafs.TaskSpec.arm_rectangle(particles=300)
    a = ddafs.run_episode(t, arm, seed=3)
    b = ddafs.run_episode(t, pickle.loads(pickle.dumps(arm)), seed=3)
    assert a.estimate == b.estimate and a.faults == b.faults


def test_episode_and_sweep_records():
    task = ddafs.TaskSpec.paper_rectangle(particles=PARTICLES)
    scene = ddafs.Scenario(ddafs.Rectangle(0.25, 0.15), TRUTH, table=TABLE)
    ep = ddafs.run_episode(task, scene, seed=2)
    for y in roundtrips(ep):
        for name in ("estimate", "truth", "seed", "error_translation", "error_yaw", "success", "sweeps",
                     "compute_time_s", "path_length", "found", "events", "event_records",
                     "finish_reason", "consistent", "collapses", "faults"):
            assert getattr(y, name) == getattr(ep, name), name
        assert np.array_equal(y.covariance, ep.covariance)
        assert y.state == ep.state
        for r, q in zip(ep.sweep_records, y.sweep_records):
            assert (r.planned.start, r.executed.end, r.contact and r.contact.normal, r.compute_s) == (
                q.planned.start, q.executed.end, q.contact and q.contact.normal, q.compute_s)
    rec = ep.sweep_records[-1]
    for y in roundtrips(rec):
        same(rec, y)


def test_beliefs(rect):
    grid = ddafs.GridBelief((0.0, 0.0, 1.0, 1.0), 0.1, rect, 0.0125, model="lut")
    grid.update(ddafs.Sweep((0.05, 0.0), (0.05, 1.0), 0.0125))
    for y in roundtrips(grid):
        assert np.array_equal(y.log_weights, grid.log_weights)
        assert np.array_equal(y.centers, grid.centers) and y.cell_size == grid.cell_size
    g2 = ddafs.GridBelief.from_bytes(grid.to_bytes())
    s = ddafs.Sweep((0.0, 0.5), (0.6, 0.5), 0.0125)
    c = ddafs.Contact((0.6, 0.5), (-1.0, 0.0))
    grid.update(s, c)
    g2.update(s, c)
    assert np.array_equal(g2.probabilities, grid.probabilities)

    p = ddafs.ParticleBelief.from_grid(grid, 500, seed=4, sigma_p=0.004)
    p.update(ddafs.Sweep((0.0, 0.3), (1.0, 0.3), 0.0125))
    for y in roundtrips(p):
        assert np.array_equal(y.poses, p.poses) and np.array_equal(y.log_weights, p.log_weights)
        assert np.array_equal(y.log_likelihoods, p.log_likelihoods) and y.history_len == p.history_len
    q = pickle.loads(pickle.dumps(p))
    # The same later updates and resampling give the same particles.
    for b in (p, q):
        b.update(s, c)
        b.resample(seed=9, move_steps=2)
    assert np.array_equal(p.poses, q.poses) and np.array_equal(p.weights, q.weights)


def snapshot(loc):
    p, g = loc.particles(), loc.grid()
    a = loc.pending()
    return (
        loc.subtask(), loc.estimate(), loc.covariance().tolist(), loc.event_records, loc.total_sweeps,
        None if a is None else (a.sweep.start, a.sweep.end, a.speed),
        None if p is None else (p.poses.tolist(), p.log_weights.tolist()),
        None if g is None else g.log_weights.tolist(),
        loc.consistency(), loc.fits(), loc.finish_reason(),
    )


def finish(loc, robot, limit=300):
    """Runs to the end; returns every (action, estimate) on the way."""
    trace = []
    for _ in range(limit):
        a = loc.next_action()
        if a is None:
            return trace
        travelled, contact, blocked = robot.execute(a)
        loc.observe(travelled, contact, blocked=blocked)
        trace.append(((a.sweep.start, a.sweep.end), loc.estimate()))
    raise AssertionError("the loop does not end")


@pytest.mark.parametrize("policy", ["open-loop", "info"])
def test_a_localizer_checkpointed_after_s1_and_after_two_s2_sweeps_resumes_identically(policy, rect):
    task = ddafs.TaskSpec.paper_rectangle(particles=PARTICLES, policy=policy)
    robot = Robot(0.25, 0.15, TRUTH)
    loc = ddafs.Localizer(task, rect, TABLE, seed=7)
    checkpoints = []
    s2_sweeps = 0
    for _ in range(300):
        a = loc.next_action()
        assert a is not None
        in_s1 = loc.subtask() == 0
        travelled, contact, blocked = robot.execute(a)
        loc.observe(travelled, contact, blocked=blocked)
        if in_s1 and loc.subtask() == 1:
            checkpoints.append(("after S1", loc.checkpoint(), snapshot(loc)))
        elif not in_s1 and loc.subtask() == 1:
            s2_sweeps += 1
            if s2_sweeps == 2:
                loc.next_action()  # with a sweep pending
                checkpoints.append(("after two S2 sweeps", pickle.dumps(loc), snapshot(loc)))
                break
    assert [c[0] for c in checkpoints] == ["after S1", "after two S2 sweeps"]
    for name, data, snap in checkpoints:
        a = ddafs.Localizer.restore(data) if name == "after S1" else pickle.loads(data)
        b = ddafs.Localizer.restore(a.checkpoint())
        assert snapshot(a) == snap, name
        ta, tb = finish(a, robot), finish(b, robot)
        assert ta == tb and ta, name
        assert snapshot(a) == snapshot(b)
    # The original goes on to the same end as its copy.
    c = copy.deepcopy(loc)
    assert finish(loc, robot) == finish(c, robot)
    assert snapshot(loc) == snapshot(c)


def test_bad_checkpoints_raise_named_errors(rect):
    task = ddafs.TaskSpec.paper_rectangle(particles=300)
    loc = ddafs.Localizer(task, rect, TABLE, seed=1)
    robot = Robot(0.25, 0.15, TRUTH)
    for _ in range(3):
        a = loc.next_action()
        t, c, b = robot.execute(a)
        loc.observe(t, c, blocked=b)
    data = loc.checkpoint()
    with pytest.raises(DdafsError, match="not a ddafs checkpoint"):
        ddafs.Localizer.restore(b"garbage")
    with pytest.raises(DdafsError, match="truncated"):
        ddafs.Localizer.restore(data[:-3])
    bad = bytearray(data)
    bad[40] ^= 0xFF
    with pytest.raises(DdafsError, match="checksum"):
        ddafs.Localizer.restore(bytes(bad))
    newer = bytearray(data)
    newer[8] += 1
    with pytest.raises(DdafsError, match="format version 2, this build of ddafs reads version 1"):
        ddafs.Localizer.restore(bytes(newer))
    with pytest.raises(DdafsError, match="not a Localizer checkpoint"):
        ddafs.Localizer.restore(ddafs.GridBelief((0, 0, 1, 1), 0.1, rect, 0.0125).to_bytes())
    with pytest.raises(DdafsError, match="unknown ddafs type"):
        ddafs._ddafs._restore("Nothing", b"")
    with pytest.raises(DdafsError, match="cannot restore"):
        ddafs._ddafs._restore("Sweep", data)
    rng = np.random.default_rng(0)
    for _ in range(200):
        junk = bytes(rng.integers(0, 256, size=int(rng.integers(0, 200)), dtype=np.uint8))
        for kind in ("Localizer", "ParticleBelief", "GridBelief", "Episode", "Scenario", "TaskSpec"):
            with pytest.raises(DdafsError):
                ddafs._ddafs._restore(kind, junk)


def test_a_localizer_checkpointed_while_a_contact_is_held_resumes_identically(rect):
    # [reprobe]: S1's contact (here a spike in free space) is held for a confirmation sweep.
    task = ddafs.TaskSpec.paper_rectangle(particles=PARTICLES).with_reprobe(
        first_contact=True, surprising=True
    )
    robot = Robot(0.25, 0.15, TRUTH)
    loc = ddafs.Localizer(task, rect, TABLE, seed=3)
    a = loc.next_action()
    s, f = np.array(a.sweep.start), np.array(a.sweep.end)
    u = (f - s) / np.linalg.norm(f - s)
    stop = s + 0.3 * (f - s)
    loc.observe(ddafs.Sweep(s, stop, a.sweep.radius), ddafs.Contact(stop + a.sweep.radius * u, -u))
    assert loc.confirming
    copies = [pickle.loads(pickle.dumps(loc)), ddafs.Localizer.restore(loc.checkpoint())]
    for c in copies:
        assert c.confirming and snapshot(c) == snapshot(loc)
    traces = [finish(x, robot) for x in [loc, *copies]]
    assert traces[0] == traces[1] == traces[2]
    assert loc.event_counts()["spurious"] == 1
    assert all(snapshot(c) == snapshot(loc) for c in copies)


def test_copy_is_a_clone_independent_of_the_original(rect):
    """``copy()`` (and so ``copy.copy`` / ``copy.deepcopy``) clones the Rust value: the copy
    holds the same state as a pickle round trip, and updating one leaves the other as it was."""
    grid = ddafs.GridBelief((0.0, 0.0, 1.0, 1.0), 0.1, rect, 0.0125)
    grid.update(ddafs.Sweep((0.05, 0.0), (0.05, 1.0), 0.0125))
    g = grid.copy()
    assert g is not grid and np.array_equal(g.log_weights, pickle.loads(pickle.dumps(grid)).log_weights)
    before = grid.log_weights.copy()
    g.update(ddafs.Sweep((0.0, 0.5), (0.6, 0.5), 0.0125), ddafs.Contact((0.6, 0.5), (-1.0, 0.0)))
    assert np.array_equal(grid.log_weights, before) and not np.array_equal(g.log_weights, before)

    p = ddafs.ParticleBelief.from_grid(grid, 400, seed=2)
    q, r = p.copy(), pickle.loads(pickle.dumps(p))
    poses, lw = p.poses.copy(), p.log_weights.copy()
    for b in (q, r):
        b.update(ddafs.Sweep((0.0, 0.45), (1.0, 0.45), 0.0125))
        b.resample(seed=3, move_steps=1)
    assert np.array_equal(q.poses, r.poses) and np.array_equal(q.log_weights, r.log_weights)
    assert np.array_equal(p.poses, poses) and np.array_equal(p.log_weights, lw)
    assert p.history_len == 0 and q.history_len == 1

    task = ddafs.TaskSpec.paper_rectangle(particles=300)
    robot = Robot(0.25, 0.15, TRUTH)
    loc = ddafs.Localizer(task, rect, TABLE, seed=5)
    a = loc.next_action()
    c = loc.copy()
    t, contact, blocked = robot.execute(a)
    c.observe(t, contact, blocked=blocked)
    assert loc.total_sweeps == 0 and c.total_sweeps == 1
    assert loc.pending() is not None and c.pending() is None
    loc.observe(t, contact, blocked=blocked)
    assert snapshot(loc) == snapshot(c)
