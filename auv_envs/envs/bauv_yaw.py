"""``BAUVYaw-v0``: heading control of the biorobotic AUV with two oscillating pectoral fins.

A thin ``gymnasium.Env`` over the task kernel :mod:`auv_envs.tasks.bauv_yaw` (one row): the env
owns seeding, input checks, episode bookkeeping and rendering; the draws, the plant advance,
the reward and termination rule, the observation and the ``info`` fields are the kernel's.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from auv_envs.envs.base import TaskEnv
from auv_envs.envs.validation import scalar_action
from auv_envs.models.bauv import BAUVYawModel, IntersampleResponse
from auv_envs.references import REFERENCE_CHUNK, RandomCommand
from auv_envs.rendering import Panel, render_panels
from auv_envs.scenarios import Scenario, get_scenario
from auv_envs.tasks.bauv_yaw import (
    ENV_ID,
    FIGURE_LAYOUT,
    SIGNAL_NAMES,
    SIGNAL_UNITS,
    BAUVYawConfig,
    BAUVYawTask,
    applied_action,
    clip_observation,
    episode_draw_count,
    limit_bias,
    model_plant_maps,
    split_draws,
    step_info,
    step_outcome,
)
from auv_envs.tasks.bauv_yaw_rows import BAUVYawRow
from auv_envs.tasks.sensors import FloatSensor
from auv_envs.units import DEG

__all__ = ["BAUVYawEnv"]

_CHUNK_STEPS = np.arange(REFERENCE_CHUNK, dtype=float)


class BAUVYawEnv(TaskEnv):
    """Yaw-plane heading control of a biorobotic AUV with pectoral fins (thesis ch. 2, 4-6).

    ## Description
    The vehicle moves at constant forward speed U = 0.7 m/s. Two pectoral fins oscillate at
    f = 8 Hz; their periodic lateral force and yaw moment (a 4-harmonic Fourier series, linear
    in the fin bias angle beta, eqs. 2.1-2.5) drive the linearized sway-yaw dynamics (2.8)-(2.10).
    The agent chooses beta once per decision interval ``T = m_o / f`` (one fin cycle, 0.125 s,
    by default); the plant is advanced with the *exact* sampled-data model (4.6), so the state
    at the decision instants is the continuous-time state without integration error. The task
    is to make the heading psi follow the reference-model output ``y_m[k+1] = r[k]`` of a
    command r (set point, sinusoid, turn or random).

    ## Action Space
    ``Box(-1, 1, (1,), float32)``: the normalized bias angle; ``beta = action * max_bias``
    [rad] (default ``max_bias`` = 60 deg, enough for every thesis case unsaturated). Finite
    actions outside [-1, 1] are clipped (the actuator limit); ``info["bias_saturated"]`` is
    true when the applied bias is at the limit (``|action| >= 1``).
    NaN/inf or a wrong shape raise ``ValueError`` and leave the state untouched.

    ## Observation Space
    ``Box(-high, high, float32)``, radians and m/s, sampled at the decision instant kT. The
    bounds: 10 m/s for v, 10 rad/s for r (twice the envelope: the terminating step ends outside
    it), the command's largest ``|r(kT)|`` for ``psi_cmd`` and ``psi_ref``, and that plus
    ``max_heading_error + pi`` for psi (unwrapped). Every observation lies in the space: a
    terminal one beyond the bounds (long decision intervals) is clipped to them (``info`` keeps
    the state's values).

    | mode ``"state"`` | mode ``"output"`` | field     | meaning                              | unit  |
    |------------------|-------------------|-----------|--------------------------------------|-------|
    | 0                | --                | v         | lateral (sway) velocity              | m/s   |
    | 1                | --                | r         | yaw rate                             | rad/s |
    | 2                | 0                 | psi       | heading (unwrapped)                  | rad   |
    | 3                | 1                 | psi_cmd   | command r(kT) (= y_m[(k+1)T])        | rad   |
    | 4                | 2                 | psi_ref   | reference-model output y_m(kT)       | rad   |

    ``"state"`` is the state-feedback setting of chapter 4, ``"output"`` the output-feedback
    setting of chapters 5-6 (only the heading is measured).

    ## Rewards
    ``reward = -[(e / error_scale)^2 + bias_weight * action^2]`` with the tracking error
    ``e = psi[(k+1)T] - y_m[(k+1)T]`` (defaults: ``error_scale`` = 10 deg, ``bias_weight`` =
    0.1), so a well-tracking step costs about 0 and a 10 deg error costs 1. On termination by
    the error bound the remaining steps are charged at the bound's cost,
    ``(max_heading_error/error_scale)^2`` each, so ending an episode early never pays.

    ## Starting State
    ``x(0) = (v, r, psi) = 0`` and position ``(X, Y) = 0`` as in the thesis. With
    ``plant_uncertainty = p > 0`` the true plant's 12 coefficients (8 hydrodynamic, 4 fin
    vectors) are scaled by factors drawn uniformly in [1 - p, 1 + p] at every reset from the
    env's ``np_random``; random commands are drawn from it too.

    ## Episode End
    * ``terminated``: ``|e| > max_heading_error`` (default 90 deg), or the state leaves the
      validity envelope of the linearized model (``|v| > 5 m/s`` or ``|r| > 5 rad/s``), or a
      non-finite state.
    * ``truncated``: the scenario's duration is reached (``round(duration / T)`` steps, also
      ``spec.max_episode_steps``).
    * ``step()`` after either raises ``RuntimeError``; call ``reset()``.

    ## Arguments
    | keyword              | default         | meaning                                                  |
    |----------------------|-----------------|----------------------------------------------------------|
    | scenario             | None            | thesis case ``"ch4-A1"`` ... ``"ch6-A3"`` (command, duration, d_f) |
    | observation          | ``"state"``     | ``"state"`` or ``"output"``                              |
    | command              | ``"random"``    | command object, kind name or dict (``auv_envs.references``) |
    | duration             | 60 s            | episode length [s]                                        |
    | fin_offset           | 0.01 m          | fin moment arm d_f [m] (0.03944 m in chapter 6)           |
    | n_fins               | 1               | force/moment multiplier (see docs/reproduction.md)        |
    | fin_frequency        | 8 Hz            | fin oscillation frequency f [Hz]                          |
    | cycles_per_decision  | 1               | m_o: fin cycles per decision, T = m_o / f                 |
    | max_bias             | 60 deg (rad)    | bias angle for action = 1 [rad]                           |
    | plant_uncertainty    | 0.0             | p: random true-plant factors in [1-p, 1+p] per episode    |
    | plant_factors        | None            | fixed true-plant factors ``{name: factor}``               |
    | wave                 | None            | ``WaveDisturbance`` or its fields' dict (Remark 2); a list: their sum |
    | error_scale          | 10 deg (rad)    | reward error scale [rad]                                  |
    | bias_weight          | 0.1             | reward weight of ``action^2``                             |
    | max_heading_error    | 90 deg (rad)    | termination bound on ``|e|`` [rad]                        |
    | parameters           | section 4.3     | nominal ``BAUVParameters``                                |
    | sensor_noise         | None            | ``{field: std}`` (psi [rad], r [rad/s], v [m/s]): white noise |
    | sensor_bias          | None            | ``{field: b}``: constant bias per episode, uniform in +-b  |
    | measurement_delay    | 0               | d: the observation at step k is the measurement of k - d   |
    | bias_rate_limit      | None            | L [rad]: the applied bias changes by at most L per step    |
    | render_mode          | None            | ``"rgb_array"``: heading vs reference and X-Y track       |

    The settings (all but ``scenario`` and ``render_mode``) are a
    :class:`~auv_envs.tasks.bauv_yaw.BAUVYawConfig` (``env.config``; its docstring gives every
    keyword's valid range); the task's rules live in :mod:`auv_envs.tasks.bauv_yaw`, of which this
    env is the one-row case.

    ``env.unwrapped.nominal_model`` is the nominal :class:`BAUVYawModel` (no perturbation, no
    wave): what a model-based controller may use. The true plant is never exposed to policies.
    ``info`` holds ``time`` [s], ``psi``, ``reference`` (y_m), ``command`` (r), ``error`` [rad],
    ``bias`` [rad], ``bias_deg`` [deg], ``bias_saturated``, ``force`` [N] and ``moment`` [N m]
    (cycle means of the net fin force and moment), ``v`` [m/s], ``yaw_rate`` [rad/s], ``X``,
    ``Y`` [m]. :meth:`last_interval` gives the exact intersample response of the last step.

    ## Robustness axes (all off by default; off, the env is the plain one bit for bit)
    * Sensor stage (:mod:`auv_envs.tasks.sensors`): the measured fields are the observation's
      head, ``v, r, psi`` (``observation="state"``) or ``psi`` (``"output"``: noise on v or r is
      refused, they are not observed); ``psi_cmd`` and ``psi_ref`` are exact and never delayed.
      Measurement k is ``x(kT) + bias + std N(0, 1)`` (white, independent per field and step); the
      observation at step k is measurement ``k - d`` (measurement 0 repeated for k < d). The bias
      and the noise stream are drawn from ``np_random`` after the plant and the command (one
      uniform per biased field, one seeding the noise), so ``reset(seed=...)`` reproduces a noisy
      episode and the plain env's draws are unchanged. Noise and bias at most 0.2 rad (psi),
      0.5 rad/s (r), 0.5 m/s (v); ``measurement_delay`` an integer in [0, 1000].
    * ``bias_rate_limit`` (the fin mechanism's bias change per cycle): the commanded bias
      ``action * max_bias`` moves from the previous interval's applied bias (0 at a reset) by at
      most L per decision interval (L in (0, pi] rad); the applied bias is held over the interval
      as before, so the exact sampled-data model (4.6) stays exact. ``info`` then also holds
      ``bias_command`` [rad] next to ``bias`` (applied) and ``bias_rate_limited``.
    * The wave (Remark 2) is the disturbance axis: a harmonic at any frequency enters the exact
      sampled-data model through the wave oscillator (``wave={"frequency": ...}``). A list of
      harmonics (1 to 100; an empty list is refused, no wave is ``None``) is their sum, a
      broadband wave, exact by superposition (one oscillator per harmonic);
      :func:`auv_envs.models.waves.wave_components` builds one from a wave spectrum
      (Pierson-Moskowitz or any ``S(w)``, seeded random phases; its force scaling is a stated
      modelling assumption). The wave's phase restarts with each episode (``t = 0`` at a reset).
    * What a policy may use: the observation only; ``nominal_model`` stays the nominal plant and
      ``info`` holds the true state (for metrics).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 8}
    signal_names = SIGNAL_NAMES
    signal_units = SIGNAL_UNITS
    ENV_ID = ENV_ID
    figure_layout = FIGURE_LAYOUT

    def __init__(self, *, scenario: str | None = None, render_mode: str | None = None, **settings: Any) -> None:
        super().__init__()
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        self.scenario: Scenario | None = get_scenario(scenario, ENV_ID) if scenario is not None else None
        self.config = BAUVYawConfig.from_env_keywords(scenario, **settings)
        self.task = task = BAUVYawTask(self.config)
        self.render_mode = render_mode
        self.nominal_model = task.nominal_model
        self.T, self.n_steps, self.duration = task.T, task.n_steps, task.duration
        self.max_bias, self.control_limit = task.max_bias, task.control_limit
        self.observation_mode, self.observation_fields = task.observation_mode, task.observation_fields
        self.command = task.command
        self.plant_uncertainty, self.plant_factors, self.wave = task.plant_uncertainty, task.plant_factors, task.wave
        self.error_scale, self.bias_weight = task.error_scale, task.bias_weight
        self.max_heading_error = task.max_heading_error
        self.action_space = task.action_space
        self.observation_space = task.observation_space
        self._row = BAUVYawRow(task)
        self._draws = episode_draw_count(task.command, task.plant_uncertainty)
        self._sensor = FloatSensor(task.sensor) if task.sensor.active else None
        self._bias = 0.0  # the bias applied over the previous interval (bias_rate_limit)
        self._command, self._limited = 0.0, False  # the commanded bias and the limit's flag
        self._measured_high = task.observation_space.high[: len(task.sensor.fields)].tolist()
        self._check_measured = not task.sensor_inside_bounds  # else only terminating steps need it
        self._state_observed = task.observation_mode == "state"  # the measured fields: (v, r, psi) or (psi,)
        self.true_model: BAUVYawModel = task.fixed_true_model
        self._start_episode(None if isinstance(task.command, RandomCommand) else task.command)

    def _start_episode(self, command: Any) -> None:
        self.episode_command = command
        self._k = 0
        self._ended = False
        self._chunk_start = 0
        self._r = self._reference_chunk(0)
        self._row.start(self._r[0])
        self._x = (0.0, 0.0, 0.0)
        self._last_interval: tuple[np.ndarray, float, float] | None = None
        self._history: list[tuple[float, float, float, float, float]] = [(0.0, 0.0, 0.0, 0.0, 0.0)]

    def _reference_chunk(self, start: int) -> list[float]:
        """r(kT) for k = start .. start + REFERENCE_CHUNK - 1 (zeros before a random command is drawn)."""
        if self.episode_command is None:
            return [0.0] * REFERENCE_CHUNK
        return self.episode_command.values(start + _CHUNK_STEPS, self.T).tolist()

    # ------------------------------------------------------------------ gymnasium API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        self._seed(seed, options)
        command = self.command
        draws = self._draws + self.task.sensor_draws
        if draws:
            # One rng.random() call: the per-row stream the vector env reads (same numbers, same order).
            u = self.np_random.random(draws)[None]
            factors, command_u = split_draws(u[:, : self._draws], self.task, command)
            if factors is not None:  # the plant's own matrix exponential (the vector env builds many at once)
                self.true_model = self.task.true_model_from_factors(factors[0])
                self._row.set_plant(model_plant_maps(self.true_model))
            if command_u is not None:
                command = command.from_uniforms(command_u[0])
        self._start_episode(command)
        self._bias, self._command, self._limited = 0.0, 0.0, False
        if self._sensor is not None:
            values = self._x if self.observation_mode == "state" else self._x[2:]
            self._sensor.start(u[0, self._draws :] if draws else np.empty(0), values)
            return self._observation0(), self._info(0.0, False)
        return self._row.observation(), self._info(0.0, False)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        a = scalar_action(action)
        if self._ended or self._k >= self.n_steps:
            raise RuntimeError("step() called after the episode ended (terminated or truncated); call reset()")
        a, beta, saturated = applied_action(a, self.max_bias)
        if self.task.bias_step_limit is not None:
            self._command = beta
            beta, self._limited = limit_bias(self.task, beta, self._bias)
            self._bias = beta
        row, k = self._row, self._k
        row.advance(beta, k)
        self._last_interval = (self._x, beta, k * self.T)
        k1 = self._k = k + 1
        index = k1 - self._chunk_start
        if index == REFERENCE_CHUNK:
            self._chunk_start, index = k1, 0
            self._r = self._reference_chunk(k1)
        state = row.state
        state[4] = self._r[index]  # r[k+1]
        error, v, r, psi, _, reference = state
        self._x = (v, r, psi)
        reward, terminated = step_outcome(error, a, v, r, k1, self.task)
        truncated = (not terminated) and k1 >= self.n_steps
        self._ended = terminated
        info = self._info(beta, saturated)
        if self.render_mode is not None:
            self._history.append((info["time"], psi, reference, *row.XY))
        if self._sensor is None:
            obs = row.observation(terminated)
        else:  # the sensor stage (inline: a call per step counts here)
            measured = self._sensor.measure(self._x if self._state_observed else (psi,), k1)
            obs = np.array((*measured, state[4], reference), dtype=np.float32)
            if terminated or (self._check_measured and self._outside(measured)):
                obs = clip_observation(obs, self.observation_space.high)
        return obs, float(reward), terminated, truncated, info

    def _observation0(self) -> np.ndarray:
        """The reset's observation through the sensor stage: measurement 0 of the measured fields (the
        observation's head, ``(v, r, psi)`` or ``(psi,)``), then the exact command and reference-model
        output (:meth:`step` builds the later ones inline)."""
        measured = self._sensor.measurement0
        _, _, _, _, command, reference = self._row.state
        obs = np.array((*measured, command, reference), dtype=np.float32)
        # The sensor's error cannot leave the bounds (task.sensor_inside_bounds) unless checked here.
        if self._check_measured and self._outside(measured):
            return clip_observation(obs, self.observation_space.high)
        return obs

    def _outside(self, measured: tuple) -> bool:
        return any(abs(m) > h for m, h in zip(measured, self._measured_high, strict=True))

    def _info(self, beta: float, saturated: bool) -> dict[str, Any]:
        row = self._row
        _, v, r, psi, command, reference = row.state
        XY = row.XY if row.track_position else None
        limit = (self._command, self._limited) if self.task.bias_step_limit is not None else (None, None)
        loads = row.loads(beta)
        return step_info(self._k * self.T, (v, r, psi), reference, command, beta, saturated, loads, XY, *limit)

    # ------------------------------------------------------------------ diagnostics, rendering
    def last_interval(self, n_points: int = 33) -> IntersampleResponse:
        """Exact states, net fin force and moment inside the last decision interval (true plant)."""
        if self._last_interval is None:
            raise RuntimeError("last_interval() needs at least one step() since reset()")
        x0, beta, t0 = self._last_interval
        return self.true_model.intersample(np.array(x0), beta, t0, n_points)

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        t, psi, ref, X, Y = np.array(self._history).T
        return render_panels(
            [
                Panel([(t, ref / DEG, (200, 60, 60)), (t, psi / DEG, (30, 80, 200))]),
                Panel([(Y, X, (30, 140, 60))], equal_axes=True),
            ]
        )
