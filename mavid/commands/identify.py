"""`mavid identify FILE…`: identify T, zeta, k, delay from the paper's text trials."""

from __future__ import annotations

import argparse
import json
import math
import sys

from rich.table import Table

from mavid.console import console as make_console
from mavid.errors import MavidError
from mavid.identify import INPUT_HOLDS, METHODS, Identification, identify
from mavid.trials import read_trial

HELP = "identify a second-order model from three-column text trials (time, y, u)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("files", nargs="+", metavar="FILE", help="trial files (time, y, u columns)")
    p.add_argument("--method", choices=METHODS, default="default",
                   help="default (robust SRIVC), paper (the paper's method), oe (output error)")
    p.add_argument("--t0", type=float, help="start of the analysis interval [s]")
    p.add_argument("--t1", type=float, help="end of the analysis interval [s]")
    p.add_argument("--delay", type=float, help="fix the delay [s] instead of estimating it")
    p.add_argument("--max-delay", type=float, help="delay search limit [s]")
    p.add_argument("--input-hold", choices=INPUT_HOLDS, default="zoh",
                   help="zoh: the logged stick is what the plant saw until the next sample "
                        "(default); foh: the log samples a stick that moves smoothly in between")
    p.add_argument("--window", type=int, default=5,
                   help="paper method: moving-average length in samples (default 5)")
    p.add_argument("--json", action="store_true",
                   help="one JSON object per file per line on stdout")


def _fmt_ci(ci: tuple[float, float]) -> str:
    if not all(math.isfinite(c) for c in ci):
        return "-"
    return f"[{ci[0]:.4g}, {ci[1]:.4g}]"


def record(path: str, res: Identification) -> dict:
    d = {"file": path}
    d.update(res.to_dict())
    return d


def run(args: argparse.Namespace) -> int:
    console = make_console()
    failures = 0
    table = None if args.json else _table()
    for path in args.files:
        try:
            tr = read_trial(path)
            res = identify(tr.t, tr.u, tr.y, method=args.method, t0=args.t0, t1=args.t1,
                           delay=args.delay, max_delay=args.max_delay, window=args.window,
                           name=path, input_hold=args.input_hold)
        except MavidError as exc:
            failures += 1
            msg = str(exc)
            if args.json:
                print(json.dumps({"file": path, "error": msg}), flush=True)
            else:
                table.add_row(path, "", "", "", "", "", "", "", f"[red]error: {msg}[/red]")
            continue
        if args.json:
            print(json.dumps(record(path, res)), flush=True)
        else:
            table.add_row(path, f"{res.T:.5g}", f"{res.zeta:.5g}", f"{res.k:.5g}",
                          f"{res.delay:.4g}", f"{res.fit_percent:.2f}",
                          f"T {_fmt_ci(res.T_ci)}\nzeta {_fmt_ci(res.zeta_ci)}",
                          str(res.n_samples), "\n".join(res.warnings) or "ok")
    if table is not None:
        console.print(table)
    if failures:
        print(f"{failures} of {len(args.files)} file(s) failed", file=sys.stderr)
    return 1 if failures else 0


def _table() -> Table:
    t = Table(title="mavid identify")
    for c in ("file", "T [s]", "zeta", "k", "delay [s]", "fit %", "95 % CI", "samples",
              "warnings"):
        t.add_column(c)
    return t
