"""A trained stable-baselines3 model as a :class:`baselines.base.Policy`.

The policy replays, per batch row, exactly what training put between the environment and
the network: the :class:`agents.features.FeatureMap` (with its memory), then the frozen
observation normalization of ``VecNormalize`` if training used it, then the network's
deterministic action. A recurrent agent (sb3-contrib's RecurrentPPO) also keeps its LSTM's
hidden and cell states per row (``lstm_hidden``, ``lstm_cell``: ``(n, layers, size)``), zero
at an episode start, as RecurrentPPO's own ``predict`` does (it multiplies the states by
``1 - episode_start``). If the evaluation env's physical control limit differs from the
training env's, the normalized action is rescaled so that the *physical* control is the one
the network meant (``a_eval = a_train * limit_train / limit_eval``, then clipped).

A residual agent (:mod:`agents.residual`) adds its network's action, times the residual's
``scale``, to the action of its base controller, which the policy builds on the evaluation
env's nominal model and drives with its own ``predict`` (its rows start with this policy's).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from agents.features import FeatureMap
from agents.residual import Residual, combine
from auv_envs.settings import SettingError, check_real
from baselines.base import ControllerState, Policy

__all__ = ["LearnedPolicy", "check_normalization"]


def _check_vector(name: str, values: Any, dim: int, low: float | None = None) -> np.ndarray:
    if not isinstance(values, list | tuple | np.ndarray) or len(values) != dim:
        raise SettingError(f"{name} must be a list of {dim} numbers (one per feature), got {values!r:.80}")
    return np.array([check_real(f"{name}[{i}]", v, low) for i, v in enumerate(values)], dtype=np.float64)


def check_normalization(stats: Any, dim: int) -> dict[str, Any] | None:
    """Frozen VecNormalize statistics of the metadata, validated for ``dim`` features (or None).

    Refused with SettingError naming the field: a non-mapping, non-finite values, a negative
    variance or count, ``epsilon``/``clip_obs`` <= 0, a length other than ``dim``.
    """
    if stats is None:
        return None
    if not isinstance(stats, dict):
        raise SettingError(f"normalization must be null or a mapping, got {type(stats).__name__}")
    norm_obs = stats.get("norm_obs", True)
    if not isinstance(norm_obs, bool):
        raise SettingError(f"normalization.norm_obs must be true or false, got {norm_obs!r}")
    if "epsilon" in stats or norm_obs:
        check_real("normalization.epsilon", stats.get("epsilon"), 0.0, low_open=True)
    if norm_obs:
        _check_vector("normalization.mean", stats.get("mean"), dim)
        _check_vector("normalization.var", stats.get("var"), dim, low=0.0)
        check_real("normalization.clip_obs", stats.get("clip_obs"), 0.0, low_open=True)
        if "count" in stats:
            check_real("normalization.count", stats["count"], 0.0)
    if "return_mean" in stats or "return_var" in stats or "return_count" in stats:
        check_real("normalization.return_mean", stats.get("return_mean"))
        check_real("normalization.return_var", stats.get("return_var"), 0.0)
        check_real("normalization.return_count", stats.get("return_count"), 0.0)
    return stats


class LearnedPolicy(Policy):
    """A learned agent with the baselines' interface (``predict``, ``reset``, batching)."""

    name = "agent"

    def __init__(
        self,
        env: gym.Env,
        model: Any,
        feature_map: FeatureMap,
        normalization: dict[str, Any] | None = None,
        control_limit: float | None = None,
        label: str = "agent",
        residual: Residual | None = None,
    ) -> None:
        super().__init__(env)
        expected = (feature_map.obs_dim,)
        if tuple(self.observation_space.shape) != expected:
            raise ValueError(
                f"the agent was trained on observations of shape {expected}, the env gives "
                f"{self.observation_space.shape} (observation mode {getattr(self.env, 'observation_mode', '?')!r})"
            )
        if tuple(self.action_space.shape) != (feature_map.act_dim,):
            raise ValueError(f"the agent acts in shape ({feature_map.act_dim},), the env in {self.action_space.shape}")
        env_T = getattr(self.env, "T", None)
        if env_T is not None and not np.isclose(float(env_T), feature_map.T, rtol=1e-9):
            raise ValueError(
                f"the agent was trained with decision interval T = {feature_map.T} s, the env has {env_T} s"
            )
        self.model = model
        self.feature_map = feature_map
        # (layers, 1, size) for a RecurrentPPO policy (sb3-contrib); None for the feed-forward ones
        self._lstm_shape = getattr(getattr(model, "policy", None), "lstm_hidden_state_shape", None)
        #: Whether the network is recurrent (its LSTM states are part of the per-row state).
        self.recurrent = self._lstm_shape is not None
        self.label = label
        #: The residual setting and the base controller it corrects (None: a plain agent).
        self.residual = residual
        self.base = residual.build(env) if residual is not None else None
        if self.base is not None:  # the agent counts nothing itself: its diagnostics are its base's
            self.diagnostics = self.base.diagnostics
        #: Set by :func:`agents.load`: the training env id and the keywords an evaluation env needs.
        self.env_id: str | None = getattr(getattr(self.env, "spec", None), "id", None)
        self.env_kwargs: dict[str, Any] = {}
        self.metadata: dict[str, Any] = {}
        env_limit = getattr(self.env, "control_limit", None)
        self.action_scale = 1.0
        if control_limit is not None:
            # a negative limit would flip the sign of every action: refused, not applied
            control_limit = check_real("control_limit", control_limit, 0.0, low_open=True, unit="rad")
        if control_limit is not None and env_limit is not None:
            self.action_scale = control_limit / check_real("env control_limit", env_limit, 0.0, low_open=True)
        normalization = check_normalization(normalization, feature_map.dim)
        #: The training env's physical control for action 1 [rad], as given (:meth:`for_env` reuses it).
        self.training_control_limit = control_limit
        if normalization is not None and not normalization.get("norm_obs", True):
            normalization = None  # VecNormalize scaled only the rewards: the observations pass unchanged
        self.normalization = normalization
        if normalization is not None:
            self._mean = np.asarray(normalization["mean"], dtype=np.float64)
            self._std = np.sqrt(np.asarray(normalization["var"], dtype=np.float64) + float(normalization["epsilon"]))
            self._clip_obs = float(normalization["clip_obs"])

    def initial_state(self, n: int) -> ControllerState:
        state = self.feature_map.initial_state(n)
        if self.recurrent:
            layers, _, size = self._lstm_shape
            state["lstm_hidden"] = np.zeros((n, layers, size), dtype=np.float32)
            state["lstm_cell"] = np.zeros((n, layers, size), dtype=np.float32)
        if self.base is not None:
            # 1 for the rows that start an episode in the next call (the base class re-initializes
            # the state of every starting row): the base controller's episode_start.
            state["base_start"] = np.ones(n)
        return state

    def network_input(self, observation: np.ndarray, state: ControllerState) -> np.ndarray:
        """The network's input for raw observations ``(n, obs_dim)`` (updates the feature memory)."""
        features = self.feature_map.features(observation, state)
        if self.normalization is None:
            return features
        # The same arithmetic as VecNormalize.normalize_obs (float64 statistics).
        return np.clip((features - self._mean) / self._std, -self._clip_obs, self._clip_obs)

    def act(self, observation: np.ndarray, state: ControllerState) -> np.ndarray:
        features = self.network_input(observation, state)
        if self.recurrent:
            # SB3's layout is (layers, rows, size). The base class has already zeroed the states of
            # the rows that start an episode, so no row starts here.
            lstm = (state["lstm_hidden"].swapaxes(0, 1), state["lstm_cell"].swapaxes(0, 1))
            starts = np.zeros(len(observation), dtype=bool)
            actions, (hidden, cell) = self.model.predict(features, lstm, starts, deterministic=True)
            state["lstm_hidden"][...] = np.asarray(hidden).swapaxes(0, 1)
            state["lstm_cell"][...] = np.asarray(cell).swapaxes(0, 1)
        else:
            actions, _ = self.model.predict(features, deterministic=True)
        actions = np.asarray(actions, dtype=np.float64).reshape(len(observation), -1)
        # The memory records the network's clipped action (for a residual agent: its correction), as
        # the feature wrapper does in training.
        self.feature_map.record_action(actions, state)
        if self.action_scale != 1.0:
            actions = actions * self.action_scale
        # The base steps last, on finite actions only: a refused step leaves every state as it was.
        if self.base is not None and np.isfinite(actions).all():
            starts = state["base_start"] > 0.0
            base_actions, _ = self.base.predict(observation, episode_start=starts)
            state["base_start"] = np.zeros(len(observation))
            actions = combine(base_actions, actions, self.residual.scale)
        return actions

    def reset(self) -> None:
        super().reset()
        if self.base is not None:
            self.base.reset()

    def for_env(self, env: gym.Env) -> LearnedPolicy:
        """This agent for ``env`` (e.g. the evaluation's scenario env): the same network, features and
        normalization, the control-limit compensation for ``env``'s limit and, for a residual agent,
        its base designed on ``env``'s nominal model (and accepting ``env``'s observations)."""
        policy = LearnedPolicy(
            env,
            self.model,
            self.feature_map,
            normalization=self.normalization,
            control_limit=self.training_control_limit,
            label=self.label,
            residual=self.residual,
        )
        policy.env_id, policy.env_kwargs, policy.metadata = self.env_id, dict(self.env_kwargs), self.metadata
        return policy

    def __repr__(self) -> str:
        if self.residual is not None:
            return f"LearnedPolicy({self.label!r}, residual on {self.residual.base!r})"
        return f"LearnedPolicy({self.label!r})"
