"""`mavid` command line: a thin dispatcher over mavid.commands.* modules.

Each command module has `HELP`, `add_arguments(parser)` and `run(args) -> int`.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import sys

from mavid.errors import MavidError

COMMANDS = {
    "identify": "mavid.commands.identify",
    "analyze": "mavid.commands.analyze",
    "bench": "mavid.commands.bench",
    "sim": "mavid.commands.sim",
    "live": "mavid.commands.live",
    "demo": "mavid.commands.demo",
    "batch": "mavid.commands.batch",
    "fleet-report": "mavid.commands.fleet_report",
    "compare": "mavid.commands.compare",
    "frequency": "mavid.commands.frequency",
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mavid",
        description="Identify second-order UAV channel dynamics (T, zeta, k, delay) from logs.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, modname in COMMANDS.items():
        if importlib.util.find_spec(modname) is None:
            continue
        mod = importlib.import_module(modname)
        p = sub.add_parser(name, help=mod.HELP.replace("%", "%%"), description=mod.HELP)
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "_run", None):
        parser.print_help()
        return 2
    try:
        return int(args._run(args) or 0)
    except MavidError as exc:
        print(f"mavid {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0


if __name__ == "__main__":
    sys.exit(main())
