"""The `mavid analyze` figure: per channel, the stick u, the measured response y and the
identified model's response over the best segment (matplotlib, Agg backend, no display)."""

from __future__ import annotations

import io
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from mavid.analysis import AnalysisReport, ChannelResult  # noqa: E402
from mavid.console import num  # noqa: E402


def analysis_figure(report: AnalysisReport):
    """One row per channel: measured y (full channel in grey, best segment in blue), model y
    (orange, dashed), stick u on the right axis (red); identified segments shaded."""
    rows = [c for c in report.channels if c.channel is not None]
    n = max(len(rows), 1)
    # constrained layout keeps the suptitle clear of the first panel (tight_layout does not)
    fig, axes = plt.subplots(n, 1, figsize=(11, 2.6 * n + 0.6), squeeze=False,
                             layout="constrained")
    fig.suptitle(f"{Path(report.path).name} ({report.format}, {report.duration:.0f} s)",
                 fontsize=11)
    if not rows:
        axes[0, 0].text(0.5, 0.5, "no channel could be extracted", ha="center", va="center")
        axes[0, 0].set_axis_off()
    for ax, cr in zip(axes[:, 0], rows, strict=False):
        _channel_axes(ax, cr)
    axes[-1, 0].set_xlabel("time since log start [s]")
    return fig


def _channel_axes(ax, cr: ChannelResult) -> None:
    ch = cr.channel
    res = cr.result
    if res is not None and res.t is not None and res.t.size:
        pad = max(2.0, 0.25 * (res.t[-1] - res.t[0]))
        lo, hi = res.t[0] - pad, res.t[-1] + pad
    elif ch.segments:
        lo, hi = ch.segments[0][0] - 2.0, ch.segments[-1][1] + 2.0
    else:
        lo, hi = ch.t[0], ch.t[-1]
    m = (ch.t >= lo) & (ch.t <= hi)
    y = np.where(ch.valid, ch.y, np.nan)
    ax.plot(ch.t[m], y[m], color="0.6", lw=0.8, label="y measured")
    for seg, r in cr.segment_results:
        ax.axvspan(seg[0], seg[1], color="tab:green" if not isinstance(r, str) else "0.85",
                   alpha=0.12, lw=0)
    if res is not None and res.t is not None:
        ax.plot(res.t, res.y, color="tab:blue", lw=1.0, label="y (segment)")
        ax.plot(res.t, res.y_model, color="tab:orange", lw=1.3, ls="--", label="y model")
        tz = (f"T<{num(res.T_upper)} s" if res.T_upper is not None  # T not resolved
              else f"T={num(res.T)} s  ζ={num(res.zeta)}")
        title = (f"{cr.name}: {tz}  k={num(res.k)} "
                 f"{ch.y_unit}/stick  delay={res.delay:.3f} s  fit={res.fit_percent:.0f} %")
        if res.trusted_parameters and not res.trustworthy:
            title += f"  ({', '.join(res.trusted_parameters)} trusted)"
        elif not res.trustworthy:
            title += "  (untrustworthy)"
    else:
        title = f"{cr.name}: {cr.error or 'not identified'}"
        if len(title) > 120:
            title = title[:117] + "..."
    ax.set_title(title, fontsize=9, loc="left")
    ym = y[m][np.isfinite(y[m])]
    if ym.size:  # a diverging model must not squash the measurement
        lo_y, hi_y = float(ym.min()), float(ym.max())
        pad_y = 0.3 * max(hi_y - lo_y, 1e-6)
        ax.set_ylim(lo_y - pad_y, hi_y + pad_y)
    ax.set_ylabel(ch.y_unit or "y")
    ax.set_xlim(lo, hi)
    ax2 = ax.twinx()
    ax2.plot(ch.t[m], np.where(ch.valid, ch.u, np.nan)[m], color="tab:red", lw=0.7, alpha=0.8,
             label="u stick")
    ax2.set_ylabel("u", color="tab:red")
    ax2.set_ylim(-1.05, 1.05)
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, fontsize=7, loc="upper right")


def save_analysis_plot(report: AnalysisReport, path: str | Path | io.BytesIO) -> None:
    fig = analysis_figure(report)
    try:
        fig.savefig(path, dpi=90)  # BytesIO: PNG (savefig.format)
    finally:
        plt.close(fig)


def analysis_png(report: AnalysisReport) -> bytes:
    """The figure as PNG bytes (for the HTML report)."""
    buf = io.BytesIO()
    save_analysis_plot(report, buf)
    return buf.getvalue()
