"""Real-time (or sped-up) running of the simulated vehicle over its network links.

One thread does everything: integration steps paced by the wall clock (times `speedup`),
telemetry out on every link, client messages in (replies to the link they came from). The
optional tlog records both directions, stamped with the simulation clock.
"""

from __future__ import annotations

import select
import sys
import threading
import time
from pathlib import Path

from mavid.logs.tlog_write import TlogWriter
from sitl.autopilot import Autopilot
from sitl.links import TcpServer, UdpOut
from sitl.tlog import write_truth

MAX_CATCHUP = 400  # steps run at once when late; beyond that the clock is re-based


class Simulator:
    """Runs `autopilot` on `links` until `duration` [s of simulation time] or stop()."""

    def __init__(self, autopilot: Autopilot, links: list[UdpOut | TcpServer],
                 speedup: float = 1.0, tlog: str | Path | None = None,
                 duration: float | None = None, quiet: bool = True):
        if not speedup > 0:
            raise ValueError("speedup must be > 0")
        self.ap = autopilot
        self.links = links
        self.speedup = speedup
        self.tlog_path = Path(tlog) if tlog is not None else None
        self.duration = duration
        self.quiet = quiet
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.handler_errors = 0
        self.received = 0
        self.running = threading.Event()

    # -- control ------------------------------------------------------------------------------
    def start(self) -> Simulator:
        self._thread = threading.Thread(target=self.run, name="sitl", daemon=True)
        self._thread.start()
        self.running.wait(5.0)
        return self

    def stop(self, timeout: float = 5.0) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)

    def __enter__(self) -> Simulator:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    # -- loop ---------------------------------------------------------------------------------
    def _broadcast(self, packets: list[bytes], writer: TlogWriter | None) -> None:
        if not packets:
            return
        for link in self.links:
            link.send(packets)
        if writer is not None:
            writer.write_many(self.ap.time_usec(), packets)

    def run(self) -> dict:
        ap = self.ap
        writer = TlogWriter(self.tlog_path) if self.tlog_path else None
        dt = ap.dt
        end_steps = int(round(self.duration / dt)) if self.duration is not None else None
        try:
            if writer is not None:
                writer.write_many(ap.time_usec(), ap.all_param_packets())
            self.running.set()
            t0 = time.monotonic()
            n0 = ap.dyn.n
            while not self._stop.is_set():
                now = time.monotonic()
                target = n0 + int((now - t0) * self.speedup / dt)
                if end_steps is not None:
                    target = min(target, end_steps)
                if target - ap.dyn.n > MAX_CATCHUP:  # stalled (debugger, swap): do not race
                    t0, n0 = now, ap.dyn.n
                    target = n0
                while ap.dyn.n < target:
                    ap.tick()
                    if ap.log_only and writer is not None:
                        writer.write_many(ap.time_usec(), ap.log_only)
                    ap.log_only.clear()
                    self._broadcast(ap.out, writer)
                    ap.out.clear()
                if end_steps is not None and ap.dyn.n >= end_steps:
                    break
                wake = t0 + (ap.dyn.n + 1 - n0) * dt / self.speedup
                self._poll(max(0.0, wake - time.monotonic()), writer)
        finally:
            self.running.set()
            for link in self.links:
                try:
                    link.close()
                except OSError:
                    pass
            if writer is not None:
                writer.close()
        truth = ap.truth()
        if self.tlog_path is not None:
            truth["tlog"] = self.tlog_path.name
            write_truth(self.tlog_path, truth)
        return truth

    def _poll(self, timeout: float, writer: TlogWriter | None) -> None:
        socks = []
        owner = {}
        for link in self.links:
            ss = link.sockets() if isinstance(link, TcpServer) else [link.sock]
            for s in ss:
                socks.append(s)
                owner[s.fileno()] = link
        try:
            ready, _, _ = select.select(socks, [], [], timeout)
        except (OSError, ValueError):
            time.sleep(timeout)
            return
        done = set()
        for s in ready:
            link = owner.get(s.fileno())
            if link is None or id(link) in done:
                continue
            done.add(id(link))
            for rec in link.recv():
                self.received += 1
                try:
                    if writer is not None:
                        writer.write(self.ap.time_usec(), bytes(rec.msg.get_msgbuf()))
                    replies = self.ap.handle(rec.msg)
                except Exception as exc:  # noqa: BLE001 - a client must never stop the vehicle
                    self.handler_errors += 1
                    if not self.quiet:
                        print(f"sitl: ignored {rec.msg.get_type()}: {exc!r}", file=sys.stderr)
                    continue
                if replies:
                    link.send(replies, rec.peer)
                    if writer is not None:
                        writer.write_many(self.ap.time_usec(), replies)
                if self.ap.out:  # e.g. STATUSTEXT of a release: every link hears it
                    self._broadcast(self.ap.out, writer)
                    self.ap.out.clear()
