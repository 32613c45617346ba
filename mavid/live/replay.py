"""A recorded tlog through live's path: what `mavid live` would have made of the link.

    session = replay("flight.tlog")                  # live's own clock (vehicle time)
    session = replay("flight.tlog", log_clock=True)  # analyze's clock for the same log

Messages come from pymavlink's tlog reader (real MAVLink framing, mavid.logs.tlog's
reference reader), one by one in file order, into LiveSession.handle. With log_clock=True every
message is stamped with the time `mavid analyze` gives it (LogClock): the boot-to-arrival
mapping of its message type, or its arrival time, since the start of the log. Live's channels
are then analyze's channels sample for sample (tests/test_live_vs_analyze.py).
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

from mavid.channels.tlog import TlogSources
from mavid.live.extract import LiveExtractor
from mavid.live.session import LiveSession
from mavid.logs import load
from mavid.logs.flightlog import FlightLog
from mavid.logs.tlog import open_with_pymavlink


def tlog_messages(path: str | Path) -> Iterator:
    """pymavlink messages of a tlog in file order (BAD_DATA left out); msg._timestamp is the
    record's time [s since epoch]."""
    conn = open_with_pymavlink(path)
    try:
        while (msg := conn.recv_match()) is not None:
            if msg.get_type() != "BAD_DATA":
                yield msg
    finally:
        conn.close()


def _us(t: float) -> int:
    return int(round(t * 1e6))


class LogClock:
    """Message -> the time [s since log start] `mavid analyze` gives it in this log (None for
    rows the batch extractor does not use)."""

    def __init__(self, log: FlightLog):
        src = TlogSources(log)
        special = {"MANUAL_CONTROL": src.manual_control_table, "HEARTBEAT": src.heartbeat_table}
        self.times: dict[tuple, float] = {}
        for name in log.messages:
            tab = special[name]() if name in special else src.tab(name)
            if tab is None:
                continue
            t = src.time(tab)
            boot = tab["time_boot_ms"] if "time_boot_ms" in tab.fields else None
            for i in range(len(tab)):
                key = (name, int(tab.srcsys[i]), int(tab.srccomp[i]), _us(float(tab.t_log[i])),
                       -1 if boot is None else int(boot[i]))
                self.times[key] = float(t[i])

    def __call__(self, msg) -> float | None:
        b = getattr(msg, "time_boot_ms", None)
        return self.times.get((msg.get_type(), msg.get_srcSystem(), msg.get_srcComponent(),
                               _us(msg._timestamp), -1 if b is None else b))


def replay(path: str | Path, *, log_clock: bool = False, sources: dict[str, str] | None = None,
           detect: bool = False, log: FlightLog | None = None) -> LiveSession:
    """Feed a tlog through a fresh LiveSession (no change detection unless detect=True)."""
    clock = None
    if log_clock:
        clock = LogClock(log if log is not None else load(path))
    session = LiveSession(detect=detect, extractor=LiveExtractor(clock=clock, sources=sources))
    for msg in tlog_messages(path):
        session.handle(msg, wall=msg._timestamp)  # the recorded arrival: reboots are judged on it
    return session
