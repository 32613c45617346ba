"""Where a channel may be fitted: inside a flight mode in which it is a second-order link of
its stick, in an airborne piloted phase, away from sticks that move as much as its own.

`gate_channels(log, channels, sticks, origin)` is the one place analyze, batch and live apply
the mode semantics (mavid.modes.links) and flight phases (mavid.modes.phases) to the channels
mavid.channels extracted: each Channel's `valid` is narrowed, its segments found again, mode
changes cut them, and each segment gets its mode, link and expected_k (`segment_info`).

Cross-coupling: a segment where another stick moves as much as the channel's own (standard
deviation over the segment >= COUPLING x its own) is excluded, not fitted with both inputs:
the estimator is single-input. The throttle is not a coupling stick of the attitude channels
(it sets thrust or a climb rate, neither of which drives an angle or a rate), nor is a stick
its own coupling (vx and pitch share the pitch stick).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mavid.logs.flightlog import FlightLog
from mavid.modes.links import STICK_OF, Link, link_for
from mavid.modes.phases import Phases, flight_phases
from mavid.modes.timeline import ModeTimeline, mode_timeline
from mavid.segments import find_segments

COUPLING = 1.0  # another stick moving this much (std ratio) excludes a segment
COUPLERS = {"roll": ("pitch", "yaw"), "pitch": ("roll", "yaw"), "yaw": ("roll", "pitch"),
            "throttle": ("roll", "pitch", "yaw")}


@dataclass
class SegmentInfo:
    """What a segment was flown in: the mode, the link it is (expected_k, basis)."""

    mode: str
    link: Link

    @property
    def expected_k(self) -> float | None:
        return self.link.expected_k

    def to_dict(self) -> dict:
        return {"mode": self.mode, "expected_k": self.link.expected_k,
                "basis": self.link.basis or None, "kind": self.link.kind}


@dataclass
class Context:
    """The log-wide part of the gate: the mode timeline and the flight phases."""

    timeline: ModeTimeline
    phases: Phases
    origin: float  # log clock [s] of channel time 0

    def to_dict(self) -> dict:
        return {"modes": self.timeline.to_dict(self.origin),
                "phases": self.phases.to_dict(self.origin)}


def held(t: np.ndarray, v: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """Zero-order hold of samples (t, v) on grid (before the first sample: the first value)."""
    i = np.clip(np.searchsorted(t, grid, side="right") - 1, 0, t.size - 1)
    return np.asarray(v, dtype=float)[i]


def context(log: FlightLog, origin: float, grid: np.ndarray, *, armed=None, throttle=None,
            altitude=None) -> Context:
    """Mode timeline and flight phases of `log`; grid/armed/throttle/altitude on channel time
    [s since origin] (series as (t, v) pairs), used by the fallback ground detector."""
    def shift(s):
        return None if s is None else (np.asarray(s[0]) + origin, np.asarray(s[1]))

    ph = flight_phases(log, np.asarray(grid) + origin, armed=shift(armed),
                       throttle=shift(throttle), altitude=shift(altitude))
    return Context(mode_timeline(log), ph, origin)


def _links_on_grid(ctx: Context, channel: str, params: dict, t: np.ndarray
                   ) -> tuple[list[Link | None], np.ndarray]:
    """Per grid sample the index into the returned link list (-1: before any mode)."""
    tl = ctx.timeline
    if not tl.spans:  # no mode record: every channel is taken as a link, nothing expected
        return [link_for(None, "unknown", channel, params)], np.zeros(t.size, int)
    links = [link_for(tl.family, s.name, channel, params) for s in tl.spans]
    starts = np.array([s.t0 for s in tl.spans]) - ctx.origin
    idx = np.searchsorted(starts, t, side="right") - 1
    return links, idx


def gate_channel(ch, ctx: Context, params: dict, sticks: dict[str, tuple], *,
                 segment_kw: dict | None = None) -> None:
    """Narrow one Channel (in place) to its link modes and airborne time; segments again."""
    links, idx = _links_on_grid(ctx, ch.name, params, ch.t)
    ok_mode = np.array([lk is not None and lk.is_link for lk in links])
    in_mode = (idx >= 0) & ok_mode[np.clip(idx, 0, None)]
    cut = np.r_[False, idx[1:] != idx[:-1]]  # a mode change ends a segment
    airborne = ctx.phases.mask(ch.t + ctx.origin)
    before = ch.valid.copy()
    ch.valid = ch.valid & in_mode & airborne & ~cut
    ch.link_modes = sorted({lk.mode for lk in links if lk is not None and lk.is_link})
    ch.not_links = {lk.mode: lk.reason for lk in links if lk is not None and not lk.is_link}
    if before.any():
        lost_mode = np.count_nonzero(before & ~in_mode) / before.sum()
        lost_air = np.count_nonzero(before & in_mode & ~airborne) / before.sum()
        if lost_mode > 0.005 and ch.not_links:
            ch.warnings.append(f"{100 * lost_mode:.0f} % of the data left out: not a "
                               f"second-order link in {', '.join(sorted(ch.not_links))}")
        if lost_air > 0.005:
            ch.warnings.append(f"{100 * lost_air:.0f} % of the data left out: on the ground or "
                               f"in a takeoff/landing transient ({ctx.phases.source})")
    segs = find_segments(ch.t, ch.u, ch.valid, **(segment_kw or {}))
    ch.segments, ch.segment_info, ch.excluded = [], {}, []
    own = STICK_OF.get(ch.name)
    others = {a: held(*sticks[a], ch.t) for a in COUPLERS.get(own, ()) if a in sticks}
    for seg in segs:
        m = (ch.t >= seg[0]) & (ch.t <= seg[1])
        s_own = float(np.std(ch.u[m]))
        worst = max(((float(np.std(v[m])), a) for a, v in others.items()), default=(0.0, ""))
        if worst[0] >= COUPLING * s_own:
            ch.excluded.append(f"{seg[0]:.1f}-{seg[1]:.1f} s: the {worst[1]} stick moves as "
                               f"much as the {own} stick (std {worst[0]:.2f} vs {s_own:.2f})")
            continue
        i = int(idx[np.flatnonzero(m)[0]])
        lk = links[max(i, 0)]
        ch.segments.append(seg)
        ch.segment_info[seg] = SegmentInfo(lk.mode if lk else "unknown", lk)
