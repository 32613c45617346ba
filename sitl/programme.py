"""What the built-in pilot does with the sticks: reference-step manoeuvres or a scripted programme.

StepProgramme: the flight is split into two phases (before and after the payload drop, or the
two halves when there is none); each phase is shared equally among the piloted channels in the
order roll -> pitch -> altitude -> forward (-> lateral -> yaw_rate when enabled). Within a
channel's segment the reference steps to random amplitudes (30-100 % of the channel's
`amplitude`, random sign) held for random times in the channel's `hold` range, then returns to
zero to settle. The operator of the channel's stick axis (`sitl.pilot.Operator`, adapted to the
channel: gains scaled down until the loop has 2.5x gain and 45 deg phase margin) tracks that
reference through the channel's response; outside a channel's segment each axis holds its
primary channel (roll, pitch, altitude, yaw_rate) at zero. An axis none of whose channels is
piloted (yaw, by default) stays centred. Past the planned duration (open-ended real-time runs)
the programme starts again.

ScriptedProgramme: a CSV (`t,channel,value`) or JSON (list of {"t", "channel", "value"}) file
of stick positions -1..1 per axis (roll, pitch, throttle, yaw), each held until the next row of
that axis.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from mavid.errors import DataError
from mavid.model import SecondOrder
from sitl.manoeuvres import make_chirp, make_doublets, make_random
from sitl.pilot import Operator, OperatorParams, random_operator
from sitl.scenario import AXES, CHANNELS, Scenario

#: The channel each stick axis holds steady when no manoeuvre is flown on it.
PRIMARY = {"roll": "roll", "pitch": "pitch", "throttle": "altitude", "yaw": "yaw_rate"}


@dataclass(frozen=True)
class Segment:
    """A manoeuvre on one channel: reference `steps` [(t [s], value [output units])]; kind
    "steps", or "chirp"/"doublet"/"random" with `excite(t)` the stick added to the operator's
    (whose reference then stays at zero)."""

    channel: str
    t0: float
    t1: float
    steps: tuple[tuple[float, float], ...]
    kind: str = "steps"
    excite: Callable[[float], float] | None = None
    offset: float = 0.0  # [s] excite's time origin (a repeated programme's cycle start)


def plan_steps(sc: Scenario, rng: np.random.Generator, drop_time: float | None = None,
               duration: float | None = None) -> list[Segment]:
    """The reference-step segments of a flight (times in s from take-off)."""
    duration = sc.duration if duration is None else duration
    split = sc.pilot.split if sc.pilot.split is not None else (
        drop_time if drop_time is not None else sc.drop_time)
    if split is None or not (0 < split < duration):
        split = duration / 2
    active = [c for c in CHANNELS if sc.channels[c].pilot]
    kinds = sc.pilot.manoeuvres
    segs: list[Segment] = []
    for phase, (p0, p1) in enumerate(((0.0, split), (split, duration))):
        if not active or p1 - p0 < 1.0:
            continue
        width = (p1 - p0) / len(active)
        for i, name in enumerate(active):
            s0, s1 = p0 + i * width, p0 + (i + 1) * width
            spec = sc.channels[name]
            lo, hi = spec.hold
            t = s0 + min(1.0, 0.1 * width)  # settle after the previous manoeuvre / the drop
            settle = min(hi, 0.3 * width)
            kind = kinds[(i + phase) % len(kinds)]  # each channel gets each kind in turn
            if kind != "steps":
                segs.append(_excitation(sc, name, kind, s0, s1, t, s1 - settle, rng))
                continue
            steps: list[tuple[float, float]] = []
            prev = 0.0
            while t + lo <= s1 - settle:
                for _ in range(20):  # a step big enough to see: differ by >= 30 % amplitude
                    val = float(rng.uniform(0.3, 1.0) * rng.choice((-1.0, 1.0)) * spec.amplitude)
                    if abs(val - prev) >= 0.3 * spec.amplitude:
                        break
                steps.append((t, val))
                prev = val
                t += float(rng.uniform(lo, hi))
            steps.append((min(t, s1 - settle), 0.0))
            segs.append(Segment(name, s0, s1, tuple(steps)))
    return segs


def _excitation(sc: Scenario, name: str, kind: str, s0: float, s1: float, t0: float,
                t1: float, rng: np.random.Generator) -> Segment:
    """A segment whose stick excitation is open loop (the operator holds zero under it)."""
    sysid = sc.pilot.sysid
    if kind == "chirp":
        excite = make_chirp(sysid, t0, max(t1 - t0, 1.0))
    elif kind == "doublet":
        excite = make_doublets(sysid, t0, t1, sc.channels[name].hold, rng)
    else:
        excite = make_random(sysid, t0, t1, 1.0 / sc.pilot.rate,
                             np.random.default_rng(rng.integers(2**63)))
    return Segment(name, s0, s1, ((t0, 0.0), (t1, 0.0)), kind, excite)


def loop_margins(op: OperatorParams, model: SecondOrder) -> tuple[float, float]:
    """(gain margin [-], phase margin [deg]) of operator + normalised plant W(s)/k."""
    w = np.logspace(-2, 2.7, 3000)
    s = 1j * w
    plant = np.exp(-s * model.delay) / (model.T**2 * s**2 + 2 * model.T * model.zeta * s + 1)
    op_tf = ((op.gain * (1 + op.lead * s) + op.integral / s) * np.exp(-s * op.reaction_delay)
             / (1 + op.neuromuscular_lag * s))
    loop = op_tf * plant
    mag = np.abs(loop)
    ph = np.unwrap(np.angle(loop))
    below = np.nonzero(ph < -np.pi)[0]
    gm = 1.0 / mag[below[0]] if below.size else math.inf
    cross = np.nonzero(mag < 1.0)[0]
    pm = math.degrees(ph[cross[0]] + np.pi) if cross.size else 180.0
    return gm, pm


def adapt_operator(op: OperatorParams, model: SecondOrder, gain_margin: float = 2.5,
                   phase_margin: float = 45.0) -> OperatorParams:
    """The operator's adaptation to a plant (crossover model): gain and integral scaled down
    until the loop has the given margins; never scaled up (a slow plant keeps the gains)."""
    for scale in np.geomspace(1.0, 0.05, 60):
        cand = replace(op, gain=op.gain * scale, integral=op.integral * scale)
        gm, pm = loop_margins(cand, model)
        if gm >= gain_margin and pm >= phase_margin:
            return cand
    return cand


class StepPilot:
    """The built-in pilot: one operator per stick axis tracking the planned references.

    Call `update(t, outputs)` at the pilot rate with the channel outputs (bias excluded);
    returns the stick per axis (-1..1). The operator perceives output/(k sign) of the channel
    it flies, i.e. the error in stick units with the pre-drop gain as the pilot's feel.
    """

    def __init__(self, sc: Scenario, rng: np.random.Generator, dt: float,
                 drop_time: float | None = None, duration: float | None = None):
        self.sc = sc
        self.dt = dt
        base = random_operator(rng) if sc.pilot.random else OperatorParams()
        if sc.pilot.operator:
            base = replace(base, **sc.pilot.operator)
        self.operator_params = base
        # One operator per channel, adapted to it; each axis steps the one it is flying.
        self.ops: dict[str, Operator] = {}
        self.adapted: dict[str, OperatorParams] = {}
        for name in CHANNELS:
            pre, _ = sc.models(name)
            self.adapted[name] = adapt_operator(base, pre)
            self.ops[name] = Operator(self.adapted[name], dt,
                                      np.random.default_rng(rng.integers(2**63)))
        self.scale = {}
        for name in CHANNELS:
            pre, _ = sc.models(name)
            g = pre.k * sc.channels[name].sign
            self.scale[name] = g if abs(g) > 1e-9 else 1.0
        # An axis none of whose channels is piloted stays centred (yaw by default: heading 0,
        # so forward velocity = north velocity exactly).
        self.flown = {a: any(sc.channels[c].pilot and sc.channels[c].axis == a for c in CHANNELS)
                      for a in AXES}
        self._rng = rng
        self.duration = sc.duration if duration is None else duration
        self.segments: list[Segment] = []
        self._timeline: dict[str, list[tuple[float, str, float]]] = {a: [] for a in AXES}
        self._plan(0.0, drop_time)
        self.focus = {a: PRIMARY[a] for a in AXES}
        self.ref = dict.fromkeys(AXES, 0.0)
        self.sticks = dict.fromkeys(AXES, 0.0)

    def _plan(self, t0: float, drop_time: float | None) -> None:
        """Plan one flight's manoeuvres starting at t0 [s] (appended to the timeline)."""
        segs = plan_steps(self.sc, self._rng, drop_time, self.duration)
        segs = [replace(g, t0=g.t0 + t0, t1=g.t1 + t0, steps=tuple((t + t0, v) for t, v in g.steps),
                        offset=t0) for g in segs]
        self.segments.extend(segs)
        self._excitations = [g for g in self.segments if g.excite is not None]
        self._excite: dict[str, Segment | None] = {}
        for axis in AXES:
            ev: list[tuple[float, str, float]] = [(t0, PRIMARY[axis], 0.0)]
            for seg in segs:
                if self.sc.channels[seg.channel].axis != axis:
                    continue
                ev.extend((t, seg.channel, v) for t, v in seg.steps)
                ev.append((seg.t1, PRIMARY[axis], 0.0))
            ev.sort(key=lambda e: e[0])
            self._timeline[axis] = ev  # the previous cycle is over
        self._ptr = dict.fromkeys(AXES, 0)
        self._cycle_end = t0 + self.duration

    def update(self, t: float, outputs: dict[str, float]) -> dict[str, float]:
        if t >= self._cycle_end:  # open-ended real-time flight: fly the programme again
            self._plan(self._cycle_end, -1.0)
        for axis in AXES:
            if not self.flown[axis]:
                continue
            ev = self._timeline[axis]
            i = self._ptr[axis]
            while i + 1 < len(ev) and ev[i + 1][0] <= t + 1e-9:
                i += 1
            self._ptr[axis] = i
            _, ch, r = ev[i]
            if self._excitations:
                self._excite[axis] = next((g for g in self._excitations if g.t0 <= t < g.t1
                                           and self.sc.channels[g.channel].axis == axis), None)
            if ch != self.focus[axis]:
                self.ops[ch].reset(self.sticks[axis])
                self.focus[axis] = ch
            self.ref[axis] = r
            s = self.scale[ch]
            stick = self.ops[ch].step(r / s, outputs[ch] / s)
            g = self._excite.get(axis)
            if g is not None and g.excite is not None:
                stick = min(1.0, max(-1.0, stick + g.excite(t - g.offset)))
            self.sticks[axis] = stick
        return self.sticks

    def resume(self, axis: str, stick: float) -> None:
        """Take the stick back from a client at its current position (no integrator jump)."""
        self.ops[self.focus[axis]].reset(stick)
        self.sticks[axis] = stick

    def references(self) -> dict[str, list[tuple[float, float]]]:
        """Reference steps per channel (for the truth file)."""
        out: dict[str, list[tuple[float, float]]] = {}
        for seg in self.segments:
            if seg.kind == "steps":
                out.setdefault(seg.channel, []).extend(seg.steps)
        return out

    def excitations(self) -> list[dict]:
        """Open-loop stick excitations (chirps, doublets, random) for the truth file."""
        out = []
        for g in self.segments:
            describe = getattr(g.excite, "describe", None)
            if describe is not None:
                d = describe()
                for key in ("t0", "t1"):
                    if key in d:
                        d[key] += g.offset
                if "pulses" in d:
                    d["pulses"] = [[p[0] + g.offset, *p[1:]] for p in d["pulses"]]
                out.append(dict(d, channel=g.channel, axis=self.sc.channels[g.channel].axis))
        return out


class ScriptedProgramme:
    """Stick positions from a file: rows (t [s], axis, value -1..1), zero-order held."""

    def __init__(self, rows: list[tuple[float, str, float]], source: str = "<rows>"):
        self.source = source
        self._ev: dict[str, list[tuple[float, float]]] = {a: [] for a in AXES}
        last = -math.inf
        for n, (t, axis, v) in enumerate(rows, 1):
            where = f"stick programme {source} row {n}"
            if not math.isfinite(t) or t < 0:
                raise DataError(f"{where}: time t={t!r} must be a finite number >= 0 s")
            if t < last:
                raise DataError(f"{where}: time t={t} goes backwards (previous row t={last})")
            last = t
            if axis not in AXES:
                raise DataError(f"{where}: channel {axis!r} is not a stick axis "
                                f"({', '.join(AXES)})")
            if not (math.isfinite(v) and -1.0 <= v <= 1.0):
                raise DataError(f"{where}: value {v!r} must be a stick position in -1..1")
            self._ev[axis].append((t, v))
        if not any(self._ev.values()):
            raise DataError(f"stick programme {source} has no rows")
        self._ptr = dict.fromkeys(AXES, -1)
        self.sticks = dict.fromkeys(AXES, 0.0)

    @classmethod
    def load(cls, path: str | Path) -> ScriptedProgramme:
        path = Path(path)
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise DataError(f"cannot read stick programme {path}: {exc}") from None
        rows: list[tuple[float, str, float]] = []
        if path.suffix.lower() == ".json":
            try:
                data = json.loads(text)
            except json.JSONDecodeError as exc:
                raise DataError(f"stick programme {path} is not valid JSON: {exc}") from None
            if isinstance(data, dict):
                data = data.get("rows", data.get("programme"))
            if not isinstance(data, list):
                raise DataError(f"stick programme {path}: expected a list of "
                                "{\"t\", \"channel\", \"value\"} objects")
            for n, item in enumerate(data, 1):
                try:
                    rows.append((float(item["t"]), str(item["channel"]), float(item["value"])))
                except (KeyError, TypeError, ValueError):
                    raise DataError(f"stick programme {path} item {n}: needs numeric t, "
                                    f"channel name and numeric value, got {item!r}") from None
        else:
            reader = csv.reader(line for line in text.splitlines()
                                if line.strip() and not line.lstrip().startswith("#"))
            for n, rec in enumerate(reader, 1):
                if n == 1 and rec and rec[0].strip().lower() == "t":
                    continue  # header
                if len(rec) != 3:
                    raise DataError(f"stick programme {path} line {n}: expected "
                                    f"t,channel,value, got {','.join(rec)!r}")
                try:
                    rows.append((float(rec[0]), rec[1].strip(), float(rec[2])))
                except ValueError:
                    raise DataError(f"stick programme {path} line {n}: t and value must be "
                                    f"numbers, got {','.join(rec)!r}") from None
        return cls(rows, str(path))

    def update(self, t: float, outputs: dict[str, float] | None = None) -> dict[str, float]:
        for axis in AXES:
            ev = self._ev[axis]
            i = self._ptr[axis]
            while i + 1 < len(ev) and ev[i + 1][0] <= t + 1e-9:
                i += 1
            self._ptr[axis] = i
            if i >= 0:
                self.sticks[axis] = ev[i][1]
        return self.sticks


class NoPilot:
    """Sticks centred (the vehicle only moves on client input or noise)."""

    def __init__(self) -> None:
        self.sticks = dict.fromkeys(AXES, 0.0)

    def update(self, t: float, outputs: dict[str, float] | None = None) -> dict[str, float]:
        return self.sticks
