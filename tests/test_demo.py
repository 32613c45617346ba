"""`mavid demo`: simulate, record, analyse, report the drop beside the truth, write plots."""

from __future__ import annotations

import json

from mavid.cli import main


def test_demo_tells_the_whole_story(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "payload drop at 90.00 s" in text and "SITL truth 90.00 s" in text
    assert "as the paper predicts" in text
    rep = json.loads((out / "report.json").read_text())
    assert rep["drop"]["source"] == "event" and abs(rep["drop"]["t"] - 90.0) < 0.05
    assert rep["truth"]["drop_time"] == 90.0
    by = {c["name"]: c for c in rep["drop"]["channels"]}
    truth = rep["truth"]["channels"]
    for name in ("roll", "pitch"):
        assert abs(by[name]["post"]["T"] / truth[name]["after"]["T"] - 1) < 0.05
    assert {c["name"] for c in rep["channels"]} >= {"roll", "pitch", "altitude"}
    for png in ("analysis.png", "drop.png"):
        assert (out / png).read_bytes()[:4] == b"\x89PNG"
    assert (out / "payload-drop.tlog").stat().st_size > 100_000


def test_demo_silent_drop_is_detected(tmp_path, capsys):
    out = tmp_path / "silent"
    assert main(["demo", "--out", str(out), "--silent", "--seed", "2", "--no-plots"]) == 0
    capsys.readouterr()
    rep = json.loads((out / "report.json").read_text())
    assert rep["drop"]["source"] == "detected"
    # the bundled pilot releases while no stick moves (between two channels' manoeuvres): the
    # data bound the drop to the pause, and the reported 95 % interval must contain it
    lo, hi = rep["drop"]["detection"]["interval"]
    assert lo <= rep["truth"]["drop_time"] <= hi and hi - lo < 10.0
    assert lo <= rep["drop"]["t"] <= hi
    assert rep["drop"]["kind"] == "payload drop"
    assert not (out / "drop.png").exists()
