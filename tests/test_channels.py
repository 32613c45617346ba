"""Channel extraction: stick calibration, units and signs, vehicle clock vs arrival time,
reboots, gaps, several systems, resampling, excitation segments; real logs."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import REFDATA

from mavid.bench.analyze import TRUE_MODELS, write_synthetic_flight
from mavid.channels import (
    CHANNELS,
    Channel,
    Source,
    boot_to_arrival,
    calibrate_pwm,
    extract_channels,
)
from mavid.errors import ChannelError
from mavid.logs import load
from mavid.segments import find_segments, rolling_std

needs_refdata = pytest.mark.skipif(not REFDATA.is_dir(), reason="shared/refdata not present")


def held_error(ch: Channel, t_true: np.ndarray, v_true: np.ndarray) -> float:
    """Median |u - truth| on the grid, away from the truth's steps (time alignment +-40 ms)."""
    truth = np.interp(ch.t, t_true, v_true)
    steady = rolling_std(np.interp(ch.t, t_true, v_true), max(int(0.2 / ch.dt), 2)) < 0.01
    return float(np.median(np.abs(ch.u - truth)[steady & ch.valid]))


@pytest.fixture(scope="module")
def rc_flight(tmp_path_factory):
    path = tmp_path_factory.mktemp("ch") / "rc.tlog"
    flight = write_synthetic_flight(path, 120.0, seed=11)
    return flight, extract_channels(load(path))


def test_rc_channels_calibrated_with_log_params(rc_flight):
    flight, ch = rc_flight
    for name, axis in (("roll", "roll"), ("pitch", "pitch"), ("yaw_rate", "yaw"),
                       ("climb_rate", "throttle")):
        c = ch[name]
        assert isinstance(c, Channel), c
        assert c.source.u_message == "RC_CHANNELS"
        assert held_error(c, flight.t, flight.sticks[axis]) < 0.01, name
        assert c.u.min() >= -1.0 and c.u.max() <= 1.0
    vx = ch["vx"]  # forward speed is driven by the forward stick = -pitch stick
    assert held_error(vx, flight.t, -flight.sticks["pitch"]) < 0.01


def test_response_units_and_vehicle_clock(rc_flight):
    flight, ch = rc_flight
    dt = flight.t[1] - flight.t[0]
    c = ch["roll"]
    assert c.y_unit == "deg" and ch["yaw_rate"].y_unit == "deg/s"
    assert ch["climb_rate"].y_unit == "m/s" and ch["altitude"].y_unit == "m"
    assert c.dt == pytest.approx(dt)  # 50 Hz ATTITUDE -> 50 Hz grid
    model_y = TRUE_MODELS["roll"].simulate(flight.sticks["roll"], dt)
    # times are boot time mapped by the minimum latency (5..30 ms): within one sample
    lag = np.argmax(np.correlate(np.interp(c.t, flight.t, model_y) - model_y.mean(),
                                 c.y - c.y.mean(), "full")) - (c.t.size - 1)
    assert abs(lag) <= 1
    assert np.std(c.y - np.interp(c.t, flight.t, model_y)) < 1.5  # noise is 0.3 deg
    assert np.all(np.diff(c.t) > 0) and c.t[0] >= -0.05


def test_segments_cover_the_manoeuvres(rc_flight):
    flight, ch = rc_flight
    c = ch["roll"]
    steps = np.flatnonzero(np.abs(np.diff(flight.sticks["roll"])) > 0.2)
    assert c.segments
    for i in steps:  # every step edge of the pilot lies in a segment
        ts = flight.t[i]
        assert any(a - 0.1 <= ts <= b + 0.1 for a, b in c.segments), ts
    quiet = [(a, b) for a, b in c.segments if np.ptp(c.u[(c.t >= a) & (c.t <= b)]) < 0.1]
    assert not quiet


def test_manual_control_from_gcs_is_the_pilot_input(tmp_path):
    flight = write_synthetic_flight(tmp_path / "mc.tlog", 60.0, seed=12, manual_control=True,
                                    second_vehicle=True)
    log = load(flight.path)
    assert log.sysid == 1
    ch = extract_channels(log, ["roll", "pitch", "climb_rate"])
    for name, axis in (("roll", "roll"), ("pitch", "pitch"), ("climb_rate", "throttle")):
        c = ch[name]
        assert c.source.u_message == "MANUAL_CONTROL"
        assert held_error(c, flight.t, flight.sticks[axis]) < 0.01, name
    # the other vehicle's attitude is not mixed in
    assert np.std(ch["roll"].y) > 3.0


def test_reboot_keeps_one_time_axis(tmp_path):
    flight = write_synthetic_flight(tmp_path / "reboot.tlog", 40.0, seed=13, reboot_at=20.0)
    c = extract_channels(load(flight.path), ["roll"])["roll"]
    assert np.all(np.diff(c.t) > 0)
    assert c.t[-1] - c.t[0] == pytest.approx(40.0, abs=0.2)
    assert held_error(c, flight.t, flight.sticks["roll"]) < 0.01
    assert c.valid.mean() > 0.97


def test_gap_is_marked_invalid_and_not_in_segments(tmp_path):
    flight = write_synthetic_flight(tmp_path / "gap.tlog", 60.0, seed=14, gap=(20.0, 26.0))
    c = extract_channels(load(flight.path), ["roll"])["roll"]
    inside = (c.t > 20.5) & (c.t < 25.5)
    assert not c.valid[inside].any()
    assert c.valid[(c.t < 19) | (c.t > 27)].all()
    for a, b in c.segments:
        assert b <= 20.5 or a >= 25.5
    t, u, y = c.window(15.0, 35.0)  # the longest valid stretch inside the window
    assert t.size and (t[-1] <= 20.5 or t[0] >= 25.5)


def test_missing_sources_give_reasons(tmp_path):
    flight = write_synthetic_flight(tmp_path / "f.tlog", 10.0, seed=15)
    log = load(flight.path)
    del log.messages["ATTITUDE"]
    ch = extract_channels(log, ["roll"])
    assert isinstance(ch["roll"], ChannelError)
    assert "ATTITUDE" in str(ch["roll"])
    with pytest.raises(ChannelError, match="unknown channel"):
        extract_channels(log, ["heave"])


def test_calibrate_pwm():
    p = {"RC1_MIN": 1100, "RC1_TRIM": 1400, "RC1_MAX": 1900, "RC2_REVERSED": 1,
         "RC3_MIN": 1000, "RC3_TRIM": 1000, "RC3_MAX": 2000, "RC4_REV": -1}
    u = calibrate_pwm(np.array([1100, 1400, 1900, 1650, 0, 65535]), 1, "roll", p)
    assert np.allclose(u[:4], [-1.0, 0.0, 1.0, 0.5]) and np.isnan(u[4:]).all()
    assert np.allclose(calibrate_pwm(np.array([1000, 1500, 2000]), 2, "pitch", p), [1, 0, -1])
    # throttle is centred on mid-stick, whatever RC3_TRIM says
    assert np.allclose(calibrate_pwm(np.array([1000, 1500, 2000]), 3, "throttle", p), [-1, 0, 1])
    assert np.allclose(calibrate_pwm(np.array([1000, 1750]), 4, "yaw", p), [1, -0.5])
    assert np.allclose(calibrate_pwm(np.array([1000, 1500, 2500]), 5, "roll", {})[:2], [-1, 0])


def test_boot_to_arrival_follows_drift_and_reboots():
    rng = np.random.default_rng(0)
    boot = np.arange(0, 1800, 0.02)
    arrival = 1e9 + boot * (1 + 50e-6) + rng.uniform(0.005, 0.05, boot.size)
    mapped = boot_to_arrival(arrival, boot)
    true = 1e9 + boot * (1 + 50e-6) + 0.005
    assert np.max(np.abs(mapped - true)) < 0.004  # 90 ms of drift over 30 min removed
    boot2 = np.concatenate([boot[:1000], boot[:1000]])
    arr2 = np.concatenate([arrival[:1000], arrival[:1000] + 100.0])
    m2 = boot_to_arrival(arr2, boot2)
    assert m2[1000] - m2[999] == pytest.approx(100.0 - 999 * 0.02 * (1 + 50e-6), abs=0.06)
    assert boot_to_arrival(arrival[:10], np.zeros(10)) is None


def test_find_segments_thresholds_and_validity():
    dt = 0.02
    t = np.arange(0, 100, dt)
    u = np.zeros_like(t)
    u[(t > 20) & (t < 24)] = 0.5
    u[(t > 60) & (t < 61)] = -0.4
    segs = find_segments(t, u)
    assert len(segs) == 2
    assert segs[0][0] == pytest.approx(19.0 - 1.0, abs=0.1) and segs[0][1] > 24.0
    assert segs[1][0] < 60.0 < 61.0 < segs[1][1]
    assert find_segments(t, 0.01 * np.sin(t)) == []
    valid = ~((t > 21) & (t < 21.5))
    split = find_segments(t, u, valid, min_length=1.0)
    assert all(b <= 21.0 + 1e-9 or a >= 21.5 - 1e-9 for a, b in split)


@needs_refdata
def test_dataflash_copter33_channels():
    ch = extract_channels(load(REFDATA / "dronekit-la-testdata__log171.bin"))
    roll = ch["roll"]
    assert roll.source == Source("RCIN.C1 (RC1)", "ATT.Roll")
    assert str(roll.source) == "u: RCIN.C1 (RC1); y: ATT.Roll"
    assert roll.t[0] > 30.0  # RCIN reads 0 (no RC) for the first ~30 s: not a stick value
    assert ch["climb_rate"].source.y == "CTUN.CRt"
    assert np.abs(ch["climb_rate"].y).max() < 20.0  # cm/s scaled to m/s
    assert ch["yaw_rate"].source.y == "IMU.GyrZ"
    assert all(isinstance(ch[n], Channel) for n in CHANNELS)
    # flown in LOITER then ACRO, never STABILIZE: no roll/pitch angle segments (mavid.modes)
    assert not ch["roll"].segments and not ch["pitch"].segments
    assert all(ch[n].segments for n in ("yaw_rate", "climb_rate", "vx", "vy"))
    assert all(ch[n].segment_info[s].mode == "LOITER" for n in ("vx", "vy")
               for s in ch[n].segments)


@needs_refdata
def test_ardusub_manual_control_window():
    log = load(REFDATA / "ardusub_log_tools__small.tlog")
    ch = extract_channels(log, ["yaw_rate", "pitch"])
    c = ch["yaw_rate"]
    assert c.source.u == "MANUAL_CONTROL.r"
    # MANUAL_CONTROL exists only while the joystick is active (61 s of 263 s)
    assert 55.0 < c.t[-1] - c.t[0] < 65.0 and c.t[0] > 190.0
    assert ch["pitch"].u.min() == -1.0 and ch["pitch"].u.max() == 1.0


@needs_refdata
def test_channels_without_stick_topic_have_reasons():
    ch = extract_channels(load(REFDATA / "pyulog__sample.ulg"))
    assert all(isinstance(c, ChannelError) and "stick" in str(c) for c in ch.values())


def test_rc_without_valid_pwm_is_explained(tmp_path):
    flight = write_synthetic_flight(tmp_path / "f.tlog", 10.0, seed=16)
    log = load(flight.path)
    log.messages["RC_CHANNELS"].fields["chan1_raw"][:] = 0  # receiver not connected
    err = extract_channels(log, ["roll"])["roll"]
    assert isinstance(err, ChannelError)
    assert "no usable roll stick input" in str(err) and "chan1_raw" in str(err)


def test_held_stick_is_not_late_by_clock_jitter_or_a_faster_stick():
    """The stick on the grid is the mean of the held samples over each grid step: a sample
    stamped a microsecond after a grid point is at it, and a stick sampled faster than the grid
    is averaged instead of taken half a grid step late (issue 11: delays 20 ms low)."""
    from mavid.channels import Series, build_channel

    rng = np.random.default_rng(0)
    t = np.arange(500) * 0.02
    v = rng.uniform(-1, 1, t.size)
    jitter = rng.uniform(-1e-6, 1e-6, t.size)
    ch = build_channel("roll", Series(t + jitter, v, "rc"), Series(t, np.sin(t), "att"), "deg")
    assert np.allclose(ch.u[:-1], v[:ch.u.size - 1], atol=1e-3)
    # Stick at 100 Hz, response at 50 Hz: the grid value is the mean of the two samples.
    t2 = np.arange(1000) * 0.01
    v2 = rng.uniform(-1, 1, t2.size)
    ch = build_channel("roll", Series(t2, v2, "rc"), Series(t, np.sin(t), "att"), "deg")
    assert np.allclose(ch.u[:-1], 0.5 * (v2[0:-2:2] + v2[1:-1:2])[:ch.u.size - 1], atol=1e-3)


def test_sitl_delay_is_recovered_from_the_tlog(tmp_path):
    """End to end through RC_CHANNELS/ATTITUDE time stamps: the roll delay within 5 ms."""
    import sitl
    from mavid.analysis import analyze_log

    path = tmp_path / "d.tlog"
    truth = sitl.record("no-drop", seed=0, path=path, duration=90.0)
    rep = analyze_log(path, channels=["roll", "pitch"], drop=False)
    for c in rep.channels:
        assert c.result is not None
        assert c.result.delay == pytest.approx(truth["channels"][c.name]["before"]["delay"],
                                               abs=0.005)
