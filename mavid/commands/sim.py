"""`mavid sim`: the simulated vehicle (see sitl.cli; same options as `python -m sitl`)."""

from __future__ import annotations

import argparse

from sitl import cli

HELP = cli.HELP


def add_arguments(parser: argparse.ArgumentParser) -> None:
    cli.add_arguments(parser)


def run(args: argparse.Namespace) -> int:
    return cli.run(args)
