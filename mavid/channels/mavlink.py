"""The one MAVLink -> channel mapping: pure functions of message fields, on numpy columns (a
whole tlog, mavid.channels.tlog) or on the scalars of one message (a live link, mavid.live).

Sticks [-1..1]: RC_CHANNELS / RC_CHANNELS_RAW chanN_raw [µs] through the log's RC map (RCMAP_*
for ArduPilot, RC_MAP_* for PX4, else channels 1-4 = roll, pitch, throttle, yaw; ArduSub: pitch,
roll, throttle, yaw) and calibration (mavid.channels.rc); MANUAL_CONTROL x (forward +), y
(right +), z (thrust), r (yaw) in -1000..1000 (z 0..1000 with 500 neutral for ArduPilot). The
pitch stick is + for back stick (nose up): MANUAL_CONTROL.x is negated.

Responses: ATTITUDE roll, pitch [deg] and yawspeed [deg/s]; altitude [m] and climb rate [m/s, up
+] from GLOBAL_POSITION_INT, LOCAL_POSITION_NED or VFR_HUD; north/east velocity [m/s] from
LOCAL_POSITION_NED or GLOBAL_POSITION_INT, turned into the heading frame with ATTITUDE.yaw.
"""

from __future__ import annotations

import numpy as np

from mavid.channels.rc import calibrate_pwm, rc_map

RC_MESSAGES = ("RC_CHANNELS", "RC_CHANNELS_RAW")  # preference order
#: message -> response -> (field, scale, label prefix); vn/ve: north/east velocity [m/s]
POSITION_FIELDS: dict[str, dict[str, tuple[str, float, str]]] = {
    "GLOBAL_POSITION_INT": {"altitude": ("relative_alt", 1e-3, ""),  # mm
                            "climb_rate": ("vz", -1e-2, "-"),  # cm/s, down +
                            "vn": ("vx", 1e-2, ""), "ve": ("vy", 1e-2, "")},
    "LOCAL_POSITION_NED": {"altitude": ("z", -1.0, "-"), "climb_rate": ("vz", -1.0, "-"),
                           "vn": ("vx", 1.0, ""), "ve": ("vy", 1.0, "")},
    "VFR_HUD": {"altitude": ("alt", 1.0, ""), "climb_rate": ("climb", 1.0, "")},
}
POSITION_MESSAGES = ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED", "VFR_HUD")
VELOCITY_MESSAGES = ("LOCAL_POSITION_NED", "GLOBAL_POSITION_INT")
ATTITUDE_FIELDS = {"roll": "roll", "pitch": "pitch", "yaw_rate": "yawspeed"}
#: the body-rate channels (rate modes only, mavid.modes) and every ATTITUDE response
BODY_RATE_FIELDS = {"roll_rate": "rollspeed", "pitch_rate": "pitchspeed"}
ATTITUDE_RESPONSES = {**ATTITUDE_FIELDS, **BODY_RATE_FIELDS}
MANUAL_CONTROL_UNUSED = 1000  # |value| above this (INT16_MAX) marks an unused axis
MAV_MODE_FLAG_SAFETY_ARMED = 128


def armed_of(base_mode):
    """HEARTBEAT.base_mode -> armed (bool, or a bool array)."""
    return (np.asarray(base_mode).astype(np.int64) & MAV_MODE_FLAG_SAFETY_ARMED) > 0


# -- sticks -----------------------------------------------------------------------------------
def rc_flavour(params: dict[str, float]) -> str:
    """'px4' when the parameters carry PX4's RC_MAP_* (and not ArduPilot's RCMAP_*)."""
    return "px4" if "RC_MAP_ROLL" in params and "RCMAP_ROLL" not in params else "ardupilot"


def rc_stick_channel(axis: str, params: dict[str, float], vehicle_type: int | None
                     ) -> tuple[int, list[str]]:
    """The 1-based RC channel of a stick axis, with notes on unassigned map entries."""
    rcmap, notes = rc_map(params, rc_flavour(params), vehicle_type)
    return rcmap[axis], notes


def rc_stick(raw, ch: int, axis: str, params: dict[str, float]) -> np.ndarray:
    """chanN_raw [µs] -> stick -1..1 (NaN where not a PWM value); raw: array or scalar."""
    return calibrate_pwm(np.asarray(raw, dtype=float), ch, axis, params)


def manual_control_z_range(z) -> tuple[float, float]:
    """(offset, scale) of MANUAL_CONTROL.z from the values seen: ArduPilot's 0..1000 (500 =
    neutral) when none is negative, else the MAVLink spec's -1000..1000."""
    z = np.asarray(z, dtype=float)
    z_ok = z[np.abs(z) <= MANUAL_CONTROL_UNUSED]
    return (500.0, 500.0) if z_ok.size and z_ok.min() >= 0 else (0.0, 1000.0)


def _mc_axis(raw, scale: float, offset: float = 0.0) -> np.ndarray:
    raw = np.asarray(raw, dtype=float)
    raw = np.where(np.abs(raw) > MANUAL_CONTROL_UNUSED, np.nan, raw)
    return np.clip((raw - offset) / scale, -1.0, 1.0)


def manual_control_sticks(x, y, z, r, z_range: tuple[float, float]
                          ) -> dict[str, tuple[np.ndarray, str]]:
    """MANUAL_CONTROL fields -> axis -> (stick -1..1, label); NaN for unused axes."""
    zoff, zscale = z_range
    return {
        "roll": (_mc_axis(y, 1000.0), "MANUAL_CONTROL.y"),
        "pitch": (-_mc_axis(x, 1000.0), "-MANUAL_CONTROL.x"),
        "yaw": (_mc_axis(r, 1000.0), "MANUAL_CONTROL.r"),
        "throttle": (_mc_axis(z, zscale, zoff), "MANUAL_CONTROL.z"),
    }


# -- responses --------------------------------------------------------------------------------
def attitude_response(name: str, value) -> tuple[np.ndarray, str]:
    """ATTITUDE -> roll/pitch [deg] or roll_rate/pitch_rate/yaw_rate [deg/s]; value: the
    field [rad, rad/s]."""
    return np.degrees(np.asarray(value, dtype=float)), f"ATTITUDE.{ATTITUDE_RESPONSES[name]}"


def position_response(msg_type: str, name: str, value) -> tuple[np.ndarray, str]:
    """altitude [m], climb_rate [m/s, up +], vn/ve [m/s] from one field of a position message
    (POSITION_FIELDS says which); value: that field's raw value(s)."""
    field, scale, prefix = POSITION_FIELDS[msg_type][name]
    raw = np.asarray(value)
    if scale < 0:  # negate in the field's own type first (an integer 0 stays +0.0)
        raw, scale = -raw, -scale
    return raw.astype(float) * scale, f"{prefix}{msg_type}.{field}"


def velocity_label(msg_type: str) -> str:
    return f"{msg_type}.vx/vy"


def heading_rotation(vn, ve, psi) -> tuple[np.ndarray, np.ndarray]:
    """North/east velocity [m/s] -> (forward, right) along the heading psi [rad]."""
    vn, ve = np.asarray(vn, dtype=float), np.asarray(ve, dtype=float)
    return vn * np.cos(psi) + ve * np.sin(psi), -vn * np.sin(psi) + ve * np.cos(psi)


def unwrap_roll(v: np.ndarray) -> np.ndarray:
    """Roll [deg] continuous through +-180 deg (flips)."""
    return np.unwrap(v, period=360.0)


class Unwrap:
    """np.unwrap one sample at a time (the same arithmetic, so a stream and the whole array
    give the same numbers)."""

    def __init__(self, period: float):
        self.period = period
        self.prev: float | None = None
        self.correction = 0.0

    def __call__(self, x: float) -> float:
        if self.prev is not None:
            dd = x - self.prev
            half = self.period / 2.0
            ddmod = float(np.mod(dd + half, self.period)) - half
            if ddmod == -half and dd > 0:
                ddmod = half
            if abs(dd) >= half:
                self.correction += ddmod - dd
        self.prev = x
        return x + self.correction
