"""Robustness axes of BAUVYaw-v0: heading/yaw-rate/sway sensor noise and bias, delay, bias rate limit.

The same properties as for DivePlane-v0 (tests/test_robustness_axes.py): off is the plain env,
row i of the vector env is the single env with seed s + i, the noise has the requested
statistics and leaves the truth alone, the delay is a shift, the rate limit is never exceeded.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode
from test_robustness_axes import assert_white_noise, rollout
from test_vector_env import run_against_singles

import auv_envs  # noqa: F401  (registers the environments)
from auv_envs.settings import SettingError

RTOL, ATOL = 1e-12, 1e-12
ALPHA = 1e-4  # two-sided false-alarm probability of each statistical test (see test_robustness_axes.py)
ALL_AXES = {
    "sensor_noise": {"psi": 0.005, "r": 0.01, "v": 0.005},
    "sensor_bias": {"psi": 0.01},
    "measurement_delay": 1,
    "bias_rate_limit": 0.2,
}


def heading_pd_actions(n):
    """A bounded open-loop sequence (the BAUV is open-loop unstable in heading rate: small steps)."""
    return (0.05 * np.sin(0.3 * np.arange(n))).tolist()


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
@pytest.mark.parametrize(
    "axes",
    [
        ALL_AXES,
        {**ALL_AXES, "plant_uncertainty": 0.3, "command": "random"},
        {"measurement_delay": 2},
        {"observation": "output", "sensor_noise": {"psi": 0.01}, "measurement_delay": 1},
    ],
)
def test_vector_rows_equal_single_envs(mode, axes) -> None:
    n, kwargs = 3, {"duration": 2.0, **axes}
    venv = gym.make_vec("BAUVYaw-v0", num_envs=n, autoreset_mode=mode, **kwargs)
    singles = [gym.make("BAUVYaw-v0", **kwargs) for _ in range(n)]
    obs, _ = venv.reset(seed=21)
    for i, env in enumerate(singles):
        np.testing.assert_array_equal(obs[i], env.reset(seed=21 + i)[0])
    # Past an autoreset (16 steps per episode).
    actions = np.random.default_rng(4).uniform(-0.5, 0.5, (40, n, 1)).astype(np.float32)
    run_against_singles(venv, singles, actions, mode)


@pytest.mark.parametrize("neutral", [{"sensor_noise": {"psi": 0.0}, "measurement_delay": 0}, {"sensor_bias": {}}])
def test_neutral_values_are_the_plain_env(neutral) -> None:
    kwargs = {"plant_uncertainty": 0.3, "command": "random"}
    actions = heading_pd_actions(200)
    a, ia = rollout(gym.make("BAUVYaw-v0", **kwargs), actions, 3)
    b, ib = rollout(gym.make("BAUVYaw-v0", **kwargs, **neutral), actions, 3)
    np.testing.assert_array_equal(a, b)
    assert [sorted(i.items()) for i in ia] == [sorted(i.items()) for i in ib]


def true_state_feedback(env, n, seed):
    """heading-pd's law on the *true* state from ``info`` (so the truth does not depend on the
    sensor): the plant stays near the command for long runs."""
    scale = float(np.sign(env.unwrapped.nominal_model.sampled_data().gain)) / env.unwrapped.max_bias
    obs, info = env.reset(seed=seed)
    out_obs, out_info = [obs], [info]
    for _ in range(n):
        a = np.clip(scale * (3.0 * (info["command"] - info["psi"]) - 6.0 * info["yaw_rate"]), -1, 1)
        obs, _, te, tr, info = env.step(np.array([a], dtype=np.float32))
        out_obs.append(obs)
        out_info.append(info)
        if te or tr:
            break
    return np.array(out_obs), out_info


def test_heading_noise_statistics_and_the_truth_unchanged() -> None:
    sigma = {"psi": 0.005, "r": 0.01, "v": 0.002}
    kwargs = {"command": {"kind": "setpoint", "target": 0.2, "rate": 1.0}, "duration": 400.0}
    obs, infos = true_state_feedback(gym.make("BAUVYaw-v0", sensor_noise=sigma, **kwargs), 3200, 9)
    _, clean = true_state_feedback(gym.make("BAUVYaw-v0", **kwargs), 3200, 9)
    assert len(obs) == 3201
    keys = {"v": "v", "r": "yaw_rate", "psi": "psi"}
    for j, field in enumerate(("v", "r", "psi")):
        true = np.array([i[keys[field]] for i in infos])
        assert np.array_equal(true, np.array([i[keys[field]] for i in clean]))
        assert_white_noise(obs[:, j].astype(float) - true, sigma[field], field)


def test_open_loop_truth_is_the_same_with_noise_bias_and_delay() -> None:
    """Open loop, the true trajectory is the same with and without noise (a random command and plant)."""
    kwargs = {"plant_uncertainty": 0.3, "command": "random"}
    actions = heading_pd_actions(300)
    _, noisy = rollout(gym.make("BAUVYaw-v0", **ALL_AXES | {"bias_rate_limit": None}, **kwargs), actions, 2)
    _, clean = rollout(gym.make("BAUVYaw-v0", **kwargs), actions, 2)
    assert [(i["psi"], i["v"], i["yaw_rate"], i["reference"]) for i in noisy] == [
        (i["psi"], i["v"], i["yaw_rate"], i["reference"]) for i in clean
    ]


@pytest.mark.parametrize("d", [1, 3])
def test_delay_shifts_the_measured_fields(d) -> None:
    kwargs = {"sensor_noise": {"psi": 0.003}, "plant_uncertainty": 0.2}
    actions = heading_pd_actions(200)
    plain, _ = rollout(gym.make("BAUVYaw-v0", **kwargs), actions, 4)
    delayed, _ = rollout(gym.make("BAUVYaw-v0", measurement_delay=d, **kwargs), actions, 4)
    for k in range(len(plain)):
        np.testing.assert_array_equal(delayed[k, :3], plain[max(k - d, 0), :3])
        np.testing.assert_array_equal(delayed[k, 3:], plain[k, 3:])  # command and y_m are exact


def test_bias_rate_limit_is_never_exceeded_and_flagged() -> None:
    limit = 0.1
    env = gym.make("BAUVYaw-v0", bias_rate_limit=limit, max_heading_error=50.0, duration=30.0)
    actions = np.sign(np.sin(np.arange(240) / 3.0)).tolist()
    _, infos = rollout(env, actions, 0)
    applied = np.array([i["bias"] for i in infos])
    command = np.array([i["bias_command"] for i in infos])
    flags = np.array([i["bias_rate_limited"] for i in infos])
    assert np.all(np.abs(np.diff(applied)) <= limit * (1 + 1e-12))
    np.testing.assert_array_equal(flags[1:], np.abs(command[1:] - applied[:-1]) > limit)
    assert flags.any() and not flags.all()
    np.testing.assert_array_equal(applied[1:][~flags[1:]], command[1:][~flags[1:]])


def test_env_checker_passes_with_every_axis() -> None:
    check_env(gym.make("BAUVYaw-v0", **ALL_AXES).unwrapped, skip_render_check=True)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"sensor_noise": {"z": 0.1}}, "unknown field"),
        ({"observation": "output", "sensor_noise": {"r": 0.1}}, r"measured fields: \['psi'\]"),
        ({"sensor_noise": {"psi": 1.0}}, r"sensor_noise\['psi'\]"),
        ({"sensor_bias": {"v": -0.1}}, r"sensor_bias\['v'\]"),
        ({"measurement_delay": -1}, "measurement_delay"),
        ({"bias_rate_limit": 0.0}, "bias_rate_limit"),
        ({"bias_rate_limit": "fast"}, "bias_rate_limit"),
    ],
)
def test_bad_axis_settings_name_the_field(kwargs, match) -> None:
    with pytest.raises(SettingError, match=match):
        gym.make("BAUVYaw-v0", **kwargs)
    with pytest.raises(SettingError, match=match):
        gym.make_vec("BAUVYaw-v0", num_envs=2, **kwargs)


@pytest.mark.parametrize("observation", ["state", "output"])
def test_largest_sensor_error_stays_inside_the_observation_bounds(observation) -> None:
    """With the largest allowed noise and bias on every measured field the bias bound plus the
    generator's largest noise is inside each field's margin beyond the running envelope (so a
    running episode's measurement never leaves the bounds and needs no check); the margin is the
    observation bound minus the envelope, recomputed here from the termination rules."""
    from auv_envs.tasks.bauv_yaw import MAX_SWAY_SPEED, MAX_YAW_RATE, BAUVYawConfig, BAUVYawTask
    from auv_envs.tasks.bauv_yaw_settings import SENSOR_BOUNDS, SENSOR_FIELDS
    from auv_envs.tasks.sensors import MAX_ABS_NORMAL

    fields = SENSOR_FIELDS[observation]
    top = {f: SENSOR_BOUNDS[f] for f in fields}
    task = BAUVYawTask(BAUVYawConfig(observation=observation, sensor_noise=top, sensor_bias=top))
    assert task.sensor_inside_bounds
    high = task.observation_space.high.astype(float)
    command_bound = high[-1]  # psi_ref's bound: the command's largest |r(kT)|
    envelope = {"v": MAX_SWAY_SPEED, "r": MAX_YAW_RATE, "psi": command_bound + task.max_heading_error}
    for j, f in enumerate(fields):
        assert SENSOR_BOUNDS[f] * (1 + MAX_ABS_NORMAL) < high[j] - envelope[f], f
    # and a stage that could leave them is checked: a margin smaller than the error
    assert not BAUVYawTask(
        BAUVYawConfig(sensor_noise={"v": 0.5}), observation_high=np.full(5, 5.5)
    ).sensor_inside_bounds
