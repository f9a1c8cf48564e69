"""The policy interface shared by every baseline controller and learned agent.

A policy is built from an environment (its *nominal* model, action scaling, decision
interval) plus design parameters, and acts like a stable-baselines3 model:

    action, state = policy.predict(observation, state=None, episode_start=None, deterministic=True)

* ``observation`` is one observation (``obs_dim``,) or a batch (``n, obs_dim``); the action
  has the same leading shape, in the environment's own action space (normalized to [-1, 1]).
* Controllers are dynamic (integrators, filters, adaptive estimates): ``predict`` is one
  controller step, so call it exactly once per environment step. The internal state is kept
  per batch row inside the policy; rows where ``episode_start`` is true are reset first.
  ``reset()`` resets every row (use it with single observations and ``episode_start=None``).
* The returned ``state`` is ``None`` (the internal state stays in the policy), as for
  stable-baselines3's non-recurrent policies, so ``evaluate_policy(policy, env)`` works.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import gymnasium as gym
import numpy as np

__all__ = ["Policy", "ControllerState"]

ControllerState = dict[str, np.ndarray]


class Policy(ABC):
    """Base class: batching, per-row internal state, episode-start resets, action checks.

    Subclasses implement :meth:`initial_state` (arrays with leading dimension ``n``) and
    :meth:`act` (observations ``(n, obs_dim)`` and the state dict, updated in place, to
    actions ``(n, act_dim)``), and may read ``self.env`` (the unwrapped environment) only
    for its nominal model, action scaling and decision interval.
    """

    #: Name under which :func:`baselines.make` creates the policy.
    name: str = ""
    #: Environment keywords the policy needs (e.g. ``{"observation": "output"}`` for the
    #: output-feedback controllers); the evaluation script builds the env with them.
    env_kwargs: dict[str, Any] = {}  # read-only class-level declaration

    def __init__(self, env: gym.Env) -> None:
        self.env = env.unwrapped
        self.observation_space = env.observation_space
        self.action_space = env.action_space
        if not isinstance(self.action_space, gym.spaces.Box) or not isinstance(self.observation_space, gym.spaces.Box):
            raise TypeError("policies need Box observation and action spaces")
        self._obs_shape = tuple(self.observation_space.shape)
        self._action_low = np.asarray(self.action_space.low, dtype=float)
        self._action_high = np.asarray(self.action_space.high, dtype=float)
        self._action_dtype = self.action_space.dtype
        self._state: ControllerState | None = None
        self._n = 0
        #: Counters of numerical events (solver failures, fallbacks, ...) for diagnostics.
        self.diagnostics: dict[str, Any] = {}

    # ---------------------------------------------------------------- to implement
    @abstractmethod
    def initial_state(self, n: int) -> ControllerState:
        """Internal state of ``n`` independent controllers at an episode start."""

    @abstractmethod
    def act(self, observation: np.ndarray, state: ControllerState) -> np.ndarray:
        """Actions ``(n, act_dim)`` for observations ``(n, obs_dim)``; updates ``state`` in place."""

    # ---------------------------------------------------------------- public API
    @property
    def internal_state(self) -> ControllerState | None:
        """The per-row controller state (arrays with leading dimension n) after the last
        ``predict``, for diagnostics and plots (e.g. the SDRE slack); ``None`` before the first."""
        return self._state

    def reset(self) -> None:
        """Forget the internal state of every row (the next call starts episodes)."""
        self._state = None
        self._n = 0

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, None]:
        """One controller step; stable-baselines3's signature. Returns ``(action, None)``."""
        obs = np.asarray(observation, dtype=float)
        batched = obs.ndim == len(self._obs_shape) + 1
        if obs.shape[batched:] != self._obs_shape or obs.ndim not in (len(self._obs_shape), len(self._obs_shape) + 1):
            raise ValueError(
                f"observation must have shape {self._obs_shape} or (n, {', '.join(map(str, self._obs_shape))}); "
                f"got {obs.shape}"
            )
        if not np.isfinite(obs).all():
            raise ValueError("observation contains NaN or inf")
        obs2 = obs if batched else obs[None]
        n = obs2.shape[0]
        if self._state is None or self._n != n:
            self._state, self._n = self.initial_state(n), n
        elif episode_start is not None:
            starts = np.asarray(episode_start, dtype=bool).reshape(-1)
            if starts.shape != (n,):
                raise ValueError(f"episode_start must have {n} entries, got shape {np.shape(episode_start)}")
            if starts.any():
                fresh = self.initial_state(n)
                for key, value in self._state.items():
                    value[starts] = fresh[key][starts]
        actions = np.asarray(self.act(obs2, self._state), dtype=float).reshape(n, -1)
        if not np.isfinite(actions).all():  # a controller bug, never a silent NaN action
            raise FloatingPointError(f"{self!r} produced a non-finite action; diagnostics: {self.diagnostics}")
        # Into the action space (the actuator limit); np.minimum/maximum are cheaper than np.clip.
        actions = np.minimum(np.maximum(actions, self._action_low), self._action_high).astype(self._action_dtype)
        return (actions if batched else actions[0]), None

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r})"
