"""`mavid fleet-report OUT`: distributions and outlier vehicles from `mavid batch` output."""

from __future__ import annotations

import argparse
import json
import sys

from mavid.cli_checks import output_file, write_file
from mavid.console import Col, FitTable, console
from mavid.fleet import TABLE_COLUMNS, Z_NOTE, build, html, load_rows, ordered, plot, table_rows

HELP = "summarise a batch output: per-airframe T/zeta/k spread, outlier vehicles, trends"
# drop priority of each column on a narrow terminal (0: always shown)
PRIORITY = {"vehicle": 0, "airframe": 1, "channel": 0, "logs": 3, "T [s]": 0, "zeta": 0,
            "k": 2, "z(T)": 1, "z(zeta)": 1, "z(k)": 4, "outlier in": 0}


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("out", metavar="OUT", help="the .jsonl written by mavid batch")
    p.add_argument("--html", metavar="FILE", help="write an HTML report with plots")
    p.add_argument("--plot", metavar="FILE.png", help="write the strip plots as PNG")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.add_argument("--vehicle-by", choices=("uid", "sysid", "folder"),
                   help="regroup vehicles by board unique id (else sysid, else folder), by "
                        "sysid or by folder (default: the batch's own `vehicle` column)")


def run(args: argparse.Namespace) -> int:
    for flag in ("--plot", "--html"):  # before the work, not after it
        if getattr(args, flag[2:]):
            output_file(getattr(args, flag[2:]), flag)
    rep = build(load_rows(args.out), vehicle_by=args.vehicle_by)
    if args.json:
        json.dump(rep.to_dict(), sys.stdout)
        print()
    else:
        bad = {i for i, s in enumerate(ordered(rep.stats)) if s.outlier}
        body = [[f"[red]{c}[/red]" if i in bad and c else c for c in r]
                for i, r in enumerate(table_rows(rep))]
        cols = [Col(c, drop=PRIORITY[c], wrap=c in ("airframe", "outlier in"),
                    justify="right" if c.startswith(("z(", "logs")) else "left")
                for c in TABLE_COLUMNS]
        console().print(FitTable(cols, body, title=f"fleet: {rep.n_logs} logs, "
                                                   f"{rep.n_errors} failed", caption=Z_NOTE))
    if args.plot or args.html:
        png = plot(rep, args.plot)
        if args.html:
            write_file(args.html, html(rep, png), "--html")
    return 0
