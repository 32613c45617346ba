"""`mavid bench fleet`: a mixed SITL fleet through `mavid batch` locally (1 and N workers) and
on a Dask LocalCluster; wall times, byte-identical outputs, and the flagged vehicles."""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from rich.table import Table

from mavid.batch import discover, run_batch
from mavid.console import console
from mavid.fleet import build, load_rows

HELP = "simulate a mixed fleet and time mavid batch: 1 vs N local workers vs Dask"


@dataclass(frozen=True)
class FleetPlan:
    """n_logs logs over n_vehicles vehicles (sysid 1..n); `heavy` vehicles carry a heavier
    payload; every `corrupt_every`-th log is damaged (truncated, bit-flipped or garbage).
    same_sysid: every vehicle is MAVLink system 1 (as real fleets are) and all logs share one
    folder, so only the board uid (AUTOPILOT_VERSION.uid = BOARD_UID0 + vehicle number)
    tells them apart."""

    n_logs: int = 200
    n_vehicles: int = 10
    heavy: tuple[int, ...] = (3, 8)
    payload: float = 0.4
    heavy_payload: float = 1.0
    duration: float = 60.0
    corrupt_every: int = 25
    seed: int = 0
    same_sysid: bool = False


BOARD_UID0 = 0x00C0FFEE00000000


def board_uid(vehicle: int) -> int:
    """The simulated board unique id of vehicle number `vehicle` (1-based)."""
    return BOARD_UID0 + vehicle


def make_fleet(directory: str | Path, plan: FleetPlan = FleetPlan()) -> dict[str, dict]:
    """Write the fleet's .tlog files (+ truth JSON); returns {path: info}."""
    import sitl

    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(plan.seed)
    info = {}
    for i in range(plan.n_logs):
        vehicle = 1 + i % plan.n_vehicles
        sysid = 1 if plan.same_sysid else vehicle
        mass = plan.heavy_payload if vehicle in plan.heavy else plan.payload
        folder = d / "all" if plan.same_sysid else d / f"v{vehicle:02d}"
        path = folder / f"flight{i:04d}.tlog"
        path.parent.mkdir(exist_ok=True)
        scenario = "payload-drop" if i % 7 == 3 else "no-drop"
        sitl.record(scenario, seed=plan.seed * 100_000 + i, path=path,
                    duration=plan.duration, sysid=sysid, payload_mass=mass,
                    uid=board_uid(vehicle),
                    **({"drop_time": plan.duration / 2} if scenario == "payload-drop" else {}))
        corrupt = plan.corrupt_every and i % plan.corrupt_every == plan.corrupt_every - 1
        if corrupt:
            data = bytearray(path.read_bytes())
            kind = int(rng.integers(3))
            if kind == 0:
                data = data[:1024]
            elif kind == 1:
                data = bytearray(rng.integers(0, 256, 4096, dtype=np.uint8).tobytes())
            else:
                idx = rng.integers(0, len(data), len(data) // 50)
                for j in idx:
                    data[j] ^= 1 << int(rng.integers(8))
            path.write_bytes(bytes(data))
        info[str(path)] = {"vehicle": vehicle, "uid": f"{board_uid(vehicle):016x}",
                           "sysid": sysid, "payload": mass, "scenario": scenario,
                           "corrupt": bool(corrupt)}
    return info


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--logs", type=int, default=200, help="number of logs (default 200)")
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 2, help="workers for the N run")
    p.add_argument("--duration", type=float, default=60.0, help="flight length [s]")
    p.add_argument("--no-dask", action="store_true", help="skip the Dask LocalCluster run")
    p.add_argument("--dir", help="keep the fleet here (default: a temporary directory)")
    p.add_argument("--same-sysid", action="store_true",
                   help="every vehicle is sysid 1 in one folder (told apart by board uid only)")


def run(args: argparse.Namespace) -> int:
    plan = FleetPlan(n_logs=args.logs, duration=args.duration, same_sysid=args.same_sysid)
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(args.dir or tmp)
        t0 = time.perf_counter()
        info = make_fleet(root / "logs", plan)
        t_sim = time.perf_counter() - t0
        paths = discover([str(root / "logs")])
        times, outs = {}, {}
        for label, jobs in (("local, 1 worker", 1), (f"local, {args.jobs} workers", args.jobs)):
            out = root / f"out-{jobs}.jsonl"
            t0 = time.perf_counter()
            run_batch(paths, str(out), jobs=jobs)
            times[label] = time.perf_counter() - t0
            outs[label] = out.read_bytes()
        if not args.no_dask:
            from dask.distributed import LocalCluster

            with LocalCluster(n_workers=args.jobs, threads_per_worker=1, processes=True,
                              dashboard_address=None, host="127.0.0.1") as cluster:
                out = root / "out-dask.jsonl"
                t0 = time.perf_counter()
                run_batch(paths, str(out), scheduler=cluster.scheduler_address)
                times[f"dask LocalCluster, {args.jobs} workers"] = time.perf_counter() - t0
                outs[f"dask LocalCluster, {args.jobs} workers"] = out.read_bytes()
        rep = build(load_rows(str(root / "out-1.jsonl")))
    ref = outs["local, 1 worker"]
    t = Table(title=f"mavid batch over {len(paths)} logs ({plan.duration:g} s flights; "
                    f"simulated in {t_sim:.1f} s)")
    for c in ("run", "wall [s]", "logs/s", "x 1-worker time", "output identical"):
        t.add_column(c)
    base = times["local, 1 worker"]
    for label, w in times.items():
        t.add_row(label, f"{w:.1f}", f"{len(paths) / w:.2f}", f"{w / base:.2f}",
                  "yes" if outs[label] == ref else "NO")
    console().print(t)
    flagged = sorted({s.vehicle for s in rep.outliers()})
    damaged = sum(v["corrupt"] for v in info.values())
    console().print(f"{rep.n_errors} logs failed (damaged on purpose: {damaged}); "
                    f"outlier vehicles: {', '.join(flagged) or 'none'} "
                    "(heavier payload: "
                    + ", ".join(f"uid {board_uid(h):016x}" for h in plan.heavy) + ")")
    return 0
