"""Matrix-free solvers over accumulated sums, written as the on-board C core does them.

Plain Python floats and loops on purpose: this is the reference the C module mirrors
(firmware_module/core), and tests compare it with numpy.linalg.solve.
"""

from __future__ import annotations

import math
from collections.abc import Sequence


def cramer2(saa: float, sbb: float, sab: float, saz: float,
            sbz: float) -> tuple[float, float, float]:
    """The paper's 2x2 system S_aa p1 + S_ab p2 = S_az, S_ab p1 + S_bb p2 = S_bz by Cramer's rule.

    Returns (p1, p2, det). det is 0.0 when the system is singular (p1, p2 are then NaN).
    """
    det = saa * sbb - sab * sab
    if det == 0.0:
        return math.nan, math.nan, 0.0
    return (saz * sbb - sbz * sab) / det, (sbz * saa - saz * sab) / det, det


def solve_small(a: Sequence[Sequence[float]], b: Sequence[float],
                rcond: float = 1e-12) -> list[float] | None:
    """Solve a x = b for a small n x n system by Gaussian elimination with partial pivoting.

    Rows are scaled by their largest entry first so the pivot test is relative. Returns None if
    a pivot falls below rcond times its row scale (singular / ill-conditioned system).
    """
    n = len(b)
    m = [list(map(float, a[i])) + [float(b[i])] for i in range(n)]
    for i in range(n):
        s = max(abs(v) for v in m[i][:n])
        if s == 0.0:
            return None
        inv = 1.0 / s
        m[i] = [v * inv for v in m[i]]
    for c in range(n):
        p = max(range(c, n), key=lambda r: abs(m[r][c]))
        if abs(m[p][c]) <= rcond:
            return None
        if p != c:
            m[c], m[p] = m[p], m[c]
        piv = m[c][c]
        for r in range(c + 1, n):
            f = m[r][c] / piv
            if f != 0.0:
                row_c, row_r = m[c], m[r]
                for j in range(c, n + 1):
                    row_r[j] -= f * row_c[j]
    x = [0.0] * n
    for i in range(n - 1, -1, -1):
        acc = m[i][n]
        for j in range(i + 1, n):
            acc -= m[i][j] * x[j]
        x[i] = acc / m[i][i]
    return x
