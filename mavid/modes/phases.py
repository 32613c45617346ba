"""Flight phases: the airborne, armed stretches a fit may use.

The land detector the log carries decides what is airborne: tlog EXTENDED_SYS_STATE.landed_state
of the vehicle (MAV_LANDED_STATE_IN_AIR only; TAKEOFF and LANDING are transients), ULog
vehicle_land_detected (not landed, not maybe_landed, no ground contact), ArduPilot DataFlash EV
events (NOT_LANDED 28 -> airborne; LAND_COMPLETE 18, LAND_COMPLETE_MAYBE 17, DISARMED 11 ->
on the ground; AP_Logger LogEvent ids), PX4 sdlog2 STAT.Landed. Without one: on the ground where
the throttle stick is at its minimum (u <= THROTTLE_MIN) and the altitude is within GROUND_ALT_M
of the ground level (its 2nd percentile). An impact (accelerometer magnitude above IMPACT_G:
DataFlash IMU, ULog sensor_combined, tlog SCALED_IMU/HIGHRES_IMU) ends the airborne stretch it
falls in, whatever the land detector says (a crash in ACRO never trips it: log171 hits the
ground at 239 s at 11 g and lies there until the log ends). Disarmed time is never airborne;
TRANSIENT_S after each takeoff and before each landing are cut (spool-up, ground effect,
touch-down). The arming and disarming gestures (throttle down, yaw full right or left) happen on
the ground and so drop out. After a takeoff inside the log, the vehicle counts as airborne only
GROUND_ALT_M above the level it took off from (where the log says its altitude).
Times are on the log clock [s].
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from mavid.logs.flightlog import FlightLog

TRANSIENT_S = 2.0
IMPACT_G = 4.0  # an accelerometer magnitude above this [g] is an impact (crash, hard landing)
G = 9.80665
THROTTLE_MIN = -0.9
GROUND_ALT_M = 1.0
MAV_LANDED_STATE_IN_AIR = 2
EV_AIRBORNE = {28: True, 18: False, 17: False, 11: False}


@dataclass
class Phases:
    """Airborne, armed intervals [(t0, t1), ...] on the log clock [s], transients cut."""

    intervals: list[tuple[float, float]] = field(default_factory=list)
    source: str = ""
    known: bool = True  # False: nothing in the log tells ground from air (all time is used)

    def mask(self, t_log: np.ndarray) -> np.ndarray:
        """True at the times [s, log clock] inside an airborne interval."""
        t = np.asarray(t_log, dtype=float)
        if not self.known:
            return np.ones(t.size, bool)
        m = np.zeros(t.size, bool)
        for a, b in self.intervals:
            m |= (t >= a) & (t <= b)
        return m

    def airborne_time(self) -> float:
        return float(sum(b - a for a, b in self.intervals))

    def to_dict(self, origin: float = 0.0) -> dict:
        return {"source": self.source, "known": self.known,
                "airborne": [[a - origin, b - origin] for a, b in self.intervals]}


def land_detector(log: FlightLog) -> tuple[np.ndarray, np.ndarray, str] | None:
    """(t [s, log clock], airborne 0/1, source) from the log's own land detector, else None."""
    fn = {"tlog": _tlog, "ulg": _ulog, "bin": _dataflash}.get(log.format)
    return fn(log) if fn else None


def _tlog(log: FlightLog):
    es = log.messages.get("EXTENDED_SYS_STATE")
    if es is None or "landed_state" not in es.fields or es.srcsys is None:
        return None
    es = es.select(es.srcsys == log.sysid) if log.sysid is not None else es
    if not len(es):
        return None
    comp = Counter(es.srccomp.tolist()).most_common(1)[0][0]
    es = es.select(es.srccomp == comp)
    st = es["landed_state"].astype(int)
    if not np.any(st > 0):  # MAV_LANDED_STATE_UNDEFINED throughout
        return None
    return es.t_log, st == MAV_LANDED_STATE_IN_AIR, "EXTENDED_SYS_STATE.landed_state"


def _ulog(log: FlightLog):
    ld = log.messages.get("vehicle_land_detected")
    if ld is None or "landed" not in ld.fields or not len(ld):
        return None
    air = ld["landed"] == 0
    for f in ("maybe_landed", "ground_contact"):
        if f in ld.fields:
            air &= ld[f] == 0
    return ld.t_log, air, "vehicle_land_detected"


def _dataflash(log: FlightLog):
    st = log.messages.get("STAT")
    if st is not None and "Landed" in st.fields and len(st):
        return st.t_log, st["Landed"] == 0, "STAT.Landed"
    ev = log.messages.get("EV")
    if ev is None or "Id" not in ev.fields:
        return None
    ids = ev["Id"].astype(int)
    m = np.isin(ids, list(EV_AIRBORNE))
    if not np.any(np.isin(ids, [18, 28])):
        return None
    t = np.r_[-np.inf, ev.t_log[m]]
    air = np.r_[False, [EV_AIRBORNE[int(i)] for i in ids[m]]]
    return t, air, "EV NOT_LANDED/LAND_COMPLETE/DISARMED"


def impacts(log: FlightLog) -> np.ndarray:
    """Times [s, log clock] where the accelerometer magnitude exceeds IMPACT_G."""
    fmt = log.format
    cands = {"bin": [("IMU", ("AccX", "AccY", "AccZ"), 1.0)],
             "ulg": [("sensor_combined", tuple(f"accelerometer_m_s2[{i}]" for i in range(3)),
                      1.0)],
             "tlog": [("HIGHRES_IMU", ("xacc", "yacc", "zacc"), 1.0),
                      ("SCALED_IMU", ("xacc", "yacc", "zacc"), G / 1000.0)]}.get(fmt, [])
    for name, fields, scale in cands:
        tab = log.messages.get(name)
        if tab is None or not all(f in tab.fields for f in fields) or not len(tab):
            continue
        if fmt == "bin" and "I" in tab.fields and tab["I"].ndim == 1:
            tab = tab.select(tab["I"] == tab["I"].min())
        if tab.srcsys is not None and log.sysid is not None:
            tab = tab.select(tab.srcsys == log.sysid)
        a = np.sqrt(sum(np.asarray(tab[f], dtype=float) ** 2 for f in fields)) * scale
        return tab.t_log[a > IMPACT_G * G]
    return np.zeros(0)


def _held(t: np.ndarray, v: np.ndarray, at: np.ndarray) -> np.ndarray:
    """Zero-order hold of a step series (t, v) at times `at` (before the first: v[0])."""
    i = np.clip(np.searchsorted(t, at, side="right") - 1, 0, t.size - 1)
    return np.asarray(v)[i]


def _intervals(t: np.ndarray, on: np.ndarray) -> list[tuple[float, float]]:
    out = []
    d = np.diff(np.r_[0, on.astype(np.int8), 0])
    for a, b in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1), strict=True):
        out.append((float(t[a]), float(t[b - 1])))
    return out


def flight_phases(log: FlightLog, grid: np.ndarray, *, armed: tuple | None = None,
                  throttle: tuple | None = None, altitude: tuple | None = None,
                  transient: float = TRANSIENT_S, submerged: bool = False) -> Phases:
    """Airborne, armed intervals on the time grid `grid` [s, log clock].

    armed/throttle/altitude: optional (t [s, log clock], values) series: arming state (1/0),
    the normalised throttle stick (-1..1) and the altitude [m] for the fallback detector.
    submerged: a submarine (no ground phase: its armed time counts, no transient cut).
    """
    grid = np.asarray(grid, dtype=float)
    if grid.size < 2:
        return Phases([], "no data", known=False)
    det = None if submerged else land_detector(log)
    if submerged:
        if armed is None or not len(armed[0]):
            return Phases([], "a submarine with no arming record", known=False)
        airborne, source, transient = np.ones(grid.size, bool), "a submarine", 0.0
    elif det is not None:
        t, air, source = det
        order = np.argsort(t, kind="stable")
        airborne = _held(np.asarray(t)[order], np.asarray(air, bool)[order], grid)
    elif throttle is not None and len(throttle[0]) > 1:
        low = _held(np.asarray(throttle[0]), np.asarray(throttle[1]) <= THROTTLE_MIN, grid)
        source = f"throttle at minimum (u <= {THROTTLE_MIN:g})"
        if altitude is not None and len(altitude[0]) > 1:
            alt = np.interp(grid, altitude[0], altitude[1])
            near = alt - np.nanpercentile(altitude[1], 2) <= GROUND_ALT_M
            low &= near
            source += f" with the altitude within {GROUND_ALT_M:g} m of the ground"
        airborne = ~low
    else:
        return Phases([], "nothing in the log tells ground from air", known=False)
    if armed is not None and len(armed[0]):
        airborne &= _held(np.asarray(armed[0]), np.asarray(armed[1]) > 0.5, grid)
        source += "; armed"
    if (not submerged and altitude is not None and len(altitude[0]) > 1 and not airborne[0]
            and airborne.any()):
        # a takeoff inside the log: airborne only GROUND_ALT_M above the level it left from
        alt = np.interp(grid, altitude[0], altitude[1])
        ground = float(np.median(alt[:int(np.argmax(airborne))]))
        airborne &= alt - ground >= GROUND_ALT_M
        source += f"; {GROUND_ALT_M:g} m above the takeoff level"
    hits = impacts(log) if not submerged else np.zeros(0)
    if hits.size:
        for a, b in _intervals(grid, airborne):
            inside = hits[(hits >= a) & (hits <= b)]
            if inside.size:  # the stretch ends at its first impact
                airborne &= ~((grid >= inside[0]) & (grid <= b))
        source += f"; ends at impacts > {IMPACT_G:g} g"
    spans = []
    for a, b in _intervals(grid, airborne):
        lo = a + (transient if a > grid[0] else 0.0)  # a takeoff inside the log
        hi = b - (transient if b < grid[-1] else 0.0)  # a landing inside the log
        if hi > lo:
            spans.append((lo, hi))
    return Phases(spans, source + (f"; {transient:g} s cut after takeoff and before landing"
                                   if transient else ""))
