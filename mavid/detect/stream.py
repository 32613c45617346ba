"""Streaming building blocks of the online change detector (mavid.detect.online): the exact
zero-order-hold step of a second-order model, the alarm rule of a read-out statistic, a stick
delay line, and the AR whitening of a residual and its regressors. O(1) work and memory each.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from mavid.lti2 import _expm2


def model_step(a: float, b: float, h: float) -> tuple[float, ...] | None:
    """Exact zero-order-hold step over h [s] of a r'' + b r' + r = v (a = T^2 [s^2],
    b = 2 T zeta [s]): (Phi00, Phi01, Phi10, Phi11, Gamma0, Gamma1) of the state (r, r') for a
    unit input; None for a model that is not stable."""
    if not (a > 0 and b > 0):
        return None
    a0, a1 = 1.0 / a, b / a
    # a stiff model (T^2 -> 0 after a large alarm step) has e^{lambda h} far below 1e-300:
    # the closed form of lti2 takes the eigenvalues apart instead of cosh/sinh, no overflow
    p00, p01, p10, p11 = _expm2(0.0, h, -a0 * h, -a1 * h)
    return p00, p01, p10, p11, 1.0 - p11 - a1 * p01, a0 * p01


class Excursion:
    """The alarm rule of a statistic read out over time: above `threshold` for `persistence`
    s; the change time is the start of the excursion (the last read-out below `low`).
    call(t [s], stat) -> that change time at an alarm (and re-arms), else None."""

    def __init__(self, threshold: float, low: float, persistence: float):
        self.threshold, self.low, self.persistence = threshold, low, persistence
        self.t_low = self.t_high = math.nan

    def __call__(self, t: float, s: float) -> float | None:
        if s < self.low:
            self.t_low, self.t_high = t, math.nan
            return None
        if s < self.threshold:
            self.t_high = math.nan
            return None
        if math.isnan(self.t_high):
            self.t_high = t
        if t - self.t_high < self.persistence:
            return None
        t_change = self.t_low if math.isfinite(self.t_low) else t
        self.t_low, self.t_high = t, math.nan
        return t_change


class StickDelay:
    """A delay line: call(t [s], u) -> the stick held at t - delay, None before it fills."""

    def __init__(self, delay: float):
        self.delay = delay
        self.line: deque[tuple[float, float]] = deque()
        self.held: float | None = None

    def __call__(self, t: float, u: float) -> float | None:
        if self.delay <= 0:
            return u
        line = self.line
        line.append((t, u))
        while line and line[0][0] <= t - self.delay + 1e-6:  # 1 µs: float time stamps
            self.held = line.popleft()[1]
        return self.held


class ARWhitener:
    """An AR(p) model of a residual, fitted by least squares (the covariance method) on
    forgotten sums of its lagged products, whitening the residual and its regressors alike:
    D(q) = 1 + a1 q^-1 + ... + ap q^-p, the order <= p by BIC at each refresh. Least squares,
    not Yule-Walker: gusts put the residual's spectrum far above its white floor, where
    autocovariance estimates leave Yule-Walker's innovation variance several times too small.

    step(x, learn, lam) -> the columns x (x[0] the residual) whitened, or None while the line
    fills. Memory: (p+1)(p+2)/2 sums and a line of p+1 rows.
    """

    def __init__(self, order: int, columns: int):
        self.order = order
        self.S = [0.0] * ((order + 1) * (order + 2) // 2)  # sum w v v', v = d_t .. d_(t-p)
        self.n = 0.0
        self.lines: deque[tuple[float, ...]] = deque(maxlen=order + 1)
        self.a = [1.0]
        self.variance = math.nan

    def step(self, x: tuple[float, ...], learn: bool, lam: float) -> list[float] | None:
        lines = self.lines
        lines.appendleft(x)
        if len(lines) <= self.order:
            return None
        if learn:
            v = [row[0] for row in lines]
            prods = [vi * vj for i, vi in enumerate(v) for vj in v[i:]]
            self.S = [lam * a + b for a, b in zip(self.S, prods, strict=True)]
            self.n = lam * self.n + 1.0
        a = self.a
        return [sum(aj * row[c] for aj, row in zip(a, lines, strict=False))
                for c in range(len(x))]

    def refresh(self) -> None:
        """The AR polynomial and innovation variance from the sums; the order by BIC."""
        p, n = self.order, self.n
        if not n > 10 * (p + 1):
            return
        S = np.zeros((p + 1, p + 1))
        S[np.triu_indices(p + 1)] = self.S
        S = S + np.triu(S, 1).T
        best = (math.inf, [1.0], S[0, 0])
        for m in range(p + 1):
            if m:
                try:
                    a = np.linalg.solve(S[1:m + 1, 1:m + 1], -S[1:m + 1, 0])
                except np.linalg.LinAlgError:
                    break
                err = float(S[0, 0] + a @ S[1:m + 1, 0])
                coef = [1.0, *a.tolist()]
            else:
                err, coef = float(S[0, 0]), [1.0]
            bic = n * math.log(max(err, 1e-300) / n) + m * math.log(n)
            if bic < best[0]:
                best = (bic, coef, err)
        self.a, self.variance = best[1], max(best[2], 0.0) / n

    @property
    def constant(self) -> float:
        """A constant column whitened: the sum of the AR coefficients."""
        return sum(self.a)
