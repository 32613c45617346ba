"""95 % intervals of a segmented fit: the model covariance pooled with the segments' evidence.

Two estimates of each parameter's variance are at hand. The model covariance (SRIVC/RIVC,
inflated for coloured residuals) is precise but rests on the noise model: in gusty air it
is too narrow (the disturbance is slow, few independent samples per segment, and the
fitted model absorbs part of it). The segments' evidence is model-free but, with two or
three segments, has one or two degrees of freedom: taking the wider of the two (the rule
before) made calm intervals cover 99 % where the model alone covers 92-95 %.

So they are pooled as a conjugate (scaled inverse-chi^2) prior and a sample variance are:
the model variance counts as nu0 degrees of freedom (MODEL_DOF when the noise had to be
modelled, WHITE_DOF when the residual was white), the evidence as its own,

    var = (nu0 * var_model + dof * var_evidence) / (nu0 + dof),
    half = t_{0.975, nu0 + dof} * sqrt(var),

never narrower than the model covariance's own 1.96 sigma; and where the evidence
contradicts the model variance (F test, var_evidence / var_model above its upper
CONTRADICT_ALPHA point on (dof, nu0) degrees of freedom: the model's covariance is wrong
here, e.g. a lone segment whose halves disagree in calm air), never narrower than the
evidence's own 1.96 sigma either. The evidence is, with two or more segments, the wider of
the segment jackknife's variance and the segments' scatter around the joint estimate (the
Particle Data Group's scale factor, in units of the model variance); for a lone segment,
its two halves fitted apart, weighed by their own intervals like the segments (scale factor
x the model's, one degree of freedom; (theta_1 - theta_2)^2 / 4, the jackknife of two equal
halves, when a half has no interval); with no evidence at all, the model alone with Student t at nu0
degrees of freedom (x1.31 at 5).
"""

from __future__ import annotations

import math

from scipy import stats

from mavid.identify.covariance import Z95

PARAMS = ("T", "zeta", "k")
# What the model covariance is worth, in degrees of freedom of segment evidence, when the
# noise had to be modelled (an AR model: coloured residuals, slow disturbances, few
# independent samples) and when the residual was white (the covariance's assumptions hold:
# in calm air the model alone covers 92-96 %). Calibrated on `mavid bench wind --seed 1/2`
# and `mavid bench gusts --seed 5/6` (not the benchmarks' seed 0).
MODEL_DOF = 5
WHITE_DOF = 30
# ... and when the filter-error model (disturbance at the plant input) was chosen: its
# innovations are white when the model holds, so its covariance is worth what a white
# residual's is (at 5, as for an AR model, its fits covered 99 % on bench wind --seed 7:
# light T, severe T and zeta; at 30, 91-98 % in every cell, no fit > 15 % off trusted).
FEM_DOF = WHITE_DOF
# Level of the F test by which the segments' evidence overrules the model variance.
CONTRADICT_ALPHA = 0.05


def model_dof(noise_model: str) -> int:
    """MODEL_DOF for a fit with an AR noise model, FEM_DOF for a filter-error fit,
    WHITE_DOF for a white residual."""
    if noise_model == "white":
        return WHITE_DOF
    return FEM_DOF if "filter-error" in noise_model else MODEL_DOF


def pooled_half(model_half: float, evidence_sd: float | None, dof: int,
                prior_dof: int = MODEL_DOF) -> float:
    """95 % half-width [parameter units] of the model covariance's (`model_half`, 1.96
    sigma, worth `prior_dof` degrees of freedom) pooled with evidence of standard deviation
    `evidence_sd` on `dof` degrees of freedom (none: dof 0 or a non-finite sd)."""
    m = model_half / Z95
    if not math.isfinite(m):
        return math.nan
    if evidence_sd is None or not math.isfinite(evidence_sd) or dof <= 0:
        dof, e2 = 0, 0.0
    else:
        e2 = evidence_sd * evidence_sd
    var = (prior_dof * m * m + dof * e2) / (prior_dof + dof)
    half = max(model_half, float(stats.t.isf(0.025, prior_dof + dof)) * math.sqrt(var))
    if dof > 0 and e2 > m * m * float(stats.f.isf(CONTRADICT_ALPHA, dof, prior_dof)):
        half = max(half, Z95 * math.sqrt(e2))
    return half


def scatter_sd(est: dict[str, float], owns: list, model_sd: dict[str, float]
               ) -> tuple[dict[str, float], dict[str, float]]:
    """Per parameter the Particle Data Group's scale factor sqrt(chi^2 / (n - 1)) of the
    segments' own estimates (`owns`: Identifications) around the joint one `est`, each
    weighed by its own interval (>= 1; 1 with fewer than two usable segments), and the
    standard deviation it implies: scale x the model's."""
    scale = {}
    for a in PARAMS:
        chi2, n = 0.0, 0
        for r in owns:
            lo, hi = getattr(r, f"{a}_ci")
            v = ((hi - lo) / (2 * Z95)) ** 2
            if math.isfinite(v) and v > 0:
                chi2 += (getattr(r, a) - est[a]) ** 2 / v
                n += 1
        scale[a] = max(1.0, math.sqrt(chi2 / (n - 1))) if n > 1 else 1.0
    return scale, {a: scale[a] * model_sd[a] for a in PARAMS}


def halves_sd(halves: list[tuple[float, float, float]],
              around: tuple[float, float, float] | None = None,
              owns: list | None = None, model_sd: dict[str, float] | None = None
              ) -> dict[str, float]:
    """The standard deviation of a whole segment's estimate that its two halves' estimates
    (T, zeta, k each) imply.

    With the halves' own fits (`owns`, Identifications) and the whole's model standard
    deviations (`model_sd`), the halves are weighed by their own intervals, as the segments
    are: a half that holds less information (a sweep's slow first half, a step's tail) is
    not taken as equal to the other, whose equal-halves formula made a lone chirp's calm
    intervals up to 19x its Cramer-Rao bound (mavid.bench.wind_bound). The halves' variances
    give only their shares: they are scaled so that together they hold the whole's model
    information (the halves are RIVC fits, whose variance in slow gusts is too small while
    the whole's may be a filter-error fit's), and the evidence is the scale factor
    sqrt(chi^2) (>= 1) of their scatter around `around` (else their weighted mean) times
    the model's sd. Without them, |theta_1 - theta_2| / 2, or with `around` (the whole
    segment's estimate) their rms scatter about it, sqrt(((theta_1 - c)^2 + (theta_2 -
    c)^2) / 2): the same where the estimate is the halves' mean, wider where it lies off
    them; for halves of equal information the weighed form is these, never below the
    model's sd."""
    (a1, a2) = halves
    if owns is not None and model_sd is not None:
        out = {}
        for i, a in enumerate(PARAMS):
            v = [((getattr(r, f"{a}_ci")[1] - getattr(r, f"{a}_ci")[0]) / (2 * Z95)) ** 2
                 for r in owns]
            if not all(math.isfinite(x) and x > 0 for x in v) or not math.isfinite(
                    model_sd[a]):
                return halves_sd(halves, around)
            info = 1 / v[0] + 1 / v[1]
            c = around[i] if around is not None else (a1[i] / v[0] + a2[i] / v[1]) / info
            v = [x * info * model_sd[a] ** 2 for x in v]  # 1/v1 + 1/v2 = 1/model var
            chi2 = (a1[i] - c) ** 2 / v[0] + (a2[i] - c) ** 2 / v[1]
            out[a] = max(1.0, math.sqrt(chi2)) * model_sd[a]
        return out
    if around is None:
        return {a: abs(x - y) / 2 for a, x, y in zip(PARAMS, a1, a2, strict=True)}
    return {a: math.sqrt(((x - c) ** 2 + (y - c) ** 2) / 2)
            for a, x, y, c in zip(PARAMS, a1, a2, around, strict=True)}
