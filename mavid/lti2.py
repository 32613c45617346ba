"""Closed-form tools for 2-state LTI systems: matrix exponential, exact ZOH/FOH discretisation,
and state transfer functions run by scipy.signal.lfilter.

Every estimator and the simulator go through these: a 2x2 closed form is ~20x cheaper than
scipy.linalg.expm and exact to rounding (tests compare the two).
"""

from __future__ import annotations

import math

import numpy as np
from scipy import signal


def expm2(A: np.ndarray, h: float) -> np.ndarray:
    """e^(A h) for a real 2x2 A (Cayley-Hamilton with the eigenvalues' mean and spread)."""
    a, b, c, d = _scaled(A, h)
    return np.array(_expm2(a, b, c, d)).reshape(2, 2)


def _scaled(A: np.ndarray, h: float) -> tuple[float, float, float, float]:
    a, b, c, d = np.asarray(A, dtype=float).ravel().tolist()
    return a * h, b * h, c * h, d * h


def _expm2(a: float, b: float, c: float, d: float) -> tuple[float, float, float, float]:
    """e^M of M = [[a, b], [c, d]] row-major, in Python floats (every filter builds one)."""
    s = 0.5 * (a + d)
    q2 = 0.25 * (a - d) ** 2 + b * c  # ((eig1 - eig2)/2)^2
    if q2 > 1e-12:  # real eigenvalues s +- q: e^s cosh q, e^s sinh(q)/q without overflow
        q = math.sqrt(q2)
        hi, lo = _exp(s + q), _exp(s - q)
        ch, sh = 0.5 * (hi + lo), 0.5 * (hi - lo) / q
    else:
        es = _exp(s)
        if q2 < -1e-12:
            q = math.sqrt(-q2)
            ch, sh = es * math.cos(q), es * math.sin(q) / q
        else:  # near-repeated eigenvalues: series of cosh and sinh(q)/q in q^2
            ch = es * (1.0 + q2 / 2 + q2 * q2 / 24)
            sh = es * (1.0 + q2 / 6 + q2 * q2 / 120)
    return ch + sh * (a - s), sh * b, sh * c, ch + sh * (d - s)


def _exp(x: float) -> float:
    """exp that saturates to inf (an unstable model's response just blows up, no exception)."""
    return math.exp(x) if x < 709.0 else math.inf


def inv2(A: np.ndarray) -> np.ndarray:
    det = A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]
    return np.array([[A[1, 1], -A[0, 1]], [-A[1, 0], A[0, 0]]]) / det


def discretise(A: np.ndarray, B: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(Phi, Gamma, Gamma_ramp) over a step h [s] for an invertible A.

    Gamma: response to an input held at 1; Gamma_ramp: to an input ramping 0 -> 1 over h.
    Scalar arithmetic on purpose: this runs for every filter and every candidate delay.
    """
    a, b, c, d = _scaled(A, h)
    e = _expm2(a, b, c, d)
    phi = np.array(e).reshape(2, 2)
    if h == 0:
        return phi, np.zeros(2), np.zeros(2)
    b0, b1 = np.asarray(B, dtype=float).tolist()
    if max(abs(a) + abs(b), abs(c) + abs(d)) < 0.05:
        # Small steps: the closed forms below cancel; Gamma = h sum (Ah)^n B/(n+1)!,
        # Gamma_ramp = h sum (Ah)^n B/(n+2)! converge to rounding in 9 terms.
        w0, w1 = b0, b1  # (Ah)^n B / n!
        g0 = g1 = k0 = k1 = 0.0
        for n in range(9):
            f, q = 1.0 / (n + 1), 1.0 / ((n + 1) * (n + 2))
            g0 += w0 * f
            g1 += w1 * f
            k0 += w0 * q
            k1 += w1 * q
            w0, w1 = (a * w0 + b * w1) * f, (c * w0 + d * w1) * f
        return phi, np.array([h * g0, h * g1]), np.array([h * k0, h * k1])
    # G = A^-1 (Phi - I) = integral of e^(A s) ds over [0, h]; H h = A^-1 (G - h I)
    det = (a * d - b * c) / (h * h)
    i11, i12, i21, i22 = d / h / det, -b / h / det, -c / h / det, a / h / det
    p11, p12, p21, p22 = e[0] - 1.0, e[1], e[2], e[3] - 1.0
    g11, g12 = i11 * p11 + i12 * p21, i11 * p12 + i12 * p22
    g21, g22 = i21 * p11 + i22 * p21, i21 * p12 + i22 * p22
    q11, q12, q21, q22 = g11 - h, g12, g21, g22 - h
    k11, k12 = (i11 * q11 + i12 * q21) / h, (i11 * q12 + i12 * q22) / h
    k21, k22 = (i21 * q11 + i22 * q21) / h, (i21 * q12 + i22 * q22) / h
    return (phi, np.array([g11 * b0 + g12 * b1, g21 * b0 + g22 * b1]),
            np.array([k11 * b0 + k12 * b1, k21 * b0 + k22 * b1]))


def split_delay(delay: float, dt: float) -> tuple[int, float]:
    """(m, frac): a delay [s] as m whole steps plus a fraction in [0, 1) of one, floored at
    -dt (a logged input sampled rather than held); round-off at a multiple counts as whole."""
    m, frac = divmod(max(delay, -dt) / dt, 1.0)
    if frac > 1 - 1e-9:
        return int(m) + 1, 0.0
    return int(m), frac


def input_vectors(A: np.ndarray, B: np.ndarray, h: float, frac: float, hold: str = "zoh",
                  whole: tuple | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(c0, c1, c2) of x[k+1] = Phi x[k] + c0 v[k] + c1 v[k+1] + c2 v[k+2] over a step h for
    an input delayed by (m + frac) steps, v[k] = u[k - m - 1].

    hold="zoh": u held over each step (c2 = 0); "foh": u linear between its samples, which
    the delay's fraction splits into two ramps. whole: discretise(A, B, h) when the caller
    has it already (a whole-step delay needs nothing else)."""
    if hold not in ("zoh", "foh"):
        raise ValueError(f"hold must be 'zoh' or 'foh', not {hold!r}")
    if frac == 0.0:
        _, gam, ramp = whole if whole is not None else discretise(A, B, h)
        zero = np.zeros(2)
        return (zero, gam, zero) if hold == "zoh" else (zero, gam - ramp, ramp)
    if hold == "zoh":
        tau = frac * h
        phi_a, g_next, _ = discretise(A, B, h - tau)
        # u[k-m-1] acts for the first tau of the step, u[k-m] for the rest.
        return phi_a @ discretise(A, B, tau)[1], g_next, np.zeros(2)
    tau = frac * h
    phi_b, gam_b, ramp_b = discretise(A, B, h - tau)
    _, gam_a, ramp_a = discretise(A, B, tau)
    # First tau: from f v[k] + (1 - f) v[k+1] up to v[k+1]; then up to f v[k+1] + (1 - f) v[k+2].
    start_a = phi_b @ (gam_a - ramp_a)
    return (start_a * frac, start_a * (1 - frac) + phi_b @ ramp_a + gam_b - ramp_b
            + ramp_b * frac, ramp_b * (1 - frac))


def state_tf(phi: np.ndarray, g: np.ndarray) -> tuple[list[np.ndarray], np.ndarray]:
    """Per-state transfer functions of x[n+1] = phi x[n] + g v[n], x[0] = 0 (z^-1 form)."""
    f11, f12, f21, f22 = phi[0, 0], phi[0, 1], phi[1, 0], phi[1, 1]
    den = np.array([1.0, -(f11 + f22), f11 * f22 - f12 * f21])
    b0 = np.array([0.0, g[0], f12 * g[1] - f22 * g[0]])
    b1 = np.array([0.0, g[1], f21 * g[0] - f11 * g[1]])
    return [b0, b1], den


def run(phi: np.ndarray, g: np.ndarray, v: np.ndarray, state: int | None = None) -> np.ndarray:
    """States (N, 2) of x[n+1] = phi x[n] + g v[n], x[0] = 0; or one state's column."""
    nums, den = state_tf(phi, g)
    if state is not None:
        return signal.lfilter(nums[state], den, v)
    return np.column_stack([signal.lfilter(b, den, v) for b in nums])


def free(phi: np.ndarray, x0: np.ndarray, n: int, state: int | None = None) -> np.ndarray:
    """Free response x[n] = phi^n x0 for n = 0..N-1."""
    delta = np.zeros(n)
    delta[0] = 1.0
    x = run(phi, phi @ x0, delta, state)
    x[0] = x0 if state is None else x0[state]
    return x
