"""The at-rest path's shortcuts against the computations they replace: the freed-delay step
from the last step's sums (srivc.delay_freed) against the bordered system solved on the
columns, and the score statistics from the shared sums against the residual columns."""

from __future__ import annotations

import math

import numpy as np

from mavid.identify.problem import Fit, Problem, covariance_matrix
from mavid.identify.srivc import delay_freed, initial_fit, score_tests, srivc
from sitl.experiment import paper_trials


def _at_rest_fit(noise: float, seed: int) -> tuple[Problem, Fit]:
    tr = next(iter(paper_trials(1, noise, seed, 1)))
    prob = Problem(tr.u - tr.u.mean(), tr.y - tr.y.mean(), 0, tr.t.size,
                   float(tr.t[1] - tr.t[0]))
    f = initial_fit(prob, 0.3, False, 0.0)
    g = srivc(prob, Fit(f.theta.copy(), f.rss, 0.0), dmax=0.3, rest=True)
    assert g.converged and g.score_parts is not None
    return prob, g


def test_freed_delay_step_is_the_bordered_solve_on_the_columns():
    for seed in (1, 2, 3):
        prob, g = _at_rest_fit(0.02, seed)
        W, X, Z, r = g.score_parts
        X_, Z_, target, _, _ = g.system  # the step that produced g
        assert X_ is X and Z_ is Z
        w = W[:, 2]  # s F u_d, the delay's column
        Xa, Za = np.column_stack([X, w]), np.column_stack([Z, w])
        th = np.linalg.solve(Za.T @ Xa, Za.T @ target)
        raw = np.linalg.solve(Z.T @ X, Z.T @ target)
        p = delay_freed(g, 0.3, prob.dt)
        assert p is not None
        assert np.allclose(p.theta[:3] - g.theta[:3], th[:3] - raw[:3], rtol=1e-6,
                           atol=1e-12)
        assert math.isclose(p.delay, g.delay - th[-1] / th[2], rel_tol=1e-6, abs_tol=1e-9)
        ref = covariance_matrix(Za, target - Xa @ th, [0, 1, 2, 3, 6], th[2], g.inflation())
        assert np.allclose(p.covariance(), ref, rtol=1e-6, atol=1e-14 * np.abs(ref).max())


def test_score_statistics_from_sums_match_the_residual_columns():
    for noise, seed in ((0.02, 4), (0.05, 5), (0.0, 6)):
        _, g = _at_rest_fit(noise, seed)
        W, X, Z, r = g.score_parts
        got = score_tests(g)
        assert got is not None
        n, p = X.shape
        Wp = W - Z @ np.linalg.solve(X.T @ Z, X.T @ W)
        s = W.T @ r
        rr = float(r @ r)
        floor = 1e-20 * (float(X[:, 2] @ X[:, 2]) / n + rr / n)
        ref = []
        for cols in ([0, 1], [2]):
            G = Wp[:, cols].T @ Wp[:, cols]
            explained = float(s[cols] @ np.linalg.solve(G, s[cols]))
            s2 = max((rr - explained) / (n - p - len(cols)) * g.inflation(), floor)
            ref.append(explained / s2)
        var_delay = s2 / float(Wp[:, 2] @ Wp[:, 2]) / g.theta[2] ** 2
        assert np.allclose(got, ref + [var_delay], rtol=1e-6)
