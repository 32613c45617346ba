"""Self-contained HTML reports: one file, figures embedded as data: URIs, no scripts.

A report is a list of sections; each section function takes the report object and returns a
`Section` (or None to leave itself out). `mavid analyze --html` renders ANALYSIS_SECTIONS
(the channel table and figure, the payload-drop table and figure); a later section (e.g. a
frequency response) is one more function appended to that list. `mavid fleet-report --html`
renders FLEET_SECTIONS the same way.
"""

from __future__ import annotations

import base64
import html
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

STYLE = """
body { font-family: sans-serif; margin: 1.5em; max-width: 1400px; color: #222; }
table { border-collapse: collapse; font-size: 0.85em; margin: 0.5em 0; }
th, td { border: 1px solid #bbb; padding: 0.25em 0.5em; text-align: left; vertical-align: top; }
td { white-space: nowrap; } td:last-child { white-space: normal; }
th { background: #eee; } td.num { text-align: right; }
tr.warn td { background: #fff6e0; } tr.bad td { background: #fdd; } tr.truth td { color: #777; }
p.caption { font-size: 0.85em; color: #555; }
img { max-width: 100%; margin-top: 1em; border: 1px solid #ddd; }
nav a { margin-right: 1em; }
"""


@dataclass
class Section:
    """One part of a report: `id` for the anchor, a heading and its HTML body."""

    id: str
    title: str
    body: str


SectionFn = Callable[[object], Section | None]


def esc(x: object) -> str:
    """Escaped text with new lines as <br>."""
    return html.escape(str(x)).replace("\n", "<br>")


def table(headers: Sequence[str], rows: Sequence[Sequence[str]], classes: Sequence[str] = (),
          table_id: str = "") -> str:
    """An HTML table of plain-text cells; classes[i] is row i's CSS class."""
    head = "".join(f"<th>{esc(h)}</th>" for h in headers)
    body = []
    for i, r in enumerate(rows):
        cls = classes[i] if i < len(classes) and classes[i] else ""
        attr = f" class='{cls}'" if cls else ""
        body.append(f"<tr{attr}>" + "".join(f"<td>{esc(c)}</td>" for c in r) + "</tr>")
    ident = f" id='{table_id}'" if table_id else ""
    return (f"<table{ident}><thead><tr>{head}</tr></thead><tbody>{''.join(body)}"
            "</tbody></table>")


def figure(png: bytes, alt: str) -> str:
    """A PNG embedded as a data: URI."""
    data = base64.b64encode(png).decode("ascii")
    return f"<img alt='{html.escape(alt)}' src='data:image/png;base64,{data}'>"


def page(title: str, intro: str, sections: Sequence[Section]) -> str:
    """The whole document: title, a short introduction, a contents line and the sections."""
    nav = " ".join(f"<a href='#{s.id}'>{esc(s.title)}</a>" for s in sections)
    parts = "".join(f"<section id='{s.id}'><h2>{esc(s.title)}</h2>{s.body}</section>"
                    for s in sections)
    return (f"<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'>"
            f"<title>{esc(title)}</title><style>{STYLE}</style></head><body>"
            f"<h1>{esc(title)}</h1>{intro}<nav>{nav}</nav>{parts}</body></html>\n")


def render(obj: object, sections: Sequence[SectionFn], title: str, intro: str = "") -> str:
    """Run every section function on `obj` and assemble the page."""
    return page(title, intro, [s for fn in sections if (s := fn(obj)) is not None])


# -- mavid analyze ------------------------------------------------------------------------------
def analysis_section(report) -> Section:
    """The channel table (all columns, warnings beside each fit) and the u/y/model figure."""
    from mavid.analysis_table import columns, rows, status
    from mavid.plots import analysis_png

    d = report.to_dict()
    cols = columns(d)
    body, classes = [], []
    for r in rows(d):
        if "error" in r:
            body.append([r["channel"]] + [""] * (len(cols) - 2) + [status(r), r["error"]])
            classes.append("warn")
            continue
        body.append([r[c] if c != "status" else status(r) for c in cols]
                    + ["\n".join(r["warnings"])])
        classes.append("" if r["trustworthy"] else "warn")
    notes = "".join(f"<li>{esc(w)}</li>" for w in d["warnings"] + d["parse_notes"])
    html_ = (f"<p>{esc(d['method'])} estimator, best segment per channel; k in response "
             "units per unit stick; segments = agreeing/identified/found.</p>"
             + (f"<ul>{notes}</ul>" if notes else "")
             + table([*cols, "warnings / reason"], body, classes, "channels")
             + figure(analysis_png(report), "stick, measured and model response per channel"))
    return Section("channels", "Channel models", html_)


def drop_section(report) -> Section:
    """The payload-drop table (pre/post, shifts, the paper's reading) and its figure."""
    from mavid.drop_render import CAPTION, COLUMNS, readings, row, truth_row

    d = report.sections.get("drop")
    if d is None:
        return Section("drop", "Payload drop", "<p>No payload drop in the log, none "
                                               "detected.</p>")
    truth = report.sections.get("truth")
    body, classes = [], []
    for c in d["channels"]:
        body.append(row(c))
        classes.append("warn" if "error" in c else "")
        if truth:
            body.append(truth_row(c["name"], truth["channels"]))
            classes.append("truth")
    errs = "".join(f"<li>{esc(c['name'])}: not compared: {esc(c['error'])}</li>"
                   for c in d["channels"] if "error" in c)
    reads = "".join(f"<li>{esc(x)}</li>" for x in readings(d))
    html_ = (f"<p>{esc(d.get('kind', 'payload drop')).capitalize()} at {d['t']:.2f} s "
             f"({esc(d['source'])}: {esc(d['detail'])})"
             + (f"; {esc(d['physics'])}" if d.get("physics") else "") + ".</p>"
             + table([h for h, _ in COLUMNS], body, classes, "drop")
             + f"<p class='caption'>{esc(CAPTION)}"
             + ("; grey rows: the simulator's truth" if truth else "") + "</p>"
             + (f"<ul>{errs}</ul>" if errs else "") + (f"<ul>{reads}</ul>" if reads else ""))
    if report.drop_analysis is not None and report.channel_data is not None:
        from mavid.drop_plots import drop_png

        html_ += figure(drop_png(report.drop_analysis, report.channel_data),
                        "online T track and pre/post fits per channel")
    return Section("drop", "Payload drop", html_)


def _frequency_sections() -> list[SectionFn]:
    from mavid.frequency.html import frequency_section, retune_section

    return [frequency_section, retune_section]


ANALYSIS_SECTIONS: list[SectionFn] = [analysis_section, drop_section, *_frequency_sections()]


def analysis_html(report) -> str:
    """`mavid analyze --html`: every section of ANALYSIS_SECTIONS in one file."""
    d = report.to_dict()
    intro = (f"<p>{esc(d['file'])}: format {esc(d['format'])}, {d['duration']:.1f} s"
             + (f", vehicle system {d['sysid']}" if d.get("sysid") is not None else "")
             + f"; parsed {esc(d['parse'])}.</p>")
    return render(report, ANALYSIS_SECTIONS, f"mavid analyze: {Path(d['file']).name}", intro)


# -- mavid fleet-report -------------------------------------------------------------------------
def fleet_section(ctx) -> Section:
    """The per-vehicle table (outliers highlighted) and the strip plots."""
    from mavid.fleet import TABLE_COLUMNS, Z_NOTE, ordered, table_rows

    report, png = ctx
    classes = ["bad" if s.outlier else "" for s in ordered(report.stats)]
    body = (f"<p>{report.n_logs} logs, {report.n_errors} failed.</p>"
            + table(TABLE_COLUMNS, table_rows(report), classes, "fleet")
            + f"<p class='caption'>{esc(Z_NOTE)}</p>"
            + figure(png, "T and zeta per vehicle, grouped by airframe"))
    return Section("fleet", "Vehicles", body)


def fleet_errors_section(ctx) -> Section | None:
    report, _ = ctx
    if not report.errors:
        return None
    items = "".join(f"<li>{esc(f)}: {esc(e)}</li>" for f, e in report.errors)
    return Section("errors", "Failed logs", f"<ul>{items}</ul>")


FLEET_SECTIONS: list[SectionFn] = [fleet_section, fleet_errors_section]


def fleet_html(report, png: bytes) -> str:
    """`mavid fleet-report --html`: every section of FLEET_SECTIONS in one file."""
    return render((report, png), FLEET_SECTIONS, "mavid fleet report")
