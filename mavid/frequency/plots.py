"""Bode figures: measured gain and phase with their 95 % bounds, coherence, and the models.

One column per channel (PER_ROW columns, then a new block); rows gain [dB], phase [deg],
coherence [-]. Each entry of a column is
(label, FrequencyResponse or None, SecondOrder model or None); the measured points are drawn
solid over the coherent band and faint elsewhere, the model as a line (sampled at the log's
dt, as `check.model_response`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mavid.frequency.check import model_response
from mavid.frequency.welch import FrequencyResponse

COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red")
PER_ROW = 3


def _db(x: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore"):
        return 20 * np.log10(np.maximum(x, 1e-300))


def bode_column(axes, entries, title: str) -> None:
    """Draw one channel's entries into axes = (gain, phase, coherence)."""
    ag, ap, ac = axes
    # a model without its own measurement is drawn as sampled at the column's log rate
    ref = next((fr for _, fr, _ in entries if fr is not None), None)
    for n, (label, fr, model) in enumerate(entries):
        c = COLOURS[n % len(COLOURS)]
        if fr is not None:
            _measured(ag, ap, ac, fr, label, c)
        if model is not None:
            f = _model_grid(fr or ref)
            dt = (fr or ref).dt if (fr or ref) is not None else None
            W = model_response(model, f, dt)
            ph = np.degrees(np.unwrap(np.angle(W)))
            ag.semilogx(f, _db(np.abs(W)), color=c, lw=1.6,
                        label=f"{label} model".strip())
            ap.semilogx(f, ph - 360 * np.round(ph[0] / 360), color=c, lw=1.6)
    ag.set_title(title, fontsize=9)
    ag.set_ylabel("gain [dB]")
    ap.set_ylabel("phase [deg]")
    ac.set_ylabel("coherence")
    ac.set_xlabel("frequency [Hz]")
    ac.set_ylim(0, 1.05)
    from matplotlib.ticker import NullFormatter

    lo = min(a.get_xlim()[0] for a in axes)
    hi = max(a.get_xlim()[1] for a in axes)
    for a in axes:
        a.set_xscale("log")
        a.set_xlim(lo, hi)
        a.xaxis.set_minor_formatter(NullFormatter())
        a.grid(True, which="both", alpha=0.3)
    ag.legend(fontsize=7, loc="lower left")


def _model_grid(fr: FrequencyResponse | None) -> np.ndarray:
    if fr is None:
        return np.logspace(-2, 1, 200)
    band = fr.band_hz or (float(fr.f[1]), float(fr.f[-1]))
    return np.logspace(np.log10(band[0] / 2), np.log10(min(band[1] * 2, fr.f[-1])), 200)


def _measured(ag, ap, ac, fr: FrequencyResponse, label: str, c: str) -> None:
    m = fr.excited & (fr.f > 0)
    coh = fr.coherent
    f = fr.f
    ph = fr.phase_deg
    hw = fr.phase_halfwidth_deg
    ag.semilogx(f[m], _db(fr.mag[m]), ".", color=c, alpha=0.25, ms=3)
    ag.semilogx(f[coh], _db(fr.mag[coh]), "o", color=c, ms=3,
                label=f"{label} measured".strip())
    ag.fill_between(f[coh], _db(fr.mag_lo[coh]), _db(fr.mag_hi[coh]), color=c, alpha=0.2,
                    lw=0)
    ap.semilogx(f[coh], ph[coh], "o", color=c, ms=3)
    ap.fill_between(f[coh], ph[coh] - hw[coh], ph[coh] + hw[coh], color=c, alpha=0.2, lw=0)
    ac.semilogx(f[m], fr.coherence[m], "-", color=c, lw=1)
    ac.axhline(fr.coherence_min, color="grey", ls=":", lw=0.8)


def response_figure(columns: list[tuple[str, list]], suptitle: str = ""):
    """Figure with one Bode column per (title, entries)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = max(1, len(columns))
    ncol = min(n, PER_ROW)
    blocks = -(-n // PER_ROW)
    fig, axes = plt.subplots(3 * blocks, ncol, figsize=(4.2 * ncol, 7.0 * blocks),
                             squeeze=False, gridspec_kw={"height_ratios": [3, 2, 1.2] * blocks})
    for j, (title, entries) in enumerate(columns):
        b, c = divmod(j, PER_ROW)
        bode_column(axes[3 * b:3 * b + 3, c], entries, title)
    for j in range(n, blocks * ncol):
        b, c = divmod(j, PER_ROW)
        for a in axes[3 * b:3 * b + 3, c]:
            a.set_axis_off()
    if suptitle:
        fig.suptitle(suptitle, fontsize=10)
    fig.tight_layout()
    return fig


def save_response_figure(columns, path: str | Path, suptitle: str = "") -> Path:
    import matplotlib.pyplot as plt

    fig = response_figure(columns, suptitle)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)
