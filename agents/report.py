"""Statistics of learned agents against the classical baselines: ``python -m agents.report RESULTS_DIR ...``.

Reads ``runs.csv`` of one or more ``python -m baselines.evaluate --out RESULTS_DIR`` runs (paired plants: every
controller meets the same seeds) and prints, with the methods of :mod:`agents.statistics`:

* per scenario and aggregated over the chosen scenarios, each agent's interquartile mean (IQM) of the normalized
  score ``reference / metric`` (1 = parity with the best classical baseline; a non-completed episode scores 0)
  with its 95 % stratified-bootstrap interval, the completed episodes, and the goal (``--goal``: met when the
  interval's *lower* end is >= the goal and every episode completed);
* the probability of improvement of each agent over each baseline (averaged over the scenarios that baseline
  was evaluated on, with interval);
* with ``--figure``, the performance profile (fraction of runs with a score above tau) of every controller.

An agent is a glob over the controller labels (``--agent 'agent:bauv-ppo-state*'``): the rows of several training
seeds pool into one agent with ``seeds x plants`` runs per scenario. The reference of a scenario is the baseline
with the lowest mean metric over its completed episodes among those completing at least ``--min-completion`` of
them (default 0.5: a controller that loses most plants is not the one to beat).
"""

from __future__ import annotations

import argparse
import csv
import fnmatch
import math
import sys
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from agents.statistics import (
    best_baseline,
    iqm,
    normalized_scores,
    performance_profile,
    probability_of_improvement,
    stratified_bootstrap_ci,
)

__all__ = ["main", "read_runs", "report"]

_METRIC_COLUMN = {"rms": "rms_error", "settling": "settling_time"}


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        return math.nan


def read_runs(folders: list[Path], metric: str) -> dict[str, dict[str, dict[str, float]]]:
    """``{controller: {scenario: {seed: metric}}}`` (NaN where the episode did not complete) of the folders."""
    column = _METRIC_COLUMN[metric]
    data: dict[str, dict[str, dict[str, float]]] = defaultdict(lambda: defaultdict(dict))
    for folder in folders:
        path = folder / "runs.csv"
        if not path.is_file():
            raise FileNotFoundError(f"{path} does not exist (python -m baselines.evaluate --out {folder})")
        with open(path, newline="") as handle:
            for row in csv.DictReader(handle):
                value = _number(row[column]) if row["status"] == "ok" else math.nan
                seeds = data[row["controller"]][row["scenario"]]
                if row["seed"] in seeds:
                    raise ValueError(f"{path}: {row['controller']} on {row['scenario']} has seed {row['seed']} twice")
                seeds[row["seed"]] = value
    return data


def report(
    data: dict[str, dict[str, dict[str, float]]],
    agents: list[str],
    baselines: list[str],
    scenarios: list[str],
    *,
    goal: float | None = None,
    min_completion: float = 0.5,
    reps: int = 2000,
    seed: int = 0,
) -> dict[str, Any]:
    """The numbers of the report (see the module docstring); ValueError for missing rows."""
    groups = {}
    for pattern in agents:
        labels = sorted(c for c in data if fnmatch.fnmatchcase(c, pattern))
        if not labels:
            raise ValueError(f"no controller matches agent {pattern!r}; controllers: {sorted(data)}")
        groups[pattern] = labels
    unknown = [b for b in baselines if b not in data]
    if unknown:
        raise ValueError(f"no rows of baseline(s) {unknown}; controllers: {sorted(data)}")
    # a baseline counts on the scenarios it was evaluated on (the thesis controllers are per chapter)
    present = {b: [s for s in scenarios if s in data[b]] for b in baselines}
    references, best = {}, {}
    for s in scenarios:
        found = best_baseline({b: list(data[b][s].values()) for b in baselines if s in present[b]}, min_completion)
        if found is None:
            raise ValueError(f"{s}: no baseline completed at least {min_completion:.0%} of its episodes")
        references[s], best[s] = found
    values: dict[str, dict[str, list[float]]] = {}
    tasks = {**{name: scenarios for name in groups}, **present}
    for name, labels in {**groups, **{b: [b] for b in baselines}}.items():
        values[name] = {}
        for s in tasks[name]:
            runs = []
            for label in labels:
                if s not in data[label]:
                    raise ValueError(f"no rows of {label} on {s}")
                runs += [data[label][s][k] for k in sorted(data[label][s])]
            values[name][s] = runs
    scores = {
        name: normalized_scores({name: values[name]}, {s: references[s] for s in tasks[name]})[name]
        for name in values
        if tasks[name]
    }
    out: dict[str, Any] = {"references": references, "best": best, "groups": groups, "agents": {}, "scores": scores}
    for name in groups:
        per_task = {}
        for i, s in enumerate(scenarios):
            column = scores[name][:, i : i + 1]
            point, low, high = stratified_bootstrap_ci(iqm, [column], reps=reps, seed=seed)
            completed = int(np.isfinite(values[name][s]).sum())
            ok = goal is not None and low >= goal and completed == len(values[name][s])
            per_task[s] = {"iqm": (point, low, high), "completed": (completed, len(values[name][s])), "goal met": ok}
        aggregate = stratified_bootstrap_ci(iqm, [scores[name]], reps=reps, seed=seed)
        improvement = {  # over the scenarios the baseline was evaluated on
            b: stratified_bootstrap_ci(
                probability_of_improvement,
                [scores[name][:, [scenarios.index(s) for s in present[b]]], scores[b]],
                reps=reps,
                seed=seed,
            )
            for b in baselines
            if present[b]
        }
        out["agents"][name] = {
            "tasks": per_task,
            "aggregate": aggregate,
            "aggregate goal met": goal is not None and all(t["goal met"] for t in per_task.values()),
            "improvement": improvement,
        }
    return out


def _interval(values: tuple[float, float, float]) -> str:
    return f"{values[0]:.2f} [{values[1]:.2f}, {values[2]:.2f}]"


def format_report(result: dict[str, Any], scenarios: list[str], metric: str, goal: float | None) -> str:
    unit = "deg" if metric == "rms" else "s"
    scale = 180.0 / math.pi if metric == "rms" else 1.0
    lines = [
        f"Normalized score = reference {metric} / the controller's (1 = parity with the best baseline; "
        "a non-completed episode scores 0). IQM with 95 % stratified-bootstrap interval.",
        "",
        f"| scenario | reference: best baseline ({metric} [{unit}]) | agent | IQM [95 % CI] | completed | goal |",
        "|---|---|---|---|---|---|",
    ]
    for name, res in result["agents"].items():
        for s in scenarios:
            t = res["tasks"][s]
            done, total = t["completed"]
            met = "--" if goal is None else ("yes" if t["goal met"] else "no")
            ref = f"{result['best'][s]} ({result['references'][s] * scale:.3g})"
            lines.append(f"| {s} | {ref} | {name} | {_interval(t['iqm'])} | {done}/{total} | {met} |")
        met = "--" if goal is None else ("yes" if res["aggregate goal met"] else "no")
        lines.append(f"| **all** | | {name} | {_interval(res['aggregate'])} | | {met} (every case) |")
    baselines = list(next(iter(result["agents"].values()))["improvement"]) if result["agents"] else []
    lines += ["", "Probability of improvement P(agent > baseline), over the scenarios, with 95 % interval:", ""]
    lines += ["| agent | " + " | ".join(baselines) + " |", "|---|" + "---|" * len(baselines)]
    for name, res in result["agents"].items():
        cells = [_interval(res["improvement"][b]) if b in res["improvement"] else "--" for b in baselines]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def save_profile(result: dict[str, Any], path: Path, title: str) -> None:
    """The performance profile of every controller (agents solid, baselines dashed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scores = result["scores"]
    top = max(2.0, max(float(np.quantile(m, 0.95)) for m in scores.values()))
    taus = np.linspace(0.0, top, 201)
    fig, ax = plt.subplots(figsize=(6.5, 4), dpi=100)
    for name, matrix in scores.items():
        style = "-" if name in result["agents"] else "--"
        ax.plot(taus, performance_profile(matrix, taus), style, label=name)
    ax.axvline(1.0, color="k", lw=0.8, alpha=0.5)
    ax.set_xlabel(r"normalized score $\tau$ (reference / controller; 1 = best baseline)")
    ax.set_ylabel(r"fraction of runs with score > $\tau$")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m agents.report", description=__doc__.splitlines()[0])
    parser.add_argument("results", type=Path, nargs="+", help="--out directories of baselines.evaluate")
    parser.add_argument("--agent", action="append", required=True, help="glob over agent labels (repeatable)")
    parser.add_argument("--baselines", default=None, help="comma-separated (default: every non-agent controller)")
    parser.add_argument("--scenarios", default=None, help="comma-separated (default: every scenario of the files)")
    parser.add_argument("--metric", choices=tuple(_METRIC_COLUMN), default="rms")
    parser.add_argument("--goal", type=float, default=None, help="IQM goal: the interval's lower end must reach it")
    parser.add_argument("--min-completion", type=float, default=0.5)
    parser.add_argument("--reps", type=int, default=2000, help="bootstrap resamples")
    parser.add_argument("--seed", type=int, default=0, help="bootstrap seed")
    parser.add_argument("--markdown", type=Path, default=None, help="also write the tables to this file")
    parser.add_argument("--figure", type=Path, default=None, help="performance-profile PNG")
    args = parser.parse_args(argv)
    if args.reps < 1 or not 0 <= args.min_completion <= 1:
        parser.error("--reps must be >= 1 and --min-completion in [0, 1]")
    try:
        data = read_runs(args.results, args.metric)
        scenarios = args.scenarios.split(",") if args.scenarios else sorted({s for c in data.values() for s in c})
        if args.baselines:
            baselines = [b for b in args.baselines.split(",") if b]
        else:
            baselines = sorted(c for c in data if not c.startswith("agent:"))
        result = report(
            data,
            args.agent,
            baselines,
            scenarios,
            goal=args.goal,
            min_completion=args.min_completion,
            reps=args.reps,
            seed=args.seed,
        )
    except (FileNotFoundError, ValueError, KeyError) as err:
        parser.error(str(err))
    text = format_report(result, scenarios, args.metric, args.goal)
    print(text)
    if args.markdown is not None:
        args.markdown.write_text(text)
    if args.figure is not None:
        save_profile(result, args.figure, f"performance profile ({args.metric}), {', '.join(scenarios)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
