"""`mavid batch` + `mavid fleet-report` on a small mixed SITL fleet: local pool vs Dask give
byte-identical output, damaged logs become error rows, the heavy-payload vehicle is flagged."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from mavid.batch import Output, discover, run_batch
from mavid.bench.fleet import FleetPlan, board_uid, make_fleet
from mavid.errors import MavidError
from mavid.fleet import build, load_rows

PLAN = FleetPlan(n_logs=14, n_vehicles=7, heavy=(4,), duration=40.0, corrupt_every=7, seed=3)


@pytest.fixture(scope="module")
def fleet(tmp_path_factory):
    d = tmp_path_factory.mktemp("fleet")
    info = make_fleet(d / "logs", PLAN)
    return d, info


def test_discover_dirs_globs_and_errors(fleet):
    d, info = fleet
    found = discover([str(d / "logs")])
    assert found == sorted(info)
    assert discover([str(d / "logs" / "v01" / "*.tlog")]) == sorted(
        p for p in info if "/v01/" in p)
    with pytest.raises(MavidError, match="no such"):
        discover([str(d / "missing")])


def test_local_pool_and_dask_agree_byte_for_byte(fleet):
    d, info = fleet
    paths = discover([str(d / "logs")])
    run_batch(paths, str(d / "one.jsonl"), jobs=1)
    run_batch(paths, str(d / "two.jsonl"), jobs=2)
    one = (d / "one.jsonl").read_bytes()
    assert one == (d / "two.jsonl").read_bytes()
    distributed = pytest.importorskip("dask.distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None, host="127.0.0.1") as cluster:
        run_batch(paths, str(d / "dask.jsonl"), scheduler=cluster.scheduler_address)
    assert (d / "dask.jsonl").read_bytes() == one
    rows = [json.loads(x) for x in one.decode().splitlines()]
    corrupt = {p for p, v in info.items() if v["corrupt"]}
    assert corrupt
    for p in corrupt:  # a damaged file is an error row or still analysed, never a crash
        mine = [r for r in rows if r["file"] == p]
        assert mine and all(r["error"] or r["T"] is not None or r["channel"] for r in mine)
    ok = [r for r in rows if r["file"] not in corrupt and r["channel"] == "roll"
          and r["phase"] == "all"]
    assert len(ok) == len(info) - len(corrupt)
    assert all(r["sha256"] and r["T"] > 0 for r in ok)
    header = (d / "one.csv").read_text().splitlines()[0]
    assert header.startswith("file,sha256,vehicle,vehicle_uid,sysid")


def test_resume_skips_done_files(fleet, tmp_path):
    d, _ = fleet
    paths = discover([str(d / "logs")])
    out = tmp_path / "r.jsonl"
    run_batch(paths[:5], str(out), jobs=1)
    done = Output(str(out)).done_hashes()
    seen = []
    run_batch(paths, str(out), jobs=1, resume=True, on_result=seen.append)
    assert len(seen) == len(paths) - 5 or len(done) < 5
    files = {json.loads(x)["file"] for x in out.read_text().splitlines()}
    assert files == set(paths)


def test_fleet_report_flags_heavy_vehicle(fleet):
    d, _ = fleet
    out = d / "one.jsonl"
    if not out.exists():
        run_batch(discover([str(d / "logs")]), str(out), jobs=1)
    rep = build(load_rows(str(out)))
    flagged = {s.vehicle for s in rep.outliers() if s.channel in ("roll", "pitch")}
    assert flagged == {f"uid {board_uid(PLAN.heavy[0]):016x}"}
    res = subprocess.run([sys.executable, "-m", "mavid", "fleet-report", str(out), "--json",
                          "--html", str(d / "fleet.html")], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    doc = json.loads(res.stdout)
    assert any(v["outlier"] for v in doc["vehicles"])
    assert Path(d / "fleet.html").read_text().lower().startswith("<!doctype html>")


def test_batch_cli(fleet, tmp_path):
    d, _ = fleet
    out = tmp_path / "cli.jsonl"
    res = subprocess.run([sys.executable, "-m", "mavid", "batch", str(d / "logs" / "v02"),
                          "--jobs", "2", "--out", str(out)], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert "logs" in res.stderr and out.exists() and out.with_suffix(".csv").exists()


def test_parquet_output(fleet, tmp_path):
    pq = pytest.importorskip("pyarrow.parquet")
    d, _ = fleet
    out = tmp_path / "rows.parquet"
    rows = run_batch(discover([str(d / "logs" / "v03")]), str(out), jobs=1)
    table = pq.read_table(out)
    assert table.num_rows == len(rows) and "T" in table.column_names


SAME = FleetPlan(n_logs=16, n_vehicles=8, heavy=(3, 6), duration=40.0, corrupt_every=0, seed=5,
                 same_sysid=True)


def test_fleet_of_sysid_1_vehicles_is_told_apart_by_board_uid(tmp_path_factory):
    """Eight vehicles, all MAVLink system 1 in one folder, each log carrying its board uid:
    exactly the two flown with a heavier payload are flagged; by sysid (or folder) the fleet
    collapses into one vehicle and nothing can be flagged."""
    d = tmp_path_factory.mktemp("same-sysid")
    info = make_fleet(d / "logs", SAME)
    assert {v["sysid"] for v in info.values()} == {1}
    out = d / "rows.jsonl"
    rows = run_batch(discover([str(d / "logs")]), str(out), jobs=2)
    assert {r["vehicle"] for r in rows if r.get("channel")} == {
        f"uid {board_uid(v):016x}" for v in range(1, 9)}
    rep = build(load_rows(str(out)))
    flagged = {s.vehicle for s in rep.outliers() if s.channel in ("roll", "pitch")}
    assert flagged == {f"uid {board_uid(v):016x}" for v in SAME.heavy}
    for by in ("sysid", "folder"):
        rep = build(load_rows(str(out)), vehicle_by=by)
        assert len({s.vehicle for s in rep.stats}) == 1
        assert not rep.outliers()
