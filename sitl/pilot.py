"""Human operator model for compensatory tracking (the pilot in the loop).

The operator sees the error e = r - y after a reaction delay, applies lead/integral
compensation (the crossover-model adaptation to a second-order plant) plus remnant (coloured
noise), which the neuromuscular lag and the limb's inertia then smooth (the stick moves
continuously: a hand cannot jump the gimbal in one sample); the joystick saturates at +-1
and quantises (10-bit axes, like the paper's Logitech Extreme 3D Pro). All times in seconds,
stick in -1..1.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class OperatorParams:
    """gain [stick/unit error], lead [s], integral [1/s], reaction delay [s], neuromuscular lag [s],
    remnant: std of the stick noise [stick units] with bandwidth remnant_bw [rad/s];
    levels: joystick quantisation levels over -1..1 (0 = none); limb_lag [s]: the arm and
    stick inertia, a second lag after the neuromuscular one (0 = none)."""

    gain: float = 1.2
    lead: float = 0.25
    integral: float = 0.8
    reaction_delay: float = 0.2
    neuromuscular_lag: float = 0.1
    remnant: float = 0.01
    remnant_bw: float = 3.0
    levels: int = 1024
    limb_lag: float = 0.04


def random_operator(rng: np.random.Generator) -> OperatorParams:
    """One of a population of operators (spread as in manual-control studies)."""
    return OperatorParams(
        gain=float(rng.uniform(0.9, 1.6)),
        lead=float(rng.uniform(0.15, 0.35)),
        integral=float(rng.uniform(0.4, 1.2)),
        reaction_delay=float(rng.uniform(0.15, 0.28)),
        neuromuscular_lag=float(rng.uniform(0.07, 0.14)),
        remnant=float(rng.uniform(0.003, 0.015)),
        remnant_bw=float(rng.uniform(2.0, 5.0)),
        levels=1024,
        limb_lag=float(rng.uniform(0.03, 0.06)),  # drawn last: earlier draws keep their values
    )


class Operator:
    """Discrete-time operator at a fixed step dt [s]; call `step(r, y)` once per sample."""

    def __init__(self, params: OperatorParams, dt: float, rng: np.random.Generator | None = None):
        if dt <= 0:
            raise ValueError("operator step dt must be > 0 s")
        self.p = params
        self.dt = dt
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self._nd = max(0, int(round(params.reaction_delay / dt)))
        self._a_nm = math.exp(-dt / params.neuromuscular_lag) if params.neuromuscular_lag > 0 else 0
        self._a_limb = math.exp(-dt / params.limb_lag) if params.limb_lag > 0 else 0.0
        self._a_rem = math.exp(-dt * params.remnant_bw)
        # Scales white noise so the AR(1) remnant has the requested standard deviation.
        self._rem_gain = params.remnant * math.sqrt(1 - self._a_rem**2)
        self.reset()

    def reset(self, u0: float = 0.0) -> None:
        self._buf: deque[float] = deque([0.0] * (self._nd + 1), maxlen=self._nd + 1)
        self._e_prev = 0.0
        self._integ = u0 / self.p.integral if self.p.integral > 0 else 0.0
        self._u_nm = u0
        self._u_limb = u0
        self._rem = 0.0
        self.u = u0

    def step(self, r: float, y: float) -> float:
        """Stick command for this sample, given reference r and displayed response y."""
        p = self.p
        self._buf.append(r - y)
        e = self._buf[0]  # what the operator perceived reaction_delay ago
        de = (e - self._e_prev) / self.dt
        self._e_prev = e
        self._integ += e * self.dt
        self._rem = self._a_rem * self._rem + self._rem_gain * float(self.rng.standard_normal())
        # Remnant enters with the command, so the limb's lag smooths it like real stick motion.
        cmd = p.gain * (e + p.lead * de) + p.integral * self._integ + self._rem
        self._u_nm = self._a_nm * self._u_nm + (1 - self._a_nm) * cmd
        # The lead on a stepped error is an impulse; with one lag it would still jump the stick.
        self._u_limb = self._a_limb * self._u_limb + (1 - self._a_limb) * self._u_nm
        u = min(1.0, max(-1.0, self._u_limb))
        if u in (1.0, -1.0):  # the hand stops at the gimbal limit: no wind-up
            self._integ -= e * self.dt
        if p.levels:
            q = 2.0 / (p.levels - 1)
            u = round(u / q) * q
        self.u = u
        return u
