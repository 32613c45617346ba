"""A channel with one usable segment: its own fit (delay kept free, the output-error
reference when SRIVC ran away or stopped unconverged, or the filter-error model when it
wins) and the evidence of its two halves fitted apart (mavid.identify.segmented).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from mavid.errors import MavidError
from mavid.identify import noise
from mavid.identify.channel_result import channel_result, set_intervals
from mavid.identify.covariance import Z95
from mavid.identify.evidence import (
    VALIDATION_MARGIN,
    SegmentEvidence,
    Window,
    fit_with_evidence,
    problem_of,
    sane,
)
from mavid.identify.fem_select import choose, lone_joint
from mavid.identify.intervals import halves_sd
from mavid.identify.problem import default_max_delay
from mavid.identify.result import REASON_UNCONVERGED, Identification
from mavid.identify.trust import PARAMS, diverged

# A lone segment is split in two halves of at least this length [s] to earn trust.
MIN_HALF = 4.0


def lone_fit(own: Identification, w: Window, hold: str, max_delay: float | None,
              name: str) -> Identification:
    """The lone segment's fit: own, or when its delay was dropped as insignificant, the
    fit that keeps it free (in gusts or with a short window a real delay is often
    insignificant, and fixed at zero it goes into T: calm air T +6-8 %, its interval
    missing the truth); when the default fit diverged, the output-error reference
    (untrusted: slow, but a model with an interval where SRIVC gave none)."""
    from mavid.identify import identify

    ran_away = diverged(own)
    # an SRIVC step that stopped unconverged has no covariance to speak of (doublets in
    # severe gusts: such fits covered T/zeta/k 40/60/70 %, the others 94/95/91 %)
    stopped = REASON_UNCONVERGED in own.reason_codes
    if own.method == "default" and (ran_away or stopped):
        try:
            with np.errstate(all="ignore"):
                r = identify(*w, method="oe", input_hold=hold, name=name, max_delay=max_delay)
        except (MavidError, ValueError, ArithmeticError, np.linalg.LinAlgError):
            return own
        if r.T > 0 and not diverged(r) and (ran_away or r.fit_percent >= own.fit_percent):
            why = "diverged" if ran_away else "did not converge"
            r.warn(f"the default estimator {why} on this segment: the output-error "
                   "reference fit is reported")
            return r
        return own
    return _free_delay(own, w, hold, max_delay, name)


def _free_delay(own: Identification, w: Window, hold: str, max_delay: float | None,
                name: str) -> Identification:
    """own, or when its delay was dropped as insignificant, the fit that keeps it free."""
    from mavid.identify import identify

    if own.method != "default" or own.delay != 0.0:
        return own
    try:
        with np.errstate(all="ignore"):
            r = identify(*w, input_hold=hold, name=name, max_delay=max_delay,
                         select_delay=False)
    except (MavidError, ValueError, ArithmeticError, np.linalg.LinAlgError):
        return own
    return own if r.T <= 0 or diverged(r) else r


def lone_filter_error(own: Identification, w: Window, hold: str, max_delay: float | None,
                       e: SegmentEvidence, all_ev: list[SegmentEvidence]
                       ) -> Identification | None:
    """The lone segment's filter-error fit when it beats its own (mavid.identify.fem_select),
    as the channel's result (its intervals the model's; the halves may widen them). Also
    tried where the own fit reports white noise but its residual is coloured: the RIVC step
    that did not converge, or the output-error fallback (severe gusts, bench wind seed 0:
    13 of 225 lone fits, T/zeta/k medians 34/70/67 % off)."""
    if own.method not in ("default", "oe") or not (own.noise_model != "white"
                                                   or _coloured(own)):
        return None
    data = [problem_of(w, hold)]
    prob = data[0][0]
    jf = lone_joint(prob, own.T, own.zeta, own.k, own.delay)
    g = choose([prob], jf, default_max_delay(prob, max_delay))
    if g is jf or not sane(g, [e], [prob]):
        return None
    return channel_result(data, g, [], [e], all_ev, [w], [0])


def _coloured(own: Identification) -> bool:
    """Whether own's residual over its window is significantly coloured."""
    if own.y is None or own.y_model is None:
        return False
    e = np.asarray(own.y, float) - np.asarray(own.y_model, float)
    y = np.asarray(own.y, float) - float(np.mean(own.y))
    return bool(np.all(np.isfinite(e))) and noise.is_coloured([e], float(y @ y))


def lone_result(own: Identification, all_ev: list[SegmentEvidence]) -> Identification:
    """The channel's result from its one usable segment: that segment's own fit (the
    same estimator, noise model included; a joint refit from it can only drift), its
    intervals the model's with no evidence yet (Student t; the halves may widen them)."""
    half = {a: (getattr(own, f"{a}_ci")[1] - getattr(own, f"{a}_ci")[0]) / 2 for a in PARAMS}
    res = replace(own)  # its own lists (Identification.__post_init__)
    res.segments = [e.to_dict() for e in all_ev]
    res.interval_parts = {"model": half, "S": 0}
    set_intervals(res, None, 0)
    res.warn("one excitation segment only: no segment left out to validate on; "
             "intervals from its own fit and its two halves", untrustworthy=False)
    return res


def widen_by_halves(res: Identification, halves: list[Identification] | None) -> None:
    """A lone segment's intervals pooled with what its two halves' fits say (each weighed by
    its own interval, mavid.identify.intervals.halves_sd). For a
    filter-error fit that is their scatter around its estimate: the halves are RIVC fits,
    and where the whole segment's filter-error estimate lies outside both, that offset is
    evidence too (bench wind seed 0 at FEM_DOF 30: altitude zeta 1.275 beside halves of
    0.94 and 1.10, truth 1.085, was trusted 17.5 % off on their spread alone)."""
    if halves is not None:
        est = [tuple(getattr(r, a) for a in PARAMS) for r in halves]
        res.interval_parts["halves"] = [list(h) for h in est]
        fem = "filter-error" in res.noise_model
        around = tuple(getattr(res, a) for a in PARAMS) if fem else None
        model_sd = {a: h / Z95 for a, h in res.interval_parts["model"].items()}
        set_intervals(res, halves_sd(est, around, halves, model_sd), 1)


def split_half(res: Identification, w: Window, hold: str, max_delay: float | None,
                name: str) -> list[Identification] | None:
    """A lone segment earns trust on its own halves: each half fitted alone must agree with
    the other (within the intervals) and the model of one must predict the other. Returns
    the halves' own fits, None when they cannot be fitted."""
    from mavid.identify import identify

    t, u, y = w
    mid = t.size // 2
    halves = [(t[:mid], u[:mid], y[:mid]), (t[mid:], u[mid:], y[mid:])]
    if min(h[0].size for h in halves) < 20 or t[mid - 1] - t[0] < MIN_HALF:
        res.warn("one excitation segment only, too short to split: trust cannot be earned on "
                 "data the fit did not see")
        return None
    evs = []
    for h in halves:
        try:
            with np.errstate(all="ignore"):
                r = identify(*h, input_hold=hold, name=name)
        except (MavidError, ValueError, ArithmeticError, np.linalg.LinAlgError):
            r = None
        if r is None or not (r.T > 0 and math.isfinite(r.fit_percent)):
            res.warn("one excitation segment only, and a half of it cannot be identified "
                     "alone: trust cannot be earned")
            return None
        evs.append(SegmentEvidence(float(h[0][0]), float(h[0][-1]), own=r, used=True))
    with np.errstate(all="ignore"):
        jf, _ = fit_with_evidence([problem_of(h, hold) for h in halves], evs, max_delay,
                                   select=False)
    if jf is None or not all(e.agrees for e in evs) or any(
            not e.validation_fit_percent >= e.joint_fit_percent - VALIDATION_MARGIN
            for e in evs):
        v = ", ".join(f"{e.validation_fit_percent:.0f} %" for e in evs)
        res.warn("one excitation segment only, and its halves disagree or do not predict "
                 f"each other (predicted at {v}; max |z| "
                 f"{max(e.z for e in evs):.1f})")
    res.validation_fit_percent = float(np.mean([e.validation_fit_percent for e in evs]))
    return [e.own for e in evs]
