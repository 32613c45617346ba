"""One analysis interval as the default estimator sees it: the samples, their filtered sums and
the solve (mavid.identify.srivc runs the stages over it).

`Problem` holds the input/output window, the state-variable-filter regressors and their sums
(through the C kernel when built, numpy otherwise); `Fit` is one stage's parameter vector with
its cost and covariance; `solve_sums` is the small normal-equation solve every stage shares.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np
from scipy import linalg

from mavid import lti2
from mavid.identify import kernel
from mavid.identify.covariance import correlation_inflation, gram
from mavid.identify.linsolve import solve_small
from mavid.identify.svf import Prefilter
from mavid.model import response, state_matrices


@dataclass(slots=True)
class Fit:
    """theta = [p1, p2, k, bias, c0, c1] at `delay` [s]; rss of the filtered equation error."""

    theta: np.ndarray
    rss: float
    delay: float
    converged: bool = True
    iterations: int = 0
    cov_parts: tuple | None = field(default=None, repr=False)
    cost: float | None = None  # output error of this iterate, once known
    output: np.ndarray | None = field(default=None, repr=False)  # its model output, if simulated
    prefilter: Prefilter | None = field(default=None, repr=False)  # stage 1's filter
    rest: bool = False  # the initial state is equilibrium, not fitted
    _inflation: float | None = field(default=None, repr=False)
    # At-rest fits: the left-out columns (F delta, sF delta, sF u_d) with X, Z, residual
    score_parts: tuple | None = field(default=None, repr=False)
    # (X, Z, r, raw solution, level, ub) of the solved step (see `system`)
    step_parts: tuple | None = field(default=None, repr=False)
    # (Z^T Z, r^T r, n) when already summed (mavid.identify.srivc.step_gram): cov_parts'
    # sums without another pass over the samples
    cov_sums: tuple | None = field(default=None, repr=False)
    score_gram: np.ndarray | None = field(default=None, repr=False)  # srivc.step_gram's sums

    @property
    def system(self) -> tuple | None:
        """The solved step's system (X, Z, target, level, ub): what a multi-segment fit
        combines (the target rebuilt on demand: single-segment fits never need it)."""
        if self.step_parts is None:
            return None
        X, Z, r, raw, level, ub = self.step_parts
        return X, Z, r + X @ raw, level, ub

    def covariance(self) -> np.ndarray | None:
        """SRIVC covariance of [p1, p2, k, bias, c0, c1, delay] (None before any SRIVC step)."""
        if self.cov_parts is None:
            return None
        where, k = self.cov_parts[2], self.cov_parts[3]
        if self.cov_sums is not None:
            return covariance_from_sums(*self.cov_sums, where, k, self.inflation())
        return covariance_matrix(*self.cov_parts, self.inflation())

    def inflation(self) -> float:
        """Variance inflation of this step's coloured residual (computed once)."""
        if self._inflation is None:
            self._inflation = correlation_inflation(self.cov_parts[1])
        return self._inflation


def solve_sums(Z: np.ndarray, X: np.ndarray, target: np.ndarray,
               reference: bool = False, compiled: bool = False) -> np.ndarray | None:
    """theta from the sums Z^T X theta = Z^T target (columns scaled for conditioning).

    LAPACK solves it (fast); reference=True uses the matrix-free elimination the C core
    mirrors (mavid.identify.linsolve), which the tests compare it with. None when singular.
    """
    if compiled and not reference:
        return kernel.solve_sums(Z, X, target)
    scale = np.sqrt(np.einsum("ij,ij->j", X, X))
    scale[scale == 0] = 1.0
    # Scaling the sums, not the n x p columns: the same numbers to rounding, less traffic.
    M, v = (Z.T @ X) / np.outer(scale, scale), (Z.T @ target) / scale
    if reference:
        sol = solve_small(M.tolist(), v.tolist())
        return None if sol is None else np.asarray(sol) / scale
    rs = np.max(np.abs(M), axis=1)
    if not np.all(np.isfinite(M)) or np.any(rs == 0):
        return None
    # The same rule as linsolve.solve_small: rows scaled, partial pivoting, a pivot below
    # 1e-12 of its row scale means singular sums.
    with warnings.catch_warnings():  # a singular factor is reported below, not warned
        warnings.simplefilter("ignore", linalg.LinAlgWarning)
        lu, piv = linalg.lu_factor(M / rs[:, None], check_finite=False)
    if np.min(np.abs(np.diag(lu))) <= 1e-12:
        return None
    sol = linalg.lu_solve((lu, piv), v / rs, check_finite=False)
    return sol / scale if np.all(np.isfinite(sol)) else None


class Problem:
    """One analysis interval: samples [start, start+n) of the full arrays, step dt [s]."""

    def __init__(self, u_full: np.ndarray, y_full: np.ndarray, start: int, n: int, dt: float,
                 hold: str = "zoh", compiled: bool | None = None):
        """hold: the input's intersample behaviour, "zoh" (held) or "foh" (linear);
        compiled: use the C kernel (None: when it is built), False: the numpy reference."""
        self.u_full, self.start, self.n, self.dt, self.hold = u_full, start, n, dt, hold
        self.y = y_full[start : start + n]
        self.u = u_full[start : start + n]
        self._key: Prefilter | None = None
        self._delayed: dict[tuple[float, int], tuple[np.ndarray, float]] = {}
        self.compiled = kernel.available() if compiled is None else compiled
        self._kcols = kernel.Columns(self.y) if self.compiled else None
        self._kstep = kernel.SrivcStep(self.y) if self.compiled else None

    def delayed(self, delay: float, extra: int) -> tuple[np.ndarray, float]:
        """Prefilter.delayed_input over this window, kept per delay (stages and iterations
        revisit the same few delays): shared, so callers must not write into it."""
        key = (delay, extra)
        got = self._delayed.get(key)
        if got is None:
            v, frac = Prefilter.delayed_input(self.u_full, self.start, self.n, delay, self.dt,
                                              extra)
            if len(self._delayed) >= 8:  # a free delay moves every iteration: stay small
                self._delayed.clear()
            got = self._delayed[key] = (v, frac)
        return got

    def _ycols(self, pf: Prefilter) -> tuple[np.ndarray, np.ndarray]:
        if self._key is not pf:
            yf0, yf1, yf2 = pf.foh(self.y)
            g0, g1 = pf.impulse(self.n)
            self._cols = np.column_stack([-yf2, -yf1, np.zeros(self.n), pf.step(self.n), g0, g1])
            self._target = yf0
            self._key = pf
        return self._cols, self._target

    def columns7(self, pf: Prefilter, delay: float) -> tuple[np.ndarray, np.ndarray]:
        """Regressors X (n x 7) and the target F y; the seventh column is s F u_d, the
        delay-sensitivity column. Callers may change X; it and the target stay valid only
        until the next call (the compiled path reuses its buffers)."""
        if self.compiled:
            v, frac = self.delayed(delay, 1)
            return self._kcols(pf.kernel_coef(frac, self.hold), v)
        cols, target = self._ycols(pf)
        X = np.empty((self.n, 7))
        X[:, :6] = cols
        X[:, 2], X[:, 6] = pf.input_filtered(self.u_full, self.start, self.n, delay, self.hold)
        return X, target

    def columns(self, pf: Prefilter, delay: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Regressors X (n x 6), target F y, and s F u_d (the delay-sensitivity column)."""
        X, target = self.columns7(pf, delay)
        return X[:, :6], target, X[:, 6]

    def foh(self, pf: Prefilter, v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(F v, s F v, s^2 F v) of a linearly interpolated signal."""
        return kernel.foh(pf.kernel_coef(0.0), v) if self.compiled else pf.foh(v)

    def u_before(self, delay: float) -> float:
        """The input acting just before the window at this delay (u[0] before the record)."""
        return float(self.delayed(delay, 1)[0][0])

    def rest_frame(self, theta: np.ndarray, delay: float) -> tuple[float, float, np.ndarray]:
        """(u_before, the equilibrium level k u_before + bias, theta with the initial state
        that equilibrium implies) for an at-rest step from theta."""
        ub = self.u_before(delay)
        level = theta[2] * ub + theta[3]
        return ub, level, np.array([theta[0], theta[1], theta[2], theta[3], theta[1] * level,
                                    theta[0] * level])

    def ls(self, pf: Prefilter, delay: float) -> Fit | None:
        X, target, _ = self.columns(pf, delay)
        th = solve_sums(X, X, target, compiled=self.compiled)
        if th is None:
            return None
        r = target - X @ th
        return Fit(th, float(r @ r), delay)

    def model_output(self, theta: np.ndarray, delay: float) -> np.ndarray:
        """Noise-free response of the model theta (with its initial state) on the interval."""
        T, zeta, k, b, e0, e1 = oe_params(theta)
        return simulate_window(self, T, zeta, k, delay, b, (e0, e1))

    def srivc_step(self, fit: Fit, free_delay: bool, max_step: float,
                   dmax: float, rest: bool = False) -> tuple[Fit | None, float]:
        """One SRIVC iteration: prefilter 1/A, instruments from the model output. Returns the
        next iterate (None when the sums are singular or the prefilter unusable) and the
        output error of the input iterate `fit` (inf when not computed).

        rest=True: the window starts at rest in equilibrium (dy/dt = 0, y = y_eq = k u_before
        + bias), so the initial state is no free parameter. The regression then runs on
        deviations from the current iterate's equilibrium (u - u_before, y - y_eq), where the
        only initial-state term, b'(F + p2 F + p1 sF) of a step, comes with the small residual
        level b' and vanishes at convergence (the delay stays fixed)."""
        theta, delay = fit.theta, fit.delay
        pf, exact = stable_prefilter(theta[0], theta[1], self.dt)
        if pf is None:
            return None, math.inf
        if self.compiled:
            return self._compiled_step(fit, pf, exact, free_delay, max_step, dmax, rest)
        X7, target = self.columns7(pf, delay)
        X, uf1 = X7[:, :6], X7[:, 6]
        ub = level = 0.0
        if rest:
            ub, level, theta = self.rest_frame(theta, delay)
            f1, g0, g1 = X[:, 3].copy(), X[:, 4], X[:, 5]  # F 1, sF 1, s^2 F 1
            target = target - level * f1
            X[:, 0] += level * g1
            X[:, 1] += level * g0
            X[:, 2] -= ub * f1
            X[:, 3] = f1 + theta[1] * g0 + theta[0] * g1  # columns 4, 5 go unused
            uf1 -= ub * g0  # sF (u - u_before)
        if exact and rest:
            xhat = X[:, 2] * theta[2]  # deviation from the level; b' = 0 at this iterate
        elif exact:
            # With F = 1/A the filtered regressors already hold the model output:
            # x_hat = (k u_d + bias + initial-state terms)/A, no simulation needed.
            xhat = X[:, 2:6] @ theta[2:6]
        else:
            xhat = self.model_output(theta, delay) - level
        e = self.y - level - xhat
        cost = float(e @ e) if np.isfinite(e).all() else math.inf  # of the input iterate
        xf0, xf1, xf2 = self.foh(pf, xhat)
        where = columns_used(rest, free_delay)
        X = X7[:, where]
        Z = X.copy()
        Z[:, 0], Z[:, 1] = -xf2, -xf1
        th = solve_sums(Z, X, target)
        if th is None:
            return None, cost
        r = target - X @ th
        W = np.column_stack([g0, g1, uf1]) if rest else None
        return self.finish(th, X, Z, r, W, where, rest, level, ub, delay, free_delay,
                            max_step, dmax), cost

    def _compiled_step(self, fit: Fit, pf: Prefilter, exact: bool, free_delay: bool,
                       max_step: float, dmax: float, rest: bool) -> tuple[Fit | None, float]:
        """srivc_step's body in one call of the C kernel (the numpy body is the reference)."""
        theta, delay = fit.theta, fit.delay
        ub, level, theta = self.rest_frame(theta, delay) if rest else (0.0, 0.0, theta)
        xsim = None if exact else self.model_output(theta, delay)
        v, frac = self.delayed(delay, 1)
        th, cost, X, Z, r, W = self._kstep(pf.kernel_coef(frac, self.hold), v, theta, rest,
                                           ub, xsim, free_delay)
        if th is None:
            return None, cost
        return self.finish(th, X, Z, r, W, columns_used(rest, free_delay), rest, level, ub,
                            delay, free_delay, max_step, dmax), cost

    def finish(self, th: np.ndarray, X: np.ndarray, Z: np.ndarray, r: np.ndarray,
                W: np.ndarray | None, where: list[int], rest: bool, level: float, ub: float,
                delay: float, free_delay: bool, max_step: float, dmax: float) -> Fit:
        """The Fit of one solved SRIVC step (six-parameter form, delay moved by its column)."""
        eta = th[-1] if free_delay else 0.0
        raw = th
        if rest:  # back to the six-parameter form, the initial state implied by equilibrium
            y0 = level + th[3]
            th = np.array([th[0], th[1], th[2], y0 - th[2] * ub, th[1] * y0, th[0] * y0])
        new_delay = delay
        if free_delay:
            k = th[2]
            step = -eta / k if k != 0 else 0.0
            new_delay = min(max(delay + max(-max_step, min(max_step, step)), -self.dt), dmax)
        out = Fit(th[:6], float(r @ r), new_delay, rest=rest)
        out.cov_parts = (Z, r, where, th[2])
        out.step_parts = (X, Z, r, raw, level, ub)
        if rest and not free_delay and W is not None:
            out.score_parts = (W, X, Z, r)
        return out


def default_max_delay(prob: Problem, max_delay: float | None) -> float:
    """Delay search limit [s]: min(0.5 s, 20 % of the interval) unless given."""
    return max_delay if max_delay is not None else min(0.5, 0.2 * prob.n * prob.dt)


def columns_used(rest: bool, free_delay: bool) -> list[int]:
    """Which of [p1, p2, k, bias, c0, c1, delay] a step's columns estimate."""
    return ([0, 1, 2, 3] if rest else [0, 1, 2, 3, 4, 5]) + ([6] if free_delay else [])


def covariance_matrix(Z: np.ndarray, r: np.ndarray, where: list[int], k: float,
                inflation: float) -> np.ndarray:
    """SRIVC covariance sigma^2 (Zhat^T Zhat)^-1 over [p1, p2, k, bias, c0, c1, delay];
    Z's columns estimate the entries `where` (the others were not free: variance 0)."""
    return covariance_from_sums(gram(Z), float(r @ r), Z.shape[0], where, k, inflation)


def covariance_from_sums(G: np.ndarray, rr: float, n: int, where: list[int], k: float,
                         inflation: float) -> np.ndarray:
    """covariance_matrix from the sums G = Z^T Z and rr = r^T r of n samples."""
    p = G.shape[0]
    s2 = rr / max(n - p, 1) * inflation
    scale = np.sqrt(np.diagonal(G))  # the column norms, from the Gram matrix itself
    scale[scale == 0] = 1.0
    S = np.outer(scale, scale)
    try:
        P = np.linalg.inv(G / S) / S * s2
    except np.linalg.LinAlgError:
        return np.full((7, 7), math.nan)
    cov = np.zeros((7, 7))
    if where == list(range(p)):
        cov[:p, :p] = P
    else:
        idx = np.asarray(where)
        cov[idx[:, None], idx] = P
    if 6 in where:  # delay = -eta / k at eta = 0: row and column 6 scaled by -1/k
        d = -1.0 / k if k != 0 else math.nan
        cov[6, :] *= d
        cov[:, 6] *= d
    return cov


def oe_params(theta: np.ndarray) -> tuple[float, float, float, float, float, float]:
    """(T, zeta, k, bias, y(0) - bias, dy/dt(0)) from theta (T floored at a tiny value)."""
    p1, p2, k, b, c0, c1 = theta
    p1 = max(p1, 1e-12)
    T = math.sqrt(p1)
    y0 = c1 / p1
    return T, p2 / (2 * T), k, b, y0 - b, (c0 - p2 * y0) / p1


def stable_prefilter(p1: float, p2: float, dt: float) -> tuple[Prefilter | None, bool]:
    """1/A(s) as a prefilter, and whether it is exactly 1/A (damping mirrored into the stable
    half-plane, or poles too fast for the step slowed, otherwise)."""
    if not (math.isfinite(p1) and math.isfinite(p2)) or p1 <= 0:
        return None, False
    q2 = max(abs(p2), 0.05 * math.sqrt(p1))
    # Poles faster than a few samples would not be resolved by the discrete filter.
    q1 = max(p1, (2.0 * dt) ** 2)
    return Prefilter(q2, q1, dt), (q1 == p1 and q2 == p2)


def simulate_window(prob: Problem, T: float, zeta: float, k: float, delay: float, bias: float,
                    x0: tuple[float, float]) -> np.ndarray:
    """Model response over the interval with the state x0 at its start.

    The delayed input inside the window comes from the full input history (u[0] held before
    the record); the integer part of the delay is an index shift, the fraction stays exact.
    """
    dt, n = prob.dt, prob.n
    # v[0]: the input before the window, v[1:n+1] inside it, v[n+1] the one after
    v, frac = prob.delayed(delay, 2)
    if prob.compiled:  # the same recursion as model.response, in one call
        A, B = state_matrices(T, zeta, k)
        whole = lti2.discretise(A, B, dt)
        vec = lti2.input_vectors(A, B, dt, frac, prob.hold, whole)
        return kernel.simulate(whole[0], vec, v[:-1], x0) + bias
    return response(T, zeta, k, frac * dt, bias, v[1 : n + 1], dt, x0, v[0], prob.hold,
                    v[n + 1])
