"""`mavid bench gusts`: the multi-segment estimator on simulated flights in gusty air.

Each flight is one channel, W(s) = k e^(-delay s)/(T^2 s^2 + 2 T zeta s + 1), driven by a
stick of several manoeuvres (steps/doublets and ArduPilot SYSID-style chirps, mixed) with
quiet stretches between them, and a disturbance at the plant input: first-order (1 s
correlation time) with sigma = 0, 2.5, 5, 10 % of full stick (calm, light, moderate,
severe), plus 0.5 % measurement noise of the response span. The channel is then analysed
as `mavid analyze` does (excitation segments, mavid.identify.segmented). Reported per level:
median / max relative error of T, zeta, k; 95 % interval coverage; how many fits are more
than 15 % off yet trustworthy; beside it the best single segment (the previous rule: the
highest fit among trustworthy segments).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time

import numpy as np
from rich.table import Table

from mavid.console import console as make_console
from mavid.identify.segmented import identify_segments
from mavid.model import response
from mavid.segments import find_segments

HELP = "multi-segment fits in simulated gusty air: errors, interval coverage, trust"
LEVELS = {"calm": 0.0, "light": 0.025, "moderate": 0.05, "severe": 0.10}
DT = 0.02  # s (50 Hz telemetry)
TAU = 1.0  # s, disturbance correlation time
PARAMS = ("T", "zeta", "k")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--flights", type=int, default=30, help="flights per level (default 30)")
    p.add_argument("--levels", default=",".join(LEVELS), help="comma-separated levels")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", action="store_true", help="print per-fit rows and summary as JSON")


def stick(rng: np.random.Generator, kinds: list[str], T: float) -> np.ndarray:
    """Normalised stick: 3 s quiet, then each manoeuvre followed by 6-9 s quiet. Chirps
    sweep 0.1-3 times the natural frequency 1/(2 pi T) (a SYSID sweep set up for the
    channel)."""
    parts = [np.zeros(int(3 / DT))]
    for kind in kinds:
        if kind == "step":
            a = rng.uniform(0.2, 0.5) * rng.choice([-1.0, 1.0])
            for v in (a, -a, 0.5 * a, 0.0):
                parts.append(np.full(int(rng.uniform(1.5, 3.0) / DT), v))
        else:  # SYSID-style chirp over 20 s with 2 s fade in and out
            n, dur = int(20 / DT), 20.0
            tt = np.arange(n) * DT
            f0, f1 = 0.1 / (2 * np.pi * T), 3.0 / (2 * np.pi * T)
            ph = 2 * np.pi * (f0 * tt + (f1 - f0) / (2 * dur) * tt**2)
            env = np.clip(np.minimum(tt / 2, (dur - tt) / 2), 0, 1)
            parts.append(rng.uniform(0.2, 0.4) * env * np.sin(ph))
        parts.append(np.zeros(int(rng.uniform(6, 9) / DT)))
    return np.concatenate(parts)


def disturbance(rng: np.random.Generator, n: int, sigma: float) -> np.ndarray:
    """First-order (Gauss-Markov) disturbance, correlation time TAU, stationary sigma."""
    a = math.exp(-DT / TAU)
    w = rng.standard_normal(n) * sigma * math.sqrt(1 - a * a)
    d = np.empty(n)
    d[0] = sigma * rng.standard_normal()
    for i in range(1, n):
        d[i] = a * d[i - 1] + w[i]
    return d


def flight(rng: np.random.Generator, sigma: float, kinds: list[str] | None = None,
           truth: dict | None = None) -> tuple[dict, np.ndarray, np.ndarray, np.ndarray]:
    """(truth, t, u, y) of one simulated channel flight."""
    if truth is None:
        truth = {"T": rng.uniform(0.2, 0.8), "zeta": rng.uniform(0.4, 1.0),
                 "k": rng.uniform(0.5, 2.0), "delay": rng.uniform(0.0, 0.05),
                 "bias": rng.uniform(-1, 1)}
    if kinds is None:
        kinds = list(rng.choice(["step", "chirp"], size=int(rng.integers(2, 6))))
    u = stick(rng, kinds, truth["T"])
    t = np.arange(u.size) * DT
    y = response(truth["T"], truth["zeta"], truth["k"], truth["delay"], truth["bias"],
                 u + disturbance(rng, u.size, sigma), DT)
    y = y + 0.005 * float(np.ptp(y)) * rng.standard_normal(u.size)
    return truth, t, u, y


def windows(t: np.ndarray, u: np.ndarray, y: np.ndarray) -> list:
    out = []
    for a, b in find_segments(t, u):
        m = (t >= a - 1e-9) & (t <= b + 1e-9)
        out.append((t[m], u[m], y[m]))
    return out


def one(rng: np.random.Generator, sigma: float) -> dict:
    truth, t, u, y = flight(rng, sigma)
    w = windows(t, u, y)
    tic = time.perf_counter()
    res, ev = identify_segments(w)
    row: dict = {"truth": truth, "segments": len(w), "seconds": time.perf_counter() - tic}
    if res is None:
        row["failed"] = True
        return row
    row["joint"] = _row(res, truth)
    row["parts"] = res.interval_parts
    own = [e.own for e in ev if e.own is not None]
    trusted = [r for r in own if r.trustworthy]
    if own:
        row["best"] = _row(max(trusted or own, key=lambda r: r.fit_percent), truth)
    row["validation_fit_percent"] = res.validation_fit_percent
    row["noise_model"] = res.noise_model
    return row


def _row(r, truth: dict) -> dict:
    d = {"trustworthy": r.trustworthy}
    for a in PARAMS:
        v, ci = getattr(r, a), getattr(r, f"{a}_ci")
        d[a] = v
        d[f"{a}_err"] = abs(v - truth[a]) / truth[a] * 100
        d[f"{a}_cover"] = bool(ci[0] <= truth[a] <= ci[1])
    d["max_err"] = max(d[f"{a}_err"] for a in PARAMS)
    return d


def summary(rows: list[dict], key: str) -> dict:
    rs = [r[key] for r in rows if key in r]
    out: dict = {"n": len(rs), "failed": sum(1 for r in rows if key not in r)}
    for a in PARAMS:
        e = np.array([r[f"{a}_err"] for r in rs])
        out[f"{a}_median"] = float(np.median(e)) if e.size else math.nan
        out[f"{a}_max"] = float(np.max(e)) if e.size else math.nan
        out[f"{a}_coverage"] = (100.0 * float(np.mean([r[f"{a}_cover"] for r in rs]))
                                if rs else math.nan)
    out["trusted"] = sum(1 for r in rs if r["trustworthy"])
    out["bad_trusted"] = sum(1 for r in rs if r["trustworthy"] and r["max_err"] > 15)
    return out


def run(args: argparse.Namespace) -> int:
    from mavid.cli_checks import count, seed

    count(args.flights, "--flights")
    seed(args.seed)
    levels = [s.strip() for s in args.levels.split(",") if s.strip()]
    bad = [lv for lv in levels if lv not in LEVELS]
    if bad:
        print(f"mavid bench gusts: unknown level {bad[0]!r}; choose from "
              f"{', '.join(LEVELS)}", file=sys.stderr)
        return 2
    rng = np.random.default_rng(args.seed)
    console = make_console(stderr=True)
    results: dict[str, list[dict]] = {}
    with console.status("") as status:
        for lv in levels:
            results[lv] = []
            for i in range(args.flights):
                status.update(f"gusts: {lv} flight {i + 1}/{args.flights}")
                results[lv].append(one(rng, LEVELS[lv]))
    summ = {lv: {"joint": summary(rs, "joint"), "best": summary(rs, "best"),
                 "ms_per_flight": 1000 * float(np.mean([r["seconds"] for r in rs]))}
            for lv, rs in results.items()}
    if args.json:
        print(json.dumps({"summary": summ, "flights": results}, default=float))
        return 0
    table = Table(title=f"bench gusts: {args.flights} flights per level, seed {args.seed} "
                        "(err % median/max; cover %; bad = >15 % off yet trusted)")
    for col in ("level", "fit", "T err", "ζ err", "k err", "cover T/ζ/k", "trusted",
                "bad"):
        table.add_column(col, justify="right" if col not in ("level", "fit") else "left")
    for lv, s in summ.items():
        for key, label in (("joint", "joint"), ("best", "best seg")):
            m = s[key]
            table.add_row(lv if key == "joint" else "", label,
                          *(f"{m[f'{a}_median']:.1f}/{m[f'{a}_max']:.0f}" for a in PARAMS),
                          "/".join(f"{m[f'{a}_coverage']:.0f}" for a in PARAMS),
                          f"{m['trusted']}/{m['n']}", str(m["bad_trusted"]))
    make_console().print(table)
    return 0
