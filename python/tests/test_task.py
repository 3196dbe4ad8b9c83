"""TaskSpec (the paper's task, TOML files and text, errors naming the field) and the Localizer
driven from Python by a small numpy "robot" that computes the exact first contact itself."""

from __future__ import annotations

import math
import pathlib
import re
from typing import Optional, Tuple

import numpy as np
import pytest

import ddafs
from ddafs import DdafsError

ROOT = pathlib.Path(__file__).resolve().parents[2]
RECTANGLE_TOML = ROOT / "examples" / "tasks" / "rectangle.toml"
TABLE = (0.0, 0.0, 1.0, 1.0)
TRUTH = (0.62, 0.41, 0.7)
PARTICLES = 2000


# --------------------------------------------------------------------------- the robot


def _rect_vertices(length: float, width: float) -> np.ndarray:
    hl, hw = 0.5 * length, 0.5 * width
    return np.array([[-hl, -hw], [hl, -hw], [hl, hw], [-hl, hw]])


def _place(vertices: np.ndarray, pose) -> np.ndarray:
    x, y, yaw = pose
    c, s = math.cos(yaw), math.sin(yaw)
    return vertices @ np.array([[c, -s], [s, c]]).T + np.array([x, y])


def _distance_to_polygon(p: np.ndarray, v: np.ndarray) -> float:
    """Distance of a point from a counter-clockwise convex polygon (0 inside)."""
    inside = True
    best = math.inf
    for i in range(len(v)):
        a, b = v[i], v[(i + 1) % len(v)]
        e = b - a
        if e[0] * (p[1] - a[1]) - e[1] * (p[0] - a[0]) < 0.0:
            inside = False
        t = min(max(float((p - a) @ e) / float(e @ e), 0.0), 1.0)
        best = min(best, math.hypot(*(p - (a + t * e))))
    return 0.0 if inside else best


def first_contact(
    start, end, vertices: np.ndarray, r: float
) -> Optional[Tuple[float, np.ndarray, np.ndarray]]:
    """Exact first contact of a disc of radius r moving from start to end with a convex
    polygon (table frame, counter-clockwise): the disc's centre first meets the polygon
    dilated by r, whose boundary is the edges pushed out by r along their outward normals
    and the circles of radius r around the vertices.

    Returns (t in [0, 1], contact point, outward normal), or None without contact.
    """
    s = np.asarray(start, dtype=float)
    d = np.asarray(end, dtype=float) - s
    best: Optional[Tuple[float, np.ndarray, np.ndarray]] = None
    for i in range(len(vertices)):
        a, b = vertices[i], vertices[(i + 1) % len(vertices)]
        e = b - a
        length = math.hypot(*e)
        u = e / length
        n = np.array([u[1], -u[0]])  # outward for a counter-clockwise polygon
        dn = float(d @ n)
        if dn < 0.0:  # moving towards the face
            t = (r - float((s - a) @ n)) / dn
            along = float((s + t * d - a) @ u)
            if 0.0 <= t <= 1.0 and 0.0 <= along <= length and (best is None or t < best[0]):
                best = (t, s + t * d - r * n, n)
        w = s - a
        qa, qb, qc = float(d @ d), 2.0 * float(w @ d), float(w @ w) - r * r
        disc = qb * qb - 4.0 * qa * qc
        if qa > 0.0 and disc >= 0.0:
            t = (-qb - math.sqrt(disc)) / (2.0 * qa)
            if 0.0 <= t <= 1.0 and (best is None or t < best[0]):
                best = (t, a.copy(), (s + t * d - a) / r)
    return best


class Robot:
    """Executes guarded sweeps against a rectangle only it knows the pose of."""

    def __init__(self, length: float, width: float, pose) -> None:
        self.vertices = _place(_rect_vertices(length, width), pose)
        self.sweeps = 0

    def execute(self, action: "ddafs.GuardedSweep"):
        """(travelled, contact, blocked) for Localizer.observe."""
        sweep = action.sweep
        s, f, r = np.array(sweep.start), np.array(sweep.end), sweep.radius
        self.sweeps += 1
        if _distance_to_polygon(s, self.vertices) <= r:
            return ddafs.Sweep(s, s, r), None, True
        hit = first_contact(s, f, self.vertices, r)
        if hit is None:
            return sweep, None, False
        t, point, normal = hit
        return ddafs.Sweep(s, s + t * (f - s), r), ddafs.Contact(point, normal), False


def drive(localizer: "ddafs.Localizer", robot: Robot, limit: int = 500):
    """The controller's loop; returns the subtask indices seen while sweeping."""
    seen = []
    for _ in range(limit):
        action = localizer.next_action()
        if action is None:
            break
        seen.append(localizer.subtask())
        travelled, contact, blocked = robot.execute(action)
        localizer.observe(travelled, contact, blocked=blocked)
    return seen


def test_first_contact_helper_is_exact():
    v = _rect_vertices(0.2, 0.1) + np.array([0.5, 0.5])
    t, p, n = first_contact((0.9, 0.52), (0.3, 0.52), v, 0.01)
    assert 0.9 + t * (0.3 - 0.9) == pytest.approx(0.61)
    np.testing.assert_allclose(p, [0.6, 0.52])
    np.testing.assert_allclose(n, [1.0, 0.0])
    # past a corner: the disc touches the vertex (0.6, 0.55) from above-right
    t, p, n = first_contact((0.65, 0.6), (0.55, 0.6), v, 0.06)
    np.testing.assert_allclose(p, [0.6, 0.55])
    assert math.hypot(*n) == pytest.approx(1.0)
    assert first_contact((0.9, 0.9), (0.1, 0.9), v, 0.01) is None


# --------------------------------------------------------------------------- TaskSpec


LOOP_NAMES = {"TaskSpec", "GuardedSweep", "Localizer", "Scenario", "Episode", "SweepRecord", "run_episode"}


def test_package_exports_the_loop_names():
    assert LOOP_NAMES <= set(ddafs.__all__)
    for name in LOOP_NAMES:
        assert getattr(ddafs, name) is getattr(ddafs._ddafs, name), name
    # everything the native module exports is re-exported (but its private helpers for
    # pickling and campaigns), with the campaign API of python/ddafs/campaign.py and the
    # decoupling study's of python/ddafs/decoupling.py
    native = {n for n in ddafs._ddafs.__all__ if not n.startswith("_") or n == "__version__"}
    campaign = {"campaign", "CampaignCell", "CampaignResult", "CampaignError"}
    decoupling = {"decoupling", "decoupling_rows"}
    assert set(ddafs.__all__) == native | campaign | decoupling
    assert len(ddafs.__all__) == len(set(ddafs.__all__))
    assert issubclass(ddafs.DdafsError, ValueError)



def test_paper_rectangle_defaults():
    t = ddafs.TaskSpec.paper_rectangle()
    assert t.name == "paper-rectangle"
    assert t.particles == 16000
    assert t.subtasks == ["S1", "S2"]
    assert t.tip_radius == pytest.approx(0.0125)
    assert t.sigma_p == pytest.approx(0.005)
    assert t.sigma_n == pytest.approx(math.radians(6.0))
    assert "paper-rectangle" in repr(t) and "16000" in repr(t)


def test_paper_rectangle_particles_and_modes():
    ddafs_mode = ddafs.TaskSpec.paper_rectangle(PARTICLES)
    assert ddafs_mode.particles == PARTICLES
    paper = ddafs.TaskSpec.paper_rectangle(PARTICLES, mode="paper")
    assert paper.particles == PARTICLES
    assert ddafs_mode.to_toml() == ddafs.TaskSpec.paper_rectangle(PARTICLES, "open-loop", "ddafs").to_toml()
    assert paper.to_toml() != ddafs_mode.to_toml()
    # paper mode: the grid hand-off and pruning only (never resample)
    assert re.search(r'handoff\s*=\s*"grid"', paper.to_toml())
    assert re.search(r"ess_threshold\s*=\s*0(\.0)?\b", paper.to_toml())


@pytest.mark.parametrize("policy", ["info-gain", "closed-loop", ""])
def test_paper_rectangle_rejects_unknown_policy(policy):
    with pytest.raises(DdafsError, match=re.escape(f'"{policy}"')):
        ddafs.TaskSpec.paper_rectangle(PARTICLES, policy=policy)


def test_paper_rectangle_rejects_unknown_mode_and_zero_particles():
    with pytest.raises(DdafsError, match="bogus"):
        ddafs.TaskSpec.paper_rectangle(PARTICLES, mode="bogus")
    with pytest.raises(DdafsError, match=r"subtasks\[1\]\.estimator\.count"):
        ddafs.TaskSpec.paper_rectangle(0)


def test_from_toml_reads_the_example_file():
    assert RECTANGLE_TOML.is_file()
    want = ddafs.TaskSpec.paper_rectangle(16000).to_toml()
    from_str_path = ddafs.TaskSpec.from_toml(str(RECTANGLE_TOML))
    from_pathlib = ddafs.TaskSpec.from_toml(RECTANGLE_TOML)
    assert from_str_path.to_toml() == want
    assert from_pathlib.to_toml() == want
    assert from_str_path.subtasks == ["S1", "S2"]
    assert from_str_path.particles == 16000


def test_from_toml_parses_text_and_round_trips():
    text = RECTANGLE_TOML.read_text()
    t = ddafs.TaskSpec.from_toml(text)
    assert t.to_toml() == ddafs.TaskSpec.from_toml(str(RECTANGLE_TOML)).to_toml()
    again = ddafs.TaskSpec.from_toml(t.to_toml())
    assert again.to_toml() == t.to_toml()
    paper = ddafs.TaskSpec.paper_rectangle(PARTICLES, mode="paper")
    assert ddafs.TaskSpec.from_toml(paper.to_toml()).to_toml() == paper.to_toml()


def _edited(old: str, new: str) -> str:
    text = RECTANGLE_TOML.read_text()
    assert old in text, old
    return text.replace(old, new, 1)


@pytest.mark.parametrize(
    ("old", "new", "field"),
    [
        pytest.param("tip_radius = 0.0125", "tip_radius = -1", "tip_radius", id="negative-tip"),
        pytest.param("sigma_p = 0.005", "sigma_p = 0.0", "sigma_p", id="zero-sigma-p"),
        pytest.param('name = "paper-rectangle"', 'name = "x"\ncolour = "red"', "colour", id="unknown-top-field"),
        pytest.param("count = 16000", "count = 16000, flavour = 1", "flavour", id="unknown-estimator-field"),
        pytest.param("count = 16000", "count = 0", r"subtasks\[1\]\.estimator\.count", id="zero-count"),
        pytest.param("speed = 0.05", "speed = -0.05", r"subtasks\[0\]\.motion\.speed", id="negative-speed"),
        pytest.param('model = "polygon"', 'model = "sphere"', "sphere", id="unknown-model"),
        pytest.param("max_contacts = 4", "max_contacts = 0", r"subtasks\[1\]\.stop\.max_contacts", id="zero-contacts"),
        pytest.param("sigma_n_deg = 6.0", "", "sigma_n_deg", id="missing-field"),
    ],
)
def test_from_toml_errors_name_the_field(old, new, field):
    with pytest.raises(DdafsError, match=field):
        ddafs.TaskSpec.from_toml(_edited(old, new))


def test_from_toml_error_in_a_file_names_the_file_and_the_field(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(_edited("tip_radius = 0.0125", "tip_radius = -1"))
    with pytest.raises(DdafsError, match=r"bad\.toml.*tip_radius"):
        ddafs.TaskSpec.from_toml(str(bad))


def test_from_toml_rejects_garbage():
    with pytest.raises(DdafsError, match="invalid task: TOML parse error at line 1, column 6"):
        ddafs.TaskSpec.from_toml("this is = = not toml")
    with pytest.raises(DdafsError, match="no-such-task.toml"):
        ddafs.TaskSpec.from_toml("no-such-task.toml")
    with pytest.raises(DdafsError, match="no-such-task.toml"):
        ddafs.TaskSpec.from_toml(pathlib.Path("no-such-task.toml"))
    with pytest.raises(DdafsError, match="text_or_path must be TOML text or a path, got int"):
        ddafs.TaskSpec.from_toml(42)  # type: ignore[arg-type]


# --------------------------------------------------------------------------- GuardedSweep


def test_guarded_sweep():
    s = ddafs.Sweep((0.0, 0.0), (1.0, 0.0), 0.01)
    g = ddafs.GuardedSweep(s, 0.05)
    assert g.sweep.start == (0.0, 0.0) and g.sweep.end == (1.0, 0.0)
    assert g.speed == 0.05
    assert "speed=0.05" in repr(g)
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(DdafsError, match="speed"):
            ddafs.GuardedSweep(s, bad)


# --------------------------------------------------------------------------- Localizer


@pytest.fixture
def rect():
    return ddafs.Rectangle(0.25, 0.15)


@pytest.fixture
def task():
    return ddafs.TaskSpec.paper_rectangle(PARTICLES)


def test_localizer_starts_in_s1(task, rect):
    loc = ddafs.Localizer(task, rect, TABLE)
    assert loc.subtask() == 0
    assert not loc.is_done()
    assert loc.events == [(0, "start S1")]
    x, y, yaw = loc.estimate()
    assert (x, y) == pytest.approx((0.5, 0.5), abs=0.02)
    assert yaw is None
    cov = loc.covariance()
    assert cov.shape == (3, 3) and cov.dtype == np.float64
    np.testing.assert_array_equal(cov[2], 0.0)
    assert loc.grid() is not None and loc.particles() is None
    assert loc.region == TABLE
    assert loc.task.to_toml() == task.to_toml()
    assert loc.shape.short_side == pytest.approx(0.15)
    assert loc.total_sweeps == 0
    assert "Localizer" in repr(loc)


def test_next_action_is_stable_until_observed(task, rect):
    loc = ddafs.Localizer(task, rect, TABLE, seed=3)
    a, b = loc.next_action(), loc.next_action()
    assert a is not None and b is not None
    assert (a.sweep.start, a.sweep.end, a.speed) == (b.sweep.start, b.sweep.end, b.speed)
    assert a.sweep.radius == pytest.approx(task.tip_radius)
    assert a.speed == pytest.approx(0.05)  # S1's commanded speed in the paper's task
    loc.observe(a.sweep)
    c = loc.next_action()
    assert c is not None and c.sweep.start != a.sweep.start
    assert loc.total_sweeps == 1


def test_localizer_loop_with_a_numpy_robot(task, rect):
    robot = Robot(0.25, 0.15, TRUTH)
    loc = ddafs.Localizer(task, rect, TABLE, seed=11)
    seen = drive(loc, robot)
    assert loc.is_done()
    assert loc.subtask() == "finished"
    assert loc.next_action() is None
    assert 0 in seen and 1 in seen, seen  # S1, then S2
    assert seen == sorted(seen)
    assert any("S1 -> S2" in m for _, m in loc.events)
    assert all(isinstance(k, int) and isinstance(m, str) for k, m in loc.events)
    x, y, yaw = loc.estimate()
    assert yaw is not None
    # achieved (exact contacts, seed 11): 1.15 mm and 0.30 deg
    assert math.hypot(x - TRUTH[0], y - TRUTH[1]) < 0.003
    err_yaw = abs((yaw - TRUTH[2] + math.pi / 2) % math.pi - math.pi / 2)  # rectangle: period pi
    assert err_yaw < math.radians(0.8)
    cov = loc.covariance()
    np.testing.assert_allclose(cov, cov.T)
    assert np.all(np.linalg.eigvalsh(cov) >= -1e-15)
    assert cov[2, 2] > 0.0
    assert loc.grid() is None and loc.particles() is not None
    assert len(loc.particles()) == PARTICLES
    assert loc.total_sweeps <= robot.sweeps
    with pytest.raises(DdafsError, match="ended"):
        loc.observe(ddafs.Sweep((0.0, 0.0), (1.0, 0.0), task.tip_radius))


def test_localizer_is_reproducible_for_a_seed(task, rect):
    def run(seed):
        loc = ddafs.Localizer(task, rect, TABLE, seed=seed)
        drive(loc, Robot(0.25, 0.15, TRUTH))
        return loc.estimate()

    assert run(5) == run(5)
    assert run(np.random.default_rng(9)) == run(np.random.default_rng(9))


def test_localizer_reports_not_found_on_an_empty_table(task, rect):
    robot = Robot(0.25, 0.15, (5.0, 5.0, 0.0))  # far off the table: never touched
    loc = ddafs.Localizer(task, rect, TABLE)
    seen = drive(loc, robot)
    assert set(seen) == {0}
    assert loc.subtask() == "not-found"
    assert loc.is_done()
    assert loc.next_action() is None


def test_observe_rejects_bad_observations_and_leaves_the_state(task, rect):
    loc = ddafs.Localizer(task, rect, TABLE)
    a = loc.next_action()
    assert a is not None
    with pytest.raises(DdafsError, match="blocked"):
        loc.observe(a.sweep, ddafs.Contact(a.sweep.end, (0.0, 1.0)), blocked=True)
    wrong = ddafs.Sweep(a.sweep.start, a.sweep.end, 2 * task.tip_radius)
    with pytest.raises(DdafsError, match="radius"):
        loc.observe(wrong)
    assert loc.total_sweeps == 0
    assert loc.events == [(0, "start S1")]
    b = loc.next_action()
    assert b is not None and (b.sweep.start, b.sweep.end) == (a.sweep.start, a.sweep.end)
    loc.observe(a.sweep)
    assert loc.total_sweeps == 1


def test_localizer_rejects_bad_arguments(task, rect):
    with pytest.raises(DdafsError, match=r"invalid bounds \(1, 0, 0, 1\): x_max must exceed x_min"):
        ddafs.Localizer(task, rect, (1.0, 0.0, 0.0, 1.0))
    with pytest.raises(DdafsError, match="seed"):
        ddafs.Localizer(task, rect, TABLE, seed=-1)
    # the grid spacing (0.99 x short side) fits any shape; an explicit spacing may not
    coarse = ddafs.TaskSpec.from_toml(_edited("spacing = { short_side = 0.99 }", "spacing = 0.2"))
    with pytest.raises(DdafsError, match=r"subtasks\[0\]\.estimator\.spacing"):
        ddafs.Localizer(coarse, rect, TABLE)


def test_localizer_with_the_info_policy_reports_its_choices(rect):
    info = ddafs.TaskSpec.paper_rectangle(particles=PARTICLES, policy="info")
    loc = ddafs.Localizer(info, rect, TABLE, seed=11)
    assert loc.last_choice() is None
    seen = drive(loc, Robot(0.25, 0.15, TRUTH))
    assert 1 in seen
    # achieved (exact contacts, seed 11): 0.12 mm and 0.17 deg
    x, y, yaw = loc.estimate()
    assert yaw is not None
    assert math.hypot(x - TRUTH[0], y - TRUTH[1]) < 0.001
    assert abs((yaw - TRUTH[2] + math.pi / 2) % math.pi - math.pi / 2) < math.radians(0.5)
    terms = loc.last_choice()
    assert terms is not None
    assert set(terms) == {
        "information", "motion", "computation", "motion_raw", "computation_s", "p_blocked", "p_contact", "reward",
    }
    assert terms["information"] > 0.0
    assert 0.0 <= terms["motion"] <= 1.0 and 0.0 <= terms["computation"] <= 1.0
    # Eq. 1 with the default weights.
    expect = terms["information"] - 0.1 * terms["motion"] - 0.05 * terms["computation"]
    assert terms["reward"] == pytest.approx(expect)
    x, y, _ = loc.estimate()
    assert math.hypot(x - TRUTH[0], y - TRUTH[1]) < 0.01


def test_the_kld_count_round_trips_and_is_validated_by_name():
    # The paper's task adapts S2's count (at least 4000, 10 mm x 10 mm x 10 degree bins); the
    # fixed-count task and the paper's filter do not.
    toml = ddafs.TaskSpec.paper_rectangle(PARTICLES).to_toml()
    assert re.search(r"\[subtasks\.estimator\.resampling\.kld\]\s*epsilon = 0\.05\n", toml), toml
    assert re.search(r"\nmin_count = 4000\n", toml) and re.search(r"\nbin_angular_deg = 10\.0\n", toml), toml
    assert ddafs.TaskSpec.from_toml(toml).to_toml() == toml
    assert "kld" not in ddafs.TaskSpec.paper_rectangle(PARTICLES, mode="paper").to_toml()
    fixed_path = ROOT / "examples" / "tasks" / "rectangle-fixed.toml"
    assert "kld" not in ddafs.TaskSpec.from_toml(fixed_path).to_toml()
    text = fixed_path.read_text()
    bad = text.replace("move_until_accepted = 1.5 }", "move_until_accepted = 1.5, kld = { min_count = 0 } }")
    assert bad != text
    with pytest.raises(DdafsError, match=r"subtasks\[1\]\.estimator\.resampling\.kld\.min_count"):
        ddafs.TaskSpec.from_toml(bad)
    bad = text.replace("move_until_accepted = 1.5 }", "move_until_accepted = 1.5, kld = { epsilon = -1.0 } }")
    with pytest.raises(DdafsError, match=r"resampling\.kld\.epsilon"):
        ddafs.TaskSpec.from_toml(bad)


def test_builtin_tasks_are_the_shipped_files_by_name():
    names = ddafs.TaskSpec.builtin_names()
    assert {"paper-rectangle", "paper-rectangle-info", "paper-rectangle-fixed"} <= set(names)
    files = sorted((ROOT / "examples" / "tasks").glob("*.toml"))
    assert len(files) == len(names)
    for f in files:
        t = ddafs.TaskSpec.from_toml(f)
        assert t.name in names
        assert ddafs.TaskSpec.builtin(t.name).to_toml() == t.to_toml()
    assert ddafs.TaskSpec.builtin("paper-rectangle").to_toml() == ddafs.TaskSpec.paper_rectangle().to_toml()
    info = ddafs.TaskSpec.builtin("paper-rectangle-info").to_toml()
    assert 'kind = "info"' in info and 'kind = "info"' not in ddafs.TaskSpec.builtin("paper-rectangle").to_toml()
    with pytest.raises(DdafsError, match=r'no built-in task "plate"; built-in: .*paper-rectangle-info'):
        ddafs.TaskSpec.builtin("plate")
