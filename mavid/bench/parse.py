"""`mavid bench parse`: fast tlog reader vs pymavlink's recv_match loop on the same file.

Both read the same file and extract the same message types; the table shows message and byte
rates and their ratio, and whether every decoded value is identical (OK / MISMATCH).
`--synthetic N` writes an N-message tlog with real pymavlink framing (MAVLink 2 with zero
truncation, some signed packets, some MAVLink 1) to a temporary file and benches on that.
"""

from __future__ import annotations

import argparse
import math
import os
import struct
import tempfile
import time
from pathlib import Path

import numpy as np

from mavid.errors import LogFormatError, MavidError

HELP = "time the fast tlog reader against pymavlink's recv_match loop (values checked equal)"

SYNTHETIC_TYPES = ("ATTITUDE", "RC_CHANNELS", "MANUAL_CONTROL", "GLOBAL_POSITION_INT",
                   "LOCAL_POSITION_NED", "VFR_HUD", "HEARTBEAT")
T0_US = 1_700_000_000_000_000  # 2023-11-14, µs since epoch


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("log", nargs="?", help="a .tlog file (omit with --synthetic)")
    parser.add_argument("--types", nargs="+", metavar="TYPE",
                        help="message types to extract (default: all in the log)")
    parser.add_argument("--synthetic", type=int, metavar="N",
                        help="bench on a generated N-message tlog instead of LOG")
    parser.add_argument("--dialect", default="ardupilotmega", help="pymavlink dialect")
    parser.add_argument("--repeat", type=int, default=3,
                        help="fast-reader runs; the best is reported (default 3)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the synthetic log")


class TlogBuilder:
    """Builds a tlog in memory from pymavlink-packed packets, remembering where each record is.

    records: (offset of the record, end offset, timestamp [µs], packet bytes) per record.
    """

    def __init__(self, dialect: str = "ardupilotmega") -> None:
        import importlib

        self.mod = importlib.import_module(f"pymavlink.dialects.v20.{dialect}")
        self.data = bytearray()
        self.records: list[tuple[int, int, int, bytes]] = []

    def link(self, sysid: int, compid: int, secret_key: bytes | None = None):
        """A pymavlink MAVLink sender; MAVLink 2 packets are signed when secret_key is given."""
        mav = self.mod.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        if secret_key is not None:
            mav.signing.secret_key = secret_key
            mav.signing.sign_outgoing = True
            mav.signing.link_id = 1
            mav.signing.timestamp = 1
        return mav

    def add(self, mav, msg, t_us: int, mavlink1: bool = False) -> bytes:
        """Append one record: timestamp + msg.pack(mav) (MAVLink 1 when mavlink1)."""
        pkt = msg.pack(mav, force_mavlink1=mavlink1)
        mav.seq = (mav.seq + 1) % 256
        off = len(self.data)
        self.data += struct.pack(">Q", t_us) + pkt
        self.records.append((off, len(self.data), t_us, pkt))
        return pkt

    def raw(self, junk: bytes) -> None:
        """Append bytes that are not a record (corruption)."""
        self.data += junk

    def write(self, path: str | Path) -> Path:
        Path(path).write_bytes(bytes(self.data))
        return Path(path)


def write_synthetic_tlog(path: str | Path, n_messages: int, seed: int = 0,
                         v1_fraction: float = 0.1, signed: bool = True) -> int:
    """Write an n_messages tlog: a vehicle (1/1) streaming ATTITUDE 50 Hz, RC_CHANNELS,
    GLOBAL_POSITION_INT, LOCAL_POSITION_NED, VFR_HUD 10 Hz, HEARTBEAT 1 Hz and a GCS (255/190)
    sending MANUAL_CONTROL 25 Hz + HEARTBEAT 1 Hz, MAVLink 2-signed when `signed`. A fraction
    v1_fraction of the vehicle's packets is sent as MAVLink 1. Returns the bytes written.

    Packets are produced by pymavlink (`<msg>_encode(...).pack(mav)`), so framing, zero
    truncation, CRC_EXTRA and signatures are pymavlink's own.
    """
    rng = np.random.default_rng(seed)
    b = TlogBuilder()
    veh = b.link(1, 1)
    gcs = b.link(255, 190, bytes(range(32)) if signed else None)

    # builders get the time t [s]
    def att(t: float):
        return veh.attitude_encode(int(t * 1000) & 0xFFFFFFFF, 0.3 * math.sin(t), 0.2 * math.cos(
            0.7 * t), math.fmod(t, 6.28) - 3.14, *rng.normal(0, 0.1, 3).tolist())

    def rc(t: float):
        ch = (1500 + 400 * np.sin(t + np.arange(18))).astype(int).tolist()
        return veh.rc_channels_encode(int(t * 1000), 18, *ch, int(rng.integers(0, 255)))

    def gpi(t: float):
        return veh.global_position_int_encode(int(t * 1000), 473977420 + int(t * 100),
                                              85455940 + int(t * 50), 500000 + int(t),
                                              int(10000 * abs(math.sin(t))), int(300 * math.sin(t)),
                                              int(200 * math.cos(t)), -5, int(t * 100) % 36000)

    def lpn(t: float):
        return veh.local_position_ned_encode(int(t * 1000), *(rng.normal(0, 5, 6).tolist()))

    def vfr(t: float):
        return veh.vfr_hud_encode(12.0 + math.sin(t), 11.5, int(t) % 360, 45, 10.0 + t * 0.01,
                                  0.5 * math.sin(t))

    def hb_v(t: float):
        return veh.heartbeat_encode(2, 3, 89 if int(t) % 60 < 50 else 81, int(t // 30) % 6, 4)

    def mc(t: float):
        return gcs.manual_control_encode(1, int(1000 * math.sin(1.3 * t)),
                                         int(700 * math.sin(0.9 * t)), 500, 0, 0)

    def hb_g(t: float):
        return gcs.heartbeat_encode(6, 8, 0, 0, 4)

    streams = [(0.02, veh, att), (0.1, veh, rc), (0.1, veh, gpi), (0.1, veh, lpn),
               (0.1, veh, vfr), (1.0, veh, hb_v), (0.04, gcs, mc), (1.0, gcs, hb_g)]
    rate = sum(1.0 / p for p, _, _ in streams)
    duration = n_messages / rate + 1.0
    events: list[tuple[float, int]] = []
    for k, (period, _, _) in enumerate(streams):
        phase = float(rng.uniform(0, period))
        times = phase + period * np.arange(int(duration / period) + 1)
        events.extend((float(t), k) for t in times.tolist())
    events.sort()
    events = events[:n_messages]
    v1 = rng.random(len(events)) < v1_fraction
    jitter = rng.integers(0, 2000, len(events)).tolist()
    for (t, k), as_v1, dt in zip(events, v1.tolist(), jitter, strict=True):
        _, mav, build = streams[k]
        b.add(mav, build(t), T0_US + int(t * 1e6) + dt, mavlink1=as_v1 and mav is veh)
    b.write(path)
    return len(b.data)


def compare(fast, ref) -> list[str]:
    """Differences between two TlogData results (empty when identical)."""
    diffs: list[str] = []
    if set(fast.messages) != set(ref.messages):
        diffs.append(f"types differ: {sorted(set(fast.messages) ^ set(ref.messages))}")
    for name in sorted(set(fast.messages) & set(ref.messages)):
        a, b = fast.messages[name], ref.messages[name]
        if len(a) != len(b):
            diffs.append(f"{name}: {len(a)} vs {len(b)} messages")
            continue
        for what, x, y in (("t_log", a.t_log, b.t_log), ("srcsys", a.srcsys, b.srcsys),
                           ("srccomp", a.srccomp, b.srccomp)):
            if not np.array_equal(x, y):
                diffs.append(f"{name}.{what} differs")
        if list(a.fields) != list(b.fields):
            diffs.append(f"{name}: field names differ")
            continue
        for f in a.fields:
            x, y = a.fields[f], b.fields[f]
            same = x.shape == y.shape and x.dtype == y.dtype and np.array_equal(
                x, y, equal_nan=x.dtype.kind == "f")
            if not same:
                diffs.append(f"{name}.{f} differs")
    return diffs


def run(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.table import Table

    from mavid.cli_checks import seed
    from mavid.logs.tlog import read_tlog, read_tlog_reference

    seed(args.seed)
    console = Console()
    tmp = None
    if args.synthetic:
        if args.synthetic < 1:
            raise MavidError("--synthetic needs a positive number of messages")
        fd, tmp = tempfile.mkstemp(suffix=".tlog", prefix="mavid_bench_")
        os.close(fd)
        console.print(f"writing a synthetic {args.synthetic}-message tlog ...")
        write_synthetic_tlog(tmp, args.synthetic, seed=args.seed)
        path = Path(tmp)
    elif args.log:
        path = Path(args.log)
        if not path.is_file():
            raise LogFormatError(f"{path}: no such file")
    else:
        raise MavidError("give a LOG file or --synthetic N")
    try:
        size = path.stat().st_size
        types = args.types
        t0 = time.perf_counter()
        read_tlog(path, types, args.dialect)  # first call also builds the dialect tables
        t_cold = time.perf_counter() - t0
        best = math.inf
        for _ in range(max(1, args.repeat)):
            t0 = time.perf_counter()
            fast = read_tlog(path, types, args.dialect)
            best = min(best, time.perf_counter() - t0)
        t0 = time.perf_counter()
        ref = read_tlog_reference(path, types, args.dialect)
        t_ref = time.perf_counter() - t0
    finally:
        if tmp:
            os.unlink(tmp)
    diffs = compare(fast, ref)
    n_all = fast.stats.n_messages
    n_dec = sum(len(t) for t in fast.messages.values())
    table = Table(title=f"tlog parse: {path.name if not tmp else 'synthetic'} "
                        f"({size / 1e6:.2f} MB, {n_all} valid messages, {n_dec} decoded in "
                        f"{len(fast.messages)} types)")
    for col in ("reader", "time (s)", "msgs/s", "MB/s", "speed-up"):
        table.add_column(col, justify="right" if col != "reader" else "left")
    table.add_row("pymavlink recv_match", f"{t_ref:.3f}", f"{n_all / t_ref:,.0f}",
                  f"{size / 1e6 / t_ref:.1f}", "1.0x")
    table.add_row("mavid read_tlog (CRC checked)", f"{best:.4f}", f"{n_all / best:,.0f}",
                  f"{size / 1e6 / best:.1f}", f"{t_ref / best:.1f}x")
    table.add_row("  first call (+ dialect tables)", f"{t_cold:.4f}", f"{n_all / t_cold:,.0f}",
                  f"{size / 1e6 / t_cold:.1f}", f"{t_ref / t_cold:.1f}x")
    console.print(table)
    console.print(f"fast: {fast.stats.summary()}; pymavlink: {ref.stats.summary()}")
    if diffs:
        console.print("[red]MISMATCH[/red]: " + "; ".join(diffs[:10]))
        return 1
    console.print("[green]OK[/green]: identical values in every decoded field")
    return 0
