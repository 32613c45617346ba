"""The paper's method (sections 3.2-3.3) reproduced exactly."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mavid.errors import IdentificationError
from mavid.identify import identify, paper
from sitl.experiment import paper_trials


def test_hand_computed_small_case():
    # y_k = 0.1 k^2, u_k = k + 1, dt = 0.1: a_k = 20, b_k = 2k, z_k = u_k - y_k (k = 1..5)
    # S_aa = 2000, S_bb = 220, S_ab = 600, S_az = 290, S_bz = 95 (by hand) =>
    # det = 80000, p1 = (290*220 - 95*600)/80000 = 0.085, p2 = (95*2000 - 290*600)/80000 = 0.2
    dt = 0.1
    k = np.arange(7)
    y = 0.1 * k**2
    u = k + 1.0
    t = k * dt
    S = paper.sums(y, u, dt, np.arange(1, 6))
    assert S["Saa"] == pytest.approx(2000.0)
    assert S["Sbb"] == pytest.approx(220.0)
    assert S["Sab"] == pytest.approx(600.0)
    assert S["Saz"] == pytest.approx(290.0)
    assert S["Sbz"] == pytest.approx(95.0)
    res = paper.fit(t, u, y, dt, slice(0, 7), "hand", window=1)
    assert res.n_samples == 5
    assert res.T == pytest.approx(math.sqrt(0.085), rel=1e-12)
    assert res.zeta == pytest.approx(0.2 / (2 * math.sqrt(0.085)), rel=1e-12)
    assert res.k == 1.0 and res.method == "paper"


def test_moving_average_is_centred():
    y = np.array([0.0, 0.0, 3.0, 0.0, 0.0])
    assert np.allclose(paper.smooth(y, 3), [0, 1, 1, 1, 0])


def test_noise_free_trials_land_near_truth():
    errs_T, errs_z = [], []
    for tr in paper_trials(25):
        r = identify(tr.t, tr.u, tr.y, method="paper")
        errs_T.append(abs(r.T - 0.5) / 0.5)
        errs_z.append(abs(r.zeta - tr.truth.zeta) / tr.truth.zeta)
    assert np.median(errs_T) < 0.005 and np.median(errs_z) < 0.01


def test_derivative_noise_breaks_it():
    # the documented weakness: 1 % output noise through second differences
    errs = []
    for tr in paper_trials(10, noise=0.01):
        try:
            r = identify(tr.t, tr.u, tr.y, method="paper")
            errs.append(abs(r.T - 0.5) / 0.5)
        except IdentificationError:
            errs.append(1.0)
    assert np.median(errs) > 0.05


def test_transient_interval_is_inside_the_record():
    tr = next(paper_trials(1))
    r = identify(tr.t, tr.u, tr.y, method="paper")
    assert tr.t[0] < r.t_start < tr.step_time + 1.0 < r.t_end <= tr.t[-1]
