"""What the simulated autopilot tells the world: MAVLink ids and constants, field helpers."""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as mav

EARTH_RADIUS = 6_378_137.0  # [m] WGS84 equatorial
GCS_SYSID = 255
GCS_COMPID = mav.MAV_COMP_ID_MISSIONPLANNER
FW_VERSION = (4 << 24) | (5 << 16) | (0 << 8) | mav.FIRMWARE_VERSION_TYPE_OFFICIAL
CAPABILITIES = (mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | mav.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                | mav.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
                | mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
                | mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
                | mav.MAV_PROTOCOL_CAPABILITY_GRIPPER)
ALT_HOLD = 2  # ArduCopter custom mode: the altitude channel is the hold-point model
SENSORS = (mav.MAV_SYS_STATUS_SENSOR_3D_GYRO | mav.MAV_SYS_STATUS_SENSOR_3D_ACCEL
           | mav.MAV_SYS_STATUS_SENSOR_3D_MAG | mav.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
           | mav.MAV_SYS_STATUS_SENSOR_GPS | mav.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
           | mav.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
           | mav.MAV_SYS_STATUS_SENSOR_YAW_POSITION
           | mav.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
           | mav.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | mav.MAV_SYS_STATUS_SENSOR_RC_RECEIVER
           | mav.MAV_SYS_STATUS_AHRS | mav.MAV_SYS_STATUS_SENSOR_BATTERY)
#: Channel code in parameter names (SIM_<code>_J ...).
PARAM_CODE = {"roll": "ROLL", "pitch": "PIT", "altitude": "ALT", "forward": "FWD",
              "lateral": "LAT", "yaw_rate": "YAW"}
RCMAP = {"roll": "RCMAP_ROLL", "pitch": "RCMAP_PITCH", "throttle": "RCMAP_THROTTLE",
         "yaw": "RCMAP_YAW"}
OUTPUT_FIELD = {"roll": "ATTITUDE.roll", "pitch": "ATTITUDE.pitch",
                "altitude": "GLOBAL_POSITION_INT.relative_alt/1000 (m); "
                            "= -LOCAL_POSITION_NED.z",
                "forward": "LOCAL_POSITION_NED.vx (heading 0: forward = north)",
                "lateral": "LOCAL_POSITION_NED.vy (heading 0: right = east)",
                "yaw_rate": "ATTITUDE.yawspeed"}
MSG_IDS = {name: getattr(mav, f"MAVLINK_MSG_ID_{name}") for name in
           ("HEARTBEAT", "SYS_STATUS", "SYSTEM_TIME", "ATTITUDE", "GLOBAL_POSITION_INT",
            "LOCAL_POSITION_NED", "GPS_RAW_INT", "VFR_HUD", "RC_CHANNELS", "HOME_POSITION",
            "EXTENDED_SYS_STATE", "BATTERY_STATUS", "AUTOPILOT_VERSION")}
ID_NAMES = {v: k for k, v in MSG_IDS.items()}


def _i(v: float, lo: int, hi: int) -> int:
    """Round and clamp to an integer field's range (NaN -> 0)."""
    if v != v:
        return 0
    return int(min(hi, max(lo, round(v))))


def _f(v: float, default: float = 0.0) -> float:
    return v if math.isfinite(v) else default
#: The mavid channel (mavid.channels.spec) each SITL channel is: the one vocabulary between the
#: layers. The SITL names its velocities by the body axis; mavid by the heading frame (vx, vy).
MAVID_CHANNEL = {"roll": "roll", "pitch": "pitch", "altitude": "altitude", "forward": "vx",
                 "lateral": "vy", "yaw_rate": "yaw_rate"}
