"""train.py and agents/: smoke training, reload, evaluation paths, bad input.

One smoke training (a few hundred steps, well under a minute) is shared by the tests of a
module-scoped fixture; it needs no network and no GPU (CPU torch, one thread).
"""

from __future__ import annotations

import base64
import importlib.util
import json
import pickle
import re
import shlex
import signal
import subprocess
import sys
import zipfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from train_script import load_train_script

import agents
import auv_envs  # noqa: F401
import baselines
from agents.features import FeatureMap, FeatureWrapper, default_feature_map
from agents.hyperparams import parse_expression
from auv_envs.units import DEG
from baselines.evaluation.rollout import rollout

ROOT = Path(__file__).resolve().parents[1]


train = load_train_script()

TINY_PPO = """\
BAUVYaw-v0:
  n_envs: 2
  policy: 'MlpPolicy'
  n_steps: 64
  batch_size: 64
  n_epochs: 1
  policy_kwargs: "dict(net_arch=[16, 16])"
"""


def _argv(out: Path, hyperparams: str, timesteps: int = 256) -> list[str]:
    file = out.parent / f"{out.name}.yml"
    file.write_text(hyperparams)
    argv = ["--timesteps", str(timesteps), "--out", str(out), "--hyperparams", str(file), "--eval-freq", "128"]
    return argv + ["--eval-episodes", "1", "--checkpoint-freq", "128", "--final-episodes", "0"]


def _train(out: Path, hyperparams: str, *extra: str) -> None:
    argv = _argv(out, hyperparams) + ["--env-kwargs", "duration=4.0,plant_uncertainty=0.5", *extra]
    assert train.main(argv) == 0


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    """The smoke training: 256 steps of PPO on BAUVYaw-v0 (output feedback, 2 envs)."""
    out = tmp_path_factory.mktemp("train") / "run"
    _train(out, TINY_PPO, "observation=output")
    return out


def test_smoke_training_saves_reloads_and_evaluates(run_dir: Path) -> None:
    for name in ("model", "best_model", "checkpoints/step_128", "checkpoints/step_256"):
        assert (run_dir / f"{name}.zip").is_file() and (run_dir / f"{name}.json").is_file(), name
    meta = agents.read_metadata(run_dir / "model.zip")
    assert meta["env_id"] == "BAUVYaw-v0" and meta["algo"] == "ppo" and meta["num_timesteps"] == 256
    assert meta["env_kwargs"] == {
        "command": "random",
        "plant_uncertainty": 0.5,
        "duration": 4.0,
        "observation": "output",
    }
    assert meta["features"]["n_stack"] == 4  # output feedback: frame stacking
    assert meta["normalization"] is None
    # Reload as a policy and run it on a thesis scenario it never saw, like a baseline.
    env = gym.make("BAUVYaw-v0", scenario="ch5-A2", observation="output")
    policy = agents.load(run_dir, env)
    assert isinstance(policy, baselines.Policy)
    assert policy.env_id == "BAUVYaw-v0" and policy.env_kwargs == {"observation": "output"}
    trace = rollout(env, policy, seed=3)
    assert trace.status in ("ok", "terminated")
    assert trace.actions.shape[1] == 1 and np.all(np.abs(trace.actions) <= 1.0)


def test_reloaded_policy_acts_as_the_trained_model(run_dir: Path) -> None:
    """The policy on raw observations == the SB3 model on the training wrapper's features."""
    from stable_baselines3 import PPO

    model = PPO.load(run_dir / "model.zip", device="cpu")
    meta = agents.read_metadata(run_dir / "model.zip")
    kwargs = dict(meta["env_kwargs"], command={"kind": "turn", "rate": 3 * DEG}, duration=10.0)
    raw = gym.make("BAUVYaw-v0", **kwargs)
    wrapped = FeatureWrapper(gym.make("BAUVYaw-v0", **kwargs), agents.FeatureMap.from_dict(meta["features"]))
    policy = agents.load(run_dir / "model.zip", raw)
    obs, _ = raw.reset(seed=5)
    features, _ = wrapped.reset(seed=5)
    policy.reset()
    for _ in range(40):
        expected, _ = model.predict(features, deterministic=True)
        action, _ = policy.predict(obs)
        np.testing.assert_array_equal(action, expected)
        obs, *_ = raw.step(action)
        features, *_ = wrapped.step(expected)
    # Batched rows behave as independent single rows (memory per row, episode_start resets rows).
    rows = np.stack([obs, obs * 0.5, obs])
    batch, _ = policy.predict(rows, episode_start=np.ones(3, dtype=bool))
    single = []
    for row in rows:
        policy.reset()
        single.append(policy.predict(row)[0])
    # (a batched matrix product may round differently in the last float32 bits)
    np.testing.assert_allclose(batch, np.array(single), rtol=1e-5, atol=1e-7)


def test_learned_policy_and_baseline_through_evaluate_policy(run_dir: Path) -> None:
    """SB3's evaluate_policy on one env instance gives the same return as our rollout, for both."""
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor

    env = Monitor(gym.make("BAUVYaw-v0", scenario="ch5-A2", observation="output", duration=8.0))
    for policy in (agents.load(run_dir, env), baselines.make("heading-pd", env)):
        returns, lengths = evaluate_policy(
            policy, env, n_eval_episodes=2, deterministic=True, return_episode_rewards=True
        )
        reference = rollout(env, policy, seed=0)
        # A fixed scenario: both episodes are identical only if episode_start resets the memory.
        assert returns[0] == pytest.approx(returns[1], rel=1e-9)
        assert returns[0] == pytest.approx(reference.episode_return, rel=1e-6)
        assert lengths[0] == len(reference.actions)


def test_control_limit_is_compensated(run_dir: Path) -> None:
    """In an env with half the bias limit, the normalized action doubles: same physical bias."""
    kwargs = {"scenario": "ch5-A2", "observation": "output"}
    wide = agents.load(run_dir, gym.make("BAUVYaw-v0", **kwargs))
    narrow_env = gym.make("BAUVYaw-v0", max_bias=30 * DEG, **kwargs)
    narrow = agents.load(run_dir, narrow_env)
    obs = np.array([0.01, 0.02, 0.015], dtype=np.float32)
    a_wide, _ = wide.predict(obs)
    a_narrow, _ = narrow.predict(obs)
    if abs(a_wide[0]) < 0.5:
        assert a_narrow[0] * 30 * DEG == pytest.approx(a_wide[0] * 60 * DEG, rel=1e-6)
    else:
        assert abs(a_narrow[0]) == pytest.approx(1.0)


def test_agent_rejects_a_mismatched_env(run_dir: Path) -> None:
    with pytest.raises(ValueError, match="observations of shape"):
        agents.load(run_dir, gym.make("BAUVYaw-v0", observation="state"))
    with pytest.raises(ValueError, match="decision interval"):
        agents.load(run_dir, gym.make("BAUVYaw-v0", observation="output", cycles_per_decision=2))
    with pytest.raises(FileNotFoundError, match="no trained model"):
        agents.load(run_dir / "missing.zip")


def test_feature_stack_shifts_frames_and_integrates_the_error() -> None:
    env = gym.make("BAUVYaw-v0", observation="output")
    fmap = default_feature_map(env)
    assert (fmap.kind, fmap.n_stack, fmap.frame_dim) == ("bauv-tracking", 4, 6)
    state = fmap.initial_state(1)
    T = env.unwrapped.T
    f1 = fmap.features(np.array([[0.0, 0.1, 0.05]]), state)[0].reshape(4, 6)
    fmap.record_action(np.array([[0.3]]), state)
    f2 = fmap.features(np.array([[0.02, 0.1, 0.1]]), state)[0].reshape(4, 6)
    np.testing.assert_array_equal(f2[2], f1[3])  # the previous frame moved one slot back
    e = fmap.e_scale
    rate, e_cmd, e_ref, w, z, prev = f2[3]
    assert rate == pytest.approx(0.02 / T / fmap.rate_scale, rel=1e-6)
    assert e_cmd == pytest.approx((0.1 - 0.02) / e, rel=1e-6)
    assert e_ref == pytest.approx((0.1 - 0.02) / e, rel=1e-6)
    assert w == pytest.approx(0.0, abs=1e-7)
    assert z == pytest.approx(T * (0.05 + 0.08) / e, rel=1e-5)
    assert prev == pytest.approx(0.3)
    with pytest.raises(ValueError, match="features.kind must be one of"):
        FeatureMap(kind="pixels")


def test_parse_env_kwargs() -> None:
    parsed = train.parse_env_kwargs(["observation=output,fin_offset=0.03944", "command={'kind': 'turn', 'rate': 0.05}"])
    assert parsed == {"observation": "output", "fin_offset": 0.03944, "command": {"kind": "turn", "rate": 0.05}}
    assert train.parse_env_kwargs(["speed:(1.0, 2.0)"]) == {"speed": (1.0, 2.0)}
    with pytest.raises(ValueError, match="key=value"):
        train.parse_env_kwargs(["observation"])


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--env", "Nope-v0"], "unknown environment 'Nope-v0'; valid: .*BAUVYaw-v0"),
        (["--algo", "dqn"], r"unknown algorithm 'dqn'; valid: \['ppo', 'recurrent-ppo', 'sac', 'td3', 'tqc'\]"),
        (["--timesteps", "0"], "--timesteps must be >= 1"),
        (["--env-kwargs", "observation"], "key=value"),
        (["--env-kwargs", "wings=2"], r"unknown keyword\(s\) \['wings'\]; valid:"),
        (["--hyperparams", "/nonexistent.yml"], "does not exist"),
        (["--resume", "/nonexistent.zip"], "no trained model"),
    ],
)
def test_bad_input(argv: list[str], message: str, capsys, tmp_path: Path) -> None:
    with pytest.raises(SystemExit) as exc:
        train.main([*argv, "--out", str(tmp_path / "x"), "--final-episodes", "0"])
    assert exc.value.code == 2
    assert re.search(message, capsys.readouterr().err)


def test_bad_hyperparameter_files(capsys, tmp_path: Path) -> None:
    cases = {
        "BAUVYaw-v0:\n  learning_rat: 0.001\n": (
            r"unknown hyperparameter key\(s\) \['learning_rat'\] for PPO; valid: .*learning_rate"
        ),
        "Pendulum-v1:\n  n_envs: 1\n": r"has no entry for 'BAUVYaw-v0'; it has: \['Pendulum-v1'\]",
        "BAUVYaw-v0:\n  env_wrapper: foo.Bar\n": r"env_wrapper must be .agents.features.FeatureWrapper.",
        "BAUVYaw-v0:\n  vec_env_wrapper: foo.Bar\n": "not supported",
    }
    for i, (text, message) in enumerate(cases.items()):
        file = tmp_path / f"h{i}.yml"
        file.write_text(text)
        with pytest.raises(SystemExit):
            train.main(["--hyperparams", str(file), "--out", str(tmp_path / "x"), "--final-episodes", "0"])
        assert re.search(message, capsys.readouterr().err), text


def test_resume_mismatch_is_rejected(run_dir: Path, capsys, tmp_path: Path) -> None:
    with pytest.raises(SystemExit):
        train.main(["--algo", "sac", "--resume", str(run_dir / "model.zip"), "--out", str(tmp_path / "x")])
    assert "trained with --env BAUVYaw-v0 --algo ppo" in capsys.readouterr().err


def test_default_hyperparameter_files_are_valid() -> None:
    """Every shipped file builds its algorithm's keywords for every env id it lists: the defaults
    (``ALGO.yml``) and the experiments' ``--hyperparams`` files (``experiments/ALGO-....yml``)."""
    import yaml

    from agents.hyperparams import HYPERPARAMS_DIR, algorithm_kwargs, load_hyperparams

    files = [(file.stem, None, file) for file in sorted(HYPERPARAMS_DIR.glob("*.yml"))]
    files += [(f.stem.split("-")[0], f, f) for f in sorted((HYPERPARAMS_DIR / "experiments").glob("*.yml"))]
    assert len(files) > len(list(HYPERPARAMS_DIR.glob("*.yml")))  # the experiments are found
    for algo, path, file in files:
        cls = agents.algorithm_class(algo)
        for env_id in yaml.safe_load(file.read_text()):
            settings = load_hyperparams(algo, env_id, path)
            kwargs = algorithm_kwargs(cls, settings, 1)
            assert "policy_kwargs" in kwargs and settings["n_timesteps"] > 0


@pytest.mark.slow
def test_resume_and_normalization(tmp_path: Path) -> None:
    """Resume a normalized run from a checkpoint; the reloaded policy matches VecNormalize + model."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    out = tmp_path / "norm"
    _train(out, TINY_PPO + "  normalize: true\n")
    assert (
        train.main(
            ["--resume", str(out / "checkpoints" / "step_128.zip"), "--timesteps", "384", "--out", str(out)]
            + ["--hyperparams", str(tmp_path / "norm.yml"), "--eval-freq", "0", "--final-episodes", "0"]
        )
        == 0
    )
    meta = agents.read_metadata(out / "model.zip")
    assert meta["num_timesteps"] == 384 and meta["normalization"] is not None
    fmap = FeatureMap.from_dict(meta["features"])
    venv = VecNormalize(DummyVecEnv([lambda: FeatureWrapper(gym.make("BAUVYaw-v0", **meta["env_kwargs"]), fmap)]))
    venv.training = False
    venv.obs_rms.mean = np.array(meta["normalization"]["mean"])
    venv.obs_rms.var = np.array(meta["normalization"]["var"])
    model = PPO.load(out / "model.zip", device="cpu")
    raw = gym.make("BAUVYaw-v0", **meta["env_kwargs"])
    policy = agents.load(out / "model.zip", raw)
    venv.seed(11)
    features = venv.reset()
    obs, _ = raw.reset(seed=11)
    for _ in range(20):
        expected, _ = model.predict(features, deterministic=True)
        action, _ = policy.predict(obs)
        np.testing.assert_allclose(action, expected[0], rtol=1e-6, atol=1e-7)
        obs, *_ = raw.step(action)
        features, *_ = venv.step(expected)


@pytest.mark.slow
def test_agent_through_the_evaluation_script(run_dir: Path, tmp_path: Path) -> None:
    if importlib.util.find_spec("baselines.evaluate") is None:
        pytest.skip("baselines/evaluate.py is not there yet")
    result = subprocess.run(
        [sys.executable, "-m", "baselines.evaluate", "--agent", str(run_dir / "model.zip"), "--scenario", "ch5-A2"]
        + ["--controller", "heading-pd", "--jobs", "1", "--no-figures", "--out", str(tmp_path / "ev")],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
    data = json.loads((tmp_path / "ev" / "results.json").read_text())
    assert "agent:model" in json.dumps(data)
    assert "agent:model" in result.stdout


def test_goal_comparison_from_runs_csv(tmp_path: Path, capsys) -> None:
    """agents.compare: best baseline by mean RMS over completed episodes, paired ratio, peak rule."""
    from agents.compare import main as compare

    header = "scenario,controller,episode,seed,status,rms_error,peak_control,settling_time\n"
    rows = [
        ("s1", "mrac-state", 0, 0, "ok", 0.02, 0.5, 10.0),
        ("s1", "mrac-state", 1, 1, "terminated", 0.9, 1.0, ""),
        ("s1", "indirect-adaptive", 0, 0, "ok", 0.03, 0.4, 12.0),
        ("s1", "indirect-adaptive", 1, 1, "ok", 0.05, 0.4, 14.0),
        ("s1", "agent:a", 0, 0, "ok", 0.025, 0.3, 11.0),
        ("s1", "agent:a", 1, 1, "ok", 0.035, 0.45, 11.0),
    ]
    (tmp_path / "runs.csv").write_text(header + "".join(",".join(map(str, r)) + "\n" for r in rows))
    assert compare([str(tmp_path), "--agent", "agent:a"]) == 0
    line = next(x for x in capsys.readouterr().out.splitlines() if x.startswith("| s1"))
    cells = [c.strip() for c in line.strip("|").split("|")]
    assert cells[1] == "mrac-state (1/2)"  # 0.02 over its completed episode beats 0.04
    assert float(cells[4]) == pytest.approx(0.03 / 0.02)  # agent mean 0.03 / 0.02
    assert float(cells[5]) == pytest.approx(0.025 / 0.02)  # paired on seed 0 only
    assert cells[-1] == "yes"  # ratio 1.5 allowed, worst peak 0.45 <= 0.5
    assert compare([str(tmp_path), "--agent", "agent:a", "--max-ratio", "1.4"]) == 0
    assert capsys.readouterr().out.rstrip().endswith("goal met on every scenario: no")


def test_reward_only_normalization_leaves_observations_unchanged(run_dir: Path) -> None:
    """normalize: dict(norm_obs=False, ...) saves statistics the policy must not apply."""
    env = gym.make("BAUVYaw-v0", scenario="ch5-A2", observation="output")
    plain = agents.load(run_dir, env)
    dim = plain.feature_map.dim
    stats = {"norm_obs": False, "mean": [5.0] * dim, "var": [9.0] * dim, "epsilon": 1e-8, "clip_obs": 10.0}
    reward_only = agents.LearnedPolicy(env, plain.model, plain.feature_map, normalization=stats)
    applied = agents.LearnedPolicy(env, plain.model, plain.feature_map, normalization={**stats, "norm_obs": True})
    obs = np.array([0.01, 0.05, 0.04], dtype=np.float32)
    np.testing.assert_array_equal(reward_only.predict(obs)[0], plain.predict(obs)[0])
    features = plain.feature_map.features(obs[None], plain.feature_map.initial_state(1))
    expected = plain.model.predict(np.clip((features - 5.0) / 3.0, -10, 10), deterministic=True)[0][0]
    np.testing.assert_allclose(applied.predict(obs)[0], expected, rtol=1e-6)


@pytest.mark.slow
def test_training_without_optional_packages(tmp_path: Path, monkeypatch, capsys) -> None:
    """No tqdm/rich: the simple progress lines; no tensorboard: a note and no tb/ directory."""
    real = importlib.util.find_spec
    monkeypatch.setattr(
        train.importlib.util,
        "find_spec",
        lambda name, *a: None if name in ("tqdm", "rich", "tensorboard") else real(name, *a),
    )
    out = tmp_path / "bare"
    _train(out, TINY_PPO)
    text = capsys.readouterr().out
    assert "tensorboard is not installed" in text
    assert "100.0 %" in text and "eta" in text
    assert not (out / "tb").exists() and (out / "model.zip").is_file()


@pytest.mark.parametrize("model", sorted((ROOT / "agents" / "models").glob("*.zip")), ids=lambda p: p.stem)
def test_committed_models_load_and_track(model: Path) -> None:
    """The models of docs/rl.md still load with the current code and complete a nominal thesis case."""
    policy = agents.load(model)
    scenario = {"BAUVYaw-v0": "ch5-A2", "DivePlane-v0": "ch3-A2"}[policy.env_id]
    env = gym.make(policy.env_id, scenario=scenario, **policy.env_kwargs)
    trace = rollout(env, agents.load(model, env), seed=0)
    assert trace.status == "ok", trace.reason
    error = trace.signal("error")
    reference = trace.signal("reference")
    # tracking, not just surviving: the final error is a small fraction of the commanded change
    assert abs(error[-1]) < 0.05 * np.max(np.abs(reference))


# ---------------------------------------------------------------------- data, not code
class _Marker:
    """Unpickling this creates ``path``: proof that something unpickled it."""

    def __init__(self, path: Path) -> None:
        self.path = str(path)

    def __reduce__(self):
        return (open, (self.path, "w"))


def test_hyperparameter_strings_are_parsed_not_evaluated() -> None:
    import torch

    value = parse_expression(
        "dict(log_std_init=-1.5, net_arch=dict(pi=[64, 64], vf=[32]), activation_fn=nn.Tanh, "
        "optimizer_class=th.optim.Adam, ortho_init=False, optimizer_kwargs={'eps': 1e-5}, sizes=(1, 2))"
    )
    assert value == {
        "log_std_init": -1.5,
        "net_arch": {"pi": [64, 64], "vf": [32]},
        "activation_fn": torch.nn.Tanh,
        "optimizer_class": torch.optim.Adam,
        "ortho_init": False,
        "optimizer_kwargs": {"eps": 1e-5},
        "sizes": (1, 2),
    }
    refused = {
        "th.os.system('true')": r"the only call allowed is dict\(...\), got a call of th.os.system",
        "__import__('os')": "got a call of __import__",
        "dict(x=nn.Module)": "name 'nn.Module' is not allowed",
        "dict(x=th.nn.ReLU.__init__)": r"name 'th.nn.ReLU.__init__' is not allowed",
        "dict(**kw)": "keyword arguments only",
        "dict(a=1 + 2)": "'1 \\+ 2' is not allowed",
        "[x for x in 'ab']": "is not allowed",
        "dict(a=": "cannot parse",
        "(" * 5000 + ")" * 5000: "at most 10000|nested too deeply|cannot parse",
    }
    for text, message in refused.items():
        with pytest.raises(ValueError, match=message):
            parse_expression(text, "policy_kwargs")


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ("  policy_kwargs: \"dict(net_arch=th.os.system('touch {marker}'))\"\n", r"the only call allowed is dict"),
        ("  normalize: \"th.os.system('touch {marker}')\"\n", r"normalize.*the only call allowed is dict"),
        ("  n_steps: !!python/object/apply:os.system ['touch {marker}']\n", "is not valid YAML"),
    ],
)
def test_attack_strings_in_hyperparameter_files_do_not_run(body: str, message: str, tmp_path: Path, capsys) -> None:
    marker = tmp_path / "marker"
    file = tmp_path / "attack.yml"
    file.write_text("BAUVYaw-v0:\n  n_envs: 1\n" + body.format(marker=marker))
    with pytest.raises(SystemExit) as exc:
        train.main(["--hyperparams", str(file), "--out", str(tmp_path / "x"), "--final-episodes", "0"])
    assert exc.value.code == 2
    assert re.search(message, capsys.readouterr().err)
    assert not marker.exists()


def test_resume_of_a_tampered_zip_runs_no_code(run_dir: Path, tmp_path: Path) -> None:
    """The zip's pickled policy class is a payload; resuming rebuilds the class from the metadata."""
    marker = tmp_path / "marker"
    with zipfile.ZipFile(run_dir / "model.zip") as archive:
        members = {name: archive.read(name) for name in archive.namelist()}
    data = json.loads(members["data"])
    data["policy_class"] = {":serialized:": base64.b64encode(pickle.dumps(_Marker(marker))).decode()}
    members["data"] = json.dumps(data).encode()
    tampered = tmp_path / "tampered.zip"
    with zipfile.ZipFile(tampered, "w") as archive:
        for name, blob in members.items():
            archive.writestr(name, blob)
    (tmp_path / "tampered.json").write_text((run_dir / "model.json").read_text())
    out = tmp_path / "resumed"
    argv = ["--resume", str(tampered), "--timesteps", "384", "--out", str(out), "--eval-freq", "0"]
    argv += ["--hyperparams", str(run_dir.parent / "run.yml"), "--final-episodes", "0"]
    assert train.main(argv) == 0
    assert not marker.exists()
    assert agents.read_metadata(out / "model.zip")["num_timesteps"] == 384


def test_resume_of_a_corrupt_zip_and_bad_out_paths_exit_2(run_dir: Path, tmp_path: Path, capsys) -> None:
    corrupt = tmp_path / "corrupt.zip"
    corrupt.write_bytes((run_dir / "model.zip").read_bytes()[:3000])
    (tmp_path / "corrupt.json").write_text((run_dir / "model.json").read_text())
    a_file = tmp_path / "a_file"
    a_file.write_text("not a directory")
    cases = [
        (["--resume", str(corrupt), "--out", str(tmp_path / "r")], "corrupt.zip: not a readable model zip"),
        (["--out", str(a_file)], "a_file is an existing file, not a directory"),
        (["--out", str(a_file / "sub" / "run")], "a_file is an existing file, not a directory"),
    ]
    for argv, message in cases:
        with pytest.raises(SystemExit) as exc:
            train.main([*argv, "--final-episodes", "0", "--timesteps", "100000"])
        assert exc.value.code == 2
        err = capsys.readouterr().err
        assert message in err and "Traceback" not in err
    assert not (tmp_path / "r").exists()  # refused before anything was written


# ---------------------------------------------------------------------- interrupt and resume
def _wait_for(path: Path, process: subprocess.Popen, timeout: float = 120.0) -> None:
    import time

    deadline = time.monotonic() + timeout
    while not path.is_file():
        assert process.poll() is None, process.communicate()
        assert time.monotonic() < deadline, f"{path} did not appear"
        time.sleep(0.05)


@pytest.mark.slow
def test_interrupted_training_saves_and_resumes_with_its_history(tmp_path: Path) -> None:
    """Ctrl-C (SIGINT) of a real train.py process, then the printed resume command (in-process)."""
    signum = signal.SIGINT
    out = tmp_path / "run"
    argv = _argv(out, TINY_PPO, timesteps=1_000_000) + ["--env-kwargs", "duration=4.0"]
    process = subprocess.Popen(
        [sys.executable, str(ROOT / "train.py"), *argv],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    _wait_for(out / "evaluations.npz", process)  # training is under way: one held-out evaluation done
    process.send_signal(signum)
    stdout, stderr = process.communicate(timeout=120)
    assert process.returncode == 128 + signum, stderr
    assert "Traceback" not in stderr
    meta = agents.read_metadata(out / "model.zip")
    steps = meta["num_timesteps"]
    assert meta["interrupted"] is True and 128 <= steps < 1_000_000
    assert steps % 128 == 2  # stopped one env step into the rollout after the signal: the last one was trained on
    history = meta["evaluations"]
    assert len(history["timesteps"]) >= 1 and history["timesteps"][-1] <= steps
    assert meta["train_seconds"] > 0
    agents.load(out / "model.zip")  # a loadable agent
    command = next(line.strip() for line in stdout.splitlines() if line.strip().startswith("python train.py"))
    resume = shlex.split(command)[2:]
    assert resume[resume.index("--resume") + 1] == str(out / "model.zip")

    # A recorded perfect score (returns are costs <= 0): no later evaluation may replace the best model.
    best = json.loads((out / "best_model.json").read_text())
    history["results"][0] = [0.0]
    (out / "model.json").write_text(json.dumps(meta))
    resume[resume.index("--timesteps") + 1] = str(steps + 256)
    assert train.main(resume) == 0

    after = agents.read_metadata(out / "model.zip")
    assert after["num_timesteps"] == steps + 256 and "interrupted" not in after
    timesteps = after["evaluations"]["timesteps"]
    assert timesteps[: len(history["timesteps"])] == history["timesteps"]  # the history continues
    assert len(timesteps) > len(history["timesteps"]) and timesteps[-1] > steps
    assert after["evaluations"]["results"][0] == [0.0]
    saved = np.load(out / "evaluations.npz")
    np.testing.assert_array_equal(saved["timesteps"], timesteps)
    assert json.loads((out / "best_model.json").read_text())["num_timesteps"] == best["num_timesteps"]
    assert after["train_seconds"] > meta["train_seconds"]


def test_sigterm_stops_training_cleanly(tmp_path: Path, capsys) -> None:
    """SIGTERM (e.g. a batch scheduler's stop) delivered to this process while train.main runs."""
    import os
    import threading

    out = tmp_path / "run"
    argv = _argv(out, TINY_PPO, timesteps=1_000_000) + ["--env-kwargs", "duration=4.0"]

    def stop_when_training() -> None:
        import time

        while not (out / "evaluations.npz").is_file():
            time.sleep(0.02)
        os.kill(os.getpid(), signal.SIGTERM)

    sender = threading.Thread(target=stop_when_training, daemon=True)
    previous = signal.getsignal(signal.SIGTERM)
    sender.start()
    assert train.main(argv) == 128 + signal.SIGTERM
    sender.join(timeout=10)
    assert signal.getsignal(signal.SIGTERM) is previous  # the handler is train.py's only while it trains
    assert "interrupted by SIGTERM" in capsys.readouterr().out
    meta = agents.read_metadata(out / "model.zip")
    assert meta["interrupted"] is True and meta["num_timesteps"] < 1_000_000
    agents.load(out / "model.zip")


@pytest.mark.parametrize("algo", ["sac", "td3", "tqc"])
def test_off_policy_agents_load_without_unpickling(algo: str, tmp_path: Path) -> None:
    """Pickled fields of SAC/TD3/TQC zips (policy_kwargs with a class, schedule, train_freq, noise,
    TQC's target entropy) are rebuilt."""
    import torch

    settings = (
        "BAUVYaw-v0:\n  n_envs: 1\n  buffer_size: 1000\n  learning_starts: 40\n  batch_size: 16\n"
        "  learning_rate: lin_1e-3\n  train_freq: [4, 'step']\n"
        '  policy_kwargs: "dict(net_arch=[8, 8], activation_fn=nn.Tanh)"\n'
    ) + ("  noise_type: 'normal'\n  noise_std: 0.2\n" if algo == "td3" else "")
    out = tmp_path / algo
    argv = _argv(out, settings, timesteps=64) + ["--algo", algo, "--eval-freq", "0", "--env-kwargs", "duration=2.0"]
    assert train.main(argv) == 0
    with zipfile.ZipFile(out / "model.zip") as archive:
        data = json.loads(archive.read("data"))
    serialized = {k for k, v in data.items() if isinstance(v, dict) and ":serialized:" in v}
    assert {"policy_kwargs", "learning_rate", "train_freq"} <= serialized
    model = agents.load(out / "model.zip").model
    assert model.policy_kwargs["activation_fn"] is torch.nn.Tanh
    assert model.train_freq.frequency == 4 and model.train_freq.unit.value == "step"
    assert model.learning_rate(1.0) == pytest.approx(1e-3) and model.learning_rate(0.5) == pytest.approx(5e-4)
    if algo == "td3":
        assert repr(model.action_noise) == "NormalActionNoise(mu=[0.], sigma=[0.2])"
    # Plain policy_kwargs are saved as JSON, to which SAC and TQC add use_sde: they load too.
    plain = settings.replace('"dict(net_arch=[8, 8], activation_fn=nn.Tanh)"', '"dict(net_arch=[8, 8])"')
    argv = _argv(tmp_path / "plain", plain, timesteps=64)
    assert train.main(argv + ["--algo", algo, "--eval-freq", "0", "--env-kwargs", "duration=2.0"]) == 0
    assert agents.load(tmp_path / "plain" / "model.zip").model.policy_kwargs["net_arch"] == [8, 8]
    if algo == "tqc":  # its quantile critics, and the target entropy -dim(action) rebuilt from "auto"
        assert type(model).__name__ == "TQC" and model.critic.n_quantiles == 25
        assert float(model.target_entropy) == -1.0
        meta = json.loads((out / "model.json").read_text())
        (out / "model.json").write_text(json.dumps({**meta, "algo": "sac"}))  # a TQC zip labelled SAC
        with pytest.raises(ValueError, match="does not load as the metadata describes it"):
            agents.load(out / "model.zip")


def test_resume_from_a_checkpoint_keeps_the_history_up_to_it(run_dir: Path, tmp_path: Path) -> None:
    """Without a history in the metadata, evaluations.npz of the run is read up to the resumed step."""
    import shutil

    run = tmp_path / "run"
    shutil.copytree(run_dir, run)
    full = np.load(run / "evaluations.npz")
    assert list(full["timesteps"]) == [128, 256]
    checkpoint = run / "checkpoints" / "step_128.json"
    meta = json.loads(checkpoint.read_text())
    del meta["evaluations"]  # as written before the metadata carried it
    checkpoint.write_text(json.dumps(meta))
    argv = ["--resume", str(checkpoint.with_suffix(".zip")), "--timesteps", "256", "--out", str(run)]
    argv += ["--hyperparams", str(run_dir.parent / "run.yml"), "--eval-freq", "0", "--final-episodes", "0"]
    assert train.main(argv) == 0
    history = agents.read_metadata(run / "model.zip")["evaluations"]
    assert history["timesteps"] == [128]  # the point at 256 belonged to the abandoned continuation
    assert history["results"] == full["results"][:1].tolist()
