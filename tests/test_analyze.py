"""`mavid analyze` end to end: every reference log, corrupt copies, JSON/plot/HTML outputs,
time windows, synthetic flights with known dynamics, and `mavid bench analyze`."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import REFDATA

from mavid.analysis import add_section, analyze_log
from mavid.bench.analyze import TRUE_MODELS, write_synthetic_flight
from mavid.cli import main

needs_refdata = pytest.mark.skipif(not REFDATA.is_dir(), reason="shared/refdata not present")
LOGS = sorted(p for p in REFDATA.glob("*") if p.suffix != ".md") if REFDATA.is_dir() else []
WITH_STICKS = ("dronekit-la-testdata__log171.bin",)
# sticks move, but never where a channel is a second-order link of its stick in the air:
# ArduSub MANUAL (every stick sets a thrust), a PX4 MANUAL hop shorter than its takeoff and
# landing transients (mavid.modes)
NO_LINK_IN_AIR = ("pyulog__sample_log_small.ulg", "ardusub_log_tools__small.tlog")
STATIC = ("pymavlink__test.BIN", "pyulog__sample.ulg", "pyulog__sample_px4_events.ulg",
          "ardusub_log_tools__pymavlink_bug_2023-04-18_11-03-34.tlog")
REQUIRED = ("name", "T", "zeta", "k", "delay", "fit_percent", "T_ci", "zeta_ci", "k_ci",
            "t_start", "t_end", "warnings")


def run_json(capsys, *argv) -> tuple[int, dict | None, str]:
    code = main(["analyze", *map(str, argv), "--json"])
    out, err = capsys.readouterr()
    return code, (json.loads(out) if code == 0 else None), err


def check_report(d: dict, path: Path) -> None:
    assert d["file"] == str(path)
    assert d["format"] in ("tlog", "bin", "ulg", "text")
    assert d["duration"] is None or d["duration"] >= 0
    assert "drop" in d and d["drop"] is None
    assert d["channels"]
    for c in d["channels"]:
        if "error" in c:
            assert c["error"].startswith("not identifiable: "), c
            assert len(c["error"]) > len("not identifiable: ") + 10
        else:
            assert all(k in c for k in REQUIRED), c
            if c["T"] is None:  # T below what the samples resolve: its bound instead
                assert c["T_upper"] > 0 and c["T_ci"] == [0.0, c["T_upper"]]
                assert c["zeta"] is None and not c["trustworthy"]
            else:
                assert c["T"] > 0 and c["T_upper"] is None
            assert c["t_start"] < c["t_end"]
            assert c["n_samples"] >= 20


@needs_refdata
@pytest.mark.parametrize("path", LOGS, ids=lambda p: p.name)
def test_every_reference_log(capsys, path):
    code, d, err = run_json(capsys, path)
    assert code == 0, err
    check_report(d, path)
    identified = [c for c in d["channels"] if "error" not in c]
    if path.name in WITH_STICKS:
        assert identified, d["channels"]
        assert all(c["fit_percent"] is not None for c in identified)
    if path.name in STATIC + NO_LINK_IN_AIR:
        assert not identified, identified
    assert d["flight"]["modes"]["spans"], d["flight"]  # every reference log has its modes


@needs_refdata
def test_static_log_reasons_name_the_problem(capsys):
    _, d, _ = run_json(capsys, REFDATA / "pyulog__sample.ulg")
    assert all("manual_control_setpoint" in c["error"] for c in d["channels"])
    bug = "ardusub_log_tools__pymavlink_bug_2023-04-18_11-03-34.tlog"
    _, d, _ = run_json(capsys, REFDATA / bug)
    roll = next(c for c in d["channels"] if c["name"] == "roll")
    assert "MANUAL_CONTROL x/y are ArduSub's forward/lateral thrust" in roll["error"]
    yaw = next(c for c in d["channels"] if c["name"] == "yaw_rate")
    assert "every stick sets a thrust in ArduSub MANUAL" in yaw["error"]


def corruptions(src: Path, tmp: Path) -> list[Path]:
    data = src.read_bytes()
    rng = np.random.default_rng(len(data))
    out = []
    for kind in ("cut_third", "cut_head", "flip", "zero_block"):
        b = bytearray(data)
        if kind == "cut_third":
            b = b[: len(b) // 3]
        elif kind == "cut_head":
            b = b[len(b) // 2 + 3:]
        elif kind == "flip":
            for i in rng.integers(0, len(b), 300):
                b[i] ^= 0xFF
        else:
            a = len(b) // 4
            b[a:a + 4096] = bytes(4096)
        p = tmp / f"{kind}{src.suffix}"
        p.write_bytes(bytes(b))
        out.append(p)
    return out


@needs_refdata
@pytest.mark.parametrize("name", ["dronekit-la-testdata__log171.bin",
                                  "pyulog__sample_log_small.ulg",
                                  "ardusub_log_tools__small.tlog",
                                  "px4tools__01_07_59.px4log"])
def test_corrupt_copies_never_traceback(capsys, tmp_path, name):
    for p in corruptions(REFDATA / name, tmp_path):
        code, d, err = run_json(capsys, p)  # an unexpected exception would fail the test
        if code == 0:
            check_report(d, p)
        else:
            assert code == 2 and p.name in err and "Traceback" not in err, err


@needs_refdata
def test_plot_html_and_table(capsys, tmp_path):
    png, page = tmp_path / "a.png", tmp_path / "a.html"
    log = REFDATA / "dronekit-la-testdata__log171.bin"
    assert main(["analyze", str(log), "--plot", str(png), "--html", str(page)]) == 0
    out = capsys.readouterr().out
    # the header "fit %" may wrap to "fit" when wide interval cells take the width
    assert "altitude" in out and "fit" in out and "T 95 % CI" in out
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000
    html = page.read_text()
    assert "data:image/png;base64," in html and "<table>" in html
    assert all(n in html for n in ("roll", "pitch", "yaw_rate", "climb_rate"))


def test_synthetic_flight_recovers_the_true_models(capsys, tmp_path):
    flight = write_synthetic_flight(tmp_path / "syn.tlog", 150.0, seed=21)
    code, d, err = run_json(capsys, flight.path)
    assert code == 0, err
    by = {c["name"]: c for c in d["channels"]}
    for name, true in TRUE_MODELS.items():
        c = by[name]
        assert "error" not in c, c
        assert c["T"] == pytest.approx(true.T, rel=0.15), name
        assert c["zeta"] == pytest.approx(true.zeta, abs=0.15), name
        assert c["k"] == pytest.approx(true.k, rel=0.1), name
        assert c["fit_percent"] > 90
        assert c["segments"]["agree"] >= 2


def test_window_override_and_bad_window(capsys, tmp_path):
    flight = write_synthetic_flight(tmp_path / "w.tlog", 120.0, seed=22)
    code, d, _ = run_json(capsys, flight.path, "--channel", "roll", "--t0", 30, "--t1", 70)
    assert code == 0
    (roll,) = d["channels"]
    assert "error" not in roll, roll
    assert roll["t_start"] >= 30 - 1e-6 and roll["t_end"] <= 70 + 1e-6
    assert roll["segments"]["found"] == 1
    code, d, _ = run_json(capsys, flight.path, "--channel", "roll", "--t0", 500)
    assert "does not overlap" in d["channels"][0]["error"]
    code, _, err = run_json(capsys, flight.path, "--t0", 50, "--t1", 40)
    assert code == 2 and "--t1" in err


def test_text_trial_and_report_sections(tmp_path):
    from mavid.model import SecondOrder
    from mavid.trials import write_trial

    dt = 0.01
    t = np.arange(0, 8, dt)
    u = (t >= 1).astype(float)
    y = SecondOrder(0.3, 0.5).simulate(u, dt)
    write_trial(tmp_path / "trial.txt", t, y, u)
    rep = analyze_log(tmp_path / "trial.txt")
    (c,) = rep.channels
    assert c.name == "trial" and c.result is not None
    assert c.result.T == pytest.approx(0.3, rel=0.05)
    add_section(rep, "drop", {"detected": False})
    assert rep.to_dict()["drop"] == {"detected": False}


def test_bench_analyze_small(capsys):
    assert main(["bench", "analyze", "--synthetic-hours", "0.02"]) == 0
    out = capsys.readouterr().out
    assert "total" in out and "roll" in out


def test_sitl_recorded_flight_matches_its_truth(capsys, tmp_path):
    """A flight recorded by the project's simulated vehicle (sitl, real MAVLink framing)."""
    import subprocess
    import sys

    out = tmp_path / "sitl.tlog"
    r = subprocess.run([sys.executable, "-m", "sitl", "--scenario", "no-drop", "--tlog", str(out),
                        "--duration", "120", "--seed", "3"], capture_output=True, text=True,
                       timeout=120)
    if r.returncode != 0:
        pytest.skip(f"sitl could not record a flight: {r.stderr[-300:]}")
    truth = json.loads(Path(str(out) + ".truth.json").read_text())["channels"]
    code, d, err = run_json(capsys, out)
    assert code == 0, err
    by = {c["name"]: c for c in d["channels"]}
    deg = 180.0 / np.pi
    for ours, theirs, scale in (("roll", "roll", deg), ("pitch", "pitch", deg),
                                ("altitude", "altitude", 1.0)):
        c, t = by[ours], truth[theirs]["before"]
        assert "error" not in c, c
        assert c["T"] == pytest.approx(t["T"], rel=0.1), ours
        assert c["zeta"] == pytest.approx(t["zeta"], abs=0.1), ours
        assert c["k"] == pytest.approx(t["k"] * scale, rel=0.1), ours


def test_a_logged_release_splits_the_joint_fit():
    """The demo flight releases its payload at 90 s (DO_GRIPPER in the log): each channel's
    joint fit takes segments of one side only, so it matches one vehicle, not a blend."""
    demo = Path(__file__).resolve().parents[1] / "mavid-demo" / "payload-drop.tlog"
    truth = json.loads(demo.with_name(demo.name + ".truth.json").read_text())
    rep = analyze_log(demo, channels=["altitude", "vx"], frequency=False)
    t_drop = truth["drop"]["time"]
    for d in rep.to_dict()["channels"]:
        assert d["t_end"] <= t_drop or d["t_start"] >= t_drop, (d["name"], d["t_start"])
        side = "before" if d["t_end"] <= t_drop else "after"
        tc = truth["channels"]["altitude" if d["name"] == "altitude" else "forward"][side]
        assert abs(d["T"] / tc["T"] - 1) < 0.05, (d["name"], d["T"], tc["T"])
        assert any("payload release" in w for w in d["warnings"]), d["warnings"]
