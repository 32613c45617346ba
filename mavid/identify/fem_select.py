"""Choose between the joint RIVC fit (AR noise at the output) and the filter-error fit
(disturbance at the plant input, mavid.identify.filter_error) of the same segments.

Both are prediction-error models of the same samples: RIVC's output error whitened by its AR
polynomial D(q) is the one-step prediction error of a Box-Jenkins model with C = 1, the
filter-error method's innovations are the one-step prediction errors of its Kalman filter.
Their Gaussian log-likelihoods are therefore comparable, and Akaike's criterion picks the
model (parameters counted: the common dynamics, the noise model, each segment's nuisance
terms). Where the disturbance really enters at the plant input (turbulence: forces and
moments inside the loop) the filter-error model wins and its estimates are better (`mavid
bench wind`); where the noise is coloured by something else (output noise, a sensor filter)
the Box-Jenkins model wins and the RIVC fit is kept. Only fits whose residual needed a noise
model are candidates: in calm air (a white residual) the RIVC fit stands unchanged.
"""

from __future__ import annotations

import math

import numpy as np

from mavid.identify import noise
from mavid.identify.filter_error import PLANT, FilterErrorFit, fit_filter_error
from mavid.identify.joint import JointFit, criterion, nuisance_fit, residuals
from mavid.identify.problem import Fit, Problem
from mavid.model import response

METHOD = "filter-error"
# Disturbance components of the filter-error model (a fast, rotary-gust-like one and a slow,
# translational one: one component alone misses roll/pitch gusts, ζ median 4.2 vs 3.3 %).
COMPONENTS = 2


def bj_aic(probs: list[Problem], jf: JointFit) -> float:
    """Akaike's criterion of the RIVC fit as a Box-Jenkins model (inf when undefined)."""
    n = sum(p.n for p in probs)
    cost = criterion(probs, jf.fits, jf.noise)
    order = 0 if jf.noise is None else jf.noise.size - 1
    k = 3 + int(jf.free_delay) + order + 3 * len(probs)
    return n * math.log(cost / n) + 2 * k if cost > 0 and math.isfinite(cost) else math.inf


def fem_aic(fit: FilterErrorFit) -> float:
    """Akaike's criterion of the filter-error fit."""
    return fit.aic() if fit.cost > 0 and math.isfinite(fit.cost) else math.inf


def lone_joint(prob: Problem, T: float, zeta: float, k: float, delay: float) -> JointFit:
    """A single segment's fit (T [s], zeta, k, delay [s]) as a one-segment JointFit: trim and
    initial state by least squares, the AR noise model of its residual."""
    fits = [Fit(nuisance_fit(prob, T, zeta, k, delay)[0], 0.0, delay)]
    jf = JointFit(fits, None, None)
    with np.errstate(all="ignore"):
        d = noise.fit_ar(residuals([prob], fits))
    jf.noise = d if d.size > 1 else None
    return jf


def choose(probs: list[Problem], jf: JointFit, dmax: float) -> JointFit:
    """The filter-error fit as a JointFit when its AIC beats the RIVC fit's `jf`, else `jf`
    (also when jf's residual was white, the input is not held (FOH), or the fit fails).
    jf.extra["selection"] records both criteria either way."""
    if jf.noise is None or any(p.hold != "zoh" for p in probs):
        return jf
    T, zeta, k, delay = jf.params()
    data = [(p.u, p.y) for p in probs]
    try:
        with np.errstate(all="ignore"):
            g = fit_filter_error(data, probs[0].dt, T, zeta, k, max(delay, 0.0),
                                 components=COMPONENTS, max_delay=dmax)
    except (ValueError, ArithmeticError, np.linalg.LinAlgError):
        g = None
    if g is None or _stuck(g, T, zeta):
        g = _restarted(data, probs[0].dt, dmax, g)
    if g is None:
        return jf
    a_bj, a_fem = bj_aic(probs, jf), fem_aic(g)
    jf.extra["selection"] = {"aic_rivc": a_bj, "aic_filter_error": a_fem}
    if not (a_fem < a_bj and g.cov is not None and np.all(np.isfinite(g.cov))
            and g.T > 0 and g.zeta > 0):
        return jf
    fits = [Fit(nuisance_fit(p, g.T, g.zeta, g.k, g.delay)[0], 0.0, g.delay) for p in probs]
    out = JointFit(fits, _p_cov(g), jf.noise, converged=g.success, cost=g.cost,
                   iterations=g.nfev, free_delay=True)
    out.extra.update(jf.extra, method=METHOD, delay_var=float(g.cov[3, 3]),
                     disturbance={"tau_d": list(g.tau_d), "q": list(g.q)},
                     rivc=dict(zip(("T", "zeta", "k"), (T, zeta, k), strict=True)))
    return out


#: Starts [s] of T when the fit from the RIVC estimate is stuck: each reaches e^+-3 (x20)
#: of itself, so together they span 12 ms .. 50 s.
RESTART_T = (0.25, 0.8, 2.5)
RESTART_ZETA = 0.7
STUCK_ZETA = 2.5  # a start beyond: no channel of the bench's flights came out above 1.7
SCREEN_NFEV = 10  # evaluations of each restart before the best one is followed through


def _stuck(g: FilterErrorFit, T0: float, zeta0: float) -> bool:
    """Whether the fit from (T0 [s], zeta0) is to be checked against restarts: it started
    from a zeta beyond STUCK_ZETA (an RIVC or output-error fit that diverged: a lone sweep on
    a velocity channel in moderate gusts gave T 167 s, whose box, T e^+-3 of the start,
    excludes the truth of 0.8 s; from 0.8 s it finds 0.82 s), or it failed or ran into its
    box without sliding towards one dominant pole. Fits that slide there (zeta beyond
    STUCK_ZETA: a climb rate's, T 0.03 s and zeta 8.5 from any start) are left alone: the
    restarts found the same and cost a live drop report 1-2 s each."""
    if not 0.02 < zeta0 < STUCK_ZETA:
        return True
    lt = math.log(g.T / T0) if g.T > 0 and T0 > 0 else math.inf
    failed = (not g.success or abs(lt) > 2.9 or not 0.011 < g.zeta < 9.9 or g.cov is None
              or not np.all(np.isfinite(g.cov)))
    return bool(failed and not g.zeta > STUCK_ZETA)


def _restarted(data: list, dt: float, dmax: float,
               first: FilterErrorFit | None) -> FilterErrorFit | None:
    """The best of the filter-error fits from RESTART_T (zeta 0.7, k of either sign by least
    squares on the start's unit-gain response): each screened for SCREEN_NFEV evaluations
    (a start whose gain has the wrong sign stalls near k = 0 at a clearly higher cost), the
    best followed through; `first` stays if it is cheaper."""
    starts = []
    for T0 in RESTART_T:
        k0 = _gain(data, dt, T0, RESTART_ZETA)
        for kk in (k0, -k0):
            try:
                with np.errstate(all="ignore"):
                    g = fit_filter_error(data, dt, T0, RESTART_ZETA, kk, 0.0,
                                         components=COMPONENTS, max_delay=dmax,
                                         max_nfev=SCREEN_NFEV)
            except (ValueError, ArithmeticError, np.linalg.LinAlgError):
                continue
            if math.isfinite(g.cost):
                starts.append((g.cost, T0, kk))
    if not starts:
        return first
    _, T0, kk = min(starts)
    try:
        with np.errstate(all="ignore"):
            g = fit_filter_error(data, dt, T0, RESTART_ZETA, kk, 0.0, components=COMPONENTS,
                                 max_delay=dmax)
    except (ValueError, ArithmeticError, np.linalg.LinAlgError):
        return first
    return g if first is None or not g.cost >= first.cost else first


def _gain(data: list, dt: float, T: float, zeta: float) -> float:
    """Least-squares gain of the responses y on the unit-gain model's response to u
    (zero-mean, stick held), over every segment; 1 when undefined."""
    num = den = 0.0
    for u, y in data:
        s = response(T, zeta, 1.0, 0.0, 0.0, np.asarray(u, float) - np.mean(u), dt)
        s -= np.mean(s)
        num += float(s @ (np.asarray(y, float) - np.mean(y)))
        den += float(s @ s)
    k = num / den if den > 0 else math.nan
    return k if math.isfinite(k) and k != 0 else 1.0


def choice_variance(jf: JointFit) -> dict[str, float]:
    """Per parameter the variance the choice of noise model adds to a filter-error fit:
    (half the difference of its estimate and the RIVC one)^2, the two models' spread
    (zero for a RIVC fit). Without it a filter-error fit whose narrower covariance
    missed a bias both models do not share would be trusted (bench wind --seed 7, light,
    vy: zeta 15.1 % off, +-11.8 %; RIVC's estimate 5.6 % off)."""
    ref = jf.extra.get("rivc") if jf.extra.get("method") == METHOD else None
    if ref is None:
        return {"T": 0.0, "zeta": 0.0, "k": 0.0}
    T, zeta, k, _ = jf.params()
    return {a: ((v - ref[a]) / 2) ** 2 for a, v in zip(("T", "zeta", "k"), (T, zeta, k),
                                                      strict=True)}


def _p_cov(g: FilterErrorFit) -> np.ndarray:
    """The covariance of (T, zeta, k, delay) mapped to JointFit's [p1, p2, k, delay]
    (p1 = T^2, p2 = 2 T zeta)."""
    J = np.eye(PLANT)
    J[0, 0] = 2 * g.T
    J[1, 0], J[1, 1] = 2 * g.zeta, 2 * g.T
    return J @ g.cov @ J.T
