"""Dynamics faster than the log resolves: T as an upper bound, k and delay on their own.

A log written at 5-11 Hz (ArduCopter 3.1/3.2 DataFlash ATT/RCIN) cannot show an angle loop
with T ~0.1 s: the joint fit's T comes out below two samples (or its interval reaches down
there), the SRIVC iterations wander, and the fit is refused although the stick -> response
gain is plain in the data.

`bound_fast(res, windows)` takes such a result (`t_unresolved`) and fits the fast model
instead, by profiling the output error over T: at each T on a grid up to 1.5 x
MAX_BOUND_SAMPLES samples, zeta and the delay are optimised (Nelder-Mead from a coarse grid)
and the common k, every segment's trim and initial state solved by linear least squares.
T_upper is the largest T the data do not reject at 95 %: N_eff ln(RSS(T)/RSS_min) stays below
chi2_1(0.95), N_eff the samples over the residual's correlation inflation (coloured noise
counts as fewer samples). A T_upper beyond MAX_BOUND_SAMPLES samples is no bound on fast
dynamics (T is merely undetermined): the result is left as it was.

Otherwise the result becomes the fast model: T_upper, k and the delay at the profile's best T;
T and zeta are kept for the plots but not reported (to_dict: null, T_ci [0, T_upper]): they
describe a response the samples do not show. k's 95 % interval pools the model's
(linear LS variance x correlation inflation) with the segment jackknife's, as the joint
estimator's do (mavid.identify.intervals.pooled_half), then widened over the k the profile
gives for every T up to T_upper (never below one sample step: stick and response come from
different messages whose relative timing is known to about a sample). A lone segment of at least
2 x MIN_HALF is split in its two halves, the segments it is validated on.
k is trusted (`trusted_parameters`) when that interval passes the trust bar
(TRUST_HALF_WIDTH), every segment is predicted by the model fitted without it (within
VALIDATION_MARGIN of the joint model's fit of it) and the fit % is >= MIN_FIT_PERCENT; with
one segment nothing validates it. The delay is trusted with k when its interval (jackknife, at
least +-half a sample) is within a sample. The caller (mavid.analysis) then checks k against
the mode's expected_k. `trustworthy` stays False: the model as a whole is not known.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import optimize, stats

from mavid.identify.covariance import Z95, correlation_inflation
from mavid.identify.evidence import VALIDATION_MARGIN
from mavid.identify.intervals import MODEL_DOF, pooled_half
from mavid.identify.lone import MIN_HALF
from mavid.identify.problem import Problem, default_max_delay, simulate_window
from mavid.identify.result import (
    MIN_FIT_PERCENT,
    REASON_IMPRECISE,
    REASON_LOW_FIT,
    REASON_OTHER,
    Identification,
    nrmse_fit,
)
from mavid.identify.trust import TRUST_HALF_WIDTH

MAX_BOUND_SAMPLES = 4.0  # T_upper beyond this many samples: not a bound on fast dynamics
MIN_BOUND_SAMPLES = 1.0  # and never below one sample (the stick/response timing)
UNRESOLVED_SAMPLES = 2.0  # T (or its interval's lower end) below this: not resolved
LEVEL = 0.95
N_T = 10  # coarse grid points of the T profile
REFINE = 6  # bisections of the step where the bound lies
ZETA_RANGE = (0.05, 5.0)
Window = tuple[np.ndarray, np.ndarray, np.ndarray]


def t_unresolved(res: Identification, dt: float) -> bool:
    """T, or the low end of its interval, below what the sample step dt [s] resolves."""
    lo = res.T_ci[0]
    return res.T < UNRESOLVED_SAMPLES * dt or (math.isfinite(lo)
                                                and lo < UNRESOLVED_SAMPLES * dt)


def _about_t(reason: str) -> bool:
    """A reason for distrust that concerns T or zeta alone."""
    return reason.startswith(("T=", "T:", "zeta:"))


def _problems(windows: list[Window]) -> list[Problem]:
    out = []
    for t, u, y in windows:
        dt = float(np.median(np.diff(t)))
        out.append(Problem(u - np.mean(u), y - np.mean(y), 0, u.size, dt))
    return out


def _design(probs: list[Problem], T: float, zeta: float, delay: float) -> np.ndarray:
    """Columns of the linear problem at (T, zeta, delay): the unit-gain forced response,
    then per segment its trim and its two initial-state responses."""
    rows = sum(p.n for p in probs)
    A = np.zeros((rows, 1 + 3 * len(probs)))
    r0 = 0
    for i, p in enumerate(probs):
        sl = slice(r0, r0 + p.n)
        A[sl, 0] = simulate_window(p, T, zeta, 1.0, delay, 0.0, (0.0, 0.0))
        A[sl, 1 + 3 * i] = 1.0
        A[sl, 2 + 3 * i] = simulate_window(p, T, zeta, 0.0, delay, 0.0, (1.0, 0.0))
        A[sl, 3 + 3 * i] = simulate_window(p, T, zeta, 0.0, delay, 0.0, (0.0, 1.0))
        r0 += p.n
    return A


def _rss(probs: list[Problem], T: float, zeta: float, delay: float
         ) -> tuple[float, float, list[np.ndarray]]:
    """(RSS, k, residuals) of the joint model with (T, zeta, delay) fixed: common k, every
    segment's trim and initial state by linear least squares. The same solution as one
    lstsq over `_design`'s block columns, in O(n): each segment's three nuisance columns are
    projected out of its forced response and data, then k is one scalar regression (a
    flight with 20 segments spent 50 ms per dense solve, minutes per profile)."""
    ft, yt = [], []
    for p in probs:
        forced = simulate_window(p, T, zeta, 1.0, delay, 0.0, (0.0, 0.0))
        B = np.column_stack([np.ones(p.n),
                             simulate_window(p, T, zeta, 0.0, delay, 0.0, (1.0, 0.0)),
                             simulate_window(p, T, zeta, 0.0, delay, 0.0, (0.0, 1.0))])
        both = np.column_stack([forced, p.y])
        coef, *_ = np.linalg.lstsq(B, both, rcond=None)
        rest = both - B @ coef
        ft.append(rest[:, 0])
        yt.append(rest[:, 1])
    a, y = np.concatenate(ft), np.concatenate(yt)
    aa = float(a @ a)
    k = float(a @ y) / aa if aa > 0 else 0.0
    r = y - k * a
    if not np.all(np.isfinite(r)):
        return math.inf, math.nan, []
    cuts = np.cumsum([p.n for p in probs])[:-1]
    return float(r @ r), k, np.split(r, cuts)


def _profile_point(probs: list[Problem], T: float, dmax: float,
                   starts: list[tuple[float, float]], coarse: bool = True
                   ) -> tuple[float, float, tuple[float, float], list[np.ndarray]]:
    """min over zeta and delay of the RSS at T: (RSS, k, (zeta, delay), residuals).
    Nelder-Mead on (ln zeta, delay in samples) from the best of `starts` ((zeta, delay [s])
    pairs) and, with `coarse`, a coarse grid."""
    dt = probs[0].dt
    lo = np.array([math.log(ZETA_RANGE[0]), -1.0])
    hi = np.array([math.log(ZETA_RANGE[1]), dmax / dt])

    def cost(x: np.ndarray) -> float:
        x = np.clip(x, lo, hi)
        return _rss(probs, T, math.exp(x[0]), x[1] * dt)[0]

    xs = [(math.log(z), d / dt) for z, d in starts]
    if coarse:
        xs += [(math.log(z), d) for z in (0.4, 1.0, 2.5) for d in np.linspace(-1.0, hi[1], 4)]
    f0, x0 = min(((cost(np.array(x)), x) for x in xs), key=lambda c: c[0])
    sol = optimize.minimize(cost, np.array(x0, float), method="Nelder-Mead",
                            options={"xatol": 0.02, "fatol": 1e-6 * max(f0, 1e-300),
                                     "maxiter": 150})
    x = np.clip(sol.x if sol.fun <= f0 else np.array(x0, float), lo, hi)
    zeta, delay = math.exp(x[0]), float(x[1] * dt)
    rss, k, r = _rss(probs, T, zeta, delay)
    return rss, k, (zeta, delay), r


def _smooth(probs: list[Problem], pts: dict, dmax: float, around: float | None = None
            ) -> None:
    """The profile is continuous in T: a point whose inner optimum is worse than what its
    neighbours' optima give it (a local minimum in the delay) is refitted from them, in
    place, until no point improves (at most 3 passes); `around`: only that point and its
    neighbours."""
    for _ in range(3):
        grid = sorted(pts)
        todo = range(len(grid))
        if around is not None:
            i = grid.index(around)
            todo = [j for j in (i - 1, i, i + 1) if 0 <= j < len(grid)]
        changed = False
        for i in todo:
            T = grid[i]
            nb = [pts[grid[j]][2] for j in (i - 1, i + 1) if 0 <= j < len(grid)]
            cand = _profile_point(probs, T, dmax, nb, coarse=False)
            if cand[0] < pts[T][0] * (1 - 1e-9):
                pts[T], changed = cand, True
        if not changed:
            return


def profile(windows: list[Window], max_delay: float | None = None
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, tuple]:
    """The output-error profile over T: (T grid [s], RSS, k at each T, the residual's
    correlation inflation at the best T, (index of the best T, its (zeta, delay))).
    A coarse grid of N_T points (smoothed: `_smooth`), then REFINE bisections (in ln T) of
    the step where the likelihood ratio first crosses its 95 % level above the best T."""
    probs = _problems(windows)
    dt = probs[0].dt
    dmax = max(min(default_max_delay(p, max_delay) for p in probs), 0.0)
    pts: dict[float, tuple] = {}
    start = (0.7, 0.0)
    for T in np.geomspace(dt / 10, MAX_BOUND_SAMPLES * dt * 1.5, N_T):
        pts[float(T)] = _profile_point(probs, float(T), dmax, [start])
        start = pts[float(T)][2]
    _smooth(probs, pts, dmax)
    n = sum(p.n for p in probs)
    crit = float(stats.chi2.ppf(LEVEL, 1))
    for _ in range(REFINE):
        grid = np.array(sorted(pts))
        rss = np.array([pts[T][0] for T in grid])
        best = int(np.argmin(rss))
        lr = n / _inflation(pts[grid[best]][3]) * np.log(rss / rss[best])
        above = np.flatnonzero((lr > crit) & (np.arange(grid.size) > best))
        if not above.size or not np.all(np.isfinite(rss)):
            break
        j = int(above[0])
        T = float(math.sqrt(grid[j - 1] * grid[j]))
        pts[T] = _profile_point(probs, T, dmax, [pts[grid[j - 1]][2], pts[grid[j]][2]])
        _smooth(probs, pts, dmax, around=T)
    grid = np.array(sorted(pts))
    rss = np.array([pts[T][0] for T in grid])
    ks = np.array([pts[T][1] for T in grid])
    best = int(np.argmin(rss))
    return grid, rss, ks, _inflation(pts[grid[best]][3]), (best, pts[grid[best]][2])


def _inflation(resid: list[np.ndarray]) -> float:
    """The residual's correlation inflation (mean over segments, >= 1; inf without one)."""
    return max(float(np.mean([correlation_inflation(r) for r in resid])), 1.0) if resid \
        else math.inf


def upper_bound(grid: np.ndarray, rss: np.ndarray, n: int, inflation: float) -> float:
    """The largest T [s] not rejected at LEVEL (nan when the whole grid is accepted)."""
    n_eff = n / inflation
    lr = n_eff * np.log(rss / np.min(rss))
    crit = float(stats.chi2.ppf(LEVEL, 1))
    best = int(np.argmin(rss))
    above = np.flatnonzero((lr > crit) & (np.arange(grid.size) > best))
    if not above.size:
        return math.nan
    j = int(above[0])  # between grid[j - 1] (accepted) and grid[j] (rejected): log-linear
    a, b = lr[j - 1], lr[j]
    f = (crit - a) / (b - a) if b > a else 1.0
    return float(np.exp(np.log(grid[j - 1]) + f * (np.log(grid[j]) - np.log(grid[j - 1]))))


def _loo(probs: list[Problem], T: float, dmax: float, x0: tuple[float, float]
         ) -> list[tuple[float, float, float]]:
    """Every segment left out once: (k, delay, fit % of the left-out segment predicted by
    that model, its trim and initial state refitted) at the profile's best T."""
    out = []
    for i in range(len(probs)):
        rest = probs[:i] + probs[i + 1:]
        _, k, (z, d), _ = _profile_point(rest, T, dmax, [x0])
        out.append((k, d, _predict(probs[i], T, z, k, d)))
    return out


def _model(p: Problem, T: float, zeta: float, k: float, delay: float) -> np.ndarray:
    """Segment p's response under (T, zeta, k, delay), its trim and initial state by least
    squares (mean-removed, as p.y)."""
    forced = simulate_window(p, T, zeta, k, delay, 0.0, (0.0, 0.0))
    A = np.column_stack([np.ones(p.n), simulate_window(p, T, zeta, 0.0, delay, 0.0, (1.0, 0.0)),
                         simulate_window(p, T, zeta, 0.0, delay, 0.0, (0.0, 1.0))])
    c, *_ = np.linalg.lstsq(A, p.y - forced, rcond=None)
    return forced + A @ c


def _predict(p: Problem, T: float, zeta: float, k: float, delay: float) -> float:
    """NRMSE fit % of segment p under (T, zeta, k, delay) (see _model)."""
    return nrmse_fit(p.y, _model(p, T, zeta, k, delay))


def _curves(res: Identification, windows: list[Window], ff: FastFit) -> None:
    """res.t/y/u/y_model: every window and the fast model's response, NaN between them
    (what the plots draw)."""
    sep = np.array([np.nan])
    parts: dict[str, list[np.ndarray]] = {"t": [], "y": [], "u": [], "m": []}
    for (t, u, y), p in zip(windows, _problems(windows), strict=True):
        m = _model(p, ff.T, ff.zeta, ff.k, ff.delay) + float(np.mean(y))
        for key, v in (("t", t), ("y", y), ("u", u), ("m", m)):
            parts[key].extend([v, sep])
    res.t, res.y, res.u, res.y_model = (np.concatenate(parts[k][:-1]) for k in "tyum")
    res.residual_rms = float(np.sqrt(np.nanmean((res.y - res.y_model) ** 2)))
    res.n_samples = int(sum(w[0].size for w in windows))
    res.t_start, res.t_end = float(windows[0][0][0]), float(windows[-1][0][-1])


@dataclass
class FastFit:
    """The profile's model of fast dynamics: T_upper [s], k with its 95 % interval, the delay
    [s] with its interval, the pooled fit %, the left-out predictions (fit %, each against
    the joint model's fit of the same segment) and the reasons against trusting k."""

    T: float
    zeta: float
    T_upper: float
    k: float
    k_ci: tuple[float, float]
    delay: float
    delay_ci: tuple[float, float]
    fit_percent: float
    validation: list[tuple[float, float]]
    reasons: list[str]
    codes: list[str] = field(default_factory=list)  # each reason's kind (REASON_*)


def fast_fit(windows: list[Window], max_delay: float | None = None) -> FastFit | None:
    """The fast-dynamics model of the windows, None when the data do not bound T within
    MAX_BOUND_SAMPLES samples."""
    probs = _problems(windows)
    dt = probs[0].dt
    with np.errstate(all="ignore"):
        grid, rss, ks, infl, best = profile(windows, max_delay)
    if not np.all(np.isfinite(rss)):
        return None
    n = sum(p.n for p in probs)
    t_up = upper_bound(grid, rss, n, infl)
    if not (math.isfinite(t_up) and t_up <= MAX_BOUND_SAMPLES * dt):
        return None
    # never a bound below the sample step: stick and response are logged by different
    # messages, their relative timing is known to about a sample, and a T below that is not
    # in the data whatever the profile's curvature says
    t_up = max(t_up, MIN_BOUND_SAMPLES * dt)
    T, (zeta, delay) = float(grid[best[0]]), best[1]
    k = float(ks[best[0]])
    dmax = max(min(default_max_delay(p, max_delay) for p in probs), 0.0)
    # model interval: the linear LS variance of k, coloured residual = fewer samples
    var_k = _k_variance(probs, T, zeta, delay, float(rss[best[0]]), infl)
    model_half = Z95 * math.sqrt(var_k)
    k_sd, k_dof = None, 0  # the segments' evidence on k (jackknife), none for one segment
    d_half = 0.5 * dt  # a delay is resolved to the sample at best
    reasons: list[str] = []
    codes: list[str] = []
    val: list[tuple[float, float]] = []
    if len(probs) >= 2:
        with np.errstate(all="ignore"):
            loo = _loo(probs, T, dmax, (zeta, delay))
        s = len(loo)
        for j in (0, 1):  # k, delay
            v = np.array([x[j] for x in loo])
            sd = math.sqrt((s - 1) / s * float(np.sum((v - v.mean()) ** 2)))
            if j == 0:
                k_sd, k_dof = sd, s - 1
            else:
                d_half = max(d_half, Z95 * sd)
        for p, (_, _, f) in zip(probs, loo, strict=True):
            val.append((f, _predict(p, T, zeta, k, delay)))
        bad = [i for i, (f, fj) in enumerate(val) if not f >= fj - VALIDATION_MARGIN]
        if bad:
            reasons.append(f"{len(bad)} of {s} segments not predicted by the model fitted "
                           f"without them (fit {val[bad[0]][0]:.0f} % vs {val[bad[0]][1]:.0f} "
                           "% of the joint model)")
            codes.append(REASON_OTHER)
    else:
        reasons.append("one excitation segment only: trust cannot be earned on data the fit "
                       "did not see")
        codes.append(REASON_OTHER)
    # pooled as the joint estimator's (mavid.identify.intervals); the residual's colour is
    # only an inflation here, no fitted noise model: the model counts as MODEL_DOF
    half = pooled_half(model_half, k_sd, k_dof, MODEL_DOF)
    allowed = ks[grid <= t_up]  # k over every T the data allow
    lo, hi = min(k - half, *allowed), max(k + half, *allowed)
    h = (hi - lo) / 2
    if not h <= TRUST_HALF_WIDTH * (abs(k) - h):
        reasons.append(f"k: 95 % interval [{lo:.3g}, {hi:.3g}] (over every T up to T_upper) "
                       f"allows an error above {TRUST_HALF_WIDTH:.0%}")
        codes.append(REASON_IMPRECISE)
    den = sum(float(np.sum((p.y - p.y.mean()) ** 2)) for p in probs)
    fit = 100.0 * (1.0 - math.sqrt(float(rss[best[0]]) / den)) if den > 0 else math.nan
    if not fit >= MIN_FIT_PERCENT:
        reasons.append(f"fit {fit:.0f} % is below {MIN_FIT_PERCENT:.0f} %")
        codes.append(REASON_LOW_FIT)
    return FastFit(T, zeta, t_up, k, (float(lo), float(hi)), delay,
                   (delay - d_half, delay + d_half), fit, val, reasons, codes)


def _k_variance(probs: list[Problem], T: float, zeta: float, delay: float, rss: float,
                infl: float) -> float:
    """Variance of the common k of the linear problem at (T, zeta, delay)."""
    rows = sum(p.n for p in probs)
    A = _design(probs, T, zeta, delay)
    dof = max(rows - A.shape[1], 1)
    try:
        P = np.linalg.pinv(A.T @ A)
    except np.linalg.LinAlgError:
        return math.inf
    return float(P[0, 0]) * rss / dof * infl


def bound_fast(res: Identification, windows: list[Window],
               max_delay: float | None = None) -> None:
    """A fit whose T the samples do not resolve becomes the fast-dynamics model (in place):
    T_upper, k (and the delay) trusted on their own evidence, T and zeta not reported;
    no-op when T is resolved or the data bound it nowhere near the sample step."""
    if not windows or res.trustworthy:
        return
    dt = float(np.median(np.diff(windows[0][0])))
    if not t_unresolved(res, dt):
        return
    halves = len(windows) == 1 and windows[0][0][-1] - windows[0][0][0] >= 2 * MIN_HALF
    if halves:  # a lone segment is validated on its two halves (as the joint estimator's)
        n = windows[0][0].size // 2
        windows = [tuple(a[:n] for a in windows[0]), tuple(a[n:] for a in windows[0])]
    ff = fast_fit(windows, max_delay)
    if ff is None:
        return
    res.T, res.zeta, res.k, res.delay = ff.T, ff.zeta, ff.k, ff.delay
    res.k_ci, res.delay_ci = ff.k_ci, ff.delay_ci
    res.T_ci, res.zeta_ci = (0.0, ff.T_upper), (math.nan, math.nan)
    res.T_upper, res.fit_percent = ff.T_upper, ff.fit_percent
    _curves(res, windows, ff)
    if ff.validation:
        res.validation_fit_percent = float(np.mean([f for f, _ in ff.validation]))
    # the estimator's own reasons described its T/zeta (or its failure to settle on them):
    # this model's reasons replace them; its notes (what was left out) stay
    notes = [w for w in res.warnings if w not in res.reasons and not _about_t(w)
             and not w.startswith("delay ") and "intervals widened" not in w]
    res.warnings, res.reasons, res.reason_codes = notes, [], []
    res.imprecise_only = False  # the T/zeta intervals back no claim (a drop's shift)
    for r, code in zip(ff.reasons, ff.codes, strict=True):
        res.warn(r, code=code)
    if ff.delay < -0.5 * dt:
        res.warn(f"delay {ff.delay:.3g} s is negative: the logged stick lags the response "
                 "(timestamps skewed, or the input is sampled after the step)",
                 untrustworthy=False)
    res.trustworthy = False  # the model as a whole: its T and zeta are not known
    trusted = [] if ff.reasons else ["k"]
    if trusted and ff.delay >= -0.5 * dt and (ff.delay_ci[1] - ff.delay_ci[0]) / 2 <= dt:
        trusted.append("delay")
    res.trusted_parameters = tuple(trusted)
    if halves:
        res.warn("one excitation segment only: its two halves are the segments the fast "
                 "model is validated on", untrustworthy=False)
    res.warn(f"T is below what the {1 / dt:.3g} Hz samples resolve: T < {ff.T_upper:.3g} s "
             "(95 % bound of the output-error profile); T and zeta are not reported"
             + (f"; {' and '.join(trusted)} trusted on their own evidence" if trusted else ""),
             untrustworthy=False)
