"""`mavid compare A B` end to end on two SITL flights, and the retune numbers."""

from __future__ import annotations

import json

import pytest

import sitl
from mavid.cli import main
from mavid.retune import firmware_of, retune


def _shift(name: str, r: float, lo: float, hi: float, **kw) -> dict:
    d = {"name": name, "trustworthy": True, "significant": True,
         "physical": {"inertia_ratio": r, "inertia_ratio_ci": [lo, hi], "k_ratio": 1.0}}
    d.update(kw)
    return d


def test_retune_numbers_follow_from_ratios():
    params = {"ATC_RAT_RLL_P": 0.2, "ATC_ACCEL_R_MAX": 110000.0, "MOT_THST_HOVER": 0.4}
    shifts = [_shift("roll", 0.64, 0.6, 0.7), _shift("altitude", 0.8, 0.75, 0.85)]
    rt = retune(shifts, "ardupilot", params)
    by = {a.param: a for a in rt.advice}
    assert by["ATC_RAT_RLL_P"].factor == pytest.approx(0.64)
    assert by["ATC_RAT_RLL_P"].suggested == pytest.approx(0.128)
    assert by["ATC_RAT_RLL_D"].factor == pytest.approx(0.64)
    assert by["ATC_ACCEL_R_MAX"].factor == pytest.approx(1 / 0.64)
    assert by["ATC_ACCEL_R_MAX"].factor_ci == pytest.approx((1 / 0.7, 1 / 0.6))
    assert by["MOT_THST_HOVER"].suggested == pytest.approx(0.32)
    px4 = {a.param: a.factor for a in retune(shifts, "px4").advice}
    assert px4 == pytest.approx({"MC_ROLLRATE_K": 0.64, "MPC_THR_HOVER": 0.8})
    # an insignificant or untrustworthy shift gives no advice, and says why
    rt2 = retune([_shift("roll", 0.9, 0.7, 1.1, significant=False),
                  _shift("pitch", 0.8, 0.7, 0.9, trustworthy=False)], "ardupilot")
    assert rt2.advice == []
    assert any("not significant" in s for s in rt2.skipped)
    assert any("not trustworthy" in s for s in rt2.skipped)


def test_compare_cli_two_payloads(tmp_path, capsys):
    a, b = tmp_path / "light.tlog", tmp_path / "heavy.tlog"
    sitl.record("no-drop", seed=1, path=a, duration=90)
    tb = sitl.record("no-drop", seed=2, path=b, duration=90, payload_mass=0.8)
    ta = json.loads(sitl.truth_path(a).read_text())
    png = tmp_path / "cmp.png"
    assert main(["compare", str(a), str(b), "--channel", "roll", "--channel", "pitch",
                 "--json", "--plot", str(png)]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert png.stat().st_size > 10_000
    by = {c["name"]: c for c in doc["channels"]}
    for ch in ("roll", "pitch"):
        true_r = (tb["channels"][ch]["before"]["T"] / ta["channels"][ch]["before"]["T"]) ** 2
        lo, hi = by[ch]["physical"]["inertia_ratio_ci"]
        assert by[ch]["shift"]["T"] > 0.1  # the heavier payload slows the channel
        assert lo - 0.03 <= true_r <= hi + 0.03
        assert "delay" in by[ch] and by[ch]["delay"]["units"] == "s"
    assert doc["retune"]["firmware"] == "ardupilot"
    assert "nothing is written" in doc["retune"]["note"]
    # text mode: the table and the advice
    assert main(["compare", str(a), str(b), "--channel", "roll"]) == 0
    out = capsys.readouterr().out
    assert "roll" in out and "retune advice" in out


def test_compare_cli_bad_file(tmp_path, capsys):
    assert main(["compare", str(tmp_path / "nope.tlog"), str(tmp_path / "nope2.tlog")]) == 2
    assert "error" in capsys.readouterr().err


def test_firmware_of_params():
    class L:
        params = {"MC_ROLLRATE_P": 0.1}
        format = "tlog"
        messages: dict = {}

    assert firmware_of(L()) == "px4"


def test_detected_drop_before_after_and_retune_files(tmp_path):
    """A silent drop (detected, no event): both sides' responses, retune.json whose roll factor
    brackets the simulator's inertia ratio, the figures."""
    from mavid.analysis import analyze_log
    from mavid.frequency.outputs import write_outputs

    tlog = tmp_path / "silent.tlog"
    truth = sitl.record("silent-drop", seed=0, path=tlog)
    rep = analyze_log(tlog)
    assert rep.drop_analysis is not None and rep.drop_analysis.source == "detected"
    lines, files = write_outputs(rep, tmp_path)
    names = {f.name for f in files}
    assert {"frequency.json", "frequency.png", "retune.json", "drop_frequency.png"} <= names
    doc = json.loads((tmp_path / "retune.json").read_text())
    adv = {a["param"]: a for a in doc["retune"]["advice"]}
    ch = truth["channels"]["roll"]
    true_r = (ch["after"]["T"] / ch["before"]["T"]) ** 2
    lo, hi = adv["ATC_RAT_RLL_P"]["factor_ci"]
    assert lo - 0.02 <= true_r <= hi + 0.02
    assert adv["ATC_ACCEL_R_MAX"]["factor"] == pytest.approx(1 / adv["ATC_RAT_RLL_P"]["factor"])
    roll = [c for c in doc["channels"] if c["name"] == "roll"][0]
    assert roll["response_a"]["n_coherent"] > 5 and roll["response_b"]["n_coherent"] > 5
    assert any("ATC_RAT_RLL_P" in ln for ln in lines)


def test_html_report_has_frequency_and_retune_sections(tmp_path):
    tlog = tmp_path / "pd.tlog"
    sitl.record("payload-drop", seed=0, path=tlog)
    out = tmp_path / "r.html"
    assert main(["analyze", str(tlog), "--html", str(out)]) == 0
    text = out.read_text(encoding="utf-8")
    assert "Frequency response" in text and "what to retune" in text
    assert "ATC_RAT_RLL_P" in text and text.count("data:image/png;base64,") >= 3
