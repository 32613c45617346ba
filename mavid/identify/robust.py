"""method="default": SVF least squares -> SRIVC, the delay chosen by forward selection.

The no-delay model is fitted first; one SRIVC step with the delay column tests whether a delay
is within max(1.96, sqrt(ln N)) standard errors of zero (BIC-like). Only a significant delay
pays for the whole-sample delay scan and the joint iterations; if the joint fit's delay then
turns out insignificant after all, the model is refitted with none (fewer free parameters,
lower variance of T and zeta). The reported delay_ci is always the free fit's interval, so the
uncertainty stays visible.
"""

from __future__ import annotations

import math

import numpy as np

from mavid.errors import IdentificationError
from mavid.identify.covariance import Z95
from mavid.identify.outcome import build
from mavid.identify.result import Identification
from mavid.identify.srivc import (
    Fit,
    Problem,
    delay_start,
    initial_fit,
    oe_params,
    output_cost,
    score_tests,
    srivc,
)


def default_max_delay(prob: Problem, max_delay: float | None) -> float:
    """Delay search limit [s]: min(0.5 s, 20 % of the interval) unless given."""
    return max_delay if max_delay is not None else min(0.5, 0.2 * prob.n * prob.dt)


def _variances(f: Fit) -> dict[str, float]:
    """Variances of T, zeta, k, delay by the delta method on the SRIVC covariance."""
    c = f.covariance()
    p1, p2 = f.theta[0], f.theta[1]
    if c is None or not p1 > 0:
        return {"T": math.nan, "zeta": math.nan, "k": math.nan, "delay": math.nan}
    T = math.sqrt(p1)
    gz = np.array([-p2 / (4 * p1**1.5), 1 / (2 * T)])
    return {"T": c[0, 0] / (4 * p1), "zeta": float(gz @ c[:2, :2] @ gz), "k": c[2, 2],
            "delay": c[6, 6]}


def fit(prob: Problem, t: np.ndarray, name: str, delay: float | None = None,
        max_delay: float | None = None) -> Identification:
    """Identify T, zeta, k, bias and (unless `delay` is given) the delay on one interval."""
    free = delay is None
    dmax = default_max_delay(prob, max_delay)
    f = initial_fit(prob, dmax, False, 0.0 if free else float(delay))
    if f is None:
        raise IdentificationError(f"{name}: the filtered sums are singular for every filter "
                                  "bandwidth (input and output carry no usable information)")
    warnings: list[str] = []
    # BIC-like threshold (sqrt(ln N) sigma, at least 1.96): a spurious delay costs accuracy
    # in T and zeta, a real one of a few samples still passes.
    z_keep = max(Z95, math.sqrt(math.log(prob.n)))
    if free:
        # Forward selection from the smallest model: at rest, no delay. One SRIVC step with
        # the initial state and the delay column free tests both (first order in the delay)
        # before any larger model's iterations are paid for.
        g = srivc(prob, Fit(f.theta.copy(), f.rss, 0.0), False, dmax, 0.0, rest=True)
        sc = score_tests(g) if g.converged and g.theta[0] > 0 else None
        # No usable at-rest fit: try the free initial state next, still without a delay.
        at_rest, no_delay, dvar = (sc[0] <= 2 * math.log(prob.n), sc[1] <= z_keep**2,
                                   sc[2]) if sc is not None else (False, True, math.nan)
        free_fit = None
        if at_rest and no_delay and not _good_fit(prob, g):
            free_fit = srivc(prob, Fit(f.theta.copy(), f.rss, 0.0), False, dmax, 0.0)
            at_rest = _bic_keeps_rest(prob, g, free_fit)
        if at_rest and no_delay:
            return _result(prob, t, name, g, {**_variances(g), "delay": dvar}, True, dmax,
                           warnings)
        if no_delay:
            # Not at rest: the free initial state, no delay, from stage 1 (not from the
            # at-rest fit: that one answered another question).
            g = free_fit or srivc(prob, Fit(f.theta.copy(), f.rss, 0.0), False, dmax, 0.0)
            probe = _probe(prob, g, dmax, z_keep)
            if probe is not None and probe[1]:
                return _result(prob, t, name, g, {**_variances(g), "delay": probe[0]}, True,
                               dmax, warnings)
        f = delay_start(prob, f, dmax)
    f = srivc(prob, f, free, dmax, max_step=2 * prob.dt)
    var = _variances(f)
    delay_ci_var = var["delay"]
    if free and math.isfinite(var["delay"]) and abs(f.delay) <= z_keep * math.sqrt(var["delay"]):
        # The delay is not distinguishable from zero: fix it there.
        # Starting from the free fit, a few steps settle the small change (cheap).
        g = srivc(prob, Fit(f.theta.copy(), f.rss, 0.0), False, dmax, 0.0, max_iter=6)
        if g.converged and g.theta[0] > 0:
            f, var = g, _variances(g)
            var["delay"] = delay_ci_var
    f, rest = _prefer_rest(prob, f, dmax)
    if rest:
        var = {**_variances(f), "delay": var["delay"]}
    return _result(prob, t, name, f, var, free, dmax, warnings)


# Real data: a poor model's misfit looks like strongly coloured noise, which the tests
# forgive. Below this NRMSE fit (%) an at-rest model must also win on BIC of the output error.
GOOD_FIT = 90.0


def _cost(prob: Problem, f: Fit) -> float:
    """f's output error, simulated once."""
    if f.cost is None:
        f.cost = output_cost(prob, f)
    return f.cost


def _good_fit(prob: Problem, f: Fit) -> bool:
    """NRMSE fit (%) of f's re-simulation >= GOOD_FIT (signals are mean-removed)."""
    den = float(prob.y @ prob.y)
    return den > 0 and 100.0 * (1.0 - math.sqrt(_cost(prob, f) / den)) >= GOOD_FIT


def _bic_keeps_rest(prob: Problem, rest_fit: Fit, free_fit: Fit) -> bool:
    """BIC n ln(cost / n) + p ln n prefers the at-rest model (4 parameters) to the free one
    (6), or the free one is no model."""
    if not free_fit.theta[0] > 0:
        return True
    n = prob.n

    def bic(f: Fit, p: int) -> float:
        return n * math.log(max(_cost(prob, f), 1e-300) / n) + p * math.log(n)

    return bic(rest_fit, 4) <= bic(free_fit, 6)


def _probe(prob: Problem, f: Fit, dmax: float, z_keep: float) -> tuple[float, bool] | None:
    """(delay variance, delay insignificant) by one SRIVC step from f with the delay column,
    or None when f is no usable model."""
    if not (f.converged and f.theta[0] > 0):
        return None
    p = prob.srivc_step(f, True, dmax, dmax)
    cov = p.covariance() if p is not None else None
    if cov is None or not math.isfinite(cov[6, 6]):
        return None
    return float(cov[6, 6]), abs(p.delay - f.delay) <= z_keep * math.sqrt(cov[6, 6])


def rest_statistic(prob: Problem, f: Fit) -> float:
    """Chi-square (2 dof) of the fit's initial state against rest in equilibrium
    (dy/dt(0) = 0, y(0) = k u_before + bias); nan when the covariance is unknown."""
    c = f.covariance()
    p1, p2, k, b, c0, c1 = f.theta
    if c is None or not p1 > 0:
        return math.nan
    ub = prob.u_before(f.delay)
    # ydot0 = c0/p1 - p2 c1/p1^2 and y0 - k ub - b = c1/p1 - k ub - b, over [p1, p2, k, b, c0, c1]
    G = np.array([[-c0 / p1**2 + 2 * p2 * c1 / p1**3, -c1 / p1**2, 0, 0, 1 / p1, -p2 / p1**2],
                  [-c1 / p1**2, 0, -ub, -1, 0, 1 / p1]])
    g = np.array([c0 / p1 - p2 * c1 / p1**2, c1 / p1 - k * ub - b])
    S = G @ c[:6, :6] @ G.T
    try:
        return float(g @ np.linalg.solve(S, g))
    except np.linalg.LinAlgError:
        return math.nan


def _prefer_rest(prob: Problem, f: Fit, dmax: float) -> tuple[Fit, bool]:
    """Backward elimination of the initial state: a window that starts at rest (the usual
    trial: the step comes after a quiet lead-in) gives T and zeta with two fewer nuisance
    parameters. BIC-like threshold 2 ln N for the two dropped parameters. The delay is kept."""
    chi2 = rest_statistic(prob, f)
    if not (math.isfinite(chi2) and chi2 <= 2 * math.log(prob.n)):
        return f, False
    g = srivc(prob, Fit(f.theta.copy(), f.rss, f.delay), False, dmax, 0.0, max_iter=8,
              rest=True)
    if not (g.converged and g.theta[0] > 0):
        return f, False
    if not _good_fit(prob, g) and not _bic_keeps_rest(prob, g, f):
        return f, False
    return g, True


def _result(prob: Problem, t: np.ndarray, name: str, f: Fit, var: dict[str, float],
            free: bool, dmax: float, warnings: list[str]) -> Identification:
    if free and dmax > 0 and f.delay >= dmax - prob.dt:
        warnings.append(f"delay {f.delay:.3f} s is at the search limit {dmax:.3f} s")
    if not f.converged:
        warnings.append("SRIVC iterations did not converge")
    p1 = f.theta[0]
    if not p1 > 0:
        raise IdentificationError(f"{name}: T^2 estimate {p1:.3g} <= 0 - no real time constant "
                                  "(the response is not second-order-like or not excited)")
    T, zeta, k, b, e0, e1 = oe_params(f.theta)
    x = np.array([T, zeta, k, b, f.delay, e0, e1])
    res = build(prob, t, x, var, "default", free, warnings)
    res.initial_state = "rest" if f.rest else "estimated"
    return res
