"""ArduPilot DataFlash (.bin) and legacy PX4 .px4log adapter."""

from __future__ import annotations

import numpy as np

from mavid.channels.clock import log_span
from mavid.channels.rc import rc_map
from mavid.channels.series import Series, clean
from mavid.channels.sources import Sources, heading_frame
from mavid.logs.flightlog import FlightLog, MessageTable

#: body-rate channel -> (sdlog2 ATT field, ArduPilot IMU gyro field), both rad/s
_GYRO = {"roll_rate": ("RollRate", "GyrX"), "pitch_rate": ("PitchRate", "GyrY"),
         "yaw_rate": ("YawRate", "GyrZ")}
_EKF_TYPES = ("XKF1", "NKF1", "EKF1")


class DataflashSources(Sources):
    STICK_MSGS = "RCIN (ArduPilot), RC (PX4 sdlog2)"
    RESP_MSGS = {
        "roll": "ATT", "pitch": "ATT", "yaw_rate": "IMU, ATT.YawRate",
        "roll_rate": "IMU, ATT.RollRate", "pitch_rate": "IMU, ATT.PitchRate",
        "altitude": "CTUN.Alt, POS, XKF1/NKF1/EKF1, LPOS", "climb_rate": "CTUN.CRt, EKF VD, LPOS",
        "vx": "XKF1/NKF1/EKF1 or LPOS with ATT", "vy": "XKF1/NKF1/EKF1 or LPOS with ATT",
    }

    def __init__(self, log: FlightLog):
        super().__init__(log)
        self.t0 = log_span(log)[0]
        att = log.messages.get("ATT")
        # sdlog2 (.px4log) ATT has quaternion columns and angles in rad
        self.px4 = att is not None and "qw" in att.fields

    def tab(self, name: str) -> MessageTable | None:
        tab = self.log.messages.get(name)
        if tab is None or len(tab) < 2:
            return None
        for inst in ("C", "I"):  # EKF core / sensor instance: keep the first one
            if inst in tab.fields and tab[inst].ndim == 1:
                tab = tab.select(tab[inst] == tab[inst].min())
                break
        return tab

    def stick_candidates(self, axis: str) -> list[Series]:
        if self.px4:
            rc = self.tab("RC")
            if rc is None:
                return []
            rcmap, notes = rc_map(self.log.params, "px4", None)
            self.notes.extend(n for n in notes if n not in self.notes)
            f = f"Ch{rcmap[axis] - 1}"
            if f not in rc.fields:
                return []
            v = rc[f].astype(float)  # already normalised -1..1 by PX4
            if axis == "pitch":
                v = -v
            return [clean(self.time(rc), np.clip(v, -1, 1), f"RC.{f}")]
        rcin = self.tab("RCIN")
        return [] if rcin is None else self.rc_candidates([(rcin, "C{n}", "RCIN")], axis,
                                                          "ardupilot")

    def armed(self) -> Series | None:
        if self.px4:
            st = self.tab("STAT")
            if st is None or "ArmS" not in st.fields:
                return None
            return clean(self.time(st), st["ArmS"] == 2, "STAT.ArmS")  # ARMING_STATE_ARMED
        arm = self.tab("ARM")
        if arm is not None and "ArmState" in arm.fields:
            return clean(self.time(arm), arm["ArmState"] > 0, "ARM.ArmState")
        ev = self.log.messages.get("EV")
        if ev is None or not len(ev):
            return None
        ids = ev["Id"].astype(int)
        m = (ids == 10) | (ids == 11)  # LogEvent ARMED / DISARMED
        if not m.any():
            return None
        t, state = self.time(ev)[m], ids[m] == 10
        # before the first change the vehicle is in the opposite state
        return clean(np.r_[-1e9, t], np.r_[not state[0], state], "EV armed/disarmed")

    def yaw(self) -> Series | None:
        att = self.tab("ATT")
        if att is None:
            return None
        yaw = att["Yaw"].astype(float)
        return clean(self.time(att), yaw if self.px4 else np.radians(yaw), "ATT.Yaw")

    def response_candidates(self, name: str) -> list[Series]:
        att = self.tab("ATT")
        out: list[Series] = []
        if name in ("roll", "pitch"):
            if att is not None:
                f = name.capitalize()
                v = att[f].astype(float)
                out.append(clean(self.time(att), np.degrees(v) if self.px4 else v, f"ATT.{f}"))
            return out
        if name in _GYRO:  # body rates [deg/s]
            px4_f, gyro = _GYRO[name]
            if self.px4 and att is not None and px4_f in att.fields:
                return [clean(self.time(att), np.degrees(att[px4_f]), f"ATT.{px4_f}")]
            imu = self.tab("IMU")
            if imu is not None and gyro in imu.fields:
                out.append(clean(self.time(imu), np.degrees(imu[gyro]), f"IMU.{gyro}"))
            return out
        lpos = self.tab("LPOS")
        ekf = next((self.tab(n) for n in _EKF_TYPES if self.tab(n) is not None), None)
        ekf_name = next((n for n in _EKF_TYPES if self.tab(n) is not None), "")
        ctun = self.tab("CTUN")
        if name == "altitude":
            if ctun is not None and "Alt" in ctun.fields:
                out.append(clean(self.time(ctun), ctun["Alt"], "CTUN.Alt"))
            pos = self.tab("POS")
            if not out and pos is not None and "RelHomeAlt" in pos.fields:
                out.append(clean(self.time(pos), pos["RelHomeAlt"], "POS.RelHomeAlt"))
            if not out and ekf is not None and "PD" in ekf.fields:
                out.append(clean(self.time(ekf), -ekf["PD"], f"-{ekf_name}.PD"))
            if lpos is not None:
                out.append(clean(self.time(lpos), -lpos["Z"], "-LPOS.Z"))
        elif name == "climb_rate":
            if ctun is not None and "CRt" in ctun.fields and "Alt" in ctun.fields:
                out.append(clean(self.time(ctun), ctun["CRt"] * 1e-2, "CTUN.CRt"))  # cm/s
            elif ekf is not None and "VD" in ekf.fields:
                out.append(clean(self.time(ekf), -ekf["VD"], f"-{ekf_name}.VD"))
            if lpos is not None:
                out.append(clean(self.time(lpos), -lpos["VZ"], "-LPOS.VZ"))
        elif name in ("vx", "vy"):
            yaw = self.yaw()
            for tab, fn, fe, label in ((ekf, "VN", "VE", f"{ekf_name}.VN/VE"),
                                       (lpos, "VX", "VY", "LPOS.VX/VY")):
                if tab is None or fn not in tab.fields:
                    continue
                fr = heading_frame(self.time(tab), tab[fn], tab[fe], yaw, label)
                if fr is not None:
                    out.append(fr[0] if name == "vx" else fr[1])
        return out


