"""Clock mapping: where each sample sits on the log's time axis."""

from __future__ import annotations

import math

import numpy as np

from mavid.logs.flightlog import FlightLog


def boot_to_arrival(arrival: np.ndarray, boot: np.ndarray) -> np.ndarray | None:
    """Vehicle boot times [s] -> the log's arrival-time axis [s], per boot (reboot = the boot
    clock going back > 1 s). Offset = minimum arrival latency, fitted linearly through per-minute
    minima to follow clock drift. None when the boot clock does not advance (unusable)."""
    if boot.size < 2 or not np.all(np.isfinite(boot)):
        return None
    seg = np.concatenate([[0], np.cumsum(np.diff(boot) < -1.0)])
    out = np.empty_like(boot)
    for s in range(int(seg[-1]) + 1):
        m = seg == s
        b, d = boot[m], arrival[m] - boot[m]
        if b.size > 1 and np.ptp(b) <= 0:
            return None
        w = np.floor((b - b.min()) / 60.0).astype(np.int64)
        if w.max() >= 2:
            uw, inv = np.unique(w, return_inverse=True)
            dmin = np.full(uw.size, np.inf)
            np.minimum.at(dmin, inv, d)
            bc = np.bincount(inv, weights=b) / np.bincount(inv)
            slope, icpt = np.polyfit(bc, dmin, 1)
            off = icpt + slope * b
        else:
            off = np.full(b.size, d.min())
        out[m] = b + off
    return out



def log_span(log: FlightLog) -> tuple[float, float]:
    """(first, last) data time of the log [s, log clock], from the tables whose clock advances:
    zero or constant timestamps (some ULog topics) are ignored."""
    lo, hi = math.inf, -math.inf
    start = getattr(log, "data_start", None)
    for tab in log.messages.values():
        t = tab.t_log[np.isfinite(tab.t_log)]
        if log.format != "text":
            t = t[t > 0]
        if start is not None:  # stamped before logging began (ULog): initial state only
            t = t[t >= start]
        if t.size > 1 and np.ptp(t) > 0:
            lo, hi = min(lo, float(t.min())), max(hi, float(t.max()))
    if lo > hi:  # nothing advances: fall back to whatever is there
        for tab in log.messages.values():
            t = tab.t_log[np.isfinite(tab.t_log)]
            if t.size:
                lo, hi = min(lo, float(t.min())), max(hi, float(t.max()))
    return (lo, hi) if lo <= hi else (0.0, 0.0)


def _log_start(log: FlightLog) -> float:
    return log_span(log)[0]


