"""The `mavid analyze` result table as strings: one row per channel, shared by the terminal
(a FitTable that folds to 80 columns) and the HTML report."""

from __future__ import annotations

from rich.markup import escape

from mavid.console import Col, FitTable, num, plural
from mavid.numfmt import fit_text


def _ci(c: list | None, digits: int = 3) -> str:
    if not c or c[0] is None or c[1] is None:
        return "-"
    return f"[{num(c[0], digits)}, {num(c[1], digits)}]"


def _fit(x: float | None) -> str:
    return "-" if x is None else fit_text(x)


def _phase(c: dict, drop: dict | None) -> str:
    """Where the fitted window lies relative to the payload drop."""
    if not drop or c.get("t_start") is None:
        return "-"
    if c["t_end"] <= drop["t"]:
        return "before drop"
    if c["t_start"] >= drop["t"]:
        return "after drop"
    return "spans drop"


def status(r: dict) -> str:
    """'ok', 'ok, 1 warning', 'untrustworthy, 3 warnings', 'not identifiable'."""
    if "error" in r:
        return "not identifiable"
    s = ("ok" if r["trustworthy"] else f"{', '.join(r['trusted'])} trusted" if r.get("trusted")
         else "untrustworthy")
    return f"{s}, {plural(len(r['warnings']), 'warning')}" if r["warnings"] else s


def rows(d: dict) -> list[dict]:
    """Rows (all strings but `warnings`) from an analysis report's dictionary."""
    drop = d.get("drop")
    out = []
    for c in d["channels"]:
        if "error" in c:
            out.append({"channel": c["name"], "error": c["error"],
                        "warnings": c.get("warnings", [])})
            continue
        seg = c.get("segments", {})
        unit = c.get("units", {}).get("y", "")
        fixed = set(c.get("fixed", []))
        out.append({
            "channel": c["name"],
            # T below what the samples resolve: its bound, never a value (mavid.resolution)
            "T [s]": f"<{num(c['T_upper'])}" if c.get("T_upper") is not None else num(c["T"]),
            "ζ": num(c["zeta"]),
            "k": num(c["k"]) + (f" {unit}" if unit else "") + (" (fixed)" if "k" in fixed
                                                               else ""),
            "delay [s]": f"{c['delay']:.3f}" if c["delay"] is not None else "-",
            "fit %": _fit(c["fit_percent"]),
            "T 95 % CI": _ci(c["T_ci"]),
            "ζ 95 % CI": _ci(c["zeta_ci"]),
            "k 95 % CI": "fixed" if "k" in fixed else _ci(c["k_ci"]),
            "samples": str(c["n_samples"]),
            "window [s]": f"{c['t_start']:.1f}-{c['t_end']:.1f}"
            if c["t_start"] is not None else "-",
            "fitted": _phase(c, drop),
            "segments": f"{seg.get('agree', 0)}/{seg.get('identified', 0)}/{seg.get('found', 0)}",
            "status": "ok" if c["trustworthy"] else "untrustworthy",
            "trustworthy": c["trustworthy"],
            "trusted": [] if c["trustworthy"] else list(c.get("trusted_parameters") or []),
            "warnings": list(c["warnings"]),
        })
    return out


# (column, drop priority: 0 = always shown, higher = left out first on a narrow terminal)
COLUMNS: tuple[tuple[str, int], ...] = (
    ("channel", 0), ("T [s]", 0), ("ζ", 0), ("k", 0), ("delay [s]", 2), ("fit %", 1),
    ("T 95 % CI", 3), ("ζ 95 % CI", 3), ("k 95 % CI", 5), ("samples", 6), ("window [s]", 5),
    ("fitted", 1), ("segments", 4), ("status", 0))


def columns(d: dict) -> list[str]:
    """The columns that say something for this report (no 'fitted' without a drop)."""
    return [c for c, _ in COLUMNS if c != "fitted" or d.get("drop")]


def fit_table(d: dict) -> FitTable:
    """The terminal table of an analysis report's dictionary."""
    prio = dict(COLUMNS)
    cols = columns(d)
    body = []
    for r in rows(d):
        if "error" in r:
            cells = {"channel": f"[yellow]{escape(r['channel'])}[/yellow]",
                     "status": "[yellow]not identifiable[/yellow]"}
        else:
            cells = {c: escape(r[c]) for c in cols if c in r}
            st = status(r)
            cells["status"] = st if r["trustworthy"] else f"[yellow]{st}[/yellow]"
        body.append([cells.get(c, "") for c in cols])
    spec = [Col(c, drop=prio[c], wrap=c in ("status", "fitted"),
                justify="right" if c in ("fit %", "samples") else "left") for c in cols]
    caption = "k: response units per unit stick; segments: agreeing/identified/found"
    if d.get("drop"):
        caption += "; fitted: the fit's window relative to the payload drop"
    return FitTable(spec, body, title=f"{d['method']} estimator, best segment per channel",
                    caption=caption)


def notes(d: dict) -> list[str]:
    """Reasons and warnings keyed by channel, one line each (markup)."""
    out = []
    for r in rows(d):
        if "error" in r:
            out.append(f"[yellow]{escape(r['channel'])}[/yellow]: {escape(r['error'])}")
        out.extend(f"{escape(r['channel'])}: warning: {escape(w)}" for w in r["warnings"])
    return out
