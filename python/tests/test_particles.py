"""ParticleBelief (S2): construction, updates (Eq. 11-15), resampling, hand-off from the grid,
estimates, an end-to-end S1 -> S2 run, and thread-count determinism."""

from __future__ import annotations

import copy
import math
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import ddafs

R = 0.005  # tip radius
TAU = 2 * math.pi


def _expected_update(shape, poses, weights, sweep, contact, sigma_p, sigma_n):
    """The update as a composition of the ddafs kernels (each checked against numpy in
    test_models.py): w' ~ w * P(NC | A_int) [* P(C | pose)], zero-weight particles dropped."""
    w = np.asarray(weights) * ddafs.no_contact_likelihood(shape, sweep, poses)
    if contact is not None:
        w = w * ddafs.contact_likelihood(shape, poses, contact, sigma_p, sigma_n)
    keep = w > 0.0
    return poses[keep], w[keep] / w[keep].sum()


def _assert_same_particles(ref, belief, poses, weights):
    got_p, got_w = ref.sort_particles(np.asarray(belief.poses), np.asarray(belief.weights))
    want_p, want_w = ref.sort_particles(poses, weights)
    assert got_p.shape == want_p.shape
    np.testing.assert_array_equal(got_p, want_p)
    np.testing.assert_allclose(got_w, want_w, rtol=1e-9, atol=1e-300)


def _cluster(rng, n, center, sd):
    """Normal scatter around a pose; yaw wrapped to [0, 2 pi) so that stored poses compare
    bit for bit whether or not the belief normalises yaw."""
    poses = np.column_stack([rng.normal(center[k], sd[k], n) for k in range(3)])
    poses[:, 2] %= TAU
    return poses


# --------------------------------------------------------------------------- construction


def test_particles_default_to_uniform_weights(rng, rect):
    poses = np.column_stack([rng.uniform(0, 1, 50), rng.uniform(0, 1, 50), rng.uniform(0, TAU, 50)])
    pb = ddafs.ParticleBelief(rect, poses, R)
    assert len(pb) == 50
    p = np.asarray(pb.poses)
    assert p.shape == (50, 3) and p.dtype == np.float64
    np.testing.assert_array_equal(p, poses)
    w = np.asarray(pb.weights)
    assert w.shape == (50,) and w.dtype == np.float64
    np.testing.assert_allclose(w, np.full(50, 0.02), rtol=1e-12)
    assert pb.effective_sample_size() == pytest.approx(50.0, rel=1e-12)


def test_particles_given_weights_are_normalised(rng, rect):
    poses = np.column_stack([rng.uniform(0, 1, 4), rng.uniform(0, 1, 4), rng.uniform(0, TAU, 4)])
    raw = np.array([1.0, 2.0, 3.0, 4.0])
    pb = ddafs.ParticleBelief(rect, poses, R, weights=raw)
    np.testing.assert_allclose(np.asarray(pb.weights), raw / 10.0, rtol=1e-12)
    assert np.asarray(pb.weights).sum() == pytest.approx(1.0, abs=1e-12)
    assert pb.effective_sample_size() == pytest.approx(1.0 / np.sum((raw / 10.0) ** 2), rel=1e-12)


def test_particles_input_is_copied(rng, rect):
    poses = np.column_stack([rng.uniform(0, 1, 10), rng.uniform(0, 1, 10), rng.uniform(0, TAU, 10)])
    keep = poses.copy()
    pb = ddafs.ParticleBelief(rect, poses, R)
    poses[:] = 0.0
    np.testing.assert_array_equal(np.asarray(pb.poses), keep)


# --------------------------------------------------------------------------- update


def test_update_without_contact_matches_kernel_composition(ref, rng, rect):
    poses = _cluster(rng, 3000, (0.3, 0.3, math.pi), (0.08, 0.08, 1.5))
    weights = rng.uniform(0.5, 1.5, 3000)
    pb = ddafs.ParticleBelief(rect, poses, R, weights=weights)
    sweep = ddafs.Sweep((0.0, 0.25), (0.6, 0.4), R)
    pb.update(sweep)
    want_p, want_w = _expected_update(rect, poses, weights / weights.sum(), sweep, None, 0.005, math.radians(6))
    _assert_same_particles(ref, pb, want_p, want_w)
    assert np.all(np.asarray(pb.weights) > 0.0)
    assert np.asarray(pb.weights).sum() == pytest.approx(1.0, abs=1e-12)
    assert pb.effective_sample_size() < 0.99 * len(pb)  # the sweep carried information


@pytest.mark.parametrize("n", [4001, 7])
def test_free_sweep_log_likelihoods_equal_the_scalar_model_bit_for_bit(rng, rect, n):
    # The update evaluates a free sweep four particles at a time (the lanes whose object
    # reaches past an end of the sweep, and the tail, one at a time); the batch model is
    # the scalar kernel. They agree bit for bit, near the ends and along the middle.
    poses = np.column_stack([rng.uniform(0.0, 1.0, n), rng.uniform(0.25, 0.45, n), rng.uniform(0.0, TAU, n)])
    sweep = ddafs.Sweep((0.2, 0.35), (0.8, 0.3), R)
    pb = ddafs.ParticleBelief(rect, poses, R)
    pb.update(sweep)
    want = ddafs.no_contact_likelihood(rect, sweep, poses, log=True)
    assert np.all(np.isfinite(want)) and len(pb) == n
    got = np.asarray(pb.log_likelihoods)
    assert np.count_nonzero(want < 0.0) > n // 4
    np.testing.assert_array_equal(got.view(np.uint64), (want + 0.0).view(np.uint64))


@pytest.mark.parametrize("with_normal", [True, False])
def test_update_with_contact_matches_kernel_composition(ref, rng, rect, with_normal):
    sigma_p, sigma_n = 0.02, 0.3
    truth = np.array([0.4, 0.3, 0.5])
    rot = ref.rotation(truth[2])
    point = truth[:2] + rot @ np.array([0.03, 0.075])  # on the +y face
    normal = rot @ np.array([0.0, 1.0])
    start = point + 0.1 * normal
    stop = point + R * normal
    sweep = ddafs.Sweep(tuple(start), tuple(stop), R)
    contact = ddafs.Contact(tuple(point), tuple(normal) if with_normal else None)
    poses = _cluster(rng, 2000, truth, (0.03, 0.03, 0.4))
    pb = ddafs.ParticleBelief(rect, poses, R, sigma_p=sigma_p, sigma_n=sigma_n)
    pb.update(sweep, contact)
    want_p, want_w = _expected_update(rect, poses, np.full(2000, 1 / 2000), sweep, contact, sigma_p, sigma_n)
    _assert_same_particles(ref, pb, want_p, want_w)
    assert np.all(np.asarray(pb.weights) > 0.0)
    # the best particle explains the contact
    best = np.asarray(pb.poses)[int(np.argmax(pb.weights))]
    assert np.hypot(*(best[:2] - truth[:2])) < 0.05


def test_update_uses_the_default_sigmas(ref, rng, rect):
    truth = np.array([0.5, 0.5, 1.0])
    rot = ref.rotation(truth[2])
    point = truth[:2] + rot @ np.array([0.125, 0.02])  # on the +x face
    normal = rot @ np.array([1.0, 0.0])
    sweep = ddafs.Sweep(tuple(point + 0.05 * normal), tuple(point + R * normal), R)
    contact = ddafs.Contact(tuple(point), tuple(normal))
    poses = _cluster(rng, 500, truth, (0.01, 0.01, 0.05))
    pb = ddafs.ParticleBelief(rect, poses, R)
    pb.update(sweep, contact)
    want_p, want_w = _expected_update(rect, poses, np.full(500, 1 / 500), sweep, contact, 0.005, math.radians(6))
    _assert_same_particles(ref, pb, want_p, want_w)


def test_update_prunes_particles_the_sweep_rules_out(ref, rng, rect):
    """Particles that a wide sweep covers completely (A_int == A_max) get weight zero and are
    pruned; the others keep the kernel-composition weights."""
    covered = np.array([[0.1, 0.0, 0.3], [0.4, 0.01, 2.0], [0.25, -0.005, 5.0]])
    others = np.column_stack([rng.uniform(0.0, 0.5, 40), rng.uniform(0.2, 0.45, 40), rng.uniform(0, TAU, 40)])
    poses = np.vstack([others[:20], covered, others[20:]])
    wide = rect.bounding_radius + 0.02  # a tip that wide; the belief is built for it
    pb = ddafs.ParticleBelief(rect, poses, wide)
    sweep = ddafs.Sweep((0.0, 0.0), (0.5, 0.0), wide)
    pb.update(sweep)
    assert len(pb) == 40
    assert np.asarray(pb.poses).shape == (40, 3)
    want_p, want_w = _expected_update(rect, poses, np.full(43, 1 / 43), sweep, None, 0.005, math.radians(6))
    assert len(want_p) == 40
    _assert_same_particles(ref, pb, want_p, want_w)
    remaining = {tuple(p) for p in np.asarray(pb.poses)}
    assert not any(tuple(c) in remaining for c in covered)


def test_update_keeps_poses_unchanged(rng, rect):
    poses = _cluster(rng, 200, (0.5, 0.5, 1.0), (0.1, 0.1, 1.0))
    pb = ddafs.ParticleBelief(rect, poses, R)
    pb.update(ddafs.Sweep((3.0, 3.0), (3.5, 3.0), R))  # far away: no information
    np.testing.assert_array_equal(np.asarray(pb.poses), poses)
    np.testing.assert_allclose(np.asarray(pb.weights), np.full(200, 1 / 200), rtol=1e-12)


# --------------------------------------------------------------------------- resampling


def _heavy_and_light(rng):
    heavy = _cluster(rng, 10, (0.3, 0.4, 1.0), (0.003, 0.003, 0.01))
    light = np.column_stack([rng.uniform(0.6, 0.9, 190), rng.uniform(0.6, 0.9, 190), rng.uniform(0, TAU, 190)])
    poses = np.vstack([light[:100], heavy, light[100:]])
    weights = np.full(200, 1e-9)
    weights[100:110] = 1.0
    return poses, weights


def test_resample_draws_from_the_heavy_particles_with_jitter(ref, rng, rect):
    poses, weights = _heavy_and_light(rng)
    pb = ddafs.ParticleBelief(rect, poses, R, weights=weights)
    pb.resample(3)
    assert len(pb) == 200
    w = np.asarray(pb.weights)
    np.testing.assert_allclose(w, np.full(200, 1 / 200), rtol=1e-12)
    assert pb.effective_sample_size() == pytest.approx(200.0, rel=1e-9)
    p = np.asarray(pb.poses)
    assert np.all(np.hypot(p[:, 0] - 0.3, p[:, 1] - 0.4) < 0.05)
    assert np.all(np.abs(ref.wrap_angle(p[:, 2] - 1.0, math.pi)) < 0.3)
    # regularised: the new particles are not all exact copies of old ones
    old = {tuple(q) for q in poses}
    assert sum(tuple(q) not in old for q in p) > 100


def test_resample_follows_the_weights(rng, rect):
    """Two separated clusters holding 75 % and 25 % of the weight."""
    a = _cluster(rng, 200, (0.2, 0.2, 0.5), (0.01, 0.01, 0.05))
    b = _cluster(rng, 200, (0.8, 0.8, 2.0), (0.01, 0.01, 0.05))
    poses = np.vstack([a, b])
    weights = np.concatenate([np.full(200, 3.0), np.full(200, 1.0)])
    pb = ddafs.ParticleBelief(rect, poses, R, weights=weights)
    pb.resample(17)
    p = np.asarray(pb.poses)
    near_a = np.count_nonzero(p[:, 0] + p[:, 1] < 1.0)
    assert abs(near_a - 300) <= 30  # systematic resampling is within 1; the rest is jitter


def test_resample_is_deterministic_per_seed(rng, rect):
    poses, weights = _heavy_and_light(rng)
    a = ddafs.ParticleBelief(rect, poses, R, weights=weights)
    b = ddafs.ParticleBelief(rect, poses, R, weights=weights)
    c = ddafs.ParticleBelief(rect, poses, R, weights=weights)
    a.resample(42)
    b.resample(42)
    c.resample(43)
    np.testing.assert_array_equal(np.asarray(a.poses), np.asarray(b.poses))
    assert not np.array_equal(np.asarray(a.poses), np.asarray(c.poses))


def test_resample_to_a_chosen_count_recovers_pruned_particles(rng, rect):
    poses, weights = _heavy_and_light(rng)
    pb = ddafs.ParticleBelief(rect, poses, R, weights=weights)
    pb.resample(5, particles=1000)
    assert len(pb) == 1000
    np.testing.assert_allclose(np.asarray(pb.weights), np.full(1000, 1e-3), rtol=1e-12)
    p = np.asarray(pb.poses)
    assert np.all(np.hypot(p[:, 0] - 0.3, p[:, 1] - 0.4) < 0.05)
    with pytest.raises(ddafs.DdafsError, match="a particle belief needs at least one particle, got 0"):
        pb.resample(5, particles=0)
    assert len(pb) == 1000
    with pytest.raises(ddafs.DdafsError, match="jitter_scale"):
        pb.resample(5, jitter_scale=-1.0)


def test_resample_with_kld_adapts_the_count_to_the_spread(rng, rect):
    # A cloud within one 5 mm x 5 deg bin: KLD keeps the floor; a wide one keeps the cap.
    thin = np.column_stack([0.5 + 1e-4 * rng.random(3000), np.full(3000, 0.5), np.full(3000, 0.01)])
    pb = ddafs.ParticleBelief(rect, thin, R)
    pb.resample(3, particles=3000, kld={"min_count": 100})
    assert len(pb) == 100
    wide = np.column_stack([0.2 + 0.6 * rng.random(3000), 0.2 + 0.6 * rng.random(3000), 6.28 * rng.random(3000)])
    pw = ddafs.ParticleBelief(rect, wide, R)
    pw.resample(3, particles=3000, kld={})
    assert len(pw) == 3000
    # Without kld, the fixed count; the same seed gives the same particles.
    pf = ddafs.ParticleBelief(rect, thin, R)
    pf.resample(3, particles=3000)
    assert len(pf) == 3000
    again = ddafs.ParticleBelief(rect, thin, R)
    again.resample(3, particles=3000, kld={"min_count": 100})
    np.testing.assert_array_equal(np.asarray(again.poses), np.asarray(pb.poses))
    with pytest.raises(ddafs.DdafsError, match="kld.epsilon"):
        pb.resample(3, kld={"epsilon": 0.0})
    with pytest.raises(ddafs.DdafsError, match="kld.min_count"):
        pb.resample(3, kld={"min_count": 0})
    with pytest.raises(ddafs.DdafsError, match="kld.min_count"):
        pb.resample(3, kld={"min_count": 10**8})
    with pytest.raises(ddafs.DdafsError, match="unknown field"):
        pb.resample(3, kld={"epsilom": 0.1})
    assert len(pb) == 100
    # A floor above the cap keeps the cap: the fixed count, bit for bit.
    a, b = copy.deepcopy(pb), copy.deepcopy(pb)
    a.resample(4, particles=50, kld={"min_count": 100})
    b.resample(4, particles=50)
    assert len(a) == 50 and np.array_equal(a.poses, b.poses)


# --------------------------------------------------------------------------- hand-off from S1


def _half_ruled_out_grid(rect):
    """A 1 m table with 5 cm cells; sweeps straight through every node column left of
    x = 0.5 rule those cells out exactly (alpha = 1 on the path)."""
    grid = ddafs.GridBelief((0.0, 0.0, 1.0, 1.0), 0.05, rect, R)
    for x in 0.025 + 0.05 * np.arange(10):
        grid.update(ddafs.Sweep((float(x), -0.1), (float(x), 1.1), R))
    p = np.asarray(grid.probabilities)
    c = np.asarray(grid.centers)
    assert np.all(p[c[:, 0] < 0.5] == 0.0)
    assert np.all(p[c[:, 0] > 0.5] > 0.0)
    return grid


def test_from_grid_draws_from_the_grid_posterior(rect):
    grid = _half_ruled_out_grid(rect)
    n = 4000
    pb = ddafs.ParticleBelief.from_grid(grid, n, 11)
    assert len(pb) == n
    np.testing.assert_allclose(np.asarray(pb.weights), np.full(n, 1 / n), rtol=1e-12)
    p = np.asarray(pb.poses)
    assert p.shape == (n, 3)
    assert np.all((p[:, 0] >= 0.0) & (p[:, 0] <= 1.0) & (p[:, 1] >= 0.0) & (p[:, 1] <= 1.0))
    assert np.all(p[:, 0] >= 0.5 - 0.025)  # none in the ruled-out half (beyond half a cell)
    assert np.all((p[:, 2] >= 0.0) & (p[:, 2] < TAU))
    # column frequencies follow the grid marginal (binomial, 5 sigma)
    prob = np.asarray(grid.probabilities).reshape(grid.ny, grid.nx).sum(axis=0)
    counts = np.bincount(np.clip((p[:, 0] / 0.05).astype(int), 0, grid.nx - 1), minlength=grid.nx)
    sd = np.sqrt(n * prob * (1 - prob))
    assert np.all(np.abs(counts - n * prob) <= 5 * sd + 1)
    assert prob[10] < 0.6 * prob[15]  # the partly swept column is genuinely different
    # yaw uniform over [0, 2 pi): quadrant counts
    quad = np.bincount((p[:, 2] // (math.pi / 2)).astype(int), minlength=4)
    assert len(quad) == 4
    assert np.all(np.abs(quad - n / 4) <= 5 * math.sqrt(n * 0.25 * 0.75))


def test_from_grid_is_deterministic_per_seed(rect):
    grid = _half_ruled_out_grid(rect)
    a = ddafs.ParticleBelief.from_grid(grid, 500, 5)
    b = ddafs.ParticleBelief.from_grid(grid, 500, 5)
    c = ddafs.ParticleBelief.from_grid(grid, 500, 6)
    np.testing.assert_array_equal(np.asarray(a.poses), np.asarray(b.poses))
    assert not np.array_equal(np.asarray(a.poses), np.asarray(c.poses))


# --------------------------------------------------------------------------- estimates


def test_estimate_is_the_weighted_mean(ref, rng, rect):
    poses = _cluster(rng, 300, (0.42, 0.61, 1.2), (0.02, 0.03, 0.03))
    weights = rng.uniform(0.1, 1.0, 300)
    pb = ddafs.ParticleBelief(rect, poses, R, weights=weights)
    x, y, yaw = pb.estimate()
    w = weights / weights.sum()
    assert x == pytest.approx(float(w @ poses[:, 0]), rel=1e-9)
    assert y == pytest.approx(float(w @ poses[:, 1]), rel=1e-9)
    assert yaw == pytest.approx(ref.circular_mean(poses[:, 2], w, symmetry=2), abs=1e-4)
    assert 0.0 <= yaw < math.pi


def test_estimate_yaw_is_taken_modulo_the_symmetry(rect):
    poses = np.array([[0.0, 0.0, 0.1], [0.2, 0.4, 0.1 + math.pi]])
    x, y, yaw = ddafs.ParticleBelief(rect, poses, R).estimate()
    assert (x, y) == pytest.approx((0.1, 0.2), abs=1e-12)
    assert yaw == pytest.approx(0.1, abs=1e-9)
    # a square is pi/2-symmetric
    square = ddafs.Rectangle(0.2, 0.2)
    poses = np.array([[0.0, 0.0, 0.3], [0.0, 0.0, 0.3 + math.pi / 2], [0.0, 0.0, 0.3 + 1.5 * math.pi]])
    yaw = ddafs.ParticleBelief(square, poses, R).estimate()[2]
    assert yaw == pytest.approx(0.3, abs=1e-9)
    assert 0.0 <= yaw < math.pi / 2


def test_estimate_yaw_across_the_wrap(ref, rect):
    """yaws just below pi and just above 0 are neighbours for a pi-symmetric object."""
    poses = np.array([[0.0, 0.0, math.pi - 0.05], [0.0, 0.0, 0.03], [0.0, 0.0, 0.03 + math.pi]])
    yaw = ddafs.ParticleBelief(rect, poses, R).estimate()[2]
    assert 0.0 <= yaw < math.pi
    want = ref.circular_mean(poses[:, 2], np.ones(3) / 3, symmetry=2)
    assert abs(ref.wrap_angle(yaw - want, math.pi)) < 1e-6
    assert abs(ref.wrap_angle(yaw - 0.00333, math.pi)) < 1e-3


def test_estimate_yaw_of_an_asymmetric_object(ref, triangle):
    poses = np.array([[0.0, 0.0, TAU - 0.1], [0.0, 0.0, 0.3]])
    yaw = ddafs.ParticleBelief(triangle, poses, R).estimate()[2]
    assert 0.0 <= yaw < TAU
    assert yaw == pytest.approx(0.1, abs=1e-9)


def test_map_estimate_is_the_heaviest_particle(rng, rect):
    poses = _cluster(rng, 100, (0.5, 0.5, 1.0), (0.1, 0.1, 0.5))
    weights = rng.uniform(0.0, 1.0, 100)
    weights[37] = 5.0
    pb = ddafs.ParticleBelief(rect, poses, R, weights=weights)
    assert pb.map_estimate() == pytest.approx(tuple(poses[37]), abs=0.0)


def test_covariance_is_the_weighted_covariance(ref, rng, rect):
    poses = _cluster(rng, 400, (0.3, 0.7, 1.5), (0.02, 0.01, 0.05))
    poses[:, 1] += 0.5 * (poses[:, 0] - 0.3)  # correlated x and y
    weights = rng.uniform(0.1, 1.0, 400)
    pb = ddafs.ParticleBelief(rect, poses, R, weights=weights)
    cov = np.asarray(pb.covariance())
    assert cov.shape == (3, 3)
    _, want = ref.weighted_mean_cov(poses, weights)
    np.testing.assert_allclose(cov, want, rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(cov, cov.T, rtol=0, atol=1e-15)


def test_is_converged(rng, rect):
    tight = ddafs.ParticleBelief(rect, _cluster(rng, 500, (0.5, 0.5, 1.0), (0.001, 0.001, math.radians(0.5))), R)
    wide_xy = ddafs.ParticleBelief(rect, _cluster(rng, 500, (0.5, 0.5, 1.0), (0.02, 0.001, math.radians(0.5))), R)
    wide_yaw = ddafs.ParticleBelief(rect, _cluster(rng, 500, (0.5, 0.5, 1.0), (0.001, 0.001, math.radians(10))), R)
    assert tight.is_converged(0.005, math.radians(5)) is True
    assert wide_xy.is_converged(0.005, math.radians(5)) is False
    assert wide_yaw.is_converged(0.005, math.radians(5)) is False
    assert wide_xy.is_converged(0.1, math.radians(5)) is True
    assert wide_yaw.is_converged(0.005, math.radians(30)) is True
    assert tight.is_converged(0.0005, math.radians(5)) is False


# --------------------------------------------------------------------------- end to end


def _face_probes(ref, verts_w, fractions=(-0.3, 0.3)):
    """Guarded sweeps towards each true face along its inward normal; each stops where the
    tip disc touches the face.  Returns (Sweep, Contact) pairs."""
    out = []
    for i in range(len(verts_w)):
        a, b = verts_w[i], verts_w[(i + 1) % len(verts_w)]
        e = b - a
        half = 0.5 * math.hypot(*e)
        t = e / (2 * half)
        n = np.array([t[1], -t[0]])  # outward for a counter-clockwise polygon
        mid = 0.5 * (a + b)
        for f in fractions:
            p = mid + f * half * t
            start = p + 0.08 * n
            hit = ref.first_touch(start, p - 0.05 * n, verts_w, R)
            assert hit is not None
            stop, cp, normal = hit
            np.testing.assert_allclose(cp, p, atol=1e-9)
            np.testing.assert_allclose(normal, n, atol=1e-6)
            out.append((ddafs.Sweep(tuple(start), tuple(stop), R), ddafs.Contact(tuple(cp), tuple(normal))))
    return out


def test_s1_then_s2_localise_the_rectangle(ref, rect):
    truth = np.array([0.613, 0.25, 0.35])
    verts_w = ref.place(ref.rect_vertices(0.25, 0.15), truth)
    rho = rect.bounding_radius

    # S1: raster sweeps along +y, 10 cm apart, until the first contact
    grid = ddafs.GridBelief((0.0, 0.0, 1.0, 1.0), 0.02, rect, R)
    hit = None
    for x in 0.05 + 0.1 * np.arange(10):
        start, end = (float(x), 0.0), (float(x), 1.0)
        hit = ref.first_touch(start, end, verts_w, R)
        if hit is None:
            grid.update(ddafs.Sweep(start, end, R))
            continue
        stop, cp, normal = hit
        grid.update(ddafs.Sweep(start, tuple(stop), R), ddafs.Contact(tuple(cp), tuple(normal)))
        break
    assert hit is not None
    assert math.hypot(0.5 - truth[0], 0.5 - truth[1]) > rho  # the prior mean was not already there
    gm = np.asarray(grid.mean())
    assert np.hypot(*(gm - truth[:2])) < rho

    # S2: particles from the grid posterior, then contacts on the true faces
    pb = ddafs.ParticleBelief.from_grid(grid, 20000, 7)
    probes = _face_probes(ref, verts_w)
    seed = 100
    for _ in range(4):
        for sweep, contact in probes:
            pb.update(sweep, contact)
            if pb.effective_sample_size() < 0.5 * len(pb):
                seed += 1
                pb.resample(seed)
    x, y, yaw = pb.estimate()
    assert math.hypot(x - truth[0], y - truth[1]) < 0.01
    assert abs(ref.wrap_angle(yaw - truth[2], math.pi)) < math.radians(5)
    mx, my, myaw = pb.map_estimate()
    assert math.hypot(mx - truth[0], my - truth[1]) < 0.02


# --------------------------------------------------------------------------- determinism


_SCRIPT = textwrap.dedent(
    """
    import sys
    import numpy as np
    import ddafs

    rect = ddafs.Rectangle(0.25, 0.15)
    grid = ddafs.GridBelief((0.0, 0.0, 1.0, 1.0), 0.01, rect, 0.005)
    grid.update(ddafs.Sweep((0.3, 0.0), (0.3, 1.0), 0.005))
    grid.update(ddafs.Sweep((0.45, 0.0), (0.45, 0.4), 0.005), ddafs.Contact((0.45, 0.405), (0.0, -1.0)))
    pb = ddafs.ParticleBelief.from_grid(grid, 20000, 1234)
    pb.update(ddafs.Sweep((0.7, 0.1), (0.3, 0.3), 0.005))
    pb.update(ddafs.Sweep((0.45, 0.0), (0.45, 0.4), 0.005), ddafs.Contact((0.45, 0.405), (0.0, -1.0)))
    pb.resample(99)
    pb.update(ddafs.Sweep((0.2, 0.5), (0.395, 0.5), 0.005), ddafs.Contact((0.4, 0.5), (-1.0, 0.0)))
    np.savez(
        sys.argv[1],
        grid=np.asarray(grid.probabilities),
        poses=np.asarray(pb.poses),
        weights=np.asarray(pb.weights),
        estimate=np.asarray(pb.estimate()),
        cov=np.asarray(pb.covariance()),
    )
    """
)


def test_results_do_not_depend_on_the_thread_count(tmp_path):
    out = {}
    for threads in ("1", "2"):
        env = dict(os.environ, RAYON_NUM_THREADS=threads)
        target = tmp_path / f"run{threads}.npz"
        subprocess.run([sys.executable, "-c", _SCRIPT, str(target)], check=True, env=env, timeout=120)
        with np.load(target) as data:
            out[threads] = {k: data[k] for k in data.files}
    one, two = out["1"], out["2"]
    assert one["poses"].shape[0] > 100
    for key in one:
        assert one[key].shape == two[key].shape, key
        assert one[key].tobytes() == two[key].tobytes(), key


def test_from_grid_and_contact_samples_the_contact_set(rect):
    """Every particle drawn from a contact explains it: a face within a few σ_P, normal within σ_n."""
    grid = ddafs.GridBelief((0.0, 0.0, 1.0, 1.0), 0.1, rect, R)
    truth = np.array([0.5, 0.5, 0.3])
    n = np.array([math.cos(truth[2]), math.sin(truth[2])])
    point = truth[:2] + n * rect.length / 2
    end = point + n * R
    sweep = ddafs.Sweep(end + 0.1 * n, end, R)
    contact = ddafs.Contact(point, n)
    grid.update(sweep, contact)
    pb = ddafs.ParticleBelief.from_grid_and_contact(grid, contact, 3000, 7)
    assert len(pb) == 3000
    like = ddafs.contact_likelihood(rect, pb.poses, contact, 0.005, math.radians(6), log=True)
    peak = ddafs.contact_likelihood(rect, truth[None, :], contact, 0.005, math.radians(6), log=True)[0]
    assert np.all(like > peak - 30.0)
    again = ddafs.ParticleBelief.from_grid_and_contact(grid, contact, 3000, 7)
    np.testing.assert_array_equal(np.asarray(pb.poses), np.asarray(again.poses))
    with pytest.raises(
        ddafs.DdafsError, match="every weight would vanish after drawing particles from a grid and a contact"
    ):
        ddafs.ParticleBelief.from_grid_and_contact(grid, ddafs.Contact((5.0, 5.0)), 100, 7)


def test_resample_move_pulls_a_depleted_cloud_to_the_evidence(rect):
    """A cloud around a pose 2 cm off, with contacts on the truth's faces as evidence."""
    truth = np.array([0.5, 0.5, 0.0])
    gen = np.random.default_rng(5)
    off = np.array([0.52, 0.49, 0.05]) + gen.normal(0.0, [0.01, 0.01, 0.03], (1000, 3))
    pb = ddafs.ParticleBelief(rect, off, R)
    half = np.array([rect.length / 2, rect.width / 2])
    for axis, sign in [(0, 1), (0, -1), (1, 1), (1, -1)]:
        n = np.zeros(2)
        n[axis] = sign
        p = truth[:2] + n * half[axis]
        f = p + n * R
        pb.add_evidence(ddafs.Sweep(f + 0.1 * n, f, R), ddafs.Contact(p, n))
    assert pb.history_len == 4
    direct = sum(
        ddafs.contact_likelihood(rect, off[:1], c, 0.005, math.radians(6), log=True)[0]
        for c in [ddafs.Contact(truth[:2] + n * h, n) for n, h in [
            (np.array([1.0, 0.0]), half[0]), (np.array([-1.0, 0.0]), half[0]),
            (np.array([0.0, 1.0]), half[1]), (np.array([0.0, -1.0]), half[1])]]
    )
    # The approach sweeps stop short of the off pose's faces or overlap them a little;
    # the contact terms dominate and match the model's own evaluation.
    assert np.asarray(pb.log_likelihoods)[0] <= direct + 1e-9
    np.testing.assert_allclose(np.asarray(pb.weights), np.full(1000, 1e-3), rtol=1e-12)
    before = pb.estimate()
    pb.resample(3, move_steps=30)
    x, y, _ = pb.estimate()
    assert math.hypot(x - truth[0], y - truth[1]) < 0.5 * math.hypot(before[0] - 0.5, before[1] - 0.5)
    # Plain jitter, with its likelihoods recomputed, does not pull the cloud the same way.
    plain = ddafs.ParticleBelief(rect, off, R)
    plain.resample(3)
    xp, yp, _ = plain.estimate()
    assert math.hypot(xp - truth[0], yp - truth[1]) > math.hypot(x - truth[0], y - truth[1])
    again = ddafs.ParticleBelief(rect, off, R)
    assert again.history_len == 0


def test_exponential_no_contact_model_is_selectable(rect):
    """no_contact_area selects exp(-A_int / A0) instead of Eq. 11's 1 - A_int / A_max."""
    poses = np.array([[0.5, 0.5, 0.0], [0.5, 0.58, 0.0], [0.5, 0.8, 0.0]])
    sweep = ddafs.Sweep((0.0, 0.65), (1.0, 0.65), R)
    area = ddafs.intersected_area(rect, sweep, poses)
    a0 = 2 * R * 0.005 * 0.1
    exp_pb = ddafs.ParticleBelief(rect, poses, R, no_contact_area=a0)
    exp_pb.update(sweep)
    keep = np.exp(-area / a0)
    keep = keep / keep.sum()
    w = np.asarray(exp_pb.weights)
    # The deep overlap (pose 1) is pruned outright (its weight underflows); the others match.
    survivors = keep > 1e-300
    assert len(exp_pb) == int(survivors.sum())
    np.testing.assert_allclose(np.sort(w), np.sort(keep[survivors] / keep[survivors].sum()), rtol=1e-9)
    lin_pb = ddafs.ParticleBelief(rect, poses, R)
    lin_pb.update(sweep)
    assert len(lin_pb) == 3  # the paper's model only scales the overlapping poses down
    with pytest.raises(ddafs.DdafsError, match="no_contact.area"):
        ddafs.ParticleBelief(rect, poses, R, no_contact_area=0.0)


def test_update_blocked_keeps_poses_touching_the_start(rect):
    near = [0.5, 0.5, 0.0]
    far = [0.5, 0.9, 0.0]
    pb = ddafs.ParticleBelief(rect, np.array([near, far]), R)
    start = (0.5 + rect.length / 2 + 0.5 * R, 0.5)
    summary = pb.update_blocked(start)
    assert summary["pruned"] == 1
    np.testing.assert_array_equal(np.asarray(pb.poses), np.array([near]))
    assert pb.history_len == 1
    with pytest.raises(ddafs.DdafsError, match="every weight would vanish after a blocked-start particle update"):
        pb.update_blocked((0.05, 0.05))
    assert len(pb) == 1 and pb.history_len == 1


def _box_signed_distance(local, half):
    """Signed distance from object-frame points to a centred box (negative inside)."""
    q = np.abs(local) - half
    outside = np.hypot(np.maximum(q[:, 0], 0.0), np.maximum(q[:, 1], 0.0))
    inside = np.minimum(np.maximum(q[:, 0], q[:, 1]), 0.0)
    return outside + inside


def test_stop_sigma_weighs_how_far_the_stopped_tip_is_from_touching(ref, rng, rect):
    """With stop_sigma, a contact also multiplies by N(d(stop, object) - r; 0, stop_sigma^2)."""
    sigma_p, sigma_n, sigma_s = 0.02, 0.3, 0.002
    truth = np.array([0.4, 0.3, 0.5])
    rot = ref.rotation(truth[2])
    point = truth[:2] + rot @ np.array([0.03, 0.075])  # on the +y face
    normal = rot @ np.array([0.0, 1.0])
    start = point + 0.1 * normal
    stop = point + R * normal
    sweep = ddafs.Sweep(tuple(start), tuple(stop), R)
    contact = ddafs.Contact(tuple(point), tuple(normal))
    poses = _cluster(rng, 2000, truth, (0.01, 0.01, 0.1))
    plain = ddafs.ParticleBelief(rect, poses, R, sigma_p=sigma_p, sigma_n=sigma_n)
    with_stop = ddafs.ParticleBelief(rect, poses, R, sigma_p=sigma_p, sigma_n=sigma_n, stop_sigma=sigma_s)
    plain.update(sweep, contact)
    with_stop.update(sweep, contact)
    p_plain, w_plain = ref.sort_particles(np.asarray(plain.poses), np.asarray(plain.weights))
    p_stop, w_stop = ref.sort_particles(np.asarray(with_stop.poses), np.asarray(with_stop.weights))
    np.testing.assert_array_equal(p_plain, p_stop)
    # Reference: the stop's signed distance to each pose's box, in its frame.
    d = np.asarray(stop)[None, :] - p_plain[:, :2]
    c, s = np.cos(p_plain[:, 2]), np.sin(p_plain[:, 2])
    local = np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]])
    sd = _box_signed_distance(local, np.array([0.125, 0.075]))
    want = w_plain * np.exp(-0.5 * ((sd - R) / sigma_s) ** 2)
    np.testing.assert_allclose(w_stop, want / want.sum(), rtol=1e-7, atol=1e-300)
    # The term sharpens the belief along the contact normal.
    assert with_stop.effective_sample_size() < plain.effective_sample_size()
    with pytest.raises(ddafs.DdafsError, match="stop_sigma"):
        ddafs.ParticleBelief(rect, poses, R, stop_sigma=-1.0)


def test_resample_move_schedule_copies_and_budget(rng, rect):
    # 200 heavy particles hold almost all the weight: a resampling to 2000 selects each
    # about ten times. Without evidence every proposal is accepted.
    poses = np.column_stack([0.3 + 0.01 * rng.random(2000), 0.4 + 0.01 * rng.random(2000), rng.random(2000)])
    weights = np.where(np.arange(2000) < 200, 1.0, 1e-9)
    base = ddafs.ParticleBelief(rect, poses, R, weights=weights)
    copies = copy.deepcopy(base)
    copies.resample(7, move_steps=3, move_particles="copies")
    fixed = copy.deepcopy(base)
    fixed.resample(7, move_steps=3, jitter_scale=0.0)  # the same selection, no moves
    p, q = np.asarray(copies.poses), np.asarray(fixed.poses)
    first = np.r_[True, np.any(q[1:] != q[:-1], axis=1)]
    # The first copy of each selected particle keeps its pose; the later copies moved.
    np.testing.assert_array_equal(p[first], q[first])
    assert np.all(np.any(p[~first] != q[~first], axis=1))
    assert 150 < first.sum() <= 200
    # Every proposal accepted: a budget of one accepted move each stops after one step.
    one = copy.deepcopy(base)
    one.resample(7, move_steps=1)
    budget = copy.deepcopy(base)
    budget.resample(7, move_steps=5, move_until_accepted=1.0)
    five = copy.deepcopy(base)
    five.resample(7, move_steps=5)
    np.testing.assert_array_equal(np.asarray(budget.poses), np.asarray(one.poses))
    assert not np.array_equal(np.asarray(budget.poses), np.asarray(five.poses))
    # Bad settings are named and leave the belief as it was.
    before = np.asarray(base.poses).copy()
    with pytest.raises(ddafs.DdafsError, match="move_particles"):
        base.resample(7, move_steps=2, move_particles="some")
    with pytest.raises(ddafs.DdafsError, match="move_until_accepted"):
        base.resample(7, move_steps=2, move_until_accepted=0.0)
    with pytest.raises(ddafs.DdafsError, match="move_until_accepted"):
        base.resample(7, move_steps=2, move_until_accepted=float("nan"))
    np.testing.assert_array_equal(np.asarray(base.poses), before)


def test_the_paper_task_schedules_its_moves():
    t = ddafs.TaskSpec.from_toml(open(os.path.join(os.path.dirname(__file__), "..", "..", "examples", "tasks", "rectangle.toml")).read())
    text = t.to_toml()
    assert 'move_particles = "copies"' in text and "move_until_accepted = 1.5" in text
    fixed = ddafs.TaskSpec.builtin("paper-rectangle-arm").to_toml()
    assert "move_particles" not in fixed and "move_until_accepted" not in fixed
    with pytest.raises(ddafs.DdafsError, match="move_until_accepted"):
        ddafs.TaskSpec.from_toml(text.replace("move_until_accepted = 1.5", "move_until_accepted = -1.5"))
