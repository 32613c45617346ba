"""Place a change found by the scan: the output error of the model that is `pre` until tau and
`post` after it, for every tau of a window, and the 95 % set of tau by likelihood inversion.

The equation-error scan (scan.py) sees a change only through the state-variable filter, which
smears it over ~2/lam s after the true time, so it bounds the change rather than placing it.
Here each channel's pre and post models come from batch fits (mavid.identify) outside the
window; inside it the switched response is simulated with the state kept at the switch. For
all tau at once: with r = y - y_post (post simulated through the whole window) the switched
post part is y_post + h(t - tau) dx(tau), h the post model's free response and dx the state
difference pre - post at tau, so the cost is prefix/suffix sums and correlations with h
(O(N K), K the free response's length), not one simulation per tau.

Each channel's cost is scaled by its residual variance times its residuals' long-run factor
(gusts make them coloured), so cost differences are log-likelihood ratios; the 95 % set is
{tau: cost(tau) - min <= 7.35} (the break-date LR quantile, see joint.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mavid import lti2
from mavid.model import SecondOrder, state_matrices

#: Least fit [%] of a side model used to place the change.
MIN_REFINE_FIT = 60.0
SIDE = 120.0  # [s] of data each side of the window that the side fits use
LEAD = 3.0  # [s] simulated before the window (initial-state transient)
MAX_LAG = 2.0  # [s] of residual correlation in the long-run factor


@dataclass
class ChannelData:
    """What refine_change needs of one channel: uniform t [s], stick u, response y, the samples
    that count (weights), valid samples, T [s] and delay [s] hints."""

    name: str
    t: np.ndarray
    u: np.ndarray
    y: np.ndarray
    weights: np.ndarray
    valid: np.ndarray
    T: float
    delay: float
    t_peak: float = math.nan  # where this channel's own scan peaks [s]


@dataclass
class Placement:
    """tau grid [s], the joint scaled cost, the change time t [s] and its 95 % set [lo, hi]
    [s]; fits: channel -> (pre, post) Identification."""

    taus: np.ndarray
    cost: np.ndarray
    t: float
    lo: float
    hi: float
    fits: dict
    gain: float = 0.0  # scaled cost of no switch in the window (either model) minus the best


def states(model: SecondOrder, u: np.ndarray, dt: float, x0: np.ndarray,
           u_before: float) -> np.ndarray:
    """(N, 2) states [y - bias, dy/dt] at the samples of the held input u from x0."""
    A, B = state_matrices(model.T, model.zeta, model.k)
    m, frac = lti2.split_delay(model.delay, dt)
    n = u.size
    pad = np.concatenate([np.full(m + 1, u_before), u, [u[-1], u[-1]]])
    phi = lti2.expm2(A, dt)
    x = np.zeros((n, 2))
    for j, c in enumerate(lti2.input_vectors(A, B, dt, frac, "zoh")):
        if c[0] != 0 or c[1] != 0:
            x += lti2.run(phi, c, pad[j : j + n])
    return x + lti2.free(phi, x0, n)


def _corr(a: np.ndarray, h: np.ndarray) -> np.ndarray:
    """c[i] = sum_s a[i + s] h[s] (a zero beyond its end)."""
    k = h.size
    return np.convolve(a, h[::-1])[k - 1 : k - 1 + a.size]


def switched_costs(t: np.ndarray, u: np.ndarray, y: np.ndarray, m: np.ndarray,
                   pre: SecondOrder, post: SecondOrder, i0: int, i1: int, w0: int
                   ) -> tuple[np.ndarray, np.ndarray]:
    """(cost[i] for a switch at sample i in [w0, i1), per sample the smaller of the two
    models' residuals (0 where not counted)): the sum
    over counted samples m of [w0, i1) of the squared output error of pre until i, post from
    i; simulated from sample i0 (< w0) at the measured state."""
    dt = float((t[-1] - t[0]) / (t.size - 1))
    seg_u, seg_y, seg_m = u[i0:i1], y[i0:i1], m[i0:i1].astype(float)
    seg_m[: w0 - i0] = 0.0
    x0 = np.array([y[i0] - pre.bias, (y[i0 + 1] - y[i0 - 1]) / (2 * dt)])
    xa = states(pre, seg_u, dt, x0, float(u[i0 - 1]))
    xb = states(post, seg_u, dt, x0 + [pre.bias - post.bias, 0.0], float(u[i0 - 1]))
    ra = seg_y - (xa[:, 0] + pre.bias)
    rb = seg_y - (xb[:, 0] + post.bias)
    A, _ = state_matrices(post.T, post.zeta, post.k)
    k = min(seg_u.size, int(math.ceil(10.0 * post.T * max(post.zeta, 0.3) / dt)) + 1)
    H = lti2.free(lti2.expm2(A, dt), np.array([1.0, 0.0]), k, state=0)
    H = np.column_stack([H, lti2.free(lti2.expm2(A, dt), np.array([0.0, 1.0]), k, state=0)])
    dx = (xa + [pre.bias, 0.0]) - (xb + [post.bias, 0.0])  # state difference at each i
    pre_c = np.concatenate([[0.0], np.cumsum(seg_m * ra * ra)])[:-1]
    suf = np.cumsum((seg_m * rb * rb)[::-1])[::-1]
    mr = seg_m * rb
    g0, g1 = _corr(mr, H[:, 0]), _corr(mr, H[:, 1])
    q00, q01, q11 = (_corr(seg_m, H[:, 0] ** 2), _corr(seg_m, H[:, 0] * H[:, 1]),
                     _corr(seg_m, H[:, 1] ** 2))
    d0, d1 = dx[:, 0], dx[:, 1]
    post_c = suf - 2 * (d0 * g0 + d1 * g1) + d0 * d0 * q00 + 2 * d0 * d1 * q01 + d1 * d1 * q11
    cost = pre_c + post_c
    best = np.where(np.abs(ra) <= np.abs(rb), ra, rb)
    return cost[w0 - i0:], np.where(seg_m > 0, best, 0.0)


def long_run(r: np.ndarray, max_lag: int) -> float:
    """Integrated (Bartlett-weighted) autocorrelation of residuals r, lags <= max_lag (>= 1)."""
    r = np.where(r != 0, r - np.mean(r[r != 0]), 0.0) if np.any(r) else r
    n = r.size
    if n < 4 * max_lag or not np.any(r):
        return 1.0
    nfft = 1 << int(math.ceil(math.log2(2 * n)))
    ac = np.fft.irfft(np.abs(np.fft.rfft(r, nfft)) ** 2, nfft)[: max_lag + 1]
    k = np.arange(1, max_lag + 1)
    return max(1.0, 1.0 + 2.0 * float(np.sum((1 - k / (max_lag + 1)) * ac[1:])) / ac[0])


def _side_fits(d: ChannelData, lo_w: float, hi_w: float) -> list | None:
    """Pre and post fits outside the window; a channel flown only inside it on one side
    falls back to its data beyond its own scan's peak (+- 2 s) on that side."""
    from mavid.errors import MavidError
    from mavid.identify import identify

    fits = []
    pk = d.t_peak
    for side, near in (((d.t < lo_w - 0.5) & (d.t > lo_w - SIDE), d.t < pk - 2.0),
                       ((d.t > hi_w + 0.5) & (d.t < hi_w + SIDE), d.t > pk + 2.0)):
        idx = np.flatnonzero(side & d.weights.astype(bool))
        if idx.size < 100 and math.isfinite(pk):
            idx = np.flatnonzero(near & d.weights.astype(bool) & (np.abs(d.t - pk) < SIDE))
        if idx.size < 100:
            return None
        sl = slice(idx[0], idx[-1] + 1)
        if not d.valid[sl].all():
            return None
        try:
            fits.append(identify(d.t[sl], d.u[sl], d.y[sl], name=d.name))
        except MavidError:
            return None
    return fits if all(f.fit_percent > MIN_REFINE_FIT for f in fits) else None


def refine_change(data: list[ChannelData], lo: float, hi: float,
                  step: float = 0.02) -> Placement | None:
    """Place a change the scan bounded to [lo, hi] [s] (module docstring); None when no
    channel has trustworthy-enough side fits around the window."""
    from mavid.detect.joint import INTERVAL_LR

    taus = np.arange(lo, hi + step / 2, step)
    total = np.zeros(taus.size)
    fits_by = {}
    dt_max = step
    for d in data:
        fits = _side_fits(d, lo, hi)
        if fits is None:
            continue
        i0 = int(np.searchsorted(d.t, lo - LEAD))
        w0 = int(np.searchsorted(d.t, lo))
        i1 = min(int(np.searchsorted(d.t, hi)) + 1, d.t.size)
        if i0 < 1 or i1 - w0 < 10:
            continue
        m = d.weights.astype(bool) & d.valid
        cost, res = switched_costs(d.t, d.u, d.y, m, fits[0].model, fits[1].model, i0, i1, w0)
        s2 = float(np.mean([f.residual_rms**2 for f in fits]))
        dt = float(d.t[1] - d.t[0])
        scale = max(s2, 1e-12) * long_run(res, max(1, int(round(MAX_LAG / dt))))
        # a switch at sample i covers every change time in (t[i-1], t[i]]
        j = np.clip(np.searchsorted(d.t[w0:i1], taus - 1e-9), 0, cost.size - 1)
        total += cost[j] / scale
        fits_by[d.name] = (fits[0], fits[1])
        dt_max = max(dt_max, dt)
    if not fits_by:
        return None
    total -= total.min()
    gain = float(min(total[0], total[-1]))
    near = np.flatnonzero(total <= INTERVAL_LR)
    # A change inside a sample interval is modelled by the switch at either end of it, and
    # the samples' own time stamps are only good to a sample: one sample more each side.
    lo_t, hi_t = float(taus[near[0]]) - dt_max, float(taus[near[-1]]) + dt_max
    # Point estimate: the median of the likelihood over tau (flat prior), which is the middle
    # of a flat stretch where the data cannot tell and the minimum where they can.
    p = np.exp(-0.5 * total)
    cdf = np.cumsum(p) / p.sum()
    t_hat = float(np.clip(taus[int(np.searchsorted(cdf, 0.5))], lo_t, hi_t))
    return Placement(taus, total, t_hat, lo_t, hi_t, fits_by, gain)
