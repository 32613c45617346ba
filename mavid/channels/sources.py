"""What every log-format adapter shares: picking one stick/response among candidates, with a
reason for what is missing."""

from __future__ import annotations

import numpy as np

from mavid.channels.mavlink import heading_rotation
from mavid.channels.rc import calibrate_pwm, rc_map
from mavid.channels.series import Series, clean
from mavid.errors import ChannelError
from mavid.logs.flightlog import FlightLog, MessageTable


def _regular(s: Series) -> bool:
    """Arrival times spread evenly enough to stand for sample times (not bursts)."""
    d = np.diff(s.t)
    d = d[d < 1.0]
    return d.size > 0 and float(np.median(d)) >= 0.5 * float(np.mean(d))


def _choose(cands: list[Series]) -> Series | None:
    """The fastest candidate that moves (else the fastest one); a source on the vehicle's clock
    wins unless an arrival-timed one is regular and more than twice as fast."""
    cands = [c for c in cands if c.t.size > 1]
    if not cands:
        return None
    pool = [c for c in cands if c.active()] or cands
    best_vc = max((c for c in pool if c.vehicle_clock), key=lambda c: c.rate, default=None)
    arrival = [c for c in pool if not c.vehicle_clock and _regular(c)]
    best_arr = max(arrival, key=lambda c: c.rate, default=None)
    if best_vc is None:
        return best_arr or max(pool, key=lambda c: c.rate)
    if best_arr is not None and best_arr.rate > 2.0 * best_vc.rate:
        return best_arr
    return best_vc



class Sources:
    """Common part: stick/response lookup with reasons for what is missing."""

    STICK_MSGS = ""
    RESP_MSGS: dict[str, str] = {}

    def __init__(self, log: FlightLog):
        self.log = log
        self.notes: list[str] = []
        self._stick: dict[str, Series | None] = {}
        self._resp: dict[str, Series | None] = {}

    def notes_for(self, axis: str, resp: str) -> list[str]:
        return list(self.notes)

    def stick(self, axis: str) -> Series:
        if axis not in self._stick:
            self._stick[axis] = self._pick(self.stick_candidates(axis))
        s = self._stick[axis]
        if isinstance(s, str):
            raise ChannelError(f"no usable {axis} stick input: {s}")
        if s is None:
            raise ChannelError(f"no {axis} stick input: the log has none of {self.STICK_MSGS}")
        return s

    def response(self, name: str) -> Series:
        if name not in self._resp:
            self._resp[name] = self._pick(self.response_candidates(name))
        s = self._resp[name]
        if isinstance(s, str):
            raise ChannelError(f"no usable {name} response: {s}")
        if s is None:
            raise ChannelError(f"no {name} response: the log has none of "
                               f"{self.RESP_MSGS.get(name, '?')}")
        return s

    @staticmethod
    def _pick(cands: list[Series]) -> Series | str | None:
        """The chosen candidate; a reason when candidates exist but none has 2 valid samples."""
        best = _choose(cands)
        if best is None and cands:
            names = ", ".join(c.source for c in cands)
            return (f"{names} present but with fewer than 2 valid samples (RC PWM outside "
                    "800-2200 µs counts as no signal)")
        return best

    def stick_candidates(self, axis: str) -> list[Series]:
        raise NotImplementedError

    def armed(self) -> Series | None:
        """Arming state as a 1/0 step series, None when the log does not say."""
        return None

    def response_candidates(self, name: str) -> list[Series]:
        raise NotImplementedError

    def rc_candidates(self, tabs: list[tuple[MessageTable, str, str]], axis: str,
                      flavour: str) -> list[Series]:
        """Sticks from raw RC PWM tables: (table, field pattern with {n}, label)."""
        rcmap, notes = rc_map(self.log.params, flavour, self.log.vehicle_type)
        for n in notes:
            if n not in self.notes:
                self.notes.append(n)
        ch = rcmap[axis]
        out = []
        for tab, pattern, label in tabs:
            f = pattern.format(n=ch)
            if f in tab.fields:
                v = calibrate_pwm(tab[f], ch, axis, self.log.params)
                out.append(clean(self.time(tab), v, f"{label}.{f} (RC{ch})"))
        return out

    def time(self, tab: MessageTable) -> np.ndarray:
        return tab.t_log - self.t0


def heading_frame(t: np.ndarray, vn: np.ndarray, ve: np.ndarray, yaw: Series | None,
                   label: str) -> tuple[Series, Series] | None:
    """North/east velocity [m/s] at times t -> (forward, right) along the heading yaw [rad]."""
    if yaw is None or yaw.t.size < 2:
        return None
    vn, ve = np.asarray(vn, dtype=float), np.asarray(ve, dtype=float)
    psi = np.interp(t, yaw.t, np.unwrap(yaw.v))
    fwd, right = heading_rotation(vn, ve, psi)
    return (clean(t, fwd, f"{label} -> forward"), clean(t, right, f"{label} -> right"))


