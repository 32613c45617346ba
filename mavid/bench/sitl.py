"""`mavid bench sitl`: lockstep simulation speed (see sitl/bench.py)."""

from sitl.bench import HELP, add_arguments, run

__all__ = ["HELP", "add_arguments", "run"]
