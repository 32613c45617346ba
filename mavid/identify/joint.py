"""Multi-experiment SRIVC/RIVC: one model from every excitation segment of a channel.

T, zeta, k and the delay are common to all segments; each segment keeps its own trim (bias)
and initial state, as a multi-experiment procest/tfest fit on merged data does. Every
iteration runs the single-segment SRIVC step (mavid.identify.srivc, the C kernel when built)
on each segment at the common model, then adds the segments' instrumental-variable normal
equations into one block system (common columns shared, per-segment nuisance columns
separate) and solves it. With a noise model D(q) (mavid.identify.noise) each segment's
filtered columns, instruments and target are prefiltered by D before their sums are formed:
Young's hybrid RIVC with an autoregressive noise model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import linalg

from mavid.identify import noise
from mavid.identify.covariance import correlation_inflation, tz_variances
from mavid.identify.problem import Fit, Problem, columns_used, oe_params, simulate_window
from mavid.identify.srivc import iterate


@dataclass
class JointFit:
    """Common [p1, p2, k] (theta[:3] of every segment's fit) and delay [s] with the
    covariance `cov` of [p1, p2, k, delay]; `noise`: the AR polynomial D(q) or None."""

    fits: list[Fit]
    cov: np.ndarray | None = None
    noise: np.ndarray | None = None
    converged: bool = True
    cost: float | None = None
    iterations: int = 0
    free_delay: bool = True
    extra: dict = field(default_factory=dict)

    @property
    def theta(self) -> np.ndarray:
        return self.fits[0].theta[:3]

    @property
    def delay(self) -> float:
        return self.fits[0].delay

    def params(self) -> tuple[float, float, float, float]:
        """(T [s], zeta, k, delay [s])."""
        T, zeta, k, *_ = oe_params(self.fits[0].theta)
        return T, zeta, k, self.delay

    def variances(self) -> dict[str, float]:
        """Variances of T, zeta, k, delay by the delta method on `cov`."""
        c, (p1, p2) = self.cov, self.theta[:2]
        if c is None or not p1 > 0 or not np.all(np.isfinite(c)):
            return dict.fromkeys(("T", "zeta", "k", "delay"), math.nan)
        vT, vz = tz_variances(p1, p2, c[0, 0], c[0, 1], c[1, 1])
        return {"T": vT, "zeta": vz, "k": c[2, 2], "delay": c[3, 3]}


def _gram(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """A^T B summed without BLAS: the same rounding whatever the thread count (batch runs on
    a process pool and on Dask must give byte-identical results)."""
    return np.einsum("ij,ik->jk", A, B)


def theta_from(T: float, zeta: float, k: float, b: float, e0: float, e1: float) -> np.ndarray:
    """theta = [p1, p2, k, bias, c0, c1] from the output-error form (inverse of oe_params)."""
    p1, p2 = T * T, 2 * T * zeta
    y0 = e0 + b
    return np.array([p1, p2, k, b, e1 * p1 + p2 * y0, p1 * y0])


def nuisance_fit(prob: Problem, T: float, zeta: float, k: float,
                 delay: float) -> tuple[np.ndarray, np.ndarray]:
    """(theta, model output) of a segment under the common model (T, zeta, k, delay): its bias
    and initial state by linear least squares, the dynamics fixed (how a segment the model
    did not see is predicted)."""
    forced = simulate_window(prob, T, zeta, k, delay, 0.0, (0.0, 0.0))
    f0 = simulate_window(prob, T, zeta, 0.0, delay, 0.0, (1.0, 0.0))
    f1 = simulate_window(prob, T, zeta, 0.0, delay, 0.0, (0.0, 1.0))
    A = np.column_stack([np.ones(prob.n), f0, f1])
    try:
        coef = np.linalg.solve(_gram(A, A), np.einsum("ij,i->j", A, prob.y - forced))
    except np.linalg.LinAlgError:
        coef = np.zeros(3)
    return theta_from(T, zeta, k, *coef), forced + np.einsum("ij,j->i", A, coef)


def residuals(probs: list[Problem], fits: list[Fit]) -> list[np.ndarray]:
    """Output errors y - x_hat of every segment (the noise estimate xi of RIVC)."""
    return [p.y - p.model_output(f.theta, f.delay) for p, f in zip(probs, fits, strict=True)]


def criterion(probs: list[Problem], fits: list[Fit], d: np.ndarray | None) -> float:
    """The criterion an iterate is judged by: the output error, prefiltered by D when the
    noise is modelled (inf when the model blows up)."""
    with np.errstate(all="ignore"):
        es = residuals(probs, fits)
        total = sum(float(e @ e) for e in (es if d is None else noise.whiten(d, *es)))
    return total if math.isfinite(total) else math.inf


def joint_step(probs: list[Problem], fits: list[Fit], free_delay: bool, max_step: float,
               dmax: float, d: np.ndarray | None) -> tuple[JointFit | None, float]:
    """One multi-segment (R)IVC iteration: the next JointFit (None when singular) and the
    criterion of the input iterate."""
    nc = 4 if free_delay else 3
    size = nc
    parts, costs = [], []
    for prob, f in zip(probs, fits, strict=True):
        g, c = prob.srivc_step(f, free_delay, max_step, dmax, f.rest)
        costs.append(c)
        if g is None:
            return None, math.inf
        X, Z, tgt, level, ub = g.system
        m = X.shape[1]
        if d is not None:  # one filtering pass over all columns
            W = noise.whiten(d, np.column_stack([X, Z, tgt]))[0]
            X, Z, tgt = W[:, :m], W[:, m : 2 * m], W[:, 2 * m]
        common = [0, 1, 2] + ([m - 1] if free_delay else [])
        gi = np.empty(m, dtype=int)
        gi[common] = np.arange(nc)
        nuis = [i for i in range(m) if i not in common]
        gi[nuis] = np.arange(size, size + len(nuis))
        size += len(nuis)
        parts.append((X, Z, tgt, level, ub, gi))
    # the steps re-simulated their input iterates anyway: their costs are the white criterion
    cost = float(sum(costs)) if d is None else criterion(probs, fits, d)
    M, S, v, xx = (np.zeros((size, size)), np.zeros((size, size)), np.zeros(size),
                   np.zeros(size))
    for X, Z, tgt, _, _, gi in parts:
        ix = np.ix_(gi, gi)
        M[ix] += _gram(Z, X)
        S[ix] += _gram(Z, Z)
        v[gi] += np.einsum("ij,i->j", Z, tgt)
        xx[gi] += np.einsum("ij,ij->j", X, X)
    th = _solve(M, v, xx)
    if th is None:
        return None, cost
    out, rs = [], []
    for prob, f, (X, Z, tgt, level, ub, gi) in zip(probs, fits, parts, strict=True):
        r = tgt - np.einsum("ij,j->i", X, th[gi])
        rs.append(r)
        out.append(prob.finish(th[gi], X, Z, r, None, columns_used(f.rest, free_delay),
                               f.rest, level, ub, f.delay, free_delay, max_step, dmax))
    return JointFit(out, _covariance(S, xx, rs, size, nc, th[2]), d,
                    free_delay=free_delay), cost


def _solve(M: np.ndarray, v: np.ndarray, xx: np.ndarray) -> np.ndarray | None:
    """M theta = v with columns scaled by their regressor norms, rows by their largest entry
    (the rule of problem.solve_sums); None when singular."""
    scale = np.sqrt(xx)
    scale[scale == 0] = 1.0
    Ms, vs = M / np.outer(scale, scale), v / scale
    rs = np.max(np.abs(Ms), axis=1)
    if not np.all(np.isfinite(Ms)) or np.any(rs == 0):
        return None
    try:
        lu, piv = linalg.lu_factor(Ms / rs[:, None], check_finite=False)
    except (ValueError, linalg.LinAlgError):
        return None
    if np.min(np.abs(np.diag(lu))) <= 1e-12:
        return None
    th = linalg.lu_solve((lu, piv), vs / rs, check_finite=False) / scale
    return th if np.all(np.isfinite(th)) else None


def _covariance(S: np.ndarray, xx: np.ndarray, rs: list[np.ndarray], size: int, nc: int,
                k: float) -> np.ndarray | None:
    """sigma^2 (sum Zhat^T Zhat)^-1 over the common [p1, p2, k, delay] (delay = -eta / k),
    inflated for what colour the (prefiltered) residuals still have."""
    r = np.concatenate(rs)
    s2 = float(r @ r) / max(r.size - size, 1) * correlation_inflation(r)
    scale = np.sqrt(np.diag(S))
    scale[scale == 0] = 1.0
    try:
        P = np.linalg.inv(S / np.outer(scale, scale)) / np.outer(scale, scale) * s2
    except np.linalg.LinAlgError:
        return None
    cov = np.zeros((4, 4))
    cov[:nc, :nc] = P[:nc, :nc]
    if nc == 4:
        J = np.eye(4)
        J[3, 3] = -1.0 / k if k != 0 else math.nan
        cov = J @ cov @ J.T
    return cov


def joint_srivc(probs: list[Problem], start: list[Fit], *, free_delay: bool, dmax: float,
                max_step: float = 0.0, d: np.ndarray | None = None, max_iter: int = 40,
                tol: float = 1e-6) -> JointFit:
    """Multi-segment (R)IVC iterations from `start` until the common parameters settle; the
    best iterate by the criterion is kept (as srivc.srivc does: IV is no descent method)."""
    floor = 1e-20 * (sum(float(p.y @ p.y) for p in probs) + 1.0)

    def step(cur: JointFit) -> tuple[JointFit | None, float]:
        return joint_step(probs, cur.fits, free_delay, max_step, dmax, d)

    return iterate(step, JointFit(start, None, d, free_delay=free_delay), dt=probs[0].dt,
                   floor=floor, max_iter=max_iter, tol=tol,
                   final_cost=lambda jf: criterion(probs, jf.fits, d))


def with_noise_model(probs: list[Problem], jf: JointFit, *, dmax: float, max_step: float = 0.0,
                     outer: int = 2, es: list[np.ndarray] | None = None) -> JointFit:
    """RIVC when the white fit's output errors are significantly coloured (Ljung-Box), else
    `jf` unchanged. The AR noise model is re-estimated from each RIVC solution's residual a
    few times (Young's iterative RIVC); a refinement that fails keeps the white fit.
    es: the white fit's output errors when the caller has them (residuals(probs, jf.fits))."""
    if es is None:
        with np.errstate(all="ignore"):
            es = residuals(probs, jf.fits)
    if not all(np.all(np.isfinite(e)) for e in es) or not noise.is_coloured(
            es, sum(float(p.y @ p.y) for p in probs)):
        return jf
    cur = jf
    for _ in range(outer):
        d = noise.fit_ar(es)
        if d.size <= 1:
            break
        nxt = joint_srivc(probs, cur.fits, free_delay=jf.free_delay, dmax=dmax,
                          max_step=max_step, d=d, max_iter=20)
        if not (nxt.theta[0] > 0 and nxt.cov is not None):
            break
        change = float(np.max(np.abs(nxt.theta - cur.theta) / (np.abs(cur.theta) + 1e-12)))
        cur = nxt
        es = residuals(probs, cur.fits)
        if change < 1e-2:
            break
    return cur if cur is not jf else jf
