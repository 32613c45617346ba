"""Second-order link W(s) = k e^(-delay s) / (T^2 s^2 + 2 T zeta s + 1) and its physics.

Times in seconds; gain k in output units per input unit; bias in output units (a constant
added to the output: trim offset of the channel).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from mavid import lti2


@dataclass(frozen=True)
class StepMetrics:
    """Unit-step response figures: overshoot in %, times in seconds."""

    overshoot_percent: float
    peak_time: float
    rise_time: float  # 10 % -> 90 % of the final value
    settling_time: float  # last entry into the +-2 % band


@dataclass(frozen=True)
class SecondOrder:
    """W(s) = k e^(-delay s) / (T^2 s^2 + 2 T zeta s + 1), output offset by `bias`.

    T: time constant [s] (> 0); zeta: damping ratio [-] (>= 0); k: static gain;
    delay: transport delay [s] (>= 0); bias: output offset [output units].
    """

    T: float
    zeta: float
    k: float = 1.0
    delay: float = 0.0
    bias: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.T) and self.T > 0):
            raise ValueError(f"time constant T must be a positive finite number, got {self.T!r}")
        if not (math.isfinite(self.zeta) and self.zeta >= 0):
            raise ValueError(f"damping ratio zeta must be finite and >= 0, got {self.zeta!r}")
        if not (math.isfinite(self.delay) and self.delay >= 0):
            raise ValueError(f"delay must be finite and >= 0 s, got {self.delay!r}")
        if not (math.isfinite(self.k) and math.isfinite(self.bias)):
            raise ValueError("gain k and bias must be finite")

    # -- descriptions -------------------------------------------------------------------------
    @property
    def wn(self) -> float:
        """Natural frequency [rad/s] = 1/T."""
        return 1.0 / self.T

    @property
    def p1(self) -> float:
        """Regression parameter p1 = T^2 [s^2] (paper eq. 12)."""
        return self.T**2

    @property
    def p2(self) -> float:
        """Regression parameter p2 = 2 T zeta [s] (paper eq. 12)."""
        return 2.0 * self.T * self.zeta

    def poles(self) -> np.ndarray:
        """The two poles [rad/s] of the denominator."""
        return np.roots([self.T**2, 2 * self.T * self.zeta, 1.0])

    def tf(self) -> tuple[np.ndarray, np.ndarray]:
        """Numerator and denominator (delay excluded) as for scipy.signal."""
        return np.array([self.k]), np.array([self.T**2, 2 * self.T * self.zeta, 1.0])

    def ss(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """State space (A, B, C) with state [y - bias, dy/dt], delay excluded."""
        A, B = state_matrices(self.T, self.zeta, self.k)
        return A, B, np.array([1.0, 0.0])

    def to_dict(self) -> dict[str, float]:
        return asdict(self)

    def with_(self, **changes: float) -> SecondOrder:
        d = self.to_dict()
        d.update(changes)
        return SecondOrder(**d)

    # -- simulation ---------------------------------------------------------------------------
    def simulate(
        self,
        u: np.ndarray,
        dt: float,
        x0: tuple[float, float] | None = None,
        u_before: float | None = None,
    ) -> np.ndarray:
        """Exact sampled response to a zero-order-hold input.

        u[n] is held over [n dt, (n+1) dt); y[n] is the output at n dt, so y[0] depends on x0
        only. x0 = (y(0) - bias, dy/dt(0)), default at rest. The delayed input before the first
        sample is `u_before` (default u[0]). Fractional-sample delays are exact: the input switch
        falls inside the interval.
        """
        return response(self.T, self.zeta, self.k, self.delay, self.bias, u, dt, x0, u_before)

    def step_response(self, t_end: float | None = None, dt: float | None = None):
        """(t, y) of the unit step response, delay and bias included."""
        t_end = t_end if t_end is not None else self.delay + 12.0 * self.T * max(1.0, self.zeta)
        t_end = max(t_end, self.delay + 10.0 * self.T / max(self.zeta, 0.05))
        dt = dt if dt is not None else self.T / 200.0
        n = int(round(t_end / dt)) + 1
        t = np.arange(n) * dt
        return t, self.simulate(np.ones(n), dt, u_before=0.0)

    def step_metrics(self) -> StepMetrics:
        """Overshoot, peak time, 10-90 % rise time, 2 % settling time of the step response."""
        t, y = self.step_response()
        y = y - self.bias
        final = self.k
        if final == 0:
            raise ValueError("step metrics need a non-zero gain k")
        yn = y / final
        ipk = int(np.argmax(yn))
        over = max(0.0, (yn[ipk] - 1.0) * 100.0)
        t10 = t[np.argmax(yn >= 0.1)]
        t90 = t[np.argmax(yn >= 0.9)]
        outside = np.nonzero(np.abs(yn - 1.0) > 0.02)[0]
        ts = t[outside[-1] + 1] if outside.size and outside[-1] + 1 < t.size else t[0]
        return StepMetrics(over, float(t[ipk]) if over > 0 else math.inf, float(t90 - t10),
                           float(ts))

    # -- physics (paper eqs. 1-8) -------------------------------------------------------------
    @classmethod
    def from_physical(cls, M: float, C: float, K: float, Ku: float, delay: float = 0.0,
                      bias: float = 0.0) -> SecondOrder:
        """M x'' + C x' + K x = Ku u  ->  T = sqrt(M/K), zeta = C/(2 sqrt(M K)), k = Ku/K."""
        if M <= 0 or K <= 0:
            raise ValueError(f"inertia/mass M and stiffness K must be > 0 (got M={M}, K={K})")
        return cls(math.sqrt(M / K), C / (2.0 * math.sqrt(M * K)), Ku / K, delay, bias)

    def to_physical(self, K: float = 1.0) -> dict[str, float]:
        """Physical coefficients for a chosen stiffness K (the normalised form fixes ratios)."""
        T, z = self.T, self.zeta
        return {"M": T**2 * K, "C": 2 * T * z * K, "K": K, "Ku": self.k * K}


def state_matrices(T: float, zeta: float, k: float) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of T^2 y'' + 2 T zeta y' + y = k u with state [y, dy/dt] (no checks)."""
    return (np.array([[0.0, 1.0], [-1.0 / T**2, -2.0 * zeta / T]]),
            np.array([0.0, k / T**2]))


def response(T: float, zeta: float, k: float, delay: float, bias: float, u: np.ndarray,
             dt: float, x0: tuple[float, float] | None = None,
             u_before: float | None = None, hold: str = "zoh",
             u_after: float | None = None) -> np.ndarray:
    """SecondOrder.simulate without parameter checks (estimators pass through zeta < 0 and
    delays in [-dt, 0), where u[n+1] is what acts at the end of step n).

    hold="foh": u is linear between its samples (u_after: the sample after the last one,
    which a delay's fraction reaches into; default the last one)."""
    u = np.asarray(u, dtype=float)
    n = u.size
    if n == 0:
        return np.zeros(0)
    A, B = state_matrices(T, zeta, k)
    # A delay down to -dt is allowed: it absorbs a logged input that is sampled, not held.
    m, frac = lti2.split_delay(delay, dt)
    ub = u[0] if u_before is None else float(u_before)
    ua = u[-1] if u_after is None else float(u_after)
    pad = np.concatenate([np.full(m + 1, ub), u, [ua, ua]])
    phi = lti2.expm2(A, dt)
    y = np.zeros(n)
    # x[k+1] = phi x[k] + c0 pad[k] + c1 pad[k+1] + c2 pad[k+2]: u[k - m - 1] is pad[k]
    for j, c in enumerate(lti2.input_vectors(A, B, dt, frac, hold)):
        if c[0] != 0 or c[1] != 0:
            y += lti2.run(phi, c, pad[j : j + n], state=0)
    if x0 is not None and (x0[0] != 0 or x0[1] != 0):
        y += lti2.free(phi, np.asarray(x0, dtype=float), n, state=0)
    return y + bias


@dataclass(frozen=True)
class PayloadChannel:
    """Physical channel with a suspended payload (paper section 3.1).

    kind: "angular" (roll/pitch: inertia J = J_u + m_L h^2), "height" (altitude: mass
    M = m_u + m_L, gain unchanged) or "velocity" (forward/lateral speed: mass M; the
    control effectiveness per unit mass rises when the mass falls, so k scales with M1/M2, the
    paper's 3.1.3 reading). inertia: J_u [kg m^2] or m_u [kg] of the bare vehicle; damping C;
    stiffness K; effectiveness Ku; payload_mass m_L [kg]; arm h [m] (angular only).
    """

    kind: str
    inertia: float
    damping: float
    stiffness: float
    effectiveness: float
    payload_mass: float
    arm: float = 0.0
    delay: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in ("angular", "height", "velocity"):
            raise ValueError(f"channel kind must be angular, height or velocity, not {self.kind!r}")
        if self.payload_mass < 0:
            raise ValueError("payload mass must be >= 0 kg")

    def loaded_inertia(self) -> float:
        """J_1 = J_u + m_L h^2 (angular) or M_1 = m_u + m_L, in kg m^2 or kg."""
        if self.kind == "angular":
            return self.inertia + self.payload_mass * self.arm**2
        return self.inertia + self.payload_mass

    def models(self) -> tuple[SecondOrder, SecondOrder]:
        """(before the drop, after the drop)."""
        m1, m2 = self.loaded_inertia(), self.inertia
        pre = SecondOrder.from_physical(m1, self.damping, self.stiffness, self.effectiveness,
                                        self.delay)
        ku2 = self.effectiveness * (m1 / m2 if self.kind == "velocity" else 1.0)
        post = SecondOrder.from_physical(m2, self.damping, self.stiffness, ku2, self.delay)
        return pre, post


def inertia_ratio(T_pre: float, T_post: float) -> float:
    """After/before inertia (or mass) ratio (T2/T1)^2, valid for unchanged stiffness."""
    return (T_post / T_pre) ** 2


def payload_fraction(T_pre: float, T_post: float) -> float:
    """Share of the loaded inertia that left with the payload: 1 - (T2/T1)^2."""
    return 1.0 - inertia_ratio(T_pre, T_post)
