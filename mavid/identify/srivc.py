"""The default estimator's engine: state-variable-filter least squares refined by simplified
refined instrumental variables for continuous-time models (SRIVC), delay estimated jointly.

Model: T^2 y'' + 2 T zeta y' + y = k u(t - delay) + bias. Filtered by F = 1/D(s) it is linear in
theta = [p1, p2, k, bias, c0, c1] (p1 = T^2, p2 = 2 T zeta; c0, c1 absorb the unknown initial
state):  F y = -p1 s^2F y - p2 sF y + k F u_d + bias F 1 + c0 f(t) + c1 f'(t).
Stage 1 uses a fixed critically damped filter (plain SVF least squares) and a coarse delay grid.
SRIVC then filters with the current denominator 1/A(s) and uses the noise-free model output as
instrument, which removes the noise bias of least squares; a seventh regressor sF u_d (the
first-order effect of a delay change) moves the delay in the same solve. Each solve is one pass
of sums and a small elimination (mavid.identify.linsolve), the structure the streaming
estimator and the C core share.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np
from scipy import linalg

from mavid.identify.covariance import correlation_inflation
from mavid.identify.linsolve import solve_small
from mavid.identify.svf import Prefilter, fir
from mavid.model import response


@dataclass
class Fit:
    """theta = [p1, p2, k, bias, c0, c1] at `delay` [s]; rss of the filtered equation error."""

    theta: np.ndarray
    rss: float
    delay: float
    converged: bool = True
    iterations: int = 0
    cov_parts: tuple | None = field(default=None, repr=False)
    cost: float | None = None  # output error of this iterate, once known
    prefilter: Prefilter | None = field(default=None, repr=False)  # stage 1's filter

    def covariance(self) -> np.ndarray | None:
        """SRIVC covariance of [p1, p2, k, bias, c0, c1, delay] (None before any SRIVC step)."""
        return None if self.cov_parts is None else _covariance(*self.cov_parts)


def solve_sums(Z: np.ndarray, X: np.ndarray, target: np.ndarray,
               reference: bool = False) -> np.ndarray | None:
    """theta from the sums Z^T X theta = Z^T target (columns scaled for conditioning).

    LAPACK solves it (fast); reference=True uses the matrix-free elimination the C core
    mirrors (mavid.identify.linsolve), which the tests compare it with. None when singular.
    """
    scale = np.sqrt(np.sum(X * X, axis=0))
    scale[scale == 0] = 1.0
    Xs, Zs = X / scale, Z / scale
    M, v = Zs.T @ Xs, Zs.T @ target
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

    def __init__(self, u_full: np.ndarray, y_full: np.ndarray, start: int, n: int, dt: float):
        self.u_full, self.start, self.n, self.dt = u_full, start, n, dt
        self.y = y_full[start : start + n]
        self.u = u_full[start : start + n]
        self._key: Prefilter | None = None

    def _ycols(self, pf: Prefilter) -> tuple[np.ndarray, np.ndarray]:
        if self._key is not pf:
            yf0, yf1, yf2 = pf.foh(self.y)
            g0, g1 = pf.impulse(self.n)
            self._cols = np.column_stack([-yf2, -yf1, np.zeros(self.n), pf.step(self.n), g0, g1])
            self._target = yf0
            self._key = pf
        return self._cols, self._target

    def columns(self, pf: Prefilter, delay: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Regressors X (n x 6), target F y, and s F u_d (the delay-sensitivity column)."""
        cols, target = self._ycols(pf)
        uf0, uf1 = pf.zoh(self.u_full, self.start, self.n, delay)
        X = cols.copy()
        X[:, 2] = uf0
        return X, target, uf1

    def ls(self, pf: Prefilter, delay: float) -> Fit | None:
        X, target, _ = self.columns(pf, delay)
        th = solve_sums(X, X, target)
        if th is None:
            return None
        r = target - X @ th
        return Fit(th, float(r @ r), delay)

    def model_output(self, theta: np.ndarray, delay: float) -> np.ndarray:
        """Noise-free response of the model theta (with its initial state) on the interval."""
        T, zeta, k, b, e0, e1 = oe_params(theta)
        return simulate_window(self, T, zeta, k, delay, b, (e0, e1))

    def srivc_step(self, fit: Fit, free_delay: bool, max_step: float,
                   dmax: float) -> Fit | None:
        """One SRIVC iteration: prefilter 1/A, instruments from the model output."""
        theta, delay = fit.theta, fit.delay
        pf, exact = stable_prefilter(theta[0], theta[1], self.dt)
        if pf is None:
            return None
        X, target, uf1 = self.columns(pf, delay)
        if exact:
            # With F = 1/A the filtered regressors already hold the model output:
            # x_hat = (k u_d + bias + initial-state terms)/A, no simulation needed.
            xhat = X[:, 2:6] @ theta[2:6]
        else:
            xhat = self.model_output(theta, delay)
        e = self.y - xhat
        fit.cost = float(e @ e) if np.isfinite(e).all() else math.inf  # of the input iterate
        xf0, xf1, xf2 = pf.foh(xhat)
        Z = X.copy()
        Z[:, 0], Z[:, 1] = -xf2, -xf1
        if free_delay:
            X = np.column_stack([X, uf1])
            Z = np.column_stack([Z, uf1])
        th = solve_sums(Z, X, target)
        if th is None:
            return None
        r = target - X @ th
        new_delay = delay
        if free_delay:
            k = th[2]
            step = -th[6] / k if k != 0 else 0.0
            new_delay = min(max(delay + max(-max_step, min(max_step, step)), -self.dt), dmax)
        out = Fit(th[:6], float(r @ r), new_delay)
        out.cov_parts = (Z, r, free_delay, th)
        return out


def _covariance(Z: np.ndarray, r: np.ndarray, free_delay: bool, th: np.ndarray) -> np.ndarray:
    """SRIVC covariance sigma^2 (Zhat^T Zhat)^-1 over [p1, p2, k, bias, c0, c1, delay]."""
    n, p = Z.shape
    s2 = float(r @ r) / max(n - p, 1) * correlation_inflation(r)
    scale = np.sqrt(np.sum(Z * Z, axis=0))
    scale[scale == 0] = 1.0
    Zs = Z / scale
    try:
        P = np.linalg.inv(Zs.T @ Zs) / np.outer(scale, scale) * s2
    except np.linalg.LinAlgError:
        return np.full((7, 7), math.nan)
    cov = np.zeros((7, 7))
    cov[:p, :p] = P
    if free_delay:  # delay = -eta / k at eta = 0
        k = th[2]
        J = np.eye(7)
        J[6, 6] = -1.0 / k if k != 0 else math.nan
        cov = J @ cov @ J.T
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
    dt = prob.dt
    mm, frac = divmod(max(delay, -dt) / dt, 1.0)
    mm = int(mm)
    if frac > 1 - 1e-9:
        mm, frac = mm + 1, 0.0
    idx = np.clip(np.arange(prob.start - mm - 1, prob.start - mm + prob.n), 0,
                  prob.u_full.size - 1)
    return response(T, zeta, k, frac * dt, bias, prob.u_full[idx[1:]], dt, x0,
                    prob.u_full[idx[0]])


def initial_fit(prob: Problem, dmax: float, free_delay: bool, delay: float = 0.0) -> Fit | None:
    """Stage 1: SVF least squares. Of filter bandwidths spaced by ~6x between the record's
    lowest resolvable frequency and an eighth of Nyquist, the one whose model re-simulates best
    wins (least squares is noise-biased at high bandwidth, blind at low); then every
    whole-sample delay up to dmax is tried at once (batched normal equations)."""
    dt = prob.dt
    lo, hi = 4.0 / (prob.n * dt), math.pi / dt / 8
    bands = list(np.geomspace(lo, hi, max(2, int(math.log(hi / lo) / math.log(6)) + 1)))
    best: tuple[float, Fit, Prefilter] | None = None
    d0 = delay if not free_delay else min(dmax, 0.1 * dmax + dt)
    for lam in bands:
        pf = Prefilter.critically_damped(lam, dt)
        f = prob.ls(pf, d0)
        if f is None or not f.theta[0] > 0:
            continue
        err = output_cost(prob, f)
        if math.isfinite(err) and (best is None or err < best[0]):
            best = (err, f, pf)
    if best is None:
        return None
    cost, f, pf = best
    f.cost, f.prefilter = cost, pf
    if not free_delay:
        return f
    return delay_start(prob, f, dmax)


def delay_start(prob: Problem, f: Fit, dmax: float) -> Fit:
    """The stage-1 fit at the best whole-sample delay of the batched scan (with f's filter),
    or f itself when the scan finds nothing that re-simulates better."""
    pf = f.prefilter
    g = delay_scan(prob, pf, int(round(dmax / prob.dt)))
    if g is None:
        return f
    # The scan's filter starts early (its initial-state terms are not the plant's): refit at
    # the chosen delay exactly before comparing output errors.
    g = prob.ls(pf, g.delay)
    if g is None or not g.theta[0] > 0:
        return f
    g.cost = output_cost(prob, g)
    if f.cost is None:
        f.cost = output_cost(prob, f)
    return g if g.cost <= f.cost else f


def delay_scan(prob: Problem, pf: Prefilter, m_max: int) -> Fit | None:
    """Least squares at every delay of 0..m_max samples in one batch; the best one."""
    n = prob.n
    cols, target = prob._ycols(pf)
    # One input filtering from m_max samples before the window; a window that starts late is
    # off by a free response of the filter only, which the initial-state columns absorb.
    # Delays of -1..m_max samples (-1: the logged input is sampled, not held: see model).
    idx = np.clip(np.arange(prob.start - m_max - 1, prob.start + n + 1), 0,
                  prob.u_full.size - 1)
    q = fir(pf.w(prob.u_full[idx]), pf.taps_zoh[0])  # q[j]: inputs up to idx[j] - 1
    q = q[1:]  # q[j]: inputs up to idx[j]
    # Column for delay m at window sample i uses inputs up to start + i - 1 - m.
    C = np.lib.stride_tricks.sliding_window_view(q, n)[::-1].T  # n x (m_max + 2), m = -1..
    others = [0, 1, 3, 4, 5]
    Xo = cols[:, others]
    G = np.empty((C.shape[1], 6, 6))
    G[:, 1:, 1:] = (Xo.T @ Xo)[None]
    xc = Xo.T @ C
    G[:, 0, 1:] = xc.T
    G[:, 1:, 0] = xc.T
    G[:, 0, 0] = np.einsum("ij,ij->j", C, C)
    b = np.empty((C.shape[1], 6))
    b[:, 0] = C.T @ target
    b[:, 1:] = (Xo.T @ target)[None]
    scale = np.sqrt(np.einsum("kii->ki", G))
    scale[scale == 0] = 1.0
    try:
        th = np.linalg.solve(G / scale[:, :, None] / scale[:, None, :], (b / scale)[..., None])
    except np.linalg.LinAlgError:
        return None
    th = th[..., 0] / scale
    rss = float(target @ target) - np.einsum("ki,ki->k", th, b)
    # Equation error alone can prefer an unstable model at a wrong delay on noisy data.
    rss[~((th[:, 1] > 0) & (th[:, 2] > 0))] = np.inf
    if not np.isfinite(rss).any():
        return None
    j = int(np.argmin(rss))  # column j is delay j - 1 samples
    theta = th[j][[1, 2, 0, 3, 4, 5]]  # back to [p1, p2, k, bias, c0, c1]
    d = float(j - 1)
    if 0 < j < rss.size - 1 and np.isfinite(rss[j - 1 : j + 2]).all():
        # parabolic interpolation between the whole-sample delays
        r0, r1, r2 = rss[j - 1], rss[j], rss[j + 1]
        den = r0 - 2 * r1 + r2
        if den > 0:
            d += 0.5 * (r0 - r2) / den
    return Fit(theta, float(rss[j]), max(d, -1.0) * prob.dt)


def output_cost(prob: Problem, fit: Fit) -> float:
    """Sum of squared output errors of the re-simulated model (inf when it blows up)."""
    with np.errstate(all="ignore"):
        e = prob.y - prob.model_output(fit.theta, fit.delay)
        c = float(e @ e)
    return c if math.isfinite(c) else math.inf


def srivc(prob: Problem, start: Fit, free_delay: bool, dmax: float, max_step: float,
          max_iter: int = 40, tol: float = 1e-6) -> Fit:
    """SRIVC iterations from `start` until theta and the delay settle.

    SRIVC is not a descent method, so every iterate's output error is checked (each step
    re-simulates its input iterate for the instruments anyway): the best iterate seen is what
    is returned, and iterations stop (not converged) when an iterate loses a real time
    constant or its output error grows well past the best (divergence, e.g. a delay walking
    away on noisy data)."""
    floor = 1e-20 * (float(prob.y @ prob.y) + 1.0)  # exact data: costs are rounding noise
    cur = start
    best: Fit | None = None
    for it in range(1, max_iter + 1):
        nxt = prob.srivc_step(cur, free_delay, max_step, dmax)  # sets cur.cost
        if it > 1 and cur.cost is not None:
            if best is None or cur.cost <= best.cost + floor:
                best = cur
            elif not cur.cost <= 1.5 * best.cost + floor:
                best.converged = False
                return best
        if nxt is None or not nxt.theta[0] > 0:
            out = best or cur
            out.converged = False
            return out
        nxt.iterations = it
        change = np.max(np.abs(nxt.theta[:3] - cur.theta[:3]) / (np.abs(cur.theta[:3]) + 1e-12))
        dchange = abs(nxt.delay - cur.delay) / prob.dt
        cur = nxt
        if change < tol and dchange < 1e-3:
            cur.converged = True
            return cur
    # Rounding can keep the last digits moving; only a real wander counts as not converged.
    cur.converged = change < 1e-4 and dchange < 1e-2
    if best is not None and best.cost is not None and cur.cost is None:
        cur.cost = output_cost(prob, cur)
        if cur.cost > best.cost + floor:
            return best
    return cur
