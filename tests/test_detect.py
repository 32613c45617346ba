"""Change detection (mavid.detect, mavid.drop.detect_drop) on model simulations and lockstep
SITL recordings: silent drops found within 1 s, no false alarms on flights without a drop."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scripted import write_scripted_scenario

import sitl
from mavid.channels import extract_channels
from mavid.detect import (
    DEFAULT_THRESHOLD,
    DetectorConfig,
    OnlineChangeDetector,
    change_profile,
    detect_change,
)
from mavid.drop import analyse_drop, detect_drop
from mavid.logs import load
from mavid.model import SecondOrder

PRE = SecondOrder(0.25, 0.5, 0.5, 0.06)
POST = SecondOrder(0.2019, 0.619, 0.5, 0.06)


def steps(rng: np.random.Generator, n: int, dt: float, amp: float = 0.3) -> np.ndarray:
    u = np.zeros(n)
    i = 0
    while i < n:
        m = int(rng.uniform(0.8, 2.5) / dt)
        u[i:i + m] = rng.uniform(-amp, amp)
        i += m
    return u


def flight(seed: int, change: float | None, duration: float = 90.0, dt: float = 0.02,
           noise: float = 0.003, gust: tuple[float, float] | None = None
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Random stick steps into PRE, switching to POST at `change` s with continuous state;
    gust = (std [stick], correlation time [s]) of a first-order disturbance added to the stick
    the plant sees (the returned u is the pilot's stick alone)."""
    from scipy.signal import lfilter

    rng = np.random.default_rng(seed)
    n = int(duration / dt)
    t = np.arange(n) * dt
    u = steps(rng, n, dt)
    v = u
    if gust is not None:
        sigma, tau = gust
        a = np.exp(-dt / tau)
        v = u + lfilter([1.0], [1.0, -a], rng.standard_normal(n) * sigma * np.sqrt(1 - a * a))
    y = PRE.simulate(v, dt)
    if change is not None:
        k = int(round(change / dt))
        x0 = (y[k], (y[k + 1] - y[k - 1]) / (2 * dt))
        y = np.r_[y[:k], POST.simulate(v[k:], dt, x0=x0, u_before=v[k - 1])]
    return t, u, y + rng.normal(0.0, noise, n)


def write_programme_scenario(folder, drop_time: float, seed: int, duration: float = 60.0,
                             event: bool = False) -> str:
    """Every stick moving across the drop (the bundled pilot switches channels at the drop,
    see test_bundled_silent_drop)."""
    return str(write_scripted_scenario(folder, f"quick-drop-{seed}", duration, drop_time,
                                       event, 100 + seed))


# -- arrays -----------------------------------------------------------------------------------
def test_profile_peaks_at_the_change_and_stays_low_without_one():
    t, u, y = flight(1, 47.3)
    p = change_profile(t, u, y, bandwidth=4.0, delay=0.06)
    t_peak, stat = p.peak
    assert abs(t_peak - 47.3) < 0.5
    assert stat > DEFAULT_THRESHOLD
    t, u, y = flight(1, None)
    q = change_profile(t, u, y, bandwidth=4.0, delay=0.06)
    assert q.peak[1] < 0.5 * DEFAULT_THRESHOLD  # about the max of a chi-square(4) process
    d = detect_change([q])
    assert not d.detected


def test_joint_detection_needs_two_channels_and_adds_them():
    # two channels, one flown mostly before the change, one mostly after
    t, u, y = flight(2, 45.0)
    t2, u2, y2 = flight(5, 45.0)
    pa = change_profile(t, u, y, bandwidth=4.0, delay=0.06,
                        weights=(t < 56.0).astype(float), name="a")
    pb = change_profile(t2, u2, y2, bandwidth=4.0, delay=0.06,
                        weights=(t2 > 34.0).astype(float), name="b")
    d = detect_change([pa, pb])
    # the scan alone is late by up to ~2/lam (its filter smears the change); refine places it
    assert d.detected and 45.0 <= d.t < 46.0 and d.support == 2
    assert d.stat == pytest.approx(np.interp(d.t, pa.t, pa.stat) + np.interp(d.t, pb.t, pb.stat),
                                   rel=0.05)
    assert set(d.profiles) == {"a", "b"}
    json.dumps(d.to_dict(), allow_nan=False)
    # one channel alone, however strong, is not a payload drop (wind, a mode change ...)
    full = change_profile(t, u, y, bandwidth=4.0, delay=0.06, name="full")
    alone = detect_change([full])
    assert alone.stat > DEFAULT_THRESHOLD and not alone.detected
    assert detect_change([full], min_channels=1).detected


def test_online_detector_alarms_after_the_change_not_before():
    t, u, y = flight(3, 60.0, duration=100.0)
    det = OnlineChangeDetector(DetectorConfig(bandwidth=4.0, delay=0.06))
    alarms = [a for a in (det.update(*s) for s in zip(t, u, y, strict=True)) if a]
    assert alarms, "no alarm after a 19 % change of T"
    first = alarms[0]
    assert 60.0 < first.t_alarm < 70.0
    assert 55.0 < first.t_change <= first.t_alarm
    assert first.before.T > first.after.T  # the drop's direction: T falls
    assert first.kind == "payload drop" and first.T_ratio < 1.0
    t, u, y = flight(3, None, duration=100.0)
    det.reset()
    assert not [a for a in (det.update(*s) for s in zip(t, u, y, strict=True)) if a]


def test_online_detector_is_constant_memory():
    det = OnlineChangeDetector(DetectorConfig(bandwidth=4.0, delay=0.06))
    t, u, y = flight(4, None, duration=30.0)
    for s in zip(t, u, y, strict=True):
        det.update(*s)
    assert len(det.delay.line) <= int(0.06 / 0.02) + 1


# -- SITL -------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def silent_flights(tmp_path_factory):
    folder = tmp_path_factory.mktemp("detect")
    out = []
    for seed, drop in ((0, 37.3), (1, 31.0)):
        sc = write_programme_scenario(folder, drop, seed)
        path = folder / f"silent{seed}.tlog"
        truth = sitl.record(sc, seed=seed, path=path)
        out.append((path, truth))
    return out


def test_silent_drop_detected_within_1s(silent_flights):
    for path, truth in silent_flights:
        log = load(path)
        assert not [e for e in log.events if e.kind in ("command", "command_ack")]
        a = analyse_drop(log, extract_channels(log))
        assert a is not None, f"{path.name}: drop not detected"
        assert a.source == "detected"
        assert abs(a.t - truth["drop"]["time"]) < 1.0, (path.name, a.t, truth["drop"]["time"])


@pytest.fixture(scope="module")
def no_drop_flights(tmp_path_factory):
    folder = tmp_path_factory.mktemp("nodrop")
    out = []
    for scenario, seed, kw in (("no-drop", 0, {}), ("no-drop", 4, {}),
                               ("noisy", 3, {"drop_time": None})):
        path = folder / f"{scenario}{seed}.tlog"
        truth = sitl.record(scenario, seed=seed, path=path, **kw)
        assert truth["drop"]["time"] is None
        out.append(path)
    return out


def test_no_false_alarm_without_a_drop(no_drop_flights):
    for path in no_drop_flights:
        log = load(path)
        chans = extract_channels(log)
        det = detect_drop(chans)
        assert not det.detected, (path.name, det.stat)
        assert det.stat < DEFAULT_THRESHOLD
        assert len(det.profiles) >= 3  # the channels were actually scanned
        assert analyse_drop(log, chans) is None


def test_bundled_silent_drop_is_placed_in_its_uncertainty_interval(tmp_path):
    # The bundled pilot ends every pre-drop manoeuvre before the drop and starts the next one
    # at it: the coarse scan only bounds the drop, the switched-model refinement places it.
    path = tmp_path / "silent.tlog"
    truth = sitl.record("silent-drop", seed=1, path=path)
    log = load(path)
    a = analyse_drop(log, extract_channels(log))
    assert a is not None and a.source == "detected"
    lo, hi = a.excluded
    assert lo - 0.5 <= truth["drop"]["time"] <= hi + 0.5
    assert abs(a.t - truth["drop"]["time"]) < 1.0
    assert a.detection is not None and a.detection.t_coarse != a.t
    assert "between" in a.detail


REFDATA = Path(__file__).resolve().parents[2] / "shared" / "refdata" / "logs"


@pytest.mark.skipif(not REFDATA.is_dir(), reason="public reference logs not available")
def test_no_false_alarm_on_public_flight_logs():
    # none of these flights drops a payload; log171 has a one-channel change (vx) that a
    # single-channel detector would call a drop
    logs = sorted(p for p in REFDATA.iterdir() if p.suffix.lower() in (".tlog", ".bin", ".ulg",
                                                                       ".px4log"))
    assert logs
    for path in logs:
        log = load(path)
        chans = extract_channels(log)
        assert analyse_drop(log, chans) is None, path.name


def pick_up_alarms(seed: int, gust: tuple[float, float] | None = None) -> tuple[list, float]:
    """The online detector's alarms on a flight where T rises at 60 s (POST -> PRE: a payload
    picked up), and that time [s]; gust = (std [stick], correlation time [s]) of a first-order
    disturbance at the plant input, which the detector does not see."""
    from scipy.signal import lfilter

    rng = np.random.default_rng(seed)
    dt, n, k = 0.02, 5000, 3000
    u = steps(rng, n, dt)
    v = u
    if gust is not None:
        a = np.exp(-dt / gust[1])
        v = u + lfilter([1.0], [1.0, -a], rng.standard_normal(n) * gust[0] * np.sqrt(1 - a * a))
    y = POST.simulate(v, dt)
    x0 = (y[k] - POST.bias, (y[k + 1] - y[k - 1]) / (2 * dt))
    y = np.r_[y[:k], PRE.simulate(v[k:], dt, x0=x0, u_before=v[k - 1])] + rng.normal(0, 0.003, n)
    det = OnlineChangeDetector(DetectorConfig(bandwidth=4.0, delay=0.06))
    alarms = [a for a in (det.update(*s) for s in zip(np.arange(n) * dt, u, y, strict=True))
              if a]
    return alarms, k * dt


def test_online_alarm_of_a_pick_up_reads_change_of_dynamics():
    # T rises (POST -> PRE: a payload picked up): the alarm says it is not a drop
    alarms, t_change = pick_up_alarms(8)
    assert alarms and alarms[0].t_alarm > t_change
    assert alarms[0].kind == "change of dynamics" and alarms[0].T_ratio > 1.0
