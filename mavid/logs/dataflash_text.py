"""Text DataFlash logs (.log, what Mission Planner writes from a .bin): one record per line,
"NAME, v1, v2, ..." after "FMT, type, length, NAME, format, columns" definitions.

Read with pymavlink's DFReader_text through the same per-record loop as the binary reference
path, so every table, parameter and event is what a .bin of the same flight gives (format
'bin': the records are the same, only their encoding differs).
"""

from __future__ import annotations

import contextlib
import io
from pathlib import Path

from mavid.errors import LogFormatError
from mavid.logs.flightlog import FlightLog


def is_text_dataflash(head: bytes) -> bool:
    """True when the first non-blank line is a text FMT record ('FMT, 128, 89, FMT, ...')."""
    text = head.lstrip(b"\xef\xbb\xbf \t\r\n")
    return text.startswith(b"FMT,") or text.startswith(b"FMT ,")


def read_dataflash_text(path: str | Path) -> FlightLog:
    """Parse a text DataFlash log; LogFormatError when it is not one or has no records."""
    from pymavlink import DFReader

    from mavid.logs.dataflash import _tables_reference, build_log

    path = str(path)
    sink = io.StringIO()
    try:
        with contextlib.redirect_stdout(sink), contextlib.redirect_stderr(sink):
            reader = DFReader.DFReader_text(path, zero_time_base=False)
            tables, stats = _tables_reference(reader)
    except Exception as exc:  # pymavlink raises assorted errors on malformed lines
        raise LogFormatError(f"{path}: not a readable text DataFlash log "
                             f"({type(exc).__name__}: {exc})") from exc
    tables = {k: v for k, v in tables.items() if len(v)}
    if not tables:
        raise LogFormatError(f"{path}: text DataFlash FMT lines but no data records")
    stats.notes.append("text DataFlash (read with pymavlink DFReader_text)")
    return build_log(path, tables, stats, reader.mav_type)
