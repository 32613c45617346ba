"""Offline change scan: where could one channel's dynamics have changed, and how strongly do
its data say so.

The statistic works on the state-variable-filter regression the estimators use: with
F(s) = 1/(s/lam+1)^2,

    F y = -T^2 s^2F y - 2 T zeta sF y + k F u(t - delay) + bias        (equation error e)

Gusts (a disturbance at the plant input) make e strongly coloured, and y's columns carry the
same disturbance, so least squares on the plain equation error is both inefficient (a
long-run variance correction leaves it ~30x fewer effective samples in moderate gusts) and
biased in a way that depends on the input's spectrum. Whitening least squares by an AR noise
model does not rescue it: the joint fit collapses towards theta = 0 (the whitened output alone
looks white). So the scan uses the refined instrumental-variable form of the identification
(mavid.identify, Young's RIVC): instruments from the noise-free response of a single model to
the stick (the same filter on it), an AR(p) model of that single model's equation error
(mavid.identify.noise.fit_ar, p by BIC) as prefilter D(q) of every column, target and
instrument. On the whitened data, for every candidate split time tau (every sample), the IV
estimate of each side from cumulative sums (O(1) per tau after one O(N) pass) and the Wald
statistic of the difference,

    W(tau) = (th_post - th_pre)' (V_pre + V_post)^-1 (th_post - th_pre),
    V = s^2 (Z'Phi)^-1 Z'Z (Phi'Z)^-1,

s^2 the whitened residual variance of the single model. Under "no change" W(tau) is about
chi-square with 4 degrees of freedom at each tau, like the likelihood ratio it approximates
(it is the break test of Andrews 1993 for IV). `method="ls"` keeps the plain least-squares
likelihood ratio n log(RSS_all / (RSS_pre + RSS_post)) with a long-run (HAC) correction, for
comparison.

Where the channel's stick is still its samples do not count, so the statistic is constant
across such a stretch: a change there cannot be placed inside it, and the scan says so (a
plateau between the last manoeuvre the old model explains and the first it does not) rather
than guessing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from mavid.identify.noise import fit_ar, whiten
from mavid.identify.svf import Prefilter
from mavid.segments import DEFAULT_THRESHOLD as EXCITE_STD
from mavid.segments import DEFAULT_WINDOW as EXCITE_WINDOW
from mavid.segments import rolling_std

#: Least excited time [s] on each side of a candidate split: the sides' models must be
#: estimable (a few seconds of a slow sweep's start are not).
MIN_SIDE = 6.0
#: Longest residual correlation [s] the long-run variance accounts for.
MAX_LAG = 2.0
#: Highest order of the whitening AR model (BIC chooses; 0.6 s at 50 Hz) and, at low
#: rates, the longest span [s] of its lags: 30 lags are 3 s at 10 Hz, which needed more
#: data than the placement's noise span holds, so 10 Hz logs went unwhitened there.
AR_ORDER = 30
AR_SPAN = 1.2


def ar_order(dt: float) -> int:
    """Highest AR order for samples dt [s] apart (AR_ORDER from 25 Hz up)."""
    return max(2, min(AR_ORDER, int(round(AR_SPAN / dt))))


@dataclass
class ChangeProfile:
    """LR(tau) of one channel at candidate split times t [s] (see module docstring).

    n_eff: samples that count; order: the whitening AR order; T_pre/T_post [s]: the
    equation-error T of the two sides at each tau (NaN where T^2 <= 0), for the direction of
    the change; excited: candidate times lying inside excited data (a peak can only be there).
    """

    name: str
    t: np.ndarray
    stat: np.ndarray
    n_eff: float
    corr: float = 1.0
    T_pre: np.ndarray = field(default_factory=lambda: np.zeros(0))
    T_post: np.ndarray = field(default_factory=lambda: np.zeros(0))
    excited: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    order: int = 0
    #: first and last counted sample [s]: within them, beyond the candidates (less than
    #: min_side of counted time on one side), the channel cannot tell a change's time
    span: tuple[float, float] = (math.nan, math.nan)

    @property
    def peak(self) -> tuple[float, float]:
        """(time [s], LR) of the maximum; (nan, 0) for an empty profile."""
        if self.stat.size == 0:
            return math.nan, 0.0
        i = int(np.argmax(self.stat))
        return float(self.t[i]), float(self.stat[i])

    def at(self, tau: float) -> float:
        """LR at tau [s] (linear between candidates, 0 outside the scanned range)."""
        if self.t.size == 0 or not (self.t[0] <= tau <= self.t[-1]):
            return 0.0
        return float(np.interp(tau, self.t, self.stat))

    def T_ratio(self, tau: float) -> float:
        """T_post / T_pre of the split at tau (NaN if either side has no positive T^2)."""
        if self.t.size == 0:
            return math.nan
        i = int(np.clip(np.searchsorted(self.t, tau), 0, self.t.size - 1))
        return float(self.T_post[i] / self.T_pre[i])


def excited_mask(u: np.ndarray, dt: float, valid: np.ndarray | None = None,
                 threshold: float = EXCITE_STD, window: float = EXCITE_WINDOW) -> np.ndarray:
    """True where the stick's rolling std over `window` s exceeds `threshold` (stick units)."""
    n = max(int(round(window / dt)), 2)
    m = rolling_std(u, n, valid) > threshold
    return m if valid is None else m & valid


def regressors(u: np.ndarray, y: np.ndarray, dt: float, bandwidth: float,
               delay: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """(Phi [N x 4], F y [N]) of the filtered equation error, columns scaled to O(1):
    [-s^2F y / lam^2, -sF y / lam, F u(t - delay), F 1] (so theta = [T^2 lam^2, 2 T zeta lam,
    k, bias])."""
    lam = bandwidth
    pf = Prefilter.critically_damped(lam, dt)
    y0, u0 = float(np.mean(y)), float(np.mean(u))
    fy, sfy, s2fy = pf.foh(np.asarray(y, float) - y0)
    fu, _ = pf.zoh(np.asarray(u, float) - u0, 0, u.size, delay)
    f1 = pf.step(u.size)
    phi = np.column_stack([-s2fy / lam**2, -sfy / lam, fu, f1])
    return phi, fy


def _cumulative(phi: np.ndarray, z: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, ...]:
    """Prefix sums (length N+1) of w phi phi^T, w phi z, w z^2 and w."""
    wp = phi * w[:, None]
    outer = wp[:, :, None] * phi[:, None, :]
    zero = np.zeros((1, 4, 4))
    A = np.concatenate([zero, np.cumsum(outer, axis=0)])
    b = np.concatenate([np.zeros((1, 4)), np.cumsum(wp * z[:, None], axis=0)])
    c = np.concatenate([[0.0], np.cumsum(w * z * z)])
    n = np.concatenate([[0.0], np.cumsum(w)])
    return A, b, c, n


def _solve(A: np.ndarray, b: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(theta, RSS) of least squares for stacked normal equations (A theta = b)."""
    scale = np.maximum(np.einsum("...ii->...i", A).max(axis=-1), 1e-300)
    ridge = 1e-10 * scale[..., None, None] * np.eye(4)
    th = np.linalg.solve(A + ridge, b[..., None])[..., 0]
    return th, np.maximum(c - np.einsum("...i,...i->...", th, b), 0.0)


def long_run_factor(phi: np.ndarray, e: np.ndarray, w: np.ndarray, max_lag: int) -> float:
    """How many samples make one independent one for this regression: the ratio of the
    long-run (Bartlett-weighted, lags <= max_lag) to the plain variance of the normalised
    scores A^-1/2 phi_t e_t, averaged over the parameters (>= 1)."""
    m = w > 0
    A = (phi[m].T @ phi[m]) / max(int(m.sum()), 1)
    try:
        Li = np.linalg.inv(np.linalg.cholesky(A + 1e-12 * np.trace(A) * np.eye(4)))
    except np.linalg.LinAlgError:
        return 1.0
    g = np.where(m[:, None], (phi @ Li.T) * e[:, None], 0.0)
    n = g.shape[0]
    nfft = 1 << int(math.ceil(math.log2(2 * n)))
    spec = np.fft.rfft(g, nfft, axis=0)
    acov = np.fft.irfft(np.abs(spec) ** 2, nfft, axis=0)[: max_lag + 1].sum(axis=1)
    if not acov[0] > 0:
        return 1.0
    k = np.arange(1, max_lag + 1)
    lr = acov[0] + 2.0 * float(np.sum((1.0 - k / (max_lag + 1)) * acov[1:]))
    return max(1.0, lr / float(acov[0]))


def runs(mask: np.ndarray, min_len: int = 1) -> list[tuple[int, int]]:
    """[start, end) index ranges of the True runs of mask at least min_len long."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    edge = np.flatnonzero(np.diff(m.astype(np.int8)))
    return [(int(a), int(b)) for a, b in zip(edge[::2], edge[1::2], strict=True)
            if b - a >= min_len]


def _cum(a: np.ndarray, b: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Prefix sums (length N+1) of w a_t b_t^T ([N, p] x [N, q] -> [N+1, p, q])."""
    out = np.zeros((a.shape[0] + 1, a.shape[1], b.shape[1]))
    np.cumsum((a * w[:, None])[:, :, None] * b[:, None, :], axis=0, out=out[1:])
    return out


def _iv(zp: np.ndarray, zz: np.ndarray, zy: np.ndarray, s2: float
        ) -> tuple[np.ndarray, np.ndarray]:
    """(theta, covariance) of stacked IV normal equations Z'Phi theta = Z'z."""
    scale = np.maximum(np.abs(np.einsum("...ii->...i", zp)).max(axis=-1), 1e-300)
    zp = zp + 1e-10 * scale[..., None, None] * np.eye(4)
    inv = np.linalg.inv(zp)
    th = np.einsum("...ij,...j->...i", inv, zy)
    return th, s2 * inv @ zz @ np.swapaxes(inv, -1, -2)


def instruments(u: np.ndarray, phi: np.ndarray, z: np.ndarray, w: np.ndarray, dt: float,
                bandwidth: float, delay: float, model=None) -> np.ndarray:
    """The regressors of the noise-free response of `model` (T, zeta, k, delay; default: the
    least-squares equation-error fit of phi, z) to the stick."""
    from mavid.model import response

    if model is None:
        m = w > 0
        th = np.linalg.lstsq(phi[m], z[m], rcond=None)[0]
        T = math.sqrt(max(th[0], 1e-12)) / bandwidth
        zeta = th[1] / (2.0 * T * bandwidth)
        k, d = th[2], delay
    else:
        T, zeta, k, d = model.T, model.zeta, model.k, model.delay
    x = response(T, zeta, k, d, 0.0, u, dt)
    zi, _ = regressors(u, x, dt, bandwidth, delay)
    return zi


def change_profile(t: np.ndarray, u: np.ndarray, y: np.ndarray, *, bandwidth: float,
                   delay: float = 0.0, valid: np.ndarray | None = None,
                   weights: np.ndarray | None = None, min_side: float = MIN_SIDE,
                   name: str = "channel", model=None, method: str = "iv") -> ChangeProfile:
    """W(tau) of one channel over uniformly sampled t [s], stick u, response y.

    bandwidth [rad/s]: SVF lam, near 1/T; delay [s]: the stick-to-response delay (from a batch
    fit); weights: which samples count (default: excited and valid, see excited_mask);
    min_side [s]: least counted time on each side; model: a single model of the channel (T,
    zeta, k, delay: mavid.model.SecondOrder) for the instruments (default: the least-squares
    equation-error fit); method: "iv" (whitened IV Wald, default) or "ls" (module docstring).
    """
    t = np.asarray(t, float)
    n = t.size
    if n < 10:
        return ChangeProfile(name, t[:0], np.zeros(0), 0.0)
    dt = float((t[-1] - t[0]) / (n - 1))
    if weights is None:
        weights = excited_mask(u, dt, valid)
    w = np.asarray(weights, float).copy()
    if valid is not None:
        w *= np.asarray(valid, bool)
    w[: int(math.ceil(6.0 / (bandwidth * dt)))] = 0.0  # filter start-up
    phi, z = regressors(u, y, dt, bandwidth, delay)
    if method == "ls":
        return _ls_profile(name, t, phi, z, w, dt, bandwidth, min_side)
    if np.count_nonzero(w) < 2 * min_side / dt:
        return ChangeProfile(name, t[:0], np.zeros(0), 0.0)
    zi = instruments(u, phi, z, w, dt, bandwidth, delay, model)
    m = w > 0
    th0 = np.linalg.lstsq(zi[m].T @ phi[m], zi[m].T @ z[m], rcond=None)[0]
    e = z - phi @ th0
    # the noise model from every valid sample (the gusts do not wait for the stick)
    ok = np.ones(n, bool) if valid is None else np.asarray(valid, bool).copy()
    ok[: int(math.ceil(6.0 / (bandwidth * dt)))] = False
    order = ar_order(dt)
    segs = [e[a:b] for a, b in runs(ok, 4 * order + 2)]
    d = fit_ar(segs, order) if segs else np.ones(1)
    p = d.size - 1
    if p:
        phi, z, zi = whiten(d, phi, z, zi)
        w = np.where(np.lib.stride_tricks.sliding_window_view(m, p + 1).all(axis=1),
                     w[p:], 0.0)
        t = t[p:]
        n = t.size
    zp, zz = _cum(zi, phi, w), _cum(zi, zi, w)
    zy = _cum(zi, z[:, None], w)[:, :, 0]
    cnt = np.concatenate([[0.0], np.cumsum(w)])
    th_all, _ = _iv(zp[n], zz[n], zy[n], 1.0)
    e = z - phi @ th_all
    s2 = float(np.sum(w * e * e) / max(cnt[n], 1.0))
    corr = long_run_factor(zi, e, w, max(1, int(round(MAX_LAG / dt))))
    need = min_side / dt
    idx = np.arange(1, n)
    idx = idx[(cnt[idx] >= need) & (cnt[n] - cnt[idx] >= need)]
    if idx.size == 0 or not s2 > 0:
        return ChangeProfile(name, t[:0], np.zeros(0), float(cnt[n]) / corr, corr, order=p)
    th_pre, v_pre = _iv(zp[idx], zz[idx], zy[idx], s2 * corr)
    th_post, v_post = _iv(zp[n] - zp[idx], zz[n] - zz[idx], zy[n] - zy[idx], s2 * corr)
    dth = th_post - th_pre
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        try:
            stat = np.einsum("...i,...i->...", dth,
                             np.linalg.solve(v_pre + v_post, dth[..., None])[..., 0])
        except np.linalg.LinAlgError:
            stat = np.zeros(idx.size)
        t_pre = np.sqrt(np.where(th_pre[:, 0] > 0, th_pre[:, 0], np.nan)) / bandwidth
        t_post = np.sqrt(np.where(th_post[:, 0] > 0, th_post[:, 0], np.nan)) / bandwidth
    stat = np.where(np.isfinite(stat), np.maximum(stat, 0.0), 0.0)
    # candidate i splits samples [0, i) | [i, n): t[i] is the first sample of the new model
    # (after whitening: the first whose filter window reaches into the new model)
    counted = t[w > 0]
    return ChangeProfile(name, t[idx], stat, float(cnt[n]) / corr, corr, t_pre, t_post,
                         w[idx] > 0, p, (float(counted[0]), float(counted[-1])))


def _ls_profile(name: str, t: np.ndarray, phi: np.ndarray, z: np.ndarray, w: np.ndarray,
                dt: float, bandwidth: float, min_side: float) -> ChangeProfile:
    """The plain least-squares LR with the long-run correction (method "ls")."""
    n = t.size
    A, b, c, cnt = _cumulative(phi, z, w)
    need = min_side / dt
    idx = np.arange(1, n)
    idx = idx[(cnt[idx] >= need) & (cnt[n] - cnt[idx] >= need)]
    th0, rss0 = _solve(A[n], b[n], c[n])
    corr = long_run_factor(phi, z - phi @ th0, w, max(1, int(round(MAX_LAG / dt))))
    n_eff = float(cnt[n]) / corr
    if idx.size == 0:
        return ChangeProfile(name, t[:0], np.zeros(0), n_eff, corr)
    th_pre, pre = _solve(A[idx], b[idx], c[idx])
    th_post, post = _solve(A[n] - A[idx], b[n] - b[idx], c[n] - c[idx])
    with np.errstate(divide="ignore", invalid="ignore"):
        stat = n_eff * np.log(float(rss0) / np.maximum(pre + post, 1e-300))
        t_pre = np.sqrt(np.where(th_pre[:, 0] > 0, th_pre[:, 0], np.nan)) / bandwidth
        t_post = np.sqrt(np.where(th_post[:, 0] > 0, th_post[:, 0], np.nan)) / bandwidth
    stat = np.where(np.isfinite(stat), np.maximum(stat, 0.0), 0.0)
    counted = t[w > 0]
    return ChangeProfile(name, t[idx], stat, n_eff, corr, t_pre, t_post, w[idx] > 0,
                         span=(float(counted[0]), float(counted[-1])))
