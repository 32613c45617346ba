"""Live session: MAVLink messages -> per-channel (t, u, y) samples -> streaming estimators and
drop detection -> the drop report.

    session = LiveSession()
    for msg in messages:             # pymavlink messages, any order, losses allowed
        for note in session.handle(msg):
            ...                      # "drop", "reboot" notices
    session.rows(); session.final_report()

Channels follow mavid.channels (names, units, stick normalisation with RCn_MIN/TRIM/MAX and
RCMAP_* from PARAM_VALUE when they arrived, else 1000/1500/2000 µs): roll/pitch [deg] and
yaw_rate [deg/s] from ATTITUDE, altitude [m] and climb_rate [m/s] from GLOBAL_POSITION_INT
(else LOCAL_POSITION_NED, else VFR_HUD), vx/vy [m/s] heading frame from LOCAL_POSITION_NED (else
GLOBAL_POSITION_INT) and ATTITUDE.yaw. Time is the vehicle's time_boot_ms [s]; messages without
it (VFR_HUD, MANUAL_CONTROL) take the latest vehicle time. The boot clock going back more than
1 s is a reboot: estimators and buffers restart (a drop report already made is kept).

Drop: a COMMAND_LONG/COMMAND_INT or accepted COMMAND_ACK of MAV_CMD_DO_GRIPPER (release) or a
release STATUSTEXT on the link gives the time; otherwise an online alarm
(mavid.detect.OnlineChangeDetector) triggers the offline search over the buffered samples
(mavid.drop.detect_drop), which confirms it and places it.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from mavid.channels import CHANNELS, SPEC, Series, build_channel, calibrate_pwm
from mavid.detect import DetectorConfig, OnlineChangeDetector
from mavid.drop import MAV_CMD_DO_GRIPPER, RELEASE_TEXT, analyse_drop, detect_drop
from mavid.errors import ChannelError
from mavid.online import OnlineConfig, OnlineEstimator

MAV_AUTOPILOT_INVALID = 8
MAV_TYPE_GCS = 6
#: SVF bandwidth [rad/s] per channel (near 1/T of a small multicopter).
BANDWIDTH = {"roll": 4.0, "pitch": 4.0, "yaw_rate": 6.0, "altitude": 1.2, "climb_rate": 1.5,
             "vx": 1.3, "vy": 1.3}
ALT_SOURCES = ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED", "VFR_HUD")
VEL_SOURCES = ("LOCAL_POSITION_NED", "GLOBAL_POSITION_INT")
CONFIRM_EVERY = 5.0  # s between offline confirmations of online alarms


@dataclass
class Buffer:
    """Every sample of one signal (for the batch drop report): t [s boot], value."""

    t: list[float] = field(default_factory=list)
    v: list[float] = field(default_factory=list)

    def add(self, t: float, v: float) -> None:
        if not self.t or t > self.t[-1]:
            self.t.append(t)
            self.v.append(v)

    def series(self, source: str) -> Series:
        return Series(np.asarray(self.t), np.asarray(self.v), source)


class LiveExtractor:
    """MAVLink messages -> (channel, t [s], u, y) samples on the vehicle clock."""

    def __init__(self) -> None:
        self.sysid: int | None = None
        self.params: dict[str, float] = {}
        self.reset()

    def reset(self) -> None:
        self.t_boot = math.nan  # latest vehicle time [s]
        self.sticks: dict[str, float] = {}
        self.stick_src: str | None = None
        self.yaw: float | None = None
        self.roll_prev: float | None = None
        self.src: dict[str, str] = {}
        self.stick_buf: dict[str, Buffer] = {}

    def _axis_channel(self, axis: str) -> int:
        defaults = {"roll": 1, "pitch": 2, "throttle": 3, "yaw": 4}
        v = self.params.get("RCMAP_" + axis.upper())
        return int(v) if v is not None and v >= 1 else defaults[axis]

    def vehicle(self, msg) -> bool:
        """True when msg comes from the vehicle (locks the sysid on its first HEARTBEAT)."""
        src = msg.get_srcSystem()
        if msg.get_type() == "HEARTBEAT" and self.sysid is None:
            if msg.autopilot != MAV_AUTOPILOT_INVALID and msg.type != MAV_TYPE_GCS:
                self.sysid = src
        return self.sysid is not None and src == self.sysid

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

    def _stick(self, axis: str, value: float, t: float, src: str) -> None:
        if not math.isfinite(value):
            return
        self.sticks[axis] = value
        self.stick_src = src
        self.stick_buf.setdefault(axis, Buffer()).add(t, value)

    def feed(self, msg) -> list[tuple[str, float, float, float]]:
        """Samples produced by one message of the vehicle (call clock() first)."""
        typ = msg.get_type()
        t = self.t_boot
        out: list[tuple[str, float, float, float]] = []
        if typ == "PARAM_VALUE":
            name = msg.param_id.rstrip("\x00") if isinstance(msg.param_id, str) else ""
            self.params[name] = float(msg.param_value)
            return out
        if not math.isfinite(t):
            return out
        if typ == "RC_CHANNELS" or (typ == "RC_CHANNELS_RAW" and self.stick_src != "RC_CHANNELS"):
            for axis in ("roll", "pitch", "throttle", "yaw"):
                ch = self._axis_channel(axis)
                raw = getattr(msg, f"chan{ch}_raw", None)
                if raw is not None:
                    u = float(calibrate_pwm(np.array([raw], float), ch, axis, self.params)[0])
                    self._stick(axis, u, t, typ)
            return out
        if typ == "ATTITUDE":
            roll = math.degrees(msg.roll)
            if self.roll_prev is not None:  # continuous through +-180 deg
                roll = self.roll_prev + ((roll - self.roll_prev + 180.0) % 360.0 - 180.0)
            self.roll_prev = roll
            self.yaw = msg.yaw
            ys = {"roll": roll, "pitch": math.degrees(msg.pitch),
                  "yaw_rate": math.degrees(msg.yawspeed)}
        elif typ in ALT_SOURCES:
            ys = {}
            if typ == "GLOBAL_POSITION_INT":
                alt, climb = msg.relative_alt * 1e-3, -msg.vz * 1e-2
                vn, ve = msg.vx * 1e-2, msg.vy * 1e-2
            elif typ == "LOCAL_POSITION_NED":
                alt, climb, vn, ve = -msg.z, -msg.vz, msg.vx, msg.vy
            else:
                alt, climb, vn, ve = msg.alt, msg.climb, None, None
            for name, v in (("altitude", alt), ("climb_rate", climb)):
                if self.src.setdefault(name, typ) == typ:
                    ys[name] = v
            if vn is not None and self.yaw is not None and \
                    self.src.setdefault("vx", typ) == typ:
                c, s = math.cos(self.yaw), math.sin(self.yaw)
                ys["vx"] = vn * c + ve * s
                ys["vy"] = -vn * s + ve * c
        else:
            return out
        for name, y in ys.items():
            axis, sign, _, _ = SPEC[name]
            u = self.sticks.get(axis)
            if u is not None and math.isfinite(y):
                out.append((name, t, sign * u, float(y)))
        return out


@dataclass
class ChannelState:
    """One channel's estimator, detector and sample buffers."""

    name: str
    est: OnlineEstimator
    det: OnlineChangeDetector
    u: Buffer = field(default_factory=Buffer)
    y: Buffer = field(default_factory=Buffer)
    n: int = 0


class LiveSession:
    """Everything a live connection keeps (see module docstring)."""

    def __init__(self, forgetting_time: float = 20.0, detect: bool = True,
                 threshold: float | None = None):
        self.forgetting_time = forgetting_time
        self.detect = detect
        self.threshold = threshold
        self.x = LiveExtractor()
        self.reports: list[dict] = []
        self.notices: list[str] = []
        self.n_messages = 0
        self.n_reboots = 0
        self._new_boot()

    def _new_boot(self) -> None:
        self.x.reset()
        self.channels: dict[str, ChannelState] = {}
        self.drop_t: float | None = None
        self.drop_source = ""
        self.drop_detail = ""
        self._last_confirm = -math.inf
        self._pending_alarm = False

    def _state(self, name: str) -> ChannelState:
        st = self.channels.get(name)
        if st is None:
            lam = BANDWIDTH[name]
            est = OnlineEstimator(OnlineConfig(bandwidth=lam,
                                               forgetting_time=self.forgetting_time))
            det = OnlineChangeDetector(DetectorConfig(bandwidth=lam))
            st = self.channels[name] = ChannelState(name, est, det)
        return st

    # -- messages ---------------------------------------------------------------------------
    def handle(self, msg) -> list[str]:
        """Process one pymavlink message; returns notices ('drop', 'reboot')."""
        if msg is None or msg.get_type() == "BAD_DATA":
            return []
        self.n_messages += 1
        notes: list[str] = []
        ev = self._release_event(msg)
        if not self.x.vehicle(msg):
            if ev and self.drop_t is None and math.isfinite(self.x.t_boot):
                self._set_drop(self.x.t_boot, "event", ev, notes)
            return notes
        if not self.x.clock(msg):
            self.n_reboots += 1
            if self.drop_t is not None:
                self.reports.append(self.report(final=True) or {})
            self._new_boot()
            self.x.clock(msg)
            notes.append("reboot")
        if ev and self.drop_t is None and math.isfinite(self.x.t_boot):
            self._set_drop(self.x.t_boot, "event", ev, notes)
        for name, t, u, y in self.x.feed(msg):
            st = self._state(name)
            st.est.update(t, u, y)
            st.u.add(t, u)
            st.y.add(t, y)
            st.n += 1
            if self.detect and self.drop_t is None and st.det.update(t, u, y) is not None:
                self._pending_alarm = True
        if self._pending_alarm and self.drop_t is None and \
                self.x.t_boot - self._last_confirm >= CONFIRM_EVERY:
            self._confirm(notes)
        return notes

    def _release_event(self, msg) -> str | None:
        typ = msg.get_type()
        if typ in ("COMMAND_LONG", "COMMAND_INT") and msg.command == MAV_CMD_DO_GRIPPER \
                and int(msg.param2) == 0:
            return f"{typ} MAV_CMD_DO_GRIPPER release"
        if typ == "COMMAND_ACK" and msg.command == MAV_CMD_DO_GRIPPER and msg.result == 0:
            return "COMMAND_ACK of MAV_CMD_DO_GRIPPER (accepted)"
        if typ == "STATUSTEXT":
            text = msg.text.rstrip("\x00") if isinstance(msg.text, str) else ""
            if RELEASE_TEXT.search(text):
                return f'STATUSTEXT "{text}"'
        return None

    def _set_drop(self, t: float, source: str, detail: str, notes: list[str]) -> None:
        self.drop_t, self.drop_source, self.drop_detail = t, source, detail
        notes.append("drop")

    def _confirm(self, notes: list[str]) -> None:
        """An online alarm: search the buffers offline and accept a confirmed change."""
        self._last_confirm = self.x.t_boot
        self._pending_alarm = False
        chans = self.channel_data()
        kw = {} if self.threshold is None else {"threshold": self.threshold}
        det = detect_drop(chans, **kw)
        if det.detected:
            self._set_drop(det.t, "detected", f"change of dynamics detected (joint likelihood "
                           f"ratio {det.stat:.0f} > {det.threshold:.0f})", notes)
            self._detection = det

    # -- read-outs --------------------------------------------------------------------------
    def channel_data(self) -> dict[str, object]:
        """The buffers as mavid.channels.Channel objects (uniform grid, segments)."""
        out: dict[str, object] = {}
        for name, st in self.channels.items():
            if len(st.y.t) < 20:
                continue
            unit = SPEC[name][3]
            try:
                out[name] = build_channel(name, st.u.series("stick"),
                                          st.y.series(self.x.src.get(name, "ATTITUDE")), unit)
            except ChannelError as exc:
                out[name] = exc
        return out

    def rows(self) -> list[dict]:
        """Current estimate of every channel (OnlineEstimate.to_dict() plus name, samples)."""
        out = []
        for name in CHANNELS:
            st = self.channels.get(name)
            if st is None:
                continue
            d = st.est.estimate().to_dict()
            d.update(name=name, samples=st.n)
            out.append(d)
        return out

    def report(self, final: bool = False) -> dict | None:
        """The drop report now (None before any drop); post values use what has arrived."""
        if self.drop_t is None:
            return None
        chans = self.channel_data()
        a = analyse_drop(None, chans, t_drop=self.drop_t)
        if a is None:
            return None
        d = a.to_dict()
        d["source"] = self.drop_source
        d["detail"] = self.drop_detail
        d["clock"] = "vehicle time since boot [s]"
        d["final"] = final
        return d

    def final_report(self) -> dict:
        """Everything at the end: estimates, drop reports (one per boot with a drop)."""
        reports = [r for r in self.reports if r]
        last = self.report(final=True)
        if last:
            reports.append(last)
        return {"messages": self.n_messages, "reboots": self.n_reboots,
                "channels": self.rows(), "drop": reports[-1] if reports else None,
                "drops": reports}


def tlog_record(msg, now: float | None = None) -> bytes:
    """8-byte big-endian µs wall-clock timestamp + the raw packet, as ground stations log."""
    now = time.time() if now is None else now
    return int(now * 1e6).to_bytes(8, "big") + bytes(msg.get_msgbuf())

