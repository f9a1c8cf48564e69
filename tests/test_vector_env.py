"""Native vector envs: equality with N single envs, autoreset modes, bad input, SB3 adapter, batched policies."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import auv_envs  # noqa: F401  (registers the environments)
import baselines
from auv_envs import references, scenarios
from auv_envs.models.waves import wave_components
from auv_envs.references import SetPoint, Sinusoid, Turn
from auv_envs.units import DEG
from auv_envs.vector import BAUVYawVectorEnv, DivePlaneVectorEnv
from auv_envs.vector import common as vector_common

N = 4
RTOL, ATOL = 1e-12, 1e-12  # floating-point round-off (batched matrix products)
#: Four harmonics of a Pierson-Moskowitz spectrum and one off the fin harmonics (as a dict).
BROADBAND = wave_components(significant_height=1.0, force_per_metre=8.0, moment_per_metre=1.0, n_components=4, seed=0)
BROADBAND += ({"force_amplitude": 1.0, "moment_amplitude": 0.2, "frequency": 5.5, "moment_phase": 1.0},)


def assert_info_row(vec_info: dict, i: int, info: dict, where: str) -> None:
    tracked = "X" in vec_info or "z" in vec_info  # BAUVYaw-v0 with track_position=False has no X, Y
    assert set(info) - ({"X", "Y"} if not tracked else set()) <= set(vec_info), where
    for key, value in info.items():
        if key not in vec_info and not tracked:
            continue
        assert vec_info[f"_{key}"][i], (where, key)
        np.testing.assert_allclose(
            float(vec_info[key][i]), float(value), rtol=RTOL, atol=ATOL, err_msg=f"{where} {key}"
        )


def run_against_singles(venv, singles, actions, mode: AutoresetMode, law=None, done=None) -> dict[str, Any]:
    """Step the vector env and the single envs (with Gymnasium's autoreset rule) side by side.

    ``law``: if given, the action of each step is ``actions[t] + law(last vector observation)``;
    ``done``: the rows that ended at the step before (default none). The result counts the
    terminations and truncations and holds the rows that ended at the last step (``done``).
    """
    counts: dict[str, Any] = {"terminated": 0, "truncated": 0}
    done = np.zeros(len(singles), dtype=bool) if done is None else done.copy()
    obs = None
    for t, act in enumerate(actions):
        if law is not None:
            act = (act + law(obs)).astype(np.float32)
        obs, rew, term, trunc, info = venv.step(act)
        for i, env in enumerate(singles):
            where = f"step {t} row {i}"
            if mode == AutoresetMode.NEXT_STEP and done[i]:
                o, info_i = env.reset()
                r, te, tr = 0.0, False, False
            else:
                o, r, te, tr, info_i = env.step(act[i])
                if mode == AutoresetMode.SAME_STEP and (te or tr):
                    assert info["_final_obs"][i] and info["_final_info"][i], where
                    np.testing.assert_allclose(info["final_obs"][i], o, rtol=RTOL, atol=ATOL, err_msg=where)
                    assert_info_row(info["final_info"], i, info_i, where + " final_info")
                    o, info_i = env.reset()
            np.testing.assert_allclose(obs[i], o, rtol=RTOL, atol=ATOL, err_msg=where)
            np.testing.assert_allclose(rew[i], r, rtol=RTOL, atol=ATOL, err_msg=where)
            assert (bool(term[i]), bool(trunc[i])) == (te, tr), where
            assert_info_row(info, i, info_i, where)
        counts["terminated"] += int(term.sum())
        counts["truncated"] += int(trunc.sum())
        done = term | trunc
    counts["done"] = done
    return counts


def random_actions(n_steps: int, scale: float | np.ndarray, seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [rng.uniform(-scale, scale, size=(N, 1)).astype(np.float32) for _ in range(n_steps)]


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
@pytest.mark.parametrize(
    ("env_id", "kwargs"),
    [
        # random plants and commands per row and episode
        ("BAUVYaw-v0", {"plant_uncertainty": 0.3, "duration": 2.5}),
        ("BAUVYaw-v0", {"observation": "output", "duration": 2.0, "wave": {"force_amplitude": 0.5, "frequency": 3.0}}),
        ("BAUVYaw-v0", {"scenario": "ch4-A2", "duration": 2.0, "max_heading_error": 5 * DEG}),
        ("BAUVYaw-v0", {"track_position": False, "plant_uncertainty": 0.3, "duration": 2.5}),
        (
            "BAUVYaw-v0",
            {"plant_uncertainty": 0.5, "wave": {"moment_amplitude": 0.2, "frequency": 1.3}, "duration": 2.5},
        ),
        # a broadband wave (a sum of harmonics), on the fixed plant and on drawn plants
        ("BAUVYaw-v0", {"duration": 2.0, "wave": BROADBAND}),
        ("BAUVYaw-v0", {"plant_uncertainty": 0.5, "wave": list(BROADBAND), "duration": 2.5}),
        # random plants, speeds and depth commands per row and episode
        ("DivePlane-v0", {"plant_uncertainty": 0.3, "speed": (1.0, 2.5), "duration": 3.0, "max_depth_error": 0.5}),
        ("DivePlane-v0", {"scenario": "ch3-A3", "duration": 2.0}),
        ("DivePlane-v0", {"depth": {"kind": "sinusoid", "amplitude": 2.0, "angular_frequency": 3.0}, "duration": 2.0}),
    ],
)
def test_trajectories_equal_single_envs_across_autoresets(mode: AutoresetMode, env_id: str, kwargs: dict) -> None:
    venv = gym.make_vec(env_id, num_envs=N, autoreset_mode=mode, **kwargs)
    single_kwargs = {k: v for k, v in kwargs.items() if k != "track_position"}
    singles = [gym.make(env_id, **single_kwargs) for _ in range(N)]
    obs, info = venv.reset(seed=100)  # Gymnasium's convention: row i gets seed 100 + i
    for i, env in enumerate(singles):
        o, info_i = env.reset(seed=100 + i)
        np.testing.assert_array_equal(obs[i], o)
        assert_info_row(info, i, info_i, f"reset row {i}")
    counts = run_against_singles(venv, singles, random_actions(60, 0.6 if env_id == "BAUVYaw-v0" else 1.0), mode)
    # Episodes ended (the first case: both ways) and rows were reset from their own generators.
    assert counts["terminated"] + counts["truncated"] > 0, counts
    if "plant_uncertainty" in kwargs:
        assert counts["terminated"] > 0 and counts["truncated"] > 0, counts
    if env_id == "BAUVYaw-v0":
        # Each row's current true plant (built from its factors on access) is the single env's.
        assert [m.params for m in venv.true_models] == [env.unwrapped.true_model.params for env in singles]
        assert venv.plant_build_fallbacks == 0


def test_per_row_commands_plants_and_seed_list() -> None:
    commands = [SetPoint(target=0.3, rate=0.5), Sinusoid(amplitude=0.2), "random", {"kind": "turn", "rate": 0.05}]
    factors = [None, {"Y_v": 1.2, "f_b": 0.8}, {"N_r": 0.7}, {}]
    venv = BAUVYawVectorEnv(N, command=commands, plant_factors=factors, duration=3.0)
    singles = [
        gym.make("BAUVYaw-v0", command=c, plant_factors=f or None, duration=3.0)
        for c, f in zip(commands, factors, strict=True)
    ]
    obs, _ = venv.reset(seed=[7, 8, 123, 5])
    for i, (env, s) in enumerate(zip(singles, [7, 8, 123, 5], strict=True)):
        np.testing.assert_array_equal(obs[i], env.reset(seed=s)[0])
    run_against_singles(venv, singles, random_actions(10, 0.3, seed=1), AutoresetMode.NEXT_STEP)
    # None entries keep the row's generator: as a single env reset without a seed.
    obs, _ = venv.reset(seed=[None, 9, None, None])
    for i, env in enumerate(singles):
        np.testing.assert_array_equal(obs[i], env.reset(seed=9 if i == 1 else None)[0])
    assert isinstance(venv.episode_commands[0], SetPoint) and isinstance(venv.episode_commands[3], Turn)
    assert venv.true_models[1].params.Y_v == pytest.approx(1.2 * venv.nominal_model.params.Y_v)
    run_against_singles(venv, singles, random_actions(30, 0.3, seed=1), AutoresetMode.NEXT_STEP)
    # The observation bounds cover every row's command.
    highs = np.max([e.observation_space.high for e in singles], axis=0)
    np.testing.assert_array_equal(venv.single_observation_space.high, highs)


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_long_episodes_cross_reference_chunks(mode: AutoresetMode) -> None:
    # Episodes of 80 steps read r(kT) across several REFERENCE_CHUNK boundaries, some rows restart
    # while others fetch their next chunk, and every command kind and option is evaluated.
    commands = [
        SetPoint(target=0.3, rate=0.5, delay=1, ramp_step=0.01, ramp_cap=None),
        Sinusoid(amplitude=0.2, angular_frequency=0.7, ramp_rate=0.3, phase=0.2),
        Turn(rate=-0.05, final=-0.2),
        "random",
    ]
    kwargs = {"duration": 10.0, "max_heading_error": 3.0}
    venv = BAUVYawVectorEnv(N, command=commands, autoreset_mode=mode, **kwargs)
    singles = [gym.make("BAUVYaw-v0", command=c, **kwargs) for c in commands]
    obs, _ = venv.reset(seed=[1, 2, 3, 4])
    for env, s in zip(singles, [1, 2, 3, 4], strict=True):
        env.reset(seed=s)
    gain = np.sign(venv.nominal_model.sampled_data().gain) / venv.max_bias
    state = {"obs": obs}

    def heading_pd(last):  # keeps the open-loop unstable heading near the reference
        o = state["obs"] if last is None else last
        return np.clip(gain * (3.0 * (o[:, 3] - o[:, 2]) - 6.0 * o[:, 1]), -0.9, 0.9)[:, None]

    steps = 2 * int(round(10.0 / venv.T)) + 5
    assert steps > 4 * references.REFERENCE_CHUNK
    counts = run_against_singles(venv, singles, random_actions(steps, 0.05, seed=2), mode, law=heading_pd)
    assert counts["truncated"] >= N and counts["terminated"] == 0, counts


def test_rows_restarted_at_different_times_refill_their_chunks_correctly() -> None:
    # Rows restarted mid-episode read their chunks out of step with the others: each refill then
    # also takes the rows past REFILL_WITH samples, and every row must still read its own r(kT).
    kwargs = {"duration": 10.0, "max_heading_error": 3.0}
    venv = BAUVYawVectorEnv(N, **kwargs)  # random commands: every kind
    singles = [gym.make("BAUVYaw-v0", **kwargs) for _ in range(N)]
    obs, _ = venv.reset(seed=11)
    for i, env in enumerate(singles):
        env.reset(seed=11 + i)
    gain = np.sign(venv.nominal_model.sampled_data().gain) / venv.max_bias
    noise = random_actions(75, 0.05, seed=4)
    for t in range(75):
        if t in (5, 13, 22, 40):
            i = t % N
            mask = np.zeros(N, dtype=bool)
            mask[i] = True
            obs, _ = venv.reset(options={"reset_mask": mask})
            np.testing.assert_array_equal(obs[i], singles[i].reset()[0])
        act = noise[t] + np.clip(gain * (3.0 * (obs[:, 3] - obs[:, 2]) - 6.0 * obs[:, 1]), -0.9, 0.9)[:, None]
        obs, rew, term, trunc, _ = venv.step(act.astype(np.float32))
        for i, env in enumerate(singles):
            o, r, te, tr, _ = env.step(act[i].astype(np.float32))
            np.testing.assert_allclose(obs[i], o, rtol=RTOL, atol=ATOL, err_msg=f"step {t} row {i}")
            np.testing.assert_allclose(rew[i], r, rtol=RTOL, atol=ATOL, err_msg=f"step {t} row {i}")
            assert (bool(term[i]), bool(trunc[i])) == (te, tr) == (False, False)


def test_uniform_streams_refill_keep_each_generators_order() -> None:
    # Many short random episodes: each row's buffered draws run out and are refilled.
    venv = BAUVYawVectorEnv(N, plant_uncertainty=0.3, duration=0.25, autoreset_mode="SameStep")
    singles = [gym.make("BAUVYaw-v0", plant_uncertainty=0.3, duration=0.25) for _ in range(N)]
    venv.reset(seed=50)
    for i, env in enumerate(singles):
        env.reset(seed=50 + i)
    per_reset = 12 + 4  # plant factors, then the command
    steps = 2 * vector_common.STREAM_BUFFER // per_reset * 2 + 3
    run_against_singles(venv, singles, random_actions(steps, 0.3, seed=3), AutoresetMode.SAME_STEP)

    streams = vector_common.UniformStreams(3, length=8)
    streams.seed(0, 5)
    streams.seed(2, 6)
    got: dict[int, list[float]] = {0: [], 1: [], 2: []}
    for rows, count in [([0, 2], 3), ([2], 5), ([0, 1, 2], 8), ([0], 2), ([0, 2], 7)]:
        u = streams.draw(np.array(rows), count)
        assert u.shape == (len(rows), count)
        for j, i in enumerate(rows):
            got[i].extend(u[j])
    for i, seed in [(0, 5), (2, 6)]:
        np.testing.assert_array_equal(got[i], np.random.default_rng(seed).random(len(got[i])))
    with pytest.raises(ValueError, match=r"count must be in \[0, 8\]"):
        streams.draw(np.array([0]), 9)


@pytest.mark.parametrize(("env_id", "cls"), [("BAUVYaw-v0", BAUVYawVectorEnv), ("DivePlane-v0", DivePlaneVectorEnv)])
def test_make_vec_returns_native_env(env_id: str, cls: type) -> None:
    venv = gym.make_vec(env_id, num_envs=8)
    assert type(venv) is cls and venv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    single = gym.make(env_id)
    assert venv.single_observation_space == single.observation_space
    assert venv.single_action_space == single.action_space and venv.action_space.shape == (8, 1)
    obs, _ = venv.reset(seed=0)
    assert venv.observation_space.contains(obs)
    with pytest.raises(ValueError, match=r"shape \(8, 1\)"):
        venv.step(np.zeros((8, 2)))
    with pytest.raises(ValueError, match="finite"):
        venv.step(np.full((8, 1), np.nan))


def test_make_vec_returns_native_env_with_declared_autoreset_mode() -> None:
    venv = gym.make_vec("BAUVYaw-v0", num_envs=8)
    assert type(venv) is BAUVYawVectorEnv
    assert venv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert venv.observation_space.shape == (8, 5) and venv.action_space.shape == (8, 1)
    assert venv.single_observation_space == gym.make("BAUVYaw-v0").observation_space
    assert gym.make_vec("BAUVYaw-v0", num_envs=2, autoreset_mode="SameStep").metadata["autoreset_mode"] == (
        AutoresetMode.SAME_STEP
    )
    sync = gym.make_vec("BAUVYaw-v0", num_envs=2, vectorization_mode="sync")
    assert isinstance(sync, gym.vector.SyncVectorEnv)
    obs, _ = venv.reset(seed=0)
    assert venv.observation_space.contains(obs)


@pytest.mark.parametrize("env_id", ["BAUVYaw-v0", "DivePlane-v0"])
def test_return_info_false_gives_the_same_trajectories_without_info(env_id: str) -> None:
    full = gym.make_vec(env_id, num_envs=N, autoreset_mode="SameStep", duration=1.0)
    bare = gym.make_vec(env_id, num_envs=N, autoreset_mode="SameStep", duration=1.0, return_info=False)
    np.testing.assert_array_equal(full.reset(seed=1)[0], bare.reset(seed=1)[0])
    assert bare.reset(seed=1)[1] == {}
    if env_id == "BAUVYaw-v0":  # without info, nothing shows X, Y: the position integral is skipped
        assert full.track_position and not bare.track_position
    for act in random_actions(int(round(1.0 / full.T)), 0.5):
        o1, r1, te1, tr1, info1 = full.step(act)
        o2, r2, te2, tr2, info2 = bare.step(act)
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_array_equal(r1, r2)
        assert (te1 == te2).all() and (tr1 == tr2).all()
        assert set(info2) <= {"final_obs", "_final_obs", "final_info", "_final_info"}
    assert tr2.all() and all(np.array_equal(a, b) for a, b in zip(info1["final_obs"], info2["final_obs"], strict=True))


@pytest.mark.parametrize("mode", ["SameStep", "NextStep"])
@pytest.mark.parametrize("env_id", ["BAUVYaw-v0", "DivePlane-v0"])
def test_returned_arrays_are_fresh(env_id: str, mode: str) -> None:
    """The envs reuse work buffers: no returned array may alias another, a later step's, or the state
    (the resets inside a step included: every episode of 1 s ends within the loop)."""
    venv = gym.make_vec(env_id, num_envs=N, autoreset_mode=mode, duration=1.0)
    twin = gym.make_vec(env_id, num_envs=N, autoreset_mode=mode, duration=1.0)
    venv.reset(seed=3)
    twin.reset(seed=3)
    previous: list[np.ndarray] = []
    for act in random_actions(3 * int(round(1.0 / venv.T)), 0.5):
        obs, reward, terminated, truncated, info = venv.step(act)
        np.testing.assert_array_equal(obs, twin.step(act)[0])  # the scribbles below did not feed back
        arrays = [obs, reward, terminated, truncated]
        arrays += [v for k, v in info.items() if not k.startswith("_") and not k.startswith("final")]
        for i, a in enumerate(arrays):
            assert not any(np.shares_memory(a, b) for b in arrays[i + 1 :] + previous), i
        for a in arrays:
            a[...] = 1
        previous = arrays
    assert obs.shape == (N, venv.single_observation_space.shape[0]) and obs.dtype == np.float32


@pytest.mark.parametrize("mode", ["SameStep", "NextStep"])
@pytest.mark.parametrize("env_id", ["BAUVYaw-v0", "DivePlane-v0"])
def test_positions_handed_out_keep_their_values_through_resets(env_id: str, mode: str) -> None:
    """info's position arrays (and a SameStep final_info's) keep their step's values through the
    autoresets of later steps and a reset() after them: the envs write a new position array at a
    reset once the old one has been handed out."""
    venv = gym.make_vec(env_id, num_envs=N, autoreset_mode=mode, duration=1.0)
    venv.reset(seed=3)
    handed_out: list[tuple[np.ndarray, np.ndarray]] = []  # (the array, a copy of it when returned)
    ended = 0
    for act in random_actions(3 * int(round(1.0 / venv.T)), 0.5):
        _, _, terminated, truncated, info = venv.step(act)
        ended += int((terminated | truncated).sum())
        sources = [info] + ([info["final_info"]] if "final_info" in info else [])
        handed_out += [(d[key], d[key].copy()) for d in sources for key in ("X", "Y") if key in d]
        if "final_info" in info:  # the vehicle runs ahead at U > 0: the episode's last X is not the reset's 0
            assert (info["final_info"]["X"][info["_final_info"]] > 0.0).all()
    venv.reset()
    assert ended >= N and handed_out
    for array, value in handed_out:
        np.testing.assert_array_equal(array, value)


def test_time_limit_and_max_episode_steps_inside() -> None:
    venv = gym.make_vec("BAUVYaw-v0", num_envs=2, command=SetPoint(0.1, 0.5), max_episode_steps=5)
    single = gym.make("BAUVYaw-v0", command=SetPoint(0.1, 0.5), max_episode_steps=5)
    venv.reset(seed=0)
    single.reset(seed=0)
    a = np.zeros((2, 1), dtype=np.float32)
    for k in range(1, 6):
        _, _, term, trunc, info = venv.step(a)
        _, _, te, tr, _ = single.step(a[0])
        assert list(trunc) == [tr, tr] == [k == 5] * 2 and not term.any() and not te
    _, rew, term, trunc, info = venv.step(a)  # NextStep: the reset step
    assert list(rew) == [0.0, 0.0] and not (term.any() or trunc.any()) and list(info["time"]) == [0.0, 0.0]


def test_disabled_autoreset_and_partial_reset() -> None:
    venv = BAUVYawVectorEnv(2, command=SetPoint(0.1, 0.5), duration=0.25, autoreset_mode="Disabled")
    venv.reset(seed=0)
    a = np.zeros((2, 1), dtype=np.float32)
    venv.step(a)
    _, _, _, trunc, _ = venv.step(a)
    assert trunc.all()
    with pytest.raises(RuntimeError, match="reset_mask"):
        venv.step(a)
    obs, info = venv.reset(options={"reset_mask": np.array([True, False])})
    assert info["_time"].tolist() == [True, False] and info["time"][0] == 0.0
    with pytest.raises(RuntimeError, match=r"rows \[1\]"):
        venv.step(a)
    venv.reset(options={"reset_mask": np.array([False, True])})
    venv.step(a)
    with pytest.raises(ValueError, match="reset_mask"):
        venv.reset(options={"reset_mask": [True, True]})
    with pytest.raises(ValueError, match="only the option"):
        venv.reset(options={"foo": 1})


@pytest.mark.parametrize(
    ("action", "match"),
    [
        (np.zeros((3, 1)), r"shape \(4, 1\)"),
        (np.zeros((4, 2)), r"shape \(4, 1\)"),
        (np.zeros(4)[None], r"shape \(4, 1\)"),
        (np.array([[0.0], [np.nan], [0.0], [0.0]]), r"finite.*\(4, 1\).*\[1\]"),
        (np.array([[0.0], [0.0], [np.inf], [0.0]]), r"finite.*\[2\]"),
        ("left", r"float array of shape \(4, 1\)"),
    ],
)
def test_bad_actions_raise_and_leave_state_untouched(action, match: str) -> None:
    venv = BAUVYawVectorEnv(N, plant_uncertainty=0.2)
    twin = BAUVYawVectorEnv(N, plant_uncertainty=0.2)
    venv.reset(seed=3)
    twin.reset(seed=3)
    good = np.full((N, 1), 0.2, dtype=np.float32)
    venv.step(good)
    twin.step(good)
    with pytest.raises(ValueError, match=match):
        venv.step(action)
    np.testing.assert_array_equal(venv.step(good)[0], twin.step(good)[0])


@pytest.mark.parametrize(("env_id", "flag"), [("BAUVYaw-v0", "bias_saturated"), ("DivePlane-v0", "fin_saturated")])
def test_clipping_and_saturation_flags_as_in_the_single_env(env_id: str, flag: str) -> None:
    actions = np.array([[3.0], [-1.0], [np.float32(1 - 1e-7)], [0.5], [-7.0]], dtype=np.float32)
    venv = gym.make_vec(env_id, num_envs=len(actions))
    singles = [gym.make(env_id).unwrapped for _ in actions]
    venv.reset(seed=0)
    _, rew, _, _, info = venv.step(actions)
    for i, env in enumerate(singles):
        env.reset(seed=i)
        _, r, _, _, info_i = env.step(actions[i])
        assert info[flag][i] == info_i[flag], (i, actions[i])
        assert info[env.signal_names["control"]][i] == info_i[env.signal_names["control"]]
    assert info[flag].tolist() == [True, True, True, False, True]


def test_invalid_construction() -> None:
    with pytest.raises(ValueError, match="num_envs"):
        BAUVYawVectorEnv(0)
    with pytest.raises(ValueError, match="autoreset_mode"):
        BAUVYawVectorEnv(2, autoreset_mode="sometimes")
    with pytest.raises(ValueError, match="2 entries"):
        BAUVYawVectorEnv(2, command=["random"])
    with pytest.raises(ValueError, match="not both"):
        BAUVYawVectorEnv(2, plant_factors=[{}, {}], plant_uncertainty=0.1)
    with pytest.raises(ValueError, match="unknown plant factor"):
        BAUVYawVectorEnv(2, plant_factors=[{"mass": 2.0}, {}])
    with pytest.raises(TypeError, match="unknown keyword"):
        BAUVYawVectorEnv(2, speed=3.0)
    with pytest.raises(ValueError, match="does not render"):
        BAUVYawVectorEnv(2, render_mode="rgb_array")


def test_bauv_policy_view_is_the_task_not_a_constructed_env() -> None:
    """``venv.single_env`` of the BAUV vector env is the task (what policies read), not a gym env."""
    venv = gym.make_vec("BAUVYaw-v0", num_envs=N, observation="output", scenario="ch6-A1")
    single = gym.make("BAUVYaw-v0", observation="output", scenario="ch6-A1").unwrapped
    view = venv.single_env
    assert not isinstance(view, gym.Env) and view.unwrapped is view
    assert view.spec.id == "BAUVYaw-v0" and view.signal_names == single.signal_names
    assert (view.T, view.max_bias, view.control_limit) == (single.T, single.max_bias, single.control_limit)
    assert view.observation_fields == single.observation_fields == ("psi", "psi_cmd", "psi_ref")
    assert view.observation_space == single.observation_space and view.action_space == single.action_space
    assert view.nominal_model.params == single.nominal_model.params
    policy = baselines.make("indirect-adaptive", view, **dict(scenarios.get_scenario("ch6-A1").design))
    reference = baselines.make("indirect-adaptive", single, **dict(scenarios.get_scenario("ch6-A1").design))
    obs, _ = venv.reset(seed=4)
    np.testing.assert_array_equal(policy.predict(obs)[0][:1], reference.predict(single.reset(seed=4)[0][None])[0])


# ----------------------------------------------------------------------------- batched policies
def policy_rows_match(name: str, env_kwargs: dict, n_steps: int = 40, env_id: str = "BAUVYaw-v0") -> None:
    """One policy batched over the vector env's rows == one policy per single env, one at a time."""
    venv = gym.make_vec(env_id, num_envs=N, autoreset_mode="SameStep", **env_kwargs)
    singles = [gym.make(env_id, **env_kwargs) for _ in range(N)]
    try:
        batched = baselines.make(name, venv.single_env)
    except (TypeError, ValueError) as err:
        pytest.skip(f"{name} does not apply to {env_id} {env_kwargs}: {err}")
    single_policies = [baselines.make(name, env) for env in singles]
    obs, _ = venv.reset(seed=50)
    single_obs = [env.reset(seed=50 + i)[0] for i, env in enumerate(singles)]
    starts = np.ones(N, dtype=bool)
    for t in range(n_steps):
        actions, _ = batched.predict(obs, episode_start=starts)
        for i, pol in enumerate(single_policies):
            a_i, _ = pol.predict(single_obs[i][None], episode_start=starts[i : i + 1])
            np.testing.assert_allclose(actions[i], a_i[0], rtol=1e-12, atol=1e-12, err_msg=f"{name} step {t} row {i}")
        obs, _, term, trunc, _ = venv.step(actions)
        starts = term | trunc
        for i, env in enumerate(singles):
            o, _, te, tr, _ = env.step(actions[i])
            single_obs[i] = env.reset()[0] if (te or tr) else o
            np.testing.assert_allclose(obs[i], single_obs[i], rtol=RTOL, atol=ATOL)


@pytest.mark.parametrize("observation", ["state", "output"])
def test_batched_heading_pd_equals_one_env_at_a_time(observation: str) -> None:
    # Short episodes so that rows restart (episode_start) at different times.
    policy_rows_match("heading-pd", {"observation": observation, "plant_uncertainty": 0.3, "duration": 2.0})


@pytest.mark.parametrize("name", [n for n in baselines.names() if n != "heading-pd"])
def test_batched_baselines_equal_one_env_at_a_time(name: str) -> None:
    settings = [
        ("BAUVYaw-v0", {"observation": "state", "plant_uncertainty": 0.2, "duration": 2.0}),
        ("BAUVYaw-v0", {"observation": "output", "plant_uncertainty": 0.2, "duration": 2.0}),
        ("DivePlane-v0", {"plant_uncertainty": 0.2, "speed": (1.5, 2.5), "duration": 0.6}),
    ]
    for env_id, kwargs in settings:
        try:
            policy_rows_match(name, kwargs, 24, env_id)
            return
        except pytest.skip.Exception:
            continue
    pytest.skip(f"{name} applies to none of {settings}")


# ----------------------------------------------------------------------------- stable-baselines3
def test_sb3_adapter_matches_dummy_vec_env() -> None:
    from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

    from auv_envs.vector.sb3 import make_sb3_vec_env

    kwargs = {"duration": 2.0, "plant_uncertainty": 0.2, "max_heading_error": 10 * DEG}
    native = make_sb3_vec_env("BAUVYaw-v0", N, seed=11, monitor=False, info_keys=("psi", "time"), **kwargs)
    dummy = DummyVecEnv([lambda: gym.make("BAUVYaw-v0", **kwargs) for _ in range(N)])
    dummy.seed(11)
    assert isinstance(native, VecEnv) and native.num_envs == N
    assert native.observation_space == dummy.observation_space and native.action_space == dummy.action_space
    np.testing.assert_array_equal(native.reset(), dummy.reset())
    seen = {"terminated": 0, "truncated": 0}
    scale = np.array([[0.01], [0.01], [0.8], [0.8]])  # rows 0-1 reach the time limit, 2-3 the error bound
    for t, act in enumerate(random_actions(40, scale, seed=2)):
        obs, rew, done, infos = native.step(act)
        obs2, rew2, done2, infos2 = dummy.step(act)
        np.testing.assert_allclose(obs, obs2, rtol=RTOL, atol=ATOL, err_msg=f"step {t}")
        np.testing.assert_allclose(rew, rew2, rtol=1e-6, err_msg=f"step {t}")  # SB3 rewards are float32
        assert rew.dtype == rew2.dtype and done.dtype == done2.dtype
        np.testing.assert_array_equal(done, done2)
        for i in range(N):
            assert infos[i]["TimeLimit.truncated"] == infos2[i]["TimeLimit.truncated"], (t, i)
            assert infos[i]["psi"] == pytest.approx(infos2[i]["psi"], rel=RTOL, abs=ATOL)
            if done[i]:
                np.testing.assert_allclose(infos[i]["terminal_observation"], infos2[i]["terminal_observation"])
                seen["truncated" if infos[i]["TimeLimit.truncated"] else "terminated"] += 1
                # Same-step reset: the returned observation is the next episode's first one.
                assert obs[i][-1] == 0.0 and native.reset_infos[i]["time"] == 0.0
            else:
                assert "terminal_observation" not in infos[i]
    assert seen["terminated"] > 0 and seen["truncated"] > 0, seen


def test_sb3_adapter_contract_and_ppo_smoke() -> None:
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor

    from auv_envs.vector.sb3 import SB3VecEnvAdapter, make_sb3_vec_env

    with pytest.raises(ValueError, match="SameStep"):
        SB3VecEnvAdapter(BAUVYawVectorEnv(2))
    with pytest.raises(ValueError, match="native vector env"):
        make_sb3_vec_env("Pendulum-v1", 2)
    venv = make_sb3_vec_env("BAUVYaw-v0", 8, seed=0, duration=1.0)
    assert isinstance(venv, VecMonitor)
    assert venv.get_attr("T") == [0.125] * 8 and venv.env_is_wrapped(gym.Wrapper) == [False] * 8
    torch.set_num_threads(1)
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=256)
    assert model.num_timesteps == 256
    assert len(model.ep_info_buffer) > 0  # VecMonitor episodes (8 steps each) reached the logger


def test_sb3_adapter_for_dive_plane_time_limit() -> None:
    from auv_envs.vector.sb3 import make_sb3_vec_env

    venv = make_sb3_vec_env("DivePlane-v0", 2, seed=5, monitor=False, depth=1.0, duration=0.2)
    single = gym.make("DivePlane-v0", depth=1.0, duration=0.2)
    obs = venv.reset()
    np.testing.assert_array_equal(obs[1], single.reset(seed=6)[0])
    act = np.full((2, 1), 0.3, dtype=np.float32)
    for k in range(4):
        obs, _, done, infos = venv.step(act)
        o, _, te, tr, _ = single.step(act[1])
        assert done.tolist() == [k == 3] * 2 and (te, tr) == (False, k == 3)
    assert infos[1]["TimeLimit.truncated"] and np.allclose(infos[1]["terminal_observation"], o, rtol=RTOL, atol=ATOL)
    np.testing.assert_array_equal(obs[1], single.reset()[0])  # same-step reset from the row's generator


# ----------------------------------------------------------------------------- episode end, inputs (BAUV)
def test_bauv_step_before_reset_is_refused_at_the_first_step() -> None:
    venv = BAUVYawVectorEnv(N)
    with pytest.raises(RuntimeError, match=r"reset\(\)"):
        venv.step(np.zeros((N, 1), np.float32))
    venv.reset(seed=0)
    venv.step(np.zeros((N, 1), np.float32))


def test_bauv_vector_observations_inside_the_space_with_random_and_bang_bang_actions() -> None:
    venv = BAUVYawVectorEnv(256, plant_uncertainty=0.5, autoreset_mode="SameStep")
    obs, _ = venv.reset(seed=0)
    rng = np.random.default_rng(2)
    ended = 0
    for t in range(150):
        a = rng.uniform(-1, 1, (256, 1)).astype(np.float32)
        obs, _, term, _, info = venv.step(np.sign(a) if t % 2 else a)
        assert venv.observation_space.contains(obs), t
        for i in np.flatnonzero(term):
            assert venv.single_observation_space.contains(info["final_obs"][i]), (t, i, info["final_obs"][i])
        ended += int(term.sum())
    assert ended > 500


@pytest.mark.parametrize(
    "bad", [np.full((N, 1), "0.5"), np.full((N, 1), 0.5 + 0j), np.ma.masked_array(np.zeros((N, 1)), mask=True), b"00"]
)
def test_bauv_vector_refuses_non_real_actions(bad) -> None:
    venv = BAUVYawVectorEnv(N)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match="real float array"):
        venv.step(bad)
    assert venv.step(np.zeros((N, 1), np.float32))[4]["time"].tolist() == [venv.T] * N


def test_bauv_vector_seed_requests_are_validated_before_any_row_is_reseeded() -> None:
    venv, twin = BAUVYawVectorEnv(N, plant_uncertainty=0.3), BAUVYawVectorEnv(N, plant_uncertainty=0.3)
    venv.reset(seed=3)
    twin.reset(seed=3)
    for bad, match in [(1.5, "seed must be None, a non-negative integer"), ([10, 11, -1, 13], r"entries \[2\]")]:
        with pytest.raises(ValueError, match=match):
            venv.reset(seed=bad)
    # Nothing was reseeded: the next unseeded episodes are the twin's.
    np.testing.assert_array_equal(venv.reset()[0], twin.reset()[0])
    assert [m.params for m in venv.true_models] == [m.params for m in twin.true_models]
    # numpy integers are seeds, as for the single env.
    np.testing.assert_array_equal(venv.reset(seed=np.int64(9))[0], twin.reset(seed=9)[0])
    np.testing.assert_array_equal(venv.reset(seed=list(np.arange(4)))[0], twin.reset(seed=[0, 1, 2, 3])[0])


def test_a_broadband_wave_is_the_same_with_and_without_the_oscillator_table(monkeypatch: pytest.MonkeyPatch) -> None:
    """A wave sum's (sin, cos) pairs are read from a per-step table (short episodes) or evaluated at
    every step (long ones): the same trajectories, single and vector, to round-off."""
    from auv_envs.tasks import bauv_yaw_rows

    kwargs = {"duration": 3.0, "wave": BROADBAND, "plant_uncertainty": 0.2}
    actions = random_actions(20, 0.3, seed=3)  # within the 24 steps of the episode

    def rollout() -> list[np.ndarray]:
        venv, single = BAUVYawVectorEnv(N, **kwargs), gym.make("BAUVYaw-v0", **kwargs)
        out = [venv.reset(seed=8)[0], single.reset(seed=8)[0]]
        for a in actions:
            out += [venv.step(a)[4]["psi"], np.array(single.step(a[0])[4]["psi"])]
        assert (venv.unwrapped._rows.wave_table is None) == (bauv_yaw_rows.WAVE_TABLE_ENTRIES == 0)
        return out

    with_table = rollout()
    monkeypatch.setattr(bauv_yaw_rows, "WAVE_TABLE_ENTRIES", 0)
    for got, want in zip(rollout(), with_table, strict=True):
        np.testing.assert_allclose(got, want, rtol=RTOL, atol=ATOL)


@pytest.mark.parametrize(
    ("env_id", "kwargs"),
    [
        ("BAUVYaw-v0", {"plant_uncertainty": 0.3, "sensor_noise": {"psi": 0.01}, "duration": 2.5}),
        (
            "DivePlane-v0",
            {"plant_uncertainty": 0.3, "speed": (1.0, 2.5), "sensor_noise": {"z": 0.05}, "duration": 3.0},
        ),
    ],
)
def test_reseeding_some_rows_voids_their_episodes_drawn_ahead(env_id: str, kwargs: dict) -> None:
    """The vector envs draw the next episodes of many rows at once, ahead of their resets; a row
    reseeded in between starts from its new seed, the others keep the episodes drawn ahead."""
    venv = gym.make_vec(env_id, num_envs=N, **kwargs)
    singles = [gym.make(env_id, **kwargs) for _ in range(N)]
    venv.reset(seed=100)
    for i, env in enumerate(singles):
        env.reset(seed=100 + i)
    scale = 0.6 if env_id == "BAUVYaw-v0" else 1.0
    done = run_against_singles(venv, singles, random_actions(30, scale), AutoresetMode.NEXT_STEP)["done"]
    # A reset of row 0 alone draws the next episodes of every row ahead; then rows 1 and 2 restart
    # with new seeds, row 3 without one, and row 0 runs on (or restarts, if it just ended).
    obs, info = venv.reset(options={"reset_mask": np.array([True, False, False, False])})
    o, info_0 = singles[0].reset()
    np.testing.assert_array_equal(obs[0], o)
    assert_info_row(info, 0, info_0, "reset row 0")
    done[0] = False
    mask = np.array([False, True, True, True])
    obs, info = venv.reset(seed=[None, 7, 8, None], options={"reset_mask": mask})
    for i, seed in ((1, 7), (2, 8), (3, None)):
        o, info_i = singles[i].reset(seed=seed)
        np.testing.assert_array_equal(obs[i], o)
        assert_info_row(info, i, info_i, f"reset row {i}")
    run_against_singles(venv, singles, random_actions(40, scale, seed=1), AutoresetMode.NEXT_STEP, done=done & ~mask)
