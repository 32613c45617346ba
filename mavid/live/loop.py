"""The receive loop of a live link: keep the vehicle streaming to us (a GCS heartbeat each
second), read messages, record them, feed the session, and tell the caller what happened.

The caller renders (mavid/commands/live.py): `on_drop(report)` when a drop is seen or detected,
`on_refresh(status)` every `refresh` seconds. The loop ends after `duration` seconds (None: until
Ctrl-C, which ends it quietly) and closes the link.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import BinaryIO

from mavid.errors import DataError
from mavid.live.session import LiveSession, tlog_record

REFRESH = 0.25  # s between status updates
LINK_LOST = 2.0  # s without a message before the link counts as lost
GCS_HEARTBEAT = (6, 8, 0, 0, 4)  # MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID, base/custom mode, ACTIVE


@dataclass
class LinkStatus:
    """What the loop knows at a refresh: messages so far, link state, vehicle time [s]."""

    n_messages: int
    lost: bool
    t_vehicle: float | None  # latest vehicle time since boot [s], None before any
    drop_t: float | None
    drop_source: str


def connect(conn: str):
    """A pymavlink connection (we are system 255, component 190: a GCS); DataError if the
    connection string cannot be opened."""
    from pymavlink import mavutil

    try:
        kw = {"autoreconnect": True} if conn.startswith("tcp:") else {}
        return mavutil.mavlink_connection(conn, source_system=255, source_component=190, **kw)
    except (OSError, ValueError) as exc:
        raise DataError(f"cannot open MAVLink connection {conn!r}: {exc}") from None


def status(session: LiveSession, lost: bool) -> LinkStatus:
    t = session.x.t_boot
    return LinkStatus(session.n_messages, lost, t if math.isfinite(t) else None,
                      session.drop_t, session.drop_source)


def receive(mav, session: LiveSession, *, duration: float | None = None,
            tlog: BinaryIO | None = None, on_drop: Callable[[dict], None] | None = None,
            on_refresh: Callable[[LinkStatus], None] | None = None,
            refresh: float = REFRESH) -> None:
    """Run the link until `duration` [s] has passed or Ctrl-C; the link is closed at the end."""
    t_start = time.monotonic()
    last_msg = t_start
    last_hb = -math.inf
    next_refresh = t_start
    try:
        while True:
            now = time.monotonic()
            if duration is not None and now - t_start >= duration:
                break
            if now - last_hb >= 1.0:  # we are a GCS: vehicles stream to those they hear
                with contextlib.suppress(OSError):
                    mav.mav.heartbeat_send(*GCS_HEARTBEAT)
                last_hb = now
            try:
                msg = mav.recv_match(blocking=True, timeout=0.05)
            except (OSError, ConnectionError):
                msg = None
                time.sleep(0.05)
            if msg is not None and msg.get_type() != "BAD_DATA":
                last_msg = now
                if tlog is not None:
                    tlog.write(tlog_record(msg))
                if "drop" in session.handle(msg) and on_drop is not None:
                    rep = session.report()
                    if rep is not None:
                        on_drop(rep)
            if now >= next_refresh:
                next_refresh = now + refresh
                if on_refresh is not None:
                    on_refresh(status(session, now - last_msg > LINK_LOST))
    except KeyboardInterrupt:
        pass
    finally:
        with contextlib.suppress(Exception):  # a TCP link the vehicle closed has no port
            mav.close()
