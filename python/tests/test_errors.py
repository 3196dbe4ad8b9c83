"""Invalid input raises ddafs.DdafsError (a ValueError) and leaves state untouched."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

import ddafs
from ddafs import DdafsError

NAN = float("nan")
INF = float("inf")
R = 0.005


# --------------------------------------------------------------------------- shapes


@pytest.mark.parametrize(
    ("length", "width", "message"),
    [
        (0.0, 0.1, "length must be positive, got 0$"),
        (-0.2, 0.1, r"length must be positive, got -0\.2$"),
        (0.2, 0.0, "width must be positive, got 0$"),
        (0.2, -0.1, r"width must be positive, got -0\.1$"),
        (NAN, 0.1, "length must be finite, got NaN"),
        (0.2, NAN, "width must be finite, got NaN"),
        (INF, 0.1, "length must be finite, got inf"),
        (0.2, -INF, "width must be finite, got -inf"),
    ],
)
def test_rectangle_rejects_bad_sides(length, width, message):
    with pytest.raises(DdafsError, match=message):
        ddafs.Rectangle(length, width)


@pytest.mark.parametrize(
    ("vertices", "message"),
    [
        pytest.param([[0.0, 0.0], [1.0, 0.0]], "needs at least 3 vertices, got 2", id="two-vertices"),
        pytest.param(np.zeros((0, 2)), "needs at least 3 vertices, got 0", id="empty"),
        pytest.param(
            [[0.0, 0.0], [2.0, 0.0], [1.0, 0.5], [2.0, 2.0], [0.0, 2.0]],
            r"not convex: reflex turn at vertex 2 \(1, 0\.5\)",
            id="non-convex",
        ),
        # the bow tie's signed area is exactly zero, so it is refused as having zero area
        pytest.param([[0.0, 0.0], [1.0, 1.0], [1.0, 0.0], [0.0, 1.0]], "zero area", id="self-intersecting"),
        pytest.param([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]], "zero area .*collinear", id="collinear"),
        pytest.param([[0.3, 0.3], [0.3, 0.3], [0.3, 0.3]], "zero area", id="one-point"),
        pytest.param([[0.0, 0.0], [1.0, 0.0], [NAN, 1.0]], r"vertices\[2\] is not finite", id="nan"),
        pytest.param([[0.0, 0.0], [INF, 0.0], [0.0, 1.0]], r"vertices\[1\] is not finite", id="inf"),
        pytest.param(np.zeros((4, 3)), r"vertices must have shape \(N, 2\), got \(4, 3\)", id="three-columns"),
        pytest.param(np.zeros((4, 1)), r"vertices must have shape \(N, 2\), got \(4, 1\)", id="one-column"),
    ],
)
def test_polygon_rejects_bad_vertices(vertices, message):
    with pytest.raises(DdafsError, match=message):
        ddafs.ConvexPolygon(np.asarray(vertices, dtype=float))


def test_polygon_rejects_a_flat_array():
    with pytest.raises(DdafsError, match=r"vertices must be an array of shape \(N, 2\), got 1 dimension"):
        ddafs.ConvexPolygon(np.array([0.0, 0.0, 1.0, 0.0, 0.0, 1.0]))


@pytest.mark.parametrize(
    ("start", "end", "radius", "message"),
    [
        ((0.0, 0.0), (1.0, 0.0), 0.0, "sweep.radius must be positive, got 0$"),
        ((0.0, 0.0), (1.0, 0.0), -0.01, r"sweep.radius must be positive, got -0\.01$"),
        ((0.0, 0.0), (1.0, 0.0), NAN, "sweep.radius must be finite, got NaN"),
        ((0.0, 0.0), (1.0, 0.0), INF, "sweep.radius must be finite, got inf"),
        ((NAN, 0.0), (1.0, 0.0), 0.01, r"start\[0\] is not finite: NaN"),
        ((0.0, 0.0), (1.0, INF), 0.01, r"end\[1\] is not finite: inf"),
    ],
)
def test_sweep_rejects_bad_input(start, end, radius, message):
    with pytest.raises(DdafsError, match=message):
        ddafs.Sweep(start, end, radius)


def test_error_message_names_the_bad_value():
    with pytest.raises(DdafsError, match=r"(?i)radius|-0\.25"):
        ddafs.Sweep((0.0, 0.0), (1.0, 0.0), -0.25)
    with pytest.raises(DdafsError, match=r"(?i)spacing|0\.2"):
        ddafs.GridBelief((0.0, 0.0, 1.0, 1.0), 0.2, ddafs.Rectangle(0.25, 0.15), R)


@pytest.mark.parametrize(
    ("point", "normal", "message"),
    [
        ((0.0, 0.0), (0.0, 0.0), r"contact normal must have non-zero length, got \(0, 0\)"),
        ((NAN, 0.0), (0.0, 1.0), r"point\[0\] is not finite: NaN"),
        ((0.0, INF), None, r"point\[1\] is not finite: inf"),
        ((0.0, 0.0), (NAN, 1.0), r"normal\[0\] is not finite: NaN"),
        ((0.0, 0.0), (INF, 0.0), r"normal\[0\] is not finite: inf"),
    ],
)
def test_contact_rejects_bad_input(point, normal, message):
    with pytest.raises(DdafsError, match=message):
        ddafs.Contact(point, normal)


# --------------------------------------------------------------------------- kernels


@pytest.fixture
def sweep():
    return ddafs.Sweep((0.0, 0.0), (0.5, 0.0), R)


@pytest.mark.parametrize(
    ("rho", "message"),
    [
        (0.0, "rho must be positive, got 0$"),
        (-0.1, r"rho must be positive, got -0\.1$"),
        (NAN, "rho must be finite, got NaN"),
        (INF, "rho must be finite, got inf"),
    ],
)
def test_penetration_depth_rejects_bad_rho(sweep, rho, message):
    with pytest.raises(DdafsError, match=message):
        ddafs.penetration_depth(rho, sweep, np.zeros((3, 2)))


@pytest.mark.parametrize(
    ("centers", "message"),
    [
        (np.zeros((3, 3)), r"centers must have shape \(N, 2\), got \(3, 3\)"),
        (np.zeros((3, 1)), r"centers must have shape \(N, 2\), got \(3, 1\)"),
        (np.array([[0.0, 0.0], [NAN, 0.1]]), r"centers\[1\] is not finite: \[NaN, 0\.1\]"),
        (np.array([[INF, 0.0]]), r"centers\[0\] is not finite: \[inf, 0\.0\]"),
    ],
)
def test_penetration_depth_rejects_bad_centers(sweep, centers, message):
    with pytest.raises(DdafsError, match=message):
        ddafs.penetration_depth(0.1, sweep, centers)


def test_depth_alpha_rejects_unknown_model(rect, sweep):
    with pytest.raises(DdafsError, match="model must be 'linear' or 'lut', got \"quadratic\""):
        ddafs.depth_alpha(rect, sweep, np.zeros((3, 2)), model="quadratic")


def test_depth_alpha_rejects_bad_centers(rect, sweep):
    with pytest.raises(DdafsError, match=r"centers\[0\] is not finite: \[0\.0, NaN\]"):
        ddafs.depth_alpha(rect, sweep, np.array([[0.0, NAN]]))


BAD_POSES = [
    pytest.param(np.zeros((3, 2)), r"poses must have shape \(N, 3\), got \(3, 2\)", id="two-columns"),
    pytest.param(np.zeros((3, 4)), r"poses must have shape \(N, 3\), got \(3, 4\)", id="four-columns"),
    pytest.param(np.array([[0.0, 0.0, NAN]]), r"poses\[0\] is not finite: \[0\.0, 0\.0, NaN\]", id="nan-yaw"),
    pytest.param(
        np.array([[0.1, 0.2, 0.3], [NAN, 0.0, 0.0]]), r"poses\[1\] is not finite: \[NaN, 0\.0, 0\.0\]", id="nan-x"
    ),
    pytest.param(np.array([[0.0, INF, 0.0]]), r"poses\[0\] is not finite: \[0\.0, inf, 0\.0\]", id="inf"),
]


@pytest.mark.parametrize(("poses", "message"), BAD_POSES)
def test_area_kernels_reject_bad_poses(rect, sweep, poses, message):
    with pytest.raises(DdafsError, match=message):
        ddafs.intersected_area(rect, sweep, poses)
    with pytest.raises(DdafsError, match=message):
        ddafs.no_contact_likelihood(rect, sweep, poses)


@pytest.mark.parametrize(("poses", "message"), BAD_POSES)
def test_contact_likelihood_rejects_bad_poses(rect, poses, message):
    with pytest.raises(DdafsError, match=message):
        ddafs.contact_likelihood(rect, poses, ddafs.Contact((0.0, 0.0)), 0.005, 0.1)


@pytest.mark.parametrize(
    ("sigma_p", "sigma_n", "message"),
    [
        (0.0, 0.1, "sigma_p must be positive, got 0$"),
        (-0.005, 0.1, r"sigma_p must be positive, got -0\.005$"),
        (NAN, 0.1, "sigma_p must be finite, got NaN"),
        (INF, 0.1, "sigma_p must be finite, got inf"),
        (0.005, 0.0, "sigma_n must be positive, got 0$"),
        (0.005, -0.1, r"sigma_n must be positive, got -0\.1$"),
        (0.005, NAN, "sigma_n must be finite, got NaN"),
    ],
)
def test_contact_likelihood_rejects_bad_sigmas(rect, sigma_p, sigma_n, message):
    poses = np.zeros((2, 3))
    with pytest.raises(DdafsError, match=message):
        ddafs.contact_likelihood(rect, poses, ddafs.Contact((0.0, 0.0), (1.0, 0.0)), sigma_p, sigma_n)


# --------------------------------------------------------------------------- GridBelief


@pytest.mark.parametrize(
    ("spacing", "message"),
    [
        (0.15, r"grid spacing 0\.15 must be smaller than the object's short side 0\.15$"),
        (0.2, r"grid spacing 0\.2 must be smaller than the object's short side 0\.15$"),
        (1.0, r"grid spacing 1 must be smaller than the object's short side 0\.15$"),
        (0.0, "spacing must be positive, got 0$"),
        (-0.01, r"spacing must be positive, got -0\.01$"),
        (NAN, "spacing must be finite, got NaN"),
        (INF, "spacing must be finite, got inf"),
    ],
)
def test_grid_rejects_bad_spacing(rect, spacing, message):
    # the paper: the node spacing must be smaller than the object's short side (0.15 m)
    with pytest.raises(DdafsError, match=message):
        ddafs.GridBelief((0.0, 0.0, 1.0, 1.0), spacing, rect, R)


def test_grid_spacing_rule_uses_the_polygon_short_side(ref, pentagon, pentagon_verts):
    short = ref.min_width(pentagon_verts)
    ddafs.GridBelief((0.0, 0.0, 1.0, 1.0), 0.95 * short, pentagon, R)
    message = f"grid spacing {re.escape(repr(1.05 * short))} must be smaller than the object's short side {re.escape(repr(short))}$"
    with pytest.raises(DdafsError, match=message):
        ddafs.GridBelief((0.0, 0.0, 1.0, 1.0), 1.05 * short, pentagon, R)


@pytest.mark.parametrize(
    ("bounds", "message"),
    [
        ((1.0, 0.0, 0.0, 1.0), r"invalid bounds \(1, 0, 0, 1\): x_max must exceed x_min"),
        ((0.0, 0.0, 0.0, 1.0), r"invalid bounds \(0, 0, 0, 1\): x_max must exceed x_min"),
        ((0.0, 1.0, 1.0, 0.0), r"invalid bounds \(0, 1, 1, 0\): y_max must exceed y_min"),
        ((0.0, 0.5, 1.0, 0.5), r"invalid bounds \(0, 0\.5, 1, 0\.5\): y_max must exceed y_min"),
        ((NAN, 0.0, 1.0, 1.0), r"invalid bounds \(NaN, 0, 1, 1\): every bound must be finite"),
        ((0.0, 0.0, INF, 1.0), r"invalid bounds \(0, 0, inf, 1\): every bound must be finite"),
    ],
)
def test_grid_rejects_bad_bounds(rect, bounds, message):
    with pytest.raises(DdafsError, match=message):
        ddafs.GridBelief(bounds, 0.05, rect, R)


BAD_RADII = [
    (0.0, "radius must be positive, got 0$"),
    (-0.005, r"radius must be positive, got -0\.005$"),
    (NAN, "radius must be finite, got NaN"),
]


@pytest.mark.parametrize(("radius", "message"), BAD_RADII)
def test_grid_rejects_bad_radius(rect, radius, message):
    with pytest.raises(DdafsError, match=message):
        ddafs.GridBelief((0.0, 0.0, 1.0, 1.0), 0.05, rect, radius)


def test_grid_rejects_unknown_model(rect):
    with pytest.raises(DdafsError, match="model must be 'linear' or 'lut', got \"cubic\""):
        ddafs.GridBelief((0.0, 0.0, 1.0, 1.0), 0.05, rect, R, model="cubic")


def test_grid_update_that_would_vanish_raises_and_leaves_the_belief(rect):
    grid = ddafs.GridBelief((0.0, 0.0, 1.0, 1.0), 0.05, rect, R)
    grid.update(ddafs.Sweep((0.3, 0.0), (0.3, 1.0), R))
    before = np.array(grid.probabilities, copy=True)
    # a contact far from every node: alpha(d_F) = 0 everywhere
    with pytest.raises(DdafsError, match="every weight would vanish after a contact grid update; the belief is unchanged"):
        grid.update(ddafs.Sweep((5.0, 5.0), (6.0, 6.0), R), ddafs.Contact((6.0, 6.005)))
    np.testing.assert_array_equal(np.asarray(grid.probabilities), before)
    # and the belief still works afterwards
    grid.update(ddafs.Sweep((0.7, 0.0), (0.7, 1.0), R))
    assert np.asarray(grid.probabilities).sum() == pytest.approx(1.0, abs=1e-12)


def test_grid_update_that_rules_out_every_node_raises(rect):
    # a 1 m tip: one sweep across the middle puts every node within r of the path
    grid = ddafs.GridBelief((0.0, 0.0, 1.0, 1.0), 0.05, rect, 1.0)
    before = np.array(grid.probabilities, copy=True)
    with pytest.raises(DdafsError, match="every weight would vanish after a no-contact grid update"):
        grid.update(ddafs.Sweep((0.0, 0.5), (1.0, 0.5), 1.0))
    np.testing.assert_array_equal(np.asarray(grid.probabilities), before)


# --------------------------------------------------------------------------- ParticleBelief


def _poses(n=20):
    rng = np.random.default_rng(3)
    return np.column_stack([rng.uniform(0, 1, n), rng.uniform(0, 1, n), rng.uniform(0, 2 * math.pi, n)])


@pytest.mark.parametrize(
    ("poses", "message"),
    [
        pytest.param(np.zeros((0, 3)), "a particle belief needs at least one particle, got 0", id="zero-particles"),
        pytest.param(np.array([[0.1, 0.2, NAN]]), r"poses\[0\] is not finite: \[0\.1, 0\.2, NaN\]", id="nan"),
        pytest.param(np.array([[0.1, INF, 0.0]]), r"poses\[0\] is not finite: \[0\.1, inf, 0\.0\]", id="inf"),
        pytest.param(np.zeros((5, 2)), r"poses must have shape \(N, 3\), got \(5, 2\)", id="two-columns"),
    ],
)
def test_particles_reject_bad_poses(rect, poses, message):
    with pytest.raises(DdafsError, match=message):
        ddafs.ParticleBelief(rect, poses, R)


@pytest.mark.parametrize(
    ("weights", "message"),
    [
        pytest.param(np.ones(19), "weights has 19 entries, expected 20", id="short"),
        pytest.param(np.ones(21), "weights has 21 entries, expected 20", id="long"),
        pytest.param(
            np.concatenate([np.ones(19), [-1.0]]),
            "invalid weights: every weight must be finite and non-negative, got -1",
            id="negative",
        ),
        pytest.param(np.zeros(20), "every weight would vanish after building a particle belief with all-zero weights", id="all-zero"),
        pytest.param(np.concatenate([np.ones(19), [NAN]]), r"weights\[19\] is not finite: NaN", id="nan"),
        pytest.param(np.concatenate([np.ones(19), [INF]]), r"weights\[19\] is not finite: inf", id="inf"),
    ],
)
def test_particles_reject_bad_weights(rect, weights, message):
    with pytest.raises(DdafsError, match=message):
        ddafs.ParticleBelief(rect, _poses(), R, weights=weights)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"sigma_p": 0.0}, "sigma_p must be positive, got 0$"),
        ({"sigma_p": -0.01}, r"sigma_p must be positive, got -0\.01$"),
        ({"sigma_n": 0.0}, "sigma_n must be positive, got 0$"),
        ({"sigma_n": NAN}, "sigma_n must be finite, got NaN"),
        ({"sigma_p": INF}, "sigma_p must be finite, got inf"),
    ],
)
def test_particles_reject_bad_sigmas(rect, kwargs, message):
    with pytest.raises(DdafsError, match=message):
        ddafs.ParticleBelief(rect, _poses(), R, **kwargs)


@pytest.mark.parametrize(("radius", "message"), BAD_RADII)
def test_particles_reject_bad_radius(rect, radius, message):
    with pytest.raises(DdafsError, match=message):
        ddafs.ParticleBelief(rect, _poses(), radius)


def test_from_grid_rejects_zero_particles(rect):
    grid = ddafs.GridBelief((0.0, 0.0, 1.0, 1.0), 0.05, rect, R)
    with pytest.raises(DdafsError, match="a particle belief needs at least one particle, got 0"):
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
    with pytest.raises(DdafsError, match="every weight would vanish after a no-contact particle update"):
        pb.update(wide)
    assert len(pb) == 30
    np.testing.assert_array_equal(np.asarray(pb.poses), before_p)
    np.testing.assert_array_equal(np.asarray(pb.weights), before_w)
    with pytest.raises(DdafsError, match="every weight would vanish after a contact particle update"):
        pb.update(wide, ddafs.Contact((0.5, 0.2), (0.0, 1.0)))
    np.testing.assert_array_equal(np.asarray(pb.poses), before_p)
    np.testing.assert_array_equal(np.asarray(pb.weights), before_w)
    # the belief still works afterwards
    pb.update(ddafs.Sweep((0.0, 0.4), (0.5, 0.4), radius))
    assert len(pb) == 30
    assert np.asarray(pb.weights).sum() == pytest.approx(1.0, abs=1e-12)
