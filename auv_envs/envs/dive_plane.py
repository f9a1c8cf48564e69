"""``DivePlane-v0``: depth control of the REMUS AUV with its stern plane (thesis chapter 3).

A thin Gymnasium adapter over the task kernel :mod:`auv_envs.tasks.dive_plane` (one row, on Python
floats): the env owns the spaces, seeding, the episode state, input checks and rendering.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from auv_envs.envs.base import TaskEnv
from auv_envs.envs.validation import scalar_action
from auv_envs.models.remus import RemusDivePlaneModel
from auv_envs.rendering import Panel, render_panels
from auv_envs.scenarios import Scenario, get_scenario
from auv_envs.tasks.dive_plane import (
    ENV_ID,
    FIGURE_LAYOUT,
    OBSERVATION_FIELDS,
    SIGNAL_NAMES,
    SIGNAL_UNITS,
    DivePlaneConfig,
    DivePlaneTask,
    actuate,
    advance,
    cos_sin,
    current_next,
    current_noise,
    current_start,
    distance_step,
    fin_input,
    info,
    interval_current,
    make_config,
    observation,
    outcome,
)
from auv_envs.tasks.sensors import FloatSensor
from auv_envs.units import DEG

__all__ = ["DivePlaneEnv"]


class DivePlaneEnv(TaskEnv):
    """Dive-plane (depth) control of the REMUS AUV with the stern fin (thesis chapter 3).

    ## Description
    The vehicle moves at constant forward speed U (2 m/s by default). Its heave velocity w,
    pitch rate q, depth z (positive down) and pitch angle theta obey the nonlinear heave-pitch
    equations (3.1) of Prestero's REMUS model with the parameters of Appendix I and Prestero's
    Z_uudelta = -9.64 (``parameter_set="prestero2001"``, the set that reproduces the thesis's
    chapter-3 figures; Appendix I misprints it as -6.15, kept as ``"thesis"``); weight and
    buoyancy differ (W = 299 N, B_o = 306 N), so holding a depth needs a non-zero trim fin
    angle and pitch. The agent sets the stern-plane angle delta_s once per control interval
    ``dt`` (0.05 s by default); it is held constant over the interval and the plant is
    integrated with fixed-step RK4 (substeps of at most ``integration_step`` = 0.02 s,
    within 1e-6 relative of a tight ``solve_ivp`` reference, tested). The task is to reach and
    hold a commanded depth z_r (relative to the start depth).

    Why dt = 0.05 s: 1200 decisions per minute suits RL, and it is fine for the fin-constrained
    SDRE of chapter 3 (fastest closed-loop pole at the origin about -2.6 1/s, |lambda| dt = 0.13;
    its results change by under 0.15 s in settling time at dt = 0.01 s). The unconstrained
    design (Case A1) has a pole near -29 1/s and its scenario uses dt = 5 ms.
    A command object for ``depth`` is anything with ``sequence(n_steps, T)`` returning the
    ``n_steps + 1`` values z_r(kT) (e.g. ``auv_envs.references.SetPoint`` with ``target`` in m),
    or a dict for ``auv_envs.references.make_command``.

    ## Action Space
    ``Box(-1, 1, (1,), float32)``: the normalized fin angle; ``delta_s = action * max_fin_angle``
    [rad] (default 20 deg, the thesis's delta_sm). Finite actions outside [-1, 1] are clipped
    (``info["fin_saturated"]`` is true when ``|action| >= 1``, i.e. the fin is at its stop).
    NaN/inf or a wrong shape raise ``ValueError`` and leave the state untouched. A positive
    fin angle pitches the nose down and makes the vehicle dive.

    ## Observation Space
    ``Box(-high, high, (6,), float32)``, SI units and radians, sampled at the decision instant kT:

    | index | field  | meaning                                               | unit  | bound (high) |
    |-------|--------|-------------------------------------------------------|-------|--------------|
    | 0     | w      | heave velocity (body frame, positive down)            | m/s   | 20           |
    | 1     | q      | pitch rate (positive nose up)                         | rad/s | 20           |
    | 2     | z      | depth relative to the start (positive down)           | m     | 1e4          |
    | 3     | theta  | pitch angle (positive nose up)                        | rad   | pi           |
    | 4     | z_ref  | depth command z_r(kT)                                 | m     | 1e4          |
    | 5     | U      | forward speed of the episode (constant per episode)   | m/s   | 20           |

    The bounds are never reached while an episode runs (|z_r| <= 1000 m, |e| <= max_depth_error,
    |theta| <= max_pitch); values are clipped into the box only after a runaway termination.

    ## Rewards
    ``reward = -[(e / depth_error_scale)^2 + fin_weight * action^2]`` with the depth error
    ``e = z((k+1)T) - z_r((k+1)T)`` (defaults: ``depth_error_scale`` = 1 m, ``fin_weight`` =
    0.1), so a step on target costs about 0 and a 1 m error costs 1. On termination the
    remaining steps are charged at the bound's cost ``(max_depth_error/depth_error_scale)^2 +
    fin_weight`` each (the largest cost of a running step), so ending an episode early never pays.

    ## Starting State
    ``x(0) = (w, q, z, theta) = 0`` as in the thesis (or ``initial_state``), earth-fixed
    horizontal position X = 0. Random items are drawn at every reset from the env's
    ``np_random``, in this order: the true plant's 14 hydrodynamic coefficient factors
    (``plant_uncertainty = u > 0``: each uniform in [1 - u, 1 + u]), the speed (``speed=(lo,
    hi)``: uniform) and the depth command (``depth="random"``: uniform in +-``depth_range``).

    ## Episode End
    * ``terminated``: ``|theta| > max_pitch`` (default 60 deg), ``|e| > max_depth_error``
      (default 10 m) or a non-finite state.
    * ``truncated``: the duration is reached (``round(duration / dt)`` steps); no TimeLimit
      wrapper is needed.

    ## Arguments
    | keyword            | default        | meaning                                                        |
    |--------------------|----------------|----------------------------------------------------------------|
    | scenario           | None           | thesis case ``"ch3-A1"`` ... ``"ch3-A5"`` (sets the keywords below) |
    | depth              | ``"random"``   | z_r [m]: number (step at t = 0), ``"random"`` or a command object |
    | depth_range        | 3 m            | random depth commands uniform in +-depth_range [m]             |
    | speed              | 2 m/s          | U [m/s], or ``(lo, hi)``: uniform per episode                  |
    | duration           | 60 s           | episode length [s]                                             |
    | dt                 | 0.05 s         | control interval [s]                                           |
    | integration_step   | 0.02 s         | largest RK4 substep [s] (substeps = ceil(dt / integration_step)) |
    | max_fin_angle      | 20 deg (rad)   | fin angle for action = 1 [rad] (Case A1: 90 deg)               |
    | parameter_set      | prestero2001   | ``"prestero2001"`` (Z_uudelta = -9.64) or ``"thesis"`` (as printed) |
    | neutrally_buoyant  | False          | W = B_o (Case A5), in the nominal and the true plant           |
    | plant_perturbation | None           | p/p*: all 14 true coefficients scaled by 1 + p/p* (+-0.25 in ch. 3) |
    | plant_factors      | None           | fixed true-plant factors ``{coefficient: p_a/p*}``              |
    | plant_uncertainty  | 0.0            | u: random factors in [1-u, 1+u] per episode                    |
    | initial_state      | None (zeros)   | ``(w, q, z, theta)`` at reset                                  |
    | depth_error_scale  | 1 m            | reward error scale [m]                                         |
    | fin_weight         | 0.1            | reward weight of ``action^2``                                  |
    | max_pitch          | 60 deg (rad)   | termination bound on ``|theta|`` [rad]                         |
    | max_depth_error    | 10 m           | termination bound on ``|e|`` [m]                               |
    | parameters         | None           | nominal ``RemusParameters`` (instead of ``parameter_set``)     |
    | sensor_noise       | None           | ``{field: std}`` (w, q, z, theta; SI): white noise on the obs |
    | sensor_bias        | None           | ``{field: b}``: constant bias per episode, uniform in +-b      |
    | measurement_delay  | 0              | d: the observation at step k is the measurement of step k - d  |
    | fin_rate_limit     | None           | R [rad/s]: the applied fin changes by at most R dt per step    |
    | fin_time_constant  | 0 s            | tau [s]: first-order stern-plane servo (0: none)               |
    | current            | None           | ``(u_c, w_c)`` [m/s]: earth-frame water velocity (z down)      |
    | current_variation  | None           | ``(s_u, s_w)`` [m/s]: std of a Gauss-Markov current deviation  |
    | current_time_constant | 60 s        | tau [s] of that deviation's correlation ``exp(-t / tau)``      |
    | config             | None           | a :class:`~auv_envs.tasks.dive_plane.DivePlaneConfig` (alone)   |
    | render_mode        | None           | ``"rgb_array"``: depth vs command, fin angle, X-depth track     |

    Every keyword is checked once by :class:`~auv_envs.tasks.dive_plane.DivePlaneConfig` (type,
    finiteness, range; the error names the field): ``dt`` in [1e-4, 10] s, ``integration_step``
    in [1e-4, 1] s and at most 1000 substeps per interval, ``duration`` in [dt, 10^6 dt],
    ``|depth|``, ``depth_range``, ``max_depth_error`` <= 1000 m, speeds in (0, 20] m/s,
    ``max_fin_angle`` and ``max_pitch`` in (0, pi/2], plant factors in (0, 10],
    ``plant_perturbation`` in (-1, 1), ``depth_error_scale`` in [1e-3, 1e3] m, ``fin_weight`` in
    [0, 1e3], ``initial_state`` with ``|w|, |q| < 20`` and ``|theta| <= max_pitch``. A keyword
    given as None counts as not given (the scenario's value, then the default, applies).

    ## Robustness axes (all off by default; off, the env is the plain one bit for bit)
    * Sensor stage (:mod:`auv_envs.tasks.sensors`): only the measured fields w, q, z, theta pass
      through it; z_ref and U are exact and never delayed. Measurement k is ``x(kT) + bias + std *
      N(0, 1)`` (white, independent per field and step); the observation at step k is measurement
      ``k - d`` (measurement 0 repeated for k < d). The bias and the noise stream are drawn from
      ``np_random`` after the items above (one uniform per biased field, one seeding the noise), so
      ``reset(seed=...)`` reproduces a noisy episode and the draws of the plain env are unchanged.
      Noise: ``sensor_noise`` in [0, 5] m/s, [0, 5] rad/s, [0, 100] m, [0, 1] rad; bias alike;
      ``measurement_delay`` an integer in [0, 1000].
    * Actuator stage (:func:`~auv_envs.tasks.dive_plane.actuate`): the commanded angle
      ``action * max_fin_angle`` (clipped as always) goes through the servo, then the rate limit; the
      applied angle is held over the interval as before (the plant's RK4 is unchanged). Servo: the
      exact first-order response ``delta_c + (delta_prev - delta_c) exp(-dt / tau)`` over the
      interval, sampled at its end (a step command gives exactly ``delta_c (1 - exp(-k dt / tau))``).
      Rate limit: ``|delta_k - delta_{k-1}| <= R dt``. The fin starts at 0 in every episode. ``info``
      then also holds ``fin_command`` [rad] (commanded) next to ``fin_angle`` (applied) and
      ``fin_rate_limited``; ``fin_saturated`` still flags the command at its stop. ``fin_rate_limit``
      in (0, 100] rad/s, ``fin_time_constant`` in [0, 100] s.
    * Current: a constant, irrotational earth-frame water velocity. The state's w and the speed U
      are then relative to the water (U is the speed through the water the propulsion holds), so
      equations (3.1) hold unchanged in the relative velocity (Fossen, Handbook of Marine Craft
      Hydrodynamics and Motion Control, 2011, chapter on ocean currents), and the kinematics gain the current:
      ``zdot = w cos(theta) - U sin(theta) + w_c``, ``Xdot = U cos(theta) + w sin(theta) + u_c``.
      Components in [-5, 5] m/s.
    * Slowly varying current (``current_variation``): the water velocity is ``current`` plus a
      first-order Gauss-Markov deviation per component, held over each interval and updated
      exactly between them, ``d_{k+1} = a d_k + s sqrt(1 - a^2) n_{k+1}`` with ``a = exp(-dt / tau)``,
      ``n_k`` standard normal, ``d_0 = s n_0`` (stationary from the start); the same relative-
      velocity kinematics as above, the current's acceleration (of order s / tau) neglected
      (Fossen's slowly varying current). Its noise key is the episode's last uniform draw, after
      the sensor stage's. ``info`` then holds ``current_u`` and ``current_w`` [m/s], the water
      velocity from that sample on. Standard deviations in [0, 5] m/s, ``tau`` in (0, 1e4] s.
    * What a policy may use: the observation only. ``task.nominal_model`` stays the nominal plant
      (no noise, delay, actuator or current model); ``info`` holds the true state, for metrics.

    ``env.unwrapped.task`` (:class:`~auv_envs.tasks.dive_plane.DivePlaneTask`) holds the constants
    of the settings and is what a policy needs of the env; its other attributes (``T``,
    ``n_steps``, ``speed_range``, ...) and the settings' fields are readable on the env itself.
    ``env.unwrapped.nominal_model`` is the nominal :class:`RemusDivePlaneModel` (no
    perturbation; U = the fixed speed or the middle of the speed range): its ``sdc(x)`` gives
    the SDC factorization (3.7) a model-based controller uses (with the observed U via
    ``coefficients_at``). The true plant is never exposed to policies. ``info`` holds ``time``
    [s], ``z``, ``reference`` (z_r), ``error`` [m], ``fin_angle`` [rad], ``fin_angle_deg``
    [deg], ``fin_saturated``, ``w`` [m/s], ``q`` [rad/s], ``theta`` [rad], ``U`` [m/s] and ``X``
    [m] (earth-fixed horizontal distance, trapezoidal rule). After a reset,
    ``episode_command`` is the episode's depth command and ``reference_sequence`` its
    read-only samples ``z_r(kT)``, k = 0..n_steps [m].
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}
    signal_names = SIGNAL_NAMES
    signal_units = SIGNAL_UNITS
    ENV_ID = ENV_ID
    figure_layout = FIGURE_LAYOUT
    observation_fields = OBSERVATION_FIELDS

    def __init__(
        self,
        *,
        scenario: str | None = None,
        render_mode: str | None = None,
        config: DivePlaneConfig | None = None,
        **settings: Any,
    ) -> None:
        super().__init__()
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        self.scenario: Scenario | None = get_scenario(scenario, ENV_ID) if scenario is not None else None
        self.config = make_config(scenario, config, **settings)
        task = self.task = DivePlaneTask(self.config)
        self.render_mode = render_mode
        self.action_space = task.action_space
        self.observation_space = task.observation_space
        self.nominal_model = task.nominal_model
        self.T = self.dt = task.T
        self.n_steps = task.n_steps
        self.control_limit = task.control_limit
        c = task.fixed_true_model.coefficients
        self._set_plant(c.tolist(), float(c[18]), None)
        self._sequence = None if task.reference_sequence is None else task.reference_sequence.tolist()
        self._sensor = FloatSensor(task.sensor) if task.sensor.active else None
        self._fin = 0.0  # the fin angle applied over the previous interval (actuator stage)
        # A varying current: its deviation over the coming interval and the episode's normals per step.
        self._deviation: tuple[float, float] | None = None
        self._current_noise: tuple[list[float], list[float]] = ([], [])
        self._start_episode(task.command if task.command != "random" else 0.0)

    def __getattr__(self, name: str) -> Any:
        """The task's constants and the settings' fields (``speed_range``, ``max_pitch``, ...)."""
        if name.startswith("_") or "task" not in self.__dict__:
            raise AttributeError(name)
        for source in (self.__dict__["task"], self.__dict__["config"]):
            if hasattr(source, name):
                return getattr(source, name)
        raise AttributeError(f"{type(self).__name__} has no attribute {name!r}")

    # ------------------------------------------------------------------ episode state
    def _set_plant(self, c: list[float], U: float, factors: np.ndarray | None) -> None:
        self._c, self._U, self._factors = c, U, factors
        self._true_model: RemusDivePlaneModel | None = None

    @property
    def true_model(self) -> RemusDivePlaneModel:
        """The episode's true plant (for tests and diagnostics; never given to policies)."""
        if self._true_model is None:
            task = self.task
            self._true_model = (
                task.fixed_true_model if not task.per_episode_plants else task.true_model(self._factors, self._U)
            )
        return self._true_model

    @property
    def reference_sequence(self) -> np.ndarray:
        """The episode's depth command samples ``z_r(kT)``, k = 0..n_steps [m] (read-only)."""
        r = np.array(self._r)
        r.flags.writeable = False
        return r

    def _start_episode(self, command: Any) -> None:
        if isinstance(command, float):
            self._r = [command] * (self.n_steps + 1)
        else:
            self._r = self._sequence
        self.episode_command = command
        self._k = 0
        self._done = False
        self._x = x = self.task.initial_state
        self._cs = cos_sin(x[3])
        self._X = 0.0
        self._fin = 0.0
        self._history: list[tuple[float, float, float, float, float]] = [(0.0, x[2], self._r[0], 0.0, 0.0)]

    # ------------------------------------------------------------------ gymnasium API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        self._seed(seed, options)
        task = self.task
        episode = task.episodes(self.np_random.random((1, task.draws)))
        if task.per_episode_plants:
            factors = None if episode.factors is None else episode.factors[0]
            self._set_plant(episode.coefficients[0].tolist(), float(episode.U[0]), factors)
        self._start_episode(self.task.command if episode.depth is None else float(episode.depth[0]))
        r = self._r[0]
        x = self._x
        measured = x if self._sensor is None else self._sensor.start(episode.sensor[0], x)
        extra = (0.0, False) if task.actuator_active else (None, None)
        if task.current_variation is not None:  # the normals of every step, at once (one NumPy call)
            nu, nw = current_noise(episode.current_key, np.arange(task.n_steps + 1)).tolist()
            self._current_noise = (nu, nw)
            self._deviation = current_start(task, (nu[0], nw[0]))
        current = interval_current(task, self._deviation)
        return observation(measured, r, self._U), info(task, 0, x, r, 0.0, False, self._U, 0.0, *extra, current)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        a = scalar_action(action)
        if self._done:
            raise RuntimeError("step() called after the episode ended (terminated or truncated); call reset()")
        task = self.task
        a, delta, saturated = fin_input(task, a)
        command = limited = None
        if task.actuator_active:
            command = delta
            delta, limited = actuate(task, command, self._fin)
            self._fin = delta
        x0 = self._x
        current = interval_current(task, self._deviation)
        self._x = x = advance(task, x0, delta, self._c, current)
        cs = cos_sin(x[3])
        self._X = X = distance_step(task, self._X, self._U, x0[0], self._cs, x[0], cs, current)
        self._cs = cs
        self._k = k = self._k + 1
        if self._deviation is not None:
            nu, nw = self._current_noise
            self._deviation = current_next(task, self._deviation, (nu[k], nw[k]))
            current = interval_current(task, self._deviation)
        r = self._r[k]
        reward, terminated, truncated = outcome(task, x, r, a, k)
        self._done = terminated or truncated
        if self.render_mode is not None:
            self._history.append((k * self.T, x[2], r, delta, X))
        obs = observation(x if self._sensor is None else self._sensor.measure(x, k), r, self._U)
        step_info = info(task, k, x, r, delta, saturated, self._U, X, command, limited, current)
        return obs, reward, terminated, truncated, step_info

    # ------------------------------------------------------------------ rendering
    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        t, z, ref, fin, X = np.array(self._history).T
        return render_panels(
            [
                # Depth is positive down: plot -z so that diving goes down in the image.
                Panel([(t, -ref, (200, 60, 60)), (t, -z, (30, 80, 200))]),
                Panel([(t, np.zeros_like(t), (200, 200, 200)), (t, fin / DEG, (30, 140, 60))]),
                Panel([(X, -ref, (200, 60, 60)), (X, -z, (30, 80, 200))]),
            ]
        )
