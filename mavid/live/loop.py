"""The receive loop of `mavid live`: link -> session, a GCS heartbeat, link state, output.

    link = open_link(parse_connection(text))          # or a PollAdapter around MAVSDK
    stats = run_loop(link, session, LoopConfig(duration=60), sink)

The link is read by its own thread (mavid.live.reader): nothing the session computes lets a
socket's buffer overflow, and each message keeps its arrival time (in the session's clocks
and the --tlog record). The session's drop searches and reports run in its worker thread
(LiveSession(background=True)); the loop takes their events every poll (session.tick), so
updates and the link state go on while a report is fitted. A poll waits at most POLL, so the
vehicle is shown "lost" LOST_AFTER after its last message on every link type; state changes
and link notes (what pymavlink would have printed) are events for the sink, never prints.
Anything a library prints while the loop runs goes to stderr (stdout carries only the sink's
JSON or table). Ctrl-C (SIGINT) ends the loop between two polls, never inside an output line
(a KeyboardInterrupt raised inside a write cut a --json line short: the reader got invalid
JSON); what the reader had queued is then handled and the worker's searches awaited, so the
final report holds everything received; a second Ctrl-C stops at once.
"""

from __future__ import annotations

import contextlib
import math
import signal
import sys
import threading
import time
from dataclasses import dataclass
from typing import Protocol

from pymavlink.dialects.v20 import ardupilotmega as mav

POLL = 0.05  # s per poll of the link
REFRESH = 0.25  # s between updates
LOST_AFTER = 1.5  # s without a message from the vehicle before it is shown lost
HEARTBEAT_EVERY = 1.0  # s: we are a GCS; vehicles stream to those they hear


class Sink(Protocol):
    def event(self, ev: dict) -> None: ...

    def update(self, status: dict) -> None: ...


@dataclass
class LoopConfig:
    duration: float | None = None  # s of wall time, None = until Ctrl-C
    lost_after: float = LOST_AFTER
    refresh: float = REFRESH


class PollAdapter:
    """A link with pymavlink's recv_match (MavsdkLink) as one with poll()/send()/notes."""

    def __init__(self, inner):
        self.inner = inner
        self.notes: list[str] = []
        self.state = "connecting through MAVSDK"
        self.n_bad = 0

    def poll(self, timeout: float) -> list:
        msg = self.inner.recv_match(blocking=True, timeout=timeout)
        out = []
        while msg is not None:
            self.state = "MAVSDK connected"
            out.append(msg)
            if len(out) >= 1000:
                break
            msg = self.inner.recv_match(blocking=False)
        return out

    def send(self, msg) -> None:
        """Requests to the vehicle go out through MAVSDK (it sends its own GCS heartbeat)."""
        if msg.get_type() == "HEARTBEAT":
            return
        self.inner.send(msg)
        while self.inner.error_notes:
            self.notes.append(self.inner.error_notes.pop(0))

    def close(self) -> None:
        self.inner.close()


def link_state(session, now: float, lost_after: float) -> str:
    """'waiting' (no vehicle heard yet), 'ok', or 'lost' (silent for more than lost_after s)."""
    last = session.last_vehicle_wall
    if last is None:
        return "waiting"
    return "lost" if now - last > lost_after else "ok"


def status(session, link, state: str, now: float) -> dict:
    """What an update shows: link state, vehicle time, silence, talkers, reboots."""
    last = session.last_vehicle_wall
    t = session.x.t_boot
    return {"t": t if math.isfinite(t) else None, "link": state,
            "silent_s": None if last is None else round(now - last, 3),
            "link_state": link.state, "bad_frames": link.n_bad,
            "vehicle": session.vehicle(), "flight": session.flight(),
            "reboots": session.n_reboots,
            "others": session.prov.others(), "channels": session.rows()}


class StopOnInterrupt:
    """While active (in the main thread), SIGINT sets `stop` instead of raising; a second
    one raises KeyboardInterrupt."""

    def __init__(self) -> None:
        self.stop = False
        self._prev = None

    def _handle(self, signum, frame) -> None:
        if self.stop:
            raise KeyboardInterrupt
        self.stop = True

    def __enter__(self) -> StopOnInterrupt:
        if threading.current_thread() is threading.main_thread():
            self._prev = signal.signal(signal.SIGINT, self._handle)
        return self

    def __exit__(self, *exc) -> None:
        if self._prev is not None:
            signal.signal(signal.SIGINT, self._prev)


def run_loop(link, session, cfg: LoopConfig, sink: Sink, tlog=None) -> None:
    """Receive until cfg.duration or Ctrl-C, feeding session and sink."""
    from mavid.live.reader import ThreadedLink

    with ThreadedLink(link) as reader:
        _receive(reader, session, cfg, sink, tlog)


def _receive(link, session, cfg: LoopConfig, sink: Sink, tlog) -> None:
    hb = mav.MAVLink_heartbeat_message(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0,
                                       mav.MAV_STATE_ACTIVE, 3)
    t_start = time.monotonic()
    last_hb = -math.inf
    next_refresh = t_start
    shown = "waiting"
    overflow = 0
    with contextlib.redirect_stdout(sys.stderr), StopOnInterrupt() as ctrl_c:
        try:
            while not ctrl_c.stop and (cfg.duration is None
                                       or time.monotonic() - t_start < cfg.duration):
                now = time.monotonic()
                if now - last_hb >= HEARTBEAT_EVERY:
                    link.send(hb)
                    last_hb = now
                for req in session.outgoing(now):  # the vehicle's parameters and identity
                    link.send(req)
                stamped = link.poll_stamped(POLL)
                now = time.monotonic()  # a search inside handle() must not read as silence
                _feed(stamped, session, sink, tlog)
                for ev in session.tick():  # the searches the session's worker finished
                    sink.event(ev)
                for note in link.take_notes():
                    sink.event({"event": "link", "note": note})
                if link.n_overflow > overflow:
                    sink.event({"event": "link", "note": f"{link.n_overflow - overflow} "
                                "messages dropped: the receive queue was full"})
                    overflow = link.n_overflow
                state = link_state(session, now, cfg.lost_after)
                if state != shown:
                    ev = {"event": "link", "state": state}
                    if state == "lost":
                        ev["silent_s"] = round(now - session.last_vehicle_wall, 3)
                    sink.event(ev)
                    shown = state
                if now >= next_refresh:
                    next_refresh = now + cfg.refresh
                    sink.update(status(session, link, state, now))
            # what arrived before the stop counts too (the final report is made of it)
            _feed(link.drain(), session, sink, tlog)
            for ev in session.settle():  # a drop report still being fitted
                sink.event(ev)
        except KeyboardInterrupt:
            pass


def _feed(stamped: list, session, sink: Sink, tlog) -> None:
    """Hand (arrival wall time [s, monotonic], message) pairs to the session (and the tlog,
    stamped in epoch seconds), its events to the sink."""
    from mavid.live.session import tlog_record

    epoch = time.time() - time.monotonic()
    for wall, msg in stamped:
        if tlog is not None:
            tlog.write(tlog_record(msg, wall + epoch))
        for ev in session.handle(msg, wall=wall):
            sink.event(ev)
