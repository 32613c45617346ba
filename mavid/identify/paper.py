"""method="paper": the paper's algorithm exactly (sections 3.2-3.3).

Moving-average smoothing of y, central differences (14)-(15), the dominant-transient interval,
the five sums S_aa, S_bb, S_ab, S_az, S_bz and Cramer's rule; T = sqrt(p1), zeta = p2/(2T),
k fixed at 1 and no delay or bias, as the paper assumes. Kept as written even where it is weak:
it is the reference the other methods are compared against.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.ndimage import uniform_filter1d

from mavid.errors import IdentificationError
from mavid.identify.covariance import interval, tz_variances
from mavid.identify.linsolve import cramer2
from mavid.identify.outcome import quality_warnings
from mavid.identify.result import Identification, nrmse_fit
from mavid.model import response

DEFAULT_WINDOW = 5
SETTLE_BAND = 0.02


def smooth(y: np.ndarray, window: int) -> np.ndarray:
    """Centred simple moving average (MATLAB movmean-like, edges use the nearest value)."""
    if window <= 1:
        return y.copy()
    return uniform_filter1d(y, size=int(window), mode="nearest")


def transient_interval(ys: np.ndarray) -> tuple[int, int]:
    """Indices [i0, i1] from the first significant response until the response settles."""
    y0 = ys[0]
    dev = np.abs(ys - y0)
    amp = float(dev.max())
    if amp == 0:
        return 0, ys.size - 1
    i0 = int(np.argmax(dev > SETTLE_BAND * amp))
    tail = max(5, ys.size // 10)
    final = float(np.mean(ys[-tail:]))
    outside = np.nonzero(np.abs(ys - final) > SETTLE_BAND * amp)[0]
    i1 = int(outside[-1]) + 1 if outside.size else ys.size - 1
    return max(1, i0), min(ys.size - 2, i1)


def sums(ys: np.ndarray, u: np.ndarray, dt: float, idx: np.ndarray) -> dict[str, float]:
    """The paper's five sums over the index set K (1 <= k <= N-2)."""
    a = (ys[idx + 1] - 2 * ys[idx] + ys[idx - 1]) / dt**2  # (15)
    b = (ys[idx + 1] - ys[idx - 1]) / (2 * dt)  # (14)
    z = u[idx] - ys[idx]
    return {"Saa": float(a @ a), "Sbb": float(b @ b), "Sab": float(a @ b),
            "Saz": float(a @ z), "Sbz": float(b @ z), "Szz": float(z @ z), "M": int(idx.size)}


def fit(t: np.ndarray, u: np.ndarray, y: np.ndarray, dt: float, sl: slice | None, name: str,
        window: int = DEFAULT_WINDOW) -> Identification:
    """The paper's identification; sl = explicit interval, None = automatic transient."""
    ys = smooth(y, window)
    if sl is None:
        i0, i1 = transient_interval(ys)
    else:
        i0, i1 = sl.start, sl.stop - 1
    # Central differences need both neighbours, and the smoothed edges (replicated samples)
    # would give spurious derivatives: keep clear of both.
    h = max(int(window), 1) // 2
    i0, i1 = max(i0, h + 1), min(i1, y.size - 2 - h)
    idx = np.arange(i0, i1 + 1)
    if idx.size < 3:
        raise IdentificationError(f"{name}: the transient interval holds {idx.size} samples")
    S = sums(ys, u, dt, idx)
    p1, p2, det = cramer2(S["Saa"], S["Sbb"], S["Sab"], S["Saz"], S["Sbz"])
    if det == 0 or abs(det) <= 1e-12 * S["Saa"] * S["Sbb"]:
        raise IdentificationError(f"{name}: Cramer determinant is ~0 (no excitation of the "
                                  "response derivatives over the interval)")
    if not p1 > 0:
        raise IdentificationError(f"{name}: T^2 estimate p1 = {p1:.3g} <= 0 - no real time "
                                  "constant (noise on the derivatives dominates)")
    T = math.sqrt(p1)
    zeta = p2 / (2 * T)
    # OLS covariance of (p1, p2) and the delta method for (T, zeta).
    rss = S["Szz"] - p1 * S["Saz"] - p2 * S["Sbz"]
    s2 = max(rss, 0.0) / max(S["M"] - 2, 1)
    v11, v22, v12 = s2 * S["Sbb"] / det, s2 * S["Saa"] / det, -s2 * S["Sab"] / det
    varT, varz = tz_variances(p1, p2, v11, v12, v22)
    seg = slice(i0, i1 + 1)
    x0 = (ys[i0], (ys[i0 + 1] - ys[i0 - 1]) / (2 * dt))
    yhat = response(T, zeta, 1.0, 0.0, 0.0, u[seg], dt, x0)
    r = y[seg] - yhat
    res = Identification(
        T=T, zeta=zeta, k=1.0, delay=0.0, bias=0.0,
        T_ci=interval(T, varT), zeta_ci=interval(zeta, varz), k_ci=(1.0, 1.0), delay_ci=(0.0, 0.0),
        fit_percent=nrmse_fit(y[seg], yhat), residual_rms=float(np.sqrt(np.mean(r * r))),
        n_samples=int(idx.size), method="paper", t_start=float(t[i0]), t_end=float(t[i1]),
        t=t[seg], y=y[seg], y_model=yhat, u=u[seg], initial_state="none",
        fixed=("k", "delay", "bias"),
    )
    quality_warnings(res)
    return res
