"""One BLAS thread per process, set before numpy loads (imported first by mavid and sitl).

mavid's matrices are small (a few states; least squares over a few columns), where OpenBLAS's
threads only wait on each other, and on a busy machine on the other processes: measured at a
load of 13 on 2 cores, scipy.linalg.expm of a 6 x 6 matrix took 1.35 ms with OpenBLAS's
default threads and 23 us with one, and one silent-drop flight with its analysis 77 s
against 13 s. A value the user set stays; when numpy was imported before mavid, this has no
effect.
"""

from __future__ import annotations

import os

VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def limit_blas_threads() -> None:
    """Ask the BLAS libraries for one thread unless the environment already says otherwise."""
    for name in VARIABLES:
        os.environ.setdefault(name, "1")


limit_blas_threads()
