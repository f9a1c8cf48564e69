"""Single-environment speed (issues 2 and 3): steps/s of ``gym.make`` envs next to Pendulum-v1.

Run: ``python benchmarks/bench_single_envs.py`` (about 20 s). Prints the steps per second of
``gym.make("Pendulum-v1")`` (the reference, default wrappers) and of ``gym.make("BAUVYaw-v0")``
and ``gym.make("DivePlane-v0")`` (default wrappers), all measured in this run with the same
timing helper as ``benchmarks/bench_envs.py`` (process CPU time, best of 3), with random
actions and with a fixed linear feedback (episodes then run to the time limit), and the ratios.
Goals: BAUVYaw-v0 >= 1.0x Pendulum-v1 (issue 2), DivePlane-v0 >= 0.5x (issue 3).
"""

from __future__ import annotations

import sys

from bench_envs import single_rate  # same directory; sets single-threaded BLAS before numpy

GOALS = {"BAUVYaw-v0": 1.0, "DivePlane-v0": 0.5}


def main(seconds: float = 1.0) -> int:
    pendulum = single_rate("Pendulum-v1", "random", seconds)
    print("| env | actions | steps/s | x Pendulum-v1 | goal |")
    print("|---|---|---|---|---|")
    print(f"| Pendulum-v1 | random | {pendulum:.4g} | 1.00 | reference |")
    for env_id, goal in GOALS.items():
        for actions in ("random", "feedback"):
            rate = single_rate(env_id, actions, seconds)
            print(f"| {env_id} | {actions} | {rate:.4g} | {rate / pendulum:.2f} | >= {goal} |")
    return 0


if __name__ == "__main__":
    sys.exit(main(float(sys.argv[1]) if len(sys.argv) > 1 else 1.0))
