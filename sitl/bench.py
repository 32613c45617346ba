"""Benchmark of the simulated vehicle: lockstep recording speed and what identification recovers
from the recording (truth beside the estimate). Run: `python -m sitl.bench`."""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HELP = "lockstep SITL speed (180 s flight, target <= 3 s) and identification vs truth"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenario", default="payload-drop")
    p.add_argument("--seeds", type=int, default=3, help="flights per configuration")
    p.add_argument("--no-identify", action="store_true", help="speed table only")


#: Where each channel's response is in the log: (message, field, scale to output units).
FIELDS = {"roll": ("ATTITUDE", "roll", 1.0), "pitch": ("ATTITUDE", "pitch", 1.0),
          "altitude": ("GLOBAL_POSITION_INT", "relative_alt", 1e-3),
          "forward": ("LOCAL_POSITION_NED", "vx", 1.0),
          "lateral": ("LOCAL_POSITION_NED", "vy", 1.0),
          "yaw_rate": ("ATTITUDE", "yawspeed", 1.0)}


def tlog_channel(path: Path, name: str, rc: int):
    """(t [s], u = (RCn - 1500)/500, y) of a channel from a sitl tlog, at the instants where
    both the response message and RC_CHANNELS were sent (same simulation step)."""
    from pymavlink import mavutil

    mtype, field, scale = FIELDS[name]
    conn = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    out, rcs = {}, {}
    while (m := conn.recv_match(type=[mtype, "RC_CHANNELS"])) is not None:
        if m.get_type() == mtype:
            out[m.time_boot_ms] = getattr(m, field) * scale
        else:
            rcs[m.time_boot_ms] = getattr(m, f"chan{rc}_raw")
    ts = sorted(set(out) & set(rcs))
    return (np.array(ts) / 1000.0, (np.array([rcs[k] for k in ts]) - 1500) / 500.0,
            np.array([out[k] for k in ts]))


def run(args: argparse.Namespace) -> int:
    from sitl.lockstep import simulate
    from sitl.scenario import resolve

    sc = resolve(args.scenario)
    print(f"lockstep recording, scenario {sc.name}, {sc.duration:.0f} s flights "
          f"(target: <= 3 s wall for 180 s at 200 Hz)")
    print(f"{'physics':>8s} {'tlog':>5s} {'messages':>9s} {'wall s':>7s} {'x real time':>12s}")
    with tempfile.TemporaryDirectory() as d:
        for dt in (0.005, 0.0025):
            for with_log in (False, True):
                walls, recs = [], 0
                for seed in range(args.seeds):
                    path = Path(d) / f"b{seed}.tlog" if with_log else None
                    t0 = time.perf_counter()
                    f = simulate(sc.with_(dt=dt), seed, path, keep_arrays=False)
                    walls.append(time.perf_counter() - t0)
                    recs = f.records
                w = float(np.median(walls))
                print(f"{1 / dt:6.0f}Hz {'yes' if with_log else 'no':>5s} {recs:9d} {w:7.2f} "
                      f"{sc.duration / w:12.0f}")
        if args.no_identify:
            return 0
        try:
            from mavid.identify import identify
        except ImportError:
            print("mavid.identify not available: identification table skipped")
            return 0
        print("\nidentification from the recorded tlog (response message vs RC_CHANNELS), "
              "per manoeuvre segment, default method")
        print(f"{'seed':>4s} {'chan':8s} {'phase':6s} {'T true':>7s} {'T est':>7s} {'err %':>6s} "
              f"{'z true':>7s} {'z est':>7s} {'k true':>7s} {'k est':>7s}")
        for seed in range(args.seeds):
            path = Path(d) / f"id{seed}.tlog"
            f = simulate(sc, seed, path, keep_arrays=False)
            tr = f.truth
            for name in ("roll", "pitch", "altitude", "forward"):
                ch = tr["channels"][name]
                t, u, y = tlog_channel(path, name, ch["rc_channel"])
                for seg in (s for s in tr["pilot"]["segments"] if s["channel"] == name):
                    drop = tr["drop"]["time"]
                    key = "before" if drop is None or seg["t1"] <= drop + 1e-9 else "after"
                    want = ch[key]
                    try:
                        r = identify(t, u, y, t0=seg["t0"], t1=seg["t1"])
                    except Exception as exc:  # noqa: BLE001 - report, keep benchmarking
                        print(f"{seed:4d} {name:8s} {key:6s} failed: {exc}")
                        continue
                    print(f"{seed:4d} {name:8s} {key:6s} {want['T']:7.4f} {r.T:7.4f} "
                          f"{100 * (r.T / want['T'] - 1):+6.1f} {want['zeta']:7.4f} "
                          f"{r.zeta:7.4f} {want['k']:7.3f} {r.k:7.3f}")
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m sitl.bench", description=HELP)
    add_arguments(p)
    return run(p.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
