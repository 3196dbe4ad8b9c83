"""Re-probing (the task's [reprobe] section): a contact is held until a confirmation sweep
along the same line meets it again; a spike in free space is found out and taken as free
travel; the arm task turns it on, with harsh faults it recovers the episodes the paper's
loop loses."""

from __future__ import annotations

import numpy as np
import pytest

import ddafs
from ddafs import DdafsError

from test_task import TABLE, TRUTH, Robot


def spike(action: ddafs.GuardedSweep, at: float):
    """A stop `at` (a fraction) along the planned sweep with a contact just ahead of the
    tip, where there is no object."""
    s, f = np.array(action.sweep.start), np.array(action.sweep.end)
    r = action.sweep.radius
    u = (f - s) / np.linalg.norm(f - s)
    stop = s + at * (f - s)
    return ddafs.Sweep(s, stop, r), ddafs.Contact(stop + r * u, -u), False


@pytest.fixture
def task() -> ddafs.TaskSpec:
    return ddafs.TaskSpec.paper_rectangle(particles=2000).with_reprobe(
        first_contact=True, surprising=True
    )


def test_the_section_is_exposed_and_checked():
    paper = ddafs.TaskSpec.paper_rectangle(particles=2000)
    assert paper.reprobe["first_contact"] is False and paper.reprobe["surprising"] is False
    arm = ddafs.TaskSpec.arm_rectangle(particles=2000)
    assert arm.reprobe["first_contact"] is True and arm.reprobe["surprising"] is True
    assert arm.consistency["covariance_inflation"] == 9.0
    t = paper.with_reprobe(first_contact=True, tolerance=0.01)
    assert "[reprobe]" in t.to_toml() and ddafs.TaskSpec.from_toml(t.to_toml()).reprobe == t.reprobe
    with pytest.raises(DdafsError, match="reprobe.overshoot"):
        paper.with_reprobe(tolerance=0.05, overshoot=0.02)
    with pytest.raises(DdafsError, match="reprobe.max_attempts"):
        paper.with_reprobe(max_attempts=0)
    with pytest.raises(DdafsError, match="tolerence"):
        paper.with_reprobe(tolerence=0.01)
    with pytest.raises(DdafsError, match="covariance_inflation"):
        paper.with_consistency(covariance_inflation=0.5)


def test_a_spike_in_the_raster_is_found_out_and_the_leg_resumes(task):
    rect = ddafs.Rectangle(0.25, 0.15)
    robot = Robot(0.25, 0.15, TRUTH)
    loc = ddafs.Localizer(task, rect, TABLE, seed=3)
    first = loc.next_action()
    loc.observe(*spike(first, 0.3))
    assert loc.confirming and loc.subtask() == 0
    before = loc.estimate()
    confirm = loc.next_action()
    assert loc.pending().sweep.start == confirm.sweep.start
    travelled, contact, blocked = robot.execute(confirm)
    assert contact is None
    loc.observe(travelled, contact, blocked=blocked)
    assert not loc.confirming
    assert loc.event_counts()["spurious"] == 1 and loc.subtask() == 0
    assert loc.estimate() != before  # the free travel was taken
    nxt = loc.next_action()
    assert nxt.sweep.start == confirm.sweep.end and nxt.sweep.end == first.sweep.end
    while (a := loc.next_action()) is not None:
        loc.observe(*robot.execute(a))
    x, y, _ = loc.estimate()
    assert np.hypot(x - TRUTH[0], y - TRUTH[1]) < 0.005
    assert loc.event_counts()["confirmed"] == 1


def test_a_held_contact_leaves_the_belief_untouched_and_a_bad_confirmation_changes_nothing(task):
    rect = ddafs.Rectangle(0.25, 0.15)
    robot = Robot(0.25, 0.15, TRUTH)
    loc = ddafs.Localizer(task, rect, TABLE, seed=3)
    while True:
        a = loc.next_action()
        out = robot.execute(a)
        loc.observe(*out)
        if out[1] is not None:
            break
    assert loc.confirming and loc.particles() is None
    confirm = loc.next_action()
    events = loc.event_records
    # A confirmation reported with the wrong tip radius is refused, and nothing changes.
    t, c, b = robot.execute(confirm)
    with pytest.raises(DdafsError):
        loc.observe(ddafs.Sweep(t.start, t.end, 0.02), c, blocked=b)
    assert loc.confirming and loc.event_records == events
    loc.observe(t, c, blocked=b)
    assert loc.event_counts()["confirmed"] == 1 and loc.subtask() == 1
    assert loc.consistency()["contacts"] == 2


def test_with_harsh_faults_the_arm_task_recovers_what_the_paper_loop_loses():
    box = ddafs.Rectangle(0.18, 0.10)
    table = (0.0, 0.0, 0.5, 0.8)
    arm = ddafs.TaskSpec.arm_rectangle(particles=2000)
    without = arm.with_reprobe(first_contact=False, surprising=False)
    rng = np.random.default_rng(20261215)
    wins = {"reprobe": 0, "without": 0}
    spurious = 0
    for i in range(8):
        pose = (rng.uniform(0.12, 0.38), rng.uniform(0.12, 0.68), rng.uniform(0, np.pi))
        # Spikes five times as often as under harsh: most episodes meet one or more. The
        # arm's stop-profile check is off, so that every spike reaches the Localizer.
        sc = ddafs.Scenario(
            box, pose, table, sensor="arm", faults={"spike_rate": 0.05}, profile_fraction=0.0
        )
        ep = ddafs.run_episode(arm, sc, 500 + i)
        wins["reprobe"] += ep.success
        spurious += sum(1 for _, kind, _ in ep.event_records if kind == "spurious")
        wins["without"] += ddafs.run_episode(without, sc, 500 + i).success
    assert spurious >= 8
    assert wins["reprobe"] >= 7 and wins["reprobe"] >= wins["without"] + 2, wins
