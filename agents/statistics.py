"""Reporting learned-vs-classical results the way Agarwal et al. (2021, "Deep RL at the Edge of the Statistical
Precipice") recommend, as their ``rliable`` library does it: interquartile mean (IQM), stratified-bootstrap
confidence intervals, probability of improvement, performance profiles.

``rliable`` itself is not a dependency: version 1.2 needs ``arch < 8``, and the ``arch`` releases below 8 do not
import with pandas 3 (the project's stack), while ``arch`` 9 breaks rliable's bootstrap. The few functions it
provides are re-implemented here and tested against independent computations (``scipy.stats.trim_mean``,
``scipy.stats.bootstrap`` on one task, a brute-force pair count).

Layout. A score matrix has shape ``(runs, tasks)``: a task is a scenario, a run one episode of one training seed
on one paired plant (so ``runs = seeds x plants``); the bootstrap resamples runs *within each task*
(stratified), as rliable's ``StratifiedBootstrap`` does. With one training seed the intervals cover the plant
spread only, not the seed-to-seed spread that the literature asks for (>= 5 seeds).

Normalized score (:func:`normalized_scores`): per task, ``reference / metric`` with ``reference`` the best
classical baseline's mean metric (RMS error, or settling time) over its completed episodes; 1 = parity with the
best baseline, > 1 better, and an episode that did not complete (terminated at the error bound, or never settled
for the settling metric) scores 0.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

import numpy as np

__all__ = [
    "best_baseline",
    "iqm",
    "normalized_score",
    "normalized_scores",
    "performance_profile",
    "probability_of_improvement",
    "stratified_bootstrap_ci",
]


def iqm(scores: np.ndarray) -> float:
    """Interquartile mean of all entries: the mean of the middle 50 % (``scipy.stats.trim_mean(x, 0.25)``)."""
    x = np.sort(np.asarray(scores, dtype=np.float64).reshape(-1))
    if x.size == 0:
        raise ValueError("iqm of no scores")
    cut = int(0.25 * x.size)  # the same integer cut as scipy's trim_mean
    return float(x[cut : x.size - cut].mean())


def probability_of_improvement(x: np.ndarray, y: np.ndarray) -> float:
    """P(X > Y): per task the Mann-Whitney probability that a run of X beats one of Y (ties count 1/2),
    averaged over the tasks (columns); ``x`` and ``y`` are ``(runs, tasks)`` with the same tasks."""
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    if x.ndim != 2 or y.ndim != 2 or x.shape[1] != y.shape[1]:
        raise ValueError(f"score matrices must be (runs, tasks) with the same tasks, got {x.shape} and {y.shape}")
    diff = x[:, None, :] - y[None, :, :]  # (runs x, runs y, tasks)
    return float(np.mean(np.mean((diff > 0) + 0.5 * (diff == 0), axis=(0, 1))))


def _resample(matrix: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    n, m = matrix.shape
    rows = rng.integers(0, n, size=(n, m))  # stratified: each task's runs resampled on their own
    return matrix[rows, np.arange(m)[None, :]]


def stratified_bootstrap_ci(
    statistic: Callable[..., float],
    matrices: Sequence[np.ndarray],
    *,
    reps: int = 2000,
    confidence: float = 0.95,
    seed: int = 0,
) -> tuple[float, float, float]:
    """``(point, low, high)``: ``statistic(*matrices)`` and its percentile stratified-bootstrap interval.

    Each matrix is ``(runs, tasks)`` and is resampled independently (as rliable does for
    probability of improvement); the interval is the ``(1 - confidence) / 2`` and ``(1 + confidence) / 2``
    quantiles of the statistic over ``reps`` resamples.
    """
    arrays = [np.asarray(m, dtype=np.float64) for m in matrices]
    if not arrays or any(a.ndim != 2 or a.shape[0] == 0 for a in arrays):
        raise ValueError("each score matrix must be (runs, tasks) with at least one run")
    if not 0 < confidence < 1 or reps < 1:
        raise ValueError(f"confidence must be in (0, 1) and reps >= 1, got {confidence} and {reps}")
    rng = np.random.default_rng(seed)
    point = float(statistic(*arrays))
    values = np.array([statistic(*[_resample(a, rng) for a in arrays]) for _ in range(reps)])
    low, high = np.quantile(values, [(1 - confidence) / 2, (1 + confidence) / 2])
    return point, float(low), float(high)


def performance_profile(scores: np.ndarray, taus: np.ndarray) -> np.ndarray:
    """Fraction of all runs (over every task) whose score exceeds each ``tau`` (the run-score distribution)."""
    x = np.asarray(scores, dtype=np.float64).reshape(-1)
    return np.array([(x > tau).mean() for tau in np.asarray(taus, dtype=np.float64)])


def normalized_score(values: Sequence[float], reference: float) -> np.ndarray:
    """``reference / value`` per run, 0 for a NaN (an episode that did not complete or settle)."""
    v = np.asarray(values, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(np.isfinite(v) & (v > 0), reference / np.where(v > 0, v, 1.0), 0.0)


def best_baseline(metrics: Mapping[str, Sequence[float]], min_completion: float) -> tuple[float, str] | None:
    """The reference of a task: ``(mean, name)`` of the baseline with the lowest mean metric over its
    completed runs (finite values) among those completing at least ``min_completion`` of theirs (a
    controller that loses most plants is not the one to beat); None if no baseline qualifies."""
    candidates = []
    for name, values in metrics.items():
        v = np.asarray(values, dtype=np.float64)
        done = np.isfinite(v)
        if v.size and done.any() and done.mean() >= min_completion:
            candidates.append((float(v[done].mean()), name))
    return min(candidates) if candidates else None


def normalized_scores(
    values: Mapping[str, Mapping[str, Sequence[float]]], references: Mapping[str, float]
) -> dict[str, np.ndarray]:
    """Per controller a ``(runs, tasks)`` matrix of ``reference[task] / value`` (0 for a NaN: not completed).

    ``values[controller][task]`` lists the metric per run (the same number of runs per task for one
    controller, NaN for an episode that did not complete or settle); tasks are ``references``' keys in order.
    """
    tasks = list(references)
    out = {}
    for controller, by_task in values.items():
        columns = [normalized_score(by_task[task], float(references[task])) for task in tasks]
        lengths = {len(c) for c in columns}
        if len(lengths) != 1:
            raise ValueError(f"{controller}: every task needs the same number of runs, got {sorted(lengths)}")
        out[controller] = np.stack(columns, axis=1)
    return out
