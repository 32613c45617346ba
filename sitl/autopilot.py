"""The simulated autopilot: physics + pilot + MAVLink 2 (ardupilotmega dialect) behaviour.

Transport- and clock-free: `tick()` advances the simulation by one integration step and queues
the telemetry due at that instant in `out` (broadcast) and `log_only` (records that belong in
the flight log only: the synthetic GCS drop command); `handle(msg)` processes one message from a
client and returns the packed replies. A runner (sitl.lockstep, sitl.realtime) moves the bytes.

Order inside a step at time t = n dt: scheduled drop -> pilot update (every pilot period, from
y(t)) -> telemetry due at t (state at t, sticks applied over [t, t + dt)) -> integrate to
t + dt. So RC_CHANNELS at t shows the stick held from t, and SecondOrder.simulate's
convention (u[n] held over [n dt, (n+1) dt), y[n] at n dt) holds for the logged samples.

Input mapping (as ArduPilot): stick = (pwm - trim)/(max - trim) above trim, (pwm - trim)/(trim -
min) below; MANUAL_CONTROL x -> pitch (reversed: x = +1000 is RC2 low, nose down), y -> roll,
z 0..1000 -> throttle min..max, r -> yaw; RC_CHANNELS_OVERRIDE chan1-8 in us (0 releases the
channel, 65535 leaves it unchanged). Client input per axis times out after
`scenario.client_timeout` seconds back to the built-in pilot.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mav

from mavid.errors import DataError
from sitl.dynamics import Dynamics
from sitl.params import INT32, ParamTable, decode_name
from sitl.programme import NoPilot, ScriptedProgramme, StepPilot
from sitl.scenario import AXES, CHANNELS, KINDS, UNITS, Scenario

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


class Autopilot:
    """One simulated vehicle. `seed` fixes the pilot, its programme and the sensor noise."""

    def __init__(self, sc: Scenario, seed: int = 0, sysid: int = 1, compid: int = 1,
                 start_time: float | None = None, pilot: str | None = None,
                 uid: int | None = None):
        if not (1 <= sysid <= 255 and 0 <= compid <= 255):
            raise DataError(f"sysid must be 1..255 and compid 0..255 (got {sysid}, {compid})")
        if uid is not None and not 0 < uid < 1 << 64:
            raise DataError(f"board uid must be 1..2^64-1 (got {uid})")
        # the board's unique id in AUTOPILOT_VERSION.uid: default "SITL" + sysid
        self.uid = uid if uid is not None else (0x5349544C << 24) | sysid
        self.sc = sc
        self.seed = seed
        self.sysid = sysid
        self.compid = compid
        self.start_time = sc.start_time if start_time is None else float(start_time)
        rng = np.random.default_rng(seed)
        self.dyn = Dynamics(sc, seed)
        self.dt = sc.dt
        self.pilot_every = max(1, int(round(1.0 / (sc.pilot.rate * sc.dt))))
        mode = pilot or sc.pilot.mode
        pilot_rng, noise_seed = np.random.default_rng(rng.integers(2**63)), rng.integers(2**63)
        if mode == "steps":
            self.pilot: StepPilot | ScriptedProgramme | NoPilot = StepPilot(
                sc, pilot_rng, self.pilot_every * sc.dt)
        elif mode == "programme":
            if sc.pilot.programme is None:
                raise DataError(f"scenario {sc.source}: pilot.mode programme needs "
                                "pilot.programme")
            self.pilot = ScriptedProgramme.load(sc.pilot.programme)
        elif mode == "none":
            self.pilot = NoPilot()
        else:
            raise DataError(f"unknown pilot mode {mode!r} (steps, programme, none)")
        self.pilot_mode = mode
        self._noise = np.random.default_rng(noise_seed)
        self._nbuf = self._noise.standard_normal(8192)
        self._ni = 0
        self.mav = mav.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.gcs = mav.MAVLink(None, srcSystem=GCS_SYSID, srcComponent=GCS_COMPID)
        self.armed = True
        self.custom_mode = ALT_HOLD
        self.sticks = [0.0, 0.0, 0.0, 0.0]  # applied, per AXES, quantised to whole us
        self.pwm = [1500] * 18
        self._client: dict[str, tuple[float, float]] = {}  # axis -> (stick, sim time)
        self._override: dict[int, tuple[int, float]] = {}  # rc index -> (pwm, sim time)
        self.out: list[bytes] = []
        self.log_only: list[bytes] = []
        self.events: list[dict] = []  # drop, param changes, commands (for the truth file)
        self.release_source: str | None = None
        self.servo = [0] * 32
        self.energy_mah = 0.0
        self._meas_n = -1
        self._meas: dict[str, float] = {}
        self._param_list_t = -math.inf
        self.params = self._build_params()
        self.default_rates = dict(sc.streams)
        self.interval: dict[str, float] = {}
        self.next_due: dict[str, int] = {}
        for name, hz in sc.streams.items():
            self._set_rate(name, hz)
        self._builders: dict[str, Callable[[], mav.MAVLink_message]] = {
            "HEARTBEAT": self.m_heartbeat, "SYS_STATUS": self.m_sys_status,
            "SYSTEM_TIME": self.m_system_time, "ATTITUDE": self.m_attitude,
            "GLOBAL_POSITION_INT": self.m_global_position_int,
            "LOCAL_POSITION_NED": self.m_local_position_ned, "GPS_RAW_INT": self.m_gps_raw_int,
            "VFR_HUD": self.m_vfr_hud, "RC_CHANNELS": self.m_rc_channels,
            "HOME_POSITION": self.m_home_position,
            "EXTENDED_SYS_STATE": self.m_extended_sys_state,
            "BATTERY_STATUS": self.m_battery_status,
            "AUTOPILOT_VERSION": self.m_autopilot_version,
        }
        self._due_list: list[tuple[int, str]] = []
        self._refresh_due()
        self._refresh_rc()

    # -- clock --------------------------------------------------------------------------------
    @property
    def t(self) -> float:
        """Simulation time since boot [s]."""
        return self.dyn.n * self.dt

    @property
    def boot_ms(self) -> int:
        return int(self.dyn.n * self.dt * 1000.0 + 1e-6) & 0xFFFFFFFF

    def time_usec(self) -> int:
        """Unix time of the simulation clock [us] (tlog timestamps)."""
        return int(round((self.start_time + self.t) * 1e6))

    # -- parameters ---------------------------------------------------------------------------
    def _build_params(self) -> ParamTable:
        sc = self.sc
        p = ParamTable()
        p.add("SYSID_THISMAV", self.sysid, INT32, readonly=True)
        p.add("FRAME_CLASS", 1, INT32, readonly=True)
        p.add("SIM_DT", sc.dt, readonly=True, doc="integration step [s]")
        p.add("SIM_PILOT_HZ", sc.pilot.rate, readonly=True)
        p.add("SIM_DROP_TIME", -1.0 if sc.drop_time is None else sc.drop_time, lo=-1,
              hi=1e6, setter=self._set_drop_time, doc="scheduled release [s], -1 none")
        p.add("SIM_PLD_MASS", sc.payload_mass, lo=0.0, hi=1e3,
              setter=lambda v: self._reconf(None, payload_mass=v), doc="payload mass [kg]")
        p.add("SIM_PLD_ARM", sc.payload_arm, lo=0.0, hi=100.0,
              setter=lambda v: self._reconf(None, payload_arm=v), doc="suspension arm [m]")
        p.add("SIM_PLD_SERVO", sc.payload_servo, INT32, lo=1, hi=32)
        p.add("SIM_PLD_PWM", sc.release_pwm, INT32, lo=800, hi=2200)
        p.add("SIM_PLD_REL", 0, INT32, lo=0, hi=1, setter=self._set_released,
              doc="1 = payload released (set 1 to release)")
        for name in CHANNELS:
            c = sc.channels[name]
            code = PARAM_CODE[name]
            for suffix, attr, lo, hi in (("J", "inertia", 1e-6, 1e6), ("C", "damping", 0, 1e6),
                                         ("K", "stiffness", 1e-6, 1e6),
                                         ("KU", "effectiveness", -1e6, 1e6),
                                         ("DLY", "delay", 0.0, 2.0)):
                p.add(f"SIM_{code}_{suffix}", getattr(c, attr), lo=lo, hi=hi,
                      setter=lambda v, n=name, a=attr: self._reconf(n, **{a: v}))
            p.add(f"SIM_{code}_NSE", c.noise, lo=0.0, hi=1e3,
                  setter=lambda v, n=name: self._reconf(n, noise=v))
        for i, axis in enumerate(AXES, 1):
            p.add(RCMAP[axis], i, INT32, lo=1, hi=16)
        for ch in range(1, 17):
            p.add(f"RC{ch}_MIN", 1000, INT32, lo=800, hi=2200)
            p.add(f"RC{ch}_TRIM", 1500, INT32, lo=800, hi=2200)
            p.add(f"RC{ch}_MAX", 2000, INT32, lo=800, hi=2200)
        return p

    def _reconf(self, name: str | None, **changes: float) -> None:
        self.dyn.reconfigure(name, **changes)

    def _set_drop_time(self, v: float) -> None:
        self.sc = self.sc.with_(drop_time=None if v < 0 else v)

    def _set_released(self, v: float) -> None:
        if v >= 1 and not self.dyn.released:
            self._release("param SIM_PLD_REL", announce=True)

    def param_value_msg(self, name: str) -> mav.MAVLink_message:
        p = self.params.get(name)
        assert p is not None
        return mav.MAVLink_param_value_message(p.name.encode(), p.value, p.ptype,
                                               len(self.params), self.params.index(p))

    def all_param_packets(self) -> list[bytes]:
        return [self.param_value_msg(p.name).pack(self.mav) for p in self.params]

    # -- streams ------------------------------------------------------------------------------
    def _set_rate(self, name: str, hz: float) -> None:
        if hz <= 0:
            self.interval[name] = 0.0
            self.next_due.pop(name, None)
        else:
            every = max(1, int(round(1.0 / (hz * self.dt))))
            self.interval[name] = every * self.dt
            nd = self.dyn.n
            self.next_due[name] = nd

    def _refresh_due(self) -> None:
        self._due_list = sorted((n, name) for name, n in self.next_due.items())
        self._next_any = self._due_list[0][0] if self._due_list else 1 << 62

    # -- simulation step ----------------------------------------------------------------------
    def _release(self, source: str, announce: bool) -> bool:
        if not self.dyn.release():
            return False
        self.release_source = source
        self.params.get("SIM_PLD_REL").value = 1.0
        self.events.append({"t": self.t, "event": "payload_release", "source": source,
                            "announced": announce})
        if announce:
            self.out.append(self.statustext("Payload released", mav.MAV_SEVERITY_INFO))
        return True

    def _scheduled_drop(self) -> None:
        if self.sc.drop_event_in_log:
            # As a GCS operator would: DO_GRIPPER release from sysid 255, logged like a GCS
            # records its own uplink; the vehicle handles it like any command.
            cmd = mav.MAVLink_command_long_message(self.sysid, self.compid,
                                                   mav.MAV_CMD_DO_GRIPPER, 0, 1,
                                                   mav.GRIPPER_ACTION_RELEASE, 0, 0, 0, 0, 0)
            buf = cmd.pack(self.gcs)
            self.log_only.append(buf)
            parsed = mav.MAVLink(None).parse_char(buf)
            for reply in self.handle(parsed, source="scenario drop_time"):
                self.out.append(reply)
        else:
            self._release("scenario drop_time (silent)", announce=False)

    def _refresh_rc(self) -> None:
        """Cache the RCMAP_* / RCn_* parameters used on every stick update."""
        v = self.params.value
        self._axis_rc = [int(v(RCMAP[a])) - 1 for a in AXES]
        self._lim = [(v(f"RC{n}_MIN"), v(f"RC{n}_TRIM"), v(f"RC{n}_MAX")) for n in range(1, 17)]
        self._lim += [(1000.0, 1500.0, 2000.0)] * 2

    def _apply_pilot(self, n: int) -> None:
        pilot_tick = n % self.pilot_every == 0
        if not (pilot_tick or self._client or self._override):
            return
        t = self.t
        timeout = self.sc.client_timeout
        if pilot_tick:
            for i, axis in enumerate(AXES):
                c = self._client.get(axis)
                if c is not None and t - c[1] > timeout:
                    del self._client[axis]  # timed out: back to the built-in pilot, which
                    resume = getattr(self.pilot, "resume", None)  # takes the stick as it is
                    if resume is not None:
                        resume(axis, self.sticks[i])
        sticks = self.pilot.update(t, self.dyn.outputs()) if pilot_tick else None
        for i, axis in enumerate(AXES):
            c = self._client.get(axis)
            if c is not None and t - c[1] <= timeout:
                s = c[0]
            elif sticks is not None:
                s = sticks[axis]
            else:
                continue
            # The radio sends whole microseconds: the plant sees the quantised stick.
            rc = self._axis_rc[i]
            self.pwm[rc] = pw = self._stick_to_pwm(rc, s)
            self.sticks[i] = self._pwm_to_stick(rc, pw)
        for rc, (pw, ts) in list(self._override.items()):
            if t - ts > timeout:
                del self._override[rc]
                if rc not in self._axis_rc:
                    self.pwm[rc] = 1500
            elif rc not in self._axis_rc:
                self.pwm[rc] = pw

    def _stick_to_pwm(self, rc: int, s: float) -> int:
        lo, tr, hi = self._lim[rc]
        s = min(1.0, max(-1.0, s))
        return int(round(tr + s * (hi - tr) if s >= 0 else tr + s * (tr - lo)))

    def _pwm_to_stick(self, rc: int, pw: float) -> float:
        lo, tr, hi = self._lim[rc]
        if pw >= tr:
            return min(1.0, (pw - tr) / (hi - tr)) if hi > tr else 0.0
        return max(-1.0, (pw - tr) / (tr - lo)) if tr > lo else 0.0

    def tick(self) -> None:
        """One integration step: queue the telemetry due now, then advance by dt."""
        n = self.dyn.n
        dt = self.sc.drop_time
        if dt is not None and not self.dyn.released and self.t >= dt - 0.5 * self.dt:
            self._scheduled_drop()
        self._apply_pilot(n)
        if n >= self._next_any:
            self._emit_due(n)
        self.dyn.step(self.sticks)
        self.energy_mah += 15.0 * self.dt / 3.6  # 15 A hover current

    def _emit_due(self, n: int) -> None:
        changed = False
        out = self.out
        for due, name in self._due_list:
            if due > n:
                break
            out.append(self._builders[name]().pack(self.mav))
            self.next_due[name] = n + int(round(self.interval[name] / self.dt))
            changed = True
        if changed:
            self._refresh_due()

    # -- measurements -------------------------------------------------------------------------
    def _gauss(self) -> float:
        i = self._ni
        if i >= 8192:
            self._nbuf = self._noise.standard_normal(8192)
            i = 0
        self._ni = i + 1
        return float(self._nbuf[i])

    def meas(self) -> dict[str, float]:
        """Sensor readings at this step (noisy, shared by every message sent at this step)."""
        n = self.dyn.n
        if n == self._meas_n:
            return self._meas
        d = self.dyn
        s = d.sims
        g = self._gauss
        sp = d.specs
        m = {c: s[c].y + sp[c].noise * g() for c in CHANNELS}
        m["roll_rate"] = s["roll"].v
        m["pitch_rate"] = s["pitch"].v
        m["climb"] = s["altitude"].v + sp["altitude"].noise * g()
        cps, sps = math.cos(d.psi), math.sin(d.psi)
        m["vn"] = m["forward"] * cps - m["lateral"] * sps
        m["ve"] = m["forward"] * sps + m["lateral"] * cps
        self._meas_n = n
        self._meas = m
        return m

    def _latlon(self) -> tuple[int, int]:
        sc = self.sc
        lat = sc.home_lat + math.degrees(self.dyn.north / EARTH_RADIUS)
        lon = sc.home_lon + math.degrees(self.dyn.east / (EARTH_RADIUS
                                                          * math.cos(math.radians(sc.home_lat))))
        return _i(lat * 1e7, -900000000, 900000000), _i(lon * 1e7, -1800000000, 1800000000)

    # -- message builders ---------------------------------------------------------------------
    def m_heartbeat(self):
        base = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mav.MAV_MODE_FLAG_STABILIZE_ENABLED \
            | mav.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        if self.armed:
            base |= mav.MAV_MODE_FLAG_SAFETY_ARMED
        return mav.MAVLink_heartbeat_message(
            mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_ARDUPILOTMEGA, base, self.custom_mode,
            mav.MAV_STATE_ACTIVE if self.armed else mav.MAV_STATE_STANDBY, 3)

    def _battery(self) -> tuple[int, int, int]:
        """(voltage mV, current cA, remaining %)"""
        cap = 5000.0
        rem = max(0.0, 1.0 - self.energy_mah / cap)
        cell = 3.5 + 0.7 * rem
        return int(cell * 1000 * self.sc.battery_cells), 1500, int(rem * 100)

    def m_sys_status(self):
        mv, ca, rem = self._battery()
        return mav.MAVLink_sys_status_message(SENSORS, SENSORS, SENSORS, 250, mv, ca, rem,
                                              0, 0, 0, 0, 0, 0)

    def m_system_time(self):
        return mav.MAVLink_system_time_message(self.time_usec(), self.boot_ms)

    def m_attitude(self):
        m = self.meas()
        return mav.MAVLink_attitude_message(self.boot_ms, m["roll"], m["pitch"], self.dyn.psi,
                                            m["roll_rate"], m["pitch_rate"], m["yaw_rate"])

    def m_global_position_int(self):
        m = self.meas()
        lat, lon = self._latlon()
        alt = self.sc.hold_alt + m["altitude"]
        hdg = _i(math.degrees(self.dyn.psi) % 360.0 * 100, 0, 35999)
        return mav.MAVLink_global_position_int_message(
            self.boot_ms, lat, lon, _i((self.sc.home_alt + alt) * 1000, -2**31, 2**31 - 1),
            _i(alt * 1000, -2**31, 2**31 - 1), _i(m["vn"] * 100, -32768, 32767),
            _i(m["ve"] * 100, -32768, 32767), _i(-m["climb"] * 100, -32768, 32767), hdg)

    def m_local_position_ned(self):
        m = self.meas()
        return mav.MAVLink_local_position_ned_message(
            self.boot_ms, self.dyn.north, self.dyn.east, -(self.sc.hold_alt + m["altitude"]),
            m["vn"], m["ve"], -m["climb"])

    def m_gps_raw_int(self):
        m = self.meas()
        lat, lon = self._latlon()
        alt = self.sc.home_alt + self.sc.hold_alt + m["altitude"]
        gs = math.hypot(m["vn"], m["ve"])
        cog = _i(math.degrees(math.atan2(m["ve"], m["vn"])) % 360.0 * 100, 0, 35999)
        return mav.MAVLink_gps_raw_int_message(
            self.time_usec(), mav.GPS_FIX_TYPE_3D_FIX, lat, lon, _i(alt * 1000, -2**31, 2**31 - 1),
            80, 120, _i(gs * 100, 0, 65534), cog, 12)

    def m_vfr_hud(self):
        m = self.meas()
        gs = math.hypot(m["vn"], m["ve"])
        thr = _i((self.sticks[2] + 1.0) * 50.0, 0, 100)
        return mav.MAVLink_vfr_hud_message(
            gs, gs, _i(math.degrees(self.dyn.psi) % 360.0, 0, 359), thr,
            self.sc.home_alt + self.sc.hold_alt + m["altitude"], m["climb"])

    def m_rc_channels(self):
        return mav.MAVLink_rc_channels_message(self.boot_ms, 16, *self.pwm[:16], 0, 0, 255)

    def m_home_position(self):
        sc = self.sc
        return mav.MAVLink_home_position_message(
            _i(sc.home_lat * 1e7, -900000000, 900000000),
            _i(sc.home_lon * 1e7, -1800000000, 1800000000), _i(sc.home_alt * 1000, -2**31,
                                                                2**31 - 1),
            0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, self.time_usec())

    def m_extended_sys_state(self):
        return mav.MAVLink_extended_sys_state_message(mav.MAV_VTOL_STATE_UNDEFINED,
                                                      mav.MAV_LANDED_STATE_IN_AIR)

    def m_battery_status(self):
        mv, ca, rem = self._battery()
        cells = self.sc.battery_cells
        per = mv // cells
        volts = [per] * min(cells, 10) + [65535] * (10 - min(cells, 10))
        return mav.MAVLink_battery_status_message(
            0, mav.MAV_BATTERY_FUNCTION_ALL, mav.MAV_BATTERY_TYPE_LIPO, 32767, volts, ca,
            int(self.energy_mah), -1, rem, 0, mav.MAV_BATTERY_CHARGE_STATE_OK, [0, 0, 0, 0],
            0, 0)

    def m_autopilot_version(self):
        uid = self.uid
        return mav.MAVLink_autopilot_version_message(
            CAPABILITIES, FW_VERSION, 0, 0, 0, b"mavidsim", b"\0" * 8, b"\0" * 8, 0x1209,
            0x5741, uid & 0xFFFFFFFFFFFFFFFF, [0] * 18)

    def statustext(self, text: str, severity: int) -> bytes:
        return mav.MAVLink_statustext_message(severity, text.encode()[:50], 0, 0).pack(self.mav)

    # -- incoming messages --------------------------------------------------------------------
    def _for_me(self, target_system: int, target_component: int | None = None) -> bool:
        if target_system not in (0, self.sysid):
            return False
        return target_component is None or target_component in (0, self.compid)

    def handle(self, msg: mav.MAVLink_message, source: str = "client") -> list[bytes]:
        """Process one message from a client; returns the packed replies (possibly none)."""
        if msg is None:
            return []
        kind = msg.get_type()
        fn = getattr(self, "on_" + kind, None)
        if fn is None:
            return []
        out: list[mav.MAVLink_message | bytes] = fn(msg, source) or []
        return [o if isinstance(o, bytes) else o.pack(self.mav) for o in out]

    def on_HEARTBEAT(self, msg, source):
        return []

    def on_TIMESYNC(self, msg, source):
        if msg.tc1 == 0:
            return [mav.MAVLink_timesync_message(int(self.t * 1e9), msg.ts1)]
        return []

    def on_PING(self, msg, source):
        if msg.target_system == 0:
            return [mav.MAVLink_ping_message(msg.time_usec, msg.seq, msg.get_srcSystem(),
                                             msg.get_srcComponent())]
        return []

    def on_PARAM_REQUEST_LIST(self, msg, source):
        if not self._for_me(msg.target_system):
            return []
        # A flood of list requests would otherwise multiply the traffic; one list per 0.5 s.
        if self.t - self._param_list_t < 0.5 and self._param_list_t >= 0:
            return []
        self._param_list_t = self.t
        return self.all_param_packets()

    def on_PARAM_REQUEST_READ(self, msg, source):
        if not self._for_me(msg.target_system):
            return []
        if msg.param_index >= 0:
            p = self.params.by_index(msg.param_index)
        else:
            p = self.params.get(decode_name(msg.param_id))
        return [self.param_value_msg(p.name)] if p is not None else []

    def on_PARAM_SET(self, msg, source):
        if not self._for_me(msg.target_system):
            return []
        name = decode_name(msg.param_id)
        p, changed = self.params.set(name, float(msg.param_value))
        if p is None:
            return []
        if changed:
            self.events.append({"t": self.t, "event": "param_set", "name": name,
                                "value": p.value})
            self._refresh_rc()
        return [self.param_value_msg(name)]

    def on_MISSION_REQUEST_LIST(self, msg, source):
        if not self._for_me(msg.target_system):
            return []
        return [mav.MAVLink_mission_count_message(msg.get_srcSystem(), msg.get_srcComponent(),
                                                  0, msg.mission_type)]

    def _mission_ack(self, msg, result):
        return [mav.MAVLink_mission_ack_message(msg.get_srcSystem(), msg.get_srcComponent(),
                                                result, getattr(msg, "mission_type", 0))]

    def on_MISSION_REQUEST_INT(self, msg, source):
        if not self._for_me(msg.target_system):
            return []
        return self._mission_ack(msg, mav.MAV_MISSION_INVALID_SEQUENCE)

    on_MISSION_REQUEST = on_MISSION_REQUEST_INT

    def on_MISSION_COUNT(self, msg, source):
        if not self._for_me(msg.target_system):
            return []
        return self._mission_ack(msg, mav.MAV_MISSION_ACCEPTED if msg.count == 0
                                 else mav.MAV_MISSION_UNSUPPORTED)

    def on_MISSION_CLEAR_ALL(self, msg, source):
        if not self._for_me(msg.target_system):
            return []
        return self._mission_ack(msg, mav.MAV_MISSION_ACCEPTED)

    def on_MANUAL_CONTROL(self, msg, source):
        if msg.target != self.sysid:
            return []
        t = self.t

        def axis(v, lo, hi):
            if v == 32767 or v != v:  # INT16_MAX: axis not valid
                return None
            return min(hi, max(lo, v))

        x = axis(msg.x, -1000, 1000)
        y = axis(msg.y, -1000, 1000)
        z = axis(msg.z, 0, 1000)
        r = axis(msg.r, -1000, 1000)
        if x is not None:
            self._client["pitch"] = (-x / 1000.0, t)
        if y is not None:
            self._client["roll"] = (y / 1000.0, t)
        if z is not None:
            self._client["throttle"] = ((z - 500.0) / 500.0, t)
        if r is not None:
            self._client["yaw"] = (r / 1000.0, t)
        return []

    def on_RC_CHANNELS_OVERRIDE(self, msg, source):
        if not self._for_me(msg.target_system):
            return []
        t = self.t
        by_rc = {rc: a for rc, a in zip(self._axis_rc, AXES, strict=True)}
        for i in range(18):
            v = getattr(msg, f"chan{i + 1}_raw")
            if v == 65535 or (i >= 8 and v == 0):
                continue
            if v == 0:  # release to the built-in pilot
                self._override.pop(i, None)
                if i in by_rc:
                    self._client.pop(by_rc[i], None)
                continue
            if not 800 <= v <= 2200:
                continue  # nonsense pulse width: ignored
            if i in by_rc:
                self._client[by_rc[i]] = (self._pwm_to_stick(i, v), t)
            else:
                self._override[i] = (int(v), t)
        return []

    def on_COMMAND_LONG(self, msg, source):
        return self._command(msg, [msg.param1, msg.param2, msg.param3, msg.param4,
                                   msg.param5, msg.param6, msg.param7], source)

    def on_COMMAND_INT(self, msg, source):
        return self._command(msg, [msg.param1, msg.param2, msg.param3, msg.param4,
                                   float(msg.x), float(msg.y), msg.z], source)

    def _ack(self, msg, result: int, param2: int = 0) -> mav.MAVLink_message:
        return mav.MAVLink_command_ack_message(msg.command, result, 0, param2,
                                               msg.get_srcSystem(), msg.get_srcComponent())

    def _command(self, msg, p: list[float], source: str) -> list:
        if not self._for_me(msg.target_system, msg.target_component):
            return []
        cmd = msg.command
        A = mav.MAV_RESULT_ACCEPTED
        try:
            if cmd == mav.MAV_CMD_REQUEST_MESSAGE:
                return self._request_message(msg, p[0])
            if cmd == mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
                return [self._ack(msg, A), self.m_autopilot_version()]
            if cmd == mav.MAV_CMD_SET_MESSAGE_INTERVAL:
                return self._set_message_interval(msg, p[0], p[1])
            if cmd == mav.MAV_CMD_GET_MESSAGE_INTERVAL:
                name = ID_NAMES.get(_i(p[0], -1, 1 << 24))
                if name is None or name not in self.interval:
                    return [self._ack(msg, mav.MAV_RESULT_DENIED)]
                iv = self.interval[name]
                return [self._ack(msg, A), mav.MAVLink_message_interval_message(
                    MSG_IDS[name], int(iv * 1e6) if iv > 0 else -1)]
            if cmd == mav.MAV_CMD_DO_GRIPPER:
                action = p[1]
                if action == mav.GRIPPER_ACTION_RELEASE:
                    if not self._release(f"{source}: MAV_CMD_DO_GRIPPER", announce=True):
                        self.out.append(self.statustext("Payload already released",
                                                        mav.MAV_SEVERITY_INFO))
                    return [self._ack(msg, A)]
                if action == mav.GRIPPER_ACTION_GRAB:
                    return [self._ack(msg, A if not self.dyn.released
                                      else mav.MAV_RESULT_DENIED)]
                return [self._ack(msg, mav.MAV_RESULT_DENIED)]
            if cmd == mav.MAV_CMD_DO_SET_SERVO:
                servo, pwm = p[0], p[1]
                if not (math.isfinite(servo) and math.isfinite(pwm) and 1 <= servo <= 32
                        and 0 <= pwm <= 3000):
                    return [self._ack(msg, mav.MAV_RESULT_DENIED)]
                s = int(servo)
                self.servo[s - 1] = int(pwm)
                if (s == int(self.params.value("SIM_PLD_SERVO"))
                        and pwm >= self.params.value("SIM_PLD_PWM")):
                    self._release(f"{source}: MAV_CMD_DO_SET_SERVO {s}", announce=True)
                return [self._ack(msg, A)]
            if cmd == mav.MAV_CMD_COMPONENT_ARM_DISARM:
                self.armed = p[0] == 1.0
                return [self._ack(msg, A)]
            if cmd == mav.MAV_CMD_DO_SET_MODE:
                if math.isfinite(p[1]) and 0 <= p[1] < 2**32:
                    self.custom_mode = int(p[1])
                    return [self._ack(msg, A)]
                return [self._ack(msg, mav.MAV_RESULT_DENIED)]
        except (ValueError, OverflowError, TypeError):
            return [self._ack(msg, mav.MAV_RESULT_DENIED)]
        return [self._ack(msg, mav.MAV_RESULT_UNSUPPORTED)]

    def _request_message(self, msg, mid: float) -> list:
        name = ID_NAMES.get(_i(mid, -1, 1 << 24))
        if name is None:
            if _i(mid, -1, 1 << 24) == mav.MAVLINK_MSG_ID_PARAM_VALUE:
                return [self._ack(msg, mav.MAV_RESULT_ACCEPTED)] + self.all_param_packets()
            return [self._ack(msg, mav.MAV_RESULT_DENIED)]
        return [self._ack(msg, mav.MAV_RESULT_ACCEPTED), self._builders[name]()]

    def _set_message_interval(self, msg, mid: float, interval_us: float) -> list:
        name = ID_NAMES.get(_i(mid, -1, 1 << 24))
        if name is None or name == "AUTOPILOT_VERSION" or not math.isfinite(interval_us):
            return [self._ack(msg, mav.MAV_RESULT_DENIED)]
        if interval_us == 0:
            hz = self.default_rates.get(name, 0.0)
        elif interval_us < 0:
            hz = 0.0
        else:
            hz = min(1e6 / interval_us, 1.0 / self.dt)
        self._set_rate(name, hz)
        self._refresh_due()
        return [self._ack(msg, mav.MAV_RESULT_ACCEPTED)]

    # -- ground truth -------------------------------------------------------------------------
    def truth(self) -> dict:
        """Ground truth of this flight (JSON-ready)."""
        sc = self.sc
        d = self.dyn
        chans = {}
        for name in CHANNELS:
            spec = d.specs[name]
            pre, post = d.models[name]
            rc = int(self.params.value(RCMAP[spec.axis]))
            bias = sc.hold_alt if name == "altitude" else 0.0
            if d.wind is not None:  # the mean wind's force: y = F / stiffness at rest
                bias += pre.k * float(d.wind.mean[CHANNELS.index(name)])

            def desc(m, sign=spec.sign, bias=bias):
                return {"T": m.T, "zeta": m.zeta, "k": m.k * sign, "delay": m.delay,
                        "bias": bias}

            chans[name] = {
                "kind": KINDS[name], "units": UNITS[name], "axis": spec.axis,
                "rc_channel": rc, "sign": spec.sign,
                "input": f"u = (RC_CHANNELS.chan{rc}_raw - 1500) / 500 (stick -1..1)",
                "output": OUTPUT_FIELD[name],
                "noise_std": spec.noise,
                "actuator_lag": spec.lag,
                "physical": {"inertia": spec.inertia, "damping": spec.damping,
                             "stiffness": spec.stiffness, "effectiveness": spec.effectiveness,
                             "arm": (spec.arm if spec.arm is not None else d.payload_arm)
                             if KINDS[name] == "angular" else None},
                "before": desc(pre),
                "after": desc(post if d.released else pre),
                "released_model": desc(post),
            }
        pil = self.pilot
        truth = {
            "format": "mavid-sitl-truth/1",
            "scenario": sc.name, "scenario_source": sc.source, "seed": self.seed,
            "sysid": self.sysid, "compid": self.compid, "uid": f"{self.uid:016x}",
            "start_time_unix": self.start_time, "duration": self.t, "dt": self.dt,
            "pilot": {"mode": self.pilot_mode, "rate_hz": 1.0 / (self.pilot_every * self.dt)},
            "drop": {"time": d.release_time, "scheduled_time": sc.drop_time,
                     "source": self.release_source, "event_in_log": bool(
                         self.release_source and "silent" not in self.release_source)},
            "payload": {"mass": d.payload_mass, "arm": d.payload_arm,
                        "servo": int(self.params.value("SIM_PLD_SERVO"))},
            "channels": chans,
            "events": self.events,
            "streams_hz": {k: (1.0 / v if v > 0 else 0.0) for k, v in self.interval.items()},
        }
        if d.wind is not None:
            truth["wind"] = d.wind.truth()
        if isinstance(pil, StepPilot):
            truth["pilot"]["operator"] = dict(pil.operator_params.__dict__)
            truth["pilot"]["references"] = pil.references()
            truth["pilot"]["segments"] = [{"channel": g.channel, "t0": g.t0, "t1": g.t1,
                                           "kind": g.kind} for g in pil.segments]
            truth["pilot"]["excitations"] = pil.excitations()
        return truth
