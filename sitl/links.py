"""Network links of the simulated vehicle, like the real SITLs: UDP out (PX4/ArduPilot send to
127.0.0.1:14550 for ground stations and 14540 for SDKs; clients answer to the sender's address)
and a TCP server (ArduPilot SITL's 5760; any number of clients).

Every link has its own MAVLink parser, so garbage, bad CRCs or a half message on one link
cannot disturb another. Sends never block: a TCP client that does not read gets its backlog
capped and is dropped past it; UDP datagrams that do not fit are lost, as on a real link.
"""

from __future__ import annotations

import errno
import socket
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mav

MAX_READ = 65536  # bytes read per link per poll: a flood cannot starve the physics loop
DATAGRAM = 1200  # UDP payload limit: clients read datagrams into small fixed buffers
MAX_BACKLOG = 1 << 20  # unsent bytes a TCP client may owe before it is disconnected


def _parser() -> mav.MAVLink:
    p = mav.MAVLink(None)
    p.robust_parsing = True  # bad data is reported as MAVLink_bad_data, never raised
    return p


def parse(parser: mav.MAVLink, data: bytes) -> list[mav.MAVLink_message]:
    """Good messages in `data` (bad CRC, unknown ids and junk are skipped)."""
    try:
        msgs = parser.parse_buffer(data) or []
    except Exception:  # noqa: BLE001 - hostile input must never stop the vehicle
        reset(parser)
        return []
    return [m for m in msgs if m is not None and m.get_type() != "BAD_DATA"]


def reset(parser: mav.MAVLink) -> None:
    """Forget any partial message (UDP: a datagram never continues in the next one)."""
    parser.buf = bytearray()
    parser.buf_index = 0
    parser.expected_length = mav.HEADER_LEN_V1 + 2


@dataclass
class Received:
    msg: mav.MAVLink_message
    peer: object  # what to reply to: (link, address)


class UdpOut:
    """Sends to host:port from an ephemeral local port; replies come back to that port."""

    def __init__(self, host: str, port: int):
        self.target = (host, port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((host if host.startswith("127.") else "0.0.0.0", 0))
        self.sock.setblocking(False)
        self.parser = _parser()
        self.name = f"udp:{host}:{port}"

    def fileno(self) -> int:
        return self.sock.fileno()

    def send(self, packets: list[bytes], peer: object = None) -> None:
        """Whole messages in datagrams of at most DATAGRAM bytes (MAVSDK reads 2 KiB)."""
        chunk: list[bytes] = []
        size = 0
        for p in packets:
            if chunk and size + len(p) > DATAGRAM:
                self._sendto(b"".join(chunk))
                chunk, size = [], 0
            chunk.append(p)
            size += len(p)
        if chunk:
            self._sendto(b"".join(chunk))

    def _sendto(self, data: bytes) -> None:
        try:
            self.sock.sendto(data, self.target)
        except OSError:
            pass  # nobody listening (ECONNREFUSED) or buffer full: lost like a radio packet

    def recv(self) -> list[Received]:
        out: list[Received] = []
        got = 0
        while got < MAX_READ:
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                break  # ICMP port unreachable reported on the socket
            got += len(data)
            # Each datagram parses on its own: a truncated one cannot glue onto the next.
            out.extend(Received(m, None) for m in parse(self.parser, data))
            reset(self.parser)
        return out

    def close(self) -> None:
        self.sock.close()


class _TcpClient:
    def __init__(self, sock: socket.socket, addr):
        self.sock = sock
        self.addr = addr
        self.parser = _parser()
        self.backlog = bytearray()
        self.alive = True


class TcpServer:
    """Listens on host:port; every accepted client gets all telemetry."""

    def __init__(self, host: str, port: int):
        self.srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.srv.bind((host, port))
        self.srv.listen(8)
        self.srv.setblocking(False)
        self.port = self.srv.getsockname()[1]
        self.clients: list[_TcpClient] = []
        self.name = f"tcp:{host}:{self.port}"

    def fileno(self) -> int:
        return self.srv.fileno()

    def sockets(self) -> list[socket.socket]:
        return [self.srv] + [c.sock for c in self.clients]

    def _accept(self) -> None:
        while True:
            try:
                s, addr = self.srv.accept()
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            s.setblocking(False)
            s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self.clients.append(_TcpClient(s, addr))

    def _write(self, c: _TcpClient, data: bytes) -> None:
        if not c.alive:
            return
        if c.backlog:
            c.backlog += data
            data = bytes(c.backlog)
            c.backlog.clear()
        try:
            n = c.sock.send(data)
        except (BlockingIOError, InterruptedError):
            n = 0
        except OSError:
            c.alive = False
            return
        if n < len(data):
            c.backlog += data[n:]
            if len(c.backlog) > MAX_BACKLOG:
                c.alive = False

    def send(self, packets: list[bytes], peer: object = None) -> None:
        data = b"".join(packets)
        targets = [peer] if isinstance(peer, _TcpClient) else self.clients
        for c in targets:
            self._write(c, data)
        self._reap()

    def recv(self) -> list[Received]:
        self._accept()
        out: list[Received] = []
        for c in self.clients:
            got = 0
            while c.alive and got < MAX_READ:
                try:
                    data = c.sock.recv(65536)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError as exc:
                    if exc.errno not in (errno.EAGAIN, errno.EWOULDBLOCK):
                        c.alive = False
                    break
                if not data:
                    c.alive = False
                    break
                got += len(data)
                out.extend(Received(m, c) for m in parse(c.parser, data))
        self._reap()
        return out

    def _reap(self) -> None:
        dead = [c for c in self.clients if not c.alive]
        for c in dead:
            try:
                c.sock.close()
            except OSError:
                pass
            self.clients.remove(c)

    def close(self) -> None:
        for c in self.clients:
            c.sock.close()
        self.clients.clear()
        self.srv.close()
