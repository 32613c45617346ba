"""sitl plant and scenarios: exact integration, the payload drop physics, scenario parsing."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mavid.errors import DataError
from mavid.model import SecondOrder
from sitl.dynamics import Dynamics
from sitl.plant import ChannelSim, simulate_open_loop
from sitl.programme import ScriptedProgramme, loop_margins, plan_steps
from sitl.scenario import CHANNELS, Scenario, list_scenarios, load_scenario, resolve


@pytest.mark.parametrize("delay", [0.0, 0.005, 0.0123, 0.06, 0.1])
def test_channel_matches_library_zoh(delay):
    rng = np.random.default_rng(3)
    m = SecondOrder(0.25, 0.5, 0.7, delay)
    u = np.repeat(rng.uniform(-1, 1, 80), 17)
    ref = m.simulate(u, 0.005, u_before=0.0)
    ours = simulate_open_loop(m, u, 0.005)
    assert np.max(np.abs(ref - ours)) < 1e-10


def test_model_swap_keeps_state_and_continues_as_post_model():
    pre, post = SecondOrder(0.25, 0.5, 0.5, 0.0625), SecondOrder(0.2, 0.62, 0.5, 0.0625)
    dt = 0.005
    rng = np.random.default_rng(5)
    u = np.sin(np.arange(800) * dt * 3.0)
    u[370:400] = 0.4  # constant while the delay line fills, so u_before is exact
    u[400:] = np.repeat(rng.uniform(-1, 1, 20), 20)
    sim = ChannelSim(pre, dt)
    ys = []
    for n in range(800):
        if n == 400:
            x_at = (sim.y, sim.v)
            sim.set_model(post)
        ys.append(sim.y)
        sim.step(float(u[n]))
    ys = np.array(ys)
    ref = post.simulate(u[400:], dt, x0=x_at, u_before=0.4)
    assert np.max(np.abs(ys[400:] - ref)) < 1e-10
    assert ys[400] == pytest.approx(x_at[0])  # continuous across the swap


def test_payload_drop_physics_per_paper():
    sc = resolve("payload-drop")
    for name in ("roll", "pitch"):
        pre, post = sc.models(name)
        drop = 1 - post.T / pre.T
        assert 0.15 <= drop <= 0.25, (name, drop)
        assert post.zeta > pre.zeta
        assert post.k == pytest.approx(pre.k)
    pre, post = sc.models("altitude")
    assert post.T < pre.T and post.k == pytest.approx(pre.k)
    pre, post = sc.models("forward")
    # velocity channel: k scales with the mass ratio M1/M2 (paper 3.1.3)
    assert post.k / pre.k == pytest.approx((1.5 + 0.4) / 1.5)


def test_dynamics_release_changes_only_matrices():
    sc = resolve("payload-drop")
    d = Dynamics(sc)
    sticks = [0.5, -0.3, 0.2, 0.0]
    for _ in range(200):
        d.step(sticks)
    before = d.outputs()
    assert d.release() and not d.release()
    after = d.outputs()
    assert before == after  # state carried across the drop
    assert d.current_model("roll").T < d.models["roll"][0].T


def test_bundled_scenarios_load():
    names = list_scenarios()
    for want in ("payload-drop", "no-drop", "silent-drop", "heavy-payload", "noisy"):
        assert want in names
        sc = resolve(want)
        assert sc.name == want
        assert set(sc.channels) == set(CHANNELS)
    assert resolve("payload-drop").drop_time == 90.0
    assert resolve("no-drop").drop_time is None
    assert resolve("silent-drop").drop_event_in_log is False


@pytest.mark.parametrize("text, needle", [
    ("duration = 'long'", "duration must be a number"),
    ("dt = 5.0", "dt = 5.0 is out of range"),
    ("bogus = 1", "unknown key(s) bogus"),
    ("[channels.elevator]\ninertia = 1", "unknown channel [channels.elevator]"),
    ("[channels.roll]\naxis = 'tail'", "channels.roll.axis must be one of"),
    ("[payload]\nmass = -1", "payload.mass = -1.0 is out of range"),
    ("drop_time = 500", "after the end of the flight"),
    ("[streams]\nFOO = 3", "streams.FOO is not a streamed message"),
    ("[pilot]\nmode = 'programme'", "needs pilot.programme"),
    ("duration = ", "not valid TOML"),
])
def test_scenario_errors_name_file_and_key(tmp_path, text, needle):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(DataError) as ei:
        load_scenario(p)
    assert needle in str(ei.value)
    assert "bad.toml" in str(ei.value)


def test_unknown_scenario_lists_bundled():
    with pytest.raises(DataError, match="payload-drop"):
        resolve("no-such-scenario")


def test_json_scenario_and_overrides(tmp_path):
    p = tmp_path / "s.json"
    p.write_text(json.dumps({"duration": 30, "drop_time": 10,
                             "channels": {"roll": {"damping": 0.3}}}))
    sc = load_scenario(p)
    assert sc.duration == 30 and sc.drop_time == 10
    assert sc.channels["roll"].damping == 0.3
    assert sc.models("roll")[0].zeta > Scenario().models("roll")[0].zeta


def test_step_plan_covers_each_channel_before_and_after_drop():
    sc = resolve("payload-drop")
    segs = plan_steps(sc, np.random.default_rng(0))
    order = [s.channel for s in segs]
    assert order == ["roll", "pitch", "altitude", "forward"] * 2
    for s in segs:
        assert len(s.steps) >= 4  # several steps per channel
        assert s.steps[-1][1] == 0.0  # returns to zero to settle
        assert (s.t1 <= 90.0) or (s.t0 >= 90.0)  # no manoeuvre straddles the drop


def test_pilot_adaptation_gives_stable_loops():
    from sitl.programme import StepPilot

    sc = resolve("payload-drop")
    p = StepPilot(sc, np.random.default_rng(0), 0.02)
    for name in CHANNELS:
        gm, pm = loop_margins(p.adapted[name], sc.models(name)[0])
        assert gm >= 2.0 and pm >= 40.0, (name, gm, pm)


def test_scripted_programme_parsing(tmp_path):
    p = tmp_path / "prog.csv"
    p.write_text("t,channel,value\n0,roll,0\n1.0,roll,0.5\n2.0,throttle,-0.2\n")
    prog = ScriptedProgramme.load(p)
    assert prog.update(0.5)["roll"] == 0.0
    assert prog.update(1.5)["roll"] == 0.5
    assert prog.update(2.5)["throttle"] == -0.2
    bad = tmp_path / "bad.csv"
    bad.write_text("t,channel,value\n0,roll,0\n1.0,roll,3\n")
    with pytest.raises(DataError, match=r"bad.csv row 2: value 3.0 must be a stick position"):
        ScriptedProgramme.load(bad)
    back = tmp_path / "back.json"
    back.write_text(json.dumps([{"t": 2, "channel": "pitch", "value": 0},
                                {"t": 1, "channel": "pitch", "value": 0}]))
    with pytest.raises(DataError, match="goes backwards"):
        ScriptedProgramme.load(back)
