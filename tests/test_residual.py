"""Residual agents: a learned correction on top of a baseline controller (agents.residual).

Checked: a zero correction is the baseline bit for bit; the evaluation policy computes, from raw
observations, the action the training wrappers applied; batched rows with their own episode
starts equal single rows; a refused call changes no state (the base's included); bad settings
and metadata are refused with the field named; train.py trains, saves and reloads one.
"""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from train_script import load_train_script

import agents
import auv_envs  # noqa: F401
import baselines
from agents.features import FeatureWrapper, default_feature_map
from agents.policy import LearnedPolicy
from agents.residual import Residual, ResidualWrapper, combine
from auv_envs.settings import SettingError
from baselines.evaluation.rollout import rollout

ROOT = Path(__file__).resolve().parents[1]
KWARGS = {"command": "random", "plant_uncertainty": 0.5, "duration": 6.0}


def _model(env: gym.Env, seed: int = 0):
    """An untrained PPO on ``env``'s features whose output layer is redrawn 100x larger than SB3's
    initialization (gain 0.01), so that its actions are a real correction."""
    import torch
    from stable_baselines3 import PPO

    model = PPO("MlpPolicy", FeatureWrapper(env), n_steps=64, batch_size=64, seed=seed, device="cpu")
    with torch.no_grad():
        model.policy.action_net.weight.mul_(100.0)
    return model


def _policy(env: gym.Env, model, residual: Residual) -> LearnedPolicy:
    return LearnedPolicy(env, model, default_feature_map(env), residual=residual)


@pytest.mark.parametrize(("base", "kwargs"), [("lqi", {}), ("lqi-output", {"observation": "output"})])
def test_a_zero_correction_is_the_base_controller(base: str, kwargs: dict) -> None:
    env = gym.make("BAUVYaw-v0", scenario="ch5-A2", plant_uncertainty=0.5, **kwargs)
    model = _model(env)
    model.policy.action_net.weight.data.zero_()
    model.policy.action_net.bias.data.zero_()
    agent = rollout(env, _policy(env, model, Residual(base)), seed=4)
    alone = rollout(env, baselines.make(base, env), seed=4)
    assert agent.status == alone.status and len(agent.actions) == len(alone.actions) > 100
    np.testing.assert_array_equal(agent.actions, alone.actions)


def test_the_policy_applies_what_the_training_wrappers_applied() -> None:
    residual = Residual("lqi", scale=0.5)
    raw = gym.make("BAUVYaw-v0", **KWARGS)
    trained = FeatureWrapper(ResidualWrapper(gym.make("BAUVYaw-v0", **KWARGS), residual))
    inner = trained.env
    model = _model(raw, seed=1)
    policy = _policy(raw, model, residual)
    corrections = []
    for seed in (7, 8):  # two episodes: the base restarts with the policy's rows
        obs, _ = raw.reset(seed=seed)
        features, _ = trained.reset(seed=seed)
        done, start = False, True
        while not done:
            action, _ = model.predict(features, deterministic=True)
            applied, _ = policy.predict(obs, episode_start=start)
            start = False
            features, _, te, tr, _ = trained.step(action)
            np.testing.assert_array_equal(applied, inner.last_applied_action.astype(np.float32))
            expected = combine(inner.last_base_action, np.clip(action, -1, 1), 0.5)
            np.testing.assert_array_equal(inner.last_applied_action, expected)
            corrections.append(float(np.abs(inner.last_applied_action - inner.last_base_action).max()))
            obs, _, te2, tr2, _ = raw.step(applied)
            assert (te, tr) == (te2, tr2)
            done = te or tr
    assert max(corrections) > 0.05  # the network does correct the base


def test_batched_rows_are_single_rows_and_a_refused_call_changes_nothing() -> None:
    env = gym.make("BAUVYaw-v0", **KWARGS)
    model = _model(env, seed=2)
    batch = _policy(env, model, Residual("lqi"))
    singles = [_policy(env, model, Residual("lqi")) for _ in range(3)]
    rng = np.random.default_rng(0)
    high = env.observation_space.high
    for k in range(30):
        obs = (rng.uniform(-0.2, 0.2, (3, len(high))) * high).astype(np.float32)
        starts = np.array([k == 0, k in (0, 10), k in (0, 20)])
        actions, _ = batch.predict(obs, episode_start=starts)
        for i, single in enumerate(singles):
            expected, _ = single.predict(obs[i], episode_start=bool(starts[i]))
            np.testing.assert_allclose(actions[i], expected, rtol=1e-5, atol=1e-6)
        if k == 15:  # a NaN observation is refused; neither the agent nor its base moves
            before = {key: value.copy() for key, value in batch.internal_state.items()}
            base_before = {key: value.copy() for key, value in batch.base.internal_state.items()}
            bad = obs.copy()
            bad[1, 2] = np.nan
            with pytest.raises(ValueError, match="NaN"):
                batch.predict(bad)
            for key, value in batch.internal_state.items():
                np.testing.assert_array_equal(value, before[key])
            for key, value in batch.base.internal_state.items():
                np.testing.assert_array_equal(value, base_before[key])
    assert batch.base.internal_state["q"].any()  # the base's integrator did run
    assert batch.diagnostics is batch.base.diagnostics and "saturation_events" in batch.diagnostics


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"base": "pid"}, "residual.base must be one of"),
        ({"base": "lqi", "scale": 0.0}, "residual.scale"),
        ({"base": "lqi", "scale": float("nan")}, "residual.scale"),
        ({"base": "lqi", "scale": 3.0}, "residual.scale"),
        ({"base": "lqi", "design": ["x"]}, "residual.design must be a mapping"),
        ({"base": "lqi", "gain": 2}, r"unknown field\(s\) \['gain'\]"),
        ({"scale": 0.2}, "residual.base is missing"),
        ("lqi", "residual must be a mapping"),
    ],
)
def test_bad_residual_settings_are_refused(data, message: str) -> None:
    with pytest.raises(SettingError, match=message):
        Residual.from_dict(data)


def test_bad_base_designs_and_observation_modes_are_refused() -> None:
    env = gym.make("BAUVYaw-v0")
    with pytest.raises(SettingError, match="residual.design: unknown design parameter"):
        Residual("lqi", design={"heading_tol": 1.0}).build(env)
    with pytest.raises(SettingError, match="needs the env setting observation='output', the env has 'state'"):
        Residual("lqi-output").build(env)


def test_train_py_trains_saves_and_reloads_a_residual_agent(tmp_path: Path, capsys) -> None:
    train = load_train_script()
    hyperparams = tmp_path / "tiny.yml"
    hyperparams.write_text(
        "BAUVYaw-v0:\n  n_envs: 2\n  policy: 'MlpPolicy'\n  n_steps: 64\n  batch_size: 64\n  n_epochs: 1\n"
    )
    out = tmp_path / "run"
    argv = ["--timesteps", "128", "--out", str(out), "--hyperparams", str(hyperparams), "--final-episodes", "0"]
    argv += ["--eval-freq", "64", "--eval-episodes", "1", "--env-kwargs", "duration=4.0,observation=output"]
    assert train.main([*argv, "--residual", "lqi-output", "--residual-scale", "0.3"]) == 0
    meta = agents.read_metadata(out / "model.zip")
    assert meta["residual"] == {"base": "lqi-output", "scale": 0.3, "design": {}}
    env = gym.make("BAUVYaw-v0", scenario="ch5-A2", observation="output")
    policy = agents.load(out)  # on the training env, as the evaluation loads it
    assert policy.residual == Residual("lqi-output", scale=0.3) and policy.base.name == "lqi-output"
    trace = rollout(env, policy.for_env(env), seed=0)
    assert trace.status == "ok"
    # The evaluation sets the agent up for each scenario env (LearnedPolicy.for_env): the base is
    # designed on that env and takes its observations; the training env's bounds are narrower (the
    # turn's command leaves them: its base refused the observation before for_env existed).
    from baselines.evaluation import plan_rows, run_evaluation

    turn = gym.make("BAUVYaw-v0", scenario="ch5-A7", observation="output")
    assert turn.observation_space.high[1] > policy.observation_space.high[1]
    evaluation = run_evaluation(plan_rows(["ch5-A7"], ["heading-pd"], agents=[str(out / "model.zip")]), episodes=2)
    (row,) = [row for row in evaluation.rows if row.kind == "agent"]
    assert row.status_counts.get("failed", 0) == 0 and row.status in ("ok", "terminated"), row.reason
    bound = policy.for_env(turn)
    assert bound.base.observation_space == turn.observation_space and bound.model is policy.model
    # Tampered metadata is refused with the field named; a base that does not fit the env too.
    meta["residual"] = {"base": "lqi-output", "scale": -1}
    (out / "model.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="residual.scale"):
        agents.read_metadata(out / "model.zip")
    # --residual-scale alone, an unknown controller: exit 2 with the reason
    for extra, message in (
        (["--residual-scale", "0.3"], "--residual-scale needs --residual"),
        (["--residual", "pid"], "residual.base must be one of"),
    ):
        with pytest.raises(SystemExit) as exit_info:
            train.main([*argv[:3], str(tmp_path / "other"), *argv[4:], *extra])
        assert exit_info.value.code == 2 and message in capsys.readouterr().err
