"""One episode of one row, on the worker side: build the env and the policy by name, roll out, measure.

:func:`run_task` never raises: each episode runs through :func:`~baselines.evaluation.rollout.rollout`,
which turns an exception or a non-finite state into a run status, and building a controller or
an environment that raises gives a ``failed`` run too. A :class:`Task` holds only names and
numbers, so it pickles into a pool worker, which rebuilds everything itself.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import baselines
from baselines.evaluation.display import env_units
from baselines.evaluation.metrics import METRIC_NAMES, tracking_metrics
from baselines.evaluation.plan import BASELINE, ControllerSpec
from baselines.evaluation.rollout import Trace, rollout
from baselines.evaluation.serialize import jsonable
from baselines.evaluation.sources import get_source

__all__ = ["STATUS_UNAVAILABLE", "RunRecord", "Task", "run_task"]

STATUS_UNAVAILABLE = "unavailable"


@dataclass(frozen=True)
class Task:
    """One episode of one row (picklable: everything is rebuilt by name in the worker)."""

    row: int
    scenario: str
    env_id: str
    controller: ControllerSpec
    design: tuple[tuple[str, Any], ...]
    episode: int
    seed: int
    plant_uncertainty: float
    keep_trace: bool
    figure_path: str | None
    intersample_points: int
    env_overrides: tuple[tuple[str, Any], ...] = ()  # env keywords of a sweep level (--sweep)


@dataclass
class RunRecord:
    """The outcome of one episode (see the ``runs`` entries of the results.json schema)."""

    row: int
    scenario: str
    controller: str
    episode: int
    seed: int
    status: str
    reason: str = ""
    steps: int = 0
    simulated_time: float = 0.0
    episode_return: float = math.nan
    metrics: dict[str, float] = field(default_factory=dict)
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    units: dict[str, str] = field(default_factory=dict)
    diagnostics: dict[str, Any] = field(default_factory=dict)
    trace: dict[str, Any] | None = None
    figure: str = ""
    figure_error: str = ""
    wall_time: float = 0.0


_LOADED: dict[tuple[str, str], tuple[Any, Any]] = {}


def _load(spec: ControllerSpec) -> Any:
    """The policy of a policy source's target, loaded once per process and source (a trained model loads slowly)."""
    source = get_source(spec.kind)
    key = (spec.kind, spec.target)
    if key not in _LOADED or _LOADED[key][0] is not source:
        _LOADED[key] = (source, source.load(spec.target))
    return _LOADED[key][1]


class _Incompatible(Exception):
    """The policy cannot run in the scenario's environment (e.g. an agent of another env)."""


def _build(task: Task) -> tuple[gym.Env, Any, dict[str, Any]]:
    """Environment and policy of a task. Policies may declare the env keywords they need
    (``env_kwargs``, e.g. ``{"observation": "output"}``); loaded policies may declare their ``env_id``."""
    if task.controller.kind == BASELINE:
        needs = dict(getattr(baselines.policy_class(task.controller.target), "env_kwargs", None) or {})
    else:
        policy = _load(task.controller)
        made_for = getattr(policy, "env_id", None)
        if made_for is not None and made_for != task.env_id:
            raise _Incompatible(f"agent was trained for {made_for}, the scenario runs in {task.env_id}")
        needs = dict(getattr(policy, "env_kwargs", None) or {})
    env_kwargs = {"scenario": task.scenario, **needs}
    if task.plant_uncertainty > 0.0:
        env_kwargs["plant_uncertainty"] = task.plant_uncertainty
    env_kwargs.update(task.env_overrides)
    env = gym.make(task.env_id, disable_env_checker=True, **env_kwargs)
    if task.controller.kind == BASELINE:
        policy = baselines.make(task.controller.target, env, **dict(task.design))
    elif callable(getattr(policy, "for_env", None)):  # the loaded policy, set up for this env
        policy = policy.for_env(env)
    return env, policy, env_kwargs


def _diagnostics(policy: Any, full: bool) -> dict[str, Any]:
    """The policy's diagnostics; arrays and long lists only with ``full`` (traced runs)."""
    diag = getattr(policy, "diagnostics", None)
    if not isinstance(diag, Mapping):
        return {}
    out = {}
    for key, value in diag.items():
        if full or isinstance(value, int | float | str | bool | np.number):
            out[str(key)] = jsonable(value)
    return out


class _StateRecorder:
    """Passes ``predict`` through and records the policy's per-row internal state after each call.

    Scalar entries of a single-row state (e.g. the slack input ``slack_rate`` of
    ``sdre-constrained``) become trace signals ``policy.<key>``, aligned like the control:
    entry ``k + 1`` holds the state after the decision at ``t_k``. Vectors (filters, estimates)
    are left out to keep results.json small; adaptive policies keep their own ``history``.
    """

    def __init__(self, policy: Any) -> None:
        self.policy = policy
        self.records: list[dict[str, float]] = []

    def reset(self) -> None:
        if hasattr(self.policy, "reset"):
            self.policy.reset()
        self.records = []

    def predict(
        self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> Any:
        out = self.policy.predict(observation, state=state, episode_start=episode_start, deterministic=deterministic)
        internal = getattr(self.policy, "internal_state", None)  # baselines.base.Policy's per-row state
        snapshot: dict[str, float] = {}
        if isinstance(internal, Mapping):
            for key, value in internal.items():
                arr = np.asarray(value)
                if arr.dtype.kind in "fiub" and arr.shape == (1,):
                    snapshot[f"policy.{key}"] = float(arr[0])
        self.records.append(snapshot)
        return out

    def add_to(self, trace: Trace) -> None:
        n = len(trace.t)
        keys = list(dict.fromkeys(k for r in self.records for k in r))
        for key in keys:
            values = [math.nan] + [r.get(key, math.nan) for r in self.records]
            trace.signals.setdefault(key, np.array((values + [math.nan] * n)[:n], dtype=float))


def _trace_dict(trace: Trace) -> dict[str, Any]:
    return {
        "signals": {k: v.tolist() for k, v in trace.signals.items()},
        "actions": trace.actions.tolist(),
        "rewards": trace.rewards.tolist(),
        "signal_names": dict(trace.signal_names),
        "dt": trace.dt,
        "control_limit": trace.control_limit,
    }


def run_task(task: Task) -> RunRecord:
    """Run one episode; never raises (failures become the record's status and reason)."""
    start = time.perf_counter()
    record = RunRecord(task.row, task.scenario, task.controller.label, task.episode, task.seed, "failed")
    try:
        env, policy, record.env_kwargs = _build(task)
    except _Incompatible as err:
        record.status, record.reason = STATUS_UNAVAILABLE, str(err)
        return record
    except Exception as err:
        record.reason = f"building the controller or environment: {type(err).__name__}: {err}"
        record.wall_time = time.perf_counter() - start
        return record
    base = env.unwrapped
    record.units = env_units(base, task.env_id)
    points = task.intersample_points if task.figure_path and hasattr(base, "last_interval") else 0
    recorder = _StateRecorder(policy) if task.keep_trace or task.figure_path else None
    try:
        trace = rollout(env, recorder or policy, seed=task.seed, intersample_points=points)
    except Exception as err:  # rollout records failures itself; this is a last line of defence
        record.reason = f"rollout: {type(err).__name__}: {err}"
        record.wall_time = time.perf_counter() - start
        return record
    record.status, record.reason = trace.status, trace.reason
    record.steps = len(trace.actions)
    record.simulated_time = float(trace.t[-1]) if trace.signals else 0.0
    record.episode_return = trace.episode_return
    try:
        with np.errstate(all="ignore"):
            record.metrics = tracking_metrics(trace)
    except Exception as err:  # e.g. an env without the generic signal roles
        record.metrics = dict.fromkeys(METRIC_NAMES, math.nan)
        record.reason = (record.reason + "; " if record.reason else "") + f"metrics: {type(err).__name__}: {err}"
    if recorder is not None and trace.signals:
        recorder.add_to(trace)
    record.diagnostics = _diagnostics(policy, task.keep_trace)
    if task.keep_trace:
        record.trace = _trace_dict(trace)
    if task.figure_path and len(trace.t) >= 2:
        try:
            from baselines.evaluation.figures import save_episode_figure

            title = f"{task.scenario} -- {task.controller.label} ({record.status})"
            save_episode_figure(trace, base, task.env_id, Path(task.figure_path), title=title)
            record.figure = task.figure_path
        except Exception as err:  # a figure problem never loses the run
            record.figure_error = f"{type(err).__name__}: {err}"
    env.close()
    record.wall_time = time.perf_counter() - start
    return record
