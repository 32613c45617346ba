"""`mavid live` against the SITL in real time on loopback, and the live session's handling of
losses, link outages and reboots with real MAVLink framing."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time

import numpy as np
import pytest
from netutil import free_udp_port, stop_live  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mav
from scripted import write_scripted_scenario

from mavid.live import LiveSession, tlog_record
from mavid.logs import load
from mavid.model import SecondOrder


def write_scenario(folder, duration: float, drop_time: float, event: bool, seed: int = 0):
    """Scripted sticks keep roll, pitch and throttle moving through the whole flight."""
    return write_scripted_scenario(folder, "live-test", duration, drop_time, event, seed,
                                   start=0.3, max_hold=2.0)


def run_live_against_sitl(tmp_path, event: bool, duration: float = 40.0, drop: float = 20.0,
                          speedup: float = 4.0, extra: tuple[str, ...] = ()):
    port = free_udp_port()
    sc = write_scenario(tmp_path, duration, drop, event)
    wall = duration / speedup
    tlog = tmp_path / "live.tlog"
    live = subprocess.Popen(
        [sys.executable, "-m", "mavid", "live", f"udpin:127.0.0.1:{port}", "--json",
         "--duration", f"{wall + 90.0:.1f}", "--tlog", str(tlog), *extra],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(1.0)  # listening before the vehicle starts
    vehicle = subprocess.Popen(
        [sys.executable, "-m", "sitl", "--realtime", "--scenario", str(sc), "--tcp", "0",
         "--udp-out", f"127.0.0.1:{port}", "--speedup", str(speedup), "--duration",
         str(duration), "--tlog", str(tmp_path / "truth.tlog")],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        out, err = stop_live(live, vehicle, wall + 60)
    finally:
        if vehicle.poll() is None:
            vehicle.kill()
        if live.poll() is None:
            live.kill()
    assert live.returncode == 0, err[-2000:]
    lines = [json.loads(s) for s in out.splitlines() if s.strip()]
    truth = json.loads((tmp_path / "truth.tlog.truth.json").read_text())
    return lines, truth, tlog


def test_live_reports_the_drop_of_a_realtime_sitl(tmp_path):
    lines, truth, tlog = run_live_against_sitl(tmp_path, event=True)
    updates = [x for x in lines if "event" not in x]
    # A few per second throughout: the drop report at the release is fitted in the
    # session's worker thread (before, the loop waited for it, seconds on a loaded machine,
    # and its updates stopped meanwhile). 4 s of vehicle time is 1 s of wall time at 4x.
    ts = [x["t"] for x in updates if x["t"] is not None]
    gaps = np.diff(ts)
    print(f"\nupdates: {len(updates)}, largest gap {gaps.max():.2f} s of vehicle time")
    assert len(updates) > 10 and gaps.max() < 4.0, (len(updates), gaps.max())
    tracked = {c["name"] for u in updates[-5:] for c in u["channels"] if c["state"] != "not "
               "identifiable"}
    assert {"roll", "pitch"} <= tracked
    drops = [x for x in lines if x.get("event") == "drop"]
    assert drops, "the drop was not reported"
    i = lines.index(drops[0])
    seen = [x["t"] for x in lines[:i] if "event" not in x and x["t"] is not None]
    print(f"drop reported at vehicle t {seen[-1]:.1f} s (drop {truth['drop']['time']:.1f} s, "
          f"last update {ts[-1]:.1f} s)")
    assert drops[0]["source"] == "event" and drops[0]["drop"]["source"] == "event"
    final = lines[-1]
    assert final["event"] == "final"
    rep = final["drop"]
    assert abs(rep["t"] - truth["drop"]["time"]) < 0.3
    by = {c["name"]: c for c in rep["channels"]}
    for name in ("roll", "pitch"):
        tc = truth["channels"][name]
        for side, key in (("pre", "before"), ("post", "after")):
            fit = by[name][side]
            assert "T" in fit, (name, side, fit)
            for p in ("T", "zeta"):
                assert abs(fit[p] / tc[key][p] - 1) < 0.08, (name, side, p)
        assert by[name]["significant"]
    # what was received is a readable tlog, and nothing was lost while live searched and
    # reported (before its reader thread, a report at the release left 4-7 s out)
    log = load(tlog)
    att = log.messages["ATTITUDE"]
    assert len(att) > 100
    assert np.diff(np.asarray(att["time_boot_ms"], float)).max() < 100


def _pack(m, seq: int) -> mav.MAVLink_message:
    """Through real MAVLink 2 framing and back."""
    enc = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    enc.seq = seq % 256
    buf = m.pack(enc)
    return mav.MAVLink(None).parse_char(buf)


def _feed(session: LiveSession, t0: float, n: int, seed: int, model: SecondOrder,
          dt: float = 0.02, keep: float = 1.0) -> int:
    """n samples of roll: RC_CHANNELS (stick) + ATTITUDE (response) at boot time t0 + i dt."""
    rng = np.random.default_rng(seed)
    m = int(1.2 / dt)
    u = np.repeat(rng.uniform(-0.3, 0.3, n // m + 1), m)[:n]
    y = model.simulate(u, dt) + rng.normal(0, 2e-4, n)
    sent = 0
    for i in range(n):
        if rng.random() > keep:
            continue
        tb = int(round((t0 + i * dt) * 1000))
        rc = mav.MAVLink_rc_channels_message(tb, 8, int(1500 + 500 * u[i]), 1500, 1500, 1500,
                                             *([0] * 14), 255)
        att = mav.MAVLink_attitude_message(tb, float(y[i]), 0.0, 0.0, 0.0, 0.0, 0.0)
        for msg in (rc, att):
            session.handle(_pack(msg, sent))
            sent += 1
    return sent


def _hb():
    return _pack(mav.MAVLink_heartbeat_message(2, 3, 209, 0, 4, 3), 0)


def test_session_survives_losses_outage_and_reboot():
    s = LiveSession()
    s.handle(_hb())
    model = SecondOrder(0.25, 0.5, math.radians(25.0))
    _feed(s, 10.0, 2000, 1, model, keep=0.7)  # 30 % packet loss
    e = {r["name"]: r for r in s.rows()}["roll"]
    assert e["state"] != "not identifiable"
    # link silent for 20 s, then back (same boot): the estimator just continues
    _feed(s, 70.0, 1500, 2, model)
    e2 = {r["name"]: r for r in s.rows()}["roll"]
    assert abs(e2["T"] - 0.25) / 0.25 < 0.1
    assert s.n_reboots == 0
    # reboot: the boot clock restarts near zero and stays there -> everything resets
    events = []
    for i in range(40):
        att = mav.MAVLink_attitude_message(500 + 20 * i, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        events += s.handle(_pack(att, i), wall=1000.0 + 0.02 * i)
    assert [e["event"] for e in events] == ["reboot"] and s.n_reboots == 1
    assert events[0]["t_before"] > 90 and events[0]["t_after"] < 2
    assert s.channels == {} or all(st.n <= 1 for st in s.channels.values())
    # until the rebooted vehicle's first HEARTBEAT its mode and arming are unknown: gated
    _feed(s, 1.0, 200, 3, model)
    row = {r["name"]: r for r in s.rows()}["roll"]
    assert row["state"] == "not identifiable" and row["gated"] == 200 and row["samples"] == 0
    s.handle(_hb())
    _feed(s, 5.0, 1500, 3, model)
    row = {r["name"]: r for r in s.rows()}["roll"]
    assert row["state"] != "not identifiable" and row["mode"] == "STABILIZE"


def test_messages_from_other_systems_are_ignored_and_tlog_records_are_framed():
    s = LiveSession()
    s.handle(_hb())
    other = mav.MAVLink(None, srcSystem=7, srcComponent=1)
    buf = mav.MAVLink_attitude_message(1000, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0).pack(other)
    s.handle(mav.MAVLink(None).parse_char(buf))
    assert s.channels == {}
    msg = _hb()
    rec = tlog_record(msg, now=1_700_000_000.25)
    assert int.from_bytes(rec[:8], "big") == 1_700_000_000_250_000
    assert rec[8:] == bytes(msg.get_msgbuf())


def test_live_detects_a_silent_drop_of_a_realtime_sitl(tmp_path):
    # 36 s flown after the release: the online alarm needs several excited seconds on each
    # side, and a real-time link under load loses some of them
    lines, truth, _ = run_live_against_sitl(tmp_path, event=False, duration=56.0)
    drops = [x for x in lines if x.get("event") == "drop"]
    fin = lines[-1]
    assert drops, ("no drop detected", {k: fin.get(k) for k in ("messages", "reboots",
                                                                "stale_frames")})
    assert drops[0]["source"] == "detected"
    rep = lines[-1]["drop"]
    assert abs(rep["t"] - truth["drop"]["time"]) < 1.0
    by = {c["name"]: c for c in rep["channels"]}
    for name in ("roll", "pitch"):
        tc = truth["channels"][name]
        assert abs(by[name]["pre"]["T"] / tc["before"]["T"] - 1) < 0.08
        assert abs(by[name]["post"]["T"] / tc["after"]["T"] - 1) < 0.08


def test_live_through_mavsdk(tmp_path):
    pytest.importorskip("mavsdk")
    lines, truth, tlog = run_live_against_sitl(tmp_path, event=True, duration=28.0, drop=14.0,
                                               extra=("--mavsdk",))
    final = lines[-1]
    assert final["event"] == "final" and final["messages"] > 1000
    roll = {c["name"]: c for c in final["channels"]}["roll"]
    assert roll["state"] != "not identifiable" and 0.15 < roll["T"] < 0.3
    assert abs(final["drop"]["t"] - truth["drop"]["time"]) < 0.3
    got = load(tlog).messages
    assert len(got["RC_CHANNELS"]) > 100
    # the parameter request went out through MAVSDK: the vehicle only sends them when asked
    assert len(got["PARAM_VALUE"]) >= 50
