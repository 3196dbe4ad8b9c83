"""The ideal sensor's stop error (sensor "ideal" against "ideal-exact"), the selectable
hand-off prior, and task files the Localizer would not run as written."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

import ddafs
from ddafs import DdafsError

TABLE = (0.0, 0.0, 1.0, 1.0)
RECT = (0.25, 0.15)
TRUTH = (0.55, 0.45, 0.0)  # axis-aligned, so the stop's distance to the box is easy to compute
R = 0.0125


def box_distance(p, truth=TRUTH, size=RECT):
    """Distance from p to the axis-aligned box at truth (0 inside)."""
    dx = max(abs(p[0] - truth[0]) - size[0] / 2, 0.0)
    dy = max(abs(p[1] - truth[1]) - size[1] / 2, 0.0)
    return math.hypot(dx, dy)


def stop_gaps(sensor, seeds=range(1, 7)):
    task = ddafs.TaskSpec.paper_rectangle(2000)
    scene = ddafs.Scenario(ddafs.Rectangle(*RECT), TRUTH, table=TABLE, sensor=sensor)
    gaps = []
    for seed in seeds:
        ep = ddafs.run_episode(task, scene, seed)
        for s in ep.sweep_records:
            if s.contact is not None:
                gaps.append(box_distance(s.executed.end) - R)
    return np.array(gaps)


def test_the_default_ideal_sensor_has_the_arms_stop_error():
    scene = ddafs.Scenario(ddafs.Rectangle(*RECT), TRUTH, table=TABLE)
    assert scene.sensor == "ideal"
    assert scene.stop_error == pytest.approx(
        {"kinematic_sigma": 0.001, "depth_mean": 0.0014, "depth_sigma": 0.0002}
    )
    exact = ddafs.Scenario(ddafs.Rectangle(*RECT), TRUTH, table=TABLE, sensor="ideal-exact")
    assert exact.sensor == "ideal-exact"
    assert exact.stop_error == {"kinematic_sigma": 0.0, "depth_mean": 0.0, "depth_sigma": 0.0}
    arm = ddafs.Scenario(ddafs.Rectangle(*RECT), TRUTH, table=TABLE, sensor="arm")
    assert arm.stop_error is None


def test_exact_stops_touch_and_default_stops_carry_the_error():
    exact = stop_gaps("ideal-exact")
    assert len(exact) >= 20
    # The exact stop leaves the tip touching the face.
    assert np.abs(exact).max() < 1e-9
    noisy = stop_gaps("ideal")
    assert len(noisy) >= 20
    # The tip is reported past the first touch by about 1.4 mm on average, with the 1 mm
    # kinematic offset on top (the gap is negative inside the object's outline, clamped
    # at 0 by the box distance, so compare spreads and means loosely but both ways).
    assert np.abs(noisy).max() > 5e-4
    assert np.abs(noisy).max() < 0.008
    assert np.abs(noisy).mean() > 4e-4


def test_an_unknown_sensor_is_refused_by_name():
    with pytest.raises(DdafsError, match=r'"ideal-noisy".*"ideal-exact"'):
        ddafs.Scenario(ddafs.Rectangle(*RECT), TRUTH, table=TABLE, sensor="ideal-noisy")


def test_the_handoff_prior_is_selectable_and_checked():
    text = ddafs.TaskSpec.paper_rectangle(2000).to_toml()
    assert "handoff_prior" in text
    support = ddafs.TaskSpec.from_toml(text.replace('handoff_prior = "region"', 'handoff_prior = "support"'))
    assert 'handoff_prior = "support"' in support.to_toml()
    scene = ddafs.Scenario(ddafs.Rectangle(*RECT), TRUTH, table=TABLE)
    a = ddafs.run_episode(ddafs.TaskSpec.paper_rectangle(2000), scene, 3)
    b = ddafs.run_episode(support, scene, 3)
    assert a.estimate != b.estimate
    with pytest.raises(DdafsError, match="everywhere"):
        ddafs.TaskSpec.from_toml(text.replace('handoff_prior = "region"', 'handoff_prior = "everywhere"'))


def test_tasks_the_localizer_would_not_run_are_refused():
    text = ddafs.TaskSpec.paper_rectangle(2000).to_toml()
    with pytest.raises(DdafsError, match=r"subtasks\[0\]\.trigger.*first-contact"):
        ddafs.TaskSpec.from_toml(text.replace('trigger = "first-contact"', 'trigger = "converged"', 1))
    # The last subtask's block: from its header to the next top-level table, if any.
    start = text.rindex("[[subtasks]]")
    rest = re.search(r"\n\[(?!\[?subtasks)", text[start:])
    end = start + rest.start() if rest else len(text)
    three = text[:end] + "\n" + text[start:end] + text[end:]
    with pytest.raises(DdafsError, match="holds 3 planar subtasks"):
        ddafs.TaskSpec.from_toml(three)


def test_the_arm_task_widens_the_stop_noise_and_admits_spurious_stops():
    arm = ddafs.TaskSpec.arm_rectangle(2000).to_toml()
    assert "stop_sigma = 0.004" in arm and "spurious_contact = 0.05" in arm
    paper = ddafs.TaskSpec.arm_rectangle(2000, mode="paper").to_toml()
    assert "stop_sigma" not in paper and "spurious_contact" not in paper
    with pytest.raises(DdafsError, match='unknown mode "robot"'):
        ddafs.TaskSpec.arm_rectangle(2000, mode="robot")
    # A stop in free space during S2 (a force spike) does not wipe out the belief.
    scene = ddafs.Scenario(ddafs.Rectangle(0.18, 0.10), (0.25, 0.4, 0.3), table=(0.0, 0.0, 0.5, 0.8),
                           sensor="arm", faults={"spike_rate": 0.2})
    ep = ddafs.run_episode(ddafs.TaskSpec.arm_rectangle(2000), scene, 4)
    assert ep.faults["free_space_stops"] >= 1
    assert ep.found
