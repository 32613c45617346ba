"""`mavid bench online`: the streaming estimator's per-sample cost and state size, its agreement
with the batch estimate, and the drop detector on lockstep SITL flights.

1. Cost: ns per OnlineEstimator.update (Python), per OnlineChangeDetector.update (two
   estimators + delay line), per estimate() read-out; state in numbers and bytes (float64).
2. Online vs batch: the estimate after the first manoeuvres of the payload-drop flight against
   mavid.identify's batch estimate on the same data, by SVF bandwidth (x 1/T): plain, with the
   stick delay line, and with the delay line plus the bias-compensated read-out (noise_var).
3. Detection: drop time error of the offline detector (scan + refinement) on silent drops
   (scripted sticks across the drop, and the bundled silent-drop pilot), its statistic on
   flights without a drop against the threshold.
4. With --flights N: live's online cue on mavid bench detect's SITL flights (the same seeds,
   drop times and input types; mavid.bench.online_flights), replayed through live's own path:
   false alarms per hour in calm and light / moderate / severe Dryden air, detection rate and
   delay on silent drops, the alarm's reading on pick-ups, alarms on the real logs; the
   previous cue (mavid.bench.online_glr) beside it. --json: one object for machines.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

HELP = "streaming estimator: ns/update, bytes of state, online vs batch, drop detection"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--samples", type=int, default=50_000,
                        help="samples for the timing (default 50000)")
    parser.add_argument("--seeds", type=int, default=3, help="SITL seeds per case (default 3)")
    parser.add_argument("--no-sitl", action="store_true", help="timing only")
    parser.add_argument("--flights", type=int, default=0,
                        help="with N > 0: only the online cue on mavid bench detect's flights, "
                             "N drop flights per case (no-drop: max(10, N/3) per case)")
    parser.add_argument("--air", default="calm,dryden-light,dryden,dryden-severe",
                        help="airs of the no-drop flights (mavid.bench.detect_flights.AIRS)")
    parser.add_argument("--drop-air", default="calm,dryden",
                        help="airs of the drop and pick-up flights")
    parser.add_argument("--seed", type=int, default=0, help="first seed (as bench detect)")
    parser.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    parser.add_argument("--json", action="store_true", help="one JSON object")


def _state_numbers(obj) -> int:
    """Scalars that an estimator or detector keeps between samples (what a firmware mirror
    would store): numbers in its attributes, lists, deques and sub-objects (not its config
    nor cached step coefficients)."""
    if isinstance(obj, bool | int | float):
        return 1
    if obj is None or isinstance(obj, str):
        return 0
    if isinstance(obj, list | tuple) or type(obj).__name__ == "deque":
        return sum(_state_numbers(v) for v in obj)
    if hasattr(obj, "__dict__"):
        return sum(_state_numbers(v) for k, v in vars(obj).items()
                   if k not in ("cfg", "_coef", "_step", "alarms", "delta", "cov"))
    return 0


def timing(n: int) -> list[tuple[str, float, str]]:
    from mavid.bench.online_glr import GLRConfig, GLRDetector
    from mavid.detect import DetectorConfig, OnlineChangeDetector
    from mavid.model import SecondOrder
    from mavid.online import OnlineEstimator

    rng = np.random.default_rng(0)
    dt = 0.02
    u = np.repeat(rng.uniform(-0.3, 0.3, n // 60 + 1), 60)[:n]
    y = SecondOrder(0.25, 0.5, 0.5, 0.06).simulate(u, dt) + rng.normal(0, 0.003, n)
    t = np.maximum.accumulate(np.arange(n) * dt + rng.uniform(0, 0.002, n))
    tl, ul, yl = t.tolist(), u.tolist(), y.tolist()
    rows = []
    est = OnlineEstimator(bandwidth=4.0)
    t0 = time.perf_counter_ns()
    for a, b, c in zip(tl, ul, yl, strict=True):
        est.update(a, b, c)
    ns = (time.perf_counter_ns() - t0) / n
    nst = _state_numbers(est)
    rows.append(("OnlineEstimator.update (jittered steps)", ns,
                 f"{nst} numbers = {8 * nst} B float64"))
    m = 2000
    t0 = time.perf_counter_ns()
    for _ in range(m):
        est.estimate()
    rows.append(("OnlineEstimator.estimate (4x4 solve + CIs)", (time.perf_counter_ns() - t0) / m,
                 "per read-out, not per sample"))
    for label, det in (("previous cue: LS GLR (bench.online_glr)",
                        GLRDetector(GLRConfig(bandwidth=4.0, delay=0.06))),
                       ("OnlineChangeDetector (whitened Wald)",
                        OnlineChangeDetector(DetectorConfig(bandwidth=4.0, delay=0.06)))):
        t0 = time.perf_counter_ns()
        for a, b, c in zip(tl, ul, yl, strict=True):
            det.update(a, b, c)
        ns = (time.perf_counter_ns() - t0) / n
        nd = _state_numbers(det)
        rows.append((f"{label}.update", ns, f"{nd} numbers = {8 * nd} B (delay line "
                                             f"{len(det.delay.line)} samples)"))
    return rows


def online_vs_batch(folder: Path) -> list[tuple]:
    import sitl
    from mavid.channels import extract_channels
    from mavid.identify import identify
    from mavid.logs import load
    from mavid.online import batch_track

    path = folder / "pd.tlog"
    sitl.record("payload-drop", seed=0, path=path)
    chans = extract_channels(load(path))
    rows = []
    for name in ("roll", "pitch", "altitude", "vx"):
        ch = chans[name]
        t, u, y = ch.window(ch.segments[0][0], 89.0)
        b = identify(t, u, y)
        for mode in ("none", "delay line", "delay + noise var"):
            use_delay = mode != "none"
            m = int(round(b.delay / ch.dt)) if use_delay else 0
            ud = np.r_[np.full(m, u[0]), u[: u.size - m]]
            nv = b.residual_rms**2 if mode == "delay + noise var" else 0.0
            errs = []
            for f in (0.5, 1.0, 2.0):
                tr = batch_track(t, ud, y, every=0.5, bandwidth=f / b.T, forgetting_time=1e6,
                                 noise_var=nv)
                errs.append((100 * (tr.T[-1] / b.T - 1), 100 * (tr.zeta[-1] / b.zeta - 1)))
            rows.append((name, b.T, b.zeta, mode, b.delay if use_delay else 0.0, errs))
    return rows


def detection(folder: Path, seeds: int) -> list[tuple]:
    import sitl
    from mavid.channels import extract_channels
    from mavid.drop import detect_drop
    from mavid.logs import load

    rows = []
    rng = np.random.default_rng(7)
    cases = []
    for s in range(seeds):
        drop = float(np.round(rng.uniform(25, 45), 2))
        prog = folder / f"prog{s}.csv"
        lines = []
        for axis in ("roll", "pitch", "throttle"):
            t = 0.5
            while t < 60:
                lines.append((t, axis, rng.uniform(-0.3, 0.3)))
                t += rng.uniform(0.8, 2.5)
        lines.sort()
        prog.write_text("t,channel,value\n" + "".join(f"{t:.2f},{a},{v:.3f}\n"
                                                      for t, a, v in lines))
        sc = folder / f"sc{s}.toml"
        sc.write_text(f'duration = 60.0\ndrop_time = {drop}\ndrop_event_in_log = false\n'
                      f'[pilot]\nmode = "programme"\nprogramme = "{prog.name}"\n')
        cases.append(("scripted sticks, silent drop", str(sc), s, {}))
    for s in range(seeds):
        cases.append(("bundled silent-drop", "silent-drop", s, {}))
    for s in range(seeds):
        cases.append(("no-drop", "no-drop", s, {}))
        cases.append(("noisy, no release", "noisy", s, {"drop_time": None}))
    for label, sc, s, kw in cases:
        path = folder / f"d_{len(rows)}.tlog"
        truth = sitl.record(sc, seed=s, path=path, **kw)
        t0 = time.perf_counter()
        det = detect_drop(extract_channels(load(path)))
        el = time.perf_counter() - t0
        rows.append((label, s, truth["drop"]["time"], det, el))
    return rows


def flights_section(args: argparse.Namespace) -> int:
    """Section 4: the online cue on SITL flights and real logs (see module docstring)."""
    import json
    import sys
    from concurrent.futures import ProcessPoolExecutor

    from mavid.bench import online_flights as of
    from mavid.bench.detect import LOG_SUFFIXES, REFDATA
    from mavid.bench.detect_flights import AIRS

    airs = tuple(a.strip() for a in args.air.split(",") if a.strip())
    drop_airs = tuple(a.strip() for a in args.drop_air.split(",") if a.strip())
    bad = [a for a in airs + drop_airs if a not in AIRS]
    if bad:
        print(f"mavid bench online: error: --air/--drop-air: unknown {', '.join(bad)} "
              f"(choose from {', '.join(AIRS)})", file=sys.stderr)
        return 2
    tic = time.perf_counter()
    timing_rows = timing(min(args.samples, 20_000))
    real_paths = sorted(str(p) for p in REFDATA.glob("*") if p.suffix.lower() in LOG_SUFFIXES)
    with tempfile.TemporaryDirectory(prefix="mavid-bench-online-") as folder:
        todo = of.jobs(args.flights, args.seed, folder, airs, drop_airs)
        rows = []
        with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
            for i, r in enumerate(pool.map(of.run_flight, todo, chunksize=1), 1):
                rows.append(r)
                if i % 10 == 0 or i == len(todo):
                    print(f"  {i}/{len(todo)} flights ({time.perf_counter() - tic:.0f} s)",
                          file=sys.stderr, flush=True)
            real = list(pool.map(of.real_log, real_paths))
    summary = of.summarise(rows)
    if args.json:
        print(json.dumps({"timing": [{"what": w, "ns": ns, "state": st}
                                     for w, ns, st in timing_rows],
                          "summary": summary, "real_logs": real, "flights": rows,
                          "seconds": time.perf_counter() - tic}))
        return 0
    print(f"mavid bench online --flights {args.flights} (mavid bench detect's flights, "
          f"{time.perf_counter() - tic:.0f} s)")
    for w, ns, st in timing_rows:
        print(f"{w[:44]:44s} {ns / 1000:6.1f} us  {st[:26]}")
    print(of.tables(summary, real))
    return 0


def run(args: argparse.Namespace) -> int:
    from rich.table import Table

    if args.flights > 0:
        return flights_section(args)

    from mavid.console import console
    from mavid.detect import DEFAULT_THRESHOLD

    con = console()
    tab = Table(title=f"streaming cost, Python {args.samples} samples (C: firmware_module bench)")
    for c in ("what", "ns per call", "state"):
        tab.add_column(c)
    for what, ns, state in timing(args.samples):
        tab.add_row(what, f"{ns:,.0f}", state)
    con.print(tab)
    if args.no_sitl:
        return 0
    with tempfile.TemporaryDirectory() as d:
        folder = Path(d)
        tab = Table(title="online T, zeta after the pre-drop manoeuvres vs batch (mavid.identify)"
                          ", error in % by SVF bandwidth")
        for c in ("channel", "batch T [s]", "batch ζ", "stick delay / noise", "delay [s]",
                  "0.5/T: T, ζ", "1/T: T, ζ", "2/T: T, ζ"):
            tab.add_column(c)
        for name, T, z, mode, dl, errs in online_vs_batch(folder):
            tab.add_row(name, f"{T:.4f}", f"{z:.4f}", mode, f"{dl:.3f}",
                        *[f"{a:+.1f}, {b:+.1f}" for a, b in errs])
        con.print(tab)
        tab = Table(title=f"offline drop detection (threshold {DEFAULT_THRESHOLD:g})")
        for c in ("flight", "seed", "true drop [s]", "detected", "t [s]", "error [s]",
                  "interval [s]", "statistic", "time [s]"):
            tab.add_column(c)
        for label, s, true_t, det, el in detection(folder, args.seeds):
            err = "-" if true_t is None or not det.detected else f"{det.t - true_t:+.2f}"
            iv = (f"{det.interval[0]:.2f}-{det.interval[1]:.2f}" if det.detected else "-")
            tab.add_row(label, str(s), "-" if true_t is None else f"{true_t:.2f}",
                        "yes" if det.detected else "no",
                        f"{det.t:.2f}" if det.detected else "-", err, iv, f"{det.stat:.1f}",
                        f"{el:.2f}")
        con.print(tab)
    return 0
