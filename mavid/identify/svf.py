"""State-variable filters: F(s) = 1/D(s), D(s) = d2 s^2 + d1 s + 1, applied exactly to sampled data.

The filter gives F v, s F v and s^2 F v of a signal without differentiating it, so noise is
not amplified. Discretisation is exact for the assumed intersample behaviour: zero-order hold
for the stick input (what the plant actually saw) and first-order hold (linear interpolation)
for the smooth measured response. Signals are one-sided (zero before the first sample); a
filter started earlier differs only by a free response, which the initial-condition regressors
of the estimators absorb.

Speed: every signal filtered with one prefilter shares the denominator, so `w()` runs the
recursive part once for many columns (one lfilter call) and each state is then a 3-tap FIR.
"""

from __future__ import annotations

import functools

import numpy as np
from scipy import signal

from mavid import lti2

Taps = tuple[np.ndarray, np.ndarray]


def window(v: np.ndarray, a: int, b: int) -> np.ndarray:
    """v[a:b] with the first value held before the start and the last after the end."""
    if a >= 0 and b <= v.size:
        return v[a:b]
    if b <= 0 or a >= v.size:  # wholly before or after the record
        return np.full(b - a, v[0] if b <= 0 else v[-1])
    head, tail = max(0, -a), max(0, b - v.size)
    out = np.empty(b - a, dtype=v.dtype)
    out[:head] = v[0]
    out[head : b - a - tail] = v[max(a, 0) : min(b, v.size)]
    out[b - a - tail :] = v[-1]
    return out


def fir(w: np.ndarray, taps: np.ndarray) -> np.ndarray:
    """taps[0] w[n] + taps[1] w[n-1] + taps[2] w[n-2] (zero before the start)."""
    out = taps[0] * w
    out[1:] += taps[1] * w[:-1]
    out[2:] += taps[2] * w[:-2]
    return out


class Prefilter:
    """F(s) = 1/(d2 s^2 + d1 s + 1) discretised at step dt [s]; d1 [s], d2 [s^2] > 0."""

    def __init__(self, d1: float, d2: float, dt: float):
        if not (d2 > 0 and d1 > 0 and dt > 0):
            raise ValueError(f"prefilter needs d1, d2, dt > 0 (got {d1}, {d2}, {dt})")
        self.d1, self.d2, self.dt = float(d1), float(d2), float(dt)
        self.A = np.array([[0.0, 1.0], [-1.0 / d2, -d1 / d2]])
        self.B = np.array([0.0, 1.0 / d2])
        self.phi, self.gam, self.gam_ramp = lti2.discretise(self.A, self.B, dt)
        self._delay_taps: dict[float, Taps] = {}
        self._next: dict[float, np.ndarray] = {}
        self._coef: dict[float, np.ndarray] = {}
        self._basis: tuple[int, np.ndarray, np.ndarray] | None = None

    # The numpy path's taps, built on first use (the compiled kernel needs none of them).
    @functools.cached_property
    def den(self) -> np.ndarray:
        return lti2.state_tf(self.phi, self.gam)[1]

    @functools.cached_property
    def taps_zoh(self) -> Taps:
        return self._taps(self.gam, None)

    @functools.cached_property
    def taps_foh(self) -> Taps:
        return self._taps(self.gam - self.gam_ramp, self.gam_ramp)

    @functools.cached_property
    def taps_free(self) -> Taps:
        return self._taps(self.phi @ self.B, None)

    @functools.cached_property
    def _kinv(self) -> np.ndarray:
        return lti2.inv2(np.column_stack([self.B, self.phi @ self.B]))

    def kernel_coef(self, frac: float, hold: str = "zoh") -> np.ndarray:
        """The compiled kernel's coefficient vector (mavid.identify.kernel) for a fraction
        and the input's intersample behaviour."""
        c = self._coef.get((frac, hold))
        if c is None:
            c = np.concatenate([self.phi.ravel(), self.gam, self.gam_ramp, self.B,
                                [self.d1, self.d2],
                                *lti2.input_vectors(self.A, self.B, self.dt, frac, hold,
                                                    (self.phi, self.gam, self.gam_ramp))])
            self._coef[(frac, hold)] = c
        return c

    @classmethod
    def critically_damped(cls, bandwidth: float, dt: float) -> Prefilter:
        """F(s) = 1/(s/bandwidth + 1)^2, bandwidth in rad/s."""
        return cls(2.0 / bandwidth, 1.0 / bandwidth**2, dt)

    def _taps(self, g_now: np.ndarray, g_next: np.ndarray | None) -> Taps:
        """FIR taps per state of x[n+1] = phi x[n] + g_now v[n] + g_next v[n+1] over w = v/den."""
        nums, _ = lti2.state_tf(self.phi, g_now)
        if g_next is not None:
            nxt, _ = lti2.state_tf(self.phi, g_next)
            nums = [b + np.array([c[1], c[2], 0.0]) for b, c in zip(nums, nxt, strict=True)]
        return nums[0], nums[1]

    def delay_taps(self, frac: float) -> tuple[Taps, np.ndarray]:
        """Taps for a held input delayed by a fraction `frac` of a step, applied to u[n-m-1],
        and the input vector of the v[n+1] term (for the start correction)."""
        if frac not in self._delay_taps:
            g_now, g_next, _ = lti2.input_vectors(self.A, self.B, self.dt, frac)
            self._delay_taps[frac] = self._taps(g_now, g_next)
            self._next[frac] = g_next
        return self._delay_taps[frac], self._next[frac]

    def _start_fix(self, f0: np.ndarray, f1: np.ndarray, s0: np.ndarray) -> None:
        """Remove the free response of the spurious start state s0 that the v[n+1] taps leave
        (x[0] = g_next v[0]), so outputs are exactly the zero-state one-sided filter."""
        n = f0.size
        if self._basis is None or self._basis[0] != n:
            delta = np.zeros(n + 1)
            delta[0] = 1.0
            w = self.w(delta)
            p = np.column_stack([fir(w, self.taps_free[0]), fir(w, self.taps_free[1])])
            p[0] = self.B  # p[n] = phi^n B
            self._basis = (n, p[:-1], p[1:])
        _, p0, p1 = self._basis
        a, b = self._kinv @ s0
        f0 -= a * p0[:, 0] + b * p1[:, 0]
        f1 -= a * p0[:, 1] + b * p1[:, 1]

    def w(self, v: np.ndarray) -> np.ndarray:
        """The recursive part v / den(z), column-wise for a 2-D array."""
        return signal.lfilter([1.0], self.den, v, axis=0)

    def foh_w(self, v: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(F v, s F v, s^2 F v) of a linearly interpolated signal v, given w = w(v)."""
        f0, f1 = fir(w, self.taps_foh[0]), fir(w, self.taps_foh[1])
        self._start_fix(f0, f1, self.gam_ramp * v[0])
        return f0, f1, (v - f0 - self.d1 * f1) / self.d2

    def foh(self, v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        v = np.asarray(v, dtype=float)
        return self.foh_w(v, self.w(v))

    @staticmethod
    def delayed_input(u_full: np.ndarray, start: int, n: int, delay: float,
                      dt: float, extra: int = 0) -> tuple[np.ndarray, float]:
        """u[n - m - 1] over the window and `extra` samples past it (u[0] held before the
        record, the last sample after it) and the step fraction."""
        m, frac = lti2.split_delay(delay, dt)
        return window(u_full, start - m - 1, start + n - m - 1 + extra), frac

    def input_filtered(self, u_full: np.ndarray, start: int, n: int, delay: float,
                       hold: str) -> tuple[np.ndarray, np.ndarray]:
        """(F u_d, s F u_d) for a held ("zoh") or linearly interpolated ("foh") input."""
        if hold == "zoh":
            return self.zoh(u_full, start, n, delay)
        v, frac = self.delayed_input(u_full, start, n, delay, self.dt, extra=2)
        x = sum(lti2.run(self.phi, c, v[j : j + n])
                for j, c in enumerate(lti2.input_vectors(self.A, self.B, self.dt, frac, hold)))
        return x[:, 0], x[:, 1]

    def zoh(self, u_full: np.ndarray, start: int, n: int,
            delay: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """(F u_d, s F u_d) over samples start..start+n-1 for u_d(t) = u(t - delay), u held."""
        v, frac = self.delayed_input(u_full, start, n, delay, self.dt)
        return self.zoh_w(v, self.w(v), frac)

    def zoh_w(self, v: np.ndarray, w: np.ndarray, frac: float) -> tuple[np.ndarray, np.ndarray]:
        """(F u_d, s F u_d) given v = u[n-m-1] from delayed_input() and w = w(v)."""
        taps, g_next = self.delay_taps(frac)
        f0, f1 = fir(w, taps[0]), fir(w, taps[1])
        self._start_fix(f0, f1, g_next * v[0])
        return f0, f1

    def step(self, n: int) -> np.ndarray:
        """F applied to a unit step starting at the first sample."""
        return fir(self.w(np.ones(n)), self.taps_zoh[0])

    def impulse(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Impulse responses of F and s F at the sample times (initial-condition regressors)."""
        delta = np.zeros(n)
        delta[0] = 1.0
        w = self.w(delta)
        g0, g1 = fir(w, self.taps_free[0]), fir(w, self.taps_free[1])
        g0[0], g1[0] = self.B
        return g0, g1
