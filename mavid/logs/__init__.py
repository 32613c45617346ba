"""Flight log loading: `load(path)` detects the format from the file's content and returns a
FlightLog.

Formats: 'tlog' (MAVLink telemetry log: 8-byte big-endian µs timestamp before each MAVLink
frame), 'bin' (ArduPilot DataFlash, also legacy PX4 .px4log: starts with A3 95 80; also text
DataFlash .log files, "FMT, ..." lines, which detect_format calls 'dflog'), 'ulg' (PX4
ULog: magic 'ULog' 01 12 35) and 'text' (the paper's three-column t, y, u trials). The extension
is only used to word the error when the content matches nothing.

For a tlog the loader also picks the vehicle's system id (the one sending HEARTBEATs with an
autopilot other than MAV_AUTOPILOT_INVALID, else the one sending most ATTITUDE messages;
`sysid=` overrides) and collects that vehicle's parameters (PARAM_VALUE) and events
(STATUSTEXT, mode changes from HEARTBEAT.custom_mode, COMMAND_LONG/COMMAND_ACK).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mavid.errors import LogFormatError
from mavid.logs.flightlog import FlightLog, LogEvent, MessageTable, ParseStats
from mavid.logs.vehicle import pick_sysid

__all__ = ["load", "detect_format", "pick_sysid", "FlightLog", "MessageTable", "LogEvent",
           "ParseStats"]

_ULOG_MAGIC = b"ULog\x01\x12\x35"
_DF_MAGIC = b"\xa3\x95\x80"


def detect_format(path: str | Path) -> str:
    """'tlog', 'bin', 'ulg' or 'text' from the first bytes; LogFormatError otherwise."""
    p = Path(path)
    if not p.exists():
        raise LogFormatError(f"{p}: no such file")
    if not p.is_file():
        raise LogFormatError(f"{p}: not a regular file")
    with open(p, "rb") as fh:
        head = fh.read(4096)
    if not head:
        raise LogFormatError(f"{p}: the file is empty")
    if head.startswith(_ULOG_MAGIC):
        return "ulg"
    if head.startswith(_DF_MAGIC):
        return "bin"
    from mavid.logs.dataflash_text import is_text_dataflash

    if is_text_dataflash(head):
        return "dflog"  # text DataFlash: read into a 'bin' FlightLog
    from mavid.logs.tlog import is_tlog

    if is_tlog(head):
        return "tlog"
    from mavid.trials import looks_like_trial

    if looks_like_trial(head):
        return "text"
    # a damaged first record: trust the extension when the content still fits it
    suffix = p.suffix.lower()
    if suffix in (".bin", ".px4log") and _DF_MAGIC in head:
        return "bin"
    if suffix == ".tlog":
        return "tlog"  # read_tlog says clearly if no valid packet is found
    hint = {".tlog": "MAVLink telemetry log", ".bin": "DataFlash log", ".px4log": "PX4 log",
            ".ulg": "ULog"}.get(p.suffix.lower())
    what = f"named like a {hint} but its content is not one" if hint else "unknown format"
    raise LogFormatError(f"{p}: {what} (first bytes {head[:8].hex(' ')})")


def load(path: str | Path, *, sysid: int | None = None, dialect: str = "ardupilotmega",
         progress: bool = False) -> FlightLog:
    """Parse a log once into a FlightLog; raises LogFormatError for unreadable files."""
    fmt = detect_format(path)
    path = str(path)
    if fmt == "ulg":
        from mavid.logs.ulog import read_ulog

        log = read_ulog(path, progress=progress)
    elif fmt == "bin":
        from mavid.logs.dataflash import read_dataflash

        log = read_dataflash(path, progress=progress)
    elif fmt == "dflog":
        from mavid.logs.dataflash_text import read_dataflash_text

        log = read_dataflash_text(path)
    elif fmt == "tlog":
        from mavid.logs.telemetry import load_tlog

        log = load_tlog(path, sysid=sysid, dialect=dialect, progress=progress)
    else:
        log = _load_text(path)
    if sysid is not None and fmt != "tlog":
        if log.sysid is not None and log.sysid != sysid:
            log.warnings.append(f"--sysid {sysid} ignored: a {log.format} log holds one vehicle "
                                f"(system id {log.sysid})")
    return log


# -- text trials ------------------------------------------------------------------------------
def _load_text(path: str) -> FlightLog:
    try:
        from mavid.trials import read_trial
    except ImportError as exc:  # pragma: no cover - the lead's module ships with the package
        raise LogFormatError(f"{path}: text trials need mavid.trials ({exc})") from exc
    trial = read_trial(path)
    t = np.asarray(trial.t, dtype=float)
    table = MessageTable("TRIAL", t, {"t": t, "u": np.asarray(trial.u, dtype=float),
                                      "y": np.asarray(trial.y, dtype=float)})
    return FlightLog(path=path, format="text", messages={"TRIAL": table},
                     stats=ParseStats(n_messages=int(t.size)))
