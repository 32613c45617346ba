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

import contextlib
from collections import Counter
from pathlib import Path

import numpy as np

from mavid.errors import LogFormatError
from mavid.logs.flightlog import FlightLog, LogEvent, MessageTable, ParseStats

__all__ = ["load", "detect_format", "FlightLog", "MessageTable", "LogEvent", "ParseStats"]

_ULOG_MAGIC = b"ULog\x01\x12\x35"
_DF_MAGIC = b"\xa3\x95\x80"
MAV_AUTOPILOT_INVALID = 8
MAV_TYPE_GCS = 6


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
        log = _load_tlog(path, sysid=sysid, dialect=dialect, progress=progress)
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


# -- MAVLink telemetry logs -------------------------------------------------------------------
def _load_tlog(path: str, *, sysid: int | None, dialect: str, progress: bool) -> FlightLog:
    from mavid.logs.tlog import read_tlog

    try:
        data = read_tlog(path, dialect=dialect, progress=progress)
    except LogFormatError:
        raise
    except (OSError, ValueError, KeyError, IndexError) as exc:
        raise LogFormatError(f"{path}: cannot read the telemetry log ({exc})") from exc
    msgs = {k: v for k, v in data.messages.items() if len(v)}
    if not msgs:
        raise LogFormatError(f"{path}: no valid MAVLink messages ({data.stats.summary()})")
    msgs, n_bad = drop_bad_arrival_times(msgs)
    msgs = {k: v for k, v in msgs.items() if len(v)}
    log = FlightLog(path=path, format="tlog", messages=msgs, stats=data.stats)
    if n_bad:
        log.warnings.append(f"{n_bad} messages dropped: their tlog timestamps are far from their "
                            "neighbours' (the timestamp is not CRC-protected: corrupt bytes)")
    log.sysid, log.vehicle_type, why = pick_sysid(msgs, sysid)
    if why:
        log.warnings.append(why)
    log.params = _tlog_params(msgs, log.sysid)
    log.events = _tlog_events(msgs, log.sysid)
    return log


def drop_bad_arrival_times(msgs: dict[str, MessageTable]
                           ) -> tuple[dict[str, MessageTable], int]:
    """Drop records whose tlog timestamp is corrupt: outside the bulk of the log's times, or far
    (> max(5 s, 20 median intervals)) from the running median of their own message type."""
    from scipy.ndimage import median_filter

    all_t = np.concatenate([tab.t_log for tab in msgs.values()])
    lo, hi = np.percentile(all_t, [0.1, 99.9])
    out, n_bad = {}, 0
    for name, tab in msgs.items():
        t = tab.t_log
        ok = np.isfinite(t) & (t >= lo - 60.0) & (t <= hi + 60.0)
        if t.size >= 7:
            med = median_filter(t, size=7, mode="nearest")
            step = float(np.median(np.abs(np.diff(t)))) if t.size > 1 else 0.0
            ok &= np.abs(t - med) <= max(5.0, 20.0 * step)
        if not ok.all():
            n_bad += int(np.count_nonzero(~ok))
            tab = tab.select(ok)
        out[name] = tab
    return out, n_bad


def pick_sysid(msgs: dict[str, MessageTable],
               requested: int | None = None) -> tuple[int | None, int | None, str]:
    """(vehicle system id, its MAV_TYPE, warning text or '').

    The vehicle is the system sending HEARTBEATs from a real autopilot (autopilot !=
    MAV_AUTOPILOT_INVALID, type != GCS) -- the one with most of them, ties going to the one with
    most ATTITUDE messages -- else the system sending most ATTITUDE messages.
    """
    hb = msgs.get("HEARTBEAT")
    vtype_of: dict[int, int] = {}
    votes: Counter[int] = Counter()
    if hb is not None and hb.srcsys is not None and "autopilot" in hb.fields:
        real = (hb["autopilot"] != MAV_AUTOPILOT_INVALID) & (hb["type"] != MAV_TYPE_GCS)
        for s, ty in zip(hb.srcsys[real].tolist(), hb["type"][real].tolist(), strict=True):
            votes[int(s)] += 1
            vtype_of.setdefault(int(s), int(ty))
    att = msgs.get("ATTITUDE")
    att_count: Counter[int] = Counter()
    if att is not None and att.srcsys is not None:
        att_count.update(int(s) for s in att.srcsys.tolist())
    if not votes:
        votes = att_count
    systems = sorted(votes, key=lambda s: (-votes[s], -att_count[s], s))
    if requested is not None:
        all_src = set()
        for tab in msgs.values():
            if tab.srcsys is not None:
                all_src.update(np.unique(tab.srcsys).tolist())
        if requested not in all_src:
            raise LogFormatError(f"--sysid {requested}: no message in the log comes from that "
                                 f"system (systems present: {sorted(all_src)})")
        return requested, vtype_of.get(requested), ""
    if not systems:
        return None, None, "no vehicle HEARTBEAT or ATTITUDE: vehicle system id unknown"
    why = ""
    if len(systems) > 1:
        why = (f"several vehicles in the log (system ids {systems}); using {systems[0]}, "
               "choose another with --sysid")
    return systems[0], vtype_of.get(systems[0]), why


def _from_sys(tab: MessageTable, sysid: int | None) -> MessageTable:
    if sysid is None or tab.srcsys is None:
        return tab
    return tab.select(tab.srcsys == sysid)


def _text(v) -> str:
    if isinstance(v, bytes):
        v = v.decode("latin-1")
    return str(v).split("\0", 1)[0].strip()


def _tlog_params(msgs: dict[str, MessageTable], sysid: int | None) -> dict[str, float]:
    pv = msgs.get("PARAM_VALUE")
    if pv is None:
        return {}
    pv = _from_sys(pv, sysid)
    if pv.srccomp is not None and len(pv):
        comp = Counter(pv.srccomp.tolist()).most_common(1)[0][0]
        pv = pv.select(pv.srccomp == comp)
    out: dict[str, float] = {}
    for name, value in zip(pv["param_id"].tolist(), pv["param_value"].tolist(), strict=True):
        name = _text(name)
        if name and np.isfinite(value):
            out[name] = float(value)
    return out


def _tlog_events(msgs: dict[str, MessageTable], sysid: int | None) -> list[LogEvent]:
    events: list[LogEvent] = []
    st = msgs.get("STATUSTEXT")
    if st is not None:
        st = _from_sys(st, sysid)
        for t, text, sev in zip(st.t_log.tolist(), st["text"].tolist(),
                                st["severity"].tolist(), strict=True):
            events.append(LogEvent(t, "statustext", _text(text), {"severity": int(sev)}))
    hb = msgs.get("HEARTBEAT")
    if hb is not None and "autopilot" in hb.fields:
        hb = _from_sys(hb, sysid)
        hb = hb.select(hb["autopilot"] != MAV_AUTOPILOT_INVALID)
        if len(hb):
            modes = _mode_names(int(hb["type"][0]))
            cm = hb["custom_mode"].astype(np.int64)
            change = np.flatnonzero(np.r_[True, cm[1:] != cm[:-1]])
            for i in change:
                m = int(cm[i])
                events.append(LogEvent(float(hb.t_log[i]), "mode", modes.get(m, f"mode {m}"),
                                       {"custom_mode": m}))
    cmd_names = mav_cmd_names()
    for kind, name in (("command", "COMMAND_LONG"), ("command_ack", "COMMAND_ACK")):
        tab = msgs.get(name)
        if tab is None:
            continue
        for i in range(len(tab)):
            cid = int(tab["command"][i])
            data = {k: v[i].item() for k, v in tab.fields.items() if v.ndim == 1}
            if tab.srcsys is not None:
                data["srcsys"] = int(tab.srcsys[i])
            events.append(LogEvent(float(tab.t_log[i]), kind, cmd_names.get(cid, str(cid)), data))
    events.sort(key=lambda e: e.t)
    return events


def _mode_names(mav_type: int) -> dict[int, str]:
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
