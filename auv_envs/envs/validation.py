"""Input checks shared by the environments: clear errors naming what was expected."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["require", "scalar_action"]


def require(ok: bool, message: str, value: object) -> None:
    """Raise ``ValueError(f"{message}, got {value!r}")`` unless ``ok``."""
    if not ok:
        raise ValueError(f"{message}, got {value!r}")


def scalar_action(action: Any) -> float:
    """The scalar normalized action of a ``Box(-1, 1, (1,))`` space, or ValueError naming the
    expected shape and range (NaN/inf and wrong shapes are rejected; range is the env's job)."""
    if type(action) is np.ndarray and action.shape == (1,):  # the fast path of every step
        a = float(action[0])
    else:
        try:
            arr = np.asarray(action, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"action must be a float array of shape (1,) in [-1, 1], got {action!r}") from None
        if arr.shape not in ((1,), ()):
            raise ValueError(f"action must have shape (1,) (values in [-1, 1]), got shape {arr.shape}")
        a = float(arr.reshape(-1)[0])
    if not math.isfinite(a):
        raise ValueError(f"action must be finite, in [-1, 1], shape (1,); got {a}")
    return a
