"""Robust modifications of the adaptive laws: "none" is the thesis's law, sigma leakage, projection."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import auv_envs  # noqa: F401  (registers the environments)
import baselines
from auv_envs.scenarios import get_scenario
from auv_envs.settings import SettingError
from auv_envs.units import DEG
from baselines.adaptive_common import mrac_gradient_step, rowdot
from baselines.evaluation.metrics import tracking_metrics
from baselines.evaluation.rollout import rollout

CASES = (
    ("mrac-state", "ch4-A1", "state"),
    ("mrac-output", "ch5-A2", "output"),
    ("indirect-adaptive", "ch6-A1", "output"),
)


def make_env(scenario: str, observation: str, **kwargs) -> gym.Env:
    return gym.make("BAUVYaw-v0", scenario=scenario, observation=observation, **kwargs)


@pytest.mark.parametrize(("name", "scenario", "observation"), CASES)
def test_none_is_the_default_and_gives_the_same_actions_bit_for_bit(name: str, scenario: str, observation: str) -> None:
    env_a, env_b = make_env(scenario, observation), make_env(scenario, observation)
    design = get_scenario(scenario).design
    a = baselines.make(name, env_a, **design)
    b = baselines.make(name, env_b, modification="none", **design)
    assert a.design.modification == "none"
    obs_a, obs_b = env_a.reset(seed=0)[0], env_b.reset(seed=0)[0]
    for _ in range(200):
        act_a, act_b = a.predict(obs_a)[0], b.predict(obs_b)[0]
        assert act_a.tobytes() == act_b.tobytes()
        obs_a, obs_b = env_a.step(act_a)[0], env_b.step(act_b)[0]


def test_mrac_state_without_modification_is_the_normalized_gradient_law() -> None:
    # An independent loop of (4.18)-(4.25) with the public gradient step: same actions bit for bit.
    env = make_env("ch4-A1", "state")
    policy = baselines.make("mrac-state", env, initial_estimate_error=0.5)
    theta, rho = 0.5 * policy.theta_star[None], np.array([0.5 * policy.rho_star])
    w_prev, beta_prev = np.zeros((1, 5)), np.zeros(1)
    obs = env.reset(seed=0)[0]
    for _ in range(200):
        rows = np.asarray(obs, dtype=float)[None]
        error = rows[:, 2] - rows[:, 4]
        theta_next, rho_next, _, _ = mrac_gradient_step(
            theta, rho, w_prev, beta_prev, error, policy.sign_kp, policy.gain, policy.rho_gain
        )
        w = np.concatenate([rows[:, :4], [[1.0]]], axis=1)
        beta = rowdot(theta, w)
        action = policy.predict(obs)[0]
        expected = np.float32(np.clip(beta[0] / policy.max_bias, -1.0, 1.0))
        assert action[0] == expected
        theta, rho, w_prev = theta_next, rho_next, w
        beta_prev = np.clip(beta, -policy.max_bias, policy.max_bias)
        obs = env.step(action)[0]


@pytest.mark.parametrize(("name", "scenario", "observation"), CASES)
def test_sigma_leaks_towards_the_nominal_ideal_parameters(name: str, scenario: str, observation: str) -> None:
    env = make_env(scenario, observation)
    obs = env.reset(seed=0)[0]
    plain = baselines.make(name, env, initial_estimate_error=0.3)
    leaky = baselines.make(name, env, initial_estimate_error=0.3, modification="sigma", leakage_time=4.0)
    plain.predict(obs)
    leaky.predict(obs)
    sigma = env.unwrapped.T / 4.0
    theta0 = 0.7 * plain.theta_star
    difference = leaky.internal_state["theta"][0] - plain.internal_state["theta"][0]
    np.testing.assert_allclose(difference, -sigma * (theta0 - plain.theta_star), rtol=1e-9, atol=1e-15)


@pytest.mark.parametrize(("name", "scenario", "observation"), CASES)
def test_projection_keeps_the_estimates_in_the_documented_ball(name: str, scenario: str, observation: str) -> None:
    env = make_env(scenario, observation, plant_factors={"f_b": 0.6, "m_b": 1.4})
    # theta(0) = 0.5 theta* lies outside the ball of radius 0.1/0.9 |theta*|: the first update projects it.
    policy = baselines.make(
        name, env, initial_estimate_error=0.5, modification="projection", parameter_bound=0.1, record_history=True
    )
    rollout(env, policy, seed=0, max_steps=200)
    theta = policy.history["theta"][1:, 0]  # theta(1), ...: after the first projected update
    radius = 0.1 / 0.9 * np.linalg.norm(policy.theta_star)
    distances = np.linalg.norm(theta - policy.theta_star, axis=1)
    assert np.all(distances <= radius * (1 + 1e-12))
    assert distances[0] == pytest.approx(radius, rel=1e-9)  # projected onto the boundary


def test_sigma_removes_the_late_bias_burst_of_the_indirect_servoregulator_on_ch6_a3() -> None:
    results = {}
    for modification in ("none", "sigma"):
        env = make_env("ch6-A3", "output")
        design = {**get_scenario("ch6-A3").design, "modification": modification}
        trace = rollout(env, baselines.make("indirect-adaptive", env, **design), seed=0)
        late = np.abs(trace.signal("control")[trace.t > 20.0])
        results[modification] = (trace.status, float(np.max(late)), tracking_metrics(trace)["rms_error"])
    assert results["sigma"][0] == "ok"
    assert results["none"][1] > 30 * DEG  # the burst this modification is for
    assert results["sigma"][1] <= 10 * DEG
    assert results["sigma"][2] <= 1.5 * results["none"][2]


def test_bad_modification_keywords_name_the_field() -> None:
    env = make_env("ch4-A1", "state")
    with pytest.raises(SettingError, match="modification"):
        baselines.make("mrac-state", env, modification="e-mod")
    with pytest.raises(SettingError, match="leakage_time"):
        baselines.make("mrac-state", env, leakage_time=0.0)
    with pytest.raises(SettingError, match="parameter_bound"):
        baselines.make("indirect-adaptive", make_env("ch6-A1", "output"), parameter_bound=1.0)


def low_gain_plant() -> object:
    """The true plant of ch4-A1 under plant_uncertainty=0.5, seed 106: minimum phase, open-loop
    unstable, high-frequency gain about 0.31 of the nominal one (docs/baselines.md)."""
    env = make_env("ch4-A1", "state", plant_uncertainty=0.5)
    env.reset(seed=106)
    return env.unwrapped.true_model


def test_the_gradient_law_barely_moves_before_a_low_gain_plant_is_lost() -> None:
    # The diagnosis of the lost +-50 % plants: the episode ends at the heading-error bound within
    # seconds while theta moved by a fraction of a percent, far less than the way to theta*_true.
    plant = low_gain_plant()
    sd = plant.sampled_data()
    assert sd.is_minimum_phase and np.max(np.abs(sd.poles)) > 1.0
    env = make_env("ch4-A1", "state", plant_uncertainty=0.5)
    policy = baselines.make("mrac-state", env, record_history=True, **get_scenario("ch4-A1").design)
    trace = rollout(env, policy, seed=106)
    assert env.unwrapped.true_model.params == plant.params
    assert trace.status == "terminated" and trace.t[-1] < 10.0
    assert abs(trace.signal("error")[-1]) > env.unwrapped.config.max_heading_error
    theta = policy.history["theta"][:, 0]
    ideal = baselines.make("mrac-state", make_env("ch4-A1", "state", parameters=plant.params)).theta_star
    moved = np.linalg.norm(theta[-1] - theta[0]) / np.linalg.norm(theta[0])
    needed = np.linalg.norm(ideal - theta[0]) / np.linalg.norm(theta[0])
    assert moved < 0.01 < 1.0 < needed


def test_the_true_plants_matching_controller_needs_more_bias_than_the_fins_give() -> None:
    # A bound no update law can beat: theta = theta*_true (the controller designed on an env whose
    # nominal model is the true plant) makes psi(k+1) = r(k) exactly in the unconstrained linear
    # loop (4.6), (4.18), but only with several times max_bias; with the fins' limit and no
    # adaptation the episode is lost.
    plant = low_gain_plant()
    env = make_env("ch4-A1", "state", parameters=plant.params)
    ideal = baselines.make("mrac-state", env, gain_fraction=1e-12, rho_gain=1e-12)
    trace = rollout(env, ideal, seed=0)
    assert trace.status == "terminated"
    sd = plant.sampled_data()
    x = np.zeros(3)
    psi, beta = [], []
    for r in trace.signals["command"][:-1]:
        beta.append(float(ideal.theta_star @ np.array([*x, r, 1.0])))
        x = sd.Ad @ x + sd.Bd * beta[-1] + sd.du
        psi.append(x[2])
    np.testing.assert_allclose(psi, trace.signals["command"][:-1], atol=1e-9)
    assert np.max(np.abs(beta)) > 4 * env.unwrapped.max_bias
