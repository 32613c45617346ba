"""`mavid bench modes LOG…`: flight modes, phases and physical plausibility on real logs.

Per log: the mode timeline and the airborne time `mavid analyze` uses; per channel with a fit:
the flight mode of the reported segment, k beside the expected_k the log's parameters predict
for that mode, and whether the fit is trustworthy. Two checks over all logs, printed as counts
(each must be 0): trustworthy fits whose k has the wrong sign or is beyond a factor of 2 of
expected_k, and fitted segments not wholly inside the airborne time or (where the log has an
altitude) flown lower than GROUND_M above the ground level (the altitude before the first
takeoff, else its 2nd percentile).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from rich.table import Table

from mavid.console import console
from mavid.numfmt import fit_text

HELP = "flight modes, phases and k plausibility of every channel on real logs"
GROUND_M = 0.5


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("logs", nargs="+", metavar="LOG", help="flight logs (any format)")
    p.add_argument("--json", action="store_true", help="print the rows as JSON")


def _segment_checks(rep, name: str) -> tuple[int, int, float | None]:
    """(segments fitted, segments outside the airborne time, lowest height above ground [m])
    of one channel's fitted segments."""
    chans = rep.channel_data or {}
    ch = chans.get(name)
    ctx = getattr(ch, "context", None)
    res = next(c for c in rep.channels if c.name == name)
    segs = [s for s, _ in res.segment_results]
    if ctx is None or not segs:
        return len(segs), 0, None
    outside = 0
    for a, b in segs:
        tt = np.linspace(a, b, 50) + ctx.origin
        if ctx.phases.known and not ctx.phases.mask(tt).all():
            outside += 1
    alt = chans.get("altitude")
    low = None
    if alt is not None and hasattr(alt, "y") and alt.y.size:
        # ground level: the altitude before the first takeoff, else its 2nd percentile
        first = ctx.phases.intervals[0][0] - ctx.origin if ctx.phases.intervals else -np.inf
        pre = alt.y[alt.t < first]
        ground = float(np.median(pre)) if pre.size else float(np.nanpercentile(alt.y, 2))
        lows = [float(np.min(alt.y[(alt.t >= a) & (alt.t <= b)]) - ground) for a, b in segs
                if np.any((alt.t >= a) & (alt.t <= b))]
        low = min(lows) if lows else None
    return len(segs), outside, low


#: warnings that say what was left out, not why a fit is not trusted
INFO_NOTES = ("vehicle disarmed", "% of the data left out", "flown in", "left out of the fit",
              "lie in data gaps", "intervals widened", "runs opposite to the autopilot")


def channel_rows(log: str, d: dict) -> list[dict]:
    """One row per channel of analyze's JSON `d`: its reported fit's mode, k, expected_k,
    trust, and the first warning that stands against trust (or the not-identifiable
    reason)."""
    out = []
    for c in d.get("channels", []):
        why = c.get("error") or next(
            (w for w in c.get("warnings", []) if not any(n in w for n in INFO_NOTES)), "")
        trusted = list(c.get("trusted_parameters") or [])
        if trusted and not c.get("trustworthy"):  # T bounded, k on its own: the reason
            why = next((w for w in c.get("warnings", []) if "not reported" in w), why)
        out.append({"log": log, "channel": c["name"], "mode": c.get("mode"), "k": c.get("k"),
                    "expected_k": c.get("expected_k"), "fit_percent": c.get("fit_percent"),
                    "T": c.get("T"), "T_upper": c.get("T_upper"),
                    "trustworthy": bool(c.get("trustworthy")), "trusted_parameters": trusted,
                    "why": "" if c.get("trustworthy") else why})
    return out


def rows_for(path: str) -> tuple[dict, list[dict]]:
    """The log's flight section (with its per-channel rows) and one row per fitted segment of
    every channel."""
    from mavid.analysis import analyze_log

    rep = analyze_log(path)  # with the drop analysis: it keeps the channels (channel_data)
    d = rep.to_dict()
    head = {"log": Path(path).name, "flight": d.get("flight"),
            "channels": channel_rows(Path(path).name, d)}
    out = []
    for res in rep.channels:
        n, outside, low = _segment_checks(rep, res.name)
        info_of = getattr(res.channel, "segment_info", {}) if res.channel is not None else {}
        for seg, r in res.segment_results:
            if isinstance(r, str):
                continue
            info = info_of.get(seg)
            out.append({"log": head["log"], "channel": res.name, "window": list(seg),
                        "mode": getattr(info, "mode", None), "k": r.k,
                        "expected_k": getattr(info, "expected_k", None),
                        "fit_percent": r.fit_percent, "trustworthy": r.trustworthy,
                        "reported": r is res.result, "outside_airborne": outside,
                        "min_height": low})
    return head, out


def _bad_gain(r: dict) -> bool:
    """A trusted k (the whole fit, or k alone) with the wrong sign or beyond 2x expected_k."""
    k, e = r.get("k"), r.get("expected_k")
    trusted = r.get("trustworthy") or "k" in (r.get("trusted_parameters") or [])
    if not trusted or k is None:
        return False
    if k < 0 and (e is None or e > 0):
        return True
    return e is not None and not (0.5 <= k / e <= 2.0)


def _channel_table(heads: list[dict]) -> Table:
    t = Table(title="every channel's reported fit: mode, k beside expected_k, trust and why not")
    for c in ("log", "channel", "mode", "T [s]", "k", "exp. k", "fit %", "trust",
              "why not (first)"):
        t.add_column(c, overflow="fold")
    for h in heads:
        for r in h["channels"]:
            k, e = r["k"], r["expected_k"]
            T = (f"<{r['T_upper']:.2g}" if r.get("T_upper") is not None  # a bound, not a T
                 else "-" if r.get("T") is None else f"{r['T']:.2g}")
            trust = ("ok" if r["trustworthy"] else ",".join(r.get("trusted_parameters") or [])
                     or "no")
            t.add_row(r["log"][:18], r["channel"], r["mode"] or "-", T,
                      "-" if k is None else f"{k:.3g}", "-" if e is None else f"{e:.3g}",
                      "-" if r["fit_percent"] is None else fit_text(r["fit_percent"]),
                      trust, r["why"][:70])
    return t


def run(args: argparse.Namespace) -> int:
    heads, rows = [], []
    for p in args.logs:
        h, r = rows_for(p)
        heads.append(h)
        rows.extend(r)
    if args.json:
        print(json.dumps({"logs": heads, "rows": rows}, indent=1))
        return 0
    from mavid.commands.analyze import flight_lines

    con = console()
    for h in heads:
        con.print(f"[bold]{h['log']}[/bold]")
        for line in flight_lines({"flight": h["flight"]}):
            con.print(f"  {line}")
    t = Table(title="every fitted segment: k beside what the log's parameters predict for its "
                    "mode (* = the channel's reported fit)")
    for c in ("log", "channel", "window [s]", "mode", "k", "exp. k", "k/exp", "fit %",
              "status"):
        t.add_column(c)
    for r in rows:
        e = r["expected_k"]
        t.add_row(r["log"][:24], r["channel"] + ("*" if r["reported"] else ""),
                  f"{r['window'][0]:.0f}-{r['window'][1]:.0f}", r["mode"] or "-",
                  f"{r['k']:.3g}", "-" if e is None else f"{e:.3g}",
                  "-" if e is None else f"{r['k'] / e:.2f}", fit_text(r["fit_percent"]),
                  "ok" if r["trustworthy"] else "untrustworthy")
    con.print(t)
    con.print(_channel_table(heads))
    bad = [r for r in rows if _bad_gain(r)] + [r for h in heads for r in h["channels"]
                                               if _bad_gain(r)]
    chans = {(r["log"], r["channel"]): r for r in rows}
    off = sum(r["outside_airborne"] for r in chans.values())
    low = [r for r in chans.values() if r["min_height"] is not None
           and r["min_height"] < GROUND_M]
    n_k = sum(1 for h in heads for r in h["channels"]
              if r["trustworthy"] or "k" in r.get("trusted_parameters", []))
    con.print(f"channels with a trusted k: {n_k}; trusted fits (segments or channels) with a "
              f"negative k or k beyond 2x expected_k: {len(bad)}; fitted segments outside "
              f"the airborne time: {off}; channels with a "
              f"fitted segment lower than {GROUND_M:g} m above ground: {len(low)}")
    return 0
