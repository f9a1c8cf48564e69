"""Learned agents (stable-baselines3) with the shared policy interface of :mod:`baselines`.

``agents.load(path)`` returns a :class:`agents.policy.LearnedPolicy`: ``predict``/``reset``
with the baselines' batching and ``episode_start`` semantics, including the feature map
(frame stack, error integral), a recurrent agent's LSTM states (per row) and the
normalization statistics that training used, so the evaluation script treats a trained
agent exactly as a baseline.

## Saved format
``train.py`` writes every model as a pair (final model, best model, each checkpoint):

* ``NAME.zip``: the stable-baselines3 model (``model.save``), loaded on CPU;
* ``NAME.json``: the metadata (``"format": "auv-envs-agent/1"``):

  ==================  ==================================================================
  ``algo``            ``"ppo"``, ``"sac"``, ``"td3"``, ``"recurrent-ppo"`` or ``"tqc"`` (:data:`ALGORITHMS`)
  ``env_id``          the env the agent was trained in, e.g. ``"BAUVYaw-v0"``
  ``env_kwargs``      the training env's keyword arguments (JSON values)
  ``control_limit``   the training env's physical control for action 1 (rad)
  ``features``        the :class:`agents.features.FeatureMap` fields
  ``normalization``   ``null`` or VecNormalize's frozen statistics: ``norm_obs`` (whether
                      the features were normalized), ``mean``, ``var``, ``count``,
                      ``epsilon``, ``clip_obs``, and the return statistics (for resuming)
  ``num_timesteps``   env steps trained; ``seed``, ``hyperparams``, ``command``, ``versions``
  ``train_seconds``   wall time of training up to this model, accumulated over resumes (s)
  ``evaluations``     the held-out evaluation history up to this model: ``timesteps``,
                      ``results`` and ``ep_lengths`` (as ``evaluations.npz``; resuming continues it)
  ``interrupted``     ``true`` if a signal stopped the run that saved this model
  ``budget_reached``  ``true`` if ``--max-minutes`` ended training (``train_seconds`` reached the
                      budget; counted over resumes): the run is complete with fewer steps
  ``residual``        absent or ``null`` for a plain agent; for a residual agent
                      (:mod:`agents.residual`) its ``base`` controller, ``scale`` and ``design``
  ==================  ==================================================================

The returned policy also carries ``env_id`` and ``env_kwargs`` (the training keywords an
evaluation env must share, :data:`INTERFACE_KEYS`; the evaluation script passes them to its
scenario envs) and ``metadata``.

``load(path)`` accepts ``NAME.zip``, ``NAME`` or a run directory (its ``model.zip``), and an
rl_zoo3 run (its model zip or run folder, with the zoo's ``ENV/config.yml``, ``args.yml`` and
``vecnormalize.pkl`` read as data, :mod:`agents.zoo`). It never
unpickles anything from the files (:mod:`agents.loading`; trust model in docs/rl.md) and
refuses inconsistent metadata with a message naming the field.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import gymnasium as gym

from agents.features import FeatureMap, FeatureWrapper, default_feature_map
from agents.loading import load_model, validate_metadata
from agents.policy import LearnedPolicy
from agents.residual import Residual

__all__ = [
    "ALGORITHMS",
    "CONTRIB_ALGORITHMS",
    "FORMAT",
    "INTERFACE_KEYS",
    "FeatureMap",
    "FeatureWrapper",
    "LearnedPolicy",
    "MissingDependencyError",
    "RECURRENT_ALGORITHMS",
    "algorithm_class",
    "default_feature_map",
    "load",
    "load_model",
    "make_env",
    "metadata_path",
    "model_path",
    "read_metadata",
]

FORMAT = "auv-envs-agent/1"
#: Training env keywords an evaluation env must share (they change the observation or the
#: decision interval); ``LearnedPolicy.env_kwargs`` lists them for the evaluation script.
INTERFACE_KEYS = ("observation", "cycles_per_decision", "fin_frequency", "dt")
#: Algorithms of train.py: name -> class name in stable-baselines3 (or sb3-contrib, :data:`CONTRIB_ALGORITHMS`).
ALGORITHMS = {"ppo": "PPO", "sac": "SAC", "td3": "TD3", "recurrent-ppo": "RecurrentPPO", "tqc": "TQC"}
#: Algorithms of the optional sb3-contrib package (the ``contrib`` extra of pyproject.toml).
CONTRIB_ALGORITHMS = ("recurrent-ppo", "tqc")
#: Algorithms whose network carries its own memory (an LSTM): train.py gives them one feature
#: frame (``n_stack=1``) by default, and :class:`LearnedPolicy` keeps their LSTM states per row.
RECURRENT_ALGORITHMS = ("recurrent-ppo",)


class MissingDependencyError(ImportError, ValueError):
    """An algorithm whose optional package is not installed (a ValueError too: train.py and the
    evaluation report it as bad input, with the install command, instead of a traceback)."""


def algorithm_class(algo: str) -> type:
    """The stable-baselines3 (or sb3-contrib) class of ``algo``.

    ValueError listing the valid names for an unknown one; :class:`MissingDependencyError`
    naming the install command when ``algo`` needs sb3-contrib and it is missing.
    """
    if algo not in ALGORITHMS:
        raise ValueError(f"unknown algorithm {algo!r}; valid: {sorted(ALGORITHMS)}")
    if algo in CONTRIB_ALGORITHMS:
        try:
            import sb3_contrib
        except ImportError:
            raise MissingDependencyError(
                f"algorithm {algo!r} ({ALGORITHMS[algo]}) needs the sb3-contrib package, which is not installed: "
                "pip install -e '.[contrib]' (or pip install 'sb3-contrib>=2.9')",
                name="sb3_contrib",
            ) from None
        return getattr(sb3_contrib, ALGORITHMS[algo])
    import stable_baselines3

    return getattr(stable_baselines3, ALGORITHMS[algo])


def model_path(path: str | Path) -> Path:
    """The model zip that ``path`` names: ``NAME.zip``, ``NAME`` or a run directory (its ``model.zip``)."""
    p = Path(path)
    if p.is_dir():
        from agents.zoo import zoo_model_in

        p = p / "model.zip" if (p / "model.zip").is_file() else (zoo_model_in(p) or p / "model.zip")
    elif p.suffix != ".zip":
        p = p.with_suffix(".zip")
    if not p.is_file():
        raise FileNotFoundError(f"no trained model at {p} (give NAME.zip, NAME or a run directory)")
    return p


def metadata_path(model_path: str | Path) -> Path:
    """Where the metadata of ``NAME.zip`` lives: ``NAME.json`` beside it."""
    return Path(model_path).with_suffix(".json")


def read_metadata(path: str | Path) -> dict[str, Any]:
    """The metadata dict of a saved agent (see the module docstring)."""
    model_file = model_path(path)
    meta_file = metadata_path(model_file)
    if not meta_file.is_file():
        from agents.zoo import find_zoo_params, zoo_metadata

        if find_zoo_params(model_file) is not None:  # an rl_zoo3 run: its files read as data (agents.zoo)
            return validate_metadata(zoo_metadata(model_file), model_file, ALGORITHMS)
        raise FileNotFoundError(f"agent metadata {meta_file} is missing (train.py writes it next to the model)")
    try:
        meta = json.loads(meta_file.read_text())
    except (ValueError, UnicodeDecodeError) as err:
        raise ValueError(f"{meta_file}: agent metadata is not valid JSON ({err})") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        found = meta.get("format") if isinstance(meta, dict) else type(meta).__name__
        raise ValueError(f"{meta_file}: unknown agent format {found!r}, expected {FORMAT!r}")
    return validate_metadata(meta, meta_file, ALGORITHMS)


def make_env(env_id: str, **env_kwargs: Any) -> gym.Env:
    """``gym.make`` for the project's envs, with a clear error for an unknown id."""
    import auv_envs  # noqa: F401  (registers the envs)

    if env_id not in gym.registry:
        valid = sorted(k for k, spec in gym.registry.items() if str(spec.entry_point).startswith("auv_envs"))
        raise ValueError(f"unknown environment {env_id!r}; valid: {valid}")
    return gym.make(env_id, **env_kwargs)


def load(path: str | Path, env: gym.Env | None = None, *, label: str | None = None) -> LearnedPolicy:
    """The trained agent at ``path`` as a policy for ``env``.

    ``env=None`` builds the training env from the metadata (``env_id``, ``env_kwargs``):
    enough for the policy's observation/action spaces. Pass the evaluation env (e.g. a thesis
    scenario) to check that it matches the agent's observation mode and decision interval;
    a different control limit is compensated (see :mod:`agents.policy`).
    """
    model_file = model_path(path)
    meta = read_metadata(model_file)
    cls = algorithm_class(meta["algo"])
    if env is None:
        env = make_env(meta["env_id"], **meta.get("env_kwargs", {}))
    if env.unwrapped.spec is not None and env.unwrapped.spec.id != meta["env_id"]:
        raise ValueError(f"the agent was trained on {meta['env_id']}, got a {env.unwrapped.spec.id} env")
    model = load_model(model_file, meta, cls, env.action_space)
    policy = LearnedPolicy(
        env,
        model,
        FeatureMap.from_dict(meta["features"]),
        normalization=meta.get("normalization"),
        control_limit=meta["control_limit"],
        label=label or model_file.stem,
        residual=Residual.from_dict(meta["residual"]) if meta.get("residual") is not None else None,
    )
    trained = dict(meta.get("env_kwargs", {}))
    policy.env_id = meta["env_id"]
    policy.env_kwargs = {k: trained[k] for k in INTERFACE_KEYS if k in trained}
    if policy.feature_map.observation_mode:
        policy.env_kwargs["observation"] = policy.feature_map.observation_mode
    policy.metadata = meta
    return policy
