"""A stable-baselines3 ``VecEnv`` over the native Gymnasium vector environments of auv-envs.

``make_sb3_vec_env("BAUVYaw-v0", n_envs=64, seed=0, **env_kwargs)`` returns a ``VecEnv``
(wrapped in SB3's ``VecMonitor`` by default, so ``rollout/ep_rew_mean`` is logged) that any SB3
algorithm trains on, e.g. ``PPO("MlpPolicy", make_sb3_vec_env("BAUVYaw-v0", 64, seed=0))``.
It follows SB3's ``VecEnv`` contract as ``DummyVecEnv`` does: ``step`` returns
``(obs, rewards, dones, infos)`` with ``dones = terminated | truncated``; an env that is done is
reset in the same step (the returned observation is the new episode's first), its last
observation is in ``infos[i]["terminal_observation"]`` and ``infos[i]["TimeLimit.truncated"]``
is ``truncated and not terminated`` (what SB3 uses to bootstrap the value at time limits).
Seeds follow SB3: ``venv.seed(s)`` seeds env ``i`` with ``s + i`` at the next ``reset()``.

Requires stable-baselines3 (``pip install auv-envs[rl]``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env import VecEnv, VecMonitor
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvObs, VecEnvStepReturn

__all__ = ["SB3VecEnvAdapter", "make_sb3_vec_env"]


class SB3VecEnvAdapter(VecEnv):
    """SB3 ``VecEnv`` view of a Gymnasium vector env created with ``autoreset_mode="SameStep"``.

    ``info_keys`` lists the vector env's ``info`` keys to copy into the per-env info dicts
    (default none: building N dicts of many keys per step would cost more than the step; the
    adapter always sets ``TimeLimit.truncated`` and, on done, ``terminal_observation``).
    Attributes (``get_attr``/``set_attr``/``env_method``) are those of the one underlying
    vector env, shared by all rows.
    """

    def __init__(self, venv: gym.vector.VectorEnv, info_keys: Sequence[str] = ()) -> None:
        mode = venv.metadata.get("autoreset_mode")
        if mode != AutoresetMode.SAME_STEP:
            raise ValueError(
                f"SB3VecEnvAdapter needs a vector env with autoreset_mode=SameStep (SB3's semantics), got {mode!r}"
            )
        self.venv = venv
        self.info_keys = tuple(info_keys)
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
        self._actions: np.ndarray | None = None

    def reset(self) -> VecEnvObs:
        seeds = None if all(s is None for s in self._seeds) else list(self._seeds)
        if any(self._options):
            raise ValueError(f"the auv-envs vector envs take no reset options, got {self._options}")
        obs, info = self.venv.reset(seed=seeds)
        self.reset_infos = self._split(info)
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("step_wait() without step_async()")
        actions, self._actions = self._actions, None
        if actions.ndim == 1 and self.action_space.shape == (1,):
            actions = actions[:, None]
        obs, reward, terminated, truncated, info = self.venv.step(actions)
        dones = terminated | truncated
        infos = self._split(info)
        if dones.any():
            final_obs = info["final_obs"]
            final_info = info["final_info"]
            keys = self.info_keys
            for i in np.flatnonzero(dones).tolist():
                row = infos[i]
                row["terminal_observation"] = final_obs[i]
                row["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
                for key in keys:  # the episode's last info, not the next episode's reset info
                    row[key] = final_info[key][i]
                self.reset_infos[i] = {key: info[key][i] for key in keys}
        return obs, reward.astype(np.float32), dones, infos

    def _split(self, info: dict[str, Any]) -> list[dict[str, Any]]:
        """Per-env info dicts (fresh dicts: SB3 and its wrappers may modify them)."""
        keys = self.info_keys
        if not keys:
            return [{"TimeLimit.truncated": False} for _ in range(self.num_envs)]
        columns = [(key, info[key]) for key in keys]
        return [{"TimeLimit.truncated": False, **{key: col[i] for key, col in columns}} for i in range(self.num_envs)]

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        value = getattr(self.venv, attr_name)
        return [value for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        setattr(self.venv, attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any
    ) -> list[Any]:
        result = getattr(self.venv, method_name)(*method_args, **method_kwargs)
        return [result for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        raise NotImplementedError("the native vector envs do not render; use DummyVecEnv with render_mode")


def make_sb3_vec_env(
    env_id: str,
    n_envs: int,
    seed: int | None = None,
    *,
    monitor: bool | str = True,
    info_keys: Sequence[str] = (),
    **env_kwargs: Any,
) -> VecEnv:
    """An SB3 ``VecEnv`` of ``n_envs`` rows of the native vector env of ``env_id``.

    ``env_kwargs`` are the env's keywords (``gym.make_vec(env_id, **env_kwargs)``); ``seed``
    seeds row ``i`` with ``seed + i`` at the first ``reset()`` (SB3's and Gymnasium's
    convention, so row ``i`` reproduces ``gym.make(env_id).reset(seed=seed + i)``).
    ``monitor=True`` wraps the result in ``VecMonitor`` (episode returns and lengths in
    ``info["episode"]``, as ``Monitor`` gives with ``DummyVecEnv``); a string is also the
    ``VecMonitor`` log file name; ``False``: the bare :class:`SB3VecEnvAdapter`.
    Observation transforms (feature maps, frame stacks) then belong in a ``VecEnvWrapper`` over
    the batch (transform ``obs`` and ``infos[i]["terminal_observation"]``), or ``VecNormalize``.
    """
    spec = gym.spec(env_id)
    if spec.vector_entry_point is None:
        raise ValueError(f"{env_id} has no native vector env (vector_entry_point); use SB3's DummyVecEnv")
    # Without info_keys the per-step info is never read: the vector env need not build it.
    env_kwargs.setdefault("return_info", bool(info_keys))
    venv = gym.make_vec(env_id, num_envs=n_envs, autoreset_mode=AutoresetMode.SAME_STEP, **env_kwargs)
    adapter = SB3VecEnvAdapter(venv, info_keys=info_keys)
    if seed is not None:
        adapter.seed(seed)
    if isinstance(monitor, str):
        return VecMonitor(adapter, filename=monitor)
    return VecMonitor(adapter) if monitor else adapter
