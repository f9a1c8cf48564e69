"""The evaluation's command line around the run: output paths and seeds checked first, table width,
the key=value option syntax, policy sources, and the import graph (baselines never imports agents)."""

from __future__ import annotations

import ast
import csv
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

import baselines
from auv_envs.scenarios import scenario_names
from baselines import evaluation
from baselines.evaluation.display import WIDE_METRICS
from baselines.evaluation.options import parse_key_values, parse_qualified, split_top_level
from baselines.evaluation.report import TABLE_WIDTH

REPO = Path(__file__).resolve().parents[1]
SCENARIO = "ch4-A1"  # the cheapest BAUV case


def _main(*args: str) -> tuple[int, list[str]]:
    lines: list[str] = []
    return evaluation.main([*args, "--jobs", "1"], stdout=lines.append), lines


# ---------------------------------------------------------------- output paths and seeds, before running
def _bad_out(tmp_path: Path, case: str) -> list[str]:
    a_file = tmp_path / "a-file"
    a_file.write_text("not a directory")
    if case == "out is a file":
        return ["--out", str(a_file)]
    if case == "out under a file":
        return ["--out", str(a_file / "results")]
    if case == "out unwritable":
        locked = tmp_path / "locked"
        locked.mkdir(mode=0o500)
        return ["--out", str(locked / "results")]
    if case == "results.json is a directory":
        (tmp_path / "out" / "results.json").mkdir(parents=True)
        return ["--out", str(tmp_path / "out")]
    out = ["--out", str(tmp_path / "out")]
    if case == "markdown is a directory":
        return [*out, "--markdown", str(tmp_path)]
    if case == "markdown under a file":
        return [*out, "--markdown", str(a_file / "tables.md")]
    raise AssertionError(case)


@pytest.mark.parametrize(
    "case",
    [
        "out is a file",
        "out under a file",
        "out unwritable",
        "results.json is a directory",
        "markdown is a directory",
        "markdown under a file",
    ],
)
def test_unwritable_outputs_exit_2_before_running(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, case: str
) -> None:
    if case == "out unwritable" and os.geteuid() == 0:
        pytest.skip("root writes into read-only directories")
    args = _bad_out(tmp_path, case)
    ran: list[str] = []
    make = baselines.make
    monkeypatch.setattr(baselines, "make", lambda name, env, **kw: ran.append(name) or make(name, env, **kw))
    code, lines = _main("--scenario", SCENARIO, "--controller", "heading-pd", "--no-figures", *args)
    err = capsys.readouterr().err
    assert code == 2
    assert ran == []  # nothing ran: the check comes first
    assert "error: --" in err and "Traceback" not in err
    option = args[-2]
    assert f"error: {option} " in err


def test_negative_seed_is_refused_up_front(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        evaluation.main(["--scenario", SCENARIO, "--seed", "-1", "--out", str(tmp_path)])
    assert info.value.code == 2
    assert "--seed" in capsys.readouterr().err
    assert not (tmp_path / "results.json").exists()


@pytest.mark.parametrize(
    ("keyword", "value", "message"),
    [
        ("seed", -1, "seed must be an integer in \\[0, inf\\]"),
        ("episodes", 0, "episodes"),
        ("traces", "some", "traces"),
    ],
)
def test_run_evaluation_refuses_bad_settings_before_running(keyword: str, value: object, message: str) -> None:
    rows = evaluation.plan_rows([SCENARIO], ["heading-pd"])
    with pytest.raises(ValueError, match=message):
        evaluation.run_evaluation(rows, **{keyword: value})


def test_controller_none_plans_only_the_agent_rows() -> None:
    """``--controller none`` with agents: the agents' rows and no baseline; alone or mixed it is refused."""
    agent = str(REPO / "agents" / "models" / "bauv-ppo-state.zip")
    with_thesis = evaluation.plan_rows([SCENARIO], None, agents=[agent])
    only_agents = evaluation.plan_rows([SCENARIO], ["none"], agents=[agent])
    assert [r.controller.label for r in only_agents] == ["agent:bauv-ppo-state"]
    assert [r.controller.label for r in with_thesis] == ["mrac-state", "agent:bauv-ppo-state"]
    for controllers, agents in ((["none"], []), (["none", "lqi"], [agent])):
        with pytest.raises(evaluation.UsageError, match="stands alone and needs at least one --agent"):
            evaluation.plan_rows([SCENARIO], controllers, agents=agents)


def test_an_existing_markdown_file_outside_the_markers_is_replaced_and_out_reused(tmp_path: Path) -> None:
    out, md = tmp_path / "out", tmp_path / "docs" / "tables.md"
    md.parent.mkdir()
    md.write_text("old content\n")
    for _ in range(2):  # a second run into the same directory works too
        code, _ = _main(
            *("--scenario", SCENARIO, "--controller", "heading-pd", "--no-figures", "--quiet"),
            *("--out", str(out), "--markdown", str(md)),
        )
        assert code == 0
    assert md.read_text().startswith("<!-- Generated by `python -m baselines.evaluate")
    assert json.loads((out / "results.json").read_text())["rows"][0]["controller"] == "heading-pd"


# ---------------------------------------------------------------- the table
def test_default_table_fits_120_columns_with_units_in_the_header(tmp_path: Path) -> None:
    code, lines = _main(
        *("--scenario", "ch4-A1,ch5-A1", "--controller", "thesis,heading-pd", "--no-figures"),
        *("--episodes", "3", "--plant-uncertainty", "0.3", "--out", str(tmp_path)),
    )
    assert code == 0
    text = "\n".join(lines)
    table = text.split("\n\n")[0].splitlines()
    assert table[0] == "BAUVYaw-v0"
    assert table[1].split() == [
        "case",
        "controller",
        "status",
        *"settling time RMS error max error".split(),
        "peak",
        "control",
        "verdict",
    ]
    assert table[2].split() == ["[s]", "[deg]", "[deg]", "[deg]"]
    assert any("±" in line for line in table[4:])  # Monte Carlo cells: mean ± ci95
    shown = text.split("\n\nfigures:")[0]  # the tables and the notes (not the list of file paths)
    assert all(len(line) <= TABLE_WIDTH for line in shown.splitlines())
    with (tmp_path / "results.csv").open() as fh:
        header = next(csv.reader(fh))
    assert {f"{m}_mean" for m in evaluation.METRIC_NAMES} <= set(header)  # every metric stays in the files


def _row(scenario: str, controller: str, env_id: str, status: str, verdict: str, ci: bool) -> evaluation.RowResult:
    # realistic values (from Monte Carlo runs) with many digits: RMS 0.336 deg or 0.0512 m
    output = {"rms_error": 0.00586, "max_error": 0.111} if env_id == "BAUVYaw-v0" else {"rms_error": 0.0512}
    means = {"settling_time": 13.3, "peak_control": 0.443, "max_error": 1.52, **output}
    cis = {"settling_time": 7.7, "rms_error": 0.00605 if env_id == "BAUVYaw-v0" else 0.0026, "peak_control": 1.9}
    metrics = {
        m: evaluation.MetricStats(means.get(m, 1.0), 0.0, cis.get(m, 0.0003) if ci else 0.0, 20)
        for m in evaluation.METRIC_NAMES
    }
    units = {"output": "rad", "control": "rad"} if env_id == "BAUVYaw-v0" else {"output": "m", "control": "rad"}
    return evaluation.RowResult(
        scenario=scenario,
        env_id=env_id,
        title="",
        figure_in_thesis="",
        controller=controller,
        kind="baseline",
        target=controller,
        thesis_controller=False,
        design={},
        status=status,
        reason="",
        status_counts={status: 20},
        episodes=20,
        episodes_ok=20,
        units=units,
        metrics=metrics,
        claim="",
        expected={},
        verdict=verdict,
        verdict_reasons=[],
        figure="",
    )


@pytest.mark.parametrize("plant_uncertainty", [0.0, 0.5])
def test_table_width_with_the_longest_names(plant_uncertainty: float) -> None:
    # The widest rows: the longest scenario, controller and agent names, every status and verdict
    # of such a run, and small values (two-digit and exponent cells). On randomized plants the
    # cells have confidence intervals and the verdicts are n/a; on the nominal plant every
    # episode is the same (half-width 0) and the verdicts are the thesis ones.
    case, controller = max(scenario_names(), key=len), max(baselines.names(), key=len)
    verdicts = ["n/a", "not run"] if plant_uncertainty else ["no numeric claim", "reproduced", "not run"]
    rows = [
        _row(name, label, env_id, status, verdict, ci=bool(plant_uncertainty))
        for env_id in ("BAUVYaw-v0", "DivePlane-v0")
        for name, label in ((case, controller), (SCENARIO, "agent:bauv-ppo-output"))
        for status in ("ok", "terminated", "unavailable")
        for verdict in verdicts
    ]
    text = evaluation.format_tables(rows)
    assert max(len(line) for line in text.splitlines()) <= TABLE_WIDTH
    bauv, dive = (table.splitlines() for table in text.split("\n\n"))
    assert bauv[0] == "BAUVYaw-v0" and bauv[2].split() == ["[s]", "[deg]", "[deg]", "[deg]"]
    assert dive[0] == "DivePlane-v0" and dive[2].split() == ["[s]", "[m]", "[m]", "[deg]"]
    # 0.00586 rad = 0.336 deg (three digits), ci 0.00605 rad = 0.35 deg (two digits)
    assert ("0.336±0.35" in text) == bool(plant_uncertainty)
    assert ("0.336±0 " in text) != bool(plant_uncertainty)
    wide = evaluation.format_tables(rows, wide=True)
    for metric in WIDE_METRICS:
        assert evaluation.display.METRIC_LABELS[metric] in wide
    assert max(len(line) for line in wide.splitlines()) > TABLE_WIDTH  # --wide: every metric, any width


def test_wide_flag_shows_every_table_metric(tmp_path: Path) -> None:
    code, lines = _main(
        "--scenario", SCENARIO, "--controller", "heading-pd", "--no-figures", "--wide", "--out", str(tmp_path)
    )
    assert code == 0
    header = "\n".join(lines).splitlines()[1]
    for label in ("overshoot", "steady-state error", "IAE", "ITAE", "time saturated", "control effort"):
        assert label in header


# ---------------------------------------------------------------- key=value options
def test_key_value_syntax() -> None:
    assert split_top_level("a=1, b={'x': 1, 'y': 2},c='p,q'") == ["a=1", "b={'x': 1, 'y': 2}", "c='p,q'"]
    parsed = parse_key_values(["observation=output,fin_offset=0.03944", "speed:(1.0, 2.0)", "flag=True"], option="--x")
    assert parsed == {"observation": "output", "fin_offset": 0.03944, "speed": (1.0, 2.0), "flag": True}
    assert parse_qualified(["mrac-state.gain_fraction=0.5,rate_gain=4"], option="--set") == [
        ("mrac-state", "gain_fraction", 0.5),
        (None, "rate_gain", 4),
    ]
    for bad in ("noequals", "=1", "1x=2", ".key=1", "a b=1"):
        with pytest.raises(ValueError, match="--set expects key=value"):
            parse_qualified([bad], option="--set")
    with pytest.raises(ValueError, match="--env-kwargs expects key=value"):
        parse_key_values(["ctrl.key=1"], option="--env-kwargs")


def test_values_are_data_never_code(tmp_path: Path) -> None:
    marker = tmp_path / "ran"
    attack = f"__import__('os').system('touch {marker}')"
    assert parse_key_values([f"x={attack}"], option="--x") == {"x": attack}  # kept as a plain string
    deep = "[" * 10_000 + "]" * 10_000
    assert parse_key_values([f"x={deep}"], option="--x") == {"x": deep}  # too deep to be a literal: a string
    assert not marker.exists()


def test_comma_separated_set_overrides(tmp_path: Path) -> None:
    code, _ = _main(
        *("--scenario", SCENARIO, "--controller", "heading-pd", "--set", "rate_gain=4,heading_gain=2"),
        *("--no-figures", "--quiet", "--out", str(tmp_path)),
    )
    assert code == 0
    row = json.loads((tmp_path / "results.json").read_text())["rows"][0]
    assert row["design"] == {"rate_gain": 4, "heading_gain": 2}


# ---------------------------------------------------------------- policy sources and the import graph
class _Source:
    def check(self, target: str) -> None:
        raise ValueError("this source is not usable here")

    def load(self, target: str) -> None:
        raise AssertionError("never loaded after a failed check")


def test_a_source_that_refuses_its_target_is_a_usage_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    model = tmp_path / "m.zip"
    model.write_bytes(b"x")
    evaluation.register_source("agent", _Source())
    try:
        code, _ = _main("--scenario", SCENARIO, "--agent", str(model), "--out", str(tmp_path / "out"))
    finally:
        evaluation.unregister_source("agent")
    assert code == 2
    assert "not usable here" in capsys.readouterr().err
    with pytest.raises(TypeError, match="check"):
        evaluation.register_source("agent", object())
    with pytest.raises(ValueError, match="identifier"):
        evaluation.register_source("not a name", _Source())


def test_the_agents_package_is_an_installed_policy_source() -> None:
    # The project's metadata (pyproject.toml entry point) names the agents' source; reinstall if stale.
    assert "agent" in evaluation.source_names()
    source = evaluation.sources.get_source("agent")
    assert isinstance(source, evaluation.PolicySource)
    assert type(source).__module__ == "agents.source"


def _imported_modules(path: Path) -> set[str]:
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module)
    return found


def test_baselines_never_imports_agents() -> None:
    files = sorted((REPO / "baselines").rglob("*.py"))
    assert len(files) > 10
    for path in files:
        upward = {m for m in _imported_modules(path) if m == "agents" or m.startswith("agents.")}
        assert not upward, f"{path.relative_to(REPO)} imports {sorted(upward)}"
    # and at run time: a whole evaluation (with its CLI) loads no module of agents
    code = (
        "import sys; from baselines.evaluation import main; "
        "main(['--scenario', 'ch4-A1', '--controller', 'heading-pd', '--no-figures', '--quiet', '--jobs', '1', "
        f"'--out', {str(REPO / '.pytest_cache' / 'import-graph')!r}], stdout=lambda s: None); "
        "print(sorted(m for m in sys.modules if m == 'agents' or m.startswith('agents.')))"
    )
    result = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, check=True)
    assert result.stdout.strip() == "[]"


def test_python_m_entry_points_run(tmp_path: Path) -> None:
    for module in ("baselines.evaluate", "baselines.evaluation"):
        result = subprocess.run(
            [sys.executable, "-m", module, "--list"], cwd=REPO, capture_output=True, text=True, check=False
        )
        assert result.returncode == 0, result.stderr
        assert SCENARIO in result.stdout and "heading-pd" in result.stdout
    assert math.isfinite(evaluation.ABOUT_TOLERANCE)
