"""The parts of ``train.py`` that outlive one process: metadata, resumable history, signals, callbacks.

* :class:`RunRecord` and :func:`write_metadata`: every saved model's metadata carries the
  held-out evaluation history up to it and the accumulated wall time, so a resumed run
  continues them (:func:`resume_history` reads them back);
* :class:`Interrupt`: SIGINT/SIGTERM while training finish the current rollout, then stop;
* :func:`training_callbacks`: checkpoints, the held-out evaluation (seeded with the history
  and the best score), the time budget, the stop on a signal, the fallback progress lines.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import os
import shlex
import signal
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import agents
from agents.loading import evaluation_history
from agents.seeds import strip_options

__all__ = [
    "Interrupt",
    "RunRecord",
    "check_output_dir",
    "resume_command",
    "resume_history",
    "training_callbacks",
    "versions",
    "write_metadata",
]


def check_output_dir(out: Path) -> str | None:
    """Why ``out`` cannot be the output directory (an existing file, a path under a file, read-only), or None."""
    for parent in (out, *out.parents):
        if parent.exists():
            if not parent.is_dir():
                return f"--out {out}: {parent} is an existing file, not a directory"
            if not os.access(parent, os.W_OK | os.X_OK):
                return f"--out {out}: {parent} is not writable"
            return None
    return None


def _normalization_stats(venv: Any) -> dict[str, Any] | None:
    from stable_baselines3.common.vec_env import VecNormalize

    if not isinstance(venv, VecNormalize):
        return None
    stats: dict[str, Any] = {"norm_obs": bool(venv.norm_obs), "epsilon": float(venv.epsilon)}
    if venv.norm_obs:  # VecNormalize keeps observation statistics only when it normalizes them
        stats.update(mean=venv.obs_rms.mean.tolist(), var=venv.obs_rms.var.tolist(), count=float(venv.obs_rms.count))
        stats["clip_obs"] = float(venv.clip_obs)
    if venv.norm_reward:
        stats.update(
            return_mean=float(venv.ret_rms.mean),
            return_var=float(venv.ret_rms.var),
            return_count=float(venv.ret_rms.count),
        )
    return stats


def versions() -> dict[str, str]:
    """The library versions recorded in the metadata."""
    import stable_baselines3
    import torch

    return {
        "stable_baselines3": stable_baselines3.__version__,
        "torch": torch.__version__,
        "gymnasium": gym.__version__,
    }


class RunRecord:
    """What every saved model's metadata carries beyond the model: the evaluation history and wall time.

    Seeded from the resumed model's metadata, so a resumed run continues the history, the best
    score and ``train_seconds`` instead of restarting them.
    """

    def __init__(self, history: dict[str, np.ndarray] | None = None, previous_seconds: float = 0.0) -> None:
        history = history or {}
        self.timesteps: list[int] = [int(t) for t in history.get("timesteps", [])]
        self.results: list[list[float]] = [[float(x) for x in row] for row in history.get("results", [])]
        self.lengths: list[list[int]] = [[int(n) for n in row] for row in history.get("ep_lengths", [])]
        self.previous_seconds = float(previous_seconds)
        self.start = time.perf_counter()
        self.budget_reached = False  #: set when ``--max-minutes`` ended training (the run is complete)

    @property
    def best_mean_reward(self) -> float:
        """The best held-out mean return so far (the eval callback's criterion), -inf without evaluations."""
        return max((float(np.mean(row)) for row in self.results), default=-math.inf)

    def seconds(self) -> float:
        return self.previous_seconds + time.perf_counter() - self.start

    def evaluations(self) -> dict[str, list]:
        return {
            "timesteps": [int(t) for t in self.timesteps],
            "results": [[float(x) for x in row] for row in self.results],
            "ep_lengths": [[int(n) for n in row] for row in self.lengths],
        }


def write_metadata(model_file: Path, base: dict[str, Any], model: Any, venv: Any, record: RunRecord, **extra) -> None:
    """``NAME.json`` beside ``NAME.zip`` (format in :mod:`agents`)."""
    meta = dict(
        base,
        num_timesteps=int(model.num_timesteps),
        normalization=_normalization_stats(venv),
        train_seconds=record.seconds(),
        evaluations=record.evaluations(),
        **extra,
    )
    path = agents.metadata_path(model_file)
    temporary = path.with_name(path.name + ".tmp")
    temporary.write_text(json.dumps(meta, indent=1, default=repr) + "\n")
    os.replace(temporary, path)  # atomic: a run killed mid-write never leaves half a metadata file


def resume_history(resume_file: Path, meta: dict[str, Any]) -> dict[str, np.ndarray]:
    """The evaluation history up to the resumed model: from its metadata, else its run's evaluations.npz."""
    if meta.get("evaluations") is not None:
        return evaluation_history(meta, resume_file)
    run_dir = resume_file.parent.parent if resume_file.parent.name == "checkpoints" else resume_file.parent
    npz = run_dir / "evaluations.npz"
    if not npz.is_file():
        return {}
    with np.load(npz, allow_pickle=False) as data:  # arrays only: no pickled objects
        history = {k: np.asarray(data[k]) for k in ("timesteps", "results", "ep_lengths")}
    keep = history["timesteps"] <= int(meta["num_timesteps"])  # points of this model's past only
    return evaluation_history({"evaluations": {k: v[keep].tolist() for k, v in history.items()}}, npz)


class Interrupt:
    """SIGINT/SIGTERM during training: finish the current rollout, then stop; a second signal stops at once."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.signum: int | None = None
        self.count = 0
        self._previous: dict[int, Any] = {}

    def _handle(self, signum: int, frame: Any) -> None:
        self.signum, self.count = signum, self.count + 1
        what = "finishing the current rollout, then saving" if self.count == 1 else "stopping at the next step"
        print(f"\n{signal.Signals(signum).name} received: {what} (again to stop sooner)", file=sys.stderr, flush=True)

    def __enter__(self) -> Interrupt:
        self._previous = {s: signal.signal(s, self._handle) for s in self.SIGNALS}
        return self

    def __exit__(self, *exc: Any) -> None:
        for s, handler in self._previous.items():
            signal.signal(s, handler)

    @property
    def exit_code(self) -> int:
        return 128 + int(self.signum or signal.SIGINT)  # the shell's convention for a signal


def resume_command(argv: list[str], out: Path, total: int) -> str:
    """The command line that continues this run: the same options with --resume, --timesteps and --out."""
    kept = strip_options(argv, ("--resume", "--timesteps", "--out"))
    kept += ["--resume", str(out / "model.zip"), "--timesteps", str(total), "--out", str(out)]
    return "python train.py " + " ".join(shlex.quote(a) for a in kept)


def training_callbacks(
    args: argparse.Namespace,
    out: Path,
    base_meta: dict,
    eval_venv: Any,
    n_envs: int,
    total: int,
    record: RunRecord,
    interrupt: Interrupt,
):
    from stable_baselines3.common.callbacks import BaseCallback, EvalCallback

    class Checkpoints(BaseCallback):
        """Every ``freq`` env steps: ``checkpoints/step_N.zip`` and its metadata."""

        def __init__(self, freq: int) -> None:
            super().__init__()
            self.freq, self.next = freq, None

        def _on_step(self) -> bool:
            if self.next is None:
                self.next = (self.num_timesteps // self.freq + 1) * self.freq
            if self.num_timesteps >= self.next:
                self.next += self.freq
                path = out / "checkpoints" / f"step_{self.num_timesteps}.zip"
                path.parent.mkdir(parents=True, exist_ok=True)
                self.model.save(path)
                write_metadata(path, base_meta, self.model, self.model.get_env(), record)
            return True

    class BestMetadata(BaseCallback):
        """Writes ``best_model.json`` whenever the eval callback saves a new best model."""

        def _on_step(self) -> bool:
            write_metadata(out / "best_model.zip", base_meta, self.model, self.model.get_env(), record, best=True)
            return True

    class RestartHeldOut(EvalCallback):
        """The eval callback, restarting the held-out seed cycle before every evaluation.

        Its history and best score continue the run record's (a resumed run keeps both); the
        record shares its lists, so every saved metadata holds the history up to then.
        """

        def __init__(self, *a: Any, **kw: Any) -> None:
            super().__init__(*a, **kw)
            self.evaluations_timesteps = record.timesteps
            self.evaluations_results = record.results
            self.evaluations_length = record.lengths
            self.best_mean_reward = record.best_mean_reward

        def _on_step(self) -> bool:
            if self.eval_freq > 0 and self.n_calls % self.eval_freq == 0:
                self.eval_env.env_method("restart")
                self.eval_env.reset()
            return super()._on_step()

    class SimpleProgress(BaseCallback):
        """Fallback progress report (tqdm + rich missing): a line every 10 %."""

        def __init__(self) -> None:
            super().__init__()
            self.start, self.next, self.first = time.perf_counter(), 0.1, 0

        def _on_training_start(self) -> None:
            self.first = self.num_timesteps

        def _on_step(self) -> bool:
            done = (self.num_timesteps - self.first) / max(1, total)
            if done >= self.next:
                elapsed = time.perf_counter() - self.start
                eta = elapsed / done * (1 - done) if done > 0 else math.nan
                print(
                    f"  {100 * done:5.1f} %  {self.num_timesteps} steps  {elapsed:6.0f} s  eta {eta:5.0f} s", flush=True
                )
                self.next += 0.1
            return True

    class TimeBudget(BaseCallback):
        """Stops training (then saves and evaluates as usual) when the run's wall time reaches
        ``minutes``: the run's, so a resumed run counts the time its model was already trained
        (``record.seconds()``) and a budget is spent once, however often the run is resumed."""

        def __init__(self, minutes: float) -> None:
            super().__init__()
            self.seconds = 60.0 * minutes

        def _on_step(self) -> bool:
            if record.seconds() < self.seconds:
                return True
            record.budget_reached = True
            print(f"time budget of {self.seconds / 60:.1f} min reached at {self.num_timesteps} steps", flush=True)
            return False

    class StopOnSignal(BaseCallback):
        """After a signal, training stops at the start of the next rollout (so the current one is used)."""

        def __init__(self) -> None:
            super().__init__()
            self.stop = False

        def _on_rollout_start(self) -> None:
            self.stop = self.stop or interrupt.count > 0

        def _on_step(self) -> bool:
            return not (self.stop or interrupt.count > 1)

    callbacks: list[Any] = [StopOnSignal()]
    if args.max_minutes is not None:
        callbacks.append(TimeBudget(args.max_minutes))
    # The evaluation before the checkpoint: a checkpoint at step N carries the evaluation at N in its
    # history, so a run resumed from it keeps that point.
    if args.eval_freq > 0 and args.eval_episodes > 0:
        callbacks.append(
            RestartHeldOut(
                eval_venv,
                n_eval_episodes=args.eval_episodes,
                eval_freq=max(1, args.eval_freq // n_envs),
                best_model_save_path=str(out),
                log_path=str(out),
                deterministic=True,
                callback_on_new_best=BestMetadata(),
                verbose=args.verbose,
            )
        )
    callbacks.append(Checkpoints(max(1, args.checkpoint_freq)))
    use_bar = all(importlib.util.find_spec(m) is not None for m in ("tqdm", "rich"))
    if not use_bar:
        callbacks.append(SimpleProgress())
    return callbacks, use_bar
