"""Payload drop time from the log: a release command (MAVLink COMMAND_LONG/COMMAND_INT
MAV_CMD_DO_GRIPPER with param2 = 0 (GRIPPER_ACTION_RELEASE), MAV_CMD_DO_SET_SERVO on the payload
servo, their accepted COMMAND_ACK), a STATUSTEXT naming a release/drop, DataFlash CMD / EV
GRIPPER_RELEASE, ULog vehicle_command. One rule (is_release) for logs and live links."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from mavid.logs.flightlog import FlightLog, LogEvent

MAV_CMD_DO_SET_SERVO = 183
MAV_CMD_DO_GRIPPER = 211
GRIPPER_ACTION_RELEASE = 0
EV_GRIPPER_RELEASE = 112  # ArduPilot AP_Logger LogEvent
SERVO_FUNCTION_GRIPPER = 28  # ArduPilot SERVOn_FUNCTION
RELEASE_TEXT = re.compile(r"\b(payload|gripper|cargo)\b.*\b(releas|drop|open)|"
                           r"\b(releas|drop)\w*\b.*\b(payload|cargo)\b", re.I)


@dataclass
class DropEvent:
    """A logged release: t [s since log start], what said so."""

    t: float
    text: str


def _num(d: dict, *keys: str) -> float | None:
    for k in keys:
        if k in d:
            try:
                return float(d[k])
            except (TypeError, ValueError):
                return None
    return None


def payload_servos(params: dict[str, float]) -> set[int]:
    out = {int(v) for k, v in params.items() if k == "SIM_PLD_SERVO"}
    out |= {int(m.group(1)) for k, v in params.items()
            if (m := re.fullmatch(r"SERVO(\d+)_FUNCTION", k)) and v == SERVO_FUNCTION_GRIPPER}
    return out


def _command_id(ev: LogEvent) -> int | None:
    cid = _num(ev.data, "command", "CId")
    if cid is not None:
        return int(cid)
    if ev.text == "MAV_CMD_DO_GRIPPER":
        return MAV_CMD_DO_GRIPPER
    if ev.text == "MAV_CMD_DO_SET_SERVO":
        return MAV_CMD_DO_SET_SERVO
    return None


def is_release(ev: LogEvent, servos: set[int]) -> str | None:
    """Why `ev` is a payload release (a short description), or None."""
    if ev.kind == "command":
        cid = _command_id(ev)
        if cid == MAV_CMD_DO_GRIPPER:
            action = _num(ev.data, "param2", "Prm2")
            if action is None or int(action) == GRIPPER_ACTION_RELEASE:
                return "MAV_CMD_DO_GRIPPER release"
        elif cid == MAV_CMD_DO_SET_SERVO:
            servo = _num(ev.data, "param1", "Prm1")
            if servo is not None and int(servo) in servos:
                return f"MAV_CMD_DO_SET_SERVO on payload servo {int(servo)}"
    elif ev.kind == "command_ack":
        if _command_id(ev) == MAV_CMD_DO_GRIPPER and int(_num(ev.data, "result") or 0) == 0:
            return "COMMAND_ACK of MAV_CMD_DO_GRIPPER (accepted)"
    elif ev.kind == "event":
        if int(_num(ev.data, "id") or -1) == EV_GRIPPER_RELEASE:
            return "EV GRIPPER_RELEASE"
    elif ev.kind == "statustext" and RELEASE_TEXT.search(ev.text or ""):
        return f'STATUSTEXT "{ev.text}"'
    return None


def find_drop_event(log: FlightLog) -> DropEvent | None:
    """The first release the log records (commands win over acks and texts at equal times)."""
    servos = payload_servos(log.params)
    t0 = log.t0
    rank = {"command": 0, "command_ack": 1, "event": 1, "statustext": 2}
    hits = []
    for ev in log.events:
        why = is_release(ev, servos)
        if why is not None and math.isfinite(ev.t):
            hits.append((ev.t - t0, rank.get(ev.kind, 3), why))
    if not hits:
        return None
    t, _, why = min(hits)
    return DropEvent(float(t), why)
