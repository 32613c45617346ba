"""Issue 12: silent drops placed inside their reported 95 % interval whatever the input (steps,
chirps, a drop in the middle of a manoeuvre); no alarm in gusty air without a drop; a payload
picked up is a change of dynamics, not a drop; channels without excitation add nothing."""

from __future__ import annotations

import numpy as np
import pytest

from mavid.bench.detect_flights import FlightSpec, fly
from mavid.channels import extract_channels
from mavid.detect import change_profile, detect_change
from mavid.detect.joint import REACH, contributions
from mavid.drop import CHANGE_OF_DYNAMICS, PAYLOAD_DROP, analyse_drop
from mavid.logs import load


def _analyse(tmp_path, spec: FlightSpec):
    path = tmp_path / "f.tlog"
    truth = fly(spec, path)
    log = load(path)
    return truth, analyse_drop(log, extract_channels(log))


@pytest.mark.parametrize("inputs,t_event,seed", [("steps", 66.07, 0), ("chirps", 70.63, 1),
                                                 ("mixed", 59.04, 2)])
def test_interval_contains_the_true_drop_time(tmp_path, inputs, t_event, seed):
    truth, a = _analyse(tmp_path, FlightSpec(inputs, False, "drop", t_event, 120.0, seed))
    assert truth["event"]["mid_manoeuvre"]  # the release happens while a stick moves
    assert a is not None and a.source == "detected" and a.kind == PAYLOAD_DROP
    lo, hi = a.detection.interval
    assert lo <= t_event <= hi, (lo, t_event, hi)
    assert lo <= a.t <= hi and abs(a.t - t_event) < 0.5
    assert hi - lo < 10.0  # an interval, not the whole flight


def test_no_alarm_on_a_gusty_flight_without_a_drop(tmp_path):
    _, a = _analyse(tmp_path, FlightSpec("steps", True, "none", 0.0, 120.0, 501))
    assert a is None


def test_payload_pick_up_is_a_change_of_dynamics_not_a_drop(tmp_path):
    _, a = _analyse(tmp_path, FlightSpec("steps", False, "pickup", 60.0, 120.0, 900))
    assert a is not None and a.kind == CHANGE_OF_DYNAMICS
    assert "T +" in a.physics
    assert abs(a.t - 60.0) < 1.0
    assert a.to_dict()["kind"] == CHANGE_OF_DYNAMICS


def test_unexcited_channel_contributes_nothing():
    from test_detect import flight

    t, u, y = flight(2, 45.0)
    a = change_profile(t, u, y, bandwidth=4.0, delay=0.06, name="a")
    t2, u2, y2 = flight(7, None)
    quiet = (t2 < 25.0) | (t2 > 65.0)  # not flown across the change
    b = change_profile(t2, u2 * quiet, y2, bandwidth=4.0, delay=0.06,
                       weights=quiet.astype(float), name="b")
    grid = np.arange(30.0, 60.0, 0.02)
    far = (grid > 25.0 + REACH) & (grid < 65.0 - REACH)
    assert np.all(contributions([b], grid)[0, far] == 0.0)
    # its plateau across the pause is flat: it cannot place a peak there
    inside = (b.t > 26.0) & (b.t < 64.0)
    assert np.ptp(b.stat[inside]) < 1e-6 * max(1.0, b.stat.max())
    alone, both = detect_change([a], min_channels=1), detect_change([a, b], min_channels=1)
    assert both.t == pytest.approx(alone.t, abs=0.02)
    assert both.interval == pytest.approx(alone.interval, abs=0.02)


def test_bench_flights_logged_at_10_hz(tmp_path):
    """`mavid bench detect --rate 10`: every channel of the flight is sampled at 10 Hz and a
    gusty drop is still placed inside its interval (the whitening at 10 Hz, see refine)."""
    spec = FlightSpec("steps", "ou", "drop", 51.3, 90.0, 4, rate=10.0)
    path = tmp_path / "f10.tlog"
    truth = fly(spec, path)
    chans = extract_channels(load(path))
    rates = {n: round(1.0 / c.dt) for n, c in chans.items() if hasattr(c, "dt")}
    assert rates and set(rates.values()) == {10}, rates
    a = analyse_drop(load(path), chans)
    assert a is not None and a.detection is not None
    lo, hi = a.detection.interval
    assert lo <= truth["event"]["time"] <= hi


@pytest.mark.parametrize("seed,t_event,duration", [(1, 55.4, 65.5), (2, 50.0, 58.0)])
def test_a_drop_near_the_end_of_the_data_is_bounded_from_both_sides(tmp_path, seed, t_event,
                                                                     duration):
    """A log (or a live buffer) that ends 8-10 s after the drop: each channel's scan has no
    candidates in its last 6 s of excitation, and without its end held the joint peak fell
    back to where every channel still had candidates, 2-6 s before the drop in an interval
    that excluded it."""
    from mavid.drop import detect_drop

    path = tmp_path / "end.tlog"
    truth = fly(FlightSpec("steps", False, "drop", t_event, duration, seed), path)
    t_true = truth["event"]["time"]
    det = detect_drop(extract_channels(load(path)))
    assert det.detected
    lo, hi = det.interval
    assert lo <= t_true <= hi, (lo, t_true, hi)
    assert hi - lo < 5.0 and abs(det.t - t_true) < 1.0
