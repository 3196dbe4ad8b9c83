"""Invalid input raises ddafs.DdafsError (a ValueError) and leaves state untouched."""

from __future__ import annotations

import math

import numpy as np
import pytest

import ddafs
from ddafs import DdafsError

NAN = float("nan")
INF = float("inf")
R = 0.005


# --------------------------------------------------------------------------- shapes


@pytest.mark.parametrize(
    ("length", "width"),
    [(0.0, 0.1), (-0.2, 0.1), (0.2, 0.0), (0.2, -0.1), (NAN, 0.1), (0.2, NAN), (INF, 0.1), (0.2, -INF)],
)
def test_rectangle_rejects_bad_sides(length, width):
    with pytest.raises(DdafsError):
        ddafs.Rectangle(length, width)


@pytest.mark.parametrize(
    "vertices",
    [
        pytest.param([[0.0, 0.0], [1.0, 0.0]], id="two-vertices"),
        pytest.param(np.zeros((0, 2)), id="empty"),
        pytest.param([[0.0, 0.0], [2.0, 0.0], [1.0, 0.5], [2.0, 2.0], [0.0, 2.0]], id="non-convex"),
        pytest.param([[0.0, 0.0], [1.0, 1.0], [1.0, 0.0], [0.0, 1.0]], id="self-intersecting"),
        pytest.param([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]], id="collinear"),
        pytest.param([[0.3, 0.3], [0.3, 0.3], [0.3, 0.3]], id="one-point"),
        pytest.param([[0.0, 0.0], [1.0, 0.0], [NAN, 1.0]], id="nan"),
        pytest.param([[0.0, 0.0], [INF, 0.0], [0.0, 1.0]], id="inf"),
        pytest.param(np.zeros((4, 3)), id="three-columns"),
        pytest.param(np.zeros((4, 1)), id="one-column"),
    ],
)
def test_polygon_rejects_bad_vertices(vertices):
    with pytest.raises(DdafsError):
        ddafs.ConvexPolygon(np.asarray(vertices, dtype=float))


def test_polygon_rejects_a_flat_array():
    with pytest.raises(DdafsError):
        ddafs.ConvexPolygon(np.array([0.0, 0.0, 1.0, 0.0, 0.0, 1.0]))


@pytest.mark.parametrize(
    ("start", "end", "radius"),
    [
        ((0.0, 0.0), (1.0, 0.0), 0.0),
        ((0.0, 0.0), (1.0, 0.0), -0.01),
        ((0.0, 0.0), (1.0, 0.0), NAN),
        ((0.0, 0.0), (1.0, 0.0), INF),
        ((NAN, 0.0), (1.0, 0.0), 0.01),
        ((0.0, 0.0), (1.0, INF), 0.01),
    ],
)
def test_sweep_rejects_bad_input(start, end, radius):
    with pytest.raises(DdafsError):
        ddafs.Sweep(start, end, radius)


def test_error_message_names_the_bad_value():
    with pytest.raises(DdafsError, match=r"(?i)radius|-0\.25"):
        ddafs.Sweep((0.0, 0.0), (1.0, 0.0), -0.25)
    with pytest.raises(DdafsError, match=r"(?i)spacing|0\.2"):
        ddafs.GridBelief((0.0, 0.0, 1.0, 1.0), 0.2, ddafs.Rectangle(0.25, 0.15), R)


@pytest.mark.parametrize(
    ("point", "normal"),
    [
        ((0.0, 0.0), (0.0, 0.0)),
        ((NAN, 0.0), (0.0, 1.0)),
        ((0.0, INF), None),
        ((0.0, 0.0), (NAN, 1.0)),
        ((0.0, 0.0), (INF, 0.0)),
    ],
)
def test_contact_rejects_bad_input(point, normal):
    with pytest.raises(DdafsError):
        ddafs.Contact(point, normal)


# --------------------------------------------------------------------------- kernels


@pytest.fixture
def sweep():
    return ddafs.Sweep((0.0, 0.0), (0.5, 0.0), R)


@pytest.mark.parametrize("rho", [0.0, -0.1, NAN, INF])
def test_penetration_depth_rejects_bad_rho(sweep, rho):
    with pytest.raises(DdafsError):
        ddafs.penetration_depth(rho, sweep, np.zeros((3, 2)))


@pytest.mark.parametrize(
    "centers",
    [np.zeros((3, 3)), np.zeros((3, 1)), np.array([[0.0, 0.0], [NAN, 0.1]]), np.array([[INF, 0.0]])],
)
def test_penetration_depth_rejects_bad_centers(sweep, centers):
    with pytest.raises(DdafsError):
        ddafs.penetration_depth(0.1, sweep, centers)


def test_depth_alpha_rejects_unknown_model(rect, sweep):
    with pytest.raises(DdafsError):
        ddafs.depth_alpha(rect, sweep, np.zeros((3, 2)), model="quadratic")


def test_depth_alpha_rejects_bad_centers(rect, sweep):
    with pytest.raises(DdafsError):
        ddafs.depth_alpha(rect, sweep, np.array([[0.0, NAN]]))


BAD_POSES = [
    pytest.param(np.zeros((3, 2)), id="two-columns"),
    pytest.param(np.zeros((3, 4)), id="four-columns"),
    pytest.param(np.array([[0.0, 0.0, NAN]]), id="nan-yaw"),
    pytest.param(np.array([[0.1, 0.2, 0.3], [NAN, 0.0, 0.0]]), id="nan-x"),
    pytest.param(np.array([[0.0, INF, 0.0]]), id="inf"),
]


@pytest.mark.parametrize("poses", BAD_POSES)
def test_area_kernels_reject_bad_poses(rect, sweep, poses):
    with pytest.raises(DdafsError):
        ddafs.intersected_area(rect, sweep, poses)
    with pytest.raises(DdafsError):
        ddafs.no_contact_likelihood(rect, sweep, poses)


@pytest.mark.parametrize("poses", BAD_POSES)
def test_contact_likelihood_rejects_bad_poses(rect, poses):
    with pytest.raises(DdafsError):
        ddafs.contact_likelihood(rect, poses, ddafs.Contact((0.0, 0.0)), 0.005, 0.1)


@pytest.mark.parametrize(
    ("sigma_p", "sigma_n"),
    [(0.0, 0.1), (-0.005, 0.1), (NAN, 0.1), (INF, 0.1), (0.005, 0.0), (0.005, -0.1), (0.005, NAN)],
)
def test_contact_likelihood_rejects_bad_sigmas(rect, sigma_p, sigma_n):
    poses = np.zeros((2, 3))
    with pytest.raises(DdafsError):
        ddafs.contact_likelihood(rect, poses, ddafs.Contact((0.0, 0.0), (1.0, 0.0)), sigma_p, sigma_n)


# --------------------------------------------------------------------------- GridBelief


@pytest.mark.parametrize("spacing", [0.15, 0.2, 1.0, 0.0, -0.01, NAN, INF])
def test_grid_rejects_bad_spacing(rect, spacing):
    # the paper: the node spacing must be smaller than the object's short side (0.15 m)
    with pytest.raises(DdafsError):
        ddafs.GridBelief((0.0, 0.0, 1.0, 1.0), spacing, rect, R)


def test_grid_spacing_rule_uses_the_polygon_short_side(ref, pentagon, pentagon_verts):
    short = ref.min_width(pentagon_verts)
    ddafs.GridBelief((0.0, 0.0, 1.0, 1.0), 0.95 * short, pentagon, R)
    with pytest.raises(DdafsError):
        ddafs.GridBelief((0.0, 0.0, 1.0, 1.0), 1.05 * short, pentagon, R)


@pytest.mark.parametrize(
    "bounds",
    [
        (1.0, 0.0, 0.0, 1.0),
        (0.0, 0.0, 0.0, 1.0),
        (0.0, 1.0, 1.0, 0.0),
        (0.0, 0.5, 1.0, 0.5),
        (NAN, 0.0, 1.0, 1.0),
        (0.0, 0.0, INF, 1.0),
    ],
)
def test_grid_rejects_bad_bounds(rect, bounds):
    with pytest.raises(DdafsError):
        ddafs.GridBelief(bounds, 0.05, rect, R)


@pytest.mark.parametrize("radius", [0.0, -0.005, NAN])
def test_grid_rejects_bad_radius(rect, radius):
    with pytest.raises(DdafsError):
        ddafs.GridBelief((0.0, 0.0, 1.0, 1.0), 0.05, rect, radius)


def test_grid_rejects_unknown_model(rect):
    with pytest.raises(DdafsError):
        ddafs.GridBelief((0.0, 0.0, 1.0, 1.0), 0.05, rect, R, model="cubic")


def test_grid_update_that_would_vanish_raises_and_leaves_the_belief(rect):
    grid = ddafs.GridBelief((0.0, 0.0, 1.0, 1.0), 0.05, rect, R)
    grid.update(ddafs.Sweep((0.3, 0.0), (0.3, 1.0), R))
    before = np.array(grid.probabilities, copy=True)
    # a contact far from every node: alpha(d_F) = 0 everywhere
    with pytest.raises(DdafsError):
        grid.update(ddafs.Sweep((5.0, 5.0), (6.0, 6.0), R), ddafs.Contact((6.0, 6.005)))
    np.testing.assert_array_equal(np.asarray(grid.probabilities), before)
    # and the belief still works afterwards
    grid.update(ddafs.Sweep((0.7, 0.0), (0.7, 1.0), R))
    assert np.asarray(grid.probabilities).sum() == pytest.approx(1.0, abs=1e-12)


def test_grid_update_that_rules_out_every_node_raises(rect):
    # a 1 m tip: one sweep across the middle puts every node within r of the path
    grid = ddafs.GridBelief((0.0, 0.0, 1.0, 1.0), 0.05, rect, 1.0)
    before = np.array(grid.probabilities, copy=True)
    with pytest.raises(DdafsError):
        grid.update(ddafs.Sweep((0.0, 0.5), (1.0, 0.5), 1.0))
    np.testing.assert_array_equal(np.asarray(grid.probabilities), before)


# --------------------------------------------------------------------------- ParticleBelief


def _poses(n=20):
    rng = np.random.default_rng(3)
    return np.column_stack([rng.uniform(0, 1, n), rng.uniform(0, 1, n), rng.uniform(0, 2 * math.pi, n)])


@pytest.mark.parametrize(
    "poses",
    [
        pytest.param(np.zeros((0, 3)), id="zero-particles"),
        pytest.param(np.array([[0.1, 0.2, NAN]]), id="nan"),
        pytest.param(np.array([[0.1, INF, 0.0]]), id="inf"),
        pytest.param(np.zeros((5, 2)), id="two-columns"),
    ],
)
def test_particles_reject_bad_poses(rect, poses):
    with pytest.raises(DdafsError):
        ddafs.ParticleBelief(rect, poses, R)


@pytest.mark.parametrize(
    "weights",
    [
        pytest.param(np.ones(19), id="short"),
        pytest.param(np.ones(21), id="long"),
        pytest.param(np.concatenate([np.ones(19), [-1.0]]), id="negative"),
        pytest.param(np.zeros(20), id="all-zero"),
        pytest.param(np.concatenate([np.ones(19), [NAN]]), id="nan"),
        pytest.param(np.concatenate([np.ones(19), [INF]]), id="inf"),
    ],
)
def test_particles_reject_bad_weights(rect, weights):
    with pytest.raises(DdafsError):
        ddafs.ParticleBelief(rect, _poses(), R, weights=weights)


@pytest.mark.parametrize(
    "kwargs",
    [{"sigma_p": 0.0}, {"sigma_p": -0.01}, {"sigma_n": 0.0}, {"sigma_n": NAN}, {"sigma_p": INF}],
)
def test_particles_reject_bad_sigmas(rect, kwargs):
    with pytest.raises(DdafsError):
        ddafs.ParticleBelief(rect, _poses(), R, **kwargs)


@pytest.mark.parametrize("radius", [0.0, -0.005, NAN])
def test_particles_reject_bad_radius(rect, radius):
    with pytest.raises(DdafsError):
        ddafs.ParticleBelief(rect, _poses(), radius)


def test_from_grid_rejects_zero_particles(rect):
    grid = ddafs.GridBelief((0.0, 0.0, 1.0, 1.0), 0.05, rect, R)
    with pytest.raises(DdafsError):
        ddafs.ParticleBelief.from_grid(grid, 0, 1)


def test_particle_update_that_would_vanish_raises_and_leaves_the_belief(rect):
    """Every particle lies inside a sweep wide enough to cover it (A_int == A_max)."""
    rng = np.random.default_rng(8)
    poses = np.column_stack([rng.uniform(0.0, 0.5, 30), rng.uniform(-0.01, 0.01, 30), rng.uniform(0, 6.0, 30)])
    weights = rng.uniform(0.5, 1.0, 30)
    radius = rect.bounding_radius + 0.03  # a tip that wide; the belief is built for it
    pb = ddafs.ParticleBelief(rect, poses, radius, weights=weights)
    before_p = np.array(pb.poses, copy=True)
    before_w = np.array(pb.weights, copy=True)
    wide = ddafs.Sweep((0.0, 0.0), (0.5, 0.0), radius)
    with pytest.raises(DdafsError):
        pb.update(wide)
    assert len(pb) == 30
    np.testing.assert_array_equal(np.asarray(pb.poses), before_p)
    np.testing.assert_array_equal(np.asarray(pb.weights), before_w)
    with pytest.raises(DdafsError):
        pb.update(wide, ddafs.Contact((0.5, 0.2), (0.0, 1.0)))
    np.testing.assert_array_equal(np.asarray(pb.poses), before_p)
    np.testing.assert_array_equal(np.asarray(pb.weights), before_w)
    # the belief still works afterwards
    pb.update(ddafs.Sweep((0.0, 0.4), (0.5, 0.4), radius))
    assert len(pb) == 30
    assert np.asarray(pb.weights).sum() == pytest.approx(1.0, abs=1e-12)
