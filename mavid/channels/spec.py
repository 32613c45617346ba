"""The channel vocabulary: names, the stick axis that drives each, the response and its unit."""

from __future__ import annotations

CHANNELS = ("roll", "pitch", "yaw_rate", "altitude", "climb_rate", "vx", "vy")
TEXT_CHANNEL = "trial"
MAX_RATE_HZ = 50.0
U_UNIT = "stick (-1..1)"

# channel -> (stick axis, sign applied to the stick, response, unit)
SPEC: dict[str, tuple[str, float, str, str]] = {
    "roll": ("roll", 1.0, "roll", "deg"),
    "pitch": ("pitch", 1.0, "pitch", "deg"),
    "yaw_rate": ("yaw", 1.0, "yaw_rate", "deg/s"),
    "altitude": ("throttle", 1.0, "altitude", "m"),
    "climb_rate": ("throttle", 1.0, "climb_rate", "m/s"),
    "vx": ("pitch", -1.0, "vx", "m/s"),
    "vy": ("roll", 1.0, "vy", "m/s"),
    "roll_rate": ("roll", 1.0, "roll_rate", "deg/s"),
    "pitch_rate": ("pitch", 1.0, "pitch_rate", "deg/s"),
}
#: body-rate channels: a second-order link of the stick only in rate modes (ACRO); analysed by
#: default only when the log flies such a mode (mavid.modes)
RATE_CHANNELS = ("roll_rate", "pitch_rate")
AXES = ("roll", "pitch", "throttle", "yaw")
