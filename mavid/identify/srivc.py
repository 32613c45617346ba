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

from mavid import lti2
from mavid.identify import kernel
from mavid.identify.covariance import correlation_inflation
from mavid.identify.linsolve import solve_small
from mavid.identify.svf import Prefilter, fir
from mavid.model import response, state_matrices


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
    rest: bool = False  # the initial state is equilibrium, not fitted
    _inflation: float | None = field(default=None, repr=False)
    # At-rest fits: the left-out columns (F delta, sF delta, sF u_d) with X, Z, residual
    score_parts: tuple | None = field(default=None, repr=False)
    # The solved step's system (X, Z, target, level, ub): what a multi-segment fit combines
    system: tuple | None = field(default=None, repr=False)

    def covariance(self) -> np.ndarray | None:
        """SRIVC covariance of [p1, p2, k, bias, c0, c1, delay] (None before any SRIVC step)."""
        return None if self.cov_parts is None else _covariance(*self.cov_parts,
                                                              self.inflation())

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
        self.compiled = kernel.available() if compiled is None else compiled
        self._kcols = kernel.Columns(self.y) if self.compiled else None
        self._kstep = kernel.SrivcStep(self.y) if self.compiled else None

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
            v, frac = pf.delayed_input(self.u_full, self.start, self.n, delay, self.dt, 1)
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
        return float(Prefilter.delayed_input(self.u_full, self.start, 1, delay, self.dt)[0][0])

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
        v, frac = pf.delayed_input(self.u_full, self.start, self.n, delay, self.dt, 1)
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
        out.system = (X, Z, r + X @ raw, level, ub)
        if rest and not free_delay and W is not None:
            out.score_parts = (W, X, Z, r)
        return out


def default_max_delay(prob: Problem, max_delay: float | None) -> float:
    """Delay search limit [s]: min(0.5 s, 20 % of the interval) unless given."""
    return max_delay if max_delay is not None else min(0.5, 0.2 * prob.n * prob.dt)


def columns_used(rest: bool, free_delay: bool) -> list[int]:
    """Which of [p1, p2, k, bias, c0, c1, delay] a step's columns estimate."""
    return ([0, 1, 2, 3] if rest else [0, 1, 2, 3, 4, 5]) + ([6] if free_delay else [])


def _covariance(Z: np.ndarray, r: np.ndarray, where: list[int], k: float,
                inflation: float) -> np.ndarray:
    """SRIVC covariance sigma^2 (Zhat^T Zhat)^-1 over [p1, p2, k, bias, c0, c1, delay];
    Z's columns estimate the entries `where` (the others were not free: variance 0)."""
    n, p = Z.shape
    s2 = float(r @ r) / max(n - p, 1) * inflation
    scale = np.sqrt(np.einsum("ij,ij->j", Z, Z))
    scale[scale == 0] = 1.0
    try:
        P = np.linalg.inv((Z.T @ Z) / np.outer(scale, scale)) / np.outer(scale, scale) * s2
    except np.linalg.LinAlgError:
        return np.full((7, 7), math.nan)
    cov = np.zeros((7, 7))
    cov[np.ix_(where, where)] = P
    if 6 in where:  # delay = -eta / k at eta = 0
        J = np.eye(7)
        J[6, 6] = -1.0 / k if k != 0 else math.nan
        cov = J @ cov @ J.T
    return cov


def score_tests(f: Fit) -> tuple[float, float, float] | None:
    """Score (Lagrange-multiplier) statistics of an at-rest, no-delay SRIVC fit against its
    larger models, from its own last step: (free initial state, chi-square 2 dof; delay,
    1 dof; the delay's variance in the model that frees it). None without the parts. No
    refit is needed to test either."""
    if f.score_parts is None:
        return None
    W, X, Z, r = f.score_parts
    n, p = X.shape
    rr = float(r @ r)
    inflation = f.inflation()
    # Exact data: residuals at rounding level test nothing, the smallest model fits already.
    floor = 1e-20 * float(np.mean(X[:, 2] ** 2) + rr / n)
    out = []
    try:
        # Var(W^T r) = s2 Wp^T Wp, Wp = W - Z (X^T Z)^-1 X^T W (r = target - X theta, Z^T r = 0)
        Wp = W - Z @ np.linalg.solve(X.T @ Z, X.T @ W)
        g = W.T @ r
        for cols in ([0, 1], [2]):
            G = Wp[:, cols].T @ Wp[:, cols]
            explained = float(g[cols] @ np.linalg.solve(G, g[cols]))
            # The noise variance of the larger model: a wrong small model's misfit is no noise.
            s2 = max((rr - explained) / max(n - p - len(cols), 1) * inflation, floor)
            out.append(explained / s2)
    except np.linalg.LinAlgError:
        return None
    k = f.theta[2]
    var_delay = s2 / float(Wp[:, 2] @ Wp[:, 2]) / k**2 if k != 0 else math.nan
    return out[0], out[1], var_delay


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
    v, frac = Prefilter.delayed_input(prob.u_full, prob.start, n, delay, dt, 2)
    if prob.compiled:  # the same recursion as model.response, in one call
        A, B = state_matrices(T, zeta, k)
        whole = lti2.discretise(A, B, dt)
        vec = lti2.input_vectors(A, B, dt, frac, prob.hold, whole)
        return kernel.simulate(whole[0], vec, v[:-1], x0) + bias
    return response(T, zeta, k, frac * dt, bias, v[1 : n + 1], dt, x0, v[0], prob.hold,
                    v[n + 1])


def initial_fit(prob: Problem, dmax: float, free_delay: bool, delay: float = 0.0) -> Fit | None:
    """Stage 1: SVF least squares. Of filter bandwidths spaced by ~6x between the record's
    lowest resolvable frequency and an eighth of Nyquist, the one whose model re-simulates best
    wins (least squares is noise-biased at high bandwidth, blind at low); then every
    whole-sample delay up to dmax is tried at once (batched normal equations)."""
    dt = prob.dt
    lo, hi = 4.0 / (prob.n * dt), math.pi / dt / 8
    m = max(2, int(math.log(hi / lo) / math.log(6)) + 1)
    bands = [lo * (hi / lo) ** (i / (m - 1)) for i in range(m)]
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


def srivc(prob: Problem, start: Fit, *, dmax: float, free_delay: bool = False,
          max_step: float = 0.0, max_iter: int = 40, tol: float = 1e-6,
          rest: bool = False) -> Fit:
    """SRIVC iterations from `start` until theta and the delay settle.

    SRIVC is not a descent method, so every iterate's output error is checked (each step
    re-simulates its input iterate for the instruments anyway): the best iterate seen is what
    is returned, and iterations stop (not converged) when an iterate loses a real time
    constant or its output error grows well past the best (divergence, e.g. a delay walking
    away on noisy data)."""
    floor = 1e-20 * (float(prob.y @ prob.y) + 1.0)  # exact data: costs are rounding noise
    return iterate(lambda f: prob.srivc_step(f, free_delay, max_step, dmax, rest), start,
                   dt=prob.dt, floor=floor, max_iter=max_iter, tol=tol,
                   final_cost=lambda f: output_cost(prob, f))


def iterate(step, start, *, dt: float, floor: float, max_iter: int, tol: float, final_cost):
    """The (R)IVC iteration driver shared by one segment (Fit) and many (joint.JointFit):
    step(cur) -> (next iterate or None, criterion of cur); the best iterate by the criterion
    is kept, a real time constant lost or a criterion grown past 1.5 x the best stops it
    (not converged); final_cost(it) is the criterion of the last iterate."""
    cur = start
    best = None
    change = dchange = math.inf
    for it in range(1, max_iter + 1):
        nxt, cur.cost = step(cur)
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
        change = float(np.max(np.abs(nxt.theta[:3] - cur.theta[:3])
                              / (np.abs(cur.theta[:3]) + 1e-12)))
        dchange = abs(nxt.delay - cur.delay) / dt
        cur = nxt
        if change < tol and dchange < 1e-3:
            cur.converged = True
            return cur
    # Rounding can keep the last digits moving; only a real wander counts as not converged.
    cur.converged = change < 1e-4 and dchange < 1e-2
    if best is not None and best.cost is not None and cur.cost is None:
        cur.cost = final_cost(cur)
        if cur.cost > best.cost + floor:
            return best
    return cur
