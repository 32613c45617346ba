"""Lockstep SITL flights for the drop-detection benchmark and tests (no module of mavid's core
uses this): scripted sticks of one input type per flight, an optional coloured disturbance at
the plant input (gusts), and a silent payload drop, a payload pick-up or neither.

    spec = FlightSpec(inputs="chirps", gusts=True, event="drop", t_event=71.3, seed=4)
    truth = fly(spec, "f.tlog")          # writes f.tlog (+ .truth.json); truth["event"] ...

Input types (each stick axis roll, pitch, throttle gets its own independent programme: a
sequence of manoeuvres separated by rests with the stick centred):
  steps   bursts of 2-6 random steps (+-0.1..0.35) held 0.5-2 s;
  chirps  ArduPilot SYSID-style exponential sweeps 0.1 -> 2.5 Hz over 15-30 s, amplitude
          0.15-0.3, with 2 s fade in and out (one long manoeuvre: drops often fall inside);
  mixed   a random choice per manoeuvre among step bursts, doublets, chirps and a random
          pilot (band-limited noise 0.3-2 Hz, 4-10 s).
Air (`gusts`): "calm" (or False); "ou" (or True): per axis a first-order (Ornstein-Uhlenbeck)
disturbance with 1 s correlation time and std 0.05 stick added to the stick the plant sees
(the log records the pilot's stick only); "dryden": the SITL's own wind (sitl.wind), moderate
Dryden turbulence with a 6 m/s mean wind from the west, at every channel's plant input
("dryden-light", "dryden-severe": the same wind with light or severe turbulence).
A drop releases the payload silently at t_event; a pick-up starts with no payload and loads
the scenario's payload at t_event (T rises, the wrong way for a drop).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

INPUTS = ("steps", "chirps", "mixed")
AIRS = ("calm", "ou", "dryden", "dryden-light", "dryden-severe")
#: Dryden turbulence level (sitl.wind) of each Dryden air case.
TURBULENCE = {"dryden": "moderate", "dryden-light": "light", "dryden-severe": "severe"}
AXES = ("roll", "pitch", "throttle")
RATE = 50.0  # Hz of the scripted stick rows
#: The messages whose rate FlightSpec.rate sets (the channels' stick and responses).
LOGGED = ("ATTITUDE", "RC_CHANNELS", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED")
GUST_STD = 0.05  # stick units
GUST_TAU = 1.0  # s


@dataclass(frozen=True)
class FlightSpec:
    """One benchmark flight: inputs (INPUTS), gusts (AIRS; False/True mean calm/ou), event
    'drop', 'pickup' or 'none' at t_event [s], duration [s], seed (programme, disturbance and
    sensor noise), rate [Hz] of the logged attitude, stick and position messages (0: the
    scenario's 50 Hz attitude and stick, 25 Hz position)."""

    inputs: str = "steps"
    gusts: bool | str = False

    @property
    def air(self) -> str:
        """The air as a name of AIRS."""
        if isinstance(self.gusts, bool):
            return "ou" if self.gusts else "calm"
        if self.gusts not in AIRS:
            raise ValueError(f"unknown air {self.gusts!r} ({', '.join(AIRS)})")
        return self.gusts
    event: str = "drop"
    t_event: float = 60.0
    duration: float = 120.0
    seed: int = 0
    rate: float = 0.0


def _steps(rng: np.random.Generator, t: float) -> list[tuple[float, float]]:
    out = []
    for _ in range(int(rng.integers(2, 7))):
        out.append((t, float(rng.uniform(0.1, 0.35) * rng.choice((-1, 1)))))
        t += float(rng.uniform(0.5, 2.0))
    out.append((t, 0.0))
    return out


def _doublet(rng: np.random.Generator, t: float) -> list[tuple[float, float]]:
    a, h = float(rng.uniform(0.15, 0.35) * rng.choice((-1, 1))), float(rng.uniform(0.4, 1.5))
    return [(t, a), (t + h, -a), (t + 2 * h, 0.0)]


def _chirp(rng: np.random.Generator, t: float) -> list[tuple[float, float]]:
    """Exponential sweep f0 -> f1 over the record time, amplitude faded in and out."""
    rec, fade = float(rng.uniform(15.0, 30.0)), 2.0
    f0, f1, amp = 0.1, 2.5, float(rng.uniform(0.15, 0.3))
    k = math.log(f1 / f0) / rec
    ts = np.arange(0.0, rec, 1.0 / RATE)
    phase = 2 * math.pi * f0 * (np.exp(k * ts) - 1.0) / k
    env = np.minimum(1.0, np.minimum(ts / fade, (rec - ts) / fade))
    v = amp * env * np.sin(phase)
    return [(t + a, float(b)) for a, b in zip(ts, v, strict=True)] + [(t + rec, 0.0)]


def _random(rng: np.random.Generator, t: float) -> list[tuple[float, float]]:
    """Band-limited noise (a pilot wobbling the stick), 0.15 std."""
    from scipy.signal import butter, sosfiltfilt

    dur = float(rng.uniform(4.0, 10.0))
    n = int(dur * RATE)
    sos = butter(2, [0.3, 2.0], btype="band", fs=RATE, output="sos")
    v = sosfiltfilt(sos, rng.standard_normal(n + 200))[100:-100]
    v *= 0.15 / max(float(np.std(v)), 1e-9)
    v = np.clip(v, -0.6, 0.6)
    return [(t + i / RATE, float(x)) for i, x in enumerate(v)] + [(t + dur, 0.0)]


MANOEUVRES = {"steps": (_steps,), "chirps": (_chirp,),
              "mixed": (_steps, _doublet, _chirp, _random)}


def programme(inputs: str, duration: float, rng: np.random.Generator
              ) -> tuple[list[tuple[float, str, float]], list[tuple[str, float, float]]]:
    """(stick rows (t, axis, value), manoeuvres (axis, start, end)) for one flight."""
    if inputs not in MANOEUVRES:
        raise ValueError(f"unknown input type {inputs!r} ({', '.join(INPUTS)})")
    rows, spans = [], []
    for axis in AXES:
        t = float(rng.uniform(0.5, 4.0))
        while t < duration - 3.0:
            kind = MANOEUVRES[inputs][int(rng.integers(len(MANOEUVRES[inputs])))]
            pts = [(a, v) for a, v in kind(rng, t) if a < duration]
            rows.extend((a, axis, v) for a, v in pts)
            spans.append((axis, t, pts[-1][0]))
            t = pts[-1][0] + float(rng.uniform(1.0, 5.0))
    rows.sort(key=lambda r: r[0])
    return rows, spans


class _Plant:
    """Wraps Dynamics.step: adds the gust disturbance to the sticks, applies the event."""

    def __init__(self, ap, spec: FlightSpec, rng: np.random.Generator, payload: float):
        self.dyn, self.step0 = ap.dyn, ap.dyn.step
        self.spec, self.payload = spec, payload
        self.a = math.exp(-ap.dyn.dt / GUST_TAU)
        self.g = GUST_STD * math.sqrt(1 - self.a**2)
        self.rng = rng
        self.ou = spec.air == "ou"
        self.d = rng.normal(0.0, GUST_STD, 4) if self.ou else np.zeros(4)
        self.done = False

    def __call__(self, sticks: list[float]) -> None:
        dyn, spec = self.dyn, self.spec
        if not self.done and dyn.t >= spec.t_event - 0.5 * dyn.dt:
            self.done = True
            if spec.event == "drop":
                dyn.release()
            elif spec.event == "pickup":
                dyn.reconfigure(None, payload_mass=self.payload)
        if self.ou:
            self.d = self.a * self.d + self.g * self.rng.standard_normal(4)
            sticks = [s + float(d) for s, d in zip(sticks, self.d, strict=True)]
        self.step0(sticks)


def fly(spec: FlightSpec, path: str | Path) -> dict:
    """Record the flight to `path` (.tlog and truth JSON); returns the truth with 'event'
    {kind, time, mid_manoeuvre} and 'manoeuvres' [(axis, start, end)] added."""
    import sitl
    from sitl.programme import ScriptedProgramme
    from sitl.wind import WindSpec

    rng = np.random.default_rng([spec.seed, INPUTS.index(spec.inputs), AIRS.index(spec.air)])
    rows, spans = programme(spec.inputs, spec.duration, rng)
    base = sitl.resolve("no-drop")
    payload = base.payload_mass

    def setup(ap) -> None:
        ap.pilot = ScriptedProgramme(rows, f"bench {spec.inputs}")
        ap.dyn.step = _Plant(ap, spec, np.random.default_rng(rng.integers(2**63)), payload)

    over: dict = {"payload_mass": 0.0} if spec.event == "pickup" else {}
    if spec.rate:
        over["streams"] = {**base.streams, **dict.fromkeys(LOGGED, float(spec.rate))}
    if spec.air in TURBULENCE:
        over["wind"] = WindSpec(speed=6.0, direction=270.0, turbulence=TURBULENCE[spec.air])
    flight = sitl.simulate(base, seed=spec.seed, path=path, duration=spec.duration,
                           keep_arrays=False, pilot="none", setup=setup,
                           drop_event_in_log=False, **over)
    truth = flight.truth
    t_ev = spec.t_event if spec.event != "none" else None
    mid = t_ev is not None and any(a <= t_ev <= b for _, a, b in spans)
    truth["event"] = {"kind": spec.event, "time": t_ev, "mid_manoeuvre": bool(mid)}
    truth["manoeuvres"] = spans
    return truth
