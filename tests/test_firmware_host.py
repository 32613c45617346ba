"""The on-board C core on the host: built with the project's Makefile, called through ctypes,
held against mavid.online (its specification) and against its own double-precision build.

Tolerances: the double build must match Python to ~1e-9 (same algorithm, same order of
operations); the float32 build within what float32 sums can resolve (see
firmware_module/README.md, "Numerics"): relative 5e-4 on T and k, 2e-3 on zeta.
"""

from __future__ import annotations

import decimal
import math
import shutil
import subprocess

import numpy as np
import pytest

import sitl
from mavid.bench import firmware_driver as firmware
from mavid.identify.linsolve import cramer2
from mavid.identify.paper import smooth, sums
from mavid.online import OnlineConfig, filter_coefficients
from sitl.experiment import paper_trials

pytestmark = pytest.mark.skipif(shutil.which("make") is None or shutil.which("gcc") is None,
                                reason="host C toolchain (make, gcc) not installed")

EPOCH_US = 1_700_000_000_000_000  # absolute Unix time in microseconds: never a float on board
TOL_FLOAT = {"T": 5e-4, "k": 5e-4, "zeta": 2e-3}


@pytest.fixture(scope="module")
def lib() -> firmware.CoreLib:
    return firmware.core()


@pytest.fixture(scope="module")
def libd() -> firmware.CoreLib:
    return firmware.core(double=True)


@pytest.fixture(scope="module")
def recordings() -> list[tuple[str, np.ndarray, np.ndarray, np.ndarray]]:
    """Three SITL flights (different seeds, pilots' references and drop times), every channel
    the pilot excites: (name, t, u, y)."""
    out = []
    for seed in (0, 1, 2):
        f = sitl.simulate("payload-drop", seed=seed, duration=120.0, drop_time=60.0 + 5 * seed)
        for ch in ("roll", "pitch", "altitude", "forward", "lateral"):
            t, u, y = f.channel(ch)
            out.append((f"seed{seed}/{ch}", t, u, y))
    return out


def _read_points(n: int, every: int = 400) -> list[int]:
    return list(range(every - 1, n, every))


RATIOS: list[float] = []  # deviations in standard errors, of the last sigma comparison


def _compare(name, c_rows, py_rows, tol, sigmas=None):
    """Same state at every read-out; where valid, T/zeta/k within tol (relative for T and k,
    absolute for zeta) or, with `sigmas`, within that many of the estimate's own standard
    errors (for ill-conditioned sums, where float32 resolves less than tol)."""
    assert len(c_rows) == len(py_rows)
    n_valid = 0
    worst = dict.fromkeys(("T", "zeta", "k", "bias"), 0.0)
    for c, p in zip(c_rows, py_rows, strict=True):
        assert c.state == p.state, f"{name} t={c.t}: C {c.state} ({c.reason}), Python {p.state}"
        if not p.valid:
            assert math.isnan(c.T)
            continue
        n_valid += 1
        if sigmas is not None:
            for key, ci in (("T", p.T_ci), ("zeta", p.zeta_ci), ("k", p.k_ci)):
                se = (ci[1] - ci[0]) / (2 * 1.959963984540054)
                dev = abs(getattr(c, key) - getattr(p, key))
                assert dev <= max(sigmas * se, tol[key] * abs(getattr(p, key))), \
                    f"{name} t={p.t:.3f}: {key} deviates by {dev:.3g} ({dev / se:.2f} sigma)"
                RATIOS.append(dev / se if se > 0 else 0.0)
            continue
        worst["T"] = max(worst["T"], abs(c.T - p.T) / p.T)
        worst["k"] = max(worst["k"], abs(c.k - p.k) / abs(p.k))
        worst["zeta"] = max(worst["zeta"], abs(c.zeta - p.zeta))
        worst["bias"] = max(worst["bias"], abs(c.bias - p.bias))
        assert abs(c.n_eff - p.n_eff) <= 1e-4 * p.n_eff + 1e-6
    for key in ("T", "k", "zeta"):
        assert worst[key] <= tol[key], f"{name}: {key} deviates by {worst[key]:.3g}"
    return n_valid, worst


def test_state_fits_128_bytes(lib, libd):
    s = lib.sizes()
    assert s["real"] == 4 and s["chan"] <= 128, s
    assert libd.sizes()["real"] == 8  # the reference build really is double


def test_static_assert_rejects_a_bigger_state(tmp_path):
    """The size limit is enforced at compile time, not only by this test."""
    src = (firmware.FIRMWARE_DIR / "core" / "mavid_id.c").read_text()
    hdr = (firmware.FIRMWARE_DIR / "core" / "mavid_id.h").read_text()
    bigger = hdr.replace("mavid_real syy, u_mean, u_var;", "mavid_real syy, u_mean, u_var, x[3];")
    assert bigger != hdr
    (tmp_path / "mavid_id.h").write_text(bigger)
    (tmp_path / "mavid_id.c").write_text(src)
    proc = subprocess.run(["gcc", "-std=c99", "-c", "-o", str(tmp_path / "x.o"),
                           str(tmp_path / "mavid_id.c")], capture_output=True, text=True)
    assert proc.returncode != 0 and "mavid_static_assert_chan_size" in proc.stderr


def test_core_has_no_globals_and_needs_only_sqrt(tmp_path):
    """No mutable static state (no .data/.bss symbols) and nothing from libm but sqrtf."""
    obj = tmp_path / "core.o"
    subprocess.run(["gcc", "-std=c99", "-O2", "-ffp-contract=off", "-fno-math-errno", "-c",
                    "-o", str(obj), str(firmware.FIRMWARE_DIR / "core" / "mavid_id.c")],
                   check=True)
    nm = subprocess.run(["nm", str(obj)], capture_output=True, text=True, check=True).stdout
    kinds = {ln.split()[-2]: ln.split()[-1] for ln in nm.splitlines() if len(ln.split()) >= 2}
    assert not [name for k, name in kinds.items() if k in "DdBbCGgSs"], nm
    undefined = {ln.split()[-1] for ln in nm.splitlines() if ln.split()[0] == "U"}
    assert undefined <= {"memcpy", "memset", "sqrtf"}, undefined


def test_own_exp_matches_expf(lib):
    a = np.concatenate([np.geomspace(1e-9, 87.0, 4000), np.linspace(0.0, 2.0, 2001)])
    e, om = lib.exp_neg(a)
    a32 = a.astype(np.float32).astype(np.float64)  # the core sees the float32 argument
    ref = np.exp(-a32)
    assert np.all(np.abs(e - ref) <= 2.5e-7 * ref + 1e-45)  # ~2 ulp of float32
    small = a32 < 0.5
    ref_om = -np.expm1(-a32[small])
    assert np.all(np.abs(om[small] - ref_om) <= 2.5e-7 * ref_om)
    assert e[a == 0.0][0] == 1.0 and om[a == 0.0][0] == 0.0


def _coefficients_exact(lam: float, h: float) -> dict[str, decimal.Decimal]:
    """The coefficients in 40-digit decimal arithmetic (standard library)."""
    with decimal.localcontext() as ctx:
        ctx.prec = 40
        lam_d, h_d = decimal.Decimal(lam), decimal.Decimal(h)
        a = lam_d * h_d
        E = (-a).exp()
        g0 = 1 - E * (1 + a)
        return {"g0": g0, "r0": 1 - 2 / a + (2 / a + 1) * E, "m00": -g0,
                "m11": E * (1 - a) - 1, "p01": E * h_d, "p10": -E * lam_d * a,
                "g1": lam_d * a * E, "r1": g0 / h_d}


@pytest.mark.parametrize("h_us", [1, 10, 100, 2500, 5000, 20000, 100000, 300000, 700000,
                                  3_000_000])
def test_filter_coefficients_against_high_precision(lib, h_us):
    """Every cached coefficient to ~1e-6 relative, for lam*h from 3e-6 to 9; the naive float32
    formulas would cancel catastrophically at small lam*h."""
    cfg = OnlineConfig(bandwidth=3.0)
    got = lib.coefficients(h_us, cfg)
    ref = _coefficients_exact(3.0, h_us * 1e-6)
    for key, v in ref.items():
        assert abs(got[key] - float(v)) <= 1.5e-6 * abs(float(v)), (key, got[key], float(v))
    # The Python reference agrees at practical steps (below lam*h ~ 1e-3 its double formula
    # and its a^2/6 branch lose digits: the core's series does not).
    if 3.0 * h_us * 1e-6 >= 5e-3:
        py = filter_coefficients(3.0, h_us * 1e-6)
        assert abs(py[6] - float(ref["r0"])) <= 1e-6 * float(ref["r0"])


def test_naive_float32_ramp_coefficient_would_be_wrong():
    """Why the core uses a series: 1 - 2/a + (2/a + 1) e^-a in float32 at a = lam*h = 0.0075
    (3 rad/s, 400 Hz) has no correct digit."""
    a = np.float32(0.0075)
    naive = np.float32(1) - np.float32(2) / a + (np.float32(2) / a + np.float32(1)) * np.exp(-a)
    exact = float(_coefficients_exact(3.0, 0.0025)["r0"])
    assert abs(float(naive) - exact) > 0.1 * exact


def test_double_build_mirrors_python_exactly(libd, recordings):
    """Same filter, sums, gating and elimination as mavid.online: equal to rounding."""
    for name, t, u, y in recordings:
        t_us = firmware.to_us(t, EPOCH_US)
        read = _read_points(t.size)
        c_rows, _ = libd.run(t_us, u, y, read_at=read)
        py_rows = firmware.python_reference(t_us, u, y, read_at=read)
        _compare(name, c_rows, py_rows, {"T": 1e-9, "k": 1e-9, "zeta": 1e-9})


def _mirrored(lib, libd, recordings, config_for) -> None:
    """Both builds against mavid.online with config_for(y) on the first five recordings."""
    for name, t, u, y in recordings[:5]:
        cfg = config_for(y)
        t_us = firmware.to_us(t, EPOCH_US)
        read = _read_points(t.size)
        py_rows = firmware.python_reference(t_us, u, y, cfg, read)
        _compare(name, libd.run(t_us, u, y, cfg, read)[0], py_rows,
                 {"T": 1e-9, "k": 1e-9, "zeta": 1e-9})
        _compare(name, lib.run(t_us, u, y, cfg, read)[0], py_rows, TOL_FLOAT)


def test_configured_delay_is_mirrored(lib, libd, recordings):
    """OnlineConfig.delay (first-order F u(t - d) = F u - d sF u) in both builds."""
    cfg = OnlineConfig(delay=0.06)
    _mirrored(lib, libd, recordings, lambda y: cfg)
    # and it changes the answer (the test would pass trivially if the delay were dropped)
    _, t, u, y = recordings[0]
    t_us = firmware.to_us(t, EPOCH_US)
    assert abs(lib.run(t_us, u, y, cfg)[0][0].T - lib.run(t_us, u, y)[0][0].T) > 1e-3


def test_noise_compensated_read_out_is_mirrored(lib, libd, recordings):
    """OnlineConfig.noise_var (the bias-compensated read-out: the filter's exact white-noise
    moments removed from the forgotten sums) in both builds."""
    _mirrored(lib, libd, recordings,
              lambda y: OnlineConfig(delay=0.05, noise_var=float(np.var(np.diff(y))) / 2))
    _, t, u, y = recordings[0]
    t_us = firmware.to_us(t, EPOCH_US)
    plain = lib.run(t_us, u, y, OnlineConfig(delay=0.05))[0][0]
    comp = lib.run(t_us, u, y, OnlineConfig(delay=0.05, noise_var=1e-4))[0][0]
    assert abs(comp.T - plain.T) > 1e-5  # it changes the answer
    with pytest.raises(firmware.FirmwareError):
        lib.run(t_us, u, y, OnlineConfig(noise_var=-1.0))


def test_float32_core_matches_python_on_sitl_recordings(lib, recordings):
    n_valid_total = 0
    for name, t, u, y in recordings:
        t_us = firmware.to_us(t, EPOCH_US)
        read = _read_points(t.size)
        c_rows, counts = lib.run(t_us, u, y, read_at=read)
        py_rows = firmware.python_reference(t_us, u, y, read_at=read)
        n_valid, worst = _compare(name, c_rows, py_rows, TOL_FLOAT)
        assert worst["bias"] <= 2e-3 * (np.ptp(y) + 1e-9), name
        n_valid_total += n_valid
        assert counts.coefficient_updates == 1  # uniform steps: computed once, then cached
    assert n_valid_total >= 100  # the comparison covers real claims, not only refusals


def test_float32_core_matches_python_on_paper_trials(lib, libd):
    """The paper's 8 s single-step trials make ill-conditioned sums (cond(R) up to ~6e5 just
    after the step: k and bias hardly separable), where float32 resolves the estimate only to
    about its own standard error at worst (measured: 1.42 sigma on the smooth-stick operator
    trials; median 0.0014 sigma)."""
    cfg = OnlineConfig(bandwidth=4.0, forgetting_time=5.0, min_info=100.0)
    valid = 0
    RATIOS.clear()
    for tr in paper_trials(25, noise=0.01):
        t_us = firmware.to_us(tr.t, EPOCH_US)
        read = _read_points(tr.t.size, 200)
        py_rows = firmware.python_reference(t_us, tr.u, tr.y, cfg, read)
        _compare(tr.name, libd.run(t_us, tr.u, tr.y, cfg, read)[0], py_rows,
                 {"T": 1e-9, "k": 1e-9, "zeta": 1e-9})
        valid += _compare(tr.name, lib.run(t_us, tr.u, tr.y, cfg, read)[0], py_rows,
                          TOL_FLOAT, sigmas=2.0)[0]
    assert valid >= 25
    print(f"median {np.median(RATIOS):.3g} sigma, worst {max(RATIOS):.3g}")
    assert np.median(RATIOS) <= 0.05  # the typical read-out agrees far better than the worst


def test_paper_sums_accumulator_matches_the_paper_method(lib, libd):
    """The streaming 3-sample window gives paper.sums over every interior sample, and
    Cramer's rule the same p1, p2."""
    for tr in paper_trials(10, noise=0.0):
        ys = smooth(tr.y, 5)
        S = sums(ys, tr.u, 0.005, np.arange(1, ys.size - 1))
        p1, p2, _ = cramer2(S["Saa"], S["Sbb"], S["Sab"], S["Saz"], S["Sbz"])
        t_us = firmware.to_us(tr.t, EPOCH_US)
        d = libd.paper(t_us, tr.u, ys)
        f = lib.paper(t_us, tr.u, ys)
        assert d["M"] == f["M"] == S["M"]
        for key in ("Saa", "Sbb", "Saz", "Sbz", "Szz"):
            assert d[key] == pytest.approx(S[key], rel=1e-10)
            assert f[key] == pytest.approx(S[key], rel=2e-5)
        assert d["p1"] == pytest.approx(p1, rel=1e-9) and d["p2"] == pytest.approx(p2, rel=1e-9)
        assert f["T"] == pytest.approx(math.sqrt(p1), rel=1e-4)
        assert f["zeta"] == pytest.approx(p2 / (2 * math.sqrt(p1)), rel=1e-4)


def test_nan_inf_and_bad_timestamps_are_ignored_and_counted(lib, libd, recordings):
    _, t, u, y = recordings[1]
    t_us = firmware.to_us(t, EPOCH_US)
    u, y = u.copy(), y.copy()
    rng = np.random.default_rng(3)
    bad = rng.choice(np.arange(10, t.size), 40, replace=False)
    y[bad[:15]] = np.nan
    u[bad[15:25]] = np.inf
    y[bad[25:30]] = -np.inf
    dup = bad[30:] + 1
    t_us[dup] = t_us[dup - 1]  # radio duplicates: equal timestamps
    read = _read_points(t.size)
    c_rows, counts = lib.run(t_us, u, y, read_at=read)
    assert counts.nonfinite == 30 and counts.badtime == len(set(dup.tolist()) - set(bad[:30]))
    py_rows = firmware.python_reference(t_us, u, y, read_at=read)
    _compare("corrupted", c_rows, py_rows, TOL_FLOAT)
    _compare("corrupted", libd.run(t_us, u, y, read_at=read)[0], py_rows,
             {"T": 1e-9, "k": 1e-9, "zeta": 1e-9})
    assert all(math.isfinite(r.T) for r in c_rows if r.valid)


def test_irregular_steps_and_dropouts_match_python(lib, recordings):
    """Jittered timestamps recompute the cached coefficients every sample; a 0.5 s dropout
    is just a long step."""
    _, t, u, y = recordings[6]
    rng = np.random.default_rng(7)
    t_us = firmware.to_us(t, EPOCH_US) + rng.integers(0, 800, t.size).astype(np.uint64)
    keep = np.ones(t.size, bool)
    keep[5000:5100] = False
    t_us, u, y = t_us[keep], u[keep], y[keep]
    read = _read_points(t_us.size)
    c_rows, counts = lib.run(t_us, u, y, read_at=read)
    assert counts.coefficient_updates > t_us.size // 2
    _compare("jitter", c_rows, firmware.python_reference(t_us, u, y, read_at=read), TOL_FLOAT)


def test_refusals_agree_with_python(lib):
    """Still stick, a response that does not depend on the input (singular sums), and
    unphysical fits (p1 <= 0): same state and reason as Python."""
    n = 6000
    t_us = firmware.to_us(np.arange(n) * 0.005, EPOCH_US)
    rng = np.random.default_rng(11)
    u_steps = np.repeat(rng.uniform(-0.5, 0.5, n // 200 + 1), 200)[:n]
    cases = {"still": (np.zeros(n), rng.normal(0, 0.1, n)),
             "zero response": (u_steps, np.zeros(n))}
    for seed in range(6):
        r = np.random.default_rng(seed)
        cases[f"noise{seed}"] = (u_steps, r.normal(0, 1.0, n))
    reasons = set()
    for name, (u, y) in cases.items():
        c = lib.run(t_us, u, y)[0][0]
        p = firmware.python_reference(t_us, u, y)[0]
        assert c.state == p.state, name
        if not p.valid:
            reasons.add(c.reason)
            assert c.reason.split()[0:2] == p.reason.split()[0:2], (name, c.reason, p.reason)
    assert {"not enough excited samples yet", "sums are singular"} <= reasons


def test_24_hours_at_400_hz_float32_does_not_drift(tmp_path):
    """34.56 M samples through the float32 core end on the double build's estimate, every
    hourly read-out agrees equally well (no growth), the sums stay bounded, and the last ten
    minutes through mavid.online give the same answer (forgetting: only the recent past
    counts)."""
    exe_f, exe_d = firmware.long_flight_binaries()
    tail = tmp_path / "tail.bin"
    pf = subprocess.Popen([str(exe_f), "24", str(tail)], stdout=subprocess.PIPE, text=True)
    out_d = subprocess.run([str(exe_d), "24"], capture_output=True, text=True, check=True).stdout
    out_f = pf.communicate(timeout=60)[0]
    assert pf.returncode == 0

    def rows(text):
        return [list(map(float, line.split()[1:])) for line in text.splitlines()
                if line.startswith(("H ", "FINAL "))]

    rf, rd = rows(out_f), rows(out_d)
    assert len(rf) == len(rd) == 24 and "SAMPLES 34560000" in out_f
    for a, b in zip(rf, rd, strict=True):
        hour, state, T, zeta, k, bias, n_eff, max_sum = a[:8]
        assert state == b[1] and state > 0
        assert abs(T - b[2]) <= 2e-4 * b[2], (hour, T, b[2])
        assert abs(zeta - b[3]) <= 5e-4, (hour, zeta, b[3])
        assert abs(k - b[4]) <= 2e-4 * b[4], (hour, k, b[4])
        assert abs(bias - b[5]) <= 1e-3
        assert abs(n_eff - b[6]) <= 1e-3  # the forgotten count is exact to float32
        assert max_sum < 2e4  # bounded by max|term| / (1 - lf)
        assert abs(T - 0.4) < 0.02 and abs(k - 2.0) < 0.03  # and right
    data = np.fromfile(tail, dtype=[("t", "<u8"), ("u", "<f8"), ("y", "<f8")])
    assert data.size == 240000
    py = firmware.python_reference(data["t"], data["u"], data["y"])[0]
    T, zeta, k = rf[-1][2:5]
    assert py.valid and abs(py.T - T) <= 2e-4 * T and abs(py.k - k) <= 2e-4 * k
    assert abs(py.zeta - zeta) <= 5e-4
    Td, zetad, kd = rd[-1][2:5]  # the double build: 24 h vs 10 min differ only by e^-30
    assert abs(py.T - Td) <= 1e-6 * Td and abs(py.k - kd) <= 1e-6 * kd
    assert abs(py.zeta - zetad) <= 1e-6


@pytest.mark.skipif(shutil.which("g++") is None, reason="g++ not installed")
def test_px4_adapter_on_the_host_with_stub_topics(tmp_path):
    """The PX4 module's topic -> channel adapter, compiled with stub uORB structs carrying
    PX4's field names, maps attitude/position/sticks correctly and, driving the core, finds a
    simulated roll channel; the payload-shift decision is the core's."""
    fw = firmware.FIRMWARE_DIR
    core_o = tmp_path / "core.o"
    subprocess.run(["gcc", "-std=c99", "-O2", "-Wall", "-Werror", "-ffp-contract=off",
                    "-fno-math-errno", "-I", str(fw / "core"), "-c", "-o", str(core_o),
                    str(fw / "core" / "mavid_id.c")], check=True)
    exe = tmp_path / "adapter_test"
    proc = subprocess.run(["g++", "-std=c++17", "-O2", "-Wall", "-Wextra", "-Werror",
                           "-ffp-contract=off", "-I", str(fw / "core"), "-I",
                           str(fw / "px4" / "mavid_id"), "-o", str(exe),
                           str(fw / "px4" / "test" / "adapter_test.cpp"), str(core_o), "-lm"],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    run = subprocess.run([str(exe)], capture_output=True, text=True, timeout=30)
    assert run.returncode == 0, run.stdout
    oks = [ln for ln in run.stdout.splitlines() if ln.startswith("OK ")]
    assert len(oks) == 10 and "FAIL" not in run.stdout


_MSG_TYPES = {"bool": "bool", "uint8": "uint8_t", "uint16": "uint16_t", "uint32": "uint32_t",
              "uint64": "uint64_t", "int32": "int32_t", "float32": "float", "float64": "double"}


def _uorb_header(msg_path, topic: str) -> str:
    """A C++ struct for a .msg the way PX4's generator lays it out (fields, then constants
    as static constexpr members), for a syntax check without a PX4 tree."""
    fields, consts = [], []
    for raw in msg_path.read_text().splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        typ, rest = line.split(None, 1)
        base, _, count = typ.partition("[")
        ctype = _MSG_TYPES[base]
        if "=" in rest:
            name, value = (s.strip() for s in rest.split("=", 1))
            consts.append(f"    static constexpr {ctype} {name} = {value};")
        else:
            dim = f"[{count.rstrip(']')}]" if count else ""
            fields.append(f"    {ctype} {rest.strip()}{dim};")
    return ("#pragma once\n#include <uORB/uORB.h>\n"
            f"struct {topic}_s {{\n" + "\n".join(fields + consts) + "\n};\n"
            f"ORB_DECLARE({topic});\n")


@pytest.mark.skipif(shutil.which("g++") is None, reason="g++ not installed")
def test_px4_module_type_checks_against_stub_headers(tmp_path):
    """MavidId.cpp/.hpp compile (-fsyntax-only, -Wall -Werror) against minimal stand-ins of
    the PX4 headers and a struct generated from msg/MavidEstimate.msg: the wrapper uses the
    message's fields, the adapter and the core API consistently. (A real PX4 build is not
    possible here; firmware_module/README.md says how to add the folder to a PX4 tree.)"""
    fw = firmware.FIRMWARE_DIR
    topics = tmp_path / "uORB" / "topics"
    topics.mkdir(parents=True)
    (topics / "mavid_estimate.h").write_text(
        _uorb_header(fw / "px4" / "msg" / "MavidEstimate.msg", "mavid_estimate"))
    proc = subprocess.run(["g++", "-std=c++17", "-fsyntax-only", "-Wall", "-Wextra", "-Werror",
                           "-Wno-unused-parameter", "-I", str(tmp_path), "-I",
                           str(fw / "px4" / "test" / "stubs"), "-I", str(fw / "core"), "-I",
                           str(fw / "px4" / "mavid_id"),
                           str(fw / "px4" / "mavid_id" / "MavidId.cpp")],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-3000:]
