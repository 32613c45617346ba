"""One offline drop search of a live session, apart from the session so that it can run in
a worker thread (mavid.live.session: LiveSession(background=True), as `mavid live` runs it).
"""

from __future__ import annotations

import time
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
