"""Learned agents next to baselines on the named thesis scenarios (train.py's final table).

Each (scenario, policy) pair runs ``episodes`` episodes: with ``uncertainty = 0`` one
episode on the nominal plant; otherwise Monte Carlo over random true plants (factors
uniform in ``[1 - p, 1 + p]``) with seeds ``seed, seed + 1, ...`` *paired* across policies,
so every policy meets the same plants. Metrics are :func:`baselines.metrics.tracking_metrics`
averaged over the episodes (mean, and the worst episode for the maxima). This is the quick
table of ``train.py``; ``python -m baselines.evaluate --agent PATH`` is the full report.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

from baselines.metrics import tracking_metrics
from baselines.rollout import rollout

__all__ = ["UNCERTAINTY_KEYWORD", "EvaluationRow", "evaluate_scenarios", "format_table"]

#: The env keyword of random plant uncertainty, per env id.
UNCERTAINTY_KEYWORD = {"BAUVYaw-v0": "plant_uncertainty", "DivePlane-v0": "plant_uncertainty"}
_ANGLE_OUTPUT = {"BAUVYaw-v0"}


@dataclass
class EvaluationRow:
    scenario: str
    policy: str
    episodes: int
    statuses: dict[str, int] = field(default_factory=dict)
    mean: dict[str, float] = field(default_factory=dict)
    worst: dict[str, float] = field(default_factory=dict)
    reason: str = ""


def evaluate_scenarios(
    env_id: str,
    scenarios: Sequence[str],
    policies: dict[str, Callable[[gym.Env], Any]],
    *,
    env_kwargs: dict[str, Any] | None = None,
    policy_env_kwargs: dict[str, dict[str, Any]] | None = None,
    episodes: int = 1,
    uncertainty: float = 0.0,
    seed: int = 0,
) -> list[EvaluationRow]:
    """Rows for every (scenario, policy); ``policies`` maps labels to ``env -> policy`` factories.

    ``policy_env_kwargs[label]`` adds env keywords a policy needs (e.g. ``observation="output"``).
    """
    import auv_envs  # noqa: F401  (registers the envs)

    rows = []
    for name in scenarios:
        kwargs = dict(env_kwargs or {}, scenario=name)
        if uncertainty > 0.0:
            kwargs[UNCERTAINTY_KEYWORD.get(env_id, "plant_uncertainty")] = uncertainty
        n = episodes if uncertainty > 0.0 else 1
        for label, factory in policies.items():
            row = EvaluationRow(scenario=name, policy=label, episodes=n)
            try:
                env = gym.make(env_id, **{**kwargs, **(policy_env_kwargs or {}).get(label, {})})
                policy = factory(env)
            except Exception as err:  # recorded, the table goes on
                row.statuses = {"failed": n}
                row.reason = f"{type(err).__name__}: {err}"
                rows.append(row)
                continue
            per_episode = []
            for i in range(n):
                trace = rollout(env, policy, seed=seed + i)
                row.statuses[trace.status] = row.statuses.get(trace.status, 0) + 1
                if trace.status == "failed":
                    row.reason = trace.reason
                if len(trace.t) > 1:
                    per_episode.append(tracking_metrics(trace))
            if per_episode:
                keys = per_episode[0].keys()
                values = {k: np.array([m[k] for m in per_episode], dtype=float) for k in keys}
                row.mean = {k: float(np.nanmean(v)) if np.isfinite(v).any() else math.nan for k, v in values.items()}
                row.worst = {k: float(np.nanmax(v)) if np.isfinite(v).any() else math.nan for k, v in values.items()}
                unsettled = int(np.sum(~np.isfinite(values["settling_time"])))
                if unsettled:
                    row.statuses["unsettled"] = unsettled
            rows.append(row)
    return rows


def format_table(rows: list[EvaluationRow], env_id: str = "BAUVYaw-v0") -> str:
    """A markdown table: RMS and max error, settling time, peak control (degrees), statuses."""
    angle = env_id in _ANGLE_OUTPUT
    unit = "deg" if angle else "m"
    scale = 180.0 / math.pi if angle else 1.0
    header = (
        f"| scenario | policy | episodes | RMS error [{unit}] | max error [{unit}] (worst) | "
        "settling time [s] | peak control [deg] (worst) | runs |"
    )
    lines = [header, "|" + "---|" * 8]

    def fmt(value: float, factor: float = 1.0, digits: int = 2) -> str:
        return "--" if value is None or not math.isfinite(value) else f"{value * factor:.{digits}f}"

    for r in rows:
        m, w = r.mean, r.worst
        runs = ", ".join(f"{k} {v}" for k, v in sorted(r.statuses.items()))
        if r.reason:
            runs += f" ({r.reason[:60]})"
        lines.append(
            f"| {r.scenario} | {r.policy} | {r.episodes} | {fmt(m.get('rms_error', math.nan), scale)} | "
            f"{fmt(w.get('max_error', math.nan), scale)} | {fmt(m.get('settling_time', math.nan), 1.0, 1)} | "
            f"{fmt(w.get('peak_control', math.nan), 180.0 / math.pi, 1)} | {runs} |"
        )
    return "\n".join(lines)
