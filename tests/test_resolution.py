"""Dynamics faster than the log's samples (mavid.resolution): a fast plant logged slowly
gives T as an upper bound that holds the truth, k trusted and right on its own evidence, and
never a T value; a slow enough log rate or disagreeing segments earn k no trust."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal
from test_segment_rules import copter_tlog

from mavid.bench.resolution import fast_plant, stick_steps
from mavid.identify.result import REASON_IMPRECISE, REASON_LOW_FIT
from mavid.identify.segmented import identify_segments
from mavid.resolution import MAX_BOUND_SAMPLES, bound_fast

FINE_HZ = 1000.0


def _fast_plant(rng, fs: float, T: float, k: float, noise: float = 0.5):
    return fast_plant(rng, fs, T, k, noise=noise)


def _bounded(windows):
    res, _ = identify_segments(windows, name="fast")
    assert res is not None
    bound_fast(res, windows)
    return res


@pytest.mark.parametrize("seed", [0, 2, 3])
def test_fast_plant_logged_at_10_hz_bounds_T_and_trusts_k(seed):
    """T = 0.05 s (half a sample at 10 Hz), k = 30: T_upper >= 0.05 s and within a few
    samples, k trusted and within 5 % (inside its interval); the JSON has no T or zeta."""
    rng = np.random.default_rng(seed)
    res = _bounded([_fast_plant(rng, 10.0, 0.05, 30.0) for _ in range(3)])
    assert res.T_upper is not None and 0.05 <= res.T_upper <= MAX_BOUND_SAMPLES * 0.1
    assert "k" in res.trusted_parameters and not res.trustworthy
    assert res.k == pytest.approx(30.0, rel=0.05)
    assert res.k_ci[0] <= 30.0 <= res.k_ci[1]
    d = res.to_dict()
    assert d["T"] is None and d["zeta"] is None and d["T_upper"] == pytest.approx(res.T_upper)
    assert d["T_ci"] == [0.0, pytest.approx(res.T_upper)] and "k" in d["trusted_parameters"]
    assert not any(w.startswith(("T=", "T:", "zeta:")) for w in d["warnings"])


def test_resolved_plant_is_left_alone():
    """T = 0.3 s at 50 Hz (15 samples) is resolved: no bound, the estimator's own T."""
    rng = np.random.default_rng(5)
    res = _bounded([_fast_plant(rng, 50.0, 0.3, 30.0, noise=0.2) for _ in range(3)])
    assert res.T_upper is None and res.to_dict()["T"] == pytest.approx(res.T)
    assert res.T == pytest.approx(0.3, rel=0.15)


def test_segments_that_disagree_on_k_earn_no_trust():
    """Three fast segments with k 30, 30 and 15 (a different vehicle): k not trusted, and the
    reason says so (left-out prediction or the interval)."""
    rng = np.random.default_rng(7)
    wins = [_fast_plant(rng, 10.0, 0.05, k) for k in (30.0, 30.0, 15.0)]
    res = _bounded(wins)
    assert "k" not in res.trusted_parameters
    if res.T_upper is not None:
        assert any("left out" in w or "k: 95 % interval" in w for w in res.reasons)
        # each reason keeps its kind: the k interval's is imprecision, a left-out one other
        assert len(res.reason_codes) == len(res.reasons)
        for w, code in zip(res.reasons, res.reason_codes, strict=True):
            if w.startswith("k: 95 % interval"):
                assert code == REASON_IMPRECISE
            elif w.startswith("fit "):
                assert code == REASON_LOW_FIT


def test_a_poor_fast_fit_names_its_low_fit_reason_as_such():
    """A fast plant buried in noise: the fit % is below the bar, and that reason is coded
    low_fit (what the drop report's gust rule reads), not 'other'."""
    rng = np.random.default_rng(12)
    res = _bounded([_fast_plant(rng, 10.0, 0.05, 30.0, noise=4.0) for _ in range(3)])
    assert res.T_upper is not None
    low = [c for w, c in zip(res.reasons, res.reason_codes, strict=True) if w.startswith("fit ")]
    assert low and all(c == REASON_LOW_FIT for c in low)


def test_analyze_10_hz_stabilize_log_trusts_roll_k_beside_angle_max(tmp_path):
    """A 10 Hz tlog (STABILIZE, ANGLE_MAX 30 deg) of a roll loop with T = 0.04 s: `mavid
    analyze` reports roll k trusted beside expected_k, T as '<bound' in its table."""
    from mavid.analysis import analyze_log
    from mavid.analysis_table import rows

    rng = np.random.default_rng(11)
    t = np.arange(0.0, 90.0, 1 / FINE_HZ)
    u = sum(stick_steps(rng, t, a, a + 9.0) for a in (5.0, 25.0, 45.0, 65.0))
    y = signal.lsim(signal.lti([30.0], [0.04 ** 2, 2 * 0.7 * 0.04, 1.0]), u, t)[1]
    ts = t[::100]
    yl = y[::100] + signal.lfilter([1], [1, -0.7], rng.normal(0, 0.3, ts.size))
    path = tmp_path / "stab10hz.tlog"
    copter_tlog(path, ts, u[::100], np.zeros(ts.size), {"roll": yl}, custom_mode=0,
                params={"ANGLE_MAX": 3000})
    rep = analyze_log(str(path), channels=["roll"], drop=False, frequency=False)
    c = rep.channels[0]
    assert c.segment.expected_k == pytest.approx(30.0)
    assert c.result.T_upper is not None and c.result.T_upper >= 0.04
    assert "k" in c.result.trusted_parameters
    assert c.result.k == pytest.approx(30.0, rel=0.05)
    row = rows(rep.to_dict())[0]
    assert row["T [s]"].startswith("<") and row["ζ"] == "-"


def test_blockwise_profile_rss_equals_the_dense_least_squares():
    """The profile's RSS projects each segment's trim and initial state out in O(n); it must
    be the solution of one lstsq over all segments' block columns (the reference)."""
    from mavid.identify.problem import Problem
    from mavid.resolution import _design, _rss

    rng = np.random.default_rng(4)
    probs = []
    for n in (120, 75, 200):
        u = np.cumsum(rng.standard_normal(n)) * 0.1
        probs.append(Problem(u - u.mean(), rng.standard_normal(n), 0, n, 0.02))
    for T, zeta, delay in ((0.2, 0.7, 0.0), (0.05, 1.3, 0.03), (0.5, 0.3, -0.01)):
        rss, k, r = _rss(probs, T, zeta, delay)
        A = _design(probs, T, zeta, delay)
        y = np.concatenate([p.y for p in probs])
        coef, *_ = np.linalg.lstsq(A, y, rcond=None)
        ref = y - A @ coef
        assert k == pytest.approx(coef[0], rel=1e-9, abs=1e-12)
        assert rss == pytest.approx(float(ref @ ref), rel=1e-9)
        assert np.allclose(np.concatenate(r), ref, atol=1e-9)
