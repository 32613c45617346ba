"""`mavid live` uses the flight-mode semantics and flight phases of `mavid analyze`
(mavid.modes.live.ModeTracker in mavid.live.session): a channel's samples are fed only while it
is a second-order link of its stick, armed and airborne; rows carry the mode and expected_k.

The SITL honours the modes as an autopilot does: in GUIDED (the autopilot flies) its plants
hold while the radio still shows the pilot's sticks; disarmed, it is on the ground."""

from __future__ import annotations

import json
import subprocess
import sys
import time

import numpy as np
import pytest
from netutil import free_tcp_port, free_udp_port, stop_live
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mav
from scripted import write_scripted_scenario

import sitl
from mavid.channels import CHANNELS, extract_channels
from mavid.live.replay import replay
from mavid.logs import load
from mavid.modes.timeline import mode_timeline

GUIDED, ALT_HOLD = 4, 2


def _commands(plan):
    """A lockstep setup: send the planned GCS commands [(t [s], command, p1, p2)] through
    real MAVLink framing into the simulated autopilot when its clock reaches them."""
    def setup(ap):
        tick, todo = ap.tick, sorted(plan)
        gcs = mav.MAVLink(None, srcSystem=255, srcComponent=190)

        def wrapped():
            while todo and ap.t >= todo[0][0]:
                _, cmd, p1, p2 = todo.pop(0)
                m = mav.MAVLink_command_long_message(ap.sysid, ap.compid, cmd, 0, p1, p2, 0, 0,
                                                     0, 0, 0)
                ap.out.extend(ap.handle(mav.MAVLink(None).parse_char(m.pack(gcs))))
            tick()
        ap.tick = wrapped
    return setup


@pytest.fixture(scope="module")
def guided_flight(tmp_path_factory):
    """60 s: ALT_HOLD, GUIDED 30-48 s (sticks keep moving, the plants hold), ALT_HOLD, disarmed
    at 55 s."""
    folder = tmp_path_factory.mktemp("guided")
    sc = write_scripted_scenario(folder, "modes", 60.0, -1.0, False, seed=4, start=0.3,
                                 max_hold=2.0)
    path = folder / "modes.tlog"
    plan = [(30.0, mav.MAV_CMD_DO_SET_MODE, 1, GUIDED), (48.0, mav.MAV_CMD_DO_SET_MODE, 1,
                                                         ALT_HOLD),
            (55.0, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0)]
    flight = sitl.simulate(sc, seed=4, path=path, keep_arrays=False, setup=_commands(plan))
    return path, flight.truth


def test_sitl_holds_its_plants_when_the_stick_is_not_in_the_loop(guided_flight):
    path, truth = guided_flight
    log = load(path)
    tl = mode_timeline(log)
    assert [s.name for s in tl.spans] == ["ALT_HOLD", "GUIDED", "ALT_HOLD"]
    ch = extract_channels(log, gate=False)["roll"]
    g = (ch.t > 31) & (ch.t < 47)
    assert np.std(ch.u[g]) > 0.05  # the pilot's stick still moves in GUIDED ...
    assert np.std(ch.y[g]) < 0.2 * np.std(ch.y[(ch.t > 2) & (ch.t < 28)])  # ... the roll not
    assert [e["event"] for e in truth["events"]] == ["mode", "mode", "disarm"]


def test_live_gates_like_analyze(guided_flight):
    """The same gate: a replay through live's session and analyze narrow every channel to the
    same samples and segments, of the same modes."""
    path, truth = guided_flight
    log = load(path)
    ana = extract_channels(log)
    pins = {"stick": ana["roll"].source.u_message, "altitude": ana["altitude"].source.y_message,
            "climb_rate": ana["climb_rate"].source.y_message,
            "velocity": ana["vx"].source.y_message}
    session = replay(path, log_clock=True, log=log, sources=pins)
    live = session.channel_data()
    for name in CHANNELS:
        a, b = ana[name], live[name]
        np.testing.assert_array_equal(b.valid, a.valid, err_msg=name)
        assert b.segments == a.segments, name
        assert [b.segment_info[s].mode for s in b.segments] == \
            [a.segment_info[s].mode for s in a.segments], name
        assert not any(30.0 < s0 < 48.0 or 30.0 < s1 < 48.0 for s0, s1 in b.segments), name
        assert all(s1 <= 53.0 + 1e-6 for _, s1 in b.segments), name  # 2 s before the disarm
    # the online estimators were fed piloted, airborne samples only: GUIDED and the time
    # after the disarm (18 + 5 s of 50 Hz attitude) were left out
    rows = {r["name"]: r for r in session.rows()}
    assert 0.95 * 23 * 50 < rows["roll"]["gated"] < 1.05 * 23 * 50 + 5
    assert rows["roll"]["mode"] == "ALT_HOLD" and rows["roll"]["link"] == "plant"
    k = np.degrees(truth["channels"]["roll"]["before"]["k"])  # truth in rad per unit stick
    assert abs(rows["roll"]["k"] / k - 1) < 0.05
    final = session.final_report()
    assert [s["mode"] for s in final["modes"]["spans"]] == ["ALT_HOLD", "GUIDED", "ALT_HOLD"]
    assert final["flight"]["armed"] is False and final["flight"]["airborne"] is False


def _fly_with_gcs(tcp: int, plan: list[tuple[float, int]], until: float) -> list[int]:
    """A GCS on the SITL's TCP port (pymavlink): DO_SET_MODE to each planned mode when the
    vehicle's clock (ATTITUDE.time_boot_ms) passes its time [s after the first ATTITUDE the GCS
    hears: start-up on a loaded machine takes a while]; the acks' results."""
    deadline = time.monotonic() + 60
    while True:
        try:
            gcs = mavutil.mavlink_connection(f"tcp:127.0.0.1:{tcp}", source_system=255,
                                             source_component=190, autoreconnect=False)
            break
        except OSError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.2)
    acks, todo, t_first = [], list(plan), None
    try:
        while time.monotonic() < deadline:
            m = gcs.recv_match(type=["ATTITUDE", "COMMAND_ACK"], blocking=True, timeout=1.0)
            if m is None:
                continue
            if m.get_type() == "COMMAND_ACK" and m.command == mav.MAV_CMD_DO_SET_MODE:
                acks.append(m.result)
                continue
            t = m.time_boot_ms * 1e-3
            t_first = t if t_first is None else t_first
            if todo and t - t_first >= todo[0][0]:
                gcs.mav.command_long_send(1, 1, mav.MAV_CMD_DO_SET_MODE, 0, 1, todo.pop(0)[1], 0,
                                          0, 0, 0, 0)
            if not todo and len(acks) == len(plan) or t >= until:
                break
    finally:
        gcs.close()
    return acks


def test_live_follows_a_mode_change_of_a_realtime_sitl(tmp_path):
    """Real loopback MAVLink: the SITL in real time (x4), `mavid live` on UDP, a GCS on TCP
    switching ALT_HOLD -> GUIDED (10 s) -> ALT_HOLD mid-flight."""
    udp, tcp = free_udp_port(), free_tcp_port()
    duration, speedup = 52.0, 4.0
    sc = write_scripted_scenario(tmp_path, "live-modes", duration, -1.0, False, seed=5,
                                 start=0.3, max_hold=2.0)
    wall = duration / speedup
    tlog = tmp_path / "live.tlog"
    live = subprocess.Popen(
        [sys.executable, "-m", "mavid", "live", f"udpin:127.0.0.1:{udp}", "--json",
         "--no-detect", "--duration", f"{wall + 90.0:.1f}", "--tlog", str(tlog)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(1.0)  # listening before the vehicle starts
    vehicle = subprocess.Popen(
        [sys.executable, "-m", "sitl", "--realtime", "--scenario", str(sc), "--tcp", str(tcp),
         "--udp-out", f"127.0.0.1:{udp}", "--speedup", str(speedup), "--duration",
         str(duration)], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        acks = _fly_with_gcs(tcp, [(4.0, GUIDED), (14.0, ALT_HOLD)], until=duration)
        out, err = stop_live(live, vehicle, wall + 60)
    finally:
        if vehicle.poll() is None:
            vehicle.kill()
        if live.poll() is None:
            live.kill()
    assert live.returncode == 0, err[-2000:]
    assert acks == [mav.MAV_RESULT_ACCEPTED] * 2
    lines = [json.loads(s) for s in out.splitlines() if s.strip()]
    updates = [x for x in lines if "event" not in x]
    seen = [u["flight"]["mode"] for u in updates if u["link"] == "ok"]
    changes = [m for i, m in enumerate(seen) if i == 0 or m != seen[i - 1]]
    assert changes == ["ALT_HOLD", "GUIDED", "ALT_HOLD"], changes
    # while in GUIDED no channel takes a sample: the estimators' counts stand still
    guided = [u for u in updates if u["flight"]["mode"] == "GUIDED"]
    assert len(guided) >= 4
    n = [{c["name"]: c["samples"] for c in u["channels"]}["roll"] for u in guided]
    assert n[-1] == n[1]  # (the first GUIDED update may still carry samples from before)
    final = lines[-1]
    assert final["event"] == "final"
    spans = final["modes"]["spans"]
    assert [s["mode"] for s in spans] == ["ALT_HOLD", "GUIDED", "ALT_HOLD"]
    assert abs((spans[1]["t_end"] - spans[1]["t_start"]) - 10.0) < 1.5
    rows = {c["name"]: c for c in final["channels"]}
    roll = rows["roll"]
    assert roll["mode"] == "ALT_HOLD" and "expected_k" in roll
    # what live recorded, analyzed in batch: the same timeline, no segment in GUIDED
    log = load(tlog)
    assert [s.name for s in mode_timeline(log).spans] == ["ALT_HOLD", "GUIDED", "ALT_HOLD"]
    g = mode_timeline(log).spans[1]
    # every ATTITUDE that arrived in GUIDED was left out, counted against what live recorded
    # (a loaded machine may deliver fewer than 10 s x 50 Hz; the gate must still match them)
    t_att = log.messages["ATTITUDE"].t_log
    arrived = int(np.count_nonzero((t_att >= g.t0) & (t_att < g.t1)))
    assert arrived > 50 * 10.0 * 0.6
    assert abs(roll["gated"] - arrived) <= max(10, 0.05 * arrived), (roll["gated"], arrived)
    ch = extract_channels(log)["roll"]
    lo, hi = g.t0 - log.t0, g.t1 - log.t0
    assert ch.segments and not any(a < hi and b > lo for a, b in ch.segments)
