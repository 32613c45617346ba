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


def _state_numbers(est) -> int:
    """Scalars that the estimator keeps between samples (what the firmware mirror stores)."""
    n = 0
    for k, v in vars(est).items():
        if k in ("cfg", "_coef"):
            continue
        if isinstance(v, float | int | bool):
            n += 1
        elif isinstance(v, list):
            n += len(v)
    return n


def timing(n: int) -> list[tuple[str, float, str]]:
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
    det = OnlineChangeDetector(DetectorConfig(bandwidth=4.0, delay=0.06))
    t0 = time.perf_counter_ns()
    for a, b, c in zip(tl, ul, yl, strict=True):
        det.update(a, b, c)
    ns = (time.perf_counter_ns() - t0) / n
    nd = _state_numbers(det.ref) + _state_numbers(det.cur) + 2 * len(det._line) + 6
    rows.append(("OnlineChangeDetector.update (GLR every 0.1 s)", ns,
                 f"{nd} numbers = {8 * nd} B (delay line {len(det._line)} samples)"))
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


def run(args: argparse.Namespace) -> int:
    from rich.table import Table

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
