"""The filter-error method (mavid.identify.filter_error) and the choice between it and the
joint RIVC fit (mavid.identify.fem_select): exact on noise-free data, its intervals hold on a
seeded input-disturbance flight, and the fallback to RIVC where the noise is not at the input."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import linalg, signal

from mavid.bench import gusts
from mavid.identify import filter_error as fe
from mavid.identify.fem_select import METHOD, choose
from mavid.identify.joint import joint_srivc, with_noise_model
from mavid.identify.problem import Fit, Problem
from mavid.identify.segmented import identify_segments
from mavid.model import response

TRUTH = {"T": 0.45, "zeta": 0.7, "k": 1.3, "delay": 0.03, "bias": 0.4}


def test_riccati_matches_scipy():
    phi, _, _, _, Q = fe.discretise(0.3, 0.6, 2.0, 0.05, (0.2, 5.0), (30.0, 2.0), 0.02)
    C = np.zeros((1, 4))
    C[0, 0] = 1.0
    ref = linalg.solve_discrete_are(phi.T, C.T, Q, np.eye(1))
    assert fe.riccati(phi, Q) == pytest.approx(ref, rel=1e-9, abs=1e-12 * np.abs(ref).max())


def test_noise_free_multi_segment_recovers_parameters_exactly():
    rng = np.random.default_rng(3)
    data = []
    for kinds in (["step", "chirp"], ["step"]):
        u = gusts.stick(rng, kinds, TRUTH["T"])
        y = response(TRUTH["T"], TRUTH["zeta"], TRUTH["k"], TRUTH["delay"], TRUTH["bias"], u,
                     gusts.DT)
        data.append((u, y))
    g = fe.fit_filter_error(data, gusts.DT, 0.5, 0.6, 1.2, 0.02, tol=1e-12)
    for a in ("T", "zeta", "k", "delay"):
        assert getattr(g, a) == pytest.approx(TRUTH[a], rel=1e-6)


def _segments(seed: int, sigma: float) -> tuple[dict, list]:
    rng = np.random.default_rng(seed)
    truth, t, u, y = gusts.flight(rng, sigma, ["step", "chirp", "step", "chirp"])
    return truth, gusts.windows(t, u, y)


def test_input_disturbance_filter_error_chosen_and_intervals_hold():
    """Seeded severe-gust flights (the disturbance at the plant input): the filter-error
    model is chosen and its pooled 95 % intervals contain the truth (>= 7 of 8 per
    parameter; 95 % coverage would miss one in 20)."""
    chosen, covered = 0, dict.fromkeys(("T", "zeta", "k"), 0)
    for seed in range(8):
        truth, w = _segments(100 + seed, gusts.LEVELS["severe"])
        res, _ = identify_segments(w)
        chosen += METHOD in res.noise_model
        for a in covered:
            lo, hi = getattr(res, f"{a}_ci")
            covered[a] += lo <= truth[a] <= hi
    assert chosen >= 6
    assert all(c >= 7 for c in covered.values()), covered


def _probs(windows: list) -> list[Problem]:
    out = []
    for _, u, y in windows:
        out.append(Problem(u - u.mean(), y - y.mean(), 0, u.size, gusts.DT))
    return out


def _rivc(probs: list[Problem]):
    from mavid.identify.joint import nuisance_fit

    start = [Fit(nuisance_fit(p, TRUTH["T"], TRUTH["zeta"], TRUTH["k"], TRUTH["delay"])[0],
                 0.0, TRUTH["delay"]) for p in probs]
    jf = joint_srivc(probs, start, free_delay=True, dmax=0.3)
    return with_noise_model(probs, jf, dmax=0.3)


def test_falls_back_to_rivc_when_the_noise_is_at_the_output():
    rng = np.random.default_rng(5)
    windows = []
    for kinds in (["step", "chirp"], ["chirp", "step"]):
        u = gusts.stick(rng, kinds, TRUTH["T"])
        y = response(TRUTH["T"], TRUTH["zeta"], TRUTH["k"], TRUTH["delay"], 0.0, u, gusts.DT)
        # a resonant sensor/structure noise, independent of the plant's poles
        y = y + 0.02 * signal.lfilter([1.0], [1.0, -1.6, 0.7], rng.standard_normal(u.size))
        windows.append((None, u, y))
    probs = _probs(windows)
    jf = _rivc(probs)
    assert jf.noise is not None  # coloured: a candidate for the filter-error method
    out = choose(probs, jf, 0.3)
    sel = jf.extra["selection"]
    assert out is jf and sel["aic_rivc"] < sel["aic_filter_error"]


def test_white_residual_keeps_rivc_without_trying():
    rng = np.random.default_rng(6)
    u = gusts.stick(rng, ["step", "chirp"], TRUTH["T"])
    y = response(TRUTH["T"], TRUTH["zeta"], TRUTH["k"], TRUTH["delay"], 0.0, u, gusts.DT)
    y = y + 0.01 * rng.standard_normal(u.size)
    probs = _probs([(None, u, y)])
    jf = _rivc(probs)
    assert jf.noise is None
    assert choose(probs, jf, 0.3) is jf and "selection" not in jf.extra


def test_a_lone_filter_error_fit_off_its_halves_gets_their_scatter_around_it():
    import math

    from mavid.identify.intervals import halves_sd

    halves = [(0.92, 0.94, 2.93), (0.89, 1.10, 3.00)]
    spread = halves_sd(halves)
    mean = tuple((a + b) / 2 for a, b in zip(*halves, strict=True))
    centred = halves_sd(halves, mean)
    assert all(math.isclose(spread[a], centred[a]) for a in spread)
    off = halves_sd(halves, (0.80, 1.275, 3.39))  # the estimate outside both halves
    assert all(off[a] > spread[a] for a in spread)
    assert math.isclose(off["zeta"], math.hypot(0.94 - 1.275, 1.10 - 1.275) / math.sqrt(2))


def _lone_oe(seed: int, sigma: float):
    """A lone chirp of a seeded gust flight, its output-error fit (white noise model), and
    the lone filter-error result (None when it is not tried or does not win)."""
    from mavid.identify import identify
    from mavid.identify.evidence import SegmentEvidence
    from mavid.identify.lone import lone_filter_error

    truth, t, u, y = gusts.flight(np.random.default_rng(seed), sigma, ["chirp"])
    w = max(gusts.windows(t, u, y), key=lambda x: x[0].size)
    own = identify(*w, method="oe")
    e = SegmentEvidence(float(w[0][0]), float(w[0][-1]), own=own, used=True)
    return truth, own, lone_filter_error(own, w, "zoh", None, e, [e])


def test_a_lone_white_fit_with_a_coloured_residual_gets_the_filter_error_model():
    """The output-error fallback (or an RIVC step that did not converge) reports white
    noise; in gusts its residual is coloured, and the filter-error model is tried on it:
    on 12 seeded severe lone chirps it wins on most and halves the median error of zeta
    and k (40 seeds: T/zeta/k 9.1/25.2/23.0 -> 4.2/12.5/11.6 %). In calm air the residual
    is white and nothing is tried."""
    errs = {"own": [], "new": []}
    tried = 0
    for seed in range(12):
        truth, own, out = _lone_oe(300 + seed, gusts.LEVELS["severe"])
        assert own.noise_model == "white"
        tried += out is not None
        for key, r in (("own", own), ("new", out or own)):
            errs[key].append([abs(getattr(r, a) / truth[a] - 1) for a in ("T", "zeta", "k")])
    assert tried >= 10
    own_med, new_med = np.median(errs["own"], axis=0), np.median(errs["new"], axis=0)
    assert new_med[1] < 0.75 * own_med[1] and new_med[2] < 0.75 * own_med[2], (own_med,
                                                                                new_med)
    for seed in range(3):
        _, own, out = _lone_oe(400 + seed, 0.0)
        assert own.noise_model == "white" and out is None


def test_a_filter_error_fit_from_a_diverged_start_is_restarted():
    """A start far off (an RIVC or output-error fit that diverged: T 50x the truth) leaves
    the filter-error fit stuck on its box or on the ridge where k / (2 T zeta) stays put;
    the restarts from RESTART_T find the truth again (moderate gusts, lone chirps)."""
    from mavid.identify.evidence import problem_of
    from mavid.identify.fem_select import lone_joint

    for seed in (501, 503, 505):
        truth, t, u, y = gusts.flight(np.random.default_rng(seed), gusts.LEVELS["moderate"],
                                      ["chirp"])
        w = max(gusts.windows(t, u, y), key=lambda x: x[0].size)
        prob = problem_of(w, "zoh")[0]
        T0, z0, k0 = 50 * truth["T"], 3.1, 13 * truth["k"]
        stuck = fe.fit_filter_error([(prob.u, prob.y)], prob.dt, T0, z0, k0, 0.0)
        assert abs(stuck.T / truth["T"] - 1) > 0.5
        out = choose([prob], lone_joint(prob, T0, z0, k0, 0.0), 0.3)
        assert out.extra.get("method") == METHOD
        T, zeta, k, _ = out.params()
        assert T == pytest.approx(truth["T"], rel=0.15), seed
        assert zeta == pytest.approx(truth["zeta"], rel=0.25), seed
        assert k == pytest.approx(truth["k"], rel=0.25), seed
