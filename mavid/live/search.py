"""One offline drop search of a live session, apart from the session so that it can run in
a worker thread (mavid.live.session: LiveSession(background=True), as `mavid live` runs it).
"""

from __future__ import annotations

import time
from collections import deque
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass

from mavid.drop import analyse_drop, detect_drop

REFIT_MOVE = 0.1  # s the refined time must move before the shifts are fitted again


@dataclass
class Search:
    """One offline drop search (or the report at a logged release, t_event), prepared on
    the loop's thread from a snapshot of the buffers (chans: mavid.channels.Channel built and
    gated) so that run() touches nothing of the session and can run in a worker thread: a
    search takes up to seconds, and inside the receive loop it held back the link state
    ("lost" shown late) and everything that arrived meanwhile."""

    boot: int  # the session's boot generation when prepared
    chans: dict
    kw: dict  # detect_drop/analyse_drop options
    old: float | None  # the drop time when prepared [s]
    at: float  # the vehicle time when prepared [s]
    skip_near: float | None = None  # no refit when the change is within REFIT_MOVE of it
    t_event: float | None = None  # the time of a logged release: its report, no search
    seconds: float = 0.0  # preparing and running [s]

    def run(self) -> tuple[str, object]:
        """("none" | "same" | "analysed" | "report", DropAnalysis or None)."""
        tic = time.perf_counter()
        try:
            if self.t_event is not None:
                return "report", analyse_drop(None, self.chans, t_drop=self.t_event)
            det = detect_drop(self.chans, **self.kw)
            if not det.detected:
                return "none", None
            if self.skip_near is not None and abs(det.t - self.skip_near) <= REFIT_MOVE:
                return "same", None
            return "analysed", analyse_drop(None, self.chans, detection=det, **self.kw)
        finally:
            self.seconds += time.perf_counter() - tic


class Worker:
    """Searches one at a time: in a worker thread (background) or, without one, by the
    caller at once (job.run())."""

    def __init__(self, background: bool):
        self._pool = ThreadPoolExecutor(1, "mavid-search") if background else None
        self._pending: deque[tuple[Search, Future]] = deque()

    @property
    def background(self) -> bool:
        return self._pool is not None

    @property
    def busy(self) -> bool:
        return bool(self._pending)

    def submit(self, job: Search) -> None:
        assert self._pool is not None
        self._pending.append((job, self._pool.submit(job.run)))

    def finished(self, wait: bool = False) -> list[tuple[Search, tuple | Exception]]:
        """The jobs done so far (wait: all of them) with their results, or what they
        raised, in the order they were submitted."""
        out: list[tuple[Search, tuple | Exception]] = []
        while self._pending and (wait or self._pending[0][1].done()):
            job, fut = self._pending.popleft()
            try:
                out.append((job, fut.result()))
            except Exception as exc:  # noqa: BLE001 - the caller reports it
                out.append((job, exc))
        return out

    def close(self) -> None:
        """No more background work (later jobs run in the caller)."""
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None
