"""pymavlink's own tlog reader (mavlogfile + recv_match), kept as the reference the fast reader
(mavid.logs.tlog) is checked against, and the message source of a replay (mavid.live.replay)."""

from __future__ import annotations

import os
from collections import Counter
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from mavid.errors import LogFormatError
from mavid.logs.flightlog import MessageTable, ParseStats
from mavid.logs.mavlink_dialect import MessageSpec, load_dialect
from mavid.logs.tlog import TlogData


def open_with_pymavlink(path: str | Path, dialect: str = "ardupilotmega"):
    """pymavlink's reader of a tlog (mavutil.mavlogfile; recv_match() gives its messages with
    _timestamp = the record's time [s]) with the MAVLink 2 definitions (see below)."""
    from pymavlink import mavutil

    old_env = os.environ.get("MAVLINK20")
    old_dialect = (mavutil.mavlink, mavutil.current_dialect)
    os.environ["MAVLINK20"] = "1"
    try:
        return mavutil.mavlink_connection(str(path), dialect=dialect)
    except OSError as exc:
        raise LogFormatError(f"{path}: cannot read the telemetry log ({exc.strerror})") from exc
    finally:
        # the connection keeps its own parser; leave pymavlink's globals as they were
        mavutil.mavlink, mavutil.current_dialect = old_dialect
        if old_env is None:
            os.environ.pop("MAVLINK20", None)
        else:
            os.environ["MAVLINK20"] = old_env


def read_tlog_reference(path: str | Path, types: Iterable[str] | None = None,
                        dialect: str = "ardupilotmega") -> TlogData:
    """The same result built with pymavlink's mavlink_connection + recv_match loop.

    pymavlink picks the MAVLink 1.0 definitions (no extension fields, fewer messages) when the
    first packet of a log is MAVLink 1 unless MAVLINK20 is set, so it is set while opening: both
    paths then use the MAVLink 2 definitions. BAD_DATA (CRC failures, bad prefixes) is counted,
    never returned.
    """
    path = Path(path)
    dia = load_dialect(dialect)
    if isinstance(types, str):
        types = [types]
    wanted = None if types is None else set(types)
    if wanted is not None:
        for t in wanted:
            dia.spec_of(t)
    conn = open_with_pymavlink(path, dialect)
    rows: dict[str, list] = {}
    counts: Counter[str] = Counter()
    st = ParseStats()
    try:
        while True:
            m = conn.recv_match()
            if m is None:
                break
            name = m.get_type()
            if name == "BAD_DATA":
                if "CRC" in m.reason or "incompat" in m.reason:
                    st.n_bad_crc += 1
                else:
                    st.n_skipped_bytes += len(m.data)
                continue
            counts[name] += 1
            if name.startswith("UNKNOWN_"):
                st.n_unknown_id += 1
                continue
            st.n_messages += 1
            if wanted is None or name in wanted:
                rows.setdefault(name, []).append(m)
    finally:
        conn.close()
    messages: dict[str, MessageTable] = {}
    names = list(rows) if wanted is None else list(dict.fromkeys(types))
    for name in names:
        messages[name] = _table_from_pymavlink(dia.spec_of(name), rows.get(name, []))
    if not st.n_messages:
        raise LogFormatError(f"{path}: pymavlink found no valid MAVLink message")
    return TlogData(str(path), messages, st, dict(counts))


def _table_from_pymavlink(spec: MessageSpec, msgs: list) -> MessageTable:
    t = np.array([m._timestamp for m in msgs], dtype=np.float64)
    fields: dict[str, np.ndarray] = {}
    for name in spec.fieldnames:
        vals = [getattr(m, name) for m in msgs]
        if name in spec.char_fields:
            fields[name] = np.array(vals, dtype=str) if vals else np.zeros(0, dtype="<U1")
        else:
            base = spec.dtype[name]
            dt, shape = (base.subdtype if base.subdtype else (base, ()))
            fields[name] = np.array(vals, dtype=dt).reshape((len(msgs), *shape))
    srcsys = np.array([m.get_srcSystem() for m in msgs], dtype=np.uint8)
    srccomp = np.array([m.get_srcComponent() for m in msgs], dtype=np.uint8)
    return MessageTable(spec.name, t, fields, srcsys, srccomp)
