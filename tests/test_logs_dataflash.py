"""DataFlash (.bin / .px4log) reader: vectorised decode vs pymavlink's record loop, schemas,
params, events, time assignment, truncated and corrupt files."""

from __future__ import annotations

import struct

import numpy as np
import pytest
from conftest import REFDATA

from mavid.errors import LogFormatError
from mavid.logs.dataflash import is_dataflash, read_dataflash

LOG171 = REFDATA / "dronekit-la-testdata__log171.bin"
TEST_BIN = REFDATA / "pymavlink__test.BIN"
PX4LOG = REFDATA / "px4tools__01_07_59.px4log"
needs_refdata = pytest.mark.skipif(not LOG171.exists(), reason="shared/refdata not present")


# -- a minimal DataFlash writer (the on-disk format: A3 95 <type> <packed body>) ----------------
def fmt_record(mtype: int, name: str, fmt: str, columns: str) -> bytes:
    struct_of = {"Q": "Q", "I": "I", "f": "f", "h": "h", "H": "H", "c": "h", "C": "H", "B": "B",
                 "n": "4s", "N": "16s", "Z": "64s", "M": "b", "b": "b", "i": "i", "d": "d"}
    length = 3 + struct.calcsize("<" + "".join(struct_of[c] for c in fmt))
    body = struct.pack("<BB4s16s64s", mtype, length, name.encode(), fmt.encode(),
                       columns.encode())
    return b"\xa3\x95\x80" + body


def record(mtype: int, pack: str, *values) -> bytes:
    return b"\xa3\x95" + bytes([mtype]) + struct.pack("<" + pack, *values)


def synthetic_bin(n: int = 200) -> tuple[bytes, dict]:
    """FMT for ATT/RCIN/PARM/MSG/MODE, then n 10 Hz ATT+RCIN records with known values."""
    data = bytearray()
    data += fmt_record(0x80, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns")
    data += fmt_record(10, "ATT", "QccccCCCC",
                       "TimeUS,DesRoll,Roll,DesPitch,Pitch,DesYaw,Yaw,ErrRP,ErrYaw")
    data += fmt_record(11, "RCIN", "QHHHH", "TimeUS,C1,C2,C3,C4")
    data += fmt_record(12, "PARM", "QNf", "TimeUS,Name,Value")
    data += fmt_record(13, "MSG", "QZ", "TimeUS,Message")
    data += fmt_record(14, "MODE", "QMBB", "TimeUS,Mode,ModeNum,Rsn")
    data += record(12, "Q16sf", 1000, b"RCMAP_ROLL", 1.0)
    data += record(12, "Q16sf", 1001, b"RC1_MIN", 1100.0)
    data += record(13, "Q64s", 1002, b"ArduCopter V4.5.0")
    data += record(14, "QbBB", 1003, 5, 5, 0)
    t_us = 2_000_000 + np.arange(n) * 100_000
    roll_cd = (1000 * np.sin(np.arange(n) / 7.0)).astype(int)
    c1 = 1500 + (300 * np.sin(np.arange(n) / 5.0)).astype(int)
    for i in range(n):
        data += record(10, "QhhhhHHHH", int(t_us[i]), 0, int(roll_cd[i]), 0, -int(roll_cd[i]),
                       0, 18000, 0, 0)
        data += record(11, "QHHHH", int(t_us[i]) + 500, int(c1[i]), 1500, 1000, 1500)
    truth = {"t": t_us * 1e-6, "roll": roll_cd / 100.0, "c1": c1}
    return bytes(data), truth


def test_synthetic_values_times_params_events(tmp_path):
    data, truth = synthetic_bin()
    p = tmp_path / "syn.bin"
    p.write_bytes(data)
    log = read_dataflash(p)
    att, rcin = log.messages["ATT"], log.messages["RCIN"]
    assert np.allclose(att.t_log, truth["t"])
    assert np.allclose(att["Roll"], truth["roll"])  # centidegrees -> degrees multiplier
    assert np.allclose(att["Pitch"], -truth["roll"])
    assert np.allclose(att["Yaw"], 180.0)
    assert np.array_equal(rcin["C1"], truth["c1"])
    assert np.allclose(rcin.t_log, truth["t"] + 0.0005)
    assert log.params == {"RCMAP_ROLL": 1.0, "RC1_MIN": 1100.0}
    assert any(e.kind == "statustext" and e.text == "ArduCopter V4.5.0" for e in log.events)
    assert any(e.kind == "mode" and e.data["mode"] == 5 for e in log.events)
    assert not log.stats.truncated_tail


def test_vectorised_equals_reference_on_synthetic(tmp_path):
    data, _ = synthetic_bin(50)
    p = tmp_path / "syn.bin"
    p.write_bytes(data)
    assert_same_tables(read_dataflash(p), read_dataflash(p, vectorised=False))


def test_truncated_mid_record_gives_partial_result(tmp_path):
    data, truth = synthetic_bin(100)
    p = tmp_path / "cut.bin"
    p.write_bytes(data[:-7])  # cut inside the last RCIN record
    log = read_dataflash(p)
    assert log.stats.truncated_tail
    assert len(log.messages["ATT"]) == 100
    assert len(log.messages["RCIN"]) == 99
    assert np.array_equal(log.messages["RCIN"]["C1"], truth["c1"][:99])


def test_garbage_between_records_is_skipped(tmp_path):
    data, truth = synthetic_bin(60)
    cut = len(data) // 2
    p = tmp_path / "junk.bin"
    p.write_bytes(data[:cut] + bytes(range(7, 40)) + data[cut:])
    log = read_dataflash(p)
    assert log.stats.n_skipped_bytes >= 33
    # every ATT record except possibly the one that was split by the junk survives
    assert len(log.messages["ATT"]) >= 59
    assert set(np.round(log.messages["ATT"]["Roll"], 2)) <= set(np.round(truth["roll"], 2))


def test_not_dataflash_and_empty_header(tmp_path):
    p = tmp_path / "x.bin"
    p.write_bytes(b"hello world, not a log" * 10)
    with pytest.raises(LogFormatError, match="FMT"):
        read_dataflash(p)
    q = tmp_path / "fmt_only.bin"
    q.write_bytes(fmt_record(0x80, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns"))
    with pytest.raises(LogFormatError, match="no complete data records"):
        read_dataflash(q)
    with pytest.raises(LogFormatError, match="no such file"):
        read_dataflash(tmp_path / "missing.bin")
    assert not is_dataflash(p)


def test_unsupported_format_char_is_a_clear_error(tmp_path):
    bad = bytearray(fmt_record(0x80, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns"))
    bad += b"\xa3\x95\x80" + struct.pack("<BB4s16s64s", 20, 10, b"BAD", b"Qy", b"TimeUS,X")
    bad += b"\xa3\x95\x14" + bytes(7)
    p = tmp_path / "badfmt.bin"
    p.write_bytes(bytes(bad))
    with pytest.raises(LogFormatError):
        read_dataflash(p)


def assert_same_tables(fast, ref) -> None:
    """Every field of every table equal; times equal for types with their own time field."""
    assert set(fast.messages) == set(ref.messages)
    for name, b in ref.messages.items():
        a = fast.messages[name]
        assert len(a) == len(b), name
        first = next(iter(b.fields))
        if first in ("TimeUS", "TimeMS"):
            assert np.allclose(a.t_log, b.t_log), name
        for col, y in b.fields.items():
            x = a.fields[col]
            if x.dtype.kind == "U":
                assert np.array_equal(x, y.astype(str)), (name, col)
            else:
                assert np.allclose(x.astype(float), y.astype(float), equal_nan=True), (name, col)


@needs_refdata
@pytest.mark.parametrize("path", [LOG171, TEST_BIN, PX4LOG], ids=lambda p: p.name)
def test_vectorised_equals_pymavlink_on_real_logs(path):
    assert_same_tables(read_dataflash(path), read_dataflash(path, vectorised=False))


@needs_refdata
def test_copter33_timems_schema_params_and_events():
    log = read_dataflash(LOG171)
    assert log.format == "bin"
    att = log.messages["ATT"]
    assert "TimeMS" in att.fields and "TimeUS" not in att.fields
    assert np.allclose(att.t_log, att["TimeMS"] * 1e-3)
    assert att.t_log[0] == pytest.approx(11.478)
    assert len(log.messages["RCIN"]) == 2383
    assert log.params["RCMAP_ROLL"] == 1.0 and log.params["RC3_MAX"] == 1900.0
    modes = [e.text for e in log.events if e.kind == "mode"]
    assert modes[0] == "LOITER" and "ACRO" in modes
    assert any(e.kind == "event" and e.text == "armed" for e in log.events)
    assert any(e.kind == "command" and e.text == "MAV_CMD_NAV_WAYPOINT" for e in log.events)
    assert any("APM:Copter V3.3" in e.text for e in log.events if e.kind == "statustext")
    # untimed records (EV has only an Id) take the boot time of the record before them
    ev_t = [e.t for e in log.events if e.kind == "event"]
    assert all(10.0 < t < 260.0 for t in ev_t)


@needs_refdata
def test_px4log_clock_from_time_records():
    log = read_dataflash(PX4LOG)
    att = log.messages["ATT"]
    assert "qw" in att.fields  # sdlog2 schema
    assert np.all(np.diff(att.t_log) >= 0)
    span = att.t_log[-1] - att.t_log[0]
    assert span == pytest.approx(70.5, abs=0.5)
    assert "RC_MAP_ROLL" in log.params


@needs_refdata
def test_truncated_real_fixture_flagged():
    log = read_dataflash(TEST_BIN)
    assert log.stats.truncated_tail
    assert len(log.messages["PARM"]) == 809


@needs_refdata
def test_bench_dataflash_reports_identical_values(capsys):
    from mavid.cli import main

    assert main(["bench", "dataflash", str(TEST_BIN), "--repeat", "1"]) == 0
    out = capsys.readouterr().out
    assert "values: OK (identical)" in out and "speed-up" in out
