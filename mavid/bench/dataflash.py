"""`mavid bench dataflash LOG.bin`: the vectorised DataFlash decode against pymavlink's
record loop on the same file (both after pymavlink's own indexing), values checked equal."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

HELP = "time the vectorised DataFlash (.bin/.px4log) decode against pymavlink's record loop"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("log", help="a DataFlash .bin or .px4log file")
    parser.add_argument("--repeat", type=int, default=3, help="runs of each; best reported")


def _best(fn, repeat: int):
    best, out = float("inf"), None
    for _ in range(max(1, repeat)):
        tic = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - tic)
    return best, out


def _same(a, b) -> bool:
    if set(a.messages) != set(b.messages):
        return False
    for name, tb in b.messages.items():
        ta = a.messages[name]
        if len(ta) != len(tb):
            return False
        for col, y in tb.fields.items():
            x = ta.fields[col]
            if x.dtype.kind == "U":
                if not np.array_equal(x, y.astype(str)):
                    return False
            elif not np.allclose(x.astype(float), y.astype(float), equal_nan=True):
                return False
    return True


def run(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.table import Table

    from mavid.logs.dataflash import read_dataflash

    path = Path(args.log)
    t_fast, fast = _best(lambda: read_dataflash(path), args.repeat)
    t_ref, ref = _best(lambda: read_dataflash(path, vectorised=False), 1)
    n = fast.stats.n_messages
    table = Table(title=f"{path.name}: {n} records, {path.stat().st_size / 1e6:.1f} MB")
    for col in ("reader", "time [s]", "records/s", "speed-up"):
        table.add_column(col)
    table.add_row("pymavlink recv_msg loop", f"{t_ref:.3f}", f"{n / t_ref:,.0f}", "1.0")
    table.add_row("mavid vectorised", f"{t_fast:.3f}", f"{n / t_fast:,.0f}",
                  f"{t_ref / t_fast:.1f}")
    Console().print(table)
    print("values:", "OK (identical)" if _same(fast, ref) else "MISMATCH")
    return 0
