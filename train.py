#!/usr/bin/env python
"""Train a stable-baselines3 agent on an auv-envs environment and evaluate it on the thesis scenarios.

Example::

    python train.py --env BAUVYaw-v0 --algo ppo --timesteps 300000 --seed 0 --out runs/bauv-ppo
    python train.py --env BAUVYaw-v0 --algo ppo --env-kwargs observation=output --out runs/bauv-ppo-output
    python train.py --env BAUVYaw-v0 --algo recurrent-ppo --env-kwargs observation=output --out runs/bauv-rppo-output
    python train.py --env BAUVYaw-v0 --algo ppo --residual lqi --out runs/bauv-ppo-residual
    python train.py --env BAUVYaw-v0 --algo ppo --resume runs/bauv-ppo/checkpoints/step_200000.zip --out runs/bauv-ppo
    python train.py --env BAUVYaw-v0 --seeds 0-4 --out runs/bauv-seeds [--backend ray [--address auto]]
    python train.py --env BAUVYaw-v0 --sweep agents/sweeps/bauv-ppo.yml --out runs/bauv-sweep [--address auto]

Training distribution (domain randomization, :data:`TRAINING_DEFAULTS`): random commands and
random true-plant factors every episode; ``--env-kwargs`` overrides it. The best model is
chosen by an evaluation callback on *held-out* random episodes (a fixed set of seeds no
training env uses); the final table evaluates on the named thesis scenarios, which training
never sees, with Monte Carlo over plant uncertainty, next to the baselines.

Hyperparameters: ``agents/hyperparams/<algo>.yml`` (rl-baselines3-zoo layout, see
:mod:`agents.hyperparams`) or ``--hyperparams FILE``. Output in ``--out``: ``model.zip`` +
``model.json`` (final), ``best_model.zip`` + ``.json``, ``checkpoints/step_N.zip`` + ``.json``,
``evaluations.npz`` (eval callback), ``monitor/`` (training episodes), ``tb/`` (TensorBoard, if
installed), ``learning_curve.png``, ``final_evaluation.md`` (+ ``.json``). ``--resume PATH`` continues a run
from a saved model up to a total of ``--timesteps`` env steps, with its evaluation history, best
score and wall time. SIGINT/SIGTERM (Ctrl-C) finish the current rollout, save the model with its
metadata and statistics, print the resume command and exit with 128 + the signal number. Output feedback: by
default an MLP on a stack of 4 feature frames (:mod:`agents.features`); ``--algo recurrent-ppo`` (sb3-contrib's
RecurrentPPO, the ``contrib`` extra) trains an LSTM policy on one frame instead.
``--residual CONTROLLER`` trains a residual agent: the network learns a correction of a baseline
controller's action (:mod:`agents.residual`).

Several seeds (``--seeds``, :mod:`agents.seeds`): one run per seed in ``OUT/seed-S/``, locally
in sequence or as Ray Tune trials (``--backend ray``, :mod:`agents.raytune`), then
``OUT/learning_curves.png`` and ``OUT/seeds.md`` over the seeds. A sweep (``--sweep FILE``,
:mod:`agents.sweep`): a Ray Tune search, one train.py run per trial in ``OUT/trials/``, the best
in ``OUT/best/``. Both continue unfinished runs from their newest saved model when the same
command is given again, and Tune restarts a failed trial from there.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import shlex
import signal
import sys
import time
import warnings
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import agents
import auv_envs
from agents.features import FeatureMap, FeatureWrapper, default_feature_map
from agents.hyperparams import algorithm_kwargs, load_hyperparams, normalize_kwargs
from agents.loading import custom_objects, default_policy, load_model, read_zip
from agents.multirun import several_runs
from agents.residual import Residual, ResidualWrapper
from agents.training import (
    Interrupt,
    RunRecord,
    check_output_dir,
    resume_command,
    resume_history,
    training_callbacks,
    versions,
    write_metadata,
)
from baselines.evaluation.options import parse_key_values

#: Default training env keywords per env id: randomized commands and plants (domain randomization).
#: The same distributions are registered as BAUVYawTrain-v0 and DivePlaneTrain-v0 (auv_envs.TRAINING_ENVS) for the zoo.
TRAINING_DEFAULTS: dict[str, dict[str, Any]] = {
    "BAUVYaw-v0": dict(auv_envs.TRAINING_ENVS["BAUVYawTrain-v0"][1]),
    "DivePlane-v0": dict(auv_envs.TRAINING_ENVS["DivePlaneTrain-v0"][1]),
}
#: Plant uncertainty of the final Monte Carlo evaluation per env id (the goal's +-50 % BAUV, +-25 % REMUS).
EVALUATION_UNCERTAINTY = {"BAUVYaw-v0": 0.5, "DivePlane-v0": 0.25}
#: Seeds of the held-out evaluation episodes: offset from the training seeds.
HELD_OUT_SEED_OFFSET = 1_000_000


# ---------------------------------------------------------------------- argument parsing
def parse_env_kwargs(items: list[str] | None) -> dict[str, Any]:
    """``["observation=output,fin_offset=0.03944"]`` -> dict (syntax: :mod:`baselines.evaluation.options`)."""
    return parse_key_values(items, option="--env-kwargs")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="train.py",
        description="Train an SB3 agent on auv-envs and evaluate it on the thesis scenarios.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
        allow_abbrev=False,  # --seeds and --sweep runs rewrite the command line by exact option names
    )
    parser.add_argument("--env", default="BAUVYaw-v0", help="environment id")
    parser.add_argument("--algo", default="ppo", help=f"one of {sorted(agents.ALGORITHMS)}")
    parser.add_argument(
        "--timesteps", type=int, default=None, help="total env steps (default: n_timesteps of the file)"
    )
    parser.add_argument("--seed", type=int, default=None, help="training seed (default 0)")
    parser.add_argument("--seeds", default=None, help="one run per seed in OUT/seed-S, e.g. 0,1,2 or 0-4")
    parser.add_argument("--sweep", default=None, help="Ray Tune search file (see agents/sweeps/)")
    parser.add_argument(
        "--backend", choices=("local", "ray"), default="local", help="where --seeds runs (--sweep: always ray)"
    )
    parser.add_argument("--address", default=None, help="Ray cluster address (auto: the running one; default local)")
    parser.add_argument("--max-failures", type=int, default=2, help="restarts of a failed Ray trial")
    parser.add_argument("--out", default=None, help="output directory (default runs/<env>-<algo>-<seed>)")
    parser.add_argument("--env-kwargs", nargs="+", default=None, help="training env keywords, key=value[,key=value]")
    parser.add_argument("--n-envs", type=int, default=None, help="parallel training envs (default: the file's n_envs)")
    parser.add_argument(
        "--hyperparams", default=None, help="zoo-style YAML file (default agents/hyperparams/<algo>.yml)"
    )
    parser.add_argument("--resume", default=None, help="saved model (.zip with its .json) to continue from")
    parser.add_argument("--eval-freq", type=int, default=50_000, help="env steps between held-out evaluations")
    parser.add_argument("--eval-episodes", type=int, default=10, help="held-out episodes per evaluation")
    parser.add_argument("--checkpoint-freq", type=int, default=100_000, help="env steps between checkpoints")
    parser.add_argument("--final-episodes", type=int, default=5, help="Monte Carlo episodes per scenario (0: skip)")
    parser.add_argument(
        "--final-plant-uncertainty", type=float, default=None, help="plant uncertainty of the final table"
    )
    parser.add_argument("--scenarios", default=None, help="glob of the final table's scenarios (default: matching)")
    parser.add_argument("--max-minutes", type=float, default=None, help="stop training after this wall time")
    parser.add_argument(
        "--residual",
        default=None,
        metavar="CONTROLLER",
        help="train a residual agent: the network corrects this baseline controller's action (agents.residual)",
    )
    parser.add_argument(
        "--residual-scale", type=float, default=None, help="the correction's share of the action range (default 0.25)"
    )
    parser.add_argument("--threads", type=int, default=1, help="torch threads (the machine is shared)")
    parser.add_argument("--verbose", type=int, default=0)
    return parser


def training_residual(args: argparse.Namespace) -> Residual | None:
    """The :class:`Residual` of ``--residual``/``--residual-scale`` (None without ``--residual``)."""
    if args.residual is None:
        if args.residual_scale is not None:
            raise ValueError("--residual-scale needs --residual CONTROLLER")
        return None
    scale = {} if args.residual_scale is None else {"scale": args.residual_scale}
    return Residual(base=args.residual, **scale)


# ---------------------------------------------------------------------- environment construction
def _valid_env_ids() -> list[str]:
    import auv_envs  # noqa: F401

    return sorted(k for k, s in gym.registry.items() if str(s.entry_point).startswith("auv_envs"))


class HeldOutSeeds(gym.Wrapper):
    """Resets cycle through a fixed list of seeds: every evaluation sees the same held-out episodes."""

    def __init__(self, env: gym.Env, seeds: list[int]) -> None:
        super().__init__(env)
        self.seeds = list(seeds)
        self.index = 0

    def restart(self) -> None:
        self.index = 0

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[Any, dict]:
        seed = self.seeds[self.index % len(self.seeds)]
        self.index += 1
        return self.env.reset(seed=seed, options=options)


def make_training_env(
    env_id: str,
    env_kwargs: dict[str, Any],
    feature_map: FeatureMap,
    monitor_file: str | None,
    residual: Residual | None = None,
):
    from stable_baselines3.common.monitor import Monitor

    def factory() -> gym.Env:
        env: gym.Env = Monitor(gym.make(env_id, **env_kwargs), monitor_file)
        if residual is not None:  # below the features: the base controller reads the raw observations
            env = ResidualWrapper(env, residual)
        return FeatureWrapper(env, feature_map)

    return factory


# ---------------------------------------------------------------------- final evaluation
def _final_scenarios(env_id: str, env_kwargs: dict[str, Any], pattern: str | None) -> list[str]:
    from auv_envs.scenarios import scenario_names
    from auv_envs.tasks.bauv_yaw import BAUVYawConfig
    from auv_envs.tasks.dive_plane import DivePlaneConfig, make_config

    names = scenario_names(pattern or "*", env_id=env_id)
    if pattern is None:  # the thesis cases of the plant and decision interval the agent learned
        names = [n for n in names if "random" not in n]
        # Compared on the resolved settings, so the env's own defaults are read, never restated here.
        if env_id == "BAUVYaw-v0":
            d_f = BAUVYawConfig.from_env_keywords(**env_kwargs).nominal_parameters.fin_offset
            names = [
                n
                for n in names
                if math.isclose(BAUVYawConfig.from_env_keywords(scenario=n).nominal_parameters.fin_offset, d_f)
            ]
        if env_id == "DivePlane-v0":
            dt = make_config(**env_kwargs).dt
            names = [n for n in names if math.isclose(DivePlaneConfig.from_scenario(n).dt, dt)]
    return names


def final_evaluation(
    env_id: str,
    env_kwargs: dict[str, Any],
    agent_files: list[Path],
    *,
    episodes: int,
    plant_uncertainty: float,
    pattern: str | None,
    seed: int,
    json_file: Path | None = None,
) -> str:
    """The evaluation script's markdown table (:mod:`baselines.evaluation`, paired seeds) of the
    agents next to each scenario's thesis controllers (and ``heading-pd`` for the BAUV)."""
    from baselines.evaluation import format_table, plan_rows, run_evaluation

    names = _final_scenarios(env_id, env_kwargs, pattern)
    if not names:
        return f"(no scenarios of {env_id} match {pattern!r})"
    controllers = ["thesis", "heading-pd"] if env_id == "BAUVYaw-v0" else ["thesis"]
    rows = plan_rows(names, controllers, agents=[str(path) for path in agent_files])
    evaluation = run_evaluation(rows, episodes=episodes, plant_uncertainty=plant_uncertainty, seed=seed)
    if json_file is not None:  # the numbers of the table, for the aggregate over seeds (agents.seeds)
        from baselines.evaluation.serialize import jsonable

        rows_json = [jsonable(row.to_dict()) for row in evaluation.rows]
        data = {"plant_uncertainty": plant_uncertainty, "episodes": episodes, "rows": rows_json}
        json_file.write_text(json.dumps(data, indent=1) + "\n")
    return format_table(evaluation.rows, markdown=True)


def save_learning_curve(out: Path, title: str) -> Path | None:
    """``learning_curve.png`` from ``evaluations.npz``: held-out return (mean, worst-best) vs env steps."""
    data_file = out / "evaluations.npz"
    if not data_file.is_file() or importlib.util.find_spec("matplotlib") is None:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = np.load(data_file)
    steps, returns = data["timesteps"], data["results"]
    fig, ax = plt.subplots(figsize=(6, 3.5), dpi=100)
    ax.plot(steps, returns.mean(axis=1), color="tab:blue", label="held-out mean return")
    ax.fill_between(
        steps, returns.min(axis=1), returns.max(axis=1), color="tab:blue", alpha=0.2, label="worst to best episode"
    )
    ax.set_xlabel("env steps")
    ax.set_yscale("symlog", linthresh=1.0)  # early returns are ~100x the final ones
    ax.set_ylabel("episode return (symlog)")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    path = out / "learning_curve.png"
    fig.savefig(path)
    plt.close(fig)
    return path


# ---------------------------------------------------------------------- main
def _contrib_version(algo: str) -> dict[str, str]:
    """The sb3-contrib version for the metadata of an algorithm that comes from it."""
    if algo not in agents.CONTRIB_ALGORITHMS:
        return {}
    import sb3_contrib

    return {"sb3_contrib": sb3_contrib.__version__}


def _resume_settings(args: argparse.Namespace, meta: dict[str, Any]) -> dict[str, Any]:
    """The resumed run's hyperparameters (its model was built with them); --hyperparams must agree."""
    saved = dict(meta.get("hyperparams") or {})
    if args.hyperparams is not None:
        given = json.loads(json.dumps(load_hyperparams(args.algo, args.env, args.hyperparams), default=repr))
        differ = sorted(k for k in set(saved) | set(given) if saved.get(k) != given.get(k))
        if differ:
            raise ValueError(
                f"--hyperparams {args.hyperparams} differs from the resumed model's hyperparameters in {differ}; "
                "a resumed run keeps the hyperparameters it was built with (omit --hyperparams)"
            )
    return saved


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parser.parse_args(argv)
    if args.algo not in agents.ALGORITHMS:
        parser.error(f"unknown algorithm {args.algo!r}; valid: {sorted(agents.ALGORITHMS)}")
    if args.algo in agents.CONTRIB_ALGORITHMS:  # its optional package (sb3-contrib) missing: said before anything runs
        try:
            agents.algorithm_class(args.algo)
        except agents.MissingDependencyError as err:
            parser.error(str(err))
    valid_envs = _valid_env_ids()
    if args.env not in valid_envs:
        parser.error(f"unknown environment {args.env!r}; valid: {valid_envs}")
    if args.max_minutes is not None and not args.max_minutes > 0:
        parser.error(f"--max-minutes must be > 0, got {args.max_minutes}")
    for name in ("timesteps", "n_envs", "threads"):
        value = getattr(args, name)
        if value is not None and value < 1:
            parser.error(f"--{name.replace('_', '-')} must be >= 1, got {value}")
    if args.seeds is not None or args.sweep is not None:
        return several_runs(parser, args, argv, main, Path(__file__).resolve(), TRAINING_DEFAULTS)
    for name in ("backend", "address"):
        if getattr(args, name) != parser.get_default(name):
            parser.error(f"--{name} applies to --seeds and --sweep runs only")
    args.seed = 0 if args.seed is None else args.seed
    if args.seed < 0:
        parser.error(f"--seed must be >= 0, got {args.seed}")
    out = Path(args.out or f"runs/{args.env}-{args.algo}-{args.seed}")
    problem = check_output_dir(out)
    if problem:
        parser.error(problem)
    try:
        cli_kwargs = parse_env_kwargs(args.env_kwargs)
        residual = training_residual(args)
        resume_file = agents.model_path(args.resume) if args.resume else None
        resume_meta = agents.read_metadata(resume_file) if resume_file else None
        if resume_meta is not None and (resume_meta["env_id"], resume_meta["algo"]) != (args.env, args.algo):
            raise ValueError(
                f"--resume model was trained with --env {resume_meta['env_id']} --algo {resume_meta['algo']}, "
                f"not --env {args.env} --algo {args.algo}"
            )
        if resume_meta is not None:
            saved = resume_meta.get("residual")
            if args.residual is None and saved is not None:
                residual = Residual.from_dict(saved)  # a resumed run keeps its base controller
            elif (residual.to_dict() if residual else None) != saved:
                raise ValueError(f"--residual differs from the resumed model's residual {saved}")
            settings = _resume_settings(args, resume_meta)
        else:
            settings = load_hyperparams(args.algo, args.env, args.hyperparams)
    except (ValueError, FileNotFoundError) as err:
        parser.error(str(err))

    import torch

    torch.set_num_threads(args.threads)
    if importlib.util.find_spec("tqdm") is not None:  # SB3's rich progress bar is "experimental" in tqdm
        from tqdm import TqdmExperimentalWarning

        warnings.filterwarnings("ignore", category=TqdmExperimentalWarning)
    algo_cls = agents.algorithm_class(args.algo)
    if resume_meta is not None:
        env_kwargs = dict(resume_meta["env_kwargs"], **cli_kwargs)
    else:
        env_kwargs = dict(TRAINING_DEFAULTS.get(args.env, {}), **(settings.get("env_kwargs") or {}), **cli_kwargs)
    try:
        probe = gym.make(args.env, **env_kwargs)
        if residual is not None:
            residual.build(probe)  # the base controller must fit the training env (observation mode)
        n_stack = settings.get("frame_stack")
        if n_stack is None and args.algo in agents.RECURRENT_ALGORITHMS:
            n_stack = 1  # the LSTM is the memory: one feature frame (recorded as the feature map's n_stack)
        feature_map = (
            FeatureMap.from_dict(resume_meta["features"])
            if resume_meta is not None
            else default_feature_map(probe, None if n_stack is None else int(n_stack))
        )
        kwargs = algorithm_kwargs(algo_cls, settings, int(np.prod(probe.action_space.shape)))
        norm_kwargs = normalize_kwargs(settings)
        history: dict[str, np.ndarray] = {}
        if resume_meta is not None:  # the zip checked before anything is written (it is loaded after the envs)
            custom_objects(resume_meta, read_zip(resume_file), algo_cls, probe.action_space, resume_file)
            history = resume_history(resume_file, resume_meta)
            episodes = history["results"].shape[1] if len(history.get("timesteps", [])) else args.eval_episodes
            if args.eval_freq > 0 and episodes != args.eval_episodes:
                raise ValueError(
                    f"--eval-episodes {args.eval_episodes} differs from the resumed run's {episodes} "
                    "(its evaluation history continues with the same held-out episodes)"
                )
    except (ValueError, TypeError) as err:
        parser.error(str(err))
    n_envs = args.n_envs or int(settings.get("n_envs", 1))
    total = args.timesteps or int(float(settings.get("n_timesteps", 100_000)))
    if resume_meta is not None and int(resume_meta["num_timesteps"]) >= total:
        parser.error(f"--resume model already has {resume_meta['num_timesteps']} steps >= --timesteps {total}")
    try:
        (out / "monitor").mkdir(parents=True, exist_ok=True)
    except OSError as err:
        parser.error(f"--out {out}: cannot create the output directory ({err})")

    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    venv: Any = DummyVecEnv(
        [
            make_training_env(args.env, env_kwargs, feature_map, str(out / "monitor" / str(i)), residual)
            for i in range(n_envs)
        ]
    )
    venv.seed(args.seed)
    eval_seeds = [args.seed + HELD_OUT_SEED_OFFSET + i for i in range(max(1, args.eval_episodes))]
    eval_venv: Any = DummyVecEnv(
        [lambda: HeldOutSeeds(make_training_env(args.env, env_kwargs, feature_map, None, residual)(), eval_seeds)]
    )
    if norm_kwargs is not None:
        venv = VecNormalize(venv, **{"gamma": float(settings.get("gamma", 0.99)), **norm_kwargs})
        eval_venv = VecNormalize(eval_venv, training=False, **{**norm_kwargs, "norm_reward": False})
        stats = (resume_meta or {}).get("normalization")
        if stats and "mean" in stats:
            venv.obs_rms.mean, venv.obs_rms.var = np.array(stats["mean"]), np.array(stats["var"])
            venv.obs_rms.count = stats["count"]
        if stats and "return_mean" in stats:
            venv.ret_rms.mean, venv.ret_rms.var = stats["return_mean"], stats["return_var"]
            venv.ret_rms.count = stats["return_count"]

    tensorboard = importlib.util.find_spec("tensorboard") is not None
    if not tensorboard:
        print("note: tensorboard is not installed, no TensorBoard logs (pip install tensorboard)")
    tb_dir = str(out / "tb") if tensorboard else None
    if resume_meta is not None:
        try:
            model = load_model(resume_file, resume_meta, algo_cls, venv.action_space, env=venv, tensorboard_log=tb_dir)
        except ValueError as err:
            parser.error(str(err))
        remaining = total - int(model.num_timesteps)
    else:
        try:
            model = algo_cls(
                settings.get("policy", default_policy(algo_cls)),
                venv,
                seed=args.seed,
                verbose=args.verbose,
                tensorboard_log=tb_dir,
                device="cpu",
                **kwargs,
            )
        except (ValueError, TypeError) as err:
            parser.error(f"bad hyperparameters for {args.algo}: {err}")
        remaining = total

    base_meta = {
        "format": agents.FORMAT,
        "algo": args.algo,
        "env_id": args.env,
        "env_kwargs": env_kwargs,
        "control_limit": float(getattr(probe.unwrapped, "control_limit", 1.0)),
        "features": feature_map.to_dict(),
        "residual": residual.to_dict() if residual is not None else None,
        "seed": args.seed,
        "hyperparams": settings,
        "command": "python train.py " + " ".join(shlex.quote(a) for a in argv),
        "versions": dict(versions(), **_contrib_version(args.algo)),
    }
    record = RunRecord(history, float((resume_meta or {}).get("train_seconds", 0.0)))
    interrupt = Interrupt()
    callbacks, use_bar = training_callbacks(args, out, base_meta, eval_venv, n_envs, remaining, record, interrupt)
    print(
        f"training {args.algo} on {args.env} {env_kwargs} for {remaining} steps, {n_envs} env(s), "
        f"features {feature_map.kind} x{feature_map.n_stack}, out {out}",
        flush=True,
    )
    record.start = start = time.perf_counter()
    with interrupt:  # a signal now stops training cleanly; the model is saved before the handlers go
        model.learn(
            total_timesteps=remaining,
            callback=callbacks,
            progress_bar=use_bar,
            reset_num_timesteps=resume_meta is None,
            tb_log_name=args.algo,
        )
        wall = time.perf_counter() - start
        model.save(out / "model.zip")
        extra: dict[str, bool] = {"interrupted": True} if interrupt.count else {}
        if record.budget_reached and not interrupt.count:
            extra["budget_reached"] = True
        write_metadata(out / "model.zip", base_meta, model, venv, record, **extra)
    if (out / "best_model.zip").is_file():  # the best model's wall time is the run's up to now
        meta = json.loads((out / "best_model.json").read_text())
        meta["train_seconds"] = record.seconds()
        (out / "best_model.json").write_text(json.dumps(meta, indent=1, default=repr) + "\n")
    done = int(model.num_timesteps) - (int(resume_meta["num_timesteps"]) if resume_meta else 0)
    print(f"trained {done} steps in {wall:.0f} s ({done / max(wall, 1e-9):.0f} steps/s); saved {out}/model.zip")
    if interrupt.count:
        name = signal.Signals(interrupt.exit_code - 128).name
        saved = f"model, metadata and normalization statistics saved in {out}"
        if model.num_timesteps >= total:
            print(f"interrupted by {name} after the last rollout: {saved}; final evaluation skipped", flush=True)
        else:
            print(
                f"interrupted by {name} at {model.num_timesteps} of {total} steps: {saved}; resume with\n  "
                f"{resume_command(argv, out, total)}",
                flush=True,
            )
        return interrupt.exit_code
    curve = save_learning_curve(out, f"{args.algo.upper()} on {args.env} (seed {args.seed})")
    if curve is not None:
        print(f"learning curve: {curve}")

    if args.final_episodes > 0:
        files = [out / "model.zip"]
        if (out / "best_model.zip").is_file():
            files.append(out / "best_model.zip")
        plant_uncertainty = args.final_plant_uncertainty
        if plant_uncertainty is None:
            plant_uncertainty = EVALUATION_UNCERTAINTY.get(args.env, 0.0)
        table = final_evaluation(
            args.env,
            env_kwargs,
            files,
            episodes=args.final_episodes,
            plant_uncertainty=plant_uncertainty,
            pattern=args.scenarios,
            seed=args.seed + 2 * HELD_OUT_SEED_OFFSET,
            json_file=out / "final_evaluation.json",
        )
        text = (
            f"Final evaluation on the thesis scenarios: plant uncertainty +-{100 * plant_uncertainty:.0f} %, "
            f"{args.final_episodes} paired Monte Carlo episodes per row.\n\n{table}\n"
        )
        (out / "final_evaluation.md").write_text(text)
        print(text)
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except KeyboardInterrupt:  # Ctrl-C outside training (setup, final evaluation): nothing half-written
        print("\ninterrupted (outside training: the models saved so far are complete)", file=sys.stderr)
        sys.exit(128 + signal.SIGINT)
