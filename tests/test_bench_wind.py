"""`mavid bench wind`: flight plans vary what they should, fits are scored against the right
truth (units, signs, before/after a drop), and the summary counts what the issue asks."""

from __future__ import annotations

import math

import pytest

from mavid.bench.wind import fly, meets, plan_flight, scenario_for, score, summarise


def test_plans_vary_and_rebuild_the_scenario():
    plans = [plan_flight("moderate", i, 0, 120.0) for i in range(6)]
    assert len({p["seed"] for p in plans}) == 6
    assert {tuple(p["manoeuvres"]) for p in plans} == {("steps",), ("chirp",),
                                                       ("steps", "chirp")}
    assert [p["drop_time"] is not None for p in plans] == [False, True] * 3
    assert plan_flight("moderate", 3, 0, 120.0) == plans[3]  # deterministic
    sc = scenario_for(plans[1])
    assert sc.wind is not None and sc.wind.turbulence == "moderate"
    assert sc.channels["roll"].delay == plans[1]["channels"]["roll"]["delay"]
    assert sc.streams["RC_CHANNELS"] == sc.pilot.rate == plans[1]["rate_hz"]
    assert scenario_for(plan_flight("calm", 0, 0, 120.0)).wind is None


def _truth(drop: bool) -> dict:
    ch = {"roll": {"before": {"T": 0.25, "zeta": 0.5, "k": 0.5},
                   "after": {"T": 0.2, "zeta": 0.6, "k": 0.5}},
          "forward": {"before": {"T": 0.8, "zeta": 0.8, "k": -4.0},
                      "after": {"T": 0.7, "zeta": 0.9, "k": -5.0}}}
    return {"channels": ch, "drop": {"time": 60.0 if drop else None}}


def _fit(T, zeta, k, width=0.05, trusted=True):
    return {"T": T, "zeta": zeta, "k": k, "trustworthy": trusted,
            "T_ci": [T * (1 - width), T * (1 + width)],
            "zeta_ci": [zeta * (1 - width), zeta * (1 + width)],
            "k_ci": [k * (1 - width), k * (1 + width)]}


def test_scoring_uses_units_signs_and_the_drop_sides():
    plan = {"level": "calm", "index": 0, "manoeuvres": ["steps"]}
    deg = 0.5 * 180 / math.pi
    report = {"channels": [dict(_fit(0.25, 0.5, deg), name="roll"),
                           dict(_fit(0.8, 0.8, 4.0), name="vx"),  # forward stick: +k
                           {"name": "yaw_rate", "error": "not identifiable"}], "drop": None}
    rows = score(report, _truth(False), plan)
    assert [(r["channel"], r["side"]) for r in rows] == [("roll", "whole"), ("vx", "whole")]
    assert all(r["max_err"] == pytest.approx(0.0, abs=1e-12) for r in rows)
    assert all(r["T_covered"] and r["k_covered"] for r in rows)
    drop = {"channels": [{"name": "roll", "pre": _fit(0.25, 0.5, deg),
                          "post": _fit(0.25, 0.5, deg)}]}  # post fit = before truth: wrong
    rows = score({"channels": [], "drop": drop}, _truth(True), plan)
    pre, post = rows
    assert pre["side"] == "pre" and pre["max_err"] < 1e-12
    assert post["T_err"] == pytest.approx(0.25) and not post["T_covered"]
    s = summarise(rows, [1.0])
    assert s["fits"] == 2 and s["bad"] == 1 and s["bad_trusted"] == 1
    assert s["T_coverage_pct"] == 50.0
    assert s["trusted_T_median_pct"] == pytest.approx(12.5)  # both trusted: 0 and 25 %
    assert s["trusted_T_max_pct"] == pytest.approx(25.0)
    assert any("trusted" in m for m in meets("calm", s))


def test_one_calm_flight_end_to_end(tmp_path):
    res = fly(plan_flight("calm", 0, 0, 120.0), str(tmp_path))
    rows = {r["channel"]: r for r in res["rows"]}
    assert {"roll", "pitch"} <= set(rows)
    assert rows["roll"]["side"] == "whole"
    assert rows["roll"]["T_err"] < 0.05 and rows["pitch"]["T_err"] < 0.05
    assert not list(tmp_path.iterdir())  # logs removed unless kept
    # every fit has its Cramer-Rao bound, and in calm air the errors are of its size
    assert "bound_error" not in res
    for r in res["rows"]:
        assert all(0 < r[f"{p}_bound"] < 0.2 for p in ("T", "zeta", "k"))
    assert rows["roll"]["T_err"] < 5 * rows["roll"]["T_bound"]
    s = summarise(res["rows"], [res["seconds"]])
    assert 0 < s["T_bound_median_pct"] <= s["T_bound_max_pct"]


def test_turbulence_lowers_the_information_a_flight_holds(tmp_path):
    calm = fly(plan_flight("calm", 0, 0, 60.0), str(tmp_path))
    gusty = fly(dict(plan_flight("calm", 0, 0, 60.0), level="moderate"), str(tmp_path))
    assert "bound_error" not in gusty
    b0 = {(r["channel"], r["side"]): r["k_bound"] for r in calm["rows"]}
    b1 = {(r["channel"], r["side"]): r["k_bound"] for r in gusty["rows"]}
    both = set(b0) & set(b1)
    assert len(both) >= 3
    assert all(b1[c] > 1.5 * b0[c] for c in both)
