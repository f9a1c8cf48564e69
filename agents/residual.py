"""Residual agents: a learned correction added to a classical controller's action.

Residual policy learning (Johannink et al., *Residual Reinforcement Learning for Robot Control*,
2019; Silver et al., *Residual Policy Learning*, 2018): the applied action is

    a = clip(a_base + scale * a_agent, -1, 1)

with ``a_base`` the action of a baseline controller of :mod:`baselines` (built on the env's
*nominal* model, as when it runs alone) and ``a_agent`` in [-1, 1] the network's; ``scale`` is
the agent's authority as a fraction of the normalized action range (0.25: a quarter of the
BAUV's 60 deg bias limit). A zero network output reproduces the baseline exactly, so training
starts from the baseline's behaviour instead of from a random policy.

The base controller runs as it would alone: its integrator, estimator and adaptive laws see the
observations and assume that *its* action was applied (an output-feedback base predicts the
plant with its own bias); the agent learns its correction in that loop, and evaluation runs the
same loop (:class:`agents.policy.LearnedPolicy` with a :class:`Residual`). The agent's feature
memory records the agent's own action ``a_agent``, in training and in evaluation alike.

:class:`Residual` is the setting (saved in the agent metadata as ``residual``), and
:class:`ResidualWrapper` the training-side wrapper (below the feature wrapper: the base reads
the env's raw observations).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

from auv_envs.settings import SettingError, check_real

__all__ = ["Residual", "ResidualWrapper", "combine"]

_FIELDS = ("base", "scale", "design")


@dataclass(frozen=True)
class Residual:
    """A residual agent's base controller and authority (JSON-serializable).

    ``base``: a :func:`baselines.make` name; ``scale`` in (0, 2]: the network's share of the
    normalized action range; ``design``: the base's design keywords (validated by its design
    dataclass when it is built; empty: the reference design).
    """

    base: str
    scale: float = 0.25
    design: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        import baselines

        if not isinstance(self.base, str) or self.base not in baselines.names():
            raise SettingError(f"residual.base must be one of {baselines.names()}, got {self.base!r}")
        object.__setattr__(self, "scale", check_real("residual.scale", self.scale, 0.0, 2.0, low_open=True))
        if not isinstance(self.design, Mapping) or not all(isinstance(k, str) for k in self.design):
            raise SettingError(f"residual.design must be a mapping of design keywords, got {self.design!r:.80}")
        object.__setattr__(self, "design", dict(self.design))

    def to_dict(self) -> dict[str, Any]:
        return {"base": self.base, "scale": self.scale, "design": dict(self.design)}

    @classmethod
    def from_dict(cls, data: Any) -> Residual:
        """The setting of a metadata ``residual`` mapping (SettingError naming a bad or unknown field)."""
        if not isinstance(data, Mapping):
            raise SettingError(f"residual must be a mapping of {list(_FIELDS)}, got {type(data).__name__}")
        unknown = sorted(str(k) for k in data if k not in _FIELDS)
        if unknown:
            raise SettingError(f"residual: unknown field(s) {unknown}; valid: {list(_FIELDS)}")
        if "base" not in data:
            raise SettingError("residual.base is missing (the baseline controller the agent corrects)")
        return cls(**data)

    def build(self, env: gym.Env) -> Any:
        """The base controller for ``env`` (its nominal model), a :class:`baselines.base.Policy`."""
        import baselines

        # The env settings the base needs (e.g. lqi-output's observation="output"): a base built on
        # another env would silently be another controller (lqi-output on full state is lqi).
        config = getattr(env.unwrapped, "config", None)
        for key, value in baselines.policy_class(self.base).env_kwargs.items():
            if getattr(config, key, value) != value:
                found = getattr(config, key)
                need = f"{key}={value!r}"
                raise SettingError(f"residual.base {self.base!r} needs the env setting {need}, the env has {found!r}")
        try:
            return baselines.make(self.base, env, **self.design)
        except TypeError as err:  # an unknown design keyword: bad input, said as a setting error
            raise SettingError(f"residual.design: {err}") from None


def combine(base_action: np.ndarray, agent_action: np.ndarray, scale: float) -> np.ndarray:
    """The applied normalized action ``clip(a_base + scale a_agent, -1, 1)`` (float64).

    ``base_action`` is the base's ``predict`` output (in the action space, float32), in training
    and evaluation alike, so both compute the same numbers."""
    return np.clip(np.asarray(base_action, dtype=np.float64) + scale * agent_action, -1.0, 1.0)


class ResidualWrapper(gym.Wrapper):
    """Training-side wrapper: the action taken is the agent's correction of the base controller's.

    ``last_base_action`` and ``last_applied_action`` are the normalized actions of the last step.
    """

    def __init__(self, env: gym.Env, residual: Residual | Mapping[str, Any]) -> None:
        super().__init__(env)
        self.residual = residual if isinstance(residual, Residual) else Residual.from_dict(residual)
        self.base = self.residual.build(env)
        self._observation: np.ndarray | None = None
        self.last_base_action: np.ndarray | None = None
        self.last_applied_action: np.ndarray | None = None

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict]:
        obs, info = self.env.reset(**kwargs)
        self.base.reset()
        self._observation = np.asarray(obs)
        return obs, info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        if self._observation is None:
            raise RuntimeError("step() before reset(): call reset() first")
        base_action, _ = self.base.predict(self._observation)
        agent_action = np.clip(np.asarray(action, dtype=np.float64).reshape(base_action.shape), -1.0, 1.0)
        applied = combine(base_action, agent_action, self.residual.scale)
        obs, reward, terminated, truncated, info = self.env.step(applied.astype(self.action_space.dtype))
        self._observation = np.asarray(obs)
        self.last_base_action, self.last_applied_action = base_action, applied
        return obs, reward, terminated, truncated, info
