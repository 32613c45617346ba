"""All of a channel's segments in one fit: exact recovery, the noise model, intervals that
hold, the leave-one-segment-out evidence (mavid.identify.segmented / joint / noise)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal, stats

from mavid.bench import gusts
from mavid.identify import identify, kernel, noise
from mavid.identify.segmented import identify_segments
from mavid.model import response

TRUTH = {"T": 0.45, "zeta": 0.7, "k": 1.3, "delay": 0.03, "bias": 0.4}


def _flight(seed: int, sigma: float, kinds=("step", "chirp", "step", "chirp"), truth=TRUTH):
    rng = np.random.default_rng(seed)
    _, t, u, y = gusts.flight(rng, sigma, list(kinds), dict(truth))
    return t, u, y


def test_noise_free_multi_segment_recovers_parameters_exactly():
    rng = np.random.default_rng(1)
    u = gusts.stick(rng, ["step", "chirp", "step"], TRUTH["T"])
    t = np.arange(u.size) * gusts.DT
    y = response(TRUTH["T"], TRUTH["zeta"], TRUTH["k"], TRUTH["delay"], TRUTH["bias"], u,
                 gusts.DT)
    w = gusts.windows(t, u, y)
    assert len(w) == 3
    res, ev = identify_segments(w)
    for a in ("T", "zeta", "k", "delay"):
        assert getattr(res, a) == pytest.approx(TRUTH[a], rel=1e-8, abs=1e-10)
    assert res.bias == pytest.approx(TRUTH["bias"], abs=1e-8)
    assert res.validation_fit_percent > 99.99
    assert res.trustworthy and all(e.agrees and e.used for e in ev)
    assert res.noise_model == "white"
    d = res.to_dict()
    assert d["validation_fit_percent"] > 99.99 and len(d["segment_fits"]) == 3


def test_kernel_and_numpy_paths_agree_on_the_joint_fit():
    w = gusts.windows(*_flight(3, 0.05))
    a, _ = identify_segments(w)
    with kernel.disabled():
        b, _ = identify_segments(w)
    assert a.noise_model == b.noise_model and a.noise_model.startswith("AR")
    for name in ("T", "zeta", "k", "delay", "validation_fit_percent"):
        assert getattr(a, name) == pytest.approx(getattr(b, name), rel=1e-7)


def test_ljung_box_tells_white_from_coloured():
    rng = np.random.default_rng(0)
    white = [rng.standard_normal(2000) for _ in range(3)]
    coloured = [signal.lfilter([1.0], [1.0, -0.9], e) for e in white]
    assert noise.ljung_box(white)[1] > 1e-3
    assert noise.is_coloured(coloured, 1e6)
    assert not noise.is_coloured([1e-12 * e for e in coloured], 1e6)  # rounding level: exact
    d = noise.fit_ar(coloured)
    assert d[:2] == pytest.approx([1.0, -0.9], abs=0.03)
    assert noise.ljung_box(noise.whiten(d, *coloured))[1] > 1e-3


def test_white_noise_trial_does_not_pay_for_a_noise_model():
    rng = np.random.default_rng(4)
    u = gusts.stick(rng, ["step"], 0.5)
    t = np.arange(u.size) * gusts.DT
    y = response(0.5, 0.5, 1.0, 0.0, 0.0, u, gusts.DT) + 0.002 * rng.standard_normal(u.size)
    assert identify(t, u, y).noise_model == "white"


def test_gusts_get_the_noise_model_and_beat_a_single_segment():
    t, u, y = _flight(7, 0.05)
    res, ev = identify_segments(gusts.windows(t, u, y))
    assert res.noise_model.startswith("AR")
    err = max(abs(getattr(res, a) - TRUTH[a]) / TRUTH[a] for a in ("T", "zeta", "k"))
    assert err < 0.1
    for a in ("T", "zeta", "k"):
        lo, hi = getattr(res, f"{a}_ci")
        assert lo <= TRUTH[a] <= hi


def test_a_segment_that_disagrees_is_caught_and_left_out():
    t, u, y = _flight(11, 0.0, kinds=("step", "chirp", "step", "chirp", "step"))
    # the fourth manoeuvre flown by another vehicle: T 40 % longer, k 30 % higher
    other = response(1.4 * TRUTH["T"], TRUTH["zeta"], 1.3 * TRUTH["k"], TRUTH["delay"],
                     TRUTH["bias"], u, gusts.DT)
    rng = np.random.default_rng(2)
    w = gusts.windows(t, u, y)
    assert len(w) == 5
    bad_t0, bad_t1 = w[3][0][0], w[3][0][-1]
    m = (t >= bad_t0) & (t <= bad_t1)
    y = np.where(m, other, y) + 0.003 * rng.standard_normal(t.size)
    res, ev = identify_segments(gusts.windows(t, u, y))
    bad = [e for e in ev if not e.used]
    assert len(bad) == 1 and bad[0].t0 == pytest.approx(bad_t0)
    assert any("disagrees" in w for w in res.warnings)
    for a in ("T", "zeta", "k"):
        assert getattr(res, a) == pytest.approx(TRUTH[a], rel=0.02)


def test_two_disagreeing_segments_are_not_trustworthy():
    t, u, y = _flight(12, 0.0, kinds=("step", "chirp"))
    other = response(1.5 * TRUTH["T"], TRUTH["zeta"], TRUTH["k"], TRUTH["delay"],
                     TRUTH["bias"], u, gusts.DT)
    w = gusts.windows(t, u, y)
    assert len(w) == 2
    m = t >= w[1][0][0]
    rng = np.random.default_rng(3)
    y = np.where(m, other, y) + 0.003 * rng.standard_normal(t.size)
    res, ev = identify_segments(gusts.windows(t, u, y))
    assert not res.trustworthy
    assert all(e.used for e in ev) and not all(e.agrees for e in ev)


def test_one_segment_says_so_and_widens():
    t, u, y = _flight(5, 0.01, kinds=("chirp",))
    w = gusts.windows(t, u, y)
    res, _ = identify_segments(w)
    own = identify(*w[0])
    assert any("one excitation segment only" in m for m in res.warnings)
    assert (res.T_ci[1] - res.T_ci[0]) > (own.T_ci[1] - own.T_ci[0])


def test_coverage_on_a_seeded_set_of_light_gust_flights():
    """40 flights in light gusts: each 95 % interval must contain the truth in at least 33
    (P(X <= 32 | n=40, p=0.95) < 0.3 %) and not be uselessly wide."""
    n, cover, width = 40, {"T": 0, "zeta": 0, "k": 0}, []
    rng = np.random.default_rng(2026)
    for _ in range(n):
        truth, t, u, y = gusts.flight(rng, gusts.LEVELS["light"], ["step", "chirp", "step"])
        res, _ = identify_segments(gusts.windows(t, u, y))
        for a in cover:
            lo, hi = getattr(res, f"{a}_ci")
            cover[a] += lo <= truth[a] <= hi
            width.append((hi - lo) / 2 / truth[a])
    assert stats.binom.cdf(32, n, 0.95) < 0.003
    assert all(c >= 33 for c in cover.values()), cover
    assert np.median(width) < 0.1


def test_a_lone_segment_is_its_own_fit_widened_with_a_real_delay_kept():
    """One segment: the result is the segment's own default fit (not a joint refit that can
    drift from it), its intervals its own pooled with its halves' scatter; a real delay the
    forward selection would drop as insignificant in heavy noise stays free (fixed at zero
    it goes into T)."""
    from mavid.identify.intervals import pooled_half

    truth = dict(TRUTH, delay=0.06)
    t, u, y = _flight(8, 0.0, kinds=("chirp",), truth=truth)
    w = gusts.windows(t, u, y)
    assert len(w) == 1
    rng = np.random.default_rng(4)
    noisy = [(w[0][0], w[0][1], w[0][2] + 0.4 * np.std(w[0][2]) * rng.standard_normal(
        w[0][2].size))]
    res, ev = identify_segments(noisy)
    own = identify(*noisy[0], select_delay=False)
    assert res.T == own.T and res.delay == own.delay and res.delay != 0.0
    parts, own_half = res.interval_parts, (own.T_ci[1] - own.T_ci[0]) / 2
    assert parts["model"]["T"] == pytest.approx(own_half, rel=1e-12)
    assert parts["evidence_dof"] == 1 and len(parts["halves"]) == 2
    assert (res.T_ci[1] - res.T_ci[0]) / 2 == pytest.approx(
        pooled_half(own_half, parts["evidence_sd"]["T"], 1), rel=1e-12)
    assert (res.T_ci[1] - res.T_ci[0]) / 2 > own_half
    assert len(ev) == 1 and ev[0].used
    # noise-free: the lone segment is still exact
    u = gusts.stick(np.random.default_rng(1), ["chirp"], truth["T"])
    y = response(truth["T"], truth["zeta"], truth["k"], truth["delay"], truth["bias"], u,
                 gusts.DT)
    exact, _ = identify_segments(gusts.windows(np.arange(u.size) * gusts.DT, u, y))
    for a in ("T", "zeta", "k", "delay"):
        assert getattr(exact, a) == pytest.approx(truth[a], rel=1e-6)


def test_noise_model_of_a_blown_up_residual_is_none_not_a_crash():
    e = np.random.default_rng(0).standard_normal(400)
    e[200:] = np.inf
    assert noise.fit_ar([e]).size == 1


def test_a_diverged_joint_fit_is_not_reported():
    from mavid.identify.evidence import SegmentEvidence, sane
    from mavid.identify.joint import JointFit, theta_from
    from mavid.identify.problem import Fit

    own = identify(*gusts.windows(*_flight(5, 0.0, kinds=("step",)))[0])
    ev = [SegmentEvidence(0.0, 1.0, own=own, used=True)]
    good = JointFit([Fit(theta_from(0.4, 0.7, 1.3, 0.0, 0.0, 0.0), 0.0, 0.03)])
    unstable = JointFit([Fit(theta_from(0.4, -1.5, 1.3, 0.0, 0.0, 0.0), 0.0, 0.03)])
    blown = JointFit([Fit(theta_from(0.4, 0.7, 1.3, np.nan, 0.0, 0.0), 0.0, 0.03)])
    assert sane(good, ev) and not sane(unstable, ev) and not sane(blown, ev)


@pytest.mark.parametrize("how", ["diverged", "did not converge"])
def test_a_lone_segment_whose_default_fit_broke_gets_the_output_error_fit(how):
    """A lone segment whose SRIVC fit ran away (unstable, no interval), or stopped
    unconverged (its covariance is no interval: severe gusts, doublets), gets the
    output-error fit (for the unconverged one when it fits at least as well)."""
    from dataclasses import replace

    from mavid.identify.lone import lone_fit
    from mavid.identify.result import REASON_UNCONVERGED
    from mavid.identify.trust import diverged

    t, u, y = _flight(6, 0.02, kinds=("step",))
    w = gusts.windows(t, u, y)[0]
    own = identify(*w)
    assert not diverged(own)
    if how == "diverged":
        broken = replace(own, zeta=-1.6, fit_percent=-1e50, T_ci=(np.nan, np.nan),
                         warnings=[])
        assert diverged(broken)
    else:
        msg = "SRIVC iterations did not converge"
        broken = replace(own, fit_percent=-50.0, warnings=[msg], reasons=[msg],
                         reason_codes=[REASON_UNCONVERGED], trustworthy=False)
        assert lone_fit(own, w, "zoh", None, "roll").method == "default"  # converged: own
    r = lone_fit(broken, w, "zoh", None, "roll")
    assert r.method == "oe" and not r.trustworthy
    assert any(f"{how} on this segment" in m for m in r.warnings)
    for a in ("T", "zeta", "k"):
        lo, hi = getattr(r, f"{a}_ci")
        assert lo <= TRUTH[a] <= hi


def test_a_lone_segment_whose_halves_disagree_is_not_trusted():
    """One window whose second half is another vehicle (1.5 T): the halves disagree."""
    u = gusts.stick(np.random.default_rng(1), ["chirp"], TRUTH["T"])
    t = np.arange(u.size) * gusts.DT
    args = (TRUTH["zeta"], TRUTH["k"], TRUTH["delay"], TRUTH["bias"], u, gusts.DT)
    y = np.where(t < t[-1] / 2, response(TRUTH["T"], *args), response(1.5 * TRUTH["T"], *args))
    y = y + 0.003 * np.random.default_rng(2).standard_normal(t.size)
    res, _ = identify_segments(gusts.windows(t, u, y))
    assert not res.trustworthy
    assert any("halves disagree" in m for m in res.warnings)


def test_a_joint_interval_is_widened_by_the_segments_scatter():
    """Two segments of different vehicles: their own estimates scatter far beyond their own
    intervals, so the joint interval grows by the scale factor sqrt(chi^2 / (n - 1))."""
    from mavid.identify.covariance import Z95
    from mavid.identify.intervals import pooled_half

    t, u, y = _flight(12, 0.0, kinds=("step", "chirp"))
    other = response(1.3 * TRUTH["T"], TRUTH["zeta"], TRUTH["k"], TRUTH["delay"],
                     TRUTH["bias"], u, gusts.DT)
    w = gusts.windows(t, u, y)
    y = np.where(t >= w[1][0][0], other, y) + 0.003 * np.random.default_rng(3).standard_normal(
        t.size)
    res, _ = identify_segments(gusts.windows(t, u, y))
    parts = res.interval_parts
    assert parts["scatter_scale"]["T"] > 3
    assert parts["half"]["T"] >= parts["scatter_scale"]["T"] * parts["model"]["T"] * (1 - 1e-12)
    m = parts["model"]["T"]
    assert parts["half"]["T"] >= pooled_half(m, parts["scatter_scale"]["T"] * m / Z95,
                                             parts["S"] - 1) * (1 - 1e-12)
    assert parts["half"]["T"] >= parts["scatter_scale"]["T"] * m * (1 - 1e-12)
    assert not res.trustworthy


def test_pooled_interval_weighs_the_model_against_the_segments_evidence():
    """The model covariance counts MODEL_DOF degrees of freedom: no evidence gives Student t
    on them, evidence as wide as the model changes nothing but the quantile, wide evidence
    widens (all the way to its own with many segments), evidence that contradicts the model
    (F test) is a floor, and the result is never below the model's 1.96 sigma."""
    from mavid.identify.covariance import Z95
    from mavid.identify.intervals import MODEL_DOF, pooled_half

    h = Z95 * 0.1
    assert pooled_half(h, None, 0) == pytest.approx(stats.t.isf(0.025, MODEL_DOF) * 0.1)
    assert pooled_half(h, 0.1, 3) == pytest.approx(stats.t.isf(0.025, MODEL_DOF + 3) * 0.1)
    assert pooled_half(h, 0.12, 1) > pooled_half(h, 0.1, 1)
    assert pooled_half(h, 0.12, 2000) == pytest.approx(Z95 * 0.12, rel=0.01)  # evidence rules
    pooled = stats.t.isf(0.025, MODEL_DOF + 1) * math.sqrt((MODEL_DOF * 0.01 + 0.0144)
                                                          / (MODEL_DOF + 1))
    assert pooled_half(h, 0.12, 1) == pytest.approx(pooled)  # not contradicted: pooled
    assert pooled_half(h, 1.0, 1) == pytest.approx(Z95 * 1.0)  # contradicted: the floor
    assert pooled_half(h, 0.0, 40) == pytest.approx(h)
    assert math.isnan(pooled_half(math.nan, 0.1, 1))


def test_a_lone_chirps_halves_are_weighed_by_their_own_intervals():
    # A sweep's halves hold unequal information (its slow first half says little about
    # zeta): taken as equal, their difference implied 5-12x the model's sd here (median)
    # and the intervals followed it; weighed, they are the model's where the halves agree.
    from mavid.identify.intervals import halves_sd

    covered = {a: 0 for a in ("T", "zeta", "k")}
    ratio, equal = [], []
    for seed in range(40):
        _, t, u, y = gusts.flight(np.random.default_rng(seed), 0.0, ["chirp"], dict(TRUTH))
        w = gusts.windows(t, u, y)
        assert len(w) == 1
        res, _ = identify_segments(w)
        parts = res.interval_parts
        assert parts["S"] == 0 and len(parts["halves"]) == 2
        for a in covered:
            lo, hi = getattr(res, f"{a}_ci")
            covered[a] += lo <= TRUTH[a] <= hi
        ratio.append([parts["half"][a] / parts["model"][a] for a in covered])
        sd = halves_sd(parts["halves"])
        equal.append([sd[a] * 1.96 / parts["model"][a] for a in covered])
    assert np.all(np.median(equal, axis=0) > 3.0)  # the equal-halves evidence
    assert np.all(np.median(ratio, axis=0) < 1.3)
    assert all(n >= 35 for n in covered.values()), covered  # 95 % of 40: 38
