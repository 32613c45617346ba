"""Random plants, inputs and damage: identify answers or raises a MavidError, nothing else."""

from __future__ import annotations

import numpy as np
import pytest

from mavid.errors import MavidError
from mavid.identify import identify
from mavid.model import SecondOrder


def _case(rng: np.random.Generator):
    n = int(rng.integers(20, 2500))
    dt = float(rng.choice([0.001, 0.005, 0.02, 0.1]))
    t = np.arange(n) * dt
    kind = int(rng.integers(0, 5))
    u = np.zeros(n)
    if kind == 0:
        u = rng.normal(size=n)
    elif kind == 1:
        for _ in range(int(rng.integers(1, 6))):
            u[int(rng.integers(0, n)):] += rng.normal()
    elif kind == 2:
        u = np.sin(t * rng.uniform(0.1, 20))
    elif kind == 3:
        u = np.cumsum(rng.normal(size=n))
    else:
        u = rng.integers(-2, 3, size=n).astype(float)
    T = float(np.exp(rng.uniform(np.log(dt), np.log(max(n * dt, 2 * dt)))))
    k = float(rng.normal() * 10 ** rng.uniform(-3, 3))
    model = SecondOrder(T, float(rng.uniform(0.01, 3)), k,
                        float(rng.uniform(0, min(0.5, 0.3 * n * dt))), float(rng.normal() * 100))
    y = model.simulate(u, dt, x0=(float(rng.normal()), float(rng.normal())))
    y = y + rng.normal(size=n) * 10 ** rng.uniform(-8, 0) * (np.std(y) + 1e-9)
    if rng.random() < 0.1:
        y[int(rng.integers(0, n))] = np.nan
    return t, u, y


@pytest.mark.filterwarnings("error::RuntimeWarning")  # no numpy noise reaches the user either
@pytest.mark.parametrize("seed", range(4))
def test_random_data_never_raises_anything_else(seed):
    rng = np.random.default_rng(seed)
    answered = 0
    for i in range(60):
        t, u, y = _case(rng)
        for method in ("default", "paper", "oe") if i % 10 == 0 else ("default",):
            try:
                r = identify(t, u, y, method=method, input_hold=str(rng.choice(["zoh", "foh"])))
            except MavidError:
                continue
            answered += 1
            # a number that is not trustworthy says so
            assert r.trustworthy or (np.isfinite(r.T) and r.T > 0 and np.isfinite(r.zeta))
    assert answered >= 20
