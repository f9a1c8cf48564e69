"""mpc and its QP: solutions against scipy, constraints under perturbed plants, offset-free tracking, fallback."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import scipy.optimize
from policy_checks import assert_batched_equals_one_at_a_time, assert_episode_start_resets_only_flagged_rows

import auv_envs  # noqa: F401  (registers the environments)
import baselines
from auv_envs.settings import SettingError
from auv_envs.units import DEG
from baselines.evaluation.rollout import rollout
from baselines.mpc import condensed_prediction
from baselines.qp import DenseQP


def bauv(scenario: str = "ch4-A1", observation: str = "state", **kwargs) -> gym.Env:
    return gym.make("BAUVYaw-v0", scenario=scenario, observation=observation, **kwargs)


def dive(scenario: str = "ch3-A2", **kwargs) -> gym.Env:
    return gym.make("DivePlane-v0", scenario=scenario, **kwargs)


# ------------------------------------------------------------------ the QP against scipy
def _scipy_qp(H, f, G, lower, upper):
    n = H.shape[0]
    bounds = list(zip(lower[:n], upper[:n], strict=True))
    constraints = []
    for row, lo, hi in zip(G, lower[n:], upper[n:], strict=True):
        if np.isfinite(hi):
            constraints.append({"type": "ineq", "fun": lambda x, r=row, h=hi: h - r @ x, "jac": lambda x, r=row: -r})
        if np.isfinite(lo):
            constraints.append({"type": "ineq", "fun": lambda x, r=row, low=lo: r @ x - low, "jac": lambda x, r=row: r})
    result = scipy.optimize.minimize(
        lambda x: 0.5 * x @ H @ x + f @ x,
        np.zeros(n),
        jac=lambda x: H @ x + f,
        bounds=bounds,
        constraints=constraints,
        method="SLSQP",
        options={"ftol": 1e-12, "maxiter": 1000},
    )
    assert result.success
    return result.x


@pytest.mark.parametrize("solver", ["daqp", "osqp"])
@pytest.mark.parametrize("rows", [0, 8])
def test_qp_solutions_equal_scipy_on_random_instances(solver: str, rows: int) -> None:
    rng = np.random.default_rng(rows)
    n = 12
    for _ in range(10):
        M = rng.normal(size=(n, n))
        H = M @ M.T + 0.5 * np.eye(n)
        G = rng.normal(size=(rows, n))
        qp = DenseQP(H, G if rows else None, solver)
        for _ in range(3):  # warm-started re-solves with new data
            f = rng.normal(0.0, 5.0, n)
            lower = np.concatenate([-rng.uniform(0.2, 1.0, n), np.where(rng.random(rows) < 0.5, -np.inf, -0.5)])
            upper = np.concatenate([rng.uniform(0.2, 1.0, n), np.full(rows, 0.5)])
            x, ok = qp.solve(f, lower, upper)
            assert ok
            np.testing.assert_allclose(x, _scipy_qp(H, f, G, lower, upper), atol=1e-6)


def test_box_qp_of_the_bauv_mpc_equals_bounded_least_squares() -> None:
    # The MPC's own Hessian with box bounds: min 1/2 x^T H x + f^T x = min ||L^T x + L^-1 f||^2 / 2.
    env = bauv()
    Ad, Bd = env.unwrapped.nominal_model.sampled_data().Ad, env.unwrapped.nominal_model.sampled_data().Bd
    _, Gamma = condensed_prediction(Ad, Bd, 20)
    H = Gamma.T @ Gamma * 1e3 + np.eye(20)
    L = np.linalg.cholesky(H)
    qp = DenseQP(H)
    rng = np.random.default_rng(3)
    for _ in range(20):
        f = rng.normal(0.0, 50.0, 20)
        lo, hi = -rng.uniform(0.1, 1.0, 20), rng.uniform(0.1, 1.0, 20)
        x, ok = qp.solve(f, lo, hi)
        reference = scipy.optimize.lsq_linear(L.T, -np.linalg.solve(L, f), bounds=(lo, hi), method="bvls", tol=1e-14)
        assert ok
        np.testing.assert_allclose(x, reference.x, atol=1e-6)


def test_condensed_prediction_equals_simulation() -> None:
    rng = np.random.default_rng(0)
    A, B = rng.normal(size=(3, 3)) * 0.5, rng.normal(size=3)
    Phi, Gamma = condensed_prediction(A, B, 6)
    x0, mu = rng.normal(size=3), rng.normal(size=6)
    x, states = x0, []
    for u in mu:
        x = A @ x + B * u
        states.append(x)
    np.testing.assert_allclose(Phi @ x0 + Gamma @ mu, np.concatenate(states), atol=1e-12)


# ------------------------------------------------------------------ closed loop
@pytest.mark.parametrize("seed", [103, 107])
def test_bauv_bias_plan_stays_within_max_bias_and_episode_completes_under_perturbed_plants(seed: int) -> None:
    # A tight bias limit and a tight heading tolerance: the unconstrained optimum leaves the limit.
    env = bauv("ch4-A3", plant_uncertainty=0.5, max_bias=8 * DEG)
    policy = baselines.make("mpc", env, output_tolerance=0.2 * DEG)
    obs, _ = env.reset(seed=seed)
    done = False
    while not done:
        action, _ = policy.predict(obs)
        plan = policy.internal_state["plan"]
        assert np.all(np.abs(plan) <= env.unwrapped.max_bias * (1 + 1e-12))
        obs, _, terminated, truncated, _ = env.step(action)
        done = terminated or truncated
    assert truncated and not terminated
    assert policy.diagnostics["qp_solves"] > 0  # the bias limit was active at some decisions
    assert policy.diagnostics["solver_failures"] == 0


@pytest.mark.parametrize("seed", [100, 101])
def test_dive_plane_fin_and_pitch_within_bounds_under_perturbed_plants(seed: int) -> None:
    env = dive("ch3-A4", plant_uncertainty=0.25)
    policy = baselines.make("mpc", env)
    trace = rollout(env, policy, seed=seed)
    assert trace.status == "ok"
    fin = trace.signal("control")[1:]
    assert np.max(np.abs(fin)) <= 20 * DEG * (1 + 1e-9)
    assert np.max(np.abs(trace.signals["theta"])) < env.unwrapped.max_pitch
    err = trace.signal("output") - trace.signal("reference")
    assert np.max(np.abs(err[-40:])) < 0.01  # offset-free: the disturbance estimate and the integral


@pytest.mark.parametrize("observation", ["state", "output"])
def test_bauv_tracking_is_offset_free_on_a_perturbed_plant(observation: str) -> None:
    factors = {"Y_v": 1.3, "N_r": 0.7, "f_b": 1.3, "m_b": 0.7, "f_a": 1.4}
    for scenario in ("ch4-A1", "ch4-A3"):
        env = bauv(scenario, observation, plant_factors=factors)
        trace = rollout(env, baselines.make("mpc", env), seed=0)
        assert trace.status == "ok"
        err = trace.signal("output") - trace.signal("reference")
        assert np.max(np.abs(err[-40:])) < 0.02 * DEG


def test_solver_failure_applies_the_last_plan_and_is_counted(monkeypatch: pytest.MonkeyPatch) -> None:
    env = bauv("ch4-A1")
    policy = baselines.make("mpc", env)
    obs, _ = env.reset(seed=0)
    for _ in range(5):
        obs = env.step(policy.predict(obs)[0])[0]
    plan = policy.internal_state["plan"][0].copy()
    policy.shortcut = False  # every decision goes to the (failing) backend
    monkeypatch.setattr(DenseQP, "solve", lambda self, f, lower, upper: (np.full(self.n, np.nan), False))
    for k in range(1, 4):
        action, _ = policy.predict(obs)
        assert np.isfinite(action).all()
        assert float(action[0]) == pytest.approx(np.float32(plan[min(k, len(plan) - 1)] / env.unwrapped.max_bias))
        obs = env.step(action)[0]
    assert policy.diagnostics["solver_failures"] == 3


# ------------------------------------------------------------------ rate limits
def _assert_plan_within_rate_limit(policy, limit: float) -> None:
    # The plan's head is the command as sent (float32 action): its step to the next move may differ
    # from the QP's by that rounding; the QP's own moves meet the limit to its tolerance.
    plan = policy.internal_state["plan"][0]
    assert abs(plan[1] - plan[0]) <= limit + 1e-7 * policy.u_max
    assert np.all(np.abs(np.diff(plan[1:])) <= limit + 1e-9)


def _run_rate_limited(env: gym.Env, policy, seed: int, keys: tuple[str, str, str], limit: float) -> int:
    """One episode; every step: the env's limiter idle, applied == commanded, the change within the
    limit, the policy's previous input == the env's applied one, its plan within the rate limit."""
    obs, info = env.reset(seed=seed)
    applied_before, steps, done = 0.0, 0, False
    while not done:
        action, _ = policy.predict(obs)
        _assert_plan_within_rate_limit(policy, limit)
        obs, _, terminated, truncated, info = env.step(action)
        applied, command, limited = info[keys[0]], info[keys[1]], info[keys[2]]
        assert not limited
        assert applied == pytest.approx(command, abs=1e-12)
        assert abs(applied - applied_before) <= limit + 1e-9
        assert float(policy.internal_state["previous"][0]) == applied  # the bookkeeping mirrors the env
        applied_before, steps, done = applied, steps + 1, terminated or truncated
    return steps


@pytest.mark.parametrize("observation", ["state", "output"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_bauv_bias_rate_limit_never_acts_under_perturbed_plants(seed: int, observation: str) -> None:
    limit = 1.0 * DEG
    env = bauv("ch4-A3", observation, plant_uncertainty=0.5, bias_rate_limit=limit)
    policy = baselines.make("mpc", env)
    _run_rate_limited(env, policy, seed, ("bias", "bias_command", "bias_rate_limited"), limit)
    assert policy.diagnostics["qp_solves"] > 0  # the rate rows were active
    assert policy.diagnostics["solver_failures"] == 0


def test_bauv_rate_limited_mpc_tracks_the_turn_on_the_nominal_plant() -> None:
    env = bauv("ch4-A3", bias_rate_limit=1.0 * DEG)
    policy = baselines.make("mpc", env)
    steps = _run_rate_limited(env, policy, 0, ("bias", "bias_command", "bias_rate_limited"), 1.0 * DEG)
    assert steps == env.unwrapped.n_steps


@pytest.mark.parametrize(
    "plant", [{"plant_perturbation": 0.25}, {"plant_perturbation": -0.25}, {"plant_uncertainty": 0.25}]
)
@pytest.mark.parametrize("servo", [0.0, 0.1])
def test_dive_plane_fin_rate_limit_never_acts_under_perturbed_plants(plant: dict, servo: float) -> None:
    # With the servo the applied fin lags the command; the limiter must still stay idle.
    rate = 0.3
    env = dive("ch3-A4", fin_rate_limit=rate, fin_time_constant=servo, **plant)
    policy = baselines.make("mpc", env)
    limit = rate * env.unwrapped.dt
    obs, _ = env.reset(seed=100)
    applied_before, done = 0.0, False
    while not done:
        action, _ = policy.predict(obs)
        _assert_plan_within_rate_limit(policy, limit)
        obs, _, terminated, truncated, info = env.step(action)
        assert not info["fin_rate_limited"]
        if servo == 0.0:
            assert info["fin_angle"] == pytest.approx(info["fin_command"], abs=1e-12)
        assert abs(info["fin_angle"] - applied_before) <= limit + 1e-9
        assert float(policy.internal_state["previous"][0]) == info["fin_angle"]
        applied_before, done = info["fin_angle"], terminated or truncated
    if servo == 0.0:  # with the servo (not in the MPC's model) episodes may end early
        assert truncated and not terminated
    assert policy.diagnostics["qp_solves"] > 0 and policy.diagnostics["solver_failures"] == 0


@pytest.mark.parametrize(
    "make_env",
    [lambda: bauv("ch4-A3", bias_rate_limit=1.0 * DEG), lambda: dive("ch3-A4", fin_rate_limit=0.3)],
    ids=["bauv", "dive"],
)
def test_qp_with_rate_rows_equals_osqp_on_random_instances(make_env) -> None:
    # The MPC's own QP (box, first-move and rate rows; the dive plane's soft pitch rows too) for
    # random states far enough from the target that the constraints are active: DAQP against
    # OSQP where OSQP converges at its 1e-9 tolerance within its 20000 iterations (most instances).
    env = make_env()
    plan = next(iter(baselines.make("mpc", env)._plans.values()))[0]
    u_max, limit = float(env.unwrapped.control_limit), plan.step_limit
    pitch = (-1.0, 1.0) if plan.pitch_index is not None else None
    osqp = DenseQP(plan.qp.H, plan.qp.G, "osqp")
    problems = []
    solve = plan.qp.solve

    def recorded(f: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, bool]:
        result = solve(f, lower, upper)
        problems.append((f, lower, upper, result[0]))
        return result

    plan.qp.solve = recorded
    rng = np.random.default_rng(4)
    active = osqp_solved = 0
    for _ in range(30):
        xi0 = rng.normal(0.0, 0.3, plan.F.shape[1])
        u_target, previous = rng.uniform(-0.5, 0.5) * u_max, rng.uniform(-1.0, 1.0) * u_max
        mu, ok = plan.solve(xi0, u_target, u_max, pitch, False, previous)
        assert ok
        f, lower, upper, x = problems[-1]  # x: every variable (the dive plane's slack too)
        reference, ok_osqp = osqp.solve(f, lower, upper)
        if ok_osqp:
            osqp_solved += 1
            np.testing.assert_allclose(x, reference, atol=1e-6)
        u = mu + u_target
        assert np.all(np.abs(u) <= u_max + 1e-9)
        assert abs(u[0] - previous) <= limit + 1e-9 and np.all(np.abs(np.diff(u)) <= limit + 1e-9)
        active += int(np.max(np.abs(np.diff(u))) > limit - 1e-9)
    assert active > 0  # the rate rows bound some solutions
    assert osqp_solved >= 20
    assert plan.qp.m == plan.N - 1 + (2 * plan.N if plan.pitch_index is not None else 0)


@pytest.mark.parametrize(
    ("make_env", "design"),
    [(lambda: bauv("ch4-A3", max_bias=8 * DEG), {"output_tolerance": 0.2 * DEG}), (lambda: dive("ch3-A4"), {})],
    ids=["bauv", "dive"],
)
def test_without_rate_limit_the_qp_has_no_rate_rows_and_a_wide_limit_changes_nothing(make_env, design: dict) -> None:
    # Off: no rate rows (the QP of the plain MPC). A limit the inputs never reach (pi per step,
    # beyond twice the box) adds rows that stay inactive: from the same controller state, the same
    # action up to the float32 rounding. (The closed loops are not compared: the limited policy
    # feeds the float32 command back, and the conditional integration switches on |u| < u_max.)
    env_off = make_env()
    env_on = gym.make(env_off.spec.id, **{**env_off.spec.kwargs, **_wide_limit(env_off)})
    off, on = baselines.make("mpc", env_off, **design), baselines.make("mpc", env_on, **design)
    plan = next(iter(off._plans.values()))[0]
    assert plan.step_limit is None
    assert plan.qp.m == (2 * off.N if off.dive_plane else 0)
    u_max = float(env_off.unwrapped.control_limit)
    obs, _ = env_off.reset(seed=0)
    previous = 0.0
    for _ in range(200):
        if off.internal_state is not None:
            on._state = {key: value.copy() for key, value in off.internal_state.items()}
            on._state["previous"][:] = previous
        a_on, a_off = on.predict(obs)[0], off.predict(obs)[0]
        np.testing.assert_allclose(a_on, a_off, atol=1e-6)
        assert not np.any(off.internal_state["previous"])  # no bookkeeping without a limit
        obs, previous = env_off.step(a_off)[0], float(a_off[0]) * u_max
    assert off.diagnostics["qp_solves"] > 0 and on.diagnostics["qp_solves"] > 0


def _wide_limit(env: gym.Env) -> dict:
    if env.spec.id == "DivePlane-v0":
        return {"fin_rate_limit": np.pi / env.unwrapped.dt}
    return {"bias_rate_limit": np.pi}


@pytest.mark.parametrize(
    "make_env", [lambda: bauv("ch4-A3", bias_rate_limit=0.5 * DEG), lambda: dive("ch3-A4", fin_rate_limit=0.3)]
)
def test_solver_failure_applies_the_last_plan_projected_onto_the_rate_limit(
    make_env, monkeypatch: pytest.MonkeyPatch
) -> None:
    env = make_env()
    policy = baselines.make("mpc", env)
    limit, u_max = policy.step_limit, float(env.unwrapped.control_limit)
    obs, info = env.reset(seed=0)
    for _ in range(5):
        obs, _, _, _, info = env.step(policy.predict(obs)[0])
    plan = policy.internal_state["plan"][0].copy()
    applied = float(policy.internal_state["previous"][0])
    policy.shortcut = False  # every decision goes to the (failing) backend
    monkeypatch.setattr(DenseQP, "solve", lambda self, f, lower, upper: (np.full(self.n, np.nan), False))
    for k in range(1, 4):
        action, _ = policy.predict(obs)
        move = plan[min(k, len(plan) - 1)]
        expected = min(max(move, applied - limit), applied + limit)
        assert float(action[0]) * u_max == pytest.approx(expected, abs=1e-7 * u_max)
        obs, _, _, _, info = env.step(action)
        assert not info["bias_rate_limited" if "bias_rate_limited" in info else "fin_rate_limited"]
        plan[min(k, len(plan) - 1)] = float(action[0]) * u_max  # the projected move is the plan's new head
        applied = float(policy.internal_state["previous"][0])
    assert policy.diagnostics["solver_failures"] == 3


@pytest.mark.parametrize(
    "make_env",
    [
        lambda: bauv("ch4-A3"),
        lambda: dive("ch3-A2"),
        lambda: bauv("ch4-A3", bias_rate_limit=1.0 * DEG),
        lambda: dive("ch3-A2", fin_rate_limit=0.3),
    ],
)
def test_batched_policy_equals_one_policy_per_env(make_env) -> None:
    assert_batched_equals_one_at_a_time("mpc", [make_env(), make_env()], {}, steps=25)


@pytest.mark.parametrize("limit", [None, 1.0 * DEG])
def test_episode_start_resets_only_flagged_rows(limit: float | None) -> None:
    # With a rate limit the previous bias is per row too: a start resets it to the env's 0.
    env = bauv("ch4-A3", "output", bias_rate_limit=limit)
    rng = np.random.default_rng(1)
    assert_episode_start_resets_only_flagged_rows("mpc", env, {}, rng.normal(0.0, 0.05, (11, 2, 3)))


def test_errors_name_the_field_and_the_env() -> None:
    with pytest.raises(SettingError, match="solver"):
        baselines.make("mpc", bauv(), solver="cvxopt")
    with pytest.raises(SettingError, match="horizon"):
        baselines.make("mpc", bauv(), horizon=0)
    with pytest.raises(SettingError, match="pitch_limit"):
        baselines.make("mpc", dive(), pitch_limit=2.0)
    with pytest.raises(TypeError, match="BAUVYaw-v0"):
        baselines.make("mpc", gym.make("MountainCarContinuous-v0"))
