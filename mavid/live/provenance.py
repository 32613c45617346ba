"""Whose message is it: the vehicle's autopilot, a command aimed at it, or somebody else.

A real link carries more than one talker: other vehicles, a second ground station, the
vehicle's own camera, gimbal or companion computer (each with its own component id and often its
own boot clock), and junk. Rules (the same vehicle rule as `analyze`'s pick_sysid):

* The vehicle is the first system whose HEARTBEAT comes from a real autopilot (autopilot !=
  MAV_AUTOPILOT_INVALID, type != GCS), or the `--sysid` asked for; its autopilot component is
  the component that sent that heartbeat.
* Only that component's messages feed estimates, events and the reboot logic (VEHICLE).
* A message carrying a target (COMMAND_LONG/INT, MANUAL_CONTROL, RC_CHANNELS_OVERRIDE, ...)
  counts only when its target system is the vehicle (FOR_VEHICLE); the stick messages among them
  are taken from the first sender only (one pilot).
* A payload release counts only when the vehicle's autopilot acknowledges it (an accepted
  COMMAND_ACK) or announces it (STATUSTEXT); a release command aimed at the vehicle is only a
  candidate that dates the release when its acknowledgement follows (ReleaseRule).
* Everybody else is IGNORED and listed in the status (seen, ignored, role).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mav

from mavid.drop import is_release
from mavid.logs.events import mav_cmd_names, text_of
from mavid.logs.flightlog import LogEvent
from mavid.logs.vehicle import is_vehicle_heartbeat

MAV_RESULT_ACCEPTED = 0
VEHICLE, FOR_VEHICLE, IGNORED = "vehicle", "for_vehicle", "ignored"
#: Messages whose target system is in a field other than target_system.
TARGET_FIELD = {"MANUAL_CONTROL": "target"}
#: s a targeted release command waits for the vehicle's acknowledgement.
ACK_WINDOW = 5.0


def target_of(msg) -> int | None:
    """The target system a message names, or None when it names none."""
    v = getattr(msg, TARGET_FIELD.get(msg.get_type(), "target_system"), None)
    return v if isinstance(v, int) else None


def _type_name(t: int) -> str:
    e = mav.enums.get("MAV_TYPE", {}).get(t)
    return e.name.removeprefix("MAV_TYPE_").lower() if e is not None else f"type {t}"


@dataclass
class Talker:
    """One (system, component) seen on the link."""

    sysid: int
    compid: int
    role: str = "unknown"  # from its HEARTBEAT: "vehicle autopilot", "gcs", "camera", ...
    seen: int = 0
    used: int = 0  # messages that fed the session (vehicle, or aimed at it)
    reboots: int = 0

    @property
    def ignored(self) -> int:
        return self.seen - self.used

    def to_dict(self) -> dict:
        return {"sysid": self.sysid, "compid": self.compid, "role": self.role,
                "seen": self.seen, "used": self.used, "ignored": self.ignored,
                "reboots": self.reboots}


class Provenance:
    """Classifies every message (VEHICLE, FOR_VEHICLE, IGNORED) and keeps the talker list."""

    def __init__(self, sysid: int | None = None):
        self.requested = sysid
        self.sysid = sysid
        self.compid: int | None = None
        self.talkers: dict[tuple[int, int], Talker] = {}
        self._stick_sender: dict[str, tuple[int, int]] = {}

    @property
    def chosen(self) -> bool:
        return self.sysid is not None and self.compid is not None

    def talker(self, msg) -> Talker:
        key = (msg.get_srcSystem(), msg.get_srcComponent())
        tk = self.talkers.get(key)
        if tk is None:
            tk = self.talkers[key] = Talker(*key)
        return tk

    def _heartbeat(self, msg, tk: Talker) -> None:
        autopilot = bool(is_vehicle_heartbeat(msg.autopilot, msg.type))
        if autopilot and self.sysid is None:
            self.sysid = tk.sysid
        if autopilot and tk.sysid == self.sysid and self.compid is None:
            self.compid = tk.compid
        if (tk.sysid, tk.compid) == (self.sysid, self.compid):
            tk.role = f"vehicle autopilot ({_type_name(msg.type)})"
        elif autopilot:
            tk.role = f"other autopilot ({_type_name(msg.type)})"
        else:
            tk.role = _type_name(msg.type)

    def classify(self, msg) -> str:
        """VEHICLE, FOR_VEHICLE or IGNORED; counts the message in its talker's row."""
        tk = self.talker(msg)
        tk.seen += 1
        typ = msg.get_type()
        if typ == "HEARTBEAT":
            self._heartbeat(msg, tk)
        if not self.chosen:
            return IGNORED
        if (tk.sysid, tk.compid) == (self.sysid, self.compid):
            verdict = VEHICLE
        elif target_of(msg) == self.sysid:
            verdict = FOR_VEHICLE
            if typ in ("MANUAL_CONTROL", "RC_CHANNELS_OVERRIDE"):
                first = self._stick_sender.setdefault(typ, (tk.sysid, tk.compid))
                verdict = FOR_VEHICLE if first == (tk.sysid, tk.compid) else IGNORED
        else:
            verdict = IGNORED
        if verdict != IGNORED:
            tk.used += 1
        return verdict

    def others(self) -> list[dict]:
        """Every talker except the vehicle's autopilot (for the status)."""
        return [tk.to_dict() for key, tk in sorted(self.talkers.items())
                if key != (self.sysid, self.compid)]

    def summary(self) -> str:
        """One status-line phrase: 'vehicle 1/1; also 2/1 (ignored 340), 254/190 (...)'."""
        if not self.chosen:
            return "no vehicle heartbeat yet" if self.requested is None else \
                f"waiting for a heartbeat from system {self.requested}"
        rest = ", ".join(f"{o['sysid']}/{o['compid']} {o['role']} ({o['ignored']} ignored)"
                         for o in self.others())
        return f"vehicle {self.sysid}/{self.compid}" + (f"; also {rest}" if rest else "")


def message_event(msg, t: float = math.nan) -> LogEvent | None:
    """A release-relevant message as the LogEvent a tlog gives (mavid.logs.telemetry), so one
    rule (mavid.drop.is_release) reads both."""
    typ = msg.get_type()
    kind = {"COMMAND_LONG": "command", "COMMAND_INT": "command", "COMMAND_ACK": "command_ack",
            "STATUSTEXT": "statustext"}.get(typ)
    if kind is None:
        return None
    if kind == "statustext":
        return LogEvent(t, kind, text_of(msg.text), {"severity": int(msg.severity)})
    data = {k: v for k, v in msg.to_dict().items() if isinstance(v, int | float)}
    data["srcsys"] = msg.get_srcSystem()
    return LogEvent(t, kind, mav_cmd_names().get(int(msg.command), str(msg.command)), data)


@dataclass
class Release:
    """A release the vehicle confirmed: t [s, vehicle boot clock] and what said so."""

    t: float
    detail: str


class ReleaseRule:
    """Targeted release commands wait for the vehicle's word; acks and texts decide."""

    def __init__(self) -> None:
        self.pending: tuple[float, int, str] | None = None  # (t, command id, why)
        self.servos: set[int] = set()  # payload servos (from SERVOn_FUNCTION / SIM_PLD_SERVO)

    def feed(self, verdict: str, msg, t: float) -> Release | None:
        """A release decided by this message (t: the vehicle's latest boot time [s])."""
        if verdict == IGNORED or not math.isfinite(t):
            return None
        ev = message_event(msg, t)
        if ev is None:
            return None
        if self.pending is not None and t - self.pending[0] > ACK_WINDOW:
            self.pending = None
        if verdict == FOR_VEHICLE:
            why = is_release(ev, self.servos) if ev.kind == "command" else None
            if why is not None:
                self.pending = (t, int(msg.command), why)
            return None
        if ev.kind == "command":  # the vehicle commanding someone else
            return None
        if ev.kind == "command_ack" and self.pending is not None \
                and msg.command == self.pending[1]:
            t_cmd, _, why = self.pending
            self.pending = None
            if msg.result == MAV_RESULT_ACCEPTED:
                return Release(t_cmd, f"{why} (accepted by the vehicle)")
            return None
        why = is_release(ev, self.servos)
        if why is None:
            return None
        if self.pending is not None:  # announced: date it by the command it answers
            t_cmd, _, cmd = self.pending
            self.pending = None
            return Release(t_cmd, f"{cmd}, {why}")
        return Release(t, why)
