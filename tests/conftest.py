"""Test-session settings: single-threaded BLAS.

The plants are 3- to 12-dimensional; multi-threaded BLAS only adds scheduling noise on a
shared 2-core machine (a CARE solve was measured 10x slower under load with it). Set before
numpy is first imported by the test modules.
"""

import os

for _name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")
