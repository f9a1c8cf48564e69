"""Cost of a broadband wave in BAUVYaw-v0: steps/s with 0, 1, 5 and 20 wave harmonics, random actions.

Each harmonic adds one (sin, cos) pair per row and step (and two columns to the step's wave
product). Rows: the native vector env (N = 1024) and the single env; each with-wave rate is
measured in turn with the no-wave rate (the shared machine's speed drifts), best of 5.

    nice -n 15 env PYTHONPATH=. python benchmarks/bench_waves.py [--seconds 1.0]
"""

from __future__ import annotations

import argparse
import sys

from bench_envs import best_rate, single_runner, vector_runner  # same directory; single-threaded BLAS first

from auv_envs.models.waves import wave_components


def waves(k: int) -> object:
    if k == 0:
        return None
    # Pierson-Moskowitz, H_s = 1 m, a few newtons of lateral force: within the envelope for 60 s.
    return wave_components(significant_height=1.0, force_per_metre=4.0, moment_per_metre=0.5, n_components=k, seed=0)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=1.0, help="CPU seconds per measurement")
    args = parser.parse_args(argv)
    print(f"| {'how':<18} | {'harmonics':>9} | {'steps/s':>11} | {'no wave /s':>11} | {'ratio':>6} |")
    print(f"|{'-' * 20}|{'-' * 11}|{'-' * 13}|{'-' * 13}|{'-' * 8}|")
    runners = {
        "native N=1024": lambda **kw: vector_runner("BAUVYaw-v0", 1024, "vector_entry_point", "random", **kw),
        "single (gym.make)": lambda **kw: single_runner("BAUVYaw-v0", "random", **kw),
    }
    for how, make in runners.items():
        for k in (0, 1, 5, 20):
            rate, ref = best_rate(make(wave=waves(k)), args.seconds, repeats=5, reference=make())
            print(f"| {how:<18} | {k:>9} | {rate:11.4g} | {ref:11.4g} | {rate / ref:6.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
