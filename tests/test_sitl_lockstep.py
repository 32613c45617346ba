"""Lockstep recordings: the .tlog a ground station writes, its truth file, and identification
of the recorded flight recovering that truth before and after the payload drop."""

from __future__ import annotations

import json
import socket
import struct
import subprocess
import sys
from collections import Counter

import numpy as np
import pytest
from pymavlink import mavutil

import mavid.errors as sitl_errors
import sitl
from mavid.cli import main as mavid_main
from sitl.bench import FIELDS
from sitl.tlog import truth_path


@pytest.fixture(scope="module")
def drop_log(tmp_path_factory):
    path = tmp_path_factory.mktemp("sitl") / "drop.tlog"
    truth = sitl.record("payload-drop", seed=0, path=path)
    return path, truth


def read_tlog(path):
    """(timestamps [us], messages) via pymavlink's own tlog reader."""
    conn = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    msgs = []
    while (m := conn.recv_match()) is not None:
        msgs.append(m)
    return msgs


def test_tlog_framing_and_contents(drop_log):
    path, truth = drop_log
    raw = path.read_bytes()
    # Walk the records by hand: 8-byte big-endian us stamp + one MAVLink2 frame.
    off, stamps, n = 0, [], 0
    while off < len(raw):
        (ts,) = struct.unpack(">Q", raw[off:off + 8])
        assert raw[off + 8] == 0xFD  # MAVLink 2 magic
        plen = raw[off + 9]
        off += 8 + 10 + plen + 2  # header 10, payload, crc 2 (unsigned)
        stamps.append(ts)
        n += 1
    assert off == len(raw)
    stamps = np.array(stamps)
    assert np.all(np.diff(stamps) >= 0)
    assert stamps[0] == int(truth["start_time_unix"] * 1e6)
    assert (stamps[-1] - stamps[0]) / 1e6 == pytest.approx(180.0, abs=0.05)
    msgs = read_tlog(path)
    assert len(msgs) == n == truth["tlog_records"]
    counts = Counter(m.get_type() for m in msgs)
    # Rates as documented (50 Hz attitude/RC, 25 Hz positions, 1 Hz heartbeat) over 180 s.
    assert counts["ATTITUDE"] == pytest.approx(9000, abs=2)
    assert counts["RC_CHANNELS"] == pytest.approx(9000, abs=2)
    assert counts["GLOBAL_POSITION_INT"] == pytest.approx(4500, abs=2)
    assert counts["LOCAL_POSITION_NED"] == pytest.approx(4500, abs=2)
    assert counts["HEARTBEAT"] == pytest.approx(180, abs=1)
    for t in ("SYS_STATUS", "VFR_HUD", "HOME_POSITION", "EXTENDED_SYS_STATE", "BATTERY_STATUS"):
        assert counts[t] > 0, t
    # The parameter list comes first, as a GCS fetches it on connect.
    n_params = msgs[0].param_count
    assert all(m.get_type() == "PARAM_VALUE" for m in msgs[:n_params])
    names = {m.param_id for m in msgs[:n_params]}
    assert {"SIM_PLD_MASS", "SIM_ROLL_C", "RCMAP_ROLL", "RC3_TRIM"} <= names
    # Heading stays 0 (yaw not flown), so forward velocity is LOCAL_POSITION_NED.vx.
    assert max(abs(m.yaw) for m in msgs if m.get_type() == "ATTITUDE") == 0.0
    hb = next(m for m in msgs if m.get_type() == "HEARTBEAT")
    assert hb.type == mavutil.mavlink.MAV_TYPE_QUADROTOR
    assert hb.autopilot == mavutil.mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert hb.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.get_srcSystem() == 1 and hb.get_srcComponent() == 1


def test_drop_event_in_log_and_truth(drop_log):
    path, truth = drop_log
    msgs = read_tlog(path)
    cmd = [m for m in msgs if m.get_type() == "COMMAND_LONG"]
    assert len(cmd) == 1
    assert cmd[0].get_srcSystem() == 255 and cmd[0].command == 211 and cmd[0].param2 == 0
    ack = [m for m in msgs if m.get_type() == "COMMAND_ACK"]
    assert len(ack) == 1 and ack[0].command == 211 and ack[0].result == 0
    assert ack[0].target_system == 255
    assert cmd[0]._timestamp == pytest.approx(truth["start_time_unix"] + 90.0, abs=0.01)
    assert any(m.get_type() == "STATUSTEXT" and "Payload released" in m.text for m in msgs)
    on_disk = json.loads(truth_path(path).read_text())
    assert on_disk["drop"]["time"] == pytest.approx(90.0)
    assert on_disk["scenario"] == "payload-drop" and on_disk["seed"] == 0
    for name in ("roll", "pitch"):
        b, a = on_disk["channels"][name]["before"], on_disk["channels"][name]["after"]
        assert 0.75 <= a["T"] / b["T"] <= 0.85
        assert a["zeta"] > b["zeta"]
        assert b["delay"] == a["delay"] == 0.06


def test_silent_drop_leaves_no_event(tmp_path):
    path = tmp_path / "silent.tlog"
    truth = sitl.record("silent-drop", seed=1, path=path, duration=100)
    types = Counter(m.get_type() for m in read_tlog(path))
    assert types["COMMAND_LONG"] == 0 and types["COMMAND_ACK"] == 0
    assert types["STATUSTEXT"] == 0
    assert truth["drop"]["time"] == pytest.approx(90.0)
    assert truth["drop"]["event_in_log"] is False
    # ... but the dynamics changed.
    assert truth["channels"]["roll"]["after"]["T"] < truth["channels"]["roll"]["before"]["T"]


def test_no_drop_truth_is_constant(tmp_path):
    truth = sitl.record("no-drop", seed=0, path=tmp_path / "n.tlog", duration=20)
    assert truth["drop"]["time"] is None
    assert truth["channels"]["roll"]["before"] == truth["channels"]["roll"]["after"]


def test_same_seed_same_bytes_other_seed_differs(tmp_path):
    a, b, c = (tmp_path / f"{x}.tlog" for x in "abc")
    sitl.record("payload-drop", seed=4, path=a, duration=15)
    sitl.record("payload-drop", seed=4, path=b, duration=15)
    sitl.record("payload-drop", seed=5, path=c, duration=15)
    assert a.read_bytes() == b.read_bytes()
    assert a.read_bytes() != c.read_bytes()


def test_arrays_and_log_agree():
    f = sitl.simulate("payload-drop", seed=2, duration=20)
    t, u, y = f.channel("roll")
    assert t.shape == u.shape == y.shape == (4000,)
    assert np.all(np.abs(u) <= 1.0)
    # the stick is a whole number of microseconds
    np.testing.assert_allclose(u * 500, np.round(u * 500), atol=1e-9)
    assert np.std(y) > 0.01  # the pilot really flies the roll steps in the first segment


def _channel_from_tlog(msgs, name, rc):
    mtype, fld, scale = FIELDS[name]
    out = {m.time_boot_ms: getattr(m, fld) * scale for m in msgs if m.get_type() == mtype}
    rcs = {m.time_boot_ms: m for m in msgs if m.get_type() == "RC_CHANNELS"}
    ts = sorted(set(out) & set(rcs))
    t = np.array(ts) / 1000.0
    y = np.array([out[k] for k in ts])
    u = (np.array([getattr(rcs[k], f"chan{rc}_raw") for k in ts]) - 1500) / 500.0
    return t, u, y


def test_identify_recovers_truth_before_and_after_drop(drop_log):
    identify = pytest.importorskip("mavid.identify").identify
    path, truth = drop_log
    msgs = read_tlog(path)
    segs = truth["pilot"]["segments"]
    rows = []
    for name in ("roll", "pitch", "altitude", "forward"):
        ch = truth["channels"][name]
        t, u, y = _channel_from_tlog(msgs, name, ch["rc_channel"])
        for seg in (s for s in segs if s["channel"] == name):
            key = "before" if seg["t1"] <= truth["drop"]["time"] else "after"
            res = identify(t, u, y, t0=seg["t0"], t1=seg["t1"])
            tr = ch[key]
            rows.append((name, key, tr["T"], res.T, tr["zeta"], res.zeta))
            assert res.T == pytest.approx(tr["T"], rel=0.05), (name, key)
            assert res.zeta == pytest.approx(tr["zeta"], abs=0.05), (name, key)
            assert res.k == pytest.approx(tr["k"], rel=0.05), (name, key)
            assert res.bias == pytest.approx(tr["bias"], abs=0.1), (name, key)
            assert res.delay == pytest.approx(tr["delay"], abs=0.035), (name, key)
    # The estimates see the drop: T after < T before on the attitude channels.
    by = {(r[0], r[1]): r for r in rows}
    for name in ("roll", "pitch"):
        assert by[(name, "after")][3] < 0.9 * by[(name, "before")][3]
    print("\n" + "\n".join(f"{n:8s} {k:6s} T {a:.4f} est {b:.4f}  zeta {c:.4f} est {d:.4f}"
                           for n, k, a, b, c, d in rows))


def test_python_m_sitl_and_mavid_sim_record(tmp_path, capsys):
    out = tmp_path / "cli.tlog"
    r = subprocess.run([sys.executable, "-m", "sitl", "--scenario", "no-drop", "--tlog",
                        str(out), "--duration", "5", "--seed", "3"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert "wrote" in r.stdout and out.exists() and truth_path(out).exists()
    out2 = tmp_path / "cli2.tlog"
    assert mavid_main(["sim", "--scenario", "no-drop", "--tlog", str(out2), "--duration", "5",
                       "--seed", "3"]) == 0
    assert out.read_bytes() == out2.read_bytes()
    assert mavid_main(["sim", "--scenario", "nope", "--tlog", str(out2)]) == 2
    assert "unknown scenario 'nope'" in capsys.readouterr().err
    assert mavid_main(["sim", "--tlog", str(tmp_path / "no" / "dir.tlog")]) == 2
    assert "cannot write tlog" in capsys.readouterr().err
    busy = socket.socket()
    busy.bind(("127.0.0.1", 0))
    busy.listen(1)
    try:
        assert mavid_main(["sim", "--no-udp", "--tcp", str(busy.getsockname()[1]),
                           "--duration", "1"]) == 2
        err = capsys.readouterr().err
        assert f"TCP server on 127.0.0.1:{busy.getsockname()[1]}" in err and "--tcp" in err
    finally:
        busy.close()


def test_scripted_stick_programme_drives_the_plant(tmp_path):
    prog = tmp_path / "sticks.csv"
    prog.write_text("t,channel,value\n0,roll,0\n2.0,roll,0.6\n4.0,roll,-0.3\n"
                    "1.0,throttle,0.2\n")  # rows must be in time order
    with pytest.raises(sitl_errors.DataError, match="goes backwards"):
        sitl.simulate(_prog_scenario(tmp_path, prog), duration=5)
    prog.write_text("t,channel,value\n0,roll,0\n1.0,throttle,0.2\n2.0,roll,0.6\n"
                    "4.0,roll,-0.3\n")
    f = sitl.simulate(_prog_scenario(tmp_path, prog), duration=6)
    t, u, y = f.channel("roll")
    assert np.all(u[t < 2.0] == 0.0)
    assert np.all(u[(t >= 2.0) & (t < 4.0)] == pytest.approx(0.6))
    assert np.all(u[t >= 4.0] == pytest.approx(-0.3))
    assert f.sticks["throttle"][t >= 1.0] == pytest.approx(0.2)
    # The response is the library's response to the same input.
    model = sitl.resolve("payload-drop").models("roll")[0]
    np.testing.assert_allclose(y, model.simulate(u, t[1] - t[0], u_before=0.0), atol=1e-9)


def _prog_scenario(tmp_path, prog):
    sc = tmp_path / "prog.toml"
    sc.write_text(f'duration = 10\n[pilot]\nmode = "programme"\nprogramme = "{prog.name}"\n')
    return sc
