"""The on-board C core (firmware_module/) from Python: build it, call it, run its targets.

    lib = firmware.core()                      # builds firmware_module/build/host if needed
    rows = lib.run(t_us, u, y, OnlineConfig(), read_at)   # FirmwareEstimate per read index
    ref = firmware.python_reference(t_us, u, y, OnlineConfig(), read_at)   # mavid.online
    firmware.core(double=True)                 # the same C compiled with -DMAVID_DOUBLE=1

Cross targets (Cortex-M7 in QEMU, ATmega2560 in simavr) run a harness with recorded samples
compiled in (`write_samples_header`); `run_target` returns its parsed output. The C core is
the mirror of mavid.online.OnlineEstimator; tests hold the two together.
"""

from __future__ import annotations

import ctypes
import math
import os
import re
import shutil
import struct
import subprocess
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mavid.errors import MavidError
from mavid.online import NOT_IDENTIFIABLE, OnlineConfig, OnlineEstimator

FIRMWARE_DIR = Path(__file__).resolve().parents[2] / "firmware_module"
STATES = {0: NOT_IDENTIFIABLE, 1: "tracking", 2: "holding"}
REASONS = {0: "", 1: "not enough excited samples yet", 2: "sums are singular",
           3: "T^2 estimate <= 0", 4: "T interval still too wide"}
# Relative pivot threshold of the 4x4 solve: Python's 1e-9 is below float32 resolution, where
# a pivot under ~1e-6 of its row already means the solution has no correct digit.
RCOND_FLOAT = 1e-6
RCOND_DOUBLE = 1e-9
NOUT = 16
# QEMU virtual time per instruction is 2^shift ns; SysTick runs at 25 MHz (40 ns), so shift 5
# gives 0.8 ticks per instruction (plat_calibrate measures the exact ratio)
ICOUNT_SHIFT = 5
HARNESS_CHANNELS = 7
CROSS_TOOLS = {"cortex-m7": ("arm-none-eabi-gcc", "qemu-system-arm"),
               "atmega2560": ("avr-gcc", "simavr")}


class FirmwareError(MavidError):
    """The firmware core could not be built or a target run failed."""


def build_dir() -> Path:
    """Where builds go: $MAVID_FIRMWARE_BUILD or firmware_module/build."""
    return Path(os.environ.get("MAVID_FIRMWARE_BUILD", FIRMWARE_DIR / "build"))


def _make(target: str, build: Path, **variables: str) -> None:
    if not (FIRMWARE_DIR / "Makefile").is_file():
        raise FirmwareError(f"firmware sources not found at {FIRMWARE_DIR} (needs a source "
                            "checkout of mavid)")
    if shutil.which("make") is None:
        raise FirmwareError("`make` is not installed: cannot build firmware_module")
    args = ["make", "-s", "-C", str(FIRMWARE_DIR), target, f"BUILD={build}"]
    args += [f"{k}={v}" for k, v in variables.items()]
    proc = subprocess.run(args, capture_output=True, text=True)
    if proc.returncode != 0:
        raise FirmwareError(f"building firmware_module ({target}) failed:\n{proc.stderr[-3000:]}")


def config_params(config: OnlineConfig, rcond: float) -> np.ndarray:
    """The mavid_params numbers of an OnlineConfig (warmup None -> -1 = 6/bandwidth)."""
    return np.array([config.bandwidth, config.forgetting_time, config.excitation,
                     config.excitation_time, -1.0 if config.warmup is None else config.warmup,
                     config.min_info, config.max_rel_ci, rcond, config.delay, config.noise_var],
                    dtype=np.float64)


@dataclass
class FirmwareEstimate:
    """One read-out of the core; numbers NaN when not identifiable (float32 or float64)."""

    t: float
    state: str
    reason: str
    T: float
    zeta: float
    k: float
    bias: float
    T_ci: tuple[float, float]
    zeta_ci: tuple[float, float]
    k_ci: tuple[float, float]
    n_eff: float

    @property
    def valid(self) -> bool:
        return self.state != NOT_IDENTIFIABLE


@dataclass
class RunCounts:
    """mavid_update return codes over a run, and the guards' counters."""

    first: int
    used: int
    gated: int
    nonfinite: int
    badtime: int
    coefficient_updates: int


class CoreLib:
    """ctypes binding of build/host/libmavid_id(_double).so (flat arrays, no struct mirrors)."""

    def __init__(self, path: Path, double: bool):
        self.path = path
        self.double = double
        self.rcond = RCOND_DOUBLE if double else RCOND_FLOAT
        lib = ctypes.CDLL(str(path))
        dp = ctypes.POINTER(ctypes.c_double)
        up = ctypes.POINTER(ctypes.c_uint64)
        ip = ctypes.POINTER(ctypes.c_int64)
        lib.mavid_host_run.argtypes = [dp, ctypes.c_int64, up, dp, dp, ctypes.c_int64, ip, dp,
                                       ip]
        lib.mavid_host_run.restype = ctypes.c_int
        lib.mavid_host_coefficients.argtypes = [dp, ctypes.c_uint32, dp]
        lib.mavid_host_exp_neg.argtypes = [ctypes.c_int64, dp, dp, dp]
        lib.mavid_host_exp_neg.restype = None
        lib.mavid_host_paper.argtypes = [ctypes.c_int64, up, dp, dp, ctypes.c_double, dp]
        lib.mavid_host_paper.restype = None
        self._lib = lib

    @staticmethod
    def _p(a: np.ndarray, ctype):
        return a.ctypes.data_as(ctypes.POINTER(ctype))

    def sizes(self) -> dict[str, int]:
        """sizeof of mavid_real, mavid_chan, mavid_shared, mavid_paper [bytes]."""
        lib = self._lib
        return {"real": lib.mavid_host_real_size(), "chan": lib.mavid_host_chan_size(),
                "shared": lib.mavid_host_shared_size(), "paper": lib.mavid_host_paper_size()}

    def run(self, t_us: np.ndarray, u: np.ndarray, y: np.ndarray,
            config: OnlineConfig | None = None, read_at: Sequence[int] | None = None,
            rcond: float | None = None) -> tuple[list[FirmwareEstimate], RunCounts]:
        """Feed samples (t_us uint64 microseconds) through one channel; read the estimate after
        each index in read_at (default: the last sample)."""
        cfg = config or OnlineConfig()
        t_us = np.ascontiguousarray(t_us, dtype=np.uint64)
        u = np.ascontiguousarray(u, dtype=np.float64)
        y = np.ascontiguousarray(y, dtype=np.float64)
        if not (t_us.shape == u.shape == y.shape and t_us.ndim == 1):
            raise FirmwareError("t_us, u and y must be 1-D arrays of equal length")
        idx = np.asarray([t_us.size - 1] if read_at is None else read_at, dtype=np.int64)
        if idx.size and (np.any(np.diff(idx) < 0) or idx[0] < 0 or idx[-1] >= t_us.size):
            raise FirmwareError("read_at must be ascending sample indices")
        out = np.full((idx.size, NOUT), np.nan)
        counts = np.zeros(8, dtype=np.int64)
        params = config_params(cfg, self.rcond if rcond is None else rcond)
        rc = self._lib.mavid_host_run(self._p(params, ctypes.c_double), t_us.size,
                                      self._p(t_us, ctypes.c_uint64), self._p(u, ctypes.c_double),
                                      self._p(y, ctypes.c_double), idx.size,
                                      self._p(idx, ctypes.c_int64),
                                      self._p(out, ctypes.c_double),
                                      self._p(counts, ctypes.c_int64))
        if rc != 0:
            raise FirmwareError(f"the core rejected the configuration {cfg}")
        rows = [FirmwareEstimate(o[0], STATES[int(o[1])], REASONS[int(o[2])], o[3], o[4], o[5],
                                 o[6], (o[7], o[8]), (o[9], o[10]), (o[11], o[12]), o[13])
                for o in out]
        c = [int(v) for v in counts]
        return rows, RunCounts(c[0], c[1], c[2], c[3], c[4], c[7])

    def coefficients(self, h_us: int, config: OnlineConfig | None = None) -> dict[str, float]:
        """The cached per-step coefficients for a step of h_us microseconds."""
        out = np.zeros(13)
        params = config_params(config or OnlineConfig(), self.rcond)
        self._lib.mavid_host_coefficients(self._p(params, ctypes.c_double), int(h_us),
                                          self._p(out, ctypes.c_double))
        names = ("m00", "p01", "p10", "m11", "g0", "g1", "r0", "r1", "cy0", "cy1", "lf", "le",
                 "ome")
        return dict(zip(names, (float(v) for v in out), strict=True))

    def exp_neg(self, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The core's own e^-a and 1 - e^-a (a >= 0)."""
        a = np.ascontiguousarray(a, dtype=np.float64)
        e, om = np.empty_like(a), np.empty_like(a)
        self._lib.mavid_host_exp_neg(a.size, self._p(a, ctypes.c_double),
                                     self._p(e, ctypes.c_double), self._p(om, ctypes.c_double))
        return e, om

    def paper(self, t_us: np.ndarray, u: np.ndarray, y: np.ndarray,
              det_rtol: float | None = None) -> dict[str, float]:
        """The streaming paper accumulator over all samples: the five sums, p1, p2, T, zeta."""
        t_us = np.ascontiguousarray(t_us, dtype=np.uint64)
        u = np.ascontiguousarray(u, dtype=np.float64)
        y = np.ascontiguousarray(y, dtype=np.float64)
        out = np.zeros(14)
        rtol = (1e-12 if self.double else 1e-5) if det_rtol is None else det_rtol
        self._lib.mavid_host_paper(t_us.size, self._p(t_us, ctypes.c_uint64),
                                   self._p(u, ctypes.c_double), self._p(y, ctypes.c_double),
                                   rtol, self._p(out, ctypes.c_double))
        names = ("Saa", "Sbb", "Sab", "Saz", "Sbz", "Szz", "M", "p1", "p2", "det", "T", "zeta",
                 "state", "reason")
        return dict(zip(names, (float(v) for v in out), strict=True))


_CACHE: dict[tuple[Path, bool], CoreLib] = {}


def core(double: bool = False) -> CoreLib:
    """The host build of the core (float32, or the double-precision reference), built if
    missing or older than its sources."""
    build = build_dir()
    key = (build, double)
    if key not in _CACHE:
        _make("host", build)
        name = "libmavid_id_double.so" if double else "libmavid_id.so"
        _CACHE[key] = CoreLib(build / "host" / name, double)
    return _CACHE[key]


def long_flight_binaries() -> tuple[Path, Path]:
    """(float, double) builds of firmware_module/host/long_flight.c."""
    build = build_dir()
    _make("host", build)
    return build / "host" / "long_flight", build / "host" / "long_flight_double"


def to_us(t: np.ndarray, epoch_us: int = 0) -> np.ndarray:
    """Seconds -> uint64 microseconds (+ epoch): the core never sees time as a float."""
    return np.round(np.asarray(t, dtype=np.float64) * 1e6).astype(np.uint64) + np.uint64(epoch_us)


def python_reference(t_us: np.ndarray, u: np.ndarray, y: np.ndarray,
                     config: OnlineConfig | None = None,
                     read_at: Sequence[int] | None = None) -> list:
    """mavid.online.OnlineEstimator on the same samples (time relative to the first sample,
    so float64 keeps microsecond steps exact); estimates after each index in read_at."""
    t_us = np.asarray(t_us, dtype=np.uint64)
    t = (t_us - t_us[0]).astype(np.float64) * 1e-6
    est = OnlineEstimator(config or OnlineConfig())
    want = [t_us.size - 1] if read_at is None else list(read_at)
    rows, j = [], 0
    for i, (ti, ui, yi) in enumerate(zip(t.tolist(), np.asarray(u, float).tolist(),
                                         np.asarray(y, float).tolist(), strict=True)):
        est.update(ti, ui, yi)
        while j < len(want) and want[j] == i:
            rows.append(est.estimate())
            j += 1
    return rows


# -- cross targets ------------------------------------------------------------------------------
def missing_tools(target: str) -> list[str]:
    """Executables a cross target needs that are not on PATH."""
    return [t for t in CROSS_TOOLS[target] if shutil.which(t) is None]


@dataclass
class HarnessSamples:
    """What write_samples_header compiled in: per channel the stick and response as int16
    with scale (and offset for y), uniform steps dt_us from t0_us."""

    u: np.ndarray  # (channels, n) float64, as the harness reconstructs them (float32 math)
    y: np.ndarray
    t0_us: int
    dt_us: int
    read_every: int
    config: OnlineConfig


def write_samples_header(path: Path, channels: Sequence[tuple[np.ndarray, np.ndarray]],
                         dt_us: int, t0_us: int = 1_700_000_000_000_000, read_every: int = 1000,
                         config: OnlineConfig | None = None) -> HarnessSamples:
    """Write samples.h for harness.c: channels = [(u, y), ...] (HARNESS_CHANNELS of them,
    equal lengths), quantised to int16 with a per-channel float32 scale/offset."""
    cfg = config or OnlineConfig()
    n = min(len(u) for u, _ in channels)
    nch = len(channels)
    uq = np.zeros((nch, n), np.int16)
    yq = np.zeros((nch, n), np.int16)
    us, ys, yo = [], [], []
    u_rec = np.zeros((nch, n))
    y_rec = np.zeros((nch, n))
    for c, (u, y) in enumerate(channels):
        u = np.asarray(u[:n], float)
        y = np.asarray(y[:n], float)
        off = np.float32(0.5 * (y.max() + y.min()))
        su = np.float32(max(np.abs(u).max(), 1e-9) / 32000.0)
        sy = np.float32(max(np.abs(y - off).max(), 1e-9) / 32000.0)
        uq[c] = np.round(u / su).astype(np.int16)
        yq[c] = np.round((y - off) / sy).astype(np.int16)
        us.append(su)
        ys.append(sy)
        yo.append(off)
        u_rec[c] = (uq[c].astype(np.float32) * su).astype(np.float64)
        y_rec[c] = (yq[c].astype(np.float32) * sy + off).astype(np.float64)

    def floats(v) -> str:
        return ", ".join(f"{float(x):.9e}f" for x in v)

    def ints(a: np.ndarray) -> str:
        flat = a.ravel().tolist()
        return ",\n".join(", ".join(str(v) for v in flat[i:i + 24])
                          for i in range(0, len(flat), 24))

    # One array per channel and signal: avr-gcc limits an object to 32 KiB, and reads
    # flash beyond 64 KiB with far pointers (PLAT_RD16 takes the symbol itself).
    arrays = "\n".join(
        f"static const int16_t H_{s}Q{c}[{n}] PLAT_ROM = {{\n{ints(q[c])}\n}};"
        for s, q in (("U", uq), ("Y", yq)) for c in range(nch))
    u_cases = "\n".join(f"    case {c}: return PLAT_RD16(H_UQ{c}, i);" for c in range(nch))
    y_cases = "\n".join(f"    case {c}: return PLAT_RD16(H_YQ{c}, i);" for c in range(nch))
    text = f"""/* Generated by mavid.bench.firmware_driver: {nch} x {n} samples. */
#define H_NCH {nch}
#define H_N {n}u
#define H_T0_US {int(t0_us)}ull
#define H_DT_US {int(dt_us)}u
#define H_READ_EVERY {int(read_every)}u
#define H_BANDWIDTH {cfg.bandwidth!r}f
#define H_FORGETTING {cfg.forgetting_time!r}f
{arrays}
static const float H_USCALE[{nch}] = {{{floats(us)}}};
static const float H_YSCALE[{nch}] = {{{floats(ys)}}};
static const float H_YOFF[{nch}] = {{{floats(yo)}}};
static int16_t h_u(int c, uint32_t i)
{{
    switch (c) {{
{u_cases}
    }}
    return 0;
}}
static int16_t h_y(int c, uint32_t i)
{{
    switch (c) {{
{y_cases}
    }}
    return 0;
}}
static float h_uscale(int c) {{ return H_USCALE[c]; }}
static float h_yscale(int c) {{ return H_YSCALE[c]; }}
static float h_yoff(int c) {{ return H_YOFF[c]; }}
"""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not path.is_file() or path.read_text() != text:
        path.write_text(text)
    return HarnessSamples(u_rec, y_rec, int(t0_us), int(dt_us), int(read_every), cfg)


@dataclass
class HarnessEstimate:
    channel: int
    index: int
    state: int
    reason: int
    values: dict[str, float]  # T zeta k bias T_lo T_hi n_eff (float32 widened)
    bits: tuple[int, ...]  # the raw float32 bit patterns, for bit-exact comparison


@dataclass
class HarnessOutput:
    """Parsed harness output of one target."""

    target: str
    estimates: list[HarnessEstimate] = field(default_factory=list)
    counts: dict[int, dict[str, int]] = field(default_factory=dict)
    costs: dict[str, dict[str, float]] = field(default_factory=dict)
    calibration: int = 0
    sizes: dict[str, int] = field(default_factory=dict)
    raw: str = ""

    def final(self) -> dict[int, HarnessEstimate]:
        """The last estimate of each channel."""
        return {e.channel: e for e in self.estimates}


_ANSI = re.compile(r"\x1b\[[0-9;]*m")
EST_FIELDS = ("T", "zeta", "k", "bias", "T_lo", "T_hi", "n_eff")


def parse_harness(target: str, text: str) -> HarnessOutput:
    """Parse harness.c's line protocol (simavr's colour codes and '.' line ends tolerated)."""
    out = HarnessOutput(target, raw=text)
    done = False
    for line in _ANSI.sub("", text).replace(".\n", "\n").splitlines():
        f = line.strip().rstrip(".").split()
        if not f:
            continue
        if f[0] == "EST" and len(f) == 12:
            bits = tuple(int(v, 16) for v in f[5:12])
            vals = {n: struct.unpack("<f", struct.pack("<I", b))[0]
                    for n, b in zip(EST_FIELDS, bits, strict=True)}
            out.estimates.append(HarnessEstimate(int(f[1]), int(f[2]), int(f[3]), int(f[4]),
                                                 vals, bits))
        elif f[0] == "CNT" and len(f) == 6:
            out.counts[int(f[1])] = dict(zip(("used", "gated", "nonfinite", "badtime"),
                                             map(int, f[2:]), strict=True))
        elif f[0] == "COST" and f[1] == "empty":
            out.costs["empty"] = {"ticks": float(f[2])}
        elif f[0] == "COST" and len(f) == 6:
            total = int(f[2]) * 2**32 + int(f[3])
            count = int(f[4])
            out.costs[f[1]] = {"mean": total / count if count else math.nan, "count": count,
                               "max": float(f[5])}
        elif f[0] == "CAL":
            out.calibration = int(f[1])
        elif f[0] == "SIZE":
            out.sizes = {f[i]: int(f[i + 1]) for i in range(1, len(f) - 1, 2)}
        elif f[0] == "DONE":
            done = True
    if not done:
        raise FirmwareError(f"{target} harness did not finish; output tail:\n{text[-2000:]}")
    return out


def build_target(target: str, samples_header: Path) -> Path:
    """Build the harness (and the core alone) for 'host', 'cortex-m7' or 'atmega2560' in the
    directory of samples_header; returns the executable/ELF."""
    make_target = {"host": None, "cortex-m7": "m7", "atmega2560": "avr"}[target]
    d = Path(samples_header).parent
    if make_target is None:
        _make(f"{d}/harness_host", build_dir(), SAMPLES=str(samples_header))
        return d / "harness_host"
    missing = missing_tools(target)
    if missing:
        raise FirmwareError(f"{target}: missing {', '.join(missing)} (run "
                            "firmware_module/scripts/install-cross.sh)")
    _make(make_target, build_dir(), SAMPLES=str(samples_header))
    return d / ("harness_m7.elf" if target == "cortex-m7" else "harness_avr.elf")


def run_target(target: str, exe: Path, timeout: float = 120.0) -> HarnessOutput:
    """Run a built harness: natively, in QEMU (mps2-an500, -icount shift=0, semihosting) or in
    simavr (atmega2560 at 16 MHz)."""
    if target == "host":
        cmd = [str(exe)]
    elif target == "cortex-m7":
        cmd = ["qemu-system-arm", "-M", "mps2-an500", "-cpu", "cortex-m7", "-nographic",
               "-monitor", "none", "-serial", "none", "-icount", f"shift={ICOUNT_SHIFT}",
               "-semihosting-config", "enable=on,target=native", "-kernel", str(exe)]
    else:
        cmd = ["simavr", "-m", "atmega2560", "-f", "16000000", str(exe)]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired as exc:
        raise FirmwareError(f"{target} harness timed out after {timeout:.0f} s") from exc
    text = proc.stdout + proc.stderr
    if proc.returncode != 0:
        raise FirmwareError(f"{target} harness exited with {proc.returncode}:\n{text[-2000:]}")
    return parse_harness(target, text)


def section_sizes(target: str, obj: Path) -> dict[str, int]:
    """.text/.data/.bss (+ .rodata) bytes of an object or ELF, from binutils `size -A`."""
    tool = {"cortex-m7": "arm-none-eabi-size", "atmega2560": "avr-size", "host": "size"}[target]
    proc = subprocess.run([tool, "-A", str(obj)], capture_output=True, text=True)
    if proc.returncode != 0:
        raise FirmwareError(f"{tool} failed on {obj}: {proc.stderr}")
    sizes: dict[str, int] = {}
    for line in proc.stdout.splitlines():
        f = line.split()
        if len(f) >= 2 and f[0].startswith(".") and f[1].isdigit():
            key = f[0]
            for base in (".text", ".rodata", ".data", ".bss"):
                if key == base or key.startswith(base + "."):
                    sizes[base] = sizes.get(base, 0) + int(f[1])
    return sizes


# -- the standard cross-target run (tests and `mavid bench firmware`) ---------------------------
NAN_AT = (1, 1 / 3)  # harness.c: channel 1 gets a NaN response at sample N/3 ...
DUP_AT = (2, 1 / 2)  # ... and channel 2 a duplicate timestamp at N/2


def standard_samples(directory: Path | None = None, n: int = 6000) -> tuple[Path, HarnessSamples]:
    """samples.h of HARNESS_CHANNELS channels from SITL recordings: the six channels of a
    payload-drop flight (seed 0) and the pitch channel of a second flight (seed 1), n samples
    at 200 Hz each."""
    import sitl  # sitl is part of the repository; imported here to keep mavid's core light

    d = Path(directory) if directory is not None else build_dir() / "cross"
    duration = n * 0.005 + 1.0
    f0 = sitl.simulate("payload-drop", seed=0, duration=duration)
    f1 = sitl.simulate("payload-drop", seed=1, duration=duration)
    chans = [f0.channel(c)[1:] for c in f0.truth["channels"]] + [f1.channel("pitch")[1:]]
    chans = [(u[:n], y[:n]) for u, y in chans[:HARNESS_CHANNELS]]
    path = d / "samples.h"
    return path, write_samples_header(path, chans, dt_us=5000, read_every=1000)


def harness_inputs(hs: HarnessSamples, channel: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t_us, u, y) exactly as harness.c feeds `channel`, corruptions included."""
    n = hs.u.shape[1]
    t_us = np.uint64(hs.t0_us) + np.arange(n, dtype=np.uint64) * np.uint64(hs.dt_us)
    u, y = hs.u[channel].copy(), hs.y[channel].copy()
    if channel == NAN_AT[0]:
        y[n // 3] = np.nan
    if channel == DUP_AT[0]:
        t_us[n // 2] -= np.uint64(hs.dt_us)
    return t_us, u, y


def harness_read_points(hs: HarnessSamples) -> list[int]:
    n = hs.u.shape[1]
    return [i for i in range(n) if (i + 1) % hs.read_every == 0 or i + 1 == n]


def per_call(out: HarnessOutput, name: str, stat: str = "mean") -> float:
    """A COST line converted to instructions (Cortex-M7: QEMU icount, 2^ICOUNT_SHIFT ns per
    instruction against SysTick's 40 ns) or cycles (ATmega2560: Timer1 at clk/1), with the
    empty probe's own cost taken off."""
    ticks = out.costs[name][stat] - out.costs["empty"]["ticks"]
    if out.target == "cortex-m7":
        return ticks * 40.0 / 2**ICOUNT_SHIFT
    return ticks
