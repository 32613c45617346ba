"""The pieces of a real-world live link: connection strings, non-blocking links on real
sockets (UDP, TCP with outages, a serial pty through pyserial), message provenance and reboot
detection robust to stale frames."""

from __future__ import annotations

import os
import socket
import time

import pytest
from netutil import free_tcp_port, free_udp_port
from pymavlink.dialects.v20 import ardupilotmega as mav

from mavid.errors import DataError
from mavid.link_conn import open_link, parse_connection
from mavid.link_provenance import FOR_VEHICLE, IGNORED, VEHICLE, Provenance, ReleaseRule
from mavid.link_reboot import REBOOT, STALE, RebootDetector


def frame(m, sysid: int = 1, compid: int = 1) -> bytes:
    return m.pack(mav.MAVLink(None, srcSystem=sysid, srcComponent=compid))


def parsed(m, sysid: int = 1, compid: int = 1):
    return mav.MAVLink(None).parse_char(frame(m, sysid, compid))


def hb(typ=mav.MAV_TYPE_QUADROTOR, autopilot=mav.MAV_AUTOPILOT_ARDUPILOTMEGA, status=4):
    return mav.MAVLink_heartbeat_message(typ, autopilot, 0, 0, status, 3)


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
        assert time.monotonic() - t_listen < 2.5  # backoff is capped at 2 s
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
