"""Online change detection of one channel (what `mavid live` runs per sample).

Two streaming estimators (`mavid.online.OnlineEstimator`) fed the same delayed-stick samples,
a long-memory reference and a short-memory "recent" one. Per read-out (O(1), a 4x4 solve) the
GLR of the recent data under the reference model against their own fit; an alarm after
`persistence` s above the threshold, with the change time taken as the start of that
excursion (the last time the statistic was below the lower threshold). The estimators only
sum while the stick moves, so an unexcited channel neither raises nor lowers the statistic;
an alarm carries the direction of the change (Alarm.kind: a drop lowers T). `mavid live`
takes an alarm as the cue to run the offline search (mavid.drop.detect_drop) on its buffers,
which places the change, bounds it and reads the physics over all channels.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from mavid.online import OnlineConfig, OnlineEstimator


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

    @property
    def T_ratio(self) -> float:
        """T after / before (NaN when either estimate has no T)."""
        a, b = getattr(self.before, "T", math.nan), getattr(self.after, "T", math.nan)
        return b / a if a > 0 and math.isfinite(b) else math.nan

    @property
    def kind(self) -> str:
        """'payload drop' when T fell (less inertia or mass), else 'change of dynamics' (the
        offline search, mavid.drop, gives the verdict over all channels)."""
        return "payload drop" if self.T_ratio < 1.0 else "change of dynamics"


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
        th_ref = _solve(ref)
        th_cur = _solve(cur)
        if th_ref is None or th_cur is None:
            return 0.0
        own = _rss_of(cur, th_cur)
        other = _rss_of(cur, th_ref)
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
        self.ref.R, self.ref.r = list(self.cur.R), list(self.cur.r)
        self.ref.syy, self.ref.n_eff = self.cur.syy, self.cur.n_eff
        self._t_low, self._t_high = t, math.nan
        return alarm


def _solve(est: OnlineEstimator) -> list[float] | None:
    from mavid.identify.linsolve import solve_small

    return solve_small(est._matrix(), est.r, rcond=1e-9)


def _rss_of(est: OnlineEstimator, th: list[float]) -> float:
    """sum w (F y - phi theta)^2 from the estimator's sums, for any theta."""
    m = est._matrix()
    quad = sum(th[i] * m[i][j] * th[j] for i in range(4) for j in range(4))
    return max(est.syy - 2.0 * sum(th[i] * est.r[i] for i in range(4)) + quad, 0.0)
