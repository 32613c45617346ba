"""Command line of the simulated vehicle (`python -m sitl`, `mavid sim`).

Without --tlog, or with --realtime, the vehicle runs in real time (times --speedup) on its
network links: UDP out to 127.0.0.1:14550 and :14540, TCP server on 127.0.0.1:5760. With
--tlog and no --realtime it flies in lockstep as fast as it can and writes the .tlog plus
FILE.tlog.truth.json (no network).
"""

from __future__ import annotations

import argparse
import sys
import time

from mavid.errors import DataError
from sitl.scenario import CHANNELS, list_scenarios, resolve

HELP = "run the simulated vehicle (SITL-style, real MAVLink): fly, connect, record"


def _hostport(text: str) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    try:
        p = int(port)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected HOST:PORT, got {text!r}") from None
    if not 0 < p < 65536:
        raise argparse.ArgumentTypeError(f"port {p} out of range 1..65535")
    return host or "127.0.0.1", p


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenario", default="payload-drop",
                   help="bundled scenario name or a TOML/JSON file (default payload-drop)")
    p.add_argument("--list-scenarios", action="store_true", help="list bundled scenarios")
    p.add_argument("--seed", type=int, default=0, help="pilot/noise seed (default 0)")
    p.add_argument("--tlog", metavar="FILE", help="record a .tlog (+ FILE.truth.json)")
    p.add_argument("--realtime", action="store_true",
                   help="run in real time on the network even when recording a --tlog")
    p.add_argument("--duration", type=float, metavar="S",
                   help="flight length [s] (default: the scenario's; real time without "
                        "--tlog: until Ctrl-C)")
    p.add_argument("--speedup", type=float, default=1.0, metavar="X",
                   help="real-time mode clock rate (default 1)")
    p.add_argument("--udp-out", action="append", type=_hostport, metavar="HOST:PORT",
                   help="send to this UDP address (repeatable; default 127.0.0.1:14550 and "
                        "127.0.0.1:14540)")
    p.add_argument("--no-udp", action="store_true", help="no UDP output")
    p.add_argument("--tcp", type=int, default=5760, metavar="PORT",
                   help="TCP server port (default 5760; 0 disables)")
    p.add_argument("--bind", default="127.0.0.1", help="TCP server address (default loopback)")
    p.add_argument("--sysid", type=int, default=1, help="MAVLink system id (default 1)")
    p.add_argument("--compid", type=int, default=1, help="MAVLink component id (default 1)")
    p.add_argument("--uid", type=board_uid, metavar="HEX",
                   help="board unique id sent in AUTOPILOT_VERSION.uid (hex; default "
                        "'SITL' + sysid)")
    p.add_argument("--pilot", choices=("steps", "programme", "none"),
                   help="override the scenario's built-in pilot")
    p.add_argument("--drop-time", type=float, metavar="S",
                   help="scheduled payload release [s] (negative: none)")
    p.add_argument("--silent-drop", action="store_true",
                   help="no drop event (command/ack/statustext) in the log")


def _summary(truth: dict) -> str:
    lines = [f"scenario {truth['scenario']}  seed {truth['seed']}  "
             f"duration {truth['duration']:.1f} s  drop at "
             + (f"{truth['drop']['time']:.2f} s ({truth['drop']['source']})"
                if truth["drop"]["time"] is not None else "none")]
    lines.append(f"{'channel':10s} {'T before':>9s} {'T after':>9s} {'zeta bef':>9s} "
                 f"{'zeta aft':>9s} {'k before':>9s} {'k after':>9s} {'delay':>6s}")
    for c in CHANNELS:
        ch = truth["channels"][c]
        b, a = ch["before"], ch["after"]
        lines.append(f"{c:10s} {b['T']:9.4f} {a['T']:9.4f} {b['zeta']:9.4f} {a['zeta']:9.4f} "
                     f"{b['k']:9.4f} {a['k']:9.4f} {b['delay']:6.3f}")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from sitl.autopilot import Autopilot
    from sitl.links import TcpServer, UdpOut
    from sitl.lockstep import simulate
    from sitl.realtime import Simulator

    if args.list_scenarios:
        for name in list_scenarios():
            sc = resolve(name)
            print(f"{name:16s} {sc.description}")
        return 0
    if args.seed < 0:
        raise DataError(f"--seed {args.seed}: must be an integer >= 0 (e.g. --seed 0)")
    sc = resolve(args.scenario)
    if args.drop_time is not None:
        sc = sc.with_(drop_time=args.drop_time if args.drop_time >= 0 else None)
    if args.silent_drop:
        sc = sc.with_(drop_event_in_log=False)
    if args.duration is not None and not args.duration > 0:
        raise DataError(f"--duration must be > 0 s, got {args.duration}")
    if not args.speedup > 0:
        raise DataError(f"--speedup must be > 0, got {args.speedup}")
    if args.tlog and not args.realtime:
        t0 = time.perf_counter()
        flight = simulate(sc, args.seed, args.tlog, args.duration, keep_arrays=False,
                          sysid=args.sysid, compid=args.compid, pilot=args.pilot, uid=args.uid)
        wall = time.perf_counter() - t0
        print(_summary(flight.truth))
        print(f"wrote {args.tlog} ({flight.records} messages) and {args.tlog}.truth.json "
              f"in {wall:.2f} s")
        return 0
    ap = Autopilot(sc, seed=args.seed, sysid=args.sysid, compid=args.compid, pilot=args.pilot,
                   start_time=time.time(), uid=args.uid)
    links: list = []
    what = ""
    try:
        if not args.no_udp:
            for host, port in args.udp_out or [("127.0.0.1", 14550), ("127.0.0.1", 14540)]:
                what = f"UDP output to {host}:{port}"
                links.append(UdpOut(host, port))
        if args.tcp:
            what = f"TCP server on {args.bind}:{args.tcp}"
            links.append(TcpServer(args.bind, args.tcp))
    except OSError as exc:
        for link in links:
            link.close()
        hint = (" (another SITL running? choose a free port with --tcp PORT, or --tcp 0 for "
                "none)" if what.startswith("TCP") else "")
        raise DataError(f"cannot open the {what}: {exc.strerror or exc}{hint}") from None
    duration = args.duration if args.duration is not None else (
        sc.duration if args.tlog else None)
    sim = Simulator(ap, links, speedup=args.speedup, tlog=args.tlog, duration=duration,
                    quiet=False)
    print(f"sitl: {sc.name} sysid {args.sysid} on " + ", ".join(link.name for link in links)
          + (f", recording {args.tlog}" if args.tlog else "") + " (Ctrl-C stops)", flush=True)
    try:
        truth = sim.run()
    except KeyboardInterrupt:
        truth = ap.truth()
        if args.tlog:
            from sitl.tlog import write_truth

            write_truth(args.tlog, truth)  # the log so far is complete up to the interrupt
    print(_summary(truth))
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m sitl", description=HELP)
    add_arguments(parser)
    args = parser.parse_args(argv)
    try:
        return run(args)
    except DataError as exc:
        print(f"sitl: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())


def board_uid(text: str) -> int:
    """A hexadecimal board uid (argparse type)."""
    return int(text, 16)
