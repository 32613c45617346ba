"""One change time for all channels: add the channels' scans, place the change and say where
the data allow it to be.

A payload changes every axis at the same instant, so the joint log-likelihood ratio of a
change at tau is the sum of the channels' LR(tau) (independent residuals after whitening; each
channel's whitened IV Wald statistic stands for its LR, scan.py).
The change is declared when the joint maximum exceeds the threshold and enough channels
support it on their own. Its uncertainty comes from inverting the likelihood ratio: the 95 %
set of change times is {tau: LR(tau_hat) - LR(tau) <= 7.35}, with 7.35 the 95 % point of
max_r (2 W(r) - |r|) (W a two-sided Brownian motion; Bai 1997, Hansen 2000: P(x) =
(1 - exp(-x/2))^2). Where every channel's stick is still the joint LR is flat, so that set
runs from the last manoeuvre the old model explains to the first one it does not; inside a
manoeuvre it is as narrow as the data make it. The point estimate is the middle of the flat
top around the maximum (the data cannot tell its points apart).

A channel only contributes where it can see a change: its LR is counted at tau only when it
has counted (excited) samples within `reach` s on both sides of tau, so a channel that was
not flown around tau adds nothing there (and cannot move the estimate), while one with a
short pause across tau still adds its plateau.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from mavid.detect.scan import ChangeProfile
from mavid.jsonsafe import finite_or_none

if TYPE_CHECKING:  # refine imports this module
    from mavid.detect.refine import Placement

#: Joint LR above which a change is declared (checked on no-drop SITL flights in calm air, OU
#: gusts and the SITL's moderate Dryden wind, steps, chirps and mixed inputs: the whitened
#: IV scan's joint maximum stays below ~45 there; see `mavid bench detect`).
DEFAULT_THRESHOLD = 60.0
#: Channels that must support a change, and the channel LR at the change that counts as
#: support (chi-square(4) at one tau: 99.9 % = 18.5).
MIN_CHANNELS = 2
CHANNEL_LEVEL = 18.5
#: 95 % point of the break-date LR (see module docstring).
INTERVAL_LR = -2.0 * math.log(1.0 - math.sqrt(0.95))
#: Grid step [s] of the joint profile; LR tolerance of the flat top.
GRID_STEP = 0.02
FLAT = 0.5
#: Longest pause [s] of a channel's excitation across which it still speaks about tau.
REACH = 8.0


@dataclass
class Detection:
    """Outcome of the search: `detected` when the joint peak `stat` exceeds `threshold` with
    `support` channels backing it; t [s] is the change time, `interval` its 95 % set (hull)
    [s]; `direction` per supporting channel T_after/T_before at t (a drop lowers T);
    `profiles` the per-channel scans, `t_grid`/`joint` the summed profile."""

    detected: bool
    t: float
    stat: float
    threshold: float
    profiles: dict[str, ChangeProfile] = field(default_factory=dict)
    t_grid: np.ndarray = field(default_factory=lambda: np.zeros(0))
    joint: np.ndarray = field(default_factory=lambda: np.zeros(0))
    interval: tuple[float, float] = (math.nan, math.nan)
    support: int = 0
    direction: dict[str, float] = field(default_factory=dict)
    t_coarse: float = math.nan  # the scan's time before placement (refine.py) [s]
    coarse_interval: tuple[float, float] = (math.nan, math.nan)  # the scan's 95 % set [s]
    placed_interval: tuple[float, float] = (math.nan, math.nan)  # side fits as fitted [s]
    placement: Placement | None = None  # the placement that set t (not serialised)

    def to_dict(self) -> dict:
        f = finite_or_none
        return {"detected": self.detected, "t": f(self.t), "t_coarse": f(self.t_coarse),
                "coarse_interval": [f(self.coarse_interval[0]), f(self.coarse_interval[1])],
                "interval": [f(self.interval[0]), f(self.interval[1])],
                "placed_interval": [f(self.placed_interval[0]), f(self.placed_interval[1])],
                "stat": self.stat, "threshold": self.threshold, "support": self.support,
                "T_ratio": {n: f(r) for n, r in self.direction.items()},
                "channels": {n: {"t_peak": f(p.peak[0]), "stat_peak": p.peak[1],
                                 "stat_at_t": p.at(self.t) if math.isfinite(self.t) else None,
                                 "samples_per_independent": p.corr}
                             for n, p in self.profiles.items()}}


def seen(p: ChangeProfile, grid: np.ndarray, reach: float = REACH) -> np.ndarray:
    """True at grid times with counted samples of p within `reach` s before and after."""
    te = p.t[p.excited]
    if te.size == 0:
        return np.zeros(grid.size, bool)
    i = np.searchsorted(te, grid)
    before = (i > 0) & (grid - te[np.maximum(i - 1, 0)] <= reach)
    after = (i < te.size) & (te[np.minimum(i, te.size - 1)] - grid <= reach)
    return before & after


def contributions(profiles: list[ChangeProfile], grid: np.ndarray,
                  reach: float = REACH, hold: bool = False) -> np.ndarray:
    """[channels x grid] LR of each profile where it can see a change, else 0. hold: also
    between a profile's end candidate and its last counted sample (and its first counted
    sample and first candidate), its end value: a change there has less than min_side of
    counted time on one side, so the channel cannot say where in that stretch it lies, not
    that it is not there (a log or a live buffer that ends soon after the change)."""
    out = np.zeros((len(profiles), grid.size))
    for k, p in enumerate(profiles):
        inside = (grid >= p.t[0]) & (grid <= p.t[-1]) & seen(p, grid, reach)
        out[k, inside] = np.interp(grid[inside], p.t, p.stat)
        if not hold:
            continue
        first, last = p.span
        ends = seen(p, p.t[[0, -1]], reach)
        if ends[0]:
            out[k, (grid >= first) & (grid < p.t[0])] = p.stat[0]
        if ends[1]:
            out[k, (grid > p.t[-1]) & (grid <= last)] = p.stat[-1]
    return out


def _run(mask: np.ndarray, i: int) -> tuple[int, int]:
    a = e = i
    while a > 0 and mask[a - 1]:
        a -= 1
    while e < mask.size - 1 and mask[e + 1]:
        e += 1
    return a, e


def detect_change(profiles: list[ChangeProfile], threshold: float = DEFAULT_THRESHOLD,
                  step: float = GRID_STEP, min_channels: int = MIN_CHANNELS,
                  reach: float = REACH) -> Detection:
    """Add the channels' profiles on a common grid, take the maximum, invert the LR for the
    interval and count the supporting channels (module docstring)."""
    profiles = [p for p in profiles if p.t.size]
    by_name = {p.name: p for p in profiles}
    if not profiles:
        return Detection(False, math.nan, 0.0, threshold, by_name)
    lo = min(float(p.t[0]) for p in profiles)
    first = min(float(np.nanmin([p.t[0], p.span[0]])) for p in profiles)
    hi = max(float(np.nanmax([p.t[-1], p.span[1]])) for p in profiles)
    # the candidates' grid from the first candidate (the same points with or without held
    # ends: the placement window is taken from them), held starts before it
    before = lo - step * np.arange(math.ceil((lo - first) / step - 1e-9), 0, -1)
    grid = np.concatenate([before, np.arange(lo, hi + step / 2, step)])
    # The threshold sees each channel's candidates only; the time and its set also see the
    # ends held (contributions), else a change near the end of the data is pulled back to
    # where every channel still has candidates, its set excluding the truth (a live buffer
    # 10 s after a drop: 51.2 s in [49.7, 52.2] for a drop at 55.4).
    stat = float(contributions(profiles, grid, reach).sum(axis=0).max())
    per = contributions(profiles, grid, reach, hold=True)
    joint = per.sum(axis=0)
    i = int(np.argmax(joint))
    peak = float(joint[i])
    a, e = _run(joint >= peak - FLAT, i)
    t_hat = float(0.5 * (grid[a] + grid[e]))
    inside = np.flatnonzero(joint >= peak - INTERVAL_LR)
    j = int(np.clip(np.searchsorted(grid, t_hat), 0, grid.size - 1))
    direction, support = {}, 0
    for k, p in enumerate(profiles):
        if per[k, j] >= CHANNEL_LEVEL:
            support += 1
            direction[p.name] = p.T_ratio(t_hat)
    return Detection(stat > threshold and support >= min_channels, t_hat, stat, threshold,
                     by_name, grid, joint, (float(grid[inside[0]]), float(grid[inside[-1]])),
                     support, direction)
