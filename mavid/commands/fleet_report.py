"""`mavid fleet-report OUT`: distributions and outlier vehicles from `mavid batch` output."""

from __future__ import annotations

import argparse
import json
import math
import sys

from rich.table import Table

from mavid.console import console
from mavid.fleet import build, html, load_rows, plot

HELP = "summarise a batch output: per-airframe T/zeta/k spread, outlier vehicles, trends"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("out", metavar="OUT", help="the .jsonl written by mavid batch")
    p.add_argument("--html", metavar="FILE", help="write an HTML report with plots")
    p.add_argument("--plot", metavar="FILE.png", help="write the strip plots as PNG")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.add_argument("--vehicle-by", choices=("uid", "sysid", "folder"),
                   help="regroup vehicles by board unique id (else sysid, else folder), by "
                        "sysid or by folder (default: the batch's own `vehicle` column)")


def run(args: argparse.Namespace) -> int:
    rep = build(load_rows(args.out), vehicle_by=args.vehicle_by)
    if args.json:
        json.dump(rep.to_dict(), sys.stdout)
        print()
    else:
        t = Table(title=f"fleet: {rep.n_logs} logs, {rep.n_errors} failed")
        for c in ("vehicle", "airframe", "channel", "logs", "T [s]", "zeta", "k", "z(T)",
                  "z(zeta)", "outlier"):
            t.add_column(c)
        for s in rep.stats:
            z = [s.z.get(p, math.nan) for p in ("T", "zeta")]
            t.add_row(s.vehicle, s.airframe, s.channel, str(s.n_logs), f"{s.values['T']:.4g}",
                      f"{s.values['zeta']:.4g}", f"{s.values['k']:.4g}", f"{z[0]:.2f}",
                      f"{z[1]:.2f}", "[red]" + ", ".join(s.outlier) + "[/red]" if s.outlier
                      else "")
        console().print(t)
    if args.plot or args.html:
        png = plot(rep, args.plot)
        if args.html:
            with open(args.html, "w", encoding="utf-8") as fh:
                fh.write(html(rep, png))
    return 0
