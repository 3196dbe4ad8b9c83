"""Scenario and run_episode: the simulated D-DAFS loop end to end (ideal sensor), its record,
reproducibility from the seed, and the errors for bad scenes."""

from __future__ import annotations

import math
import statistics
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

import ddafs
from ddafs import DdafsError

TABLE = (0.0, 0.0, 1.0, 1.0)
TRUTH = (0.62, 0.41, 0.7)
PARTICLES = 2000
SEEDS = [1, 2, 3, 4, 5]


@pytest.fixture(scope="module")
def task():
    return ddafs.TaskSpec.paper_rectangle(PARTICLES)


@pytest.fixture(scope="module")
def scenario():
    return ddafs.Scenario(ddafs.Rectangle(0.25, 0.15), TRUTH, table=TABLE)


@pytest.fixture(scope="module")
def episodes(task, scenario):
    return [ddafs.run_episode(task, scenario, s) for s in SEEDS]


# --------------------------------------------------------------------------- Scenario


def test_scenario_attributes(scenario):
    assert scenario.pose == TRUTH
    assert scenario.table == TABLE
    assert scenario.sensor == "ideal"
    assert scenario.sigma_p == 0.005
    assert scenario.sigma_n == pytest.approx(math.radians(6))
    assert scenario.tip_radius == 0.0125
    assert scenario.height == 0.1
    shape = scenario.shape
    assert isinstance(shape, ddafs.ConvexPolygon)
    np.testing.assert_allclose(shape.vertices, ddafs.Rectangle(0.25, 0.15).vertices)
    assert "Scenario(" in repr(scenario)


def test_scenario_keyword_arguments():
    tri = ddafs.ConvexPolygon([[-0.05, -0.04], [0.12, -0.02], [0.03, 0.09]])
    s = ddafs.Scenario(
        tri,
        np.array([1.0, 1.5, -0.3]),
        table=(0.0, 0.0, 2.0, 2.0),
        sensor="ideal",
        sigma_p=0.002,
        sigma_n=0.05,
        tip_radius=0.01,
        height=0.2,
    )
    assert (s.sigma_p, s.sigma_n, s.tip_radius, s.height) == (0.002, 0.05, 0.01, 0.2)
    assert len(s.shape) == 3


@pytest.mark.parametrize(
    "pose",
    [
        pytest.param((0.98, 0.5, 0.0), id="over-the-right-edge"),
        pytest.param((0.5, 0.05, 0.0), id="over-the-bottom-edge"),
        pytest.param((0.5, 0.5 + 0.45, math.pi / 2), id="rotated-over-the-top"),
        pytest.param((3.0, 3.0, 0.0), id="far-away"),
    ],
)
def test_scenario_refuses_an_object_off_the_table(pose):
    with pytest.raises(DdafsError, match="off the table"):
        ddafs.Scenario(ddafs.Rectangle(0.25, 0.15), pose, table=TABLE)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"sensor": "lidar"}, "lidar"),
        ({"sigma_p": 0.0}, "sigma_p"),
        ({"sigma_n": -0.1}, "sigma_n"),
        ({"tip_radius": float("nan")}, "tip_radius"),
        ({"height": 0.0}, "height"),
        ({"table": (1.0, 0.0, 0.0, 1.0)}, "bounds"),
        ({"pose": (0.5, 0.5)}, "pose"),
        ({"pose": (0.5, float("nan"), 0.0)}, "pose"),
    ],
)
def test_scenario_rejects_bad_input(kwargs, match):
    args = {"shape": ddafs.Rectangle(0.25, 0.15), "pose": TRUTH, "table": TABLE}
    args.update(kwargs)
    with pytest.raises(DdafsError, match=match):
        ddafs.Scenario(**args)


# --------------------------------------------------------------------------- run_episode


def test_episode_finds_the_object(episodes):
    for e in episodes:
        assert e.found
        assert e.state == "finished"
        assert any(r.subtask == 1 for r in e.sweep_records)  # S2 ran
        assert any("S1 -> S2" in m for _, m in e.events)
        assert e.truth == TRUTH
    # achieved (ideal sensor with its default stop noise, 2000 particles, seeds 1-5):
    # 3.33, 3.36, 2.02, 2.41, 4.29 mm (median 3.33 mm) and 1.21, 0.17, 0.37, 0.79, 3.17 deg
    errors = [e.error_translation for e in episodes]
    assert statistics.median(errors) < 0.008, errors
    assert max(errors) < 0.010, errors
    assert max(e.error_yaw for e in episodes) < math.radians(8), [e.error_yaw for e in episodes]
    best = min(episodes, key=lambda e: e.error_translation)
    assert best.error_translation < 0.005
    x, y, _ = best.estimate
    assert math.hypot(x - TRUTH[0], y - TRUTH[1]) == pytest.approx(best.error_translation)


def test_episode_record_is_consistent(episodes, task):
    for e in episodes:
        recs = e.sweep_records
        assert e.sweeps == len(recs) > 0
        assert [r.subtask for r in recs] == sorted(r.subtask for r in recs)
        assert recs[0].subtask == 0 and recs[-1].subtask == 1
        for r in recs:
            assert r.planned.radius == pytest.approx(task.tip_radius)
            assert r.executed.start == r.planned.start
            assert r.executed.length <= r.planned.length + 1e-9
            assert r.compute_s >= 0.0 and r.duration_s >= 0.0
            if r.blocked:
                assert r.contact is None and r.executed.length == 0.0
            if r.contact is None and not r.blocked:
                assert r.executed.end == pytest.approx(r.planned.end)
            if r.contact is not None:
                assert r.contact.normal is not None
                assert math.dist(r.contact.point, r.executed.end) < task.tip_radius + 0.03
        # the S1 sweep that switched to S2 ended in the first contact
        first_s2 = next(i for i, r in enumerate(recs) if r.subtask == 1)
        assert recs[first_s2 - 1].contact is not None
        assert all(r.contact is None for r in recs[: first_s2 - 1])
        assert e.compute_time_s == pytest.approx(sum(r.compute_s for r in recs), rel=1e-9, abs=1e-12)
        assert e.path_length >= sum(r.executed.length for r in recs) - 1e-9
        assert 0.0 <= e.error_yaw <= math.pi / 2  # modulo the rectangle's symmetry
        assert e.success == (e.error_translation <= 0.005 and e.error_yaw <= math.radians(5))
        assert all(isinstance(k, int) and isinstance(m, str) for k, m in e.events)
        cov = e.covariance
        assert cov.shape == (3, 3)
        np.testing.assert_allclose(cov, cov.T)
        assert "Episode(" in repr(e) and "SweepRecord(" in repr(recs[0])


def test_episode_is_reproducible_for_a_seed(task, scenario, episodes):
    again = ddafs.run_episode(task, scenario, SEEDS[0])
    first = episodes[0]
    assert again.estimate == first.estimate
    assert again.sweeps == first.sweeps
    assert again.path_length == first.path_length
    assert again.events == first.events
    assert again.seed == first.seed == SEEDS[0]
    assert [r.executed.end for r in again.sweep_records] == [r.executed.end for r in first.sweep_records]
    # different seeds give different noise, hence different estimates
    assert len({e.estimate for e in episodes}) == len(episodes)


def test_episode_seed_from_a_numpy_generator(task, scenario):
    a = ddafs.run_episode(task, scenario, np.random.default_rng(42))
    b = ddafs.run_episode(task, scenario, np.random.default_rng(42))
    assert a.estimate == b.estimate and a.seed == b.seed


def test_episode_both_modes_run(scenario):
    # achieved (seed 7): paper 11.9 mm / 6.1 deg, ddafs 2.6 mm / 1.2 deg
    bounds = {"paper": (0.03, math.radians(15)), "ddafs": (0.008, math.radians(3.5))}
    for mode, (max_translation, max_yaw) in bounds.items():
        task = ddafs.TaskSpec.paper_rectangle(PARTICLES, mode=mode)
        e = ddafs.run_episode(task, scenario, 7)
        assert e.found
        assert any(r.subtask == 1 for r in e.sweep_records)
        assert e.error_translation < max_translation, (mode, e.error_translation)
        assert e.error_yaw < max_yaw, (mode, e.error_yaw)


def test_episode_in_threads_matches_sequential(task, scenario, episodes):
    with ThreadPoolExecutor(max_workers=4) as pool:
        parallel = list(pool.map(lambda s: ddafs.run_episode(task, scenario, s), SEEDS))
    assert [e.estimate for e in parallel] == [e.estimate for e in episodes]


def test_episode_from_a_toml_task(scenario):
    text = ddafs.TaskSpec.paper_rectangle(PARTICLES).to_toml()
    e = ddafs.run_episode(ddafs.TaskSpec.from_toml(text), scenario, SEEDS[0])
    want = ddafs.run_episode(ddafs.TaskSpec.paper_rectangle(PARTICLES), scenario, SEEDS[0])
    assert e.estimate == want.estimate


def test_episode_refuses_a_tip_radius_mismatch(task):
    scenario = ddafs.Scenario(ddafs.Rectangle(0.25, 0.15), TRUTH, table=TABLE, tip_radius=0.01)
    with pytest.raises(DdafsError, match="radius"):
        ddafs.run_episode(task, scenario, 1)


@pytest.mark.parametrize("seed", [-1, 2**64, 1.5, "seven", None])
def test_episode_rejects_bad_seeds(task, scenario, seed):
    with pytest.raises(DdafsError, match="seed"):
        ddafs.run_episode(task, scenario, seed)
