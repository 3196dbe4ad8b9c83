"""GridBelief (S1): the grid, Eq. 6/7 updates and the summary statistics."""

from __future__ import annotations

import math

import numpy as np
import pytest

import ddafs

R = 0.005  # tip radius


def _check_summaries(ref, grid, centers, prob):
    m, cov = ref.weighted_mean_cov(centers, prob)
    gm = grid.mean()
    assert len(gm) == 2
    np.testing.assert_allclose(gm, m, rtol=1e-9, atol=1e-12)
    gc = np.asarray(grid.covariance())
    assert gc.shape == (2, 2)
    np.testing.assert_allclose(gc, cov, rtol=1e-8, atol=1e-14)
    assert grid.entropy() == pytest.approx(ref.entropy(prob), rel=1e-9, abs=1e-12)


@pytest.mark.parametrize(
    ("bounds", "spacing", "nx", "ny"),
    [
        ((-0.2, 0.1, 0.8, 0.7), 0.07, 15, 9),  # neither side a multiple of the spacing
        ((0.0, 0.0, 1.0, 1.0), 0.05, 20, 20),
        ((0.0, 0.0, 2.0, 1.0), 0.1, 20, 10),
    ],
)
def test_grid_nodes_are_cell_centres_x_fastest(ref, rect, bounds, spacing, nx, ny):
    grid = ddafs.GridBelief(bounds, spacing, rect, R)
    assert grid.nx == nx and grid.ny == ny
    rnx, rny, dx, dy, centers = ref.grid_nodes(bounds, spacing)
    assert (rnx, rny) == (nx, ny)
    c = np.asarray(grid.centers)
    assert c.shape == (nx * ny, 2) and c.dtype == np.float64
    np.testing.assert_allclose(c, centers, rtol=0.0, atol=1e-12)
    # row-major, x fastest: index = iy * nx + ix
    assert c[1, 0] > c[0, 0] and c[1, 1] == c[0, 1]
    assert c[nx, 1] > c[0, 1] and c[nx, 0] == c[0, 0]
    np.testing.assert_allclose(c[0], [bounds[0] + 0.5 * dx, bounds[1] + 0.5 * dy], rtol=0.0, atol=1e-12)
    np.testing.assert_allclose(c[-1], [bounds[2] - 0.5 * dx, bounds[3] - 0.5 * dy], rtol=0.0, atol=1e-12)


def test_grid_prior_is_uniform(ref, rect):
    bounds, spacing = (-0.2, 0.1, 0.8, 0.7), 0.07
    grid = ddafs.GridBelief(bounds, spacing, rect, R)
    p = np.asarray(grid.probabilities)
    n = grid.nx * grid.ny
    assert p.shape == (n,) and p.dtype == np.float64
    np.testing.assert_allclose(p, np.full(n, 1.0 / n), rtol=1e-12)
    assert p.sum() == pytest.approx(1.0, abs=1e-12)
    assert grid.entropy() == pytest.approx(math.log(n), rel=1e-12)
    assert grid.mean() == pytest.approx((0.3, 0.4), abs=1e-12)
    _check_summaries(ref, grid, ref.grid_nodes(bounds, spacing)[4], p)


def test_grid_spacing_may_be_just_below_the_short_side(rect):
    grid = ddafs.GridBelief((0.0, 0.0, 1.0, 1.0), 0.149, rect, R)
    assert grid.nx == 7 and grid.ny == 7


def test_grid_update_without_contact_matches_naive_loop(ref, rect):
    bounds, spacing = (0.0, 0.0, 1.0, 1.0), 0.02
    grid = ddafs.GridBelief(bounds, spacing, rect, R)
    centers = ref.grid_nodes(bounds, spacing)[4]
    rho = rect.bounding_radius
    prob = np.full(len(centers), 1.0 / len(centers))
    sweeps = [((0.11, 0.0), (0.11, 1.0)), ((0.0, 0.3), (0.8, 0.55)), ((0.55, 0.9), (0.55, 0.9)), ((0.31, 0.0), (0.31, 1.0))]
    for start, end in sweeps:
        grid.update(ddafs.Sweep(start, end, R))
        prob = ref.grid_update(prob, centers, rho, start, end, R, contact=False)
        got = np.asarray(grid.probabilities)
        np.testing.assert_allclose(got, prob, rtol=1e-9, atol=1e-15)
        assert got.sum() == pytest.approx(1.0, abs=1e-12)
    # the nodes on the sweep lines are ruled out exactly
    on_line = np.abs(centers[:, 0] - 0.11) < 1e-9
    assert np.count_nonzero(on_line) == 50
    assert np.all(np.asarray(grid.probabilities)[on_line] == 0.0)
    _check_summaries(ref, grid, centers, prob)
    assert grid.entropy() < math.log(len(centers)) - 0.05


def test_grid_update_with_contact_applies_eq7_at_the_end_point(ref, rect):
    bounds, spacing = (0.0, 0.0, 1.0, 1.0), 0.02
    grid = ddafs.GridBelief(bounds, spacing, rect, R)
    centers = ref.grid_nodes(bounds, spacing)[4]
    rho = rect.bounding_radius
    prob = np.full(len(centers), 1.0 / len(centers))
    start, end = (0.45, 0.0), (0.45, 0.37)
    grid.update(ddafs.Sweep(start, end, R), ddafs.Contact((0.45, 0.375), (0.0, -1.0)))
    prob = ref.grid_update(prob, centers, rho, start, end, R, contact=True)
    got = np.asarray(grid.probabilities)
    np.testing.assert_allclose(got, prob, rtol=1e-9, atol=1e-15)
    # every node now lies within rho + r of the contact
    support = got > 0.0
    dist = np.hypot(centers[:, 0] - end[0], centers[:, 1] - end[1])
    assert np.all(dist[support] < rho + R)
    assert np.count_nonzero(support) > 50
    _check_summaries(ref, grid, centers, prob)
    # a further sweep without contact keeps matching
    grid.update(ddafs.Sweep((0.3, 0.5), (0.6, 0.5), R))
    prob = ref.grid_update(prob, centers, rho, (0.3, 0.5), (0.6, 0.5), R, contact=False)
    np.testing.assert_allclose(np.asarray(grid.probabilities), prob, rtol=1e-9, atol=1e-15)


def test_grid_contact_position_and_normal_do_not_matter_in_s1(rect):
    sweep = ddafs.Sweep((0.45, 0.0), (0.45, 0.37), R)
    a = ddafs.GridBelief((0.0, 0.0, 1.0, 1.0), 0.02, rect, R)
    b = ddafs.GridBelief((0.0, 0.0, 1.0, 1.0), 0.02, rect, R)
    c = ddafs.GridBelief((0.0, 0.0, 1.0, 1.0), 0.02, rect, R)
    a.update(sweep, ddafs.Contact((0.45, 0.375), (0.0, -1.0)))
    b.update(sweep, ddafs.Contact((0.9, 0.9)))
    c.update(sweep)
    np.testing.assert_array_equal(np.asarray(a.probabilities), np.asarray(b.probabilities))
    assert not np.allclose(np.asarray(a.probabilities), np.asarray(c.probabilities))


def test_grid_update_for_a_polygon_uses_its_bounding_radius(ref, pentagon, pentagon_verts):
    assert 0.03 < ref.min_width(pentagon_verts)
    bounds, spacing = (-0.5, -0.5, 0.5, 0.5), 0.03
    grid = ddafs.GridBelief(bounds, spacing, pentagon, R)
    centers = ref.grid_nodes(bounds, spacing)[4]
    rho = float(np.max(np.hypot(pentagon_verts[:, 0], pentagon_verts[:, 1])))
    prob = np.full(len(centers), 1.0 / len(centers))
    for (start, end), contact in [(((-0.5, 0.0), (0.5, 0.1)), False), (((0.0, -0.5), (0.02, -0.1)), True)]:
        grid.update(ddafs.Sweep(start, end, R), ddafs.Contact(end) if contact else None)
        prob = ref.grid_update(prob, centers, rho, start, end, R, contact=contact)
    np.testing.assert_allclose(np.asarray(grid.probabilities), prob, rtol=1e-9, atol=1e-15)


def test_grid_lut_model_uses_the_tabulated_alpha(ref, rect):
    bounds, spacing = (0.0, 0.0, 1.0, 1.0), 0.025
    grid = ddafs.GridBelief(bounds, spacing, rect, R, model="lut")
    linear = ddafs.GridBelief(bounds, spacing, rect, R)
    centers = np.asarray(grid.centers)
    prob = np.full(len(centers), 1.0 / len(centers))
    s1 = ddafs.Sweep((0.2, 0.0), (0.2, 1.0), R)
    grid.update(s1)
    linear.update(s1)
    prob = prob * (1.0 - ddafs.depth_alpha(rect, s1, centers, model="lut"))
    prob /= prob.sum()
    np.testing.assert_allclose(np.asarray(grid.probabilities), prob, rtol=1e-9, atol=1e-15)
    s2 = ddafs.Sweep((0.0, 0.6), (0.5, 0.6), R)
    grid.update(s2, ddafs.Contact((0.505, 0.6)))
    at_f = ddafs.Sweep(s2.end, s2.end, R)
    prob = prob * (1.0 - ddafs.depth_alpha(rect, s2, centers, model="lut"))
    prob = prob * ddafs.depth_alpha(rect, at_f, centers, model="lut")
    prob /= prob.sum()
    np.testing.assert_allclose(np.asarray(grid.probabilities), prob, rtol=1e-9, atol=1e-15)
    # and it is a different model from the linear one
    assert not np.allclose(np.asarray(grid.probabilities), np.asarray(linear.probabilities), rtol=1e-3)


def test_grid_sweep_outside_the_table_changes_nothing(rect):
    grid = ddafs.GridBelief((0.0, 0.0, 1.0, 1.0), 0.05, rect, R)
    before = np.array(grid.probabilities, copy=True)
    grid.update(ddafs.Sweep((3.0, 3.0), (4.0, 3.0), R))
    np.testing.assert_allclose(np.asarray(grid.probabilities), before, rtol=1e-12)


def test_grid_probabilities_are_a_snapshot_or_read_only(rect):
    """Writing into the returned array must not corrupt the belief."""
    grid = ddafs.GridBelief((0.0, 0.0, 1.0, 1.0), 0.05, rect, R)
    p = np.asarray(grid.probabilities)
    try:
        p[0] = 0.5
    except ValueError:
        pass  # a read-only view is fine
    fresh = np.asarray(grid.probabilities)
    assert fresh[0] == pytest.approx(1.0 / 400, rel=1e-12)
    assert fresh.sum() == pytest.approx(1.0, abs=1e-12)
