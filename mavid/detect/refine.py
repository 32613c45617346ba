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
{tau: cost(tau) - min <= 7.35} (the break-date LR quantile, see joint.py) with the side
fits as fitted. The side fits are estimates, though, and in gusts that set held the truth in
only 83 % of Dryden flights: the reported set is the hull of the sets with each side's T at
the ends of its 95 % interval, each at OVERDISPERSION x 7.35 (calibrated, see there).
A channel whose errors are larger than its noise model says (model error: a stick logged at
10 Hz, gusts the whitening misses) can narrow that set on its own: the hull also takes the
set of the sum in which each channel's cost is divided by its own overdispersion, measured by
switching in placebo windows where one side model is known to hold (`dispersion`). The point
estimate stays that of the costs as they are (on SITL flights outside the bench's seeds,
placing with the divided costs lost a detection and moved the median error up in 3 of 5
cases).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from scipy import signal

from mavid import lti2
from mavid.model import SecondOrder, state_matrices

#: Least fit [%] of a side model used to place the change, and the widest relative 95 % T
#: interval (hi - lo) / T: in gusts the fit % falls with the disturbance's share of the
#: response even when the model is right, so the precision of T decides, not the fit alone.
MIN_REFINE_FIT = 40.0
MAX_REL_T_CI = 0.3
SIDE = 120.0  # [s] of data each side of the window that the side fits use
#: Least excitation [s] (counted samples) of a side fit, and never fewer samples than this:
#: a duration, not a sample count (100 samples were 2 s at 50 Hz but 10 s of a 10 Hz log,
#: where the channel that placed the drop at 50 Hz then had no side fit and the drop was
#: placed 5 s early within a 37 s interval).
MIN_SIDE_SECONDS = 2.0
MIN_SIDE_SAMPLES = 20
LEAD = 3.0  # [s] simulated before the window (initial-state transient)
MAX_LAG = 2.0  # [s] of residual correlation in the long-run factor
NOISE_SPAN = 20.0  # [s] of the old model's output error that its noise model is fitted to
#: Factor on the break-date LR quantile of the 95 % set: the switch's LR at the true time is
#: heavier-tailed than the theory's (gusts that vary over the flight, side models fitted on
#: disturbed data). Calibrated on SITL flights outside the bench's seeds (1000-1039, Dryden
#: and OU air, 158 detections): at 1 the set held the truth in 83 % (Dryden) / 96 % (OU),
#: at 2 in 95 % / 100 % before the side-T bounds below widen it further.
OVERDISPERSION = 2.0
#: Placebo windows on each side: stretches as long as the window where one side model is
#: known to hold (the old model before the window, the new one after it). A switch there
#: gains only by chance, P(gain > x) = exp(-x/2) (mean 2), if the channel's cost is a
#: calibrated log-likelihood ratio; a channel whose placebo gains are larger (model error that
#: its noise model does not know: a stick logged at 10 Hz, gusts that the whitening misses)
#: has its cost divided by mean gain / 2 in the set that widens the 95 % interval.
PLACEBOS = 2
PLACEBO_MIN_RANGE = 4.0  # least cost range [LR units] of a placebo window that says anything
MAX_DISPERSION = 25.0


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
    core: tuple[float, float] = (math.nan, math.nan)  # the set with the side fits as fitted

    def posterior(self) -> np.ndarray:
        """Probability of each tau (sums to 1): the likelihood exp(-cost / 2) tempered by
        OVERDISPERSION, the factor that calibrates the 95 % set (with it, where the true
        time falls in this distribution is uniform on SITL flights in gusts; untempered,
        the truth lands in its tails too often), flat prior."""
        p = np.exp(-0.5 * (self.cost - self.cost.min()) / OVERDISPERSION)
        return p / p.sum()

    def probability_near(self, t: float, h: float) -> float:
        """Posterior probability that the change lies within h [s] of t [s]."""
        return float(self.posterior()[np.abs(self.taus - t) <= h + 1e-9].sum())

    def best_probability(self, h: float) -> float:
        """The largest probability_near(t, h) over t: how often, on flights like this
        one, any estimate could fall within h [s] of the truth (a property of the data,
        not of the estimator)."""
        step = float(self.taus[1] - self.taus[0]) if self.taus.size > 1 else 1.0
        k = int(round(h / step))
        c = np.concatenate([[0.0], np.cumsum(self.posterior())])
        i = np.arange(self.taus.size)
        mass = c[np.minimum(i + k + 1, self.taus.size)] - c[np.maximum(i - k, 0)]
        return float(mass.max())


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
                   pre: SecondOrder, post: SecondOrder, i0: int, i1: int, w0: int,
                   d: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(cost[i] for a switch at sample i in [w0, i1), per sample the smaller of the two
    models' residuals (0 where not counted)): the sum
    over counted samples m of [w0, i1) of the squared output error of pre until i, post from
    i; simulated from sample i0 (< w0) at the measured state. d: an AR noise model's
    prediction-error filter D(q) that whitens the output errors before they are squared
    (coloured gusts; the p samples after a switch mix the two models' errors, taken as the
    post model's)."""
    dt = float((t[-1] - t[0]) / (t.size - 1))
    seg_u, seg_y, seg_m = u[i0:i1], y[i0:i1], m[i0:i1].astype(float)
    seg_m[: w0 - i0] = 0.0
    x0 = np.array([y[i0] - pre.bias, (y[i0 + 1] - y[i0 - 1]) / (2 * dt)])
    xa = states(pre, seg_u, dt, x0, float(u[i0 - 1]))
    xb = states(post, seg_u, dt, x0 + [pre.bias - post.bias, 0.0], float(u[i0 - 1]))
    ra = seg_y - (xa[:, 0] + pre.bias)
    rb = seg_y - (xb[:, 0] + post.bias)
    A, _ = state_matrices(post.T, post.zeta, post.k)
    p = 0 if d is None else d.size - 1
    k = min(seg_u.size, int(math.ceil(10.0 * post.T * max(post.zeta, 0.3) / dt)) + 1 + p)
    H = lti2.free(lti2.expm2(A, dt), np.array([1.0, 0.0]), k, state=0)
    H = np.column_stack([H, lti2.free(lti2.expm2(A, dt), np.array([0.0, 1.0]), k, state=0)])
    dx = (xa + [pre.bias, 0.0]) - (xb + [post.bias, 0.0])  # state difference at each i
    mix = np.zeros(seg_u.size)
    if p:  # whitened errors: the p samples after a switch mix both models' (exactly)
        mix = _mixed(ra, rb, H, dx, d, seg_m)
        ra, rb = signal.lfilter(d, 1.0, ra), signal.lfilter(d, 1.0, rb)
        H = signal.lfilter(d, 1.0, H, axis=0)
        H[:p] = 0.0
    pre_c = np.concatenate([[0.0], np.cumsum(seg_m * ra * ra)])[:-1]
    suf = np.concatenate([np.cumsum((seg_m * rb * rb)[::-1])[::-1], np.zeros(p)])[p:]
    mr = seg_m * rb
    g0, g1 = _corr(mr, H[:, 0]), _corr(mr, H[:, 1])
    q00, q01, q11 = (_corr(seg_m, H[:, 0] ** 2), _corr(seg_m, H[:, 0] * H[:, 1]),
                     _corr(seg_m, H[:, 1] ** 2))
    d0, d1 = dx[:, 0], dx[:, 1]
    post_c = suf - 2 * (d0 * g0 + d1 * g1) + d0 * d0 * q00 + 2 * d0 * d1 * q01 + d1 * d1 * q11
    cost = pre_c + mix + post_c
    best = np.where(np.abs(ra) <= np.abs(rb), ra, rb)
    return cost[w0 - i0:], np.where(seg_m > 0, best, 0.0)


def _mixed(ra: np.ndarray, rb: np.ndarray, H: np.ndarray, dx: np.ndarray, d: np.ndarray,
           m: np.ndarray) -> np.ndarray:
    """For a switch at every sample i: the sum over t = i .. i+p-1 of m(t) (D r_i)(t)^2, r_i
    the switched error (ra before i, rb - H(t - i) dx(i) from i), D = d of order p."""
    n, p = ra.size, d.size - 1
    i = np.arange(n)
    out = np.zeros(n)
    for o in range(p):
        v = np.zeros(n)
        for j in range(p + 1):
            src = np.clip(i + o - j, 0, n - 1)
            if j <= o:
                h = H[min(o - j, H.shape[0] - 1)]
                v += d[j] * (rb[src] - (h[0] * dx[:, 0] + h[1] * dx[:, 1]))
            else:
                v += d[j] * ra[src]
        tt = np.minimum(i + o, n - 1)
        out += np.where(i + o < n, m[tt] * v * v, 0.0)
    return out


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


def noise_filter(d: ChannelData, pre: SecondOrder, lo: float
                 ) -> tuple[np.ndarray | None, float]:
    """(D(q), whitened variance) of the pre model's output error over the NOISE_SPAN s before
    lo [s] (the old model on the old data), or (None, nan) when too little of it counts or
    it is white: the AR model (mavid.identify.noise.fit_ar) that whitens the gusts."""
    from mavid.detect.scan import ar_order, runs
    from mavid.identify.noise import fit_ar, whiten

    i0 = int(np.searchsorted(d.t, lo - NOISE_SPAN - LEAD))
    i1 = int(np.searchsorted(d.t, lo - 0.5))
    dt = float(d.t[1] - d.t[0])
    order = ar_order(dt)
    if i0 < 1 or i1 - i0 < 10 * order:
        return None, math.nan
    x0 = np.array([d.y[i0] - pre.bias, (d.y[i0 + 1] - d.y[i0 - 1]) / (2 * dt)])
    r = d.y[i0:i1] - (states(pre, d.u[i0:i1], dt, x0, float(d.u[i0 - 1]))[:, 0] + pre.bias)
    mm = d.valid[i0:i1].copy()  # still stick or not: the gusts are there all the time
    mm[: int(LEAD / dt)] = False
    segs = [r[a:b] for a, b in runs(mm, 4 * order + 2)]
    if sum(g.size for g in segs) < 10 * order:
        return None, math.nan
    ar = fit_ar(segs, order)
    if ar.size <= 1:
        return None, math.nan
    white = np.concatenate([whiten(ar, g - np.mean(g))[0] for g in segs])
    return ar, float(np.mean(white**2))


def _side_fits(d: ChannelData, lo_w: float, hi_w: float) -> list | None:
    """Pre and post fits outside the window; a channel flown only inside it on one side
    falls back to its data beyond its own scan's peak (+- 2 s) on that side."""
    from mavid.errors import MavidError
    from mavid.identify import identify

    fits = []
    pk = d.t_peak
    least = max(MIN_SIDE_SAMPLES, int(round(MIN_SIDE_SECONDS / float(d.t[1] - d.t[0]))))
    for side, near in (((d.t < lo_w - 0.5) & (d.t > lo_w - SIDE), d.t < pk - 2.0),
                       ((d.t > hi_w + 0.5) & (d.t < hi_w + SIDE), d.t > pk + 2.0)):
        idx = np.flatnonzero(side & d.weights.astype(bool))
        if idx.size < least and math.isfinite(pk):
            idx = np.flatnonzero(near & d.weights.astype(bool) & (np.abs(d.t - pk) < SIDE))
        if idx.size < least:
            return None
        sl = slice(idx[0], idx[-1] + 1)
        if not d.valid[sl].all():
            return None
        try:
            fits.append(identify(d.t[sl], d.u[sl], d.y[sl], name=d.name))
        except MavidError:
            return None
    return fits if all(_usable(f) for f in fits) else None


def _placebo_gain(d: ChannelData, m: np.ndarray, pre: SecondOrder, post: SecondOrder,
                  a: float, b: float, ar: np.ndarray | None, scale: float,
                  truth_at_end: bool) -> float | None:
    """Scaled cost gain of the best switch pre -> post in [a, b] [s] over the switch that is
    true there (at the end: no change; at the start: the new model all through); None
    when the window is out of the data or says nothing (cost range < PLACEBO_MIN_RANGE)."""
    i0 = int(np.searchsorted(d.t, a - LEAD))
    w0 = int(np.searchsorted(d.t, a))
    i1 = int(np.searchsorted(d.t, b)) + 1
    if i0 < 1 or i1 > d.t.size or i1 - w0 < 10 or np.count_nonzero(m[w0:i1]) < 10:
        return None
    if not d.valid[i0:i1].all():
        return None
    cost = switched_costs(d.t, d.u, d.y, m, pre, post, i0, i1, w0, ar)[0] / scale
    if float(cost.max() - cost.min()) < PLACEBO_MIN_RANGE:
        return None
    return float((cost[-1] if truth_at_end else cost[0]) - cost.min())


def dispersion(d: ChannelData, m: np.ndarray, fits: list, ar: np.ndarray | None,
               scale: float, lo: float, hi: float) -> float:
    """The channel's overdispersion (>= 1): mean placebo gain / 2 over PLACEBOS windows as
    long as [lo, hi] [s] on each side of it (see PLACEBOS), 1 when none says anything."""
    span = hi - lo
    pre, post = fits[0].model, fits[1].model
    gains = []
    for j in range(PLACEBOS):
        end = lo - 0.5 - j * span
        start = hi + 0.5 + j * span
        for a, b, at_end in ((end - span, end, True), (start, start + span, False)):
            g = _placebo_gain(d, m, pre, post, a, b, ar, scale, at_end)
            if g is not None:
                gains.append(g)
    if not gains:
        return 1.0
    return float(min(max(np.mean(gains) / 2.0, 1.0), MAX_DISPERSION))


def _usable(f) -> bool:
    """A side fit good enough to simulate the channel across the window."""
    lo, hi = f.T_ci
    return bool(f.fit_percent > MIN_REFINE_FIT and f.T > 0 and math.isfinite(hi - lo)
                and (hi - lo) / f.T <= MAX_REL_T_CI)


def _bounds(fits: list) -> list[tuple[SecondOrder, SecondOrder]]:
    """The side models with one side's T at an end of its 95 % interval (the others kept):
    the placement's set is re-taken for each, so the side fits' own error widens it."""
    pre, post = fits[0].model, fits[1].model
    out = []
    for side, f in ((0, fits[0]), (1, fits[1])):
        for T in f.T_ci:
            if math.isfinite(T) and T > 0:
                m = replace(f.model, T=float(T))
                out.append((m, post) if side == 0 else (pre, m))
    return out


def _set(total: np.ndarray, taus: np.ndarray) -> tuple[float, float]:
    """Hull [s] of {tau: total(tau) - min <= OVERDISPERSION * INTERVAL_LR}."""
    from mavid.detect.joint import INTERVAL_LR

    near = np.flatnonzero(total - total.min() <= OVERDISPERSION * INTERVAL_LR)
    return float(taus[near[0]]), float(taus[near[-1]])


def refine_change(data: list[ChannelData], lo: float, hi: float,
                  step: float = 0.02) -> Placement | None:
    """Place a change the scan bounded to [lo, hi] [s] (module docstring); None when no
    channel has trustworthy-enough side fits around the window. The 95 % set is the hull of
    the sets with the side models as fitted and with each side's T at the ends of its 95 %
    interval (for every channel at once), so it carries the side fits' uncertainty."""
    taus = np.arange(lo, hi + step / 2, step)
    total = np.zeros(taus.size)
    damped = np.zeros(taus.size)  # each channel's cost over its placebo overdispersion
    moved = np.zeros((4, taus.size))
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
        ar, s2 = noise_filter(d, fits[0].model, lo)
        cost, res = switched_costs(d.t, d.u, d.y, m, fits[0].model, fits[1].model, i0, i1, w0,
                                   ar)
        if ar is None:
            s2 = float(np.mean([f.residual_rms**2 for f in fits]))
        dt = float(d.t[1] - d.t[0])
        scale = max(s2, 1e-12) * long_run(res, max(1, int(round(MAX_LAG / dt))))
        phi = dispersion(d, m, fits, ar, scale, lo, hi)
        # a switch at sample i covers every change time in (t[i-1], t[i]]
        j = np.clip(np.searchsorted(d.t[w0:i1], taus - 1e-9), 0, cost.size - 1)
        total += cost[j] / scale
        damped += cost[j] / (scale * phi)
        for k, (a, b) in enumerate(_bounds(fits)[:4]):
            moved[k] += switched_costs(d.t, d.u, d.y, m, a, b, i0, i1, w0, ar)[0][j] / scale
        fits_by[d.name] = (fits[0], fits[1])
        dt_max = max(dt_max, dt)
    if not fits_by:
        return None
    total -= total.min()
    gain = float(min(total[0], total[-1]))
    ends = [_set(c, taus) for c in (total, *moved) if np.any(c)]
    if np.any(damped):  # where no overdispersed channel places the change alone
        ends.append(_set(damped, taus))
    # A change inside a sample interval is modelled by the switch at either end of it, and
    # the samples' own time stamps are only good to a sample: one sample more each side.
    lo_t = min(e[0] for e in ends) - dt_max
    hi_t = max(e[1] for e in ends) + dt_max
    core = (ends[0][0] - dt_max, ends[0][1] + dt_max)
    # Point estimate: the median of the likelihood over tau (flat prior), which is the middle
    # of a flat stretch where the data cannot tell and the minimum where they can.
    p = np.exp(-0.5 * total)
    cdf = np.cumsum(p) / p.sum()
    t_hat = float(np.clip(taus[int(np.searchsorted(cdf, 0.5))], lo_t, hi_t))
    return Placement(taus, total, t_hat, lo_t, hi_t, fits_by, gain, core)
