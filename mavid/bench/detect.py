"""`mavid bench detect`: silent payload drops found from the dynamics alone, on lockstep SITL
flights that vary the input (steps, chirps, mixed) and the air (calm, OU gusts, the SITL's
moderate Dryden turbulence), drops at random
times (often mid-manoeuvre); false alarms on no-drop flights of the same cases, on payload
pick-ups (must read "change of dynamics"), on every public log in ../shared/refdata/logs; and
the event-based path (logged release) against the truth.

Per case: flights; eligible = flights whose drop is measurable, i.e. on some channel the
event-based pre/post fits at the true time differ in T by more than 3x the wider of the two
95 % interval widths; det = payload drops reported among the eligible; |err| median/max of
the reported time; cover = reported 95 % interval containing the true time among the
detections; wid = median width of that interval [s]; det/all = payload drops reported among
all drop flights (of which there are that many); false = reports on the
no-drop flights of the case. Beside the time error, per case, of the detections the
placement placed: how many fell within NEAR s of the truth, how many the placement's own
posterior expects there at its estimate, and the most any estimate could expect (the data's
limit: issue 12 asks for a median |err| <= NEAR s, i.e. half the detections). Flights are made by
mavid.bench.detect_flights; the pool runs `--jobs` processes (default 2). `--rate 10` logs
every flight's attitude, stick and position at 10 Hz (a common telemetry rate) instead.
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

HELP = "silent drop detection: rate, time error, interval coverage, false alarms"
NEAR = 0.3  # [s] the issue's median time error


def _refdata() -> Path:
    """../shared/refdata/logs beside the checkout (or any parent's shared/refdata/logs)."""
    for up in Path(__file__).resolve().parents:
        if (up / "shared" / "refdata" / "logs").is_dir():
            return up / "shared" / "refdata" / "logs"
    return Path("shared/refdata/logs")


REFDATA = _refdata()
LOG_SUFFIXES = (".tlog", ".bin", ".ulg", ".px4log")


def add_flight_arguments(parser: argparse.ArgumentParser, flights: int, air: str) -> None:
    """The flight benchmarks' options (bench detect, bench live; checked by flight_args)."""
    parser.add_argument("--flights", type=int, default=flights,
                        help=f"drop flights per case (default {flights}; no-drop: max(10, N/3) "
                             "per case)")
    parser.add_argument("-j", "--jobs", type=int, default=2, help="worker processes (default 2)")
    parser.add_argument("--duration", type=float, default=120.0, help="flight length [s]")
    parser.add_argument("--seed", type=int, default=0, help="first seed")
    parser.add_argument("--rate", type=float, default=0.0,
                        help="log rate [Hz] of attitude, stick and position (default: the "
                             "SITL's 50 Hz attitude and stick, 25 Hz position)")
    parser.add_argument("--air", default=air,
                        help="comma-separated air cases: calm, ou (first-order gusts), dryden "
                             f"(SITL moderate turbulence), dryden-light/-severe (default {air})")
    parser.add_argument("--json", action="store_true", help="one JSON object on stdout")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_flight_arguments(parser, 30, "calm,ou,dryden")
    parser.add_argument("--refdata", default=str(REFDATA), help="folder of real logs")


def measurable(log, chans, t_true: float) -> bool:
    """Whether a drop at t_true [s] is measurable (eligible): on some channel fitted before
    and after the true time, |T shift| > 3x the wider of the two 95 % T intervals."""
    from mavid.drop import analyse_drop

    a = analyse_drop(log, chans, t_drop=t_true)
    for c in a.channels if a is not None else []:
        if not c.ok:
            continue
        w = max(c.pre.T_ci[1] - c.pre.T_ci[0], c.post.T_ci[1] - c.post.T_ci[0])
        if math.isfinite(w) and abs(c.post.T - c.pre.T) > 3.0 * w:
            return True
    return False


def run_flight(job: tuple) -> dict:
    """One flight: fly, analyse, score (runs in a worker process); a flight whose analysis
    raises is a row with 'failed' (the exception), counted and named in the table."""
    try:
        return _run_flight(job)
    except Exception as exc:  # noqa: BLE001 - one broken flight must not end the run
        inputs, gusts, event, _, _, seed, *_ = job
        return {"inputs": inputs, "gusts": gusts if isinstance(gusts, str) else
                ("ou" if gusts else "calm"), "event": event, "seed": seed,
                "failed": f"{type(exc).__name__}: {exc}"}


def _run_flight(job: tuple) -> dict:
    from mavid.bench.detect_flights import FlightSpec, fly
    from mavid.channels import extract_channels
    from mavid.drop import analyse_drop
    from mavid.logs import load

    inputs, gusts, event, t_event, duration, seed, folder, rate = job
    spec = FlightSpec(inputs, gusts, event, t_event, duration, seed, rate)
    path = Path(folder) / f"{inputs}-{spec.air}-{event}-{seed}.tlog"
    truth = fly(spec, path)
    log = load(path)
    chans = extract_channels(log)
    tic = time.perf_counter()
    a = analyse_drop(log, chans)
    out = {"inputs": inputs, "gusts": spec.air, "event": event, "seed": seed,
           "t_true": truth["event"]["time"], "mid": truth["event"]["mid_manoeuvre"],
           "reported": a is not None, "kind": None if a is None else a.kind,
           "t": None if a is None else a.t, "seconds": time.perf_counter() - tic}
    if a is not None and a.detection is not None:
        out["interval"] = list(a.detection.interval)
        out["placed_interval"] = list(a.detection.placed_interval)
        out["scan_interval"] = list(a.detection.coarse_interval)
        pl = a.detection.placement
        if pl is not None:
            out["p_near"] = pl.probability_near(a.t, NEAR)
            out["p_near_best"] = pl.best_probability(NEAR)
    elif a is None and event == "drop":  # why not: did the detector fire (then the fits' gate)?
        from mavid.drop import detect_drop

        det = detect_drop(chans)
        out["detector"] = {"detected": det.detected, "t": det.t, "stat": det.stat,
                           "support": det.support}
    if event == "drop":
        out["eligible"] = measurable(log, chans, t_event)
    path.unlink()
    Path(str(path) + ".truth.json").unlink(missing_ok=True)
    return out


def run_event(job: tuple) -> dict:
    """A logged release (DO_GRIPPER in the log): the event path's time against the truth."""
    import sitl
    from mavid.channels import extract_channels
    from mavid.drop import analyse_drop
    from mavid.logs import load

    seed, t_drop, folder = job
    path = Path(folder) / f"event-{seed}.tlog"
    truth = sitl.record("payload-drop", seed=seed, path=path, drop_time=t_drop)
    log = load(path)
    a = analyse_drop(log, extract_channels(log))
    path.unlink()
    Path(str(path) + ".truth.json").unlink(missing_ok=True)
    return {"t_true": truth["drop"]["time"], "t": None if a is None else a.t,
            "source": None if a is None else a.source}


def run_real(path: str) -> dict:
    from mavid.channels import extract_channels
    from mavid.drop import analyse_drop
    from mavid.errors import MavidError
    from mavid.logs import load

    try:
        log = load(path)
        a = analyse_drop(log, extract_channels(log))
    except MavidError as exc:
        return {"file": Path(path).name, "error": str(exc)}
    return {"file": Path(path).name, "reported": a is not None,
            "kind": None if a is None else a.kind, "t": None if a is None else a.t}


def jobs(n: int, duration: float, seed0: int, folder: str,
         airs: tuple[str, ...] = ("calm", "ou", "dryden"), rate: float = 0.0) -> list[tuple]:
    """The flights: n drops per input type and air, max(10, n/3) no-drop flights and a
    pick-up; rate [Hz] of the logged messages (0: the scenario's, see FlightSpec)."""
    from mavid.bench.detect_flights import INPUTS

    out = []
    n_none = max(10, n // 3)
    for inputs in INPUTS:
        for gusts in airs:
            for k in range(n):
                rng = np.random.default_rng([seed0 + k, 7])
                t_ev = float(rng.uniform(0.3 * duration, 0.75 * duration))
                out.append((inputs, gusts, "drop", t_ev, duration, seed0 + k, folder, rate))
            for k in range(n_none):
                out.append((inputs, gusts, "none", 0.0, duration, seed0 + 500 + k, folder,
                            rate))
            rng = np.random.default_rng([seed0, 9])
            out.append((inputs, gusts, "pickup", float(rng.uniform(0.4, 0.6) * duration),
                        duration, seed0 + 900, folder, rate))
    return out


def summarise(rows: list[dict]) -> list[dict]:
    """One summary per case (inputs x air)."""
    out = []
    for inputs in dict.fromkeys(r["inputs"] for r in rows):
        for gusts in dict.fromkeys(r["gusts"] for r in rows):
            case = [r for r in rows if r["inputs"] == inputs and r["gusts"] == gusts
                    and "failed" not in r]
            failed = [r for r in rows if r["inputs"] == inputs and r["gusts"] == gusts
                      and "failed" in r]
            drops = [r for r in case if r["event"] == "drop"]
            if not case and not failed:
                continue
            elig = [r for r in drops if r["eligible"]]
            det = [r for r in drops if r["reported"] and r["kind"] == "payload drop"]
            det_e = [r for r in elig if r["reported"] and r["kind"] == "payload drop"]
            err = [abs(r["t"] - r["t_true"]) for r in det]
            cover = [r["interval"][0] - 1e-6 <= r["t_true"] <= r["interval"][1] + 1e-6
                     for r in det if "interval" in r]
            width = [r["interval"][1] - r["interval"][0] for r in det if "interval" in r]
            placed = [r for r in det if "p_near" in r]
            none = [r for r in case if r["event"] == "none"]
            pick = [r for r in case if r["event"] == "pickup"]
            out.append({
                "inputs": inputs, "gusts": gusts, "flights": len(drops),
                "mid_manoeuvre": sum(r["mid"] for r in drops), "eligible": len(elig),
                "detected_eligible": len(det_e), "detected": len(det),
                "rate_eligible": len(det_e) / len(elig) if elig else None,
                "rate_all": len(det) / len(drops) if drops else None,
                "err_median": float(np.median(err)) if err else None,
                "err_max": float(np.max(err)) if err else None,
                "coverage": float(np.mean(cover)) if cover else None,
                "width_median": float(np.median(width)) if width else None,
                "placed": len(placed),
                "placed_near": sum(abs(r["t"] - r["t_true"]) <= NEAR for r in placed),
                "placed_near_expected": float(sum(r["p_near"] for r in placed)),
                "placed_near_best": float(sum(r["p_near_best"] for r in placed)),
                "no_drop_flights": len(none), "false_alarms": sum(r["reported"] for r in none),
                "failed_flights": [f"{r['event']} seed {r['seed']}: {r['failed'][:80]}"
                                   for r in failed],
                "pickups": len(pick),
                "pickup_as_drop": sum(r["kind"] == "payload drop" for r in pick),
                "pickup_as_change": sum(r["kind"] == "change of dynamics" for r in pick)})
    return out


def _f(x: float | None, fmt: str) -> str:
    if x is None:
        width = "".join(ch for ch in fmt.split(".")[0] if ch.isdigit())
        return "-".rjust(int(width)) if width else "-"
    return format(x, fmt)


def table(summary: list[dict], events: list[dict], real: list[dict]) -> str:
    lines = ["case           elig det/elig  rate det/all |err| med/max  cover wid s false/none",
             "-" * 79]
    for s in summary:
        case = f"{s['inputs']} {s['gusts']}"
        lines.append(f"{case:14s} {s['eligible']:4d} "
                     f"{s['detected_eligible']:4d}/{s['eligible']:<3d} "
                     f"{_f(s['rate_eligible'], '5.0%')} {s['detected']:3d}/{s['flights']:<3d} "
                     f"{_f(s['err_median'], '6.2f')}/{_f(s['err_max'], '<6.2f')}  "
                     f"{_f(s['coverage'], '5.0%')} {_f(s['width_median'], '5.1f')} "
                     f"{s['false_alarms']:5d}/{s['no_drop_flights']}")
    lines.append("-" * 79)
    pk = [(s["pickup_as_drop"], s["pickup_as_change"], s["pickups"]) for s in summary]
    lines.append(f"payload pick-ups: {sum(p[2] for p in pk)} flights, reported as drop "
                 f"{sum(p[0] for p in pk)}, as change of dynamics {sum(p[1] for p in pk)}")
    errs = [abs(e["t"] - e["t_true"]) for e in events if e["t"] is not None]
    lines.append(f"event path: {len(events)} logged releases, "
                 f"{sum(e['source'] == 'event' for e in events)} found, max |t - truth| "
                 f"{_f(max(errs) if errs else None, '.3f')} s (limit 0.05)")
    lines.append(f"placed detections within {NEAR} s of the truth: found / expected by "
                 "their")
    lines.append("posterior at the estimate / most any estimate could expect (the data's "
                 "limit)")
    for s in summary:
        if s["placed"]:
            lines.append(f"  {s['inputs'] + ' ' + s['gusts']:14s} {s['placed']:3d} placed: "
                         f"{s['placed_near']:3d} / {s['placed_near_expected']:5.1f} / "
                         f"{s['placed_near_best']:5.1f}")
    for s in summary:
        for f in s["failed_flights"]:
            lines.append(f"FAILED {s['inputs']} {s['gusts']} {f}"[:79])
    bad = [r["file"] for r in real if r.get("reported")]
    lines.append(f"real logs: {len(real)}, reports {len(bad)}"
                 + (f" ({', '.join(bad)})" if bad else "")
                 + "".join(f"\n  {r['file']}: error {r['error'][:60]}" for r in real
                           if "error" in r))
    return "\n".join(lines)


def flight_args(args: argparse.Namespace) -> tuple[str, ...]:
    """Check the flight benchmarks' --flights, --jobs, --seed, --rate [Hz] and --air (one
    line each for a mistake, MavidError); the air cases."""
    from mavid.bench.detect_flights import AIRS
    from mavid.cli_checks import count, seed
    from mavid.errors import MavidError

    count(args.flights, "--flights")
    count(args.jobs, "--jobs")
    seed(args.seed)
    if args.rate and not 1.0 <= args.rate <= 200.0:
        raise MavidError(f"--rate {args.rate:g}: must be 1-200 Hz (the SITL steps at 200 Hz) "
                         "or 0 for the scenario's rates")
    airs = tuple(a.strip() for a in args.air.split(",") if a.strip())
    bad = [a for a in airs if a not in AIRS]
    if bad or not airs:
        raise MavidError(f"--air: unknown {', '.join(bad) or '(none)'} (choose from "
                         f"{', '.join(AIRS)})")
    return airs


def run(args: argparse.Namespace) -> int:
    airs = flight_args(args)
    tic = time.perf_counter()
    real_paths = sorted(str(p) for p in Path(args.refdata).glob("*")
                        if p.suffix.lower() in LOG_SUFFIXES) if Path(args.refdata).is_dir() else []
    with tempfile.TemporaryDirectory(prefix="mavid-bench-detect-") as folder:
        todo = jobs(args.flights, args.duration, args.seed, folder, airs, args.rate)
        ev_jobs = [(args.seed + k, float(np.random.default_rng([k, 3]).uniform(60, 120)), folder)
                   for k in range(5)]
        rows, events, real = [], [], []
        with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
            for i, r in enumerate(pool.map(run_flight, todo, chunksize=1), 1):
                rows.append(r)
                if i % 10 == 0 or i == len(todo):
                    print(f"  {i}/{len(todo)} flights ({time.perf_counter() - tic:.0f} s)",
                          file=sys.stderr, flush=True)
            events = list(pool.map(run_event, ev_jobs))
            real = list(pool.map(run_real, real_paths))
    summary = summarise(rows)
    if args.json:
        print(json.dumps({"rate_hz": args.rate or None, "summary": summary, "events": events,
                          "real_logs": real,
                          "flights": rows, "seconds": time.perf_counter() - tic}))
    else:
        rate = f", logged at {args.rate:g} Hz" if args.rate else ""
        print(f"mavid bench detect --flights {args.flights} ({args.duration:.0f} s flights"
              f"{rate}, {time.perf_counter() - tic:.0f} s)")
        print(table(summary, events, real))
    return 0
