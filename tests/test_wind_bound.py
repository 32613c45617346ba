"""The Cramer-Rao bound beside bench wind's errors: its noise model whitens the SITL's own
turbulence, and an efficient estimator's scatter on white noise is what it says."""

from __future__ import annotations

import numpy as np
import pytest

from mavid.bench.wind_bound import (
    channel_bound,
    innovations_model,
    pooled_median,
    typical_max,
    whiten,
)
from mavid.identify import identify
from mavid.model import response
from sitl.wind import CHANNEL_ORDER, Wind, WindSpec


def test_the_innovations_model_whitens_the_sitls_turbulence_response():
    # the SITL integrates at 5 ms and holds the disturbance over each step; the log samples
    # the output every 20 ms
    T, zeta, k, noise = 0.25, 0.6, 30.0, 0.1
    wind = Wind(WindSpec(speed=5.0, direction=30.0, turbulence="moderate"), 20.0, 0.005, 3)
    i = CHANNEL_ORDER.index("roll")
    d = np.array([wind.step()[i] for _ in range(4 * 30000)]) - wind.mean[i]
    v = response(T, zeta, k, 0.0, 0.0, d, 0.005)[::4]
    v = v + noise * np.random.default_rng(4).standard_normal(v.size)
    Ad, K, C, lam = innovations_model(wind, "roll", T, zeta, k, 0.02, noise**2)
    e = whiten(v[:, None], Ad, K, C)[500:, 0]
    assert np.var(v) > 10 * lam  # coloured: the prediction removes most of it
    assert np.mean(e**2) / lam == pytest.approx(1.0, abs=0.08)
    acf = [np.dot(e[:-j], e[j:]) / np.dot(e, e) for j in range(1, 30)]
    assert max(abs(a) for a in acf) < 0.03


def test_the_bound_is_the_scatter_of_an_efficient_fit_in_white_noise():
    T, zeta, k, delay, dt, n = 0.3, 0.6, 2.0, 0.05, 0.02, 2000
    rng = np.random.default_rng(1)
    t = np.arange(n) * dt
    u = np.repeat(rng.choice([-0.3, 0.0, 0.3], size=n // 50 + 1), 50)[:n]
    u[:100] = 0.0
    y0 = response(T, zeta, k, delay, 0.0, u, dt)
    every = np.ones(n, bool)
    b = channel_bound(t, u, every, dt, {"T": T, "zeta": zeta, "k": k, "delay": delay},
                      every, None, "roll", 0.05)
    fits = [identify(t, u, y0 + 0.05 * rng.standard_normal(n)) for _ in range(60)]
    sd = np.std([[f.T, f.zeta, f.k] for f in fits], axis=0) / [T, zeta, k]
    # 60 replications estimate a standard deviation to about +-9 %
    for j, p in enumerate(("T", "zeta", "k")):
        assert sd[j] / b[p] == pytest.approx(1.0, abs=0.25), p
    half = channel_bound(t, u, every, dt, {"T": T, "zeta": zeta, "k": k, "delay": delay},
                         t < t[n // 2], None, "roll", 0.05)
    assert half["T"] > 1.2 * b["T"]  # fewer samples, less information


def test_pooled_median_and_typical_max_of_gaussian_errors():
    assert pooled_median([0.02] * 5) == pytest.approx(0.6745 * 0.02, rel=1e-4)
    assert pooled_median([0.01, 0.03]) > pooled_median([0.01, 0.01])
    assert np.isnan(pooled_median([None]))
    assert typical_max([0.02]) == pytest.approx(pooled_median([0.02]))
    rng = np.random.default_rng(0)
    sds = rng.uniform(0.01, 0.05, 40)
    maxima = np.abs(rng.standard_normal((4000, 40)) * sds).max(axis=1)
    assert typical_max(sds) == pytest.approx(np.median(maxima), rel=0.03)
