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


def test_silent_drop_in_a_10_hz_log_is_placed(tmp_path):
    """Logged at 10 Hz (a common tlog rate) the channel that places the drop has 9 s of
    manoeuvres on one side: a side fit needs seconds of excitation, not 100 samples (with
    that count the drop was placed 5 s early inside a 37 s interval)."""
    sc = sitl.resolve("silent-drop")
    sc = sc.with_(streams={**sc.streams, **dict.fromkeys(
        ("ATTITUDE", "RC_CHANNELS", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED"), 10.0)})
    path = tmp_path / "silent10.tlog"
    truth = sitl.record(sc, seed=204, path=path)
    d = analyze_log(path).sections["drop"]
    assert d is not None and d["source"] == "detected"
    t0 = truth["drop"]["time"]
    lo, hi = d["detection"]["interval"]
    assert lo <= t0 <= hi and hi - lo < 2.0
    assert abs(d["t"] - t0) < 0.5


@pytest.mark.parametrize("seed", [1, 2])
def test_no_false_alarm_without_a_drop(tmp_path, seed):
    path = tmp_path / "nodrop.tlog"
    sitl.record("no-drop", seed=seed, path=path)
    assert analyze_log(path).sections["drop"] is None


def test_a_detected_release_splits_the_joint_fit(tmp_path):
    """No release in the log: the detected one splits each channel's joint fit like a logged
    one does, so the channel table describes one vehicle, not a blend of the two."""
    path = tmp_path / "silent.tlog"
    truth = sitl.record("silent-drop", seed=0, path=path)
    rep = analyze_log(path, frequency=False).to_dict()
    d = rep["drop"]
    assert d is not None and d["source"] == "detected"
    t_det = d["t"]
    for c in (c for c in rep["channels"] if c["name"] in ("roll", "pitch")):
        assert c["t_end"] <= t_det or c["t_start"] >= t_det, (c["name"], c["t_start"], t_det)
        side = "before" if c["t_end"] <= t_det else "after"
        tc = truth["channels"][c["name"]][side]
        assert abs(c["T"] / tc["T"] - 1) < 0.05, (c["name"], side, c["T"], tc["T"])
        # the warning names what split the fit: a detected drop, not a logged release
        assert any("the detected payload drop at" in w for w in c["warnings"]), c["warnings"]
