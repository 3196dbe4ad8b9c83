"""Where to sense next: expected information gain (Eq. 2), reward terms (Eq. 1), candidates."""

from __future__ import annotations

import math

import numpy as np
import pytest

import ddafs

R = 0.0125


def _belief(rect, poses, **kw):
    return ddafs.ParticleBelief(rect, np.asarray(poses, dtype=float), R, **kw)


def _x_uncertain(rect, n=2000):
    """x spread over 6 cm; y and yaw known."""
    poses = np.column_stack([np.linspace(0.47, 0.53, n), np.full(n, 0.5), np.zeros(n)])
    return _belief(rect, poses)


def test_a_sweep_far_from_every_particle_gains_nothing(rect):
    b = _x_uncertain(rect)
    far = ddafs.Sweep((3.0, 3.0), (4.0, 3.0), R)
    assert ddafs.expected_information_gain(b, far) == 0.0
    g = ddafs.GridBelief((0.0, 0.0, 1.0, 1.0), 0.05, rect, R)
    assert ddafs.expected_information_gain(g, far) == 0.0


def test_a_sweep_that_splits_the_weight_in_two_gains_ln2(rect):
    poses = [(0.5, 0.5, 0.0)] * 50 + [(0.9, 0.5, 0.0)] * 50
    b = _belief(rect, poses)
    # Along y at x = 0.5: half the particles are hit at one place, the rest are missed.
    s = ddafs.Sweep((0.5, 0.1), (0.5, 0.5), R)
    assert ddafs.expected_information_gain(b, s) == pytest.approx(math.log(2), abs=1e-9)
    # Unequal halves: the binary entropy.
    poses = [(0.5, 0.5, 0.0)] * 30 + [(0.9, 0.5, 0.0)] * 70
    h = -(0.3 * math.log(0.3) + 0.7 * math.log(0.7))
    assert ddafs.expected_information_gain(_belief(rect, poses), s) == pytest.approx(h, abs=1e-9)


def test_gain_grows_with_what_the_sweep_can_tell_apart(rect):
    b = _x_uncertain(rect)
    # The +x face's position is unknown (6 cm spread), the +y face's is known.
    along_x = ddafs.Sweep((0.8, 0.5), (0.5, 0.5), R)
    along_y = ddafs.Sweep((0.5, 0.8), (0.5, 0.5), R)
    gx = ddafs.expected_information_gain(b, along_x)
    gy = ddafs.expected_information_gain(b, along_y)
    assert gy == pytest.approx(0.0, abs=1e-12)
    # Twelve 5 mm bins over 6 cm, blurred by 5 mm noise: well over 1 nat, under ln 12.
    assert 1.0 < gx < math.log(12)
    # Finer bins and less noise can only tell more apart.
    assert ddafs.expected_information_gain(b, along_x, resolution=0.001, noise=0.001) > gx
    # parry's shape cast gives the same outcomes.
    assert ddafs.expected_information_gain(b, along_x, method="parry") == pytest.approx(gx, abs=1e-9)
    # A sub-sample estimates it.
    sub = ddafs.expected_information_gain(b, along_x, max_hypotheses=500)
    assert sub == pytest.approx(gx, abs=0.05)


def test_reward_terms_follow_eq1_and_the_weights_change_the_choice(rect):
    b = _x_uncertain(rect)
    cands = ddafs.face_candidates(rect, (0.5, 0.5, 0.0), R, standoff=0.1, depth=0.3)
    sweeps = [s for s, _ in cands]
    faces = [f for _, f in cands]
    assert faces == [0, 1, 2, 3]
    near_minus_x = (0.2, 0.5)
    info_only = ddafs.reward_terms(b, sweeps, tip=near_minus_x, weights=(1.0, 0.0, 0.0))
    assert set(info_only) >= {"information", "motion", "computation", "reward", "best", "p_blocked"}
    info = info_only["information"]
    assert info[0] == pytest.approx(0.0, abs=1e-12) and info[2] == pytest.approx(0.0, abs=1e-12)
    assert info[1] > 1.0 and info[3] > 1.0
    assert faces[info_only["best"]] in (1, 3)
    # With motion weighed in, the face beside the tip wins; from the other side, the other.
    w = (1.0, 1.0, 0.0)
    near = ddafs.reward_terms(b, sweeps, tip=near_minus_x, weights=w)
    assert faces[near["best"]] == 3
    far = ddafs.reward_terms(b, sweeps, tip=(0.8, 0.5), weights=w)
    assert faces[far["best"]] == 1
    # Eq. 1 exactly, with both costs normalised by the costliest candidate.
    m = near["motion_raw"]
    np.testing.assert_allclose(near["motion"], m / m.max())
    np.testing.assert_allclose(near["reward"], near["information"] - near["motion"] - 0.0 * near["computation"])
    # The motion leg: tip to start, then the sweep.
    s3 = sweeps[3]
    expect = math.dist(near_minus_x, s3.start) + s3.length
    assert m[3] == pytest.approx(expect)
    assert ddafs.motion_cost(s3, tip=near_minus_x) == pytest.approx(expect)
    # As time: 1 m at 0.5 m/s with 1 m/s^2 ramps takes 2.5 s; a short leg never cruises.
    one_m = ddafs.Sweep((0.0, 0.0), (1.0, 0.0), R)
    assert ddafs.motion_cost(one_m, speed=0.5, acceleration=1.0) == pytest.approx(2.5)
    short = ddafs.Sweep((0.0, 0.0), (0.04, 0.0), R)
    assert ddafs.motion_cost(short, speed=0.5, acceleration=1.0) == pytest.approx(0.4)
    timed = ddafs.reward_terms(b, sweeps, tip=near_minus_x, speed=0.5, acceleration=1.0)
    assert timed["motion_raw"][3] < timed["motion_raw"][1]


def test_candidates_with_offsets_angles_and_a_table(rect):
    c = ddafs.face_candidates(
        rect, (0.5, 0.5, 0.3), R, 0.1, 0.3, offsets=[-0.25, 0.0, 0.25], angles_deg=[-20.0, 0.0, 20.0]
    )
    assert len(c) == 36
    # On a table cut just right of the object, the +x face's start moves in to the edge.
    cut = ddafs.face_candidates(rect, (0.5, 0.5, 0.0), R, 0.1, 0.3, table=(0.0, 0.0, 0.66, 1.0))
    assert [f for _, f in cut] == [0, 1, 2, 3]
    assert cut[1][0].start[0] == pytest.approx(0.66)
    assert all(s.end[0] <= 0.66 + 1e-12 for s, _ in cut)
    # Cut inside the object, the +x face is off the table: its candidate is dropped.
    cut = ddafs.face_candidates(rect, (0.5, 0.5, 0.0), R, 0.1, 0.3, table=(0.0, 0.0, 0.62, 1.0))
    assert [f for _, f in cut] == [0, 2, 3]
    with pytest.raises(ddafs.DdafsError, match="offsets"):
        ddafs.face_candidates(rect, (0.5, 0.5, 0.0), R, 0.1, 0.3, offsets=[0.9])


def test_bad_planning_input_is_a_clear_error(rect):
    b = _x_uncertain(rect)
    s = ddafs.Sweep((0.8, 0.5), (0.5, 0.5), R)
    with pytest.raises(ddafs.DdafsError, match="belief"):
        ddafs.expected_information_gain("not a belief", s)  # type: ignore[arg-type]
    with pytest.raises(ddafs.DdafsError, match="radius"):
        ddafs.expected_information_gain(b, ddafs.Sweep((0.8, 0.5), (0.5, 0.5), 0.02))
    with pytest.raises(ddafs.DdafsError, match="resolution"):
        ddafs.expected_information_gain(b, s, resolution=0.0)
    with pytest.raises(ddafs.DdafsError, match="method"):
        ddafs.expected_information_gain(b, s, method="guess")
    with pytest.raises(ddafs.DdafsError, match="weights.motion"):
        ddafs.reward_terms(b, [s], weights=(1.0, -1.0, 0.0))
    with pytest.raises(ddafs.DdafsError, match="acceleration"):
        ddafs.reward_terms(b, [s], speed=0.5)
    with pytest.raises(ddafs.DdafsError, match="empty"):
        ddafs.reward_terms(b, [])
    with pytest.raises(ddafs.DdafsError, match="policy"):
        ddafs.TaskSpec.paper_rectangle(policy="random")


def test_the_info_policy_runs_an_episode(rect):
    task = ddafs.TaskSpec.paper_rectangle(particles=2000, policy="info")
    sc = ddafs.Scenario(rect, (0.38, 0.57, 2.1), table=(0.0, 0.0, 1.0, 1.0))
    ep = ddafs.run_episode(task, sc, 5)
    assert ep.success, (ep.error_translation, ep.error_yaw)
    # achieved: 2.48 mm and 1.41 deg
    assert ep.error_translation < 0.006 and ep.error_yaw < math.radians(3.5), (ep.error_translation, ep.error_yaw)
    again = ddafs.run_episode(task, sc, 5)
    assert again.estimate == ep.estimate
