"""Direct MRAC (ch. 4, 5) on +-50 % plants: what the robust modifications do and why plants are lost.

Runs ``mrac-state`` (ch4-A1, ch4-A3) and ``mrac-output`` (ch5-A1, ch5-A2, ch5-A7) on the true plants
of ``plant_uncertainty=0.5``, seeds 100-119 (the plants ``python -m baselines.evaluate
--plant-uncertainty 0.5 --seed 100`` draws), and prints

1. per case: how many true plants are minimum phase, how many of those complete with each
   ``modification``, and the RMS-error ratio modified / unmodified on the episodes both complete;
2. the same completions for other starts of the unmodified law: ``theta(0) = s theta*`` of the
   nominal model for several ``s`` (the thesis cases use s = 1 - 0.5 = 0.5, ch5-A1 0.75), the
   thesis start with the adaptation gain near its stability bound (``gain_fraction`` 0.9), and
   ``theta(0) = theta*`` of the TRUE plant (the controller designed on an env whose nominal
   model is the true plant), with the thesis's adaptation and with adaptation off;
3. whether ONE initial estimate can do: each minimum-phase plant's theta*_true as the start
   (thesis gains) on every minimum-phase plant of the case; the best such start;
4. the lost minimum-phase episodes of the thesis setting: when and why they end, the bias
   saturation before, how far the estimates moved and how far they would have to move.

Run: ``PYTHONPATH=. python benchmarks/mrac_uncertainty_study.py`` (about 5 min on one core).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

import auv_envs  # noqa: F401  (registers the environments)
import baselines
from auv_envs.scenarios import get_scenario
from auv_envs.tasks.bauv_yaw import MAX_SWAY_SPEED, MAX_YAW_RATE
from auv_envs.units import DEG
from baselines.evaluation.metrics import tracking_metrics
from baselines.evaluation.rollout import rollout

CASES = {
    "ch4-A1": "mrac-state",
    "ch4-A3": "mrac-state",
    "ch5-A1": "mrac-output",
    "ch5-A2": "mrac-output",
    "ch5-A7": "mrac-output",
}
SEEDS = range(100, 120)
UNCERTAINTY = 0.5
MODIFICATIONS = ("none", "sigma", "projection")
SCALES = (0.5, 2.0 / 3.0, 1.0, 1.5)  # theta(0) = s theta*_nominal, i.e. u = 1 - s
FAST = 0.9  # gain_fraction c near its bound 1 of Gamma = c (2 / k_p°) I (4.25): the fastest stable gradient
OFF = {"gain_fraction": 1e-12, "rho_gain": 1e-12}  # adaptation off (both gains must be > 0)


@dataclass
class Episode:
    status: str
    end: float  # s
    reason: str  # which bound ended it
    rms: float  # rad
    saturated: float  # fraction of steps with |beta| at max_bias
    first_saturation: float  # s (nan: never)
    moved: float  # |theta(end) - theta(0)| / |theta(0)|
    needed: float  # |theta*_true - theta(0)| / |theta(0)|


def make_env(case: str, observation: str, **kwargs: Any) -> gym.Env:
    return gym.make("BAUVYaw-v0", scenario=case, observation=observation, disable_env_checker=True, **kwargs)


def true_plant(case: str, seed: int) -> Any:
    """The true plant (a ``BAUVYawModel``) the env draws for ``seed``."""
    env = make_env(case, "state", plant_uncertainty=UNCERTAINTY)
    env.reset(seed=seed)
    return env.unwrapped.true_model


def ending(trace: Any) -> str:
    if trace.status == "ok":
        return ""
    last = {key: float(trace.signals[key][-1]) for key in ("error", "v", "yaw_rate")}
    reasons = [
        label
        for label, value, bound in (
            ("heading error", last["error"], 90 * DEG),
            ("sway speed", last["v"], MAX_SWAY_SPEED),
            ("yaw rate", last["yaw_rate"], MAX_YAW_RATE),
        )
        if not abs(value) <= bound
    ]
    return "+".join(reasons) or trace.reason


def episode(case: str, seed: int, design: dict[str, Any], plant: Any, clairvoyant: bool = False) -> Episode:
    """One episode on the true plant ``plant``; ``clairvoyant``: the controller's nominal model IS
    the true plant (so theta* and k_p are the true plant's)."""
    name = CASES[case]
    observation = "output" if name == "mrac-output" else "state"
    if clairvoyant:
        env = make_env(case, observation, parameters=plant.params)
    else:
        env = make_env(case, observation, plant_uncertainty=UNCERTAINTY)
    policy = baselines.make(name, env, record_history=True, **design)
    trace = rollout(env, policy, seed=seed)
    if not clairvoyant:
        assert env.unwrapped.true_model.params == plant.params
    true_policy = baselines.make(name, make_env(case, observation, parameters=plant.params))
    history = policy.history
    theta = history["theta"][:, 0]
    saturated = np.asarray(trace.signal("saturated")[1:], dtype=bool)
    t = trace.t[1:]
    norm0 = float(np.linalg.norm(theta[0]))
    return Episode(
        status=trace.status,
        end=float(trace.t[-1]),
        reason=ending(trace),
        rms=float(tracking_metrics(trace)["rms_error"]),
        saturated=float(saturated.mean()),
        first_saturation=float(t[saturated][0]) if saturated.any() else math.nan,
        moved=float(np.linalg.norm(theta[-1] - theta[0])) / norm0,
        needed=float(np.linalg.norm(true_policy.theta_star - theta[0])) / norm0,
    )


def matching_demand(case: str, plant: Any) -> float:
    """Peak |beta| [rad] the true plant's model-matching state feedback (4.10)-(4.16) needs, without
    the bias limit, to make psi follow W_m = 1/z exactly: the linear loop of (4.6) and (4.18)
    from the env's initial state, with the case's command r(k)."""
    env = make_env(case, "state", parameters=plant.params)
    policy = baselines.make("mrac-state", env)  # theta* of the true plant (it is the env's nominal)
    sd = plant.sampled_data()
    x = env.reset(seed=0)[0][:3].astype(float)
    command = rollout(env, policy, seed=0).signals["command"]
    peak = 0.0
    for r in command[:-1]:
        beta = float(policy.theta_star @ np.array([*x, r, 1.0]))
        peak = max(peak, abs(beta))
        x = sd.Ad @ x + sd.Bd * beta + sd.du
    return peak


def best_common_start(case: str, plants: dict[int, Any], mp: list[int]) -> str:
    """The ideal parameters of which minimum-phase plant, used as theta(0) with the thesis gains on
    every minimum-phase plant, complete the most; ``"k/n (theta* of seed j; lost ...)"``."""
    name = CASES[case]
    observation = "output" if name == "mrac-output" else "state"
    best: tuple[int, int, list[int]] = (-1, -1, [])
    for j in mp:
        policy = baselines.make(name, make_env(case, observation, parameters=plants[j].params))
        lost = [
            i
            for i in mp
            if rollout(make_env(case, observation, plant_uncertainty=UNCERTAINTY), policy, seed=i).status != "ok"
        ]
        if len(mp) - len(lost) > best[0]:
            best = (len(mp) - len(lost), j, lost)
    return f"{best[0]}/{len(mp)} (theta*_true of seed {best[1]}; lost {', '.join(map(str, best[2])) or '-'})"


def fraction(runs: dict[int, Episode], seeds: list[int]) -> str:
    return f"{sum(runs[s].status == 'ok' for s in seeds)}/{len(seeds)}"


def rms_ratio(runs: dict[int, Episode], base: dict[int, Episode], seeds: list[int]) -> str:
    both = [s for s in seeds if runs[s].status == "ok" and base[s].status == "ok"]
    if not both:
        return "-"
    mean = np.mean([runs[s].rms for s in both]) / np.mean([base[s].rms for s in both])
    worst = max(runs[s].rms / base[s].rms for s in both)
    return f"{mean:.2f} (max {worst:.2f}, n={len(both)})"


def main() -> None:
    lost_rows = []
    print("| case | controller | min. phase | none | sigma | projection | RMS sigma/none | RMS projection/none |")
    print("|---|---|---|---|---|---|---|---|")
    starts: dict[str, dict[str, str]] = {}
    common: dict[str, str] = {}
    for case, name in CASES.items():
        thesis = dict(get_scenario(case).design)
        plants = {seed: true_plant(case, seed) for seed in SEEDS}
        gain = {
            s: p.sampled_data().gain / make_env(case, "state").unwrapped.nominal_model.sampled_data().gain
            for s, p in plants.items()
        }
        mp = [s for s in SEEDS if plants[s].sampled_data().is_minimum_phase]
        runs = {m: {s: episode(case, s, {**thesis, "modification": m}, plants[s]) for s in mp} for m in MODIFICATIONS}
        print(
            f"| {case} | {name} | {len(mp)}/{len(SEEDS)} | "
            + " | ".join(fraction(runs[m], mp) for m in MODIFICATIONS)
            + f" | {rms_ratio(runs['sigma'], runs['none'], mp)} | {rms_ratio(runs['projection'], runs['none'], mp)} |",
            flush=True,
        )
        row = {}
        for scale in SCALES:
            if math.isclose(1.0 - scale, thesis["initial_estimate_error"]):
                row[f"{scale:.2f}"] = fraction(runs["none"], mp)
            else:
                design = {"initial_estimate_error": 1.0 - scale}
                row[f"{scale:.2f}"] = fraction({s: episode(case, s, design, plants[s]) for s in mp}, mp)
        fast = {**thesis, "gain_fraction": FAST}
        row[f"c = {FAST}"] = fraction({s: episode(case, s, fast, plants[s]) for s in mp}, mp)
        clair = {s: episode(case, s, {}, plants[s], clairvoyant=True) for s in mp}
        fixed = {s: episode(case, s, OFF, plants[s], clairvoyant=True) for s in mp}
        row["true"] = fraction(clair, mp)
        row["true, fixed"] = fraction(fixed, mp)
        lost = [s for s in mp if fixed[s].status != "ok"]
        if name == "mrac-state":  # the ideal controller's bias demand: lost plants vs the largest kept one
            demand = {s: matching_demand(case, plants[s]) / DEG for s in mp}
            kept = max(demand[s] for s in mp if s not in lost)
            row["lost (true, fixed)"] = (
                ", ".join(f"{s} (kp {gain[s]:.2f}x, needs {demand[s]:.0f} deg)" for s in lost)
                + f"; completed ones need <= {kept:.0f} deg"
            )
        else:
            row["lost (true, fixed)"] = ", ".join(str(s) for s in lost) or "-"
        starts[case] = row
        common[case] = best_common_start(case, plants, mp)
        for s in mp:
            e = runs["none"][s]
            if e.status != "ok":
                pole = float(np.max(np.abs(plants[s].sampled_data().poles)))
                lost_rows.append(
                    f"| {case} | {s} | {gain[s]:.2f} | {pole:.3f} | {e.end:.1f} | {e.reason} | "
                    f"{e.first_saturation:.2f} | {e.saturated:.2f} | {e.moved:.1e} | {e.needed:.2f} |"
                )
    print("\nUnmodified law, minimum-phase plants completed: theta(0) = s theta*_nominal (thesis gains);")
    print("the thesis theta(0) with gain_fraction c; theta(0) = theta*_true with the thesis gains / adaptation off:")
    keys = list(next(iter(starts.values())))
    print("| case | " + " | ".join(f"s = {k}" if k[0].isdigit() else k for k in keys) + " |")
    print("|---" * (len(keys) + 1) + "|")
    for case, row in starts.items():
        print(f"| {case} | " + " | ".join(row[k] for k in keys) + " |")
    print("\nOne start for all minimum-phase plants (thesis gains), the best of their theta*_true:")
    for case, text in common.items():
        print(f"* {case}: {text}")
    print("\nLost minimum-phase episodes, thesis setting, modification none:")
    print(
        "| case | seed | k_p / nominal | open-loop pole | end [s] | bound | first saturation [s] "
        "| saturated steps | |theta moved| / |theta(0)| | |theta*_true - theta(0)| / |theta(0)| |"
    )
    print("|---" * 10 + "|")
    print("\n".join(lost_rows))


if __name__ == "__main__":
    main()
