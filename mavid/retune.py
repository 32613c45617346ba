"""What to retune after a payload change: advice in the autopilot's own parameter names.

Advice only: nothing here talks to a vehicle or writes a parameter.

Physical reading (the paper's section 3.1, T^2 = M/K with the stiffness K unchanged): an
angular channel's inertia ratio after/before is r = (T2/T1)^2, a height channel's mass ratio
likewise, and a velocity channel's mass ratio M2/M1 = k1/k2 (its gain per unit stick scales
with 1/M). The scaling a tuner applies for it:

* Rate-loop gains produce torque per rate error; keeping the rate loop's crossover where it was
  needs torque in proportion to inertia, so P, I, D (and FF) scale by r. ArduPilot:
  ATC_RAT_RLL/PIT/YAW_P/I/D/FF (https://ardupilot.org/copter/docs/tuning-process-instructions.html);
  PX4 applies one global gain per axis, MC_ROLLRATE_K / MC_PITCHRATE_K / MC_YAWRATE_K, that
  multiplies P, I and D ("Global gain of the controller", PX4 mc_rate_control_params.yaml;
  https://docs.px4.io/main/en/config_mc/pid_tuning_guide_multicopter.html).
* Acceleration limits: the same torque gives acceleration in inverse proportion to inertia.
  ArduPilot's input-shaping guide scales ATC_ACCEL_P/R/Y_MAX by min_TOW/max_TOW for vehicles
  that carry large payloads (https://ardupilot.org/copter/docs/input-shaping.html), i.e. by
  1/r here; a raise is capped at the bare vehicle's AUTOTUNE value (the guide: do not exceed
  what Autotune found without careful testing).
* Hover thrust scales with mass for a linear thrust curve: PX4 MPC_THR_HOVER (or let
  MPC_USE_HTE's hover-thrust estimator learn it), ArduPilot MOT_THST_HOVER (learnt in flight
  with MOT_HOVER_LEARN = 2; https://ardupilot.org/copter/docs/parameters.html#mot-thst-hover).

Advice is given only for a shift that is significant and from trustworthy fits on both sides;
the factor's 95 % interval comes with it (delta method, as the drop report's inertia ratio).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

ANGULAR = {"roll": ("RLL", "R", "MC_ROLLRATE_K"), "pitch": ("PIT", "P", "MC_PITCHRATE_K"),
           "yaw_rate": ("YAW", "Y", "MC_YAWRATE_K")}
MASS_CHANNELS = ("altitude", "vx", "vy")

CAVEATS = [
    "advice only: mavid never writes parameters; change one axis at a time and test-fly "
    "(or re-run AUTOTUNE) before relying on it",
    "the ratio assumes unchanged stiffness and damping (T^2 = M/K): the identified T is the "
    "stick-to-response link with the controller in the loop, so a changed tune, battery sag "
    "or thrust curve shows up as 'inertia' too",
    "a hanging payload changes the inertia through its arm as well as its mass; the angular "
    "and mass ratios need not agree",
    "raise acceleration limits (x 1/r > 1) no higher than the bare vehicle's AUTOTUNE "
    "values; motor headroom sets the real limit",
    "hover thrust scales with mass only for a linear thrust curve (ArduPilot MOT_THST_EXPO, "
    "PX4 THR_MDL_FAC); prefer the autopilot's own hover-thrust learning",
]


@dataclass
class Advice:
    """One parameter: multiply its value by `factor` (95 % interval factor_ci); `current` and
    `suggested` when the log carries the value."""

    param: str
    factor: float
    factor_ci: tuple[float, float]
    reason: str
    current: float | None = None
    suggested: float | None = None

    def to_dict(self) -> dict:
        return {"param": self.param, "factor": self.factor, "factor_ci": list(self.factor_ci),
                "current": self.current, "suggested": self.suggested, "reason": self.reason}


@dataclass
class Retune:
    """The advice for one before/after comparison."""

    firmware: str
    advice: list[Advice] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    caveats: list[str] = field(default_factory=lambda: list(CAVEATS))

    def to_dict(self) -> dict:
        return {"firmware": self.firmware, "advice": [a.to_dict() for a in self.advice],
                "skipped": list(self.skipped), "caveats": list(self.caveats),
                "note": "advice only; nothing is written to the vehicle"}

    def lines(self) -> list[str]:
        """Human-readable advice, one line per parameter (80 columns where possible)."""
        out, last = [], None
        for a in self.advice:
            if a.reason != last:
                out.append(a.reason)
                last = a.reason
            lo, hi = a.factor_ci
            val = (f"  {a.current:.4g} -> {a.suggested:.4g}" if a.current is not None
                   and a.suggested is not None else "")
            out.append(f"  {a.param:16s} x {a.factor:.3f}  [{lo:.3f}, {hi:.3f}]{val}")
        out.extend(f"no advice for {s}" for s in self.skipped)
        return out


def firmware_of(log) -> str:
    """'ardupilot', 'px4' or 'unknown' from the log's parameters, format or HEARTBEAT."""
    params = getattr(log, "params", {}) or {}
    if any(p.startswith(("ATC_RAT_", "MOT_THST_")) for p in params):
        return "ardupilot"
    if any(p.startswith(("MC_ROLLRATE", "MPC_")) for p in params):
        return "px4"
    fmt = getattr(log, "format", "")
    if fmt == "bin":
        return "ardupilot"
    if fmt == "ulg":
        return "px4"
    hb = getattr(log, "messages", {}).get("HEARTBEAT")
    if hb is not None and "autopilot" in hb.fields and len(hb):
        ap = int(hb["autopilot"][-1])
        return {3: "ardupilot", 12: "px4"}.get(ap, "unknown")
    return "unknown"


def _ratio(shift: dict) -> tuple[float, tuple[float, float]] | None:
    phys = shift.get("physical") or {}
    r = phys.get("inertia_ratio")
    ci = phys.get("inertia_ratio_ci") or [None, None]
    if r is None or not r > 0 or None in ci:
        return None
    return float(r), (max(float(ci[0]), 1e-9), float(ci[1]))


def _usable(shift: dict) -> str | None:
    """None when the shift supports advice, else why not."""
    if shift.get("error"):
        return f"{shift['name']}: {shift['error']}"
    if not shift.get("trustworthy"):
        return f"{shift['name']}: a fit on either side is not trustworthy"
    if not shift.get("significant"):
        return f"{shift['name']}: the shift of T and zeta is not significant"
    return None


def _scale(params: dict, name: str, factor: float) -> tuple[float | None, float | None]:
    v = params.get(name)
    if v is None or not math.isfinite(v):
        return None, None
    return float(v), float(v) * factor


def retune(shifts: list[dict], firmware: str, params: dict | None = None) -> Retune:
    """Advice from before/after channel shifts (the drop report's or `compare`'s entries)."""
    params = params or {}
    out = Retune(firmware)
    by_name = {s.get("name"): s for s in shifts}
    for ch, (ap_axis, acc_axis, px4_k) in ANGULAR.items():
        s = by_name.get(ch)
        if s is None:
            continue
        why = _usable(s) or (None if _ratio(s) else f"{ch}: no inertia ratio")
        if why:
            out.skipped.append(why)
            continue
        r, (lo, hi) = _ratio(s)
        text = f"{ch}: inertia after/before r = (T2/T1)^2 = {r:.3f};"
        gains = text + " rate gains x r"
        if firmware == "px4":
            names = [(px4_k, r, (lo, hi), gains)]
        else:
            names = [(f"ATC_RAT_{ap_axis}_{g}", r, (lo, hi), gains) for g in ("P", "I", "D", "FF")]
            names.append((f"ATC_ACCEL_{acc_axis}_MAX", 1.0 / r, (1.0 / hi, 1.0 / lo),
                          text + " accel limit x 1/r"))
        for p, f, ci, why_p in names:
            cur, sug = _scale(params, p, f)
            out.advice.append(Advice(p, f, ci, why_p, cur, sug))
    _mass_advice(out, by_name, firmware, params)
    return out


def _mass_advice(out: Retune, by_name: dict, firmware: str, params: dict) -> None:
    """Hover thrust from the mass ratio: altitude's (T2/T1)^2, else velocity's k1/k2."""
    for ch in MASS_CHANNELS:
        s = by_name.get(ch)
        if s is None or _usable(s):
            continue
        if ch == "altitude":
            rr = _ratio(s)
            if rr is None:
                continue
            m, ci, how = rr[0], rr[1], f"altitude's (T2/T1)^2 = {rr[0]:.3f}"
        else:
            kr = (s.get("physical") or {}).get("k_ratio")
            if not kr or kr <= 0:
                continue
            m = 1.0 / kr
            # the k interval of each side: ratio's spread by the delta method
            ka, kb = s["pre"], s["post"]
            rel = math.hypot(*(_rel(side) for side in (ka, kb)))
            ci, how = (m * (1 - 1.96 * rel), m * (1 + 1.96 * rel)), f"{ch}'s k1/k2 = {m:.3f}"
        p = "MPC_THR_HOVER" if firmware == "px4" else "MOT_THST_HOVER"
        cur, sug = _scale(params, p, m)
        out.advice.append(Advice(p, m, ci, f"mass after/before = {how}; hover thrust x "
                                 "mass ratio", cur, sug))
        return
    out.skipped.append("hover thrust: no trustworthy, significant altitude or velocity shift")


def _rel(side: dict) -> float:
    k, ci = side.get("k"), side.get("k_ci") or [None, None]
    if not k or None in ci:
        return math.nan
    return (ci[1] - ci[0]) / (2 * 1.96 * abs(k))
