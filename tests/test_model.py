"""SecondOrder simulation, metrics and the paper's physical relations."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import linalg, signal

from mavid import lti2
from mavid.model import PayloadChannel, SecondOrder, inertia_ratio, payload_fraction


def fine_reference(m: SecondOrder, u: np.ndarray, dt: float, x0=(0.0, 0.0), sub: int = 100):
    """lsim on a grid `sub` times finer, the delay as a whole number of fine steps."""
    dtf = dt / sub
    uf = np.repeat(u, sub)
    d = int(round(m.delay / dtf))
    ufd = np.concatenate([np.full(d, u[0]), uf])[: uf.size]
    A, B, C = m.ss()
    sys = signal.StateSpace(A, B[:, None], C[None, :], 0)
    _, y, _ = signal.lsim(sys, ufd, np.arange(uf.size) * dtf, X0=list(x0), interp=False)
    return y[::sub] + m.bias


@pytest.mark.parametrize("T,zeta,k,delay", [(0.5, 0.25, 1.0, 0.0), (0.2, 1.3, -2.0, 0.0123),
                                            (1.0, 0.7, 0.5, 0.05)])
def test_simulate_matches_fine_lsim(T, zeta, k, delay):
    rng = np.random.default_rng(1)
    dt = 0.01
    u = np.repeat(rng.normal(size=40), 10)
    m = SecondOrder(T, zeta, k, delay, bias=0.3)
    y = m.simulate(u, dt, x0=(0.2, -0.5))
    ref = fine_reference(m, u, dt, x0=(0.2, -0.5))
    assert np.max(np.abs(y - ref)) < 1e-9


def test_fractional_delay_is_exact_shift_of_input():
    dt = 0.01
    u = np.zeros(200)
    u[50:] = 1.0
    y_half = SecondOrder(0.3, 0.5, delay=0.005).simulate(u, dt)
    ref = fine_reference(SecondOrder(0.3, 0.5, delay=0.005), u, dt)
    assert np.max(np.abs(y_half - ref)) < 1e-9
    # a whole-sample delay is an index shift
    y0 = SecondOrder(0.3, 0.5).simulate(u, dt)
    y3 = SecondOrder(0.3, 0.5, delay=0.03).simulate(u, dt)
    assert np.allclose(y3[3:], y0[:-3], atol=1e-12)


def test_step_metrics_match_analytic_underdamped():
    m = SecondOrder(0.5, 0.25)
    s = m.step_metrics()
    expected = 100 * math.exp(-math.pi * 0.25 / math.sqrt(1 - 0.0625))
    assert s.overshoot_percent == pytest.approx(expected, rel=1e-3)
    wd = math.sqrt(1 - 0.25**2) / 0.5
    assert s.peak_time == pytest.approx(math.pi / wd, abs=0.01)
    assert 0 < s.rise_time < s.settling_time
    assert SecondOrder(0.5, 1.2).step_metrics().overshoot_percent == 0.0


def test_poles_and_natural_frequency():
    m = SecondOrder(0.5, 0.25)
    p = m.poles()
    assert np.allclose(np.abs(p), 1 / 0.5)
    assert np.allclose(-p.real / np.abs(p), 0.25)
    assert m.wn == 2.0


def test_physical_round_trip_and_eq1():
    m = SecondOrder.from_physical(M=2.0, C=3.0, K=8.0, Ku=4.0)
    assert m.T == pytest.approx(math.sqrt(2 / 8))
    assert m.zeta == pytest.approx(3 / (2 * math.sqrt(16)))
    assert m.k == pytest.approx(0.5)
    phys = m.to_physical(K=8.0)
    assert phys == pytest.approx({"M": 2.0, "C": 3.0, "K": 8.0, "Ku": 4.0})


def test_payload_drop_directions_follow_the_paper():
    ang = PayloadChannel("angular", inertia=0.02, damping=0.05, stiffness=0.5, effectiveness=0.5,
                         payload_mass=0.5, arm=0.2)
    pre, post = ang.models()
    assert ang.loaded_inertia() == pytest.approx(0.02 + 0.5 * 0.04)
    assert post.T < pre.T and post.zeta > pre.zeta and post.k == pytest.approx(pre.k)
    assert inertia_ratio(pre.T, post.T) == pytest.approx(0.02 / 0.04)
    assert payload_fraction(pre.T, post.T) == pytest.approx(0.5)
    vel = PayloadChannel("velocity", inertia=1.5, damping=0.6, stiffness=0.3, effectiveness=3.0,
                         payload_mass=0.5)
    pre, post = vel.models()
    assert post.T < pre.T and post.zeta > pre.zeta and post.k > pre.k
    h = PayloadChannel("height", inertia=1.5, damping=2.0, stiffness=4.0, effectiveness=4.0,
                       payload_mass=0.5)
    pre, post = h.models()
    assert post.k == pytest.approx(pre.k) and post.T < pre.T


@pytest.mark.parametrize("bad", [dict(T=0, zeta=0.5), dict(T=1, zeta=-0.1),
                                 dict(T=1, zeta=0.5, delay=-1), dict(T=math.nan, zeta=1)])
def test_invalid_parameters_rejected(bad):
    with pytest.raises(ValueError):
        SecondOrder(**bad)


@pytest.mark.parametrize("A", [[[0, 1], [-4, -1.0]], [[0, 1], [-4, -4.0]], [[0, 1], [-4, -10.0]],
                               [[0, 1], [-400, -4.0]], [[0.3, 1], [-0.1, 0.2]]])
@pytest.mark.parametrize("h", [0.001, 0.05, 1.0])
def test_closed_form_exponential_and_discretisation_match_scipy(A, h):
    A = np.array(A, dtype=float)
    B = np.array([0.0, 2.0])
    assert np.allclose(lti2.expm2(A, h), linalg.expm(A * h), rtol=1e-12, atol=1e-14)
    M = np.zeros((4, 4))
    M[:2, :2] = A * h
    M[:2, 2] = B * h
    M[2, 3] = 1.0
    E = linalg.expm(M)
    _, g, gr = lti2.discretise(A, B, h)
    assert np.allclose(g, E[:2, 2], rtol=1e-8, atol=1e-15)
    assert np.allclose(gr, E[:2, 3], rtol=1e-7, atol=1e-13)
