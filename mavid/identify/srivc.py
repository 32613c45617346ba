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

import numpy as np

from mavid.identify.covariance import gram
from mavid.identify.problem import Fit, Problem
from mavid.identify.svf import Prefilter, fir


def step_gram(f: Fit) -> np.ndarray:
    """The sums of an at-rest step's score parts: S^T S of S = [X | Z | W | r] (p + p + 3 + 1
    columns), in one pass over the samples; kept on f. Sets f.cov_sums on the way."""
    if f.score_gram is None:
        W, X, Z, r = f.score_parts
        n, p = X.shape
        S = np.empty((n, 2 * p + 4), order="F")
        S[:, :p], S[:, p : 2 * p], S[:, 2 * p : 2 * p + 3], S[:, -1] = X, Z, W, r
        f.score_gram = gram(S)
        f.cov_sums = (f.score_gram[p : 2 * p, p : 2 * p], float(f.score_gram[-1, -1]), n)
    return f.score_gram


def score_tests(f: Fit) -> tuple[float, float, float] | None:
    """Score (Lagrange-multiplier) statistics of an at-rest, no-delay SRIVC fit against its
    larger models, from its own last step: (free initial state, chi-square 2 dof; delay,
    1 dof; the delay's variance in the model that frees it). None without the parts. No
    refit is needed to test either."""
    if f.score_parts is None:
        return None
    W, X, Z, r = f.score_parts
    n, p = X.shape
    G = step_gram(f)
    ix, iz, iw = slice(0, p), slice(p, 2 * p), slice(2 * p, 2 * p + 3)
    rr = float(G[-1, -1])
    inflation = f.inflation()
    # Exact data: residuals at rounding level test nothing, the smallest model fits already.
    floor = 1e-20 * (float(G[2, 2]) / n + rr / n)
    out = []
    try:
        # Var(W^T r) = s2 Wp^T Wp, Wp = W - Z (X^T Z)^-1 X^T W (r = target - X theta, Z^T r = 0)
        M = np.linalg.solve(G[ix, iz], G[ix, iw])
        ZW = G[iz, iw]
        WpG = G[iw, iw] - ZW.T @ M - M.T @ ZW + M.T @ G[iz, iz] @ M
        if not np.all(np.diagonal(WpG) > 1e-8 * np.diagonal(G[iw, iw])):
            # W almost inside Z's span: the sums cancel, take the residual columns directly
            WpG = gram(W - Z @ M)
        g = G[iw, -1]
        for cols in (slice(0, 2), slice(2, 3)):
            explained = float(g[cols] @ np.linalg.solve(WpG[cols, cols], g[cols]))
            # The noise variance of the larger model: a wrong small model's misfit is no noise.
            s2 = max((rr - explained) / max(n - p - (cols.stop - cols.start), 1) * inflation,
                     floor)
            out.append(explained / s2)
    except np.linalg.LinAlgError:
        return None
    k = f.theta[2]
    var_delay = s2 / float(WpG[2, 2]) / k**2 if k != 0 else math.nan
    return out[0], out[1], var_delay


def delay_freed(f: Fit, dmax: float, dt: float) -> Fit | None:
    """The step with the delay column freed, from an at-rest, no-delay SRIVC fit's own last
    step (its instruments and prefilter): the bordered solve of [Z w]^T [X w] on the score
    parts' sums, no refiltering. Its covariance keeps f's residual inflation (the two
    residuals differ by one insignificant column). None without the parts or when singular."""
    if f.score_parts is None:
        return None
    n, p = f.score_parts[1].shape
    G = step_gram(f)
    ix, iz, iw, ir = slice(0, p), slice(p, 2 * p), 2 * p + 2, 2 * p + 3  # iw: sF u_d
    try:
        a = np.linalg.solve(G[iz, ix], G[iz, iw])  # (Z^T X)^-1 Z^T w
    except np.linalg.LinAlgError:
        return None
    ww = float(G[iw, iw])
    den = ww - float(G[ix, iw] @ a)
    if not (math.isfinite(den) and den != 0):
        return None
    eta = float(G[iw, ir]) / den
    theta = f.theta.copy()
    theta[:3] -= a[:3] * eta  # p1, p2, k; the initial state stays f's (not used here)
    k = theta[2]
    delay = f.delay
    if k != 0:
        delay = min(max(delay - eta / k, -dt), dmax)
    # |r - X d - w eta|^2 with d = -a eta, from the sums
    d = -a * eta
    xr, xw = G[ix, ir], G[ix, iw]
    rr = float(G[ir, ir] - 2 * (d @ xr + eta * G[iw, ir]) + d @ G[ix, ix] @ d
               + 2 * eta * (d @ xw) + eta * eta * ww)
    Zs = np.empty((p + 1, p + 1))
    Zs[:p, :p], Zs[:p, p], Zs[p, :p], Zs[p, p] = G[iz, iz], G[iz, iw], G[iw, iz], ww
    out = Fit(theta, math.nan, delay, rest=f.rest)
    out.cov_parts = (None, None, list(range(p)) + [6], k)
    out.cov_sums = (Zs, max(rr, 0.0), n)
    out._inflation = f.inflation()
    return out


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
    """Sum of squared output errors of the re-simulated model (inf when it blows up); the
    model output is kept on fit.output."""
    with np.errstate(all="ignore"):
        fit.output = prob.model_output(fit.theta, fit.delay)
        e = prob.y - fit.output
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
        rel = [abs(a - b) / (abs(b) + 1e-12)
               for a, b in zip(nxt.theta[:3].tolist(), cur.theta[:3].tolist(), strict=True)]
        change = math.nan if any(map(math.isnan, rel)) else max(rel)  # NaN never converges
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
