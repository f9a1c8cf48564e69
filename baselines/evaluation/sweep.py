"""Robustness sweeps: every row at several levels of one environment axis, with paired seeds.

``--sweep AXIS=L1,L2,...`` runs each planned row (scenario x controller) once per level, with the
env keyword of the axis set to the level; episode ``i`` of every row and level keeps the seed
``seed + i``, so every controller meets the same plants, commands and noise realisation at a
level (the sensor draws come after the plant's, so the plants are the same at every level too).

An axis is an env keyword (``measurement_delay``, ``fin_rate_limit``, ``bias_rate_limit``, ...)
or ``KEYWORD.FIELD`` for a per-field keyword (``sensor_noise.z``, ``sensor_bias.psi``: the level
is the field's value) or a component of the current (``current.horizontal``, ``current.vertical``)
or of its variation (``current_variation.vertical``: the Gauss-Markov standard deviation).
A level is a number or ``off`` (the keyword not given: e.g. no rate limit). Every level is checked
against the environment of every selected scenario before anything runs (an unknown axis or a bad
level is a usage error naming the valid keywords or the bad value).

:func:`save_robustness_figures` draws, per scenario, one metric (mean and 95 % interval over the
episodes) against the level, one line per controller.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym

from baselines.evaluation.metrics import METRIC_NAMES
from baselines.evaluation.options import literal
from baselines.evaluation.plan import ControllerSpec, RowPlan, UsageError

__all__ = ["COMPLETION", "SWEEP_METRICS", "Sweep", "expand_rows", "parse_sweep", "save_robustness_figures"]

#: The completion rate (episodes that ran to their end without failing) as a sweep metric.
COMPLETION = "completion_rate"
SWEEP_METRICS = (*METRIC_NAMES, COMPLETION)
OFF = "off"
_CURRENT = ("horizontal", "vertical")
#: Keywords that are (horizontal, vertical) pairs: an axis sweeps one component, the other is 0.
_PAIRS = ("current", "current_variation")


@dataclass(frozen=True)
class Sweep:
    """One axis (``keyword`` and, for a per-field keyword, ``field``) and its levels (None: off)."""

    axis: str
    keyword: str
    field: str | None
    levels: tuple[float | int | None, ...]

    def env_kwargs(self, level: float | int | None) -> dict[str, Any]:
        """The env keywords of ``level`` (empty for ``off``)."""
        if level is None:
            return {}
        if self.field is None:
            return {self.keyword: level}
        if self.keyword in _PAIRS:
            return {self.keyword: tuple(level if c == self.field else 0.0 for c in _CURRENT)}
        return {self.keyword: {self.field: level}}

    @staticmethod
    def level_text(level: float | int | None) -> str:
        return OFF if level is None else f"{level:g}"


def parse_sweep(text: str) -> Sweep:
    """``AXIS=L1,L2,...`` as a :class:`Sweep` (:class:`UsageError` for bad syntax)."""
    axis, sep, values = text.partition("=")
    axis = axis.strip()
    keyword, dot, field = axis.partition(".")
    if not sep or not keyword.isidentifier() or (dot and not field.isidentifier()):
        raise UsageError(f"--sweep expects AXIS=LEVEL,LEVEL,... (AXIS a keyword or KEYWORD.FIELD), got {text!r}")
    if keyword in _PAIRS and dot and field not in _CURRENT:
        raise UsageError(f"--sweep {axis}: the components of {keyword} are {', '.join(_CURRENT)}")
    if keyword in _PAIRS and not dot:
        raise UsageError(f"--sweep {keyword}: give a component, {keyword}.horizontal or {keyword}.vertical [m/s]")
    levels: list[float | int | None] = []
    for item in values.split(","):
        item = item.strip()
        value = None if item == OFF else literal(item)
        if value is not None and (isinstance(value, bool) or not isinstance(value, int | float)):
            raise UsageError(f"--sweep {axis}: levels are numbers or '{OFF}', got {item!r}")
        if value in levels:
            raise UsageError(f"--sweep {axis}: level {item!r} given twice")
        levels.append(value)
    if not levels:
        raise UsageError(f"--sweep {axis}: no levels")
    return Sweep(axis, keyword, field if dot else None, tuple(levels))


def _check(sweep: Sweep, rows: Sequence[RowPlan]) -> None:
    """Build the settings of every (environment, scenario, level): a usage error if one is refused."""
    seen = set()
    for row in rows:
        if row.unavailable or (row.env_id, row.scenario) in seen:
            continue
        seen.add((row.env_id, row.scenario))
        for level in sweep.levels:
            try:
                env = gym.make(row.env_id, scenario=row.scenario, disable_env_checker=True, **sweep.env_kwargs(level))
            except TypeError as err:  # an unknown keyword: the env lists its valid ones
                raise UsageError(f"--sweep {sweep.axis}: unknown axis for {row.env_id} ({err})") from None
            except ValueError as err:  # a SettingError names the field, the expected and the given value
                raise UsageError(f"--sweep {sweep.axis}={sweep.level_text(level)} in {row.scenario}: {err}") from None
            env.close()


def expand_rows(rows: Sequence[RowPlan], sweep: Sweep) -> list[RowPlan]:
    """Each row once per level (level-major within a row's scenario and controller), after checking
    every level against every selected scenario's environment."""
    _check(sweep, rows)
    out = []
    for row in rows:
        for level in sweep.levels:
            text = sweep.level_text(level)
            spec = row.controller
            out.append(
                dataclasses.replace(
                    row,
                    controller=ControllerSpec(f"{spec.label}@{sweep.axis}={text}", spec.kind, spec.target),
                    design=dict(row.design),
                    env_overrides=sweep.env_kwargs(level),
                    sweep={"axis": sweep.axis, "level": level, "level_text": text, "controller": spec.label},
                )
            )
    return out


def _wilson(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """Wilson score interval of a proportion ``k / n`` (95 %)."""
    if n == 0:
        return math.nan, math.nan
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return centre - half, centre + half


#: Metrics in the output's or the control's unit (shown in degrees when that unit is rad).
_IN_UNIT = {
    "rms_error": "output",
    "max_error": "output",
    "steady_state_error": "output",
    "final_error": "output",
    "peak_control": "control",
    "control_variation": "control",
}


def _display(metric: str, units: dict[str, str]) -> tuple[float, str]:
    """Scale and axis-label unit of a metric: degrees for angles, SI otherwise."""
    role = _IN_UNIT.get(metric)
    if role is None:
        return 1.0, "" if metric == COMPLETION else " [SI]"
    unit = units.get(role, "")
    return (180.0 / math.pi, " [deg]") if unit == "rad" else (1.0, f" [{unit}]" if unit else "")


def _point(row: Any, metric: str) -> tuple[float, float, float]:
    """``(value, low, high)`` of a row's metric: the mean with its 95 % t-interval, or the
    completion rate with its Wilson interval."""
    if metric == COMPLETION:
        lo, hi = _wilson(row.episodes_ok, row.episodes)
        return (row.episodes_ok / row.episodes if row.episodes else math.nan), lo, hi
    stats = row.metrics[metric]
    half = stats.ci95 if math.isfinite(stats.ci95) else 0.0
    return stats.mean, stats.mean - half, stats.mean + half


def save_robustness_figures(rows: Sequence[Any], metric: str, out_dir: Path) -> list[Path]:
    """One PNG per scenario of swept rows (``RowResult`` s): ``metric`` against the level, one line
    per controller, 95 % intervals as bars; angles in degrees on the axis label."""
    from matplotlib.figure import Figure

    swept = [r for r in rows if r.sweep]
    paths = []
    for scenario in dict.fromkeys(r.scenario for r in swept):
        group = [r for r in swept if r.scenario == scenario]
        levels = list(dict.fromkeys(r.sweep["level_text"] for r in group))
        fig = Figure(figsize=(6.4, 4.0))
        ax = fig.add_subplot()
        unit = ""
        for i, controller in enumerate(dict.fromkeys(r.sweep["controller"] for r in group)):
            mine = {r.sweep["level_text"]: r for r in group if r.sweep["controller"] == controller}
            xs, ys, lo, hi = [], [], [], []
            for j, level in enumerate(levels):
                if level in mine and mine[level].status != "unavailable":
                    v, a, b = _point(mine[level], metric)
                    scale, unit = _display(metric, mine[level].units)
                    xs.append(j + 0.04 * i)
                    ys.append(v * scale)
                    lo.append((v - a) * scale)
                    hi.append((b - v) * scale)
            ax.errorbar(xs, ys, yerr=[lo, hi], marker="o", capsize=3, label=controller)
        axis = group[0].sweep["axis"]
        ax.set_xticks(range(len(levels)), levels)
        ax.set_xlabel(f"{axis} (SI units; off = not applied)")
        ax.set_ylabel(metric.replace("_", " ") + unit)
        ax.set_title(f"{scenario}: {metric} against {axis} (95 % intervals)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize="small")
        fig.tight_layout()
        safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in axis)
        path = out_dir / f"robustness_{scenario}_{safe}_{metric}.png"
        path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=110)
        paths.append(path)
    return paths
