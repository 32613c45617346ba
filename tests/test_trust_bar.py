"""The precision bar of trust: an interval must keep the 15 % of a wrong fit beyond ~3 sd."""

from dataclasses import replace

import numpy as np

from mavid.identify import identify
from mavid.identify.trust import TRUST_HALF_WIDTH, precision_check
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


def test_one_bar_for_every_fit_that_keeps_15_percent_beyond_three_sd():
    r = _fit()
    assert r.trustworthy
    # at +-11.5 % (the former bar allowed 13 %) a calibrated interval leaves a 15 % error
    # at 2.6 sd: not trusted, whatever the noise model or the number of segments
    for noise in ("white", "AR(3)", "input disturbance (filter-error)"):
        for s in (0, 2, 4):
            res = _with_half(r, 0.115, noise, s)
            precision_check(res)
            assert not res.trustworthy, (noise, s)
            assert res.imprecise_only  # its intervals may still back a significant shift
            assert any("13% off it, above the 10% trust bar" in w for w in res.warnings)
            ok = _with_half(r, 0.085, noise, s)  # 15 % at 3.5 sd
            precision_check(ok)
            assert ok.trustworthy, (noise, s)
    # a calibrated interval at the bar: a fit more than 15 % off is a < 0.2 % event
    from scipy.stats import norm

    sd = TRUST_HALF_WIDTH / (1 + TRUST_HALF_WIDTH) / norm.ppf(0.975)
    assert 2 * norm.sf(0.15 / sd) < 0.002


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
    # about 15 % off: 14.95 % or just above, by the machine's floating-point rounding
    assert vy["max_err"] > 0.14 and vy["noise_model"] == "white"
    assert not vy["trustworthy"]
    assert any("filter-error" in (r["noise_model"] or "") for r in rows)
    for r in rows:
        parts = r["interval_parts"] or {}
        if r["noise_model"] == "white" and parts.get("S") == 0:
            assert not r["trustworthy"], (r["channel"], r["side"])
