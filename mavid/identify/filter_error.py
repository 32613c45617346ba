"""Filter-error method: maximum likelihood on the innovations of a steady-state Kalman filter.

The plant T^2 y'' + 2 T zeta y' + y = k (u(t - delay) + c + d) with a disturbance d at the
plant input (turbulence is a force or moment inside the loop), d the sum of first-order
Gauss-Markov components d_i' = -d_i / tau_i + w_i (w_i white, intensity q_i; one, or a fast
and a slow one: rotary and translational gusts), and y measured with white noise of
variance r (Maine & Iliff; Jategaonkar, "Flight Vehicle System Identification", ch. 5). The
gust-driven response is filtered by the same poles as the stick's, and, unlike instruments
built from the stick, the innovations stay uncorrelated with a pilot who corrects the gusts
(a closed loop).

Per sample step the state x = [y, y', d_1..] is discretised exactly (ZOH stick with a
fractional delay; Van Loan for the process noise), the steady-state predictor gain comes from
the discrete Riccati equation (solved by doubling, checked against
scipy.linalg.solve_discrete_are in the tests), and the innovations are the output of the LTI
predictor (scipy.signal.lfilter). With r the scale and q_i / r free, the concentrated
likelihood of a steady-state filter is the sum of squared innovations, minimised by
scipy.optimize.least_squares. Each segment's input offset c and initial state estimate enter
the innovations linearly and are solved for at every evaluation (variable projection).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import linalg, optimize, signal

# Parameter vector: [log T, zeta, k, delay [s], then per disturbance component
# log q (intensity per r), log tau_d [s]]
PLANT = 4
@dataclass
class FilterErrorFit:
    """T [s], zeta, k, delay [s] of the plant; tau_d [s] and q/r [1/s] of the disturbance;
    `cov`: covariance of (T, zeta, k, delay) from the Gauss-Newton information; `cost`:
    sum of squared innovations, `n` samples, `nlin` linear (per-segment) parameters."""

    T: float
    zeta: float
    k: float
    delay: float
    tau_d: tuple[float, ...]
    q: tuple[float, ...]
    cov: np.ndarray | None
    cost: float
    n: int
    nlin: int
    success: bool
    nfev: int = 0
    extra: dict = field(default_factory=dict)

    def sd(self) -> dict[str, float]:
        """Standard deviations of T, zeta, k, delay (nan without a covariance)."""
        if self.cov is None:
            return dict.fromkeys(("T", "zeta", "k", "delay"), math.nan)
        s = np.sqrt(np.maximum(np.diag(self.cov), 0.0))
        return {"T": s[0], "zeta": s[1], "k": s[2], "delay": s[3]}

    def aic(self) -> float:
        """Akaike's criterion of the Gaussian innovations (nonlinear + linear parameters)."""
        return self.n * math.log(self.cost / self.n) + 2 * (PLANT + 2 * len(self.q) + self.nlin)


def _matrices(T: float, zeta: float, k: float, tau_d: tuple[float, ...]
              ) -> tuple[np.ndarray, ...]:
    """Continuous A, B (stick) of x = [y, y', d_1..d_m]: d = sum of the first-order
    components d_i (d_i' = -d_i / tau_i + w_i)."""
    m = len(tau_d)
    A = np.zeros((2 + m, 2 + m))
    A[0, 1] = 1.0
    A[1, 0], A[1, 1] = -1.0 / T**2, -2.0 * zeta / T
    A[1, 2:] = k / T**2
    A[2:, 2:] = np.diag([-1.0 / t for t in tau_d])
    B = np.zeros(2 + m)
    B[1] = k / T**2
    return A, B


def _zoh(A: np.ndarray, B: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """(e^{A h}, int_0^h e^{A s} ds B)."""
    n = A.shape[0]
    M = np.zeros((n + 1, n + 1))
    M[:n, :n], M[:n, n] = A * h, B * h
    E = linalg.expm(M)
    return E[:n, :n], E[:n, n]


def discretise(T: float, zeta: float, k: float, delay: float, tau_d: tuple[float, ...],
               q: tuple[float, ...], dt: float) -> tuple:
    """(Phi, gamma_new, gamma_old, m, Qd) of x = [y, y', d_i] (T, delay, tau_d in s, q per
    r): x[n+1] = Phi x[n] + gamma_new u[n-m] + gamma_old u[n-m-1] + w[n], cov w = Qd
    (delay = (m + f) dt, u held over each step)."""
    A, B = _matrices(T, zeta, k, tau_d)
    m = int(math.floor(delay / dt + 1e-12))
    f = delay / dt - m
    phi, _ = _zoh(A, B, dt)
    phi_a, gam_new = _zoh(A, B, (1.0 - f) * dt)
    _, gam_f = _zoh(A, B, f * dt)
    gam_old = phi_a @ gam_f
    n = A.shape[0]
    V = np.zeros((2 * n, 2 * n))
    Qc = np.zeros((n, n))
    Qc[2:, 2:] = np.diag(q)
    V[:n, :n], V[:n, n:], V[n:, n:] = -A * dt, Qc * dt, A.T * dt
    E = linalg.expm(V)
    Qd = E[n:, n:].T @ E[:n, n:]
    return phi, gam_new, gam_old, m, 0.5 * (Qd + Qd.T)


def _shift(u: np.ndarray, m: int) -> np.ndarray:
    """u[n - m] (the first sample held before the window)."""
    if m <= 0:
        return u
    return np.concatenate([np.full(min(m, u.size), u[0]), u[: max(u.size - m, 0)]])


def riccati(phi: np.ndarray, Q: np.ndarray, tol: float = 1e-12,
            max_iter: int = 60) -> np.ndarray | None:
    """The stabilising a-priori covariance P of x[n+1] = phi x + w (cov Q), y = x[0] + v
    (var 1), by the structure-preserving doubling algorithm (quadratic convergence; for a
    3-state model much cheaper than scipy.linalg.solve_discrete_are's generalised Schur
    form, the same solution). None when it does not converge."""
    n = phi.shape[0]
    A, G, H = phi.T.copy(), np.zeros((n, n)), Q.copy()
    G[0, 0] = 1.0  # C^T R^-1 C
    eye = np.eye(n)
    for _ in range(max_iter):
        try:
            W = np.linalg.solve(eye + G @ H, np.column_stack([A, G]))
        except np.linalg.LinAlgError:
            return None
        W1, W2 = W[:, :n], W[:, n:]  # (I + G H)^-1 A, (I + G H)^-1 G
        H_new = H + A.T @ H @ W1
        G = G + A @ W2 @ A.T
        A = A @ W1
        if np.max(np.abs(H_new - H)) <= tol * (np.max(np.abs(H_new)) + 1e-300):
            return 0.5 * (H_new + H_new.T) if np.all(np.isfinite(H_new)) else None
        H = H_new
    return None


def predictor(p: np.ndarray, dt: float) -> tuple[np.ndarray, ...] | None:
    """The steady-state one-step predictor (F = Phi - K C, inputs [gamma_new, gamma_old, K,
    I]) of parameter vector p, and the delay in samples m; None when no stable filter."""
    q, tau_d = tuple(np.exp(p[PLANT::2])), tuple(np.exp(p[PLANT + 1::2]))
    phi, gn, go, m, Qd = discretise(math.exp(p[0]), p[1], p[2], p[3], tau_d, q, dt)
    C = np.zeros((1, phi.shape[0]))
    C[0, 0] = 1.0
    P = riccati(phi, Qd)
    if P is None:
        return None
    K = phi @ P @ C.T / (1.0 + float(P[0, 0]))
    F = phi - K @ C
    if not np.all(np.isfinite(F)) or np.max(np.abs(np.linalg.eigvals(F))) >= 1.0:
        return None
    return F, np.column_stack([gn, go, K[:, 0]]), C, m


def _tfs(F: np.ndarray, Bm: np.ndarray, C: np.ndarray) -> tuple[np.ndarray, list]:
    """Common denominator and the numerators of C (zI - F)^-1 b for each column b of Bm
    and of the unit initial states (shifted one sample: C F^n e_i)."""
    # Faddeev-LeVerrier: adj(zI - F) = sum_k M_k z^(n-1-k), det(zI - F) = sum_k c_k z^(n-k)
    # (a few n x n products instead of one eigenvalue problem per column, as ss2tf does)
    n = F.shape[0]
    cols = np.column_stack([Bm, np.eye(n)])
    M, den, rows = np.eye(n), [1.0], []
    for k in range(1, n + 1):
        rows.append(C[0] @ M @ cols)
        FM = F @ M
        den.append(-float(np.trace(FM)) / k)
        M = FM + den[-1] * np.eye(n)
    nums = np.vstack([np.zeros(cols.shape[1]), np.array(rows)]).T
    return np.array(den), list(nums)


def _lsq(G: np.ndarray, e: np.ndarray) -> np.ndarray:
    """Least squares G coef = e by the column-scaled normal equations (lstsq if singular)."""
    s = np.sqrt(np.einsum("ij,ij->j", G, G))
    s[s == 0] = 1.0
    Gs = G / s
    try:  # sums without BLAS: the same rounding on a process pool and on Dask
        return np.linalg.solve(np.einsum("ij,ik->jk", Gs, Gs), np.einsum("ij,i->j", Gs, e)) / s
    except np.linalg.LinAlgError:
        return np.linalg.lstsq(G, e, rcond=None)[0]


def innovations(p: np.ndarray, segs: list[tuple[np.ndarray, np.ndarray]], dt: float
                ) -> tuple[list[np.ndarray], list[np.ndarray]] | None:
    """Every segment's innovations at p, its input offset and initial state projected out
    (least squares); and those linear parameters. None when p gives no stable filter."""
    pr = predictor(p, dt)
    if pr is None:
        return None
    F, Bm, C, m = pr
    den, nums = _tfs(F, Bm, C)
    es, lins = [], []
    for u, y in segs:
        un, uo = _shift(u, m), _shift(u, m + 1)
        yhat = (signal.lfilter(nums[0], den, un) + signal.lfilter(nums[1], den, uo)
                + signal.lfilter(nums[2], den, y))
        imp = np.zeros(u.size + 1)
        imp[0] = 1.0
        one = np.ones(u.size)
        cols = [signal.lfilter(nums[0] + nums[1], den, one)]
        cols += [signal.lfilter(nums[3 + i], den, imp)[1:] for i in range(len(nums) - 3)]
        G = np.column_stack(cols)
        e0 = y - yhat
        coef = _lsq(G, e0)
        es.append(e0 - G @ coef)
        lins.append(coef)
    return es, lins


# A Gauss-Newton information matrix worse conditioned than this (columns scaled) leaves the
# parameters undetermined: no covariance, and the filter-error fit is not chosen (a
# pseudo-inverse there would hinge on rounding: a pool and Dask gave different intervals).
MAX_CONDITION = 1e12


def _covariance(J: np.ndarray, p: np.ndarray, s2: float) -> np.ndarray | None:
    """s2 (J^T J)^-1 over (T, zeta, k, delay) (log T mapped back); None when singular."""
    A = np.einsum("ij,ik->jk", J, J)
    d = np.sqrt(np.diag(A))
    if not (np.all(np.isfinite(A)) and np.all(d > 0)):
        return None
    As = A / np.outer(d, d)
    if not np.linalg.cond(As) <= MAX_CONDITION:
        return None
    P = np.linalg.inv(As) / np.outer(d, d) * s2
    Jt = np.diag([math.exp(p[0]), 1.0, 1.0, 1.0])  # d(T, zeta, k, delay)/d(logT, ...)
    return Jt @ P[:PLANT, :PLANT] @ Jt.T


#: Starting (time constant [s], intensity per r) and time-constant bounds [s] of the
#: disturbance components: one, or a fast (rotary gust) and a slow (translational) one.
COMPONENTS = {1: (((1.0, 1e2), (0.02, 50.0)),),
              2: (((0.2, 1e2), (0.01, 2.0)), ((5.0, 1e1), (0.3, 200.0)))}


def fit_filter_error(data: list[tuple[np.ndarray, np.ndarray]], dt: float, T: float,
                     zeta: float, k: float, delay: float, *, components: int = 2,
                     max_delay: float = 0.5, max_nfev: int = 200,
                     tol: float = 1e-8) -> FilterErrorFit:
    """The filter-error fit of every segment's (u, y) (stick held over each step dt [s]),
    started from (T [s], zeta, k, delay [s]) (the joint RIVC fit); means are removed per
    segment (its input offset and initial state are estimated anyway)."""
    segs = [(np.asarray(u, float) - np.mean(u), np.asarray(y, float) - np.mean(y))
            for u, y in data]
    n = sum(y.size for _, y in segs)
    p0 = [math.log(T), zeta, k, min(max(delay, 0.0), max_delay)]
    lo = [math.log(T) - 3, 0.01, -np.inf, 0.0]
    hi = [math.log(T) + 3, 10.0, np.inf, max_delay]
    for (tau0, q0), (tlo, thi) in COMPONENTS[components]:
        p0 += [math.log(q0), math.log(tau0)]
        lo += [-15.0, math.log(tlo)]
        hi += [25.0, math.log(thi)]
    lo, hi = np.array(lo), np.array(hi)
    p0 = np.clip(np.array(p0), lo + 1e-9, hi - 1e-9)
    big = math.sqrt(sum(float(y @ y) for _, y in segs)) + 1.0

    def fun(p: np.ndarray) -> np.ndarray:
        with np.errstate(all="ignore"):
            r = innovations(p, segs, dt)
        if r is None:
            return np.full(n, big / math.sqrt(n))
        e = np.concatenate(r[0])
        return e if np.all(np.isfinite(e)) else np.full(n, big / math.sqrt(n))

    sol = optimize.least_squares(fun, p0, bounds=(lo, hi), x_scale="jac", max_nfev=max_nfev,
                                 diff_step=1e-6, ftol=tol, xtol=tol, gtol=tol)
    p = sol.x
    cost = float(np.einsum("i,i->", sol.fun, sol.fun))
    nlin = (3 + components) * len(segs)
    cov = _covariance(sol.jac, p, cost / max(n - len(p) - nlin, 1))
    return FilterErrorFit(T=math.exp(p[0]), zeta=float(p[1]), k=float(p[2]), delay=float(p[3]),
                          tau_d=tuple(np.exp(p[PLANT + 1::2])), q=tuple(np.exp(p[PLANT::2])),
                          cov=cov, cost=cost, n=n, nlin=nlin, success=bool(sol.success),
                          nfev=int(sol.nfev))
