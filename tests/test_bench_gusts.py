"""`mavid bench gusts`' variations: flights unlike the defaults' (other pilot inputs, rates,
smoother gusts, gains of either sign) are what they say, and the default flights stay the
original ones."""

from __future__ import annotations

import numpy as np
import pytest

from mavid.bench import gusts
from mavid.identify.segmented import identify_segments

TRUTH = {"T": 0.5, "zeta": 0.6, "k": -1.4, "delay": 0.04, "bias": 0.2}


@pytest.mark.parametrize("kind", ["3211", "doublet", "random", "prbs"])
def test_each_new_input_is_identified_in_calm_air(kind):
    """Two manoeuvres of the kind at 25 Hz, a negative gain, 0.5 % sensor noise: T, zeta, k
    within 3 % and inside their intervals."""
    var = gusts.Variation(inputs=(kind,), dt=0.04)
    rng = np.random.default_rng(7)
    _, t, u, y = gusts.flight(rng, 0.0, [kind, kind], dict(TRUTH), var)
    assert np.allclose(np.diff(t), 0.04)
    assert np.ptp(u) > 0.3 and np.max(np.abs(u)) <= 1.0
    res, _ = identify_segments(gusts.windows(t, u, y))
    assert res is not None
    for p in ("T", "zeta", "k"):
        v, (lo, hi) = getattr(res, p), getattr(res, f"{p}_ci")
        assert abs(v / TRUTH[p] - 1) < 0.03, (p, v)
        assert lo <= TRUTH[p] <= hi, (p, lo, hi)


def test_second_order_gusts_are_smoother_with_the_same_sigma():
    rng = np.random.default_rng(3)
    d1 = gusts.disturbance(rng, 50_000, 0.05, 0.02, order=1)
    d2 = gusts.disturbance(rng, 50_000, 0.05, 0.02, order=2)
    assert np.std(d2) == pytest.approx(0.05, rel=1e-9)
    assert np.std(d1) == pytest.approx(0.05, rel=0.1)
    # smoother: less of the variance in the sample-to-sample steps
    assert np.std(np.diff(d2)) < 0.2 * np.std(np.diff(d1))


def test_the_default_variation_draws_the_original_flights():
    """Same seed, same draws: the defaults fly what bench gusts always flew (its figures
    in earlier notes stay comparable)."""
    a = gusts.flight(np.random.default_rng(11), 0.05)
    b = gusts.flight(np.random.default_rng(11), 0.05, var=gusts.Variation())
    assert a[0] == b[0] and np.array_equal(a[3], b[3])
    assert gusts.Variation() == gusts.DEFAULT and gusts.DEFAULT.inputs == ("step", "chirp")
