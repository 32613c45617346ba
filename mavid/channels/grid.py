"""Resampling onto one uniform grid: stick zero-order held, response linear, gaps invalid."""

from __future__ import annotations

import math

import numpy as np

from mavid.channels.series import Channel, Series, Source
from mavid.channels.spec import MAX_RATE_HZ
from mavid.errors import ChannelError
from mavid.segments import find_segments


def build_channel(name: str, u: Series, y: Series, y_unit: str,
                  segment_kw: dict | None = None, armed: Series | None = None) -> Channel:
    """Resample stick (zero-order hold) and response (linear) onto one uniform grid.

    armed: 1/0 arming state (held); disarmed samples are invalid (a disarmed vehicle does not
    respond to the stick)."""
    for s, what in ((u, "stick"), (y, "response")):
        if s.t.size < 2:
            raise ChannelError(f"{what} {s.source} has fewer than 2 samples")
    t0, t1 = max(u.t[0], y.t[0]), min(u.t[-1], y.t[-1])
    if t1 - t0 < 1.0:
        raise ChannelError(
            f"stick ({u.source}, {u.t[0]:.1f}-{u.t[-1]:.1f} s) and response "
            f"({y.source}, {y.t[0]:.1f}-{y.t[-1]:.1f} s) overlap for less than 1 s")
    rate = min(MAX_RATE_HZ, y.rate if y.rate > 0 else MAX_RATE_HZ)
    dt = round(1.0 / rate, 4)
    n = int(math.floor((t1 - t0) / dt + 1e-9)) + 1
    if n > 50_000_000:
        raise ChannelError(f"the data span {t1 - t0:.3g} s at {1 / dt:.3g} Hz: corrupt "
                           "timestamps?")
    t = t0 + dt * np.arange(n)
    uu = held_mean(u.t, u.v.astype(float), t, dt)
    yy = np.interp(t, y.t, y.v.astype(float))
    valid = _covered(u.t, t) & _covered(y.t, t)
    warnings = []
    if valid.mean() < 0.95:
        warnings.append(f"{100 * (1 - valid.mean()):.0f} % of {t1 - t0:.0f} s lie in data gaps")
    armed_fraction = None
    if armed is not None and armed.t.size:
        ia = np.clip(np.searchsorted(armed.t, t, side="right") - 1, 0, armed.t.size - 1)
        is_armed = armed.v[ia] > 0.5
        armed_fraction = float(is_armed.mean())
        if armed_fraction < 1.0:
            warnings.append(f"vehicle disarmed for {100 * (1 - armed_fraction):.0f} % of the "
                            f"{t1 - t0:.0f} s (left out)")
        valid &= is_armed
    if y.rate < 2.0:
        warnings.append(f"response {y.source} is sampled at only {y.rate:.1f} Hz")
    segs = find_segments(t, uu, valid, **(segment_kw or {}))
    return Channel(name, t, uu, yy, dt, y_unit, Source(u.source, y.source), valid, segs,
                   warnings, armed_fraction=armed_fraction)


#: A stick sample stamped this close [s] to a grid point counts as at it (clock mapping
#: jitter is ~1 us; real vehicle clocks tick in 1 ms, so no real sample is moved).
HOLD_TOLERANCE = 1e-4


def held_mean(ts: np.ndarray, v: np.ndarray, grid: np.ndarray, dt: float) -> np.ndarray:
    """Mean over [grid, grid + dt) of the zero-order-held samples (ts [s], v): the input a
    plant stepped at the grid rate sees on average. With the stick sampled at the grid rate it
    is the sample at each grid point; sampled faster, it is not half a grid step late (taking
    the sample at each grid point would be, and biases fitted delays low by that much)."""
    if grid.size:
        on_grid = grid[0] + np.round((ts - grid[0]) / dt) * dt
        ts = np.where(np.abs(ts - on_grid) < HOLD_TOLERANCE, on_grid, ts)
    if ts.size < 2:
        return np.full(grid.size, float(v[0]) if v.size else 0.0)
    area = np.concatenate([[0.0], np.cumsum(v[:-1] * np.diff(ts))])  # integral up to ts[i]

    def integral(x: np.ndarray) -> np.ndarray:
        i = np.clip(np.searchsorted(ts, x, side="right") - 1, 0, ts.size - 1)
        return area[i] + v[i] * (x - ts[i])

    # a mean of the samples lies within their range: clip the integral's rounding (a full
    # stick stays exactly +-1)
    return np.clip((integral(grid + dt) - integral(grid)) / dt, v.min(), v.max())


def _covered(ts: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """True where grid points fall inside a sampling gap no longer than max(1 s, 4 median dt)."""
    if ts.size < 2:
        return np.zeros(grid.size, bool)
    max_gap = max(1.0, 4.0 * float(np.median(np.diff(ts))))
    i = np.searchsorted(ts, grid, side="right")
    prev = ts[np.clip(i - 1, 0, ts.size - 1)]
    nxt = ts[np.clip(i, 0, ts.size - 1)]
    inside = (i > 0) & ((i < ts.size) | (grid <= ts[-1] + 1e-9))
    gap = np.where(i < ts.size, nxt - prev, 0.0)
    return inside & (gap <= max_gap)


