"""`mavid batch PATH…`: analyze many logs in parallel (process pool or Dask) into one table."""

from __future__ import annotations

import argparse
import os
import re
import sys
from pathlib import Path

from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

from mavid.batch import Output, discover, run_batch
from mavid.cli_checks import output_file
from mavid.errors import MavidError

HELP = "analyze many logs (files, directories, globs) into CSV/JSON-lines rows"
OUT_SUFFIXES = (".jsonl", ".parquet")
# what dask.distributed.Client accepts as an address: [proto://]host:port
SCHEDULER = re.compile(r"^((tcp|tls|ucx|ws|wss)://)?(\[[0-9a-fA-F:]+\]|[\w.-]+):\d{1,5}$")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("paths", nargs="+", metavar="PATH", help="log files, directories or globs")
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1,
                   help="local worker processes (default: all cores)")
    p.add_argument("--scheduler", metavar="tcp://HOST:8786",
                   help="run on a Dask distributed cluster instead (pip install 'mavid[dask]')")
    p.add_argument("--out", default="mavid-batch.jsonl",
                   help="output: FILE.jsonl (+ FILE.csv beside it) or FILE.parquet (+ FILE.jsonl "
                        "and FILE.csv beside it)")
    p.add_argument("--resume", action="store_true",
                   help="skip logs already in the output (matched by sha256)")
    p.add_argument("--force", action="store_true", help="overwrite an existing output")
    p.add_argument("--vehicle-by", choices=("uid", "sysid", "folder"), default="uid",
                   help="tell vehicles apart by the board's unique id (default; else the "
                        "sysid, else the folder), by MAVLink sysid, or by the log's folder")


def check_output(args: argparse.Namespace) -> list[Path]:
    """The files `--out` will write; one-line errors for a wrong suffix, a missing directory
    or output that exists already (without --resume or --force)."""
    out = Path(args.out)
    if out.suffix.lower() not in OUT_SUFFIXES:
        raise MavidError(f"--out {args.out}: write FILE.jsonl (+ FILE.csv beside it) or "
                         f"FILE.parquet, not {out.suffix or 'a name without a suffix'}")
    output_file(out, "--out")
    o = Output(str(out))
    files = [o.jsonl, o.csv] + ([o.parquet] if o.parquet is not None else [])
    exist = [str(f) for f in files if f.exists()]
    if exist and not (args.resume or args.force):
        beside = [f for f in exist if f != str(out)]
        raise MavidError(f"--out {args.out}: {', '.join(exist)} already exist"
                         + ("s" if len(exist) == 1 else "")
                         + (" (written beside it)" if beside else "")
                         + "; --resume continues it, --force overwrites, or choose another --out")
    return files


def check_scheduler(address: str) -> None:
    if not SCHEDULER.match(address):
        raise MavidError(f"--scheduler {address}: expected a Dask scheduler address "
                         "tcp://HOST:PORT (e.g. tcp://127.0.0.1:8786)")


def run(args: argparse.Namespace) -> int:
    if args.jobs < 1:
        raise MavidError(f"--jobs {args.jobs}: must be >= 1")
    if args.scheduler:
        check_scheduler(args.scheduler)
    outputs = {os.path.realpath(f) for f in check_output(args)}
    paths = [p for p in discover(args.paths) if os.path.realpath(p) not in outputs]
    if not paths:
        raise MavidError(f"no log files found in {' '.join(args.paths)}")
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
    o = Output(args.out)
    written = ", ".join(str(f) for f in (o.parquet, o.jsonl, o.csv) if f is not None)
    print(f"{files} logs, {len(rows)} rows, {n_err} failed this run -> {written}",
          file=sys.stderr)
    return 0
