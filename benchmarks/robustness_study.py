"""The reference robustness study of docs/robustness.md: thesis controllers against the robustness axes.

Run: ``python benchmarks/robustness_study.py`` (a few minutes on 2 cores). It runs the sweeps of
:data:`STUDY` through ``python -m baselines.evaluate --sweep`` (paired seeds: every controller
meets the same plants and noise at a level), copies the robustness figures to
``docs/figures/robustness/`` and rewrites the generated section of ``docs/robustness.md``
(between the ``study:begin``/``study:end`` markers) with one table per sweep. ``--out DIR`` keeps
the evaluation outputs (default: a temporary directory); ``--only NAME`` runs one sweep.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from pathlib import Path

from auv_envs.units import DEG
from baselines.evaluation.cli import main as evaluate

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "robustness.md"
FIGURES = ROOT / "docs" / "figures" / "robustness"
BEGIN, END = "<!-- study:begin -->", "<!-- study:end -->"

#: (name, scenarios, controllers, sweep, episodes, figure metric). Noise sweeps take several
#: episodes (the noise is the random part); delay, rate limit and current are deterministic.
STUDY = [
    ("dive-depth-noise", "ch3-A2,ch3-A4", "thesis", "sensor_noise.z=0,0.02,0.05,0.1", 5, "rms_error"),
    ("dive-pitch-noise", "ch3-A2", "thesis", "sensor_noise.theta=0,0.002,0.005,0.01", 5, "rms_error"),
    ("dive-delay", "ch3-A2,ch3-A4", "thesis", "measurement_delay=0,1,2,4", 1, "rms_error"),
    ("dive-fin-rate", "ch3-A2,ch3-A4", "thesis", "fin_rate_limit=off,2,1,0.5,0.2", 1, "rms_error"),
    ("dive-servo", "ch3-A2", "thesis", "fin_time_constant=0,0.1,0.2,0.5", 1, "rms_error"),
    ("dive-current", "ch3-A2,ch3-A4", "thesis", "current.vertical=0,0.05,0.1,0.2", 1, "steady_state_error"),
    (
        "yaw-heading-noise",
        "ch4-A1,ch4-A3,ch5-A2,ch6-A1",
        "thesis,heading-pd",
        "sensor_noise.psi=0,0.002,0.005,0.01",
        3,
        "rms_error",
    ),
    ("yaw-delay", "ch4-A1,ch4-A3,ch5-A2,ch6-A1", "thesis,heading-pd", "measurement_delay=0,1,2", 1, "rms_error"),
    (
        "yaw-bias-rate",
        "ch4-A1,ch4-A3,ch5-A2,ch6-A1",
        "thesis,heading-pd",
        "bias_rate_limit=off,0.2,0.1,0.05",
        1,
        "rms_error",
    ),
]


def _cell(stats: dict, unit: str) -> str:
    mean, ci = stats["mean"], stats["ci95"]
    if mean is None:
        return "n/a"
    scale, suffix = (1 / DEG, "°") if unit == "rad" else (1.0, " m" if unit == "m" else "")
    text = f"{mean * scale:.3g}"
    if ci is not None and ci > 0:
        text += f" ± {ci * scale:.2g}"
    return text + suffix


def _table(doc: dict) -> list[str]:
    lines = [
        "| scenario | controller | level | ok / episodes | RMS error | max error | steady-state error | peak control |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for row in doc["rows"]:
        m, units = row["metrics"], row["units"]
        lines.append(
            f"| {row['scenario']} | {row['sweep']['controller']} | {row['sweep']['level_text']} | "
            f"{row['episodes_ok']} / {row['episodes']} | {_cell(m['rms_error'], units['output'])} | "
            f"{_cell(m['max_error'], units['output'])} | {_cell(m['steady_state_error'], units['output'])} | "
            f"{_cell(m['peak_control'], units['control'])} |"
        )
    return lines


def run_study(out: Path, only: str | None) -> list[str]:
    section = []
    FIGURES.mkdir(parents=True, exist_ok=True)
    for name, scenarios, controllers, sweep, episodes, metric in STUDY:
        if only is not None and name != only:
            continue
        target = out / name
        args = ["--scenario", scenarios, "--controller", controllers, "--episodes", str(episodes)]
        args += ["--sweep", sweep, "--sweep-metric", metric, "--out", str(target), "--quiet"]
        start = time.perf_counter()
        status = evaluate(args, stdout=lambda _line: None)
        command = "python -m baselines.evaluate " + " ".join(a if "," not in a else f"'{a}'" for a in args[:-3])
        section += [f"### {name}", "", f"`{command}`", ""]
        if status != 0:
            section += [f"Not run: the evaluation refused the sweep (status {status}; see its message).", ""]
            print(f"{name}: status {status}", file=sys.stderr)
            continue
        doc = json.loads((target / "results.json").read_text())
        for png in sorted((target / "figures").glob("robustness_*.png")):
            shutil.copy(png, FIGURES / png.name)
            section.append(f"![{png.stem}](figures/robustness/{png.name})")
        section += ["", *_table(doc), ""]
        print(f"{name}: {len(doc['runs'])} episodes in {time.perf_counter() - start:.0f} s", file=sys.stderr)
    return section


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, help="keep the evaluation outputs here (default: a temporary directory)")
    parser.add_argument("--only", choices=[s[0] for s in STUDY], help="run one sweep only (the section keeps only it)")
    args = parser.parse_args(argv)
    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        section = run_study(args.out or Path(tmp), args.only)
    text = DOC.read_text()
    head, _, rest = text.partition(BEGIN)
    _, _, tail = rest.partition(END)
    stamp = f"Generated by `python benchmarks/robustness_study.py` in {time.perf_counter() - start:.0f} s."
    DOC.write_text("\n".join([head.rstrip("\n"), "", BEGIN, stamp, "", *section, END, tail.lstrip("\n")]))
    print(f"wrote {DOC} ({time.perf_counter() - start:.0f} s)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
