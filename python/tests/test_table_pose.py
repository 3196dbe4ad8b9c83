"""The table's pose in the robot frame from Python: Scenario(mesh, 6-pose, table,
table_pose=(x, y, yaw)) keeps it, pickles it, refuses it for a planar scene or non-finite,
and an episode on a placed table reports its truth in the robot frame."""

import math
import pickle

import pytest

import ddafs

TABLE = (0.0, 0.0, 0.5, 0.8)
POSE = (0.24, 0.42, -0.005, 0.025, -0.02, 2.4)
PLACED = (0.02, -0.015, 0.03)


def vblock():
    return ddafs.Mesh.v_block(0.16, 0.10, 0.10, 0.05, 0.025, 0.03)


def in_robot_frame(table_pose, pose):
    """The table-frame pose on a table at table_pose, by hand: (x, y) rotated by the
    table's yaw and moved, z, roll and pitch unchanged, the yaws added (wrapped)."""
    tx, ty, th = table_pose
    x, y, z, roll, pitch, yaw = pose
    c, s = math.cos(th), math.sin(th)
    w = math.atan2(math.sin(yaw + th), math.cos(yaw + th))
    return (tx + c * x - s * y, ty + s * x + c * y, z, roll, pitch, w)


def test_a_mesh_scenario_keeps_its_table_pose_and_pickles_it():
    sc = ddafs.Scenario(vblock(), POSE, TABLE, table_pose=PLACED)
    assert sc.table_pose == PLACED
    assert sc.pose == POSE and sc.table == TABLE
    back = pickle.loads(pickle.dumps(sc))
    assert back.table_pose == PLACED and back.pose == POSE
    assert "table_pose=(0.02, -0.015, 0.03)" in repr(sc)
    plain = ddafs.Scenario(vblock(), POSE, TABLE)
    assert plain.table_pose == (0.0, 0.0, 0.0)
    assert "table_pose" not in repr(plain)
    assert pickle.loads(pickle.dumps(plain)).table_pose == (0.0, 0.0, 0.0)
    # A planar scene has no table pose.
    rect = ddafs.ConvexPolygon([[-0.09, -0.05], [0.09, -0.05], [0.09, 0.05], [-0.09, 0.05]])
    assert ddafs.Scenario(rect, (0.25, 0.4, 0.3), TABLE).table_pose is None


def test_bad_table_poses_raise_naming_them():
    with pytest.raises(ddafs.DdafsError, match="table_pose.yaw"):
        ddafs.Scenario(vblock(), POSE, TABLE, table_pose=(0.0, 0.0, math.nan))
    with pytest.raises(ddafs.DdafsError, match="table_pose.x"):
        ddafs.Scenario(vblock(), POSE, TABLE, table_pose=(math.inf, 0.0, 0.0))
    rect = ddafs.ConvexPolygon([[-0.09, -0.05], [0.09, -0.05], [0.09, 0.05], [-0.09, 0.05]])
    with pytest.raises(ddafs.DdafsError, match="table_pose needs a 6-DOF scenario"):
        ddafs.Scenario(rect, (0.25, 0.4, 0.3), TABLE, table_pose=PLACED)
    # A pose of two numbers is refused by the argument's conversion, naming it.
    with pytest.raises(ValueError, match="table_pose"):
        ddafs.Scenario(vblock(), POSE, TABLE, table_pose=(0.0, 0.0))


def test_an_episode_on_a_placed_table_reports_the_robot_frame_truth():
    task = ddafs.TaskSpec.builtin("plate-6dof")
    sc = ddafs.Scenario(vblock(), POSE, TABLE, table_pose=PLACED)
    ep = ddafs.run_episode(task, sc, 5)
    want = in_robot_frame(PLACED, POSE)
    assert len(ep.truth) == 6
    assert all(abs(a - b) < 1e-12 for a, b in zip(ep.truth, want)), (ep.truth, want)
    # The identity table pose is the scene without one: the same episode.
    same = ddafs.Scenario(vblock(), POSE, TABLE, table_pose=(0.0, 0.0, 0.0))
    plain = ddafs.Scenario(vblock(), POSE, TABLE)
    a, b = ddafs.run_episode(task, same, 5), ddafs.run_episode(task, plain, 5)
    assert a.truth == b.truth == POSE
    assert a.estimate == b.estimate
