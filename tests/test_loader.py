"""mavid.logs.load: format from content (not the name), tlog vehicle selection, params and
events, text trials, clear errors for unusable files."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from conftest import REFDATA

from mavid.bench.analyze import RC_PARAMS, write_synthetic_flight
from mavid.errors import LogFormatError
from mavid.logs import detect_format, load, pick_sysid

needs_refdata = pytest.mark.skipif(not REFDATA.is_dir(), reason="shared/refdata not present")
EXPECTED = {".tlog": "tlog", ".bin": "bin", ".BIN": "bin", ".px4log": "bin", ".ulg": "ulg"}
REF_FILES = sorted(p for p in REFDATA.glob("*") if p.suffix in EXPECTED) if REFDATA.is_dir() \
    else []


@needs_refdata
@pytest.mark.parametrize("path", REF_FILES, ids=lambda p: p.name)
def test_every_reference_log_loads_with_its_format(path):
    assert detect_format(path) == EXPECTED[path.suffix]
    log = load(path)
    assert log.format == EXPECTED[path.suffix]
    assert log.messages and log.stats.n_messages > 0
    assert all(len(t) == t.t_log.size for t in log.messages.values())


@needs_refdata
def test_format_comes_from_content_not_extension(tmp_path):
    bin_as_tlog = tmp_path / "really_a_dataflash.tlog"
    shutil.copy(REFDATA / "pymavlink__test.BIN", bin_as_tlog)
    ulg_as_bin = tmp_path / "really_a_ulog.bin"
    shutil.copy(REFDATA / "pyulog__sample_log_small.ulg", ulg_as_bin)
    tlog_as_txt = tmp_path / "really_a_tlog.txt"
    shutil.copy(REFDATA / "uavlogviewer__vtol.tlog", tlog_as_txt)
    assert detect_format(bin_as_tlog) == "bin"
    assert detect_format(ulg_as_bin) == "ulg"
    assert detect_format(tlog_as_txt) == "tlog"
    assert load(tlog_as_txt).sysid == 1


def test_unusable_files_give_clear_errors(tmp_path):
    empty = tmp_path / "empty.tlog"
    empty.write_bytes(b"")
    with pytest.raises(LogFormatError, match="empty"):
        load(empty)
    with pytest.raises(LogFormatError, match="no such file"):
        load(tmp_path / "missing.bin")
    with pytest.raises(LogFormatError, match="not a regular file"):
        load(tmp_path)
    noise = tmp_path / "noise.dat"
    noise.write_bytes(np.random.default_rng(0).integers(0, 256, 5000, dtype=np.uint8).tobytes())
    with pytest.raises(LogFormatError, match="noise.dat: unknown format"):
        load(noise)
    fake = tmp_path / "fake.tlog"
    fake.write_bytes(b"\x00" * 4000)
    with pytest.raises(LogFormatError, match="fake.tlog"):
        load(fake)


def test_text_trial(tmp_path):
    from mavid.trials import write_trial

    t = np.arange(0, 5, 0.01)
    u = (t > 1).astype(float)
    y = 1 - np.exp(-np.clip(t - 1, 0, None) / 0.3)
    write_trial(tmp_path / "trial.txt", t, y, u)
    log = load(tmp_path / "trial.txt")
    assert log.format == "text"
    assert np.allclose(log.messages["TRIAL"]["u"], u)
    assert np.allclose(log.messages["TRIAL"]["y"], y)


def test_tlog_vehicle_params_and_events(tmp_path):
    flight = write_synthetic_flight(tmp_path / "f.tlog", 20.0, seed=3, manual_control=True)
    log = load(flight.path)
    assert log.format == "tlog"
    assert log.sysid == 1  # the GCS (255, autopilot INVALID) is not the vehicle
    assert log.vehicle_type == 2
    assert {k: log.params[k] for k in RC_PARAMS} == {k: float(v) for k, v in RC_PARAMS.items()}
    modes = [e for e in log.events if e.kind == "mode"]
    assert len(modes) == 1 and modes[0].text == "LOITER"  # custom_mode 5 of a copter


def test_several_vehicles_pick_and_override(tmp_path):
    flight = write_synthetic_flight(tmp_path / "two.tlog", 20.0, seed=4, second_vehicle=True)
    log = load(flight.path)
    assert log.sysid == 1  # equal HEARTBEATs: the one sending most ATTITUDE wins
    assert any("several vehicles" in w for w in log.warnings)
    assert load(flight.path, sysid=2).sysid == 2
    with pytest.raises(LogFormatError, match="--sysid 7"):
        load(flight.path, sysid=7)


def test_pick_sysid_without_heartbeats_uses_attitude_counts(tmp_path):
    flight = write_synthetic_flight(tmp_path / "two.tlog", 10.0, seed=5, second_vehicle=True)
    msgs = dict(load(flight.path).messages)
    msgs.pop("HEARTBEAT")
    sysid, vtype, _ = pick_sysid(msgs)
    assert sysid == 1 and vtype is None


def test_corrupt_tlog_timestamps_are_dropped(tmp_path):
    import struct

    flight = write_synthetic_flight(tmp_path / "ts.tlog", 30.0, seed=6)
    data = bytearray(flight.path.read_bytes())
    # walk the records (8-byte timestamp + MAVLink 2 frame) and damage 5 timestamps' high bytes
    pos, starts = 0, []
    while pos < len(data):
        starts.append(pos)
        pos += 8 + 12 + data[pos + 9]  # v2: 10 header + payload + 2 CRC (unsigned)
    for k in (100, 400, 900, 1500, 2200):
        ts = struct.unpack(">Q", data[starts[k]:starts[k] + 8])[0]
        data[starts[k]:starts[k] + 8] = struct.pack(">Q", ts ^ (0xFF << 40))
    bad = tmp_path / "bad_ts.tlog"
    bad.write_bytes(bytes(data))
    log = load(bad)
    assert any("5 messages dropped" in w for w in log.warnings), log.warnings
    t_all = np.concatenate([t.t_log for t in log.messages.values()])
    assert np.ptp(t_all) < 40.0
