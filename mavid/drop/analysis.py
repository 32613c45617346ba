"""Payload drop: how each channel's dynamics changed across the drop, with the paper's physical
reading (the drop time from mavid.drop.events, else detected by mavid.detect).

Per channel: T, zeta, k before and after (mavid.identify.identify on the excited data of each
side, excluding GUARD s around the drop, or the detector's uncertainty interval), 95 % CIs,
relative shifts, z-tests of the differences, and the reading of paper section 3.1: with the
stiffness unchanged the inertia (or mass) ratio after/before is (T2/T1)^2, and with the damping
unchanged zeta2/zeta1 = T1/T2; the payload's share 1 - (T2/T1)^2. A drop should make T fall and
zeta rise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from mavid.channels import Channel
from mavid.detect import DEFAULT_THRESHOLD, Detection, change_profile, detect_change
from mavid.detect.refine import ChannelData, refine_change
from mavid.detect.scan import excited_mask
from mavid.drop.events import find_drop_event
from mavid.errors import ChannelError, MavidError
from mavid.identify import Identification, identify
from mavid.identify.covariance import Z95
from mavid.identify.segmented import identify_segments
from mavid.identify.trust import distrust_white_lone_in_gusts
from mavid.jsonsafe import finite_or_none as _fin
from mavid.logs.flightlog import FlightLog
from mavid.model import inertia_ratio, payload_fraction

MIN_SIDE_SEGMENT = 4.0  # s: shortest piece of an excitation segment used on one side
MAX_SIDE = 300.0  # [s] of data used on each side of a drop (nearest to it)
GUARD = 1.0  # s excluded on each side of a logged drop (the transition)
MIN_FIT_FOR_DETECTION = 50.0  # % whole-channel fit below which a channel is not scanned
#: Least output-error LR of the placed switch over no switch in the window (chi-square(1)
#: 95 %) for the placement to place the change; below it the scan's time and set stand.
#: (It used to refuse the detection at 10.8: that refused eligible drops in gusty air whose
#: scan set held the truth, while no no-drop flight or real log ever reached the test; the
#: false-alarm guards are the scan's threshold and support and the side fits' significance.)
OE_LEVEL = 3.84
PAYLOAD_DROP = "payload drop"
CHANGE_OF_DYNAMICS = "change of dynamics"



# =============================================================================================
# pre/post comparison
# =============================================================================================
@dataclass
class ChannelShift:
    """One channel's pre/post identification (either may be an error message)."""

    name: str
    pre: Identification | str
    post: Identification | str
    units: dict[str, str] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return isinstance(self.pre, Identification) and isinstance(self.post, Identification)

    def to_dict(self) -> dict:
        d: dict = {"name": self.name, "units": self.units}
        if not self.ok:
            d["pre"] = _side(self.pre)
            d["post"] = _side(self.post)
            d["error"] = "; ".join(s for s in (self.pre, self.post) if isinstance(s, str))
            d["significant"] = False
            return d
        d.update(compare(self.pre, self.post))
        return d


def _side(r: Identification | str) -> dict:
    if isinstance(r, str):
        return {"error": r}
    keep = ("T", "zeta", "k", "delay", "T_ci", "zeta_ci", "k_ci", "fit_percent", "t_start",
            "t_end", "n_samples", "noise_model", "validation_fit_percent", "trustworthy",
            "warnings")
    d = r.to_dict()
    return {k: d[k] for k in keep if k in d}


def _sd(ci: tuple[float, float]) -> float:
    lo, hi = ci
    s = (hi - lo) / (2.0 * Z95)
    return s if math.isfinite(s) and s > 0 else math.nan


def compare(pre: Identification, post: Identification) -> dict:
    """The JSON entry of one channel: pre/post, relative shifts, z-tests, physical reading."""
    out: dict = {"pre": _side(pre), "post": _side(post)}
    shift, absolute, z, overlap = {}, {}, {}, {}
    for p in ("T", "zeta", "k"):
        a, b = getattr(pre, p), getattr(post, p)
        sa, sb = _sd(getattr(pre, p + "_ci")), _sd(getattr(post, p + "_ci"))
        absolute[p] = _fin(b - a)
        shift[p] = _fin((b - a) / a) if a != 0 else None
        zz = (b - a) / math.hypot(sa, sb) if math.isfinite(sa) and math.isfinite(sb) else math.nan
        z[p] = _fin(zz)
        ca, cb = getattr(pre, p + "_ci"), getattr(post, p + "_ci")
        overlap[p] = bool(max(ca[0], cb[0]) <= min(ca[1], cb[1])) if all(
            math.isfinite(c) for c in (*ca, *cb)) else None
    out["shift"] = shift
    out["shift_abs"] = absolute
    out["z"] = z
    out["ci_overlap"] = overlap
    sig = {p: z[p] is not None and abs(z[p]) > Z95 for p in ("T", "zeta", "k")}
    out["significant_params"] = sig
    out["trustworthy"] = bool(pre.trustworthy and post.trustworthy)
    # an untrustworthy fit's interval says nothing: no claim of a shift from it (one
    # untrusted only because an interval is too wide for the trust bar still backs a shift
    # its intervals show)
    out["intervals_usable"] = bool(pre.intervals_usable and post.intervals_usable)
    out["significant"] = bool((sig["T"] or sig["zeta"]) and out["intervals_usable"])
    out["physical"] = physical_reading(pre, post)
    return out


def physical_reading(pre: Identification, post: Identification) -> dict:
    """Paper section 3.1 relations: inertia ratio, implied payload share, zeta consistency."""
    T1, T2, z1, z2 = pre.T, post.T, pre.zeta, post.zeta
    sT1, sT2 = _sd(pre.T_ci), _sd(post.T_ci)
    sz1, sz2 = _sd(pre.zeta_ci), _sd(post.zeta_ci)
    ratio = inertia_ratio(T1, T2)
    # delta method: d ln r = 2 (d ln T2 - d ln T1)
    s_ratio = ratio * 2.0 * math.hypot(sT1 / T1, sT2 / T2)
    zr_obs = z2 / z1 if z1 > 0 else math.nan
    s_obs = abs(zr_obs) * math.hypot(sz1 / z1, sz2 / z2) if z1 > 0 and z2 > 0 else math.nan
    zr_pred = T1 / T2
    s_pred = zr_pred * math.hypot(sT1 / T1, sT2 / T2)
    s_diff = math.hypot(s_obs, s_pred)
    consistent = (abs(zr_obs - zr_pred) <= Z95 * s_diff) if math.isfinite(s_diff) else None
    t_falls, z_rises = T2 < T1, z2 > z1
    frac = payload_fraction(T1, T2)
    if t_falls and z_rises:
        text = (f"T fell {100 * (1 - T2 / T1):.1f} % and zeta rose {100 * (z2 / z1 - 1):.1f} %, "
                f"as the paper predicts for a drop: inertia after/before {ratio:.3f} "
                f"({100 * frac:.1f} % left with the payload)")
    else:
        text = ("T " + ("fell" if t_falls else "rose") + ", zeta " +
                ("rose" if z_rises else "fell") + ": not the paper's drop signature "
                "(T falls, zeta rises)")
    if consistent is not None:
        text += ("; the zeta change is consistent with unchanged damping (zeta2/zeta1 = T1/T2)"
                 if consistent else "; the zeta change differs from unchanged damping's T1/T2")
    return {
        "inertia_ratio": _fin(ratio),
        "inertia_ratio_ci": [_fin(ratio - Z95 * s_ratio), _fin(ratio + Z95 * s_ratio)],
        "payload_fraction": _fin(frac),
        "payload_fraction_ci": [_fin(frac - Z95 * s_ratio), _fin(frac + Z95 * s_ratio)],
        "zeta_ratio": _fin(zr_obs),
        "zeta_ratio_predicted": _fin(zr_pred),
        "zeta_consistent": consistent,
        "k_ratio": _fin(post.k / pre.k) if pre.k != 0 else None,
        "T_falls": bool(t_falls),
        "zeta_rises": bool(z_rises),
        "paper_directions": bool(t_falls and z_rises),
        "reading": text,
    }


def _side_window(ch: Channel, lo: float, hi: float,
                 near: str = "") -> tuple[float, float] | None:
    """The span of the channel's excitation segments clipped to [lo, hi] (None if none),
    at most MAX_SIDE seconds long on the side `near` the drop ('end' or 'start') so an
    hour-long log costs no more than a short one."""
    segs = [(max(a, lo), min(b, hi)) for a, b in ch.segments
            if min(b, hi) - max(a, lo) >= MIN_SIDE_SEGMENT]
    if not segs:
        return None
    a, b = segs[0][0], segs[-1][1]
    if near == "end":
        a = max(a, b - MAX_SIDE)
    elif near == "start":
        b = min(b, a + MAX_SIDE)
    return a, b


def identify_side(ch: Channel, lo: float, hi: float, side: str,
                  method: str = "default") -> Identification | str:
    """Batch estimate of one side of the drop, or the reason there is none."""
    if hi - lo < 1.0:
        return f"no data {side} the drop yet"
    win = _side_window(ch, lo, hi, "end" if side == "before" else "start")
    if win is None:
        return f"no stick excitation {side} the drop ({lo:.1f}-{hi:.1f} s)"
    t, u, y = ch.window(*win)
    if t.size < 20:
        return f"too little valid data {side} the drop ({win[0]:.1f}-{win[1]:.1f} s)"
    name = f"{ch.name} {side} the drop"
    if method == "default":  # every segment of the side in one joint fit (issue 11)
        wins = [w for w in (ch.window(max(a, win[0]), min(b, win[1])) for a, b in ch.segments
                            if min(b, win[1]) - max(a, win[0]) >= MIN_SIDE_SEGMENT)
                if w[0].size >= 20]
        res = identify_segments(wins, name=name)[0] if wins else None
        if res is not None:
            return res
    try:
        return identify(t, u, y, method=method, name=name)
    except MavidError as exc:
        return str(exc)


@dataclass
class DropAnalysis:
    """Drop time t [s since log start], its source ('event' or 'detected'), the description,
    the detector's outcome (when it ran) and every channel's shift."""

    t: float
    source: str
    detail: str
    excluded: tuple[float, float]
    channels: list[ChannelShift]
    detection: Detection | None = None
    kind: str = PAYLOAD_DROP  # or CHANGE_OF_DYNAMICS (see drop_physics)
    physics: str = ""

    def to_dict(self) -> dict:
        d: dict = {"t": self.t, "source": self.source, "detail": self.detail,
                   "kind": self.kind, "physics": self.physics,
                   "excluded": [self.excluded[0], self.excluded[1]],
                   "channels": [c.to_dict() for c in self.channels]}
        if self.detection is not None:
            d["detection"] = self.detection.to_dict()
        return d


def shifts_at(channels: dict[str, Channel | ChannelError], lo: float, hi: float,
              method: str = "default") -> list[ChannelShift]:
    """Pre ([start, lo]) / post ([hi, end]) identification of every extracted channel."""
    out = []
    for name, ch in channels.items():
        if not isinstance(ch, Channel):
            continue
        pre = identify_side(ch, float(ch.t[0]), lo, "before", method)
        post = identify_side(ch, hi, float(ch.t[-1]), "after", method)
        if isinstance(pre, str) and isinstance(post, str) and not ch.segments:
            continue  # a channel nobody flew says nothing about the drop
        out.append(ChannelShift(name, pre, post, ch.units))
    return out


def detect_drop(channels: dict[str, Channel | ChannelError],
                threshold: float = DEFAULT_THRESHOLD) -> Detection:
    """Offline change search over every channel that a single model fits (mavid.detect):
    the joint scan of the whitened refined-IV regressions (mavid.detect.scan) bounds it and the
    whitened output-error switch (mavid.detect.refine) places it; `Detection.t` is
    the change time, `interval` where the data allow it to be (95 %)."""
    profiles, data = [], []
    for name, ch in channels.items():
        if not isinstance(ch, Channel) or not ch.segments:
            continue
        w = np.zeros(ch.t.size, bool)
        for a, b in ch.segments:
            w |= (ch.t >= a) & (ch.t <= b)
        w &= ch.valid
        lo, hi = ch.segments[0][0], ch.segments[-1][1]
        # Bandwidth and delay hints only: the first MAX_SIDE seconds of manoeuvres suffice.
        t, u, y = ch.window(lo, min(hi, lo + MAX_SIDE))
        if t.size < 50:
            continue
        try:
            r = identify(t, u, y, name=name)
        except MavidError:
            continue
        if not (r.fit_percent >= MIN_FIT_FOR_DETECTION and r.T > 0):
            continue
        w &= excited_mask(ch.u, ch.dt, ch.valid)
        profiles.append(change_profile(ch.t, ch.u, ch.y, bandwidth=1.0 / r.T,
                                       delay=max(r.delay, 0.0), weights=w, name=name,
                                       model=r.model))
        data.append(ChannelData(name, ch.t, ch.u, ch.y, w, ch.valid, r.T, max(r.delay, 0.0),
                                profiles[-1].peak[0]))
    det = detect_change(profiles, threshold)
    if det.detected:
        # The scan's filter smears a change over ~2T after it: look from before its bound.
        lead = 2.0 + 2.0 * max(d.T for d in data)
        place = refine_change(data, det.interval[0] - lead, det.interval[1] + 1.0)
        # When switching between the side models explains the window no better than either
        # alone (gain < OE_LEVEL), the change lies where the window's data cannot place it
        # (e.g. before a sweep whose start the post model already explains): the scan's time
        # and set stand, and the side fits' significance and physics (analyse_drop) decide.
        if place is not None and place.gain >= OE_LEVEL:
            det.t_coarse, det.coarse_interval = det.t, det.interval
            det.placed_interval = place.core
            det.placement = replace(place, fits={})  # its posterior, not the side fits
            det.t, det.interval = place.t, (place.lo, place.hi)
    return det


def analyse_drop(log: FlightLog | None, channels: dict[str, Channel | ChannelError], *,
                 t_drop: float | None = None, threshold: float = DEFAULT_THRESHOLD,
                 method: str = "default",
                 detection: Detection | None = None) -> DropAnalysis | None:
    """The drop (logged, given as t_drop [s since log start], or detected) and its shifts;
    None when the log records none and the detector finds none. detection: detect_drop's
    outcome on these channels when the caller has it (not searched again)."""
    ev = find_drop_event(log) if (log is not None and t_drop is None) else None
    if t_drop is not None:
        t, source, detail, det = t_drop, "event", "given drop time", None
        excl = (t - GUARD, t + GUARD)
    elif ev is not None:
        t, source, detail, det = ev.t, "event", ev.text, None
        excl = (t - GUARD, t + GUARD)
    else:
        det = detection if detection is not None else detect_drop(channels, threshold)
        if not det.detected:
            return None
        t, source = det.t, "detected"
        a, b = det.interval
        # the side fits leave out the transition where the placement with the side fits as
        # fitted puts it (the reported set, widened by their uncertainty, would cost the
        # post fit its first manoeuvres and the report its significance)
        pa, pb = det.placed_interval if math.isfinite(det.placed_interval[0]) else (a, b)
        excl = (min(pa, t - GUARD), max(pb, t + GUARD))
        detail = (f"change of dynamics detected (joint likelihood ratio {det.stat:.0f} > "
                  f"{det.threshold:.0f}); the data place it between {a:.2f} and {b:.2f} s "
                  f"(95 %)")
    shifts = shifts_at(channels, excl[0], excl[1], method)
    distrust_white_lone_in_gusts(side for c in shifts for side in (c.pre, c.post))
    kind, physics = PAYLOAD_DROP, ""
    if source == "detected":
        if not any(any(_backs(c)[:2]) for c in shifts):
            # A change statistic alone is not a drop: without one channel whose before/after
            # fits differ significantly (fits whose intervals may back it, see _backs) there
            # is nothing to report (real logs with model mismatch can raise the statistic).
            return None
        kind, physics = drop_physics(shifts, gusty=True)
    return DropAnalysis(float(t), source, detail, (float(excl[0]), float(excl[1])), shifts, det,
                        kind, physics)


def _gust_usable(r: Identification) -> bool:
    """Intervals that may back a detected change's shift: usable ones, or those of a fit
    distrusted only for its fit % below the trust bar (in gusts the disturbance's share of
    the response lowers it even for the right model), for a T shorter than two samples (a
    10 Hz log of a 0.2 s roll: T's own interval says how well the data place it) or for an
    imprecise interval, whose fit and T precision still pass what the placement itself
    needs (mavid.detect.refine)."""
    from mavid.detect.refine import MAX_REL_T_CI, MIN_REFINE_FIT
    from mavid.identify.result import REASON_IMPRECISE, REASON_LOW_FIT, REASON_UNRESOLVED

    if r.intervals_usable:
        return True
    codes = set(r.reason_codes)
    lo, hi = r.T_ci
    return bool(codes & {REASON_LOW_FIT, REASON_UNRESOLVED}
                and codes <= {REASON_LOW_FIT, REASON_IMPRECISE, REASON_UNRESOLVED}
                and r.fit_percent > MIN_REFINE_FIT and r.T > 0 and math.isfinite(hi - lo)
                and (hi - lo) / r.T <= MAX_REL_T_CI)


def _backs(c: ChannelShift, gusty: bool = True) -> tuple[bool, bool, dict]:
    """(T shift significant, zeta shift significant, relative shifts) of one channel, with
    fits whose intervals may back a shift: intervals_usable, and for T (whose precision it
    checks) with gusty also _gust_usable."""
    if not c.ok:
        return False, False, {}
    d = c.to_dict()
    ok = d["intervals_usable"]
    ok_T = ok or (gusty and _gust_usable(c.pre) and _gust_usable(c.post))
    sig = d["significant_params"]
    return bool(ok_T and sig["T"]), bool(ok and sig["zeta"]), d["shift"]


def drop_physics(shifts: list[ChannelShift], gusty: bool = False) -> tuple[str, str]:
    """(kind, why) of a detected change: a payload drop lowers the inertia or mass, so T
    falls on every channel whose T shifted significantly (zeta rises with the damping
    unchanged); any significant rise of T, or a significant fall of zeta with T, is the other
    way round (a payload picked up, a different airframe or mode): a change of dynamics.
    gusty: T shifts of fits distrusted only for a low fit % (_gust_usable) count, both ways."""
    falls, against = [], []
    for c in shifts:
        sig_T, sig_z, sh = _backs(c, gusty)
        if sig_T and sh["T"] is not None:
            (falls if sh["T"] < 0 else against).append(f"{c.name} T {100 * sh['T']:+.0f} %")
        if sig_z and sh["zeta"] is not None and sh["zeta"] < 0:
            against.append(f"{c.name} zeta {100 * sh['zeta']:+.0f} %")
    if against or not falls:
        why = ", ".join(against) if against else "no channel's T fell significantly"
        return CHANGE_OF_DYNAMICS, f"not a payload drop's signature (T falls, zeta rises): {why}"
    return PAYLOAD_DROP, f"T fell on every affected channel ({', '.join(falls)})"


def drop_report(log: FlightLog | None, channels: dict[str, Channel | ChannelError],
                **kw) -> dict | None:
    """JSON-ready drop report (see analyse_drop), None when there is no drop."""
    a = analyse_drop(log, channels, **kw)
    return None if a is None else a.to_dict()
