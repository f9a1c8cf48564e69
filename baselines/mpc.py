"""``mpc``: constrained linear model-predictive control of both plants (BAUV yaw, REMUS dive plane).

One linear model per plant, from the env's *nominal* model only:

* BAUVYaw-v0: the exact sampled-data model (4.6) ``x[k+1] = Ad x + Bd beta + d_u``, ``x = (v, r, psi)``;
  constraint ``|beta| <= max_bias``, and with the env's ``bias_rate_limit`` L the rate
  constraint ``|beta_j - beta_{j-1}| <= L`` over the horizon (below).
* DivePlane-v0: the nonlinear model (3.1) linearized about its constant-depth trim ``(w_t, 0, z, theta_t,
  delta_t)`` at the observed speed U (a Jacobian of the nominal vector field, discretized exactly
  for the fin held over ``dt``); constraint ``|delta_s| <= control_limit`` (20 deg) and the pitch
  bound ``|theta| <= pitch_limit`` as a soft constraint (one slack over the horizon, exact
  penalty). A fixed linearization suffices for the thesis cases (tested: nominal and +-25 %
  plants complete the ch3 cases with the fin inside its limit). With the env's ``fin_rate_limit``
  R also ``|delta_j - delta_{j-1}| <= R dt``. The env's servo (``fin_time_constant``) is not in
  the model; the previous-fin bookkeeping below mirrors it.

Offset-free tracking: the model is augmented with a constant input disturbance ``d`` (``u + d``
enters the plant) and a steady-state Kalman filter estimates ``(x, d)`` from the observation
(the state, or psi alone in the BAUV's output mode). The target is the model's steady state for
the reference with the input ``u_t - d^``: for the BAUV the ramp of :func:`baselines.lqi.ramp_target`
through ``y_m(k)`` and ``r(k)`` (set points and turns), for the dive plane the trim at depth z_r.
Then the MPC regulates ``xi = x^ - x_t``, ``mu = u - u_t + d^`` with the condensed QP

    min  sum_{j=1}^{N-1} xi_j^T Q xi_j + xi_N^T P xi_N + sum_{j=0}^{N-1} R mu_j^2 (+ slack penalty)
    s.t. |mu_j + u_t - d^| <= u_max (and the soft pitch rows),
         |u_0 - u_prev| <= L, |mu_j - mu_{j-1}| <= L for j = 1..N-1 (with a rate limit L),

``P`` the DARE solution (the unconstrained LQR's cost-to-go). Weights by Bryson's rule:
``Q = diag(1/tol^2)`` on the output (heading 2 deg / depth 0.5 m; dive plane also pitch at its
limit), ``R = 1/u_max^2``. Horizons: 20 steps (2.5 s) for the BAUV, 30 steps (1.5 s at dt = 0.05 s)
for the dive plane.

Rate limit (the env's task's: BAUV ``bias_step_limit`` = ``bias_rate_limit`` [rad per decision],
dive plane ``fin_step_limit`` = ``fin_rate_limit * dt``): ``u_prev`` is the input the env applied
over the previous interval. Each row tracks it from its own previous action with the task's own
actuator function (``limit_bias``; ``actuate``: its servo, then the clip of the change to +-L) on
the float32 action times ``control_limit``; an episode start resets it to the env's initial 0. The first move's
rate bound joins its box bound (a bound on ``mu_0``), the others are ``N - 1`` rows of the QP.
The action is emitted rounded as the env receives it, moved within the limit when the rounding
(or the QP's tolerance) would exceed it, so the env's limiter never acts under any plant: the
applied input is the commanded one (up to the env's own ``previous + change`` rounding; with the
servo, the servo's response to it), and the estimator gets the applied input. Off, the QP has
no rate rows and every action is the same bit for bit as without this option.

QP: :class:`baselines.qp.DenseQP` (DAQP by default, warm-started; ``solver="osqp"`` too). A
failed solve applies the next move of the row's last feasible plan (shifted; the target input
before any plan; projected onto ``u_prev +- L`` with a rate limit), counted in
``diagnostics["solver_failures"]``; the action is never NaN.
``diagnostics`` also counts ``decisions`` and ``qp_solves`` (decisions where a constraint was
active and the backend ran).
"""

from __future__ import annotations

import dataclasses
import math
from functools import partial

import gymnasium as gym
import numpy as np
import scipy.linalg

from auv_envs.models.remus import trim, vector_field
from auv_envs.settings import SettingError, check_choice, check_int, check_real
from auv_envs.tasks.bauv_yaw import limit_bias
from auv_envs.tasks.dive_plane import actuate
from auv_envs.units import DEG
from baselines.base import ControllerState, DesignParameters, Policy
from baselines.lqi import bryson, dlqr, kalman_gain, yaw_model
from baselines.qp import SOLVERS, DenseQP

__all__ = ["MPC", "MPCDesign", "condensed_prediction", "linearize_dive_plane"]

_DIVE_FIELDS = ("w", "q", "z", "theta", "z_ref", "U")
_BAUV_HORIZON = 20
_DIVE_HORIZON = 30
_ROUNDING_STEPS = 8  # float32 ulps an action may be moved to keep its change within the rate limit
_SLACK_WEIGHT = 1e4  # slack penalty per rad of pitch violation, relative to the Bryson pitch weight


def condensed_prediction(Ad: np.ndarray, Bd: np.ndarray, N: int) -> tuple[np.ndarray, np.ndarray]:
    """``(Phi (N nx, nx), Gamma (N nx, N))`` with ``(xi_1, ..., xi_N) = Phi xi_0 + Gamma mu``."""
    nx = Ad.shape[0]
    Phi = np.zeros((N * nx, nx))
    Gamma = np.zeros((N * nx, N))
    power = np.eye(nx)
    columns = []
    for j in range(N):
        columns.append(power @ Bd)  # A^j B
        power = Ad @ power
        Phi[j * nx : (j + 1) * nx] = power
    for j in range(N):
        for i in range(j + 1):
            Gamma[j * nx : (j + 1) * nx, i] = columns[j - i]
    return Phi, Gamma


def linearize_dive_plane(coefficients: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """``(Ad, Bd, x_trim, delta_trim)``: the nominal dive plane linearized about its trim, held fin over T.

    Central-difference Jacobian of the vector field (3.1) at the trim (``q = 0``, depth rate 0),
    discretized exactly (zero-order hold) by one matrix exponential.
    """
    w_t, theta_t, delta_t = trim(coefficients)
    x_t = np.array([w_t, 0.0, 0.0, theta_t])
    A = np.zeros((4, 4))
    for i in range(4):
        h = 1e-6 * max(1.0, abs(x_t[i]))
        e = np.zeros(4)
        e[i] = h
        A[:, i] = (vector_field(x_t + e, delta_t, coefficients) - vector_field(x_t - e, delta_t, coefficients)) / (
            2 * h
        )
    h = 1e-6
    B = (vector_field(x_t, delta_t + h, coefficients) - vector_field(x_t, delta_t - h, coefficients)) / (2 * h)
    M = np.zeros((5, 5))
    M[:4, :4], M[:4, 4] = A, B
    E = scipy.linalg.expm(M * T)
    return E[:4, :4], E[:4, 4], x_t, float(delta_t)


@dataclasses.dataclass(frozen=True, kw_only=True)
class MPCDesign(DesignParameters):
    """Design of ``mpc`` (SI units, radians; None = the plant's default given in the module docstring).

    Attributes:
        horizon: prediction horizon N in decisions (None: 20 for the BAUV, 30 for the dive plane).
        output_tolerance: Bryson tolerance of the tracked output (None: 2 deg heading, 0.5 m depth).
        integral_time: ``t_i`` [s]: Bryson tolerance ``tol t_i`` of the error integral (5 s).
        pitch_limit: dive plane: soft pitch bound [rad] (None: the env's ``max_pitch``, else 60 deg).
        process_noise: input-referred model-error standard deviation of the estimator [rad] (5 deg).
        disturbance_noise: random-walk standard deviation of the input disturbance per step [rad] (0.5 deg).
        measurement_noise: standard deviation of every measured entry (observation units, 1e-4).
        solver: the QP backend, ``"daqp"`` or ``"osqp"``.
    """

    horizon: int | None = None
    output_tolerance: float | None = None
    integral_time: float = 5.0
    pitch_limit: float | None = None
    process_noise: float = 5.0 * DEG
    disturbance_noise: float = 0.5 * DEG
    measurement_noise: float = 1e-4
    solver: str = "daqp"

    def __post_init__(self) -> None:
        if self.horizon is not None:
            object.__setattr__(self, "horizon", check_int("horizon", self.horizon, 1, 200))
        if self.output_tolerance is not None:
            tol = check_real("output_tolerance", self.output_tolerance, 0.0, low_open=True)
            object.__setattr__(self, "output_tolerance", tol)
        if self.pitch_limit is not None:
            limit = check_real("pitch_limit", self.pitch_limit, 0.0, math.pi / 2, low_open=True, unit="rad")
            object.__setattr__(self, "pitch_limit", limit)
        for name in ("integral_time", "process_noise", "disturbance_noise", "measurement_noise"):
            object.__setattr__(self, name, check_real(name, getattr(self, name), 0.0, low_open=True))
        object.__setattr__(self, "solver", check_choice("solver", self.solver, SOLVERS))


class _Plan:
    """The condensed problem of one linear model: prediction, costs, estimator, target and the QP.

    Model ``x+ = Ad x + Bd (u + d) (+ offset)`` with a constant input disturbance d, measurement
    ``y = C x``, tracked output ``c^T x`` (and its error integral in the prediction).
    """

    def __init__(
        self,
        Ad: np.ndarray,
        Bd: np.ndarray,
        C: np.ndarray,
        track: np.ndarray,
        Q: np.ndarray,
        R: float,
        N: int,
        T: float,
        design: MPCDesign,
        pitch_index: int | None = None,
        pitch_weight: float = 0.0,
        step_limit: float | None = None,
    ) -> None:
        nx, ny = Ad.shape[0], C.shape[0]
        nd = 1
        self.nx, self.nd, self.N = nx, nd, N
        # Prediction model: the plant and the error integral q+ = q + T c^T xi, xi_a = (xi, q).
        Aa = np.zeros((nx + 1, nx + 1))
        Aa[:nx, :nx], Aa[nx, :nx], Aa[nx, nx] = Ad, T * track, 1.0
        Ba = np.concatenate([Bd, [0.0]])
        _, P = dlqr(Aa, Ba[:, None], Q, np.array([[R]]))
        Phi, Gamma = condensed_prediction(Aa, Ba, N)
        Qbar = scipy.linalg.block_diag(*([Q] * (N - 1) + [P]))
        H = 2.0 * (Gamma.T @ Qbar @ Gamma + R * np.eye(N))
        self.F = 2.0 * Gamma.T @ Qbar @ Phi  # f = F xi_0
        # The unconstrained minimizer mu = K_free xi_0 (slack 0): the solution whenever it is feasible.
        self.K_free = -np.linalg.solve(H, self.F)
        self.pitch_index = pitch_index
        G = None
        if pitch_index is not None:  # soft pitch rows with one slack s >= 0: theta_j -+ s within the bound
            rows = Gamma[pitch_index :: nx + 1]
            self.Phi_pitch = Phi[pitch_index :: nx + 1]
            # Pitch deviations of the unconstrained plan: (Phi_pitch + rows K_free) xi_0.
            self.pitch_free = self.Phi_pitch + rows @ self.K_free
            G = np.block([[rows, np.ones((N, 1))], [rows, -np.ones((N, 1))]])
            slack_weight = _SLACK_WEIGHT * pitch_weight
            H = scipy.linalg.block_diag(H, [[2.0 * slack_weight]])
            self.slack_linear = slack_weight
        self.n_var = H.shape[0]
        #: The largest input change per decision [rad] (None: no rate rows, the QP as without them).
        self.step_limit = step_limit
        if step_limit is not None:  # rows mu_j - mu_{j-1}, j = 1..N-1 (u_j - u_{j-1}: u_t - d^ cancels)
            D = np.zeros((N - 1, self.n_var))
            D[:, 1:N] += np.eye(N - 1)
            D[:, : N - 1] -= np.eye(N - 1)
            G = D if G is None else np.vstack([G, D])
        self.qp = DenseQP(H, G, design.solver)
        # Steady state (x_t, u_t) for the output reference: [[Ad - I, Bd], [c^T, 0]] (x_t, u_t) = rhs.
        target = np.zeros((nx + 1, nx + 1))
        target[:nx, :nx], target[:nx, nx], target[nx, :nx] = Ad - np.eye(nx), Bd, track
        self.target_inverse = np.linalg.inv(target)
        self.Bd = Bd
        # Estimator of (x, d), d constant (a random walk in the filter design).
        self.Ae = np.zeros((nx + nd, nx + nd))
        self.Ae[:nx, :nx], self.Ae[:nx, nx], self.Ae[nx:, nx:] = Ad, Bd, np.eye(nd)
        self.Be = np.concatenate([Bd, np.zeros(nd)])
        W = np.zeros((nx + nd, nx + nd))
        W[:nx, :nx] = np.outer(Bd, Bd) * design.process_noise**2 + 1e-14 * np.eye(nx)
        W[nx:, nx:] = np.eye(nd) * design.disturbance_noise**2
        self.Ce = np.column_stack([C, np.zeros(ny)])
        V = np.eye(C.shape[0]) * design.measurement_noise**2
        self.L = kalman_gain(self.Ae, self.Ce, W, V)

    def steady_state(self, forcing: np.ndarray, reference: float) -> tuple[np.ndarray, float]:
        """``(x_t, u_t)`` with ``(Ad - I) x_t + Bd u_t + forcing = 0`` and ``c^T x_t = reference``."""
        solution = self.target_inverse @ np.concatenate([-forcing, [reference]])
        return solution[: self.nx], float(solution[self.nx])

    def solve(
        self,
        xi0: np.ndarray,
        u_target: float,
        u_max: float,
        pitch_bounds: tuple[float, float] | None = None,
        shortcut: bool = True,
        previous: float = 0.0,
    ) -> tuple[np.ndarray, bool]:
        """The input deviations ``mu (N,)`` and whether the QP was solved.

        ``previous``: the input applied over the last interval (read only with ``step_limit``).
        """
        N, limit = self.N, self.step_limit
        mu = self.K_free @ xi0
        low, high = -u_max - u_target, u_max - u_target
        if limit is not None:  # the first move's rate bound joins its box: |u_0 - previous| <= limit
            low0, high0 = max(-u_max, previous - limit) - u_target, min(u_max, previous + limit) - u_target
        if shortcut and mu.min() >= low and mu.max() <= high:
            feasible = True
            if limit is not None:
                steps = np.diff(mu)
                feasible = (
                    low0 <= mu[0] <= high0 and steps.min(initial=0.0) >= -limit and steps.max(initial=0.0) <= limit
                )
            if feasible and (self.pitch_index is None or pitch_bounds is None):
                return mu, True
            if feasible:
                pitch = self.pitch_free @ xi0
                if pitch.min() >= pitch_bounds[0] and pitch.max() <= pitch_bounds[1]:
                    return mu, True  # the KKT conditions hold with the slack at 0 (its cost is increasing)
        f = self.F @ xi0
        lower = np.full(self.n_var, -u_max - u_target)
        upper = np.full(self.n_var, u_max - u_target)
        if self.pitch_index is not None and pitch_bounds is not None:
            free = self.Phi_pitch @ xi0
            lo, hi = pitch_bounds
            f = np.concatenate([f, [self.slack_linear]])
            lower[N], upper[N] = 0.0, np.inf
            lower = np.concatenate([lower, lo - free, np.full(N, -np.inf)])
            upper = np.concatenate([upper, np.full(N, np.inf), hi - free])
        if limit is not None:
            lower[0], upper[0] = low0, high0
            lower = np.concatenate([lower, np.full(N - 1, -limit)])
            upper = np.concatenate([upper, np.full(N - 1, limit)])
        x, ok = self.qp.solve(f, lower, upper)
        return x[:N], ok


class MPC(Policy):
    """Linear MPC with a disturbance estimator for BAUVYaw-v0 or DivePlane-v0; design: :class:`MPCDesign`."""

    name = "mpc"
    design_class = MPCDesign
    act_writes_state_in_place = False  # act() assigns new arrays to the state keys
    check_observation_bounds = True

    def __init__(self, env: gym.Env, design: MPCDesign | None = None) -> None:
        super().__init__(env, design)
        fields = tuple(getattr(self.env, "observation_fields", ()) or ())
        self.dive_plane = fields == _DIVE_FIELDS
        if not self.dive_plane:
            yaw_model(self.env, self.name)  # TypeError for anything but the two AUV envs
        self.u_max = float(self.env.control_limit)
        self.T = float(self.env.T)
        d = self.design
        self._plans: dict[float, tuple[_Plan, np.ndarray, float]] = {}
        self._actuator_settings()
        if self.dive_plane:
            if not hasattr(self.env, "nominal_model"):
                raise TypeError("mpc needs a BAUVYaw-v0 or DivePlane-v0 environment")
            self.model = self.env.nominal_model
            self.N = d.horizon or _DIVE_HORIZON
            self.depth_tolerance = d.output_tolerance or 0.5
            limit = d.pitch_limit if d.pitch_limit is not None else float(getattr(self.env, "max_pitch", 60 * DEG))
            self.pitch_limit = limit
            self.nx = 4
            self._dive_plan(self.model.U)
        else:
            sd, self.full_state = yaw_model(self.env, self.name)
            self.N = d.horizon or _BAUV_HORIZON
            self.du = sd.du
            tol = d.output_tolerance or 2.0 * DEG
            Q = bryson([math.inf, math.inf, tol, tol * d.integral_time])
            psi = np.array([0.0, 0.0, 1.0])
            C = np.eye(3) if self.full_state else psi[None]
            try:
                plan = _Plan(
                    sd.Ad, sd.Bd, C, psi, Q, 1.0 / self.u_max**2, self.N, self.T, d, step_limit=self.step_limit
                )
            except ValueError as err:
                raise SettingError(f"mpc: {err}; check output_tolerance") from None
            self._plans[0.0] = (plan, np.zeros(3), 0.0)
            self.nx = 3
        self.diagnostics = {"decisions": 0, "qp_solves": 0, "solver_failures": 0}
        #: Try the unconstrained minimizer first (exact when feasible); False sends every decision
        #: to the QP backend (to exercise or time it).
        self.shortcut = True

    def _actuator_settings(self) -> None:
        """The env's actuator stage as its task defines it: ``step_limit``, the largest input change
        per decision [rad] (None: off; the task's ``bias_step_limit`` or ``fin_step_limit``), on the
        dive plane the servo's decay per interval, and ``_actuate(command, previous)``, the task's
        own actuator function (``limit_bias`` or ``actuate``), which the previous-input bookkeeping
        calls so that it is the env's rule."""
        task = getattr(self.env, "task", self.env)  # a gym env's task, or the task itself (a vector env's policy view)
        if self.dive_plane:
            limit, self.servo_decay = getattr(task, "fin_step_limit", None), getattr(task, "servo_decay", None)
            self._actuate = partial(actuate, task)
        else:
            limit, self.servo_decay = getattr(task, "bias_step_limit", None), None
            self._actuate = partial(limit_bias, task)
        if limit is not None and not (isinstance(limit, float) and 0.0 < limit < math.inf):
            raise SettingError(f"mpc: the env's rate limit must be a positive number of rad per step, got {limit!r}")
        self.step_limit: float | None = limit

    def _dive_plan(self, U: float) -> tuple[_Plan, np.ndarray, float]:
        """The plan at speed U (built once per speed: the fixed linearization about trim)."""
        key = float(U)
        if key not in self._plans:
            if not U > 0.0:
                raise ValueError(f"mpc: observation U (forward speed) must be > 0 m/s, got {U!r}")
            coefficients = self.model.coefficients if key == float(self.model.U) else self.model.coefficients_at(key)
            Ad, Bd, x_trim, delta_trim = linearize_dive_plane(coefficients, self.T)
            tol = self.depth_tolerance
            Q = bryson([math.inf, math.inf, tol, self.pitch_limit, tol * self.design.integral_time])
            try:
                track = np.array([0.0, 0.0, 1.0, 0.0])
                R = 1.0 / self.u_max**2
                plan = _Plan(Ad, Bd, np.eye(4), track, Q, R, self.N, self.T, self.design, 3, Q[3, 3], self.step_limit)
            except ValueError as err:
                raise SettingError(f"mpc: {err}; check output_tolerance, pitch_limit") from None
            self._plans[key] = (plan, x_trim, delta_trim)
        return self._plans[key]

    def initial_state(self, n: int) -> ControllerState:
        # Estimator prior (x, d) in the model's coordinates at the env's start x(0) = 0, and the
        # last feasible plan of absolute inputs (NaN: none yet).
        prior = np.zeros((n, self.nx + self._plans[next(iter(self._plans))][0].nd))
        if self.dive_plane:
            _, x_trim, _ = self._dive_plan(self.model.U)
            prior[:, :4] = -x_trim
        return {
            "prior": prior,
            "q": np.zeros(n),
            "plan": np.full((n, self.N), np.nan),
            "started": np.zeros(n, dtype=bool),
            # The input applied over the previous interval [rad] (with a rate limit): the env's
            # actuator starts every episode at 0.
            "previous": np.zeros(n),
        }

    def act(self, observation: np.ndarray, state: ControllerState) -> np.ndarray:
        n = observation.shape[0]
        prior, plans, q = state["prior"].copy(), state["plan"].copy(), state["q"].copy()
        previous = state["previous"].copy()
        u = np.empty(n)
        for i in range(n):
            u[i], plans[i], prior[i], q[i], previous[i] = self._act_row(
                observation[i], prior[i], plans[i], float(q[i]), bool(state["started"][i]), float(previous[i])
            )
        state["prior"], state["plan"], state["q"], state["previous"] = prior, plans, q, previous
        state["started"] = np.ones(n, dtype=bool)
        if self.step_limit is not None:
            return u[:, None]  # already the normalized actions the env receives (see _command)
        return (u / self.u_max)[:, None]

    def _act_row(
        self, obs: np.ndarray, prior: np.ndarray, plan_inputs: np.ndarray, q: float, started: bool, previous: float
    ) -> tuple[float, np.ndarray, np.ndarray, float, float]:
        self.diagnostics["decisions"] += 1
        if self.dive_plane:
            plan, x_trim, u_trim = self._dive_plan(obs[5])
            if not started:  # the model's coordinates at the observed speed
                prior = prior.copy()
                prior[:4] = -x_trim
            estimate = prior + plan.L @ (obs[:4] - x_trim - plan.Ce @ prior)
            x_t, u_dev = plan.steady_state(plan.Bd * estimate[4], obs[4])  # deviation coordinates about the trim
            u_target = u_trim + u_dev
            theta_t = x_trim[3]
            error = obs[2] - obs[4]
            bounds = (-self.pitch_limit - theta_t, self.pitch_limit - theta_t)
        else:
            plan, _, _ = self._plans[0.0]
            if self.full_state:
                y, r_cmd, y_m = obs[:3], obs[3], obs[4]
            else:
                y, r_cmd, y_m = obs[:1], obs[1], obs[2]
            estimate = prior + plan.L @ (y - plan.Ce @ prior)
            # The reference as a ramp through y_m(k) and r(k) = y_m(k+1): a steady ramp of the model.
            ramp = np.array([0.0, 0.0, r_cmd - y_m])
            x_t, u_target = plan.steady_state(self.du + plan.Bd * estimate[3] - ramp, y_m)
            u_trim, bounds = 0.0, None
            error = obs[2] - obs[4] if self.full_state else obs[0] - obs[2]
        xi0 = np.concatenate([estimate[: self.nx] - x_t, [q]])
        backend_before = plan.qp.backend_solves
        mu, ok = plan.solve(xi0, u_target, self.u_max, bounds, self.shortcut, previous)
        self.diagnostics["qp_solves"] += plan.qp.backend_solves - backend_before
        if ok:  # absolute inputs; u_target is the absolute steady input
            inputs = np.minimum(np.maximum(mu + u_target, -self.u_max), self.u_max)
        else:
            self.diagnostics["solver_failures"] += 1
            shifted = np.concatenate([plan_inputs[1:], plan_inputs[-1:]])
            inputs = np.where(np.isnan(shifted), min(max(u_target, -self.u_max), self.u_max), shifted)
            if self.step_limit is not None:  # the next move projected onto the rate limit
                inputs[0] = min(max(inputs[0], previous - self.step_limit), previous + self.step_limit)
        u = float(inputs[0])
        action = applied = u
        if self.step_limit is not None:
            action, u, applied = self._command(u, previous)
            inputs[0] = u
        deviation = applied - u_trim  # the input the plant gets over the interval
        next_prior = plan.Ae @ estimate + plan.Be * deviation
        if not self.dive_plane:
            next_prior[:3] += self.du
        if abs(u) < self.u_max:  # conditional integration: q is held at the input limit (no windup)
            q += self.T * error
        if self.step_limit is not None:
            return action, inputs, next_prior, q, applied
        return u, inputs, next_prior, q, previous

    def _command(self, u: float, previous: float) -> tuple[float, float, float]:
        """``(normalized action, commanded input, applied input)`` for the planned input ``u``.

        The env receives the action in the action space's dtype (float32), computes the command
        ``a * control_limit`` and then its actuator (servo, then the rate limit) from the input
        applied over the previous interval. The action is rounded here as the env will see it; when
        the rounding (or the QP's tolerance) puts the change beyond the limit, the action is
        replaced by the rounded bound and moved by ulps towards ``previous`` until the change is
        within it, so the env's limiter never acts. The applied input mirrors the env's actuator.
        """
        limit, decay = self.step_limit, self.servo_decay
        dtype = self._action_dtype.type
        a = dtype(min(max(u / self.u_max, -1.0), 1.0))
        for attempt in range(_ROUNDING_STEPS):
            command = float(a) * self.u_max
            applied, limited = self._actuate(command, previous)
            if not limited:
                break
            side = 1.0 if applied > previous else -1.0
            if attempt == 0:  # the command at the bound: change (c - p)(1 - decay) = side * limit
                bound = previous + side * limit / (1.0 if decay is None else 1.0 - decay)
                a = dtype(min(max(bound / self.u_max, -1.0), 1.0))
            else:
                a = np.nextafter(a, dtype(-side * np.inf))
        else:  # not reached for limits above the float32 resolution of the command
            command = float(a) * self.u_max
            applied, _ = self._actuate(command, previous)
        return float(a), command, applied
