"""Sine and cosine of float64 arrays from one ``np.tan`` (for the batched hot paths).

NumPy's float64 ``tan`` is vectorized (SIMD) on this kind of machine where ``sin``/``cos`` are
not: ``np.sin`` costs 10-24 ns per element, ``np.tan`` ~2.4 ns. From ``t = tan(x / 2)`` the
half-angle identities give ``sin x = 2 t / (1 + t^2)`` and ``cos x = (1 - t^2) / (1 + t^2)``,
each within a few ulp of ``np.sin``/``np.cos`` (``tests/test_trig.py`` checks);
``|t| <= 1.7e16`` for any float64 ``x / 2``, so ``t^2`` never overflows. Plain functions of
arrays, no state.
"""

from __future__ import annotations

import numpy as np

__all__ = ["cos_sin_from_half_angle", "sin_from_half_angle"]


def cos_sin_from_half_angle(half: np.ndarray, cos_out: np.ndarray, sin_out: np.ndarray) -> None:
    """``cos(2 h)`` and ``sin(2 h)`` of the array ``half = h`` into ``cos_out``/``sin_out``.

    With ``D = 2 / (1 + t^2)``: ``cos = D - 1``, ``sin = t D`` (one ``tan`` and five array
    operations cost a third of ``np.cos`` plus ``np.sin``). ``half`` must not share memory with
    the outputs.
    """
    t, D = np.tan(half, out=sin_out), cos_out  # no temporaries: t and D live in the outputs
    np.multiply(t, t, out=D)
    D += 1.0
    np.divide(2.0, D, out=D)
    t *= D  # sin
    D -= 1.0  # cos


def sin_from_half_angle(half: np.ndarray | float) -> np.ndarray:
    """``sin(2 h)`` of ``half = h`` (array or float), as ``2 t / (1 + t^2)`` with ``t = tan(h)``."""
    t = np.tan(half)
    return 2.0 * t / (1.0 + t * t)
