"""Detection of an abrupt change of a channel's dynamics (a payload drop), offline and online.

Both work on the state-variable-filter regression the estimators use: with F(s) = 1/(s/lam+1)^2,

    F y = -T^2 s^2F y - 2 T zeta sF y + k F u(t - delay) + bias        (equation error e)

Offline (`change_profile`, `detect_change`): for every candidate split time tau, least squares
on each side from cumulative sums (O(1) per tau after one O(N) pass) and the log-likelihood
ratio of "two models" against "one model",

    LR(tau) = n_eff * log(RSS_all / (RSS_pre(tau) + RSS_post(tau))),

with n_eff the excited sample count divided by the filter's correlation length (the filtered
residuals are coloured). Channels are combined by adding their profiles on a common time grid:
a channel flown only before the drop and another only after it each localise one side. The
drop is declared when the joint maximum exceeds `DEFAULT_THRESHOLD`, calibrated on the SITL's
no-drop flights (see `mavid bench online` and tests/test_detect.py).

Online (`OnlineChangeDetector`): two streaming estimators (`mavid.online.OnlineEstimator`) fed
the same delayed-stick samples, a long-memory reference and a short-memory "recent" one. Per
read-out (O(1), a 4x4 solve) the GLR of the recent data under the reference model against
their own fit; an alarm after `persistence` s above the threshold, with the change time taken
as the start of that excursion (the last time the statistic was below the lower threshold).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from mavid.identify.svf import Prefilter
from mavid.jsonsafe import finite_or_none
from mavid.model import SecondOrder
from mavid.online import OnlineConfig, OnlineEstimator
from mavid.segments import DEFAULT_THRESHOLD as EXCITE_STD
from mavid.segments import DEFAULT_WINDOW as EXCITE_WINDOW
from mavid.segments import rolling_std

#: Joint LR above which a change is declared: the largest over 18 no-drop SITL flights (no-drop,
#: noisy, heavy-payload without release; seeds 0-5) was 41, bundled drops give > 240.
DEFAULT_THRESHOLD = 60.0
#: Channels that must support a change, and the per-channel LR that counts as support (no-drop
#: flights: per-channel peaks up to ~28; drops: the two strongest channels >= 36).
MIN_CHANNELS = 2
CHANNEL_LEVEL = 15.0
PLATEAU_REACH = 5.0  # s
#: Least excited time [s] on each side of a candidate split.
MIN_SIDE = 4.0
#: Grid step [s] of the joint profile.
GRID_STEP = 0.05
#: Least fit [%] of a side model used to refine the change time.
MIN_REFINE_FIT = 70.0
SIDE = 120.0  # [s] of data each side of a change that refine_change fits


@dataclass
class ChangeProfile:
    """LR(tau) of one channel at candidate split times t [s]; n_eff the effective sample count
    (excited samples / correlation length); the stat is 0 where a side lacks excitation."""

    name: str
    t: np.ndarray
    stat: np.ndarray
    n_eff: float

    @property
    def peak(self) -> tuple[float, float]:
        """(time [s], LR) of the maximum; (nan, 0) for an empty profile."""
        if self.stat.size == 0:
            return math.nan, 0.0
        i = int(np.argmax(self.stat))
        return float(self.t[i]), float(self.stat[i])


@dataclass
class Detection:
    """Outcome of the offline search: `detected` when the joint peak `stat` exceeds
    `threshold`; t [s] is the estimated change time (same clock as the channels' t);
    `profiles` are the per-channel scans, `t_grid`/`joint` the summed profile."""

    detected: bool
    t: float
    stat: float
    threshold: float
    profiles: dict[str, ChangeProfile] = field(default_factory=dict)
    t_grid: np.ndarray = field(default_factory=lambda: np.zeros(0))
    joint: np.ndarray = field(default_factory=lambda: np.zeros(0))
    interval: tuple[float, float] = (math.nan, math.nan)  # where the change may lie [s]
    t_coarse: float = math.nan  # the scan's time before refinement [s]
    support: int = 0  # channels whose own statistic backs the change

    def to_dict(self) -> dict:
        f = finite_or_none
        return {"detected": self.detected, "t": f(self.t), "t_coarse": f(self.t_coarse),
                "interval": [f(self.interval[0]), f(self.interval[1])],
                "stat": self.stat, "threshold": self.threshold, "support": self.support,
                "channels": {n: {"t_peak": f(p.peak[0]),
                                 "stat_peak": p.peak[1]} for n, p in self.profiles.items()}}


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


def _rss(A: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Least-squares residual sums of squares for stacked normal equations (A theta = b)."""
    scale = np.maximum(np.einsum("...ii->...i", A).max(axis=-1), 1e-300)
    ridge = 1e-10 * scale[..., None, None] * np.eye(4)
    th = np.linalg.solve(A + ridge, b[..., None])[..., 0]
    return np.maximum(c - np.einsum("...i,...i->...", th, b), 0.0)


def change_profile(t: np.ndarray, u: np.ndarray, y: np.ndarray, *, bandwidth: float,
                   delay: float = 0.0, valid: np.ndarray | None = None,
                   weights: np.ndarray | None = None, min_side: float = MIN_SIDE,
                   step: float = 0.1, name: str = "channel") -> ChangeProfile:
    """LR(tau) of one channel over uniformly sampled t [s], stick u, response y.

    bandwidth [rad/s]: SVF lam, near 1/T; delay [s]: the stick-to-response delay (from a batch
    fit); weights: which samples count (default: excited and valid, see excited_mask);
    min_side [s]: least excited time on each side; step [s]: candidate spacing.
    """
    t = np.asarray(t, float)
    n = t.size
    if n < 10:
        return ChangeProfile(name, t[:0], np.zeros(0), 0.0)
    dt = float((t[-1] - t[0]) / (n - 1))
    if weights is None:
        weights = excited_mask(u, dt, valid)
    w = np.asarray(weights, float).copy()
    w[: int(math.ceil(6.0 / (bandwidth * dt)))] = 0.0  # filter start-up
    phi, z = regressors(u, y, dt, bandwidth, delay)
    A, b, c, cnt = _cumulative(phi, z, w)
    need = min_side / dt
    stride = max(1, int(round(step / dt)))
    idx = np.arange(stride, n - 1, stride)
    idx = idx[(cnt[idx] >= need) & (cnt[n] - cnt[idx] >= need)]
    corr = max(1.0, 2.0 / (bandwidth * dt))  # samples per independent residual
    n_eff = float(cnt[n]) / corr
    if idx.size == 0:
        return ChangeProfile(name, t[:0], np.zeros(0), n_eff)
    rss0 = float(_rss(A[n], b[n], c[n]))
    pre = _rss(A[idx], b[idx], c[idx])
    post = _rss(A[n] - A[idx], b[n] - b[idx], c[n] - c[idx])
    with np.errstate(divide="ignore", invalid="ignore"):
        stat = n_eff * np.log(rss0 / np.maximum(pre + post, 1e-300))
    stat = np.where(np.isfinite(stat), np.maximum(stat, 0.0), 0.0)
    return ChangeProfile(name, t[idx], stat, n_eff)


def detect_change(profiles: list[ChangeProfile], threshold: float = DEFAULT_THRESHOLD,
                  step: float = GRID_STEP, min_channels: int = MIN_CHANNELS) -> Detection:
    """Add the channels' profiles on a common grid and take the maximum.

    A change is declared when the joint maximum exceeds `threshold` and at least
    `min_channels` channels support it (profile >= CHANNEL_LEVEL at the change time or, for a
    channel not excited there, at its own peak within PLATEAU_REACH s): a payload changes
    every axis' inertia, while wind or a mode change on real flights often moves just one.

    Between candidate times a profile is linearly interpolated; outside its range it adds 0.
    The change time is the middle of the run of grid points within 1 % of the joint maximum
    (a channel without excitation near the change leaves a plateau, not a point).
    """
    profiles = [p for p in profiles if p.t.size]
    by_name = {p.name: p for p in profiles}
    if not profiles:
        return Detection(False, math.nan, 0.0, threshold, by_name)
    lo = min(float(p.t[0]) for p in profiles)
    hi = max(float(p.t[-1]) for p in profiles)
    grid = np.arange(lo, hi + step / 2, step)
    joint = np.zeros(grid.size)
    for p in profiles:
        inside = (grid >= p.t[0]) & (grid <= p.t[-1])
        joint[inside] += np.interp(grid[inside], p.t, p.stat)
    i = int(np.argmax(joint))
    peak = float(joint[i])
    near = joint >= peak - max(0.01 * peak, 1e-12)
    a = i
    while a > 0 and near[a - 1]:
        a -= 1
    e = i
    while e < grid.size - 1 and near[e + 1]:
        e += 1
    t_hat = 0.5 * (grid[a] + grid[e])
    support = 0
    for p in profiles:
        near_t = np.abs(p.t - t_hat) <= PLATEAU_REACH
        if near_t.any() and float(np.max(p.stat[near_t])) >= CHANNEL_LEVEL:
            support += 1
    return Detection(peak > threshold and support >= min_channels, float(t_hat), peak,
                     threshold, by_name, grid, joint, (float(grid[a]), float(grid[e])),
                     support=support)


@dataclass
class ChannelData:
    """What refine_change needs of one channel: uniform t [s], stick u, response y, the samples
    that count (weights, for the side fits), valid samples, T [s] and delay [s] hints."""

    name: str
    t: np.ndarray
    u: np.ndarray
    y: np.ndarray
    weights: np.ndarray
    valid: np.ndarray
    T: float
    delay: float


def switched_cost(t: np.ndarray, u: np.ndarray, y: np.ndarray, valid: np.ndarray,
                  pre: SecondOrder, post: SecondOrder, taus: np.ndarray,
                  lead: float) -> np.ndarray:
    """Output-error sum of squares over [taus[0], taus[-1]] of the model that is `pre` until
    tau and `post` after it (state kept at the switch), for each tau; the simulation starts
    `lead` s before the window from the measured response at rest-free initial conditions."""
    dt = float((t[-1] - t[0]) / (t.size - 1))
    i0 = max(int(np.searchsorted(t, taus[0] - lead)), 1)
    i1 = min(int(np.searchsorted(t, taus[-1])) + 1, t.size)
    w0 = int(np.searchsorted(t, taus[0]))
    seg_u, seg_y = u[i0:i1], y[i0:i1]
    x0 = (y[i0] - pre.bias, (y[i0 + 1] - y[i0 - 1]) / (2 * dt)) if i0 + 1 < t.size else None
    y_pre = pre.simulate(seg_u, dt, x0=x0, u_before=u[i0 - 1])
    dy = np.gradient(y_pre, dt)
    m = valid[i0:i1].copy()
    m[: w0 - i0] = False
    e_pre = np.where(m, (seg_y - y_pre) ** 2, 0.0)
    c_pre = np.concatenate([[0.0], np.cumsum(e_pre)])
    out = np.empty(taus.size)
    for j, tau in enumerate(taus):
        k = int(np.searchsorted(t, tau)) - i0
        k = min(max(k, 1), seg_u.size - 1)
        xk = (y_pre[k] - pre.bias, dy[k])
        y_post = post.simulate(seg_u[k:], dt, x0=(xk[0] + pre.bias - post.bias, xk[1]),
                               u_before=seg_u[k - 1])
        out[j] = c_pre[k] + float(np.sum(np.where(m[k:], (seg_y[k:] - y_post) ** 2, 0.0)))
    return out


def refine_change(data: list[ChannelData], t_hat: float, half_width: float = 3.0,
                  step: float = 0.02, margin: float = 10.0) -> tuple[float, float, float] | None:
    """Place a change found near t_hat [s] more sharply: (t, lo, hi) [s] or None.

    Each channel's pre and post models come from batch fits (mavid.identify) outside the
    window t_hat +- half_width; inside it, the output-error cost of switching from the pre to
    the post model at tau (switched_cost), scaled by the fits' residual variance, is added over
    channels. t is the minimum, [lo, hi] where the cost is within `margin` of it.
    """
    from mavid.errors import MavidError
    from mavid.identify import identify

    lo_w, hi_w = t_hat - half_width, t_hat + half_width
    taus = np.arange(lo_w, hi_w + step / 2, step)
    total = np.zeros(taus.size)
    used = 0
    for d in data:
        fits = []
        # The nearest SIDE seconds on each side: enough for the pre/post models, and an
        # hour-long log costs no more than a short one.
        for side in ((d.t < lo_w - 0.5) & (d.t > lo_w - SIDE),
                     (d.t > hi_w + 0.5) & (d.t < hi_w + SIDE)):
            m = side & d.weights.astype(bool)
            idx = np.flatnonzero(m)
            if idx.size < 100:
                break
            sl = slice(idx[0], idx[-1] + 1)
            if not d.valid[sl].all():
                break
            try:
                fits.append(identify(d.t[sl], d.u[sl], d.y[sl], name=d.name))
            except MavidError:
                break
        if len(fits) < 2 or not all(f.fit_percent > MIN_REFINE_FIT for f in fits):
            continue
        lead = 8.0 * max(f.T * max(f.zeta, 0.3) for f in fits)
        if taus[0] - lead < d.t[0] + 1.0 or taus[-1] > d.t[-1]:
            continue
        s2 = float(np.mean([f.residual_rms**2 for f in fits]))
        cost = switched_cost(d.t, d.u, d.y, d.valid, fits[0].model, fits[1].model, taus, lead)
        total += cost / max(s2, 1e-12)
        used += 1
    if not used:
        return None
    i = int(np.argmin(total))
    near = np.flatnonzero(total <= total[i] + margin)
    return float(taus[i]), float(taus[near[0]]), float(taus[near[-1]])


# =============================================================================================
# online
# =============================================================================================
@dataclass(frozen=True)
class DetectorConfig:
    """bandwidth [rad/s] (SVF, near 1/T); delay [s] of the stick (a delay line feeds the
    estimators u(t - delay)); reference_time / recent_time [s]: memories of the two estimators;
    threshold / low: GLR alarm and excursion-start levels; persistence [s] above threshold
    before the alarm; every [s]: read-out interval."""

    bandwidth: float = 4.0
    delay: float = 0.0
    reference_time: float = 120.0
    recent_time: float = 4.0
    threshold: float = 6.0
    low: float = 2.5
    persistence: float = 0.3
    every: float = 0.1


@dataclass
class Alarm:
    """An online detection: the change time t_change and the alarm time t_alarm [s], the
    statistic at the alarm, and the reference/recent estimates (mavid.online.OnlineEstimate)."""

    t_change: float
    t_alarm: float
    stat: float
    before: object
    after: object


class OnlineChangeDetector:
    """Per-sample O(1) change detector of one channel (see module docstring).

    update(t, u, y) -> Alarm | None. The statistic is computed every `every` s; memory is two
    estimators' sums plus a delay line of delay/dt samples.
    """

    def __init__(self, config: DetectorConfig | None = None, **kwargs: float):
        self.cfg = config if config is not None else DetectorConfig(**kwargs)
        c = self.cfg
        base = {"bandwidth": c.bandwidth, "min_info": 0.0, "max_rel_ci": math.inf}
        self.ref = OnlineEstimator(OnlineConfig(forgetting_time=c.reference_time, **base))
        self.cur = OnlineEstimator(OnlineConfig(forgetting_time=c.recent_time, **base))
        self.reset()

    def reset(self) -> None:
        self.ref.reset()
        self.cur.reset()
        self._line: deque[tuple[float, float]] = deque()
        self._u_held: float | None = None
        self._next = -math.inf
        self._t_low = math.nan
        self._t_high = math.nan
        self.stat = 0.0
        self.alarms: list[Alarm] = []

    def _delayed(self, t: float, u: float) -> float | None:
        """The stick value at t - delay (held), or None before the line has filled."""
        d = self.cfg.delay
        if d <= 0:
            return u
        line = self._line
        line.append((t, u))
        while line and line[0][0] <= t - d:
            self._u_held = line.popleft()[1]
        return self._u_held

    def glr(self) -> float:
        """Recent data under the reference model against their own fit (>= 0)."""
        cur, ref = self.cur, self.ref
        n_min = 3.0 * self.cfg.recent_time / max(self._dt, 1e-6) * 0.25
        if cur.n_eff < n_min or ref.n_eff < 2.0 * cur.n_eff:
            return 0.0
        th_ref = ref.solve()
        th_cur = cur.solve()
        if th_ref is None or th_cur is None:
            return 0.0
        own = cur.rss(th_cur)
        other = cur.rss(th_ref)
        corr = max(1.0, 2.0 / (self.cfg.bandwidth * self._dt))
        if not own > 0:
            return 0.0
        return max(0.0, cur.n_eff / corr * math.log(max(other, own) / own))

    def update(self, t: float, u: float, y: float) -> Alarm | None:
        """Add one sample (t [s], stick u, response y); an Alarm when a change is declared."""
        ud = self._delayed(t, u)
        if ud is None:
            return None
        last = self.cur.t_last
        self.ref.update(t, ud, y)
        self.cur.update(t, ud, y)
        if last is not None and t > last:
            self._dt = t - last
        if t < self._next or self.cur.t_last is None or not hasattr(self, "_dt"):
            return None
        self._next = t + self.cfg.every
        c = self.cfg
        self.stat = s = self.glr()
        if s < c.low:
            self._t_low, self._t_high = t, math.nan
            return None
        if s < c.threshold:
            self._t_high = math.nan
            return None
        if math.isnan(self._t_high):
            self._t_high = t
        if t - self._t_high < c.persistence:
            return None
        t_change = self._t_low if math.isfinite(self._t_low) else t
        alarm = Alarm(t_change, t, s, self.ref.estimate(), self.cur.estimate())
        self.alarms.append(alarm)
        # Re-arm: the recent sums become the new reference.
        self.ref.adopt_sums(self.cur)
        self._t_low, self._t_high = t, math.nan
        return alarm

