"""Live session: MAVLink messages -> per-channel (t, u, y) samples -> streaming estimators and
drop detection -> the drop report.

    session = LiveSession()          # or LiveSession(sysid=N)
    for msg in messages:             # pymavlink messages, any order, losses allowed
        for ev in session.handle(msg, wall=time.monotonic()):
            ...                      # {"event": "drop" | "reboot", ...}
    session.rows(); session.final_report()

Channels follow mavid.channels (names, units, stick normalisation with RCn_MIN/TRIM/MAX and
RCMAP_* from PARAM_VALUE when they arrived, else 1000/1500/2000 µs): roll/pitch [deg] and
yaw_rate [deg/s] from ATTITUDE, altitude [m] and climb_rate [m/s] from GLOBAL_POSITION_INT
(else LOCAL_POSITION_NED, else VFR_HUD), vx/vy [m/s] heading frame from LOCAL_POSITION_NED (else
GLOBAL_POSITION_INT) and ATTITUDE.yaw. Sticks per axis from RC_CHANNELS (else RC_CHANNELS_RAW)
of the vehicle, or MANUAL_CONTROL / RC_CHANNELS_OVERRIDE aimed at it (a GCS joystick), chosen as
analyze chooses: a source that moves, the vehicle's own unless a GCS one is more than twice as
fast. Time is the vehicle's time_boot_ms [s]; messages without it (VFR_HUD, MANUAL_CONTROL) take
the latest vehicle time.

Whose message counts is mavid.link_provenance's rule (the chosen vehicle's autopilot component,
commands aimed at it); reboots are mavid.link_reboot's per-component decision (robust to stale
frames): estimators and buffers restart, a drop report already made is kept. Estimates carry
analyze's trust rules (mavid.identify.outcome.parameter_warnings).

Drop: a release the vehicle confirms (accepted COMMAND_ACK of a release command aimed at it,
dated by the command, or a release STATUSTEXT from it) gives the time; otherwise an online alarm
(mavid.detect.OnlineChangeDetector) triggers the offline search over the buffered samples
(mavid.drop.detect_drop), which confirms it and places it.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from mavid.channels import CHANNELS, SPEC, Series, _rc_defaults, build_channel, calibrate_pwm
from mavid.detect import DetectorConfig, OnlineChangeDetector
from mavid.drop import _payload_servos as payload_servos
from mavid.drop import analyse_drop, detect_drop
from mavid.errors import ChannelError
from mavid.identify.outcome import parameter_warnings
from mavid.link_provenance import FOR_VEHICLE, IGNORED, VEHICLE, Provenance, ReleaseRule
from mavid.link_reboot import REBOOT, STALE, RebootDetector
from mavid.online import NOT_IDENTIFIABLE, OnlineConfig, OnlineEstimator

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


#: Stick sources in preference order: (message, on the vehicle's clock).
STICK_SOURCES = (("RC_CHANNELS", True), ("RC_CHANNELS_RAW", True), ("MANUAL_CONTROL", False),
                 ("RC_CHANNELS_OVERRIDE", False))
AXES = ("roll", "pitch", "throttle", "yaw")


@dataclass
class StickSource:
    """One source of one axis: running mean/variance (does it move?) and rate [Hz]."""

    n: int = 0
    mean: float = 0.0
    m2: float = 0.0
    t_first: float = math.nan
    t_last: float = math.nan
    value: float = math.nan

    def add(self, t: float, v: float) -> None:
        self.n += 1
        d = v - self.mean
        self.mean += d / self.n
        self.m2 += d * (v - self.mean)
        if self.n == 1:
            self.t_first = t
        self.t_last, self.value = t, v

    @property
    def active(self) -> bool:  # as mavid.channels.Series.active: std > 1e-3
        return self.n > 1 and self.m2 / self.n > 1e-6

    @property
    def rate(self) -> float:
        span = self.t_last - self.t_first
        return (self.n - 1) / span if self.n > 1 and span > 0 else 0.0


def manual_control_axes(msg, zscale: tuple[float, float]) -> dict[str, float]:
    """MANUAL_CONTROL -> sticks -1..1 as mavid.channels maps it (y roll, -x pitch, r yaw,
    z throttle about zscale = (offset, scale)); |value| > 1000 (INT16_MAX) marks an unused axis."""
    def ax(v: float, scale: float = 1000.0, off: float = 0.0) -> float:
        return math.nan if abs(v) > 1000 else max(-1.0, min(1.0, (v - off) / scale))

    return {"roll": ax(msg.y), "pitch": -ax(msg.x), "yaw": ax(msg.r),
            "throttle": ax(msg.z, zscale[1], zscale[0])}


class LiveExtractor:
    """MAVLink messages -> (channel, t [s], u, y) samples on the vehicle clock."""

    def __init__(self) -> None:
        self.params: dict[str, float] = {}
        self.vehicle_type: int | None = None
        self.reset()

    def reset(self) -> None:
        self.t_boot = math.nan  # latest vehicle time [s]
        self.sticks: dict[str, float] = {}
        self.stick_src: dict[str, str] = {}  # axis -> chosen source ("MANUAL_CONTROL.y", ...)
        self.sources: dict[tuple[str, str], StickSource] = {}  # (axis, message) -> stats
        self.yaw: float | None = None
        self.roll_prev: float | None = None
        self.src: dict[str, str] = {}
        self.stick_buf: dict[str, Buffer] = {}
        self._mc_zscale = (500.0, 500.0)  # ArduPilot's z 0..1000, 500 neutral (until z < 0)

    def advance(self, t: float) -> None:
        """The vehicle's clock [s] moved to t (ignored when behind)."""
        if not math.isfinite(self.t_boot) or t > self.t_boot:
            self.t_boot = t

    def _axis_channel(self, axis: str) -> int:
        v = self.params.get("RCMAP_" + axis.upper())
        return int(v) if v is not None and v >= 1 else _rc_defaults(self.vehicle_type)[axis]

    def _choose(self, axis: str) -> str | None:
        """analyze's choice, online: a source that moves (else any), the vehicle's own unless
        one timed by arrival is more than twice as fast."""
        cands = [(m, vc, self.sources[(axis, m)]) for m, vc in STICK_SOURCES
                 if (axis, m) in self.sources]
        pool = [c for c in cands if c[2].active] or cands
        if not pool:
            return None
        vc = max((c for c in pool if c[1]), key=lambda c: c[2].rate, default=None)
        arr = max((c for c in pool if not c[1]), key=lambda c: c[2].rate, default=None)
        if vc is None or (arr is not None and arr[2].rate > 2.0 * vc[2].rate):
            return arr[0]
        return vc[0]

    def _stick(self, axis: str, value: float, t: float, src: str, label: str) -> None:
        if not math.isfinite(value):
            return
        self.sources.setdefault((axis, src), StickSource()).add(t, value)
        if self._choose(axis) != src:
            return
        self.sticks[axis] = value
        self.stick_src[axis] = label
        self.stick_buf.setdefault(axis, Buffer()).add(t, value)

    def _sticks(self, msg, typ: str, t: float) -> None:
        if typ == "MANUAL_CONTROL":
            if msg.z < 0 and abs(msg.z) <= 1000:
                self._mc_zscale = (0.0, 1000.0)  # the spec's -1000..1000
            label = {"roll": "MANUAL_CONTROL.y", "pitch": "-MANUAL_CONTROL.x",
                     "yaw": "MANUAL_CONTROL.r", "throttle": "MANUAL_CONTROL.z"}
            for axis, u in manual_control_axes(msg, self._mc_zscale).items():
                self._stick(axis, u, t, typ, label[axis])
            return
        for axis in AXES:
            ch = self._axis_channel(axis)
            raw = getattr(msg, f"chan{ch}_raw", None)
            if raw is not None:
                u = float(calibrate_pwm(np.array([raw], float), ch, axis, self.params)[0])
                self._stick(axis, u, t, typ, f"{typ}.chan{ch}_raw")

    def feed(self, msg) -> list[tuple[str, float, float, float]]:
        """Samples produced by one message of (or aimed at) the vehicle (clock advanced)."""
        typ = msg.get_type()
        t = self.t_boot
        out: list[tuple[str, float, float, float]] = []
        if typ == "PARAM_VALUE":
            name = msg.param_id.rstrip("\x00") if isinstance(msg.param_id, str) else ""
            self.params[name] = float(msg.param_value)
            return out
        if not math.isfinite(t):
            return out
        if typ in ("RC_CHANNELS", "RC_CHANNELS_RAW", "MANUAL_CONTROL", "RC_CHANNELS_OVERRIDE"):
            self._sticks(msg, typ, t)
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
    n_excited: int = 0  # samples the estimator took (stick moving, past its warm-up)


class LiveSession:
    """Everything a live connection keeps (see module docstring)."""

    def __init__(self, forgetting_time: float = 20.0, detect: bool = True,
                 threshold: float | None = None, sysid: int | None = None):
        self.forgetting_time = forgetting_time
        self.detect = detect
        self.threshold = threshold
        self.x = LiveExtractor()
        self.prov = Provenance(sysid)
        self.clocks = RebootDetector()
        self.release = ReleaseRule()
        self.reports: list[dict] = []
        self.reboot_events: list[dict] = []
        self.n_messages = 0
        self.n_reboots = 0
        self.n_stale = 0  # vehicle frames from before its current time line (ignored)
        self.last_vehicle_wall: float | None = None  # wall time [s] of its last message
        self._new_boot()

    def _new_boot(self) -> None:
        params = self.x.params
        self.x.reset()
        self.x.params = params  # parameters survive a reboot until re-sent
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

    def vehicle(self) -> dict | None:
        """The chosen vehicle {sysid, compid, type} or None before its first heartbeat."""
        if not self.prov.chosen:
            return None
        return {"sysid": self.prov.sysid, "compid": self.prov.compid,
                "type": self.x.vehicle_type}

    # -- messages ---------------------------------------------------------------------------
    def handle(self, msg, wall: float | None = None) -> list[dict]:
        """Process one pymavlink message received at wall [s, monotonic; default now]; returns
        events ({"event": "drop", ...}, {"event": "reboot", ...})."""
        if msg is None or msg.get_type() == "BAD_DATA":
            return []
        wall = time.monotonic() if wall is None else wall
        self.n_messages += 1
        verdict = self.prov.classify(msg)
        key = (msg.get_srcSystem(), msg.get_srcComponent())
        typ = msg.get_type()
        if typ == "HEARTBEAT":
            self.clocks.heartbeat(key, msg.system_status)
            if verdict == VEHICLE:
                self.x.vehicle_type = msg.type
        if typ == "PARAM_VALUE" and verdict == VEHICLE:
            self.release.servos = payload_servos(self.x.params)
        tb = getattr(msg, "time_boot_ms", None)
        clock = self.clocks.feed(key, tb * 1e-3, wall) if tb is not None else None
        if clock == REBOOT and verdict != VEHICLE:
            self.prov.talker(msg).reboots += 1  # another component's own clock: listed only
        if verdict == IGNORED:
            return []
        events: list[dict] = []
        if verdict == VEHICLE:
            self.last_vehicle_wall = wall
            if clock == STALE:
                self.n_stale += 1
                return events
            if clock == REBOOT:
                events.append(self._reboot(tb * 1e-3))
            if tb is not None:
                self.x.advance(tb * 1e-3)
        rel = self.release.feed(verdict, msg, self.x.t_boot)
        if rel is not None and self.drop_t is None:
            self._set_drop(rel.t, "event", rel.detail, events)
        if verdict == FOR_VEHICLE and typ not in ("MANUAL_CONTROL", "RC_CHANNELS_OVERRIDE"):
            return events
        for name, t, u, y in self.x.feed(msg):
            st = self._state(name)
            st.est.update(t, u, y)
            st.u.add(t, u)
            st.y.add(t, y)
            st.n += 1
            st.n_excited += not st.est.gated
            if self.detect and self.drop_t is None and st.det.update(t, u, y) is not None:
                self._pending_alarm = True
        if self._pending_alarm and self.drop_t is None and \
                self.x.t_boot - self._last_confirm >= CONFIRM_EVERY:
            self._confirm(events)
        return events

    def _reboot(self, t_new: float) -> dict:
        """The vehicle rebooted: keep its drop report, restart estimators and buffers."""
        self.n_reboots += 1
        t_old = self.x.t_boot
        if self.drop_t is not None:
            self.reports.append(self.report(final=True) or {})
        self._new_boot()
        ev = {"event": "reboot", "n": self.n_reboots, "sysid": self.prov.sysid,
              "compid": self.prov.compid, "t_before": t_old if math.isfinite(t_old) else None,
              "t_after": t_new}
        self.reboot_events.append(ev)
        return ev

    def _set_drop(self, t: float, source: str, detail: str, events: list[dict]) -> None:
        self.drop_t, self.drop_source, self.drop_detail = t, source, detail
        events.append({"event": "drop", "t": t, "source": source, "detail": detail,
                       "drop": self.report()})

    def _confirm(self, events: list[dict]) -> None:
        """An online alarm: search the buffers offline and accept a confirmed change."""
        self._last_confirm = self.x.t_boot
        self._pending_alarm = False
        chans = self.channel_data()
        kw = {} if self.threshold is None else {"threshold": self.threshold}
        det = detect_drop(chans, **kw)
        if det.detected:
            self._set_drop(det.t, "detected", f"change of dynamics detected (joint likelihood "
                           f"ratio {det.stat:.0f} > {det.threshold:.0f})", events)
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
        """Current estimate of every channel (OnlineEstimate.to_dict() plus name, samples,
        stick source, and analyze's trust verdict: trustworthy, warnings)."""
        out = []
        for name in CHANNELS:
            st = self.channels.get(name)
            if st is None:
                continue
            e = st.est.estimate()
            d = e.to_dict()
            axis = SPEC[name][0]
            d.update(name=name, samples=st.n, stick=self.x.stick_src.get(axis))
            d["warnings"] = warns = [] if e.state == NOT_IDENTIFIABLE else [
                w for w, bad in parameter_warnings(e.T, e.zeta, e.k, e.T_ci, e.zeta_ci, e.k_ci,
                                                   _step(st.y.t)) if bad]
            d["trustworthy"] = e.state != NOT_IDENTIFIABLE and not warns
            if warns and not d["reason"]:
                d["reason"] = "untrustworthy: " + "; ".join(warns)
            elif e.state == NOT_IDENTIFIABLE:
                d["reason"] = f"{d['stick'] or 'no stick'}: {d['reason']}"
                if e.n_eff < st.est.cfg.min_info:
                    d["reason"] += (f" ({st.n_excited} of {st.n} samples excited, "
                                    f"{e.n_eff:.0f} in memory, {st.est.cfg.min_info:.0f} "
                                    "needed)")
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
        return {"messages": self.n_messages, "vehicle": self.vehicle(),
                "reboots": self.n_reboots, "reboot_events": self.reboot_events,
                "stale_frames": self.n_stale, "others": self.prov.others(),
                "channels": self.rows(), "drop": reports[-1] if reports else None,
                "drops": reports}


def _step(t: list[float]) -> float:
    """Median sample step [s] of the last samples of a buffer (NaN for fewer than 2)."""
    tail = t[-50:]
    return float(np.median(np.diff(tail))) if len(tail) > 1 else math.nan


def tlog_record(msg, now: float | None = None) -> bytes:
    """8-byte big-endian µs wall-clock timestamp + the raw packet, as ground stations log."""
    now = time.time() if now is None else now
    return int(now * 1e6).to_bytes(8, "big") + bytes(msg.get_msgbuf())

