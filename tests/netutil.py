"""Loopback helpers shared by the tests that open real sockets."""

from __future__ import annotations

import socket


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that nothing is bound to right now."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def free_tcp_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on right now."""
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def stop_live(live, vehicle, timeout: float) -> tuple[str, str]:
    """Let the vehicle process finish its flight (start-up is slow on a loaded machine, so
    a fixed --duration of `mavid live` could cut the flight short), reading live's output
    all the while (a full pipe would stall its receive loop), then stop `mavid live` as a
    user does (Ctrl-C: it prints its final report) and return its (stdout, stderr)."""
    import signal
    import subprocess
    import time

    deadline = time.monotonic() + timeout
    while vehicle.poll() is None and time.monotonic() < deadline:
        try:
            return live.communicate(timeout=0.5)  # live ended on its own
        except subprocess.TimeoutExpired:
            pass  # retrying communicate loses no output
    try:
        return live.communicate(timeout=1.0)  # the last datagrams in flight
    except subprocess.TimeoutExpired:
        pass
    live.send_signal(signal.SIGINT)
    return live.communicate(timeout=60)
