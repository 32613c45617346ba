"""The payload-drop figure (matplotlib, Agg backend, PNG): per channel, the streaming estimate
of T over time (mavid.online.batch_track, 95 % band) with the drop marked and the batch
pre/post T as lines, and beside it the measured response with the pre and post model fits."""

from __future__ import annotations

import io
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from mavid.channels import Channel  # noqa: E402
from mavid.console import num  # noqa: E402
from mavid.drop import DropAnalysis  # noqa: E402
from mavid.errors import ChannelError  # noqa: E402
from mavid.identify import Identification  # noqa: E402
from mavid.online import batch_track  # noqa: E402


def drop_figure(analysis: DropAnalysis, channels: dict[str, Channel | ChannelError],
                bandwidths: dict[str, float] | None = None):
    """One row per channel with both pre and post estimates."""
    rows = [s for s in analysis.channels if s.ok and isinstance(channels.get(s.name), Channel)]
    n = max(len(rows), 1)
    # constrained layout keeps the suptitle clear of the first row (tight_layout does not)
    fig, axes = plt.subplots(n, 2, figsize=(13, 2.6 * n + 0.8), squeeze=False,
                             gridspec_kw={"width_ratios": [3, 2]}, layout="constrained")
    fig.suptitle(f"payload drop at {analysis.t:.2f} s ({analysis.source})", fontsize=11)
    if not rows:
        axes[0, 0].text(0.5, 0.5, "no channel identified on both sides", ha="center")
        for ax in axes[0]:
            ax.set_axis_off()
    for (ax_t, ax_f), s in zip(axes, rows, strict=False):
        ch = channels[s.name]
        pre, post = s.pre, s.post
        assert isinstance(pre, Identification) and isinstance(post, Identification)
        # Bandwidth near 0.5/T and the batch delay: the online least squares' sweet spot.
        lam = (bandwidths or {}).get(s.name, 0.5 / pre.T)
        tr = batch_track(ch.t, ch.u, ch.y, every=0.2, bandwidth=lam,
                         delay=max(pre.delay, 0.0) if np.isfinite(pre.delay) else 0.0,
                         noise_var=pre.residual_rms**2 if np.isfinite(pre.residual_rms)
                         else 0.0)
        ok = tr.valid & np.isfinite(tr.T)
        ax_t.fill_between(tr.t, np.where(ok, tr.T_lo, np.nan), np.where(ok, tr.T_hi, np.nan),
                          color="tab:blue", alpha=0.2, lw=0)
        # no legend entry for a track that has no point to draw
        ax_t.plot(tr.t, np.where(ok, tr.T, np.nan), color="tab:blue", lw=1,
                  label="online T" if ok.any() else "_nolegend_")
        for r, c, lab in ((pre, "tab:green", "batch before"), (post, "tab:red", "batch after")):
            ax_t.hlines(r.T, r.t_start, r.t_end, color=c, lw=2, label=f"{lab} {num(r.T)} s")
        ax_t.axvline(analysis.t, color="k", ls="--", lw=1, label="drop")
        ax_t.axvspan(*analysis.excluded, color="0.85", lw=0)
        ax_t.set_ylim(*t_limits(pre, post, tr.T[ok]))
        ax_t.set_ylabel(f"{s.name}\nT [s]")
        ax_t.legend(fontsize=7, loc="upper right", ncol=2)
        for r, c, lab in ((pre, "tab:green", "before"), (post, "tab:red", "after")):
            if r.t is None or not r.t.size:
                continue
            t0 = r.t[0]
            ax_f.plot(r.t - t0, r.y, color="0.5", lw=0.8)
            ax_f.plot(r.t - t0, r.y_model, color=c, lw=1, ls="--",
                      label=f"{lab}: fit {r.fit_percent:.0f} %")
        ax_f.set_ylabel(ch.y_unit)
        ax_f.legend(fontsize=7, loc="upper right")
    axes[-1, 0].set_xlabel("time since log start [s]")
    axes[-1, 1].set_xlabel("time in the fitted window [s]")
    return fig


def t_limits(pre: Identification, post: Identification, track: np.ndarray
             ) -> tuple[float, float]:
    """y-limits of a T panel [s]: the batch estimates and intervals with room around them and
    most of the online track (its 5-95 % range, at most 3x the batch values), never below 0."""
    ends = [v for v in (*pre.T_ci, *post.T_ci, pre.T, post.T) if np.isfinite(v)]
    lo, hi = min(ends), max(ends)
    if track.size:
        q_lo, q_hi = np.percentile(track, [5, 95])
        lo, hi = min(lo, max(q_lo, 0.0)), max(hi, min(q_hi, 3.0 * hi))
    span = max(hi - lo, 0.05 * hi)
    return max(lo - 0.5 * span, 0.0), hi + 0.5 * span


def save_drop_plot(analysis: DropAnalysis, channels: dict[str, Channel | ChannelError],
                   path: str | Path | io.BytesIO) -> None:
    fig = drop_figure(analysis, channels)
    try:
        fig.savefig(path, dpi=90)
    finally:
        plt.close(fig)


def drop_png(analysis: DropAnalysis, channels: dict[str, Channel | ChannelError]) -> bytes:
    """The figure as PNG bytes (for the HTML report)."""
    buf = io.BytesIO()
    save_drop_plot(analysis, channels, buf)
    return buf.getvalue()
