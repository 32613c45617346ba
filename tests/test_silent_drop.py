"""A payload release with no trace in the log is found from the change of dynamics alone,
and no-drop flights raise no alarm (lockstep SITL recordings through `analyze`)."""

from __future__ import annotations

import pytest

import sitl
from mavid.analysis import analyze_log


@pytest.mark.parametrize("seed", [0, 3])
def test_silent_drop_is_detected_within_one_second(tmp_path, seed):
    path = tmp_path / "silent.tlog"
    truth = sitl.record("silent-drop", seed=seed, path=path)
    d = analyze_log(path).sections["drop"]
    assert d is not None and d["source"] == "detected"
    assert abs(d["t"] - truth["drop"]["time"]) < 1.0
    roll = next(c for c in d["channels"] if c["name"] == "roll")
    assert roll["significant"] and roll["shift"]["T"] < 0 < roll["shift"]["zeta"]


@pytest.mark.parametrize("seed", [1, 2])
def test_no_false_alarm_without_a_drop(tmp_path, seed):
    path = tmp_path / "nodrop.tlog"
    sitl.record("no-drop", seed=seed, path=path)
    assert analyze_log(path).sections["drop"] is None
