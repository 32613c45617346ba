"""The vehicle's parameter table (MAVLink parameter protocol, ArduPilot-style C-cast values).

Each parameter has a name (<= 16 characters), a MAV_PARAM_TYPE, limits and an optional setter
that applies the change to the simulation. A set outside the limits, or NaN/inf, is refused:
the vehicle answers with the unchanged value, as ArduPilot does.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mav

REAL32 = mav.MAV_PARAM_TYPE_REAL32
INT32 = mav.MAV_PARAM_TYPE_INT32
INT8 = mav.MAV_PARAM_TYPE_INT8


@dataclass
class Param:
    name: str
    value: float
    ptype: int = REAL32
    lo: float = -math.inf
    hi: float = math.inf
    setter: Callable[[float], None] | None = None
    readonly: bool = False
    doc: str = ""


class ParamTable:
    """Ordered parameters; index = position in insertion order."""

    def __init__(self) -> None:
        self._by_name: dict[str, Param] = {}
        self._order: list[Param] = []

    def add(self, name: str, value: float, ptype: int = REAL32, lo: float = -math.inf,
            hi: float = math.inf, setter: Callable[[float], None] | None = None,
            readonly: bool = False, doc: str = "") -> None:
        if len(name) > 16:
            raise ValueError(f"parameter name {name!r} is longer than 16 characters")
        p = Param(name, float(value), ptype, lo, hi, setter, readonly, doc)
        self._by_name[name] = p
        self._order.append(p)

    def __len__(self) -> int:
        return len(self._order)

    def __iter__(self):
        return iter(self._order)

    def __contains__(self, name: str) -> bool:
        return name in self._by_name

    def get(self, name: str) -> Param | None:
        return self._by_name.get(name)

    def index(self, p: Param) -> int:
        return self._order.index(p)

    def by_index(self, i: int) -> Param | None:
        return self._order[i] if 0 <= i < len(self._order) else None

    def value(self, name: str) -> float:
        return self._by_name[name].value

    def set(self, name: str, value: float) -> tuple[Param | None, bool]:
        """Try to set; returns (param or None if unknown, whether the value changed)."""
        p = self._by_name.get(name)
        if p is None:
            return None, False
        if p.readonly or not math.isfinite(value) or not (p.lo <= value <= p.hi):
            return p, False
        if p.ptype != REAL32:
            value = float(round(value))
        if value == p.value:
            return p, False
        if p.setter is not None:
            try:
                p.setter(value)
            except (ValueError, ArithmeticError):
                return p, False  # the simulation refused it (e.g. no valid model)
        p.value = value
        return p, True

    def as_dict(self) -> dict[str, float]:
        return {p.name: p.value for p in self._order}


def decode_name(raw: bytes | str) -> str:
    """A param_id field as text: up to 16 chars, NUL-terminated unless full length."""
    if isinstance(raw, bytes):
        raw = raw.split(b"\0", 1)[0].decode("ascii", "replace")
    return raw.split("\0", 1)[0]
