"""The precision bar of trust: a lone segment in coloured noise must vouch with a margin."""

from dataclasses import replace

import numpy as np

from mavid.identify import identify
from mavid.identify.trust import (
    LONE_COLOURED_HALF_WIDTH,
    TRUST_HALF_WIDTH,
    precision_check,
    trust_half_width,
)
from mavid.model import response


def _fit():
    dt = 0.02
    t = np.arange(0, 20, dt)
    u = np.where((t % 8) < 4, 0.3, -0.2)
    y = response(0.3, 0.6, 1.2, 0.04, 0.0, u, dt)
    y = y + 0.002 * np.random.default_rng(0).standard_normal(t.size)
    return identify(t, u, y)


def _with_half(r, rel: float, noise: str, segments_left_out: int):
    """r with every interval +-rel of its estimate, fitted with `noise`, S segments."""
    ci = {f"{a}_ci": (getattr(r, a) * (1 - rel), getattr(r, a) * (1 + rel))
          for a in ("T", "zeta", "k")}
    return replace(r, **ci, noise_model=noise, warnings=[], reasons=[], reason_codes=[],
                   trustworthy=True, imprecise_only=False,
                   interval_parts={"model": {}, "S": segments_left_out})


def test_the_bar_is_tighter_only_for_a_lone_segment_in_coloured_noise():
    r = _fit()
    assert r.trustworthy
    rel = 0.115  # inside the general bar (13 %), outside the lone coloured one (9.1 %)
    cases = {("AR(3)", 0): False, ("input disturbance (filter-error)", 0): False,
             ("white", 0): True, ("AR(3)", 2): True}
    for (noise, s), trusted in cases.items():
        res = _with_half(r, rel, noise, s)
        want = LONE_COLOURED_HALF_WIDTH if not trusted else TRUST_HALF_WIDTH
        assert trust_half_width(res) == want
        precision_check(res)
        assert res.trustworthy is trusted, (noise, s)
        if not trusted:
            assert res.imprecise_only  # its intervals may still back a significant shift
            assert any("coloured noise" in w for w in res.warnings)


def test_a_precise_lone_fit_in_coloured_noise_stays_trusted():
    res = _with_half(_fit(), 0.05, "AR(3)", 0)
    precision_check(res)
    assert res.trustworthy


def test_lone_white_fits_lose_trust_only_in_gusty_air():
    from mavid.identify.trust import WHITE_IN_GUSTS, distrust_white_lone_in_gusts

    r = _fit()

    def flight():
        return (_with_half(r, 0.02, "white", 0), _with_half(r, 0.02, "white", 2),
                _with_half(r, 0.02, "AR(3)", 0))

    def fem():
        return _with_half(r, 0.02, "input disturbance (filter-error)", 2)

    lone_white, multi_white, lone_ar = flight()
    assert distrust_white_lone_in_gusts([lone_white, multi_white, lone_ar, "an error"]) == 0
    assert lone_white.trustworthy  # calm air: nothing needed the disturbance model
    # one filter-error fit among four is no turbulence (a side fit across a change can pick it)
    assert distrust_white_lone_in_gusts([fem(), *flight()]) == 0
    lone_white, multi_white, lone_ar = flight()
    gusts = [fem(), fem(), fem()]
    assert distrust_white_lone_in_gusts([*gusts, lone_white, multi_white, lone_ar]) == 1
    assert not lone_white.trustworthy and WHITE_IN_GUSTS in lone_white.warnings
    assert not lone_white.imprecise_only  # a possible bias, not a wide interval
    assert multi_white.trustworthy and lone_ar.trustworthy
    assert all(f.trustworthy for f in gusts)
    assert distrust_white_lone_in_gusts([*gusts, lone_white]) == 0  # marked once


def test_a_lone_white_fit_15_percent_off_in_light_gusts_is_not_trusted(tmp_path):
    """bench wind --seed 3, light, flight 15: vy before the drop, one segment of reference
    steps flown closed loop at 10 Hz, residual white, zeta 15 % and k 9 % off at +-2-7 %."""
    from mavid.bench.wind import fly, plan_flight

    rows = fly(plan_flight("light", 15, 3, 180.0), str(tmp_path))["rows"]
    vy = next(r for r in rows if (r["channel"], r["side"]) == ("vy", "pre"))
    assert vy["max_err"] > 0.15 and vy["noise_model"] == "white"
    assert not vy["trustworthy"]
    assert any("filter-error" in (r["noise_model"] or "") for r in rows)
    for r in rows:
        parts = r["interval_parts"] or {}
        if r["noise_model"] == "white" and parts.get("S") == 0:
            assert not r["trustworthy"], (r["channel"], r["side"])
