"""Telemetry logs (.tlog) as ground stations write them: each record is an 8-byte big-endian
unix timestamp in microseconds followed by one packed MAVLink message, back to back."""

from __future__ import annotations

import json
import struct
from pathlib import Path

from mavid.errors import DataError

_TS = struct.Struct(">Q")


def truth_path(tlog: str | Path) -> Path:
    """Where the ground truth of a recording lives: FILE.tlog -> FILE.tlog.truth.json."""
    p = Path(tlog)
    return p.with_name(p.name + ".truth.json")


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
        self._f.write(_TS.pack(time_usec) + packet)
        self.records += 1

    def write_many(self, time_usec: int, packets: list[bytes]) -> None:
        ts = _TS.pack(time_usec)
        self._f.write(b"".join(ts + p for p in packets))
        self.records += len(packets)

    def close(self) -> None:
        if not self._f.closed:
            self._f.close()

    def __enter__(self) -> TlogWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def write_truth(tlog: str | Path, truth: dict) -> Path:
    """Write the ground truth JSON beside the log; returns its path."""
    p = truth_path(tlog)
    p.write_text(json.dumps(truth, indent=2, sort_keys=False) + "\n", encoding="utf-8")
    return p
