"""The exponential frequency sweep ArduPilot's SYSID mode injects (described, not copied, from
AP_Math/chirp.cpp and the SIDS log fields): the start frequency held for t_const, then an
exponential sweep over t_record, faded in over t_fade_in and out over t_fade_out."""

from __future__ import annotations

import numpy as np


def chirp(t: np.ndarray, magnitude: float, f_start: float, f_stop: float, t_record: float,
          t_fade_in: float = 0.0, t_fade_out: float = 0.0,
          t_const: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """(waveform, instantaneous frequency [Hz]) at times t [s] from the chirp's start.

    magnitude: amplitude in the input's units; f_start/f_stop [Hz]; t_record [s]: sweep
    length after t_const [s] at f_start; outside [0, t_const + t_record] the waveform is 0."""
    if not (f_start > 0 and f_stop > f_start and t_record > 0):
        raise ValueError("chirp needs 0 < f_start < f_stop [Hz] and t_record > 0 s")
    t = np.asarray(t, dtype=float)
    w0 = 2 * np.pi * f_start
    b = np.log(f_stop / f_start)
    ts = np.clip(t - t_const, 0.0, t_record)
    # phase: w0 t during the constant part, then w0 T/B (e^(B s/T) - 1) for the sweep
    phase = w0 * np.clip(t, 0.0, t_const) + w0 * t_record / b * np.expm1(b * ts / t_record)
    freq = np.where(t < t_const, f_start, f_start * np.exp(b * ts / t_record))
    env = np.ones_like(t)
    end = t_const + t_record
    if t_fade_in > 0:
        env = np.minimum(env, np.clip(t / t_fade_in, 0.0, 1.0))
    if t_fade_out > 0:
        env = np.minimum(env, np.clip((end - t) / t_fade_out, 0.0, 1.0))
    on = (t >= 0) & (t <= end)
    return np.where(on, magnitude * env * np.sin(phase), 0.0), np.where(on, freq, 0.0)
