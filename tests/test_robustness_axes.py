"""Robustness axes of DivePlane-v0: sensor noise, bias, delay, fin rate limit, servo lag, current (constant or varying).

Every axis is a keyword of the single and the vector env; off, the env is the plain one (checked
against the plain env's trajectories); on, row i of the vector env is the single env with seed s + i.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode
from scipy import stats
from scipy.integrate import solve_ivp
from test_vector_env import run_against_singles

import auv_envs  # noqa: F401  (registers the environments)
from auv_envs.models.remus import vector_field
from auv_envs.settings import SettingError
from auv_envs.units import DEG

RTOL, ATOL = 1e-12, 1e-12  # the vector env's batched products against the float path
#: Two-sided false-alarm probability of each statistical test below (per fixed seed: the tests are
#: deterministic, this is the chance that a correct implementation would have failed for the seed).
ALPHA = 1e-4


def assert_white_noise(e: np.ndarray, s: float, field: str) -> None:
    """``e`` is zero-mean white noise of standard deviation ``s``: each test two-sided at ``ALPHA``."""
    n = len(e)
    # mean: z-test; variance: chi-square test
    assert abs(e.mean()) < stats.norm.ppf(1 - ALPHA / 2) * s / math.sqrt(n), field
    chi2 = (n - 1) * e.var(ddof=1) / s**2
    assert stats.chi2.ppf(ALPHA / 2, n - 1) < chi2 < stats.chi2.ppf(1 - ALPHA / 2, n - 1), field
    # whiteness: lag-1 correlation within its null distribution N(0, 1/n)
    rho = np.corrcoef(e[:-1], e[1:])[0, 1]
    assert abs(rho) < stats.norm.ppf(1 - ALPHA / 2) / math.sqrt(n), field


ALL_AXES = {
    "sensor_noise": {"z": 0.05, "theta": 0.01, "q": 0.01, "w": 0.02},
    "sensor_bias": {"z": 0.3, "theta": 0.02},
    "measurement_delay": 2,
    "fin_rate_limit": 0.6,
    "fin_time_constant": 0.1,
    "current": (0.3, 0.1),
}


def rollout(env, actions, seed):
    obs, info = env.reset(seed=seed)
    out_obs, out_info = [obs], [info]
    for a in actions:
        obs, _, te, tr, info = env.step(np.array([a], dtype=np.float32))
        out_obs.append(obs)
        out_info.append(info)
        if te or tr:
            break
    return np.array(out_obs), out_info


def open_loop(n, seed=0, scale=0.5):
    return np.random.default_rng(seed).uniform(-scale, scale, n).tolist()


VARYING_CURRENT = {"current": (0.2, 0.05), "current_variation": (0.1, 0.05), "current_time_constant": 3.0}


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
@pytest.mark.parametrize(
    "axes",
    [ALL_AXES, {"measurement_delay": 1}, {"fin_rate_limit": 0.2}, {"current": (0, 0.4)}, VARYING_CURRENT],
)
def test_vector_rows_equal_single_envs(mode, axes) -> None:
    n, kwargs = 3, {**axes, "plant_uncertainty": 0.2, "duration": 2.0}
    venv = gym.make_vec("DivePlane-v0", num_envs=n, autoreset_mode=mode, **kwargs)
    singles = [gym.make("DivePlane-v0", **kwargs) for _ in range(n)]
    obs, vinfo = venv.reset(seed=11)
    for i, env in enumerate(singles):
        o, info = env.reset(seed=11 + i)
        np.testing.assert_array_equal(obs[i], o)
    # Past an autoreset (40 steps per episode).
    actions = np.random.default_rng(2).uniform(-1, 1, (130, n, 1)).astype(np.float32)
    run_against_singles(venv, singles, actions, mode)


def test_reset_with_a_seed_reproduces_the_noisy_episode() -> None:
    env = gym.make("DivePlane-v0", **ALL_AXES, plant_uncertainty=0.2)
    actions = open_loop(200)
    a, _ = rollout(env, actions, 5)
    rollout(env, actions, 6)
    b, _ = rollout(env, actions, 5)
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize(
    "neutral",
    [
        {"sensor_noise": {"z": 0.0}, "measurement_delay": 0},
        {"sensor_bias": {}, "current": (0.0, 0.0), "current_variation": (0.0, 0.0)},
        {"fin_time_constant": 0.0},
    ],
)
def test_neutral_values_are_the_plain_env(neutral) -> None:
    kwargs = {"plant_uncertainty": 0.3, "speed": (1.5, 2.5)}
    actions = open_loop(300)
    a, ia = rollout(gym.make("DivePlane-v0", **kwargs), actions, 3)
    b, ib = rollout(gym.make("DivePlane-v0", **kwargs, **neutral), actions, 3)
    np.testing.assert_array_equal(a, b)
    assert [sorted(i.items()) for i in ia] == [sorted(i.items()) for i in ib]


def test_noise_has_the_requested_mean_and_deviation_and_leaves_the_truth_alone() -> None:
    sigma = {"w": 0.02, "q": 0.01, "z": 0.05, "theta": 0.01}
    kwargs = {"depth": 0.0, "duration": 300.0, "max_depth_error": 1000.0, "neutrally_buoyant": True}
    actions = (0.3 * np.sin(0.05 * np.arange(6000))).tolist()  # a bounded pitch oscillation
    obs, infos = rollout(gym.make("DivePlane-v0", sensor_noise=sigma, **kwargs), actions, 9)
    _, clean = rollout(gym.make("DivePlane-v0", **kwargs), actions, 9)
    assert len(obs) == 6001
    for j, field in enumerate(("w", "q", "z", "theta")):
        true = np.array([i[field] for i in infos])
        assert np.array_equal(true, np.array([i[field] for i in clean]))  # the true trajectory is unchanged
        assert_white_noise(obs[:, j].astype(float) - true, sigma[field], field)


def test_bias_is_uniform_per_episode() -> None:
    b = 0.3
    env = gym.make("DivePlane-v0", sensor_bias={"z": b}, duration=0.2)
    biases = []
    env.reset(seed=0)
    for _ in range(400):
        obs, info = env.reset()
        offsets = [float(obs[2]) - info["z"]]
        for _ in range(3):
            obs, _, _, _, info = env.step(np.zeros(1, dtype=np.float32))
            offsets.append(float(obs[2]) - info["z"])
        assert np.ptp(offsets) < 1e-6  # constant within the episode (float32 rounding)
        biases.append(offsets[0])
    assert stats.kstest(np.array(biases), stats.uniform(-b, 2 * b).cdf).pvalue > ALPHA


@pytest.mark.parametrize("d", [1, 2, 5])
def test_delay_shifts_the_measured_fields(d) -> None:
    kwargs = {"sensor_noise": {"z": 0.05, "q": 0.01}, "plant_uncertainty": 0.2}
    actions = open_loop(300)
    plain, ip = rollout(gym.make("DivePlane-v0", **kwargs), actions, 4)
    delayed, idl = rollout(gym.make("DivePlane-v0", measurement_delay=d, **kwargs), actions, 4)
    assert len(plain) == len(delayed)
    for k in range(len(plain)):
        np.testing.assert_array_equal(delayed[k, :4], plain[max(k - d, 0), :4])
        np.testing.assert_array_equal(delayed[k, 4:], plain[k, 4:])  # command and U are not delayed
        assert ip[k]["z"] == idl[k]["z"]


def test_rate_limit_is_never_exceeded_and_flagged() -> None:
    rate, dt = 0.5, 0.05
    env = gym.make("DivePlane-v0", fin_rate_limit=rate, plant_uncertainty=0.2, max_depth_error=1000.0)
    actions = np.sign(np.sin(np.arange(1200) / 7.0)).tolist()  # fast bang-bang commands
    _, infos = rollout(env, actions, 1)
    applied = np.array([i["fin_angle"] for i in infos])
    command = np.array([i["fin_command"] for i in infos])
    flags = np.array([i["fin_rate_limited"] for i in infos])
    step = np.diff(applied)
    assert np.all(np.abs(step) <= rate * dt * (1 + 1e-12))
    wanted = command[1:] - applied[:-1]
    np.testing.assert_array_equal(flags[1:], np.abs(wanted) > rate * dt)
    assert flags.any() and not flags.all()
    np.testing.assert_allclose(applied[1:][~flags[1:]], command[1:][~flags[1:]], rtol=0, atol=1e-15)


def test_servo_gives_the_exact_first_order_step_response() -> None:
    tau, dt, a = 0.3, 0.05, 0.5
    env = gym.make("DivePlane-v0", fin_time_constant=tau, dt=dt, max_depth_error=1000.0)
    _, infos = rollout(env, [a] * 60, 0)
    applied = np.array([i["fin_angle"] for i in infos[1:]])
    k = np.arange(1, 61)
    np.testing.assert_allclose(applied, a * 20 * DEG * (1 - np.exp(-k * dt / tau)), rtol=1e-12, atol=1e-15)
    assert not any(i["fin_rate_limited"] for i in infos)


def test_vertical_current_drift_neutrally_buoyant() -> None:
    wc = 0.2
    env = gym.make("DivePlane-v0", neutrally_buoyant=True, depth=0.0, current=(0.0, wc), duration=20.0)
    _, infos = rollout(env, [0.0] * 400, 0)
    t = np.array([i["time"] for i in infos])
    np.testing.assert_allclose([i["z"] for i in infos], wc * t, rtol=1e-12, atol=1e-12)
    assert max(abs(i["theta"]) + abs(i["w"]) + abs(i["q"]) for i in infos) == 0.0


def test_current_matches_an_independent_absolute_velocity_integration() -> None:
    """The env (relative velocity form) against solve_ivp of the absolute body-velocity equations:
    with the body-frame current u_cb = u_c cos th - w_c sin th, w_cb = u_c sin th + w_c cos th
    (constant in the earth frame: d/dt w_cb = q u_cb), the absolute heave is w = w_r + w_cb,
    the absolute surge U + u_cb, and z' = -(U + u_cb) sin th + w cos th."""
    uc, wc, fin = 0.4, -0.15, 3 * DEG
    env = gym.make("DivePlane-v0", depth=0.0, current=(uc, wc), duration=10.0, max_depth_error=100.0)
    _, infos = rollout(env, [fin / (20 * DEG)] * 200, 0)
    c = env.unwrapped.true_model.coefficients
    U = c[18]

    def rhs(t, s):
        w, q, z, th, X = s
        ucb, wcb = uc * math.cos(th) - wc * math.sin(th), uc * math.sin(th) + wc * math.cos(th)
        wr = w - wcb
        wr_dot, q_dot, _, _ = vector_field(np.array([wr, q, z, th]), fin, c)
        u = U + ucb
        return [
            wr_dot + q * ucb,
            q_dot,
            -u * math.sin(th) + w * math.cos(th),
            q,
            u * math.cos(th) + w * math.sin(th),
        ]

    th0 = 0.0
    s0 = [uc * math.sin(th0) + wc * math.cos(th0), 0.0, 0.0, th0, 0.0]  # at rest in the water
    t = np.array([i["time"] for i in infos])
    sol = solve_ivp(rhs, (0, t[-1]), s0, t_eval=t, rtol=1e-11, atol=1e-12, method="DOP853")
    th = sol.y[3]
    wr = sol.y[0] - (uc * np.sin(th) + wc * np.cos(th))
    np.testing.assert_allclose([i["w"] for i in infos], wr, atol=1e-7)
    np.testing.assert_allclose([i["theta"] for i in infos], th, atol=1e-7)
    np.testing.assert_allclose([i["z"] for i in infos], sol.y[2], atol=1e-6)
    np.testing.assert_allclose([i["X"] for i in infos], sol.y[4], atol=2e-3)  # X: trapezoidal rule
    assert abs(infos[-1]["z"] - wc * t[-1]) > 0.1  # the fin and buoyancy moved the vehicle too


def test_horizontal_current_trim_is_the_relative_speed_trim() -> None:
    """A horizontal current changes nothing the hydrodynamics see (w, q, theta, z bit for bit: the
    relative-speed model) and moves the vehicle over ground by u_c t; at the relative-speed trim the
    vehicle holds its attitude and depth and advances at U cos th + w sin th + u_c."""
    uc = 0.5
    model = gym.make("DivePlane-v0").unwrapped.task.fixed_true_model
    w, th, delta = model.trim()
    kwargs = {"depth": 0.0, "initial_state": (w, 0.0, 0.0, th), "duration": 2.0}
    action = float(np.float32(delta / (20 * DEG)))
    _, still = rollout(gym.make("DivePlane-v0", **kwargs), [action] * 40, 0)
    _, infos = rollout(gym.make("DivePlane-v0", current=(uc, 0.0), **kwargs), [action] * 40, 0)
    for key, value in (("w", w), ("q", 0.0), ("theta", th), ("z", 0.0)):
        assert [i[key] for i in infos] == [i[key] for i in still], key
        # held to the float32 rounding of the trim fin action (the open-loop trim is unstable)
        np.testing.assert_allclose([i[key] for i in infos], value, atol=1e-6, err_msg=key)
    t = np.array([i["time"] for i in infos])
    np.testing.assert_allclose([i["X"] for i in infos], [i["X"] + uc * ti for i, ti in zip(still, t, strict=True)])
    ground_speed = model.U * math.cos(th) + w * math.sin(th) + uc
    np.testing.assert_allclose(infos[-1]["X"], ground_speed * t[-1], rtol=1e-6)


def test_info_shows_command_and_applied_fin_only_with_an_actuator_axis() -> None:
    _, plain = rollout(gym.make("DivePlane-v0", sensor_noise={"z": 0.1}), [0.3], 0)
    assert "fin_command" not in plain[1] and "fin_rate_limited" not in plain[1]
    _, lim = rollout(gym.make("DivePlane-v0", fin_rate_limit=0.1), [1.0], 0)
    assert lim[1]["fin_command"] == pytest.approx(20 * DEG) and lim[1]["fin_angle"] == pytest.approx(0.1 * 0.05)
    assert lim[1]["fin_rate_limited"] and lim[0]["fin_command"] == 0.0


def test_env_checkers_pass_with_every_axis() -> None:
    check_env(gym.make("DivePlane-v0", **ALL_AXES).unwrapped, skip_render_check=True)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"sensor_noise": {"psi": 0.1}}, "unknown field"),
        ({"sensor_noise": {"z": -1.0}}, r"sensor_noise\['z'\]"),
        ({"sensor_bias": {"theta": "a"}}, r"sensor_bias\['theta'\]"),
        ({"measurement_delay": 0.5}, "measurement_delay"),
        ({"fin_rate_limit": 0.0}, "fin_rate_limit"),
        ({"fin_rate_limit": math.inf}, "fin_rate_limit"),
        ({"fin_time_constant": -0.1}, "fin_time_constant"),
        ({"current": 0.3}, "current"),
        ({"current": (0.1, 9.0)}, "current vertical"),
        ({"current_variation": (-0.1, 0.1)}, "current_variation horizontal"),
        ({"current_variation": 0.1}, "current_variation"),
        ({"current_variation": (0.1, 0.1), "current_time_constant": 0.0}, "current_time_constant"),
    ],
)
def test_bad_axis_settings_name_the_field(kwargs, match) -> None:
    with pytest.raises(SettingError, match=match):
        gym.make("DivePlane-v0", **kwargs)
    with pytest.raises(SettingError, match=match):
        gym.make_vec("DivePlane-v0", num_envs=2, **kwargs)


def test_varying_current_drifts_the_neutral_vehicle_by_its_integral() -> None:
    """Neutrally buoyant at zero fin in a varying vertical current: w, q, theta stay 0 and the depth
    is the integral of the held water velocity, T sum_j w_c(jT) (info's current_w)."""
    kwargs = {"current": (0.0, 0.1), "current_variation": (0.0, 0.05), "current_time_constant": 5.0}
    env = gym.make("DivePlane-v0", neutrally_buoyant=True, depth=0.0, duration=20.0, max_depth_error=100.0, **kwargs)
    _, infos = rollout(env, [0.0] * 400, 4)
    held = np.array([i["current_w"] for i in infos])
    np.testing.assert_allclose([i["z"] for i in infos], np.r_[0.0, np.cumsum(held[:-1]) * 0.05], rtol=1e-12, atol=1e-12)
    assert max(abs(i["theta"]) + abs(i["w"]) + abs(i["q"]) for i in infos) == 0.0
    assert all(i["current_u"] == 0.0 for i in infos) and np.std(held) > 0.01


def test_varying_current_is_the_requested_gauss_markov_process() -> None:
    """The deviation from the mean current: stationary at the start (d_0 / sigma standard normal over
    episodes) and Gauss-Markov, ``d_{k+1} = a d_k + sigma sqrt(1 - a^2) n_k`` with white standard
    normal innovations n_k (each test two-sided at ALPHA), ``a = exp(-dt / tau)``."""
    mean, sigma, tau, dt = (0.3, -0.1), (0.2, 0.05), 4.0, 0.05
    kwargs = {"current": mean, "current_variation": sigma, "current_time_constant": tau, "neutrally_buoyant": True}
    venv = gym.make_vec("DivePlane-v0", num_envs=64, depth=0.0, duration=30.0, max_depth_error=1000.0, **kwargs)
    _, info = venv.reset(seed=0)
    rows = [(info["current_u"], info["current_w"])]
    for _ in range(venv.unwrapped.n_steps - 1):
        _, _, term, trunc, info = venv.step(np.zeros((64, 1), dtype=np.float32))
        assert not (term.any() or trunc.any())
        rows.append((info["current_u"], info["current_w"]))
    d = np.array(rows) - np.array(mean)[None, :, None]  # (steps, component, rows)
    a = math.exp(-dt / tau)
    for j, name in enumerate(("horizontal", "vertical")):
        innovations = (d[1:, j] - a * d[:-1, j]) / (sigma[j] * math.sqrt(1 - a * a))  # (steps - 1, rows)
        assert_white_noise(innovations.T.ravel(), 1.0, f"{name} innovations")
        # the decay, by least squares of d_{k+1} on d_k (standard error sigma sqrt(1 - a^2) / ||d_k||)
        fit = np.sum(d[1:, j] * d[:-1, j]) / np.sum(d[:-1, j] ** 2)
        se = sigma[j] * math.sqrt(1 - a * a) / math.sqrt(np.sum(d[:-1, j] ** 2))
        assert abs(fit - a) < stats.norm.ppf(1 - ALPHA / 2) * se, f"{name} decay"
    starts = gym.make_vec("DivePlane-v0", num_envs=4000, depth=0.0, **kwargs).reset(seed=1)[1]
    for j, key in enumerate(("current_u", "current_w")):
        z = (starts[key] - mean[j]) / sigma[j]
        n = len(z)
        assert abs(z.mean()) < stats.norm.ppf(1 - ALPHA / 2) / math.sqrt(n), key
        chi2 = (n - 1) * z.var(ddof=1)
        assert stats.chi2.ppf(ALPHA / 2, n - 1) < chi2 < stats.chi2.ppf(1 - ALPHA / 2, n - 1), key
