"""Where episodes run: in this process, in a local process pool, or on Ray (:mod:`.ray_backend`).

A backend runs a list of :class:`~baselines.evaluation.run.Task` s and reports every finished
episode at once through ``report(index, record, lost, node)``, in completion order. An episode
whose worker dies (killed, out of memory, a crash in native code) is run once more, on its own;
if that fails too it is reported as a ``failed`` record whose reason says so, with
``lost=True``. Nothing is dropped: every task is reported exactly once, unless the run is
interrupted (``KeyboardInterrupt`` propagates after the backend has stopped its workers).
"""

from __future__ import annotations

import concurrent.futures
import multiprocessing
import os
import signal
import socket
import sys
from collections import deque
from collections.abc import Callable, Sequence
from concurrent.futures.process import BrokenProcessPool
from typing import Protocol

from baselines.evaluation.run import RunRecord, Task, run_task

__all__ = ["BACKENDS", "Backend", "LocalBackend", "Report", "available_cpus", "lost_record"]

#: Names of the backends of the command line (``--backend``).
BACKENDS = ("local", "ray")

#: ``report(index into the task list, record, lost, node)``.
Report = Callable[[int, RunRecord, bool, str], None]


class Backend(Protocol):
    """What :func:`~baselines.evaluation.execute.run_evaluation` needs of a backend."""

    name: str

    def workers(self) -> int:
        """How many episodes run at once."""

    def run(self, tasks: Sequence[Task], costs: Sequence[float], report: Report) -> None:
        """Run every task, calling ``report`` for each as it finishes (longest ``costs`` first)."""


def available_cpus() -> int:
    """CPUs this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:
        return max(1, os.cpu_count() or 1)


def lost_record(task: Task, reason: str) -> RunRecord:
    """The failed record of an episode whose worker died on both attempts."""
    return RunRecord(task.row, task.scenario, task.controller.label, task.episode, task.seed, "failed", reason)


def _die_with_parent() -> None:
    """Pool worker initializer: on Linux, end with the parent process (no orphans after a killed run)."""
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            ctypes.CDLL(None).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass


def _pool_context() -> multiprocessing.context.BaseContext:
    # fork is fast and keeps controllers registered at run time; after torch has started its
    # thread pools in this process a forked child can deadlock, so use spawn then.
    if "torch" in sys.modules or "fork" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("spawn")
    return multiprocessing.get_context("fork")


class LocalBackend:
    """Episodes in this process (``jobs == 1``) or in a pool of ``jobs`` worker processes."""

    name = "local"

    def __init__(self, jobs: int) -> None:
        self.jobs = jobs
        self.node = socket.gethostname()

    def workers(self) -> int:
        return self.jobs

    def run(self, tasks: Sequence[Task], costs: Sequence[float], report: Report) -> None:
        order = sorted(range(len(tasks)), key=lambda i: -costs[i])
        if self.jobs <= 1 or len(tasks) <= 1:
            for i in order:
                report(i, run_task(tasks[i]), False, self.node)
            return
        queue = deque(order)
        while queue:
            for i in self._pass(tasks, queue, self.jobs, report):
                # The pool broke while these ran: run each alone, so a crash is its own episode's.
                alone = deque([i])
                if self._pass(tasks, alone, 1, report) or alone:  # (still in alone: its pool broke first)
                    reason = "worker: the worker process died while running this episode, twice"
                    report(i, lost_record(tasks[i], reason), True, self.node)

    def _pass(self, tasks: Sequence[Task], queue: deque[int], jobs: int, report: Report) -> list[int]:
        """Run tasks from ``queue`` in a fresh pool until it is empty or the pool breaks.

        At most ``2 jobs`` tasks are in the pool at once (each worker has the next one queued),
        so a broken pool leaves few suspects; returns them (empty when all went through)."""
        pool = concurrent.futures.ProcessPoolExecutor(
            max_workers=min(jobs, len(queue)), mp_context=_pool_context(), initializer=_die_with_parent
        )
        running: dict[concurrent.futures.Future[RunRecord], int] = {}
        suspects: list[int] = []
        broken = False  # a submit found the pool broken: no more submits, the running futures tell who
        try:
            while queue or running:
                while queue and len(running) < 2 * jobs and not suspects and not broken:
                    i = queue.popleft()
                    try:
                        running[pool.submit(run_task, tasks[i])] = i
                    except BrokenProcessPool:  # a worker died before its future said so; i never ran
                        queue.appendleft(i)
                        broken = True
                if not running:
                    break
                done, _ = concurrent.futures.wait(running, return_when=concurrent.futures.FIRST_COMPLETED)
                for future in done:
                    i = running.pop(future)
                    try:
                        record = future.result()
                    except BrokenProcessPool:
                        suspects.append(i)
                        continue
                    except Exception:  # the record could not come back (e.g. unpicklable): retried alone
                        suspects.append(i)
                        continue
                    report(i, record, False, self.node)
                if suspects:  # the other futures of a broken pool fail at once too
                    suspects += list(running.values())
                    running.clear()
        finally:
            pool.shutdown(wait=not (suspects or broken), cancel_futures=True)
        return suspects
