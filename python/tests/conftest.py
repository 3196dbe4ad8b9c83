"""Shared fixtures and plain-numpy reference formulas for the ddafs binding tests.

Every formula here is written from the paper (Sections IV-V) and the issue text, with
numpy only: nothing in this file calls ddafs, so the tests compare the Rust kernels with an
independent computation.  The fixture ``ref`` hands the formulas to the tests.
"""

from __future__ import annotations

import math
import types
from typing import Optional, Sequence, Tuple

import numpy as np
import pytest

import ddafs

TAU = 2.0 * math.pi

# The paper's object: a 25 cm x 15 cm rectangle.
RECT_LENGTH = 0.25
RECT_WIDTH = 0.15
TIP_RADIUS = 0.005


# --------------------------------------------------------------------------- polygons


def shoelace(vertices: np.ndarray) -> float:
    """Signed area of a polygon (positive when counter-clockwise)."""
    v = np.asarray(vertices, dtype=float)
    x, y = v[:, 0], v[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def min_width(vertices: np.ndarray) -> float:
    """Minimum width of a convex polygon: for a convex polygon the narrowest strip that holds
    it has one side flush with an edge, so take the smallest, over edges, of the largest
    distance of a vertex from that edge's line."""
    v = np.asarray(vertices, dtype=float)
    best = math.inf
    for i in range(len(v)):
        a, b = v[i], v[(i + 1) % len(v)]
        e = b - a
        n = np.array([-e[1], e[0]]) / math.hypot(e[0], e[1])
        best = min(best, float(np.max(np.abs((v - a) @ n))))
    return best


def same_cycle(a: np.ndarray, b: np.ndarray, tol: float = 1e-12) -> bool:
    """True when the vertex lists a and b are the same cyclic sequence (same orientation)."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    if a.shape != b.shape:
        return False
    return any(np.allclose(np.roll(a, k, axis=0), b, rtol=0.0, atol=tol) for k in range(len(a)))


def rotation(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


def place(vertices: np.ndarray, pose: Sequence[float]) -> np.ndarray:
    """Vertices of the object frame expressed in the table frame for pose (x, y, yaw)."""
    x, y, yaw = pose
    return np.asarray(vertices, dtype=float) @ rotation(yaw).T + np.array([x, y])


def regular_polygon(n: int, radius: float, phase: float = 0.0, center=(0.0, 0.0)) -> np.ndarray:
    k = np.arange(n)
    ang = phase + TAU * k / n
    return np.column_stack([center[0] + radius * np.cos(ang), center[1] + radius * np.sin(ang)])


def rect_vertices(length: float, width: float) -> np.ndarray:
    hl, hw = 0.5 * length, 0.5 * width
    return np.array([[-hl, -hw], [hl, -hw], [hl, hw], [-hl, hw]])


def point_in_convex(points: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """Boolean mask of points inside (or on) a counter-clockwise convex polygon."""
    p = np.asarray(points, dtype=float)
    v = np.asarray(vertices, dtype=float)
    inside = np.ones(len(p), dtype=bool)
    for i in range(len(v)):
        a, b = v[i], v[(i + 1) % len(v)]
        cross = (b[0] - a[0]) * (p[:, 1] - a[1]) - (b[1] - a[1]) * (p[:, 0] - a[0])
        inside &= cross >= 0.0
    return inside


def support(vertices: np.ndarray, gamma: np.ndarray) -> np.ndarray:
    """Support function h(gamma) = max_v v . (cos gamma, sin gamma)."""
    v = np.asarray(vertices, dtype=float)
    dirs = np.column_stack([np.cos(gamma), np.sin(gamma)])
    return np.max(dirs @ v.T, axis=1)


# --------------------------------------------------------------------------- distances


def point_segment_distance(points, a, b) -> np.ndarray:
    """Euclidean distance of each point (N, 2) from the segment a-b (a == b allowed)."""
    p = np.atleast_2d(np.asarray(points, dtype=float))
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    ab = b - a
    denom = float(ab @ ab)
    if denom == 0.0:
        t = np.zeros(len(p))
    else:
        t = np.clip(((p - a) @ ab) / denom, 0.0, 1.0)
    closest = a + t[:, None] * ab
    return np.hypot(p[:, 0] - closest[:, 0], p[:, 1] - closest[:, 1])


def penetration_depth(rho: float, start, end, radius: float, centers) -> np.ndarray:
    """Eq. 5-9: d = clamp(rho + r - dist(c, SF), 0, rho)."""
    dist = point_segment_distance(centers, start, end)
    return np.clip(rho + radius - dist, 0.0, rho)


def points_polygon_distance(points, vertices) -> np.ndarray:
    """Distance of each point (N, 2) from a counter-clockwise convex polygon (0 inside)."""
    p = np.atleast_2d(np.asarray(points, dtype=float))
    v = np.asarray(vertices, dtype=float)
    d = np.min([point_segment_distance(p, v[i], v[(i + 1) % len(v)]) for i in range(len(v))], axis=0)
    return np.where(point_in_convex(p, v), 0.0, d)


def point_polygon_distance(point, vertices) -> float:
    """Distance of a point from a counter-clockwise convex polygon (0 inside)."""
    return float(points_polygon_distance(np.asarray(point, dtype=float)[None, :], vertices)[0])


def closest_boundary_point(point, vertices) -> np.ndarray:
    """The point of the polygon's boundary nearest to ``point``."""
    p = np.asarray(point, dtype=float)
    v = np.asarray(vertices, dtype=float)
    best, best_d = None, math.inf
    for i in range(len(v)):
        a, b = v[i], v[(i + 1) % len(v)]
        ab = b - a
        t = min(max(float((p - a) @ ab) / float(ab @ ab), 0.0), 1.0)
        q = a + t * ab
        d = math.hypot(*(p - q))
        if d < best_d:
            best, best_d = q, d
    return np.asarray(best)


# --------------------------------------------------------------------------- exact area


def _clip_halfplane(poly: np.ndarray, n: np.ndarray, c: float) -> np.ndarray:
    """Sutherland-Hodgman: keep the part of a convex polygon with n . p <= c."""
    out = []
    m = len(poly)
    for i in range(m):
        p, q = poly[i], poly[(i + 1) % m]
        fp, fq = float(n @ p) - c, float(n @ q) - c
        if fp <= 0.0:
            out.append(p)
        if (fp < 0.0 < fq) or (fq < 0.0 < fp):
            out.append(p + (fp / (fp - fq)) * (q - p))
    return np.array(out, dtype=float).reshape(-1, 2)


def _cross(a, b) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


def _edge_disc_area(a: np.ndarray, b: np.ndarray, r: float) -> float:
    """Signed area of (triangle (0, a, b)) intersected with the disc of radius r at 0.

    The edge is split where it crosses the circle; a piece inside the disc contributes its
    triangle, a piece outside contributes the circular sector it subtends."""
    d = b - a
    qa = float(d @ d)
    qb = 2.0 * float(a @ d)
    qc = float(a @ a) - r * r
    ts = [0.0]
    if qa > 0.0:
        disc = qb * qb - 4.0 * qa * qc
        if disc > 0.0:
            s = math.sqrt(disc)
            for t in sorted(((-qb - s) / (2.0 * qa), (-qb + s) / (2.0 * qa))):
                if 0.0 < t < 1.0:
                    ts.append(t)
    ts.append(1.0)
    total = 0.0
    for t0, t1 in zip(ts[:-1], ts[1:]):
        p0, p1 = a + t0 * d, a + t1 * d
        mid = a + 0.5 * (t0 + t1) * d
        if float(mid @ mid) <= r * r:
            total += 0.5 * _cross(p0, p1)
        else:
            total += 0.5 * r * r * math.atan2(_cross(p0, p1), float(p0 @ p1))
    return total


def disc_polygon_area(poly: np.ndarray, center, r: float) -> float:
    """Exact area of a counter-clockwise polygon intersected with a disc."""
    if len(poly) < 3:
        return 0.0
    c = np.asarray(center, dtype=float)
    rel = np.asarray(poly, dtype=float) - c
    return float(sum(_edge_disc_area(rel[i], rel[(i + 1) % len(rel)], r) for i in range(len(rel))))


def capsule_polygon_area(poly, start, end, r: float) -> float:
    """Exact area of (capsule of radius r around segment start-end) intersected with a
    counter-clockwise convex polygon.

    The capsule is cut into three disjoint pieces: the rectangle along the segment, and the
    two half discs beyond its ends. The rectangle piece is polygon clipping; each half disc is
    a half-plane clip followed by the exact disc-polygon area (circular arcs, not polygons)."""
    poly = np.asarray(poly, dtype=float)
    s = np.asarray(start, dtype=float)
    f = np.asarray(end, dtype=float)
    seg = f - s
    length = math.hypot(seg[0], seg[1])
    u = seg / length if length > 0.0 else np.array([1.0, 0.0])
    v = np.array([-u[1], u[0]])
    total = 0.0
    if length > 0.0:
        q = poly
        for n, c in ((-u, -float(u @ s)), (u, float(u @ f)), (v, float(v @ s) + r), (-v, -float(v @ s) + r)):
            q = _clip_halfplane(q, n, c)
            if len(q) < 3:
                break
        if len(q) >= 3:
            total += shoelace(q)
    cap_f = _clip_halfplane(poly, -u, -float(u @ f))  # (p - F) . u >= 0
    total += disc_polygon_area(cap_f, f, r)
    cap_s = _clip_halfplane(poly, u, float(u @ s))  # (p - S) . u <= 0
    total += disc_polygon_area(cap_s, s, r)
    return total


def capsule_area(length: float, r: float) -> float:
    return 2.0 * r * length + math.pi * r * r


def grid_capsule_polygon_area(poly, start, end, r: float, h: float, offset=(0.3183, 0.2718)) -> float:
    """Cell-count estimate of the same area: cells of side h, a cell counts when its
    (shifted) sample point lies in both sets. Used as a second, brute-force opinion."""
    poly = np.asarray(poly, dtype=float)
    lo = poly.min(axis=0)
    hi = poly.max(axis=0)
    xs = np.arange(lo[0] + offset[0] * h, hi[0], h)
    ys = np.arange(lo[1] + offset[1] * h, hi[1], h)
    gx, gy = np.meshgrid(xs, ys)
    pts = np.column_stack([gx.ravel(), gy.ravel()])
    inside = point_in_convex(pts, poly)
    pts = pts[inside]
    near = point_segment_distance(pts, start, end) <= r
    return float(np.count_nonzero(near)) * h * h


# --------------------------------------------------------------------------- likelihoods


def gauss(x, sigma: float):
    return np.exp(-0.5 * (np.asarray(x) / sigma) ** 2) / (math.sqrt(TAU) * sigma)


def contact_likelihood(vertices, poses, point, normal: Optional[Tuple[float, float]], sigma_p, sigma_n):
    """Eq. 14-15: for each pose, max over faces of N(dist to face segment) * N(normal angle)."""
    verts = np.asarray(vertices, dtype=float)
    p = np.asarray(point, dtype=float)
    out = np.empty(len(poses))
    nc = None
    if normal is not None:
        nc = np.asarray(normal, dtype=float)
        nc = nc / math.hypot(nc[0], nc[1])
    for k, pose in enumerate(np.asarray(poses, dtype=float)):
        w = place(verts, pose)
        best = 0.0
        for i in range(len(w)):
            a, b = w[i], w[(i + 1) % len(w)]
            dc = point_segment_distance(p, a, b)[0]
            val = float(gauss(dc, sigma_p))
            if nc is not None:
                e = b - a
                nf = np.array([e[1], -e[0]]) / math.hypot(e[0], e[1])  # outward for CCW
                ang = abs(math.atan2(_cross(nc, nf), float(nc @ nf)))
                val *= float(gauss(ang, sigma_n))
            best = max(best, val)
        out[k] = best
    return out


def lut_alpha(vertices, rho: float, depths, samples: int = 200_000) -> np.ndarray:
    """Eq. 8: P(C | d) = fraction of yaw angles for which the object's support function in
    the direction of the sweep exceeds rho - d (uniform yaw, midpoint rule)."""
    gamma = (np.arange(samples) + 0.5) * (TAU / samples)
    h = support(vertices, gamma)
    d = np.atleast_1d(np.asarray(depths, dtype=float))
    return np.array([np.count_nonzero(h > rho - di) / samples for di in d])


# --------------------------------------------------------------------------- grid


def grid_nodes(bounds, spacing):
    x0, y0, x1, y1 = bounds
    nx = math.ceil((x1 - x0) / spacing)
    ny = math.ceil((y1 - y0) / spacing)
    dx = (x1 - x0) / nx
    dy = (y1 - y0) / ny
    xs = x0 + (np.arange(nx) + 0.5) * dx
    ys = y0 + (np.arange(ny) + 0.5) * dy
    gx, gy = np.meshgrid(xs, ys)  # gx varies along axis 1: x fastest in ravel()
    return nx, ny, dx, dy, np.column_stack([gx.ravel(), gy.ravel()])


def grid_update(prob, centers, rho, start, end, radius, contact: bool):
    """Eq. 6 over the sweep, and Eq. 7 at F for a sweep that ended in contact, alpha = d/rho."""
    d = penetration_depth(rho, start, end, radius, centers)
    w = prob * (1.0 - d / rho)
    if contact:
        d_f = penetration_depth(rho, end, end, radius, centers)
        w = w * (d_f / rho)
    return w / w.sum()


def entropy(p) -> float:
    p = np.asarray(p, dtype=float)
    nz = p[p > 0.0]
    return float(-np.sum(nz * np.log(nz)))


def weighted_mean_cov(points, weights):
    w = np.asarray(weights, dtype=float)
    w = w / w.sum()
    x = np.asarray(points, dtype=float)
    m = w @ x
    dev = x - m
    return m, (dev * w[:, None]).T @ dev


def wrap_angle(a, period: float = TAU):
    """Map angles to [-period/2, period/2)."""
    return (np.asarray(a) + 0.5 * period) % period - 0.5 * period


def circular_mean(angles, weights, symmetry: int = 1) -> float:
    """Weighted mean of angles modulo 2 pi / symmetry, in [0, 2 pi / symmetry)."""
    a = symmetry * np.asarray(angles, dtype=float)
    w = np.asarray(weights, dtype=float)
    m = math.atan2(float(w @ np.sin(a)), float(w @ np.cos(a))) / symmetry
    return m % (TAU / symmetry)


def sort_particles(poses, weights):
    """Sort particles lexicographically by (x, y, yaw) so that two beliefs can be compared
    without assuming that pruning keeps the order."""
    poses = np.asarray(poses)
    order = np.lexsort((poses[:, 2], poses[:, 1], poses[:, 0]))
    return poses[order], np.asarray(weights)[order]


# --------------------------------------------------------------------------- scripted robot


def first_touch(start, end, vertices, radius: float):
    """Guarded motion of a disc of radius ``radius`` from start towards end against a convex
    polygon (table frame).  Returns (stop point, contact point, normal) or None when the disc
    reaches ``end`` without touching.  The normal points out of the object, to the tip."""
    s = np.asarray(start, dtype=float)
    e = np.asarray(end, dtype=float)
    length = math.hypot(*(e - s))
    n = max(2, int(math.ceil(length / 5e-4)) + 1)
    ts = np.linspace(0.0, 1.0, n)
    gap = points_polygon_distance(s + ts[:, None] * (e - s), vertices) - radius
    hit = np.nonzero(gap <= 0.0)[0]
    if len(hit) == 0:
        return None
    k = int(hit[0])
    if k == 0:
        raise AssertionError("the sweep starts inside the object")
    lo, hi = ts[k - 1], ts[k]
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        if point_polygon_distance(s + mid * (e - s), vertices) - radius > 0.0:
            lo = mid
        else:
            hi = mid
    stop = s + lo * (e - s)
    cp = closest_boundary_point(stop, vertices)
    normal = (stop - cp) / math.hypot(*(stop - cp))
    return stop, cp, normal


# --------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="session")
def ref() -> types.SimpleNamespace:
    """The numpy reference formulas, as one namespace."""
    return types.SimpleNamespace(
        TAU=TAU,
        shoelace=shoelace,
        min_width=min_width,
        same_cycle=same_cycle,
        rotation=rotation,
        place=place,
        regular_polygon=regular_polygon,
        rect_vertices=rect_vertices,
        point_in_convex=point_in_convex,
        support=support,
        point_segment_distance=point_segment_distance,
        penetration_depth=penetration_depth,
        point_polygon_distance=point_polygon_distance,
        closest_boundary_point=closest_boundary_point,
        capsule_polygon_area=capsule_polygon_area,
        disc_polygon_area=disc_polygon_area,
        capsule_area=capsule_area,
        grid_capsule_polygon_area=grid_capsule_polygon_area,
        gauss=gauss,
        contact_likelihood=contact_likelihood,
        lut_alpha=lut_alpha,
        grid_nodes=grid_nodes,
        grid_update=grid_update,
        entropy=entropy,
        weighted_mean_cov=weighted_mean_cov,
        wrap_angle=wrap_angle,
        circular_mean=circular_mean,
        sort_particles=sort_particles,
        first_touch=first_touch,
    )


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20240611)


@pytest.fixture
def rect() -> "ddafs.Rectangle":
    """The paper's 0.25 m x 0.15 m rectangle."""
    return ddafs.Rectangle(RECT_LENGTH, RECT_WIDTH)


@pytest.fixture
def rect_verts() -> np.ndarray:
    return rect_vertices(RECT_LENGTH, RECT_WIDTH)


@pytest.fixture
def triangle_verts() -> np.ndarray:
    """A generic convex polygon whose reference point (origin) is not its centroid."""
    return np.array([[-0.05, -0.04], [0.12, -0.02], [0.03, 0.09]])


@pytest.fixture
def triangle(triangle_verts) -> "ddafs.ConvexPolygon":
    return ddafs.ConvexPolygon(triangle_verts)


@pytest.fixture
def pentagon_verts() -> np.ndarray:
    """A generic convex pentagon (counter-clockwise), origin inside but off-centre."""
    return np.array([[-0.06, -0.05], [0.07, -0.06], [0.11, 0.02], [0.02, 0.08], [-0.07, 0.04]])


@pytest.fixture
def pentagon(pentagon_verts) -> "ddafs.ConvexPolygon":
    return ddafs.ConvexPolygon(pentagon_verts)
