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

What the defaults hold fixed can be varied, to try the estimator on flights unlike the ones
it was developed on (Variation): other pilot inputs (3-2-1-1 multisteps, doublets, random
stick, PRBS), a log rate, a delay range, a second-order (smoother) disturbance, other T and
zeta ranges, gains of either sign. The defaults fly exactly the original flights.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import asdict, dataclass

import numpy as np
from rich.table import Table
from scipy.signal import lfilter

from mavid.console import console as make_console
from mavid.errors import MavidError
from mavid.identify.segmented import identify_segments
from mavid.model import response
from mavid.segments import find_segments

HELP = "multi-segment fits in simulated gusty air: errors, interval coverage, trust"
LEVELS = {"calm": 0.0, "light": 0.025, "moderate": 0.05, "severe": 0.10}
DT = 0.02  # s (50 Hz telemetry)
TAU = 1.0  # s, disturbance correlation time
PARAMS = ("T", "zeta", "k")
INPUTS = ("step", "chirp", "3211", "doublet", "random", "prbs")


@dataclass(frozen=True)
class Variation:
    """What a bench-gusts flight varies beyond its level (the defaults: the original)."""

    inputs: tuple[str, ...] = ("step", "chirp")
    dt: float = DT  # s between samples
    delay: tuple[float, float] = (0.0, 0.05)  # s, uniform
    T: tuple[float, float] = (0.2, 0.8)  # s, uniform
    zeta: tuple[float, float] = (0.4, 1.0)  # uniform
    order: int = 1  # disturbance: first-order, or two first-order filters in series
    signed_k: bool = False  # the gain's sign drawn at random


DEFAULT = Variation()


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--flights", type=int, default=30, help="flights per level (default 30)")
    p.add_argument("--levels", default=",".join(LEVELS), help="comma-separated levels")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", action="store_true", help="print per-fit rows and summary as JSON")
    p.add_argument("--inputs", default="step,chirp",
                   help=f"pilot inputs drawn from (comma-separated: {', '.join(INPUTS)})")
    p.add_argument("--rate", type=float, default=1 / DT, help="log rate [Hz] (default 50)")
    p.add_argument("--delay", default="0,0.05", help="delay range LO,HI [s] (default 0,0.05)")
    p.add_argument("--T", dest="T_range", default="0.2,0.8", help="T range LO,HI [s]")
    p.add_argument("--zeta", dest="zeta_range", default="0.4,1.0", help="zeta range LO,HI")
    p.add_argument("--order", type=int, default=1, choices=(1, 2),
                   help="disturbance filter order (2: smoother gusts; default 1)")
    p.add_argument("--signed-k", action="store_true", help="gains of either sign")


def stick(rng: np.random.Generator, kinds: list[str], T: float, dt: float = DT) -> np.ndarray:
    """Normalised stick every dt [s]: 3 s quiet, then each manoeuvre followed by 6-9 s
    quiet. Chirps sweep 0.1-3 times the natural frequency 1/(2 pi T) (a SYSID sweep set up
    for the channel); 3-2-1-1s, doublets and PRBS have pulses scaled to T; "random" is a
    pilot's stick: low-passed noise for 12 s."""
    parts = [np.zeros(int(3 / dt))]
    for kind in kinds:
        if kind == "step":
            a = rng.uniform(0.2, 0.5) * rng.choice([-1.0, 1.0])
            for v in (a, -a, 0.5 * a, 0.0):
                parts.append(np.full(int(rng.uniform(1.5, 3.0) / dt), v))
        elif kind == "chirp":  # SYSID-style chirp over 20 s with 2 s fade in and out
            n, dur = int(20 / dt), 20.0
            tt = np.arange(n) * dt
            f0, f1 = 0.1 / (2 * np.pi * T), 3.0 / (2 * np.pi * T)
            ph = 2 * np.pi * (f0 * tt + (f1 - f0) / (2 * dur) * tt**2)
            env = np.clip(np.minimum(tt / 2, (dur - tt) / 2), 0, 1)
            parts.append(rng.uniform(0.2, 0.4) * env * np.sin(ph))
        else:
            parts.append(_pulses(rng, kind, T, dt))
        parts.append(np.zeros(int(rng.uniform(6, 9) / dt)))
    return np.concatenate(parts)


def _pulses(rng: np.random.Generator, kind: str, T: float, dt: float) -> np.ndarray:
    """A 3-2-1-1, doublet, PRBS or random-stick manoeuvre (stick units)."""
    a = rng.uniform(0.2, 0.5) * rng.choice([-1.0, 1.0])
    if kind == "3211":
        unit = max(0.7 * T, 0.3)
        return np.concatenate([np.full(int(m * unit / dt), v)
                               for m, v in ((3, a), (2, -a), (1, a), (1, -a))])
    if kind == "doublet":
        w = int(max(1.2 * T, 0.4) / dt)
        return np.concatenate([np.full(w, a), np.full(w, -a)])
    if kind == "prbs":
        hold = max(0.5 * T, 0.2)
        return np.concatenate([np.full(int(hold / dt), a if b else -a)
                               for b in rng.integers(0, 2, int(12 / hold))])
    if kind != "random":
        raise ValueError(f"unknown input {kind!r}")
    n = int(12 / dt)
    a_lp = math.exp(-dt / max(0.5 * T, 0.15))  # a low-pass from rest
    f = lfilter([1 - a_lp], [1, -a_lp], rng.standard_normal(n))
    ramp = np.clip(np.minimum(np.arange(n), n - np.arange(n)) * dt, 0, 1)
    return np.clip(0.6 * a * f / (np.std(f) + 1e-12) * ramp, -1, 1)


def disturbance(rng: np.random.Generator, n: int, sigma: float, dt: float = DT,
                order: int = 1) -> np.ndarray:
    """First-order (Gauss-Markov) disturbance, correlation time TAU, stationary sigma;
    order 2: that process filtered once more by the same pole, rescaled to sigma."""
    a = math.exp(-dt / TAU)
    w = rng.standard_normal(n) * sigma * math.sqrt(1 - a * a)
    d = np.empty(n)
    d[0] = sigma * rng.standard_normal()
    for i in range(1, n):
        d[i] = a * d[i - 1] + w[i]
    if order == 2:  # the same pole once more, from the process's start, rescaled to sigma
        d = lfilter([1 - a], [1, -a], d, zi=[a * d[0]])[0]
        d *= sigma / (float(np.std(d)) + 1e-300)
    return d


def flight(rng: np.random.Generator, sigma: float, kinds: list[str] | None = None,
           truth: dict | None = None, var: Variation = DEFAULT
           ) -> tuple[dict, np.ndarray, np.ndarray, np.ndarray]:
    """(truth, t, u, y) of one simulated channel flight."""
    if truth is None:
        truth = {"T": rng.uniform(*var.T), "zeta": rng.uniform(*var.zeta),
                 "k": rng.uniform(0.5, 2.0), "delay": rng.uniform(*var.delay),
                 "bias": rng.uniform(-1, 1)}
        if var.signed_k:
            truth["k"] *= float(rng.choice([-1.0, 1.0]))
    if kinds is None:
        kinds = list(rng.choice(list(var.inputs), size=int(rng.integers(2, 6))))
    u = stick(rng, kinds, truth["T"], var.dt)
    t = np.arange(u.size) * var.dt
    y = response(truth["T"], truth["zeta"], truth["k"], truth["delay"], truth["bias"],
                 u + disturbance(rng, u.size, sigma, var.dt, var.order), var.dt)
    y = y + 0.005 * float(np.ptp(y)) * rng.standard_normal(u.size)
    return truth, t, u, y


def windows(t: np.ndarray, u: np.ndarray, y: np.ndarray) -> list:
    out = []
    for a, b in find_segments(t, u):
        m = (t >= a - 1e-9) & (t <= b + 1e-9)
        out.append((t[m], u[m], y[m]))
    return out


def one(rng: np.random.Generator, sigma: float, var: Variation = DEFAULT) -> dict:
    truth, t, u, y = flight(rng, sigma, var=var)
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
        d[f"{a}_err"] = abs(v - truth[a]) / abs(truth[a]) * 100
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


def _range(text: str, name: str, lo: float) -> tuple[float, float]:
    try:
        a, b = (float(x) for x in text.split(","))
    except ValueError:
        raise MavidError(f"{name} must be LO,HI (two numbers), got {text!r}") from None
    if not (lo <= a <= b and math.isfinite(b)):
        raise MavidError(f"{name} must have {lo:g} <= LO <= HI, got {text!r}")
    return a, b


def variation(args: argparse.Namespace) -> Variation:
    """The Variation of the command line (MavidError naming the bad option)."""
    inputs = tuple(x.strip() for x in args.inputs.split(",") if x.strip())
    bad = [x for x in inputs if x not in INPUTS]
    if not inputs or bad:
        raise MavidError(f"--inputs: unknown input {bad[0] if bad else args.inputs!r}; "
                         f"choose from {', '.join(INPUTS)}")
    if not (math.isfinite(args.rate) and 2.0 <= args.rate <= 1000.0):
        raise MavidError(f"--rate must be 2..1000 Hz, got {args.rate:g}")
    T = _range(args.T_range, "--T", 0.0)
    if T[0] <= 0:
        raise MavidError(f"--T must be > 0 s, got {args.T_range!r}")
    return Variation(inputs=inputs, dt=1.0 / args.rate, delay=_range(args.delay, "--delay", 0.0),
                     T=T, zeta=_range(args.zeta_range, "--zeta", 0.05), order=args.order,
                     signed_k=args.signed_k)


def _shown(v) -> str:
    """A Variation field for the table's title."""
    if isinstance(v, (tuple, list)):
        return ",".join(f"{x:g}" if isinstance(x, float) else str(x) for x in v)
    return f"{v:g}" if isinstance(v, float) else str(v)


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
    var = variation(args)
    rng = np.random.default_rng(args.seed)
    console = make_console(stderr=True)
    results: dict[str, list[dict]] = {}
    with console.status("") as status:
        for lv in levels:
            results[lv] = []
            for i in range(args.flights):
                status.update(f"gusts: {lv} flight {i + 1}/{args.flights}")
                results[lv].append(one(rng, LEVELS[lv], var))
    summ = {lv: {"joint": summary(rs, "joint"), "best": summary(rs, "best"),
                 "ms_per_flight": 1000 * float(np.mean([r["seconds"] for r in rs]))}
            for lv, rs in results.items()}
    if args.json:
        print(json.dumps({"variation": asdict(var), "summary": summ, "flights": results},
                         default=float))
        return 0
    varied = ", ".join(f"{k} {_shown(v)}" for k, v in asdict(var).items()
                       if v != getattr(DEFAULT, k))
    table = Table(title=f"bench gusts: {args.flights} flights per level, seed {args.seed} "
                        + (f"({varied}) " if varied else "")
                        + "(err % median/max; cover %; bad = >15 % off yet trusted)")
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
