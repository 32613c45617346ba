"""Wind: a mean wind plus Dryden turbulence (MIL-F-8785C / MIL-HDBK-1797 low-altitude forms),
turned into disturbance forces and moments at every channel's plant input.

Turbulence (h = altitude above ground in ft, clamped to 10..1000 ft, the low-altitude range):
    W20 (wind at 20 ft) = 15 / 30 / 45 kt for light / moderate / severe
    sigma_w = 0.1 W20,  sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4
    L_w = h,            L_u = L_v = h / (0.177 + 0.000823 h)^1.2
and the Dryden shaping filters (V = speed of the air past the vehicle, b = rotor span):
    H_u = sigma_u sqrt(2 L_u / (pi V)) / (1 + L_u/V s)
    H_v = sigma_v sqrt(L_v / (pi V)) (1 + sqrt3 L_v/V s) / (1 + L_v/V s)^2     (w likewise)
    H_p = sigma_w sqrt(0.8 / V) (pi / 4b)^(1/6) / (L_w^(1/3) (1 + 4b/(pi V) s))
    q_g = (s/V) / (1 + 4b/(pi V) s) w_g,   r_g = -(s/V) / (1 + 3b/(pi V) s) v_g
driven by unit white noise of one-sided spectral density 1 (so H_u has variance sigma_u^2).
A hovering vehicle has no airspeed of its own: the frozen field is carried past it by the
mean wind (Taylor), V = max(speed, V_MIN).

The filters are one continuous state-space model (scipy.signal.tf2ss, cascaded), discretised
exactly for the integration step (matrix exponential; the driving noise by Van Loan's integral),
started from its stationary covariance: the sampled gusts have exactly the continuous
process's covariance at every lag, for any dt.

Disturbance at the plant input, in the channel's input units (stick units before the drop:
a force or moment divided by the control effectiveness): translational channels feel the gust
velocity along their axis (drag), roll and pitch the lateral/longitudinal gust (rotor flapping
tilts the vehicle away from the relative wind) plus the rotary gusts p_g/q_g, yaw rate r_g. The
gains per unit gust (GAINS) are calibrated once, so that a moderate day at 20 m with a 6 m/s
mean wind disturbs every channel by 5 % of full stick rms (the "moderate day" of issue 11);
other altitudes, speeds and levels scale physically from there. The mean wind adds a constant
force (lean into the wind, drift): a trim that shows as the channels' output bias in the truth.
Gust axes follow the mean wind; the vehicle's heading hold keeps its nose at heading 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache

import numpy as np
from scipy import linalg, signal

KT = 0.514444  # [m/s] per knot
FT = 0.3048  # [m] per foot
#: Wind speed at 20 ft [kt] per turbulence level (MIL-HDBK-1797 low altitude).
W20_KT = {"none": 0.0, "calm": 0.0, "light": 15.0, "moderate": 30.0, "severe": 45.0}
LEVELS = ("calm", "light", "moderate", "severe")
V_MIN = 2.0  # [m/s] slowest air carrying the frozen turbulence past a hovering vehicle
GUSTS = ("u", "v", "w", "p", "q", "r")  # u along the mean wind, v to its right, w up
REFERENCE = {"altitude": 20.0, "speed": 6.0, "level": "moderate", "span": 0.5, "rms": 0.05}


@dataclass(frozen=True)
class WindSpec:
    """speed [m/s] mean wind at the vehicle, direction [deg] it blows FROM (0 = north, 90 =
    east), turbulence level (calm/light/moderate/severe), w20 [m/s] overrides the level's wind
    at 20 ft, span [m] rotor span b, scale multiplies every disturbance (0 = gusts off)."""

    speed: float = 0.0
    direction: float = 0.0
    turbulence: str = "calm"
    w20: float | None = None
    span: float = 0.5
    scale: float = 1.0

    def w20_ms(self) -> float:
        return self.w20 if self.w20 is not None else W20_KT[self.turbulence] * KT


def dryden_params(w20: float, altitude: float) -> dict[str, float]:
    """sigma_u, sigma_v, sigma_w [m/s] and L_u, L_v, L_w [m] at `altitude` [m] for a wind of
    w20 [m/s] at 20 ft (MIL-F-8785C low-altitude model)."""
    h = min(1000.0, max(10.0, altitude / FT))
    a = 0.177 + 0.000823 * h
    sw = 0.1 * w20
    su = sw / a**0.4
    lu = h / a**1.2 * FT
    return {"sigma_u": su, "sigma_v": su, "sigma_w": sw, "L_u": lu, "L_v": lu, "L_w": h * FT}


def _ss(num: list[float], den: list[float]) -> tuple[np.ndarray, ...]:
    A, B, C, D = signal.tf2ss(num, den)
    return A, B, C, D


def dryden_system(w20: float, altitude: float, V: float, span: float
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A, G, C): x' = A x + G eta, gusts (u, v, w, p, q, r) = C x, with eta four independent
    white noises of two-sided intensity pi (= one-sided density 1, the spec's convention)."""
    d = dryden_params(w20, altitude)
    su, sv, sw = d["sigma_u"], d["sigma_v"], d["sigma_w"]
    lu, lv, lw = d["L_u"], d["L_v"], d["L_w"]
    tu, tv, tw = lu / V, lv / V, lw / V
    b = span
    blocks = [
        _ss([su * math.sqrt(2 * lu / (math.pi * V))], [tu, 1.0]),
        _ss([sv * math.sqrt(lv / (math.pi * V)) * math.sqrt(3) * tv,
             sv * math.sqrt(lv / (math.pi * V))], [tv * tv, 2 * tv, 1.0]),
        _ss([sw * math.sqrt(lw / (math.pi * V)) * math.sqrt(3) * tw,
             sw * math.sqrt(lw / (math.pi * V))], [tw * tw, 2 * tw, 1.0]),
        _ss([sw * math.sqrt(0.8 / V) * (math.pi / (4 * b)) ** (1 / 6) / lw ** (1 / 3)],
            [4 * b / (math.pi * V), 1.0]),
    ]
    n = sum(blk[0].shape[0] for blk in blocks) + 2  # + q and r filter states
    A = np.zeros((n, n))
    G = np.zeros((n, 4))
    C = np.zeros((6, n))
    i = 0
    out_rows = {}
    for k, (a, bb, c, dd) in enumerate(blocks):
        m = a.shape[0]
        A[i:i + m, i:i + m] = a
        G[i:i + m, k] = bb[:, 0]
        C[k, i:i + m] = c[0]
        assert abs(dd[0, 0]) < 1e-15  # strictly proper: no white feedthrough
        out_rows[k] = (i, m, c[0])
        i += m
    # q_g = (s/V)/(1 + tq s) w_g and r_g = -(s/V)/(1 + tr s) v_g, cascaded on the w/v states.
    for row, src, tau, sign in ((4, 2, 4 * b / (math.pi * V), 1.0),
                                (5, 1, 3 * b / (math.pi * V), -1.0)):
        a, bb, c, dd = _ss([sign / V, 0.0], [tau, 1.0])
        j, m, csrc = out_rows[src]
        A[i, i] = a[0, 0]
        A[i, j:j + m] += bb[0, 0] * csrc
        C[row, i] = c[0, 0]
        C[row, j:j + m] += dd[0, 0] * csrc
        i += 1
    return A, G * math.sqrt(math.pi), C


def discretise(A: np.ndarray, G: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray,
                                                                  np.ndarray]:
    """(Ad, Ld, P): exact sampled model x[k+1] = Ad x[k] + Ld e[k] (e unit normal), and the
    stationary covariance P (A P + P A' + G G' = 0). The driving noise's covariance
    int_0^dt e^(A s) G G' e^(A' s) ds equals P - Ad P Ad' for a stable A (no Van Loan matrix
    exponential, whose -A block overflows at long steps)."""
    Ad = linalg.expm(A * dt)
    P = linalg.solve_continuous_lyapunov(A, -G @ G.T)
    P = 0.5 * (P + P.T)
    Qd = P - Ad @ P @ Ad.T
    w, V = np.linalg.eigh(0.5 * (Qd + Qd.T))
    Ld = V * np.sqrt(np.clip(w, 0.0, None))
    return Ad, Ld, P


def gust_sigmas(w20: float, altitude: float, V: float, span: float) -> dict[str, float]:
    """Stationary standard deviations of the six gusts (m/s, rad/s)."""
    A, G, C = dryden_system(w20, altitude, V, span)
    P = linalg.solve_continuous_lyapunov(A, -G @ G.T)
    return {g: float(math.sqrt(max(0.0, C[i] @ P @ C[i]))) for i, g in enumerate(GUSTS)}


#: channel -> [(gust, body mix)] : the gusts acting on it (before the gain), see channel_gusts.
TERMS = {"forward": ("x",), "lateral": ("y",), "altitude": ("w",), "roll": ("y", "p"),
         "pitch": ("-x", "q"), "yaw_rate": ("r",)}


@cache
def gains() -> dict[str, dict[str, float]]:
    """Channel input units per unit gust, calibrated at REFERENCE (see module docstring):
    each of a channel's terms carries an equal share of the reference rms."""
    ref = REFERENCE
    V = max(ref["speed"], V_MIN)
    s = gust_sigmas(W20_KT[ref["level"]] * KT, ref["altitude"], V, ref["span"])
    body = {"x": s["u"], "-x": s["u"], "y": s["v"], "w": s["w"], "p": s["p"], "q": s["q"],
            "r": s["r"]}  # along-wind axes: at heading 0 with wind from the side, x<->v mix
    out = {}
    for ch, terms in TERMS.items():
        share = ref["rms"] / math.sqrt(len(terms))
        out[ch] = {t: share / body[t] for t in terms}
    return out


#: Channel order of the disturbance vector (sitl.scenario.CHANNELS).
CHANNEL_ORDER = ("roll", "pitch", "altitude", "forward", "lateral", "yaw_rate")


class Wind:
    """The wind of one flight at step dt [s]; `step()` returns this step's disturbance per
    channel in CHANNEL_ORDER (channel input units, held over the step). Seeded: the same seed,
    the same gusts; its own random stream, so adding wind changes nothing else in a flight."""

    def __init__(self, spec: WindSpec, altitude: float, dt: float, seed: int = 0):
        self.spec = spec
        self.dt = dt
        self.altitude = altitude
        self.V = max(spec.speed, V_MIN)
        self.w20 = spec.w20_ms()
        self.params = dryden_params(self.w20, altitude)
        self.rng = np.random.default_rng([seed, 0x57494E44])  # own stream: "WIND"
        beta = math.radians(spec.direction + 180.0)  # where the air goes
        cb, sb = math.cos(beta), math.sin(beta)
        # Body gusts (x, y, w, p, q, r) from the wind-axis gusts (u, v, w, p, q, r).
        R = np.eye(6)
        R[0, :2] = cb, -sb
        R[1, :2] = sb, cb
        R[3, 3:5] = cb, -sb
        R[4, 3:5] = sb, cb
        col = {"x": (0, 1.0), "-x": (0, -1.0), "y": (1, 1.0), "w": (2, 1.0), "p": (3, 1.0),
               "q": (4, 1.0), "r": (5, 1.0)}
        K = np.zeros((len(CHANNEL_ORDER), 6))  # channel disturbance per body gust
        for i, ch in enumerate(CHANNEL_ORDER):
            for term, k in gains()[ch].items():
                j, sign = col[term]
                K[i, j] += sign * k * spec.scale
        self.M = K @ R  # channel disturbance per wind-axis gust
        self.mean = K @ np.array([spec.speed * cb, spec.speed * sb, 0, 0, 0, 0])
        self._mean_list = [float(v) for v in self.mean]
        self.turbulent = self.w20 > 0 and spec.scale > 0
        if self.turbulent:
            A, G, self.C = dryden_system(self.w20, altitude, self.V, spec.span)
            self.Ad, self.Ld, self.P = discretise(A, G, dt)
            wv, vv = np.linalg.eigh(self.P)
            self.x = (vv * np.sqrt(np.clip(wv, 0, None))) @ self.rng.standard_normal(A.shape[0])
        self._rows: list[list[float]] = []
        self._gusts = np.zeros((0, 6))
        self._bi = 0

    def _refill(self, n: int = 4096) -> None:
        e = self.rng.standard_normal((n, self.Ld.shape[1])) @ self.Ld.T
        xs = np.empty((n, self.Ad.shape[0]))
        x, Ad = self.x, self.Ad
        for k in range(n):
            xs[k] = x
            x = Ad @ x + e[k]
        self.x = x
        self._gusts = xs @ self.C.T
        self._rows = (self._gusts @ self.M.T + self.mean).tolist()
        self._bi = 0

    def gust_block(self, n: int) -> np.ndarray:
        """The next n steps' turbulence (n x 6: u, v, w [m/s] along, right of and up the mean
        wind; p, q, r [rad/s]), for statistics; consumes the stream like n steps."""
        out = np.empty((n, 6))
        for k in range(n):
            self.step()
            out[k] = self._gusts[self._bi - 1] if self.turbulent else 0.0
        return out

    def step(self) -> list[float]:
        """Disturbance per channel (CHANNEL_ORDER) for this step: mean wind + turbulence."""
        if not self.turbulent:
            return self._mean_list
        if self._bi >= len(self._rows):
            self._refill()
        row = self._rows[self._bi]
        self._bi += 1
        return row

    def channel_sigma(self) -> dict[str, float]:
        """Theoretical rms of each channel's turbulent disturbance (channel input units)."""
        if not self.turbulent:
            return dict.fromkeys(CHANNEL_ORDER, 0.0)
        cov = self.M @ self.C @ self.P @ self.C.T @ self.M.T
        return {ch: float(math.sqrt(max(0.0, cov[i, i]))) for i, ch in enumerate(CHANNEL_ORDER)}

    def truth(self) -> dict:
        """What the truth file records about this flight's wind."""
        s = self.spec
        d = self.params
        return {"speed": s.speed, "direction": s.direction, "turbulence": s.turbulence,
                "w20": self.w20, "span": s.span, "scale": s.scale, "airspeed_V": self.V,
                "altitude": self.altitude, "model": "Dryden MIL-F-8785C low altitude",
                "sigma": {"u": d["sigma_u"], "v": d["sigma_v"], "w": d["sigma_w"]},
                "length_scale": {"u": d["L_u"], "v": d["L_v"], "w": d["L_w"]},
                "correlation_time": {g: d[f"L_{g}"] / self.V for g in ("u", "v", "w")},
                "channel_mean": dict(zip(CHANNEL_ORDER, self._mean_list, strict=True)),
                "channel_sigma": self.channel_sigma(),
                "units": "channel_*: channel input units (stick before the drop); "
                         "sigma m/s, length_scale m, correlation_time s"}
