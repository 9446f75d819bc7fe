"""Test-session set-up: one BLAS / OpenMP thread per test process.

The tests' linear algebra is small (spectra, 2x2 to 80x80 Kalman steps, least squares on a few
parameters): a multi-threaded BLAS only adds thread start-up and spin-waits, which on a shared
two-core machine made ``tests/test_sysid_gyro.py tests/test_sysid_knows.py`` take 46 s instead of
16 s. Set before numpy is imported (OpenBLAS reads it when it loads); subprocesses the tests start
inherit it. The report's figure workers limit themselves anyway (:mod:`tiltlog.parallel`);
``tests/test_parallel.py`` sets other values to see that they do.
"""

from __future__ import annotations

import os
import sys

BLAS_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "BLIS_NUM_THREADS")

if "numpy" not in sys.modules:  # too late otherwise: say nothing, change nothing
    for _var in BLAS_THREAD_VARS:
        os.environ.setdefault(_var, "1")
