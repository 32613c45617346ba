"""The previous online cue of `mavid live` (until session 5), kept as the benchmark's comparison:
two least-squares estimators of mavid.online (a 120 s reference and a 4 s recent memory) and
the GLR of the recent data under the reference against their own fit, with a fixed
correction for correlated residuals (no instruments, no whitening: gusts make it fire).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from mavid.detect.online import Alarm
from mavid.detect.stream import Excursion, StickDelay
from mavid.online import OnlineConfig, OnlineEstimator


@dataclass(frozen=True)
class GLRConfig:
    """As the old DetectorConfig: bandwidth [rad/s], delay [s], memories [s], GLR alarm and
    excursion-start levels, persistence [s], read-out interval [s]."""

    bandwidth: float = 4.0
    delay: float = 0.0
    reference_time: float = 120.0
    recent_time: float = 4.0
    threshold: float = 6.0
    low: float = 2.5
    persistence: float = 0.3
    every: float = 0.1


class GLRDetector:
    """update(t, u, y) -> Alarm | None, as the old OnlineChangeDetector."""

    def __init__(self, config: GLRConfig | None = None, **kwargs: float):
        self.cfg = c = config if config is not None else GLRConfig(**kwargs)
        base = {"bandwidth": c.bandwidth, "min_info": 0.0, "max_rel_ci": math.inf}
        self.ref = OnlineEstimator(OnlineConfig(forgetting_time=c.reference_time, **base))
        self.cur = OnlineEstimator(OnlineConfig(forgetting_time=c.recent_time, **base))
        self.delay = StickDelay(c.delay)
        self._next, self._dt, self.stat = -math.inf, 0.0, 0.0
        self.excursion = Excursion(c.threshold, c.low, c.persistence)

    def glr(self) -> float:
        cur, ref = self.cur, self.ref
        if cur.n_eff < 0.75 * self.cfg.recent_time / max(self._dt, 1e-6) or \
                ref.n_eff < 2.0 * cur.n_eff:
            return 0.0
        th_ref, th_cur = ref.solve(), cur.solve()
        if th_ref is None or th_cur is None:
            return 0.0
        own, other = cur.rss(th_cur), cur.rss(th_ref)
        corr = max(1.0, 2.0 / (self.cfg.bandwidth * self._dt))
        return max(0.0, cur.n_eff / corr * math.log(max(other, own) / own)) if own > 0 else 0.0

    def update(self, t: float, u: float, y: float) -> Alarm | None:
        ud = self.delay(t, u)
        if ud is None:
            return None
        last = self.cur.t_last
        self.ref.update(t, ud, y)
        self.cur.update(t, ud, y)
        if last is not None and t > last:
            self._dt = t - last
        if t < self._next or not self._dt > 0:
            return None
        c = self.cfg
        self._next = t + c.every
        self.stat = s = self.glr()
        t_change = self.excursion(t, s)
        if t_change is None:
            return None
        alarm = Alarm(t_change, t, s, self.ref.estimate(), self.cur.estimate())
        self.ref.adopt_sums(self.cur)
        return alarm
