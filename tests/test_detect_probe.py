"""Silent drops on flights unlike bench detect's (mavid.bench.detect_probe): a lighter
vehicle with a longer delay, logged at 10 Hz in moderate Dryden turbulence."""

from __future__ import annotations

import pytest

from mavid.bench.detect_probe import fly_and_analyse


@pytest.mark.parametrize("seed", [3000, 3002])
def test_a_drop_at_10_hz_is_found_and_its_interval_holds_the_truth(tmp_path, seed):
    # 3002: roll's stick logged at 10 Hz places the change 3 s early on its own; the placebo
    # check (mavid.detect.refine.dispersion) keeps the interval from excluding the truth
    r = fly_and_analyse((seed, str(tmp_path)))
    assert r["hz"] == 10.0 and r["event"] == "drop"
    assert r["eligible"]  # measurable: the detection is owed, not a lucky one
    assert r["kind"] == "payload drop"
    lo, hi = r["interval"]
    assert lo <= r["t_true"] <= hi
