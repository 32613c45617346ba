"""The payload-drop report (mavid.drop): drop time from log events, pre/post estimates against
the SITL's truth, significance and the paper's physical reading, the plot."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest

import sitl
from mavid.channels import extract_channels
from mavid.drop import (
    EV_GRIPPER_RELEASE,
    MAV_CMD_DO_GRIPPER,
    MAV_CMD_DO_SET_SERVO,
    compare,
    drop_report,
    find_drop_event,
    is_release,
)
from mavid.drop.render import drop_table
from mavid.identify import identify
from mavid.logs import load
from mavid.logs.flightlog import FlightLog, LogEvent, MessageTable
from mavid.model import SecondOrder

TOL = {"roll": 0.05, "pitch": 0.05, "altitude": 0.08}  # the targets on T and zeta


@pytest.fixture(scope="module")
def drop_flights(tmp_path_factory):
    folder = tmp_path_factory.mktemp("drop")
    out = []
    for scenario, seed in (("payload-drop", 0), ("payload-drop", 1), ("heavy-payload", 2)):
        path = folder / f"{scenario}{seed}.tlog"
        truth = sitl.record(scenario, seed=seed, path=path)
        log = load(path)
        out.append((path, truth, log, extract_channels(log)))
    return out


def test_event_drop_report_matches_the_truth(drop_flights):
    for path, truth, log, chans in drop_flights:
        rep = drop_report(log, chans)
        assert rep is not None
        json.dumps(rep, allow_nan=False)
        assert rep["source"] == "event"
        assert "DO_GRIPPER" in rep["detail"]
        assert abs(rep["t"] - truth["drop"]["time"]) < 0.05
        by = {c["name"]: c for c in rep["channels"]}
        for name, tol in TOL.items():
            c = by[name]
            tc = truth["channels"][name]
            for side, key in (("pre", "before"), ("post", "after")):
                for p in ("T", "zeta"):
                    err = c[side][p] / tc[key][p] - 1
                    assert abs(err) < tol, (path.name, name, side, p, err)
            assert c["significant"], (path.name, name)
            ph = c["physical"]
            assert ph["T_falls"] and ph["zeta_rises"] and ph["paper_directions"]
            true_frac = 1 - (tc["after"]["T"] / tc["before"]["T"]) ** 2
            assert abs(ph["payload_fraction"] - true_frac) < 0.05
            assert ph["zeta_consistent"] is True
            assert c["shift"]["T"] < 0 < c["shift"]["zeta"]
            lo, hi = c["pre"]["T_ci"]
            assert lo < c["pre"]["T"] < hi


def test_no_drop_flight_has_no_report(tmp_path):
    path = tmp_path / "nodrop.tlog"
    sitl.record("no-drop", seed=1, path=path)
    log = load(path)
    assert find_drop_event(log) is None
    assert drop_report(log, extract_channels(log)) is None


def test_the_table_shows_truth_beside_the_estimates(drop_flights):
    from rich.console import Console

    _, truth, log, chans = drop_flights[0]
    for width in (200, 80):  # a truth row under each channel, also on a narrow terminal
        con = Console(width=width, record=True)
        con.print(drop_table(drop_report(log, chans), truth["channels"]))
        text = con.export_text()
        lines = text.splitlines()
        assert max(len(x.rstrip()) for x in lines) <= width
        i = next(i for i, x in enumerate(lines) if " roll " in f" {x} ")
        truth_line = next(x for x in lines[i:] if "truth" in x)
        assert "0.250" in truth_line and "0.500" in truth_line and "event" in text


def _event_log(events: list[LogEvent], params: dict | None = None) -> FlightLog:
    tab = MessageTable("ATTITUDE", np.array([100.0, 200.0]), {"roll": np.zeros(2)})
    return FlightLog("x.tlog", "tlog", {"ATTITUDE": tab}, params or {}, events)


def test_release_events_of_every_kind():
    grab = LogEvent(150.0, "command", "MAV_CMD_DO_GRIPPER",
                    {"command": MAV_CMD_DO_GRIPPER, "param2": 1.0})
    release = LogEvent(160.0, "command", "MAV_CMD_DO_GRIPPER",
                       {"command": MAV_CMD_DO_GRIPPER, "param2": 0.0})
    assert is_release(grab, set()) is None
    assert is_release(release, set()) == "MAV_CMD_DO_GRIPPER release"
    ev = find_drop_event(_event_log([grab, release]))
    assert ev is not None and ev.t == pytest.approx(60.0)  # seconds since the log start
    servo = LogEvent(120.0, "command", "MAV_CMD_DO_SET_SERVO",
                     {"command": MAV_CMD_DO_SET_SERVO, "param1": 9.0, "param2": 1900.0})
    assert find_drop_event(_event_log([servo])) is None  # servo 9 is not known as the payload
    ev = find_drop_event(_event_log([servo], {"SERVO9_FUNCTION": 28.0}))
    assert ev is not None and "servo 9" in ev.text
    # DataFlash: mission CMD with CId/Prm2, EV GRIPPER_RELEASE; any log: STATUSTEXT
    df = LogEvent(130.0, "command", "MAV_CMD_DO_GRIPPER", {"CId": 211, "Prm2": 0.0})
    assert is_release(df, set())
    assert is_release(LogEvent(1.0, "event", "EV 112", {"id": EV_GRIPPER_RELEASE}), set())
    assert is_release(LogEvent(1.0, "statustext", "Payload released"), set())
    assert is_release(LogEvent(1.0, "statustext", "Gripper: released"), set())
    assert not is_release(LogEvent(1.0, "statustext", "PreArm: gyros inconsistent"), set())
    ack = LogEvent(170.0, "command_ack", "MAV_CMD_DO_GRIPPER",
                   {"command": MAV_CMD_DO_GRIPPER, "result": 4})
    assert is_release(ack, set()) is None  # a failed command released nothing


def _fit(model: SecondOrder, seed: int):
    rng = np.random.default_rng(seed)
    dt, n = 0.02, 2000
    u = np.repeat(rng.uniform(-0.3, 0.3, n // 60 + 1), 60)[:n]
    y = model.simulate(u, dt) + rng.normal(0, 0.002, n)
    return identify(np.arange(n) * dt, u, y)


def test_significance_needs_a_real_shift():
    a = SecondOrder(0.25, 0.5, 0.5)
    same = compare(_fit(a, 1), _fit(a, 2))
    assert not same["significant"]
    assert abs(same["shift"]["T"]) < 0.02
    changed = compare(_fit(a, 1), _fit(SecondOrder(0.2, 0.625, 0.5), 2))
    assert changed["significant"] and changed["significant_params"]["T"]
    assert changed["physical"]["inertia_ratio"] == pytest.approx(0.64, abs=0.02)
    assert changed["physical"]["zeta_consistent"]
    # zeta rising much more than T1/T2 means the damping changed too
    odd = compare(_fit(a, 1), _fit(SecondOrder(0.2, 0.9, 0.5), 2))
    assert odd["physical"]["zeta_consistent"] is False


def test_drop_plot_is_written(drop_flights, tmp_path):
    from mavid.drop import analyse_drop
    from mavid.drop.plots import save_drop_plot

    _, _, log, chans = drop_flights[0]
    a = analyse_drop(log, {k: chans[k] for k in ("roll", "altitude")})
    out = tmp_path / "drop.png"
    save_drop_plot(a, chans, out)
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000


def test_detected_change_in_gusts_counts_a_low_fit_percent_on_T_only():
    """A detected change is backed by fits distrusted only for a fit % below the trust bar
    (the gusts' share) when T is still precise: on T, both ways, never on zeta; a fit
    distrusted for another reason still backs nothing."""
    from mavid.drop import ChannelShift, drop_physics
    from mavid.drop.analysis import _gust_usable

    a, b = SecondOrder(0.25, 0.5, 0.5), SecondOrder(0.2, 0.625, 0.5)
    pre, post = _fit(a, 1), _fit(b, 2)
    assert drop_physics([ChannelShift("roll", pre, post)])[0] == "payload drop"
    from mavid.identify.outcome import quality_warnings

    low = copy.deepcopy(post)
    low.fit_percent = 55.0
    quality_warnings(low)  # the estimators' own check words the reason; its code is read
    assert low.reason_codes == ["low_fit"]
    assert not low.intervals_usable and _gust_usable(low)
    reworded = copy.deepcopy(post)
    reworded.warn("any wording at all", code="low_fit")
    assert _gust_usable(reworded)
    shift = [ChannelShift("roll", pre, low)]
    assert drop_physics(shift)[0] == "change of dynamics"  # offline default: trusted only
    assert drop_physics(shift, gusty=True)[0] == "payload drop"
    up = [ChannelShift("roll", low, copy.deepcopy(pre))]  # T rose: a pick-up's way
    kind, why = drop_physics(up, gusty=True)
    assert kind == "change of dynamics" and "roll T +" in why
    bad = copy.deepcopy(low)
    bad.warn("held-out segment disagrees")
    assert not _gust_usable(bad)
    assert drop_physics([ChannelShift("roll", pre, bad)], gusty=True)[0] == "change of dynamics"
    poor = copy.deepcopy(low)
    poor.fit_percent = 30.0  # below what the placement itself needs
    assert not _gust_usable(poor)


def test_a_T_shorter_than_two_samples_may_back_a_detected_shift_when_precise():
    """Logged at 10 Hz a roll T of 0.2 s is two samples: its fit is distrusted for that, but
    its own T interval may still back a detected drop in gusts (eight eligible drops of
    `bench detect --rate 10` went unreported for it); an imprecise T backs nothing."""
    from mavid.drop import ChannelShift, drop_physics
    from mavid.drop.analysis import _gust_usable
    from mavid.identify.outcome import quality_warnings

    rng = np.random.default_rng(3)
    dt, n = 0.1, 1200
    u = np.repeat(rng.uniform(-0.3, 0.3, n // 12 + 1), 12)[:n]
    t = np.arange(n) * dt
    pre, post = (identify(t, u, m.simulate(u, dt) + rng.normal(0, 0.002, n))
                 for m in (SecondOrder(0.25, 0.5, 0.5), SecondOrder(0.19, 0.66, 0.5)))
    assert post.T < 2 * dt and "unresolved" in post.reason_codes
    assert not post.intervals_usable and _gust_usable(post)
    assert drop_physics([ChannelShift("roll", pre, post)], gusty=True)[0] == "payload drop"
    assert drop_physics([ChannelShift("roll", pre, post)])[0] == "change of dynamics"
    vague = copy.deepcopy(post)
    vague.T_ci = (0.5 * post.T, 1.5 * post.T)
    assert not _gust_usable(vague)
    other = copy.deepcopy(post)
    other.warn("held-out segment disagrees")
    assert not _gust_usable(other)
    fresh = copy.deepcopy(post)
    fresh.warnings, fresh.reasons, fresh.reason_codes = [], [], []
    quality_warnings(fresh)  # the check itself gives the code
    assert "unresolved" in fresh.reason_codes
