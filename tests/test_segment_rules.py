"""Segment rules scale with the channel's time scale (mavid.modes.timescale): ACRO body-rate
channels find 1 s flips that the 4 s angle/velocity rules miss, and a flight with no pitch
stick (RC jitter, turbulence and roll flips coupling into the pitch rate) gives no
pitch_rate segment. Flights are real MAVLink 2 tlogs framed with pymavlink."""

from __future__ import annotations

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav
from scipy import signal

from mavid.channels import extract_channels
from mavid.logs import load
from mavid.modes.timescale import TAU_DEFAULT, segment_rules
from mavid.segments import DEFAULT_MIN_LENGTH, DEFAULT_WINDOW
from sitl.tlog import TlogWriter

T0 = 1_700_000_000.0
RATE_HZ = 50.0
ACRO_RP_P = 4.5  # full stick = 4.5 x 45 = 202.5 deg/s (ACRO_RP_EXPO 0: linear)
T_RATE, ZETA_RATE = 0.06, 0.8  # a body-rate loop's closed-loop dynamics [s], [-]


def _param(name: str, value: float):
    return mav.MAVLink_param_value_message(name.encode(), value, mav.MAV_PARAM_TYPE_REAL32, 0, 0)


def _rate_response(t: np.ndarray, u: np.ndarray, k: float) -> np.ndarray:
    """k/(T^2 s^2 + 2 zeta T s + 1) driven by the stick u [deg/s]."""
    sys = signal.lti([k], [T_RATE ** 2, 2 * ZETA_RATE * T_RATE, 1.0])
    return signal.lsim(sys, u, t)[1]


def _flips(t: np.ndarray, starts: list[float], amp: float, width: float = 0.4) -> np.ndarray:
    """Stick pulses of `width` s (a flip's stick input), alternating sign."""
    u = np.zeros(t.size)
    for i, s in enumerate(starts):
        u[(t >= s) & (t < s + width)] = amp * (1 if i % 2 == 0 else -1)
    return u


def copter_tlog(path, t: np.ndarray, roll_u: np.ndarray, pitch_u: np.ndarray,
                attitude: dict[str, np.ndarray], *, custom_mode: int = 1,
                params: dict[str, float] | None = None, seed: int = 0) -> None:
    """An ArduCopter flight in one mode (custom_mode; 1 = ACRO), armed and in the air: RC
    sticks (+-2 us jitter) and ATTITUDE fields (deg or deg/s) at the rate of t [s]."""
    rng = np.random.default_rng(seed)
    w = TlogWriter(path)
    link = mav.MAVLink(None, 1, 1)
    for name, v in (params or {}).items():
        w.write(int(T0 * 1e6), _param(name, v).pack(link))
    base = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mav.MAV_MODE_FLAG_SAFETY_ARMED
    pwm_r = 1500 + 500 * roll_u + rng.integers(-2, 3, t.size)
    pwm_p = 1500 + 500 * pitch_u + rng.integers(-2, 3, t.size)
    att = {f: np.radians(attitude.get(f, np.zeros(t.size)))
           for f in ("roll", "pitch", "yaw", "rollspeed", "pitchspeed", "yawspeed")}
    last_hb = -1.0
    for i, ti in enumerate(t):
        us = int((T0 + ti) * 1e6)
        if ti - last_hb >= 1.0:
            last_hb = ti
            w.write(us, mav.MAVLink_heartbeat_message(
                mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_ARDUPILOTMEGA, base, custom_mode, 4,
                3).pack(link))
            w.write(us, mav.MAVLink_extended_sys_state_message(
                0, mav.MAV_LANDED_STATE_IN_AIR).pack(link))
        ms = int(ti * 1000)
        w.write(us, mav.MAVLink_rc_channels_message(
            ms, 8, int(pwm_r[i]), int(pwm_p[i]), 1500, 1500, *([0] * 14), 255).pack(link))
        w.write(us + 100, mav.MAVLink_attitude_message(
            ms, *(float(att[f][i]) for f in ("roll", "pitch", "yaw", "rollspeed",
                                             "pitchspeed", "yawspeed"))).pack(link))
    w.close()


def _acro_tlog(path, roll_u, pitch_u, seed: int = 0) -> None:
    """60 s of ACRO at 50 Hz. The pitch rate is the pitch stick's response plus turbulence
    plus 20 % of the roll rate (flips couple across axes)."""
    rng = np.random.default_rng(seed + 100)
    t = np.arange(0.0, 60.0, 1 / RATE_HZ)
    k = ACRO_RP_P * 45.0
    p = _rate_response(t, roll_u(t), k) + rng.normal(0, 2.0, t.size)
    gust = signal.lfilter([0.05], [1, -0.95], rng.normal(0, 20.0, t.size))
    q = _rate_response(t, pitch_u(t), k) + 0.2 * p + gust
    copter_tlog(path, t, roll_u(t), pitch_u(t), {"rollspeed": p, "pitchspeed": q},
                params={"ACRO_RP_P": ACRO_RP_P, "ACRO_YAW_P": 2.0, "ACRO_RP_EXPO": 0.0},
                seed=seed)


def _channels(path):
    return extract_channels(load(path), ["roll_rate", "pitch_rate", "yaw_rate"])


def test_rules_are_the_defaults_scaled_by_the_time_scale():
    assert segment_rules("roll", 0.02) == {}  # the defaults: tau = 0.5 s
    r = segment_rules("pitch_rate", 0.02)
    assert r["window"] == pytest.approx(DEFAULT_WINDOW / 4)
    assert r["min_length"] == pytest.approx(DEFAULT_MIN_LENGTH / 4)
    assert TAU_DEFAULT * 8 == pytest.approx(DEFAULT_MIN_LENGTH)
    # at a 10 Hz log a segment still has MIN_SEGMENT_SAMPLES samples
    assert segment_rules("pitch_rate", 0.1)["min_length"] == pytest.approx(4.0)


def test_acro_flips_give_rate_segments_the_angle_rules_miss(tmp_path):
    """Single 0.4 s flips 6 s apart: each its own rate segment of >= 1 s (the default rules'
    1 s / 3 s padding and 2 s merge gap run them into one stretch that is mostly idle
    stick); k beside ACRO_RP_P x 45."""
    starts = [5.0 + 6.0 * i for i in range(9)]
    path = tmp_path / "acro.tlog"
    _acro_tlog(path, lambda t: np.zeros(t.size), lambda t: _flips(t, starts, 0.5))
    ch = _channels(path)["pitch_rate"]
    assert len(ch.segments) == len(starts)
    for (a, b), s in zip(ch.segments, starts, strict=True):
        assert a <= s < s + 0.4 <= b and b - a >= 1.0
    from mavid.segments import find_segments

    assert len(find_segments(ch.t, ch.u, ch.valid)) == 1  # what the 4 s rules would give
    from mavid.analysis import identify_channel

    res = identify_channel("pitch_rate", ch)
    assert res.result is not None and res.segment.mode == "ACRO"
    assert res.segment.expected_k == pytest.approx(ACRO_RP_P * 45.0)
    assert res.result.k == pytest.approx(ACRO_RP_P * 45.0, rel=0.1)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_no_pitch_stick_no_pitch_rate_segment(tmp_path, seed):
    """The pitch stick only jitters (+-2 us) while turbulence and the roll flips move the
    pitch rate: no pitch_rate segment, and the reason names the stick; the roll flips are
    found."""
    starts = [5.0 + 5.0 * i for i in range(10)]
    path = tmp_path / "roll_only.tlog"
    _acro_tlog(path, lambda t: _flips(t, starts, 0.6), lambda t: np.zeros(t.size), seed)
    chans = _channels(path)
    assert len(chans["roll_rate"].segments) == len(starts)
    assert chans["pitch_rate"].segments == []
    from mavid.analysis import identify_channel

    res = identify_channel("pitch_rate", chans["pitch_rate"])
    assert res.result is None and "no stick excitation" in res.error
    assert "0.5 s rolling std" in res.error


def test_log171_acro_rate_channels_beside_acro_rp_p(refdata):
    """log171's ACRO: roll_rate fitted with the rate rules, k beside ACRO_RP_P x 45 = 360;
    pitch_rate has no segment and says why: its only pitch manoeuvre (0.5 s rolling std up to
    0.07) ends 0.9 s later, 2 s before the crash's impact (< the 1 s a rate segment needs)."""
    from mavid.bench.modes import rows_for

    head, _ = rows_for(str(refdata / "dronekit-la-testdata__log171.bin"))
    rows = {r["channel"]: r for r in head["channels"]}
    roll = rows["roll_rate"]
    assert roll["mode"] == "ACRO" and roll["expected_k"] == pytest.approx(8 * 45)
    assert 0.5 <= roll["k"] / roll["expected_k"] <= 1.0  # ACRO_RP_EXPO 0.3 lowers small sticks
    pitch = rows["pitch_rate"]
    assert pitch["k"] is None and "never for the 1 s of valid data" in pitch["why"]
