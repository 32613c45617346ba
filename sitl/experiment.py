"""The paper's experiment, simulated: 20 operators x 5 damping ratios x 5 attempts.

Each trial: a normalised second-order plant (T = 0.5 s, k = 1) sampled at dt = 0.005 s; a step
reference of random amplitude and time; the operator (sitl.pilot) tracks it through the plant
(compensatory display, closed loop); output noise sigma = noise x |step amplitude| is added to
the recorded response afterwards, as a sensor would.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from mavid import lti2
from mavid.model import SecondOrder
from sitl.pilot import Operator, random_operator

ZETAS = (0.25, 0.5, 0.75, 1.0, 1.25)
T_TRUE = 0.5
DT = 0.005
DURATION = 8.0
OPERATORS = 20
ATTEMPTS = 5
SUBSTEPS = 1  # stick held over each recorded sample; >1: sampled from a faster stick


@dataclass
class PaperTrial:
    """One simulated attempt with its truth. t [s]; y recorded response (noisy); u stick."""

    operator: int
    attempt: int
    truth: SecondOrder
    t: np.ndarray
    y: np.ndarray
    u: np.ndarray
    y_clean: np.ndarray
    step_time: float
    step_amplitude: float

    @property
    def name(self) -> str:
        return f"op{self.operator:02d}_zeta{self.truth.zeta:.2f}_try{self.attempt}"


def simulate_trial(plant: SecondOrder, params, rng: np.random.Generator, noise: float = 0.0,
                   dt: float = DT, duration: float = DURATION, substeps: int = SUBSTEPS
                   ) -> PaperTrial:
    """One closed-loop attempt, recorded every dt [s].

    substeps = 1: the joystick is read and held at the recording rate (a fixed-step simulator
    at dt), so the log's u[k] is exactly what the plant saw over [t_k, t_k+1). substeps > 1:
    operator and plant run that many times faster and the log samples the moving stick. The
    operator sees the clean response; the log gets the noise.
    """
    h = dt / substeps
    operator = Operator(params, h, rng)
    n = int(round(duration / dt))
    A, B, _ = plant.ss()
    phi, gam, _ = lti2.discretise(A, B, h)
    p11, p12, p21, p22 = (float(v) for v in phi.ravel())
    g1, g2 = float(gam[0]), float(gam[1])
    amp = float(rng.uniform(0.2, 0.8) * rng.choice([-1.0, 1.0]))
    ts = float(rng.uniform(0.5, 2.0))
    x1 = x2 = 0.0
    y = np.empty(n)
    u = np.empty(n)
    k_step = int(round(ts / h))
    step = operator.step
    for i in range(n * substeps):
        ui = step(amp if i >= k_step else 0.0, x1)
        if i % substeps == 0:
            y[i // substeps] = x1
            u[i // substeps] = ui
        x1, x2 = p11 * x1 + p12 * x2 + g1 * ui, p21 * x1 + p22 * x2 + g2 * ui
    t = np.arange(n) * dt
    y_meas = y + rng.normal(0.0, noise * abs(amp), n) if noise > 0 else y.copy()
    return PaperTrial(0, 0, plant, t, y_meas, u, y, ts, amp)


def paper_trials(trials: int = OPERATORS * len(ZETAS) * ATTEMPTS, noise: float = 0.0,
                 seed: int = 0, substeps: int = SUBSTEPS) -> Iterator[PaperTrial]:
    """The experiment's trials, interleaved over damping ratios so any prefix is balanced."""
    rng_ops = np.random.default_rng(seed)
    ops = [random_operator(rng_ops) for _ in range(OPERATORS)]
    order = [(a, o, z) for a in range(ATTEMPTS) for o in range(OPERATORS) for z in ZETAS]
    for count, (a, o, z) in enumerate(order):
        if count >= trials:
            return
        rng = np.random.default_rng([seed, o, a, int(z * 100)])
        tr = simulate_trial(SecondOrder(T_TRUE, z), ops[o], rng, noise, substeps=substeps)
        tr.operator, tr.attempt = o, a
        yield tr
