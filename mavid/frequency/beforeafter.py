"""Before/after: shifts of T, zeta, k and delay with intervals, and both frequency responses.

Two sources: a payload drop in one log (`from_drop`: the drop report's pre/post fits, the
measured response of each side of the drop) and two logs (`from_analyses`: each log's best
fit per channel and the response around it, as `mavid compare A B` shows)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from mavid.errors import DataError
from mavid.frequency.welch import FrequencyResponse, estimate
from mavid.identify import Identification

Z95 = 1.959963984540054


@dataclass
class Pair:
    """One channel before (a) and after (b): fits, measured responses, the shift entry."""

    name: str
    a: Identification
    b: Identification
    fr_a: FrequencyResponse | None
    fr_b: FrequencyResponse | None
    shift: dict


def delay_shift(a: Identification, b: Identification) -> dict:
    """Delay before/after [s] with 95 % intervals, the change and its z-score."""
    def sd(r: Identification) -> float:
        lo, hi = r.delay_ci
        s = (hi - lo) / (2 * Z95)
        return s if math.isfinite(s) and s > 0 else math.nan

    s = math.hypot(sd(a), sd(b))
    z = (b.delay - a.delay) / s if math.isfinite(s) and s > 0 else math.nan
    return {"a": a.delay, "b": b.delay, "a_ci": list(a.delay_ci), "b_ci": list(b.delay_ci),
            "change": b.delay - a.delay, "z": z if math.isfinite(z) else None,
            "significant": bool(math.isfinite(z) and abs(z) > Z95), "units": "s"}


def shift_entry(name: str, a: Identification, b: Identification, units: dict) -> dict:
    """The drop report's comparison (T, zeta, k, physical reading) plus the delay's shift."""
    from mavid.drop import ChannelShift

    d = ChannelShift(name, a, b, units).to_dict()
    d["delay"] = delay_shift(a, b)
    return d


def _response(ch, lo: float, hi: float) -> FrequencyResponse | None:
    t, u, y = ch.window(lo, hi)
    try:
        return estimate(u, y, ch.dt, output_name=ch.name, u_unit=ch.u_unit, y_unit=ch.y_unit)
    except DataError:
        return None


def from_drop(analysis, channels: dict) -> list[Pair]:
    """Pairs for every channel of a DropAnalysis with fits on both sides."""
    out = []
    lo, hi = analysis.excluded
    for cs in analysis.channels:
        if not cs.ok:
            continue
        ch = channels.get(cs.name)
        if ch is None or isinstance(ch, Exception):
            continue
        out.append(Pair(cs.name, cs.pre, cs.post, _response(ch, float(ch.t[0]), lo),
                        _response(ch, hi, float(ch.t[-1])),
                        shift_entry(cs.name, cs.pre, cs.post, ch.units)))
    return out


def from_analyses(rep_a, rep_b, names: list[str] | None = None) -> tuple[list[Pair], list[str]]:
    """Pairs for the channels both reports identified; and why the others were left out."""
    by_b = {c.name: c for c in rep_b.channels}
    pairs, skipped = [], []
    for ca in rep_a.channels:
        if names and ca.name not in names:
            continue
        cb = by_b.get(ca.name)
        if cb is None or ca.result is None or cb.result is None:
            why = (ca.error if ca.result is None else cb.error if cb is not None else
                   "not in the second log")
            skipped.append(f"{ca.name}: {why}")
            continue
        units = ca.channel.units if ca.channel is not None else {}
        pairs.append(Pair(ca.name, ca.result, cb.result, ca.response, cb.response,
                          shift_entry(ca.name, ca.result, cb.result, units)))
    return pairs, skipped


def columns(pairs: list[Pair], labels: tuple[str, str]) -> list[tuple[str, list]]:
    """Bode columns (plots.response_figure) of the pairs."""
    cols = []
    for p in pairs:
        sh = p.shift.get("shift", {})
        dT = sh.get("T")
        title = p.name + (f": T {100 * dT:+.1f} %" if dT is not None else "")
        cols.append((title, [(labels[0], p.fr_a, p.a.model), (labels[1], p.fr_b, p.b.model)]))
    return cols


def pairs_to_dict(pairs: list[Pair]) -> list[dict]:
    """JSON entries: the shift and both measured responses' summaries (not the arrays)."""
    out = []
    for p in pairs:
        d = dict(p.shift)
        for side, fr in (("response_a", p.fr_a), ("response_b", p.fr_b)):
            if fr is not None:
                full = fr.to_dict()
                d[side] = {k: full[k] for k in ("coherent_band_hz", "n_coherent",
                                                "n_averages", "nperseg", "units")}
        out.append(d)
    return out
