"""Fleet summary over `mavid batch` output: per-airframe distributions of T, zeta, k per channel,
outlier vehicles by robust z-score, per-vehicle trends, plots.

A vehicle is the batch row's `vehicle` (the board's unique id where the log has one, else the
sysid, else the folder: mavid.batch.vehicle_of; `vehicle_by` regroups); an airframe group is the
vehicle type.
Each vehicle's value for a channel is the median over its logs (pre-drop phase when the log has
a drop, so a payload release does not blur the comparison). Outliers: |z| > 3.5 with
z = 0.6745 (x - median) / MAD over the vehicles of the group (Iglewicz & Hoaglin), with the MAD
floored at 2 % of the median so a very uniform fleet does not flag noise, and only when the
offset is also beyond 3 standard errors of the vehicle's own median (its log-to-log scatter).
"""

from __future__ import annotations

import base64
import io
import json
import math
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mavid.errors import MavidError

Z_LIMIT = 3.5
MIN_LOGS = 2
MIN_TRUSTED = 0.5  # share of a vehicle's fits of a channel that must be trustworthy
MAD_FLOOR = 0.02
PARAMS = ("T", "zeta", "k")


@dataclass
class VehicleStat:
    vehicle: str
    airframe: str
    channel: str
    n_logs: int
    values: dict[str, float]
    se: dict[str, float] = field(default_factory=dict)  # within-vehicle standard error
    z: dict[str, float] = field(default_factory=dict)
    trend: dict[str, float] = field(default_factory=dict)  # relative change per log
    offset: dict[str, float] = field(default_factory=dict)  # value - group median
    trusted: float = 1.0  # share of this vehicle's fits of the channel that were trustworthy

    @property
    def outlier(self) -> list[str]:
        """Parameters far from the fleet (|z| > 3.5) by more than this vehicle's own scatter
        explains (3 standard errors of its median): a channel whose fits wander from log to
        log is not called an outlier on a few lucky numbers."""
        return [p for p, z in self.z.items()
                if math.isfinite(z) and abs(z) > Z_LIMIT and self.n_logs >= MIN_LOGS
                and self.trusted >= MIN_TRUSTED
                and abs(self.offset.get(p, 0.0)) > 3.0 * self.se.get(p, math.inf)]


@dataclass
class FleetReport:
    n_logs: int
    n_errors: int
    errors: list[tuple[str, str]]
    stats: list[VehicleStat]
    groups: dict[tuple[str, str], dict[str, tuple[float, float]]]  # (airframe, ch) -> median/MAD

    def outliers(self) -> list[VehicleStat]:
        return [s for s in self.stats if s.outlier]

    def to_dict(self) -> dict:
        def f(x):
            return None if x is None or not math.isfinite(x) else x

        return {
            "n_logs": self.n_logs, "n_errors": self.n_errors,
            "errors": [{"file": a, "error": b} for a, b in self.errors],
            "groups": [{"airframe": a, "channel": c,
                        **{p: {"median": f(m), "mad": f(d)} for p, (m, d) in v.items()}}
                       for (a, c), v in sorted(self.groups.items())],
            "vehicles": [{"vehicle": s.vehicle, "airframe": s.airframe, "channel": s.channel,
                          "n_logs": s.n_logs, **{p: f(v) for p, v in s.values.items()},
                          "z": {p: f(v) for p, v in s.z.items()},
                          "trend_per_log": {p: f(v) for p, v in s.trend.items()},
                          "outlier": s.outlier} for s in self.stats],
        }


def load_rows(path: str) -> list[dict]:
    p = Path(path)
    if not p.exists():
        raise MavidError(f"{path}: no such batch output")
    jsonl = p if p.suffix in (".jsonl", ".json") else p.with_suffix(".jsonl")
    if not jsonl.exists():
        raise MavidError(f"{path}: expected the .jsonl written by `mavid batch`")
    rows = []
    for i, line in enumerate(jsonl.read_text().splitlines(), 1):
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            raise MavidError(f"{jsonl}:{i}: not a JSON line") from None
    return rows


def _vehicle(r: dict, by: str | None) -> str:
    from mavid.batch import vehicle_of

    if by is None and r.get("vehicle"):
        return r["vehicle"]
    return vehicle_of(r, by or "uid")


def build(rows: list[dict], vehicle_by: str | None = None) -> FleetReport:
    """vehicle_by: None = each row's own `vehicle` column (older output: by uid), or 'uid',
    'sysid', 'folder' to regroup."""
    files = {r["file"] for r in rows}
    errors = sorted({(r["file"], r["error"]) for r in rows
                     if r.get("error") and not r.get("channel")})
    has_drop = {r["file"] for r in rows if r.get("phase") == "pre"}
    per: dict[tuple[str, str, str], list[dict]] = defaultdict(list)
    tried: dict[tuple[str, str, str], int] = defaultdict(int)
    for r in rows:
        if not r.get("channel") or r.get("phase") not in ("all", None):
            continue
        tried[(f"type {r.get('vehicle_type')}", _vehicle(r, vehicle_by), r["channel"])] += 1
    for r in rows:
        if r.get("error") or not r.get("channel") or r.get("T") is None:
            continue
        if r.get("trustworthy") is False:
            continue
        wanted = "pre" if r["file"] in has_drop else "all"
        if r.get("phase") != wanted:
            continue
        vehicle = _vehicle(r, vehicle_by)
        airframe = f"type {r.get('vehicle_type')}"
        per[(airframe, vehicle, r["channel"])].append(r)
    stats = []
    for (airframe, vehicle, ch), rs in sorted(per.items()):
        rs.sort(key=lambda r: r["file"])
        vals, se = {}, {}
        for p in PARAMS:
            x = np.array([r[p] for r in rs if r.get(p) is not None], dtype=float)
            vals[p] = float(np.median(x))
            # standard error of a median from the MAD (normal scale), n >= 2
            mad = float(np.median(np.abs(x - vals[p]))) * 1.4826
            se[p] = 1.2533 * mad / math.sqrt(x.size) if x.size > 1 else math.inf
        trend = {}
        if len(rs) >= 3:
            x = np.arange(len(rs))
            for p in PARAMS:
                y = np.array([r[p] for r in rs], dtype=float)
                slope = np.polyfit(x, y, 1)[0]
                trend[p] = float(slope / vals[p]) if vals[p] else math.nan
        share = len(rs) / max(tried[(airframe, vehicle, ch)], len(rs))
        stats.append(VehicleStat(vehicle, airframe, ch, len(rs), vals, se=se, trend=trend,
                                 trusted=share))
    groups: dict[tuple[str, str], dict[str, tuple[float, float]]] = {}
    by_group: dict[tuple[str, str], list[VehicleStat]] = defaultdict(list)
    for s in stats:
        by_group[(s.airframe, s.channel)].append(s)
    for key, ss in by_group.items():
        g = {}
        for p in PARAMS:
            x = np.array([s.values[p] for s in ss])
            med = float(np.median(x))
            mad = float(np.median(np.abs(x - med)))
            mad = max(mad, MAD_FLOOR * abs(med))
            g[p] = (med, mad)
            for s in ss:
                s.offset[p] = s.values[p] - med
                s.z[p] = 0.6745 * (s.values[p] - med) / mad if len(ss) >= 3 and mad > 0 \
                    else math.nan
        groups[key] = g
    return FleetReport(len(files), len(errors), errors, stats, groups)


def plot(report: FleetReport, path: str | None = None) -> bytes:
    """Strip plots of each channel's T and zeta by vehicle, outliers in red; PNG bytes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    chans = sorted({s.channel for s in report.stats})
    fig, axes = plt.subplots(len(chans) or 1, 2, figsize=(11, 2.4 * max(len(chans), 1)),
                             squeeze=False)
    for i, ch in enumerate(chans):
        ss = [s for s in report.stats if s.channel == ch]
        for j, p in enumerate(("T", "zeta")):
            ax = axes[i][j]
            for k, s in enumerate(ss):
                bad = p in s.outlier
                ax.plot(k, s.values[p], "o", color="tab:red" if bad else "tab:blue")
            ax.set_xticks(range(len(ss)), [s.vehicle.replace("sysid ", "") for s in ss],
                          fontsize=7)
            ax.set_ylabel(f"{ch} {p}" + (" [s]" if p == "T" else ""))
            if ss:
                med = report.groups[(ss[0].airframe, ch)][p][0]
                ax.axhline(med, color="0.6", lw=0.8)
    axes[-1][0].set_xlabel("vehicle (sysid)")
    axes[-1][1].set_xlabel("vehicle (sysid)")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    plt.close(fig)
    data = buf.getvalue()
    if path:
        Path(path).write_bytes(data)
    return data


def html(report: FleetReport, png: bytes) -> str:
    rows = "".join(
        f"<tr class='{'bad' if s.outlier else ''}'><td>{s.vehicle}</td><td>{s.airframe}</td>"
        f"<td>{s.channel}</td><td>{s.n_logs}</td>"
        + "".join(f"<td>{s.values[p]:.4g}</td><td>{s.z.get(p, math.nan):.2f}</td>"
                  for p in PARAMS)
        + f"<td>{', '.join(s.outlier)}</td></tr>" for s in report.stats)
    errs = "".join(f"<li>{f}: {e}</li>" for f, e in report.errors)
    img = base64.b64encode(png).decode()
    return (
        "<!doctype html><meta charset='utf-8'><title>mavid fleet report</title>"
        "<style>body{font-family:sans-serif}td,th{padding:2px 6px}.bad{background:#fdd}"
        "</style>"
        f"<h1>mavid fleet report</h1><p>{report.n_logs} logs, {report.n_errors} failed.</p>"
        "<table border=1 cellspacing=0><tr><th>vehicle</th><th>airframe</th><th>channel</th>"
        "<th>logs</th><th>T</th><th>z</th><th>zeta</th><th>z</th><th>k</th><th>z</th>"
        f"<th>outlier in</th></tr>{rows}</table>"
        f"<img src='data:image/png;base64,{img}'><h2>Failed logs</h2><ul>{errs}</ul>")
