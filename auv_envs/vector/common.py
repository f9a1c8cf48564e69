"""Pieces shared by the native vector environments."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = ["reset_request"]


def reset_request(
    num_envs: int, seed: int | Sequence[int | None] | None, options: dict[str, Any] | None, env_id: str
) -> tuple[list[int | None], np.ndarray]:
    """Per-row seeds and the reset mask of ``VectorEnv.reset(seed=..., options=...)``.

    Seeds follow Gymnasium's convention: an int ``s`` gives row ``i`` the seed ``s + i``, a
    sequence gives one seed (or ``None``: keep the row's generator) per row. The only option is
    ``reset_mask``, a bool array of ``num_envs`` with at least one ``True``.
    """
    n = num_envs
    if seed is None:
        seeds: list[int | None] = [None] * n
    elif isinstance(seed, int | np.integer) and not isinstance(seed, bool):
        seeds = [int(seed) + i for i in range(n)]
    else:
        seeds = list(seed)
        if len(seeds) != n:
            raise ValueError(f"seed: a sequence must have num_envs = {n} entries, got {len(seeds)}")
    options = dict(options or {})
    mask = options.pop("reset_mask", None)
    if options:
        raise ValueError(f"{env_id} vector reset takes only the option 'reset_mask', got {sorted(options)}")
    if mask is None:
        mask = np.ones(n, dtype=bool)
    elif not (isinstance(mask, np.ndarray) and mask.dtype == np.bool_ and mask.shape == (n,) and mask.any()):
        raise ValueError(f"options['reset_mask'] must be a bool numpy array of shape ({n},) with a True entry")
    return seeds, mask
