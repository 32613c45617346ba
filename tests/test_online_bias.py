"""Bias-compensated read-out of the streaming estimator: the noise moments are the filter's
true response to white noise, and with them the online track meets the batch estimate."""

from __future__ import annotations

import numpy as np
import pytest

import sitl
from mavid.channels import extract_channels
from mavid.identify import identify
from mavid.logs import load
from mavid.online import OnlineEstimator, filter_coefficients, noise_moments


def test_noise_moments_match_monte_carlo():
    lam, h = 2.0, 0.02
    p00, p01, p10, p11, g0, g1, r0, r1 = filter_coefficients(lam, h)
    rng = np.random.default_rng(0)
    v = rng.normal(size=400_000)
    x0 = x1 = 0.0
    rows = []
    vp = 0.0
    for vk in v:  # the estimator's first-order-hold recursion on pure noise
        x0, x1 = (p00 * x0 + p01 * x1 + (g0 - r0) * vp + r0 * vk,
                  p10 * x0 + p11 * x1 + (g1 - r1) * vp + r1 * vk)
        vp = vk
        f2 = lam * lam * (vk - x0) - 2 * lam * x1
        rows.append((-f2 / lam**2, -x1 / lam, x0))
    a = np.array(rows[1000:])
    spp, spy, syy = noise_moments(lam, h)
    emp = a.T @ a / len(a)
    assert np.allclose(emp[:2, :2], spp, rtol=0.03, atol=1e-4)
    assert np.allclose(emp[:2, 2], spy, rtol=0.05, atol=1e-4)
    assert emp[2, 2] == pytest.approx(syy, rel=0.05)


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    path = tmp_path_factory.mktemp("bc") / "pd.tlog"
    sitl.record("payload-drop", seed=0, path=path)
    return extract_channels(load(path), ["roll", "pitch", "altitude", "vx"])


@pytest.mark.parametrize("name", ["roll", "pitch", "altitude", "vx"])
def test_online_within_two_percent_of_batch(flight, name):
    ch = flight[name]
    m = ch.t < 89.0  # before the drop
    batch = identify(ch.t[m], ch.u[m], ch.y[m])
    est = OnlineEstimator(bandwidth=0.5 / batch.T, forgetting_time=1e9, delay=batch.delay,
                          noise_var=batch.residual_rms**2)
    for t, u, y in zip(ch.t[m], ch.u[m], ch.y[m], strict=True):
        est.update(t, u, y)
    e = est.estimate()
    assert e.valid
    assert abs(e.T / batch.T - 1) < 0.02
    assert abs(e.zeta / batch.zeta - 1) < 0.02


def test_compensation_off_is_plain_least_squares():
    rng = np.random.default_rng(1)
    t = np.arange(3000) * 0.01
    u = np.repeat(rng.uniform(-0.5, 0.5, 20), 150)
    from mavid.model import SecondOrder

    y = SecondOrder(0.3, 0.6).simulate(u, 0.01) + rng.normal(0, 0.01, t.size)
    a, b = OnlineEstimator(bandwidth=3.0), OnlineEstimator(bandwidth=3.0, noise_var=0.0)
    for ti, ui, yi in zip(t, u, y, strict=True):
        a.update(ti, ui, yi)
        b.update(ti, ui, yi)
    assert a.estimate().T == b.estimate().T
    c = OnlineEstimator(bandwidth=3.0, noise_var=1e-4)
    for ti, ui, yi in zip(t, u, y, strict=True):
        c.update(ti, ui, yi)
    assert abs(c.estimate().T - 0.3) <= abs(a.estimate().T - 0.3) + 1e-4
