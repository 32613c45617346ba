"""Modes and phases on a live link: the same mapping as a log's, one message at a time.

`ModeTracker.update(msg)` takes the chosen vehicle's pymavlink messages (HEARTBEAT from its
autopilot component, EXTENDED_SYS_STATE, PARAM_VALUE, AUTOPILOT_VERSION); `link(channel)` then
says whether that channel is a second-order link of its stick in the current mode (with its
expected_k from the parameters seen so far) and `airborne` whether the vehicle flies (armed and
MAV_LANDED_STATE_IN_AIR; unknown landed state: armed). A live estimator feeds a channel's
samples only while `usable(channel)` is True.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from mavid.logs.vehicle import MAV_AUTOPILOT_INVALID, MAV_TYPE_GCS
from mavid.modes.links import Link, link_for
from mavid.modes.names import SIM_VENDOR_PRODUCT, family_of, mode_name, px4_heartbeat_mode
from mavid.modes.phases import MAV_LANDED_STATE_IN_AIR

MAV_MODE_FLAG_SAFETY_ARMED = 128


@dataclass
class ModeTracker:
    """Current mode, family, arming and landed state of one vehicle (system `sysid`)."""

    sysid: int
    family: str | None = None
    mode: str = "unknown"
    armed: bool | None = None
    landed_state: int | None = None  # MAV_LANDED_STATE, None until EXTENDED_SYS_STATE
    params: dict[str, float] = field(default_factory=dict)
    autopilot_comp: int | None = None
    _sim: bool = False

    def update(self, msg) -> None:
        """Digest one pymavlink message (others' and unrelated messages are ignored)."""
        if msg.get_srcSystem() != self.sysid:
            return
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            if msg.autopilot == MAV_AUTOPILOT_INVALID or msg.type == MAV_TYPE_GCS:
                return
            comp = msg.get_srcComponent()
            if self.autopilot_comp is None or comp == 1:
                self.autopilot_comp = comp
            if comp != self.autopilot_comp:
                return
            fam = "mavid-sim" if self._sim else family_of(msg.autopilot, msg.type)
            self.family = fam
            if fam in ("px4", "px4-fw"):
                self.mode = px4_heartbeat_mode(msg.custom_mode)
            else:
                from mavid.modes.names import ardupilot_family

                self.mode = mode_name(ardupilot_family(msg.type) if fam == "mavid-sim"
                                      else fam, msg.custom_mode)
            self.armed = bool(msg.base_mode & MAV_MODE_FLAG_SAFETY_ARMED)
        elif kind == "EXTENDED_SYS_STATE":
            self.landed_state = int(msg.landed_state) or None
        elif kind == "PARAM_VALUE":
            name = msg.param_id.split("\0", 1)[0] if isinstance(msg.param_id, str) else ""
            if name:
                self.params[name] = float(msg.param_value)
                self._sim = self._sim or name == "SIM_PLD_MASS"
        elif kind == "AUTOPILOT_VERSION":
            self._sim = self._sim or (msg.vendor_id, msg.product_id) == SIM_VENDOR_PRODUCT

    @property
    def airborne(self) -> bool:
        if self.armed is False:
            return False
        if self.landed_state is not None:
            return self.landed_state == MAV_LANDED_STATE_IN_AIR
        return bool(self.armed)

    def link(self, channel: str) -> Link:
        """The channel's link in the current mode (family unknown: every channel is one)."""
        if self.family is None and self.mode == "unknown":
            return link_for(None, "unknown", channel, self.params)
        return link_for(self.family, self.mode, channel, self.params)

    def usable(self, channel: str) -> bool:
        """Feed this channel's samples to an estimator now?"""
        return self.airborne and self.link(channel).is_link
