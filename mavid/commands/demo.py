"""`mavid demo`: the whole story in one command.

Flies the bundled payload-drop scenario in the SITL (lockstep, no sockets), records the .tlog a
ground station would have, identifies every channel, reports the payload drop beside the SITL's
ground truth, and writes the plots, a JSON report and a self-contained HTML report (open
report.html in a browser) into --out (default ./mavid-demo/).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

HELP = "simulate the payload-drop flight, analyse it and compare with the simulator's truth"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="mavid-demo", metavar="DIR",
                        help="output directory (default ./mavid-demo/)")
    parser.add_argument("--scenario", default="payload-drop",
                        help="SITL scenario name or file (default payload-drop)")
    parser.add_argument("--seed", type=int, default=0, help="pilot/noise seed (default 0)")
    parser.add_argument("--silent", action="store_true",
                        help="no drop event in the log: the drop must be detected")
    parser.add_argument("--no-plots", action="store_true",
                        help="skip the PNG figures and the HTML report")


def run(args: argparse.Namespace) -> int:
    import sitl
    from mavid.analysis import add_section, analyze_log
    from mavid.cli_checks import seed
    from mavid.commands.analyze import print_table
    from mavid.console import console
    from mavid.drop_render import drop_table, readings
    from mavid.errors import DataError

    seed(args.seed)
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise DataError(f"cannot create --out directory {out}: {exc.strerror}") from None
    con = console()
    t_all = time.perf_counter()
    tlog = out / f"{Path(str(args.scenario)).stem}.tlog"
    kw = {"drop_event_in_log": False} if args.silent else {}
    t0 = time.perf_counter()
    truth = sitl.record(args.scenario, seed=args.seed, path=tlog, **kw)
    t_sim = time.perf_counter() - t0
    con.print(f"simulated {truth['duration']:.0f} s of flight ({truth['scenario']}, seed "
              f"{args.seed}) in {t_sim:.1f} s -> {tlog} (+ truth {sitl.truth_path(tlog).name})")
    report = analyze_log(tlog)
    chans = report.channel_data
    analysis = report.drop_analysis
    drop = report.sections["drop"]
    add_section(report, "truth", {"drop_time": truth["drop"]["time"],
                                  "channels": truth["channels"]})
    print_table(report)
    true_t = truth["drop"]["time"]
    if drop is None:
        con.print("no payload drop in the log and none detected"
                  + (f" (the SITL released it at {true_t:.2f} s)" if true_t is not None else
                     " (the SITL did not release one: correct)"))
    else:
        con.print(drop_table(drop, truth["channels"]))
        for line in readings(drop):
            con.print("  " + line)
        if true_t is not None:
            con.print(f"drop time: {drop['t']:.2f} s ({drop['source']}); SITL truth "
                      f"{true_t:.2f} s (error {drop['t'] - true_t:+.2f} s)")
    (out / "report.json").write_text(stable_json(report.to_dict()), encoding="utf-8")
    written = [out / "report.json"]
    from mavid.frequency.outputs import write_outputs  # responses, before/after, retune

    freq_lines, freq_files = write_outputs(report, out, plots=not args.no_plots)
    for line in freq_lines:
        con.print(line, markup=False, highlight=False)
    written.extend(freq_files)
    for f in freq_files:
        if Path(f).suffix == ".json":
            Path(f).write_text(stable_json(json.loads(Path(f).read_text(encoding="utf-8"))),
                               encoding="utf-8")
    if not args.no_plots:
        from mavid.plots import save_analysis_plot

        save_analysis_plot(report, out / "analysis.png")
        written.append(out / "analysis.png")
        if analysis is not None:
            from mavid.drop_plots import save_drop_plot

            save_drop_plot(analysis, chans, out / "drop.png")
            written.append(out / "drop.png")
        from mavid.html_report import analysis_html

        (out / "report.html").write_text(analysis_html(report), encoding="utf-8")
        written.append(out / "report.html")
    con.print("written: " + ", ".join(str(p) for p in written)
              + f"  ({time.perf_counter() - t_all:.1f} s in all)")
    return 0


def _rounded(obj, digits: int = 10):
    if isinstance(obj, float):
        return float(f"{obj:.{digits}g}")
    if isinstance(obj, dict):
        return {k: _rounded(v, digits) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_rounded(v, digits) for v in obj]
    return obj


def stable_json(obj) -> str:
    """JSON with floats to 10 significant digits: the committed demo outputs stay the same
    whether the C kernel or the numpy path (last-bit differences) produced them."""
    return json.dumps(_rounded(obj), indent=2, allow_nan=False)
