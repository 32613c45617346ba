"""Issue 12 in gusty air: a disturbance at the plant input makes the equation error strongly
coloured. The whitened refined-IV scan keeps its power where least squares with a long-run
correction loses it, stays quiet without a change, and the SITL's own Dryden wind (moderate)
neither hides a silent drop nor raises a false one."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import lfilter
from test_detect import flight

from mavid.bench.detect_flights import FlightSpec, fly
from mavid.channels import extract_channels
from mavid.detect import CHANNEL_LEVEL, change_profile
from mavid.detect.refine import ChannelData, _mixed, noise_filter
from mavid.detect.scan import AR_ORDER, ar_order
from mavid.drop import PAYLOAD_DROP, analyse_drop
from mavid.logs import load

CHANGE = 60.0


def gusty(seed: int, change: float | None, sigma: float = 0.05, tau: float = 1.0):
    """120 s of stick steps into PRE (POST from `change` s) with a first-order gust of std
    `sigma` [stick] and correlation time `tau` [s] at the plant input."""
    return flight(seed, change, duration=120.0, gust=(sigma, tau))


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_whitened_iv_scan_keeps_its_power_in_gusts(seed):
    t, u, y = gusty(seed, CHANGE)
    iv = change_profile(t, u, y, bandwidth=4.0, delay=0.06)
    ls = change_profile(t, u, y, bandwidth=4.0, delay=0.06, method="ls")
    assert iv.order > 0  # the noise model was needed and used
    assert iv.at(CHANGE) > CHANNEL_LEVEL
    assert iv.at(CHANGE) > 2.0 * ls.at(CHANGE), (iv.at(CHANGE), ls.at(CHANGE))
    assert abs(iv.peak[0] - CHANGE) < 6.0
    # the direction of the change: T fell
    assert iv.T_ratio(CHANGE) < 0.9


@pytest.mark.parametrize("seed", [50, 51, 52, 53])
def test_whitened_iv_scan_is_quiet_without_a_change(seed):
    t, u, y = gusty(seed, None)
    p = change_profile(t, u, y, bandwidth=4.0, delay=0.06)
    # sup over ~5000 split times of an about chi-square(4) process; a change gives > 35
    assert p.peak[1] < 25.0, p.peak


@pytest.mark.parametrize("dt", [0.02, 0.04, 0.1])
def test_placement_whitens_gusts_at_every_log_rate(dt):
    """The placement's noise model spans seconds, not 30 samples: at 10 Hz those were 3 s,
    more than its 20 s noise span could fit, so 10 Hz gusts went unwhitened (the drop-time
    median of bench detect's gusty flights logged at 10 Hz was 0.8-2.1 s with it, 0.3-0.4 s
    without)."""
    from test_detect import PRE

    assert ar_order(0.02) == ar_order(0.04) == AR_ORDER  # 50 and 25 Hz as before
    t, u, y = flight(5, None, duration=60.0, dt=dt, gust=(0.05, 1.0))
    w = np.ones(t.size, bool)
    d = ChannelData("roll", t, u, y, w, w, PRE.T, PRE.delay)
    ar, s2 = noise_filter(d, PRE, 50.0)
    assert ar is not None and 1 < ar.size <= ar_order(dt) + 1
    assert 0 < s2 < np.var(y - PRE.simulate(u, dt))


def test_mixed_samples_after_a_switch_are_exact():
    """The whitened switched error's first p samples, computed in one pass for every switch,
    equal the brute-force filter of the switched error."""
    rng = np.random.default_rng(4)
    n, p = 60, 3
    ra, rb = rng.standard_normal(n), rng.standard_normal(n)
    H = rng.standard_normal((10, 2))
    dx = rng.standard_normal((n, 2))
    d = np.r_[1.0, rng.uniform(-0.4, 0.4, p)]
    m = (rng.uniform(size=n) > 0.2).astype(float)
    got = _mixed(ra, rb, H, dx, d, m)
    for i in (p + 2, 20, 41):
        hk = np.zeros((n, 2))
        hk[i:i + H.shape[0]] = H[: n - i]
        r = np.where(np.arange(n) < i, ra, rb - (hk * dx[i]).sum(axis=1))
        w = lfilter(d, 1.0, r)
        assert got[i] == pytest.approx(float(np.sum(m[i:i + p] * w[i:i + p] ** 2)), rel=1e-9)


def _analyse(tmp_path, spec: FlightSpec):
    path = tmp_path / "f.tlog"
    truth = fly(spec, path)
    log = load(path)
    return truth, analyse_drop(log, extract_channels(log))


@pytest.mark.parametrize("inputs,seed", [("mixed", 5), ("chirps", 6)])
def test_silent_drop_in_dryden_wind_is_placed_inside_its_interval(tmp_path, inputs, seed):
    t_event = float(np.random.default_rng([seed, 7]).uniform(36.0, 90.0))
    truth, a = _analyse(tmp_path, FlightSpec(inputs, "dryden", "drop", t_event, 120.0, seed))
    assert truth["wind"]["turbulence"] == "moderate"
    assert a is not None and a.source == "detected" and a.kind == PAYLOAD_DROP
    det = a.detection
    lo, hi = det.interval
    assert lo <= t_event <= hi, (lo, t_event, hi)
    assert abs(a.t - t_event) < 0.3 and hi - lo < 6.0
    # the side fits' own T intervals (and the calibrated LR factor) widen the set they give
    # as fitted, which stays as narrow as it was
    pa, pb = det.placed_interval
    assert lo <= pa <= pb <= hi and pb - pa < 3.0


@pytest.mark.parametrize("inputs,seed", [("mixed", 1012), ("chirps", 1026)])
def test_weak_output_error_gain_in_gusts_still_reports_the_drop(tmp_path, inputs, seed):
    # Dryden air: the switch beats either side model over the placement's window by an LR of
    # only ~8 (mixed) or ~0 (chirps: the post model explains the whole window); the old
    # confirmation at 10.8 refused both, though the scan's set held the truth
    t_event = float(np.random.default_rng([seed, 7]).uniform(36.0, 90.0))
    _, a = _analyse(tmp_path, FlightSpec(inputs, "dryden", "drop", t_event, 120.0, seed))
    assert a is not None and a.kind == PAYLOAD_DROP
    assert a.detection.interval[0] <= t_event <= a.detection.interval[1]
    assert abs(a.t - t_event) < 1.0


@pytest.mark.parametrize("inputs,seed", [("steps", 503), ("mixed", 504)])
def test_no_alarm_in_dryden_wind_without_a_drop(tmp_path, inputs, seed):
    _, a = _analyse(tmp_path, FlightSpec(inputs, "dryden", "none", 0.0, 120.0, seed))
    assert a is None
