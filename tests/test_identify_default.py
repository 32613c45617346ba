"""The default (SRIVC) estimator: exact recovery, noise robustness, and every error case."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mavid.errors import DataError, IdentificationError
from mavid.identify import identify
from mavid.model import SecondOrder
from sitl.experiment import paper_trials

DT = 0.005


def excitation(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    u = np.zeros(n)
    for i in range(200, n, 300):
        u[i:] = rng.uniform(-0.6, 0.6)
    return u + np.repeat(rng.normal(0, 0.03, n // 25 + 1), 25)[:n]


@pytest.mark.parametrize("truth,x0", [
    (SecondOrder(0.5, 0.25), (0.0, 0.0)),
    (SecondOrder(0.3, 0.7, k=2.0, delay=0.037, bias=0.4), (0.2, 1.0)),
    (SecondOrder(0.12, 1.3, k=-0.8, delay=0.0125, bias=-3.0), (0.0, -2.0)),
    (SecondOrder(1.5, 0.45, k=0.2, delay=0.1, bias=100.0), (0.5, 0.0)),
])
def test_exact_recovery(truth, x0):
    n = 2400
    t = np.arange(n) * DT
    u = excitation(n)
    y = truth.simulate(u, DT, x0=x0)
    r = identify(t, u, y)
    assert r.T == pytest.approx(truth.T, rel=1e-6)
    assert r.zeta == pytest.approx(truth.zeta, rel=1e-6)
    assert r.k == pytest.approx(truth.k, rel=1e-6)
    assert r.delay == pytest.approx(truth.delay, abs=1e-6)
    assert r.bias == pytest.approx(truth.bias, abs=1e-6 * max(1, abs(truth.bias)))
    assert r.fit_percent > 99.99 and r.trustworthy and not r.warnings


def test_interval_and_fixed_delay():
    n = 3000
    t = np.arange(n) * DT
    u = excitation(n, 2)
    truth = SecondOrder(0.4, 0.6, k=1.5, delay=0.02)
    y = truth.simulate(u, DT)
    r = identify(t, u, y, t0=3.0, t1=12.0)  # starts mid-flight: initial state estimated
    assert r.T == pytest.approx(0.4, rel=1e-6) and r.delay == pytest.approx(0.02, abs=1e-6)
    assert r.t_start == pytest.approx(3.0) and r.t_end == pytest.approx(12.0)
    r0 = identify(t, u, y, delay=0.02)
    assert r0.delay == 0.02 and r0.T == pytest.approx(0.4, rel=1e-6)


def test_noise_robust_and_intervals_cover_truth():
    covered = 0
    errs = []
    trials = list(paper_trials(30, noise=0.01, seed=4))
    for tr in trials:
        r = identify(tr.t, tr.u, tr.y)
        errs.append(abs(r.T - 0.5) / 0.5)
        covered += r.T_ci[0] <= 0.5 <= r.T_ci[1]
    assert np.median(errs) < 0.003
    assert covered >= 0.8 * len(trials)  # nominal 95 %


def test_at_least_as_accurate_as_output_error_fit():
    d, o = [], []
    for tr in paper_trials(10, noise=0.01, seed=7):
        d.append(abs(identify(tr.t, tr.u, tr.y).T - 0.5))
        o.append(abs(identify(tr.t, tr.u, tr.y, method="oe").T - 0.5))
    assert np.mean(d) <= np.mean(o) * 1.05


def test_json_ready_dict():
    tr = next(paper_trials(1))
    d = identify(tr.t, tr.u, tr.y).to_dict()
    for key in ("method", "T", "zeta", "k", "delay", "bias", "fit_percent", "T_ci", "zeta_ci",
                "k_ci", "n_samples", "warnings"):
        assert key in d
    assert len(d["T_ci"]) == 2 and d["method"] == "default"


# -- errors and warnings ----------------------------------------------------------------------
def base(n=400):
    t = np.arange(n) * DT
    u = excitation(n)
    return t, u, SecondOrder(0.3, 0.5).simulate(u, DT)


def test_too_few_samples():
    t, u, y = base(10)
    with pytest.raises(DataError, match="too few samples"):
        identify(t, u, y)


def test_nan_is_named():
    t, u, y = base()
    y[17] = math.nan
    with pytest.raises(DataError, match="output y has 1 NaN"):
        identify(t, u, y, name="trial.txt")


def test_non_monotonic_time():
    t, u, y = base()
    t[50] = t[48]
    with pytest.raises(DataError, match="not strictly increasing at sample 50"):
        identify(t, u, y)


def test_non_uniform_time():
    t, u, y = base()
    t[100:] += 0.002
    with pytest.raises(DataError, match="not uniformly sampled"):
        identify(t, u, y)


def test_length_mismatch():
    t, u, y = base()
    with pytest.raises(DataError, match="different lengths"):
        identify(t, u[:-1], y)


@pytest.mark.parametrize("method", ["default", "paper", "oe"])
def test_no_excitation(method):
    t, _, y = base()
    with pytest.raises(IdentificationError, match="no excitation"):
        identify(t, np.full(t.size, 0.3), y, method=method)


def test_empty_interval():
    t, u, y = base()
    with pytest.raises(DataError, match="analysis interval"):
        identify(t, u, y, t0=1.0, t1=0.5)


def test_paper_t_squared_not_positive():
    # a static half-gain response: with k fixed at 1 only a negative p1 explains it
    t = np.arange(400) * DT
    u = np.sin(40 * t)
    y = 0.5 * u
    with pytest.raises(IdentificationError, match=r"T\^2 estimate"):
        identify(t, u, y, method="paper", t0=0.1, t1=1.9)


def test_unrelated_output_is_flagged_not_trusted():
    rng = np.random.default_rng(5)
    t = np.arange(1000) * DT
    u = excitation(1000)
    y = rng.normal(size=1000)
    try:
        r = identify(t, u, y)
    except IdentificationError:
        return
    assert not r.trustworthy
    assert any("fit" in w or "interval" in w for w in r.warnings)


def test_unknown_method():
    t, u, y = base()
    with pytest.raises(ValueError, match="unknown method"):
        identify(t, u, y, method="magic")


def test_kernel_is_built_where_a_compiler_exists():
    """setup.py builds the C filter bank as an optional extension: with a compiler present
    a silent build failure would only show as a 2x slower default method."""
    import shutil

    from mavid.identify import kernel

    if not (shutil.which("cc") or shutil.which("gcc")):
        pytest.skip("no C compiler on this machine")
    assert kernel.available()


def _sub_sample_delay_flight(rng, delay: float, noise: float = 0.05):
    """A slow, overdamped velocity-like channel (T 0.77 s, zeta 1.12, k 3.9) logged at 10 Hz
    with a stick held at that rate, its response delayed by `delay` [s] (under a sample):
    simulated on a 1 ms grid, sampled at the log's instants."""
    from scipy import signal

    t = np.arange(0.0, 16.0, 0.1)
    u = np.zeros(t.size)
    for a in rng.uniform(0.5, 14.0, 6):
        u[t >= a] += rng.choice([-0.3, 0.3])
    fine = np.arange(0.0, 16.0, 0.001)
    held = u[np.clip(np.searchsorted(t, fine - delay, side="right") - 1, 0, None)]
    held[fine < delay] = 0.0
    _, yf, _ = signal.lsim(([3.9], [0.77**2, 2 * 0.77 * 1.12, 1.0]), held, fine)
    y = np.interp(t, fine, yf) + noise * rng.standard_normal(t.size)
    return t, u, y


def test_a_dropped_sub_sample_delay_keeps_T_inside_its_interval():
    """A real delay of half a sample is often insignificant and dropped; T, zeta and k then
    absorb it. Their intervals must count the delay's uncertainty (conditional on a zero
    delay they held T in 8 of 40 such fits; counted, 37 of 40), and stay informative."""
    rng = np.random.default_rng(11)
    hits, widths = [], []
    for _ in range(40):
        t, u, y = _sub_sample_delay_flight(rng, 0.05)
        r = identify(t, u, y)
        hits.append(r.T_ci[0] <= 0.77 <= r.T_ci[1])
        widths.append((r.T_ci[1] - r.T_ci[0]) / r.T)
    assert np.mean(hits) >= 0.85, np.mean(hits)
    assert np.median(widths) < 0.6  # honest, not vacuous
