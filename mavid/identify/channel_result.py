"""The channel's Identification from a joint fit and its segments' evidence: the 95 %
intervals (model covariance pooled with the evidence, mavid.identify.intervals), the
pooled fit %, validation and the agreement warnings.
"""

from __future__ import annotations

import math

import numpy as np

from mavid.identify import noise
from mavid.identify.covariance import Z95
from mavid.identify.evidence import VALIDATION_MARGIN, SegmentEvidence, Window
from mavid.identify.fem_select import METHOD, choice_variance
from mavid.identify.intervals import model_dof, pooled_half, scatter_sd
from mavid.identify.joint import (
    JointFit,
    nuisance_fit,
)
from mavid.identify.outcome import quality_warnings
from mavid.identify.result import Identification
from mavid.identify.trust import PARAMS, interval_checks, precision_check


def set_intervals(res: Identification, evidence_sd: dict[str, float] | None,
                   dof: int) -> None:
    """res's T, zeta, k intervals: its model half-widths (interval_parts["model"]) pooled
    with the evidence (mavid.identify.intervals), and the interval checks on them."""
    parts = res.interval_parts
    nu0 = model_dof(res.noise_model)
    half = {a: pooled_half(parts["model"][a], None if evidence_sd is None
                           else evidence_sd[a], dof, nu0) for a in PARAMS}
    parts.update(evidence_sd=evidence_sd, evidence_dof=dof, model_dof=nu0, half=half)
    for a in PARAMS:
        v = getattr(res, a)
        setattr(res, f"{a}_ci", (v - half[a], v + half[a]))
    interval_checks(res)


def _intervals(jf: JointFit, loo: list[JointFit], evs: list[SegmentEvidence]
               ) -> tuple[dict[str, tuple], list[str], dict]:
    """95 % intervals of T, zeta, k (and the delay): the model covariance's pooled with the
    segments' evidence, the wider of the jackknife's and the scatter's
    (mavid.identify.intervals); a lone segment's model alone (its halves come later)."""
    T, zeta, k, delay = jf.params()
    var = jf.variances()
    notes: list[str] = []
    est = {"T": T, "zeta": zeta, "k": k}
    choice = choice_variance(jf)  # the two noise models' disagreement is uncertainty too
    model = {a: Z95 * math.sqrt(var[a] + choice[a]) if var[a] >= 0 else math.nan
             for a in PARAMS}
    parts: dict = {"model": dict(model), "S": len(loo), "model_var": dict(var),
                   "choice_var": dict(choice)}
    ok = [g for g in loo if g.theta[0] > 0]
    S = len(loo)
    evidence, dof = None, 0
    if S >= 2:
        scale, sd = scatter_sd(est, [e.own for e in evs], {a: h / Z95 for a, h in
                                                           model.items()})
        parts["scatter_scale"] = scale
        evidence, dof = sd, S - 1
        if len(ok) == S:
            vals = np.array([g.params()[:3] for g in ok])
            jack = (S - 1) / S * np.sum((vals - vals.mean(axis=0)) ** 2, axis=0)
            parts["jack_sd"] = {a: math.sqrt(jack[i]) for i, a in enumerate(PARAMS)}
            evidence = {a: max(sd[a], parts["jack_sd"][a]) for a in PARAMS}
    elif S == 0:
        notes.append("one excitation segment only: no segment left out to validate on; "
                     "intervals from the model and the segment's two halves")
    nu0 = model_dof(noise_name(jf))
    half = {a: pooled_half(model[a], None if evidence is None else evidence[a], dof, nu0)
            for a in PARAMS}
    parts.update(evidence_sd=evidence, evidence_dof=dof, model_dof=nu0, half=dict(half))
    cis = {a: (est[a] - half[a], est[a] + half[a]) for a in PARAMS}
    dv = jf.extra.get("delay_var", var["delay"])
    cis["delay"] = ((delay - Z95 * math.sqrt(dv), delay + Z95 * math.sqrt(dv))
                    if math.isfinite(dv) and dv >= 0 else (math.nan, math.nan))
    return cis, notes, parts


def channel_result(data: list, jf: JointFit, loo: list[JointFit], evs: list[SegmentEvidence],
            all_ev: list[SegmentEvidence], windows: list[Window], used: list[int]
            ) -> Identification:
    """The channel's Identification from the joint fit: pooled fit % over the segments,
    the combined intervals, validation and agreement."""
    T, zeta, k, delay = (float(v) for v in jf.params())
    cis, notes, parts = _intervals(jf, loo, evs)
    cis = {a: (float(lo), float(hi)) for a, (lo, hi) in cis.items()}
    ts, ys, yms, us, biases = [], [], [], [], []
    num = den = 0.0
    sep = np.array([np.nan])
    for prob, t, u0, y0 in data:
        # each segment's trim and initial state by least squares under the common dynamics,
        # as a left-out segment is predicted (the IV step's own nuisance estimates, taken in
        # the noise model's prefiltered domain, can simulate far off: log171 vx 59.7 % with
        # them vs 78.6 % with these, its left-out segments predicted at 77-91 %)
        theta, yhat = nuisance_fit(prob, T, zeta, k, delay)
        num += float(np.sum((prob.y - yhat) ** 2))
        den += float(np.sum((prob.y - np.mean(prob.y)) ** 2))
        for lst, v in ((ts, t), (ys, prob.y + y0), (yms, yhat + y0), (us, prob.u + u0)):
            lst.extend([v, sep])
        biases.append(theta[3] + y0 - k * u0)
    fit = 100.0 * (1.0 - math.sqrt(num / den)) if den > 0 else math.nan
    n = sum(p.n for p, *_ in data)
    t_all = np.concatenate(ts[:-1])
    res = Identification(
        T=T, zeta=zeta, k=k, delay=delay, bias=float(np.median(biases)),
        T_ci=cis["T"], zeta_ci=cis["zeta"], k_ci=cis["k"], delay_ci=cis["delay"],
        fit_percent=fit, residual_rms=math.sqrt(num / n), n_samples=n, method="default",
        t_start=float(np.nanmin(t_all)), t_end=float(np.nanmax(t_all)),
        t=t_all, y=np.concatenate(ys[:-1]), y_model=np.concatenate(yms[:-1]),
        u=np.concatenate(us[:-1]), initial_state="estimated",
        noise_model=noise_name(jf))
    res.segments = [e.to_dict() for e in all_ev]
    res.interval_parts = parts
    for note in notes:
        res.warn(note, untrustworthy=False)
    if not jf.converged:
        res.warn("joint (R)IVC iterations did not converge")
    _validation(res, evs, all_ev)
    quality_warnings(res)
    precision_check(res)
    return res


def noise_name(jf: JointFit) -> str:
    """The result's noise_model: the AR model's, or the filter-error method's."""
    if jf.extra.get("method") == METHOD:
        return "input disturbance (filter-error)"
    return noise.describe(jf.noise)


def _validation(res: Identification, evs: list[SegmentEvidence],
                all_ev: list[SegmentEvidence]) -> None:
    """validation_fit_percent (pooled over the left-out segments) and the trust verdict."""
    for e in all_ev:
        if e.own is not None and not e.used:
            res.warn(f"segment {e.t0:.1f}-{e.t1:.1f} s disagrees with the others (own T "
                     f"{e.own.T:.3g} s, zeta {e.own.zeta:.2f}, k {e.own.k:.3g} vs "
                     f"{_fmt(e.loo)}; max |z| {e.z:.1f}, predicted at "
                     f"{e.validation_fit_percent:.0f} %): left out of the fit",
                     untrustworthy=False)
    if len(evs) < 2:
        return
    v = [e.validation_fit_percent for e in evs]
    res.validation_fit_percent = float(np.mean(v)) if all(math.isfinite(x) for x in v) \
        else -math.inf
    for e in evs:
        if not e.agrees:
            res.warn(f"segment {e.t0:.1f}-{e.t1:.1f} s disagrees with the others (own T "
                     f"{e.own.T:.3g} s, zeta {e.own.zeta:.2f}, k {e.own.k:.3g} vs "
                     f"{_fmt(e.loo)}; max |z| {e.z:.1f}, predicted at "
                     f"{e.validation_fit_percent:.0f} %)")
    for e in evs:
        if not e.validation_fit_percent >= e.joint_fit_percent - VALIDATION_MARGIN:
            res.warn(f"segment {e.t0:.1f}-{e.t1:.1f} s is not predicted by the model fitted "
                     f"without it (fit {e.validation_fit_percent:.0f} % vs "
                     f"{e.joint_fit_percent:.0f} % of the joint model)")


def _fmt(loo: tuple[float, float, float] | None) -> str:
    if loo is None:
        return "the others' fit failed"
    return f"T {loo[0]:.3g} s, zeta {loo[1]:.2f}, k {loo[2]:.3g} without it"
