"""Parameter uncertainty from the output-error sensitivity of the re-simulated model."""

from __future__ import annotations

import math

import numpy as np
from scipy import fft

Z95 = 1.959963984540054
DIRECT_LAGS = 4  # lags summed by direct products before the FFT takes over


def gram(Z: np.ndarray) -> np.ndarray:
    """Z^T Z (p x p) of a tall n x p array. Written as a product of two distinct arrays on
    purpose: numpy hands Z.T @ Z to BLAS syrk, which is 2-3x slower than gemm here (p <= 8,
    one BLAS thread), copy included."""
    return Z.T @ np.array(Z, order="F")


def correlation_inflation(r: np.ndarray, max_lag: int = 200) -> float:
    """Variance inflation 1 + 2 sum(rho_k) of coloured residuals (>= 1; 1 for white noise).

    Sums the autocorrelation up to its first non-positive lag (a Geyer-style truncation), so
    intervals stay honest when the disturbance is not white.
    """
    r = r - np.mean(r)
    n = r.size
    var = float(r @ r)
    if var == 0 or n < 4:
        return 1.0
    last = min(max_lag, n - 1)
    total = 0.0
    # White-ish residuals end the sum within a few lags: direct products are cheaper there.
    for k in range(1, min(last, DIRECT_LAGS) + 1):
        rho = float(r[k:] @ r[:-k]) / var
        if rho <= 0:
            return max(1.0, 1.0 + 2.0 * total)
        total += rho
    if last <= DIRECT_LAGS:
        return max(1.0, 1.0 + 2.0 * total)
    # Zero padding to n + last samples is enough for lags up to `last` (no wrap-around).
    size = fft.next_fast_len(n + last + 1, real=True)
    f = fft.rfft(r, size)
    acf = fft.irfft(f.real**2 + f.imag**2, size)[DIRECT_LAGS + 1 : last + 1] / var
    stop = np.flatnonzero(acf <= 0)
    total += float(np.sum(acf[: stop[0] if stop.size else acf.size]))
    return max(1.0, 1.0 + 2.0 * total)


def tz_variances(p1: float, p2: float, v11: float, v12: float,
                 v22: float) -> tuple[float, float]:
    """Variances of T = sqrt(p1) and zeta = p2 / (2 sqrt(p1)) by the delta method from the
    (co)variances of p1 = T^2 [s^2] and p2 = 2 T zeta [s]."""
    T = math.sqrt(p1)
    gT, gz1, gz2 = 1 / (2 * T), -p2 / (4 * p1**1.5), 1 / (2 * T)
    return gT * gT * v11, gz1 * gz1 * v11 + 2 * gz1 * gz2 * v12 + gz2 * gz2 * v22


def covariance(J: np.ndarray, residual: np.ndarray, inflate: bool = True) -> np.ndarray:
    """sigma^2 (J^T J)^-1 with sigma^2 from the residuals (NaN where not determined)."""
    n, p = J.shape
    dof = max(n - p, 1)
    s2 = float(residual @ residual) / dof
    if inflate:
        s2 *= correlation_inflation(residual)
    scale = np.sqrt(np.sum(J * J, axis=0))
    if np.any(scale == 0):
        return np.full((p, p), math.nan)
    Js = J / scale
    try:
        inv = np.linalg.inv(Js.T @ Js)
    except np.linalg.LinAlgError:
        return np.full((p, p), math.nan)
    return s2 * inv / np.outer(scale, scale)


def interval(value: float, var: float) -> tuple[float, float]:
    """95 % normal interval value +- 1.96 sigma."""
    if not (math.isfinite(var) and var >= 0):
        return (math.nan, math.nan)
    s = math.sqrt(var)
    return (value - Z95 * s, value + Z95 * s)
