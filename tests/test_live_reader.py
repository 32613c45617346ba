"""The live link's reader thread (mavid.live.reader): a busy session loses nothing from a
real UDP socket, messages keep their arrival times, the queue is bounded, notes and errors
reach the caller."""

from __future__ import annotations

import socket
import subprocess
import sys
import time

from netutil import free_tcp_port, free_udp_port
from pymavlink.dialects.v20 import ardupilotmega as mav

from mavid.live.conn import UDP_RCVBUF, open_link, parse_connection
from mavid.live.reader import ThreadedLink


def _frame(tb: int) -> bytes:
    m = mav.MAVLink_attitude_message(tb, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0)
    return m.pack(mav.MAVLink(None, srcSystem=1, srcComponent=1))


SENDER = """
import socket, sys, time
from pymavlink.dialects.v20 import ardupilotmega as mav
port, n, rate = int(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3])
enc = mav.MAVLink(None, srcSystem=1, srcComponent=1)
frames = [mav.MAVLink_attitude_message(i, 0.1, 0, 0, 0, 0, 0).pack(enc) for i in range(n)]
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
t0 = time.monotonic()
for i, f in enumerate(frames):
    while time.monotonic() < t0 + i / rate:
        time.sleep(0.0005)
    s.sendto(f, ("127.0.0.1", port))
"""


def _send(port: int, n: int, rate: float) -> subprocess.Popen:
    """A vehicle in its own process: n ATTITUDE datagrams (time_boot_ms 0..n-1) to
    127.0.0.1:port at rate [Hz]."""
    return subprocess.Popen([sys.executable, "-c", SENDER, str(port), str(n), str(rate)])


def _busy(seconds: float) -> None:
    """Python work that holds the GIL, as a drop search does."""
    t_end = time.monotonic() + seconds
    x = 0
    while time.monotonic() < t_end:
        x = (x * 31 + 7) % 1000003


def _drain(reader: ThreadedLink, n: int, limit: float = 5.0) -> list:
    got, t_end = [], time.monotonic() + limit
    while len(got) < n and time.monotonic() < t_end:
        got += reader.poll_stamped(0.05)
    return got


def test_a_busy_caller_loses_nothing_and_arrival_times_are_kept():
    port = free_udp_port()
    link = open_link(parse_connection(f"udpin:127.0.0.1:{port}"))
    n, rate = 3000, 2000.0  # 1.5 s at 2 kHz: ten times the socket buffer
    with ThreadedLink(link) as reader:
        sender = _send(port, n, rate)
        time.sleep(0.3)  # the sender's start-up
        t_busy = time.monotonic()
        _busy(2.5)  # the caller polls only after the stream has ended
        sender.wait(timeout=10)
        got = _drain(reader, n)
    link.close()
    assert [m.time_boot_ms for _, m in got] == list(range(n))
    walls = [w for w, _ in got]
    assert walls == sorted(walls)
    # stamped on arrival, while the caller was busy, not when it polled
    assert walls[0] - t_busy < 1.0 and walls[-1] - walls[0] > 1.0
    assert reader.n_overflow == 0


def test_the_queue_is_bounded_and_keeps_the_newest():
    port = free_udp_port()
    link = open_link(parse_connection(f"udpin:127.0.0.1:{port}"))
    with ThreadedLink(link, capacity=100) as reader:
        _send(port, 400, 1000.0).wait(timeout=10)
        time.sleep(0.3)
        got = _drain(reader, 100, limit=0.5)
    link.close()
    assert [m.time_boot_ms for _, m in got] == list(range(300, 400))
    assert reader.n_overflow == 300


def test_link_notes_reach_the_caller_and_sends_pass_through():
    port = free_tcp_port()
    link = open_link(parse_connection(f"tcp:127.0.0.1:{port}"))
    srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    srv.bind(("127.0.0.1", port))
    srv.listen(1)
    srv.settimeout(5.0)
    with ThreadedLink(link) as reader:
        conn, _ = srv.accept()  # the reader thread connects
        deadline = time.monotonic() + 2.0
        notes: list[str] = []
        while not any("connected" in s for s in notes) and time.monotonic() < deadline:
            notes += reader.take_notes()
            time.sleep(0.02)
        assert any("connected to tcp" in s for s in notes), notes
        hb = mav.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)
        reader.send(hb)
        conn.settimeout(2.0)
        data = conn.recv(4096)
        assert mav.MAVLink(None).parse_buffer(data)[0].get_type() == "HEARTBEAT"
        conn.sendall(b"".join(_frame(i) for i in range(5)))
        assert [m.time_boot_ms for _, m in _drain(reader, 5)] == list(range(5))
        conn.close()  # EOF: the link notes it and reconnects in the reader's thread
        deadline = time.monotonic() + 2.0
        notes = []
        while not any("EOF" in s or "reset" in s for s in notes) \
                and time.monotonic() < deadline:
            notes += reader.take_notes()
            time.sleep(0.02)
        assert any("EOF" in s or "reset" in s for s in notes), notes
    srv.close()
    link.close()


def test_a_failing_link_raises_in_the_callers_thread():
    class Broken:
        state, n_bad, notes = "broken", 0, []

        def poll(self, timeout: float) -> list:
            raise OSError("device gone")

        def send(self, msg) -> None: ...

        def close(self) -> None: ...

    with ThreadedLink(Broken()) as reader:
        try:
            reader.poll_stamped(1.0)
        except OSError as exc:
            assert "device gone" in str(exc)
        else:
            raise AssertionError("the reader thread's error was lost")


def test_a_udp_link_asks_for_a_large_receive_buffer():
    link = open_link(parse_connection(f"udpin:127.0.0.1:{free_udp_port()}"))
    try:
        got = link.sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)
    finally:
        link.close()
    try:
        with open("/proc/sys/net/core/rmem_max") as f:
            cap = int(f.read())
    except OSError:
        cap = 212992  # not Linux: at least what Linux gives by default
    assert got >= min(UDP_RCVBUF, cap)


def test_what_was_queued_when_the_loop_stops_is_still_handled():
    """A drop report holds the loop (here 1.5 s on the first message) while the stream goes
    on; the loop's time runs out meanwhile. Everything that arrived reaches the session
    before the loop returns (before, the queued rest was dropped and the final report of a
    realtime SITL flight had nothing after the drop)."""
    from mavid.live import LiveSession
    from mavid.live.loop import LoopConfig, run_loop

    class Slow(LiveSession):
        seen: list[int]

        def handle(self, msg, wall=None):
            if msg.get_type() == "ATTITUDE":
                if not self.seen:
                    _busy(1.5)
                self.seen.append(msg.time_boot_ms)
            return super().handle(msg, wall=wall)

    class Quiet:
        def event(self, ev: dict) -> None: ...

        def update(self, status: dict) -> None: ...

    port = free_udp_port()
    link = open_link(parse_connection(f"udpin:127.0.0.1:{port}"))
    sender = _send(port, 1000, 1000.0)
    session = Slow(detect=False)
    session.seen = []
    try:
        run_loop(link, session, LoopConfig(duration=1.0), Quiet())
    finally:
        sender.wait(timeout=10)
        link.close()
    # the stream had not ended when the loop's time was up; what came before is all there
    assert len(session.seen) > 500
    assert session.seen == list(range(len(session.seen)))
