"""The pieces of a real-world live link: connection strings, non-blocking links on real
sockets (UDP, TCP with outages, a serial pty through pyserial), message provenance and reboot
detection robust to stale frames."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time

import pytest
from netutil import free_tcp_port, free_udp_port
from pymavlink.dialects.v20 import ardupilotmega as mav

from mavid.errors import DataError
from mavid.live.conn import open_link, parse_connection
from mavid.live.provenance import FOR_VEHICLE, IGNORED, VEHICLE, Provenance, ReleaseRule
from mavid.live.reboot import REBOOT, STALE, RebootDetector


def frame(m, sysid: int = 1, compid: int = 1) -> bytes:
    return m.pack(mav.MAVLink(None, srcSystem=sysid, srcComponent=compid))


def parsed(m, sysid: int = 1, compid: int = 1):
    return mav.MAVLink(None).parse_char(frame(m, sysid, compid))


def hb(typ=mav.MAV_TYPE_QUADROTOR, autopilot=mav.MAV_AUTOPILOT_ARDUPILOTMEGA, status=4):
    """An armed vehicle in custom_mode 0 (ArduCopter STABILIZE: roll/pitch are angle links;
    disarmed, live would leave its samples out as analyze does)."""
    return mav.MAVLink_heartbeat_message(typ, autopilot, mav.MAV_MODE_FLAG_SAFETY_ARMED
                                         | mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 0, status, 3)


def att(tb: int):
    return mav.MAVLink_attitude_message(tb, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0)


# -- connection strings ---------------------------------------------------------------------
@pytest.mark.parametrize("text,kind,where", [
    ("udpin:0.0.0.0:14550", "udpin", ("0.0.0.0", 14550)),
    ("udp:127.0.0.1:14551", "udpin", ("127.0.0.1", 14551)),
    ("udpin://127.0.0.1:14552", "udpin", ("127.0.0.1", 14552)),
    ("udpout:127.0.0.1:14553", "udpout", ("127.0.0.1", 14553)),
    ("tcp:127.0.0.1:5760", "tcp", ("127.0.0.1", 5760)),
    ("tcpout://localhost:5761", "tcp", ("localhost", 5761)),
    ("tcpin:0.0.0.0:5762", "tcpin", ("0.0.0.0", 5762)),
])
def test_network_connection_strings(text, kind, where):
    s = parse_connection(text)
    assert (s.kind, s.host, s.port) == (kind, *where)


def test_serial_connection_strings():
    assert parse_connection("/dev/ttyUSB0,115200").baud == 115200
    s = parse_connection("/dev/ttyACM0")
    assert (s.kind, s.device, s.baud) == ("serial", "/dev/ttyACM0", 57600)
    s = parse_connection("serial:///dev/ttyS1:921600")
    assert (s.device, s.baud) == ("/dev/ttyS1", 921600)
    assert parse_connection("COM3,57600").device == "COM3"


@pytest.mark.parametrize("text,says", [
    ("nonsense://x", "unknown link type 'nonsense'"),
    ("tcp:127.0.0.1", "expected HOST:PORT"),
    ("udpin:0.0.0.0:abc", "port 'abc' is not a number"),
    ("tcp:127.0.0.1:70000", "out of range"),
    ("tcp::5760", "host is empty"),
    ("/dev/ttyUSB0,fast", "baud rate 'fast'"),
    ("hello", "not a connection string"),
])
def test_bad_connection_strings_say_what_is_wrong(text, says):
    with pytest.raises(DataError) as e:
        parse_connection(text)
    msg = str(e.value)
    assert says in msg and repr(text) in msg and "\n" not in msg


def test_a_log_file_is_not_a_link(tmp_path):
    f = tmp_path / "flight.tlog"
    f.write_bytes(b"\0" * 16)
    with pytest.raises(DataError, match="is a file, not a link"):
        parse_connection(str(f))


def test_missing_serial_device_is_one_line():
    with pytest.raises(DataError, match="cannot open serial device /dev/nonexistent-tty"):
        open_link(parse_connection("/dev/nonexistent-tty,57600"))


@pytest.mark.parametrize("conn", ["nonsense://x", "tcp:no-such-host.invalid:5760",
                                  "/dev/nonexistent-tty"])
def test_live_cli_bad_connection_one_line_no_traceback(conn):
    p = subprocess.run([sys.executable, "-m", "mavid", "live", conn, "--json", "--duration",
                        "1"], capture_output=True, text=True, timeout=60)
    assert p.returncode == 2
    assert p.stdout == ""
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in p.stderr and conn in lines[0], p.stderr


# -- links on real sockets -------------------------------------------------------------------
def test_udp_link_skips_junk_datagrams_and_answers_the_sender():
    port = free_udp_port()
    link = open_link(parse_connection(f"udpin:127.0.0.1:{port}"))
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    tx.bind(("127.0.0.1", 0))
    try:
        rng = __import__("random").Random(3)
        for i in range(50):
            tx.sendto(bytes(rng.randrange(256) for _ in range(rng.randrange(1, 300))),
                      ("127.0.0.1", port))
            # half a frame, then a whole one: the half must not glue onto the next datagram
            tx.sendto(frame(att(1000 + i))[:10], ("127.0.0.1", port))
            tx.sendto(frame(att(1000 + i)), ("127.0.0.1", port))
        got = []
        t_end = time.monotonic() + 3
        while len(got) < 50 and time.monotonic() < t_end:
            got += [m for m in link.poll(0.05) if m.get_type() == "ATTITUDE"]
        assert [m.time_boot_ms for m in got] == list(range(1000, 1050))
        assert link.n_bad > 0
        link.send(hb(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID))
        tx.settimeout(2)
        data, _ = tx.recvfrom(1000)
        assert mav.MAVLink(None).parse_char(data).get_type() == "HEARTBEAT"
    finally:
        link.close()
        tx.close()


def _poll_until(link, pred, limit: float) -> tuple[list, float]:
    """Poll with 50 ms timeouts until pred(messages) or limit [s]; returns (msgs, longest poll)."""
    got, longest, t_end = [], 0.0, time.monotonic() + limit
    while time.monotonic() < t_end and not pred(got):
        t0 = time.monotonic()
        got += link.poll(0.05)
        longest = max(longest, time.monotonic() - t0)
    return got, longest


def test_tcp_link_survives_outages_without_blocking_or_printing(capfd):
    port = free_tcp_port()
    link = open_link(parse_connection(f"tcp:127.0.0.1:{port}"))
    # nobody listening yet: refused, retried with backoff, never blocking the caller
    _, longest = _poll_until(link, lambda g: False, 0.6)
    assert longest < 0.2 and "refused" in link.state.lower()
    srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    srv.bind(("127.0.0.1", port))
    srv.listen(1)
    srv.setblocking(False)
    for _ in range(2):
        t_listen = time.monotonic()
        conn = None
        while conn is None and time.monotonic() - t_listen < 5:
            link.poll(0.05)  # the link reconnects between polls
            try:
                conn, _ = srv.accept()
            except BlockingIOError:
                pass
        assert conn is not None
        assert time.monotonic() - t_listen < 1.5  # backoff is capped at 1 s
        conn.sendall(b"".join(frame(att(i)) for i in range(20)))
        got, longest = _poll_until(link, lambda g: len(g) >= 20, 5)
        assert len(got) == 20 and longest < 0.2
        conn.close()  # the vehicle goes away: EOF
        _, longest = _poll_until(link, lambda g: False, 0.3)
        assert longest < 0.2 and any("EOF" in n or "reset" in n for n in link.notes), \
            link.notes
        link.notes.clear()
        # our sends while disconnected are dropped, not raised
        link.send(hb())
    srv.close()
    link.close()
    out, _ = capfd.readouterr()
    assert out == ""  # nothing printed (pymavlink's mavtcp would print EOF/reconnect lines)


def test_serial_link_through_pyserial_on_a_pty():
    pytest.importorskip("serial")
    master, slave = os.openpty()
    link = open_link(parse_connection(f"{os.ttyname(slave)},115200"))
    try:
        os.write(master, b"\x55junk" + b"".join(frame(att(i)) for i in range(10)))
        got, _ = _poll_until(link, lambda g: len(g) >= 10, 3)
        assert [m.time_boot_ms for m in got] == list(range(10))
        link.send(hb(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID))
        time.sleep(0.1)
        back = mav.MAVLink(None).parse_buffer(os.read(master, 1000))
        assert back and back[0].get_type() == "HEARTBEAT"
    finally:
        link.close()
        os.close(master)
        os.close(slave)


# -- provenance -------------------------------------------------------------------------------
def test_vehicle_is_the_first_autopilot_heartbeat_and_others_are_listed():
    p = Provenance()
    assert p.classify(parsed(hb(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID), 255, 190)) \
        == IGNORED
    assert p.classify(parsed(hb(mav.MAV_TYPE_CAMERA, mav.MAV_AUTOPILOT_INVALID), 1, 100)) \
        == IGNORED
    assert not p.chosen
    assert p.classify(parsed(hb(), 1, 1)) == VEHICLE
    assert (p.sysid, p.compid) == (1, 1)
    assert p.classify(parsed(hb(), 2, 1)) == IGNORED  # a second vehicle
    assert p.classify(parsed(att(5), 1, 100)) == IGNORED  # the camera
    assert p.classify(parsed(att(5), 1, 1)) == VEHICLE
    mc = mav.MAVLink_manual_control_message(1, 0, 0, 500, 0, 0)
    assert p.classify(parsed(mc, 255, 190)) == FOR_VEHICLE
    assert p.classify(parsed(mc, 254, 190)) == IGNORED  # a second pilot: first sender wins
    mc7 = mav.MAVLink_manual_control_message(7, 0, 0, 500, 0, 0)
    assert p.classify(parsed(mc7, 255, 190)) == IGNORED  # aimed at another system
    others = {(o["sysid"], o["compid"]): o for o in p.others()}
    assert others[(1, 100)]["role"] == "camera" and others[(1, 100)]["ignored"] == 2
    assert others[(2, 1)]["role"].startswith("other autopilot")
    assert "vehicle 1/1" in p.summary()


def test_requested_sysid_waits_for_its_heartbeat():
    p = Provenance(sysid=3)
    assert p.classify(parsed(hb(), 1, 1)) == IGNORED
    assert p.classify(parsed(att(1), 3, 1)) == IGNORED  # no heartbeat of system 3 yet
    assert p.classify(parsed(hb(), 3, 1)) == VEHICLE and p.compid == 1


def _release_run(msgs):
    p, rule, out = Provenance(), ReleaseRule(), []
    t = 10.0
    for m, s, c in [(hb(), 1, 1), *msgs]:
        t += 0.1
        msg = parsed(m, s, c)
        rel = rule.feed(p.classify(msg), msg, t)
        if rel is not None:
            out.append(rel)
    return out


def _gripper(target: int):
    return mav.MAVLink_command_long_message(target, 1, mav.MAV_CMD_DO_GRIPPER, 0, 1,
                                            mav.GRIPPER_ACTION_RELEASE, 0, 0, 0, 0, 0)


def _ack(result: int):
    return mav.MAVLink_command_ack_message(mav.MAV_CMD_DO_GRIPPER, result, 0, 0, 255, 190)


def _text(s: str):
    return mav.MAVLink_statustext_message(6, s.encode(), 0, 0)


def test_only_the_vehicle_confirms_a_release():
    # someone else's release: a second vehicle announces and acks, a second GCS commands sysid 7
    assert _release_run([(_text("Payload released"), 2, 1), (_ack(0), 2, 1),
                         (_gripper(7), 254, 190), (_text("Payload released"), 1, 100),
                         (_gripper(1), 255, 190)]) == []  # a command alone is not a release
    # the vehicle rejects it
    assert _release_run([(_gripper(1), 255, 190), (_ack(mav.MAV_RESULT_DENIED), 1, 1),
                         (_text("Payload released"), 2, 1)]) == []
    # accepted: dated by the command it answers
    rel = _release_run([(_gripper(1), 255, 190), (_ack(0), 1, 1)])
    assert len(rel) == 1 and abs(rel[0].t - 10.2) < 1e-9 and "accepted" in rel[0].detail
    # announced by the vehicle without a command on this link
    rel = _release_run([(_text("Payload released"), 1, 1)])
    assert len(rel) == 1 and abs(rel[0].t - 10.2) < 1e-9 and "STATUSTEXT" in rel[0].detail


# -- reboots ----------------------------------------------------------------------------------
def _clock_run(frames):
    rd, out = RebootDetector(), []
    for key, t, wall in frames:
        out.append(rd.feed(key, t, wall))
    return out


def test_stale_frames_and_other_clocks_are_no_reboot():
    a, cam = (1, 1), (1, 100)
    frames = [(a, 100 + 0.02 * i, 0.02 * i) for i in range(100)]
    frames.insert(50, (a, 100.0 + 1.0 - 1.44, 1.0))  # one stale frame 1.44 s behind
    frames[70:70] = [(a, 99.9 + 0.01 * j, 1.4) for j in range(16)]  # a queued burst
    frames[80:80] = [(cam, 2.0 + 0.02 * i, 1.5) for i in range(5)]  # the camera's own clock
    out = _clock_run(frames)
    assert REBOOT not in out and out.count(STALE) == 17


def test_a_reboot_is_confirmed_when_the_clock_stays_back():
    a = (1, 1)
    frames = [(a, 300 + 0.02 * i, 0.02 * i) for i in range(50)]
    frames += [(a, 0.02 * i, 1.0 + 0.02 * i) for i in range(50)]
    out = _clock_run(frames)
    assert out.count(REBOOT) == 1
    i = out.index(REBOOT)
    assert 50 < i <= 50 + 30  # within ~0.5 s of the first frame of the new boot
    assert all(v == "ok" for v in out[i + 1:])


def test_an_announced_boot_confirms_at_once():
    rd, a = RebootDetector(), (1, 1)
    rd.feed(a, 50.0, 0.0)
    rd.heartbeat(a, 4)
    rd.heartbeat(a, 1)  # MAV_STATE_BOOT
    assert rd.feed(a, 0.1, 0.1) == REBOOT


def test_real_logs_have_no_reboot(refdata):
    from pymavlink import mavutil

    for name in ("ardusub_log_tools__small.tlog", "uavlogviewer__vtol.tlog"):
        m = mavutil.mavlink_connection(str(refdata / name))
        rd, verdicts = RebootDetector(), []
        while (msg := m.recv_msg()) is not None:
            tb = getattr(msg, "time_boot_ms", None)
            if msg.get_type() != "BAD_DATA" and tb is not None:
                key = (msg.get_srcSystem(), msg.get_srcComponent())
                verdicts.append(rd.feed(key, tb * 1e-3, msg._timestamp))
        assert verdicts and REBOOT not in verdicts, name


# -- the session: provenance, trust, GCS sticks ---------------------------------------------
def _session_feed(s, n: int, t0: float, seed: int, stick: str = "rc", wall0: float = 0.0,
                  extra=None) -> None:
    """n samples at 50 Hz of a roll plant (T 0.25 s, zeta 0.5); the stick from the vehicle's
    RC_CHANNELS or a GCS's MANUAL_CONTROL (system 255); extra(i, tb) -> [(msg, sys, comp)]."""
    import math

    import numpy as np

    from mavid.model import SecondOrder

    rng = np.random.default_rng(seed)
    dt = 0.02
    u = np.repeat(rng.uniform(-0.3, 0.3, n // 60 + 1), 60)[:n]
    y = SecondOrder(0.25, 0.5, math.radians(25.0)).simulate(u, dt) + rng.normal(0, 2e-4, n)
    for i in range(n):
        tb = int(round((t0 + i * dt) * 1000))
        if stick == "rc":
            m = mav.MAVLink_rc_channels_message(tb, 8, int(1500 + 500 * u[i]), 1500, 1500, 1500,
                                                *([0] * 14), 255)
            msgs = [(m, 1, 1)]
        else:
            msgs = [(mav.MAVLink_manual_control_message(1, 0, int(1000 * u[i]), 500, 0, 0),
                     255, 190)]
        msgs.append((mav.MAVLink_attitude_message(tb, float(y[i]), 0.0, 0.0, 0, 0, 0), 1, 1))
        if extra is not None:
            msgs += extra(i, tb)
        for m, sysid, compid in msgs:
            s.handle(parsed(m, sysid, compid), wall=wall0 + i * dt)


def test_session_ignores_other_talkers_and_tracks_the_gcs_joystick():
    from mavid.live import LiveSession

    def crowd(i: int, tb: int):
        out = [(mav.MAVLink_storage_information_message(2 + i, 1, 1, 1, 0, 0, 0, 0, 0), 1, 100),
               (mav.MAVLink_attitude_message(2 + 20 * i, 1.0, 1.0, 0, 0, 0, 0), 1, 100),
               (mav.MAVLink_manual_control_message(1, 900, -900, 0, 900, 0), 254, 190),
               (mav.MAVLink_manual_control_message(7, 0, 900, 500, 0, 0), 255, 190)]
        if i % 100 == 50:
            out += [(_text("Payload released"), 2, 1), (_ack(0), 2, 1), (_gripper(7), 254, 190),
                    (hb(), 2, 1)]
        return out

    s = LiveSession()
    s.handle(parsed(hb(), 1, 1), wall=0.0)
    _session_feed(s, 2000, 100.0, 1, stick="manual", extra=crowd)
    assert s.drop_t is None and s.n_reboots == 0
    roll = {r["name"]: r for r in s.rows()}["roll"]
    assert roll["stick"] == "MANUAL_CONTROL.y" and roll["state"] == "tracking"
    assert abs(roll["T"] - 0.25) < 0.03 and roll["trustworthy"]
    others = {(o["sysid"], o["compid"]): o for o in s.prov.others()}
    assert others[(1, 100)]["used"] == 0 and others[(2, 1)]["used"] == 0
    assert others[(254, 190)]["used"] == 0 and others[(255, 190)]["used"] == 2000
    assert s.final_report()["drops"] == []


def test_session_release_confirmed_by_the_vehicle_and_reboot_event():
    from mavid.live import LiveSession

    def release(i: int, tb: int):
        if i == 1000:
            return [(_gripper(1), 255, 190)]
        if i == 1003:
            return [(_ack(0), 1, 1)]
        return []

    s = LiveSession()
    s.handle(parsed(hb(), 1, 1), wall=0.0)
    _session_feed(s, 2000, 10.0, 2, extra=release)
    assert abs(s.drop_t - (10.0 + 1000 * 0.02)) < 0.03
    assert "accepted by the vehicle" in s.drop_detail
    events = []
    for i in range(50):  # a reboot: the clock restarts and stays back
        events += s.handle(parsed(att(100 + 20 * i), 1, 1), wall=100.0 + 0.02 * i)
    assert [e["event"] for e in events] == ["reboot"]
    assert len(s.final_report()["drops"]) == 1  # the first boot's report is kept


def test_live_trust_rules_match_analyze():
    """The issue's climb_rate estimate: zeta -0.066 [-0.134, 0.002] is not 'holding' quietly."""
    from mavid.identify.outcome import parameter_warnings
    from mavid.live import LiveSession
    from mavid.online import HOLDING, OnlineEstimate

    w = [m for m, bad, _ in parameter_warnings(0.5, -0.066, 1.0, (0.45, 0.55), (-0.134, 0.002),
                                            (0.9, 1.1), 0.02) if bad]
    assert len(w) == 2 and "negative damping" in w[0] and "wider than the estimate" in w[1]
    s = LiveSession()
    s.handle(parsed(hb(), 1, 1), wall=0.0)
    _session_feed(s, 600, 10.0, 3)
    st = s.channels["roll"]
    st.est.estimate = lambda: OnlineEstimate(22.0, HOLDING, 0.5, -0.066, 1.0, 0.0, (0.45, 0.55),
                                             (-0.134, 0.002), (0.9, 1.1), 500.0)
    roll = {r["name"]: r for r in s.rows()}["roll"]
    assert roll["state"] == HOLDING and not roll["trustworthy"]
    assert roll["reason"].startswith("untrustworthy: negative damping")


def test_stop_on_interrupt_sets_a_flag_then_raises():
    import signal

    from mavid.live.loop import StopOnInterrupt

    before = signal.getsignal(signal.SIGINT)
    with StopOnInterrupt() as ctrl_c:
        signal.raise_signal(signal.SIGINT)
        assert ctrl_c.stop
        with pytest.raises(KeyboardInterrupt):
            signal.raise_signal(signal.SIGINT)
    assert signal.getsignal(signal.SIGINT) is before


def test_ctrl_c_ends_live_json_with_whole_lines_and_the_final_report(tmp_path):
    """A user's Ctrl-C (SIGINT) while a replayed flight streams in: `mavid live --json`
    stops between polls, every stdout line is one JSON object, the last the final report."""
    import json
    import signal
    import threading
    from pathlib import Path

    from linkfeed import replay

    demo = Path(__file__).resolve().parents[1] / "mavid-demo" / "payload-drop.tlog"
    port = free_udp_port()
    live = subprocess.Popen([sys.executable, "-m", "mavid", "live", f"udpin:127.0.0.1:{port}",
                             "--json", "--duration", "120"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    stop = threading.Event()
    feed = threading.Thread(target=replay, args=(str(demo), ("127.0.0.1", port), 8.0, stop))
    try:
        time.sleep(1.5)  # listening
        feed.start()
        time.sleep(4.0)
        live.send_signal(signal.SIGINT)
        out, err = live.communicate(timeout=60)
    finally:
        stop.set()
        if feed.is_alive():
            feed.join(timeout=10)
        if live.poll() is None:
            live.kill()
    assert live.returncode == 0, err[-2000:]
    lines = [json.loads(s) for s in out.splitlines() if s.strip()]
    assert lines[-1]["event"] == "final" and lines[-1]["messages"] > 100
    assert sum("event" not in x for x in lines) >= 3  # updates came while it ran
