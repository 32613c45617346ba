"""Pilot input u and vehicle response y of each motion channel, on one uniform time grid.

Channels (name: stick -> response [unit]):

- `roll`:       roll stick (+ = right)              -> roll angle [deg]
- `pitch`:      pitch stick (+ = back, nose up)      -> pitch angle [deg]
- `yaw_rate`:   yaw stick (+ = right, clockwise)     -> body-axis yaw rate [deg/s]
- `altitude`:   throttle about mid-stick (+ = up)    -> height above the log's reference [m]
- `climb_rate`: throttle about mid-stick (+ = up)    -> vertical speed, up positive [m/s]
- `vx`:         pitch stick (+ = forward)            -> forward speed [m/s]
- `vy`:         roll stick (+ = right)               -> rightward speed [m/s]

A text trial (the paper's t, y, u files) gives one channel named `trial`.

Sticks are normalised to -1..1. RC PWM is calibrated with the log's own parameters when present
(ArduPilot RCMAP_ROLL/PITCH/THROTTLE/YAW, RCn_MIN/TRIM/MAX, RCn_REVERSED (or the old RCn_REV =
-1); PX4 RC_MAP_*, RCn_MIN/TRIM/MAX, RCn_REV), else the defaults 1000/1500/2000 µs and channels
1-4 = roll, pitch, throttle, yaw (ArduSub: pitch, roll, throttle, yaw). Roll/pitch/yaw are scaled
about the trim; the throttle about the middle of its range (the zero-climb point of altitude-hold
modes; ArduPilot keeps RC3_TRIM at the bottom). ArduPilot's pitch channel gives low PWM for a
forward stick, so u_pitch = +1 is full back stick. MAVLink MANUAL_CONTROL (x forward, y right,
z thrust, r yaw; -1000..1000, z 0..1000 for ArduPilot) and PX4 manual_control_setpoint (old x, y,
z 0..1, r; new roll, pitch, yaw, throttle -1..1) are mapped to the same conventions.

Velocities are in the heading-aligned frame: NED north/east velocity rotated by the yaw angle
(forward = along the heading, right = 90 deg clockwise of it; pitch and roll are ignored).

Times are seconds since the start of the log. Where the log has a vehicle clock (tlog
time_boot_ms, DataFlash TimeUS/TimeMS, ULog timestamp) it is used: for a tlog each message type's
boot time is mapped onto the log's arrival-time axis by the minimum arrival latency (a linear fit
of per-minute minima, so GCS/vehicle clock drift is followed), piecewise between reboots (the boot
clock going back). Messages without a vehicle clock (MANUAL_CONTROL, VFR_HUD) use arrival time.

The grid rate is the response's median rate capped at MAX_RATE_HZ; the stick is zero-order held,
the response linearly interpolated. Samples in a gap of either signal (longer than
max(1 s, 4 median sample intervals)) are marked invalid and excitation segments never span them.
"""


from mavid.channels.clock import boot_to_arrival, log_span
from mavid.channels.extract import (
    available_channels,
    channel_from,
    default_channels,
    extract_channels,
)
from mavid.channels.grid import build_channel
from mavid.channels.rc import calibrate_pwm
from mavid.channels.series import Channel, Series, Source, clean
from mavid.channels.spec import (
    AXES,
    CHANNELS,
    MAX_RATE_HZ,
    RATE_CHANNELS,
    SPEC,
    TEXT_CHANNEL,
    U_UNIT,
)

__all__ = ["AXES", "CHANNELS", "MAX_RATE_HZ", "RATE_CHANNELS", "SPEC", "TEXT_CHANNEL", "U_UNIT",
           "Channel", "Series", "Source", "available_channels", "boot_to_arrival",
           "build_channel", "calibrate_pwm", "channel_from", "clean", "default_channels",
           "extract_channels", "log_span"]
