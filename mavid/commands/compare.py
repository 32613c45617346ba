"""`mavid compare A B`: two logs (e.g. before and after a payload change) side by side.

Per channel both logs identified: T, zeta, k and delay of A and B with 95 % intervals, the
shift and whether it is significant, the physical reading (inertia/mass ratio), both measured
frequency responses on one figure (--plot), and the retune advice for B's firmware in its own
parameter names (advice only: nothing is written to a vehicle).
"""

from __future__ import annotations

import argparse
import json
import textwrap
from pathlib import Path

HELP = "compare two logs: parameter shifts, both frequency responses, retune advice"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("a", metavar="A", help="first log (before)")
    parser.add_argument("b", metavar="B", help="second log (after)")
    parser.add_argument("--channel", action="append", metavar="NAME",
                        help="only these channels (repeatable)")
    parser.add_argument("--json", action="store_true", help="one JSON object on stdout")
    parser.add_argument("--plot", metavar="F.png", help="both frequency responses per channel")


def _ci(v, ci, fmt: str) -> str:
    if v is None:
        return "-"
    if not ci or None in ci:
        return format(v, fmt)
    return f"{v:{fmt}} [{ci[0]:{fmt}},{ci[1]:{fmt}}]"


def table_lines(pairs) -> list[str]:
    """80-column text: one block per channel."""
    out = []
    for p in pairs:
        s = p.shift
        a, b = s.get("pre", {}), s.get("post", {})
        d = s["delay"]
        sh = s.get("shift", {})
        sig = s.get("significant_params", {})
        out.append(f"{p.name}  (A -> B; * = significant at 95 %)")
        for key, fmt in (("T", ".3f"), ("zeta", ".3f"), ("k", ".3g")):
            pct = sh.get(key)
            pct_s = f"{100 * pct:+6.1f} %" if pct is not None else "     -"
            out.append(f"  {key:5s} {_ci(a.get(key), a.get(key + '_ci'), fmt):>26s} -> "
                       f"{_ci(b.get(key), b.get(key + '_ci'), fmt):>26s} {pct_s}"
                       f"{' *' if sig.get(key) else ''}")
        out.append(f"  delay {_ci(d['a'], d['a_ci'], '.3f'):>26s} -> "
                   f"{_ci(d['b'], d['b_ci'], '.3f'):>26s} {1000 * d['change']:+5.0f} ms"
                   f"{' *' if d['significant'] else ''}")
        phys = s.get("physical") or {}
        if not s.get("trustworthy", False):
            out.append("  (a fit on either side is not trustworthy: no claim from it)")
        elif not s.get("significant"):
            out.append("  no significant change of T or zeta")
        elif phys.get("reading"):
            out.extend(textwrap.wrap(phys["reading"], 78, initial_indent="  ",
                                     subsequent_indent="  "))
    return out


def run(args: argparse.Namespace) -> int:
    from mavid.analysis import analyze_log, json_safe
    from mavid.console import console
    from mavid.errors import DataError
    from mavid.frequency.beforeafter import columns, from_analyses, pairs_to_dict
    from mavid.retune import firmware_of, retune

    rep_a = analyze_log(args.a, channels=args.channel, drop=False)
    rep_b = analyze_log(args.b, channels=args.channel, drop=False)
    pairs, skipped = from_analyses(rep_a, rep_b, args.channel)
    fw = firmware_of(rep_b.log)
    advice = retune([p.shift for p in pairs], fw, rep_b.log.params)
    if args.plot:
        from mavid.frequency.plots import save_response_figure

        try:
            save_response_figure(columns(pairs, ("A", "B")), args.plot,
                                 f"A = {Path(args.a).name}   B = {Path(args.b).name}")
        except OSError as exc:
            raise DataError(f"cannot write --plot {args.plot}: {exc.strerror}") from None
    if args.json:
        doc = {"a": str(args.a), "b": str(args.b), "channels": pairs_to_dict(pairs),
               "skipped": skipped, "retune": advice.to_dict()}
        print(json.dumps(json_safe(doc), allow_nan=False))
        return 0
    con = console()
    con.print(f"A = {args.a}\nB = {args.b}")
    for line in table_lines(pairs):
        con.print(line, markup=False, highlight=False)
    for s in skipped:
        for line in textwrap.wrap(f"not compared: {s}", 78, subsequent_indent="  "):
            con.print(line, markup=False, highlight=False)
    con.print(f"retune advice ({fw}; advice only, nothing is written to the vehicle):")
    for line in advice.lines():
        con.print("  " + line, markup=False, highlight=False)
    for c in advice.caveats:
        for line in textwrap.wrap("caveat: " + c, 78, initial_indent="  ",
                                  subsequent_indent="    "):
            con.print(line, markup=False, highlight=False)
    if args.plot:
        con.print(f"written: {args.plot}")
    return 0
