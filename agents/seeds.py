"""Several training seeds of one ``train.py`` configuration, and their aggregate.

``train.py --seeds 0-4 --out OUT`` trains one run per seed, each in ``OUT/seed-S/`` exactly as a
single ``train.py --seed S --out OUT/seed-S`` run writes it, locally one after the other
(:func:`run_local`) or as Ray Tune trials (:mod:`agents.raytune`). A run that was interrupted or
killed continues from its newest saved model when the same command is given again
(:func:`resume_point`); a finished run is kept. Afterwards :func:`aggregate` writes

* ``OUT/learning_curves.png``: the held-out return of every seed against env steps, their
  mean and the min-max band over seeds;
* ``OUT/seeds.md``: per seed the last and best held-out mean return and the final model's RMS
  error on each thesis scenario of the final evaluation, with the mean over seeds and its 95 %
  Student-t confidence interval (t with n - 1 degrees of freedom, :func:`mean_confidence_interval`).
"""

from __future__ import annotations

import importlib.util
import json
import math
import re
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from auv_envs.units import DEG

__all__ = ["MAX_SEEDS", "aggregate", "parse_seeds", "resume_point", "run_argv", "run_local", "strip_options"]

MAX_SEEDS = 1000
_ITEM = re.compile(r"^\s*(\d+)\s*(?:-\s*(\d+)\s*)?$")


def parse_seeds(text: str, option: str = "--seeds") -> list[int]:
    """``"0,1,2"``, ``"0-4"`` (inclusive) or a mix such as ``"0-2,10"`` -> distinct non-negative seeds, in order."""
    seeds: list[int] = []
    for item in str(text).split(","):
        match = _ITEM.match(item)
        if match is None:
            raise ValueError(
                f"{option}: {item.strip()!r} is not a seed or a range; "
                "expected e.g. 0,1,2 or 0-4 (non-negative integers)"
            )
        low = int(match.group(1))
        high = int(match.group(2)) if match.group(2) is not None else low
        if high < low:
            raise ValueError(f"{option}: range {item.strip()!r} ends before it starts")
        if high - low + 1 + len(seeds) > MAX_SEEDS:
            raise ValueError(f"{option}: more than {MAX_SEEDS} seeds in {text!r}")
        seeds.extend(range(low, high + 1))
    repeated = sorted({s for s in seeds if seeds.count(s) > 1})
    if repeated:
        raise ValueError(f"{option}: seed(s) {repeated} given more than once in {text!r}")
    return seeds


def strip_options(argv: Sequence[str], names: Sequence[str]) -> list[str]:
    """``argv`` without the options ``names`` (each taking one value, as ``--name V`` or ``--name=V``)."""
    kept, i = [], 0
    while i < len(argv):
        name = argv[i].split("=", 1)[0]
        if name in names:
            i += 1 if "=" in argv[i] else 2
            continue
        kept.append(argv[i])
        i += 1
    return kept


def run_argv(base: Sequence[str], *, seed: int, out: Path, total: int, resume: Path | None = None) -> list[str]:
    """One run's train.py arguments: ``base`` plus its seed, output directory, budget and resume point."""
    argv = [*base, "--seed", str(seed), "--out", str(out), "--timesteps", str(total)]
    return argv + (["--resume", str(resume)] if resume is not None else [])


def _saved(path: Path) -> dict[str, Any] | None:
    """The metadata of a saved model, or None if it is missing or unreadable (a write cut short by a kill)."""
    import agents

    try:
        return agents.read_metadata(path)
    except (OSError, ValueError):
        return None


def resume_point(out: Path, total: int, final_episodes: int) -> tuple[str, Path | None]:
    """Where the run in ``out`` stands: ``("done", None)``, ``("resume", model)`` or ``("fresh", None)``.

    Done: ``model.json`` has ``total`` steps or says its ``--max-minutes`` budget ended training
    (``budget_reached``), no interruption, and the final evaluation (if asked for) was written.
    Otherwise the newest saved model with fewer than ``total`` steps (the interrupted
    ``model.zip`` or a checkpoint) is the resume point; none means a fresh start.
    """
    final = _saved(out / "model.zip") if (out / "model.zip").is_file() else None
    complete = final is not None and (int(final["num_timesteps"]) >= total or final.get("budget_reached") is True)
    if complete and not final.get("interrupted"):
        if final_episodes == 0 or (out / "final_evaluation.md").is_file():
            return "done", None
    candidates = [out / "model.zip", *sorted((out / "checkpoints").glob("step_*.zip"))]
    best: tuple[int, Path] | None = None
    for path in candidates:
        meta = _saved(path) if path.is_file() else None
        if (
            meta is not None
            and int(meta["num_timesteps"]) < total
            and (best is None or meta["num_timesteps"] > best[0])
        ):
            best = (int(meta["num_timesteps"]), path)
    return ("resume", best[1]) if best is not None else ("fresh", None)


def run_local(
    train_main: Callable[[list[str]], int],
    base: Sequence[str],
    seeds: Sequence[int],
    out: Path,
    total: int,
    final_episodes: int,
) -> int:
    """The seeds one after the other in this process; stops at the first run that does not finish (its code)."""
    for seed in seeds:
        run_dir = out / f"seed-{seed}"
        state, resume = resume_point(run_dir, total, final_episodes)
        if state == "done":
            print(f"seed {seed}: already trained in {run_dir}", flush=True)
            continue
        print(f"seed {seed}: {'resuming from ' + str(resume) if resume else 'training'} in {run_dir}", flush=True)
        code = train_main(run_argv(base, seed=seed, out=run_dir, total=total, resume=resume))
        if code != 0:
            print(f"seed {seed} stopped with exit code {code}; the same command continues the runs", flush=True)
            return code
    return 0


# ---------------------------------------------------------------------- aggregate
def _curve(run_dir: Path) -> tuple[np.ndarray, np.ndarray] | None:
    """(env steps, held-out mean return) of one run, from its evaluations.npz."""
    npz = run_dir / "evaluations.npz"
    if not npz.is_file():
        return None
    with np.load(npz, allow_pickle=False) as data:  # arrays only
        steps, results = np.asarray(data["timesteps"]), np.asarray(data["results"], dtype=float)
    if steps.size == 0:
        return None
    return steps, results.mean(axis=1)


def _final_rms(run_dir: Path) -> dict[str, tuple[float, str]]:
    """Scenario -> (RMS error of the final model, unit) from the run's final_evaluation.json."""
    file = run_dir / "final_evaluation.json"
    if not file.is_file():
        return {}
    rows = json.loads(file.read_text()).get("rows", [])
    found = {}
    for row in rows:
        if row.get("controller") == "agent:model":
            stats = row.get("metrics", {}).get("rms_error") or {}
            mean = stats.get("mean")
            unit = (row.get("units") or {}).get("output", "")
            value = math.nan if mean is None else float(mean)
            found[row["scenario"]] = (value / DEG, "deg") if unit == "rad" else (value, unit)
    return found


def _cell(x: float) -> str:
    return "-" if not math.isfinite(x) else f"{x:.4g}"


def aggregate(out: Path, seeds: Sequence[int], title: str) -> str:
    """Write ``learning_curves.png`` (if matplotlib is installed) and ``seeds.md``; return the markdown table."""
    from baselines.evaluation.verdict import mean_confidence_interval

    dirs = {s: out / f"seed-{s}" for s in seeds}
    curves = {s: c for s, d in dirs.items() if (c := _curve(d)) is not None}
    quantities: dict[str, dict[int, float]] = {"held-out return, last evaluation": {}, "held-out return, best": {}}
    for s, (_, mean) in curves.items():
        quantities["held-out return, last evaluation"][s] = float(mean[-1])
        quantities["held-out return, best"][s] = float(mean.max())
    for s, d in dirs.items():
        for scenario, (value, unit) in _final_rms(d).items():
            quantities.setdefault(f"{scenario}: RMS error of the final model [{unit}]", {})[s] = value
    header = ["quantity", *(f"seed {s}" for s in seeds), "mean ± 95 % CI (Student t)"]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for name, values in quantities.items():
        stats = mean_confidence_interval([values.get(s, math.nan) for s in seeds])
        summary = f"{_cell(stats.mean)} ± {_cell(stats.ci95)} (n={stats.n})"
        lines.append("| " + " | ".join([name, *(_cell(values.get(s, math.nan)) for s in seeds), summary]) + " |")
    table = "\n".join(lines)
    text = (
        f"{title}: {len(seeds)} seeds. Held-out return: mean over the held-out episodes of each evaluation; "
        "the interval is mean ± t(0.975, n-1) s/sqrt(n) over the seeds; "
        "- is a seed without a value (no evaluation, or no episode that finished).\n\n" + table + "\n"
    )
    (out / "seeds.md").write_text(text)
    if curves:
        _plot(out / "learning_curves.png", curves, title)
    return text


def _plot(path: Path, curves: dict[int, tuple[np.ndarray, np.ndarray]], title: str) -> None:
    if importlib.util.find_spec("matplotlib") is None:
        return
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5), dpi=100)
    for steps, mean in curves.values():
        ax.plot(steps, mean, color="gray", lw=0.7, alpha=0.6)
    common = sorted(set.intersection(*(set(steps.tolist()) for steps, _ in curves.values())))
    if common:  # the steps every seed evaluated at (seeds stopped early have fewer)
        stack = np.array(
            [[dict(zip(st.tolist(), m.tolist(), strict=True))[t] for t in common] for st, m in curves.values()]
        )
        ax.plot(common, stack.mean(axis=0), color="tab:blue", label=f"mean of {len(curves)} seeds")
        ax.fill_between(
            common, stack.min(axis=0), stack.max(axis=0), color="tab:blue", alpha=0.2, label="min to max seed"
        )
    ax.set_xlabel("env steps")
    ax.set_yscale("symlog", linthresh=1.0)  # as learning_curve.png: early returns are ~100x the final ones
    ax.set_ylabel("held-out mean return (symlog)")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
