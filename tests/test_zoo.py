"""rl-baselines3-zoo route: the same experiment as train.py, and zoo outputs loaded as data (agents.zoo)."""

from __future__ import annotations

import importlib.util
import os
import pickle
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("yaml")

from train_script import load_train_script

import agents
import auv_envs
from agents.features import FeatureWrapper
from agents.hyperparams import load_hyperparams
from agents.zoo import read_vecnormalize, read_zoo_yaml

ROOT = Path(__file__).resolve().parents[1]
CONF = ROOT / "agents" / "hyperparams"
needs_zoo = pytest.mark.skipif(importlib.util.find_spec("rl_zoo3") is None, reason="rl_zoo3 is not installed")


def _chain(env: gym.Env) -> list[str]:
    names = []
    while True:
        names.append(type(env).__name__)
        if not hasattr(env, "env"):
            return names
        env = env.env


def _zoo_section(algo: str, env_id: str) -> dict:
    import yaml

    return dict(yaml.safe_load((CONF / f"{algo}.yml").read_text())[env_id])  # as rl_zoo3 reads it


@needs_zoo
@pytest.mark.parametrize("algo", ["ppo", "sac", "td3"])
@pytest.mark.parametrize(
    ("train_id", "base_id", "cli"),
    [
        ("BAUVYawTrain-v0", "BAUVYaw-v0", {}),
        ("BAUVYawOutputTrain-v0", "BAUVYaw-v0", {"observation": "output"}),
        ("DivePlaneTrain-v0", "DivePlane-v0", {}),
    ],
)
def test_zoo_and_train_py_build_the_same_experiment(algo, train_id, base_id, cli):
    from rl_zoo3.utils import get_wrapper_class
    from stable_baselines3.common.env_util import make_vec_env

    train = load_train_script()
    settings = load_hyperparams(algo, base_id)
    zoo = _zoo_section(algo, train_id)
    assert zoo == settings  # hyperparameters, normalization and wrapper: one section
    # env distribution: train.py's defaults (+ its --env-kwargs) are the registered id's keywords
    train_kwargs = {**train.TRAINING_DEFAULTS[base_id], **cli}
    assert gym.spec(train_id).kwargs == train_kwargs
    assert gym.spec(train_id).entry_point == gym.spec(base_id).entry_point
    # the env the zoo builds (its own wrapper lookup and make_vec_env) against train.py's factory
    zoo_venv = make_vec_env(train_id, n_envs=1, seed=5, wrapper_class=get_wrapper_class(zoo))
    probe = gym.make(base_id, **train_kwargs)
    fmap = agents.default_feature_map(probe)
    ours = train.make_training_env(base_id, train_kwargs, fmap, None)()
    theirs = zoo_venv.envs[0]
    assert _chain(theirs) == _chain(ours)
    assert theirs.observation_space == ours.observation_space
    assert theirs.feature_map == fmap
    # SB3's make_vec_env asks for render_mode="rgb_array" (rendering happens only when called): the one difference
    zoo_kwargs = dict(theirs.unwrapped.spec.kwargs)
    assert zoo_kwargs.pop("render_mode", None) in (None, "rgb_array")
    assert zoo_kwargs == ours.unwrapped.spec.kwargs == train_kwargs
    obs_zoo, _ = theirs.reset(seed=11)
    obs_ours, _ = ours.reset(seed=11)
    np.testing.assert_array_equal(obs_zoo, obs_ours)
    for _ in range(3):
        a = theirs.action_space.sample()
        np.testing.assert_array_equal(theirs.step(a)[0], ours.step(a)[0])


def test_feature_wrapper_builds_its_map_from_the_env_and_checks_arguments():
    env = gym.make("BAUVYawOutputTrain-v0")
    wrapped = FeatureWrapper(env)
    assert wrapped.feature_map == agents.default_feature_map(env)
    assert wrapped.observation_space.shape == (4 * 6,)
    assert FeatureWrapper(env, n_stack=2).feature_map.n_stack == 2
    assert FeatureWrapper(env, wrapped.feature_map.to_dict()).feature_map == wrapped.feature_map
    with pytest.raises(ValueError, match="n_stack"):
        FeatureWrapper(env, n_stack=0)
    with pytest.raises(ValueError, match="feature_map must be"):
        FeatureWrapper(env, feature_map=3)


def test_registered_training_ids():
    for train_id, (base_id, kwargs) in auv_envs.TRAINING_ENVS.items():
        env = gym.make(train_id)
        assert env.unwrapped.spec.kwargs == kwargs
        assert type(env.unwrapped) is type(gym.make(base_id).unwrapped)


# ---------------------------------------------------------------------- a real zoo run
@pytest.fixture(scope="module")
def zoo_run(tmp_path_factory):
    pytest.importorskip("rl_zoo3")
    log = tmp_path_factory.mktemp("zoo")
    command = [sys.executable, "-m", "rl_zoo3.train", "--algo", "ppo", "--env", "DivePlaneTrain-v0"]
    command += ["--gym-packages", "auv_envs", "-conf", str(CONF / "ppo.yml"), "-n", "256", "--eval-freq", "-1"]
    command += ["-f", str(log), "--seed", "2", "--log-interval", "-1", "-params", "n_envs:2", "n_steps:128"]
    command += ["batch_size:64", "n_epochs:1", "--device", "cpu"]
    env = dict(os.environ, OMP_NUM_THREADS="1")
    done = subprocess.run(command, cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    return log / "ppo" / "DivePlaneTrain-v0_1"


@pytest.mark.slow
def test_zoo_output_loads_and_acts_like_the_zoo_model(zoo_run):
    from stable_baselines3 import PPO

    policy = agents.load(zoo_run)
    assert policy.env_id == "DivePlane-v0"
    assert policy.metadata["env_kwargs"] == {"scenario": "ch3-random"}
    # the numbers of the statistics, against the file unpickled here (the test wrote it itself: trusted)
    with open(zoo_run / "DivePlaneTrain-v0" / "vecnormalize.pkl", "rb") as f:
        trusted = pickle.load(f)
    stats = policy.metadata["normalization"]
    assert stats["norm_obs"] is False
    assert stats["return_var"] == pytest.approx(float(trusted.ret_rms.var), rel=1e-12)
    assert stats["return_count"] == pytest.approx(float(trusted.ret_rms.count), rel=1e-12)
    # the loaded policy chooses the zoo model's actions on the features the zoo trained on
    model = PPO.load(zoo_run / "DivePlaneTrain-v0.zip", device="cpu")  # trusted: written by this test
    env = gym.make("DivePlane-v0", scenario="ch3-random")
    wrapped = FeatureWrapper(gym.make("DivePlane-v0", scenario="ch3-random"))
    obs, _ = env.reset(seed=4)
    features, _ = wrapped.reset(seed=4)
    policy.reset()
    for _ in range(5):  # the env's actions are normalized (1 = the control limit) for both
        ours = np.asarray(policy.predict(obs[None])[0]).reshape(-1)
        theirs = model.predict(features, deterministic=True)[0]
        np.testing.assert_allclose(ours, theirs, rtol=1e-6, atol=1e-9)
        obs = env.step(ours)[0]
        features = wrapped.step(ours)[0]


def test_vecnormalize_statistics_read_without_unpickling(tmp_path):
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    venv = VecNormalize(DummyVecEnv([lambda: FeatureWrapper(gym.make("BAUVYawTrain-v0"))]), clip_obs=7.0)
    venv.reset()
    for _ in range(20):
        venv.step(np.array([venv.action_space.sample()]))
    venv.save(tmp_path / "vecnormalize.pkl")
    stats = read_vecnormalize(tmp_path / "vecnormalize.pkl")
    np.testing.assert_array_equal(stats["mean"], venv.obs_rms.mean)
    np.testing.assert_array_equal(stats["var"], venv.obs_rms.var)
    assert stats["count"] == venv.obs_rms.count and stats["clip_obs"] == 7.0
    assert stats["return_mean"] == float(venv.ret_rms.mean) and stats["norm_obs"] is True


class _Payload:
    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def test_tampered_vecnormalize_never_runs(tmp_path):
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    marker = tmp_path / "marker"
    (tmp_path / "top.pkl").write_bytes(pickle.dumps(_Payload(marker)))
    venv = VecNormalize(DummyVecEnv([lambda: FeatureWrapper(gym.make("BAUVYawTrain-v0"))]))
    venv.obs_rms.mean = _Payload(marker)  # the payload nested where an array belongs
    venv.save(tmp_path / "nested.pkl")
    builtin = pickle.dumps({"x": eval})  # a builtin global
    (tmp_path / "builtin.pkl").write_bytes(builtin)
    for name in ("top.pkl", "nested.pkl", "builtin.pkl"):
        with pytest.raises(ValueError, match="is not allowed"):
            read_vecnormalize(tmp_path / name)
    assert not marker.exists()


def test_zoo_yaml_tags(tmp_path):
    marker = tmp_path / "marker"
    good = tmp_path / "good.yml"
    good.write_text(
        "!!python/object/apply:collections.OrderedDict\n- - - algo\n    - ppo\n  - - t\n    - !!python/tuple [1, 2]\n"
    )
    assert read_zoo_yaml(good) == {"algo": "ppo", "t": [1, 2]}
    bad = tmp_path / "bad.yml"
    bad.write_text(f"a: !!python/object/apply:os.system ['touch {marker}']\n")
    with pytest.raises(ValueError, match="refused"):
        read_zoo_yaml(bad)
    assert not marker.exists()
    (tmp_path / "list.yml").write_text("- 1\n")
    with pytest.raises(ValueError, match="expected a mapping"):
        read_zoo_yaml(tmp_path / "list.yml")


@pytest.mark.slow
def test_tampered_zoo_settings_are_refused(zoo_run, tmp_path):
    import shutil

    run = tmp_path / "run"
    shutil.copytree(zoo_run, run)
    config = run / "DivePlaneTrain-v0" / "config.yml"
    original = config.read_text()
    config.write_text(original.replace("agents.features.FeatureWrapper", "gymnasium.wrappers.FlattenObservation"))
    with pytest.raises(ValueError, match="env_wrapper"):
        agents.load(run)
    config.write_text(original)
    marker = tmp_path / "marker"
    pkl = run / "DivePlaneTrain-v0" / "vecnormalize.pkl"
    pkl.write_bytes(pickle.dumps(_Payload(marker)))  # the real run's statistics replaced by a payload
    with pytest.raises(ValueError, match="is not allowed"):
        agents.load(run)
    assert not marker.exists()
    pkl.unlink()
    with pytest.raises(ValueError, match=r"vecnormalize\.pkl is missing"):
        agents.load(run)
    args = run / "DivePlaneTrain-v0" / "args.yml"
    args.write_text(args.read_text().replace("DivePlaneTrain-v0", "CartPole-v1"))
    with pytest.raises(ValueError, match="not an auv_envs environment"):
        agents.load(run)
