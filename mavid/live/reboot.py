"""Reboots from a component's boot clock (time_boot_ms), robust to stale and reordered frames.

Every (system, component) has its own clock: a camera's time_boot_ms is not the autopilot's,
and one stale frame (a queued SCALED_IMU2 1.44 s behind, a STORAGE_INFORMATION stamped 2 ms)
is not a reboot. A component has rebooted when

* its clock went back more than BACK (1 s) and stays back: at least CONFIRM_FRAMES frames in a
  row on the new time line, covering CONFIRM_SPAN of its time and arriving over CONFIRM_WALL of
  wall time, with no frame of the old time line in between. Stale frames are followed by current
  ones, which cancel the candidate; a queued burst (an ArduPlane SITL log replays 16 frames
  1.2-1.44 s old within 5 ms) arrives far faster than the clock it carries;
* or it announced a new boot (HEARTBEAT system_status UNINIT/BOOT after an operational state),
  then the first frame that goes back confirms at once.

A reboot during an outage is missed when the new clock has already passed the old one when the
link returns (the vehicle had been up for less than the outage): the wall-clock gap cannot tell
it from a simulator that paused (that same SITL log stalls its clock 2 s at a time).

    rd = RebootDetector()
    verdict = rd.feed(key, t_boot_s, wall_s)   # "ok", "stale" (do not use the frame), "reboot"
    rd.heartbeat(key, system_status)
"""

from __future__ import annotations

from dataclasses import dataclass, field

BACK = 1.0  # s the clock must go back (a reordered frame within this is only out of order)
CONFIRM_FRAMES = 3
CONFIRM_SPAN = 0.2  # s of the new time line the confirming frames must cover
CONFIRM_WALL = 0.5  # s of wall time over which they must arrive
MAV_STATE_UNINIT, MAV_STATE_BOOT, MAV_STATE_STANDBY = 0, 1, 3
OK, STALE, REBOOT = "ok", "stale", "reboot"


@dataclass
class _Clock:
    last: float  # latest boot time of the current time line [s]
    wall: float  # wall time of the last frame on it [s]
    cand: list[float] = field(default_factory=list)  # boot times of a candidate new time line
    cand_wall: float = 0.0  # wall time of the candidate's first frame [s]
    booting: bool = False  # a new boot was announced and not yet seen on the clock
    operational: bool = False


class RebootDetector:
    """Boot-clock bookkeeping for any number of components, keyed by (sysid, compid)."""

    def __init__(self) -> None:
        self.clocks: dict[object, _Clock] = {}

    def heartbeat(self, key: object, system_status: int) -> None:
        """Note the component's state: UNINIT/BOOT after an operational state announces a boot."""
        c = self.clocks.get(key)
        if c is None:
            return
        if system_status >= MAV_STATE_STANDBY:
            c.operational = True
        elif system_status in (MAV_STATE_UNINIT, MAV_STATE_BOOT) and c.operational:
            c.booting, c.operational = True, False

    def feed(self, key: object, t: float, wall: float) -> str:
        """OK (frame on the current time line), STALE (ignore it) or REBOOT (a new time line
        starts with this frame)."""
        c = self.clocks.get(key)
        if c is None:
            self.clocks[key] = _Clock(t, wall)
            return OK
        if t >= c.last - BACK:
            c.cand.clear()
            c.wall = wall
            c.last = max(c.last, t)
            return OK
        if c.booting:
            return self._restart(c, t)
        if c.cand and c.cand[-1] - BACK <= t:
            c.cand.append(t)
        else:
            c.cand[:] = [t]
            c.cand_wall = wall
        if len(c.cand) >= CONFIRM_FRAMES and max(c.cand) - min(c.cand) >= CONFIRM_SPAN \
                and wall - c.cand_wall >= CONFIRM_WALL:
            c.wall = wall
            return self._restart(c, max(c.cand))
        return STALE

    @staticmethod
    def _restart(c: _Clock, t: float) -> str:
        c.last = t
        c.cand.clear()
        c.booting = False
        return REBOOT
