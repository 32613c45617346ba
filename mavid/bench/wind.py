"""`mavid bench wind`: accuracy, interval coverage and earned trust in calm and gusty air.

Per turbulence level (calm, light, moderate, severe: sitl/wind.py's Dryden model), N simulated
flights, each different: channel physics (so T, zeta, k), actuator delays, telemetry rates,
mean wind speed and direction, manoeuvres (reference steps, ArduPilot SYSID chirps, both) and,
on every other flight, a payload drop at a random time. Each flight is recorded as a .tlog by
the SITL in lockstep and analysed by `mavid.analysis.analyze_log`, the path of `mavid analyze`,
so the figures are what a user gets. A fit is compared with the flight's truth file: the
whole-flight channel result where no drop happened; the drop report's pre and post fits with
the truth before and after the release where one did.

Reported per level: fits, median/max relative error of T, zeta, k, with the median an
efficient unbiased estimator would reach on the same fits beside it (the Cramer-Rao bound with
the true turbulence model, mavid.bench.wind_bound: the information the flights hold); how
often the 95 % intervals contain the truth; how many fits are trusted, and how many of those
are more than 15 % off in T, zeta or k (the issue's targets are printed beside them).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import replace
from pathlib import Path

import numpy as np
from rich.table import Table

from mavid.console import console

HELP = ("SITL flights in calm..severe turbulence: errors beside their Cramer-Rao bound, "
        "interval coverage, earned trust")
LEVELS = ("calm", "light", "moderate", "severe")
PARAMS = ("T", "zeta", "k")
BAD = 0.15  # a fit this far off (relative, any of T, zeta, k) must not be trusted
#: mavid channel -> (SITL truth channel, output unit per SITL unit)
TRUTH_CHANNEL = {"roll": ("roll", 180 / math.pi), "pitch": ("pitch", 180 / math.pi),
                 "yaw_rate": ("yaw_rate", 180 / math.pi), "altitude": ("altitude", 1.0),
                 "vx": ("forward", 1.0), "vy": ("lateral", 1.0)}
MANOEUVRES = (("steps",), ("chirp",), ("steps", "chirp"))
#: issue 11's targets, per level: (median error max %, max error max %)
TARGETS = {"moderate": (2.0, 10.0), "severe": (5.0, None)}
COVERAGE = (90.0, 98.0)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--flights", type=int, default=30, help="flights per level (default 30)")
    p.add_argument("--levels", default=",".join(LEVELS),
                   help="comma-separated turbulence levels (default all four)")
    p.add_argument("--seed", type=int, default=0, help="seed of the flight plans")
    p.add_argument("--duration", type=float, default=180.0, help="flight length [s]")
    p.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1),
                   help="worker processes (default 2)")
    p.add_argument("--json", action="store_true", help="print the summary and every fit as JSON")
    p.add_argument("--keep", metavar="DIR", help="keep the .tlog files and truth here")


def plan_flight(level: str, index: int, seed: int, duration: float) -> dict:
    """The varied parameters of one flight (JSON-ready, so a worker can rebuild it)."""
    rng = np.random.default_rng([seed, LEVELS.index(level), index])
    chans = {}
    for name in ("roll", "pitch", "altitude", "forward"):
        chans[name] = {"inertia": float(rng.uniform(0.7, 1.5)),
                       "damping": float(rng.uniform(0.7, 1.5)),
                       "effectiveness": float(rng.uniform(0.7, 1.4)),
                       "delay": float(rng.uniform(0.02, 0.12))}
    rate = float(rng.choice([50.0, 25.0]))
    pos_rate = float(rng.choice([25.0, 10.0]))
    drop = index % 2 == 1
    return {"level": level, "index": index, "seed": int(rng.integers(2**31)),
            "duration": duration, "channels": chans, "rate_hz": rate, "pos_rate_hz": pos_rate,
            "manoeuvres": list(MANOEUVRES[index % len(MANOEUVRES)]),
            "drop_time": float(rng.uniform(0.4, 0.6) * duration) if drop else None,
            "wind_speed": float(rng.uniform(2.0, 8.0)),
            "wind_direction": float(rng.uniform(0.0, 360.0))}


def scenario_for(plan: dict):
    """The sitl Scenario of a plan (channel physics scaled from the defaults)."""
    import sitl
    from sitl.wind import WindSpec

    sc = sitl.resolve("no-drop")
    chans = dict(sc.channels)
    for name, f in plan["channels"].items():
        c = chans[name]
        chans[name] = replace(c, inertia=c.inertia * f["inertia"],
                              damping=c.damping * f["damping"],
                              effectiveness=c.effectiveness * f["effectiveness"],
                              delay=f["delay"])
    streams = dict(sc.streams)
    streams.update({"ATTITUDE": plan["rate_hz"], "RC_CHANNELS": plan["rate_hz"],
                    "GLOBAL_POSITION_INT": plan["pos_rate_hz"],
                    "LOCAL_POSITION_NED": plan["pos_rate_hz"]})
    wind = None if plan["level"] == "calm" else WindSpec(
        speed=plan["wind_speed"], direction=plan["wind_direction"], turbulence=plan["level"])
    pilot = replace(sc.pilot, rate=plan["rate_hz"], manoeuvres=tuple(plan["manoeuvres"]))
    return sc.with_(name=f"bench-wind-{plan['level']}-{plan['index']}", channels=chans,
                    streams=streams, wind=wind, pilot=pilot, duration=plan["duration"],
                    drop_time=plan["drop_time"])


def fly(plan: dict, directory: str) -> dict:
    """Record one planned flight, analyse it as `mavid analyze` does, and score every fit."""
    import sitl
    from mavid.analysis import analyze_log
    from mavid.bench.wind_bound import flight_bounds

    tic = time.perf_counter()
    path = Path(directory) / f"{plan['level']}-{plan['index']:03d}.tlog"
    truth = sitl.record(scenario_for(plan), seed=plan["seed"], path=path)
    t_sim = time.perf_counter() - tic
    try:
        # Without a drop the channel results do not depend on the drop report: skip its search.
        rep = analyze_log(path, drop=truth["drop"]["time"] is not None)
        report, parts = rep.to_dict(), _parts(rep)
    except Exception as exc:  # noqa: BLE001 - a crash is a finding: counted, the run goes on
        return {"plan": plan, "rows": [], "seconds": time.perf_counter() - tic,
                "sim_seconds": t_sim, "error": f"{type(exc).__name__}: {exc}"}
    rows = score(report, truth, plan)
    try:
        bounds, bound_error = flight_bounds(rep.channel_data, truth, TRUTH_CHANNEL), None
    except Exception as exc:  # noqa: BLE001 - the fits stand without their bound; said below
        bounds, bound_error = {}, f"{type(exc).__name__}: {exc}"
    for row in rows:
        b = bounds.get((row["channel"], row["side"]))
        for p in PARAMS:
            row[f"{p}_bound"] = None if b is None else b[p]
        r = parts.get((row["channel"], row["side"]))
        row["interval_parts"] = None if r is None else r.interval_parts
        row["noise_model"] = None if r is None else r.noise_model
        row["imprecise_only"] = None if r is None else r.imprecise_only
    if not plan.get("keep"):
        path.unlink(missing_ok=True)
        sitl.truth_path(path).unlink(missing_ok=True)
    out = {"plan": plan, "rows": rows, "seconds": time.perf_counter() - tic,
           "sim_seconds": t_sim}
    if bound_error:
        out["bound_error"] = bound_error
    return out


def _parts(rep) -> dict:
    """(channel, side) -> its Identification (how its intervals were made, its noise model:
    the drop report's JSON has neither)."""
    out = {(c.name, "whole"): c.result for c in rep.channels if c.result is not None}
    for c in getattr(rep.drop_analysis, "channels", None) or []:
        for side in ("pre", "post"):
            r = getattr(c, side)
            if not isinstance(r, str):
                out[(c.name, side)] = r
    return out


def _expected(truth: dict, name: str, side: str) -> dict[str, float]:
    from mavid.channels import SPEC

    tname, scale = TRUTH_CHANNEL[name]
    m = truth["channels"][tname][side]
    return {"T": m["T"], "zeta": m["zeta"], "k": m["k"] * scale * SPEC[name][1]}


def _row(fit: dict, expect: dict[str, float], **info) -> dict:
    row = dict(info)
    for p in PARAMS:
        est, true = fit.get(p), expect[p]
        ci = fit.get(f"{p}_ci") or [None, None]
        row[p] = est
        row[f"{p}_true"] = true
        row[f"{p}_err"] = abs(est - true) / abs(true) if est is not None else None
        row[f"{p}_covered"] = (ci[0] is not None and ci[1] is not None
                               and ci[0] <= true <= ci[1])
    row["trustworthy"] = bool(fit.get("trustworthy"))
    row["fit_percent"] = fit.get("fit_percent")
    errs = [row[f"{p}_err"] for p in PARAMS]
    row["max_err"] = max(errs) if all(e is not None for e in errs) else None
    return row


def score(report: dict, truth: dict, plan: dict) -> list[dict]:
    """One row per fit compared with the truth (see the module docstring)."""
    info = {"level": plan["level"], "flight": plan["index"],
            "manoeuvres": "+".join(plan["manoeuvres"])}
    rows = []
    drop = report.get("drop")
    if truth["drop"]["time"] is None:
        for c in report["channels"]:
            if c["name"] in TRUTH_CHANNEL and c.get("T") is not None:
                rows.append(_row(c, _expected(truth, c["name"], "before"), side="whole",
                                 channel=c["name"], **info))
        return rows
    for c in (drop or {}).get("channels", []):
        if c["name"] not in TRUTH_CHANNEL:
            continue
        for side, tside in (("pre", "before"), ("post", "after")):
            fit = c.get(side) or {}
            if fit.get("T") is not None:
                rows.append(_row(fit, _expected(truth, c["name"], tside), side=side,
                                 channel=c["name"], **info))
    return rows


def summarise(rows: list[dict], seconds: list[float]) -> dict:
    """Per-level figures (percent)."""
    from mavid.bench.wind_bound import pooled_median, typical_max

    out: dict = {"fits": len(rows)}
    for p in PARAMS:
        e = np.array([r[f"{p}_err"] for r in rows if r[f"{p}_err"] is not None]) * 100
        out[f"{p}_median_pct"] = float(np.median(e)) if e.size else math.nan
        out[f"{p}_max_pct"] = float(np.max(e)) if e.size else math.nan
        # the median an efficient unbiased estimator would reach on these fits (Cramer-Rao,
        # mavid.bench.wind_bound): what the flights' information allows
        bounds = [r.get(f"{p}_bound") for r in rows]
        out[f"{p}_bound_median_pct"] = 100.0 * pooled_median(bounds)
        out[f"{p}_bound_max_pct"] = 100.0 * typical_max(bounds)
        out[f"{p}_coverage_pct"] = (100.0 * float(np.mean([r[f"{p}_covered"] for r in rows]))
                                    if rows else math.nan)
    out["trusted"] = sum(r["trustworthy"] for r in rows)
    # fits where the filter-error model (disturbance at the plant input) won the selection
    out["filter_error"] = sum("filter-error" in (r.get("noise_model") or "") for r in rows)
    # the same figures over the trusted fits only (what a user who heeds the verdict relies
    # on); the counting above, over every fit, is the issue's
    for p in PARAMS:
        e = np.array([r[f"{p}_err"] for r in rows if r["trustworthy"]
                      and r[f"{p}_err"] is not None]) * 100
        out[f"trusted_{p}_median_pct"] = float(np.median(e)) if e.size else math.nan
        out[f"trusted_{p}_max_pct"] = float(np.max(e)) if e.size else math.nan
    out["bad_trusted"] = sum(1 for r in rows if r["trustworthy"]
                             and (r["max_err"] is None or r["max_err"] > BAD))
    out["bad"] = sum(1 for r in rows if r["max_err"] is None or r["max_err"] > BAD)
    out["seconds_per_flight"] = float(np.mean(seconds)) if seconds else math.nan
    return out


def meets(level: str, s: dict) -> list[str]:
    """The issue's targets this level misses (empty: all met)."""
    miss = []
    med, mx = TARGETS.get(level, (None, None))
    for p in PARAMS:
        if med is not None and not s[f"{p}_median_pct"] <= med:
            miss.append(f"{p} median > {med:g} %")
        if mx is not None and not s[f"{p}_max_pct"] <= mx:
            miss.append(f"{p} max > {mx:g} %")
        lo, hi = COVERAGE
        if not lo <= s[f"{p}_coverage_pct"] <= hi:
            miss.append(f"{p} coverage outside {lo:g}-{hi:g} %")
    if s["bad_trusted"]:
        miss.append(f"{s['bad_trusted']} fits > {BAD:.0%} off trusted")
    return miss


def run_flights(plans: list[dict], jobs: int, directory: str) -> list[dict]:
    results = []
    n = len(plans)
    err = console(stderr=True)
    if jobs <= 1:
        for i, plan in enumerate(plans, 1):
            results.append(fly(plan, directory))
            what = results[-1].get("error", f"{len(results[-1]['rows'])} fits")
            err.print(f"[{i}/{n}] {plan['level']} flight {plan['index']}: {what}",
                      highlight=False)
        return results
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        futs = {pool.submit(fly, plan, directory): plan for plan in plans}
        for i, fut in enumerate(as_completed(futs), 1):
            plan = futs[fut]
            res = fut.result()
            results.append(res)
            what = (f"ANALYSIS FAILED ({res['error']})" if "error" in res
                    else f"{len(res['rows'])} fits")
            err.print(f"[{i}/{n}] {plan['level']} flight {plan['index']}: {what}, "
                      f"{res['seconds']:.1f} s", highlight=False)
    results.sort(key=lambda r: (LEVELS.index(r["plan"]["level"]), r["plan"]["index"]))
    return results


def print_tables(summ: dict, n: int, wall: float) -> None:
    out = console()
    t = Table(title=f"Relative error [%], {n} flights per level (median / max)",
              caption="bound: what an efficient unbiased estimator would show on the same "
                      "fits (Cramer-Rao, true turbulence model; median / typical max)")
    t.add_column("level")
    t.add_column("fits", justify="right")
    for p in ("T", "zeta", "k"):
        t.add_column(f"{p} med", justify="right")
        t.add_column(f"{p} max", justify="right")
    for level, s in summ.items():
        t.add_row(level, str(s["fits"]), *(f"{s[f'{p}_{w}_pct']:.1f}" for p in PARAMS
                                            for w in ("median", "max")))
        t.add_row("  bound", "", *(f"{s[f'{p}_bound_{w}_pct']:.1f}" for p in PARAMS
                                   for w in ("median", "max")), style="dim")
    t.add_row("target", "", "mod 2", "mod 10", "mod 2", "mod 10", "mod 2", "mod 10",
              style="dim")
    t.add_row("", "", "sev 5", "", "sev 5", "", "sev 5", "", style="dim")
    out.print(t)
    c = Table(title="95 % interval coverage [%] and trust (fits)")
    c.add_column("level")
    for p in PARAMS:
        c.add_column(f"cov {p}", justify="right")
    c.add_column("trusted", justify="right")
    c.add_column(f">{BAD:.0%} off", justify="right")
    c.add_column("of them\ntrusted", justify="right")
    c.add_column("s/fl", justify="right")
    for level, s in summ.items():
        c.add_row(level, *(f"{s[f'{p}_coverage_pct']:.0f}" for p in PARAMS),
                  str(s["trusted"]), str(s["bad"]), str(s["bad_trusted"]),
                  f"{s['seconds_per_flight']:.0f}")
    c.add_row("target", "90-98", "90-98", "90-98", "", "", "0", "", style="dim")
    out.print(c)
    tr = Table(title="Relative error [%] of the trusted fits only (median / max)")
    tr.add_column("level")
    tr.add_column("trusted", justify="right")
    for p in PARAMS:
        tr.add_column(f"{p} med", justify="right")
        tr.add_column(f"{p} max", justify="right")
    for level, s in summ.items():
        tr.add_row(level, str(s["trusted"]), *(f"{s[f'trusted_{p}_{w}_pct']:.1f}"
                                              for p in PARAMS for w in ("median", "max")))
    out.print(tr)
    for level, s in summ.items():
        miss = meets(level, s)
        if s.get("failed_flights"):
            miss.append(f"analysis raised on flight(s) {s['failed_flights']}")
        if s.get("unbounded_flights"):
            miss.append(f"no bound on flight(s) {s['unbounded_flights']}")
        out.print(f"{level}: " + ("meets the issue's targets" if not miss
                                  else "misses " + "; ".join(miss)), highlight=False,
                  width=80)
    out.print(f"wall time {wall:.0f} s", highlight=False)


def run(args: argparse.Namespace) -> int:
    from mavid.analysis import json_safe
    from mavid.errors import MavidError

    levels = [v.strip() for v in args.levels.split(",") if v.strip()]
    bad = [v for v in levels if v not in LEVELS]
    if bad or not levels:
        raise MavidError(f"unknown turbulence level(s) {', '.join(bad) or '(none)'}; choose "
                         f"from {', '.join(LEVELS)}")
    from mavid.cli_checks import count, seed

    count(args.flights, "--flights")
    seed(args.seed)
    if args.duration < 30:
        raise MavidError("--duration must be >= 30 s (the pilot needs room for manoeuvres)")
    plans = [plan_flight(level, i, args.seed, args.duration) for level in levels
             for i in range(args.flights)]
    tic = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        directory = args.keep or tmp
        if args.keep:
            Path(args.keep).mkdir(parents=True, exist_ok=True)
            plans = [dict(p, keep=True) for p in plans]
        results = run_flights(plans, max(1, args.jobs), directory)
    wall = time.perf_counter() - tic
    summ = {}
    for level in levels:
        res = [r for r in results if r["plan"]["level"] == level]
        summ[level] = summarise([row for r in res for row in r["rows"]],
                                [r["seconds"] for r in res])
        summ[level]["failed_flights"] = [r["plan"]["index"] for r in res if "error" in r]
        summ[level]["unbounded_flights"] = [r["plan"]["index"] for r in res
                                            if "bound_error" in r]
    if args.json:
        json.dump(json_safe({"flights_per_level": args.flights, "seed": args.seed,
                             "duration": args.duration, "wall_seconds": wall, "levels": summ,
                             "targets": {"median_max_pct": TARGETS, "coverage_pct": COVERAGE,
                                         "bad_relative": BAD},
                             "fits": [row for r in results for row in r["rows"]],
                             "failures": [{"level": r["plan"]["level"],
                                           "flight": r["plan"]["index"], "error": r["error"]}
                                          for r in results if "error" in r]}),
                  sys.stdout, indent=1)
        print()
    else:
        print_tables(summ, args.flights, wall)
    return 0
