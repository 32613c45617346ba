"""MAVLink links of `mavid live`: UDP, TCP and serial, never blocking, never printing.

    spec = parse_connection("tcp:127.0.0.1:5760")    # DataError: one line naming the problem
    link = open_link(spec)
    while ...:
        for msg in link.poll(0.05):                   # returns within the timeout, always
            ...
        link.send(heartbeat)                          # dropped silently while disconnected
        link.state                                    # "connected", "reconnecting: ...", ...

Why not pymavlink's mavutil connections: its TCP link print()s "EOF on TCP socket" /
"Attempting reconnect" / "[Errno 111] Connection refused sleeping" onto stdout (tearing a JSON
stream or a live table) and sleeps a second per reconnect try inside recv. Here the sockets are
non-blocking, a lost TCP peer or serial device is re-opened with a capped exponential backoff
between polls, and what happened is kept in `state` and `notes` for the caller's status line or
stderr. Framing is pymavlink's (the ardupilotmega MAVLink 2 dialect, which also reads MAVLink 1);
every UDP datagram parses on its own (a truncated or junk datagram cannot glue onto the next).

Connection strings (pymavlink's, plus MAVSDK's URL forms):
udpin:HOST:PORT (udp:HOST:PORT, udpin://HOST:PORT) listens; udpout:HOST:PORT sends to a peer;
tcp:HOST:PORT (tcpout://) connects; tcpin:HOST:PORT (tcpin://) accepts clients;
a serial device DEV[,BAUD] (/dev/ttyUSB0,57600, COM3, serial://DEV:BAUD; default 57600 baud).
"""

from __future__ import annotations

import contextlib
import errno
import os
import re
import select
import socket
import time
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mav

from mavid.errors import DataError

DEFAULT_BAUD = 57600
BACKOFF_MIN, BACKOFF_MAX = 0.1, 1.0  # s between reconnect attempts
READ_MAX = 1 << 16  # bytes per read
PEER_MEMORY = 5.0  # s a UDP peer keeps receiving our messages after its last datagram
# Bytes of kernel receive buffer asked for a UDP socket (the kernel caps it at
# net.core.rmem_max). The default 212992 B holds ~270 datagrams, a quarter second of a
# 1 kHz stream: margin for a reader thread held back by a loaded machine (mavid.live.reader).
UDP_RCVBUF = 4 << 20
USAGE = ("use udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, tcpin:HOST:PORT or a serial "
         "device such as /dev/ttyUSB0,57600")
_SCHEMES = {"udp": "udpin", "udpin": "udpin", "udpout": "udpout", "tcp": "tcp", "tcpout": "tcp",
            "tcpin": "tcpin", "serial": "serial"}


@dataclass(frozen=True)
class LinkSpec:
    """A checked connection string: kind is udpin, udpout, tcp, tcpin or serial."""

    text: str
    kind: str
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = DEFAULT_BAUD


def _bad(text: str, why: str) -> DataError:
    return DataError(f"connection {text!r}: {why}; {USAGE}")


def _port(text: str, s: str) -> int:
    try:
        p = int(s)
    except ValueError:
        raise _bad(text, f"port {s!r} is not a number") from None
    if not 0 < p < 65536:
        raise _bad(text, f"port {p} is out of range 1..65535")
    return p


def _serial(text: str, rest: str, sep: str) -> LinkSpec:
    dev, _, baud = rest.rpartition(sep) if sep in rest else (rest, "", "")
    try:
        b = int(baud) if baud else DEFAULT_BAUD
    except ValueError:
        raise _bad(text, f"baud rate {baud!r} is not a number") from None
    if b <= 0:
        raise _bad(text, f"baud rate {b} must be > 0")
    return LinkSpec(text, "serial", device=dev, baud=b)


def parse_connection(text: str) -> LinkSpec:
    """The link a connection string names, or a one-line DataError saying what is wrong."""
    s = text.strip()
    m = re.fullmatch(r"([A-Za-z][A-Za-z0-9+.-]*)(://|:)(.*)", s)
    if m and not re.fullmatch(r"[A-Za-z]", m.group(1)):  # "C:" is a drive, not a scheme
        scheme, rest = m.group(1).lower(), m.group(3)
        kind = _SCHEMES.get(scheme)
        if kind is None:
            raise _bad(text, f"unknown link type {scheme!r}")
        if kind == "serial":
            return _serial(text, rest, ":" if m.group(2) == "://" else ",")
        host, sep, port = rest.rpartition(":")
        if not sep:
            raise _bad(text, "expected HOST:PORT after the link type")
        if not host:
            raise _bad(text, "the host is empty")
        return LinkSpec(text, kind, host=host, port=_port(text, port))
    if s.startswith("/dev/") or re.fullmatch(r"(?i)COM\d+(,\d+)?", s):
        return _serial(text, s, ",")
    if os.path.isfile(s.split(",")[0]):
        raise _bad(text, "this is a file, not a link (read logs with `mavid analyze`)")
    raise _bad(text, "not a connection string")


def _parser() -> mav.MAVLink:
    p = mav.MAVLink(None, srcSystem=255, srcComponent=190)
    p.robust_parsing = True  # junk becomes MAVLink_bad_data, never an exception
    return p


def _reset(p: mav.MAVLink) -> None:
    """Forget a partial frame (a UDP datagram never continues in the next one)."""
    p.buf = bytearray()
    p.buf_index = 0
    p.expected_length = mav.HEADER_LEN_V1 + 2


class Link:
    """Common part: parsing, counters, state and notes (what a print would have said)."""

    def __init__(self, spec: LinkSpec):
        self.spec = spec
        self.parser = _parser()
        self.state = "opening"
        self.notes: list[str] = []  # for the caller's stderr/status line; caller may clear
        self.n_bytes = 0
        self.n_bad = 0  # BAD_DATA frames (junk, CRC errors, unknown ids)
        self.connected_at: float | None = None

    def _note(self, text: str) -> None:
        self.state = text
        self.notes.append(text)
        del self.notes[:-50]

    def _parse(self, data: bytes) -> list:
        self.n_bytes += len(data)
        try:
            msgs = self.parser.parse_buffer(data) or []
        except Exception:  # noqa: BLE001 - hostile bytes must never end the session
            _reset(self.parser)
            self.n_bad += 1
            return []
        out = []
        for m in msgs:
            if m is None:
                continue
            if m.get_type() == "BAD_DATA":
                self.n_bad += 1
            else:
                out.append(m)
        return out

    def pack(self, msg) -> bytes:
        return msg.pack(self.parser)

    def poll(self, timeout: float) -> list:  # pragma: no cover - interface
        raise NotImplementedError

    def send(self, msg) -> None:  # pragma: no cover - interface
        raise NotImplementedError

    def close(self) -> None:  # pragma: no cover - interface
        raise NotImplementedError


def _wait(socks: list, timeout: float) -> list:
    if not socks:
        time.sleep(max(timeout, 0.0))
        return []
    try:
        r, _, _ = select.select(socks, [], [], max(timeout, 0.0))
    except (OSError, ValueError):
        return []
    return r


def _addr(spec: LinkSpec) -> tuple[str, int]:
    try:
        info = socket.getaddrinfo(spec.host, spec.port, socket.AF_INET)
    except socket.gaierror as exc:
        raise DataError(f"connection {spec.text!r}: cannot resolve host {spec.host!r} "
                        f"({exc.strerror})") from None
    return info[0][4][:2]


class UdpLink(Link):
    """udpin (bind, answer whoever sent last) or udpout (send to HOST:PORT, read replies)."""

    def __init__(self, spec: LinkSpec):
        super().__init__(spec)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        with contextlib.suppress(OSError):
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, UDP_RCVBUF)
        addr = _addr(spec)
        self.peers: dict[tuple, float] = {}
        try:
            if spec.kind == "udpin":
                self.sock.bind(addr)
                self.state = f"listening on udp {addr[0]}:{addr[1]}"
            else:
                self.target = addr
                self.peers[addr] = float("inf")
                self.state = f"sending to udp {addr[0]}:{addr[1]}"
        except OSError as exc:
            self.sock.close()
            raise DataError(f"connection {spec.text!r}: cannot bind {addr[0]}:{addr[1]} "
                            f"({exc.strerror})") from None
        self.sock.setblocking(False)

    def poll(self, timeout: float) -> list:
        out: list = []
        if not _wait([self.sock], timeout):
            return out
        got = 0
        while got < READ_MAX:
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:  # ICMP port unreachable from an earlier send
                break
            got += len(data)
            self.peers[addr] = time.monotonic() if self.spec.kind == "udpin" else float("inf")
            out.extend(self._parse(data))
            _reset(self.parser)
        return out

    def send(self, msg) -> None:
        buf = self.pack(msg)
        now = time.monotonic()
        for addr, seen in list(self.peers.items()):
            if now - seen > PEER_MEMORY:
                del self.peers[addr]
                continue
            try:
                self.sock.sendto(buf, addr)
            except OSError:
                pass  # nobody listening: lost like a radio packet

    def close(self) -> None:
        self.sock.close()


class TcpClientLink(Link):
    """tcp:HOST:PORT, re-connected with backoff whenever the peer goes away."""

    def __init__(self, spec: LinkSpec):
        super().__init__(spec)
        self.addr = _addr(spec)
        self.sock: socket.socket | None = None
        self.connecting = False
        self.backoff = BACKOFF_MIN
        self.next_try = 0.0
        self._start_connect()

    def _start_connect(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.sock.setblocking(False)
        rc = self.sock.connect_ex(self.addr)
        if rc not in (0, errno.EINPROGRESS, errno.EWOULDBLOCK, errno.EALREADY):
            self._failed(os.strerror(rc))
            return
        self.connecting = True
        if self.state == "opening":
            self.state = f"connecting to tcp {self.addr[0]}:{self.addr[1]}"

    def _failed(self, why: str) -> None:
        if self.sock is not None:
            self.sock.close()
        self.sock = None
        self.connecting = False
        self.connected_at = None
        self._note(f"tcp {self.addr[0]}:{self.addr[1]}: {why}; retrying in {self.backoff:.1f} s")
        self.next_try = time.monotonic() + self.backoff
        self.backoff = min(2 * self.backoff, BACKOFF_MAX)
        _reset(self.parser)

    def _finish_connect(self, timeout: float) -> float:
        """Wait (at most timeout) for a pending connect; returns the time left."""
        t0 = time.monotonic()
        try:
            _, w, _ = select.select([], [self.sock], [], max(timeout, 0.0))
        except (OSError, ValueError):
            w = []
        if w:
            err = self.sock.getsockopt(socket.SOL_SOCKET, socket.SO_ERROR)
            if err:
                self._failed(os.strerror(err))
            else:
                self.connecting = False
                self.backoff = BACKOFF_MIN
                self.connected_at = time.monotonic()
                self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                self._note(f"connected to tcp {self.addr[0]}:{self.addr[1]}")
        return max(timeout - (time.monotonic() - t0), 0.0)

    def poll(self, timeout: float) -> list:
        if self.sock is None:
            wait = self.next_try - time.monotonic()
            if wait > timeout:
                time.sleep(max(timeout, 0.0))
                return []
            time.sleep(max(wait, 0.0))
            timeout -= max(wait, 0.0)
            self._start_connect()
            if self.sock is None:
                return []
        if self.connecting:
            timeout = self._finish_connect(timeout)
            if self.sock is None or self.connecting:
                return []
        if not _wait([self.sock], timeout):
            return []
        try:
            data = self.sock.recv(READ_MAX)
        except (BlockingIOError, InterruptedError):
            return []
        except OSError as exc:
            self._failed(exc.strerror or str(exc))
            return []
        if not data:
            self._failed("connection closed by the vehicle (EOF)")
            return []
        return self._parse(data)

    def send(self, msg) -> None:
        if self.sock is None or self.connecting:
            return
        try:
            self.sock.send(self.pack(msg))
        except (BlockingIOError, InterruptedError):
            pass  # a full send buffer: drop, as a radio would
        except OSError as exc:
            self._failed(exc.strerror or str(exc))

    def close(self) -> None:
        if self.sock is not None:
            self.sock.close()
            self.sock = None


class TcpServerLink(Link):
    """tcpin:HOST:PORT: accepts any number of clients, reads them all."""

    def __init__(self, spec: LinkSpec):
        super().__init__(spec)
        addr = _addr(spec)
        self.srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self.srv.bind(addr)
        except OSError as exc:
            self.srv.close()
            raise DataError(f"connection {spec.text!r}: cannot listen on {addr[0]}:{addr[1]} "
                            f"({exc.strerror})") from None
        self.srv.listen(4)
        self.srv.setblocking(False)
        self.clients: dict[socket.socket, mav.MAVLink] = {}
        self.state = f"listening on tcp {addr[0]}:{addr[1]}"

    def poll(self, timeout: float) -> list:
        out: list = []
        for s in _wait([self.srv, *self.clients], timeout):
            if s is self.srv:
                try:
                    c, peer = self.srv.accept()
                except OSError:
                    continue
                c.setblocking(False)
                self.clients[c] = _parser()
                self._note(f"tcp client {peer[0]}:{peer[1]} connected")
                continue
            try:
                data = s.recv(READ_MAX)
            except (BlockingIOError, InterruptedError):
                continue
            except OSError:
                data = b""
            if not data:
                self._note("a tcp client disconnected")
                del self.clients[s]
                s.close()
                continue
            self.parser = self.clients[s]  # one parser per client stream
            out.extend(self._parse(data))
        return out

    def send(self, msg) -> None:
        buf = self.pack(msg)
        for c in list(self.clients):
            try:
                c.send(buf)
            except OSError:
                pass

    def close(self) -> None:
        for c in self.clients:
            c.close()
        self.srv.close()


class SerialLink(Link):
    """A serial device (pyserial), re-opened with backoff when it disappears (USB unplug)."""

    def __init__(self, spec: LinkSpec):
        super().__init__(spec)
        try:
            import serial
        except ImportError:
            raise DataError(f"connection {spec.text!r}: serial links need pyserial "
                            "(pip install pyserial)") from None
        self._serial = serial
        self.port = None
        self.backoff = BACKOFF_MIN
        self.next_try = 0.0
        try:
            self.port = serial.Serial(spec.device, spec.baud, timeout=0, write_timeout=0)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise DataError(f"connection {spec.text!r}: cannot open serial device "
                            f"{spec.device}: {exc}") from None
        self.state = f"serial {spec.device} at {spec.baud} baud"

    def _failed(self, why: str) -> None:
        if self.port is not None:
            try:
                self.port.close()
            except (OSError, self._serial.SerialException):
                pass
        self.port = None
        self._note(f"serial {self.spec.device}: {why}; re-opening in {self.backoff:.1f} s")
        self.next_try = time.monotonic() + self.backoff
        self.backoff = min(2 * self.backoff, BACKOFF_MAX)
        _reset(self.parser)

    def poll(self, timeout: float) -> list:
        if self.port is None:
            wait = max(self.next_try - time.monotonic(), 0.0)
            time.sleep(min(wait, max(timeout, 0.0)))
            if wait > timeout:
                return []
            try:
                self.port = self._serial.Serial(self.spec.device, self.spec.baud, timeout=0,
                                                write_timeout=0)
            except (self._serial.SerialException, OSError, ValueError) as exc:
                self._failed(str(exc))
                return []
            self.backoff = BACKOFF_MIN
            self._note(f"serial {self.spec.device} re-opened")
            return []
        if not _wait([self.port.fileno()], timeout):
            return []
        try:
            data = self.port.read(READ_MAX)
        except (self._serial.SerialException, OSError) as exc:
            self._failed(str(exc))
            return []
        return self._parse(data) if data else []

    def send(self, msg) -> None:
        if self.port is None:
            return
        try:
            self.port.write(self.pack(msg))
        except (self._serial.SerialTimeoutException, BlockingIOError):
            pass
        except (self._serial.SerialException, OSError) as exc:
            self._failed(str(exc))

    def close(self) -> None:
        if self.port is not None:
            self.port.close()
            self.port = None


def open_link(spec: LinkSpec) -> Link:
    """Open the link (DataError with one line when the address or device cannot be used)."""
    if spec.kind in ("udpin", "udpout"):
        return UdpLink(spec)
    if spec.kind == "tcp":
        return TcpClientLink(spec)
    if spec.kind == "tcpin":
        return TcpServerLink(spec)
    return SerialLink(spec)
