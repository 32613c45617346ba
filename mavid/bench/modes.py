"""`mavid bench modes LOG…`: flight modes, phases and physical plausibility on real logs.

Per log: the mode timeline and the airborne time `mavid analyze` uses; per channel with a fit:
the flight mode of the reported segment, k beside the expected_k the log's parameters predict
for that mode, and whether the fit is trustworthy. Two checks over all logs, printed as counts
(each must be 0): trustworthy fits whose k has the wrong sign or is beyond a factor of 2 of
expected_k, and fitted segments not wholly inside the airborne time or (where the log has an
altitude) flown lower than GROUND_M above the ground level (the altitude's 2nd percentile).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from rich.table import Table

from mavid.console import console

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
        ground = float(np.nanpercentile(alt.y, 2))
        lows = [float(np.min(alt.y[(alt.t >= a) & (alt.t <= b)]) - ground) for a, b in segs
                if np.any((alt.t >= a) & (alt.t <= b))]
        low = min(lows) if lows else None
    return len(segs), outside, low


def rows_for(path: str) -> tuple[dict, list[dict]]:
    from mavid.analysis import analyze_log

    rep = analyze_log(path)  # with the drop analysis: it keeps the channels (channel_data)
    d = rep.to_dict()
    head = {"log": Path(path).name, "flight": d.get("flight")}
    out = []
    for c in d["channels"]:
        n, outside, low = _segment_checks(rep, c["name"])
        row = {"log": head["log"], "channel": c["name"], "mode": c.get("mode"),
               "k": c.get("k"), "expected_k": c.get("expected_k"),
               "trustworthy": c.get("trustworthy"), "error": c.get("error"),
               "segments": n, "outside_airborne": outside, "min_height": low}
        out.append(row)
    return head, out


def _bad_gain(r: dict) -> bool:
    k, e = r.get("k"), r.get("expected_k")
    if not r.get("trustworthy") or k is None:
        return False
    if k < 0 and (e is None or e > 0):
        return True
    return e is not None and not (0.5 <= k / e <= 2.0)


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
    t = Table(title="channels with a fit: k beside what the log's parameters predict")
    for c in ("log", "channel", "mode", "k", "expected k", "k/exp", "status", "segs",
              "off-air", "min h [m]"):
        t.add_column(c)
    for r in rows:
        if r["k"] is None:
            continue
        e = r["expected_k"]
        t.add_row(r["log"][:28], r["channel"], r["mode"] or "-", f"{r['k']:.3g}",
                  "-" if e is None else f"{e:.3g}",
                  "-" if e is None else f"{r['k'] / e:.2f}",
                  "ok" if r["trustworthy"] else "untrustworthy", str(r["segments"]),
                  str(r["outside_airborne"]),
                  "-" if r["min_height"] is None else f"{r['min_height']:.1f}")
    con.print(t)
    bad = [r for r in rows if _bad_gain(r)]
    off = sum(r["outside_airborne"] for r in rows)
    low = [r for r in rows if r["min_height"] is not None and r["min_height"] < GROUND_M
           and r["segments"]]
    con.print(f"trustworthy fits with a negative k or k beyond 2x expected_k: {len(bad)}; "
              f"fitted segments outside the airborne time: {off}; channels with a fitted "
              f"segment lower than {GROUND_M:g} m above ground: {len(low)}")
    return 0
