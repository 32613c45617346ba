"""Live MAVLink: the session (messages -> per-channel samples -> streaming estimators, drop
detection, the drop report), the receive loop that feeds it from a link, and the MAVSDK link.

    from mavid.live import LiveSession
    session = LiveSession()
    for msg in messages:
        session.handle(msg)

The message -> sample mapping is mavid.channels.mavlink's, the same functions the batch
extractor uses; see mavid.live.session.
"""

from mavid.live.session import LiveExtractor, LiveSession, tlog_record

__all__ = ["LiveExtractor", "LiveSession", "tlog_record"]
