"""mavid asks BLAS for one thread before numpy loads, and leaves a user's own setting alone."""

from __future__ import annotations

import os
import subprocess
import sys


def _env_after_import(env: dict[str, str]) -> str:
    code = ("import sys, os; import mavid; assert 'numpy' in sys.modules; "
            "print(os.environ['OPENBLAS_NUM_THREADS'])")
    return subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                          text=True, check=True, timeout=60).stdout.strip()


def test_importing_mavid_first_sets_one_blas_thread_unless_the_user_set_one():
    env = {k: v for k, v in os.environ.items()
           if k not in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")}
    assert _env_after_import(env) == "1"
    assert _env_after_import({**env, "OPENBLAS_NUM_THREADS": "2"}) == "2"
