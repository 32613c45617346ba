"""MAVLink telemetry log (.tlog) adapter."""

from __future__ import annotations

from collections import Counter

import numpy as np

from mavid.channels.clock import boot_to_arrival
from mavid.channels.series import Series, clean
from mavid.channels.sources import Sources, heading_frame
from mavid.logs.flightlog import FlightLog, MessageTable
from mavid.logs.vehicle import MAV_AUTOPILOT_INVALID


class TlogSources(Sources):
    STICK_MSGS = "RC_CHANNELS, RC_CHANNELS_RAW, MANUAL_CONTROL (from the vehicle / for it)"
    RESP_MSGS = {
        "roll": "ATTITUDE", "pitch": "ATTITUDE", "yaw_rate": "ATTITUDE",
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
        tabs = []
        for name, pattern in (("RC_CHANNELS", "chan{n}_raw"), ("RC_CHANNELS_RAW", "chan{n}_raw")):
            tab = self.tab(name)
            if tab is not None:
                tabs.append((tab, pattern, name))
        params = self.log.params
        flavour = "px4" if "RC_MAP_ROLL" in params and "RCMAP_ROLL" not in params else "ardupilot"
        out = self.rc_candidates(tabs, axis, flavour)
        mc = self.manual_control()
        if mc is not None:
            out.append(mc[axis])
        return out

    def manual_control(self) -> dict[str, Series] | None:
        """MANUAL_CONTROL aimed at the vehicle (usually sent by the GCS, system 255)."""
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
        def axis(field: str, scale: float, offset: float = 0.0) -> np.ndarray:
            raw = tab[field].astype(float)
            raw = np.where(np.abs(raw) > 1000, np.nan, raw)  # INT16_MAX marks an unused axis
            return np.clip((raw - offset) / scale, -1.0, 1.0)

        z = tab["z"].astype(float)
        z_ok = z[np.abs(z) <= 1000]
        # ArduPilot's z is 0..1000 with 500 = neutral; the MAVLink spec allows -1000..1000
        zoff, zscale = (500.0, 500.0) if z_ok.size and z_ok.min() >= 0 else (0.0, 1000.0)
        return {
            "roll": self.series(tab, axis("y", 1000.0), "MANUAL_CONTROL.y"),
            "pitch": self.series(tab, -axis("x", 1000.0), "-MANUAL_CONTROL.x"),
            "yaw": self.series(tab, axis("r", 1000.0), "MANUAL_CONTROL.r"),
            "throttle": self.series(tab, axis("z", zscale, zoff), "MANUAL_CONTROL.z"),
        }

    def armed(self) -> Series | None:
        hb = self.log.messages.get("HEARTBEAT")
        if hb is None or "base_mode" not in hb.fields or hb.srcsys is None:
            return None
        # the autopilot's own heartbeat (cameras etc. of the same system send INVALID = 8)
        hb = hb.select((hb.srcsys == self.sysid) & (hb["autopilot"] != MAV_AUTOPILOT_INVALID))
        if len(hb) < 1:
            return None
        comp = Counter(hb.srccomp.tolist()).most_common(1)[0][0]
        hb = hb.select(hb.srccomp == comp)
        return clean(hb.t_log - self.t0, (hb["base_mode"] & 128) > 0, "HEARTBEAT.base_mode")

    def yaw(self) -> Series | None:
        att = self.tab("ATTITUDE")
        return None if att is None else self.series(att, att["yaw"], "ATTITUDE.yaw")

    def response_candidates(self, name: str) -> list[Series]:
        att = self.tab("ATTITUDE")
        gpi = self.tab("GLOBAL_POSITION_INT")
        lpn = self.tab("LOCAL_POSITION_NED")
        hud = self.tab("VFR_HUD")
        out: list[Series] = []
        if name in ("roll", "pitch", "yaw_rate"):
            if att is not None:
                f = {"roll": "roll", "pitch": "pitch", "yaw_rate": "yawspeed"}[name]
                out.append(self.series(att, np.degrees(att[f].astype(float)),
                                  f"ATTITUDE.{f}"))
        elif name == "altitude":
            if gpi is not None:
                out.append(self.series(gpi, gpi["relative_alt"] * 1e-3,
                                  "GLOBAL_POSITION_INT.relative_alt"))
            if lpn is not None:
                out.append(self.series(lpn, -lpn["z"], "-LOCAL_POSITION_NED.z"))
            if hud is not None:
                out.append(self.series(hud, hud["alt"], "VFR_HUD.alt"))
        elif name == "climb_rate":
            if gpi is not None:
                out.append(self.series(gpi, -gpi["vz"] * 1e-2, "-GLOBAL_POSITION_INT.vz"))
            if lpn is not None:
                out.append(self.series(lpn, -lpn["vz"], "-LOCAL_POSITION_NED.vz"))
            if hud is not None:
                out.append(self.series(hud, hud["climb"], "VFR_HUD.climb"))
        elif name in ("vx", "vy"):
            yaw = self.yaw()
            for tab, scale, label in ((lpn, 1.0, "LOCAL_POSITION_NED.vx/vy"),
                                      (gpi, 1e-2, "GLOBAL_POSITION_INT.vx/vy")):
                if tab is None:
                    continue
                fr = heading_frame(self.time(tab), tab["vx"] * scale, tab["vy"] * scale, yaw,
                                    label)
                if fr is not None:
                    out.append(fr[0] if name == "vx" else fr[1])
        return out


