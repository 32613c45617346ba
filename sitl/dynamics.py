"""The simulated airframe: six second-order channels, the payload, heading and position.

Channel inputs are the stick axes (-1..1): channel u = sign * stick[axis]. Channel outputs are
deviations from the trim/hold point: roll, pitch [rad]; altitude above the hold point [m];
forward, lateral velocity [m/s] in the body-level frame; yaw rate [rad/s]. The heading
integrates the yaw rate and the north/east position integrates the velocities rotated by it.
"""

from __future__ import annotations

import math
from dataclasses import replace

from mavid.model import SecondOrder
from sitl.plant import ChannelSim, wrap_pi
from sitl.scenario import AXES, CHANNELS, ChannelSpec, Scenario
from sitl.wind import CHANNEL_ORDER, Wind


class Dynamics:
    """Integrates the airframe at the scenario's step dt; `step(sticks)` advances by dt."""

    def __init__(self, sc: Scenario, seed: int = 0):
        self.sc = sc
        self.dt = sc.dt
        self.specs: dict[str, ChannelSpec] = dict(sc.channels)
        self.payload_mass = sc.payload_mass
        self.payload_arm = sc.payload_arm
        self.released = False
        self.release_time: float | None = None
        self.n = 0  # steps taken
        self.models: dict[str, tuple[SecondOrder, SecondOrder]] = {}
        self.sims: dict[str, ChannelSim] = {}
        for name in CHANNELS:
            self.models[name] = self._models(name)
            self.sims[name] = ChannelSim(self.models[name][0], self.dt,
                                         lag=self.specs[name].lag)
        self._axis_index = {a: i for i, a in enumerate(AXES)}
        self._loop = [(self.sims[c], self._axis_index[self.specs[c].axis], self.specs[c].sign)
                      for c in CHANNELS]
        self.psi = 0.0  # heading [rad], 0 = north
        # Wind: disturbances at the plant inputs (sitl.wind); None keeps the calm-air loop.
        self.wind = Wind(sc.wind, sc.hold_alt, self.dt, seed) if sc.wind is not None else None
        assert CHANNEL_ORDER == CHANNELS
        self._dscale = [1.0] * len(CHANNELS)
        self.disturbance = [0.0] * len(CHANNELS)  # applied over the last step
        self.north = 0.0  # [m] from home
        self.east = 0.0

    @property
    def t(self) -> float:
        """Simulation time [s]."""
        return self.n * self.dt

    def _models(self, name: str, specs: dict[str, ChannelSpec] | None = None,
                payload_mass: float | None = None,
                payload_arm: float | None = None) -> tuple[SecondOrder, SecondOrder]:
        sc = self.sc.with_(channels=specs if specs is not None else self.specs,
                           payload_mass=self.payload_mass if payload_mass is None
                           else payload_mass,
                           payload_arm=self.payload_arm if payload_arm is None else payload_arm)
        return sc.models(name)

    def current_model(self, name: str) -> SecondOrder:
        pre, post = self.models[name]
        return post if self.released else pre

    def release(self) -> bool:
        """Drop the payload now; False if it was already gone. The states carry over."""
        if self.released:
            return False
        self.released = True
        self.release_time = self.t
        for name in CHANNELS:
            self.sims[name].set_model(self.models[name][1])
        self._rescale()
        return True

    def _rescale(self) -> None:
        """A gust is a force: in channel input units it is divided by the current control
        effectiveness (a velocity channel's k rises at the drop, its gusts do not)."""
        for i, c in enumerate(CHANNELS):
            pre = self.models[c][0]
            self._dscale[i] = pre.k / self.current_model(c).k if self.current_model(c).k else 1.0

    def reconfigure(self, name: str | None = None, **spec_changes: float) -> None:
        """Change a channel's physics (or, with name None, payload mass/arm) in flight.

        All new models are built before anything changes: an invalid combination raises
        ValueError and leaves the plant as it was."""
        specs = dict(self.specs)
        mass = spec_changes.get("payload_mass", self.payload_mass) if name is None else None
        arm = spec_changes.get("payload_arm", self.payload_arm) if name is None else None
        if name is not None:
            specs[name] = replace(specs[name], **spec_changes)
        names = list(CHANNELS) if name is None else [name]
        new = {c: self._models(c, specs, mass, arm) for c in names}
        self.specs = specs
        if name is None:
            self.payload_mass, self.payload_arm = mass, arm
        for c, models in new.items():
            self.models[c] = models
            self.sims[c].set_model(models[1] if self.released else models[0])
        self._rescale()

    def outputs(self) -> dict[str, float]:
        """Channel outputs (deviations, bias excluded) by channel name."""
        return {c: s.y for c, s in self.sims.items()}

    def rates(self) -> dict[str, float]:
        """Time derivatives of the channel outputs."""
        return {c: s.v for c, s in self.sims.items()}

    def step(self, sticks: list[float]) -> None:
        """Advance by dt with the four stick axes (roll, pitch, throttle, yaw) held."""
        if self.wind is None:
            for sim, ai, sign in self._loop:
                sim.step(sign * sticks[ai])
        else:
            d = self.wind.step()
            self.disturbance = d
            for (sim, ai, sign), di, sc in zip(self._loop, d, self._dscale, strict=True):
                sim.step_disturbed(sign * sticks[ai], di * sc)
        dt = self.dt
        s = self.sims
        self.psi = wrap_pi(self.psi + s["yaw_rate"].y * dt)
        vn, ve = self.velocity_ne()
        self.north += vn * dt
        self.east += ve * dt
        self.n += 1

    def velocity_ne(self) -> tuple[float, float]:
        """North and east velocity [m/s] from forward/lateral and heading."""
        f = self.sims["forward"].y
        lat = self.sims["lateral"].y
        c, sn = math.cos(self.psi), math.sin(self.psi)
        return f * c - lat * sn, f * sn + lat * c
