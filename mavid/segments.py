"""Find the stretches of a flight where the pilot's stick moves enough to identify a channel.

A sample is "active" when the rolling standard deviation of the stick u over `window` seconds
exceeds `threshold` (u is normalised to -1..1, so 0.05 = 5 % of full deflection). Active runs
are padded (`pad_before` s before, `pad_after` s after so the response can settle), merged when
closer than `merge_gap` s, cut wherever the data are invalid (gaps, missing stick) and kept when
at least `min_length` s long.
"""

from __future__ import annotations

import numpy as np

DEFAULT_WINDOW = 2.0  # s
DEFAULT_THRESHOLD = 0.05  # normalised stick units (std)
DEFAULT_PAD_BEFORE = 1.0  # s
DEFAULT_PAD_AFTER = 3.0  # s
DEFAULT_MERGE_GAP = 2.0  # s
DEFAULT_MIN_LENGTH = 4.0  # s


def rolling_std(u: np.ndarray, n: int, valid: np.ndarray | None = None) -> np.ndarray:
    """Centred rolling standard deviation over n samples (invalid samples excluded)."""
    u = np.asarray(u, dtype=float)
    w = np.ones(u.size) if valid is None else valid.astype(float)
    x = np.where(w > 0, u, 0.0)
    x = x - (np.sum(x) / max(np.sum(w), 1.0))  # centre first: keeps the sums well conditioned
    x = np.where(w > 0, x, 0.0)
    n = max(int(n), 2)
    c0 = np.concatenate([[0.0], np.cumsum(w)])
    c1 = np.concatenate([[0.0], np.cumsum(x)])
    c2 = np.concatenate([[0.0], np.cumsum(x * x)])
    i = np.arange(u.size)
    lo = np.clip(i - n // 2, 0, u.size)
    hi = np.clip(i - n // 2 + n, 0, u.size)
    cnt = c0[hi] - c0[lo]
    s1 = c1[hi] - c1[lo]
    s2 = c2[hi] - c2[lo]
    with np.errstate(invalid="ignore", divide="ignore"):
        var = (s2 - s1 * s1 / cnt) / cnt
    var = np.where(cnt >= 2, np.maximum(var, 0.0), 0.0)
    return np.sqrt(var)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) index pairs of the True runs of mask."""
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist(),
                    strict=True))


def find_segments(
    t: np.ndarray,
    u: np.ndarray,
    valid: np.ndarray | None = None,
    *,
    window: float = DEFAULT_WINDOW,
    threshold: float = DEFAULT_THRESHOLD,
    pad_before: float = DEFAULT_PAD_BEFORE,
    pad_after: float = DEFAULT_PAD_AFTER,
    merge_gap: float = DEFAULT_MERGE_GAP,
    min_length: float = DEFAULT_MIN_LENGTH,
) -> list[tuple[float, float]]:
    """(t0, t1) windows [s, same clock as t] with stick excitation; t must be uniform."""
    t = np.asarray(t, dtype=float)
    if t.size < 3:
        return []
    valid = np.ones(t.size, bool) if valid is None else np.asarray(valid, bool)
    dt = float(t[1] - t[0])
    active = (rolling_std(u, round(window / dt), valid) > threshold) & valid
    spans: list[list[float]] = []
    for a, b in _runs(active):
        t0, t1 = t[a] - pad_before, t[b - 1] + pad_after
        if spans and t0 - spans[-1][1] < merge_gap:
            spans[-1][1] = max(spans[-1][1], t1)
        else:
            spans.append([t0, t1])
    out: list[tuple[float, float]] = []
    for a, b in _runs(valid):
        va, vb = t[a], t[b - 1]
        for t0, t1 in spans:
            lo, hi = max(t0, va), min(t1, vb)
            if hi - lo >= min_length - 1e-9:
                out.append((float(lo), float(hi)))
    out.sort()
    return out


def excitation(t: np.ndarray, u: np.ndarray, seg: tuple[float, float]) -> float:
    """Standard deviation of u inside seg (normalised stick units): a ranking score."""
    m = (t >= seg[0]) & (t <= seg[1])
    return float(np.std(u[m])) if np.count_nonzero(m) > 1 else 0.0
