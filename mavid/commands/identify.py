"""`mavid identify FILE…`: identify T, zeta, k, delay from the paper's text trials."""

from __future__ import annotations

import argparse
import json
import math
import sys

from rich.markup import escape

from mavid.console import Col, FitTable, num, plural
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
    if args.method == "paper" and (args.delay is not None or args.max_delay is not None):
        raise MavidError("--delay/--max-delay: the paper method has no delay (k = 1, no "
                         "delay, no bias); leave them out or use --method default")
    console = make_console()
    failures = 0
    rows: list[list[str]] = []
    errors: list[str] = []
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
                rows.append([path, "", "", "", "", "", "", "", "[red]error (below)[/red]"])
                errors.append(escape(msg if msg.startswith(path) else f"{path}: {msg}"))
            continue
        if args.json:
            print(json.dumps(record(path, res)), flush=True)
        else:
            fixed = " (fixed)"
            rows.append([path, num(res.T, 5), num(res.zeta, 5),
                         num(res.k, 5) + (fixed if "k" in res.fixed else ""),
                         f"{res.delay:.4f}" + (fixed if "delay" in res.fixed else ""),
                         f"{res.fit_percent:.2f}",
                         f"T {_fmt_ci(res.T_ci)}\nζ {_fmt_ci(res.zeta_ci)}",
                         str(res.n_samples), status(res)])
    if not args.json:
        console.print(_table(rows))
        for line in errors:
            console.print("  " + line)
    if failures:
        print(f"{failures} of {plural(len(args.files), 'file')} failed", file=sys.stderr)
    return 1 if failures else 0


def status(res: Identification) -> str:
    """'ok', or 'untrustworthy' / 'ok' followed by the warnings, one per line."""
    head = "ok" if res.trustworthy else "[yellow]untrustworthy[/yellow]"
    return "\n".join([head, *(escape(w) for w in res.warnings)])


COLUMNS = (("file", 0), ("T [s]", 0), ("ζ", 0), ("k", 0), ("delay [s]", 1), ("fit %", 1),
           ("95 % CI", 2), ("samples", 3), ("status", 0))


def _table(rows: list[list[str]]) -> FitTable:
    cols = [Col(h, drop=p, wrap=h in ("file", "status", "95 % CI"),
                justify="right" if h in ("fit %", "samples") else "left") for h, p in COLUMNS]
    return FitTable(cols, rows, title=f"mavid identify ({plural(len(rows), 'file')})")
