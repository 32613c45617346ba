"""`mavid bench live`: silent drops as `mavid live` reports them, end to end.

`mavid bench detect`'s flights (the same seeds, drop times, input types and airs; optionally
logged at `--rate` Hz) are replayed message by message through live's own session
(mavid.live.LiveSession with change detection: its online cue, periodic and refining offline
searches, the final search), as a link would deliver them. Per case:

* found: flights whose final report is a detected payload drop, of the eligible drops (a
  shift measurable at the true time, mavid.bench.detect.measurable) and of all drops;
* latency [s of flight]: from the drop to live's first report of it; |err| of that first
  report's time and of the final one; cover: the final 95 % interval holds the true time;
* false: no-drop flights with any report of a drop; pick-ups read as a change of dynamics;
* search CPU: seconds of offline searches per minute of flight (they run in live's loop).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

HELP = "silent drops through mavid live end to end: found, latency, error, coverage, CPU"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from mavid.bench.detect import add_flight_arguments

    add_flight_arguments(parser, 10, "calm,dryden")


def _report(rep: dict | None) -> dict | None:
    if not rep:
        return None
    det = rep.get("detection") or {}
    return {"t": rep.get("t"), "kind": rep.get("kind"), "source": rep.get("source"),
            "interval": det.get("interval")}


def replay_live(path: str | Path) -> dict:
    """A tlog through a detecting LiveSession: its drop events and final report."""
    from mavid.live.replay import tlog_messages
    from mavid.live.session import LiveSession

    session = LiveSession(detect=True)
    first, revisions = None, 0
    for msg in tlog_messages(path):
        for ev in session.handle(msg, wall=msg._timestamp):
            if ev.get("event") != "drop":
                continue
            revisions += bool(ev.get("revised"))
            if first is None:
                first = {"at": session.x.t_boot, **(_report(ev.get("drop")) or {"t": ev["t"]})}
    final = session.final_report()
    return {"first": first, "final": _report(final["drop"]), "revisions": revisions,
            "searches": final["searches"]["n"], "search_seconds": final["searches"]["seconds"]}


def run_flight(job: tuple) -> dict:
    """Fly one bench flight, replay it through live (worker process)."""
    from mavid.bench.detect import measurable
    from mavid.bench.detect_flights import FlightSpec, fly
    from mavid.channels import extract_channels
    from mavid.logs import load

    inputs, air, event, t_event, duration, seed, folder, rate = job
    path = Path(folder) / f"live-{inputs}-{air}-{event}-{seed}.tlog"
    tic = time.perf_counter()
    try:
        truth = fly(FlightSpec(inputs, air, event, t_event, duration, seed, rate), path)
        out = {"inputs": inputs, "air": air, "event": event, "seed": seed,
               "duration": duration, "t_true": truth["event"]["time"]}
        out.update(replay_live(path))
        if event == "drop":
            log = load(path)
            out["eligible"] = measurable(log, extract_channels(log), out["t_true"])
    finally:
        path.unlink(missing_ok=True)
        Path(str(path) + ".truth.json").unlink(missing_ok=True)
    out["seconds"] = time.perf_counter() - tic
    return out


def _is_drop(rep: dict | None) -> bool:
    from mavid.drop import PAYLOAD_DROP

    return bool(rep) and rep.get("source") == "detected" and rep.get("kind") == PAYLOAD_DROP


def _median(v: list[float]) -> float | None:
    return float(np.median(v)) if v else None


def summarise(rows: list[dict]) -> list[dict]:
    """One summary per case (inputs x air), see the module docstring."""
    out = []
    for inputs in dict.fromkeys(r["inputs"] for r in rows):
        for air in dict.fromkeys(r["air"] for r in rows):
            case = [r for r in rows if r["inputs"] == inputs and r["air"] == air]
            if not case:
                continue
            drops = [r for r in case if r["event"] == "drop"]
            found = [r for r in drops if _is_drop(r["final"])]
            elig = [r for r in drops if r.get("eligible")]
            first = [r for r in found if r["first"] is not None]
            iv = [r["final"]["interval"] for r in found]
            cover = [lo is not None and lo <= r["t_true"] <= hi
                     for r, (lo, hi) in zip(found, [v or (None, None) for v in iv], strict=True)]
            minutes = sum(r["duration"] for r in case) / 60.0
            out.append({
                "inputs": inputs, "air": air, "drops": len(drops),
                "eligible": len(elig), "found_eligible": sum(_is_drop(r["final"]) for r in elig),
                "found": len(found),
                "latency_median": _median([r["first"]["at"] - r["t_true"] for r in first]),
                "first_err_median": _median([abs(r["first"]["t"] - r["t_true"]) for r in first
                                             if r["first"].get("t") is not None]),
                "err_median": _median([abs(r["final"]["t"] - r["t_true"]) for r in found]),
                "coverage": sum(cover) / len(cover) if cover else None,
                "no_drop": sum(r["event"] == "none" for r in case),
                "false": sum(r["event"] == "none" and r["final"] is not None for r in case),
                "pickups": sum(r["event"] == "pickup" for r in case),
                "pickup_as_drop": sum(r["event"] == "pickup" and _is_drop(r["final"])
                                      for r in case),
                "search_s_per_min": sum(r["search_seconds"] for r in case) / minutes,
            })
    return out


def _f(v, fmt: str) -> str:
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, fmt)


def table(summary: list[dict]) -> str:
    """The summary as 80-column text (|err| first / final: medians [s]; cpu: s of searches
    per minute of flight)."""
    cols = (20, 7, 7, 5, 5, 5, 5, 5, 4, 4)

    def row(*cells: str) -> str:
        return " ".join(c.ljust(w) if i == 0 else c.rjust(w)
                        for i, (c, w) in enumerate(zip(cells, cols, strict=True)))

    lines = [row("case", "found", "found", "delay", "|err|", "|err|", "cover", "false", "pick",
                 "cpu"),
             row("", "/elig", "/all", "med s", "first", "final", "", "/none", "drop", "s/mn")]
    for s in summary:
        lines.append(row(
            f"{s['inputs']} {s['air']}"[:20], f"{s['found_eligible']}/{s['eligible']}",
            f"{s['found']}/{s['drops']}", _f(s["latency_median"], ".1f"),
            _f(s["first_err_median"], ".2f"), _f(s["err_median"], ".2f"),
            _f(s["coverage"], ".0%"), f"{s['false']}/{s['no_drop']}",
            f"{s['pickup_as_drop']}/{s['pickups']}", _f(s["search_s_per_min"], ".1f")))
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from mavid.bench.detect import flight_args, jobs

    airs = flight_args(args)
    tic = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="mavid-bench-live-") as folder:
        todo = jobs(args.flights, args.duration, args.seed, folder, airs, args.rate)
        rows = []
        with ProcessPoolExecutor(max_workers=args.jobs) as pool:
            for i, r in enumerate(pool.map(run_flight, todo, chunksize=1), 1):
                rows.append(r)
                if i % 10 == 0 or i == len(todo):
                    print(f"  {i}/{len(todo)} flights ({time.perf_counter() - tic:.0f} s)",
                          file=sys.stderr, flush=True)
    summary = summarise(rows)
    if args.json:
        print(json.dumps({"rate_hz": args.rate or None, "summary": summary, "flights": rows,
                          "seconds": time.perf_counter() - tic}))
        return 0
    rate = f", logged at {args.rate:g} Hz" if args.rate else ""
    print(f"mavid bench live --flights {args.flights} ({args.duration:.0f} s flights{rate}, "
          f"{time.perf_counter() - tic:.0f} s)")
    print(table(summary))
    return 0
