"""Property tests: truncated, bit-flipped and spliced tlogs never crash the fast reader and never
lose a valid message.

Invariants checked on every example:
- read_tlog either returns or raises LogFormatError -- and raises only if no position of the
  file holds a packet pymavlink would decode;
- every record whose timestamp and packet bytes survived intact is returned, at its offset, with
  its timestamp and exactly pymavlink's decoded values;
- every returned message is a packet pymavlink decodes without error at the reported offset
  (CRC-valid, known id), with the same values and the record's timestamp.
"""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from mavid.bench.parse import TlogBuilder
from mavid.errors import LogFormatError
from mavid.logs.tlog import read_tlog

T0 = 1_700_000_000_000_000
SETTINGS = settings(max_examples=60, deadline=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture,
                                           HealthCheck.too_slow])


def base_log(seed: int) -> TlogBuilder:
    rng = np.random.default_rng(seed)
    b = TlogBuilder()
    veh = b.link(1, 1)
    gcs = b.link(255, 190, bytes(range(32)))
    t = T0 + seed * 1_000_000
    for k in range(36):
        t += int(rng.integers(1_000, 30_000))
        kind = k % 6
        if kind == 0:
            b.add(veh, veh.attitude_encode(k, *rng.normal(0, 1, 6).tolist()), t,
                  mavlink1=bool(rng.random() < 0.3))
        elif kind == 1:
            b.add(gcs, gcs.manual_control_encode(1, int(rng.integers(-1000, 1000)), 0, 500, 0,
                                                 0), t)
        elif kind == 2:
            b.add(veh, veh.heartbeat_encode(2, 3, 81, 4, 4), t, mavlink1=k % 4 == 0)
        elif kind == 3:
            b.add(veh, veh.statustext_encode(6, f"msg {k}".encode(), 0, 0), t)
        elif kind == 4:
            ch = rng.integers(900, 2100, 18).tolist()
            b.add(veh, veh.rc_channels_encode(k, 18, *ch, 200), t,
                  mavlink1=bool(rng.random() < 0.3))
        else:
            b.add(veh, veh.global_position_int_encode(k, 1, -2, 3, 4, 5, 6, 7, 8), t)
    return b


BASES = [base_log(0), base_log(1)]
ORACLE = BASES[0].mod.MAVLink(None)


def packet_at(data: bytes, off: int) -> bytes | None:
    """The packet of the record at off (by its own header), if it fits in data."""
    if off + 11 > len(data) or data[off + 8] not in (0xFE, 0xFD):
        return None
    stx, plen = data[off + 8], data[off + 9]
    n = plen + 8 if stx == 0xFE else plen + 12 + (13 if data[off + 10] & 1 else 0)
    if off + 8 + n > len(data):
        return None
    return bytes(data[off + 8:off + 8 + n])


def decode(pkt: bytes | None):
    """pymavlink's decoding, or None when it rejects the packet (CRC, flags, unknown id)."""
    if pkt is None:
        return None
    if pkt[0] == 0xFD and pkt[2] & ~1:
        return None  # unsupported incompat flags: pymavlink returns BAD_DATA
    try:
        msg = ORACLE.decode(bytearray(pkt))
    except Exception:  # MAVError and struct errors: not a valid packet
        return None
    return None if msg.get_type().startswith("UNKNOWN") else msg


def norm(v):
    if isinstance(v, float) and math.isnan(v):
        return "nan"
    if isinstance(v, list):
        return [norm(x) for x in v]
    return v


def row_equals(table, i: int, msg) -> bool:
    for name in msg.fieldnames:
        got = table.fields[name][i]
        got = got.tolist() if isinstance(got, np.ndarray | np.generic) else got
        if norm(got) != norm(getattr(msg, name)):
            return False
    return (int(table.srcsys[i]) == msg.get_srcSystem()
            and int(table.srccomp[i]) == msg.get_srcComponent())


def check(data: bytes, intact: list[tuple[int, int, bytes]], tmp) -> None:
    """intact: (new record offset, timestamp µs, packet) of records known to be unharmed."""
    path = tmp / "fuzz.tlog"
    path.write_bytes(data)
    try:
        res = read_tlog(path)
    except LogFormatError:
        assert not intact
        starts = [p for p in range(max(0, len(data) - 8)) if data[p + 8] in (0xFE, 0xFD)]
        assert all(decode(packet_at(data, p)) is None for p in starts)
        return
    total = 0
    for name, table in res.messages.items():
        offs = res.offsets[name]
        total += len(table)
        for i, off in enumerate(offs.tolist()):
            msg = decode(packet_at(data, off))
            assert msg is not None and msg.get_type() == name, (name, off)
            assert row_equals(table, i, msg)
            assert table.t_log[i] == struct.unpack(">Q", data[off:off + 8])[0] * 1.0e-6
    assert total == res.stats.n_messages
    for off, t_us, pkt in intact:
        msg = decode(pkt)
        name = msg.get_type()
        assert name in res.offsets, (name, off)
        hit = np.flatnonzero(res.offsets[name] == off)
        assert hit.size == 1, (name, off)
        assert row_equals(res.messages[name], int(hit[0]), msg)
        assert res.messages[name].t_log[hit[0]] == t_us * 1.0e-6


def records_in(b: TlogBuilder, lo: int, hi: int, shift: int):
    """Records of b lying inside [lo, hi), moved by shift."""
    return [(off + shift, t, pkt) for off, end, t, pkt in b.records if lo <= off and end <= hi]


@pytest.fixture(scope="module")
def tmp(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz")


@SETTINGS
@given(which=st.integers(0, 1), cut=st.integers(0, 10_000))
def test_truncated(tmp, which, cut):
    b = BASES[which]
    cut = min(cut, len(b.data))
    check(bytes(b.data[:cut]), records_in(b, 0, cut, 0), tmp)


@SETTINGS
@given(which=st.integers(0, 1),
       flips=st.lists(st.tuples(st.integers(0, 10_000), st.integers(0, 7)), min_size=1,
                      max_size=12))
def test_bit_flipped(tmp, which, flips):
    b = BASES[which]
    data = bytearray(b.data)
    hit = set()
    for pos, bit in flips:
        pos %= len(data)
        data[pos] ^= 1 << bit
        hit.add(pos)
    intact = [(off, t, pkt) for off, end, t, pkt in b.records
              if not any(off <= p < end for p in hit)]
    check(bytes(data), intact, tmp)


segment = st.tuples(st.integers(0, 1), st.integers(0, 10_000), st.integers(0, 600))


@SETTINGS
@given(segments=st.lists(segment, min_size=1, max_size=5),
       junk=st.lists(st.binary(max_size=40), min_size=0, max_size=5))
# the copy of record 0 starting one byte before its end overlaps it with its timestamp only
@example(segments=[(0, 0, 48), (0, 1, 56)], junk=[])
@example(segments=[(0, 1, 303), (1, 1597, 37)], junk=[])
def test_spliced(tmp, segments, junk):
    """Pieces of two logs cut at arbitrary bytes, glued together with junk between them."""
    out = bytearray()
    intact = []
    for k, (which, start, length) in enumerate(segments):
        b = BASES[which]
        start %= len(b.data)
        stop = min(len(b.data), start + length)
        intact += records_in(b, start, stop, len(out) - start)
        out += b.data[start:stop]
        if k < len(junk):
            out += junk[k]
    # a record glued right after another piece may still be found although the bytes before it
    # changed; only records fully inside a piece are required
    check(bytes(out), intact, tmp)


@SETTINGS
@given(which=st.integers(0, 1), pos=st.integers(0, 10_000), junk=st.binary(min_size=1,
                                                                              max_size=64))
def test_overwritten_range(tmp, which, pos, junk):
    b = BASES[which]
    data = bytearray(b.data)
    pos %= len(data)
    end = min(len(data), pos + len(junk))
    data[pos:end] = junk[:end - pos]
    intact = [(off, t, pkt) for off, e, t, pkt in b.records if e <= pos or off >= end]
    check(bytes(data), intact, tmp)
