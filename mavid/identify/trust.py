"""Checks a segmented fit's result must pass to be trusted: determined parameters (no value
in a 95 % interval more than TRUST_HALF_WIDTH off the estimate, relative to that value), the
interval checks after widening, and whether a single fit ran away."""

from __future__ import annotations

import math
from collections.abc import Iterable

from mavid.identify.outcome import parameter_warnings
from mavid.identify.result import Identification

PARAMS = ("T", "zeta", "k")
# Trust needs determined parameters: every 95 % interval within this fraction of its
# estimate. A trusted fit must be within 15 % of the truth (issue 11's "wrong fit"), and an
# interval is only calibrated (95 % coverage), so the bar keeps 15 % beyond ~3.2 sd: at
# the former bar of 15 % (half-width up to 13 % of the estimate) a calibrated interval left
# P(error > 15 %) up to 2.4 % per parameter, and trusted fits 15-19 % off turned up on
# bench wind seeds (13: two vx chirp fits of two segments; 17: a lone altitude chirp fit;
# 11: two lone vy fits; all at +-10-12 %). At 10 % (half-width <= 9.1 %) it is <= 0.12 %.
TRUST_HALF_WIDTH = 0.10


def diverged(r: Identification) -> bool:
    """A fit that is no model of the segment (the SRIVC iteration ran away): unstable, or
    no finite fit % or interval. A negative fit % alone is not: in gusts a right model's
    re-simulation can miss the drift more than the mean does."""
    return (r.zeta < 0 or not math.isfinite(r.fit_percent)
            or not all(math.isfinite(c) for a in PARAMS for c in getattr(r, f"{a}_ci")))


def interval_checks(res: Identification) -> None:
    """The interval checks of parameter_warnings and _precision again after widening (a
    parameter already warned about keeps its warning)."""
    for message, untrustworthy, _ in parameter_warnings(
            res.T, res.zeta, res.k, res.T_ci, res.zeta_ci, res.k_ci, _dt(res), res.delay,
            exact=res.fit_percent >= 99.9, fixed=res.fixed):
        # the interval checks again on the wider intervals (a narrower one's still hold)
        name = message.split(":")[0]
        if "95 % interval" in message and not any(w.startswith(f"{name}:")
                                                  for w in res.warnings):
            res.warn(message, untrustworthy)
    precision_check(res)


def _dt(res: Identification) -> float:
    return float(res.t[1] - res.t[0]) if res.t is not None and res.t.size > 1 else math.nan


def precision_check(res: Identification) -> None:
    """Untrusted when an interval allows a value more than TRUST_HALF_WIDTH (relative to
    that value) from the estimate."""
    bar = TRUST_HALF_WIDTH
    for a in PARAMS:
        lo, hi = getattr(res, f"{a}_ci")
        v = getattr(res, a)
        h = (hi - lo) / 2
        # every value in the interval within the bar of the estimate, relative to itself
        # (the truth, if it is inside): h <= w (|v| - h)
        if not h <= bar * (abs(v) - h) and not any(
                w.startswith(f"{a}: 95 % interval") for w in res.warnings):
            off = h / (abs(v) - h) if abs(v) > h else math.inf
            res.warn(f"{a}: 95 % interval +-{h / abs(v):.0%} of the estimate allows a value "
                     f"{off:.0%} off it, above the {bar:.0%} trust bar: not determined well "
                     "enough to trust", imprecise=True)


WHITE_IN_GUSTS = ("one excitation segment whose residual tests white in gusty air (half the "
                  "fits of this flight needed the input-disturbance model): its whiteness cannot "
                  "show the gusts were modelled, since the pilot's corrections hide them in "
                  "the estimates")


def lone(res: Identification) -> bool:
    """A fit that rests on one excitation segment (no segment left out to validate on)."""
    parts = res.interval_parts or {}
    return parts.get("S", 1) == 0 and "model" in parts


def gusty_air(fits: Iterable[Identification | object]) -> bool:
    """At least two, and at least half, of the flight's fits chose the filter-error model
    (a disturbance at the plant input won the likelihood comparison: turbulence acts on
    every channel). One alone is not enough: in calm air a side fit across a change can
    choose it (bench detect, calm steps)."""
    fits = [f for f in fits if isinstance(f, Identification)]
    fem = sum("filter-error" in f.noise_model for f in fits)
    return fem >= 2 and 2 * fem >= len(fits)


def distrust_white_lone_in_gusts(fits: Iterable[Identification | object]) -> int:
    """In gusty air (gusty_air), distrust every lone-segment fit whose residual tested
    white (bench wind seeds 0/3/7/11 and doublet/random flights: 6 of 9 such trusted fits
    missed the truth, k at half-widths of 1-2 %, one 15 % off); returns how many were
    marked."""
    fits = [f for f in fits if isinstance(f, Identification)]
    if not gusty_air(fits):
        return 0
    n = 0
    for f in fits:
        if f.noise_model == "white" and lone(f) and WHITE_IN_GUSTS not in f.warnings:
            f.warn(WHITE_IN_GUSTS)
            n += 1
    return n
