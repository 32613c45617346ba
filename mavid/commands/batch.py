"""`mavid batch PATH…`: analyze many logs in parallel (process pool or Dask) into one table."""

from __future__ import annotations

import argparse
import os
import sys

from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

from mavid.batch import discover, run_batch
from mavid.errors import MavidError

HELP = "analyze many logs (files, directories, globs) into CSV/JSON-lines rows"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("paths", nargs="+", metavar="PATH", help="log files, directories or globs")
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1,
                   help="local worker processes (default: all cores)")
    p.add_argument("--scheduler", metavar="tcp://HOST:8786",
                   help="run on a Dask distributed cluster instead (pip install 'mavid[dask]')")
    p.add_argument("--out", default="mavid-batch.jsonl",
                   help="output: FILE.jsonl (+ FILE.csv beside it) or FILE.parquet")
    p.add_argument("--resume", action="store_true",
                   help="skip logs already in the output (matched by sha256)")
    p.add_argument("--vehicle-by", choices=("uid", "sysid", "folder"), default="uid",
                   help="tell vehicles apart by the board's unique id (default; else the "
                        "sysid, else the folder), by MAVLink sysid, or by the log's folder")


def run(args: argparse.Namespace) -> int:
    if args.jobs < 1:
        raise MavidError("--jobs must be >= 1")
    paths = discover(args.paths)
    if not paths:
        raise MavidError("no log files found")
    n_err = 0
    with Progress(TextColumn("batch"), BarColumn(), MofNCompleteColumn(),
                  TextColumn("{task.fields[rate]} logs/s"), TimeRemainingColumn(),
                  transient=True, console=None) as prog:
        task = prog.add_task("batch", total=len(paths), rate="-")

        def tick(rows: list[dict]) -> None:
            nonlocal n_err
            n_err += any(r.get("error") and not r.get("channel") for r in rows)
            prog.advance(task)
            t = prog.tasks[0]
            if t.elapsed:
                prog.update(task, rate=f"{t.completed / t.elapsed:.2f}")

        rows = run_batch(paths, args.out, jobs=args.jobs, scheduler=args.scheduler,
                         resume=args.resume, on_result=tick, vehicle_by=args.vehicle_by)
    files = len({r["file"] for r in rows})
    print(f"{files} logs, {len(rows)} rows, {n_err} failed this run -> {args.out}",
          file=sys.stderr)
    return 0
