"""Which autopilot flew a log, and the names of its flight-mode numbers.

Families: 'copter', 'plane', 'sub', 'rover' (ArduPilot vehicles), 'px4' (PX4 multicopter or
VTOL), 'px4-fw' (PX4 fixed wing) and 'mavid-sim' (this project's SITL, whose channels are all
second-order plants whatever the mode). None when the log does not say.

ArduPilot mode numbers are pymavlink's tables (mavutil.mode_mapping_acm/apm/sub/rover, the
`Mode::Number` enums of ArduCopter/mode.h, ArduPlane/mode.h, ArduSub/defines.h). PX4 modes use
the vehicle_status.nav_state names (msg/VehicleStatus.msg NAVIGATION_STATE_*); a PX4 HEARTBEAT's
custom_mode packs main_mode in bits 16-23 and sub_mode in bits 24-31 (px4_custom_mode.h), and an
sdlog2 STAT.MainState is commander's main_state (commander_state.msg MAIN_STATE_*).
"""

from __future__ import annotations

from mavid.logs.ulog import NAV_STATES

MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_PX4 = 12
MAV_TYPE_FIXED_WING = 1
COPTER_TYPES = {2, 3, 4, 13, 14, 15, 29, 35}  # quad, coax, heli, hexa, octo, tri, dodeca, deca
PLANE_TYPES = {1, 19, 20, 21, 22, 23, 24, 25}  # fixed wing and the VTOL types
SUB_TYPES = {12}
ROVER_TYPES = {10, 11}  # ground rover, surface boat
#: the mavid SITL's AUTOPILOT_VERSION vendor/product ids (sitl/autopilot.py m_autopilot_version)
SIM_VENDOR_PRODUCT = (0x1209, 0x5741)

# PX4 HEARTBEAT main_mode (px4_custom_mode.h PX4_CUSTOM_MAIN_MODE_*) -> nav_state name
_PX4_MAIN = {1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", 5: "ACRO", 6: "OFFBOARD", 7: "STAB",
             8: "RATTITUDE", 10: "TERMINATION"}
# main_mode 4 (AUTO) sub_mode (PX4_CUSTOM_SUB_MODE_AUTO_*)
_PX4_AUTO = {1: "AUTO_READY", 2: "AUTO_TAKEOFF", 3: "AUTO_LOITER", 4: "AUTO_MISSION",
             5: "AUTO_RTL", 6: "AUTO_LAND", 8: "AUTO_FOLLOW_TARGET", 9: "AUTO_PRECLAND",
             10: "AUTO_VTOL_TAKEOFF"}
# sdlog2 STAT.MainState (commander main_state_t)
PX4_MAIN_STATES = {0: "MANUAL", 1: "ALTCTL", 2: "POSCTL", 3: "AUTO_MISSION", 4: "AUTO_LOITER",
                   5: "AUTO_RTL", 6: "ACRO", 7: "OFFBOARD", 8: "STAB", 9: "RATTITUDE",
                   10: "AUTO_TAKEOFF", 11: "AUTO_LAND", 12: "AUTO_FOLLOW_TARGET",
                   13: "AUTO_PRECLAND", 14: "ORBIT"}


def ardupilot_family(mav_type: int | None) -> str | None:
    """'copter', 'plane', 'sub' or 'rover' from an ArduPilot vehicle's MAV_TYPE."""
    for fam, types in (("copter", COPTER_TYPES), ("plane", PLANE_TYPES), ("sub", SUB_TYPES),
                       ("rover", ROVER_TYPES)):
        if mav_type in types:
            return fam
    return None


def family_of(autopilot: int | None, mav_type: int | None) -> str | None:
    """Family from a HEARTBEAT's autopilot (MAV_AUTOPILOT) and type (MAV_TYPE)."""
    if autopilot == MAV_AUTOPILOT_ARDUPILOTMEGA:
        return ardupilot_family(mav_type)
    if autopilot == MAV_AUTOPILOT_PX4:
        return "px4-fw" if mav_type == MAV_TYPE_FIXED_WING else "px4"
    return None


def family_from_text(text: str) -> str | None:
    """ArduPilot family from a firmware banner ('APM:Copter V3.3', 'ArduPlane V4.5.1', ...)."""
    t = text.lower()
    for key, fam in (("copter", "copter"), ("plane", "plane"), ("sub", "sub"),
                     ("rover", "rover")):
        if f"apm:{key}" in t or f"ardu{key}" in t:
            return fam
    return None


def _ardupilot_table(family: str) -> dict[int, str]:
    from pymavlink import mavutil

    return {"copter": mavutil.mode_mapping_acm, "plane": mavutil.mode_mapping_apm,
            "sub": mavutil.mode_mapping_sub, "rover": mavutil.mode_mapping_rover}.get(family, {})


def mode_name(family: str | None, number: int) -> str:
    """Name of a mode number: ArduPilot custom_mode / DataFlash MODE.ModeNum for the ArduPilot
    families, nav_state for PX4 (use px4_heartbeat_mode for a HEARTBEAT's custom_mode)."""
    if family in ("copter", "plane", "sub", "rover"):
        return _ardupilot_table(family).get(int(number), f"mode {int(number)}")
    if family in ("px4", "px4-fw"):
        return NAV_STATES.get(int(number), f"nav_state {int(number)}")
    return f"mode {int(number)}"


def px4_heartbeat_mode(custom_mode: int) -> str:
    """nav_state-style name of a PX4 HEARTBEAT custom_mode."""
    main, sub = (int(custom_mode) >> 16) & 0xFF, (int(custom_mode) >> 24) & 0xFF
    if main == 4:
        return _PX4_AUTO.get(sub, f"AUTO sub_mode {sub}")
    return _PX4_MAIN.get(main, f"main_mode {main}")
