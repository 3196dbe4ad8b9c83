"""Measurement-model kernels against the numpy reference formulas in conftest.py."""

from __future__ import annotations

import math

import numpy as np
import pytest

import ddafs

# --------------------------------------------------------------------------- helpers


def _poses_near(rng, sweep_pts, n, spread, yaw_range=2 * math.pi):
    """Random poses scattered around the sweep (so that most overlap it partly)."""
    (sx, sy), (fx, fy) = sweep_pts
    t = rng.uniform(0.0, 1.0, n)
    x = sx + t * (fx - sx) + rng.normal(0.0, spread, n)
    y = sy + t * (fy - sy) + rng.normal(0.0, spread, n)
    yaw = rng.uniform(0.0, yaw_range, n)
    return np.column_stack([x, y, yaw])


def _centers_across(sweep_start, sweep_end, offsets):
    """Points on the perpendicular bisector of the sweep at the given signed distances."""
    s = np.asarray(sweep_start, dtype=float)
    f = np.asarray(sweep_end, dtype=float)
    u = (f - s) / np.linalg.norm(f - s)
    n = np.array([-u[1], u[0]])
    mid = 0.5 * (s + f)
    return mid + np.asarray(offsets, dtype=float)[:, None] * n


SWEEPS = [
    ((0.0, 0.0), (0.6, 0.2), 0.005),
    ((0.3, -0.1), (0.1, 0.4), 0.02),
    ((0.2, 0.2), (0.2, 0.2), 0.04),  # a disc
    ((-0.1, 0.05), (0.05, 0.05), 0.12),  # short and fat
]


# --------------------------------------------------------------------------- penetration depth


@pytest.mark.parametrize(("start", "end", "radius"), SWEEPS)
def test_penetration_depth_matches_reference(ref, rng, start, end, radius):
    rho = 0.1458
    sweep = ddafs.Sweep(start, end, radius)
    centers = np.column_stack([rng.uniform(-0.4, 0.9, 500), rng.uniform(-0.4, 0.7, 500)])
    got = ddafs.penetration_depth(rho, sweep, centers)
    want = ref.penetration_depth(rho, start, end, radius, centers)
    assert isinstance(got, np.ndarray)
    assert got.shape == (500,)
    assert got.dtype == np.float64
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-15)
    # the interesting range is actually exercised
    assert np.count_nonzero((want > 0) & (want < rho)) > 20


def test_penetration_depth_bounds(ref):
    rho, r = 0.1, 0.01
    sweep = ddafs.Sweep((0.0, 0.0), (1.0, 0.0), r)
    offsets = np.array([0.0, 0.005, r, r + 0.05, rho + r - 1e-9, rho + r, 0.5, -0.03])
    centers = np.column_stack([np.full(len(offsets), 0.5), offsets])
    d = ddafs.penetration_depth(rho, sweep, centers)
    assert d[0] == rho and d[1] == rho and d[2] == pytest.approx(rho, abs=1e-15)
    assert d[3] == pytest.approx(rho - 0.05, abs=1e-15)
    assert 0.0 < d[4] < 1e-8
    assert d[5] == pytest.approx(0.0, abs=1e-15)
    assert d[6] == 0.0
    assert d[7] == pytest.approx(rho + r - 0.03, abs=1e-15)
    # beyond the end points the distance is to the end point, not to the line
    beyond = np.array([[1.0 + 0.05, 0.0], [-0.05, 0.02]])
    db = ddafs.penetration_depth(rho, sweep, beyond)
    np.testing.assert_allclose(db, [rho + r - 0.05, rho + r - math.hypot(0.05, 0.02)], atol=1e-15)


def test_penetration_depth_accepts_strided_and_fortran_arrays(rng):
    sweep = ddafs.Sweep((0.0, 0.0), (0.5, 0.1), 0.01)
    big = rng.uniform(-0.2, 0.7, (300, 5))
    strided = big[::3, 1:3]
    fortran = np.asfortranarray(strided)
    contiguous = np.ascontiguousarray(strided)
    want = ddafs.penetration_depth(0.15, sweep, contiguous)
    np.testing.assert_array_equal(ddafs.penetration_depth(0.15, sweep, strided), want)
    np.testing.assert_array_equal(ddafs.penetration_depth(0.15, sweep, fortran), want)


# --------------------------------------------------------------------------- depth alpha


@pytest.mark.parametrize("shape_name", ["rect", "pentagon"])
def test_depth_alpha_linear_is_depth_over_rho(ref, rng, request, shape_name):
    shape = request.getfixturevalue(shape_name)
    start, end, radius = (0.0, 0.0), (0.4, 0.3), 0.01
    sweep = ddafs.Sweep(start, end, radius)
    centers = rng.uniform(-0.3, 0.7, (400, 2))
    rho = shape.bounding_radius
    want = ref.penetration_depth(rho, start, end, radius, centers) / rho
    got = ddafs.depth_alpha(shape, sweep, centers, model="linear")
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-15)
    # linear is the default (Eq. 9)
    np.testing.assert_array_equal(ddafs.depth_alpha(shape, sweep, centers), got)
    assert np.count_nonzero((got > 0) & (got < 1)) > 20


@pytest.mark.parametrize("shape_name", ["rect", "pentagon", "triangle"])
def test_depth_alpha_lut_matches_yaw_marginalised_contact_probability(ref, request, shape_name):
    shape = request.getfixturevalue(shape_name)
    rho = shape.bounding_radius
    start, end, radius = (0.0, 0.0), (0.5, 0.0), 0.01
    sweep = ddafs.Sweep(start, end, radius)
    frac = np.linspace(0.1, 1.0, 37)  # d / rho; the table's sqrt-shaped start near 0 is left out
    depth = frac * rho
    offsets = rho + radius - depth
    centers = _centers_across(start, end, offsets)
    got = ddafs.depth_alpha(shape, sweep, centers, model="lut")
    want = ref.lut_alpha(np.asarray(shape.vertices), rho, depth)
    # A rectangle's table is smooth away from d = 0. A generic polygon has sqrt-shaped onsets
    # where rho - d passes the distance of each other vertex; a linearly interpolated table
    # of ~256 entries is off by up to ~0.008 there, so allow 2e-2 for those.
    tol = 1e-2 if shape_name == "rect" else 2e-2
    np.testing.assert_allclose(got, want, rtol=0.0, atol=tol)
    # the table differs from the linear model somewhere (it is not d / rho)
    assert np.max(np.abs(want - frac)) > 0.05
    assert np.max(np.abs(got - frac)) > 0.04


@pytest.mark.parametrize("model", ["linear", "lut"])
def test_depth_alpha_endpoints_and_monotonicity(rect, model):
    rho = rect.bounding_radius
    start, end, radius = (0.0, 0.0), (0.5, 0.0), 0.01
    sweep = ddafs.Sweep(start, end, radius)
    offsets = np.linspace(0.0, rho + radius + 0.05, 600)
    centers = _centers_across(start, end, offsets)
    a = ddafs.depth_alpha(rect, sweep, centers, model=model)
    assert np.all((a >= 0.0) & (a <= 1.0))
    # d = rho (centre within r of the path) -> alpha = 1; d = 0 -> alpha = 0
    inner = a[offsets <= radius]
    outer = a[offsets >= rho + radius]
    assert len(inner) > 0 and len(outer) > 0
    np.testing.assert_allclose(inner, 1.0, rtol=0.0, atol=1e-12)
    np.testing.assert_allclose(outer, 0.0, rtol=0.0, atol=1e-12)
    # deeper penetration, more likely contact
    assert np.all(np.diff(a) <= 1e-12)
    assert a[len(a) // 2] < 1.0


# --------------------------------------------------------------------------- intersected area

AREA_CASES = [
    ("rect", ((0.0, 0.0), (0.5, 0.15), 0.01)),
    ("rect", ((0.1, 0.1), (0.1, 0.1), 0.06)),  # disc
    ("rect", ((-0.1, 0.0), (0.2, -0.1), 0.09)),
    ("triangle", ((0.0, 0.0), (0.3, 0.0), 0.02)),
    ("triangle", ((0.05, 0.05), (0.05, 0.05), 0.05)),
    ("pentagon", ((0.0, 0.2), (0.2, -0.1), 0.015)),
    ("pentagon", ((0.0, 0.0), (0.05, 0.0), 0.2)),  # capsule larger than the object
]


@pytest.mark.parametrize(("shape_name", "sweep_args"), AREA_CASES)
def test_intersected_area_matches_exact_reference(ref, rng, request, shape_name, sweep_args):
    shape = request.getfixturevalue(shape_name)
    start, end, radius = sweep_args
    sweep = ddafs.Sweep(start, end, radius)
    poses = _poses_near(rng, (start, end), 40, max(0.06, radius))
    got = ddafs.intersected_area(shape, sweep, poses)
    assert got.shape == (40,) and got.dtype == np.float64
    verts = np.asarray(shape.vertices)
    want = np.array([ref.capsule_polygon_area(ref.place(verts, q), start, end, radius) for q in poses])
    np.testing.assert_allclose(got, want, rtol=0.0, atol=1e-12)
    # partial overlaps (the hard case) are among the samples
    partial = (want > 1e-6) & (want < min(shape.area, ref.capsule_area(sweep.length, radius)) - 1e-6)
    assert np.count_nonzero(partial) >= 5


@pytest.mark.parametrize(
    ("pose", "sweep_args"),
    [
        ((0.1, 0.05, 0.37), ((-0.2, 0.0), (0.3, 0.1), 0.03)),
        ((0.1, 0.05, 0.37), ((0.1, 0.05), (0.1, 0.05), 0.08)),
        ((0.1, 0.05, 2.9), ((0.0, -0.2), (0.15, 0.2), 0.01)),
    ],
)
def test_intersected_area_matches_grid_estimate(ref, rect, pose, sweep_args):
    """A brute-force second opinion: count cells of side h = 0.2 mm whose sample point lies
    in both the placed rectangle and the capsule.  Stated tolerance: 2e-5 m^2 (0.05 % of the
    rectangle's area; on these cases the grid error itself is below 1e-5 m^2)."""
    start, end, radius = sweep_args
    sweep = ddafs.Sweep(start, end, radius)
    got = ddafs.intersected_area(rect, sweep, np.array([pose]))[0]
    placed = ref.place(np.asarray(rect.vertices), pose)
    estimate = ref.grid_capsule_polygon_area(placed, start, end, radius, h=2e-4)
    assert got == pytest.approx(estimate, abs=2e-5)
    assert got > 1e-3  # a real overlap, not a trivially small one


@pytest.mark.parametrize(("shape_name", "sweep_args"), AREA_CASES)
def test_intersected_area_bounds(ref, rng, request, shape_name, sweep_args):
    shape = request.getfixturevalue(shape_name)
    start, end, radius = sweep_args
    sweep = ddafs.Sweep(start, end, radius)
    poses = _poses_near(rng, (start, end), 2000, 0.1)
    a = ddafs.intersected_area(shape, sweep, poses)
    cap = ref.capsule_area(sweep.length, radius)
    assert np.all(a >= 0.0)
    assert np.all(a <= min(shape.area, cap) + 1e-12)
    assert np.count_nonzero(a > 0.0) > 100


def test_intersected_area_far_away_is_zero(rect, triangle):
    sweep = ddafs.Sweep((0.0, 0.0), (0.5, 0.0), 0.01)
    poses = np.array([[0.25, 1.0, 0.3], [5.0, 5.0, 1.0], [-0.3, 0.0, 0.0], [0.25, -0.2, 1.5]])
    np.testing.assert_array_equal(ddafs.intersected_area(rect, sweep, poses), np.zeros(4))
    np.testing.assert_array_equal(ddafs.intersected_area(triangle, sweep, poses), np.zeros(4))


@pytest.mark.parametrize("shape_name", ["rect", "triangle", "pentagon"])
def test_intersected_area_of_a_covered_object_is_its_area(request, shape_name):
    shape = request.getfixturevalue(shape_name)
    radius = shape.bounding_radius + 0.01
    sweep = ddafs.Sweep((-0.5, 0.1), (0.5, 0.1), radius)
    poses = np.array([[-0.5, 0.1, 0.0], [0.0, 0.1, 1.0], [0.3, 0.105, 2.0], [0.5, 0.1, 4.0]])
    a = ddafs.intersected_area(shape, sweep, poses)
    np.testing.assert_allclose(a, np.full(4, shape.area), rtol=0.0, atol=1e-12)


@pytest.mark.parametrize("shape_name", ["rect", "triangle"])
def test_intersected_area_is_invariant_under_rigid_motion(ref, rng, request, shape_name):
    shape = request.getfixturevalue(shape_name)
    start, end, radius = np.array([0.0, 0.0]), np.array([0.4, 0.1]), 0.02
    poses = _poses_near(rng, (start, end), 200, 0.07)
    base = ddafs.intersected_area(shape, ddafs.Sweep(tuple(start), tuple(end), radius), poses)
    for theta, t in [(0.7, (0.3, -1.2)), (-2.5, (10.0, 4.0)), (math.pi, (0.0, 0.0))]:
        rot = ref.rotation(theta)
        s2 = rot @ start + t
        f2 = rot @ end + t
        moved = np.column_stack([poses[:, :2] @ rot.T + np.asarray(t), (poses[:, 2] + theta) % (2 * math.pi)])
        got = ddafs.intersected_area(shape, ddafs.Sweep(tuple(s2), tuple(f2), radius), moved)
        np.testing.assert_allclose(got, base, rtol=1e-9, atol=1e-13)
    assert np.count_nonzero(base > 0) > 50


def test_intersected_area_yaw_is_counter_clockwise():
    """A 40 cm x 3 cm bar: at yaw 0 it lies along x, at yaw pi/2 along y."""
    bar = ddafs.Rectangle(0.4, 0.03)
    on_x = ddafs.Sweep((0.15, 0.0), (0.15, 0.0), 0.01)
    on_y = ddafs.Sweep((0.0, 0.15), (0.0, 0.15), 0.01)
    poses = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, math.pi / 2]])
    ax = ddafs.intersected_area(bar, on_x, poses)
    ay = ddafs.intersected_area(bar, on_y, poses)
    assert ax[0] == pytest.approx(math.pi * 0.01**2, rel=1e-12)
    assert abs(ax[1]) <= 1e-15
    assert abs(ay[0]) <= 1e-15
    assert ay[1] == pytest.approx(math.pi * 0.01**2, rel=1e-12)
    # an asymmetric object tells +yaw from -yaw
    tri = ddafs.ConvexPolygon([(0.0, -0.01), (0.3, 0.0), (0.0, 0.01)])
    probe = ddafs.Sweep((0.0, 0.2), (0.0, 0.2), 0.01)
    a = ddafs.intersected_area(tri, probe, np.array([[0.0, 0.0, math.pi / 2], [0.0, 0.0, -math.pi / 2]]))
    assert a[0] > 1e-5
    assert abs(a[1]) <= 1e-15


def test_intersected_area_rectangle_is_pi_periodic_in_yaw(rng, rect):
    sweep = ddafs.Sweep((0.0, 0.0), (0.3, 0.2), 0.015)
    poses = _poses_near(rng, ((0.0, 0.0), (0.3, 0.2)), 300, 0.08, yaw_range=math.pi)
    flipped = poses.copy()
    flipped[:, 2] += math.pi
    np.testing.assert_allclose(
        ddafs.intersected_area(rect, sweep, flipped), ddafs.intersected_area(rect, sweep, poses), rtol=1e-9, atol=1e-13
    )


def test_intersected_area_accepts_strided_poses(rng, rect):
    sweep = ddafs.Sweep((0.0, 0.0), (0.3, 0.2), 0.015)
    big = np.column_stack([rng.normal(0.15, 0.1, 400), rng.normal(0.1, 0.1, 400), rng.uniform(0, 6, 400)] * 2)
    strided = big[::2, 3:6]
    want = ddafs.intersected_area(rect, sweep, np.ascontiguousarray(strided))
    np.testing.assert_array_equal(ddafs.intersected_area(rect, sweep, strided), want)
    np.testing.assert_array_equal(ddafs.intersected_area(rect, sweep, np.asfortranarray(strided)), want)


# --------------------------------------------------------------------------- A_max (Eq. 13)


def _brute_force_max(shape, start, end, radius):
    """max over poses of ddafs.intersected_area: a coarse grid over every pose that can touch
    the capsule, then three rounds of local refinement around the best pose."""
    s = np.asarray(start, dtype=float)
    f = np.asarray(end, dtype=float)
    reach = shape.bounding_radius + radius
    lo = np.minimum(s, f) - reach
    hi = np.maximum(s, f) + reach
    period = 2 * math.pi / shape.symmetry
    sweep = ddafs.Sweep(start, end, radius)
    xs = np.linspace(lo[0], hi[0], 31)
    ys = np.linspace(lo[1], hi[1], 31)
    yaws = np.linspace(0.0, period, 61, endpoint=False)
    step = np.array([xs[1] - xs[0], ys[1] - ys[0], yaws[1] - yaws[0]])
    grid = np.stack(np.meshgrid(xs, ys, yaws, indexing="ij"), axis=-1).reshape(-1, 3)
    a = ddafs.intersected_area(shape, sweep, grid)
    best = grid[int(np.argmax(a))]
    best_a = float(a.max())
    for _ in range(4):
        local = [np.linspace(best[k] - step[k], best[k] + step[k], 13) for k in range(3)]
        cand = np.stack(np.meshgrid(*local, indexing="ij"), axis=-1).reshape(-1, 3)
        a = ddafs.intersected_area(shape, sweep, cand)
        if a.max() > best_a:
            best_a = float(a.max())
            best = cand[int(np.argmax(a))]
        step = step / 6.0
    return best_a


@pytest.mark.parametrize(
    ("shape_name", "sweep_args"),
    [
        ("rect", ((0.0, 0.0), (0.4, 0.0), 0.01)),  # thin and long: the diagonal strip
        ("rect", ((0.0, 0.0), (0.1, 0.05), 0.09)),  # fat and short: neither bound is tight
        ("triangle", ((0.0, 0.0), (0.1, 0.0), 0.03)),
        ("pentagon", ((0.0, 0.0), (0.0, 0.3), 0.02)),
    ],
)
def test_max_sweepable_area_matches_brute_force(ref, request, shape_name, sweep_args):
    shape = request.getfixturevalue(shape_name)
    start, end, radius = sweep_args
    sweep = ddafs.Sweep(start, end, radius)
    a_max = ddafs.max_sweepable_area(shape, sweep)
    assert isinstance(a_max, float)
    brute = _brute_force_max(shape, start, end, radius)
    cap = ref.capsule_area(sweep.length, radius)
    assert a_max <= min(shape.area, cap) + 1e-12
    # within 0.5 % of the true maximum, which the refined brute force approaches from below
    assert a_max >= brute * 0.995
    assert a_max <= brute * 1.005 + 1e-12
    # the case is not trivially one of the two upper bounds
    assert brute < 0.99 * min(shape.area, cap)


def test_max_sweepable_area_of_a_capsule_that_holds_the_object(rect, pentagon):
    for shape in (rect, pentagon):
        sweep = ddafs.Sweep((0.0, 0.0), (0.2, 0.1), shape.bounding_radius * 1.05)
        assert ddafs.max_sweepable_area(shape, sweep) == pytest.approx(shape.area, abs=1e-12)
        disc = ddafs.Sweep((0.3, 0.3), (0.3, 0.3), shape.bounding_radius * 1.05)
        assert ddafs.max_sweepable_area(shape, disc) == pytest.approx(shape.area, abs=1e-12)


def test_max_sweepable_area_of_a_capsule_that_fits_in_the_object(ref, rect):
    # a 14 cm x 4 cm capsule fits inside the 25 cm x 15 cm rectangle
    sweep = ddafs.Sweep((0.0, 0.0), (0.06, 0.08), 0.02)
    cap = ref.capsule_area(0.1, 0.02)
    a_max = ddafs.max_sweepable_area(rect, sweep)
    assert a_max <= cap + 1e-12
    assert a_max >= cap * 0.995
    small_disc = ddafs.Sweep((1.0, 1.0), (1.0, 1.0), 0.05)
    a_disc = ddafs.max_sweepable_area(rect, small_disc)
    assert math.pi * 0.05**2 * 0.995 <= a_disc <= math.pi * 0.05**2 + 1e-12


def test_max_sweepable_area_of_a_disc_larger_than_the_short_side(ref, rect):
    """A centrally symmetric object and a disc: the overlap is largest with the centres
    together (the overlap is a log-concave, symmetric function of the offset)."""
    r = 0.1
    sweep = ddafs.Sweep((0.2, -0.3), (0.2, -0.3), r)
    exact = ref.disc_polygon_area(np.asarray(rect.vertices), (0.0, 0.0), r)
    assert exact < 0.98 * min(rect.area, math.pi * r * r)
    assert ddafs.max_sweepable_area(rect, sweep) == pytest.approx(exact, rel=0.005)


# --------------------------------------------------------------------------- no-contact (Eq. 11)


@pytest.mark.parametrize(("shape_name", "sweep_args"), AREA_CASES)
def test_no_contact_likelihood_is_one_minus_area_ratio(ref, rng, request, shape_name, sweep_args):
    shape = request.getfixturevalue(shape_name)
    start, end, radius = sweep_args
    sweep = ddafs.Sweep(start, end, radius)
    poses = _poses_near(rng, (start, end), 300, 0.08 + 0.5 * radius)
    got = ddafs.no_contact_likelihood(shape, sweep, poses)
    a = ddafs.intersected_area(shape, sweep, poses)
    a_max = ddafs.max_sweepable_area(shape, sweep)
    want = np.clip(1.0 - a / a_max, 0.0, 1.0)
    assert got.shape == (300,)
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12)
    assert np.all((got >= 0.0) & (got <= 1.0))
    assert np.count_nonzero((got > 0.01) & (got < 0.99)) > 10


def test_no_contact_likelihood_far_away_is_one(rect):
    sweep = ddafs.Sweep((0.0, 0.0), (0.5, 0.0), 0.01)
    poses = np.array([[0.25, 0.5, 0.0], [3.0, -2.0, 1.0]])
    np.testing.assert_array_equal(ddafs.no_contact_likelihood(rect, sweep, poses), [1.0, 1.0])


def test_no_contact_likelihood_is_zero_for_a_covered_object(rect, pentagon):
    """A sweep that covers the whole object has A_int == A_max: such a pose is impossible
    after a sweep without contact, exactly (so a particle filter can prune it)."""
    for shape in (rect, pentagon):
        radius = shape.bounding_radius + 0.02
        sweep = ddafs.Sweep((0.0, 0.0), (0.6, 0.0), radius)
        poses = np.array([[0.0, 0.0, 0.0], [0.3, 0.01, 1.0], [0.6, -0.01, 2.5]])
        np.testing.assert_array_equal(ddafs.no_contact_likelihood(shape, sweep, poses), np.zeros(3))


# --------------------------------------------------------------------------- contact (Eq. 14-15)


@pytest.mark.parametrize("shape_name", ["rect", "pentagon", "triangle"])
@pytest.mark.parametrize("with_normal", [True, False])
def test_contact_likelihood_matches_reference(ref, rng, request, shape_name, with_normal):
    shape = request.getfixturevalue(shape_name)
    sigma_p, sigma_n = 0.01, math.radians(10)
    point = (0.31, 0.22)
    normal = (math.cos(2.0), math.sin(2.0)) if with_normal else None
    contact = ddafs.Contact(point, normal)
    poses = np.column_stack(
        [rng.normal(point[0], 0.05, 300), rng.normal(point[1], 0.05, 300), rng.uniform(0, 2 * math.pi, 300)]
    )
    got = ddafs.contact_likelihood(shape, poses, contact, sigma_p, sigma_n)
    want = ref.contact_likelihood(np.asarray(shape.vertices), poses, point, normal, sigma_p, sigma_n)
    assert got.shape == (300,) and got.dtype == np.float64
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-300)
    assert np.all(np.isfinite(got)) and np.all(got >= 0.0)
    assert np.max(want) > 1.0  # some particles explain the contact well


def test_contact_likelihood_peak_value_and_normal_direction(rect):
    """Touching the +x face of the rectangle at the origin: the measured normal points out of
    the object (towards the tip), so (1, 0) matches and (-1, 0) does not."""
    sigma_p, sigma_n = 0.005, math.radians(6)
    pose = np.array([[0.0, 0.0, 0.0]])
    out = ddafs.contact_likelihood(rect, pose, ddafs.Contact((0.125, 0.01), (1.0, 0.0)), sigma_p, sigma_n)
    assert out[0] == pytest.approx(1.0 / (2 * math.pi * sigma_p * sigma_n), rel=1e-12)
    flipped = ddafs.contact_likelihood(rect, pose, ddafs.Contact((0.125, 0.01), (-1.0, 0.0)), sigma_p, sigma_n)
    assert flipped[0] < 1e-6 * out[0]
    point_only = ddafs.contact_likelihood(rect, pose, ddafs.Contact((0.125, 0.01)), sigma_p, sigma_n)
    assert point_only[0] == pytest.approx(1.0 / (math.sqrt(2 * math.pi) * sigma_p), rel=1e-12)


def test_contact_likelihood_faces_are_segments_not_lines(ref, rect):
    """(0.3, 0.075) lies on the line of the top face but 17.5 cm beyond its end."""
    sigma_p, sigma_n = 0.01, math.radians(6)
    pose = np.array([[0.0, 0.0, 0.0]])
    contact = ddafs.Contact((0.3, 0.075), (0.0, 1.0))
    got = ddafs.contact_likelihood(rect, pose, contact, sigma_p, sigma_n)
    want = ref.contact_likelihood(ref.rect_vertices(0.25, 0.15), pose, (0.3, 0.075), (0.0, 1.0), sigma_p, sigma_n)
    assert got[0] < 1e-50
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-300)


def test_contact_likelihood_uses_the_pose(ref, rect):
    """The same contact, explained by a rotated and shifted rectangle."""
    sigma_p, sigma_n = 0.005, math.radians(6)
    yaw = 0.8
    centre = np.array([0.4, 0.3])
    rot = ref.rotation(yaw)
    point = centre + rot @ np.array([0.05, 0.075])  # on the top face
    normal = rot @ np.array([0.0, 1.0])
    contact = ddafs.Contact(tuple(point), tuple(normal))
    poses = np.array([[centre[0], centre[1], yaw], [centre[0], centre[1], yaw + math.pi], [centre[0], centre[1], -yaw]])
    got = ddafs.contact_likelihood(rect, poses, contact, sigma_p, sigma_n)
    peak = 1.0 / (2 * math.pi * sigma_p * sigma_n)
    assert got[0] == pytest.approx(peak, rel=1e-9)
    assert got[1] == pytest.approx(peak, rel=1e-9)  # the rectangle is pi-symmetric
    assert got[2] < 1e-3 * peak


def test_contact_likelihood_vertex_normals_accept_the_corner_cone():
    """At a corner, vertex_normals compares the normal with the cone between the two faces."""
    rect = ddafs.Rectangle(0.2, 0.1)
    poses = np.array([[0.0, 0.0, 0.0]])
    corner = ddafs.Contact((0.1, 0.05), (1.0, 1.0))
    sp, sn = 0.005, math.radians(6)
    peak = 1.0 / (2 * math.pi * sp * sn)
    with_v = ddafs.contact_likelihood(rect, poses, corner, sp, sn, vertex_normals=True)[0]
    faces = ddafs.contact_likelihood(rect, poses, corner, sp, sn)[0]
    assert with_v == pytest.approx(peak, rel=1e-9)
    assert faces == pytest.approx(peak * math.exp(-math.radians(45) ** 2 / (2 * sn**2)), rel=1e-9)
    on_face = ddafs.Contact((0.1, 0.0), (1.0, 0.2))
    a = ddafs.contact_likelihood(rect, poses, on_face, sp, sn, vertex_normals=True)
    b = ddafs.contact_likelihood(rect, poses, on_face, sp, sn)
    np.testing.assert_array_equal(a, b)
