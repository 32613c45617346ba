"""Live MAVLink messages -> per-channel samples, through the same mapping the batch extractor
uses (mavid.channels.mavlink) and the same vehicle rule (mavid.logs.vehicle).

Per message of the vehicle (or MANUAL_CONTROL targeted at it), the extractor
- keeps every mapped signal as it arrived (stick per axis, roll/pitch/yaw rate, altitude, climb
  rate, north/east velocity, yaw): `series()` gives them as mavid.channels Series and
  `channel()` builds a Channel exactly as `mavid analyze` does from the same samples;
- returns the streaming samples (channel, t [s], u, y) for the online estimators: u is the
  latest stick, roll is unwrapped sample by sample (mavid.channels.mavlink.Unwrap) and the
  velocity is turned by the latest yaw (the batch path interpolates the yaw; see channel()).

Time is the vehicle's time_boot_ms [s]; messages without it (VFR_HUD, MANUAL_CONTROL) take the
latest vehicle time. A `clock` (msg -> t [s]) replaces that, e.g. a replayed tlog's own clock
mapping (mavid.live.replay), which makes live's channels analyze's channels.

Where the batch extractor chooses among sources with the whole log at hand (the fastest that
moves, mavid.channels.sources.choose), live takes the first one that arrives (RC_CHANNELS
before RC_CHANNELS_RAW, MANUAL_CONTROL once seen), unless `sources` pins it: {"stick":
"MANUAL_CONTROL", "altitude": "VFR_HUD", "climb_rate": ..., "velocity": ...}.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from mavid.channels import Channel, Series, channel_from, clean
from mavid.channels.mavlink import (
    ATTITUDE_RESPONSES,
    POSITION_FIELDS,
    RC_MESSAGES,
    VELOCITY_MESSAGES,
    Unwrap,
    armed_of,
    attitude_response,
    heading_rotation,
    manual_control_sticks,
    manual_control_z_range,
    position_response,
    rc_stick,
    rc_stick_channel,
    velocity_label,
)
from mavid.channels.sources import heading_frame
from mavid.channels.spec import AXES, SPEC
from mavid.logs.events import text_of
from mavid.logs.vehicle import MAV_AUTOPILOT_INVALID, is_vehicle_heartbeat

Sample = tuple[str, float, float, float]  # channel, t [s], u, y
#: Stick messages a ground station aims at the vehicle (mavid.live.provenance lets them in).
STICK_MESSAGES = ("MANUAL_CONTROL", "RC_CHANNELS_OVERRIDE")


@dataclass
class Buffer:
    """Every sample of one signal as it arrived: t [s], value, and where it came from."""

    t: list[float] = field(default_factory=list)
    v: list[float] = field(default_factory=list)
    source: str = ""

    def add(self, t: float, v: float) -> None:
        self.t.append(t)
        self.v.append(v)

    def series(self, source: str | None = None) -> Series:
        """As mavid.channels would read them: finite, sorted, a repeated time keeps the later."""
        return clean(np.asarray(self.t, float), np.asarray(self.v, float),
                     self.source if source is None else source)


class LiveExtractor:
    """MAVLink messages -> (channel, t [s], u, y) samples (see the module docstring)."""

    def __init__(self, clock: Callable[[object], float | None] | None = None,
                 sources: dict[str, str] | None = None) -> None:
        self.sysid: int | None = None
        self.vehicle_type: int | None = None
        self.params: dict[str, float] = {}
        self.external_clock = clock
        self.pinned = dict(sources or {})
        self.reset()

    def reset(self) -> None:
        """Forget the samples (a reboot); the vehicle and its parameters stay."""
        self.t_boot = math.nan  # latest vehicle time [s]
        self.sticks: dict[str, float] = {}
        self.src: dict[str, str] = dict(self.pinned)  # signal -> message type used
        self.yaw: float | None = None
        self.roll_unwrap = Unwrap(360.0)
        # "stick:<axis>", response names, "vn", "ve", "yaw", "armed"
        self.buf: dict[str, Buffer] = {}
        self.mc_sender: int | None = None
        self.mc_z_min = math.inf  # lowest used MANUAL_CONTROL.z (its range, O(1) memory)

    # -- the vehicle rule and its clock -----------------------------------------------------
    def vehicle(self, msg) -> bool:
        """True when msg counts: it comes from the vehicle (the sysid is locked on the first
        HEARTBEAT of a real autopilot) or is a MANUAL_CONTROL targeted at it."""
        src = msg.get_srcSystem()
        typ = msg.get_type()
        if typ == "HEARTBEAT" and self.sysid is None and is_vehicle_heartbeat(msg.autopilot,
                                                                              msg.type):
            self.sysid, self.vehicle_type = src, int(msg.type)
        if self.sysid is None:
            return False
        if typ == "MANUAL_CONTROL":
            if msg.target != self.sysid:
                return False
            self.mc_sender = src if self.mc_sender is None else self.mc_sender
            return src == self.mc_sender
        return src == self.sysid

    def clock(self, msg) -> bool:
        """Advance the vehicle clock from time_boot_ms; False on a reboot (clock back > 1 s)."""
        tb = getattr(msg, "time_boot_ms", None)
        if tb is None:
            return True
        t = tb * 1e-3
        back = math.isfinite(self.t_boot) and t < self.t_boot - 1.0
        self.t_boot = t if not math.isfinite(self.t_boot) or t > self.t_boot or back \
            else self.t_boot
        return not back

    def time(self, msg) -> float:
        """The message's sample time [s]: the external clock's, else the vehicle time."""
        if self.external_clock is not None:
            t = self.external_clock(msg)
            return math.nan if t is None else t
        return self.t_boot

    # -- messages ---------------------------------------------------------------------------
    def feed(self, msg) -> list[Sample]:
        """Samples produced by one message of the vehicle (call clock() first)."""
        typ = msg.get_type()
        if typ == "PARAM_VALUE":
            self.params[text_of(msg.param_id)] = float(msg.param_value)
            return []
        t = self.time(msg)
        if not math.isfinite(self.t_boot) or not math.isfinite(t):
            return []
        if typ == "HEARTBEAT":
            if msg.autopilot != MAV_AUTOPILOT_INVALID:  # not a camera etc. of the same system
                self._record("armed", t, float(armed_of(msg.base_mode)), "HEARTBEAT.base_mode")
            return []
        if typ in RC_MESSAGES or typ in STICK_MESSAGES:
            self._sticks(msg, typ, t)
            return []
        if typ == "ATTITUDE":
            ys = self._attitude(msg, t)
        elif typ in POSITION_FIELDS:
            ys = self._position(msg, typ, t)
        else:
            return []
        out: list[Sample] = []
        for name, y in ys.items():
            axis, sign, _, _ = SPEC[name]
            u = self.sticks.get(axis)
            if u is not None and math.isfinite(y):
                out.append((name, t, sign * u, float(y)))
        return out

    def _take(self, signal: str, typ: str) -> bool:
        """Whether `typ` feeds `signal`: the pinned or first source; RC_CHANNELS supersedes
        RC_CHANNELS_RAW, a GCS's RC_CHANNELS_OVERRIDE supersedes RC and MANUAL_CONTROL (the
        pilot's own stick) supersedes both, unless pinned."""
        cur = self.src.get(signal)
        if cur is None or cur == typ:
            self.src[signal] = typ
            return True
        if signal in self.pinned:
            return False
        rank = {"RC_CHANNELS_RAW": 0, "RC_CHANNELS": 1, "RC_CHANNELS_OVERRIDE": 2,
                "MANUAL_CONTROL": 3}
        if signal == "stick" and rank.get(typ, -1) > rank.get(cur, -1):
            self.src[signal] = typ
            for axis in AXES:
                self.buf.pop(f"stick:{axis}", None)
            return True
        return False

    def _record(self, key: str, t: float, v: float, label: str) -> None:
        if math.isfinite(v):
            b = self.buf.setdefault(key, Buffer(source=label))
            b.add(t, v)

    def _sticks(self, msg, typ: str, t: float) -> None:
        if not self._take("stick", typ):
            return
        if typ == "MANUAL_CONTROL":
            if abs(msg.z) <= 1000:
                self.mc_z_min = min(self.mc_z_min, float(msg.z))
            seen = [self.mc_z_min] if math.isfinite(self.mc_z_min) else []
            sticks = manual_control_sticks(msg.x, msg.y, msg.z, msg.r,
                                           manual_control_z_range(seen))
            values = {axis: (float(v), label) for axis, (v, label) in sticks.items()}
        else:
            values = {}
            for axis in AXES:
                ch, _ = rc_stick_channel(axis, self.params, self.vehicle_type)
                f = f"chan{ch}_raw"
                raw = getattr(msg, f, None)
                if raw is None or (typ == "RC_CHANNELS_OVERRIDE" and raw in (0, 65535)):
                    continue  # 0 / UINT16_MAX: this channel is not overridden
                values[axis] = (float(rc_stick(raw, ch, axis, self.params)),
                                f"{typ}.{f} (RC{ch})")
        for axis, (u, label) in values.items():
            if math.isfinite(u):
                self.sticks[axis] = u
                self._record(f"stick:{axis}", t, u, label)

    def _attitude(self, msg, t: float) -> dict[str, float]:
        ys = {}
        for name, f in ATTITUDE_RESPONSES.items():  # the body rates too (rate modes, ACRO)
            v, label = attitude_response(name, getattr(msg, f))
            self._record(name, t, float(v), label)
            ys[name] = float(v)
        ys["roll"] = self.roll_unwrap(ys["roll"])
        self.yaw = float(msg.yaw)
        self._record("yaw", t, self.yaw, "ATTITUDE.yaw")
        return ys

    def _position(self, msg, typ: str, t: float) -> dict[str, float]:
        ys = {}
        for name in ("altitude", "climb_rate"):
            if self._take(name, typ):
                f = POSITION_FIELDS[typ][name][0]
                v, label = position_response(typ, name, getattr(msg, f))
                self._record(name, t, float(v), label)
                ys[name] = float(v)
        if typ in VELOCITY_MESSAGES and self._take("velocity", typ):
            fn, fe = POSITION_FIELDS[typ]["vn"][0], POSITION_FIELDS[typ]["ve"][0]
            vn = float(position_response(typ, "vn", getattr(msg, fn))[0])
            ve = float(position_response(typ, "ve", getattr(msg, fe))[0])
            if math.isfinite(vn) and math.isfinite(ve):  # a row the batch path keeps
                self._record("vn", t, vn, velocity_label(typ))
                self._record("ve", t, ve, velocity_label(typ))
            if self.yaw is not None:
                fwd, right = heading_rotation(vn, ve, self.yaw)
                ys["vx"], ys["vy"] = float(fwd), float(right)
        return ys

    def stick_source(self, axis: str) -> str | None:
        """Where the axis' stick comes from now ("RC_CHANNELS.chan1_raw (RC1)", ...)."""
        b = self.buf.get(f"stick:{axis}")
        return None if b is None else b.source

    # -- read-outs --------------------------------------------------------------------------
    def series(self, name: str) -> tuple[Series, Series] | None:
        """(stick, response) of a channel as logged so far (the stick with its own sign, as
        mavid.channels' adapters give it), or None when either is missing."""
        axis, _, resp, _ = SPEC[name]
        sb = self.buf.get(f"stick:{axis}")
        if sb is None:
            return None
        if resp in ("vx", "vy"):
            if "vn" not in self.buf or "yaw" not in self.buf:
                return None
            vn, ve, yaw = self.buf["vn"], self.buf["ve"], self.buf["yaw"]
            fr = heading_frame(np.asarray(vn.t, float), vn.v, ve.v, yaw.series(), vn.source)
            if fr is None:
                return None
            y = fr[0] if resp == "vx" else fr[1]
        else:
            rb = self.buf.get(resp)
            if rb is None:
                return None
            y = rb.series()
        return sb.series(), y

    def channel(self, name: str, segment_kw: dict | None = None,
                since: float | None = None) -> Channel | None:
        """The channel as `mavid analyze` would build it from the samples received so far
        (mavid.channels.channel_from), or from those at or after `since` [s]; raises
        ChannelError like it."""
        s = self.series(name)
        if s is None:
            return None
        armed = self.buf["armed"].series() if "armed" in self.buf else None
        if since is not None:  # the arming state is held: all of it, for the window's start
            s = (_after(s[0], since), _after(s[1], since))
        return channel_from(name, s[0], s[1], armed=armed, segment_kw=segment_kw)


def _after(s: Series, since: float) -> Series:
    """The samples of s at or after since [s]."""
    keep = s.t >= since
    return Series(s.t[keep], s.v[keep], s.source, s.vehicle_clock)
