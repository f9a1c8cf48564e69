"""Timing helper shared by the benchmark scripts (run them from the repository root)."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np


def best_time(
    fn: Callable[[], object], number: int, repeats: int = 7, clock: Callable[[], float] = time.process_time
) -> float:
    """Best (smallest) mean time of ``number`` calls over ``repeats`` repeats [s].

    Process CPU time by default, not wall time: on the shared machine other jobs take the
    cores for whole time slices, which inflates wall-clock figures without changing the work
    done; the minimum over repeats is the least disturbed measurement.
    """
    best = np.inf
    for _ in range(repeats):
        t0 = clock()
        for _ in range(number):
            fn()
        best = min(best, (clock() - t0) / number)
    return best
