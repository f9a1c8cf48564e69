"""Nothing is lost (local backend): the run journal, an interrupted run resumed, a killed worker's episode
retried once then recorded failed, the journal read as data only, and ``--backend ray`` without Ray."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from journal_checks import comparable, journal_lines

from baselines import evaluation
from baselines.evaluation.journal import normalize, read_journal, record_from_json, record_to_json

REPO = Path(__file__).resolve().parents[1]
TESTS = Path(__file__).resolve().parent
SCENARIO = "ch4-A1"  # the cheapest BAUV case
# 2 rows x 40 episodes of the cheapest case, about 2 s on one job: long enough to interrupt
MONTE_CARLO = (
    *("--scenario", SCENARIO, "--controller", "thesis,heading-pd", "--episodes", "40"),
    *("--plant-uncertainty", "0.5", "--seed", "11", "--no-figures"),
)


def _cli(*args: str, registered: bool = False) -> subprocess.Popen[str]:
    """The command line in a fresh interpreter; ``registered``: with the fault-injecting test policies."""
    # SIGINT as Ctrl-C gives it, even when this run inherited it ignored (a job started in the
    # background by a non-interactive shell): then Python would not raise KeyboardInterrupt.
    code = "import signal; signal.signal(signal.SIGINT, signal.default_int_handler); "
    code += "import sys; from baselines.evaluation import main; sys.exit(main(sys.argv[1:]))"
    if registered:
        code = "import fault_policies; fault_policies.register(); " + code
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), str(TESTS)])}
    return subprocess.Popen(
        [sys.executable, "-c", code, *args],
        cwd=REPO,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its own process group: a signal reaches the command and its workers
    )


def _signal(process: subprocess.Popen[str], sig: int) -> tuple[str, str]:
    """Send ``sig`` to the command's process group (as Ctrl-C or a lost machine would) and wait for it."""
    os.killpg(process.pid, sig)
    return process.communicate(timeout=60)


def _wait_for_lines(process: subprocess.Popen[str], out: Path, n: int, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while len(journal_lines(out)) < n:
        assert process.poll() is None, f"the run ended before {n} episodes were journaled: {process.communicate()}"
        assert time.monotonic() < deadline, "no progress"
        time.sleep(0.01)


def test_an_interrupted_run_resumes_to_the_results_of_an_uninterrupted_one(tmp_path: Path) -> None:
    reference = tmp_path / "reference"
    assert evaluation.main([*MONTE_CARLO, "--jobs", "1", "--out", str(reference), "--quiet"], stdout=print) == 0
    out = tmp_path / "out"
    # Ctrl-C (SIGINT) while running in this process: status 130, the way on is printed
    run = _cli(*MONTE_CARLO, "--jobs", "1", "--out", str(out), "--quiet")
    _wait_for_lines(run, out, 10)
    _, err = _signal(run, signal.SIGINT)
    assert run.returncode == 130, err
    assert f"--resume {out}" in err
    first = journal_lines(out)
    assert 10 <= len(first) < 80 and not (out / "results.json").exists()
    # resumed on two processes, then killed outright (a lost machine): a line may be cut short
    run = _cli("--resume", str(out), "--jobs", "2", "--quiet")
    _wait_for_lines(run, out, len(first) + 10)
    _signal(run, signal.SIGKILL)
    with (out / evaluation.JOURNAL_NAME).open("a") as fh:
        fh.write('{"key": "0123", "lost": false, "node": "x", "rec')  # a line cut short by the kill
    second = journal_lines(out)
    assert len(first) + 10 <= len(second) < 80
    lines: list[str] = []
    assert evaluation.main(["--resume", str(out), "--jobs", "1"], stdout=lines.append) == 0
    assert f"({len(second)} resumed from" in lines[-1]
    assert comparable(out) == comparable(reference)
    # each episode was run exactly once over the three commands
    done = journal_lines(out)
    assert len(done) == 80 and len({line["key"] for line in done}) == 80


def test_a_killed_pool_worker_is_retried_once_then_recorded_failed(tmp_path: Path) -> None:
    out = tmp_path / "out"
    args = (
        *("--scenario", SCENARIO, "--controller", "test-hold,test-dies-once,test-dies-always", "--episodes", "2"),
        *("--set", f"marker={tmp_path / 'died'}", "--plant-uncertainty", "0.3", "--no-figures", "--traces", "none"),
    )
    run = _cli(*args, "--jobs", "2", "--out", str(out), "--quiet", registered=True)
    stdout, stderr = run.communicate(timeout=120)
    assert run.returncode == 0, stderr
    assert (tmp_path / "died").exists()  # the worker was killed once
    data = json.loads((out / "results.json").read_text())
    runs = {(r["controller"], r["episode"]): r for r in data["runs"]}
    assert len(runs) == 6
    for episode in range(2):  # the retried episode is the episode that was not killed: same numbers
        hold, once = runs["test-hold", episode], runs["test-dies-once", episode]
        assert once["steps"] > 5 and once["status"] != "failed"
        assert [once[k] for k in ("status", "steps", "episode_return", "metrics")] == [
            hold[k] for k in ("status", "steps", "episode_return", "metrics")
        ]
        always = runs["test-dies-always", episode]
        assert always["status"] == "failed" and "worker" in always["reason"] and "twice" in always["reason"]
    lines = journal_lines(out)
    assert len(lines) == 6 and sorted(line["lost"] for line in lines) == [False] * 4 + [True] * 2
    # a resume runs only the lost episodes again (and they die again)
    run = _cli("--resume", str(out), "--jobs", "2", registered=True)
    stdout, stderr = run.communicate(timeout=120)
    assert run.returncode == 0, stderr
    assert "(4 resumed from" in stdout
    assert len(journal_lines(out)) == 8


def test_the_journal_is_read_as_data_never_as_code(tmp_path: Path) -> None:
    out = tmp_path / "out"
    args = ["--scenario", SCENARIO, "--controller", "heading-pd", "--episodes", "2", "--no-figures", "--quiet"]
    assert evaluation.main([*args, "--jobs", "1", "--out", str(out)], stdout=lambda s: None) == 0
    journal = out / evaluation.JOURNAL_NAME
    header, good, other = journal.read_text().splitlines()
    entry = json.loads(good)
    marker = tmp_path / "executed"
    attack = f"__import__('os').system('touch {marker}')"
    bad_lines = [
        json.dumps({**entry, "record": {**entry["record"], "row": "0"}}),  # wrong type
        json.dumps({**entry, "record": {**entry["record"], "metrics": {"rms_error": attack}}}),
        json.dumps({**entry, "record": {**entry["record"], "extra": 1}}),  # unknown field
        json.dumps({**entry, "key": 3}),
        "gASVAAAAAAAAAACMBXBvc2l4lIwGc3lzdGVtlJOU.",  # a pickle, base64: not JSON
        "{'key': 1}",  # a Python literal, not JSON
    ]
    code_in_strings = json.dumps({**entry, "record": {**entry["record"], "reason": attack, "figure": attack}})
    journal.write_text("\n".join([header, *bad_lines, code_in_strings, other]) + "\n")
    contents = read_journal(journal)
    assert contents.skipped == len(bad_lines) and len(contents.entries) == 2
    kept = contents.entries[entry["key"]].record
    assert kept.reason == attack and not marker.exists()  # a string stays a string
    with pytest.raises(ValueError, match="row: expected an integer"):
        record_from_json({**entry["record"], "row": "0"})
    with pytest.raises(ValueError, match=r"metrics.rms_error: expected a number"):
        record_from_json({**entry["record"], "metrics": {"rms_error": attack}})
    # NaN metrics are stored as null (strict JSON) and read back as NaN
    record = normalize(kept)
    record.metrics["settling_time"] = math.nan
    assert json.dumps(record_to_json(record), allow_nan=False)
    assert math.isnan(normalize(record).metrics["settling_time"])
    assert not marker.exists()


def test_resume_usage_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    def error(*args: str) -> str:
        assert evaluation.main(list(args), stdout=lambda s: None) == 2
        return capsys.readouterr().err

    assert "nothing to resume" in error("--resume", str(tmp_path / "none"))
    (tmp_path / "alien").mkdir()
    (tmp_path / "alien" / evaluation.JOURNAL_NAME).write_text('{"some": "other file"}\n')
    assert "not an evaluation journal" in error("--resume", str(tmp_path / "alien"))
    message = error("--resume", str(tmp_path / "alien"), "--episodes", "3", "--seed", "2")
    assert "--episodes, --seed" in message and "--jobs" in message
    assert "only with --backend ray" in error("--address", "auto", "--out", str(tmp_path / "x"))


def test_backend_ray_without_ray_exits_2_and_the_rest_works(tmp_path: Path) -> None:
    # An interpreter in which ``import ray`` fails, as where the extra is not installed.
    code = (
        "import sys\n"
        "class Blocker:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name == 'ray' or name.startswith('ray.'):\n"
        "            raise ImportError(f'No module named {name!r}')\n"
        "sys.meta_path.insert(0, Blocker())\n"
        "from baselines.evaluation import main\n"
        "assert 'ray' not in sys.modules\n"
        "sys.exit(main(sys.argv[1:]))\n"
    )
    base = ["--scenario", SCENARIO, "--controller", "heading-pd", "--no-figures", "--quiet"]

    def run(*args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run([sys.executable, "-c", code, *base, *args], cwd=REPO, capture_output=True, text=True)

    blocked = run("--backend", "ray", "--out", str(tmp_path / "ray"))
    assert blocked.returncode == 2 and "install the ray extra" in blocked.stderr
    assert not (tmp_path / "ray" / "results.json").exists()
    local = run("--jobs", "1", "--out", str(tmp_path / "local"))
    assert local.returncode == 0, local.stderr
    assert (tmp_path / "local" / "results.json").exists()


def test_a_pool_found_broken_at_submit_loses_no_episode(monkeypatch: pytest.MonkeyPatch) -> None:
    """A worker can die between two submits, before any future reports it: the submit itself
    raises BrokenProcessPool. That task never ran; it is run in the next pool, and every task is
    reported once (a pool stand-in runs each task at submit and breaks on the second submit)."""
    import concurrent.futures
    from concurrent.futures.process import BrokenProcessPool

    from baselines.evaluation import backends

    class BreaksOnSecondSubmit:
        submits = 0

        def __init__(self, *args: object, **kwargs: object) -> None:
            pass

        def submit(self, fn: object, task: str) -> concurrent.futures.Future:
            BreaksOnSecondSubmit.submits += 1
            if BreaksOnSecondSubmit.submits == 2:
                raise BrokenProcessPool("a child process terminated abruptly")
            future: concurrent.futures.Future = concurrent.futures.Future()
            future.set_result(fn(task))  # type: ignore[operator]
            return future

        def shutdown(self, wait: bool, cancel_futures: bool) -> None:
            pass

    monkeypatch.setattr(concurrent.futures, "ProcessPoolExecutor", BreaksOnSecondSubmit)
    monkeypatch.setattr(backends, "run_task", lambda task: f"record of {task}")
    reported: list[tuple[int, object, bool]] = []
    tasks = [f"task {i}" for i in range(5)]
    backends.LocalBackend(2).run(tasks, [1.0] * 5, lambda i, record, lost, node: reported.append((i, record, lost)))
    assert sorted(reported) == [(i, f"record of task {i}", False) for i in range(5)]
    assert BreaksOnSecondSubmit.submits == 6  # the broken submit's task went to the next pool
