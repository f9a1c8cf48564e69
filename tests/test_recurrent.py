"""RecurrentPPO (sb3-contrib) as train.py's ``recurrent-ppo``: training, safe reload, LSTM state per row.

One tiny training run (256 steps, output feedback, 2 envs, an 8-unit LSTM) is shared by the
tests of a module-scoped fixture. The reference for the reloaded policy is RecurrentPPO's own
``predict`` with its own state and ``episode_start`` handling, on the model that sb3-contrib's
(unpickling) loader reads from the file the test itself wrote.
"""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("sb3_contrib")

from test_agent_loading import _blob, _rewrite
from test_train import train

import agents
import auv_envs  # noqa: F401
import baselines
from agents.features import FeatureWrapper
from baselines.evaluation.rollout import rollout

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "agents" / "models"

TINY_RPPO = """\
BAUVYaw-v0:
  n_envs: 2
  policy: 'MlpLstmPolicy'
  n_steps: 64
  batch_size: 64
  n_epochs: 1
  policy_kwargs: "dict(lstm_hidden_size=8, n_lstm_layers=1, enable_critic_lstm=True, net_arch=dict(pi=[8], vf=[8]))"
"""


def _argv(out: Path, timesteps: int = 256) -> list[str]:
    file = out.parent / f"{out.name}.yml"
    file.write_text(TINY_RPPO)
    return [
        *("--algo", "recurrent-ppo", "--timesteps", str(timesteps), "--out", str(out), "--hyperparams", str(file)),
        *("--eval-freq", "128", "--eval-episodes", "1", "--checkpoint-freq", "128", "--final-episodes", "0"),
        *("--env-kwargs", "duration=4.0,observation=output"),
    ]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("rppo") / "run"
    assert train.main(_argv(out)) == 0
    return out


def test_training_writes_a_recurrent_agent(run_dir: Path) -> None:
    from sb3_contrib import RecurrentPPO

    for name in ("model", "best_model", "checkpoints/step_128", "checkpoints/step_256"):
        assert (run_dir / f"{name}.zip").is_file() and (run_dir / f"{name}.json").is_file(), name
    meta = agents.read_metadata(run_dir / "model.zip")
    assert meta["algo"] == "recurrent-ppo" and meta["num_timesteps"] == 256
    assert meta["features"]["n_stack"] == 1  # the LSTM is the memory, not a frame stack
    assert meta["features"]["observation_mode"] == "output"
    assert meta["hyperparams"]["policy"] == "MlpLstmPolicy"
    assert meta["versions"]["sb3_contrib"] == importlib.import_module("sb3_contrib").__version__
    env = gym.make("BAUVYaw-v0", scenario="ch5-A2", observation="output")
    policy = agents.load(run_dir, env)
    assert isinstance(policy, baselines.Policy) and isinstance(policy.model, RecurrentPPO)
    assert policy.recurrent and policy.model.policy.lstm_actor.hidden_size == 8
    assert policy.model.observation_space.shape == (6,)  # one frame of the 6 output-mode features
    trace = rollout(env, policy, seed=3)
    assert trace.status in ("ok", "terminated")
    assert np.all(np.abs(trace.actions) <= 1.0)
    state = policy.internal_state
    assert state["lstm_hidden"].shape == state["lstm_cell"].shape == (1, 1, 8)
    assert np.any(state["lstm_hidden"] != 0.0)  # the LSTM state moved during the episode


def test_reloaded_policy_acts_as_recurrent_ppo_predict(run_dir: Path) -> None:
    """3 rows, each restarting its episode at its own steps (row 1 and 2 in the middle of the run):
    the policy on raw observations == RecurrentPPO.predict on the training features, with the
    model's own LSTM state and episode_start, step by step."""
    from sb3_contrib import RecurrentPPO

    model = RecurrentPPO.load(run_dir / "model.zip", device="cpu")  # trusted: written by this test
    meta = agents.read_metadata(run_dir / "model.zip")
    kwargs = dict(meta["env_kwargs"], duration=20.0)
    fmap = agents.FeatureMap.from_dict(meta["features"])
    raw = [gym.make("BAUVYaw-v0", **kwargs) for _ in range(3)]
    wrapped = [FeatureWrapper(gym.make("BAUVYaw-v0", **kwargs), fmap) for _ in range(3)]
    policy = agents.load(run_dir / "model.zip", raw[0])
    restarts = [{0}, {0, 13}, {0, 7, 26}]
    obs, features = np.zeros((3, 3)), np.zeros((3, fmap.dim), dtype=np.float32)
    state, ended = None, np.zeros(3, dtype=bool)
    for k in range(40):
        starts = np.array([k in r for r in restarts]) | ended  # an episode that ended restarts too
        for i in np.flatnonzero(starts):
            obs[i] = raw[i].reset(seed=10 * i + k)[0]
            features[i] = wrapped[i].reset(seed=10 * i + k)[0]
        expected, state = model.predict(features, state=state, episode_start=starts, deterministic=True)
        action, returned = policy.predict(obs, episode_start=starts)
        assert returned is None  # the LSTM state stays in the policy, per row
        np.testing.assert_array_equal(action, expected)
        np.testing.assert_array_equal(policy.internal_state["lstm_hidden"], state[0].swapaxes(0, 1))
        np.testing.assert_array_equal(policy.internal_state["lstm_cell"], state[1].swapaxes(0, 1))
        for i in range(3):
            obs[i], _, terminated, truncated, _ = raw[i].step(action[i])
            features[i], _, *done, _ = wrapped[i].step(expected[i])
            assert done == [terminated, truncated]
            ended[i] = terminated or truncated


def test_episode_start_resets_only_the_flagged_rows_lstm(run_dir: Path) -> None:
    """After 10 steps, episode_start=(True, False): row 0 acts as a fresh agent, row 1 as its one-row twin."""
    env = gym.make("BAUVYaw-v0", observation="output", command="random", duration=20.0)
    policy, fresh, twin = (agents.load(run_dir, env) for _ in range(3))
    obs = np.stack([env.reset(seed=s)[0] for s in (1, 2)])
    for _ in range(10):
        action, _ = policy.predict(obs)
        twin.predict(obs[1])
        obs = obs + 0.01 * action  # any trajectory: the memory must diverge from a fresh one's
    a, _ = policy.predict(obs, episode_start=np.array([True, False]))
    assert a[0] == pytest.approx(fresh.predict(obs[0])[0], abs=1e-6)
    assert a[1] == pytest.approx(twin.predict(obs[1])[0], abs=1e-6)
    np.testing.assert_allclose(
        policy.internal_state["lstm_hidden"][0], fresh.internal_state["lstm_hidden"][0], atol=1e-6
    )


def test_resume_continues_a_recurrent_run(run_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "resumed"
    argv = _argv(out, timesteps=384)
    argv += ["--resume", str(run_dir / "checkpoints" / "step_128.zip"), "--eval-freq", "0"]
    assert train.main(argv) == 0
    meta = agents.read_metadata(out / "model.zip")
    assert meta["algo"] == "recurrent-ppo" and meta["num_timesteps"] == 384 and meta["features"]["n_stack"] == 1


@pytest.mark.parametrize("field", ["policy_class", "observation_space", "action_space", "lr_schedule", "clip_range"])
def test_tampered_recurrent_zip_runs_no_code(field: str, run_dir: Path, tmp_path: Path) -> None:
    marker = tmp_path / "marker"
    tampered = _rewrite(run_dir / "model.zip", tmp_path / "t.zip", data=lambda d: {**d, field: _blob(marker)})
    policy = agents.load(tampered)
    assert not marker.exists()
    reference = agents.load(run_dir / "model.zip")
    obs = np.random.default_rng(0).uniform(-3.0, 3.0, size=(16, policy.feature_map.dim)).astype(np.float32)
    starts = np.ones(16, dtype=bool)
    np.testing.assert_array_equal(
        policy.model.predict(obs, episode_start=starts, deterministic=True)[0],
        reference.model.predict(obs, episode_start=starts, deterministic=True)[0],
    )


@pytest.mark.parametrize(
    ("field", "match"),
    [
        ("_last_lstm_states", r"field\(s\) \['_last_lstm_states'\] that stable-baselines3 never saves"),
        ("extra", "field 'extra' is a pickle this loader cannot rebuild"),
    ],
)
def test_tampered_recurrent_zip_is_refused(field: str, match: str, run_dir: Path, tmp_path: Path) -> None:
    marker = tmp_path / "marker"
    tampered = _rewrite(run_dir / "model.zip", tmp_path / "t.zip", data=lambda d: {**d, field: _blob(marker)})
    with pytest.raises(ValueError, match=match):
        agents.load(tampered)
    assert not marker.exists()


def _with_algo(src: Path, dst: Path, algo: str, **hyperparams) -> Path:
    dst.write_bytes(src.read_bytes())
    meta = json.loads(agents.metadata_path(src).read_text())
    meta["algo"] = algo
    meta["hyperparams"].update(hyperparams)
    agents.metadata_path(dst).write_text(json.dumps(meta))
    return dst


def test_ppo_and_recurrent_zips_are_told_apart(run_dir: Path, tmp_path: Path) -> None:
    """Both zips have the same data fields: the LSTM weights decide, before SB3 sees the file."""
    as_ppo = _with_algo(run_dir / "model.zip", tmp_path / "a.zip", "ppo", policy="MlpPolicy")
    with pytest.raises(ValueError, match="algo 'ppo' of the metadata does not match .*recurrent-ppo model.*have LSTM"):
        agents.load(as_ppo)
    committed = MODELS / "bauv-ppo-output.zip"
    as_rppo = _with_algo(committed, tmp_path / "b.zip", "recurrent-ppo", policy="MlpLstmPolicy")
    with pytest.raises(ValueError, match="algo 'recurrent-ppo' of the metadata .* a ppo model.*have no LSTM"):
        agents.load(as_rppo)


def test_missing_sb3_contrib_gives_the_install_command(run_dir: Path, monkeypatch, capsys, tmp_path: Path) -> None:
    monkeypatch.setitem(sys.modules, "sb3_contrib", None)  # `import sb3_contrib` now raises ImportError
    with pytest.raises(agents.MissingDependencyError, match=r"needs the sb3-contrib package.*\.\[contrib\]"):
        agents.algorithm_class("recurrent-ppo")
    with pytest.raises(ValueError, match="needs the sb3-contrib package"):  # the evaluation's bad-input path
        agents.load(run_dir / "model.zip")
    with pytest.raises(SystemExit) as exit_info:
        train.main(_argv(tmp_path / "x"))
    assert exit_info.value.code == 2
    assert "needs the sb3-contrib package" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()  # refused before anything is written
    assert agents.algorithm_class("ppo").__name__ == "PPO"  # the other algorithms do not need it
