"""Speed at scale: env steps/s, per-decision cost of the baselines, PPO throughput, evaluation time.

Run: ``python benchmarks/bench_envs.py`` (about 1-2 minutes on 2 cores; ``--quick``
for a shorter smoke run, ``--skip-eval`` to leave out the evaluation run, ``--envs-only`` for
table 1 and its goals only).

Printed tables (every ratio is between figures measured in this run):

1. Steps per second of ``Pendulum-v1`` (single env via ``gym.make``, the reference) and, for
   ``BAUVYaw-v0`` and ``DivePlane-v0``: the single env via ``gym.make``; ``SyncVectorEnv`` of
   N; the native vector env of N (N = 1, 64, 1024), as env steps per second and as a multiple
   of Pendulum-v1's; at N = 1024 also without info (``return_info=False``), for the BAUV without
   the X-Y position (``track_position=False``), and with ``plant_uncertainty=0.5`` (a new true
   plant every episode: the reset cost of Monte Carlo runs and domain-randomized training).
   Two action sources: uniform random actions (the usual benchmark; the BAUV is open-loop
   unstable, so its random-action episodes end after ~24 steps and the per-episode reset work
   is a large part of the cost) and a fixed linear feedback computed with NumPy ("feedback":
   episodes run to the time limit, as a trained agent's do; with perturbed plants some end
   earlier, the law being tuned to the nominal one).
2. Per-decision cost of every registered baseline (``baselines.names()``), built for its own
   thesis scenario: one ``predict`` on a single observation, and per env within one batched
   ``predict`` over 1024 rows (closed loop; only ``predict`` is timed).
3. PPO training throughput (env steps per second of ``model.learn``) on the native vector env
   through :func:`auv_envs.vector.sb3.make_sb3_vec_env` vs SB3's ``DummyVecEnv`` of the same
   size, ``torch.set_num_threads(1)``.
4. Wall time of the default evaluation run ``python -m baselines.evaluate`` (if present).
5. The cost of the sensor stage: native N=1024 and the single env with ``sensor_noise`` on every
   measured field and ``measurement_delay=1``, against the same without them, measured in turn
   (goal: >= 0.8x; ``--sensors-only`` runs only this table), and the stage's own cost per row and
   step (the difference of the two step times).

Timings are process CPU time (``time.process_time``), best of several repeats: the machine is
shared and the least disturbed repeat is the closest to the code's own cost. BLAS runs
single-threaded (as in tests/conftest.py; the matrices are tiny, and on the loaded 2-core
machine threaded BLAS made one 23x23 ``expm`` ~100x slower); the evaluation run gets the
caller's environment unchanged.
"""

from __future__ import annotations

import os

CALLER_ENVIRONMENT = dict(os.environ)
for _name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")  # before numpy is imported

import argparse  # noqa: E402
import math  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402
from pathlib import Path  # noqa: E402

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import auv_envs  # noqa: E402, F401  (registers the environments)
import baselines  # noqa: E402
from auv_envs.scenarios import get_scenario, scenario_names  # noqa: E402

ENV_IDS = ("BAUVYaw-v0", "DivePlane-v0")
SIZES = (1, 64, 1024)
#: Goals in x Pendulum-v1 (single env, gym.make): (env, how, actions) -> goal; "how" is "single"
#: (gym.make), "native" (the native vector env of 1024 at the defaults) or the label of a 1024-row
#: option row. DivePlane-v0: every native 1024 row (DEFAULT_NATIVE_GOALS unless listed).
GOALS: dict[tuple[str, str, str], float] = {
    ("BAUVYaw-v0", "single", "random"): 1.0,
    ("BAUVYaw-v0", "native", "feedback"): 100.0,
    ("BAUVYaw-v0", "native", "random"): 60.0,
    ("BAUVYaw-v0", "plant unc. 0.5", "random"): 30.0,
    ("DivePlane-v0", "native", "random"): 25.0,
    ("DivePlane-v0", "plant unc. 0.5", "random"): 20.0,
}
DEFAULT_NATIVE_GOALS = {"DivePlane-v0": 20.0}  # the other native 1024 rows
MRAC_GOAL_US = 2.0
#: Sensor-stage settings of table 5: noise on every measured field, one step of delay.
SENSOR_AXES = {
    "BAUVYaw-v0": {"sensor_noise": {"psi": 0.002, "r": 0.002, "v": 0.002}, "measurement_delay": 1},
    "DivePlane-v0": {"sensor_noise": {"w": 0.01, "q": 0.005, "z": 0.05, "theta": 0.005}, "measurement_delay": 1},
}
SENSOR_GOAL = 0.8


# ----------------------------------------------------------------------------- timing helpers
def best_rate(
    run: Callable[[], int], seconds: float, repeats: int = 3, reference: Callable[[], int] | None = None
) -> tuple[float, float]:
    """Largest (work units / CPU second) over ``repeats`` runs of about ``seconds`` each, and the
    same for ``reference`` measured in turn with every repeat (``nan`` without one).

    The shared VM's speed drifts by up to ~1.8x over minutes, and not equally for interpreter-bound
    code (Pendulum-v1) and NumPy-bound code (the vector envs): a reference measured in the same
    seconds as each row keeps the row's ratio meaningful.
    """

    def rate(fn: Callable[[], int]) -> float:
        done, t0 = 0, time.process_time()
        while True:
            done += fn()
            elapsed = time.process_time() - t0
            if elapsed >= seconds:
                return done / elapsed

    best, best_ref = 0.0, math.nan if reference is None else 0.0
    for _ in range(repeats):
        if reference is not None:
            best_ref = max(best_ref, rate(reference))
        best = max(best, rate(run))
    return best, best_ref


def feedback_gain(env_id: str) -> Callable[[np.ndarray], np.ndarray]:
    """A fixed stabilizing linear feedback on the observation rows (numpy), in action units."""
    if env_id == "BAUVYaw-v0":
        base = gym.make(env_id).unwrapped
        sign = float(np.sign(base.nominal_model.sampled_data().gain))
        scale = sign / base.max_bias

        def law(obs: np.ndarray) -> np.ndarray:  # heading-pd's law: sign(k_p)[3 (r - psi) - 6 psidot]
            return np.clip(scale * (3.0 * (obs[:, 3] - obs[:, 2]) - 6.0 * obs[:, 1]), -1, 1)[:, None]

        return law

    def depth_law(obs: np.ndarray) -> np.ndarray:  # fin > 0 dives: push toward the depth command
        return np.clip(0.5 * (obs[:, 4] - obs[:, 2]) + 2.0 * obs[:, 3] - 0.5 * obs[:, 1], -1, 1)[:, None]

    return depth_law


def single_runner(env_id: str, actions: str, **kwargs: object) -> Callable[[], int]:
    """200 steps of ``gym.make(env_id, **kwargs)`` per call (random or feedback actions)."""
    env = gym.make(env_id, **kwargs)
    law = feedback_gain(env_id) if actions == "feedback" and env_id in ENV_IDS else None
    space = env.action_space  # random actions drawn beforehand: the env's cost, not the sampler's
    draws = np.random.default_rng(0).uniform(space.low, space.high, (200, *space.shape)).astype(space.dtype)
    obs, _ = env.reset(seed=0)
    state = {"obs": obs}

    def run() -> int:
        obs = state["obs"]
        for i in range(200):
            a = draws[i] if law is None else law(obs[None])[0].astype(np.float32)
            obs, _, term, trunc, _ = env.step(a)
            if term or trunc:
                obs, _ = env.reset()
        state["obs"] = obs
        return 200

    return run


def single_rate(env_id: str, actions: str, seconds: float, reference: Callable[[], int] | None = None) -> tuple:
    return best_rate(single_runner(env_id, actions), seconds, reference=reference)


def vector_runner(env_id: str, n: int, mode: str, actions: str, **kwargs: object) -> Callable[[], int]:
    """A few steps of ``n`` rows of ``gym.make_vec`` per call (random or feedback actions)."""
    venv = gym.make_vec(env_id, num_envs=n, vectorization_mode=mode, **kwargs)
    law = feedback_gain(env_id) if actions == "feedback" else None
    draws = np.random.default_rng(0).uniform(-1, 1, (8, n, 1)).astype(np.float32)
    obs, _ = venv.reset(seed=0)
    state = {"obs": obs}
    steps = max(5, 2000 // n) if mode == "vector_entry_point" else max(1, 200 // n)

    def run() -> int:
        obs = state["obs"]
        for i in range(steps):
            a = draws[i % 8] if law is None else law(obs).astype(np.float32)
            obs = venv.step(a)[0]
        state["obs"] = obs
        return steps * n

    return run


def vector_rate(
    env_id: str,
    n: int,
    mode: str,
    actions: str,
    seconds: float,
    reference: Callable[[], int] | None = None,
    **kwargs: object,
) -> tuple[float, float]:
    return best_rate(vector_runner(env_id, n, mode, actions, **kwargs), seconds, reference=reference)


# ----------------------------------------------------------------------------- 5. sensor stage
def bench_sensors(seconds: float) -> dict[tuple[str, str], float]:
    """Steps/s with the sensor stage on over steps/s without it, measured in turn (same run)."""
    ratios: dict[tuple[str, str], float] = {}
    print("\n## Sensor stage (noise on every measured field, measurement_delay=1) vs without, random actions\n")
    # The stage's own cost: the difference of the two per-row step times (ns per row and step).
    print(f"| {'env':<13} | {'how':<18} | {'with /s':>11} | {'without /s':>11} | {'ratio':>6} | {'stage ns/row':>12} |")
    print(f"|{'-' * 15}|{'-' * 20}|{'-' * 13}|{'-' * 13}|{'-' * 8}|{'-' * 14}|")
    for env_id, axes in SENSOR_AXES.items():
        try:
            gym.make(env_id, **axes)
        except (TypeError, ValueError) as err:
            print(f"| {env_id:<13} | not available: {err} |"[:200])
            continue
        pairs = {
            "single (gym.make)": (single_runner(env_id, "random", **axes), single_runner(env_id, "random")),
            "native N=1024": (
                vector_runner(env_id, 1024, "vector_entry_point", "random", **axes),
                vector_runner(env_id, 1024, "vector_entry_point", "random"),
            ),
        }
        for how, (with_axes, without) in pairs.items():
            r, ref = best_rate(with_axes, seconds, repeats=5, reference=without)
            ratios[(env_id, how)] = r / ref
            stage_ns = 1e9 * (1.0 / r - 1.0 / ref)  # r, ref: env steps (rows) per second
            print(f"| {env_id:<13} | {how:<18} | {r:11.4g} | {ref:11.4g} | {r / ref:6.2f} | {stage_ns:12.0f} |")
    return ratios


# ----------------------------------------------------------------------------- 1. env steps/s
def bench_envs(seconds: float, sizes: tuple[int, ...]) -> dict[tuple, float]:
    """Print the steps/s table; returns the ratio to Pendulum-v1 of every measured row."""
    ratios: dict[tuple, float] = {}
    rows: list[tuple[str, str, str, float, float]] = []
    pendulum = single_runner("Pendulum-v1", "random")
    pend, _ = best_rate(pendulum, seconds)
    rows.append(("Pendulum-v1", "single (gym.make)", "random", pend, pend))

    def measure(key: tuple, env_id: str, how: str, actions: str, rate: tuple[float, float]) -> None:
        rows.append((env_id, how, actions, *rate))
        ratios[key] = rate[0] / rate[1]

    for env_id in ENV_IDS:
        if env_id not in gym.registry:
            print(f"{env_id}: not registered, skipped")
            continue
        spec = gym.spec(env_id)
        for actions in ("random", "feedback"):
            r = single_rate(env_id, actions, seconds, pendulum)
            measure((env_id, "single", actions), env_id, "single (gym.make)", actions, r)
            for n in sizes:
                if n <= 64 or actions == "random":  # SyncVectorEnv of 1024: one action source is enough
                    r = vector_rate(env_id, n, "sync", actions, seconds, pendulum)
                    measure((env_id, "sync", n, actions), env_id, f"SyncVectorEnv N={n}", actions, r)
            if spec.vector_entry_point is None:
                rows.append((env_id, "native vector env", actions, math.nan, math.nan))
                continue
            for n in sizes:
                r = vector_rate(env_id, n, "vector_entry_point", actions, seconds, pendulum)
                measure((env_id, "native", n, actions), env_id, f"native N={n}", actions, r)
            n = max(sizes)
            options = [({"return_info": False}, "no info")]
            if env_id == "BAUVYaw-v0":  # without the position integral; return_info=False skips it too
                options = [({"track_position": False}, "no X/Y"), ({"return_info": False}, "no info (no X/Y)")]
            options.append(({"plant_uncertainty": 0.5}, "plant unc. 0.5"))  # a new true plant per episode
            for kwargs, label in options:
                r = vector_rate(env_id, n, "vector_entry_point", actions, seconds, pendulum, **kwargs)
                measure((env_id, label, n, actions), env_id, f"native N={n} {label}", actions, r)
    print(
        "\n## Env steps per second (CPU time; ratio = steps/s / Pendulum-v1 single env steps/s, "
        "Pendulum-v1 measured in turn with each row)\n"
    )
    print(f"| {'env':<13} | {'how':<30} | {'actions':<8} | {'steps/s':>11} | {'Pendulum/s':>10} | {'x Pendulum':>10} |")
    print(f"|{'-' * 15}|{'-' * 32}|{'-' * 10}|{'-' * 13}|{'-' * 12}|{'-' * 12}|")
    for env_id, how, actions, r, ref in rows:
        ratio = r / ref if math.isfinite(r) else math.nan
        shown = f"{r:11.4g}" if math.isfinite(r) else f"{'n/a':>11}"
        ref_shown = f"{ref:10.4g}" if math.isfinite(ref) else f"{'n/a':>10}"
        print(f"| {env_id:<13} | {how:<30} | {actions:<8} | {shown} | {ref_shown} | {ratio:10.1f} |")
    return ratios


# ----------------------------------------------------------------------------- 2. baselines
def policy_setting(name: str) -> tuple[str, dict, dict] | None:
    """``(env_id, env_kwargs, design)`` of the first thesis scenario that uses ``name``."""
    for sname in scenario_names():
        s = get_scenario(sname)
        if name in s.controllers:
            kwargs: dict = {"scenario": sname}
            if s.env_id == "BAUVYaw-v0":  # the output-feedback controllers need observation="output"
                try:
                    baselines.make(name, gym.make(s.env_id, **kwargs), **s.design)
                except ValueError:
                    kwargs["observation"] = "output"
            return s.env_id, kwargs, dict(s.design)
    return None


def bench_policies(seconds: float, batch: int) -> dict[str, tuple[float, float]]:
    out: dict[str, tuple[float, float]] = {}
    print(f"\n## Per-decision cost of the baselines (predict only; batched = per env in a batch of {batch})\n")
    print(f"| {'baseline':<18} | {'env (scenario)':<26} | {'single [us]':>11} | {'batched [us/env]':>16} |")
    print(f"|{'-' * 20}|{'-' * 28}|{'-' * 13}|{'-' * 18}|")
    for name in baselines.names():
        setting = policy_setting(name)
        env_id, env_kwargs, design = setting if setting else ("BAUVYaw-v0", {}, {})
        label = f"{env_id} ({env_kwargs.get('scenario', 'default')})"
        try:
            single, batched = _policy_costs(name, env_id, env_kwargs, design, seconds, batch)
        except Exception as err:  # reported, the benchmark goes on
            print(f"| {name:<18} | {label:<26} | failed: {type(err).__name__}: {str(err)[:60]} |")
            continue
        out[name] = (single, batched)
        print(f"| {name:<18} | {label:<26} | {single:11.2f} | {batched:16.3f} |")
    return out


def _policy_costs(
    name: str, env_id: str, env_kwargs: dict, design: dict, seconds: float, batch: int
) -> tuple[float, float]:
    env = gym.make(env_id, **env_kwargs)
    policy = baselines.make(name, env, **design)
    obs, _ = env.reset(seed=0)
    policy.reset()
    state = {"obs": obs, "t": 0.0, "n": 0}

    def run_single() -> int:
        obs = state["obs"]
        for _ in range(50):
            t0 = time.process_time()
            action, _ = policy.predict(obs)
            state["t"] += time.process_time() - t0
            obs, _, term, trunc, _ = env.step(action)
            if term or trunc:
                obs, _ = env.reset()
                policy.reset()
        state["obs"] = obs
        state["n"] += 50
        return 50

    best_single = _best_predict_time(run_single, state, seconds)

    venv = gym.make_vec(env_id, num_envs=batch, **env_kwargs)
    bpolicy = baselines.make(name, env, **design)
    obs, _ = venv.reset(seed=0)
    starts = np.ones(batch, dtype=bool)
    bstate = {"obs": obs, "starts": starts, "t": 0.0, "n": 0}

    def run_batched() -> int:
        obs, starts = bstate["obs"], bstate["starts"]
        for _ in range(5):
            t0 = time.process_time()
            actions, _ = bpolicy.predict(obs, episode_start=starts)
            bstate["t"] += time.process_time() - t0
            obs, _, term, trunc, _ = venv.step(actions)
            starts = term | trunc
        bstate["obs"], bstate["starts"] = obs, starts
        bstate["n"] += 5 * batch
        return 5 * batch

    best_batched = _best_predict_time(run_batched, bstate, seconds)
    venv.close()
    return best_single * 1e6, best_batched * 1e6


def _best_predict_time(run: Callable[[], int], state: dict, seconds: float, repeats: int = 3) -> float:
    """Smallest mean predict time per decision [s] over repeats of about ``seconds`` of loop time."""
    best = math.inf
    for _ in range(repeats):
        state["t"], state["n"] = 0.0, 0
        t0 = time.process_time()
        while time.process_time() - t0 < seconds:
            run()
        best = min(best, state["t"] / state["n"])
    return best


# ----------------------------------------------------------------------------- 3. PPO
def bench_ppo(n_envs: int, total: int) -> dict[str, float]:
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    from auv_envs.vector.sb3 import make_sb3_vec_env

    torch.set_num_threads(1)
    hyper = {"n_steps": 64, "batch_size": 1024, "n_epochs": 2, "device": "cpu", "seed": 0}
    out: dict[str, float] = {}
    print(
        f"\n## PPO training throughput (BAUVYaw-v0, {n_envs} envs, {total} env steps, "
        f"n_steps={hyper['n_steps']}, batch_size={hyper['batch_size']}, n_epochs={hyper['n_epochs']}, 1 torch thread)\n"
    )
    print(f"| {'vec env':<34} | {'env steps/s':>11} | {'ratio':>6} |")
    print(f"|{'-' * 36}|{'-' * 13}|{'-' * 8}|")
    makers = {
        "native + SB3 adapter (make_sb3_vec_env)": lambda: make_sb3_vec_env("BAUVYaw-v0", n_envs, seed=0),
        "DummyVecEnv (make_vec_env)": lambda: make_vec_env("BAUVYaw-v0", n_envs=n_envs, seed=0),
    }
    for label, make in makers.items():
        venv = make()
        model = PPO("MlpPolicy", venv, **hyper)
        model.learn(total_timesteps=n_envs * hyper["n_steps"])  # warm-up (first rollout, allocations)
        t0 = time.process_time()
        model.learn(total_timesteps=total, reset_num_timesteps=False)
        out[label] = total / (time.process_time() - t0)
        venv.close()
    ref = out["DummyVecEnv (make_vec_env)"]
    for label, r in out.items():
        print(f"| {label:<34} | {r:11.4g} | {r / ref:6.2f} |")
    return out


# ----------------------------------------------------------------------------- 4. evaluation
def bench_evaluation(quick: bool) -> float | None:
    if not (Path(__file__).resolve().parents[1] / "baselines" / "evaluate.py").exists():
        print("\n## Default evaluation run: baselines/evaluate.py not present, skipped")
        return None
    with tempfile.TemporaryDirectory() as out:
        cmd = [sys.executable, "-m", "baselines.evaluate", "--out", out, "--quiet"]
        if quick:
            cmd.append("--no-figures")
        t0 = time.perf_counter()
        res = subprocess.run(cmd, capture_output=True, text=True, check=False, env=CALLER_ENVIRONMENT)
        wall = time.perf_counter() - t0
    what = " ".join(cmd[1:3] + cmd[5:]).replace(out, "DIR")
    print(
        f"\n## Default evaluation run\n\n`python {what} --out DIR`: {wall:.1f} s wall time (exit code {res.returncode})"
    )
    if res.returncode != 0:
        print(res.stderr[-2000:])
    return wall


def goal_of(key: tuple) -> float | None:
    """The goal of a measured row ``key`` of :func:`bench_envs` (None: no goal)."""
    env_id, how, *rest = key
    actions = rest[-1]
    n = rest[0] if len(rest) == 2 else None
    if how == "single":
        return GOALS.get((env_id, "single", actions))
    if how == "sync" or n != max(SIZES):
        return None
    return GOALS.get((env_id, how, actions), DEFAULT_NATIVE_GOALS.get(env_id))


def print_goals(ratios: dict[tuple, float]) -> None:
    """One line per row with a goal: measured ratio, goal, met or not (and the goals not measured)."""
    print("\n## Goals\n")
    seen = set()
    for key, ratio in ratios.items():
        goal = goal_of(key)
        if goal is None:
            continue
        env_id, how, *rest = key
        seen.add((env_id, how, rest[-1]))
        label = "defaults" if how == "native" else how
        what = "single env (gym.make)" if how == "single" else f"native N={rest[0]} ({label})"
        verdict = "met" if ratio >= goal else "NOT met"
        print(f"- {env_id} {what}, {rest[-1]} actions >= {goal:g}x Pendulum-v1: {ratio:.1f}x, {verdict}")
    for key, goal in GOALS.items():
        if key not in seen:
            print(f"- {key[0]} {key[1]}, {key[2]} actions >= {goal:g}x Pendulum-v1: not measured")


# ----------------------------------------------------------------------------- main
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="shorter timings and PPO runs (~1 minute)")
    parser.add_argument("--skip-eval", action="store_true", help="leave out the evaluation run")
    parser.add_argument("--envs-only", action="store_true", help="only the env steps/s table and its goals")
    parser.add_argument("--sensors-only", action="store_true", help="only table 5 (the sensor stage's cost)")
    args = parser.parse_args(argv)
    t_start = time.perf_counter()
    seconds = 0.12 if args.quick else 0.3
    if args.sensors_only:
        _sensor_goals(bench_sensors(seconds))
        return 0
    ratios = bench_envs(seconds, SIZES)
    if args.envs_only:
        print_goals(ratios)
        return 0
    costs = bench_policies(0.1 if args.quick else 0.3, 1024)
    ppo = bench_ppo(64, 64 * 64 * (2 if args.quick else 4))
    wall = None if args.skip_eval else bench_evaluation(args.quick)

    print_goals(ratios)
    for name, (_, batched) in costs.items():
        if name.startswith("mrac"):
            verdict = "met" if batched <= MRAC_GOAL_US else "NOT met"
            print(f"- batched {name} <= {MRAC_GOAL_US:g} us per env: {batched:.3f} us, {verdict}")
    if ppo:
        native, dummy = ppo.values()
        print(f"- PPO with the native vector env: {native / dummy:.2f}x DummyVecEnv's env steps/s")
    if wall is not None:
        print(f"- default evaluation run: {wall:.1f} s")
    _sensor_goals(bench_sensors(seconds))
    print(f"\n(total benchmark time {time.perf_counter() - t_start:.0f} s wall)")
    return 0


def _sensor_goals(ratios: dict[tuple[str, str], float]) -> None:
    for (env_id, how), r in ratios.items():
        verdict = "met" if r >= SENSOR_GOAL else "NOT met"
        print(f"- {env_id} {how} with sensor noise and delay >= {SENSOR_GOAL:g}x without: {r:.2f}x, {verdict}")


if __name__ == "__main__":
    raise SystemExit(main())
