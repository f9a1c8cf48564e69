"""Multiplicative parameter uncertainty shared by the plant models: factors uniform in [1 - p, 1 + p]."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["check_uncertainty", "factor_array_from_uniforms", "factors_from_uniforms"]


def check_uncertainty(uncertainty: float) -> None:
    """Raise ``ValueError`` unless ``0 <= uncertainty < 1`` (a factor must stay positive)."""
    if not (0.0 <= uncertainty < 1.0):
        raise ValueError(f"uncertainty must be in [0, 1), got {uncertainty!r}")


def factor_array_from_uniforms(uncertainty: float, u: np.ndarray) -> np.ndarray:
    """Factors ``low + (high - low) u`` in ``[1 - p, 1 + p]`` of uniforms ``u`` in [0, 1) (any
    shape): the values ``rng.uniform(1 - p, 1 + p)`` gives for the same draws, bit for bit."""
    check_uncertainty(uncertainty)
    low, high = 1.0 - uncertainty, 1.0 + uncertainty
    return low + (high - low) * np.asarray(u, dtype=float)


def factors_from_uniforms(names: Sequence[str], uncertainty: float, u: np.ndarray) -> dict[str, float]:
    """``{name: factor}`` of :func:`factor_array_from_uniforms`, one uniform per name."""
    draws = factor_array_from_uniforms(uncertainty, u)
    if draws.shape != (len(names),):
        raise ValueError(f"need one uniform per factor ({len(names)}), got shape {draws.shape}")
    return dict(zip(names, (float(v) for v in draws), strict=True))
