"""PX4 ULog (.ulg) adapter."""

from __future__ import annotations

import numpy as np

from mavid.channels.clock import log_span
from mavid.channels.rc import calibrate_pwm, rc_map
from mavid.channels.series import Series, clean
from mavid.channels.sources import Sources, heading_frame
from mavid.logs.flightlog import FlightLog, MessageTable

#: body-rate channel -> (vehicle_angular_velocity.xyz index, vehicle_attitude field (old),
#: control_state field (pre-2018)), all rad/s
_BODY_RATE = {"roll_rate": (0, "rollspeed", "roll_rate"),
              "pitch_rate": (1, "pitchspeed", "pitch_rate"),
              "yaw_rate": (2, "yawspeed", "yaw_rate")}


class UlogSources(Sources):
    STICK_MSGS = "manual_control_setpoint, input_rc"
    RESP_MSGS = {
        "roll": "vehicle_attitude, control_state", "pitch": "vehicle_attitude, control_state",
        "yaw_rate": "vehicle_angular_velocity, vehicle_attitude.yawspeed, control_state",
        "roll_rate": "vehicle_angular_velocity, vehicle_attitude.rollspeed, control_state",
        "pitch_rate": "vehicle_angular_velocity, vehicle_attitude.pitchspeed, control_state",
        "altitude": "vehicle_local_position", "climb_rate": "vehicle_local_position",
        "vx": "vehicle_local_position with vehicle_attitude",
        "vy": "vehicle_local_position with vehicle_attitude",
    }

    def __init__(self, log: FlightLog):
        super().__init__(log)
        self.t0 = log_span(log)[0]

    def tab(self, name: str) -> MessageTable | None:
        tab = self.log.messages.get(name)
        return tab if tab is not None and len(tab) > 0 else None

    def stick_candidates(self, axis: str) -> list[Series]:
        out = []
        mcs = self.tab("manual_control_setpoint")
        if mcs is not None:
            t = self.time(mcs)
            f = mcs.fields
            m = "manual_control_setpoint"
            if "roll" in f:  # 2022+ schema: roll, pitch, yaw, throttle all -1..1
                v, label = {"roll": (f["roll"], f"{m}.roll"), "pitch": (-f["pitch"], f"-{m}.pitch"),
                            "yaw": (f["yaw"], f"{m}.yaw"),
                            "throttle": (f["throttle"], f"{m}.throttle")}[axis]
            elif "x" in f:  # x pitch (forward +), y roll, z throttle 0..1, r yaw
                v, label = {"roll": (f["y"], f"{m}.y"), "pitch": (-f["x"], f"-{m}.x"),
                            "yaw": (f["r"], f"{m}.r"),
                            "throttle": (2.0 * f["z"] - 1.0, f"{m}.z (2z-1)")}[axis]
            else:
                v = None
            if v is not None:
                out.append(clean(t, np.clip(v, -1, 1), label))
        rc = self.tab("input_rc")
        if rc is not None:
            rcmap, notes = rc_map(self.log.params, "px4", None)
            ch = rcmap[axis]
            f = f"values[{ch - 1}]"
            if f in rc.fields:
                self.notes.extend(n for n in notes if n not in self.notes)
                u = calibrate_pwm(rc[f], ch, axis, self.log.params)
                out.append(clean(self.time(rc), u, f"input_rc.{f} (RC{ch})"))
        return out

    def armed(self) -> Series | None:
        st = self.tab("vehicle_status")
        if st is None or "arming_state" not in st.fields:
            return None
        return clean(self.time(st), st["arming_state"] == 2, "vehicle_status.arming_state")

    def _att(self) -> tuple[MessageTable, str] | None:
        for name in ("vehicle_attitude", "control_state"):
            tab = self.tab(name)
            if tab is not None and "roll" in tab.fields:
                return tab, name
        return None

    def response_candidates(self, name: str) -> list[Series]:
        out: list[Series] = []
        att = self._att()
        if name in ("roll", "pitch"):
            if att is not None:
                out.append(clean(self.time(att[0]), np.degrees(att[0][name]),
                                  f"{att[1]}.q -> {name}"))
            return out
        if name in _BODY_RATE:  # [deg/s]
            i, att_f, cs_f = _BODY_RATE[name]
            av = self.tab("vehicle_angular_velocity")
            if av is not None and f"xyz[{i}]" in av.fields:
                out.append(clean(self.time(av), np.degrees(av[f"xyz[{i}]"]),
                                  f"vehicle_angular_velocity.xyz[{i}]"))
            for tname, f in (("vehicle_attitude", att_f), ("control_state", cs_f)):
                tab = self.tab(tname)
                if not out and tab is not None and f in tab.fields:
                    out.append(clean(self.time(tab), np.degrees(tab[f]), f"{tname}.{f}"))
            return out
        lp = self.tab("vehicle_local_position")
        if lp is None:
            return out
        t = self.time(lp)
        if name == "altitude":
            out.append(clean(t, -lp["z"], "-vehicle_local_position.z"))
        elif name == "climb_rate":
            out.append(clean(t, -lp["vz"], "-vehicle_local_position.vz"))
        elif att is not None:
            yaw = clean(self.time(att[0]), att[0]["yaw"], f"{att[1]} yaw")
            label = "vehicle_local_position.vx/vy"
            fr = heading_frame(t, lp["vx"], lp["vy"], yaw, label)
            if fr is not None:
                out.append(fr[0] if name == "vx" else fr[1])
        return out

