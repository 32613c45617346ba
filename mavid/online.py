"""Streaming identification: O(1) work and memory per sample, one object per channel.

    est = OnlineEstimator(bandwidth=0.5 / T, delay=d)   # T, d e.g. from a batch fit
    for t, u, y in samples:
        est.update(t, u, y)
    e = est.estimate()          # OnlineEstimate: T, zeta, k, bias, CIs, state
    track = batch_track(t, u, y, every=0.1)   # the same over arrays (filterpy's batch pattern)

Per sample: a critically damped state-variable filter F(s) = lam^2/(s + lam)^2 on y (first-order
hold) and on u (zero-order hold), discretised exactly for the sample's own step (irregular
steps and dropped samples are just longer steps), then exponentially forgotten sums of the
regressor phi = [-s^2F y / lam^2, -sF y / lam, F u(t - d), 1] against F y: 10 + 4 + 2 numbers
(the delay d, when configured, enters to first order: F u - d sF u, no delay line). The
estimate is a 4x4 elimination over those sums (mavid.identify.linsolve.solve_small), done when
asked. This is the same filter/sums/solve structure as the batch default's first stage, and
what firmware_module/ computes on board in float32 (see its README for the mirror).

Sums are only updated while the stick moves (excitation gating): a still stick neither
updates nor supports a new claim, the previous estimate is held.

Fixed-filter least squares is biased by sensor noise (the batch default removes that with
SRIVC); the bias is smallest with the bandwidth near 0.5/T, the transport delay given, and the
measurement-noise variance given (`noise_var`: a bias-compensated read-out that subtracts the
filter's exact response to white noise from the sums). On the SITL payload-drop flight the
online T and zeta then land within ~1 % of the batch estimate on roll, pitch, altitude and
forward velocity (tests/test_online_bias.py). The C core (firmware_module) mirrors both
read-outs (mavid_params.noise_var); the compensation needs no state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mavid.identify.covariance import Z95
from mavid.identify.linsolve import solve_small
from mavid.jsonsafe import finite_or_none

NOT_IDENTIFIABLE = "not identifiable"
TRACKING = "tracking"
HOLDING = "holding"  # stick still: sums frozen, last estimate kept


@dataclass(frozen=True)
class OnlineConfig:
    """bandwidth: SVF lam [rad/s], best near the channel's 1/T (higher amplifies noise bias,
    lower slows tracking); forgetting_time [s]: memory
    of the sums; excitation: stick std [stick units] below which sums are frozen;
    excitation_time [s]: window of that std; warmup [s]: filter start-up excluded (default
    6/lam); min_info: minimum forgotten sample count before a claim; delay [s]: the stick's
    transport delay (e.g. from a batch fit), applied without a delay line as the first-order
    F u(t - d) = F u - d sF u (error ~ (d lam)^2 / 2 relative: keep d lam < 0.3);
    noise_var [output units^2]: variance of white measurement noise on y (e.g. a batch fit's
    residual_rms^2). When given, the read-out subtracts the noise's known contribution to the
    sums (bias-compensated least squares: the filter's response to white noise is computed
    exactly), which removes most of the fixed-filter noise bias. 0 = plain least squares."""

    bandwidth: float = 3.0
    forgetting_time: float = 20.0
    excitation: float = 0.02
    excitation_time: float = 1.0
    warmup: float | None = None
    min_info: float = 200.0
    max_rel_ci: float = 0.5
    delay: float = 0.0
    noise_var: float = 0.0

    def __post_init__(self) -> None:
        if not (self.bandwidth > 0 and self.forgetting_time > 0 and self.excitation_time > 0):
            raise ValueError("bandwidth, forgetting_time and excitation_time must be > 0")


@dataclass
class OnlineEstimate:
    """T [s], zeta, k, bias with 95 % intervals; state is 'tracking', 'holding' or
    'not identifiable' (then the numbers are NaN and `reason` says why)."""

    t: float
    state: str
    T: float = math.nan
    zeta: float = math.nan
    k: float = math.nan
    bias: float = math.nan
    T_ci: tuple[float, float] = (math.nan, math.nan)
    zeta_ci: tuple[float, float] = (math.nan, math.nan)
    k_ci: tuple[float, float] = (math.nan, math.nan)
    n_eff: float = 0.0
    reason: str = ""

    @property
    def valid(self) -> bool:
        return self.state != NOT_IDENTIFIABLE

    def to_dict(self) -> dict:
        f = finite_or_none
        return {"t": self.t, "state": self.state, "T": f(self.T), "zeta": f(self.zeta),
                "k": f(self.k), "bias": f(self.bias), "T_ci": [f(c) for c in self.T_ci],
                "zeta_ci": [f(c) for c in self.zeta_ci], "k_ci": [f(c) for c in self.k_ci],
                "n_eff": self.n_eff, "reason": self.reason}


def filter_coefficients(lam: float, h: float) -> tuple[float, ...]:
    """Exact discretisation of lam^2/(s+lam)^2 over a step h [s]:
    (phi00, phi01, phi10, phi11, g0, g1, r0, r1) with g the held-input and r the
    ramp-input vectors (first-order hold uses g - r on the old sample, r on the new)."""
    a = lam * h
    E = math.exp(-a)
    phi = (E * (1 + a), E * h, -E * lam * a, E * (1 - a))
    if a < 0.5:
        # The closed forms cancel for small a: g0 = sum (-1)^n (n-1) a^n / n!,
        # r0 = sum (-1)^n (n-1) a^n / (n+1)!  (n >= 2), as the C core does.
        g0 = r0 = 0.0
        term = a * a / 2.0  # a^n / n!
        for n in range(2, 16):
            sgn = (n - 1) * (1.0 if n % 2 == 0 else -1.0)
            g0 += sgn * term
            r0 += sgn * term / (n + 1)
            term *= a / (n + 1)
    else:
        g0 = 1.0 - E * (1.0 + a)
        r0 = 1.0 - 2.0 / a + (2.0 / a + 1.0) * E
    g1 = lam * a * E
    r1 = g0 / h
    return (*phi, g0, g1, r0, r1)


def noise_moments(lam: float, h: float) -> tuple[list[list[float]], list[float], float]:
    """Stationary second moments, per unit variance of white noise v on the y samples, of the
    noise parts of phi[0:2] = [-s^2F y/lam^2, -sF y/lam] and of the target F y (first-order-hold
    filter of step h): (E[phi phi^T] 2x2, E[phi F y] 2, E[(F y)^2]).

    With z = x - r v (x the filter state, r the ramp vector) the recursion is a plain one,
    z' = Phi z + (Phi r + g - r) v, whose covariance solves a discrete Lyapunov equation."""
    from scipy.linalg import solve_discrete_lyapunov

    p00, p01, p10, p11, g0, g1, r0, r1 = filter_coefficients(lam, h)
    phi = np.array([[p00, p01], [p10, p11]])
    rv = np.array([r0, r1])
    cv = phi @ rv + np.array([g0, g1]) - rv
    pz = solve_discrete_lyapunov(phi, np.outer(cv, cv))
    # joint covariance of (x0, x1, v): x = z + r v, z independent of the current v
    C = np.zeros((3, 3))
    C[:2, :2] = pz + np.outer(rv, rv)
    C[:2, 2] = C[2, :2] = rv
    C[2, 2] = 1.0
    # rows: phi0 = -(lam^2 (v - x0) - 2 lam x1)/lam^2, phi1 = -x1/lam, target x0
    M = np.array([[1.0, 2.0 / lam, -1.0], [0.0, -1.0 / lam, 0.0], [1.0, 0.0, 0.0]])
    S = M @ C @ M.T
    return S[:2, :2].tolist(), S[:2, 2].tolist(), float(S[2, 2])


class OnlineEstimator:
    """One channel's streaming estimator; call update(t [s], u, y) per sample."""

    def __init__(self, config: OnlineConfig | None = None, **kwargs: float):
        self.cfg = config if config is not None else OnlineConfig(**kwargs)
        self.reset()

    def reset(self) -> None:
        """Forget everything (e.g. after a vehicle reboot)."""
        self.t_last: float | None = None
        self.t_first = 0.0
        self.y_ref = self.u_ref = 0.0
        self.y_prev = self.u_prev = 0.0
        self.xy = [0.0, 0.0]
        self.xu = [0.0, 0.0]
        self.R = [0.0] * 10  # upper triangle of sum(w phi phi^T), row-major
        self.r = [0.0] * 4  # sum(w phi * F y)
        self.syy = 0.0
        self.n_eff = 0.0
        self.u_mean = 0.0
        self.u_var = 0.0
        self.gated = True
        self._h = -1.0
        self._coef: tuple[float, ...] = ()

    # -- per sample ---------------------------------------------------------------------------
    def update(self, t: float, u: float, y: float) -> None:
        """Add one sample. Non-increasing or non-finite samples are ignored (radio duplicates)."""
        if not (math.isfinite(t) and math.isfinite(u) and math.isfinite(y)):
            return
        c = self.cfg
        if self.t_last is None:
            self.t_last = self.t_first = t
            self.y_ref, self.u_ref = y, u
            self.y_prev = self.u_prev = 0.0
            self.u_mean = 0.0
            return
        h = t - self.t_last
        if h <= 0:
            return
        self.t_last = t
        yd, ud = y - self.y_ref, u - self.u_ref
        if abs(h - self._h) > 1e-9 * h:  # a new step, not float noise of the same one
            self._coef = filter_coefficients(c.bandwidth, h)
            self._h = h
            self._lam_f = math.exp(-h / c.forgetting_time)
            self._lam_e = math.exp(-h / c.excitation_time)
        p00, p01, p10, p11, g0, g1, r0, r1 = self._coef
        x0, x1 = self.xy
        yp = self.y_prev
        self.xy = [p00 * x0 + p01 * x1 + (g0 - r0) * yp + r0 * yd,
                   p10 * x0 + p11 * x1 + (g1 - r1) * yp + r1 * yd]
        x0, x1 = self.xu
        up = self.u_prev
        self.xu = [p00 * x0 + p01 * x1 + g0 * up, p10 * x0 + p11 * x1 + g1 * up]
        self.y_prev, self.u_prev = yd, ud
        # Excitation: exponentially weighted variance of the stick.
        le = self._lam_e
        du = ud - self.u_mean
        self.u_mean += (1 - le) * du
        self.u_var = le * (self.u_var + (1 - le) * du * du)
        warm = c.warmup if c.warmup is not None else 6.0 / c.bandwidth
        self.gated = self.u_var < c.excitation**2 or (t - self.t_first) < warm
        if self.gated:
            return
        lam = c.bandwidth
        yf0, yf1 = self.xy
        yf2 = lam * lam * (yd - yf0) - 2.0 * lam * yf1
        phi = (-yf2 / (lam * lam), -yf1 / lam, self.xu[0] - c.delay * self.xu[1], 1.0)
        lf = self._lam_f
        R, r = self.R, self.r
        idx = 0
        for i in range(4):
            pi = phi[i]
            for j in range(i, 4):
                R[idx] = lf * R[idx] + pi * phi[j]
                idx += 1
            r[i] = lf * r[i] + pi * yf0
        self.syy = lf * self.syy + yf0 * yf0
        self.n_eff = lf * self.n_eff + 1.0

    # -- read-out -----------------------------------------------------------------------------
    def _matrix(self) -> list[list[float]]:
        R = self.R
        m = [[0.0] * 4 for _ in range(4)]
        idx = 0
        for i in range(4):
            for j in range(i, 4):
                m[i][j] = m[j][i] = R[idx]
                idx += 1
        return m

    def solve(self, rcond: float = 1e-9) -> list[float] | None:
        """Least-squares parameters [lam^2 T^2, lam 2 T zeta, k, bias] of the forgotten sums
        as they stand (no noise compensation), None when singular."""
        return solve_small(self._matrix(), self.r, rcond=rcond)

    def rss(self, theta: list[float]) -> float:
        """sum w (F y - phi theta)^2 from the sums, for any parameter vector theta."""
        m = self._matrix()
        quad = sum(theta[i] * m[i][j] * theta[j] for i in range(4) for j in range(4))
        return max(self.syy - 2.0 * sum(theta[i] * self.r[i] for i in range(4)) + quad, 0.0)

    def adopt_sums(self, other: OnlineEstimator) -> None:
        """Take over another estimator's sums (not its filter state): a detector re-arming
        its reference memory from the recent one."""
        self.R, self.r = list(other.R), list(other.r)
        self.syy, self.n_eff = other.syy, other.n_eff

    def estimate(self) -> OnlineEstimate:
        """Solve the sums now: T, zeta, k, bias with 95 % intervals, or why not."""
        c = self.cfg
        t = self.t_last if self.t_last is not None else math.nan
        state = HOLDING if self.gated else TRACKING
        if self.n_eff < c.min_info:
            return OnlineEstimate(t, NOT_IDENTIFIABLE, n_eff=self.n_eff,
                                  reason="not enough excited samples yet")
        m = self._matrix()
        r = list(self.r)
        syy = self.syy
        if c.noise_var > 0 and self._h > 0:
            # Bias compensation: remove the white noise's share of the forgotten sums.
            spp, spy, syy_n = noise_moments(c.bandwidth, self._h)
            w = c.noise_var * self.n_eff
            for i in range(2):
                r[i] -= w * spy[i]
                for j in range(2):
                    m[i][j] -= w * spp[i][j]
            syy -= w * syy_n
        th = solve_small(m, r, rcond=1e-9)
        if th is None:
            return OnlineEstimate(t, NOT_IDENTIFIABLE, n_eff=self.n_eff,
                                  reason="sums are singular (input does not excite the model)")
        lam = c.bandwidth
        p1, p2, k, b = th[0] / lam**2, th[1] / lam, th[2], th[3]
        if not p1 > 0:
            return OnlineEstimate(t, NOT_IDENTIFIABLE, n_eff=self.n_eff,
                                  reason=f"T^2 estimate {p1:.3g} <= 0")
        T = math.sqrt(p1)
        zeta = p2 / (2 * T)
        rss = max(syy - sum(th[i] * r[i] for i in range(4)), 0.0)
        s2 = rss / max(self.n_eff - 4.0, 1.0)
        diag = []
        for i in range(3):
            e = [0.0] * 4
            e[i] = 1.0
            col = solve_small(m, e, rcond=1e-12)
            diag.append(col if col is not None else [math.nan] * 4)
        v11 = s2 * diag[0][0] / lam**4
        v22 = s2 * diag[1][1] / lam**2
        v12 = s2 * diag[0][1] / lam**3
        vk = s2 * diag[2][2]
        gT = 1 / (2 * T)
        gz1, gz2 = -p2 / (4 * p1**1.5), 1 / (2 * T)
        sT = math.sqrt(max(gT * gT * v11, 0.0))
        sz = math.sqrt(max(gz1 * gz1 * v11 + 2 * gz1 * gz2 * v12 + gz2 * gz2 * v22, 0.0))
        sk = math.sqrt(max(vk, 0.0))
        est = OnlineEstimate(t, state, T, zeta, k, b + self.y_ref - k * self.u_ref,
                             (T - Z95 * sT, T + Z95 * sT), (zeta - Z95 * sz, zeta + Z95 * sz),
                             (k - Z95 * sk, k + Z95 * sk), self.n_eff)
        if Z95 * sT > c.max_rel_ci * T:
            est.state, est.reason = NOT_IDENTIFIABLE, "T interval still too wide"
        return est


@dataclass
class Track:
    """Estimates over time from batch_track: arrays of equal length."""

    t: np.ndarray
    T: np.ndarray
    zeta: np.ndarray
    k: np.ndarray
    T_lo: np.ndarray
    T_hi: np.ndarray
    valid: np.ndarray


def batch_track(t: np.ndarray, u: np.ndarray, y: np.ndarray, every: float = 0.1,
                config: OnlineConfig | None = None, **kwargs: float) -> Track:
    """Run the streaming estimator over arrays, reading the estimate every `every` seconds."""
    est = OnlineEstimator(config, **kwargs)
    rows = []
    next_t = float(t[0]) + every if len(t) else 0.0
    for ti, ui, yi in zip(np.asarray(t, float), np.asarray(u, float), np.asarray(y, float),
                          strict=True):
        est.update(ti, ui, yi)
        if ti >= next_t:
            e = est.estimate()
            rows.append((ti, e.T, e.zeta, e.k, e.T_ci[0], e.T_ci[1], e.valid))
            next_t = ti + every
    a = np.array(rows, dtype=float).reshape(-1, 7)
    return Track(a[:, 0], a[:, 1], a[:, 2], a[:, 3], a[:, 4], a[:, 5], a[:, 6] > 0)
