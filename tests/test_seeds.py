"""train.py --seeds (local backend), the aggregate over seeds, and the checks of --seeds/--sweep options.

The Ray backend, sweeps and fault tolerance are in test_tune.py; these tests need no Ray.
"""

from __future__ import annotations

import importlib.util
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
import scipy.stats

pytest.importorskip("stable_baselines3")

from test_train import ROOT, TINY_PPO, train

import agents
from agents.seeds import parse_seeds, resume_point, strip_options
from agents.sweep import load_sweep


def tiny_argv(tmp: Path, timesteps: int = 256, final_episodes: int = 1) -> list[str]:
    """A short training (2 envs x 64 steps per rollout) with held-out evaluations and checkpoints every 128 steps."""
    file = tmp / "tiny.yml"
    file.write_text(TINY_PPO)
    return [
        *("--timesteps", str(timesteps), "--hyperparams", str(file), "--eval-freq", "128", "--eval-episodes", "1"),
        *("--checkpoint-freq", "128", "--final-episodes", str(final_episodes), "--scenarios", "ch5-A2"),
        *("--env-kwargs", "duration=4.0"),
    ]


def test_parse_seeds() -> None:
    assert parse_seeds("0,1,2,3,4") == parse_seeds("0-4") == [0, 1, 2, 3, 4]
    assert parse_seeds(" 7 , 0-2 ") == [7, 0, 1, 2]
    assert parse_seeds("5") == [5]
    for bad, message in [
        ("3-1", "ends before it starts"),
        ("a", "not a seed or a range"),
        ("-1", "not a seed or a range"),
        ("1.5", "not a seed or a range"),
        ("", "not a seed or a range"),
        ("0-3,2", r"seed\(s\) \[2\] given more than once"),
        ("0-5000", "more than 1000 seeds"),
    ]:
        with pytest.raises(ValueError, match=message):
            parse_seeds(bad)


def test_strip_options() -> None:
    argv = ["--seeds", "0-2", "--env-kwargs", "a=1", "b=2", "--out=x", "--seed", "3", "--verbose", "1"]
    assert strip_options(argv, ("--seeds", "--out", "--seed")) == ["--env-kwargs", "a=1", "b=2", "--verbose", "1"]


@pytest.fixture(scope="module")
def seeds_dir(tmp_path_factory) -> Path:
    """Two seeds trained locally into OUT/seed-0 and OUT/seed-1."""
    tmp = tmp_path_factory.mktemp("seeds")
    assert train.main([*tiny_argv(tmp), "--seeds", "0-1", "--out", str(tmp / "out")]) == 0
    return tmp / "out"


def test_each_seed_is_the_single_run(seeds_dir: Path, tmp_path: Path) -> None:
    """OUT/seed-1 holds what train.py --seed 1 writes on its own: the same files and the same training."""
    assert train.main([*tiny_argv(tmp_path), "--seed", "1", "--out", str(tmp_path / "single")]) == 0
    single, from_seeds = tmp_path / "single", seeds_dir / "seed-1"
    files = {p.relative_to(single) for p in single.rglob("*") if "tb" not in p.parts}
    assert files == {p.relative_to(from_seeds) for p in from_seeds.rglob("*") if "tb" not in p.parts}
    a, b = agents.read_metadata(single), agents.read_metadata(from_seeds)
    assert a["seed"] == b["seed"] == 1 and a["num_timesteps"] == b["num_timesteps"] == 256
    assert a["evaluations"] == b["evaluations"]  # CPU training with the same seed is reproducible
    assert agents.read_metadata(seeds_dir / "seed-0")["evaluations"] != b["evaluations"]


def test_aggregate_table_and_figure(seeds_dir: Path) -> None:
    text = (seeds_dir / "seeds.md").read_text()
    assert (seeds_dir / "learning_curves.png").is_file() or importlib.util.find_spec("matplotlib") is None
    last, best = [], []
    for seed in (0, 1):
        with np.load(seeds_dir / f"seed-{seed}" / "evaluations.npz") as data:
            means = data["results"].mean(axis=1)
        last.append(means[-1])
        best.append(means.max())
    line = next(line for line in text.splitlines() if line.startswith("| held-out return, last evaluation"))
    cells = [c.strip() for c in line.strip("|").split("|")]
    assert [float(c) for c in cells[1:3]] == pytest.approx(last, rel=1e-3)
    # Student-t half-width with n - 1 = 1 degree of freedom, computed independently
    half = scipy.stats.t.ppf(0.975, 1) * np.std(last, ddof=1) / math.sqrt(2)
    mean, rest = cells[3].split(" ± ")
    assert float(mean) == pytest.approx(np.mean(last), rel=1e-3)
    assert float(rest.split()[0]) == pytest.approx(half, rel=1e-3) and "(n=2)" in rest
    assert "held-out return, best" in text and "ch5-A2: RMS error of the final model [deg]" in text
    rows = json.loads((seeds_dir / "seed-0" / "final_evaluation.json").read_text())["rows"]
    assert {r["controller"] for r in rows} >= {"agent:model", "agent:best_model", "heading-pd"}


def test_unfinished_seed_resumes_and_finished_seed_is_kept(seeds_dir: Path, tmp_path: Path, capsys) -> None:
    """Rerunning the command: seed 0 (done) is left alone, seed 1 (killed after its step-128 checkpoint) resumes."""
    out = tmp_path / "out"
    shutil.copytree(seeds_dir, out)
    killed = out / "seed-1"
    for name in ("model", "best_model", "checkpoints/step_256"):
        (killed / f"{name}.zip").unlink()
        (killed / f"{name}.json").unlink()
    (killed / "final_evaluation.md").unlink()
    (killed / "checkpoints" / "step_128.json").write_text('{"format": "auv-')  # a write cut short...
    assert resume_point(killed, 256, 1) == ("fresh", None)  # ...is not a resume point
    shutil.copy2(seeds_dir / "seed-1" / "checkpoints" / "step_128.json", killed / "checkpoints")
    assert resume_point(killed, 256, 1) == ("resume", killed / "checkpoints" / "step_128.zip")
    assert resume_point(out / "seed-0", 256, 1) == ("done", None)
    before = (out / "seed-0" / "model.zip").stat().st_mtime_ns
    capsys.readouterr()
    assert train.main([*tiny_argv(tmp_path), "--seeds", "0,1", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "seed 0: already trained" in printed and "seed 1: resuming from" in printed
    assert (out / "seed-0" / "model.zip").stat().st_mtime_ns == before
    meta = agents.read_metadata(killed)
    assert meta["num_timesteps"] == 256 and "--resume" in meta["command"] and "step_128.zip" in meta["command"]
    original = agents.read_metadata(seeds_dir / "seed-1")["evaluations"]
    assert meta["evaluations"]["timesteps"] == original["timesteps"] == [128, 256]
    assert meta["evaluations"]["results"][0] == original["results"][0]  # the history before the checkpoint is kept


def test_a_run_ended_by_its_time_budget_is_complete(tmp_path: Path, capsys) -> None:
    """--max-minutes ends training with fewer than --timesteps steps: the metadata says so and rerunning
    the --seeds command keeps the run (it does not train another budget); the budget counts the
    time already trained, so a resume of the finished run stops at its first step."""
    out = tmp_path / "out"
    argv = [*tiny_argv(tmp_path, timesteps=100_000, final_episodes=0), "--max-minutes", "0.002", "--eval-freq", "0"]
    assert train.main([*argv, "--seeds", "0", "--out", str(out)]) == 0
    meta = agents.read_metadata(out / "seed-0")
    assert meta["budget_reached"] is True and "interrupted" not in meta
    assert 0 < meta["num_timesteps"] < 100_000 and meta["train_seconds"] >= 0.12
    assert resume_point(out / "seed-0", 100_000, 0) == ("done", None)
    before = (out / "seed-0" / "model.zip").stat().st_mtime_ns
    capsys.readouterr()
    assert train.main([*argv, "--seeds", "0", "--out", str(out)]) == 0
    assert "seed 0: already trained" in capsys.readouterr().out
    assert (out / "seed-0" / "model.zip").stat().st_mtime_ns == before
    resumed = tmp_path / "resumed"
    resume = ["--resume", str(out / "seed-0" / "model.zip"), "--out", str(resumed)]
    assert train.main([*argv, *resume]) == 0
    again = agents.read_metadata(resumed)
    assert again["budget_reached"] is True
    assert again["num_timesteps"] - meta["num_timesteps"] <= 2  # one step of the 2 envs, then the budget stops it


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--seeds", "2-1"], "ends before it starts"),
        (["--seeds", "0,1", "--seed", "3"], "--seed and --seeds exclude each other"),
        (["--seeds", "0,1", "--resume", "x.zip"], "the same command continues unfinished runs"),
        (["--seeds", "0", "--sweep", "s.yml"], "exclude each other"),
        (["--backend", "ray"], "--backend applies to --seeds and --sweep runs only"),
        (["--seeds", "0", "--max-failures", "-1"], "--max-failures must be >= 0"),
        (["--seed", "-1"], "--seed must be >= 0"),
        (["--sweep", "missing.yml"], "does not exist"),
        (["--seeds", "0", "--address", "auto"], "--address needs --backend ray"),
        (["--seeds", "0", "--env-kwargs", "plant_uncertainty=-1"], "plant_uncertainty"),
    ],
)
def test_bad_options_exit_2_and_write_nothing(extra, message, tmp_path: Path, capsys, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as exit_info:
        train.main([*tiny_argv(tmp_path), "--out", str(out), *extra])
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_ray_backend_without_ray_says_install_the_extra(tmp_path: Path, capsys, monkeypatch) -> None:
    from agents import raytune

    real = importlib.util.find_spec

    def find_spec(name: str, *args):
        return None if name.split(".")[0] == "ray" else real(name, *args)

    monkeypatch.setattr(importlib.util, "find_spec", find_spec)
    assert not raytune.ray_available()
    for extra in (["--seeds", "0,1", "--backend", "ray"], ["--sweep", str(ROOT / "agents/sweeps/bauv-ppo.yml")]):
        with pytest.raises(SystemExit) as exit_info:
            train.main([*tiny_argv(tmp_path), "--out", str(tmp_path / "out"), *extra])
        assert exit_info.value.code == 2
        assert "install the ray extra" in capsys.readouterr().err


# ---------------------------------------------------------------------- sweep files (checked without Ray)
def _sweep(tmp_path: Path, text: str, **kw):
    file = tmp_path / "sweep.yml"
    file.write_text(text)
    base = agents.hyperparams.load_hyperparams("ppo", "BAUVYaw-v0")
    return load_sweep(file, "ppo", "BAUVYaw-v0", base, 0, {"command": "random"}, kw.get("cli", {}))


def test_example_sweep_file_is_valid() -> None:
    base = agents.hyperparams.load_hyperparams("ppo", "BAUVYaw-v0")
    plan = load_sweep(ROOT / "agents/sweeps/bauv-ppo.yml", "ppo", "BAUVYaw-v0", base, 0, {"command": "random"})
    assert plan.search == "random" and plan.trials == 8 and plan.scheduler["kind"] == "asha"
    assert set(plan.hyperparams) >= {"learning_rate", "policy_kwargs"} and "plant_uncertainty" in plan.env_kwargs


def test_grid_size(tmp_path: Path) -> None:
    plan = _sweep(tmp_path, "hyperparams: {n_steps: [64, 128, 256]}\nenv_kwargs: {plant_uncertainty: [0.0, 0.5]}\n")
    assert plan.search == "grid" and plan.trials == 6


@pytest.mark.parametrize(
    "text, message",
    [
        ("searhc: grid\nhyperparams: {n_steps: [64]}", r"unknown key\(s\) \['searhc'\]"),
        ("search: bayes\nhyperparams: {n_steps: [64]}", "search must be 'grid' or 'random'"),
        ("hyperparams: {}", "nothing to search"),
        ("hyperparams: {n_stepz: [64]}", r"hyperparams.n_stepz\[0\] = 64: unknown hyperparameter key"),
        ("hyperparams: {n_steps: 64}", "hyperparams.n_steps must be a list of choices"),
        ("hyperparams: {n_steps: []}", "empty list of choices"),
        ("hyperparams: {learning_rate: {uniform: [0.1, 0.2]}}", "a grid search takes lists of values, not uniform"),
        ("search: random\nhyperparams: {learning_rate: {loguniform: [0, 1]}}", "loguniform needs low > 0"),
        ("search: random\nhyperparams: {learning_rate: {uniform: [0.2, 0.1]}}", "low < high"),
        ("search: random\nhyperparams: {learning_rate: {uniform: [.nan, 0.1]}}", "finite numbers"),
        ("search: random\nhyperparams: {n_steps: {randint: [1, 2.5]}}", "randint takes integers"),
        ("hyperparams: {learning_rate: [1e-4]}", "is a string; write a number such as 1.0e-4"),
        ("hyperparams: {n_timesteps: [100]}", "cannot be searched"),
        ("hyperparams: {policy_kwargs: ['dict(x=__import__(\"os\"))']}", r"policy_kwargs\[0\].*only call allowed"),
        ("hyperparams: {policy_kwargs: ['exec(1)']}", "the only call allowed is dict"),
        ("env_kwargs: {plant_uncertainty: [0.5, -1.0]}", r"env_kwargs.plant_uncertainty\[1\] = -1.0"),
        ("env_kwargs: {no_such_keyword: [1]}", r"env_kwargs.no_such_keyword\[0\]"),
        ("samples: 0\nhyperparams: {n_steps: [64]}", "samples must be an integer >= 1"),
        ("scheduler: {kind: hyperband}\nhyperparams: {n_steps: [64]}", "kind: asha"),
        ("scheduler: {kind: asha, grace: 1}\nhyperparams: {n_steps: [64]}", r"unknown scheduler key\(s\) \['grace'\]"),
        ("scheduler: {kind: asha, reduction_factor: 1}\nhyperparams: {n_steps: [64]}", "reduction_factor must be"),
        ("hyperparams: {n_steps: !!python/object/apply:os.system [echo]}", "not valid YAML"),
        ("- 1\n- 2", "expected a mapping"),
        ("hyperparams: {n_steps: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]}\nsamples: 101", "1010 trials, at most 1000"),
    ],
)
def test_bad_sweep_files(text: str, message: str, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=message) as info:
        _sweep(tmp_path, text)
    assert "sweep.yml" in str(info.value)


def test_sweep_key_also_in_env_kwargs_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"env_kwargs \['plant_uncertainty'\] are also given by --env-kwargs"):
        _sweep(tmp_path, "env_kwargs: {plant_uncertainty: [0.5]}", cli={"plant_uncertainty": 0.2})
