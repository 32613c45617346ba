"""One channel from all its excitation segments: the joint fit and the evidence around it.

    res, evidence = identify_segments([(t, u, y), ...], name="roll")

Each segment is first identified alone (mavid.identify.identify: its own estimate, the
scatter that is evidence). The channel's model is then the joint multi-segment (R)IVC fit
(mavid.identify.joint: common T, zeta, k, delay; each segment its own trim and initial
state; the AR noise model when the residual is coloured). With two or more segments every
segment is left out once: the model fitted without it predicts it (`validation_fit_percent`),
its own estimate is compared with the others' (a segment that disagrees is caught, and with
three or more segments left out of the final fit), and the leave-one-out estimates give the
segment jackknife variance. The 95 % intervals pool the model covariance with that evidence
(mavid.identify.intervals); a lone segment's evidence is its two halves fitted apart.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from scipy import stats

from mavid.errors import MavidError
from mavid.identify import noise
from mavid.identify.covariance import Z95
from mavid.identify.fem_select import METHOD, choice_variance, choose, lone_joint
from mavid.identify.intervals import halves_sd, model_dof, pooled_half, scatter_sd
from mavid.identify.joint import (
    JointFit,
    criterion,
    joint_srivc,
    nuisance_fit,
    with_noise_model,
)
from mavid.identify.outcome import quality_warnings
from mavid.identify.problem import Fit, Problem, default_max_delay
from mavid.identify.result import Identification, nrmse_fit
from mavid.identify.trust import PARAMS, diverged, interval_checks, precision_check

Window = tuple[np.ndarray, np.ndarray, np.ndarray]
# A model fitted without a segment "predicts" it when its NRMSE fit there is at most this many
# points below the joint model's (which saw it), both with the segment's trim and initial
# state refitted: in gusty air the fit % itself is low for any model, the deficit is not.
VALIDATION_MARGIN = 10.0
# ... and a segment whose parameters differ significantly disagrees only when that model also
# predicts it at least this many points worse than the joint model.
DISAGREE_DEFICIT = 2.0
# A lone segment is split in two halves of at least this length [s] to earn trust.
MIN_HALF = 4.0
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


def identify_segments(windows: list[Window], *, name: str = "data", input_hold: str = "zoh",
                      max_delay: float | None = None,
                      own: list[Identification | str] | None = None,
                      ) -> tuple[Identification | None, list[SegmentEvidence]]:
    """The joint model of all windows (t [s], u, y on one uniform step) and each segment's
    evidence; None when no segment can be identified. `own`: the segments' single fits
    when already known (else computed with the default method)."""
    from mavid.identify import identify  # the package entry point (imports this module)

    ev: list[SegmentEvidence] = []
    for i, (t, u, y) in enumerate(windows):
        e = SegmentEvidence(float(t[0]), float(t[-1])) if t.size else SegmentEvidence(0, 0)
        r = own[i] if own is not None else None
        if r is None:
            try:
                with np.errstate(all="ignore"):
                    r = identify(t, u, y, input_hold=input_hold, name=name)
            except MavidError as exc:
                r = str(exc)
            except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
                r = f"estimator failed ({type(exc).__name__}: {exc})"
        if isinstance(r, Identification) and r.T > 0 and math.isfinite(r.fit_percent):
            e.own, e.used = r, True
        else:
            e.error = r if isinstance(r, str) else "no finite fit"
        ev.append(e)
    used = [i for i, e in enumerate(ev) if e.used]
    if not used:
        return None, ev
    # A segment whose own fit ran away (closed-loop corrections in gusts, no excitation the
    # model can follow) would drag the joint fit with it; one is kept when all did.
    healthy = [i for i in used if not diverged(ev[i].own)] or [
        max(used, key=lambda i: ev[i].own.fit_percent)]
    for i in set(used) - set(healthy):
        ev[i].used, ev[i].error = False, "own fit diverged (unstable or no interval)"
    used = healthy
    if len(used) == 1:  # nothing to pool: the segment's own fit is the joint fit
        e = ev[used[0]]
        own = _lone_fit(e.own, windows[used[0]], input_hold, max_delay, name)
        res = (_lone_filter_error(own, windows[used[0]], input_hold, max_delay, e, ev)
               or _lone_result(own, ev))
        _widen_by_halves(res, _split_half(res, windows[used[0]], input_hold, max_delay,
                                          name))
        return res, ev
    data = [_problem(windows[i], input_hold) for i in used]
    # Backward elimination: the worst disagreeing segment leaves and the rest is refitted
    # (an outlier also drags every leave-one-out fit that contains it), while a majority
    # stays and at least two segments remain.
    max_out, n_out = (len(used) - 1) // 2, 0
    with np.errstate(all="ignore"):
        while True:
            jf, loo = _fit_with_evidence(data, [ev[i] for i in used], max_delay)
            bad = [j for j, i in enumerate(used) if not ev[i].agrees]
            if jf is None or not bad or len(used) - 1 < 2 or n_out >= max_out:
                break
            n_out += 1
            worst = max(bad, key=lambda j: ev[used[j]].z)
            ev[used[worst]].used = False
            used.pop(worst)
            data.pop(worst)
    if jf is None:
        return None, ev
    res = _result(data, jf, loo, [ev[i] for i in used], ev, windows, used)
    if len(used) == 1:  # the others disagreed with it
        _widen_by_halves(res, _split_half(res, windows[used[0]], input_hold, max_delay,
                                          name))
    return res, ev




def _lone_fit(own: Identification, w: Window, hold: str, max_delay: float | None,
              name: str) -> Identification:
    """The lone segment's fit: own, or when its delay was dropped as insignificant, the
    fit that keeps it free (in gusts or with a short window a real delay is often
    insignificant, and fixed at zero it goes into T: calm air T +6-8 %, its interval
    missing the truth); when the default fit diverged, the output-error reference
    (untrusted: slow, but a model with an interval where SRIVC gave none)."""
    from mavid.identify import identify

    if own.method == "default" and diverged(own):
        try:
            with np.errstate(all="ignore"):
                r = identify(*w, method="oe", input_hold=hold, name=name, max_delay=max_delay)
        except (MavidError, ValueError, ArithmeticError, np.linalg.LinAlgError):
            return own
        if r.T > 0 and not diverged(r):
            r.warn("the default estimator diverged on this segment: the output-error "
                   "reference fit is reported")
            return r
        return own
    return _free_delay(own, w, hold, max_delay, name)


def _free_delay(own: Identification, w: Window, hold: str, max_delay: float | None,
                name: str) -> Identification:
    """own, or when its delay was dropped as insignificant, the fit that keeps it free."""
    from mavid.identify import identify

    if own.method != "default" or own.delay != 0.0:
        return own
    try:
        with np.errstate(all="ignore"):
            r = identify(*w, input_hold=hold, name=name, max_delay=max_delay,
                         select_delay=False)
    except (MavidError, ValueError, ArithmeticError, np.linalg.LinAlgError):
        return own
    return own if r.T <= 0 or diverged(r) else r


def _lone_filter_error(own: Identification, w: Window, hold: str, max_delay: float | None,
                       e: SegmentEvidence, all_ev: list[SegmentEvidence]
                       ) -> Identification | None:
    """The lone segment's filter-error fit when it beats its own (mavid.identify.fem_select),
    as the channel's result (its intervals the model's; the halves may widen them)."""
    if own.noise_model == "white" or own.method != "default":
        return None
    data = [_problem(w, hold)]
    prob = data[0][0]
    jf = lone_joint(prob, own.T, own.zeta, own.k, own.delay)
    g = choose([prob], jf, default_max_delay(prob, max_delay))
    if g is jf or not _sane(g, [e], [prob]):
        return None
    return _result(data, g, [], [e], all_ev, [w], [0])


def _lone_result(own: Identification, all_ev: list[SegmentEvidence]) -> Identification:
    """The channel's result from its one usable segment: that segment's own fit (the
    same estimator, noise model included; a joint refit from it can only drift), its
    intervals the model's with no evidence yet (Student t; the halves may widen them)."""
    half = {a: (getattr(own, f"{a}_ci")[1] - getattr(own, f"{a}_ci")[0]) / 2 for a in PARAMS}
    res = replace(own, warnings=list(own.warnings))
    res.segments = [e.to_dict() for e in all_ev]
    res.interval_parts = {"model": half, "S": 0}
    _set_intervals(res, None, 0)
    res.warn("one excitation segment only: no segment left out to validate on; "
             "intervals from its own fit and its two halves", untrustworthy=False)
    return res


def _set_intervals(res: Identification, evidence_sd: dict[str, float] | None,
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


def _widen_by_halves(res: Identification, halves: list[tuple] | None) -> None:
    """A lone segment's intervals pooled with what its two halves' estimates say."""
    if halves is not None:
        res.interval_parts["halves"] = [list(h) for h in halves]
        _set_intervals(res, halves_sd(halves), 1)


def _split_half(res: Identification, w: Window, hold: str, max_delay: float | None,
                name: str) -> list[tuple[float, float, float]] | None:
    """A lone segment earns trust on its own halves: each half fitted alone must agree with
    the other (within the intervals) and the model of one must predict the other. Returns
    the halves' (T, zeta, k), None when they cannot be fitted."""
    from mavid.identify import identify

    t, u, y = w
    mid = t.size // 2
    halves = [(t[:mid], u[:mid], y[:mid]), (t[mid:], u[mid:], y[mid:])]
    if min(h[0].size for h in halves) < 20 or t[mid - 1] - t[0] < MIN_HALF:
        res.warn("one excitation segment only, too short to split: trust cannot be earned on "
                 "data the fit did not see")
        return None
    evs = []
    for h in halves:
        try:
            with np.errstate(all="ignore"):
                r = identify(*h, input_hold=hold, name=name)
        except (MavidError, ValueError, ArithmeticError, np.linalg.LinAlgError):
            r = None
        if r is None or not (r.T > 0 and math.isfinite(r.fit_percent)):
            res.warn("one excitation segment only, and a half of it cannot be identified "
                     "alone: trust cannot be earned")
            return None
        evs.append(SegmentEvidence(float(h[0][0]), float(h[0][-1]), own=r, used=True))
    with np.errstate(all="ignore"):
        jf, _ = _fit_with_evidence([_problem(h, hold) for h in halves], evs, max_delay,
                                   select=False)
    if jf is None or not all(e.agrees for e in evs) or any(
            not e.validation_fit_percent >= e.joint_fit_percent - VALIDATION_MARGIN
            for e in evs):
        v = ", ".join(f"{e.validation_fit_percent:.0f} %" for e in evs)
        res.warn("one excitation segment only, and its halves disagree or do not predict "
                 f"each other (predicted at {v}; max |z| "
                 f"{max(e.z for e in evs):.1f})")
    res.validation_fit_percent = float(np.mean([e.validation_fit_percent for e in evs]))
    return [(e.own.T, e.own.zeta, e.own.k) for e in evs]




def _problem(w: Window, hold: str) -> tuple[Problem, np.ndarray, float, float]:
    """The segment's Problem on mean-removed signals, its time axis and the means (u0, y0)."""
    t, u, y = w
    u0, y0 = float(np.mean(u)), float(np.mean(y))
    dt = float(np.median(np.diff(t)))
    return Problem(u - u0, y - y0, 0, u.size, dt, hold), t, u0, y0


def _joint(probs: list[Problem], start: list[Fit], delay0: float, dmax: float,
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


def _start(probs: list[Problem], evs: list[SegmentEvidence]) -> tuple[list[Fit], float]:
    """Starting iterate: the median of the segments' own estimates, each segment's trim and
    initial state by least squares under it."""
    T, z, k, d = (float(np.median([getattr(e.own, a) for e in evs]))
                  for a in ("T", "zeta", "k", "delay"))
    return [Fit(nuisance_fit(p, T, z, k, d)[0], 0.0, d) for p in probs], d


def _sane(jf: JointFit, evs: list[SegmentEvidence], probs: list[Problem] | None = None) -> bool:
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


def _fit_with_evidence(data: list, evs: list[SegmentEvidence], max_delay: float | None,
                       select: bool = True) -> tuple[JointFit | None, list[JointFit]]:
    """The joint fit of all `data` segments and, with two or more, each leave-one-out fit
    (from the joint solution, with its noise model), filling in the segments' evidence.
    select: let the filter-error model replace the RIVC fit when it wins (fem_select; not
    for a lone segment's halves, whose check only needs RIVC: it would double the cost)."""
    probs = [p for p, *_ in data]
    dmax = min(default_max_delay(p, max_delay) for p in probs)
    start, d0 = _start(probs, evs)
    jf = _joint(probs, start, d0, dmax)
    if select:
        jf = choose(probs, jf, dmax)
    if not _sane(jf, evs, probs):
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
    parts: dict = {"model": dict(model), "S": len(loo)}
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
    nu0 = model_dof(_noise_name(jf))
    half = {a: pooled_half(model[a], None if evidence is None else evidence[a], dof, nu0)
            for a in PARAMS}
    parts.update(evidence_sd=evidence, evidence_dof=dof, model_dof=nu0, half=dict(half))
    cis = {a: (est[a] - half[a], est[a] + half[a]) for a in PARAMS}
    dv = jf.extra.get("delay_var", var["delay"])
    cis["delay"] = ((delay - Z95 * math.sqrt(dv), delay + Z95 * math.sqrt(dv))
                    if math.isfinite(dv) and dv >= 0 else (math.nan, math.nan))
    return cis, notes, parts


def _result(data: list, jf: JointFit, loo: list[JointFit], evs: list[SegmentEvidence],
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
        noise_model=_noise_name(jf))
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




def _noise_name(jf: JointFit) -> str:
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
