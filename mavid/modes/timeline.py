"""The flight-mode timeline of a log: which mode the vehicle's autopilot was in, when.

Sources: tlog HEARTBEAT.custom_mode of the chosen vehicle's autopilot component only (the one
with a real MAV_AUTOPILOT, component 1 when it is there: cameras and gimbals of the same system
send their own heartbeats); DataFlash MODE.ModeNum (ArduPilot) or STAT.MainState (PX4 sdlog2
.px4log); ULog vehicle_status.nav_state. Times are on the log clock [s] (FlightLog tables'
t_log); the last span ends at the log's last sample.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from mavid.logs.flightlog import FlightLog, MessageTable
from mavid.logs.vehicle import MAV_AUTOPILOT_INVALID, MAV_TYPE_GCS
from mavid.modes.names import (
    PX4_MAIN_STATES,
    SIM_VENDOR_PRODUCT,
    ardupilot_family,
    family_from_text,
    family_of,
    mode_name,
    px4_heartbeat_mode,
)

MAV_COMP_ID_AUTOPILOT1 = 1


@dataclass(frozen=True)
class ModeSpan:
    """One stretch in one mode: [t0, t1) on the log clock [s]."""

    t0: float
    t1: float
    name: str
    number: int | None = None


@dataclass
class ModeTimeline:
    """family: 'copter', 'plane', 'sub', 'rover', 'px4', 'px4-fw', 'mavid-sim' or None;
    spans in time order; source: the message the modes were read from."""

    family: str | None
    spans: list[ModeSpan] = field(default_factory=list)
    source: str = ""

    def at(self, t: float) -> ModeSpan | None:
        """The span holding time t [s, log clock]; None before the first one."""
        for s in self.spans:
            if s.t0 <= t < s.t1:
                return s
        if self.spans and t >= self.spans[-1].t0:
            return self.spans[-1]
        return None

    def to_dict(self, origin: float = 0.0) -> dict:
        """JSON form, times relative to `origin` [s, log clock]."""
        return {"family": self.family, "source": self.source,
                "spans": [{"mode": s.name, "number": s.number, "t_start": s.t0 - origin,
                           "t_end": s.t1 - origin} for s in self.spans]}

    def describe(self, origin: float = 0.0) -> str:
        """One line: 'LOITER 11.5-217.2 s, ACRO 217.2-254.1 s (DataFlash MODE)'."""
        if not self.spans:
            return f"unknown ({self.source or 'the log records no flight mode'})"
        parts = [f"{s.name} {s.t0 - origin:.1f}-{s.t1 - origin:.1f} s" for s in self.spans]
        return ", ".join(parts) + f" ({self.source})"


def mode_timeline(log: FlightLog) -> ModeTimeline:
    """The log's mode timeline (empty spans and a reason in `source` when it has none)."""
    reader = {"tlog": _tlog, "bin": _dataflash, "ulg": _ulog}.get(log.format)
    if reader is None:
        return ModeTimeline(None, [], f"a {log.format} log has no flight modes")
    return reader(log)


def _last_time(log: FlightLog) -> float:
    from mavid.channels import log_span  # lazy: channels builds on modes

    return log_span(log)[1]


def _spans(t: np.ndarray, numbers: np.ndarray, names: list[str], end: float) -> list[ModeSpan]:
    """Change points of a per-sample mode record -> spans."""
    out: list[ModeSpan] = []
    for i in range(t.size):
        if out and out[-1].name == names[i] and out[-1].number == int(numbers[i]):
            continue
        if out:
            out[-1] = ModeSpan(out[-1].t0, float(t[i]), out[-1].name, out[-1].number)
        out.append(ModeSpan(float(t[i]), max(end, float(t[i])), names[i], int(numbers[i])))
    return out


# -- tlog ---------------------------------------------------------------------------------------
def autopilot_heartbeats(log: FlightLog) -> MessageTable | None:
    """HEARTBEATs of the chosen vehicle's autopilot component (None when there are none)."""
    hb = log.messages.get("HEARTBEAT")
    if hb is None or hb.srcsys is None or "autopilot" not in hb.fields or log.sysid is None:
        return None
    hb = hb.select((hb.srcsys == log.sysid) & (hb["autopilot"] != MAV_AUTOPILOT_INVALID)
                   & (hb["type"] != MAV_TYPE_GCS))
    if not len(hb):
        return None
    comps = Counter(hb.srccomp.tolist())
    comp = MAV_COMP_ID_AUTOPILOT1 if MAV_COMP_ID_AUTOPILOT1 in comps else comps.most_common(1)[0][0]
    return hb.select(hb.srccomp == comp)


def is_mavid_sim(log: FlightLog) -> bool:
    """True for a log of this project's SITL: its AUTOPILOT_VERSION vendor/product ids, or its
    simulator parameters (SIM_PLD_MASS and the per-channel SIM_ROLL_KU)."""
    av = log.messages.get("AUTOPILOT_VERSION")
    if av is not None and len(av) and "vendor_id" in av.fields:
        mine = av if av.srcsys is None or log.sysid is None else av.select(av.srcsys == log.sysid)
        for v, p in zip(mine["vendor_id"].tolist(), mine["product_id"].tolist(), strict=True):
            if (int(v), int(p)) == SIM_VENDOR_PRODUCT:
                return True
    return "SIM_PLD_MASS" in log.params and "SIM_ROLL_KU" in log.params


def _tlog(log: FlightLog) -> ModeTimeline:
    hb = autopilot_heartbeats(log)
    if hb is None:
        return ModeTimeline(None, [], "no HEARTBEAT from the vehicle's autopilot")
    ap = Counter(hb["autopilot"].tolist()).most_common(1)[0][0]
    ty = Counter(hb["type"].tolist()).most_common(1)[0][0]
    fam = "mavid-sim" if is_mavid_sim(log) else family_of(int(ap), int(ty))
    cm = hb["custom_mode"].astype(np.int64)
    if fam in ("px4", "px4-fw"):
        names = [px4_heartbeat_mode(int(c)) for c in cm.tolist()]
    else:
        names = [mode_name(fam if fam != "mavid-sim" else ardupilot_family(int(ty)), int(c))
                 for c in cm.tolist()]
    comp = int(hb.srccomp[0]) if hb.srccomp is not None else None
    src = f"HEARTBEAT.custom_mode of system {log.sysid} component {comp}"
    return ModeTimeline(fam, _spans(hb.t_log, cm, names, _last_time(log)), src)


# -- DataFlash / sdlog2 ---------------------------------------------------------------------------
def dataflash_family(log: FlightLog) -> str | None:
    """ArduPilot family from the firmware banner in MSG, else from the log's MAV_TYPE; 'px4' for
    an sdlog2 .px4log (ATT with quaternion columns or a VER record with FwGit)."""
    att = log.messages.get("ATT")
    if (att is not None and "qw" in att.fields) or "STAT" in log.messages and "ArmS" in (
            log.messages["STAT"].fields):
        return "px4"
    msg = log.messages.get("MSG")
    if msg is not None and "Message" in msg.fields:
        for text in msg["Message"].tolist():
            fam = family_from_text(str(text))
            if fam:
                return fam
    return ardupilot_family(log.vehicle_type)


def _dataflash(log: FlightLog) -> ModeTimeline:
    fam = dataflash_family(log)
    end = _last_time(log)
    if fam == "px4":
        st = log.messages.get("STAT")
        if st is None or "MainState" not in st.fields or not len(st):
            return ModeTimeline(fam, [], "no STAT.MainState record")
        num = st["MainState"].astype(int)
        names = [PX4_MAIN_STATES.get(int(n), f"main_state {int(n)}") for n in num.tolist()]
        return ModeTimeline(fam, _spans(st.t_log, num, names, end), "sdlog2 STAT.MainState")
    mode = log.messages.get("MODE")
    if mode is None or not len(mode):
        return ModeTimeline(fam, [], "no MODE record")
    col = "ModeNum" if "ModeNum" in mode.fields else "Mode"
    num = mode[col].astype(int)
    names = [mode_name(fam, int(n)) for n in num.tolist()]
    return ModeTimeline(fam, _spans(mode.t_log, num, names, end), f"DataFlash MODE.{col}")


# -- ULog -----------------------------------------------------------------------------------------
def _ulog(log: FlightLog) -> ModeTimeline:
    st = log.messages.get("vehicle_status")
    fam = "px4-fw" if log.vehicle_type == 1 else "px4"
    if st is None or "nav_state" not in st.fields or not len(st):
        return ModeTimeline(fam, [], "no vehicle_status.nav_state")
    num = st["nav_state"].astype(int)
    names = [mode_name(fam, int(n)) for n in num.tolist()]
    return ModeTimeline(fam, _spans(st.t_log, num, names, _last_time(log)),
                        "ULog vehicle_status.nav_state")
