"""``BAUVYaw-v0`` as a native vector environment: all rows stepped by one set of NumPy operations.

Row ``i`` is the single :class:`~auv_envs.envs.bauv_yaw.BAUVYawEnv` with the same settings and
seed: the per-episode draws (:func:`~auv_envs.envs.bauv_yaw.draw_episode`'s formulas), the
reward and termination rule (:func:`~auv_envs.envs.bauv_yaw.step_outcome`) and the ``info``
layout (:func:`~auv_envs.envs.bauv_yaw.step_info`) are the single env's own functions; only the
plant step is written for arrays (see :class:`BAUVYawVectorEnv`). ``tests/test_vector_env.py``
checks the trajectories against N single envs.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Sequence
from types import SimpleNamespace
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from auv_envs.envs.bauv_yaw import (
    SATURATION_THRESHOLD,
    BAUVYawEnv,
    batched_step_outcome,
    envelope_bounds,
    episode_draws,
    info_load_coefficients,
    step_info,
)
from auv_envs.models.bauv import (
    PLANT_FACTOR_NAMES,
    BatchedNodeMaps,
    BAUVYawModel,
    batched_node_maps,
    perturb_parameters,
)
from auv_envs.models.uncertainty import factor_array_from_uniforms
from auv_envs.references import COMMAND_KINDS, RandomCommand, make_command
from auv_envs.trig import cos_sin_from_half_angle
from auv_envs.vector.common import (
    NativeVectorEnv,
    UniformStreams,
    parse_autoreset_mode,
)

__all__ = ["BAUVYawVectorEnv", "CommandTable", "parse_autoreset_mode"]

#: Reference samples r(kT) computed per row at a time (at a reset, then every REFERENCE_CHUNK steps).
REFERENCE_CHUNK = 32
#: When a row's chunk runs out, the rows that have used at least this many samples of theirs get
#: their next chunk in the same evaluation: rows whose episodes ended at different times would
#: otherwise each need an evaluation (~40 NumPy calls) of their own, nearly every step.
REFILL_WITH = REFERENCE_CHUNK // 2
# Rows of the state matrix z (one column per env): the observation is a slice of it.
# (ERR = psi - y_m sits next to v, r: the envelope test is one comparison on z[ERR : PSI].)
ERR, V, R, PSI, CMD, REF, BETA, ONE = range(8)
INPUTS = (V, R, PSI, BETA, ONE)  # what the sampled-data maps act on


class BAUVYawVectorEnv(NativeVectorEnv):
    """``num_envs`` independent ``BAUVYaw-v0`` environments stepped as one batch.

    Created by ``gym.make_vec("BAUVYaw-v0", num_envs=N, **kwargs)`` (the registered
    ``vector_entry_point``) or directly. Every keyword of ``BAUVYaw-v0`` is accepted and means
    the same; in addition:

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
    |                   |              | (no ``X``/``Y`` in ``info``), about 40 % less time; also     |
    |                   |              | skipped with ``return_info=False`` (nothing would show it)   |
    | return_info       | True         | False: ``info`` is ``{}`` (with ``SameStep``: only           |
    |                   |              | ``final_obs``/``final_info = {}``), for loops that ignore it  |

    Per-row randomness: each row owns a ``numpy`` Generator, read through a buffer of its
    ``random()`` draws (:class:`UniformStreams`) so that the rows resetting in a step draw in one
    batched operation; the numbers are the generator's own stream, in order (the single env
    takes the same ones, see :func:`~auv_envs.envs.bauv_yaw.draw_episode`). ``reset(seed=s)`` seeds row ``i``
    with ``s + i`` (Gymnasium's convention), ``reset(seed=[s_0, ..., s_{N-1}])`` with ``s_i``,
    ``None`` entries keep the row's generator. With ``plant_uncertainty = p > 0`` each row draws
    its own true plant at each of its resets, and ``"random"`` commands are drawn per row, exactly
    as the single env draws them from its ``np_random``: row ``i`` seeded ``s_i`` reproduces
    ``gym.make("BAUVYaw-v0", ...)`` reset with ``seed=s_i`` (same command, plant, trajectory, up
    to floating-point round-off of the batched matrix products). Commands are stored per row as
    parameters; the reference ``r(kT)`` is evaluated by the command class's own ``values``
    formula :data:`REFERENCE_CHUNK` samples at a time, so a reset costs ``O(REFERENCE_CHUNK)``
    per row, not ``O(n_steps)``. The true plants drawn in one step are discretized together by
    :func:`~auv_envs.models.bauv.batched_node_maps` (the single env's maps to ~1e-14 relative,
    without a 23x23 ``expm`` per plant: resetting 1024 rows takes ~40 ms instead of ~0.5 s).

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
    ``ValueError`` (naming the expected shape and the bad rows) and leave every row untouched
    (also rows that are being autoreset, whose actions are otherwise ignored). ``info`` is a
    dict of arrays with the single env's keys, each with an all-``True`` mask ``_key``
    (Gymnasium's vector-info convention); at a partial reset only the reset rows are marked.
    Every returned array is new (no aliasing of the env's buffers or of earlier steps). The
    observation is a ``(num_envs, n_obs)`` float32 array in column-major (Fortran) order, the
    cheap cast of the state rows; ``np.ascontiguousarray(obs)`` if C order is needed.

    Attributes: ``single_env`` (a :class:`BAUVYawEnv` with the shared settings: build policies
    from it; its ``nominal_model``, ``T``, ``max_bias``, ``observation_fields`` are this env's),
    ``nominal_model``, ``T``, ``n_steps``, ``max_bias``, ``control_limit``, ``observation_mode``,
    ``observation_fields``, ``signal_names``, ``commands`` (the per-row command settings),
    ``episode_commands`` and ``true_models`` (per row, the current episode's; with plant
    uncertainty built from the row's factors on first access), ``plant_build_fallbacks``
    (plants whose batched maps fell back to the matrix exponential, near a resonance; 0 for
    the BAUV's slow real modes).
    """

    ENV_ID = "BAUVYaw-v0"

    def __init__(
        self,
        num_envs: int = 1,
        *,
        command: Any = None,
        plant_factors: dict[str, float] | Sequence[dict[str, float] | None] | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        max_episode_steps: int | None = None,
        return_info: bool = True,
        track_position: bool = True,
        render_mode: str | None = None,
        **env_kwargs: Any,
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
        if per_row_plants and env_kwargs.get("plant_uncertainty", 0.0) > 0.0:
            raise ValueError("give plant_factors or plant_uncertainty, not both")

        # The single env does all validation and resolves scenario/default settings.
        shared_factors = None if per_row_plants else plant_factors
        self.single_env = BAUVYawEnv(
            command=None if per_row_commands else command, plant_factors=shared_factors, **env_kwargs
        )
        base = self.single_env
        self.render_mode = None
        self.scenario = base.scenario
        self.nominal_model = base.nominal_model
        self.T = base.T
        self.n_steps = base.n_steps
        self.duration = base.duration
        self.max_bias = base.max_bias
        self.control_limit = base.control_limit
        self.observation_mode = base.observation_mode
        self.observation_fields = base.observation_fields
        self.signal_names = dict(base.signal_names)
        self.plant_uncertainty = base.plant_uncertainty
        self.wave = base.wave
        self._error_scale, self._bias_weight = base.error_scale, base.bias_weight
        self._max_heading_error = base.max_heading_error
        self._envelope = np.repeat(np.array(envelope_bounds(base.max_heading_error))[:, None], n, axis=1)

        # Per-row commands; the observation bounds are the union over the rows' settings.
        high = base.observation_space.high
        if per_row_commands:
            self.commands = [make_command(spec) for spec in command]
            kwargs = {k: v for k, v in env_kwargs.items() if k != "plant_uncertainty"}
            highs = [BAUVYawEnv(command=c, **kwargs).observation_space.high for c in set(self.commands)]
            high = np.max(highs, axis=0)
        else:
            self.commands = [base.command] * n
        self.single_observation_space = spaces.Box(-high, high, dtype=np.float32)
        self.single_action_space = base.action_space
        self.observation_space = batch_space(self.single_observation_space, n)
        self.action_space = batch_space(self.single_action_space, n)
        # Rows that share a command setting draw their episodes together.
        specs: dict[int, int] = {}
        self._specs: list[Any] = []
        self._spec_of_row = np.empty(n, dtype=np.intp)
        for i, spec in enumerate(self.commands):
            if id(spec) not in specs:
                specs[id(spec)] = len(self._specs)
                self._specs.append(spec)
            self._spec_of_row[i] = specs[id(spec)]
        self._spec_draws = [episode_draws(spec, self.plant_uncertainty) for spec in self._specs]
        self._streams = UniformStreams(n)
        self._table = CommandTable(n)
        for i, spec in enumerate(self.commands):
            if not isinstance(spec, RandomCommand):
                self._table.assign_command(i, spec)

        # Per-row true plants: one shared coefficient column unless the plants differ per row.
        if per_row_plants:
            models = []
            for factors in plant_factors:
                if factors is not None and not isinstance(factors, dict):
                    raise TypeError(f"plant_factors entries must be dicts or None, got {type(factors).__name__}")
                params = self.nominal_model.params
                if factors:
                    params = perturb_parameters(params, factors)
                models.append(BAUVYawModel(params, self.nominal_model.cycles_per_decision, self.wave))
            self._true_models: list[BAUVYawModel | None] = models
        else:
            self._true_models = [base.true_model] * n
        self._per_row_plants = per_row_plants or self.plant_uncertainty > 0.0
        # With plant uncertainty a row's true plant is kept as its factors; its BAUVYawModel is
        # built only if someone reads true_models (the step uses the batched maps).
        self._row_factors = np.ones((n, len(PLANT_FACTOR_NAMES)))
        #: Plants whose maps came from the matrix exponential (BatchedNodeMaps.fallback_rows).
        self.plant_build_fallbacks = 0
        P, W = _plant_arrays(_model_maps(base.true_model))
        P, W = P[0], W[0]
        loads = info_load_coefficients(base.true_model.params)
        N = (P.shape[0] - 1) // 2
        # Rows of the step's product Y = P z: the sway speeds at the N nodes, the next yaw rate and
        # heading (so Y[N-1:N+2] is the next (v, r, psi)), then half the node headings (for
        # tan(psi/2)); without the position only the next (v, r, psi): the N = 1 layout.
        if self.track_position:
            self._plant_rows = np.r_[N : 2 * N + 1, N - 1, 0:N]
            self._row_scale = np.r_[np.ones(N + 2), np.full(N, 0.5)][:, None]
        else:
            self._plant_rows, self._row_scale = np.array([2 * N - 1, 2 * N, N - 1]), 1.0
            N = 1
        self._n_nodes = N
        P, W = P[self._plant_rows] * self._row_scale, W[self._plant_rows] * self._row_scale
        cols = n if self._per_row_plants else 1
        self._P = np.repeat(P[:, :, None], cols, axis=2)  # (rows, 8, cols): the maps on z's rows
        self._W = np.repeat(W[:, :, None], cols, axis=2)  # (rows, 2, cols): on the wave's (sin, cos)
        # info's (bias_deg, force, moment) = slope * beta + offset, per row ((3, n) even when the
        # plants are shared: a broadcast (3, 1) operand costs more than the whole arrays).
        self._load_slope = np.repeat(np.array(loads[0])[:, None], n, axis=1)
        self._load_offset = np.repeat(np.array(loads[1])[:, None], n, axis=1)
        self._U = base.true_model.params.U
        if per_row_plants:
            for i, model in enumerate(self._true_models):
                self._set_plant(i, model)
        self._P2 = self._P[:, :, 0]  # the shared matrix (used when not per row)
        self._Y = np.empty((self._P.shape[0], n))  # the step's product P z (reused: it stays in cache)
        self._W2 = self._W[:, :, 0]
        self._wave_omega = 2.0 * math.pi * self.wave.frequency if self.wave is not None else 0.0

        # Position (2.7): the single env's trapezoidal rule over the N nodes, as one matrix
        # product per step. G holds, per row, cos psi, sin psi, v cos psi, v sin psi at the
        # step's N nodes; with e_j the integrand (U cos psi - v sin psi, U sin psi + v cos psi)
        # at node j, A accumulates h (e_1 + ... + e_N) from A = h e_0 / 2 at reset, and the
        # position is A - h e_N / 2 (the trapezoid's half weights at both ends of every step).
        h, U = self.T / N, self._U
        self._half_step_start = np.array([[0.5 * h * U], [0.0]])  # h e_0 / 2 at psi = v = 0
        M = np.zeros((4, 4 * N))
        M[0, :N], M[0, 3 * N :] = h * U, -h  # X: U cos psi - v sin psi
        M[1, N : 2 * N], M[1, 2 * N : 3 * N] = h * U, h  # Y: U sin psi + v cos psi
        M[2, N - 1], M[2, 4 * N - 1] = -0.5 * h * U, 0.5 * h
        M[3, 2 * N - 1], M[3, 3 * N - 1] = -0.5 * h * U, -0.5 * h
        self._position_weights = M
        self._G = np.zeros((4 * N, n))
        self._A = np.repeat(self._half_step_start, n, axis=1)
        self._XY = np.zeros((2, n))

        # Per-row state: z = (psi_k - y_m_k, v, r, psi, r_k, y_m_k, beta, 1) per column.
        self._z = np.zeros((ONE + 1, n))
        self._z[ONE] = 1.0
        self._obs_rows = slice(V, REF + 1) if self.observation_mode == "state" else slice(PSI, REF + 1)
        self._k = np.zeros(n, dtype=np.int64)
        self._step_limit = min(self.n_steps, self.max_episode_steps or self.n_steps)
        self._truncate_in = self._step_limit
        self._done: np.ndarray | None = None  # rows that ended and wait for their reset
        # Reference chunks: r(kT) of row i at k = chunk start + j in _chunk[i, j]; z[CMD] = r_k is
        # the entry at the flat index _chunk_index[i] = _chunk_base[i] + j.
        self._chunk = np.zeros((n, REFERENCE_CHUNK))
        self._chunk_base = np.arange(n) * REFERENCE_CHUNK
        self._chunk_index = self._chunk_base.copy()
        self._refill_in = REFERENCE_CHUNK - 1  # steps until a row reads its chunk's last sample
        self._prefetch: np.ndarray | None = None  # rows whose next chunk is due (see step)

    # ------------------------------------------------------------------ per-row episodes
    @property
    def episode_commands(self) -> list[Any]:
        """The current episode's command of every row (command objects; None before the first reset)."""
        return [
            spec if not isinstance(spec, RandomCommand) else self._table.command(i)
            for i, spec in enumerate(self.commands)
        ]

    @property
    def true_models(self) -> list[BAUVYawModel]:
        """The current episode's true plant of every row (built on first access after a reset)."""
        models = self._true_models
        for i in [i for i, model in enumerate(models) if model is None]:
            factors = dict(zip(PLANT_FACTOR_NAMES, self._row_factors[i].tolist(), strict=True))
            params = perturb_parameters(self.nominal_model.params, factors)
            models[i] = BAUVYawModel(params, self.nominal_model.cycles_per_decision, self.wave)
        return models  # type: ignore[return-value]

    def _set_plant(self, i: int, model: BAUVYawModel) -> None:
        """Row ``i`` steps the given plant (per-row ``plant_factors``), from its own maps."""
        if model.params.U != self._U:
            raise ValueError(f"all rows must share the forward speed U = {self._U} m/s, got {model.params.U}")
        P, W = _plant_arrays(_model_maps(model))
        self._P[:, :, i] = P[0, self._plant_rows] * self._row_scale
        self._W[:, :, i] = W[0, self._plant_rows] * self._row_scale
        slope, offset = info_load_coefficients(model.params)
        self._load_slope[:, i], self._load_offset[:, i] = slope, offset

    def _draw_plants(self, rows: np.ndarray, u: np.ndarray) -> None:
        """New true plants for ``rows`` from their factor uniforms ``u`` (the single env's
        :func:`~auv_envs.envs.bauv_yaw.true_plant_from_uniforms`), all maps in one batched build."""
        factors = factor_array_from_uniforms(self.plant_uncertainty, u)
        nominal = self.nominal_model
        maps = batched_node_maps(nominal.params, factors, nominal.cycles_per_decision, self.wave)
        self.plant_build_fallbacks += len(maps.fallback_rows)
        P, W = _plant_arrays(maps)
        self._P[:, :, rows] = (P[:, self._plant_rows] * self._row_scale).transpose(1, 2, 0)
        self._W[:, :, rows] = (W[:, self._plant_rows] * self._row_scale).transpose(1, 2, 0)
        slope, offset = info_load_coefficients(nominal.params, factors)
        self._load_slope[:, rows] = np.broadcast_arrays(*slope)
        self._load_offset[:, rows] = np.broadcast_arrays(*offset)
        self._row_factors[rows] = factors
        for i in rows.tolist():
            self._true_models[i] = None

    def _begin_episodes(self, rows: np.ndarray) -> None:
        """Draw and start a new episode in each of ``rows`` (the single env's reset, per row).

        The chunks due in this step (``_prefetch``) are loaded with the new episodes' first ones.
        """
        spec_ids = self._spec_of_row[rows]
        groups = [(int(spec_ids[0]), rows)]
        if len(self._specs) > 1 and not (spec_ids == spec_ids[0]).all():
            groups = [(int(s), rows[spec_ids == s]) for s in np.unique(spec_ids)]
        for sid, group in groups:
            count = self._spec_draws[sid]
            if count == 0:
                continue
            u = self._streams.draw(group, count)  # plant factors, then the command (draw_episode)
            if self.plant_uncertainty > 0.0:
                self._draw_plants(group, u[:, : len(PLANT_FACTOR_NAMES)])
            spec = self._specs[sid]
            if isinstance(spec, RandomCommand):
                self._table.assign_random(spec, group, u[:, -RandomCommand.N_UNIFORMS :])
        self._load_chunks(rows, self._prefetch)
        self._prefetch = None
        z = self._z
        z[:CMD, rows] = 0.0
        z[CMD, rows] = self._chunk[rows, 0]
        z[REF, rows] = 0.0  # y_m(0) = 0
        z[BETA, rows] = 0.0
        if self.track_position:
            self._A[:, rows] = self._half_step_start
            self._XY = self._XY.copy()  # arrays handed out in info stay unchanged
            self._XY[:, rows] = 0.0
        self._k[rows] = 0
        self._truncate_in = self._step_limit - int(self._k.max())
        self._clear_done(rows)

    def _load_chunks(self, rows: np.ndarray, prefetch: np.ndarray | None) -> None:
        """Reference chunks: from k = 0 for the new episodes of ``rows``, from the next step's k
        for ``prefetch`` (a row read its chunk's last sample in this step; these are the rows past
        :data:`REFILL_WITH` samples of theirs), in one call."""
        if prefetch is not None and len(prefetch) and len(rows):
            new_episode = np.zeros(self.num_envs, dtype=bool)
            new_episode[rows] = True
            prefetch = prefetch[~new_episode[prefetch]]
        if prefetch is None or not len(prefetch):
            start = np.zeros(len(rows))
        else:
            start = np.concatenate((np.zeros(len(rows)), self._k[prefetch] + 1.0))
            rows = np.concatenate((rows, prefetch))
        self._chunk[rows] = self._table.evaluate(rows, start, self.T)
        self._chunk_index[rows] = self._chunk_base[rows]  # sample 0
        if prefetch is not None and len(prefetch):
            self._chunk_index[prefetch] -= 1  # the next step reads sample 0 (the index grows by 1 per step)
        self._refill_in = REFERENCE_CHUNK - 1 - int((self._chunk_index - self._chunk_base).max())

    # ------------------------------------------------------------------ gymnasium API
    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        a = self._actions(actions)
        resetting = self._rows_to_restart()

        np.maximum(a, -1.0, out=a)
        np.minimum(a, 1.0, out=a)
        saturated = np.abs(a) >= SATURATION_THRESHOLD  # the single env's rule: the bias at its stop
        beta = a * self.max_bias
        z = self._z
        z[BETA] = beta
        N = self._n_nodes
        # The true plant's exact maps (4.6) from x[k] to the N position nodes kT + jT/N (the last
        # is x[k+1]): one affine map per row on z = (v, r, psi, beta, 1).
        Y = self._Y
        if self._per_row_plants:
            np.einsum("rkn,kn->rn", self._P, z, out=Y)
        else:
            np.matmul(self._P2, z, out=Y)
        if self._wave_omega:
            wt = self._wave_omega * (self._k * self.T)
            s, c = np.sin(wt), np.cos(wt)
            if self._per_row_plants:
                Y += self._W[:, 0] * s + self._W[:, 1] * c
            else:
                Y += self._W2[:, 0:1] * s + self._W2[:, 1:2] * c
        if self.track_position:
            G = self._G  # cos psi, sin psi at the nodes from the rows of psi/2
            cos_sin_from_half_angle(Y[N + 2 :], G[:N], G[N : 2 * N])
            np.multiply(G[: 2 * N].reshape(2, N, -1), Y[:N], out=G[2 * N :].reshape(2, N, -1))  # v cos, v sin
            dA = self._position_weights @ G
            self._A += dA[:2]
            self._XY = self._A + dA[2:]
        z[V : PSI + 1] = Y[N - 1 : N + 2]
        self._k += 1
        k1 = self._k

        # Reference: y_m[k+1] = r[k] (W_m = 1/z), r[k+1] from the row's chunk.
        z[REF] = z[CMD]
        self._chunk_index += 1
        self._chunk.take(self._chunk_index, out=z[CMD])
        self._refill_in -= 1
        if self._refill_in <= 0:  # loaded with this step's resets (one evaluation), or alone at the end
            self._prefetch = np.flatnonzero(self._chunk_index - self._chunk_base >= REFILL_WITH - 1)

        np.subtract(z[PSI], z[REF], out=z[ERR])
        reward, terminated, any_terminated = batched_step_outcome(
            z[ERR:PSI],
            a,
            k1,
            self.n_steps,
            self._error_scale,
            self._bias_weight,
            self._envelope,
            self._max_heading_error,
        )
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
        if done is not None and done.any():
            obs, info = self._end_step(done, obs, info, beta, saturated)
        if self._prefetch is not None:  # no reset in this step took the due chunks along
            self._load_chunks(self._prefetch[:0], self._prefetch)
            self._prefetch = None
        return obs, reward, terminated, truncated, info

    # ------------------------------------------------------------------ helpers

    def _observation(self, check_finite: bool = True) -> np.ndarray:
        # The cast of z's rows, transposed: (num_envs, n_obs) in column-major order (a C-order
        # copy would cost four times as much: a strided transpose).
        obs = self._z[self._obs_rows].T.astype(np.float32)
        # Non-finite rows only after a non-finite termination (as the single env); the step
        # skips the test when no row terminated.
        if check_finite and not np.isfinite(obs).all():
            obs = np.nan_to_num(obs, nan=0.0, posinf=np.finfo(np.float32).max, neginf=np.finfo(np.float32).min)
        return obs

    def _info(self, beta: np.ndarray, saturated: np.ndarray, mask: np.ndarray | None) -> dict[str, Any]:
        if not self.return_info:
            return {}
        x = self._z[: REF + 1].copy()  # one copy; the entries are its (independent) rows
        loads = self._load_slope * beta
        loads += self._load_offset
        XY = self._XY
        loads = (loads[0], loads[1], loads[2])  # rows by index: unpacking iterates (2x dearer)
        info = step_info(
            self._k * self.T, x[PSI], x[REF], x[CMD], x[ERR], beta, saturated, loads, x[V], x[R], XY[0], XY[1]
        )
        if not self.track_position:
            del info["X"], info["Y"]
        return self._with_masks(info, mask)

    def close_extras(self, **kwargs: Any) -> None:
        self.single_env.close()


class CommandTable:
    """Per-row command parameters, for evaluating r(kT) of many rows with one formula call per kind.

    Rows are grouped in families: a command class, the fields stored per row (floats) and the
    fields that are the same constant for the family (``None`` or the class default). A family's
    r(kT) is the class's own ``values`` formula called with the stored fields as columns.
    """

    def __init__(self, n: int) -> None:
        self.n = n
        self.family = np.full(n, -1, dtype=np.intp)  # -1: no command yet (a random one before reset)
        self._families: list[tuple[type, tuple[str, ...], dict[str, Any]]] = []
        self._values: list[np.ndarray] = []  # per family: (stored fields, n)
        self._ids: dict[tuple, int] = {}
        self._random_families: dict[tuple[int, str], int] = {}

    def _family_id(self, cls: type, stored: tuple[str, ...], constants: dict[str, Any]) -> int:
        key = (cls, stored, tuple(sorted(constants.items())))
        if key not in self._ids:
            self._ids[key] = len(self._families)
            self._families.append((cls, stored, constants))
            self._values.append(np.zeros((len(stored), self.n)))
        return self._ids[key]

    def assign_command(self, i: int, command: Any) -> None:
        """Row ``i`` runs the command object ``command`` (SetPoint, Sinusoid or Turn)."""
        names = _field_names(type(command))
        stored = tuple(name for name in names if getattr(command, name) is not None)
        fid = self._family_id(type(command), stored, {name: None for name in names if name not in stored})
        self.family[i] = fid
        self._values[fid][:, i] = [getattr(command, name) for name in stored]

    def assign_random(self, spec: RandomCommand, rows: np.ndarray, u: np.ndarray) -> None:
        """Rows ``rows`` run the commands ``spec`` draws from the uniforms ``u`` (one row each)."""
        kinds, values = spec.parameters(u)
        for index, name in enumerate(spec.kinds):
            members = rows[kinds == index]
            if not len(members):
                continue
            fid = self._random_families.get((id(spec), name))
            if fid is None:
                cls = COMMAND_KINDS[name]
                stored = tuple(values[name])
                defaults = {f.name: f.default for f in dataclasses.fields(cls) if f.name not in stored}
                fid = self._random_families[(id(spec), name)] = self._family_id(cls, stored, defaults)
            self.family[members] = fid
            table = self._values[fid]
            for j, field in enumerate(values[name].values()):
                table[j, members] = field[kinds == index]

    def command(self, i: int) -> Any:
        """Row ``i``'s command as an object (equal to the one the single env builds), or None."""
        fid = int(self.family[i])
        if fid < 0:
            return None
        cls, stored, constants = self._families[fid]
        stored_values = {name: float(self._values[fid][j, i]) for j, name in enumerate(stored)}
        return cls(**stored_values, **{k: v for k, v in constants.items() if v is None})

    def evaluate(self, rows: np.ndarray, start: np.ndarray, T: float) -> np.ndarray:
        """``r(kT)`` for ``k = start + 0..REFERENCE_CHUNK-1`` of every row in ``rows``."""
        out = np.empty((len(rows), REFERENCE_CHUNK))
        if not len(rows):
            return out
        fams = self.family[rows]
        groups: list[tuple[int, Any]] = [(int(fams[0]), slice(None))]
        if len(self._families) > 1:
            counts = np.bincount(fams, minlength=len(self._families))
            if counts[fams[0]] != len(rows):
                groups = [(f, np.flatnonzero(fams == f)) for f in np.flatnonzero(counts).tolist()]
        steps = np.arange(REFERENCE_CHUNK, dtype=float)
        for fid, sel in groups:
            cls, stored, constants = self._families[fid]
            values = self._values[fid][:, rows[sel]]
            fields = {name: values[j][:, None] for j, name in enumerate(stored)}
            k = start[sel][:, None] + steps
            out[sel] = cls.values(SimpleNamespace(**constants, **fields), k, T)
        return out


def _model_maps(model: BAUVYawModel) -> BatchedNodeMaps:
    """One plant's sampled-data maps (its own matrix exponential) in the batched layout (m = 1)."""
    sd = model.sampled_data()
    maps = [*sd.node_maps, (sd.Ad, sd.Bd, sd.du, sd.Ew)]
    return BatchedNodeMaps(*(np.array([m[j] for m in maps])[None] for j in range(4)))


def _plant_arrays(maps: BatchedNodeMaps) -> tuple[np.ndarray, np.ndarray]:
    """``(P (m, R, 8), W (m, R, 2))`` of ``m`` true plants for the batched step.

    Rows of ``P``/``W``: heading at the N position nodes ``kT + jT/N`` (j = 1..N, the last is
    the next sample), sway speed at the same nodes, then the next yaw rate; columns of ``P``
    act on the rows of z (the exact sampled-data maps (4.6) at the nodes on
    ``(v, r, psi, beta, 1)``, zero on the error and reference rows), of ``W`` on the wave
    oscillator ``(sin, cos)``.
    """
    AB = np.concatenate((maps.Ad, maps.Bd[..., None], maps.du[..., None]), axis=3)  # (m, N, 3, 5)
    m, N = AB.shape[:2]
    P = np.zeros((m, 2 * N + 1, ONE + 1))
    P[:, :, list(INPUTS)] = np.concatenate((AB[:, :, 2], AB[:, :, 0], AB[:, -1:, 1]), axis=1)  # psi, v nodes; next r
    W = np.concatenate((maps.Ew[:, :, 2], maps.Ew[:, :, 0], maps.Ew[:, -1:, 1]), axis=1)
    return P, W


@functools.cache
def _field_names(cls: type) -> tuple[str, ...]:
    return tuple(f.name for f in dataclasses.fields(cls))
