"""A link drained by its own thread, so that nothing the session computes starves it.

    with ThreadedLink(link) as reader:
        for wall, msg in reader.poll_stamped(0.05):   # each message with its arrival time [s]
            ...
        reader.send(heartbeat)

Why: the session's offline drop searches and reports run inside the receive loop and take
up to a few seconds. Meanwhile a UDP socket's receive buffer (about 200 kB, a few hundred
datagrams) overflowed and the kernel dropped what came next. On the realtime SITL at 4x a
search at the release left 4-7 s of vehicle time missing from the buffers, and the post-drop
fit lost the manoeuvres it needed. The thread keeps reading while the session computes.
It needs the GIL after every recvfrom (a syscall releases it), and by default Python hands
it back only after a 5 ms switch interval: against pure-Python work a 2 kHz stream then
lost 1618 of its 3000 messages. While the reader runs the
interval is SWITCH_INTERVAL (1 ms: 3000 of 3000 at 2 kHz; it costs nothing while the
reader waits on its socket, and a thread that computes has no one to switch to).
Messages keep their arrival time, so the link state ("lost" after 1.5 s of silence) and the
reboot rule see when they came, not when they were processed. The queue is bounded
(CAPACITY messages, the oldest dropped and counted in `n_overflow`), so memory stays bounded.
A lock serialises the inner link's poll() and send(): a TCP or serial link re-opens its
socket inside poll().
"""

from __future__ import annotations

import sys
import threading
import time
from collections import deque

READ_POLL = 0.02  # s per poll of the inner link (the longest a send() waits for the lock)
CAPACITY = 100_000  # messages queued at most (minutes of a telemetry stream)
SWITCH_INTERVAL = 0.001  # s: the GIL's switch interval while a reader runs


class ThreadedLink:
    """`inner` (anything with poll(timeout) -> messages, send(msg), state, n_bad, notes)
    read in a background thread; its owner closes it."""

    def __init__(self, inner, capacity: int = CAPACITY):
        self.inner = inner
        self.n_overflow = 0  # messages dropped because the queue was full
        self._queue: deque = deque(maxlen=capacity)
        self._notes: list[str] = []
        self._lock = threading.Lock()  # the inner link
        self._ready = threading.Condition()  # the queue
        self._stop = threading.Event()
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="mavid-link-reader",
                                        daemon=True)
        self._switch: float | None = None

    def __enter__(self) -> ThreadedLink:
        self._switch = sys.getswitchinterval()
        sys.setswitchinterval(min(self._switch, SWITCH_INTERVAL))
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    @property
    def state(self) -> str:
        return self.inner.state

    @property
    def n_bad(self) -> int:
        return self.inner.n_bad

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                with self._lock:
                    msgs = self.inner.poll(READ_POLL)
                    notes = self._take_inner_notes()
            except BaseException as exc:  # noqa: BLE001 - re-raised in the caller's thread
                with self._ready:
                    self._error = exc
                    self._ready.notify_all()
                return
            if not (msgs or notes):
                continue
            wall = time.monotonic()
            with self._ready:
                room = self._queue.maxlen - len(self._queue)
                self.n_overflow += max(0, len(msgs) - room)
                self._queue.extend((wall, m) for m in msgs)
                self._notes.extend(notes)
                self._ready.notify_all()

    def _take_inner_notes(self) -> list[str]:
        notes = list(self.inner.notes)
        self.inner.notes.clear()
        return notes

    def poll_stamped(self, timeout: float) -> list[tuple[float, object]]:
        """The messages received so far as (arrival wall time [s, monotonic], message),
        waiting up to timeout [s] for the first one."""
        with self._ready:
            if not self._queue and self._error is None:
                self._ready.wait(timeout)
            if self._error is not None and not self._queue:
                raise self._error
            out = list(self._queue)
            self._queue.clear()
        return out

    def drain(self) -> list[tuple[float, object]]:
        """Stop the reader and return what it queued and nobody took, as poll_stamped does
        (an error of the reader is not raised again: the caller is stopping)."""
        self.stop()
        with self._ready:
            out = list(self._queue)
            self._queue.clear()
        return out

    def take_notes(self) -> list[str]:
        """What the link would have printed since the last call."""
        with self._lock:
            inner = self._take_inner_notes()  # from a send()
        with self._ready:
            out, self._notes = self._notes + inner, []
        return out

    def send(self, msg) -> None:
        with self._lock:
            self.inner.send(msg)

    def stop(self) -> None:
        """Stop the reader (the inner link stays open)."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)
        if self._switch is not None:
            sys.setswitchinterval(self._switch)
            self._switch = None
