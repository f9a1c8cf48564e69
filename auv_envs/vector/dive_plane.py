"""``DivePlane-v0`` as a native vector environment: the task kernel on ``(n,)`` arrays of rows.

A thin adapter over :mod:`auv_envs.tasks.dive_plane`, the same stage functions the single env
calls on floats: row ``i`` is the single :class:`~auv_envs.envs.dive_plane.DivePlaneEnv` with the
same settings and seed. The per-episode draws (true plant, speed, depth command) come from
per-row generators (:class:`~auv_envs.vector.common.UniformStreams`) for all resetting rows at
once; the plant step is the model's RK4 over rows (one matrix product per stage).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode

from auv_envs.models.remus import N_COEFFICIENTS, RowPlants
from auv_envs.scenarios import Scenario, get_scenario
from auv_envs.tasks.dive_plane import (
    ENV_ID,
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
from auv_envs.tasks.sensors import RowSensor
from auv_envs.vector.common import DrawnAhead, NativeVectorEnv, UniformStreams

__all__ = ["DivePlaneVectorEnv"]


class DivePlaneVectorEnv(NativeVectorEnv):
    """``num_envs`` independent ``DivePlane-v0`` environments stepped as one batch.

    Created by ``gym.make_vec("DivePlane-v0", num_envs=N, **kwargs)`` or directly. Every
    keyword of ``DivePlane-v0`` is accepted and means the same (shared by all rows: per-row
    randomness comes from ``plant_uncertainty``, ``speed=(lo, hi)``, ``depth="random"`` and
    the sensor axes, with per-row seeds), plus ``autoreset_mode``, ``max_episode_steps`` and ``return_info`` as in
    :class:`~auv_envs.vector.bauv_yaw.BAUVYawVectorEnv`, whose docstring describes the seeding
    convention (``seed=s`` gives row ``i`` the seed ``s + i``), the three autoreset modes
    (default ``NextStep``, declared in ``metadata["autoreset_mode"]``), the in-env time limit,
    the action checks (shape ``(num_envs, 1)``, ``ValueError`` on a wrong shape or NaN, state
    untouched) and the ``info`` layout (the single env's keys as arrays with ``_key`` masks).

    Attributes: ``config`` (the settings); ``single_env`` is the task
    (:class:`~auv_envs.tasks.dive_plane.DivePlaneTask`, also ``task``), not a gym env: what
    policies read from an env (``baselines.make(name, venv.single_env)``: ``nominal_model``,
    ``T``, ``control_limit``, ``observation_fields``, the spaces, ``spec``, ``signal_names``,
    ``unwrapped``); ``nominal_model``, ``T``, ``dt``, ``n_steps``, ``max_fin_angle``,
    ``control_limit``, ``observation_fields``, ``signal_names``.
    """

    ENV_ID = ENV_ID

    def __init__(
        self,
        num_envs: int = 1,
        *,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        max_episode_steps: int | None = None,
        return_info: bool = True,
        render_mode: str | None = None,
        scenario: str | None = None,
        config: DivePlaneConfig | None = None,
        **settings: Any,
    ) -> None:
        n = self._configure(num_envs, autoreset_mode, max_episode_steps, return_info, render_mode)
        self.scenario: Scenario | None = get_scenario(scenario, ENV_ID) if scenario is not None else None
        self.config = make_config(scenario, config, **settings)
        task = DivePlaneTask(self.config)
        self._adopt_task(task)  # the policy view (see the class docstring) and the spaces
        self.dt, self.max_fin_angle = task.T, task.control_limit

        self._streams = UniformStreams(n)
        fixed = task.fixed_true_model
        self._plants = RowPlants(fixed.coefficients, n)  # one shared plant until rows draw their own
        self._U = np.full(n, fixed.U)
        self._x = np.repeat(np.array(task.initial_state)[:, None], n, axis=1)  # rows w, q, z, theta
        self._cs = cos_sin(self._x[3])
        self._X = np.zeros(n)
        self._k = np.zeros(n, dtype=np.int64)
        self._done: np.ndarray | None = None  # rows that ended and wait for their reset
        # The depth command: one sequence shared by the rows, or a constant per row (a number,
        # or drawn at each reset for depth="random").
        self._sequence = task.reference_sequence
        self._depth = np.full(n, task.command if isinstance(task.command, float) else 0.0)
        self._r_k = self._reference()  # z_r(kT) of every row now (a new array at every step and reset)
        self._sensor = RowSensor(task.sensor, n) if task.sensor.active else None
        # Actuator stage: the fin angle applied over the previous interval, the last commanded
        # angle and rate-limit flags (new arrays at every step: info hands them out).
        self._fin = np.zeros(n)
        self._command = np.zeros(n)
        self._limited = np.zeros(n, dtype=bool)
        # Next episodes drawn ahead, in batches (see _prepare): speed, plant coefficients, depth.
        self._next_U = self._U.copy()
        self._next_coefficients = np.zeros((n, N_COEFFICIENTS)) if task.per_episode_plants else None
        self._next_depth = self._depth.copy()
        # A varying current: each row's noise key and deviation over the coming interval (new
        # arrays at every step and reset: info hands out the current), the next episodes' keys.
        self._current_keys = np.zeros(n, dtype=np.uint64)
        self._next_current_keys = np.zeros(n, dtype=np.uint64)
        self._deviation: tuple[np.ndarray, np.ndarray] | None = None
        if task.current_variation is not None:
            self._deviation = (np.zeros(n), np.zeros(n))
        self._ahead = DrawnAhead(self._streams, np.zeros(n, dtype=bool))

    # ------------------------------------------------------------------ per-row episodes
    def _prepare(self, rows: np.ndarray) -> None:
        """Draw the next episode of each of ``rows`` from its stream (the single env's reset draws,
        in the same order): speed, true plant, depth command and sensor draws. Done ahead, for many
        rows at once (see :meth:`_begin_episodes`): building plants costs mostly per call."""
        task = self.task
        episode = task.episodes(self._streams.draw(rows, task.draws))
        if task.per_episode_plants:
            self._next_U[rows] = episode.U
            self._next_coefficients[rows] = episode.coefficients
        if episode.depth is not None:
            self._next_depth[rows] = episode.depth
        if self._sensor is not None and task.sensor.draws:
            self._sensor.prepare(rows, episode.sensor)
        if episode.current_key is not None:
            self._next_current_keys[rows] = episode.current_key
        self._ahead.drawn(rows)

    def _begin_episodes(self, rows: np.ndarray) -> None:
        """Start a new episode in each of ``rows`` (the single env's reset, per row).

        A row's next episode is drawn ahead (:meth:`_prepare`); when one of ``rows`` has none (or
        its stream was reseeded since), every row without one is drawn now, in one batch.
        """
        task = self.task
        if task.draws:
            stale = self._ahead.stale()
            if stale[rows].any():
                self._prepare(np.flatnonzero(stale))
            if task.per_episode_plants:
                self._U[rows] = self._next_U[rows]
                self._plants.set_rows(rows, self._next_coefficients[rows])
            if task.command == "random":
                self._depth = self._depth.copy()  # arrays handed out in info stay unchanged
                self._depth[rows] = self._next_depth[rows]
            self._ahead.used(rows)
            if self._deviation is not None:
                keys = self._current_keys[rows] = self._next_current_keys[rows]
                start = current_start(task, current_noise(keys, 0))
                self._deviation = tuple(d.copy() for d in self._deviation)  # info's arrays stay unchanged
                for d, d0 in zip(self._deviation, start, strict=True):
                    d[rows] = d0
        x0 = task.initial_state
        self._x[:, rows] = np.array(x0)[:, None]
        self._cs[0][rows] = math.cos(x0[3])
        self._cs[1][rows] = math.sin(x0[3])
        self._X = self._X.copy()
        self._X[rows] = 0.0
        self._k[rows] = 0
        self._r_k = self._reference()
        if task.actuator_active:
            self._fin[rows] = 0.0
            self._command, self._limited = self._command.copy(), self._limited.copy()
            self._command[rows] = 0.0
            self._limited[rows] = False
        if self._sensor is not None:
            self._sensor.start(rows, self._x)
        self._clear_done(rows)

    def _reference(self) -> np.ndarray:
        """``z_r(kT)`` of every row at its current step (a new array)."""
        if self._sequence is None:
            return self._depth.copy()
        return self._sequence.take(self._k)

    # ------------------------------------------------------------------ gymnasium API
    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        a = self._actions(actions)
        resetting = self._rows_to_restart()
        task = self.task
        a, delta, saturated = fin_input(task, a)
        if task.actuator_active:
            self._command = delta
            delta, self._limited = actuate(task, delta, self._fin)
            self._fin = delta.copy()
        x0 = self._x
        current = interval_current(task, self._deviation)
        with np.errstate(over="ignore", invalid="ignore"):  # a runaway row ends non-finite: outcome() ends it
            self._x = x = advance(task, x0, delta, self._plants, current)
            cs = cos_sin(x[3])
            self._X = distance_step(task, self._X, self._U, x0[0], self._cs, x[0], cs, current)
            self._k = k = self._k + 1
            self._r_k = r = self._reference()
            reward, terminated, truncated = outcome(task, x, r, a, k)
        if self._deviation is not None:  # before the restarts below, which draw their rows' d_0
            self._deviation = current_next(task, self._deviation, current_noise(self._current_keys, k))
        self._cs = cs
        if self._sensor is not None:
            self._sensor.record(x, k)
        if self.max_episode_steps is not None:
            truncated |= k >= self.max_episode_steps
        if resetting is not None:  # NextStep: these rows only reset in this step
            self._restart(resetting, reward, terminated, truncated, delta, saturated)
        obs = self._observation()
        step_info = self._info(delta, saturated, None)
        done = terminated | truncated
        if done.any():
            obs, step_info = self._end_step(done, obs, step_info, delta, saturated)
        return obs, reward, terminated, truncated, step_info

    def _observation(self) -> np.ndarray:
        x = self._x if self._sensor is None else self._sensor.observed()
        return observation(x, self._r_k, self._U)

    def _info(self, delta: np.ndarray, saturated: np.ndarray, mask: np.ndarray | None) -> dict[str, Any]:
        if not self.return_info:
            return {}
        x = tuple(v.copy() for v in self._x)  # the state arrays stay the env's
        extra = (self._command, self._limited) if self.task.actuator_active else (None, None)
        current = interval_current(self.task, self._deviation)
        return self._with_masks(
            info(self.task, self._k, x, self._r_k, delta, saturated, self._U.copy(), self._X, *extra, current), mask
        )
