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
    try:
        with np.errstate(all="ignore"):
            g = fit_filter_error([(p.u, p.y) for p in probs], probs[0].dt, T, zeta, k,
                                 max(delay, 0.0), components=COMPONENTS, max_delay=dmax)
    except (ValueError, ArithmeticError, np.linalg.LinAlgError):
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
