"""PX4 ULog (.ulg) reader on top of pyulog.

Every topic instance becomes a MessageTable named after the topic (instance 0) or
`topic[i]` (instance i > 0); t_log is the topic's `timestamp` in seconds on the vehicle's boot
clock. vehicle_attitude (and the pre-2018 control_state) get derived `roll`, `pitch`, `yaw`
columns in rad (ZYX Euler angles of the quaternion q[0..3] = w, x, y, z). Parameters are the
initial values updated by later changes; logged text messages, vehicle_command records and
nav_state changes become LogEvents.
"""

from __future__ import annotations

import contextlib
import io
from pathlib import Path

import numpy as np

from mavid.errors import LogFormatError
from mavid.logs.flightlog import FlightLog, LogEvent, MessageTable, ParseStats

MAGIC = b"ULog\x01\x12\x35"

# PX4 vehicle_status.nav_state values (commander's NAVIGATION_STATE_*).
NAV_STATES = {
    0: "MANUAL", 1: "ALTCTL", 2: "POSCTL", 3: "AUTO_MISSION", 4: "AUTO_LOITER", 5: "AUTO_RTL",
    6: "AUTO_RCRECOVER", 7: "AUTO_RTGS", 8: "AUTO_LANDENGFAIL", 9: "AUTO_LANDGPSFAIL",
    10: "ACRO", 12: "DESCEND", 13: "TERMINATION", 14: "OFFBOARD", 15: "STAB", 16: "RATTITUDE",
    17: "AUTO_TAKEOFF", 18: "AUTO_LAND", 19: "AUTO_FOLLOW_TARGET", 20: "AUTO_PRECLAND",
    21: "ORBIT", 22: "AUTO_VTOL_TAKEOFF",
}


def is_ulog(path: str | Path) -> bool:
    """True when the file starts with the ULog magic bytes 'ULog' 01 12 35."""
    with open(path, "rb") as fh:
        return fh.read(7) == MAGIC


def quat_to_euler(q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(roll, pitch, yaw) in rad from unit quaternions q (n x 4, order w, x, y, z), ZYX order."""
    w, x, y, z = (q[:, i] for i in range(4))
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def read_ulog(path: str | Path, *, progress: bool = False) -> FlightLog:
    """Parse a ULog file into a FlightLog; LogFormatError when it is not one or is unreadable."""
    path = str(path)
    if not Path(path).is_file():
        raise LogFormatError(f"{path}: no such file")
    if not is_ulog(path):
        raise LogFormatError(f"{path}: does not start with the ULog magic bytes")
    from pyulog import ULog

    status = None
    if progress:
        from rich.console import Console

        status = Console(stderr=True).status(f"reading {Path(path).name}")
        status.start()
    sink = io.StringIO()
    try:
        with contextlib.redirect_stdout(sink), contextlib.redirect_stderr(sink):
            ulog = ULog(path)
    except Exception as exc:  # pyulog raises assorted errors on corrupt headers/definitions
        raise LogFormatError(f"{path}: not a readable ULog file ({type(exc).__name__}: {exc})"
                             ) from exc
    finally:
        if status is not None:
            status.stop()

    stats = ParseStats()
    tables: dict[str, MessageTable] = {}
    for d in ulog.data_list:
        ts = np.asarray(d.data.get("timestamp", ()), dtype=np.float64)
        if ts.size == 0:
            continue
        name = d.name if d.multi_id == 0 else f"{d.name}[{d.multi_id}]"
        fields = {k: np.asarray(v) for k, v in d.data.items()}
        _add_euler(fields)
        tables[name] = MessageTable(name, ts * 1e-6, fields)
        stats.n_messages += int(ts.size)
    if getattr(ulog, "file_corruption", False):
        stats.notes.append("pyulog reports file corruption; some records were skipped")
        stats.truncated_tail = True
    if ulog.dropouts:
        stats.notes.append(f"{len(ulog.dropouts)} logger dropouts "
                           f"({sum(x.duration for x in ulog.dropouts)} ms in all)")
    if not tables:
        raise LogFormatError(f"{path}: ULog header is readable but the file has no data records")

    params = {k: float(v) for k, v in ulog.initial_parameters.items()}
    for _, k, v in ulog.changed_parameters:
        params[k] = float(v)
    log = FlightLog(path=path, format="ulg", messages=tables, params=params, stats=stats,
                    info=dict(ulog.msg_info_dict), data_start=ulog.start_timestamp * 1e-6)
    log.events = _events(ulog, tables)
    status_t = tables.get("vehicle_status")
    if status_t is not None and "system_type" in status_t.fields:  # MAV_TYPE
        log.vehicle_type = int(status_t["system_type"][-1])
    if status_t is not None and "system_id" in status_t.fields:
        log.sysid = int(status_t["system_id"][-1])
    return log


def _add_euler(fields: dict[str, np.ndarray]) -> None:
    if all(f"q[{i}]" in fields for i in range(4)):
        q = np.column_stack([fields[f"q[{i}]"].astype(np.float64) for i in range(4)])
        fields["roll"], fields["pitch"], fields["yaw"] = quat_to_euler(q)


def _events(ulog, tables: dict[str, MessageTable]) -> list[LogEvent]:
    events = [LogEvent(m.timestamp * 1e-6, "statustext", m.message,
                       {"level": int(getattr(m, "log_level", 0))})
              for m in ulog.logged_messages]
    cmd = tables.get("vehicle_command")
    if cmd is not None:
        from mavid.logs.events import command_events

        events.extend(command_events(cmd, "command"))
    st = tables.get("vehicle_status")
    if st is not None and "nav_state" in st.fields:
        nav = st["nav_state"].astype(int)
        change = np.flatnonzero(np.r_[True, nav[1:] != nav[:-1]])
        for i in change:
            n = int(nav[i])
            events.append(LogEvent(float(st.t_log[i]), "mode", NAV_STATES.get(n, f"nav_state {n}"),
                                   {"nav_state": n}))
    events.sort(key=lambda e: e.t)
    return events
