"""Shapes and inputs: Rectangle, ConvexPolygon, Sweep, Contact."""

from __future__ import annotations

import math

import numpy as np
import pytest

import ddafs


def test_package_exports_exactly_the_documented_names():
    expected = {
        "TaskSpec",
        "GuardedSweep",
        "Localizer",
        "Scenario",
        "Episode",
        "SweepRecord",
        "run_episode",
        "read_episode",
        "replay_log",
        "plot_episode",
        "DdafsError",
        "Rectangle",
        "ConvexPolygon",
        "Mesh",
        "Sweep",
        "Sweep3",
        "Contact",
        "Contact3",
        "GuardedSweep3",
        "penetration_depth",
        "intersected_area",
        "max_sweepable_area",
        "no_contact_likelihood",
        "contact_likelihood",
        "depth_alpha",
        "GridBelief",
        "ParticleBelief",
        "expected_information_gain",
        "reward_terms",
        "face_candidates",
        "motion_cost",
        "WrenchContact",
        "contact_from_wrench",
        "judge_stop_profile",
        "DEFAULT_LINE_DISTANCE_NOISE",
        "DEFAULT_LINE_DISTANCE_RATIO",
        "MAX_NORMAL_ALONG_TRAVEL",
        "__version__",
        # python/ddafs/campaign.py
        "campaign",
        "CampaignCell",
        "CampaignResult",
        "CampaignError",
        # python/ddafs/decoupling.py
        "decoupling",
        "decoupling_rows",
    }
    assert set(ddafs.__all__) == expected
    assert len(ddafs.__all__) == len(expected)
    for name in expected:
        assert hasattr(ddafs, name), name
    assert isinstance(ddafs.__version__, str) and ddafs.__version__[0].isdigit()
    assert ddafs.__version__ == ddafs._ddafs.__version__


def test_error_is_a_value_error():
    assert issubclass(ddafs.DdafsError, ValueError)


# --------------------------------------------------------------------------- Rectangle


def test_rectangle_attributes(ref):
    r = ddafs.Rectangle(0.25, 0.15)
    assert r.length == 0.25
    assert r.width == 0.15
    assert r.bounding_radius == pytest.approx(math.hypot(0.125, 0.075), rel=1e-14)
    assert r.area == pytest.approx(0.25 * 0.15, rel=1e-14)
    assert r.short_side == pytest.approx(0.15, rel=1e-14)
    assert r.symmetry == 2


def test_rectangle_is_a_convex_polygon():
    r = ddafs.Rectangle(0.25, 0.15)
    assert isinstance(r, ddafs.ConvexPolygon)


def test_rectangle_vertices_are_the_corners_counter_clockwise(ref):
    r = ddafs.Rectangle(0.4, 0.1)
    v = np.asarray(r.vertices)
    assert v.shape == (4, 2)
    assert v.dtype == np.float64
    assert ref.shoelace(v) > 0.0
    assert ref.same_cycle(v, ref.rect_vertices(0.4, 0.1))
    # side `length` along local x, `width` along local y
    assert np.ptp(v[:, 0]) == pytest.approx(0.4, rel=1e-14)
    assert np.ptp(v[:, 1]) == pytest.approx(0.1, rel=1e-14)


def test_rectangle_short_side_when_width_exceeds_length():
    r = ddafs.Rectangle(0.1, 0.3)
    assert r.short_side == pytest.approx(0.1, rel=1e-14)
    assert r.bounding_radius == pytest.approx(math.hypot(0.05, 0.15), rel=1e-14)


def test_square_has_fourfold_symmetry():
    assert ddafs.Rectangle(0.2, 0.2).symmetry == 4


# --------------------------------------------------------------------------- ConvexPolygon


def test_polygon_from_counter_clockwise_vertices(ref, pentagon_verts):
    p = ddafs.ConvexPolygon(pentagon_verts)
    v = np.asarray(p.vertices)
    assert v.shape == (5, 2)
    assert ref.same_cycle(v, pentagon_verts)
    assert p.area == pytest.approx(ref.shoelace(pentagon_verts), rel=1e-12)
    radius = float(np.max(np.hypot(pentagon_verts[:, 0], pentagon_verts[:, 1])))
    assert p.bounding_radius == pytest.approx(radius, rel=1e-14)
    assert p.short_side == pytest.approx(ref.min_width(pentagon_verts), rel=1e-12)
    assert p.symmetry == 1


def test_polygon_from_clockwise_vertices_is_stored_counter_clockwise(ref, pentagon_verts):
    cw = pentagon_verts[::-1].copy()
    assert ref.shoelace(cw) < 0.0
    p = ddafs.ConvexPolygon(cw)
    v = np.asarray(p.vertices)
    assert ref.shoelace(v) > 0.0
    assert ref.same_cycle(v, pentagon_verts)
    assert p.area == pytest.approx(-ref.shoelace(cw), rel=1e-12)


def test_polygon_accepts_a_list_of_pairs(ref):
    tri = [(0.0, 0.0), (0.3, 0.0), (0.0, 0.1)]
    p = ddafs.ConvexPolygon(tri)
    assert p.area == pytest.approx(0.015, rel=1e-12)


def test_polygon_reference_point_need_not_be_the_centroid(ref, triangle_verts):
    p = ddafs.ConvexPolygon(triangle_verts)
    radius = float(np.max(np.hypot(triangle_verts[:, 0], triangle_verts[:, 1])))
    assert p.bounding_radius == pytest.approx(radius, rel=1e-14)
    # shifting the vertices changes the bounding radius but not the area or width
    shifted = triangle_verts + np.array([0.02, 0.01])
    q = ddafs.ConvexPolygon(shifted)
    shifted_radius = float(np.max(np.hypot(shifted[:, 0], shifted[:, 1])))
    assert q.bounding_radius == pytest.approx(shifted_radius, rel=1e-14)
    assert q.bounding_radius != pytest.approx(p.bounding_radius, rel=1e-3)
    assert q.area == pytest.approx(p.area, rel=1e-12)
    assert q.short_side == pytest.approx(p.short_side, rel=1e-12)


@pytest.mark.parametrize(
    ("n", "center", "expected"),
    [
        (3, (0.0, 0.0), 3),
        (4, (0.0, 0.0), 4),
        (6, (0.0, 0.0), 6),
        (6, (0.01, 0.0), 1),  # same hexagon, reference point off the centre
    ],
)
def test_polygon_symmetry_about_the_origin(ref, n, center, expected):
    v = ref.regular_polygon(n, 0.1, phase=0.3, center=center)
    assert ddafs.ConvexPolygon(v).symmetry == expected


def test_polygon_short_side_of_an_equilateral_triangle(ref):
    v = ref.regular_polygon(3, 0.1, phase=math.pi / 2)
    p = ddafs.ConvexPolygon(v)
    assert p.short_side == pytest.approx(0.15, rel=1e-12)  # height = 1.5 * circumradius
    assert p.area == pytest.approx(3 * math.sqrt(3) / 4 * 0.1**2, rel=1e-12)


# --------------------------------------------------------------------------- Sweep


def test_sweep_attributes():
    s = ddafs.Sweep((0.1, 0.2), (0.4, 0.6), 0.005)
    assert s.start == (0.1, 0.2)
    assert s.end == (0.4, 0.6)
    assert isinstance(s.start, tuple) and isinstance(s.end, tuple)
    assert s.radius == 0.005
    assert s.length == pytest.approx(0.5, rel=1e-14)


def test_sweep_may_be_a_disc():
    s = ddafs.Sweep((0.3, -0.2), (0.3, -0.2), 0.01)
    assert s.length == 0.0
    assert s.start == s.end == (0.3, -0.2)


def test_sweep_accepts_numpy_points():
    s = ddafs.Sweep(np.array([0.0, 1.0]), np.array([2.0, 1.0]), 0.5)
    assert s.start == (0.0, 1.0)
    assert s.end == (2.0, 1.0)
    assert s.length == 2.0


# --------------------------------------------------------------------------- Contact


def test_contact_normal_is_normalised():
    c = ddafs.Contact((0.5, 0.25), (3.0, 4.0))
    assert c.point == (0.5, 0.25)
    nx, ny = c.normal
    assert nx == pytest.approx(0.6, abs=1e-15)
    assert ny == pytest.approx(0.8, abs=1e-15)
    assert math.hypot(nx, ny) == pytest.approx(1.0, abs=1e-15)


def test_contact_without_normal():
    c = ddafs.Contact((0.5, 0.25))
    assert c.point == (0.5, 0.25)
    assert c.normal is None
    c2 = ddafs.Contact((0.5, 0.25), None)
    assert c2.normal is None
