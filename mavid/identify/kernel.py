"""The compiled state-variable-filter bank (mavid/identify/_svfkernel.c) through ctypes.

Built with the package when a C compiler is present (setup.py, optional); without it, or with
MAVID_NO_KERNEL=1 in the environment, the estimators use the numpy/scipy path in
mavid.identify.svf, which stays the reference the tests compare the kernel with. The kernel
exists for speed only (`mavid bench table2` measures both): the same recursions, one call per
filter bank instead of a dozen numpy passes.
"""

from __future__ import annotations

import contextlib
import ctypes
import importlib.util
import os
from collections.abc import Iterator

import numpy as np

_DP = ctypes.c_void_p  # arrays go in as their data addresses (cheapest ctypes conversion)
NCOEF = 18  # Prefilter.kernel_coef's length: the C side checks it
ABI = 3  # mavid_svf_abi() of the sources this module was written for
_lib: ctypes.CDLL | None = None
_tried = False


def _load() -> ctypes.CDLL | None:
    global _lib, _tried
    if _tried:
        return _lib
    _tried = True
    spec = importlib.util.find_spec("mavid.identify._svfkernel")
    if spec is None or not spec.origin:
        return None
    _lib = load_library(spec.origin)
    return _lib


def load_library(path: str) -> ctypes.CDLL | None:
    """The kernel at `path`, or None when it cannot serve: not loadable, a stale build
    missing a symbol, or built from other sources (the numpy path is right, it may not be)."""
    try:
        lib = ctypes.CDLL(path)
        _declare(lib)
    except (OSError, AttributeError):
        return None
    if lib.mavid_svf_ncoef() != NCOEF or lib.mavid_svf_abi() != ABI:
        return None
    return lib


def _declare(lib: ctypes.CDLL) -> None:
    lib.mavid_svf_abi.restype = ctypes.c_int
    for fn in (lib.mavid_svf_foh, lib.mavid_svf_columns):
        fn.restype = None
    lib.mavid_svf_foh.argtypes = [ctypes.c_size_t, _DP, _DP, _DP, _DP, _DP]
    lib.mavid_svf_columns.argtypes = [ctypes.c_size_t, _DP, _DP, _DP, _DP, _DP]
    lib.mavid_solve_sums.restype = ctypes.c_int
    lib.mavid_solve_sums.argtypes = [ctypes.c_size_t, ctypes.c_int, _DP, ctypes.c_ssize_t,
                                     ctypes.c_ssize_t, _DP, ctypes.c_ssize_t, ctypes.c_ssize_t,
                                     _DP, _DP]
    lib.mavid_sim3.restype = None
    lib.mavid_sim3.argtypes = [ctypes.c_size_t, _DP, _DP, _DP, _DP, _DP, ctypes.c_double,
                               ctypes.c_double, _DP]
    lib.mavid_srivc_step.restype = ctypes.c_int
    lib.mavid_srivc_step.argtypes = [ctypes.c_size_t, _DP, _DP, _DP, _DP, ctypes.c_int,
                                     ctypes.c_double, _DP, ctypes.c_int] + [_DP] * 11


_off = 0


def available() -> bool:
    """Whether the compiled kernel is built and not switched off (MAVID_NO_KERNEL=1 or
    inside `disabled()`)."""
    return not _off and os.environ.get("MAVID_NO_KERNEL", "") in ("", "0") and \
        _load() is not None


@contextlib.contextmanager
def disabled() -> Iterator[None]:
    """Run the numpy reference path inside the block (benchmarks and tests compare both)."""
    global _off
    _off += 1
    try:
        yield
    finally:
        _off -= 1


def _p(a: np.ndarray) -> int:
    # A writable array's address through the buffer protocol costs a third of a.ctypes.data
    # (dozens of calls per fit); read-only arrays take the general route.
    try:
        return ctypes.addressof(_CHAR.from_buffer(a))
    except (TypeError, ValueError, BufferError):
        return a.ctypes.data


_CHAR = ctypes.c_char


def _vec(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64)


def foh(coef: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(F v, s F v, s^2 F v) of the linearly interpolated v (coef: Prefilter.kernel_coef)."""
    v = _vec(v)
    n = v.size
    out = np.empty((3, n))
    _lib.mavid_svf_foh(n, _p(coef), _p(v), _p(out[0]), _p(out[1]), _p(out[2]))
    return out[0], out[1], out[2]


class Columns:
    """Buffers for the regressors of one response y, reused call after call (a result is
    valid until the next call)."""

    def __init__(self, y: np.ndarray):
        self.y = _vec(y)
        self.n = self.y.size
        self.X = np.empty((7, self.n))
        self.target = np.empty(self.n)
        self._ptrs = (_p(self.y), _p(self.X), _p(self.target))

    def __call__(self, coef: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Regressors (n x 7: -s^2Fy, -sFy, F u_d, F 1, F delta, sF delta, sF u_d) and F y;
        v = the delayed input of Prefilter.delayed_input (n + 1 samples), coef for its
        fraction and hold."""
        v = _vec(v)
        if v.size != self.n + 1:
            raise ValueError("the delayed input needs n + 1 samples")
        py, px, pt = self._ptrs
        _lib.mavid_svf_columns(self.n, _p(coef), py, _p(v), px, pt)
        return self.X.T, self.target


def solve_sums(Z: np.ndarray, X: np.ndarray, target: np.ndarray) -> np.ndarray | None:
    """problem.solve_sums in one call (same scaling and pivot rule); None when singular."""
    n, p = X.shape
    if Z.shape != X.shape or not 1 <= p <= 8 or Z.dtype != np.float64 or X.dtype != np.float64:
        raise ValueError("solve_sums needs two float64 n x p arrays, p <= 8")
    target = _vec(target)
    theta = np.empty(p)
    zr, zc = (s // 8 for s in Z.strides)
    xr, xc = (s // 8 for s in X.strides)
    rc = _lib.mavid_solve_sums(n, p, _p(Z), zr, zc, _p(X), xr, xc, _p(target), _p(theta))
    return theta if rc == 0 else None


def simulate(phi: np.ndarray, vectors: tuple[np.ndarray, np.ndarray, np.ndarray],
             v: np.ndarray, x0: tuple[float, float]) -> np.ndarray:
    """First state of x[k+1] = phi x[k] + c0 v[k] + c1 v[k+1] + c2 v[k+2], x[0] = x0, over
    v's first len(v) - 1 steps (vectors: mavid.lti2.input_vectors)."""
    v = _vec(v)
    phi = _vec(phi)
    c0, c1, c2 = (_vec(c) for c in vectors)
    y = np.empty(v.size - 1)
    _lib.mavid_sim3(y.size, _p(phi), _p(c0), _p(c1), _p(c2), _p(v), float(x0[0]),
                    float(x0[1]), _p(y))
    return y


class SrivcStep:
    """Workspace for mavid_srivc_step over one response y (see Problem.srivc_step)."""

    def __init__(self, y: np.ndarray):
        self.y = _vec(y)
        n = self.n = self.y.size
        self.X7 = np.empty((7, n))
        self.work = np.empty((5, n))  # target, xhat, f0, f1, f2
        self._fixed = (_p(self.y), _p(self.X7)) + tuple(_p(w) for w in self.work)

    def __call__(self, coef: np.ndarray, v: np.ndarray, theta: np.ndarray, rest: bool,
                 ub: float, xsim: np.ndarray | None, free_delay: bool):
        """(th, cost, X n x p, Z n x p, r, left-out columns n x 3); th is None when the sums
        are singular. X, Z, r are fresh arrays; the left-out columns (F delta, sF delta,
        sF u_d) a copy, for an at-rest step with the delay fixed only (else None)."""
        v = _vec(v)
        if v.size != self.n + 1:
            raise ValueError("the delayed input needs n + 1 samples")
        theta = _vec(theta)
        xs = _vec(xsim) if xsim is not None else None
        n = self.n
        # One fresh block for what the caller keeps: Xs, Zs (7 x n each), r, th, cost.
        block = np.empty(15 * n + 8)
        base = _p(block)
        Xs, Zs = block[: 7 * n].reshape(7, n), block[7 * n : 14 * n].reshape(7, n)
        r, th, cost = block[14 * n : 15 * n], block[15 * n : 15 * n + 7], block[15 * n + 7 :]
        py, px7, pt, pxh, pf0, pf1, pf2 = self._fixed
        p = _lib.mavid_srivc_step(n, _p(coef), py, _p(v), _p(theta), int(rest), float(ub),
                                  _p(xs) if xs is not None else None, int(free_delay), px7, pt,
                                  pxh, pf0, pf1, pf2, base, base + 56 * n, base + 112 * n,
                                  base + 120 * n, base + 120 * n + 56)
        if p < 0:
            return None, float(cost[0]), None, None, None, None
        # The left-out columns serve only the at-rest, fixed-delay step's score tests.
        W = self.X7[4:7].T.copy() if rest and not free_delay else None
        return th[:p], float(cost[0]), Xs[:p].T, Zs[:p].T, r, W
