"""Simulated force-torque faults of the arm: Scenario(..., sensor="arm", faults=...),
Scenario.faults, Episode.faults, and the errors for bad fault settings."""

from __future__ import annotations

import numpy as np
import pytest

import ddafs
from ddafs import DdafsError

TABLE = (0.0, 0.0, 1.0, 1.0)
TRUTH = (0.62, 0.41, 0.7)
SHAPE = ddafs.Rectangle(0.25, 0.15)

FIELDS = [
    "spike_rate",
    "spike_magnitude",
    "spike_duration",
    "drop_probability",
    "drop_hold",
    "stale_probability",
    "force_drift",
    "torque_drift",
    "force_walk",
    "torque_walk",
    "force_range",
    "torque_range",
    "burst_rate",
    "burst_duration",
    "burst_sigma",
    "late_stop_samples",
    "late_stop_probability",
    "kinematic_sigma",
]


def arm(**kw):
    return ddafs.Scenario(SHAPE, TRUTH, table=TABLE, sensor="arm", **kw)


def test_faults_are_off_by_default_and_harsh_turns_them_all_on():
    none = arm().faults
    assert none is not None and list(none) == FIELDS
    assert none["spike_rate"] == 0.0 and none["drop_probability"] == 0.0
    assert none["late_stop_samples"] == 0 and none["kinematic_sigma"] is None
    assert none["drop_hold"] is True and isinstance(none["burst_duration"], int)
    assert arm(faults="none").faults == none
    harsh = arm(faults="harsh").faults
    assert harsh is not None
    for k in [
        "spike_rate",
        "drop_probability",
        "stale_probability",
        "force_drift",
        "force_walk",
        "force_range",
        "torque_range",
        "burst_rate",
        "late_stop_samples",
    ]:
        assert harsh[k] > 0, k
    assert harsh["kinematic_sigma"] == pytest.approx(0.003)
    # The ideal sensor has no faults.
    assert ddafs.Scenario(SHAPE, TRUTH, table=TABLE).faults is None


def test_a_dict_sets_parameters_by_name_over_an_optional_profile():
    f = arm(faults={"spike_rate": 0.5, "late_stop_samples": 4, "drop_hold": False}).faults
    assert f is not None
    assert f["spike_rate"] == 0.5 and f["late_stop_samples"] == 4
    assert f["drop_hold"] is False and f["force_range"] == 0.0
    g = arm(faults={"profile": "harsh", "spike_rate": 0.0, "kinematic_sigma": None}).faults
    assert g is not None
    assert g["spike_rate"] == 0.0 and g["kinematic_sigma"] is None
    # Every parameter read back sets the same faults again.
    h = arm(faults="harsh").faults
    assert h is not None
    assert g["force_range"] == h["force_range"] == 130.0
    assert arm(faults=dict(h)).faults == h


def test_faults_change_the_stream_and_are_counted():
    task = ddafs.TaskSpec.paper_rectangle(1000)
    clean = ddafs.run_episode(task, arm(), 2)
    assert clean.faults == {
        "spikes": 0,
        "drops": 0,
        "stale": 0,
        "saturated": 0,
        "bursts": 0,
        "late_stops": 0,
        "free_space_stops": 0,
        "transient_stops": 0,
        "rejected_contacts": 0,
    }
    # Without faults, faults="none" changes nothing, bit for bit.
    again = ddafs.run_episode(task, arm(faults="none"), 2)
    assert np.array_equal(again.wrenches, clean.wrenches)
    # Saturation clamps every force axis at the range.
    sat = ddafs.run_episode(task, arm(faults={"force_range": 55.0}), 2)
    w = sat.wrenches
    assert np.abs(w[:, 2:5]).max() <= 55.0
    assert np.abs(clean.wrenches[:, 2:5]).max() > 55.0
    assert sat.faults["saturated"] > 0
    # Stale samples repeat the sample before (impossible with noise otherwise).
    stale = ddafs.run_episode(task, arm(faults={"stale_probability": 0.05}), 2)
    ws = stale.wrenches
    repeats = int(np.all(ws[1:, 2:8] == ws[:-1, 2:8], axis=1).sum())
    assert repeats == stale.faults["stale"] > 0
    assert int(np.all(clean.wrenches[1:, 2:8] == clean.wrenches[:-1, 2:8], axis=1).sum()) == 0
    # Skipped drops leave gaps in the recorded stream.
    skip = ddafs.run_episode(task, arm(faults={"drop_probability": 0.05, "drop_hold": 0}), 2)
    assert skip.faults["drops"] > 0
    steps = np.round(np.diff(skip.wrenches[:, 0]) * 1000.0)
    assert (steps > 1).any()
    # Spikes stop sweeps in free space; harsh episodes are reproducible from the seed.
    spiky = ddafs.run_episode(task, arm(faults={"spike_rate": 0.2}), 2)
    assert spiky.faults["spikes"] > 0
    assert 0 < spiky.faults["free_space_stops"] <= spiky.faults["spikes"]
    a = ddafs.run_episode(task, arm(faults="harsh"), 5)
    b = ddafs.run_episode(task, arm(faults="harsh"), 5)
    assert a.faults == b.faults and a.estimate == b.estimate
    assert a.faults["drops"] > 0


@pytest.mark.parametrize(
    ("faults", "match"),
    [
        ("gentle", "unknown fault profile \"gentle\""),
        ({"spike_speed": 1.0}, "unknown fault parameter \"spike_speed\""),
        ({"spike_rate": -1.0}, "faults.spike_rate"),
        ({"drop_probability": 1.5}, "faults.drop_probability"),
        ({"stale_probability": float("nan")}, "faults.stale_probability"),
        ({"spike_duration": 0}, "faults.spike_duration"),
        ({"burst_duration": 1e9}, "faults.burst_duration"),
        ({"late_stop_probability": 2.0}, "faults.late_stop_probability"),
        ({"kinematic_sigma": -0.003}, "faults.kinematic_sigma"),
        ({"force_range": "big"}, "faults.force_range: expected a number"),
        ({"profile": 3}, "faults\\[\"profile\"\\] must be a string"),
        ({"profile": "rough"}, "unknown fault profile \"rough\""),
        ({1: 0.5}, "faults keys must be strings"),
        (0.5, "faults must be a profile name"),
        (["harsh"], "faults must be a profile name"),
    ],
)
def test_bad_faults_are_refused_naming_them(faults, match):
    with pytest.raises(DdafsError, match=match):
        arm(faults=faults)


def test_faults_need_the_arm():
    with pytest.raises(DdafsError, match="faults need sensor=\"arm\""):
        ddafs.Scenario(SHAPE, TRUTH, table=TABLE, faults="harsh")
    # The error is a ValueError too.
    with pytest.raises(ValueError):
        arm(faults={"spike_rate": -1})


def test_the_stop_profile_check_throws_spikes_away_and_can_be_turned_off():
    task = ddafs.TaskSpec.paper_rectangle(1000)
    on = arm(faults={"spike_rate": 0.5})
    assert on.arm is not None
    assert on.arm["profile_fraction"] == 0.5 and on.arm["profile_samples"] == 10
    checked = ddafs.run_episode(task, on, 3)
    f = checked.faults
    # Every spike that fired a stop in free space was judged transient; none was a
    # contact thrown away.
    assert f["spikes"] > 0 and f["free_space_stops"] > 0
    assert f["transient_stops"] == f["free_space_stops"] and f["rejected_contacts"] == 0
    off = ddafs.run_episode(task, arm(faults={"spike_rate": 0.5}, profile_fraction=0.0), 3)
    assert off.faults["transient_stops"] == 0 and off.faults["free_space_stops"] > 0
    # A clean arm never throws a contact away.
    clean = ddafs.run_episode(task, arm(), 2)
    assert clean.faults["transient_stops"] == clean.faults["rejected_contacts"] == 0


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"profile_fraction": 1.5}, "arm.profile_fraction"),
        ({"profile_fraction": -0.1}, "arm.profile_fraction"),
        ({"profile_fraction": float("nan")}, "arm.profile_fraction"),
        ({"profile_samples": 0}, "arm.profile_samples"),
    ],
)
def test_bad_stop_profile_settings_name_the_field(kw, match):
    with pytest.raises(DdafsError, match=match):
        arm(**kw)


def test_judge_stop_profile_tells_a_contact_from_a_spike():
    rising = np.column_stack([np.linspace(52.0, 70.0, 12), np.zeros(12), np.zeros(12)])
    assert ddafs.judge_stop_profile(rising, 50.0) == "sustained"
    spike = np.full((10, 3), 0.4)
    assert ddafs.judge_stop_profile(spike, 50.0) == "transient"
    assert ddafs.judge_stop_profile(np.zeros((0, 3)), 50.0) == "unjudged"
    # Only the first `samples` count, and the level is fraction * threshold.
    late = np.vstack([np.full((4, 3), 1.0), np.full((20, 3), 60.0)])
    assert ddafs.judge_stop_profile(late, 50.0, samples=4) == "transient"
    assert ddafs.judge_stop_profile(late, 50.0, samples=24) == "sustained"
    half = np.full((10, 3), 20.0 / np.sqrt(3.0))  # |F| = 20 N
    assert ddafs.judge_stop_profile(half, 50.0, fraction=0.4) == "sustained"
    assert ddafs.judge_stop_profile(half, 50.0, fraction=0.41) == "transient"
    for kw, match in [
        ({"fraction": 0.0}, "stop_profile.fraction"),
        ({"fraction": 2.0}, "stop_profile.fraction"),
        ({"samples": 0}, "stop_profile.samples"),
    ]:
        with pytest.raises(DdafsError, match=match):
            ddafs.judge_stop_profile(rising, 50.0, **kw)
    with pytest.raises(DdafsError, match="threshold"):
        ddafs.judge_stop_profile(rising, -1.0)
    bad = rising.copy()
    bad[2, 1] = np.nan
    with pytest.raises(DdafsError, match="forces"):
        ddafs.judge_stop_profile(bad, 50.0)
    with pytest.raises(DdafsError, match="forces"):
        ddafs.judge_stop_profile(np.zeros((4, 2)), 50.0)
