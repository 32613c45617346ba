"""The online change detector of `mavid live` (mavid.detect.online): whitened output-error Wald
test, calibrated in gusts, physics-signed, constant memory; and live's own feed of it on a
lockstep SITL flight in Dryden turbulence (mavid.bench.online_flights)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import chi2
from test_detect import flight, pick_up_alarms

from mavid.bench.online_flights import live_streams, run_detector
from mavid.detect import DetectorConfig, OnlineChangeDetector
from mavid.detect.stream import ARWhitener, model_step

GUST = (0.05, 1.0)  # std [stick], correlation time [s]: moderate first-order gusts


def _stats(det: OnlineChangeDetector, t, u, y) -> np.ndarray:
    """The calibrated statistic at every read-out after the detector is running."""
    out = []
    for s in zip(t, u, y, strict=True):
        det.update(*s)
        if det.stat > 0 and det.ready:
            out.append(det.stat)
    return np.array(out)


@pytest.mark.parametrize("seed", [11, 12])
def test_gusts_without_a_change_stay_far_below_the_threshold(seed):
    # the previous cue (LS GLR, mavid.bench.online_glr) fires in such air; whitened, with the
    # stick's noise-free model response as regressors, the Wald statistic stays near
    # chi-square(3) and far below the threshold
    from mavid.bench.online_glr import GLRConfig, GLRDetector

    t, u, y = flight(seed, None, duration=300.0, gust=GUST)
    det = OnlineChangeDetector(DetectorConfig(bandwidth=4.0, delay=0.06))
    st = _stats(det, t, u, y)
    assert st.size > 1000
    assert np.median(st) < 2.5 * chi2.median(3)
    assert np.quantile(st, 0.99) < det.cfg.threshold / 2
    assert not det.alarms
    assert len(det.lat.a) > 3  # the gusts needed an AR model (white air would not)
    old = GLRDetector(GLRConfig(bandwidth=4.0, delay=0.06))
    assert [a for a in (old.update(*s) for s in zip(t, u, y, strict=True)) if a]


def test_drops_in_light_gusts_alarm_after_the_change_and_read_as_drops():
    # the cue is conservative (a 4 s test memory against a chi-square threshold at 1e-6): of
    # five flights with a 19 % fall of T in light gusts, it finds some within 10 s, never
    # alarms before the change, and reads each alarm as a payload drop
    found = 0
    for seed in range(13, 18):
        t, u, y = flight(seed, 60.0, duration=100.0, gust=(0.02, 1.0))
        det = OnlineChangeDetector(DetectorConfig(bandwidth=4.0, delay=0.06))
        alarms = [a for a in (det.update(*s) for s in zip(t, u, y, strict=True)) if a]
        assert all(a.t_alarm > 60.0 for a in alarms)
        assert all(a.kind == "payload drop" and 0.7 < a.T_ratio < 0.95 for a in alarms)
        found += bool(alarms) and alarms[0].t_alarm < 70.0
    assert found >= 2


def test_pick_up_in_light_gusts_reads_as_change_of_dynamics():
    alarms, t_change = pick_up_alarms(21, gust=(0.02, GUST[1]))
    assert alarms and alarms[0].t_alarm > t_change
    assert alarms[0].kind == "change of dynamics" and alarms[0].T_ratio > 1.0


def test_a_still_stick_contributes_nothing():
    # after 80 s the stick rests (the response keeps moving): the test sums only excited
    # samples, so nothing after the stick's excitation window counts
    t, u, y = flight(14, None, duration=200.0, gust=GUST)
    u2 = np.where(t > 80.0, 0.0, u)
    det = OnlineChangeDetector(DetectorConfig(bandwidth=4.0, delay=0.06))
    frozen = None
    for s in zip(t, u2, y, strict=True):
        det.update(*s)
        if frozen is None and s[0] > 90.0:
            frozen = (list(det.bt), list(det.M1), det.stat)
    assert det.ready and frozen[0] != [0.0] * len(det.bt)
    # no sum took a sample while the stick rests (the reference's refinement of the old
    # data still moves the residuals' sum by rounding-level amounts)
    assert det.M1 == frozen[1]
    assert np.allclose(det.bt, frozen[0], rtol=1e-6, atol=0)


def test_memory_is_constant():
    det = OnlineChangeDetector(DetectorConfig(bandwidth=4.0, delay=0.06))
    t, u, y = flight(4, None, duration=60.0, gust=GUST)
    sizes = []
    for i, s in enumerate(zip(t, u, y, strict=True)):
        det.update(*s)
        if i in (1000, t.size - 1):
            sizes.append((len(det.delay.line), len(det.lat.lines), len(det.lat.S),
                          len(det.M1), len(det.R)))
    assert sizes[0] == sizes[1]
    assert sizes[1][0] <= int(0.06 / 0.02) + 1 and sizes[1][1] == det.cfg.order + 1


def test_model_step_is_the_exact_zero_order_hold_discretisation():
    from scipy.signal import cont2discrete

    for a, b in ((0.0625, 0.25), (0.0625, 0.6), (0.04, 0.4)):  # under, over, critical
        A = np.array([[0.0, 1.0], [-1 / a, -b / a]])
        B = np.array([[0.0], [1 / a]])
        Ad, Bd, *_ = cont2discrete((A, B, np.eye(2), np.zeros((2, 1))), 0.02)
        m = model_step(a, b, 0.02)
        assert np.allclose(m[:4], Ad.ravel(), atol=1e-12)
        assert np.allclose(m[4:], Bd.ravel(), atol=1e-12)
    assert model_step(0.0625, -0.1, 0.02) is None  # unstable: no instruments from it


def test_model_step_of_a_stiff_model_does_not_overflow():
    # T^2 -> 0 (a large alarm step taken as the new reference): e^{-b/a h} underflows, the
    # first-order pole 1/b remains; cosh/sinh of the eigenvalues' spread overflowed here
    m = model_step(1e-9, 1.0, 0.1)
    assert m is not None and all(np.isfinite(m))
    assert m[0] == pytest.approx(np.exp(-0.1), rel=1e-6)
    assert m[4] == pytest.approx(1.0 - np.exp(-0.1), rel=1e-6)


def test_ar_whitener_recovers_a_known_ar_process():
    from scipy.signal import lfilter

    rng = np.random.default_rng(5)
    e = rng.standard_normal(20000)
    d = lfilter([1.0], [1.0, -1.6, 0.8], e)
    w = ARWhitener(6, 1)
    for x in d:
        w.step((float(x),), True, 1.0)
    w.refresh()
    assert np.allclose(w.a[:3], [1.0, -1.6, 0.8], atol=0.03)
    assert abs(w.variance - 1.0) < 0.05


def test_live_feed_of_a_dryden_flight_without_a_drop_is_silent(tmp_path):
    from mavid.bench.detect_flights import FlightSpec, fly
    from mavid.bench.online_glr import GLRConfig, GLRDetector
    from mavid.live.session import BANDWIDTH

    path = tmp_path / "dryden.tlog"
    fly(FlightSpec("steps", "dryden", "none", 0.0, 120.0, 601), path)
    streams = live_streams(path)
    assert {"roll", "pitch", "altitude"} <= set(streams)
    assert not run_detector(streams)  # live's own detector (mavid.live.session.new_detector)
    # the previous cue on the same samples fired (what this detector replaces)
    old = run_detector(streams, lambda n: GLRDetector(GLRConfig(bandwidth=BANDWIDTH[n])))
    assert len(old) >= 3
