"""The online drop detector on lockstep SITL flights, fed exactly what `mavid live` feeds it.

    streams = live_streams("f.tlog")      # {channel: [(t, u, y) arrays per restart]}
    alarms = run_detector(streams)        # [(channel, Alarm)]

A flight (mavid.bench.detect_flights: steps / chirps / mixed sticks, calm or Dryden air, a
silent drop or none) is replayed through live's own path (mavid.live.replay: pymavlink framing,
the live extractor, the mode and airborne gate); a recording stand-in for each channel's
detector keeps the samples live would hand it. The detector under test then runs over those
samples, channel by channel, so its variants are compared on identical input and the figures
are live's (not the batch extractor's) without paying the offline confirmation per alarm.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


@dataclass
class _Recorder:
    """Stands in for a channel's OnlineChangeDetector inside LiveSession: records, never alarms."""

    t: list[float] = field(default_factory=list)
    u: list[float] = field(default_factory=list)
    y: list[float] = field(default_factory=list)

    def update(self, t: float, u: float, y: float) -> None:
        self.t.append(t)
        self.u.append(u)
        self.y.append(y)

    def reset(self) -> None:
        self.t, self.u, self.y = [], [], []


def live_streams(path) -> dict[str, list[tuple[np.ndarray, np.ndarray, np.ndarray]]]:
    """Per channel the (t [s], stick, response) samples live's session feeds its change
    detector, one triple per detector instance (a mode change or reboot starts a new one)."""
    from mavid.live.replay import tlog_messages
    from mavid.live.session import ChannelState, LiveSession

    recorders: dict[str, list[_Recorder]] = {}

    class Recording(LiveSession):
        def _search_due(self) -> bool:
            return False  # the cue alone: no offline search (it would stop the feed)

        def _new_state(self, name: str) -> ChannelState:
            st = super()._new_state(name)
            rec = _Recorder()
            recorders.setdefault(name, []).append(rec)
            st.det = rec  # type: ignore[assignment]
            return st

    session = Recording(detect=True)
    for msg in tlog_messages(path):
        session.handle(msg, wall=msg._timestamp)
    return {name: [(np.array(r.t), np.array(r.u), np.array(r.y)) for r in recs if r.t]
            for name, recs in recorders.items()}


def run_detector(streams: dict, make=None) -> list[tuple[str, object]]:
    """[(channel, Alarm)] of a fresh detector per stream (make(channel) -> detector; default
    live's own, mavid.live.session.new_detector)."""
    if make is None:
        from mavid.live.session import new_detector as make
    out = []
    for name, parts in streams.items():
        for t, u, y in parts:
            det = make(name)
            for a, b, c in zip(t.tolist(), u.tolist(), y.tolist(), strict=True):
                alarm = det.update(a, b, c)
                if alarm is not None:
                    out.append((name, alarm))
    return out


DETECTORS = ("glr", "wald")  # the previous cue (mavid.bench.online_glr), live's own


def make_detector(kind: str, name: str):
    """A fresh detector of `kind` for live's channel `name`."""
    from mavid.live.session import BANDWIDTH, new_detector

    if kind == "glr":
        from mavid.bench.online_glr import GLRConfig, GLRDetector

        return GLRDetector(GLRConfig(bandwidth=BANDWIDTH[name]))
    return new_detector(name)


def jobs(n: int, seed0: int, folder: str, airs: tuple[str, ...], drop_airs: tuple[str, ...],
         duration: float = 120.0) -> list[tuple]:
    """mavid bench detect's flights (mavid.bench.detect.jobs: the same seeds and drop times):
    drops and pick-ups in drop_airs, no-drop flights in every air."""
    from mavid.bench.detect import jobs as detect_jobs

    out = detect_jobs(n, duration, seed0, folder, tuple(dict.fromkeys(airs + drop_airs)))
    return [j for j in out if j[2] == "none" and j[1] in airs
            or j[2] != "none" and j[1] in drop_airs]


def run_flight(job: tuple) -> dict:
    """Fly one benchmark flight, replay it through live, run both detectors (worker process)."""
    import time

    from mavid.bench.detect_flights import FlightSpec, fly

    inputs, air, event, t_event, duration, seed, folder, rate = job
    spec = FlightSpec(inputs, air, event, t_event, duration, seed, rate)
    path = Path(folder) / f"online-{inputs}-{air}-{event}-{seed}.tlog"
    try:
        truth = fly(spec, path)
        streams = live_streams(path)
    finally:
        path.unlink(missing_ok=True)
        Path(str(path) + ".truth.json").unlink(missing_ok=True)
    out = {"inputs": inputs, "air": air, "event": event, "seed": seed, "duration": duration,
           "t_event": truth["event"]["time"], "samples": sum(t.size for p in streams.values()
                                                            for t, _, _ in p)}
    for kind in DETECTORS:
        tic = time.perf_counter()
        alarms = run_detector(streams, lambda name, k=kind: make_detector(k, name))
        out[kind] = {"seconds": time.perf_counter() - tic,
                     "alarms": [{"channel": c, "t": a.t_alarm, "t_change": a.t_change,
                                 "stat": a.stat, "kind": a.kind, "T_ratio": a.T_ratio}
                                for c, a in alarms]}
    return out


def real_log(path: str) -> dict:
    """Both detectors on a real log's channels (analyze's extraction; tlogs through live)."""
    from mavid.channels import extract_channels
    from mavid.errors import MavidError
    from mavid.logs import load

    name = Path(path).name
    try:
        if name.lower().endswith(".tlog"):
            streams = live_streams(path)
        else:
            chans = extract_channels(load(path))
            streams = {c: [(ch.t, ch.u, ch.y)] for c, ch in chans.items()
                       if c in _bandwidths() and getattr(ch, "t", None) is not None}
    except MavidError as exc:
        return {"file": name, "error": str(exc)}
    hours = sum(float(t[-1] - t[0]) for p in streams.values() for t, _, _ in p if t.size) / 3600
    out = {"file": name, "channel_hours": hours}
    for kind in DETECTORS:
        out[kind] = len(run_detector(streams, lambda n, k=kind: make_detector(k, n)))
    return out


def _bandwidths() -> dict:
    from mavid.live.session import BANDWIDTH

    return BANDWIDTH


def summarise(rows: list[dict]) -> dict:
    """False alarms per hour by air (alarms before the event, over the flight time before it),
    detection rate and delay on drop flights, the alarm kind on pick-ups, per detector."""
    out: dict = {"false_alarms": [], "drops": [], "pickups": []}
    for air in dict.fromkeys(r["air"] for r in rows):
        case = [r for r in rows if r["air"] == air]
        hours = sum(r["duration"] if r["t_event"] is None else r["t_event"] for r in case) / 3600
        row = {"air": air, "flights": len(case), "hours": hours}
        for kind in DETECTORS:
            n = sum(sum(r["t_event"] is None or a["t"] < r["t_event"] for a in r[kind]["alarms"])
                    for r in case)
            row[kind] = {"alarms": n, "per_hour": n / hours if hours else None}
        out["false_alarms"].append(row)
        for inputs in dict.fromkeys(r["inputs"] for r in case):
            drops = [r for r in case if r["inputs"] == inputs and r["event"] == "drop"]
            if not drops:
                continue
            row = {"inputs": inputs, "air": air, "flights": len(drops)}
            for kind in DETECTORS:
                delays = [min((a["t"] - r["t_event"] for a in r[kind]["alarms"]
                               if a["t"] >= r["t_event"]), default=None) for r in drops]
                got = [d for d in delays if d is not None]
                first = [next((a for a in r[kind]["alarms"] if a["t"] >= r["t_event"]), None)
                         for r in drops]
                row[kind] = {"detected": len(got),
                             "delay_median": float(np.median(got)) if got else None,
                             "delay_max": float(np.max(got)) if got else None,
                             "as_drop": sum(a is not None and a["kind"] == "payload drop"
                                            for a in first),
                             "early": sum(any(a["t"] < r["t_event"] for a in r[kind]["alarms"])
                                          for r in drops)}
            out["drops"].append(row)
        for r in (r for r in case if r["event"] == "pickup"):
            out["pickups"].append({"inputs": r["inputs"], "air": air, **{
                kind: [a["kind"] for a in r[kind]["alarms"] if a["t"] >= r["t_event"]][:1]
                for kind in DETECTORS}})
    return out


def _f(v, fmt: str) -> str:
    return "-" if v is None else format(v, fmt)


def tables(s: dict, real: list[dict]) -> str:
    """The summary as 80-column text: previous cue (glr) beside live's (wald)."""
    lines = ["false alarms (no-drop flights, and drop flights before the drop)",
             f"{'air':14s} {'flights':>7s} {'hours':>6s} {'glr alarms':>10s} {'glr /h':>7s}"
             f" {'wald alarms':>11s} {'wald /h':>8s}"]
    for r in s["false_alarms"]:
        g, w = r["glr"], r["wald"]
        lines.append(f"{r['air']:14s} {r['flights']:7d} {r['hours']:6.2f} {g['alarms']:10d} "
                     f"{_f(g['per_hour'], '7.1f')} {w['alarms']:11d} {_f(w['per_hour'], '8.1f')}")
    lines += ["", "silent drops: first alarm after the drop (delay s), read as a drop",
              f"{'case':20s} {'n':>3s} {'glr det':>7s} {'delay med/max':>13s} "
              f"{'wald det':>8s} {'delay med/max':>13s} {'as drop':>7s}"]
    for r in s["drops"]:
        g, w = r["glr"], r["wald"]
        lines.append(f"{r['inputs'] + ' ' + r['air']:20s} {r['flights']:3d} "
                     f"{g['detected']:7d} {_f(g['delay_median'], '.1f'):>6s}/"
                     f"{_f(g['delay_max'], '.1f'):6s} {w['detected']:8d} "
                     f"{_f(w['delay_median'], '.1f'):>6s}/{_f(w['delay_max'], '.1f'):6s} "
                     f"{w['as_drop']:7d}")
    if s["pickups"]:
        kinds = [p["wald"][0] if p["wald"] else "no alarm" for p in s["pickups"]]
        lines.append(f"pick-ups: {len(kinds)}; wald's first alarm after: "
                     + ", ".join(f"{k} {kinds.count(k)}" for k in dict.fromkeys(kinds)))
    for r in real:
        lines.append(f"real {r['file'][:44]:44s} " + (
            f"error {r['error'][:20]}" if "error" in r else
            f"{r['channel_hours']:5.2f} ch-h glr {r['glr']:3d} wald {r['wald']:3d}"))
    return "\n".join(lines)
