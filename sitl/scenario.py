"""Scenario files: the simulated vehicle's physics, payload, drop, pilot and telemetry rates.

A scenario is a TOML (or JSON) file; every key is optional and falls back to the documented
default below, so a scenario states only what differs. Bundled scenarios live in
`sitl/scenarios/` and are named without the suffix (`payload-drop`, `no-drop`, ...).

Top level
    name (str), description (str)
    duration [s] = 180.0           flight length
    dt [s] = 0.005                 integration step (exact ZOH, 200 Hz)
    drop_time [s]                  scheduled payload release; absent or < 0: none
    drop_event_in_log = true       scheduled drop also writes a GCS COMMAND_LONG DO_GRIPPER
                                   (sysid 255) + COMMAND_ACK + STATUSTEXT into the log; false:
                                   the release is silent (only the dynamics change)
    start_time [unix s] = 1700000000.0   epoch of the simulation clock (tlog timestamps)
    client_timeout [s] = 1.0       client stick input falls back to the built-in pilot after it
[payload]  mass [kg] = 0.4, arm [m] = 0.2 (suspension arm below the centre of mass),
           servo = 9 (DO_SET_SERVO channel of the release), release_pwm [us] = 1900
[vehicle]  home_lat [deg] = 47.397742, home_lon [deg] = 8.545594, home_alt [m AMSL] = 488.0,
           hold_alt [m above home] = 20.0 (altitude hold point), battery_cells = 4
[channels.NAME]  NAME in roll, pitch, altitude, forward, lateral, yaw_rate; each a physical
           second-order link (paper section 3.1): inertia (J_u [kg m^2] or m_u [kg]),
           damping, stiffness, effectiveness, delay [s] (actuator), noise (sensor std in output
           units), axis (stick: roll, pitch, throttle, yaw), sign (+1/-1: output per stick
           deflection), arm [m] (angular kinds; default payload.arm), amplitude (largest
           reference step of the built-in pilot, output units), hold = [min, max] [s] (how long
           the pilot holds each reference step), pilot (true: the built-in pilot flies steps
           on this channel; false: it only holds the channel at zero), lag [s] = 0 (an extra
           actuator pole 1/(lag s + 1): a third-order plant the second-order model cannot fit)
[pilot]    mode = "steps" | "programme" | "none"; programme = path of a CSV/JSON stick
           programme (relative to the scenario file); rate [Hz] = 50; random = false (true: a
           random operator from the population per seed); gain, lead, integral,
           reaction_delay, neuromuscular_lag, remnant, remnant_bw (OperatorParams overrides);
           split [s] = drop_time (when the steps programme starts its second round of channels);
           manoeuvres = ["steps"]: what the built-in pilot flies in each channel's segment, taken
           in turn ("steps": reference steps; "chirp": an ArduPilot SYSID exponential sweep added
           to the stick; "doublet": stick doublets; "random": band-limited random stick), with
           the SYSID-mode parameters sid_magnitude [stick] = 0.2 (also the doublet and random
           amplitude), sid_f_start_hz = 0.2, sid_f_stop_hz = 4.0, sid_t_rec [s] = 0 (0: the
           segment's length), sid_t_fade_in [s] = 2.0, sid_t_fade_out [s] = 2.0
wind       (or [wind]) = {speed [m/s] = 0, direction [deg, from] = 0, turbulence = "calm" |
           "light" | "moderate" | "severe", w20 [m/s] (overrides the level), span [m] = 0.5,
           scale = 1.0}: mean wind + Dryden turbulence as disturbances at every channel's
           plant input (sitl/wind.py); absent: calm air
[streams]  MESSAGE_NAME = rate [Hz] (0 disables); defaults in DEFAULT_STREAMS
"""

from __future__ import annotations

import json
import math
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from mavid.errors import DataError
from mavid.model import PayloadChannel, SecondOrder
from sitl.wind import W20_KT, WindSpec

SCENARIO_DIR = Path(__file__).resolve().parent / "scenarios"

#: Channel names in the order the built-in pilot flies them.
CHANNELS = ("roll", "pitch", "altitude", "forward", "lateral", "yaw_rate")
AXES = ("roll", "pitch", "throttle", "yaw")
KINDS = {"roll": "angular", "pitch": "angular", "altitude": "height", "forward": "velocity",
         "lateral": "velocity", "yaw_rate": "angular"}
UNITS = {"roll": "rad", "pitch": "rad", "altitude": "m", "forward": "m/s", "lateral": "m/s",
         "yaw_rate": "rad/s"}

#: Telemetry rates [Hz] like an ArduPilot SITL with the GCS stream requests applied.
DEFAULT_STREAMS: dict[str, float] = {
    "HEARTBEAT": 1.0,
    "SYS_STATUS": 1.0,
    "SYSTEM_TIME": 1.0,
    "ATTITUDE": 50.0,
    "GLOBAL_POSITION_INT": 25.0,
    "LOCAL_POSITION_NED": 25.0,
    "GPS_RAW_INT": 5.0,
    "VFR_HUD": 10.0,
    "RC_CHANNELS": 50.0,
    "HOME_POSITION": 0.5,
    "EXTENDED_SYS_STATE": 1.0,
    "BATTERY_STATUS": 1.0,
}


@dataclass(frozen=True)
class ChannelSpec:
    """One channel's physics (SI units, see module docstring) and its pilot programme."""

    inertia: float
    damping: float
    stiffness: float
    effectiveness: float
    delay: float
    noise: float
    axis: str
    sign: float = 1.0
    arm: float | None = None
    amplitude: float = 0.2
    hold: tuple[float, float] = (1.5, 3.5)
    pilot: bool = True
    lag: float = 0.0  # [s] extra actuator pole (a third-order plant for model-order tests)


# T, zeta and k follow from these (see truth JSON): roll T 0.25 -> 0.20 s, pitch 0.25 -> 0.21 s.
DEFAULT_CHANNELS: dict[str, ChannelSpec] = {
    "roll": ChannelSpec(0.030, 0.184, 0.736, 0.368, 0.06, 0.003, "roll", 1.0, None, 0.25),
    "pitch": ChannelSpec(0.035, 0.210, 0.800, 0.400, 0.06, 0.003, "pitch", 1.0, None, 0.25),
    "altitude": ChannelSpec(1.5, 2.66, 1.9, 5.7, 0.10, 0.05, "throttle", 1.0, None, 2.0,
                            (3.0, 6.0)),
    "forward": ChannelSpec(1.5, 3.8, 2.97, 11.88, 0.08, 0.05, "pitch", -1.0, None, 2.0,
                           (3.0, 6.0)),
    "lateral": ChannelSpec(1.5, 3.8, 2.97, 11.88, 0.08, 0.05, "roll", 1.0, None, 2.0,
                           (3.0, 6.0), False),
    "yaw_rate": ChannelSpec(0.05, 0.30, 2.2, 3.3, 0.04, 0.005, "yaw", 1.0, 0.0, 0.5,
                            (1.5, 3.0), False),
}


MANOEUVRES = ("steps", "chirp", "doublet", "random")


@dataclass(frozen=True)
class SysidSpec:
    """ArduPilot SYSID-mode chirp (SID_* parameters) and the doublet/random amplitude."""

    magnitude: float = 0.2  # [stick]
    f_start_hz: float = 0.2
    f_stop_hz: float = 4.0
    t_rec: float = 0.0  # [s]; 0: as long as the channel's segment allows
    t_fade_in: float = 2.0
    t_fade_out: float = 2.0


@dataclass(frozen=True)
class PilotSpec:
    mode: str = "steps"
    programme: Path | None = None
    rate: float = 50.0
    random: bool = False
    operator: dict[str, float] = field(default_factory=dict)
    # Time [s] at which the step programme starts its second round of channels; default the
    # drop time. A pilot who does not know when the payload goes sets it elsewhere, so a
    # manoeuvre straddles the drop.
    split: float | None = None
    manoeuvres: tuple[str, ...] = ("steps",)
    sysid: SysidSpec = field(default_factory=SysidSpec)


@dataclass(frozen=True)
class Scenario:
    """A parsed scenario (units in the module docstring)."""

    name: str = "default"
    description: str = ""
    duration: float = 180.0
    dt: float = 0.005
    drop_time: float | None = None
    drop_event_in_log: bool = True
    start_time: float = 1_700_000_000.0
    client_timeout: float = 1.0
    payload_mass: float = 0.4
    payload_arm: float = 0.2
    payload_servo: int = 9
    release_pwm: int = 1900
    home_lat: float = 47.397742
    home_lon: float = 8.545594
    home_alt: float = 488.0
    hold_alt: float = 20.0
    battery_cells: int = 4
    channels: dict[str, ChannelSpec] = field(default_factory=lambda: dict(DEFAULT_CHANNELS))
    pilot: PilotSpec = field(default_factory=PilotSpec)
    streams: dict[str, float] = field(default_factory=lambda: dict(DEFAULT_STREAMS))
    wind: WindSpec | None = None
    source: str = "<defaults>"

    def payload_channel(self, name: str, payload_mass: float | None = None) -> PayloadChannel:
        """The paper's physical channel for `name` with the payload on board."""
        c = self.channels[name]
        kind = KINDS[name]
        arm = c.arm if c.arm is not None else self.payload_arm
        mass = self.payload_mass if payload_mass is None else payload_mass
        return PayloadChannel(kind, c.inertia, c.damping, c.stiffness, c.effectiveness, mass,
                              arm if kind == "angular" else 0.0, c.delay)

    def models(self, name: str) -> tuple[SecondOrder, SecondOrder]:
        """(with payload, after release) models of channel `name`."""
        return self.payload_channel(name).models()

    def with_(self, **changes: Any) -> Scenario:
        return replace(self, **changes)


def list_scenarios() -> list[str]:
    """Names of the bundled scenarios."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))


def resolve(scenario: str | Path | Scenario | None) -> Scenario:
    """A Scenario from a bundled name, a file path, or an already-built Scenario."""
    if scenario is None:
        return Scenario()
    if isinstance(scenario, Scenario):
        return scenario
    p = Path(scenario)
    if p.suffix.lower() in (".toml", ".json") or p.exists():
        return load_scenario(p)
    bundled = SCENARIO_DIR / f"{scenario}.toml"
    if bundled.exists():
        # named by its place in the package, not this machine's path (truth files get
        # committed: the same flight must give the same file on every checkout)
        return load_scenario(bundled).with_(source=f"sitl/scenarios/{scenario}.toml")
    raise DataError(f"unknown scenario {str(scenario)!r}: not a file and not one of the bundled "
                    f"scenarios ({', '.join(list_scenarios())})")


def load_scenario(path: str | Path) -> Scenario:
    """Parse a scenario file; errors name the file and the offending key."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise DataError(f"cannot read scenario file {path}: {exc.strerror or exc}") from None
    try:
        if path.suffix.lower() == ".json":
            data = json.loads(raw.decode("utf-8"))
        else:
            data = tomllib.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError, tomllib.TOMLDecodeError) as exc:
        raise DataError(f"scenario file {path} is not valid "
                        f"{'JSON' if path.suffix.lower() == '.json' else 'TOML'}: {exc}") from None
    if not isinstance(data, dict):
        raise DataError(f"scenario file {path}: top level must be a table")
    return parse_scenario(data, str(path), base_dir=path.parent)


def parse_scenario(data: dict[str, Any], source: str = "<dict>",
                   base_dir: Path | None = None) -> Scenario:
    """Build a Scenario from a parsed mapping (as a TOML/JSON file holds it)."""
    r = _Reader(data, source)
    kw: dict[str, Any] = {"source": source}
    kw.update(_top_level(r, source))
    kw.update(_payload(r.table("payload")))
    kw.update(_vehicle(r.table("vehicle")))
    kw["channels"] = _channels(r.table("channels"), source)
    kw["pilot"] = _pilot(r.table("pilot"), source, base_dir)
    kw["streams"] = _streams(r.table("streams"), source)
    kw["wind"] = _wind(r.table("wind"), source) if "wind" in data else None
    r.done()
    sc = Scenario(**kw)
    if sc.drop_time is not None and sc.drop_time > sc.duration:
        raise DataError(f"scenario {source}: drop_time {sc.drop_time} s is after the end of the "
                        f"flight (duration {sc.duration} s)")
    return sc


_BASE = Scenario()


def _top_level(r: _Reader, source: str) -> dict[str, Any]:
    base = _BASE
    kw: dict[str, Any] = {}
    kw["name"] = r.string("name", Path(source).stem if source.endswith((".toml", ".json"))
                          else base.name)
    kw["description"] = r.string("description", "")
    kw["duration"] = r.number("duration", base.duration, lo=0.1)
    kw["dt"] = r.number("dt", base.dt, lo=1e-4, hi=0.05)
    drop = r.number("drop_time", -1.0, lo=-math.inf)
    kw["drop_time"] = drop if drop >= 0 else None
    kw["drop_event_in_log"] = r.boolean("drop_event_in_log", base.drop_event_in_log)
    kw["start_time"] = r.number("start_time", base.start_time, lo=0.0, hi=4e9)
    kw["client_timeout"] = r.number("client_timeout", base.client_timeout, lo=0.05, hi=60)
    return kw


def _payload(pl: _Reader) -> dict[str, Any]:
    base = _BASE
    kw = {"payload_mass": pl.number("mass", base.payload_mass, lo=0.0, hi=1e3),
          "payload_arm": pl.number("arm", base.payload_arm, lo=0.0, hi=100.0),
          "payload_servo": int(pl.number("servo", base.payload_servo, lo=1, hi=32)),
          "release_pwm": int(pl.number("release_pwm", base.release_pwm, lo=800, hi=2200))}
    pl.done()
    return kw


def _vehicle(ve: _Reader) -> dict[str, Any]:
    base = _BASE
    kw = {"home_lat": ve.number("home_lat", base.home_lat, lo=-90, hi=90),
          "home_lon": ve.number("home_lon", base.home_lon, lo=-180, hi=180),
          "home_alt": ve.number("home_alt", base.home_alt, lo=-500, hi=9000),
          "hold_alt": ve.number("hold_alt", base.hold_alt, lo=0.0, hi=10000),
          "battery_cells": int(ve.number("battery_cells", base.battery_cells, lo=1, hi=14))}
    ve.done()
    return kw


def _channels(ch: _Reader, source: str) -> dict[str, ChannelSpec]:
    channels = dict(DEFAULT_CHANNELS)
    for name in ch.keys():
        if name not in CHANNELS:
            raise DataError(f"scenario {source}: unknown channel [channels.{name}] "
                            f"(channels: {', '.join(CHANNELS)})")
        channels[name] = _channel(ch.table(name), DEFAULT_CHANNELS[name], name, source)
    ch.done()
    return channels


def _channel(c: _Reader, d: ChannelSpec, name: str, source: str) -> ChannelSpec:
    hold = c.pair("hold", d.hold)
    arm = c.number("arm", -1.0 if d.arm is None else d.arm, lo=-1.0, hi=100)
    axis = c.string("axis", d.axis)
    if axis not in AXES:
        raise DataError(f"scenario {source}: channels.{name}.axis must be one of "
                        f"{', '.join(AXES)}, not {axis!r}")
    spec = ChannelSpec(
        inertia=c.number("inertia", d.inertia, lo=1e-6, hi=1e6),
        damping=c.number("damping", d.damping, lo=0.0, hi=1e6),
        stiffness=c.number("stiffness", d.stiffness, lo=1e-6, hi=1e6),
        effectiveness=c.number("effectiveness", d.effectiveness, lo=-1e6, hi=1e6),
        delay=c.number("delay", d.delay, lo=0.0, hi=2.0),
        noise=c.number("noise", d.noise, lo=0.0, hi=1e3),
        axis=axis,
        sign=1.0 if c.number("sign", d.sign, lo=-1, hi=1) >= 0 else -1.0,
        arm=None if arm < 0 else arm,
        amplitude=c.number("amplitude", d.amplitude, lo=0.0, hi=1e3),
        hold=hold,
        pilot=c.boolean("pilot", d.pilot),
        lag=c.number("lag", d.lag, lo=0.0, hi=2.0),
    )
    c.done()
    return spec


def _pilot(pi: _Reader, source: str, base_dir: Path | None) -> PilotSpec:
    mode = pi.string("mode", "steps")
    if mode not in ("steps", "programme", "none"):
        raise DataError(f"scenario {source}: pilot.mode must be steps, programme or none, "
                        f"not {mode!r}")
    prog = pi.string("programme", "")
    prog_path = None
    if prog:
        prog_path = Path(prog)
        if not prog_path.is_absolute() and base_dir is not None:
            prog_path = base_dir / prog_path
    if mode == "programme" and prog_path is None:
        raise DataError(f"scenario {source}: pilot.mode = \"programme\" needs pilot.programme "
                        "(a CSV or JSON stick programme file)")
    op: dict[str, float] = {}
    for key in ("gain", "lead", "integral", "reaction_delay", "neuromuscular_lag", "remnant",
                "remnant_bw"):
        if key in pi.data:
            op[key] = pi.number(key, 0.0, lo=0.0, hi=100.0)
    split = pi.number("split", -1.0, lo=-1.0) if "split" in pi.data else None
    manoeuvres = pi.strings("manoeuvres", ("steps",), MANOEUVRES)
    base = SysidSpec()
    sysid = SysidSpec(
        magnitude=pi.number("sid_magnitude", base.magnitude, lo=0.0, hi=1.0),
        f_start_hz=pi.number("sid_f_start_hz", base.f_start_hz, lo=1e-3, hi=100.0),
        f_stop_hz=pi.number("sid_f_stop_hz", base.f_stop_hz, lo=1e-3, hi=100.0),
        t_rec=pi.number("sid_t_rec", base.t_rec, lo=0.0, hi=1e4),
        t_fade_in=pi.number("sid_t_fade_in", base.t_fade_in, lo=0.0, hi=1e4),
        t_fade_out=pi.number("sid_t_fade_out", base.t_fade_out, lo=0.0, hi=1e4))
    if sysid.f_stop_hz < sysid.f_start_hz:
        raise DataError(f"scenario {source}: pilot.sid_f_stop_hz ({sysid.f_stop_hz}) is below "
                        f"pilot.sid_f_start_hz ({sysid.f_start_hz})")
    spec = PilotSpec(mode, prog_path, pi.number("rate", 50.0, lo=1.0, hi=1000.0),
                     pi.boolean("random", False), op, split, manoeuvres, sysid)
    pi.done()
    return spec


def _streams(st: _Reader, source: str) -> dict[str, float]:
    streams = dict(DEFAULT_STREAMS)
    for key in st.keys():
        if key.upper() not in DEFAULT_STREAMS:
            raise DataError(f"scenario {source}: streams.{key} is not a streamed message "
                            f"({', '.join(DEFAULT_STREAMS)})")
        streams[key.upper()] = st.number(key, 0.0, lo=0.0, hi=1000.0)
    st.done()
    return streams


def _wind(w: _Reader, source: str) -> WindSpec:
    level = w.string("turbulence", "calm")
    if level not in W20_KT:
        raise DataError(f"scenario {source}: wind.turbulence must be one of "
                        f"{', '.join(W20_KT)}, not {level!r}")
    w20 = w.number("w20", -1.0, lo=0.0, hi=100.0) if "w20" in w.data else None
    spec = WindSpec(speed=w.number("speed", 0.0, lo=0.0, hi=60.0),
                    direction=w.number("direction", 0.0, lo=-360.0, hi=360.0),
                    turbulence=level, w20=w20,
                    span=w.number("span", 0.5, lo=0.05, hi=20.0),
                    scale=w.number("scale", 1.0, lo=0.0, hi=100.0))
    w.done()
    return spec


class _Reader:
    """Typed access to one table of a scenario, naming file and key in every error."""

    def __init__(self, data: dict[str, Any], source: str, prefix: str = ""):
        self.data = data
        self.source = source
        self.prefix = prefix
        self.used: set[str] = set()

    def _where(self, key: str) -> str:
        return f"scenario {self.source}: {self.prefix}{key}"

    def keys(self) -> list[str]:
        return list(self.data)

    def _get(self, key: str) -> Any:
        self.used.add(key)
        return self.data.get(key)

    def number(self, key: str, default: float, lo: float = -math.inf,
               hi: float = math.inf) -> float:
        v = self._get(key)
        if v is None:
            return float(default)
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise DataError(f"{self._where(key)} must be a number, not {v!r}")
        v = float(v)
        if not math.isfinite(v) or v < lo or v > hi:
            raise DataError(f"{self._where(key)} = {v} is out of range [{lo}, {hi}]")
        return v

    def string(self, key: str, default: str) -> str:
        v = self._get(key)
        if v is None:
            return default
        if not isinstance(v, str):
            raise DataError(f"{self._where(key)} must be a string, not {v!r}")
        return v

    def boolean(self, key: str, default: bool) -> bool:
        v = self._get(key)
        if v is None:
            return default
        if not isinstance(v, bool):
            raise DataError(f"{self._where(key)} must be true or false, not {v!r}")
        return v

    def strings(self, key: str, default: tuple[str, ...], allowed: tuple[str, ...]
                ) -> tuple[str, ...]:
        v = self._get(key)
        if v is None:
            return default
        if isinstance(v, str):
            v = [v]
        if not (isinstance(v, list) and v and all(isinstance(x, str) and x in allowed
                                                  for x in v)):
            raise DataError(f"{self._where(key)} must be a list of {', '.join(allowed)}, "
                            f"not {v!r}")
        return tuple(v)

    def pair(self, key: str, default: tuple[float, float]) -> tuple[float, float]:
        v = self._get(key)
        if v is None:
            return default
        ok = (isinstance(v, list) and len(v) == 2
              and all(isinstance(x, int | float) and not isinstance(x, bool) for x in v))
        if not ok or not (0 < v[0] <= v[1] < 1e4):
            raise DataError(f"{self._where(key)} must be [min, max] seconds with "
                            f"0 < min <= max, not {v!r}")
        return float(v[0]), float(v[1])

    def table(self, key: str) -> _Reader:
        v = self._get(key)
        if v is None:
            v = {}
        if not isinstance(v, dict):
            raise DataError(f"{self._where(key)} must be a table")
        return _Reader(v, self.source, f"{self.prefix}{key}.")

    def done(self) -> None:
        extra = [k for k in self.data if k not in self.used]
        if extra:
            raise DataError(f"scenario {self.source}: unknown key(s) "
                            f"{', '.join(self.prefix + k for k in extra)}")
