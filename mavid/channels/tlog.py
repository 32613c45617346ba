"""MAVLink telemetry log (.tlog) adapter."""

from __future__ import annotations

from collections import Counter

import numpy as np

from mavid.channels.clock import boot_to_arrival
from mavid.channels.mavlink import (
    ATTITUDE_RESPONSES,
    POSITION_FIELDS,
    POSITION_MESSAGES,
    RC_MESSAGES,
    VELOCITY_MESSAGES,
    armed_of,
    attitude_response,
    manual_control_sticks,
    manual_control_z_range,
    position_response,
    rc_stick,
    rc_stick_channel,
    velocity_label,
)
from mavid.channels.series import Series, clean
from mavid.channels.sources import Sources, heading_frame
from mavid.logs.flightlog import FlightLog, MessageTable
from mavid.logs.vehicle import MAV_AUTOPILOT_INVALID


class TlogSources(Sources):
    STICK_MSGS = "RC_CHANNELS, RC_CHANNELS_RAW, MANUAL_CONTROL (from the vehicle / for it)"
    RESP_MSGS = {
        "roll": "ATTITUDE", "pitch": "ATTITUDE", "yaw_rate": "ATTITUDE",
        "roll_rate": "ATTITUDE", "pitch_rate": "ATTITUDE",
        "altitude": "GLOBAL_POSITION_INT, LOCAL_POSITION_NED, VFR_HUD",
        "climb_rate": "GLOBAL_POSITION_INT, LOCAL_POSITION_NED, VFR_HUD",
        "vx": "LOCAL_POSITION_NED or GLOBAL_POSITION_INT with ATTITUDE",
        "vy": "LOCAL_POSITION_NED or GLOBAL_POSITION_INT with ATTITUDE",
    }

    def __init__(self, log: FlightLog):
        super().__init__(log)
        self.t0 = min(float(np.min(t.t_log)) for t in log.messages.values() if len(t))
        self.sysid = log.sysid
        self._tabs: dict[str, MessageTable | None] = {}

    def tab(self, name: str) -> MessageTable | None:
        """The vehicle's rows of a message type (its most frequent component)."""
        if name not in self._tabs:
            tab = self.log.messages.get(name)
            if tab is not None and tab.srcsys is not None and self.sysid is not None:
                tab = tab.select(tab.srcsys == self.sysid)
                if len(tab) and tab.srccomp is not None:
                    comp = Counter(tab.srccomp.tolist()).most_common(1)[0][0]
                    tab = tab.select(tab.srccomp == comp)
            self._tabs[name] = tab if tab is not None and len(tab) > 1 else None
        return self._tabs[name]

    def time(self, tab: MessageTable) -> np.ndarray:
        if "time_boot_ms" in tab.fields:
            mapped = boot_to_arrival(tab.t_log, tab["time_boot_ms"].astype(float) * 1e-3)
            if mapped is not None:
                return mapped - self.t0
        return tab.t_log - self.t0

    def series(self, tab: MessageTable, v: np.ndarray, source: str) -> Series:
        s = clean(self.time(tab), v, source)
        s.vehicle_clock = "time_boot_ms" in tab.fields
        return s

    def stick_candidates(self, axis: str) -> list[Series]:
        params = self.log.params
        ch, notes = rc_stick_channel(axis, params, self.log.vehicle_type)
        self.notes.extend(n for n in notes if n not in self.notes)
        out = []
        for name in RC_MESSAGES:
            tab = self.tab(name)
            f = f"chan{ch}_raw"
            if tab is not None and f in tab.fields:
                out.append(clean(self.time(tab), rc_stick(tab[f], ch, axis, params),
                                 f"{name}.{f} (RC{ch})"))
        mc = self.manual_control()
        if mc is not None:
            out.append(mc[axis])
        return out

    def manual_control_table(self) -> MessageTable | None:
        """MANUAL_CONTROL aimed at the vehicle (usually sent by the GCS, system 255), from its
        most frequent sender."""
        tab = self.log.messages.get("MANUAL_CONTROL")
        if tab is None or len(tab) < 2:
            return None
        if self.sysid is not None and "target" in tab.fields:
            mine = tab.select(tab["target"] == self.sysid)
            if len(mine) < 2:
                return None
            tab = mine
        if tab.srcsys is not None:
            src = Counter(tab.srcsys.tolist()).most_common(1)[0][0]
            tab = tab.select(tab.srcsys == src)
        return tab

    def manual_control(self) -> dict[str, Series] | None:
        tab = self.manual_control_table()
        if tab is None:
            return None
        sticks = manual_control_sticks(tab["x"], tab["y"], tab["z"], tab["r"],
                                       manual_control_z_range(tab["z"]))
        return {axis: self.series(tab, v, label) for axis, (v, label) in sticks.items()}

    def heartbeat_table(self) -> MessageTable | None:
        """The autopilot's own HEARTBEATs (cameras etc. of the same system send autopilot
        MAV_AUTOPILOT_INVALID), from its most frequent component."""
        hb = self.log.messages.get("HEARTBEAT")
        if hb is None or "base_mode" not in hb.fields or hb.srcsys is None:
            return None
        hb = hb.select((hb.srcsys == self.sysid) & (hb["autopilot"] != MAV_AUTOPILOT_INVALID))
        if len(hb) < 1:
            return None
        comp = Counter(hb.srccomp.tolist()).most_common(1)[0][0]
        return hb.select(hb.srccomp == comp)

    def armed(self) -> Series | None:
        hb = self.heartbeat_table()
        if hb is None:
            return None
        return clean(hb.t_log - self.t0, armed_of(hb["base_mode"]), "HEARTBEAT.base_mode")

    def yaw(self) -> Series | None:
        att = self.tab("ATTITUDE")
        return None if att is None else self.series(att, att["yaw"], "ATTITUDE.yaw")

    def response_candidates(self, name: str) -> list[Series]:
        out: list[Series] = []
        if name in ATTITUDE_RESPONSES:
            att = self.tab("ATTITUDE")
            if att is not None:
                field = ATTITUDE_RESPONSES[name]
                out.append(self.series(att, *attitude_response(name, att[field])))
        elif name in ("altitude", "climb_rate"):
            for typ in POSITION_MESSAGES:
                tab = self.tab(typ)
                if tab is not None:
                    field = POSITION_FIELDS[typ][name][0]
                    out.append(self.series(tab, *position_response(typ, name, tab[field])))
        elif name in ("vx", "vy"):
            yaw = self.yaw()
            for typ in VELOCITY_MESSAGES:
                tab = self.tab(typ)
                if tab is None:
                    continue
                vn = position_response(typ, "vn", tab[POSITION_FIELDS[typ]["vn"][0]])[0]
                ve = position_response(typ, "ve", tab[POSITION_FIELDS[typ]["ve"][0]])[0]
                fr = heading_frame(self.time(tab), vn, ve, yaw, velocity_label(typ))
                if fr is not None:
                    out.append(fr[0] if name == "vx" else fr[1])
        return out


