"""`mavid live CONNECTION`: identify every channel while the vehicle flies, report the drop.

CONNECTION is a pymavlink connection string (udpin:0.0.0.0:14550, tcp:127.0.0.1:5760,
/dev/ttyACM0,57600). A rich table of every channel's estimate, 95 % CI and state refreshes a few
times a second; the drop report prints as soon as a drop is seen or detected; Ctrl-C (or
--duration) ends with the final report. --json prints one JSON line per update instead and the
final report last; --tlog FILE records everything received (8-byte big-endian µs + packet).
"""

from __future__ import annotations

import argparse
import json
import sys

HELP = "connect to a vehicle and identify its channels live, reporting a payload drop"
REFRESH = 0.25  # s between table/JSON updates


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("connection", nargs="?", default="udpin:0.0.0.0:14550",
                        help="pymavlink connection string (default udpin:0.0.0.0:14550)")
    parser.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
    parser.add_argument("--json", action="store_true",
                        help="one JSON line per update, then the final report")
    parser.add_argument("--tlog", metavar="FILE", help="record what is received as a .tlog")
    parser.add_argument("--no-detect", action="store_true",
                        help="only logged drop events (no change detection)")
    parser.add_argument("--forgetting-time", type=float, default=20.0, metavar="S",
                        help="memory of the streaming estimators [s] (default 20)")
    parser.add_argument("--mavsdk", action="store_true",
                        help="connect through MAVSDK (discovery, its GCS heartbeat; messages "
                             "via its MavlinkDirect plugin) instead of pymavlink")


def _fmt(x: float | None, f: str = ".3g") -> str:
    return "-" if x is None else format(x, f)


def table(session, status: str):
    from rich.table import Table

    tab = Table(title=status, title_justify="left")
    for c in ("channel", "samples", "state", "T [s]", "T 95 % CI", "ζ", "ζ 95 % CI", "k"):
        tab.add_column(c)
    for r in session.rows():
        tab.add_row(r["name"], str(r["samples"]), r["state"], _fmt(r["T"]),
                    f"[{_fmt(r['T_ci'][0])}, {_fmt(r['T_ci'][1])}]", _fmt(r["zeta"], ".3f"),
                    f"[{_fmt(r['zeta_ci'][0], '.2f')}, {_fmt(r['zeta_ci'][1], '.2f')}]",
                    _fmt(r["k"]))
    return tab


def run(args: argparse.Namespace) -> int:
    from mavid.console import console
    from mavid.drop_render import drop_table, readings
    from mavid.errors import DataError
    from mavid.live import LiveSession
    from mavid.live.loop import connect, receive

    if args.duration is not None and not args.duration > 0:
        raise DataError(f"--duration must be > 0 s, got {args.duration}")
    session = LiveSession(forgetting_time=args.forgetting_time, detect=not args.no_detect)
    tlog = None
    if args.tlog:
        try:
            tlog = open(args.tlog, "wb")  # noqa: SIM115 - closed in finally
        except OSError as exc:
            raise DataError(f"cannot write --tlog {args.tlog}: {exc.strerror}") from None
    con = console()
    if args.mavsdk:
        from mavid.live.mavsdk import MavsdkLink

        mav = MavsdkLink(args.connection)
    else:
        mav = connect(args.connection)
    live = None
    if not args.json:
        from rich.live import Live

        live = Live(table(session, f"waiting for a vehicle on {args.connection}"),
                    console=con, refresh_per_second=8, transient=False)
        live.start()

    def emit_drop(rep: dict) -> None:
        if args.json:
            print(json.dumps({"event": "drop", "drop": rep}, allow_nan=False), flush=True)
        else:
            con.print(drop_table(rep))
            for line in readings(rep):
                con.print(line)

    def refresh(st) -> None:
        if args.json:
            line = {"t": st.t_vehicle, "link": "lost" if st.lost else "ok",
                    "channels": session.rows()}
            print(json.dumps(line, allow_nan=False), flush=True)
        elif live is not None:
            status = (f"{args.connection}: {st.n_messages} messages, "
                      f"{'LINK LOST, ' if st.lost else ''}"
                      f"vehicle t = {_fmt(st.t_vehicle, '.1f')} s, "
                      f"drop: {_fmt(st.drop_t, '.2f')} {st.drop_source}")
            live.update(table(session, status))

    try:
        receive(mav, session, duration=args.duration, tlog=tlog, on_drop=emit_drop,
                on_refresh=refresh, refresh=REFRESH)
    finally:
        if live is not None:
            live.stop()
        if tlog is not None:
            tlog.close()
    final = session.final_report()
    if args.json:
        print(json.dumps({"event": "final", **final}, allow_nan=False), flush=True)
    else:
        con.print(table(session, f"final: {session.n_messages} messages"))
        if final["drop"] is not None:
            con.print(drop_table(final["drop"]))
            for line in readings(final["drop"]):
                con.print(line)
        else:
            con.print("no payload drop seen or detected")
    sys.stdout.flush()
    return 0
