"""Where a channel may be fitted: inside a flight mode in which it is a second-order link of
its stick, in an airborne piloted phase, away from sticks that move as much as its own.

`gate_all(log, channels, src, origin)` is where mavid.channels.extract_channels (so analyze
and batch) applies the mode semantics (mavid.modes.links) and the flight phases
(mavid.modes.phases): each Channel's `valid` is narrowed, its segments found again, mode changes
cut them, and each segment gets its mode, link and expected_k (`segment_info`). A live link
applies the same mapping one message at a time (mavid.modes.live.ModeTracker) and, for its
offline fits, `gate_channels` with the Context of the link's history.

Cross-coupling: a segment is first trimmed where another stick starts moving in its padding
(before the channel's own stick moves or after it stops); one where another stick still moves
as much as the channel's own (standard deviation over the segment >= COUPLING x its own), or
with too little left, is excluded, not fitted with both inputs: the estimator is
single-input. Not for the mavid SITL, whose channels are independent plants by construction.
The throttle is not a coupling stick of the attitude channels (it sets thrust or a climb rate,
neither of which drives an angle or a rate), nor is a stick its own coupling (vx and pitch
share the pitch stick).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mavid.logs.flightlog import FlightLog
from mavid.modes.links import STICK_OF, Link, link_for
from mavid.modes.phases import Phases, flight_phases
from mavid.modes.timeline import ModeTimeline, mode_timeline
from mavid.modes.timescale import segment_rules
from mavid.segments import (
    DEFAULT_MIN_LENGTH,
    DEFAULT_THRESHOLD,
    DEFAULT_WINDOW,
    find_segments,
    rolling_std,
)

COUPLING = 1.0  # another stick moving this much (std ratio) excludes a segment
CORE_WINDOW = 0.5  # s: rolling-std window that finds where the own stick moves in a segment
# (at the default 2 s segment window; scaled with the channel's window)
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

    tl = mode_timeline(log)
    ph = flight_phases(log, np.asarray(grid) + origin, armed=shift(armed),
                       throttle=shift(throttle), altitude=shift(altitude),
                       submerged=tl.family == "sub")
    return Context(tl, ph, origin)


def _links_on_grid(ctx: Context, channel: str, params: dict, t: np.ndarray
                   ) -> tuple[list[Link | None], np.ndarray]:
    """Per grid sample the index into the returned link list (-1: before any mode)."""
    tl = ctx.timeline
    if not tl.spans:  # no mode record: every channel is taken as a link, nothing expected
        return [link_for(None, "unknown", channel, params)], np.zeros(t.size, int)
    links = [link_for(tl.family, s.name, channel, params) for s in tl.spans]
    starts = np.array([s.t0 for s in tl.spans]) - ctx.origin
    # before the first mode record: the first recorded mode (its message arrives late)
    idx = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, None)
    return links, idx


def gate_channel(ch, ctx: Context, params: dict, sticks: dict[str, tuple], *,
                 segment_kw: dict | None = None) -> None:
    """Narrow one Channel (in place) to its link modes and airborne time; segments again.
    The mavid SITL's channels are independent plants (sitl/plant.py): no coupling check."""
    links, idx = _links_on_grid(ctx, ch.name, params, ch.t)
    ok_mode = np.array([lk is not None and lk.is_link for lk in links])
    in_mode = ok_mode[idx]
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
    # the channel's own time scale (mavid.modes.timescale), then the caller's overrides
    kw = {**segment_rules(ch.name, ch.dt), **(segment_kw or {})}
    ch.segment_rules = kw
    segs = find_segments(ch.t, ch.u, ch.valid, **kw)
    ch.segments, ch.segment_info, ch.excluded = [], {}, []
    own = STICK_OF.get(ch.name)
    others = {} if ctx.timeline.family == "mavid-sim" else {
        a: held(*sticks[a], ch.t) for a in COUPLERS.get(own, ()) if a in sticks}
    for seg in segs:
        seg, why = _uncoupled(ch, seg, others, own, kw)
        if why:
            ch.excluded.append(why)
            continue
        m = (ch.t >= seg[0]) & (ch.t <= seg[1])
        lk = links[int(idx[np.flatnonzero(m)[0]])]
        ch.segments.append(seg)
        ch.segment_info[seg] = SegmentInfo(lk.mode if lk else "unknown", lk)


def _uncoupled(ch, seg: tuple[float, float], others: dict[str, np.ndarray], own: str | None,
               kw: dict) -> tuple[tuple[float, float], str]:
    """The segment trimmed so that no other stick starts moving in its padding (before the
    channel's own stick moves, or after it stops), and the reason to exclude it ('' to keep):
    another stick moving as much as its own over what is left, or too little left."""
    thr = kw.get("threshold", DEFAULT_THRESHOLD)
    m = (ch.t >= seg[0]) & (ch.t <= seg[1])
    t = ch.t[m]
    # the own stick's manoeuvre: first to last sample where it moves (CORE_WINDOW rolling std)
    core_window = CORE_WINDOW * kw.get("window", DEFAULT_WINDOW) / DEFAULT_WINDOW
    act = np.flatnonzero(rolling_std(ch.u[m], max(round(core_window / ch.dt), 2)) > thr)
    if act.size == 0 or not others:
        return seg, ""
    core0, core1 = t[act[0]], t[act[-1]]
    core = (t >= core0) & (t <= core1)
    a, b = seg
    for v in others.values():
        vm = v[m]
        busy = np.abs(vm - np.median(vm[core])) > 2.0 * thr  # off where it sat meanwhile
        after = np.flatnonzero(busy & (t > core1))
        before = np.flatnonzero(busy & (t < core0))
        if after.size:
            b = min(b, float(t[after[0]]))
        if before.size:
            a = max(a, float(t[before[-1]]))
    label = f"{seg[0]:.1f}-{seg[1]:.1f} s"
    if b - a < kw.get("min_length", DEFAULT_MIN_LENGTH) - 1e-9:
        return seg, (f"{label}: another stick moves just before or after the {own} stick "
                     "(too little left)")
    m = (ch.t >= a) & (ch.t <= b)
    s_own = float(np.std(ch.u[m]))
    worst = max(((float(np.std(v[m])), ax) for ax, v in others.items()), default=(0.0, ""))
    if worst[0] >= COUPLING * s_own:
        return seg, (f"{label}: the {worst[1]} stick moves as much as the {own} stick "
                     f"(std {worst[0]:.2f} vs {s_own:.2f})")
    return (a, b), ""


def _series(get, *args):
    """(t, v) of a Series-returning look-up, None when it raises or has < 2 samples."""
    from mavid.errors import ChannelError

    try:
        s = get(*args)
    except ChannelError:
        return None
    return None if s is None or s.t.size < 2 else (s.t, s.v)


def gate_all(log: FlightLog, channels: dict, src, origin: float, *,
             segment_kw: dict | None = None) -> Context | None:
    """Gate every Channel of `channels` (ChannelErrors are left alone) in place.

    src: the channel sources of the log (stick(axis), response(name), armed() -> Series on
    channel time); origin: the log-clock time [s] of channel time 0. Returns the Context (also
    set as each channel's `context`), None when no channel was built."""
    from mavid.channels import Channel

    built = [c for c in channels.values() if isinstance(c, Channel)]
    if not built:
        return None
    lo = min(float(c.t[0]) for c in built)
    hi = max(float(c.t[-1]) for c in built)
    grid = np.arange(lo, hi + 0.05, 0.05)
    sticks = {a: s for a in ("roll", "pitch", "yaw", "throttle")
              if (s := _series(src.stick, a)) is not None}
    ctx = context(log, origin, grid, armed=_series(src.armed), throttle=sticks.get("throttle"),
                  altitude=_series(src.response, "altitude"))
    _autopilot_signs(log, built, ctx, sticks)
    gate_channels(built, ctx, log.params, sticks, segment_kw=segment_kw)
    return ctx


def _autopilot_signs(log: FlightLog, built: list, ctx: Context, sticks: dict) -> None:
    """Take the stick's sign from the autopilot's own angle targets where mavid's reading
    of the RC setup contradicts them (mavid.modes.sticksign), in place, with a warning."""
    from mavid.channels.spec import SPEC
    from mavid.modes.sticksign import DESIRED, stick_sign

    by_name = {c.name: c for c in built}
    for axis in DESIRED:
        ch = by_name.get(axis)  # the angle channel of that stick
        if ch is None:
            continue
        links, idx = _links_on_grid(ctx, ch.name, log.params, ch.t)
        angle = np.array([lk is not None and lk.kind == "angle" for lk in links])[idx]
        where = angle & ctx.phases.mask(ch.t + ctx.origin)
        sign, r = stick_sign(log, axis, ch.t, ch.u, where, ctx.origin)
        if sign > 0:
            continue
        note = (f"the {axis} stick as read from the RC setup runs opposite to the autopilot's "
                f"own {'.'.join(DESIRED[axis])} (correlation {r:.2f} in angle modes): its "
                "sign is taken from the autopilot")
        for c in built:
            if SPEC[c.name][0] == axis:
                c.u = -c.u
                c.warnings.append(note)
        if axis in sticks:
            sticks[axis] = (sticks[axis][0], -np.asarray(sticks[axis][1]))


def gate_channels(built: list, ctx: Context, params: dict, sticks: dict[str, tuple], *,
                  segment_kw: dict | None = None) -> None:
    """Gate Channels (in place) by a Context: a log's (gate_all) or a live link's history
    (mavid.modes.live.ModeTracker.timeline/phases_so_far). sticks: axis -> (t, v) on channel
    time."""
    for ch in built:
        gate_channel(ch, ctx, params, sticks, segment_kw=segment_kw)
        if ctx.timeline.family == "sub" and ch.source.u_message == "MANUAL_CONTROL" and ch.name in (
                "roll", "pitch", "vx", "vy", "roll_rate", "pitch_rate"):
            # ArduSub: MANUAL_CONTROL x/y are the forward/lateral thrust sticks
            ch.segments, ch.segment_info = [], {}
            ch.link_modes = []
            ch.not_links = {"all modes": "MANUAL_CONTROL x/y are ArduSub's forward/lateral "
                                         "thrust, not roll/pitch sticks"}
        ch.context = ctx
