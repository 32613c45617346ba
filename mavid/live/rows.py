"""A live channel's row: its online estimate with analyze's trust verdict and the reason
when it is not trusted or not identifiable (mavid.live.session.LiveSession.rows)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from mavid.identify.outcome import parameter_warnings
from mavid.modes.links import Link, plausibility
from mavid.online import NOT_IDENTIFIABLE

if TYPE_CHECKING:
    from mavid.live.session import ChannelState


def channel_row(st: ChannelState, stick: str | None, lk: Link) -> dict:
    """OnlineEstimate.to_dict() plus name, samples, stick source (`stick`), the mode's link
    `lk` (mode, expected_k) and the trust verdict: trustworthy, warnings, reason."""
    e = st.est.estimate()
    d = e.to_dict()
    d.update(name=st.name, samples=st.n, stick=stick,
             t=e.t if math.isfinite(e.t) else None)  # None: gated from its first sample
    dt = float(np.median(np.diff(st.t_last))) if st.t_last and len(st.t_last) > 1 \
        else math.nan
    d["warnings"] = warns = [] if e.state == NOT_IDENTIFIABLE else [
        w for w, bad, _ in parameter_warnings(e.T, e.zeta, e.k, e.T_ci, e.zeta_ci, e.k_ci,
                                              dt)
        if bad]
    d.update(mode=lk.mode, link=lk.kind, expected_k=lk.expected_k,
             expected_k_basis=lk.basis or None, gated=st.n_gated)
    if e.state != NOT_IDENTIFIABLE and (why := plausibility(e.k, lk.expected_k, lk)):
        warns.append(why)
    d["trustworthy"] = e.state != NOT_IDENTIFIABLE and not warns
    if st.link is None and not lk.is_link:
        d["reason"] = f"not a second-order link of its stick: {lk.reason}"
    elif warns:
        d["reason"] = "untrustworthy: " + "; ".join(warns)
    elif e.state == NOT_IDENTIFIABLE:
        d["reason"] = f"{d['stick'] or 'no stick'}: {d['reason']}"
        if e.n_eff < st.est.cfg.min_info:
            d["reason"] += (f" ({st.n_excited} of {st.n} samples excited, {e.n_eff:.0f} in "
                            f"memory, {st.est.cfg.min_info:.0f} needed)")
    if st.n_gated and not warns and not (st.link is None and not lk.is_link):
        d["reason"] = ((d["reason"] + "; ") if d.get("reason") else "") + (
            f"{st.n_gated} samples left out (on the ground, a takeoff, or a mode where the "
            "stick is not its link)")
    return d
