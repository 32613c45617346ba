"""Terminal rendering of a drop report (the dict of mavid.drop.drop_report), optionally beside a
ground truth {channel: {"before": {T, zeta, k}, "after": {...}}} (the SITL's truth file)."""

from __future__ import annotations

from rich.console import Group
from rich.markup import escape

from mavid.console import Col, FitTable, num

SITL_NAMES = {"vx": "forward", "vy": "lateral"}  # mavid channel -> SITL truth channel


def _g(x: float | None, fmt: str = ".3g") -> str:
    if x is None:
        return "-"
    return num(x) if fmt == ".3g" else format(x, fmt)


def _ci(c: list | None, fmt: str = ".3g") -> str:
    """The 95 % half-width as '±h' on a line of its own (the intervals are symmetric)."""
    if not c or c[0] is None or c[1] is None:
        return ""
    return f"\n±{format(0.5 * (c[1] - c[0]), fmt)}"


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:+.1f}%"


def _share(x: float | None) -> str:
    """The implied payload fraction 1 - J2/J1, sign kept: negative when T rose (the inertia
    grew, which a release cannot explain)."""
    return "-" if x is None else f"{100 * x:.1f}%"


# (header, drop priority: 0 = always shown, higher = left out first on a narrow terminal)
COLUMNS = (("channel", 0), ("T before [s]", 0), ("T after [s]", 0), ("ΔT", 1),
           ("ζ before", 0), ("ζ after", 0), ("Δζ", 1), ("Δk", 4), ("signif.", 0),
           ("J2/J1", 3), ("payload", 2))


CAPTION = ("± = 95 % half-width; signif.: z-test on T or ζ, both fits trustworthy; "
           "J2/J1 = (T2/T1)², payload = 1 - J2/J1")


def row(c: dict) -> list[str]:
    """The cells of one channel (plain text; an interval on a second line)."""
    if "error" in c:
        pre, post = c.get("pre", {}), c.get("post", {})
        return [c["name"], _g(pre.get("T")), _g(post.get("T")), "-",
                _g(pre.get("zeta"), ".3f"), _g(post.get("zeta"), ".3f"), "-", "-",
                "n/a", "-", "-"]
    pre, post, sh, ph = c["pre"], c["post"], c["shift"], c["physical"]
    return [c["name"], _g(pre["T"]) + _ci(pre["T_ci"], ".2g"),
            _g(post["T"]) + _ci(post["T_ci"], ".2g"), _pct(sh["T"]),
            _g(pre["zeta"], ".3f") + _ci(pre["zeta_ci"], ".2g"),
            _g(post["zeta"], ".3f") + _ci(post["zeta_ci"], ".2g"), _pct(sh["zeta"]),
            _pct(sh["k"]), "yes" if c["significant"] else "no",
            _g(ph["inertia_ratio"], ".3f"), _share(ph["payload_fraction"])]


def truth_row(name: str, truth: dict) -> list[str]:
    """The SITL's true values of one channel in the columns of `row` (plain text)."""
    tc = truth.get(SITL_NAMES.get(name, name))
    if tc is None:
        return ["  truth"] + ["-"] * (len(COLUMNS) - 1)
    b, a = tc["before"], tc["after"]
    cells = ["  truth", num(b["T"]), num(a["T"]), _pct((a["T"] - b["T"]) / b["T"]),
             f"{b['zeta']:.3f}", f"{a['zeta']:.3f}",
             _pct((a["zeta"] - b["zeta"]) / b["zeta"]), _pct((a["k"] - b["k"]) / b["k"]), "",
             f"{(a['T'] / b['T']) ** 2:.3f}", f"{100 * (1 - (a['T'] / b['T']) ** 2):.1f}%"]
    return cells


def drop_table(report: dict, truth: dict | None = None) -> Group:
    """One row per channel: pre and post T, zeta (with CIs), shifts, significance, reading;
    with `truth` a dim 'truth' row under each channel; channels that could not be compared
    are listed under the table with the reason."""
    title = (f"{report.get('kind', 'payload drop')} at {report['t']:.2f} s "
             f"({report['source']}: {report['detail']})")
    if report.get("physics"):
        title += f"; {report['physics']}"
    body = []
    errors = []
    for c in report["channels"]:
        body.append(row(c))
        if truth is not None:
            body.append([f"[dim]{x}[/dim]" if x else "" for x in truth_row(c["name"], truth)])
        if "error" in c:
            errors.append(f"  [yellow]{escape(c['name'])}[/yellow]: not compared: "
                          f"{escape(c['error'])}")
    caption = CAPTION
    spec = [Col(h, drop=p, wrap=h not in ("channel", "signif."), justify="left")
            for h, p in COLUMNS]
    return Group(FitTable(spec, body, title=title, caption=caption), *errors)


def readings(report: dict) -> list[str]:
    """The physical reading of each channel with a significant shift, one line each."""
    return [f"{c['name']}: {c['physical']['reading']}" for c in report["channels"]
            if "error" not in c and c.get("significant")]
