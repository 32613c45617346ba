"""`mavid analyze LOG`: identify every channel of a flight log that has stick excitation.

Prints a table (channel, T, zeta, k, delay, fit, 95 % intervals, samples, segments, warnings);
channels that cannot be identified get a "not identifiable: ..." reason instead of numbers.
`--json` prints one JSON object instead; `--plot` writes a PNG, `--html` a self-contained report.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from mavid.channels import CHANNELS, RATE_CHANNELS, TEXT_CHANNEL

HELP = "identify T, zeta, k and delay of every excited channel in a flight log"
LARGE_LOG_BYTES = 50_000_000  # a progress bar is shown on a terminal for larger logs


def _size(path: str) -> int:
    try:
        return Path(path).stat().st_size
    except OSError:
        return 0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("log", help="flight log: .tlog, DataFlash .bin/.px4log, .ulg or a "
                                    "three-column t y u text trial (format read from content)")
    parser.add_argument("--channel", nargs="+", metavar="NAME",
                        choices=(*CHANNELS, *RATE_CHANNELS, TEXT_CHANNEL),
                        help=f"channels to analyse (default all): {', '.join(CHANNELS)}")
    parser.add_argument("--t0", type=float, help="analyse from this time [s since log start]")
    parser.add_argument("--t1", type=float, help="analyse up to this time [s since log start]")
    parser.add_argument("--sysid", type=int, help="vehicle MAVLink system id (tlog with "
                                                  "several systems)")
    parser.add_argument("--method", default="default", choices=("default", "paper", "oe"),
                        help="estimator (default: robust SRIVC)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--plot", metavar="FILE.png", help="write u, y and model y per channel")
    parser.add_argument("--html", metavar="FILE.html", help="write a self-contained HTML report")
    parser.add_argument("--progress", action="store_true",
                        help="show a progress bar while parsing (automatic on a terminal for "
                             "logs over 50 MB)")


def run(args: argparse.Namespace) -> int:
    from mavid.analysis import analyze_log
    from mavid.cli_checks import output_file, write_file
    from mavid.errors import DataError

    if args.t0 is not None and args.t1 is not None and args.t1 <= args.t0:
        raise DataError(f"--t1 {args.t1:g} must be later than --t0 {args.t0:g}")
    for flag in ("--plot", "--html"):  # before the work, not after it
        if getattr(args, flag[2:]):
            output_file(getattr(args, flag[2:]), flag)
    progress = args.progress or (sys.stderr.isatty() and _size(args.log) > LARGE_LOG_BYTES)
    report = analyze_log(args.log, channels=args.channel, t0=args.t0, t1=args.t1,
                         sysid=args.sysid, method=args.method, progress=progress)
    drop_plot = None
    if args.plot:
        from mavid.plots import analysis_png

        write_file(args.plot, analysis_png(report), "--plot")
        if report.drop_analysis is not None:
            from mavid.drop_plots import drop_png

            p = Path(args.plot)
            drop_plot = str(p.with_name(p.stem + "-drop" + p.suffix))
            write_file(drop_plot, drop_png(report.drop_analysis, report.channel_data),
                       "--plot")
    if args.html:
        from mavid.html_report import analysis_html

        write_file(args.html, analysis_html(report), "--html")
    if args.json:
        print(json.dumps(report.to_dict(), indent=2, allow_nan=False))
    else:
        from mavid.console import console
        from mavid.drop_render import drop_table, readings

        print_table(report)
        d = report.sections.get("drop")
        con = console()
        if d is not None:
            con.print(drop_table(d))
            for line in readings(d):
                con.print("  " + line)
        else:
            con.print("payload drop: none in the log, none detected")
        for what, path in (("plot", args.plot), ("drop plot", drop_plot),
                           ("HTML report", args.html)):
            if path:
                con.print(f"{what} written to {path}")
    return 0


# -- text table -------------------------------------------------------------------------------
def flight_lines(d: dict) -> list[str]:
    """The mode timeline and the airborne time of a report dictionary, one line each."""
    f = d.get("flight")
    if not f:
        return []
    m, ph = f["modes"], f["phases"]
    spans = ", ".join(f"{s['mode']} {s['t_start']:.1f}-{s['t_end']:.1f} s" for s in m["spans"])
    out = [f"modes: {spans or 'unknown'} ({m['source']})"]
    if ph["known"]:
        air = ", ".join(f"{a:.1f}-{b:.1f} s" for a, b in ph["airborne"]) or "none"
        out.append(f"airborne, armed: {air} ({ph['source']})")
    else:
        out.append(f"airborne: unknown, all time used ({ph['source']})")
    return out


def print_table(report) -> None:
    """Terminal table (folds to the terminal's width); reasons and warnings listed under it."""
    from rich.markup import escape

    from mavid.analysis_table import fit_table, notes
    from mavid.console import console

    con = console()
    d = report.to_dict()
    con.print(f"[bold]{escape(d['file'])}[/bold]  format {d['format']}, {d['duration']:.1f} s"
              + (f", vehicle system {d['sysid']}" if d.get("sysid") is not None else "")
              + f"; parsed {escape(d['parse'])}")
    for w in d["warnings"] + d["parse_notes"]:
        con.print(f"  note: {escape(w)}")
    for line in flight_lines(d):
        con.print(f"  {escape(line)}")
    con.print(fit_table(d))
    for line in notes(d):
        con.print("  " + line)
