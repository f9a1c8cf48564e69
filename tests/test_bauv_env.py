"""BAUVYaw-v0: API semantics, checkers, determinism, episode end, bad input, physics."""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
import scipy.integrate
from test_bauv_model import independent_rhs

import auv_envs  # noqa: F401  (registers the environments)
from auv_envs.envs.bauv_yaw import BAUVYawEnv
from auv_envs.models.waves import WaveDisturbance, wave_components
from auv_envs.references import COMMAND_KINDS, RandomCommand, SetPoint, Sinusoid, Turn
from auv_envs.scenarios import scenario_names
from auv_envs.tasks.bauv_yaw import BAUVYawConfig, BAUVYawTask, step_outcome
from auv_envs.units import DEG


def run(env: gym.Env, actions, seed: int | None = 0):
    obs, info = env.reset(seed=seed)
    out = [(obs, 0.0, False, False, info)]
    for a in actions:
        out.append(env.step(np.array([a], dtype=np.float32)))
        if out[-1][2] or out[-1][3]:
            break
    return out


def test_registered_and_reachable_without_prior_import() -> None:
    code = "import gymnasium as gym; e = gym.make('auv_envs:BAUVYaw-v0'); print(type(e.unwrapped).__name__)"
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert res.stdout.strip() == "BAUVYawEnv"
    assert "BAUVYaw-v0" in gym.registry


@pytest.mark.parametrize("observation", ["state", "output"])
@pytest.mark.parametrize("kwargs", [{}, {"plant_uncertainty": 0.4}, {"scenario": "ch6-A3", "render_mode": "rgb_array"}])
def test_gymnasium_env_checker_passes_without_warnings(observation: str, kwargs: dict) -> None:
    from gymnasium.utils.env_checker import check_env

    env = gym.make("BAUVYaw-v0", observation=observation, **kwargs).unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env, skip_render_check=False)


@pytest.mark.parametrize("observation", ["state", "output"])
def test_sb3_env_checker_passes_without_warnings(observation: str) -> None:
    from stable_baselines3.common.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(gym.make("BAUVYaw-v0", observation=observation), warn=True)


def test_observation_fields_and_reference_model_delay() -> None:
    env = gym.make("BAUVYaw-v0", scenario="ch5-A4")
    out = run(env, [0.1] * 40)
    obs = np.array([o[0] for o in out])
    assert obs.shape[1] == 5 and obs.dtype == np.float32
    # y_m[(k+1)T] = r(kT): the reference field of step k+1 equals the command field of step k.
    np.testing.assert_array_equal(obs[1:, 4], obs[:-1, 3])
    assert obs[0, 4] == 0.0
    expected = Sinusoid(amplitude=10 * DEG, angular_frequency=1.0, ramp_rate=0.2).sequence(40, 0.125)
    np.testing.assert_allclose(obs[:, 3], expected[: len(obs)].astype(np.float32))
    out_env = gym.make("BAUVYaw-v0", scenario="ch5-A4", observation="output")
    obs_out = np.array([o[0] for o in run(out_env, [0.1] * 40)])
    np.testing.assert_array_equal(obs_out, obs[:, 2:])


def test_step_is_the_exact_sampled_data_model() -> None:
    env = gym.make("BAUVYaw-v0", scenario="ch4-A1")
    sd = env.unwrapped.nominal_model.sampled_data()
    actions = np.sin(np.arange(30) * 0.3) * 0.05
    out = run(env, actions)
    x = np.zeros(3)
    for k, a in enumerate(actions):
        x = sd.Ad @ x + sd.Bd * (float(np.float32(a)) * env.unwrapped.max_bias) + sd.du
        info = out[k + 1][4]
        np.testing.assert_allclose([info["v"], info["yaw_rate"], info["psi"]], x, rtol=1e-12, atol=1e-15)


def test_position_kinematics_match_solve_ivp() -> None:
    """X, Y of (2.7) over 40 steps against a tight integration of the full continuous system."""
    env = BAUVYawEnv(scenario="ch4-A3")
    params, T = env.nominal_model.params, env.T
    actions = 0.02 * np.cos(np.arange(40) * 0.2)
    out = run(env, actions)
    assert len(out) == 41, "the episode must not end early for this comparison"
    assert abs(out[-1][4]["psi"]) > 0.3  # heading changes enough for the kinematics to be nonlinear
    A, B_v = env.nominal_model.continuous()
    from auv_envs.models.bauv import fin_force_moment

    state = np.zeros(5)  # v, r, psi, X, Y
    for k, a in enumerate(actions):
        beta = float(np.float32(a)) * env.max_bias

        def rhs(t, s, beta=beta):
            F, M = fin_force_moment(t, beta, params)
            xd = A @ s[:3] + B_v @ np.array([F, M])
            c, sn = np.cos(s[2]), np.sin(s[2])
            return np.r_[xd, params.U * c - s[0] * sn, params.U * sn + s[0] * c]

        sol = scipy.integrate.solve_ivp(rhs, (k * T, (k + 1) * T), state, method="DOP853", rtol=1e-12, atol=1e-13)
        state = sol.y[:, -1]
    info = out[-1][4]
    # Trapezoidal rule on 5 exact nodes per fin cycle: the fin harmonics are integrated
    # exactly; what is left is the O(h^2) error of harmonics modulated by the slow heading
    # drift: measured here at 2.6e-5 of the distance travelled (documented in
    # docs/reproduction.md); the bound leaves a factor 2.
    distance = params.U * info["time"]
    assert math.hypot(info["X"] - state[3], info["Y"] - state[4]) <= 5e-5 * distance
    assert info["psi"] == pytest.approx(state[2], rel=1e-8)


def test_reset_with_seed_reproduces_randomized_episodes_bit_for_bit() -> None:
    kwargs = {"plant_uncertainty": 0.5, "command": "random"}
    actions = np.linspace(-0.5, 0.5, 60)
    a = run(gym.make("BAUVYaw-v0", **kwargs), actions, seed=123)
    b = run(gym.make("BAUVYaw-v0", **kwargs), actions, seed=123)
    c = run(gym.make("BAUVYaw-v0", **kwargs), actions, seed=124)
    for sa, sb in zip(a, b, strict=True):
        np.testing.assert_array_equal(sa[0], sb[0])
        assert sa[1:4] == sb[1:4] and sa[4] == sb[4]
    assert any(not np.array_equal(sa[0], sc[0]) for sa, sc in zip(a, c, strict=False))
    # The same env re-seeded reproduces as well.
    env = gym.make("BAUVYaw-v0", **kwargs)
    first = run(env, actions, seed=7)
    run(env, actions, seed=99)
    again = run(env, actions, seed=7)
    for sa, sb in zip(first, again, strict=True):
        np.testing.assert_array_equal(sa[0], sb[0])


def test_random_command_draws_batched_equal_one_at_a_time_and_cover_the_ranges() -> None:
    # The vector env draws m commands at once (parameters), the single env one (sample): same values.
    spec = RandomCommand()
    u = np.random.default_rng(1).random((3000, RandomCommand.N_UNIFORMS))
    kinds, fields = spec.parameters(u)
    seen = set()
    for i in range(len(u)):
        command = spec.from_uniforms(u[i])
        name = spec.kinds[kinds[i]]
        assert type(command) is COMMAND_KINDS[name]
        assert all(getattr(command, f) == v[i] for f, v in fields[name].items()), (i, command)
        seen.add(name)
    assert seen == set(spec.kinds)
    target, turn = fields["setpoint"]["target"], fields["turn"]["rate"]
    assert np.all(np.abs(target) <= spec.max_heading) and target.min() < 0 < target.max()
    assert np.all(np.abs(turn) <= spec.max_turn_rate) and turn.min() < 0 < turn.max()
    # sample() takes exactly N_UNIFORMS draws of rng.random().
    rng, twin = np.random.default_rng(5), np.random.default_rng(5)
    assert spec.sample(rng) == spec.from_uniforms(twin.random(RandomCommand.N_UNIFORMS))
    assert rng.random() == twin.random()


def test_plant_uncertainty_perturbs_true_plant_not_nominal_model() -> None:
    env = BAUVYawEnv(plant_uncertainty=0.5)
    nominal_before = env.nominal_model.sampled_data().Ad.copy()
    env.reset(seed=1)
    true_sd = env.true_model.sampled_data()
    assert not np.allclose(true_sd.Ad, nominal_before)
    np.testing.assert_array_equal(env.nominal_model.sampled_data().Ad, nominal_before)
    fixed = BAUVYawEnv(plant_factors={"Y_v": 1.3})
    assert fixed.true_model.params.Y_v == pytest.approx(1.3 * fixed.nominal_model.params.Y_v)


def test_truncation_at_duration_not_termination() -> None:
    env = gym.make("BAUVYaw-v0", command=SetPoint(target=0.0, rate=1.0), duration=2.0)
    assert env.unwrapped.n_steps == 16
    obs, _ = env.reset(seed=0)
    for k in range(16):
        obs, reward, terminated, truncated, info = env.step(np.zeros(1, dtype=np.float32))
        assert not terminated
        assert truncated == (k == 15)
    assert info["time"] == pytest.approx(2.0)


def test_termination_on_error_bound_charges_remaining_steps() -> None:
    env = BAUVYawEnv(command=SetPoint(target=0.0, rate=1.0), duration=100.0, max_heading_error=5 * DEG)
    env.reset(seed=0)
    k = 0
    while True:
        obs, reward, terminated, truncated, info = env.step(np.ones(1, dtype=np.float32))
        k += 1
        if terminated or truncated:
            break
    assert terminated and not truncated
    assert abs(info["error"]) > 5 * DEG
    per_step = (info["error"] / env.error_scale) ** 2 + env.bias_weight
    bound = (env.max_heading_error / env.error_scale) ** 2
    assert reward == pytest.approx(-per_step - bound * (env.n_steps - k), rel=1e-9)
    # Staying in the episode at the bound would cost at least as much: early exit never pays.
    assert reward <= -bound * (env.n_steps - k)


def test_actions_are_clipped_and_flagged() -> None:
    a = run(gym.make("BAUVYaw-v0", scenario="ch4-A1"), [2.5] * 5)
    b = run(gym.make("BAUVYaw-v0", scenario="ch4-A1"), [1.0] * 5)
    np.testing.assert_array_equal(a[-1][0], b[-1][0])
    assert a[-1][4]["bias_saturated"] and b[-1][4]["bias_saturated"]  # both at the stop
    assert a[-1][4]["bias_deg"] == pytest.approx(60.0)
    c = run(gym.make("BAUVYaw-v0", scenario="ch4-A1"), [0.999] * 5)
    assert not c[-1][4]["bias_saturated"]


@pytest.mark.parametrize(
    "bad",
    [np.array([np.nan], np.float32), np.array([np.inf]), np.zeros(2), np.zeros((1, 1)), "left", None, [0.1, 0.2]],
)
def test_bad_actions_raise_and_leave_state_untouched(bad) -> None:
    env = gym.make("BAUVYaw-v0", scenario="ch4-A2").unwrapped
    ref = gym.make("BAUVYaw-v0", scenario="ch4-A2").unwrapped
    env.reset(seed=0)
    ref.reset(seed=0)
    env.step(np.array([0.3], np.float32))
    ref.step(np.array([0.3], np.float32))
    with pytest.raises(ValueError, match=r"shape \(1,\)|finite"):
        env.step(bad)
    o1 = env.step(np.array([-0.2], np.float32))
    o2 = ref.step(np.array([-0.2], np.float32))
    np.testing.assert_array_equal(o1[0], o2[0])
    assert o1[4] == o2[4]


def test_scalar_action_accepted() -> None:
    env = gym.make("BAUVYaw-v0").unwrapped
    env.reset(seed=0)
    env.step(0.5)
    env.step(np.float32(0.5))


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"scenario": "ch9-A1"}, ValueError, "valid: .*ch4-A1"),
        ({"observation": "full"}, ValueError, "state"),
        ({"fin_frequency": 0.0}, ValueError, "fin_frequency"),
        ({"fin_frequency": -8.0}, ValueError, "fin_frequency"),
        ({"duration": -1.0}, ValueError, "duration"),
        ({"duration": 0.01}, ValueError, "duration"),
        ({"max_bias": 2.0}, ValueError, "max_bias"),
        ({"plant_uncertainty": 1.0}, ValueError, "plant_uncertainty"),
        ({"plant_factors": {"Yv": 1.1}}, ValueError, "plant_factors: unknown plant factor.*valid"),
        ({"command": {"target": 0.2}}, ValueError, "a command dict needs a 'kind'"),
        # a tiny fin frequency makes T huge: the duration's error says where T comes from
        ({"fin_frequency": 1e-300}, ValueError, r"duration .*T = cycles_per_decision / fin_frequency"),
        ({"command": "spiral"}, ValueError, "valid: .*setpoint"),
        ({"command": {"kind": "turn", "speed": 1}}, ValueError, "valid"),
        ({"command": {"kind": "setpoint", "target": 0.1, "rate": -1}}, ValueError, "rate"),
        ({"cycles_per_decision": 0}, ValueError, "cycles_per_decision"),
        ({"wave": {"frequency": 0.0}}, ValueError, "frequency"),
        ({"fin_ofset": 0.02}, TypeError, "valid: .*fin_offset"),
    ],
)
def test_invalid_construction_lists_valid_choices(kwargs: dict, error: type, match: str) -> None:
    with pytest.raises(error, match=match):
        gym.make("BAUVYaw-v0", **kwargs)


def test_unsupported_render_mode_lists_valid_ones() -> None:
    with pytest.raises(ValueError, match="rgb_array"):
        BAUVYawEnv(render_mode="human")


def test_scenarios_fix_offset_command_and_duration() -> None:
    names = scenario_names(env_id="BAUVYaw-v0")
    assert names == [f"ch4-A{i}" for i in (1, 2, 3)] + [f"ch5-A{i}" for i in range(1, 8)] + [
        f"ch6-A{i}" for i in (1, 2, 3)
    ]
    env = gym.make("BAUVYaw-v0", scenario="ch5-A2").unwrapped
    assert env.nominal_model.params.fin_offset == 0.01
    assert env.command == SetPoint(target=10 * DEG, rate=0.2)
    nmp = gym.make("BAUVYaw-v0", scenario="ch6-A3").unwrapped
    assert nmp.nominal_model.params.fin_offset == 0.03944 and isinstance(nmp.command, Turn)
    assert not nmp.nominal_model.sampled_data().is_minimum_phase
    override = gym.make("BAUVYaw-v0", scenario="ch6-A3", duration=10.0).unwrapped
    assert override.n_steps == 80


def test_fin_offset_keyword_in_metres() -> None:
    sd = gym.make("BAUVYaw-v0", fin_offset=0.03944).unwrapped.nominal_model.sampled_data()
    assert sd.Ad.shape == (3, 3) and sd.Bd.shape == (3,) and sd.du.shape == (3,)
    assert sd.poles.shape == (3,) and sd.zeros.shape == (2,) and sd.gain < 0
    assert np.max(np.abs(sd.zeros)) > 1


def test_wave_option_changes_motion_and_is_off_by_default() -> None:
    actions = [0.0] * 24
    calm = run(gym.make("BAUVYaw-v0", scenario="ch4-A1"), actions)
    wave = {"force_amplitude": 5.0, "moment_amplitude": 0.5, "frequency": 3.0, "force_phase": 0.2}
    wavy = run(gym.make("BAUVYaw-v0", scenario="ch4-A1", wave=wave), actions)
    assert gym.make("BAUVYaw-v0").unwrapped.wave is None
    assert abs(wavy[-1][4]["psi"] - calm[-1][4]["psi"]) > 1e-4


def test_wave_at_fin_frequency_is_a_constant_sampled_disturbance() -> None:
    """Remark 2: a wave at the fin frequency adds the same vector at every sample."""
    wave = {"force_amplitude": 5.0, "moment_amplitude": 0.5, "frequency": 8.0, "force_phase": 0.7}
    env = BAUVYawEnv(scenario="ch4-A1", wave=wave)
    calm = BAUVYawEnv(scenario="ch4-A1")
    env.reset(seed=0)
    calm.reset(seed=0)
    increments = []
    for _ in range(10):
        x_wave = env.step(np.zeros(1, np.float32))[4]
        x_calm = calm.step(np.zeros(1, np.float32))[4]
        increments.append(x_wave["psi"] - x_calm["psi"])
    second_difference = np.diff(increments, 2)  # increments driven by a constant vector through Ad
    assert np.max(np.abs(np.diff(increments))) > 1e-6
    sd = env.true_model.sampled_data()
    d_wave = sd.Ew @ np.array([0.0, 1.0])
    z = np.zeros(3)
    expected = []
    for _ in range(10):
        z = sd.Ad @ z + d_wave
        expected.append(z[2])
    np.testing.assert_allclose(increments, expected, rtol=1e-9, atol=1e-15)
    assert second_difference.shape == (8,)


def broadband_wave() -> tuple[WaveDisturbance, ...]:
    """Five Pierson-Moskowitz harmonics (0.1-0.6 Hz) and one between the fin harmonics."""
    waves = wave_components(significant_height=1.0, force_per_metre=6.0, moment_per_metre=0.8, n_components=5, seed=2)
    return waves + (WaveDisturbance(1.0, 0.1, 11.0, 0.4, -0.3),)


@pytest.mark.parametrize("kwargs", [{"scenario": "ch4-A1"}, {"scenario": "ch6-A1", "plant_uncertainty": 0.4}])
def test_a_broadband_wave_is_exact_over_an_episode(kwargs: dict) -> None:
    """The env's states with a sum of wave harmonics (given as dicts) against a tight integration
    of the continuous model (2.8) with the summed wave force and moment, interval by interval."""
    waves = broadband_wave()
    env = BAUVYawEnv(wave=[dataclasses.asdict(c) for c in waves], **kwargs)
    assert env.wave == waves
    actions = 0.03 * np.sin(np.arange(40) * 0.4)
    out = run(env, actions, seed=5)
    assert len(out) == 41, "the episode must not end early for this comparison"
    params, T = env.true_model.params, env.T
    x = np.zeros(3)
    for k, a in enumerate(actions):
        beta = float(np.float32(a)) * env.max_bias
        sol = scipy.integrate.solve_ivp(
            independent_rhs(params, beta, waves), (k * T, (k + 1) * T), x, method="DOP853", rtol=1e-13, atol=1e-15
        )
        x = sol.y[:, -1]
        info = out[k + 1][4]
        got = np.array([info["v"], info["yaw_rate"], info["psi"]])
        assert np.linalg.norm(got - x) <= 1e-10 * np.linalg.norm(x), k
    # The wave moves the vehicle well beyond round-off: the comparison is not of two calm runs.
    calm = run(BAUVYawEnv(**kwargs), actions, seed=5)[-1][4]
    assert abs(calm["psi"] - out[-1][4]["psi"]) > 1e-3


def test_a_one_harmonic_wave_sequence_is_the_single_wave_bit_for_bit() -> None:
    wave = {"force_amplitude": 2.0, "moment_amplitude": 0.3, "frequency": 1.3, "force_phase": 0.2}
    actions = 0.2 * np.cos(np.arange(30) * 0.3)
    for kwargs in ({}, {"plant_uncertainty": 0.3, "observation": "output"}):
        single = run(gym.make("BAUVYaw-v0", wave=wave, duration=2.0, **kwargs), actions, seed=1)
        one = run(gym.make("BAUVYaw-v0", wave=[wave], duration=2.0, **kwargs), actions, seed=1)
        assert len(one) == len(single)
        for a, b in zip(one, single, strict=True):
            np.testing.assert_array_equal(a[0], b[0])
            assert a[1:4] == b[1:4] and a[4] == b[4]


def test_last_interval_is_consistent_with_the_step() -> None:
    env = BAUVYawEnv(scenario="ch4-A1")
    env.reset(seed=0)
    with pytest.raises(RuntimeError):
        env.last_interval()
    for _ in range(3):
        _, _, _, _, info = env.step(np.array([0.4], np.float32))
    resp = env.last_interval(9)
    assert resp.t[0] == pytest.approx(2 * env.T) and resp.t[-1] == pytest.approx(3 * env.T)
    np.testing.assert_allclose(resp.x[-1], [info["v"], info["yaw_rate"], info["psi"]], rtol=1e-10, atol=1e-14)
    assert np.mean(resp.force[:-1]) == pytest.approx(info["force"], rel=0.3)  # coarse 8-point mean


def test_render_rgb_array() -> None:
    env = gym.make("BAUVYaw-v0", scenario="ch4-A3", render_mode="rgb_array")
    env.reset(seed=0)
    for _ in range(50):
        if any(env.step(np.array([-0.3], np.float32))[2:4]):
            break
    img = env.render()
    assert img.dtype == np.uint8 and img.shape == (300, 600, 3)
    assert (img < 250).any(axis=2).sum() > 500  # lines were drawn
    assert gym.make("BAUVYaw-v0").unwrapped.render() is None


def test_step_after_truncation_raises() -> None:
    env = BAUVYawEnv(duration=0.25)
    env.reset(seed=0)
    env.step(np.zeros(1, np.float32))
    env.step(np.zeros(1, np.float32))
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(1, np.float32))


def test_reset_options_rejected() -> None:
    with pytest.raises(ValueError, match="options"):
        BAUVYawEnv().reset(seed=0, options={"x0": [0, 0, 0]})


def test_step_outcome_on_rows_equals_the_rule_on_floats() -> None:
    """The kernel's reward and termination rule evaluated on arrays of rows (vector env) and on
    floats (single env), element by element, with rows inside, on and beyond every bound of the
    envelope, and non-finite rows; the values against the documented formula."""
    task = BAUVYawTask(BAUVYawConfig(error_scale=0.2, bias_weight=0.1, max_heading_error=1.5, duration=5.0))
    rng = np.random.default_rng(5)
    bounds = np.array([1.5, 5.0, 5.0])  # |error|, |v|, |r|
    rows = rng.uniform(-1.2, 1.2, (3, 400)) * bounds[:, None]
    rows[:, :6] = bounds[:, None] * np.array([1.0, -1.0, 1.0 + 1e-15, 0.0, 2.0, -3.0])  # on / past the bounds
    rows[0, 6], rows[1, 7], rows[2, 8], rows[0, 9] = np.nan, np.inf, -np.inf, np.nan
    action = rng.uniform(-1.0, 1.0, 400)
    steps_done = rng.integers(1, task.n_steps + 1, 400)
    reward, terminated = step_outcome(rows[0], action, rows[1], rows[2], steps_done, task)
    assert terminated[6:10].all() and not terminated[:2].any() and terminated[2]
    bound = (1.5 / 0.2) ** 2
    for i in range(400):
        e, v, r = rows[:, i].tolist()
        want = step_outcome(e, float(action[i]), v, r, int(steps_done[i]), task)
        assert (reward[i] == want[0] or (math.isnan(reward[i]) and math.isnan(want[0]))) and terminated[i] == want[1], i
        inside = abs(e) <= 1.5 and abs(v) <= 5.0 and abs(r) <= 5.0
        step_cost = (e / 0.2) ** 2 + 0.1 * action[i] ** 2 if np.isfinite(rows[:, i]).all() else bound
        expected = -step_cost - (0.0 if inside else bound * (task.n_steps - steps_done[i]))
        assert want[1] == (not inside) and want[0] == pytest.approx(expected, rel=1e-12), i


# ----------------------------------------------------------------------------- settings
def test_config_defaults_are_the_registered_keywords_and_scenarios_resolve_once() -> None:
    config = BAUVYawConfig()
    registered = {"observation", "command", "duration", "fin_offset", "n_fins", "fin_frequency"}
    registered |= {"cycles_per_decision", "max_bias", "plant_uncertainty", "plant_factors", "wave", "error_scale"}
    registered |= {"bias_weight", "max_heading_error", "parameters"}
    registered |= {"sensor_noise", "sensor_bias", "measurement_delay", "bias_rate_limit"}
    assert set(BAUVYawConfig.keywords()) == registered  # plus scenario and render_mode, the env's own
    defaults = {name: getattr(config, name) for name in registered - {"command"}}
    assert gym.make("BAUVYaw-v0", **defaults).unwrapped.config == config
    assert (config.observation, config.duration, config.max_bias) == ("state", 60.0, 60 * DEG)
    assert (config.error_scale, config.bias_weight, config.max_heading_error) == (10 * DEG, 0.1, 90 * DEG)
    assert isinstance(config.command, RandomCommand) and config.fin_offset is None
    assert config.nominal_parameters.fin_offset == 0.01
    env = gym.make("BAUVYaw-v0", scenario="ch6-A3", duration=10.0).unwrapped
    assert env.config == BAUVYawConfig.from_scenario("ch6-A3", duration=10.0)
    assert env.config.fin_offset == 0.03944 and isinstance(env.config.command, Turn) and env.n_steps == 80
    # None means "not given" for command and duration (the scenario's, then the default).
    assert gym.make("BAUVYaw-v0", scenario="ch5-A2", command=None, duration=None).unwrapped.config == (
        BAUVYawConfig.from_scenario("ch5-A2")
    )


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"duration": "10"}, r"duration must be a finite real number.*'10' \(str\)"),
        ({"fin_offset": "0.01"}, r"fin_offset must be .*\(str\)"),
        ({"max_bias": "1"}, r"max_bias must be .*\(str\)"),
        ({"duration": 1e12}, r"duration must be .*\[0.125, 125000\]"),
        ({"fin_frequency": 1e9}, r"fin_frequency must be .*\(0, 100\]"),
        ({"fin_frequency": math.nan}, "fin_frequency"),
        ({"cycles_per_decision": 2.0}, r"cycles_per_decision must be an integer"),
        ({"cycles_per_decision": 10**6}, r"cycles_per_decision must be an integer in \[1, 100\]"),
        ({"n_fins": True}, r"n_fins must be an integer"),
        ({"bias_weight": math.inf}, r"bias_weight must be a finite real number in \[0, 1e\+06\]"),
        ({"bias_weight": -0.1}, "bias_weight"),
        ({"error_scale": 1e-300}, r"error_scale must be .*\[0.001, 100\]"),
        ({"max_heading_error": 0.0}, "max_heading_error"),
        ({"max_heading_error": 1e300}, "max_heading_error"),
        ({"plant_uncertainty": -0.1}, "plant_uncertainty"),
        ({"plant_uncertainty": "0.5"}, r"plant_uncertainty.*\(str\)"),
        ({"plant_factors": {"Y_v": 0.0}}, r"plant_factors\['Y_v'\] must be .*\(0, 10\]"),
        ({"plant_factors": {"Y_v": -1.2}}, r"plant_factors\['Y_v'\]"),
        ({"plant_factors": {"Y_v": "1.2"}}, r"plant_factors\['Y_v'\].*\(str\)"),
        ({"plant_factors": 1.2}, "plant_factors must be a dict"),
        ({"plant_factors": {"Y_v": 1.1}, "plant_uncertainty": 0.2}, "not both"),
        ({"wave": {"force_amplitude": "5"}}, r"wave\['force_amplitude'\].*\(str\)"),
        ({"wave": {"frequency": math.inf}}, r"wave\['frequency'\]"),
        ({"wave": {"speed": 1.0}}, "unknown wave field"),
        ({"wave": 3.0}, "wave must be"),
        ({"wave": np.array([1.0, 2.0])}, "wave must be"),
        ({"wave": []}, r"wave: a sequence must have 1 to 100 harmonics, got 0 \(no wave is wave=None\)"),
        ({"wave": [{"frequency": 1.0}] * 101}, "1 to 100 harmonics, got 101"),
        ({"wave": [{"frequency": 1.0}, {"frequency": -2.0}]}, r"wave\[1\]\['frequency'\] must be .*\(0, 1000\]"),
        ({"wave": [{"force_amplitude": 1.0}, 3.0]}, r"wave\[1\] must be a WaveDisturbance or a dict"),
        ({"wave": ({"phase": 1.0},)}, r"unknown wave\[0\] field\(s\) \['phase'\]"),
        ({"parameters": {"U": 0.7}}, "parameters must be a BAUVParameters"),
        ({"observation": 1}, "observation must be one of"),
    ],
)
def test_every_keyword_is_validated_once_with_a_clear_message(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        gym.make("BAUVYaw-v0", **kwargs)
    with pytest.raises(ValueError, match=match):
        gym.make_vec("BAUVYaw-v0", num_envs=2, **kwargs)


def test_rewards_stay_finite_at_the_extremes_of_the_documented_ranges() -> None:
    # The smallest error scale, the largest weight and bound, the longest episode: every reward
    # (the early-end charge included) is finite.
    env = gym.make("BAUVYaw-v0", error_scale=1e-3, bias_weight=1e6, max_heading_error=100.0, duration=125000.0)
    env.reset(seed=0)
    for _ in range(2000):
        _, reward, terminated, truncated, _ = env.step(np.ones(1, np.float32))
        assert math.isfinite(reward)
        if terminated or truncated:
            break
    assert terminated and reward < -1e15


# ----------------------------------------------------------------------------- episode end, inputs
def test_step_after_termination_raises_in_the_unwrapped_env() -> None:
    env = BAUVYawEnv(command=SetPoint(target=0.0, rate=1.0), max_heading_error=5 * DEG)
    env.reset(seed=0)
    while not env.step(np.ones(1, np.float32))[2]:
        pass
    with pytest.raises(RuntimeError, match="ended"):
        env.step(np.ones(1, np.float32))
    env.reset(seed=0)
    env.step(np.ones(1, np.float32))  # a new episode steps again


@pytest.mark.parametrize("kwargs", [{"plant_uncertainty": 0.5}, {"plant_uncertainty": 0.5, "cycles_per_decision": 8}])
def test_every_observation_is_inside_the_space_terminal_ones_included(kwargs: dict) -> None:
    """Random and bang-bang actions end most episodes by leaving the envelope: the terminating
    step's observation (beyond the envelope) must still lie in the declared space."""
    env = gym.make("BAUVYaw-v0", **kwargs).unwrapped
    rng = np.random.default_rng(3)
    terminated_episodes = 0
    for episode in range(150):
        obs, _ = env.reset(seed=episode)
        assert env.observation_space.contains(obs)
        while True:
            a = rng.uniform(-1, 1, 1).astype(np.float32)
            obs, _, terminated, truncated, _ = env.step(np.sign(a) if episode % 2 else a)
            assert env.observation_space.contains(obs), (episode, obs, env.observation_space.high)
            if terminated or truncated:
                terminated_episodes += terminated
                break
    assert terminated_episodes > 100


@pytest.mark.parametrize(
    "bad", ["0.5", b"0.5", np.array(["0.5"]), np.array([0.5 + 0.1j]), 0.5 + 0j, np.ma.masked_array([0.5], mask=[True])]
)
def test_non_real_actions_are_refused(bad) -> None:
    env = gym.make("BAUVYaw-v0", scenario="ch4-A1").unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match="real float array"):
        env.step(bad)
    assert env.step(np.zeros(1, np.float32))[4]["time"] == env.T  # the rejected call changed nothing


def test_numpy_integer_seeds_are_seeds() -> None:
    env = gym.make("BAUVYaw-v0", plant_uncertainty=0.3)
    a, _ = env.reset(seed=np.int64(7))
    twin = gym.make("BAUVYaw-v0", plant_uncertainty=0.3)
    np.testing.assert_array_equal(a, twin.reset(seed=7)[0])
    assert env.unwrapped.true_model.params == twin.unwrapped.true_model.params


@pytest.mark.parametrize("duration", [2.0, 5.0])
def test_spec_horizon_is_the_env_truncation_and_time_aware_observation_works(duration: float) -> None:
    from gymnasium.wrappers import TimeAwareObservation

    assert gym.make("BAUVYaw-v0").spec.max_episode_steps == 480  # the default 60 s
    assert gym.make("BAUVYaw-v0", scenario="ch6-A3").spec.max_episode_steps == 1120  # 140 s

    env = TimeAwareObservation(gym.make("BAUVYaw-v0", command=SetPoint(0.0, 1.0), duration=duration))
    n_steps = int(round(duration / 0.125))
    assert env.spec.max_episode_steps == env.unwrapped.n_steps == n_steps
    obs, _ = env.reset(seed=0)
    for k in range(1, n_steps + 1):
        obs, _, terminated, truncated, _ = env.step(np.zeros(1, np.float32))
        assert not terminated and truncated == (k == n_steps)
    assert obs[-1] == n_steps  # the wrapper's time feature counts the env's own horizon
