"""Which physical vehicle wrote a log: the flight controller board's unique id where the log
holds one, so a fleet whose vehicles all use MAVLink system id 1 is still told apart.

- tlog: AUTOPILOT_VERSION of the chosen vehicle: uid2 (18 bytes) when non-zero, else uid
  (uint64) when non-zero (MAVLink common.xml: "UID if provided by hardware");
- ULog: the `sys_uuid` info field (PX4 logger: the board's GUID), else `hw_serial`/`ver_hw_serial`;
- DataFlash: the MSG line ArduPilot writes at boot, "<board> <8 hex> <8 hex> <8 hex>" (the
  MCU's 96-bit unique id, e.g. "PX4v2 004A002F 33345119 32383433"; AP_BoardConfig /
  GCS_MAVLink send_banner).
"""

from __future__ import annotations

import re

import numpy as np

from mavid.logs.flightlog import FlightLog

_BOARD_ID = re.compile(r"^\s*(\S+)\s+((?:[0-9A-Fa-f]{8}\s+){2}[0-9A-Fa-f]{8})\s*$")


def board_uid(log: FlightLog) -> tuple[str, str] | None:
    """(unique id text, where it came from), or None when the log carries none."""
    fn = {"tlog": _tlog, "ulg": _ulog, "bin": _dataflash}.get(log.format)
    return fn(log) if fn else None


def _tlog(log: FlightLog) -> tuple[str, str] | None:
    av = log.messages.get("AUTOPILOT_VERSION")
    if av is None or not len(av):
        return None
    if av.srcsys is not None and log.sysid is not None:
        av = av.select(av.srcsys == log.sysid)
    for i in range(len(av) - 1, -1, -1):  # the latest report wins (a board swap mid-log is rare)
        if "uid2" in av.fields:
            u2 = np.asarray(av["uid2"][i]).astype(np.uint8)
            if u2.any():
                return u2.tobytes().hex(), "AUTOPILOT_VERSION.uid2"
        uid = int(av["uid"][i]) if "uid" in av.fields else 0
        if uid:
            return f"{uid & 0xFFFFFFFFFFFFFFFF:016x}", "AUTOPILOT_VERSION.uid"
    return None


def _ulog(log: FlightLog) -> tuple[str, str] | None:
    for key in ("sys_uuid", "hw_serial", "ver_hw_serial"):
        v = log.info.get(key)
        if v not in (None, ""):
            return str(v), f"ULog info {key}"
    return None


def _dataflash(log: FlightLog) -> tuple[str, str] | None:
    msg = log.messages.get("MSG")
    if msg is None or "Message" not in msg.fields:
        return None
    for text in msg["Message"].tolist():
        m = _BOARD_ID.match(str(text))
        if m:
            return "".join(m.group(2).split()).lower(), f"MSG board id ({m.group(1)})"
    return None


def vehicle_id(log: FlightLog, by: str = "uid", folder: str | None = None) -> tuple[str, str]:
    """(vehicle id, how it was chosen) for fleet grouping: by 'uid' (the board id, else the
    sysid, else the folder), 'sysid' (else the folder) or 'folder'."""
    if by not in ("uid", "sysid", "folder"):
        raise ValueError(f"vehicle identity must be uid, sysid or folder, not {by!r}")
    if by == "uid":
        u = board_uid(log)
        if u is not None:
            return f"uid {u[0]}", u[1]
    if by in ("uid", "sysid") and log.sysid is not None:
        return f"sysid {log.sysid}", "MAVLink system id"
    return f"folder {folder or '.'}", "folder of the log"
