"""Online change detection of one channel (what `mavid live` runs per sample): the offline
scan's reasoning (mavid.detect.scan) in O(1) work and memory per sample.

Per sample (mavid.detect.stream has the parts):

* a reference model [T^2, 2 T zeta, k, delay, trim] is simulated exactly (zero-order hold,
  fractional delay) on the stick; its output error d = y - x carries the disturbance and a
  change, not the model's own misfit of a manoeuvre, and the sensitivities of x to the
  parameters (psi: filters of x, noise-free) are the test's regressors, so gusts in y cannot
  bias it (the instrumental-variable idea of the offline scan);
* the reference refines itself: recursive Gauss-Newton steps on forgotten sums
  (reference_time) of the whitened d and psi, the residuals moved to each new model to first
  order, started from the least-squares fit of mavid.online's state-variable filter;
* whitening: gusty air makes d strongly coloured; an AR model of d (least squares on its
  lagged products, order by BIC) whitens d and psi alike (mavid.detect.stream.ARWhitener);
* test: over the recent memory (recent_time), only while the stick moves (a channel without
  excitation contributes nothing), delta = M1^-1 b with b = sum w psi~ eps, M1 = sum w psi~
  psi~', covariance s^2 M1^-1 M2 M1^-1 (M2 with the weights squared, s^2 the AR innovation
  variance): the Wald statistic of the change of (T^2, 2 T zeta, k), delay and trim being
  nuisances, chi-square with 3 degrees of freedom without a change, gusts or not; divided by
  its own inflation on quiet read-outs (the model's leftover misfit: a stick sampled slower
  than the response), at most SCALE_MAX.

An alarm after `persistence` s above the threshold, the change time being the start of that
excursion (mavid.detect.stream.Excursion). The alarm carries the physics: delta[0] < 0 is T
falling (less inertia or mass: Alarm.kind "payload drop"), else "change of dynamics". After an
alarm the reference restarts from the recent model. `mavid live` takes an alarm as the cue to
run the offline search (mavid.drop.detect_drop) on its buffers, which places the change, bounds
it and reads the physics over all channels.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from mavid.detect.stream import ARWhitener, Excursion, StickDelay, model_step
from mavid.identify.covariance import Z95
from mavid.online import TRACKING, OnlineConfig, OnlineEstimate, OnlineEstimator

#: Excited time [s] of whitened data before the reference's first Gauss-Newton step, and the
#: largest relative change of T^2, 2 T zeta, k per step (early steps on gusty data are noisy).
GN_START = 10.0
GN_CLIP = 0.03
#: Parameters of the reference: relative changes of T^2, 2 T zeta, k; the delay [DELAY_UNIT s];
#: the trim. The delay is estimated (0..MAX_DELAY s, a line of STICK_LINE stick samples): an
#: undelayed model misfits a fast sweep's end (0.06 s at 2.5 Hz is 54 deg of phase), which
#: reads as a change.
NP = 5
DELAY_UNIT = 0.1
MAX_DELAY = 0.3
STICK_LINE = 24
#: Excited read-out time [s] that calibrates the statistic's scale before it may alarm.
SCALE_TIME = 10.0
#: Largest inflation the calibration may find (more means the model does not fit the channel).
SCALE_MAX = 4.0
#: Largest factor on T^2, 2 T zeta or k that a re-armed reference takes from an alarm's window.
RESTART_RATIO = 4.0


def quiet_mean(dof: int, low: float) -> float:
    """E[X | X < low] of X ~ chi-square(dof): the mean of a scaled statistic's quiet part."""
    from scipy.stats import chi2

    return float(dof * chi2.cdf(low, dof + 2) / chi2.cdf(low, dof))


@dataclass(frozen=True)
class DetectorConfig:
    """bandwidth [rad/s]: SVF of the least-squares start (near 1/T); delay [s]: the stick's
    delay line; reference_time [s]: memory of the reference model and the noise model;
    recent_time [s]: memory of the test; order: highest AR order of the whitening (BIC
    chooses); params: how many of (T^2, 2 T zeta, k) the test compares (1: T alone, 3: all;
    the rest and the trim are nuisances); threshold / low: alarm and excursion-start levels
    of the calibrated Wald statistic (chi-square with `params` dof); freeze: the level above
    which the reference stops learning; persistence [s] above the threshold before an alarm;
    every [s]: read-out interval; refresh [s]: reference and noise model update interval;
    min_reference [s]: excited time the reference needs before the test runs."""

    bandwidth: float = 4.0
    delay: float = 0.0
    reference_time: float = 120.0
    recent_time: float = 4.0
    order: int = 12
    threshold: float = 30.0
    low: float = 8.0
    params: int = 3
    freeze: float = 15.0
    persistence: float = 0.3
    every: float = 0.1
    refresh: float = 1.0
    min_reference: float = 15.0


@dataclass
class Alarm:
    """An online detection: the change time t_change and the alarm time t_alarm [s], the
    statistic at the alarm, and the reference/recent estimates (mavid.online.OnlineEstimate)."""

    t_change: float
    t_alarm: float
    stat: float
    before: object
    after: object

    @property
    def T_ratio(self) -> float:
        """T after / before (NaN when either estimate has no T)."""
        a, b = getattr(self.before, "T", math.nan), getattr(self.after, "T", math.nan)
        return b / a if a > 0 and math.isfinite(b) else math.nan

    @property
    def kind(self) -> str:
        """'payload drop' when T fell (less inertia or mass), else 'change of dynamics' (the
        offline search, mavid.drop, gives the verdict over all channels)."""
        return "payload drop" if self.T_ratio < 1.0 else "change of dynamics"


class OnlineChangeDetector:
    """Per-sample O(1) change detector of one channel (see module docstring).

    update(t, u, y) -> Alarm | None. Memory: the front end's filters and sums, the model's and
    the sensitivity filter's states, the reference and test sums (about 80 numbers), a line of
    order + 1 samples x 4 and one of delay/dt stick samples.
    """

    def __init__(self, config: DetectorConfig | None = None, **kwargs: float):
        self.cfg = config if config is not None else DetectorConfig(**kwargs)
        c = self.cfg
        self.est = OnlineEstimator(OnlineConfig(bandwidth=c.bandwidth, min_info=0.0,
                                                max_rel_ci=math.inf,
                                                forgetting_time=c.reference_time))
        self.reset()

    def reset(self) -> None:
        """Forget everything (a new flight, a reboot)."""
        self.est.reset()
        self.delay = StickDelay(self.cfg.delay)
        self._next = self._next_refresh = -math.inf
        self.excursion = Excursion(self.cfg.threshold, self.cfg.low, self.cfg.persistence)
        self._h = -1.0
        self.stat = 0.0
        self.alarms: list[Alarm] = []
        self.model: list[float] | None = None  # reference [T^2, 2 T zeta, k, delay, trim]
        self.sticks: deque[float] = deque(maxlen=STICK_LINE)  # shifted stick, newest last
        self._step: tuple[float, ...] = ()
        self.xs = [0.0, 0.0]  # the model's output and its rate
        self.rs = [0.0, 0.0]  # the sensitivity filter x / A(s) and its rate
        self.lat = ARWhitener(self.cfg.order, NP)
        self.s2 = math.nan
        self.w_sum = self.w_n = 0.0  # forgotten sum and count of W without a change
        self.scale = 1.0
        self._quiet_mean = quiet_mean(self.cfg.params, self.cfg.low)
        self._new_reference()

    def _new_reference(self) -> None:
        # upper triangle of sum w psi~ psi~' and sum w psi~ eps (the reference memory)
        self.R = [0.0] * (NP * (NP + 1) // 2)
        self.g = [0.0] * NP
        self.n_ref = 0.0
        self.ready = False
        self._new_test()

    def _new_test(self) -> None:
        # upper triangles of sum w psi~ psi~' and of sum w^2 psi~ psi~' (the recent memory)
        self.M1 = [0.0] * (NP * (NP + 1) // 2)
        self.M2 = [0.0] * (NP * (NP + 1) // 2)
        self.bt = [0.0] * NP  # sum w psi~ eps
        self.n_test = 0.0
        self.delta: np.ndarray | None = None
        self.cov: np.ndarray | None = None
        self._n_last = -1.0

    def update(self, t: float, u: float, y: float) -> Alarm | None:
        """Add one sample (t [s], stick u, response y); an Alarm when a change is declared."""
        ud = self.delay(t, u)
        if ud is None:
            return None
        est = self.est
        last = est.t_last
        est.update(t, ud, y)
        if last is None or est.t_last != t or t <= last:
            return None
        if self.model is not None:
            self._per_sample(t - last)
        if t >= self._next_refresh:
            self._next_refresh = t + self.cfg.refresh
            self._refresh()
        if t < self._next:
            return None
        self._next = t + self.cfg.every
        return self._read_out(t)

    def _per_sample(self, h: float) -> None:
        """Model and sensitivity step, whitening and the sums for one step of h [s]."""
        c, est = self.cfg, self.est
        a, b, k, tau, trim = self.model
        if abs(h - self._h) > 1e-9 * h:  # a new step (not float noise of the same one)
            self._h = h
            self._step = model_step(a, b, h)
            self._lr = math.exp(-h / c.recent_time)
        p00, p01, p10, p11, g0, g1 = self._step
        sticks = self.sticks
        sticks.append(est.u_prev)  # the stick of this sample (shifted)
        # the stick held over this step, tau later: between two held samples (fractional)
        f = tau / h
        n = min(int(f), len(sticks) - 3)
        f = min(f - n, 1.0)
        up = (1.0 - f) * sticks[-2 - n] + f * sticks[-3 - n] if n >= 0 else sticks[-2]
        x0, x1 = self.xs
        v = k * up
        self.xs = xs = [p00 * x0 + p01 * x1 + g0 * v, p10 * x0 + p11 * x1 + g1 * v]
        v = 0.5 * (x0 + xs[0])
        r0, r1 = self.rs
        self.rs = rs = [p00 * r0 + p01 * r1 + g0 * v, p10 * r0 + p11 * r1 + g1 * v]
        x = xs[0]
        # the output error and its sensitivities to relative changes of T^2, 2 T zeta, k
        # (r = x / A(s): dx/dT^2 = -r'', dx/d(2 T zeta) = -r')
        raised = self.stat >= c.freeze
        w = self.lat.step((est.y_prev - x - trim, -(x - rs[0] - b * rs[1]), -b * rs[1], x,
                           -DELAY_UNIT * xs[1]), not raised, est._lam_f)
        if est.gated or w is None:
            return
        eps, *z = w
        z = (*z, self.lat.constant)
        if not raised and self.s2 > 0:  # the reference learns on whitened data only
            _accumulate(self.R, self.g, None, z, eps, est._lam_f)
            self.n_ref = est._lam_f * self.n_ref + 1.0
        if self.ready:
            _accumulate(self.M1, self.bt, self.M2, z, eps, self._lr)
            self.n_test = self._lr * self.n_test + 1.0

    def _refresh(self) -> None:
        """Bootstrap the model, then Gauss-Newton steps of the reference and the noise model."""
        c, est = self.cfg, self.est
        h = max(est._h, 1e-3)
        if self.model is None:  # the instruments' first model: the least-squares sums
            th = est.solve() if est.n_eff > 0.25 * c.min_reference / h else None
            if th is not None:
                lam = c.bandwidth
                a, b = th[0] / lam**2, th[1] / lam
                if model_step(a, b, h) is not None:
                    self.model = [a, b, th[2], 0.0, th[3]]
                    x = est.y_prev - th[3]
                    self.xs, self.rs, self._h = [x, 0.0], [x, 0.0], -1.0
                    self.sticks.extend([est.u_prev] * STICK_LINE)
            return
        if self.stat >= c.freeze:
            return
        self.lat.refresh()
        self.s2 = self.lat.variance
        if self.n_ref < GN_START / h:
            return
        R = _sym(self.R)
        scale = max(float(np.max(np.diag(R))), 1e-300)
        try:
            step = np.linalg.solve(R + 1e-9 * scale * np.eye(NP), np.array(self.g))
        except np.linalg.LinAlgError:
            return
        step[:3] = np.clip(step[:3], -GN_CLIP, GN_CLIP)
        a, b, k, tau, trim = self.model
        tau_new = min(max(tau + DELAY_UNIT * float(np.clip(step[3], -1.0, 1.0)) * 0.2, 0.0),
                      MAX_DELAY)
        step[3] = (tau_new - tau) / DELAY_UNIT
        new = [a * (1 + step[0]), b * (1 + step[1]), k * (1 + step[2]), tau_new,
               trim + step[4]]
        if not all(math.isfinite(v) for v in new) or model_step(new[0], new[1], h) is None:
            return
        self.model, self._h = [float(v) for v in new], -1.0
        # the residuals summed so far, moved to the new model (first order)
        self.g = (np.array(self.g) - R @ step).tolist()
        self.bt = (np.array(self.bt) - _sym(self.M1) @ step).tolist()
        self.ready = self.ready or self.n_ref >= c.min_reference / h

    def wald(self) -> float:
        """The recent data's change of (T, zeta, k) against the reference, chi-square(3)."""
        c = self.cfg
        if not self.ready or not self.s2 > 0:
            return 0.0
        if self.n_test < 0.75 * c.recent_time / max(self._h, 1e-3):
            return 0.0
        M1, M2 = _sym(self.M1), _sym(self.M2)
        scale = max(float(np.max(np.diag(M1))), 1e-300)
        try:
            inv = np.linalg.inv(M1 + 1e-9 * scale * np.eye(NP))
            d = inv @ np.array(self.bt)
            cov = self.s2 * inv @ M2 @ inv
            m = self.cfg.params
            w = float(d[:m] @ np.linalg.solve(cov[:m, :m], d[:m]))
        except np.linalg.LinAlgError:
            return 0.0
        self.delta, self.cov = d, cov
        return w if math.isfinite(w) and w > 0 else 0.0

    def _calibrated(self) -> float:
        """The Wald statistic divided by its own inflation without a change: where the model
        cannot fit a manoeuvre exactly (a transport delay, a stick sampled slower than the
        response), W sits above chi-square even so. The factor (1..SCALE_MAX) is the forgotten
        mean of the excited read-outs that are clearly without a change (below `low` once
        scaled) over chi-square's mean below `low`; a change's read-outs lie above and do not
        feed it. 0 until SCALE_TIME s of such read-outs."""
        c = self.cfg
        raw = self.wald()
        if raw <= 0 or self.n_test == self._n_last:
            return self.stat if raw > 0 else 0.0  # no excited sample since: unchanged
        self._n_last = self.n_test
        if raw < c.low * self.scale:
            lw = math.exp(-c.every / c.reference_time)
            self.w_sum, self.w_n = lw * self.w_sum + raw, lw * self.w_n + 1.0
            self.scale = min(SCALE_MAX, max(1.0, self.w_sum / (self._quiet_mean * self.w_n)))
        if self.w_n < SCALE_TIME / c.every:
            return 0.0
        return raw / self.scale

    def _read_out(self, t: float) -> Alarm | None:
        self.stat = s = self._calibrated()
        t_change = self.excursion(t, s)
        if t_change is None:
            return None
        a, b, k, tau, trim = self.model
        d = self.delta
        after = [a * (1 + d[0]), b * (1 + d[1]), k * (1 + d[2]), tau, trim + d[4]]
        alarm = Alarm(t_change, t, s, self._estimate(t, self.model, None),
                      self._estimate(t, after, self.cov))
        self.alarms.append(alarm)
        # Re-arm: the reference restarts from what follows, from the recent model; one that
        # moved more than RESTART_RATIO (a window's noise, not a payload) from the least squares
        if all(1.0 / RESTART_RATIO <= 1.0 + v <= RESTART_RATIO for v in d[:3]) and \
                model_step(after[0], after[1], max(self._h, 1e-3)) is not None:
            self.model, self._h = [float(v) for v in after], -1.0
        else:
            self.model = None
        self._new_reference()
        self.stat = 0.0
        return alarm

    def _estimate(self, t: float, m: list[float], cov: np.ndarray | None) -> OnlineEstimate:
        """T [s], zeta, k, trim of the model m (T's 95 % interval from cov when given)."""
        if not m[0] > 0:
            return OnlineEstimate(t, TRACKING, reason="T^2 estimate <= 0")
        T = math.sqrt(m[0])
        ci = (math.nan, math.nan)
        if cov is not None and self.model is not None:
            # T = sqrt(a_ref (1 + delta0)): dT = T delta0' / (2 (1 + delta0))
            rel = m[0] / self.model[0]
            sT = 0.5 * T * math.sqrt(max(float(cov[0, 0]), 0.0)) / max(rel, 1e-9)
            ci = (T - Z95 * sT, T + Z95 * sT)
        return OnlineEstimate(t, TRACKING, T, m[1] / (2.0 * T), m[2],
                              m[4] + self.est.y_ref - m[2] * self.est.u_ref, T_ci=ci,
                              n_eff=self.n_test)


def _accumulate(M: list[float], r: list[float], M2: list[float] | None, z: tuple[float, ...],
                e: float, lam: float) -> None:
    """Forgotten sums M = sum w z z' (upper triangle), r = sum w z e (M2: weights squared)."""
    lam2 = lam * lam
    idx = 0
    for i, zi in enumerate(z):
        for zj in z[i:]:
            p = zi * zj
            M[idx] = lam * M[idx] + p
            if M2 is not None:
                M2[idx] = lam2 * M2[idx] + p
            idx += 1
        r[i] = lam * r[i] + zi * e


_UPPER = np.triu_indices(NP)
_LOWER = (_UPPER[1], _UPPER[0])


def _sym(upper: list[float]) -> np.ndarray:
    """NP x NP symmetric matrix from its row-major upper triangle."""
    m = np.empty((NP, NP))
    m[_UPPER] = upper
    m[_LOWER] = upper
    return m
