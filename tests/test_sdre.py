"""SDRE policies of chapter 3: CARE solver, satsin, fallbacks, batching, and the section 3.4 claims."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg

import baselines
from auv_envs.envs.bauv_yaw import BAUVYawEnv
from auv_envs.envs.dive_plane import DivePlaneEnv
from auv_envs.models.remus import dynamics_coefficients, sdc_form, trim
from auv_envs.units import DEG
from baselines.riccati import solve_care, solve_care_scipy
from baselines.sdre import satsin, satsin_interval_mean, satsin_ratio


def closed_loop(envs: list[DivePlaneEnv], controller: str, design: dict, seed: int = 0) -> list[dict[str, np.ndarray]]:
    """Run the envs in lockstep with ONE batched policy (rows = envs); per-env histories."""
    policy = baselines.make(controller, envs[0], **design)
    obs = np.stack([env.reset(seed=seed)[0] for env in envs])
    keys = ("time", "z", "reference", "w", "q", "theta", "fin_angle", "fin_saturated")
    hist = [{k: [] for k in keys} for _ in envs]
    done = np.zeros(len(envs), dtype=bool)
    while not done.all():
        actions, _ = policy.predict(obs)
        for i, env in enumerate(envs):
            if done[i]:
                continue
            obs[i], _, terminated, truncated, info = env.step(actions[i])
            for k in keys:
                hist[i][k].append(info[k])
            done[i] = terminated or truncated
    out = [{k: np.array(v) for k, v in h.items()} for h in hist]
    for h in out:
        h["diagnostics"] = dict(policy.diagnostics)
    return out


def settling_time(h: dict[str, np.ndarray], band: float = 0.02) -> float:
    """Last time with |z - z_r| > band |z_r| (inf if still outside at the end)."""
    e = np.abs(h["z"] - h["reference"])
    outside = np.flatnonzero(e > band * abs(h["reference"][-1]))
    if outside.size == 0:
        return 0.0
    return math.inf if outside[-1] == e.size - 1 else float(h["time"][outside[-1] + 1])


def scenario_envs(*names: str, **overrides) -> list[DivePlaneEnv]:
    return [DivePlaneEnv(scenario=n, **overrides) for n in names]


# ----------------------------------------------------------------------------- CARE solver
def sdc_pairs(rng: np.random.Generator, n: int, constrained: bool):
    c = dynamics_coefficients(DivePlaneEnv(depth=1.0).nominal_model.params)
    X = rng.normal(size=(n, 4)) * [0.3, 0.5, 2.0, 0.5]
    s = sdc_form(X, c)
    N = 6 if constrained else 5
    A = np.zeros((n, N, N))
    A[:, :4, :4] = s.A
    A[:, 4, 2] = 1.0
    Q = np.zeros((n, N, N))
    Q[:, :5, :5] = 100.0 * np.eye(5)
    if constrained:
        ratio = satsin_ratio(20 * DEG, rng.normal(size=n) * 1.5)
        A[:, :4, 5] = s.B * ratio[:, None]
        b = np.zeros((n, N))
        b[:, 5] = 1.0
        Q[:, 5, 5] = ratio**2
        R = 5.0
    else:
        b = np.zeros((n, N))
        b[:, :4] = s.B
        R = 1.0
    return A, b, Q, R


@pytest.mark.parametrize("constrained", [False, True])
def test_care_gain_equals_scipy_to_1e_8(constrained):
    A, b, Q, R = sdc_pairs(np.random.default_rng(4), 40, constrained)
    P_batch, ok_batch = solve_care(A, b, Q, R)
    assert ok_batch.all()
    for i in range(len(A)):
        P_ref = scipy.linalg.solve_continuous_are(A[i], b[i][:, None], Q[i], np.array([[R]]))
        K_ref = b[i] @ P_ref / R
        P_one, ok_one = solve_care(A[i : i + 1], b[i], Q[i : i + 1], R)  # the single-row LAPACK path
        assert ok_one[0]
        for P in (P_one[0], P_batch[i]):
            K = b[i] @ P / R
            assert np.linalg.norm(K - K_ref) <= 1e-8 * np.linalg.norm(K_ref)
            assert np.all(np.linalg.eigvals(A[i] - np.outer(b[i], K)).real < 0)  # stabilizing


def test_care_reports_failure_for_a_non_stabilizable_pair():
    A = np.diag([1.0, -1.0, -2.0])[None]  # the unstable mode is not reached by b
    b = np.array([0.0, 1.0, 1.0])
    P, ok = solve_care(A, b, np.eye(3)[None], 1.0)
    assert not ok[0]
    P, ok = solve_care(np.repeat(A, 2, axis=0), np.array([[0.0, 1.0, 1.0], [1.0, 1.0, 1.0]]), np.eye(3)[None], 1.0)
    assert ok.tolist() == [False, True]
    assert solve_care_scipy(A[0], b, np.eye(3), 1.0) is None


# ----------------------------------------------------------------------------- satsin
def test_satsin_functions():
    lim = 20 * DEG
    x = np.linspace(-6, 6, 2001)
    s = satsin(lim, x)
    assert np.all(np.abs(s) <= lim) and s[0] == -lim and s[-1] == lim
    np.testing.assert_allclose(s[np.abs(x) <= np.pi / 2], lim * np.sin(x[np.abs(x) <= np.pi / 2]))
    np.testing.assert_allclose(satsin_ratio(lim, x[x != 0]), s[x != 0] / x[x != 0], rtol=1e-14)
    assert satsin_ratio(lim, 0.0) == lim
    rng = np.random.default_rng(0)
    for a, b in rng.uniform(-4, 4, size=(50, 2)):
        fine = np.linspace(a, b, 200001)
        quadrature = np.trapezoid(satsin(lim, fine), fine) / (b - a)
        assert satsin_interval_mean(lim, a, b) == pytest.approx(quadrature, abs=1e-9)
    assert satsin_interval_mean(lim, 0.3, 0.3) == pytest.approx(lim * math.sin(0.3), rel=1e-15)
    assert satsin_interval_mean(lim, 0.3, 0.3 + 1e-8) == pytest.approx(lim * math.sin(0.3 + 5e-9), rel=1e-13)


# ----------------------------------------------------------------------------- policy mechanics
def test_bad_construction_and_inputs():
    env = DivePlaneEnv(depth=1.0)
    with pytest.raises(TypeError, match="DivePlane-v0"):
        baselines.make("sdre", BAUVYawEnv())
    with pytest.raises(ValueError, match="positive definite"):
        baselines.make("sdre", env, q1=-1.0)
    with pytest.raises(ValueError, match="q1 must be"):
        baselines.make("sdre", env, q1=np.ones(3))
    with pytest.raises(ValueError, match="r1"):
        baselines.make("sdre", env, r1=0.0)
    with pytest.raises(ValueError, match="r2"):
        baselines.make("sdre-constrained", env, r2=float("nan"))
    with pytest.raises(ValueError, match="fin_limit"):
        baselines.make("sdre-constrained", env, fin_limit=2.0)
    with pytest.raises(TypeError, match="unknown design"):
        baselines.make("sdre", env, r2=5.0)
    policy = baselines.make("sdre-constrained", env)
    with pytest.raises(ValueError, match="observation"):
        policy.predict(np.zeros(5))
    with pytest.raises(ValueError, match="NaN"):
        policy.predict(np.full(6, np.nan))
    # U <= 0 lies in the observation space but not in the SDC model's domain: refused, state kept.
    obs, _ = env.reset(seed=0)
    policy.predict(obs)
    before = {k: v.copy() for k, v in policy.internal_state.items()}
    backwards = obs.copy()
    backwards[5] = -1.0
    with pytest.raises(ValueError, match=r"U \(forward speed\) must be > 0 m/s, got -1\.0 \(row 0\)"):
        policy.predict(backwards)
    for key, value in before.items():
        np.testing.assert_array_equal(policy.internal_state[key], value)


def test_internal_states_follow_the_documented_discretization():
    env = DivePlaneEnv(scenario="ch3-A2")
    policy = baselines.make("sdre-constrained", env, **env.scenario.design)
    obs, _ = env.reset(seed=0)
    T = env.T
    x_s1 = x_s2 = 0.0
    e_prev = None
    for _ in range(30):
        action, _ = policy.predict(obs)
        st = policy.internal_state
        e = float(obs[2]) - float(obs[4])
        x_s1 += 0.0 if e_prev is None else 0.5 * T * (e_prev + e)  # trapezoidal (3.12)
        e_prev = e
        u_n = st["slack_rate"][0]
        assert st["x_s1"][0] == pytest.approx(x_s1, abs=1e-12)
        assert st["x_s2"][0] == pytest.approx(x_s2 + T * u_n, abs=1e-12)  # exact for held u_n (3.28)
        delta = satsin_interval_mean(20 * DEG, x_s2, x_s2 + T * u_n)
        assert action[0] == pytest.approx(delta / env.control_limit, abs=1e-6)
        x_s2 += T * u_n
        obs, *_ = env.step(action)


def failing_care_solver(A, b, Q, R):
    """A batched CARE solver that accepts nothing (stands in for a failing first solver)."""
    return np.full(np.shape(A), np.nan), np.zeros(np.shape(A)[0], dtype=bool)


def test_care_fallbacks_scipy_then_last_good_gain():
    envs = scenario_envs("ch3-A2", duration=2.0)
    reference = closed_loop(envs, "sdre-constrained", envs[0].scenario.design)[0]
    assert reference["diagnostics"]["fast_solver_failures"] == 0

    # 1) The first solver fails every time: scipy gives the same gains.
    env = DivePlaneEnv(scenario="ch3-A2", duration=2.0)
    policy = baselines.make("sdre-constrained", env, **env.scenario.design)
    policy.care_solver = failing_care_solver
    obs, _ = env.reset(seed=0)
    zs = []
    for _ in range(env.n_steps):
        action, _ = policy.predict(obs)
        obs, _, _, _, info = env.step(action)
        zs.append(info["z"])
    d = policy.diagnostics
    assert d["fast_solver_failures"] == d["scipy_fallbacks"] == d["decisions"] == env.n_steps
    np.testing.assert_allclose(zs, reference["z"][: env.n_steps], atol=1e-8)

    # 2) scipy fails as well: the last good gain is kept, the action stays finite.
    policy = baselines.make("sdre-constrained", env, **env.scenario.design)
    obs, _ = env.reset(seed=0)
    for _ in range(10):  # good decisions first
        action, _ = policy.predict(obs)
        obs, *_ = env.step(action)
    good_gain = policy.internal_state["gain"].copy()
    policy.care_solver = failing_care_solver
    policy.care_fallback = lambda A, b, Q, R: None
    for _ in range(5):
        action, _ = policy.predict(obs)
        assert np.isfinite(action).all()
        obs, *_ = env.step(action)
        np.testing.assert_array_equal(policy.internal_state["gain"], good_gain)
    assert policy.diagnostics["last_good_gain_used"] == 5 and policy.diagnostics["last_failure"]


def test_batched_rows_equal_single_rows_and_episode_start_resets():
    names = ("ch3-A2", "ch3-A3", "ch3-A4-plus")  # same nominal parameters, speeds 2 and 1.54 m/s
    envs = scenario_envs(*names, duration=3.0)
    for controller in ("sdre", "sdre-constrained"):
        # Observation sequences of each closed loop, then replayed through act() (float64 actions).
        runs = [closed_loop([env], controller, {}) for env in envs]
        obs_seq = [
            np.column_stack([r[0][k] for k in ("w", "q", "z", "theta", "reference")] + [np.full(len(r[0]["z"]), U)])
            for r, U in zip(runs, (2.0, 2.0, 1.54), strict=True)
        ]
        n = min(len(o) for o in obs_seq)
        batch_policy = baselines.make(controller, envs[0])
        batch_state = batch_policy.initial_state(3)
        singles = [baselines.make(controller, envs[0]) for _ in names]
        single_states = [p.initial_state(1) for p in singles]
        for k in range(n):
            rows = np.stack([o[k] for o in obs_seq])
            batch_actions = batch_policy.act(rows, batch_state)
            for i, (p, st) in enumerate(zip(singles, single_states, strict=True)):
                assert p.act(rows[i : i + 1], st)[0, 0] == pytest.approx(batch_actions[i, 0], rel=1e-10, abs=1e-12)
    env = DivePlaneEnv(scenario="ch3-A2")
    policy = baselines.make("sdre", env)
    obs = np.stack([env.reset(seed=0)[0]] * 2)
    first, _ = policy.predict(obs)
    obs2 = obs.copy()
    obs2[:, 2] += 0.3
    policy.predict(obs2)
    again, _ = policy.predict(obs, episode_start=np.array([True, False]))
    assert again[0] == pytest.approx(first[0]) and again[1] != pytest.approx(first[1])


def test_closed_loop_is_deterministic_under_seeds():
    envs = scenario_envs("ch3-random", duration=5.0)
    a = closed_loop(envs, "sdre-constrained", {}, seed=3)[0]
    b = closed_loop(envs, "sdre-constrained", {}, seed=3)[0]
    for key in ("z", "fin_angle", "theta"):
        np.testing.assert_array_equal(a[key], b[key])


# ----------------------------------------------------------------------------- section 3.4 claims
# Every claim is checked with both parameter sets; where they differ (A1's peak, A4 at -25 %)
# the thesis is reproduced by "prestero2001" only (docs/reproduction.md, "Chapter 3").
PARAMETER_SETS = ("thesis", "prestero2001")


@pytest.mark.parametrize("parameter_set", PARAMETER_SETS)
def test_a1_unconstrained_attains_the_depth_and_larger_commands_need_larger_fins(parameter_set):
    env = DivePlaneEnv(scenario="ch3-A1", duration=20.0, parameter_set=parameter_set)
    a1 = closed_loop([env], "sdre", {"q1": 100.0, "r1": 1.0})[0]
    assert abs(a1["z"][-1] - 0.65) < 1e-3 and settling_time(a1) < 10.0
    assert not a1["fin_saturated"].any()  # the 90 deg stop is never reached
    deeper = DivePlaneEnv(scenario="ch3-A1", depth=1.5, duration=5.0, parameter_set=parameter_set)
    deeper_run = closed_loop([deeper], "sdre", {})[0]
    peak = np.max(np.abs(a1["fin_angle"]))
    assert np.max(np.abs(deeper_run["fin_angle"])) > 1.5 * peak  # "larger command, even larger fin deflections"
    if parameter_set == "prestero2001":
        assert peak > 50 * DEG  # "more than 50 deg"
    else:
        assert peak < 20 * DEG  # not reproduced with Z_uudelta = -6.15 as printed


@pytest.mark.parametrize("parameter_set", PARAMETER_SETS)
def test_constrained_cases_a2_a3_converge_with_brief_saturation_and_nonzero_trim(parameter_set):
    names = ("ch3-A2", "ch3-A3", "ch3-A3-minus")
    envs = scenario_envs(*names, parameter_set=parameter_set)
    runs = dict(zip(names, closed_loop(envs, "sdre-constrained", {"r2": 5.0}), strict=True))
    for env, (name, h) in zip(envs, runs.items(), strict=True):
        assert abs(h["z"][-1] - 1.5) < 1e-4, name
        assert np.max(np.abs(h["fin_angle"])) <= 20 * DEG + 1e-12  # satsin keeps the constraint
        saturated = env.T * np.sum(np.abs(h["fin_angle"]) >= 0.999 * 20 * DEG)
        assert 0.0 < saturated < 5.0  # "saturates over a brief period in the transient phase"
        # Steady state: the trim of the TRUE plant (W != B), computed independently of the loop.
        w, th, _ = trim(env.true_model.coefficients)
        assert h["w"][-1] == pytest.approx(w, abs=1e-5) and h["theta"][-1] == pytest.approx(th, abs=1e-5)
        assert abs(th) > 1 * DEG and abs(w) > 0.02
    t2, t_plus, t_minus = (settling_time(runs[n]) for n in names)
    assert 12.0 < t2 < 18.0  # A2: "converges in about 15 seconds"
    assert t_plus < 18.0  # A3 +25 %: "about 15 s"
    assert 18.0 < t_minus < 30.0 and t_minus > t_plus  # A3 -25 %: "about 25 s", slower than +25 %


@pytest.mark.parametrize("parameter_set", PARAMETER_SETS)
def test_a4_nominal_and_plus_converge_and_a5_goes_to_the_origin(parameter_set):
    names = ("ch3-A4-nominal", "ch3-A4-plus")
    for h in closed_loop(scenario_envs(*names, parameter_set=parameter_set), "sdre-constrained", {"r2": 5.0}):
        assert abs(h["z"][-1] - 1.0) < 1e-4 and settling_time(h) < 30.0
    a5, a3_minus = (
        closed_loop(scenario_envs(n, parameter_set=parameter_set), "sdre-constrained", {"r2": 5.0})[0]
        for n in ("ch3-A5", "ch3-A3-minus")
    )
    assert abs(a5["z"][-1] - 1.5) < 1e-4
    assert abs(a5["w"][-1]) < 1e-6 and abs(a5["theta"][-1]) < 1e-6 and abs(a5["fin_angle"][-1]) < 1e-6
    assert settling_time(a5) < settling_time(a3_minus)  # "slightly better" than Fig. 3.5


def test_a4_minus_is_not_regulated_with_the_thesis_parameters_but_is_with_prestero2001():
    """The thesis reports convergence; with Z_uudelta as printed the loop departs (see the docs)."""
    thesis, prestero = (
        closed_loop([DivePlaneEnv(scenario="ch3-A4", parameter_set=s)], "sdre-constrained", {"r2": 5.0})[0]
        for s in PARAMETER_SETS
    )
    assert abs(thesis["z"][-1] - 1.0) > 0.5 and np.max(np.abs(thesis["theta"])) > 45 * DEG
    assert abs(prestero["z"][-1] - 1.0) < 1e-3 and settling_time(prestero) < 40.0
    a3_minus = closed_loop(
        [DivePlaneEnv(scenario="ch3-A3-minus", parameter_set="prestero2001")], "sdre-constrained", {}
    )
    assert settling_time(prestero) > settling_time(a3_minus[0])  # "performs better when the speed is larger"
