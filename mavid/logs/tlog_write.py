"""Writing telemetry logs (.tlog), the format mavid.logs.tlog reads back: records back to back,
each an 8-byte big-endian timestamp [µs since the Unix epoch] and one packed MAVLink packet (as
ground stations log them). The one writer of the project: the SITL's recordings, `mavid live
--tlog`, and the synthetic logs of the benchmarks and tests."""

from __future__ import annotations

import struct
import time
from pathlib import Path

from mavid.errors import DataError

_TS = struct.Struct(">Q")


def tlog_record(time_usec: int, packet: bytes) -> bytes:
    """One record: timestamp [µs since the epoch] + the packet."""
    return _TS.pack(time_usec) + packet


def message_record(msg, now: float | None = None) -> bytes:
    """A received pymavlink message as a record stamped `now` [s since the epoch; default the
    wall clock], its bytes as they came."""
    now = time.time() if now is None else now
    return tlog_record(int(now * 1e6), bytes(msg.get_msgbuf()))


class TlogWriter:
    """Buffered .tlog writer; use as a context manager or call close()."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        try:
            self._f = open(self.path, "wb", buffering=1 << 20)  # noqa: SIM115 (closed in close())
        except OSError as exc:
            raise DataError(f"cannot write tlog {self.path}: {exc.strerror or exc}") from None
        self.records = 0

    def write(self, time_usec: int, packet: bytes) -> None:
        self._f.write(tlog_record(time_usec, packet))
        self.records += 1

    def write_many(self, time_usec: int, packets: list[bytes]) -> None:
        ts = _TS.pack(time_usec)
        self._f.write(b"".join(ts + p for p in packets))
        self.records += len(packets)

    def write_message(self, msg, now: float | None = None) -> None:
        """A received pymavlink message (see message_record)."""
        self._f.write(message_record(msg, now))
        self.records += 1

    def flush(self) -> None:
        self._f.flush()

    def close(self) -> None:
        if not self._f.closed:
            self._f.close()

    def __enter__(self) -> TlogWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
