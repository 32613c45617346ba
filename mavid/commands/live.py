"""`mavid live CONNECTION`: identify every channel while the vehicle flies, report the drop.

CONNECTION is a pymavlink-style connection string (udpin:0.0.0.0:14550, tcp:127.0.0.1:5760,
tcpin:0.0.0.0:5760, /dev/ttyACM0,57600; see mavid.link_conn). A rich table of every channel's
estimate, 95 % CI, state and trust refreshes a few times a second, its title the link state
(LINK LOST after 1.5 s of silence from the vehicle), the vehicle and the other talkers ignored;
the drop report prints as soon as the vehicle confirms a release or a change is detected, and a
reboot is announced; Ctrl-C (or --duration) ends with the final report. --json prints one JSON
object per line instead: updates, events ({"event": "drop" | "reboot" | "link", ...}) and the
final report last. --tlog FILE records everything received (8-byte big-endian µs + packet).
A bad connection string is a one-line error; no vehicle heard at all exits non-zero.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
import time

HELP = "connect to a vehicle and identify its channels live, reporting a payload drop"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("connection", nargs="?", default="udpin:0.0.0.0:14550",
                        help="pymavlink connection string (default udpin:0.0.0.0:14550)")
    parser.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
    parser.add_argument("--json", action="store_true",
                        help="one JSON line per update, then the final report")
    parser.add_argument("--tlog", metavar="FILE", help="record what is received as a .tlog")
    parser.add_argument("--no-detect", action="store_true",
                        help="only logged drop events (no change detection)")
    parser.add_argument("--sysid", type=int, metavar="N",
                        help="the vehicle's system id (default: the first autopilot heartbeat)")
    parser.add_argument("--forgetting-time", type=float, default=20.0, metavar="S",
                        help="memory of the streaming estimators [s] (default 20)")
    parser.add_argument("--mavsdk", action="store_true",
                        help="connect through MAVSDK (discovery, its GCS heartbeat; messages "
                             "via its MavlinkDirect plugin) instead of pymavlink")


def _fmt(x: float | None, f: str = ".3g") -> str:
    return "-" if x is None else format(x, f)


def table(rows: list[dict], status: str):
    from rich.table import Table

    tab = Table(title=status, title_justify="left")
    for c in ("channel", "mode", "samples", "state", "T [s]", "T 95 % CI", "ζ", "ζ 95 % CI",
              "k", "exp. k"):
        tab.add_column(c)
    notes = []
    for r in rows:
        state = r["state"] if r["trustworthy"] or r["state"] == "not identifiable" \
            else f"{r['state']}, untrusted"
        tab.add_row(r["name"], r.get("mode") or "-", str(r["samples"]), state, _fmt(r["T"]),
                    f"[{_fmt(r['T_ci'][0])}, {_fmt(r['T_ci'][1])}]", _fmt(r["zeta"], ".3f"),
                    f"[{_fmt(r['zeta_ci'][0], '.2f')}, {_fmt(r['zeta_ci'][1], '.2f')}]",
                    _fmt(r["k"]), _fmt(r.get("expected_k")))
        if r["reason"]:
            notes.append(f"{r['name']}: {r['reason']}")
    tab.caption = "\n".join(notes) or None
    tab.caption_justify = "left"
    return tab


def _status_line(conn: str, st: dict) -> str:
    """The table's title: link, vehicle, its clock, silence, other talkers, reboots."""
    if st["link"] == "waiting":
        head = f"{conn}: waiting for a vehicle ({st['link_state']})"
    elif st["link"] == "lost":
        head = (f"{conn}: LINK LOST {st['silent_s']:.1f} s (last vehicle t = "
                f"{_fmt(st['t'], '.1f')} s; {st['link_state']})")
    else:
        head = f"{conn}: vehicle t = {_fmt(st['t'], '.1f')} s"
        fl = st.get("flight") or {}
        if fl.get("mode") not in (None, "unknown"):
            head += (f", {fl['mode']}, " + ("airborne" if fl["airborne"] else
                                            "armed, not airborne" if fl["armed"] else
                                            "disarmed"))
    v = st["vehicle"]
    who = "" if v is None else f"vehicle {v['sysid']}/{v['compid']}"
    others = ", ".join(f"{o['sysid']}/{o['compid']} {o['role']} ({o['ignored']} ignored)"
                       for o in st["others"])
    tail = "; ".join(x for x in (who, f"also {others}" if others else "",
                                 f"{st['reboots']} reboots" if st["reboots"] else "",
                                 f"{st['bad_frames']} bad frames" if st["bad_frames"] else "")
                     if x)
    return head + (f"\n{tail}" if tail else "")


class JsonSink:
    """One JSON object per line on the real stdout: updates, events, the final report."""

    def __init__(self, out) -> None:
        self.out = out

    def _line(self, obj: dict) -> None:
        text = json.dumps(obj, allow_nan=False) + "\n"
        try:
            fd = self.out.fileno()
        except (AttributeError, OSError, ValueError):  # not a file: a caller's StringIO
            self.out.write(text)
            self.out.flush()
            return
        # Whole lines by os.write: a Ctrl-C during a buffered write to a full pipe lost the
        # rest of the line (the reader got invalid JSON); os.write reports partial writes.
        self.out.flush()
        view = memoryview(text.encode())
        while view:
            view = view[os.write(fd, view):]

    def event(self, ev: dict) -> None:
        self._line(ev)

    def update(self, st: dict) -> None:
        self._line({k: v for k, v in st.items() if k != "link_state"})


class TableSink:
    """The rich live table; events are printed above it, link notes go to its status line."""

    def __init__(self, con, conn: str) -> None:
        from rich.live import Live

        from mavid.drop.render import drop_table, readings

        self.con, self.conn = con, conn
        self._drop_table, self._readings = drop_table, readings
        self.live = Live(table([], f"waiting for a vehicle on {conn}"), console=con,
                         refresh_per_second=8, transient=False, redirect_stdout=False,
                         redirect_stderr=False)
        self.live.start()

    def event(self, ev: dict) -> None:
        kind = ev["event"]
        if kind == "drop" and ev.get("revised"):
            self.con.print(f"drop placed again on the data since: {ev['t']:.2f} s (was "
                           f"{ev['revised']['t_before']:.2f} s)")
        if kind == "drop" and ev.get("drop") is not None:
            self.con.print(self._drop_table(ev["drop"]))
            for line in self._readings(ev["drop"]):
                self.con.print(line)
        elif kind == "drop":
            self.con.print(f"payload drop at {ev['t']:.2f} s ({ev['detail']}); report follows "
                           "when both sides have data")
        elif kind == "reboot":
            self.con.print(f"[bold]vehicle {ev['sysid']}/{ev['compid']} rebooted[/bold] "
                           f"(clock {_fmt(ev['t_before'], '.1f')} s -> {ev['t_after']:.1f} s): "
                           "estimates restart")
        elif kind == "search_error":
            self.con.print(f"drop search at {ev['t']:.1f} s failed ({ev['error']}); the "
                           "next one runs as due")
        elif kind == "link" and "state" in ev:
            self.con.print(f"link {ev['state']}" + (f" ({ev['silent_s']:.1f} s silent)"
                                                     if "silent_s" in ev else ""))

    def update(self, st: dict) -> None:
        self.live.update(table(st["channels"], _status_line(self.conn, st)))

    def stop(self) -> None:
        self.live.stop()
        if not self.con.is_terminal:  # rich leaves the last frame without its newline
            self.con.print()


def _open(args: argparse.Namespace):
    from mavid.live.conn import open_link, parse_connection

    spec = parse_connection(args.connection)  # a bad string fails here, before anything opens
    if args.mavsdk:
        from mavid.live.loop import PollAdapter
        from mavid.live.mavsdk import MavsdkLink

        return PollAdapter(MavsdkLink(args.connection))
    return open_link(spec)


def _no_vehicle(args: argparse.Namespace, session, waited: float) -> str:
    heard = session.prov.others()
    what = ", ".join(f"{o['sysid']}/{o['compid']} {o['role']}" for o in heard) or "nothing"
    ask = f"system {args.sysid}" if args.sysid is not None else "an autopilot heartbeat"
    return (f"no vehicle heard on {args.connection} in {waited:.1f} s (waiting for {ask}; "
            f"received from: {what})")


def run(args: argparse.Namespace) -> int:
    from mavid.console import console
    from mavid.drop.render import drop_table, readings
    from mavid.errors import DataError
    from mavid.live import LiveSession
    from mavid.live.loop import LoopConfig, run_loop

    if args.duration is not None and not args.duration > 0:
        raise DataError(f"--duration must be > 0 s, got {args.duration}")
    if args.sysid is not None and not 1 <= args.sysid <= 255:
        raise DataError(f"--sysid must be 1..255, got {args.sysid}")
    link = _open(args)
    session = LiveSession(forgetting_time=args.forgetting_time, detect=not args.no_detect,
                          sysid=args.sysid, background=True)
    tlog = None
    if args.tlog:
        try:
            tlog = open(args.tlog, "wb")  # noqa: SIM115 - closed in finally
        except OSError as exc:
            link.close()
            raise DataError(f"cannot write --tlog {args.tlog}: {exc.strerror}") from None
    out = sys.stdout
    con = console()
    con.file = out
    sink = JsonSink(out) if args.json else TableSink(con, args.connection)
    t0 = time.monotonic()
    try:
        run_loop(link, session, LoopConfig(duration=args.duration), sink, tlog)
    finally:
        if isinstance(sink, TableSink):
            sink.stop()
        if tlog is not None:
            tlog.close()
        with contextlib.suppress(Exception):
            link.close()
    final = session.final_report()
    if args.json:
        sink.event({"event": "final", **final})
    else:
        con.print(table(final["channels"], f"final: {session.n_messages} messages"))
        if final["drop"] is not None:
            con.print(drop_table(final["drop"]))
            for line in readings(final["drop"]):
                con.print(line)
        else:
            con.print("no payload drop seen or detected")
    out.flush()
    if final["vehicle"] is None:
        raise DataError(_no_vehicle(args, session, time.monotonic() - t0))
    return 0
