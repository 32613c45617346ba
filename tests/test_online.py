"""The streaming estimator (mavid.online): convergence to the batch estimate on SITL data,
irregular and dropped samples, excitation gating, reset."""

from __future__ import annotations

import math

import numpy as np
import pytest

import sitl
from mavid.channels import extract_channels
from mavid.identify import identify
from mavid.logs import load
from mavid.model import SecondOrder
from mavid.online import HOLDING, NOT_IDENTIFIABLE, TRACKING, OnlineEstimator, batch_track


@pytest.fixture(scope="module")
def sitl_channels(tmp_path_factory):
    path = tmp_path_factory.mktemp("online") / "pd.tlog"
    sitl.record("payload-drop", seed=0, path=path)
    return extract_channels(load(path))


def delayed(u: np.ndarray, delay: float, dt: float) -> np.ndarray:
    m = int(round(delay / dt))
    return np.r_[np.full(m, u[0]), u[: u.size - m]]


@pytest.mark.parametrize("name", ["roll", "pitch", "altitude"])
def test_online_converges_to_batch_within_2_percent(sitl_channels, name):
    # The streaming model has no delay term: the stick goes through a delay line (the batch
    # delay), and the bandwidth is 0.5/T (the fixed filter's noise bias grows with it; see
    # mavid bench online for the bias against bandwidth).
    ch = sitl_channels[name]
    t, u, y = ch.window(ch.segments[0][0], 89.0)
    batch = identify(t, u, y)
    tr = batch_track(t, delayed(u, batch.delay, ch.dt), y, every=0.5,
                     bandwidth=0.5 / batch.T, forgetting_time=1e6)
    assert tr.valid[-1]
    assert abs(tr.T[-1] / batch.T - 1) < 0.02
    assert abs(tr.zeta[-1] / batch.zeta - 1) < 0.02
    assert tr.T_lo[-1] < tr.T[-1] < tr.T_hi[-1]


def _sim(seed: int, dt: float = 0.005, duration: float = 60.0):
    rng = np.random.default_rng(seed)
    n = int(duration / dt)
    m = int(1.5 / dt)
    u = np.repeat(rng.uniform(-0.3, 0.3, n // m + 1), m)[:n]
    model = SecondOrder(0.25, 0.5, 0.5)
    y = model.simulate(u, dt) + rng.normal(0, 0.001, n)
    return np.arange(n) * dt, u, y, rng


def test_irregular_and_dropped_samples_give_the_same_estimate():
    t, u, y, rng = _sim(1)
    keep = rng.random(t.size) > 0.4  # 40 % of the packets lost
    keep[:10] = True
    ref = OnlineEstimator(bandwidth=4.0, forgetting_time=1e6)
    lossy = OnlineEstimator(bandwidth=4.0, forgetting_time=1e6)
    for i in range(t.size):
        ref.update(t[i], u[i], y[i])
        if keep[i]:
            lossy.update(t[i], u[i], y[i])
    a, b = ref.estimate(), lossy.estimate()
    assert a.state == b.state == TRACKING
    assert abs(a.T - 0.25) < 0.01 and abs(b.T - 0.25) < 0.015
    assert abs(a.zeta - 0.5) < 0.03 and abs(b.zeta - 0.5) < 0.04
    # duplicates and time going backwards are ignored
    n_eff = lossy.n_eff
    lossy.update(t[-1], u[-1], y[-1])
    lossy.update(t[-1] - 1.0, 0.0, 0.0)
    lossy.update(math.nan, 0.0, 0.0)
    assert lossy.n_eff == n_eff


def test_a_still_stick_makes_no_claim_and_holds_the_estimate():
    est = OnlineEstimator(bandwidth=4.0)
    for i in range(3000):
        est.update(i * 0.01, 0.1, 2.0 + 1e-3 * math.sin(i))
    e = est.estimate()
    assert e.state == NOT_IDENTIFIABLE and not e.valid and math.isnan(e.T)
    t, u, y, _ = _sim(2, dt=0.01)
    est.reset()
    for i in range(t.size):
        est.update(t[i], u[i], y[i])
    moving = est.estimate()
    assert moving.state == TRACKING
    first = None
    for k in range(1, 1000):  # stick held still: once gated the sums are frozen
        est.update(t[-1] + k * 0.01, u[-1], y[-1])
        if first is None and est.gated:
            first = est.estimate()
    held = est.estimate()
    assert first is not None and first.state == held.state == HOLDING
    assert held.T == first.T and held.zeta == first.zeta
    assert held.T == pytest.approx(moving.T, rel=0.01)


def test_reset_forgets_everything():
    t, u, y, _ = _sim(3, dt=0.01, duration=30.0)
    est = OnlineEstimator(bandwidth=4.0)
    for i in range(t.size):
        est.update(t[i], u[i], y[i])
    assert est.estimate().valid
    est.reset()
    assert est.n_eff == 0 and est.t_last is None
    assert est.estimate().state == NOT_IDENTIFIABLE
