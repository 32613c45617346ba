"""Turn estimated parameters into an Identification: re-simulation, fit %, intervals, warnings."""

from __future__ import annotations

import math

import numpy as np

from mavid.identify.covariance import interval
from mavid.identify.problem import Problem, simulate_window
from mavid.identify.result import (
    MIN_FIT_PERCENT,
    NAN_CI,
    REASON_LOW_FIT,
    REASON_UNRESOLVED,
    Identification,
    nrmse_fit,
)
from mavid.numfmt import fit_text, num_text

# Output-error parameter vector used by the OE fit and the re-simulation.
OE_NAMES = ("T", "zeta", "k", "bias", "delay", "e0", "e1")


def oe_output(prob: Problem, x: np.ndarray) -> np.ndarray:
    """Model output for x = [T, zeta, k, bias, delay, y(0) - bias, dy/dt(0)] on the interval."""
    T, zeta, k, b, d, e0, e1 = x
    return simulate_window(prob, T, zeta, k, d, b, (e0, e1))


def build(prob: Problem, t: np.ndarray, x: np.ndarray, var: dict[str, float], method: str,
          delay_free: bool, extra_warnings: list[str | tuple[str, str]] | None = None,
          yhat: np.ndarray | None = None) -> Identification:
    """Identification for OE parameters x with variances var[T|zeta|k|delay]; yhat: x's
    model output when the caller has simulated it already. extra_warnings: messages, or
    (message, reason code) pairs."""
    T, zeta, k, b, d = (float(v) for v in x[:5])
    if yhat is None:
        yhat = oe_output(prob, x)
    r = prob.y - yhat
    res = Identification(
        T=T, zeta=zeta, k=k, delay=d, bias=b,
        T_ci=interval(T, var["T"]), zeta_ci=interval(zeta, var["zeta"]),
        k_ci=interval(k, var["k"]),
        delay_ci=interval(d, var["delay"]) if delay_free else (d, d),
        fit_percent=nrmse_fit(prob.y, yhat),
        residual_rms=float(np.sqrt(np.mean(r * r))),
        n_samples=prob.n, method=method,
        t_start=float(t[prob.start]), t_end=float(t[prob.start + prob.n - 1]),
        t=t[prob.start : prob.start + prob.n], y=prob.y, y_model=yhat, u=prob.u,
    )
    for w in extra_warnings or []:
        message, code = w if isinstance(w, tuple) else (w, "")
        res.warn(message, code=code)
    quality_warnings(res)
    return res


def quality_warnings(res: Identification) -> None:
    """The checks every method's result gets: negative damping, wide intervals, low fit."""
    dt = float(res.t[1] - res.t[0]) if res.t is not None and res.t.size > 1 else math.nan
    for message, untrustworthy, code in parameter_warnings(
            res.T, res.zeta, res.k, res.T_ci, res.zeta_ci, res.k_ci, dt, res.delay,
            exact=res.fit_percent >= 99.9, fixed=res.fixed):
        res.warn(message, untrustworthy, code=code)
    if not math.isfinite(res.fit_percent):
        res.warn("fit % undefined: the response is constant")
    elif res.fit_percent < MIN_FIT_PERCENT:
        res.warn(f"fit {fit_text(res.fit_percent)} % is below {MIN_FIT_PERCENT:.0f} %: the "
                 "second-order model explains the response poorly", code=REASON_LOW_FIT)


def parameter_warnings(T: float, zeta: float, k: float, T_ci: tuple[float, float],
                       zeta_ci: tuple[float, float], k_ci: tuple[float, float], dt: float,
                       delay: float = 0.0, exact: bool = False,
                       fixed: tuple[str, ...] = ()) -> list[tuple[str, bool, str]]:
    """(message, untrustworthy, reason code: REASON_* or "" for the default) for parameters
    T [s], zeta, k with 95 % intervals, sampled every dt [s]: the checks on the numbers
    alone (shared by the batch fits and `mavid live`). Parameters in `fixed` are held by the
    method (paper: k = 1): their intervals are not judged."""
    out: list[tuple[str, bool, str]] = []
    if zeta < 0:
        out.append((f"negative damping ratio zeta={zeta:.3g}: the identified model is unstable",
                    True, ""))
    if T < 2 * dt:
        out.append((f"T={T:.3g} s is shorter than two samples ({2 * dt:.3g} s): not "
                    "resolvable at this sample rate", True, REASON_UNRESOLVED))
    if delay < -0.5 * dt:
        out.append((f"delay {delay:.3g} s is negative: the logged stick lags the response "
                    "(timestamps skewed, or the input is sampled after the step)", False, ""))
    for name, val, ci in (("T", T, T_ci), ("zeta", zeta, zeta_ci), ("k", k, k_ci)):
        if name in fixed:
            continue
        if ci is NAN_CI or not all(math.isfinite(c) for c in ci):
            out.append((f"{name}: confidence interval could not be computed (ill-conditioned)",
                        True, ""))
        elif ci[1] - ci[0] <= 1e-9 * abs(val) and not exact:
            out.append((f"{name}: 95 % interval is degenerate (zero width on inexact data)",
                        True, ""))
        elif ci[1] - ci[0] > abs(val):
            out.append((f"{name}: 95 % interval [{num_text(ci[0])}, {num_text(ci[1])}] is "
                        f"wider than the estimate {num_text(val)}", True, ""))
    return out
