"""What a learned agent sees: the observation features, computed identically in training and deployment.

A :class:`FeatureMap` turns the environment's raw observations into the network's input and
keeps a small per-row memory (previous heading, error integral, previous action, a stack of
the last ``n_stack`` feature frames). The same vectorized code runs inside
:class:`FeatureWrapper` (one env, training) and inside :class:`agents.policy.LearnedPolicy`
(a batch of rows, evaluation), so a reloaded agent sees bit for bit what it saw in training.

Output feedback (``observation="output"``, chapters 5-6: only the heading is measured) is
handled by default by *frame stacking* of these features (``n_stack=4``): the policy stays a
plain MLP whose memory is an explicit, documented per-row state like the baselines' filters.
``train.py --algo recurrent-ppo`` (sb3-contrib's RecurrentPPO) uses one frame instead and
lets an LSTM be the memory.

Kinds (``FeatureMap.kind``):

* ``"bauv-tracking"`` (``BAUVYaw-v0``): per frame, all dimensionless,

  ====================  ===========================================================
  ``v / v_scale``        sway velocity (state mode only), ``v_scale`` = 0.05 m/s
  ``r / rate_scale``     yaw rate (state mode) or the backward difference
                         ``(psi_k - psi_{k-1}) / T`` (output mode), ``rate_scale`` = 0.05 rad/s
  ``e_cmd / e_scale``    ``psi_cmd - psi``: error to the command r(kT) = y_m[(k+1)T]
  ``e_ref / e_scale``    ``psi_ref - psi``: error to the reference-model output y_m(kT)
  ``w / rate_scale``     command rate ``(psi_cmd - psi_ref) / T``, the turn feed-forward
  ``z / (e_scale s)``    error integral ``z_k = z_{k-1} + T e_ref``, clipped to +-``integral_limit``
  ``a_{k-1}``            previous normalized action
  ====================  ===========================================================

  with ``e_scale`` = 10 deg. Only differences of headings enter, so the features do not
  grow during a 360 deg turn. The integral gives the policy the means to cancel the
  constant fin-force offset ``d_u`` whatever the plant's gain (integral action).
* ``"dive-tracking"`` (``DivePlane-v0``): per frame ``w / 0.2 m/s``, ``q / 0.1 rad/s``,
  ``(z_r - z) / depth_scale`` (1 m), ``theta / 0.2 rad``, ``(U - 2 m/s) / 0.5 m/s``, the
  depth-error integral ``int (z_r - z) dt / (depth_scale 10 s)`` (clipped to
  +-``integral_limit``) and the previous action: the integral cancels the trim offset
  of W != B.
* ``"raw"`` (any other env): the raw observation and the previous action per frame.

Every feature is clipped to +-``clip`` (default 10) so an unseen transient cannot feed the
network values far outside its training range.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import Any

import gymnasium as gym
import numpy as np

from auv_envs.settings import SettingError, check_choice, check_int, check_real
from auv_envs.units import DEG

__all__ = ["FEATURE_KINDS", "FeatureMap", "FeatureWrapper", "default_feature_map"]

FEATURE_KINDS = ("bauv-tracking", "dive-tracking", "raw")
_DIVE_FIELDS = ("w", "q", "z", "theta", "z_ref", "U")
_BAUV_FIELDS = {
    "state": ("v", "r", "psi", "psi_cmd", "psi_ref"),
    "output": ("psi", "psi_cmd", "psi_ref"),
}


@dataclass(frozen=True)
class FeatureMap:
    """Configuration of the features (JSON-serializable; saved in the agent metadata)."""

    kind: str = "raw"
    obs_dim: int = 1
    act_dim: int = 1
    T: float = 1.0
    n_stack: int = 1
    observation_mode: str = ""
    v_scale: float = 0.05
    rate_scale: float = 0.05
    e_scale: float = 10.0 * DEG
    integral_limit: float = 5.0
    depth_scale: float = 1.0
    clip: float = 10.0

    def __post_init__(self) -> None:
        check_choice("features.kind", self.kind, FEATURE_KINDS)
        if self.kind == "bauv-tracking":
            check_choice("features.observation_mode (bauv-tracking)", self.observation_mode, tuple(_BAUV_FIELDS))
        elif not isinstance(self.observation_mode, str):
            raise SettingError(f"features.observation_mode must be a string, got {self.observation_mode!r}")
        check_int("features.obs_dim", self.obs_dim, 1, 10_000)
        check_int("features.act_dim", self.act_dim, 1, 100)
        check_int("features.n_stack", self.n_stack, 1, 1_000)
        check_real("features.T", self.T, 0.0, low_open=True, unit="s")
        for name in ("v_scale", "rate_scale", "e_scale", "integral_limit", "depth_scale", "clip"):
            check_real(f"features.{name}", getattr(self, name), 0.0, low_open=True)

    # ------------------------------------------------------------------ sizes
    @property
    def frame_dim(self) -> int:
        if self.kind == "bauv-tracking":
            return (7 if self.observation_mode == "state" else 6) + self.act_dim - 1
        if self.kind == "dive-tracking":
            return 6 + self.act_dim
        return self.obs_dim + self.act_dim

    @property
    def dim(self) -> int:
        return self.frame_dim * self.n_stack

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> FeatureMap:
        """The map of a metadata ``features`` dict (SettingError naming an unknown or bad field)."""
        if not isinstance(data, dict):
            raise SettingError(f"features must be a mapping of FeatureMap fields, got {type(data).__name__}")
        valid = [f.name for f in fields(cls)]
        unknown = sorted(set(data) - set(valid))
        if unknown:
            raise SettingError(f"features: unknown field(s) {unknown}; valid: {valid}")
        return cls(**data)

    # ------------------------------------------------------------------ vectorized computation
    def initial_state(self, n: int) -> dict[str, np.ndarray]:
        """Memory of ``n`` rows at an episode start (arrays with leading dimension ``n``)."""
        return {
            "stack": np.zeros((n, self.n_stack, self.frame_dim)),
            "previous_psi": np.full(n, np.nan),
            "integral": np.zeros(n),
            "previous_action": np.zeros((n, self.act_dim)),
        }

    def features(self, observation: np.ndarray, state: dict[str, np.ndarray]) -> np.ndarray:
        """Features ``(n, dim)`` (float32) of raw observations ``(n, obs_dim)``; updates ``state``."""
        obs = np.asarray(observation, dtype=np.float64)
        if self.kind == "bauv-tracking":
            frame = self._bauv_frame(obs, state)
        elif self.kind == "dive-tracking":
            frame = self._dive_frame(obs, state)
        else:
            frame = np.concatenate([obs, state["previous_action"]], axis=1)
        frame = np.clip(frame, -self.clip, self.clip)
        stack = state["stack"]
        stack[:, :-1] = stack[:, 1:].copy()
        stack[:, -1] = frame
        return stack.reshape(len(obs), -1).astype(np.float32)

    def record_action(self, action: np.ndarray, state: dict[str, np.ndarray]) -> None:
        """Remember the applied (clipped) normalized action ``(n, act_dim)`` for the next frame."""
        state["previous_action"][...] = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)

    def _bauv_frame(self, obs: np.ndarray, state: dict[str, np.ndarray]) -> np.ndarray:
        if self.observation_mode == "state":
            v, rate, psi, cmd, ref = obs.T
        else:
            psi, cmd, ref = obs.T
            previous = state["previous_psi"]
            started = np.isfinite(previous)
            rate = np.where(started, psi - np.where(started, previous, 0.0), 0.0) / self.T
            state["previous_psi"] = psi.copy()
        e_cmd, e_ref = cmd - psi, ref - psi
        z = np.clip(
            state["integral"] + self.T * e_ref, -self.integral_limit * self.e_scale, self.integral_limit * self.e_scale
        )
        state["integral"] = z
        columns = [rate / self.rate_scale, e_cmd / self.e_scale, e_ref / self.e_scale]
        columns += [(cmd - ref) / self.T / self.rate_scale, z / self.e_scale]
        if self.observation_mode == "state":
            columns.insert(0, v / self.v_scale)
        return np.concatenate([np.stack(columns, axis=1), state["previous_action"]], axis=1)

    def _dive_frame(self, obs: np.ndarray, state: dict[str, np.ndarray]) -> np.ndarray:
        w, q, z, theta, z_ref, U = obs.T
        e = z_ref - z
        limit = self.integral_limit * self.depth_scale * 10.0  # [m s]: 10 s at the clip level
        integral = np.clip(state["integral"] + self.T * e, -limit, limit)
        state["integral"] = integral
        columns = [
            w / 0.2,
            q / 0.1,
            e / self.depth_scale,
            theta / 0.2,
            (U - 2.0) / 0.5,
            integral / (10.0 * self.depth_scale),
        ]
        return np.concatenate([np.stack(columns, axis=1), state["previous_action"]], axis=1)


def default_feature_map(env: gym.Env, n_stack: int | None = None) -> FeatureMap:
    """The feature map for ``env``: ``bauv-tracking`` (BAUV), ``dive-tracking`` (REMUS), else ``raw``.

    ``n_stack=None`` stacks 1 frame with full-state observations and 4 with output feedback.
    """
    base = env.unwrapped
    obs_dim = int(np.prod(env.observation_space.shape))
    act_dim = int(np.prod(env.action_space.shape))
    fields = tuple(getattr(base, "observation_fields", ()))
    T = float(getattr(base, "T", getattr(base, "dt", 1.0)))
    mode = next((m for m, f in _BAUV_FIELDS.items() if f == fields), "")
    kind = "bauv-tracking" if mode else ("dive-tracking" if fields == _DIVE_FIELDS else "raw")
    if n_stack is None:
        n_stack = 4 if (mode == "output" or getattr(base, "observation_mode", "") == "output") else 1
    return FeatureMap(kind=kind, obs_dim=obs_dim, act_dim=act_dim, T=T, n_stack=n_stack, observation_mode=mode)


class FeatureWrapper(gym.Wrapper):
    """Training-side wrapper: the env's observations replaced by :class:`FeatureMap` features."""

    def __init__(
        self, env: gym.Env, feature_map: FeatureMap | dict[str, Any] | None = None, n_stack: int | None = None
    ) -> None:
        """``feature_map=None``: :func:`default_feature_map` of ``env`` (with ``n_stack``), so a zoo yml's
        ``env_wrapper: agents.features.FeatureWrapper`` builds the features train.py uses; a dict is
        read with :meth:`FeatureMap.from_dict`."""
        if feature_map is None:
            feature_map = default_feature_map(env, None if n_stack is None else check_int("n_stack", n_stack, 1, 1_000))
        elif isinstance(feature_map, dict):
            feature_map = FeatureMap.from_dict(feature_map)
        elif n_stack is not None:
            raise SettingError("FeatureWrapper: give n_stack or a feature_map, not both")
        if not isinstance(feature_map, FeatureMap):
            raise SettingError(f"feature_map must be a FeatureMap, a mapping of its fields or None: {feature_map!r}")
        super().__init__(env)
        self.feature_map = feature_map
        bound = feature_map.clip
        self.observation_space = gym.spaces.Box(-bound, bound, shape=(feature_map.dim,), dtype=np.float32)
        self._memory = feature_map.initial_state(1)

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict]:
        obs, info = self.env.reset(**kwargs)
        self._memory = self.feature_map.initial_state(1)
        return self.feature_map.features(np.asarray(obs)[None], self._memory)[0], info

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        act = np.asarray(action, dtype=np.float64).reshape(1, -1)
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.feature_map.record_action(act, self._memory)
        return self.feature_map.features(np.asarray(obs)[None], self._memory)[0], reward, terminated, truncated, info
