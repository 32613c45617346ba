"""The information a bench-wind flight holds: the Cramer-Rao bound of T, zeta, k.

A benchmark's error figure means little without the best any estimator could do on the same
data. For one channel of a SITL flight this is computable exactly, because the simulator's
truth is known: the stick u(t) as logged, the plant W(s) = k e^(-delay s)/(T^2 s^2 + 2 T zeta
s + 1), the Dryden disturbance d at the plant input (sitl/wind.py: a linear function of the
turbulence filters' state) and white measurement noise e, so y = W u + W_0 d + e (W_0: no
actuator delay). The output noise v = W_0 d + e is a known Gaussian process; its innovations
model (the steady-state Kalman predictor of the cascaded turbulence filters and plant,
sampled exactly at the channel's grid) whitens it. With psi_t the whitened sensitivity
d yhat_t / d theta, theta = (T, zeta, k, delay, input offset), the Fisher information of the
samples is J = sum_t psi_t psi_t' / lambda (lambda the innovation variance), and the
covariance of any unbiased estimator is at least J^-1.

The bound is optimistic on purpose (a lower bound on what is attainable): the noise model is
known exactly rather than estimated, each segment's own trim and initial state are not
counted as unknowns (a drop side's model is simulated from the start of the log, so its
state at the release is not one either), and every valid sample of the side counts, not only
the excitation segments an estimator uses. `pooled_median` turns the fits' bounds into the
median |error| an efficient unbiased estimator would reach on the same fits, the figure that
sits beside the benchmark's measured median; `typical_max` into the largest error it would
typically show.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import linalg
from scipy.stats import norm

from mavid.model import response, state_matrices

PARAMS = ("T", "zeta", "k")
MIN_SAMPLES = 50


def innovations_model(wind, channel: str, T: float, zeta: float, k: float, dt: float,
                      noise_var: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """(Ad, K, C, lambda): the steady-state one-step predictor x+ = Ad x + K (v - C x) of the
    output noise v = W_0 d + e sampled every dt [s] on SITL channel `channel` (sitl.wind
    CHANNEL_ORDER name), and its innovation variance lambda [output units^2]. wind: a
    turbulent sitl.wind.Wind; noise_var: the variance of e."""
    from sitl.wind import CHANNEL_ORDER, discretise, dryden_system

    A, G, C = dryden_system(wind.w20, wind.altitude, wind.V, wind.spec.span)
    m = wind.M[CHANNEL_ORDER.index(channel)] @ C  # d = m x_gust
    ng = A.shape[0]
    Ap, Bp = state_matrices(T, zeta, k)
    F = np.zeros((ng + 2, ng + 2))
    F[:ng, :ng] = A
    F[ng:, :ng] = np.outer(Bp, m)
    F[ng:, ng:] = Ap
    Gf = np.vstack([G, np.zeros((2, G.shape[1]))])
    Ad, Ld, _ = discretise(F, Gf, dt)
    Cy = np.zeros((1, ng + 2))
    Cy[0, ng] = 1.0
    Q = Ld @ Ld.T + 1e-14 * np.trace(Ld @ Ld.T) * np.eye(ng + 2)
    P = linalg.solve_discrete_are(Ad.T, Cy.T, Q, np.array([[noise_var]]))
    lam = float((Cy @ P @ Cy.T)[0, 0]) + noise_var
    K = (Ad @ P @ Cy.T)[:, 0] / lam
    return Ad, K, Cy[0], lam


def whiten(cols: np.ndarray, Ad: np.ndarray, K: np.ndarray, C: np.ndarray) -> np.ndarray:
    """Innovations of the predictor (Ad, K, C) driven by each column of cols [N x q] (the
    filter is linear, so a sensitivity is whitened exactly as the noise would be)."""
    acl = Ad - np.outer(K, C)
    x = np.zeros((Ad.shape[0], cols.shape[1]))
    out = np.empty_like(cols)
    for t in range(cols.shape[0]):
        out[t] = cols[t] - C @ x
        x = acl @ x + np.outer(K, cols[t])
    return out


def sensitivities(T: float, zeta: float, k: float, delay: float, u: np.ndarray,
                  dt: float) -> np.ndarray:
    """[N x 5] d yhat / d (T, zeta, k, delay, input offset) of the exact sampled response to
    u (central differences of mavid.model.response, the estimators' own simulator)."""
    th = np.array([T, zeta, k, delay])
    cols = []
    for j in range(4):
        h = 1e-5 * max(abs(th[j]), 1e-2)
        a, b = th.copy(), th.copy()
        a[j] += h
        b[j] -= h
        cols.append((response(*a, 0.0, u, dt) - response(*b, 0.0, u, dt)) / (2 * h))
    cols.append(response(T, zeta, k, delay, 0.0, np.ones_like(u), dt))
    return np.column_stack(cols)


def channel_bound(t: np.ndarray, u: np.ndarray, valid: np.ndarray, dt: float,
                  model: dict, counted: np.ndarray, wind, sitl_channel: str,
                  noise_std: float) -> dict[str, float] | None:
    """Relative standard deviations {T, zeta, k} of the Cramer-Rao bound for one fit.

    t [s], u (stick), valid: the channel's grid; model: the true T [s], zeta, k [output unit
    per stick unit], delay [s]; counted: the samples of this fit's side; wind: the flight's
    sitl.wind.Wind (None or calm: white noise only); noise_std: measurement noise [output
    units]. None when too few samples count or the information is singular."""
    T, zeta, k, delay = model["T"], model["zeta"], abs(model["k"]), model["delay"]
    ok = valid & np.isfinite(u)
    idx = np.flatnonzero(ok)
    if idx.size < MIN_SAMPLES or not (T > 0 and zeta > 0 and k > 0):
        return None
    sl = slice(idx[0], idx[-1] + 1)
    psi = sensitivities(T, zeta, k, delay, np.where(ok[sl], u[sl], 0.0), dt)
    lam = noise_std**2
    if wind is not None and wind.turbulent:
        Ad, K, C, lam = innovations_model(wind, sitl_channel, T, zeta, k, dt, noise_std**2)
        psi = whiten(psi, Ad, K, C)
    m = counted[sl] & ok[sl]
    if m.sum() < MIN_SAMPLES or not lam > 0:
        return None
    J = psi[m].T @ psi[m] / lam
    if not np.all(np.isfinite(J)) or np.linalg.cond(J) > 1e14:
        return None
    sd = np.sqrt(np.abs(np.diag(np.linalg.inv(J))))
    return {"T": float(sd[0] / T), "zeta": float(sd[1] / zeta), "k": float(sd[2] / k)}


def _solve_half(sds, prob) -> float:
    """The m where prob(P) = 1/2, P = P(|N(0, sd_i)| <= m) per fit (bisection; nan for no
    fits)."""
    s = np.asarray([v for v in sds if v is not None and math.isfinite(v) and v > 0])
    if s.size == 0:
        return math.nan
    lo, hi = 0.0, float(s.max()) * 10.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if prob(2.0 * norm.cdf(mid / s) - 1.0) < 0.5:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def pooled_median(sds: list[float] | np.ndarray) -> float:
    """Median |error| over fits whose errors are N(0, sd_i): the m with
    mean_i P(|N(0, sd_i)| <= m) = 1/2 (nan for no fits)."""
    return _solve_half(sds, np.mean)


def typical_max(sds: list[float] | np.ndarray) -> float:
    """The median of the largest |error| over fits whose errors are independent N(0, sd_i):
    the m with prod_i P(|N(0, sd_i)| <= m) = 1/2 (nan for no fits)."""
    return _solve_half(sds, lambda p: float(np.exp(np.sum(np.log(np.maximum(p, 1e-300))))))


def flight_wind(truth: dict):
    """The sitl.wind.Wind of a flight's truth file (None in calm air)."""
    from sitl.wind import Wind, WindSpec

    w = truth.get("wind")
    if not w or not w.get("w20") or not w.get("scale", 1.0):
        return None
    spec = WindSpec(speed=w["speed"], direction=w["direction"], turbulence=w["turbulence"],
                    w20=w["w20"], span=w["span"], scale=w.get("scale", 1.0))
    return Wind(spec, w["altitude"], truth["dt"], 0)


def flight_bounds(chans: dict, truth: dict, truth_channel: dict[str, tuple[str, float]]
                  ) -> dict[tuple[str, str], dict[str, float]]:
    """(mavid channel, side) -> relative CRB sds for every channel of a recorded flight
    (`chans`: its extracted channels, name -> Channel or ChannelError): side "whole"
    without a drop, "pre"/"post" split at the drop time with it."""
    wind = flight_wind(truth)
    drop = truth["drop"]["time"]
    sides = ([("whole", "before", -math.inf, math.inf)] if drop is None else
             [("pre", "before", -math.inf, drop), ("post", "after", drop, math.inf)])
    out = {}
    for name, ch in chans.items():
        if isinstance(ch, Exception) or name not in truth_channel:
            continue
        tname, _ = truth_channel[name]
        tc = truth["channels"][tname]
        scale = tc["mavid"]["unit_factor"]
        for side, tside, a, b in sides:
            model = dict(tc[tside], k=tc[tside]["k"] * scale)
            counted = (ch.t >= a) & (ch.t < b)
            r = channel_bound(ch.t, ch.u, ch.valid, ch.dt, model, counted, wind, tname,
                              tc["noise_std"] * scale)
            if r is not None:
                out[(name, side)] = r
    return out
