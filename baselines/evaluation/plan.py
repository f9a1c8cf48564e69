"""The rows of an evaluation: which scenarios, which controllers, with which design (all usage checks).

Everything is looked up by name: scenarios in :mod:`auv_envs.scenarios`, environments in the
Gymnasium registry, controllers in :mod:`baselines` (``baselines.make``), other policies in a
policy source (:mod:`baselines.evaluation.sources`). A thesis controller or environment that is
not registered gives a row marked unavailable (not an error), so the default run works at
every stage of the project. Bad names and keys raise :class:`UsageError`.
"""

from __future__ import annotations

import fnmatch
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym

import auv_envs  # noqa: F401  (registers the environments)
import baselines
from auv_envs.scenarios import get_scenario, scenario_names
from baselines.evaluation.options import parse_qualified

__all__ = [
    "AGENT_SOURCE",
    "BASELINE",
    "NO_BASELINE",
    "THESIS",
    "ControllerSpec",
    "RowPlan",
    "UsageError",
    "parse_overrides",
    "plan_rows",
    "select_scenarios",
    "split_list",
]

#: Controller token meaning "the scenario's own thesis controller(s)".
THESIS = "thesis"
#: Controller token meaning "no baseline": only the ``agents`` rows (e.g. agents evaluated apart from
#: the baselines they are compared with, on the same paired seeds).
NO_BASELINE = "none"
#: ``ControllerSpec.kind`` of a baseline (``baselines.make``); any other kind names a policy source.
BASELINE = "baseline"
#: The policy source of ``--agent PATH`` rows (and their ``kind``).
AGENT_SOURCE = "agent"


class UsageError(ValueError):
    """A bad command line: unknown scenario or controller, bad option value (exit status 2)."""


@dataclass(frozen=True)
class ControllerSpec:
    """What to run in a row: a baseline by name (``kind="baseline"``) or a policy source's target.

    ``kind`` is ``"baseline"`` or the name of a policy source (``"agent"``: ``target`` is a path).
    """

    label: str
    kind: str
    target: str


@dataclass
class RowPlan:
    """One row of the table: a scenario with a controller, its design, and whether it can run."""

    scenario: str
    env_id: str
    controller: ControllerSpec
    thesis_controller: bool
    design: dict[str, Any]
    unavailable: str = ""  # reason; empty when the row runs
    env_overrides: dict[str, Any] = field(default_factory=dict)  # env keywords of a sweep level
    sweep: dict[str, Any] | None = None  # {"axis", "level", "level_text", "controller"} of a sweep row


def split_list(values: Sequence[str] | None) -> list[str]:
    """Repeated and comma-separated option values as one list: ``["a,b", "c"]`` -> ``["a", "b", "c"]``."""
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
    """``--set [CONTROLLER.]KEY=VALUE`` items as ``(controller or None, key, value)`` (see :mod:`.options`)."""
    try:
        return parse_qualified(items, option="--set")
    except ValueError as err:
        raise UsageError(str(err)) from None


def _agent_specs(paths: Sequence[str]) -> list[ControllerSpec]:
    specs: list[ControllerSpec] = []
    for i, path in enumerate(paths):
        stem = Path(path).name.removesuffix(".zip") or f"agent{i}"
        label = f"agent:{stem}" if all(f"agent:{stem}" != s.label for s in specs) else f"agent:{stem}#{i}"
        specs.append(ControllerSpec(label, AGENT_SOURCE, str(path)))
    return specs


def plan_rows(
    scenarios: Sequence[str],
    controllers: Sequence[str] | None = None,
    agents: Sequence[str] = (),
    overrides: Sequence[tuple[str | None, str, Any]] = (),
) -> list[RowPlan]:
    """The table's rows: each scenario with each selected controller (``"thesis"`` = its own).

    ``agents``: paths of trained agents (rows of the ``"agent"`` policy source, after the
    controllers of each scenario). The scenario's ``design`` goes only to its thesis
    controllers; ``overrides`` (from ``--set``) go to every baseline that accepts the key
    (``CONTROLLER.KEY`` to that one only). Raises :class:`UsageError` for unknown controllers
    or override keys no selected controller takes.
    """
    tokens = list(controllers) if controllers else [THESIS]
    registered = baselines.names()
    if NO_BASELINE in tokens:
        if len(tokens) > 1 or not agents:
            raise UsageError(f"--controller {NO_BASELINE} stands alone and needs at least one --agent")
        tokens = []
    for token in tokens:
        if token != THESIS and token not in registered:
            valid = ", ".join([THESIS, NO_BASELINE, *registered])
            raise UsageError(f"unknown controller {token!r}; valid: {valid}")
    agent_specs = _agent_specs(agents)

    rows: list[RowPlan] = []
    for name in scenarios:
        scenario = get_scenario(name)
        env_missing = "" if scenario.env_id in gym.registry else f"environment {scenario.env_id} is not registered yet"
        picked: list[str] = []
        for token in tokens:
            for cname in scenario.controllers if token == THESIS else (token,):
                if cname not in picked:
                    picked.append(cname)
        for cname in picked:
            reason = env_missing or ("" if cname in registered else "controller not available (not registered yet)")
            thesis = cname in scenario.controllers
            design = dict(scenario.design) if thesis else {}
            rows.append(RowPlan(name, scenario.env_id, ControllerSpec(cname, BASELINE, cname), thesis, design, reason))
        for spec in agent_specs:
            rows.append(RowPlan(name, scenario.env_id, spec, False, {}, env_missing))
    _apply_overrides(rows, overrides, registered)
    return rows


def _apply_overrides(
    rows: list[RowPlan], overrides: Sequence[tuple[str | None, str, Any]], registered: list[str]
) -> None:
    """``--set``: validated against the design keywords of the selected, registered baselines."""
    selected = sorted({r.controller.target for r in rows if r.controller.kind == BASELINE} & set(registered))
    for controller, key, _value in overrides:
        if controller is not None and controller not in registered:
            raise UsageError(f"--set {controller}.{key}: unknown controller; valid: {', '.join(registered)}")
        targets = [controller] if controller is not None else selected
        if not any(key in baselines.design_parameters(c) for c in targets):
            listing = "; ".join(f"{c}: {', '.join(baselines.design_parameters(c)) or '(none)'}" for c in targets)
            listing = listing or "(no baseline controllers selected)"
            raise UsageError(f"--set {key}: no selected controller takes this design parameter; valid: {listing}")
    for row in rows:
        if row.controller.kind != BASELINE or row.controller.target not in registered:
            continue
        accepted = baselines.design_parameters(row.controller.target)
        for controller, key, value in overrides:
            if (controller is None or controller == row.controller.target) and key in accepted:
                row.design[key] = value
