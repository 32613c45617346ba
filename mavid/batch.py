"""Many logs at once: discovery, one `analyze` per log on a local process pool or a Dask
cluster, one row per log x channel (x pre/post when there is a drop), written as results
arrive so an interrupted batch keeps what it finished.

Rows hold no timings or machine-dependent values, and the finished output is rewritten in a
canonical order, so the same logs give byte-identical output whatever ran them.
"""

from __future__ import annotations

import csv
import glob
import hashlib
import json
import math
import os
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path

from mavid.errors import MavidError

LOG_SUFFIXES = (".tlog", ".bin", ".ulg", ".ulog", ".txt", ".csv", ".px4log")
PARAMS = ("T", "zeta", "k", "delay", "bias")
VEHICLE_BY = ("uid", "sysid", "folder")
COLUMNS = ("file", "sha256", "vehicle", "vehicle_uid", "sysid", "vehicle_type", "format",
           "duration", "channel", "phase",
           "T", "T_lo", "T_hi", "zeta", "zeta_lo", "zeta_hi", "k", "k_lo", "k_hi", "delay",
           "bias", "fit_percent", "t_start", "t_end", "drop_t", "drop_source", "shift_T",
           "shift_zeta", "shift_k", "significant", "trustworthy", "T_upper", "trusted",
           "freq_check", "freq_share",
           "freq_points", "freq_band_lo", "freq_band_hi", "error")


def is_batch_output(path: str) -> bool:
    """A CSV that an earlier `mavid batch` wrote (its header is our columns): not a log."""
    if not path.lower().endswith(".csv"):
        return False
    try:
        with open(path, encoding="utf-8", errors="replace") as fh:
            return fh.readline().strip() == ",".join(COLUMNS)
    except OSError:
        return False


def discover(paths: Iterable[str]) -> list[str]:
    """Files named directly, found recursively in directories, or matched by globs (less the
    CSV tables an earlier batch wrote there)."""
    out: set[str] = set()
    for p in paths:
        matches = glob.glob(p, recursive=True) if any(c in p for c in "*?[") else [p]
        if not matches:
            raise MavidError(f"{p}: no such file, directory or matching glob")
        for m in matches:
            if os.path.isdir(m):
                for root, _, files in os.walk(m):
                    found = (os.path.join(root, f) for f in files
                             if f.lower().endswith(LOG_SUFFIXES))
                    out.update(q for q in found if not is_batch_output(q))
            elif os.path.exists(m):
                if m == p or not is_batch_output(m):  # named outright: the user's choice
                    out.add(m)
            else:
                raise MavidError(f"{m}: no such file")
    return sorted(out)


def sha256(path: str) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def analyze_to_dict(path: str) -> dict:
    """`mavid analyze --json` for one log (drop report included)."""
    from mavid.analysis import analyze_log

    return analyze_log(path).to_dict()


def _ci(d: dict, key: str) -> tuple[float | None, float | None]:
    ci = d.get(key) or [None, None]
    return ci[0], ci[1]


def vehicle_of(row: dict, by: str = "uid") -> str:
    """The vehicle a row belongs to: by 'uid' (the board's unique id, else the sysid, else the
    log's folder), 'sysid' (else the folder) or 'folder'."""
    if by not in VEHICLE_BY:
        raise MavidError(f"--vehicle-by must be one of {', '.join(VEHICLE_BY)}, not {by!r}")
    if by == "uid" and row.get("vehicle_uid"):
        return f"uid {row['vehicle_uid']}"
    if by in ("uid", "sysid") and row.get("sysid") is not None:
        return f"sysid {row['sysid']}"
    return f"folder {os.path.dirname(row.get('file') or '') or '.'}"


def rows_for(path: str, digest: str, report: dict) -> list[dict]:
    """One row per channel (x pre/post with a drop) from an analyze report dictionary."""
    base = {"file": path, "sha256": digest, "vehicle_uid": report.get("vehicle_uid"),
            "sysid": report.get("sysid"),
            "vehicle_type": report.get("vehicle_type"), "format": report.get("format"),
            "duration": report.get("duration")}
    drop = report.get("drop")
    by_name = {c["name"]: c for c in (drop or {}).get("channels", [])}
    rows = []
    for ch in report.get("channels", []):
        row = dict(base, channel=ch["name"], phase="all")
        if "error" in ch:
            row["error"] = ch["error"]
            rows.append(row)
            continue
        row.update(_params(ch))
        row.update(fit_percent=ch.get("fit_percent"), t_start=ch.get("t_start"),
                   t_end=ch.get("t_end"), trustworthy=ch.get("trustworthy"),
                   T_upper=ch.get("T_upper"),  # T below the sampling: blank T, this bound
                   trusted=" ".join(ch.get("trusted_parameters") or []))
        row.update(_frequency_check(ch))
        if drop:
            row.update(drop_t=drop.get("t"), drop_source=drop.get("source"))
        rows.append(row)
        dch = by_name.get(ch["name"])
        if dch:
            for phase in ("pre", "post"):
                if dch.get(phase):
                    r = dict(base, channel=ch["name"], phase=phase, drop_t=drop.get("t"),
                             drop_source=drop.get("source"),
                             significant=dch.get("significant"))
                    r.update(_params(dch[phase]))
                    shift = dch.get("shift") or {}
                    r.update(shift_T=shift.get("T"), shift_zeta=shift.get("zeta"),
                             shift_k=shift.get("k"))
                    rows.append(r)
    if not rows:
        rows.append(dict(base, channel=None, phase=None, error="no channels in the log"))
    return rows


def _frequency_check(ch: dict) -> dict:
    """The fit's frequency check (mavid.frequency.channel): freq_check True (pass) / False
    (fail) / None (inconclusive or not run), freq_share the share of coherent frequencies with
    the model inside the measured 95 % bounds, over freq_points frequencies in
    [freq_band_lo, freq_band_hi] Hz."""
    chk = (ch.get("frequency") or {}).get("check") or {}
    band = chk.get("coherent_band_hz") or [None, None]
    return {"freq_check": chk.get("passed"), "freq_share": chk.get("share_within_bounds"),
            "freq_points": chk.get("n_coherent"), "freq_band_lo": band[0],
            "freq_band_hi": band[1]}


def _params(d: dict) -> dict:
    out = {p: d.get(p) for p in PARAMS if p in d}
    for name in ("T", "zeta", "k"):
        out[f"{name}_lo"], out[f"{name}_hi"] = _ci(d, f"{name}_ci")
    return out


def process(path: str) -> list[dict]:
    """The per-log job: never raises; a failing or corrupt file becomes an error row."""
    try:
        digest = sha256(path)
    except OSError as exc:
        return [{"file": path, "error": f"cannot read: {exc.strerror}"}]
    try:
        return rows_for(path, digest, analyze_to_dict(path))
    except MavidError as exc:
        return [{"file": path, "sha256": digest, "error": str(exc)}]
    except Exception as exc:  # a bug must not stop a 10 000-log batch; the row says what
        return [{"file": path, "sha256": digest,
                 "error": f"internal error: {type(exc).__name__}: {exc}"}]


def _clean(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


@dataclass
class Output:
    """Incremental JSON-lines (+ CSV beside it, + Parquet when pyarrow is there) writer."""

    path: str

    def __post_init__(self) -> None:
        p = Path(self.path)
        self.jsonl = p if p.suffix in (".jsonl", ".json") else p.with_suffix(".jsonl")
        self.csv = self.jsonl.with_suffix(".csv")
        self.parquet = p if p.suffix == ".parquet" else None

    def done_hashes(self) -> set[str]:
        """sha256 of the files already in the output (for --resume)."""
        if not self.jsonl.exists():
            return set()
        out = set()
        for line in self.jsonl.read_text().splitlines():
            try:
                d = json.loads(line)
            except json.JSONDecodeError:
                continue  # a line cut by an interruption
            if d.get("sha256"):
                out.add(d["sha256"])
        return out

    def open(self, resume: bool) -> None:
        self.jsonl.parent.mkdir(parents=True, exist_ok=True)
        self._fh = open(self.jsonl, "a" if resume else "w", encoding="utf-8")

    def write(self, rows: list[dict]) -> None:
        for r in rows:
            self._fh.write(json.dumps({k: _clean(r.get(k)) for k in COLUMNS}) + "\n")
        self._fh.flush()

    def finish(self) -> list[dict]:
        """Rewrite in canonical order (file, channel, phase) and write the CSV/Parquet."""
        self._fh.close()
        rows = []
        for line in self.jsonl.read_text().splitlines():
            try:
                rows.append(json.loads(line))
            except json.JSONDecodeError:
                continue
        phase_order = {"all": 0, "pre": 1, "post": 2, None: 3}
        rows.sort(key=lambda r: (r["file"], r.get("channel") or "",
                                 phase_order.get(r.get("phase"), 4)))
        tmp = self.jsonl.with_suffix(".jsonl.tmp")
        with open(tmp, "w", encoding="utf-8") as fh:
            for r in rows:
                fh.write(json.dumps(r) + "\n")
        os.replace(tmp, self.jsonl)
        with open(self.csv, "w", newline="", encoding="utf-8") as fh:
            w = csv.DictWriter(fh, fieldnames=COLUMNS)
            w.writeheader()
            for r in rows:
                w.writerow({k: "" if r.get(k) is None else r.get(k) for k in COLUMNS})
        if self.parquet is not None:
            try:
                import pyarrow as pa
                import pyarrow.parquet as pq
            except ImportError as exc:
                raise MavidError("Parquet output needs pyarrow (pip install pyarrow)") from exc
            pq.write_table(pa.Table.from_pylist(rows), self.parquet)
        return rows


def run_local(paths: list[str], jobs: int) -> Iterator[list[dict]]:
    """Results as they complete, from a pool of `jobs` processes (in-process for jobs=1)."""
    if jobs <= 1:
        for p in paths:
            yield process(p)
        return
    with ProcessPoolExecutor(max_workers=jobs) as ex:
        pending: set[Future] = set()
        it = iter(paths)
        for p in it:  # bounded queue: memory stays flat for 10 000 logs
            pending.add(ex.submit(process, p))
            if len(pending) >= 4 * jobs:
                break
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for f in done:
                yield f.result()
            for p in it:
                pending.add(ex.submit(process, p))
                if len(pending) >= 4 * jobs:
                    break


def run_dask(paths: list[str], scheduler: str) -> Iterator[list[dict]]:
    """Results as they complete, from a Dask distributed cluster at `scheduler`."""
    try:
        from dask.distributed import Client, as_completed
    except ImportError as exc:
        raise MavidError("--scheduler needs dask.distributed: pip install 'mavid[dask]'") from exc
    try:
        client = Client(scheduler, timeout=10)
    except (OSError, ValueError) as exc:  # ValueError: an address dask cannot parse
        raise MavidError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from exc
    try:
        futures = client.map(process, paths, pure=False)
        for f in as_completed(futures):
            yield f.result()
    finally:
        client.close()


def run_batch(paths: list[str], out: str, *, jobs: int = 1, scheduler: str | None = None,
              resume: bool = False,
              on_result: Callable[[list[dict]], None] | None = None,
              vehicle_by: str = "uid") -> list[dict]:
    """Process `paths` into `out`; returns the final, canonically ordered rows. Each row's
    `vehicle` column names its vehicle by `vehicle_by` (see vehicle_of)."""
    vehicle_of({}, vehicle_by)  # a bad choice fails before any work
    output = Output(out)
    todo = paths
    if resume:
        done = output.done_hashes()
        todo = [p for p in paths if sha256(p) not in done]
    output.open(resume)
    try:
        results = run_dask(todo, scheduler) if scheduler else run_local(todo, jobs)
        for rows in results:
            for r in rows:
                r["vehicle"] = vehicle_of(r, vehicle_by)
            output.write(rows)
            if on_result is not None:
                on_result(rows)
    finally:
        rows = output.finish()
    return rows
