"""Identify every channel of a flight log that has stick excitation: logs -> channels ->
estimator -> one report.

Per channel, the estimator runs on each excitation segment (the MAX_SEGMENTS most excited ones,
ranked by the stick's standard deviation). With the default method the reported result is
the joint fit of all identified segments (mavid.identify.segmented: common T, zeta, k,
delay, each segment its own trim and initial state, leave-one-segment-out validation,
intervals never narrower than the segments' scatter); `n_agree` counts the segments that
agree with the others. Other methods (and a joint fit that fails) report the best segment:
the highest fit among trustworthy results, else the highest fit of any, `n_agree` then
counting the segments whose T is within AGREE_T_REL and zeta within AGREE_ZETA_ABS of it.
`t0`/`t1` replace the segments by one window.

The report's dictionary has a `drop` entry (None here) that a payload-drop analysis can fill in
later: `add_section(report, "drop", value)`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mavid.channels import Channel, default_channels, extract_channels, log_span
from mavid.errors import ChannelError, MavidError
from mavid.identify import Identification, identify
from mavid.identify.segmented import identify_segments
from mavid.identify.trust import distrust_white_lone_in_gusts
from mavid.jsonsafe import json_safe
from mavid.logs import FlightLog, load
from mavid.resolution import bound_fast
from mavid.segments import (
    DEFAULT_MIN_LENGTH,
    DEFAULT_THRESHOLD,
    DEFAULT_WINDOW,
    excitation,
    rolling_std,
)

MAX_SEGMENTS = 8
AGREE_T_REL = 0.3
AGREE_ZETA_ABS = 0.3


@dataclass
class ChannelResult:
    """Outcome for one channel: `result` (best segment) or `error` ('not identifiable: ...')."""

    name: str
    channel: Channel | None = None
    result: Identification | None = None
    error: str | None = None
    segment_results: list[tuple[tuple[float, float], Identification | str]] = field(
        default_factory=list)
    n_segments: int = 0
    n_identified: int = 0
    n_agree: int = 0
    warnings: list[str] = field(default_factory=list)
    segment: object = None  # mavid.modes.gate.SegmentInfo of the reported segment
    frequency: dict | None = None  # mavid.frequency.channel: measured response vs the model
    response: object = field(default=None, repr=False)  # its FrequencyResponse (plots)

    def _modes(self) -> dict:
        """mode / expected_k of the reported fit (null when unknown), excluded segments."""
        info = self.segment
        d = {"mode": getattr(info, "mode", None),
             "expected_k": getattr(info, "expected_k", None),
             "expected_k_basis": (info.link.basis or None) if info is not None else None}
        ch = self.channel
        if ch is not None and getattr(ch, "excluded", None):
            d["excluded_segments"] = list(ch.excluded)
        if ch is not None and getattr(ch, "not_links", None):
            d["not_a_link_in"] = dict(ch.not_links)
        return d

    def to_dict(self) -> dict:
        if self.result is None:
            d: dict = {"name": self.name, "error": self.error or "not identifiable"}
            if self.channel is not None:
                d["source"] = str(self.channel.source)
            d.update(self._modes())
            if self.warnings:
                d["warnings"] = list(self.warnings)
            return d
        r = self.result.to_dict()
        d = {"name": self.name}
        d.update(r)
        d["warnings"] = list(self.warnings) + list(r.get("warnings", []))
        ch = self.channel
        d["units"] = ch.units if ch is not None else {}
        d["source"] = str(ch.source) if ch is not None else ""
        d["dt"] = ch.dt if ch is not None else None
        d["segments"] = {"found": self.n_segments, "identified": self.n_identified,
                         "agree": self.n_agree}
        d.update(self._modes())
        if self.frequency is not None:
            d["frequency"] = self.frequency
        return d


@dataclass
class AnalysisReport:
    """Everything `mavid analyze` shows, for one log."""

    path: str
    format: str
    duration: float
    log: FlightLog
    channels: list[ChannelResult]
    method: str = "default"
    elapsed: dict[str, float] = field(default_factory=dict)
    sections: dict[str, object] = field(default_factory=lambda: {"drop": None})
    drop_analysis: object = None  # mavid.drop.DropAnalysis when a drop was found
    channel_data: dict | None = None

    def to_dict(self) -> dict:
        d = {
            "file": self.path,
            "format": self.format,
            "duration": self.duration,
            "sysid": self.log.sysid,
            "vehicle_type": self.log.vehicle_type,
            **_identity(self.log),
            "method": self.method,
            "parse": self.log.stats.summary(),
            "parse_notes": list(self.log.stats.notes),
            "warnings": list(self.log.warnings),
            "channels": [c.to_dict() for c in self.channels],
        }
        d.update(self.sections)
        return json_safe(d)


def flight_section(log: FlightLog, chans: dict) -> dict | None:
    """The mode timeline and flight phases the channels were gated with (JSON form, times
    since the log start); None for a text trial."""
    if log.format == "text":
        return None
    ctx = next((c.context for c in chans.values() if getattr(c, "context", None) is not None),
               None)
    if ctx is None:
        from mavid.modes import mode_timeline

        return {"modes": mode_timeline(log).to_dict(_origin(log)),
                "phases": {"source": "no channel data", "known": False, "airborne": []}}
    return ctx.to_dict()


def _origin(log: FlightLog) -> float:
    return log.t0  # the channels' t = 0


def _identity(log: FlightLog) -> dict:
    """The board's unique id and where it came from (None when the log has none)."""
    from mavid.logs.identity import board_uid

    uid = board_uid(log)
    return {"vehicle_uid": uid[0] if uid else None,
            "vehicle_uid_source": uid[1] if uid else None}


def add_section(report: AnalysisReport, name: str, value: object) -> None:
    """Attach an extra top-level entry (e.g. 'drop') to the report's dictionary."""
    report.sections[name] = value


def log_duration(log: FlightLog) -> float:
    """Span of the log's data [s]."""
    lo, hi = log_span(log)
    return hi - lo


def analyze_log(path: str | Path, *, channels: list[str] | None = None, t0: float | None = None,
                t1: float | None = None, sysid: int | None = None, method: str = "default",
                progress: bool = False, log: FlightLog | None = None,
                drop: bool = True, frequency: bool = True) -> AnalysisReport:
    """Load (unless `log` is given), extract channels, identify each, and (drop=True) report
    the payload drop; never raises for a channel that cannot be identified (its
    ChannelResult carries the reason)."""
    tic = time.perf_counter()
    log = log if log is not None else load(path, sysid=sysid, progress=progress)
    t_load = time.perf_counter() - tic
    names = list(channels) if channels else list(default_channels(log))
    chans = extract_channels(log, names)
    t_chan = time.perf_counter() - tic - t_load
    # a release splits the flight, logged or detected: one joint fit must not mix the two
    # vehicles, so the drop is found before the channel table
    found, t_drop = _find_drop(log, chans, method) if drop else (None, 0.0)
    split = None if found is None else found.t
    what = "payload release" if found is None else _split_name(found)
    results = [identify_channel(name, chans[name], t0=t0, t1=t1, method=method, split=split,
                                split_name=what)
               for name in names]
    # turbulence acts on every channel: a fit anywhere in the flight that needed the
    # input-disturbance model says so for the lone white fits everywhere else
    sides = [] if found is None else [s for c in found.channels for s in (c.pre, c.post)]
    distrust_white_lone_in_gusts([r.result for r in results] + sides)
    t_id = time.perf_counter() - tic - t_load - t_chan
    report = AnalysisReport(str(path), log.format, log_duration(log), log, results, method,
                            {"load": t_load, "channels": t_chan, "identify": t_id})
    report.channel_data = chans
    add_section(report, "flight", flight_section(log, chans))
    if frequency:  # the model checked against the measured frequency response (issue 16)
        from mavid.frequency.channel import attach_frequency

        attach_frequency(report)
    if drop:
        attach_drop(report, chans, method, found=found)
        report.elapsed["drop"] += t_drop
    return report


def _split_name(found) -> str:
    """How a joint fit's warning names the split: a logged release, or what was detected."""
    if found.source == "event":
        return "payload release"
    return f"detected {found.kind}"


def _find_drop(log: FlightLog, chans: dict, method: str) -> tuple[object, float]:
    """(the DropAnalysis of the log: its release event, else the detector's, or None; the
    seconds it took)."""
    from mavid.drop import analyse_drop

    tic = time.perf_counter()
    found = analyse_drop(log, chans, method=method)
    return found, time.perf_counter() - tic


_UNSET = object()  # attach_drop: no analysis given


def attach_drop(report: AnalysisReport, chans: dict | None = None,
                method: str = "default", found: object = _UNSET) -> None:
    """Find the payload drop (log event, else detected) and add its pre/post report as the
    'drop' section; the DropAnalysis itself (for plots) goes to report.drop_analysis.
    found: an analyse_drop result already computed on these channels."""
    from mavid.drop import analyse_drop

    tic = time.perf_counter()
    if chans is None:
        chans = extract_channels(report.log)
    report.channel_data = chans
    report.drop_analysis = (analyse_drop(report.log, chans, method=method)
                            if found is _UNSET else found)
    add_section(report, "drop", None if report.drop_analysis is None
                else report.drop_analysis.to_dict())
    report.elapsed["drop"] = time.perf_counter() - tic


def identify_channel(name: str, ch: Channel | ChannelError, *, t0: float | None = None,
                     t1: float | None = None, method: str = "default",
                     split: float | None = None,
                     split_name: str = "payload release") -> ChannelResult:
    """Identify one channel on its segments (or on [t0, t1]) and keep the best result;
    `split` [s, channel time] is a known payload release: the joint fit then takes the
    segments of one side only (the drop report fits both); `split_name` is how warnings name
    it ('payload release' when logged, 'detected payload drop' / '... change of dynamics')."""
    if isinstance(ch, ChannelError):
        return ChannelResult(name, error=f"not identifiable: {ch}")
    out = ChannelResult(name, channel=ch, warnings=list(ch.warnings))
    if t0 is not None or t1 is not None:
        lo = ch.t[0] if t0 is None else max(t0, ch.t[0])
        hi = ch.t[-1] if t1 is None else min(t1, ch.t[-1])
        if hi <= lo:
            out.error = (f"not identifiable: the window {_fmt_window(t0, t1)} does not overlap "
                         f"the channel's data ({ch.t[0]:.1f}-{ch.t[-1]:.1f} s)")
            return out
        segs = [(float(lo), float(hi))]
        ch = _with_window_info(ch, segs[0], out)
    else:
        segs = list(ch.segments)
        if not segs:
            out.error = f"not identifiable: {_no_excitation_reason(ch)}"
            return out
    yv = ch.y[ch.valid]
    if yv.size and float(np.ptp(yv)) <= 1e-9 * max(1.0, float(np.abs(yv).max())):
        resp = ch.source.y
        out.error = f"not identifiable: the response ({resp}) is constant ({yv[0]:g} {ch.y_unit})"
        return out
    out.n_segments = len(segs)
    ranked = sorted(segs, key=lambda s: -excitation(ch.t, ch.u, s))[:MAX_SEGMENTS]
    if len(segs) > MAX_SEGMENTS:
        out.warnings.append(f"identified the {MAX_SEGMENTS} most excited of {len(segs)} segments")
    wins, order = [], sorted(ranked)
    for seg in order:
        t, u, y = ch.window(*seg)
        wins.append((t, u, y))
        try:
            with np.errstate(all="ignore"):
                res = identify(t, u, y, method=method)
            _check_gain(res, getattr(ch, "segment_info", {}).get(seg))
            out.segment_results.append((seg, res))
        except MavidError as exc:
            out.segment_results.append((seg, str(exc)))
        except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
            # numerical breakdown on odd real data: reported for this segment, not raised
            out.segment_results.append((seg, f"estimator failed ({type(exc).__name__}: {exc})"))
    ok = [r for _, r in out.segment_results
          if isinstance(r, Identification) and math.isfinite(r.fit_percent)]
    out.n_identified = len(ok)
    if not ok:
        errs = [r for _, r in out.segment_results if isinstance(r, str)]
        why = errs[0] if errs else "no finite fit"
        n = len(out.segment_results)
        out.error = (f"not identifiable: the estimator failed on "
                     f"{'the only segment' if n == 1 else f'all {n} segments'} ({why})")
        return out
    if method == "default":
        _joint(out, ch, order, wins, split, split_name)
        if out.result is not None:
            return out
    trusted = [r for r in ok if r.trustworthy]
    best = max(trusted or ok, key=lambda r: r.fit_percent)
    if method == "default":  # the joint fit failed: nothing validates the best segment
        best.warn("the joint fit of the channel's segments failed: the best single segment "
                  "is reported, its trust not earned on data it did not see")
    out.result = best
    info = {id(r): s for s, r in out.segment_results}
    out.segment = getattr(ch, "segment_info", {}).get(info.get(id(best)))
    out.n_agree = sum(1 for r in ok if _agrees(r, best))
    return out


def _with_window_info(ch: Channel, seg: tuple[float, float], out: ChannelResult) -> Channel:
    """The channel with the mode/link of a user's window as its one segment's info, so the
    window's fit carries mode and expected_k and is judged against them like a segment's."""
    from dataclasses import replace

    from mavid.modes.gate import window_info

    info, why = window_info(ch, *seg)
    if why:
        out.warnings.append(why)
    return ch if info is None else replace(ch, segment_info={seg: info})


def _side_of(seg: tuple[float, float], split: float | None) -> str:
    """'' without a split, else which side of the release the segment lies on."""
    if split is None:
        return ""
    return "before" if seg[1] <= split else "after" if seg[0] >= split else "across"


def _joint(out: ChannelResult, ch: Channel, segs: list, wins: list,
           split: float | None = None, split_name: str = "payload release") -> None:
    """The channel's model from all its identified segments flown in one mode at once
    (common T, zeta, k, delay; each segment its own trim and initial state), with
    leave-one-segment-out validation and the segments' agreement (mavid.identify.segmented).
    With segments in several modes (different links, different k) the mode with the most
    identified segments is fitted; the others are named in a warning. Likewise with a
    known release (`split`): the side with more segments (before on a tie); segments
    across it are left out."""
    infos = getattr(ch, "segment_info", {})
    own = [r if isinstance(r, Identification) else None for _, r in out.segment_results]
    groups: dict[tuple[str, str], list[int]] = {}  # (mode, side of the release) -> segments
    across = 0
    for i, seg in enumerate(segs):
        if own[i] is None:
            continue
        side = _side_of(seg, split)
        if side == "across":
            across += 1
            continue
        info = infos.get(seg)
        groups.setdefault((info.mode if info is not None else "", side), []).append(i)
    if not groups:
        return
    mode, side = max(groups, key=lambda g: (len(groups[g]), g[1] != "after"))
    idx = groups[(mode, side)]
    try:
        with np.errstate(all="ignore"):
            res, ev = identify_segments([wins[i] for i in idx], name=out.name,
                                        own=[own[i] for i in idx])
    except (MavidError, ValueError, ArithmeticError, np.linalg.LinAlgError):
        return
    if res is None:
        return
    other_side = across + sum(len(v) for (m, s), v in groups.items() if m == mode and s != side)
    if other_side:
        res.warn(f"{other_side} segment(s) not {side} the {split_name} at {split:.2f} s "
                 f"left out of the joint fit (the drop report fits each side)",
                 untrustworthy=False)
    others = sorted({m for m, _ in groups} - {mode})
    if others:
        n = sum(len(v) for (m, _), v in groups.items() if m != mode)
        res.warn(f"{n} segment(s) flown in {', '.join(others)} left out of the joint {mode} fit",
                 untrustworthy=False)
    out.segment = infos.get(segs[idx[0]])
    # T below what the samples resolve: T_upper, k/delay on their own evidence
    # (every identified segment of the group: a fit that ran away on T is no verdict on k)
    bound_fast(res, [wins[i] for i in idx])
    _check_gain(res, out.segment)
    out.result = res
    for _, r in out.segment_results:  # a lone segment's own checks earn it no trust
        if isinstance(r, Identification) and r.trustworthy:
            r.warn("a single segment's own fit: its trust is not earned on data it did not "
                   "see (the channel's result is the joint fit of its segments)")
    out.n_agree = sum(1 for e in ev if e.used and e.agrees)


def _check_gain(res: Identification, info) -> None:
    """A fit whose k contradicts what the log's parameters predict for the segment's flight
    mode (sign, or beyond a factor of 2) is not trustworthy; the warning says why."""
    from mavid.modes import plausibility

    if info is None:
        return
    why = plausibility(res.k, info.expected_k, info.link)
    if why:
        res.warn(why)


def _agrees(r: Identification, best: Identification) -> bool:
    return (abs(r.T - best.T) <= AGREE_T_REL * abs(best.T)
            and abs(r.zeta - best.zeta) <= AGREE_ZETA_ABS)


def _fmt_window(t0: float | None, t1: float | None) -> str:
    a = "start" if t0 is None else f"{t0:g} s"
    b = "end" if t1 is None else f"{t1:g} s"
    return f"{a}..{b}"


def _gate_reason(ch: Channel) -> str | None:
    """Why the mode/phase gate left no segment (None when the gate is not the reason)."""
    links = getattr(ch, "link_modes", None)
    if links is None:
        return None
    not_links = getattr(ch, "not_links", {})
    if not links and not_links:
        parts = "; ".join(f"{m}: {r}" for m, r in sorted(not_links.items()))
        return f"not a second-order link of its stick in any mode of the log ({parts})"
    excluded = getattr(ch, "excluded", [])
    if excluded:
        more = f" (and {len(excluded) - 1} more)" if len(excluded) > 1 else ""
        return f"every segment excluded for cross-coupling: {excluded[0]}{more}"
    if not ch.valid.any():
        return (f"no airborne, armed time in {', '.join(links)}, the modes where it is a "
                "second-order link of its stick")
    return None


def _no_excitation_reason(ch: Channel) -> str:
    gated = _gate_reason(ch)
    if gated:
        return gated
    stick = ch.source.u
    rules = getattr(ch, "segment_rules", None) or {}  # the channel's time scale (gate)
    window = rules.get("window", DEFAULT_WINDOW)
    min_length = rules.get("min_length", DEFAULT_MIN_LENGTH)
    if ch.armed_fraction == 0.0:
        n = max(round(window / ch.dt), 2)
        peak = float(np.max(rolling_std(ch.u, n)))
        moved = ("no stick excitation either" if peak <= DEFAULT_THRESHOLD else
                 f"the stick moves (rolling std up to {peak:.3f})")
        return (f"the vehicle is disarmed throughout the {ch.duration:.0f} s of stick/response "
                f"overlap; {moved} ({stick} spans {ch.u.min():+.2f}..{ch.u.max():+.2f})")
    if not ch.valid.any():
        return "stick and response never have valid data at the same time"
    n = max(round(window / ch.dt), 2)
    peak = float(np.max(rolling_std(ch.u, n, ch.valid)[ch.valid]))
    u = ch.u[ch.valid]
    if peak <= DEFAULT_THRESHOLD:
        return (f"no stick excitation: the stick ({stick}) spans {u.min():+.2f}..{u.max():+.2f} "
                f"and its {window:g} s rolling std peaks at {peak:.3f} "
                f"(> {DEFAULT_THRESHOLD:g} needed)")
    return (f"the stick ({stick}) moves (rolling std up to {peak:.3f}) but never for the "
            f"{min_length:g} s of valid data a segment needs")
