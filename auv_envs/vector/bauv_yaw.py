"""``BAUVYaw-v0`` as a native vector environment: all rows stepped by one set of NumPy operations.

Row ``i`` is the single :class:`~auv_envs.envs.bauv_yaw.BAUVYawEnv` with the same settings and
seed: the per-episode draws (:func:`~auv_envs.envs.bauv_yaw.draw_episode`), the reward and
termination rule (:func:`~auv_envs.envs.bauv_yaw.step_outcome`) and the ``info`` layout
(:func:`~auv_envs.envs.bauv_yaw.step_info`) are the single env's own functions; only the plant
step is written for arrays (see :class:`BAUVYawVectorEnv`). ``tests/test_vector_env.py``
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
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from auv_envs.envs.bauv_yaw import (
    SATURATION_THRESHOLD,
    BAUVYawEnv,
    draw_episode,
    fin_mean_coefficients,
    step_info,
    step_outcome,
)
from auv_envs.models.bauv import BAUVYawModel, perturb_parameters
from auv_envs.references import RandomCommand, make_command, reference_output
from auv_envs.vector.common import NativeVectorEnv, parse_autoreset_mode, reset_request

__all__ = ["BAUVYawVectorEnv", "parse_autoreset_mode"]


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
    |                   |              | (no ``X``/``Y`` in ``info``), about twice as fast            |
    | return_info       | True         | False: ``info`` is ``{}`` (with ``SameStep``: only           |
    |                   |              | ``final_obs``/``final_info = {}``), for loops that ignore it  |

    Per-row randomness: each row owns a ``numpy`` Generator. ``reset(seed=s)`` seeds row ``i``
    with ``s + i`` (Gymnasium's convention), ``reset(seed=[s_0, ..., s_{N-1}])`` with ``s_i``,
    ``None`` entries keep the row's generator. With ``plant_uncertainty = p > 0`` each row draws
    its own true plant at each of its resets, and ``"random"`` commands are drawn per row, exactly
    as the single env draws them from its ``np_random``: row ``i`` seeded ``s_i`` reproduces
    ``gym.make("BAUVYaw-v0", ...)`` reset with ``seed=s_i`` (same command, plant, trajectory, up
    to floating-point round-off of the batched matrix products).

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

    Attributes: ``single_env`` (a :class:`BAUVYawEnv` with the shared settings: build policies
    from it; its ``nominal_model``, ``T``, ``max_bias``, ``observation_fields`` are this env's),
    ``nominal_model``, ``T``, ``n_steps``, ``max_bias``, ``control_limit``, ``observation_mode``,
    ``observation_fields``, ``signal_names``, ``commands`` (the per-row command settings),
    ``episode_commands`` and ``true_models`` (per row, the current episode's).
    """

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
        self.track_position = bool(track_position)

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
            self.true_models = models
        else:
            self.true_models = [base.true_model] * n
        self._per_row_plants = per_row_plants or self.plant_uncertainty > 0.0
        P, W, extra = _plant_arrays(base.true_model)
        N = (P.shape[0] - 1) // 2
        # Without the position, only x[k+1] is needed: rows (psi, v, r) = the N = 1 layout.
        self._plant_rows = slice(None) if self.track_position else np.array([N - 1, 2 * N - 1, 2 * N])
        self._n_nodes = N if self.track_position else 1
        P, W = P[self._plant_rows], W[self._plant_rows]
        cols = n if self._per_row_plants else 1
        self._P = np.repeat(P[:, :, None], cols, axis=2)  # (R, 5, cols): rows of [v, r, psi, beta, 1]
        self._W = np.repeat(W[:, :, None], cols, axis=2)  # (R, 2, cols): rows of [sin, cos] (wave)
        self._extra = np.repeat(extra[:, None], cols, axis=1)  # (5, cols): U, F0, F1, M0, M1
        if per_row_plants:
            for i, model in enumerate(self.true_models):
                self._set_plant(i, model)
        self._P2 = self._P[:, :, 0]  # the shared (R, 5) matrix (used when not per row)
        self._W2 = self._W[:, :, 0]
        self._wave_omega = 2.0 * math.pi * self.wave.frequency if self.wave is not None else 0.0
        self._node_step = self.T / self._n_nodes

        # Per-row state. z = (v, r, psi, beta, 1) is the input of the batched affine map.
        self._z = np.zeros((5, n))
        self._z[4] = 1.0
        self._cos = np.ones(n)  # cos/sin of the current heading, reused by the next step
        self._sin = np.zeros(n)
        self._X = np.zeros(n)
        self._Y = np.zeros(n)
        self._k = np.zeros(n, dtype=np.int64)
        self._done = np.zeros(n, dtype=bool)
        self._rows = np.arange(n)
        self._offsets = self._rows * (self.n_steps + 1)
        self._r = np.zeros((n, self.n_steps + 1))
        self._ym = np.zeros((n, self.n_steps + 1))
        self._rngs: list[np.random.Generator | None] = [None] * n
        self.episode_commands: list[Any] = [None] * n
        for i, spec in enumerate(self.commands):
            if not isinstance(spec, RandomCommand):
                self._load_command(i, spec)

    # ------------------------------------------------------------------ per-row episodes
    def _set_plant(self, i: int, model: BAUVYawModel) -> None:
        P, W, extra = _plant_arrays(model)
        self._P[:, :, i] = P[self._plant_rows]
        self._W[:, :, i] = W[self._plant_rows]
        self._extra[:, i] = extra

    def _load_command(self, i: int, command: Any) -> None:
        if command is not self.episode_commands[i]:
            self._load_commands([i], [command])

    def _load_commands(self, rows: list[int], commands: list[Any]) -> None:
        """Command and reference sequences of new episodes, one batched evaluation per command kind."""
        groups: dict[tuple, list[int]] = {}
        for j, c in enumerate(commands):
            unset = tuple(name for name in _field_names(type(c)) if getattr(c, name) is None)
            groups.setdefault((type(c), unset), []).append(j)
        for members in groups.values():
            idx = [rows[j] for j in members]
            group = [commands[j] for j in members]
            self._r[idx] = _sequences(group, self.n_steps, self.T)
            for i, c in zip(idx, group, strict=True):
                self.episode_commands[i] = c
        # reference_output works along its first axis: y_m[k+1] = r[k] for every row at once.
        self._ym[rows] = reference_output(self._r[rows].T).T

    def _begin_episodes(self, rows: np.ndarray) -> None:
        """Draw and start a new episode in each of ``rows`` (the single env's reset, per row)."""
        new_rows, new_commands = [], []
        for i in rows.tolist():
            if self._rngs[i] is None:
                self._rngs[i] = seeding.np_random()[0]
            model, command = draw_episode(
                self._rngs[i], self.commands[i], self.nominal_model, self.plant_uncertainty, self.wave
            )
            if model is not None:
                self.true_models[i] = model
                self._set_plant(i, model)
            if command is not self.episode_commands[i]:
                new_rows.append(i)
                new_commands.append(command)
        if new_rows:
            self._load_commands(new_rows, new_commands)
        self._z[:3, rows] = 0.0
        self._z[3, rows] = 0.0
        self._cos[rows] = 1.0
        self._sin[rows] = 0.0
        self._X = self._X.copy()  # arrays handed out in info stay unchanged
        self._Y = self._Y.copy()
        self._X[rows] = 0.0
        self._Y[rows] = 0.0
        self._k[rows] = 0
        self._done[rows] = False

    # ------------------------------------------------------------------ gymnasium API
    def reset(
        self, *, seed: int | Sequence[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset all rows, or the rows of ``options["reset_mask"]`` (bool array of ``num_envs``)."""
        n = self.num_envs
        seeds, mask = reset_request(n, seed, options, "BAUVYaw-v0")
        rows = np.flatnonzero(mask)
        for i in rows.tolist():
            if seeds[i] is not None:
                self._rngs[i] = seeding.np_random(seeds[i])[0]
        self._begin_episodes(rows)
        r_k = self._r.take(self._offsets + self._k)
        ym_k = self._ym.take(self._offsets + self._k)
        info = self._info(r_k, ym_k, np.zeros(n), np.zeros(n, dtype=bool), mask.copy())
        return self._observation(r_k, ym_k, bool(np.isfinite(self._z).all())), info

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        a = self._actions(actions)
        resetting = self._rows_to_restart()

        a = np.minimum(np.maximum(a, -1.0), 1.0)
        saturated = np.abs(a) >= SATURATION_THRESHOLD  # the single env's rule: the bias at its stop
        beta = a * self.max_bias
        z = self._z
        z[3] = beta
        k = self._k
        N = self._n_nodes
        # The true plant's exact maps (4.6) from x[k] to the N position nodes kT + jT/N (the last
        # is x[k+1]): one (R, 5) affine map per row on z = (v, r, psi, beta, 1).
        if self._per_row_plants:
            Y = np.einsum("rkn,kn->rn", self._P, z)
        else:
            Y = self._P2 @ z
        if self._wave_omega:
            wt = self._wave_omega * (k * self.T)
            s, c = np.sin(wt), np.cos(wt)
            if self._per_row_plants:
                Y += self._W[:, 0] * s + self._W[:, 1] * c
            else:
                Y += self._W2[:, 0:1] * s + self._W2[:, 1:2] * c
        npsi, nv, nr = Y[N - 1], Y[2 * N - 1], Y[2 * N]
        if self.track_position:
            # Position (2.7): the single env's trapezoidal rule over the N nodes, batched; the
            # cos/sin of the heading at kT are the previous step's. (The N cos/sin pairs are
            # most of the step's cost: track_position=False skips them.)
            U = self._extra[0]
            cj, sj = np.cos(Y[:N]), np.sin(Y[:N])
            speeds = Y[N : 2 * N]
            x_terms = U * cj - speeds * sj
            y_terms = U * sj + speeds * cj
            v = z[0]
            x_rate = 0.5 * ((U * self._cos - v * self._sin) + x_terms[N - 1])
            y_rate = 0.5 * ((U * self._sin + v * self._cos) + y_terms[N - 1])
            for j in range(N - 1):
                x_rate += x_terms[j]
                y_rate += y_terms[j]
            self._X = self._X + self._node_step * x_rate
            self._Y = self._Y + self._node_step * y_rate
            self._cos, self._sin = cj[N - 1], sj[N - 1]
        z[:3] = (nv, nr, npsi)
        self._k = k1 = k + 1

        r_k = self._r.take(self._offsets + k1)
        ym_k = self._ym.take(self._offsets + k1)
        finite = np.isfinite(npsi) & np.isfinite(nv) & np.isfinite(nr)
        reward, terminated = step_outcome(
            npsi - ym_k,
            a,
            nv,
            nr,
            finite,
            self.n_steps - k1,
            self._error_scale,
            self._bias_weight,
            self._max_heading_error,
        )
        truncated = ~terminated & (k1 >= self.n_steps)
        if self.max_episode_steps is not None:
            truncated |= k1 >= self.max_episode_steps
        if resetting is not None:  # NextStep: these rows only reset in this step
            self._begin_episodes(resetting)
            reward[resetting] = 0.0
            terminated[resetting] = False
            truncated[resetting] = False
            beta[resetting] = 0.0
            saturated[resetting] = False
            r_k, ym_k = self._r.take(self._offsets + self._k), self._ym.take(self._offsets + self._k)
        obs = self._observation(r_k, ym_k, finite.all())
        info = self._info(r_k, ym_k, beta, saturated, None)
        done = terminated | truncated
        if done.any():
            if self.autoreset_mode == AutoresetMode.SAME_STEP:
                rows = np.flatnonzero(done)
                final_obs = np.full(self.num_envs, None, dtype=object)
                for i in rows.tolist():
                    final_obs[i] = obs[i].copy()
                final_info = {key: (done if key.startswith("_") else value) for key, value in info.items()}
                self._begin_episodes(rows)
                r_k, ym_k = self._r.take(self._offsets + self._k), self._ym.take(self._offsets + self._k)
                obs = self._observation(r_k, ym_k, True)
                beta, saturated = beta.copy(), saturated.copy()  # final_info holds the old arrays
                beta[rows] = 0.0
                saturated[rows] = False
                info = self._info(r_k, ym_k, beta, saturated, None)
                info["final_obs"], info["_final_obs"] = final_obs, done
                info["final_info"], info["_final_info"] = final_info, done
            else:
                self._done = done
        return obs, reward, terminated, truncated, info

    # ------------------------------------------------------------------ helpers

    def _observation(self, r_k: np.ndarray, ym_k: np.ndarray, finite: bool) -> np.ndarray:
        z = self._z
        obs = np.empty((self.num_envs, len(self.observation_fields)), dtype=np.float32)
        if self.observation_mode == "state":
            obs[:, :3] = z[:3].T
            obs[:, 3] = r_k
            obs[:, 4] = ym_k
        else:
            obs[:, 0] = z[2]
            obs[:, 1] = r_k
            obs[:, 2] = ym_k
        if not finite:  # only after a non-finite termination (as the single env)
            obs = np.nan_to_num(obs, nan=0.0, posinf=np.finfo(np.float32).max, neginf=np.finfo(np.float32).min)
        return obs

    def _info(
        self, r_k: np.ndarray, ym_k: np.ndarray, beta: np.ndarray, saturated: np.ndarray, mask: np.ndarray | None
    ) -> dict[str, Any]:
        if not self.return_info:
            return {}
        z, e, n = self._z, self._extra, self.num_envs
        info = step_info(
            self._k * self.T, z[2].copy(), ym_k, r_k, beta, saturated, (e[1], e[2], e[3], e[4]), z[0].copy(),
            z[1].copy(), self._X, self._Y,
        )  # fmt: skip
        if not self.track_position:
            del info["X"], info["Y"]
        if mask is None:
            mask = np.ones(n, dtype=bool)
        for key in list(info):
            info[f"_{key}"] = mask
        return info

    def close_extras(self, **kwargs: Any) -> None:
        self.single_env.close()


def _plant_arrays(model: BAUVYawModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(P (R, 5), W (R, 2), (U, F0, F1, M0, M1))`` of one true plant for the batched step.

    Rows of ``P``/``W``: heading at the N position nodes ``kT + jT/N`` (j = 1..N, the last is
    the next sample), sway speed at the same nodes, then the next yaw rate; columns of ``P``
    act on ``(v, r, psi, beta, 1)`` (the exact sampled-data map (4.6) and
    ``SampledDataModel.node_maps``), of ``W`` on the wave oscillator ``(sin, cos)``.
    """
    sd = model.sampled_data()
    maps = [*sd.node_maps, (sd.Ad, sd.Bd, sd.du, sd.Ew)]
    N = len(maps)
    P = np.empty((2 * N + 1, 5))
    W = np.empty((2 * N + 1, 2))
    for j, (A, B, d, E) in enumerate(maps):
        P[j] = (*A[2], B[2], d[2])
        W[j] = E[2]
        P[N + j] = (*A[0], B[0], d[0])
        W[N + j] = E[0]
    P[2 * N] = (*sd.Ad[1], sd.Bd[1], sd.du[1])
    W[2 * N] = sd.Ew[1]
    extra = np.array((model.params.U, *fin_mean_coefficients(model.params)))
    return P, W, extra


@functools.cache
def _field_names(cls: type) -> tuple[str, ...]:
    return tuple(f.name for f in dataclasses.fields(cls))


def _sequences(commands: list[Any], n_steps: int, T: float) -> np.ndarray:
    """``(m, n_steps + 1)`` command sequences of m commands of one kind, by one batched call.

    Calls the command class's own ``sequence`` with the fields stacked as ``(m, 1)`` columns (its
    formulas broadcast over them), so the per-kind formulas stay in ``auv_envs.references``;
    falls back to one call per command if the result is not exactly the first command's own.
    """
    first = commands[0]
    if len(commands) > 1:
        names = _field_names(type(first))
        columns = {name: np.array([getattr(c, name) for c in commands])[:, None] for name in names}
        columns.update({name: None for name in names if getattr(first, name) is None})
        try:
            out = type(first).sequence(SimpleNamespace(**columns), n_steps, T)
        except (TypeError, ValueError):
            out = None
        if out is not None and out.shape == (len(commands), n_steps + 1):
            if np.array_equal(out[0], first.sequence(n_steps, T)):
                return out
    return np.array([c.sequence(n_steps, T) for c in commands])
