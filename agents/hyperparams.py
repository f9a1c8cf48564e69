"""Hyperparameter files in the rl-baselines3-zoo layout (``agents/hyperparams/<algo>.yml``).

Top-level keys are env ids; each value maps keys to settings, as in the zoo::

    BAUVYaw-v0:
      n_envs: 4
      n_timesteps: !!float 1e6
      policy: 'MlpPolicy'
      normalize: false
      learning_rate: lin_3e-4
      policy_kwargs: "dict(log_std_init=-1.5, net_arch=dict(pi=[64, 64], vf=[64, 64]))"

Understood zoo keys: ``n_envs``, ``n_timesteps``, ``policy``, ``normalize`` (bool or a
``dict(...)`` string of ``VecNormalize`` keywords), ``normalize_kwargs``, ``frame_stack``
(here: frames of the :mod:`agents.features` stack), ``policy_kwargs`` (a ``dict(...)`` string,
``nn.ReLU`` etc. allowed), ``noise_type``/``noise_std`` (action noise for SAC/TD3),
``lin_<value>`` linear schedules for ``learning_rate``/``clip_range``, lists for
``train_freq``. Project key: ``env_kwargs`` (training env keywords; ``--env-kwargs`` wins).
Every other key must be a keyword of the algorithm's constructor; anything else is an
error that lists the valid keys.
"""

from __future__ import annotations

import inspect
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "HYPERPARAMS_DIR",
    "ZOO_KEYS",
    "UNSUPPORTED_ZOO_KEYS",
    "load_hyperparams",
    "algorithm_kwargs",
    "normalize_kwargs",
]

HYPERPARAMS_DIR = Path(__file__).resolve().parent / "hyperparams"
ZOO_KEYS = (
    "n_envs",
    "n_timesteps",
    "policy",
    "normalize",
    "normalize_kwargs",
    "frame_stack",
    "policy_kwargs",
    "noise_type",
    "noise_std",
    "env_kwargs",
)
#: Zoo keys that name Python objects to import; this project builds its own wrappers.
UNSUPPORTED_ZOO_KEYS = ("env_wrapper", "vec_env_wrapper", "callback", "frame_stack_kwargs", "monitor_kwargs")


def load_hyperparams(algo: str, env_id: str, path: str | Path | None = None) -> dict[str, Any]:
    """The settings of ``env_id`` in ``path`` (default ``agents/hyperparams/<algo>.yml``)."""
    import yaml

    file = Path(path) if path is not None else HYPERPARAMS_DIR / f"{algo}.yml"
    if not file.is_file():
        raise FileNotFoundError(f"hyperparameter file {file} does not exist")
    data = yaml.safe_load(file.read_text())
    if not isinstance(data, dict):
        raise ValueError(f"{file}: expected a mapping of env ids to settings (rl-baselines3-zoo layout)")
    if env_id not in data:
        raise ValueError(f"{file} has no entry for {env_id!r}; it has: {sorted(data)}")
    settings = dict(data[env_id] or {})
    bad = sorted(set(settings) & set(UNSUPPORTED_ZOO_KEYS))
    if bad:
        raise ValueError(f"{file} [{env_id}]: zoo key(s) {bad} are not supported by train.py (they import wrappers)")
    return settings


def _eval_expression(text: str, what: str) -> Any:
    """A zoo ``dict(...)`` string; names limited to ``dict``, ``nn`` and ``th`` (torch)."""
    import torch

    try:
        return eval(text, {"__builtins__": {}}, {"dict": dict, "nn": torch.nn, "th": torch, "True": True})
    except Exception as err:
        raise ValueError(f"cannot evaluate {what} = {text!r}: {err}") from None


def _linear_schedule(initial: float):
    def schedule(progress_remaining: float) -> float:
        return progress_remaining * initial

    return schedule


def algorithm_kwargs(algo_cls: type, settings: dict[str, Any], action_dim: int) -> dict[str, Any]:
    """Constructor keywords for ``algo_cls`` from zoo settings (the non-zoo keys)."""
    valid = [p for p in inspect.signature(algo_cls.__init__).parameters if p not in ("self", "policy", "env")]
    kwargs: dict[str, Any] = {}
    unknown = sorted(k for k in settings if k not in ZOO_KEYS and k not in valid)
    if unknown:
        listing = sorted(set(ZOO_KEYS) | set(valid))
        raise ValueError(f"unknown hyperparameter key(s) {unknown} for {algo_cls.__name__}; valid: {listing}")
    for key, value in settings.items():
        if key in ZOO_KEYS:
            continue
        if isinstance(value, str) and value.startswith("lin_"):
            value = _linear_schedule(float(value[4:]))
        elif key == "train_freq" and isinstance(value, list):
            value = tuple(value)
        kwargs[key] = value
    if "policy_kwargs" in settings:
        pk = settings["policy_kwargs"]
        kwargs["policy_kwargs"] = _eval_expression(pk, "policy_kwargs") if isinstance(pk, str) else dict(pk)
    noise_type = settings.get("noise_type")
    if noise_type is not None:
        from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise

        kinds = {"normal": NormalActionNoise, "ornstein-uhlenbeck": OrnsteinUhlenbeckActionNoise}
        if noise_type not in kinds:
            raise ValueError(f"noise_type must be one of {sorted(kinds)}, got {noise_type!r}")
        std = float(settings.get("noise_std", 0.1))
        kwargs["action_noise"] = kinds[noise_type](np.zeros(action_dim), std * np.ones(action_dim))
    return kwargs


def normalize_kwargs(settings: dict[str, Any]) -> dict[str, Any] | None:
    """VecNormalize keywords, or None when the settings do not normalize."""
    value = settings.get("normalize", False)
    if isinstance(value, str):
        if value.strip().lower() in ("true", "false"):
            value = value.strip().lower() == "true"
        else:
            value = _eval_expression(value, "normalize")
    if value is False or value is None:
        return None
    kwargs = dict(value) if isinstance(value, dict) else {}
    kwargs.update(settings.get("normalize_kwargs") or {})
    return kwargs
