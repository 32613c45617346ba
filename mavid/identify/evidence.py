"""A channel's segments as joint-fit problems, the joint (R)IVC fit of them, and each
segment's leave-one-out evidence: how the model fitted without it predicts it
(validation fit %) and whether its own estimate agrees (mavid.identify.segmented).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import stats

from mavid.identify.covariance import Z95
from mavid.identify.fem_select import choose
from mavid.identify.joint import (
    JointFit,
    criterion,
    joint_srivc,
    nuisance_fit,
    with_noise_model,
)
from mavid.identify.problem import Fit, Problem, default_max_delay
from mavid.identify.result import Identification, nrmse_fit
from mavid.identify.trust import PARAMS

Window = tuple[np.ndarray, np.ndarray, np.ndarray]
# A model fitted without a segment "predicts" it when its NRMSE fit there is at most this many
# points below the joint model's (which saw it), both with the segment's trim and initial
# state refitted: in gusty air the fit % itself is low for any model, the deficit is not.
VALIDATION_MARGIN = 10.0
# ... and a segment whose parameters differ significantly disagrees only when that model also
# predicts it at least this many points worse than the joint model.
DISAGREE_DEFICIT = 2.0
# Familywise level of the segment-agreement test (Bonferroni over segments x parameters).
AGREE_ALPHA = 0.01


@dataclass
class SegmentEvidence:
    """One segment [t0, t1] (s): its own fit (or why none), and, when the channel has other
    segments, what the fit without it says: its parameters, how well it predicts this
    segment (NRMSE fit %), the largest |z| of own vs. leave-one-out, and the verdict."""

    t0: float
    t1: float
    own: Identification | None = None
    error: str | None = None
    loo: tuple[float, float, float] | None = None
    validation_fit_percent: float = math.nan
    z: float = math.nan
    agrees: bool = True
    joint_fit_percent: float = math.nan  # the joint model's prediction of it, same procedure
    used: bool = False

    def to_dict(self) -> dict:
        d: dict = {"t0": self.t0, "t1": self.t1, "used": bool(self.used),
                   "agrees": bool(self.agrees)}
        if self.own is not None:
            d.update(T=self.own.T, zeta=self.own.zeta, k=self.own.k, delay=self.own.delay,
                     fit_percent=self.own.fit_percent, T_ci=list(self.own.T_ci),
                     zeta_ci=list(self.own.zeta_ci), k_ci=list(self.own.k_ci))
        else:
            d["error"] = self.error
        d["validation_fit_percent"] = float(self.validation_fit_percent)
        d["z"] = float(self.z)
        return d


def problem_of(w: Window, hold: str) -> tuple[Problem, np.ndarray, float, float]:
    """The segment's Problem on mean-removed signals, its time axis and the means (u0, y0)."""
    t, u, y = w
    u0, y0 = float(np.mean(u)), float(np.mean(y))
    dt = float(np.median(np.diff(t)))
    return Problem(u - u0, y - y0, 0, u.size, dt, hold), t, u0, y0


def joint_fit(probs: list[Problem], start: list[Fit], delay0: float, dmax: float,
           d: np.ndarray | None = None) -> JointFit:
    """Free-delay joint fit and the noise model when needed. The delay is never fixed at
    zero again: a real delay of under a sample, fixed, goes into T and zeta (vx at 10 Hz: T
    +7 %, zeta -19 %, both segments alike) and out of their intervals."""
    dt = probs[0].dt
    jf = joint_srivc(probs, start, free_delay=True, dmax=dmax, max_step=2 * dt, d=d)
    if d is None and jf.theta[0] > 0:
        jf = with_noise_model(probs, jf, dmax=dmax, max_step=2 * dt)
    jf.extra["delay_var"] = jf.variances()["delay"]
    return jf


def start_of(probs: list[Problem], evs: list[SegmentEvidence]) -> tuple[list[Fit], float]:
    """Starting iterate: the median of the segments' own estimates, each segment's trim and
    initial state by least squares under it."""
    T, z, k, d = (float(np.median([getattr(e.own, a) for e in evs]))
                  for a in ("T", "zeta", "k", "delay"))
    return [Fit(nuisance_fit(p, T, z, k, d)[0], 0.0, d) for p in probs], d


def sane(jf: JointFit, evs: list[SegmentEvidence], probs: list[Problem] | None = None) -> bool:
    """The joint fit is a model: finite, T > 0, every segment's trim finite, its
    re-simulation (of `probs`) finite, and not unstable where the segments' own fits are
    stable (an iteration that diverged)."""
    T, zeta, k, delay = jf.params()
    if not (jf.theta[0] > 0 and all(math.isfinite(v) for v in (T, zeta, k, delay))
            and all(np.all(np.isfinite(f.theta)) for f in jf.fits)):
        return False
    if probs is not None and not math.isfinite(criterion(probs, jf.fits, None)):
        return False  # its re-simulation overflows (a negative fit % alone is no sign: gusts)
    return zeta >= 0 or float(np.median([e.own.zeta for e in evs])) < 0


def fit_with_evidence(data: list, evs: list[SegmentEvidence], max_delay: float | None,
                       select: bool = True) -> tuple[JointFit | None, list[JointFit]]:
    """The joint fit of all `data` segments and, with two or more, each leave-one-out fit
    (from the joint solution, with its noise model), filling in the segments' evidence.
    select: let the filter-error model replace the RIVC fit when it wins (fem_select; not
    for a lone segment's halves, whose check only needs RIVC: it would double the cost)."""
    probs = [p for p, *_ in data]
    dmax = min(default_max_delay(p, max_delay) for p in probs)
    start, d0 = start_of(probs, evs)
    jf = joint_fit(probs, start, d0, dmax)
    if select:
        jf = choose(probs, jf, dmax)
    if not sane(jf, evs, probs):
        return None, []
    loo: list[JointFit] = []
    if len(probs) < 2:
        return jf, loo
    for s in range(len(probs)):
        others = [j for j in range(len(probs)) if j != s]
        g = joint_srivc([probs[j] for j in others], [jf.fits[j] for j in others],
                        free_delay=jf.free_delay, dmax=dmax, max_step=2 * probs[0].dt,
                        d=jf.noise, max_iter=10, tol=1e-5)
        loo.append(g)
        T, zeta, k, delay = g.params()
        e = evs[s]
        e.loo = (T, zeta, k)
        if not g.theta[0] > 0:
            e.validation_fit_percent = -math.inf
            continue
        _, yhat = nuisance_fit(probs[s], T, zeta, k, delay)
        e.validation_fit_percent = nrmse_fit(probs[s].y, yhat)
        e.joint_fit_percent = nrmse_fit(probs[s].y, nuisance_fit(probs[s], *jf.params())[1])
        var = g.variances()
        zs = []
        for a, v in zip(PARAMS, (T, zeta, k), strict=True):
            ci = getattr(e.own, f"{a}_ci")
            # rounding-level differences of exact fits agree
            own_var = ((ci[1] - ci[0]) / (2 * Z95)) ** 2 + (1e-9 * abs(v)) ** 2
            tot = own_var + var[a]
            den = math.sqrt(tot) if math.isfinite(tot) and tot > 0 else math.nan
            zs.append(abs(getattr(e.own, a) - v) / den if den > 0 else math.nan)
        e.z = max(zs) if all(math.isfinite(x) for x in zs) else math.nan
    z_crit = float(stats.norm.isf(AGREE_ALPHA / (2 * len(PARAMS) * len(probs))))
    for e in evs:
        # Significantly different parameters, and the others' model predicts it worse than
        # the joint one: single-segment intervals alone are too optimistic in gusty air.
        deficit = e.joint_fit_percent - e.validation_fit_percent
        e.agrees = not (e.z > z_crit and not deficit <= DISAGREE_DEFICIT)
    return jf, loo
