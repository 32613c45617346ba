"""Text trials (the paper's Fig. 3 format), `mavid identify` and `mavid bench table2`."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from mavid.bench.table2 import run_bench, summary
from mavid.errors import LogFormatError
from mavid.trials import looks_like_trial, read_trial, write_trial
from sitl.experiment import paper_trials


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "mavid", *args], capture_output=True, text=True,
                          timeout=300)


@pytest.fixture(scope="module")
def trial_files(tmp_path_factory):
    d = tmp_path_factory.mktemp("trials")
    paths = []
    for tr in paper_trials(5):
        p = d / f"{tr.name}.txt"
        write_trial(p, tr.t, tr.y, tr.u)
        paths.append((p, tr))
    return paths


def test_round_trip_exact(trial_files):
    p, tr = trial_files[0]
    back = read_trial(p)
    assert np.array_equal(back.t, tr.t) and np.array_equal(back.y, tr.y)
    assert np.array_equal(back.u, tr.u)
    assert looks_like_trial(p.read_bytes()[:200])


def test_header_commas_and_comments(tmp_path):
    p = tmp_path / "h.csv"
    p.write_text("time,y,u\n# a comment\n0,0.1,1\n0.005,0.2,1\n0.01,0.3,1  # tail\n")
    tr = read_trial(p)
    assert tr.t.tolist() == [0, 0.005, 0.01] and tr.u.tolist() == [1, 1, 1]


@pytest.mark.parametrize("text,match", [
    ("0 1 2\n0.1 1 x\n0.2 1 2\n0.3 1 2\n", r":2: expected three numbers"),
    ("0 1 2\n0.1 1\n0.2 1 2\n", r":2: expected 3 columns"),
    ("0 1 2\n0.1 1 2\n0.1 1 2\n0.3 1 2\n", "not increasing"),
    ("0 1 2\n0.1 nan 2\n0.2 1 2\n", "NaN"),
    ("", "only 0 data rows"),
])
def test_malformed_files_name_file_and_line(tmp_path, text, match):
    p = tmp_path / "bad.txt"
    p.write_text(text)
    with pytest.raises(LogFormatError, match=match) as exc:
        read_trial(p)
    assert "bad.txt" in str(exc.value)


def test_binary_file_rejected(tmp_path):
    p = tmp_path / "x.txt"
    p.write_bytes(b"\xff\xfe\x00\x01" * 10)
    with pytest.raises(LogFormatError, match="not a text trial"):
        read_trial(p)


def test_identify_json_contract(trial_files, tmp_path):
    bad = tmp_path / "broken.txt"
    bad.write_text("0 1 2\nnonsense here now\n")
    files = [str(p) for p, _ in trial_files] + [str(bad)]
    out = run_cli("identify", "--json", *files)
    assert out.returncode != 0
    rows = [json.loads(line) for line in out.stdout.splitlines()]
    assert len(rows) == len(files)
    for row, (p, tr) in zip(rows, trial_files, strict=False):
        assert row["file"] == str(p)
        for key in ("method", "T", "zeta", "k", "delay", "bias", "fit_percent", "T_ci",
                    "zeta_ci", "k_ci", "n_samples", "warnings"):
            assert key in row
        assert abs(row["T"] - 0.5) < 1e-6 and abs(row["zeta"] - tr.truth.zeta) < 1e-6
    assert rows[-1]["file"] == str(bad) and "error" in rows[-1]
    assert "Traceback" not in out.stderr


def test_identify_input_hold_option(tmp_path):
    """A trial of a stick sampled from a 1 kHz simulation, told as such (--input-hold foh)."""
    tr = next(paper_trials(1, substeps=5))
    p = tmp_path / "sampled.txt"
    write_trial(p, tr.t, tr.y, tr.u)
    rows = {}
    for hold in ("zoh", "foh"):
        out = run_cli("identify", "--json", "--input-hold", hold, str(p))
        assert out.returncode == 0, out.stderr
        rows[hold] = json.loads(out.stdout)
    assert rows["foh"]["initial_state"] in ("rest", "estimated")
    assert abs(rows["foh"]["T"] - 0.5) < 0.005 and abs(rows["zoh"]["T"] - 0.5) < 0.005
    # The held-input model sees a sampled stick about half a step early.
    assert rows["zoh"]["delay"] < rows["foh"]["delay"]
    bad = run_cli("identify", "--input-hold", "cubic", str(p))
    assert bad.returncode == 2 and "input-hold" in bad.stderr


def test_identify_table_and_paper_method(trial_files):
    p, _ = trial_files[0]
    out = run_cli("identify", "--method", "paper", "--t0", "0.5", "--t1", "5", str(p))
    assert out.returncode == 0, out.stderr
    assert "paper" in out.stdout or "0.5" in out.stdout


def test_identify_handles_hundreds_of_files(tmp_path):
    tr = next(paper_trials(1))
    files = []
    for i in range(200):
        p = tmp_path / f"t{i}.txt"
        write_trial(p, tr.t[:400], tr.y[:400], tr.u[:400])
        files.append(str(p))
    out = run_cli("identify", "--json", *files)
    assert out.returncode == 0, out.stderr[-500:]
    assert len(out.stdout.splitlines()) == 200


def test_missing_file_is_an_error_not_a_traceback():
    out = run_cli("identify", "/nonexistent/trial.txt")
    assert out.returncode != 0 and "Traceback" not in out.stderr


def test_bench_table2_small_run():
    stats = run_bench(10, 0.0, 0, ["paper", "default"], progress=False)
    s = summary(stats)
    assert s["default"]["T_err_max_pct"] < 1e-4 and s["default"]["zeta_err_max_pct"] < 1e-4
    assert s["paper"]["T_err_median_pct"] < 0.8
    assert s["default"]["failures"] == 0


def test_bench_table2_cli_json(tmp_path):
    out = run_cli("bench", "table2", "--trials", "5", "--noise", "0.01", "--json",
                  "--save", str(tmp_path / "saved"))
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout)
    assert set(d["methods"]) == {"paper", "default", "oe", "default-numpy"}
    assert len(list((tmp_path / "saved").glob("*.txt"))) == 5
    # The C kernel and the numpy reference path are the same estimator.
    for z, row in d["methods"]["default"]["per_zeta"].items():
        ref = d["methods"]["default-numpy"]["per_zeta"][z]
        assert row["T_mean"] == pytest.approx(ref["T_mean"], rel=1e-9)
        assert row["zeta_mean"] == pytest.approx(ref["zeta_mean"], rel=1e-9)


def test_bench_rejects_bad_arguments():
    out = run_cli("bench", "table2", "--noise", "2")
    assert out.returncode == 2 and "noise" in out.stderr
