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
from mavid.identify import joint, noise
from mavid.identify.covariance import Z95, tz_variances
from mavid.identify.outcome import build
from mavid.identify.problem import Fit, Problem, default_max_delay, oe_params
from mavid.identify.result import REASON_UNCONVERGED, Identification
from mavid.identify.srivc import (
    delay_freed,
    delay_start,
    initial_fit,
    output_cost,
    score_tests,
    srivc,
)
from mavid.identify.trust import PARAMS


def _variances(f: Fit) -> dict[str, float]:
    """Variances of T, zeta, k, delay by the delta method on the SRIVC covariance."""
    c = f.covariance()
    p1, p2 = f.theta[0], f.theta[1]
    if c is None or not p1 > 0:
        return {"T": math.nan, "zeta": math.nan, "k": math.nan, "delay": math.nan}
    vT, vz = tz_variances(p1, p2, c[0, 0], c[0, 1], c[1, 1])
    return {"T": vT, "zeta": vz, "k": c[2, 2], "delay": c[6, 6]}


def _marginal(prob: Problem, g: Fit, var: dict[str, float], dmax: float) -> dict[str, float]:
    """Variances of a fit whose delay was fixed (dropped as insignificant, or held while the
    initial state was dropped), as the model that frees it sees them: the free model's
    variance (its covariance with T, zeta, k counted) plus the squared shift of one
    free-delay step. A dropped delay of under a sample is often real (telemetry, actuators):
    conditional on zero, T was +7 % off with 38 % coverage; held, T covered 75 %.
    An at-rest fit's own last step gives that step without refiltering (delay_freed)."""
    p = delay_freed(g, dmax, prob.dt)
    if p is None:
        p, _ = prob.srivc_step(g, True, dmax, dmax, rest=g.rest)
    if p is None or not p.theta[0] > 0:
        return var
    vf = _variances(p)
    out = dict(var)
    old, new = oe_params(g.theta)[:3], oe_params(p.theta)[:3]
    for name, a, b in zip(PARAMS, old, new, strict=True):
        if math.isfinite(vf[name]) and math.isfinite(var[name]):
            out[name] = max(var[name], vf[name]) + (b - a) ** 2
    return out


def fit(prob: Problem, t: np.ndarray, name: str, delay: float | None = None,
        max_delay: float | None = None, select_delay: bool = True) -> Identification:
    """Identify T, zeta, k, bias and (unless `delay` is given) the delay on one interval.

    Stages: stage 1 (SVF least squares), the no-delay models (at rest, then the free initial
    state), the delay (scan and joint iterations, dropped again when insignificant), the
    at-rest preference, and the noise model (RIVC when the residual is coloured).
    select_delay=False: the delay stays free (no forward selection, never dropped)."""
    free = delay is None
    dmax = default_max_delay(prob, max_delay)
    f = initial_fit(prob, dmax, False, 0.0 if free else float(delay))
    if f is None:
        raise IdentificationError(f"{name}: the filtered sums are singular for every filter "
                                  "bandwidth (input and output carry no usable information)")
    # BIC-like threshold (sqrt(ln N) sigma, at least 1.96): a spurious delay costs accuracy
    # in T and zeta, a real one of a few samples still passes.
    z_keep = max(Z95, math.sqrt(math.log(prob.n)))
    if free and select_delay:
        chosen = _no_delay_stage(prob, f, dmax, z_keep)
        if chosen is not None:
            return _result(prob, t, name, *chosen, free, dmax)
    if free:
        f = delay_start(prob, f, dmax)
    f, var = _delay_stage(prob, f, free, dmax, z_keep if select_delay else 0.0)
    f, rest = _prefer_rest(prob, f, dmax)
    if rest:  # refitted at its delay: the variances still count the delay's uncertainty
        var = _marginal(prob, f, {**_variances(f), "delay": var["delay"]}, dmax) if free \
            else {**_variances(f), "delay": var["delay"]}
    return _result(prob, t, name, f, var, free, dmax)


def _restart(f: Fit, delay: float) -> Fit:
    """A fresh iterate with f's parameters at `delay`."""
    return Fit(f.theta.copy(), f.rss, delay)


def _no_delay_stage(prob: Problem, f: Fit, dmax: float,
                    z_keep: float) -> tuple[Fit, dict[str, float]] | None:
    """Forward selection from the smallest model: at rest, no delay. One SRIVC step with the
    initial state and the delay column free tests both (first order in the delay) before any
    larger model's iterations are paid for. The chosen no-delay fit and its variances, or
    None when the data ask for a delay."""
    g = srivc(prob, _restart(f, 0.0), dmax=dmax, rest=True)
    sc = score_tests(g) if g.converged and g.theta[0] > 0 else None
    # No usable at-rest fit: try the free initial state next, still without a delay.
    at_rest, no_delay, dvar = (sc[0] <= 2 * math.log(prob.n), sc[1] <= z_keep**2,
                               sc[2]) if sc is not None else (False, True, math.nan)
    free_fit = None
    if at_rest and no_delay and not _good_fit(prob, g):
        free_fit = srivc(prob, _restart(f, 0.0), dmax=dmax)
        at_rest = _bic_keeps_rest(prob, g, free_fit)
    if at_rest and no_delay:
        return g, _marginal(prob, g, {**_variances(g), "delay": dvar}, dmax)
    if not no_delay:
        return None
    # Not at rest: the free initial state, no delay, from stage 1 (not from the at-rest fit:
    # that one answered another question).
    g = free_fit or srivc(prob, _restart(f, 0.0), dmax=dmax)
    probe = _probe(prob, g, dmax, z_keep)
    if probe is not None and probe[1]:
        return g, _marginal(prob, g, {**_variances(g), "delay": probe[0]}, dmax)
    return None


def _delay_stage(prob: Problem, f: Fit, free: bool, dmax: float,
                 z_keep: float) -> tuple[Fit, dict[str, float]]:
    """Joint SRIVC iterations with the delay (free unless fixed); a free delay within
    z_keep standard errors of zero is fixed there again. The delay's variance stays the free
    fit's."""
    f = srivc(prob, f, dmax=dmax, free_delay=free, max_step=2 * prob.dt)
    var = _variances(f)
    if free and math.isfinite(var["delay"]) and abs(f.delay) <= z_keep * math.sqrt(var["delay"]):
        # Starting from the free fit, a few steps settle the small change (cheap).
        g = srivc(prob, _restart(f, 0.0), dmax=dmax, max_iter=6)
        if g.converged and g.theta[0] > 0:
            f, var = g, _marginal(prob, g, {**_variances(g), "delay": var["delay"]}, dmax)
    return f, var


def _noise_stage(prob: Problem, f: Fit, var: dict[str, float], dmax: float,
                 free: bool) -> tuple[Fit, dict[str, float], str, np.ndarray | None]:
    """RIVC with an AR noise model when the residual of f is significantly coloured (the
    initial-state model kept, the delay moved with the other parameters unless it was
    fixed); (fit, variances, 'white' or 'AR(p)', the fit's model output when known)."""
    if not (f.theta[0] > 0 and math.isfinite(f.delay)):
        return f, var, "white", None
    yhat = f.output
    if yhat is None:
        with np.errstate(all="ignore"):
            yhat = prob.model_output(f.theta, f.delay)
    jf = joint.with_noise_model([prob], joint.JointFit([f], free_delay=free), dmax=dmax,
                                max_step=2 * prob.dt if free else 0.0, es=[prob.y - yhat])
    if jf.noise is None or not jf.converged:
        return f, var, "white", yhat
    v = jf.variances()
    return jf.fits[0], {**v, "delay": v["delay"] if free else var["delay"]}, \
        noise.describe(jf.noise), None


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
    p, _ = prob.srivc_step(f, True, dmax, dmax)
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
    parameters. BIC-like threshold 2 ln N for the two dropped parameters. The delay is kept
    (refitting it at rest too wanders on short windows: T 0.09 -> 0.24 s, zeta 2.1)."""
    chi2 = rest_statistic(prob, f)
    if not (math.isfinite(chi2) and chi2 <= 2 * math.log(prob.n)):
        return f, False
    g = srivc(prob, _restart(f, f.delay), dmax=dmax, max_iter=8, rest=True)
    if not (g.converged and g.theta[0] > 0):
        return f, False
    if not _good_fit(prob, g) and not _bic_keeps_rest(prob, g, f):
        return f, False
    return g, True


def _result(prob: Problem, t: np.ndarray, name: str, f: Fit, var: dict[str, float],
            free: bool, dmax: float) -> Identification:
    f, var, noise_model, yhat = _noise_stage(prob, f, var, dmax, free)
    warnings: list[str | tuple[str, str]] = []
    if free and dmax > 0 and f.delay >= dmax - prob.dt:
        warnings.append(f"delay {f.delay:.3f} s is at the search limit {dmax:.3f} s")
    if not f.converged:
        warnings.append(("SRIVC iterations did not converge", REASON_UNCONVERGED))
    p1 = f.theta[0]
    if not p1 > 0:
        raise IdentificationError(f"{name}: T^2 estimate {p1:.3g} <= 0 - no real time constant "
                                  "(the response is not second-order-like or not excited)")
    T, zeta, k, b, e0, e1 = oe_params(f.theta)
    x = np.array([T, zeta, k, b, f.delay, e0, e1])
    res = build(prob, t, x, var, "default", free, warnings, yhat=yhat)
    res.initial_state = "rest" if f.rest else "estimated"
    res.noise_model = noise_model
    return res
