"""Terminal rendering of a drop report (the dict of mavid.drop.drop_report), optionally beside a
ground truth {channel: {"before": {T, zeta, k}, "after": {...}}} (the SITL's truth file)."""

from __future__ import annotations

from rich.table import Table

SITL_NAMES = {"vx": "forward", "vy": "lateral"}  # mavid channel -> SITL truth channel


def _g(x: float | None, fmt: str = ".3g") -> str:
    return "-" if x is None else format(x, fmt)


def _ci(c: list | None, fmt: str = ".3g") -> str:
    """' ±h' with h the 95 % half-width (the intervals are symmetric)."""
    if not c or c[0] is None or c[1] is None:
        return ""
    return f" ±{format(0.5 * (c[1] - c[0]), fmt)}"


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:+.1f} %"


def _share(x: float | None) -> str:
    """The implied payload fraction 1 - J2/J1, sign kept: negative when T rose (the inertia
    grew, which a release cannot explain)."""
    return "-" if x is None else f"{100 * x:.1f} %"


def drop_table(report: dict, truth: dict | None = None) -> Table:
    """One row per channel: pre and post T, zeta (with CIs), shifts, significance, reading."""
    title = (f"{report.get('kind', 'payload drop')} at {report['t']:.2f} s "
             f"({report['source']}: {report['detail']})")
    if report.get("physics"):
        title += f"; {report['physics']}"
    tab = Table(title=title, title_justify="left")
    for col in ("channel", "T before [s]", "T after [s]", "ΔT", "ζ before", "ζ after", "Δζ",
                "Δk", "significant", "J2/J1", "payload"):
        tab.add_column(col)
    if truth is not None:
        tab.add_column("truth T, ζ before → after")
    tab.caption = ("± = 95 % half-width; significant: z-test on T or ζ, both fits trustworthy; "
                   "J2/J1 = (T2/T1)², payload = 1 - J2/J1")
    for c in report["channels"]:
        row = [c["name"]]
        if "error" in c:
            pre, post = c.get("pre", {}), c.get("post", {})
            row += [_g(pre.get("T")), _g(post.get("T")), "-", _g(pre.get("zeta"), ".3f"),
                    _g(post.get("zeta"), ".3f"), "-", "-", "no", c["error"][:60], ""]
        else:
            pre, post, sh, ph = c["pre"], c["post"], c["shift"], c["physical"]
            row += [_g(pre["T"]) + _ci(pre["T_ci"], ".2g"),
                    _g(post["T"]) + _ci(post["T_ci"], ".2g"),
                    _pct(sh["T"]), _g(pre["zeta"], ".3f") + _ci(pre["zeta_ci"], ".2g"),
                    _g(post["zeta"], ".3f") + _ci(post["zeta_ci"], ".2g"), _pct(sh["zeta"]),
                    _pct(sh["k"]), "yes" if c["significant"] else "no",
                    _g(ph["inertia_ratio"], ".3f"), _share(ph["payload_fraction"])]
        if truth is not None:
            tc = truth.get(SITL_NAMES.get(c["name"], c["name"]))
            row.append("-" if tc is None else
                       f"{tc['before']['T']:.3f}, {tc['before']['zeta']:.3f} → "
                       f"{tc['after']['T']:.3f}, {tc['after']['zeta']:.3f}")
        tab.add_row(*row)
    return tab


def readings(report: dict) -> list[str]:
    """The physical reading of each channel with a significant shift, one line each."""
    return [f"{c['name']}: {c['physical']['reading']}" for c in report["channels"]
            if "error" not in c and c.get("significant")]
