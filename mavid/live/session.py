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
from collections import deque
from dataclasses import dataclass

from mavid.channels import CHANNELS
from mavid.detect import DetectorConfig, OnlineChangeDetector
from mavid.drop import analyse_drop, detect_drop, is_release, payload_servos
from mavid.errors import ChannelError
from mavid.live.extract import LiveExtractor
from mavid.logs.events import mav_cmd_names, text_of
from mavid.logs.flightlog import LogEvent
from mavid.online import OnlineConfig, OnlineEstimator

#: SVF bandwidth [rad/s] per channel (near 1/T of a small multicopter).
BANDWIDTH = {"roll": 4.0, "pitch": 4.0, "yaw_rate": 6.0, "altitude": 1.2, "climb_rate": 1.5,
             "vx": 1.3, "vy": 1.3}
CONFIRM_EVERY = 5.0  # s between offline confirmations of online alarms
MIN_SAMPLES = 20  # samples of a channel before it goes into a drop report
PRELOCK = 5000  # messages kept from before the vehicle's first HEARTBEAT


def message_event(msg) -> LogEvent | None:
    """A release-relevant message as the LogEvent a tlog gives (mavid.logs.telemetry), so one
    rule (mavid.drop.is_release) reads both; t is left NaN."""
    typ = msg.get_type()
    kind = {"COMMAND_LONG": "command", "COMMAND_INT": "command", "COMMAND_ACK": "command_ack",
            "STATUSTEXT": "statustext"}.get(typ)
    if kind is None:
        return None
    if kind == "statustext":
        return LogEvent(math.nan, kind, text_of(msg.text), {"severity": int(msg.severity)})
    data = {k: v for k, v in msg.to_dict().items() if isinstance(v, int | float)}
    data["srcsys"] = msg.get_srcSystem()
    return LogEvent(math.nan, kind, mav_cmd_names().get(int(msg.command), str(msg.command)),
                    data)


@dataclass
class ChannelState:
    """One channel's estimator and detector (the samples are kept by the extractor)."""

    name: str
    est: OnlineEstimator
    det: OnlineChangeDetector
    n: int = 0


class LiveSession:
    """Everything a live connection keeps (see module docstring)."""

    def __init__(self, forgetting_time: float = 20.0, detect: bool = True,
                 threshold: float | None = None, extractor: LiveExtractor | None = None):
        self.forgetting_time = forgetting_time
        self.detect = detect
        self.threshold = threshold
        self.x = extractor if extractor is not None else LiveExtractor()
        self.reports: list[dict] = []
        self.notices: list[str] = []
        self.n_messages = 0
        self.n_reboots = 0
        self._prelock: deque = deque(maxlen=PRELOCK)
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
        if self.x.sysid is None:
            # before the vehicle's first HEARTBEAT nobody is known to be the vehicle: keep the
            # messages, and take the vehicle's own once its sysid is locked (a tlog starts with
            # its parameters and the first samples before a heartbeat)
            if not self.x.vehicle(msg):
                self._prelock.append(msg)
                return notes
            early, self._prelock = self._prelock, deque(maxlen=PRELOCK)
            for m in early:
                self._process(m, notes)
        self._process(msg, notes)
        return notes

    def _process(self, msg, notes: list[str]) -> None:
        ev = self._release_event(msg)
        if not self.x.vehicle(msg):
            if ev and self.drop_t is None and math.isfinite(self.x.t_boot):
                self._set_drop(self.x.t_boot, "event", ev, notes)
            return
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
            st.n += 1
            if self.detect and self.drop_t is None and st.det.update(t, u, y) is not None:
                self._pending_alarm = True
        if self._pending_alarm and self.drop_t is None and \
                self.x.t_boot - self._last_confirm >= CONFIRM_EVERY:
            self._confirm(notes)

    def _release_event(self, msg) -> str | None:
        ev = message_event(msg)
        return None if ev is None else is_release(ev, payload_servos(self.x.params))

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

    # -- read-outs --------------------------------------------------------------------------
    def channel_data(self) -> dict[str, object]:
        """Every channel with enough samples as mavid.channels.Channel (built as `mavid
        analyze` builds it, from the samples received), or the ChannelError why not."""
        out: dict[str, object] = {}
        for name, st in self.channels.items():
            if st.n < MIN_SAMPLES:
                continue
            try:
                ch = self.x.channel(name)
            except ChannelError as exc:
                out[name] = exc
                continue
            if ch is not None:
                out[name] = ch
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

