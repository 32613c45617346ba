"""MAVLink telemetry log post-processing: the tlog reader's tables -> a FlightLog with the
vehicle picked (mavid.logs.vehicle), corrupt arrival times dropped, its parameters and events."""

from __future__ import annotations

from collections import Counter

import numpy as np

from mavid.errors import LogFormatError
from mavid.logs.events import mav_cmd_names, mode_names, text_of
from mavid.logs.flightlog import FlightLog, LogEvent, MessageTable
from mavid.logs.vehicle import MAV_AUTOPILOT_INVALID, from_system, pick_sysid


def load_tlog(path: str, *, sysid: int | None, dialect: str, progress: bool) -> FlightLog:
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
    log.params = tlog_params(msgs, log.sysid)
    log.events = tlog_events(msgs, log.sysid)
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



def tlog_params(msgs: dict[str, MessageTable], sysid: int | None) -> dict[str, float]:
    pv = msgs.get("PARAM_VALUE")
    if pv is None:
        return {}
    pv = from_system(pv, sysid)
    if pv.srccomp is not None and len(pv):
        comp = Counter(pv.srccomp.tolist()).most_common(1)[0][0]
        pv = pv.select(pv.srccomp == comp)
    out: dict[str, float] = {}
    for name, value in zip(pv["param_id"].tolist(), pv["param_value"].tolist(), strict=True):
        name = text_of(name)
        if name and np.isfinite(value):
            out[name] = float(value)
    return out


def tlog_events(msgs: dict[str, MessageTable], sysid: int | None) -> list[LogEvent]:
    events: list[LogEvent] = []
    st = msgs.get("STATUSTEXT")
    if st is not None:
        st = from_system(st, sysid)
        for t, text, sev in zip(st.t_log.tolist(), st["text"].tolist(),
                                st["severity"].tolist(), strict=True):
            events.append(LogEvent(t, "statustext", text_of(text), {"severity": int(sev)}))
    hb = msgs.get("HEARTBEAT")
    if hb is not None and "autopilot" in hb.fields:
        hb = from_system(hb, sysid)
        hb = hb.select(hb["autopilot"] != MAV_AUTOPILOT_INVALID)
        if len(hb):
            modes = mode_names(int(hb["type"][0]))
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
