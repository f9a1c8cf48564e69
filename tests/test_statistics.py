"""agents.statistics and agents.report against independent computations."""

from __future__ import annotations

import csv
import itertools
import math

import numpy as np
import pytest
from scipy import stats

from agents.report import main as report_main
from agents.report import read_runs, report
from agents.statistics import (
    iqm,
    normalized_scores,
    performance_profile,
    probability_of_improvement,
    stratified_bootstrap_ci,
)


@pytest.mark.parametrize("n", [4, 7, 10, 33])
def test_iqm_is_scipys_trimmed_mean(n):
    x = np.random.default_rng(n).lognormal(size=n)
    assert iqm(x) == pytest.approx(stats.trim_mean(x, 0.25), rel=1e-12)


def test_probability_of_improvement_by_pair_counting():
    rng = np.random.default_rng(1)
    x, y = rng.integers(0, 4, (5, 3)).astype(float), rng.integers(0, 4, (6, 3)).astype(float)
    per_task = []
    for t in range(3):
        wins = sum((a > b) + 0.5 * (a == b) for a in x[:, t] for b in y[:, t])
        per_task.append(wins / (5 * 6))
    assert probability_of_improvement(x, y) == pytest.approx(np.mean(per_task), abs=1e-15)
    assert probability_of_improvement(x, x) == pytest.approx(0.5)
    with pytest.raises(ValueError, match="same tasks"):
        probability_of_improvement(x, y[:, :2])


def scipy_iqm_interval(x: np.ndarray, seed: int):
    """The independent oracle: scipy's percentile bootstrap (20 000 resamples) of the 25 %-trimmed
    mean of one task's runs ``x``; its ``confidence_interval`` (``low``, ``high``)."""
    return stats.bootstrap(
        (np.asarray(x),),
        lambda s, axis: stats.trim_mean(s, 0.25, axis=axis),
        method="percentile",
        n_resamples=20_000,
        random_state=seed,
    ).confidence_interval


def test_bootstrap_interval_matches_scipy_on_one_task():
    x = np.random.default_rng(2).normal(1.0, 0.3, size=40)
    _, low, high = stratified_bootstrap_ci(iqm, [x[:, None]], reps=5000, seed=3)
    ref = scipy_iqm_interval(x, seed=4)
    # Monte Carlo error of a 2.5 % quantile with 5000 resamples: about 0.005 here
    assert low == pytest.approx(ref.low, abs=0.02) and high == pytest.approx(ref.high, abs=0.02)


def test_stratified_bootstrap_against_the_exact_resampling_distribution():
    # 2 tasks x 3 runs: every one of the 3^3 x 3^3 stratified resamples enumerated
    m = np.array([[0.2, 1.0], [0.5, 3.0], [0.9, 2.0]])
    stat = np.mean
    exact = []
    for rows0 in itertools.product(range(3), repeat=3):
        for rows1 in itertools.product(range(3), repeat=3):
            exact.append(stat(np.stack([m[list(rows0), 0], m[list(rows1), 1]], axis=1)))
    exact = np.sort(exact)
    point, low, high = stratified_bootstrap_ci(stat, [m], reps=40_000, seed=5)
    assert point == pytest.approx(m.mean())
    assert low == pytest.approx(np.quantile(exact, 0.025), abs=0.02)
    assert high == pytest.approx(np.quantile(exact, 0.975), abs=0.02)
    # an unstratified bootstrap would mix the tasks' columns: its spread is larger here
    assert high - low < (np.quantile(m, 0.975) - np.quantile(m, 0.025))


def test_bootstrap_rejects_bad_input():
    with pytest.raises(ValueError, match="runs, tasks"):
        stratified_bootstrap_ci(iqm, [np.zeros(3)])
    with pytest.raises(ValueError, match="confidence"):
        stratified_bootstrap_ci(iqm, [np.zeros((3, 1))], confidence=1.0)


def test_normalized_scores_and_profile():
    scores = normalized_scores({"a": {"s": [1.0, 2.0, math.nan]}}, {"s": 2.0})["a"]
    np.testing.assert_array_equal(scores[:, 0], [2.0, 1.0, 0.0])
    np.testing.assert_array_equal(performance_profile(scores, [0.5, 1.0, 1.5]), [2 / 3, 1 / 3, 1 / 3])
    with pytest.raises(ValueError, match="same number of runs"):
        normalized_scores({"a": {"s": [1.0], "t": [1.0, 2.0]}}, {"s": 1.0, "t": 1.0})


def _write_runs(folder, rows):
    folder.mkdir()
    with open(folder / "runs.csv", "w", newline="") as f:
        writer = csv.DictWriter(
            f, fieldnames=["scenario", "controller", "seed", "status", "rms_error", "settling_time"]
        )
        writer.writeheader()
        writer.writerows(rows)


def test_report_reference_goal_and_cli(tmp_path, capsys):
    rng = np.random.default_rng(7)
    rows = []
    for scenario in ("c1", "c2"):
        for seed in range(100, 110):
            for ctrl, rms in (("lqi", 1.0), ("mpc", 0.8), ("flaky", 0.1), ("agent:x-0", 0.5), ("agent:x-1", 0.6)):
                status = "terminated" if ctrl == "flaky" and seed % 3 else "ok"
                value = rms * (1 + 0.05 * rng.standard_normal())
                rows.append(dict(scenario=scenario, controller=ctrl, seed=seed, status=status, rms_error=value))
    _write_runs(tmp_path / "r", [dict(r, settling_time="") for r in rows])
    data = read_runs([tmp_path / "r"], "rms")
    result = report(data, ["agent:x-*"], ["lqi", "mpc", "flaky"], ["c1", "c2"], goal=1.0, reps=500)
    # flaky completes 4/10 < 50 %: the reference is mpc's mean RMS over its completed episodes
    assert result["best"] == {"c1": "mpc", "c2": "mpc"}
    mpc = [r["rms_error"] for r in rows if r["controller"] == "mpc" and r["scenario"] == "c1"]
    assert result["references"]["c1"] == pytest.approx(np.mean(mpc))
    agent = result["agents"]["agent:x-*"]
    assert agent["tasks"]["c1"]["completed"] == (20, 20)  # two seeds x ten plants pooled
    point, low, _ = agent["aggregate"]
    assert point == pytest.approx(iqm(result["scores"]["agent:x-*"]))
    assert low > 1.0 and agent["aggregate goal met"]
    assert agent["improvement"]["lqi"][0] == pytest.approx(1.0)
    assert report_main([str(tmp_path / "r"), "--agent", "agent:x-*", "--goal", "2", "--reps", "200"]) == 0
    out = capsys.readouterr().out
    assert "| **all** |" in out and "no (every case)" in out
    # a baseline evaluated on one scenario only (a thesis controller of one chapter) counts there only
    only_c1 = {"thesis": {"c1": {str(k): 0.25 for k in range(100, 110)}}}
    partial = report({**data, **only_c1}, ["agent:x-*"], ["lqi", "thesis"], ["c1", "c2"], reps=100)
    assert partial["best"] == {"c1": "thesis", "c2": "lqi"}
    assert partial["agents"]["agent:x-*"]["improvement"]["thesis"][0] == 0.0
    with pytest.raises(SystemExit):
        report_main([str(tmp_path / "r"), "--agent", "agent:none*"])
    assert "no controller matches" in capsys.readouterr().err
