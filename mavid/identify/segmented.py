"""One channel from all its excitation segments: the joint fit and the evidence around it.

    res, evidence = identify_segments([(t, u, y), ...], name="roll")

Each segment is first identified alone (mavid.identify.identify: its own estimate, the
scatter that is evidence). The channel's model is then the joint multi-segment (R)IVC fit
(mavid.identify.joint: common T, zeta, k, delay; each segment its own trim and initial
state; the AR noise model when the residual is coloured). With two or more segments every
segment is left out once: the model fitted without it predicts it (`validation_fit_percent`),
its own estimate is compared with the others' (a segment that disagrees is caught, and with
three or more segments left out of the final fit), and the leave-one-out estimates give the
segment jackknife variance. The 95 % intervals pool the model covariance with that evidence
(mavid.identify.intervals); a lone segment's evidence is its two halves fitted apart.

Modules by job: mavid.identify.evidence (segments as problems, the joint fit, the
leave-one-out evidence), mavid.identify.channel_result (intervals, validation, the result),
mavid.identify.lone (a channel with one usable segment); this one drives them.
"""

from __future__ import annotations

import math

import numpy as np

from mavid.errors import MavidError
from mavid.identify.channel_result import channel_result
from mavid.identify.evidence import (
    SegmentEvidence,
    Window,
    fit_with_evidence,
    problem_of,
)
from mavid.identify.lone import (
    lone_filter_error,
    lone_fit,
    lone_result,
    split_half,
    widen_by_halves,
)
from mavid.identify.result import Identification
from mavid.identify.trust import diverged

__all__ = ["identify_segments", "SegmentEvidence", "Window"]


def identify_segments(windows: list[Window], *, name: str = "data", input_hold: str = "zoh",
                      max_delay: float | None = None,
                      own: list[Identification | str] | None = None,
                      ) -> tuple[Identification | None, list[SegmentEvidence]]:
    """The joint model of all windows (t [s], u, y on one uniform step) and each segment's
    evidence; None when no segment can be identified. `own`: the segments' single fits
    when already known (else computed with the default method)."""
    from mavid.identify import identify  # the package entry point (imports this module)

    ev: list[SegmentEvidence] = []
    for i, (t, u, y) in enumerate(windows):
        e = SegmentEvidence(float(t[0]), float(t[-1])) if t.size else SegmentEvidence(0, 0)
        r = own[i] if own is not None else None
        if r is None:
            try:
                with np.errstate(all="ignore"):
                    r = identify(t, u, y, input_hold=input_hold, name=name)
            except MavidError as exc:
                r = str(exc)
            except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
                r = f"estimator failed ({type(exc).__name__}: {exc})"
        if isinstance(r, Identification) and r.T > 0 and math.isfinite(r.fit_percent):
            e.own, e.used = r, True
        else:
            e.error = r if isinstance(r, str) else "no finite fit"
        ev.append(e)
    used = [i for i, e in enumerate(ev) if e.used]
    if not used:
        return None, ev
    # A segment whose own fit ran away (closed-loop corrections in gusts, no excitation the
    # model can follow) would drag the joint fit with it; one is kept when all did.
    healthy = [i for i in used if not diverged(ev[i].own)] or [
        max(used, key=lambda i: ev[i].own.fit_percent)]
    for i in set(used) - set(healthy):
        ev[i].used, ev[i].error = False, "own fit diverged (unstable or no interval)"
    used = healthy
    if len(used) == 1:  # nothing to pool: the segment's own fit is the joint fit
        e = ev[used[0]]
        own = lone_fit(e.own, windows[used[0]], input_hold, max_delay, name)
        res = (lone_filter_error(own, windows[used[0]], input_hold, max_delay, e, ev)
               or lone_result(own, ev))
        widen_by_halves(res, split_half(res, windows[used[0]], input_hold, max_delay,
                                          name))
        return res, ev
    data = [problem_of(windows[i], input_hold) for i in used]
    # Backward elimination: the worst disagreeing segment leaves and the rest is refitted
    # (an outlier also drags every leave-one-out fit that contains it), while a majority
    # stays and at least two segments remain.
    max_out, n_out = (len(used) - 1) // 2, 0
    with np.errstate(all="ignore"):
        while True:
            jf, loo = fit_with_evidence(data, [ev[i] for i in used], max_delay)
            bad = [j for j, i in enumerate(used) if not ev[i].agrees]
            if jf is None or not bad or len(used) - 1 < 2 or n_out >= max_out:
                break
            n_out += 1
            worst = max(bad, key=lambda j: ev[used[j]].z)
            ev[used[worst]].used = False
            used.pop(worst)
            data.pop(worst)
    if jf is None:
        return None, ev
    res = channel_result(data, jf, loo, [ev[i] for i in used], ev, windows, used)
    if len(used) == 1:  # the others disagreed with it
        widen_by_halves(res, split_half(res, windows[used[0]], input_hold, max_delay,
                                          name))
    return res, ev
