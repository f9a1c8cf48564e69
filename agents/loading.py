"""Loading a saved agent without running code from its files.

A stable-baselines3 zip holds ``data`` (JSON; the fields that are not plain JSON, such as
``policy_class``, the spaces and the schedules, are cloudpickle blobs marked ``:serialized:``)
and ``*.pth`` tensor files. ``BaseAlgorithm.load`` unpickles every ``:serialized:`` field it is
not given as a ``custom_objects`` entry, so a tampered blob runs arbitrary code. Here:

* every ``:serialized:`` field is rebuilt from the metadata JSON (:func:`custom_objects`):
  the policy class from the algorithm's aliases (``"MlpPolicy"``, RecurrentPPO's ``"MlpLstmPolicy"``;
  its LSTM sizes are ``policy_kwargs``), the spaces from the feature
  map and the env, ``policy_kwargs`` and the schedules from the recorded hyperparameters
  (parsed as data, :func:`agents.hyperparams.parse_expression`), the training-loop state
  (last observations, episode buffers) as ``None`` (SB3 rebuilds it); a serialized field this
  loader does not know is refused, so ``cloudpickle.loads`` is never reached;
* every ``.pth`` member is read with ``torch.load(weights_only=True)`` (tensors and plain
  containers only) before SB3 sees it, and SB3 is handed the same bytes, already checked;
* fields that SB3 never saves (``env``, ``policy``, ...) are refused, the zip's algorithm
  must be the metadata's (a RecurrentPPO zip has PPO's fields: its LSTM weights tell them apart),
  and the weights must fit the network the metadata describes.

:func:`validate_metadata` refuses inconsistent metadata with a message naming the field.
"""

from __future__ import annotations

import inspect
import io
import json
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from agents.features import FeatureMap
from agents.hyperparams import algorithm_kwargs
from agents.policy import check_normalization
from agents.residual import Residual
from auv_envs.settings import SettingError, check_choice, check_int, check_real

__all__ = ["ZipContents", "custom_objects", "default_policy", "load_model", "read_zip", "validate_metadata"]

#: Training-loop state SB3 rebuilds when it is ``None`` (observations, episode buffers, buffer classes).
REBUILT_AS_NONE = (
    "_last_obs",
    "_last_episode_starts",
    "_last_original_obs",
    "ep_info_buffer",
    "ep_success_buffer",
    "rollout_buffer_class",
    "replay_buffer_class",
)
#: Attributes SB3 never writes into ``data`` (``_excluded_save_params``): present only if tampered.
NEVER_SAVED = (
    "env",
    "policy",
    "device",
    "replay_buffer",
    "rollout_buffer",
    "_vec_normalize_env",
    "_logger",
    "_custom_logger",
    "actor",
    "critic",
    "actor_target",
    "critic_target",
    "_last_lstm_states",
)
#: Fields of ``data`` that only the algorithm's own models have (the zip's algorithm check).
ALGORITHM_FIELDS = {
    "ppo": ("n_epochs", "clip_range", "gae_lambda"),
    "sac": ("target_entropy", "ent_coef", "tau"),
    "td3": ("policy_delay", "target_policy_noise", "target_noise_clip"),
    "recurrent-ppo": ("n_epochs", "clip_range", "gae_lambda"),
    "tqc": ("target_entropy", "ent_coef", "top_quantiles_to_drop_per_net"),
}
#: Algorithms whose network has an LSTM: their ``policy.pth`` holds ``lstm_actor.*`` weights, which
#: tells a RecurrentPPO zip from a PPO one (``data`` has the same fields).
RECURRENT = ("recurrent-ppo",)
_REQUIRED_FIELDS = ("policy_class", "observation_space", "action_space", "num_timesteps")
_MAX_ZIP_BYTES = 1 << 30  # a policy of this project is well under 1 MB; refuse absurd files up front


def default_policy(algo_cls: type) -> str:
    """The policy alias train.py uses when the hyperparameters name none (``MlpLstmPolicy`` for RecurrentPPO)."""
    return "MlpLstmPolicy" if "MlpLstmPolicy" in getattr(algo_cls, "policy_aliases", {}) else "MlpPolicy"


def _refuse(source: Any, message: str) -> ValueError:
    return ValueError(f"{source}: {message}")


# ---------------------------------------------------------------------- metadata
def validate_metadata(meta: Any, source: Any, algorithms: dict[str, str]) -> dict[str, Any]:
    """``meta`` if it is a consistent agent metadata dict; ValueError naming the field otherwise."""
    if not isinstance(meta, dict):
        raise _refuse(source, f"agent metadata must be a JSON object, got {type(meta).__name__}")
    try:
        check_choice("algo", meta.get("algo"), tuple(algorithms))
        if not isinstance(meta.get("env_id"), str):
            raise SettingError(f"env_id must be an env id string, got {meta.get('env_id')!r}")
        if not isinstance(meta.get("env_kwargs", {}), dict):
            raise SettingError(f"env_kwargs must be a mapping, got {meta.get('env_kwargs')!r}")
        check_real("control_limit", meta.get("control_limit"), 0.0, low_open=True, unit="rad")
        if "features" not in meta:
            raise SettingError("features is missing (the FeatureMap fields the agent was trained with)")
        fmap = FeatureMap.from_dict(meta["features"])
        check_normalization(meta.get("normalization"), fmap.dim)
        check_int("num_timesteps", meta.get("num_timesteps"), 0)
        if not isinstance(meta.get("hyperparams", {}), dict):
            raise SettingError(f"hyperparams must be a mapping, got {meta.get('hyperparams')!r}")
        if "train_seconds" in meta:
            check_real("train_seconds", meta["train_seconds"], 0.0, unit="s")
        if meta.get("evaluations") is not None:
            evaluation_history(meta, source)
        if meta.get("residual") is not None:
            Residual.from_dict(meta["residual"])
    except (SettingError, TypeError) as err:
        raise _refuse(source, str(err)) from None
    return meta


def evaluation_history(meta: dict[str, Any], source: Any) -> dict[str, np.ndarray]:
    """The held-out evaluation history of the metadata (``timesteps``, ``results``, ``ep_lengths``)."""
    data = meta.get("evaluations") or {}
    if not isinstance(data, dict):
        raise _refuse(source, "evaluations must be a mapping of timesteps, results and ep_lengths")
    try:
        steps = np.asarray(data.get("timesteps", []), dtype=np.int64).reshape(-1)
        results = np.asarray(data.get("results", []), dtype=np.float64)
        lengths = np.asarray(data.get("ep_lengths", []), dtype=np.int64)
    except (TypeError, ValueError) as err:
        raise _refuse(source, f"evaluations must hold numbers in equal-length rows: {err}") from None
    if len(steps) == 0:
        return {"timesteps": steps, "results": np.zeros((0, 0)), "ep_lengths": np.zeros((0, 0), dtype=np.int64)}
    if results.ndim != 2 or results.shape[0] != len(steps) or lengths.shape != results.shape:
        raise _refuse(
            source,
            f"evaluations: results {results.shape} and ep_lengths {lengths.shape} "
            f"must be (points, episodes) for {len(steps)} timesteps",
        )
    if not np.all(np.isfinite(results)) or np.any(np.diff(steps) <= 0) or np.any(steps < 0):
        raise _refuse(source, "evaluations: results must be finite and timesteps increasing")
    return {"timesteps": steps, "results": results, "ep_lengths": lengths}


# ---------------------------------------------------------------------- the zip
@dataclass(frozen=True)
class ZipContents:
    """A model zip read without unpickling: the raw bytes, ``data`` as JSON, the checked tensors."""

    raw: bytes
    data: dict[str, Any]
    serialized: tuple[str, ...]
    tensors: dict[str, Any]


def read_zip(path: str | Path) -> ZipContents:
    """The model zip at ``path``, checked: ValueError for anything but JSON data and plain tensor files."""
    import torch

    path = Path(path)
    size = path.stat().st_size
    if size > _MAX_ZIP_BYTES:
        raise _refuse(path, f"{size} bytes is not a model of this project (at most {_MAX_ZIP_BYTES})")
    raw = path.read_bytes()
    try:
        archive = zipfile.ZipFile(io.BytesIO(raw))
        unpacked = sum(info.file_size for info in archive.infolist())
        if unpacked > _MAX_ZIP_BYTES:
            raise _refuse(path, f"unpacks to {unpacked} bytes: not a model of this project (a zip bomb?)")
        names = archive.namelist()
        if "data" not in names:
            raise _refuse(path, "the zip has no 'data' member: not a stable-baselines3 model")
        text = archive.read("data").decode("utf-8")
        tensors = {}
        for name in names:
            if name.endswith(".pth"):
                try:  # only tensors and plain containers: a pickled object is refused here
                    tensors[name] = torch.load(io.BytesIO(archive.read(name)), map_location="cpu", weights_only=True)
                except Exception as err:  # torch raises several kinds; all mean "refuse"
                    raise _refuse(path, f"{name} is not a plain tensor file ({type(err).__name__}: {err})") from None
    except (zipfile.BadZipFile, zipfile.LargeZipFile, EOFError, OSError, UnicodeDecodeError) as err:
        raise _refuse(path, f"not a readable model zip ({type(err).__name__}: {err})") from None
    except NotImplementedError as err:  # an unsupported compression method
        raise _refuse(path, f"not a readable model zip ({err})") from None
    if "policy.pth" not in tensors:
        raise _refuse(path, "the zip has no policy.pth (the network weights)")
    try:
        data = json.loads(text)
    except ValueError as err:
        raise _refuse(path, f"the zip's data is not JSON ({err})") from None
    if not isinstance(data, dict):
        raise _refuse(path, "the zip's data must be a JSON object")
    serialized = tuple(k for k, v in data.items() if isinstance(v, dict) and ":serialized:" in v)
    return ZipContents(raw=raw, data=data, serialized=serialized, tensors=tensors)


def _space_shape(field: Any) -> tuple[int, ...] | None:
    """The shape the zip's readable summary of a serialized space shows (the blob is never opened)."""
    shape = field.get("_shape") if isinstance(field, dict) else None
    if isinstance(shape, list) and all(isinstance(n, int) and not isinstance(n, bool) for n in shape):
        return tuple(shape)
    return None


def custom_objects(
    meta: dict[str, Any], contents: ZipContents, algo_cls: type, action_space: gym.spaces.Space, source: Any
) -> dict[str, Any]:
    """Replacements for every ``:serialized:`` field of the zip, built from the metadata only."""
    from stable_baselines3.common.utils import FloatSchedule

    algo = meta["algo"]
    data = contents.data
    missing = [k for k in _REQUIRED_FIELDS if k not in data]
    if missing:
        raise _refuse(source, f"the zip's data lacks {missing}: not a stable-baselines3 model")
    tampered = sorted(set(data) & set(NEVER_SAVED))
    if tampered:
        raise _refuse(source, f"the zip's data has field(s) {tampered} that stable-baselines3 never saves")
    absent = [k for k in ALGORITHM_FIELDS[algo] if k not in data]
    weights = contents.tensors["policy.pth"]
    lstm = isinstance(weights, dict) and any(str(k).startswith("lstm_actor.") for k in weights)
    others = [a for a, keys in ALGORITHM_FIELDS.items() if all(k in data for k in keys) and (a in RECURRENT) == lstm]
    if absent or algo not in others:
        found = f"it looks like a {others[0]} model" if others else "it is no model of train.py's algorithms"
        why = f"it lacks {absent}" if absent else f"its weights {'have' if lstm else 'have no'} LSTM"
        raise _refuse(source, f"algo {algo!r} of the metadata does not match the zip ({found}; {why})")
    if not isinstance(data["num_timesteps"], int) or data["num_timesteps"] != meta["num_timesteps"]:
        raise _refuse(
            source,
            f"num_timesteps {meta['num_timesteps']} of the metadata does not match the zip's "
            f"{data['num_timesteps']!r} (a metadata file of another model?)",
        )
    settings = dict(meta.get("hyperparams") or {})
    fmap = FeatureMap.from_dict(meta["features"])
    act_dim = fmap.act_dim
    try:
        kwargs = algorithm_kwargs(algo_cls, settings, act_dim)
    except (ValueError, TypeError) as err:
        raise _refuse(source, f"hyperparams: {err}") from None
    policy_name = settings.get("policy", default_policy(algo_cls))
    aliases = dict(getattr(algo_cls, "policy_aliases", {}))
    if not isinstance(policy_name, str) or policy_name not in aliases:
        raise _refuse(source, f"hyperparams.policy must be one of {sorted(aliases)}, got {policy_name!r}")
    observation_space = gym.spaces.Box(-fmap.clip, fmap.clip, shape=(fmap.dim,), dtype=np.float32)
    for field, space, origin in (
        ("observation_space", observation_space, "the metadata's features give"),
        ("action_space", action_space, "the env has"),
    ):
        shown = _space_shape(data[field])
        if shown is not None and shown != tuple(space.shape):
            raise _refuse(source, f"the zip's {field} has shape {shown}, {origin} {tuple(space.shape)}")
    policy_kwargs = dict(kwargs.get("policy_kwargs") or {})
    stored = data.get("policy_kwargs")
    if "policy_kwargs" not in contents.serialized and stored is not None:
        ours = json.loads(json.dumps(policy_kwargs, default=repr))
        # SAC and TQC (off-policy with gSDE support) add use_sde to the policy_kwargs they save
        with_sde = {**ours, "use_sde": bool(kwargs.get("use_sde", False))}
        if stored != ours and not (algo in ("sac", "tqc") and stored == with_sde):
            raise _refuse(source, f"policy_kwargs of the zip {stored} differ from the metadata's {ours}")
    defaults = {
        name: p.default
        for name, p in inspect.signature(algo_cls.__init__).parameters.items()
        if p.default is not inspect.Parameter.empty
    }
    objects: dict[str, Any] = {
        "policy_class": aliases[policy_name],
        "observation_space": observation_space,
        "action_space": action_space,
        "policy_kwargs": policy_kwargs,
    }
    for key in contents.serialized:
        if key in objects:
            continue
        if key in REBUILT_AS_NONE:
            objects[key] = None
        elif key == "target_entropy":  # TQC keeps its "auto" value as a numpy float: -dim(action), as it computes it
            target = kwargs.get(key, "auto")
            objects[key] = np.float32(-np.prod(action_space.shape)) if target == "auto" else np.float32(target)
        elif key == "lr_schedule":  # SB3's _setup_model rebuilds it from learning_rate anyway
            objects[key] = FloatSchedule(kwargs.get("learning_rate", defaults.get("learning_rate", 3e-4)))
        elif key in defaults:  # a constructor keyword (schedule, train_freq, action_noise): the recorded value
            objects[key] = kwargs.get(key, defaults[key])
        else:
            raise _refuse(source, f"the zip's field {key!r} is a pickle this loader cannot rebuild from the metadata")
    return objects


def load_model(
    path: str | Path, meta: dict[str, Any], algo_cls: type, action_space: gym.spaces.Space, env: Any = None, **kwargs
) -> Any:
    """The SB3 model at ``path``, loaded on CPU without unpickling anything from the file.

    ``env`` (a VecEnv, for resuming) is passed to SB3's ``load``; ``kwargs`` too (e.g.
    ``tensorboard_log``). ValueError for a tampered, corrupt or inconsistent file.
    """
    contents = read_zip(path)
    objects = custom_objects(meta, contents, algo_cls, action_space, path)
    try:
        return algo_cls.load(io.BytesIO(contents.raw), env=env, device="cpu", custom_objects=objects, **kwargs)
    except (RuntimeError, KeyError, ValueError, TypeError, AttributeError) as err:
        # state dict keys or shapes that do not fit the network the metadata describes, bad JSON fields
        message = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise _refuse(path, f"the model does not load as the metadata describes it: {message}") from None
