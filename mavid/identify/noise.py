"""The noise model of the refined instrumental-variable step: is the residual coloured, and
which autoregressive filter whitens it.

SRIVC assumes white noise on the output. A disturbance that enters at the plant input (gusts)
reaches the output through the plant: slow, strongly correlated noise. Young's refined IV
(RIVC, here its hybrid form: continuous-time plant, discrete-time noise) then prefilters
every column additionally by the inverse of the noise model. The noise model here is
autoregressive, D(q) xi = white, estimated by least squares on the output-error residual
xi = y - x_hat; its inverse is the FIR D(q), so prefiltering stays exact and cheap. A
Ljung-Box test on the white fit's residual decides whether the model is paid for at all.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import special

# Reject whiteness only on strong evidence: white-noise fits must not pay for the noise model.
ALPHA = 1e-3
MAX_ORDER = 16


def ljung_box(residuals: list[np.ndarray], lags: int | None = None) -> tuple[float, float]:
    """(Q, p-value) of the Ljung-Box test, pooled over segments (Q and degrees of freedom
    add up). lags: per segment, default min(20, n / 5)."""
    q = 0.0
    dof = 0
    for e in residuals:
        e = e - np.mean(e)
        n = e.size
        h = lags if lags is not None else min(20, n // 5)
        var = float(e @ e)
        if h < 1 or var == 0:
            continue
        acf = autocorrelation(e, h) / var
        q += n * (n + 2) * float(np.sum(acf**2 / (n - np.arange(1, h + 1))))
        dof += h
    if dof == 0:
        return 0.0, 1.0
    return q, float(special.chdtrc(dof, q))  # chi2.sf without the distribution overhead


def autocorrelation(e: np.ndarray, lags: int) -> np.ndarray:
    """sum_t e[t] e[t-k] for k = 1..lags (unnormalised): direct products for the few lags a
    whiteness test needs (cheaper than a 2n-point FFT at every n here)."""
    return np.array([float(e[k:] @ e[:-k]) for k in range(1, lags + 1)])


def is_coloured(residuals: list[np.ndarray], signal_power: float) -> bool:
    """Whether the residuals are significantly coloured (Ljung-Box p < ALPHA); exact fits
    (residual at rounding level against `signal_power`, the sum of y^2) never are."""
    rss = sum(float(e @ e) for e in residuals)
    if not rss > 1e-14 * signal_power:
        return False
    return ljung_box(residuals)[1] < ALPHA


def fit_ar(residuals: list[np.ndarray], max_order: int = MAX_ORDER) -> np.ndarray:
    """D(q) = [1, d1, ..., dp] with D(q) xi = white, least squares pooled over the segments
    (the same rows for every order: one Gram matrix of the lagged residuals serves all); the
    order 1..max_order minimises BIC. Made minimum-phase (stable inverse) by reflecting any
    root outside the unit circle."""
    if not all(np.all(np.isfinite(e)) for e in residuals):
        return np.ones(1)  # a blown-up model's residual has no noise model to offer
    m = max_order
    rows = [e for e in residuals if e.size > 4 * m]
    if not rows:
        m = max(1, min(e.size for e in residuals) // 5)
        rows = [e for e in residuals if e.size > 4 * m]
        if not rows:
            return np.ones(1)
    G = np.zeros((m + 1, m + 1))
    n = 0
    for e in rows:
        L = np.lib.stride_tricks.sliding_window_view(e, m + 1)[:, ::-1]  # [e_t, e_t-1, ...]
        G += np.einsum("ij,ik->jk", L, L)  # no BLAS: thread-count independent
        n += L.shape[0]
    best: tuple[float, np.ndarray] | None = None
    for p in range(1, m + 1):
        try:
            c = np.linalg.solve(G[1 : p + 1, 1 : p + 1], -G[1 : p + 1, 0])
        except np.linalg.LinAlgError:
            break
        rss = float(G[0, 0] + c @ G[1 : p + 1, 0])
        bic = n * math.log(max(rss / n, 1e-300)) + p * math.log(n)
        if best is None or bic < best[0]:
            best = (bic, np.concatenate([[1.0], c]))
    if best is None or not np.all(np.isfinite(best[1])):
        return np.ones(1)
    return _minimum_phase(best[1])


def _minimum_phase(d: np.ndarray) -> np.ndarray:
    roots = np.roots(d)
    out = np.abs(roots) > 0.999
    if not out.any():
        return d
    roots[out] = 0.999 / np.conj(roots[out])
    return np.real(np.poly(roots))


def whiten(d: np.ndarray, *arrays: np.ndarray) -> list[np.ndarray]:
    """Each array (samples along axis 0) filtered by the FIR D(q), its first len(d) - 1
    samples (the filter's start-up) dropped."""
    p = d.size - 1
    if p == 0:
        return list(arrays)
    out = []
    for a in arrays:
        n = a.shape[0]
        f = d[0] * a[p:]
        for j in range(1, p + 1):
            f += d[j] * a[p - j : n - j]
        out.append(f)
    return out


def describe(d: np.ndarray | None) -> str:
    """'white' or 'AR(p)' for reports."""
    return "white" if d is None or d.size <= 1 else f"AR({d.size - 1})"
