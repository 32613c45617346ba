"""`mavid analyze LOG`: identify every channel of a flight log that has stick excitation.

Prints a table (channel, T, zeta, k, delay, fit, 95 % intervals, samples, segments, warnings);
channels that cannot be identified get a "not identifiable: ..." reason instead of numbers.
`--json` prints one JSON object instead; `--plot` writes a PNG, `--html` a self-contained report.
"""

from __future__ import annotations

import argparse
import base64
import html
import json
import sys
from pathlib import Path

from mavid.channels import CHANNELS, TEXT_CHANNEL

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
                        choices=(*CHANNELS, TEXT_CHANNEL),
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
    from mavid.errors import DataError

    if args.t0 is not None and args.t1 is not None and args.t1 <= args.t0:
        raise DataError(f"--t1 {args.t1:g} must be later than --t0 {args.t0:g}")
    progress = args.progress or (sys.stderr.isatty() and _size(args.log) > LARGE_LOG_BYTES)
    report = analyze_log(args.log, channels=args.channel, t0=args.t0, t1=args.t1,
                         sysid=args.sysid, method=args.method, progress=progress)
    drop_plot = None
    if args.plot:
        from mavid.plots import save_analysis_plot

        save_analysis_plot(report, args.plot)
        if report.drop_analysis is not None:
            from mavid.drop_plots import save_drop_plot

            p = Path(args.plot)
            drop_plot = str(p.with_name(p.stem + "-drop" + p.suffix))
            save_drop_plot(report.drop_analysis, report.channel_data, drop_plot)
    if args.html:
        Path(args.html).write_text(render_html(report), encoding="utf-8")
    if args.json:
        print(json.dumps(report.to_dict(), indent=2, allow_nan=False))
    else:
        print_table(report)
        d = report.sections.get("drop")
        if d is not None:
            from mavid.console import console
            from mavid.drop_render import drop_table, readings

            console().print(drop_table(d))
            for line in readings(d):
                console().print("  " + line)
        else:
            print("payload drop: none in the log, none detected")
        for what, path in (("plot", args.plot), ("drop plot", drop_plot),
                           ("HTML report", args.html)):
            if path:
                print(f"{what} written to {path}")
    return 0


# -- text table -------------------------------------------------------------------------------
def _g(x: float | None, fmt: str) -> str:
    return "-" if x is None else format(x, fmt)


def _ci(c: list | None, fmt: str) -> str:
    if not c or c[0] is None or c[1] is None:
        return "-"
    return f"[{format(c[0], fmt)}, {format(c[1], fmt)}]"


def _fit(x: float | None) -> str:
    from mavid.numfmt import fit_text

    return "-" if x is None else fit_text(x)


def rows(report) -> list[dict]:
    """Table rows as strings (shared by the terminal table and the HTML report)."""
    out = []
    for c in report.to_dict()["channels"]:
        if "error" in c:
            out.append({"channel": c["name"], "error": c["error"],
                        "warnings": c.get("warnings", [])})
            continue
        seg = c.get("segments", {})
        unit = c.get("units", {}).get("y", "")
        out.append({
            "channel": c["name"],
            "T [s]": _g(c["T"], ".3g"),
            "ζ": _g(c["zeta"], ".2f"),
            "k": _g(c["k"], ".3g") + (f" {unit}" if unit else ""),
            "delay [s]": _g(c["delay"], ".3f"),
            "fit %": _fit(c["fit_percent"]),
            "T CI": _ci(c["T_ci"], ".3g"),
            "ζ CI": _ci(c["zeta_ci"], ".2f"),
            "k CI": _ci(c["k_ci"], ".3g"),
            "95 % CI T; ζ": f"{_ci(c['T_ci'], '.3g')}; {_ci(c['zeta_ci'], '.2f')}",
            "samples": str(c["n_samples"]),
            "window [s]": f"{_g(c['t_start'], '.1f')}-{_g(c['t_end'], '.1f')}",
            "segments": f"{seg.get('agree', 0)}/{seg.get('identified', 0)}/{seg.get('found', 0)}",
            "status": "ok" if c["trustworthy"] else "untrustworthy",
            "warnings": list(c["warnings"]),
        })
    return out


COLUMNS = ("channel", "T [s]", "ζ", "k", "delay [s]", "fit %", "T CI", "ζ CI", "k CI",
           "samples", "window [s]", "segments", "status")
TERMINAL_COLUMNS = ("channel", "T [s]", "ζ", "k", "delay [s]", "fit %", "95 % CI T; ζ",
                    "samples", "window [s]", "segments", "status")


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
    """Terminal table; reasons and warnings are listed under it, keyed by channel."""
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    con = Console(file=sys.stdout, highlight=False,
                  width=None if sys.stdout.isatty() else 180)
    d = report.to_dict()
    con.print(f"[bold]{escape(d['file'])}[/bold]  format {d['format']}, {d['duration']:.1f} s"
              + (f", vehicle system {d['sysid']}" if d.get("sysid") is not None else "")
              + f"; parsed {escape(d['parse'])}")
    for w in d["warnings"] + d["parse_notes"]:
        con.print(f"  note: {escape(w)}")
    for line in flight_lines(d):
        con.print(f"  {escape(line)}")
    table = Table(title=f"{d['method']} estimator; segments = agreeing/identified/found; "
                        "k in response units per unit stick")
    for col in TERMINAL_COLUMNS:
        table.add_column(col, no_wrap=col != "channel")
    tail = []
    for r in rows(report):
        if "error" in r:
            table.add_row(r["channel"], "[yellow]not identifiable[/yellow]",
                          *[""] * (len(TERMINAL_COLUMNS) - 2))
            tail.append(f"[yellow]{r['channel']}[/yellow]: {escape(r['error'])}")
        else:
            status = r["status"] + (f" ({len(r['warnings'])} warnings)" if r["warnings"] else "")
            table.add_row(*[r[c] for c in TERMINAL_COLUMNS[:-1]], status)
        tail.extend(f"{r['channel']}: warning: {escape(w)}" for w in r["warnings"])
    con.print(table)
    for line in tail:
        con.print("  " + line)


# -- HTML report ------------------------------------------------------------------------------
def render_html(report) -> str:
    """Self-contained HTML: the table and the analysis figure embedded as a base64 PNG."""
    from mavid.plots import analysis_png

    d = report.to_dict()
    png = base64.b64encode(analysis_png(report)).decode("ascii")
    cols = (*COLUMNS, "warnings")
    head = "".join(f"<th>{html.escape(c)}</th>" for c in cols)
    body = []
    for r in rows(report):
        if "error" in r:
            body.append(f"<tr><td>{html.escape(r['channel'])}</td>"
                        f"<td colspan='{len(cols) - 1}' class='err'>"
                        f"{html.escape(r['error'])}</td></tr>")
        else:
            cells = [html.escape(r[c]) for c in COLUMNS]
            cells.append("<br>".join(html.escape(w) for w in r["warnings"]))
            body.append("<tr>" + "".join(f"<td>{c}</td>" for c in cells) + "</tr>")
    notes = "".join(f"<li>{html.escape(w)}</li>" for w in d["warnings"] + d["parse_notes"])
    title = html.escape(Path(d["file"]).name)
    from mavid.frequency.html import sections_html  # frequency response, before/after, retune

    extra = sections_html(report)
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>mavid analyze: {title}</title>
<style>
body {{ font-family: sans-serif; margin: 1.5em; }}
table {{ border-collapse: collapse; font-size: 0.85em; }}
th, td {{ border: 1px solid #bbb; padding: 0.25em 0.5em; text-align: left; }}
th {{ background: #eee; }} td.err {{ color: #a60; }}
img {{ max-width: 100%; margin-top: 1em; }}
</style></head><body>
<h1>mavid analyze: {title}</h1>
<p>format {html.escape(d['format'])}, {d['duration']:.1f} s; parsed {html.escape(d['parse'])};
estimator {html.escape(d['method'])}; segments = agreeing/identified/found.</p>
<ul>{notes}</ul>
<table><thead><tr>{head}</tr></thead><tbody>
{''.join(body)}
</tbody></table>
<img alt="stick, measured and model response per channel" src="data:image/png;base64,{png}">
{extra}
</body></html>
"""
