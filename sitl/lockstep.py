"""Lockstep (faster than real time) flights: no sockets, the simulation clock drives everything.

`simulate()` flies a scenario and returns the Flight (truth + sampled arrays); `record()` also
writes the .tlog a ground station would have recorded and the truth JSON beside it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mavid.errors import DataError
from sitl.autopilot import Autopilot
from sitl.scenario import AXES, CHANNELS, Scenario, resolve
from sitl.tlog import TlogWriter, write_truth


@dataclass
class Flight:
    """A simulated flight: ground truth and, at every integration step, the time t [s], the
    applied sticks per axis (-1..1, quantised to whole microseconds) and the noise-free channel
    outputs (deviations from trim; altitude above the hold point)."""

    truth: dict
    t: np.ndarray
    sticks: dict[str, np.ndarray]
    outputs: dict[str, np.ndarray]
    tlog: Path | None = None
    records: int = 0

    def channel(self, name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(t, u, y) of a channel, u the normalised stick of its axis (k includes the sign)."""
        axis = self.truth["channels"][name]["axis"]
        return self.t, self.sticks[axis], self.outputs[name]


def simulate(scenario: str | Path | Scenario | None = "payload-drop", seed: int = 0,
             path: str | Path | None = None, duration: float | None = None,
             keep_arrays: bool = True, sysid: int = 1, compid: int = 1,
             pilot: str | None = None, uid: int | None = None,
             setup: Callable[[Autopilot], None] | None = None,
             **overrides) -> Flight:
    """Fly `scenario` in lockstep; write a .tlog (and FILE.tlog.truth.json) when `path` is given.

    overrides: Scenario fields to replace (e.g. drop_time=60.0, drop_event_in_log=False).
    duration [s] defaults to the scenario's. setup(autopilot), when given, runs once before
    the first step (e.g. to replace the pilot or wrap the plant's step with a disturbance).
    """
    sc = resolve(scenario)
    if overrides:
        try:
            sc = sc.with_(**overrides)
        except TypeError as exc:
            raise DataError(f"unknown scenario override: {exc}") from None
    if duration is not None:
        if not duration > 0:
            raise DataError(f"duration must be > 0 s, got {duration}")
        sc = sc.with_(duration=float(duration))
    ap = Autopilot(sc, seed=seed, sysid=sysid, compid=compid, pilot=pilot, uid=uid)
    if setup is not None:
        setup(ap)
    n_steps = int(round(sc.duration / sc.dt))
    writer = TlogWriter(path) if path is not None else None
    if keep_arrays:
        st = np.empty((n_steps, 4))
        yo = np.empty((n_steps, len(CHANNELS)))
    sims = [ap.dyn.sims[c] for c in CHANNELS]
    try:
        if writer is not None:
            # A GCS that connects fetches the parameter list and AUTOPILOT_VERSION (the board's
            # unique id) first: the log carries them.
            writer.write_many(ap.time_usec(), ap.all_param_packets())
            writer.write_many(ap.time_usec(), [ap.m_autopilot_version().pack(ap.mav)])
        out, log_only = ap.out, ap.log_only
        tick = ap.tick
        for n in range(n_steps):
            if keep_arrays:
                yo[n] = [s.y for s in sims]
            tick()
            if keep_arrays:
                st[n] = ap.sticks
            if out or log_only:
                if writer is not None:
                    ts = int(round((ap.start_time + n * sc.dt) * 1e6))
                    if log_only:
                        writer.write_many(ts, log_only)
                    writer.write_many(ts, out)
                out.clear()
                log_only.clear()
    finally:
        if writer is not None:
            writer.close()
    truth = ap.truth()
    records = writer.records if writer is not None else 0
    if writer is not None:
        truth["tlog"] = str(Path(path).name)
        truth["tlog_records"] = records
        write_truth(path, truth)
    if keep_arrays:
        t = np.arange(n_steps) * sc.dt
        sticks = {a: st[:, i].copy() for i, a in enumerate(AXES)}
        outputs = {c: yo[:, i].copy() for i, c in enumerate(CHANNELS)}
    else:
        t = np.zeros(0)
        sticks, outputs = {}, {}
    return Flight(truth, t, sticks, outputs, Path(path) if path is not None else None, records)


def record(scenario: str | Path | Scenario | None = "payload-drop", seed: int = 0,
           path: str | Path | None = None, duration: float | None = None, **overrides) -> dict:
    """Record a lockstep flight to `path` (.tlog) and FILE.tlog.truth.json; returns the truth.

    Without `path` nothing is written (the truth is still returned).
    """
    return simulate(scenario, seed, path, duration, keep_arrays=False, **overrides).truth
