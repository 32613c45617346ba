"""The frequency check of a fitted channel, the step `mavid.analysis` runs after the fit.

For each identified channel the measured response is estimated from the stick and response
around the chosen segment (WINDOW_S seconds centred on it, inside valid data, never across a
payload release the log records: the model changes there), and the identified model is checked
against it (`check.check_model`). A failed check is a warning that makes the fit not
trustworthy: the second-order model does not describe the measured response. An inconclusive
check (too little coherent band, e.g. slow steps only) is a note and leaves trust unchanged.
"""

from __future__ import annotations

import math

import numpy as np

from mavid.errors import DataError
from mavid.frequency.check import ModelCheck, check_model, loop_figures, measured_bandwidth
from mavid.frequency.welch import FrequencyResponse, estimate

WINDOW_S = 60.0
MIN_WINDOW_S = 10.0


def check_window(t_all: np.ndarray, seg: tuple[float, float],
                 cuts: list[float] = ()) -> tuple[float, float]:
    """[lo, hi] [s]: WINDOW_S about the segment's middle, within the data, not across cuts."""
    mid = 0.5 * (seg[0] + seg[1])
    lo, hi = max(float(t_all[0]), mid - WINDOW_S / 2), min(float(t_all[-1]), mid + WINDOW_S / 2)
    for c in cuts:
        if not lo < c < hi:
            continue
        if c - seg[0] < seg[1] - c:  # the cut falls before most of the segment
            lo = c
        else:
            hi = c
    return lo, hi


def channel_check(ch, result, cuts: list[float] = ()) -> tuple[FrequencyResponse | None,
                                                              ModelCheck | None, dict]:
    """(response, check, JSON dict) for a ChannelResult's channel and its Identification."""
    lo, hi = check_window(ch.t, (result.t_start, result.t_end), cuts)
    t, u, y = ch.window(lo, hi)
    out: dict = {"window_s": [lo, hi], "input": "stick"}
    if t.size == 0 or t[-1] - t[0] < MIN_WINDOW_S:
        out["check"] = {"passed": None, "reason": "inconclusive: under "
                        f"{MIN_WINDOW_S:g} s of valid data about the segment"}
        return None, None, out
    try:
        fr = estimate(u, y, ch.dt, input_name=ch.source.u,
                      output_name=ch.name, u_unit=ch.u_unit, y_unit=ch.y_unit)
    except DataError as exc:
        out["check"] = {"passed": None, "reason": f"inconclusive: {exc}"}
        return None, None, out
    chk = check_model(result.model, fr)
    out["window_s"] = [float(t[0]), float(t[-1])]
    out["check"] = chk.to_dict()
    out["model"] = loop_figures(result.model)
    out["measured"] = measured_bandwidth(fr)
    out["n_averages"] = round(fr.n_avg, 2)
    out["nperseg"] = fr.nperseg
    return fr, chk, out


def attach_frequency(report) -> None:
    """Run the check on every identified channel of an AnalysisReport. When the reported
    (best-fitting) segment fails it, the next trustworthy segments by fit are checked and the
    first that passes is reported instead: trust includes the check, and
    the report keeps the best trustworthy fit. If none passes, the best one is kept with the
    warning and is not trustworthy. The JSON goes to ChannelResult.frequency, the response to
    ChannelResult.response (for plots)."""
    from mavid.drop import find_drop_event

    ev = find_drop_event(report.log) if report.log is not None else None
    cuts = [ev.t] if ev is not None and math.isfinite(ev.t) else []
    for cr in report.channels:
        if cr.result is None or cr.channel is None:
            continue
        res, fr, chk, d = _first_passing(cr, cuts)
        if res is not cr.result:
            d["note"] = (f"the best-fitting segment ({cr.result.t_start:.1f}-"
                         f"{cr.result.t_end:.1f} s) failed the check; reported: the next "
                         f"best that passed ({res.t_start:.1f}-{res.t_end:.1f} s)")
            cr.warnings.append(d["note"])
            cr.result = res
        cr.frequency = d
        cr.response = fr
        if chk is not None and chk.passed is False:
            cr.result.warn(f"frequency check failed: {chk.reason}; the second-order model "
                           "does not describe the measured response")


def _first_passing(cr, cuts: list[float]):
    """(result, response, check, JSON): the reported fit's unless it fails the check and a
    lower-fitting trustworthy segment passes it."""
    from mavid.identify import Identification

    others = sorted((r for _, r in cr.segment_results if isinstance(r, Identification)
                     and r is not cr.result and r.trustworthy and math.isfinite(r.fit_percent)),
                    key=lambda r: -r.fit_percent)
    first = channel_check(cr.channel, cr.result, cuts)
    if first[1] is None or first[1].passed is not False:
        return (cr.result, *first)
    for res in others:  # another segment replaces it only by passing, not by being unchecked
        fr, chk, d = channel_check(cr.channel, res, cuts)
        if chk is not None and chk.passed:
            return res, fr, chk, d
    return (cr.result, *first)
