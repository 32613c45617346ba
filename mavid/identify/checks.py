"""Validation of (t, u, y) arrays before any estimator sees them."""

from __future__ import annotations

import numpy as np

from mavid.errors import DataError, IdentificationError

MIN_SAMPLES = 20
# Relative jitter of the sample step accepted as "uniform" (logs resampled by mavid are exact).
UNIFORM_TOL = 1e-3


def as_signals(t, u, y, name: str = "data") -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Checked float arrays and the sample step dt [s].

    Raises DataError for mismatched lengths, too few samples, NaN/inf, non-monotonic or
    non-uniform time; `name` (e.g. a file name) is put in the message.
    """
    try:
        t = np.asarray(t, dtype=float).ravel()
        u = np.asarray(u, dtype=float).ravel()
        y = np.asarray(y, dtype=float).ravel()
    except (TypeError, ValueError) as exc:
        raise DataError(f"{name}: t, u, y must be numeric arrays ({exc})") from None
    if not (t.size == u.size == y.size):
        raise DataError(f"{name}: t, u, y have different lengths ({t.size}, {u.size}, {y.size})")
    if t.size < MIN_SAMPLES:
        raise DataError(f"{name}: too few samples ({t.size}; at least {MIN_SAMPLES} needed)")
    for label, arr in (("time", t), ("input u", u), ("output y", y)):
        if np.isfinite(arr).all():
            continue
        bad = ~np.isfinite(arr)
        i = int(np.argmax(bad))
        raise DataError(f"{name}: {label} has {int(bad.sum())} NaN/inf values "
                        f"(first at sample {i})")
    d = np.diff(t)
    if not d.min() > 0:
        i = int(np.argmax(d <= 0))
        raise DataError(f"{name}: time is not strictly increasing at sample {i + 1} "
                        f"(t={t[i]:.6g} then {t[i + 1]:.6g} s)")
    dt = float(np.median(d))
    dev = np.max(np.abs(d - dt)) / dt
    if dev > UNIFORM_TOL:
        i = int(np.argmax(np.abs(d - dt)))
        raise DataError(f"{name}: time is not uniformly sampled (step {d[i]:.6g} s at sample {i} "
                        f"vs median {dt:.6g} s); resample first (mavid.channels does)")
    return t, u, y, dt


def interval_indices(t: np.ndarray, t0: float | None, t1: float | None, name: str) -> slice:
    """Index slice of samples with t0 <= t <= t1."""
    lo = 0 if t0 is None else int(np.searchsorted(t, t0 - 1e-12, side="left"))
    hi = t.size if t1 is None else int(np.searchsorted(t, t1 + 1e-12, side="right"))
    if t0 is not None and t1 is not None and t1 <= t0:
        raise DataError(f"{name}: analysis interval is empty (t1={t1} <= t0={t0})")
    if hi - lo < MIN_SAMPLES:
        raise DataError(f"{name}: only {hi - lo} samples in the analysis interval "
                        f"[{t0}, {t1}] s (at least {MIN_SAMPLES} needed)")
    return slice(lo, hi)


def require_excitation(u: np.ndarray, name: str, rel: float = 1e-6) -> None:
    """The input must move: a constant stick carries no information about the dynamics."""
    span = float(np.ptp(u))
    scale = max(1.0, float(np.max(np.abs(u))))
    if span <= rel * scale:
        raise IdentificationError(f"{name}: no excitation - the stick input u is constant "
                                  f"(range {span:.3g}) over the analysis interval")
