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
# estimate (an interval that allows a 20 % error cannot vouch for the model).
TRUST_HALF_WIDTH = 0.15
# ... and this one for a lone segment whose residual needed a noise model (gusts): its
# interval rests on one segment's worth of a slow disturbance that the pilot's corrections
# feed back into the stick (a closed-loop bias its halves share), so it vouches only with a
# margin. Calibrated on `mavid bench wind --seed 7/11` (not the benchmark's seed 0): both
# fits > 15 % off left trusted there were such fits (vy, +-10-12 %, zeta and k 18-19 % off).
LONE_COLOURED_HALF_WIDTH = 0.10


def diverged(r: Identification) -> bool:
    """A fit that is no model of the segment (the SRIVC iteration ran away): unstable, or
    no finite fit % or interval. A negative fit % alone is not: in gusts a right model's
    re-simulation can miss the drift more than the mean does."""
    return (r.zeta < 0 or not math.isfinite(r.fit_percent)
            or not all(math.isfinite(c) for a in PARAMS for c in getattr(r, f"{a}_ci")))


def interval_checks(res: Identification) -> None:
    """The interval checks of parameter_warnings and _precision again after widening (a
    parameter already warned about keeps its warning)."""
    for message, untrustworthy in parameter_warnings(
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


def trust_half_width(res: Identification) -> float:
    """The precision bar of res: LONE_COLOURED_HALF_WIDTH for a lone segment's fit (no
    segment left out) with a noise model, TRUST_HALF_WIDTH otherwise."""
    coloured = res.noise_model != "white"
    return LONE_COLOURED_HALF_WIDTH if coloured and lone(res) else TRUST_HALF_WIDTH


def precision_check(res: Identification) -> None:
    """Untrusted when an interval allows a value more than the trust bar (trust_half_width,
    relative to that value) from the estimate."""
    bar = trust_half_width(res)
    why = "" if bar == TRUST_HALF_WIDTH else " for one segment in coloured noise"
    for a in PARAMS:
        lo, hi = getattr(res, f"{a}_ci")
        v = getattr(res, a)
        h = (hi - lo) / 2
        # every value in the interval within the bar of the estimate, relative to itself
        # (the truth, if it is inside): h <= w (|v| - h)
        if not h <= bar * (abs(v) - h) and not any(
                w.startswith(f"{a}: 95 % interval") for w in res.warnings):
            res.warn(f"{a}: 95 % interval +-{h / abs(v):.0%} of the estimate allows an error "
                     f"above {bar:.0%}{why}: not determined well enough to trust",
                     imprecise=True)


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
