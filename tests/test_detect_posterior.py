"""The placement's posterior (mavid.detect.refine.Placement) and what bench detect makes of
it: the probability that the change lies near a time, and the most any estimate could get."""

import numpy as np
import pytest

from mavid.bench.detect import summarise, table
from mavid.detect.refine import OVERDISPERSION, Placement


def _placement(cost: np.ndarray, taus: np.ndarray) -> Placement:
    return Placement(taus, cost, float(taus[np.argmin(cost)]), float(taus[0]),
                     float(taus[-1]), {})


def test_the_posterior_is_tempered_by_the_calibrating_overdispersion():
    taus = np.arange(0.0, 10.0 + 1e-9, 0.01)
    sigma = 0.5
    # a cost whose tempered posterior is a Gaussian of sd sigma about 5 s
    p = _placement(OVERDISPERSION * ((taus - 5.0) / sigma) ** 2, taus)
    assert p.posterior().sum() == pytest.approx(1.0)
    assert p.probability_near(5.0, sigma) == pytest.approx(0.683, abs=0.01)
    assert p.probability_near(5.0, 2 * sigma) == pytest.approx(0.954, abs=0.01)
    assert p.probability_near(8.0, sigma) < 1e-3
    assert p.best_probability(sigma) == pytest.approx(p.probability_near(5.0, sigma), abs=1e-9)


def test_a_flat_cost_says_the_data_cannot_place_the_change():
    taus = np.arange(0.0, 10.0 + 1e-9, 0.02)
    p = _placement(np.zeros(taus.size), taus)
    share = 31 / taus.size  # +-0.3 s of a 10 s window on a 0.02 s grid
    assert p.probability_near(5.0, 0.3) == pytest.approx(share)
    assert p.best_probability(0.3) == pytest.approx(share)
    # at an edge the window holds only its inner half
    assert p.probability_near(0.0, 0.3) == pytest.approx(16 / taus.size)


def _row(t: float, t_true: float, p_near: float | None) -> dict:
    r = {"inputs": "steps", "gusts": "ou", "event": "drop", "seed": 0, "t_true": t_true,
         "mid": True, "reported": True, "kind": "payload drop", "t": t, "eligible": True,
         "interval": [t - 1.0, t + 1.0]}
    if p_near is not None:
        r["p_near"], r["p_near_best"] = p_near, min(1.0, p_near + 0.1)
    return r


def test_bench_detect_counts_placed_detections_near_the_truth():
    rows = [_row(50.1, 50.0, 0.8), _row(52.0, 50.0, 0.2), _row(50.0, 50.0, None)]
    s = summarise(rows)[0]
    assert s["placed"] == 2 and s["placed_near"] == 1
    assert s["placed_near_expected"] == pytest.approx(1.0)
    assert s["placed_near_best"] == pytest.approx(1.2)
    text = table([s], [], [])
    line = next(x for x in text.splitlines() if x.startswith("  steps ou"))
    assert "2 placed" in line and "1.0" in line and "1.2" in line
    assert max(len(x) for x in text.splitlines()) <= 80
