"""Generalization study of docs/rl.md: learned agents and classical baselines under axes the agents never trained on.

Run (the study of docs/rl.md; ``--episodes 10`` is the default)::

    python benchmarks/rl_generalization.py \\
        --bauv-state 'agents/models/seeds/bauv-ppo-state-seed*.zip' \\
        --bauv-output 'agents/models/seeds/bauv-ppo-output-seed*.zip' \\
        --dive 'agents/models/seeds/dive-ppo-seed*.zip' \\
        --dive-sac 'agents/models/seeds/dive-sac-seed*.zip' --out results/rl-generalization

Per plant (:data:`PLANTS`) the script runs ``python -m baselines.evaluate`` once without an axis (the nominal
run, which is level 0 / ``off`` of every axis) and once per axis with ``--sweep AXIS=LEVELS`` (the levels
other than 0 / ``off``), with the training's plant uncertainty (±50 % BAUV, ±25 % REMUS) and paired seeds
(``--seed 100``: every controller and level meets the same plants). Each run writes to ``OUT/PLANT/STAGE``;
its journal (``runs.jsonl``) holds every finished episode, so giving the same command again resumes an
interrupted study (``--resume`` of the evaluation) and skips the finished runs.

The agents of one option (``--bauv-state``, ``--bauv-output``, ``--dive``, ``--dive-sac``: globs or paths, repeatable or
comma-separated) pool into one line: their ``seeds x plants`` runs per case. Statistics
(:mod:`agents.statistics`): per case, axis, level and controller, the IQM of the normalized score
``reference / metric`` (the reference is docs/rl.md's: the best baseline's mean metric over its completed
episodes at level 0 among those completing at least half, RMS heading error on the BAUV, settling time on
the REMUS; a non-completed or non-settled episode scores 0) with its 95 % stratified-bootstrap interval;
in the figures the IQM of the RMS error over the completed episodes and the completion rate, with the same
bootstrap. Writes ``OUT/generalization.md`` (the tables, printed too) and ``FIGURES/rl_generalization_PLANT.png``.
"""

from __future__ import annotations

import argparse
import glob
import json
import math
import os
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

# Before any worker starts: one torch thread per evaluation worker (the pool's workers otherwise each
# start one thread per core and oversubscribe the machine).
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np

from agents.statistics import best_baseline, iqm, normalized_score, stratified_bootstrap_ci
from auv_envs.units import DEG
from baselines.evaluation.cli import main as evaluate
from baselines.evaluation.journal import JOURNAL_NAME, JournalError, read_arguments
from baselines.evaluation.plan import UsageError
from baselines.evaluation.sweep import Sweep, parse_sweep

ROOT = Path(__file__).resolve().parents[1]
NOMINAL = "nominal"
THESIS = "thesis"


@dataclass(frozen=True)
class Plant:
    """One plant of the study: its cases, baselines, plant uncertainty, axes and agent options."""

    name: str
    scenarios: tuple[str, ...]
    controllers: str
    uncertainty: float
    metric: str  # docs/rl.md's score metric: "rms" or "settling"
    axes: tuple[str, ...]
    pools: tuple[str, ...]  # the command-line options (dest names) whose agents run on this plant


#: Levels from docs/robustness.md ("Realistic sizes"): heading 0.1-0.5 deg RMS (AHRS / fluxgate), depth
#: 2-10 cm; delay of one and two decision intervals; bias change 0.2 rad (fast mechanism) and 0.05 rad
#: (slow) per fin cycle; stern-plane slew 1 rad/s (57 deg/s, a small-AUV servo) and 0.5 rad/s (29 deg/s).
PLANTS = {
    "bauv": Plant(
        "bauv",
        ("ch4-A1", "ch5-A7"),
        "thesis,lqi,lqi-output,mpc,heading-pd",
        0.5,
        "rms",
        ("sensor_noise.psi=0,0.002,0.005,0.01", "measurement_delay=0,1,2", "bias_rate_limit=off,0.2,0.05"),
        ("bauv_state", "bauv_output"),
    ),
    "dive": Plant(
        "dive",
        ("ch3-A2", "ch3-A4"),
        "thesis,mpc",
        0.25,
        "settling",
        ("sensor_noise.z=0,0.02,0.05,0.1", "measurement_delay=0,1,2", "fin_rate_limit=off,1,0.5"),
        ("dive", "dive_sac"),
    ),
}
POOL_NAMES = {"bauv_state": "ppo-state", "bauv_output": "ppo-output", "dive": "ppo-dive", "dive_sac": "sac-dive"}
METRIC_KEY = {"rms": "rms_error", "settling": "settling_time"}


# ----------------------------------------------------------------------------------------------------------
# levels and agents


@dataclass(frozen=True)
class Axis:
    """An axis of the study: the evaluation's :class:`Sweep` of the levels that need their own run, and the
    text of the level the nominal run stands for (``"0"`` or ``"off"``)."""

    sweep: Sweep
    null_text: str

    @property
    def name(self) -> str:
        return self.sweep.axis

    def level_texts(self) -> list[str]:
        return [self.null_text] + [self.sweep.level_text(v) for v in self.sweep.levels]

    def sweep_option(self) -> str:
        return f"{self.name}=" + ",".join(self.sweep.level_text(v) for v in self.sweep.levels)


def parse_axis(text: str) -> Axis:
    """``AXIS=L0,L1,...`` (the evaluation's ``--sweep`` syntax) with one null level, 0 or ``off`` (the axis not
    applied: the nominal run); :class:`UsageError` without it or without another level."""
    sweep = parse_sweep(text)
    nulls = [v for v in sweep.levels if v is None or v == 0]
    if len(nulls) != 1:
        raise UsageError(f"{text!r}: give exactly one null level (0 or off: the nominal run), got {len(nulls)}")
    rest = tuple(v for v in sweep.levels if v is not None and v != 0)
    if not rest:
        raise UsageError(f"{text!r}: no level besides the null level")
    return Axis(Sweep(sweep.axis, sweep.keyword, sweep.field, rest), Sweep.level_text(nulls[0]))


def expand_agents(items: Sequence[str]) -> list[str]:
    """Globs or paths (comma-separated or repeated) as sorted, distinct model paths; ValueError for a pattern
    that matches nothing."""
    out: list[str] = []
    for item in (p.strip() for text in items for p in text.split(",")):
        if not item:
            continue
        matches = sorted(glob.glob(item)) if glob.has_magic(item) else ([item] if Path(item).is_file() else [])
        if not matches:
            raise ValueError(f"{item!r} matches no model file")
        out += [m for m in matches if m not in out]
    return out


# ----------------------------------------------------------------------------------------------------------
# running (through the evaluation's command line, so its journal gives the resume)


def stage_arguments(
    plant: Plant, agents: Sequence[str], axis: Axis | None, episodes: int, seed: int, out: Path
) -> list[str]:
    """The evaluation's options of one run of the study (the nominal run for ``axis=None``)."""
    args = ["--scenario", ",".join(plant.scenarios), "--controller", plant.controllers]
    for path in agents:
        args += ["--agent", path]
    args += ["--episodes", str(episodes), "--plant-uncertainty", str(plant.uncertainty), "--seed", str(seed)]
    if axis is not None:
        args += ["--sweep", axis.sweep_option()]
    return args + ["--no-figures", "--traces", "none", "--out", str(out)]


def run_stage(args: list[str], out: Path, jobs: int | None, run: Callable[..., int] = evaluate) -> str:
    """Run, resume or skip one evaluation: ``"done"`` (results.json of these options exists), ``"resumed"`` or
    ``"ran"``; ValueError if ``out`` holds an evaluation of other options."""
    journal = out / JOURNAL_NAME
    execution = ["--quiet"] + ([] if jobs is None else ["--jobs", str(jobs)])
    if journal.is_file():
        try:
            stored = read_arguments(journal)
        except JournalError as err:
            raise ValueError(str(err)) from None
        if stored is not None:
            stored = _strip_execution(stored)
        if stored != args:
            raise ValueError(f"{out} holds another evaluation ({stored}); use another --out")
        if (out / "results.json").is_file():
            return "done"
        status, kind = run(["--resume", str(out), *execution], stdout=lambda _line: None), "resumed"
    else:
        status, kind = run([*args, *execution], stdout=lambda _line: None), "ran"
    if status != 0:
        raise StageError(status, f"python -m baselines.evaluate {' '.join(args)} exited with status {status}")
    return kind


class StageError(RuntimeError):
    """An evaluation of the study that did not finish (``status``: its exit status; 130 after Ctrl-C)."""

    def __init__(self, status: int, message: str) -> None:
        super().__init__(message)
        self.status = status


def _strip_execution(arguments: list[str]) -> list[str]:
    out, skip = [], False
    for a in arguments:
        if skip:
            skip = False
        elif a in ("--jobs", "--backend", "--address"):
            skip = True
        elif a != "--quiet" and not a.startswith(("--jobs=", "--backend=", "--address=")):
            out.append(a)
    return out


# ----------------------------------------------------------------------------------------------------------
# collecting and statistics


@dataclass(frozen=True)
class Run:
    """One episode: the study's controller (an agent pool or a baseline), its member (a model's label), the
    case, the axis (None: nominal run) and level text, the plant seed, completion and the metrics (SI)."""

    controller: str
    member: str
    scenario: str
    axis: str | None
    level: str
    seed: int
    ok: bool
    rms: float
    settling: float


def collect(results: Path, pools: dict[str, str]) -> list[Run]:
    """The episodes of one evaluation's results.json; ``pools`` maps an agent's model path to its pool."""
    doc = json.loads(results.read_text())
    rows = {}
    for row in doc["rows"]:
        if row["kind"] == "agent":
            name = pools[row["target"]]
        else:  # the thesis controller of each case is one line ("thesis"); its name stays the member
            name = THESIS if row["thesis_controller"] else row["controller"].split("@")[0]
        rows[row["controller"]] = (name, row["sweep"])
    out = []
    for r in doc["runs"]:
        name, sweep = rows[r["controller"]]
        m = r["metrics"]
        value = {k: (math.nan if m.get(k) is None else float(m[k])) for k in ("rms_error", "settling_time")}
        ok = r["status"] == "ok"
        out.append(
            Run(
                name,
                r["controller"].split("@")[0],
                r["scenario"],
                None if sweep is None else sweep["axis"],
                "" if sweep is None else sweep["level_text"],
                int(r["seed"]),
                ok,
                value["rms_error"] if ok else math.nan,
                value["settling_time"] if ok else math.nan,
            )
        )
    return out


def select(runs: Sequence[Run], controller: str, scenario: str, axis: Axis, level: str) -> list[Run]:
    """The pooled runs of one line point, ordered by member then seed (the nominal run at the null level)."""
    if level == axis.null_text:
        mine = [r for r in runs if r.axis is None]
    else:
        mine = [r for r in runs if r.axis == axis.name and r.level == level]
    mine = [r for r in mine if r.controller == controller and r.scenario == scenario]
    return sorted(mine, key=lambda r: (r.member, r.seed))


def metric_values(runs: Sequence[Run], metric: str) -> np.ndarray:
    """The metric per run, NaN where it did not complete (or, for settling, did not settle)."""
    return np.array([r.rms if metric == "rms" else r.settling for r in runs], dtype=np.float64)


def reference(
    runs: Sequence[Run], scenario: str, baselines: Sequence[str], metric: str, min_completion: float = 0.5
) -> tuple[float, str]:
    """docs/rl.md's reference at level 0 (:func:`agents.statistics.best_baseline` over the nominal runs);
    ValueError if no baseline qualifies."""
    nominal = {
        b: metric_values([r for r in runs if r.axis is None and r.controller == b and r.scenario == scenario], metric)
        for b in baselines
    }
    found = best_baseline(nominal, min_completion)
    if found is None:
        raise ValueError(f"{scenario}: no baseline completed at least {min_completion:.0%} of its nominal episodes")
    return found


def scores(values: np.ndarray, ref: float) -> np.ndarray:
    """``ref / value`` per run, 0 where the run did not complete (:func:`agents.statistics.normalized_score`)."""
    return normalized_score(values, ref)


def interval(
    values: np.ndarray, statistic: Callable[[np.ndarray], float] = iqm, reps: int = 2000
) -> tuple[float, float, float]:
    """``(point, low, high)``: the statistic of the pooled runs (one task: the case) with its 95 %
    stratified-bootstrap interval (:func:`agents.statistics.stratified_bootstrap_ci`); NaNs if empty."""
    v = np.asarray(values, dtype=np.float64)
    if v.size == 0:
        return math.nan, math.nan, math.nan
    return stratified_bootstrap_ci(statistic, [v[:, None]], reps=reps, seed=0)


def cell(runs: Sequence[Run], metric: str, ref: float, reps: int = 2000) -> dict[str, Any]:
    """The table entry of one point: IQM normalized score with interval, completed / runs, members."""
    v = metric_values(runs, metric)
    point = interval(scores(v, ref), reps=reps)
    return {
        "iqm": point,
        "completed": int(np.isfinite(v).sum()),
        "runs": len(runs),
        "members": len({r.member for r in runs}),
    }


def format_cell(c: dict[str, Any]) -> str:
    if c["runs"] == 0:
        return "--"
    p, lo, hi = c["iqm"]
    return f"{p:.2f} [{lo:.2f}, {hi:.2f}] {c['completed']}/{c['runs']}"


# ----------------------------------------------------------------------------------------------------------
# tables and figures

#: Axis display: (scale from SI, unit) for tick labels and axis titles; degrees only here.
_DISPLAY = {
    "sensor_noise.psi": (1 / DEG, "deg RMS", "heading noise"),
    "sensor_noise.z": (1.0, "m RMS", "depth noise"),
    "measurement_delay": (1.0, "decision intervals", "measurement delay"),
    "bias_rate_limit": (1 / DEG, "deg per fin cycle", "bias rate limit"),
    "fin_rate_limit": (1 / DEG, "deg/s", "stern-plane rate limit"),
}


def level_label(axis: str, text: str) -> str:
    scale = _DISPLAY.get(axis, (1.0, "SI", axis))[0]
    try:
        return f"{float(text) * scale:.3g}"
    except ValueError:
        return text  # "off"


def table_rows(
    runs: Sequence[Run],
    plant: Plant,
    axes: Sequence[Axis],
    controllers: Sequence[str],
    refs: dict[str, tuple[float, str]],
    reps: int = 2000,
) -> list[tuple[str, str, str, list[str]]]:
    """``(case, axis, controller, [cell per level])`` for every case, axis and controller that has runs."""
    out = []
    for s in plant.scenarios:
        for axis in axes:
            for c in controllers:
                cells = [
                    cell(select(runs, c, s, axis, lv), plant.metric, refs[s][0], reps) for lv in axis.level_texts()
                ]
                if any(x["runs"] for x in cells):
                    out.append((s, axis.name, display_name(runs, c, s), [format_cell(x) for x in cells]))
    return out


def display_name(runs: Sequence[Run], controller: str, scenario: str) -> str:
    """A controller's name in the table: the thesis line names the case's thesis controller."""
    if controller != THESIS:
        return controller
    members = sorted({r.member for r in runs if r.controller == THESIS and r.scenario == scenario})
    return f"{THESIS} ({', '.join(members)})"


def markdown(
    runs: Sequence[Run], plant: Plant, axes: Sequence[Axis], controllers: Sequence[str], reps: int = 2000
) -> list[str]:
    baselines = [c for c in controllers if c not in POOL_NAMES.values()]
    refs = {s: reference(runs, s, baselines, plant.metric) for s in plant.scenarios}
    unit, scale = ("deg", 1 / DEG) if plant.metric == "rms" else ("s", 1.0)
    what = "RMS error" if plant.metric == "rms" else "settling time"
    done = "completed" if plant.metric == "rms" else "settled"
    lines = [f"#### {plant.name}: IQM normalized score ({what}) [95 % CI] {done}/runs", ""]
    lines += [
        f"Reference at level 0 (best baseline, mean {what}): "
        + "; ".join(f"{s} {display_name(runs, b, s)} ({v * scale:.3g} {unit})" for s, (v, b) in refs.items()),
        "",
    ]
    rows = table_rows(runs, plant, axes, controllers, refs, reps)
    for axis in axes:
        scale_a, unit_a, title = _DISPLAY.get(axis.name, (1.0, "SI", axis.name))
        labels = [level_label(axis.name, t) for t in axis.level_texts()]
        lines += [f"{title} (`{axis.name}`, levels in {unit_a}):", ""]
        lines += ["| case | controller | " + " | ".join(labels) + " |", "|---|---|" + "---|" * len(labels)]
        lines += [f"| {s} | {c} | " + " | ".join(cells) + " |" for s, a, c, cells in rows if a == axis.name]
        lines.append("")
    return lines


def figure(
    runs: Sequence[Run],
    plant: Plant,
    axes: Sequence[Axis],
    controllers: Sequence[str],
    labels: dict[str, str],
    path: Path,
    reps: int = 2000,
) -> None:
    """Per case two rows (IQM RMS error over completed episodes; completion rate), one column per axis."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(plant.scenarios)
    fig, grid = plt.subplots(2 * n, len(axes), figsize=(4.2 * len(axes), 3.0 * 2 * n), squeeze=False, dpi=100)
    out_scale, out_unit = (1 / DEG, "deg") if plant.name == "bauv" else (1.0, "m")
    for i, s in enumerate(plant.scenarios):
        for j, axis in enumerate(axes):
            top, bottom = grid[2 * i, j], grid[2 * i + 1, j]
            texts = axis.level_texts()
            shown: list[float] = []  # the plotted RMS points of this panel (for the axis scale)
            for k, c in enumerate(controllers):
                xs, rms, done = [], [], []
                for x, lv in enumerate(texts):
                    mine = select(runs, c, s, axis, lv)
                    if not mine:
                        continue
                    v = metric_values(mine, "rms")
                    xs.append(x + 0.03 * (k - len(controllers) / 2))
                    rms.append(interval(v[np.isfinite(v)], reps=reps))
                    shown += [x for x in rms[-1] if np.isfinite(x) and x > 0]
                    done.append(interval(np.isfinite(v).astype(float), np.mean, reps=reps))
                if not xs:
                    continue
                style = dict(ls="-", lw=2.0) if c in POOL_NAMES.values() else dict(ls="--", lw=1.0)
                style["color"] = f"C{k % 10}"  # the same colour in every panel
                for ax, pts, scale in ((top, rms, out_scale), (bottom, done, 1.0)):
                    p = np.array(pts) * scale
                    ax.errorbar(
                        xs,
                        p[:, 0],
                        yerr=[p[:, 0] - p[:, 1], p[:, 2] - p[:, 0]],
                        marker="o",
                        ms=4,
                        capsize=2,
                        label=labels.get(c, c),
                        **style,
                    )
            scale_a, unit_a, title = _DISPLAY.get(axis.name, (1.0, "SI", axis.name))
            for ax in (top, bottom):
                ax.set_xticks(range(len(texts)), [level_label(axis.name, t) for t in texts])
                ax.grid(alpha=0.3)
            if shown and max(shown) > 10 * min(shown):  # errors spanning decades (the BAUV's): a log axis
                top.set_yscale("log")
            top.set_title(f"{s}: {title}", fontsize=9)
            top.set_ylabel(f"IQM RMS error [{out_unit}]", fontsize=8)
            bottom.set_ylabel("completion rate", fontsize=8)
            bottom.set_ylim(-0.05, 1.05)
            bottom.set_xlabel(f"{title} [{unit_a}]", fontsize=8)
    handles, names = grid[0, 0].get_legend_handles_labels()
    fig.legend(handles, names, loc="lower center", ncol=min(len(names), 7), fontsize=8)
    fig.suptitle(f"{plant.name}: generalization to untrained axes (95 % stratified-bootstrap intervals)", fontsize=10)
    fig.tight_layout(rect=(0, 0.04, 1, 0.97))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)


# ----------------------------------------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    for dest in POOL_NAMES:
        parser.add_argument(
            "--" + dest.replace("_", "-"),
            dest=dest,
            action="append",
            default=[],
            metavar="GLOB_OR_PATHS",
            help=f"agent models pooled as {POOL_NAMES[dest]}",
        )
    parser.add_argument(
        "--episodes", type=int, default=10, help="paired plants per row (seeds SEED..SEED+N-1; default 10)"
    )
    parser.add_argument("--seed", type=int, default=100, help="seed of plant 0 (default 100, as docs/rl.md)")
    parser.add_argument(
        "--axis",
        action="append",
        default=[],
        metavar="PLANT:AXIS=LEVELS",
        help="replace a plant's default axes (repeatable), e.g. bauv:measurement_delay=0,1",
    )
    parser.add_argument("--out", type=Path, default=Path("results/rl-generalization"))
    parser.add_argument(
        "--figures", type=Path, default=ROOT / "docs" / "figures", help="where rl_generalization_PLANT.png go"
    )
    parser.add_argument("--jobs", type=int, default=None, help="the evaluation's --jobs (default: its own)")
    parser.add_argument("--reps", type=int, default=2000, help="bootstrap resamples (default 2000)")
    return parser


def plant_axes(args: argparse.Namespace, parser: argparse.ArgumentParser) -> dict[str, list[Axis]]:
    given: dict[str, list[Axis]] = {}
    for text in args.axis:
        name, sep, spec = text.partition(":")
        if not sep or name not in PLANTS:
            parser.error(f"--axis expects PLANT:AXIS=LEVELS with PLANT in {sorted(PLANTS)}, got {text!r}")
        try:
            given.setdefault(name, []).append(parse_axis(spec))
        except UsageError as err:
            parser.error(f"--axis {err}")
    return {name: given.get(name) or [parse_axis(a) for a in plant.axes] for name, plant in PLANTS.items()}


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.episodes < 1 or args.seed < 0 or args.reps < 1:
        parser.error("--episodes and --reps must be >= 1 and --seed >= 0")
    axes = plant_axes(args, parser)
    try:
        pools = {dest: expand_agents(getattr(args, dest)) for dest in POOL_NAMES}
    except ValueError as err:
        parser.error(str(err))
    plants = [p for p in PLANTS.values() if any(pools[d] for d in p.pools)]
    if not plants:
        parser.error("no agents: give --bauv-state, --bauv-output, --dive and/or --dive-sac")
    start = time.perf_counter()
    report = []
    for plant in plants:
        agents = [path for d in plant.pools for path in pools[d]]
        owner = {path: POOL_NAMES[d] for d in plant.pools for path in pools[d]}
        runs: list[Run] = []
        for axis in [None, *axes[plant.name]]:
            name = NOMINAL if axis is None else axis.name
            out = args.out / plant.name / name.replace(".", "-")
            stage = stage_arguments(plant, agents, axis, args.episodes, args.seed, out)
            t0 = time.perf_counter()
            try:
                kind = run_stage(stage, out, args.jobs)
            except ValueError as err:
                parser.error(str(err))
            except StageError as err:  # the finished episodes are in the journal: the same command resumes
                print(f"{err}; give the same command again to continue", file=sys.stderr)
                return err.status
            print(f"{plant.name}/{name}: {kind} in {time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)
            runs += collect(out / "results.json", owner)
        names = [POOL_NAMES[d] for d in plant.pools if pools[d]]
        baselines = list(dict.fromkeys(r.controller for r in runs if r.controller not in POOL_NAMES.values()))
        labels = {n: f"{n} ({len([p for p in agents if owner[p] == n])} seed(s))" for n in names}
        thesis = dict.fromkeys(
            r.member for s in plant.scenarios for r in runs if r.controller == THESIS and r.scenario == s
        )
        labels[THESIS] = f"{THESIS} ({', '.join(thesis)})"
        report += markdown(runs, plant, axes[plant.name], names + baselines, args.reps)
        figure(
            runs,
            plant,
            axes[plant.name],
            names + baselines,
            labels,
            args.figures / f"rl_generalization_{plant.name}.png",
            args.reps,
        )
    wall = time.perf_counter() - start
    t = os.times()  # the evaluation's pool workers are reaped children: their CPU time is in children_*
    cpu = t.user + t.system + t.children_user + t.children_system
    stamp = (
        f"Wall time {wall:.0f} s, CPU time {cpu:.0f} s (this process and its workers) for "
        f"{', '.join(p.name for p in plants)} with {args.episodes} plants per row."
    )
    text = "\n".join([*report, stamp]) + "\n"
    (args.out / "generalization.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
