"""The command line ``python -m baselines.evaluate`` (``auv-evaluate``): options, usage checks, output.

Every usage error (unknown scenario or controller, bad option value, an output path that cannot
be written, a missing ``--agent`` file or policy source, ``--backend ray`` without Ray) is found
before anything runs and exits with status 2 and a message naming the valid choices; once the
evaluation runs, it completes. Every finished episode is appended to ``OUT/runs.jsonl`` at once;
after an interrupt (status 130) or a crash, ``--resume OUT`` runs only the missing episodes,
with the options stored in that journal (only the execution options ``--jobs``, ``--backend``,
``--address`` and ``--quiet`` may be given again).
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import gymnasium as gym

import baselines
from auv_envs.scenarios import get_scenario, scenario_names
from baselines.evaluation.backends import BACKENDS, Backend, LocalBackend, available_cpus
from baselines.evaluation.execute import DEFAULT_INTERSAMPLE_POINTS, run_evaluation
from baselines.evaluation.journal import JOURNAL_NAME, JournalError, read_arguments
from baselines.evaluation.plan import (
    AGENT_SOURCE,
    NO_BASELINE,
    THESIS,
    UsageError,
    parse_overrides,
    plan_rows,
    select_scenarios,
    split_list,
)
from baselines.evaluation.report import format_markdown, format_notes, format_tables, write_markdown, write_results
from baselines.evaluation.sources import get_source, source_names
from baselines.evaluation.sweep import SWEEP_METRICS, expand_rows, parse_sweep, save_robustness_figures
from baselines.evaluation.verdict import ABOUT_TOLERANCE

__all__ = ["PROG", "build_parser", "main"]

PROG = "python -m baselines.evaluate"
_RESULT_FILES = ("results.json", "results.csv", "runs.csv", JOURNAL_NAME)
#: Options that say how the evaluation runs, not what it computes: the only ones ``--resume`` takes.
_EXECUTION = ("jobs", "backend", "address", "quiet", "resume")


def _int_at_least(low: int, what: str) -> Callable[[str], int]:
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"expected {what}, got {value}")
        return value

    return parse


_positive_int = _int_at_least(1, "a positive integer")
_seed = _int_at_least(0, "a non-negative integer")
_points = _int_at_least(2, "an integer >= 2 (interval end points)")


def _fraction(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number in [0, 1), got {text!r}") from None
    if not 0.0 <= value < 1.0:
        raise argparse.ArgumentTypeError(f"expected a number in [0, 1), got {value}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=PROG,
        description="Evaluate controllers and trained agents on the thesis scenarios; compare with the thesis.",
        epilog="Without options: every thesis case with its thesis controller(s). Details: docs/evaluation.md.",
    )
    add = parser.add_argument
    add("--scenario", action="append", metavar="NAME", help="scenario names or globs (repeat or comma-separate)")
    add(
        "--controller",
        action="append",
        metavar="NAME",
        help=f"baselines.make names, or '{THESIS}' for each case's own (repeat or comma-separate); default: {THESIS}; "
        f"'{NO_BASELINE}': only the --agent rows",
    )
    add("--agent", action="append", default=[], metavar="PATH", help="a trained agent (model file); repeatable")
    add(
        "--set",
        action="append",
        default=[],
        metavar="[CTRL.]KEY=VALUE",
        help="design override, e.g. initial_estimate_error=0.25 (comma-separate or repeat)",
    )
    add("--episodes", type=_positive_int, default=1, metavar="N", help="episodes per row (default 1)")
    add(
        "--plant-uncertainty",
        type=_fraction,
        default=0.0,
        metavar="P",
        help="true-plant factors uniform in [1-P, 1+P], drawn per episode (default 0: nominal plant)",
    )
    add(
        "--sweep",
        metavar="AXIS=L1,L2,...",
        help="run every row at each level of an env axis, paired seeds (e.g. sensor_noise.z=0,0.05,0.1; "
        "measurement_delay=0,1,2; fin_rate_limit=off,0.5); a robustness figure per scenario",
    )
    add(
        "--sweep-metric",
        choices=SWEEP_METRICS,
        default="rms_error",
        metavar="METRIC",
        help="the robustness figures' metric (default rms_error; completion_rate, peak_control, ...)",
    )
    add("--seed", type=_seed, default=0, help="seed of episode 0; episode i uses seed + i for every row (default 0)")
    add(
        "--jobs",
        type=_positive_int,
        metavar="N",
        help=f"episodes at once (default: local CPUs, here {available_cpus()}; on Ray the cluster's CPUs)",
    )
    add("--backend", choices=BACKENDS, default="local", help="local processes (default) or Ray tasks (the ray extra)")
    add("--address", metavar="ADDR", help="with --backend ray: the cluster (e.g. auto, or HEAD-IP:6379); default local")
    add(
        "--resume",
        type=Path,
        metavar="OUT",
        help=f"continue the interrupted evaluation in OUT (its {JOURNAL_NAME}): run only the missing episodes",
    )
    add("--out", type=Path, default=Path("results"), metavar="DIR", help="output directory (default: results)")
    add("--no-figures", action="store_true", help="do not write PNG figures (faster: no intersample responses)")
    add(
        "--intersample-points",
        type=_points,
        default=DEFAULT_INTERSAMPLE_POINTS,
        metavar="N",
        help="points per decision interval in figures",
    )
    add(
        "--traces",
        choices=("first", "all", "none"),
        default="first",
        help="per-step traces in results.json (default: first episode)",
    )
    add(
        "--tolerance",
        type=_fraction,
        default=ABOUT_TOLERANCE,
        metavar="F",
        help="relative tolerance of 'about' claims (0.3)",
    )
    add(
        "--markdown",
        type=Path,
        metavar="PATH",
        help="also write the tables as markdown; in a file with the generated-section markers only that section",
    )
    add("--wide", action="store_true", help="show every metric in the table (default: the deciding ones)")
    add("--list", action="store_true", help="list scenarios and controllers, then exit")
    add("--quiet", action="store_true", help="no progress bar, no table")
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
    lines.append(f"policy sources: {', '.join(source_names()) or '(none installed)'}")
    return "\n".join(lines)


def _check_agents(paths: Sequence[str]) -> None:
    for path in paths:
        if not (Path(path).exists() or Path(path + ".zip").exists()):
            raise UsageError(f"--agent {path}: no such file")
    if paths:
        try:
            source = get_source(AGENT_SOURCE)
        except LookupError as err:
            raise UsageError(
                f"--agent: {err}; the project's metadata registers it: install the project with the RL extra "
                "(pip install -e '.[rl]' in the repository)"
            ) from None
        try:
            for path in paths:
                source.check(path)
        except ValueError as err:
            raise UsageError(f"--agent: {err}") from None


def _writable_dir(path: Path, option: str, given: Path) -> None:
    """``path`` is, or can be made, a directory this process can write in (made here if missing)."""
    if path.exists() and not path.is_dir():
        where = "exists" if path == given else f"{path} exists"
        raise UsageError(f"{option} {given}: {where} and is not a directory")
    try:
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=path):
            pass
    except OSError as err:
        raise UsageError(f"{option} {given}: cannot write there ({err.strerror or err})") from None


def _check_outputs(out: Path, markdown: Path | None, figures: bool) -> None:
    """Find out before running whether the output files can be written."""
    _writable_dir(out, "--out", out)
    for name in (*_RESULT_FILES, *(("figures",) if figures else ())):
        target = out / name
        if target.exists() and (target.is_dir() != (name == "figures")):
            kind = "a directory" if target.is_dir() else "a file"
            raise UsageError(f"--out {out}: {target} is {kind}")
        if target.is_file() and not os.access(target, os.W_OK):
            raise UsageError(f"--out {out}: {target} is not writable")
    if markdown is not None:
        if markdown.is_dir():
            raise UsageError(f"--markdown {markdown}: is a directory")
        _writable_dir(markdown.parent, "--markdown", markdown)
        if markdown.exists():
            try:
                with markdown.open("a"):  # opened for appending and closed: the content stays
                    pass
            except OSError as err:
                raise UsageError(f"--markdown {markdown}: cannot write it ({err.strerror or err})") from None


def _given(argv: Sequence[str]) -> set[str]:
    """The options given in ``argv`` (their dests), whatever their values."""
    parser = build_parser()
    # argparse keeps values already in the namespace as defaults: a marker per dest shows what was given
    # (an empty list subclass, so that "append" options can extend a copy of it).
    unset = {dest: type("Unset", (list,), {})() for dest in vars(parser.parse_args([]))}
    namespace = parser.parse_args(argv, namespace=argparse.Namespace(**unset))
    return {dest for dest, marker in unset.items() if getattr(namespace, dest) is not marker}


def _resumed(parser: argparse.ArgumentParser, args: argparse.Namespace, argv: Sequence[str]) -> argparse.Namespace:
    """The options of the evaluation stored in ``--resume OUT``'s journal, with this command's execution options."""
    out = args.resume
    other = sorted(_given(argv) - set(_EXECUTION))
    if other:
        names = ", ".join("--" + d.replace("_", "-") for d in other)
        raise UsageError(
            f"--resume {out}: the evaluation's options come from {out / JOURNAL_NAME}; "
            f"give only --jobs, --backend, --address, --quiet with it (got {names})"
        )
    journal = out / JOURNAL_NAME
    if not journal.is_file():
        raise UsageError(f"--resume {out}: no {journal} (nothing to resume)")
    try:
        stored = read_arguments(journal)
    except JournalError as err:
        raise UsageError(f"--resume {out}: {err}") from None
    if stored is None:
        raise UsageError(f"--resume {out}: {journal} holds no command line (written by run_evaluation directly)")
    resumed = parser.parse_args(stored)
    for dest in _EXECUTION:
        setattr(resumed, dest, getattr(args, dest))
    resumed.out, resumed.arguments = out, stored
    return resumed


def _backend(args: argparse.Namespace) -> Backend:
    """The backend of ``--backend``/``--address``/``--jobs`` (a usage error if Ray is missing)."""
    if args.backend == "local":
        if args.address is not None:
            raise UsageError("--address: only with --backend ray")
        return LocalBackend(args.jobs if args.jobs is not None else available_cpus())
    from baselines.evaluation.ray_backend import RayBackend, RayMissing, require_ray

    try:
        require_ray()
    except RayMissing as err:
        raise UsageError(f"--backend ray: {err}") from None
    return RayBackend(args.address, args.jobs)


def _error(parser: argparse.ArgumentParser, message: str) -> int:
    parser.print_usage(sys.stderr)
    sys.stderr.write(f"{parser.prog}: error: {message}\n")
    return 2


def main(argv: Sequence[str] | None = None, *, stdout: Callable[[str], None] = print) -> int:
    """Command-line entry point (``auv-evaluate``); returns the exit status (2 for usage errors)."""
    parser = build_parser()
    given = list(argv if argv is not None else sys.argv[1:])
    args = parser.parse_args(given)
    args.arguments = given
    if args.list:
        stdout(_listing())
        return 0
    try:
        if args.resume is not None:
            args = _resumed(parser, args, given)
        backend = _backend(args)
    except UsageError as err:
        return _error(parser, str(err))
    figures = not args.no_figures and importlib.util.find_spec("matplotlib") is not None
    try:
        scenarios = select_scenarios(split_list(args.scenario))
        _check_agents(args.agent)
        rows = plan_rows(scenarios, split_list(args.controller), args.agent, parse_overrides(args.set))
        if not rows:
            raise UsageError("nothing to run (the selected scenarios have no thesis controller)")
        if args.sweep is not None:
            rows = expand_rows(rows, parse_sweep(args.sweep))
        _check_outputs(args.out, args.markdown, figures)
    except UsageError as err:
        return _error(parser, str(err))

    figures_dir = args.out / "figures" if figures else None
    if args.no_figures:
        figure_note = "figures: not written (--no-figures)"
    else:
        figure_note = "figures skipped: matplotlib is not installed; install it with: pip install 'auv-envs[plot]'"
    command = PROG + "".join(f" {a}" for a in args.arguments)
    journal = args.out / JOURNAL_NAME
    start = time.perf_counter()
    try:
        evaluation = run_evaluation(
            rows,
            episodes=args.episodes,
            plant_uncertainty=args.plant_uncertainty,
            seed=args.seed,
            figures_dir=figures_dir,
            intersample_points=args.intersample_points,
            traces=args.traces,
            tolerance=args.tolerance,
            progress=not args.quiet and sys.stderr.isatty(),
            backend=backend,
            journal=journal,
            resume=args.resume is not None,
            arguments=args.arguments,
        )
    except KeyboardInterrupt:
        sys.stderr.write(
            f"\n{parser.prog}: interrupted; the finished episodes are in {journal}; "
            f"run only the missing ones with: {PROG} --resume {args.out}\n"
        )
        return 130
    except JournalError as err:
        return _error(parser, f"--resume {args.out}: {err}")
    elapsed = time.perf_counter() - start
    evaluation.settings.wall_time = elapsed
    if not args.quiet:
        stdout(format_tables(evaluation.rows, wide=args.wide))
        notes = format_notes(evaluation.rows)
        if notes:
            stdout("\n" + notes)
        stdout("")
    try:
        written = write_results(evaluation, args.out, command)
        if args.markdown is not None:
            write_markdown(args.markdown, format_markdown(evaluation, command))
            written.append(args.markdown)
    except OSError as err:  # checked before the run; this is a disk that filled or changed meanwhile
        sys.stderr.write(f"{parser.prog}: error: writing the results failed: {err}\n")
        return 1
    n_fig = sum(1 for r in evaluation.runs if r.figure)
    if args.sweep is not None and figures_dir is not None:
        n_fig += len(save_robustness_figures(evaluation.rows, args.sweep_metric, figures_dir))
    fig_errors = [f"{r.scenario}/{r.controller}: {r.figure_error}" for r in evaluation.runs if r.figure_error]
    if figures_dir is not None:
        figure_note = f"figures: {n_fig} PNG in {figures_dir}" + (
            f" ({len(fig_errors)} failed: {fig_errors[0]})" if fig_errors else ""
        )
    stdout(figure_note)
    stdout(f"results: {', '.join(str(p) for p in [*written, journal])}")
    jobs = evaluation.settings.jobs
    where = f" on Ray ({len(evaluation.nodes)} node(s))" if backend.name == "ray" and evaluation.nodes else ""
    line = f"{len(evaluation.runs)} episode(s) of {len(evaluation.rows)} row(s) in {elapsed:.1f} s with {jobs} job(s)"
    if evaluation.resumed:
        line += f" ({evaluation.resumed} resumed from {journal})"
    stdout(line + where)
    return 0
