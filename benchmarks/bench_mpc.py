"""Per-decision cost of ``mpc`` (both QP backends), next to one env step in the same run.

Run from the repository root: ``PYTHONPATH=. python benchmarks/bench_mpc.py``

For each plant, one episode of its scenario is run with ``mpc`` and its observations are
recorded; the benchmark then replays them through a fresh policy (the whole decision:
interface checks, estimator, target, QP) and reports the mean time per decision, the mean
over the decisions where a constraint was active (the QP backend ran), and the ratio to one
``env.step`` of the unwrapped env measured in the same run. Goals at the documented horizons
(BAUV 20, dive plane 30 decisions): mean decision <= 10x one BAUVYaw-v0 step and <= 20x one
DivePlane-v0 step, with and without the env's rate limit (the rate rows of the QP). Figures
are the best of several repeats of the process CPU time.
"""

from __future__ import annotations

import time

import gymnasium as gym
import numpy as np
from timing import best_time

import auv_envs  # noqa: F401  (registers the environments)
import baselines
from auv_envs.units import DEG

_TIGHT = {"output_tolerance": 0.2 * DEG}
CASES = (
    # (label, env id, env keywords, design, goal ratio)
    ("BAUV ch4-A3 (turn)", "BAUVYaw-v0", {"scenario": "ch4-A3"}, {}, 10.0),
    # A tight limit and heading tolerance: the bias limit is active at the start of the turn.
    ("BAUV ch4-A3, max_bias 8 deg", "BAUVYaw-v0", {"scenario": "ch4-A3", "max_bias": 8 * DEG}, _TIGHT, 10.0),
    # The rate limits on: the rate rows bind at most decisions of the turn / the dive.
    ("BAUV ch4-A3, bias rate 1 deg", "BAUVYaw-v0", {"scenario": "ch4-A3", "bias_rate_limit": 1 * DEG}, {}, 10.0),
    ("dive plane ch3-A2", "DivePlane-v0", {"scenario": "ch3-A2"}, {}, 20.0),
    ("dive ch3-A2, fin rate 0.5 rad/s", "DivePlane-v0", {"scenario": "ch3-A2", "fin_rate_limit": 0.5}, {}, 20.0),
)


def env_step_time(env_id: str, kwargs: dict) -> float:
    env = gym.make(env_id, **kwargs).unwrapped
    action = np.array([0.01], dtype=np.float32)
    env.reset(seed=0)

    def step() -> None:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset(seed=0)

    return best_time(step, 2000)


def recorded_observations(env_id: str, kwargs: dict, design: dict) -> list[np.ndarray]:
    env = gym.make(env_id, **kwargs)
    policy = baselines.make("mpc", env, **design)
    obs, _ = env.reset(seed=0)
    observations, done = [], False
    while not done:
        observations.append(obs)
        obs, _, terminated, truncated, _ = env.step(policy.predict(obs)[0])
        done = terminated or truncated
    return observations


def decision_times(env_id: str, kwargs: dict, design: dict, observations: list[np.ndarray]) -> tuple[float, float, int]:
    """(mean per decision, mean per decision with an active constraint, active decisions), best of repeats."""
    env = gym.make(env_id, **kwargs)
    best_mean, best_active, active_count = np.inf, np.inf, 0
    for _ in range(5):
        policy = baselines.make("mpc", env, **design)
        total, active, count = 0.0, 0.0, 0
        for obs in observations:
            before = policy.diagnostics["qp_solves"]
            t0 = time.process_time()
            policy.predict(obs)
            dt = time.process_time() - t0
            total += dt
            if policy.diagnostics["qp_solves"] > before:
                active += dt
                count += 1
        best_mean = min(best_mean, total / len(observations))
        if count:
            best_active = min(best_active, active / count)
        active_count = count
    return best_mean, best_active, active_count


def main() -> None:
    print(
        f"{'case':32s} {'solver':6s} {'env step':>10s} {'decision':>10s} {'ratio':>7s} {'goal':>5s} "
        f"{'active QP':>10s} {'#active':>8s}"
    )
    for label, env_id, kwargs, design, goal in CASES:
        step = env_step_time(env_id, kwargs)
        observations = recorded_observations(env_id, kwargs, design)
        for solver in ("daqp", "osqp"):
            mean, active, count = decision_times(env_id, kwargs, {**design, "solver": solver}, observations)
            active_text = f"{active * 1e6:8.1f}us" if count else "       -"
            print(
                f"{label:32s} {solver:6s} {step * 1e6:8.1f}us {mean * 1e6:8.1f}us {mean / step:7.1f} {goal:5.0f} "
                f"{active_text:>10s} {count:8d}"
            )


if __name__ == "__main__":
    main()
