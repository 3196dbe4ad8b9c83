"""The arm in the 6-DOF scene from Python: Scenario(mesh, 6-pose, sensor="arm") with its
keyword parameters and faults, episodes with the arm's contacts, and their checks."""

import math
import pickle

import pytest

import ddafs

TABLE = (0.0, 0.0, 0.5, 0.8)
POSE = (0.24, 0.42, -0.005, 0.025, -0.02, 2.4)


def vblock():
    return ddafs.Mesh.v_block(0.16, 0.10, 0.10, 0.05, 0.025, 0.03)


def test_an_arm_scenario_on_a_mesh_keeps_its_parameters_and_pickles():
    sc = ddafs.Scenario(vblock(), POSE, TABLE, sensor="arm", friction=0.3, friction_bound=0.4)
    assert sc.sensor == "arm" and sc.pose == POSE
    arm = sc.arm
    assert arm["friction"] == 0.3 and arm["friction_bound"] == 0.4
    assert arm["friction_cone"] is True and arm["line_of_action"] is True
    assert sc.stop_error is None and sc.faults["spike_rate"] == 0.0
    back = pickle.loads(pickle.dumps(sc))
    assert back.arm == arm and back.pose == POSE and back.mesh is not None
    harsh = ddafs.Scenario(vblock(), POSE, TABLE, sensor="arm", faults="harsh")
    assert harsh.faults["spike_rate"] > 0.0


def test_bad_arm_parameters_on_a_mesh_raise_naming_them():
    with pytest.raises(ddafs.DdafsError, match="friction_bound"):
        ddafs.Scenario(vblock(), POSE, TABLE, sensor="arm", friction_bound=-0.1)
    with pytest.raises(ddafs.DdafsError, match="threshold"):
        ddafs.Scenario(vblock(), POSE, TABLE, sensor="arm", threshold=0.0)
    with pytest.raises(ddafs.DdafsError, match="faults"):
        ddafs.Scenario(vblock(), POSE, TABLE, faults="harsh")
    with pytest.raises(ddafs.DdafsError, match="spike_rat"):
        ddafs.Scenario(vblock(), POSE, TABLE, sensor="arm", faults={"spike_rat": 1.0})


def test_a_6dof_episode_with_the_arm_localises_the_part():
    sc = ddafs.Scenario(vblock(), POSE, TABLE, sensor="arm")
    task = ddafs.TaskSpec.builtin("plate-6dof")
    ep = ddafs.run_episode(task, sc, 5)
    assert len(ep.estimate) == 6
    assert ep.success, (ep.error_translation, ep.error_rotation, ep.finish_reason)
    assert ep.error_translation < 0.005 and ep.error_rotation < math.radians(5.0)
    # The arm's contacts are not the ideal sensor's: every S3 contact has a normal, and
    # the reported points lie within a few mm of the part or its plate.
    s3 = [s for s in ep.sweeps3 if s["subtask"] == 2]
    assert len(s3) >= 6 and all(s["contact"] is not None for s in s3)
    # The same seed, the same episode; the ideal sensor gives another.
    assert ddafs.run_episode(task, sc, 5).estimate == ep.estimate
    ideal = ddafs.Scenario(vblock(), POSE, TABLE)
    assert ddafs.run_episode(task, ideal, 5).estimate != ep.estimate


def test_the_raw_line_of_action_is_selectable_and_differs():
    task = ddafs.TaskSpec.builtin("plate-6dof")
    cone = ddafs.run_episode(task, ddafs.Scenario(vblock(), POSE, TABLE, sensor="arm"), 6)
    raw = ddafs.run_episode(
        task, ddafs.Scenario(vblock(), POSE, TABLE, sensor="arm", friction_cone=False), 6
    )
    c_normals = [s["contact"][1] for s in cone.sweeps3 if s["contact"] is not None]
    r_normals = [s["contact"][1] for s in raw.sweeps3 if s["contact"] is not None]
    assert c_normals[0] != r_normals[0]


def test_the_info_driven_s3_task_runs_and_its_settings_are_checked():
    task = ddafs.TaskSpec.builtin("plate-6dof-info")
    assert "plate-6dof-info" in ddafs.TaskSpec.builtin_names()
    assert "hypotheses = 256" in task.to_toml()
    ep = ddafs.run_episode(task, ddafs.Scenario(vblock(), POSE, TABLE), 2)
    assert ep.success, (ep.error_translation, ep.error_rotation)
    bad = task.to_toml().replace("hypotheses = 256", "hypotheses = 0")
    with pytest.raises(ddafs.DdafsError, match=r"policy\.info\.hypotheses"):
        ddafs.TaskSpec.from_toml(bad)
    bad = task.to_toml().replace("max_blocked = 0.2", "max_blocked = 2.0")
    with pytest.raises(ddafs.DdafsError, match=r"policy\.info\.max_blocked"):
        ddafs.TaskSpec.from_toml(bad)


def _sliding_wrench(n, u, mu, lever=0.2, r=0.0125):
    """The wrench at a sensor `lever` above a tip moving along `u` into a face of normal
    `n` with kinetic friction mu (sensor axes = table axes, tip at (0, 0, -lever))."""
    import numpy as np

    n, u = np.asarray(n, float), np.asarray(u, float)
    vt = u - n * u.dot(n)
    t = vt / np.linalg.norm(vt) if np.linalg.norm(vt) > 1e-12 else np.zeros(3)
    f = 50.0 * (n - mu * t)
    p = np.array([0.0, 0.0, -lever]) - r * n
    return f, np.cross(p, f)


def test_the_cone_model_recovers_a_sliding_contact_and_checks_its_input():
    import numpy as np

    n = np.array([0.0, 0.0, 1.0])
    u = np.array([0.05, 0.02, -1.0])
    u /= np.linalg.norm(u)
    f, tau = _sliding_wrench(n, u, 0.1)
    centre = (0.0, 0.0, -0.2)
    cone = ddafs.contact_from_wrench(
        f, tau, centre, 0.0125, model="cone", travel=u, force_sigma=0.0, torque_sigma=0.0
    )
    assert np.allclose(cone.normal, n, atol=1e-9)
    assert cone.along_travel < 0.0
    # The frictionless model reads the friction tilt (atan 0.1) as the normal.
    free = ddafs.contact_from_wrench(f, tau, centre, 0.0125)
    assert math.degrees(math.acos(np.dot(free.normal, n))) == pytest.approx(5.71, abs=0.01)
    with pytest.raises(ddafs.DdafsError, match="travel"):
        ddafs.contact_from_wrench(f, tau, centre, 0.0125, model="cone")
    with pytest.raises(ddafs.DdafsError, match="cone.bound"):
        ddafs.contact_from_wrench(f, tau, centre, 0.0125, model="cone", travel=u, friction_bound=-1.0)
    with pytest.raises(ddafs.DdafsError, match="cone"):
        ddafs.contact_from_wrench(f, tau, centre, 0.0125, model="conic", travel=u)
