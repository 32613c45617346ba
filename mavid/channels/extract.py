"""The public entry point: a FlightLog -> one Channel (or the reason it is missing) per name."""

from __future__ import annotations

import numpy as np

from mavid.channels.dataflash import DataflashSources
from mavid.channels.grid import build_channel
from mavid.channels.mavlink import unwrap_roll
from mavid.channels.series import Channel, Series, Source, clean
from mavid.channels.spec import CHANNELS, RATE_CHANNELS, SPEC, TEXT_CHANNEL
from mavid.channels.tlog import TlogSources
from mavid.channels.ulog import UlogSources
from mavid.errors import ChannelError
from mavid.logs.flightlog import FlightLog


def available_channels(log: FlightLog) -> tuple[str, ...]:
    """Every channel name a log of this format can have."""
    return (TEXT_CHANNEL,) if log.format == "text" else CHANNELS + RATE_CHANNELS


def default_channels(log: FlightLog) -> tuple[str, ...]:
    """The channels analysed when none are named: the body-rate ones only when the log flies
    a mode in which they are a second-order link of the stick (ACRO)."""
    if log.format == "text":
        return (TEXT_CHANNEL,)
    from mavid.modes import link_for, mode_timeline

    tl = mode_timeline(log)
    rates = tuple(c for c in RATE_CHANNELS if tl.family is not None and any(
        link_for(tl.family, s.name, c, log.params).is_link for s in tl.spans))
    return CHANNELS + rates


def extract_channels(log: FlightLog, names: list[str] | tuple[str, ...] | None = None,
                     *, segment_kw: dict | None = None,
                     gate: bool = True) -> dict[str, Channel | ChannelError]:
    """Each requested channel as a Channel, or a ChannelError saying why it is missing.

    names: subset of available_channels (default: default_channels). Unknown names raise
    ChannelError. segment_kw: keyword overrides for mavid.segments.find_segments. gate: narrow
    each channel to the airborne time in modes where it is a second-order link of its stick
    (mavid.modes.gate); False gives the channels as mapped (what a live link builds).
    """
    allowed = available_channels(log)
    names = list(default_channels(log) if names is None else names)
    bad = [n for n in names if n not in allowed]
    if bad:
        raise ChannelError(f"unknown channel(s) {', '.join(bad)} for a {log.format} log; "
                           f"choose from {', '.join(allowed)}")
    if log.format == "text":
        return {TEXT_CHANNEL: _text_channel(log, segment_kw or {})}
    builder = {"tlog": TlogSources, "bin": DataflashSources, "ulg": UlogSources}.get(log.format)
    if builder is None:
        raise ChannelError(f"{log.path}: no channel extraction for format {log.format!r}")
    src = builder(log)
    out: dict[str, Channel | ChannelError] = {}
    for name in names:
        axis, _, resp, _ = SPEC[name]
        try:
            out[name] = channel_from(name, src.stick(axis), src.response(resp),
                                     armed=src.armed(), segment_kw=segment_kw)
            out[name].warnings[:0] = src.notes_for(axis, resp)
        except ChannelError as exc:
            out[name] = exc
    if gate:  # flight modes and phases: only airborne time in a mode where it is a link
        from mavid.modes.gate import gate_all

        gate_all(log, out, src, src.t0, segment_kw=segment_kw)
    return out


def channel_from(name: str, stick: Series, response: Series, *, armed: Series | None = None,
                 segment_kw: dict | None = None) -> Channel:
    """One channel from its stick axis and response as logged (both paths, batch and live):
    roll made continuous, the channel's stick sign applied, both put on one grid."""
    axis, sign, resp, unit = SPEC[name]
    y = response
    if resp == "roll":  # rolls through +-180 deg (flips) stay continuous
        y = Series(y.t, unwrap_roll(y.v), y.source, y.vehicle_clock)
    if sign != 1.0:
        label = stick.source[1:] if stick.source.startswith("-") else "-" + stick.source
        stick = Series(stick.t, sign * stick.v, label, stick.vehicle_clock)
    return build_channel(name, stick, y, unit, segment_kw or {}, armed)



def _text_channel(log: FlightLog, segment_kw: dict) -> Channel | ChannelError:
    tab = log.messages["TRIAL"]
    t, u, y = (np.asarray(tab[k], dtype=float) for k in ("t", "u", "y"))
    us, ys = clean(t, u, "trial u"), clean(t, y, "trial y")
    try:
        ch = build_channel(TEXT_CHANNEL, us, ys, "", segment_kw)
    except ChannelError as exc:
        return exc
    d = np.diff(us.t)
    if d.size and np.allclose(d, d[0], rtol=1e-3):
        # a uniform trial is used as it is, over its whole length (the paper's single transient)
        ch.t, ch.u, ch.y, ch.dt = us.t, us.v, ys.v, float(d[0])
        ch.valid = np.ones(us.t.size, bool)
        ch.source = Source("trial u", "trial y", text="trial columns u, y")
        ch.segments = [(float(us.t[0]), float(us.t[-1]))]
    return ch


