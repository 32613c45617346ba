"""`mavid bench NAME …`: accuracy and speed benchmarks, printed as comparison tables."""

from __future__ import annotations

import argparse
import importlib
import pkgutil

import mavid.bench

HELP = "run a benchmark (table2: the paper's experiment; others as installed)"


def _benchmarks() -> dict[str, object]:
    mods = {}
    for info in pkgutil.iter_modules(mavid.bench.__path__):
        if info.name.startswith("_"):
            continue
        mod = importlib.import_module(f"mavid.bench.{info.name}")
        if hasattr(mod, "run") and hasattr(mod, "add_arguments"):
            mods[info.name] = mod
    return mods


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="bench", metavar="NAME", required=True)
    for name, mod in sorted(_benchmarks().items()):
        p = sub.add_parser(name, help=mod.HELP.replace("%", "%%"), description=mod.HELP)
        mod.add_arguments(p)
        p.set_defaults(_bench_run=mod.run)


def run(args: argparse.Namespace) -> int:
    return int(args._bench_run(args) or 0)
