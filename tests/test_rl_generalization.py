"""benchmarks/rl_generalization.py: level parsing, agent pools, pooled statistics, table rows, run/resume."""

from __future__ import annotations

import importlib.util
import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import stats
from test_statistics import scipy_iqm_interval

from baselines.evaluation.plan import UsageError

_PATH = Path(__file__).resolve().parents[1] / "benchmarks" / "rl_generalization.py"
_SPEC = importlib.util.spec_from_file_location("rl_generalization", _PATH)
gen = importlib.util.module_from_spec(_SPEC)
sys.modules["rl_generalization"] = gen
_SPEC.loader.exec_module(gen)


def _run(controller, member, seed, value, *, scenario="ch4-A1", axis=None, level="", ok=True):
    v = value if ok else math.nan
    return gen.Run(controller, member, scenario, axis, level, seed, ok, v, v)


def test_parse_axis_keeps_the_null_level_for_the_nominal_run():
    axis = gen.parse_axis("sensor_noise.psi=0,0.002,0.01")
    assert axis.name == "sensor_noise.psi" and axis.null_text == "0"
    assert axis.sweep.levels == (0.002, 0.01) and axis.sweep.field == "psi"
    assert axis.sweep_option() == "sensor_noise.psi=0.002,0.01"
    assert axis.level_texts() == ["0", "0.002", "0.01"]
    rate = gen.parse_axis("fin_rate_limit=1,off,0.5")
    assert rate.null_text == "off" and rate.sweep.levels == (1, 0.5) and rate.level_texts() == ["off", "1", "0.5"]
    for bad, message in [
        ("measurement_delay=1,2", "exactly one null level"),
        ("measurement_delay=0,off,1", "exactly one null level"),
        ("measurement_delay=0", "no level besides"),
        ("measurement_delay", "AXIS=LEVEL"),
        ("measurement_delay=0,x", "numbers or 'off'"),
    ]:
        with pytest.raises(UsageError, match=message):
            gen.parse_axis(bad)


def test_every_default_axis_parses_and_levels_match_docs_robustness():
    axes = {name: [gen.parse_axis(a) for a in plant.axes] for name, plant in gen.PLANTS.items()}
    bauv = {a.name: a.level_texts() for a in axes["bauv"]}
    assert bauv == {
        "sensor_noise.psi": ["0", "0.002", "0.005", "0.01"],
        "measurement_delay": ["0", "1", "2"],
        "bias_rate_limit": ["off", "0.2", "0.05"],
    }
    assert {a.name for a in axes["dive"]} == {"sensor_noise.z", "measurement_delay", "fin_rate_limit"}


def test_level_labels_are_degrees_for_angles_only():
    assert gen.level_label("sensor_noise.psi", "0.01") == f"{0.01 * 180 / math.pi:.3g}"
    assert gen.level_label("fin_rate_limit", "1") == f"{180 / math.pi:.3g}"
    assert gen.level_label("sensor_noise.z", "0.05") == "0.05"
    assert gen.level_label("measurement_delay", "2") == "2"
    assert gen.level_label("bias_rate_limit", "off") == "off"


def test_expand_agents_globs_sorts_and_refuses_empty_patterns(tmp_path):
    for name in ("a-seed1.zip", "a-seed0.zip", "b.zip"):
        (tmp_path / name).write_bytes(b"")
    got = gen.expand_agents([str(tmp_path / "a-seed*.zip"), f"{tmp_path / 'b.zip'},{tmp_path / 'a-seed0.zip'}"])
    assert got == [str(tmp_path / n) for n in ("a-seed0.zip", "a-seed1.zip", "b.zip")]
    with pytest.raises(ValueError, match="c-seed"):
        gen.expand_agents([str(tmp_path / "c-seed*.zip")])
    with pytest.raises(ValueError, match="missing.zip"):
        gen.expand_agents([str(tmp_path / "missing.zip")])


def test_select_takes_the_nominal_run_at_the_null_level_and_orders_members_then_seeds():
    axis = gen.parse_axis("measurement_delay=0,1")
    runs = [
        _run("ppo", "agent:s1", 101, 1.0),
        _run("ppo", "agent:s0", 101, 2.0),
        _run("ppo", "agent:s0", 100, 3.0),
        _run("ppo", "agent:s0", 100, 4.0, axis="measurement_delay", level="1"),
        _run("ppo", "agent:s0", 100, 5.0, axis="sensor_noise.psi", level="0.002"),
        _run("ppo", "agent:s0", 100, 6.0, scenario="ch5-A7"),
        _run("lqi", "lqi", 100, 7.0),
    ]
    nominal = gen.select(runs, "ppo", "ch4-A1", axis, "0")
    assert [(r.member, r.seed, r.rms) for r in nominal] == [
        ("agent:s0", 100, 3.0),
        ("agent:s0", 101, 2.0),
        ("agent:s1", 101, 1.0),
    ]
    assert [r.rms for r in gen.select(runs, "ppo", "ch4-A1", axis, "1")] == [4.0]
    assert gen.select(runs, "ppo", "ch4-A1", axis, "2") == []


def test_pooled_seeds_score_is_scipys_trimmed_mean_with_a_bootstrap_interval():
    rng = np.random.default_rng(5)
    ref = 0.02
    runs, values = [], []
    for m in range(3):  # three training seeds x 12 paired plants, some plants lost
        for seed in range(100, 112):
            v = float(rng.lognormal(np.log(0.03), 0.4))
            ok = rng.random() > 0.15
            runs.append(_run("ppo", f"agent:s{m}", seed, v, ok=ok))
            values.append(ref / v if ok else 0.0)
    runs.append(_run("ppo", "agent:s0", 100, 1e-6, axis="measurement_delay", level="1"))  # not this point
    axis = gen.parse_axis("measurement_delay=0,1")
    c = gen.cell(gen.select(runs, "ppo", "ch4-A1", axis, "0"), "rms", ref, reps=5000)
    point, low, high = c["iqm"]
    assert point == pytest.approx(stats.trim_mean(values, 0.25), rel=1e-12)
    assert c["runs"] == 36 and c["members"] == 3 and c["completed"] == sum(v > 0 for v in values)
    boot = scipy_iqm_interval(np.array(values), seed=6)
    assert low == pytest.approx(boot.low, abs=0.03) and high == pytest.approx(boot.high, abs=0.03)
    assert gen.format_cell(c) == f"{point:.2f} [{low:.2f}, {high:.2f}] {c['completed']}/36"


def test_settling_metric_scores_unsettled_episodes_zero():
    runs = [gen.Run("ppo", "a", "ch3-A2", None, "", s, True, 0.3, t) for s, t in [(0, 10.0), (1, math.nan), (2, 20.0)]]
    v = gen.metric_values(runs, "settling")
    np.testing.assert_array_equal(gen.scores(v, 10.0), [1.0, 0.0, 0.5])
    np.testing.assert_array_equal(gen.scores(gen.metric_values(runs, "rms"), 0.3), [1.0, 1.0, 1.0])


def test_reference_is_the_best_baseline_completing_half_at_level_zero():
    runs = []
    for i in range(10):
        runs.append(_run("a", "a", i, 1.0, ok=i < 4))  # best mean, 4/10 completed: not eligible
        runs.append(_run("b", "b", i, 2.0))
        runs.append(_run("c", "c", i, 1.0 + i / 9, ok=i % 2 == 0))  # 5/10 completed: eligible
        runs.append(_run("b", "b", i, 1e-3, axis="measurement_delay", level="1"))  # not level 0
    expected = np.mean([1.0 + i / 9 for i in range(0, 10, 2)])
    value, best = gen.reference(runs, "ch4-A1", ["a", "b", "c"], "rms")
    assert best == "c" and value == pytest.approx(expected)
    with pytest.raises(ValueError, match="ch4-A1: no baseline"):
        gen.reference(runs, "ch4-A1", ["a"], "rms")


def test_table_rows_name_the_thesis_controller_and_mark_missing_levels():
    plant = gen.Plant("bauv", ("ch4-A1",), "thesis", 0.5, "rms", (), ())
    axis = gen.parse_axis("measurement_delay=0,1,2")
    runs = [_run(gen.THESIS, "mrac-state", s, 0.01 * (s + 1)) for s in range(4)]
    runs += [_run(gen.THESIS, "mrac-state", s, 0.02, axis="measurement_delay", level="1", ok=s < 1) for s in range(4)]
    rows = gen.table_rows(runs, plant, [axis], [gen.THESIS, "lqi"], {"ch4-A1": (0.01, gen.THESIS)}, reps=200)
    assert len(rows) == 1  # lqi has no runs
    case, axis_name, name, cells = rows[0]
    assert (case, axis_name, name) == ("ch4-A1", "measurement_delay", "thesis (mrac-state)")
    nominal = stats.trim_mean([0.01 / (0.01 * (s + 1)) for s in range(4)], 0.25)
    assert cells[0].startswith(f"{nominal:.2f} [") and cells[0].endswith(" 4/4")
    assert cells[1].startswith(f"{stats.trim_mean([0.5, 0, 0, 0], 0.25):.2f} [") and cells[1].endswith(" 1/4")
    assert cells[2] == "--"


def test_main_refuses_no_agents_and_bad_axis(capsys, tmp_path):
    with pytest.raises(SystemExit) as info:
        gen.main(["--out", str(tmp_path)])
    assert info.value.code == 2 and "no agents" in capsys.readouterr().err
    with pytest.raises(SystemExit) as info:
        gen.main(["--axis", "sub:measurement_delay=0,1", "--out", str(tmp_path)])
    assert info.value.code == 2 and "PLANT:AXIS=LEVELS" in capsys.readouterr().err
    with pytest.raises(SystemExit) as info:
        gen.main(["--dive", str(tmp_path / "none*.zip"), "--out", str(tmp_path)])
    assert info.value.code == 2 and "matches no model file" in capsys.readouterr().err
    assert not (tmp_path / "generalization.md").exists()


def test_stages_run_skip_resume_and_collect(tmp_path):
    plant = gen.Plant("t", ("ch4-A1",), "thesis,heading-pd", 0.5, "rms", (), ())
    axis = gen.parse_axis("measurement_delay=0,1")
    out = tmp_path / "delay"
    args = gen.stage_arguments(plant, [], axis, 2, 100, out)
    assert gen.run_stage(args, out, jobs=1) == "ran"
    assert gen.run_stage(args, out, jobs=1) == "done"
    first = json.loads((out / "results.json").read_text())
    (out / "results.json").unlink()
    journal = (out / "runs.jsonl").read_text().splitlines()
    (out / "runs.jsonl").write_text("\n".join(journal[:-2]) + "\n")  # two episodes lost: resume runs them
    assert gen.run_stage(args, out, jobs=1) == "resumed"
    again = json.loads((out / "results.json").read_text())
    assert [r["metrics"] for r in again["runs"]] == [r["metrics"] for r in first["runs"]]
    with pytest.raises(ValueError, match="another evaluation"):
        gen.run_stage(gen.stage_arguments(plant, [], axis, 3, 100, out), out, jobs=1)
    runs = gen.collect(out / "results.json", {})
    assert len(runs) == 4 and {r.controller for r in runs} == {gen.THESIS, "heading-pd"}
    assert {r.member for r in runs if r.controller == gen.THESIS} == {"mrac-state"}
    assert {(r.axis, r.level) for r in runs} == {("measurement_delay", "1")} and {r.seed for r in runs} == {100, 101}
    for r, raw in zip(runs, again["runs"], strict=True):
        assert r.ok == (raw["status"] == "ok")
        assert (r.rms == raw["metrics"]["rms_error"]) if r.ok else math.isnan(r.rms)


def test_collect_pools_agents_by_model_path_even_with_equal_file_names(tmp_path):
    # train.py --seeds writes OUT/seed-S/best_model.zip: the evaluation labels them agent:best_model, #1, ...
    rows, runs = [], []
    targets = {"s/seed-0/best_model.zip": "ppo-state", "o/seed-0/best_model.zip": "ppo-output"}
    for i, (label, target) in enumerate(zip(["agent:best_model", "agent:best_model#1"], targets, strict=True)):
        sweep = {"axis": "measurement_delay", "level": 1, "level_text": "1", "controller": label}
        rows.append({"controller": f"{label}@measurement_delay=1", "kind": "agent", "target": target, "sweep": sweep})
        for seed in (100, 101):
            status = "ok" if seed == 100 else "terminated"
            metrics = {"rms_error": 0.01 * (i + 1), "settling_time": None}
            runs.append({"controller": f"{label}@measurement_delay=1", "scenario": "ch4-A1", "seed": seed,
                         "status": status, "metrics": metrics})  # fmt: skip
    (tmp_path / "results.json").write_text(json.dumps({"rows": rows, "runs": runs}))
    got = gen.collect(tmp_path / "results.json", targets)
    assert [(r.controller, r.member, r.seed, r.ok) for r in got] == [
        ("ppo-state", "agent:best_model", 100, True),
        ("ppo-state", "agent:best_model", 101, False),
        ("ppo-output", "agent:best_model#1", 100, True),
        ("ppo-output", "agent:best_model#1", 101, False),
    ]
    assert got[2].rms == 0.02 and math.isnan(got[1].rms) and math.isnan(got[0].settling)


def test_a_failed_or_interrupted_stage_reports_its_status(tmp_path):
    plant = gen.Plant("t", ("ch4-A1",), "heading-pd", 0.5, "rms", (), ())
    args = gen.stage_arguments(plant, [], None, 1, 100, tmp_path / "nominal")
    calls = []

    def interrupted(argv, stdout):
        calls.append(argv)
        return 130

    with pytest.raises(gen.StageError, match="status 130") as info:
        gen.run_stage(args, tmp_path / "nominal", jobs=2, run=interrupted)
    assert info.value.status == 130
    assert calls == [[*args, "--quiet", "--jobs", "2"]]
