"""Evaluate controllers and trained agents on the thesis scenarios: ``python -m baselines.evaluate``.

With no arguments every registered thesis case (:mod:`auv_envs.scenarios`) runs with the
thesis's own controller(s) for it (``Scenario.controllers`` with ``Scenario.design``); the
command prints a table, compares each thesis controller with the claim's numbers
(``Scenario.expected``) and writes ``results.json``, ``results.csv``, ``runs.csv`` and PNG
figures to ``--out`` (default ``results/``). See ``docs/evaluation.md`` for every option, the
verdict rule and the ``results.json`` schema; ``python -m baselines.evaluate --help`` for a
summary.

Everything is looked up by name: scenarios in :mod:`auv_envs.scenarios`, environments in the
Gymnasium registry, controllers in :mod:`baselines` (``baselines.make``), trained agents by
``agents.load(path)``. A thesis controller that is not registered yet gives a row marked
``unavailable`` (not an error), so the default run works at every stage of the project.

Robustness: each episode runs through :func:`baselines.rollout.rollout`, which turns an
exception or a non-finite state into a run status; building a controller or an environment
that raises gives a ``failed`` run too. Only usage errors (unknown scenario or controller,
bad option values) exit non-zero (status 2, with the valid choices).

Monte Carlo (``--episodes N --uncertainty P``): episode ``i`` of every row uses the seed
``--seed + i``, so every policy meets the same randomized plants, commands and disturbances
(the environment draws them from ``reset(seed)``); per metric the table shows the mean and
the 95 % Student-t confidence interval over the episodes that ran to the time limit.
"""

from __future__ import annotations

import argparse
import ast
import concurrent.futures
import csv
import fnmatch
import importlib.util
import json
import math
import multiprocessing
import os
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, is_dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import scipy.stats

import auv_envs  # registers the environments
import baselines
from auv_envs.scenarios import Scenario, get_scenario, scenario_names
from baselines.metrics import METRIC_NAMES, tracking_metrics
from baselines.rollout import Trace, rollout

__all__ = [
    "ABOUT_TOLERANCE",
    "SCHEMA",
    "ControllerSpec",
    "Evaluation",
    "RowPlan",
    "RunRecord",
    "UsageError",
    "check_expectation",
    "format_markdown",
    "format_table",
    "main",
    "mean_confidence_interval",
    "parse_overrides",
    "plan_rows",
    "run_evaluation",
    "run_task",
    "select_scenarios",
    "write_results",
]

#: ``results.json`` schema identifier (bump on incompatible changes).
SCHEMA = "auv-envs.evaluation/1"
#: Relative tolerance of an "about" claim: reproduced when ``|measured - value| <= 0.3 |value|``.
ABOUT_TOLERANCE = 0.30
#: Controller token meaning "the scenario's own thesis controller(s)".
THESIS = "thesis"
#: Intersample points per decision interval for the force/moment panels (resolves the 4th fin
#: harmonic, 32 Hz at f = 8 Hz, with 4 points per period).
DEFAULT_INTERSAMPLE_POINTS = 17
CONFIDENCE = 0.95
STATUS_UNAVAILABLE = "unavailable"
DEG = math.pi / 180.0

#: Metrics shown in the table, in order (all of :data:`baselines.metrics.METRIC_NAMES` go to the files).
TABLE_METRICS = tuple(m for m in METRIC_NAMES if m not in ("control_variation", "final_error"))
#: Unit of each metric as (signal role, power of the role's unit, power of seconds) or a fixed unit.
METRIC_UNITS: dict[str, tuple[str | None, int, int] | str] = {
    "settling_time": "s",
    "overshoot": "%",
    "rms_error": ("output", 1, 0),
    "max_error": ("output", 1, 0),
    "steady_state_error": ("output", 1, 0),
    "final_error": ("output", 1, 0),
    "iae": ("output", 1, 1),
    "itae": ("output", 1, 2),
    "peak_control": ("control", 1, 0),
    "control_variation": ("control", 1, 0),
    "time_saturated": "s",
    "control_effort": ("control", 2, 1),
}
METRIC_LABELS = {
    "settling_time": "settling time",
    "overshoot": "overshoot",
    "rms_error": "RMS error",
    "max_error": "max error",
    "steady_state_error": "steady-state error",
    "final_error": "final error",
    "iae": "IAE",
    "itae": "ITAE",
    "peak_control": "peak control",
    "control_variation": "control variation",
    "time_saturated": "time saturated",
    "control_effort": "control effort",
}
# Physical units of the output and control signals, for display only. An environment may
# declare them as ``signal_units`` (same roles as ``signal_names``); these are the fallbacks.
_FALLBACK_UNITS = {
    "BAUVYaw-v0": {"output": "rad", "control": "rad"},
    "DivePlane-v0": {"output": "m", "control": "rad"},
}


class UsageError(ValueError):
    """A bad command line: unknown scenario or controller, bad option value (exit status 2)."""


# ====================================================================== specification
@dataclass(frozen=True)
class ControllerSpec:
    """What to run in a row: a baseline by name (``kind="baseline"``) or a trained agent by path."""

    label: str
    kind: str  # "baseline" or "agent"
    target: str  # baselines name or agent path


@dataclass
class RowPlan:
    """One row of the table: a scenario with a controller, its design, and whether it can run."""

    scenario: str
    env_id: str
    controller: ControllerSpec
    thesis_controller: bool
    design: dict[str, Any]
    unavailable: str = ""  # reason; empty when the row runs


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


# ====================================================================== statistics, verdicts
def mean_confidence_interval(values: Sequence[float], confidence: float = CONFIDENCE) -> dict[str, float]:
    """Mean, sample standard deviation and Student-t confidence half-width of the finite values.

    ``ci95`` is ``t_{(1+c)/2, n-1} s / sqrt(n)`` (``nan`` for fewer than two values);
    ``n`` counts the finite values used (a metric can be ``nan``, e.g. never settled).
    """
    finite = np.array([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    n = int(finite.size)
    if n == 0:
        return {"mean": math.nan, "std": math.nan, "ci95": math.nan, "n": 0}
    mean = float(np.mean(finite))
    if n == 1:
        return {"mean": mean, "std": math.nan, "ci95": math.nan, "n": 1}
    std = float(np.std(finite, ddof=1))
    half = float(scipy.stats.t.ppf(0.5 + confidence / 2.0, n - 1)) * std / math.sqrt(n)
    return {"mean": mean, "std": std, "ci95": half, "n": n}


def check_expectation(relation: str, value: float, measured: float, tolerance: float = ABOUT_TOLERANCE) -> bool:
    """Whether ``measured`` satisfies a claim: ``about`` (within ``tolerance`` relative), ``below``, ``above``."""
    if not math.isfinite(measured):
        return False
    if relation == "about":
        return abs(measured - value) <= tolerance * abs(value)
    if relation == "below":
        return measured <= value
    if relation == "above":
        return measured >= value
    raise ValueError(f"relation must be 'about', 'below' or 'above', got {relation!r}")


def _row_verdict(
    plan: RowPlan,
    scenario: Scenario,
    runs: list[RunRecord],
    summary: dict[str, dict[str, float]],
    units: dict[str, str],
    plant_uncertainty: float,
    tolerance: float,
) -> tuple[str, list[str]]:
    """``reproduced`` / ``differs`` (with reasons) for thesis controllers on the nominal plant, else ``n/a``."""
    if plan.unavailable:
        return "not run", [plan.unavailable]
    if not plan.thesis_controller:
        return "n/a", ["not the thesis controller of this case"]
    if plant_uncertainty > 0.0:
        return "n/a", ["randomized plants: the thesis claims are for the nominal plant"]
    if plan.design != dict(scenario.design):
        return "n/a", [f"design {plan.design} differs from the thesis's {dict(scenario.design)} (--set)"]
    bad = [r for r in runs if r.status != "ok"]
    if bad:
        first = bad[0]
        where = f" at t = {first.simulated_time:.4g} s" if first.status in ("terminated", "diverged") else ""
        return "differs", [f"{len(bad)} of {len(runs)} run(s) {first.status}{where}: {first.reason}"]
    if not scenario.expected:
        return "no numeric claim", []
    reasons, ok = [], True
    for metric, (relation, value) in scenario.expected.items():
        measured = summary.get(metric, {}).get("mean", math.nan)
        passed = check_expectation(relation, value, measured, tolerance)
        ok &= passed
        text = f"{METRIC_LABELS.get(metric, metric)} {_display(metric, measured, units)}, thesis {relation} "
        text += _display(metric, value, units)
        if relation == "about" and math.isfinite(measured) and value:
            text += f" ({100.0 * (measured - value) / abs(value):+.0f} %, tolerance ±{100 * tolerance:.0f} %)"
        reasons.append(text + ("" if passed else " -- differs"))
    return ("reproduced" if ok else "differs"), reasons


# ====================================================================== units and formatting
def _metric_unit(metric: str, units: Mapping[str, str]) -> tuple[str, float]:
    """Display unit and factor (SI/rad value times factor) of ``metric``: radians become degrees."""
    spec = METRIC_UNITS.get(metric, "")
    if isinstance(spec, str):
        return spec, 1.0
    role, power, seconds = spec
    base = units.get(role or "", "")
    factor = 1.0
    if base == "rad":
        base, factor = "deg", (1.0 / DEG) ** power
    parts = []
    if base:
        parts.append(base if power == 1 else f"{base}^{power}")
    if seconds:
        parts.append("s" if seconds == 1 else f"s^{seconds}")
    return " ".join(parts), factor


def _fmt(x: float) -> str:
    if x is None or not math.isfinite(x):
        return "-"
    return f"{x:.3g}" if abs(x) >= 1e-3 or x == 0 else f"{x:.2e}"


def _display(metric: str, value: float, units: Mapping[str, str]) -> str:
    unit, factor = _metric_unit(metric, units)
    text = _fmt(value * factor if value is not None and math.isfinite(value) else math.nan)
    return f"{text} {unit}".rstrip() if text != "-" else text


def _cell(metric: str, stats: Mapping[str, float], units: Mapping[str, str], with_unit: bool) -> str:
    unit, factor = _metric_unit(metric, units)
    mean = stats.get("mean", math.nan)
    if not math.isfinite(mean):
        return "-"
    text = _fmt(mean * factor)
    ci = stats.get("ci95", math.nan)
    if stats.get("n", 0) > 1 and math.isfinite(ci):
        text += f" ± {_fmt(ci * factor)}"
    return f"{text} {unit}".rstrip() if with_unit else text


def _env_units(base: Any, env_id: str) -> dict[str, str]:
    declared = getattr(base, "signal_units", None)
    return dict(declared) if isinstance(declared, Mapping) else dict(_FALLBACK_UNITS.get(env_id, {}))


def _jsonable(obj: Any) -> Any:
    """JSON-safe copy: dataclasses as dicts with their type, arrays as lists, NaN/inf as null."""
    if isinstance(obj, float | np.floating):
        value = float(obj)
        return value if math.isfinite(value) else None
    if isinstance(obj, bool | np.bool_):
        return bool(obj)
    if isinstance(obj, int | np.integer):
        return int(obj)
    if obj is None or isinstance(obj, str):
        return obj
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if is_dataclass(obj) and not isinstance(obj, type):
        return {"type": type(obj).__name__, **{k: _jsonable(v) for k, v in asdict(obj).items()}}
    if isinstance(obj, Mapping):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple | set):
        return [_jsonable(v) for v in obj]
    return repr(obj)


# ====================================================================== planning (usage checks)
def _split_list(values: Sequence[str] | None) -> list[str]:
    return [item.strip() for value in values or () for item in value.split(",") if item.strip()]


def select_scenarios(patterns: Sequence[str] | None) -> list[str]:
    """Scenario names matching the names/globs ``patterns`` (default: every scenario with a claim), in order."""
    names = scenario_names()
    if not patterns:  # the thesis cases: scenarios that carry a thesis claim (not e.g. training sets)
        return [n for n in names if get_scenario(n).claim]
    chosen: list[str] = []
    for pattern in patterns:
        matched = [n for n in names if fnmatch.fnmatchcase(n, pattern)]
        if not matched:
            raise UsageError(f"unknown scenario {pattern!r} (no match); valid: {', '.join(names)}")
        chosen += [n for n in matched if n not in chosen]
    return [n for n in names if n in chosen]


def parse_overrides(items: Sequence[str] | None) -> list[tuple[str | None, str, Any]]:
    """``--set [CONTROLLER.]KEY=VALUE`` items as ``(controller or None, key, value)``; values are Python literals."""
    parsed = []
    for item in items or ():
        key, sep, raw = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise UsageError(f"--set expects KEY=VALUE or CONTROLLER.KEY=VALUE, got {item!r}")
        controller, dot, name = key.rpartition(".")
        try:
            value = ast.literal_eval(raw.strip())
        except (ValueError, SyntaxError):
            value = raw.strip()
        parsed.append((controller if dot else None, name, value))
    return parsed


def plan_rows(
    scenarios: Sequence[str],
    controllers: Sequence[str] | None = None,
    agents: Sequence[str] = (),
    overrides: Sequence[tuple[str | None, str, Any]] = (),
) -> list[RowPlan]:
    """The table's rows: each scenario with each selected controller (``"thesis"`` = its own).

    The scenario's ``design`` goes only to its thesis controllers; ``overrides`` (from
    ``--set``) go to every baseline that accepts the key (``CONTROLLER.KEY`` to that one only).
    Raises :class:`UsageError` for unknown controllers or override keys no selected controller takes.
    """
    tokens = list(controllers) if controllers else [THESIS]
    registered = baselines.names()
    for token in tokens:
        if token != THESIS and token not in registered:
            raise UsageError(f"unknown controller {token!r}; valid: {', '.join([THESIS, *registered])}")
    agent_specs = []
    for i, path in enumerate(agents):
        stem = Path(path).name.removesuffix(".zip") or f"agent{i}"
        label = f"agent:{stem}" if all(f"agent:{stem}" != s.label for s in agent_specs) else f"agent:{stem}#{i}"
        agent_specs.append(ControllerSpec(label, "agent", str(path)))

    rows: list[RowPlan] = []
    for name in scenarios:
        scenario = get_scenario(name)
        env_missing = "" if scenario.env_id in gym.registry else f"environment {scenario.env_id} is not registered yet"
        picked: list[tuple[str, bool]] = []
        for token in tokens:
            candidates = [(c, True) for c in scenario.controllers] if token == THESIS else [(token, False)]
            for cname, _ in candidates:
                if cname not in (c for c, _ in picked):
                    picked.append((cname, cname in scenario.controllers))
        for cname, thesis in picked:
            reason = env_missing or ("" if cname in registered else "controller not available (not registered yet)")
            design = dict(scenario.design) if thesis else {}
            rows.append(
                RowPlan(name, scenario.env_id, ControllerSpec(cname, "baseline", cname), thesis, design, reason)
            )
        for spec in agent_specs:
            rows.append(RowPlan(name, scenario.env_id, spec, False, {}, env_missing))

    # --set: validated against the design keywords of the selected, registered baselines.
    selected = sorted(
        {r.controller.target for r in rows if r.controller.kind == "baseline" and r.controller.target in registered}
    )
    for controller, key, _value in overrides:
        if controller is not None and controller not in registered:
            raise UsageError(f"--set {controller}.{key}: unknown controller; valid: {', '.join(registered)}")
        targets = [controller] if controller is not None else selected
        if not any(key in baselines.design_parameters(c) for c in targets):
            listing = "; ".join(f"{c}: {', '.join(baselines.design_parameters(c)) or '(none)'}" for c in targets)
            listing = listing or "(no baseline controllers selected)"
            raise UsageError(f"--set {key}: no selected controller takes this design parameter; valid: {listing}")
    for row in rows:
        if row.controller.kind != "baseline" or row.controller.target not in registered:
            continue
        accepted = baselines.design_parameters(row.controller.target)
        for controller, key, value in overrides:
            if (controller is None or controller == row.controller.target) and key in accepted:
                row.design[key] = value
    return rows


# ====================================================================== one episode (worker side)
_AGENT_CACHE: dict[str, Any] = {}


def _load_agent(path: str) -> Any:
    """``agents.load(path)``, once per process (loading a stable-baselines3 model is slow)."""
    if path not in _AGENT_CACHE:
        import agents  # lazy: the RL extra and the agents package are optional

        _AGENT_CACHE[path] = agents.load(path)
    return _AGENT_CACHE[path]


class _Incompatible(Exception):
    """The policy cannot run in the scenario's environment (e.g. an agent of another env)."""


def _build(task: Task) -> tuple[gym.Env, Any, dict[str, Any]]:
    """Environment and policy of a task. Policies may declare the env keywords they need
    (``env_kwargs``, e.g. ``{"observation": "output"}``); agents may declare their ``env_id``."""
    if task.controller.kind == "agent":
        policy = _load_agent(task.controller.target)
        trained_for = getattr(policy, "env_id", None)
        if trained_for is not None and trained_for != task.env_id:
            raise _Incompatible(f"agent was trained for {trained_for}, the scenario runs in {task.env_id}")
        needs = dict(getattr(policy, "env_kwargs", None) or {})
    else:
        needs = dict(getattr(baselines.policy_class(task.controller.target), "env_kwargs", None) or {})
    env_kwargs = {"scenario": task.scenario, **needs}
    if task.plant_uncertainty > 0.0:
        env_kwargs["plant_uncertainty"] = task.plant_uncertainty
    env = gym.make(task.env_id, disable_env_checker=True, **env_kwargs)
    if task.controller.kind == "baseline":
        policy = baselines.make(task.controller.target, env, **dict(task.design))
    return env, policy, env_kwargs


def _diagnostics(policy: Any, full: bool) -> dict[str, Any]:
    """The policy's diagnostics; arrays and long lists only with ``full`` (traced runs)."""
    diag = getattr(policy, "diagnostics", None)
    if not isinstance(diag, Mapping):
        return {}
    out = {}
    for key, value in diag.items():
        if full or isinstance(value, int | float | str | bool | np.number):
            out[str(key)] = _jsonable(value)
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
    record.units = _env_units(base, task.env_id)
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
            from baselines.figures import save_episode_figure

            title = f"{task.scenario} -- {task.controller.label} ({record.status})"
            save_episode_figure(trace, base, task.env_id, Path(task.figure_path), title=title)
            record.figure = task.figure_path
        except Exception as err:  # a figure problem never loses the run
            record.figure_error = f"{type(err).__name__}: {err}"
    env.close()
    record.wall_time = time.perf_counter() - start
    return record


# ====================================================================== running many episodes
class _Progress:
    """A one-line progress bar on stderr (only when stderr is a terminal)."""

    def __init__(self, total: int, enabled: bool) -> None:
        self.total, self.done, self.start = total, 0, time.perf_counter()
        self.enabled = enabled and total > 0

    def update(self, record: RunRecord) -> None:
        self.done += 1
        if not self.enabled:
            return
        width = 24
        filled = int(width * self.done / self.total)
        elapsed = time.perf_counter() - self.start
        line = f"\r[{'#' * filled}{'.' * (width - filled)}] {self.done}/{self.total} {elapsed:5.1f} s  "
        line += f"{record.scenario} {record.controller} {record.status}"
        sys.stderr.write(line[:110].ljust(110))
        sys.stderr.flush()

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\n")
            sys.stderr.flush()


def _pool_context() -> multiprocessing.context.BaseContext:
    # fork is fast and keeps controllers registered at run time; after torch has started its
    # thread pools in this process a forked child can deadlock, so use spawn then.
    if "torch" in sys.modules or "fork" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("spawn")
    return multiprocessing.get_context("fork")


def _execute(
    tasks: list[Task], jobs: int, progress: _Progress, costs: Sequence[float] | None = None
) -> list[RunRecord]:
    """Run the tasks (in a process pool when ``jobs > 1``); records in task order.

    ``costs`` (relative run times) order the submissions longest first, for load balance."""
    if jobs <= 1 or len(tasks) <= 1:
        records = []
        for task in tasks:
            records.append(run_task(task))
            progress.update(records[-1])
        return records
    order = sorted(range(len(tasks)), key=lambda i: -costs[i]) if costs is not None else list(range(len(tasks)))
    results: list[RunRecord | None] = [None] * len(tasks)
    with concurrent.futures.ProcessPoolExecutor(max_workers=min(jobs, len(tasks)), mp_context=_pool_context()) as pool:
        futures = {pool.submit(run_task, tasks[i]): i for i in order}
        for future in concurrent.futures.as_completed(futures):
            i = futures[future]
            try:
                results[i] = future.result()
            except Exception as err:  # a crashed worker process: the run is failed, the others go on
                t = tasks[i]
                results[i] = RunRecord(
                    t.row,
                    t.scenario,
                    t.controller.label,
                    t.episode,
                    t.seed,
                    "failed",
                    f"worker: {type(err).__name__}: {err}",
                )
            progress.update(results[i])
    return [r for r in results if r is not None]


@dataclass
class Evaluation:
    """Rows (aggregated) and runs (per episode) of an evaluation, plus the settings used."""

    settings: dict[str, Any]
    rows: list[dict[str, Any]]
    runs: list[RunRecord]


def run_evaluation(
    rows: list[RowPlan],
    *,
    episodes: int = 1,
    plant_uncertainty: float = 0.0,
    seed: int = 0,
    jobs: int = 1,
    figures_dir: Path | None = None,
    intersample_points: int = DEFAULT_INTERSAMPLE_POINTS,
    traces: str = "first",
    tolerance: float = ABOUT_TOLERANCE,
    progress: bool = False,
) -> Evaluation:
    """Run every row for ``episodes`` paired episodes (seed ``seed + i``) and aggregate.

    ``figures_dir``: write a PNG of each row's first episode there (needs matplotlib).
    ``traces``: which runs keep their per-step traces (``"all"``, ``"first"`` episode, ``"none"``).
    """
    tasks: list[Task] = []
    costs: list[float] = []
    for index, plan in enumerate(rows):
        if plan.unavailable:
            continue
        steps = _episode_steps(plan.scenario, plan.env_id)
        for episode in range(episodes):
            figure = None
            if figures_dir is not None and episode == 0:
                figure = str(figures_dir / f"{plan.scenario}_{_safe(plan.controller.label)}.png")
            tasks.append(
                Task(
                    row=index,
                    scenario=plan.scenario,
                    env_id=plan.env_id,
                    controller=plan.controller,
                    design=tuple(sorted(plan.design.items())),
                    episode=episode,
                    seed=seed + episode,
                    plant_uncertainty=plant_uncertainty,
                    keep_trace=traces == "all" or (traces == "first" and episode == 0),
                    figure_path=figure,
                    intersample_points=intersample_points,
                )
            )
            # Relative cost in plain steps: an intersample response costs ~5 steps, a figure ~3000.
            costs.append(steps * (1.0 + (5.0 if figure else 0.0)) + (3000.0 if figure else 0.0))
    if figures_dir is not None and tasks:
        figures_dir.mkdir(parents=True, exist_ok=True)
    bar = _Progress(len(tasks), progress)
    try:
        records = _execute(tasks, jobs, bar, costs)
    finally:
        bar.close()

    summaries = []
    for index, plan in enumerate(rows):
        scenario = get_scenario(plan.scenario)
        runs = [r for r in records if r.row == index]
        units = next((r.units for r in runs if r.units), dict(_FALLBACK_UNITS.get(plan.env_id, {})))
        ok = [r for r in runs if r.status == "ok"]
        summary = {m: mean_confidence_interval([r.metrics.get(m, math.nan) for r in ok]) for m in METRIC_NAMES}
        counts: dict[str, int] = {}
        for r in runs:
            counts[r.status] = counts.get(r.status, 0) + 1
        if plan.unavailable:
            status, reason = STATUS_UNAVAILABLE, plan.unavailable
        elif not runs:
            status, reason = "failed", "no runs"
        elif len(ok) == len(runs):
            status, reason = "ok", ""
        else:
            worst = next(r for r in runs if r.status != "ok")
            status = worst.status
            reason = (
                worst.reason
                if len(runs) == 1
                else f"{len(runs) - len(ok)} of {len(runs)} runs not ok; first: {worst.reason}"
            )
        verdict, reasons = _row_verdict(plan, scenario, runs, summary, units, plant_uncertainty, tolerance)
        summaries.append(
            {
                "scenario": plan.scenario,
                "env_id": plan.env_id,
                "title": scenario.title,
                "figure_in_thesis": scenario.figure,
                "controller": plan.controller.label,
                "kind": plan.controller.kind,
                "target": plan.controller.target,
                "thesis_controller": plan.thesis_controller,
                "design": dict(plan.design),
                "status": status,
                "reason": reason,
                "status_counts": counts,
                "episodes": len(runs),
                "episodes_ok": len(ok),
                "units": units,
                "metrics": summary,
                "claim": scenario.claim,
                "expected": {k: list(v) for k, v in scenario.expected.items()},
                "verdict": verdict,
                "verdict_reasons": reasons,
                "figure": next((r.figure for r in runs if r.figure), ""),
            }
        )
    settings = {
        "episodes": episodes,
        "plant_uncertainty": plant_uncertainty,
        "seed": seed,
        "seeds": [seed + i for i in range(episodes)],
        "jobs": jobs,
        "intersample_points": intersample_points if figures_dir is not None else 0,
        "traces": traces,
        "about_tolerance": tolerance,
        "confidence": CONFIDENCE,
    }
    return Evaluation(settings, summaries, records)


def _episode_steps(scenario: str, env_id: str) -> float:
    """Decisions per episode (for load balancing only; 1000 if the env cannot be built here)."""
    try:
        env = gym.make(env_id, scenario=scenario, disable_env_checker=True)
    except Exception:
        return 1000.0
    steps = float(getattr(env.unwrapped, "n_steps", 1000))
    env.close()
    return steps


def _safe(label: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in label)


# ====================================================================== reports
def format_table(rows: list[dict[str, Any]], markdown: bool = False) -> str:
    """The comparison table (units in the cells; angles in degrees)."""
    header = ["case", "controller", "status"] + [METRIC_LABELS[m] for m in TABLE_METRICS] + ["verdict"]
    if markdown:
        header.insert(-1, "thesis claim")
    lines = []
    for row in rows:
        units = row["units"]
        cells = [row["scenario"], row["controller"], row["status"]]
        cells += [_cell(m, row["metrics"][m], units, with_unit=True) for m in TABLE_METRICS]
        if markdown:
            if row["status"] != "ok" and row["reason"]:
                cells[2] = f"{row['status']}: {row['reason']}"
            cells.append(row["claim"] if row["thesis_controller"] else "")
            verdict = row["verdict"]
            if row["verdict_reasons"]:
                verdict += ": " + "; ".join(row["verdict_reasons"])
            cells.append(verdict)
        else:
            cells.append(row["verdict"])
        lines.append(cells)
    if markdown:
        esc = [[c.replace("|", "\\|") for c in cells] for cells in lines]
        out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
        out += ["| " + " | ".join(cells) + " |" for cells in esc]
        return "\n".join(out)
    widths = [max(len(h), *(len(c[i]) for c in lines)) if lines else len(h) for i, h in enumerate(header)]
    fmt = "  ".join(f"{{:<{w}}}" for w in widths)
    out = [fmt.format(*header), fmt.format(*("-" * w for w in widths))]
    out += [fmt.format(*cells) for cells in lines]
    return "\n".join(out)


def format_notes(rows: list[dict[str, Any]]) -> str:
    """Per-row claims, verdict reasons and failure reasons (below the table)."""
    out = []
    for row in rows:
        head = f"{row['scenario']} / {row['controller']}"
        if row["thesis_controller"] and row["claim"]:
            where = f" ({row['figure_in_thesis']})" if row["figure_in_thesis"] else ""
            out.append(f"{head}: thesis{where}: {row['claim']}")
        if row["status"] != "ok":
            out.append(f"{head}: {row['status']}: {row['reason']}")
        elif row["verdict"] in ("reproduced", "differs") and row["verdict_reasons"]:
            out.append(f"{head}: {row['verdict']}: " + "; ".join(row["verdict_reasons"]))
    return "\n".join(out)


def format_markdown(evaluation: Evaluation, command: str) -> str:
    """Tables for docs/reproduction.md, one per environment; deterministic (no times or dates)."""
    s = evaluation.settings
    out = [
        f"<!-- Generated by `{command}`; do not edit by hand (see docs/evaluation.md). -->",
        "",
        f"Episodes per row: {s['episodes']}; plant uncertainty: ±{100 * s['plant_uncertainty']:.0f} %; "
        f"seeds {s['seeds'][0]}..{s['seeds'][-1]}; "
        f"'about' claims reproduced within ±{100 * s['about_tolerance']:.0f} %. "
        "Metric definitions: `baselines/metrics.py`; angles in degrees.",
    ]
    env_ids = list(dict.fromkeys(r["env_id"] for r in evaluation.rows))
    for env_id in env_ids:
        out += ["", f"### {env_id}", "", format_table([r for r in evaluation.rows if r["env_id"] == env_id], True)]
    return "\n".join(out) + "\n"


MARKDOWN_BEGIN = "<!-- begin: generated by baselines.evaluate -->"
MARKDOWN_END = "<!-- end: generated by baselines.evaluate -->"


def write_markdown(path: Path, tables: str) -> None:
    """Write ``tables`` to ``path``; in a file holding the begin/end markers, replace only
    what lies between them (so docs/reproduction.md's prose stays and its tables never drift)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    text = path.read_text() if path.exists() else ""
    if MARKDOWN_BEGIN in text and MARKDOWN_END in text:
        head, rest = text.split(MARKDOWN_BEGIN, 1)
        _, tail = rest.split(MARKDOWN_END, 1)
        path.write_text(f"{head}{MARKDOWN_BEGIN}\n{tables}{MARKDOWN_END}{tail}")
    else:
        path.write_text(tables)


_CSV_RUN_FIELDS = (
    "scenario",
    "controller",
    "episode",
    "seed",
    "status",
    "reason",
    "steps",
    "simulated_time",
    "episode_return",
)


def write_results(evaluation: Evaluation, out: Path, command: str) -> list[Path]:
    """Write results.json, results.csv (one line per row) and runs.csv (one line per episode)."""
    out.mkdir(parents=True, exist_ok=True)
    document = {
        "schema": SCHEMA,
        "command": command,
        "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "versions": {"auv_envs": auv_envs.__version__, "numpy": np.__version__, "gymnasium": gym.__version__},
        "units": "SI and radians (tables and figures show degrees)",
        "settings": evaluation.settings,
        "rows": evaluation.rows,
        "runs": [asdict(r) for r in evaluation.runs],
    }
    json_path = out / "results.json"
    json_path.write_text(json.dumps(_jsonable(document), separators=(",", ":"), allow_nan=False))
    csv_path = out / "results.csv"
    with csv_path.open("w", newline="") as fh:
        writer = csv.writer(fh)
        head = ["scenario", "env_id", "controller", "kind", "thesis_controller", "status", "episodes", "episodes_ok"]
        head += [f"{m}_{k}" for m in METRIC_NAMES for k in ("mean", "ci95")]
        writer.writerow([*head, "verdict", "verdict_reasons", "reason", "claim"])
        for row in evaluation.rows:
            values = [row[k] for k in head[:8]]
            values += [_csv_num(row["metrics"][m][k]) for m in METRIC_NAMES for k in ("mean", "ci95")]
            writer.writerow([*values, row["verdict"], "; ".join(row["verdict_reasons"]), row["reason"], row["claim"]])
    runs_path = out / "runs.csv"
    with runs_path.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow([*_CSV_RUN_FIELDS, *METRIC_NAMES])
        for r in evaluation.runs:
            writer.writerow(
                [getattr(r, k) for k in _CSV_RUN_FIELDS] + [_csv_num(r.metrics.get(m, math.nan)) for m in METRIC_NAMES]
            )
    return [json_path, csv_path, runs_path]


def _csv_num(x: float) -> str:
    return "" if x is None or not math.isfinite(x) else repr(float(x))


# ====================================================================== command line
def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {value}")
    return value


def _points(text: str) -> int:
    value = _positive_int(text)
    if value < 2:
        raise argparse.ArgumentTypeError(f"expected an integer >= 2 (interval end points), got {value}")
    return value


def _fraction(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number in [0, 1), got {text!r}") from None
    if not 0.0 <= value < 1.0:
        raise argparse.ArgumentTypeError(f"expected a number in [0, 1), got {value}")
    return value


def _available_cpus() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:
        return max(1, os.cpu_count() or 1)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m baselines.evaluate",
        description="Evaluate controllers and trained agents on the thesis scenarios; compare with the thesis.",
        epilog="Without options: every thesis case with its thesis controller(s). Details: docs/evaluation.md.",
    )
    parser.add_argument(
        "--scenario",
        action="append",
        metavar="NAME",
        help="scenario names or globs (repeat or comma-separate); default: every thesis case",
    )
    parser.add_argument(
        "--controller",
        action="append",
        metavar="NAME",
        help=f"baselines.make names, or '{THESIS}' for each case's own (repeat or comma-separate); default: {THESIS}",
    )
    parser.add_argument(
        "--agent",
        action="append",
        default=[],
        metavar="PATH",
        help="a trained stable-baselines3 model (agents.load); repeatable",
    )
    parser.add_argument(
        "--set", action="append", default=[], metavar="[CTRL.]KEY=VALUE", help="design override, e.g. uncertainty=0.25"
    )
    parser.add_argument("--episodes", type=_positive_int, default=1, metavar="N", help="episodes per row (default 1)")
    parser.add_argument(
        "--uncertainty",
        type=_fraction,
        default=0.0,
        metavar="P",
        help="plant uncertainty: true-plant factors uniform in [1-P, 1+P] (default 0)",
    )
    parser.add_argument(
        "--seed",
        type=int,
        default=0,
        help="seed of episode 0; episode i uses seed + i for every controller (default 0)",
    )
    parser.add_argument(
        "--jobs",
        type=_positive_int,
        default=None,
        metavar="N",
        help=f"worker processes (default: CPUs, here {_available_cpus()})",
    )
    parser.add_argument(
        "--out", type=Path, default=Path("results"), metavar="DIR", help="output directory (default: results)"
    )
    parser.add_argument(
        "--no-figures", action="store_true", help="do not write PNG figures (faster: no intersample responses)"
    )
    parser.add_argument(
        "--intersample-points",
        type=_points,
        default=DEFAULT_INTERSAMPLE_POINTS,
        metavar="N",
        help="points per decision interval in figures",
    )
    parser.add_argument(
        "--traces",
        choices=("first", "all", "none"),
        default="first",
        help="per-step traces in results.json (default: first episode)",
    )
    parser.add_argument(
        "--tolerance",
        type=_fraction,
        default=ABOUT_TOLERANCE,
        metavar="F",
        help="relative tolerance of 'about' claims (default 0.3)",
    )
    parser.add_argument(
        "--markdown",
        type=Path,
        metavar="PATH",
        help=(
            "write the tables as markdown; in a file with the generated-section markers "
            "(docs/reproduction.md) only that section is replaced"
        ),
    )
    parser.add_argument("--list", action="store_true", help="list scenarios and controllers, then exit")
    parser.add_argument("--quiet", action="store_true", help="no progress bar, no table")
    return parser


def _listing() -> str:
    registered = baselines.names()
    lines = ["scenarios (thesis controllers; * = not registered yet):"]
    for name in scenario_names():
        s = get_scenario(name)
        ctrl = ", ".join(c + ("" if c in registered else "*") for c in s.controllers)
        env = s.env_id + ("" if s.env_id in gym.registry else "*")
        lines.append(f"  {name:10s} {env:14s} {ctrl:28s} {s.title}")
    lines.append(f"controllers: {', '.join(registered)}")
    return "\n".join(lines)


def _check_agents(paths: Sequence[str]) -> None:
    for path in paths:
        if not (Path(path).exists() or Path(path + ".zip").exists()):
            raise UsageError(f"--agent {path}: no such file")
    if paths:
        missing = [m for m in ("agents", "stable_baselines3") if importlib.util.find_spec(m) is None]
        if missing:
            raise UsageError(
                f"--agent needs the {' and '.join(missing)} package(s): install the RL extra "
                "(pip install 'auv-envs[rl]') and run from the repository (agents/)"
            )


def main(argv: Sequence[str] | None = None, *, stdout: Callable[[str], None] = print) -> int:
    """Command-line entry point (``auv-evaluate``); returns the exit status (2 for usage errors)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.list:
        stdout(_listing())
        return 0
    try:
        scenarios = select_scenarios(_split_list(args.scenario))
        _check_agents(args.agent)
        rows = plan_rows(scenarios, _split_list(args.controller), args.agent, parse_overrides(args.set))
    except UsageError as err:
        parser.print_usage(sys.stderr)
        sys.stderr.write(f"{parser.prog}: error: {err}\n")
        return 2
    if not rows:
        sys.stderr.write(f"{parser.prog}: error: nothing to run (the selected scenarios have no thesis controller)\n")
        return 2

    figures_dir: Path | None = None
    figure_note = ""
    if args.no_figures:
        figure_note = "figures: not written (--no-figures)"
    elif importlib.util.find_spec("matplotlib") is None:
        figure_note = "figures skipped: matplotlib is not installed; install it with: pip install 'auv-envs[plot]'"
    else:
        figures_dir = args.out / "figures"
    jobs = args.jobs if args.jobs is not None else _available_cpus()
    command = "python -m baselines.evaluate" + "".join(f" {a}" for a in (argv if argv is not None else sys.argv[1:]))
    start = time.perf_counter()
    evaluation = run_evaluation(
        rows,
        episodes=args.episodes,
        plant_uncertainty=args.uncertainty,
        seed=args.seed,
        jobs=jobs,
        figures_dir=figures_dir,
        intersample_points=args.intersample_points,
        traces=args.traces,
        tolerance=args.tolerance,
        progress=not args.quiet and sys.stderr.isatty(),
    )
    elapsed = time.perf_counter() - start
    evaluation.settings["wall_time"] = elapsed
    written = write_results(evaluation, args.out, command)
    if args.markdown is not None:
        write_markdown(args.markdown, format_markdown(evaluation, command))
        written.append(args.markdown)
    if not args.quiet:
        stdout(format_table(evaluation.rows))
        notes = format_notes(evaluation.rows)
        if notes:
            stdout("\n" + notes)
        stdout("")
    n_fig = sum(1 for r in evaluation.runs if r.figure)
    fig_errors = [f"{r.scenario}/{r.controller}: {r.figure_error}" for r in evaluation.runs if r.figure_error]
    if figures_dir is not None:
        figure_note = f"figures: {n_fig} PNG in {figures_dir}" + (
            f" ({len(fig_errors)} failed: {fig_errors[0]})" if fig_errors else ""
        )
    stdout(figure_note)
    stdout(f"results: {', '.join(str(p) for p in written)}")
    stdout(f"{len(evaluation.runs)} episode(s) of {len(evaluation.rows)} row(s) in {elapsed:.1f} s with {jobs} job(s)")
    return 0


if __name__ == "__main__":
    # Run the importable module's main (not this __main__ copy), so pool workers find run_task.
    from baselines.evaluate import main as _main

    sys.exit(_main())
