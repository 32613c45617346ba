"""The vehicle's motion channels: second-order links integrated exactly, step by step.

Each channel holds the state x = (y, dy/dt) of W(s) = k e^(-delay s)/(T^2 s^2 + 2 T zeta s + 1)
and advances it by one step dt with the exact zero-order-hold transition (matrix exponential),
including a fractional-sample actuator delay (the input switch falls inside the step, as in
`mavid.model.SecondOrder.simulate`, which is the reference the tests compare against). A model
change (payload release, parameter set) swaps the matrices and keeps x, so the response is
continuous across it.

The per-step loop is plain Python floats: with 2x2 matrices that beats numpy calls by far.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import linalg

from mavid.model import SecondOrder


def _zoh(A: np.ndarray, B: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH transition and input vector over h [s] (augmented matrix exponential)."""
    n = A.shape[0]
    M = np.zeros((n + 1, n + 1))
    M[:n, :n] = A * h
    M[:n, n] = B * h
    E = linalg.expm(M)
    return E[:n, :n], E[:n, n]


class ChannelSim:
    """One channel at a fixed step dt [s]; `step(u)` applies stick u over [t, t+dt)."""

    __slots__ = ("model", "dt", "y", "v", "_p", "_gn", "_go", "_gd", "_m", "_buf", "_i", "_n",
                 "_lag", "_a")

    def __init__(self, model: SecondOrder, dt: float, u0: float = 0.0, lag: float = 0.0):
        """lag [s]: an extra first-order actuator pole 1/(lag s + 1) before the delay (a
        deliberately third-order plant; 0: none); its state advances exactly over each step
        and its new value is what the second-order link sees for that step (dt << lag)."""
        if dt <= 0:
            raise ValueError("integration step dt must be > 0 s")
        self.dt = dt
        self._lag = 1.0 - math.exp(-dt / lag) if lag > 0 else 0.0
        self._a = u0
        self.y = 0.0  # output deviation (bias excluded)
        self.v = 0.0  # its time derivative
        self._buf: list[float] = []
        self._m = -1
        self.set_model(model, u0)

    def set_model(self, model: SecondOrder, u_fill: float | None = None) -> None:
        """Swap the plant matrices; the state (y, dy/dt) and the delay line carry over."""
        A, B, _ = model.ss()
        dt = self.dt
        m, frac = divmod(model.delay / dt, 1.0)
        m = int(m)
        if frac > 1 - 1e-9:
            m, frac = m + 1, 0.0
        tau = frac * dt
        phi_a, gam_a = _zoh(A, B, dt - tau)
        phi, gam_d = _zoh(A, B, dt)
        _, gam_b = _zoh(A, B, tau)
        g_old = phi_a @ gam_b
        self._p = (float(phi[0, 0]), float(phi[0, 1]), float(phi[1, 0]), float(phi[1, 1]))
        self._gn = (float(gam_a[0]), float(gam_a[1]))
        self._go = (float(g_old[0]), float(g_old[1]))
        self._gd = (float(gam_d[0]), float(gam_d[1]))  # disturbance: no actuator delay
        if m != self._m:
            # Delay line of the last m + 2 inputs (ring buffer); a new delay keeps the history.
            fill = u_fill if u_fill is not None else (self._buf[self._i] if self._buf else 0.0)
            old = self._ordered() if self._buf else []
            n = m + 2
            hist = ([fill] * n + old)[-n:]
            self._buf = hist
            self._n = n
            self._i = n - 1  # index of the newest input
            self._m = m
        self.model = model

    def _ordered(self) -> list[float]:
        i, b = self._i, self._buf
        return b[i + 1:] + b[: i + 1]

    def step(self, u: float) -> float:
        """Advance by dt with stick u held; returns the new output y (bias excluded)."""
        if self._lag:
            self._a += self._lag * (u - self._a)
            u = self._a
        b = self._buf
        n = self._n
        i = self._i + 1
        if i == n:
            i = 0
        b[i] = u
        self._i = i
        # newest at i; u[n-m] is m back, u[n-m-1] is m+1 back
        u_new = b[i - self._m]  # negative indices wrap round the ring
        u_old = b[i - self._m - 1]
        p00, p01, p10, p11 = self._p
        gn0, gn1 = self._gn
        go0, go1 = self._go
        y, v = self.y, self.v
        self.y = p00 * y + p01 * v + gn0 * u_new + go0 * u_old
        self.v = p10 * y + p11 * v + gn1 * u_new + go1 * u_old
        return self.y


    def step_disturbed(self, u: float, d: float) -> float:
        """step(u) with a disturbance d (channel input units) at the plant input, held over the
        step: a force or moment, so it bypasses the actuator delay."""
        self.step(u)
        gd0, gd1 = self._gd
        self.y += gd0 * d
        self.v += gd1 * d
        return self.y


def simulate_open_loop(model: SecondOrder, u: np.ndarray, dt: float,
                       u_before: float = 0.0) -> np.ndarray:
    """y[n] at n dt for input u held over [n dt, (n+1) dt), using ChannelSim (for tests)."""
    sim = ChannelSim(model, dt, u_before)
    out = np.empty(len(u))
    for n, un in enumerate(np.asarray(u, dtype=float)):
        out[n] = sim.y
        sim.step(float(un))
    return out + model.bias


def wrap_pi(a: float) -> float:
    """Angle wrapped to [-pi, pi) [rad]."""
    return (a + math.pi) % (2 * math.pi) - math.pi
