"""MAVProxy (when installed) connects to the simulated vehicle over TCP and forwards it."""

from __future__ import annotations

import shutil
import socket
import subprocess
import sys
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from sitl.autopilot import Autopilot
from sitl.links import TcpServer
from sitl.realtime import Simulator
from sitl.scenario import resolve

MAVPROXY = shutil.which("mavproxy.py")
pytestmark = pytest.mark.skipif(MAVPROXY is None, reason="MAVProxy not installed")


def test_mavproxy_sees_vehicle_and_forwards_heartbeat(tmp_path):
    ap = Autopilot(resolve("payload-drop"), seed=2)
    tcp = TcpServer("127.0.0.1", 0)
    sim = Simulator(ap, [tcp]).start()
    out = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    out.bind(("127.0.0.1", 0))
    out.settimeout(1.0)
    proc = subprocess.Popen(
        [sys.executable, MAVPROXY, "--master", f"tcp:127.0.0.1:{tcp.port}", "--daemon",
         "--non-interactive", "--out", f"udp:127.0.0.1:{out.getsockname()[1]}",
         "--state-basedir", str(tmp_path), "--default-modules", "link,log,param,mode,cmdlong"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, cwd=tmp_path, text=True)
    try:
        parser = mav.MAVLink(None)
        hb = None
        end = time.time() + 20
        while hb is None and time.time() < end:
            try:
                data = out.recv(65535)
            except TimeoutError:
                continue
            for m in parser.parse_buffer(data) or []:
                if m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1:
                    hb = m
        assert hb is not None, "MAVProxy forwarded no heartbeat"
        assert hb.type == mav.MAV_TYPE_QUADROTOR
        # Let it fetch the parameters, then stop it and read what it reported.
        end = time.time() + 10
        while time.time() < end and not list(tmp_path.rglob("mav.parm")):
            time.sleep(0.2)
    finally:
        proc.terminate()
        text = proc.communicate(timeout=15)[0]
        sim.stop()
        out.close()
    assert "Detected vehicle 1:1" in text
    assert "ALT_HOLD" in text
    assert f"Received {len(ap.params)} parameters" in text
