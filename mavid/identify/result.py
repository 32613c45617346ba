"""The result of an identification: parameters, 95 % intervals, fit quality, warnings."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from mavid.jsonsafe import finite_or_none
from mavid.model import SecondOrder

Interval = tuple[float, float]
NAN_CI: Interval = (math.nan, math.nan)

# Below this NRMSE fit the model explains too little of the response to be trusted.
MIN_FIT_PERCENT = 60.0
#: Kinds of untrustworthy reasons (Identification.reason_codes).
REASON_LOW_FIT = "low_fit"  # fit % below MIN_FIT_PERCENT
REASON_IMPRECISE = "imprecise"  # an interval too wide for the trust bar (mavid.identify.trust)
REASON_UNCONVERGED = "unconverged"  # the SRIVC iterations stopped before converging
REASON_UNRESOLVED = "unresolved"  # T shorter than two samples (mavid.identify.outcome)
REASON_OTHER = "other"


@dataclass
class Identification:
    """T [s], zeta [-], k [output/input], delay [s], bias [output units] with 95 % CIs.

    fit_percent is MATLAB compare's NRMSE fit 100 (1 - |y - y_hat| / |y - mean(y)|) of the
    re-simulated model over the analysis interval [t_start, t_end] (s); residual_rms is in output
    units. `trustworthy` is False when any warning says the numbers should not be relied on.
    """

    T: float
    zeta: float
    k: float
    delay: float
    bias: float
    T_ci: Interval
    zeta_ci: Interval
    k_ci: Interval
    delay_ci: Interval
    fit_percent: float
    residual_rms: float
    n_samples: int
    method: str
    t_start: float
    t_end: float
    warnings: list[str] = field(default_factory=list)
    trustworthy: bool = True
    # "rest": the window starts in equilibrium (selected by a score test, two fewer
    # parameters); "estimated": the initial state was fitted; "none": not modelled (paper)
    initial_state: str = "estimated"
    # "white", or "AR(p)": the residual was coloured and RIVC prefiltered by its AR model
    noise_model: str = "white"
    # Multi-segment fits: the leave-one-segment-out prediction NRMSE fit (%, nan with one
    # segment) and each segment's own fit and evidence (mavid.identify.segmented)
    validation_fit_percent: float = math.nan
    segments: list[dict] | None = None
    # How the intervals were made (model and jackknife half-widths), for benchmarks
    interval_parts: dict | None = field(default=None, repr=False)
    # parameters held at a set value, not estimated (paper: k = 1, no delay, no bias); their
    # intervals are that value and say nothing about the fit
    fixed: tuple[str, ...] = ()
    # untrustworthy only because an interval is too wide to vouch for every parameter
    # (mavid.identify.trust): the intervals still support what they exclude (a drop's shift)
    imprecise_only: bool = False
    # the untrustworthy warnings (each a reason `trustworthy` is False), and beside each its
    # kind for code that reads them (REASON_* below), so no caller parses the wording
    reasons: list[str] = field(default_factory=list)
    reason_codes: list[str] = field(default_factory=list)
    # T below what the samples resolve (mavid.resolution): its 95 % upper bound [s]; T and
    # zeta are then not reported, and these parameters are trusted on their own evidence
    T_upper: float | None = None
    trusted_parameters: tuple[str, ...] = ()
    # Not serialised: the model response over the interval, for plots.
    t: np.ndarray | None = field(default=None, repr=False)
    y: np.ndarray | None = field(default=None, repr=False)
    y_model: np.ndarray | None = field(default=None, repr=False)
    u: np.ndarray | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        # dataclasses.replace passes the lists on: a copy must not warn into its original
        self.warnings, self.reasons = list(self.warnings), list(self.reasons)
        self.reason_codes = list(self.reason_codes)

    @property
    def model(self) -> SecondOrder:
        return SecondOrder(self.T, max(self.zeta, 0.0), self.k, max(self.delay, 0.0), self.bias)

    def warn(self, message: str, untrustworthy: bool = True, *, imprecise: bool = False,
             code: str = "") -> None:
        """Add a warning; untrustworthy ones clear `trustworthy` (imprecise=True: the reason
        is only an interval too wide for the trust bar, see `imprecise_only`). code: the
        reason's kind (REASON_*; default REASON_IMPRECISE when imprecise, else REASON_OTHER)."""
        self.warnings.append(message)
        if untrustworthy:
            self.reasons.append(message)
            self.reason_codes.append(code or (REASON_IMPRECISE if imprecise else REASON_OTHER))
            self.imprecise_only = imprecise and (self.trustworthy or self.imprecise_only)
            self.trustworthy = False

    @property
    def intervals_usable(self) -> bool:
        """Trustworthy, or untrusted only for an interval too wide for the trust bar: its
        intervals may back a claim they support (a significant shift)."""
        return self.trustworthy or self.imprecise_only

    def to_dict(self) -> dict:
        """JSON-ready dictionary (NaN becomes None)."""

        f = finite_or_none

        def ci(c: Interval) -> list[float | None]:
            return [f(c[0]), f(c[1])]

        bounded = self.T_upper is not None  # never a T the samples do not resolve
        return {
            "method": self.method,
            "T": None if bounded else f(self.T),
            "T_upper": f(self.T_upper) if bounded else None,
            "zeta": None if bounded else f(self.zeta),
            "k": f(self.k),
            "delay": f(self.delay),
            "bias": f(self.bias),
            "fit_percent": f(self.fit_percent),
            "residual_rms": f(self.residual_rms),
            "T_ci": [0.0, f(self.T_upper)] if bounded else ci(self.T_ci),
            "zeta_ci": [None, None] if bounded else ci(self.zeta_ci),
            "k_ci": ci(self.k_ci),
            "delay_ci": ci(self.delay_ci),
            "n_samples": int(self.n_samples),
            "t_start": f(self.t_start),
            "t_end": f(self.t_end),
            "initial_state": self.initial_state,
            "noise_model": self.noise_model,
            "validation_fit_percent": f(self.validation_fit_percent),
            "fixed": list(self.fixed),
            "trustworthy": bool(self.trustworthy),
            "trusted_parameters": ([a for a in ("T", "zeta", "k", "delay") if a not in self.fixed]
                                   if self.trustworthy else list(self.trusted_parameters)),
            "warnings": list(self.warnings),
            **({"segment_fits": [{k: ci(v) if k.endswith("_ci") else
                                  (f(v) if isinstance(v, float) else v)
                                  for k, v in s.items()} for s in self.segments]}
               if self.segments is not None else {}),
        }


def nrmse_fit(y: np.ndarray, y_hat: np.ndarray) -> float:
    """MATLAB compare's fit in %: 100 (1 - ||y - y_hat|| / ||y - mean(y)||)."""
    den = float(np.linalg.norm(y - np.mean(y)))
    if den == 0.0:
        return math.nan
    return 100.0 * (1.0 - float(np.linalg.norm(y - y_hat)) / den)
