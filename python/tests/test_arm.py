"""The arm sensor (Scenario(sensor="arm")) and contact_from_wrench: contacts from wrist
wrenches, the wrench stream in episodes, reproducibility and the errors for bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

import ddafs
from ddafs import DdafsError

TABLE = (0.0, 0.0, 1.0, 1.0)
TRUTH = (0.62, 0.41, 0.7)

# A tool pointing down: sensor x = table x, sensor y = -table y, sensor z = -table z.
DOWN = np.diag([1.0, -1.0, -1.0])


def wrench_at(force_w, point_w, sensor_pos, rot=DOWN):
    """Force and torque about the sensor origin, in the sensor frame, of a point force."""
    f_s = rot.T @ np.asarray(force_w)
    p_s = rot.T @ (np.asarray(point_w) - np.asarray(sensor_pos))
    return f_s, np.cross(p_s, f_s)


def test_known_contacts_are_recovered():
    r = 0.0125
    sensor_pos = np.array([0.4, 0.3, 0.25])
    centre_s = (0.0, 0.0, 0.2)  # the tip 0.2 m down the tool
    centre_w = sensor_pos + DOWN @ np.array(centre_s)
    rng = np.random.default_rng(3)
    errs = []
    for a in np.linspace(0.0, 2 * math.pi, 24, endpoint=False):
        n = np.array([math.cos(a), math.sin(a), 0.0])
        p = centre_w - r * n
        f, t = wrench_at(50.0 * n, p, sensor_pos)
        c = ddafs.contact_from_wrench(f, t, centre_s, r, sensor_pos, DOWN)
        assert np.allclose(c.point, p, atol=1e-12)
        assert np.allclose(c.normal, n, atol=1e-12)
        assert c.torque_residual < 1e-9 and c.line_distance < 1e-12
        assert c.plausible(1e-6)
        assert np.allclose(c.contact.point, p[:2]) and np.allclose(c.contact.normal, n[:2])
        # With 0.5 N of force noise the normal is off by about 0.5 / 50 rad.
        fn = f + rng.normal(0.0, 0.5, 3)
        c = ddafs.contact_from_wrench(fn, t, centre_s, r, sensor_pos, DOWN)
        errs.append(math.acos(min(1.0, float(np.dot(c.normal, n)))))
    rms = math.sqrt(sum(e * e for e in errs) / len(errs))
    # two noisy axes across the force: sqrt(2) * 0.5 / 50 = 0.0141 rad expected; achieved 0.0149
    assert 0.010 < rms < 0.020


def test_line_model_undoes_friction():
    r = 0.0125
    n = np.array([0.6, 0.8, 0.0])
    t = np.array([-0.8, 0.6, 0.0])
    centre = np.array([0.0, 0.0, 0.2])
    p = centre - r * n
    f = 50.0 * n + 10.0 * t  # mu = 0.2
    tq = np.cross(p, f)
    plain = ddafs.contact_from_wrench(f, tq, centre, r)
    line = ddafs.contact_from_wrench(f, tq, centre, r, model="line")
    assert math.acos(float(np.dot(plain.normal, n))) == pytest.approx(math.atan(0.2))
    assert np.allclose(line.normal, n, atol=1e-9) and np.allclose(line.point, p)
    with pytest.raises(DdafsError, match="unknown model"):
        ddafs.contact_from_wrench(f, tq, centre, r, model="magic")


def test_impossible_wrench_is_flagged_and_bad_input_refused():
    # The force line 5 cm from the tip centre: no contact on a 12.5 mm sphere makes that.
    f = np.array([50.0, 0.0, 0.0])
    t = np.cross(np.array([0.0, 0.0, 0.15]), f)
    c = ddafs.contact_from_wrench(f, t, (0.0, 0.0, 0.2), 0.0125)
    assert c.line_distance == pytest.approx(0.05)
    assert c.torque_residual == pytest.approx(2.5)
    assert not c.plausible(0.0125)
    with pytest.raises(DdafsError, match="wrench.force"):
        ddafs.contact_from_wrench((0.1, 0, 0), (0, 0, 0), (0, 0, 0.2), 0.0125)
    with pytest.raises(DdafsError, match="tip.radius"):
        ddafs.contact_from_wrench(f, t, (0, 0, 0.2), -1.0)
    with pytest.raises(DdafsError, match="rotation"):
        ddafs.contact_from_wrench(f, t, (0, 0, 0.2), 0.0125, (0, 0, 0), np.eye(3) * 2)
    with pytest.raises(DdafsError, match="3 values"):
        ddafs.contact_from_wrench((1.0, 2.0), t, (0, 0, 0.2), 0.0125)
    with pytest.raises(DdafsError, match="finite"):
        ddafs.contact_from_wrench((math.nan, 0, 60), t, (0, 0, 0.2), 0.0125)


@pytest.fixture(scope="module")
def arm_episode():
    task = ddafs.TaskSpec.paper_rectangle(2000)
    scene = ddafs.Scenario(
        ddafs.Rectangle(0.25, 0.15), TRUTH, table=TABLE, sensor="arm", threshold=50.0
    )
    return task, scene, ddafs.run_episode(task, scene, 1)


def test_arm_episode_records_the_wrench_stream(arm_episode):
    task, scene, ep = arm_episode
    assert scene.sensor == "arm" and scene.arm["threshold"] == 50.0
    assert scene.arm["control_rate"] == 1000.0 and scene.arm["speed"] is None
    assert ep.found
    # achieved (seed 1): 2.62 mm and 0.89 deg
    assert ep.error_translation < 0.007 and ep.error_yaw < math.radians(2.5), (ep.error_translation, ep.error_yaw)
    w = ep.wrenches
    assert w.ndim == 2 and w.shape[1] == 11 and w.shape[0] > 1000
    # t: simulated seconds of sweep motion, 1 ms apart within a sweep, sweeps in order.
    assert np.all(np.diff(w[:, 0]) > 0)
    assert np.all(np.diff(w[:, 1]) >= 0)
    durations = sum(s.duration_s for s in ep.sweep_records)
    assert w[-1, 0] == pytest.approx(durations, abs=1e-9)
    # Every contact sweep fired above the threshold; the tip is at its height.
    force = np.linalg.norm(w[:, 2:5], axis=1)
    for k, s in enumerate(ep.sweep_records):
        if s.contact is not None:
            assert force[w[:, 1] == k].max() > 50.0
    assert np.allclose(w[:, 10], scene.arm["tip_height"])
    again = ddafs.run_episode(task, scene, 1)
    assert again.estimate == ep.estimate and np.array_equal(again.wrenches, w)
    other = ddafs.run_episode(task, scene, 2)
    assert not np.array_equal(other.wrenches[:100], w[:100])


def test_ideal_episode_has_no_wrenches_and_arm_parameters_are_checked():
    shape = ddafs.Rectangle(0.25, 0.15)
    scene = ddafs.Scenario(shape, TRUTH, table=TABLE)
    assert scene.arm is None
    quiet = ddafs.Scenario(
        shape, TRUTH, table=TABLE, sensor="arm", friction=0.0, record_wrenches=False
    )
    assert quiet.arm["friction"] == 0.0 and quiet.arm["record_wrenches"] is False
    assert quiet.arm["line_of_action"] is True
    task = ddafs.TaskSpec.paper_rectangle(2000)
    assert ddafs.run_episode(task, quiet, 1).wrenches.shape == (0, 11)
    with pytest.raises(DdafsError, match="sensor=\"arm\""):
        ddafs.Scenario(shape, TRUTH, table=TABLE, threshold=50.0)
    for kw, field in [
        ({"threshold": -1.0}, "arm.threshold"),
        ({"stiffness": 0.0}, "arm.stiffness"),
        ({"friction": -0.1}, "arm.friction"),
        ({"control_rate": 0.0}, "arm.control_rate"),
        ({"average_samples": 0}, "arm.average_samples"),
        ({"tip_height": 0.5}, "arm.tip_height"),
        ({"speed": 0.0}, "^arm.speed must be positive, got 0$"),  # as `ddafs ... --arm speed=0`
        ({"speed": -0.1}, r"^arm.speed must be positive, got -0\.1$"),
    ]:
        with pytest.raises(DdafsError, match=field):
            ddafs.Scenario(shape, TRUTH, table=TABLE, sensor="arm", **kw)
    with pytest.raises(DdafsError, match="unknown sensor"):
        ddafs.Scenario(shape, TRUTH, table=TABLE, sensor="laser")
