"""``python -m baselines.evaluate --sweep``: levels per row, paired seeds, usage errors, the figure."""

from __future__ import annotations

import csv
import json

import pytest

from baselines.evaluation.cli import main
from baselines.evaluation.plan import UsageError, plan_rows
from baselines.evaluation.sweep import Sweep, expand_rows, parse_sweep, save_robustness_figures


def run(tmp_path, *args):
    lines: list[str] = []
    status = main(["--scenario", "ch3-A2", "--no-figures", "--jobs", "1", "--quiet", *args], stdout=lines.append)
    return status, lines


def test_parse_sweep_levels_and_env_keywords() -> None:
    s = parse_sweep("sensor_noise.z=0,0.05,1e-1")
    assert (s.keyword, s.field, s.levels) == ("sensor_noise", "z", (0, 0.05, 0.1))
    assert s.env_kwargs(0.05) == {"sensor_noise": {"z": 0.05}}
    assert parse_sweep("fin_rate_limit=off,0.5").env_kwargs(None) == {}
    assert parse_sweep("measurement_delay=0,1,2").env_kwargs(2) == {"measurement_delay": 2}
    assert parse_sweep("current.vertical=0,0.2").env_kwargs(0.2) == {"current": (0.0, 0.2)}
    assert parse_sweep("current_variation.horizontal=0,0.1").env_kwargs(0.1) == {"current_variation": (0.1, 0.0)}
    assert Sweep.level_text(None) == "off" and Sweep.level_text(0.05) == "0.05"


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("sensor_noise.z", "AXIS=LEVEL"),
        ("sensor_noise.z=0,abc", "levels are numbers"),
        ("sensor_noise.z=0,0", "given twice"),
        ("current=0,0.1", "give a component"),
        ("current.up=0,0.1", "components"),
        ("current_variation=0,0.1", "give a component"),
        ("1x=0", "AXIS=LEVEL"),
    ],
)
def test_bad_sweep_syntax(text, match) -> None:
    with pytest.raises(UsageError, match=match):
        parse_sweep(text)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("sensor_nois.z=0,0.1", "unknown axis for DivePlane-v0"),
        ("sensor_noise.psi=0,0.1", "unknown field(s) ['psi']"),
        ("fin_rate_limit=off,0", "fin_rate_limit must be"),
    ],
)
def test_unknown_axis_or_bad_level_is_a_usage_error(tmp_path, capsys, text, match) -> None:
    status, _ = run(tmp_path, "--sweep", text, "--out", str(tmp_path / "out"))
    assert status == 2
    assert match in capsys.readouterr().err
    assert not (tmp_path / "out" / "results.json").exists()


def test_sweep_rows_record_their_level_and_share_seeds(tmp_path) -> None:
    out = tmp_path / "sweep"
    status, _ = run(tmp_path, "--sweep", "sensor_noise.z=0,0.1", "--episodes", "2", "--out", str(out))
    assert status == 0
    plain_out = tmp_path / "plain"
    assert run(tmp_path, "--episodes", "2", "--out", str(plain_out))[0] == 0
    doc = json.loads((out / "results.json").read_text())
    plain = json.loads((plain_out / "results.json").read_text())
    rows = doc["rows"]
    assert [(r["sweep"]["axis"], r["sweep"]["level"]) for r in rows] == [("sensor_noise.z", 0), ("sensor_noise.z", 0.1)]
    assert {r["sweep"]["controller"] for r in rows} == {plain["rows"][0]["controller"]}
    # paired seeds: every level runs the same episodes
    seeds = {}
    for r in doc["runs"]:
        seeds.setdefault(r["row"], []).append(r["seed"])
    assert seeds[0] == seeds[1] == [0, 1]
    # level 0 is the plain env: the same metrics as the run without a sweep; noise changes them
    assert rows[0]["metrics"] == plain["rows"][0]["metrics"]
    assert rows[1]["metrics"]["rms_error"] != rows[0]["metrics"]["rms_error"]
    assert doc["runs"][2]["env_kwargs"]["sensor_noise"] == {"z": 0.1}
    with (out / "results.csv").open() as fh:
        table = list(csv.DictReader(fh))
    assert [(t["sweep_axis"], t["sweep_level"]) for t in table] == [("sensor_noise.z", "0"), ("sensor_noise.z", "0.1")]
    with (plain_out / "results.csv").open() as fh:
        assert "sweep_axis" not in next(csv.reader(fh))  # the plain table keeps its columns
    assert plain["rows"][0]["sweep"] is None


def test_robustness_figure_is_written_per_scenario(tmp_path) -> None:
    pytest.importorskip("matplotlib")
    from baselines.evaluation.execute import run_evaluation

    rows = expand_rows(plan_rows(["ch3-A2"]), parse_sweep("measurement_delay=0,1"))
    evaluation = run_evaluation(rows, episodes=1)
    paths = save_robustness_figures(evaluation.rows, "completion_rate", tmp_path)
    assert [p.name for p in paths] == ["robustness_ch3-A2_measurement_delay_completion_rate.png"]
    assert paths[0].stat().st_size > 1000
