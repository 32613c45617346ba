"""Open-loop excitation the built-in pilot adds to the stick: ArduPilot SYSID-mode chirps,
doublets and band-limited random input (stick units, -1..1; times in s).

The chirp is the waveform of ArduPilot's SYSID mode (AP_Math/chirp, mode_systemid): an
exponential sweep from SID_F_START_HZ to SID_F_STOP_HZ over SID_T_REC seconds, with a raised-
cosine fade in over SID_T_FADE_IN and out over SID_T_FADE_OUT, after a dwell of two cycles at
the start frequency (time_const_freq = 2 / SID_F_START_HZ, here at most half the record), scaled
by SID_MAGNITUDE. In SYSID mode the waveform is added to the pilot's input (SID_AXIS 1-3, the
input angles); here it is added to the stick, so the recorded RC input carries it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import signal

from sitl.scenario import SysidSpec


@dataclass(frozen=True)
class Chirp:
    """SYSID chirp starting at t0 [s]: record t_rec, fades, dwell t_const, f in Hz."""

    t0: float
    t_rec: float
    f_start: float
    f_stop: float
    t_fade_in: float
    t_fade_out: float
    t_const: float
    magnitude: float

    def __call__(self, t: float) -> float:
        tau = t - self.t0
        rec = self.t_rec
        if tau <= 0.0 or tau > rec:
            return 0.0
        fi, fo = self.t_fade_in, self.t_fade_out
        if fi > 0 and tau <= fi:
            window = 0.5 - 0.5 * math.cos(math.pi * tau / fi)
        elif fo > 0 and tau > rec - fo:
            window = 0.5 - 0.5 * math.cos(math.pi * (tau - (rec - fo)) / fo + math.pi)
        else:
            window = 1.0
        w0, w1 = 2 * math.pi * self.f_start, 2 * math.pi * self.f_stop
        tc = self.t_const
        if tau <= tc:
            phase = w0 * (tau - tc)
        elif math.isclose(w0, w1):
            phase = w0 * tau
        else:
            B = math.log(w1 / w0)
            phase = w0 * (rec - tc) / B * (math.exp(B * (tau - tc) / (rec - tc)) - 1.0)
        return window * self.magnitude * math.sin(phase)

    def describe(self) -> dict:
        return {"kind": "chirp", "t0": self.t0, "t_rec": self.t_rec, "f_start_hz": self.f_start,
                "f_stop_hz": self.f_stop, "t_fade_in": self.t_fade_in,
                "t_fade_out": self.t_fade_out, "t_const": self.t_const,
                "magnitude": self.magnitude}


def make_chirp(spec: SysidSpec, t0: float, available: float) -> Chirp:
    """The SYSID chirp of `spec` fitted into `available` seconds from t0."""
    rec = min(spec.t_rec, available) if spec.t_rec > 0 else available
    rec = max(rec, 1e-3)
    return Chirp(t0, rec, spec.f_start_hz, spec.f_stop_hz, min(spec.t_fade_in, rec / 4),
                 min(spec.t_fade_out, rec / 4), min(2.0 / spec.f_start_hz, rec / 2),
                 spec.magnitude)


@dataclass(frozen=True)
class Doublets:
    """Stick doublets: each (t, half-width h, amplitude a): +a over [t, t+h), -a to t+2h."""

    pulses: tuple[tuple[float, float, float], ...]

    def __call__(self, t: float) -> float:
        for t0, h, a in self.pulses:
            if t0 <= t < t0 + h:
                return a
            if t0 + h <= t < t0 + 2 * h:
                return -a
        return 0.0

    def describe(self) -> dict:
        return {"kind": "doublet", "pulses": [list(p) for p in self.pulses]}


def make_doublets(spec: SysidSpec, t0: float, t1: float, hold: tuple[float, float],
                  rng: np.random.Generator) -> Doublets:
    """Doublets from t0 to t1 [s], half-widths half the channel's hold range, each followed by
    a rest twice as long (the response settles), random sign, 60-100 % of sid_magnitude."""
    pulses = []
    t = t0
    while True:
        h = float(rng.uniform(hold[0], hold[1])) / 2
        if t + 4 * h > t1:
            break
        a = float(rng.uniform(0.6, 1.0) * rng.choice((-1.0, 1.0)) * spec.magnitude)
        pulses.append((t, h, a))
        t += 4 * h
    return Doublets(tuple(pulses))


@dataclass(frozen=True)
class RandomInput:
    """Band-limited Gaussian stick (2nd-order Butterworth at f_c Hz), sampled every dt from t0,
    rms magnitude/2, faded in and out over 1 s."""

    t0: float
    dt: float
    values: tuple[float, ...]
    f_c: float
    rms: float

    def __call__(self, t: float) -> float:
        i = int(math.floor((t - self.t0) / self.dt + 1e-9))
        return self.values[i] if 0 <= i < len(self.values) else 0.0

    def describe(self) -> dict:
        return {"kind": "random", "t0": self.t0, "t1": self.t0 + self.dt * len(self.values),
                "cutoff_hz": self.f_c, "rms": self.rms}


def make_random(spec: SysidSpec, t0: float, t1: float, dt: float,
                rng: np.random.Generator) -> RandomInput:
    n = max(1, int((t1 - t0) / dt))
    f_c = min(0.5 * spec.f_stop_hz, 0.4 / dt)
    b, a = signal.butter(2, f_c, fs=1.0 / dt)
    x = signal.lfilter(b, a, rng.standard_normal(n + 200))[200:]
    rms = spec.magnitude / 2
    x *= rms / max(float(np.std(x)), 1e-12)
    ramp = np.minimum(1.0, np.minimum(np.arange(n), np.arange(n)[::-1]) * dt / 1.0)
    x = np.clip(x * ramp, -1.0, 1.0)
    return RandomInput(t0, dt, tuple(float(v) for v in x), f_c, rms)
