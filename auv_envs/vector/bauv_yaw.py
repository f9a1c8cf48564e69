"""``BAUVYaw-v0`` as a native vector environment: the task kernel's ``n``-row case.

A thin ``gymnasium.vector.VectorEnv`` over :mod:`auv_envs.tasks.bauv_yaw`: the per-episode
draws, the plant advance, the reward and termination rule, the observation and the ``info``
fields are the kernel's, as in the single env (its one-row case); this module owns the
per-row streams, per-row command settings, autoreset and the reference chunks.
``tests/test_vector_env.py`` checks the trajectories against N single envs.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode

from auv_envs.models.bauv import BAUVYawModel
from auv_envs.references import REFERENCE_CHUNK, CommandTable, RandomCommand, make_command
from auv_envs.scenarios import Scenario, get_scenario
from auv_envs.tasks.bauv_yaw import (
    CMD,
    ENV_ID,
    ERR,
    PSI,
    REF,
    BAUVYawConfig,
    BAUVYawTask,
    R,
    V,
    applied_action,
    clip_observation,
    drawn_plant_maps,
    episode_draw_count,
    limit_bias,
    model_plant_maps,
    split_draws,
    step_info,
    step_outcome,
)
from auv_envs.tasks.bauv_yaw_rows import BAUVYawRows, DrawnPlants
from auv_envs.tasks.sensors import RowSensor
from auv_envs.vector.common import DrawnAhead, NativeVectorEnv, UniformStreams, parse_autoreset_mode

__all__ = ["BAUVYawVectorEnv", "parse_autoreset_mode"]

#: When a row's chunk runs out, the rows that have used at least this many samples of theirs get
#: their next chunk in the same evaluation: rows whose episodes ended at different times would
#: otherwise each need an evaluation (~40 NumPy calls) of their own, nearly every step.
REFILL_WITH = REFERENCE_CHUNK // 2


class BAUVYawVectorEnv(NativeVectorEnv):
    """``num_envs`` independent ``BAUVYaw-v0`` environments stepped as one batch.

    Created by ``gym.make_vec("BAUVYaw-v0", num_envs=N, **kwargs)`` (the registered
    ``vector_entry_point``) or directly. Every keyword of ``BAUVYaw-v0`` is accepted and means
    the same (one :class:`~auv_envs.tasks.bauv_yaw.BAUVYawConfig`, ``venv.config``); in addition:

    | keyword           | default      | meaning                                                     |
    |-------------------|--------------|-------------------------------------------------------------|
    | command           | (env's)      | one command for all rows, or a sequence of ``num_envs``     |
    |                   |              | commands (objects, kind names or dicts), one per row         |
    | plant_factors     | None         | one ``{name: factor}`` dict for all rows, or a sequence of   |
    |                   |              | ``num_envs`` dicts (``None`` entries: nominal plant)         |
    | autoreset_mode    | ``NextStep`` | ``AutoresetMode`` (or its value): ``NextStep``, ``SameStep``  |
    |                   |              | or ``Disabled``; also in ``metadata["autoreset_mode"]``       |
    | max_episode_steps | None         | extra time limit in steps (as ``gym.make``'s ``TimeLimit``)  |
    | track_position    | True         | integrate the position X, Y (2.7) (``info``); False skips it |
    |                   |              | (no ``X``/``Y`` in ``info``); also skipped with              |
    |                   |              | ``return_info=False`` (nothing would show it)                |
    | return_info       | True         | False: ``info`` is ``{}`` (with ``SameStep``: only           |
    |                   |              | ``final_obs``/``final_info = {}``), for loops that ignore it  |

    Seeding: each row owns a ``numpy`` Generator (:class:`~auv_envs.vector.common.UniformStreams`);
    ``reset(seed=s)`` seeds row ``i`` with ``s + i`` (Gymnasium's convention),
    ``reset(seed=[s_0, ..., s_{N-1}])`` with ``s_i``, ``None`` entries keep the row's generator.
    A row draws its episodes (true plant with ``plant_uncertainty > 0``, then a random command)
    from its own stream exactly as the single env draws them from its ``np_random``, so row ``i``
    seeded ``s_i`` reproduces ``gym.make("BAUVYaw-v0", ...)`` reset with ``seed=s_i`` (same
    command, plant and trajectory, up to the round-off of batched products).

    Autoreset (Gymnasium 1.x, https://farama.org/Vector-Autoreset-Mode):

    * ``NextStep`` (default, as ``SyncVectorEnv``): a row that ended at step t is reset at step
      t+1; that step ignores its action and returns the reset observation, reward 0,
      ``terminated = truncated = False`` and the reset ``info``.
    * ``SameStep``: a row that ends is reset in the same step; the returned observation and
      ``info`` are the reset ones, the last observation and info of the episode are in
      ``info["final_obs"]`` (object array, ``None`` for other rows) and ``info["final_info"]``,
      masked by ``info["_final_obs"]``/``info["_final_info"]``. Used by the SB3 adapter.
    * ``Disabled``: rows that ended must be reset with ``reset(options={"reset_mask": mask})``
      before the next ``step`` (which otherwise raises ``RuntimeError``).

    The time limit (``round(duration / T)`` steps, and ``max_episode_steps`` if given) is
    handled inside: ``truncated`` is set on the last step of the episode.

    ``step(actions)`` takes actions of shape ``(num_envs, 1)`` (or ``(num_envs,)``) in the
    normalized units of the single env; a wrong shape, a non-number or NaN/inf raise
    ``ValueError`` (naming the expected shape and the bad rows) and leave every row untouched.
    ``info`` is a dict of arrays with the single env's keys, each with a mask ``_key``
    (Gymnasium's vector-info convention; at a partial reset only the reset rows are marked).
    Every returned array is new (no aliasing of the env's buffers or of earlier steps). The
    observation is a ``(num_envs, n_obs)`` float32 array in column-major (Fortran) order, the
    cheap cast of the state rows; ``np.ascontiguousarray(obs)`` if C order is needed.

    Attributes: ``single_env`` is the task (:class:`~auv_envs.tasks.bauv_yaw.BAUVYawTask`), not
    a gym env: what policies read from an env (``baselines.make(name, venv.single_env)``:
    ``nominal_model``, ``T``, ``max_bias``, ``control_limit``, ``observation_fields``, spaces,
    ``spec``, ``signal_names``, ``unwrapped``); also ``config``, ``nominal_model``, ``T``,
    ``n_steps``, ``max_bias``, ``control_limit``, ``observation_mode``, ``observation_fields``,
    ``signal_names``, ``commands`` (the per-row command settings), ``episode_commands`` and
    ``true_models`` (per row, the current episode's; with plant uncertainty built from the
    row's factors on first access), ``plant_build_fallbacks`` (plants whose batched maps fell
    back to the matrix exponential, near a resonance; 0 for the BAUV's slow real modes).
    """

    ENV_ID = ENV_ID

    def __init__(
        self,
        num_envs: int = 1,
        *,
        scenario: str | None = None,
        command: Any = None,
        plant_factors: dict[str, float] | Sequence[dict[str, float] | None] | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        max_episode_steps: int | None = None,
        return_info: bool = True,
        track_position: bool = True,
        render_mode: str | None = None,
        **settings: Any,
    ) -> None:
        n = self._configure(num_envs, autoreset_mode, max_episode_steps, return_info, render_mode)
        if not isinstance(track_position, bool | np.bool_):
            raise TypeError(f"track_position must be a bool, got {track_position!r}")
        # X, Y are only reported in info: without info there is nothing to integrate them for.
        self.track_position = bool(track_position) and self.return_info
        per_row_commands = isinstance(command, list | tuple)
        per_row_plants = isinstance(plant_factors, list | tuple)
        if per_row_commands and len(command) != n:
            raise ValueError(f"command: a sequence must have num_envs = {n} entries, got {len(command)}")
        if per_row_plants and len(plant_factors) != n:
            raise ValueError(f"plant_factors: a sequence must have num_envs = {n} entries, got {len(plant_factors)}")
        config = BAUVYawConfig.from_env_keywords(
            scenario,
            command=None if per_row_commands else command,
            plant_factors=None if per_row_plants else plant_factors,
            **settings,
        )
        if per_row_plants and config.plant_uncertainty > 0.0:
            raise ValueError("give plant_factors or plant_uncertainty, not both")
        self.config = config
        self.scenario: Scenario | None = get_scenario(scenario, ENV_ID) if scenario is not None else None
        self.commands = [make_command(c) for c in command] if per_row_commands else [config.command] * n
        # One task; its observation bounds are the union over the rows' commands.
        probe = BAUVYawTask(config)
        high = np.max([probe.observation_high(c) for c in {id(c): c for c in self.commands}.values()], axis=0)
        task = BAUVYawTask(config, observation_high=high)
        self._adopt_task(task)  # the policy view (see the class docstring) and the spaces
        self.max_bias = task.max_bias
        self.observation_mode = task.observation_mode
        self.plant_uncertainty, self.wave = task.plant_uncertainty, task.wave

        # Rows that share a command setting draw their episodes together.
        ids: dict[int, int] = {}
        self._specs: list[Any] = []
        self._spec_of_row = np.empty(n, dtype=np.intp)
        for i, spec in enumerate(self.commands):
            if id(spec) not in ids:
                ids[id(spec)] = len(self._specs)
                self._specs.append(spec)
            self._spec_of_row[i] = ids[id(spec)]
        self._spec_draws = [episode_draw_count(spec, self.plant_uncertainty) for spec in self._specs]
        # The sensor stage: its uniforms follow each episode's other draws; drawn ahead with them.
        self._sensor = RowSensor(task.sensor, n) if task.sensor.active else None
        self._measured = slice(V if task.observation_mode == "state" else PSI, PSI + 1)  # rows of z it reads
        self._measured_high = task.observation_space.high[: len(task.sensor.fields), None].astype(float)
        self._check_measured = not task.sensor_inside_bounds  # else only terminating steps need it
        # bias_rate_limit: the bias applied over the previous interval, the commanded one, the flags.
        self._bias = np.zeros(n)
        self._bias_command = np.zeros(n)
        self._rate_limited = np.zeros(n, dtype=bool)
        self._streams = UniformStreams(n)
        # Two slots per row, i and n + i, in the command table and the reference chunks: the current
        # episode's (_slot) and the next one's, drawn ahead into the other; a reset swaps them.
        self._slot = np.arange(n)
        self._slot_sum = 2 * np.arange(n) + n  # slot + other slot
        self._table = CommandTable(2 * n)
        fixed = [i for i, spec in enumerate(self.commands) if not isinstance(spec, RandomCommand)]
        for i in fixed:
            self._table.assign_command(i, self.commands[i])
            self._table.assign_command(n + i, self.commands[i])
        # A fixed command's first chunk, r(kT) for k = 0..CHUNK-1, is copied into the new slot at each reset.
        self._fixed = np.zeros(n, dtype=bool)
        self._fixed[fixed] = True
        self._all_fixed, self._any_fixed = bool(self._fixed.all()), bool(self._fixed.any())
        self._fixed_chunk = np.zeros((n, REFERENCE_CHUNK))
        self._fixed_chunk[fixed] = self._table.evaluate(np.array(fixed, dtype=np.intp), np.zeros(len(fixed)), self.T)

        drawn = self.plant_uncertainty > 0.0
        per_row = per_row_plants or drawn
        self._rows = BAUVYawRows(task, n, track_position=self.track_position, per_row_plants=per_row)
        self._true_models: list[BAUVYawModel] = [task.fixed_true_model] * n
        self._models_stale = np.zeros(n, dtype=bool)  # rows whose drawn plant has no model built yet
        if per_row_plants:
            for i, factors in enumerate(plant_factors):
                row_config = config.replace(plant_factors=factors or None)  # validates the row's factors
                model = self._true_models[i] = task.true_model_for(row_config.plant_factors)
                self._rows.set_plants(np.array([i]), model_plant_maps(model))
        # Next episodes drawn ahead, in batches (see _prepare): their true plants.
        self._next_plants = DrawnPlants(self._rows) if drawn else None
        self._draws_per_row = np.array([self._spec_draws[s] for s in self._spec_of_row]) + task.sensor_draws
        self._ahead = DrawnAhead(self._streams, self._draws_per_row == 0)  # rows that draw nothing: ready
        self._all_draw = bool((self._draws_per_row > 0).all())
        #: Plants whose maps came from the matrix exponential (BatchedNodeMaps.fallback_rows).
        self.plant_build_fallbacks = 0

        self._started = False  # step() needs a reset() first
        self._k = np.zeros(n, dtype=np.int64)
        self._step_limit = min(self.n_steps, self.max_episode_steps or self.n_steps)
        self._truncate_in = self._step_limit
        self._done: np.ndarray | None = None  # rows that ended and wait for their reset
        # Reference chunks: r(kT) of row i at k = chunk start + j in _chunk[_slot[i], j]; z[CMD] = r_k
        # is the entry at the flat index _chunk_index[i] = _slot[i] * REFERENCE_CHUNK + j.
        self._chunk = np.zeros((2 * n, REFERENCE_CHUNK))
        self._chunk_index = self._slot * REFERENCE_CHUNK
        self._refill_in = REFERENCE_CHUNK - 1  # steps until a row reads its chunk's last sample
        self._prefetch: np.ndarray | None = None  # rows whose next chunk is due (see step)

    # ------------------------------------------------------------------ per-row episodes
    @property
    def episode_commands(self) -> list[Any]:
        """The current episode's command of every row (command objects; None before the first reset)."""
        return [
            spec if not isinstance(spec, RandomCommand) else self._table.command(slot)
            for slot, spec in zip(self._slot.tolist(), self.commands, strict=True)
        ]

    @property
    def true_models(self) -> list[BAUVYawModel]:
        """The current episode's true plant of every row (built on first access after a reset)."""
        models = self._true_models
        for i in np.flatnonzero(self._models_stale).tolist():
            models[i] = self.task.true_model_from_factors(self._rows.factors[i])
        self._models_stale[:] = False
        return models

    def _next_slots(self, rows: np.ndarray) -> np.ndarray:
        """The slot of the next episode of each of ``rows`` (the one its current episode does not use)."""
        return self._slot_sum[rows] - self._slot[rows]

    def _samples_used(self) -> np.ndarray:
        """Per row, the samples of its current chunk read so far (the index within the chunk)."""
        return self._chunk_index - self._slot * REFERENCE_CHUNK

    def _groups(self, rows: np.ndarray) -> list[tuple[int, np.ndarray]]:
        """``rows`` split by their command setting: ``(setting index, rows)``."""
        spec_ids = self._spec_of_row[rows]
        if len(self._specs) == 1 or (spec_ids == spec_ids[0]).all():
            return [(int(spec_ids[0]), rows)]
        return [(int(s), rows[spec_ids == s]) for s in np.unique(spec_ids)]

    def _prepare(self, rows: np.ndarray) -> None:
        """Draw the next episode of each of ``rows`` from its stream (the single env's reset draws,
        in the same order: true-plant factors, then the command) and build its plant and first
        reference chunk. Done ahead, for many rows at once: a batched build costs mostly per call."""
        random_rows = []
        for sid, group in self._groups(rows):
            count = self._spec_draws[sid]
            if count + self.task.sensor_draws == 0:
                continue
            spec = self._specs[sid]
            u = self._streams.draw(group, count + self.task.sensor_draws)
            if self.task.sensor_draws:  # the sensor stage's next episodes, with their first noise
                self._sensor.prepare(group, u[:, count:])
            factors, command_u = split_draws(u[:, :count], self.task, spec)
            if factors is not None:
                maps = drawn_plant_maps(self.task, factors)
                self.plant_build_fallbacks += maps.fallbacks
                self._next_plants.set_plants(group, maps)
            if command_u is not None:
                self._table.assign_random(spec, self._next_slots(group), command_u)
                random_rows.append(group)
        if random_rows:
            rr = np.concatenate(random_rows)
            next_slots = self._next_slots(rr)
            self._chunk[next_slots] = self._table.evaluate(next_slots, np.zeros(len(rr)), self.T)
        self._ahead.drawn(rows)

    def _begin_episodes(self, rows: np.ndarray) -> None:
        """Start the next episode in each of ``rows`` (the single env's reset, per row).

        A row's next episode is drawn ahead (:meth:`_prepare`); when one of ``rows`` has none
        (or its stream was reseeded since), every row without one is drawn now, in one batch.
        The chunks due in this step (``_prefetch``) are loaded too.
        """
        if not self._ahead.ready(rows):
            self._prepare(np.flatnonzero(self._ahead.stale()))
        drawing = rows if self._all_draw else rows[self._draws_per_row[rows] > 0]
        if len(drawing):
            if self._next_plants is not None:
                self._rows.install_plants(drawing, self._next_plants)
                self._models_stale[drawing] = True
            self._ahead.used(drawing)
        slots = self._slot[rows] = self._next_slots(rows)  # the swap
        if self._all_fixed:
            self._chunk[slots] = self._fixed_chunk[rows]
        elif self._any_fixed:
            fixed = self._fixed[rows]
            if fixed.any():
                self._chunk[slots[fixed]] = self._fixed_chunk[rows[fixed]]
        self._load_chunks(rows, self._prefetch)
        self._prefetch = None
        self._rows.start(rows, self._chunk[slots, 0])
        if self._sensor is not None:
            self._sensor.start(rows, self._rows.z[self._measured])
        if self.task.bias_step_limit is not None:
            self._bias[rows] = 0.0
            self._bias_command, self._rate_limited = self._bias_command.copy(), self._rate_limited.copy()
            self._bias_command[rows] = 0.0
            self._rate_limited[rows] = False
        self._started = True
        self._k[rows] = 0
        if len(rows) == self.num_envs:
            self._truncate_in = self._step_limit
        # else the count stays a lower bound: the new episodes end after every running one
        self._clear_done(rows)

    def _load_chunks(self, rows: np.ndarray, prefetch: np.ndarray | None) -> None:
        """Reference chunks: the first one of the new episodes of ``rows``, the next one (from the
        next step's k) of ``prefetch`` (a row read its chunk's last sample in this step; these are
        the rows past :data:`REFILL_WITH` samples of theirs), evaluated in one call."""
        if len(rows):  # their new slots hold their first chunks
            self._chunk_index[rows] = self._slot[rows] * REFERENCE_CHUNK  # sample 0
        if prefetch is not None and len(prefetch):
            if len(rows):
                new_episode = np.zeros(self.num_envs, dtype=bool)
                new_episode[rows] = True
                prefetch = prefetch[~new_episode[prefetch]]
            slots = self._slot[prefetch]
            self._chunk[slots] = self._table.evaluate(slots, self._k[prefetch] + 1.0, self.T)
            # The next step reads sample 0 (the index grows by 1 per step).
            self._chunk_index[prefetch] = slots * REFERENCE_CHUNK - 1
        if prefetch is not None:
            self._refill_in = REFERENCE_CHUNK - 1 - int(self._samples_used().max())
        # else only new episodes were loaded: the count stays a lower bound (a refill due early only
        # takes the rows past REFILL_WITH samples; the values of r(kT) do not depend on the chunking)

    # ------------------------------------------------------------------ gymnasium API
    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        a = self._actions(actions)
        if not self._started:
            raise RuntimeError("step() before reset(): call reset() first")
        resetting = self._rows_to_restart()
        a, beta, saturated = applied_action(a, self.max_bias)
        if self.task.bias_step_limit is not None:
            self._bias_command = beta
            beta, self._rate_limited = limit_bias(self.task, beta, self._bias)
            self._bias = beta.copy()
        rows = self._rows
        z = rows.z
        rows.advance(beta, self._k)
        self._k += 1
        k1 = self._k
        if self._sensor is not None:
            self._sensor.record(z[self._measured], k1)
        # r[k+1] from the row's chunk.
        self._chunk_index += 1
        self._chunk.take(self._chunk_index, out=z[CMD])
        self._refill_in -= 1
        if self._refill_in <= 0:  # loaded with this step's resets (one evaluation), or alone at the end
            self._prefetch = np.flatnonzero(self._samples_used() >= REFILL_WITH - 1)

        reward, terminated = step_outcome(z[ERR], a, z[V], z[R], k1, self.task)
        any_terminated = np.count_nonzero(terminated) > 0  # count_nonzero: a third of .any()'s time
        # Time limit: no row can reach it for another _truncate_in steps (max k only grows by 1).
        self._truncate_in -= 1
        any_truncated = self._truncate_in <= 0
        if any_truncated:
            truncated = k1 >= self._step_limit
            self._truncate_in = self._step_limit - int(k1.max())
        else:
            truncated = np.zeros(self.num_envs, dtype=bool)
        if any_terminated:
            truncated &= ~terminated
        if resetting is not None:  # NextStep: these rows only reset in this step
            self._restart(resetting, reward, terminated, truncated, beta, saturated)
        obs = self._observation(check_finite=any_terminated)
        info = self._info(beta, saturated, None)
        done = terminated | truncated if any_terminated or any_truncated else None
        if done is not None and np.count_nonzero(done):
            obs, info = self._end_step(done, obs, info, beta, saturated)
        if self._prefetch is not None:  # no reset in this step took the due chunks along
            self._load_chunks(self._prefetch[:0], self._prefetch)
            self._prefetch = None
        return obs, reward, terminated, truncated, info

    # ------------------------------------------------------------------ helpers
    def _observation(self, check_finite: bool = True) -> np.ndarray:
        if self._sensor is None:
            return self._rows.observation(check_finite)
        obs = self._rows.observation(False)
        measured = self._sensor.observed()  # the measured fields are the observation's head
        obs[:, : len(measured)] = measured.T
        # One clip of the float32 observation (the single env's order: the cast, then the clip).
        if check_finite or (self._check_measured and (np.abs(measured) > self._measured_high).any()):
            obs = clip_observation(obs, self.single_observation_space.high)
        return obs

    def _info(self, beta: np.ndarray, saturated: np.ndarray, mask: np.ndarray | None) -> dict[str, Any]:
        if not self.return_info:
            return {}
        rows = self._rows
        x = rows.z[V : REF + 1].copy()  # one copy of (v, r, psi, r_k, y_m_k); the entries are its rows
        loads = rows.loads(beta)
        XY = rows.position() if self.track_position else None
        v, r, psi, command, reference = x[0], x[1], x[2], x[3], x[4]  # rows by index: unpacking iterates
        limit = (self._bias_command, self._rate_limited) if self.task.bias_step_limit is not None else (None, None)
        info = step_info(
            self._k * self.T,
            (v, r, psi),
            reference,
            command,
            beta,
            saturated,
            (loads[0], loads[1], loads[2]),
            XY,
            *limit,
        )
        return self._with_masks(info, mask)
