"""ULog reader: topics as tables, quaternion -> Euler, params, events, both
manual_control_setpoint schemas, truncated/corrupt files."""

from __future__ import annotations

import math
import struct
from pathlib import Path

import numpy as np
import pytest
from conftest import REFDATA
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from mavid.errors import LogFormatError
from mavid.logs.ulog import is_ulog, quat_to_euler, read_ulog

SMALL = REFDATA / "pyulog__sample_log_small.ulg"
OLD = REFDATA / "pyulog__sample.ulg"
EVENTS = REFDATA / "pyulog__sample_px4_events.ulg"
needs_refdata = pytest.mark.skipif(not SMALL.exists(), reason="shared/refdata not present")


# -- a minimal ULog writer (PX4 ULog file format, version 1) ------------------------------------
_CTYPES = {"uint64_t": "Q", "float": "f", "int32_t": "i", "uint8_t": "B", "uint16_t": "H"}


class ULogWriter:
    def __init__(self, t0_us: int = 1_000_000):
        self.buf = bytearray(b"ULog\x01\x12\x35\x01" + struct.pack("<Q", t0_us))
        self._msg("B", bytes(16) + struct.pack("<3Q", 0, 0, 0))
        self.formats: dict[str, list[tuple[str, str]]] = {}
        self.ids: dict[str, int] = {}

    def _msg(self, kind: str, payload: bytes) -> None:
        self.buf += struct.pack("<HB", len(payload), ord(kind)) + payload

    def fmt(self, name: str, fields: list[tuple[str, str]]) -> None:
        self.formats[name] = fields
        self._msg("F", f"{name}:{''.join(f'{t} {n};' for t, n in fields)}".encode())

    def info(self, key: str, value: str) -> None:
        k = f"char[{len(value)}] {key}".encode()
        self._msg("I", bytes([len(k)]) + k + value.encode())

    def param(self, name: str, value: float) -> None:
        k = f"float {name}".encode()
        self._msg("P", bytes([len(k)]) + k + struct.pack("<f", value))

    def subscribe(self, name: str) -> None:
        self.ids[name] = len(self.ids)
        self._msg("A", struct.pack("<BH", 0, self.ids[name]) + name.encode())

    def data(self, name: str, **values: float) -> None:
        fields = self.formats[name]
        packed = b"".join(struct.pack("<" + _CTYPES[t], values[n]) for t, n in fields)
        self._msg("D", struct.pack("<H", self.ids[name]) + packed)

    def log(self, level: int, t_us: int, text: str) -> None:
        self._msg("L", struct.pack("<BQ", level, t_us) + text.encode())

    def write(self, path: Path) -> Path:
        path.write_bytes(bytes(self.buf))
        return path


def synthetic_ulog(path: Path, new_schema: bool, n: int = 200) -> dict:
    """manual_control_setpoint (old x/y/z/r or new roll/pitch/yaw/throttle) at 50 Hz and
    vehicle_attitude with a known roll, pitch, yaw."""
    w = ULogWriter()
    if new_schema:
        stick = [("uint64_t", "timestamp"), ("float", "roll"), ("float", "pitch"),
                 ("float", "yaw"), ("float", "throttle")]
    else:
        stick = [("uint64_t", "timestamp"), ("float", "x"), ("float", "y"), ("float", "z"),
                 ("float", "r")]
    w.fmt("manual_control_setpoint", stick)
    w.fmt("vehicle_attitude", [("uint64_t", "timestamp")]
          + [("float", f"q[{i}]") for i in range(4)])
    w.info("sys_name", "PX4")
    w.param("RC_MAP_ROLL", 1.0)
    w.subscribe("manual_control_setpoint")
    w.subscribe("vehicle_attitude")
    t = 2_000_000 + np.arange(n) * 20_000
    s = 0.5 * np.sin(np.arange(n) / 10.0)
    rpy = np.column_stack([0.3 * s, -0.2 * s, 0.1 * np.arange(n) / n])
    q = Rotation.from_euler("ZYX", rpy[:, ::-1]).as_quat()[:, [3, 0, 1, 2]]  # -> w, x, y, z
    for i in range(n):
        if new_schema:
            w.data("manual_control_setpoint", timestamp=int(t[i]), roll=s[i], pitch=-s[i],
                   yaw=0.5 * s[i], throttle=s[i])
        else:
            w.data("manual_control_setpoint", timestamp=int(t[i]), x=-s[i], y=s[i],
                   z=0.5 + 0.5 * s[i], r=0.5 * s[i])
        w.data("vehicle_attitude", timestamp=int(t[i]) + 100,
               **{f"q[{k}]": float(q[i, k]) for k in range(4)})
    w.log(6, int(t[10]), "[commander] Takeoff detected")
    w.write(path)
    return {"t": t * 1e-6, "s": s, "rpy": rpy}


@pytest.mark.parametrize("new_schema", [False, True], ids=["xyzr", "roll_pitch_yaw_throttle"])
def test_synthetic_ulog_tables_euler_params_events(tmp_path, new_schema):
    truth = synthetic_ulog(tmp_path / "s.ulg", new_schema)
    log = read_ulog(tmp_path / "s.ulg")
    assert log.format == "ulg"
    va = log.messages["vehicle_attitude"]
    assert np.allclose(va.t_log, truth["t"] + 1e-4)
    assert np.allclose(va["roll"], truth["rpy"][:, 0], atol=1e-6)
    assert np.allclose(va["pitch"], truth["rpy"][:, 1], atol=1e-6)
    assert np.allclose(va["yaw"], truth["rpy"][:, 2], atol=1e-6)
    assert log.params == {"RC_MAP_ROLL": 1.0}
    assert [e.text for e in log.events if e.kind == "statustext"] == [
        "[commander] Takeoff detected"]


@pytest.mark.parametrize("new_schema", [False, True], ids=["xyzr", "roll_pitch_yaw_throttle"])
def test_both_stick_schemas_give_the_same_channels(tmp_path, new_schema):
    from mavid.channels import extract_channels

    truth = synthetic_ulog(tmp_path / "s.ulg", new_schema)
    ch = extract_channels(read_ulog(tmp_path / "s.ulg"), ["roll", "pitch", "yaw_rate",
                                                            "climb_rate"])
    roll, pitch = ch["roll"], ch["pitch"]
    t_rel = truth["t"] - truth["t"][0]  # channel times are seconds since the log's start
    s_on_grid = np.interp(roll.t, t_rel, truth["s"])
    assert np.allclose(roll.u, s_on_grid, atol=0.02)  # roll stick right = +
    assert np.allclose(pitch.u, s_on_grid, atol=0.02)  # stick back (nose up) = +
    assert np.allclose(roll.y, np.degrees(np.interp(roll.t, t_rel + 1e-4, truth["rpy"][:, 0])),
                       atol=0.05)
    # no angular velocity / position topic: a clear reason, not a crash
    assert "vehicle_local_position" in str(ch["climb_rate"])


def test_truncated_and_corrupt_ulog(tmp_path):
    synthetic_ulog(tmp_path / "s.ulg", False, n=300)
    data = (tmp_path / "s.ulg").read_bytes()
    cut = tmp_path / "cut.ulg"
    cut.write_bytes(data[: len(data) * 2 // 3 + 5])
    log = read_ulog(cut)  # partial result
    assert 100 < len(log.messages["vehicle_attitude"]) < 300
    bad = tmp_path / "header.ulg"
    bad.write_bytes(data[:16] + b"\xff" * 40 + data[56:])
    try:
        read_ulog(bad)
    except LogFormatError as exc:
        assert "header.ulg" in str(exc)
    notulog = tmp_path / "x.ulg"
    notulog.write_bytes(b"PX4 but not ULog" * 4)
    assert not is_ulog(notulog)
    with pytest.raises(LogFormatError, match="magic"):
        read_ulog(notulog)


@settings(max_examples=60, deadline=None)
@given(st.floats(-math.pi + 1e-3, math.pi - 1e-3), st.floats(-1.5, 1.5),
       st.floats(-math.pi + 1e-3, math.pi - 1e-3))
def test_quat_to_euler_matches_scipy(roll, pitch, yaw):
    q = Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_quat()[[3, 0, 1, 2]]
    r, p, y = quat_to_euler(q[None, :])
    assert np.allclose([r[0], p[0], y[0]], [roll, pitch, yaw], atol=1e-6)


@needs_refdata
def test_real_small_log_old_schema():
    log = read_ulog(SMALL)
    mcs = log.messages["manual_control_setpoint"]
    assert {"x", "y", "z", "r"} <= set(mcs.fields)
    assert len(mcs) == 33
    va = log.messages["vehicle_attitude"]
    assert len(va) == 1298 and np.all(np.abs(va["roll"]) < 0.5)
    assert log.params["RC_MAP_ROLL"] == 1.0
    assert len(log.params) == 980
    assert any(e.text == "[commander] Takeoff detected" for e in log.events)
    assert any(e.kind == "command" for e in log.events)
    assert log.vehicle_type == 22  # MAV_TYPE from vehicle_status.system_type (VTOL)


@needs_refdata
def test_real_new_schema_and_pre2018_topics():
    new = read_ulog(EVENTS)
    assert {"roll", "pitch", "yaw", "throttle"} <= set(new.messages["manual_control_setpoint"]
                                                       .fields)
    assert any(e.kind == "mode" for e in new.events)
    old = read_ulog(OLD)
    assert "control_state" in old.messages and "roll" in old.messages["control_state"].fields
    assert "yawspeed" in old.messages["vehicle_attitude"].fields
