"""Log events shared by the formats: MAV_CMD names, command rows as LogEvents, mode names."""

from __future__ import annotations

import contextlib

from mavid.logs.flightlog import LogEvent, MessageTable


def text_of(v) -> str:
    """A MAVLink char[] field as text (NUL-terminated, latin-1 bytes allowed)."""
    if isinstance(v, bytes):
        v = v.decode("latin-1")
    return str(v).split("\0", 1)[0].strip()


def mode_names(mav_type: int) -> dict[int, str]:
    """custom_mode -> name for a MAV_TYPE (pymavlink's ArduPilot tables; {} when unknown)."""
    with contextlib.suppress(Exception):
        from pymavlink import mavutil

        return mavutil.mode_mapping_bynumber(mav_type) or {}
    return {}


def mav_cmd_names() -> dict[int, str]:
    """MAV_CMD id -> name (pymavlink's ardupilotmega dialect, which includes common)."""
    with contextlib.suppress(Exception):
        from pymavlink.dialects.v20 import ardupilotmega as apm

        return {k: v.name for k, v in apm.enums["MAV_CMD"].items()}
    return {}


def command_events(table: MessageTable, id_field: str) -> list[LogEvent]:
    """One 'command' LogEvent per row of a command table (DataFlash CMD, ULog vehicle_command),
    named from MAV_CMD, with the row's scalar fields as data."""
    names = mav_cmd_names()
    out = []
    for i in range(len(table)):
        cid = int(table[id_field][i])
        data = {k: v[i].item() for k, v in table.fields.items() if v.ndim == 1}
        out.append(LogEvent(float(table.t_log[i]), "command", names.get(cid, f"command {cid}"),
                            data))
    return out
