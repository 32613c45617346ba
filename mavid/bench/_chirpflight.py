"""SITL flights with a SYSID-style chirp on one stick axis (a stick programme written to a
CSV beside the log), for `mavid bench frequency`, the tests and the issue-16 figures."""

from __future__ import annotations

from pathlib import Path

import numpy as np

import sitl
from mavid.frequency.chirp import chirp
from sitl.scenario import PilotSpec, resolve

CHIRP = {"magnitude": 0.3, "f_start": 0.1, "f_stop": 5.0, "t_record": 80.0,
         "t_fade_in": 2.0, "t_fade_out": 1.0, "t_const": 5.0}
START = 5.0  # [s] chirp start in the flight


def write_programme(path: Path, axis: str = "roll", rate: float = 50.0,
                    **chirp_kw) -> tuple[Path, float]:
    """Stick programme CSV with the chirp on `axis`; returns (path, flight duration [s])."""
    kw = {**CHIRP, **chirp_kw}
    dur = START + kw["t_const"] + kw["t_record"] + 5.0
    t = np.arange(0.0, dur, 1.0 / rate)
    wave, _ = chirp(t - START, **kw)
    lines = ["t,channel,value"] + [f"{ti:.4f},{axis},{v:.5f}" for ti, v in zip(t, wave,
                                                                              strict=True)]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path, dur


def record_chirp(tmp: Path, name: str = "chirp", *, axis: str = "roll", seed: int = 0,
                 lag: float = 0.0, payload_mass: float | None = None,
                 channel: str = "roll", **chirp_kw) -> tuple[Path, dict]:
    """Fly the chirp in lockstep (no payload drop) and return (tlog, truth). lag [s] adds an
    actuator pole to `channel` (a third-order plant)."""
    prog, dur = write_programme(tmp / f"{name}.csv", axis, **chirp_kw)
    sc = resolve("no-drop")
    chans = dict(sc.channels)
    if lag:
        from dataclasses import replace
        chans[channel] = replace(chans[channel], lag=lag)
    kw = {"channels": chans, "pilot": PilotSpec("programme", prog), "duration": dur,
          "drop_time": None}
    if payload_mass is not None:
        kw["payload_mass"] = payload_mass
    sc = sc.with_(**kw)
    tlog = tmp / f"{name}.tlog"
    truth = sitl.record(sc, seed=seed, path=tlog)
    return tlog, truth
