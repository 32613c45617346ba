"""The live vehicle over real sockets on loopback, driven by pymavlink's mavutil client."""

from __future__ import annotations

import math
import os
import socket
import threading
import time

import pytest
from netutil import free_udp_port  # noqa: E402
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mav

from sitl.autopilot import CAPABILITIES, Autopilot
from sitl.links import TcpServer, UdpOut
from sitl.realtime import Simulator
from sitl.scenario import resolve

M = mavutil.mavlink




class Live:
    def __init__(self, pilot="none", scenario="payload-drop", **kw):
        self.ap = Autopilot(resolve(scenario), seed=7, pilot=pilot, **kw)
        self.tcp = TcpServer("127.0.0.1", 0)
        self.udp_port = free_udp_port()
        self.udp = UdpOut("127.0.0.1", self.udp_port)
        self.sim = Simulator(self.ap, [self.tcp, self.udp]).start()

    def connect(self, source_system=255):
        c = mavutil.mavlink_connection(f"tcp:127.0.0.1:{self.tcp.port}",
                                       source_system=source_system, dialect="ardupilotmega",
                                       autoreconnect=False)
        assert c.wait_heartbeat(timeout=5) is not None
        return c

    def stop(self):
        self.sim.stop()


@pytest.fixture(scope="module")
def live():
    lv = Live()
    yield lv
    lv.stop()


@pytest.fixture(scope="module")
def conn(live):
    c = live.connect()
    yield c
    c.close()


def wait(c, mtype, timeout=3.0, cond=None):
    end = time.time() + timeout
    while time.time() < end:
        m = c.recv_match(type=mtype, blocking=True, timeout=max(0.01, end - time.time()))
        if m is not None and (cond is None or cond(m)):
            return m
    return None


def ack_for(c, command, timeout=3.0):
    return wait(c, "COMMAND_ACK", timeout, lambda m: m.command == command)


def test_heartbeat_and_telemetry_streams(conn):
    hb = wait(conn, "HEARTBEAT")
    assert hb.type == M.MAV_TYPE_QUADROTOR and hb.autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED and hb.custom_mode == 2
    assert hb.get_srcSystem() == 1 and hb.get_srcComponent() == 1
    counts = {}
    end = time.time() + 1.0
    while time.time() < end:
        m = conn.recv_match(blocking=True, timeout=0.2)
        if m is not None:
            counts[m.get_type()] = counts.get(m.get_type(), 0) + 1
    assert 35 <= counts.get("ATTITUDE", 0) <= 65
    assert 35 <= counts.get("RC_CHANNELS", 0) <= 65
    assert 16 <= counts.get("GLOBAL_POSITION_INT", 0) <= 34
    assert counts.get("LOCAL_POSITION_NED", 0) >= 18 and counts.get("VFR_HUD", 0) >= 7
    gpi = wait(conn, "GLOBAL_POSITION_INT")
    assert abs(gpi.relative_alt - 20000) < 2000  # hold point 20 m
    lpn = wait(conn, "LOCAL_POSITION_NED")
    assert lpn.z == pytest.approx(-20.0, abs=2.0)


def test_set_message_interval_and_request_message(conn):
    conn.mav.command_long_send(1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                               M.MAVLINK_MSG_ID_VFR_HUD, 20000, 0, 0, 0, 0, 0)
    assert ack_for(conn, M.MAV_CMD_SET_MESSAGE_INTERVAL).result == M.MAV_RESULT_ACCEPTED
    wait(conn, "VFR_HUD")
    n, end = 0, time.time() + 1.0
    while time.time() < end:
        if conn.recv_match(type="VFR_HUD", blocking=True, timeout=0.2) is not None:
            n += 1
    assert 35 <= n <= 65  # 50 Hz now instead of 10
    conn.mav.command_long_send(1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                               M.MAVLINK_MSG_ID_VFR_HUD, 0, 0, 0, 0, 0, 0)  # back to default
    assert ack_for(conn, M.MAV_CMD_SET_MESSAGE_INTERVAL).result == M.MAV_RESULT_ACCEPTED
    conn.mav.command_long_send(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0,
                               M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
    assert ack_for(conn, M.MAV_CMD_REQUEST_MESSAGE).result == M.MAV_RESULT_ACCEPTED
    av = wait(conn, "AUTOPILOT_VERSION")
    for cap in (M.MAV_PROTOCOL_CAPABILITY_MAVLINK2, M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT,
                M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT, M.MAV_PROTOCOL_CAPABILITY_MISSION_INT):
        assert av.capabilities & cap
    assert av.capabilities == CAPABILITIES
    conn.mav.command_int_send(1, 1, 0, M.MAV_CMD_REQUEST_MESSAGE, 0, 0,
                              M.MAVLINK_MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0, 0)
    assert ack_for(conn, M.MAV_CMD_REQUEST_MESSAGE).result == M.MAV_RESULT_ACCEPTED
    home = wait(conn, "HOME_POSITION")
    assert home.latitude == pytest.approx(473977420, abs=2)
    conn.mav.command_long_send(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, 99999, 0, 0, 0, 0, 0, 0)
    assert ack_for(conn, M.MAV_CMD_REQUEST_MESSAGE).result == M.MAV_RESULT_DENIED


def test_every_command_is_acknowledged(conn):
    for cmd in (M.MAV_CMD_NAV_TAKEOFF, M.MAV_CMD_DO_MOTOR_TEST, 31337):
        conn.mav.command_long_send(1, 1, cmd, 0, 0, 0, 0, 0, 0, 0, 0)
        assert ack_for(conn, cmd).result == M.MAV_RESULT_UNSUPPORTED
    conn.mav.command_int_send(1, 1, 0, M.MAV_CMD_DO_REPOSITION, 0, 0, 0, 0, 0, 0, 1, 1, 1)
    assert ack_for(conn, M.MAV_CMD_DO_REPOSITION).result == M.MAV_RESULT_UNSUPPORTED
    conn.mav.command_long_send(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    assert ack_for(conn, M.MAV_CMD_COMPONENT_ARM_DISARM).result == M.MAV_RESULT_ACCEPTED
    # Addressed to another vehicle: silently ignored like a real autopilot.
    conn.mav.command_long_send(42, 1, M.MAV_CMD_NAV_LAND, 0, 0, 0, 0, 0, 0, 0, 0)
    assert ack_for(conn, M.MAV_CMD_NAV_LAND, timeout=0.6) is None


def test_timesync_ping_mission(conn):
    conn.mav.timesync_send(0, 123456789)
    ts = wait(conn, "TIMESYNC", cond=lambda m: m.ts1 == 123456789)
    assert ts is not None and ts.tc1 > 0
    conn.mav.ping_send(42, 7, 0, 0)
    p = wait(conn, "PING", cond=lambda m: m.seq == 7)
    assert p.time_usec == 42 and p.target_system == 255
    conn.mav.mission_request_list_send(1, 1, 0)
    mc = wait(conn, "MISSION_COUNT")
    assert mc.count == 0 and mc.target_system == 255


def test_param_protocol(conn, live):
    conn.mav.param_request_list_send(1, 1)
    first = wait(conn, "PARAM_VALUE")
    total = first.param_count
    seen = {first.param_id}
    while len(seen) < total:
        m = wait(conn, "PARAM_VALUE", 2.0)
        assert m is not None, f"only {len(seen)} of {total} parameters"
        seen.add(m.param_id)
    assert {"SIM_PLD_MASS", "SIM_ROLL_C", "RCMAP_THROTTLE", "RC1_MAX"} <= seen
    conn.mav.param_request_read_send(1, 1, b"SIM_PLD_MASS", -1)
    pv = wait(conn, "PARAM_VALUE", cond=lambda m: m.param_id == "SIM_PLD_MASS")
    assert pv.param_value == pytest.approx(0.4)
    T0 = live.ap.dyn.current_model("pitch").zeta
    conn.mav.param_set_send(1, 1, b"SIM_PIT_C", 0.3, M.MAV_PARAM_TYPE_REAL32)
    pv = wait(conn, "PARAM_VALUE", cond=lambda m: m.param_id == "SIM_PIT_C")
    assert pv.param_value == pytest.approx(0.3)
    assert live.ap.dyn.current_model("pitch").zeta > T0  # the plant really changed
    # Refused values answer with the unchanged value.
    conn.mav.param_set_send(1, 1, b"SIM_PIT_C", float("nan"), M.MAV_PARAM_TYPE_REAL32)
    pv = wait(conn, "PARAM_VALUE", cond=lambda m: m.param_id == "SIM_PIT_C")
    assert pv.param_value == pytest.approx(0.3)
    conn.mav.param_set_send(1, 1, b"SIM_PIT_C", -5.0, M.MAV_PARAM_TYPE_REAL32)
    pv = wait(conn, "PARAM_VALUE", cond=lambda m: m.param_id == "SIM_PIT_C")
    assert pv.param_value == pytest.approx(0.3)


class Sender:
    """Sends a message at 20 Hz from a thread while the test watches the telemetry."""

    def __init__(self, fn):
        self.fn = fn
        self.stop = threading.Event()
        self.th = threading.Thread(target=self._run, daemon=True)

    def _run(self):
        while not self.stop.is_set():
            self.fn()
            time.sleep(0.05)

    def __enter__(self):
        self.th.start()
        return self

    def __exit__(self, *exc):
        self.stop.set()
        self.th.join(2)


def test_rc_override_and_manual_control_move_the_plant_then_time_out(conn):
    with Sender(lambda: conn.mav.rc_channels_override_send(1, 1, 2000, *([65535] * 7))):
        assert wait(conn, "RC_CHANNELS", cond=lambda m: m.chan1_raw == 2000) is not None
        # k = 0.5 rad per full stick: the roll settles near 0.5 rad
        assert wait(conn, "ATTITUDE", timeout=3, cond=lambda m: m.roll > 0.4) is not None
    # MANUAL_CONTROL: y = -1000 rolls left, z = 500 is mid throttle (ArduPilot mapping)
    with Sender(lambda: conn.mav.manual_control_send(1, 0, -1000, 500, 0, 0)):
        rc = wait(conn, "RC_CHANNELS", cond=lambda m: m.chan1_raw == 1000)
        assert rc is not None and rc.chan3_raw == 1500 and rc.chan2_raw == 1500
        assert wait(conn, "ATTITUDE", timeout=3, cond=lambda m: m.roll < -0.4) is not None
    # Silence: after ~1 s the vehicle falls back to the built-in pilot (none: sticks centred).
    assert wait(conn, "RC_CHANNELS", timeout=2.5, cond=lambda m: m.chan1_raw == 1500)
    assert wait(conn, "ATTITUDE", timeout=3, cond=lambda m: abs(m.roll) < 0.03) is not None


def test_hostile_input_never_crashes(live):
    c = live.connect()
    rnd = os.urandom(20000)
    # TCP: raw garbage, a bad-CRC release command, and out-of-range values.
    raw = socket.create_connection(("127.0.0.1", live.tcp.port))
    raw.sendall(rnd)
    enc = mav.MAVLink(None, srcSystem=255, srcComponent=190)
    cmd = bytearray(mav.MAVLink_command_long_message(
        1, 1, M.MAV_CMD_DO_GRIPPER, 0, 1, 0, 0, 0, 0, 0, 0).pack(enc))
    cmd[-1] ^= 0xFF  # CRC broken: must not release the payload
    raw.sendall(bytes(cmd))
    raw.sendall(b"\xfd\xff" + b"\x00" * 5)  # truncated header
    # UDP: garbage straight into the vehicle's socket.
    u = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    udp_addr = live.udp.sock.getsockname()
    for i in range(0, len(rnd), 1000):
        u.sendto(rnd[i:i + 1000], udp_addr)
    u.sendto(bytes(cmd), udp_addr)
    bad = [
        mav.MAVLink_manual_control_message(1, 32767, -32768, 32000, -32000, 0),
        mav.MAVLink_rc_channels_override_message(1, 1, *([50000] * 8), *([0] * 10)),
        mav.MAVLink_param_set_message(1, 1, b"\xff" * 16, float("inf"), 99),
        mav.MAVLink_param_request_read_message(1, 1, b"", 30000),
        mav.MAVLink_command_long_message(1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                         float("nan"), 1e30, 0, 0, 0, 0, 0),
        mav.MAVLink_command_long_message(1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                         M.MAVLINK_MSG_ID_ATTITUDE, 1, 0, 0, 0, 0, 0),
        mav.MAVLink_command_long_message(1, 1, M.MAV_CMD_DO_SET_SERVO, 0, float("nan"),
                                         float("inf"), 0, 0, 0, 0, 0),
        mav.MAVLink_command_long_message(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, -5, 0, 0, 0, 0, 0),
        mav.MAVLink_command_int_message(1, 1, 0, M.MAV_CMD_REQUEST_MESSAGE, 0, 0, 1e38, 0, 0,
                                        0, 2**31 - 1, -2**31, float("nan")),
    ]
    for m in bad:
        raw.sendall(m.pack(enc))
        u.sendto(m.pack(enc), udp_addr)
    flood = mav.MAVLink_param_request_list_message(1, 1).pack(enc)
    raw.sendall(flood * 3000)
    time.sleep(0.5)
    raw.close()
    u.close()
    # Still alive, still answering, payload still on, rates sane.
    c.mav.ping_send(99, 11, 0, 0)
    assert wait(c, "PING", cond=lambda m: m.seq == 11) is not None
    assert not live.ap.dyn.released
    assert live.sim._thread.is_alive()
    assert live.sim.handler_errors == 0
    assert all(math.isfinite(v) for v in live.ap.dyn.outputs().values())
    c.mav.command_long_send(1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                            M.MAVLINK_MSG_ID_ATTITUDE, 0, 0, 0, 0, 0, 0)
    c.close()


def test_udp_client_and_payload_release_by_servo():
    lv = Live()
    try:
        c = mavutil.mavlink_connection(f"udpin:127.0.0.1:{lv.udp_port}", source_system=255,
                                       dialect="ardupilotmega")
        assert c.wait_heartbeat(timeout=5) is not None
        c.mav.command_long_send(1, 1, M.MAV_CMD_DO_SET_SERVO, 0, 5, 1900, 0, 0, 0, 0, 0)
        assert ack_for(c, M.MAV_CMD_DO_SET_SERVO).result == M.MAV_RESULT_ACCEPTED
        assert not lv.ap.dyn.released  # servo 5 is not the release servo
        c.mav.command_long_send(1, 1, M.MAV_CMD_DO_SET_SERVO, 0, 9, 1950, 0, 0, 0, 0, 0)
        assert ack_for(c, M.MAV_CMD_DO_SET_SERVO).result == M.MAV_RESULT_ACCEPTED
        st = wait(c, "STATUSTEXT")
        assert st is not None and "Payload released" in st.text
        assert lv.ap.dyn.released
        c.close()
    finally:
        lv.stop()


def test_gripper_release_over_tcp_and_realtime_tlog(tmp_path):
    path = tmp_path / "live.tlog"
    ap = Autopilot(resolve("payload-drop"), seed=3)
    tcp = TcpServer("127.0.0.1", 0)
    sim = Simulator(ap, [tcp], tlog=path, speedup=2.0).start()
    try:
        c = mavutil.mavlink_connection(f"tcp:127.0.0.1:{tcp.port}", source_system=255,
                                       dialect="ardupilotmega")
        assert c.wait_heartbeat(timeout=5) is not None
        c.mav.command_long_send(1, 1, M.MAV_CMD_DO_GRIPPER, 0, 1, M.GRIPPER_ACTION_RELEASE,
                                0, 0, 0, 0, 0)
        assert ack_for(c, M.MAV_CMD_DO_GRIPPER).result == M.MAV_RESULT_ACCEPTED
        assert wait(c, "STATUSTEXT") is not None
        c.close()
    finally:
        sim.stop()
    truth = ap.truth()
    assert truth["drop"]["time"] is not None and "DO_GRIPPER" in truth["drop"]["source"]
    conn = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    types = set()
    while (m := conn.recv_match()) is not None:
        types.add((m.get_type(), m.get_srcSystem()))
    assert ("COMMAND_LONG", 255) in types and ("COMMAND_ACK", 1) in types
    assert ("PARAM_VALUE", 1) in types and ("ATTITUDE", 1) in types


def test_command_line_realtime_vehicle(tmp_path):
    import subprocess
    import sys

    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    udp = free_udp_port()
    tlog = tmp_path / "rt.tlog"
    proc = subprocess.Popen([sys.executable, "-m", "sitl", "--scenario", "no-drop", "--tcp",
                             str(port), "--udp-out", f"127.0.0.1:{udp}", "--duration", "4",
                             "--speedup", "2", "--realtime", "--tlog", str(tlog)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        c = None
        end = time.time() + 10
        while c is None and time.time() < end:
            try:
                c = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=255,
                                               dialect="ardupilotmega", autoreconnect=False)
            except OSError:
                time.sleep(0.1)
        assert c is not None and c.wait_heartbeat(timeout=5) is not None
        c.close()
        out, err = proc.communicate(timeout=20)
    finally:
        proc.kill()
    assert proc.returncode == 0, err
    assert "roll" in out and tlog.exists() and (tmp_path / "rt.tlog.truth.json").exists()
