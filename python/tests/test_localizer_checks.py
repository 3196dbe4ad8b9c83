"""The controller's API catches its user's mistakes: observe() checks against the planned
sweep, contact_from_wrench's direction of travel, the consistency diagnostic (never
"converged" while the evidence contradicts the estimate) and the collapse guard."""

from __future__ import annotations

import math

import numpy as np
import pytest

import ddafs
from ddafs import DdafsError

from test_task import TABLE, TRUTH, Robot, first_contact, _place, _rect_vertices

PARTICLES = 2000


@pytest.fixture
def task() -> ddafs.TaskSpec:
    return ddafs.TaskSpec.paper_rectangle(particles=PARTICLES)


@pytest.fixture
def rect() -> ddafs.Rectangle:
    return ddafs.Rectangle(0.25, 0.15)


def snapshot(loc: ddafs.Localizer):
    p = loc.particles()
    g = loc.grid()
    pending = loc.pending()
    return (
        loc.subtask(),
        loc.estimate(),
        loc.covariance().tolist(),
        loc.events,
        loc.event_records,
        loc.total_sweeps,
        None if pending is None else (pending.sweep.start, pending.sweep.end),
        None if p is None else (p.poses.tolist(), p.weights.tolist()),
        None if g is None else g.probabilities.tolist(),
        loc.consistency(),
        loc.fits(),
    )


def drive_to_s2_contact(loc, robot, contacts=1):
    """Runs the loop until S2 has taken `contacts` contacts of its own and has another one
    pending; returns (action, its true outcome)."""
    for _ in range(200):
        a = loc.next_action()
        assert a is not None
        travelled, contact, blocked = robot.execute(a)
        taken = sum(f["contact"] for f in loc.fits())
        if loc.subtask() == 1 and contact is not None and taken >= contacts:
            return a, (travelled, contact, blocked)
        loc.observe(travelled, contact, blocked=blocked)
    raise AssertionError("no S2 contact")


# ------------------------------------------------------------------------ observe() checks


def test_observe_without_a_pending_action_is_refused(task, rect):
    loc = ddafs.Localizer(task, rect, TABLE, seed=1)
    before = snapshot(loc)
    with pytest.raises(DdafsError, match="'pending'.*next_action"):
        loc.observe(ddafs.Sweep((0.0, 0.0), (0.0, 1.0), task.tip_radius))
    assert snapshot(loc) == before
    assert loc.pending() is None
    a = loc.next_action()
    assert loc.pending() is not None and loc.pending().sweep.start == a.sweep.start
    loc.observe(a.sweep)
    assert loc.pending() is None and loc.total_sweeps == 1


def test_each_mistake_names_its_check_and_changes_nothing(task, rect):
    robot = Robot(0.25, 0.15, TRUTH)
    loc = ddafs.Localizer(task, rect, TABLE, seed=3)
    a, (travelled, contact, _) = drive_to_s2_contact(loc, robot)
    before = snapshot(loc)
    s, e, r = np.array(travelled.start), np.array(travelled.end), travelled.radius
    p, n = np.array(contact.point), np.array(contact.normal)
    u = (e - s) / np.linalg.norm(e - s)
    shift = np.array([0.2, 0.0])
    c, sn = math.cos(0.3), math.sin(0.3)
    rot = np.array([[c, -sn], [sn, c]])
    e_rot = s + rot @ (e - s)
    mistakes = {
        # The travelled sweep 0.2 m off the planned start (a frame mistake).
        "start": (ddafs.Sweep(s + shift, e + shift, r), ddafs.Contact(p + shift, n), False),
        # 17° off the planned direction.
        "direction": (ddafs.Sweep(s, e_rot, r), ddafs.Contact(e_rot - r * (rot @ u), -(rot @ u)), False),
        # A contact half a metre from the stop (a tip centre in the wrong frame).
        "reach": (travelled, ddafs.Contact(p + np.array([0.0, 0.5]), n), False),
        # A normal along the motion (the force-sign error).
        "normal": (travelled, ddafs.Contact(p, u), False),
        # A contact on a sweep that ran to its planned end.
        "end": (a.sweep, contact, False),
        # A blocked sweep that moved.
        "blocked": (travelled, None, True),
    }
    for check, (t, cc, b) in mistakes.items():
        with pytest.raises(DdafsError, match=f"'{check}'") as info:
            loc.observe(t, cc, blocked=b)
        assert "unchanged" in str(info.value)
        assert snapshot(loc) == before, check
    # The same observation, corrected, goes through.
    loc.observe(travelled, contact)
    assert snapshot(loc) != before
    assert len(loc.fits()) == 2


def test_the_checks_come_from_the_task(task, rect):
    assert task.checks["enabled"] is True
    assert task.checks["start_tolerance"] == pytest.approx(0.01)
    assert task.checks["normal_tolerance_deg"] == pytest.approx(30.0)
    loose = task.with_checks(start_tolerance=0.5)
    assert loose.checks["start_tolerance"] == 0.5
    assert task.checks["start_tolerance"] == pytest.approx(0.01)  # a copy
    assert "start_tolerance = 0.5" in loose.to_toml()
    assert ddafs.TaskSpec.from_toml(loose.to_toml()).checks == loose.checks
    a_sweep = ddafs.Localizer(task, rect, TABLE).next_action().sweep
    off = np.array([0.2, 0.0])
    moved = ddafs.Sweep(np.array(a_sweep.start) + off, np.array(a_sweep.end) + off, a_sweep.radius)
    strict = ddafs.Localizer(task, rect, TABLE)
    strict.next_action()
    with pytest.raises(DdafsError, match="'start'"):
        strict.observe(moved)
    lenient = ddafs.Localizer(loose, rect, TABLE)
    lenient.next_action()
    lenient.observe(moved)
    # With the checks off, an observe() with nothing pending is taken as it comes.
    unchecked = ddafs.Localizer(task.with_checks(enabled=False), rect, TABLE)
    unchecked.observe(a_sweep)
    assert unchecked.total_sweeps == 1
    with pytest.raises(DdafsError, match="checks.reach_tolerance"):
        task.with_checks(reach_tolerance=-1.0)
    with pytest.raises(DdafsError, match="bogus"):
        task.with_checks(bogus=1.0)
    with pytest.raises(DdafsError, match="checks.start_tolerance"):
        ddafs.TaskSpec.from_toml(task.to_toml().replace("start_tolerance = 0.01", "start_tolerance = -0.01"))


# ------------------------------------------------------------------ contact_from_wrench travel

DOWN = np.diag([1.0, -1.0, -1.0])  # the tool points down: sensor z along table -z


def test_travel_flags_a_force_with_the_wrong_sign():
    r = 0.0125
    sensor_pos = np.array([0.4, 0.3, 0.25])
    centre_s = np.array([0.0, 0.0, 0.2])
    centre_w = sensor_pos + DOWN @ centre_s
    n = np.array([1.0, 0.0, 0.0])  # the object's face normal; the tip moves along -x
    p = centre_w - r * n
    f_s = DOWN.T @ (50.0 * n)
    t_s = np.cross(DOWN.T @ (p - sensor_pos), f_s)
    good = ddafs.contact_from_wrench(f_s, t_s, centre_s, r, sensor_pos, DOWN, travel=(-1.0, 0.0))
    assert good.opposes_travel is True and good.along_travel == pytest.approx(-1.0)
    assert good.plausible() and good.plausible(1e-9)
    # The sign error: a torque-consistent reading whose old check passes.
    bad = ddafs.contact_from_wrench(-f_s, -t_s, centre_s, r, sensor_pos, DOWN)
    assert bad.opposes_travel is None and bad.plausible(1e-9)
    assert np.allclose(bad.point, centre_w + r * n)  # on the far side of the tip
    bad = ddafs.contact_from_wrench(-f_s, -t_s, centre_s, r, sensor_pos, DOWN, travel=(-0.02, 0.0, 0.0))
    assert bad.opposes_travel is False and bad.along_travel == pytest.approx(1.0)
    assert not bad.plausible() and not bad.plausible(1.0)
    # The recommended allowance.
    assert ddafs.DEFAULT_LINE_DISTANCE_RATIO == pytest.approx(math.sin(math.atan(1.0)))
    assert ddafs.MAX_NORMAL_ALONG_TRAVEL == pytest.approx(0.5)
    assert good.tip_radius == r
    # The force line 11 mm from the centre passes the default; 13 mm does not.
    for d, ok in ((0.011, True), (0.013, False)):
        f = np.array([50.0, 0.0, 0.0])
        c = ddafs.contact_from_wrench(f, np.cross(centre_s + [0.0, 0.0, d], f), centre_s, r)
        assert c.line_distance == pytest.approx(d)
        assert c.plausible() is ok
    with pytest.raises(DdafsError, match="travel"):
        ddafs.contact_from_wrench(f_s, t_s, centre_s, r, travel=(0.0, 0.0))
    with pytest.raises(DdafsError, match="travel"):
        ddafs.contact_from_wrench(f_s, t_s, centre_s, r, travel=(1.0, 0.0, 0.0, 0.0))
    with pytest.raises(DdafsError, match="max_line_distance"):
        good.plausible(float("nan"))


def test_a_tip_centre_in_the_wrong_frame_is_caught_by_observe(task, rect):
    """The wrench is right, but the tip centre is given in the table frame: the point lands
    half a metre off and observe() refuses it."""
    robot = Robot(0.25, 0.15, TRUTH)
    loc = ddafs.Localizer(task, rect, TABLE, seed=3)
    a, (travelled, contact, _) = drive_to_s2_contact(loc, robot)
    stop = np.array(travelled.end)
    n = np.array([*contact.normal, 0.0])
    sensor_pos = np.array([stop[0], stop[1], 0.25])
    centre_s = np.array([0.0, 0.0, 0.2])
    p = np.array([*contact.point, sensor_pos[2] - 0.2])
    f_s = DOWN.T @ (50.0 * n)
    t_s = np.cross(DOWN.T @ (p - sensor_pos), f_s)
    right = ddafs.contact_from_wrench(f_s, t_s, centre_s, 0.0125, sensor_pos, DOWN, travel=np.array(a.sweep.end) - np.array(a.sweep.start))
    wrong_centre = sensor_pos + DOWN @ centre_s  # the centre in the table frame
    wrong = ddafs.contact_from_wrench(f_s, t_s, wrong_centre, 0.0125, sensor_pos, DOWN)
    assert math.dist(wrong.point[:2], right.point[:2]) > 0.4
    before = snapshot(loc)
    with pytest.raises(DdafsError, match="'reach'"):
        loc.observe(travelled, wrong.contact)
    assert snapshot(loc) == before
    loc.observe(travelled, right.contact)


# ------------------------------------------------------------------ consistency and collapse


class TiltedRobot(Robot):
    """Reports every normal rotated by ``tilt`` (an uncompensated friction bias)."""

    def __init__(self, tilt: float) -> None:
        super().__init__(0.25, 0.15, TRUTH)
        self.tilt = tilt

    def execute(self, action):
        travelled, contact, blocked = super().execute(action)
        if contact is not None:
            c, s = math.cos(self.tilt), math.sin(self.tilt)
            nx, ny = contact.normal
            contact = ddafs.Contact(contact.point, (c * nx - s * ny, s * nx + c * ny))
        return travelled, contact, blocked


def run(loc, robot, limit=300):
    for _ in range(limit):
        a = loc.next_action()
        if a is None:
            return loc
        travelled, contact, blocked = robot.execute(a)
        loc.observe(travelled, contact, blocked=blocked)
    raise AssertionError("the loop does not end")


def test_a_clean_run_is_consistent_and_converged(task, rect):
    loc = run(ddafs.Localizer(task, rect, TABLE, seed=11), Robot(0.25, 0.15, TRUTH))
    c = loc.consistency()
    assert c["consistent"] and c["chi2_consistent"]
    assert c["contacts"] >= 3 and c["dof"] == 3 * c["contacts"]
    assert 0.0 <= c["chi2"] <= c["threshold"] and c["p_value"] > 1e-3
    assert c["collapses"] == 0 and c["recent_surprising"] == 0
    # The peak search found the evidence's peak within the reported covariance, near the
    # truth, and no better than the estimate by much.
    peak = c["peak"]
    assert not peak["missed"] and peak["sigmas"] <= 3.0
    assert peak["best_log_likelihood"] >= peak["log_likelihood"]
    assert math.hypot(peak["best"][0] - TRUTH[0], peak["best"][1] - TRUTH[1]) < 0.006
    off = run(ddafs.Localizer(task.with_consistency(peak_sigmas=0.0), rect, TABLE, seed=11), Robot(0.25, 0.15, TRUTH))
    assert off.consistency()["peak"] is None and off.estimate() == loc.estimate()
    for bad in ({"peak_sigmas": -1.0}, {"peak_gain": float("nan")}):
        with pytest.raises(DdafsError, match="consistency." + next(iter(bad))):
            task.with_consistency(**bad)
    fits = loc.fits()
    assert fits and all(f["surprise"] > -1e-9 and not f["surprising"] for f in fits)
    assert fits[-1]["surprise"] == pytest.approx(c["last_surprise"])
    assert loc.finish_reason() == "converged"
    counts = loc.event_counts()
    assert counts["start"] == 1 and counts["switch"] == 1 and counts["converged"] == 1
    assert "inconsistent" not in counts and "collapse" not in counts
    kinds = [k for _, k, _ in loc.event_records]
    assert kinds[0] == "start" and [m for _, _, m in loc.event_records] == [m for _, m in loc.events]


def test_contradicting_evidence_is_never_reported_converged(task, rect):
    tilt = math.radians(35.0)
    loc = run(ddafs.Localizer(task, rect, TABLE, seed=4), TiltedRobot(tilt))
    c = loc.consistency()
    assert not c["consistent"]
    assert loc.finish_reason() == "inconsistent"
    assert loc.event_counts().get("inconsistent", 0) >= 1
    assert "converged" not in loc.event_counts()
    assert any(f["surprising"] for f in loc.fits())
    # The paper's stop rule (no gate) reports the same evidence as converged.
    ungated = run(ddafs.Localizer(task.with_consistency(gate=False), rect, TABLE, seed=4), TiltedRobot(tilt))
    assert not ungated.consistency()["consistent"]
    assert ungated.finish_reason() != "inconsistent"


def test_the_collapse_guard_reseeds_on_a_spurious_stop(task, rect):
    robot = Robot(0.25, 0.15, TRUTH)
    loc = ddafs.Localizer(task, rect, TABLE, seed=5)
    a, _ = drive_to_s2_contact(loc, robot, contacts=2)
    # A spurious stop in free space 5 % into the sweep, contact just ahead of the tip.
    s, e = np.array(a.sweep.start), np.array(a.sweep.end)
    u = (e - s) / np.linalg.norm(e - s)
    stop = s + 0.05 * (e - s)
    loc.observe(ddafs.Sweep(s, stop, a.sweep.radius), ddafs.Contact(stop + 0.0125 * u, -u))
    assert loc.event_counts().get("collapse") == 1
    assert loc.consistency()["collapses"] == 1
    assert loc.fits()[-1]["surprising"]
    msg = [m for _, k, m in loc.event_records if k == "collapse"][0]
    assert "re-seeded" in msg
    run(loc, robot)
    x, y, _ = loc.estimate()
    assert math.hypot(x - TRUTH[0], y - TRUTH[1]) < 0.005
    # The paper's behaviour: no guard; the same contact is taken as it is.
    err = task.with_consistency(collapse="error")
    assert err.consistency["collapse"] == "error"
    loc = ddafs.Localizer(err, rect, TABLE, seed=5)
    a, _ = drive_to_s2_contact(loc, robot, contacts=2)
    s, e = np.array(a.sweep.start), np.array(a.sweep.end)
    u = (e - s) / np.linalg.norm(e - s)
    stop = s + 0.05 * (e - s)
    loc.observe(ddafs.Sweep(s, stop, a.sweep.radius), ddafs.Contact(stop + 0.0125 * u, -u))
    assert "collapse" not in loc.event_counts()
    assert loc.fits()[-1]["surprising"]
    with pytest.raises(DdafsError, match="consistency.collapse"):
        task.with_consistency(collapse="ignore")
    with pytest.raises(DdafsError, match="consistency.level"):
        task.with_consistency(level=1.0)


def test_paper_mode_keeps_the_papers_stop_rule(rect):
    paper = ddafs.TaskSpec.paper_rectangle(particles=PARTICLES, mode="paper")
    assert paper.consistency["gate"] is False and paper.consistency["collapse"] == "error"
    ddafs_task = ddafs.TaskSpec.paper_rectangle(particles=PARTICLES)
    assert ddafs_task.consistency["gate"] is True and ddafs_task.consistency["collapse"] == "reseed"


def test_episodes_report_the_finish_reason_and_the_verdict(task):
    scenario = ddafs.Scenario(ddafs.Rectangle(0.25, 0.15), TRUTH, TABLE)
    ep = ddafs.run_episode(task, scenario, seed=2)
    assert ep.finish_reason in {"converged", "contact-budget", "sweep-budget", "inconsistent"}
    assert isinstance(ep.consistent, bool) and ep.collapses == 0
    assert [m for _, _, m in ep.event_records] == [m for _, m in ep.events]
    assert ep.event_records[0][1] == "start"


def _mahalanobis(ep, period):
    est, truth = np.array(ep.estimate), np.array(ep.truth)
    d = est - truth
    d[2] = (d[2] + 0.5 * period) % period - 0.5 * period
    return float(np.sqrt(d @ np.linalg.solve(np.asarray(ep.covariance), d)))


def test_episodes_say_whether_they_are_confidently_wrong():
    # The paper's filter (no inflation, no gate) at few particles is overconfident: some
    # episodes end "converged" with the truth far outside the reported 3σ ellipsoid, and,
    # without the peak search, with the diagnostic silent.
    paper = ddafs.TaskSpec.paper_rectangle(particles=300, mode="paper").with_consistency(peak_sigmas=0.0)
    rect = ddafs.Rectangle(0.25, 0.15)
    eps = [
        ddafs.run_episode(paper, ddafs.Scenario(rect, (0.3 + 0.04 * k, 0.55, 0.4 * k), TABLE), seed=k)
        for k in range(10)
    ]
    for ep in eps:
        if np.linalg.cond(np.asarray(ep.covariance)) < 1e8:
            assert ep.truth_sigmas == pytest.approx(_mahalanobis(ep, math.pi), rel=1e-6)
        else:  # a collapsed cloud: the distance is huge either way
            assert ep.truth_sigmas > 1e3 and _mahalanobis(ep, math.pi) > 1e3
        assert ep.converged == (ep.finish_reason == "converged")
        assert ep.converged_wrong == (ep.converged and ep.consistent and ep.truth_sigmas > 3.0)
    assert any(ep.converged_wrong for ep in eps)
    # The campaign summary counts and lists the same episodes.
    cell = ddafs.CampaignCell(paper, ddafs.Scenario(rect, (0.5, 0.5, 0.0), TABLE), episodes=8, seed=5)
    r = ddafs.campaign(cells=[cell], progress=False)
    (c,) = r.cells
    e = r.episodes
    again = [
        ddafs.run_episode(paper, ddafs.Scenario(rect, (e["truth_x"][k], e["truth_y"][k], e["truth_yaw"][k]), TABLE), seed=int(e["seed"][k]))
        for k in range(8)
    ]
    wrong = [int(e["seed"][k]) for k, ep in enumerate(again) if ep.converged_wrong]
    assert c["converged_wrong"] == len(wrong)
    assert [b["seed"] for b in c["converged_wrong_episodes"]] == wrong
    assert all(b["truth_sigmas"] > 3.0 for b in c["converged_wrong_episodes"])
