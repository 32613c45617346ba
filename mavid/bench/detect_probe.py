"""`mavid bench detect_probe`: silent-drop detection on flights that `bench detect` does not
make, to check that the detector was not fitted to its own benchmark.

Each flight draws, from its seed: the input type (steps, chirps, mixed, in turn); the event
(drop, none or pick-up); 120 or 180 s; the vehicle (every channel's inertia x 0.5-2, damping
x 0.7-1.5, actuator delay + 0-80 ms); the telemetry (ATTITUDE and RC_CHANNELS at 10, 25 or
50 Hz, GLOBAL_POSITION_INT at 5-25 Hz); the payload (0.2-0.6 kg); the air (calm, or light or
moderate Dryden turbulence with a 2-9 m/s mean wind from any direction). The drop time is
uniform over 30-75 % of the flight. Reported per flight: what the analysis said, its error
and whether its 95 % interval holds the truth, and whether the drop is measurable
(`bench detect`'s eligibility: on some channel the pre/post T shift exceeds 3x the wider of
their 95 % intervals, fitted at the true time); and overall: detections (of all drops and of
the measurable ones), coverage, median |error|, false alarms on no-drop flights, pick-ups
read as "change of dynamics".
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path

import numpy as np

from mavid.bench.detect import measurable

HELP = "silent drops on varied vehicles, delays, stream rates and winds (not bench detect's)"
INPUTS = ("steps", "chirps", "mixed")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--flights", type=int, default=32, help="flights (default 32)")
    parser.add_argument("--seed", type=int, default=3000, help="first seed (default 3000)")
    parser.add_argument("-j", "--jobs", type=int, default=2, help="worker processes")
    parser.add_argument("--json", action="store_true", help="one JSON object on stdout")


def fly_and_analyse(job: tuple[int, str]) -> dict:
    """One probe flight (module docstring) flown, analysed and scored."""
    seed, folder = job
    import sitl
    from mavid.bench import detect_flights as df
    from mavid.channels import extract_channels
    from mavid.drop import analyse_drop
    from mavid.logs import load
    from sitl.programme import ScriptedProgramme
    from sitl.wind import WindSpec

    rng = np.random.default_rng([seed, 4242])
    inputs = INPUTS[seed % 3]
    event = "none" if seed % 8 == 7 else ("drop", "none", "drop", "pickup")[seed % 4]
    duration = float(rng.choice([120.0, 180.0]))
    t_event = float(rng.uniform(0.3, 0.75) * duration)
    base = sitl.resolve("no-drop")
    s_in, s_d = float(rng.uniform(0.5, 2.0)), float(rng.uniform(0.7, 1.5))
    extra = float(rng.uniform(0.0, 0.08))
    chans = {n: replace(c, inertia=c.inertia * s_in, damping=c.damping * s_d,
                        delay=c.delay + extra) for n, c in base.channels.items()}
    rate = float(rng.choice([10.0, 25.0, 50.0]))
    streams = {**base.streams, "ATTITUDE": rate, "RC_CHANNELS": rate,
               "GLOBAL_POSITION_INT": min(rate, float(rng.choice([5.0, 10.0, 25.0])))}
    mass = float(rng.uniform(0.2, 0.6))
    turbulence = str(rng.choice(["calm", "light", "moderate"]))
    base = base.with_(channels=chans, streams=streams, payload_mass=mass)
    spec = df.FlightSpec(inputs, "calm", event, t_event, duration, seed)
    prng = np.random.default_rng([seed, 5])
    rows, _ = df.programme(inputs, duration, prng)

    def setup(ap) -> None:
        ap.pilot = ScriptedProgramme(rows, "probe")
        ap.dyn.step = df._Plant(ap, spec, np.random.default_rng(prng.integers(2**63)), mass)

    over: dict = {"payload_mass": 0.0} if event == "pickup" else {}
    if turbulence != "calm":
        over["wind"] = WindSpec(speed=float(rng.uniform(2, 9)),
                                direction=float(rng.uniform(0, 360)), turbulence=turbulence)
    path = Path(folder) / f"probe-{seed}.tlog"
    sitl.simulate(base, seed=seed, path=path, duration=duration, keep_arrays=False,
                  pilot="none", setup=setup, drop_event_in_log=False, **over)
    log = load(path)
    chans_of_log = extract_channels(log)
    tic = time.perf_counter()
    a = analyse_drop(log, chans_of_log)
    seconds = time.perf_counter() - tic
    eligible = event == "drop" and measurable(log, chans_of_log, t_event)
    path.unlink()
    Path(str(path) + ".truth.json").unlink(missing_ok=True)
    interval = None if a is None or a.detection is None else list(a.detection.interval)
    return {"seed": seed, "inputs": inputs, "event": event, "air": turbulence, "hz": rate,
            "inertia_x": round(s_in, 2), "extra_delay": round(extra, 3), "mass": round(mass, 2),
            "t_true": t_event if event != "none" else None,
            "kind": None if a is None else a.kind, "t": None if a is None else a.t,
            "interval": interval, "eligible": eligible, "seconds": seconds}


def summarise(rows: list[dict]) -> dict:
    drops = [r for r in rows if r["event"] == "drop"]
    det = [r for r in drops if r["kind"] == "payload drop"]
    err = [abs(r["t"] - r["t_true"]) for r in det]
    cover = [r["interval"][0] <= r["t_true"] <= r["interval"][1] for r in det if r["interval"]]
    none = [r for r in rows if r["event"] == "none"]
    pick = [r for r in rows if r["event"] == "pickup"]
    elig = [r for r in drops if r["eligible"]]
    return {"drops": len(drops), "detected": len(det), "eligible": len(elig),
            "detected_eligible": sum(r["kind"] == "payload drop" for r in elig),
            "err_median": float(np.median(err)) if err else None,
            "err_max": float(np.max(err)) if err else None,
            "within_0.3s": int(sum(e <= 0.3 for e in err)),
            "coverage": float(np.mean(cover)) if cover else None,
            "no_drop": len(none), "false_alarms": sum(r["kind"] is not None for r in none),
            "pickups": len(pick),
            "pickup_as_change": sum(r["kind"] == "change of dynamics" for r in pick)}


def _row(r: dict) -> str:
    got = r["kind"] or "-"
    err = cover = ""
    if r["t_true"] is not None and r["t"] is not None:
        err = f"{r['t'] - r['t_true']:+6.2f}"
        if r["interval"]:
            cover = "in" if r["interval"][0] <= r["t_true"] <= r["interval"][1] else "OUT"
    return (f"{r['seed']:5d} {r['inputs']:6s} {r['event']:6s} {r['air']:8s} {r['hz']:3.0f} "
            f"{r['inertia_x']:4.2f} {1000 * r['extra_delay']:3.0f} {r['mass']:4.2f} "
            f"{got:18s} {err:>6s} {cover:3s} {'E' if r['eligible'] else ''}")


def run(args: argparse.Namespace) -> int:
    from mavid.cli_checks import count, seed

    count(args.flights, "--flights")
    count(args.jobs, "--jobs")
    seed(args.seed)
    tic = time.perf_counter()
    rows = []
    with tempfile.TemporaryDirectory(prefix="mavid-probe-") as folder, \
            ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        seeds = [(args.seed + k, folder) for k in range(args.flights)]
        if not args.json:
            print(" seed input  event  air       Hz  J x +ms   kg reported"
                  "               err s cov E=measurable")
        for r in pool.map(fly_and_analyse, seeds):
            rows.append(r)
            if not args.json:
                print(_row(r), flush=True)
            else:
                print(f"  {len(rows)}/{args.flights} flights", file=sys.stderr, flush=True)
    s = summarise(rows)
    if args.json:
        print(json.dumps({"summary": s, "flights": rows, "seconds": time.perf_counter() - tic}))
        return 0
    med = "-" if s["err_median"] is None else f"{s['err_median']:.2f}"
    cov = "-" if s["coverage"] is None else f"{100 * s['coverage']:.0f} %"
    print(f"drops {s['drops']} ({s['eligible']} measurable): detected {s['detected']} "
          f"({s['detected_eligible']} of the measurable), |err| median {med} s "
          f"({s['within_0.3s']} within 0.3 s), interval holds the truth {cov}")
    print(f"no-drop flights {s['no_drop']}: false alarms {s['false_alarms']}; pick-ups "
          f"{s['pickups']}: read as change of dynamics {s['pickup_as_change']}")
    print(f"({time.perf_counter() - tic:.0f} s)")
    return 0
