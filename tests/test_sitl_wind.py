"""Wind in the SITL: Dryden turbulence statistics against MIL-F-8785C, the disturbance at the
plant input, the truth file, the gusty scenarios and the SYSID chirp / doublet / random pilot."""

from __future__ import annotations

import hashlib
import json
import math

import numpy as np
import pytest
from scipy import integrate, linalg, signal

import sitl
from mavid.errors import DataError
from mavid.model import SecondOrder
from sitl.manoeuvres import make_chirp
from sitl.scenario import SysidSpec, parse_scenario
from sitl.tlog import truth_path
from sitl.wind import KT, Wind, WindSpec, discretise, dryden_params, dryden_system, gust_sigmas


def acf(x: np.ndarray, lag: int) -> float:
    x = x - x.mean()
    return float(np.mean(x[:-lag] * x[lag:]) / x.var())


def test_dryden_low_altitude_parameters():
    # MIL-F-8785C at 20 m (65.6 ft), moderate (W20 = 30 kt): sigma_w = 0.1 W20 = 3 kt.
    d = dryden_params(30 * KT, 20.0)
    assert d["sigma_w"] == pytest.approx(3 * KT)
    h = 20.0 / 0.3048
    assert d["sigma_u"] == pytest.approx(d["sigma_w"] / (0.177 + 0.000823 * h) ** 0.4)
    assert d["L_u"] == pytest.approx(h / (0.177 + 0.000823 * h) ** 1.2 * 0.3048)
    assert d["L_w"] == pytest.approx(20.0)
    # The rotary gust p: variance is the integral of the spec's one-sided spectrum.
    V, b = 8.0, 0.5
    s = gust_sigmas(30 * KT, 20.0, V, b)
    peak = d["sigma_w"] ** 2 * 0.8 / V * (math.pi / (4 * b)) ** (1 / 3) / d["L_w"] ** (2 / 3)
    assert s["p"] ** 2 == pytest.approx(peak * (math.pi / 2) / (4 * b / (math.pi * V)))
    assert (s["u"], s["v"], s["w"]) == pytest.approx((d["sigma_u"], d["sigma_v"], d["sigma_w"]))


def test_exact_discretisation_matches_the_continuous_integral():
    A, G, _ = dryden_system(30 * KT, 20.0, 6.0, 0.5)
    for dt in (0.005, 0.1, 2.0):
        Ad, Ld, P = discretise(A, G, dt)
        assert np.allclose(Ad, linalg.expm(A * dt))
        Qd, _ = integrate.quad_vec(lambda s: linalg.expm(A * s) @ G @ G.T @ linalg.expm(A.T * s),
                                   0.0, dt, epsabs=1e-12, epsrel=1e-10)
        assert np.allclose(Ld @ Ld.T, Qd, rtol=1e-6, atol=1e-9 * np.abs(Qd).max())
        assert np.allclose(A @ P + P @ A.T, -G @ G.T, atol=1e-9 * np.abs(G @ G.T).max())


def test_long_seeded_run_matches_the_spec():
    """Variance and correlation time of the sampled gusts on a long seeded run (2 h at 20 Hz)."""
    V = 20.0
    w = Wind(WindSpec(speed=V, turbulence="moderate"), 20.0, 0.05, seed=3)
    g = w.gust_block(144_000)
    d = w.params
    assert g[:, 0].std() == pytest.approx(d["sigma_u"], rel=0.08)
    assert g[:, 1].std() == pytest.approx(d["sigma_v"], rel=0.08)
    assert g[:, 2].std() == pytest.approx(d["sigma_w"], rel=0.04)
    # u is first order: correlation exp(-1) one time constant L_u/V later.
    assert acf(g[:, 0], round(d["L_u"] / V / 0.05)) == pytest.approx(math.exp(-1), abs=0.06)
    # w is the Dryden form: R(tau) = sigma^2 (1 - tau V/(2 L)) exp(-tau V/L): 0.5/e at tau = L/V
    assert acf(g[:, 2], round(d["L_w"] / V / 0.05)) == pytest.approx(0.5 / math.e, abs=0.04)
    assert acf(g[:, 2], round(2 * d["L_w"] / V / 0.05)) == pytest.approx(0.0, abs=0.04)
    # Independent components are uncorrelated.
    assert abs(np.corrcoef(g[:, 0], g[:, 2])[0, 1]) < 0.05


def test_disturbance_enters_at_the_plant_input_without_the_actuator_delay():
    sc = sitl.resolve("gusty").with_(duration=20.0)
    f = sitl.simulate(sc, seed=5, pilot="none")
    assert all(np.all(v == 0) for v in f.sticks.values())
    w = Wind(sc.wind, sc.hold_alt, sc.dt, seed=5)
    d = np.array([w.step() for _ in f.t])
    for j, name in enumerate(("roll", "pitch", "altitude", "forward", "lateral", "yaw_rate")):
        tr = f.truth["channels"][name]["before"]
        m = SecondOrder(tr["T"], tr["zeta"], abs(tr["k"]))
        expect = m.simulate(d[:, j], sc.dt, u_before=0.0)  # no delay: a force, not the stick
        assert np.allclose(f.outputs[name], expect, atol=1e-9 * max(1, np.abs(expect).max()))
        assert np.std(f.outputs[name]) > 0


def test_gusty_drop_truth_file(tmp_path):
    path = tmp_path / "g.tlog"
    truth = sitl.record("gusty-drop", seed=2, path=path, duration=100.0)
    on_disk = json.loads(truth_path(path).read_text())
    assert on_disk["wind"] == json.loads(json.dumps(truth["wind"]))
    w = truth["wind"]
    assert (w["speed"], w["direction"], w["turbulence"]) == (6.0, 270.0, "moderate")
    assert w["w20"] == pytest.approx(30 * KT)
    assert w["correlation_time"]["w"] == pytest.approx(20.0 / 6.0)
    assert all(s > 0 for s in w["channel_sigma"].values())
    # Wind from the west pushes east (lateral, roll right): the trim shows as the output bias.
    lat = truth["channels"]["lateral"]
    assert w["channel_mean"]["lateral"] > 0
    assert lat["before"]["bias"] == pytest.approx(lat["before"]["k"] * w["channel_mean"]["lateral"])
    assert abs(w["channel_mean"]["forward"]) < 1e-12
    assert truth["drop"]["time"] == pytest.approx(90.0)
    kinds = {(s["channel"], s["kind"]) for s in truth["pilot"]["segments"]}
    assert ("pitch", "chirp") in kinds and ("roll", "steps") in kinds and ("roll", "chirp") in kinds
    chirps = [e for e in truth["pilot"]["excitations"] if e["kind"] == "chirp"]
    assert chirps and all(e["f_start_hz"] == 0.2 and e["magnitude"] == 0.2 for e in chirps)


def test_wind_is_seeded_and_changes_nothing_else(tmp_path):
    def digest(sc, seed):
        p = tmp_path / "x.tlog"
        sitl.record(sc, seed=seed, path=p, duration=15.0)
        return hashlib.sha256(p.read_bytes()).hexdigest()

    gusty = sitl.resolve("gusty")
    assert digest(gusty, 1) == digest(gusty, 1)
    assert digest(gusty, 1) != digest(gusty, 2)
    # Wind switched off (no mean, scale 0) flies exactly the calm flight: its own random stream.
    calm = gusty.with_(wind=None)
    off = gusty.with_(wind=WindSpec(speed=0.0, turbulence="moderate", scale=0.0))
    assert digest(calm, 1) == digest(off, 1)


def test_sysid_chirp_waveform():
    spec = SysidSpec(magnitude=0.3, f_start_hz=0.5, f_stop_hz=5.0, t_rec=20.0, t_fade_in=2.0,
                     t_fade_out=2.0)
    c = make_chirp(spec, 10.0, 60.0)
    assert c.t_rec == 20.0 and c.t_const == pytest.approx(4.0)  # 2 cycles at the start
    t = np.arange(0.0, 40.0, 0.001)
    x = np.array([c(v) for v in t])
    assert np.all(x[(t <= 10.0) | (t > 30.0)] == 0.0)
    assert np.abs(x).max() <= 0.3 + 1e-12 and np.abs(x).max() > 0.29
    # Instantaneous frequency from the zero crossings: f_start in the dwell, ~f_stop at the end.
    zc = t[1:][np.diff(np.signbit(x)) != 0]
    zc = zc[(zc > 10.0) & (zc < 30.0)]
    f = 0.5 / np.diff(zc)
    mid = 0.5 * (zc[1:] + zc[:-1])
    assert np.median(f[(mid > 12) & (mid < 14)]) == pytest.approx(0.5, rel=0.05)
    assert np.median(f[mid > 29.0]) == pytest.approx(5.0, rel=0.1)
    assert np.all(np.diff(f[mid > 14.5]) > -0.05)  # sweeps up


def test_doublet_and_random_manoeuvres_reach_the_stick():
    base = sitl.resolve("no-drop")
    for kind in ("doublet", "random", "chirp"):
        sc = base.with_(duration=60.0, pilot=parse_scenario(
            {"pilot": {"manoeuvres": [kind]}}).pilot)
        f = sitl.simulate(sc, seed=0)
        seg = next(s for s in f.truth["pilot"]["segments"] if s["channel"] == "roll")
        assert seg["kind"] == kind
        t, u, _ = f.channel("roll")
        m = (t > seg["t0"]) & (t < seg["t1"])
        assert np.std(u[m]) > 0.04, kind
        if kind == "random":
            fs = 1 / sc.dt
            fr, p = signal.welch(u[m], fs=fs, nperseg=1024)
            assert p[fr < 1.0].mean() > 10 * p[(fr > 6) & (fr < 20)].mean()


@pytest.mark.parametrize("data, where", [
    ({"wind": {"turbulence": "gale"}}, "wind.turbulence"),
    ({"wind": {"speed": -1}}, "wind.speed"),
    ({"wind": {"gust": 1}}, "wind.gust"),
    ({"pilot": {"manoeuvres": ["loop"]}}, "pilot.manoeuvres"),
    ({"pilot": {"sid_f_start_hz": 5.0, "sid_f_stop_hz": 1.0}}, "sid_f_stop_hz"),
])
def test_bad_wind_and_manoeuvre_keys(data, where):
    with pytest.raises(DataError, match=where):
        parse_scenario(data, "s.toml")


def test_gusty_scenarios_are_bundled():
    names = sitl.list_scenarios()
    assert "gusty" in names and "gusty-drop" in names
    g = sitl.resolve("gusty-drop")
    assert g.wind is not None and g.wind.turbulence == "moderate" and g.drop_time == 90.0
    assert g.pilot.manoeuvres == ("steps", "chirp")
