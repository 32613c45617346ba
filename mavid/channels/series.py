"""Series (one signal as logged) and Channel (stick and response on one uniform grid)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mavid.channels.spec import U_UNIT


@dataclass
class Series:
    """One signal: t [s since log start, increasing], values, and where it came from."""

    t: np.ndarray
    v: np.ndarray
    source: str
    vehicle_clock: bool = True  # False: tlog arrival time (jittery, possibly bursty)

    @property
    def rate(self) -> float:
        """Median sample rate [Hz] (0 for fewer than 2 samples)."""
        if self.t.size < 2:
            return 0.0
        d = np.median(np.diff(self.t))
        return float(1.0 / d) if d > 0 else 0.0

    def active(self) -> bool:
        return self.t.size > 1 and float(np.nanstd(self.v)) > 1e-3


class Source(str):
    """Where a channel's stick (u) and response (y) came from, as their Series labels:
    'MESSAGE.field', '-' in front when negated, notes after a space (' (RC3)', ' -> forward').

    Read the fields (.u, .y, .u_message, .y_message), never the text: it is a str only so that
    JSON and messages print it as 'u: <u>; y: <y>'.
    """

    u: str
    y: str

    def __new__(cls, u: str, y: str, text: str | None = None) -> Source:
        obj = super().__new__(cls, text or f"u: {u}; y: {y}")
        obj.u, obj.y = u, y
        return obj

    def __reduce__(self):  # pickles (process pools) as itself
        return (Source, (self.u, self.y, str(self)))

    @staticmethod
    def message_of(label: str) -> str:
        """The message (table) name of a label: '-LOCAL_POSITION_NED.z' -> 'LOCAL_POSITION_NED'."""
        return label.lstrip("-").split(" ")[0].split(".")[0]

    @property
    def u_message(self) -> str:
        return self.message_of(self.u)

    @property
    def y_message(self) -> str:
        return self.message_of(self.y)


@dataclass
class Channel:
    """Stick u [-1..1] and response y [y_unit] on the uniform grid t [s since log start].

    valid: False where either signal has a gap; segments: (t0, t1) windows [s] with useful stick
    excitation, inside valid data.
    """

    name: str
    t: np.ndarray
    u: np.ndarray
    y: np.ndarray
    dt: float
    y_unit: str
    source: Source
    valid: np.ndarray
    segments: list[tuple[float, float]] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    u_unit: str = U_UNIT
    armed_fraction: float | None = None  # share of the overlap with the vehicle armed (if known)
    # set by mavid.modes.gate: each segment's flight mode and link, the segments excluded for
    # cross-coupling, the modes where the channel is / is not a link (with why), the context
    segment_info: dict = field(default_factory=dict)
    excluded: list[str] = field(default_factory=list)
    link_modes: list[str] | None = None
    not_links: dict[str, str] = field(default_factory=dict)
    context: object = None
    segment_rules: dict = field(default_factory=dict)  # find_segments keywords used (gate)
    # (links, index per sample into links): the link each sample was flown as (gate)
    sample_links: tuple | None = None

    @property
    def units(self) -> dict[str, str]:
        return {"u": self.u_unit, "y": self.y_unit, "t": "s"}

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0]) if self.t.size else 0.0

    def window(self, t0: float | None = None, t1: float | None = None
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(t, u, y) of the longest valid stretch inside [t0, t1]."""
        lo = self.t[0] if t0 is None else t0
        hi = self.t[-1] if t1 is None else t1
        m = (self.t >= lo - 1e-9) & (self.t <= hi + 1e-9) & self.valid
        if not m.any():
            return self.t[:0], self.u[:0], self.y[:0]
        d = np.diff(np.concatenate([[0], m.astype(np.int8), [0]]))
        starts, stops = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
        k = int(np.argmax(stops - starts))
        sl = slice(starts[k], stops[k])
        return self.t[sl], self.u[sl], self.y[sl]



def clean(t: np.ndarray, v: np.ndarray, source: str) -> Series:
    """Finite samples, sorted by time, duplicate times dropped (the later sample kept)."""
    t = np.asarray(t, dtype=float)
    v = np.asarray(v, dtype=float)
    ok = np.isfinite(t) & np.isfinite(v)
    t, v = t[ok], v[ok]
    order = np.argsort(t, kind="stable")
    t, v = t[order], v[order]
    if t.size > 1:
        keep = np.r_[t[1:] != t[:-1], True]
        t, v = t[keep], v[keep]
    return Series(t, v, source)


