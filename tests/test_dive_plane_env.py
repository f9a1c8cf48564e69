"""DivePlane-v0: spaces, checkers, dynamics against the model, reward/termination rules, scenarios."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import auv_envs  # noqa: F401  (registers the environments)
from auv_envs.envs.dive_plane import DivePlaneEnv
from auv_envs.models.remus import (
    RemusDivePlaneModel,
    dynamics_coefficients,
    perturb_parameters,
    remus_parameters,
    rk4_step,
)
from auv_envs.references import SetPoint
from auv_envs.scenarios import get_scenario, scenario_names
from auv_envs.settings import SettingError
from auv_envs.tasks.dive_plane import DEFAULT_MAX_EPISODE_STEPS, OBSERVATION_FIELDS, DivePlaneConfig, DivePlaneTask
from auv_envs.units import DEG
from auv_envs.vector import DivePlaneVectorEnv


def rollout(env: DivePlaneEnv, actions: list[float], seed: int = 0) -> tuple[np.ndarray, list[dict], list[float]]:
    obs, info = env.reset(seed=seed)
    observations, infos, rewards = [obs], [info], []
    for a in actions:
        obs, r, terminated, truncated, info = env.step(np.array([a], dtype=np.float32))
        observations.append(obs)
        infos.append(info)
        rewards.append(r)
        if terminated or truncated:
            break
    return np.array(observations), infos, rewards


@pytest.mark.parametrize("kwargs", [{}, {"scenario": "ch3-random"}, {"scenario": "ch3-A5", "render_mode": "rgb_array"}])
def test_gymnasium_and_sb3_env_checkers_pass_without_warnings(kwargs):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(gym.make("DivePlane-v0", **kwargs).unwrapped)
        sb3_check_env(gym.make("DivePlane-v0", **kwargs).unwrapped)


def test_gym_make_wrappers_and_generic_attributes():
    env = gym.make("DivePlane-v0", scenario="ch3-A2")
    base = env.unwrapped
    assert isinstance(base, DivePlaneEnv)
    assert base.T == 0.05 and base.n_steps == 1200 and base.scenario.name == "ch3-A2"
    assert base.control_limit == pytest.approx(20 * DEG)
    assert isinstance(base.nominal_model, RemusDivePlaneModel)
    assert base.observation_fields == OBSERVATION_FIELDS == ("w", "q", "z", "theta", "z_ref", "U")
    _, info = env.reset(seed=0)
    assert set(base.signal_names.values()) <= set(info)
    # The env truncates itself at its own horizon (any duration); the spec reports that horizon.
    assert env.spec.max_episode_steps == base.n_steps and gym.spec("DivePlane-v0").max_episode_steps is None


@pytest.mark.parametrize("kwargs", [{}, {"scenario": "ch3-A1"}, {"duration": 2.0}])
def test_spec_max_episode_steps_is_the_horizon_and_time_aware_observation_works(kwargs):
    env = gym.wrappers.TimeAwareObservation(gym.make("DivePlane-v0", **kwargs))
    n_steps = env.unwrapped.n_steps
    assert env.spec.max_episode_steps == n_steps == round(kwargs.get("duration", 60.0) / env.unwrapped.T)
    assert DEFAULT_MAX_EPISODE_STEPS == DivePlaneEnv().n_steps == 1200
    obs, _ = env.reset(seed=0)
    assert obs.shape == (7,) and obs[-1] == 0
    k, done = 0, False
    while not done:
        obs, _, terminated, truncated, _ = env.step(np.zeros(1, dtype=np.float32))
        k += 1
        done = terminated or truncated
        if k == 3 and n_steps > 100:
            break
    assert obs[-1] == k and (k == 3 or (truncated and k == n_steps))


def bang_bang_and_random_actions(n_steps: int, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    random = rng.uniform(-1.0, 1.0, (n_steps, n, 1))
    period = rng.integers(5, 60, size=n)  # full fin, switching every `period` steps, per row
    bang = np.where((np.arange(n_steps)[:, None] // period) % 2 == 0, 1.0, -1.0)[:, :, None]
    return np.where(np.arange(n)[None, :, None] % 2 == 0, bang, random).astype(np.float32)


def test_every_observation_lies_in_the_space_also_at_runaway_terminations():
    kwargs = {"plant_uncertainty": 0.5, "speed": (0.5, 20.0), "max_fin_angle": math.pi / 2, "duration": 20.0}
    space = DivePlaneEnv(**kwargs).observation_space
    venv = DivePlaneVectorEnv(64, autoreset_mode="SameStep", **kwargs)
    obs, _ = venv.reset(seed=1)
    terminal = 0
    for a in bang_bang_and_random_actions(800, 64, seed=2):
        obs, _, terminated, truncated, info = venv.step(a)
        assert all(space.contains(o) for o in obs)
        for i in np.flatnonzero(terminated | truncated):
            assert space.contains(info["final_obs"][i])
        terminal += int(terminated.sum())
    assert terminal > 50  # many episodes end at the bounds (or beyond: the terminal state is clipped)
    env = DivePlaneEnv(**kwargs)
    actions = bang_bang_and_random_actions(3000, 2, seed=3)
    for row in range(2):
        obs, _ = env.reset(seed=row)
        for a in actions[:, row]:
            obs, _, terminated, truncated, _ = env.step(a)
            assert space.contains(obs), obs
            if terminated or truncated:
                obs, _ = env.reset()


def test_step_equals_the_model_integrated_with_the_held_fin_angle():
    env = DivePlaneEnv(depth=1.0, speed=1.54, plant_perturbation=-0.25, dt=0.1)
    assert env.substeps == 5
    actions = [0.3, -0.5, 1.0, 0.2, -1.0, 0.0]
    obs, infos, _ = rollout(env, actions)
    true = perturb_parameters(remus_parameters("prestero2001", U=1.54), perturbation=-0.25)
    c = dynamics_coefficients(true)
    x = np.zeros(4)
    for k, a in enumerate(actions):
        a = float(np.float32(a))  # the action reaches the env as float32
        x = rk4_step(x, a * 20 * DEG, 0.1, c, substeps=5)
        assert infos[k + 1]["z"] == pytest.approx(x[2], abs=1e-14)
        np.testing.assert_allclose([infos[k + 1][n] for n in ("w", "q", "z", "theta")], x, atol=1e-14)
        np.testing.assert_allclose(obs[k + 1][:4], x.astype(np.float32))
        assert infos[k + 1]["fin_angle"] == pytest.approx(a * 20 * DEG)
        assert infos[k + 1]["fin_angle_deg"] == pytest.approx(a * 20)
        assert infos[k + 1]["fin_saturated"] == (abs(a) >= 1.0)
    assert obs[-1][4] == pytest.approx(1.0) and obs[-1][5] == pytest.approx(1.54)
    # The nominal model is unperturbed; the true one is not exposed through it.
    assert env.nominal_model.params == remus_parameters("prestero2001", U=1.54)


def test_default_parameters_are_the_set_that_reproduces_the_thesis():
    # Appendix I's Z_uudelta = -6.15 is a misprint (it equals M_uudelta); Prestero's -9.64 is the default,
    # for the env and for every chapter-3 scenario; the misprinted set stays available by name.
    for env in (DivePlaneEnv(), DivePlaneEnv(scenario="ch3-A1"), DivePlaneVectorEnv(2, scenario="ch3-A4")):
        assert env.nominal_model.params == remus_parameters("prestero2001").replace(U=env.nominal_model.U)
        assert env.nominal_model.params.Z_uudelta == -9.64
    printed = DivePlaneEnv(parameter_set="thesis")
    assert printed.nominal_model.params.Z_uudelta == printed.nominal_model.params.M_uudelta == -6.15


def test_reward_is_documented_formula_and_order_one():
    env = DivePlaneEnv(depth=1.5, dt=0.05, duration=2.0)
    _, infos, rewards = rollout(env, [0.5] * 3)
    for info, r in zip(infos[1:], rewards, strict=True):
        assert r == pytest.approx(-((info["z"] - 1.5) ** 2 + 0.1 * 0.25))
        assert -3.0 < r < 0.0


def test_termination_charges_the_remaining_steps_at_the_bound_cost():
    # Full nose-up fin drives the pitch past a small bound quickly.
    env = DivePlaneEnv(depth=0.0, max_pitch=5 * DEG, duration=20.0)
    env.reset(seed=0)
    total, k = 0.0, 0
    while True:
        _, r, terminated, truncated, info = env.step(np.array([-1.0], dtype=np.float32))
        total += r
        k += 1
        if terminated or truncated:
            break
    assert terminated and not truncated and abs(info["theta"]) > 5 * DEG
    bound = (env.max_depth_error / env.depth_error_scale) ** 2 + env.fin_weight
    assert r <= -bound * (env.n_steps - k)
    # Ending early never pays: even the perfect zero-cost policy (cost 0 per step) beats it,
    # and any run that lasts collects at least -bound per step.
    assert total < -bound * (env.n_steps - k)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(1, dtype=np.float32))


def test_truncation_at_duration_without_timelimit():
    env = DivePlaneEnv(depth=0.0, duration=1.0, dt=0.1)
    env.reset(seed=0)
    flags = [env.step(np.zeros(1, dtype=np.float32))[2:4] for _ in range(10)]
    assert flags[-1] == (False, True) and all(f == (False, False) for f in flags[:-1])


def test_bad_actions_raise_and_leave_the_state_untouched():
    env, twin = DivePlaneEnv(depth=1.0), DivePlaneEnv(depth=1.0)
    for e in (env, twin):
        e.reset(seed=0)
        e.step(np.array([0.4], dtype=np.float32))
    for bad in (np.array([np.nan]), np.array([np.inf]), np.zeros(2), np.zeros((1, 1, 2)), "x", None):
        with pytest.raises(ValueError, match="action"):
            env.step(bad)
    a = np.array([-0.3], dtype=np.float32)
    obs, r, _, _, info = env.step(a)
    obs2, r2, _, _, info2 = twin.step(a)
    np.testing.assert_array_equal(obs, obs2)
    assert r == r2 and info == info2
    _, _, _, _, info = env.step(np.array([3.0], dtype=np.float32))  # finite, out of range: clipped
    assert info["fin_saturated"] and info["fin_angle"] == pytest.approx(20 * DEG)


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"dt": 0.0}, ValueError, "dt"),
        ({"max_fin_angle": 2.0}, ValueError, "max_fin_angle"),
        ({"speed": -1.0}, ValueError, "speed"),
        ({"speed": (2.0, 1.0)}, ValueError, "speed"),
        ({"depth": "deep"}, ValueError, "depth"),
        ({"depth": float("nan")}, ValueError, "depth"),
        ({"parameter_set": "remus100"}, ValueError, "parameter_set"),
        ({"plant_perturbation": 0.25, "plant_uncertainty": 0.1}, ValueError, "at most one"),
        ({"plant_factors": {"mass": 1.1}}, ValueError, "plant_factors: unknown plant factor"),
        ({"plant_factors": {1: 1.1, "mass": 1.1}}, ValueError, "plant_factors: unknown plant factor"),
        ({"depth": {"": 1.0}}, ValueError, "depth: a command dict needs a 'kind'"),
        ({"depth": {"kind": ["setpoint"]}}, ValueError, "depth: unknown command kind"),
        ({"depth": {"kind": "setpoint", "target": 1.0, "rate": 0.5, 3: 1}}, ValueError, r"depth: unknown .*\['3'\]"),
        ({"plant_uncertainty": 1.0}, ValueError, "plant_uncertainty"),
        ({"initial_state": (0, 0, 0)}, ValueError, "initial_state"),
        ({"scenario": "ch4-A1"}, ValueError, "unknown scenario"),
        ({"render_mode": "human"}, ValueError, "render_mode"),
        ({"duration": 0.01}, ValueError, "duration"),
        ({"fin_limit": 0.3}, TypeError, "valid"),
        # type, finiteness and a sane range for every keyword, the field named
        ({"integration_step": 1e-7}, SettingError, "integration_step"),  # 500 000 RK4 substeps per step
        ({"dt": 10.0, "integration_step": 1e-3}, SettingError, "at most 1000 RK4 substeps"),
        ({"duration": 1e9}, SettingError, "duration"),
        ({"duration": "10"}, SettingError, r"duration .*\(str\)"),
        ({"speed": "2"}, SettingError, "speed"),
        ({"depth_range": "3"}, SettingError, "depth_range"),
        ({"max_fin_angle": True}, SettingError, "max_fin_angle"),
        ({"plant_factors": {"M_qq": 0.0}}, SettingError, "plant_factors"),
        ({"plant_factors": {"Z_ww": -1.0}}, SettingError, "plant_factors"),
        ({"plant_factors": {"Z_ww": "1"}}, SettingError, "plant_factors"),
        ({"plant_perturbation": -1.0}, SettingError, "plant_perturbation"),
        ({"initial_state": (0.0, 0.0, 0.0, 10.0)}, SettingError, "theta"),
        ({"initial_state": (0.0, 0.0, float("nan"), 0.0)}, SettingError, "initial_state z"),
        ({"depth_error_scale": 1e-300}, SettingError, "depth_error_scale"),
        ({"fin_weight": float("inf")}, SettingError, "fin_weight"),
        ({"neutrally_buoyant": "yes"}, SettingError, "neutrally_buoyant"),
        ({"parameters": "thesis"}, SettingError, "parameters"),
        (
            {"depth": {"kind": "setpoint", "target": 1.0}, "duration": 1.0, "dt": 0.1, "max_depth_error": 2000.0},
            SettingError,
            "max_depth_error",
        ),
    ],
)
def test_bad_keywords_raise(kwargs, error, match):
    with pytest.raises(error, match=match):
        DivePlaneEnv(**kwargs)
    with pytest.raises(error, match=match):  # the vector env reads the same settings
        DivePlaneVectorEnv(2, **kwargs)


def test_settings_record_is_read_by_both_envs():
    keywords = set(DivePlaneConfig.keywords())
    assert keywords == {
        "depth", "depth_range", "speed", "duration", "dt", "integration_step", "max_fin_angle", "parameter_set",
        "neutrally_buoyant", "plant_perturbation", "plant_factors", "plant_uncertainty", "initial_state",
        "depth_error_scale", "fin_weight", "max_pitch", "max_depth_error", "parameters",
        "sensor_noise", "sensor_bias", "measurement_delay", "fin_rate_limit", "fin_time_constant", "current",
        "current_variation", "current_time_constant",
    }  # fmt: skip
    default = DivePlaneConfig()
    assert (default.duration, default.dt, default.integration_step, default.max_fin_angle) == (
        60.0,
        0.05,
        0.02,
        20 * DEG,
    )
    assert default.depth == "random" and default.initial_state == (0.0, 0.0, 0.0, 0.0) and default.n_steps == 1200
    with pytest.raises(AttributeError):
        default.dt = 0.1  # frozen
    # A scenario's settings with overrides; a perturbation keyword replaces the scenario's.
    a3 = DivePlaneConfig.from_scenario("ch3-A3", duration=5.0)
    assert (a3.depth, a3.plant_perturbation, a3.duration) == (1.5, 0.25, 5.0)
    swapped = DivePlaneConfig.from_scenario("ch3-A3", plant_uncertainty=0.1)
    assert swapped.plant_perturbation is None and swapped.plant_uncertainty == 0.1
    env = DivePlaneEnv(config=a3)
    venv = DivePlaneVectorEnv(3, config=a3)
    assert env.config == venv.config == DivePlaneEnv(scenario="ch3-A3", duration=5.0).config
    assert env.n_steps == venv.n_steps == 100
    assert venv.single_env is venv.task and not isinstance(venv.single_env, gym.Env)  # the policy view
    with pytest.raises(TypeError, match="alone"):
        DivePlaneEnv(config=a3, duration=2.0)
    # Numbers of any real type are stored as floats; strings are not numbers.
    c = DivePlaneConfig(duration=np.int64(10), speed=(np.float32(1.0), 2), initial_state=np.zeros(4))
    assert type(c.duration) is float and c.speed == (1.0, 2.0) and c.initial_state == (0.0, 0.0, 0.0, 0.0)


def test_task_is_the_policy_view_of_the_env():
    import baselines

    env = gym.make("DivePlane-v0", scenario="ch3-A2")
    task = DivePlaneTask(DivePlaneConfig.from_scenario("ch3-A2"))
    assert task.unwrapped is task and task.spec.id == "DivePlane-v0"
    assert task.observation_space == env.observation_space and task.action_space == env.action_space
    assert task.T == env.unwrapped.T and task.control_limit == env.unwrapped.control_limit
    assert task.nominal_model.params == env.unwrapped.nominal_model.params
    assert task.signal_names == env.unwrapped.signal_names and task.observation_fields == OBSERVATION_FIELDS
    from_task, from_env = baselines.make("sdre-constrained", task), baselines.make("sdre-constrained", env)
    obs, _ = env.reset(seed=0)
    for _ in range(30):
        a, _ = from_env.predict(obs)
        np.testing.assert_array_equal(from_task.predict(obs)[0], a)
        obs = env.step(a)[0]


def test_reset_seed_reproduces_random_episodes_bit_for_bit():
    env = DivePlaneEnv(scenario="ch3-random")
    rng = np.random.default_rng(5)
    actions = list(rng.uniform(-1, 1, size=40))
    obs1, infos1, r1 = rollout(env, actions, seed=11)
    plant1 = env.true_model.params
    obs2, infos2, r2 = rollout(env, actions, seed=11)
    np.testing.assert_array_equal(obs1, obs2)
    assert r1 == r2 and infos1 == infos2 and env.true_model.params == plant1
    obs3, _, _ = rollout(env, actions, seed=12)
    assert not np.array_equal(obs1[0], obs3[0])  # another depth command / speed
    lo, hi = env.speed_range
    assert lo <= obs1[0][5] <= hi and abs(obs1[0][4]) <= env.depth_range
    # The true plant is perturbed within +-25 %, the nominal model is not.
    ratio = env.true_model.params.M_qq / env.nominal_model.params.M_qq
    assert 0.75 <= ratio <= 1.25 and ratio != 1.0


def test_numpy_integer_seeds_are_seeds_in_both_envs():
    env, venv = DivePlaneEnv(), DivePlaneVectorEnv(2)
    np.testing.assert_array_equal(env.reset(seed=np.int64(7))[0], DivePlaneEnv().reset(seed=7)[0])
    np.testing.assert_array_equal(venv.reset(seed=np.int64(7))[0][0], env.reset(seed=7)[0])
    with pytest.raises(Exception, match="[Ss]eed"):
        env.reset(seed=1.5)


def test_shaped_depth_command_and_initial_state():
    cmd = SetPoint(target=2.0, rate=0.2)
    env = DivePlaneEnv(depth=cmd, initial_state=(0.0, 0.0, 0.5, 0.0), dt=0.1, duration=10.0)
    obs, _ = env.reset(seed=0)
    assert obs[2] == pytest.approx(0.5) and obs[4] == 0.0
    obs, _, _, _, info = env.step(np.zeros(1, dtype=np.float32))
    assert info["reference"] == pytest.approx(2.0 * (1 - math.exp(-0.2 * 0.1)))


def test_render_rgb_array():
    env = DivePlaneEnv(scenario="ch3-A2", render_mode="rgb_array")
    env.reset(seed=0)
    for _ in range(20):
        env.step(np.array([0.5], dtype=np.float32))
    img = env.render()
    assert img.shape == (300, 600, 3) and img.dtype == np.uint8 and (img != 255).any()
    assert DivePlaneEnv().render() is None


def test_chapter_3_scenarios_configure_the_thesis_cases():
    names = scenario_names("ch3-A*")
    assert {"ch3-A1", "ch3-A2", "ch3-A3", "ch3-A3-minus", "ch3-A4", "ch3-A4-nominal", "ch3-A4-plus", "ch3-A5"} <= set(
        names
    )
    for name in names:
        sc = get_scenario(name, "DivePlane-v0")
        env = DivePlaneEnv(scenario=name)
        assert sc.claim and sc.controllers
        assert env.initial_state == (0.0, 0.0, 0.0, 0.0)
        p, nominal = env.true_model.params, env.nominal_model.params
        factor = 1.0 + (sc.env_kwargs.get("plant_perturbation") or 0.0)
        assert p.Z_uw == pytest.approx(factor * nominal.Z_uw) and p.M_qdot == pytest.approx(factor * nominal.M_qdot)
    a1 = DivePlaneEnv(scenario="ch3-A1")
    assert a1.control_limit == pytest.approx(90 * DEG) and a1.episode_command == 0.65 and a1.nominal_model.U == 2.0
    a4 = DivePlaneEnv(scenario="ch3-A4")
    assert a4.nominal_model.U == 1.54 and a4.episode_command == 1.0
    a5 = DivePlaneEnv(scenario="ch3-A5")
    assert a5.nominal_model.params.W == a5.nominal_model.params.B == a5.true_model.params.B
    # The caller's perturbation replaces the scenario's.
    env = DivePlaneEnv(scenario="ch3-A3", plant_uncertainty=0.1)
    assert env.plant_perturbation is None and env.plant_uncertainty == 0.1
    # None counts as "not given": the scenario's value stays.
    assert DivePlaneEnv(scenario="ch3-A3", plant_perturbation=None).plant_perturbation == 0.25
