"""Format-independent containers every log reader returns: numpy arrays per message field."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class MessageTable:
    """All decoded instances of one message type (or ULog topic), as columns.

    t_log: log timestamps in seconds (tlog: arrival time, seconds since the Unix epoch;
    DataFlash: TimeUS/TimeMS of the record; ULog: the topic's `timestamp`), length n.
    fields: field name -> array of length n (array-valued fields are 2-D: n x len).
    srcsys/srccomp: MAVLink source system/component per message (tlog only, else None).
    """

    name: str
    t_log: np.ndarray
    fields: dict[str, np.ndarray]
    srcsys: np.ndarray | None = None
    srccomp: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.t_log.size)

    def __getitem__(self, key: str) -> np.ndarray:
        return self.fields[key]

    def select(self, mask: np.ndarray) -> MessageTable:
        """Rows where mask is True (a new table)."""
        return MessageTable(
            self.name,
            self.t_log[mask],
            {k: v[mask] for k, v in self.fields.items()},
            None if self.srcsys is None else self.srcsys[mask],
            None if self.srccomp is None else self.srccomp[mask],
        )


@dataclass
class LogEvent:
    """Something that happened at time t [s, log clock]: kind is e.g. 'statustext', 'mode',
    'command', 'command_ack', 'payload_release'; data holds the raw fields."""

    t: float
    kind: str
    text: str = ""
    data: dict = field(default_factory=dict)


@dataclass
class ParseStats:
    """What a reader skipped: corrupt bytes, CRC failures, truncated tail, unknown ids."""

    n_messages: int = 0
    n_bad_crc: int = 0
    n_skipped_bytes: int = 0
    n_unknown_id: int = 0
    truncated_tail: bool = False
    notes: list[str] = field(default_factory=list)

    def summary(self) -> str:
        parts = [f"{self.n_messages} messages"]
        if self.n_bad_crc:
            parts.append(f"{self.n_bad_crc} bad CRC")
        if self.n_skipped_bytes:
            parts.append(f"{self.n_skipped_bytes} bytes skipped")
        if self.n_unknown_id:
            parts.append(f"{self.n_unknown_id} unknown ids")
        if self.truncated_tail:
            parts.append("truncated tail")
        return ", ".join(parts)


@dataclass
class FlightLog:
    """One parsed log: format is 'tlog', 'bin', 'ulg' or 'text'."""

    path: str
    format: str
    messages: dict[str, MessageTable]
    params: dict[str, float] = field(default_factory=dict)
    events: list[LogEvent] = field(default_factory=list)
    stats: ParseStats = field(default_factory=ParseStats)
    warnings: list[str] = field(default_factory=list)
    sysid: int | None = None
    vehicle_type: int | None = None
    info: dict[str, object] = field(default_factory=dict)  # ULog info fields (sys_uuid, ...)
    # first time of logged data [s, log clock] when the format knows it (ULog start_timestamp):
    # samples stamped earlier (the last value published before logging began) are kept as
    # initial state but do not move the log's time span or origin
    data_start: float | None = None
