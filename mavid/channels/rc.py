"""RC calibration and RC map: PWM [µs] -> normalised stick -1..1, axis -> RC channel."""

from __future__ import annotations

import numpy as np

from mavid.channels.spec import AXES
from mavid.logs.vehicle import MAV_TYPE_SUBMARINE


def rc_defaults(vehicle_type: int | None) -> dict[str, int]:
    if vehicle_type == MAV_TYPE_SUBMARINE:
        return {"pitch": 1, "roll": 2, "throttle": 3, "yaw": 4}
    return {"roll": 1, "pitch": 2, "throttle": 3, "yaw": 4}


def rc_map(params: dict[str, float], flavour: str, vehicle_type: int | None
            ) -> tuple[dict[str, int], list[str]]:
    """axis -> 1-based RC channel, from RCMAP_* (ArduPilot) / RC_MAP_* (PX4) or defaults."""
    prefix = "RCMAP_" if flavour == "ardupilot" else "RC_MAP_"
    defaults = rc_defaults(vehicle_type)
    out, notes = {}, []
    for axis in AXES:
        v = params.get(prefix + axis.upper())
        if v is not None and v >= 1:
            out[axis] = int(v)
        else:
            out[axis] = defaults[axis]
            if v is not None:  # present but 0 = unassigned
                notes.append(f"{prefix}{axis.upper()} is unassigned; assuming RC{defaults[axis]}")
    return out, notes


def calibrate_pwm(raw: np.ndarray, ch: int, axis: str, params: dict[str, float]) -> np.ndarray:
    """PWM [µs] of RC channel `ch` -> normalised -1..1 (NaN where the value is not a PWM)."""
    raw = np.asarray(raw, dtype=float)
    mn = params.get(f"RC{ch}_MIN", 1000.0)
    mx = params.get(f"RC{ch}_MAX", 2000.0)
    tr = params.get(f"RC{ch}_TRIM", 1500.0)
    if not mx > mn:
        mn, mx = 1000.0, 2000.0
    rev = params.get(f"RC{ch}_REVERSED", 0.0) == 1.0 or params.get(f"RC{ch}_REV", 1.0) == -1.0
    if axis == "throttle":
        mid, half = 0.5 * (mn + mx), 0.5 * (mx - mn)
        u = (raw - mid) / half
    else:
        tr = min(max(tr, mn + 1.0), mx - 1.0)
        u = np.where(raw >= tr, (raw - tr) / (mx - tr), (raw - tr) / (tr - mn))
    if rev:
        u = -u
    u = np.clip(u, -1.0, 1.0)
    return np.where((raw >= 800) & (raw <= 2200), u, np.nan)


