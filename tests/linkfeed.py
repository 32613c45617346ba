"""Real MAVLink traffic for live-link tests: a .tlog replayed with its recorded timing, and a
crowd of other talkers on the same link (a second vehicle, a second GCS, the vehicle's camera,
junk datagrams).

    python tests/linkfeed.py replay LOG.tlog 127.0.0.1:PORT [--speed X]   # real speed: X = 1
"""

from __future__ import annotations

import argparse
import random
import socket
import threading
import time

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mav


def replay(path: str, target: tuple[str, int], speed: float = 1.0,
           stop: threading.Event | None = None) -> dict:
    """Send every recorded frame (its bytes as received, pymavlink's tlog reader) as one UDP
    datagram at its recorded arrival time / speed. Returns counts and the replay's spans [s]."""
    log = mavutil.mavlink_connection(path)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    t0_log = t0 = None
    n = late = 0
    try:
        while stop is None or not stop.is_set():
            msg = log.recv_msg()
            if msg is None:
                break
            buf = bytes(msg.get_msgbuf())
            if not buf:
                continue
            ts = msg._timestamp
            if t0_log is None:
                t0_log, t0 = ts, time.monotonic()
            due = t0 + (ts - t0_log) / speed
            wait = due - time.monotonic()
            if wait > 0:
                time.sleep(wait)
            elif wait < -0.05:
                late += 1
            sock.sendto(buf, target)
            n += 1
    finally:
        sock.close()
    span = 0.0 if t0_log is None else ts - t0_log
    return {"frames": n, "late_by_50ms": late, "log_span_s": span,
            "wall_s": 0.0 if t0 is None else time.monotonic() - t0}


class Crowd(threading.Thread):
    """Other talkers on the vehicle's link, at the rates a shared channel would carry them:

    * system 2 (a second vehicle): HEARTBEAT, ATTITUDE; a "Payload released" STATUSTEXT and an
      accepted DO_GRIPPER COMMAND_ACK every `release_every` s;
    * system 254 (a second GCS): HEARTBEAT; a COMMAND_LONG DO_GRIPPER release to system 7;
    * component 100 of the vehicle's system (its camera): HEARTBEAT (camera, no autopilot),
      CAMERA_SETTINGS and STORAGE_INFORMATION on its own boot clock (starting at 2 ms);
    * `junk` datagrams of random bytes, spread over `duration` s.
    """

    def __init__(self, target: tuple[str, int], duration: float, vehicle: int = 1,
                 junk: int = 1200, release_every: float = 3.0, seed: int = 0):
        super().__init__(daemon=True)
        self.target, self.duration, self.vehicle = target, duration, vehicle
        self.junk, self.release_every = junk, release_every
        self.rng = random.Random(seed)
        self.stop = threading.Event()
        self.sent: dict[str, int] = {}
        self.enc = {k: mav.MAVLink(None, srcSystem=s, srcComponent=c)
                    for k, (s, c) in {"veh2": (2, 1), "gcs2": (254, 190),
                                      "camera": (vehicle, 100)}.items()}

    def _send(self, sock: socket.socket, who: str, msg) -> None:
        sock.sendto(msg.pack(self.enc[who]), self.target)
        self.sent[who] = self.sent.get(who, 0) + 1

    def run(self) -> None:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind(("127.0.0.1", 0))
        t0 = time.monotonic()
        junk_sent, tick, next_release = 0, 0, self.release_every
        try:
            while not self.stop.is_set() and (now := time.monotonic() - t0) < self.duration:
                tick += 1
                if tick % 10 == 1:  # 1 Hz at 10 ticks/s
                    self._send(sock, "veh2", mav.MAVLink_heartbeat_message(
                        mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_PX4, 128, 0, 4, 3))
                    self._send(sock, "gcs2", mav.MAVLink_heartbeat_message(
                        mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 4, 3))
                    self._send(sock, "camera", mav.MAVLink_heartbeat_message(
                        mav.MAV_TYPE_CAMERA, mav.MAV_AUTOPILOT_INVALID, 0, 0, 4, 3))
                    self._send(sock, "camera", mav.MAVLink_storage_information_message(
                        2 + int(now * 1000), 1, 1, 1, 1000.0, 10.0, 990.0, 10.0, 10.0))
                cam_ms = 2 + int(now * 1000)  # the camera's own boot clock
                self._send(sock, "camera", mav.MAVLink_camera_settings_message(cam_ms, 1))
                self._send(sock, "veh2", mav.MAVLink_attitude_message(
                    int(500_000 + now * 1000), 0.5, -0.5, 1.0, 0.1, 0.1, 0.1))
                if now >= next_release:
                    next_release += self.release_every
                    self._send(sock, "veh2", mav.MAVLink_statustext_message(
                        mav.MAV_SEVERITY_INFO, b"Payload released", 0, 0))
                    self._send(sock, "veh2", mav.MAVLink_command_ack_message(
                        mav.MAV_CMD_DO_GRIPPER, mav.MAV_RESULT_ACCEPTED, 0, 0, 255, 190))
                    self._send(sock, "gcs2", mav.MAVLink_command_long_message(
                        7, 1, mav.MAV_CMD_DO_GRIPPER, 0, 1, mav.GRIPPER_ACTION_RELEASE,
                        0, 0, 0, 0, 0))
                due = int(self.junk * min(now / (0.9 * self.duration), 1.0))
                while junk_sent < due:
                    size = self.rng.randrange(1, 280)
                    data = bytes(self.rng.randrange(256) for _ in range(size))
                    if junk_sent % 7 == 0:  # some junk looks like the start of a frame
                        data = b"\xfd" + data
                    sock.sendto(data, self.target)
                    junk_sent += 1
                time.sleep(0.1)
            while junk_sent < self.junk:  # whatever is left, before stopping
                sock.sendto(bytes(self.rng.randrange(256) for _ in range(40)), self.target)
                junk_sent += 1
        finally:
            self.sent["junk"] = junk_sent
            sock.close()


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("replay")
    r.add_argument("log")
    r.add_argument("target", help="HOST:PORT")
    r.add_argument("--speed", type=float, default=1.0)
    a = p.parse_args()
    host, _, port = a.target.rpartition(":")
    print(replay(a.log, (host or "127.0.0.1", int(port)), a.speed))


if __name__ == "__main__":
    main()
