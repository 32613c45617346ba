"""`mavid bench resolution`: fast plants logged slowly -- does T_upper hold the truth, is k
right and is its interval honest (mavid.resolution)?

Each case is a plant k/(T^2 s^2 + 2 zeta T s + 1) with a delay, simulated at 1 kHz with stick
steps to random levels every 1-2.5 s, logged at fs with AR(1) sensor noise (pole 0.7), in
several 12 s segments; the segments' joint fit (mavid.identify.segmented) then bound_fast. Per
case over the seeds: how often T was bounded, the share of bounds >= the true T (coverage,
~95 % or more expected), the median bound in samples, how often k was trusted, the share of
k intervals holding the true k and the median |k error|.
"""

from __future__ import annotations

import argparse
import json
import math

import numpy as np
from rich.table import Table
from scipy import signal

from mavid.console import console

HELP = "T_upper coverage and k accuracy for fast plants logged slowly (mavid.resolution)"
FINE_HZ = 1000.0
# (T [s], zeta, k, delay [s], log rate [Hz], segments, noise std)
CASES = ((0.05, 0.7, 30.0, 0.0, 10.0, 3, 0.5), (0.1, 0.5, 30.0, 0.1, 10.0, 4, 0.5),
         (0.02, 1.0, -12.0, 0.05, 5.0, 3, 0.5), (0.15, 0.7, 30.0, 0.0, 10.0, 3, 0.5))


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--seeds", type=int, default=20, help="flights per case (default 20)")
    p.add_argument("--json", action="store_true", help="print the rows as JSON")


def stick_steps(rng: np.random.Generator, t: np.ndarray, t0: float, t1: float) -> np.ndarray:
    """Stick steps to random levels in -0.6..0.6 every 1-2.5 s inside [t0, t1), 0 elsewhere."""
    u = np.zeros(t.size)
    s = t0
    while s < t1:
        u[(t >= s) & (t < t1)] = rng.uniform(-0.6, 0.6)
        s += rng.uniform(1.0, 2.5)
    return u


def fast_plant(rng: np.random.Generator, fs: float, T: float, k: float, *, zeta: float = 0.7,
               delay: float = 0.0, dur: float = 12.0, noise: float = 0.5
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t [s], u, y) of the plant simulated at FINE_HZ and logged at fs [Hz] (the stick held
    between log samples), AR(1) sensor noise of innovation std `noise`, trim 3."""
    t = np.arange(0.0, dur, 1 / FINE_HZ)
    u = stick_steps(rng, t, 0.5, dur)
    ud = np.interp(t - delay, t, u, left=0.0)
    y = signal.lsim(signal.lti([k], [T * T, 2 * zeta * T, 1.0]), ud, t)[1]
    step = int(round(FINE_HZ / fs))
    ts, us, ys = t[::step], u[::step], y[::step]
    return ts, us, ys + 3.0 + signal.lfilter([1], [1, -0.7], rng.normal(0, noise, ts.size))


def run_case(case: tuple, seeds: int) -> dict:
    """One case over `seeds` flights: the row of the table."""
    from mavid.identify.segmented import identify_segments
    from mavid.resolution import bound_fast

    T, zeta, k, delay, fs, nseg, noise = case
    bounded, cover, samples, trusted, k_cover, k_err = 0, 0, [], 0, 0, []
    for s in range(seeds):
        rng = np.random.default_rng(s)
        wins = [fast_plant(rng, fs, T, k, zeta=zeta, delay=delay, noise=noise)
                for _ in range(nseg)]
        with np.errstate(all="ignore"):
            res, _ = identify_segments(wins, name="bench")
        if res is None:
            continue
        bound_fast(res, wins)
        if res.T_upper is None:
            continue
        bounded += 1
        cover += res.T_upper >= T
        samples.append(res.T_upper * fs)
        trusted += "k" in res.trusted_parameters
        k_cover += res.k_ci[0] <= k <= res.k_ci[1]
        k_err.append(abs(res.k / k - 1))
    return {"T": T, "zeta": zeta, "k": k, "delay": delay, "fs": fs, "segments": nseg,
            "flights": seeds, "bounded": bounded,
            "T_upper_coverage": cover / bounded if bounded else math.nan,
            "T_upper_samples_median": _median(samples), "k_trusted": trusted,
            "k_coverage": k_cover / bounded if bounded else math.nan,
            "k_error_median": _median(k_err)}


def _median(v: list[float]) -> float:
    return float(np.median(v)) if v else math.nan


def run(args: argparse.Namespace) -> int:
    rows = [run_case(c, args.seeds) for c in CASES]
    if args.json:
        print(json.dumps(rows, indent=1))
        return 0
    t = Table(title="fast plants logged slowly: T_upper >= T (coverage, want >= 95 %), k")
    for c in ("T [s]", "fs", "T/dt", "bounded", "T_up>=T", "T_up [dt]", "k trusted",
              "k in CI", "|k err|"):
        t.add_column(c, justify="right")
    for r in rows:
        t.add_row(f"{r['T']:g}", f"{r['fs']:g}", f"{r['T'] * r['fs']:.2g}",
                  f"{r['bounded']}/{r['flights']}", f"{100 * r['T_upper_coverage']:.0f} %",
                  f"{r['T_upper_samples_median']:.2f}", f"{r['k_trusted']}/{r['bounded']}",
                  f"{100 * r['k_coverage']:.0f} %", f"{100 * r['k_error_median']:.1f} %")
    con = console()
    con.print(t)
    n = sum(r["bounded"] for r in rows)
    cov = sum(r["T_upper_coverage"] * r["bounded"] for r in rows if r["bounded"])
    kc = sum(r["k_coverage"] * r["bounded"] for r in rows if r["bounded"])
    con.print(f"all cases: T_upper >= T in {cov:.0f}/{n} bounded flights "
              f"({100 * cov / max(n, 1):.1f} %); k inside its 95 % interval in {kc:.0f}/{n} "
              f"({100 * kc / max(n, 1):.1f} %)")
    return 0
