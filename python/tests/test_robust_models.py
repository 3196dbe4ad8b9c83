"""The friction-aware contact model and the spurious-contact mixture (issue 10)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import ddafs

R = 0.0125
SP = 0.005
SN = math.radians(6.0)
ROOT = Path(__file__).resolve().parents[2]


def rect() -> ddafs.ConvexPolygon:
    return ddafs.ConvexPolygon([(-0.1, -0.05), (0.1, -0.05), (0.1, 0.05), (-0.1, 0.05)])


def sliding(mu: float, d=(-1.0, 1.0)):
    """A sweep sliding along the +x face of rect() at the origin, and the contact the
    frictionless wrench model reports: normal normalize(n - mu t), the point opposite."""
    d = np.asarray(d, float) / np.linalg.norm(d)
    n = np.array([1.0, 0.0])
    t = np.array([0.0, math.copysign(1.0, d[1])])
    th = math.atan(mu)
    m = n * math.cos(th) - t * math.sin(th)
    centre = np.array([0.1 + R, 0.0])
    sweep = ddafs.Sweep(centre - 0.08 * d, centre, R)
    return sweep, ddafs.Contact(centre - R * m, m), m


def test_friction_predicts_the_tilt_and_the_reported_point():
    pose = np.array([[0.0, 0.0, 0.0]])
    peak = -math.log(2 * math.pi) - math.log(SP) - math.log(SN)
    for mu in (0.2, 0.5):
        sweep, c, m = sliding(mu)
        got = ddafs.contact_likelihood(rect(), pose, c, SP, SN, log=True, sweep=sweep, friction=mu)
        assert got[0] == pytest.approx(peak, abs=1e-9)
        # The paper's model reads the tilt as a normal error and the shift as a point error.
        th = math.atan(mu)
        off = R * (1 - math.cos(th))
        paper = ddafs.contact_likelihood(rect(), pose, c, SP, SN, log=True)
        want = peak - th**2 / (2 * SN**2) - off**2 / (2 * SP**2)
        assert paper[0] == pytest.approx(want, abs=1e-9)
    # Sliding the other way flips the side the tilt is expected on.
    sweep, c, _ = sliding(0.5)
    sweep_down, _, _ = sliding(0.5, d=(-1.0, -1.0))
    up = ddafs.contact_likelihood(rect(), pose, c, SP, SN, log=True, sweep=sweep, friction=0.5)
    down = ddafs.contact_likelihood(rect(), pose, c, SP, SN, log=True, sweep=sweep_down, friction=0.5)
    assert up[0] - down[0] > 20.0
    # A prior (min, max) is flat across its tilts: the normaliser 1 / (sqrt(2 pi) sn + width).
    width = math.atan(0.6) - math.atan(0.2)
    flat = -0.5 * math.log(2 * math.pi) - math.log(SP) - math.log(math.sqrt(2 * math.pi) * SN + width)
    for mu in (0.2, 0.4, 0.6):
        s, c, m = sliding(mu)
        # The line-of-action model reports the true contact point.
        c_line = ddafs.Contact((0.1, 0.0), m)
        v = ddafs.contact_likelihood(
            rect(), pose, c_line, SP, SN, log=True, sweep=s, friction=(0.2, 0.6), friction_point="line"
        )
        assert v[0] == pytest.approx(flat, abs=1e-9)


def test_spurious_mixture_constant_and_the_pure_limit(rng):
    poses = np.column_stack([rng.normal(0, 0.01, 200), rng.normal(0, 0.01, 200), rng.normal(0, 0.1, 200)])
    c = ddafs.Contact((0.1, 0.0), (1.0, 0.0))
    pure = ddafs.contact_likelihood(rect(), poses, c, SP, SN, log=True)
    zero = ddafs.contact_likelihood(rect(), poses, c, SP, SN, log=True, spurious=0.0, spurious_area=0.4)
    assert np.array_equal(pure, zero)
    mix = ddafs.contact_likelihood(rect(), poses, c, SP, SN, spurious=0.05, spurious_area=0.4)
    want = 0.95 * np.exp(pure) + 0.05 / (0.4 * 2 * math.pi)
    np.testing.assert_allclose(mix, want, rtol=1e-12)
    far = ddafs.Contact((0.6, 0.6), (0.0, 1.0))
    v = ddafs.contact_likelihood(rect(), poses[:3], far, SP, SN, log=True, spurious=0.05, spurious_area=0.4)
    np.testing.assert_allclose(v, math.log(0.05 / (0.4 * 2 * math.pi)), rtol=1e-12)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"spurious": 1.0}, "spurious_contact"),
        ({"spurious": -0.1}, "spurious_contact"),
        ({"spurious": 0.1, "spurious_area": 0.0}, "spurious_area"),
        ({"friction": (0.6, 0.2)}, "friction.min"),
        ({"friction": -0.5}, "friction.min"),
        ({"friction": "high"}, "friction must be"),
        ({"friction": 0.3, "friction_point": "sphere"}, "friction_point"),
    ],
)
def test_bad_robust_options_raise(kwargs, match):
    c = ddafs.Contact((0.1, 0.0), (1.0, 0.0))
    with pytest.raises(ddafs.DdafsError, match=match):
        ddafs.contact_likelihood(rect(), np.zeros((1, 3)), c, SP, SN, **kwargs)
    with pytest.raises(ddafs.DdafsError, match=match):
        ddafs.ParticleBelief(rect(), np.zeros((1, 3)), R, **kwargs)


def _cloud(rng, n=1500):
    return np.column_stack([rng.normal(0, 0.002, n), rng.normal(0, 0.002, n), rng.normal(0, 0.02, n)])


def test_mu_posterior_peaks_at_the_true_mu(rng):
    poses = _cloud(rng)
    for true_mu in (0.25, 0.5):
        b = ddafs.ParticleBelief(rect(), poses, R, friction=(0.1, 0.7))
        for d in [(-1.0, 1.0), (-1.0, -1.2), (-1.0, 0.9)]:
            s, c, _ = sliding(true_mu, d)
            b.update(s, c)
        post = b.friction_posterior(13)
        assert post.shape == (13, 2)
        assert post[:, 1].sum() == pytest.approx(1.0)
        assert abs(post[np.argmax(post[:, 1]), 0] - true_mu) <= 0.05 + 1e-12
    plain = ddafs.ParticleBelief(rect(), poses, R)
    with pytest.raises(ddafs.DdafsError, match="no friction"):
        plain.friction_posterior()
    known = ddafs.ParticleBelief(rect(), poses, R, friction=0.3)
    assert known.friction_posterior().tolist() == [[0.3, 1.0]]


def test_a_spurious_stop_is_recognised_and_survived(rng):
    poses = _cloud(rng)
    ghost_sweep = ddafs.Sweep((-0.2, 0.3), (0.0, 0.3), R)
    ghost = ddafs.Contact((0.0, 0.2875), (0.0, 1.0))
    s, c, _ = sliding(0.5)
    robust = ddafs.ParticleBelief(rect(), poses, R, friction=(0.3, 0.7), spurious=0.05, spurious_area=0.4)
    robust.update(ghost_sweep, ghost)
    robust.update(s, c)
    p = robust.spurious_probabilities()
    assert p.shape == (2,)
    assert p[0] > 0.999 and p[1] < 1e-3
    x, y, _ = robust.estimate()
    assert math.hypot(x, y) < 0.002
    # The pure model lets the ghost drag the weights: the cloud's survivors are the poses
    # nearest the ghost's point.
    pure = ddafs.ParticleBelief(rect(), poses, R, friction=(0.3, 0.7))
    pure.update(ghost_sweep, ghost)
    assert pure.effective_sample_size() < 5
    assert np.all(pure.spurious_probabilities() == 0.0)


def test_task_fields_from_toml():
    task = ddafs.TaskSpec.from_toml(ROOT / "examples" / "tasks" / "rectangle-arm-frictionless.toml")
    text = task.to_toml()
    assert "spurious_contact = 0.01" in text
    assert "min = 0.05" in text and "max = 0.6" in text
    base = (ROOT / "examples" / "tasks" / "rectangle-fixed.toml").read_text()
    old = "move_until_accepted = 1.5 } }"
    assert old in base
    for extra, match in [
        ("friction = { mu = 0.5, min = 0.1 }", "give either mu, or both min and max"),
        ("friction = { min = 0.7, max = 0.1 }", "friction.min"),
        ("friction = { mu = 0.5, point = \"sphere\" }", "unknown variant"),
        ("spurious_contact = 1.0", r"spurious_contact: must be within \[0, 1\)"),
    ]:
        bad = base.replace(old, "move_until_accepted = 1.5 }, " + extra + " }")
        with pytest.raises(ddafs.DdafsError, match=match):
            ddafs.TaskSpec.from_toml(bad)
    ok = ddafs.TaskSpec.from_toml(base.replace(old, "move_until_accepted = 1.5 }, friction = { mu = 0.5, point = \"line\" } }"))
    assert 'point = "line"' in ok.to_toml()


def test_a_shared_mu_is_marginalised_over_its_grid(rng):
    poses = _cloud(rng, 300)
    contacts = [sliding(0.4, d) for d in [(-1.0, 1.0), (-1.0, -1.1)]]
    shared = ddafs.ParticleBelief(rect(), poses, R, friction=(0.2, 0.6), friction_grid=3)
    per_mu = []
    for mu in (0.2, 0.4, 0.6):
        b = ddafs.ParticleBelief(rect(), poses, R, friction=mu)
        for s, c, _ in contacts:
            b.update(s, c)
        per_mu.append(b.log_likelihoods)
    for s, c, _ in contacts:
        shared.update(s, c)
    ll = np.array(per_mu)
    mx = ll.max(axis=0)
    want = mx + np.log(np.exp(ll - mx).mean(axis=0))
    np.testing.assert_allclose(shared.log_likelihoods, want, rtol=1e-9)
    with pytest.raises(ddafs.DdafsError, match="friction.grid"):
        ddafs.ParticleBelief(rect(), poses, R, friction=(0.2, 0.6), friction_grid=1)
