"""The placement's placebo check: a channel whose cost is a calibrated likelihood ratio keeps
its weight; one whose errors are larger than its noise model says is scaled down."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from mavid.detect.refine import ChannelData, dispersion, states
from mavid.model import SecondOrder

PRE, POST = SecondOrder(0.25, 0.5, 0.5, 0.05), SecondOrder(0.2, 0.625, 0.5, 0.05)


def _channel(noise: float, seed: int) -> ChannelData:
    """120 s at 50 Hz of random stick steps through PRE until 60 s, POST after (the state
    carried over), white output noise."""
    rng = np.random.default_rng(seed)
    dt = 0.02
    t = np.arange(0.0, 120.0, dt)
    u = np.repeat(rng.uniform(-0.3, 0.3, t.size // 50 + 1), 50)[: t.size]
    i = int(60.0 / dt)
    x = states(PRE, u[:i], dt, np.zeros(2), 0.0)
    x = np.vstack([x, states(POST, u[i:], dt, x[-1], float(u[i - 1]))])
    y = x[:, 0] + rng.normal(0.0, noise, t.size)
    ones = np.ones(t.size, bool)
    return ChannelData("roll", t, u, y, ones, ones, PRE.T, PRE.delay)


def test_placebo_keeps_a_calibrated_channel_and_scales_an_overconfident_one():
    fits = [SimpleNamespace(model=PRE), SimpleNamespace(model=POST)]
    sigma = 0.01
    calibrated = [dispersion(c, c.weights, fits, None, sigma**2, 55.0, 65.0)
                  for c in (_channel(sigma, s) for s in range(6))]
    # each a mean of four gains of mean <= 2 (exp(-x/2) in the continuous limit) over 2,
    # clipped at 1 from below
    assert max(calibrated) < 1.5 and np.median(calibrated) == 1.0
    # errors 3x the noise the cost assumes: gains ~9x larger
    over = [dispersion(c, c.weights, fits, None, sigma**2, 55.0, 65.0)
            for c in (_channel(3 * sigma, s) for s in range(6))]
    assert np.median(over) > 3.0
