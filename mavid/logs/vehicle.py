"""The vehicle rule: which system in a MAVLink log or on a link is the vehicle, and which rows
are its own (MAVLink ids defined once here)."""

from __future__ import annotations

from collections import Counter

import numpy as np

from mavid.errors import LogFormatError
from mavid.logs.flightlog import MessageTable

MAV_AUTOPILOT_INVALID = 8  # cameras, gimbals, GCS: not an autopilot
MAV_TYPE_GCS = 6
MAV_TYPE_SUBMARINE = 12


def is_vehicle_heartbeat(autopilot, mav_type):
    """True for a HEARTBEAT of a real autopilot (autopilot != MAV_AUTOPILOT_INVALID and type !=
    MAV_TYPE_GCS); scalars or arrays."""
    return (autopilot != MAV_AUTOPILOT_INVALID) & (mav_type != MAV_TYPE_GCS)


def pick_sysid(msgs: dict[str, MessageTable],
               requested: int | None = None) -> tuple[int | None, int | None, str]:
    """(vehicle system id, its MAV_TYPE, warning text or '').

    The vehicle is the system sending HEARTBEATs from a real autopilot (autopilot !=
    MAV_AUTOPILOT_INVALID, type != GCS) -- the one with most of them, ties going to the one with
    most ATTITUDE messages -- else the system sending most ATTITUDE messages.
    """
    hb = msgs.get("HEARTBEAT")
    vtype_of: dict[int, int] = {}
    votes: Counter[int] = Counter()
    if hb is not None and hb.srcsys is not None and "autopilot" in hb.fields:
        real = is_vehicle_heartbeat(hb["autopilot"], hb["type"])
        for s, ty in zip(hb.srcsys[real].tolist(), hb["type"][real].tolist(), strict=True):
            votes[int(s)] += 1
            vtype_of.setdefault(int(s), int(ty))
    att = msgs.get("ATTITUDE")
    att_count: Counter[int] = Counter()
    if att is not None and att.srcsys is not None:
        att_count.update(int(s) for s in att.srcsys.tolist())
    if not votes:
        votes = att_count
    systems = sorted(votes, key=lambda s: (-votes[s], -att_count[s], s))
    if requested is not None:
        all_src = set()
        for tab in msgs.values():
            if tab.srcsys is not None:
                all_src.update(np.unique(tab.srcsys).tolist())
        if requested not in all_src:
            raise LogFormatError(f"--sysid {requested}: no message in the log comes from that "
                                 f"system (systems present: {sorted(all_src)})")
        return requested, vtype_of.get(requested), ""
    if not systems:
        return None, None, "no vehicle HEARTBEAT or ATTITUDE: vehicle system id unknown"
    why = ""
    if len(systems) > 1:
        why = (f"several vehicles in the log (system ids {systems}); using {systems[0]}, "
               "choose another with --sysid")
    return systems[0], vtype_of.get(systems[0]), why



def from_system(tab: MessageTable, sysid: int | None) -> MessageTable:
    if sysid is None or tab.srcsys is None:
        return tab
    return tab.select(tab.srcsys == sysid)
