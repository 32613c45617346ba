"""Pilot input u and vehicle response y of each motion channel, on one uniform time grid.

Channels (name: stick -> response [unit]):

- `roll`:       roll stick (+ = right)              -> roll angle [deg]
- `pitch`:      pitch stick (+ = back, nose up)      -> pitch angle [deg]
- `yaw_rate`:   yaw stick (+ = right, clockwise)     -> body-axis yaw rate [deg/s]
- `altitude`:   throttle about mid-stick (+ = up)    -> height above the log's reference [m]
- `climb_rate`: throttle about mid-stick (+ = up)    -> vertical speed, up positive [m/s]
- `vx`:         pitch stick (+ = forward)            -> forward speed [m/s]
- `vy`:         roll stick (+ = right)               -> rightward speed [m/s]

A text trial (the paper's t, y, u files) gives one channel named `trial`.

Sticks are normalised to -1..1. RC PWM is calibrated with the log's own parameters when present
(ArduPilot RCMAP_ROLL/PITCH/THROTTLE/YAW, RCn_MIN/TRIM/MAX, RCn_REVERSED (or the old RCn_REV =
-1); PX4 RC_MAP_*, RCn_MIN/TRIM/MAX, RCn_REV), else the defaults 1000/1500/2000 µs and channels
1-4 = roll, pitch, throttle, yaw (ArduSub: pitch, roll, throttle, yaw). Roll/pitch/yaw are scaled
about the trim; the throttle about the middle of its range (the zero-climb point of altitude-hold
modes; ArduPilot keeps RC3_TRIM at the bottom). ArduPilot's pitch channel gives low PWM for a
forward stick, so u_pitch = +1 is full back stick. MAVLink MANUAL_CONTROL (x forward, y right,
z thrust, r yaw; -1000..1000, z 0..1000 for ArduPilot) and PX4 manual_control_setpoint (old x, y,
z 0..1, r; new roll, pitch, yaw, throttle -1..1) are mapped to the same conventions.

Velocities are in the heading-aligned frame: NED north/east velocity rotated by the yaw angle
(forward = along the heading, right = 90 deg clockwise of it; pitch and roll are ignored).

Times are seconds since the start of the log. Where the log has a vehicle clock (tlog
time_boot_ms, DataFlash TimeUS/TimeMS, ULog timestamp) it is used: for a tlog each message type's
boot time is mapped onto the log's arrival-time axis by the minimum arrival latency (a linear fit
of per-minute minima, so GCS/vehicle clock drift is followed), piecewise between reboots (the boot
clock going back). Messages without a vehicle clock (MANUAL_CONTROL, VFR_HUD) use arrival time.

The grid rate is the response's median rate capped at MAX_RATE_HZ; the stick is zero-order held,
the response linearly interpolated. Samples in a gap of either signal (longer than
max(1 s, 4 median sample intervals)) are marked invalid and excitation segments never span them.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from mavid.errors import ChannelError
from mavid.logs.flightlog import FlightLog, MessageTable
from mavid.segments import find_segments

CHANNELS = ("roll", "pitch", "yaw_rate", "altitude", "climb_rate", "vx", "vy")
TEXT_CHANNEL = "trial"
MAX_RATE_HZ = 50.0
U_UNIT = "stick (-1..1)"

# channel -> (stick axis, sign applied to the stick, response, unit)
SPEC: dict[str, tuple[str, float, str, str]] = {
    "roll": ("roll", 1.0, "roll", "deg"),
    "pitch": ("pitch", 1.0, "pitch", "deg"),
    "yaw_rate": ("yaw", 1.0, "yaw_rate", "deg/s"),
    "altitude": ("throttle", 1.0, "altitude", "m"),
    "climb_rate": ("throttle", 1.0, "climb_rate", "m/s"),
    "vx": ("pitch", -1.0, "vx", "m/s"),
    "vy": ("roll", 1.0, "vy", "m/s"),
}
AXES = ("roll", "pitch", "throttle", "yaw")
MAV_TYPE_SUBMARINE = 12


@dataclass
class Series:
    """One signal: t [s since log start, increasing], values, and where it came from."""

    t: np.ndarray
    v: np.ndarray
    source: str
    vehicle_clock: bool = True  # False: tlog arrival time (jittery, possibly bursty)

    @property
    def rate(self) -> float:
        """Median sample rate [Hz] (0 for fewer than 2 samples)."""
        if self.t.size < 2:
            return 0.0
        d = np.median(np.diff(self.t))
        return float(1.0 / d) if d > 0 else 0.0

    def active(self) -> bool:
        return self.t.size > 1 and float(np.nanstd(self.v)) > 1e-3


@dataclass
class Channel:
    """Stick u [-1..1] and response y [y_unit] on the uniform grid t [s since log start].

    valid: False where either signal has a gap; segments: (t0, t1) windows [s] with useful stick
    excitation, inside valid data.
    """

    name: str
    t: np.ndarray
    u: np.ndarray
    y: np.ndarray
    dt: float
    y_unit: str
    source: str
    valid: np.ndarray
    segments: list[tuple[float, float]] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    u_unit: str = U_UNIT
    armed_fraction: float | None = None  # share of the overlap with the vehicle armed (if known)

    @property
    def units(self) -> dict[str, str]:
        return {"u": self.u_unit, "y": self.y_unit, "t": "s"}

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0]) if self.t.size else 0.0

    def window(self, t0: float | None = None, t1: float | None = None
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(t, u, y) of the longest valid stretch inside [t0, t1]."""
        lo = self.t[0] if t0 is None else t0
        hi = self.t[-1] if t1 is None else t1
        m = (self.t >= lo - 1e-9) & (self.t <= hi + 1e-9) & self.valid
        if not m.any():
            return self.t[:0], self.u[:0], self.y[:0]
        d = np.diff(np.concatenate([[0], m.astype(np.int8), [0]]))
        starts, stops = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
        k = int(np.argmax(stops - starts))
        sl = slice(starts[k], stops[k])
        return self.t[sl], self.u[sl], self.y[sl]


# =============================================================================================
# public entry point
# =============================================================================================
def available_channels(log: FlightLog) -> tuple[str, ...]:
    return (TEXT_CHANNEL,) if log.format == "text" else CHANNELS


def extract_channels(log: FlightLog, names: list[str] | tuple[str, ...] | None = None,
                     *, segment_kw: dict | None = None) -> dict[str, Channel | ChannelError]:
    """Each requested channel as a Channel, or a ChannelError saying why it is missing.

    names: subset of CHANNELS (default all; a text trial has only 'trial'). Unknown names raise
    ChannelError. segment_kw: keyword overrides for mavid.segments.find_segments.
    """
    allowed = available_channels(log)
    names = list(allowed if names is None else names)
    bad = [n for n in names if n not in allowed]
    if bad:
        raise ChannelError(f"unknown channel(s) {', '.join(bad)} for a {log.format} log; "
                           f"choose from {', '.join(allowed)}")
    if log.format == "text":
        return {TEXT_CHANNEL: _text_channel(log, segment_kw or {})}
    builder = {"tlog": _TlogSources, "bin": _DataflashSources, "ulg": _UlogSources}.get(log.format)
    if builder is None:
        raise ChannelError(f"{log.path}: no channel extraction for format {log.format!r}")
    src = builder(log)
    out: dict[str, Channel | ChannelError] = {}
    for name in names:
        axis, sign, resp, unit = SPEC[name]
        try:
            stick = src.stick(axis)
            y = src.response(resp)
            if resp == "roll":  # rolls through +-180 deg (flips) stay continuous
                y = Series(y.t, np.unwrap(y.v, period=360.0), y.source, y.vehicle_clock)
            if sign != 1.0:
                label = stick.source[1:] if stick.source.startswith("-") else "-" + stick.source
                stick = Series(stick.t, sign * stick.v, label, stick.vehicle_clock)
            out[name] = build_channel(name, stick, y, unit, segment_kw or {}, src.armed())
            out[name].warnings[:0] = src.notes_for(axis, resp)
        except ChannelError as exc:
            out[name] = exc
    return out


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
    return Channel(name, t, uu, yy, dt, y_unit, f"u: {u.source}; y: {y.source}", valid, segs,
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

    return (integral(grid + dt) - integral(grid)) / dt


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


def _clean(t: np.ndarray, v: np.ndarray, source: str) -> Series:
    """Finite samples, sorted by time, duplicate times dropped (the later sample kept)."""
    t = np.asarray(t, dtype=float)
    v = np.asarray(v, dtype=float)
    ok = np.isfinite(t) & np.isfinite(v)
    t, v = t[ok], v[ok]
    order = np.argsort(t, kind="stable")
    t, v = t[order], v[order]
    if t.size > 1:
        keep = np.r_[t[1:] != t[:-1], True]
        t, v = t[keep], v[keep]
    return Series(t, v, source)


def _text_channel(log: FlightLog, segment_kw: dict) -> Channel | ChannelError:
    tab = log.messages["TRIAL"]
    t, u, y = (np.asarray(tab[k], dtype=float) for k in ("t", "u", "y"))
    us, ys = _clean(t, u, "trial u"), _clean(t, y, "trial y")
    try:
        ch = build_channel(TEXT_CHANNEL, us, ys, "", segment_kw)
    except ChannelError as exc:
        return exc
    d = np.diff(us.t)
    if d.size and np.allclose(d, d[0], rtol=1e-3):
        # a uniform trial is used as it is, over its whole length (the paper's single transient)
        ch.t, ch.u, ch.y, ch.dt = us.t, us.v, ys.v, float(d[0])
        ch.valid = np.ones(us.t.size, bool)
        ch.source = "trial columns u, y"
        ch.segments = [(float(us.t[0]), float(us.t[-1]))]
    return ch


# =============================================================================================
# stick calibration
# =============================================================================================
def _rc_defaults(vehicle_type: int | None) -> dict[str, int]:
    if vehicle_type == MAV_TYPE_SUBMARINE:
        return {"pitch": 1, "roll": 2, "throttle": 3, "yaw": 4}
    return {"roll": 1, "pitch": 2, "throttle": 3, "yaw": 4}


def _rc_map(params: dict[str, float], flavour: str, vehicle_type: int | None
            ) -> tuple[dict[str, int], list[str]]:
    """axis -> 1-based RC channel, from RCMAP_* (ArduPilot) / RC_MAP_* (PX4) or defaults."""
    prefix = "RCMAP_" if flavour == "ardupilot" else "RC_MAP_"
    defaults = _rc_defaults(vehicle_type)
    out, notes = {}, []
    for axis in AXES:
        v = params.get(prefix + axis.upper())
        if v is not None and v >= 1:
            out[axis] = int(v)
        else:
            out[axis] = defaults[axis]
            if v is not None:  # present but 0 = unassigned
                notes.append(f"{prefix}{axis.upper()} is unassigned; assuming RC{defaults[axis]}")
    return out, notes


def calibrate_pwm(raw: np.ndarray, ch: int, axis: str, params: dict[str, float]) -> np.ndarray:
    """PWM [µs] of RC channel `ch` -> normalised -1..1 (NaN where the value is not a PWM)."""
    raw = np.asarray(raw, dtype=float)
    mn = params.get(f"RC{ch}_MIN", 1000.0)
    mx = params.get(f"RC{ch}_MAX", 2000.0)
    tr = params.get(f"RC{ch}_TRIM", 1500.0)
    if not mx > mn:
        mn, mx = 1000.0, 2000.0
    rev = params.get(f"RC{ch}_REVERSED", 0.0) == 1.0 or params.get(f"RC{ch}_REV", 1.0) == -1.0
    if axis == "throttle":
        mid, half = 0.5 * (mn + mx), 0.5 * (mx - mn)
        u = (raw - mid) / half
    else:
        tr = min(max(tr, mn + 1.0), mx - 1.0)
        u = np.where(raw >= tr, (raw - tr) / (mx - tr), (raw - tr) / (tr - mn))
    if rev:
        u = -u
    u = np.clip(u, -1.0, 1.0)
    return np.where((raw >= 800) & (raw <= 2200), u, np.nan)


def _regular(s: Series) -> bool:
    """Arrival times spread evenly enough to stand for sample times (not bursts)."""
    d = np.diff(s.t)
    d = d[d < 1.0]
    return d.size > 0 and float(np.median(d)) >= 0.5 * float(np.mean(d))


def _choose(cands: list[Series]) -> Series | None:
    """The fastest candidate that moves (else the fastest one); a source on the vehicle's clock
    wins unless an arrival-timed one is regular and more than twice as fast."""
    cands = [c for c in cands if c.t.size > 1]
    if not cands:
        return None
    pool = [c for c in cands if c.active()] or cands
    best_vc = max((c for c in pool if c.vehicle_clock), key=lambda c: c.rate, default=None)
    arrival = [c for c in pool if not c.vehicle_clock and _regular(c)]
    best_arr = max(arrival, key=lambda c: c.rate, default=None)
    if best_vc is None:
        return best_arr or max(pool, key=lambda c: c.rate)
    if best_arr is not None and best_arr.rate > 2.0 * best_vc.rate:
        return best_arr
    return best_vc


# =============================================================================================
# per-format sources
# =============================================================================================
class _Sources:
    """Common part: stick/response lookup with reasons for what is missing."""

    STICK_MSGS = ""
    RESP_MSGS: dict[str, str] = {}

    def __init__(self, log: FlightLog):
        self.log = log
        self.notes: list[str] = []
        self._stick: dict[str, Series | None] = {}
        self._resp: dict[str, Series | None] = {}

    def notes_for(self, axis: str, resp: str) -> list[str]:
        return list(self.notes)

    def stick(self, axis: str) -> Series:
        if axis not in self._stick:
            self._stick[axis] = self._pick(self.stick_candidates(axis))
        s = self._stick[axis]
        if isinstance(s, str):
            raise ChannelError(f"no usable {axis} stick input: {s}")
        if s is None:
            raise ChannelError(f"no {axis} stick input: the log has none of {self.STICK_MSGS}")
        return s

    def response(self, name: str) -> Series:
        if name not in self._resp:
            self._resp[name] = self._pick(self.response_candidates(name))
        s = self._resp[name]
        if isinstance(s, str):
            raise ChannelError(f"no usable {name} response: {s}")
        if s is None:
            raise ChannelError(f"no {name} response: the log has none of "
                               f"{self.RESP_MSGS.get(name, '?')}")
        return s

    @staticmethod
    def _pick(cands: list[Series]) -> Series | str | None:
        """The chosen candidate; a reason when candidates exist but none has 2 valid samples."""
        best = _choose(cands)
        if best is None and cands:
            names = ", ".join(c.source for c in cands)
            return (f"{names} present but with fewer than 2 valid samples (RC PWM outside "
                    "800-2200 µs counts as no signal)")
        return best

    def stick_candidates(self, axis: str) -> list[Series]:
        raise NotImplementedError

    def armed(self) -> Series | None:
        """Arming state as a 1/0 step series, None when the log does not say."""
        return None

    def response_candidates(self, name: str) -> list[Series]:
        raise NotImplementedError

    def rc_candidates(self, tabs: list[tuple[MessageTable, str, str]], axis: str,
                      flavour: str) -> list[Series]:
        """Sticks from raw RC PWM tables: (table, field pattern with {n}, label)."""
        rcmap, notes = _rc_map(self.log.params, flavour, self.log.vehicle_type)
        for n in notes:
            if n not in self.notes:
                self.notes.append(n)
        ch = rcmap[axis]
        out = []
        for tab, pattern, label in tabs:
            f = pattern.format(n=ch)
            if f in tab.fields:
                v = calibrate_pwm(tab[f], ch, axis, self.log.params)
                out.append(_clean(self.time(tab), v, f"{label}.{f} (RC{ch})"))
        return out

    def time(self, tab: MessageTable) -> np.ndarray:
        return tab.t_log - self.t0


def _heading_frame(t: np.ndarray, vn: np.ndarray, ve: np.ndarray, yaw: Series | None,
                   label: str) -> tuple[Series, Series] | None:
    """North/east velocity [m/s] at times t -> (forward, right) along the heading yaw [rad]."""
    if yaw is None or yaw.t.size < 2:
        return None
    vn, ve = np.asarray(vn, dtype=float), np.asarray(ve, dtype=float)
    psi = np.interp(t, yaw.t, np.unwrap(yaw.v))
    fwd = vn * np.cos(psi) + ve * np.sin(psi)
    right = -vn * np.sin(psi) + ve * np.cos(psi)
    return (_clean(t, fwd, f"{label} -> forward"), _clean(t, right, f"{label} -> right"))


def log_span(log: FlightLog) -> tuple[float, float]:
    """(first, last) data time of the log [s, log clock], from the tables whose clock advances:
    zero or constant timestamps (some ULog topics) are ignored."""
    lo, hi = math.inf, -math.inf
    for tab in log.messages.values():
        t = tab.t_log[np.isfinite(tab.t_log)]
        if log.format != "text":
            t = t[t > 0]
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


# -- MAVLink telemetry logs -------------------------------------------------------------------
class _TlogSources(_Sources):
    STICK_MSGS = "RC_CHANNELS, RC_CHANNELS_RAW, MANUAL_CONTROL (from the vehicle / for it)"
    RESP_MSGS = {
        "roll": "ATTITUDE", "pitch": "ATTITUDE", "yaw_rate": "ATTITUDE",
        "altitude": "GLOBAL_POSITION_INT, LOCAL_POSITION_NED, VFR_HUD",
        "climb_rate": "GLOBAL_POSITION_INT, LOCAL_POSITION_NED, VFR_HUD",
        "vx": "LOCAL_POSITION_NED or GLOBAL_POSITION_INT with ATTITUDE",
        "vy": "LOCAL_POSITION_NED or GLOBAL_POSITION_INT with ATTITUDE",
    }

    def __init__(self, log: FlightLog):
        super().__init__(log)
        self.t0 = min(float(np.min(t.t_log)) for t in log.messages.values() if len(t))
        self.sysid = log.sysid
        self._tabs: dict[str, MessageTable | None] = {}

    def tab(self, name: str) -> MessageTable | None:
        """The vehicle's rows of a message type (its most frequent component)."""
        if name not in self._tabs:
            tab = self.log.messages.get(name)
            if tab is not None and tab.srcsys is not None and self.sysid is not None:
                tab = tab.select(tab.srcsys == self.sysid)
                if len(tab) and tab.srccomp is not None:
                    comp = Counter(tab.srccomp.tolist()).most_common(1)[0][0]
                    tab = tab.select(tab.srccomp == comp)
            self._tabs[name] = tab if tab is not None and len(tab) > 1 else None
        return self._tabs[name]

    def time(self, tab: MessageTable) -> np.ndarray:
        if "time_boot_ms" in tab.fields:
            mapped = boot_to_arrival(tab.t_log, tab["time_boot_ms"].astype(float) * 1e-3)
            if mapped is not None:
                return mapped - self.t0
        return tab.t_log - self.t0

    def series(self, tab: MessageTable, v: np.ndarray, source: str) -> Series:
        s = _clean(self.time(tab), v, source)
        s.vehicle_clock = "time_boot_ms" in tab.fields
        return s

    def stick_candidates(self, axis: str) -> list[Series]:
        tabs = []
        for name, pattern in (("RC_CHANNELS", "chan{n}_raw"), ("RC_CHANNELS_RAW", "chan{n}_raw")):
            tab = self.tab(name)
            if tab is not None:
                tabs.append((tab, pattern, name))
        params = self.log.params
        flavour = "px4" if "RC_MAP_ROLL" in params and "RCMAP_ROLL" not in params else "ardupilot"
        out = self.rc_candidates(tabs, axis, flavour)
        mc = self.manual_control()
        if mc is not None:
            out.append(mc[axis])
        return out

    def manual_control(self) -> dict[str, Series] | None:
        """MANUAL_CONTROL aimed at the vehicle (usually sent by the GCS, system 255)."""
        tab = self.log.messages.get("MANUAL_CONTROL")
        if tab is None or len(tab) < 2:
            return None
        if self.sysid is not None and "target" in tab.fields:
            mine = tab.select(tab["target"] == self.sysid)
            if len(mine) < 2:
                return None
            tab = mine
        if tab.srcsys is not None:
            src = Counter(tab.srcsys.tolist()).most_common(1)[0][0]
            tab = tab.select(tab.srcsys == src)
        def axis(field: str, scale: float, offset: float = 0.0) -> np.ndarray:
            raw = tab[field].astype(float)
            raw = np.where(np.abs(raw) > 1000, np.nan, raw)  # INT16_MAX marks an unused axis
            return np.clip((raw - offset) / scale, -1.0, 1.0)

        z = tab["z"].astype(float)
        z_ok = z[np.abs(z) <= 1000]
        # ArduPilot's z is 0..1000 with 500 = neutral; the MAVLink spec allows -1000..1000
        zoff, zscale = (500.0, 500.0) if z_ok.size and z_ok.min() >= 0 else (0.0, 1000.0)
        return {
            "roll": self.series(tab, axis("y", 1000.0), "MANUAL_CONTROL.y"),
            "pitch": self.series(tab, -axis("x", 1000.0), "-MANUAL_CONTROL.x"),
            "yaw": self.series(tab, axis("r", 1000.0), "MANUAL_CONTROL.r"),
            "throttle": self.series(tab, axis("z", zscale, zoff), "MANUAL_CONTROL.z"),
        }

    def armed(self) -> Series | None:
        hb = self.log.messages.get("HEARTBEAT")
        if hb is None or "base_mode" not in hb.fields or hb.srcsys is None:
            return None
        # the autopilot's own heartbeat (cameras etc. of the same system send INVALID = 8)
        hb = hb.select((hb.srcsys == self.sysid) & (hb["autopilot"] != 8))
        if len(hb) < 1:
            return None
        comp = Counter(hb.srccomp.tolist()).most_common(1)[0][0]
        hb = hb.select(hb.srccomp == comp)
        return _clean(hb.t_log - self.t0, (hb["base_mode"] & 128) > 0, "HEARTBEAT.base_mode")

    def yaw(self) -> Series | None:
        att = self.tab("ATTITUDE")
        return None if att is None else self.series(att, att["yaw"], "ATTITUDE.yaw")

    def response_candidates(self, name: str) -> list[Series]:
        att = self.tab("ATTITUDE")
        gpi = self.tab("GLOBAL_POSITION_INT")
        lpn = self.tab("LOCAL_POSITION_NED")
        hud = self.tab("VFR_HUD")
        out: list[Series] = []
        if name in ("roll", "pitch", "yaw_rate"):
            if att is not None:
                f = {"roll": "roll", "pitch": "pitch", "yaw_rate": "yawspeed"}[name]
                out.append(self.series(att, np.degrees(att[f].astype(float)),
                                  f"ATTITUDE.{f}"))
        elif name == "altitude":
            if gpi is not None:
                out.append(self.series(gpi, gpi["relative_alt"] * 1e-3,
                                  "GLOBAL_POSITION_INT.relative_alt"))
            if lpn is not None:
                out.append(self.series(lpn, -lpn["z"], "-LOCAL_POSITION_NED.z"))
            if hud is not None:
                out.append(self.series(hud, hud["alt"], "VFR_HUD.alt"))
        elif name == "climb_rate":
            if gpi is not None:
                out.append(self.series(gpi, -gpi["vz"] * 1e-2, "-GLOBAL_POSITION_INT.vz"))
            if lpn is not None:
                out.append(self.series(lpn, -lpn["vz"], "-LOCAL_POSITION_NED.vz"))
            if hud is not None:
                out.append(self.series(hud, hud["climb"], "VFR_HUD.climb"))
        elif name in ("vx", "vy"):
            yaw = self.yaw()
            for tab, scale, label in ((lpn, 1.0, "LOCAL_POSITION_NED.vx/vy"),
                                      (gpi, 1e-2, "GLOBAL_POSITION_INT.vx/vy")):
                if tab is None:
                    continue
                fr = _heading_frame(self.time(tab), tab["vx"] * scale, tab["vy"] * scale, yaw,
                                    label)
                if fr is not None:
                    out.append(fr[0] if name == "vx" else fr[1])
        return out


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


# -- DataFlash (.bin) and legacy .px4log --------------------------------------------------------
_EKF_TYPES = ("XKF1", "NKF1", "EKF1")


class _DataflashSources(_Sources):
    STICK_MSGS = "RCIN (ArduPilot), RC (PX4 sdlog2)"
    RESP_MSGS = {
        "roll": "ATT", "pitch": "ATT", "yaw_rate": "IMU, ATT.YawRate",
        "altitude": "CTUN.Alt, POS, XKF1/NKF1/EKF1, LPOS", "climb_rate": "CTUN.CRt, EKF VD, LPOS",
        "vx": "XKF1/NKF1/EKF1 or LPOS with ATT", "vy": "XKF1/NKF1/EKF1 or LPOS with ATT",
    }

    def __init__(self, log: FlightLog):
        super().__init__(log)
        self.t0 = _log_start(log)
        att = log.messages.get("ATT")
        # sdlog2 (.px4log) ATT has quaternion columns and angles in rad
        self.px4 = att is not None and "qw" in att.fields

    def tab(self, name: str) -> MessageTable | None:
        tab = self.log.messages.get(name)
        if tab is None or len(tab) < 2:
            return None
        for inst in ("C", "I"):  # EKF core / sensor instance: keep the first one
            if inst in tab.fields and tab[inst].ndim == 1:
                tab = tab.select(tab[inst] == tab[inst].min())
                break
        return tab

    def stick_candidates(self, axis: str) -> list[Series]:
        if self.px4:
            rc = self.tab("RC")
            if rc is None:
                return []
            rcmap, notes = _rc_map(self.log.params, "px4", None)
            self.notes.extend(n for n in notes if n not in self.notes)
            f = f"Ch{rcmap[axis] - 1}"
            if f not in rc.fields:
                return []
            v = rc[f].astype(float)  # already normalised -1..1 by PX4
            if axis == "pitch":
                v = -v
            return [_clean(self.time(rc), np.clip(v, -1, 1), f"RC.{f}")]
        rcin = self.tab("RCIN")
        return [] if rcin is None else self.rc_candidates([(rcin, "C{n}", "RCIN")], axis,
                                                          "ardupilot")

    def armed(self) -> Series | None:
        if self.px4:
            st = self.tab("STAT")
            if st is None or "ArmS" not in st.fields:
                return None
            return _clean(self.time(st), st["ArmS"] == 2, "STAT.ArmS")  # ARMING_STATE_ARMED
        arm = self.tab("ARM")
        if arm is not None and "ArmState" in arm.fields:
            return _clean(self.time(arm), arm["ArmState"] > 0, "ARM.ArmState")
        ev = self.log.messages.get("EV")
        if ev is None or not len(ev):
            return None
        ids = ev["Id"].astype(int)
        m = (ids == 10) | (ids == 11)  # LogEvent ARMED / DISARMED
        if not m.any():
            return None
        t, state = self.time(ev)[m], ids[m] == 10
        # before the first change the vehicle is in the opposite state
        return _clean(np.r_[-1e9, t], np.r_[not state[0], state], "EV armed/disarmed")

    def yaw(self) -> Series | None:
        att = self.tab("ATT")
        if att is None:
            return None
        yaw = att["Yaw"].astype(float)
        return _clean(self.time(att), yaw if self.px4 else np.radians(yaw), "ATT.Yaw")

    def response_candidates(self, name: str) -> list[Series]:
        att = self.tab("ATT")
        out: list[Series] = []
        if name in ("roll", "pitch"):
            if att is not None:
                f = name.capitalize()
                v = att[f].astype(float)
                out.append(_clean(self.time(att), np.degrees(v) if self.px4 else v, f"ATT.{f}"))
            return out
        if name == "yaw_rate":
            if self.px4 and att is not None and "YawRate" in att.fields:
                return [_clean(self.time(att), np.degrees(att["YawRate"]), "ATT.YawRate")]
            imu = self.tab("IMU")
            if imu is not None and "GyrZ" in imu.fields:
                out.append(_clean(self.time(imu), np.degrees(imu["GyrZ"]), "IMU.GyrZ"))
            return out
        lpos = self.tab("LPOS")
        ekf = next((self.tab(n) for n in _EKF_TYPES if self.tab(n) is not None), None)
        ekf_name = next((n for n in _EKF_TYPES if self.tab(n) is not None), "")
        ctun = self.tab("CTUN")
        if name == "altitude":
            if ctun is not None and "Alt" in ctun.fields:
                out.append(_clean(self.time(ctun), ctun["Alt"], "CTUN.Alt"))
            pos = self.tab("POS")
            if not out and pos is not None and "RelHomeAlt" in pos.fields:
                out.append(_clean(self.time(pos), pos["RelHomeAlt"], "POS.RelHomeAlt"))
            if not out and ekf is not None and "PD" in ekf.fields:
                out.append(_clean(self.time(ekf), -ekf["PD"], f"-{ekf_name}.PD"))
            if lpos is not None:
                out.append(_clean(self.time(lpos), -lpos["Z"], "-LPOS.Z"))
        elif name == "climb_rate":
            if ctun is not None and "CRt" in ctun.fields and "Alt" in ctun.fields:
                out.append(_clean(self.time(ctun), ctun["CRt"] * 1e-2, "CTUN.CRt"))  # cm/s
            elif ekf is not None and "VD" in ekf.fields:
                out.append(_clean(self.time(ekf), -ekf["VD"], f"-{ekf_name}.VD"))
            if lpos is not None:
                out.append(_clean(self.time(lpos), -lpos["VZ"], "-LPOS.VZ"))
        elif name in ("vx", "vy"):
            yaw = self.yaw()
            for tab, fn, fe, label in ((ekf, "VN", "VE", f"{ekf_name}.VN/VE"),
                                       (lpos, "VX", "VY", "LPOS.VX/VY")):
                if tab is None or fn not in tab.fields:
                    continue
                fr = _heading_frame(self.time(tab), tab[fn], tab[fe], yaw, label)
                if fr is not None:
                    out.append(fr[0] if name == "vx" else fr[1])
        return out


# -- PX4 ULog ---------------------------------------------------------------------------------
class _UlogSources(_Sources):
    STICK_MSGS = "manual_control_setpoint, input_rc"
    RESP_MSGS = {
        "roll": "vehicle_attitude, control_state", "pitch": "vehicle_attitude, control_state",
        "yaw_rate": "vehicle_angular_velocity, vehicle_attitude.yawspeed, control_state",
        "altitude": "vehicle_local_position", "climb_rate": "vehicle_local_position",
        "vx": "vehicle_local_position with vehicle_attitude",
        "vy": "vehicle_local_position with vehicle_attitude",
    }

    def __init__(self, log: FlightLog):
        super().__init__(log)
        self.t0 = _log_start(log)

    def tab(self, name: str) -> MessageTable | None:
        tab = self.log.messages.get(name)
        return tab if tab is not None and len(tab) > 0 else None

    def stick_candidates(self, axis: str) -> list[Series]:
        out = []
        mcs = self.tab("manual_control_setpoint")
        if mcs is not None:
            t = self.time(mcs)
            f = mcs.fields
            m = "manual_control_setpoint"
            if "roll" in f:  # 2022+ schema: roll, pitch, yaw, throttle all -1..1
                v, label = {"roll": (f["roll"], f"{m}.roll"), "pitch": (-f["pitch"], f"-{m}.pitch"),
                            "yaw": (f["yaw"], f"{m}.yaw"),
                            "throttle": (f["throttle"], f"{m}.throttle")}[axis]
            elif "x" in f:  # x pitch (forward +), y roll, z throttle 0..1, r yaw
                v, label = {"roll": (f["y"], f"{m}.y"), "pitch": (-f["x"], f"-{m}.x"),
                            "yaw": (f["r"], f"{m}.r"),
                            "throttle": (2.0 * f["z"] - 1.0, f"{m}.z (2z-1)")}[axis]
            else:
                v = None
            if v is not None:
                out.append(_clean(t, np.clip(v, -1, 1), label))
        rc = self.tab("input_rc")
        if rc is not None:
            rcmap, notes = _rc_map(self.log.params, "px4", None)
            ch = rcmap[axis]
            f = f"values[{ch - 1}]"
            if f in rc.fields:
                self.notes.extend(n for n in notes if n not in self.notes)
                u = calibrate_pwm(rc[f], ch, axis, self.log.params)
                out.append(_clean(self.time(rc), u, f"input_rc.{f} (RC{ch})"))
        return out

    def armed(self) -> Series | None:
        st = self.tab("vehicle_status")
        if st is None or "arming_state" not in st.fields:
            return None
        return _clean(self.time(st), st["arming_state"] == 2, "vehicle_status.arming_state")

    def _att(self) -> tuple[MessageTable, str] | None:
        for name in ("vehicle_attitude", "control_state"):
            tab = self.tab(name)
            if tab is not None and "roll" in tab.fields:
                return tab, name
        return None

    def response_candidates(self, name: str) -> list[Series]:
        out: list[Series] = []
        att = self._att()
        if name in ("roll", "pitch"):
            if att is not None:
                out.append(_clean(self.time(att[0]), np.degrees(att[0][name]),
                                  f"{att[1]}.q -> {name}"))
            return out
        if name == "yaw_rate":
            av = self.tab("vehicle_angular_velocity")
            if av is not None and "xyz[2]" in av.fields:
                out.append(_clean(self.time(av), np.degrees(av["xyz[2]"]),
                                  "vehicle_angular_velocity.xyz[2]"))
            for tname, f in (("vehicle_attitude", "yawspeed"), ("control_state", "yaw_rate")):
                tab = self.tab(tname)
                if not out and tab is not None and f in tab.fields:
                    out.append(_clean(self.time(tab), np.degrees(tab[f]), f"{tname}.{f}"))
            return out
        lp = self.tab("vehicle_local_position")
        if lp is None:
            return out
        t = self.time(lp)
        if name == "altitude":
            out.append(_clean(t, -lp["z"], "-vehicle_local_position.z"))
        elif name == "climb_rate":
            out.append(_clean(t, -lp["vz"], "-vehicle_local_position.vz"))
        elif att is not None:
            yaw = _clean(self.time(att[0]), att[0]["yaw"], f"{att[1]} yaw")
            label = "vehicle_local_position.vx/vy"
            fr = _heading_frame(t, lp["vx"], lp["vy"], yaw, label)
            if fr is not None:
                out.append(fr[0] if name == "vx" else fr[1])
        return out
